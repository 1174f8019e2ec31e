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
/// and hinge law (dense, in this process, from the same fluid and valve libraries) — the
/// same iterates to round-off, the same number of iterations, quadratic convergence.
#[test]
fn the_multiplier_solve_across_processes_is_the_monolithic_newton() {
    let dir = fsi_tests::scratch("fd-monolithic");
    let summary = run_scene(HINGED, &dir, &SMALL);
    let coupled = multipliers(&dir.join("exchange.mcap"));
    let its: Vec<u64> = summary["interface"]["newton_iterations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(its.len(), 3);
    // the coupler's iterations of each step: its updates and the last, the test
    let sent: Vec<u64> = (0..3)
        .map(|s| coupled.keys().filter(|(step, _)| *step == s).count() as u64)
        .collect();

    // the monolithic Newton on the same scene
    let path = fsi_tests::workspace_root().join(HINGED);
    let sets: Vec<(String, String)> = SMALL
        .iter()
        .map(|s| wire::cli::parse_set(s).unwrap())
        .collect();
    let fs = fluid::scene::Scene::read(&path, &sets).unwrap();
    let vs = valve::Scene::read(&path, &sets).unwrap();
    let mut f = fluid::solver::FluidSolver::new(&fs).unwrap();
    let mut body = valve::Body::new(&vs.valve);
    let locator = fem::locate::Locator::new(&f.mesh);
    let dt = vs.scene.t_end / vs.scene.steps as f64;
    let m = body.len();
    let n = f.u.len();
    let mut lambda = vec![0.0; m];
    let mut worst: f64 = 0.0;
    let mut step1 = Vec::new();
    let mut monolithic_its = Vec::new();
    for (step, &k_coupled) in sent.iter().enumerate() {
        f.begin_step((step + 1) as f64 * dt, dt).unwrap();
        body.begin_step(dt);
        let vertices: Vec<[f64; 3]> = body
            .step_vertices()
            .iter()
            .map(|x| [x[0], x[1], 0.0])
            .collect();
        let iface = ImmersedInterface::polyline(&f.mesh, &f.dm, &locator, &vertices, 3).unwrap();
        let mut omega = body.omega;
        let mut reference = None;
        let mut k = 0u32;
        let mut stop = None;
        loop {
            let sent = &coupled[&(step as u64, k)];
            let diff: Vec<f64> = sent.iter().zip(&lambda).map(|(a, b)| a - b).collect();
            let rel = norm(&diff) / norm(sent).max(1e-300);
            worst = worst.max(rel);
            f.set_load(iface.transpose(&lambda, n)).unwrap();
            let (kf, r) = f.linearization().unwrap();
            let kf = kf.clone();
            let (converged, weighted) =
                f.newton_converged(*reference.get_or_insert_with(|| f.newton_converged(0.0).1));
            let (rs, ks, b) = body.linearization(omega, &lambda).unwrap();
            let gap: Vec<f64> = iface
                .apply(&f.u)
                .iter()
                .zip(&b)
                .map(|(cv, bj)| cv - bj * omega)
                .collect();
            // the monolithic residuals at the iterate: fluid (Newton's weighted norm),
            // hinge law, constraint
            if step == 0 {
                step1.push((weighted, rs.abs(), norm(&gap)));
            }
            // where the monolithic Newton would stop: every residual at the iterate
            // converged (the fluid's by its Newton tolerances, the hinge law's to the
            // round-off of its terms, the constraint's to the scene's tolerance)
            let bl: f64 = b.iter().zip(&lambda).map(|(x, y)| x * y).sum();
            let hinge = rs.abs() <= 1e-10 * (ks * omega.abs() + bl.abs()).max(1e-300);
            let length: f64 = vertices
                .windows(2)
                .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                .sum();
            let speed = f.max_speed().max(omega.abs() * length);
            if converged && hinge && norm(&gap) <= 1e-10 * speed * length {
                stop.get_or_insert(k);
            }
            let last = k as u64 + 1 == k_coupled;
            // the unknowns [δv, δλ, δω]
            let size = n + m + 1;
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
            for j in 0..m {
                a[(n + j, n + m)] = -b[j];
                a[(n + m, n + j)] = b[j];
                rhs[n + j] = -gap[j];
            }
            a[(n + m, n + m)] = ks;
            rhs[n + m] = -rs;
            if last {
                // the coupler stopped here: the fluid tested its converged residual
                // without an update, the valve updated at these multipliers
                assert!(
                    converged,
                    "step {}: the coupler stopped at an unconverged iterate",
                    step + 1
                );
                omega -= rs / ks;
                break;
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
            omega += x[n + m];
            k += 1;
        }
        // the monolithic Newton stops at the first converged iterate, after as many
        // updates as the coupled one
        let monolithic = stop.expect("the monolithic Newton converged") as u64;
        monolithic_its.push(monolithic);
        assert_eq!(
            its[step],
            monolithic,
            "step {}: Newton updates, coupled and monolithic",
            step + 1
        );
        assert_eq!(k_coupled, monolithic + 1);
        body.set_iterate(omega, &lambda);
        body.commit().unwrap();
        f.commit();
    }
    println!("step 1, monolithic residuals (fluid, hinge, constraint) per iteration: {step1:?}");
    println!(
        "largest relative difference of the multipliers, coupled against monolithic: {worst:.2e}; Newton iterations per step {its:?} coupled, {monolithic_its:?} monolithic"
    );
    assert!(worst < 1e-9, "multipliers differ by {worst:.2e}");
    // quadratic convergence of the fluid residual in the first (impulsive) step: the
    // observed order over the three iterates from the largest, above round-off
    let r: Vec<f64> = step1.iter().map(|t| t.0).collect();
    let peak = (0..r.len()).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap();
    let e = &r[peak..peak + 3];
    assert!(e[2] > 1e-12 * e[0], "{r:?}");
    let order = (e[2] / e[1]).ln() / (e[1] / e[0]).ln();
    println!("observed order of the monolithic Newton: {order:.2} ({e:?})");
    assert!(
        order > 1.8,
        "not quadratic: order {order:.2}, residuals {r:?}"
    );
}
