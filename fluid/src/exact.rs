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
    fn cosh(self) -> C {
        C(self.0.cosh() * self.1.cos(), self.0.sinh() * self.1.sin())
    }
}

impl Womersley {
    pub fn velocity(&self, x: [f64; 3], t: f64) -> [f64; 3] {
        let k = (self.omega / (2.0 * self.nu)).sqrt();
        let lam = C(k, k); // sqrt(iω/ν)
        let y = x[1] - self.centre;
        let ratio = lam
            .mul(C(y, 0.0))
            .cosh()
            .div(lam.mul(C(self.half_width, 0.0)).cosh());
        let pre = C(self.amplitude, 0.0).div(C(0.0, self.omega * self.rho));
        let u = pre
            .mul(C(1.0 - ratio.0, -ratio.1))
            .mul(C((self.omega * t).cos(), (self.omega * t).sin()));
        [u.0, 0.0, 0.0]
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
