//! Exact solutions used for boundary data, initial conditions and errors.
//!
//! * Beltrami flow (Ethier & Steinman 1994; paper eq. 66–67, upper signs), a solution of the
//!   unsteady Navier–Stokes equations with density ρ and kinematic viscosity ν = μ/ρ in
//!   which the time derivative balances diffusion (`Δu = −d² u`) and the convective
//!   term balances the pressure gradient. The decay is `e^{−ν d² t}` for the velocity and
//!   `e^{−2ν d² t}` for the pressure; the pressure is the *kinematic* pressure times ρ.
//!   The sign of `p` is checked against the equations in the tests (a widely copied code
//!   has it wrong).
//! * Poiseuille flow between plates `y ∈ [−h, h]`.

/// 2D Taylor–Green vortices `u = (−cos kx sin ky, sin kx cos ky) e^{−2νk²t}`,
/// `p = −ρ (cos 2kx + cos 2ky)/4 e^{−4νk²t}`: an exact unsteady Navier–Stokes solution.
#[derive(Clone, Copy, Debug)]
pub struct TaylorGreen {
    pub k: f64,
    pub nu: f64,
    pub rho: f64,
}

impl TaylorGreen {
    pub fn velocity(&self, x: [f64; 3], t: f64) -> [f64; 3] {
        let (k, e) = (self.k, (-2.0 * self.nu * self.k * self.k * t).exp());
        [
            -(k * x[0]).cos() * (k * x[1]).sin() * e,
            (k * x[0]).sin() * (k * x[1]).cos() * e,
            0.0,
        ]
    }

    pub fn pressure(&self, x: [f64; 3], t: f64) -> f64 {
        let k = self.k;
        -self.rho * ((2.0 * k * x[0]).cos() + (2.0 * k * x[1]).cos()) / 4.0
            * (-4.0 * self.nu * k * k * t).exp()
    }
}

/// Pulsatile (Womersley) flow between plates `y = c ± h` driven by the body force
/// `f = A cos(ωt) e_x`: `u = Re[(A/(iωρ)) (1 − cosh(λ(y−c))/cosh(λh)) e^{iωt}]`,
/// `λ = sqrt(iω/ν)`, `p = 0`.
#[derive(Clone, Copy, Debug)]
pub struct Womersley {
    pub amplitude: f64,
    pub omega: f64,
    pub centre: f64,
    pub half_width: f64,
    pub nu: f64,
    pub rho: f64,
}

#[derive(Clone, Copy, Debug)]
struct C(f64, f64);

impl C {
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    fn exp(self) -> C {
        let r = self.0.exp();
        C(r * self.1.cos(), r * self.1.sin())
    }
}

impl Womersley {
    pub fn velocity(&self, x: [f64; 3], t: f64) -> [f64; 3] {
        let k = (self.omega / (2.0 * self.nu)).sqrt();
        let lam = C(k, k); // sqrt(iω/ν)
                           // cosh(λy)/cosh(λh) as e^{λ(|y|−h)} (1 + e^{−2λ|y|})/(1 + e^{−2λh}): finite for
                           // any Womersley number (cosh(λh) itself overflows beyond kh ≈ 710, ν = 1e-6
                           // on the unit channel)
        let y = (x[1] - self.centre).abs();
        let h = self.half_width;
        let decay = |s: f64| lam.mul(C(-2.0 * s, 0.0)).exp().add(C(1.0, 0.0));
        let ratio = lam.mul(C(y - h, 0.0)).exp().mul(decay(y)).div(decay(h));
        let pre = C(self.amplitude, 0.0).div(C(0.0, self.omega * self.rho));
        let u = pre
            .mul(C(1.0 - ratio.0, -ratio.1))
            .mul(C((self.omega * t).cos(), (self.omega * t).sin()));
        [u.0, 0.0, 0.0]
    }
}

impl C {
    fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
    fn scale(self, s: f64) -> C {
        C(self.0 * s, self.1 * s)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    /// `e^{iθ}`
    fn cis(theta: f64) -> C {
        C(theta.cos(), theta.sin())
    }
}

/// Bessel functions `J0(z), J1(z)` of a complex argument by their power series (to
/// round-off for `|z|` up to about 25: beyond, [`WomersleyPipe`] refuses the harmonic).
fn bessel_j01(z: C) -> (C, C) {
    let q = z.mul(z).scale(-0.25);
    let (mut t0, mut t1) = (C(1.0, 0.0), z.scale(0.5));
    let (mut j0, mut j1) = (t0, t1);
    for m in 1..200 {
        t0 = t0.mul(q).scale(1.0 / (m * m) as f64);
        t1 = t1.mul(q).scale(1.0 / (m * (m + 1)) as f64);
        j0 = j0.add(t0);
        j1 = j1.add(t1);
        if t0.abs() <= 1e-17 * j0.abs()
            && t1.abs() <= 1e-17 * j1.abs().max(f64::MIN_POSITIVE)
            && m > 4
        {
            break;
        }
    }
    (j0, j1)
}

/// The largest Womersley number of a harmonic [`WomersleyPipe`] takes.
pub const MAX_WOMERSLEY: f64 = 25.0;

/// Womersley flow in a straight circular pipe of radius `a` for a periodic flow rate
/// `Q(t) = Q_0 + Σ_k Re(Q_k e^{ikωt})` (Womersley 1955): per harmonic, with
/// `α_k = a √(kω/ν)` and `Λ_k = i^{3/2} α_k`,
/// `u_k(r) = (Q_k / πa²) (1 − J0(Λ_k r/a)/J0(Λ_k)) / (1 − 2J1(Λ_k)/(Λ_k J0(Λ_k)))`,
/// and the mean's Poiseuille profile `2Q_0/(πa²) (1 − r²/a²)`. The pressure gradient
/// `−∂p/∂z = Re(A_k e^{ikωt})`, `A_k = iρkω Q_k / (πa² (1 − 2J1/(ΛJ0)))` (`8μQ_0/(πa⁴)` for
/// the mean), and the wall shear stress `τ = −μ ∂u/∂r (a)`.
#[derive(Clone, Debug)]
pub struct WomersleyPipe {
    pub radius: f64,
    pub rho: f64,
    pub mu: f64,
    pub omega: f64,
    /// Q_0
    pub mean: f64,
    /// per harmonic k ≥ 1: Q_k, Λ_k, J0(Λ_k), J1(Λ_k), the flow factor 1 − 2J1/(ΛJ0)
    modes: Vec<(usize, C, C, C, C, C)>,
}

impl WomersleyPipe {
    /// The series of the periodic flow `q(t)` (period `period`) up to `harmonics`,
    /// from 4096 samples over a period.
    pub fn from_flow(
        q: impl Fn(f64) -> f64,
        period: f64,
        harmonics: usize,
        radius: f64,
        rho: f64,
        mu: f64,
    ) -> Result<WomersleyPipe, String> {
        if !(period > 0.0 && radius > 0.0 && rho > 0.0 && mu > 0.0) {
            return Err(format!(
                "womersley: period {period}, radius {radius}, density {rho}, viscosity {mu} must be positive"
            ));
        }
        let omega = 2.0 * std::f64::consts::PI / period;
        let n = 4096;
        let samples: Vec<f64> = (0..n).map(|j| q(period * j as f64 / n as f64)).collect();
        let mean = samples.iter().sum::<f64>() / n as f64;
        let mut modes = Vec::new();
        for k in 1..=harmonics {
            let mut qk = C(0.0, 0.0);
            for (j, v) in samples.iter().enumerate() {
                let th = -(((k * j) % n) as f64) * 2.0 * std::f64::consts::PI / n as f64;
                qk = qk.add(C::cis(th).scale(2.0 * v / n as f64));
            }
            // a harmonic the flow does not have is left out (a pure cos ωt has one)
            let scale = samples.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if qk.abs() <= 1e-12 * scale {
                continue;
            }
            let alpha = radius * (k as f64 * omega * rho / mu).sqrt();
            if alpha > MAX_WOMERSLEY {
                return Err(format!(
                    "womersley: harmonic {k} has the Womersley number {alpha:.1} (at most {MAX_WOMERSLEY}: fewer harmonics)"
                ));
            }
            // i^{3/2} = e^{3πi/4}
            let lam = C::cis(0.75 * std::f64::consts::PI).scale(alpha);
            let (j0, j1) = bessel_j01(lam);
            let factor = C(1.0, 0.0).add(j1.scale(-2.0).div(lam.mul(j0)));
            modes.push((k, qk, lam, j0, j1, factor));
        }
        Ok(WomersleyPipe {
            radius,
            rho,
            mu,
            omega,
            mean,
            modes,
        })
    }

    /// The axial velocity at distance `r` from the axis at time `t`.
    pub fn axial_velocity(&self, r: f64, t: f64) -> f64 {
        let a = self.radius;
        let area = std::f64::consts::PI * a * a;
        let s = (r / a).min(1.0);
        let mut u = 2.0 * self.mean / area * (1.0 - s * s);
        for &(k, qk, lam, j0, _, factor) in &self.modes {
            let (j0r, _) = bessel_j01(lam.scale(s));
            let shape = C(1.0, 0.0).add(j0r.div(j0).scale(-1.0));
            let uk = qk.scale(1.0 / area).mul(shape).div(factor);
            u += uk.mul(C::cis(k as f64 * self.omega * t)).0;
        }
        u
    }

    /// The flow rate of the series at time `t`.
    pub fn flow(&self, t: f64) -> f64 {
        self.mean
            + self
                .modes
                .iter()
                .map(|&(k, qk, ..)| qk.mul(C::cis(k as f64 * self.omega * t)).0)
                .sum::<f64>()
    }

    /// The wall shear stress `−μ ∂u/∂r` at `r = a` (positive for a forward flow).
    pub fn wall_shear(&self, t: f64) -> f64 {
        let a = self.radius;
        let area = std::f64::consts::PI * a * a;
        let mut tau = self.mu * 4.0 * self.mean / (area * a);
        for &(k, qk, lam, j0, j1, factor) in &self.modes {
            // ∂/∂r (1 − J0(Λr/a)/J0(Λ)) = (Λ/a) J1(Λr/a)/J0(Λ)
            let d = lam.scale(1.0 / a).mul(j1).div(j0);
            let duk = qk.scale(1.0 / area).mul(d).div(factor);
            tau -= self.mu * duk.mul(C::cis(k as f64 * self.omega * t)).0;
        }
        tau
    }

    /// The pressure gradient `−∂p/∂z` at time `t`.
    pub fn pressure_gradient(&self, t: f64) -> f64 {
        let a = self.radius;
        let area = std::f64::consts::PI * a * a;
        let mut g = 8.0 * self.mu * self.mean / (area * a * a);
        for &(k, qk, _, _, _, factor) in &self.modes {
            let ak = C(0.0, self.rho * k as f64 * self.omega)
                .mul(qk)
                .scale(1.0 / area)
                .div(factor);
            g += ak.mul(C::cis(k as f64 * self.omega * t)).0;
        }
        g
    }
}

/// The exact solutions a scene can name.
#[derive(Clone, Copy, Debug)]
pub enum ExactSolution {
    Beltrami(Beltrami),
    TaylorGreen(TaylorGreen),
    Womersley(Womersley),
}

impl ExactSolution {
    pub fn velocity(&self, x: [f64; 3], t: f64) -> [f64; 3] {
        match self {
            ExactSolution::Beltrami(b) => b.velocity(x, t),
            ExactSolution::TaylorGreen(b) => b.velocity(x, t),
            ExactSolution::Womersley(b) => b.velocity(x, t),
        }
    }

    pub fn pressure(&self, x: [f64; 3], t: f64) -> f64 {
        match self {
            ExactSolution::Beltrami(b) => b.pressure(x, t),
            ExactSolution::TaylorGreen(b) => b.pressure(x, t),
            ExactSolution::Womersley(_) => 0.0,
        }
    }
}

/// Beltrami flow on any domain.
#[derive(Clone, Copy, Debug)]
pub struct Beltrami {
    pub a: f64,
    pub d: f64,
    /// kinematic viscosity ν = μ/ρ
    pub nu: f64,
    pub rho: f64,
}

impl Beltrami {
    pub fn velocity(&self, x: [f64; 3], t: f64) -> [f64; 3] {
        let (a, d) = (self.a, self.d);
        let (x, y, z) = (x[0], x[1], x[2]);
        let e = -a * (-self.nu * d * d * t).exp();
        [
            e * ((a * x).exp() * (a * y + d * z).sin() + (a * z).exp() * (a * x + d * y).cos()),
            e * ((a * y).exp() * (a * z + d * x).sin() + (a * x).exp() * (a * y + d * z).cos()),
            e * ((a * z).exp() * (a * x + d * y).sin() + (a * y).exp() * (a * z + d * x).cos()),
        ]
    }

    pub fn pressure(&self, x: [f64; 3], t: f64) -> f64 {
        let (a, d) = (self.a, self.d);
        let (x, y, z) = (x[0], x[1], x[2]);
        let s = (2.0 * a * x).exp()
            + (2.0 * a * y).exp()
            + (2.0 * a * z).exp()
            + 2.0 * (a * x + d * y).sin() * (a * z + d * x).cos() * (a * (y + z)).exp()
            + 2.0 * (a * y + d * z).sin() * (a * x + d * y).cos() * (a * (z + x)).exp()
            + 2.0 * (a * z + d * x).sin() * (a * y + d * z).cos() * (a * (x + y)).exp();
        -self.rho * a * a / 2.0 * s * (-2.0 * self.nu * d * d * t).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Womersley pipe series of a flow curve (a made-up cardiac flow with a mean and
    /// back flow, α = 4 on the fundamental, 12 harmonics): its flow rate is the curve's
    /// truncated series (∫ u 2πr dr = Q(t) by Simpson), it satisfies the momentum
    /// equation `ρ ∂u/∂t = −∂p/∂z + μ (1/r) ∂/∂r (r ∂u/∂r)` (central differences), its
    /// wall shear stress is `−μ ∂u/∂r`, and at small α it is quasi-steady Poiseuille.
    #[test]
    fn womersley_pipe_flow_has_its_flow_satisfies_the_momentum_equation_and_its_wall_shear() {
        let curve = |t: f64| {
            let s = 2.0 * std::f64::consts::PI * t;
            1.0 + 2.0 * s.sin() + 0.7 * (2.0 * s).cos() - 0.3 * (3.0 * s + 0.4).sin()
        };
        let (a, rho) = (0.5, 1.0);
        // α = a √(ω ρ/μ) = 4 at ω = 2π
        let mu = rho * 2.0 * std::f64::consts::PI * a * a / 16.0;
        let w = WomersleyPipe::from_flow(curve, 1.0, 12, a, rho, mu).unwrap();
        let (mut flow_err, mut mom, mut shear) = (0.0f64, 0.0f64, 0.0f64);
        for j in 0..10 {
            let t = 0.1 * j as f64 + 0.013;
            // Simpson on [0, a]
            let n = 400;
            let h = a / n as f64;
            let q: f64 = (0..=n)
                .map(|i| {
                    let r = i as f64 * h;
                    let c = if i == 0 || i == n {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    c * w.axial_velocity(r, t) * 2.0 * std::f64::consts::PI * r
                })
                .sum::<f64>()
                * h
                / 3.0;
            flow_err = flow_err.max((q - curve(t)).abs());
            let (r, dr, dt) = (0.3 * a, 1e-4, 1e-5);
            let u = |r: f64, t: f64| w.axial_velocity(r, t);
            let ut = (u(r, t + dt) - u(r, t - dt)) / (2.0 * dt);
            let ur = (u(r + dr, t) - u(r - dr, t)) / (2.0 * dr);
            let urr = (u(r + dr, t) - 2.0 * u(r, t) + u(r - dr, t)) / (dr * dr);
            let res = rho * ut - w.pressure_gradient(t) - mu * (urr + ur / r);
            mom = mom.max(res.abs() / w.pressure_gradient(t).abs().max(1.0));
            let wall2 =
                -mu * (3.0 * u(a, t) - 4.0 * u(a - dr, t) + u(a - 2.0 * dr, t)) / (2.0 * dr);
            shear = shear.max((w.wall_shear(t) - wall2).abs() / w.wall_shear(t).abs().max(1e-3));
        }
        println!("womersley pipe: flow {flow_err:.1e}, momentum {mom:.1e}, wall shear {shear:.1e}");
        assert!(flow_err < 1e-8, "{flow_err:e}");
        assert!(mom < 1e-4, "{mom:e}");
        assert!(shear < 1e-5, "{shear:e}");
        // small α: quasi-steady Poiseuille
        let slow = WomersleyPipe::from_flow(curve, 1.0, 3, a, rho, 1e3).unwrap();
        let t = 0.37;
        let pois = 2.0 * slow.flow(t) / (std::f64::consts::PI * a * a) * (1.0 - 0.09);
        let rel = (slow.axial_velocity(0.3 * a, t) - pois).abs() / pois.abs();
        assert!(rel < 1e-4, "{rel:e}");
        assert!(WomersleyPipe::from_flow(curve, 1.0, 100, 1.0, 1.0, 1e-6).is_err());
    }

    /// Residual of ρ(∂u/∂t + u·∇u) + ∇p − μΔu by central differences.
    #[test]
    fn beltrami_satisfies_navier_stokes_with_this_pressure_sign() {
        let b = ExactSolution::Beltrami(Beltrami {
            a: std::f64::consts::FRAC_PI_4,
            d: std::f64::consts::FRAC_PI_2,
            nu: 0.7,
            rho: 1.3,
        });
        check(b, 0.7, 1.3, 3);
    }

    #[test]
    fn taylor_green_satisfies_navier_stokes() {
        check(
            ExactSolution::TaylorGreen(TaylorGreen {
                k: 1.3,
                nu: 0.4,
                rho: 2.0,
            }),
            0.4,
            2.0,
            2,
        );
    }

    /// Womersley: ρ ∂u/∂t = A cos ωt + μ ∂²u/∂y², u = 0 on the plates.
    #[test]
    fn womersley_satisfies_the_momentum_equation() {
        let w = Womersley {
            amplitude: 2.0,
            omega: 6.0,
            centre: 0.5,
            half_width: 0.5,
            nu: 0.1,
            rho: 1.5,
        };
        let h = 1e-4;
        for (y, t) in [(0.3, 0.2), (0.5, 0.7), (0.9, 1.3)] {
            let u = |y: f64, t: f64| w.velocity([0.0, y, 0.0], t)[0];
            let ut = (u(y, t + h) - u(y, t - h)) / (2.0 * h);
            let uyy = (u(y + h, t) - 2.0 * u(y, t) + u(y - h, t)) / (h * h);
            let res = w.rho * ut - w.amplitude * (w.omega * t).cos() - w.nu * w.rho * uyy;
            assert!(res.abs() < 1e-5, "residual {res}");
        }
        assert!(w.velocity([0.0, 0.0, 0.0], 0.3)[0].abs() < 1e-14);
        assert!(w.velocity([0.0, 1.0, 0.0], 0.3)[0].abs() < 1e-14);
    }

    fn check(b: ExactSolution, nu: f64, rho: f64, dim: usize) {
        let mu = nu * rho;
        let h = 1e-4;
        for (x, t) in [
            ([0.3, -0.2, 0.5], 0.05),
            ([-0.7, 0.4, 0.1], 0.0),
            ([0.9, 0.9, -0.8], 0.1),
        ] {
            let u = b.velocity(x, t);
            let shift = |k: usize, s: f64| {
                let mut y = x;
                y[k] += s;
                y
            };
            let ut =
                [0, 1, 2].map(|c| (b.velocity(x, t + h)[c] - b.velocity(x, t - h)[c]) / (2.0 * h));
            let mut res = [0.0; 3];
            let mut div = 0.0;
            for c in 0..dim {
                let mut conv = 0.0;
                let mut lap = 0.0;
                for k in 0..dim {
                    let (up, um) = (
                        b.velocity(shift(k, h), t)[c],
                        b.velocity(shift(k, -h), t)[c],
                    );
                    conv += u[k] * (up - um) / (2.0 * h);
                    lap += (up - 2.0 * u[c] + um) / (h * h);
                }
                let dp = (b.pressure(shift(c, h), t) - b.pressure(shift(c, -h), t)) / (2.0 * h);
                res[c] = rho * (ut[c] + conv) + dp - mu * lap;
                div += (b.velocity(shift(c, h), t)[c] - b.velocity(shift(c, -h), t)[c]) / (2.0 * h);
            }
            let scale = u.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(
                res.iter().all(|r| r.abs() < 1e-5 * scale.max(1.0)),
                "momentum residual {res:?}"
            );
            assert!(div.abs() < 1e-7, "divergence {div}");
        }
    }
}
