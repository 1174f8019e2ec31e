//! Coupling schemes: the order of the lifecycle calls (BeginStep, interface data, Solve,
//! StepDone and outputs, Commit) across the participants, per time step.
//!
//! * [`single`]: one process, no interface (a rigid-wall flow, a solid alone);
//! * [`explicit`]: staggered one-way coupling, one iteration per step: the force
//!   provider (the fluid) solves its step and hands its consistent nodal forces on the
//!   interface to the receiver (the solid), through the [`crate::mapping`]; then both
//!   commit. The implicit scheme with sub-iterations and acceleration comes next
//!   (Rollback and repeated Solve are in the protocol).

use crate::mapping::NodeMap;
use crate::process::Process;
use crate::record::Recorder;
use fem::Error;
use serde_json::json;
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
    let msg = |kind: Kind, numbers: &[f64]| {
        Message::new(kind, run_id, step.index, step.t, "", numbers).iteration(k)
    };
    if k == 0 {
        p.send(rec, &msg(Kind::BeginStep, &[step.dt]))?;
    }
    for (kind, values) in data {
        p.send(rec, &msg(*kind, values))?;
    }
    p.send(rec, &msg(Kind::Solve, &[]))?;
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
) -> Result<serde_json::Value, Error> {
    for step in steps(t_end, p.ready.steps) {
        solve(p, rec, run_id, step, 0, &[])?;
        commit(&mut [p], rec, run_id, step)?;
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

pub fn explicit(
    provider: &mut Process,
    receiver: &mut Process,
    map: &NodeMap,
    rec: &mut Recorder,
    run_id: u64,
    t_end: f64,
) -> Result<serde_json::Value, Error> {
    if provider.ready.steps != receiver.ready.steps {
        return Err(Error::new(format!(
            "{} takes {} steps, {} takes {}: a coupled run needs the same steps",
            provider.name, provider.ready.steps, receiver.name, receiver.ready.steps
        )));
    }
    let force_at: Option<Vec<usize>> = ["x", "y", "z"]
        .iter()
        .map(|a| receiver.report_index(&format!("interface_force_{a}")))
        .collect();
    let imbalance_at = receiver.report_index("interface_imbalance");
    let mut worst: Option<f64> = None;
    let mut imbalance: Option<f64> = None;
    let mut peak = [0.0f64; 3];
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for step in steps(t_end, provider.ready.steps) {
        let (done, outputs) = solve(provider, rec, run_id, step, 0, &[])?;
        let forces = &outputs
            .iter()
            .find(|m| m.kind() == Some(Kind::NodalForce))
            .ok_or_else(|| Error::new(format!("{}: sent no nodal_force", provider.name)))?
            .numbers;
        if forces.len() != 3 * map.to.len() {
            return Err(Error::new(format!(
                "{}: nodal_force with {} values for {} interface nodes",
                provider.name,
                forces.len(),
                map.to.len()
            )));
        }
        let total = fem::interface::total(
            &forces
                .chunks(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect::<Vec<_>>(),
        );
        let data = [(Kind::NodalForce, map.forward(forces, 3))];
        let (sd, _) = solve(receiver, rec, run_id, step, 0, &data)?;
        let scale = t_end.abs().max(1.0);
        if (sd.header.time - done.header.time).abs() > 1e-9 * scale {
            return Err(Error::new(format!(
                "step {}: {} is at t = {}, {} at t = {}",
                step.index, provider.name, done.header.time, receiver.name, sd.header.time
            )));
        }
        if let Some(at) = &force_at {
            let applied = [sd.numbers[at[0]], sd.numbers[at[1]], sd.numbers[at[2]]];
            let diff = norm([0, 1, 2].map(|a| applied[a] - total[a]));
            worst = Some(worst.unwrap_or(0.0).max(diff / norm(total).max(1e-300)));
        }
        if let Some(at) = imbalance_at {
            let b = sd.numbers[at];
            if !(b <= MAX_IMBALANCE) {
                return Err(Error::new(format!(
                    "step {}: {} is not in equilibrium with the interface forces: residual {b:.3e} of the largest force at the interface (allowed {MAX_IMBALANCE:.0e})",
                    step.index, receiver.name
                )));
            }
            imbalance = Some(imbalance.unwrap_or(0.0).max(b));
        }
        if norm(total) > norm(peak) {
            peak = total;
        }
        commit(&mut [provider, receiver], rec, run_id, step)?;
    }
    Ok(json!({
        "scheme": "explicit",
        "nodes": map.to.len(),
        "force_mismatch": worst,
        "interface_imbalance": imbalance,
        "peak_wall_force": peak,
    }))
}
