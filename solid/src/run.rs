//! Run a solid scene: build the mesh, materials, fibres, residual stress, constraints and
//! loads, step the load curve, check against the scene's reference, write the results.
//!
//! Output directory: `summary.json` (wall time, DOFs, steps, Newton iterations,
//! cutbacks, max |J − 1|, time in assembly / factorization / solves, `errors.*` against
//! the reference), `history.csv` (one row per load level), `profile.csv` (tube scenes:
//! stresses at every integration point at the peak load against the reference) and
//! `solid-NNNNN.vtu` + `solid.pvd` (displacement, Cauchy stress, J) for ParaView.

use crate::material::M3;
use crate::reference::{beam_deflection, uniaxial_stress, uniaxial_stretch, young_modulus, Tube};
use crate::scene::{BcValue, LoadType, Reference, Scene};
use crate::solver::{Frame, Level, PointStress, Problem, TractionFn};
use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::{BoundaryFacet, DofMap, Error, Mesh};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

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
    /// max |J − 1| over the integration points and the levels
    pub max_volume_change: f64,
    /// largest displacement magnitude at the mesh nodes, last level
    pub max_displacement: f64,
    pub wall_s: f64,
    pub assembly_s: f64,
    pub factor_s: f64,
    pub solve_s: f64,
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
}

/// max |J − 1| above which the run warns: the weak incompressibility is poorly resolved
/// (too coarse a mesh for the deformation, or a non-homogeneous equilibrium branch).
pub const VOLUME_WARNING: f64 = 0.05;

/// Resolve the facets of a list of regions, naming the key on failure.
fn facets(mesh: &Mesh, regions: &[String], key: &str) -> Result<Vec<BoundaryFacet>, Error> {
    let mut out = Vec::new();
    for r in regions {
        out.extend(mesh.facets_of(r).map_err(|e| {
            let names: Vec<&str> = mesh
                .boundary_regions
                .iter()
                .map(|b| b.name.as_str())
                .collect();
            Error::new(format!(
                "{key}: {e} (the mesh has boundary regions {names:?})"
            ))
        })?);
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
            mesh.cell_tag(&l.region).map_err(|e| {
                let names: Vec<&str> = mesh.cell_regions.iter().map(|r| r.name.as_str()).collect();
                Error::new(format!(
                    "solid.layer[{k}].region = \"{}\": {e} (the mesh has cell regions {names:?})",
                    l.region
                ))
            })
        })
        .collect()
}

fn diameter(mesh: &Mesh) -> f64 {
    let corners = mesh.shape.num_vertices();
    let mut h: f64 = 0.0;
    for c in 0..mesh.num_cells() {
        let n = mesh.cell_nodes(c);
        for a in 0..corners {
            for b in a + 1..corners {
                let (p, q) = (mesh.nodes[n[a]], mesh.nodes[n[b]]);
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                h = h.max(d);
            }
        }
    }
    h
}

/// What the reference needs to know about the tube's geometry and load.
struct TubeCheck {
    tube: Tube,
    inner: Vec<usize>,
    outer: Vec<usize>,
    pressure: f64,
}

fn mean_radius(dm: &DofMap, u: &[f64], nodes: &[usize]) -> f64 {
    nodes
        .iter()
        .map(|&n| {
            let x = dm.vnode_coords[n];
            (x[0] + u[n * 3]).hypot(x[1] + u[n * 3 + 1])
        })
        .sum::<f64>()
        / nodes.len() as f64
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

/// What a run reports after each load level (to the coupler in serve mode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelReport {
    pub index: usize,
    pub levels: usize,
    pub time: f64,
    pub load_factor: f64,
    pub max_volume_change: f64,
}

impl LevelReport {
    /// The numbers of a StepDone message.
    pub fn numbers(&self) -> [f64; 2] {
        [self.load_factor, self.max_volume_change]
    }
}

/// Run `scene`; with `out`, write the result files there.
pub fn run(scene: &Scene, out: Option<&Path>) -> Result<Summary, Error> {
    run_with(scene, out, &mut |_| Ok(()), None)
}

/// [`run`], calling `after_level` after each converged load level (an error stops the
/// run), with extra dead nodal forces as a function of the load factor (a coupled run's
/// interface forces).
pub fn run_with(
    scene: &Scene,
    out: Option<&Path>,
    after_level: &mut dyn FnMut(&LevelReport) -> Result<(), Error>,
    nodal_forces: Option<&crate::solver::NodalForces>,
) -> Result<Summary, Error> {
    let start = Instant::now();
    let s = &scene.solid;
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::new(format!("{}: cannot create: {e}", dir.display())))?;
    }
    let mesh = scene.build_mesh()?;
    mesh.validate().map_err(|e| e.context("solid.mesh"))?;
    let tags = layer_tags(scene, &mesh)?;
    let region_materials: Vec<_> = tags
        .iter()
        .zip(&s.layer)
        .map(|(&t, l)| (t, scene.layer_material(l)))
        .collect();
    let tube = scene.tube();
    let tube_ri = match &tube {
        Some(t) => Some(t.inner_radius(0.0)?),
        None => None,
    };
    let layer_of_tag = |tag: u32| tags.iter().position(|&t| t == tag);
    let has_frame = s.residual_stress.is_some()
        || s.layer
            .iter()
            .any(|l| l.fibre_angle_deg.is_some() || l.fibres.is_some());
    let frame = |cell: usize, x: [f64; 3]| -> Frame {
        let Some(k) = layer_of_tag(mesh.cell_tags[cell]) else {
            return Frame::default();
        };
        let l = &s.layer[k];
        let mut fr = match (&tube, tube_ri) {
            (Some(t), Some(ri)) => t.frame(ri, k, x),
            _ => Frame::default(),
        };
        if s.residual_stress.is_none() {
            fr.f0 = None;
        }
        if let Some(f) = &l.fibres {
            fr.fibres = f.clone();
        }
        fr
    };
    // essential conditions: node lists once, values scaled by the load factor
    let mut fixed: Vec<(Vec<usize>, Vec<usize>, [f64; 3])> = Vec::new();
    let dm0 = DofMap::new(&mesh);
    for (k, b) in s.boundary.iter().enumerate() {
        let f = facets(&mesh, &b.regions, &format!("solid.boundary[{k}].regions"))?;
        let comps = b.components.clone().unwrap_or(vec![0, 1, 2]);
        let value = match b.value {
            BcValue::Number(v) => [v; 3],
            BcValue::Vector(v) => v,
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
    let constraints = |_dm: &DofMap, factor: f64| {
        let mut c = Constraints::new(3);
        for (nodes, comps, value) in &fixed {
            for &n in nodes {
                for &i in comps {
                    c.component(n, i, factor * value[i]);
                }
            }
        }
        c
    };
    // loads
    let (lo, hi) = mesh.bounding_box();
    let mut pressures = Vec::new();
    let mut tractions: Vec<(Vec<BoundaryFacet>, Box<TractionFn>)> = Vec::new();
    let mut applied_normal_stress = None;
    let mut tube_pressure = 0.0;
    for (k, l) in s.load.iter().enumerate() {
        let f = facets(&mesh, &l.regions, &format!("solid.load[{k}].regions"))?;
        match (l.kind, &l.value) {
            (LoadType::Pressure, BcValue::Number(p)) => {
                if l.regions.iter().any(|r| r == "inner") {
                    tube_pressure += p;
                }
                pressures.push((f, *p));
            }
            (LoadType::NormalStress, BcValue::Number(sig)) => {
                applied_normal_stress = Some(*sig);
                pressures.push((f, -*sig));
            }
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
    let problem = Problem {
        region_materials,
        frame: if has_frame { Some(&frame) } else { None },
        pressures,
        tractions: tractions
            .iter()
            .map(|(f, t)| (f.clone(), t.as_ref()))
            .collect(),
        body_force: s.body_force,
        nodal_forces,
        max_iterations: s.newton.max_iterations,
        rtol: s.newton.rtol,
        min_increment: s.newton.min_increment,
        ..Problem::new(&mesh, &s.material, &constraints)
    };
    // load levels: the curve at t_k = k t_end / steps (and t = 0 for the initial
    // equilibrium of residual stresses)
    let (t_end, steps) = (scene.scene.t_end, scene.scene.steps);
    let mut times: Vec<f64> = (1..=steps)
        .map(|k| k as f64 * t_end / steps as f64)
        .collect();
    if s.residual_stress.is_some() {
        times.insert(0, 0.0);
    }
    let levels: Vec<f64> = times
        .iter()
        .map(|&t| s.load_curve.factor(t, t_end))
        .collect();

    let tube_check = match (s.reference, &tube) {
        (Some(Reference::Tube), Some(t)) => Some(TubeCheck {
            tube: t.clone(),
            inner: facet_vnodes(&dm0, &facets(&mesh, &["inner".into()], "tube reference")?),
            outer: facet_vnodes(&dm0, &facets(&mesh, &["outer".into()], "tube reference")?),
            pressure: tube_pressure,
        }),
        _ => None,
    };
    let g = match s.material {
        crate::material::Material::NeoHookean { g } => g,
        _ => 0.0,
    };
    let far: Vec<usize> = match s.reference {
        Some(Reference::Uniaxial) => (0..dm0.vnode_coords.len())
            .filter(|&n| (dm0.vnode_coords[n][0] - hi[0]).abs() < 1e-9 * (hi[0] - lo[0]))
            .collect(),
        Some(Reference::Bending) => (0..dm0.vnode_coords.len())
            .filter(|&n| {
                let x = dm0.vnode_coords[n];
                (x[0] - hi[0]).abs() < 1e-9 * hi[0]
                    && (x[1] - 0.5 * (lo[1] + hi[1])).abs() < 1e-9 * (hi[1] - lo[1])
                    && (x[2] - 0.5 * (lo[2] + hi[2])).abs() < 1e-9 * (hi[2] - lo[2])
            })
            .collect(),
        _ => Vec::new(),
    };
    if matches!(s.reference, Some(Reference::Bending)) && far.is_empty() {
        return Err(Error::new(
            "solid.reference = \"bending\": no node at the centre of the loaded end (the neutral axis)",
        ));
    }

    let mut errors = Errors::default();
    let mut history = String::from("step,time,load_factor,max_volume_change");
    match s.reference {
        Some(Reference::Uniaxial) => history.push_str(",stretch,sigma_xx_min,sigma_xx_max,sigma_xx_ref"),
        Some(Reference::Bending) => history.push_str(",deflection,deflection_ref"),
        Some(Reference::Tube) => history.push_str(",pressure,inner_radius,inner_radius_ref,outer_radius,outer_radius_ref,mean_sigma_zz,mean_sigma_zz_ref"),
        None => {}
    }
    history.push('\n');
    let mut profile = String::new();
    // tube: (t, P, r_i, r_i ref, r_o, r_o ref, mean σ_zz, ref) per level; σ_rr at the peak
    let mut tube_history: Vec<[f64; 8]> = Vec::new();
    let mut tube_radial: Vec<(f64, f64)> = Vec::new();
    let mut tube_radial_ref: Vec<(f64, f64)> = Vec::new();
    let mut pvd = Vec::new();
    let nlev = levels.len();
    // the level of the largest load: where the stress profile is compared
    let peak = (0..nlev).fold(0, |k, i| {
        if levels[i].abs() > levels[k].abs() {
            i
        } else {
            k
        }
    });
    let mut on_level = |lv: &Level| -> Result<(), Error> {
        let t = times[lv.index];
        let u = lv.state;
        let stresses = problem.point_stresses(lv.dofmap, u)?;
        if let Some(k) = stresses
            .iter()
            .position(|p| p.sigma.iter().flatten().any(|v| !v.is_finite()))
        {
            return Err(Error::new(format!(
                "step {}: non-finite stress in cell {}",
                lv.index, stresses[k].cell
            )));
        }
        write!(
            history,
            "{},{t},{},{:e}",
            lv.index, lv.load_factor, lv.max_volume_change
        )
        .ok();
        match s.reference {
            Some(Reference::Uniaxial) => {
                let len = hi[0] - lo[0];
                let disp = far.iter().map(|&n| u[n * 3]).sum::<f64>() / far.len() as f64;
                let lam = 1.0 + disp / len;
                let exact = uniaxial_stress(g, lam);
                let scale = exact.abs().max(1e-300);
                let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
                let mut worst: f64 = 0.0;
                for p in &stresses {
                    smin = smin.min(p.sigma[0][0]);
                    smax = smax.max(p.sigma[0][0]);
                    worst = worst
                        .max((p.sigma[0][0] - exact).abs() / scale)
                        .max(p.sigma[1][1].abs() / scale)
                        .max(p.sigma[2][2].abs() / scale);
                }
                if lam != 1.0 {
                    errors.stress_rel = Some(errors.stress_rel.unwrap_or(0.0).max(worst));
                }
                if let Some(sig) = applied_normal_stress {
                    let lref = uniaxial_stretch(g, sig * lv.load_factor);
                    let e = (lam - lref).abs() / lref;
                    errors.stretch_rel = Some(errors.stretch_rel.unwrap_or(0.0).max(e));
                }
                write!(history, ",{lam},{smin:e},{smax:e},{exact:e}").ok();
            }
            Some(Reference::Bending) => {
                let v = far.iter().map(|&n| u[n * 3 + 1]).sum::<f64>() / far.len() as f64;
                let s1 = s
                    .load
                    .iter()
                    .find_map(|l| match (l.kind, &l.value) {
                        (LoadType::Bending, BcValue::Number(v)) => Some(*v),
                        _ => None,
                    })
                    .unwrap_or(0.0);
                let vref = beam_deflection(
                    s1 * lv.load_factor,
                    hi[0] - lo[0],
                    hi[1] - lo[1],
                    young_modulus(&s.material),
                );
                if vref != 0.0 {
                    errors.deflection_rel = Some((v - vref).abs() / vref.abs());
                    errors.deflection_signed = Some((v - vref) / vref);
                }
                write!(history, ",{v:e},{vref:e}").ok();
            }
            Some(Reference::Tube) => {
                let tc = tube_check.as_ref().expect("tube");
                let p = tc.pressure * lv.load_factor;
                let ri_ref = tc.tube.inner_radius(p)?;
                let ro_ref = *tc.tube.radii(ri_ref).last().expect("radii");
                let ri = mean_radius(lv.dofmap, u, &tc.inner);
                let ro = mean_radius(lv.dofmap, u, &tc.outer);
                let max = |o: Option<f64>, v: f64| Some(o.unwrap_or(0.0).max(v));
                errors.radius_rel = max(errors.radius_rel, (ri - ri_ref).abs() / ri_ref);
                errors.outer_radius_rel =
                    max(errors.outer_radius_rel, (ro - ro_ref).abs() / ro_ref);
                let (mut num, mut vol) = (0.0, 0.0);
                for ps in &stresses {
                    num += ps.sigma[2][2] * ps.dv;
                    vol += ps.dv;
                }
                let szz = num / vol;
                let szz_ref = tc.tube.mean_axial_stress(p, ri_ref);
                let scale = szz_ref.abs().max(tc.pressure.abs()).max(1e-300);
                errors.axial_stress_rel =
                    max(errors.axial_stress_rel, (szz - szz_ref).abs() / scale);
                write!(
                    history,
                    ",{p:e},{ri},{ri_ref},{ro},{ro_ref},{szz:e},{szz_ref:e}"
                )
                .ok();
                tube_history.push([t, p, ri, ri_ref, ro, ro_ref, szz, szz_ref]);
                if lv.index == peak {
                    profile = tube_profile(&tc.tube, &stresses, p, ri_ref);
                    tube_radial = stresses
                        .iter()
                        .map(|ps| (ps.x[0].hypot(ps.x[1]), polar_components(ps.x, &ps.sigma)[0]))
                        .collect();
                    tube_radial_ref = (0..=200)
                        .map(|k| {
                            let r = ri_ref + (ro_ref - ri_ref) * k as f64 / 200.0;
                            (r, tc.tube.stress(p, ri_ref, r).rr)
                        })
                        .collect();
                    let worst = stresses
                        .iter()
                        .map(|ps| {
                            let r = ps.x[0].hypot(ps.x[1]);
                            (polar_components(ps.x, &ps.sigma)[0] - tc.tube.stress(p, ri_ref, r).rr)
                                .abs()
                        })
                        .fold(0.0, f64::max);
                    errors.stress_rel = Some(worst / tc.pressure.abs().max(1e-300));
                }
            }
            None => {}
        }
        history.push('\n');
        if let Some(dir) = out {
            let last = lv.index + 1 == nlev;
            if s.output.vtu && (lv.index.is_multiple_of(s.output.interval) || last) {
                let name = format!("solid-{:05}.vtu", lv.index);
                write_vtu(&dir.join(&name), &mesh, u, &stresses)?;
                pvd.push((t, name));
                fem::io::vtu::write_pvd(&dir.join("solid.pvd"), &pvd)?;
            }
            fem::io::write_atomic(&dir.join("history.csv"), history.as_bytes())?;
        }
        eprintln!(
            "[solid] step {}/{} t = {t:.4} load factor {:.4}: max |J-1| {:.2e}",
            lv.index + 1,
            nlev,
            lv.load_factor,
            lv.max_volume_change
        );
        after_level(&LevelReport {
            index: lv.index,
            levels: nlev,
            time: t,
            load_factor: lv.load_factor,
            max_volume_change: lv.max_volume_change,
        })
    };
    let outcome = problem.solve_path(&levels, &mut on_level)?;
    let errors = s.reference.map(|_| errors);
    let mut warnings = Vec::new();
    for f in &outcome.fallbacks {
        warnings.push(format!(
            "the symmetric LDLT stalled, the LU took over at {f}"
        ));
    }
    if outcome.max_volume_change > VOLUME_WARNING {
        let w = format!(
            "max |J-1| = {:.3e} exceeds {VOLUME_WARNING}: the incompressibility is poorly resolved (refine the mesh; in extreme compression check for a non-homogeneous equilibrium)",
            outcome.max_volume_change
        );
        eprintln!("solid: warning: {w}");
        warnings.push(w);
    }
    let summary = Summary {
        scene: scene.scene.name.clone(),
        shape: mesh.shape.name().to_string(),
        cells: mesh.num_cells(),
        dofs: outcome.dofmap.num_dofs(),
        steps: nlev,
        increments: outcome.increments,
        newton_iterations: outcome.newton_iterations,
        cutbacks: outcome.cutbacks,
        max_volume_change: outcome.max_volume_change,
        max_displacement: (0..mesh.nodes.len())
            .map(|n| {
                (0..3)
                    .map(|a| outcome.state[n * 3 + a].powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max),
        wall_s: start.elapsed().as_secs_f64(),
        assembly_s: outcome.timing.assembly_s,
        factor_s: outcome.timing.factor_s,
        solve_s: outcome.timing.solve_s,
        linear_solver: if outcome.timing.symmetric {
            "ldlt"
        } else {
            "lu"
        }
        .into(),
        h: diameter(&mesh),
        errors,
        warnings,
    };
    if let Some(dir) = out {
        if !profile.is_empty() {
            fem::io::write_atomic(&dir.join("profile.csv"), profile.as_bytes())?;
            write_tube_plots(
                dir,
                &summary.shape,
                &tube_history,
                tube_radial,
                tube_radial_ref,
            )?;
        }
        let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        fem::io::write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    }
    Ok(summary)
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
fn write_vtu(path: &Path, mesh: &Mesh, u: &[f64], stresses: &[PointStress]) -> Result<(), Error> {
    use fem::io::vtu::{write_fields, Field};
    let nn = mesh.nodes.len();
    let disp: Vec<f64> = u[..nn * 3].to_vec();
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
    write_fields(
        path,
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
