//! `coupler run`: read the scene, launch only the processes it needs, set each up, drive
//! the steps through the coupling scheme, record every message, write the summary.
//!
//! The layers (as preCICE's): the wire (communication, [`wire`]) → a participant per
//! process ([`crate::process`]: launch, handshake, capabilities, Ready) → the mapping
//! between interfaces ([`crate::mapping`]) → the coupling scheme ([`crate::scheme`]).
//!
//! Processes are the scene's sections: every top-level table but `[scene]` and
//! `[coupling]` is a process of that name (`[fluid]`, `[solid]`, `[grid]`, or any name
//! whose command speaks the protocol). `[coupling]` holds the coupler's own keys:
//! `scheme` (`"one_way"`: the fluid's interface forces load the solid every step),
//! `timeout_s` (per request, default 3600), `NAME_command` (default: the workspace
//! binary next to the coupler for `fluid`, `solid`; `mesher` for `grid`) and
//! `NAME_interface` (the process's interface region; defaults `wall` for the fluid,
//! `inner` for the solid). Each process gets only the `[scene]` header, its own section
//! and `[serve]`, validates them and answers an invalid key with an error that names it.

use crate::mapping::NodeMap;
use crate::process::Process;
use crate::record::Recorder;
use fem::Error;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What `[coupling]` says.
#[derive(Clone, Debug, Default)]
pub struct Coupling {
    pub timeout_s: Option<f64>,
    pub scheme: Option<String>,
    /// `NAME_command`
    pub commands: Vec<(String, String)>,
    /// `NAME_interface`
    pub interfaces: Vec<(String, String)>,
}

impl Coupling {
    /// Read `[coupling]` for the processes `names`; an unknown key is named with the
    /// allowed ones.
    pub fn parse(
        table: Option<&toml::Value>,
        names: &[String],
        file: &str,
    ) -> Result<Coupling, Error> {
        let mut c = Coupling::default();
        let Some(t) = table else { return Ok(c) };
        let t = t
            .as_table()
            .ok_or_else(|| Error::new(format!("{file}: [coupling] is not a table")))?;
        let string = |k: &str, v: &toml::Value| {
            v.as_str()
                .map(str::to_string)
                .ok_or_else(|| Error::new(format!("{file}: coupling.{k} = {v}: must be a string")))
        };
        for (k, v) in t {
            let per = |suffix: &str| {
                k.strip_suffix(suffix)
                    .filter(|n| names.iter().any(|p| p == n))
                    .map(str::to_string)
            };
            if k == "timeout_s" {
                c.timeout_s = Some(
                    v.as_float()
                        .or(v.as_integer().map(|i| i as f64))
                        .ok_or_else(|| {
                            Error::new(format!(
                                "{file}: coupling.timeout_s = {v}: must be a number"
                            ))
                        })?,
                );
            } else if k == "scheme" {
                c.scheme = Some(string(k, v)?);
            } else if let Some(n) = per("_command") {
                c.commands.push((n, string(k, v)?));
            } else if let Some(n) = per("_interface") {
                c.interfaces.push((n, string(k, v)?));
            } else {
                let allowed: Vec<String> = ["scheme", "timeout_s"]
                    .iter()
                    .map(|s| s.to_string())
                    .chain(
                        names
                            .iter()
                            .flat_map(|n| [format!("{n}_command"), format!("{n}_interface")]),
                    )
                    .collect();
                return Err(Error::new(format!(
                    "{file}: coupling.{k}: unknown key (allowed: {})",
                    allowed.join(", ")
                )));
            }
        }
        Ok(c)
    }

    fn get<'a>(list: &'a [(String, String)], name: &str) -> Option<&'a str> {
        list.iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// The command of a process: the binary of that name next to ours (`grid`: `mesher`).
pub fn default_command(name: &str) -> String {
    let program = if name == "grid" { "mesher" } else { name };
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(program)))
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| program.to_string())
}

/// What `coupler run` needs besides the scene.
pub struct Options {
    pub out: PathBuf,
    pub sets: Vec<(String, String)>,
    /// command overrides (`--solid-command`)
    pub commands: Vec<(String, String)>,
}

/// The scene's processes, its header and its `[coupling]`.
struct Plan {
    header: fem::scene::Header,
    coupling: Coupling,
    names: Vec<String>,
}

fn plan(table: &toml::Table, file: &str) -> Result<Plan, Error> {
    let header: fem::scene::Header = fem::scene::section(table, "scene", file)?;
    let names: Vec<String> = table
        .iter()
        .filter(|(k, v)| v.is_table() && *k != "scene" && *k != "coupling")
        .map(|(k, _)| k.clone())
        .collect();
    if names.is_empty() {
        return Err(Error::new(format!(
            "{file}: no process section (allowed: [fluid], [solid], or a section per process)"
        )));
    }
    let coupling = Coupling::parse(table.get("coupling"), &names, file)?;
    if names.len() > 1 && coupling.scheme.as_deref() != Some("one_way") {
        return Err(Error::new(format!(
            "{file}: [{}]: coupling.scheme = {:?}: allowed \"one_way\" (the fluid's wall forces load the solid; two-way ALE and fictitious-domain coupling are not implemented yet)",
            names.join("], ["),
            coupling.scheme.as_deref().unwrap_or("(missing)")
        )));
    }
    if names.len() > 1 && names != ["fluid", "solid"] {
        return Err(Error::new(format!(
            "{file}: the one_way scheme couples [fluid] and [solid]; the scene has [{}]",
            names.join("], [")
        )));
    }
    Ok(Plan {
        header,
        coupling,
        names,
    })
}

/// Run a scene through the processes; returns the summary written to `out`.
pub fn run(scene_path: &Path, opts: &Options) -> Result<serde_json::Value, Error> {
    let start = Instant::now();
    let file = scene_path.display().to_string();
    let table = fem::scene::read_table(scene_path, &opts.sets)?;
    let plan = plan(&table, &file)?;
    let timeout = Duration::from_secs_f64(plan.coupling.timeout_s.unwrap_or(3600.0).max(0.001));
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| Error::new(format!("{}: cannot create: {e}", opts.out.display())))?;
    let mut rec = Recorder::create(&opts.out.join("exchange.mcap"))?;
    let run_id = wire::new_run_id();
    eprintln!("[coupler] run {run_id:x}: {}", plan.names.join(", "));
    let mut procs: Vec<Process> = Vec::new();
    let result = drive(&table, &plan, opts, run_id, timeout, &mut rec, &mut procs);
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
                "scene": plan.header.name,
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

/// The Setup text of process `name`: the header, its own section, `[serve]`.
fn setup_text(
    table: &toml::Table,
    name: &str,
    out: &Path,
    interface: Option<&str>,
) -> Result<String, Error> {
    let mut section = toml::Table::new();
    section.insert("scene".into(), table["scene"].clone());
    section.insert(name.into(), table[name].clone());
    let mut serve = toml::Table::new();
    serve.insert(
        "out".into(),
        toml::Value::String(out.join(name).display().to_string()),
    );
    if let Some(r) = interface {
        serve.insert("interface".into(), toml::Value::String(r.into()));
    }
    section.insert("serve".into(), toml::Value::Table(serve));
    toml::to_string(&section).map_err(|e| Error::new(format!("setup: {e}")))
}

/// Launch and set up every process, step them through the scheme; their summaries and
/// the interface report.
fn drive(
    table: &toml::Table,
    plan: &Plan,
    opts: &Options,
    run_id: u64,
    timeout: Duration,
    rec: &mut Recorder,
    procs: &mut Vec<Process>,
) -> Result<(Vec<serde_json::Value>, serde_json::Value), Error> {
    let coupled = plan.names.len() > 1;
    let c = &plan.coupling;
    for name in &plan.names {
        let command = Coupling::get(&opts.commands, name)
            .or(Coupling::get(&c.commands, name))
            .map(str::to_string)
            .unwrap_or_else(|| default_command(name));
        procs.push(Process::launch(name, &command, run_id, timeout)?);
    }
    for p in procs.iter_mut() {
        let interface = coupled.then(|| {
            Coupling::get(&c.interfaces, &p.name)
                .unwrap_or(if p.name == "fluid" { "wall" } else { "inner" })
                .to_string()
        });
        let needs: &[&str] = if coupled {
            &["step", "nodal_force"]
        } else {
            &["step"]
        };
        let text = setup_text(table, &p.name, &opts.out, interface.as_deref())?;
        p.set_up(rec, run_id, &text, needs)?;
    }
    let t_end = plan.header.t_end;
    let interface = match procs.as_mut_slice() {
        [p] => crate::scheme::single(p, rec, run_id, t_end)?,
        [fluid, solid] => {
            let map = NodeMap::conforming(
                &fluid.ready.coordinates,
                &solid.ready.coordinates,
                ("fluid", "solid"),
            )?;
            crate::scheme::explicit(fluid, solid, &map, rec, run_id, t_end)?
        }
        _ => unreachable!("planned"),
    };
    let summaries = shut_down(rec, procs, run_id)?;
    Ok((summaries, interface))
}

/// Shut every process down and collect its summary.
fn shut_down(
    rec: &mut Recorder,
    procs: &mut [Process],
    run_id: u64,
) -> Result<Vec<serde_json::Value>, Error> {
    use wire::{Kind, Message};
    let mut summaries = Vec::new();
    for p in procs.iter_mut() {
        let step = p.ready.steps as u64;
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
