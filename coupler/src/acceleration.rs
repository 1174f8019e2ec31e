//! Acceleration of the coupling iterations within a time step (preCICE's layer of that
//! name): the interface fixed point `x = H(x)` — `H` one Dirichlet–Neumann pass, the
//! interface displacement handed to the fluid and grid, their forces to the solid, the
//! solid's new displacement `x̃ = H(x)` back — and how the next iterate is chosen from
//! the residual `r = x̃ − x`.
//!
//! * [`Acceleration::Constant`]: `x⁺ = x + ω r` (plain fixed point at ω = 1);
//! * [`Acceleration::Aitken`]: `x⁺ = x + ω_k r_k` with Aitken's Δ² factor
//!   `ω_k = −ω_{k−1} r_{k−1}ᵀ(r_k − r_{k−1}) / ‖r_k − r_{k−1}‖²` (Irons & Tuck; Küttler &
//!   Wall 2008), ω₀ the initial relaxation at the first iteration of each step;
//! * [`Acceleration::IqnIls`]: interface quasi-Newton with an inverse Jacobian from a
//!   least-squares model (Degroote, Bathe & Vierendeels 2009): the columns
//!   `ΔR_i = r_{i+1} − r_i`, `ΔX̃_i = x̃_{i+1} − x̃_i` of this step and of the last
//!   `reuse` steps, the coefficients `c = argmin ‖V c + r_k‖` by a QR decomposition of
//!   `V`, and `x⁺ = x̃_k + W c`. Columns nearly dependent on newer ones are filtered out
//!   while the QR is built (dropped where the orthogonalised column keeps less than
//!   `filter` of its norm; older columns go first). With no column yet (the first
//!   iteration of the run) it relaxes by the initial factor.
//!
//! The added-mass instability of strongly coupled incompressible FSI is what this is
//! for: the plain iteration's error is multiplied by the added-mass operator scaled by
//! `ρ_f/ρ_s`, which exceeds one for light or thin walls; relaxation below
//! `2/(1 + ρ(...))` converges slowly, Aitken adapts the factor, IQN-ILS removes the
//! unstable modes it has seen (for a linear `H` of dimension n it converges in at most
//! n + 1 iterations).

use fem::Error;
use serde::Deserialize;
use std::collections::VecDeque;

fn half() -> f64 {
    0.5
}

/// The first relaxation of Aitken and IQN-ILS: small, since the first iterations of a
/// run see the full added-mass instability (0.5 let the light-walled tube's first
/// iterate invert the solid: runs/results/added-mass)
fn initial() -> f64 {
    0.1
}

fn default_reuse() -> usize {
    8
}

fn default_filter() -> f64 {
    1e-8
}

/// `acceleration = { type = "iqn_ils", initial_relaxation = 0.1, reuse = 8,
/// filter = 1e-8 }` in `[coupling]` (the defaults; `constant`: `omega = 0.5`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Acceleration {
    /// `x⁺ = x + ω r`
    Constant {
        #[serde(default = "half")]
        omega: f64,
    },
    /// Aitken's dynamic relaxation, starting each step at `initial_relaxation`
    Aitken {
        #[serde(default = "initial")]
        initial_relaxation: f64,
    },
    /// interface quasi-Newton, inverse least squares
    IqnIls {
        /// the relaxation of the first iteration, before any column exists
        #[serde(default = "initial")]
        initial_relaxation: f64,
        /// time steps whose columns are reused (0: this step's only)
        #[serde(default = "default_reuse")]
        reuse: usize,
        /// relative norm below which an orthogonalised column is dropped
        #[serde(default = "default_filter")]
        filter: f64,
    },
}

impl Default for Acceleration {
    fn default() -> Self {
        Acceleration::IqnIls {
            initial_relaxation: initial(),
            reuse: default_reuse(),
            filter: default_filter(),
        }
    }
}

impl Acceleration {
    /// The allowed ranges, named by key (`key`: where the table sits).
    pub fn validate(&self, key: &str) -> Result<(), String> {
        let relaxation = |name: &str, w: f64| match w > 0.0 && w <= 1.0 {
            true => Ok(()),
            false => Err(format!("{key}.{name} = {w}: allowed 0 < {name} <= 1")),
        };
        match *self {
            Acceleration::Constant { omega } => relaxation("omega", omega),
            Acceleration::Aitken { initial_relaxation } => {
                relaxation("initial_relaxation", initial_relaxation)
            }
            Acceleration::IqnIls {
                initial_relaxation,
                reuse: _,
                filter,
            } => {
                relaxation("initial_relaxation", initial_relaxation)?;
                match filter > 0.0 && filter < 1.0 {
                    true => Ok(()),
                    false => Err(format!("{key}.filter = {filter}: allowed 0 < filter < 1")),
                }
            }
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Acceleration::Constant { .. } => "constant",
            Acceleration::Aitken { .. } => "aitken",
            Acceleration::IqnIls { .. } => "iqn_ils",
        }
    }
}

/// The columns of one time step, newest first.
#[derive(Clone, Debug, Default)]
struct Columns {
    v: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
}

/// An accelerator over the iterations of the time steps: [`begin_step`] at each step,
/// [`update`] at each iteration.
///
/// [`begin_step`]: Accelerator::begin_step
/// [`update`]: Accelerator::update
#[derive(Clone, Debug)]
pub struct Accelerator {
    method: Acceleration,
    /// the previous iteration of this step: its residual and `x̃`
    previous: Option<(Vec<f64>, Vec<f64>)>,
    /// the relaxation factor of the last update (constant, Aitken, a relaxed IQN step)
    omega: f64,
    /// IQN-ILS: this step's columns and those of the last `reuse` steps (newest first)
    current: Columns,
    old: VecDeque<Columns>,
    /// IQN-ILS: columns used and filtered out in the last update
    pub columns: usize,
    pub filtered: usize,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

impl Accelerator {
    pub fn new(method: Acceleration) -> Accelerator {
        let omega = match method {
            Acceleration::Constant { omega } => omega,
            Acceleration::Aitken { initial_relaxation }
            | Acceleration::IqnIls {
                initial_relaxation, ..
            } => initial_relaxation,
        };
        Accelerator {
            method,
            previous: None,
            omega,
            current: Columns::default(),
            old: VecDeque::new(),
            columns: 0,
            filtered: 0,
        }
    }

    /// A new time step: the iterations start afresh; IQN-ILS keeps the columns of the
    /// last `reuse` steps.
    pub fn begin_step(&mut self) {
        self.previous = None;
        if let Acceleration::IqnIls { reuse, .. } = self.method {
            let done = std::mem::take(&mut self.current);
            if reuse > 0 && !done.v.is_empty() {
                self.old.push_front(done);
            }
            self.old.truncate(reuse);
        }
    }

    /// Its state between steps into a checkpoint: the relaxation factor and IQN-ILS's
    /// columns (this step's and the reused steps', newest first), so that a continued
    /// run iterates as the uninterrupted one.
    pub fn save_state(&self, c: &mut wire::checkpoint::Checkpoint) {
        let groups: Vec<&Columns> = std::iter::once(&self.current).chain(&self.old).collect();
        let mut counts = vec![self.omega, groups.len() as f64];
        counts.extend(groups.iter().map(|g| g.v.len() as f64));
        c.put("acceleration", &counts);
        let flat = |f: fn(&Columns) -> &Vec<Vec<f64>>| {
            groups
                .iter()
                .flat_map(|g| f(g).iter().flatten().copied())
                .collect::<Vec<f64>>()
        };
        c.put("acceleration_v", &flat(|g| &g.v));
        c.put("acceleration_w", &flat(|g| &g.w));
    }

    /// The state [`save_state`](Self::save_state) wrote; columns of `len` values.
    pub fn restore_state(
        &mut self,
        c: &wire::checkpoint::Checkpoint,
        len: usize,
    ) -> Result<(), String> {
        let a = c.get("acceleration", None)?;
        let bad = || {
            format!(
                "the coupler checkpoint's acceleration record has {} values (relaxation, groups, columns per group expected)",
                a.len()
            )
        };
        let groups = *a.get(1).ok_or_else(bad)? as usize;
        if a.len() != groups + 2 || groups == 0 {
            return Err(bad());
        }
        let total: usize = a[2..].iter().map(|&k| k as usize).sum();
        let (v, w) = (
            c.get("acceleration_v", Some(total * len))?,
            c.get("acceleration_w", Some(total * len))?,
        );
        let mut at = 0;
        let mut all = Vec::new();
        for &k in &a[2..] {
            let mut g = Columns::default();
            for _ in 0..k as usize {
                g.v.push(v[at..at + len].to_vec());
                g.w.push(w[at..at + len].to_vec());
                at += len;
            }
            all.push(g);
        }
        self.omega = a[0];
        self.current = all.remove(0);
        self.old = all.into();
        self.previous = None;
        Ok(())
    }

    /// The relaxation factor of the last update (IQN-ILS: its first, relaxed, iteration).
    pub fn relaxation(&self) -> f64 {
        self.omega
    }

    /// The next iterate from `x` and `x̃ = H(x)`.
    pub fn update(&mut self, x: &[f64], x_tilde: &[f64]) -> Result<Vec<f64>, Error> {
        if x.len() != x_tilde.len() {
            return Err(Error::new(format!(
                "acceleration: {} values in, {} out",
                x.len(),
                x_tilde.len()
            )));
        }
        if let Some(k) = x.iter().chain(x_tilde).position(|v| !v.is_finite()) {
            return Err(Error::new(format!(
                "acceleration: non-finite interface value at index {}",
                k % x.len()
            )));
        }
        let r: Vec<f64> = x_tilde.iter().zip(x).map(|(a, b)| a - b).collect();
        if let Some((rp, _)) = &self.previous {
            if rp.len() != r.len() {
                return Err(Error::new(format!(
                    "acceleration: {} interface values after {} in the same step",
                    r.len(),
                    rp.len()
                )));
            }
        }
        let next = match self.method {
            Acceleration::Constant { omega } => relax(x, &r, omega),
            Acceleration::Aitken { initial_relaxation } => {
                self.omega = match &self.previous {
                    None => initial_relaxation,
                    Some((rp, _)) => {
                        let dr: Vec<f64> = r.iter().zip(rp).map(|(a, b)| a - b).collect();
                        let d2 = dot(&dr, &dr);
                        if d2 > 0.0 {
                            -self.omega * dot(rp, &dr) / d2
                        } else {
                            self.omega
                        }
                    }
                };
                relax(x, &r, self.omega)
            }
            Acceleration::IqnIls {
                initial_relaxation,
                filter,
                ..
            } => {
                if let Some((rp, xp)) = &self.previous {
                    let dr: Vec<f64> = r.iter().zip(rp).map(|(a, b)| a - b).collect();
                    let dx: Vec<f64> = x_tilde.iter().zip(xp).map(|(a, b)| a - b).collect();
                    self.current.v.insert(0, dr);
                    self.current.w.insert(0, dx);
                }
                match self.quasi_newton(x_tilde, &r, filter) {
                    Some(next) => next,
                    None => {
                        self.omega = initial_relaxation;
                        relax(x, &r, initial_relaxation)
                    }
                }
            }
        };
        self.previous = Some((r, x_tilde.to_vec()));
        Ok(next)
    }

    /// `x̃ + W c`, `c = argmin ‖V c + r‖` over the columns that survive the filter (None
    /// where none does).
    fn quasi_newton(&mut self, x_tilde: &[f64], r: &[f64], filter: f64) -> Option<Vec<f64>> {
        let n = r.len();
        let all = std::iter::once(&self.current).chain(self.old.iter());
        let columns: Vec<(&Vec<f64>, &Vec<f64>)> = all
            .flat_map(|c| c.v.iter().zip(c.w.iter()))
            .filter(|(v, _)| v.len() == n)
            .collect();
        // modified Gram–Schmidt, twice, newest column first; R upper triangular
        let mut q: Vec<Vec<f64>> = Vec::new();
        let mut rr: Vec<Vec<f64>> = Vec::new(); // rr[j][i]: R(i, j), i <= j
        let mut kept: Vec<usize> = Vec::new();
        for (j, (v, _)) in columns.iter().enumerate() {
            let size = norm(v);
            if !(size > 0.0) {
                continue;
            }
            let mut a = (*v).clone();
            let mut coef = vec![0.0; q.len()];
            for _ in 0..2 {
                for (i, qi) in q.iter().enumerate() {
                    let c = dot(qi, &a);
                    coef[i] += c;
                    for (ak, qk) in a.iter_mut().zip(qi) {
                        *ak -= c * qk;
                    }
                }
            }
            let rest = norm(&a);
            if rest < filter * size {
                continue;
            }
            coef.push(rest);
            for ak in &mut a {
                *ak /= rest;
            }
            q.push(a);
            rr.push(coef);
            kept.push(j);
        }
        self.filtered = columns.len() - kept.len();
        self.columns = kept.len();
        if kept.is_empty() {
            return None;
        }
        // R c = −Qᵀ r
        let m = kept.len();
        let mut c: Vec<f64> = q.iter().map(|qi| -dot(qi, r)).collect();
        for i in (0..m).rev() {
            for j in i + 1..m {
                c[i] -= rr[j][i] * c[j];
            }
            c[i] /= rr[i][i];
        }
        let mut next = x_tilde.to_vec();
        for (ci, &j) in c.iter().zip(&kept) {
            for (xk, wk) in next.iter_mut().zip(columns[j].1) {
                *xk += ci * wk;
            }
        }
        Some(next)
    }
}

fn relax(x: &[f64], r: &[f64], omega: f64) -> Vec<f64> {
    x.iter().zip(r).map(|(a, b)| a + omega * b).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear model of the added-mass coupling: `H(x) = b − (ρ_f/ρ_s) S x`, S the
    /// SPD second-difference matrix on n points (eigenvalues in (0, 4)): the plain
    /// iteration's error is multiplied by `−(ρ_f/ρ_s) S`.
    fn added_mass(ratio: f64, b: &[f64]) -> impl Fn(&[f64]) -> Vec<f64> + '_ {
        move |x: &[f64]| {
            let n = x.len();
            (0..n)
                .map(|i| {
                    let left = if i > 0 { x[i - 1] } else { 0.0 };
                    let right = if i + 1 < n { x[i + 1] } else { 0.0 };
                    b[i] - ratio * (2.0 * x[i] - left - right)
                })
                .collect()
        }
    }

    /// Iterations to a relative residual of 1e-10 (None: diverged or 500 without).
    fn iterate(
        acc: &mut Accelerator,
        h: &dyn Fn(&[f64]) -> Vec<f64>,
        x0: &[f64],
    ) -> Option<(usize, Vec<f64>)> {
        acc.begin_step();
        let mut x = x0.to_vec();
        for k in 1..=500 {
            let xt = h(&x);
            let r = norm(&xt.iter().zip(&x).map(|(a, b)| a - b).collect::<Vec<_>>());
            if r <= 1e-10 * norm(&xt) {
                return Some((k, xt));
            }
            if !(r < 1e20) {
                return None;
            }
            x = acc.update(&x, &xt).unwrap();
        }
        None
    }

    fn rhs(n: usize, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| (0.3 * i as f64 + phase).sin() + 1.0)
            .collect()
    }

    #[test]
    fn iqn_ils_converges_where_relaxation_diverges() {
        let n = 20;
        let b = rhs(n, 0.0);
        let constant = Acceleration::Constant { omega: 0.5 };
        let aitken = Acceleration::Aitken {
            initial_relaxation: 0.5,
        };
        let iqn = Acceleration::IqnIls {
            initial_relaxation: 0.5,
            reuse: 0,
            filter: 1e-8,
        };
        for ratio in [0.1, 1.0, 10.0] {
            let h = added_mass(ratio, &b);
            let counts: Vec<Option<usize>> = [&constant, &aitken, &iqn]
                .iter()
                .map(|m| {
                    iterate(&mut Accelerator::new((*m).clone()), &h, &vec![0.0; n]).map(|r| r.0)
                })
                .collect();
            println!("added-mass model, rho_f/rho_s {ratio}: constant 0.5, Aitken, IQN-ILS iterations {counts:?}");
            // the relaxed error factor 1 − ω(1 + ratio μ), μ up to 4: stable below 2/(1+4 ratio)·…
            let stable = 0.5 * (1.0 + 4.0 * ratio) < 2.0;
            assert_eq!(counts[0].is_some(), stable, "constant at {ratio}");
            let q = counts[2].expect("IQN-ILS converges");
            // linear H of dimension n: at most n + 1 quasi-Newton updates (+ the check)
            assert!(q <= n + 3, "IQN-ILS {q} iterations at {ratio}");
            if let Some(a) = counts[1] {
                assert!(q <= a, "IQN-ILS {q} against Aitken {a}");
            }
        }
    }

    #[test]
    fn aitken_finds_the_optimal_factor_of_a_scalar_problem() {
        // x = b − 10 x: plain iteration diverges (factor −10); Aitken's secant is exact
        // for a scalar linear map, one update after the first
        let h = |x: &[f64]| vec![3.0 - 10.0 * x[0]];
        let mut acc = Accelerator::new(Acceleration::Aitken {
            initial_relaxation: 0.5,
        });
        let (k, x) = iterate(&mut acc, &h, &[0.0]).unwrap();
        assert!((x[0] - 3.0 / 11.0).abs() < 1e-12, "{x:?}");
        assert!(k <= 4, "{k}");
        assert!(
            (acc.relaxation() - 1.0 / 11.0).abs() < 1e-12,
            "{}",
            acc.relaxation()
        );
    }

    #[test]
    fn reused_columns_shorten_the_next_steps() {
        let n = 20;
        let run = |reuse: usize| -> Vec<usize> {
            let mut acc = Accelerator::new(Acceleration::IqnIls {
                initial_relaxation: 0.5,
                reuse,
                filter: 1e-8,
            });
            (0..4)
                .map(|step| {
                    let b = rhs(n, 0.4 * step as f64);
                    let h = added_mass(2.0, &b);
                    iterate(&mut acc, &h, &vec![0.0; n]).expect("converges").0
                })
                .collect()
        };
        let (fresh, reused) = (run(0), run(4));
        println!("IQN-ILS iterations per step: no reuse {fresh:?}, reuse 4 {reused:?}");
        assert_eq!(fresh[0], reused[0], "the first step has nothing to reuse");
        // the same operator: the columns of the earlier steps span its unstable modes
        assert!(
            reused[3] * 2 <= fresh[3],
            "reuse {reused:?} against {fresh:?}"
        );
    }

    #[test]
    fn dependent_columns_are_filtered_not_divided_by() {
        let mut acc = Accelerator::new(Acceleration::IqnIls {
            initial_relaxation: 0.5,
            reuse: 2,
            filter: 1e-8,
        });
        acc.begin_step();
        let x = [0.0, 0.0];
        let xt = [1.0, 2.0];
        let a = acc.update(&x, &xt).unwrap();
        // the same pair again: a zero column, filtered
        let b = acc.update(&x, &xt).unwrap();
        assert_eq!(acc.columns, 0);
        assert_eq!(a, b);
        assert!(b.iter().all(|v| v.is_finite()));
        // a column and a multiple of it: one kept, one filtered
        let _ = acc.update(&[0.5, 1.0], &[1.5, 2.5]).unwrap();
        let _ = acc.update(&[1.0, 2.0], &[2.0, 3.0]).unwrap();
        assert_eq!((acc.columns, acc.filtered), (1, 2));
        // non-finite data is refused by name
        let e = acc.update(&[f64::NAN, 0.0], &[0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
    }

    #[test]
    fn the_table_names_bad_values() {
        let parse = |s: &str| -> Result<Acceleration, String> {
            let a: Acceleration = toml::from_str::<toml::Table>(s)
                .map_err(|e| e.to_string())?
                .get("a")
                .cloned()
                .unwrap()
                .try_into()
                .map_err(|e: toml::de::Error| e.to_string())?;
            a.validate("coupling.acceleration")?;
            Ok(a)
        };
        assert_eq!(
            parse("a = { type = \"aitken\" }").unwrap(),
            Acceleration::Aitken {
                initial_relaxation: 0.1
            }
        );
        assert!(parse("a = { type = \"broyden\" }")
            .unwrap_err()
            .contains("broyden"));
        assert!(parse("a = { type = \"constant\", omega = 1.5 }")
            .unwrap_err()
            .contains("coupling.acceleration.omega = 1.5: allowed 0 < omega <= 1"));
        assert!(parse("a = { type = \"iqn_ils\", filter = 0 }")
            .unwrap_err()
            .contains("filter"));
        assert!(parse("a = { type = \"iqn_ils\", colums = 3 }")
            .unwrap_err()
            .contains("colums"));
    }
}
