//! Generalized-Newtonian viscosity (paper eq. 7–8): Carreau–Yasuda
//! `(η − η∞)/(η0 − η∞) = [1 + (λγ̇)^a]^((n−1)/a)`, `γ̇ = sqrt(2 D:D)`;
//! Newtonian `η = η0` when `λ = 0`.

use serde::Deserialize;

/// Read from a scene as a table `{ eta0, eta_inf, lambda, a, n }` or, for a Newtonian
/// fluid, as one number (`viscosity = 0.0035` is `{ eta0 = 0.0035 }`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarreauYasuda {
    /// zero-shear viscosity η0 [Pa s]
    pub eta0: f64,
    /// infinite-shear viscosity η∞ [Pa s]
    pub eta_inf: f64,
    /// time constant λ [s]; 0 gives a Newtonian fluid
    pub lambda: f64,
    /// Yasuda exponent a
    pub a: f64,
    /// power-law index n
    pub n: f64,
}

impl<'de> Deserialize<'de> for CarreauYasuda {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let v = toml::Value::deserialize(d)?;
        if let Some(eta) = v.as_float().or(v.as_integer().map(|i| i as f64)) {
            return Ok(CarreauYasuda::newtonian(eta));
        }
        if !v.is_table() {
            return Err(D::Error::custom(format!(
                "viscosity = {v}: allowed a number (Newtonian η in Pa s) or a table {{ eta0, eta_inf, lambda, a, n }} (Carreau–Yasuda)"
            )));
        }
        let p: Parameters = v.try_into().map_err(|e: toml::de::Error| {
            D::Error::custom(format!("viscosity: {}", e.message()))
        })?;
        Ok(CarreauYasuda {
            eta0: p.eta0,
            eta_inf: p.eta_inf,
            lambda: p.lambda,
            a: p.a,
            n: p.n,
        })
    }
}

/// The table form of a viscosity in a scene, with the defaults of [`CarreauYasuda`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Parameters {
    eta0: f64,
    #[serde(default)]
    eta_inf: f64,
    #[serde(default)]
    lambda: f64,
    #[serde(default = "two")]
    a: f64,
    #[serde(default = "one")]
    n: f64,
}

fn two() -> f64 {
    2.0
}
fn one() -> f64 {
    1.0
}

impl CarreauYasuda {
    pub fn newtonian(eta: f64) -> CarreauYasuda {
        CarreauYasuda {
            eta0: eta,
            eta_inf: 0.0,
            lambda: 0.0,
            a: 2.0,
            n: 1.0,
        }
    }

    pub fn is_newtonian(&self) -> bool {
        self.lambda == 0.0 || self.n == 1.0 || self.eta0 == self.eta_inf
    }

    /// Viscosity η(γ̇) and `(dη/dγ̇)/γ̇` (finite at γ̇ → 0 whenever the Newton term is).
    pub fn eval(&self, gamma_dot: f64) -> (f64, f64) {
        if self.is_newtonian() {
            return (self.eta0, 0.0);
        }
        let lg = (self.lambda * gamma_dot).powf(self.a);
        let base = 1.0 + lg;
        let eta = self.eta_inf + (self.eta0 - self.eta_inf) * base.powf((self.n - 1.0) / self.a);
        // dη/dγ̇ = (η0−η∞)(n−1) base^((n−1−a)/a) λ^a γ̇^(a−1); divided by γ̇:
        let d = if gamma_dot > 0.0 {
            (self.eta0 - self.eta_inf)
                * (self.n - 1.0)
                * base.powf((self.n - 1.0 - self.a) / self.a)
                * lg
                / (gamma_dot * gamma_dot)
        } else {
            0.0
        };
        (eta, d)
    }

    /// Check the parameters; the error names the key below `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        let bad = |k: &str, v: f64, allowed: &str| Err(format!("{prefix}.{k} = {v}: {allowed}"));
        if !(self.eta0 > 0.0) {
            return bad("eta0", self.eta0, "must be positive");
        }
        if !(self.eta_inf >= 0.0 && self.eta_inf <= self.eta0) {
            return bad("eta_inf", self.eta_inf, "must lie in [0, eta0]");
        }
        if !(self.lambda >= 0.0) {
            return bad("lambda", self.lambda, "must be >= 0");
        }
        if !(self.a > 0.0) {
            return bad("a", self.a, "must be positive");
        }
        if !(self.n > 0.0 && self.n <= 1.0) {
            return bad(
                "n",
                self.n,
                "must lie in (0, 1] (shear thinning or Newtonian)",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivative_matches_finite_difference() {
        // blood (Cho & Kensey / Gijsen et al. type values)
        let cy = CarreauYasuda {
            eta0: 0.022,
            eta_inf: 0.0022,
            lambda: 0.11,
            a: 0.644,
            n: 0.392,
        };
        for g in [1e-3, 0.1, 1.0, 10.0, 300.0] {
            let (eta, d) = cy.eval(g);
            let h = 1e-6 * g;
            let fd = (cy.eval(g + h).0 - cy.eval(g - h).0) / (2.0 * h);
            assert!(
                (d * g - fd).abs() < 1e-6 * fd.abs(),
                "gamma {g}: {} vs {fd}",
                d * g
            );
            assert!(eta > cy.eta_inf && eta < cy.eta0);
        }
        assert_eq!(cy.eval(0.0).0, cy.eta0);
        assert_eq!(CarreauYasuda::newtonian(3.0).eval(5.0), (3.0, 0.0));
    }
}
