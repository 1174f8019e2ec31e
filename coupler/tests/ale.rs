//! Two-way ALE coupling end to end (coupler + fluid + solid + grid, `coupling.scheme =
//! "implicit"`): every step converges to the scene's tolerance with the force balance
//! held; interface quasi-Newton needs at most half of Aitken's iterations on the
//! added-mass cases and converges where the plain fixed point diverges; a stiff wall
//! gives the rigid (one-way) wall force; the log carries every iteration — its JSON
//! diagnostics read by the official Python reader, the solid and the grid replayed
//! exactly; bad input gets one error naming it.
//!
//! Needs the `fluid`, `solid` and `mesher` binaries beside the coupler (`cargo nextest
//! run --workspace` builds them).

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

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

/// `coupler run SCENE --out OUT --set ...`; the summary (None: the run failed, its
/// stderr in the error).
fn run(scene: &str, out: &Path, sets: &[String]) -> Result<serde_json::Value, String> {
    let mut args = vec!["run", scene, "--out", out.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s.as_str()]);
    }
    let o = coupler(&args);
    if o.status.success() {
        Ok(json(&out.join("summary.json")))
    } else {
        Err(String::from_utf8_lossy(&o.stderr).to_string())
    }
}

/// The channel at a short time step (dt = 0.005, where the wall's inertia is small
/// against the fluid's added mass): `solid.density` and `coupling.acceleration` set.
fn channel(
    out: &Path,
    density: f64,
    acceleration: &str,
    extra: &[&str],
) -> Result<serde_json::Value, String> {
    let mut sets = vec![
        "scene.t_end=0.05".to_string(),
        "scene.steps=10".into(),
        "solid.material.g=200.0".into(),
        format!("solid.density={density}"),
        format!("coupling.acceleration={acceleration}"),
    ];
    sets.extend(extra.iter().map(|s| s.to_string()));
    run("runs/fsi-channel-2d.toml", out, &sets)
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Every step converged to the tolerance, the force balance held, the mesh valid.
fn assert_converged(s: &serde_json::Value, what: &str) {
    let i = &s["interface"];
    assert_eq!(i["scheme"], "implicit", "{what}");
    assert!(
        i["unconverged_steps"].as_array().unwrap().is_empty(),
        "{what}: {i}"
    );
    assert!(
        f(&i["max_final_residual"]) <= f(&i["tolerance"]),
        "{what}: {i}"
    );
    // the solid's residual carries the forces the fluid handed over, and the solid is in
    // equilibrium with them
    assert!(f(&i["force_mismatch"]) < 1e-12, "{what}: {i}");
    assert!(f(&i["interface_imbalance"]) < 1e-6, "{what}: {i}");
    assert!(f(&i["min_scaled_jacobian"]) > 0.3, "{what}: {i}");
    assert_eq!(s["coupling_iterations"], i["coupling_iterations"], "{what}");
}

#[test]
fn the_added_mass_cases_converge_and_iqn_ils_needs_at_most_half_of_aitkens_iterations() {
    let dir = fsi_tests::scratch("ale-added-mass");
    let iqn = r#"{ type = "iqn_ils" }"#;
    let aitken = r#"{ type = "aitken" }"#;
    let plain = r#"{ type = "constant", omega = 1.0 }"#;
    let mut table = Vec::new();
    for density in [10.0, 1.0, 0.1] {
        let a = channel(&dir.join(format!("aitken-{density}")), density, aitken, &[]).unwrap();
        let q = channel(&dir.join(format!("iqn-{density}")), density, iqn, &[]).unwrap();
        assert_converged(&a, "aitken");
        assert_converged(&q, "iqn_ils");
        let (ma, mq) = (
            f(&a["interface"]["iterations_mean"]),
            f(&q["interface"]["iterations_mean"]),
        );
        table.push((density, ma, mq));
        assert!(
            mq <= 0.5 * ma,
            "rho_s/rho_f = {density}: IQN-ILS {mq} iterations per step against Aitken's {ma}"
        );
    }
    for (d, a, q) in &table {
        println!("rho_s/rho_f = {d}: Aitken {a:.1}, IQN-ILS {q:.1} coupling iterations per step");
    }
    // the plain fixed point diverges where the wall is light
    // (or its iterates grow until the solid cannot take them, or invert the fluid mesh)
    let e = channel(&dir.join("plain"), 0.1, plain, &[]).unwrap_err();
    assert!(
        e.contains("did not converge in 100 iterations")
            || e.contains("coupler: solid: time step 1")
            || e.contains("coupler: fluid: step 1")
            || e.contains("coupler: grid: step 1"),
        "{e}"
    );
    // … and a scene may accept an unconverged step and count it
    let s = channel(
        &dir.join("continue"),
        10.0,
        plain,
        &[
            "coupling.max_iterations=3",
            "coupling.on_nonconvergence=\"continue\"",
        ],
    )
    .unwrap();
    let unconverged = s["interface"]["unconverged_steps"]
        .as_array()
        .unwrap()
        .len();
    assert!(unconverged > 0, "{}", s["interface"]);
    assert!(f(&s["interface"]["max_final_residual"]) > 1e-6);
    assert_eq!(s["interface"]["iterations_max"], 3);
    // a force tolerance besides the displacement's: more iterations, and converged
    let base = channel(&dir.join("base"), 1.0, iqn, &[]).unwrap();
    let forced = channel(
        &dir.join("forced"),
        1.0,
        iqn,
        &["coupling.force_tolerance=1e-9"],
    )
    .unwrap();
    assert_converged(&forced, "force tolerance");
    let (b, fo) = (
        f(&base["interface"]["iterations_mean"]),
        f(&forced["interface"]["iterations_mean"]),
    );
    println!("force_tolerance = 1e-9: {fo:.1} coupling iterations per step, {b:.1} without");
    assert!(fo > b, "{fo} against {b}");
}

/// The added-mass cases in 3D (runs/fsi-tube-ale.toml: the tube's first four steps of
/// its inflow pulse): IQN-ILS converges at the wall's density ratios 10 and 1 in at most
/// half of Aitken's iterations (the study, runs/results/added-mass: 0.42 at 10, 0.28 at 1
/// over ten steps).
#[test]
fn in_3d_iqn_ils_needs_at_most_half_of_aitkens_iterations() {
    let dir = fsi_tests::scratch("ale-added-mass-3d");
    for density in [10.0, 1.0] {
        let mut means = Vec::new();
        for acc in [r#"{ type = "aitken" }"#, r#"{ type = "iqn_ils" }"#] {
            let sets = [
                "scene.steps=4".to_string(),
                "scene.t_end=0.2".into(),
                format!("solid.density={density}"),
                format!("coupling.acceleration={acc}"),
            ];
            let out = dir.join(format!("{density}-{}", means.len()));
            let s = run("runs/fsi-tube-ale.toml", &out, &sets).unwrap_or_else(|e| panic!("{e}"));
            assert_converged(&s, acc);
            means.push(f(&s["interface"]["iterations_mean"]));
        }
        println!(
            "3D tube, rho_s/rho_f = {density}: Aitken {:.2}, IQN-ILS {:.2} coupling iterations per step",
            means[0], means[1]
        );
        assert!(means[1] <= 0.5 * means[0], "{density}: {means:?}");
    }
}

/// A stiff wall barely moves: the two-way run gives the wall force of the one-way run on
/// the rigid channel; a compliant wall changes it. (The wall must be very stiff: the
/// fluid's added mass turns even small wall accelerations into pressure — at G = 1e8,
/// 3e-6 of wall motion changed the force by 1.3 %. Beyond G ≈ 2e9 the solid's round-off
/// in G(FFᵀ − I) exceeds the imbalance allowed at the interface, 1e-6.)
#[test]
fn a_stiff_wall_gives_the_rigid_wall_force_and_a_compliant_one_does_not() {
    let dir = fsi_tests::scratch("ale-stiff");
    let text =
        std::fs::read_to_string(fsi_tests::workspace_root().join("runs/fsi-channel-2d.toml"))
            .unwrap();
    // the same scene one-way: no [grid], the fluid mesh fixed
    let grid = text.find("[grid]").unwrap();
    let fluid = text.find("[fluid]").unwrap();
    let coupling = text.find("[coupling]").unwrap();
    let one_way = format!(
        "{}[coupling]\nscheme = \"one_way\"\nfluid_interface = \"ymax\"\nsolid_interface = \"ymin\"\n\n{}",
        &text[..coupling],
        &text[fluid..]
    );
    assert!(grid > coupling && grid < fluid);
    let rigid_scene = dir.join("rigid.toml");
    std::fs::write(&rigid_scene, one_way).unwrap();
    let rigid = run(rigid_scene.to_str().unwrap(), &dir.join("rigid"), &[]).unwrap();
    let peak = |s: &serde_json::Value| -> Vec<f64> {
        s["interface"]["peak_wall_force"]
            .as_array()
            .unwrap()
            .iter()
            .map(f)
            .collect()
    };
    let rel = |a: &[f64], b: &[f64]| {
        let d: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
        d / b.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    let r = peak(&rigid);
    let stiff = run(
        "runs/fsi-channel-2d.toml",
        &dir.join("stiff"),
        &["solid.material.g=1e9".into()],
    )
    .unwrap();
    assert_converged(&stiff, "stiff");
    let soft = run("runs/fsi-channel-2d.toml", &dir.join("soft"), &[]).unwrap();
    assert_converged(&soft, "soft");
    let (ds, dc) = (rel(&peak(&stiff), &r), rel(&peak(&soft), &r));
    let moved = |s: &serde_json::Value| f(&s["processes"]["solid"]["summary"]["max_displacement"]);
    println!(
        "wall force: rigid {r:?}; stiff wall (max displacement {:.2e}) differs by {ds:.2e}, compliant ({:.2e}) by {dc:.2e}",
        moved(&stiff),
        moved(&soft)
    );
    assert!(r[1] > 0.1, "the pressure pushes the wall up: {r:?}");
    assert!(ds < 1e-4, "{ds}");
    assert!(dc > 1e-2, "{dc}");
}

/// The log of a two-way run: Rollback and the iterations in it, the JSON diagnostics for
/// the official reader, the solid and the grid replayed exactly, inspect's iterations.
#[test]
fn a_two_way_log_carries_every_iteration_and_replays() {
    let dir = fsi_tests::scratch("ale-log");
    let out = dir.join("run");
    let s = run("runs/fsi-channel-2d.toml", &out, &["scene.steps=4".into()]).unwrap();
    assert_converged(&s, "channel");
    let iterations: Vec<u64> = s["interface"]["iterations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let log = out.join("exchange.mcap");
    let check = r#"
import sys, json
from mcap.reader import make_reader
steps = {}
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    for schema, channel, message in r.iter_messages(topics=["/coupler/diagnostics"]):
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        json.loads(schema.data)
        d = json.loads(message.data)
        steps.setdefault(d["step"], []).append(d)
for s in sorted(steps):
    its = steps[s]
    assert [d["iteration"] for d in its] == list(range(len(its)))
    assert its[-1]["converged"] and not any(d["converged"] for d in its[:-1])
    assert set(its[0]["solve_s"]) == {"fluid", "solid", "grid"}
print(" ".join(str(len(steps[s])) for s in sorted(steps)))
"#;
    let r = Command::new(fsi_tests::python())
        .args(["-c", check, log.to_str().unwrap()])
        .output()
        .expect("python with mcap");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let per_step = String::from_utf8_lossy(&r.stdout).trim().to_string();
    let expect: Vec<String> = iterations.iter().map(|i| i.to_string()).collect();
    assert_eq!(per_step, expect.join(" "));
    for process in ["solid", "grid"] {
        let o = coupler(&[
            "replay",
            log.to_str().unwrap(),
            "--process",
            process,
            "--out",
            dir.join(format!("replay-{process}")).to_str().unwrap(),
        ]);
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            o.status.success() && text.contains("equal within 0e0"),
            "{process}: {text}"
        );
    }
    let o = coupler(&["inspect", log.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("/solid/down/rollback"), "{text}");
    assert!(
        text.contains(&format!("over 4 steps: {}", expect.join(" "))),
        "{text}"
    );
    let total: u64 = iterations.iter().sum();
    let rollbacks = total - iterations.len() as u64;
    assert!(
        text.lines().any(|l| l.starts_with("/grid/down/rollback")
            && l.split_whitespace().nth(1) == Some(&rollbacks.to_string())),
        "{rollbacks} rollbacks: {text}"
    );
}

/// Bad input: each gets one error that names it; an inverted mesh names the cell.
#[test]
fn bad_coupled_scenes_are_refused_by_name() {
    let dir = fsi_tests::scratch("ale-bad");
    for (set, expect) in [
        ("coupling.tolerance=0", "coupling.tolerance = 0: must be positive"),
        ("coupling.absolute_tolerance=-1.0", "coupling.absolute_tolerance = -1.0: must be positive"),
        ("coupling.acceleration={ type = \"broyden\" }", "unknown variant `broyden`"),
        ("coupling.acceleration={ type = \"constant\", omega = 1.5 }", "allowed 0 < omega <= 1"),
        ("coupling.acceleration={ type = \"aitken\", omega = 0.5 }", "unknown field `omega`"),
        ("coupling.max_iterations=0", "coupling.max_iterations = 0"),
        ("coupling.on_nonconvergence=\"ignore\"", "allowed \"stop\""),
        ("coupling.wall_velocity=\"fluid\"", "allowed \"mesh\""),
        ("coupling.scheme=\"one_way\"", "only the \"implicit\" and \"fictitious_domain\" schemes iterate"),
        ("coupling.scheme=\"monolithic\"", "allowed \"one_way\""),
        ("coupling.overlap=false", "coupling.overlap: for the \"one_way\" scheme"),
        ("solid.mesh.cells=[10, 2]", "does not conform"),
        (
            "grid.mesh={ generator = \"channel\", shape = \"quad\", cells = [20, 5], size = [5.0, 1.0, 1.0] }",
            "the grid's mesh is not the fluid's",
        ),
        // the same node count, other coordinates: the checksum tells
        (
            "grid.mesh={ generator = \"channel\", shape = \"quad\", cells = [20, 4], size = [5.0, 1.1, 1.0] }",
            "the grid's mesh is not the fluid's",
        ),
        ("coupling.tolerance=-1e-6", "coupling.tolerance = -0.000001: must be positive"),
        ("coupling.force_tolerance=0.0", "coupling.force_tolerance = 0.0: must be positive"),
        ("grid.stiffening=-1.0", "grid.stiffening"),
        ("grid.sliding=[\"nowhere\"]", "nowhere"),
    ] {
        let e = run("runs/fsi-channel-2d.toml", &dir.join("bad"), &[set.to_string()]).unwrap_err();
        let last = e.lines().last().unwrap_or("");
        assert!(last.contains(expect), "{set}: {e}");
    }
    // the wall pushed beyond the channel's height: the grid names the inverted cell
    let e = run(
        "runs/fsi-channel-2d.toml",
        &dir.join("inverted"),
        &[
            "fluid.boundary[2].value={ pressure = 10.0 }".into(),
            "fluid.boundary[3].value={ pressure = 10.0 }".into(),
        ],
    )
    .unwrap_err();
    assert!(
        e.contains("grid: step") && e.contains("inverted by the interface motion"),
        "{e}"
    );
    assert!(dir.join("inverted/exchange.mcap").exists());
}

/// SIGKILL the grid mid-run: the coupler names it and the signal, leaves no child and the
/// log readable.
#[test]
fn a_killed_grid_stops_the_run_cleanly() {
    let dir = fsi_tests::scratch("ale-kill");
    let out = dir.join("run");
    let child = Command::new(env!("CARGO_BIN_EXE_coupler"))
        .args([
            "run",
            "runs/fsi-channel-2d.toml",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "scene.steps=2000",
            "--set",
            "scene.t_end=10.0",
        ])
        .current_dir(fsi_tests::workspace_root())
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let grid = loop {
        let steps =
            std::fs::read_to_string(out.join("grid/history.csv")).map_or(0, |s| s.lines().count());
        let grid = fsi_tests::children_of(child.id()).into_iter().find(|&p| {
            std::fs::read_to_string(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| c.contains("mesher"))
        });
        if let (Some(g), true) = (grid, steps > 3) {
            break g;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the grid never stepped"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    Command::new("kill")
        .args(["-9", &grid.to_string()])
        .status()
        .unwrap();
    let coupler_pid = child.id();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("coupler: grid") && err.contains("signal: 9"),
        "{err}"
    );
    assert!(fsi_tests::children_of(coupler_pid).is_empty());
    let o = coupler(&["inspect", out.join("exchange.mcap").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("/grid/up/geometry"),
        "{text}"
    );
}

/// The grid process misbehaving (the fake peer as `--command grid=...`, claiming the
/// two-way grid's capabilities): one that exits after the handshake, one that never
/// answers its Setup, one that speaks another protocol version — each stops the two-way
/// run naming the grid, exit code 1, no child left, the log readable.
#[test]
fn a_crashing_hanging_or_foreign_grid_stops_the_run_naming_it() {
    let dir = fsi_tests::scratch("ale-grid-faults");
    let fake = env!("CARGO_BIN_EXE_fsi-fake-peer");
    for (k, (mode, expect)) in [
        ("crash", "exit status: 3"),
        ("hang", "no reply within the timeout"),
        ("wrong-version", "protocol version 99"),
    ]
    .into_iter()
    .enumerate()
    {
        let command = format!("grid={fake} {mode} setup,step,rollback,displacement,geometry");
        let err = failed_channel_run(
            &dir.join(format!("case{k}")),
            &["--command", &command, "--set", "coupling.timeout_s=1.0"],
        );
        assert!(
            err.contains("coupler: grid") && err.contains(expect),
            "{mode}: {err}"
        );
    }
}

/// `coupler run runs/fsi-channel-2d.toml --out OUT EXTRA…` that must fail: exit code 1,
/// no child left, the log readable; its stderr.
fn failed_channel_run(out: &Path, extra: &[&str]) -> String {
    let child = Command::new(env!("CARGO_BIN_EXE_coupler"))
        .args([
            "run",
            "runs/fsi-channel-2d.toml",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .current_dir(fsi_tests::workspace_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    println!("{extra:?}: {}", err.trim().lines().last().unwrap_or(""));
    assert_eq!(o.status.code(), Some(1), "{extra:?}: {err}");
    assert!(
        fsi_tests::children_of(pid).is_empty(),
        "{extra:?}: a child is left"
    );
    let o = coupler(&["inspect", out.join("exchange.mcap").to_str().unwrap()]);
    assert!(o.status.success(), "{extra:?}: the log stays readable");
    err
}

/// The solid inverted in a two-way run: the plain fixed point (ω = 1) on a wall of
/// three times the fluid's density (runs/results/added-mass: it diverges there) drives
/// the solid's iterate through itself in the first step; the solid stops naming the step
/// and the non-finite residual of its inverted element, the coupler names the solid
/// (exit 1), no child is left and the log of what came before stays readable.
#[test]
fn an_inverted_solid_stops_the_two_way_run_naming_it() {
    let dir = fsi_tests::scratch("ale-solid-inverted");
    let err = failed_channel_run(
        &dir.join("run"),
        &[
            "--set",
            "scene.t_end=0.05",
            "--set",
            "scene.steps=10",
            "--set",
            "solid.material.g=200.0",
            "--set",
            "solid.density=3.0",
            "--set",
            "coupling.acceleration={ type = \"constant\", omega = 1.0 }",
        ],
    );
    assert!(
        err.contains("coupler: solid: time step 1") && err.contains("non-finite residual"),
        "{err}"
    );
}

/// A wall so soft (G = 0.05 against the scene's 50) that it moves beyond what the fluid
/// mesh can follow: the grid refuses the inverted cell at step 8, naming the cell, its
/// scaled Jacobian and the remedies; the coupler stops the run naming the grid (exit 1),
/// leaves no child and a readable log of the steps before.
#[test]
fn an_inverted_grid_stops_the_two_way_run_naming_the_cell() {
    let dir = fsi_tests::scratch("ale-grid-inverted");
    let err = failed_channel_run(&dir.join("run"), &["--set", "solid.material.g=0.05"]);
    assert!(
        err.contains("coupler: grid: step 8") && err.contains("inverted by the interface motion"),
        "{err}"
    );
}

/// Each of the three real processes hanging, dying or sending a NaN in the middle of a
/// two-way run (a wrapper stops it with SIGSTOP, or kills it with SIGKILL, two seconds
/// after it started, while the run has hundreds of steps to go; or sets the fault
/// injection `FSI_FAULT_NAN_AT_STEP` for step 5): the coupler names the process — the
/// step it waited for, the signal, the number that is not finite — exits with 1, leaves no child (a stopped process is
/// killed), no shared memory of the run and a readable log of the steps before.
#[test]
fn a_process_that_hangs_or_dies_mid_run_stops_the_two_way_run_naming_it() {
    let dir = fsi_tests::scratch("ale-mid-run-faults");
    let bin = Path::new(env!("CARGO_BIN_EXE_coupler")).parent().unwrap();
    for (name, program) in [("grid", "mesher"), ("fluid", "fluid"), ("solid", "solid")] {
        for fault in ["hangs", "dies", "sends NaN"] {
            let wrapper = dir.join(format!("{name}-{}.sh", fault.replace(' ', "-")));
            let exe = bin.join(program);
            let script = match fault {
                "hangs" => format!("(sleep 2; kill -STOP $$) &\nexec {} \"$@\"", exe.display()),
                "dies" => format!("(sleep 2; kill -KILL $$) &\nexec {} \"$@\"", exe.display()),
                // the fault injection of wire::serve: a NaN in its StepDone of step 5
                _ => format!(
                    "{}=5 exec {} \"$@\"",
                    wire::serve::FAULT_NAN_AT_STEP,
                    exe.display()
                ),
            };
            std::fs::write(&wrapper, format!("#!/bin/sh\n{script}\n")).unwrap();
            std::fs::set_permissions(
                &wrapper,
                std::os::unix::fs::PermissionsExt::from_mode(0o755),
            )
            .unwrap();
            let out = dir.join(format!("{name}-{fault}"));
            // exit 1, no child left, the log readable
            let err = failed_channel_run(
                &out,
                &[
                    "--command",
                    &format!("{name}={}", wrapper.display()),
                    "--set",
                    "coupling.timeout_s=2.0",
                    "--set",
                    "scene.steps=2000",
                    "--set",
                    "scene.t_end=100.0",
                ],
            );
            let last = err
                .trim()
                .lines()
                .find(|l| l.starts_with("coupler:"))
                .unwrap_or("");
            println!("{name} {fault} mid-run: {last}");
            assert!(
                last.contains(&format!("coupler: {name}")),
                "{name} {fault}: {err}"
            );
            match fault {
                "hangs" => assert!(
                    last.contains("no reply within the timeout") && last.contains("of step "),
                    "{name} {fault}: {err}"
                ),
                "dies" => assert!(last.contains("signal: 9"), "{name} {fault}: {err}"),
                _ => assert!(last.contains("non-finite"), "{name} {fault}: {err}"),
            }
            // mid-run: steps were done before
            let steps = std::fs::read_to_string(out.join("grid/history.csv"))
                .map_or(0, |h| h.lines().count().saturating_sub(1));
            assert!(steps >= 2, "{name} {fault}: {steps} steps before");
            let run_id = err
                .split("[coupler] run ")
                .nth(1)
                .and_then(|r| r.split(':').next())
                .and_then(|h| u64::from_str_radix(h, 16).ok())
                .expect("the run id on stderr");
            // the coupler removed its killed process's ports; a test running beside
            // this one may hold the same dead node in its own cleanup at this moment
            let start = Instant::now();
            let left = loop {
                let left = wire::services_of_run(run_id);
                if left.is_empty() || start.elapsed() > Duration::from_secs(10) {
                    break left;
                }
                std::thread::sleep(Duration::from_millis(100));
            };
            assert!(
                left.is_empty(),
                "{name} {fault}: shared memory left: {left:?}"
            );
        }
    }
}

/// The radial displacement `r(p) − R` of the tube of `runs/fsi-tube-steady.toml` (inner
/// radius 1, thickness 0.2, neo-Hookean `g`, plane strain) under internal pressure `p`.
fn tube_radius(g: f64, p: f64) -> f64 {
    use solid::reference::{Tube, WallLayer};
    let tube = Tube {
        inner_radius: 1.0,
        layers: vec![WallLayer {
            name: "wall".into(),
            thickness: 0.2,
            material: solid::material::Material::NeoHookean { g },
            fibre_angle_deg: None,
        }],
        opening_angle_deg: 0.0,
        axial_stretch: 1.0,
    };
    tube.inner_radius(p).unwrap()
}

/// Steady flow through a compliant straight tube: the wall's radial displacement along
/// the axis follows the lubrication ODE `dp/dz = −8μQ/(π r(p)⁴)`, `p(L) = 0`, with `r(p)`
/// the exact inflation law — and not the displacement the rigid tube's linear pressure
/// would give.
#[test]
fn a_compliant_tube_in_steady_flow_follows_the_lubrication_ode() {
    let dir = fsi_tests::scratch("ale-tube-steady");
    let out = dir.join("run");
    let s = run("runs/fsi-tube-steady.toml", &out, &[]).unwrap();
    assert_converged(&s, "tube");
    let (g, mu, length) = (1000.0, 1.0, 16.0);
    // the interface: the solid's exchange nodes and their converged displacement
    let (log, _) = coupler::record::read(&out.join("exchange.mcap")).unwrap();
    let up = |kind: wire::Kind| {
        log.iter()
            .rev()
            .find(|r| r.process == "solid" && r.message.kind() == Some(kind))
            .map(|r| r.message.numbers.clone())
            .unwrap()
    };
    let (x, u) = (up(wire::Kind::Ready), up(wire::Kind::Displacement));
    // the radial displacement, averaged over each ring of nodes
    let mut rings: std::collections::BTreeMap<i64, (f64, f64, usize)> = Default::default();
    for (c, d) in x.chunks(3).zip(u.chunks(3)) {
        let r = c[0].hypot(c[1]);
        let e = rings
            .entry((c[2] * 1e6).round() as i64)
            .or_insert((c[2], 0.0, 0));
        e.1 += (c[0] * d[0] + c[1] * d[1]) / r;
        e.2 += 1;
    }
    let rings: Vec<(f64, f64)> = rings.values().map(|&(z, s, n)| (z, s / n as f64)).collect();
    // the inflow through the widened inlet: ∫ (1 − r²) over the disc of radius r_in
    let r_in = 1.0 + rings[0].1;
    let q = std::f64::consts::PI * (r_in * r_in - r_in.powi(4) / 2.0);
    // the ODE from the outlet up, RK4
    let n = 800;
    let h = -length / n as f64;
    let slope = |p: f64| -8.0 * mu * q / (std::f64::consts::PI * tube_radius(g, p).powi(4));
    let mut ode = vec![(length, 0.0)];
    let (mut z, mut p) = (length, 0.0);
    for _ in 0..n {
        let k1 = slope(p);
        let k2 = slope(p + 0.5 * h * k1);
        let k3 = slope(p + 0.5 * h * k2);
        let k4 = slope(p + h * k3);
        p += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        z += h;
        ode.push((z, p));
    }
    let p_at = |z: f64| {
        let k = ((length - z) / -h).round() as usize;
        ode[k.min(n)].1
    };
    let scale = tube_radius(g, p_at(0.0)) - 1.0;
    let (mut worst, mut rigid_worst) = (0.0f64, 0.0f64);
    for &(z, ur) in rings
        .iter()
        .filter(|(z, _)| *z >= 1.0 && *z <= length - 1.0)
    {
        let ode_ur = tube_radius(g, p_at(z)) - 1.0;
        // the rigid tube's pressure 8μQ(L − z)/(π R⁴)
        let rigid_ur = tube_radius(g, 8.0 * mu * q * (length - z) / std::f64::consts::PI) - 1.0;
        worst = worst.max((ur - ode_ur).abs() / scale);
        rigid_worst = rigid_worst.max((ur - rigid_ur).abs() / scale);
    }
    println!(
        "compliant tube, steady: inlet widened by {:.4} (ODE {scale:.4}, inlet pressure {:.3}); largest deviation of the wall displacement from the ODE's {worst:.3e}, from the rigid pressure's {rigid_worst:.3e} (of the inlet's)",
        rings[0].1,
        p_at(0.0)
    );
    assert!(worst < 0.05, "{worst}");
    assert!(rigid_worst > 0.15, "{rigid_worst}");
}

/// A CSV of the fluid's history: its columns by name.
fn csv_columns(path: &Path) -> std::collections::HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut cols: std::collections::HashMap<String, Vec<f64>> =
        head.iter().map(|h| (h.to_string(), Vec::new())).collect();
    for l in lines {
        for (h, v) in head.iter().zip(l.split(',')) {
            cols.get_mut(*h).unwrap().push(v.parse().unwrap());
        }
    }
    cols
}

/// The time at which `p` first rises through `level` (linear between samples).
fn rise_time(t: &[f64], p: &[f64], level: f64) -> f64 {
    let k = (1..p.len())
        .find(|&k| p[k] >= level && p[k - 1] < level)
        .unwrap_or_else(|| panic!("never reaches {level}"));
    t[k - 1] + (level - p[k - 1]) / (p[k] - p[k - 1]) * (t[k] - t[k - 1])
}

/// Least-squares slope of y against x.
fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    sxy / sxx
}

/// A pressure pulse along the elastic tube (runs/fsi-tube-pulse.toml, shortened to
/// L = 10 on 10 cells along, Δt = 0.05): the wave front (where it passes half the inlet's
/// peak) travels at the thick-wall Moens–Korteweg speed c0² = G (b² − a²)/(ρ b²), the
/// pulse doubles at the closed end, and on the moving mesh the volume the tube gains
/// (BDF2's rate) is the fluid that flows in, to round-off (the conservative ALE
/// continuity, the discrete geometric conservation law in 3D).
#[test]
fn a_pressure_pulse_travels_at_the_moens_korteweg_speed_and_doubles_at_the_closed_end() {
    let dir = fsi_tests::scratch("ale-tube-pulse");
    let out = dir.join("run");
    let sets = [
        "scene.t_end=2.75",
        "scene.steps=55",
        "fluid.mesh.length=10.0",
        "fluid.mesh.cells=[2, 2, 10]",
        "solid.mesh.length=10.0",
        "solid.mesh.cells=[2, 4, 10]",
        "fluid.history.probes=[[0.0, 0.0, 0.0], [0.0, 0.0, 2.5], [0.0, 0.0, 5.0], [0.0, 0.0, 7.5], [0.0, 0.0, 10.0]]",
    ]
    .map(String::from);
    let s = run("runs/fsi-tube-pulse.toml", &out, &sets).unwrap();
    assert_converged(&s, "pulse");
    let pr = csv_columns(&out.join("fluid/probes.csv"));
    let t = &pr["t"];
    let (g, a, b) = (100.0f64, 1.0f64, 1.2f64);
    let c0 = (g * (b * b - a * a) / (b * b)).sqrt();
    let p = |i: usize| &pr[&format!("{i}.p")];
    let peak = |i: usize| p(i).iter().cloned().fold(f64::MIN, f64::max);
    let zs = [2.5, 5.0, 7.5];
    let fronts: Vec<f64> = (1..4).map(|i| rise_time(t, p(i), 0.5 * peak(0))).collect();
    let c_front = slope(&fronts, &zs);
    // the incident peak: its mean over the inner probes (it wavers by some percent
    // along the coarse tube)
    let incident = (1..4).map(peak).sum::<f64>() / 3.0;
    let doubling = peak(4) / incident;
    println!(
        "pressure pulse: front arrivals {fronts:.4?} at z = {zs:?}: c = {c_front:.4} (Moens–Korteweg, thick wall: {c0:.4}, {:+.2} %); incident peak {incident:.4e}, {:.4e} at the closed end ({doubling:.3} times); coupling iterations mean {}",
        100.0 * (c_front / c0 - 1.0),
        peak(4),
        s["interface"]["iterations_mean"]
    );
    assert!((c_front / c0 - 1.0).abs() < 0.05, "{c_front} against {c0}");
    assert!(doubling > 1.7 && doubling < 2.4, "{doubling}");
    // the volume balance on the moving mesh
    let bd = csv_columns(&out.join("fluid/boundaries.csv"));
    let (inflow, wall, end) = (&bd["inlet.flow"], &bd["wall.flow"], &bd["outlet.flow"]);
    let scale = inflow.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (v, dt) = (&bd["volume"], bd["t"][1] - bd["t"][0]);
    // rows from step 1: BDF2's rate from step 3 on
    let rate = |k: usize| (3.0 * v[k] - 4.0 * v[k - 1] + v[k - 2]) / (2.0 * dt);
    let missed = (2..v.len())
        .map(|k| (rate(k) + inflow[k] + end[k]).abs())
        .fold(0.0, f64::max)
        / scale;
    // the flow through the whole boundary of the end configuration: not round-off here
    let closure = (2..v.len())
        .map(|k| (inflow[k] + wall[k] + end[k]).abs())
        .fold(0.0, f64::max)
        / scale;
    println!(
        "pressure pulse: |dV/dt + inflow + end flow| <= {missed:.2e}, |inflow + wall + end flow| <= {closure:.2e} (of the largest inflow {scale:.4e})"
    );
    assert!(missed < 1e-9, "{missed:e}");
}

/// Mass on the coupled moving mesh in 2D (runs/fsi-channel-2d.toml, the pressure step
/// inflating the wall). With the conservative ALE continuity (the default) and the
/// mesh's velocity on the wall (the default), the area the domain gains in a step is the
/// fluid that flows in through the inlet and outlet, to round-off: the discrete
/// geometric conservation law. With the continuity on the end configuration
/// (`fluid.ale_continuity = "current"`, eq. 9 as written) the flow through the whole
/// boundary of Ωⁿ⁺¹ vanishes to round-off instead, and the area follows the wall's flow
/// with backward Euler's defect (first order in Δt relative to the flow: it falls by
/// about 1.7 as Δt halves). With the solid's generalized-α velocity on the wall
/// (`wall_velocity = "solid"`, eq. 47 literally) the fluid crosses the moving mesh at
/// the wall: the balance misses by the difference of the two velocities, several percent.
#[test]
fn the_moving_mesh_keeps_the_mass_and_its_volume_follows_the_wall_flow() {
    let dir = fsi_tests::scratch("ale-mass");
    let mut balance = std::collections::BTreeMap::new();
    for (wall_velocity, continuity) in [
        ("mesh", "conservative"),
        ("mesh", "current"),
        ("solid", "conservative"),
    ] {
        for steps in [8, 16] {
            let out = dir.join(format!("run-{wall_velocity}-{continuity}-{steps}"));
            let sets = [
                "scene.t_end=0.4".to_string(),
                format!("scene.steps={steps}"),
                format!("coupling.wall_velocity=\"{wall_velocity}\""),
                format!("fluid.ale_continuity=\"{continuity}\""),
                "fluid.history.boundaries=[\"inlet\", \"outlet\", \"ymin\", \"ymax\"]".into(),
            ];
            let s = run("runs/fsi-channel-2d.toml", &out, &sets).unwrap();
            assert_converged(&s, "channel");
            let bd = csv_columns(&out.join("fluid/boundaries.csv"));
            let flow = |r: &str| &bd[&format!("{r}.flow")];
            let (inflow, outflow, sym, wall) =
                (flow("inlet"), flow("outlet"), flow("ymin"), flow("ymax"));
            let scale = inflow.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            // the flow through the whole boundary of the end configuration
            let closure = (0..inflow.len())
                .map(|k| (inflow[k] + outflow[k] + sym[k] + wall[k]).abs())
                .fold(0.0, f64::max)
                / scale;
            // the area gained against the fluid that came in (backward Euler)
            let (v, dt) = (&bd["volume"], 0.4 / steps as f64);
            let missed = (1..v.len())
                .map(|k| ((v[k] - v[k - 1]) / dt + inflow[k] + outflow[k] + sym[k]).abs())
                .fold(0.0, f64::max)
                / scale;
            println!(
                "channel, wall velocity {wall_velocity}, continuity {continuity}, dt = {dt}: |dV/dt + inflow + outflow| <= {missed:.3e}, |inflow + outflow + wall flow| <= {closure:.3e} (of the largest inflow {scale:.4e})"
            );
            balance.insert((wall_velocity, continuity, steps), (missed, closure));
        }
    }
    for steps in [8, 16] {
        let (missed, _) = balance[&("mesh", "conservative", steps)];
        assert!(missed < 1e-9, "conservative: {balance:?}");
        let (missed_current, closure) = balance[&("mesh", "current", steps)];
        assert!(closure < 1e-9, "current: {balance:?}");
        assert!(missed_current > 1e-5, "current: {balance:?}");
        let (missed_solid, _) = balance[&("solid", "conservative", steps)];
        assert!(missed_solid > 10.0 * missed_current, "{balance:?}");
    }
    let ratio = balance[&("mesh", "current", 8)].0 / balance[&("mesh", "current", 16)].0;
    println!("channel, continuity on the end configuration: the volume defect falls by {ratio:.2} as dt halves");
    assert!(ratio > 1.4, "{balance:?}");
}

/// A closed box (runs/fsi-closed-box-2d.toml, and in 3D runs/fsi-closed-box-3d.toml):
/// fluid at rest in [0, 2] x [0, 1] (x [0, 1]) under a body force along -x, its lid an
/// elastic layer clamped on its edges, no inflow. With `solid.volume_constraint` the
/// cavity's volume stays at 2 through the coupled moving mesh to the coupling tolerance
/// (every step), the pressure is hydrostatic (`p(0.5) − p(1.5) = ρ g`) and its total on
/// the lid has zero mean to small-deflection order (`p_fluid(1) + p₀ ≈ 0`: a uniform
/// part would change the volume), and the lid bulges out near x = 0 and in near x = 2
/// by the same amount. Without the constraint (2D) the coupling still converges — and
/// the fluid loses volume through its fixed-pressure cell every step (the
/// incompressibility dilemma).
#[test]
fn a_closed_box_keeps_its_volume_only_with_the_cavity_constraint() {
    let dir = fsi_tests::scratch("ale-closed-box");
    for d in [2, 3] {
        let scene = format!("runs/fsi-closed-box-{d}d.toml");
        let out = dir.join(format!("held-{d}d"));
        let s = run(&scene, &out, &[]).unwrap_or_else(|e| panic!("{e}"));
        assert_converged(&s, "closed box");
        let b = csv_columns(&out.join("fluid/boundaries.csv"));
        let worst = b["volume"]
            .iter()
            .map(|v| (v - 2.0).abs())
            .fold(0.0, f64::max);
        let p = csv_columns(&out.join("fluid/probes.csv"));
        let last = |k: &str| *p[k].last().unwrap();
        let solid = json(&out.join("solid/summary.json"));
        let p0 = f(&solid["cavity"]["pressure"]);
        let (up, down) = (last("0.y") - 1.0, 1.0 - last("2.y"));
        println!(
            "closed box {d}D: max |V - 2| = {worst:.2e}; p0 = {p0:.5}, p(0.5) = {:.5}, p(1) = {:.5}, p(1.5) = {:.5}; lid +{up:.3e} at x = 0.5, -{down:.3e} at x = 1.5; iterations {}",
            last("0.p"),
            last("1.p"),
            last("2.p"),
            s["interface"]["iterations"]
        );
        assert!(worst < 1e-9, "{d}D: the box's volume changed by {worst:e}");
        assert!(f(&solid["cavity"]["max_abs_volume_change"]) < 1e-10);
        assert!((last("0.p") - last("2.p") - 1.0).abs() < 1e-2);
        assert!(
            (last("1.p") + p0).abs() < 1e-2,
            "{d}D: mean pressure on the lid"
        );
        assert!(
            up > 1e-3 && (up - down).abs() < 0.05 * up,
            "{d}D: {up} {down}"
        );
    }
    // without the constraint
    let scene = "runs/fsi-closed-box-2d.toml";
    let text = std::fs::read_to_string(fsi_tests::workspace_root().join(scene)).unwrap();
    let free_scene = dir.join("free.toml");
    std::fs::write(
        &free_scene,
        text.replace("volume_constraint = { region = \"ymin\" }\n", ""),
    )
    .unwrap();
    let out = dir.join("free");
    let s = run(free_scene.to_str().unwrap(), &out, &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_converged(&s, "closed box without the constraint");
    let b = csv_columns(&out.join("fluid/boundaries.csv"));
    let lost = 2.0 - b["volume"].last().unwrap();
    println!("closed box without the constraint: volume lost {lost:.3e}");
    assert!(lost > 1e-4, "{lost}");
}

/// The half width `h(p)` of runs/fsi-channel-steady-2d.toml's channel under pressure `p`:
/// its wall layer (thickness 1, compressible neo-Hookean μ, λ, upper face held) in
/// uniaxial strain `s`, `(μ/s)(s² − 1) + λ ln(s)/s = −p` (bisection), `h = 1 + (1 − s)`.
fn channel_half_width(mu: f64, lambda: f64, p: f64) -> f64 {
    let f = |s: f64| mu / s * (s * s - 1.0) + lambda * s.ln() / s + p;
    let (mut lo, mut hi) = (1e-3, 10.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if f(m) > 0.0 {
            hi = m;
        } else {
            lo = m;
        }
    }
    1.0 + (1.0 - 0.5 * (lo + hi))
}

/// Steady flow through a compliant 2D channel (runs/fsi-channel-steady-2d.toml): the
/// wall's displacement along the channel follows the lubrication ODE
/// `dp/dx = −3μq/h(p)³`, `p(L) = 0`, with `h(p)` the wall layer's exact uniaxial-strain
/// law — and not the displacement the rigid channel's linear pressure would give.
#[test]
fn a_compliant_2d_channel_in_steady_flow_follows_the_lubrication_ode() {
    let dir = fsi_tests::scratch("ale-channel-steady");
    let out = dir.join("run");
    let s = run("runs/fsi-channel-steady-2d.toml", &out, &[]).unwrap();
    assert_converged(&s, "channel");
    let (mu_s, lambda_s, mu, length) = (40.0, 80.0, 1.0, 16.0);
    let (log, _) = coupler::record::read(&out.join("exchange.mcap")).unwrap();
    let up = |kind: wire::Kind| {
        log.iter()
            .rev()
            .find(|r| r.process == "solid" && r.message.kind() == Some(kind))
            .map(|r| r.message.numbers.clone())
            .unwrap()
    };
    let (x, u) = (up(wire::Kind::Ready), up(wire::Kind::Displacement));
    // the wall's normal displacement at each exchange node, by x
    let mut wall: Vec<(f64, f64)> = x
        .chunks(3)
        .zip(u.chunks(3))
        .map(|(c, d)| (c[0], d[1]))
        .collect();
    wall.sort_by(|a, b| a.0.total_cmp(&b.0));
    // the half flow through the widened inlet: ∫ (1 − y²) dy over [0, h_in]
    let h_in = 1.0 + wall[0].1;
    let q = h_in - h_in.powi(3) / 3.0;
    let h = |p: f64| channel_half_width(mu_s, lambda_s, p);
    let n = 800;
    let dx = -length / n as f64;
    let slope = |p: f64| -3.0 * mu * q / h(p).powi(3);
    let (mut p, mut ode) = (0.0, vec![0.0]);
    for _ in 0..n {
        let k1 = slope(p);
        let k2 = slope(p + 0.5 * dx * k1);
        let k3 = slope(p + 0.5 * dx * k2);
        let k4 = slope(p + dx * k3);
        p += dx / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        ode.push(p);
    }
    let p_at = |z: f64| ode[(((length - z) / -dx).round() as usize).min(n)];
    let scale = h(p_at(0.0)) - 1.0;
    let (mut worst, mut rigid_worst) = (0.0f64, 0.0f64);
    // away from the entrance and the exit, whose flow and wall lubrication theory does
    // not describe (there the deviation grows to 4.8 % and −2.9 % at x = 1 and 15)
    for &(z, uy) in wall.iter().filter(|(z, _)| *z >= 2.0 && *z <= length - 2.0) {
        worst = worst.max((uy - (h(p_at(z)) - 1.0)).abs() / scale);
        // the rigid channel's pressure 3μq(L − x)
        let rigid = h(3.0 * mu * q * (length - z)) - 1.0;
        rigid_worst = rigid_worst.max((uy - rigid).abs() / scale);
    }
    println!(
        "compliant 2D channel, steady: inlet widened by {:.4} (ODE {scale:.4}, inlet pressure {:.3}); largest deviation of the wall displacement from the ODE's {worst:.3e}, from the rigid pressure's {rigid_worst:.3e} (of the inlet's); coupling iterations {}",
        wall[0].1,
        p_at(0.0),
        s["interface"]["iterations"]
    );
    assert!(worst < 0.04, "{worst}");
    assert!(rigid_worst > 0.1, "{rigid_worst}");
}

/// The times at which the half-sine pulse `a sin(πt/T)` (0 ≤ t ≤ T) entering at x = 0
/// passes `level` at each of `xs`, by linear inviscid theory of the channel of half width
/// `h` whose wall is a spring `K` with mass `m` per unit length: each frequency travels
/// with its wavenumber `k(ω)`, `ω² = k tanh(kh) (K − m ω²)/ρ` (potential flow across the
/// channel, the wall's equation of motion), by a discrete Fourier series over a long
/// window (no reflection: the end is far in time).
fn dispersive_fronts(
    (a, period, level): (f64, f64, f64),
    (h, rho, stiffness, mass): (f64, f64, f64, f64),
    xs: &[f64],
) -> Vec<f64> {
    use std::f64::consts::PI;
    let (n, dt) = (4000usize, 0.02);
    let t: Vec<f64> = (0..n).map(|j| j as f64 * dt).collect();
    let p0: Vec<f64> = t
        .iter()
        .map(|&s| {
            if s < period {
                a * (PI * s / period).sin()
            } else {
                0.0
            }
        })
        .collect();
    let c0 = (stiffness * h / rho).sqrt();
    // the propagating frequencies (below the wall's own, √(K/m)), their k and P(ω)
    let modes: Vec<(f64, f64, f64, f64)> = (1..n / 2)
        .map(|q| 2.0 * PI * q as f64 / (n as f64 * dt))
        .take_while(|&w| mass * w * w < 0.8 * stiffness)
        .map(|w| {
            let mut k = w / c0;
            for _ in 0..50 {
                let e = stiffness - mass * w * w;
                let f = k * (k * h).tanh() * e / rho - w * w;
                let df = ((k * h).tanh() + k * h / (k * h).cosh().powi(2)) * e / rho;
                k -= f / df;
            }
            let (re, im) = t.iter().zip(&p0).fold((0.0, 0.0), |(re, im), (&s, &p)| {
                (re + p * (w * s).cos(), im - p * (w * s).sin())
            });
            (w, k, re, im)
        })
        .collect();
    let mean = p0.iter().sum::<f64>() / n as f64;
    xs.iter()
        .map(|&x| {
            let p: Vec<f64> = t
                .iter()
                .map(|&s| {
                    mean + 2.0 / n as f64
                        * modes
                            .iter()
                            .map(|&(w, k, re, im)| {
                                let phase = w * s - k * x;
                                re * phase.cos() - im * phase.sin()
                            })
                            .sum::<f64>()
                })
                .collect();
            let j = (1..n)
                .find(|&j| p[j] >= level && p[j - 1] < level)
                .expect("the front arrives");
            t[j - 1] + (level - p[j - 1]) / (p[j] - p[j - 1]) * dt
        })
        .collect()
}

/// A pressure pulse along a compliant 2D channel (runs/fsi-channel-pulse-2d.toml: the
/// half channel [0, 30] x [0, 1], its wall a compressible layer of thickness 0.2 held on
/// its upper face, a half-sine pulse of duration 3, the end x = 30 closed): the front
/// (where the pressure passes half the inlet's peak) travels at the speed linear
/// inviscid theory gives it — slower than the long-wave c0² = h (λ + 2μ)/(ρ t) by the
/// channel's dispersion (`tanh(kh)/(kh)`) and the wall's mass, 2.8 % here
/// ([`dispersive_fronts`]) — the pulse keeps its height and doubles at the closed end,
/// and the moving mesh's volume gain (BDF2's rate) is the inflow to round-off.
#[test]
fn a_pressure_pulse_travels_along_a_compliant_2d_channel_as_linear_theory_says() {
    let dir = fsi_tests::scratch("ale-channel-pulse");
    let out = dir.join("run");
    let s = run("runs/fsi-channel-pulse-2d.toml", &out, &[]).unwrap();
    assert_converged(&s, "pulse 2D");
    let pr = csv_columns(&out.join("fluid/probes.csv"));
    let t = &pr["t"];
    let (mu, lambda, h, thickness) = (1.0f64, 2.0f64, 1.0f64, 0.2f64);
    let c0 = (h * (lambda + 2.0 * mu) / thickness).sqrt();
    let p = |i: usize| &pr[&format!("{i}.p")];
    let peak = |i: usize| p(i).iter().cloned().fold(f64::MIN, f64::max);
    let xs = [7.5, 15.0, 22.5];
    let fronts: Vec<f64> = (1..4).map(|i| rise_time(t, p(i), 0.5 * peak(0))).collect();
    let c_front = slope(&fronts, &xs);
    // linear theory: the wall's mass per unit length ρ_s t
    let theory = dispersive_fronts(
        (peak(0), 3.0, 0.5 * peak(0)),
        (h, 1.0, (lambda + 2.0 * mu) / thickness, 1.0 * thickness),
        &xs,
    );
    let c_theory = slope(&theory, &xs);
    let incident = (1..4).map(peak).sum::<f64>() / 3.0;
    let doubling = peak(4) / incident;
    let bd = csv_columns(&out.join("fluid/boundaries.csv"));
    let (inflow, end) = (&bd["inlet.flow"], &bd["outlet.flow"]);
    let scale = inflow.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (v, dt) = (&bd["volume"], bd["t"][1] - bd["t"][0]);
    let rate = |k: usize| (3.0 * v[k] - 4.0 * v[k - 1] + v[k - 2]) / (2.0 * dt);
    let missed = (2..v.len())
        .map(|k| (rate(k) + inflow[k] + end[k]).abs())
        .fold(0.0, f64::max)
        / scale;
    println!(
        "pressure pulse, 2D channel: front arrivals {fronts:.4?} at x = {xs:?}: c = {c_front:.4} (long-wave {c0:.4}, {:+.2} %; linear dispersive theory {theory:.4?}: {c_theory:.4}, {:+.2} %); peaks {:.4e} (inlet) {incident:.4e} (incident) {:.4e} (closed end, {doubling:.3} times); |dV/dt + inflow| <= {missed:.2e} of the largest inflow; coupling iterations mean {}, max {}",
        100.0 * (c_front / c0 - 1.0),
        100.0 * (c_theory / c0 - 1.0),
        peak(0),
        peak(4),
        s["interface"]["iterations_mean"],
        s["interface"]["iterations_max"]
    );
    assert!(
        (c_front / c_theory - 1.0).abs() < 0.025,
        "{c_front} against {c_theory}"
    );
    assert!(
        (c_theory / c0 - 1.0).abs() < 0.05,
        "{c_theory} against {c0}"
    );
    assert!((incident / peak(0) - 1.0).abs() < 0.05, "{incident}");
    assert!(doubling > 1.7 && doubling < 2.1, "{doubling}");
    assert!(missed < 1e-9, "{missed:e}");
}
