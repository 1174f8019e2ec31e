//! Reference solutions the scenes are checked against.
//!
//! * uniaxial tension of the incompressible neo-Hookean cube (section 4.2.1):
//!   `σ_xx = G (λ² − 1/λ)`; in plane strain `σ_xx = G (λ² − λ⁻²)`, `σ_zz = G (1 − λ⁻²)`;
//! * the cantilever's first natural period (Euler–Bernoulli), and the period fitted to
//!   a free vibration;
//! * pure bending of the cantilever (section 4.2.2): `v = σ₁ L² / (E h)`, `E = 3G`
//!   (incompressible) or `μ(3λ + 2μ)/(λ + μ)` (compressible laws); in plane strain
//!   `E/(1 − ν²)`: `4G` or `4μ(λ + μ)/(λ + 2μ)`;
//! * the thick-walled tube (section 5.1), plane strain: inflation of a layered,
//!   incompressible, fibre-reinforced tube with residual stress from an opening angle
//!   and an axial pre-stretch, reduced to one dimension and solved to round-off.
//!
//! **The tube (derived here).** The stress-free state is a ring sector
//! `R ∈ [R_i, R_o]`, `Θ ∈ [0, 2π − α]` (opening angle `α`); closing it and stretching it
//! axially by `λ_z` gives `r² = r_i² + (R² − R_i²)/(k λ_z)`, `θ = k Θ`, `z = λ_z Z`,
//! `k = 2π/(2π − α)` (incompressible: `λ_r λ_θ λ_z = 1`), with principal stretches
//! `λ_r = R/(k λ_z r)`, `λ_θ = k r/R`, `λ_z`. Fibres of angle `±β` to the circumference
//! in the stress-free state, `a₀ = cos β e_Θ ± sin β e_Z`. With the extra stress `τ` of
//! the law at `F = diag(λ_r, λ_θ, λ_z)`, radial equilibrium `dσ_rr/dr = (σ_θθ − σ_rr)/r`
//! and `σ_rr(r_i) = −P`, `σ_rr(r_o) = 0` give
//! `P = ∫_{r_i}^{r_o} (τ_θθ − τ_rr) dr/r`, an equation for `r_i`; then
//! `σ_rr(r) = −P + ∫_{r_i}^{r} (τ_θθ − τ_rr) dr/r`, `σ_θθ = σ_rr + τ_θθ − τ_rr`,
//! `σ_zz = σ_rr + τ_zz − τ_rr`. The integrals are evaluated in `R`
//! (`dr/dR = R/(k λ_z r)`) by composite Gauss–Legendre per layer. For one neo-Hookean
//! layer, `α = 0`, `λ_z = 1`, this is `P/G = ½ [ln(R²/r²) − c/r²]` between the surfaces,
//! `c = r² − R²` (the closed form, checked in the tests).

use crate::material::{Material, M3};
use crate::solver::Frame;
use fem::Error;
use std::f64::consts::PI;

/// The Cauchy stress of incompressible neo-Hookean uniaxial tension at stretch `λ`:
/// `G (λ² − 1/λ)` in 3D (lateral stretches `λ^{−1/2}`, free); in plane strain (`dim` 2:
/// `λ₃ = 1` held, `λ₂ = 1/λ` free) `G (λ² − λ⁻²)`, with the out-of-plane reaction
/// [`plane_strain_uniaxial_szz`].
pub fn uniaxial_stress(g: f64, stretch: f64, dim: usize) -> f64 {
    match dim {
        2 => g * (stretch * stretch - 1.0 / (stretch * stretch)),
        _ => g * (stretch * stretch - 1.0 / stretch),
    }
}

/// The out-of-plane stress `σ₃₃ = G (1 − λ⁻²)` that holds `λ₃ = 1` in plane-strain
/// uniaxial tension.
pub fn plane_strain_uniaxial_szz(g: f64, stretch: f64) -> f64 {
    g * (1.0 - 1.0 / (stretch * stretch))
}

/// The stretch with `uniaxial_stress(G, λ, dim) = σ` (Newton from λ = 1; the stress
/// increases with λ).
pub fn uniaxial_stretch(g: f64, sigma: f64, dim: usize) -> f64 {
    let mut lam: f64 = 1.0;
    for _ in 0..100 {
        let f = uniaxial_stress(g, lam, dim) - sigma;
        let df = match dim {
            2 => g * (2.0 * lam + 2.0 / lam.powi(3)),
            _ => g * (2.0 * lam + 1.0 / (lam * lam)),
        };
        let step = f / df;
        lam = (lam - step).max(0.5 * lam);
        if step.abs() < 1e-15 * lam {
            break;
        }
    }
    lam
}

/// Beam theory: the end deflection `σ₁ L² / (E h)` (in plane strain `E` is the
/// plane-strain modulus, [`bending_modulus`]).
pub fn beam_deflection(sigma1: f64, length: f64, height: f64, young: f64) -> f64 {
    sigma1 * length * length / (young * height)
}

/// Euler–Bernoulli beam theory: the first natural period of a cantilever of length `L`,
/// height `h` (rectangular section) and density `ρ`, `2π / (1.8751² √(E h² / (12 ρ L⁴)))`
/// (`E` the bending modulus, [`bending_modulus`]).
pub fn cantilever_period(young: f64, density: f64, length: f64, height: f64) -> f64 {
    let omega = 1.875_104_068_711_961f64.powi(2)
        * (young * height * height / (12.0 * density * length.powi(4))).sqrt();
    2.0 * PI / omega
}

/// The period of the sinusoid `a cos ωt + b sin ωt + c` that fits the samples `(t, v)`
/// best in least squares, searched in `[0.8, 1.2] ω₀` (a grid of 400, then golden
/// sections): the period of a free vibration dominated by one mode.
pub fn fitted_period(t: &[f64], v: &[f64], omega0: f64) -> f64 {
    let misfit = |w: f64| {
        let rows: Vec<[f64; 3]> = t
            .iter()
            .map(|&x| [(w * x).cos(), (w * x).sin(), 1.0])
            .collect();
        let (mut a, mut b) = ([[0.0; 3]; 3], [0.0; 3]);
        for (r, &y) in rows.iter().zip(v) {
            for i in 0..3 {
                b[i] += r[i] * y;
                for j in 0..3 {
                    a[i][j] += r[i] * r[j];
                }
            }
        }
        // Cramer's rule on the normal equations
        let d = crate::material::det(&a);
        let c = [0, 1, 2].map(|k| {
            let mut m = a;
            for i in 0..3 {
                m[i][k] = b[i];
            }
            crate::material::det(&m) / d
        });
        rows.iter()
            .zip(v)
            .map(|(r, &y)| (r[0] * c[0] + r[1] * c[1] + r[2] * c[2] - y).powi(2))
            .sum::<f64>()
    };
    let (lo, hi) = (0.8 * omega0, 1.2 * omega0);
    let h = (hi - lo) / 400.0;
    let k = (0..=400)
        .min_by(|&i, &j| misfit(lo + h * i as f64).total_cmp(&misfit(lo + h * j as f64)))
        .unwrap_or(200);
    let (mut a, mut b) = (lo + h * (k as f64 - 1.0), lo + h * (k as f64 + 1.0));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (x1, x2) = (b - g * (b - a), a + g * (b - a));
        if misfit(x1) < misfit(x2) {
            b = x2;
        } else {
            a = x1;
        }
    }
    2.0 * PI / (0.5 * (a + b))
}

/// The small-strain Young's modulus of a law: `3G` for the incompressible laws,
/// `μ(3λ + 2μ)/(λ + μ)` for the compressible ones (Poisson ratio `λ/(2(λ + μ))`).
pub fn young_modulus(m: &Material) -> f64 {
    match *m {
        Material::NeoHookean { g } | Material::FibreReinforced { g, .. } => 3.0 * g,
        Material::CompressibleNeoHookean { mu, lambda }
        | Material::StVenantKirchhoff { mu, lambda } => {
            mu * (3.0 * lambda + 2.0 * mu) / (lambda + mu)
        }
    }
}

/// The modulus of beam bending: Young's modulus in 3D (a beam free to contract
/// sideways), the plane-strain modulus `E/(1 − ν²)` in 2D: `4G` for the incompressible
/// laws, `4μ(λ + μ)/(λ + 2μ)` for the compressible ones.
pub fn bending_modulus(m: &Material, dim: usize) -> f64 {
    match (dim, m) {
        (3, _) => young_modulus(m),
        (_, &Material::NeoHookean { g } | &Material::FibreReinforced { g, .. }) => 4.0 * g,
        (
            _,
            &Material::CompressibleNeoHookean { mu, lambda }
            | &Material::StVenantKirchhoff { mu, lambda },
        ) => 4.0 * mu * (lambda + mu) / (lambda + 2.0 * mu),
    }
}

/// A wall layer in its stress-free state.
#[derive(Clone, Debug)]
pub struct WallLayer {
    pub name: String,
    pub thickness: f64,
    pub material: Material,
    /// two fibre families at `±β` (degrees) to the circumferential direction
    pub fibre_angle_deg: Option<f64>,
}

/// A layered tube in its stress-free (opened) state, closed and stretched axially.
#[derive(Clone, Debug)]
pub struct Tube {
    /// stress-free inner radius
    pub inner_radius: f64,
    pub layers: Vec<WallLayer>,
    /// opening angle α of the stress-free sector, degrees (0: a closed stress-free ring)
    pub opening_angle_deg: f64,
    /// axial stretch λ_z from the stress-free state
    pub axial_stretch: f64,
}

/// Stresses at a radius of the tube.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TubeStress {
    pub rr: f64,
    pub tt: f64,
    pub zz: f64,
}

/// Gauss–Legendre points per sub-interval and sub-intervals per layer.
const GAUSS: usize = 8;
const PIECES: usize = 8;

impl Tube {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.inner_radius > 0.0) {
            return Err(format!(
                "inner radius {}: must be positive",
                self.inner_radius
            ));
        }
        if !(self.opening_angle_deg >= 0.0 && self.opening_angle_deg < 360.0) {
            return Err(format!(
                "opening angle {} degrees: allowed 0 <= angle < 360",
                self.opening_angle_deg
            ));
        }
        if !(self.axial_stretch > 0.0) {
            return Err(format!(
                "axial stretch {}: must be positive",
                self.axial_stretch
            ));
        }
        if self.layers.is_empty() {
            return Err("the wall needs at least one layer".into());
        }
        for l in &self.layers {
            if !(l.thickness > 0.0) {
                return Err(format!(
                    "layer '{}': thickness {} must be positive",
                    l.name, l.thickness
                ));
            }
            if !l.material.is_incompressible() {
                return Err(format!(
                    "layer '{}': the tube reference needs an incompressible law",
                    l.name
                ));
            }
        }
        Ok(())
    }

    fn k(&self) -> f64 {
        2.0 * PI / (2.0 * PI - self.opening_angle_deg.to_radians())
    }

    /// Stress-free radii of the layer boundaries, inner surface first.
    pub fn stress_free_radii(&self) -> Vec<f64> {
        let mut r = vec![self.inner_radius];
        for l in &self.layers {
            r.push(r.last().expect("radii") + l.thickness);
        }
        r
    }

    /// Current radius of the stress-free radius `big_r` when the inner radius is `ri`.
    pub fn radius(&self, ri: f64, big_r: f64) -> f64 {
        (ri * ri + (big_r * big_r - self.inner_radius.powi(2)) / (self.k() * self.axial_stretch))
            .sqrt()
    }

    /// Stress-free radius of the current radius `r` when the inner radius is `ri`.
    pub fn stress_free_radius(&self, ri: f64, r: f64) -> f64 {
        (self.inner_radius.powi(2) + self.k() * self.axial_stretch * (r * r - ri * ri))
            .max(0.0)
            .sqrt()
    }

    /// The layer of a stress-free radius (interfaces belong to the inner layer).
    pub fn layer_of(&self, big_r: f64) -> usize {
        let radii = self.stress_free_radii();
        (1..radii.len())
            .find(|&k| big_r <= radii[k])
            .unwrap_or(radii.len() - 1)
            - 1
    }

    /// The deformation from the stress-free state at stress-free radius `big_r` of layer
    /// `layer`, in the (r, θ, z) basis, and the fibre directions in that basis.
    fn polar(&self, ri: f64, big_r: f64, layer: usize) -> (M3, Vec<[f64; 3]>) {
        let r = self.radius(ri, big_r);
        let (k, lz) = (self.k(), self.axial_stretch);
        let f = [
            [big_r / (k * lz * r), 0.0, 0.0],
            [0.0, k * r / big_r, 0.0],
            [0.0, 0.0, lz],
        ];
        let fibres = match self.layers[layer].fibre_angle_deg {
            Some(beta) => {
                let (s, c) = beta.to_radians().sin_cos();
                vec![[0.0, c, s], [0.0, c, -s]]
            }
            None => Vec::new(),
        };
        (f, fibres)
    }

    /// Extra stress (τ_rr, τ_θθ, τ_zz).
    fn tau(&self, ri: f64, big_r: f64, layer: usize) -> [f64; 3] {
        let (f, fib) = self.polar(ri, big_r, layer);
        let (t, _) = self.layers[layer].material.eval(&f, &fib);
        [t[0][0], t[1][1], t[2][2]]
    }

    /// `∫ g(R) dR` over `[a, b]` inside one layer, composite Gauss–Legendre.
    fn integrate(a: f64, b: f64, g: impl Fn(f64) -> f64) -> f64 {
        let (x, w) = fem::quadrature::gauss_jacobi(GAUSS, 0.0);
        let h = (b - a) / PIECES as f64;
        let mut sum = 0.0;
        for p in 0..PIECES {
            let c = a + (p as f64 + 0.5) * h;
            for (xi, wi) in x.iter().zip(&w) {
                sum += 0.5 * h * wi * g(c + 0.5 * h * xi);
            }
        }
        sum
    }

    /// `∫_{R_i}^{big_r} (τ_θθ − τ_rr)/r (dr/dR) dR`: the rise of σ_rr from the inner surface.
    fn rise(&self, ri: f64, big_r: f64) -> f64 {
        let radii = self.stress_free_radii();
        let kl = self.k() * self.axial_stretch;
        let mut sum = 0.0;
        for l in 0..self.layers.len() {
            let (a, b) = (radii[l], radii[l + 1].min(big_r));
            if b <= a {
                break;
            }
            sum += Self::integrate(a, b, |rr| {
                let t = self.tau(ri, rr, l);
                let r = self.radius(ri, rr);
                (t[1] - t[0]) / r * rr / (kl * r)
            });
        }
        sum
    }

    /// The internal pressure that holds the inner radius at `ri`.
    pub fn pressure(&self, ri: f64) -> f64 {
        self.rise(ri, *self.stress_free_radii().last().expect("radii"))
    }

    /// The inner radius under internal pressure `p` (bisection to round-off).
    pub fn inner_radius(&self, p: f64) -> Result<f64, Error> {
        let mut lo = 1e-9 * self.inner_radius;
        let mut hi = self.inner_radius;
        while self.pressure(hi) < p {
            lo = hi;
            hi *= 2.0;
            if hi > 1e4 * self.inner_radius {
                return Err(Error::new(format!(
                    "pressure {p:e}: beyond what the tube can hold (its inflation has a limit pressure)"
                )));
            }
        }
        if self.pressure(lo) > p {
            return Err(Error::new(format!(
                "pressure {p:e}: no inner radius gives it"
            )));
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.pressure(mid) < p {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-15 * hi {
                break;
            }
        }
        Ok(0.5 * (lo + hi))
    }

    /// Current radii of the layer boundaries when the inner radius is `ri`.
    pub fn radii(&self, ri: f64) -> Vec<f64> {
        self.stress_free_radii()
            .iter()
            .map(|&rr| self.radius(ri, rr))
            .collect()
    }

    /// Stresses at current radius `r` under pressure `p` with inner radius `ri`.
    pub fn stress(&self, p: f64, ri: f64, r: f64) -> TubeStress {
        let big_r = self.stress_free_radius(ri, r);
        let t = self.tau(ri, big_r, self.layer_of(big_r));
        let rr = -p + self.rise(ri, big_r);
        TubeStress {
            rr,
            tt: rr + t[1] - t[0],
            zz: rr + t[2] - t[0],
        }
    }

    /// Mean axial stress over the wall cross-section, `∫ σ_zz r dr / ∫ r dr`.
    pub fn mean_axial_stress(&self, p: f64, ri: f64) -> f64 {
        let radii = self.stress_free_radii();
        let mut num = 0.0;
        for l in 0..self.layers.len() {
            num += Self::integrate(radii[l], radii[l + 1], |rr| {
                self.stress(p, ri, self.radius(ri, rr)).zz * rr
            });
        }
        let ro = *radii.last().expect("radii");
        num / (0.5 * (ro * ro - radii[0] * radii[0]))
    }

    /// The material frame at mesh point `x` of layer `layer` of the load-free tube whose
    /// inner radius is `ri0` (axis z): `F₀` from the stress-free state and the fibre
    /// directions, in Cartesian components. The stress-free state is rotated onto the
    /// local polar basis (the laws are isotropic apart from the fibres, which rotate with
    /// it), so `F₀ = λ_r e_r e_r + λ_θ e_θ e_θ + λ_z e_z e_z`.
    pub fn frame(&self, ri0: f64, layer: usize, x: [f64; 3]) -> Frame {
        let r = x[0].hypot(x[1]);
        let big_r = self.stress_free_radius(ri0, r);
        let (f, fib) = self.polar(ri0, big_r, layer);
        let (s, c) = (x[1] / r, x[0] / r);
        let basis = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]; // e_r, e_θ, e_z
        let to_cartesian = |v: [f64; 3]| -> [f64; 3] {
            [0, 1, 2].map(|a| (0..3).map(|k| v[k] * basis[k][a]).sum())
        };
        let mut f0 = [[0.0; 3]; 3];
        for k in 0..3 {
            for a in 0..3 {
                for b in 0..3 {
                    f0[a][b] += f[k][k] * basis[k][a] * basis[k][b];
                }
            }
        }
        Frame {
            fibres: fib.into_iter().map(to_cartesian).collect(),
            f0: Some(f0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neo_tube(alpha: f64, lz: f64) -> Tube {
        Tube {
            inner_radius: 1.0,
            layers: vec![WallLayer {
                name: "wall".into(),
                thickness: 1.0,
                material: Material::NeoHookean { g: 1.0 },
                fibre_angle_deg: None,
            }],
            opening_angle_deg: alpha,
            axial_stretch: lz,
        }
    }

    #[test]
    fn closed_form_of_the_neo_hookean_tube() {
        let t = neo_tube(0.0, 1.0);
        let p = 0.4;
        let ri = t.inner_radius(p).unwrap();
        let c = ri * ri - 1.0;
        let term = |rr: f64| {
            let r2 = rr * rr + c;
            (rr * rr / r2).ln() - c / r2
        };
        let closed = 0.5 * (term(2.0) - term(1.0));
        assert!((closed - p).abs() < 1e-13, "{closed} vs {p}");
        // the boundary conditions and the unloaded state
        let ro = t.radius(ri, 2.0);
        assert!((t.stress(p, ri, ri).rr + p).abs() < 1e-14);
        assert!(t.stress(p, ri, ro).rr.abs() < 1e-13);
        assert!((t.inner_radius(0.0).unwrap() - 1.0).abs() < 1e-12);
    }

    /// Closing an opened ring leaves residual stresses that balance: compression inside,
    /// tension outside, no net hoop force (∫ σ_θθ dr = P r_i = 0 at P = 0).
    #[test]
    fn opened_ring_closes_with_self_equilibrated_residual_stress() {
        let t = neo_tube(160.0, 1.1);
        let ri = t.inner_radius(0.0).unwrap();
        let radii = t.radii(ri);
        let (a, b) = (radii[0], radii[1]);
        let s_in = t.stress(0.0, ri, a);
        let s_out = t.stress(0.0, ri, b);
        assert!(s_in.rr.abs() < 1e-13 && s_out.rr.abs() < 1e-13);
        assert!(s_in.tt < 0.0 && s_out.tt > 0.0, "{s_in:?} {s_out:?}");
        let n = 2000;
        let hoop: f64 = (0..n)
            .map(|i| {
                t.stress(0.0, ri, a + (i as f64 + 0.5) * (b - a) / n as f64)
                    .tt
            })
            .sum::<f64>()
            * (b - a)
            / n as f64;
        assert!(hoop.abs() < 1e-6, "net hoop force {hoop:e}");
        // the frame's F0 is isochoric and maps the stress-free state onto the mesh
        let fr = t.frame(ri, 0, [0.3 * (a + b), 0.4 * (a + b), 0.2]);
        let d = crate::material::det(&fr.f0.unwrap());
        assert!((d - 1.0).abs() < 1e-14);
    }

    #[test]
    fn uniaxial_stretch_inverts_the_stress() {
        for dim in [2, 3] {
            for lam in [0.6, 0.77, 1.0, 2.0, 4.0] {
                let s = uniaxial_stress(3.0, lam, dim);
                assert!((uniaxial_stretch(3.0, s, dim) - lam).abs() < 1e-13 * lam);
            }
        }
    }
}
