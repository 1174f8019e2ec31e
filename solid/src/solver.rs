//! Quasi-static load stepping with Newton and automatic cutback.
//!
//! Loads and prescribed displacements are scaled by a load factor `s ∈ [0, 1]`; each
//! increment is solved by Newton with the consistent Jacobian of [`crate::kernel`] and the
//! follower pressure of [`follower_pressure`]. An increment that does not converge (or
//! inverts an element, or produces a non-finite value) is halved, down to `min_increment`,
//! where the run stops with the load factor and the reason.

use crate::kernel::{element, Params};
use crate::material::Material;
use fem::assembly::{assemble_cells, assemble_facets, Local};
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues, FacetValues};
use fem::linsolve::SparseLu;
use fem::mesh::BoundaryFacet;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{DofMap, Error, Mesh};
use std::sync::Arc;

/// Follower pressure `P` on the current boundary (traction `s = −P n`): residual
/// `+∫ P n·w dΓ` with `n dΓ = J F^{-T} N dΓ₀`, Jacobian
/// `∫ P φ_i (∂_b φ_j n_a − ∂_a φ_j n_b) dΓ` (from `δ(n dΓ) = (tr L − Lᵀ) n dΓ`).
///
/// `fv` is evaluated on the reference mesh: its gradients are `∇_X φ`, its normals `N`
/// and its weights `dΓ₀`.
pub fn follower_pressure(pressure: f64, fv: &FacetValues, l: &mut Local) {
    let nv = fv.tab().nv;
    let n = l.re.len();
    for q in 0..fv.nq() {
        let g0 = &fv.grads[q * nv..(q + 1) * nv];
        let mut f = [[0.0; 3]; 3];
        for a in 0..3 {
            f[a][a] = 1.0;
        }
        for i in 0..nv {
            for a in 0..3 {
                for b in 0..3 {
                    f[a][b] += l.state[i * 3 + a] * g0[i][b];
                }
            }
        }
        let (finv, j) = fem::fe::inverse(3, &f);
        let nda = fem::fe::push_forward(&finv, 3, fv.normals[q]).map(|v| v * j * fv.jxw[q]);
        let g: Vec<[f64; 3]> = (0..nv)
            .map(|i| fem::fe::push_forward(&finv, 3, g0[i]))
            .collect();
        for i in 0..nv {
            let phi = fv.phi(q, i);
            for a in 0..3 {
                l.re[i * 3 + a] += pressure * phi * nda[a];
                let row = (i * 3 + a) * n;
                for jn in 0..nv {
                    for b in 0..3 {
                        l.ke[row + jn * 3 + b] +=
                            pressure * phi * (g[jn][b] * nda[a] - g[jn][a] * nda[b]);
                    }
                }
            }
        }
    }
}

/// A dead traction as a function of the reference position.
pub type TractionFn = dyn Fn([f64; 3]) -> [f64; 3];

/// A quasi-static problem.
pub struct Problem<'a> {
    pub mesh: &'a Mesh,
    pub material: &'a Material,
    /// fibre directions per cell (empty: none)
    pub fibres: Vec<Vec<[f64; 3]>>,
    /// follower pressures (full-load values) on boundary facets
    pub pressures: Vec<(Vec<BoundaryFacet>, f64)>,
    /// dead tractions (full-load values, per unit reference area, as functions of the
    /// reference position) on boundary facets
    pub tractions: Vec<(Vec<BoundaryFacet>, &'a TractionFn)>,
    /// essential conditions at load factor s
    pub constraints: &'a dyn Fn(&DofMap, f64) -> Constraints,
    pub max_iterations: usize,
    pub rtol: f64,
    pub min_increment: f64,
}

pub struct Outcome {
    /// max |J − 1| over the integration points at full load
    pub max_volume_change: f64,
    pub dofmap: DofMap,
    /// displacements (node-major) and pressures at full load
    pub state: Vec<f64>,
    pub increments: usize,
    pub newton_iterations: usize,
    pub cutbacks: usize,
}

struct Work {
    dm: DofMap,
    a: SparseMatrix,
    lu: SparseLu,
    cv: CellValues,
    fv: FacetValues,
}

impl<'a> Problem<'a> {
    /// A problem with no loads yet, no fibres, and Newton to 1e-12 of the first residual
    /// in at most 25 iterations per increment, increments halved down to 1e-3.
    pub fn new(
        mesh: &'a Mesh,
        material: &'a Material,
        constraints: &'a dyn Fn(&DofMap, f64) -> Constraints,
    ) -> Problem<'a> {
        Problem {
            mesh,
            material,
            fibres: Vec::new(),
            pressures: Vec::new(),
            tractions: Vec::new(),
            constraints,
            max_iterations: 25,
            rtol: 1e-12,
            min_increment: 1e-3,
        }
    }

    /// Residual (and Jacobian) at load factor s.
    fn assemble(&self, w: &mut Work, u: &[f64], s: f64, r: &mut [f64]) -> Result<(), Error> {
        r.fill(0.0);
        w.a.clear();
        let none: Vec<[f64; 3]> = Vec::new();
        let fibres = &self.fibres;
        assemble_cells(
            self.mesh,
            &w.dm,
            &mut w.cv,
            u,
            Some(&mut w.a),
            r,
            |cv, l| {
                let fib = fibres.get(cv.cell).unwrap_or(&none);
                element(
                    &Params {
                        material: self.material,
                        fibres: fib,
                        body_force: [0.0; 3],
                    },
                    cv,
                    l,
                )
            },
        )?;
        for (facets, p) in &self.pressures {
            assemble_facets(
                self.mesh,
                &w.dm,
                &mut w.fv,
                facets,
                u,
                Some(&mut w.a),
                r,
                |fv, l| follower_pressure(p * s, fv, l),
            )?;
        }
        // dead tractions: −∫_Γ₀ s t₀·w dΓ₀
        for (facets, t) in &self.tractions {
            assemble_facets(self.mesh, &w.dm, &mut w.fv, facets, u, None, r, |fv, l| {
                for q in 0..fv.nq() {
                    let tq = t(fv.x[q]);
                    for i in 0..fv.tab().nv {
                        let wq = s * fv.phi(q, i) * fv.jxw[q];
                        for a in 0..3 {
                            l.re[i * 3 + a] -= wq * tq[a];
                        }
                    }
                }
            })?;
        }
        if let Some(k) = r.iter().position(|v| !v.is_finite()) {
            return Err(Error::new(format!(
                "non-finite residual at DOF {k} (an inverted element?)"
            )));
        }
        Ok(())
    }

    pub fn solve(&self, increments: usize) -> Result<Outcome, Error> {
        let dm = DofMap::new(self.mesh);
        let pattern = Arc::new(Pattern::from_dofmap(&dm));
        let q = Quadrature::for_shape(self.mesh.shape, default_degree(self.mesh.shape));
        let mut w = Work {
            lu: SparseLu::new(pattern.clone())?,
            a: SparseMatrix::zeros(pattern),
            cv: CellValues::new(&dm.geometry, &dm.element, &q),
            fv: FacetValues::new(&dm.geometry, &dm.element, default_degree(self.mesh.shape)),
            dm,
        };
        let n = w.dm.num_dofs();
        let mut u = vec![0.0; n];
        let mut r = vec![0.0; n];
        let (mut s, mut ds) = (0.0, 1.0 / increments.max(1) as f64);
        let (mut done, mut its, mut cuts) = (0, 0, 0);
        while s < 1.0 - 1e-14 {
            let target = (s + ds).min(1.0);
            let saved = u.clone();
            let cons = (self.constraints)(&w.dm, target);
            cons.set_values(&w.dm, &mut u);
            let mut ok = false;
            let mut reference = 0.0;
            let mut failure = String::new();
            for it in 0..self.max_iterations {
                if let Err(e) = self.assemble(&mut w, &u, target, &mut r) {
                    failure = e.to_string();
                    break;
                }
                r.iter_mut().for_each(|v| *v = -*v);
                cons.apply(&w.dm, &mut w.a, &mut r, &u);
                let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
                if it == 0 {
                    reference = norm.max(1e-300);
                }
                if norm <= self.rtol * reference || norm < 1e-13 {
                    ok = true;
                    its += it;
                    break;
                }
                if let Err(e) = w.lu.factor(&w.a).and_then(|_| w.lu.solve_in_place(&mut r)) {
                    failure = e.to_string();
                    break;
                }
                for i in 0..n {
                    u[i] += r[i];
                }
                failure = format!(
                    "no convergence in {} iterations (residual {norm:.3e})",
                    self.max_iterations
                );
            }
            if ok {
                s = target;
                done += 1;
            } else {
                u = saved;
                ds *= 0.5;
                cuts += 1;
                if ds < self.min_increment {
                    return Err(Error::new(format!(
                        "load factor {s:.6} -> {target:.6}: {failure}; increment cut below the minimum {:.1e}",
                        self.min_increment
                    )));
                }
            }
        }
        let max_volume_change = volume_change(self.mesh, &w.dm, &mut w.cv, &u)?;
        Ok(Outcome {
            max_volume_change,
            dofmap: w.dm,
            state: u,
            increments: done,
            newton_iterations: its,
            cutbacks: cuts,
        })
    }
}

/// Deformation gradient `F = I + Σ u_i ⊗ ∇_X φ_i` at quadrature point `q` of the current
/// cell values (evaluated on the reference mesh).
pub fn deformation_gradient(dm: &DofMap, cv: &CellValues, u: &[f64], q: usize) -> [[f64; 3]; 3] {
    let mut f = [[0.0; 3]; 3];
    for a in 0..3 {
        f[a][a] = 1.0;
    }
    for (i, &node) in dm.cell_vnodes(cv.cell).iter().enumerate() {
        let g = cv.grads[q * cv.nv() + i];
        for a in 0..3 {
            for b in 0..3 {
                f[a][b] += u[node * 3 + a] * g[b];
            }
        }
    }
    f
}

/// max |J − 1| over all integration points.
pub fn volume_change(
    mesh: &Mesh,
    dm: &DofMap,
    cv: &mut CellValues,
    u: &[f64],
) -> Result<f64, Error> {
    let mut worst: f64 = 0.0;
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)?;
        for q in 0..cv.nq() {
            worst =
                worst.max((crate::material::det(&deformation_gradient(dm, cv, u, q)) - 1.0).abs());
        }
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fem::CellShape;

    /// The follower-pressure Jacobian against central differences of its residual.
    #[test]
    fn follower_pressure_jacobian_matches_finite_differences() {
        for shape in [CellShape::Hex, CellShape::Tet] {
            let wall = [mesher::Layer {
                name: "wall".into(),
                thickness: 1.0,
            }];
            let mesh = mesher::quarter_tube(shape, 1.0, 0.5, [1, 2, 1], &wall).unwrap();
            let dm = DofMap::new(&mesh);
            let mut fv = FacetValues::new(&dm.geometry, &dm.element, 5);
            let f = mesh.facets_of("inner").unwrap()[0];
            fv.reinit(&mesh, f.cell, f.facet).unwrap();
            let n = dm.dofs_per_cell();
            let state: Vec<f64> = (0..n)
                .map(|i| 0.05 * ((i * 7919) % 13) as f64 / 13.0)
                .collect();
            let dir: Vec<f64> = (0..n)
                .map(|i| ((i * 104729) % 17) as f64 / 17.0 - 0.5)
                .collect();
            let worst = fem::verify::jacobian_mismatch(&state, &dir, 1e-6, |s: &[f64]| {
                let (mut ke, mut re) = (vec![0.0; n * n], vec![0.0; n]);
                follower_pressure(
                    1.7,
                    &fv,
                    &mut Local {
                        state: s,
                        ke: &mut ke,
                        re: &mut re,
                    },
                );
                (ke, re)
            });
            assert!(worst < 1e-7, "{shape:?}: relative mismatch {worst:.2e}");
        }
    }
}
