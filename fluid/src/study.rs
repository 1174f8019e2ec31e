//! Error against mesh size, DOFs and run time (the user's request; paper Figures 9–10):
//! one run per (shape, cells, angle), a CSV row each, and log–log SVG plots.

use crate::scene::Scene;
use crate::solver::{run, Summary};
use fem::plot::{loglog, Series};
use fem::Error;
use std::fmt::Write as _;
use std::path::Path;

pub struct Row {
    pub shape: String,
    pub cells: usize,
    pub angle: f64,
    pub h: f64,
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
    std::fs::create_dir_all(out)
        .map_err(|e| Error::new(format!("{}: cannot create: {e}", out.display())))?;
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
                let h = (scene.fluid.mesh.max - scene.fluid.mesh.min) / n as f64;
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
                    h,
                    summary,
                });
            }
        }
    }
    let mut csv = String::from(
        "shape,cells,angle_deg,h,dofs,steps,newton_iterations,factorizations,wall_s,assembly_s,linear_solve_s,factor_s,solve_s,us_per_dof_step,eps_v,eps_p,l2_v,l2_p\n",
    );
    for r in &rows {
        let e = r.summary.errors.unwrap_or_default();
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.6e},{:.6e},{:.6e},{:.6e}",
            r.shape,
            r.cells,
            r.angle,
            r.h,
            r.summary.dofs,
            r.summary.steps,
            r.summary.newton_iterations,
            r.summary.factorizations,
            r.summary.wall_s,
            r.summary.assembly_s,
            r.summary.linear_solve_s,
            r.summary.factor_s,
            r.summary.solve_s,
            r.summary.us_per_dof_step,
            e.eps_v,
            e.eps_p,
            e.l2_v,
            e.l2_p
        );
    }
    fem::io::write_atomic(&out.join("study.csv"), csv.as_bytes())?;
    let series = |f: &dyn Fn(&Row) -> (f64, f64), what: &str| -> Vec<Series> {
        let mut v = Vec::new();
        for shape in shapes {
            for &angle in angles {
                let name = if angles.len() > 1 {
                    format!("{shape} {what} {angle}°")
                } else {
                    format!("{shape} {what}")
                };
                let points = rows
                    .iter()
                    .filter(|r| &r.shape == shape && r.angle == angle)
                    .map(f)
                    .collect();
                v.push(Series {
                    name,
                    points,
                    style: Default::default(),
                });
            }
        }
        v
    };
    let ev = |r: &Row| r.summary.errors.map_or(f64::NAN, |e| e.eps_v);
    let ep = |r: &Row| r.summary.errors.map_or(f64::NAN, |e| e.eps_p);
    let both = |fx: &dyn Fn(&Row) -> f64| {
        let mut s = series(&|r| (fx(r), ev(r)), "eps_v");
        s.extend(series(&|r| (fx(r), ep(r)), "eps_p"));
        s
    };
    let plots = [
        (
            "error_vs_spacing.svg",
            loglog("Error against nodal spacing", "h", "error", &both(&|r| r.h)),
        ),
        (
            "error_vs_dofs.svg",
            loglog(
                "Error against degrees of freedom",
                "DOFs",
                "error",
                &both(&|r| r.summary.dofs as f64),
            ),
        ),
        (
            "time_vs_dofs.svg",
            loglog(
                "Run time against degrees of freedom",
                "DOFs",
                "wall time [s]",
                &series(&|r| (r.summary.dofs as f64, r.summary.wall_s), "time"),
            ),
        ),
        (
            "error_vs_time.svg",
            loglog(
                "Velocity error against run time",
                "wall time [s]",
                "eps_v",
                &series(&|r| (r.summary.wall_s, ev(r)), "eps_v"),
            ),
        ),
    ];
    for (name, svg) in plots {
        fem::io::write_atomic(&out.join(name), svg.as_bytes())?;
    }
    Ok(rows)
}
