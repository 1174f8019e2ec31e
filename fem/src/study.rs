//! What every process's study shares: one run per mesh (and shape, angle, ...), a CSV row
//! each, and the log–log plots of error against mesh size `h`, against DOFs and against
//! run time, and of run time against DOFs (the user's request; the paper's Figures 9–10
//! and 15–16). `h` is one definition everywhere: [`crate::Mesh::diameter`], the largest
//! cell diameter. Another package's runs of the same problem (`--peers`, [`read_peers`])
//! go on the plots of DOFs and run time beside ours.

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

/// Another package's runs for the plots, from a CSV: a header line naming `dofs`,
/// `wall_s` and at least one of the study's `errors` (in the study's order; an error the
/// file lacks is left off its points), and where present `package`, `element`, `cell`
/// (the series' name) and `steps` (named too where the file has several). A peer's mesh
/// size is its own definition, so its points go on the plots of DOFs and run time only.
pub fn read_peers(path: &Path, errors: &[&str]) -> Result<Vec<Point>, Error> {
    let text = crate::io::read_text(path)?;
    let what = format!(
        "a header line naming dofs, wall_s and any of {}, then one run per line",
        errors.join(", ")
    );
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, head)) = lines.next() else {
        return Err(Error::new(format!("{}: empty ({what})", path.display())));
    };
    let cols: Vec<&str> = head.split(',').map(str::trim).collect();
    let at = |name: &str| cols.iter().position(|c| *c == name);
    let need = |name: &str| {
        at(name).ok_or_else(|| {
            Error::new(format!(
                "{}: no column {name:?} in the header ({}; allowed: {what})",
                path.display(),
                cols.join(",")
            ))
        })
    };
    let (dofs, wall) = (need("dofs")?, need("wall_s")?);
    let error_cols: Vec<Option<usize>> = errors.iter().map(|e| at(e)).collect();
    if error_cols.iter().all(Option::is_none) {
        return Err(Error::new(format!(
            "{}: none of the study's errors ({}) among the columns {}",
            path.display(),
            errors.join(", "),
            cols.join(",")
        )));
    }
    let labels: Vec<usize> = ["package", "element", "cell"]
        .iter()
        .filter_map(|c| at(c))
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines {
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != cols.len() {
            return Err(Error::new(format!(
                "{}: line {}: {} fields, the header names {}",
                path.display(),
                i + 1,
                f.len(),
                cols.len()
            )));
        }
        let number = |j: usize| {
            f[j].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .ok_or_else(|| {
                    Error::new(format!(
                        "{}: line {}: {} = {:?}: allowed a finite number, not negative",
                        path.display(),
                        i + 1,
                        cols[j],
                        f[j]
                    ))
                })
        };
        let name = labels.iter().map(|&j| f[j]).collect::<Vec<_>>().join(" ");
        let steps = at("steps").map(|j| f[j].to_string());
        let mut p = Point::new(name, f64::NAN, number(dofs)? as usize, number(wall)?);
        for (e, j) in errors.iter().zip(&error_cols) {
            p = p.error(e, j.map(number).transpose()?.unwrap_or(f64::NAN));
        }
        rows.push((p, steps));
    }
    if rows.is_empty() {
        return Err(Error::new(format!(
            "{}: a header and no runs ({what})",
            path.display()
        )));
    }
    let several_steps = rows.iter().any(|(_, k)| *k != rows[0].1);
    Ok(rows
        .into_iter()
        .map(|(mut p, k)| {
            if p.series.is_empty() {
                p.series = "peer".into();
            }
            if let (true, Some(k)) = (several_steps, k) {
                p.series.push_str(&format!(" {k} steps"));
            }
            p
        })
        .collect())
}

/// The peers of a study's `--peers` file ([`read_peers`]), or none without one.
pub fn peers(path: Option<&Path>, errors: &[&str]) -> Result<Vec<Point>, Error> {
    path.map_or(Ok(Vec::new()), |p| read_peers(p, errors))
}

/// Write `study.csv` (the `header`, comma-separated column names, and the `line` of
/// each run) and the plots `error_vs_spacing.svg`, `error_vs_dofs.svg`,
/// `time_vs_dofs.svg`, `error_vs_time.svg` of each run's `point` into `out`, with the
/// `peers`' points ([`read_peers`]) beside them.
pub fn write<R>(
    out: &Path,
    header: &str,
    runs: &[R],
    line: impl Fn(&R) -> String,
    point: impl Fn(&R) -> Point,
    peers: &[Point],
) -> Result<(), Error> {
    let mut csv = format!("{header}\n");
    for r in runs {
        csv.push_str(&line(r));
        csv.push('\n');
    }
    crate::io::write_atomic(&out.join("study.csv"), csv.as_bytes())?;
    let points: Vec<Point> = runs
        .iter()
        .map(point)
        .chain(peers.iter().cloned())
        .collect();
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
    // a series with nothing to draw on log axes (a peer's on the plot against h) is left
    // out
    let series = |f: &dyn Fn(&Point) -> Option<(f64, f64)>, label: &dyn Fn(&str) -> String| {
        names
            .iter()
            .map(|name| Series {
                name: label(name),
                points: points
                    .iter()
                    .filter(|p| p.series == *name)
                    .filter_map(f)
                    .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
                    .collect(),
                style: Default::default(),
            })
            .filter(|s| !s.points.is_empty())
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

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("fem-study-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// A peer's runs (the layout of ../shared/peers/beltrami/results.csv) go on the plots
    /// of DOFs and run time under their package, element and cell; a file naming
    /// several step counts names them too; each bad file is named with what is wrong.
    #[test]
    fn peers_are_read_and_plotted_and_bad_files_named() {
        let good = file(
            "good.csv",
            "package,element,cell,N,dofs,steps,wall_s,eps_v,eps_p\n\
             dolfinx,Q2-Q1,hex,4,2312,100,7.9,5.84e-4,7.1e-2\n\
             dolfinx,Q2-Q1,hex,8,15468,100,83.8,6.05e-5,1.73e-2\n\
             \n\
             dolfinx,Q2-Q1,hex,8,15468,200,167.9,4.96e-5,1.65e-2\n",
        );
        let peers = read_peers(&good, &["eps_v", "eps_p", "l2_v"]).unwrap();
        assert_eq!(peers.len(), 3);
        assert_eq!(peers[1].series, "dolfinx Q2-Q1 hex 100 steps");
        assert_eq!(peers[2].series, "dolfinx Q2-Q1 hex 200 steps");
        assert_eq!((peers[1].dofs, peers[1].wall_s), (15468, 83.8));
        assert_eq!(peers[1].errors[0], ("eps_v".to_string(), 6.05e-5));
        assert!(peers[1].errors[2].1.is_nan() && peers[1].h.is_nan());
        let one_steps = file("one.csv", "dofs,wall_s,eps_v\n100,1.0,1e-3\n800,4.0,2e-4\n");
        let p = read_peers(&one_steps, &["eps_v"]).unwrap();
        assert_eq!(p[0].series, "peer");
        // on the plots: ours and the peer's, the peer left off the plot against h
        let out = std::env::temp_dir().join(format!("fem-study-out-{}", std::process::id()));
        create(&out).unwrap();
        let runs = [(0.5, 300usize, 0.2, 1e-3), (0.25, 2000, 1.5, 1.3e-4)];
        let point = |r: &(f64, usize, f64, f64)| {
            Point::new("ours", r.0, r.1, r.2)
                .error("eps_v", r.3)
                .error("eps_p", 10.0 * r.3)
        };
        let peers = read_peers(&good, &["eps_v", "eps_p"]).unwrap();
        write(
            &out,
            "h,dofs",
            &runs,
            |r| format!("{},{}", r.0, r.1),
            point,
            &peers,
        )
        .unwrap();
        let svg = |n: &str| std::fs::read_to_string(out.join(n)).unwrap();
        assert!(svg("error_vs_time.svg").contains("dolfinx Q2-Q1 hex 200 steps eps_v"));
        assert!(svg("time_vs_dofs.svg").contains("dolfinx Q2-Q1 hex 100 steps"));
        assert_eq!(svg("error_vs_time.svg").matches("<polyline").count(), 6);
        assert_eq!(svg("error_vs_spacing.svg").matches("<polyline").count(), 2);
        for (name, text, expect) in [
            (
                "empty.csv",
                "\n",
                "empty (a header line naming dofs, wall_s",
            ),
            ("nowall.csv", "dofs,eps_v\n1,2\n", "no column \"wall_s\""),
            (
                "noerr.csv",
                "dofs,wall_s,l2\n1,2,3\n",
                "none of the study's errors (eps_v)",
            ),
            (
                "short.csv",
                "dofs,wall_s,eps_v\n1,2\n",
                "line 2: 2 fields, the header names 3",
            ),
            (
                "nan.csv",
                "dofs,wall_s,eps_v\n1,2,3\n4,abc,5\n",
                "line 3: wall_s = \"abc\"",
            ),
            (
                "neg.csv",
                "dofs,wall_s,eps_v\n1,2,-3\n",
                "eps_v = \"-3\": allowed a finite",
            ),
            ("none.csv", "dofs,wall_s,eps_v\n", "a header and no runs"),
        ] {
            let e = read_peers(&file(name, text), &["eps_v"])
                .unwrap_err()
                .to_string();
            assert!(e.contains(expect) && e.contains(name), "{name}: {e}");
        }
        let e = read_peers(Path::new("/nonexistent/peers.csv"), &["eps_v"]).unwrap_err();
        assert!(e.to_string().contains("cannot read"), "{e}");
    }
}
