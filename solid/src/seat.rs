//! A valve seat: a one-sided support of a leaflet's nodes (beyond the paper; the flexible
//! leaflets of the two-valve cavity, section 5.3). The paper holds a closed rigid valve
//! in its closed position "as long as the pressure force is not in the direction that
//! would open the valve", so that the closed valve lies on element faces of the fluid
//! mesh and the discontinuous pressure carries the jump without leakage. A seat does the
//! same for a deformable leaflet, node by node: the nodes of its regions may move along
//! the opening direction `n` but not back past where they started,
//!
//! `g_a = n · u_a ≥ 0`  (`u_a` the displacement of node `a` from the mesh),
//!
//! enforced by a penalty of stiffness `k` (a force per unit length, per node): the
//! energy `Π = Σ_a ½ k ⟨−g_a⟩²` (`⟨x⟩ = max(x, 0)`) adds to the solid's residual
//! (paper eq. 23, `R_w` at node `a`) and to its Jacobian
//!
//! `R_a = ∂Π/∂u_a = −k ⟨−g_a⟩ n`,  `∂R_a/∂u_a = k n nᵀ` where `g_a < 0` (else 0)
//!
//! — one routine, [`Seat::add`]. A node pressed onto the seat by a load `F` sinks by
//! `F/k`: with `k` large against the leaflet's nodal loads the closed leaflet lies on the
//! seat to that depth. The Jacobian is piecewise constant (a semi-smooth Newton: the set
//! of nodes on the seat is that of the iterate). The leaflet is closed (reported to the
//! coupler, for `fluid.artificial_viscosity.while_closed`) when every node of the seat
//! is on it, `g_a ≤ 0` (to 1e-12 of the seat's extent; seats with `closes = false`, stops
//! that only bound the motion, left out); a node held by an essential condition (the
//! clamped root) stays where it is, on the seat. A dynamic step of a solid with seats
//! begins its Newton iteration at the committed state, not at the motion of constant
//! acceleration: after a landing that extrapolation drives the first iterate deep into
//! the seat.

use fem::mesh::Mesh;
use fem::sparse::SparseMatrix;
use fem::Error;

/// The nodes of a seat, its opening direction (unit) and its stiffness.
#[derive(Clone, Debug)]
pub struct Seat {
    pub nodes: Vec<usize>,
    pub normal: [f64; 3],
    pub stiffness: f64,
    /// a node is on the seat, for [`Seat::closed`], at `g ≤ tolerance`: 1e-12 of the
    /// seat's extent (a node lifted by round-off is still on it)
    pub tolerance: f64,
    /// whether the leaflet is closed only with this seat's nodes on it (false: a stop
    /// that only bounds the motion, as the wall a leaflet's tip must not pass)
    pub closes: bool,
}

impl Seat {
    /// What a seat needs of its opening direction and its stiffness: a finite non-zero
    /// vector, a finite positive number (the scene's check and [`Seat::new`]'s). The
    /// direction's length.
    pub fn check(direction: [f64; 3], stiffness: f64) -> Result<f64, String> {
        let len = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(len > 0.0 && len.is_finite()) {
            return Err(format!(
                "direction = {direction:?}: allowed a finite non-zero vector"
            ));
        }
        if !(stiffness > 0.0 && stiffness.is_finite()) {
            return Err(format!(
                "stiffness = {stiffness}: allowed a finite positive number (force per unit sinking, per node)"
            ));
        }
        Ok(len)
    }

    /// The seat under the nodes of boundary regions `regions` of `mesh`; `direction` the
    /// opening direction (normalized here); `closes`: whether it counts for
    /// [`Seat::closed`] of the leaflet.
    pub fn new(
        mesh: &Mesh,
        regions: &[String],
        direction: [f64; 3],
        stiffness: f64,
        closes: bool,
    ) -> Result<Seat, Error> {
        let len =
            Seat::check(direction, stiffness).map_err(|e| Error::new(format!("a seat: {e}")))?;
        let mut nodes = Vec::new();
        for r in regions {
            for f in mesh.facets_of(r)? {
                nodes.extend(mesh.facet_node_ids(&f));
            }
        }
        nodes.sort_unstable();
        nodes.dedup();
        let extent = (0..3)
            .map(|k| {
                let (lo, hi) = nodes
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &a| {
                        (lo.min(mesh.nodes[a][k]), hi.max(mesh.nodes[a][k]))
                    });
                if hi >= lo {
                    hi - lo
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        Ok(Seat {
            nodes,
            normal: direction.map(|v| v / len),
            stiffness,
            tolerance: 1e-12 * extent,
            closes,
        })
    }

    /// `g_a = n · u_a` of node `a` in the displacements `u` (`dim` per node).
    pub fn gap(&self, dim: usize, u: &[f64], a: usize) -> f64 {
        (0..dim).map(|i| self.normal[i] * u[a * dim + i]).sum()
    }

    /// Add the seat's residual to `r` and, given one, its Jacobian to `jac`.
    pub fn add(&self, dim: usize, u: &[f64], r: &mut [f64], jac: Option<&mut SparseMatrix>) {
        let (n, k) = (self.normal, self.stiffness);
        let mut touching = Vec::new();
        for &a in &self.nodes {
            let g = self.gap(dim, u, a);
            if g < 0.0 {
                for i in 0..dim {
                    r[a * dim + i] += k * g * n[i];
                }
                touching.push(a);
            }
        }
        if let Some(jac) = jac {
            let ke: Vec<f64> = (0..dim * dim)
                .map(|ij| k * n[ij / dim] * n[ij % dim])
                .collect();
            for a in touching {
                let dofs: Vec<usize> = (0..dim).map(|i| a * dim + i).collect();
                jac.add_element(&dofs, &ke);
            }
        }
    }

    /// Every node on the seat (`g_a ≤ 0`, to the tolerance) in the displacements `u`.
    pub fn closed(&self, dim: usize, u: &[f64]) -> bool {
        (self.nodes.iter()).all(|&a| self.gap(dim, u, a) <= self.tolerance)
    }

    /// The deepest a node has sunk into the seat, `max_a ⟨−g_a⟩`.
    pub fn depth(&self, dim: usize, u: &[f64]) -> f64 {
        (self.nodes.iter())
            .map(|&a| (-self.gap(dim, u, a)).max(0.0))
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fem::dofmap::DofMap;
    use std::sync::Arc;

    /// The seat's Jacobian against central differences of its residual, at states with
    /// nodes on both sides of it (none within the difference step of `g = 0`).
    #[test]
    fn the_seat_jacobian_matches_finite_differences() {
        let mesh =
            mesher::box_mesh(fem::CellShape::Quad, &[2, 1], [0.0; 3], [1.0, 0.1, 1.0]).unwrap();
        let dm = DofMap::new(&mesh);
        let seat = Seat::new(&mesh, &["ymin".into()], [0.3, 1.0, 0.0], 7.5e3, true).unwrap();
        let pattern = Arc::new(fem::sparse::Pattern::from_dofmap(&dm));
        let n = dm.num_dofs();
        let mut tried = 0;
        for seed in 0..4 {
            let state = fem::verify::sample(n, seed, -0.1, 0.1);
            let below = (seat.nodes.iter())
                .filter(|&&a| seat.gap(2, &state, a) < 0.0)
                .count();
            if below == 0 || below == seat.nodes.len() {
                continue;
            }
            tried += 1;
            let dir = fem::verify::sample(n, seed + 10, -1.0, 1.0);
            let worst = fem::verify::jacobian_mismatch(&state, &dir, 1e-7, |s: &[f64]| {
                let mut jac = SparseMatrix::zeros(pattern.clone());
                let mut r = vec![0.0; n];
                seat.add(2, s, &mut r, Some(&mut jac));
                let dense = (0..n * n).map(|ij| jac.get(ij / n, ij % n)).collect();
                (dense, r)
            });
            assert!(worst < 1e-8, "seed {seed}: relative mismatch {worst:.2e}");
        }
        assert!(tried > 0, "no sample with nodes on both sides of the seat");
    }
}
