//! Restart: a run stopped after a checkpointed step (the coupled run: by SIGTERM) and
//! continued from it gives the uninterrupted run's numbers to the last bit — the standalone fluid (BDF2, a
//! Windkessel outlet, the time-averaged wall shear stress), the moving solid with
//! modified Newton (its kept factorization carried over), and the two-way coupled ALE
//! run (every message of every process after the checkpoint compared, the accelerator's
//! columns carried over); the continued log says where it started; a checkpoint of
//! another scene, step length, process, or a damaged one is refused with one message
//! that names why.
//!
//! Needs the `fluid`, `solid` and `mesher` binaries beside the coupler (`cargo nextest
//! run --workspace` builds them).

use coupler::record::Direction;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn program(name: &str, args: &[&str]) -> Output {
    Command::new(fsi_tests::binary(name))
        .args(args)
        .current_dir(fsi_tests::workspace_root())
        .output()
        .expect("run")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn refused(o: &Output, code: i32, says: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{err}");
    assert!(err.contains(says), "expected {says:?} in: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one message: {err}");
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&read(p)).unwrap()
}

/// The lines of a CSV after its header whose first column (the step) exceeds `after`.
fn rows_after(p: &Path, after: usize) -> Vec<String> {
    String::from_utf8(read(p))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.split(',').next().unwrap().parse::<usize>().unwrap() > after)
        .map(str::to_string)
        .collect()
}

fn with_sets<'a>(args: &[&'a str], sets: &'a [String]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    for s in sets {
        v.extend(["--set", s.as_str()]);
    }
    v
}

/// `PROGRAM run SCENE` into `dir/a` with `sets` and the checkpoints `schedule`, then
/// continued into `dir/b` from `start(dir/a)` with `sets` alone; the two output
/// directories and the continued run's stderr.
fn stop_and_continue(
    name: &str,
    scene: &str,
    dir: &Path,
    sets: &[String],
    schedule: &str,
    start: impl Fn(&Path) -> PathBuf,
) -> (PathBuf, PathBuf, String) {
    let (a, b) = (dir.join("a"), dir.join("b"));
    let mut first = sets.to_vec();
    first.push(format!("scene.checkpoint={schedule}"));
    let args = ["run", scene, "--out", a.to_str().unwrap()];
    ok(&program(name, &with_sets(&args, &first)), "uninterrupted");
    let from = start(&a);
    let args = [
        "run",
        scene,
        "--out",
        b.to_str().unwrap(),
        "--restart",
        from.to_str().unwrap(),
    ];
    let o = program(name, &with_sets(&args, sets));
    ok(&o, "continued");
    (a, b, String::from_utf8_lossy(&o.stderr).to_string())
}

/// The same bytes in the file `f` of both runs.
fn same_file(a: &Path, b: &Path, f: &str) {
    assert!(read(&a.join(f)) == read(&b.join(f)), "{f} differs");
}

const WINDKESSEL: &str = "runs/windkessel-channel.toml";

fn windkessel_sets() -> Vec<String> {
    [
        "scene.steps=20",
        "scene.t_end=0.2",
        "fluid.time_scheme=\"bdf2\"",
        "fluid.output.every=0.05",
        "fluid.history.wall_shear_stress=[\"ymin\"]",
        "fluid.history.wss_average=[0.05, 0.2]",
    ]
    .map(String::from)
    .to_vec()
}

#[test]
fn a_standalone_fluid_continued_from_a_checkpoint_gives_the_same_numbers_bit_for_bit() {
    // the direct solver's modified Newton and GMRES on it (the LU at hand carried
    // over), the iterative symmetric corrections (the block preconditioner rebuilt from
    // the restored state); the wall shear stress's window open at the checkpoint, and
    // closed before it
    // (and the iterative corrections held to 2 GMRES iterations: every solve
    // unconverged, the count carried over)
    for (linear, window, budget) in [
        ("direct", "[0.05, 0.2]", None),
        ("gmres", "[0.02, 0.06]", None),
        ("iterative", "[0.05, 0.2]", None),
        ("iterative", "[0.05, 0.2]", Some(2)),
    ] {
        let tag = budget.map_or(String::new(), |b| format!("-{b}"));
        let dir = fsi_tests::scratch(&format!("restart-fluid-{linear}{tag}"));
        let mut sets = windkessel_sets();
        sets.push(format!("fluid.newton.linear=\"{linear}\""));
        sets.push(format!("fluid.history.wss_average={window}"));
        if let Some(b) = budget {
            sets.push(format!("fluid.newton.gmres_iterations={b}"));
        }
        // continued from the checkpoint after step 7 (not the newest)
        let (a, b, err) = stop_and_continue(
            "fluid",
            WINDKESSEL,
            &dir,
            &sets,
            "{ at = [7], every = 10 }",
            |a| a.join("checkpoints/step-000007"),
        );
        for k in [7, 10, 20] {
            let f = a.join(format!("checkpoints/step-{k:06}/fluid.ckpt"));
            assert!(f.is_file(), "{}", f.display());
        }
        assert!(err.contains("after step 7 (t = 0.07"), "{err}");
        // an unconverged GMRES is warned about at the first (in the first part: the
        // count is carried over)
        assert!(!err.contains("warning"), "{err}");
        // the frames after the checkpoint (every 0.05: t = 0.1, 0.15, 0.2, no other),
        // the Windkessel and boundary rows: the same bytes
        let frames = |d: &Path| -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(d)
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .filter(|n| n.starts_with("fluid-") && n.ends_with(".vtu"))
                .collect();
            v.sort();
            v
        };
        assert_eq!(
            frames(&b),
            ["fluid-00010.vtu", "fluid-00015.vtu", "fluid-00020.vtu"],
            "{linear}"
        );
        for f in frames(&b) {
            same_file(&a, &b, &f);
        }
        for csv in ["windkessel.csv", "boundaries.csv"] {
            let (x, y) = (rows_after(&a.join(csv), 7), rows_after(&b.join(csv), 0));
            assert_eq!(x.len(), 13, "{csv}");
            assert_eq!(x, y, "{linear}: {csv}");
        }
        let (sa, sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
        for k in [
            "newton_iterations",
            "gmres_iterations",
            "gmres_unconverged",
            "inner_iterations",
            "t_end",
            "max_speed",
        ] {
            assert_eq!(sa[k], sb[k], "{linear}{tag}: {k}");
        }
        let unconverged = sa["gmres_unconverged"].as_u64().unwrap_or(0);
        assert_eq!(
            unconverged > 0,
            budget.is_some(),
            "{linear}{tag}: {unconverged}"
        );
        // the time average: over a window that spans the checkpoint the same bytes;
        // one closed before it keeps its summary (its file is the first run's)
        assert!(sa["wss_average"].is_object());
        assert_eq!(sa["wss_average"], sb["wss_average"], "{linear}");
        assert_eq!(b.join("wss-average.vtu").exists(), window == "[0.05, 0.2]");
        if b.join("wss-average.vtu").exists() {
            same_file(&a, &b, "wss-average.vtu");
        }
    }
}

/// A mesh in a moving frame (`fluid.mesh_motion`, the translating cylinder's ALE run)
/// continued from a checkpoint: its node positions go on from `x(0) + U t` at the
/// checkpoint's time, every force row after it the same bytes.
#[test]
fn a_translating_mesh_continues_bit_for_bit() {
    let dir = fsi_tests::scratch("restart-mesh-motion");
    let mesh = dir.join("cylinder.msh");
    let r = Command::new(fsi_tests::python())
        .arg(fsi_tests::workspace_root().join("runs/studies/cylinder_mesh.py"))
        .args([mesh.to_str().unwrap(), "0.08", "0.02", "1.1", "0.205"])
        .output()
        .unwrap();
    ok(&r, "cylinder_mesh.py");
    let sets = vec![
        format!("fluid.mesh.file={:?}", mesh.to_str().unwrap()),
        "scene.steps=8".into(),
        "scene.t_end=0.8".into(),
        "fluid.time_scheme=\"bdf2\"".into(),
    ];
    let (a, b, err) = stop_and_continue(
        "fluid",
        "runs/moving-cylinder-ale-2d.toml",
        &dir,
        &sets,
        "{ at = [3] }",
        |a| a.join("checkpoints/step-000003"),
    );
    assert!(err.contains("after step 3"), "{err}");
    let (x, y) = (
        rows_after(&a.join("boundaries.csv"), 3),
        rows_after(&b.join("boundaries.csv"), 0),
    );
    assert_eq!(x.len(), 5);
    assert_eq!(x, y);
}

#[test]
fn a_moving_solid_with_modified_newton_continues_bit_for_bit() {
    let dir = fsi_tests::scratch("restart-solid");
    // modified Newton: the factorization at hand at the checkpoint goes on being used
    let sets: Vec<String> = [
        "solid.newton.reuse_factorization=true",
        "solid.output.interval=30",
    ]
    .map(String::from)
    .to_vec();
    let (a, b, _) = stop_and_continue(
        "solid",
        "runs/solid-cantilever-vibration.toml",
        &dir,
        &sets,
        "{ every = 45 }",
        |a| a.join("checkpoints/step-000090"),
    );
    let frames: Vec<_> = std::fs::read_dir(&b)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".vtu"))
        .collect();
    assert!(frames.len() >= 3, "{frames:?}");
    for f in &frames {
        same_file(&a, &b, f);
    }
    let (sa, sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
    assert_eq!(sa["newton_iterations"], sb["newton_iterations"]);
}

fn channel_sets() -> Vec<String> {
    [
        "scene.t_end=0.05",
        "scene.steps=10",
        "solid.material.g=200.0",
        "solid.density=1.0",
        "fluid.output={ vtu = true, interval = 5 }",
    ]
    .map(String::from)
    .to_vec()
}

/// Every message a process sent in steps `from..` of a log, by process, kind, step and
/// iteration (their numbers' bits, their texts).
type Replies = BTreeMap<(String, String, u64, u32, usize), (Vec<u64>, String)>;

fn replies(log: &Path, from: u64) -> Replies {
    let (msgs, finished) = coupler::record::read(log).unwrap();
    assert!(finished);
    let mut out = Replies::new();
    for r in msgs {
        let h = r.message.header;
        let kind = r.message.kind().unwrap();
        if r.direction != Direction::Up
            || h.step < from
            || matches!(
                kind,
                wire::Kind::Hello
                    | wire::Kind::Ready
                    | wire::Kind::Summary
                    | wire::Kind::Checkpoint
            )
        {
            continue;
        }
        let mut key = (
            r.process.clone(),
            kind.name().to_string(),
            h.step,
            h.iteration,
            0,
        );
        while out.contains_key(&key) {
            key.4 += 1;
        }
        let bits = r.message.numbers.iter().map(|v| v.to_bits()).collect();
        out.insert(key, (bits, r.message.text.clone()));
    }
    out
}

#[test]
fn a_two_way_coupled_run_stopped_and_continued_repeats_every_exchange_bit_for_bit() {
    let dir = fsi_tests::scratch("restart-coupled");
    let scene = "runs/fsi-channel-2d.toml";
    let mut sets = channel_sets();
    sets.extend(["scene.steps=20".to_string(), "scene.t_end=0.1".into()]);
    // the uninterrupted run, without checkpoints
    let (a, s, b) = (dir.join("a"), dir.join("s"), dir.join("b"));
    let args = ["run", scene, "--out", a.to_str().unwrap()];
    ok(
        &program("coupler", &with_sets(&args, &sets)),
        "uninterrupted",
    );
    // the same run checkpointing every 4 steps, stopped by SIGTERM once the checkpoint
    // after step 4 is whole (the coupler's file is its last)
    let mut first = sets.clone();
    first.push("scene.checkpoint={ every = 4 }".into());
    let args = ["run", scene, "--out", s.to_str().unwrap()];
    let mut child = Command::new(fsi_tests::binary("coupler"))
        .args(with_sets(&args, &first))
        .current_dir(fsi_tests::workspace_root())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = s.join("checkpoints/step-000004");
    let t0 = std::time::Instant::now();
    while !start.join("coupler.ckpt").is_file() {
        assert!(t0.elapsed().as_secs() < 120, "no checkpoint after step 4");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let status = child.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(143),
        "stopped by SIGTERM before its end"
    );
    assert!(!s.join("checkpoints/step-000020").exists());
    for p in ["fluid", "solid", "grid", "coupler"] {
        let f = start.join(format!("{p}.ckpt"));
        assert!(f.is_file(), "{}", f.display());
    }
    let args = [
        "run",
        scene,
        "--out",
        b.to_str().unwrap(),
        "--restart",
        start.to_str().unwrap(),
    ];
    ok(&program("coupler", &with_sets(&args, &sets)), "continued");
    // every StepDone, force, displacement, velocity and geometry of steps 5..20 (step
    // index 4 on) of every process: the same bits, iteration by iteration
    let (x, y) = (
        replies(&a.join("exchange.mcap"), 4),
        replies(&b.join("exchange.mcap"), 0),
    );
    assert!(x.len() > 150, "{} replies", x.len());
    assert_eq!(x.len(), y.len());
    for (k, v) in &x {
        assert_eq!(Some(v), y.get(k), "{k:?}");
    }
    // the continued log has no step before the checkpoint and says where it started
    let (msgs, _) = coupler::record::read(&b.join("exchange.mcap")).unwrap();
    assert!(msgs
        .iter()
        .filter(|r| r.message.kind() == Some(wire::Kind::BeginStep))
        .all(|r| r.message.header.step >= 4));
    let meta = coupler::record::metadata(&b.join("exchange.mcap")).unwrap();
    let (name, m) = &meta[0];
    assert_eq!(name, coupler::run::RESTART_METADATA);
    assert_eq!(m["step"], "4");
    assert_eq!(m["checkpoint"], start.display().to_string());
    let o = program(
        "coupler",
        &["inspect", b.join("exchange.mcap").to_str().unwrap()],
    );
    ok(&o, "inspect");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("continued from checkpoint") && text.contains("after step 4"));
    same_file(&a, &b, "fluid/fluid-00010.vtu");
    same_file(&a, &b, "fluid/fluid-00020.vtu");
    let csv = "fluid/boundaries.csv";
    assert_eq!(rows_after(&a.join(csv), 4), rows_after(&b.join(csv), 0));
    let (sa, sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
    assert_eq!(sa["interface"]["iterations"], sb["interface"]["iterations"]);
    assert_eq!(
        sa["interface"]["peak_wall_force"],
        sb["interface"]["peak_wall_force"]
    );
}

/// The fictitious-domain cavity with two flexible leaflets (`[solid]`, `[solid_in]`, each
/// with a seat; `runs/fd-ventricle-flexible-2d.toml`), checkpointed after step 2 and
/// continued: every reply of steps 3 and 4 — the seated leaflet's `closed` and
/// `seat_depth` among them — the same bits.
#[test]
fn a_fictitious_domain_run_with_two_leaflets_continues_bit_for_bit() {
    let dir = fsi_tests::scratch("restart-fd-flexible");
    let sets: Vec<String> = ["scene.steps=4", "scene.t_end=0.47619047619047616"]
        .map(String::from)
        .to_vec();
    let (a, b, _) = stop_and_continue(
        "coupler",
        "runs/fd-ventricle-flexible-2d.toml",
        &dir,
        &sets,
        "{ at = [2] }",
        |a| a.join("checkpoints/step-000002"),
    );
    for p in ["fluid", "solid", "solid_in", "coupler"] {
        let f = a.join(format!("checkpoints/step-000002/{p}.ckpt"));
        assert!(f.is_file(), "{}", f.display());
    }
    let (x, y) = (
        replies(&a.join("exchange.mcap"), 2),
        replies(&b.join("exchange.mcap"), 0),
    );
    assert!(x.keys().any(|k| k.0 == "solid_in" && k.1 == "step_done"));
    assert_eq!(x.len(), y.len());
    for (k, v) in &x {
        assert_eq!(Some(v), y.get(k), "{k:?}");
    }
    let csv = "fluid/boundaries.csv";
    assert_eq!(rows_after(&a.join(csv), 2), rows_after(&b.join(csv), 0));
}

#[test]
fn a_one_way_coupled_run_continues_bit_for_bit() {
    // the 3D tube: the fluid's forces load the solid, whose LDLᵀ gives way to the LU
    // before the checkpoint (that choice carried over)
    let dir = fsi_tests::scratch("restart-one-way");
    let sets: Vec<String> = ["scene.steps=4", "solid.output.interval=1"]
        .map(String::from)
        .to_vec();
    let (a, b, _) = stop_and_continue(
        "coupler",
        "runs/fsi-tube.toml",
        &dir,
        &sets,
        "{ at = [2] }",
        |a| a.to_path_buf(),
    );
    let (x, y) = (
        replies(&a.join("exchange.mcap"), 2),
        replies(&b.join("exchange.mcap"), 0),
    );
    assert!(
        x.len() >= 8 && x == y,
        "{} against {} replies",
        x.len(),
        y.len()
    );
    for f in [
        "fluid/fluid-00004.vtu",
        "solid/solid-00003.vtu",
        "solid/solid-00004.vtu",
    ] {
        same_file(&a, &b, f);
    }
    // the force checks and the peak wall force over the whole run
    let (sa, sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
    for k in ["force_mismatch", "interface_imbalance", "peak_wall_force"] {
        assert_eq!(sa["interface"][k], sb["interface"][k], "{k}");
    }
}

#[test]
fn checkpoints_that_do_not_match_are_refused_naming_why() {
    let dir = fsi_tests::scratch("restart-refused");
    let a = dir.join("a");
    let mut sets = windkessel_sets();
    sets.push("scene.checkpoint={ at = [5] }".into());
    let args = ["run", WINDKESSEL, "--out", a.to_str().unwrap()];
    ok(&program("fluid", &with_sets(&args, &sets)), "checkpointed");
    let c = dir.join("c");
    let (cs, as_) = (c.to_str().unwrap(), a.to_str().unwrap());
    let fluid = |restart: &str, extra: &[&str]| {
        let mut s = windkessel_sets();
        s.extend(extra.iter().map(|v| v.to_string()));
        let args = ["run", WINDKESSEL, "--out", cs, "--restart", restart];
        program("fluid", &with_sets(&args, &s))
    };
    // another scene: the key that differs, with both values
    refused(
        &fluid(as_, &["fluid.viscosity={ eta0 = 0.2 }"]),
        2,
        "another scene (scene 'windkessel-channel'): fluid.viscosity.eta0: 0.1 in the checkpoint, 0.2 in the scene",
    );
    // another step length; more steps at the same length continue
    refused(
        &fluid(as_, &["scene.steps=40"]),
        2,
        "time step is 1e-2, this scene's 5e-3",
    );
    // (a killed run's checkpoints, which it could not list as its files, do not
    // survive the next run into its directory)
    let stale = c.join("checkpoints/step-000099");
    std::fs::create_dir_all(&stale).unwrap();
    std::fs::copy(
        a.join("checkpoints/step-000005/fluid.ckpt"),
        stale.join("fluid.ckpt"),
    )
    .unwrap();
    ok(
        &fluid(as_, &["scene.steps=30", "scene.t_end=0.3"]),
        "longer at the same step",
    );
    assert!(!stale.exists(), "a stale checkpoint survived");
    assert!(json(&c.join("summary.json"))["t_end"].as_f64().unwrap() > 0.299);
    // inside the output directory it would empty
    let args = ["run", WINDKESSEL, "--out", as_, "--restart", as_];
    refused(
        &program("fluid", &with_sets(&args, &windkessel_sets())),
        2,
        "which the continued run empties",
    );
    // the solid's checkpoint, none at all, a damaged one (its data, its header)
    let ck = a.join("checkpoints/step-000005/fluid.ckpt");
    let other = dir.join("solid.ckpt");
    let mut c = wire::checkpoint::Checkpoint::read(&ck).unwrap();
    c.process = "solid".into();
    c.write(&other).unwrap();
    refused(
        &fluid(other.to_str().unwrap(), &[]),
        2,
        "the checkpoint is the solid's, not the fluid's",
    );
    refused(
        &fluid(dir.to_str().unwrap(), &[]),
        2,
        "no checkpoint of the fluid there",
    );
    let damaged = dir.join("damaged.ckpt");
    let original = read(&ck);
    let n = original.len();
    for at in [n - 5, 40] {
        let mut bytes = original.clone();
        bytes[at] ^= 0x01;
        std::fs::write(&damaged, &bytes).unwrap();
        refused(
            &fluid(damaged.to_str().unwrap(), &[]),
            2,
            "does not match its checksum (the file is damaged or truncated)",
        );
    }
    std::fs::write(&damaged, &original[..n / 2]).unwrap();
    refused(&fluid(damaged.to_str().unwrap(), &[]), 2, "truncated");
    // the solid's load curve is relative to t_end: a longer run is another load
    let t = dir.join("tube");
    let args = [
        "run",
        "runs/solid-tube-2d.toml",
        "--out",
        t.to_str().unwrap(),
    ];
    let once = ["scene.checkpoint={ at = [5] }".to_string()];
    ok(&program("solid", &with_sets(&args, &once)), "tube");
    let longer = ["scene.steps=20".to_string(), "scene.t_end=2.0".into()];
    let args = [
        "run",
        "runs/solid-tube-2d.toml",
        "--out",
        cs,
        "--restart",
        t.to_str().unwrap(),
    ];
    refused(
        &program("solid", &with_sets(&args, &longer)),
        2,
        "the solid's load curve is relative to t_end",
    );
    // the coupled run's: another [solid], files of two steps, a checkpoint without the
    // coupler's mark, its fluid in a standalone run
    let b = dir.join("b");
    let mut sets = channel_sets();
    sets.push("scene.checkpoint={ at = [2, 4] }".into());
    let args = [
        "run",
        "runs/fsi-channel-2d.toml",
        "--out",
        b.to_str().unwrap(),
    ];
    ok(&program("coupler", &with_sets(&args, &sets)), "coupled");
    let coupled = |restart: &Path, extra: &[&str]| {
        let mut s = channel_sets();
        s.extend(extra.iter().map(|v| v.to_string()));
        let args = [
            "run",
            "runs/fsi-channel-2d.toml",
            "--out",
            cs,
            "--restart",
            restart.to_str().unwrap(),
        ];
        program("coupler", &with_sets(&args, &s))
    };
    refused(
        &coupled(&b, &["solid.material.g=300.0"]),
        2,
        "solid.material.g: 200.0 in the checkpoint, 300.0 in the scene",
    );
    let (two, four) = (
        b.join("checkpoints/step-000002"),
        b.join("checkpoints/step-000004"),
    );
    std::fs::copy(four.join("solid.ckpt"), two.join("solid.ckpt")).unwrap();
    refused(&coupled(&two, &[]), 2, "is after step 4");
    std::fs::remove_file(two.join("grid.ckpt")).unwrap();
    refused(&coupled(&two, &[]), 2, "no checkpoint of the grid beside");
    // the fluid alone: the channel's [scene] and [fluid]
    let mut table: toml::Table = toml::from_str(
        &String::from_utf8(read(
            &fsi_tests::workspace_root().join("runs/fsi-channel-2d.toml"),
        ))
        .unwrap(),
    )
    .unwrap();
    table.retain(|k, _| k == "scene" || k == "fluid");
    let alone = dir.join("fluid-alone.toml");
    std::fs::write(&alone, toml::to_string(&table).unwrap()).unwrap();
    let args = [
        "run",
        alone.to_str().unwrap(),
        "--out",
        cs,
        "--restart",
        four.to_str().unwrap(),
    ];
    refused(
        &program("fluid", &with_sets(&args, &channel_sets())),
        2,
        "the checkpoint is of the fluid of a coupled run",
    );
    std::fs::remove_file(four.join("coupler.ckpt")).unwrap();
    std::fs::remove_file(two.join("coupler.ckpt")).unwrap();
    refused(&coupled(&b, &[]), 2, "no checkpoint of the coupler there");
}
