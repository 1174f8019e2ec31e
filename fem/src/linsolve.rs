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
/// 7.35 s for eight: its fronts are too small for the threads' overhead).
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
