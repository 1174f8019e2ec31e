//! Time series of a fluid run, one row per committed step (`[fluid.history]`):
//!
//! ```toml
//! [fluid.history]
//! boundaries = ["inlet", "outlet"]     # regions: flow, mean pressure, area, force
//! probes = [[0.0, 0.0, 2.0]]           # points: pressure and velocity
//! wall_shear_stress = ["wall"]         # the VTU's point field wall_shear_stress
//! wss_average = [0.75, 1.5]            # TAWSS and OSI over this window (a cardiac cycle)
//! ```
//!
//! `boundaries.csv`: `step, t, volume` (the fluid domain's volume, ∫_Ω dx on the current
//! mesh — on a moving mesh its change is the net inflow, eq. 6 with the grid velocity of
//! eq. 39), then per region `R`: `R.flow` = ∫_R v·n dΓ (n outward: positive out of the
//! domain), `R.pressure` = ∫_R p dΓ / ∫_R dΓ (the discontinuous P1 pressure of the cell
//! behind each facet), `R.area` = ∫_R dΓ, and `R.fx, R.fy, R.fz`: the consistent force
//! the fluid exerts on the region (minus the residual of the volume terms at the
//! region's velocity nodes, applied tractions taken back out: the residual tested with
//! the region's velocity basis, not a surface integral of reconstructed gradients), and
//! `R.mx, R.my, R.mz`: the moment of those nodal forces about the origin, `Σ x_i × F_i`
//! (about a point c: `M − c × F`).
//! Nodes a region shares with another (a rim of an inflow, a symmetry plane) count in
//! both and carry both regions' reactions, so the forces of adjacent regions do not add
//! up to their union's.
//!
//! `probes.csv`: `step, t`, then per probe `i` (from 0): `i.x, i.y, i.z` (where the probe
//! is now), `i.p` (pressure: the P1 pressures of the cells around the node at the node,
//! averaged, as in the VTU), `i.vx, i.vy, i.vz`. A probe is the mesh node nearest to its
//! point in the reference mesh, chosen once and followed as the mesh moves (ALE); the
//! summary's log names the node and its distance from the point asked for.
//!
//! At the end of a run `boundaries-flow.svg` and `boundaries-pressure.svg` draw each
//! region's flow and mean pressure against time.
//!
//! `windkessel.csv` (with `[[fluid.windkessel]]` outlets): `step, t`, then per outlet
//! region `R`: `R.flow` (Q out), `R.pressure` (P = R_p Q + P_c, the traction's), `R.pc`
//! (the capacitor's pressure) and `R.volume` (C P_c, the volume the capacitor holds).
//!
//! The rows are appended and flushed at every commit, so a run that stops keeps the steps
//! it made.
//!
//! `wss_average = [t0, t1]` (with `wall_shear_stress`): over the steps that end in
//! `(t0, t1]`, with each step's wall shear stress `τ` held over the step (the backward
//! Euler rectangle; a step that straddles `t0` or `t1` counts with its part inside), the time-averaged wall shear stress `TAWSS = (1/T) ∫ |τ| dt`, the
//! mean vector `τ̄ = (1/T) ∫ τ dt` and the oscillatory shear index
//! `OSI = ½ (1 − |∫ τ dt| / ∫ |τ| dt)` (0 for a shear of fixed direction, ½ for a purely
//! oscillating one) at every wall node; written once the window is over to
//! `wss-average.vtu` (point fields `tawss`, `osi`, `wss_mean`, zero off the walls; on the
//! mesh of the window's end) and summarised in `summary.json` (`wss_average`).

use crate::solver::FluidSolver;
use fem::Error;
use serde::Deserialize;
use std::path::Path;

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HistorySpec {
    /// boundary regions whose flow, mean pressure, area and force are written
    #[serde(default)]
    pub boundaries: Vec<String>,
    /// points whose pressure and velocity are written
    #[serde(default)]
    pub probes: Vec<[f64; 3]>,
    /// wall regions whose wall shear stress goes into the VTU as the point field
    /// `wall_shear_stress` ([`FluidSolver::wall_shear_stress`]; zero off these regions)
    #[serde(default)]
    pub wall_shear_stress: Vec<String>,
    /// `[t0, t1]`: TAWSS and OSI of the wall shear stress over the steps ending in
    /// `(t0, t1]` (`wss-average.vtu`)
    #[serde(default)]
    pub wss_average: Option<[f64; 2]>,
}

/// The time average of the wall shear stress over a window, node by node.
#[derive(Clone, Debug)]
struct WssAverage {
    window: [f64; 2],
    /// ∫ τ dt and ∫ |τ| dt per mesh node
    integral: Vec<[f64; 3]>,
    magnitude: Vec<f64>,
    /// wall nodes
    wall: Vec<bool>,
    duration: f64,
    /// the steps averaged
    steps: usize,
    /// the time of the last step recorded
    last_t: f64,
    summary: Option<WssSummary>,
}

impl WssAverage {
    /// The average over `window` of the wall regions of `spec`, from the solver's time.
    fn new(
        window: [f64; 2],
        spec: &HistorySpec,
        solver: &FluidSolver,
    ) -> Result<WssAverage, Error> {
        if spec.wall_shear_stress.is_empty() {
            return Err(Error::new(
                "fluid.history.wss_average: needs the wall regions in fluid.history.wall_shear_stress",
            ));
        }
        let w = window;
        if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
            return Err(Error::new(format!(
                "fluid.history.wss_average = {w:?}: allowed [t0, t1] with t0 < t1, finite"
            )));
        }
        let nn = solver.mesh.nodes.len();
        let mut wall = vec![false; nn];
        for r in &spec.wall_shear_stress {
            for f in solver.mesh.facets_of(r)? {
                for n in solver.mesh.facet_node_ids(&f) {
                    wall[n] = true;
                }
            }
        }
        Ok(WssAverage {
            window,
            integral: vec![[0.0; 3]; nn],
            magnitude: vec![0.0; nn],
            wall,
            duration: 0.0,
            steps: 0,
            last_t: solver.t,
            summary: None,
        })
    }
}

/// What `summary.json` says of the time-averaged wall shear stress.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct WssSummary {
    pub t0: f64,
    pub t1: f64,
    /// the steps' total length in the window
    pub duration: f64,
    pub steps: usize,
    pub wall_nodes: usize,
    pub tawss_mean: f64,
    pub tawss_max: f64,
    pub osi_mean: f64,
    pub osi_max: f64,
}

/// The quantities of one boundary region at the current state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundaryQuantities {
    /// ∫ v·n dΓ, n outward
    pub flow: f64,
    /// ∫ p dΓ / ∫ dΓ
    pub pressure: f64,
    /// ∫ dΓ
    pub area: f64,
    /// the consistent force of the fluid on the region
    pub force: [f64; 3],
    /// the moment of those nodal forces about the origin, `Σ x_i × F_i`
    pub moment: [f64; 3],
}

/// The open history files of a run.
pub struct History {
    spec: HistorySpec,
    /// the mesh node of each probe and the cells around it
    probe_nodes: Vec<(usize, Vec<usize>)>,
    boundaries: Option<fem::io::CsvLog>,
    probes: Option<fem::io::CsvLog>,
    windkessel: Option<fem::io::CsvLog>,
    average: Option<WssAverage>,
    dir: Option<std::path::PathBuf>,
    /// per recorded step: t, then each boundary region's flow and mean pressure (for the
    /// plots)
    rows: Vec<(f64, Vec<(f64, f64)>)>,
}

impl History {
    /// Check the spec against the solver's mesh and, with a directory, create the files
    /// with their header rows.
    pub fn new(
        spec: &HistorySpec,
        solver: &FluidSolver,
        dir: Option<&Path>,
    ) -> Result<History, Error> {
        for (key, regions) in [
            ("boundaries", &spec.boundaries),
            ("wall_shear_stress", &spec.wall_shear_stress),
        ] {
            for r in regions {
                solver
                    .mesh
                    .facets_of(r)
                    .map_err(|e| Error::new(format!("fluid.history.{key}: {}", e.0)))?;
            }
        }
        if !spec.wall_shear_stress.is_empty() && solver.mesh.shape == fem::CellShape::Tet {
            return Err(Error::new(
                "fluid.history.wall_shear_stress: not on tetrahedra (the P2 functions of a triangular facet's vertices integrate to zero over it); use hexahedra",
            ));
        }
        let average = spec
            .wss_average
            .map(|w| WssAverage::new(w, spec, solver))
            .transpose()?;
        let mut probe_nodes = Vec::new();
        for (i, p) in spec.probes.iter().enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(Error::new(format!(
                    "fluid.history.probes[{i}] = {p:?}: coordinates must be finite"
                )));
            }
            let node = nearest_node(&solver.mesh.nodes, *p);
            let mesh = &solver.mesh;
            let cells = (0..mesh.num_cells())
                .filter(|&c| mesh.cell_nodes(c).contains(&node))
                .collect();
            probe_nodes.push((node, cells));
        }
        let create = |name: &str, header: String| -> Result<_, Error> {
            dir.map(|d| fem::io::CsvLog::create(d, name, &header))
                .transpose()
        };
        let mut bh = String::from("step,t,volume");
        for r in &spec.boundaries {
            for q in [
                "flow", "pressure", "area", "fx", "fy", "fz", "mx", "my", "mz",
            ] {
                bh.push_str(&format!(",{r}.{q}"));
            }
        }
        let mut ph = String::from("step,t");
        for i in 0..spec.probes.len() {
            for q in ["x", "y", "z", "p", "vx", "vy", "vz"] {
                ph.push_str(&format!(",{i}.{q}"));
            }
        }
        let boundaries = create("boundaries.csv", bh)?;
        let outlets = solver.windkessel_regions();
        let windkessel = if outlets.is_empty() {
            None
        } else {
            let mut wh = String::from("step,t");
            for r in &outlets {
                for q in ["flow", "pressure", "pc", "volume"] {
                    wh.push_str(&format!(",{r}.{q}"));
                }
            }
            create("windkessel.csv", wh)?
        };
        let probes = if spec.probes.is_empty() {
            None
        } else {
            create("probes.csv", ph)?
        };
        Ok(History {
            spec: spec.clone(),
            probe_nodes,
            boundaries,
            probes,
            windkessel,
            average,
            dir: dir.map(Path::to_path_buf),
            rows: Vec::new(),
        })
    }

    /// Draw the boundary regions' flow and mean pressure against time
    /// (`boundaries-flow.svg`, `boundaries-pressure.svg`; at the end of a run).
    pub fn plot(&self) -> Result<(), Error> {
        let Some(d) = &self.dir else { return Ok(()) };
        if self.rows.is_empty() {
            return Ok(());
        }
        for (file, what, pick) in [
            ("boundaries-flow.svg", "flow ∫ v·n dΓ (n outward)", 0),
            ("boundaries-pressure.svg", "mean pressure", 1),
        ] {
            let series: Vec<fem::plot::Series> = self
                .spec
                .boundaries
                .iter()
                .enumerate()
                .map(|(k, r)| fem::plot::Series {
                    name: r.clone(),
                    points: self
                        .rows
                        .iter()
                        .map(|(t, q)| (*t, if pick == 0 { q[k].0 } else { q[k].1 }))
                        .collect(),
                    style: fem::plot::Style::Line,
                })
                .collect();
            let svg = fem::plot::linear(&format!("boundaries: {what}"), "t", what, &series);
            let path = d.join(file);
            std::fs::write(&path, svg)
                .map_err(|e| Error::new(format!("{}: cannot write: {e}", path.display())))?;
        }
        Ok(())
    }

    /// A `wss_average` window the run did not reach the end of (a warning for the
    /// console: no `wss-average.vtu` is written).
    pub fn unfinished_window(&self, t: f64) -> Option<String> {
        let a = self.average.as_ref()?;
        a.summary.is_none().then(|| {
            format!(
                "fluid.history.wss_average = {:?}: the run ended at t = {t} before the window did; no wss-average.vtu written",
                a.window
            )
        })
    }

    /// The time-averaged wall shear stress once its window is over.
    pub fn wss_summary(&self) -> Option<WssSummary> {
        self.average.as_ref().and_then(|a| a.summary)
    }

    /// Add the step that ended at `solver.t` to the wall shear stress's time average,
    /// and write the average when the window is over.
    fn average(&mut self, solver: &mut FluidSolver) -> Result<(), Error> {
        let Some(a) = self.average.as_mut() else {
            return Ok(());
        };
        let t = solver.t;
        let start = a.last_t;
        a.last_t = t;
        let eps = 1e-9 * (t - start).abs().max(f64::MIN_POSITIVE);
        let [t0, t1] = a.window;
        // the part of the step (start, t] inside the window (all of it when the window
        // ends on step ends)
        let dt = t.min(t1) - start.max(t0);
        if a.summary.is_some() || dt <= eps {
            return Ok(());
        }
        for (n, tau) in solver.wall_shear_stress_of(&self.spec.wall_shear_stress)? {
            for k in 0..3 {
                a.integral[n][k] += tau[k] * dt;
            }
            a.magnitude[n] += (tau[0] * tau[0] + tau[1] * tau[1] + tau[2] * tau[2]).sqrt() * dt;
        }
        a.duration += dt;
        a.steps += 1;
        if t < t1 - eps {
            return Ok(());
        }
        // the window is over: TAWSS, OSI and the mean vector at the wall nodes
        let nn = a.magnitude.len();
        let (mut tawss, mut osi, mut mean) = (vec![0.0; nn], vec![0.0; nn], vec![0.0; 3 * nn]);
        let (mut sum_t, mut max_t, mut sum_o, mut max_o, mut count) = (0.0, 0.0f64, 0.0, 0.0f64, 0);
        for n in (0..nn).filter(|&n| a.wall[n]) {
            let m = a.magnitude[n];
            let v = a.integral[n];
            tawss[n] = m / a.duration;
            for k in 0..3 {
                mean[3 * n + k] = v[k] / a.duration;
            }
            let net = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            osi[n] = if m > 0.0 { 0.5 * (1.0 - net / m) } else { 0.0 };
            sum_t += tawss[n];
            max_t = max_t.max(tawss[n]);
            sum_o += osi[n];
            max_o = max_o.max(osi[n]);
            count += 1;
        }
        a.summary = Some(WssSummary {
            t0,
            t1,
            duration: a.duration,
            steps: a.steps,
            wall_nodes: count,
            tawss_mean: sum_t / count.max(1) as f64,
            tawss_max: max_t,
            osi_mean: sum_o / count.max(1) as f64,
            osi_max: max_o,
        });
        if let Some(d) = &self.dir {
            use fem::io::vtu::{write_fields, Field};
            let fields = [
                Field {
                    name: "tawss",
                    ncomp: 1,
                    values: &tawss,
                },
                Field {
                    name: "osi",
                    ncomp: 1,
                    values: &osi,
                },
                Field {
                    name: "wss_mean",
                    ncomp: 3,
                    values: &mean,
                },
            ];
            let binary = fem::io::vtu::Encoding::default();
            write_fields(
                &d.join("wss-average.vtu"),
                &solver.mesh,
                &fields,
                &[],
                binary,
            )?;
        }
        Ok(())
    }

    /// The mesh node of each probe and its distance from the point asked for.
    pub fn probes(&self, solver: &FluidSolver) -> Vec<(usize, f64)> {
        self.probe_nodes
            .iter()
            .zip(&self.spec.probes)
            .map(|((n, _), p)| (*n, dist(solver.mesh.nodes[*n], *p)))
            .collect()
    }

    /// The time average's sums into a checkpoint (the files are the run's output), and
    /// its summary where the window has closed (`wss-average.vtu` is the earlier run's).
    pub fn save_state(&self, c: &mut wire::checkpoint::Checkpoint) {
        if let Some(a) = &self.average {
            c.put(
                "wss_integral",
                &a.integral.iter().flatten().copied().collect::<Vec<_>>(),
            );
            c.put("wss_magnitude", &a.magnitude);
            c.put("wss_sums", &[a.duration, a.steps as f64, a.last_t]);
            if let Some(s) = &a.summary {
                c.put(
                    "wss_summary",
                    &[
                        s.t0,
                        s.t1,
                        s.duration,
                        s.steps as f64,
                        s.wall_nodes as f64,
                        s.tawss_mean,
                        s.tawss_max,
                        s.osi_mean,
                        s.osi_max,
                    ],
                );
            }
        }
    }

    /// The time average's sums from a checkpoint.
    pub fn restore_state(&mut self, c: &wire::checkpoint::Checkpoint) -> Result<(), Error> {
        if let Some(a) = &mut self.average {
            let n = a.magnitude.len();
            let v = c.get("wss_integral", Some(3 * n))?;
            a.integral = v.chunks(3).map(|x| [x[0], x[1], x[2]]).collect();
            c.get_into("wss_magnitude", &mut a.magnitude)?;
            let s = c.get("wss_sums", Some(3))?;
            (a.duration, a.steps, a.last_t) = (s[0], s[1] as usize, s[2]);
            if let Ok(s) = c.get("wss_summary", Some(9)) {
                a.summary = Some(WssSummary {
                    t0: s[0],
                    t1: s[1],
                    duration: s[2],
                    steps: s[3] as usize,
                    wall_nodes: s[4] as usize,
                    tawss_mean: s[5],
                    tawss_max: s[6],
                    osi_mean: s[7],
                    osi_max: s[8],
                });
            }
        }
        Ok(())
    }

    /// Append the rows of committed step `step` (and add it to the wall shear stress's
    /// time average).
    pub fn record(&mut self, step: usize, solver: &mut FluidSolver) -> Result<(), Error> {
        self.average(solver)?;
        let t = solver.t;
        if let Some(f) = &mut self.boundaries {
            let mut row = format!("{step},{t:.10e},{:.15e}", solver.volume()?);
            let quantities = solver.boundary_quantities(&self.spec.boundaries)?;
            self.rows
                .push((t, quantities.iter().map(|b| (b.flow, b.pressure)).collect()));
            for (r, b) in self.spec.boundaries.iter().zip(quantities) {
                for v in [
                    b.flow,
                    b.pressure,
                    b.area,
                    b.force[0],
                    b.force[1],
                    b.force[2],
                    b.moment[0],
                    b.moment[1],
                    b.moment[2],
                ] {
                    row.push_str(&format!(",{}", number(v, r)?));
                }
            }
            f.row(&row)?;
        }
        if let Some(f) = &mut self.windkessel {
            let mut row = format!("{step},{t:.10e}");
            for (r, v) in solver.windkessels()? {
                for q in v {
                    row.push_str(&format!(",{}", number(q, &format!("windkessel {r}"))?));
                }
            }
            f.row(&row)?;
        }
        if let Some(f) = &mut self.probes {
            let mut row = format!("{step},{t:.10e}");
            for (n, cells) in &self.probe_nodes {
                let x = solver.mesh.nodes[*n];
                let (p, v) = solver.node_state(*n, cells)?;
                for q in [x[0], x[1], x[2], p, v[0], v[1], v[2]] {
                    row.push_str(&format!(",{}", number(q, &format!("probe at node {n}"))?));
                }
            }
            f.row(&row)?;
        }
        Ok(())
    }
}

/// A finite value formatted for the CSV, or an error naming where it is not finite.
fn number(v: f64, what: &str) -> Result<String, Error> {
    if v.is_finite() {
        Ok(format!("{v:.10e}"))
    } else {
        Err(Error::new(format!(
            "history: {what}: value {v} is not finite"
        )))
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The node nearest to `p` (the first of equally near ones).
fn nearest_node(nodes: &[[f64; 3]], p: [f64; 3]) -> usize {
    let mut best = (0, f64::INFINITY);
    for (i, x) in nodes.iter().enumerate() {
        let d = dist(*x, p);
        if d < best.1 {
            best = (i, d);
        }
    }
    best.0
}
