//! Error against mesh size, DOFs and run time (the user's request; paper Figures 9–10):
//! one run per (shape, cells, angle), a CSV row each, and the log–log plots of
//! [`fem::study`] (`h`: the largest cell diameter).

use crate::run::{run, Summary};
use crate::scene::Scene;
use fem::study::Point;
use fem::Error;
use std::path::Path;

pub struct Row {
    pub shape: String,
    pub cells: usize,
    pub angle: f64,
    pub summary: Summary,
}

/// Run the sweep and write `study.csv` and the plots into `out`.
pub fn study(
    scene_path: &Path,
    sets: &[(String, String)],
    cells: &[usize],
    shapes: &[String],
    angles: &[f64],
    out: &Path,
) -> Result<Vec<Row>, Error> {
    fem::study::create(out)?;
    let mut rows = Vec::new();
    for shape in shapes {
        for &angle in angles {
            for &n in cells {
                let mut s = sets.to_vec();
                s.push(("fluid.mesh.shape".into(), format!("\"{shape}\"")));
                s.push(("fluid.mesh.cells".into(), n.to_string()));
                s.push(("fluid.output.vtu".into(), "false".into()));
                if angles.len() > 1 || angle != 0.0 {
                    s.push(("fluid.mesh.generator".into(), "\"skewed\"".into()));
                    s.push(("fluid.mesh.angle".into(), angle.to_string()));
                }
                let scene = Scene::read(scene_path, &s)?;
                let summary = run(&scene, None)
                    .map_err(|e| e.context(format!("{shape} cells={n} angle={angle}")))?;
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
                    summary,
                });
            }
        }
    }
    fem::study::write(out, HEADER, &rows, line, |r| {
        let (s, e) = (&r.summary, r.summary.errors.unwrap_or_default());
        let series = match angles.len() {
            1 => r.shape.clone(),
            _ => format!("{} {}°", r.shape, r.angle),
        };
        Point::new(series, s.h, s.dofs, s.wall_s)
            .error("eps_v", e.eps_v)
            .error("eps_p", e.eps_p)
    })?;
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
