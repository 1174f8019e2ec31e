//! `coupler`: run a scene through its processes, inspect and replay the logs.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use wire::cli::{Failure, RunArgs};

#[derive(Parser)]
#[command(
    name = "coupler",
    version,
    about = "Co-simulation coupler: launches the processes a scene needs, drives them over iceoryx2 shared memory and records every exchange to MCAP",
    long_about = "Co-simulation coupler: launches the processes a scene needs (a [solid] section: the solid process; [fluid]: the fluid process; [grid]: the grid-deformation process; [valve], [valve_NAME]: the rigid-valve process; [solid_NAME]: more solid processes, immersed leaflets), drives the time stepping over the wire protocol on iceoryx2 shared memory with the scene's coupling.scheme (\"one_way\"; \"implicit\": two-way ALE with sub-iterations; \"fictitious_domain\": immersed valves and leaflets, the multiplier solve per Newton iteration), and records every message to DIR/exchange.mcap (one channel per process, direction and message kind; zstd chunks). DIR/summary.json holds the process summaries, per-process wait and exchange time and the message counts. `inspect` lists a log's channels; `replay` feeds a process the recorded requests and compares its replies.\n\nExit codes: 0 done, 2 a bad argument, scene or checkpoint (found before any process starts), 1 the run failed (a process crashed, hung, answered wrongly or refused its section; interfaces that do not conform; a replay that differs)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene through its processes
    Run {
        #[command(flatten)]
        run: RunArgs,
        /// The command that runs the solid process, [solid] (default: the `solid` binary next to this one; more solids, [solid_NAME], take --command solid_NAME=…); any program that speaks the protocol. Split as a shell splits it: quote a path with a space ('/my dir/solid')
        #[arg(long)]
        solid_command: Option<String>,
        /// The command of process NAME (a section of the scene), e.g. --command solid=./my-solid, split as a shell splits it; repeatable
        #[arg(long = "command", value_name = "NAME=COMMAND", value_parser = wire::cli::parse_set)]
        commands: Vec<(String, String)>,
    },
    /// List a log's channels, message counts, steps and time range
    Inspect {
        /// An exchange.mcap
        log: PathBuf,
    },
    /// Start a process, feed it the recorded requests, compare its replies (exit 0: equal, 1: different)
    Replay {
        /// An exchange.mcap
        log: PathBuf,
        /// Which process's conversation to replay
        #[arg(long)]
        process: String,
        /// The command to start instead of the workspace binary (split as a shell splits it)
        #[arg(long)]
        command: Option<String>,
        /// Largest absolute difference of a number that counts as equal
        #[arg(long, default_value_t = 0.0)]
        tol: f64,
        /// Where the replayed process writes (default: a directory beside the log)
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> std::process::ExitCode {
    // SIGTERM, SIGINT, SIGHUP end the run through its error path (wire::lifetime)
    wire::lifetime::catch_termination();
    wire::cli::main("coupler", |cli: Cli| match cli.command {
        Command::Run {
            run,
            solid_command,
            mut commands,
        } => {
            commands.extend(solid_command.map(|c| ("solid".to_string(), c)));
            let opts = coupler::run::Options {
                out: run.out.clone(),
                sets: run.sets,
                commands,
                restart: run.restart.clone(),
            };
            let s = coupler::run::run(&run.scene, &opts).map_err(|e| match e {
                coupler::run::Failed::Scene(e) => Failure::Usage(e.0),
                coupler::run::Failed::Run(e) => Failure::Run(e.0),
            })?;
            Ok(format!(
                "{}: {} messages, wall {:.2} s, exchange {:.4} s{}; {} and {} written",
                s["scene"].as_str().unwrap_or(""),
                s["messages"],
                s["wall_s"].as_f64().unwrap_or(0.0),
                s["exchange_s"].as_f64().unwrap_or(0.0),
                coupler::run::key_results(&s),
                run.out.join("summary.json").display(),
                run.out.join("exchange.mcap").display()
            ))
        }
        Command::Inspect { log } => {
            let s = coupler::replay::inspect(&log).map_err(|e| Failure::Usage(e.0))?;
            Ok(s.trim_end().to_string())
        }
        Command::Replay {
            log,
            process,
            command,
            tol,
            out,
        } => {
            let command = match command {
                Some(line) => {
                    coupler::run::cli_command(&process, &line).map_err(|e| Failure::Usage(e.0))?
                }
                None => vec![coupler::run::default_command(&process)],
            };
            let out = out.unwrap_or_else(|| {
                log.parent()
                    .map(|p| p.join("replay"))
                    .unwrap_or_else(|| PathBuf::from("replay"))
            });
            let r = coupler::replay::replay(&log, &process, &command, tol, &out)
                .map_err(|e| Failure::Usage(e.0))?;
            if r.equal {
                Ok(r.report.trim_end().to_string())
            } else {
                print!("{}", r.report);
                Err(Failure::Run(
                    "the replayed replies differ from the log".into(),
                ))
            }
        }
    })
}
