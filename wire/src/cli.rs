//! The command-line entry of every binary (`fluid`, `solid`, `mesher`, `coupler`): one
//! parse, one wording, one set of exit codes.
//!
//! * exit 0: done (and `--help`, `--version`);
//! * exit 2: a usage or scene error — a bad argument, a bad scene key or value — in one
//!   line `PROGRAM: what is wrong (what is allowed)`;
//! * exit 1: the run failed (Newton, a crashed peer, a file that cannot be written), one
//!   message `PROGRAM: why`.

use clap::error::{ContextKind, ContextValue, ErrorKind};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// How a command failed.
#[derive(Clone, Debug, PartialEq)]
pub enum Failure {
    /// a bad argument or scene (exit 2)
    Usage(String),
    /// the run failed (exit 1)
    Run(String),
}

impl Failure {
    pub fn usage(e: impl std::fmt::Display) -> Failure {
        Failure::Usage(e.to_string())
    }

    pub fn run(e: impl std::fmt::Display) -> Failure {
        Failure::Run(e.to_string())
    }
}

/// `PROGRAM run SCENE --out DIR [--set KEY=VALUE ...]`, shared by the processes.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Scene file (TOML)
    pub scene: PathBuf,
    /// Output directory (created)
    #[arg(long)]
    pub out: PathBuf,
    /// Override a scene key by its full path, e.g. --set fluid.mesh.cells=8 (value in TOML syntax); repeatable
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_set)]
    pub sets: Vec<(String, String)>,
}

/// `PROGRAM study SCENE --cells .. [--shapes ..] --out DIR [--set ..]`, shared by the
/// processes.
#[derive(clap::Args, Debug, Clone)]
pub struct StudyArgs {
    /// Scene file (TOML)
    pub scene: PathBuf,
    /// Refinements, comma separated: the mesh's `cells` for each run (box: cells per edge; beam: cells across; tube: [n, n, 1])
    #[arg(long, value_delimiter = ',', required = true)]
    pub cells: Vec<usize>,
    /// Cell shapes, comma separated (hex,tet in 3D; quad,tri in 2D)
    #[arg(long, value_delimiter = ',', default_value = "hex,tet")]
    pub shapes: Vec<String>,
    /// Numbers of time steps (scene.steps), comma separated: sweep the time step as well (default: the scene's)
    #[arg(long, value_delimiter = ',')]
    pub steps: Vec<usize>,
    /// Output directory (created)
    #[arg(long)]
    pub out: PathBuf,
    /// Override a scene key, as for run; repeatable
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_set)]
    pub sets: Vec<(String, String)>,
}

impl StudyArgs {
    /// The numbers of steps to sweep: each of `--steps`, or once the scene's (None).
    pub fn step_counts(&self) -> Vec<Option<usize>> {
        match self.steps.as_slice() {
            [] => vec![None],
            k => k.iter().map(|&k| Some(k)).collect(),
        }
    }

    /// The scene overrides of one run: `--set`, then the study's own.
    pub fn sets_with(&self, own: &[(&str, String)], steps: Option<usize>) -> Vec<(String, String)> {
        let mut s = self.sets.clone();
        s.extend(own.iter().map(|(k, v)| (k.to_string(), v.clone())));
        if let Some(k) = steps {
            s.push(("scene.steps".into(), k.to_string()));
        }
        s
    }
}

impl RunArgs {
    /// Read the scene with `read` (its errors are usage errors), run it into `--out` with
    /// `run` (its errors are run failures); what `describe` says of the summary.
    pub fn run<S, R, E: std::fmt::Display>(
        &self,
        read: impl FnOnce(&std::path::Path, &[(String, String)]) -> Result<S, E>,
        run: impl FnOnce(&S, Option<&std::path::Path>) -> Result<R, E>,
        describe: impl FnOnce(&R) -> String,
    ) -> Result<String, Failure> {
        let scene = read(&self.scene, &self.sets).map_err(Failure::usage)?;
        let summary = run(&scene, Some(&self.out)).map_err(Failure::run)?;
        Ok(describe(&summary))
    }
}

impl StudyArgs {
    /// What a study prints when done.
    pub fn written(&self, runs: usize) -> String {
        format!(
            "{runs} runs; {} and plots in {}",
            self.out.join("study.csv").display(),
            self.out.display()
        )
    }
}

/// Parse a `KEY=VALUE` command-line override.
pub fn parse_set(s: &str) -> Result<(String, String), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}' is not KEY=VALUE"))?;
    if k.trim().is_empty() || v.trim().is_empty() {
        return Err(format!("'{s}' is not KEY=VALUE"));
    }
    Ok((k.trim().to_string(), v.trim().to_string()))
}

/// The subcommands of every process binary: `run`, `serve`, `study` (with the process's
/// own study arguments `S`).
#[derive(clap::Subcommand, Debug)]
pub enum ProcessCommand<S: clap::Args> {
    /// Run a scene
    Run(RunArgs),
    /// Serve a coupled run: launched by the coupler, speaks the wire protocol over iceoryx2
    Serve(crate::serve::ServeArgs),
    /// Sweep mesh sizes and shapes: DIR/study.csv and SVG plots of error against element size, DOFs and run time
    Study(S),
}

/// A process binary's command line.
#[derive(Parser, Debug)]
pub struct ProcessCli<S: clap::Args> {
    #[command(subcommand)]
    pub command: ProcessCommand<S>,
}

/// [`main`] of a process binary named `program`, with its help texts.
pub fn process_main<S: clap::Args>(
    program: &'static str,
    about: &'static str,
    long_about: &'static str,
    run: impl FnOnce(ProcessCommand<S>) -> Result<String, Failure>,
) -> ExitCode {
    let command = <ProcessCli<S> as clap::CommandFactory>::command()
        .name(program)
        .bin_name(program)
        .version(env!("CARGO_PKG_VERSION"))
        .about(about)
        .long_about(long_about);
    entry(program, command, |c: ProcessCli<S>| run(c.command))
}

/// Parse the command line of `program` and run it: what `run` returns is printed to
/// stdout; a failure to stderr as `PROGRAM: message`, with exit code 2 (usage) or 1
/// (run).
pub fn main<C: Parser>(program: &str, run: impl FnOnce(C) -> Result<String, Failure>) -> ExitCode {
    entry(program, C::command(), run)
}

fn entry<C: clap::FromArgMatches>(
    program: &str,
    command: clap::Command,
    run: impl FnOnce(C) -> Result<String, Failure>,
) -> ExitCode {
    let parsed = command
        .try_get_matches()
        .and_then(|m| C::from_arg_matches(&m));
    let cli = match parsed {
        Ok(c) => c,
        Err(e) => {
            let shown = matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            );
            if shown {
                let _ = e.print();
                return match e.kind() {
                    ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => ExitCode::from(2),
                    _ => ExitCode::SUCCESS,
                };
            }
            eprintln!("{}", one_line(program, &e));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(text) => {
            if !text.is_empty() {
                print_line(&text);
            }
            ExitCode::SUCCESS
        }
        Err(Failure::Usage(m)) => {
            eprintln!("{program}: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Run(m)) => {
            eprintln!("{program}: {m}");
            // a run ended by a termination signal exits as the shell expects: 128 + signal
            match crate::lifetime::termination() {
                Some((sig, _)) => ExitCode::from(u8::try_from(128 + sig).unwrap_or(1)),
                None => ExitCode::from(1),
            }
        }
    }
}

/// Print a line on stdout; a closed pipe (`… | head`) ends the program quietly with
/// success instead of a panic.
pub fn print_line(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{text}").and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("stdout: {e}");
        std::process::exit(1);
    }
}

/// One line for a usage error: what is wrong, which argument, what is allowed.
pub fn one_line(program: &str, e: &clap::Error) -> String {
    let arg = match e.get(ContextKind::InvalidArg) {
        Some(ContextValue::String(s)) => s.clone(),
        Some(ContextValue::Strings(v)) => v.join(", "),
        _ => String::new(),
    };
    let value = match e.get(ContextKind::InvalidValue) {
        Some(ContextValue::String(s)) => s.clone(),
        _ => String::new(),
    };
    let allowed = match e.get(ContextKind::ValidValue) {
        Some(ContextValue::Strings(v)) => format!(" (allowed: {})", v.join(", ")),
        _ => String::new(),
    };
    let first = e.to_string();
    let first = first
        .lines()
        .next()
        .unwrap_or("")
        .trim_start_matches("error: ")
        .to_string();
    match e.kind() {
        ErrorKind::InvalidValue | ErrorKind::ValueValidation if !arg.is_empty() => {
            if allowed.is_empty() {
                format!("{program}: {first}")
            } else {
                format!("{program}: invalid value '{value}' for {arg}{allowed}")
            }
        }
        ErrorKind::MissingRequiredArgument => {
            format!("{program}: missing required argument {arg} (see {program} --help)")
        }
        _ => format!("{program}: {first}{allowed} (see {program} --help)"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn overrides_are_key_value() {
        assert_eq!(super::parse_set("a.b=2"), Ok(("a.b".into(), "2".into())));
        assert!(super::parse_set("a.b").is_err());
        assert!(super::parse_set("=2").is_err());
    }
}
