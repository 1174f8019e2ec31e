//! `coupler inspect LOG`: channels, message counts, steps and time range of a log.
//! `coupler replay LOG --process NAME [--command CMD]`: start the process (or another
//! command that speaks the protocol), feed it the recorded requests in order, compare
//! its replies with the recorded ones, and report the first step where they differ and
//! the largest difference per channel.

use crate::process::Process;
use crate::record::{read, topic, Direction, Recorder};
use fem::Error;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Duration;
use wire::Kind;

/// The text of `coupler inspect`.
pub fn inspect(log: &Path) -> Result<String, Error> {
    let (msgs, finished) = read(log)?;
    // channel -> (count, first step, last step, first time, last time, payload words)
    let mut ch: BTreeMap<String, (usize, u64, u64, u64, u64, u64)> = BTreeMap::new();
    for r in &msgs {
        let t = topic(&r.process, r.direction, r.message.kind().expect("kind"));
        let h = &r.message.header;
        let e = ch.entry(t).or_insert((0, u64::MAX, 0, u64::MAX, 0, 0));
        e.0 += 1;
        e.1 = e.1.min(h.step);
        e.2 = e.2.max(h.step);
        e.3 = e.3.min(r.log_time);
        e.4 = e.4.max(r.log_time);
        e.5 += h.len;
    }
    let mut s = String::new();
    let t0 = msgs.iter().map(|r| r.log_time).min().unwrap_or(0);
    let t1 = msgs.iter().map(|r| r.log_time).max().unwrap_or(0);
    writeln!(
        s,
        "{}: {} messages on {} channels over {:.3} s{}",
        log.display(),
        msgs.len(),
        ch.len(),
        (t1 - t0) as f64 * 1e-9,
        if finished {
            ""
        } else {
            " (unfinished log: read linearly, the open chunk is lost)"
        }
    )
    .ok();
    for (name, m) in crate::record::metadata(log)? {
        if name == crate::run::RESTART_METADATA {
            let get = |k: &str| m.get(k).map_or("?", String::as_str);
            writeln!(
                s,
                "continued from checkpoint {} after step {} (t = {})",
                get("checkpoint"),
                get("step"),
                get("time")
            )
            .ok();
        }
    }
    writeln!(
        s,
        "{:<32} {:>8} {:>7} {:>7} {:>10} {:>10} {:>12}",
        "channel", "messages", "step0", "step1", "t0 [s]", "t1 [s]", "f64 words"
    )
    .ok();
    for (t, (n, a, b, ta, tb, words)) in ch {
        writeln!(
            s,
            "{t:<32} {n:>8} {a:>7} {b:>7} {:>10.4} {:>10.4} {words:>12}",
            (ta - t0) as f64 * 1e-9,
            (tb - t0) as f64 * 1e-9
        )
        .ok();
    }
    // coupling iterations per step: the Solves of each step (the most of any process)
    let mut per: BTreeMap<(String, u64), u32> = BTreeMap::new();
    for r in msgs
        .iter()
        .filter(|r| r.direction == Direction::Down && r.message.kind() == Some(Kind::Solve))
    {
        let h = &r.message.header;
        let e = per.entry((r.process.clone(), h.step)).or_insert(0);
        *e = (*e).max(h.iteration + 1);
    }
    let mut steps: BTreeMap<u64, u32> = BTreeMap::new();
    for ((_, step), n) in per {
        let e = steps.entry(step).or_insert(0);
        *e = (*e).max(n);
    }
    if steps.values().any(|&n| n > 1) {
        let total: u32 = steps.values().sum();
        let list: Vec<String> = steps.values().map(|n| n.to_string()).collect();
        writeln!(
            s,
            "coupling iterations per step: mean {:.2}, max {} over {} steps: {}",
            total as f64 / steps.len() as f64,
            steps.values().max().expect("steps"),
            steps.len(),
            list.join(" ")
        )
        .ok();
    }
    Ok(s)
}

/// Outcome of a replay.
pub struct Replay {
    pub report: String,
    pub equal: bool,
}

/// Replay the requests to `process` of `log` into `command`, comparing the replies
/// (numbers within `tol`, absolute; texts equal except Hello and Summary, which carry
/// times).
pub fn replay(
    log: &Path,
    process: &str,
    command: &[String],
    tol: f64,
    out: &Path,
) -> Result<Replay, Error> {
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(Error::new(format!(
            "--tol {tol}: allowed a finite number >= 0 (the largest absolute difference that counts as equal)"
        )));
    }
    let (msgs, finished) = read(log)?;
    let msgs: Vec<_> = msgs.into_iter().filter(|r| r.process == process).collect();
    if msgs.is_empty() {
        return Err(Error::new(format!(
            "{}: no messages of process '{process}'",
            log.display()
        )));
    }
    std::fs::create_dir_all(out)
        .map_err(|e| Error::new(format!("{}: cannot create: {e}", out.display())))?;
    let mut rec = Recorder::create(&out.join("replay.mcap"))?;
    let run_id = wire::new_run_id();
    // a log that stops before the process's Shutdown (its run failed or was killed) is
    // replayed as far as it goes, and the report says so
    let stopped = msgs
        .iter()
        .rev()
        .find(|r| r.direction == Direction::Down)
        .filter(|r| r.message.kind() != Some(Kind::Shutdown))
        .map(|r| {
            (
                r.message.header.step + 1,
                r.message.kind().expect("kind").name(),
            )
        });
    let mut p = Process::launch(process, command, run_id, Duration::from_secs(3600))?;
    let mut worst: BTreeMap<String, f64> = BTreeMap::new();
    let mut first: Option<String> = None;
    let mut compared = 0;
    let result = (|| -> Result<(), Error> {
        for r in &msgs {
            let kind = r.message.kind().expect("kind");
            match r.direction {
                Direction::Down => {
                    let mut m = r.message.clone();
                    m.header.run_id = run_id;
                    if kind == Kind::Setup {
                        // the replayed process writes under the replay's directory
                        let mut t: toml::Table = toml::from_str(&m.text)
                            .map_err(|e| Error::new(format!("recorded setup: {e}")))?;
                        if let Some(s) = t.get_mut("serve").and_then(|s| s.as_table_mut()) {
                            s.insert(
                                "out".into(),
                                toml::Value::String(out.join(process).display().to_string()),
                            );
                        }
                        let text = toml::to_string(&t).map_err(|e| Error::new(e.to_string()))?;
                        m = wire::Message::new(
                            Kind::Setup,
                            run_id,
                            m.header.step,
                            m.header.time,
                            &text,
                            &m.numbers,
                        );
                    } else if kind == Kind::Checkpoint {
                        // and its checkpoints there too, not over the recorded run's
                        let step = Path::new(&m.text).file_name().unwrap_or_default();
                        let dir = out.join("checkpoints").join(step);
                        let text = dir.display().to_string();
                        let h = m.header;
                        m = wire::Message::new(
                            Kind::Checkpoint,
                            run_id,
                            h.step,
                            h.time,
                            &text,
                            &[],
                        );
                    }
                    p.send(&mut rec, &m)?;
                }
                Direction::Up => {
                    let got = p.receive(&mut rec, &[kind, Kind::Error])?;
                    compared += 1;
                    let want = &r.message;
                    let t = topic(process, Direction::Up, kind);
                    let mut diff: f64 = 0.0;
                    let mut why = None;
                    if got.header.step != want.header.step {
                        why = Some(format!(
                            "step {} against {}",
                            got.header.step, want.header.step
                        ));
                    } else if got.numbers.len() != want.numbers.len() {
                        why = Some(format!(
                            "{} numbers against {}",
                            got.numbers.len(),
                            want.numbers.len()
                        ));
                    } else {
                        for (a, b) in got.numbers.iter().zip(&want.numbers) {
                            diff = diff.max((a - b).abs());
                        }
                        if diff > tol {
                            why = Some(format!("largest difference {diff:e} > {tol:e}"));
                        } else if !matches!(kind, Kind::Hello | Kind::Summary | Kind::Checkpoint)
                            && got.text != want.text
                        {
                            why = Some("texts differ".into());
                        }
                    }
                    let w = worst.entry(t.clone()).or_insert(0.0);
                    *w = w.max(diff);
                    if let (Some(why), None) = (why, &first) {
                        first = Some(format!(
                            "first difference: {t} at step {} iteration {}: {why}",
                            want.header.step, want.header.iteration
                        ));
                    }
                }
            }
        }
        if stopped.is_some() {
            let step = msgs.last().map_or(0, |r| r.message.header.step);
            let bye = wire::Message::new(Kind::Shutdown, run_id, step, 0.0, "", &[]);
            p.send(&mut rec, &bye)?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => {
            p.finish(Duration::from_secs(10));
        }
        Err(e) => {
            p.kill();
            return Err(e);
        }
    }
    rec.finish()?;
    let mut report = String::new();
    writeln!(
        report,
        "replayed {} messages to {process} ({}), compared {compared} replies",
        msgs.iter()
            .filter(|r| r.direction == Direction::Down)
            .count(),
        wire::cli::shell_join(command)
    )
    .ok();
    if let Some((step, kind)) = stopped {
        writeln!(
            report,
            "the log stops early: its last request to {process} is the {kind} of step {step}, with no Shutdown after it{} (replayed up to there)",
            if finished { "" } else { "; the log is unfinished, its writer died" }
        )
        .ok();
    }
    for (t, d) in &worst {
        writeln!(report, "  {t:<32} largest difference {d:e}").ok();
    }
    let equal = first.is_none();
    writeln!(
        report,
        "{}",
        first.unwrap_or_else(|| match stopped {
            Some((step, _)) =>
                format!("equal within {tol:e} up to step {step}, where the log stops"),
            None => format!("equal within {tol:e}"),
        })
    )
    .ok();
    Ok(Replay { report, equal })
}
