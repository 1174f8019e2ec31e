//! Solid scenes: the `[scene]` header and the `[solid]` section of a TOML scene file
//! (other sections belong to other processes and are ignored here).
//!
//! ```toml
//! [scene]
//! name = "tube"
//! dim = 3                # 2: plane strain (quad, tri meshes)
//! t_end = 1.0            # the load curve runs over [0, t_end]
//! steps = 10             # load levels (quasi-static: one Newton solve each), or time steps
//!
//! [solid]
//! load_curve = "linear"  # "quadratic", "half_sine", or { points = [[t, a], ...] }
//! reference = "tube"     # checks against: "uniaxial", "bending", "tube", "oscillator"
//! material = { law = "neo_hookean", g = 1.0 }
//! mesh = { generator = "tube", shape = "hex", cells = [4, 4, 1], inner_radius = 1.0 }
//! [[solid.layer]]        # cell regions: material, fibres; the tube's wall layers
//! region = "wall"
//! thickness = 1.0
//! [[solid.boundary]]     # prescribed displacement (scaled by the load curve)
//! regions = ["ysym"]     # boundary regions of the mesh, or ["all"]
//! components = [1]       # leave out: all three
//! value = 0.0            # one number for the listed components, or a vector
//! [[solid.load]]
//! regions = ["inner"]
//! type = "pressure"      # follower; "normal_stress" (= −pressure), "traction" (dead,
//! value = 0.4            # per reference area, a vector), "bending" (dead, σ₁ (1 − 2y/h) e_x)
//! ```
//!
//! Inertia: `density = 1.0` (per unit reference volume; per layer `density`) and
//! `dynamics = { rho_infinity = 1.0, start = "rest" }` (generalized-α, [`crate::dynamics`];
//! `start = "equilibrium"`: released at rest from the static state under the loads of
//! t = 0, the loads changing at t = 0⁺ to those of the first step). Without `dynamics`
//! the solid is quasi-static. `initial_velocity = [vx, vy, vz]`: a uniform velocity of
//! the free components at the start.
//!
//! Verification: `exact = { shear_motion = { gamma = 0.3, omega = 6.28 } }` — a motion
//! known in closed form ([`Exact`]): boundaries with `value = "exact"` hold it, its body
//! force drives it, it scales the run instead of a load curve, and `errors.motion_rel`
//! measures the integrator. `reference = "oscillator"`: a free vibration started with
//! `initial_velocity`, its damping per step against the scheme's formula.
//!
//! `--set key=value` overrides any key by its full path (`solid.mesh.cells=[8, 8, 1]`).

use crate::material::Material;
use crate::reference::{Tube, WallLayer};
use fem::scene::Header;
use fem::{CellShape, Error, Mesh};
use serde::Deserialize;
use std::path::{Path, PathBuf};

pub use mesher::spec::MeshSpec;

fn unit() -> f64 {
    1.0
}

/// A cell region: its material, fibres and (tube) wall thickness.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerSpec {
    pub region: String,
    /// tube: radial thickness (stress-free, where `residual_stress` is given)
    pub thickness: Option<f64>,
    /// default: solid.material
    pub material: Option<Material>,
    /// two fibre families at ±angle to the circumference (tube meshes, axis z)
    pub fibre_angle_deg: Option<f64>,
    /// fibre directions (unit vectors, any mesh)
    pub fibres: Option<Vec<[f64; 3]>>,
    /// mass density per unit reference volume (dynamics; default: solid.density)
    pub density: Option<f64>,
}

/// `dynamics = { rho_infinity, start }`: inertia, integrated by the generalized-α
/// method ([`crate::dynamics`]); absent, the solid is quasi-static.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dynamics {
    /// spectral radius at infinite frequency, 0 ≤ ρ∞ ≤ 1 (1: the Newmark average
    /// acceleration scheme, no numerical damping; smaller: more damping of the
    /// high frequencies)
    #[serde(default = "unit")]
    pub rho_infinity: f64,
    /// "rest" (default): from the mesh (or residually stressed) state at rest, the loads
    /// of t = 0 acting at once (consistent initial acceleration); "equilibrium": from
    /// the static equilibrium under the loads of t = 0, at rest, the loads changing at
    /// t = 0⁺ to those of the first time step (a release)
    #[serde(default)]
    pub start: Start,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    #[default]
    Rest,
    Equilibrium,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Boundary {
    pub regions: Vec<String>,
    /// components 0, 1, 2 (default all)
    pub components: Option<Vec<usize>>,
    pub value: BcValue,
    /// only the nodes of the regions inside this box (a line or a point of a face:
    /// `within = { min = [0, 0.5, 0.5], max = [0, 0.5, 0.5] }`)
    pub within: Option<Within>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Within {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum BcValue {
    Number(f64),
    Vector([f64; 3]),
    /// "exact": the displacement of `solid.exact` at the node (boundaries only)
    Named(String),
}

/// `exact = { shear_motion = { gamma, omega } }`: a motion known in closed form
/// (verification). Boundaries with `value = "exact"` hold it, the body force `ρ₀ ü`
/// drives it, the run starts from its state at t = 0, and `errors.motion_rel` is the
/// largest nodal error over the steps.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Exact {
    /// homogeneous finite simple shear oscillating in time, `u = γ sin(ωt) X₂ e₁`: the
    /// deformation gradient is uniform, so the element spaces hold it and the only error
    /// is the time integrator's; u = 0, v = ωγ X₂ e₁ at t = 0
    ShearMotion { gamma: f64, omega: f64 },
}

impl Exact {
    /// The time function that scales the motion and its body force: sin(ωt).
    pub fn factor(&self, t: f64) -> f64 {
        match *self {
            Exact::ShearMotion { omega, .. } => (omega * t).sin(),
        }
    }

    /// The displacement at reference position `x` for the factor `s` (= sin ωt).
    pub fn displacement(&self, x: [f64; 3], s: f64) -> [f64; 3] {
        match *self {
            Exact::ShearMotion { gamma, .. } => [s * gamma * x[1], 0.0, 0.0],
        }
    }

    /// The velocity at x at t = 0.
    pub fn initial_velocity(&self, x: [f64; 3]) -> [f64; 3] {
        match *self {
            Exact::ShearMotion { gamma, omega } => [omega * gamma * x[1], 0.0, 0.0],
        }
    }

    /// The body force `ρ₀ ü` at x for the factor 1 (it scales with sin ωt).
    pub fn body_force(&self, rho: f64, x: [f64; 3]) -> [f64; 3] {
        match *self {
            Exact::ShearMotion { gamma, omega } => [-rho * omega * omega * gamma * x[1], 0.0, 0.0],
        }
    }

    /// The motion's amplitude (errors are relative to it).
    pub fn amplitude(&self) -> f64 {
        match *self {
            Exact::ShearMotion { gamma, .. } => gamma,
        }
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LoadType {
    /// follower pressure on the current surface, traction −P n
    Pressure,
    /// normal Cauchy stress on the current surface, traction σ n (= pressure −σ)
    NormalStress,
    /// dead traction per unit reference area (a vector)
    Traction,
    /// dead normal traction σ₁ (1 − 2 (y − y_min)/h) e_x on the face (h: the mesh height)
    Bending,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Load {
    pub regions: Vec<String>,
    #[serde(rename = "type")]
    pub kind: LoadType,
    pub value: BcValue,
}

/// Load factor against time.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum LoadCurve {
    Named(String),
    Points { points: Vec<[f64; 2]> },
}

impl Default for LoadCurve {
    fn default() -> Self {
        LoadCurve::Named("linear".into())
    }
}

impl LoadCurve {
    /// The load factor at time `t` of `[0, t_end]`.
    pub fn factor(&self, t: f64, t_end: f64) -> f64 {
        let s = t / t_end;
        match self {
            LoadCurve::Named(n) => match n.as_str() {
                "linear" => s,
                "quadratic" => s * s,
                _ => (std::f64::consts::PI * s).sin(), // half_sine, validated
            },
            LoadCurve::Points { points } => {
                let k = points.partition_point(|p| p[0] <= t);
                if k == 0 {
                    points[0][1]
                } else if k == points.len() {
                    points[k - 1][1]
                } else {
                    let (a, b) = (points[k - 1], points[k]);
                    a[1] + (b[1] - a[1]) * (t - a[0]) / (b[0] - a[0])
                }
            }
        }
    }

    fn validate(&self) -> Result<(), String> {
        match self {
            LoadCurve::Named(n) => match n.as_str() {
                "linear" | "quadratic" | "half_sine" => Ok(()),
                _ => Err(format!(
                    "solid.load_curve = \"{n}\": allowed \"linear\", \"quadratic\", \"half_sine\" or {{ points = [[t, a], ...] }}"
                )),
            },
            LoadCurve::Points { points } => {
                if points.is_empty() {
                    return Err("solid.load_curve.points: at least one [t, a] point".into());
                }
                for (k, w) in points.windows(2).enumerate() {
                    if !(w[1][0] > w[0][0]) {
                        return Err(format!(
                            "solid.load_curve.points[{}]: times must increase ({} after {})",
                            k + 1,
                            w[1][0],
                            w[0][0]
                        ));
                    }
                }
                if points.iter().flatten().any(|v| !v.is_finite()) {
                    return Err("solid.load_curve.points: values must be finite".into());
                }
                Ok(())
            }
        }
    }
}

/// Residual stress from an opened ring and an axial pre-stretch (tube meshes only).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualStress {
    /// opening angle of the stress-free sector in degrees
    #[serde(default)]
    pub opening_angle_deg: f64,
    /// axial stretch from the stress-free state (the axial displacement is suppressed
    /// relative to the mesh)
    #[serde(default = "unit")]
    pub axial_stretch: f64,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    Uniaxial,
    Bending,
    Tube,
    /// a free linear vibration in one mode (a dynamic run started with a velocity):
    /// its frequency from the Rayleigh quotient `ω² = 2W(u)/(uᵀMu)`, the energy's decay
    /// per step against the spectral radius of the scheme's amplification matrix at `ωΔt`
    Oscillator,
}

/// The solid's Newton settings: the shared `newton` table ([`fem::scene::Newton`]) with
/// the solid's defaults (it takes `rtol`, `max_iterations`, `min_increment`,
/// `reuse_factorization`, `reuse_ratio`).
#[derive(Clone, Debug, Deserialize)]
#[serde(try_from = "fem::scene::Newton")]
pub struct Newton {
    /// relative residual reduction
    pub rtol: f64,
    pub max_iterations: usize,
    /// smallest load increment of a cutback (in load factor)
    pub min_increment: f64,
    /// modified Newton: keep the factorization across iterations, steps and coupling
    /// iterations while the residual contracts by at least `reuse_ratio` per iteration
    /// (default false: full Newton, quadratic; a coupled run's sub-iterations repeat a
    /// step with nearly the same Jacobian, where reuse saves most of the solid's time)
    pub reuse_factorization: bool,
    pub reuse_ratio: f64,
}

impl Default for Newton {
    fn default() -> Self {
        Newton {
            rtol: 1e-10,
            max_iterations: 25,
            min_increment: 1e-4,
            reuse_factorization: false,
            reuse_ratio: 0.1,
        }
    }
}

impl TryFrom<fem::scene::Newton> for Newton {
    type Error = String;

    fn try_from(n: fem::scene::Newton) -> Result<Newton, String> {
        n.uses(
            "solid",
            &[
                "rtol",
                "max_iterations",
                "min_increment",
                "reuse_factorization",
                "reuse_ratio",
            ],
        )?;
        let d = Newton::default();
        let reuse_ratio = n.reuse_ratio.unwrap_or(d.reuse_ratio);
        if !(reuse_ratio > 0.0 && reuse_ratio < 1.0) {
            return Err(format!(
                "solid.newton.reuse_ratio = {reuse_ratio}: allowed 0 < reuse_ratio < 1"
            ));
        }
        Ok(Newton {
            rtol: n.rtol.unwrap_or(d.rtol),
            max_iterations: n.max_iterations.unwrap_or(d.max_iterations),
            min_increment: n.min_increment.unwrap_or(d.min_increment),
            reuse_factorization: n.reuse_factorization.unwrap_or(d.reuse_factorization),
            reuse_ratio,
        })
    }
}

pub use fem::scene::Output;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidSection {
    pub mesh: MeshSpec,
    /// the material of cells without a layer entry
    pub material: Material,
    #[serde(default)]
    pub layer: Vec<LayerSpec>,
    #[serde(default)]
    pub boundary: Vec<Boundary>,
    #[serde(default)]
    pub load: Vec<Load>,
    /// body force per unit reference volume (scaled by the load curve)
    #[serde(default)]
    pub body_force: [f64; 3],
    /// default "linear"; with `exact`, the exact motion's own (not to be given)
    pub load_curve: Option<LoadCurve>,
    pub residual_stress: Option<ResidualStress>,
    pub reference: Option<Reference>,
    #[serde(default)]
    pub newton: Newton,
    #[serde(default)]
    pub output: Output,
    /// mass density per unit reference volume of cells without a layer entry (dynamics)
    pub density: Option<f64>,
    /// inertia and its integrator; absent: quasi-static
    pub dynamics: Option<Dynamics>,
    /// a uniform initial velocity of the free components (dynamics; the held ones move
    /// with their prescribed values)
    pub initial_velocity: Option<[f64; 3]>,
    /// a motion known in closed form (dynamics)
    pub exact: Option<Exact>,
    /// `{ region = "..." }`: the cavity the region closes with walls that do not move
    /// keeps its volume, by a uniform pressure on the region that Newton solves for
    /// (an enclosed incompressible fluid; `solid::solver::VolumeConstraint`)
    pub volume_constraint: Option<VolumeConstraintSpec>,
    /// `[[solid.seat]]`: the nodes of `regions` may move along `direction` but not back
    /// past where they start (a valve seat, by a penalty of `stiffness` per node;
    /// `solid::seat`)
    #[serde(default)]
    pub seat: Vec<SeatSpec>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeatSpec {
    pub regions: Vec<String>,
    /// the opening direction: the nodes lift off the seat along it
    pub direction: [f64; 3],
    /// the penalty: force per unit sinking, per node (a node pressed by F sinks F/k)
    pub stiffness: f64,
    /// whether the leaflet is closed only with these nodes on the seat (default true;
    /// false for a stop that only bounds the motion, e.g. the wall a leaflet's tip
    /// must not pass)
    pub closes: Option<bool>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VolumeConstraintSpec {
    pub region: String,
}

impl SolidSection {
    /// The load factor at time t: the load curve's, or the exact motion's.
    pub fn load_factor(&self, t: f64, t_end: f64) -> f64 {
        match (&self.exact, &self.load_curve) {
            (Some(e), _) => e.factor(t),
            (None, Some(c)) => c.factor(t, t_end),
            (None, None) => LoadCurve::default().factor(t, t_end),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub scene: Header,
    pub solid: SolidSection,
    /// directory of the scene file (mesh files are relative to it)
    pub base: PathBuf,
    /// what a checkpoint of this scene must match (`wire::checkpoint::identity`)
    pub identity: toml::Table,
}

impl Scene {
    /// Parse scene text, apply `--set` overrides, validate.
    pub fn parse(text: &str, name: &str, sets: &[(String, String)]) -> Result<Scene, Error> {
        let table = fem::scene::table(text, name, sets)?;
        Scene::from_table(&table, name)
    }

    pub fn read(path: &Path, sets: &[(String, String)]) -> Result<Scene, Error> {
        let table = fem::scene::read_table(path, sets)?;
        Scene::from_table(&table, &path.display().to_string())
    }

    fn from_table(table: &toml::Table, name: &str) -> Result<Scene, Error> {
        let s = Scene {
            scene: fem::scene::section(table, "scene", name)?,
            solid: fem::scene::section(table, "solid", name)?,
            base: fem::scene::base_dir(table, name),
            identity: wire::checkpoint::identity(table, &["scene", "solid"]),
        };
        fem::scene::checked(s, name, Scene::validate)
    }

    pub fn shape(&self) -> Option<CellShape> {
        self.solid.mesh.shape.as_deref().and_then(CellShape::parse)
    }

    /// Semantic checks; the message names the key, the value and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        let (h, s) = (&self.scene, &self.solid);
        h.validate()?;
        if !(h.dim == 2 || h.dim == 3) {
            return Err(format!(
                "scene.dim = {}: allowed 2 (plane strain) or 3",
                h.dim
            ));
        }
        if h.dim == 2 && s.body_force[2] != 0.0 {
            return Err(format!(
                "solid.body_force = {:?}: in plane strain (scene.dim = 2) the third component must be 0",
                s.body_force
            ));
        }
        if !(h.t_end > 0.0) {
            return Err(format!("scene.t_end = {}: must be positive", h.t_end));
        }
        if h.steps == 0 {
            return Err("scene.steps = 0: at least 1".into());
        }
        s.material.validate("solid.material")?;
        if let Some(c) = &s.load_curve {
            c.validate()?;
        }
        let m = &s.mesh;
        let generator = m.generator.as_deref();
        m.validate("solid.mesh", self.scene.dim)?;
        if m.file.is_none()
            && generator == Some("tube")
            && (s.layer.is_empty() || s.layer.iter().any(|l| l.thickness.is_none()))
        {
            return Err("solid.layer: the tube generator needs at least one [[solid.layer]] with a thickness (its wall layers, inner first)".into());
        }
        self.validate_layers()?;
        self.validate_dynamics()?;
        self.validate_motion()?;
        self.validate_conditions()?;
        self.validate_reference()?;
        for (k, seat) in s.seat.iter().enumerate() {
            if seat.regions.is_empty() {
                return Err(format!("solid.seat[{k}].regions: at least one region"));
            }
            crate::seat::Seat::check(seat.direction, seat.stiffness)
                .map_err(|e| format!("solid.seat[{k}].{e}"))?;
            if h.dim == 2 && seat.direction[2] != 0.0 {
                return Err(format!(
                    "solid.seat[{k}].direction = {:?}: in plane strain (scene.dim = 2) a vector with third component 0",
                    seat.direction
                ));
            }
        }
        if !(s.newton.rtol > 0.0 && s.newton.rtol < 1.0) {
            return Err(format!(
                "solid.newton.rtol = {}: allowed 0 < rtol < 1",
                s.newton.rtol
            ));
        }
        if s.newton.max_iterations == 0 {
            return Err("solid.newton.max_iterations = 0: at least 1".into());
        }
        if !(s.newton.min_increment > 0.0) {
            return Err(format!(
                "solid.newton.min_increment = {}: must be positive",
                s.newton.min_increment
            ));
        }
        Ok(())
    }

    /// The layers: materials and fibres.
    fn validate_layers(&self) -> Result<(), String> {
        let s = &self.solid;
        let generator = s.mesh.generator.as_deref();
        for (k, l) in s.layer.iter().enumerate() {
            if let Some(mat) = &l.material {
                mat.validate(&format!("solid.layer[{k}].material"))?;
            }
            if l.fibre_angle_deg.is_some() && l.fibres.is_some() {
                return Err(format!(
                    "solid.layer[{k}]: give fibre_angle_deg or fibres, not both"
                ));
            }
            if l.fibre_angle_deg.is_some() && generator != Some("tube") {
                return Err(format!(
                    "solid.layer[{k}].fibre_angle_deg: needs the tube generator (give fibres = [[x, y, z], ...] otherwise)"
                ));
            }
            if let Some(f) = &l.fibres {
                for (i, a) in f.iter().enumerate() {
                    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                    if !((n - 1.0).abs() < 1e-6) {
                        return Err(format!(
                            "solid.layer[{k}].fibres[{i}] = {a:?}: must be a unit vector (length {n})"
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Inertia: ρ∞ and a positive density for every cell.
    fn validate_dynamics(&self) -> Result<(), String> {
        let s = &self.solid;
        let positive = |key: &str, v: f64| match v > 0.0 && v.is_finite() {
            true => Ok(()),
            false => Err(format!("{key} = {v}: must be positive")),
        };
        if let Some(r) = s.density {
            positive("solid.density", r)?;
        }
        for (k, l) in s.layer.iter().enumerate() {
            if let Some(r) = l.density {
                positive(&format!("solid.layer[{k}].density"), r)?;
            }
        }
        let Some(d) = &s.dynamics else {
            return Ok(());
        };
        if !(0.0..=1.0).contains(&d.rho_infinity) {
            return Err(format!(
                "solid.dynamics.rho_infinity = {}: allowed 0 <= rho_infinity <= 1",
                d.rho_infinity
            ));
        }
        if s.density.is_none()
            && (s.layer.is_empty() || s.layer.iter().any(|l| l.density.is_none()))
        {
            return Err("solid.density: a dynamic solid needs a density (solid.density, or one per [[solid.layer]])".into());
        }
        Ok(())
    }

    /// The exact motion, the initial velocity and the oscillator reference: a dynamic
    /// run, and nothing that would spoil them.
    fn validate_motion(&self) -> Result<(), String> {
        let s = &self.solid;
        let dynamic = s.dynamics.is_some();
        if let Some(v) = &s.initial_velocity {
            if !dynamic {
                return Err("solid.initial_velocity: needs solid.dynamics (a quasi-static solid has no velocity)".into());
            }
            if v.iter().any(|x| !x.is_finite()) || (self.scene.dim == 2 && v[2] != 0.0) {
                return Err(format!(
                    "solid.initial_velocity = {v:?}: finite values, the third 0 in plane strain (scene.dim = 2)"
                ));
            }
        }
        if s.reference == Some(Reference::Oscillator)
            && !(dynamic && s.initial_velocity.is_some() && s.load.is_empty())
        {
            return Err("solid.reference = \"oscillator\": needs solid.dynamics, solid.initial_velocity and no solid.load (a free vibration)".into());
        }
        let Some(e) = &s.exact else {
            return Ok(());
        };
        let Exact::ShearMotion { gamma, omega } = *e;
        if !(gamma.is_finite() && omega.is_finite() && omega > 0.0) {
            return Err(format!(
                "solid.exact.shear_motion = {{ gamma = {gamma}, omega = {omega} }}: finite, omega > 0"
            ));
        }
        let dynamics = s.dynamics.as_ref().ok_or(
            "solid.exact: needs solid.dynamics (the exact motion is a motion in time)".to_string(),
        )?;
        if dynamics.start != Start::Rest {
            return Err("solid.exact: needs solid.dynamics.start = \"rest\" (the run starts from the exact motion's state at t = 0)".into());
        }
        if s.load_curve.is_some() {
            return Err("solid.load_curve: not with solid.exact (the exact motion's sin(omega t) scales its boundary values and body force)".into());
        }
        if !s.load.is_empty() || s.body_force != [0.0; 3] || s.initial_velocity.is_some() {
            return Err("solid.exact: no solid.load, body_force or initial_velocity with it (the exact motion brings its own)".into());
        }
        if s.density.is_none() || s.layer.iter().any(|l| l.density.is_some()) {
            return Err("solid.exact: needs one solid.density (no [[solid.layer]] density)".into());
        }
        Ok(())
    }

    /// The density of each material entry: `[0]` the cells without a layer entry, then
    /// the layers (dynamics only).
    pub fn densities(&self) -> Vec<f64> {
        let s = &self.solid;
        let base = s.density.unwrap_or(0.0);
        std::iter::once(base)
            .chain(s.layer.iter().map(|l| l.density.unwrap_or(base)))
            .collect()
    }

    /// Essential conditions and loads.
    fn validate_conditions(&self) -> Result<(), String> {
        let s = &self.solid;
        for (k, b) in s.boundary.iter().enumerate() {
            if b.regions.is_empty() {
                return Err(format!("solid.boundary[{k}].regions: at least one region"));
            }
            if let BcValue::Named(n) = &b.value {
                if !(n == "exact" && s.exact.is_some()) {
                    return Err(format!(
                        "solid.boundary[{k}].value = \"{n}\": allowed a number, a vector [x, y, z], or \"exact\" with solid.exact"
                    ));
                }
            }
            if let Some(w) = &b.within {
                if (0..3).any(|i| !(w.max[i] >= w.min[i])) {
                    return Err(format!(
                        "solid.boundary[{k}].within: min {:?} must not exceed max {:?}",
                        w.min, w.max
                    ));
                }
            }
            if let Some(c) = &b.components {
                let dim = self.scene.dim;
                if c.is_empty() || c.iter().any(|&i| i >= dim) {
                    let allowed = if dim == 2 { "0, 1" } else { "0, 1, 2" };
                    return Err(format!(
                        "solid.boundary[{k}].components = {c:?}: allowed {allowed} for scene.dim = {dim}"
                    ));
                }
            }
        }
        for (k, l) in s.load.iter().enumerate() {
            if l.regions.is_empty() {
                return Err(format!("solid.load[{k}].regions: at least one region"));
            }
            let vector = matches!(l.value, BcValue::Vector(_));
            if vector != (l.kind == LoadType::Traction) || matches!(l.value, BcValue::Named(_)) {
                return Err(format!(
                    "solid.load[{k}].value: a traction takes a vector [x, y, z], pressure, normal_stress and bending a number"
                ));
            }
            if let (2, BcValue::Vector(t)) = (self.scene.dim, &l.value) {
                if t[2] != 0.0 {
                    return Err(format!(
                        "solid.load[{k}].value = {t:?}: in plane strain (scene.dim = 2) the third component must be 0"
                    ));
                }
            }
        }
        Ok(())
    }

    /// Residual stress and the reference check: what they need.
    fn validate_reference(&self) -> Result<(), String> {
        let s = &self.solid;
        let generator = s.mesh.generator.as_deref();
        if let Some(r) = &s.residual_stress {
            if generator != Some("tube") {
                return Err("solid.residual_stress: needs the tube generator (the stress-free state is an opened ring)".into());
            }
            self.tube()
                .expect("tube")
                .validate()
                .map_err(|e| format!("solid.residual_stress: {e}"))?;
            if !(r.axial_stretch > 0.0) {
                return Err(format!(
                    "solid.residual_stress.axial_stretch = {}: must be positive",
                    r.axial_stretch
                ));
            }
        }
        match s.reference {
            Some(Reference::Uniaxial) if generator != Some("box") => {
                return Err("solid.reference = \"uniaxial\": needs the box generator".into())
            }
            Some(Reference::Bending) if generator != Some("beam") => {
                return Err("solid.reference = \"bending\": needs the beam generator".into())
            }
            Some(Reference::Tube) => {
                let t = self
                    .tube()
                    .ok_or("solid.reference = \"tube\": needs the tube generator".to_string())?;
                t.validate()
                    .map_err(|e| format!("solid.reference = \"tube\": {e}"))?;
            }
            _ => {}
        }
        if s.reference == Some(Reference::Uniaxial)
            && !matches!(s.material, Material::NeoHookean { .. })
        {
            return Err(
                "solid.reference = \"uniaxial\": needs solid.material.law = \"neo_hookean\"".into(),
            );
        }
        if s.reference == Some(Reference::Bending)
            && matches!(s.material, Material::FibreReinforced { .. })
        {
            return Err(
                "solid.reference = \"bending\": needs an isotropic law (neo_hookean, compressible_neo_hookean, st_venant_kirchhoff)".into(),
            );
        }
        Ok(())
    }

    /// The material of a layer entry.
    pub fn layer_material(&self, l: &LayerSpec) -> Material {
        l.material
            .clone()
            .unwrap_or_else(|| self.solid.material.clone())
    }

    /// The wall of a tube scene in its stress-free state (None: not a tube).
    pub fn tube(&self) -> Option<Tube> {
        let s = &self.solid;
        if s.mesh.generator.as_deref() != Some("tube") {
            return None;
        }
        let r = s.residual_stress.clone().unwrap_or(ResidualStress {
            opening_angle_deg: 0.0,
            axial_stretch: 1.0,
        });
        Some(Tube {
            inner_radius: s.mesh.inner_radius,
            layers: s
                .layer
                .iter()
                .map(|l| WallLayer {
                    name: l.region.clone(),
                    thickness: l.thickness.unwrap_or(0.0),
                    material: self.layer_material(l),
                    fibre_angle_deg: l.fibre_angle_deg,
                })
                .collect(),
            opening_angle_deg: r.opening_angle_deg,
            axial_stretch: r.axial_stretch,
        })
    }

    /// Build the scene's mesh. A tube with residual stress is meshed in its load-free
    /// (closed, pre-stretched, equilibrated) state; the returned inner radius is that of
    /// the mesh.
    pub fn build_mesh(&self) -> Result<Mesh, Error> {
        let wall = match self.tube() {
            Some(tube) if self.solid.mesh.generator.as_deref() == Some("tube") => {
                let ri = tube.inner_radius(0.0)?;
                let radii = tube.radii(ri);
                let layers: Vec<mesher::Layer> = tube
                    .layers
                    .iter()
                    .enumerate()
                    .map(|(k, l)| mesher::Layer {
                        name: l.name.clone(),
                        thickness: radii[k + 1] - radii[k],
                    })
                    .collect();
                Some((ri, layers))
            }
            _ => None,
        };
        self.solid
            .mesh
            .build("solid.mesh", &self.base, 3, "wall", wall)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TUBE: &str = r#"
[scene]
name = "t"
dim = 3
t_end = 1.0
steps = 2
[solid]
material = { law = "neo_hookean", g = 1.0 }
mesh = { generator = "tube", shape = "hex", cells = [2, 2, 1] }
reference = "tube"
[[solid.layer]]
region = "wall"
thickness = 1.0
"#;

    #[test]
    fn scene_errors_name_the_key_and_what_is_allowed() {
        assert!(Scene::parse(TUBE, "t.toml", &[]).is_ok());
        fsi_tests::assert_scene_errors("solid", |sets| Scene::parse(TUBE, "t.toml", sets));
        let e = Scene::parse(TUBE, "t.toml", &[("scene.dim".into(), "4".into())]).unwrap_err();
        assert!(e.0.starts_with("t.toml"), "{e}");
    }

    #[test]
    fn load_curves() {
        let p = LoadCurve::Points {
            points: vec![[0.0, 0.0], [0.5, 1.0], [1.0, 0.0]],
        };
        assert_eq!(p.factor(0.25, 1.0), 0.5);
        assert_eq!(p.factor(2.0, 1.0), 0.0);
        assert_eq!(
            LoadCurve::Named("quadratic".into()).factor(0.5, 2.0),
            0.0625
        );
        assert!((LoadCurve::Named("half_sine".into()).factor(0.5, 1.0) - 1.0).abs() < 1e-15);
    }
}
