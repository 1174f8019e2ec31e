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
    /// Continue from a checkpoint: a checkpoint directory (OUT/checkpoints/step-NNNNNN), a run's output directory (its newest checkpoint) or a .ckpt file. The scene must be the checkpoint's (the number of steps, the end time in proportion, the output and the threads may change); the continued run writes to --out, which must be another directory. Checkpoints are written where [scene] checkpoint = { every = N, at = [k, ...] } says
    #[arg(long, value_name = "PATH")]
    pub restart: Option<PathBuf>,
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
    /// Another package's runs of the same problem, put on the plots beside ours: a CSV
    /// whose header names `dofs`, `wall_s` and error columns of the study's names (the
    /// fluid's `eps_v`, `eps_p`; the solid's `error`), and for the legend `package`,
    /// `element`, `cell`, `steps` where it has them (e.g. ../shared/peers/beltrami/results.csv)
    #[arg(long, value_name = "CSV")]
    pub peers: Option<PathBuf>,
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
    /// Read the scene with `read` and, with `--restart`, the checkpoint of `process`
    /// (their errors, and a checkpoint that does not match the scene, are usage
    /// errors); build the run into `--out` with `build`, restore it, run it to its last
    /// step with the checkpoints its scene asks for ([`crate::serve::run_all`]; its
    /// errors are run failures); what `describe` says of the summary.
    pub fn run<S, L: crate::serve::Lifecycle>(
        &self,
        process: &str,
        read: impl FnOnce(&std::path::Path, &[(String, String)]) -> Result<S, L::Error>,
        build: impl FnOnce(&S, Option<&std::path::Path>) -> Result<L, L::Error>,
        describe: impl FnOnce(&L::Summary) -> String,
    ) -> Result<String, Failure>
    where
        L::Error: From<String>,
    {
        use crate::checkpoint::{self, Checkpoint};
        let scene = read(&self.scene, &self.sets).map_err(Failure::usage)?;
        let restart = match &self.restart {
            None => None,
            Some(p) => {
                checkpoint::outside(p, &self.out).map_err(Failure::Usage)?;
                let file = checkpoint::resolve(p, process, false).map_err(Failure::Usage)?;
                Some((Checkpoint::read(&file).map_err(Failure::Usage)?, file))
            }
        };
        let _claim = OutDir::claim(&self.out).map_err(Failure::Usage)?;
        checkpoint::clear_stale(&self.out);
        let mut run = build(&scene, Some(&self.out)).map_err(Failure::run)?;
        if let Some((c, file)) = restart {
            run.restore(&c)
                .map_err(|e| Failure::Usage(format!("--restart {}: {e}", file.display())))?;
            eprintln!(
                "{process}: continuing from {} after step {} (t = {})",
                file.display(),
                c.step,
                c.time
            );
        }
        let summary = crate::serve::run_all(run, process, Some(&self.out)).map_err(Failure::run)?;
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

/// Per-step progress on stderr for a long run, whether or not stderr is a terminal: on a
/// terminal one line rewritten every step; otherwise (a batch job, a process under the
/// coupler, which echoes its children's lines) a line for the first step, then one at
/// most every [`Progress::INTERVAL_S`] seconds, and one for the last step.
pub struct Progress {
    tty: bool,
    last: Option<std::time::Instant>,
    shown: bool,
}

impl Progress {
    pub const INTERVAL_S: f64 = 5.0;

    pub fn new() -> Progress {
        use std::io::IsTerminal as _;
        Progress {
            tty: std::io::stderr().is_terminal(),
            last: None,
            shown: false,
        }
    }

    /// Step `k` of `n` is done; `line` says what it did (`[fluid] step 3/100 …`).
    pub fn step(&mut self, k: usize, n: usize, line: impl FnOnce() -> String) {
        if self.tty {
            eprint!("\r{}   ", line());
            self.shown = true;
            return;
        }
        let due = self
            .last
            .is_none_or(|t| t.elapsed().as_secs_f64() >= Self::INTERVAL_S);
        if due || k == n {
            eprintln!("{}", line());
            self.last = Some(std::time::Instant::now());
        }
    }

    /// End a terminal's rewritten line before other output.
    pub fn finish(&mut self) {
        if self.tty && self.shown {
            eprintln!();
            self.shown = false;
        }
    }
}

impl Default for Progress {
    fn default() -> Self {
        Progress::new()
    }
}

/// The lock file of an output directory in use: the writing run's process id.
const LOCK: &str = ".fsi-lock";
/// The files the last run into a directory wrote, one relative path per line.
const WRITTEN: &str = ".fsi-written";

/// An output directory claimed by one run (`--out`). Claiming it (1) refuses a directory
/// another live run writes to (its lock names the process), and (2) removes the files
/// the previous run into it wrote, as listed when that run ended, so no stale VTU, log
/// or summary of an earlier run stays beside the new ones; files that no run wrote (a
/// user's own) are kept. Dropping the claim — at the end of the run, on its error path
/// and on a caught signal — lists what this run wrote and releases the lock.
pub struct OutDir {
    dir: PathBuf,
    before: std::collections::BTreeSet<PathBuf>,
}

impl OutDir {
    pub fn claim(dir: &std::path::Path) -> Result<OutDir, String> {
        let shown = dir.display();
        std::fs::create_dir_all(dir).map_err(|e| format!("{shown}: cannot create: {e}"))?;
        let lock = dir.join(LOCK);
        let me = std::process::id();
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(mut f) => {
                    use std::io::Write as _;
                    writeln!(f, "{me}").map_err(|e| format!("{}: {e}", lock.display()))?;
                    break;
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let pid = std::fs::read_to_string(&lock)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    if let Some(pid) = pid.filter(|&p| p != me && alive(p)) {
                        return Err(format!(
                            "{shown}: in use by another run (process {pid}, lock {}): choose another --out, or wait for it (if no run writes there, remove the lock)",
                            lock.display()
                        ));
                    }
                    // the lock of a run that died without releasing it
                    let _ = std::fs::remove_file(&lock);
                }
                Err(e) => return Err(format!("{}: cannot create: {e}", lock.display())),
            }
        }
        if !lock.exists() {
            return Err(format!("{shown}: another run claimed it at the same time"));
        }
        if let Ok(list) = std::fs::read_to_string(dir.join(WRITTEN)) {
            for rel in list.lines().map(std::path::Path::new) {
                // only relative paths below the directory (a damaged list removes nothing else)
                if rel
                    .components()
                    .all(|c| matches!(c, std::path::Component::Normal(_)))
                {
                    let _ = std::fs::remove_file(dir.join(rel));
                    // and the folders the run made, once empty
                    let mut parent = rel.parent();
                    while let Some(p) = parent.filter(|p| !p.as_os_str().is_empty()) {
                        if std::fs::remove_dir(dir.join(p)).is_err() {
                            break;
                        }
                        parent = p.parent();
                    }
                }
            }
            let _ = std::fs::remove_file(dir.join(WRITTEN));
        }
        Ok(OutDir {
            dir: dir.to_path_buf(),
            before: files_below(dir),
        })
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        let written: Vec<String> = files_below(&self.dir)
            .difference(&self.before)
            .map(|p| p.display().to_string())
            .collect();
        let _ = std::fs::write(self.dir.join(WRITTEN), written.join("\n") + "\n");
        let _ = std::fs::remove_file(self.dir.join(LOCK));
    }
}

/// Whether process `pid` is alive (Linux: it has a /proc entry that is not a zombie).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // the state follows the parenthesized command name
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// The files below `dir`, relative to it (links not followed; the claim's own files left
/// out).
fn files_below(dir: &std::path::Path) -> std::collections::BTreeSet<PathBuf> {
    let mut out = std::collections::BTreeSet::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(dir.join(&rel)) else {
            continue;
        };
        for e in entries.flatten() {
            let r = rel.join(e.file_name());
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(r),
                Ok(_) if r != std::path::Path::new(LOCK) && r != std::path::Path::new(WRITTEN) => {
                    out.insert(r);
                }
                _ => {}
            }
        }
    }
    out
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

/// Split a command line into words as a POSIX shell does, without expanding anything:
/// blanks separate words; `'…'` is literal; `"…"` is literal but for `\"`, `\\`,
/// `\$` and `` \` ``; a backslash outside quotes takes the next character. A path with
/// a space is written `'/my dir/solid'` or `/my\ dir/solid`. An unclosed quote is an
/// error.
pub fn shell_words(line: &str) -> Result<Vec<String>, String> {
    let mut words = Vec::new();
    let mut word: Option<String> = None;
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        match c {
            c if c.is_whitespace() => {
                if let Some(w) = word.take() {
                    words.push(w);
                }
            }
            '\'' => {
                let w = word.get_or_insert_with(String::new);
                loop {
                    match chars.next() {
                        Some('\'') => break,
                        Some(c) => w.push(c),
                        None => return Err(format!("'{line}': an unclosed ' quote")),
                    }
                }
            }
            '"' => {
                let w = word.get_or_insert_with(String::new);
                loop {
                    match chars.next() {
                        Some('"') => break,
                        Some('\\') => match chars.next() {
                            Some(c @ ('"' | '\\' | '$' | '`')) => w.push(c),
                            Some(c) => {
                                w.push('\\');
                                w.push(c);
                            }
                            None => return Err(format!("'{line}': an unclosed \" quote")),
                        },
                        Some(c) => w.push(c),
                        None => return Err(format!("'{line}': an unclosed \" quote")),
                    }
                }
            }
            '\\' => {
                let w = word.get_or_insert_with(String::new);
                match chars.next() {
                    Some(c) => w.push(c),
                    None => return Err(format!("'{line}': a trailing backslash")),
                }
            }
            c => word.get_or_insert_with(String::new).push(c),
        }
    }
    words.extend(word);
    Ok(words)
}

/// Words joined into one line that [`shell_words`] splits back into them (for messages
/// and logs): a word with a blank, a quote or a backslash is single-quoted.
pub fn shell_join(words: &[String]) -> String {
    words
        .iter()
        .map(|w| {
            let plain = !w.is_empty()
                && w.chars()
                    .all(|c| !c.is_whitespace() && !matches!(c, '\'' | '"' | '\\' | '$' | '`'));
            if plain {
                w.clone()
            } else {
                format!("'{}'", w.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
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

    #[test]
    fn command_lines_split_as_a_shell_splits_them() {
        let w = |s: &str| super::shell_words(s).unwrap();
        assert_eq!(w("  ./solid  --x 1 "), ["./solid", "--x", "1"]);
        assert_eq!(w("'/my dir/solid' a"), ["/my dir/solid", "a"]);
        assert_eq!(w(r"/my\ dir/solid"), ["/my dir/solid"]);
        assert_eq!(w(r#""a \"b\" \n" c''d"#), [r#"a "b" \n"#, "cd"]);
        assert_eq!(w("x ''"), ["x", ""]);
        assert!(w("").is_empty());
        for bad in ["'open", "\"open", "trailing\\"] {
            assert!(super::shell_words(bad).is_err(), "{bad}");
        }
        // joined words split back into themselves
        let words: Vec<String> = ["/a b/c", "it's", "", "$HOME", "plain"]
            .map(String::from)
            .to_vec();
        assert_eq!(
            super::shell_words(&super::shell_join(&words)).unwrap(),
            words
        );
    }
}
