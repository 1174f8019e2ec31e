//! A fluid run: the solver's lifecycle ([`FluidSolver::begin_step`] → `solve` → `commit`)
//! stepped over the scene's time interval, with the outputs of each committed step.
//! [`FluidRun`] implements [`wire::serve::Lifecycle`]; standalone [`run`] is
//! [`wire::serve::run_all`] over it; serve mode ([`crate::serve`]) makes
//! the same calls when the coupler's messages ask for them, so a single-physics scene
//! gives the same numbers either way.
//!
//! Output directory: `summary.json` ([`Summary`]), `history.csv` (one row per step:
//! [`STEP_HEADER`]), `fluid-NNNNN.vtu` + `fluid.pvd` where `fluid.output` makes a frame
//! due ([`fem::scene::Output`]), and with `[fluid.history]` the time series
//! `boundaries.csv` and `probes.csv` ([`crate::history`]).

use crate::history::History;
use crate::scene::{Scene, TimeScheme};
use crate::solver::{Errors, FluidSolver};
use fem::Error;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use wire::checkpoint::Checkpoint;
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
    /// GMRES iterations (`newton.linear = "gmres"` or `"iterative"`; 0 with the
    /// direct solves)
    pub gmres_iterations: usize,
    /// `newton.linear = "iterative"`: the corrections whose GMRES stopped short of
    /// `gmres_rtol` (Newton goes on with them)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gmres_unconverged: Option<usize>,
    /// `newton.linear = "iterative"`: the block preconditioner's ([`fem::saddle`])
    /// conjugate-gradient iterations in the velocity block and solves with the
    /// pressure operator
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inner_iterations: Option<[usize; 2]>,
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
    /// the largest Courant number `|v| Δt / h` of a cell over the steps
    /// ([`FluidSolver::cell_numbers`]; informative: the scheme is implicit; 0 when steady)
    pub courant: f64,
    /// the largest speed the data can drive over the run ([`FluidSolver::data_speed`]):
    /// `max_speed` beyond [`BLOW_UP_FACTOR`] times it stops the run as blown up
    pub data_speed: f64,
    /// the steps with an artificial viscosity on (`fluid.artificial_viscosity`; absent
    /// without one)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub artificial_viscosity_steps: Option<usize>,
}

/// The fields of the fluid's frames (`fluid.output.fields` chooses among them):
/// point data `velocity`, `pressure` (node-averaged), `wall_shear_stress` (with
/// `[fluid.history] wall_shear_stress`); cell data `pressure`, `pressure_gradient`,
/// `pressure_centre` (the discontinuous P1 pressure exactly), `velocity_bubbles`.
pub const FIELDS: [&str; 6] = [
    "velocity",
    "pressure",
    "wall_shear_stress",
    "pressure_gradient",
    "pressure_centre",
    "velocity_bubbles",
];

/// How many times the speed the data can drive ([`FluidSolver::data_speed`]) a step's
/// velocity may reach before the run is stopped as blown up.
pub const BLOW_UP_FACTOR: f64 = 100.0;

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
    /// the interface of a coupled run (`[serve] interface`) and its exchange nodes'
    /// reference coordinates (x y z per node: the Ready's, also of a continued run whose
    /// mesh has moved)
    pub interface: Option<fem::interface::Interface>,
    pub interface_coordinates: Vec<f64>,
    /// the immersed interface of the fictitious-domain scheme (`[serve] immersed`)
    pub immersed: Option<crate::immersed::Coupled>,
    /// cells with an artificial viscosity in the step begun, and the steps with any
    pub(crate) artificial_cells: usize,
    pub(crate) artificial_steps: usize,
    name: String,
    out: fem::io::OutputDir,
    steps: usize,
    dt: f64,
    /// steps committed
    done: usize,
    /// Newton iterations of the last solve
    pub(crate) last_iterations: usize,
    /// the largest velocity magnitude over the committed steps
    max_speed: f64,
    /// the largest speed the data can drive so far (the initial state's among them)
    data_speed: f64,
    courant: f64,
    steady: bool,
    start: Instant,
    /// per-step progress on stderr (a terminal or not)
    progress: wire::cli::Progress,
    /// [`wire::serve::mesh_checksum`] of the reference mesh
    pub reference_checksum: u64,
    /// `boundaries.csv`, `probes.csv`
    history: History,
    /// `history.csv`: one row per committed step ([`STEP_HEADER`])
    steps_csv: Option<fem::io::CsvLog>,
    /// the factorizations, the wall clock and the GMRES iterations at the last commit
    last_commit: (usize, Instant, usize),
    /// the steps done before this run (a continued run's checkpoint's)
    first: usize,
    /// what a checkpoint must match, and when the scene asks for one
    identity: toml::Table,
    schedule: Option<fem::scene::CheckpointSchedule>,
    /// `fluid.mesh_motion`: the mesh's velocity and its nodes at t = 0
    mesh_motion: Option<([f64; 3], Vec<[f64; 3]>)>,
}

/// The columns of `history.csv`, one row per committed step: the step, its time and
/// length, its Newton iterations, the weighted residual norm at the first and at the last
/// evaluation of the step's last solve (the converged one when Newton stopped on the
/// residual; before the last correction when it stopped on the correction's size), the
/// factorizations of the step,
/// the largest speed, the largest cell Courant number, the step's wall time, the GMRES
/// iterations of the step (`newton.linear = "gmres"`).
pub const STEP_HEADER: &str = "step,t,dt,newton_iterations,residual_first,residual_last,factorizations,max_speed,courant,wall_s,gmres_iterations";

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
        let out = fem::io::OutputDir::create(out, "fluid", &scene.fluid.output, 0, &FIELDS)?;
        let history = History::new(&scene.fluid.history, &solver, out.dir())?;
        let data_speed = solver.max_speed();
        let mesh_motion =
            (scene.fluid.mesh_motion.as_ref()).map(|m| (m.velocity, solver.mesh.nodes.clone()));
        Ok(FluidRun {
            steps_csv: out
                .dir()
                .map(|d| fem::io::CsvLog::create(d, "history.csv", STEP_HEADER))
                .transpose()?,
            last_commit: (0, Instant::now(), 0),
            first: 0,
            identity: scene.identity.clone(),
            schedule: scene.scene.checkpoint.clone(),
            data_speed,
            courant: 0.0,
            steady,
            reference_checksum,
            history,
            solver,
            interface: None,
            interface_coordinates: Vec::new(),
            immersed: None,
            artificial_cells: 0,
            artificial_steps: 0,
            name: scene.scene.name.clone(),
            out,
            steps,
            dt,
            done: 0,
            last_iterations: 0,
            max_speed: 0.0,
            start,
            progress: wire::cli::Progress::new(),
            mesh_motion,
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
            let iface = fem::interface::Interface::new(&s.mesh, &s.dm, r)?;
            self.interface_coordinates = iface.coordinates(&s.mesh);
            self.interface = Some(iface);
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
            [mesh.diameter(), mesh.shortest_edge()],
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
            gmres_iterations: s.krylov_iterations,
            gmres_unconverged: s.newton.iterative.map(|_| s.krylov_unconverged),
            inner_iterations: s.newton.iterative.map(|_| {
                let it = s.saddle_stats();
                [it.velocity_iterations, it.pressure_solves]
            }),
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
            courant: self.courant,
            data_speed: self.data_speed,
            artificial_viscosity_steps: (!s.artificial.is_empty()).then_some(
                if self.immersed.is_some() {
                    self.artificial_steps
                } else {
                    self.done
                },
            ),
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
        if self.done == self.first {
            // the first row's wall time is the step's, not the setup's
            self.last_commit.1 = Instant::now();
        }
        if self.done == self.steps {
            return Err(Error::new(format!(
                "begin_step: all {} steps of the run are done",
                self.steps
            )));
        }
        if let Some(i) = &mut self.immersed {
            i.begin_step();
            self.last_iterations = 0;
        }
        let t = self.solver.t + self.dt;
        self.solver.begin_step(t, self.dt)?;
        if let Some((u, x0)) = &self.mesh_motion {
            let nodes: Vec<[f64; 3]> = x0
                .iter()
                .map(|x| [x[0] + u[0] * t, x[1] + u[1] * t, x[2] + u[2] * t])
                .collect();
            self.solver.move_mesh(&nodes, self.dt)?;
        }
        Ok(())
    }

    /// Solve the step begun; the Newton iterations. A failed solve names its likely
    /// causes; a velocity [`BLOW_UP_FACTOR`] times beyond what the data can drive stops
    /// the run as blown up, with them.
    fn solve(&mut self) -> Result<usize, Error> {
        if let Some(b) = self.solver.artificial_viscosity_bodies().first() {
            return Err(Error::new(format!(
                "fluid.artificial_viscosity: while_closed = \"{b}\" waits for an immersed body: a fictitious-domain run of the coupler (leave while_closed out for a viscosity in every step)"
            )));
        }
        self.data_speed = self.data_speed.max(self.solver.data_speed());
        let k = self.done + 1;
        match self.solver.solve() {
            Ok(its) => self.last_iterations = its,
            Err(e) => return Err(self.with_causes(e.0)),
        }
        if let Some(e) = blown_up(self.solver.max_speed(), self.data_speed) {
            let t = self.solver.step_time();
            return Err(self.with_causes(format!("step {k} (t = {t}): {e}")));
        }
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
        let speed = self.solver.max_speed();
        self.max_speed = self.max_speed.max(speed);
        let mut courant = 0.0;
        if !self.steady {
            [courant, _] = self.solver.cell_numbers(&self.solver.u, self.dt);
            self.courant = self.courant.max(courant);
        }
        let factorizations = self.solver.lu_stats().factorizations;
        let [r0, r1] = self.solver.last_residuals;
        let krylov = self.solver.krylov_iterations;
        if let Some(csv) = &mut self.steps_csv {
            csv.row(&format!(
                "{},{:e},{:e},{},{r0:e},{r1:e},{},{speed:e},{courant:e},{:e},{}",
                self.done,
                self.solver.t,
                self.dt,
                self.last_iterations,
                factorizations - self.last_commit.0,
                self.last_commit.1.elapsed().as_secs_f64(),
                krylov - self.last_commit.2,
            ))?;
        }
        self.last_commit = (factorizations, Instant::now(), krylov);
        let k = self.done;
        let (steps, t, its) = (self.steps, self.solver.t, self.last_iterations);
        self.progress.step(k, steps, || {
            format!("[fluid] step {k}/{steps} t = {t:.4e} Newton {its} max|v| {speed:.3e}")
        });
        let s = &mut self.solver;
        self.history.record(k, s)?;
        let t = s.t;
        self.out
            .frame((k, self.steps), k, t, |frame| s.write_vtu(frame))
    }

    fn finish(&mut self) -> Result<Summary, Error> {
        self.summary()
    }

    fn done(&self) -> usize {
        self.done
    }

    fn checkpoint_due(&self, step: usize) -> bool {
        self.schedule.as_ref().is_some_and(|s| s.due(step))
    }

    /// The solver's state, the time average of the wall shear stress and the run's
    /// extremes.
    fn checkpoint(&self) -> Result<Checkpoint, String> {
        let mut c = Checkpoint::new(
            "fluid",
            &self.name,
            self.identity.clone(),
            self.done,
            self.solver.t,
            self.dt,
        );
        self.solver.save_state(&mut c).map_err(|e| e.0)?;
        self.history.save_state(&mut c);
        c.put(
            "run",
            &[
                self.max_speed,
                self.data_speed,
                self.courant,
                self.artificial_steps as f64,
            ],
        );
        c.put_number("coupled", f64::from(u8::from(self.interface.is_some())));
        Ok(c)
    }

    fn restore(&mut self, c: &Checkpoint) -> Result<(), String> {
        c.check("fluid", &self.identity, self.dt, self.steps)?;
        c.same_coupling(self.interface.is_some())?;
        self.solver.restore_state(c).map_err(|e| e.0)?;
        self.history.restore_state(c).map_err(|e| e.0)?;
        // (a checkpoint before the artificial viscosity has 3 numbers)
        let r = c.get("run", None)?;
        if !(3..=4).contains(&r.len()) {
            return Err(format!(
                "the fluid checkpoint's 'run' has {} numbers (3 or 4 expected)",
                r.len()
            ));
        }
        (self.max_speed, self.data_speed, self.courant) = (r[0], r[1], r[2]);
        self.artificial_steps = r.get(3).map_or(0, |&k| k as usize);
        self.done = c.step;
        self.first = c.step;
        self.last_commit.0 = self.solver.lu_stats().factorizations;
        self.out.resume(self.solver.t);
        Ok(())
    }
}

/// Whether a step's largest speed `speed` says the run has blown up: beyond
/// [`BLOW_UP_FACTOR`] times the speed `data` that the data can drive
/// ([`FluidSolver::data_speed`]), or not finite; the message says by how much.
pub fn blown_up(speed: f64, data: f64) -> Option<String> {
    if !speed.is_finite() {
        return Some(format!("the velocity is not finite ({speed})"));
    }
    (data > 0.0 && speed > BLOW_UP_FACTOR * data).then(|| {
        format!(
            "the run has blown up: the velocity reached {speed:.3e}, {:.3e} times the {data:.3e} that the data can drive (prescribed velocities, body force, boundary pressures; more than {BLOW_UP_FACTOR} times is growth no data explain)",
            speed / data
        )
    })
}

impl FluidRun {
    /// The error `e` of a failed or blown-up step with its likely causes and remedies
    /// ([`FluidSolver::likely_causes`]).
    fn with_causes(&mut self, e: String) -> Error {
        let mut causes = self.solver.likely_causes((!self.steady).then_some(self.dt));
        let (rho, eta, omega) = self.solver.flow_scales();
        let mesh = &self.solver.mesh;
        let speed = self.max_speed.max(self.solver.max_speed());
        causes.extend(
            resolution(
                rho,
                eta,
                omega,
                speed,
                [mesh.diameter(), mesh.shortest_edge()],
            )
            .1,
        );
        if causes.is_empty() {
            return Error::new(format!(
                "{e}\n  no likely cause found (fluid entering an open boundary, the Courant number, the mesh Reynolds number, the Stokes layer): try more steps or a finer mesh"
            ));
        }
        let list: Vec<String> = causes
            .iter()
            .map(|c| format!("  likely cause: {c}"))
            .collect();
        Error::new(format!("{e}\n{}", list.join("\n")))
    }
}

/// Run a fluid scene; writes `summary.json` and VTU/PVD into `out` when given.
pub fn run(scene: &Scene, out: Option<&Path>) -> Result<Summary, Error> {
    wire::serve::run_all(FluidRun::new(scene, out)?, "fluid", out)
}
