//! `coupler`: run a scene through its processes, inspect and replay the logs.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "coupler",
    version,
    about = "Co-simulation coupler: launches the processes a scene needs, drives them over iceoryx2 shared memory and records every exchange to MCAP",
    long_about = "Co-simulation coupler: launches the processes a scene needs (a [solid] section: the solid process; [fluid]: the fluid process), drives the time stepping over the wire protocol on iceoryx2 shared memory, and records every message to DIR/exchange.mcap (one channel per process, direction and message kind; zstd chunks). DIR/summary.json holds the process summaries, per-process wait and exchange time and the message counts. `inspect` lists a log's channels; `replay` feeds a process the recorded requests and compares its replies."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene
    Run {
        /// Scene file (TOML)
        scene: PathBuf,
        /// Output directory (created): summary.json, exchange.mcap, one directory per process
        #[arg(long)]
        out: PathBuf,
        /// Override a scene key by its full path, e.g. --set solid.mesh.cells=2; repeatable
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = fem::scene::parse_set)]
        sets: Vec<(String, String)>,
        /// The command that runs the solid process (default: the `solid` binary next to this one); any program that speaks the protocol
        #[arg(long)]
        solid_command: Option<String>,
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
        /// The command to start instead of the workspace binary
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

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Run {
            scene,
            out,
            sets,
            solid_command,
        } => {
            let opts = coupler::run::Options {
                out: out.clone(),
                sets,
                commands: solid_command
                    .map(|c| ("solid".to_string(), c))
                    .into_iter()
                    .collect(),
            };
            match coupler::run::run(&scene, &opts) {
                Ok(s) => {
                    println!(
                        "{}: {} messages, wall {:.2} s, exchange {:.4} s; {} and {} written",
                        s["scene"].as_str().unwrap_or(""),
                        s["messages"],
                        s["wall_s"].as_f64().unwrap_or(0.0),
                        s["exchange_s"].as_f64().unwrap_or(0.0),
                        out.join("summary.json").display(),
                        out.join("exchange.mcap").display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("coupler: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Command::Inspect { log } => match coupler::replay::inspect(&log) {
            Ok(s) => {
                print!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("coupler: {e}");
                ExitCode::from(2)
            }
        },
        Command::Replay {
            log,
            process,
            command,
            tol,
            out,
        } => {
            let command = command.unwrap_or_else(|| coupler::run::default_command(&process));
            let out = out.unwrap_or_else(|| {
                log.parent()
                    .map(|p| p.join("replay"))
                    .unwrap_or_else(|| PathBuf::from("replay"))
            });
            match coupler::replay::replay(&log, &process, &command, tol, &out) {
                Ok(r) => {
                    print!("{}", r.report);
                    if r.equal {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(1)
                    }
                }
                Err(e) => {
                    eprintln!("coupler: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}
