//! An iterative solve of the symmetric saddle-point corrections, past one factorization.
//!
//! The fluid's symmetric corrections (the Stokes-like part of eq. 11–14 with the
//! backward-Euler mass, constraints eliminated symmetrically) solve
//!
//! ```text
//!   [ K  Bᵀ ] [δv]   [r_v]      K = c₀ ρ M + A_η   (mass + viscous, SPD)
//!   [ B  0  ] [δp] = [r_p]      B = −∫ q ∇·w        (discontinuous P1 pressure)
//! ```
//!
//! by flexible GMRES ([`crate::krylov::fgmres`]) with the block upper-triangular
//! preconditioner `P = [K̂ Bᵀ; 0 −Ŝ]`: with exact blocks `A P⁻¹ = [I 0; B K⁻¹ I]` and
//! GMRES needs two iterations. Here
//!
//! - `K̂⁻¹`: conjugate gradients on `K` with its diagonal, to a loose relative
//!   tolerance (the outer iteration is flexible, so an inexact inner solve is allowed);
//! - `Ŝ⁻¹ = η M_p⁻¹ + (B (c₀ρ D_M)⁻¹ Bᵀ)⁻¹` (Cahouet & Chabard 1988): the pressure
//!   mass `M_p` is block-diagonal, one `(d+1)×(d+1)` block per cell, because the
//!   pressure is discontinuous, so its inverse is exact and cheap; the second term, for
//!   the mass-dominated steps, is a solve with the pressure operator
//!   `L = B (c₀ρ D_M)⁻¹ Bᵀ` (`D_M` the diagonal of the velocity mass), factored once per
//!   matrix (LDLᵀ). Its sum runs over the velocity unknowns of at most two cells (face
//!   and cell nodes and bubbles): `L` then couples face neighbours only, like a
//!   finite-volume Laplacian with `d+1` unknowns a cell. Measured (Beltrami, 3 steps):
//!   on tetrahedra of 184 251 DOFs its factorization took 1.6 s against 16.5 s for the
//!   sum over all velocity unknowns (which couples every cell to those around its
//!   vertices), for 127 outer iterations against 119; on hexahedra (31 783 DOFs)
//!   0.06 s against 0.24 s for 68 against 66.
//!
//! Memory is the matrix and a few dozen vectors (the Krylov basis): no factor. The
//! constrained rows are the identity (their columns zero), which both blocks keep.

use crate::krylov::{dot, Outcome};
use crate::linsolve::SymmetricLdlt;
use crate::sparse::{Pattern, SparseMatrix};
use crate::Error;

/// Inner tolerance and iteration cap of the two conjugate-gradient solves.
const INNER_RTOL: f64 = 1e-2;
const INNER_MAX: usize = 200;

/// Counters and times of the iterative corrections.
#[derive(Clone, Copy, Debug, Default)]
pub struct SaddleStats {
    /// preconditioner setups (one per factorization the direct path would do)
    pub setups: usize,
    pub setup_s: f64,
    pub solves: usize,
    pub solve_s: f64,
    pub outer_iterations: usize,
    /// conjugate-gradient iterations in the velocity block, and solves with the
    /// pressure operator's factor
    pub velocity_iterations: usize,
    pub pressure_solves: usize,
}

impl std::ops::AddAssign for SaddleStats {
    fn add_assign(&mut self, s: SaddleStats) {
        self.setups += s.setups;
        self.setup_s += s.setup_s;
        self.solves += s.solves;
        self.solve_s += s.solve_s;
        self.outer_iterations += s.outer_iterations;
        self.velocity_iterations += s.velocity_iterations;
        self.pressure_solves += s.pressure_solves;
    }
}

/// The block preconditioner of one matrix: its diagonals and the cell pressure masses.
pub struct BlockPreconditioner {
    /// velocity unknowns come first, `0..nv`; the pressures after them
    nv: usize,
    /// pressures per cell (blocks of `pressure_mass`)
    np: usize,
    /// per row, the position of its first column `≥ nv` (rows are sorted): the velocity
    /// rows split into `K | Bᵀ`, the pressure rows into `B | 0`
    split: Vec<usize>,
    fixed: Vec<bool>,
    /// threads of the matrix–vector products
    threads: usize,
    /// `1 / K_ii` on the velocity rows
    k_diag_inv: Vec<f64>,
    /// `η M_p⁻¹`, one row-major `np × np` block per cell
    viscous: Vec<f64>,
    /// the Cholesky (LDLᵀ) factor of `L = B (c₀ρ D_M)⁻¹ Bᵀ` on the pressures, the
    /// fixed and empty rows the identity (none without a mass term, `c₀ρ = 0`)
    lp: Option<SymmetricLdlt>,
    pub stats: SaddleStats,
}

impl BlockPreconditioner {
    /// The preconditioner of `a` (velocity rows `0..nv`, then `np` pressures per cell
    /// in cell order). `mass_diag` is `∫ φ_i²` per velocity unknown (unit density),
    /// `pressure_mass` the cell blocks `∫ ψ_k ψ_l`, `fixed` the constrained rows,
    /// `mass_scale = c₀ ρ`, `viscosity = η`.
    pub fn new(
        a: &SparseMatrix,
        nv: usize,
        fixed: &[bool],
        mass_diag: &[f64],
        pressure_mass: &[f64],
        mass_scale: f64,
        viscosity: f64,
        threads: usize,
    ) -> Result<BlockPreconditioner, Error> {
        let start = std::time::Instant::now();
        let n = a.n();
        let np_total = n - nv;
        let np = pressure_mass.len().checked_div(np_total).unwrap_or(0);
        if np == 0 || np * np_total != pressure_mass.len() || !np_total.is_multiple_of(np) {
            return Err(Error::new(format!(
                "block preconditioner: {} pressure-mass entries for {np_total} pressures: \
                 expected one square block per cell",
                pressure_mass.len()
            )));
        }
        if mass_diag.len() != nv || fixed.len() != n {
            return Err(Error::new(format!(
                "block preconditioner: {} mass entries and {} constraint flags for {nv} \
                 velocity and {n} unknowns",
                mass_diag.len(),
                fixed.len()
            )));
        }
        if !(mass_scale >= 0.0 && viscosity >= 0.0 && mass_scale + viscosity > 0.0) {
            return Err(Error::new(format!(
                "block preconditioner: mass scale c0 rho = {mass_scale} and viscosity \
                 {viscosity}: allowed non-negative, not both zero"
            )));
        }
        let p = &a.pattern;
        let split: Vec<usize> = (0..n)
            .map(|i| p.row_ptr[i] + p.row(i).partition_point(|&j| j < nv))
            .collect();
        let mut k_diag_inv = vec![0.0; nv];
        for i in 0..nv {
            let d = a.get(i, i);
            if !(d > 0.0 && d.is_finite()) {
                return Err(Error::new(format!(
                    "block preconditioner: velocity row {i} has the diagonal {d}: the \
                     velocity block must be positive definite"
                )));
            }
            k_diag_inv[i] = 1.0 / d;
        }
        let mass_inv: Vec<f64> = (0..nv)
            .map(|i| {
                let m = mass_scale * mass_diag[i];
                if fixed[i] || m <= 0.0 {
                    0.0
                } else {
                    1.0 / m
                }
            })
            .collect();
        // η M_p⁻¹ per cell
        let mut viscous = vec![0.0; pressure_mass.len()];
        for (c, block) in pressure_mass.chunks(np * np).enumerate() {
            let m = nalgebra::DMatrix::from_row_slice(np, np, block);
            let inv = m.try_inverse().ok_or_else(|| {
                Error::new(format!(
                    "block preconditioner: cell {c}: singular pressure mass"
                ))
            })?;
            for r in 0..np {
                for s in 0..np {
                    viscous[c * np * np + r * np + s] = viscosity * inv[(r, s)];
                }
            }
        }
        let factor = if mass_scale > 0.0 {
            let lp = pressure_operator(a, nv, &split, fixed, &mass_inv, 2 * np)?;
            let mut f = SymmetricLdlt::new(lp.pattern.clone())?
                .with_threads(crate::linsolve::factor_threads(3, np_total, threads));
            f.factor(&lp, &vec![1; np_total])?;
            Some(f)
        } else {
            None
        };
        let stats = SaddleStats {
            setups: 1,
            setup_s: start.elapsed().as_secs_f64(),
            ..Default::default()
        };
        Ok(BlockPreconditioner {
            nv,
            np,
            split,
            fixed: fixed.to_vec(),
            threads: threads.max(1),
            k_diag_inv,
            viscous,
            lp: factor,
            stats,
        })
    }

    /// `z = P⁻¹ v` in place, for the matrix `a` it was built from.
    pub fn apply(&mut self, a: &SparseMatrix, v: &mut [f64]) -> Result<(), Error> {
        let nv = self.nv;
        let (rv, rp) = v.split_at_mut(nv);
        // z_p = −Ŝ⁻¹ r_p (fixed pressures: the identity)
        let mut zp = vec![0.0; rp.len()];
        for (c, block) in self.viscous.chunks(self.np * self.np).enumerate() {
            for r in 0..self.np {
                let i = c * self.np + r;
                let mut s = 0.0;
                for k in 0..self.np {
                    if !self.fixed[nv + c * self.np + k] {
                        s += block[r * self.np + k] * rp[c * self.np + k];
                    }
                }
                zp[i] = s;
            }
        }
        let mut lp: Vec<f64> = rp
            .iter()
            .enumerate()
            .map(|(k, &x)| if self.fixed[nv + k] { 0.0 } else { x })
            .collect();
        if let Some(f) = self.lp.as_mut() {
            f.solve_in_place(&mut lp)?;
            self.stats.pressure_solves += 1;
        } else {
            lp.fill(0.0);
        }
        for k in 0..rp.len() {
            zp[k] = if self.fixed[nv + k] {
                rp[k]
            } else {
                -(zp[k] + lp[k])
            };
        }
        // z_v = K̂⁻¹ (r_v − Bᵀ z_p)
        let p = &a.pattern;
        let mut t = vec![0.0; nv];
        for i in 0..nv {
            let mut s = rv[i];
            for e in self.split[i]..p.row_ptr[i + 1] {
                s -= a.values[e] * zp[p.col_idx[e] - nv];
            }
            t[i] = s;
        }
        let o = self.velocity_cg(a, &t, rv)?;
        self.stats.velocity_iterations += o.iterations;
        rp.copy_from_slice(&zp);
        Ok(())
    }

    /// The threads for a product of `nnz` entries: one below a million (the threads'
    /// start would cost more than they save).
    fn threads_for(&self, nnz: usize) -> usize {
        if nnz < 1_000_000 {
            1
        } else {
            self.threads
        }
    }

    /// Conjugate gradients on the velocity block `K` with its diagonal.
    fn velocity_cg(&self, a: &SparseMatrix, b: &[f64], x: &mut [f64]) -> Result<Outcome, Error> {
        let nv = self.nv;
        let p = &a.pattern;
        let threads = self.threads_for(self.split[nv.saturating_sub(1)]);
        let apply = |x: &[f64], y: &mut [f64]| {
            rows_parallel(y, 0, threads, |i| {
                let mut s = 0.0;
                for e in p.row_ptr[i]..self.split[i] {
                    s += a.values[e] * x[p.col_idx[e]];
                }
                s
            })
        };
        pcg(
            apply,
            &self.k_diag_inv,
            b,
            x,
            INNER_RTOL,
            INNER_MAX,
            "velocity block",
        )
    }
}

/// The pressure operator `L = B (c₀ρ D_M)⁻¹ Bᵀ` of `a` (pressure rows `nv..`, indexed
/// from 0), assembled row by row: `L_kq = Σ_j B_kj B_qj / (c₀ρ M_jj)` over the velocity
/// unknowns `j` whose rows see at most `shared` pressures (`2(d+1)`: the unknowns of at
/// most two cells, the face and cell nodes and bubbles, so that `L` couples face
/// neighbours only); the fixed pressures' rows and columns, and rows without such a
/// velocity, the identity.
fn pressure_operator(
    a: &SparseMatrix,
    nv: usize,
    split: &[usize],
    fixed: &[bool],
    mass_inv: &[f64],
    shared: usize,
) -> Result<SparseMatrix, Error> {
    let p = &a.pattern;
    let npr = p.n - nv;
    let mut row_ptr = vec![0usize];
    let mut col_idx = Vec::new();
    let mut values = Vec::new();
    let mut acc = vec![0.0; npr];
    let mut seen = vec![false; npr];
    let mut cols: Vec<usize> = Vec::new();
    for k in 0..npr {
        let row = nv + k;
        cols.clear();
        if !fixed[row] {
            for e in p.row_ptr[row]..split[row] {
                let j = p.col_idx[e];
                let w = a.values[e] * mass_inv[j];
                if w == 0.0 || p.row_ptr[j + 1] - split[j] > shared {
                    continue;
                }
                for e2 in split[j]..p.row_ptr[j + 1] {
                    let q = p.col_idx[e2] - nv;
                    if fixed[nv + q] {
                        continue;
                    }
                    if !seen[q] {
                        seen[q] = true;
                        cols.push(q);
                    }
                    acc[q] += w * a.values[e2];
                }
            }
        }
        if !seen[k] {
            seen[k] = true;
            cols.push(k);
        }
        if acc[k] <= 0.0 {
            // a fixed pressure, or one no free velocity sees (then its row and column
            // are zero): the identity
            acc[k] = 1.0;
        }
        cols.sort_unstable();
        for &q in &cols {
            col_idx.push(q);
            values.push(acc[q]);
            acc[q] = 0.0;
            seen[q] = false;
        }
        row_ptr.push(col_idx.len());
    }
    let pattern = std::sync::Arc::new(Pattern {
        n: npr,
        row_ptr,
        col_idx,
    });
    let mut l = SparseMatrix::zeros(pattern);
    debug_assert!(l.pattern.is_structurally_symmetric());
    l.values = values;
    Ok(l)
}

/// `y[i] = row(first + i)` for every `i`, the rows split into `threads` contiguous parts.
fn rows_parallel(y: &mut [f64], first: usize, threads: usize, row: impl Fn(usize) -> f64 + Sync) {
    if threads <= 1 {
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = row(first + i);
        }
        return;
    }
    let chunk = y.len().div_ceil(threads);
    std::thread::scope(|scope| {
        for (c, part) in y.chunks_mut(chunk).enumerate() {
            let row = &row;
            scope.spawn(move || {
                for (i, yi) in part.iter_mut().enumerate() {
                    *yi = row(first + c * chunk + i);
                }
            });
        }
    });
}

/// Preconditioned conjugate gradients from `x = 0` with the diagonal preconditioner
/// `d_inv` (rows where it is 0 are left at 0), to `‖r‖ ≤ rtol ‖b‖` or `max` iterations.
fn pcg(
    mut apply: impl FnMut(&[f64], &mut [f64]),
    d_inv: &[f64],
    b: &[f64],
    x: &mut [f64],
    rtol: f64,
    max: usize,
    what: &str,
) -> Result<Outcome, Error> {
    let n = b.len();
    x.fill(0.0);
    let bnorm = dot(b, b).sqrt();
    if bnorm == 0.0 {
        return Ok(Outcome {
            iterations: 0,
            converged: true,
            relative_residual: 0.0,
        });
    }
    let mut r = b.to_vec();
    let mut z: Vec<f64> = r.iter().zip(d_inv).map(|(r, d)| r * d).collect();
    let mut p = z.clone();
    let mut q = vec![0.0; n];
    let mut rz = dot(&r, &z);
    let mut relative = 1.0;
    for it in 1..=max {
        apply(&p, &mut q);
        let pq = dot(&p, &q);
        if !(pq > 0.0 && pq.is_finite()) {
            if pq == 0.0 && rz == 0.0 {
                return Ok(Outcome {
                    iterations: it - 1,
                    converged: true,
                    relative_residual: relative,
                });
            }
            return Err(Error::new(format!(
                "conjugate gradients in the {what}: pᵀAp = {pq:e} at iteration {it}: the \
                 block is not positive definite"
            )));
        }
        let alpha = rz / pq;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * q[i];
        }
        relative = dot(&r, &r).sqrt() / bnorm;
        if relative <= rtol {
            return Ok(Outcome {
                iterations: it,
                converged: true,
                relative_residual: relative,
            });
        }
        for i in 0..n {
            z[i] = r[i] * d_inv[i];
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    Ok(Outcome {
        iterations: max,
        converged: false,
        relative_residual: relative,
    })
}

/// The Krylov basis [`solve`] keeps: FGMRES restarts after this many iterations (so
/// the memory estimate of the iterative corrections, [`crate::size::system_iterative`],
/// holds whatever `gmres_iterations` allows).
pub const KRYLOV_BASIS: usize = 50;

/// Solve `A x = b` by flexible GMRES with `P` on the right, `A` the matrix `P` was
/// built from, rows weighted by `w` so that the tolerance does not depend on units;
/// restarted every [`KRYLOV_BASIS`] iterations.
pub fn solve(
    a: &SparseMatrix,
    prec: &mut BlockPreconditioner,
    w: impl Fn(usize) -> f64,
    b: &mut [f64],
    rtol: f64,
    max_iterations: usize,
) -> Result<Outcome, Error> {
    let start = std::time::Instant::now();
    let wb: Vec<f64> = b.iter().enumerate().map(|(i, v)| w(i) * v).collect();
    let p = &*a.pattern;
    let threads = prec.threads_for(p.nnz());
    let o = crate::krylov::fgmres_restarted(
        |x, y| {
            rows_parallel(y, 0, threads, |i| {
                let mut s = 0.0;
                for e in p.row_ptr[i]..p.row_ptr[i + 1] {
                    s += a.values[e] * x[p.col_idx[e]];
                }
                s
            });
            for (i, yi) in y.iter_mut().enumerate() {
                *yi *= w(i);
            }
            Ok(())
        },
        |v| {
            for (i, vi) in v.iter_mut().enumerate() {
                *vi /= w(i);
            }
            prec.apply(a, v)
        },
        &wb,
        b,
        rtol,
        max_iterations,
        KRYLOV_BASIS,
    )?;
    prec.stats.solves += 1;
    prec.stats.outer_iterations += o.iterations;
    prec.stats.solve_s += start.elapsed().as_secs_f64();
    Ok(o)
}
