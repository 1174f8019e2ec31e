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
    if needed.len() > 1 {
        return Err(Error::new(format!(
            "{name}: sections {needed:?}: coupled fluid-solid scenes (interface exchange) are not implemented yet; a scene has one of [fluid], [solid]"
        )));
    }
    let timeout = Duration::from_secs_f64(coupling.timeout_s.unwrap_or(3600.0).max(0.001));
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| Error::new(format!("{}: cannot create: {e}", opts.out.display())))?;
    let mut rec = Recorder::create(&opts.out.join("exchange.mcap"))?;
    let run_id = wire::new_run_id();
    let mut procs: Vec<Process> = Vec::new();
    let result = drive(
        &table, &header, &coupling, &needed, opts, run_id, timeout, &mut rec, &mut procs,
    );
    match result {
        Ok(summaries) => {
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
) -> Result<Vec<serde_json::Value>, Error> {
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
        section.insert("serve".into(), toml::Value::Table(serve));
        let text = toml::to_string(&section).map_err(|e| Error::new(format!("setup: {e}")))?;
        p.send(rec, &Message::new(Kind::Setup, run_id, 0, 0.0, &text, &[]))?;
        p.receive(rec, &[Kind::Ready])?;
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
            // the process knows how many levels it has: it stops asking after the last
            if is_last(p, &r, header) {
                done[k] = true;
            }
        }
        rec.flush()?;
        step += 1;
    }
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

/// Whether a StepDone is the process's last level: its time reached the scene's end.
fn is_last(_p: &Process, r: &Message, header: &fem::scene::Header) -> bool {
    r.header.time >= header.t_end * (1.0 - 1e-12)
}
