//! Flexible GMRES (Saad 1993) for the Newton corrections of convection-dominated flow:
//! the exact Jacobian as the operator, an older factorization as the preconditioner, so
//! that a step need not be refactorized because its Jacobian changed a little.
//!
//! Right preconditioning, `A M⁻¹ y = b`, `x = M⁻¹ y`: the residual that the iteration
//! minimizes is the true one, `‖b − A x‖`, whatever the preconditioner; the flexible
//! form keeps the preconditioned vectors `z_j = M⁻¹ v_j`, so `x = Σ y_j z_j` needs no
//! second application of `M⁻¹`. Modified Gram–Schmidt, Givens rotations. [`fgmres`]
//! keeps its whole basis: a solve that does not converge in `max_iterations` says so,
//! and the Newton caller factorizes the current matrix instead. [`fgmres_restarted`]
//! restarts after a fixed basis (the iterative saddle-point solve, `crate::saddle`,
//! whose memory must stay bounded).

use crate::Error;

/// The outcome of a solve: the iterations used and whether `‖b − A x‖ ≤ rtol ‖b‖`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    pub iterations: usize,
    pub converged: bool,
    /// the final `‖b − A x‖ / ‖b‖` as the iteration estimates it
    pub relative_residual: f64,
}

/// `aᵀ b`.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solve `A x = b` from `x = 0`: `apply(v, w)` sets `w = A v` (or fails: the solve
/// stops with its error), `precondition(v)`
/// replaces `v` by `M⁻¹ v`. `x` is the iterate after the last iteration (the best in
/// the Krylov space), converged or not.
pub fn fgmres(
    mut apply: impl FnMut(&[f64], &mut [f64]) -> Result<(), Error>,
    mut precondition: impl FnMut(&mut [f64]) -> Result<(), Error>,
    b: &[f64],
    x: &mut [f64],
    rtol: f64,
    max_iterations: usize,
) -> Result<Outcome, Error> {
    let n = b.len();
    x.fill(0.0);
    let beta = dot(b, b).sqrt();
    if beta == 0.0 {
        return Ok(Outcome {
            iterations: 0,
            converged: true,
            relative_residual: 0.0,
        });
    }
    let m = max_iterations.max(1);
    let mut v: Vec<Vec<f64>> = vec![b.iter().map(|x| x / beta).collect()];
    let mut z: Vec<Vec<f64>> = Vec::with_capacity(m);
    // the Hessenberg matrix by columns, rotated to upper triangular as it grows
    let mut h: Vec<Vec<f64>> = Vec::with_capacity(m);
    let (mut cs, mut sn): (Vec<f64>, Vec<f64>) = (Vec::with_capacity(m), Vec::with_capacity(m));
    let mut g = vec![beta];
    let mut w = vec![0.0; n];
    let mut k = 0;
    let mut relative = 1.0;
    while k < m {
        let mut zk = v[k].clone();
        precondition(&mut zk)?;
        apply(&zk, &mut w)?;
        z.push(zk);
        let mut col = vec![0.0; k + 2];
        for (i, vi) in v.iter().enumerate() {
            col[i] = dot(&w, vi);
            for (wj, vj) in w.iter_mut().zip(vi) {
                *wj -= col[i] * vj;
            }
        }
        col[k + 1] = dot(&w, &w).sqrt();
        if !col.iter().all(|c| c.is_finite()) {
            return Err(Error::new(format!(
                "GMRES: a non-finite value at iteration {}",
                k + 1
            )));
        }
        for i in 0..k {
            let (a, b) = (col[i], col[i + 1]);
            col[i] = cs[i] * a + sn[i] * b;
            col[i + 1] = -sn[i] * a + cs[i] * b;
        }
        let r = col[k].hypot(col[k + 1]);
        if !(r > f64::EPSILON * col.iter().fold(0.0f64, |m, c| m.max(c.abs()))) {
            // breakdown: the operator maps the new direction into the space already
            // spanned (a singular preconditioned operator); the solution stays in the
            // columns so far, unconverged
            z.pop();
            break;
        }
        let (c, s) = (col[k] / r, col[k + 1] / r);
        cs.push(c);
        sn.push(s);
        let next = col[k + 1];
        col[k] = r;
        col[k + 1] = 0.0;
        g.push(-s * g[k]);
        g[k] *= c;
        h.push(col);
        k += 1;
        relative = g[k].abs() / beta;
        if relative <= rtol || next == 0.0 {
            break;
        }
        v.push(w.iter().map(|x| x / next).collect());
    }
    // back substitution for y in H y = g, then x = Σ y_j z_j
    let mut y = vec![0.0; k];
    for i in (0..k).rev() {
        let s: f64 = (i + 1..k).map(|j| h[j][i] * y[j]).sum();
        y[i] = (g[i] - s) / h[i][i];
    }
    for (yj, zj) in y.iter().zip(&z) {
        for (xi, zi) in x.iter_mut().zip(zj) {
            *xi += yj * zi;
        }
    }
    Ok(Outcome {
        iterations: k,
        converged: relative <= rtol,
        relative_residual: relative,
    })
}

/// [`fgmres`] restarted every `restart` iterations (FGMRES(m)): the Krylov basis, the
/// memory, holds at most `restart` pairs of vectors. Each cycle solves for the
/// correction against the true residual `b − A x` (one product more a cycle) to the
/// tolerance left, until `‖b − A x‖ ≤ rtol ‖b‖` or `max_iterations` in all. The
/// outcome's residual is the true one.
pub fn fgmres_restarted(
    mut apply: impl FnMut(&[f64], &mut [f64]) -> Result<(), Error>,
    mut precondition: impl FnMut(&mut [f64]) -> Result<(), Error>,
    b: &[f64],
    x: &mut [f64],
    rtol: f64,
    max_iterations: usize,
    restart: usize,
) -> Result<Outcome, Error> {
    let n = b.len();
    let beta = dot(b, b).sqrt();
    if beta == 0.0 {
        // (x = 0, converged: fgmres's own answer to a zero right-hand side)
        return fgmres(apply, precondition, b, x, rtol, max_iterations);
    }
    x.fill(0.0);
    let (mut r, mut e, mut ax) = (b.to_vec(), vec![0.0; n], vec![0.0; n]);
    let (mut iterations, mut relative) = (0, 1.0);
    while iterations < max_iterations.max(1) {
        let budget = restart.max(1).min(max_iterations.max(1) - iterations);
        let o = fgmres(
            &mut apply,
            &mut precondition,
            &r,
            &mut e,
            rtol / relative,
            budget,
        )?;
        iterations += o.iterations;
        for (xi, ei) in x.iter_mut().zip(&e) {
            *xi += ei;
        }
        apply(x, &mut ax)?;
        for i in 0..n {
            r[i] = b[i] - ax[i];
        }
        relative = dot(&r, &r).sqrt() / beta;
        // converged, or a cycle that gained nothing (breakdown: no progress to restart)
        if relative <= rtol || o.iterations == 0 {
            break;
        }
    }
    Ok(Outcome {
        iterations,
        converged: relative <= rtol,
        relative_residual: relative,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A nonsymmetric, convection-like tridiagonal system: without a preconditioner the
    /// iteration reaches the tolerance in at most n iterations and the true residual is
    /// what it reports; with the exact inverse as preconditioner one iteration; with the
    /// inverse of a nearby matrix (the stale factorization) a few; a budget too small
    /// says it did not converge.
    #[test]
    fn fgmres_solves_a_nonsymmetric_system_with_and_without_a_preconditioner() {
        let n = 40;
        let a = |eps: f64| {
            move |x: &[f64], y: &mut [f64]| {
                for i in 0..n {
                    let left = if i > 0 { x[i - 1] } else { 0.0 };
                    let right = if i + 1 < n { x[i + 1] } else { 0.0 };
                    y[i] = (2.0 + eps) * x[i] - (1.0 + 0.6) * left - (1.0 - 0.6) * right;
                }
            }
        };
        // the exact inverse of the eps = 0.1 matrix by a dense solve
        let dense = |eps: f64| {
            let mut m = vec![vec![0.0; n]; n];
            let mut e = vec![0.0; n];
            let mut col = vec![0.0; n];
            for j in 0..n {
                e.fill(0.0);
                e[j] = 1.0;
                a(eps)(&e, &mut col);
                for i in 0..n {
                    m[i][j] = col[i];
                }
            }
            nalgebra::DMatrix::from_fn(n, n, |i, j| m[i][j]).lu()
        };
        let op = |eps: f64| {
            move |x: &[f64], y: &mut [f64]| {
                a(eps)(x, y);
                Ok(())
            }
        };
        let b: Vec<f64> = (0..n).map(|i| ((i * 7) % 5) as f64 - 2.0).collect();
        let true_residual = |x: &[f64], eps: f64| {
            let mut ax = vec![0.0; n];
            a(eps)(x, &mut ax);
            let r: f64 = ax
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).powi(2))
                .sum::<f64>()
                .sqrt();
            r / dot(&b, &b).sqrt()
        };
        let mut x = vec![0.0; n];
        let plain = fgmres(op(0.1), |_| Ok(()), &b, &mut x, 1e-10, n).unwrap();
        assert!(plain.converged && plain.iterations <= n, "{plain:?}");
        assert!(true_residual(&x, 0.1) < 1e-9, "{}", true_residual(&x, 0.1));
        for (eps_m, max_its) in [(0.1, 1), (0.12, 8)] {
            let lu = dense(eps_m);
            let precondition = |v: &mut [f64]| {
                let s = lu.solve(&nalgebra::DVector::from_column_slice(v)).unwrap();
                v.copy_from_slice(s.as_slice());
                Ok(())
            };
            let o = fgmres(op(0.1), precondition, &b, &mut x, 1e-10, n).unwrap();
            println!("preconditioner of eps {eps_m}: {o:?}");
            assert!(o.converged && o.iterations <= max_its, "{o:?}");
            assert!(true_residual(&x, 0.1) < 1e-9);
        }
        // a singular operator (zero): a breakdown, reported unconverged, nothing non-finite
        let zero = fgmres(
            |_: &[f64], y: &mut [f64]| {
                y.fill(0.0);
                Ok(())
            },
            |_| Ok(()),
            &b,
            &mut x,
            1e-8,
            5,
        )
        .unwrap();
        assert!(
            !zero.converged && x.iter().all(|v| v.is_finite()),
            "{zero:?}"
        );
        let short = fgmres(op(0.1), |_| Ok(()), &b, &mut x, 1e-12, 3).unwrap();
        assert!(!short.converged && short.iterations == 3, "{short:?}");
        assert!((true_residual(&x, 0.1) - short.relative_residual).abs() < 1e-9);
        // restarted every 5 iterations (a basis of 5 pairs): more iterations than the
        // full basis, the same solution, the true residual reported; and within a
        // budget too small, unconverged with its true residual
        let mut xr = vec![0.0; n];
        let restarted = fgmres_restarted(op(0.1), |_| Ok(()), &b, &mut xr, 1e-10, 2000, 5).unwrap();
        println!("restarted every 5: {restarted:?}, full basis {plain:?}");
        assert!(
            restarted.converged && restarted.iterations > plain.iterations,
            "{restarted:?}"
        );
        assert!(
            true_residual(&xr, 0.1) < 1e-10
                && (true_residual(&xr, 0.1) - restarted.relative_residual).abs() < 1e-15
        );
        let full = fgmres(op(0.1), |_| Ok(()), &b, &mut x, 1e-10, n).unwrap();
        assert!(full.converged);
        let gap = x
            .iter()
            .zip(&xr)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        let scale = x.iter().fold(0.0f64, |m, p| m.max(p.abs()));
        assert!(gap < 1e-8 * scale, "{gap:e}");
        let cut = fgmres_restarted(op(0.1), |_| Ok(()), &b, &mut xr, 1e-10, 12, 5).unwrap();
        assert!(!cut.converged && cut.iterations == 12, "{cut:?}");
        assert!((true_residual(&xr, 0.1) - cut.relative_residual).abs() < 1e-14);
    }
}
