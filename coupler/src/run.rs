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
//! `scheme` (`"one_way"`: the fluid's interface forces load the solid every step, on a
//! fixed fluid mesh, with `overlap` (default true: the fluid is asked its next step
//! before the solid answers this one, so the two solve at once; false: one at a time);
//! `"implicit"`: two-way ALE coupling of `[fluid]`, `[solid]` and
//! `[grid]` with sub-iterations, [`crate::scheme::implicit`]; `"fictitious_domain"`:
//! `[fluid]` and the immersed bodies, `[valve]` processes (also `[valve_NAME]`, …) and
//! solid processes (`[solid]`, also `[solid_NAME]`, …, each with its
//! `NAME_interface`), coupled by the multiplier
//! solve per Newton iteration, [`crate::fictitious`], with `tolerance` (default 1e-8),
//! `absolute_tolerance`, `max_iterations` (default 25), `on_nonconvergence`,
//! `gauss_points` (per interface segment in the fluid, default 3), `quadrature`
//! (`"segment"`, the default: the Gauss points on each segment; `"cell"`: on each piece
//! of a segment in one fluid cell, exact across the cells' edges), `solid_segments`
//! (`"nodes"`, the default: a solid's segments between neighbouring nodes of its coupled
//! side, two per quadratic edge; `"edges"`: one per edge, half the multipliers),
//! `multiplier_solve`
//! (`"dense"`, the default: the processes' dense compliances and one LU; `"krylov"`:
//! GMRES with the compliances applied to its directions, for interfaces past the dense
//! limit) and `krylov_tolerance` (the floor of GMRES's residual relative to the velocity
//! mismatch, default 1e-10: the inexact Newton asks 1e-3 at most)), and for `"implicit"`
//! `acceleration` (a table, [`crate::acceleration::Acceleration`]; default IQN-ILS),
//! `tolerance` (relative interface displacement residual, default 1e-6),
//! `absolute_tolerance` (on `‖d̃ − d‖` itself, for a wall near its reference position;
//! default none), `force_tolerance` (relative change of the interface forces, default
//! none),
//! `max_iterations` (per step, default 50) and `on_nonconvergence` (`"stop"`, the
//! default, or `"continue"`), `predictor` (the first iterate of a step: `"linear"`, the
//! default, `dⁿ + Δt vⁿ`, or `"constant"`, `dⁿ`) and `wall_velocity` (`"mesh"`, the
//! default: the wall moves with the mesh, its velocity the fluid's time-scheme
//! derivative of the interface position, so the domain's volume follows the wall flux;
//! `"solid"`: the solid's own interface velocity, eq. 47 taken literally, whose
//! generalized-α value differs from the mesh's by O(Δt) and puts a first-order defect
//! into the volume balance — 8.5 % of the wall flow against 0.18 % on the 2D channel at
//! Δt = 0.05, tested); `timeout_s` (per request, default 3600), `handshake_timeout_s`
//! (for a launched program's Hello, default 30: a program that does not speak the
//! protocol is named after it), `NAME_command` (the program and its arguments, as an
//! array of words or one string split as a shell splits it; default: the workspace
//! binary next to the coupler for `fluid`, `solid`, `valve`; `mesher` for `grid`) and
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

/// The keys of `[coupling]` besides `NAME_command` and `NAME_interface`.
const KEYS: [&str; 17] = [
    "overlap",
    "gauss_points",
    "quadrature",
    "solid_segments",
    "multiplier_solve",
    "krylov_tolerance",
    "wall_velocity",
    "predictor",
    "scheme",
    "timeout_s",
    "handshake_timeout_s",
    "acceleration",
    "tolerance",
    "force_tolerance",
    "absolute_tolerance",
    "max_iterations",
    "on_nonconvergence",
];

/// What `[coupling]` says.
#[derive(Clone, Debug, Default)]
pub struct Coupling {
    pub timeout_s: Option<f64>,
    pub handshake_timeout_s: Option<f64>,
    pub scheme: Option<String>,
    pub acceleration: Option<crate::acceleration::Acceleration>,
    pub tolerance: Option<f64>,
    pub force_tolerance: Option<f64>,
    pub absolute_tolerance: Option<f64>,
    pub max_iterations: Option<usize>,
    pub on_nonconvergence: Option<String>,
    pub wall_velocity: Option<String>,
    pub predictor: Option<String>,
    /// one-way: ask the fluid's next step while the solid solves this one
    pub overlap: Option<bool>,
    /// fictitious domain: Gauss points per interface segment in the fluid
    pub gauss_points: Option<usize>,
    /// fictitious domain: "segment" (Gauss points per segment) or "cell" (per piece of a
    /// segment in one fluid cell)
    pub quadrature: Option<String>,
    /// fictitious domain: a solid's segments, "nodes" (one between neighbouring nodes) or
    /// "edges" (one per edge of its mesh)
    pub solid_segments: Option<String>,
    /// fictitious domain: "dense" or "krylov", and the Krylov solve's relative tolerance
    pub multiplier_solve: Option<String>,
    pub krylov_tolerance: Option<f64>,
    /// `NAME_command`: the program and its arguments (an array of words, or one string
    /// split as a shell splits it)
    pub commands: Vec<(String, Vec<String>)>,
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
        // one of the named strings, else an error listing them with their meaning
        let choice = |k: &str, v: &toml::Value, allowed: &[(&str, &str)]| {
            let s = string(k, v)?;
            if allowed.iter().any(|(a, _)| *a == s) {
                return Ok(s);
            }
            let list: Vec<String> = allowed
                .iter()
                .map(|(a, what)| format!("\"{a}\" ({what})"))
                .collect();
            Err(Error::new(format!(
                "{file}: coupling.{k} = {s:?}: allowed {}",
                list.join(" or ")
            )))
        };
        let number = |k: &str, v: &toml::Value| {
            let x = v
                .as_float()
                .or(v.as_integer().map(|i| i as f64))
                .ok_or_else(|| {
                    Error::new(format!("{file}: coupling.{k} = {v}: must be a number"))
                })?;
            if !(x > 0.0 && x.is_finite()) {
                return Err(Error::new(format!(
                    "{file}: coupling.{k} = {v}: must be positive and finite"
                )));
            }
            Ok(x)
        };
        for (k, v) in t {
            let per = |suffix: &str| {
                k.strip_suffix(suffix)
                    .filter(|n| names.iter().any(|p| p == n))
                    .map(str::to_string)
            };
            match k.as_str() {
                "timeout_s" => c.timeout_s = Some(number(k, v)?),
                "handshake_timeout_s" => c.handshake_timeout_s = Some(number(k, v)?),
                "tolerance" => c.tolerance = Some(number(k, v)?),
                "force_tolerance" => c.force_tolerance = Some(number(k, v)?),
                "absolute_tolerance" => c.absolute_tolerance = Some(number(k, v)?),
                "scheme" => c.scheme = Some(string(k, v)?),
                "overlap" => {
                    c.overlap = Some(v.as_bool().ok_or_else(|| {
                        Error::new(format!(
                            "{file}: coupling.overlap = {v}: allowed true (the default: the fluid solves its next step while the solid solves this one) or false (one process at a time)"
                        ))
                    })?)
                }
                "on_nonconvergence" => {
                    c.on_nonconvergence = Some(choice(
                        k,
                        v,
                        &[
                            ("stop", "an error naming the step"),
                            ("continue", "counted in the summary"),
                        ],
                    )?)
                }
                "wall_velocity" => {
                    c.wall_velocity = Some(choice(
                        k,
                        v,
                        &[
                            ("mesh", "the fluid's grid velocity on the wall"),
                            ("solid", "the solid's interface velocity, eq. 47"),
                        ],
                    )?)
                }
                "predictor" => {
                    c.predictor = Some(choice(
                        k,
                        v,
                        &[
                            ("linear", "d + dt v of the last step, the default"),
                            ("constant", "the last step's d"),
                        ],
                    )?)
                }
                "multiplier_solve" => {
                    c.multiplier_solve = Some(choice(
                        k,
                        v,
                        &[
                            ("dense", "the processes' dense compliances, one LU: the default"),
                            ("krylov", "GMRES with the processes' compliances applied to its directions: for large interfaces"),
                        ],
                    )?)
                }
                "quadrature" => {
                    c.quadrature = Some(choice(
                        k,
                        v,
                        &[
                            ("segment", "gauss_points per segment: the default"),
                            ("cell", "gauss_points per piece of a segment in one fluid cell, cut at the cells' edges: exact for the fluid's velocity on a segment across straight cells"),
                        ],
                    )?)
                }
                "solid_segments" => {
                    c.solid_segments = Some(choice(
                        k,
                        v,
                        &[
                            ("nodes", "a segment between neighbouring nodes of the coupled side, two per quadratic edge: the default"),
                            ("edges", "a segment per edge of the coupled side, its velocity the edge's quadratic trace"),
                        ],
                    )?)
                }
                "krylov_tolerance" => {
                    let x = number(k, v)?;
                    if x >= 1.0 {
                        return Err(Error::new(format!(
                            "{file}: coupling.krylov_tolerance = {v}: allowed in (0, 1) (the GMRES residual relative to the velocity mismatch)"
                        )));
                    }
                    c.krylov_tolerance = Some(x);
                }
                "gauss_points" => {
                    let g = v.as_integer().filter(|&g| (1..=10).contains(&g));
                    c.gauss_points = Some(g.ok_or_else(|| {
                        Error::new(format!(
                            "{file}: coupling.gauss_points = {v}: allowed an integer 1..=10 (Gauss points per interface segment)"
                        ))
                    })? as usize);
                }
                "max_iterations" => {
                    let m = v.as_integer().filter(|&m| (1..=10_000).contains(&m));
                    c.max_iterations = Some(m.ok_or_else(|| {
                        Error::new(format!(
                            "{file}: coupling.max_iterations = {v}: allowed an integer 1..=10000"
                        ))
                    })? as usize);
                }
                "acceleration" => {
                    let a: crate::acceleration::Acceleration =
                        v.clone().try_into().map_err(|e: toml::de::Error| {
                            Error::new(format!(
                                "{file}: coupling.acceleration: {} (allowed type = \"constant\" {{ omega }}, \"aitken\" {{ initial_relaxation }}, \"iqn_ils\" {{ initial_relaxation, reuse, filter }})",
                                e.message().trim()
                            ))
                        })?;
                    a.validate("coupling.acceleration")
                        .map_err(|e| Error::new(format!("{file}: {e}")))?;
                    c.acceleration = Some(a);
                }
                _ => {
                    if let Some(n) = per("_command") {
                        c.commands
                            .push((n, command_words(&format!("{file}: coupling.{k}"), v)?));
                    } else if let Some(n) = per("_interface") {
                        c.interfaces.push((n, string(k, v)?));
                    } else {
                        let allowed: Vec<String> =
                            KEYS.iter()
                                .map(|s| s.to_string())
                                .chain(names.iter().flat_map(|n| {
                                    [format!("{n}_command"), format!("{n}_interface")]
                                }))
                                .collect();
                        return Err(Error::new(format!(
                            "{file}: coupling.{k}: unknown key (allowed: {})",
                            allowed.join(", ")
                        )));
                    }
                }
            }
        }
        let implicit_keys = [
            ("acceleration", c.acceleration.is_some()),
            ("tolerance", c.tolerance.is_some()),
            ("force_tolerance", c.force_tolerance.is_some()),
            ("absolute_tolerance", c.absolute_tolerance.is_some()),
            ("max_iterations", c.max_iterations.is_some()),
            ("on_nonconvergence", c.on_nonconvergence.is_some()),
            ("wall_velocity", c.wall_velocity.is_some()),
            ("predictor", c.predictor.is_some()),
        ];
        // (another scheme's name is refused with the schemes allowed, by the plan)
        let scheme = c.scheme.as_deref().unwrap_or("(missing)");
        if matches!(c.scheme.as_deref(), None | Some("one_way")) {
            if let Some((k, _)) = implicit_keys.iter().find(|(_, set)| *set) {
                return Err(Error::new(format!(
                    "{file}: coupling.{k}: only the \"implicit\" and \"fictitious_domain\" schemes iterate (coupling.scheme = {scheme:?})"
                )));
            }
        }
        if c.overlap.is_some() && !matches!(c.scheme.as_deref(), None | Some("one_way")) {
            return Err(Error::new(format!(
                "{file}: coupling.overlap: for the \"one_way\" scheme, whose fluid does not wait for the solid (coupling.scheme = {scheme:?} iterates each step through its processes in turn)"
            )));
        }
        // the fictitious domain's Newton has no fixed point to accelerate and no wall
        if c.scheme.as_deref() == Some("fictitious_domain") {
            let ale_only = [
                "acceleration",
                "force_tolerance",
                "wall_velocity",
                "predictor",
            ];
            if let Some((k, _)) = implicit_keys
                .iter()
                .find(|(k, set)| *set && ale_only.contains(k))
            {
                return Err(Error::new(format!(
                    "{file}: coupling.{k}: a key of the \"implicit\" ALE scheme (coupling.scheme = \"fictitious_domain\" takes tolerance, absolute_tolerance, max_iterations, on_nonconvergence, gauss_points, quadrature, solid_segments, multiplier_solve, krylov_tolerance)"
                )));
            }
            if c.krylov_tolerance.is_some() && c.multiplier_solve.as_deref() != Some("krylov") {
                return Err(Error::new(format!(
                    "{file}: coupling.krylov_tolerance: for coupling.multiplier_solve = \"krylov\" (the multiplier solve is {:?})",
                    c.multiplier_solve.as_deref().unwrap_or("dense")
                )));
            }
        } else if let Some(k) = [
            ("gauss_points", c.gauss_points.is_some()),
            ("quadrature", c.quadrature.is_some()),
            ("solid_segments", c.solid_segments.is_some()),
            ("multiplier_solve", c.multiplier_solve.is_some()),
            ("krylov_tolerance", c.krylov_tolerance.is_some()),
        ]
        .iter()
        .find_map(|(k, set)| set.then_some(k))
        {
            return Err(Error::new(format!(
                "{file}: coupling.{k}: only the \"fictitious_domain\" scheme has an immersed interface (coupling.scheme = {scheme:?})"
            )));
        }
        Ok(c)
    }

    fn get<'a, T>(list: &'a [(String, T)], name: &str) -> Option<&'a T> {
        list.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

/// A process's command from a scene value: an array of words (`["/my dir/solid",
/// "--flag"]`) or a string split as a shell splits it (`"'/my dir/solid' --flag"`).
fn command_words(key: &str, v: &toml::Value) -> Result<Vec<String>, Error> {
    let words = match v {
        toml::Value::String(s) => wire::cli::shell_words(s).map_err(|e| Error::new(format!("{key}: {e}")))?,
        toml::Value::Array(a) => a
            .iter()
            .map(|w| w.as_str().map(str::to_string))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| Error::new(format!("{key} = {v}: allowed an array of strings (the program and its arguments) or one string")))?,
        _ => return Err(Error::new(format!("{key} = {v}: allowed an array of strings (the program and its arguments) or one string"))),
    };
    if words.first().is_none_or(|w| w.is_empty()) {
        return Err(Error::new(format!("{key} = {v}: no program")));
    }
    Ok(words)
}

/// A command line from the command line (`--command NAME=…`, `--solid-command`): split
/// as a shell splits it.
pub fn cli_command(name: &str, line: &str) -> Result<Vec<String>, Error> {
    command_words(
        &format!("--command {name}"),
        &toml::Value::String(line.to_string()),
    )
}

/// The command of a process: the binary of that name next to ours (`grid`: `mesher`;
/// `valve_NAME`: `valve`; `solid_NAME`: `solid`).
pub fn default_command(name: &str) -> String {
    let program = match name {
        "grid" => "mesher",
        // the bodies of a fictitious-domain scene: [valve], [valve_in], …, [solid_in], …
        _ if name.starts_with("valve_") => "valve",
        _ if name.starts_with("solid_") => "solid",
        _ => name,
    };
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(program)))
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| program.to_string())
}

/// The processes' key results for the coupler's last line: per process its Newton
/// iterations, wall time and every error against a reference or exact solution
/// (`; fluid: 273 Newton iterations, 0.19 s, eps_v 5.342e-3, eps_p 7.792e-2`).
pub fn key_results(summary: &serde_json::Value) -> String {
    let Some(processes) = summary["processes"].as_object() else {
        return String::new();
    };
    let mut out = String::new();
    for (name, p) in processes {
        let s = &p["summary"];
        let mut parts = Vec::new();
        if let Some(n) = s["newton_iterations"].as_u64() {
            parts.push(format!("{n} Newton iterations"));
        }
        if let Some(w) = s["wall_s"].as_f64() {
            parts.push(format!("{w:.2} s"));
        }
        if let Some(errors) = s["errors"].as_object() {
            for (k, v) in errors {
                if let Some(v) = v.as_f64() {
                    parts.push(format!("{k} {v:.3e}"));
                }
            }
        }
        if !parts.is_empty() {
            out.push_str(&format!("; {name}: {}", parts.join(", ")));
        }
    }
    out
}

/// What `coupler run` needs besides the scene.
pub struct Options {
    pub out: PathBuf,
    pub sets: Vec<(String, String)>,
    /// command overrides (`--solid-command`)
    pub commands: Vec<(String, String)>,
    /// `--restart`: continue from a checkpoint of the coupled run
    pub restart: Option<PathBuf>,
}

/// The scene's processes, its header and its `[coupling]`.
struct Plan {
    header: fem::scene::Header,
    coupling: Coupling,
    names: Vec<String>,
    /// the scene file's directory: the processes' relative mesh paths are its
    base: std::path::PathBuf,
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
    if names.len() > 1 {
        let body: Vec<&str> = names
            .iter()
            .map(String::as_str)
            .filter(|n| *n != "fluid")
            .collect();
        let has_fluid = names.iter().any(|n| n == "fluid");
        let fd: Vec<&str> = ["fluid"].into_iter().chain(body.iter().copied()).collect();
        let (scheme, needs): (&str, &[&str]) = match coupling.scheme.as_deref() {
            Some("one_way") => ("one_way", &["fluid", "solid"]),
            Some("implicit") => ("implicit", &["fluid", "grid", "solid"]),
            Some("fictitious_domain") if !body.is_empty() && has_fluid => {
                ("fictitious_domain", &fd)
            }
            Some("fictitious_domain") => {
                return Err(Error::new(format!(
                    "{file}: the fictitious_domain scheme couples [fluid] and the immersed bodies ([valve], [valve_NAME], …, [solid], [solid_NAME], …); the scene has [{}]",
                    names.join("], [")
                )));
            }
            other => {
                return Err(Error::new(format!(
                    "{file}: [{}]: coupling.scheme = {:?}: allowed \"one_way\" (the fluid's wall forces load the solid, the fluid mesh fixed), \"implicit\" (two-way ALE: [fluid], [solid] and [grid], sub-iterations per step) or \"fictitious_domain\" ([fluid] and an immersed [valve], the multiplier solve per Newton iteration)",
                    names.join("], ["),
                    other.unwrap_or("(missing)")
                )));
            }
        };
        let mut sorted = names.clone();
        sorted.sort();
        let mut needs = needs.to_vec();
        needs.sort();
        if sorted != needs {
            return Err(Error::new(format!(
                "{file}: the {scheme} scheme couples [{}]; the scene has [{}]",
                needs.join("], ["),
                names.join("], [")
            )));
        }
    }
    let base = fem::scene::base_dir(table, file);
    Ok(Plan {
        header,
        coupling,
        names,
        base: std::path::absolute(&base).unwrap_or(base),
    })
}

/// Why a coupled run did not end well: its scene, arguments or checkpoint, found before
/// any process is launched (exit code 2), or the run itself (exit code 1).
#[derive(Debug)]
pub enum Failed {
    Scene(Error),
    Run(Error),
}

/// Run a scene through the processes; returns the summary written to `out`.
pub fn run(scene_path: &Path, opts: &Options) -> Result<serde_json::Value, Failed> {
    let start = Instant::now();
    let file = scene_path.display().to_string();
    let scene = |e: Error| Failed::Scene(e);
    let named: Vec<String> = opts.commands.iter().map(|(n, _)| n.clone()).collect();
    let table = fem::scene::read_table_with(scene_path, &opts.sets, &named).map_err(scene)?;
    let plan = plan(&table, &file).map_err(scene)?;
    for (name, line) in &opts.commands {
        cli_command(name, line).map_err(scene)?;
    }
    let timeout = Duration::from_secs_f64(plan.coupling.timeout_s.unwrap_or(3600.0).max(0.001));
    let ck = checkpoints(&table, &plan, opts).map_err(scene)?;
    // one run per directory; the previous run's files go (wire::cli::OutDir)
    let _claim = wire::cli::OutDir::claim(&opts.out).map_err(|e| scene(Error::new(e)))?;
    run_claimed(&table, &plan, opts, &ck, timeout, start).map_err(Failed::Run)
}

/// [`run`] once the scene is read and the output directory claimed.
fn run_claimed(
    table: &toml::Table,
    plan: &Plan,
    opts: &Options,
    ck: &crate::scheme::Checkpoints,
    timeout: Duration,
    start: Instant,
) -> Result<serde_json::Value, Error> {
    wire::checkpoint::clear_stale(&opts.out);
    let mut rec = Recorder::create(&opts.out.join("exchange.mcap"))?;
    let run_id = wire::new_run_id();
    eprintln!("[coupler] run {run_id:x}: {}", plan.names.join(", "));
    if let (Some(c), Some(dir)) = (&ck.start, &opts.restart) {
        // the log says where the run starts
        rec.metadata(
            RESTART_METADATA,
            &[
                ("checkpoint", dir.display().to_string()),
                ("step", c.step.to_string()),
                ("time", format!("{:e}", c.time)),
                ("time_bits", format!("{:016x}", c.time.to_bits())),
            ],
        )?;
        eprintln!(
            "[coupler] continuing from {} after step {} (t = {})",
            dir.display(),
            c.step,
            c.time
        );
    }
    let mut procs: Vec<Process> = Vec::new();
    let result = drive(table, plan, opts, ck, run_id, timeout, &mut rec, &mut procs);
    match result {
        Ok((summaries, interface)) => {
            let mut per = serde_json::Map::new();
            let (mut exchange_s, mut wait_s, mut steps_wait_s, mut busy_s) = (0.0, 0.0, 0.0, 0.0);
            let mut log_s = 0.0;
            let wall = start.elapsed().as_secs_f64();
            for (p, s) in procs.into_iter().zip(summaries) {
                exchange_s += p.exchange_s;
                log_s += p.log_s;
                wait_s += p.wait_s;
                steps_wait_s += p.steps_wait_s;
                // the process's own clock (wire::serve); none from a program that does
                // not report it
                let busy = s.get(wire::serve::SERVED_BUSY).and_then(|b| b.as_f64());
                busy_s += busy.unwrap_or(p.steps_wait_s);
                per.insert(
                    p.name.clone(),
                    json!({
                        "command": p.command,
                        "wait_s": p.wait_s,
                        "steps_wait_s": p.steps_wait_s,
                        "busy_s": busy,
                        "idle_s": busy.map(|b| (wall - b).max(0.0)),
                        "exchange_s": p.exchange_s,
                        "log_s": p.log_s,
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
                "wall_s": wall,
                "exchange_s": exchange_s,
                "exchange_share": exchange_s / wall.max(1e-300),
                "log_s": log_s,
                "coupler_s": (wall - wait_s).max(0.0),
                "overlap_s": (busy_s - steps_wait_s).max(0.0),
                "interface": interface,
                "coupling_iterations": interface.get("coupling_iterations").cloned().unwrap_or(json!(0)),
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

/// The name of the MCAP metadata record of a continued run: `checkpoint` (the
/// `--restart` path), `step` (the steps done before it), `time` and `time_bits`.
pub const RESTART_METADATA: &str = "restart";

/// The run's checkpoints: the scene's schedule and, with `--restart`, the coupler's
/// checkpoint read and checked against the scene (before the output directory is
/// claimed: a checkpoint inside it is refused).
fn checkpoints(
    table: &toml::Table,
    plan: &Plan,
    opts: &Options,
) -> Result<crate::scheme::Checkpoints, Error> {
    let mut sections = vec!["scene", "coupling"];
    sections.extend(plan.names.iter().map(String::as_str));
    let mut identity = wire::checkpoint::identity(table, &sections);
    // how the processes are run and waited for (and whether one-way steps overlap) is
    // not their state
    if let Some(toml::Value::Table(c)) = identity.get_mut("coupling") {
        c.retain(|k, _| {
            !(k == "timeout_s"
                || k == "handshake_timeout_s"
                || k == "overlap"
                || k.ends_with("_command"))
        });
    }
    let h = &plan.header;
    let dt = h.t_end / h.steps.max(1) as f64;
    let start = match &opts.restart {
        None => None,
        Some(p) => {
            let bad = |e: String| Error::new(format!("--restart {}: {e}", p.display()));
            wire::checkpoint::outside(p, &opts.out).map_err(Error::new)?;
            let file = wire::checkpoint::resolve(p, "coupler", true).map_err(Error::new)?;
            let c = wire::checkpoint::Checkpoint::read(&file).map_err(Error::new)?;
            // (the steps left are each process's to check: a solid's initial
            // equilibrium is a step of its own)
            c.check("coupler", &identity, dt, usize::MAX).map_err(bad)?;
            let dir = file.parent().unwrap_or(Path::new("."));
            for name in &plan.names {
                let f = dir.join(format!("{name}.ckpt"));
                if !f.is_file() {
                    return Err(bad(format!(
                        "no checkpoint of the {name} beside {} ({} expected)",
                        file.display(),
                        f.display()
                    )));
                }
                let p = wire::checkpoint::Checkpoint::read(&f).map_err(Error::new)?;
                if p.step != c.step {
                    return Err(bad(format!(
                        "{} is after step {}, {} after step {}: the files of one checkpoint are of one step",
                        f.display(),
                        p.step,
                        file.display(),
                        c.step
                    )));
                }
            }
            Some(c)
        }
    };
    Ok(crate::scheme::Checkpoints {
        out: opts.out.clone(),
        schedule: h.checkpoint.clone(),
        scene: h.name.clone(),
        identity,
        dt,
        start,
    })
}

/// The Setup text of process `name`: the header, its own section, `[serve]` (with
/// `restart`, the checkpoint file the process continues from).
fn setup_text(
    table: &toml::Table,
    name: &str,
    out: &Path,
    base: &Path,
    interface: Option<&str>,
    restart: Option<&Path>,
    mut serve: toml::Table,
) -> Result<String, Error> {
    let mut section = toml::Table::new();
    section.insert("scene".into(), table["scene"].clone());
    // a second solid, [solid_NAME], is a solid process: its section is its [solid]
    let key = if name.starts_with("solid_") {
        "solid"
    } else {
        name
    };
    section.insert(key.into(), table[name].clone());
    serve.insert(
        "out".into(),
        toml::Value::String(out.join(name).display().to_string()),
    );
    // relative mesh paths are the scene file's, as standalone (fem::scene::base_dir)
    serve.insert(
        "base".into(),
        toml::Value::String(base.display().to_string()),
    );
    if let Some(r) = interface {
        serve.insert("interface".into(), toml::Value::String(r.into()));
    }
    if let Some(f) = restart {
        let f = std::path::absolute(f).unwrap_or(f.to_path_buf());
        serve.insert(
            "restart".into(),
            toml::Value::String(f.display().to_string()),
        );
    }
    section.insert("serve".into(), toml::Value::Table(serve));
    toml::to_string(&section).map_err(|e| Error::new(format!("setup: {e}")))
}

/// Launch and set up every process, step them through the scheme; their summaries and
/// the interface report.
#[allow(clippy::too_many_arguments)]
fn drive(
    table: &toml::Table,
    plan: &Plan,
    opts: &Options,
    ck: &crate::scheme::Checkpoints,
    run_id: u64,
    timeout: Duration,
    rec: &mut Recorder,
    procs: &mut Vec<Process>,
) -> Result<(Vec<serde_json::Value>, serde_json::Value), Error> {
    let coupled = plan.names.len() > 1;
    let c = &plan.coupling;
    for name in &plan.names {
        let command = match Coupling::get(&opts.commands, name) {
            Some(line) => cli_command(name, line)?,
            None => Coupling::get(&c.commands, name)
                .cloned()
                .unwrap_or_else(|| vec![default_command(name)]),
        };
        let mut p = Process::launch(name, &command, run_id, timeout)?;
        if let Some(h) = c.handshake_timeout_s {
            p.handshake = Duration::from_secs_f64(h);
        }
        procs.push(p);
    }
    let implicit = c.scheme.as_deref() == Some("implicit");
    let fictitious = c.scheme.as_deref() == Some("fictitious_domain");
    let krylov = c.multiplier_solve.as_deref() == Some("krylov");
    let fluid_interface = Coupling::get(&c.interfaces, "fluid").map_or("wall", String::as_str);
    for p in procs.iter_mut() {
        let interface = (coupled && !fictitious).then(|| {
            Coupling::get(&c.interfaces, &p.name)
                .map(String::as_str)
                .unwrap_or(match p.name.as_str() {
                    "fluid" => "wall",
                    // the grid moves the fluid's interface
                    "grid" => fluid_interface,
                    _ => "inner",
                })
                .to_string()
        });
        let needs: &[&str] = match (coupled, implicit, p.name.as_str()) {
            (false, ..) => &["step"],
            _ if fictitious && krylov => &["step", "multiplier", "compliance_operator"],
            _ if fictitious => &["step", "multiplier"],
            (true, false, _) => &["step", "nodal_force"],
            (true, true, "fluid") => &["step", "rollback", "nodal_force", "geometry", "velocity"],
            (true, true, "grid") => &["step", "rollback", "displacement", "geometry"],
            (true, true, _) => &[
                "step",
                "rollback",
                "nodal_force",
                "displacement",
                "velocity",
            ],
        };
        let mut needs = needs.to_vec();
        if ck.schedule.is_some() || ck.start.is_some() {
            needs.push("checkpoint");
        }
        let mut table = table.clone();
        if p.name == "grid" {
            grid_mesh(&mut table)?;
        }
        let restart = ck.start.as_ref().and(opts.restart.as_ref()).map(|dir| {
            let file = wire::checkpoint::resolve(dir, "coupler", true).unwrap_or_default();
            file.with_file_name(format!("{}.ckpt", p.name))
        });
        let mut serve = toml::Table::new();
        if fictitious && krylov {
            serve.insert("compliance".into(), "operator".into());
        }
        if fictitious && p.name == "fluid" {
            serve.insert("immersed".into(), "polyline".into());
            let gauss = c.gauss_points.unwrap_or(3) as i64;
            serve.insert("gauss".into(), toml::Value::Integer(gauss));
            if c.quadrature.as_deref() == Some("cell") {
                serve.insert("quadrature".into(), "cell".into());
            }
        }
        if fictitious && (p.name == "solid" || p.name.starts_with("solid_")) {
            // the solid's side coupled to the fluid: a boundary region (one side of a
            // leaflet, section 5.3's one-sided coupling)
            let region = Coupling::get(&c.interfaces, &p.name).ok_or_else(|| {
                Error::new(format!(
                    "coupling.{0}_interface: an immersed [{0}] needs the boundary region coupled to the fluid (one side of a leaflet, e.g. \"outlet\" of a channel-generated strip)",
                    p.name
                ))
            })?;
            serve.insert("immersed".into(), region.clone().into());
            if c.solid_segments.as_deref() == Some("edges") {
                serve.insert("segments".into(), "edges".into());
            }
        }
        let text = setup_text(
            &table,
            &p.name,
            &opts.out,
            &plan.base,
            interface.as_deref(),
            restart.as_deref(),
            serve,
        )?;
        p.set_up(rec, run_id, &text, &needs)?;
    }
    for p in procs.iter_mut() {
        p.stepping = true;
    }
    let t_end = plan.header.t_end;
    let at = |name: &str| plan.names.iter().position(|n| n == name).expect("planned");
    let interface = if !coupled {
        crate::scheme::single(&mut procs[0], rec, run_id, t_end, ck)?
    } else if fictitious {
        let (mut fluid, mut bodies): (Vec<&mut Process>, Vec<&mut Process>) =
            procs.iter_mut().partition(|p| p.name == "fluid");
        let fluid = fluid.pop().expect("planned");
        let settings = crate::fictitious::Settings {
            tolerance: c.tolerance.unwrap_or(1e-8),
            absolute_tolerance: c.absolute_tolerance.unwrap_or(0.0),
            max_iterations: c.max_iterations.unwrap_or(25),
            on_nonconvergence: match c.on_nonconvergence.as_deref() {
                Some("continue") => crate::scheme::OnNonConvergence::Continue,
                _ => crate::scheme::OnNonConvergence::Stop,
            },
            krylov: krylov.then(|| c.krylov_tolerance.unwrap_or(1e-10)),
        };
        crate::fictitious::fictitious_domain(fluid, &mut bodies, &settings, rec, run_id, t_end, ck)?
    } else if !implicit {
        let (f, s) = (at("fluid"), at("solid"));
        let [fluid, solid] = procs.get_disjoint_mut([f, s]).expect("two processes");
        let map = NodeMap::conforming(
            &fluid.ready.coordinates,
            &solid.ready.coordinates,
            ("fluid", "solid"),
        )?;
        let overlap = c.overlap.unwrap_or(true);
        crate::scheme::explicit(fluid, solid, &map, rec, run_id, t_end, ck, overlap)?
    } else {
        let (f, s, g) = (at("fluid"), at("solid"), at("grid"));
        let [fluid, solid, grid] = procs.get_disjoint_mut([f, s, g]).expect("three processes");
        same_mesh(fluid, grid)?;
        let ale = crate::scheme::Ale {
            solid_to_fluid: NodeMap::conforming(
                &solid.ready.coordinates,
                &fluid.ready.coordinates,
                ("solid", "fluid"),
            )?,
            solid_to_grid: NodeMap::conforming(
                &solid.ready.coordinates,
                &grid.ready.coordinates,
                ("solid", "grid"),
            )?,
            fluid_to_solid: NodeMap::conforming(
                &fluid.ready.coordinates,
                &solid.ready.coordinates,
                ("fluid", "solid"),
            )?,
            fluid,
            solid,
            grid,
        };
        let settings = crate::scheme::Implicit {
            acceleration: c.acceleration.clone().unwrap_or_default(),
            tolerance: c.tolerance.unwrap_or(1e-6),
            force_tolerance: c.force_tolerance,
            absolute_tolerance: c.absolute_tolerance.unwrap_or(0.0),
            max_iterations: c.max_iterations.unwrap_or(50),
            on_nonconvergence: match c.on_nonconvergence.as_deref() {
                Some("continue") => crate::scheme::OnNonConvergence::Continue,
                _ => crate::scheme::OnNonConvergence::Stop,
            },
            solid_velocity: c.wall_velocity.as_deref() == Some("solid"),
            predictor: match c.predictor.as_deref() {
                Some("constant") => crate::scheme::Predictor::Constant,
                _ => crate::scheme::Predictor::Linear,
            },
        };
        crate::scheme::implicit(ale, &settings, rec, run_id, t_end, ck)?
    };
    let summaries = shut_down(rec, procs, run_id)?;
    Ok((summaries, interface))
}

/// `[grid] mesh` defaults to `[fluid] mesh`: the grid deforms the fluid's mesh.
fn grid_mesh(table: &mut toml::Table) -> Result<(), Error> {
    let fluid_mesh = table.get("fluid").and_then(|f| f.get("mesh")).cloned();
    let Some(grid) = table.get_mut("grid").and_then(|g| g.as_table_mut()) else {
        return Ok(());
    };
    if !grid.contains_key("mesh") {
        let m = fluid_mesh.ok_or_else(|| {
            Error::new(
                "[grid] has no mesh and [fluid] none to take: give grid.mesh (the fluid's mesh)",
            )
        })?;
        grid.insert("mesh".into(), m);
    }
    Ok(())
}

/// The grid must deform the fluid's mesh: the same node count and node coordinates.
fn same_mesh(fluid: &Process, grid: &Process) -> Result<(), Error> {
    let (f, g) = (&fluid.ready, &grid.ready);
    if f.mesh_nodes == 0 || g.mesh_nodes == 0 {
        return Err(Error::new(format!(
            "the {} and the {} must name their meshes in Ready (mesh_nodes, mesh_checksum) for the coupler to check that the grid moves the fluid's mesh",
            fluid.name, grid.name
        )));
    }
    if (f.mesh_nodes, f.mesh_checksum) != (g.mesh_nodes, g.mesh_checksum) {
        return Err(Error::new(format!(
            "the {}'s mesh is not the {}'s: {} nodes (coordinate checksum {:016x}) against {} nodes ({:016x}); leave grid.mesh out to take fluid.mesh",
            grid.name, fluid.name, g.mesh_nodes, g.mesh_checksum, f.mesh_nodes, f.mesh_checksum
        )));
    }
    Ok(())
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
        p.stepping = false;
    }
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
