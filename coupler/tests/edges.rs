//! The coupler's edges, as a new user meets them (issue: hardening, item 6): a command
//! whose path has a space (an argv list in the scene, a shell-quoted string on the
//! command line); relative mesh paths that mean the scene's folder under the coupler as
//! standalone; a child's stderr with bytes that are not UTF-8; a program that never
//! speaks the protocol; `inspect` and `replay` on files that are not logs, a NaN
//! tolerance and a log that stops early; two runs into one directory; the files of an
//! earlier run into the same directory.
//!
//! Needs the `solid` and `mesher` binaries beside the coupler (`cargo nextest run
//! --workspace` builds them).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_coupler"))
        .parent()
        .unwrap()
        .join(name)
}

fn run_in(dir: &Path, program: &Path, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("start")
}

fn coupler(args: &[&str]) -> Output {
    run_in(
        &fsi_tests::workspace_root(),
        Path::new(env!("CARGO_BIN_EXE_coupler")),
        args,
    )
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A solid scene on a mesh file given relative to the scene: a 2³ hexahedral cube
/// stretched along x, written to `dir/scene/` with its mesh in `dir/scene/mesh/`.
fn scene_with_mesh_file(dir: &Path, extra: &str) -> PathBuf {
    let scene_dir = dir.join("scene");
    std::fs::create_dir_all(scene_dir.join("mesh")).unwrap();
    let mesh = scene_dir.join("mesh/cube.msh");
    let o = run_in(
        dir,
        &bin("mesher"),
        &[
            "box",
            "--dim",
            "3",
            "--cells",
            "2",
            "--shape",
            "hex",
            "--out",
            mesh.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let mut text = String::from(
        r#"[scene]
name = "cube"
dim = 3
t_end = 1.0
steps = 2

[solid]
material = { law = "neo_hookean", g = 1.5 }
mesh = { file = "mesh/cube.msh" }

[[solid.boundary]]
regions = ["xmin"]
components = [0]
value = 0.0

[[solid.boundary]]
regions = ["ymin"]
components = [1]
value = 0.0

[[solid.boundary]]
regions = ["zmin"]
components = [2]
value = 0.0

[[solid.boundary]]
regions = ["xmax"]
components = [0]
value = 0.3
"#,
    );
    text.push_str(extra);
    let scene = scene_dir.join("cube.toml");
    std::fs::write(&scene, text).unwrap();
    scene
}

/// The log of the cube scene run through the coupler into `dir/run`.
fn cube_log(dir: &Path) -> PathBuf {
    let scene = scene_with_mesh_file(dir, "");
    let out = dir.join("run");
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    out.join("exchange.mcap")
}

/// A command whose path has a space runs, given as an argv list in the scene and as a
/// shell-quoted string on the command line; a relative mesh path is the scene folder's
/// under the coupler (run from another directory) as standalone, with the same numbers.
#[test]
fn commands_with_spaces_and_relative_mesh_paths() {
    let dir = fsi_tests::scratch("edges-paths");
    let spaced = dir.join("my bin");
    std::fs::create_dir_all(&spaced).unwrap();
    let solid = spaced.join("solid");
    std::os::unix::fs::symlink(bin("solid"), &solid).unwrap();
    let scene = scene_with_mesh_file(
        &dir,
        &format!(
            "\n[coupling]\nsolid_command = [{:?}]\n",
            solid.display().to_string()
        ),
    );
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    // from a directory that is not the scene's: the mesh is still found
    let o = run_in(
        &elsewhere,
        Path::new(env!("CARGO_BIN_EXE_coupler")),
        &["run", scene.to_str().unwrap(), "--out", "coupled"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let coupled = json(&elsewhere.join("coupled/summary.json"));
    assert_eq!(
        coupled["processes"]["solid"]["command"].as_str(),
        Some(format!("'{}'", solid.display()).as_str()),
        "the command as run, quoted"
    );
    let o = run_in(
        &elsewhere,
        &bin("solid"),
        &["run", scene.to_str().unwrap(), "--out", "alone"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let alone = json(&elsewhere.join("alone/summary.json"));
    let d = |s: &serde_json::Value| s["max_displacement"].as_f64().expect("max_displacement");
    assert_eq!(d(&coupled["processes"]["solid"]["summary"]), d(&alone));
    assert!(d(&alone) > 0.29, "{alone}");
    // the shell-quoted form on the command line, and the unclosed quote refused
    let quoted = format!("'{}'", solid.display());
    let o = run_in(
        &elsewhere,
        Path::new(env!("CARGO_BIN_EXE_coupler")),
        &[
            "run",
            scene.to_str().unwrap(),
            "--out",
            "quoted",
            "--solid-command",
            &quoted,
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.join("unclosed").to_str().unwrap(),
        "--solid-command",
        "'/my dir/solid",
    ]);
    // a bad argument, found before any process starts
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("an unclosed ' quote"), "{}", stderr(&o));
}

/// A child's stderr with bytes that are not UTF-8 is shown lossily and read to its end:
/// the run goes on (a wrapper writes the bytes, then runs the solid), and a child that
/// dies after such a line is reported with it.
#[test]
fn stderr_that_is_not_utf8_is_shown_lossily() {
    let dir = fsi_tests::scratch("edges-stderr");
    let scene = scene_with_mesh_file(&dir, "");
    let wrapper = format!(
        "sh -c 'printf \"\\377\\376 bytes from the wrapper\\n\" >&2; exec \"$0\" \"$@\"' {}",
        bin("solid").display()
    );
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.join("wrapped").to_str().unwrap(),
        "--solid-command",
        &wrapper,
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("\u{fffd}\u{fffd} bytes from the wrapper"),
        "{err}"
    );
    assert!(
        err.contains("[solid] step 2/2"),
        "the solid's lines after it: {err}"
    );
    let dying = "sh -c 'printf \"last words \\377\\n\" >&2; exit 3'";
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.join("dying").to_str().unwrap(),
        "--solid-command",
        dying,
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("exited (exit status: 3)") && err.contains("last words \u{fffd}"),
        "{err}"
    );
    assert!(!err.contains("(no stderr output)"), "{err}");
}

/// A program that never speaks the protocol is named after the handshake timeout, not
/// after the hour of the request timeout.
#[test]
fn a_program_that_never_speaks_the_protocol_is_named() {
    let dir = fsi_tests::scratch("edges-handshake");
    let scene = scene_with_mesh_file(&dir, "\n[coupling]\nhandshake_timeout_s = 1.0\n");
    let start = Instant::now();
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.join("silent").to_str().unwrap(),
        "--solid-command",
        "sh -c 'echo starting >&2; sleep 60'",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no Hello within the handshake timeout of 1.0 s")
            && err.contains("does not speak the protocol")
            && err.contains("starting"),
        "{err}"
    );
    assert!(
        start.elapsed() < Duration::from_secs(30),
        "{:?}",
        start.elapsed()
    );
}

/// `inspect` and `replay` answer files that are not logs with an error naming the file,
/// refuse a NaN tolerance, and say when a log stops before the end of its run.
#[test]
fn inspect_and_replay_on_bad_and_truncated_logs() {
    let dir = fsi_tests::scratch("edges-logs");
    let noise = fsi_tests::noise(5000, 0x2545_f491_4f6c_dd1d);
    for (name, bytes) in [
        ("noise.mcap", noise),
        ("empty.mcap", Vec::new()),
        (
            "summary.mcap",
            br#"{"scene": "tube", "messages": 24}"#.to_vec(),
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        for args in [
            vec!["inspect", path.to_str().unwrap()],
            vec!["replay", path.to_str().unwrap(), "--process", "solid"],
        ] {
            let o = coupler(&args);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(
                err.contains(name) && err.contains("not an MCAP"),
                "{args:?}: {err}"
            );
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        }
    }
    // a real log
    let log = cube_log(&dir);
    let o = coupler(&[
        "replay",
        log.to_str().unwrap(),
        "--process",
        "solid",
        "--tol",
        "nan",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--tol NaN: allowed a finite number >= 0"),
        "{}",
        stderr(&o)
    );
    // the log cut after step 1's reply: replayed as far as it goes, and said so
    use coupler::record::{read, Recorder};
    let (msgs, _) = read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    let mut rec = Recorder::create(&cut).unwrap();
    for r in msgs.iter().take_while(|r| {
        !(r.message.header.step >= 1 && r.message.kind() == Some(wire::Kind::BeginStep))
    }) {
        rec.record(&r.process, r.direction, &r.message).unwrap();
    }
    rec.finish().unwrap();
    let start = Instant::now();
    let o = coupler(&["replay", cut.to_str().unwrap(), "--process", "solid"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", stderr(&o));
    assert!(
        text.contains("the log stops early") && text.contains("up to step 1, where the log stops"),
        "{text}"
    );
    assert!(
        start.elapsed() < Duration::from_secs(8),
        "no wait for a Shutdown"
    );
}

/// Two runs into one directory: the second is refused while the first runs, naming it;
/// a rerun into the directory removes the earlier run's files (not a user's own), so no
/// VTU of a longer earlier run stays beside the new ones.
#[test]
fn one_run_per_directory_and_no_stale_files() {
    let dir = fsi_tests::scratch("edges-outdir");
    let scene = scene_with_mesh_file(&dir, "");
    let out = dir.join("out");
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "scene.steps=3",
        "--set",
        "solid.output.interval=1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("solid/solid-00003.vtu").exists());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    // a run into it while another one runs there
    let slow = format!(
        "sh -c 'sleep 3; exec \"$0\" \"$@\"' {}",
        bin("solid").display()
    );
    let first = Command::new(env!("CARGO_BIN_EXE_coupler"))
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "scene.steps=1",
            "--solid-command",
            &slow,
        ])
        .current_dir(fsi_tests::workspace_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lock = out.join(".fsi-lock");
    let start = Instant::now();
    while !lock.exists() {
        assert!(start.elapsed() < Duration::from_secs(20), "no lock");
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    // refused before any process starts, as `fluid run` and `solid run` refuse it
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("in use by another run") && err.contains(&format!("process {}", first.id())),
        "{err}"
    );
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // the first run's files are gone but for what the last run wrote; notes.txt stays
    assert!(!out.join("solid/solid-00003.vtu").exists(), "a stale VTU");
    assert!(out.join("solid/solid-00001.vtu").exists());
    assert!(out.join("notes.txt").exists(), "a user's file removed");
    assert!(!lock.exists(), "the lock released");
    assert_eq!(
        json(&out.join("solid/summary.json"))["steps"].as_u64(),
        Some(1)
    );
}

/// Fuzzing the wire decoder and the MCAP log reader (issue: hardening, item 8):
/// mutations of recorded messages (headers with huge or negative lengths, truncations,
/// flipped bits) and of a whole log are decoded or refused with an error, never a
/// panic, never an allocation from an unchecked length.
#[test]
fn the_wire_decoder_and_the_log_reader_never_panic() {
    let dir = fsi_tests::scratch("edges-fuzz");
    let log = cube_log(&dir);
    let (msgs, _) = coupler::record::read(&log).unwrap();
    let mut inputs = Vec::new();
    for (k, r) in msgs.iter().enumerate() {
        inputs.extend(fsi_tests::mutations(
            &r.message.to_bytes(),
            200,
            0x1000 + k as u64,
        ));
    }
    fsi_tests::assert_never_panics("wire message", &inputs, |b| {
        wire::Message::from_bytes(b).is_ok()
    });
    let bytes = std::fs::read(&log).unwrap();
    let probe = dir.join("probe.mcap");
    let inputs = fsi_tests::mutations(&bytes, 1000, 0x2000);
    fsi_tests::assert_never_panics("MCAP log", &inputs, |b| {
        std::fs::write(&probe, b).unwrap();
        coupler::record::read(&probe).is_ok()
    });
}

/// Progress and results on the console (issue: hardening, item 7): under the coupler
/// (stderr a pipe) the fluid prints its first and last step and a line every few
/// seconds between, and the coupler's last line carries each process's Newton
/// iterations, wall time and errors.
#[test]
fn a_coupled_run_shows_progress_and_its_results() {
    let dir = fsi_tests::scratch("edges-progress");
    let o = coupler(&[
        "run",
        "runs/beltrami.toml",
        "--out",
        dir.join("run").to_str().unwrap(),
        "--set",
        "fluid.mesh.cells=2",
    ]);
    let (out, err) = (String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("[fluid] step 1/100 t = 1.0000e-3 Newton"),
        "{err}"
    );
    assert!(
        err.contains("[fluid] step 100/100 t = 1.0000e-1 Newton"),
        "{err}"
    );
    let lines = err
        .lines()
        .filter(|l| l.starts_with("[fluid] step"))
        .count();
    assert!(
        lines < 20,
        "not every step of a short run: {lines} lines\n{err}"
    );
    assert!(
        out.contains("; fluid: ") && out.contains("Newton iterations") && out.contains("eps_v "),
        "{out}"
    );
}
