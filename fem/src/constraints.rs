//! Essential boundary conditions per velocity node (eq. 4 of the paper): prescribed
//! components, and normal or tangential components on inclined or curved boundaries.
//!
//! At a node the constrained directions `c_1..c_k` (orthonormal, from Gram–Schmidt of what
//! was prescribed) carry `u·c_j = g_j`; the momentum equations are kept only along the
//! complement `t_1..t_{d-k}`. In the node's `d` rows of the system `A du = r` this is
//! `c_j·du = g_j − c_j·u` and `Σ_c t_{j,c} row_c`, done in place: every component row of
//! a node has the same columns (see [`crate::sparse`]), so the pattern is unchanged and the
//! symbolic factorization stays valid. Unknowns remain Cartesian. Scalar DOFs (a pressure
//! coefficient fixing the pressure level) get an identity row.
//!
//! When two prescriptions at a node are (nearly) parallel the first one holds.

use crate::dofmap::DofMap;
use crate::sparse::SparseMatrix;
use crate::Error;
use std::collections::BTreeMap;

#[derive(Clone, Debug, Default)]
struct NodeConstraint {
    dirs: Vec<[f64; 3]>,
    values: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct Constraints {
    dim: usize,
    nodes: BTreeMap<usize, NodeConstraint>,
    scalars: BTreeMap<usize, f64>,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Constraints {
    pub fn new(dim: usize) -> Constraints {
        Constraints {
            dim,
            nodes: BTreeMap::new(),
            scalars: BTreeMap::new(),
        }
    }

    /// Prescribe `u·d = value` at velocity node `node` (`d` need not be unit).
    pub fn direction(&mut self, node: usize, d: [f64; 3], value: f64) {
        let len = dot(d, d).sqrt();
        assert!(len > 0.0, "constraint direction must be non-zero");
        let mut d = d.map(|x| x / len);
        let mut g = value / len;
        let nc = self.nodes.entry(node).or_default();
        for (c, &gc) in nc.dirs.iter().zip(&nc.values) {
            let s = dot(d, *c);
            for k in 0..3 {
                d[k] -= s * c[k];
            }
            g -= s * gc;
        }
        let r = dot(d, d).sqrt();
        if r < 1e-8 || nc.dirs.len() >= self.dim {
            return;
        }
        nc.dirs.push(d.map(|x| x / r));
        nc.values.push(g / r);
    }

    /// Prescribe Cartesian component `comp`.
    pub fn component(&mut self, node: usize, comp: usize, value: f64) {
        let mut d = [0.0; 3];
        d[comp] = 1.0;
        self.direction(node, d, value);
    }

    /// Prescribe the whole vector.
    pub fn vector(&mut self, node: usize, value: [f64; 3]) {
        for c in 0..self.dim {
            self.component(node, c, value[c]);
        }
    }

    /// Prescribe the normal component `u·n = value`; the tangential ones stay free.
    pub fn normal(&mut self, node: usize, n: [f64; 3], value: f64) {
        self.direction(node, n, value);
    }

    /// Prescribe the tangential part of `u` equal to that of `value`; the normal
    /// component stays free.
    pub fn tangential(&mut self, node: usize, n: [f64; 3], value: [f64; 3]) {
        for t in complement(self.dim, &[n.map(|x| x / dot(n, n).sqrt())]) {
            self.direction(node, t, dot(t, value));
        }
    }

    /// Prescribe a scalar DOF (for example one pressure coefficient).
    pub fn dof(&mut self, dof: usize, value: f64) {
        self.scalars.insert(dof, value);
    }

    pub fn num_constrained(&self) -> usize {
        self.nodes.values().map(|n| n.dirs.len()).sum::<usize>() + self.scalars.len()
    }

    /// Project `u` onto the constraints: afterwards every prescribed value holds exactly.
    pub fn set_values(&self, dm: &DofMap, u: &mut [f64]) {
        let d = self.dim;
        for (&node, nc) in &self.nodes {
            let base = dm.velocity_dof(node, 0);
            for (c, &g) in nc.dirs.iter().zip(&nc.values) {
                let cu: f64 = (0..d).map(|k| c[k] * u[base + k]).sum();
                for k in 0..d {
                    u[base + k] += (g - cu) * c[k];
                }
            }
        }
        for (&dof, &g) in &self.scalars {
            u[dof] = g;
        }
    }

    /// Impose the constraints on the Newton system `A du = r` at the state `u`, so that
    /// `u + du` satisfies them.
    pub fn apply(&self, dm: &DofMap, a: &mut SparseMatrix, r: &mut [f64], u: &[f64]) {
        self.apply_matrix(dm, a);
        self.apply_rhs(dm, r, u);
    }

    /// The row operations on the matrix alone (a matrix factored once and reused).
    pub fn apply_matrix(&self, dm: &DofMap, a: &mut SparseMatrix) {
        let d = self.dim;
        let p = a.pattern.clone();
        let mut old: Vec<Vec<f64>> = vec![Vec::new(); d];
        for (&node, nc) in &self.nodes {
            let base = dm.velocity_dof(node, 0);
            let len = p.row_ptr[base + 1] - p.row_ptr[base];
            for (c, o) in old.iter_mut().enumerate() {
                let s = p.row_ptr[base + c];
                o.clear();
                o.extend_from_slice(&a.values[s..s + len]);
            }
            for (j, cdir) in nc.dirs.iter().enumerate() {
                let s = p.row_ptr[base + j];
                a.values[s..s + len].fill(0.0);
                for k in 0..d {
                    let pos = p.find(base + j, base + k).expect("node block in pattern");
                    a.values[pos] = cdir[k];
                }
            }
            for (j, t) in complement(d, &nc.dirs).iter().enumerate() {
                let s = p.row_ptr[base + nc.dirs.len() + j];
                for m in 0..len {
                    a.values[s + m] = (0..d).map(|c| t[c] * old[c][m]).sum();
                }
            }
        }
        for &dof in self.scalars.keys() {
            let (s, e) = (p.row_ptr[dof], p.row_ptr[dof + 1]);
            a.values[s..e].fill(0.0);
            let pos = p.find(dof, dof).expect("diagonal in pattern");
            a.values[pos] = 1.0;
        }
    }

    /// The same row operations on a right-hand side `r` at the state `u`: constrained rows
    /// become `g − c·u`, the others the projected momentum residuals.
    pub fn apply_rhs(&self, dm: &DofMap, r: &mut [f64], u: &[f64]) {
        let d = self.dim;
        for (&node, nc) in &self.nodes {
            let base = dm.velocity_dof(node, 0);
            let old_r: Vec<f64> = (0..d).map(|c| r[base + c]).collect();
            for (j, (cdir, &g)) in nc.dirs.iter().zip(&nc.values).enumerate() {
                let cu: f64 = (0..d).map(|k| cdir[k] * u[base + k]).sum();
                r[base + j] = g - cu;
            }
            for (j, t) in complement(d, &nc.dirs).iter().enumerate() {
                r[base + nc.dirs.len() + j] = (0..d).map(|c| t[c] * old_r[c]).sum();
            }
        }
        for (&dof, &g) in &self.scalars {
            r[dof] = g - u[dof];
        }
    }

    /// A load `b` per DOF as the right-hand side of a response `K x = b` about a state `u`
    /// that satisfies the conditions: the constrained rows get zero (and rotated ones
    /// their tangential parts), as [`Constraints::apply_rhs`] does for a residual.
    pub fn response_rhs(&self, dm: &DofMap, b: &[f64], u: &[f64]) -> Result<Vec<f64>, Error> {
        if b.len() != u.len() {
            return Err(Error::new(format!(
                "response: {} values for {} DOFs",
                b.len(),
                u.len()
            )));
        }
        let mut x = b.to_vec();
        self.apply_rhs(dm, &mut x, u);
        Ok(x)
    }

    /// Whether every constrained direction is a Cartesian axis, so that the constraints can
    /// be imposed symmetrically ([`Constraints::apply_matrix_symmetric`]).
    pub fn is_cartesian(&self) -> bool {
        self.nodes.values().all(|nc| {
            nc.dirs
                .iter()
                .all(|d| d.iter().filter(|v| v.abs() > 1e-14).count() == 1)
        })
    }

    /// Whether each row of the system is a constraint's row once the constraints are
    /// applied ([`Constraints::apply`]): a Dirichlet row `c·u = g`, in the units of
    /// the state, not of the residual; a norm or round-off floor in the residual's units
    /// leaves them out.
    pub fn row_mask(&self, dm: &DofMap) -> Vec<bool> {
        let mut mask = vec![false; dm.num_dofs()];
        for (&node, nc) in &self.nodes {
            let base = dm.velocity_dof(node, 0);
            for j in 0..nc.dirs.len() {
                mask[base + j] = true;
            }
        }
        for &dof in self.scalars.keys() {
            mask[dof] = true;
        }
        mask
    }

    /// The largest prescribed vector at a node, `sqrt(Σ_j g_j²)` over its constrained
    /// directions (kept orthonormal): the largest speed the essential data impose.
    pub fn largest_value(&self) -> f64 {
        self.nodes
            .values()
            .map(|nc| nc.values.iter().map(|g| g * g).sum::<f64>().sqrt())
            .fold(0.0, f64::max)
    }

    /// Whether every direction at `node` is prescribed (a wall or an inlet node).
    pub fn is_fully_constrained(&self, node: usize) -> bool {
        self.nodes
            .get(&node)
            .is_some_and(|nc| nc.dirs.len() >= self.dim)
    }

    /// Constrained global DOFs (Cartesian constraints only).
    pub fn cartesian_dofs(&self, dm: &DofMap) -> Vec<usize> {
        let mut out: Vec<usize> = self.scalars.keys().copied().collect();
        for (&node, nc) in &self.nodes {
            for d in &nc.dirs {
                let c = (0..3).position(|k| d[k].abs() > 1e-14).expect("cartesian");
                out.push(dm.velocity_dof(node, c));
            }
        }
        out.sort_unstable();
        out
    }

    /// Symmetric elimination for Cartesian constraints: rows and columns of constrained
    /// DOFs zeroed, unit diagonal. With a state that satisfies the constraints the right-
    /// hand side of those rows is zero and no column correction is needed.
    pub fn apply_matrix_symmetric(
        &self,
        dm: &DofMap,
        a: &mut SparseMatrix,
    ) -> Result<(), crate::Error> {
        if !self.is_cartesian() {
            return Err(crate::Error::new(
                "normal/tangential constraints cannot be imposed symmetrically; use the Jacobian",
            ));
        }
        let p = a.pattern.clone();
        let dofs = self.cartesian_dofs(dm);
        let mut mark = vec![false; p.n];
        for &d in &dofs {
            mark[d] = true;
        }
        for &d in &dofs {
            for k in p.row_ptr[d]..p.row_ptr[d + 1] {
                let j = p.col_idx[k];
                a.values[k] = if j == d { 1.0 } else { 0.0 };
                if j != d && !mark[j] {
                    let pos = p.find(j, d).expect("symmetric pattern");
                    a.values[pos] = 0.0;
                }
            }
        }
        Ok(())
    }

    /// The right-hand side for [`Constraints::apply_matrix_symmetric`] (rows in their
    /// natural order): constrained DOFs get `g − u`, the other rows keep `r`.
    pub fn apply_rhs_symmetric(&self, dm: &DofMap, r: &mut [f64], u: &[f64]) {
        for (&node, nc) in &self.nodes {
            for (d, &g) in nc.dirs.iter().zip(&nc.values) {
                let c = (0..3).position(|k| d[k].abs() > 1e-14).expect("cartesian");
                let dof = dm.velocity_dof(node, c);
                r[dof] = g / d[c] - u[dof];
            }
        }
        for (&dof, &g) in &self.scalars {
            r[dof] = g - u[dof];
        }
    }

    /// Reset the prescribed values (same directions) — for time-dependent data: call
    /// [`Constraints::direction`] etc. on a fresh set instead when directions change.
    pub fn clear(&mut self) {
        self.nodes.clear();
        self.scalars.clear();
    }
}

/// Orthonormal basis of the complement of the orthonormal `dirs` in R^dim.
fn complement(dim: usize, dirs: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let mut basis: Vec<[f64; 3]> = dirs.to_vec();
    let mut out = Vec::new();
    for e in 0..dim {
        let mut v = [0.0; 3];
        v[e] = 1.0;
        for b in &basis {
            let s = dot(v, *b);
            for k in 0..3 {
                v[k] -= s * b[k];
            }
        }
        let r = dot(v, v).sqrt();
        if r > 1e-6 && basis.len() < dim {
            let v = v.map(|x| x / r);
            basis.push(v);
            out.push(v);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complement_is_orthonormal() {
        let n = [1.0f64, 2.0, 2.0].map(|x| x / 3.0);
        let t = complement(3, &[n]);
        assert_eq!(t.len(), 2);
        for a in &t {
            assert!(dot(*a, n).abs() < 1e-14);
            assert!((dot(*a, *a) - 1.0).abs() < 1e-14);
        }
        assert!(dot(t[0], t[1]).abs() < 1e-14);
    }
}
