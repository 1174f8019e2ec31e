//! Sparse direct solver facade over faer (the only module that names faer).
//!
//! The symbolic LU (fill-reducing ordering, elimination structure) is computed once per
//! [`Pattern`] and reused by every numeric factorization, across Newton iterations and time
//! steps. The CSR arrays of our structurally symmetric pattern are the CSC arrays of the
//! transpose, so faer factors `Aᵀ` without a copy and `A x = b` is solved with the
//! transposed solve.

use crate::sparse::{Pattern, SparseMatrix};
use crate::Error;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::prelude::{Reborrow, ReborrowMut};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};
use std::sync::Arc;
use std::time::Instant;

/// Time spent in the solver, for reports.
#[derive(Clone, Copy, Debug, Default)]
pub struct LuStats {
    pub symbolic_s: f64,
    pub factor_s: f64,
    pub solve_s: f64,
    pub factorizations: usize,
    pub solves: usize,
}

pub struct SparseLu {
    pattern: Arc<Pattern>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    factored: bool,
    /// the factorization's and the solves' threads ([`SparseLu::with_threads`])
    par: Par,
    factor_scratch: MemBuffer,
    solve_scratch: MemBuffer,
    pub stats: LuStats,
}

/// The pattern as faer's CSC structure (of the transpose; the pattern is symmetric).
fn structure(p: &Pattern) -> SymbolicSparseColMatRef<'_, usize> {
    SymbolicSparseColMatRef::new_checked(p.n, p.n, &p.row_ptr, None, &p.col_idx)
}

/// A matrix with a non-finite entry is refused before factoring.
fn check_matrix(a: &SparseMatrix) -> Result<(), Error> {
    match a.values.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(Error::new(format!(
            "matrix entry {k} is not finite ({}): refusing to factor",
            a.values[k]
        ))),
        None => Ok(()),
    }
}

/// A solution with a non-finite value is an error, not a result.
fn check_solution(b: &[f64]) -> Result<(), Error> {
    match b.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(Error::new(format!(
            "linear solve produced a non-finite value at DOF {k} (singular or ill-conditioned matrix)"
        ))),
        None => Ok(()),
    }
}

/// faer's global default single-threaded (its dense kernels inside our solvers); the
/// sparse factorizations take their threads explicitly ([`factor_threads`]).
pub fn set_sequential() {
    faer::set_global_parallelism(Par::Seq);
}

/// The threads of the factorizations and solves of a `dim`-dimensional problem of
/// `dofs` unknowns given `threads` (`scene.threads`): all of them in 3D from
/// [`PARALLEL_DOFS`] unknowns, else one. Measured on this 2-core machine, one thread
/// against two: 3D LDLᵀ factorizations 1.5× faster at 16 787 DOFs on hexahedra (Beltrami,
/// 6.72 s → 4.44 s for two) and 24 087 on tetrahedra (6.75 s → 4.48 s), the 3D LU 1.2×
/// (9.03 s → 7.40 s); slower below: the coronary bend's 3D LU at 6 693 DOFs 0.21 s →
/// 0.34 s per factorization, and the 2D LU 1.8× slower even at 57 090 DOFs (4.15 s →
/// 7.35 s for eight: its fronts are too small for the threads' overhead). (Measured with
/// faer's LU; the fluid's default LU, [`SymmetricPatternLu`], runs on one thread.)
pub fn factor_threads(dim: usize, dofs: usize, threads: usize) -> usize {
    if dim == 3 && dofs >= PARALLEL_DOFS {
        threads.max(1)
    } else {
        1
    }
}

/// The size from which 3D factorizations run on several threads ([`factor_threads`]).
pub const PARALLEL_DOFS: usize = 12_000;

fn par_of(threads: usize) -> Par {
    if threads > 1 {
        Par::rayon(threads)
    } else {
        Par::Seq
    }
}

impl SparseLu {
    /// Symbolic factorization of `pattern` (must be structurally symmetric).
    pub fn new(pattern: Arc<Pattern>) -> Result<SparseLu, Error> {
        set_sequential();
        let t = Instant::now();
        let n = pattern.n;
        let sym = structure(&pattern);
        let symbolic = factorize_symbolic_lu(sym, Default::default())
            .map_err(|e| Error::new(format!("symbolic LU of a {n}x{n} pattern failed: {e:?}")))?;
        // (the factors' size comes with the pivoting: only the workspace is known here)
        let scratch = |par| {
            symbolic
                .factorize_numeric_lu_scratch::<f64>(par, Default::default())
                .size_bytes()
        };
        crate::size::factors("LU", n, 0, scratch(Par::Seq).max(scratch(par_of(2))))?;
        let factor_scratch = MemBuffer::new(
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        );
        let solve_scratch = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        Ok(SparseLu {
            pattern,
            symbolic,
            numeric: NumericLu::new(),
            factored: false,
            par: Par::Seq,
            factor_scratch,
            solve_scratch,
            stats: LuStats {
                symbolic_s: t.elapsed().as_secs_f64(),
                ..Default::default()
            },
        })
    }

    /// With `threads` for the factorizations and solves ([`factor_threads`]).
    pub fn with_threads(mut self, threads: usize) -> SparseLu {
        self.par = par_of(threads);
        self.factor_scratch = MemBuffer::new(
            self.symbolic
                .factorize_numeric_lu_scratch::<f64>(self.par, Default::default()),
        );
        self.solve_scratch =
            MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, self.par));
        self
    }

    /// Numeric factorization of `a` (same pattern); fails on a singular matrix.
    pub fn factor(&mut self, a: &SparseMatrix) -> Result<(), Error> {
        assert!(Arc::ptr_eq(&a.pattern, &self.pattern) || *a.pattern == *self.pattern);
        check_matrix(a)?;
        let t = Instant::now();
        let sym = structure(&self.pattern);
        let mat = SparseColMatRef::new(sym, &a.values);
        self.factored = false;
        self.symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                mat,
                self.par,
                MemStack::new(&mut self.factor_scratch),
                Default::default(),
            )
            .map_err(|e| {
                Error::new(format!("LU factorization failed (singular matrix?): {e:?}"))
            })?;
        self.factored = true;
        self.stats.factor_s += t.elapsed().as_secs_f64();
        self.stats.factorizations += 1;
        Ok(())
    }

    /// Solve `A x = b` in place with the last factorization.
    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<(), Error> {
        if !self.factored {
            return Err(Error::new("solve before a successful factorization"));
        }
        let t = Instant::now();
        let n = self.pattern.n;
        let rhs = MatMut::from_column_major_slice_mut(b, n, 1);
        LuRef::new_unchecked(&self.symbolic, &self.numeric).solve_transpose_in_place_with_conj(
            Conj::No,
            rhs,
            self.par,
            MemStack::new(&mut self.solve_scratch),
        );
        self.stats.solve_s += t.elapsed().as_secs_f64();
        self.stats.solves += 1;
        check_solution(b)
    }

    /// Solve `A X = B` in place for `columns` right-hand sides at once (`b` column-major,
    /// `n × columns`) with the last factorization: one pass through the factors for all
    /// of them, the supernodes' dense blocks applied to every column together (an
    /// interface compliance's columns).
    pub fn solve_columns_in_place(&mut self, b: &mut [f64], columns: usize) -> Result<(), Error> {
        if !self.factored {
            return Err(Error::new("solve before a successful factorization"));
        }
        let n = self.pattern.n;
        if b.len() != n * columns {
            return Err(Error::new(format!(
                "solve: {} values for {columns} columns of {n}",
                b.len()
            )));
        }
        let t = Instant::now();
        let mut scratch = MemBuffer::new(
            self.symbolic
                .solve_in_place_scratch::<f64>(columns, self.par),
        );
        let rhs = MatMut::from_column_major_slice_mut(b, n, columns);
        LuRef::new_unchecked(&self.symbolic, &self.numeric).solve_transpose_in_place_with_conj(
            Conj::No,
            rhs,
            self.par,
            MemStack::new(&mut scratch),
        );
        self.stats.solve_s += t.elapsed().as_secs_f64();
        self.stats.solves += columns;
        check_solution(b)
    }
}

/// Supernodal LDLᵀ of a symmetric (quasi-definite) matrix on a [`Pattern`], with AMD
/// ordering computed once per pattern. Saddle-point matrices are factored without
/// pivoting: `signs` gives the expected sign of each pivot (+1 velocity, −1 pressure) and
/// pivots of the wrong sign or below `1e-13 ·` scale are regularized (faer's dynamic
/// regularization), on the equilibrated matrix `S A S` ([`equilibrate`]). Much cheaper than the LU, whose fill is that of
/// AᵀA: 0.28 s against 4.6 s for the Q2P1 Stokes matrix with 16 787 DOFs on this machine.
pub struct SymmetricLdlt {
    pattern: Arc<Pattern>,
    symbolic: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
    values: Vec<f64>,
    /// the symmetric equilibration `S A S` that is factored (S diagonal, [`equilibrate`])
    scaling: Vec<f64>,
    scaled: Vec<f64>,
    factored: bool,
    /// the factorization's and the solves' threads ([`SymmetricLdlt::with_threads`])
    par: Par,
    factor_scratch: MemBuffer,
    solve_scratch: MemBuffer,
    pub stats: LuStats,
}

/// A symmetric diagonal scaling `S` for a saddle-point matrix: `1/sqrt|a_ii|` on rows
/// with a diagonal (velocities, displacements, constrained rows), and on rows without
/// one (the pressures' zero block) the inverse of the row's largest scaled entry, so
/// that both blocks of `S A S` have entries near 1. The factorization, its
/// regularization thresholds and its pivots then do not depend on the units of the
/// unknowns — a fluid whose momentum entries are 10⁻¹⁰ beside the unit-free pressure
/// coupling ∫ q div v, a Dirichlet row's unit diagonal beside stiffnesses of 10⁹.
fn equilibrate(a: &SparseMatrix) -> Vec<f64> {
    let p = &*a.pattern;
    let diag = |i: usize| p.find(i, i).map_or(0.0, |k| a.values[k].abs());
    let mut s: Vec<f64> = (0..p.n)
        .map(|i| match diag(i) {
            d if d > 0.0 && d.is_finite() => 1.0 / d.sqrt(),
            _ => 0.0,
        })
        .collect();
    for i in 0..p.n {
        if s[i] == 0.0 {
            let m = (p.row_ptr[i]..p.row_ptr[i + 1])
                .map(|k| (a.values[k] * s[p.col_idx[k]]).abs())
                .fold(0.0, f64::max);
            s[i] = if m > 0.0 && m.is_finite() {
                1.0 / m
            } else {
                1.0
            };
        }
    }
    s
}

impl SymmetricLdlt {
    pub fn new(pattern: Arc<Pattern>) -> Result<SymmetricLdlt, Error> {
        use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, SymmetricOrdering};
        set_sequential();
        let t = Instant::now();
        let n = pattern.n;
        let sym = structure(&pattern);
        let symbolic = factorize_symbolic_cholesky(
            sym,
            faer::Side::Upper,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| Error::new(format!("symbolic LDLT of a {n}x{n} pattern failed: {e:?}")))?;
        // the factor and the largest workspace the factorization may ask (two threads
        // need more), refused by name before anything is allocated
        let scratch = |par| {
            symbolic
                .factorize_numeric_ldlt_scratch::<f64>(par, Default::default())
                .size_bytes()
        };
        let workspace = scratch(Par::Seq).max(scratch(par_of(2)));
        crate::size::factors("LDLT", n, symbolic.len_val(), workspace)?;
        let factor_scratch = MemBuffer::new(
            symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
        );
        let solve_scratch = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        Ok(SymmetricLdlt {
            par: Par::Seq,
            values: vec![0.0; symbolic.len_val()],
            scaling: vec![1.0; n],
            scaled: vec![0.0; pattern.nnz()],
            pattern,
            symbolic,
            factored: false,
            factor_scratch,
            solve_scratch,
            stats: LuStats {
                symbolic_s: t.elapsed().as_secs_f64(),
                ..Default::default()
            },
        })
    }

    /// With `threads` for the factorizations and solves ([`factor_threads`]).
    pub fn with_threads(mut self, threads: usize) -> SymmetricLdlt {
        self.par = par_of(threads);
        self.factor_scratch = MemBuffer::new(
            self.symbolic
                .factorize_numeric_ldlt_scratch::<f64>(self.par, Default::default()),
        );
        self.solve_scratch =
            MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, self.par));
        self
    }

    /// The entries of the factor (its fill), known from the symbolic analysis.
    pub fn factor_entries(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Factor the symmetric matrix `a` (only its lower triangle, equivalently the upper
    /// triangle of the CSC transpose, is read).
    pub fn factor(&mut self, a: &SparseMatrix, signs: &[i8]) -> Result<(), Error> {
        use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
        check_matrix(a)?;
        let t = Instant::now();
        let sym = structure(&self.pattern);
        // factor the equilibrated S A S: regularization thresholds relative to its
        // unit-sized entries mean the same in any units
        self.scaling = equilibrate(a);
        let (p, sc) = (&*a.pattern, &self.scaling);
        for i in 0..p.n {
            for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                self.scaled[k] = sc[i] * a.values[k] * sc[p.col_idx[k]];
            }
        }
        let scale = self.scaled.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        self.factored = false;
        self.symbolic
            .factorize_numeric_ldlt(
                &mut self.values,
                SparseColMatRef::new(sym, &self.scaled),
                faer::Side::Upper,
                LdltRegularization {
                    dynamic_regularization_signs: Some(signs),
                    dynamic_regularization_delta: 1e-10 * scale,
                    dynamic_regularization_epsilon: 1e-13 * scale,
                },
                self.par,
                MemStack::new(&mut self.factor_scratch),
                Default::default(),
            )
            .map_err(|e| Error::new(format!("LDLT factorization failed: {e:?}")))?;
        self.factored = true;
        self.stats.factor_s += t.elapsed().as_secs_f64();
        self.stats.factorizations += 1;
        Ok(())
    }

    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<(), Error> {
        use faer::sparse::linalg::cholesky::LdltRef;
        if !self.factored {
            return Err(Error::new("solve before a successful factorization"));
        }
        let t = Instant::now();
        let n = self.pattern.n;
        // A x = b as (S A S)(S⁻¹ x) = S b
        for (bi, si) in b.iter_mut().zip(&self.scaling) {
            *bi *= si;
        }
        let rhs = MatMut::from_column_major_slice_mut(b, n, 1);
        LdltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            self.par,
            MemStack::new(&mut self.solve_scratch),
        );
        for (bi, si) in b.iter_mut().zip(&self.scaling) {
            *bi *= si;
        }
        self.stats.solve_s += t.elapsed().as_secs_f64();
        self.stats.solves += 1;
        check_solution(b)
    }
}

/// Supernodal LU of a matrix on a structurally symmetric [`Pattern`] with the fill of
/// its symmetric part: the AMD ordering with each pressure moved behind its velocities
/// ([`Supernodes::of`]), the supernodes of the Cholesky factor of that pattern (faer's
/// symbolic analysis), `L` on that pattern and `U` on its transpose, row pivoting only
/// inside each supernode's diagonal block (restricted pivoting, as in PARDISO). A pivot
/// still below `1e-13 ·` its column's largest entry is perturbed to `±1e-10 ·` that
/// entry (the sign of the DOF's expected pivot: −1 on a saddle point's pressures, as in
/// the [`SymmetricLdlt`]; static pivoting, as in SuperLU_DIST), its supernode merged into
/// its parent and the matrix factored again ([`SymmetricPatternLu::factor`]); what is
/// still perturbed after that is refined in each solve (at most [`REFINEMENTS`] steps,
/// while each halves the residual) and a solve whose residual stays above
/// [`REFINED_RESIDUAL`] is an error. A column without any entry is an error too. It runs on
/// one thread (`scene.threads` does not apply); `stats.factorizations` counts every pass. All on the equilibrated matrix `R A C` ([`ruiz`]).
///
/// Its fill is that of `A + Aᵀ`, where [`SparseLu`]'s partial pivoting is bounded by that
/// of `AᵀA`. Measured on the Q2P1 channel of 57 090 DOFs (160 × 32 quadrilaterals, the
/// Jacobian at Re 1000, dev profile, this machine): one factorization 0.61 s against
/// 2.46 s, one solve 44 ms against 77 ms, the solutions equal to 9e-14 (relative);
/// 15.9 million entries in `L` and `U`.
pub struct SymmetricPatternLu {
    pattern: Arc<Pattern>,
    /// `perm[new] = old`, `inv[old] = new` (AMD)
    perm: Vec<usize>,
    inv: Vec<usize>,
    /// supernode `s` holds the columns `begin[s]..begin[s + 1]` (new numbering)
    begin: Vec<usize>,
    /// each supernode's rows below its diagonal block (new numbering, ascending)
    rows: Vec<Vec<usize>>,
    /// the supernode of each column
    sup_of: Vec<usize>,
    /// offset of supernode `s`'s `[D; L21]` block, `(ns + r) × ns` column-major (the
    /// diagonal block packs `L11` (unit lower) and `U11`)
    l_off: Vec<usize>,
    /// offset of supernode `s`'s `U12` block, `ns × r` column-major
    u_off: Vec<usize>,
    l: Vec<f64>,
    u: Vec<f64>,
    /// the row swaps of each supernode's diagonal block, local indices (LAPACK's ipiv)
    piv: Vec<usize>,
    /// where each CSR entry goes: `< l.len()` into `l`, else into `u`
    target: Vec<usize>,
    /// the equilibration `R A C` that is factored ([`ruiz`]): `R`, `C`
    row_scaling: Vec<f64>,
    scaling: Vec<f64>,
    /// the equilibrated matrix, for the refinement of solves after perturbed pivots
    scaled: Vec<f64>,
    /// the perturbed pivots of the last factorization
    pub perturbed: usize,
    /// the supernodes with a perturbed pivot in the last factorization
    perturbed_in: Vec<usize>,
    /// each supernode's topmost member among faer's ([`Supernodes::merged`])
    roots: Vec<usize>,
    supernodes: Supernodes,
    /// faer's supernodes merged into their parents after perturbed pivots
    merge: Vec<bool>,
    factored: bool,
    work: Vec<f64>,
    pub stats: LuStats,
}

/// Ruiz's equilibration: diagonal `R`, `C` such that every row and every column of
/// `R A C` has its largest entry near 1 (five sweeps of `1/√` of the rows' and the
/// columns' largest entries); `scaled` gets the values of `R A C`. Unlike the symmetric
/// [`equilibrate`], it does not assume the diagonal to be the row's size: a constrained
/// row's unit diagonal beside stiffnesses of 10¹⁵, a penalty row.
fn ruiz(a: &SparseMatrix, scaled: &mut Vec<f64>) -> (Vec<f64>, Vec<f64>) {
    let p = &*a.pattern;
    let (mut r, mut c) = (vec![1.0; p.n], vec![1.0; p.n]);
    scaled.clear();
    scaled.extend_from_slice(&a.values);
    let (mut rmax, mut cmax) = (vec![0.0f64; p.n], vec![0.0f64; p.n]);
    for _ in 0..5 {
        rmax.fill(0.0);
        cmax.fill(0.0);
        for i in 0..p.n {
            for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                let v = scaled[k].abs();
                rmax[i] = rmax[i].max(v);
                cmax[p.col_idx[k]] = cmax[p.col_idx[k]].max(v);
            }
        }
        let factor = |m: f64| if m > 0.0 { 1.0 / m.sqrt() } else { 1.0 };
        for i in 0..p.n {
            let (fr, fc) = (factor(rmax[i]), factor(cmax[i]));
            r[i] *= fr;
            rmax[i] = fr;
            c[i] *= fc;
            cmax[i] = fc;
        }
        for i in 0..p.n {
            for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                scaled[k] *= rmax[i] * cmax[p.col_idx[k]];
            }
        }
    }
    (r, c)
}

/// The largest residual (relative to the right-hand side's largest entry, equilibrated)
/// a [`SymmetricPatternLu`] solve after perturbed pivots may leave.
pub const REFINED_RESIDUAL: f64 = 1e-8;

/// The most re-analyses of a [`SymmetricPatternLu`] factorization with perturbed pivots.
pub const MERGE_PASSES: usize = 2;

/// The most refinement steps of a [`SymmetricPatternLu`] solve after perturbed pivots.
pub const REFINEMENTS: usize = 4;

/// Columns factored at a time in a supernode's diagonal block.
const PANEL: usize = 32;

/// Dense LU with partial pivoting of the `ns × ns` block `d` (column-major, leading
/// dimension `ld`); a pivot of column `k` below `1e-13 · size(k)` becomes
/// `± 1e-10 · size(k)` (the sign of `sign(row)`). Returns the perturbed pivots; `piv[k]`
/// is the row swapped with row `k`; `Err(k)` for a column `k` without any entry
/// (`size(k) = 0`: a structurally singular matrix).
fn dense_lu(
    d: &mut [f64],
    ns: usize,
    ld: usize,
    piv: &mut [usize],
    size: impl Fn(usize) -> f64,
    sign: impl Fn(usize) -> f64,
    order: &mut [usize],
) -> Result<usize, usize> {
    use faer::linalg::matmul::matmul;
    use faer::linalg::triangular_solve::solve_unit_lower_triangular_in_place;
    use faer::{Accum, MatRef};
    let mut perturbed = 0;
    for (k, o) in order.iter_mut().enumerate() {
        *o = k;
    }
    let mut k0 = 0;
    while k0 < ns {
        let kb = PANEL.min(ns - k0);
        for k in k0..k0 + kb {
            let (mut p, mut m) = (k, d[k + k * ld].abs());
            for i in k + 1..ns {
                let v = d[i + k * ld].abs();
                if v > m {
                    (p, m) = (i, v);
                }
            }
            piv[k] = p;
            if p != k {
                for j in 0..ns {
                    d.swap(k + j * ld, p + j * ld);
                }
                order.swap(k, p);
            }
            if !(size(k) > 0.0) {
                return Err(k);
            }
            if m < 1e-13 * size(k) {
                d[k + k * ld] = sign(order[k]) * 1e-10 * size(k);
                perturbed += 1;
            }
            let pivot = d[k + k * ld];
            for i in k + 1..ns {
                d[i + k * ld] /= pivot;
            }
            for j in k + 1..k0 + kb {
                let ukj = d[k + j * ld];
                if ukj != 0.0 {
                    for i in k + 1..ns {
                        d[i + j * ld] -= d[i + k * ld] * ukj;
                    }
                }
            }
        }
        let k1 = k0 + kb;
        if k1 < ns {
            let (left, right) = d.split_at_mut(k1 * ld);
            let panel = MatRef::from_column_major_slice_with_stride(&left[k0 * ld..], ld, kb, ld);
            let mut rest = MatMut::from_column_major_slice_with_stride_mut(right, ld, ns - k1, ld);
            solve_unit_lower_triangular_in_place(
                panel.subrows(k0, kb),
                rest.rb_mut().subrows_mut(k0, kb),
                Par::Seq,
            );
            let (top, mut trailing) = rest.subrows_mut(k0, ns - k0).split_at_row_mut(kb);
            matmul(
                trailing.rb_mut().subrows_mut(0, ns - k1),
                Accum::Add,
                panel.subrows(k1, ns - k1),
                top.rb(),
                -1.0,
                Par::Seq,
            );
        }
        k0 = k1;
    }
    Ok(perturbed)
}

/// faer's supernodes of the AMD-ordered pattern: the order (`perm[q]` the DOF at place
/// `q`), the supernodes' first places (and `n`), their rows below the diagonal block.
#[derive(Clone)]
struct Supernodes {
    perm: Vec<usize>,
    begin: Vec<usize>,
    rows: Vec<Vec<usize>>,
}

impl Supernodes {
    /// With `signs`, each pressure (−1) is placed right after the last of its
    /// velocities (+1) in the AMD order, so that it is eliminated after all of them: its
    /// pivot is then that of the Schur complement `−B K⁻¹ Bᵀ`, not the zero of the
    /// pressure block (AMD, by degree, would take a Q2P1 cell's pressures first).
    fn of(pattern: &Pattern, signs: Option<&[i8]>) -> Result<Supernodes, Error> {
        use faer::perm::PermRef;
        use faer::sparse::linalg::cholesky::{
            factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholeskyRaw,
            SymmetricOrdering,
        };
        use faer::sparse::linalg::SupernodalThreshold;
        let n = pattern.n;
        if n == 0 {
            return Ok(Supernodes {
                perm: Vec::new(),
                begin: vec![0],
                rows: Vec::new(),
            });
        }
        let params = || CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let failed = |e: faer::sparse::FaerError| {
            Error::new(format!("symbolic LU of a {n}x{n} pattern failed: {e:?}"))
        };
        let amd = factorize_symbolic_cholesky(
            structure(pattern),
            faer::Side::Upper,
            SymmetricOrdering::Amd,
            params(),
        )
        .map_err(failed)?;
        let symbolic = match (signs, amd.perm()) {
            (Some(sg), Some(p)) if sg.iter().any(|&v| v < 0) => {
                let (fwd, inv) = p.arrays();
                // a pressure's place: after its last velocity (its own without any)
                let key = |i: usize| -> (usize, usize) {
                    if sg[i] >= 0 {
                        return (inv[i], 0);
                    }
                    let last = pattern
                        .row(i)
                        .iter()
                        .filter(|&&j| sg[j] >= 0)
                        .map(|&j| inv[j])
                        .max();
                    (last.unwrap_or(inv[i]), 1 + inv[i])
                };
                let mut order: Vec<usize> = fwd.to_vec();
                order.sort_by_key(|&i| key(i));
                let mut order_inv = vec![0; n];
                for (new, &i) in order.iter().enumerate() {
                    order_inv[i] = new;
                }
                factorize_symbolic_cholesky(
                    structure(pattern),
                    faer::Side::Upper,
                    SymmetricOrdering::Custom(PermRef::new_checked(&order, &order_inv, n)),
                    params(),
                )
                .map_err(failed)?
            }
            _ => amd,
        };
        let perm = match symbolic.perm() {
            Some(p) => p.arrays().0.to_vec(),
            None => (0..n).collect(),
        };
        let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() else {
            return Err(Error::new("symbolic LU: faer gave no supernodal structure"));
        };
        let mut begin: Vec<usize> = sn.supernode_begin().to_vec();
        begin.push(n);
        let rows = (0..sn.n_supernodes())
            .map(|s| sn.supernode(s).pattern().to_vec())
            .collect();
        Ok(Supernodes { perm, begin, rows })
    }

    /// Each supernode that `merge` marks (a perturbed pivot in an earlier factorization)
    /// merged into its parent (the supernode of its first row). The merged supernodes
    /// are ordered by their topmost member (a topological order of the elimination tree:
    /// the fill is unchanged but for the merged blocks' zeros). Returns the order, the
    /// merged supernodes' first places, their rows, their topmost members.
    fn merged(&self, merge: &[bool]) -> (Vec<usize>, Vec<usize>, Vec<Vec<usize>>, Vec<usize>) {
        let count = self.rows.len();
        let n = self.perm.len();
        let mut sup_of = vec![0; n];
        for s in 0..count {
            sup_of[self.begin[s]..self.begin[s + 1]].fill(s);
        }
        // into[s]: the supernode s was merged into (itself if none)
        let mut into: Vec<usize> = (0..count).collect();
        for s in 0..count {
            if let Some(&first) = self.rows[s].first() {
                if merge[s] {
                    into[s] = sup_of[first];
                }
            }
        }
        // the root of each supernode's group, members in ascending order
        let mut root: Vec<usize> = (0..count).collect();
        for s in (0..count).rev() {
            root[s] = if into[s] == s { s } else { root[into[s]] };
        }
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); count];
        for s in 0..count {
            members[root[s]].push(s);
        }
        let mut order = Vec::with_capacity(n);
        let mut begin = Vec::new();
        let mut roots = Vec::new();
        for g in 0..count {
            if root[g] != g {
                continue;
            }
            begin.push(order.len());
            roots.push(g);
            for &m in &members[g] {
                order.extend(self.begin[m]..self.begin[m + 1]);
            }
        }
        begin.push(n);
        let mut place = vec![0; n];
        for (new, &q) in order.iter().enumerate() {
            place[q] = new;
        }
        let rows = roots
            .iter()
            .map(|&g| {
                let mut r: Vec<usize> = self.rows[g].iter().map(|&q| place[q]).collect();
                r.sort_unstable();
                r
            })
            .collect();
        let perm = order.iter().map(|&q| self.perm[q]).collect();
        (perm, begin, rows, roots)
    }
}

impl SymmetricPatternLu {
    /// The symbolic analysis of `pattern` (structurally symmetric): the ordering and the
    /// supernodes ([`Supernodes::of`]; merged later where a factorization needs it,
    /// [`SymmetricPatternLu::factor`]), and where each of the pattern's entries goes in the
    /// factors. `signs`: +1 on
    /// velocities, −1 on pressures (or none).
    pub fn new(pattern: Arc<Pattern>, signs: Option<&[i8]>) -> Result<SymmetricPatternLu, Error> {
        set_sequential();
        let t = Instant::now();
        let supernodes = Supernodes::of(&pattern, signs)?;
        let merge = vec![false; supernodes.rows.len()];
        let mut lu = SymmetricPatternLu::with_supernodes(pattern, supernodes, merge)?;
        lu.stats.symbolic_s = t.elapsed().as_secs_f64();
        Ok(lu)
    }

    fn with_supernodes(
        pattern: Arc<Pattern>,
        supernodes: Supernodes,
        merge: Vec<bool>,
    ) -> Result<SymmetricPatternLu, Error> {
        let n = pattern.n;
        let (perm, begin, rows, roots) = supernodes.merged(&merge);
        let mut inv = vec![0; n];
        for (new, &old) in perm.iter().enumerate() {
            inv[old] = new;
        }
        let ns_count = rows.len();
        let mut sup_of = vec![0; n];
        let (mut l_off, mut u_off) = (Vec::with_capacity(ns_count), Vec::with_capacity(ns_count));
        let (mut ll, mut ul) = (0, 0);
        for s in 0..ns_count {
            let ns = begin[s + 1] - begin[s];
            let r = rows[s].len();
            sup_of[begin[s]..begin[s + 1]].fill(s);
            l_off.push(ll);
            u_off.push(ul);
            ll += (ns + r) * ns;
            ul += r * ns;
        }
        crate::size::factors("restricted LU", n, ll + ul, 0)?;
        let position = |s: usize, row: usize| -> Option<usize> {
            let (b, e) = (begin[s], begin[s + 1]);
            if row < b {
                None
            } else if row < e {
                Some(row - b)
            } else {
                rows[s].binary_search(&row).ok().map(|k| e - b + k)
            }
        };
        let mut target = vec![0; pattern.nnz()];
        for i in 0..n {
            for k in pattern.row_ptr[i]..pattern.row_ptr[i + 1] {
                let (pi, pj) = (inv[i], inv[pattern.col_idx[k]]);
                let (s, lo, hi) = (sup_of[pi.min(pj)], pi.min(pj), pi.max(pj));
                let (b, ns) = (begin[s], begin[s + 1] - begin[s]);
                let ld = ns + rows[s].len();
                let local = position(s, hi).ok_or_else(|| {
                    Error::new(format!(
                        "symbolic LU: entry ({i}, {}) outside the factor's pattern",
                        pattern.col_idx[k]
                    ))
                })?;
                target[k] = if pi >= pj || local < ns {
                    // L (or the diagonal block): row `pi`, column `pj`
                    let (row, col) = if pi >= pj {
                        (local, lo - b)
                    } else {
                        (pi - b, pj - b)
                    };
                    l_off[s] + col * ld + row
                } else {
                    // U12: row `lo`, column `hi` of the pattern
                    ll + u_off[s] + (local - ns) * ns + (lo - b)
                };
            }
        }
        Ok(SymmetricPatternLu {
            pattern,
            perm,
            inv,
            begin,
            rows,
            sup_of,
            l_off,
            u_off,
            l: vec![0.0; ll],
            u: vec![0.0; ul],
            piv: vec![0; n],
            target,
            row_scaling: vec![1.0; n],
            scaling: vec![1.0; n],
            scaled: Vec::new(),
            perturbed: 0,
            perturbed_in: Vec::new(),
            roots,
            supernodes,
            merge,
            factored: false,
            work: Vec::new(),
            stats: LuStats::default(),
        })
    }

    /// The entries of `L` and `U` (their fill), known from the symbolic analysis.
    pub fn factor_entries(&self) -> usize {
        self.l.len() + self.u.len()
    }

    /// Factor `a` (on the pattern); `signs` (+1, −1 per DOF, or none: +1) sets the sign
    /// of a perturbed pivot. A supernode with a perturbed pivot is merged into its parent
    /// and the matrix factored again (at most [`MERGE_PASSES`] times; the merges are kept
    /// for the later factorizations).
    pub fn factor(&mut self, a: &SparseMatrix, signs: Option<&[i8]>) -> Result<(), Error> {
        for pass in 0..=MERGE_PASSES {
            self.factor_once(a, signs)?;
            if self.perturbed == 0 || pass == MERGE_PASSES {
                break;
            }
            let mut merge = self.merge.clone();
            for &s in &self.perturbed_in {
                let g = self.roots[s];
                if !self.supernodes.rows[g].is_empty() {
                    merge[g] = true;
                }
            }
            if merge == self.merge {
                break;
            }
            let t = Instant::now();
            let supernodes = self.supernodes.clone();
            let stats = self.stats;
            *self = SymmetricPatternLu::with_supernodes(self.pattern.clone(), supernodes, merge)?;
            self.stats = stats;
            self.stats.symbolic_s += t.elapsed().as_secs_f64();
        }
        Ok(())
    }

    fn factor_once(&mut self, a: &SparseMatrix, signs: Option<&[i8]>) -> Result<(), Error> {
        use faer::linalg::matmul::matmul;
        use faer::linalg::triangular_solve::{
            solve_lower_triangular_in_place, solve_unit_lower_triangular_in_place,
        };
        use faer::{Accum, MatRef};
        assert!(Arc::ptr_eq(&a.pattern, &self.pattern) || *a.pattern == *self.pattern);
        check_matrix(a)?;
        let t = Instant::now();
        self.factored = false;
        let p = &*self.pattern;
        (self.row_scaling, self.scaling) = ruiz(a, &mut self.scaled);
        // each column's largest entry: a pivot's size before the elimination
        let mut column = vec![0.0f64; p.n];
        for (k, &j) in p.col_idx.iter().enumerate() {
            column[j] = column[j].max(self.scaled[k].abs());
        }
        self.l.fill(0.0);
        self.u.fill(0.0);
        let ll = self.l.len();
        for (k, &t) in self.target.iter().enumerate() {
            if t < ll {
                self.l[t] += self.scaled[k];
            } else {
                self.u[t - ll] += self.scaled[k];
            }
        }
        let mut perturbed = 0;
        self.perturbed_in.clear();
        let mut order = Vec::new();
        let mut loc: Vec<usize> = Vec::new();
        for s in 0..self.rows.len() {
            let (b, e) = (self.begin[s], self.begin[s + 1]);
            let (ns, r) = (e - b, self.rows[s].len());
            let ld = ns + r;
            let lblock = &mut self.l[self.l_off[s]..self.l_off[s] + ld * ns];
            let ublock = &mut self.u[self.u_off[s]..self.u_off[s] + r * ns];
            order.resize(ns, 0);
            let perm = &self.perm;
            let before = perturbed;
            perturbed += dense_lu(
                lblock,
                ns,
                ld,
                &mut self.piv[b..e],
                |k| column[perm[b + k]],
                |k| match signs {
                    Some(sg) if sg[perm[b + k]] < 0 => -1.0,
                    _ => 1.0,
                },
                &mut order,
            )
            .map_err(|k| {
                Error::new(format!(
                    "LU factorization: DOF {} has no entry in its column (singular matrix)",
                    perm[b + k]
                ))
            })?;
            if perturbed > before {
                self.perturbed_in.push(s);
            }
            if r == 0 {
                continue;
            }
            // the same row swaps on U12
            for k in 0..ns {
                let pk = self.piv[b + k];
                if pk != k {
                    for i in 0..r {
                        ublock.swap(k + i * ns, pk + i * ns);
                    }
                }
            }
            let mut lm = MatMut::from_column_major_slice_mut(lblock, ld, ns);
            let (d, l21) = lm.rb_mut().split_at_row_mut(ns);
            let d = d.rb();
            // L21 U11 = A21, L11 U12 = A12
            solve_lower_triangular_in_place(d.transpose(), l21.transpose_mut(), Par::Seq);
            let u12 = MatMut::from_column_major_slice_mut(ublock, ns, r);
            solve_unit_lower_triangular_in_place(d, u12, Par::Seq);
            // the Schur update S = L21 U12, scattered into the ancestors
            self.work.resize(r * r, 0.0);
            let lblock = &self.l[self.l_off[s]..self.l_off[s] + ld * ns];
            let l21 = MatRef::from_column_major_slice_with_stride(&lblock[ns..], r, ns, ld);
            let u12 = MatRef::from_column_major_slice(
                &self.u[self.u_off[s]..self.u_off[s] + r * ns],
                ns,
                r,
            );
            matmul(
                MatMut::from_column_major_slice_mut(&mut self.work, r, r),
                Accum::Replace,
                l21,
                u12,
                1.0,
                Par::Seq,
            );
            self.scatter_schur(s, &mut loc);
        }
        self.perturbed = perturbed;
        self.factored = true;
        self.stats.factor_s += t.elapsed().as_secs_f64();
        self.stats.factorizations += 1;
        Ok(())
    }

    /// Subtract supernode `s`'s Schur update `S = L21 U12` (in `self.work`, `r × r`) from
    /// its ancestors: per target supernode the columns of `S` in it, `L` below and on its
    /// diagonal block, `U12` to the right (`loc`: scratch for the rows' places).
    fn scatter_schur(&mut self, s: usize, loc: &mut Vec<usize>) {
        let r = self.rows[s].len();
        let rs = &self.rows[s];
        let work = &self.work;
        let mut j0 = 0;
        while j0 < r {
            let tsn = self.sup_of[rs[j0]];
            let (bt, et) = (self.begin[tsn], self.begin[tsn + 1]);
            let nst = et - bt;
            let rt = &self.rows[tsn];
            let ldt = nst + rt.len();
            let mut j1 = j0;
            while j1 < r && rs[j1] < et {
                j1 += 1;
            }
            // the rows' places in the target: its columns, then its pattern
            loc.clear();
            let mut q = 0;
            for &g in &rs[j0..] {
                if g < et {
                    loc.push(g - bt);
                } else {
                    while rt[q] < g {
                        q += 1;
                    }
                    debug_assert_eq!(rt[q], g, "a row outside the target's pattern");
                    loc.push(nst + q);
                }
            }
            let (lt_off, ut_off) = (self.l_off[tsn], self.u_off[tsn]);
            for j in j0..j1 {
                let c = rs[j] - bt;
                let lcol = &mut self.l[lt_off + c * ldt..lt_off + (c + 1) * ldt];
                let scol = &work[j * r..(j + 1) * r];
                for (i, &li) in (j0..r).zip(loc.iter()) {
                    lcol[li] -= scol[i];
                }
            }
            // U12 of the target, row by row of S (both contiguous in j)
            for (i, &li) in (j1..r).zip(&loc[j1 - j0..]) {
                let urow = &mut self.u[ut_off + (li - nst) * nst..ut_off + (li - nst + 1) * nst];
                let srow = &work[i * r..(i + 1) * r];
                for j in j0..j1 {
                    urow[rs[j] - bt] -= srow[j];
                }
            }
            j0 = j1;
        }
    }

    /// `y ← (R A C)⁻¹ y` in the new numbering, with the factors.
    fn solve_permuted(&self, y: &mut [f64], work: &mut Vec<f64>) {
        let block = |s: usize| {
            let ns = self.begin[s + 1] - self.begin[s];
            let r = self.rows[s].len();
            (ns, r, &self.l[self.l_off[s]..self.l_off[s] + (ns + r) * ns])
        };
        // L z = P y: per supernode its row swaps, L11, then L21's update of the rows
        // below (gathered in `work`, contiguous column by column, scattered once)
        for s in 0..self.rows.len() {
            let b = self.begin[s];
            let (ns, r, lb) = block(s);
            let ld = ns + r;
            for k in 0..ns {
                y.swap(b + k, b + self.piv[b + k]);
            }
            work.clear();
            work.resize(r, 0.0);
            let yb = &mut y[b..b + ns];
            for k in 0..ns {
                let yk = yb[k];
                if yk != 0.0 {
                    let col = &lb[k * ld..(k + 1) * ld];
                    for (yi, li) in yb[k + 1..].iter_mut().zip(&col[k + 1..ns]) {
                        *yi -= li * yk;
                    }
                    for (w, li) in work.iter_mut().zip(&col[ns..]) {
                        *w += li * yk;
                    }
                }
            }
            for (&g, w) in self.rows[s].iter().zip(work.iter()) {
                y[g] -= w;
            }
        }
        // U x = z: per supernode, last first, U12's part from the rows below (gathered),
        // then U11
        for s in (0..self.rows.len()).rev() {
            let b = self.begin[s];
            let (ns, r, lb) = block(s);
            let ld = ns + r;
            let u12 = &self.u[self.u_off[s]..self.u_off[s] + r * ns];
            work.clear();
            work.extend(self.rows[s].iter().map(|&g| y[g]));
            let yb = &mut y[b..b + ns];
            for (i, &xi) in work.iter().enumerate() {
                if xi != 0.0 {
                    for (yc, uc) in yb.iter_mut().zip(&u12[i * ns..(i + 1) * ns]) {
                        *yc -= uc * xi;
                    }
                }
            }
            for k in (0..ns).rev() {
                let col = &lb[k * ld..k * ld + k + 1];
                yb[k] /= col[k];
                let yk = yb[k];
                for (yi, ui) in yb[..k].iter_mut().zip(&col[..k]) {
                    *yi -= ui * yk;
                }
            }
        }
    }

    /// Solve `A x = b` in place with the last factorization (refined after perturbed
    /// pivots).
    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<(), Error> {
        if !self.factored {
            return Err(Error::new("solve before a successful factorization"));
        }
        let t = Instant::now();
        let n = self.pattern.n;
        // (R A C) z = R b, x = C z; in the new numbering
        let rhs: Vec<f64> = (0..n)
            .map(|i| self.row_scaling[self.perm[i]] * b[self.perm[i]])
            .collect();
        let mut z = rhs.clone();
        let mut work = Vec::new();
        self.solve_permuted(&mut z, &mut work);
        if self.perturbed > 0 {
            let p = &*self.pattern;
            let residual = |z: &[f64], out: &mut [f64]| -> f64 {
                // out = rhs − (R A C) z, in the new numbering
                let mut norm = 0.0f64;
                for inew in 0..n {
                    let i = self.perm[inew];
                    let mut acc = rhs[inew];
                    for k in p.row_ptr[i]..p.row_ptr[i + 1] {
                        acc -= self.scaled[k] * z[self.inv[p.col_idx[k]]];
                    }
                    out[inew] = acc;
                    norm = norm.max(acc.abs());
                }
                norm
            };
            let mut d = vec![0.0; n];
            let mut last = residual(&z, &mut d);
            for _ in 0..REFINEMENTS {
                if last == 0.0 {
                    break;
                }
                self.solve_permuted(&mut d, &mut work);
                let trial: Vec<f64> = z.iter().zip(&d).map(|(a, b)| a + b).collect();
                let now = residual(&trial, &mut d);
                if !(now < 0.5 * last) {
                    if now < last {
                        z = trial;
                        last = now;
                    }
                    break;
                }
                z = trial;
                last = now;
            }
            // a perturbed factorization whose refined solve still misses: an error, not
            // a result
            let size = rhs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if !(last <= REFINED_RESIDUAL * size) {
                return Err(Error::new(format!(
                    "linear solve: residual {last:.2e} of a right-hand side of {size:.2e} after \
                     {} perturbed pivots and their refinement (singular or ill-conditioned matrix)",
                    self.perturbed
                )));
            }
        }
        for inew in 0..n {
            let i = self.perm[inew];
            b[i] = self.scaling[i] * z[inew];
        }
        self.stats.solve_s += t.elapsed().as_secs_f64();
        self.stats.solves += 1;
        check_solution(b)
    }

    /// [`SymmetricPatternLu::solve_in_place`] for `columns` right-hand sides (`b`
    /// column-major, `n × columns`).
    pub fn solve_columns_in_place(&mut self, b: &mut [f64], columns: usize) -> Result<(), Error> {
        let n = self.pattern.n;
        if b.len() != n * columns {
            return Err(Error::new(format!(
                "solve: {} values for {columns} columns of {n}",
                b.len()
            )));
        }
        if n > 0 {
            for c in b.chunks_mut(n) {
                self.solve_in_place(c)?;
            }
        }
        Ok(())
    }
}

/// The pivoting of an [`Lu`] (scene key `newton.pivoting`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Pivoting {
    /// [`SymmetricPatternLu`]: inside the supernodes of the symmetric pattern
    #[default]
    Restricted,
    /// [`SparseLu`]: faer's partial pivoting
    Partial,
}

/// The LU of a Newton Jacobian on a structurally symmetric pattern, with either
/// pivoting ([`Pivoting`]).
pub enum Lu {
    Partial(SparseLu),
    /// with the sign of each DOF's pivot (for a perturbed one)
    Restricted(SymmetricPatternLu, Vec<i8>),
    /// not analysed yet ([`Lu::deferred`]): the arguments of [`Lu::new`]
    Deferred(Box<(Pivoting, Arc<Pattern>, Vec<i8>, usize)>),
}

impl Lu {
    /// The symbolic analysis of `pattern`; `signs` as in [`SymmetricPatternLu::factor`],
    /// `threads` as in [`SparseLu::with_threads`] (the restricted LU runs on one).
    pub fn new(
        pivoting: Pivoting,
        pattern: Arc<Pattern>,
        signs: Vec<i8>,
        threads: usize,
    ) -> Result<Lu, Error> {
        Ok(match pivoting {
            Pivoting::Partial => Lu::Partial(SparseLu::new(pattern)?.with_threads(threads)),
            Pivoting::Restricted => {
                Lu::Restricted(SymmetricPatternLu::new(pattern, Some(&signs))?, signs)
            }
        })
    }

    /// [`Lu::new`] at the first factorization: a run whose corrections all come from
    /// another factorization (the fluid's LDLᵀ of the symmetric part) never pays the LU's
    /// symbolic analysis and memory (the restricted LU of a 432k-DOF tetrahedral mesh
    /// needs 45 GiB, its LDLᵀ a fifth of that); a fallback that does not fit is refused
    /// by name when it is first needed.
    pub fn deferred(
        pivoting: Pivoting,
        pattern: Arc<Pattern>,
        signs: Vec<i8>,
        threads: usize,
    ) -> Lu {
        Lu::Deferred(Box::new((pivoting, pattern, signs, threads)))
    }

    pub fn factor(&mut self, a: &SparseMatrix) -> Result<(), Error> {
        if let Lu::Deferred(args) = self {
            let (pivoting, pattern, signs, threads) = (**args).clone();
            *self = Lu::new(pivoting, pattern, signs, threads)?;
        }
        match self {
            Lu::Partial(lu) => lu.factor(a),
            Lu::Restricted(lu, signs) => lu.factor(a, Some(signs)),
            Lu::Deferred(_) => unreachable!("analysed above"),
        }
    }

    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<(), Error> {
        match self {
            Lu::Partial(lu) => lu.solve_in_place(b),
            Lu::Restricted(lu, _) => lu.solve_in_place(b),
            Lu::Deferred(_) => Err(Error::new("solve before a successful factorization")),
        }
    }

    pub fn solve_columns_in_place(&mut self, b: &mut [f64], columns: usize) -> Result<(), Error> {
        match self {
            Lu::Partial(lu) => lu.solve_columns_in_place(b, columns),
            Lu::Restricted(lu, _) => lu.solve_columns_in_place(b, columns),
            Lu::Deferred(_) => Err(Error::new("solve before a successful factorization")),
        }
    }

    pub fn stats(&self) -> LuStats {
        match self {
            Lu::Partial(lu) => lu.stats,
            Lu::Restricted(lu, _) => lu.stats,
            Lu::Deferred(_) => LuStats::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pseudo-random number in [-1, 1).
    fn rand(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// A nonsymmetric matrix on a symmetric pattern: convection–diffusion on an `m × m`
    /// grid (velocities, 9-point stencil), with `pressures` cells of four velocities each
    /// coupled through a zero diagonal block when `saddle`.
    fn matrix(m: usize, saddle: bool, seed: &mut u64) -> (SparseMatrix, Vec<i8>) {
        let nv = m * m;
        let cells: Vec<[usize; 4]> = if saddle {
            (0..m - 1)
                .step_by(2)
                .flat_map(|i| (0..m - 1).step_by(2).map(move |j| (i, j)))
                .map(|(i, j)| {
                    [
                        i * m + j,
                        i * m + j + 1,
                        (i + 1) * m + j,
                        (i + 1) * m + j + 1,
                    ]
                })
                .collect()
        } else {
            Vec::new()
        };
        let n = nv + cells.len();
        let mut entries: Vec<std::collections::BTreeMap<usize, f64>> = vec![Default::default(); n];
        for i in 0..m {
            for j in 0..m {
                let a = i * m + j;
                for (di, dj) in [
                    (-1i64, -1i64),
                    (-1, 0),
                    (-1, 1),
                    (0, -1),
                    (0, 1),
                    (1, -1),
                    (1, 0),
                    (1, 1),
                ] {
                    let (ii, jj) = (i as i64 + di, j as i64 + dj);
                    if ii >= 0 && jj >= 0 && (ii as usize) < m && (jj as usize) < m {
                        let b = ii as usize * m + jj as usize;
                        // diffusion plus a convection of either sign
                        entries[a].insert(b, -1.0 + 0.8 * rand(seed));
                    }
                }
                entries[a].insert(a, 10.0 + rand(seed));
            }
        }
        for (c, cell) in cells.iter().enumerate() {
            let p = nv + c;
            entries[p].insert(p, 0.0);
            for &v in cell {
                let b = 1.0 + 0.5 * rand(seed);
                entries[p].insert(v, b);
                entries[v].insert(p, b);
            }
        }
        let mut row_ptr = vec![0];
        let (mut col_idx, mut values) = (Vec::new(), Vec::new());
        for row in &entries {
            for (&j, &v) in row {
                col_idx.push(j);
                values.push(v);
            }
            row_ptr.push(col_idx.len());
        }
        let pattern = Arc::new(Pattern {
            n,
            row_ptr,
            col_idx,
        });
        let signs = (0..n).map(|i| if i < nv { 1 } else { -1 }).collect();
        (SparseMatrix { pattern, values }, signs)
    }

    /// Against the partial-pivoting LU and the residual: nonsymmetric (no perturbed
    /// pivot) and saddle-point matrices (pressures with zero pivots, perturbed and
    /// refined), several sizes so that supernodes of one and of many columns occur.
    #[test]
    fn symmetric_pattern_lu_solves() {
        let mut seed = 7;
        for (m, saddle) in [
            (5, false),
            (30, false),
            (9, true),
            (40, true),
            (120, false),
            (120, true),
        ] {
            let (a, signs) = matrix(m, saddle, &mut seed);
            let n = a.n();
            let b: Vec<f64> = (0..n).map(|_| rand(&mut seed)).collect();
            let mut reference = b.clone();
            let mut lu = SparseLu::new(a.pattern.clone()).unwrap();
            lu.factor(&a).unwrap();
            lu.solve_in_place(&mut reference).unwrap();
            let mut x = b.clone();
            let mut slu = SymmetricPatternLu::new(a.pattern.clone(), Some(&signs)).unwrap();
            slu.factor(&a, Some(&signs)).unwrap();
            slu.solve_in_place(&mut x).unwrap();
            let mut ax = vec![0.0; n];
            a.mul_vec(&x, &mut ax);
            let res = ax
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            let diff = x
                .iter()
                .zip(&reference)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            let size = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            println!(
                "m {m} saddle {saddle}: n {n}, perturbed {}, residual {res:.2e}, against LU {:.2e}, fill {} (LU of the pattern)",
                slu.perturbed, diff / size, slu.factor_entries()
            );
            assert!(res < 1e-12 && diff < 1e-11 * size, "{res} {diff}");
            if !saddle {
                assert_eq!(slu.perturbed, 0);
            }
            // a second factorization of other values on the same pattern
            let mut a2 = a.clone();
            for v in a2.values.iter_mut() {
                *v *= 1.0 + 0.1 * rand(&mut seed);
            }
            slu.factor(&a2, Some(&signs)).unwrap();
            let mut x2 = b.clone();
            slu.solve_in_place(&mut x2).unwrap();
            a2.mul_vec(&x2, &mut ax);
            let res2 = ax
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(res2 < 1e-12, "{res2}");
            if saddle {
                // ordered by AMD alone, a cell's pressures come first: zero pivots,
                // perturbed, their supernodes merged into their parents, refactored
                let mut plain = SymmetricPatternLu::new(a.pattern.clone(), None).unwrap();
                plain.factor(&a, Some(&signs)).unwrap();
                let mut x3 = b.clone();
                plain.solve_in_place(&mut x3).unwrap();
                a.mul_vec(&x3, &mut ax);
                let res3 = ax
                    .iter()
                    .zip(&b)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
                println!(
                    "  AMD alone: {} pivots perturbed after {} merges, residual {res3:.2e}",
                    plain.perturbed,
                    plain.merge.iter().filter(|&&m| m).count()
                );
                assert!(plain.merge.iter().any(|&m| m) && res3 < 1e-10, "{res3}");
            }
        }
        // a column without any entry: one named error, no NaN in the factors
        let (mut a, signs) = matrix(5, false, &mut seed);
        for i in 0..a.n() {
            for k in a.pattern.row_ptr[i]..a.pattern.row_ptr[i + 1] {
                if a.pattern.col_idx[k] == 7 {
                    a.values[k] = 0.0;
                }
            }
        }
        let mut slu = SymmetricPatternLu::new(a.pattern.clone(), Some(&signs)).unwrap();
        let e = slu.factor(&a, Some(&signs)).unwrap_err().to_string();
        assert!(e.contains("DOF 7") && e.contains("singular"), "{e}");
        // an empty system
        let empty = Arc::new(Pattern {
            n: 0,
            row_ptr: vec![0],
            col_idx: Vec::new(),
        });
        let mut lu0 = SymmetricPatternLu::new(empty.clone(), None).unwrap();
        lu0.factor(&SparseMatrix::zeros(empty), None).unwrap();
        lu0.solve_columns_in_place(&mut [], 3).unwrap();
    }
}
