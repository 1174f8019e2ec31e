//! Sparsity pattern (computed once per mesh and DOF map) and the assembled matrix.
//!
//! The pattern is node-blocked: every component row of a velocity node has the same
//! columns (all DOFs of the cells around the node), and it is structurally symmetric. Both
//! facts are used: constraints combine the component rows of a node in place
//! ([`crate::constraints`]), and the CSR arrays are handed to the LU as the CSC arrays of
//! the transpose ([`crate::linsolve`]).

use crate::dofmap::DofMap;
use std::sync::Arc;

/// Compressed sparse row pattern, columns sorted in each row.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pattern {
    pub n: usize,
    pub row_ptr: Vec<usize>,
    pub col_idx: Vec<usize>,
}

impl Pattern {
    /// Pattern of the mixed system on a DOF map.
    pub fn from_dofmap(dm: &DofMap) -> Pattern {
        Self::with_groups(dm, &[])
    }

    /// [`from_dofmap`](Self::from_dofmap) with `groups` of velocity nodes whose DOFs are
    /// all coupled to each other (the rank-one Jacobian of a lumped outlet model on a
    /// boundary region).
    pub fn with_groups(dm: &DofMap, groups: &[Vec<usize>]) -> Pattern {
        let nvn = dm.num_vnodes();
        let ncell = dm.num_cells;
        // cells around each velocity node
        let mut count = vec![0usize; nvn + 1];
        for &n in &dm.cell_vnodes {
            count[n + 1] += 1;
        }
        for i in 0..nvn {
            count[i + 1] += count[i];
        }
        let mut node_cells = vec![0usize; dm.cell_vnodes.len()];
        let mut fill = count.clone();
        for c in 0..ncell {
            for &n in dm.cell_vnodes(c) {
                node_cells[fill[n]] = c;
                fill[n] += 1;
            }
        }
        let n = dm.num_dofs();
        let mut row_ptr = Vec::with_capacity(n + 1);
        row_ptr.push(0);
        let mut col_idx = Vec::new();
        let mut cols = Vec::new();
        let mut cd = Vec::new();
        let mut node_groups = vec![Vec::new(); nvn];
        for (g, nodes) in groups.iter().enumerate() {
            for &n in nodes {
                node_groups[n].push(g);
            }
        }
        for node in 0..nvn {
            cols.clear();
            for &c in &node_cells[count[node]..count[node + 1]] {
                dm.cell_dofs(c, &mut cd);
                cols.extend_from_slice(&cd);
            }
            for &g in &node_groups[node] {
                for &n in &groups[g] {
                    cols.extend((0..dm.dim).map(|c| n * dm.dim + c));
                }
            }
            cols.sort_unstable();
            cols.dedup();
            for _ in 0..dm.dim {
                col_idx.extend_from_slice(&cols);
                row_ptr.push(col_idx.len());
            }
        }
        for c in 0..ncell {
            dm.cell_dofs(c, &mut cd);
            cols.clear();
            cols.extend_from_slice(&cd);
            cols.sort_unstable();
            for _ in 0..dm.pressure_per_cell() {
                col_idx.extend_from_slice(&cols);
                row_ptr.push(col_idx.len());
            }
        }
        Pattern {
            n,
            row_ptr,
            col_idx,
        }
    }

    pub fn nnz(&self) -> usize {
        self.col_idx.len()
    }

    pub fn row(&self, i: usize) -> &[usize] {
        &self.col_idx[self.row_ptr[i]..self.row_ptr[i + 1]]
    }

    /// Position of entry (i, j) in the value array.
    #[inline]
    pub fn find(&self, i: usize, j: usize) -> Option<usize> {
        let start = self.row_ptr[i];
        self.row(i).binary_search(&j).ok().map(|k| start + k)
    }

    pub fn is_structurally_symmetric(&self) -> bool {
        (0..self.n).all(|i| self.row(i).iter().all(|&j| self.find(j, i).is_some()))
    }
}

/// The relative round-off of an assembled residual, against the size of the terms it
/// sums ([`SparseMatrix::residual_floor`]): 16 ε. Measured: Newton with an exact
/// Jacobian stalls at 2–3·10⁻¹⁷ of `‖|A||x|‖` (solid: cantilever under its weight, hex
/// and tet, 3 395–31 161 DOFs; a tube of R/h = 10⁵), so the floor sits some 140 times
/// above the stall.
pub const RESIDUAL_ROUNDOFF: f64 = 16.0 * f64::EPSILON;

/// A sparse matrix on a shared [`Pattern`].
#[derive(Clone, Debug)]
pub struct SparseMatrix {
    pub pattern: Arc<Pattern>,
    pub values: Vec<f64>,
}

impl SparseMatrix {
    pub fn zeros(pattern: Arc<Pattern>) -> SparseMatrix {
        let values = vec![0.0; pattern.nnz()];
        SparseMatrix { pattern, values }
    }

    pub fn n(&self) -> usize {
        self.pattern.n
    }

    pub fn clear(&mut self) {
        self.values.fill(0.0);
    }

    /// Add a dense element matrix `ke` (row-major, `dofs.len()` square).
    pub fn add_element(&mut self, dofs: &[usize], ke: &[f64]) {
        let m = dofs.len();
        let p = &*self.pattern;
        for (a, &i) in dofs.iter().enumerate() {
            let start = p.row_ptr[i];
            let row = &p.col_idx[start..p.row_ptr[i + 1]];
            let kr = &ke[a * m..(a + 1) * m];
            for (b, &j) in dofs.iter().enumerate() {
                let k = row
                    .binary_search(&j)
                    .expect("element DOF pair is in the pattern");
                self.values[start + k] += kr[b];
            }
        }
    }

    /// Entry (i, j), zero outside the pattern.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.pattern.find(i, j).map_or(0.0, |k| self.values[k])
    }

    /// `max |a_ij − a_ji| / max |a_ij|` over the (structurally symmetric) pattern,
    /// leaving out the rows and columns marked in `skip` (eliminated DOFs; empty: none).
    pub fn asymmetry(&self, skip: &[bool]) -> f64 {
        let p = &*self.pattern;
        let kept = |i: usize| !skip.get(i).copied().unwrap_or(false);
        let (mut diff, mut scale): (f64, f64) = (0.0, 0.0);
        for i in (0..p.n).filter(|&i| kept(i)) {
            for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                let j = p.col_idx[k];
                if !kept(j) {
                    continue;
                }
                scale = scale.max(self.values[k].abs());
                if j > i {
                    let t = p.find(j, i).map_or(0.0, |m| self.values[m]);
                    diff = diff.max((self.values[k] - t).abs());
                }
            }
        }
        if scale > 0.0 {
            diff / scale
        } else {
            0.0
        }
    }

    /// y = A x
    /// The round-off floor of a residual assembled at the state `x` with this matrix as
    /// its Jacobian: [`RESIDUAL_ROUNDOFF`] times the norm of `|A| |x|` (entry `i` weighted
    /// by `weight(i)`, as the residual's norm weighs it). `|A| |x|` is the size of the
    /// terms each residual entry sums — stiffness times displacement, the pressure's
    /// `Bᵀ p`, mass times velocity — which cancel to the residual; their round-off is
    /// the level below which no Newton iteration can push the residual, whatever its
    /// first value. A convergence test relative to the first residual alone stalls
    /// there when the load is small against the internal forces (a thin wall, a late
    /// increment of a load curve, a cantilever's bending stresses under its weight).
    pub fn residual_floor(&self, x: &[f64], weight: impl Fn(usize) -> f64) -> f64 {
        let p = &*self.pattern;
        let mut sum = 0.0;
        for i in 0..p.n {
            let mut s = 0.0;
            for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                s += (self.values[k] * x[p.col_idx[k]]).abs();
            }
            sum += (weight(i) * s).powi(2);
        }
        RESIDUAL_ROUNDOFF * sum.sqrt()
    }

    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        let p = &*self.pattern;
        for (i, yi) in y.iter_mut().enumerate().take(p.n) {
            let mut s = 0.0;
            for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                s += self.values[k] * x[p.col_idx[k]];
            }
            *yi = s;
        }
    }
}
