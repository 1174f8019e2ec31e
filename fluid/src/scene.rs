//! Fluid scenes: the `[scene]` and `[fluid]` sections of a TOML scene file (other
//! sections belong to other processes and are ignored here).
//!
//! ```toml
//! [scene]
//! name = "beltrami"
//! dim = 3
//! t_end = 0.1
//! steps = 100
//!
//! [fluid]
//! density = 1.0
//! time_scheme = "backward_euler"      # or "bdf2", "steady"
//! viscosity = { eta0 = 1.0 }          # Carreau–Yasuda: eta0, eta_inf, lambda, a, n (a number: Newtonian)
//! exact = { beltrami = { a = 0.7853981633974483, d = 1.5707963267948966 } }
//! mesh = { generator = "box", shape = "hex", cells = 4, min = -1.0, max = 1.0 }
//! [[fluid.boundary]]
//! regions = ["all"]
//! type = "velocity"                   # "velocity", "normal_velocity", "traction"
//! value = "exact"                     # or [vx, vy, vz], or { parabolic = .. }, or { pressure = p }
//! ```
//!
//! `--set key=value` overrides any key by its full path (`fluid.mesh.cells=8`); values
//! are TOML (`8`, `"tet"`, `[1, 0, 0]`).

use crate::viscosity::CarreauYasuda;
use fem::Error;
use serde::Deserialize;

pub use fem::scene::{Cells, Header};

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TimeScheme {
    BackwardEuler,
    Bdf2,
    Steady,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Exact {
    /// Ethier–Steinman flow with parameters a, d (3D)
    Beltrami { a: f64, d: f64 },
    /// Taylor–Green vortices with wave number k (2D)
    TaylorGreen { k: f64 },
    /// pulsatile flow between plates y = centre ± half_width driven by
    /// fluid.body_force = [A, 0] cos(body_force_omega t) (2D)
    Womersley { centre: f64, half_width: f64 },
}

pub use mesher::spec::MeshSpec;

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BcType {
    /// all velocity components prescribed
    Velocity,
    /// normal component prescribed (value: the normal velocity, a number), tangential free
    NormalVelocity,
    /// tangential components prescribed (value: a vector whose tangential part is taken,
    /// or "zero"), normal component free — with a traction on the same region this is the
    /// fully developed outflow of eq. 4
    TangentialVelocity,
    /// traction s = σ·n prescribed (value: vector, or { pressure = p } for s = −p n)
    Traction,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Value {
    Name(String),
    Number(f64),
    Vector(Vec<f64>),
    Profile(Profile),
}

/// Time-dependent profiles: `u = peak (1 − r²/R²) a(t) e` (parabolic, r the distance
/// from the centre line/plane through `centre` along `direction`), `u = peak a(t) e`
/// (plug), `s = −pressure a(t) n` (pressure), with `a(t) = cos(ω t)`, or — when `curve`
/// is given — the flow curve `a(t)`: piecewise linear through the `[time, value]` points,
/// repeated with `period` if given (a cardiac cycle), held constant beyond the ends
/// otherwise.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub parabolic: Option<f64>,
    pub plug: Option<f64>,
    /// Womersley's pulsatile profile on a circular inlet (3D) for the flow rate
    /// `womersley · a(t)` (a flow, not a speed), from the Fourier series of `a(t)` over
    /// its period (`curve` with `period`, or `cos ωt`; [`crate::exact::WomersleyPipe`])
    #[serde(default)]
    pub womersley: Option<f64>,
    /// harmonics of the Womersley series (default 16)
    #[serde(default)]
    pub harmonics: Option<usize>,
    /// the Newtonian viscosity of the Womersley profile (default: `fluid.viscosity.eta0`
    /// of a Newtonian fluid; required for Carreau–Yasuda)
    #[serde(default)]
    pub viscosity: Option<f64>,
    pub pressure: Option<f64>,
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
    #[serde(default)]
    pub centre: Option<[f64; 3]>,
    #[serde(default)]
    pub radius: Option<f64>,
    #[serde(default)]
    pub omega: f64,
    #[serde(default)]
    pub curve: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub period: Option<f64>,
}

impl Profile {
    /// The time factor a(t).
    pub fn amplitude(&self, t: f64) -> f64 {
        let Some(c) = &self.curve else {
            return (self.omega * t).cos();
        };
        let t = match self.period {
            Some(p) if p > 0.0 => t.rem_euclid(p),
            _ => t,
        };
        if t <= c[0][0] {
            return c[0][1];
        }
        for w in c.windows(2) {
            if t <= w[1][0] {
                let s = (t - w[0][0]) / (w[1][0] - w[0][0]);
                return w[0][1] + s * (w[1][1] - w[0][1]);
            }
        }
        c[c.len() - 1][1]
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Boundary {
    /// boundary-region names, or ["all"] for the whole boundary
    pub regions: Vec<String>,
    #[serde(rename = "type")]
    pub kind: BcType,
    pub value: Value,
    /// for type "velocity": prescribe only these Cartesian components (0 = x, 1 = y,
    /// 2 = z); the others stay free
    #[serde(default)]
    pub components: Option<Vec<usize>>,
}

/// A lumped outlet model on a boundary region (`[[fluid.windkessel]]`): the three-element
/// Windkessel (RCR) `P = R_p Q + P_c`, `C dP_c/dt = Q − (P_c − P_d)/R_d`, with `Q` the
/// flow out through the region and `P` the pressure it puts on it (traction `−P n`);
/// `capacitance = 0` is a resistance `R_p + R_d`. Implicit: `P(Q)` and its derivative are
/// in the fluid's Newton ([`crate::solver`]).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Windkessel {
    pub region: String,
    /// R_p (default 0)
    #[serde(default)]
    pub proximal_resistance: f64,
    /// C (default 0: a resistance)
    #[serde(default)]
    pub capacitance: f64,
    /// R_d (> 0)
    pub distal_resistance: f64,
    /// P_d (default 0)
    #[serde(default)]
    pub distal_pressure: f64,
    /// P_c at t = 0 (default P_d)
    #[serde(default)]
    pub initial_pressure: Option<f64>,
}

/// The convective velocity `c` of the momentum equation's `ρ (c·∇)v`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Convection {
    /// `c = v − v_g` at the step's end: the nonlinear equations, solved by Newton
    #[default]
    Implicit,
    /// `c = v* − v_g` with `v*` extrapolated from the last steps (`2vⁿ − vⁿ⁻¹` with BDF2,
    /// `vⁿ` with backward Euler): the momentum equation is linear in the step's
    /// unknowns (a semi-implicit, Oseen step: a Newtonian fluid without backflow
    /// stabilization takes one linear solve with the Jacobian's corrections), at the cost
    /// of a time error of the scheme's order
    Extrapolated,
}

/// The continuity equation on a moving mesh (ALE).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AleContinuity {
    /// the conservative ALE mass balance of each cell,
    /// `δₜ|K| + ∫_∂K (v − v_g)·n dΓ = 0` with the volume's rate `δₜ` the time scheme's
    /// (the discrete geometric conservation law): the volume the mesh gains in a step is
    /// the fluid that flows in, to round-off
    #[default]
    Conservative,
    /// `∇·v = 0` on the step's end configuration Ωⁿ⁺¹ (the paper's eq. 9 as written):
    /// the volume balance holds to the time scheme's error
    Current,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViscosityTangent {
    /// successive substitution (eq. 14)
    Picard,
    /// full Newton tangent of η(γ̇)
    Newton,
}

/// The fluid's Newton settings: the shared `newton` table ([`fem::scene::Newton`]) with
/// the fluid's defaults.
#[derive(Clone, Debug, Deserialize)]
#[serde(try_from = "fem::scene::Newton")]
pub struct Newton {
    pub rtol: f64,
    pub atol: f64,
    /// converged when a correction (after the first) is below `utol` times the state
    pub utol: f64,
    pub max_iterations: usize,
    pub viscosity: ViscosityTangent,
    /// reuse the LU factorization across iterations and steps while Newton contracts
    /// by at least `reuse_ratio` per iteration (modified Newton)
    pub reuse_factorization: bool,
    pub reuse_ratio: f64,
    pub max_backtracks: usize,
    /// matrix of the Newton corrections: "symmetric" (LDLᵀ of the symmetric Stokes-like
    /// part, factored once, falling back to the Jacobian when it contracts slower than
    /// `reuse_ratio`) or "jacobian" (LU of the Newton Jacobian)
    pub matrix: CorrectionMatrix,
    /// `linear = "gmres"`: the Jacobian corrections by GMRES preconditioned with the last
    /// LU, to the relative tolerance, within the iterations (else a refactorization)
    pub gmres: Option<(f64, usize)>,
    /// `linear = "iterative"`: the symmetric corrections by flexible GMRES with the block
    /// preconditioner of [`fem::saddle`] instead of the LDLᵀ (no factor in memory), to
    /// the relative tolerance (`gmres_rtol`, default 1e-4), within the iterations
    /// (`gmres_iterations`, default 300)
    pub iterative: Option<(f64, usize)>,
    /// the LU's pivoting ([`fem::linsolve::Pivoting`]; default restricted)
    pub pivoting: fem::linsolve::Pivoting,
}

impl TryFrom<fem::scene::Newton> for Newton {
    type Error = String;

    fn try_from(n: fem::scene::Newton) -> Result<Newton, String> {
        n.uses(
            "fluid",
            &[
                "rtol",
                "atol",
                "utol",
                "max_iterations",
                "max_backtracks",
                "reuse_factorization",
                "reuse_ratio",
                "matrix",
                "viscosity",
                "linear",
                "gmres_rtol",
                "gmres_iterations",
                "pivoting",
            ],
        )?;
        let pivoting = choice(
            "pivoting",
            n.pivoting.as_deref(),
            &[
                ("restricted", fem::linsolve::Pivoting::Restricted),
                ("partial", fem::linsolve::Pivoting::Partial),
            ],
        )?;
        let linear = choice(
            "linear",
            n.linear.as_deref(),
            &[
                ("direct", Linear::Direct),
                ("gmres", Linear::Gmres),
                ("iterative", Linear::Iterative),
            ],
        )?;
        let iterative = linear == Linear::Iterative;
        let gmres = linear == Linear::Gmres;
        let gmres_rtol = n.gmres_rtol.unwrap_or(1e-4);
        if !(gmres_rtol > 0.0 && gmres_rtol < 1.0) {
            return Err(format!(
                "fluid.newton.gmres_rtol = {gmres_rtol}: allowed between 0 and 1 (exclusive)"
            ));
        }
        let gmres_iterations = n
            .gmres_iterations
            .unwrap_or(if iterative { 300 } else { 30 });
        if gmres_iterations == 0 {
            return Err("fluid.newton.gmres_iterations = 0: allowed 1 or more".into());
        }
        let viscosity = choice(
            "viscosity",
            n.viscosity.as_deref(),
            &[
                ("picard", ViscosityTangent::Picard),
                ("newton", ViscosityTangent::Newton),
            ],
        )?;
        let matrix = choice(
            "matrix",
            n.matrix.as_deref(),
            &[
                ("symmetric", CorrectionMatrix::Symmetric),
                ("jacobian", CorrectionMatrix::Jacobian),
            ],
        )?;
        if iterative && matrix != CorrectionMatrix::Symmetric {
            return Err(
                "fluid.newton.linear = \"iterative\" solves the symmetric corrections: \
                 it needs fluid.newton.matrix = \"symmetric\" (the default)"
                    .into(),
            );
        }
        Ok(Newton {
            rtol: n.rtol.unwrap_or(1e-8),
            // no absolute tolerance by default: an absolute number depends on the units;
            // the round-off floor of the residual (fem::sparse::residual_floor) stops
            // Newton where rtol would ask for more than the arithmetic gives
            atol: n.atol.unwrap_or(0.0),
            utol: n.utol.unwrap_or(1e-8),
            max_iterations: n.max_iterations.unwrap_or(30),
            viscosity,
            reuse_factorization: n.reuse_factorization.unwrap_or(true),
            reuse_ratio: n.reuse_ratio.unwrap_or(0.1),
            max_backtracks: n.max_backtracks.unwrap_or(6),
            matrix,
            gmres: gmres.then_some((gmres_rtol, gmres_iterations)),
            iterative: iterative.then_some((gmres_rtol, gmres_iterations)),
            pivoting,
        })
    }
}

/// The option named `value` of `fluid.newton.KEY` (none: the first), or an error that
/// lists the allowed names.
fn choice<T: Copy>(key: &str, value: Option<&str>, options: &[(&str, T)]) -> Result<T, String> {
    let Some(v) = value else {
        return Ok(options[0].1);
    };
    match options.iter().find(|(name, _)| *name == v) {
        Some((_, t)) => Ok(*t),
        None => {
            let allowed: Vec<String> = options.iter().map(|(n, _)| format!("\"{n}\"")).collect();
            Err(format!(
                "fluid.newton.{key} = \"{v}\": allowed {}",
                allowed.join(", ")
            ))
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Linear {
    Direct,
    Gmres,
    Iterative,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CorrectionMatrix {
    Symmetric,
    Jacobian,
}

impl Default for Newton {
    fn default() -> Self {
        Newton::try_from(fem::scene::Newton::default()).expect("defaults")
    }
}

pub use fem::scene::Output;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    pub density: f64,
    pub viscosity: CarreauYasuda,
    #[serde(default = "be")]
    pub time_scheme: TimeScheme,
    pub exact: Option<Exact>,
    pub mesh: MeshSpec,
    #[serde(default)]
    pub boundary: Vec<Boundary>,
    #[serde(default)]
    pub body_force: Option<[f64; 3]>,
    /// the body force is `body_force · cos(body_force_omega · t)`
    #[serde(default)]
    pub body_force_omega: f64,
    #[serde(default)]
    pub newton: Newton,
    #[serde(default)]
    pub output: Output,
    /// time series per step: boundary quantities and probes ([`crate::history`])
    #[serde(default)]
    pub history: crate::history::HistorySpec,
    /// quadrature degree (default: the element's, 5 on tetrahedra: `fluid::solver::fluid_degree`)
    pub quadrature: Option<usize>,
    /// the continuity equation when the mesh moves: "conservative" (default) or "current"
    #[serde(default)]
    pub ale_continuity: AleContinuity,
    /// the convective velocity: "implicit" (default, Newton) or "extrapolated"
    /// (semi-implicit)
    #[serde(default)]
    pub convection: Convection,
    /// lumped outlet models (RCR Windkessel, resistance), one per region
    #[serde(default)]
    pub windkessel: Vec<Windkessel>,
    /// backflow stabilization on outlets ([`crate::kernel::backflow_facet`])
    #[serde(default)]
    pub backflow: Option<Backflow>,
    /// the initial state from a frame of an earlier run on the same mesh (a `.vtu` the
    /// fluid wrote, relative to the scene's folder; [`crate::solver::FluidSolver::new`])
    pub initial: Option<std::path::PathBuf>,
    /// artificial viscosity in boxes of cells, always or while an immersed valve is
    /// closed (paper section 5.3)
    #[serde(default)]
    pub artificial_viscosity: Vec<ArtificialViscosity>,
    /// the whole mesh translating at a constant velocity (an ALE run in a moving frame)
    pub mesh_motion: Option<MeshMotion>,
}

/// `fluid.mesh_motion = { velocity = [U_x, U_y, U_z] }`: every mesh node moves at the
/// constant velocity U, `x(t) = x(0) + U t`, and the grid velocity U enters the
/// convective velocity `v − v_g` (eq. 39–41) — a body carried with its body-fitted mesh,
/// walls parallel to U sliding along themselves, conditions in the fixed frame. A
/// standalone run's (or a coupler run's of the fluid alone): with an interface the
/// coupler's grid moves the mesh.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshMotion {
    pub velocity: [f64; 3],
}

/// `[[fluid.artificial_viscosity]]`: a constant viscosity `eta` added to the fluid's in
/// the cells whose centroid lies in `box` (`[x_min, x_max, y_min, y_max]`, in 3D also
/// `z_min, z_max`) — in every step, or with `while_closed = "BODY"` (a fictitious-domain
/// run) in the steps that the immersed body of that name (its process: `valve`,
/// `valve_in`, …) begins held on its closing stop. Paper section 5.3: the vorticity the
/// moving valves shed into the channels meets the channels' open ends and makes the
/// flow unstable; an artificial viscosity in a channel while its valve is closed damps
/// it. It changes the equations there: a modelling choice, reported in the summary.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ArtificialViscosity {
    pub eta: f64,
    #[serde(rename = "box")]
    pub region: Vec<f64>,
    pub while_closed: Option<String>,
}

/// `[fluid.backflow]`: the stabilization `−(β ρ/2) ∫ (v·n)₋ v·w dΓ` on outlet regions
/// (traction, Windkessel or traction-free ones).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Backflow {
    pub regions: Vec<String>,
    /// β (default 1: the convective energy inflow taken out entirely)
    #[serde(default = "one")]
    pub beta: f64,
}

fn one() -> f64 {
    1.0
}

fn be() -> TimeScheme {
    TimeScheme::BackwardEuler
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub scene: Header,
    pub fluid: FluidSection,
    /// directory of the scene file (mesh files are relative to it)
    pub base: std::path::PathBuf,
    /// what a checkpoint of this scene must match (`wire::checkpoint::identity`)
    pub identity: toml::Table,
}

impl Scene {
    /// Parse scene text, apply `--set` overrides, validate.
    pub fn parse(text: &str, name: &str, sets: &[(String, String)]) -> Result<Scene, Error> {
        let table = fem::scene::table(text, name, sets)?;
        let get = |key: &str| {
            table
                .get(key)
                .cloned()
                .ok_or_else(|| Error::new(format!("{name}: missing section [{key}]")))
        };
        let scene: Header = get("scene")?.try_into().map_err(|e: toml::de::Error| {
            Error::new(format!("{name}: [scene]: {}", e.message()))
        })?;
        let fluid: FluidSection = get("fluid")?.try_into().map_err(|e: toml::de::Error| {
            Error::new(format!("{name}: [fluid]: {}", e.message()))
        })?;
        let s = Scene {
            scene,
            fluid,
            base: fem::scene::base_dir(&table, name),
            identity: wire::checkpoint::identity(&table, &["scene", "fluid"]),
        };
        fem::scene::checked(s, name, Scene::validate)
    }

    pub fn read(path: &std::path::Path, sets: &[(String, String)]) -> Result<Scene, Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))?;
        Scene::parse(&text, &path.display().to_string(), sets)
    }

    /// Semantic checks; the message names the key, the value and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.scene;
        let f = &self.fluid;
        s.validate()?;
        if s.dim != 2 && s.dim != 3 {
            return Err(format!("scene.dim = {}: allowed 2 or 3", s.dim));
        }
        if let Some(m) = &f.mesh_motion {
            let u = m.velocity;
            if u.iter().any(|x| !x.is_finite()) || (s.dim == 2 && u[2] != 0.0) {
                return Err(format!(
                    "fluid.mesh_motion.velocity = {u:?}: allowed finite, its z component 0 in 2D"
                ));
            }
            if f.time_scheme == TimeScheme::Steady {
                return Err(
                    "fluid.mesh_motion: a steady flow's mesh has no velocity (fluid.time_scheme = \"backward_euler\" or \"bdf2\")".into(),
                );
            }
        }
        if f.convection == Convection::Extrapolated && f.time_scheme == TimeScheme::Steady {
            return Err(
                "fluid.convection = \"extrapolated\": needs a time-dependent scheme (fluid.time_scheme = \"backward_euler\" or \"bdf2\"); a steady flow has no earlier step to extrapolate from".into(),
            );
        }
        if f.time_scheme != TimeScheme::Steady {
            if !(s.t_end > 0.0) {
                return Err(format!(
                    "scene.t_end = {}: must be positive for a time-dependent scene",
                    s.t_end
                ));
            }
            if s.steps == 0 {
                return Err("scene.steps = 0: at least 1".into());
            }
        }
        if !(f.density > 0.0) {
            return Err(format!("fluid.density = {}: must be positive", f.density));
        }
        f.viscosity.validate("fluid.viscosity")?;
        f.mesh.validate("fluid.mesh", s.dim)?;
        if let Some(q) = f.quadrature {
            if !(2..=20).contains(&q) {
                return Err(format!("fluid.quadrature = {q}: allowed 2..=20"));
            }
        }
        self.validate_boundaries()?;
        self.validate_outlets()?;
        for (i, a) in f.artificial_viscosity.iter().enumerate() {
            let key = format!("fluid.artificial_viscosity[{i}]");
            if !(a.eta > 0.0 && a.eta.is_finite()) {
                return Err(format!("{key}.eta = {}: allowed finite and > 0", a.eta));
            }
            let d = s.dim;
            if a.region.len() != 2 * d || a.region.chunks(2).any(|r| !(r[0] < r[1])) {
                return Err(format!(
                    "{key}.box = {:?}: allowed [min, max] per axis ({} numbers for dim {d}), each min < max",
                    a.region,
                    2 * d
                ));
            }
            if a.while_closed.as_deref() == Some("") {
                return Err(format!(
                    "{key}.while_closed = \"\": name the immersed body (its process, e.g. \"valve\")"
                ));
            }
        }
        match f.exact {
            Some(Exact::Beltrami { .. }) if s.dim != 3 => {
                return Err(format!(
                    "fluid.exact = beltrami needs scene.dim = 3, not {}",
                    s.dim
                ));
            }
            Some(Exact::TaylorGreen { .. }) if s.dim != 2 => {
                return Err(format!(
                    "fluid.exact = taylor_green needs scene.dim = 2, not {}",
                    s.dim
                ));
            }
            _ => {}
        }
        let n = &f.newton;
        if !(n.rtol > 0.0 && n.rtol < 1.0) {
            return Err(format!("fluid.newton.rtol = {}: allowed (0, 1)", n.rtol));
        }
        if !(n.utol >= 0.0 && n.utol < 1.0) {
            return Err(format!("fluid.newton.utol = {}: allowed [0, 1)", n.utol));
        }
        if !(n.atol >= 0.0) {
            return Err(format!("fluid.newton.atol = {}: must be >= 0", n.atol));
        }
        if n.max_iterations == 0 {
            return Err("fluid.newton.max_iterations = 0: at least 1".into());
        }
        Ok(())
    }

    /// The outlet models: backflow stabilization and Windkessels (parameters, regions).
    fn validate_outlets(&self) -> Result<(), String> {
        let f = &self.fluid;
        if let Some(b) = &f.backflow {
            if !(b.beta >= 0.0 && b.beta.is_finite()) {
                return Err(format!(
                    "fluid.backflow.beta = {}: allowed finite and >= 0",
                    b.beta
                ));
            }
            if b.regions.is_empty() {
                return Err("fluid.backflow.regions = []: name the outlet regions".into());
            }
            for r in &b.regions {
                if f.boundary.iter().any(|c| {
                    c.regions.contains(r)
                        && matches!(c.kind, BcType::Velocity | BcType::NormalVelocity)
                }) {
                    return Err(format!(
                        "fluid.backflow.regions: \"{r}\" has a velocity or normal-velocity condition (backflow stabilization is for outlets with a traction, a Windkessel or none)"
                    ));
                }
            }
        }
        for (i, w) in f.windkessel.iter().enumerate() {
            let key = format!("fluid.windkessel[{i}]");
            for (name, v) in [
                ("proximal_resistance", w.proximal_resistance),
                ("capacitance", w.capacitance),
            ] {
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(format!("{key}.{name} = {v}: allowed finite and >= 0"));
                }
            }
            if !(w.distal_resistance > 0.0 && w.distal_resistance.is_finite()) {
                return Err(format!(
                    "{key}.distal_resistance = {}: allowed finite and > 0",
                    w.distal_resistance
                ));
            }
            for (name, v) in [
                ("distal_pressure", Some(w.distal_pressure)),
                ("initial_pressure", w.initial_pressure),
            ] {
                if let Some(v) = v.filter(|v| !v.is_finite()) {
                    return Err(format!("{key}.{name} = {v}: must be finite"));
                }
            }
            if f.windkessel[..i].iter().any(|o| o.region == w.region) {
                return Err(format!(
                    "{key}.region = \"{}\": a second Windkessel on the same region",
                    w.region
                ));
            }
            if f.boundary.iter().any(|b| {
                b.regions.contains(&w.region)
                    && matches!(
                        b.kind,
                        BcType::Velocity | BcType::NormalVelocity | BcType::Traction
                    )
            }) {
                return Err(format!(
                    "{key}.region = \"{}\": has a velocity, normal-velocity or traction condition too (allowed beside it: tangential_velocity)",
                    w.region
                ));
            }
        }
        Ok(())
    }

    /// The boundary conditions: value fits type, components, regions.
    fn validate_boundaries(&self) -> Result<(), String> {
        let (s, f) = (&self.scene, &self.fluid);
        for (i, b) in f.boundary.iter().enumerate() {
            let key = format!("fluid.boundary[{i}].value");
            let ok = match (b.kind, &b.value) {
                (BcType::Velocity, Value::Name(n)) => n == "exact" || n == "zero",
                (BcType::Velocity, Value::Vector(v)) => v.len() == s.dim,
                (BcType::Velocity, Value::Profile(p)) => {
                    [p.parabolic, p.plug, p.womersley]
                        .iter()
                        .filter(|v| v.is_some())
                        .count()
                        == 1
                        && p.pressure.is_none()
                }
                (BcType::NormalVelocity, Value::Number(_)) => true,
                (BcType::TangentialVelocity, Value::Name(n)) => n == "zero" || n == "exact",
                (BcType::TangentialVelocity, Value::Vector(v)) => v.len() == s.dim,
                (BcType::Traction, Value::Vector(v)) => v.len() == s.dim,
                (BcType::Traction, Value::Profile(p)) => {
                    p.pressure.is_some() && p.parabolic.is_none() && p.plug.is_none()
                }
                _ => false,
            };
            if !ok {
                return Err(format!(
                    "{key} = {:?} does not fit type {:?}: velocity takes \"exact\", \"zero\", [{}], {{ parabolic = U, .. }}, {{ plug = U, .. }} or {{ womersley = Q, .. }}; normal_velocity a number; tangential_velocity \"zero\", \"exact\" or a vector; traction [{}] or {{ pressure = p }}",
                    b.value,
                    b.kind,
                    if s.dim == 2 { "vx, vy" } else { "vx, vy, vz" },
                    if s.dim == 2 { "sx, sy" } else { "sx, sy, sz" }
                ));
            }
            if matches!(&b.value, Value::Name(n) if n == "exact") && f.exact.is_none() {
                return Err(format!("{key} = \"exact\" needs fluid.exact"));
            }
            if let Value::Profile(Profile { curve: Some(c), .. }) = &b.value {
                if c.len() < 2 || c.windows(2).any(|w| !(w[1][0] > w[0][0])) {
                    return Err(format!("fluid.boundary[{i}].value.curve: needs two or more [time, value] points with increasing times"));
                }
                if c.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(format!(
                        "fluid.boundary[{i}].value.curve: the points must be finite"
                    ));
                }
            }
            if let Value::Profile(Profile {
                period: Some(t), ..
            }) = &b.value
            {
                if !(*t > 0.0 && t.is_finite()) {
                    return Err(format!(
                        "fluid.boundary[{i}].value.period = {t}: must be positive"
                    ));
                }
            }
            if let Value::Profile(p) = &b.value {
                if p.womersley.is_some() {
                    let key = format!("fluid.boundary[{i}].value");
                    if s.dim != 3 {
                        return Err(format!(
                            "{key}: the Womersley profile is for a circular inlet (scene.dim = 3)"
                        ));
                    }
                    let periodic = (p.curve.is_some() && p.period.is_some_and(|t| t > 0.0))
                        || (p.curve.is_none() && p.omega > 0.0);
                    if !periodic {
                        return Err(format!("{key}: the Womersley profile needs a periodic flow: a curve with period > 0, or omega > 0"));
                    }
                    if p.harmonics.is_some_and(|h| !(1..=64).contains(&h)) {
                        return Err(format!(
                            "{key}.harmonics = {:?}: allowed 1..=64",
                            p.harmonics
                        ));
                    }
                    let newtonian = f.viscosity.is_newtonian();
                    if p.viscosity.is_none() && !newtonian {
                        return Err(format!("{key}.viscosity: the Womersley profile needs a Newtonian viscosity; give it (the blood's eta_inf, say)"));
                    }
                    if p.viscosity.is_some_and(|v| !(v > 0.0 && v.is_finite())) {
                        return Err(format!(
                            "{key}.viscosity = {:?}: must be positive",
                            p.viscosity
                        ));
                    }
                }
            }
            if let Some(comps) = &b.components {
                if b.kind != BcType::Velocity
                    || comps.is_empty()
                    || comps.iter().any(|&c| c >= s.dim)
                {
                    return Err(format!(
                        "fluid.boundary[{i}].components = {comps:?}: allowed only with type \"velocity\", values 0..{}",
                        s.dim - 1
                    ));
                }
            }
            if b.regions.is_empty() {
                return Err(format!("fluid.boundary[{i}].regions is empty"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flow_curve_interpolates_and_repeats() {
        let p: Profile = toml::from_str(
            "plug = 1.0\ncurve = [[0.0, 0.0], [0.2, 1.0], [0.8, 0.5]]\nperiod = 1.0",
        )
        .unwrap();
        assert_eq!(p.amplitude(0.1), 0.5);
        assert!((p.amplitude(0.5) - 0.75).abs() < 1e-15);
        assert_eq!(p.amplitude(0.9), 0.5);
        assert!((p.amplitude(1.1) - 0.5).abs() < 1e-12);
        assert!((p.amplitude(-0.9) - 0.5).abs() < 1e-12);
        let c: Profile = toml::from_str("plug = 1.0\nomega = 2.0").unwrap();
        assert_eq!(c.amplitude(0.3), (0.6f64).cos());
    }
}
