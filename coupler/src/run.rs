//! `coupler run`: read the scene, launch only the processes it needs, drive the steps,
//! record every message, write the summary.
//!
//! A scene's sections say what runs: `[solid]` launches the solid process, `[fluid]` the
//! fluid process (a moving mesh would add the grid process). `[coupling]` holds the
//! coupler's own keys: `timeout_s` (per request, default 3600) and the command of each
//! process (`solid_command`, `fluid_command`; default the workspace binary next to the
//! coupler). Each process gets only the `[scene]` header and its own section, validates
//! them and answers an invalid key with an error that names it.

use crate::process::Process;
use crate::record::Recorder;
use fem::Error;
use serde::Deserialize;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use wire::{Kind, Message};

/// The processes the coupler knows, in launch order.
pub const PROCESSES: [&str; 2] = ["fluid", "solid"];

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    pub timeout_s: Option<f64>,
    pub solid_command: Option<String>,
    pub fluid_command: Option<String>,
    /// "one_way": the fluid's wall forces load the solid every step (rigid fluid domain)
    pub scheme: Option<String>,
    /// the fluid's interface region (default "wall")
    pub fluid_interface: Option<String>,
    /// the solid's interface region (default "inner")
    pub solid_interface: Option<String>,
}

/// The command of a process: the override, the scene's, or the binary next to ours.
pub fn default_command(name: &str) -> String {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(name)))
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| name.to_string())
}

/// What `coupler run` needs besides the scene.
pub struct Options {
    pub out: PathBuf,
    pub sets: Vec<(String, String)>,
    /// command overrides (`--solid-command`)
    pub commands: Vec<(String, String)>,
}

/// Run a scene through the processes; returns the summary written to `out`.
pub fn run(scene_path: &Path, opts: &Options) -> Result<serde_json::Value, Error> {
    let start = Instant::now();
    let name = scene_path.display().to_string();
    let table = fem::scene::read_table(scene_path, &opts.sets)?;
    let header: fem::scene::Header = fem::scene::section(&table, "scene", &name)?;
    let coupling: Coupling = match table.get("coupling") {
        Some(_) => fem::scene::section(&table, "coupling", &name)?,
        None => Coupling::default(),
    };
    let needed: Vec<&str> = PROCESSES
        .into_iter()
        .filter(|p| table.contains_key(*p))
        .collect();
    if needed.is_empty() {
        return Err(Error::new(format!(
            "{name}: no process section (allowed: [fluid], [solid])"
        )));
    }
    if needed.len() > 1 && coupling.scheme.as_deref() != Some("one_way") {
        return Err(Error::new(format!(
            "{name}: [fluid] and [solid]: coupling.scheme = {:?}: allowed \"one_way\" (the fluid's wall forces load the solid; two-way ALE and fictitious-domain coupling are not implemented yet)",
            coupling.scheme.as_deref().unwrap_or("(missing)")
        )));
    }
    let timeout = Duration::from_secs_f64(coupling.timeout_s.unwrap_or(3600.0).max(0.001));
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| Error::new(format!("{}: cannot create: {e}", opts.out.display())))?;
    let mut rec = Recorder::create(&opts.out.join("exchange.mcap"))?;
    let run_id = wire::new_run_id();
    eprintln!("[coupler] run {run_id:x}: {}", needed.join(", "));
    let mut procs: Vec<Process> = Vec::new();
    let result = drive(
        &table, &header, &coupling, &needed, opts, run_id, timeout, &mut rec, &mut procs,
    );
    match result {
        Ok((summaries, interface)) => {
            let mut per = serde_json::Map::new();
            let mut exchange_s = 0.0;
            for (p, s) in procs.into_iter().zip(summaries) {
                exchange_s += p.exchange_s;
                per.insert(
                    p.name.clone(),
                    json!({
                        "command": p.command,
                        "wait_s": p.wait_s,
                        "exchange_s": p.exchange_s,
                        "messages": p.messages,
                        "summary": s,
                    }),
                );
                p.finish(Duration::from_secs(10));
            }
            rec.finish()?;
            let summary = json!({
                "scene": header.name,
                "run_id": format!("{run_id:x}"),
                "wall_s": start.elapsed().as_secs_f64(),
                "exchange_s": exchange_s,
                "interface": interface,
                "coupling_iterations": 0,
                "messages": rec.messages,
                "logged_bytes": rec.bytes,
                "processes": per,
            });
            let text = serde_json::to_string_pretty(&summary).expect("json");
            fem::io::write_atomic(&opts.out.join("summary.json"), text.as_bytes())?;
            Ok(summary)
        }
        Err(e) => {
            for p in procs {
                p.kill();
            }
            // a killed process leaves its ports in shared memory: clean them now
            wire::remove_dead_nodes();
            rec.finish()?;
            Err(e)
        }
    }
}

/// Launch, set up and step every process; their summaries.
fn drive(
    table: &toml::Table,
    header: &fem::scene::Header,
    coupling: &Coupling,
    needed: &[&str],
    opts: &Options,
    run_id: u64,
    timeout: Duration,
    rec: &mut Recorder,
    procs: &mut Vec<Process>,
) -> Result<(Vec<serde_json::Value>, serde_json::Value), Error> {
    let coupled = needed.len() > 1;
    for &p in needed {
        let command = opts
            .commands
            .iter()
            .find(|(k, _)| k == p)
            .map(|(_, c)| c.clone())
            .or_else(|| match p {
                "solid" => coupling.solid_command.clone(),
                _ => coupling.fluid_command.clone(),
            })
            .unwrap_or_else(|| default_command(p));
        procs.push(Process::launch(p, &command, run_id, timeout)?);
    }
    // handshake and setup: each process gets the header and its own section
    let mut geometry = Vec::new();
    for p in procs.iter_mut() {
        let hello = p.receive(rec, &[Kind::Hello])?;
        if !hello.text.contains("protocol=1") {
            return Err(Error::new(format!(
                "{}: speaks '{}', not protocol 1",
                p.name, hello.text
            )));
        }
        let mut section = toml::Table::new();
        section.insert("scene".into(), table["scene"].clone());
        section.insert(p.name.clone(), table[&p.name].clone());
        let mut serve = toml::Table::new();
        let dir = opts.out.join(&p.name);
        serve.insert("out".into(), toml::Value::String(dir.display().to_string()));
        if coupled {
            let region = match p.name.as_str() {
                "fluid" => coupling.fluid_interface.clone().unwrap_or("wall".into()),
                _ => coupling.solid_interface.clone().unwrap_or("inner".into()),
            };
            serve.insert("interface".into(), toml::Value::String(region));
        }
        section.insert("serve".into(), toml::Value::Table(serve));
        let text = toml::to_string(&section).map_err(|e| Error::new(format!("setup: {e}")))?;
        p.send(rec, &Message::new(Kind::Setup, run_id, 0, 0.0, &text, &[]))?;
        geometry.push(p.receive(rec, &[Kind::Ready])?.numbers);
    }
    if coupled {
        return one_way(header, run_id, rec, procs, &geometry);
    }
    // steps: a single-physics process reports each of its levels
    let mut step = 0u64;
    let mut done = vec![false; procs.len()];
    while done.iter().any(|d| !d) {
        for (k, p) in procs.iter_mut().enumerate() {
            if done[k] {
                continue;
            }
            let t = header.t_end * step as f64 / header.steps.max(1) as f64;
            p.send(
                rec,
                &Message::new(Kind::BeginStep, run_id, step, t, "", &[]),
            )?;
            let r = p.receive(rec, &[Kind::StepDone])?;
            if r.header.step != step {
                return Err(Error::new(format!(
                    "{}: reported step {} for step {step}",
                    p.name, r.header.step
                )));
            }
            // the process's last level reaches the scene's end time
            if r.header.time >= header.t_end * (1.0 - 1e-12) {
                done[k] = true;
            }
        }
        rec.flush()?;
        step += 1;
    }
    let summaries = shut_down(rec, procs, run_id, step)?;
    Ok((summaries, serde_json::Value::Null))
}

/// Shut every process down and collect its summary.
fn shut_down(
    rec: &mut Recorder,
    procs: &mut [Process],
    run_id: u64,
    step: u64,
) -> Result<Vec<serde_json::Value>, Error> {
    let mut summaries = Vec::new();
    for p in procs.iter_mut() {
        p.send(
            rec,
            &Message::new(Kind::Shutdown, run_id, step, 0.0, "", &[]),
        )?;
        let s = p.receive(rec, &[Kind::Summary])?;
        p.send(
            rec,
            &Message::new(Kind::Shutdown, run_id, step, 0.0, "", &[]),
        )?;
        summaries.push(
            serde_json::from_str(&s.text)
                .map_err(|e| Error::new(format!("{}: summary is not JSON: {e}", p.name)))?,
        );
    }
    Ok(summaries)
}

/// Match two interface node sets by position: for each fluid node the solid node at the
/// same place (the meshes conform at the interface).
pub fn match_interface(fluid: &[f64], solid: &[f64]) -> Result<Vec<usize>, Error> {
    use std::collections::HashMap;
    let scale = fluid
        .iter()
        .chain(solid)
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    let tol = 1e-8 * scale;
    let key = |c: &[f64]| [0, 1, 2].map(|k| (c[k] / tol).round() as i64);
    let index: HashMap<[i64; 3], usize> = solid
        .chunks(3)
        .enumerate()
        .map(|(j, c)| (key(c), j))
        .collect();
    if fluid.len() != solid.len() {
        return Err(Error::new(format!(
            "the interface does not conform: the fluid has {} interface nodes, the solid {}",
            fluid.len() / 3,
            solid.len() / 3
        )));
    }
    fluid
        .chunks(3)
        .map(|c| {
            index.get(&key(c)).copied().ok_or_else(|| {
                Error::new(format!(
                    "the interface does not conform: the fluid node at {c:?} has no solid node there"
                ))
            })
        })
        .collect()
}

/// One-way coupling (rigid fluid domain): per step the fluid's wall forces (consistent
/// nodal forces, conservative) go node by node to the solid's interface, which the
/// solid solves under them. The solid reports the total force it applied; the coupler
/// checks it against the fluid's.
fn one_way(
    header: &fem::scene::Header,
    run_id: u64,
    rec: &mut Recorder,
    procs: &mut [Process],
    geometry: &[Vec<f64>],
) -> Result<(Vec<serde_json::Value>, serde_json::Value), Error> {
    let (fi, si) = (
        procs.iter().position(|p| p.name == "fluid").expect("fluid"),
        procs.iter().position(|p| p.name == "solid").expect("solid"),
    );
    let map = match_interface(&geometry[fi], &geometry[si])?;
    let mut worst: f64 = 0.0;
    let mut peak = [0.0f64; 3];
    let mut step = 0u64;
    loop {
        let t = header.t_end * step as f64 / header.steps.max(1) as f64;
        let fluid = &mut procs[fi];
        fluid.send(
            rec,
            &Message::new(Kind::BeginStep, run_id, step, t, "", &[]),
        )?;
        let done = fluid.receive(rec, &[Kind::StepDone])?;
        let tr = fluid.receive(rec, &[Kind::Traction])?;
        if tr.numbers.len() != geometry[fi].len() {
            return Err(Error::new(format!(
                "fluid: traction with {} values for {} interface nodes",
                tr.numbers.len(),
                geometry[fi].len() / 3
            )));
        }
        let mut forces = vec![0.0; tr.numbers.len()];
        let mut total = [0.0; 3];
        for (i, &j) in map.iter().enumerate() {
            for a in 0..3 {
                forces[3 * j + a] = tr.numbers[3 * i + a];
                total[a] += tr.numbers[3 * i + a];
            }
        }
        let solid = &mut procs[si];
        solid.send(
            rec,
            &Message::new(Kind::Traction, run_id, step, done.header.time, "", &forces),
        )?;
        solid.send(
            rec,
            &Message::new(Kind::BeginStep, run_id, step, done.header.time, "", &[]),
        )?;
        let sd = solid.receive(rec, &[Kind::StepDone])?;
        if sd.numbers.len() >= 5 {
            let norm = total.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-300);
            let diff = (0..3)
                .map(|a| (sd.numbers[2 + a] - total[a]).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max(diff / norm);
        }
        if total.iter().map(|v| v * v).sum::<f64>() > peak.iter().map(|v| v * v).sum::<f64>() {
            peak = total;
        }
        rec.flush()?;
        if done.header.time >= header.t_end * (1.0 - 1e-12) {
            break;
        }
        step += 1;
    }
    let summaries = shut_down(rec, procs, run_id, step + 1)?;
    Ok((
        summaries,
        json!({
            "scheme": "one_way",
            "nodes": map.len(),
            "force_mismatch": worst,
            "peak_wall_force": peak,
        }),
    ))
}
