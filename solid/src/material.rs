//! Constitutive laws in the current configuration: the (extra) Cauchy stress `τ(F)` and
//! its spatial tangent `c` with `δτ = c : ∇δx`, where a variation `δx` of the positions
//! changes the deformation gradient by `δF = (∇δx) F` (∇ with respect to the current
//! configuration; paper eq. 29–34, written here as `δτ_ij = c_ijkl (∇δx)_kl` with
//! `(∇δx)_kl = ∂δx_k/∂x_l`).
//!
//! * incompressible neo-Hookean (eq. 18, 32): `τ = G (B − I)`, `B = F Fᵀ`,
//!   `δτ = G (L B + B Lᵀ)`, `L = ∇δx`;
//! * fibre-reinforced (eq. 20–22, 33 — in the standard Holzapfel–Gasser–Ogden form, the
//!   paper's eq. 21–22 contain typos): matrix `G_m (B − I)` plus, per fibre family with
//!   reference direction `a₀`, `τ_f = 2 ψ'(I₄) a a`, `a = F a₀`, `I₄ = a₀·C·a₀ = |a|²`,
//!   `ψ' = k₁ (I₄ − 1) exp(k₂ (I₄ − 1)²)` — that is `2 k₁ I₄ (I₄ − 1) e^{k₂(I₄−1)²} e e`
//!   with `e = a/√I₄` — and fibres carry tension only (`τ_f = 0` for `I₄ ≤ 1`);
//!   `δτ_f = 4 ψ'' (a·L a) a a + 2 ψ' (L a a + a L a)`;
//! * compressible neo-Hookean: `σ = (μ/J)(B − I) + (λ ln J / J) I`;
//! * St Venant–Kirchhoff: `σ = F S Fᵀ / J`, `S = λ tr(E) I + 2μ E`, `E = (C − I)/2`.
//!
//! Incompressible laws give the extra stress (the pressure comes from the mixed
//! formulation) as `τ/J`, `τ` the Kirchhoff stress of the energy
//! `W = G/2 (I₁ − 3) − G ln J (+ Σ ψ(I₄))` — the paper's `G (B − I) + Σ τ_f e e` where
//! `J = 1`, and hyperelastic also where the weak constraint leaves `J ≠ 1` (inside the
//! elements, during Newton), so that with dead loads the Jacobian is symmetric and the
//! solver can use a symmetric factorization. Compressible laws give the full Cauchy
//! stress.

use serde::Deserialize;

pub type M3 = [[f64; 3]; 3];
/// `c[i][j][k][l]`
pub type T4 = [[[[f64; 3]; 3]; 3]; 3];

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", tag = "law", deny_unknown_fields)]
pub enum Material {
    NeoHookean { g: f64 },
    FibreReinforced { g: f64, k1: f64, k2: f64 },
    CompressibleNeoHookean { mu: f64, lambda: f64 },
    StVenantKirchhoff { mu: f64, lambda: f64 },
}

/// Matrix product `a b`.
pub fn mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

pub fn transpose(a: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

pub fn det(f: &M3) -> f64 {
    f[0][0] * (f[1][1] * f[2][2] - f[1][2] * f[2][1])
        - f[0][1] * (f[1][0] * f[2][2] - f[1][2] * f[2][0])
        + f[0][2] * (f[1][0] * f[2][1] - f[1][1] * f[2][0])
}

fn delta(i: usize, j: usize) -> f64 {
    if i == j {
        1.0
    } else {
        0.0
    }
}

impl Material {
    pub fn is_incompressible(&self) -> bool {
        matches!(
            self,
            Material::NeoHookean { .. } | Material::FibreReinforced { .. }
        )
    }

    /// The shear modulus of an incompressible law (the scale of its stresses); 1 for the
    /// compressible laws, whose pressure DOF is a stress already.
    pub fn incompressible_modulus(&self) -> f64 {
        match *self {
            Material::NeoHookean { g } | Material::FibreReinforced { g, .. } => g,
            _ => 1.0,
        }
    }

    /// Check the parameters; the message names the key below `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        let positive = |k: &str, v: f64| {
            if v > 0.0 {
                Ok(())
            } else {
                Err(format!("{prefix}.{k} = {v}: must be positive"))
            }
        };
        match *self {
            Material::NeoHookean { g } => positive("g", g),
            Material::FibreReinforced { g, k1, k2 } => {
                positive("g", g)?;
                positive("k1", k1)?;
                if k2 >= 0.0 {
                    Ok(())
                } else {
                    Err(format!("{prefix}.k2 = {k2}: must be >= 0"))
                }
            }
            Material::CompressibleNeoHookean { mu, lambda }
            | Material::StVenantKirchhoff { mu, lambda } => {
                positive("mu", mu)?;
                if lambda >= 0.0 {
                    Ok(())
                } else {
                    Err(format!("{prefix}.lambda = {lambda}: must be >= 0"))
                }
            }
        }
    }

    /// The strain energy per unit reference volume at `f` whose derivative is the
    /// stress of [`eval`](Self::eval): `δW = J σ : L` for `δF = L F` (`J = det F`):
    /// `G/2 (I₁ − 3) − G ln J (+ Σ k₁/(2k₂) (e^{k₂(I₄−1)²} − 1)` over fibres in tension)
    /// for the incompressible laws (whose `σ` is `τ/J`, the pressure apart),
    /// `μ/2 (I₁ − 3) − μ ln J + λ/2 (ln J)²` (compressible neo-Hookean) and
    /// `λ/2 (tr E)² + μ E : E` (St Venant–Kirchhoff).
    pub fn energy(&self, f: &M3, fibres: &[[f64; 3]]) -> f64 {
        let c = mul(&transpose(f), f);
        let i1 = c[0][0] + c[1][1] + c[2][2];
        let lnj = det(f).ln();
        match *self {
            Material::NeoHookean { g } => 0.5 * g * (i1 - 3.0) - g * lnj,
            Material::FibreReinforced { g, k1, k2 } => {
                let mut w = 0.5 * g * (i1 - 3.0) - g * lnj;
                for a0 in fibres {
                    let i4: f64 = (0..3)
                        .map(|i| (0..3).map(|k| a0[i] * c[i][k] * a0[k]).sum::<f64>())
                        .sum();
                    let x = i4 - 1.0;
                    if x > 0.0 {
                        w += if k2 > 0.0 {
                            k1 / (2.0 * k2) * ((k2 * x * x).exp() - 1.0)
                        } else {
                            0.5 * k1 * x * x
                        };
                    }
                }
                w
            }
            Material::CompressibleNeoHookean { mu, lambda } => {
                0.5 * mu * (i1 - 3.0) - mu * lnj + 0.5 * lambda * lnj * lnj
            }
            Material::StVenantKirchhoff { mu, lambda } => {
                let e = |i: usize, j: usize| 0.5 * (c[i][j] - delta(i, j));
                let tr = e(0, 0) + e(1, 1) + e(2, 2);
                let ee: f64 = (0..3)
                    .map(|i| (0..3).map(|j| e(i, j) * e(i, j)).sum::<f64>())
                    .sum();
                0.5 * lambda * tr * tr + mu * ee
            }
        }
    }

    /// Stress and tangent at deformation gradient `f` with reference fibre directions
    /// `fibres` (unit vectors; used by the fibre-reinforced law only).
    pub fn eval(&self, f: &M3, fibres: &[[f64; 3]]) -> (M3, T4) {
        let b = mul(f, &transpose(f));
        let mut s = [[0.0; 3]; 3];
        let mut c: T4 = [[[[0.0; 3]; 3]; 3]; 3];
        // G (B − I) and G (L B + B Lᵀ)
        let neo = |g: f64, s: &mut M3, c: &mut T4| {
            for i in 0..3 {
                for j in 0..3 {
                    s[i][j] += g * (b[i][j] - delta(i, j));
                    for k in 0..3 {
                        for l in 0..3 {
                            c[i][j][k][l] += g * (delta(i, k) * b[l][j] + b[i][l] * delta(j, k));
                        }
                    }
                }
            }
        };
        match *self {
            Material::NeoHookean { g } => neo(g, &mut s, &mut c),
            Material::FibreReinforced { g, k1, k2 } => {
                neo(g, &mut s, &mut c);
                for a0 in fibres {
                    let a: [f64; 3] = [0, 1, 2].map(|i| (0..3).map(|k| f[i][k] * a0[k]).sum());
                    let i4: f64 = a.iter().map(|v| v * v).sum();
                    if i4 <= 1.0 {
                        continue; // fibres carry tension only
                    }
                    let x = i4 - 1.0;
                    let e = (k2 * x * x).exp();
                    let d1 = k1 * x * e; // ψ'
                    let d2 = k1 * e * (1.0 + 2.0 * k2 * x * x); // ψ''
                    for i in 0..3 {
                        for j in 0..3 {
                            s[i][j] += 2.0 * d1 * a[i] * a[j];
                            for k in 0..3 {
                                for l in 0..3 {
                                    c[i][j][k][l] += 4.0 * d2 * a[i] * a[j] * a[k] * a[l]
                                        + 2.0
                                            * d1
                                            * (delta(i, k) * a[l] * a[j]
                                                + a[i] * delta(j, k) * a[l]);
                                }
                            }
                        }
                    }
                }
            }
            Material::CompressibleNeoHookean { mu, lambda } => {
                let j = det(f);
                let lnj = j.ln();
                for i in 0..3 {
                    for m in 0..3 {
                        s[i][m] = mu / j * (b[i][m] - delta(i, m)) + lambda * lnj / j * delta(i, m);
                    }
                }
                for i in 0..3 {
                    for m in 0..3 {
                        for k in 0..3 {
                            for l in 0..3 {
                                c[i][m][k][l] = -s[i][m] * delta(k, l)
                                    + mu / j * (delta(i, k) * b[l][m] + b[i][l] * delta(m, k))
                                    + lambda / j * delta(i, m) * delta(k, l);
                            }
                        }
                    }
                }
            }
            Material::StVenantKirchhoff { mu, lambda } => {
                let j = det(f);
                let cg = mul(&transpose(f), f);
                let mut e = [[0.0; 3]; 3];
                for i in 0..3 {
                    for m in 0..3 {
                        e[i][m] = 0.5 * (cg[i][m] - delta(i, m));
                    }
                }
                let tr = e[0][0] + e[1][1] + e[2][2];
                let mut pk2 = [[0.0; 3]; 3];
                for i in 0..3 {
                    for m in 0..3 {
                        pk2[i][m] = lambda * tr * delta(i, m) + 2.0 * mu * e[i][m];
                    }
                }
                let tau = mul(&mul(f, &pk2), &transpose(f)); // Kirchhoff stress
                for i in 0..3 {
                    for m in 0..3 {
                        s[i][m] = tau[i][m] / j;
                    }
                }
                for i in 0..3 {
                    for m in 0..3 {
                        for k in 0..3 {
                            for l in 0..3 {
                                c[i][m][k][l] = -s[i][m] * delta(k, l)
                                    + (delta(i, k) * tau[l][m]
                                        + tau[i][l] * delta(m, k)
                                        + lambda * b[i][m] * b[k][l]
                                        + mu * (b[i][k] * b[l][m] + b[i][l] * b[k][m]))
                                        / j;
                            }
                        }
                    }
                }
            }
        }
        if self.is_incompressible() {
            // Kirchhoff τ → Cauchy τ/J, δ(τ/J) = (c : L)/J − (τ/J) tr L
            let j = det(f);
            for i in 0..3 {
                for m in 0..3 {
                    s[i][m] /= j;
                }
            }
            for i in 0..3 {
                for m in 0..3 {
                    for k in 0..3 {
                        for l in 0..3 {
                            c[i][m][k][l] = c[i][m][k][l] / j - s[i][m] * delta(k, l);
                        }
                    }
                }
            }
        }
        (s, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn laws() -> Vec<Material> {
        vec![
            Material::NeoHookean { g: 1.7 },
            Material::FibreReinforced {
                g: 3.0,
                k1: 2.4,
                k2: 0.8,
            },
            Material::CompressibleNeoHookean {
                mu: 1.3,
                lambda: 4.0,
            },
            Material::StVenantKirchhoff {
                mu: 0.9,
                lambda: 2.1,
            },
        ]
    }

    fn fibres() -> Vec<[f64; 3]> {
        let s = (0.5f64).sqrt();
        vec![[s, s, 0.0], [s, -s * 0.6, s * 0.8]]
    }

    /// Every tangent against a central difference of its stress, δF = (∇δx) F, for
    /// several deformations (stretch, shear, compression, large rotation); relative error
    /// below 1e-6 of the tangent's size.
    #[test]
    fn tangents_match_finite_differences_of_the_stress() {
        let fs: Vec<M3> = vec![
            [[1.3, 0.2, -0.1], [0.05, 0.9, 0.3], [0.1, -0.2, 1.1]],
            [[2.0, 0.0, 0.0], [0.0, 0.75, 0.0], [0.0, 0.0, 0.7]],
            [[0.6, 0.1, 0.0], [0.0, 1.2, 0.1], [0.2, 0.0, 1.4]],
            [[0.0, -1.1, 0.2], [1.2, 0.1, 0.0], [0.1, 0.3, 0.9]],
        ];
        let fib = fibres();
        for law in laws() {
            for f in &fs {
                assert!(det(f) > 0.0);
                let (_, c) = law.eval(f, &fib);
                let scale = c
                    .iter()
                    .flatten()
                    .flatten()
                    .flatten()
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                let h = 1e-6;
                for k in 0..3 {
                    for l in 0..3 {
                        let perturb = |sgn: f64| {
                            let mut g = *f;
                            for i in 0..3 {
                                for j in 0..3 {
                                    // (I + h E_kl) F
                                    g[i][j] += sgn * h * delta(i, k) * f[l][j];
                                }
                            }
                            law.eval(&g, &fib).0
                        };
                        let (sp, sm) = (perturb(1.0), perturb(-1.0));
                        for i in 0..3 {
                            for j in 0..3 {
                                let fd = (sp[i][j] - sm[i][j]) / (2.0 * h);
                                let err = (fd - c[i][j][k][l]).abs() / scale;
                                assert!(
                                    err < 1e-6,
                                    "{law:?} F={f:?}: c[{i}][{j}][{k}][{l}] = {} vs {fd}",
                                    c[i][j][k][l]
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// The energy's derivative is the stress: `(W(F + h L F) − W(F − h L F))/(2h)` against
    /// `J σ : L` for every law, at deformations with `J ≠ 1`.
    #[test]
    fn the_energy_derivative_is_the_stress() {
        let fs: Vec<M3> = vec![
            [[1.3, 0.2, -0.1], [0.05, 0.9, 0.3], [0.1, -0.2, 1.1]],
            [[0.6, 0.1, 0.0], [0.0, 1.2, 0.1], [0.2, 0.0, 1.4]],
        ];
        let l: M3 = [[0.3, -0.2, 0.1], [0.4, 0.1, -0.3], [0.0, 0.2, -0.1]];
        let fib = fibres();
        for law in laws() {
            for f in &fs {
                let (s, _) = law.eval(f, &fib);
                let j = det(f);
                let exact: f64 = (0..3)
                    .map(|a| (0..3).map(|b| j * s[a][b] * l[a][b]).sum::<f64>())
                    .sum();
                let h = 1e-6;
                let w = |sgn: f64| {
                    let lf = mul(&l, f);
                    let mut g = *f;
                    for a in 0..3 {
                        for b in 0..3 {
                            g[a][b] += sgn * h * lf[a][b];
                        }
                    }
                    law.energy(&g, &fib)
                };
                let fd = (w(1.0) - w(-1.0)) / (2.0 * h);
                assert!(
                    (fd - exact).abs() < 1e-7 * exact.abs().max(1.0),
                    "{law:?}: dW {fd} vs J sigma : L {exact}"
                );
            }
        }
    }

    #[test]
    fn stresses_are_symmetric_and_vanish_undeformed() {
        let id: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let f: M3 = [[1.3, 0.2, -0.1], [0.05, 0.9, 0.3], [0.1, -0.2, 1.1]];
        for law in laws() {
            let (s0, _) = law.eval(&id, &fibres());
            assert!(s0.iter().flatten().all(|v| v.abs() < 1e-14), "{law:?}");
            let (s, _) = law.eval(&f, &fibres());
            for i in 0..3 {
                for j in 0..3 {
                    assert!((s[i][j] - s[j][i]).abs() < 1e-13);
                }
            }
        }
    }

    /// Uniaxial incompressible stretch λ: σ_xx − σ_yy = G (λ² − 1/λ) (section 4.2.1); fibres
    /// across the loading direction are compressed and carry nothing.
    #[test]
    fn uniaxial_neo_hookean_stress() {
        for lam in [0.6f64, 1.0, 2.0, 4.0] {
            let t = 1.0 / lam.sqrt();
            let f: M3 = [[lam, 0.0, 0.0], [0.0, t, 0.0], [0.0, 0.0, t]];
            let (s, _) = Material::NeoHookean { g: 2.0 }.eval(&f, &[]);
            assert!((s[0][0] - s[1][1] - 2.0 * (lam * lam - 1.0 / lam)).abs() < 1e-13);
            let (sf, _) = Material::FibreReinforced {
                g: 2.0,
                k1: 5.0,
                k2: 1.0,
            }
            .eval(&f, &[[0.0, 1.0, 0.0]]);
            if lam > 1.0 {
                assert_eq!(sf, s, "compressed fibres carry no stress");
            }
        }
    }
}
