//! Run a solid scene: build the mesh, materials, fibres, residual stress, constraints and
//! loads, step the load curve, check against the scene's reference, write the results.
//!
//! Output directory: `summary.json` (wall time, DOFs, steps, Newton iterations,
//! cutbacks, max |J − 1|, time in assembly / factorization / solves, `errors.*` against
//! the reference), `history.csv` (one row per load level), `profile.csv` (tube scenes:
//! stresses at every integration point at the peak load against the reference) and
//! `solid-NNNNN.vtu` + `solid.pvd` (displacement, Cauchy stress, J) for ParaView.

use crate::dynamics::GeneralizedAlpha;
use crate::material::M3;
use crate::reference::{
    beam_deflection, bending_modulus, plane_strain_uniaxial_szz, uniaxial_stress, uniaxial_stretch,
    Tube,
};
use crate::scene::{BcValue, Exact, LoadType, Reference, Scene, Start};
use crate::solver::{Frame, FrameFn, PointStress, Problem, SolidSolver, TractionFn};
use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::{BoundaryFacet, DofMap, Error, Mesh};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;
use wire::serve::Lifecycle;

/// Largest errors against the scene's reference, over the load levels.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Errors {
    /// uniaxial: max |σ_xx − G(λ² − 1/λ)| / |G(λ² − 1/λ)| (and |σ_yy|, |σ_zz| relative to
    /// it) at the integration points; tube: max |σ_rr − σ_rr,ref| / P at the integration
    /// points at the peak load
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stress_rel: Option<f64>,
    /// uniaxial, stress controlled: |λ − λ_ref(σ)| / λ_ref
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stretch_rel: Option<f64>,
    /// bending: |v_h − v| / |v| (eq. 70) at the last level, v_h the deflection of the
    /// neutral axis (the centre of the loaded end)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deflection_rel: Option<f64>,
    /// bending: (v_h − v) / v, signed
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deflection_signed: Option<f64>,
    /// dynamic bending runs: the first period fitted to the tip deflection of the free
    /// motion ([`crate::reference::fitted_period`])
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// and its relative difference to Euler–Bernoulli, (T − T_EB) / T_EB
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period_rel: Option<f64>,
    /// exact motion: max over the steps and nodes of |u − u_exact| / amplitude
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion_rel: Option<f64>,
    /// oscillator: ωΔt, ω from the Rayleigh quotient `2W(u)/(uᵀMu)` at the step of the
    /// largest displacement
    #[serde(skip_serializing_if = "Option::is_none")]
    pub omega_dt: Option<f64>,
    /// oscillator: the amplitude's decay per step, `√(E_{k+1}/E_k)` fitted (least
    /// squares of ln E against k) over the steps
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decay_per_step: Option<f64>,
    /// oscillator: the spectral radius of the scheme's amplification matrix at ωΔt
    /// ([`crate::dynamics::GeneralizedAlpha::spectral_radius`])
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decay_per_step_ref: Option<f64>,
    /// tube: max |r_i − r_i,ref| / r_i,ref
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius_rel: Option<f64>,
    /// tube: max |r_o − r_o,ref| / r_o,ref
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outer_radius_rel: Option<f64>,
    /// tube: max |mean σ_zz − ref| / max(|ref|, P)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axial_stress_rel: Option<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub scene: String,
    pub shape: String,
    pub cells: usize,
    pub dofs: usize,
    /// load levels (time steps), the initial equilibrium included
    pub steps: usize,
    /// Newton solves (cutback increments included)
    pub increments: usize,
    pub newton_iterations: usize,
    pub cutbacks: usize,
    /// max |J − 1| over the integration points of incompressible laws and the levels
    pub max_volume_change: f64,
    /// largest displacement magnitude at the mesh nodes over the levels
    pub max_displacement: f64,
    pub wall_s: f64,
    pub assembly_s: f64,
    pub factor_s: f64,
    pub solve_s: f64,
    /// numerical factorizations (fewer than Newton iterations with
    /// `newton.reuse_factorization`)
    pub factorizations: usize,
    /// "ldlt" (symmetric Jacobian: supernodal LDLᵀ) or "lu"
    pub linear_solver: String,
    /// mesh size: the largest cell diameter (distance between two vertices), reference
    /// configuration
    pub h: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub errors: Option<Errors>,
    /// what a user should look at (poorly resolved incompressibility, ...)
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// a dynamic run's energies
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<DynamicsSummary>,
    /// `solid.volume_constraint`: the cavity's pressure at the end, its range over the
    /// committed steps and the largest |volume change| of a committed step
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cavity: Option<CavitySummary>,
}

#[derive(Clone, Debug, Serialize)]
pub struct CavitySummary {
    pub region: String,
    pub pressure: f64,
    pub pressure_min: f64,
    pub pressure_max: f64,
    /// the largest |ΔV| of a committed step, in volume units
    pub max_abs_volume_change: f64,
}

/// The energies of a dynamic run: kinetic `½ vᵀ M v` and strain `∫ W dΩ₀`.
#[derive(Clone, Debug, Serialize)]
pub struct DynamicsSummary {
    pub rho_infinity: f64,
    /// at the last step
    pub kinetic_energy: f64,
    pub strain_energy: f64,
    /// max over the steps of |E − E₀| / max(E₀, E), `E` the total (kinetic + strain),
    /// `E₀` at the start: conserved (round-off and the scheme's error) in a free vibration with
    /// ρ∞ = 1, decaying with ρ∞ < 1; loads doing work change it
    pub max_energy_change: f64,
}

/// max |J − 1| above which the run warns: the weak incompressibility is poorly resolved
/// (too coarse a mesh for the deformation, or a non-homogeneous equilibrium branch).
pub const VOLUME_WARNING: f64 = 0.05;

/// Resolve the facets of a list of regions (`"all"`: the whole boundary,
/// [`fem::mesh::ALL`]), naming the key on failure.
fn facets(mesh: &Mesh, regions: &[String], key: &str) -> Result<Vec<BoundaryFacet>, Error> {
    let mut out = Vec::new();
    for r in regions {
        out.extend(mesh.facets_of(r).map_err(|e| e.context(key))?);
    }
    Ok(out)
}

/// Cell region of each layer entry.
fn layer_tags(scene: &Scene, mesh: &Mesh) -> Result<Vec<u32>, Error> {
    scene
        .solid
        .layer
        .iter()
        .enumerate()
        .map(|(k, l)| {
            mesh.cell_tag(&l.region)
                .map_err(|e| e.context(format!("solid.layer[{k}].region = \"{}\"", l.region)))
        })
        .collect()
}

/// What the reference needs to know about the tube's geometry and load.
struct TubeCheck {
    tube: Tube,
    inner: Vec<usize>,
    outer: Vec<usize>,
    pressure: f64,
}

/// The mean deformed radius over the geometry nodes among `nodes` (a face-bubble node of
/// P2+ tetrahedra carries a bubble amplitude, not a position, and is left out, as in the
/// VTU's radii).
fn mean_radius(dm: &DofMap, u: &[f64], nodes: &[usize]) -> f64 {
    let geometric: Vec<usize> = nodes
        .iter()
        .copied()
        .filter(|&n| n < dm.num_mesh_nodes)
        .collect();
    geometric
        .iter()
        .map(|&n| {
            let (x, d) = (dm.vnode_coords[n], dm.dim);
            (x[0] + u[n * d]).hypot(x[1] + u[n * d + 1])
        })
        .sum::<f64>()
        / geometric.len() as f64
}

/// The rotation of Cartesian components onto (r, θ, z) at x: (σ_rr, σ_θθ, σ_zz).
fn polar_components(x: [f64; 3], s: &M3) -> [f64; 3] {
    let r = x[0].hypot(x[1]);
    let (c, sn) = (x[0] / r, x[1] / r);
    let er = [c, sn, 0.0];
    let et = [-sn, c, 0.0];
    let q = |a: [f64; 3], b: [f64; 3]| -> f64 {
        (0..3)
            .map(|i| (0..3).map(|j| a[i] * s[i][j] * b[j]).sum::<f64>())
            .sum()
    };
    [q(er, er), q(et, et), s[2][2]]
}

/// The problem a scene describes: mesh, layers and their materials, fibres and residual
/// stress, essential conditions, loads.
pub fn problem(scene: &Scene) -> Result<Problem, Error> {
    let s = &scene.solid;
    let mesh = scene.build_mesh()?;
    mesh.validate().map_err(|e| e.context("solid.mesh"))?;
    let tags = layer_tags(scene, &mesh)?;
    let region_materials: Vec<_> = tags
        .iter()
        .zip(&s.layer)
        .map(|(&t, l)| (t, scene.layer_material(l)))
        .collect();
    let has_frame = s.residual_stress.is_some()
        || s.layer
            .iter()
            .any(|l| l.fibre_angle_deg.is_some() || l.fibres.is_some());
    let frame = if has_frame {
        Some(frame(scene, &mesh, tags)?)
    } else {
        None
    };
    let constraints = constraints(scene, &mesh)?;
    let (pressures, tractions) = loads(scene, &mesh)?;
    Ok(Problem {
        region_materials,
        frame,
        pressures,
        tractions,
        body_force: s.body_force,
        body_force_field: s.exact.map(|e| {
            let rho = s.density.unwrap_or(0.0);
            Box::new(move |x: [f64; 3]| e.body_force(rho, x)) as Box<_>
        }),
        density: scene.densities(),
        dynamics: s
            .dynamics
            .as_ref()
            .map(|d| GeneralizedAlpha::new(d.rho_infinity)),
        max_iterations: s.newton.max_iterations,
        rtol: s.newton.rtol,
        reuse_ratio: s.newton.reuse_factorization.then_some(s.newton.reuse_ratio),
        min_increment: s.newton.min_increment,
        threads: scene.scene.threads(),
        volume: match &s.volume_constraint {
            Some(v) => Some(crate::solver::VolumeConstraint {
                facets: mesh
                    .facets_of(&v.region)
                    .map_err(|e| e.context("solid.volume_constraint.region"))?,
                region: v.region.clone(),
            }),
            None => None,
        },
        seats: (s.seat.iter().enumerate())
            .map(|(k, seat)| {
                let closes = seat.closes.unwrap_or(true);
                crate::seat::Seat::new(&mesh, &seat.regions, seat.direction, seat.stiffness, closes)
                    .map_err(|e| e.context(format!("solid.seat[{k}].regions")))
            })
            .collect::<Result<_, _>>()?,
        ..Problem::new(mesh, s.material.clone(), constraints)
    })
}

/// Fibres and the initial deformation at a point: the tube's (residual stress, fibre
/// angles), or the layer's own fibre directions.
fn frame(scene: &Scene, mesh: &Mesh, tags: Vec<u32>) -> Result<Box<FrameFn>, Error> {
    let tube = scene.tube();
    let tube_ri = match &tube {
        Some(t) => Some(t.inner_radius(0.0)?),
        None => None,
    };
    let cell_tags = mesh.cell_tags.clone();
    let fibres: Vec<Option<Vec<[f64; 3]>>> =
        scene.solid.layer.iter().map(|l| l.fibres.clone()).collect();
    let residual = scene.solid.residual_stress.is_some();
    Ok(Box::new(move |cell: usize, x: [f64; 3]| -> Frame {
        let Some(k) = tags.iter().position(|&t| t == cell_tags[cell]) else {
            return Frame::default();
        };
        let mut fr = match (&tube, tube_ri) {
            (Some(t), Some(ri)) => t.frame(ri, k, x),
            _ => Frame::default(),
        };
        if !residual {
            fr.f0 = None;
        }
        if let Some(f) = &fibres[k] {
            fr.fibres = f.clone();
        }
        fr
    }))
}

/// The essential conditions: node lists once, values scaled by the load factor (None:
/// the exact motion's displacement).
fn constraints(
    scene: &Scene,
    mesh: &Mesh,
) -> Result<impl Fn(&DofMap, f64) -> Constraints + 'static, Error> {
    // per boundary entry: its nodes, components and value (None: the exact motion's)
    type Held = (Vec<usize>, Vec<usize>, Option<[f64; 3]>);
    let mut fixed: Vec<Held> = Vec::new();
    let exact = scene.solid.exact;
    let dm0 = DofMap::new(mesh);
    let dim = mesh.dim();
    for (k, b) in scene.solid.boundary.iter().enumerate() {
        let f = facets(mesh, &b.regions, &format!("solid.boundary[{k}].regions"))?;
        let comps = b.components.clone().unwrap_or((0..dim).collect());
        let value = match b.value {
            BcValue::Number(v) => Some([v; 3]),
            BcValue::Vector(v) => Some(v),
            BcValue::Named(_) => None, // "exact", validated
        };
        let mut nodes = facet_vnodes(&dm0, &f);
        if let Some(w) = &b.within {
            let (lo, hi) = mesh.bounding_box();
            let tol = 1e-9 * (0..3).map(|i| hi[i] - lo[i]).fold(0.0, f64::max);
            nodes.retain(|&n| {
                let x = dm0.vnode_coords[n];
                (0..3).all(|i| x[i] >= w.min[i] - tol && x[i] <= w.max[i] + tol)
            });
            if nodes.is_empty() {
                return Err(Error::new(format!(
                    "solid.boundary[{k}].within: no node of regions {:?} lies in [{:?}, {:?}]",
                    b.regions, w.min, w.max
                )));
            }
        }
        fixed.push((nodes, comps, value));
    }
    Ok(move |dm: &DofMap, factor: f64| {
        let mut c = Constraints::new(dim);
        for (nodes, comps, value) in &fixed {
            for &n in nodes {
                let v = match (value, &exact) {
                    (Some(v), _) => v.map(|x| factor * x),
                    (None, Some(e)) => e.displacement(dm.vnode_coords[n], factor),
                    (None, None) => unreachable!("validated: \"exact\" needs solid.exact"),
                };
                for &i in comps {
                    c.component(n, i, v[i]);
                }
            }
        }
        c
    })
}

/// Follower pressures and dead tractions (full-load values).
type Loads = (
    Vec<(Vec<BoundaryFacet>, f64)>,
    Vec<(Vec<BoundaryFacet>, Box<TractionFn>)>,
);

fn loads(scene: &Scene, mesh: &Mesh) -> Result<Loads, Error> {
    let (lo, hi) = mesh.bounding_box();
    let mut pressures = Vec::new();
    let mut tractions: Vec<(Vec<BoundaryFacet>, Box<TractionFn>)> = Vec::new();
    for (k, l) in scene.solid.load.iter().enumerate() {
        let f = facets(mesh, &l.regions, &format!("solid.load[{k}].regions"))?;
        match (l.kind, &l.value) {
            (LoadType::Pressure, BcValue::Number(p)) => pressures.push((f, *p)),
            (LoadType::NormalStress, BcValue::Number(sig)) => pressures.push((f, -*sig)),
            (LoadType::Traction, BcValue::Vector(t)) => {
                let t = *t;
                tractions.push((f, Box::new(move |_| t)));
            }
            (LoadType::Bending, BcValue::Number(s1)) => {
                let (s1, y0, h) = (*s1, lo[1], hi[1] - lo[1]);
                tractions.push((
                    f,
                    Box::new(move |x: [f64; 3]| [s1 * (1.0 - 2.0 * (x[1] - y0) / h), 0.0, 0.0]),
                ));
            }
            _ => unreachable!("validated"),
        }
    }
    Ok((pressures, tractions))
}

/// The checks of each level against the scene's reference, and the history they write.
struct Checks {
    reference: Option<Reference>,
    errors: Errors,
    history: String,
    /// shear modulus (uniaxial reference)
    g: f64,
    /// 2: plane strain
    dim: usize,
    /// a dynamic run: the history has the energies
    energy_columns: bool,
    /// a dynamic bending run: the density, and the tip deflection against time
    density: f64,
    motion: Vec<(f64, f64)>,
    /// the exact motion
    exact: Option<Exact>,
    /// oscillator: the time step, the scheme, and per step (E, W, uᵀMu)
    oscillator: Option<(f64, crate::dynamics::GeneralizedAlpha)>,
    oscillation: Vec<[f64; 3]>,
    lo: [f64; 3],
    hi: [f64; 3],
    /// nodes of the loaded end (uniaxial) or its centre (bending)
    far: Vec<usize>,
    /// stress control: the applied normal stress
    applied_normal_stress: Option<f64>,
    /// bending: σ₁ and Young's modulus
    bending: (f64, f64),
    tube: Option<TubeCheck>,
    /// the level of the largest load: where the stress profile is compared
    peak: usize,
    profile: String,
    /// tube: (t, P, r_i, r_i ref, r_o, r_o ref, mean σ_zz, ref) per level; σ_rr at the
    /// peak, and its reference
    tube_history: Vec<[f64; 8]>,
    tube_radial: Vec<(f64, f64)>,
    tube_radial_ref: Vec<(f64, f64)>,
}

impl Checks {
    fn new(scene: &Scene, mesh: &Mesh, levels: &[f64]) -> Result<Checks, Error> {
        let s = &scene.solid;
        let dm0 = DofMap::new(mesh);
        let (lo, hi) = mesh.bounding_box();
        let load = |kind: LoadType| {
            s.load
                .iter()
                .find_map(|l| match (l.kind == kind, &l.value) {
                    (true, BcValue::Number(v)) => Some(*v),
                    _ => None,
                })
        };
        let tube_pressure: f64 = s
            .load
            .iter()
            .filter(|l| l.kind == LoadType::Pressure && l.regions.iter().any(|r| r == "inner"))
            .map(|l| match l.value {
                BcValue::Number(p) => p,
                _ => 0.0,
            })
            .sum();
        let tube = match (s.reference, scene.tube()) {
            (Some(Reference::Tube), Some(t)) => Some(TubeCheck {
                tube: t,
                inner: facet_vnodes(&dm0, &facets(mesh, &["inner".into()], "tube reference")?),
                outer: facet_vnodes(&dm0, &facets(mesh, &["outer".into()], "tube reference")?),
                pressure: tube_pressure,
            }),
            _ => None,
        };
        let far = end_nodes(s.reference, &dm0, lo, hi);
        if matches!(s.reference, Some(Reference::Bending)) && far.is_empty() {
            return Err(Error::new(
                "solid.reference = \"bending\": no node at the centre of the loaded end (the neutral axis)",
            ));
        }
        let mut history = String::from(
            "step,time,load_factor,max_volume_change,newton_iterations,factorizations,wall_s",
        );
        if s.dynamics.is_some() {
            history.push_str(",kinetic_energy,strain_energy");
        }
        history.push_str(match s.reference {
            Some(Reference::Uniaxial) => ",stretch,sigma_xx_min,sigma_xx_max,sigma_xx_ref",
            Some(Reference::Bending) => ",deflection,deflection_ref",
            Some(Reference::Tube) => ",pressure,inner_radius,inner_radius_ref,outer_radius,outer_radius_ref,mean_sigma_zz,mean_sigma_zz_ref",
            Some(Reference::Oscillator) | None => "",
        });
        if s.exact.is_some() {
            history.push_str(",motion_error");
        }
        history.push('\n');
        let peak = (0..levels.len()).fold(0, |k, i| {
            if levels[i].abs() > levels[k].abs() {
                i
            } else {
                k
            }
        });
        Ok(Checks {
            reference: s.reference,
            errors: Errors::default(),
            history,
            g: match s.material {
                crate::material::Material::NeoHookean { g } => g,
                _ => 0.0,
            },
            dim: mesh.dim(),
            energy_columns: s.dynamics.is_some(),
            density: s.density.unwrap_or(0.0),
            motion: Vec::new(),
            exact: s.exact,
            oscillator: match (s.reference, &s.dynamics) {
                (Some(Reference::Oscillator), Some(d)) => Some((
                    scene.scene.t_end / scene.scene.steps as f64,
                    crate::dynamics::GeneralizedAlpha::new(d.rho_infinity),
                )),
                _ => None,
            },
            oscillation: Vec::new(),
            lo,
            hi,
            far,
            applied_normal_stress: load(LoadType::NormalStress),
            bending: (
                load(LoadType::Bending).unwrap_or(0.0),
                bending_modulus(&s.material, mesh.dim()),
            ),
            tube,
            peak,
            profile: String::new(),
            tube_history: Vec::new(),
            tube_radial: Vec::new(),
            tube_radial_ref: Vec::new(),
        })
    }

    /// Check level `index` (time `t`, load factor `s`, max |J − 1| `vc`) and add its row
    /// to the history (with a dynamic run's kinetic and strain energies).
    #[allow(clippy::too_many_arguments)]
    fn level(
        &mut self,
        index: usize,
        t: f64,
        s: f64,
        vc: f64,
        dm: &DofMap,
        u: &[f64],
        stresses: &[PointStress],
        energies: Option<(f64, f64)>,
        (iterations, factorizations, wall_s): (usize, usize, f64),
    ) -> Result<(), Error> {
        write!(
            self.history,
            "{index},{t},{s},{vc:e},{iterations},{factorizations},{wall_s:e}"
        )
        .ok();
        match energies {
            Some((k, w)) => write!(self.history, ",{k:e},{w:e}").ok(),
            // the static start of a dynamic run
            None if self.energy_columns => write!(self.history, ",,").ok(),
            None => None,
        };
        match self.reference {
            Some(Reference::Uniaxial) => self.uniaxial(s, u, stresses),
            Some(Reference::Bending) => {
                let v = self.bend(s, u);
                if energies.is_some() {
                    self.motion.push((t, v));
                }
            }
            Some(Reference::Tube) => self.tube(index, t, s, dm, u, stresses)?,
            Some(Reference::Oscillator) | None => {}
        }
        if let Some(e) = self.exact {
            self.exact_motion(e, s, dm, u);
        }
        self.history.push('\n');
        Ok(())
    }

    fn uniaxial(&mut self, s: f64, u: &[f64], stresses: &[PointStress]) {
        let (lo, hi, far) = (self.lo, self.hi, &self.far);
        let len = hi[0] - lo[0];
        let d = self.dim;
        let disp = far.iter().map(|&n| u[n * d]).sum::<f64>() / far.len() as f64;
        let lam = 1.0 + disp / len;
        let exact = uniaxial_stress(self.g, lam, d);
        // the out-of-plane stress: free in 3D, the reaction that holds λ₃ = 1 in 2D
        let szz = match d {
            2 => plane_strain_uniaxial_szz(self.g, lam),
            _ => 0.0,
        };
        let scale = exact.abs().max(1e-300);
        let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut worst: f64 = 0.0;
        for p in stresses {
            smin = smin.min(p.sigma[0][0]);
            smax = smax.max(p.sigma[0][0]);
            worst = worst
                .max((p.sigma[0][0] - exact).abs() / scale)
                .max(p.sigma[1][1].abs() / scale)
                .max((p.sigma[2][2] - szz).abs() / scale);
        }
        let e = &mut self.errors;
        if lam != 1.0 {
            e.stress_rel = Some(e.stress_rel.unwrap_or(0.0).max(worst));
        }
        if let Some(sig) = self.applied_normal_stress {
            let lref = uniaxial_stretch(self.g, sig * s, d);
            let err = (lam - lref).abs() / lref;
            e.stretch_rel = Some(e.stretch_rel.unwrap_or(0.0).max(err));
        }
        write!(self.history, ",{lam},{smin:e},{smax:e},{exact:e}").ok();
    }

    /// The tip deflection, checked against beam theory where a bending load acts.
    fn bend(&mut self, s: f64, u: &[f64]) -> f64 {
        let far = &self.far;
        let d = self.dim;
        let v = far.iter().map(|&n| u[n * d + 1]).sum::<f64>() / far.len() as f64;
        let (s1, young) = self.bending;
        let (lo, hi) = (self.lo, self.hi);
        let vref = beam_deflection(s1 * s, hi[0] - lo[0], hi[1] - lo[1], young);
        if vref != 0.0 {
            self.errors.deflection_rel = Some((v - vref).abs() / vref.abs());
            self.errors.deflection_signed = Some((v - vref) / vref);
        }
        write!(self.history, ",{v:e},{vref:e}").ok();
        v
    }

    /// The largest nodal error against the exact motion at load factor `s`.
    fn exact_motion(&mut self, e: Exact, s: f64, dm: &DofMap, u: &[f64]) {
        let d = dm.dim;
        let worst = dm
            .vnode_coords
            .iter()
            .enumerate()
            .map(|(n, &x)| {
                let ue = e.displacement(x, s);
                (0..d)
                    .map(|a| (u[n * d + a] - ue[a]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
            / e.amplitude().abs().max(1e-300);
        let m = &mut self.errors.motion_rel;
        *m = Some(m.unwrap_or(0.0).max(worst));
        write!(self.history, ",{worst:e}").ok();
    }

    /// After the last level: the oscillator's decay per step against the scheme's.
    fn finish_oscillator(&mut self) {
        let (Some((dt, scheme)), true) = (self.oscillator, self.oscillation.len() >= 3) else {
            return;
        };
        let o = &self.oscillation;
        let widest = o.iter().fold(o[0], |a, b| if b[2] > a[2] { *b } else { a });
        let omega_dt = (2.0 * widest[1] / widest[2]).sqrt() * dt;
        // ln E_k = ln E_0 + 2k ln r: the least-squares slope
        let n = o.len() as f64;
        let (mk, ml) = (
            (n - 1.0) / 2.0,
            o.iter().map(|e| e[0].ln()).sum::<f64>() / n,
        );
        let (mut num, mut den) = (0.0, 0.0);
        for (k, e) in o.iter().enumerate() {
            num += (k as f64 - mk) * (e[0].ln() - ml);
            den += (k as f64 - mk).powi(2);
        }
        let e = &mut self.errors;
        e.omega_dt = Some(omega_dt);
        e.decay_per_step = Some((0.5 * num / den).exp());
        e.decay_per_step_ref = Some(scheme.spectral_radius(omega_dt));
    }

    /// After the last level: a dynamic bending run's period against beam theory.
    fn finish(&mut self) {
        self.finish_oscillator();
        if self.motion.len() < 8 || !(self.density > 0.0) {
            return;
        }
        let (lo, hi) = (self.lo, self.hi);
        let t_eb = crate::reference::cantilever_period(
            self.bending.1,
            self.density,
            hi[0] - lo[0],
            hi[1] - lo[1],
        );
        let (t, v): (Vec<f64>, Vec<f64>) = self.motion.iter().copied().unzip();
        let period = crate::reference::fitted_period(&t, &v, 2.0 * std::f64::consts::PI / t_eb);
        self.errors.period = Some(period);
        self.errors.period_rel = Some(period / t_eb - 1.0);
    }

    fn tube(
        &mut self,
        index: usize,
        t: f64,
        s: f64,
        dm: &DofMap,
        u: &[f64],
        stresses: &[PointStress],
    ) -> Result<(), Error> {
        let tc = self.tube.as_ref().expect("tube");
        let p = tc.pressure * s;
        let ri_ref = tc.tube.inner_radius(p)?;
        let ro_ref = *tc.tube.radii(ri_ref).last().expect("radii");
        let ri = mean_radius(dm, u, &tc.inner);
        let ro = mean_radius(dm, u, &tc.outer);
        let max = |o: Option<f64>, v: f64| Some(o.unwrap_or(0.0).max(v));
        let e = &mut self.errors;
        e.radius_rel = max(e.radius_rel, (ri - ri_ref).abs() / ri_ref);
        e.outer_radius_rel = max(e.outer_radius_rel, (ro - ro_ref).abs() / ro_ref);
        let (mut num, mut vol) = (0.0, 0.0);
        for ps in stresses {
            num += ps.sigma[2][2] * ps.dv;
            vol += ps.dv;
        }
        let szz = num / vol;
        let szz_ref = tc.tube.mean_axial_stress(p, ri_ref);
        let scale = szz_ref.abs().max(tc.pressure.abs()).max(1e-300);
        e.axial_stress_rel = max(e.axial_stress_rel, (szz - szz_ref).abs() / scale);
        write!(
            self.history,
            ",{p:e},{ri},{ri_ref},{ro},{ro_ref},{szz:e},{szz_ref:e}"
        )
        .ok();
        self.tube_history
            .push([t, p, ri, ri_ref, ro, ro_ref, szz, szz_ref]);
        if index == self.peak {
            self.tube_peak(p, ri_ref, ro_ref, stresses);
        }
        Ok(())
    }

    /// The radial stress profile at the peak load against the reference.
    fn tube_peak(&mut self, p: f64, ri_ref: f64, ro_ref: f64, stresses: &[PointStress]) {
        let tc = self.tube.as_ref().expect("tube");
        self.profile = tube_profile(&tc.tube, stresses, p, ri_ref);
        self.tube_radial = stresses
            .iter()
            .map(|ps| (ps.x[0].hypot(ps.x[1]), polar_components(ps.x, &ps.sigma)[0]))
            .collect();
        self.tube_radial_ref = (0..=200)
            .map(|k| {
                let r = ri_ref + (ro_ref - ri_ref) * k as f64 / 200.0;
                (r, tc.tube.stress(p, ri_ref, r).rr)
            })
            .collect();
        let worst = stresses
            .iter()
            .map(|ps| {
                let r = ps.x[0].hypot(ps.x[1]);
                (polar_components(ps.x, &ps.sigma)[0] - tc.tube.stress(p, ri_ref, r).rr).abs()
            })
            .fold(0.0, f64::max);
        self.errors.stress_rel = Some(worst / tc.pressure.abs().max(1e-300));
    }
}

/// Uniaxial: the nodes of the loaded end x = max; bending: those at its centre (the
/// neutral axis).
fn end_nodes(reference: Option<Reference>, dm: &DofMap, lo: [f64; 3], hi: [f64; 3]) -> Vec<usize> {
    let x = &dm.vnode_coords;
    match reference {
        Some(Reference::Uniaxial) => (0..x.len())
            .filter(|&n| (x[n][0] - hi[0]).abs() < 1e-9 * (hi[0] - lo[0]))
            .collect(),
        Some(Reference::Bending) => (0..x.len())
            .filter(|&n| {
                let x = x[n];
                (x[0] - hi[0]).abs() < 1e-9 * hi[0]
                    && (x[1] - 0.5 * (lo[1] + hi[1])).abs() < 1e-9 * (hi[1] - lo[1])
                    && (x[2] - 0.5 * (lo[2] + hi[2])).abs() <= 1e-9 * (hi[2] - lo[2])
            })
            .collect(),
        _ => Vec::new(),
    }
}

/// A solid scene being run: the solver stepped along the load curve, the checks of each
/// committed level and its output files. It implements [`wire::serve::Lifecycle`]:
/// standalone [`run`] is [`wire::serve::run_all`] over it; serve mode
/// ([`crate::serve`]) makes the same calls on the coupler's messages.
pub struct SolidRun {
    pub solver: SolidSolver,
    /// the interface of a coupled run (`[serve] interface`)
    pub interface: Option<fem::interface::Interface>,
    /// the immersed interface of a fictitious-domain run (`[serve] immersed`)
    pub immersed: Option<crate::immersed::Immersed>,
    checks: Checks,
    name: String,
    /// the times of the levels (and t = 0 for the initial equilibrium of residual
    /// stresses) and their load factors
    times: Vec<f64>,
    levels: Vec<f64>,
    /// levels committed
    done: usize,
    out: fem::io::OutputDir,
    h: f64,
    start: Instant,
    /// a dynamic run: the index of its first time step, the load factor at t = 0, ρ∞
    dynamic: Option<(usize, f64, f64)>,
    /// a dynamic run's total energy at the start and the largest change since
    energy: (f64, f64),
    /// a uniform initial velocity of the free components (the exact motion brings its
    /// own, `checks.exact`)
    initial_velocity: Option<[f64; 3]>,
    /// the largest nodal displacement magnitude over the levels committed
    max_displacement: f64,
    /// per-step progress on stderr (wire::cli::Progress)
    progress: wire::cli::Progress,
    /// `history.csv` and the bytes of `checks.history` in it
    history_csv: Option<fem::io::CsvLog>,
    history_written: usize,
    /// Newton iterations and factorizations at the last commit, and its time
    last_commit: (usize, usize, Instant),
    /// what a checkpoint must match, the time step, and when the scene asks for one
    identity: toml::Table,
    dt: f64,
    schedule: Option<fem::scene::CheckpointSchedule>,
    /// the cavity's pressure (last, least, largest) and the largest |volume change|
    /// over the committed steps (`solid.volume_constraint`)
    cavity: Option<(f64, f64, f64, f64)>,
    /// the scene's end time, and whether the loads are independent of it (a curve in
    /// absolute time: points, an exact motion; or no load of the solid's own that the
    /// curve scales — a coupled wall loaded by the fluid alone)
    t_end: f64,
    absolute_curve: bool,
}

impl SolidRun {
    /// Set the scene up; with `out`, create the output directory.
    pub fn new(scene: &Scene, out: Option<&Path>) -> Result<SolidRun, Error> {
        let start = Instant::now();
        let s = &scene.solid;
        // the solid's frames: every load level unless `output.interval` says otherwise
        let out = fem::io::OutputDir::create(out, "solid", &s.output, 1, &FIELDS)?;
        let problem = problem(scene)?;
        // the system's size before it is built, and the limit its factorizations check
        // their own size against (fem::size)
        let dm = fem::DofMap::new(&problem.mesh);
        fem::size::set_scene_limit(scene.scene.max_memory_gib);
        fem::size::check(
            "solid",
            &fem::size::system(dm.num_dofs(), dm.num_cells, dm.dofs_per_cell(), dm.dim),
            scene.scene.max_memory_gib,
        )?;
        // load levels: the curve at t_k = k t_end / steps (and t = 0 for the initial
        // equilibrium of residual stresses)
        let (t_end, steps) = (scene.scene.t_end, scene.scene.steps);
        let mut times: Vec<f64> = (1..=steps)
            .map(|k| k as f64 * t_end / steps as f64)
            .collect();
        let equilibrium_start = s.dynamics.as_ref().map(|d| d.start) == Some(Start::Equilibrium);
        if s.residual_stress.is_some() || equilibrium_start {
            times.insert(0, 0.0);
        }
        // the time steps follow the initial equilibrium, if any
        let levels: Vec<f64> = times.iter().map(|&t| s.load_factor(t, t_end)).collect();
        // the motion starts under the loads of t = 0 ("rest": applied at once to the
        // body at rest), or, released from the equilibrium under them, under those of
        // the first time step ("equilibrium": the loads change at t = 0⁺)
        let dynamic = s.dynamics.as_ref().map(|d| {
            let first = usize::from(times[0] == 0.0);
            let start = match d.start {
                Start::Rest => s.load_factor(0.0, t_end),
                Start::Equilibrium => levels[first],
            };
            (first, start, d.rho_infinity)
        });
        let checks = Checks::new(scene, &problem.mesh, &levels)?;
        let h = problem.mesh.diameter();
        let header = checks.history.lines().next().unwrap_or("").to_string();
        let history_csv = out
            .dir()
            .map(|d| fem::io::CsvLog::create(d, "history.csv", &header))
            .transpose()?;
        Ok(SolidRun {
            history_csv,
            history_written: header.len() + 1,
            solver: SolidSolver::new(problem)?,
            interface: None,
            immersed: None,
            checks,
            name: scene.scene.name.clone(),
            times,
            levels,
            done: 0,
            out,
            h,
            start,
            dynamic,
            energy: (0.0, 0.0),
            initial_velocity: s.initial_velocity,
            max_displacement: 0.0,
            progress: wire::cli::Progress::new(),
            last_commit: (0, 0, Instant::now()),
            identity: scene.identity.clone(),
            dt: t_end / steps.max(1) as f64,
            schedule: scene.scene.checkpoint.clone(),
            cavity: None,
            t_end,
            // the curve's shape depends on t_end only through the loads it scales: the
            // scene's pressures, tractions, body force and prescribed displacements
            absolute_curve: s.exact.is_some()
                || matches!(s.load_curve, Some(crate::scene::LoadCurve::Points { .. }))
                || (s.load.is_empty()
                    && s.body_force == [0.0; 3]
                    && s.boundary.iter().all(|b| match &b.value {
                        crate::scene::BcValue::Number(v) => *v == 0.0,
                        crate::scene::BcValue::Vector(v) => v.iter().all(|x| *x == 0.0),
                        crate::scene::BcValue::Named(_) => false,
                    })),
        })
    }

    /// The length of the step begun (or of the next one).
    pub fn step_length(&self) -> f64 {
        let k = self.done.min(self.times.len() - 1);
        let t_prev = if k == 0 { 0.0 } else { self.times[k - 1] };
        (self.times[k] - t_prev).max(f64::MIN_POSITIVE)
    }

    /// With the interface of boundary region `region` (a coupled run).
    pub fn with_interface(mut self, region: Option<&str>) -> Result<SolidRun, Error> {
        if let Some(r) = region {
            let s = &self.solver;
            let iface = fem::interface::Interface::new(&s.problem.mesh, s.dofmap(), r)?;
            self.interface = Some(iface);
        }
        Ok(self)
    }

    /// The scene's initial velocity (the exact motion's, or a uniform one on the free
    /// components) given to the motion just started.
    fn set_initial_velocity(&mut self) -> Result<(), Error> {
        let s = &self.solver;
        let (dm, d) = (s.dofmap(), s.dofmap().dim);
        let mut v = vec![0.0; dm.num_dofs()];
        match (self.checks.exact, self.initial_velocity) {
            (Some(e), _) => {
                for (n, &x) in dm.vnode_coords.iter().enumerate() {
                    v[n * d..n * d + d].copy_from_slice(&e.initial_velocity(x)[..d]);
                }
            }
            (None, Some(v0)) => {
                for n in 0..dm.vnode_coords.len() {
                    v[n * d..n * d + d].copy_from_slice(&v0[..d]);
                }
                // the held components move with their prescribed values: at rest
                let held = (s.problem.constraints)(dm, s.load_factor());
                for k in held.cartesian_dofs(dm) {
                    v[k] = 0.0;
                }
            }
            (None, None) => return Ok(()),
        }
        self.solver.set_velocity(&v)
    }

    /// The summary (and, with an output directory, summary.json, profile.csv and the
    /// tube plots).
    fn summary(&mut self) -> Result<Summary, Error> {
        self.progress.finish();
        self.checks.finish();
        let dynamics = match self.dynamic {
            Some((.., rho_infinity)) => Some(DynamicsSummary {
                rho_infinity,
                kinetic_energy: self.solver.kinetic_energy(),
                strain_energy: self.solver.strain_energy()?,
                max_energy_change: self.energy.1,
            }),
            None => None,
        };
        let solver = &self.solver;
        let (increments, newton_iterations, cutbacks, fallbacks) = solver.counts();
        let worst = solver.max_volume_change();
        let mut warnings: Vec<String> = fallbacks
            .iter()
            .map(|f| format!("the symmetric LDLT stalled, the LU took over at {f}"))
            .collect();
        // every warning reaches the console too, not only summary.json
        for w in &warnings {
            eprintln!("solid: warning: {w}");
        }
        if worst > VOLUME_WARNING {
            let w = format!(
                "max |J-1| = {worst:.3e} exceeds {VOLUME_WARNING}: the incompressibility is poorly resolved (refine the mesh; in extreme compression check for a non-homogeneous equilibrium)"
            );
            eprintln!("solid: warning: {w}");
            warnings.push(w);
        }
        let timing = solver.timing();
        let mesh = &solver.problem.mesh;
        let summary = Summary {
            scene: self.name.clone(),
            shape: mesh.shape.name().to_string(),
            cells: mesh.num_cells(),
            dofs: solver.dofmap().num_dofs(),
            steps: self.levels.len(),
            increments,
            newton_iterations,
            cutbacks,
            max_volume_change: worst,
            max_displacement: self.max_displacement,
            wall_s: self.start.elapsed().as_secs_f64(),
            assembly_s: timing.assembly_s,
            factor_s: timing.factor_s,
            solve_s: timing.solve_s,
            factorizations: timing.factorizations,
            linear_solver: if timing.symmetric { "ldlt" } else { "lu" }.into(),
            h: self.h,
            errors: (self.checks.reference.is_some() || self.checks.exact.is_some())
                .then(|| self.checks.errors.clone()),
            warnings,
            dynamics,
            cavity: self.cavity.as_ref().map(|c| CavitySummary {
                region: solver
                    .problem
                    .volume
                    .as_ref()
                    .map_or(String::new(), |v| v.region.clone()),
                pressure: c.0,
                pressure_min: c.1,
                pressure_max: c.2,
                max_abs_volume_change: c.3,
            }),
        };
        if let Some(dir) = self.out.dir() {
            let c = &mut self.checks;
            if !c.profile.is_empty() {
                self.out.write("profile.csv", c.profile.as_bytes())?;
                write_tube_plots(
                    dir,
                    &summary.shape,
                    &c.tube_history,
                    std::mem::take(&mut c.tube_radial),
                    std::mem::take(&mut c.tube_radial_ref),
                )?;
            }
        }
        self.out.summary(&summary)?;
        Ok(summary)
    }
}

impl Lifecycle for SolidRun {
    type Error = Error;
    type Summary = Summary;

    /// Begin the next level.
    fn begin_step(&mut self) -> Result<(), Error> {
        let Some(&level) = self.levels.get(self.done) else {
            return Err(Error::new(format!(
                "begin_step: all {} levels of the run are done",
                self.levels.len()
            )));
        };
        match self.dynamic {
            Some((first, s0, _)) if self.done >= first => {
                let k = self.done;
                let t_prev = if k == 0 { 0.0 } else { self.times[k - 1] };
                if !self.solver.dynamics_started() {
                    self.solver.start_dynamics(s0)?;
                    self.set_initial_velocity()?;
                    self.energy = (
                        self.solver.kinetic_energy() + self.solver.strain_energy()?,
                        0.0,
                    );
                }
                self.solver
                    .begin_dynamic_step(level, self.times[k] - t_prev)
            }
            _ => self.solver.begin_step(level),
        }
    }

    /// Solve the level begun; the Newton iterations.
    fn solve(&mut self) -> Result<usize, Error> {
        self.solver.solve()
    }

    /// Commit the level solved: check it against the reference, write its rows and
    /// files.
    fn commit(&mut self) -> Result<(), Error> {
        let vc = self.solver.commit()?;
        if let Some((p0, dv)) = self.solver.cavity()? {
            let c = self.cavity.get_or_insert((p0, p0, p0, 0.0));
            *c = (p0, c.1.min(p0), c.2.max(p0), c.3.max(dv.abs()));
        }
        let index = self.done;
        self.done += 1;
        let t = self.times[index];
        let stresses = self.solver.point_stresses()?;
        if let Some(k) = stresses
            .iter()
            .position(|p| p.sigma.iter().flatten().any(|v| !v.is_finite()))
        {
            return Err(Error::new(format!(
                "step {index}: non-finite stress in cell {}",
                stresses[k].cell
            )));
        }
        let s = self.solver.load_factor();
        let energies = match self.dynamic {
            Some((first, ..)) if index >= first => {
                let (k, w) = (self.solver.kinetic_energy(), self.solver.strain_energy()?);
                let e0 = self.energy.0;
                let change = (k + w - e0).abs() / e0.abs().max((k + w).abs()).max(1e-300);
                self.energy.1 = self.energy.1.max(change);
                if self.checks.oscillator.is_some() {
                    // the oscillator's step: total and strain energy, and uᵀMu
                    let mass_u = self.solver.mass_inner(self.solver.state()).unwrap_or(0.0);
                    self.checks.oscillation.push([k + w, w, mass_u]);
                }
                Some((k, w))
            }
            _ => None,
        };
        let (dm, u) = (self.solver.dofmap(), self.solver.state());
        let (its, fact) = (self.solver.counts().1, self.solver.timing().factorizations);
        let (its0, fact0, since) = self.last_commit;
        let counts = (its - its0, fact - fact0, since.elapsed().as_secs_f64());
        self.last_commit = (its, fact, Instant::now());
        self.checks
            .level(index, t, s, vc, dm, u, &stresses, energies, counts)?;
        let mesh = &self.solver.problem.mesh;
        let d = mesh.dim();
        self.max_displacement = (0..mesh.nodes.len())
            .map(|n| (0..d).map(|a| u[n * d + a].powi(2)).sum::<f64>().sqrt())
            .fold(self.max_displacement, f64::max);
        // numbered from 1 like the progress lines (and the fluid's frames)
        let steps = (index + 1, self.levels.len());
        self.out.frame(steps, index + 1, t, |frame| {
            write_vtu(frame, mesh, u, &stresses)
        })?;
        // the rows of the levels not yet written (appended: a long run writes each once)
        if let Some(csv) = &mut self.history_csv {
            let h = &self.checks.history;
            for row in h[self.history_written..].lines() {
                csv.row(row)?;
            }
            self.history_written = h.len();
        }
        let (k, n) = (index + 1, self.levels.len());
        self.progress.step(k, n, || {
            format!("[solid] step {k}/{n} t = {t:.4} load factor {s:.4}: max |J-1| {vc:.2e}")
        });
        Ok(())
    }

    /// Back to the start of the level begun.
    fn rollback(&mut self) {
        // a coupled run's sub-iteration: Newton again from the step's last solution
        self.solver.rollback_warm();
    }

    /// Load levels (steps) of the run.
    fn steps(&self) -> usize {
        self.levels.len()
    }

    /// The time of the step begun (or the next one).
    fn time(&self) -> f64 {
        self.times[self.done.min(self.times.len() - 1)]
    }

    fn finish(&mut self) -> Result<Summary, Error> {
        self.summary()
    }

    fn done(&self) -> usize {
        self.done
    }

    fn checkpoint_due(&self, step: usize) -> bool {
        self.schedule.as_ref().is_some_and(|s| s.due(step))
    }

    /// The solver's state and the run's energy and extremes.
    fn checkpoint(&self) -> Result<wire::checkpoint::Checkpoint, String> {
        let t = self.done.checked_sub(1).map_or(0.0, |k| self.times[k]);
        let mut c = wire::checkpoint::Checkpoint::new(
            "solid",
            &self.name,
            self.identity.clone(),
            self.done,
            t,
            self.dt,
        );
        self.solver.save_state(&mut c).map_err(|e| e.0)?;
        c.put(
            "run",
            &[self.energy.0, self.energy.1, self.max_displacement],
        );
        if let Some(k) = self.cavity {
            c.put("cavity", &[k.0, k.1, k.2, k.3]);
        }
        c.put_number("coupled", f64::from(u8::from(self.interface.is_some())));
        c.put_number("t_end", self.t_end);
        Ok(c)
    }

    fn restore(&mut self, c: &wire::checkpoint::Checkpoint) -> Result<(), String> {
        c.check("solid", &self.identity, self.dt, self.levels.len())?;
        c.same_coupling(self.interface.is_some())?;
        // the named load curves are relative to t_end: another t_end is another load
        let t_end = c.number("t_end")?;
        if t_end != self.t_end && !self.absolute_curve {
            return Err(format!(
                "the checkpoint's scene.t_end is {t_end}, this scene's {}: the solid's load curve is relative to t_end, so the remaining loads would change (keep t_end, or give the curve by points in absolute time)",
                self.t_end
            ));
        }
        if let Ok(k) = c.get("cavity", Some(4)) {
            self.cavity = Some((k[0], k[1], k[2], k[3]));
        }
        self.solver.restore_state(c).map_err(|e| e.0)?;
        let r = c.get("run", Some(3))?;
        (self.energy, self.max_displacement) = ((r[0], r[1]), r[2]);
        self.done = c.step;
        self.out.resume(c.time);
        let (its, fact) = (self.solver.counts().1, self.solver.timing().factorizations);
        self.last_commit = (its, fact, Instant::now());
        Ok(())
    }
}

/// Run `scene`; with `out`, write the result files there.
pub fn run(scene: &Scene, out: Option<&Path>) -> Result<Summary, Error> {
    wire::serve::run_all(SolidRun::new(scene, out)?, "solid", out)
}

/// Figures 18–20: radii against pressure, radial stress against radius at the peak,
/// mean axial stress against time, each against the reference.
fn write_tube_plots(
    dir: &Path,
    shape: &str,
    history: &[[f64; 8]],
    radial: Vec<(f64, f64)>,
    radial_ref: Vec<(f64, f64)>,
) -> Result<(), Error> {
    use fem::plot::{linear, Series, Style};
    let col =
        |a: usize, b: usize| -> Vec<(f64, f64)> { history.iter().map(|h| (h[a], h[b])).collect() };
    let s = |name: &str, points, style| Series {
        name: name.to_string(),
        points,
        style,
    };
    let plots = [
        (
            "radius.svg",
            linear(
                "Inner and outer radius against pressure",
                "pressure",
                "radius",
                &[
                    s(&format!("inner, {shape}"), col(1, 2), Style::LineMarkers),
                    s("inner, reference", col(1, 3), Style::Line),
                    s(&format!("outer, {shape}"), col(1, 4), Style::LineMarkers),
                    s("outer, reference", col(1, 5), Style::Line),
                ],
            ),
        ),
        (
            "radial_stress.svg",
            linear(
                "Radial stress at the peak pressure",
                "radius",
                "sigma_rr",
                &[
                    s(&format!("{shape}, integration points"), radial, Style::Dots),
                    s("reference", radial_ref, Style::Line),
                ],
            ),
        ),
        (
            "axial_stress.svg",
            linear(
                "Mean axial stress against time",
                "time",
                "mean sigma_zz",
                &[
                    s(shape, col(0, 6), Style::LineMarkers),
                    s("reference", col(0, 7), Style::Line),
                ],
            ),
        ),
    ];
    for (name, svg) in plots {
        fem::io::write_atomic(&dir.join(name), svg.as_bytes())?;
    }
    Ok(())
}

/// Stresses at every integration point against the reference, sorted by radius.
fn tube_profile(tube: &Tube, stresses: &[PointStress], p: f64, ri: f64) -> String {
    let mut rows: Vec<(f64, [f64; 3], [f64; 3])> = stresses
        .iter()
        .map(|ps| {
            let r = ps.x[0].hypot(ps.x[1]);
            let e = tube.stress(p, ri, r);
            (r, polar_components(ps.x, &ps.sigma), [e.rr, e.tt, e.zz])
        })
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut s =
        String::from("r,sigma_rr,sigma_tt,sigma_zz,sigma_rr_ref,sigma_tt_ref,sigma_zz_ref\n");
    for (r, f, e) in rows {
        writeln!(
            s,
            "{r},{:e},{:e},{:e},{:e},{:e},{:e}",
            f[0], f[1], f[2], e[0], e[1], e[2]
        )
        .ok();
    }
    s
}

/// Displacement at the mesh nodes; per cell the volume-mean Cauchy stress, J and the
/// von Mises stress.
/// The fields of the solid's frames (`solid.output.fields` chooses among them): point
/// data `displacement`; cell data `cauchy_stress`, `von_mises`, `J` (cell means over the
/// integration points) and `region`.
pub const FIELDS: [&str; 5] = ["displacement", "cauchy_stress", "von_mises", "J", "region"];

fn write_vtu(
    frame: &fem::io::Frame,
    mesh: &Mesh,
    u: &[f64],
    stresses: &[PointStress],
) -> Result<(), Error> {
    use fem::io::vtu::Field;
    let (nn, d) = (mesh.nodes.len(), mesh.dim());
    let disp: Vec<f64> = (0..nn * 3)
        .map(|k| if k % 3 < d { u[k / 3 * d + k % 3] } else { 0.0 })
        .collect();
    let nc = mesh.num_cells();
    let mut sig = vec![0.0; nc * 9];
    let mut jac = vec![0.0; nc];
    let mut vol = vec![0.0; nc];
    for ps in stresses {
        for a in 0..3 {
            for b in 0..3 {
                sig[ps.cell * 9 + a * 3 + b] += ps.sigma[a][b] * ps.dv;
            }
        }
        jac[ps.cell] += ps.j * ps.dv;
        vol[ps.cell] += ps.dv;
    }
    let mut mises = vec![0.0; nc];
    for c in 0..nc {
        for v in &mut sig[c * 9..(c + 1) * 9] {
            *v /= vol[c];
        }
        jac[c] /= vol[c];
        let s = &sig[c * 9..(c + 1) * 9];
        let m = (s[0] + s[4] + s[8]) / 3.0;
        let dev2: f64 = (0..9)
            .map(|k| {
                let d = if k % 4 == 0 { s[k] - m } else { s[k] };
                d * d
            })
            .sum();
        mises[c] = (1.5 * dev2).sqrt();
    }
    let region: Vec<f64> = mesh.cell_tags.iter().map(|&t| t as f64).collect();
    frame.write(
        mesh,
        &[Field {
            name: "displacement",
            ncomp: 3,
            values: &disp,
        }],
        &[
            Field {
                name: "cauchy_stress",
                ncomp: 9,
                values: &sig,
            },
            Field {
                name: "von_mises",
                ncomp: 1,
                values: &mises,
            },
            Field {
                name: "J",
                ncomp: 1,
                values: &jac,
            },
            Field {
                name: "region",
                ncomp: 1,
                values: &region,
            },
        ],
    )
}
