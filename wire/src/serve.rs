//! The process side of the conversation, shared by every process's `serve` command: the
//! messages of the coupler mapped to the calls of a [`Participant`] — the lifecycle of
//! one solver (`begin_step` → `solve` → interface outputs → `commit` or `rollback`). No
//! callbacks and no loop of the solver's own: the coupler's messages set the rhythm.
//!
//! Hello → Setup → Ready (or Error naming the bad key) → per step: BeginStep, then per
//! coupling iteration the interface data and Solve → StepDone and the outputs (Rollback
//! before a repeated Solve; in a Krylov multiplier solve, Compliance requests — a
//! direction each — answered by the compliance applied to it), then Commit → … →
//! Shutdown → Summary.

use crate::checkpoint::Checkpoint;
use crate::{Kind, Link, Message, Side};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The key a served process adds to its summary: the seconds it spent on the coupler's
/// messages of the steps (BeginStep to Commit, Compliance, Checkpoint), on its own clock.
pub const SERVED_BUSY: &str = "served_busy_s";

/// The `serve` subcommand of every process binary.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// The coupler's run id (hexadecimal)
    #[arg(long)]
    pub run_id: String,
    /// This process's name in the run (default: the process's own)
    #[arg(long)]
    pub name: Option<String>,
    /// Seconds to wait for the coupler before giving up
    #[arg(long, default_value_t = 3600.0)]
    pub timeout: f64,
}

impl ServeArgs {
    /// Run `serve(run id, name, timeout)` (a bad run id is a usage error, a failed run a
    /// run failure: [`crate::cli`]); the process's name defaults to `program`.
    pub fn run(
        self,
        serve: impl FnOnce(u64, &str, Duration) -> Result<(), String>,
    ) -> Result<String, crate::cli::Failure> {
        use crate::cli::Failure;
        let id = u64::from_str_radix(&self.run_id, 16).map_err(|_| {
            Failure::Usage(format!(
                "--run-id {}: not a hexadecimal number",
                self.run_id
            ))
        })?;
        let program = std::env::args()
            .next()
            .and_then(|a| {
                std::path::Path::new(&a)
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
            })
            .unwrap_or_default();
        let name = self.name.as_deref().unwrap_or(&program);
        serve(id, name, Duration::from_secs_f64(self.timeout.max(0.0))).map_err(Failure::Run)?;
        Ok(String::new())
    }
}

/// What a process tells the coupler in its Ready.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ready {
    /// time steps the process takes (the coupler steps them all)
    pub steps: usize,
    /// names of the numbers of each StepDone, in order
    pub report: Vec<String>,
    /// kinds the process sends after each StepDone, in order
    pub outputs: Vec<Kind>,
    /// the interface region (empty: none)
    pub interface: String,
    /// exchange-node coordinates, x y z per node
    pub coordinates: Vec<f64>,
    /// the process's whole mesh, where the coupler must check that two processes share
    /// it (the fluid and the grid of an ALE run): its node count and a checksum of its
    /// node coordinates ([`mesh_checksum`]); 0 when not given
    pub mesh_nodes: usize,
    pub mesh_checksum: u64,
}

/// A checksum of mesh node coordinates (FNV-1a over the bits of x y z per node): two
/// processes that built the same mesh give the same number.
pub fn mesh_checksum(nodes: &[[f64; 3]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in nodes.iter().flatten() {
        // -0.0 and 0.0 are the same coordinate
        let bits = if *x == 0.0 { 0 } else { x.to_bits() };
        for b in bits.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

impl Ready {
    /// The Ready message.
    pub fn message(&self, run_id: u64) -> Message {
        let strings =
            |v: Vec<String>| toml::Value::Array(v.into_iter().map(toml::Value::String).collect());
        let mut t = toml::Table::new();
        t.insert("steps".into(), toml::Value::Integer(self.steps as i64));
        t.insert("report".into(), strings(self.report.clone()));
        let outputs = self.outputs.iter().map(|k| k.name().to_string()).collect();
        t.insert("outputs".into(), strings(outputs));
        t.insert(
            "interface".into(),
            toml::Value::String(self.interface.clone()),
        );
        let nodes = (self.coordinates.len() / 3) as i64;
        t.insert("interface_nodes".into(), toml::Value::Integer(nodes));
        if self.mesh_nodes > 0 {
            t.insert(
                "mesh_nodes".into(),
                toml::Value::Integer(self.mesh_nodes as i64),
            );
            t.insert(
                "mesh_checksum".into(),
                toml::Value::String(format!("{:016x}", self.mesh_checksum)),
            );
        }
        let text = toml::to_string(&t).expect("a table serializes");
        Message::new(Kind::Ready, run_id, 0, 0.0, &text, &self.coordinates)
    }

    /// Read a Ready message (an error names what is missing or wrong).
    pub fn parse(m: &Message) -> Result<Ready, String> {
        let t: toml::Table =
            toml::from_str(&m.text).map_err(|e| format!("Ready is not TOML: {e}"))?;
        let strings = |key: &str| -> Result<Vec<String>, String> {
            t.get(key)
                .and_then(|v| v.as_array())
                .ok_or_else(|| format!("Ready has no list '{key}'"))?
                .iter()
                .map(|v| {
                    v.as_str()
                        .map(str::to_string)
                        .ok_or_else(|| format!("Ready '{key}': {v} is not a string"))
                })
                .collect()
        };
        let steps = t
            .get("steps")
            .and_then(|v| v.as_integer())
            .filter(|&n| n >= 0)
            .ok_or("Ready has no 'steps' (a non-negative integer)")? as usize;
        let outputs = strings("outputs")?
            .iter()
            .map(|name| {
                Kind::ALL
                    .into_iter()
                    .find(|k| k.name() == name)
                    .ok_or_else(|| format!("Ready 'outputs': unknown kind '{name}'"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let nodes = t
            .get("interface_nodes")
            .and_then(|v| v.as_integer())
            .unwrap_or(0);
        if nodes < 0 || m.numbers.len() as i64 != nodes.saturating_mul(3) {
            return Err(format!(
                "Ready: {} coordinates for {nodes} interface nodes (3 per node expected)",
                m.numbers.len()
            ));
        }
        Ok(Ready {
            steps,
            report: strings("report")?,
            outputs,
            interface: t
                .get("interface")
                .and_then(|v| v.as_str())
                .unwrap_or("")
                .to_string(),
            coordinates: m.numbers.clone(),
            mesh_nodes: t
                .get("mesh_nodes")
                .and_then(|v| v.as_integer())
                .filter(|&n| n >= 0)
                .unwrap_or(0) as usize,
            mesh_checksum: match t.get("mesh_checksum").and_then(|v| v.as_str()) {
                Some(h) => u64::from_str_radix(h, 16)
                    .map_err(|_| format!("Ready 'mesh_checksum' = {h:?}: not hexadecimal"))?,
                None => 0,
            },
        })
    }
}

/// The lifecycle of one process's run, step by step (what a coupling library asks of an
/// adapter): the drivers `fluid::run::FluidRun` and `solid::run::SolidRun` implement it,
/// standalone runs are [`run_all`] over it, and serve mode calls it on the coupler's
/// messages.
pub trait Lifecycle {
    type Error: std::fmt::Display;
    type Summary: serde::Serialize;
    /// Time steps of the run.
    fn steps(&self) -> usize;
    /// The end time of the step begun (or the last committed one).
    fn time(&self) -> f64;
    /// Begin the next step.
    fn begin_step(&mut self) -> Result<(), Self::Error>;
    /// Solve the step begun from the current iterate; the Newton iterations.
    fn solve(&mut self) -> Result<usize, Self::Error>;
    /// Back to the start of the step begun.
    fn rollback(&mut self);
    /// Accept the step solved and write its output files.
    fn commit(&mut self) -> Result<(), Self::Error>;
    /// The summary of the run so far (also written to the output directory).
    fn finish(&mut self) -> Result<Self::Summary, Self::Error>;
    /// Steps committed (a continued run: from its checkpoint's).
    fn done(&self) -> usize;
    /// Whether the scene asks for a checkpoint after `step` steps (a standalone run; the
    /// coupler decides for a coupled one).
    fn checkpoint_due(&self, step: usize) -> bool;
    /// The committed state, to continue from ([`crate::checkpoint`]).
    fn checkpoint(&self) -> Result<Checkpoint, String>;
    /// Continue from a checkpoint, before the first step begun; a checkpoint of another
    /// process, scene or step length is refused, naming what differs.
    fn restore(&mut self, checkpoint: &Checkpoint) -> Result<(), String>;
}

/// Every step begun, solved once and committed: a standalone run; its summary. With an
/// output directory `out`, a checkpoint of the process `name` is written after each
/// step where the scene asks for one ([`Lifecycle::checkpoint_due`]) (`out/checkpoints/step-NNNNNN/NAME.ckpt`); a run
/// restored from one goes on from its step.
pub fn run_all<L: Lifecycle>(
    mut run: L,
    name: &str,
    out: Option<&Path>,
) -> Result<L::Summary, L::Error>
where
    L::Error: From<String>,
{
    while run.done() < run.steps() {
        run.begin_step()?;
        run.solve()?;
        run.commit()?;
        if let Some(dir) = out.filter(|_| run.checkpoint_due(run.done())) {
            let started = std::time::Instant::now();
            let file = crate::checkpoint::directory(dir, run.done()).join(format!("{name}.ckpt"));
            let c = run.checkpoint()?;
            c.write(&file)?;
            let mb = c.arrays.values().map(Vec::len).sum::<usize>() as f64 * 8e-6;
            eprintln!(
                "[{name}] checkpoint after step {}: {} ({mb:.2} MB, {:.3} s)",
                c.step,
                file.display(),
                started.elapsed().as_secs_f64()
            );
        }
    }
    run.finish()
}

/// One process as the coupler drives it: its run's [`Lifecycle`] plus what it says in
/// its Ready and does with interface data. Each coupler message is one call; an error is
/// sent back as an Error message and ends the process.
pub trait Participant: Lifecycle {
    /// What the Ready says.
    fn ready(&self) -> Ready;
    /// Take the interface data sent since the last Solve (or the BeginStep) and solve
    /// the step; the StepDone numbers, as named in the Ready.
    fn solve_with(&mut self, data: &[Message]) -> Result<Vec<f64>, String>;
    /// The interface outputs of the step solved, the kinds named in the Ready in order.
    fn outputs(&mut self) -> Result<Vec<(Kind, Vec<f64>)>, String> {
        Ok(Vec::new())
    }
    /// The interface compliance of the iteration solved applied to the direction `d`
    /// (`C K⁻¹ Cᵀ d`, one value per multiplier unknown): the operator of the coupler's
    /// Krylov multiplier solve (`[serve] compliance = "operator"`).
    fn apply_compliance(&mut self, d: &[f64]) -> Result<Vec<f64>, String> {
        Err(format!(
            "a Compliance request ({} values): this process gives no compliance operator",
            d.len()
        ))
    }
}

/// `[serve] compliance`: "dense" (the default: the Compliance output, one column per
/// multiplier unknown) or "operator" (applied to the directions of the coupler's Krylov
/// multiplier solve).
pub fn compliance_operator(text: &str) -> Result<bool, String> {
    match serve_key(text, "compliance").as_deref() {
        None | Some("dense") => Ok(false),
        Some("operator") => Ok(true),
        Some(v) => Err(format!(
            "[serve] compliance = {v:?}: allowed \"dense\" or \"operator\""
        )),
    }
}

/// The data kinds that may precede a Solve.
pub const DATA: [Kind; 7] = [
    Kind::NodalForce,
    Kind::Response,
    Kind::Traction,
    Kind::Velocity,
    Kind::Displacement,
    Kind::GridVelocity,
    Kind::Geometry,
];

const SHUT_DOWN: &str = "shut down by the coupler";

/// Wait for the next message of one of `kinds`; a Shutdown ends the run.
fn expect(link: &Link, kinds: &[Kind], timeout: Duration) -> Result<Message, String> {
    let start = Instant::now();
    loop {
        let left = timeout.saturating_sub(start.elapsed());
        if left.is_zero() {
            return Err(format!(
                "no message from the coupler in {:.0} s (waiting for {:?})",
                timeout.as_secs_f64(),
                kinds
            ));
        }
        if let Some(m) = link
            .receive(left.min(Duration::from_millis(500)))
            .map_err(|e| format!("from the coupler: {e}"))?
        {
            let k = m.kind().expect("validated");
            if kinds.contains(&k) {
                return Ok(m);
            }
            if k == Kind::Shutdown {
                return Err(SHUT_DOWN.into());
            }
            return Err(format!(
                "unexpected {} from the coupler (waiting for {kinds:?})",
                k.name()
            ));
        }
    }
}

/// The steps: the coupler's messages as calls of `p`, until Shutdown; `busy` gathers
/// the seconds spent on them (from each message's arrival to the wait for the next).
fn steps<P: Participant>(
    link: &Link,
    run_id: u64,
    name: &str,
    p: &mut P,
    timeout: Duration,
    busy: &mut f64,
) -> Result<(), String> {
    let mut kinds = DATA.to_vec();
    kinds.extend([
        Kind::BeginStep,
        Kind::Compliance,
        Kind::Solve,
        Kind::Rollback,
        Kind::Commit,
        Kind::Checkpoint,
        Kind::Shutdown,
    ]);
    let text = |e: P::Error| e.to_string();
    let mut data = Vec::new();
    let mut step = None;
    let mut solved = false;
    let mut arrived: Option<Instant> = None;
    loop {
        if let Some(t) = arrived {
            *busy += t.elapsed().as_secs_f64();
        }
        let m = expect(link, &kinds, timeout)?;
        arrived = Some(Instant::now());
        let kind = m.kind().expect("validated");
        let h = m.header;
        if !matches!(kind, Kind::Shutdown | Kind::BeginStep | Kind::Checkpoint)
            && step != Some(h.step)
        {
            return Err(format!(
                "{} for step {} while step {} is begun",
                kind.name(),
                h.step,
                step.map_or("none".to_string(), |s| s.to_string())
            ));
        }
        match kind {
            Kind::Shutdown => return Ok(()),
            Kind::BeginStep => {
                data.clear();
                step = Some(h.step);
                solved = false;
                p.begin_step().map_err(text)?;
            }
            Kind::Solve => {
                let n = h.step;
                let mut numbers = p.solve_with(&data)?;
                if fault_step() == Some(n) {
                    // (fault injection: the receiver must refuse it)
                    if let Some(x) = numbers.first_mut() {
                        *x = f64::NAN;
                    }
                }
                solved = true;
                data.clear();
                let time = p.time();
                let done = Message::new(Kind::StepDone, run_id, n, time, "", &numbers);
                let outputs = p.outputs()?;
                // one wake-up, with the last message of the reply
                match outputs.is_empty() {
                    true => link.send(&done.iteration(h.iteration))?,
                    false => link.post(&done.iteration(h.iteration))?,
                }
                let last = outputs.len().saturating_sub(1);
                for (i, (k, values)) in outputs.into_iter().enumerate() {
                    let out = Message::new(k, run_id, n, time, "", &values).iteration(h.iteration);
                    match i == last {
                        true => link.send(&out)?,
                        false => link.post(&out)?,
                    }
                }
            }
            Kind::Compliance => {
                // the coupler's Krylov multiplier solve: the compliance of the iteration
                // solved applied to a direction
                if !solved || !data.is_empty() {
                    return Err(format!(
                        "Compliance request in step {} before its Solve (a direction for the compliance of the iteration solved)",
                        h.step
                    ));
                }
                let values = p.apply_compliance(&m.numbers)?;
                let reply = Message::new(Kind::Compliance, run_id, h.step, p.time(), "", &values);
                link.send(&reply.iteration(h.iteration))?;
            }
            Kind::Rollback => {
                p.rollback();
                solved = false;
            }
            Kind::Commit => {
                if !solved {
                    return Err(format!("Commit of step {} before it was solved", h.step));
                }
                p.commit().map_err(text)?;
                step = None;
                solved = false;
            }
            Kind::Checkpoint => {
                if step.is_some() {
                    return Err(format!(
                        "Checkpoint while step {} is begun (a checkpoint follows a Commit)",
                        h.step
                    ));
                }
                let file = Path::new(&m.text).join(format!("{name}.ckpt"));
                p.checkpoint()?.write(&file)?;
                let done = Message::new(
                    Kind::Checkpoint,
                    run_id,
                    h.step,
                    p.time(),
                    &file.display().to_string(),
                    &[],
                );
                link.send(&done)?;
            }
            _ => data.push(m),
        }
    }
}

/// Serve run `run_id` as process `name`. `setup` reads the Setup text (the scene header,
/// the process's section and `[serve]`; its error names the key) and the output
/// directory (the Setup's `[serve] out`), and builds the participant; then the
/// coupler's messages drive it.
pub fn serve<P: Participant>(
    run_id: u64,
    name: &str,
    capabilities: &str,
    timeout: Duration,
    setup: impl FnOnce(&str, Option<PathBuf>) -> Result<P, String>,
) -> Result<(), String> {
    // under a wrapper script too, a served process dies with its parent
    crate::lifetime::die_with_parent();
    let link = Link::open(run_id, name, Side::Process)?;
    let send = |kind: Kind, text: &str| link.send(&Message::new(kind, run_id, 0, 0.0, text, &[]));
    send(Kind::Hello, capabilities)?;
    let m = expect(&link, &[Kind::Setup], timeout)?;
    let out = toml_out(&m.text);
    let failed = |e: String| {
        let _ = send(Kind::Error, &e);
        e
    };
    let mut p = setup(&m.text, out).map_err(failed)?;
    // a continued run: the state of the checkpoint `[serve] restart` names
    if let Some(file) = serve_key(&m.text, "restart") {
        let restored = Checkpoint::read(Path::new(&file))
            .and_then(|c| p.restore(&c))
            .map_err(|e| format!("restart from {file}: {e}"));
        restored.map_err(failed)?;
    }
    link.send(&p.ready().message(run_id))?;
    let mut busy = 0.0;
    match steps(&link, run_id, name, &mut p, timeout, &mut busy) {
        Ok(()) => {}
        Err(e) if e == SHUT_DOWN => {}
        Err(e) => return Err(failed(e)),
    }
    let summary = p.finish().map_err(|e| failed(e.to_string()))?;
    // the time the coupler's requests kept this process busy (its own clock: the
    // coupler's summary gives each process's busy and idle time from it)
    let mut summary = serde_json::to_value(&summary).expect("a summary serializes");
    if let Some(map) = summary.as_object_mut() {
        map.insert(SERVED_BUSY.into(), busy.into());
    }
    let summary = serde_json::to_string_pretty(&summary).expect("a summary serializes");
    send(Kind::Summary, &summary)?;
    // keep the ports alive until the coupler has the summary (a sample sent just before
    // exit can be lost): it answers with a last Shutdown
    let _ = expect(&link, &[Kind::Shutdown], Duration::from_secs(5));
    Ok(())
}

/// The variable that makes a served process send a NaN in its StepDone of step `N`
/// (0-based, the protocol's): fault injection for the coupler's tests, which must stop
/// the run naming the process. Unset in normal use.
pub const FAULT_NAN_AT_STEP: &str = "FSI_FAULT_NAN_AT_STEP";

fn fault_step() -> Option<u64> {
    std::env::var(FAULT_NAN_AT_STEP).ok()?.parse().ok()
}

/// `[serve] out` of a Setup text, if any.
fn toml_out(text: &str) -> Option<PathBuf> {
    serve_key(text, "out").map(PathBuf::from)
}

/// A string key of the Setup's `[serve]` table (`out`, `interface`, `restart`).
/// The multipliers (a Traction) and their correction (a Response, optional) of an
/// immersed body's Solve (the fictitious-domain scheme); any other kind is named with
/// `who` (the body) in the error.
pub fn multipliers<'m>(
    data: &'m [Message],
    who: &str,
) -> Result<(&'m [f64], Option<&'m [f64]>), String> {
    let mut lambda = None;
    let mut correction = None;
    for m in data {
        match m.kind() {
            Some(Kind::Traction) => lambda = Some(&m.numbers[..]),
            Some(Kind::Response) => correction = Some(&m.numbers[..]),
            Some(k) => {
                return Err(format!(
                "{}: {who} takes the multipliers (traction) and their correction (response) only",
                k.name()
            ))
            }
            None => return Err("a message of unknown kind".into()),
        }
    }
    let lambda = lambda.ok_or("Solve without the multipliers (a traction, 2 per segment)")?;
    Ok((lambda, correction))
}

pub fn serve_key(text: &str, key: &str) -> Option<String> {
    let t: toml::Table = toml::from_str(text).ok()?;
    t.get("serve")?.get(key)?.as_str().map(str::to_string)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_output_directory_is_read_from_the_serve_table() {
        let t = "[scene]\nname = \"x\"\n[serve]\nout = \"/tmp/a b/solid\"\n[solid]\nout = 1\n";
        assert_eq!(super::toml_out(t), Some("/tmp/a b/solid".into()));
        assert_eq!(super::toml_out("[solid]\nout = 1\n"), None);
    }
}
