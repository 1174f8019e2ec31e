//! Error against mesh size, DOFs and run time (the user's request; paper Figures 15–16
//! for bending): one run per (shape, cells), a CSV row each, and the log–log plots of
//! [`fem::study`] (`h`: the largest cell diameter).
//!
//! `cells` refines the scene's generator: box and beam `cells = n` (the beam gets
//! `n · length/height` cells along), tube `cells = [n, n, 1]`; `steps` (optional)
//! sweeps `scene.steps` as well — the time step of a dynamic scene, whose error is its
//! first period (the cantilever's, against beam theory and against the finest run).

use crate::run::{run, Summary};
use crate::scene::{Reference, Scene};
use fem::study::Point;
use fem::Error;
use wire::cli::StudyArgs;

pub struct Row {
    pub shape: String,
    pub cells: usize,
    /// `scene.steps` where the study sweeps it
    pub steps: Option<usize>,
    pub summary: Summary,
    /// the scene's main error (stress_rel, deflection_rel or radius_rel)
    pub error: f64,
    /// bending: |v_h − v_finest| / |v_finest| against the finest run of the first shape
    /// (the clamped 3D beam has no exact solution; beam theory is approximate there)
    pub error_vs_finest: f64,
}

/// The scene's main error: what its reference is about.
pub fn main_error(reference: Option<Reference>, s: &Summary) -> f64 {
    let e = s.errors.clone().unwrap_or_default();
    match reference {
        Some(Reference::Uniaxial) => e.stress_rel,
        Some(Reference::Bending) => e.deflection_rel.or(e.period_rel.map(f64::abs)),
        Some(Reference::Tube) => e.radius_rel,
        Some(Reference::Oscillator) => e
            .decay_per_step
            .zip(e.decay_per_step_ref)
            .map(|(a, b)| (a - b).abs()),
        None => e.motion_rel,
    }
    .unwrap_or(f64::NAN)
}

/// One run of the sweep: `shape`, refinement `n`, `steps` (None: the scene's).
fn one(
    a: &StudyArgs,
    base: &Scene,
    shape: &str,
    n: usize,
    steps: Option<usize>,
) -> Result<Row, Error> {
    let cells = match base.solid.mesh.generator.as_deref() {
        Some("tube") => format!("[{n}, {n}, 1]"),
        _ => n.to_string(),
    };
    let own = [
        ("solid.mesh.shape", format!("\"{shape}\"")),
        ("solid.output.vtu", "false".to_string()),
        ("solid.mesh.cells", cells),
    ];
    let scene = Scene::read(&a.scene, &a.sets_with(&own, steps))?;
    let summary =
        run(&scene, None).map_err(|e| e.context(format!("{shape} cells={n} steps={steps:?}")))?;
    let error = main_error(scene.solid.reference, &summary);
    eprintln!(
        "[study] {shape} cells {n}, {} steps: {} DOFs, {:.2} s, error {error:.3e}",
        summary.steps, summary.dofs, summary.wall_s
    );
    Ok(Row {
        shape: shape.to_string(),
        cells: n,
        steps,
        summary,
        error,
        error_vs_finest: f64::NAN,
    })
}

/// Run the sweep `a` (every shape at every refinement, at every number of steps where
/// `--steps` is given) and write `study.csv` and the plots into `a.out`.
pub fn study(a: &StudyArgs) -> Result<Vec<Row>, Error> {
    fem::study::create(&a.out)?;
    // the peers' file read first: a bad one is named before the runs
    let peers = fem::study::peers(a.peers.as_deref(), &["error"])?;
    let base = Scene::read(&a.scene, &a.sets)?;
    let mut rows = Vec::new();
    for shape in &a.shapes {
        for k in a.step_counts() {
            for &n in &a.cells {
                rows.push(one(a, &base, shape, n, k)?);
            }
        }
    }
    let signed = |r: &Row| {
        let e = r.summary.errors.as_ref()?;
        e.deflection_signed.or(e.period_rel)
    };
    // the reference: the finest run of the first shape (hexahedra by default)
    let finest = rows
        .iter()
        .filter(|r| Some(&r.shape) == a.shapes.first())
        .max_by_key(|r| r.summary.dofs);
    if let Some(best) = finest.and_then(signed) {
        for r in rows.iter_mut() {
            if let Some(v) = signed(r) {
                r.error_vs_finest = ((1.0 + v) - (1.0 + best)).abs() / (1.0 + best).abs();
            }
        }
    }
    let self_convergence = rows.iter().any(|r| r.error_vs_finest.is_finite());
    fem::study::write(
        &a.out,
        HEADER,
        &rows,
        line,
        |r| {
            let s = &r.summary;
            let series = match r.steps {
                Some(k) => format!("{} {k} steps", r.shape),
                None => r.shape.clone(),
            };
            let p = Point::new(series, s.h, s.dofs, s.wall_s).error("error", r.error);
            match self_convergence {
                true => p.error("error_vs_finest", r.error_vs_finest),
                false => p,
            }
        },
        &peers,
    )?;
    Ok(rows)
}

/// The columns of `study.csv`.
const HEADER: &str = "shape,cells,h,dofs,steps,newton_iterations,cutbacks,wall_s,assembly_s,factor_s,solve_s,max_volume_change,error,error_vs_finest,stress_rel,deflection_rel,deflection_signed,radius_rel,outer_radius_rel,axial_stress_rel";

fn line(r: &Row) -> String {
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.6e}")).unwrap_or_default();
    let s = &r.summary;
    let e = s.errors.clone().unwrap_or_default();
    format!(
        "{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.3e},{:.6e},{:.6e},{},{},{},{},{},{}",
        r.shape,
        r.cells,
        s.h,
        s.dofs,
        s.steps,
        s.newton_iterations,
        s.cutbacks,
        s.wall_s,
        s.assembly_s,
        s.factor_s,
        s.solve_s,
        s.max_volume_change,
        r.error,
        r.error_vs_finest,
        opt(e.stress_rel),
        opt(e.deflection_rel),
        opt(e.deflection_signed),
        opt(e.radius_rel),
        opt(e.outer_radius_rel),
        opt(e.axial_stress_rel),
    )
}
