//! The finite-strain solid element: residual and consistent Jacobian from one routine.
//!
//! Unknowns: current node positions `x` (as displacements from the reference nodes) and the
//! discontinuous pressure `p`. Integrals are evaluated on the current (estimated)
//! configuration, as in the updated-Lagrange form (eq. 26–31): with the deformation
//! gradient `F = (∂x/∂X) F₀` — `X` the mesh (load-free) configuration, `F₀` a prescribed
//! initial deformation from the stress-free state at the integration points (residual
//! stress from closing an opened artery ring, axial pre-stretch; `F₀ = I` without) —
//! `J = det(∂x/∂X)`, `σ = τ(F) − p I`,
//!
//! `R_w = ∫_Ω σ : ∇w dΩ − ∫_Ω₀ f₀·w dΩ₀` (`f₀` per unit reference volume, as gravity
//! `ρ₀ g`), `R_q = −∫_Ω₀ q (J − 1) dΩ₀ = −∫_Ω q (J − 1)/J dΩ`
//!
//! (eq. 23/30; compressible laws replace `R_q` by `−∫ q p dΩ`, so `p = 0`). Newton
//! (eq. 28–30, fully consistent): with `L = ∇δx`,
//! `δR_w = ∫_Ω [ (c : L) : ∇w − σ : (∇w L) + (σ : ∇w) tr L − δp ∇·w ] dΩ`,
//! `δR_q = −∫_Ω q tr L dΩ`,
//! the second and third terms being the geometric terms (the paper's
//! `−(∇δx)ᵀ·σ̂` and the change of volume). `F₀` does not change the linearisation:
//! `δF F⁻¹ = ∇δx` whatever `F₀` is. Incompressible laws need `det F₀ = 1` (an isochoric
//! initial deformation), so that `J = 1` is the incompressibility of the total motion.
//!
//! **Plane strain** (2D meshes): `x₃ = X₃`, so `F = [[F₁₁, F₁₂, 0], [F₂₁, F₂₂, 0],
//! [0, 0, 1]]`, `J = F₁₁F₂₂ − F₁₂F₂₁`; the laws see this 3×3 `F` (the out-of-plane
//! stress `σ₃₃` is the reaction that holds `x₃`), the test functions and `L = ∇δx` are
//! in-plane, and the integrals are per unit thickness. With `d` the dimension, every sum
//! over components above runs over `1..d` for the unknowns and over `1..3` for the
//! stresses.

use crate::material::{Material, M3};
use fem::assembly::Local;
use fem::fe::CellValues;

pub struct Params<'a> {
    pub material: &'a Material,
    /// fibre directions in the stress-free state at the integration points, `families`
    /// per point (point-major)
    pub fibres: &'a [[f64; 3]],
    pub families: usize,
    /// initial deformation `F₀` at the integration points (empty: `F₀ = I`)
    pub f0: &'a [M3],
    /// body force per unit reference volume
    pub body_force: [f64; 3],
    /// and a field of the reference position, times a factor (a manufactured load)
    pub body_force_field: Option<(&'a crate::solver::BodyForceFn, f64)>,
    /// compute the Jacobian too (false: the residual alone, for modified Newton)
    pub jacobian: bool,
}

/// Element residual and Jacobian. `l.state` holds the displacements `u = x − X`
/// (node-major, 3D) and the pressure coefficients; `cv` is evaluated on the reference mesh.
pub fn element(p: &Params, cv: &CellValues, l: &mut Local) {
    let (d, nv, np) = (cv.dim, cv.nv(), cv.np());
    assert!(
        d == 2 || d == 3,
        "the solid element is 2D (plane strain) or 3D"
    );
    let n = nv * d + np;
    let pofs = nv * d;
    let st = l.state;
    let incompressible = p.material.is_incompressible();
    let mut g = vec![[0.0; 3]; nv];
    // H of the Jacobian (below), 3 × 3 rows of nv·d (at most 27 nodes × 3 for Q2
    // hexahedra): on the stack, not allocated per cell
    assert!(nv * d <= 81, "{nv} velocity nodes in {d}D");
    let mut h = [0.0f64; 9 * 81];
    l.ke.fill(0.0);
    for q in 0..cv.nq() {
        let g0 = &cv.grads[q * nv..(q + 1) * nv];
        let psi = &cv.psi[q * np..(q + 1) * np];
        // F = I + Σ u_i ⊗ ∇_X φ_i
        let mut f: M3 = [[0.0; 3]; 3];
        for a in 0..3 {
            f[a][a] = 1.0;
        }
        for i in 0..nv {
            for a in 0..d {
                for b in 0..d {
                    f[a][b] += st[i * d + a] * g0[i][b];
                }
            }
        }
        let (finv, j) = fem::fe::inverse(3, &f);
        let f_total = match p.f0.get(q) {
            Some(f0) => crate::material::mul(&f, f0),
            None => f,
        };
        let fib = match p.families {
            0 => &[][..],
            k => &p.fibres[q * k..(q + 1) * k],
        };
        if !(j > 0.0) {
            // an inverted element: a huge residual makes Newton backtrack
            l.re.iter_mut().for_each(|r| *r = f64::INFINITY);
            return;
        }
        let w = cv.jxw[q] * j; // current volume element
        for i in 0..nv {
            g[i] = fem::fe::push_forward(&finv, 3, g0[i]);
        }
        let pr: f64 = (0..np).map(|k| psi[k] * st[pofs + k]).sum();
        let (tau, c) = p.material.eval(&f_total, fib);
        let mut sig = tau;
        if incompressible {
            for a in 0..3 {
                sig[a][a] -= pr;
            }
        }
        let body_force = match p.body_force_field {
            Some((field, scale)) => {
                let b = field(cv.x[q]);
                [0, 1, 2].map(|a| p.body_force[a] + scale * b[a])
            }
            None => p.body_force,
        };
        // residual
        for i in 0..nv {
            let phi = cv.phi(q, i);
            for a in 0..d {
                let s: f64 = (0..3).map(|m| sig[a][m] * g[i][m]).sum();
                // body force per unit reference volume (ρ f dΩ = ρ₀ f dΩ₀): a dead load
                l.re[i * d + a] += w * s - cv.jxw[q] * body_force[a] * phi;
            }
        }
        for k in 0..np {
            l.re[pofs + k] -= cv.jxw[q] * psi[k] * if incompressible { j - 1.0 } else { pr };
        }
        if !p.jacobian {
            continue;
        }
        // Jacobian: K[(i,a),(j,b)] = w Σ_{m,l} ∂_m φ_i D[(a,m),(b,l)] ∂_l φ_j with
        // D[(a,m),(b,l)] = c[a][m][b][l] − δ_mb σ[a][l] + σ[a][m] δ_bl (the material and
        // the two geometric terms); first H[(a,m)][(j,b)] = w Σ_l D[(a,m),(b,l)] ∂_l φ_j,
        // then each row of K is a sum of d rows of H (contiguous: vectorised)
        let ke = &mut *l.ke;
        let nvd = nv * d;
        for a in 0..d {
            for m in 0..d {
                let row = &mut h[(a * 3 + m) * nvd..(a * 3 + m + 1) * nvd];
                for b in 0..d {
                    let dl = [0, 1, 2].map(|l2| {
                        let mut v = c[a][m][b][l2];
                        if m == b {
                            v -= sig[a][l2];
                        }
                        if b == l2 {
                            v += sig[a][m];
                        }
                        w * v
                    });
                    for (jn, gj) in g.iter().enumerate() {
                        row[jn * d + b] = dl[0] * gj[0] + dl[1] * gj[1] + dl[2] * gj[2];
                    }
                }
            }
        }
        for i in 0..nv {
            for a in 0..d {
                let row = (i * d + a) * n;
                let krow = &mut ke[row..row + nvd];
                let hrow = |m: usize| &h[(a * 3 + m) * nvd..(a * 3 + m + 1) * nvd];
                let gi = g[i];
                if d == 3 {
                    let (h0, h1, h2) = (hrow(0), hrow(1), hrow(2));
                    for k in 0..nvd {
                        krow[k] += gi[0] * h0[k] + gi[1] * h1[k] + gi[2] * h2[k];
                    }
                } else {
                    let (h0, h1) = (hrow(0), hrow(1));
                    for k in 0..nvd {
                        krow[k] += gi[0] * h0[k] + gi[1] * h1[k];
                    }
                }
                if incompressible {
                    for k in 0..np {
                        ke[row + pofs + k] -= w * psi[k] * g[i][a];
                    }
                }
            }
        }
        for k in 0..np {
            let row = (pofs + k) * n;
            if incompressible {
                for jn in 0..nv {
                    for b in 0..d {
                        ke[row + jn * d + b] -= w * psi[k] * g[jn][b];
                    }
                }
            } else {
                for m in 0..np {
                    ke[row + pofs + m] -= cv.jxw[q] * psi[k] * psi[m];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The consistent Jacobian against central differences of the residual, at a
    /// finite deformation, for every law and all four pairs (plane strain in 2D) on a
    /// curved cell.
    #[test]
    fn jacobian_matches_finite_differences_of_the_residual() {
        let s = (0.5f64).sqrt();
        let fibres = [[s, s, 0.0], [s, -s, 0.0]];
        for shape in fsi_tests::SHAPES {
            let (dm, cv) = fsi_tests::curved_cell(shape);
            let n = dm.dofs_per_cell();
            let nvd = dm.nodes_per_cell * dm.dim;
            let state: Vec<f64> = (0..n)
                .map(|i| {
                    if i < nvd {
                        0.08 * ((i * 7919) % 13) as f64 / 13.0 - 0.03
                    } else {
                        0.3 * (i as f64).sin()
                    }
                })
                .collect();
            let dir: Vec<f64> = (0..n)
                .map(|i| ((i * 104729) % 17) as f64 / 17.0 - 0.5)
                .collect();
            for law in [
                Material::NeoHookean { g: 1.5 },
                Material::FibreReinforced {
                    g: 1.0,
                    k1: 3.0,
                    k2: 2.0,
                },
                Material::CompressibleNeoHookean {
                    mu: 1.0,
                    lambda: 3.0,
                },
                Material::StVenantKirchhoff {
                    mu: 1.0,
                    lambda: 2.0,
                },
            ] {
                let fib: Vec<[f64; 3]> = (0..cv.nq()).flat_map(|_| fibres).collect();
                // a non-trivial initial deformation (isochoric, as incompressible laws need)
                let f0: Vec<M3> = (0..cv.nq())
                    .map(|q| {
                        let a = 1.0 + 0.1 * (q as f64).sin();
                        [[a, 0.05, 0.0], [0.0, 1.0 / a, 0.0], [0.0, 0.0, 1.0]]
                    })
                    .collect();
                let p = Params {
                    material: &law,
                    fibres: &fib,
                    families: 2,
                    f0: &f0,
                    body_force: [0.1, 0.0, -0.2],
                    body_force_field: None,
                    jacobian: true,
                };
                let worst =
                    fem::verify::element_mismatch(&state, &dir, 1e-6, |l| element(&p, &cv, l));
                assert!(
                    worst < 1e-7,
                    "{shape:?} {law:?}: relative mismatch {worst:.2e}"
                );
                // hyperelastic laws (all four, the incompressible ones as τ/J) have a
                // symmetric consistent Jacobian, also where J ≠ 1
                let (mut ke, mut re) = (vec![0.0; n * n], vec![0.0; n]);
                element(
                    &p,
                    &cv,
                    &mut Local {
                        state: &state,
                        ke: &mut ke,
                        re: &mut re,
                    },
                );
                let scale = ke.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let mut asym: f64 = 0.0;
                for i in 0..n {
                    for j in 0..n {
                        asym = asym.max((ke[i * n + j] - ke[j * n + i]).abs() / scale);
                    }
                }
                assert!(asym < 1e-12, "{shape:?} {law:?}: asymmetry {asym:.2e}");
            }
        }
    }
}
