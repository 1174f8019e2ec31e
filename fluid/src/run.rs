//! A fluid run: the solver's lifecycle ([`FluidSolver::begin_step`] → `solve` → `commit`)
//! stepped over the scene's time interval, with the outputs of each committed step.
//! [`FluidRun`] implements [`wire::serve::Lifecycle`]; standalone [`run`] is
//! [`wire::serve::run_all`] over it; serve mode ([`crate::serve`]) makes
//! the same calls when the coupler's messages ask for them, so a single-physics scene
//! gives the same numbers either way.
//!
//! Output directory: `summary.json` ([`Summary`]), `fluid-NNNNN.vtu` + `fluid.pvd`
//! every `output.interval` steps and at the last, and with `[fluid.history]` the time
//! series `boundaries.csv` and `probes.csv` ([`crate::history`]).

use crate::history::History;
use crate::scene::{Scene, TimeScheme};
use crate::solver::{Errors, FluidSolver};
use fem::Error;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use wire::serve::Lifecycle;

#[derive(Clone, Debug, Serialize, Default)]
pub struct Summary {
    pub scene: String,
    pub shape: String,
    pub cells: usize,
    /// mesh size: the largest cell diameter ([`fem::Mesh::diameter`])
    pub h: f64,
    pub dofs: usize,
    pub steps: usize,
    pub newton_iterations: usize,
    pub factorizations: usize,
    pub wall_s: f64,
    pub assembly_s: f64,
    pub linear_solve_s: f64,
    pub factor_s: f64,
    pub solve_s: f64,
    /// wall time per DOF per step [µs]
    pub us_per_dof_step: f64,
    pub t_end: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub errors: Option<Errors>,
    /// the mesh node of each history probe and its distance from the point asked for
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<Probe>,
    /// TAWSS and OSI over `fluid.history.wss_average`'s window, once it is over
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wss_average: Option<crate::history::WssSummary>,
    /// whether the mesh resolves the flow by the checks of [`resolution`]; `concerns`
    /// says what failed and the remedy
    pub trustworthy: bool,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub concerns: Vec<String>,
    /// the largest velocity magnitude over the run and the mesh Reynolds number
    /// `ρ U h / η` (h the largest cell; reported, not judged: see [`resolution`])
    pub max_speed: f64,
    pub mesh_reynolds: f64,
}

/// Resolution checks of a run (an unstabilized Galerkin method, paper section 3). For
/// an oscillating body force of frequency ω: the Stokes layer `δ = sqrt(2η / (ρω))`
/// thinner than half the mesh's shortest cell edge (no cell resolves the wall layer) is
/// a concern with its remedy. The mesh Reynolds number `Re_h = ρ U h / η` (U the largest
/// speed, h the largest cell, η the smallest viscosity) is returned, not judged: in a
/// parallel flow (the Carreau–Yasuda channel, Re_h = 1.35e3, accurate) convection
/// vanishes whatever its value, so a threshold on it flagged good runs.
pub fn resolution(
    rho: f64,
    eta: f64,
    omega: f64,
    speed: f64,
    [h, thinnest]: [f64; 2],
) -> (f64, Vec<String>) {
    let re_h = rho * speed * h / eta;
    let mut concerns = Vec::new();
    if omega > 0.0 {
        let delta = (2.0 * eta / (rho * omega)).sqrt();
        if delta < 0.5 * thinnest {
            concerns.push(format!(
                "the Stokes layer δ = sqrt(2η/(ρω)) = {delta:.3e} is thinner than half the thinnest cell ({thinnest:.3e} across): the wall layer is not resolved; cells of at most {:.3e} across at the walls",
                2.0 * delta
            ));
        }
    }
    (re_h, concerns)
}

#[derive(Clone, Debug, Serialize)]
pub struct Probe {
    pub node: usize,
    pub distance: f64,
}

/// A fluid scene being run: the solver, the step length, the output files so far.
pub struct FluidRun {
    pub solver: FluidSolver,
    /// the interface of a coupled run (`[serve] interface`)
    pub interface: Option<fem::interface::Interface>,
    name: String,
    out: fem::io::OutputDir,
    steps: usize,
    dt: f64,
    /// steps committed
    done: usize,
    /// Newton iterations of the last solve
    last_iterations: usize,
    /// the largest velocity magnitude over the committed steps
    max_speed: f64,
    start: Instant,
    /// per-step progress on stderr (a terminal or not)
    progress: wire::cli::Progress,
    /// [`wire::serve::mesh_checksum`] of the reference mesh
    pub reference_checksum: u64,
    /// `boundaries.csv`, `probes.csv`
    history: History,
}

impl FluidRun {
    /// Set the scene up (mesh, spaces, conditions, initial state); with `out`, create the
    /// output directory.
    pub fn new(scene: &Scene, out: Option<&Path>) -> Result<FluidRun, Error> {
        let start = Instant::now();
        let solver = FluidSolver::new(scene)?;
        let steady = scene.fluid.time_scheme == TimeScheme::Steady;
        let steps = if steady { 1 } else { scene.scene.steps };
        let dt = if steady {
            1.0
        } else {
            scene.scene.t_end / steps as f64
        };
        let reference_checksum = wire::serve::mesh_checksum(&solver.mesh.nodes);
        // the fluid's frames: the last step only unless `output.interval` asks for more
        let out = fem::io::OutputDir::create(out, "fluid", &scene.fluid.output, 0)?;
        let history = History::new(&scene.fluid.history, &solver, out.dir())?;
        Ok(FluidRun {
            reference_checksum,
            history,
            solver,
            interface: None,
            name: scene.scene.name.clone(),
            out,
            steps,
            dt,
            done: 0,
            last_iterations: 0,
            max_speed: 0.0,
            start,
            progress: wire::cli::Progress::new(),
        })
    }

    /// The time step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// With the interface of boundary region `region` (a coupled run).
    pub fn with_interface(mut self, region: Option<&str>) -> Result<FluidRun, Error> {
        if let Some(r) = region {
            let s = &self.solver;
            self.interface = Some(fem::interface::Interface::new(&s.mesh, &s.dm, r)?);
        }
        Ok(self)
    }

    /// The summary of the run so far (errors against the exact solution at the current
    /// time); written to `summary.json` when the run has an output directory.
    fn summary(&mut self) -> Result<Summary, Error> {
        self.progress.finish();
        self.history.plot()?;
        if let Some(w) = self.history.unfinished_window(self.solver.t) {
            eprintln!("fluid: warning: {w}");
        }
        let (rho, eta, omega) = self.solver.flow_scales();
        let mesh = &self.solver.mesh;
        let (mesh_reynolds, concerns) = resolution(
            rho,
            eta,
            omega,
            self.max_speed,
            [mesh.diameter(), smallest_edge(mesh)],
        );
        for c in &concerns {
            eprintln!("fluid: warning: not trustworthy: {c}");
        }
        let s = &mut self.solver;
        let errors = s.errors()?;
        let lu = s.lu_stats();
        let wall_s = self.start.elapsed().as_secs_f64();
        let summary = Summary {
            scene: self.name.clone(),
            shape: s.mesh.shape.name().to_string(),
            cells: s.mesh.num_cells(),
            h: s.mesh.diameter(),
            dofs: s.num_dofs(),
            steps: self.steps,
            newton_iterations: s.newton_iterations,
            factorizations: lu.factorizations,
            wall_s,
            assembly_s: s.assembly_s,
            linear_solve_s: lu.factor_s + lu.solve_s + lu.symbolic_s,
            factor_s: lu.factor_s,
            solve_s: lu.solve_s,
            us_per_dof_step: wall_s * 1e6 / (s.num_dofs() as f64 * self.steps as f64),
            t_end: s.t,
            errors,
            probes: self
                .history
                .probes(s)
                .into_iter()
                .map(|(node, distance)| Probe { node, distance })
                .collect(),
            wss_average: self.history.wss_summary(),
            trustworthy: concerns.is_empty(),
            concerns,
            max_speed: self.max_speed,
            mesh_reynolds,
        };
        if let Some(e) = &summary.errors {
            if !(e.eps_v.is_finite() && e.eps_p.is_finite()) {
                return Err(Error::new("errors are not finite"));
            }
        }
        self.out.summary(&summary)?;
        Ok(summary)
    }
}

impl Lifecycle for FluidRun {
    type Error = Error;
    type Summary = Summary;

    /// Time steps of the run.
    fn steps(&self) -> usize {
        self.steps
    }

    /// The end time of the step begun (or of the last committed one).
    fn time(&self) -> f64 {
        self.solver.step_time()
    }

    /// Begin the next step, to `t + Δt`.
    fn begin_step(&mut self) -> Result<(), Error> {
        if self.done == self.steps {
            return Err(Error::new(format!(
                "begin_step: all {} steps of the run are done",
                self.steps
            )));
        }
        self.solver.begin_step(self.solver.t + self.dt, self.dt)
    }

    /// Solve the step begun; the Newton iterations.
    fn solve(&mut self) -> Result<usize, Error> {
        self.last_iterations = self.solver.solve()?;
        Ok(self.last_iterations)
    }

    /// Back to the start of the step begun.
    fn rollback(&mut self) {
        // a coupled run's sub-iteration: Newton again from the step's last solution
        self.solver.rollback_warm();
    }

    /// Commit the step solved; write its output files where they are due.
    fn commit(&mut self) -> Result<(), Error> {
        self.solver.commit();
        self.done += 1;
        self.max_speed = self.max_speed.max(self.solver.max_speed());
        let k = self.done;
        let (steps, t, its) = (self.steps, self.solver.t, self.last_iterations);
        self.progress.step(k, steps, || {
            format!("[fluid] step {k}/{steps} t = {t:.4e} Newton {its}")
        });
        let s = &mut self.solver;
        self.history.record(k, s)?;
        let t = s.t;
        self.out
            .frame((k, self.steps), k, t, |path| s.write_vtu(path))
    }

    fn finish(&mut self) -> Result<Summary, Error> {
        self.summary()
    }
}

/// Run a fluid scene; writes `summary.json` and VTU/PVD into `out` when given.
pub fn run(scene: &Scene, out: Option<&Path>) -> Result<Summary, Error> {
    wire::serve::run_all(FluidRun::new(scene, out)?)
}

/// The shortest distance between two vertices of a cell, over the mesh: how thin the
/// thinnest cell is (0.0625 for the Womersley channel's 0.5 × 0.0625 cells).
fn smallest_edge(mesh: &fem::Mesh) -> f64 {
    let nv = mesh.shape.num_vertices();
    let mut h = f64::INFINITY;
    for c in 0..mesh.num_cells() {
        let v = &mesh.cell_nodes(c)[..nv];
        for (i, &a) in v.iter().enumerate() {
            for &b in &v[i + 1..] {
                let (x, y) = (mesh.nodes[a], mesh.nodes[b]);
                let d =
                    ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
                h = h.min(d);
            }
        }
    }
    h
}
