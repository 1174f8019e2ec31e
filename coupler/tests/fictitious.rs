//! The fictitious-domain scheme (`coupling.scheme = "fictitious_domain"`): the fluid and
//! the valve process coupled by the multiplier solve per Newton iteration, against a
//! monolithic Newton of fluid, valve and constraint assembled in this process; a closed
//! valve that holds a pressure difference without leaking; the refusals.

use fluid::immersed::ImmersedInterface;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use wire::Kind;

fn coupler(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_coupler"))
        .args(args)
        .current_dir(fsi_tests::workspace_root())
        .output()
        .unwrap()
}

fn run_scene(scene: &str, out: &Path, sets: &[&str]) -> serde_json::Value {
    let mut args = vec!["run", scene, "--out", out.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = coupler(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The multipliers the coupler sent the fluid, per (step, iteration).
fn multipliers(log: &Path) -> BTreeMap<(u64, u32), Vec<f64>> {
    let (msgs, finished) = coupler::record::read(log).unwrap();
    assert!(finished);
    msgs.into_iter()
        .filter(|r| {
            r.process == "fluid"
                && r.direction == coupler::record::Direction::Down
                && r.message.kind() == Some(Kind::Traction)
        })
        .map(|r| {
            (
                (r.message.header.step, r.message.header.iteration),
                r.message.numbers,
            )
        })
        .collect()
}

/// `coupler replay` of `process` from `log` reproduces its replies exactly, the
/// compliances among them.
fn replays_exactly(log: &Path, process: &str, out: &Path) {
    let o = coupler(&[
        "replay",
        log.to_str().unwrap(),
        "--process",
        process,
        "--out",
        out.to_str().unwrap(),
    ]);
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{report}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(report.contains("equal within 0e0"), "{report}");
    assert!(report.contains("compliance"), "{report}");
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

const HINGED: &str = "runs/fd-hinged-valve-2d.toml";
/// three steps on a coarse mesh: a dense monolithic system of 612 unknowns
const SMALL: [&str; 4] = [
    "scene.steps=3",
    "scene.t_end=0.15",
    "fluid.mesh.cells=[12, 4]",
    "valve.shape.segments=4",
];

/// The interface Newton across processes reproduces the monolithic Newton: the
/// multipliers of every iteration of every step, as the coupler sent them, against a
/// Newton on the whole system `[K_f −Ĉ_fᵀ 0; C_f 0 −B; 0 Bᵀ K_s]` of fluid, constraint
/// and hinge laws (dense, in this process, from the same fluid and valve libraries; one
/// block of multipliers and one angular velocity per valve) — the same iterates to
/// round-off, the same number of Newton updates, quadratic convergence. Returns the
/// largest relative difference of the multipliers, the Newton updates per step and the
/// fluid residuals of the first step.
fn against_monolithic(
    name: &str,
    scene: &str,
    sets: &[&str],
    valves: &[&str],
) -> (f64, Vec<u64>, Vec<f64>) {
    let dir = fsi_tests::scratch(name);
    let summary = run_scene(scene, &dir, sets);
    let coupled = multipliers(&dir.join("exchange.mcap"));
    let its: Vec<u64> = summary["interface"]["newton_iterations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let steps = its.len() as u64;
    // the coupler's iterations of each step: its updates and the last, the test
    let sent: Vec<u64> = (0..steps)
        .map(|s| coupled.keys().filter(|(step, _)| *step == s).count() as u64)
        .collect();
    // the log replays: the valves' and the fluid's replies, every multiplier
    // iteration's residuals, interface velocities and compliances, exactly
    for process in valves.iter().chain(&["fluid"]) {
        let log = dir.join("exchange.mcap");
        replays_exactly(&log, process, &dir.join(format!("replay-{process}")));
    }

    // the monolithic Newton on the same scene
    let path = fsi_tests::workspace_root().join(scene);
    let set: Vec<(String, String)> = sets
        .iter()
        .map(|s| wire::cli::parse_set(s).unwrap())
        .collect();
    let text = std::fs::read_to_string(&path).unwrap();
    let fs = fluid::scene::Scene::read(&path, &set).unwrap();
    let mut f = fluid::solver::FluidSolver::new(&fs).unwrap();
    let mut bodies: Vec<valve::Body> = valves
        .iter()
        .map(|v| {
            let vs = valve::Scene::parse_section(&text, scene, &set, v).unwrap();
            valve::Body::new(&vs.valve)
        })
        .collect();
    let dt = fs.scene.t_end / fs.scene.steps as f64;
    let locator = fem::locate::Locator::new(&f.mesh);
    let ranges: Vec<(usize, usize)> = bodies
        .iter()
        .scan(0, |first, b| {
            let r = (*first, b.len());
            *first += b.len();
            Some(r)
        })
        .collect();
    let m: usize = bodies.iter().map(valve::Body::len).sum();
    let nb = bodies.len();
    let n = f.u.len();
    let mut lambda = vec![0.0; m];
    let mut worst: f64 = 0.0;
    let mut step1 = Vec::new();
    for (step, &k_coupled) in sent.iter().enumerate() {
        f.begin_step((step + 1) as f64 * dt, dt).unwrap();
        let mut parts = Vec::new();
        let mut length = 0.0;
        for b in &mut bodies {
            b.begin_step(dt);
            let vertices: Vec<[f64; 3]> = b
                .step_vertices()
                .iter()
                .map(|x| [x[0], x[1], 0.0])
                .collect();
            length += vertices
                .windows(2)
                .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                .sum::<f64>();
            parts.push(
                ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &vertices, 3, false).unwrap(),
            );
        }
        let iface = ImmersedInterface::concat(parts);
        let mut omega: Vec<f64> = bodies.iter().map(|b| b.omega).collect();
        let mut reference = None;
        let mut stop = None;
        let mut k = 0u32;
        loop {
            let sent = &coupled[&(step as u64, k)];
            let diff: Vec<f64> = sent.iter().zip(&lambda).map(|(a, b)| a - b).collect();
            worst = worst.max(norm(&diff) / norm(sent).max(1e-300));
            f.set_load(iface.transpose(&lambda, n)).unwrap();
            let (kf, r) = f.linearization().unwrap();
            let kf = kf.clone();
            let (converged, weighted) =
                f.newton_converged(*reference.get_or_insert_with(|| f.newton_converged(0.0).1));
            let cv = iface.apply(&f.u);
            // per valve: its hinge law's residual, K_s and B; the constraint's residual
            let mut gap = vec![0.0; m];
            let mut laws = Vec::new();
            let mut hinges = true;
            let mut speed = f.max_speed();
            for (b, (body, &(first, len))) in bodies.iter().zip(&ranges).enumerate() {
                let block = &lambda[first..first + len];
                let (rs, ks, bv) = body.linearization(omega[b], block).unwrap();
                for j in 0..len {
                    gap[first + j] = cv[first + j] - bv[j] * omega[b];
                }
                let bl: f64 = bv.iter().zip(block).map(|(x, y)| x * y).sum();
                hinges &= rs.abs() <= 1e-10 * (ks * omega[b].abs() + bl.abs()).max(1e-300);
                speed = speed.max(omega[b].abs() * length);
                laws.push((rs, ks, bv));
            }
            if step == 0 {
                step1.push(weighted);
            }
            // where the monolithic Newton stops: every residual at the iterate converged
            if converged && hinges && norm(&gap) <= 1e-10 * speed * length {
                stop.get_or_insert(k);
            }
            if k as u64 + 1 == k_coupled {
                // the coupler stopped here: the fluid tested its converged residual
                // without an update, the valves updated at these multipliers
                assert!(
                    converged,
                    "step {}: stopped at an unconverged iterate",
                    step + 1
                );
                for (b, (rs, ks, _)) in laws.iter().enumerate() {
                    omega[b] -= rs / ks;
                }
                break;
            }
            // the unknowns [δv, δλ, δω per valve]
            let size = n + m + nb;
            let mut a = nalgebra::DMatrix::<f64>::zeros(size, size);
            let mut rhs = nalgebra::DVector::<f64>::zeros(size);
            for i in 0..n {
                for p in kf.pattern.row_ptr[i]..kf.pattern.row_ptr[i + 1] {
                    a[(i, kf.pattern.col_idx[p])] = kf.values[p];
                }
                rhs[i] = r[i];
            }
            let mut e = vec![0.0; m];
            for j in 0..m {
                e.fill(0.0);
                e[j] = 1.0;
                let column = f.constrained_load(&iface.transpose(&e, n)).unwrap();
                for i in 0..n {
                    a[(i, n + j)] = -column[i];
                }
            }
            let mut unit = vec![0.0; n];
            for i in 0..n {
                unit.fill(0.0);
                unit[i] = 1.0;
                for (j, c) in iface.apply(&unit).into_iter().enumerate() {
                    a[(n + j, i)] = c;
                }
            }
            for (b, ((rs, ks, bv), &(first, len))) in laws.iter().zip(&ranges).enumerate() {
                for j in 0..len {
                    a[(n + first + j, n + m + b)] = -bv[j];
                    a[(n + m + b, n + first + j)] = bv[j];
                }
                a[(n + m + b, n + m + b)] = *ks;
                rhs[n + m + b] = -rs;
            }
            for j in 0..m {
                rhs[n + j] = -gap[j];
            }
            let x = a
                .lu()
                .solve(&rhs)
                .expect("the monolithic system is regular");
            for (u, d) in f.u.iter_mut().zip(x.rows(0, n).iter()) {
                *u += d;
            }
            for (l, d) in lambda.iter_mut().zip(x.rows(n, m).iter()) {
                *l += d;
            }
            for b in 0..nb {
                omega[b] += x[n + m + b];
            }
            k += 1;
        }
        // the monolithic Newton stops at the first converged iterate, after as many
        // updates as the coupled one
        let monolithic = stop.expect("the monolithic Newton converged") as u64;
        assert_eq!(
            its[step],
            monolithic,
            "step {}: Newton updates, coupled and monolithic",
            step + 1
        );
        assert_eq!(k_coupled, monolithic + 1);
        for ((body, &(first, len)), w) in bodies.iter_mut().zip(&ranges).zip(&omega) {
            body.set_iterate(*w, &lambda[first..first + len]);
            body.commit().unwrap();
        }
        f.commit();
    }
    println!(
        "{name}: largest relative difference of the multipliers, coupled against monolithic: {worst:.2e}; Newton updates per step {its:?}; first step's fluid residuals {step1:?}"
    );
    assert!(worst < 1e-9, "multipliers differ by {worst:.2e}");
    (worst, its, step1)
}

/// Quadratic convergence: the observed order over the three residuals from the largest.
fn observed_order(r: &[f64]) -> f64 {
    let peak = (0..r.len()).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap();
    let e = &r[peak..peak + 3];
    assert!(e[2] > 1e-12 * e[0], "{r:?}");
    (e[2] / e[1]).ln() / (e[1] / e[0]).ln()
}

#[test]
fn the_multiplier_solve_across_processes_is_the_monolithic_newton() {
    let (_, its, r) = against_monolithic("fd-monolithic", HINGED, &SMALL, &["valve"]);
    assert_eq!(its.len(), 3);
    let order = observed_order(&r);
    println!("observed order of the monolithic Newton: {order:.2}");
    assert!(
        order > 1.8,
        "not quadratic: order {order:.2}, residuals {r:?}"
    );
}

/// Two valves, each its own process and multiplier block: still the monolithic Newton.
#[test]
fn two_valves_are_the_monolithic_newton_too() {
    let sets = [
        "scene.steps=3",
        "scene.t_end=0.15",
        "fluid.mesh.cells=[12, 4]",
        "valve.shape.segments=4",
        "valve_top.shape.segments=4",
    ];
    let (_, its, r) = against_monolithic("fd-two-valves", TWO, &sets, &["valve", "valve_top"]);
    assert_eq!(its.len(), 3);
    let order = observed_order(&r);
    println!("observed order, two valves: {order:.2}");
    assert!(
        order > 1.8,
        "not quadratic: order {order:.2}, residuals {r:?}"
    );
}

const TWO: &str = "runs/fd-two-valves-2d.toml";

/// The last row of a CSV as numbers by column name.
fn last_row(path: &Path) -> BTreeMap<String, f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let last = lines.last().unwrap();
    header
        .iter()
        .zip(last.split(','))
        .map(|(h, v)| (h.to_string(), v.parse().unwrap()))
        .collect()
}

const CLOSED: &str = "runs/fd-closed-valve-2d.toml";

/// A closed valve across the channel on the element faces (section 5.3): the
/// discontinuous pressure carries the jump, nothing flows through — the outlet's flow
/// (an independent measure: the fluid's boundary integral, not the constraint) is
/// round-off against the open channel's Poiseuille flow `Δp H³ / (12 μ L)` = 2.08, and
/// the fluid's force on the valve is the pressure difference times its length. A
/// slanted valve across the cells leaks: reported, not hidden.
#[test]
fn a_closed_valve_on_element_faces_holds_the_pressure_difference_without_leaking() {
    let open_flow = 1.0 / (12.0 * 0.01 * 4.0);
    let dir = fsi_tests::scratch("fd-closed-valve");
    let s = run_scene(CLOSED, &dir, &[]);
    let flow = last_row(&dir.join("fluid/boundaries.csv"))["outlet.flow"];
    let valve = last_row(&dir.join("valve/history.csv"));
    println!(
        "closed valve on the faces: outlet flow {flow:.2e} ({:.1e} of the open channel's), force on the valve {:.15} (1 exact), Newton iterations per step {}",
        flow.abs() / open_flow,
        valve["force_x"],
        s["interface"]["newton_iterations"]
    );
    assert!(flow.abs() < 1e-13 * open_flow, "{flow:e}");
    assert!((valve["force_x"] - 1.0).abs() < 1e-12, "{valve:?}");
    assert!(valve["force_y"].abs() < 1e-12, "{valve:?}");
    // the hinge moment of a uniform pressure difference on an upright leaflet of
    // length 1: −1/2 (clockwise)
    assert!((valve["moment"] + 0.5).abs() < 1e-12, "{valve:?}");

    // slanted at 80°, across the cells to the upper wall: it leaks
    let dir = fsi_tests::scratch("fd-slanted-valve");
    run_scene(
        CLOSED,
        &dir,
        &[
            "valve.shape.angle_deg=80.0",
            "valve.shape.length=1.0154266118857451",
        ],
    );
    let leak = last_row(&dir.join("fluid/boundaries.csv"))["outlet.flow"];
    println!(
        "slanted valve across the cells: outlet flow {leak:.3e} at t = 0.2 ({:.2} % of the open channel's)",
        100.0 * leak / open_flow
    );
    assert!(leak > 1e-4 * open_flow, "{leak:e}");
}

/// A hinged valve pushed onto its closing stop by the full pressure difference stays
/// there to the bit, step after step (the stop carries the moment), and holds the
/// pressure as the fixed valve does. The fluid's artificial viscosity behind it
/// (`while_closed = "valve"`, section 5.3) is on in the steps the valve begins held: the
/// 3 after the first (in which it lands), as the Geometry's text says ("valve closed").
#[test]
fn a_hinged_valve_on_its_closing_stop_is_held_closed_by_the_pressure() {
    let dir = fsi_tests::scratch("fd-held-valve");
    let scene = dir.join("held.toml");
    let text = std::fs::read_to_string(fsi_tests::workspace_root().join(CLOSED)).unwrap();
    let with = text.replace(
        "[valve]",
        "[[fluid.artificial_viscosity]]\neta = 0.5\nbox = [2.0, 4.0, 0.0, 1.0]\nwhile_closed = \"valve\"\n\n[valve]",
    );
    assert!(with.contains("while_closed"));
    std::fs::write(&scene, with).unwrap();
    let out = dir.join("out");
    run_scene(
        scene.to_str().unwrap(),
        &out,
        &[
            "valve.motion=\"hinged\"",
            "valve.inertia=0.001",
            "valve.stiffness=0.1",
            "valve.stops_deg=[0.0, 60.0]",
        ],
    );
    let fluid: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fluid/summary.json")).unwrap())
            .unwrap();
    assert_eq!(fluid["artificial_viscosity_steps"], 3, "{fluid}");
    let (msgs, _) = coupler::record::read(&out.join("exchange.mcap")).unwrap();
    let texts: Vec<(u64, String)> = msgs
        .into_iter()
        .filter(|r| r.process == "fluid" && r.message.kind() == Some(Kind::Geometry))
        .map(|r| (r.message.header.step, r.message.text))
        .collect();
    assert_eq!(
        texts,
        [
            (0, "valve"),
            (1, "valve closed"),
            (2, "valve closed"),
            (3, "valve closed")
        ]
        .map(|(k, t)| (k, t.to_string()))
    );
    let dir = out;
    let text = std::fs::read_to_string(dir.join("valve/history.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    for r in &rows {
        // angle 0 exactly, on the stop
        assert_eq!(r[2], 0.0, "{r:?}");
        assert_eq!(r[7], 1.0, "{r:?}");
    }
    let flow = last_row(&dir.join("fluid/boundaries.csv"))["outlet.flow"];
    assert!(flow.abs() < 1e-13, "{flow:e}");
}

/// Bad scenes and interfaces get one message naming what is wrong.
#[test]
fn bad_fictitious_domain_scenes_are_refused_by_name() {
    let dir = fsi_tests::scratch("fd-bad");
    let cases: [(&[&str], &str); 11] = [
        (
            &["valve.shape.hinge=[5.0, 0.0]"],
            "outside the fluid mesh",
        ),
        (
            &["valve.shape={ type = \"polyline\", points = [[2.0, 0.1], [2.0, 0.5], [2.0, 0.5]] }"],
            "segment 1 from [2.0, 0.5] to [2.0, 0.5] has zero length",
        ),
        (
            &["valve.motion=\"hinged\"", "valve.inertia=1.0", "valve.stops_deg=[30.0, -30.0]"],
            "valve.stops_deg = [30, -30]: the closing stop first",
        ),
        (&["coupling.acceleration={ type = \"aitken\" }"], "coupling.acceleration: a key of the \"implicit\" ALE scheme"),
        (&["coupling.gauss_points=0"], "coupling.gauss_points = 0: allowed an integer 1..=10"),
        (
            &["coupling.quadrature=\"exact\""],
            "coupling.quadrature = \"exact\": allowed \"segment\"",
        ),
        (
            &["coupling.solid_segments=\"faces\""],
            "coupling.solid_segments = \"faces\": allowed \"nodes\"",
        ),
        (&["scene.dim=3"], "scene.dim = 3"),
        (
            &["valve.shape.segments=64"],
            "singular",
        ),
        // more multipliers than the fluid gives a dense compliance for
        (
            &["valve.shape.segments=2001"],
            "4002 multiplier unknowns (2001 segments); the fluid gives a dense compliance for at most 4000",
        ),
        // the fictitious domain's fluid mesh is fixed
        (
            &["fluid.mesh_motion={ velocity = [0.2, 0.0, 0.0] }"],
            "fluid.mesh_motion translates the mesh of a fluid alone",
        ),
    ];
    for (sets, expected) in cases {
        let mut args = vec!["run", CLOSED, "--out", dir.to_str().unwrap()];
        for s in sets {
            args.extend(["--set", s]);
        }
        let o = coupler(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{sets:?} ran");
        assert!(err.contains(expected), "{sets:?}: {err}");
        let line = err.lines().last().unwrap();
        println!("{sets:?}: {line}");
    }
    // a third process, and the immersed interface's keys in the ALE scheme
    for (key, set) in [
        ("gauss_points", "coupling.gauss_points=3"),
        ("quadrature", "coupling.quadrature=\"cell\""),
        ("solid_segments", "coupling.solid_segments=\"edges\""),
    ] {
        let o = coupler(&[
            "run",
            "runs/fsi-channel-2d.toml",
            "--out",
            dir.to_str().unwrap(),
            "--set",
            set,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains(&format!(
                "coupling.{key}: only the \"fictitious_domain\" scheme"
            )),
            "{err}"
        );
    }
    // the solid as an immersed body needs its side coupled to the fluid named
    let three = dir.join("three.toml");
    let text = std::fs::read_to_string(fsi_tests::workspace_root().join(CLOSED)).unwrap();
    std::fs::write(&three, format!("{text}\n[solid]\ndensity = 1.0\n")).unwrap();
    let o = coupler(&[
        "run",
        three.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("coupling.solid_interface: an immersed [solid] needs the boundary region coupled to the fluid"), "{err}");
    // no fluid
    let alone = dir.join("alone.toml");
    let valve_only: String = text.split("\n[fluid]").next().unwrap().to_string()
        + &text[text.find("[valve]").unwrap()..];
    std::fs::write(&alone, format!("{valve_only}\n[valve_b]\nshape = {{ type = \"circle\", center = [1.0, 0.5], radius = 0.1, segments = 4 }}\n")).unwrap();
    let o = coupler(&[
        "run",
        alone.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("couples [fluid] and the immersed bodies"),
        "{err}"
    ); // an artificial viscosity waiting for a body the scene does not have
    let misnamed = dir.join("misnamed.toml");
    std::fs::write(
        &misnamed,
        text.replace(
            "[valve]",
            "[[fluid.artificial_viscosity]]\neta = 0.1\nbox = [2.0, 4.0, 0.0, 1.0]\nwhile_closed = \"valv\"\n\n[valve]",
        ),
    )
    .unwrap();
    let o = coupler(&[
        "run",
        misnamed.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains(
            "while_closed = \"valv\": no immersed body of that name (the bodies: [\"valve\"])"
        ),
        "{err}"
    );
}

/// Stiff and extreme cases run, or stop with one message: a leaflet 10⁸ times lighter and
/// 10⁸ times heavier than the default, a spring 10⁷ times stiffer, none, the flow at
/// Re 2400; a step that cannot converge in the iterations allowed is named.
#[test]
fn extreme_valves_run_or_stop_with_a_clear_message() {
    let base = [
        "scene.steps=4",
        "scene.t_end=0.2",
        "fluid.mesh.cells=[12, 4]",
        "valve.shape.segments=4",
    ];
    let angle = |dir: &Path| last_row(&dir.join("valve/history.csv"))["angle_deg"];
    let dir = fsi_tests::scratch("fd-extreme");
    let mut angles = Vec::new();
    for case in [
        "valve.inertia=0.01",
        "valve.inertia=1e-10",
        "valve.inertia=1e6",
        "valve.stiffness=2e6",
        "valve.stiffness=0.0",
        "fluid.viscosity={ eta0 = 4.1666666666666665e-4 }",
    ] {
        let out = dir.join(case.replace(['=', ' ', '{', '}'], "_"));
        let mut sets = base.to_vec();
        sets.push(case);
        let s = run_scene(HINGED, &out, &sets);
        let a = angle(&out);
        assert!(
            a.is_finite() && (-80.0..=0.0).contains(&a),
            "{case}: angle {a}"
        );
        println!(
            "{case}: angle {a:.4e} deg after 4 steps, Newton updates {}",
            s["interface"]["newton_iterations"]
        );
        angles.push(a);
    }
    // the heavy and the stiff leaflet hardly move; the light one and the free one more
    // than the default
    assert!(angles[2].abs() < 1e-4 * angles[0].abs(), "{angles:?}");
    assert!(angles[3].abs() < 1e-4 * angles[0].abs(), "{angles:?}");
    assert!(angles[1] < angles[0] && angles[4] < angles[0], "{angles:?}");
    let mut args = vec!["run", HINGED, "--out", dir.to_str().unwrap()];
    for s in base.iter().chain(&["coupling.max_iterations=1"]) {
        args.extend(["--set", s]);
    }
    let o = coupler(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(
            "step 1 (t = 0.05): the fictitious-domain Newton did not converge in 1 iterations"
        ),
        "{err}"
    );
}

/// The last multipliers of each step (the converged ones: the last correction is not
/// applied), in step order.
fn converged_multipliers(log: &Path) -> Vec<Vec<f64>> {
    let mut last: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for ((step, _), l) in multipliers(log) {
        last.insert(step, l);
    }
    last.into_values().collect()
}

/// A black-box valve (`valve.compliance = false`: its Ready offers no compliance) is
/// solved by the coupler's interface quasi-Newton on the velocity mismatch: the same
/// multipliers as the interface Newton to the tolerance, every step, in more iterations
/// (both counts reported), and the same valve angle.
#[test]
fn a_black_box_valve_is_solved_by_interface_quasi_newton() {
    let sets = [
        "scene.steps=10",
        "scene.t_end=0.5",
        "fluid.mesh.cells=[12, 4]",
        "valve.shape.segments=4",
        "valve.output.interval=0",
    ];
    let newton_dir = fsi_tests::scratch("fd-qn-newton");
    let newton = run_scene(HINGED, &newton_dir, &sets);
    let qn_dir = fsi_tests::scratch("fd-qn-black-box");
    let mut qn_sets = sets.to_vec();
    qn_sets.push("valve.compliance=false");
    let qn = run_scene(HINGED, &qn_dir, &qn_sets);
    assert_eq!(
        qn["interface"]["quasi_newton"],
        serde_json::json!(["valve"])
    );
    assert_eq!(newton["interface"]["quasi_newton"], serde_json::json!([]));
    let a = converged_multipliers(&newton_dir.join("exchange.mcap"));
    let b = converged_multipliers(&qn_dir.join("exchange.mcap"));
    assert_eq!(a.len(), 10);
    assert_eq!(b.len(), 10);
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| {
            let d: Vec<f64> = x.iter().zip(y).map(|(p, q)| p - q).collect();
            norm(&d) / norm(x)
        })
        .fold(0.0f64, f64::max);
    let count = |s: &serde_json::Value| s["interface"]["coupling_iterations"].as_u64().unwrap();
    let (an, bn) = (count(&newton), count(&qn));
    let angle = |d: &Path| last_row(&d.join("valve/history.csv"))["angle_deg"];
    let (ta, tb) = (angle(&newton_dir), angle(&qn_dir));
    println!(
        "black-box valve: multipliers against the interface Newton's within {worst:.2e} (relative, worst step); iterations {bn} (quasi-Newton) against {an} (Newton), per step {} against {}; angle {tb:.9} against {ta:.9} degrees",
        qn["interface"]["newton_iterations"], newton["interface"]["newton_iterations"]
    );
    assert!(
        worst < 1e-6,
        "quasi-Newton multipliers differ by {worst:.2e}"
    );
    assert!(
        (ta - tb).abs() < 1e-6 * ta.abs().max(1.0),
        "{ta} against {tb}"
    );
    assert!(bn >= an, "quasi-Newton {bn} iterations, Newton {an}");
    assert!(ta.abs() > 0.1, "the valve should move: {ta} degrees");
}

/// The Krylov multiplier solve (`coupling.multiplier_solve = "krylov"`: GMRES with the
/// processes' compliances applied to its directions, no dense compliance formed) reaches
/// the dense solve's multipliers to the tolerance, every step, in the same Newton
/// iterations, on a hinged valve (its compliance of rank one) and on a fixed plate of 60
/// segments along a channel (120 multipliers); the log replays the fluid's and the
/// valve's answers to the Compliance requests exactly. A black box cannot give the
/// operator, and the Krylov keys belong to the fictitious domain: both are named.
#[test]
fn the_krylov_multiplier_solve_reaches_the_dense_multipliers() {
    let plate: String = (0..=60)
        .map(|i| format!("[{}, 0.55]", 0.5 + 3.0 * i as f64 / 60.0))
        .collect::<Vec<_>>()
        .join(", ");
    let plate = format!("valve.shape={{ type = \"polyline\", points = [{plate}] }}");
    let cases: [(&str, &str, Vec<&str>); 2] = [
        (
            "hinged",
            HINGED,
            vec![
                "scene.steps=6",
                "scene.t_end=0.3",
                "valve.output.interval=0",
            ],
        ),
        (
            "plate",
            CLOSED,
            vec![
                "scene.steps=3",
                "scene.t_end=0.15",
                "fluid.mesh.cells=[80, 10]",
                &plate,
            ],
        ),
    ];
    for (label, scene, sets) in cases {
        let dense_dir = fsi_tests::scratch(&format!("fd-krylov-dense-{label}"));
        let dense = run_scene(scene, &dense_dir, &sets);
        let krylov_dir = fsi_tests::scratch(&format!("fd-krylov-{label}"));
        let mut k_sets = sets.clone();
        k_sets.extend([
            "coupling.multiplier_solve=\"krylov\"",
            "coupling.krylov_tolerance=1e-12",
        ]);
        let krylov = run_scene(scene, &krylov_dir, &k_sets);
        assert_eq!(krylov["interface"]["multiplier_solve"], "krylov");
        let a = converged_multipliers(&dense_dir.join("exchange.mcap"));
        let b = converged_multipliers(&krylov_dir.join("exchange.mcap"));
        assert_eq!(a.len(), b.len());
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| {
                let d: Vec<f64> = x.iter().zip(y).map(|(p, q)| p - q).collect();
                norm(&d) / norm(x)
            })
            .fold(0.0f64, f64::max);
        let gmres = &krylov["interface"]["krylov_iterations"];
        println!(
            "krylov {label}: {} multipliers; against the dense solve within {worst:.2e} (relative, worst step); Newton per step {} (dense {}); GMRES per step {gmres}",
            dense["interface"]["multipliers"],
            krylov["interface"]["newton_iterations"],
            dense["interface"]["newton_iterations"]
        );
        assert!(worst < 1e-7, "{label}: {worst:.2e}");
        assert_eq!(
            krylov["interface"]["newton_iterations"],
            dense["interface"]["newton_iterations"]
        );
        assert!(gmres
            .as_array()
            .unwrap()
            .iter()
            .all(|k| k.as_u64().unwrap() > 0));
        if label == "hinged" {
            replays_exactly(
                &krylov_dir.join("exchange.mcap"),
                "fluid",
                &krylov_dir.join("replay-fluid"),
            );
            replays_exactly(
                &krylov_dir.join("exchange.mcap"),
                "valve",
                &krylov_dir.join("replay-valve"),
            );
        }
    }
    let dir = fsi_tests::scratch("fd-krylov-bad");
    for (sets, expected) in [
        (
            &[
                "coupling.multiplier_solve=\"krylov\"",
                "valve.compliance=false",
            ][..],
            "the Krylov multiplier solve needs every body's compliance operator",
        ),
        (
            &["coupling.krylov_tolerance=1e-8"][..],
            "coupling.krylov_tolerance: for coupling.multiplier_solve = \"krylov\"",
        ),
        (
            &["coupling.multiplier_solve=\"lu\""][..],
            "coupling.multiplier_solve = \"lu\": allowed \"dense\"",
        ),
        // the fluid's iterative corrections cannot give the coupling's Jacobian
        // iterations: refused by name, not a silent LU
        (
            &["fluid.newton.linear=\"iterative\""][..],
            "fluid.newton.linear = \"iterative\" solves the symmetric corrections, and the Jacobian iterations of a fictitious-domain coupling need the Jacobian's LU",
        ),
    ] {
        let mut args = vec!["run", HINGED, "--out", dir.to_str().unwrap()];
        for s in sets {
            args.extend(["--set", s]);
        }
        let o = coupler(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{sets:?} ran");
        assert!(err.contains(expected), "{sets:?}: {err}");
    }
}

/// The cavity's first 4 steps (`scene`, of `multipliers` unknowns): the summary, and per
/// step the flows (pushed in at the bottom, out of the outflow channel, out of the
/// inflow channel's end) from the fluid's boundary integrals.
fn cavity_steps(
    scene: &str,
    dir: &Path,
    multipliers: u64,
) -> (serde_json::Value, Vec<(f64, f64, f64)>) {
    let summary = run_scene(
        scene,
        dir,
        &["scene.steps=4", "scene.t_end=0.47619047619047616"],
    );
    assert_eq!(summary["interface"]["multipliers"], multipliers);
    let text = std::fs::read_to_string(dir.join("fluid/boundaries.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (b, o, i) = (col("bottom.flow"), col("outflow.flow"), col("inflow.flow"));
    let flows: Vec<(f64, f64, f64)> = lines
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            (-v[b], v[o], v[i])
        })
        .collect();
    assert_eq!(flows.len(), 4);
    (summary, flows)
}

/// The two-valve cavity of section 5.3 (`runs/fd-ventricle-2d.toml`), its first steps:
/// the plug flow pushed in at the bottom leaves through the outflow channel only — the
/// outflow valve opens, the inflow valve is held on its closing stop by the cavity's
/// pressure and, closed on lines of the mesh, lets nothing through (flow at round-off);
/// in and out balance to round-off every step (rigid walls, incompressible fluid).
#[test]
fn the_two_valve_cavity_ejects_through_the_outflow_valve_only() {
    let dir = fsi_tests::scratch("fd-ventricle");
    let (_, flows) = cavity_steps("runs/fd-ventricle-2d.toml", &dir, 40);
    for (q_in, q_out, q_mitral) in flows {
        println!("pushed in {q_in:.6e}, out of the outflow channel {q_out:.6e}, through the closed inflow valve {q_mitral:.3e}");
        assert!(q_in > 1e-3, "the plug pushes in: {q_in:e}");
        assert!(
            q_mitral.abs() < 1e-12 * q_in.max(1.0),
            "the closed inflow valve leaks {q_mitral:e}"
        );
        assert!((q_out - q_in).abs() < 1e-11, "in {q_in:e}, out {q_out:e}");
    }
    let out = last_row(&dir.join("valve/history.csv"));
    let inflow = last_row(&dir.join("valve_in/history.csv"));
    println!(
        "after 4 steps: outflow valve {:.3} deg, inflow valve {} deg (on its stop: {})",
        out["angle_deg"], inflow["angle_deg"], inflow["on_stop"]
    );
    assert!(out["angle_deg"] > 1.0, "{out:?}");
    assert_eq!(inflow["angle_deg"], 0.0);
    assert_eq!(inflow["on_stop"], 1.0);
}

/// The two-valve cavity with flexible leaflets (`runs/fd-ventricle-flexible-2d.toml`:
/// two solid processes, `[solid]` and `[solid_in]`, each a clamped strip coupled on its
/// downstream side), its first steps: the outflow leaflet bends open; the inflow leaflet
/// is pressed onto its seat by the cavity's pressure, reported closed (so its channel's
/// artificial viscosity is on), and sinks into the seat by its load over the penalty;
/// what flows through the inflow channel's end is the seated leaflet's own motion, to
/// the coupling tolerance (no leakage past it); in and out balance to round-off; and
/// `coupler replay` reproduces the inflow leaflet's replies exactly.
#[test]
fn flexible_leaflets_open_and_seat_in_the_two_valve_cavity() {
    let dir = fsi_tests::scratch("fd-ventricle-flexible");
    let (summary, flows) = cavity_steps("runs/fd-ventricle-flexible-2d.toml", &dir, 20);
    let (msgs, finished) = coupler::record::read(&dir.join("exchange.mcap")).unwrap();
    assert!(finished);
    // the summary's Newton iterations are the iterations that sent the processes a
    // multiplier correction — every one but each step's last, the convergence test —
    // though the fluid (convection extrapolated, linear in the step) updates only once
    let sent = multipliers(&dir.join("exchange.mcap"));
    let corrected: Vec<u64> = (0..4)
        .map(|s| sent.keys().filter(|(step, _)| *step == s).count() as u64 - 1)
        .collect();
    let counted: Vec<u64> = (summary["interface"]["newton_iterations"].as_array())
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    println!("Newton iterations per step {counted:?}");
    assert_eq!(counted, corrected);
    assert!(counted.iter().all(|&n| n > 1), "{counted:?}");
    let up = |process: &str, kind: Kind| -> BTreeMap<u64, Vec<f64>> {
        (msgs.iter())
            .filter(|r| {
                r.process == process
                    && r.direction == coupler::record::Direction::Up
                    && r.message.kind() == Some(kind)
            })
            .map(|r| (r.message.header.step, r.message.numbers.clone()))
            .collect()
    };
    // the last iteration's interface velocity integrals ∫ v dΓ of the inflow leaflet
    let flux: Vec<f64> = (up("solid_in", Kind::Velocity).values())
        .map(|g| g.iter().skip(1).step_by(2).sum())
        .collect();
    let texts: Vec<String> = (msgs.iter())
        .filter(|r| r.process == "fluid" && r.message.kind() == Some(Kind::Geometry))
        .map(|r| r.message.text.clone())
        .collect();
    // per step and body: both leaflets begin on their seats, the outflow one lifts off
    let mut expected = vec!["solid closed", "solid_in closed"];
    for _ in 1..4 {
        expected.extend(["solid", "solid_in closed"]);
    }
    assert_eq!(texts, expected);
    assert_eq!(flux.len(), 4);
    for (&(q_in, q_out, q_mitral), leaflet) in flows.iter().zip(&flux) {
        println!("pushed in {q_in:.6e}, out {q_out:.6e}, through the inflow channel {q_mitral:.3e}, the seated leaflet's flux {leaflet:.3e} ({:.1e} apart)", (q_mitral - leaflet).abs());
        assert!(q_in > 1e-3, "the plug pushes in: {q_in:e}");
        // the seat's compliance (k = 1e4) lets the pressed leaflet sink about 1e-5 into
        // it, and the fluid above moves with it (measured: 8.7e-3 of the flow pushed in
        // in the first step)
        assert!(
            q_mitral.abs() < 2e-2 * q_in,
            "the seated leaflet moves {q_mitral:e}"
        );
        // to the coupling's tolerance: the mismatch's norm at most 1e-8 of the interface's
        // scale (its largest speed, below 1 here, times its length 2), summed over 5
        // segments (a segment per edge, each across two fluid cells' edges, integrated
        // per cell: with one Gauss rule per segment 1.7e-2 of the 3.1e-2 pushed in
        // leaked through the closed valve)
        assert!(
            (q_mitral - leaflet).abs() < 1e-7,
            "through the inflow channel {q_mitral:e}, the leaflet's own flux {leaflet:e}"
        );
        assert!(
            (q_in - q_out - q_mitral).abs() < 1e-11,
            "in {q_in:e}, out {q_out:e} + {q_mitral:e}"
        );
    }
    // the reports: [residual, converged, speed, closed, seat_depth]
    let done = |process: &str| -> Vec<f64> {
        let last = (msgs.iter())
            .rfind(|r| r.process == process && r.message.kind() == Some(Kind::StepDone))
            .expect("a StepDone");
        last.message.numbers.clone()
    };
    let (open, seated) = (done("solid"), done("solid_in"));
    println!("outflow leaflet {open:?}, inflow leaflet {seated:?}");
    assert_eq!(open[3], 0.0, "the outflow leaflet is off its seat");
    assert_eq!(seated[3], 1.0, "the inflow leaflet is on its seat");
    // sunk by its nodal loads (a pressure difference of order 0.1 over 0.05 of length)
    // over k = 1e4
    assert!(seated[4] > 0.0 && seated[4] < 1e-4, "{seated:?}");
    let tip = up("solid", Kind::Geometry)[&3].clone();
    let (x, y) = (tip[tip.len() - 3], tip[tip.len() - 2]);
    println!("the outflow leaflet's tip at the last step's start ({x:.4}, {y:.4})");
    assert!(y > 0.61, "the outflow leaflet's tip at y = {y}");
    replays_exactly(&dir.join("exchange.mcap"), "solid_in", &dir.join("replay"));
}

const FLEXIBLE: &str = "runs/fd-flexible-leaflet-2d.toml";

/// The force `Σ L_j λ_j` and the moment about the root `Σ L_j (x_j − x_0) × λ_j` of
/// the multipliers of the leaflet's 8 segments of length 0.0625 (root to tip).
fn force(lambda: &[f64]) -> [f64; 3] {
    let l = 0.0625;
    let mut f = [0.0; 3];
    for (j, c) in lambda.chunks(2).enumerate() {
        let y = l * (j as f64 + 0.5);
        f[0] += l * c[0];
        f[1] += l * c[1];
        f[2] -= l * y * c[0];
    }
    f
}

/// The flexible leaflet of the solid process (`runs/fd-flexible-leaflet-2d.toml`, one
/// side coupled) made stiff tends to the fixed rigid plate of the same polyline (the
/// valve process): the force and moment of the multipliers of every step converge to
/// the plate's as the shear modulus grows (first order in 1/G), and the coupled Newton
/// converges in as few iterations. A leaflet much softer than the flow's pressure scale
/// runs too.
#[test]
fn a_stiff_flexible_leaflet_tends_to_the_rigid_plate() {
    let sets = [
        "scene.steps=3",
        "scene.t_end=0.6",
        "solid.output.vtu=false",
        "solid.dynamics.rho_infinity=0.0",
    ];
    let dir = fsi_tests::scratch("fd-flexible");
    // the rigid plate on the leaflet's downstream side: 8 segments, root to tip
    let text = std::fs::read_to_string(fsi_tests::workspace_root().join(FLEXIBLE)).unwrap();
    let fluid_part = text.split("\n[solid]").next().unwrap();
    let points: Vec<String> = (0..=8)
        .map(|k| format!("[1.025, {}]", 0.0625 * k as f64))
        .collect();
    let plate = dir.join("plate.toml");
    std::fs::write(
        &plate,
        format!(
            "{}\n[valve]\nshape = {{ type = \"polyline\", points = [{}] }}\nmotion = \"fixed\"\n",
            fluid_part.replace("solid_interface = \"outlet\"", ""),
            points.join(", ")
        ),
    )
    .unwrap();
    let rigid_dir = dir.join("plate");
    let rigid = run_scene(plate.to_str().unwrap(), &rigid_dir, &sets[..2]);
    let reference = converged_multipliers(&rigid_dir.join("exchange.mcap"));
    let mut differences = Vec::new();
    for g in ["2e4", "2e5", "2e6", "2e7"] {
        let d = dir.join(format!("g{g}"));
        let mut s = sets.to_vec();
        let key = format!("solid.material.g={g}");
        s.push(&key);
        let summary = run_scene(FLEXIBLE, &d, &s);
        let lambda = converged_multipliers(&d.join("exchange.mcap"));
        if g == "2e6" {
            // the log replays the solid's replies (residuals, interface velocities,
            // compliances) exactly
            replays_exactly(&d.join("exchange.mcap"), "solid", &d.join("replay"));
        }
        let worst = lambda
            .iter()
            .zip(&reference)
            .map(|(a, b)| {
                let (fa, fb) = (force(a), force(b));
                norm(&[fa[0] - fb[0], fa[1] - fb[1], fa[2] - fb[2]]) / norm(&fb)
            })
            .fold(0.0f64, f64::max);
        println!(
            "G = {g}: force and moment on the leaflet against the rigid plate's within {worst:.3e}; Newton per step {} (plate {})",
            summary["interface"]["newton_iterations"], rigid["interface"]["newton_iterations"]
        );
        differences.push(worst);
    }
    // first order in 1/G once the leaflet's deflection is small (the first ratio is of
    // a leaflet bent by 10 % of its length)
    assert!(differences[3] < 1e-3, "{differences:?}");
    for w in differences.windows(2).skip(1) {
        let rate = w[0] / w[1];
        assert!(rate > 8.0, "not first order in 1/G: {differences:?}");
    }
    // stiffer still, the solid's stress G (B − I) at round-off of the fluid's load: the
    // solid's Newton is converged where its residual stalls below 1e-8 of the step's
    let o = coupler(&[
        "run",
        FLEXIBLE,
        "--out",
        dir.join("g2e10").to_str().unwrap(),
        "--set",
        "solid.material.g=2e10",
        "--set",
        "scene.steps=2",
        "--set",
        "scene.t_end=0.4",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // much softer than the pressure scale: it runs
    let soft = dir.join("soft");
    let mut s = sets.to_vec();
    s.push("solid.material.g=20");
    let summary = run_scene(FLEXIBLE, &soft, &s);
    println!(
        "G = 20: Newton per step {}",
        summary["interface"]["newton_iterations"]
    );
}

/// A rigid cylinder translating through fluid at rest (`runs/fd-moving-cylinder-2d.toml`,
/// the valve with prescribed motion crossing the fixed fluid mesh), against the
/// body-fitted ALE run (`runs/moving-cylinder-ale-2d.toml`: the body-fitted mesh carried
/// with the cylinder from rest, `fluid.mesh_motion`), which meets the steady flow in the
/// cylinder's frame (`runs/moving-cylinder-frame-2d.toml`, walls and ends at −U; Galilean
/// invariance) to round-off once the start has decayed: the immersed drag is steady and
/// within the coarse mesh's error of the body-fitted drag (5.9 % at h = 0.04 with 6
/// segments; 1.4 % at h = 0.02 in runs/studies/fd_moving_body.py), and
/// the lift is zero by symmetry.
#[test]
fn a_translating_cylinder_feels_the_drag_of_the_flow_past_it_at_rest() {
    let dir = fsi_tests::scratch("fd-moving-cylinder");
    let mesh = dir.join("frame.msh");
    let mesher = ["cylinder_mesh.py", "0.04", "0.01", "1.1", "0.205"];
    let frame = body_fitted_run(
        &mesher,
        &mesh,
        "runs/moving-cylinder-frame-2d.toml",
        &dir.join("frame"),
    );
    let frame = frame["cylinder.fx"];
    // the body-fitted ALE run: the same mesh carried with the cylinder from rest
    // (fluid.mesh_motion), the conditions of the fixed frame; its steady state is the
    // frame's flow plus U, its force the frame's (measured: to 1.6e-10)
    let ale = body_fitted_run(
        &mesher,
        &mesh,
        "runs/moving-cylinder-ale-2d.toml",
        &dir.join("ale"),
    );
    println!(
        "translating cylinder, body-fitted: ALE {:.10e} at t = {}, its frame's steady {frame:.10e}",
        ale["cylinder.fx"], ale["t"]
    );
    assert_eq!(ale["t"], 2.0);
    assert!(
        (ale["cylinder.fx"] - frame).abs() < 1e-8 * frame.abs(),
        "ALE {} against the frame's {frame}",
        ale["cylinder.fx"]
    );
    let (mean, spread, lift) =
        immersed_drag("runs/fd-moving-cylinder-2d.toml", &dir.join("immersed"));
    let error = (mean - ale["cylinder.fx"]).abs() / frame.abs();
    println!(
        "translating cylinder: immersed drag {mean:.6e} (spread {spread:.1e}), body-fitted ALE {:.6e}: {:.2} %; lift {lift:.1e}",
        ale["cylinder.fx"],
        100.0 * error
    );
    assert!(frame < -0.4 && frame > -0.45, "{frame}");
    assert!(error < 0.08, "{mean} against {frame}");
    assert!(spread < 0.01 * frame.abs(), "not steady: {spread:e}");
    assert!(lift < 1e-10 * frame.abs(), "lift {lift:e}");
}

/// A rigid cylinder fixed in a channel (`runs/fd-cylinder-2d.toml`, Schäfer and Turek's
/// steady benchmark 2D-1, Re 20: published C_D = 5.57953523384, C_L = 0.010618948146),
/// immersed — 12 segments on 110 × 20 quadrilaterals that ignore it — against the
/// body-fitted run of the same geometry (`runs/cylinder-body-fitted-2d.toml`, quadratic
/// triangles with nodes on the circle, size 0.04): the body-fitted drag and lift meet the
/// published ones (measured 5.3e-5 and 1.8e-2), the immersed drag the body-fitted one
/// within the fictitious domain's coarse-mesh error (measured 2.1e-3; its lift, a small
/// difference of large pressures, has the wrong sign on this mesh and meets the
/// published one to 1.3 % only at h = 0.005: `runs/studies/fd_cylinder.py`).
#[test]
fn a_fixed_cylinder_immersed_meets_the_body_fitted_drag() {
    let dir = fsi_tests::scratch("fd-cylinder");
    let (cd, cl) = (5.57953523384, 0.010618948146);
    let scale = 2.0 / (0.2f64.powi(2) * 0.1);
    let mesher = ["cylinder_mesh.py", "0.04", "0.01"];
    let b = body_fitted_run(
        &mesher,
        &dir.join("cylinder.msh"),
        "runs/cylinder-body-fitted-2d.toml",
        &dir.join("body-fitted"),
    );
    let (bd, bl) = (scale * b["cylinder.fx"], scale * b["cylinder.fy"]);
    run_scene(
        "runs/fd-cylinder-2d.toml",
        &dir.join("immersed"),
        &["fluid.output.vtu=false"],
    );
    let v = last_row(&dir.join("immersed/valve/history.csv"));
    let (id, il) = (scale * v["force_x"], scale * v["force_y"]);
    println!(
        "fixed cylinder: body-fitted C_D {bd:.6} C_L {bl:.6} ({:.1e}, {:.1e} from the published), immersed C_D {id:.6} C_L {il:.6} (drag {:.1e} from the body-fitted)",
        (bd - cd).abs() / cd,
        (bl - cl).abs() / cl,
        (id - bd).abs() / bd
    );
    assert!((bd - cd).abs() < 1e-4 * cd, "body-fitted C_D {bd}");
    assert!((bl - cl).abs() < 3e-2 * cl, "body-fitted C_L {bl}");
    assert!(
        (id - bd).abs() < 5e-3 * bd,
        "immersed C_D {id} against {bd}"
    );
    assert!(il.abs() < 0.1 * bd, "immersed C_L {il}");
}

/// A thin rigid plate across the flow translating through fluid at rest
/// (`runs/fd-moving-plate-2d.toml`, length 0.1, 2 segments on h = 0.04), against the
/// body-fitted ALE run (`runs/moving-plate-ale-2d.toml`: the plate a crack of a mesh
/// carried with it): the immersed drag is steady as the plate crosses the cells and
/// below the body-fitted one by the coarse mesh's error — the pressure, discontinuous
/// only across cell faces, cannot jump across a plate inside the cells (measured: 10.1 %
/// at h = 0.04; the refinement in `runs/studies/fd_moving_body.py --body plate`), and
/// the lift is zero by symmetry.
#[test]
fn a_translating_plate_feels_the_drag_of_the_body_fitted_ale_run() {
    let dir = fsi_tests::scratch("fd-moving-plate");
    let mesh = dir.join("plate.msh");
    let mesher = ["translating_plate_mesh.py", "0.04", "0.005"];
    let ale = body_fitted_run(
        &mesher,
        &mesh,
        "runs/moving-plate-ale-2d.toml",
        &dir.join("ale"),
    );
    let (mean, spread, lift) = immersed_drag("runs/fd-moving-plate-2d.toml", &dir.join("immersed"));
    let drag = ale["plate.fx"];
    let error = (mean - drag).abs() / drag.abs();
    println!(
        "translating plate: immersed drag {mean:.6e} (spread {spread:.1e}), body-fitted ALE {drag:.6e} (lift {:.1e}): {:.2} %; immersed lift {lift:.1e}",
        ale["plate.fy"],
        100.0 * error
    );
    assert_eq!(ale["t"], 2.0);
    // along −x, of the order of the cylinder's −0.4245 of the same diameter (Stokes
    // flow; measured −0.33736)
    assert!(drag < -0.3 && drag > -0.4, "{drag}");
    assert!(
        mean.abs() < drag.abs(),
        "the immersed plate drags less: {mean} against {drag}"
    );
    assert!(error < 0.15, "{mean} against {drag}");
    assert!(spread < 0.01 * drag.abs(), "not steady: {spread:e}");
    assert!(lift < 1e-10 * drag.abs(), "lift {lift:e}");
}

/// The last row of `boundaries.csv` of the fluid run of `scene` on the body-fitted mesh
/// `mesh` made by `runs/studies/MESHER[0] MESH MESHER[1..]`.
fn body_fitted_run(mesher: &[&str], mesh: &Path, scene: &str, out: &Path) -> BTreeMap<String, f64> {
    if !mesh.exists() {
        let r = Command::new(fsi_tests::python())
            .arg(
                fsi_tests::workspace_root()
                    .join("runs/studies")
                    .join(mesher[0]),
            )
            .arg(mesh)
            .args(&mesher[1..])
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    let o = Command::new(env!("CARGO_BIN_EXE_coupler"))
        .current_dir(fsi_tests::workspace_root())
        .args(["run", scene, "--out", out.to_str().unwrap(), "--set"])
        .arg(format!("fluid.mesh.file={:?}", mesh.to_str().unwrap()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    last_row(&out.join("fluid/boundaries.csv"))
}

/// The immersed body of `scene` moved from x = 0.7 to 1.1 in 20 steps: the mean and the
/// largest deviation of its drag over t = 1.5..2, and its largest lift there.
fn immersed_drag(scene: &str, out: &Path) -> (f64, f64, f64) {
    run_scene(scene, out, &["scene.steps=20", "scene.t_end=2.0"]);
    let text = std::fs::read_to_string(out.join("valve/history.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, fx, fy) = (col("t"), col("force_x"), col("force_y"));
    let window: Vec<(f64, f64)> = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap())
                .collect::<Vec<f64>>()
        })
        .filter(|v| v[t] >= 1.5 - 1e-9)
        .map(|v| (v[fx], v[fy]))
        .collect();
    assert_eq!(window.len(), 6);
    let mean = window.iter().map(|w| w.0).sum::<f64>() / window.len() as f64;
    let spread = window
        .iter()
        .map(|w| (w.0 - mean).abs())
        .fold(0.0, f64::max);
    let lift = window.iter().map(|w| w.1.abs()).fold(0.0, f64::max);
    (mean, spread, lift)
}

/// The body-fitted moment about the hinge (1, 0) on the plate of length 0.5 at
/// `rotation_deg` from upright in the channel of `runs/fd-hinged-valve-2d.toml` (the
/// plate a crack of a gmsh mesh: `runs/studies/plate_mesh.py`; steady).
fn plate_moment(dir: &Path, rotation_deg: f64) -> f64 {
    let mesh = dir.join(format!("plate{rotation_deg:.4}.msh"));
    let r = Command::new(fsi_tests::python())
        .arg(fsi_tests::workspace_root().join("runs/studies/plate_mesh.py"))
        .arg(&mesh)
        .args([
            format!("{}", 90.0 + rotation_deg),
            "0.1".into(),
            "0.025".into(),
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let hinged = std::fs::read_to_string(fsi_tests::workspace_root().join(HINGED)).unwrap();
    // the hinged scene's fluid, steady, on the body-fitted mesh
    let fluid = &hinged[hinged.find("[fluid]").unwrap()..hinged.find("[valve]").unwrap()];
    let fluid = fluid
        .replace(
            "time_scheme = \"backward_euler\"",
            "time_scheme = \"steady\"",
        )
        .replace(
            "boundaries = [\"inlet\", \"outlet\"]",
            "boundaries = [\"plate\"]",
        )
        .replace(
            "regions = [\"ymin\", \"ymax\"]",
            "regions = [\"ymin\", \"ymax\", \"plate\"]",
        );
    let fluid = fluid
        .lines()
        .map(|l| {
            if l.starts_with("mesh = ") {
                format!("mesh = {{ file = {:?} }}", mesh.to_str().unwrap())
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let scene = dir.join(format!("plate{rotation_deg:.4}.toml"));
    std::fs::write(
        &scene,
        format!("[scene]\nname = \"plate\"\ndim = 2\n\n{fluid}"),
    )
    .unwrap();
    let out = dir.join(format!("plate{rotation_deg:.4}"));
    let o = coupler(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = last_row(&out.join("fluid/boundaries.csv"));
    b["plate.mz"] - b["plate.fy"]
}

/// The hinged leaflet with a torsional spring in steady channel flow
/// (`runs/fd-hinged-valve-2d.toml`, k = 0.2, Re 100), run until at rest, against the
/// body-fitted equilibrium: the angle where the steady moment on the plate fixed in a
/// body-fitted mesh balances the spring (the secant through two body-fitted solves).
/// On this coarse immersed mesh (24 × 8 cells, 6 segments) the angle is 8 % short of
/// the body-fitted one; runs/studies/fd_hinged_equilibrium.py refines both.
#[test]
fn a_hinged_leaflet_settles_near_the_body_fitted_equilibrium() {
    let dir = fsi_tests::scratch("fd-hinged-equilibrium");
    run_scene(
        HINGED,
        &dir.join("immersed"),
        &[
            "scene.steps=100",
            "scene.t_end=10.0",
            "fluid.output={ vtu = false }",
            "valve.output.interval=0",
        ],
    );
    let v = last_row(&dir.join("immersed/valve/history.csv"));
    let theta = v["angle_deg"];
    assert!(v["angular_velocity"].abs() < 1e-3, "not at rest: {v:?}");
    // the spring balances the fluid's moment: k θ = M
    let k = 0.2;
    assert!(
        (k * theta.to_radians() - v["moment"]).abs() < 1e-4 * v["moment"].abs(),
        "{v:?}"
    );
    let f = |deg: f64| plate_moment(&dir, deg) - k * deg.to_radians();
    let (a, b) = (theta, theta - 3.0);
    let (fa, fb) = (f(a), f(b));
    let body_fitted = b - fb * (b - a) / (fb - fa);
    let check = f(body_fitted);
    println!(
        "hinged leaflet: immersed {theta:.4} deg, body-fitted equilibrium {body_fitted:.4} deg (moment balance off by {check:.1e} there)"
    );
    assert!(
        check.abs() < 2e-3,
        "the secant step is not converged: {check:e}"
    );
    assert!(
        (theta - body_fitted).abs() < 0.1 * body_fitted.abs(),
        "{theta} against {body_fitted}"
    );
    assert!(
        theta < -20.0 && body_fitted < -20.0,
        "{theta}, {body_fitted}"
    );
}
