//! Coupling schemes: the order of the lifecycle calls (BeginStep, interface data, Solve,
//! StepDone and outputs, Commit) across the participants, per time step.
//!
//! * [`single`]: one process, no interface (a rigid-wall flow, a solid alone);
//! * [`explicit`]: staggered one-way coupling, one iteration per step: the force
//!   provider (the fluid) solves its step and hands its consistent nodal forces on the
//!   interface to the receiver (the solid), through the [`crate::mapping`]; then both
//!   commit. The provider needs nothing back, so (`coupling.overlap`, the default) it
//!   commits and is asked its next step as soon as the receiver has its forces: the
//!   two solve at once (not after a step where a checkpoint is due, nor the last; a
//!   receiver that fails the step leaves the provider's output one step ahead);
//! * [`implicit`]: strong two-way ALE coupling of fluid, solid and grid with
//!   sub-iterations per step (Rollback and a repeated Solve) and the
//!   [`crate::acceleration`] of the interface fixed point.

use crate::mapping::NodeMap;
use crate::process::Process;
use crate::record::Recorder;
use fem::Error;
use serde_json::json;
use wire::checkpoint::Checkpoint;
use wire::{Kind, Message};

/// One time step as the coupler counts it.
#[derive(Clone, Copy, Debug)]
pub struct Step {
    pub index: u64,
    /// the end time of the step
    pub t: f64,
    pub dt: f64,
}

/// The steps of a run of `steps` steps over `[0, t_end]`.
pub fn steps(t_end: f64, steps: usize) -> impl Iterator<Item = Step> {
    let n = steps.max(1);
    (0..steps).map(move |k| Step {
        index: k as u64,
        t: t_end * (k + 1) as f64 / n as f64,
        dt: t_end / n as f64,
    })
}

/// The checkpoints of a coupled run ([`wire::checkpoint`]): when the scene asks for
/// them (`[scene] checkpoint`), where they go, and the coupler's own checkpoint a
/// continued run starts from.
pub struct Checkpoints {
    /// the run's output directory (they go to `out/checkpoints/step-NNNNNN/`)
    pub out: std::path::PathBuf,
    pub schedule: Option<fem::scene::CheckpointSchedule>,
    pub scene: String,
    /// the scene's sections a checkpoint must match
    pub identity: toml::Table,
    pub dt: f64,
    /// the coupler's checkpoint of a continued run
    pub start: Option<Checkpoint>,
}

impl Checkpoints {
    /// Steps done before this run (a continued run: its checkpoint's).
    pub fn first(&self) -> usize {
        self.start.as_ref().map_or(0, |c| c.step)
    }

    /// Whether the scene asks for a checkpoint after `step`.
    pub fn due(&self, step: Step) -> bool {
        let done = step.index as usize + 1;
        self.schedule.as_ref().is_some_and(|s| s.due(done))
    }

    /// After the commit of `step`, where the scene asks for a checkpoint: every process
    /// writes its own into the step's directory (Checkpoint and its answer), then the
    /// coupler its state (`save`) — the last file, the mark that the directory is whole.
    pub fn after_commit(
        &self,
        procs: &mut [&mut Process],
        rec: &mut Recorder,
        run_id: u64,
        step: Step,
        save: impl FnOnce(&mut Checkpoint) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let done = step.index as usize + 1;
        if !self.due(step) {
            return Ok(());
        }
        let started = std::time::Instant::now();
        let out = std::path::absolute(&self.out).unwrap_or(self.out.clone());
        let dir = wire::checkpoint::directory(&out, done);
        std::fs::create_dir_all(&dir)
            .map_err(|e| Error::new(format!("{}: cannot create: {e}", dir.display())))?;
        let text = dir.display().to_string();
        for p in procs.iter_mut() {
            let m = Message::new(Kind::Checkpoint, run_id, step.index, step.t, &text, &[]);
            p.send(rec, &m)?;
        }
        for p in procs.iter_mut() {
            let answer = p.receive(rec, &[Kind::Checkpoint])?;
            let expected = dir.join(format!("{}.ckpt", p.name));
            if std::path::Path::new(&answer.text) != expected || !expected.is_file() {
                return Err(Error::new(format!(
                    "{}: checkpoint after step {done}: answered {:?}, {} expected",
                    p.name,
                    answer.text,
                    expected.display()
                )));
            }
        }
        let mut c = Checkpoint::new(
            "coupler",
            &self.scene,
            self.identity.clone(),
            done,
            step.t,
            self.dt,
        );
        save(&mut c)?;
        c.write(&dir.join("coupler.ckpt")).map_err(Error::new)?;
        let bytes: u64 = std::fs::read_dir(&dir)
            .map(|r| {
                r.filter_map(|e| e.ok()?.metadata().ok())
                    .map(|m| m.len())
                    .sum()
            })
            .unwrap_or(0);
        eprintln!(
            "[coupler] checkpoint after step {done}: {} ({:.2} MB, {:.3} s)",
            dir.display(),
            bytes as f64 * 1e-6,
            started.elapsed().as_secs_f64()
        );
        Ok(())
    }
}

/// BeginStep, the interface `data`, Solve (iteration `k`); the StepDone and the outputs
/// the process's Ready named.
pub fn solve(
    p: &mut Process,
    rec: &mut Recorder,
    run_id: u64,
    step: Step,
    k: u32,
    data: &[(Kind, Vec<f64>)],
) -> Result<(Message, Vec<Message>), Error> {
    let data: Vec<(Kind, &str, &[f64])> = data.iter().map(|(k, v)| (*k, "", &v[..])).collect();
    solve_texts(p, rec, run_id, step, k, &data)
}

/// [`solve`] with a text on each data message (a Geometry's body name for the fluid of
/// the fictitious domain).
pub fn solve_texts(
    p: &mut Process,
    rec: &mut Recorder,
    run_id: u64,
    step: Step,
    k: u32,
    data: &[(Kind, &str, &[f64])],
) -> Result<(Message, Vec<Message>), Error> {
    ask(p, rec, run_id, step, k, data)?;
    answer(p, rec, step, k)
}

/// The asking half of [`solve_texts`]: BeginStep (iteration 0), the data, Solve; the
/// process works on it while the coupler goes on.
fn ask(
    p: &mut Process,
    rec: &mut Recorder,
    run_id: u64,
    step: Step,
    k: u32,
    data: &[(Kind, &str, &[f64])],
) -> Result<(), Error> {
    let msg = |kind: Kind, text: &str, numbers: &[f64]| {
        Message::new(kind, run_id, step.index, step.t, text, numbers).iteration(k)
    };
    if k == 0 {
        p.send(rec, &msg(Kind::BeginStep, "", &[step.dt]))?;
    }
    for (kind, text, values) in data {
        p.send(rec, &msg(*kind, text, values))?;
    }
    p.send(rec, &msg(Kind::Solve, "", &[]))
}

/// The answering half of [`solve_texts`]: the StepDone of `step` iteration `k` and the
/// outputs the process's Ready named.
fn answer(
    p: &mut Process,
    rec: &mut Recorder,
    step: Step,
    k: u32,
) -> Result<(Message, Vec<Message>), Error> {
    let done = p.receive(rec, &[Kind::StepDone])?;
    if done.header.step != step.index || done.header.iteration != k {
        return Err(Error::new(format!(
            "{}: reported step {} iteration {} for step {} iteration {k}",
            p.name, done.header.step, done.header.iteration, step.index
        )));
    }
    if done.numbers.len() != p.ready.report.len() {
        return Err(Error::new(format!(
            "{}: StepDone with {} numbers, its Ready named {} ({:?})",
            p.name,
            done.numbers.len(),
            p.ready.report.len(),
            p.ready.report
        )));
    }
    let mut outputs = Vec::new();
    for kind in p.ready.outputs.clone() {
        outputs.push(p.receive(rec, &[kind])?);
    }
    Ok((done, outputs))
}

/// Commit the step on every process.
pub fn commit(
    procs: &mut [&mut Process],
    rec: &mut Recorder,
    run_id: u64,
    step: Step,
) -> Result<(), Error> {
    for p in procs.iter_mut() {
        p.send(
            rec,
            &Message::new(Kind::Commit, run_id, step.index, step.t, "", &[]),
        )?;
    }
    rec.flush()
}

/// One process: each step solved once and committed.
pub fn single(
    p: &mut Process,
    rec: &mut Recorder,
    run_id: u64,
    t_end: f64,
    ck: &Checkpoints,
) -> Result<serde_json::Value, Error> {
    for step in steps(t_end, p.ready.steps).skip(ck.first()) {
        solve(p, rec, run_id, step, 0, &[])?;
        commit(&mut [p], rec, run_id, step)?;
        ck.after_commit(&mut [p], rec, run_id, step, |_| Ok(()))?;
    }
    Ok(serde_json::Value::Null)
}

/// Staggered one-way coupling (rigid fluid domain): per step the provider's nodal
/// forces on its interface go through the node map to the receiver, which solves under
/// them. The receiver's report of the interface force its residual carries
/// (`interface_force_x/_y/_z`, where it reports them) is checked against the provider's
/// total, and its equilibrium under them (`interface_imbalance`: the residual of its
/// solved state on the interface relative to the largest force) against
/// [`MAX_IMBALANCE`].
/// Largest interface imbalance a receiver may report: its residual at the interface
/// relative to the largest interface force (a solve converged to Newton's tolerance
/// gives round-off).
pub const MAX_IMBALANCE: f64 = 1e-6;

/// The receiver's checks of the interface forces it solved under, kept over the run: the
/// total its residual carries (`interface_force_x/_y/_z`) against the provider's total
/// (`force_mismatch`, relative), and its equilibrium under them (`interface_imbalance`,
/// at most [`MAX_IMBALANCE`]) — for the reports the receiver's Ready names.
struct ForceChecks {
    force_at: Option<Vec<usize>>,
    imbalance_at: Option<usize>,
    mismatch: Option<f64>,
    imbalance: Option<f64>,
}

impl ForceChecks {
    fn new(receiver: &Process) -> ForceChecks {
        ForceChecks {
            force_at: ["x", "y", "z"]
                .iter()
                .map(|a| receiver.report_index(&format!("interface_force_{a}")))
                .collect(),
            imbalance_at: receiver.report_index("interface_imbalance"),
            mismatch: None,
            imbalance: None,
        }
    }

    /// Its extremes so far, and the peak wall force, into a checkpoint.
    fn save(&self, c: &mut Checkpoint, peak: [f64; 3]) {
        let none = f64::NAN;
        c.put(
            "force_checks",
            &[
                self.mismatch.unwrap_or(none),
                self.imbalance.unwrap_or(none),
                peak[0],
                peak[1],
                peak[2],
            ],
        );
    }

    /// The extremes of a continued run's start; the peak wall force.
    fn restore(&mut self, c: &Checkpoint) -> Result<[f64; 3], Error> {
        let v = c.get("force_checks", Some(5)).map_err(Error::new)?;
        let some = |x: f64| (!x.is_nan()).then_some(x);
        (self.mismatch, self.imbalance) = (some(v[0]), some(v[1]));
        Ok([v[2], v[3], v[4]])
    }

    /// The receiver's StepDone `done` against the provider's total force `total`.
    fn transfer(&mut self, done: &Message, total: [f64; 3]) {
        let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if let Some(at) = &self.force_at {
            let applied = [0, 1, 2].map(|a| done.numbers[at[a]]);
            let diff = norm([0, 1, 2].map(|a| applied[a] - total[a]));
            let rel = diff / norm(total).max(1e-300);
            self.mismatch = Some(self.mismatch.unwrap_or(0.0).max(rel));
        }
    }

    /// The receiver `name` in equilibrium in its StepDone `done` of step `label`.
    fn equilibrium(&mut self, done: &Message, name: &str, label: u64) -> Result<(), Error> {
        let Some(at) = self.imbalance_at else {
            return Ok(());
        };
        let b = done.numbers[at];
        if !(b <= MAX_IMBALANCE) {
            return Err(Error::new(format!(
                "step {label}: {name} is not in equilibrium with the interface forces: residual {b:.3e} of the largest force at the interface (allowed {MAX_IMBALANCE:.0e})"
            )));
        }
        self.imbalance = Some(self.imbalance.unwrap_or(0.0).max(b));
        Ok(())
    }
}

/// The total of nodal forces given x y z per node.
fn total_force(forces: &[f64]) -> [f64; 3] {
    fem::interface::total(
        &forces
            .chunks(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect::<Vec<_>>(),
    )
}

pub fn explicit(
    provider: &mut Process,
    receiver: &mut Process,
    map: &NodeMap,
    rec: &mut Recorder,
    run_id: u64,
    t_end: f64,
    ck: &Checkpoints,
    overlap: bool,
) -> Result<serde_json::Value, Error> {
    if provider.ready.steps != receiver.ready.steps {
        return Err(Error::new(format!(
            "{} takes {} steps, {} takes {}: a coupled run needs the same steps",
            provider.name, provider.ready.steps, receiver.name, receiver.ready.steps
        )));
    }
    let mut checks = ForceChecks::new(receiver);
    let mut peak = [0.0f64; 3];
    if let Some(c) = &ck.start {
        peak = checks.restore(c)?;
    }
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let all: Vec<Step> = steps(t_end, provider.ready.steps)
        .skip(ck.first())
        .collect();
    // whether the provider has been asked the step at hand already (overlapped)
    let mut asked = false;
    for (i, &step) in all.iter().enumerate() {
        if !asked {
            ask(provider, rec, run_id, step, 0, &[])?;
        }
        let (done, outputs) = answer(provider, rec, step, 0)?;
        let forces = output(provider, &outputs, Kind::NodalForce, 3 * map.to.len())?;
        let total = total_force(forces);
        let data = map.forward(forces, 3);
        ask(
            receiver,
            rec,
            run_id,
            step,
            0,
            &[(Kind::NodalForce, "", &data)],
        )?;
        // one-way: the provider's next step does not need the receiver's answer, so it
        // is asked now and both solve at once — not where a checkpoint is due, which
        // takes both processes after the same commit
        asked = overlap && i + 1 < all.len() && !ck.due(step);
        if asked {
            commit(&mut [provider], rec, run_id, step)?;
            ask(provider, rec, run_id, all[i + 1], 0, &[])?;
        }
        let (sd, _) = answer(receiver, rec, step, 0)?;
        let scale = t_end.abs().max(1.0);
        if (sd.header.time - done.header.time).abs() > 1e-9 * scale {
            return Err(Error::new(format!(
                "step {}: {} is at t = {}, {} at t = {}",
                step.index, provider.name, done.header.time, receiver.name, sd.header.time
            )));
        }
        checks.transfer(&sd, total);
        checks.equilibrium(&sd, &receiver.name, step.index)?;
        if norm(total) > norm(peak) {
            peak = total;
        }
        if asked {
            commit(&mut [receiver], rec, run_id, step)?;
        } else {
            commit(&mut [provider, receiver], rec, run_id, step)?;
        }
        ck.after_commit(&mut [provider, receiver], rec, run_id, step, |c| {
            checks.save(c, peak);
            Ok(())
        })?;
    }
    Ok(json!({
        "scheme": "explicit",
        "overlap": overlap,
        "nodes": map.to.len(),
        "force_mismatch": checks.mismatch,
        "interface_imbalance": checks.imbalance,
        "peak_wall_force": peak,
    }))
}

/// What happens when a step's coupling iterations reach the maximum unconverged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnNonConvergence {
    /// stop the run with an error that names the step and the residual history
    Stop,
    /// accept the last iterate, count the step in the summary, go on
    Continue,
}

/// The first iterate of a step's interface displacement (the velocity: the last step's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Predictor {
    /// the last step's: `dⁿ`
    Constant,
    /// extrapolated with the last step's velocity: `dⁿ + Δt vⁿ`
    Linear,
}

/// The implicit scheme's settings (`[coupling]`).
#[derive(Clone, Debug)]
pub struct Implicit {
    pub acceleration: crate::acceleration::Acceleration,
    /// converged when `‖d̃ − d‖ ≤ tolerance ‖d̃‖` (the relative interface displacement
    /// residual) …
    pub tolerance: f64,
    /// … and, where given, the relative change of the fluid's interface forces since the
    /// last iteration is below this
    pub force_tolerance: Option<f64>,
    /// … or `‖d̃ − d‖ ≤ absolute_tolerance` (0: none), for a wall near its reference
    /// position, where the relative residual measures round-off
    pub absolute_tolerance: f64,
    pub max_iterations: usize,
    pub on_nonconvergence: OnNonConvergence,
    /// the first iterate of a step
    pub predictor: Predictor,
    /// the fluid's wall velocity: the solid's (sent, and iterated with the
    /// displacement) or, false, the grid velocity of the moved mesh (not sent)
    pub solid_velocity: bool,
}

/// The three processes of an ALE run and the maps between their interfaces (all from
/// the solid's exchange-node order, in which the coupler iterates).
pub struct Ale<'a> {
    pub fluid: &'a mut Process,
    pub solid: &'a mut Process,
    pub grid: &'a mut Process,
    pub solid_to_fluid: NodeMap,
    pub solid_to_grid: NodeMap,
    pub fluid_to_solid: NodeMap,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The output of kind `kind` among `outputs`, with `per` values per node of `nodes`.
pub(crate) fn output<'m>(
    p: &Process,
    outputs: &'m [Message],
    kind: Kind,
    len: usize,
) -> Result<&'m [f64], Error> {
    let m = outputs
        .iter()
        .find(|m| m.kind() == Some(kind))
        .ok_or_else(|| Error::new(format!("{}: sent no {}", p.name, kind.name())))?;
    if m.numbers.len() != len {
        return Err(Error::new(format!(
            "{}: {} with {} values, {len} expected",
            p.name,
            kind.name(),
            m.numbers.len()
        )));
    }
    Ok(&m.numbers)
}

/// Strong (implicit) Dirichlet–Neumann coupling of the ALE method with sub-iterations
/// (paper section 2.5, Figure 5): per time step and coupling iteration `k`
///
/// 1. the grid takes the interface displacement `d_k` and moves the fluid mesh
///    (eq. 42–43) — Geometry, every mesh node;
/// 2. the fluid takes the moved mesh — and with `wall_velocity = "solid"` the solid's
///    wall velocity `v_k` (eq. 47; by default the wall moves with the mesh) — solves the
///    step from its start, and hands its consistent nodal forces on the interface —
///    on the current configuration, so the solid's loads follow the wall;
/// 3. the solid solves the step from its start under them and returns `d̃, ṽ`;
///
/// the iterate `x = d` (with the solid's wall velocity `x = (d, Δt v)`) goes to the
/// next by the [`crate::acceleration`] chosen,
/// from `x̃ = H(x)`, until `‖d̃ − d‖ ≤ tol ‖d̃‖`; every process is rolled back before
/// the next iteration and all three commit together when the step has converged. The
/// first iterate of a step is `dⁿ + Δt vⁿ` ([`Predictor::Linear`]) or `dⁿ`, with the
/// last step's velocity. Every iteration the solid's residual must carry the forces the
/// fluid handed over (`interface.force_mismatch`: the transfer is conservative), and on
/// the accepted iterate the solid must be in equilibrium with them
/// (`interface_imbalance` ≤ [`MAX_IMBALANCE`]) and every process at the coupler's time,
/// as in [`explicit`].
pub fn implicit(
    mut ale: Ale,
    settings: &Implicit,
    rec: &mut Recorder,
    run_id: u64,
    t_end: f64,
    ck: &Checkpoints,
) -> Result<serde_json::Value, Error> {
    let steps_n = ale.fluid.ready.steps;
    for p in [&*ale.solid, &*ale.grid] {
        if p.ready.steps != steps_n {
            return Err(Error::new(format!(
                "{} takes {} steps, {} takes {}: a coupled run needs the same steps",
                ale.fluid.name, steps_n, p.name, p.ready.steps
            )));
        }
    }
    let mut run = ImplicitRun::new(&ale, settings);
    if let Some(c) = &ck.start {
        run.restore(c)?;
    }
    for step in steps(t_end, steps_n).skip(ck.first()) {
        run.step(&mut ale, settings, rec, run_id, step, t_end)?;
        let procs = &mut [&mut *ale.grid, &mut *ale.fluid, &mut *ale.solid];
        commit(procs, rec, run_id, step)?;
        ck.after_commit(procs, rec, run_id, step, |c| run.save(c))?;
    }
    Ok(run.summary(&ale, settings))
}

/// One Dirichlet–Neumann pass `x̃ = H(x)` of [`implicit`]: the solid's new interface
/// displacement and velocity, the fluid's forces, and what the checks need.
struct Pass {
    d_tilde: Vec<f64>,
    v_tilde: Vec<f64>,
    /// `x̃`: `d̃` (and `Δt ṽ` with the solid's wall velocity)
    x_tilde: Vec<f64>,
    forces: Vec<f64>,
    /// the interface displacement residual `‖d̃ − d‖` and its relative size
    r_norm: f64,
    residual: f64,
    /// the solid's and the grid's StepDone
    solid_done: Message,
    grid_done: Message,
    /// the seconds each process (fluid, solid, grid) took
    spent: [f64; 3],
}

/// The state of an [`implicit`] run between steps (what a checkpoint holds) and its
/// tallies for the summary.
struct ImplicitRun {
    acc: crate::acceleration::Accelerator,
    /// the interface displacement and velocity of the last step (the predictor's)
    d_n: Vec<f64>,
    v_n: Vec<f64>,
    checks: ForceChecks,
    quality_at: Option<usize>,
    iterations: Vec<usize>,
    unconverged: Vec<u64>,
    min_quality: f64,
    worst_residual: f64,
    per_process: [f64; 3],
    peak: [f64; 3],
    /// exchange nodes, and the length of an iterate
    n: usize,
    len: usize,
}

impl ImplicitRun {
    fn new(ale: &Ale, settings: &Implicit) -> ImplicitRun {
        let n = ale.solid_to_fluid.to.len();
        ImplicitRun {
            acc: crate::acceleration::Accelerator::new(settings.acceleration.clone()),
            d_n: vec![0.0; 3 * n],
            v_n: vec![0.0; 3 * n],
            checks: ForceChecks::new(ale.solid),
            quality_at: ale.grid.report_index("min_scaled_jacobian"),
            iterations: Vec::new(),
            unconverged: Vec::new(),
            min_quality: f64::INFINITY,
            worst_residual: 0.0,
            per_process: [0.0; 3],
            peak: [0.0; 3],
            n,
            len: 3 * n * (1 + usize::from(settings.solid_velocity)),
        }
    }

    /// A continued run: the interface state, the accelerator and the tallies of the
    /// checkpoint.
    fn restore(&mut self, c: &Checkpoint) -> Result<(), Error> {
        let e = Error::new;
        c.get_into("d_n", &mut self.d_n).map_err(e)?;
        c.get_into("v_n", &mut self.v_n).map_err(e)?;
        self.acc.restore_state(c, self.len).map_err(e)?;
        let numbers = |name: &str| c.get(name, None).map_err(Error::new);
        self.iterations = numbers("iterations")?.iter().map(|&k| k as usize).collect();
        self.unconverged = numbers("unconverged")?.iter().map(|&k| k as u64).collect();
        let s = c.get("extremes", Some(2)).map_err(e)?;
        (self.min_quality, self.worst_residual) = (s[0], s[1]);
        self.peak = self.checks.restore(c)?;
        Ok(())
    }

    /// The state [`restore`](Self::restore) reads.
    fn save(&self, c: &mut Checkpoint) -> Result<(), Error> {
        let floats = |v: &[usize]| v.iter().map(|&k| k as f64).collect::<Vec<_>>();
        c.put("d_n", &self.d_n);
        c.put("v_n", &self.v_n);
        self.acc.save_state(c);
        c.put("iterations", &floats(&self.iterations));
        c.put(
            "unconverged",
            &self
                .unconverged
                .iter()
                .map(|&k| k as f64)
                .collect::<Vec<_>>(),
        );
        c.put("extremes", &[self.min_quality, self.worst_residual]);
        self.checks.save(c, self.peak);
        Ok(())
    }

    /// Pass `k` of `step` from the iterate `x`: the grid moves the fluid mesh to the
    /// interface displacement `d`, the fluid solves on it (with the solid's wall
    /// velocity where it is iterated) and hands its interface forces to the solid, which
    /// solves under them.
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &mut self,
        ale: &mut Ale,
        settings: &Implicit,
        rec: &mut Recorder,
        run_id: u64,
        step: Step,
        k: u32,
        x: &[f64],
    ) -> Result<Pass, Error> {
        let (n, dt) = (self.n, step.dt);
        let Ale {
            fluid, solid, grid, ..
        } = ale;
        let waited = [fluid.wait_s, solid.wait_s, grid.wait_s];
        let d = &x[..3 * n];
        let data = [(Kind::Displacement, ale.solid_to_grid.forward(d, 3))];
        let (grid_done, gout) = solve(grid, rec, run_id, step, k, &data)?;
        if let Some(q) = self.quality_at {
            self.min_quality = self.min_quality.min(grid_done.numbers[q]);
        }
        let nodes = output(grid, &gout, Kind::Geometry, 3 * grid.ready.mesh_nodes)?;
        let mut data = vec![(Kind::Geometry, nodes.to_vec())];
        if settings.solid_velocity {
            let v: Vec<f64> = x[3 * n..].iter().map(|w| w / dt).collect();
            data.push((Kind::Velocity, ale.solid_to_fluid.forward(&v, 3)));
        }
        let (_, fout) = solve(fluid, rec, run_id, step, k, &data)?;
        let forces = output(fluid, &fout, Kind::NodalForce, 3 * n)?.to_vec();
        let data = [(Kind::NodalForce, ale.fluid_to_solid.forward(&forces, 3))];
        let (solid_done, sout) = solve(solid, rec, run_id, step, k, &data)?;
        self.checks.transfer(&solid_done, total_force(&forces));
        let d_tilde = output(solid, &sout, Kind::Displacement, 3 * n)?.to_vec();
        let v_tilde = output(solid, &sout, Kind::Velocity, 3 * n)?.to_vec();
        let mut x_tilde = d_tilde.clone();
        if settings.solid_velocity {
            x_tilde.extend(v_tilde.iter().map(|v| dt * v));
        }
        let r: Vec<f64> = d_tilde.iter().zip(d).map(|(a, b)| a - b).collect();
        let r_norm = norm(&r);
        let residual = if r_norm == 0.0 {
            0.0
        } else {
            r_norm / norm(&d_tilde).max(1e-300)
        };
        if !residual.is_finite() {
            return Err(Error::new(format!(
                "step {} iteration {k}: the interface residual is {residual} (the solid's displacement overflowed)",
                step.index + 1
            )));
        }
        let spent = [
            fluid.wait_s - waited[0],
            solid.wait_s - waited[1],
            grid.wait_s - waited[2],
        ];
        for (a, b) in self.per_process.iter_mut().zip(spent) {
            *a += b;
        }
        Ok(Pass {
            d_tilde,
            v_tilde,
            x_tilde,
            forces,
            r_norm,
            residual,
            solid_done,
            grid_done,
            spent,
        })
    }

    /// One time step: coupling iterations from the predictor until the interface
    /// residual (and the force change, where asked) meets the tolerance or the
    /// iterations run out; the accepted iterate checked (the solid's equilibrium, every
    /// process's time) and, unconverged, stopped or counted as the scene says.
    fn step(
        &mut self,
        ale: &mut Ale,
        settings: &Implicit,
        rec: &mut Recorder,
        run_id: u64,
        step: Step,
        t_end: f64,
    ) -> Result<(), Error> {
        self.acc.begin_step();
        let dt = step.dt;
        let mut x: Vec<f64> = match settings.predictor {
            Predictor::Constant => self.d_n.clone(),
            Predictor::Linear => (self.d_n.iter().zip(&self.v_n))
                .map(|(d, v)| d + dt * v)
                .collect(),
        };
        if settings.solid_velocity {
            x.extend(self.v_n.iter().map(|v| dt * v));
        }
        let mut history = Vec::new();
        let mut last_forces: Option<Vec<f64>> = None;
        let mut k = 0u32;
        let (converged, pass) = loop {
            if k > 0 {
                for p in [&mut *ale.grid, &mut *ale.fluid, &mut *ale.solid] {
                    let m = Message::new(Kind::Rollback, run_id, step.index, step.t, "", &[]);
                    p.send(rec, &m.iteration(k))?;
                }
            }
            let pass = self.pass(ale, settings, rec, run_id, step, k, &x)?;
            let forces = &pass.forces;
            let force_change = last_forces.as_ref().map(|f| {
                let df: Vec<f64> = forces.iter().zip(f).map(|(a, b)| a - b).collect();
                norm(&df) / norm(forces).max(1e-300)
            });
            history.push(pass.residual);
            let converged = (pass.residual <= settings.tolerance
                || pass.r_norm <= settings.absolute_tolerance)
                && settings
                    .force_tolerance
                    .is_none_or(|ft| force_change.is_some_and(|c| c <= ft));
            let last = k as usize + 1 >= settings.max_iterations;
            if !converged && !last {
                x = self.acc.update(&x, &pass.x_tilde)?;
            }
            let (f, s, g) = (&ale.fluid.name, &ale.solid.name, &ale.grid.name);
            rec.diagnostics(&json!({
                "step": step.index,
                "iteration": k,
                "t": step.t,
                "residual": pass.residual,
                "force_change": force_change,
                "relaxation": self.acc.relaxation(),
                "columns": self.acc.columns,
                "filtered": self.acc.filtered,
                "converged": converged,
                "solve_s": {f.clone(): pass.spent[0], s.clone(): pass.spent[1], g.clone(): pass.spent[2]},
            }))?;
            if converged || last {
                break (converged, pass);
            }
            last_forces = Some(pass.forces);
            k += 1;
        };
        let total = total_force(&pass.forces);
        if norm(&total) > norm(&self.peak) {
            self.peak = total;
        }
        self.checks
            .equilibrium(&pass.solid_done, &ale.solid.name, step.index + 1)?;
        let scale = t_end.abs().max(1.0);
        // (a steady fluid's time is nominal)
        for (p, done) in [
            (&*ale.grid, &pass.grid_done),
            (&*ale.solid, &pass.solid_done),
        ] {
            let time = done.header.time;
            if (time - step.t).abs() > 1e-9 * scale {
                return Err(Error::new(format!(
                    "step {}: {} is at t = {time}, the coupler at t = {}",
                    step.index + 1,
                    p.name,
                    step.t
                )));
            }
        }
        let its = k as usize + 1;
        let residual = *history.last().expect("one");
        if !converged {
            let h: Vec<String> = history.iter().map(|r| format!("{r:.3e}")).collect();
            match settings.on_nonconvergence {
                OnNonConvergence::Stop => {
                    return Err(Error::new(format!(
                        "step {} (t = {}): the coupling did not converge in {its} iterations (tolerance {:.1e}); residual history {} (coupling.max_iterations, a stronger coupling.acceleration, or coupling.on_nonconvergence = \"continue\")",
                        step.index + 1,
                        step.t,
                        settings.tolerance,
                        h.join(" ")
                    )));
                }
                OnNonConvergence::Continue => {
                    eprintln!(
                        "[coupler] warning: step {} (t = {}) not converged in {its} iterations: residual {residual:.3e}",
                        step.index + 1,
                        step.t,
                    );
                    self.unconverged.push(step.index + 1);
                }
            }
        }
        self.worst_residual = self.worst_residual.max(residual);
        self.iterations.push(its);
        eprintln!(
            "[coupler] step {}/{} t = {:.4e}: {its} coupling iterations, residual {residual:.2e}",
            step.index + 1,
            ale.fluid.ready.steps,
            step.t,
        );
        self.d_n = pass.d_tilde;
        self.v_n = pass.v_tilde;
        Ok(())
    }

    /// The interface part of the coupler's summary.
    fn summary(&self, ale: &Ale, settings: &Implicit) -> serde_json::Value {
        let total: usize = self.iterations.iter().sum();
        let (f, s, g) = (&ale.fluid.name, &ale.solid.name, &ale.grid.name);
        let spent = self.per_process;
        json!({
            "scheme": "implicit",
            "acceleration": settings.acceleration.name(),
            "nodes": self.n,
            "tolerance": settings.tolerance,
            "iterations": self.iterations,
            "coupling_iterations": total,
            "iterations_mean": total as f64 / self.iterations.len().max(1) as f64,
            "iterations_max": self.iterations.iter().copied().max().unwrap_or(0),
            "unconverged_steps": self.unconverged,
            "max_final_residual": self.worst_residual,
            "force_mismatch": self.checks.mismatch,
            "interface_imbalance": self.checks.imbalance,
            "min_scaled_jacobian": self.quality_at.is_some().then_some(self.min_quality),
            "peak_wall_force": self.peak,
            "solve_s": {f.clone(): spent[0], s.clone(): spent[1], g.clone(): spent[2]},
        })
    }
}
