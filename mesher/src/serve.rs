//! The grid-deformation process of an ALE run (`mesher serve`): [`crate::grid`] behind
//! the protocol of [`wire::serve`].
//!
//! Its scene section:
//!
//! ```toml
//! [grid]
//! mesh = { ... }            # the fluid's mesh (the coupler copies [fluid] mesh when absent)
//! sliding = ["inlet"]       # boundary regions whose nodes move in their plane (default none)
//! stiffening = 1.0          # the Jacobian stiffening exponent chi (0: plain elasticity)
//! poisson_ratio = 0.3
//! ```
//!
//! The moving region is `[serve] interface` (the fluid–solid interface); every other
//! boundary node is held (eq. 43) unless it is on a sliding region. Ready: `steps` (the
//! scene's), `report = ["min_scaled_jacobian", "worst_cell"]`, `outputs = ["geometry"]`,
//! the interface's exchange-node coordinates, and `mesh_nodes`, `mesh_checksum` of the
//! reference mesh (the coupler checks them against the fluid's). Each Solve takes a
//! Displacement — the interface displacement from the reference configuration, 3 per
//! exchange node — and answers with the moved position of every mesh node (Geometry, 3
//! per node); an inverted cell is an error naming the step and the cell. The mesh
//! quality of every committed step goes to `history.csv` ([`HISTORY_HEADER`]) and the
//! summary.

use crate::grid::Grid;
use crate::spec::MeshSpec;
use fem::scene::Header;
use fem::Error;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use wire::serve::{Lifecycle, Participant, Ready};
use wire::{Kind, Message};

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str =
    "grid protocol=2 capabilities=setup,step,rollback,checkpoint,summary,displacement,geometry";

fn one() -> f64 {
    1.0
}

fn poisson() -> f64 {
    0.3
}

/// `[grid]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSection {
    pub mesh: MeshSpec,
    #[serde(default)]
    pub sliding: Vec<String>,
    #[serde(default = "one")]
    pub stiffening: f64,
    #[serde(default = "poisson")]
    pub poisson_ratio: f64,
}

/// The grid's summary.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub scene: String,
    pub nodes: usize,
    pub cells: usize,
    pub interface_nodes: usize,
    pub steps: usize,
    /// solves (one per coupling iteration)
    pub solves: usize,
    /// the smallest scaled Jacobian over every solve and its cell
    pub min_scaled_jacobian: f64,
    pub worst_cell: usize,
    pub factor_s: f64,
    pub solve_s: f64,
    pub wall_s: f64,
}

/// A grid run: the deformation problem, stepped by the coupler.
pub struct GridRun {
    pub grid: Grid,
    name: String,
    region: String,
    steps: usize,
    dt: f64,
    done: usize,
    begun: bool,
    solves: usize,
    /// the last solve: positions, quality, cell
    last: Option<(Vec<[f64; 3]>, f64, usize)>,
    worst: (f64, usize),
    /// `history.csv`: one row per committed step ([`HISTORY_HEADER`])
    history: Option<fem::io::CsvLog>,
    /// the solves and the wall clock at the last commit
    last_commit: (usize, Instant),
    out: Option<PathBuf>,
    start: Instant,
    /// what a checkpoint must match (`wire::checkpoint::identity`)
    identity: toml::Table,
    /// the steps done before this run (a continued run's checkpoint's)
    first: usize,
}

/// The columns of the grid's `history.csv`: the step, its time, the smallest scaled
/// Jacobian of the committed mesh and its cell, the step's solves (one per coupling
/// iteration, on the factorization of the setup) and its wall time.
pub const HISTORY_HEADER: &str = "step,t,min_scaled_jacobian,worst_cell,solves,wall_s";

impl GridRun {
    /// Set up from the Setup text: the header, `[grid]`, `[serve] interface` (required).
    pub fn new(text: &str, out: Option<PathBuf>) -> Result<GridRun, Error> {
        let start = Instant::now();
        let name = "setup from the coupler";
        let table = fem::scene::table(text, name, &[])?;
        let header: Header = fem::scene::section(&table, "scene", name)?;
        header.validate().map_err(Error::new)?;
        let g: GridSection = fem::scene::section(&table, "grid", name)?;
        g.mesh
            .validate("grid.mesh", header.dim)
            .map_err(Error::new)?;
        let region = wire::serve::serve_key(text, "interface").ok_or_else(|| {
            Error::new(
                "[serve] interface: the grid needs the moving region (the fluid-solid interface)",
            )
        })?;
        let mesh = g.mesh.build(
            "grid.mesh",
            &fem::scene::base_dir(&table, name),
            header.dim,
            "fluid",
            None,
        )?;
        let grid = Grid::new(
            &mesh,
            std::slice::from_ref(&region),
            &g.sliding,
            g.stiffening,
            g.poisson_ratio,
        )?;
        if let Some(dir) = &out {
            std::fs::create_dir_all(dir)
                .map_err(|e| Error::new(format!("{}: cannot create: {e}", dir.display())))?;
        }
        let history = out
            .as_deref()
            .map(|d| fem::io::CsvLog::create(d, "history.csv", HISTORY_HEADER))
            .transpose()?;
        let steps = header.steps.max(1);
        Ok(GridRun {
            grid,
            name: header.name,
            region,
            steps,
            dt: header.t_end / steps as f64,
            done: 0,
            begun: false,
            solves: 0,
            last: None,
            worst: (f64::INFINITY, 0),
            history,
            last_commit: (0, Instant::now()),
            out,
            start,
            identity: wire::checkpoint::identity(&table, &["scene", "grid"]),
            first: 0,
        })
    }
}

impl Lifecycle for GridRun {
    type Error = Error;
    type Summary = Summary;

    fn steps(&self) -> usize {
        self.steps
    }

    fn time(&self) -> f64 {
        (self.done + usize::from(self.begun)) as f64 * self.dt
    }

    fn begin_step(&mut self) -> Result<(), Error> {
        if self.done == self.steps {
            return Err(Error::new(format!(
                "begin_step: all {} steps of the run are done",
                self.steps
            )));
        }
        if self.done == self.first {
            // the first row's wall time is the step's, not the setup's
            self.last_commit.1 = Instant::now();
        }
        self.begun = true;
        self.last = None;
        Ok(())
    }

    /// Without interface data the mesh stays in its reference position.
    fn solve(&mut self) -> Result<usize, Error> {
        let zero = vec![[0.0; 3]; self.grid.moving_nodes().len()];
        self.deform(&zero)?;
        Ok(1)
    }

    fn rollback(&mut self) {
        self.last = None;
    }

    fn commit(&mut self) -> Result<(), Error> {
        let Some((_, q, cell)) = &self.last else {
            return Err(Error::new("commit: the step was not solved"));
        };
        self.done += 1;
        self.begun = false;
        let (solves, since) = self.last_commit;
        let row = format!(
            "{},{},{q:.6e},{cell},{},{:e}",
            self.done,
            self.time(),
            self.solves - solves,
            since.elapsed().as_secs_f64()
        );
        if let Some(h) = &mut self.history {
            h.row(&row)?;
        }
        self.last_commit = (self.solves, Instant::now());
        Ok(())
    }

    fn done(&self) -> usize {
        self.done
    }

    /// The grid is served only: the coupler says when.
    fn checkpoint_due(&self, _: usize) -> bool {
        false
    }

    /// The steps done and the worst quality so far (the deformation of a step depends
    /// on its interface displacement alone).
    fn checkpoint(&self) -> Result<wire::checkpoint::Checkpoint, String> {
        let mut c = wire::checkpoint::Checkpoint::new(
            "grid",
            &self.name,
            self.identity.clone(),
            self.done,
            self.done as f64 * self.dt,
            self.dt,
        );
        c.put(
            "run",
            &[self.worst.0, self.worst.1 as f64, self.solves as f64],
        );
        Ok(c)
    }

    fn restore(&mut self, c: &wire::checkpoint::Checkpoint) -> Result<(), String> {
        c.check("grid", &self.identity, self.dt, self.steps)?;
        let r = c.get("run", Some(3))?;
        self.worst = (r[0], r[1] as usize);
        self.solves = r[2] as usize;
        self.last_commit.0 = self.solves;
        self.done = c.step;
        self.first = c.step;
        Ok(())
    }

    fn finish(&mut self) -> Result<Summary, Error> {
        let s = Summary {
            scene: self.name.clone(),
            nodes: self.grid.mesh.nodes.len(),
            cells: self.grid.mesh.num_cells(),
            interface_nodes: self.grid.moving_nodes().len(),
            steps: self.done,
            solves: self.solves,
            min_scaled_jacobian: self.worst.0,
            worst_cell: self.worst.1,
            factor_s: self.grid.factor_s,
            solve_s: self.grid.solve_s,
            wall_s: self.start.elapsed().as_secs_f64(),
        };
        if let Some(dir) = &self.out {
            let text = serde_json::to_string_pretty(&s).expect("a summary serializes");
            fem::io::write_atomic(&dir.join("summary.json"), text.as_bytes())?;
        }
        Ok(s)
    }
}

impl GridRun {
    fn deform(&mut self, interface: &[[f64; 3]]) -> Result<(), Error> {
        let step = self.done + 1;
        let (nodes, q, cell) = self
            .grid
            .deform(interface)
            .map_err(|e| e.context(format!("step {step} (t = {})", self.time())))?;
        self.solves += 1;
        if q < self.worst.0 {
            self.worst = (q, cell);
        }
        self.last = Some((nodes, q, cell));
        Ok(())
    }
}

impl Participant for GridRun {
    fn ready(&self) -> Ready {
        let mesh = &self.grid.mesh;
        Ready {
            steps: self.steps,
            report: vec!["min_scaled_jacobian".into(), "worst_cell".into()],
            outputs: vec![Kind::Geometry],
            interface: self.region.clone(),
            coordinates: self
                .grid
                .moving_nodes()
                .iter()
                .flat_map(|&n| mesh.nodes[n])
                .collect(),
            mesh_nodes: mesh.nodes.len(),
            mesh_checksum: wire::serve::mesh_checksum(&mesh.nodes),
        }
    }

    fn solve_with(&mut self, data: &[Message]) -> Result<Vec<f64>, String> {
        if let Some(m) = data.iter().find(|m| m.kind() != Some(Kind::Displacement)) {
            return Err(format!(
                "{}: the grid takes the interface displacement only",
                m.kind().expect("validated").name()
            ));
        }
        match data.iter().find(|m| m.kind() == Some(Kind::Displacement)) {
            Some(m) => {
                let n = self.grid.moving_nodes().len();
                if m.numbers.len() != 3 * n {
                    return Err(format!(
                        "displacement with {} values for {n} interface nodes (3 per node expected)",
                        m.numbers.len()
                    ));
                }
                let u: Vec<[f64; 3]> = m.numbers.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
                self.deform(&u).map_err(|e| e.0)?;
            }
            None => {
                Lifecycle::solve(self).map_err(|e| e.0)?;
            }
        }
        let (_, q, cell) = self.last.as_ref().expect("solved");
        Ok(vec![*q, *cell as f64])
    }

    fn outputs(&mut self) -> Result<Vec<(Kind, Vec<f64>)>, String> {
        let (nodes, ..) = self.last.as_ref().ok_or("outputs before a solve")?;
        Ok(vec![(Kind::Geometry, nodes.concat())])
    }
}

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(run_id, name, CAPABILITIES, timeout, |text, out| {
        GridRun::new(text, out).map_err(|e| e.0)
    })
    .map_err(Error::new)
}
