//! The process side of the conversation, shared by every process's `serve` command:
//! Hello → Setup → Ready (or Error naming the bad key; its numbers: the interface node
//! coordinates, x y z per node, when the Setup names an interface) → per step: interface
//! data (Traction, Displacement, ...) and BeginStep → StepDone and the step's own
//! interface data → Shutdown → Summary. The process supplies how to read its setup and
//! how to run; the run reports each step through the callback, which answers the
//! coupler and hands back the next step's interface data.

use crate::{Kind, Link, Message, Side};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    /// Run `serve(run id, name, timeout)`; the exit code (2: a bad run id, 1: the run
    /// failed), errors on stderr prefixed with `program`.
    pub fn run(
        self,
        program: &str,
        serve: impl FnOnce(u64, &str, Duration) -> Result<(), String>,
    ) -> std::process::ExitCode {
        let Ok(id) = u64::from_str_radix(&self.run_id, 16) else {
            eprintln!(
                "{program}: --run-id {}: not a hexadecimal number",
                self.run_id
            );
            return std::process::ExitCode::from(2);
        };
        let name = self.name.as_deref().unwrap_or(program);
        match serve(id, name, Duration::from_secs_f64(self.timeout.max(0.0))) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("{program}: {e}");
                std::process::ExitCode::from(1)
            }
        }
    }
}

/// What a process reports after a step.
pub struct Report<'a> {
    pub index: usize,
    /// steps of the whole run (the last one is not followed by a BeginStep)
    pub steps: usize,
    pub time: f64,
    pub numbers: &'a [f64],
    /// interface data of the step, sent after the StepDone (e.g. the wall tractions)
    pub outgoing: Vec<(Kind, Vec<f64>)>,
}

/// The callback a run calls after each step: the interface data that came with the
/// next BeginStep (empty after the last step).
pub type AfterStep<'a> = dyn FnMut(&Report) -> Result<Vec<Message>, String> + 'a;

/// The data kinds that may precede a BeginStep.
const DATA: [Kind; 5] = [
    Kind::Traction,
    Kind::Velocity,
    Kind::Displacement,
    Kind::GridVelocity,
    Kind::Geometry,
];

/// The interface data up to and including the next BeginStep.
fn expect_step(link: &Link, timeout: Duration) -> Result<Vec<Message>, String> {
    let mut data = Vec::new();
    loop {
        let mut kinds = DATA.to_vec();
        kinds.push(Kind::BeginStep);
        let m = expect(link, &kinds, timeout)?;
        if m.kind() == Some(Kind::BeginStep) {
            return Ok(data);
        }
        data.push(m);
    }
}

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

/// Serve run `run_id` as process `name`. `setup` reads the Setup text (the scene header,
/// the process's section and `[serve]`; its error names the key) and gives the state and
/// the interface node coordinates (empty: no interface); `run` runs from the first
/// step's interface data, calling the callback after each step, and returns the summary
/// (JSON text). The output directory is the Setup's `[serve] out`.
pub fn serve<T>(
    run_id: u64,
    name: &str,
    capabilities: &str,
    timeout: Duration,
    setup: impl FnOnce(&str) -> Result<(T, Vec<f64>), String>,
    run: impl FnOnce(T, Option<PathBuf>, Vec<Message>, &mut AfterStep) -> Result<String, String>,
) -> Result<(), String> {
    let link = Link::open(run_id, name, Side::Process)?;
    let send = |kind: Kind, step: u64, time: f64, text: &str, numbers: &[f64]| {
        link.send(&Message::new(kind, run_id, step, time, text, numbers))
    };
    send(Kind::Hello, 0, 0.0, capabilities, &[])?;
    let m = expect(&link, &[Kind::Setup], timeout)?;
    let out = toml_out(&m.text);
    let (state, geometry) = match setup(&m.text) {
        Ok(s) => s,
        Err(e) => {
            send(Kind::Error, 0, 0.0, &e, &[])?;
            return Err(e);
        }
    };
    send(Kind::Ready, 0, 0.0, "", &geometry)?;
    let first = expect_step(&link, timeout)?;
    let mut after = |r: &Report| -> Result<Vec<Message>, String> {
        send(Kind::StepDone, r.index as u64, r.time, "", r.numbers)?;
        for (kind, numbers) in &r.outgoing {
            send(*kind, r.index as u64, r.time, "", numbers)?;
        }
        if r.index + 1 < r.steps {
            expect_step(&link, timeout)
        } else {
            Ok(Vec::new())
        }
    };
    let summary = match run(state, out, first, &mut after) {
        Ok(s) => s,
        Err(e) => {
            let _ = send(Kind::Error, 0, 0.0, &e, &[]);
            return Err(e);
        }
    };
    match expect(&link, &[Kind::Shutdown], timeout) {
        Ok(_) => {}
        Err(e) if e == SHUT_DOWN => {}
        Err(e) => return Err(e),
    }
    send(Kind::Summary, 0, 0.0, &summary, &[])?;
    // keep the ports alive until the coupler has the summary (a sample sent just before
    // exit can be lost): it answers with a last Shutdown
    let _ = expect(&link, &[Kind::Shutdown], Duration::from_secs(5));
    Ok(())
}

/// `[serve] out` of a Setup text, if any.
fn toml_out(text: &str) -> Option<PathBuf> {
    serve_key(text, "out").map(PathBuf::from)
}

/// A string key of the Setup's `[serve]` table (`out`, `interface`).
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
