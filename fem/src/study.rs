//! What every process's study shares: one run per mesh (and shape, angle, ...), a CSV row
//! each, and the log–log plots of error against mesh size `h`, against DOFs and against
//! run time, and of run time against DOFs (the user's request; the paper's Figures 9–10
//! and 15–16). `h` is one definition everywhere: [`crate::Mesh::diameter`], the largest
//! cell diameter.

use crate::plot::{loglog, Series};
use crate::Error;
use std::path::Path;

/// One run of a study.
#[derive(Clone, Debug)]
pub struct Point {
    /// the series it belongs to (shape, angle, ...)
    pub series: String,
    pub h: f64,
    pub dofs: usize,
    pub wall_s: f64,
    /// the errors of the run, by name (the same names in every point)
    pub errors: Vec<(String, f64)>,
}

impl Point {
    /// A run of `series` on a mesh of size `h` with `dofs` unknowns, taking `wall_s`
    /// seconds, with no errors yet ([`Point::error`]).
    pub fn new(series: impl Into<String>, h: f64, dofs: usize, wall_s: f64) -> Point {
        Point {
            series: series.into(),
            h,
            dofs,
            wall_s,
            errors: Vec::new(),
        }
    }

    /// With the error `name` of the run.
    pub fn error(mut self, name: &str, value: f64) -> Point {
        self.errors.push((name.to_string(), value));
        self
    }
}

/// Create the study's output directory.
pub fn create(out: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(out)
        .map_err(|e| Error::new(format!("{}: cannot create: {e}", out.display())))
}

/// Write `study.csv` (the `header`, comma-separated column names, and the `line` of
/// each run) and the plots `error_vs_spacing.svg`, `error_vs_dofs.svg`,
/// `time_vs_dofs.svg`, `error_vs_time.svg` of each run's `point` into `out`.
pub fn write<R>(
    out: &Path,
    header: &str,
    runs: &[R],
    line: impl Fn(&R) -> String,
    point: impl Fn(&R) -> Point,
) -> Result<(), Error> {
    let mut csv = format!("{header}\n");
    for r in runs {
        csv.push_str(&line(r));
        csv.push('\n');
    }
    crate::io::write_atomic(&out.join("study.csv"), csv.as_bytes())?;
    let points: Vec<Point> = runs.iter().map(point).collect();
    let points = &points[..];
    let mut names: Vec<&str> = Vec::new();
    for p in points {
        if !names.contains(&p.series.as_str()) {
            names.push(&p.series);
        }
    }
    let errors: Vec<&str> = points
        .first()
        .map(|p| p.errors.iter().map(|(n, _)| n.as_str()).collect())
        .unwrap_or_default();
    let series = |f: &dyn Fn(&Point) -> Option<(f64, f64)>, label: &dyn Fn(&str) -> String| {
        names
            .iter()
            .map(|name| Series {
                name: label(name),
                points: points
                    .iter()
                    .filter(|p| p.series == *name)
                    .filter_map(f)
                    .collect(),
                style: Default::default(),
            })
            .collect::<Vec<_>>()
    };
    let each_error = |x: &dyn Fn(&Point) -> f64| {
        let mut v = Vec::new();
        for (k, e) in errors.iter().enumerate() {
            v.extend(series(
                &|p| p.errors.get(k).map(|(_, y)| (x(p), *y)),
                &|name| format!("{name} {e}"),
            ));
        }
        v
    };
    let plots = [
        (
            "error_vs_spacing.svg",
            loglog(
                "Error against element size",
                "h (largest cell diameter)",
                "error",
                &each_error(&|p| p.h),
            ),
        ),
        (
            "error_vs_dofs.svg",
            loglog(
                "Error against degrees of freedom",
                "DOFs",
                "error",
                &each_error(&|p| p.dofs as f64),
            ),
        ),
        (
            "time_vs_dofs.svg",
            loglog(
                "Run time against degrees of freedom",
                "DOFs",
                "wall time [s]",
                &series(&|p| Some((p.dofs as f64, p.wall_s)), &|n| n.to_string()),
            ),
        ),
        (
            "error_vs_time.svg",
            loglog(
                "Error against run time",
                "wall time [s]",
                "error",
                &each_error(&|p| p.wall_s),
            ),
        ),
    ];
    for (name, svg) in plots {
        crate::io::write_atomic(&out.join(name), svg.as_bytes())?;
    }
    Ok(())
}
