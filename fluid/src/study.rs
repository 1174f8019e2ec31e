//! Error against mesh size, DOFs and run time (the user's request; paper Figures 9–10):
//! one run per (shape, cells, angle), a CSV row each, and the log–log plots of
//! [`fem::study`] (`h`: the largest cell diameter).

use crate::run::{run, Summary};
use crate::scene::Scene;
use fem::study::Point;
use fem::Error;
use wire::cli::StudyArgs;

pub struct Row {
    pub shape: String,
    pub cells: usize,
    pub angle: f64,
    /// `scene.steps` where the study sweeps it
    pub steps: Option<usize>,
    pub summary: Summary,
}

/// Run the sweep `a` at every skew angle of `angles` (and every number of steps where
/// `--steps` is given) and write `study.csv` and the plots into `a.out`.
pub fn study(a: &StudyArgs, angles: &[f64]) -> Result<Vec<Row>, Error> {
    fem::study::create(&a.out)?;
    // the peers' file read first: a bad one is named before the runs
    let peers = fem::study::peers(a.peers.as_deref(), &["eps_v", "eps_p"])?;
    let mut rows = Vec::new();
    let runs = a.shapes.iter().flat_map(|shape| {
        angles.iter().flat_map(move |&angle| {
            a.step_counts()
                .into_iter()
                .flat_map(move |k| a.cells.iter().map(move |&n| (shape, angle, k, n)))
        })
    });
    for (shape, angle, steps, n) in runs {
        let mut own = vec![
            ("fluid.mesh.shape", format!("\"{shape}\"")),
            ("fluid.mesh.cells", n.to_string()),
            ("fluid.output.vtu", "false".to_string()),
        ];
        if angles.len() > 1 || angle != 0.0 {
            own.push(("fluid.mesh.generator", "\"skewed\"".to_string()));
            own.push(("fluid.mesh.angle", angle.to_string()));
        }
        let scene = Scene::read(&a.scene, &a.sets_with(&own, steps))?;
        let summary = run(&scene, None)
            .map_err(|e| e.context(format!("{shape} cells={n} angle={angle} steps={steps:?}")))?;
        let err = summary
            .errors
            .map(|e| format!("eps_v {:.3e} eps_p {:.3e}", e.eps_v, e.eps_p))
            .unwrap_or_default();
        eprintln!(
            "[study] {shape} cells {n} angle {angle}: {} DOFs, {:.2} s, {err}",
            summary.dofs, summary.wall_s
        );
        rows.push(Row {
            shape: shape.clone(),
            cells: n,
            angle,
            steps,
            summary,
        });
    }
    fem::study::write(
        &a.out,
        HEADER,
        &rows,
        line,
        |r| {
            let (s, e) = (&r.summary, r.summary.errors.unwrap_or_default());
            let mut series = match angles.len() {
                1 => r.shape.clone(),
                _ => format!("{} {}°", r.shape, r.angle),
            };
            if let Some(k) = r.steps {
                series.push_str(&format!(" {k} steps"));
            }
            Point::new(series, s.h, s.dofs, s.wall_s)
                .error("eps_v", e.eps_v)
                .error("eps_p", e.eps_p)
        },
        &peers,
    )?;
    Ok(rows)
}

/// The columns of `study.csv`.
const HEADER: &str = "shape,cells,angle_deg,h,dofs,steps,newton_iterations,factorizations,wall_s,assembly_s,linear_solve_s,factor_s,solve_s,us_per_dof_step,eps_v,eps_p,l2_v,l2_p";

fn line(r: &Row) -> String {
    let s = &r.summary;
    let e = s.errors.unwrap_or_default();
    format!(
        "{},{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.6e},{:.6e},{:.6e},{:.6e}",
        r.shape,
        r.cells,
        r.angle,
        s.h,
        s.dofs,
        s.steps,
        s.newton_iterations,
        s.factorizations,
        s.wall_s,
        s.assembly_s,
        s.linear_solve_s,
        s.factor_s,
        s.solve_s,
        s.us_per_dof_step,
        e.eps_v,
        e.eps_p,
        e.l2_v,
        e.l2_p
    )
}
