//! Inertia: the solid's momentum balance with the acceleration term, integrated in time
//! by the generalized-α method (Chung & Hulbert 1993), of which the Newmark
//! average-acceleration (trapezoidal) scheme is the undamped member `ρ∞ = 1`.
//!
//! With `R(u; s)` the quasi-static residual of [`crate::kernel`] (internal minus external
//! forces at load factor `s`, the pressure equations included) and `M` the consistent
//! mass `M_ij = ∫_Ω₀ ρ₀ φ_i φ_j dΩ₀ δ_ab` on the displacement unknowns (constant: the
//! integrals are pulled back to the reference mesh), a step `n → n+1` of length `Δt`
//! solves
//!
//! `M a_{n+1−α_m} + (1 − α_f) R(u_{n+1}; s_{n+1}) + α_f R(u_n; s_n) = 0`,
//!
//! `a_{n+1−α_m} = (1 − α_m) a_{n+1} + α_m a_n`, with the Newmark relations
//! `u_{n+1} = u_n + Δt v_n + Δt² [(½ − β) a_n + β a_{n+1}]`,
//! `v_{n+1} = v_n + Δt [(1 − γ) a_n + γ a_{n+1}]`, and, for the spectral radius `ρ∞` at
//! infinite frequency chosen by the user,
//! `α_m = (2ρ∞ − 1)/(ρ∞ + 1)`, `α_f = ρ∞/(ρ∞ + 1)`, `γ = ½ − α_m + α_f`,
//! `β = ¼ (1 − α_m + α_f)²` — second order for every `ρ∞ ∈ [0, 1]`, unconditionally
//! stable for linear problems. The forces enter at `t_{n+1−α_f}` by averaging the
//! residuals (loads linear in the load factor, follower pressures at their own
//! configurations). Newton on `u_{n+1}` with `a_{n+1}(u_{n+1})` from the Newmark relation
//! has the Jacobian `(1 − α_f) K + (1 − α_m)/(β Δt²) M`, symmetric where `K` is: the
//! pressure rows are the constraint `(1 − α_f)(J − 1) = 0` at `t_{n+1}`.
//!
//! Written per step as `R_dyn(u) = c_k R(u) + c_m M u + b` with `c_k = 1 − α_f`,
//! `c_m = (1 − α_m)/(β Δt²)` and `b` from the committed state ([`StepTerms`]). At
//! convergence `R(u_{n+1}) = −(c_m M u_{n+1} + b)/c_k` on the free unknowns: the residual
//! of the next step's `α_f` term needs no extra assembly.
//!
//! The initial acceleration is consistent: `[M Bᵀ; B 0] [a₀; δp] = −R(u₀; s₀)` with `B`
//! the pressure coupling of the Jacobian (the acceleration keeps the incompressibility,
//! and the initial pressure is corrected by `δp`).

use fem::assembly::Local;
use fem::fe::CellValues;
use fem::sparse::SparseMatrix;

/// The generalized-α parameters of one `ρ∞`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneralizedAlpha {
    pub rho_infinity: f64,
    pub alpha_m: f64,
    pub alpha_f: f64,
    pub beta: f64,
    pub gamma: f64,
}

impl GeneralizedAlpha {
    /// The second-order member with high-frequency spectral radius `ρ∞ ∈ [0, 1]`.
    pub fn new(rho_infinity: f64) -> GeneralizedAlpha {
        let r = rho_infinity;
        let alpha_m = (2.0 * r - 1.0) / (r + 1.0);
        let alpha_f = r / (r + 1.0);
        let gamma = 0.5 - alpha_m + alpha_f;
        let beta = 0.25 * (1.0 - alpha_m + alpha_f).powi(2);
        GeneralizedAlpha {
            rho_infinity: r,
            alpha_m,
            alpha_f,
            beta,
            gamma,
        }
    }

    /// The amplification matrix of the undamped linear oscillator `ü + ω² u = 0` over one
    /// step `Ω = ω Δt`, on `(u, Δt v, Δt² a)` — its spectral radius is the damping the
    /// scheme gives (→ `ρ∞` as `Ω → ∞`, 1 as `Ω → 0`).
    pub fn amplification(&self, omega_dt: f64) -> [[f64; 3]; 3] {
        let GeneralizedAlpha {
            alpha_m: am,
            alpha_f: af,
            beta: b,
            gamma: g,
            ..
        } = *self;
        let w2 = omega_dt * omega_dt;
        // (1 − α_m) A₁ + α_m A₀ + (1 − α_f) Ω² U₁ + α_f Ω² U₀ = 0 with
        // U₁ = U₀ + V₀ + (½ − β) A₀ + β A₁, V₁ = V₀ + (1 − γ) A₀ + γ A₁ (scaled by Δt)
        let d = (1.0 - am) + (1.0 - af) * w2 * b;
        // A₁ = −[α_m A₀ + Ω² (U₀ + (1 − α_f)(V₀ + (½ − β) A₀))] / d
        let a = [
            -w2 / d,
            -(1.0 - af) * w2 / d,
            -(am + (1.0 - af) * w2 * (0.5 - b)) / d,
        ];
        let mut m = [[0.0; 3]; 3];
        for k in 0..3 {
            let e = |i: usize| if i == k { 1.0 } else { 0.0 };
            m[0][k] = e(0) + e(1) + (0.5 - b) * e(2) + b * a[k];
            m[1][k] = e(1) + (1.0 - g) * e(2) + g * a[k];
            m[2][k] = a[k];
        }
        m
    }

    /// The spectral radius of [`amplification`](Self::amplification) at `Ω = ωΔt`: the
    /// factor by which the scheme shrinks a free oscillation's amplitude per step
    /// (`‖Aⁿ‖^(1/n)` at n = 2⁴⁰, by repeated squaring with rescaling).
    pub fn spectral_radius(&self, omega_dt: f64) -> f64 {
        let mut m = self.amplification(omega_dt);
        let mut log_scale = 0.0;
        for _ in 0..40 {
            let mut p = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    p[i][j] = (0..3).map(|k| m[i][k] * m[k][j]).sum();
                }
            }
            let norm = p.iter().flatten().fold(0.0f64, |x, v| x.max(v.abs()));
            m = p.map(|r| r.map(|v| v / norm));
            log_scale = 2.0 * log_scale + norm.ln();
        }
        (log_scale / 2f64.powi(40)).exp()
    }
}

/// The inertia of a solid: the scheme, the mass matrix and the committed velocity,
/// acceleration and residual.
pub struct Inertia {
    pub scheme: GeneralizedAlpha,
    /// the consistent mass on the Jacobian's pattern (zero on the pressure unknowns)
    pub mass: SparseMatrix,
    pub v_n: Vec<f64>,
    pub a_n: Vec<f64>,
    /// `R(u_n; s_n)` on the free unknowns
    pub r_n: Vec<f64>,
    /// whether the initial acceleration has been set ([`crate::solver::SolidSolver::start_dynamics`])
    pub started: bool,
}

/// One step's terms: `R_dyn(u) = c_k R(u) + c_m M u + b`, Jacobian `c_k K + c_m M`.
pub struct StepTerms {
    pub dt: f64,
    pub c_k: f64,
    pub c_m: f64,
    pub b: Vec<f64>,
}

impl Inertia {
    /// The terms of a step of length `dt` from the committed state `u_n`.
    pub fn step_terms(&self, u_n: &[f64], dt: f64) -> StepTerms {
        let GeneralizedAlpha {
            alpha_m: am,
            alpha_f: af,
            beta,
            ..
        } = self.scheme;
        let c_m = (1.0 - am) / (beta * dt * dt);
        // M a_{n+1−α_m} = c_m M u + M [ (1 − α_m)(−u_n/(βΔt²) − v_n/(βΔt) − (1/(2β) − 1) a_n) + α_m a_n ]
        let known: Vec<f64> = (0..u_n.len())
            .map(|i| {
                (1.0 - am)
                    * (-u_n[i] / (beta * dt * dt)
                        - self.v_n[i] / (beta * dt)
                        - (0.5 / beta - 1.0) * self.a_n[i])
                    + am * self.a_n[i]
            })
            .collect();
        let mut b = vec![0.0; u_n.len()];
        self.mass.mul_vec(&known, &mut b);
        for (bi, ri) in b.iter_mut().zip(&self.r_n) {
            *bi += af * ri;
        }
        StepTerms {
            dt,
            c_k: 1.0 - af,
            c_m,
            b,
        }
    }

    /// `a_{n+1}` and `v_{n+1}` of the state `u` at the end of a step of length `dt`.
    pub fn rates(&self, u: &[f64], u_n: &[f64], dt: f64) -> (Vec<f64>, Vec<f64>) {
        let GeneralizedAlpha { beta, gamma, .. } = self.scheme;
        let a: Vec<f64> = (0..u.len())
            .map(|i| {
                (u[i] - u_n[i] - dt * self.v_n[i]) / (beta * dt * dt)
                    - (0.5 / beta - 1.0) * self.a_n[i]
            })
            .collect();
        let v = (0..u.len())
            .map(|i| self.v_n[i] + dt * ((1.0 - gamma) * self.a_n[i] + gamma * a[i]))
            .collect();
        (a, v)
    }

    /// Accept the step to `u` solved with `terms`: the new rates, and the residual
    /// `R(u) = −(c_m M u + b)/c_k` for the next step's `α_f` term.
    pub fn commit(&mut self, u: &[f64], u_n: &[f64], terms: &StepTerms) {
        let (a, v) = self.rates(u, u_n, terms.dt);
        let mut mu = vec![0.0; u.len()];
        self.mass.mul_vec(u, &mut mu);
        self.r_n = (0..u.len())
            .map(|i| -(terms.c_m * mu[i] + terms.b[i]) / terms.c_k)
            .collect();
        self.a_n = a;
        self.v_n = v;
    }

    /// `½ vᵀ M v` of the committed velocity.
    pub fn kinetic_energy(&self) -> f64 {
        let mut mv = vec![0.0; self.v_n.len()];
        self.mass.mul_vec(&self.v_n, &mut mv);
        0.5 * self.v_n.iter().zip(&mv).map(|(a, b)| a * b).sum::<f64>()
    }
}

/// The element mass `∫ ρ₀ φ_i φ_j dΩ₀ δ_ab` (`cv` on the reference mesh); no residual.
pub fn mass_element(rho: f64, cv: &CellValues, l: &mut Local) {
    let (d, nv, np) = (cv.dim, cv.nv(), cv.np());
    let n = nv * d + np;
    l.ke.fill(0.0);
    for q in 0..cv.nq() {
        let w = rho * cv.jxw[q];
        for i in 0..nv {
            let pi = cv.phi(q, i) * w;
            for j in 0..nv {
                let m = pi * cv.phi(q, j);
                for a in 0..d {
                    l.ke[(i * d + a) * n + j * d + a] += m;
                }
            }
        }
    }
}
