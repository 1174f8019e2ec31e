//! Time series of a fluid run, one row per committed step (`[fluid.history]`):
//!
//! ```toml
//! [fluid.history]
//! boundaries = ["inlet", "outlet"]     # regions: flow, mean pressure, area, force
//! probes = [[0.0, 0.0, 2.0]]           # points: pressure and velocity
//! wall_shear_stress = ["wall"]         # the VTU's point field wall_shear_stress
//! ```
//!
//! `boundaries.csv`: `step, t, volume` (the fluid domain's volume, ∫_Ω dx on the current
//! mesh — on a moving mesh its change is the net inflow, eq. 6 with the grid velocity of
//! eq. 39), then per region `R`: `R.flow` = ∫_R v·n dΓ (n outward: positive out of the
//! domain), `R.pressure` = ∫_R p dΓ / ∫_R dΓ (the discontinuous P1 pressure of the cell
//! behind each facet), `R.area` = ∫_R dΓ, and `R.fx, R.fy, R.fz`: the consistent force
//! the fluid exerts on the region (minus the residual of the volume terms at the
//! region's velocity nodes, applied tractions taken back out: the residual tested with
//! the region's velocity basis, not a surface integral of reconstructed gradients).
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
//! The rows are appended and flushed at every commit, so a run that stops keeps the steps
//! it made.

use crate::solver::FluidSolver;
use fem::Error;
use serde::Deserialize;
use std::io::Write;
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
}

/// The open history files of a run.
pub struct History {
    spec: HistorySpec,
    /// the mesh node of each probe and the cells around it
    probe_nodes: Vec<(usize, Vec<usize>)>,
    boundaries: Option<std::io::BufWriter<std::fs::File>>,
    probes: Option<std::io::BufWriter<std::fs::File>>,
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
            let Some(d) = dir else { return Ok(None) };
            let path = d.join(name);
            let mut f = std::fs::File::create(&path)
                .map(std::io::BufWriter::new)
                .map_err(|e| Error::new(format!("{}: cannot create: {e}", path.display())))?;
            writeln!(f, "{header}").map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
            Ok(Some(f))
        };
        let mut bh = String::from("step,t,volume");
        for r in &spec.boundaries {
            for q in ["flow", "pressure", "area", "fx", "fy", "fz"] {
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
        })
    }

    /// The mesh node of each probe and its distance from the point asked for.
    pub fn probes(&self, solver: &FluidSolver) -> Vec<(usize, f64)> {
        self.probe_nodes
            .iter()
            .zip(&self.spec.probes)
            .map(|((n, _), p)| (*n, dist(solver.mesh.nodes[*n], *p)))
            .collect()
    }

    /// Append the rows of committed step `step`.
    pub fn record(&mut self, step: usize, solver: &mut FluidSolver) -> Result<(), Error> {
        let t = solver.t;
        if let Some(f) = &mut self.boundaries {
            let mut row = format!("{step},{t:.10e},{:.15e}", solver.volume()?);
            let quantities = solver.boundary_quantities(&self.spec.boundaries)?;
            for (r, b) in self.spec.boundaries.iter().zip(quantities) {
                for v in [
                    b.flow, b.pressure, b.area, b.force[0], b.force[1], b.force[2],
                ] {
                    row.push_str(&format!(",{}", number(v, r)?));
                }
            }
            line(f, &row, "boundaries.csv")?;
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
            line(f, &row, "probes.csv")?;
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

fn line(f: &mut impl Write, row: &str, name: &str) -> Result<(), Error> {
    writeln!(f, "{row}")
        .and_then(|_| f.flush())
        .map_err(|e| Error::new(format!("{name}: {e}")))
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
