//! The Navier–Stokes element: residual and Jacobian from one routine.
//!
//! Weak form (paper eq. 9 with the ALE convective velocity of eq. 39–41 and the time
//! discretization of eq. 10): find `(v, p)` with, for all `(w, q)`,
//!
//! `R_w = ∫ w·ρ(c₀ v + h + (c·∇)v − f) dΩ + ∫ ∇w : 2η(γ̇)D(v) dΩ − ∫ p ∇·w dΩ (− ∫_Γ w·s dΓ) = 0`,
//! `R_q = −∫ q ∇·v dΩ = 0`,
//!
//! where `c = v − v_g` is the convective velocity relative to the grid velocity `v_g`
//! (zero on a fixed mesh), `c₀ v + h` the time derivative (backward Euler
//! `c₀ = 1/Δt, h = −vⁿ/Δt`; BDF2 `c₀ = 3/(2Δt), h = −(4vⁿ − vⁿ⁻¹)/(2Δt)`; steady
//! `c₀ = 0, h = 0`) and `η(γ̇)` the Carreau–Yasuda viscosity (eq. 7–8) — plus, in the
//! cells of a `[[fluid.artificial_viscosity]]` while it is on, a constant `η_a` (paper
//! section 5.3: an artificial viscosity in a closed valve's channel). The continuity
//! equation carries a minus sign so that the Stokes part of the Jacobian is symmetric.
//!
//! On a moving mesh the continuity equation is by default the conservative ALE mass
//! balance (the discrete geometric conservation law):
//! `R_q = −∫ q (∇·v − ∇·v_g + δₜJ/J) dΩ = 0`, with `J` the Jacobian determinant of the
//! map from the reference cell and `δₜJ = c₀J + h_J` its rate by the scheme that gives the
//! grid velocity. For `q = 1` on a cell it reads `δₜ|K| + ∫_∂K (v − v_g)·n dΓ = 0`: the
//! volume a cell gains in a step is the fluid that flows into it relative to its moving
//! boundary, to round-off. As `δₜJ → J ∇·v_g` it tends to eq. 9's `∇·v = 0`; the extra
//! terms do not depend on `(v, p)`, so the Jacobian is unchanged.
//!
//! With `fluid.convection = "extrapolated"` the convective velocity is `c = v* − v_g`
//! with `v*` extrapolated from the last steps (given at the nodes): the momentum
//! equation is linear in `v` (a semi-implicit, Oseen step), the outlets' backflow term
//! ([`backflow_facet`]) with it.
//!
//! Jacobian (eq. 11–14): the Newton linearization of the convective term,
//! `ρ[(c·∇)δv + (δv·∇)v]` (`ρ(c·∇)δv` with the extrapolated `c`), the viscous term with the viscosity of the current iterate
//! (successive substitution, eq. 14) and, when `full_newton_viscosity` is set, the
//! tangent of the viscosity `4 (η'/γ̇) (D∇φ_j)(D∇φ_i)` for strongly shear-thinning flow.

use crate::viscosity::CarreauYasuda;
use fem::assembly::Local;
use fem::fe::CellValues;

pub struct Params<'a> {
    pub rho: f64,
    pub viscosity: CarreauYasuda,
    /// coefficient of v in the discrete time derivative
    pub c0: f64,
    pub full_newton_viscosity: bool,
    /// compute the Jacobian (otherwise only the residual)
    pub jacobian: bool,
    /// in place of the Jacobian, its symmetric Stokes-like part `ρc₀M + viscous + pressure`
    /// (no convection, viscosity frozen): the matrix of the symmetric corrections
    pub symmetric_only: bool,
    pub body_force: &'a (dyn Fn([f64; 3]) -> [f64; 3] + Sync),
}

/// Element residual (and Jacobian). `hist` and `grid` are the history term `h` and the
/// grid velocity at the element's velocity nodes (`i * dim + c`); `volume_rate`, on a
/// moving mesh with the conservative continuity, `δₜJ/J` at the quadrature points;
/// `extrapolated`, with the semi-implicit convection, `v*` at the velocity nodes;
/// `added_eta` the cell's artificial viscosity `η_a` (0 outside one).
#[allow(clippy::too_many_arguments)]
pub fn element(
    p: &Params,
    cv: &CellValues,
    hist: &[f64],
    grid: &[f64],
    volume_rate: Option<&[f64]>,
    extrapolated: Option<&[f64]>,
    added_eta: f64,
    l: &mut Local,
) {
    let (d, nv, np) = (cv.dim, cv.nv(), cv.np());
    let n = nv * d + np;
    let pofs = nv * d;
    let st = l.state;
    let mut cgrad = vec![0.0; nv];
    let mut dgrad = vec![[0.0; 3]; nv];
    for q in 0..cv.nq() {
        let w = cv.jxw[q];
        let g = &cv.grads[q * nv..(q + 1) * nv];
        let psi = &cv.psi[q * np..(q + 1) * np];
        let (mut u, mut h, mut ug, mut gu) = ([0.0; 3], [0.0; 3], [0.0; 3], [[0.0; 3]; 3]);
        let mut ue = [0.0; 3];
        for i in 0..nv {
            let phi = cv.phi(q, i);
            for a in 0..d {
                let ui = st[i * d + a];
                u[a] += phi * ui;
                h[a] += phi * hist[i * d + a];
                ug[a] += phi * grid[i * d + a];
                if let Some(e) = extrapolated {
                    ue[a] += phi * e[i * d + a];
                }
                for b in 0..d {
                    gu[a][b] += ui * g[i][b];
                }
            }
        }
        let pr: f64 = (0..np).map(|k| psi[k] * st[pofs + k]).sum();
        let mut dv = [[0.0; 3]; 3];
        let mut dd = 0.0;
        for a in 0..d {
            for b in 0..d {
                dv[a][b] = 0.5 * (gu[a][b] + gu[b][a]);
                dd += dv[a][b] * dv[a][b];
            }
        }
        let gamma = (2.0 * dd).sqrt();
        let (eta, deta) = p.viscosity.eval(gamma);
        let eta = eta + added_eta;
        let uc = if extrapolated.is_some() { ue } else { u };
        let c = [uc[0] - ug[0], uc[1] - ug[1], uc[2] - ug[2]];
        let f = (p.body_force)(cv.x[q]);
        let div = gu[0][0] + gu[1][1] + gu[2][2];
        // pointwise momentum "strong part" multiplying φ_i
        let mut m = [0.0; 3];
        for a in 0..d {
            let conv: f64 = (0..d).map(|b| c[b] * gu[a][b]).sum();
            m[a] = p.rho * (p.c0 * u[a] + h[a] + conv - f[a]);
        }
        for i in 0..nv {
            let phi = cv.phi(q, i);
            for a in 0..d {
                let visc: f64 = (0..d).map(|b| 2.0 * eta * dv[a][b] * g[i][b]).sum();
                l.re[i * d + a] += w * (m[a] * phi + visc - pr * g[i][a]);
            }
        }
        // the conservative ALE mass balance: ∇·v − ∇·v_g + δₜJ/J
        let div = match volume_rate {
            Some(rate) => {
                let mut div_g = 0.0;
                for i in 0..nv {
                    for a in 0..d {
                        div_g += grid[i * d + a] * g[i][a];
                    }
                }
                div - div_g + rate[q]
            }
            None => div,
        };
        for k in 0..np {
            l.re[pofs + k] -= w * psi[k] * div;
        }
        if !p.jacobian {
            continue;
        }
        let newton_visc = p.full_newton_viscosity && deta != 0.0 && !p.symmetric_only;
        let rho_conv = if p.symmetric_only { 0.0 } else { p.rho };
        // (δv·∇)v: none where c does not depend on v
        let rho_dconv = if extrapolated.is_some() {
            0.0
        } else {
            rho_conv
        };
        for i in 0..nv {
            cgrad[i] = (0..d).map(|b| c[b] * g[i][b]).sum();
            if newton_visc {
                for a in 0..d {
                    dgrad[i][a] = (0..d).map(|b| dv[a][b] * g[i][b]).sum();
                }
            }
        }
        let ke = &mut *l.ke;
        for i in 0..nv {
            let phi_i = cv.phi(q, i);
            for j in 0..nv {
                let phi_j = cv.phi(q, j);
                let gij = g[i][0] * g[j][0] + g[i][1] * g[j][1] + g[i][2] * g[j][2];
                let s = w * ((p.rho * p.c0 * phi_j + rho_conv * cgrad[j]) * phi_i + eta * gij);
                let rr = w * rho_dconv * phi_i * phi_j;
                for a in 0..d {
                    let row = (i * d + a) * n + j * d;
                    ke[row + a] += s;
                    for b in 0..d {
                        let mut v = rr * gu[a][b] + w * eta * g[j][a] * g[i][b];
                        if newton_visc {
                            v += w * 4.0 * deta * dgrad[j][b] * dgrad[i][a];
                        }
                        ke[row + b] += v;
                    }
                }
            }
            for a in 0..d {
                for k in 0..np {
                    let v = -w * psi[k] * g[i][a];
                    ke[(i * d + a) * n + pofs + k] += v;
                    ke[(pofs + k) * n + i * d + a] += v;
                }
            }
        }
    }
}

/// Backflow stabilization on an outlet facet (Moghadam et al. 2011; Bazilevs et al.
/// 2009): `R_w += −(β ρ / 2) ∫_Γ (c·n)₋ v·w dΓ`, `(x)₋ = min(x, 0)`, with `c = v` (the
/// implicit convection) or `c = v*`, the extrapolated velocity of the semi-implicit step
/// (`convective`, the element's velocity DOFs like `l.state`): then the term is linear
/// in `v`, as the Oseen step's convection is. Where fluid enters through the outlet it
/// is a traction against the velocity that takes out what the convective term's
/// boundary flux `(ρ/2)(v·n)|v|²` brings in (for β = 1); where the flow is outward it is
/// zero. Jacobian where `c·n < 0`: `−(βρ/2) ∫ φ_i φ_j ((v·n) δ_ab + v_a n_b) dΓ`
/// implicit, `−(βρ/2) ∫ φ_i φ_j (v*·n) δ_ab dΓ` extrapolated. `fv` holds the cell's
/// basis at the facet's quadrature points; the element's velocity DOFs are
/// `l.state[i * dim + a]`.
pub fn backflow_facet(
    beta_rho: f64,
    fv: &fem::fe::FacetValues,
    convective: Option<&[f64]>,
    jacobian: bool,
    l: &mut Local,
) {
    let d = fv.dim;
    let nv = fv.tab().nv;
    let n_all = l.re.len();
    let st = l.state;
    for q in 0..fv.nq() {
        let n = fv.normals[q];
        let (mut v, mut c) = ([0.0; 3], [0.0; 3]);
        for i in 0..nv {
            for a in 0..d {
                v[a] += fv.phi(q, i) * st[i * d + a];
                c[a] += fv.phi(q, i) * convective.map_or(st[i * d + a], |e| e[i * d + a]);
            }
        }
        let cn: f64 = (0..d).map(|a| c[a] * n[a]).sum();
        if cn >= 0.0 {
            continue;
        }
        let w = -0.5 * beta_rho * fv.jxw[q];
        for i in 0..nv {
            let phi = fv.phi(q, i);
            for a in 0..d {
                l.re[i * d + a] += w * cn * v[a] * phi;
            }
        }
        if !jacobian {
            continue;
        }
        for i in 0..nv {
            let pi = fv.phi(q, i);
            for j in 0..nv {
                let pij = w * pi * fv.phi(q, j);
                for a in 0..d {
                    let row = (i * d + a) * n_all + j * d;
                    l.ke[row + a] += pij * cn;
                    if convective.is_none() {
                        for b in 0..d {
                            l.ke[row + b] += pij * v[a] * n[b];
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Jacobian is the derivative of the residual: directional finite differences on
    /// a curved cell, with convection, a moving grid, BDF2-like time terms and a strongly
    /// shear-thinning Carreau–Yasuda viscosity with the full Newton tangent.
    #[test]
    fn jacobian_matches_finite_differences_of_the_residual() {
        for shape in fsi_tests::SHAPES {
            let (dm, cv) = fsi_tests::curved_cell(shape);
            let n = dm.dofs_per_cell();
            let nvd = dm.nodes_per_cell * dm.dim;
            let hist: Vec<f64> = (0..nvd).map(|i| (i as f64 * 0.37).sin()).collect();
            let grid: Vec<f64> = (0..nvd).map(|i| 0.3 * (i as f64 * 0.11).cos()).collect();
            let state: Vec<f64> = (0..n)
                .map(|i| ((i * 7919) % 13) as f64 / 6.0 - 1.0)
                .collect();
            let dir: Vec<f64> = (0..n)
                .map(|i| ((i * 104729) % 17) as f64 / 17.0 - 0.5)
                .collect();
            let f = |x: [f64; 3]| [x[1], -x[0], 0.5];
            let rate: Vec<f64> = (0..cv.nq()).map(|q| 0.2 * (q as f64).sin()).collect();
            for (visc, full) in [
                (CarreauYasuda::newtonian(0.8), false),
                (
                    CarreauYasuda {
                        eta0: 0.5,
                        eta_inf: 0.05,
                        lambda: 3.0,
                        a: 0.644,
                        n: 0.392,
                    },
                    true,
                ),
            ] {
                let p = Params {
                    rho: 1.3,
                    viscosity: visc,
                    c0: 20.0,
                    full_newton_viscosity: full,
                    jacobian: true,
                    symmetric_only: false,
                    body_force: &f,
                };
                // the convective velocity the iterate's, and an extrapolated one
                let ext: Vec<f64> = (0..nvd).map(|i| 0.7 * (i as f64 * 0.23).sin()).collect();
                // with an artificial viscosity too
                for (e, added) in [(None, 0.0), (Some(ext.as_slice()), 0.0), (None, 0.37)] {
                    let worst = fem::verify::element_mismatch(&state, &dir, 1e-6, |l| {
                        element(&p, &cv, &hist, &grid, Some(&rate), e, added, l)
                    });
                    assert!(
                        worst < 1e-7,
                        "{shape:?} full={full} extrapolated={} added eta {added}: relative mismatch {worst:.2e}",
                        e.is_some()
                    );
                }
            }
        }
    }
}
