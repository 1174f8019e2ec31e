//! The rigid-valve process: a rigid body immersed in the fluid by the fictitious domain
//! (paper sections 2.4–2.5 and 5.3) — fixed, moving at a prescribed velocity, or hinged
//! with a moment of inertia, a torsional spring, damping and opening and closing stops.
//! It is the alternative "solid" of the coupler's fictitious-domain scheme
//! (`coupling.scheme = "fictitious_domain"`), a separate small program speaking the
//! protocol ([`run`]).
//!
//! **Geometry.** The body's interface Γ_fd is a polyline of segments Γ_j (a leaflet from
//! its hinge, a circle, or the points given). Its motion is rigid: a rotation θ about the
//! centre `c` (the hinge; counterclockwise, from the shape as given) and a translation
//! `d`, `x = c + d + R(θ)(X − c)`, with the velocity `v_s(x) = v_T + ω e_z × (x − c − d)`.
//! The interface of a step is where the body is at its start (θⁿ, dⁿ): the position is
//! explicit, the velocity implicit.
//!
//! **Coupling** (eq. 49 and 52 for a rigid body). The multiplier `λ_j ∈ R²` on `Γ_j`,
//! constant per segment (eq. 65), is the traction the body exerts on the fluid, so the
//! fluid exerts `−λ_j` on the body. Its moment about the hinge is
//!
//! `M = −Σ_j ∫_{Γ_j} ((x − c) × λ_j)·e_z dΓ = −Bᵀλ`,  `B_{(j,a)} = ∫_{Γ_j} (e_z × (x − c))_a dΓ = L_j (e_z × (m_j − c))_a`
//!
//! (`m_j` the segment's midpoint, `L_j` its length: exact, the integrand is linear along
//! the segment), and the body's side of the constraint (eq. 48) is
//! `g_j = ∫_{Γ_j} v_s dΓ = L_j v_T + B_j ω`.
//!
//! **Hinged motion**, backward Euler with `θⁿ⁺¹ = θⁿ + Δt ωⁿ⁺¹` (the fluid's scheme):
//!
//! `R_s(ω, λ) = I (ω − ωⁿ)/Δt + c_d ω + k (θⁿ + Δt ω − θ_rest) + Bᵀλ = 0`,
//!
//! linear in ω with `K_s = I/Δt + c_d + k Δt`: the body's interface compliance is
//! `C_s K_s⁻¹ C_sᵀ = B K_s⁻¹ Bᵀ` (rank one) and its response to a multiplier correction
//! `δλ` is `δω = −K_s⁻¹ Bᵀ δλ`. A fixed or prescribed body has compliance zero.
//!
//! **Stops** `θ_min ≤ θ ≤ θ_max`: a step whose free rotation passes a stop ends on it
//! (`ω = (θ_stop − θⁿ)/Δt`, compliance zero: the stop carries the moment); a valve on a
//! stop stays there while the moment of the fluid and the spring pushes it against the
//! stop, and is released at the first step where it pulls away (section 5.3: the valve is
//! held closed while the pressure force does not open it).

pub mod run;

use fem::Error;
use serde::Deserialize;

/// `[valve] shape`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// a straight leaflet from `hinge`, `length` long, at `angle_deg` from the x axis,
    /// in `segments` equal segments
    Leaflet {
        hinge: [f64; 2],
        length: f64,
        angle_deg: f64,
        segments: usize,
    },
    /// a circle (a closed polyline of `segments` chords, counterclockwise)
    Circle {
        center: [f64; 2],
        radius: f64,
        segments: usize,
    },
    /// the polyline through `points` (segment j from point j to j + 1)
    Polyline { points: Vec<[f64; 2]> },
}

/// `[valve] motion`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// at rest
    #[default]
    Fixed,
    /// `velocity` (translation) and `angular_velocity` (about the centre) given
    Prescribed,
    /// free rotation about the hinge under the fluid's moment
    Hinged,
}

/// The `[valve]` section.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    pub shape: Shape,
    #[serde(default)]
    pub motion: Motion,
    /// the centre of rotation (default: the leaflet's hinge, the circle's centre, the
    /// polyline's first point)
    pub hinge: Option<[f64; 2]>,
    /// hinged: moment of inertia about the hinge per unit depth (> 0)
    pub inertia: Option<f64>,
    /// hinged: torsional spring (moment per radian, ≥ 0)
    pub stiffness: Option<f64>,
    /// hinged: torsional damping (moment per rad/s, ≥ 0)
    pub damping: Option<f64>,
    /// hinged: the spring's rest rotation in degrees (default 0, the shape as given)
    pub rest_angle_deg: Option<f64>,
    /// hinged: the rotation limits in degrees `[closing, opening]` (min < max,
    /// containing 0, the shape as given)
    pub stops_deg: Option<[f64; 2]>,
    /// prescribed: translation velocity
    pub velocity: Option<[f64; 2]>,
    /// prescribed: angular velocity about the centre (rad per unit time)
    pub angular_velocity: Option<f64>,
    /// whether the process gives the coupler its interface compliance `B K_s⁻¹ Bᵀ`
    /// (default true); `false` makes it a black box, as an alternative solid that cannot
    /// give one is: the coupler then solves the multipliers by interface quasi-Newton on
    /// the velocity mismatch (a multi-secant model of the missing compliance)
    pub compliance: Option<bool>,
    #[serde(default)]
    pub output: fem::scene::Output,
}

/// A valve scene: `[scene]` and `[valve]`.
#[derive(Clone, Debug)]
pub struct Scene {
    pub scene: fem::scene::Header,
    pub valve: Section,
    /// what a checkpoint must match
    pub identity: toml::Table,
}

impl Scene {
    /// Read a scene file with `--set` overrides.
    pub fn read(path: &std::path::Path, sets: &[(String, String)]) -> Result<Scene, Error> {
        let table = fem::scene::read_table(path, sets)?;
        Scene::from_table(&table, &path.display().to_string(), "valve")
    }

    /// A scene from its text (`name` for messages).
    pub fn parse(text: &str, name: &str, sets: &[(String, String)]) -> Result<Scene, Error> {
        Scene::parse_section(text, name, sets, "valve")
    }

    /// A scene whose valve is the section `[section]` (a scene of several valves:
    /// `[valve]`, `[valve_out]`, …; the coupler passes each its own).
    pub fn parse_section(
        text: &str,
        name: &str,
        sets: &[(String, String)],
        section: &str,
    ) -> Result<Scene, Error> {
        Scene::from_table(&fem::scene::table(text, name, sets)?, name, section)
    }

    fn from_table(table: &toml::Table, name: &str, section: &str) -> Result<Scene, Error> {
        let s = Scene {
            scene: fem::scene::section(table, "scene", name)?,
            valve: fem::scene::section(table, section, name)?,
            identity: wire::checkpoint::identity(table, &["scene", section]),
        };
        fem::scene::checked(s, name, |s| {
            s.validate().map_err(|e| match section {
                "valve" => e,
                // the keys named as the scene has them
                _ => e.replace("valve.", &format!("{section}.")),
            })
        })
    }

    /// Every key checked; the error names it and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        self.scene.validate()?;
        if self.scene.dim != 2 {
            return Err(format!(
                "scene.dim = {}: the rigid valve is 2D (a polyline interface); allowed 2",
                self.scene.dim
            ));
        }
        let v = &self.valve;
        let positive = |k: &str, x: f64| {
            if x > 0.0 {
                Ok(())
            } else {
                Err(format!("valve.{k} = {x}: must be positive"))
            }
        };
        match &v.shape {
            Shape::Leaflet {
                length, segments, ..
            } => {
                positive("shape.length", *length)?;
                if !(1..=100_000).contains(segments) {
                    return Err(format!(
                        "valve.shape.segments = {segments}: allowed 1..=100000"
                    ));
                }
            }
            Shape::Circle {
                radius, segments, ..
            } => {
                positive("shape.radius", *radius)?;
                if !(3..=100_000).contains(segments) {
                    return Err(format!(
                        "valve.shape.segments = {segments}: allowed 3..=100000 for a circle"
                    ));
                }
            }
            Shape::Polyline { points } => {
                if points.len() < 2 {
                    return Err(format!(
                        "valve.shape.points: {} points; a polyline needs at least 2",
                        points.len()
                    ));
                }
                for (j, w) in points.windows(2).enumerate() {
                    if w[0] == w[1] {
                        return Err(format!(
                            "valve.shape.points: segment {j} from {:?} to {:?} has zero length",
                            w[0], w[1]
                        ));
                    }
                }
            }
        }
        let hinged_keys = [
            ("inertia", v.inertia.is_some()),
            ("stiffness", v.stiffness.is_some()),
            ("damping", v.damping.is_some()),
            ("rest_angle_deg", v.rest_angle_deg.is_some()),
            ("stops_deg", v.stops_deg.is_some()),
        ];
        let prescribed_keys = [
            ("velocity", v.velocity.is_some()),
            ("angular_velocity", v.angular_velocity.is_some()),
        ];
        let misplaced = |keys: &[(&str, bool)], motion: &str| {
            keys.iter().find(|(_, set)| *set).map(|(k, _)| {
                format!(
                    "valve.{k}: only a valve with motion = \"{motion}\" has it (motion = {:?})",
                    v.motion
                )
            })
        };
        if v.motion != Motion::Hinged {
            if let Some(e) = misplaced(&hinged_keys, "hinged") {
                return Err(e);
            }
        }
        if v.motion != Motion::Prescribed {
            if let Some(e) = misplaced(&prescribed_keys, "prescribed") {
                return Err(e);
            }
        }
        if v.motion == Motion::Hinged {
            match v.inertia {
                None => {
                    return Err(
                        "valve.inertia: a hinged valve needs its moment of inertia about the hinge (per unit depth, > 0)".into(),
                    )
                }
                Some(i) => positive("inertia", i)?,
            }
            for (k, x) in [("stiffness", v.stiffness), ("damping", v.damping)] {
                if let Some(x) = x.filter(|x| !(*x >= 0.0)) {
                    return Err(format!("valve.{k} = {x}: must be zero or positive"));
                }
            }
            if let Some([lo, hi]) = v.stops_deg {
                if !(lo < hi) {
                    return Err(format!(
                        "valve.stops_deg = [{lo}, {hi}]: the closing stop first, then the opening stop (min < max)"
                    ));
                }
                if !(lo <= 0.0 && 0.0 <= hi) {
                    return Err(format!(
                        "valve.stops_deg = [{lo}, {hi}]: the shape as given (rotation 0) must lie within the stops"
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The multiplier count of a polyline of `segments` segments in 2D.
pub const DIM: usize = 2;

/// The rigid body: its shape, motion law and state.
#[derive(Clone, Debug)]
pub struct Body {
    pub motion: Motion,
    /// the vertices of the shape as given (rotation 0, no translation)
    reference: Vec<[f64; 2]>,
    center: [f64; 2],
    inertia: f64,
    stiffness: f64,
    damping: f64,
    rest: f64,
    /// rotation limits (rad)
    stops: Option<[f64; 2]>,
    v_t: [f64; 2],
    omega_given: f64,
    /// the committed state: time, rotation, angular velocity, translation
    pub t: f64,
    pub theta: f64,
    pub omega: f64,
    pub offset: [f64; 2],
    /// on a stop at the end of the last step
    pub on_stop: bool,
    /// the multipliers of the last step (the traction on the fluid per segment)
    pub lambda: Vec<f64>,
    /// the fluid's moment about the hinge and force on the body in the last step, on
    /// that step's interface
    pub moment: f64,
    pub force: [f64; 2],
    step: Option<BodyStep>,
}

/// The step begun.
#[derive(Clone, Debug)]
struct BodyStep {
    dt: f64,
    /// the interface of the step (the body at its start)
    vertices: Vec<[f64; 2]>,
    /// `B_{(j,a)}` (length `2 × segments`)
    b: Vec<f64>,
    /// the iterate of the angular velocity
    omega: f64,
    /// held on this stop angle for the rest of the step
    held: Option<f64>,
    /// begun held on the closing stop (the first of `stops_deg`)
    closed: bool,
    lambda: Vec<f64>,
}

/// One iteration of the body: its residual before the update and its scale, and after
/// the update the interface velocity `g` and the compliance `B K_s⁻¹ Bᵀ` (of rank one:
/// `B` and `K_s`; zero for a body that does not rotate freely).
#[derive(Clone, Debug)]
pub struct Iteration {
    pub residual: f64,
    pub scale: f64,
    pub velocity: Vec<f64>,
    /// `B` and `K_s` of a freely rotating body
    rank_one: Option<(Vec<f64>, f64)>,
}

impl Iteration {
    /// The residual is the round-off of its terms.
    pub fn converged(&self) -> bool {
        self.residual <= 1e-10 * self.scale
    }

    /// The compliance `B K_s⁻¹ Bᵀ`, dense (row-major).
    pub fn compliance(&self) -> Vec<f64> {
        let m = self.velocity.len();
        let mut s = vec![0.0; m * m];
        if let Some((b, ks)) = &self.rank_one {
            for r in 0..m {
                for c in 0..m {
                    s[r * m + c] = b[r] * b[c] / ks;
                }
            }
        }
        s
    }

    /// The compliance applied to `d`: `B (Bᵀ d) / K_s`.
    pub fn apply_compliance(&self, d: &[f64]) -> Result<Vec<f64>, Error> {
        let m = self.velocity.len();
        if d.len() != m {
            return Err(Error::new(format!(
                "valve: a compliance request of {} values for {m} multiplier unknowns",
                d.len()
            )));
        }
        Ok(match &self.rank_one {
            Some((b, ks)) => {
                let bd: f64 = b.iter().zip(d).map(|(b, d)| b * d).sum();
                b.iter().map(|b| b * bd / ks).collect()
            }
            None => vec![0.0; m],
        })
    }
}

impl Body {
    pub fn new(s: &Section) -> Body {
        let reference: Vec<[f64; 2]> = match &s.shape {
            Shape::Leaflet {
                hinge,
                length,
                angle_deg,
                segments,
            } => {
                let (sin, cos) = angle_deg.to_radians().sin_cos();
                (0..=*segments)
                    .map(|k| {
                        let r = length * k as f64 / *segments as f64;
                        [hinge[0] + r * cos, hinge[1] + r * sin]
                    })
                    .collect()
            }
            Shape::Circle {
                center,
                radius,
                segments,
            } => (0..=*segments)
                .map(|k| {
                    // closed: the last vertex is the first, to the bit
                    let a = 2.0 * std::f64::consts::PI * (k % segments) as f64 / *segments as f64;
                    [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
                })
                .collect(),
            Shape::Polyline { points } => points.clone(),
        };
        let center = s.hinge.unwrap_or(match &s.shape {
            Shape::Leaflet { hinge, .. } => *hinge,
            Shape::Circle { center, .. } => *center,
            Shape::Polyline { points } => points[0],
        });
        let segments = reference.len() - 1;
        Body {
            motion: s.motion,
            reference,
            center,
            inertia: s.inertia.unwrap_or(0.0),
            stiffness: s.stiffness.unwrap_or(0.0),
            damping: s.damping.unwrap_or(0.0),
            rest: s.rest_angle_deg.unwrap_or(0.0).to_radians(),
            stops: s.stops_deg.map(|[a, b]| [a.to_radians(), b.to_radians()]),
            v_t: s.velocity.unwrap_or([0.0; 2]),
            omega_given: s.angular_velocity.unwrap_or(0.0),
            t: 0.0,
            theta: 0.0,
            omega: 0.0,
            offset: [0.0; 2],
            on_stop: false,
            lambda: vec![0.0; DIM * segments],
            moment: 0.0,
            force: [0.0; 2],
            step: None,
        }
    }

    pub fn segments(&self) -> usize {
        self.reference.len() - 1
    }

    /// Multiplier unknowns: 2 per segment (`2 j + a`).
    pub fn len(&self) -> usize {
        DIM * self.segments()
    }

    pub fn is_empty(&self) -> bool {
        self.segments() == 0
    }

    /// The vertices with rotation `theta` and translation `offset`.
    pub fn vertices_at(&self, theta: f64, offset: [f64; 2]) -> Vec<[f64; 2]> {
        let (s, c) = theta.sin_cos();
        let o = self.center;
        self.reference
            .iter()
            .map(|x| {
                let r = [x[0] - o[0], x[1] - o[1]];
                [
                    o[0] + offset[0] + c * r[0] - s * r[1],
                    o[1] + offset[1] + s * r[0] + c * r[1],
                ]
            })
            .collect()
    }

    /// The committed vertices.
    pub fn vertices(&self) -> Vec<[f64; 2]> {
        self.vertices_at(self.theta, self.offset)
    }

    /// The interface of the step begun (or the committed vertices).
    pub fn step_vertices(&self) -> Vec<[f64; 2]> {
        self.step
            .as_ref()
            .map_or_else(|| self.vertices(), |s| s.vertices.clone())
    }

    /// `B` of the polyline `vertices` about the centre moved by `offset`.
    fn b_of(&self, vertices: &[[f64; 2]], offset: [f64; 2]) -> Vec<f64> {
        let c = [self.center[0] + offset[0], self.center[1] + offset[1]];
        vertices
            .windows(2)
            .flat_map(|w| {
                let l = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
                let m = [0.5 * (w[0][0] + w[1][0]), 0.5 * (w[0][1] + w[1][1])];
                [-l * (m[1] - c[1]), l * (m[0] - c[0])]
            })
            .collect()
    }

    /// Segment lengths of `vertices`.
    fn lengths(vertices: &[[f64; 2]]) -> Vec<f64> {
        vertices
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .collect()
    }

    /// The moment about the hinge of the fluid on the body, `−Bᵀλ`, at the committed
    /// position.
    pub fn moment(&self, lambda: &[f64]) -> f64 {
        let b = self.b_of(&self.vertices(), self.offset);
        -dot(&b, lambda)
    }

    /// The force of the fluid on the body, `−Σ_j L_j λ_j`, at the committed position.
    pub fn force(&self, lambda: &[f64]) -> [f64; 2] {
        let l = Body::lengths(&self.vertices());
        let mut f = [0.0; 2];
        for (j, lj) in l.iter().enumerate() {
            f[0] -= lj * lambda[DIM * j];
            f[1] -= lj * lambda[DIM * j + 1];
        }
        f
    }

    /// `K_s = I/Δt + c_d + k Δt`.
    fn stiffness_of(&self, dt: f64) -> f64 {
        self.inertia / dt + self.damping + self.stiffness * dt
    }

    /// Begin a step of length `dt`: the interface where the body is, and for a valve on
    /// a stop whether it stays there (the moment of the last step's multipliers and of
    /// the spring pushes it against the stop).
    pub fn begin_step(&mut self, dt: f64) {
        let vertices = self.vertices();
        let b = self.b_of(&vertices, self.offset);
        let mut held = None;
        if let (Motion::Hinged, Some([lo, hi]), true) = (self.motion, self.stops, self.on_stop) {
            let moment = self.moment - self.stiffness * (self.theta - self.rest);
            let near = |a: f64| (self.theta - a).abs() <= 1e-12 * (1.0 + a.abs());
            if near(hi) && moment >= 0.0 {
                held = Some(hi);
            } else if near(lo) && moment <= 0.0 {
                held = Some(lo);
            }
        }
        let omega = match self.motion {
            Motion::Fixed => 0.0,
            Motion::Prescribed => self.omega_given,
            Motion::Hinged => held.map_or(self.omega, |a| (a - self.theta) / dt),
        };
        self.step = Some(BodyStep {
            dt,
            vertices,
            b,
            omega,
            held,
            closed: held.is_some() && held == self.stops.map(|s| s[0]),
            lambda: self.lambda.clone(),
        });
    }

    /// Whether the step begun began with the valve held on its closing stop (section
    /// 5.3: closed while the pressure force does not open it).
    pub fn closed(&self) -> bool {
        self.step.as_ref().is_some_and(|s| s.closed)
    }

    /// One Newton iteration of the step begun: with `correction` (the multiplier
    /// correction of the last iteration) the response `δω = −K_s⁻¹ Bᵀ δλ` first; then the
    /// residual at the multipliers `lambda`, the update, the interface velocity and
    /// compliance.
    pub fn iterate(
        &mut self,
        lambda: &[f64],
        correction: Option<&[f64]>,
    ) -> Result<Iteration, Error> {
        let m = self.len();
        for (what, v) in [("multipliers", Some(lambda)), ("correction", correction)] {
            let Some(v) = v else { continue };
            if v.len() != m {
                return Err(Error::new(format!(
                    "valve: {} {what} for {} segments ({m} expected: {DIM} per segment)",
                    v.len(),
                    self.segments()
                )));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::new(format!(
                    "valve: {what}: value {} at {k} (segment {})",
                    v[k],
                    k / DIM
                )));
            }
        }
        let ks = self.step.as_ref().map(|s| self.stiffness_of(s.dt));
        let (theta_n, omega_n, rest) = (self.theta, self.omega, self.rest);
        let (inertia, damping, stiffness, stops) =
            (self.inertia, self.damping, self.stiffness, self.stops);
        let (motion, v_t) = (self.motion, self.v_t);
        let Some(s) = self.step.as_mut() else {
            return Err(Error::new("valve: no step begun (begin_step first)"));
        };
        let ks = ks.expect("step begun");
        let free = motion == Motion::Hinged && s.held.is_none();
        if let (Some(dl), true) = (correction, free) {
            s.omega -= dot(&s.b, dl) / ks;
        }
        s.lambda = lambda.to_vec();
        let (mut residual, mut scale) = (0.0, 0.0);
        if free {
            let bl = dot(&s.b, lambda);
            let terms = [
                inertia * (s.omega - omega_n) / s.dt,
                damping * s.omega,
                stiffness * (theta_n + s.dt * s.omega - rest),
                bl,
            ];
            let r: f64 = terms.iter().sum();
            residual = r.abs();
            scale = terms.iter().map(|t| t.abs()).sum();
            s.omega -= r / ks;
            if let Some([lo, hi]) = stops {
                let theta = theta_n + s.dt * s.omega;
                if theta > hi || theta < lo {
                    let a = if theta > hi { hi } else { lo };
                    s.held = Some(a);
                    s.omega = (a - theta_n) / s.dt;
                }
            }
        }
        let free = motion == Motion::Hinged && s.held.is_none();
        let lengths = Body::lengths(&s.vertices);
        let velocity: Vec<f64> = (0..self.reference.len() - 1)
            .flat_map(|j| {
                let (l, b) = (lengths[j], &s.b[DIM * j..DIM * j + DIM]);
                [l * v_t[0] + b[0] * s.omega, l * v_t[1] + b[1] * s.omega]
            })
            .collect();
        Ok(Iteration {
            residual,
            scale,
            velocity,
            rank_one: free.then(|| (s.b.clone(), ks)),
        })
    }

    /// The hinge law's linearization in the step begun at the angular velocity `omega`
    /// and the multipliers `lambda`: `(R_s, K_s, B)` — the rows of a monolithic
    /// assembly of fluid, body and constraint (the fictitious-domain tests). A free
    /// hinged body only.
    pub fn linearization(&self, omega: f64, lambda: &[f64]) -> Result<(f64, f64, Vec<f64>), Error> {
        let s = self
            .step
            .as_ref()
            .filter(|s| self.motion == Motion::Hinged && s.held.is_none())
            .ok_or_else(|| {
                Error::new("valve: linearization of a free hinged valve in a step begun")
            })?;
        let r = self.inertia * (omega - self.omega) / s.dt
            + self.damping * omega
            + self.stiffness * (self.theta + s.dt * omega - self.rest)
            + dot(&s.b, lambda);
        Ok((r, self.stiffness_of(s.dt), s.b.clone()))
    }

    /// Set the step's iterate (angular velocity) and multipliers: a monolithic solve's.
    pub fn set_iterate(&mut self, omega: f64, lambda: &[f64]) {
        if let Some(s) = self.step.as_mut() {
            s.omega = omega;
            s.lambda = lambda.to_vec();
        }
    }

    /// Accept the step: the rotation and translation advanced with the iterate.
    pub fn commit(&mut self) -> Result<(), Error> {
        let Some(s) = self.step.take() else {
            return Err(Error::new("valve: commit without a step begun"));
        };
        self.t += s.dt;
        self.omega = s.omega;
        self.theta = match s.held {
            // on the stop to the bit
            Some(a) => a,
            None => self.theta + s.dt * s.omega,
        };
        if self.motion == Motion::Prescribed {
            self.offset[0] += s.dt * self.v_t[0];
            self.offset[1] += s.dt * self.v_t[1];
        }
        self.on_stop = s.held.is_some();
        self.moment = -dot(&s.b, &s.lambda);
        let lengths = Body::lengths(&s.vertices);
        self.force = [0, 1].map(|a| {
            -lengths
                .iter()
                .enumerate()
                .map(|(j, l)| l * s.lambda[DIM * j + a])
                .sum::<f64>()
        });
        self.lambda = s.lambda;
        Ok(())
    }

    /// Back to the start of the step begun.
    pub fn rollback(&mut self) {
        if let Some(dt) = self.step.as_ref().map(|s| s.dt) {
            self.begin_step(dt);
        }
    }

    /// The step's length, where a step is begun.
    pub fn step_dt(&self) -> Option<f64> {
        self.step.as_ref().map(|s| s.dt)
    }

    /// The rigid velocity at the point `x` (the committed state).
    pub fn velocity_at(&self, x: [f64; 2]) -> [f64; 2] {
        let c = [
            self.center[0] + self.offset[0],
            self.center[1] + self.offset[1],
        ];
        let (vt, w) = match self.motion {
            Motion::Prescribed => (self.v_t, self.omega),
            _ => ([0.0; 2], self.omega),
        };
        [vt[0] - w * (x[1] - c[1]), vt[1] + w * (x[0] - c[0])]
    }

    /// The torsional law's coefficients `(I, c_d, k, θ_rest)`.
    pub fn law(&self) -> (f64, f64, f64, f64) {
        (self.inertia, self.damping, self.stiffness, self.rest)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hinged(extra: &str) -> Scene {
        let text = format!(
            "[scene]\nname = \"v\"\ndim = 2\nt_end = 1.0\nsteps = 10\n[valve]\nshape = {{ type = \"leaflet\", hinge = [0.0, 0.0], length = 1.0, angle_deg = 90.0, segments = 4 }}\nmotion = \"hinged\"\ninertia = 2.0\n{extra}"
        );
        Scene::parse(&text, "v.toml", &[]).unwrap()
    }

    /// `B` against a finite difference of the interface velocity's integral: `g(ω)` is
    /// `B ω`, and the moment of a uniform traction on a straight leaflet is its force
    /// times the lever arm L/2.
    #[test]
    fn the_coupling_operator_is_the_moment_arm() {
        let s = hinged("");
        let mut b = Body::new(&s.valve);
        b.begin_step(0.1);
        // a uniform traction (1, 0) on the fluid: the body feels (−1, 0) per length on a
        // vertical leaflet of length 1 hinged at its foot: moment +1/2 about the hinge
        let lambda: Vec<f64> = (0..b.segments()).flat_map(|_| [1.0, 0.0]).collect();
        assert!((b.moment(&lambda) - 0.5).abs() < 1e-15);
        assert_eq!(b.force(&lambda), [-1.0, 0.0]);
        let it = b.iterate(&vec![0.0; b.len()], None).unwrap();
        assert!(it.converged());
        // ω stays 0 without load; the compliance is rank one, B Bᵀ/K_s, K_s = I/dt
        let ks = 2.0 / 0.1;
        let bv = b.step.as_ref().unwrap().b.clone();
        for r in 0..b.len() {
            for c in 0..b.len() {
                assert!((it.compliance()[r * b.len() + c] - bv[r] * bv[c] / ks).abs() < 1e-15);
            }
        }
    }

    /// A torque from the multipliers: one iteration solves the linear law exactly (the
    /// next residual is round-off), and the response to a correction is −K⁻¹Bᵀδλ.
    #[test]
    fn one_iteration_solves_the_hinge_law_and_the_correction_is_its_response() {
        let s = hinged("stiffness = 3.0\ndamping = 0.5\n");
        let mut b = Body::new(&s.valve);
        b.begin_step(0.1);
        let lambda: Vec<f64> = (0..b.segments()).flat_map(|_| [2.0, 0.0]).collect();
        let first = b.iterate(&lambda, None).unwrap();
        assert!(first.residual > 0.1 && !first.converged());
        let dl: Vec<f64> = (0..b.segments())
            .flat_map(|j| [0.1 * j as f64, 0.3])
            .collect();
        let next: Vec<f64> = lambda.iter().zip(&dl).map(|(a, d)| a + d).collect();
        let second = b.iterate(&next, Some(&dl)).unwrap();
        assert!(second.converged(), "{second:?}");
        // ω solves I ω/dt + c ω + k dt ω + Bᵀλ = 0 (from rest)
        let st = b.step.as_ref().unwrap();
        let ks = 2.0 / 0.1 + 0.5 + 3.0 * 0.1;
        let exact = -dot(&st.b, &next) / ks;
        assert!((st.omega - exact).abs() < 1e-14 * exact.abs());
    }

    /// A valve pushed past its opening stop ends the step on it, to the bit, and stays
    /// there while the moment pushes it on; released when it pulls away.
    #[test]
    fn a_stop_holds_the_valve_while_the_moment_pushes_against_it() {
        let s = hinged("stops_deg = [-10.0, 30.0]\n");
        let mut b = Body::new(&s.valve);
        // a traction (−500, 0) on the fluid: the fluid pushes the leaflet to +x, a
        // clockwise moment (negative) — the closing stop
        let push: Vec<f64> = (0..b.segments()).flat_map(|_| [-500.0, 0.0]).collect();
        b.begin_step(0.1);
        b.iterate(&push, None).unwrap();
        b.commit().unwrap();
        assert_eq!(b.theta, (-10.0f64).to_radians());
        assert!(b.on_stop);
        b.begin_step(0.1);
        let it = b.iterate(&push, None).unwrap();
        assert!(it.compliance().iter().all(|c| *c == 0.0));
        b.commit().unwrap();
        assert_eq!(b.theta, (-10.0f64).to_radians());
        // the other way: held through the step whose multipliers first pull (the
        // decision is the step's start's), released at the next
        let pull: Vec<f64> = push.iter().map(|x| -x * 0.01).collect();
        b.begin_step(0.1);
        b.iterate(&pull, None).unwrap();
        b.commit().unwrap();
        assert_eq!(b.theta, (-10.0f64).to_radians());
        b.begin_step(0.1);
        b.iterate(&pull, None).unwrap();
        b.commit().unwrap();
        assert!(b.theta > (-10.0f64).to_radians() && !b.on_stop);
    }

    #[test]
    fn bad_valves_are_refused_naming_the_key() {
        let bad = |extra: &str, expected: &str| {
            let text = format!(
                "[scene]\nname = \"v\"\ndim = 2\nt_end = 1.0\nsteps = 10\n[valve]\nshape = {{ type = \"leaflet\", hinge = [0.0, 0.0], length = 1.0, angle_deg = 90.0, segments = 4 }}\n{extra}"
            );
            let e = Scene::parse(&text, "v.toml", &[]).unwrap_err().0;
            assert!(e.contains(expected), "{e}");
        };
        bad(
            "motion = \"hinged\"\ninertia = 1.0\nstops_deg = [20.0, -5.0]\n",
            "valve.stops_deg = [20, -5]: the closing stop first",
        );
        bad(
            "motion = \"hinged\"\ninertia = 1.0\nstops_deg = [5.0, 20.0]\n",
            "must lie within the stops",
        );
        bad(
            "motion = \"hinged\"\n",
            "valve.inertia: a hinged valve needs",
        );
        bad(
            "inertia = 1.0\n",
            "valve.inertia: only a valve with motion = \"hinged\"",
        );
        bad(
            "motion = \"hinged\"\ninertia = 1.0\nvelocity = [1.0, 0.0]\n",
            "valve.velocity: only a valve with motion = \"prescribed\"",
        );
        bad(
            "motion = \"hinged\"\ninertia = -1.0\n",
            "valve.inertia = -1: must be positive",
        );
        bad("motion = \"spinning\"\n", "unknown variant `spinning`");
        let poly = "[scene]\nname = \"v\"\ndim = 2\n[valve]\nshape = { type = \"polyline\", points = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]] }\n";
        let e = Scene::parse(poly, "v.toml", &[]).unwrap_err().0;
        assert!(
            e.contains("segment 1 from [1.0, 0.0] to [1.0, 0.0] has zero length"),
            "{e}"
        );
        let dim3 = "[scene]\nname = \"v\"\ndim = 3\n[valve]\nshape = { type = \"circle\", center = [0.0, 0.0], radius = 1.0, segments = 8 }\n";
        let e = Scene::parse(dim3, "v.toml", &[]).unwrap_err().0;
        assert!(e.contains("scene.dim = 3: the rigid valve is 2D"), "{e}");
    }
}
