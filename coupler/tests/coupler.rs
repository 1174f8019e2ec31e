//! The coupler end to end: a solid scene through the coupler gives the standalone
//! numbers; the MCAP log is read by the official Python reader and by `inspect`; a
//! replay reproduces the recorded replies exactly and finds a changed one; faults (a
//! killed, crashing, hanging or misbehaving process, a bad scene key) stop the run with
//! the process named, the log readable, no child left, and an immediate rerun works.
//!
//! Needs the `solid` binary beside the coupler (`cargo nextest run --workspace` builds it).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_coupler"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn coupler(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_coupler"))
        .args(args)
        .current_dir(fsi_tests::workspace_root())
        .output()
        .expect("run coupler")
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Run `scene` through the coupler into `dir/coupled` and with the `process` binary
/// alone into `dir/alone`; the two summaries must agree on `keys`. Returns the coupler's
/// summary.
fn coupled_equals_standalone(
    dir: &Path,
    scene: &str,
    process: &str,
    sets: &[&str],
    keys: &[&str],
) -> serde_json::Value {
    let run = |program: PathBuf, out: &Path| {
        let mut args = vec!["run", scene, "--out", out.to_str().unwrap()];
        args.extend(sets);
        let o = Command::new(program)
            .args(&args)
            .current_dir(fsi_tests::workspace_root())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        json(&out.join("summary.json"))
    };
    let c = run(
        PathBuf::from(env!("CARGO_BIN_EXE_coupler")),
        &dir.join("coupled"),
    );
    let alone = run(bin_dir().join(process), &dir.join("alone"));
    let cs = &c["processes"][process]["summary"];
    for key in keys {
        assert_eq!(
            cs[*key], alone[*key],
            "{key}: coupled {} standalone {}",
            cs[*key], alone[*key]
        );
    }
    assert_eq!(
        c["processes"].as_object().unwrap().len(),
        1,
        "only the {process} runs"
    );
    c
}

/// `coupler replay LOG --process solid` into `out`: exit code and report.
fn replay_solid(log: &Path, out: &Path) -> (Option<i32>, String) {
    let o = coupler(&[
        "replay",
        log.to_str().unwrap(),
        "--process",
        "solid",
        "--out",
        out.to_str().unwrap(),
    ]);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

const TUBE: [&str; 4] = [
    "--set",
    "solid.mesh.cells=[2, 2, 1]",
    "--set",
    "scene.steps=4",
];

#[test]
fn a_solid_scene_through_the_coupler_gives_the_standalone_numbers_and_a_readable_log() {
    let dir = fsi_tests::scratch("coupler-solid");
    let out = dir.join("coupled");
    let keys = [
        "errors",
        "dofs",
        "newton_iterations",
        "max_volume_change",
        "steps",
    ];
    let c = coupled_equals_standalone(&dir, "runs/solid-tube.toml", "solid", &TUBE, &keys);
    assert!(c["exchange_s"].as_f64().unwrap() < c["wall_s"].as_f64().unwrap());
    // the official Python reader reads the log: every message, on its channels
    let check = r#"
import sys
from mcap.reader import make_reader
topics = {}
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    for schema, channel, message in r.iter_messages(log_time_order=True):
        assert schema.name == "fsi.wire.Message" and channel.message_encoding == "fsi-wire-v1"
        topics[channel.topic] = topics.get(channel.topic, 0) + 1
        assert int.from_bytes(message.data[0:4], "little") == 0x46534957
print(sum(topics.values()), topics["/solid/down/begin_step"], topics["/solid/up/step_done"])
"#;
    let r = Command::new(fsi_tests::python())
        .args(["-c", check, out.join("exchange.mcap").to_str().unwrap()])
        .output()
        .expect("python with mcap");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let counts = String::from_utf8_lossy(&r.stdout).trim().to_string();
    assert_eq!(counts, format!("{} 4 4", c["messages"]), "{counts}");
    let o = coupler(&["inspect", out.join("exchange.mcap").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("/solid/up/step_done"),
        "{text}"
    );
    // replay: the same replies exactly
    let (code, text) = replay_solid(&out.join("exchange.mcap"), &dir.join("replay"));
    assert!(
        code == Some(0) && text.contains("equal within 0e0"),
        "{text}"
    );
}

/// The fluid too: the Beltrami scene through the coupler gives the standalone errors.
#[test]
fn a_fluid_scene_through_the_coupler_gives_the_standalone_numbers() {
    let dir = fsi_tests::scratch("coupler-fluid");
    let sets = ["--set", "fluid.mesh.cells=2", "--set", "scene.steps=10"];
    let keys = ["errors", "dofs", "newton_iterations", "steps"];
    coupled_equals_standalone(&dir, "runs/beltrami.toml", "fluid", &sets, &keys);
    let out = dir.join("coupled");
    assert!(out.join("fluid/fluid.pvd").exists());
}

/// A log with one recorded reply changed: the replay reports the channel and the step.
#[test]
fn replay_finds_the_first_difference() {
    use coupler::record::{read, Recorder};
    let dir = fsi_tests::scratch("coupler-replay");
    let out = dir.join("run");
    let mut args = vec![
        "run",
        "runs/solid-tube.toml",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(TUBE);
    assert!(coupler(&args).status.success());
    let (msgs, finished) = read(&out.join("exchange.mcap")).unwrap();
    assert!(finished);
    let changed = dir.join("changed.mcap");
    let mut rec = Recorder::create(&changed).unwrap();
    for r in msgs {
        let mut m = r.message;
        if m.kind() == Some(wire::Kind::StepDone) && m.header.step == 2 {
            m.numbers[0] += 1e-9;
        }
        rec.record(&r.process, r.direction, &m).unwrap();
    }
    rec.finish().unwrap();
    let (code, text) = replay_solid(&changed, &dir.join("replay"));
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("first difference: /solid/up/step_done at step 2"),
        "{text}"
    );
    // a log of the earlier protocol is refused with the reason
    let (msgs, _) = read(&out.join("exchange.mcap")).unwrap();
    let old = dir.join("v1.mcap");
    let mut rec = Recorder::create(&old).unwrap();
    for r in msgs {
        let mut m = r.message;
        m.header.version = 1;
        rec.record(&r.process, r.direction, &m).unwrap();
    }
    rec.finish().unwrap();
    let o = coupler(&["replay", old.to_str().unwrap(), "--process", "solid"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("recorded with protocol version 1"), "{err}");
}

use fsi_tests::children_of;

/// SIGKILL the solid mid-run: the coupler names it and the signal, exits non-zero, leaves
/// the log readable up to the kill and no child behind; a rerun at once works.
#[test]
fn a_killed_process_stops_the_run_cleanly() {
    let dir = fsi_tests::scratch("coupler-kill");
    let out = dir.join("run");
    let child = Command::new(env!("CARGO_BIN_EXE_coupler"))
        .args([
            "run",
            "runs/solid-carotid.toml",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "scene.steps=200",
        ])
        .current_dir(fsi_tests::workspace_root())
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // wait until the solid is stepping, then kill it
    let start = Instant::now();
    let victim = loop {
        let kids = children_of(child.id());
        let log = out.join("solid/history.csv");
        if !kids.is_empty() && std::fs::read_to_string(&log).map_or(0, |s| s.lines().count()) > 3 {
            break kids[0];
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the solid never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status()
        .unwrap();
    let coupler_pid = child.id();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("coupler: solid") && err.contains("exited") && err.contains("signal: 9"),
        "{err}"
    );
    assert!(children_of(coupler_pid).is_empty());
    assert!(
        !Path::new(&format!("/proc/{victim}")).exists() || {
            // a zombie would still be listed with state Z
            std::fs::read_to_string(format!("/proc/{victim}/stat"))
                .map_or(true, |s| !s.contains(" Z "))
        }
    );
    let o = coupler(&["inspect", out.join("exchange.mcap").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("/solid/up/step_done"),
        "{text}"
    );
    // an immediate rerun works
    let again = dir.join("again");
    let mut args = vec![
        "run",
        "runs/solid-tube.toml",
        "--out",
        again.to_str().unwrap(),
    ];
    args.extend(TUBE);
    let o = coupler(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn faults_name_the_process_and_the_reason() {
    let dir = fsi_tests::scratch("coupler-faults");
    let fake = env!("CARGO_BIN_EXE_fsi-fake-peer");
    let hang = format!("{fake} hang");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--set".into(), "solid.mesh.shape=\"prism\"".into()],
            "solid.mesh.shape",
        ),
        (
            vec!["--solid-command".into(), format!("{fake} wrong-version")],
            "protocol version 99",
        ),
        (
            vec!["--solid-command".into(), format!("{fake} nan")],
            "non-finite value NaN",
        ),
        (
            vec!["--solid-command".into(), format!("{fake} crash")],
            "exit status: 3",
        ),
        (
            vec![
                "--solid-command".into(),
                hang,
                "--set".into(),
                "coupling.timeout_s=1.0".into(),
            ],
            "no reply within the timeout",
        ),
        (
            vec!["--solid-command".into(), "/nonexistent/solid".into()],
            "cannot start",
        ),
    ];
    for (k, (extra, expect)) in cases.into_iter().enumerate() {
        let out = dir.join(format!("case{k}"));
        let mut args: Vec<String> = vec![
            "run".into(),
            "runs/solid-tube.toml".into(),
            "--out".into(),
            out.display().to_string(),
        ];
        args.extend(extra);
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let o = coupler(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("coupler: ") && err.contains(expect),
            "{args:?}: {err}"
        );
        if expect != "cannot start" {
            let o = coupler(&["inspect", out.join("exchange.mcap").to_str().unwrap()]);
            assert!(o.status.success(), "{args:?}: the log stays readable");
        }
    }
}

/// One-way FSI (runs/fsi-tube.toml), on hexahedral and tetrahedral (P2+, face bubbles
/// condensed onto the geometry nodes) fluid walls: the fluid's wall forces load the solid
/// wall every step; the total force the solid's residual carries equals the
/// fluid's to round-off; the solid side replays exactly; a non-conforming interface and
/// a missing scheme are refused.
#[test]
fn one_way_fsi_transfers_the_wall_force_conservatively() {
    let dir = fsi_tests::scratch("coupler-fsi");
    let mut peaks = Vec::new();
    for shape in ["tet", "hex"] {
        let out = dir.join(format!("run-{shape}"));
        let o = coupler(&[
            "run",
            "runs/fsi-tube.toml",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "scene.steps=3",
            "--set",
            &format!("fluid.mesh.shape=\"{shape}\""),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let c = json(&out.join("summary.json"));
        let iface = &c["interface"];
        println!("one-way FSI, {shape} fluid wall: {iface}");
        assert_eq!(iface["nodes"], 81, "{shape}");
        assert!(
            iface["force_mismatch"].as_f64().unwrap() < 1e-13,
            "{shape}: {iface}"
        );
        // the solid's assembled residual on the interface under the forces it received
        assert!(
            iface["interface_imbalance"].as_f64().unwrap() < 1e-8,
            "{shape}: {iface}"
        );
        let peak: Vec<f64> = iface["peak_wall_force"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(peak[0] > 1.0, "the pressure pushes the wall out: {iface}");
        peaks.push(peak);
        for p in ["fluid", "solid"] {
            assert_eq!(c["processes"][p]["summary"]["steps"], 3, "{p}");
        }
        assert!(
            c["processes"]["solid"]["summary"]["max_displacement"]
                .as_f64()
                .unwrap()
                > 0.0
        );
    }
    // two discretisations of the same flow: the wall forces agree to the discretisation
    let rel = (0..3)
        .map(|a| (peaks[0][a] - peaks[1][a]).powi(2))
        .sum::<f64>()
        .sqrt()
        / peaks[1].iter().map(|v| v * v).sum::<f64>().sqrt();
    println!(
        "one-way FSI: peak wall force tet {:?} hex {:?}, relative difference {rel:.2e}",
        peaks[0], peaks[1]
    );
    assert!(rel < 0.05, "{rel}");
    let out = dir.join("run-hex");
    let (code, text) = replay_solid(&out.join("exchange.mcap"), &dir.join("replay"));
    assert!(
        code == Some(0) && text.contains("equal within 0e0"),
        "the solid side replays exactly: {text}"
    );
    // a scene error found before any process starts: exit 2; the interfaces' mismatch,
    // found once the processes have answered: 1 (the run failed)
    for (set, expect, code) in [
        ("solid.mesh.cells=[2, 3, 4]", "does not conform", 1),
        ("coupling.scheme=\"two_way\"", "allowed \"one_way\"", 2),
        (
            "coupling.overlap=1",
            "coupling.overlap = 1: allowed true",
            2,
        ),
    ] {
        let o = coupler(&[
            "run",
            "runs/fsi-tube.toml",
            "--out",
            dir.join("bad").to_str().unwrap(),
            "--set",
            set,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{set}: {err}");
        assert!(err.contains(expect), "{set}: {err}");
    }
}

/// One-way coupling overlaps the processes (`coupling.overlap`, the default): the
/// fluid is asked its next step before the solid answers this one — the log shows the
/// fluid's Solve of step 2 before the solid's StepDone of step 1 — and the numbers are
/// those of the run one process at a time, bit for bit. The summary gives each
/// process's busy and idle time and the overlap.
#[test]
fn one_way_overlap_solves_fluid_and_solid_at_once_with_the_same_numbers() {
    use coupler::record::{read, Direction};
    let dir = fsi_tests::scratch("coupler-overlap");
    let mut runs = Vec::new();
    for overlap in [true, false] {
        let out = dir.join(format!("overlap-{overlap}"));
        let o = coupler(&[
            "run",
            "runs/fsi-tube.toml",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "scene.steps=3",
            "--set",
            &format!("coupling.overlap={overlap}"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (log, finished) = read(&out.join("exchange.mcap")).unwrap();
        assert!(finished);
        let at = |process: &str, dir: Direction, kind: wire::Kind, step: u64| {
            log.iter()
                .position(|r| {
                    r.process == process
                        && r.direction == dir
                        && r.message.kind() == Some(kind)
                        && r.message.header.step == step
                })
                .unwrap_or_else(|| panic!("{process} {kind:?} step {step} in the log"))
        };
        for step in 0..2 {
            let fluid_asked = at("fluid", Direction::Down, wire::Kind::Solve, step + 1);
            let solid_answered = at("solid", Direction::Up, wire::Kind::StepDone, step);
            assert_eq!(
                fluid_asked < solid_answered,
                overlap,
                "overlap {overlap}: the fluid's Solve of step {} at {fluid_asked}, the solid's StepDone of step {} at {solid_answered}",
                step + 2,
                step + 1
            );
        }
        let c = json(&out.join("summary.json"));
        assert_eq!(c["interface"]["overlap"], overlap);
        for p in ["fluid", "solid"] {
            let s = &c["processes"][p];
            let (busy, idle) = (s["busy_s"].as_f64().unwrap(), s["idle_s"].as_f64().unwrap());
            assert!(busy > 0.0 && idle >= 0.0, "{p}: {s}");
        }
        assert!(c["overlap_s"].as_f64().unwrap() >= 0.0 && c["coupler_s"].as_f64().is_some());
        runs.push(c);
    }
    for (p, keys) in [
        (
            "fluid",
            &["newton_iterations", "factorizations", "steps"][..],
        ),
        (
            "solid",
            &["newton_iterations", "max_displacement", "max_volume_change"][..],
        ),
    ] {
        for key in keys {
            let (a, b) = (
                &runs[0]["processes"][p]["summary"][key],
                &runs[1]["processes"][p]["summary"][key],
            );
            assert!(
                !a.is_null() && a == b,
                "{p} {key}: overlapped {a}, in turn {b}"
            );
        }
    }
    for key in ["peak_wall_force", "force_mismatch", "interface_imbalance"] {
        assert_eq!(
            runs[0]["interface"][key], runs[1]["interface"][key],
            "{key}"
        );
    }
}

/// `fsi-fake-peer --help` prints its usage (it panicked); without a mode and a run id it
/// says what it takes and exits 2.
#[test]
fn the_fake_peer_explains_itself() {
    let fake = env!("CARGO_BIN_EXE_fsi-fake-peer");
    let o = Command::new(fake).arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("MODE"), "{o:?}");
    let o = Command::new(fake).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("wrong-version | nan | crash | hang") && !err.contains("panicked"),
        "{err}"
    );
}
