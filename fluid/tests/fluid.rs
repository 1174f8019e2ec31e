//! The fluid against exact solutions: Beltrami (spatial order), Taylor–Green (time
//! orders of backward Euler and BDF2, and on a moving ALE mesh), Poiseuille (exact in the
//! discrete space, with a fully developed outflow), uniform flow on a moving mesh
//! (geometric conservation), Carreau–Yasuda channel flow against an independent 1D
//! profile; failures and bad scenes give clear errors.

use fluid::run::run;
use fluid::scene::Scene;
use fluid::solver::FluidSolver;

fn scene(text: &str, sets: &[(&str, &str)]) -> Scene {
    let sets: Vec<(String, String)> = sets
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    Scene::parse(text, "test.toml", &sets).unwrap()
}

fn order(e1: f64, e2: f64, ratio: f64) -> f64 {
    (e1 / e2).ln() / ratio.ln()
}

const BELTRAMI: &str = include_str!("../../runs/beltrami.toml");

#[test]
fn beltrami_converges_with_third_order_velocity() {
    for shape in ["hex", "tet"] {
        let mut e = Vec::new();
        for n in ["2", "4"] {
            let s = scene(
                BELTRAMI,
                &[
                    ("fluid.mesh.cells", n),
                    ("fluid.mesh.shape", &format!("\"{shape}\"")),
                ],
            );
            let sum = run(&s, None).unwrap();
            e.push(sum.errors.unwrap());
        }
        let (ov, op) = (
            order(e[0].eps_v, e[1].eps_v, 2.0),
            order(e[0].eps_p, e[1].eps_p, 2.0),
        );
        println!("beltrami {shape}: eps_v {:.3e} {:.3e} order {ov:.2}; eps_p {:.3e} {:.3e} order {op:.2}", e[0].eps_v, e[1].eps_v, e[0].eps_p, e[1].eps_p);
        assert!(ov > 2.5, "{shape}: velocity order {ov:.2}");
        assert!(op > 1.5, "{shape}: pressure order {op:.2}");
    }
}

const TAYLOR_GREEN: &str = include_str!("../../runs/taylor-green.toml");

/// The time orders of backward Euler and BDF2 on Taylor–Green, with the convection
/// implicit (Newton) and extrapolated (the semi-implicit step, `fluid.convection =
/// "extrapolated"`: the same orders, one linear solve a step).
#[test]
fn taylor_green_time_orders_of_backward_euler_and_bdf2() {
    for convection in ["\"implicit\"", "\"extrapolated\""] {
        for (scheme, expect) in [("\"backward_euler\"", 1.0), ("\"bdf2\"", 2.0)] {
            let mut e = Vec::new();
            let mut newton = Vec::new();
            for steps in ["10", "20"] {
                let s = scene(
                    TAYLOR_GREEN,
                    &[
                        ("fluid.time_scheme", scheme),
                        ("scene.steps", steps),
                        ("fluid.convection", convection),
                    ],
                );
                let sum = run(&s, None).unwrap();
                e.push(sum.errors.unwrap().eps_v);
                newton.push(sum.newton_iterations);
            }
            let o = order(e[0], e[1], 2.0);
            println!(
                "taylor-green {scheme} convection {convection}: eps_v {:.3e} {:.3e} order {o:.2}; Newton iterations {newton:?}",
                e[0], e[1]
            );
            assert!(
                (o - expect).abs() < 0.25,
                "{scheme} {convection}: time order {o:.2}, expected {expect}"
            );
        }
    }
}

/// Interior nodes oscillate (two independent bumps, so the cells' areas change
/// nonlinearly); the grid velocity enters the convective velocity. The error stays that
/// of the fixed mesh with either continuity (and is far larger when the grid velocity is
/// dropped).
#[test]
fn taylor_green_on_a_moving_mesh_matches_the_fixed_mesh() {
    let s = scene(
        TAYLOR_GREEN,
        &[
            ("fluid.time_scheme", "\"bdf2\""),
            ("scene.steps", "40"),
            ("fluid.mesh.shape", "\"tri\""),
        ],
    );
    let fixed = run(&s, None).unwrap().errors.unwrap().eps_v;
    let mut moving = std::collections::BTreeMap::new();
    for (continuity, honour_grid) in [
        ("conservative", true),
        ("current", true),
        ("conservative", false),
    ] {
        let mut s = s.clone();
        s.fluid.ale_continuity = match continuity {
            "current" => fluid::scene::AleContinuity::Current,
            _ => fluid::scene::AleContinuity::Conservative,
        };
        let mut f = FluidSolver::new(&s).unwrap();
        let x0 = f.mesh.nodes.clone();
        let dt = 1.0 / 40.0;
        let pi = std::f64::consts::PI;
        for step in 1..=40 {
            let t = step as f64 * dt;
            let nodes: Vec<[f64; 3]> = x0
                .iter()
                .map(|x| {
                    let bump = 0.08 * (pi * x[0]).sin() * (pi * x[1]).sin();
                    let other = 0.08 * (pi * x[0]).sin() * (2.0 * pi * x[1]).sin();
                    [
                        x[0] + bump * (6.0 * t).sin(),
                        x[1] + 0.5 * other * (4.0 * t).sin(),
                        0.0,
                    ]
                })
                .collect();
            f.move_mesh(&nodes, dt).unwrap();
            if !honour_grid {
                f.grid.iter_mut().for_each(|g| *g = 0.0);
            }
            f.step(dt).unwrap();
        }
        moving.insert(
            (continuity, honour_grid),
            f.errors().unwrap().unwrap().eps_v,
        );
    }
    println!("taylor-green ALE: fixed {fixed:.3e}, moving {moving:?}");
    for continuity in ["conservative", "current"] {
        let e = moving[&(continuity, true)];
        assert!(
            e < 1.5 * fixed,
            "{continuity}: {e:.3e} vs fixed {fixed:.3e}"
        );
    }
    assert!(
        moving[&("conservative", false)] > 3.0 * moving[&("conservative", true)],
        "dropping the grid velocity must show"
    );
}

/// Geometric conservation on a mesh whose cells change their area nonlinearly in time.
/// With the continuity on the end configuration (`ale_continuity = "current"`) a uniform
/// flow stays exact to round-off. The conservative continuity (the default) instead makes
/// each cell's area gain equal its inflow relative to the moving boundary; backward
/// Euler's flux on Ωⁿ⁺¹ misses that gain by O(Δt) per unit time, so the uniform flow
/// carries a perturbation that falls at first order as Δt halves.
#[test]
fn uniform_flow_on_a_moving_mesh() {
    for shape in ["\"quad\"", "\"tri\""] {
        let text = r#"
[scene]
name = "uniform"
dim = 2
t_end = 0.5
steps = 10
[fluid]
density = 1.0
viscosity = { eta0 = 0.01 }
mesh = { generator = "box", shape = "quad", cells = 4 }
[[fluid.boundary]]
regions = ["all"]
type = "velocity"
value = [1.0, 0.5]
"#;
        let mut worst = std::collections::BTreeMap::new();
        for (continuity, steps) in [("current", 10), ("conservative", 10), ("conservative", 20)] {
            let s = scene(
                text,
                &[
                    ("fluid.mesh.shape", shape),
                    ("fluid.newton.rtol", "1e-13"),
                    ("fluid.newton.utol", "1e-14"),
                    ("fluid.ale_continuity", &format!("\"{continuity}\"")),
                ],
            );
            let mut f = FluidSolver::new(&s).unwrap();
            let x0 = f.mesh.nodes.clone();
            let dt = 0.5 / steps as f64;
            for step in 1..=steps {
                let t = step as f64 * dt;
                let pi = std::f64::consts::PI;
                // two independent bumps: the cells' areas are quadratic in the motion
                let nodes: Vec<[f64; 3]> = x0
                    .iter()
                    .map(|x| {
                        let b = (pi * x[0]).sin() * (pi * x[1]).sin();
                        let c = (2.0 * pi * x[0]).sin() * (pi * x[1]).sin();
                        [
                            x[0] + 0.1 * b * (5.0 * t).sin(),
                            x[1] + 0.1 * c * (3.0 * t).sin(),
                            0.0,
                        ]
                    })
                    .collect();
                f.move_mesh(&nodes, dt).unwrap();
                f.step(dt).unwrap();
            }
            let nv = f.dm.num_vnodes();
            let e = (0..nv)
                .map(|n| (f.u[2 * n] - 1.0).abs().max((f.u[2 * n + 1] - 0.5).abs()))
                .fold(0.0, f64::max);
            worst.insert((continuity, steps), e);
        }
        let order = (worst[&("conservative", 10)] / worst[&("conservative", 20)]).log2();
        println!("uniform flow {shape} on a moving mesh: max velocity error {worst:?}; conservative continuity: order {order:.2}");
        assert!(worst[&("current", 10)] < 1e-12, "{worst:?}");
        assert!(worst[&("conservative", 10)] > 1e-8, "{worst:?}");
        assert!(order > 0.8, "{worst:?}");
    }
}

/// A coupling iteration's motion is undone by the rollback: after a solve on a moved mesh
/// with a moving wall, rolling back and solving again without a new motion gives the
/// solution of the unmoved step; a second motion after a rollback replaces the first.
#[test]
fn a_rollback_undoes_the_interface_motion() {
    let text = r#"
[scene]
name = "rollback"
dim = 2
t_end = 0.1
steps = 2
[fluid]
density = 1.0
viscosity = { eta0 = 0.1 }
mesh = { generator = "box", shape = "quad", cells = 3 }
newton = { rtol = 1e-13, utol = 1e-14 }
[[fluid.boundary]]
regions = ["ymax"]
type = "velocity"
value = [1.0, 0.0]
[[fluid.boundary]]
regions = ["xmin", "xmax", "ymin"]
type = "velocity"
value = "zero"
"#;
    let s = scene(text, &[]);
    let (dt, t) = (0.05, 0.05);
    let reference = {
        let mut f = FluidSolver::new(&s).unwrap();
        f.begin_step(t, dt).unwrap();
        f.solve().unwrap();
        f.u.clone()
    };
    let mut f = FluidSolver::new(&s).unwrap();
    let x0 = f.mesh.nodes.clone();
    let moved = |a: f64| -> Vec<[f64; 3]> {
        x0.iter()
            .map(|x| {
                [
                    x[0],
                    x[1] + a * x[1] * (1.0 - x[1]) * (3.0 * x[0]).sin(),
                    0.0,
                ]
            })
            .collect()
    };
    let iface = fem::interface::Interface::new(&f.mesh, &f.dm, "ymin").unwrap();
    let wall = iface.extend(&vec![[0.3, 0.0, 0.0]; iface.len()]);
    f.begin_step(t, dt).unwrap();
    f.set_interface_motion(&moved(0.2), fluid::solver::Wall::Given(wall.clone()), dt)
        .unwrap();
    f.solve().unwrap();
    let first = f.u.clone();
    // rolled back, no new motion: the unmoved step
    f.rollback();
    f.solve().unwrap();
    let diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let back = diff(&f.u, &reference);
    assert_eq!(f.mesh.nodes, x0);
    // a motion after the rollback: the same as the first time
    f.rollback();
    f.set_interface_motion(&moved(0.2), fluid::solver::Wall::Given(wall), dt)
        .unwrap();
    f.solve().unwrap();
    let again = diff(&f.u, &first);
    println!(
        "rollback: back at the unmoved solution to {back:.2e}, the motion repeated to {again:.2e} (the moved step differs by {:.2e})",
        diff(&first, &reference)
    );
    assert!(back < 1e-10 && again < 1e-10, "{back} {again}");
    assert!(diff(&first, &reference) > 1e-2);
}

const POISEUILLE: &str = include_str!("../../runs/poiseuille.toml");

/// Steady Poiseuille flow with a fully developed outflow (tangential velocity zero,
/// normal stress −p): exact to round-off, pressure level included, with convection.
#[test]
fn steady_poiseuille_is_exact() {
    // the outflow as "tangential_velocity", or as the y component only; the inflow peak
    // also through a flow curve a(t) (a(1) = 1 at the steady step t = 1)
    let variants: [(&str, Vec<(&str, &str)>); 3] = [
        ("tangential", vec![]),
        ("component", vec![("fluid.boundary.2.type", "\"velocity\"")]),
        ("flow curve", vec![]),
    ];
    for (shape, (label, _)) in ["quad", "tri", "quad"].into_iter().zip(variants) {
        let mut text = POISEUILLE.to_string();
        if label == "component" {
            text = text.replace(
                "type = \"tangential_velocity\"\nvalue = \"zero\"",
                "type = \"velocity\"\nvalue = [0.0, 0.0]\ncomponents = [1]",
            );
            assert!(text.contains("components = [1]"));
        }
        if label == "flow curve" {
            text = text.replace(
                "radius = 0.5 }",
                "radius = 0.5, curve = [[0.0, 0.0], [2.0, 2.0]] }",
            );
            assert!(text.contains("curve"));
        }
        let s = scene(&text, &[("fluid.mesh.shape", &format!("\"{shape}\""))]);
        let mut f = FluidSolver::new(&s).unwrap();
        f.step(1.0).unwrap();
        let mu = 0.1;
        // u = 1 − (y − 1/2)²/(1/4), dp/dx = μ u'' = −8μ, p(1) = 2
        let mut worst: f64 = 0.0;
        for (n, x) in f.dm.vnode_coords.iter().enumerate() {
            let ue = 1.0 - (x[1] - 0.5).powi(2) / 0.25;
            worst = worst.max((f.u[2 * n] - ue).abs()).max(f.u[2 * n + 1].abs());
        }
        let mut pworst: f64 = 0.0;
        for c in 0..f.mesh.num_cells() {
            let cen = f
                .mesh
                .cell_nodes(c)
                .iter()
                .take(f.mesh.shape.num_vertices())
                .fold([0.0; 3], |a, &n| {
                    let p = f.mesh.nodes[n];
                    [a[0] + p[0], a[1] + p[1], 0.0]
                });
            let k = f.mesh.shape.num_vertices() as f64;
            let xc = cen[0] / k;
            let pe = 2.0 + 8.0 * mu * (1.0 - xc);
            pworst = pworst.max((f.u[f.dm.pressure_dof(c, 0)] - pe).abs());
        }
        println!(
            "poiseuille {shape}: max velocity error {worst:.2e}, max pressure error {pworst:.2e}"
        );
        assert!(
            worst < 1e-10 && pworst < 1e-9,
            "{shape}: {worst:.2e} {pworst:.2e}"
        );
    }
}

/// An artificial viscosity (`[[fluid.artificial_viscosity]]`, paper section 5.3) in the
/// lower half of the channel: pressure-driven two-layer flow, `(η(y) u')' = dp/dx` with
/// `η = η₀ + η_a` below `y = 1/2` and `η₀` above — shear stress `η u' = G y + c` linear
/// and continuous, `u` piecewise quadratic with its kink on the mesh line `y = 1/2`: exact
/// in the discrete spaces, so the errors are round-off (quadrilaterals and triangles).
/// A box without a cell, a bad box or viscosity, and a `while_closed` without an
/// immersed body are named.
#[test]
fn artificial_viscosity_gives_two_layer_poiseuille_flow_exactly() {
    let ends = "[[fluid.boundary]]\nregions = [\"xmin\"]\ntype = \"tangential_velocity\"\nvalue = \"zero\"\n\n[[fluid.boundary]]\nregions = [\"xmin\"]\ntype = \"traction\"\nvalue = { pressure = 2.8 }\n";
    let base = POISEUILLE.replace(
        "[[fluid.boundary]]\nregions = [\"xmin\"]\ntype = \"velocity\"\nvalue = { parabolic = 1.0, direction = [1.0, 0.0, 0.0], centre = [0.0, 0.5, 0.5], radius = 0.5 }\n",
        ends,
    );
    assert!(base.contains("pressure = 2.8"));
    let text = format!(
        "{base}\n[[fluid.artificial_viscosity]]\neta = 0.3\nbox = [-1.0, 2.0, -1.0, 0.5]\n"
    );
    let (eta0, eta1, h, g) = (0.1, 0.4, 0.5, -0.8);
    // u(1) = 0 fixes c
    let c = -(g * h * h / (2.0 * eta1) + g * (1.0 - h * h) / (2.0 * eta0))
        / (h / eta1 + (1.0 - h) / eta0);
    let exact = |y: f64| {
        if y <= h {
            (g * y * y / 2.0 + c * y) / eta1
        } else {
            (g * h * h / 2.0 + c * h) / eta1 + (g * (y * y - h * h) / 2.0 + c * (y - h)) / eta0
        }
    };
    for shape in ["quad", "tri"] {
        let s = scene(
            &text,
            &[
                ("fluid.mesh.shape", &format!("\"{shape}\"")),
                ("fluid.mesh.cells", "4"),
                ("fluid.newton.rtol", "1e-14"),
            ],
        );
        let mut f = FluidSolver::new(&s).unwrap();
        f.step(1.0).unwrap();
        let (mut worst, mut peak) = (0.0f64, 0.0f64);
        for (n, x) in f.dm.vnode_coords.iter().enumerate() {
            worst = worst
                .max((f.u[2 * n] - exact(x[1])).abs())
                .max(f.u[2 * n + 1].abs());
            peak = peak.max(exact(x[1]).abs());
        }
        // without it: the one-layer profile, farther off than the layers' difference
        let plain = FluidSolver::new(&scene(
            &base,
            &[
                ("fluid.mesh.shape", &format!("\"{shape}\"")),
                ("fluid.mesh.cells", "4"),
            ],
        ))
        .and_then(|mut f| {
            f.step(1.0)?;
            Ok(f)
        })
        .unwrap();
        let off = plain
            .dm
            .vnode_coords
            .iter()
            .enumerate()
            .fold(0.0f64, |a, (n, x)| {
                a.max((plain.u[2 * n] - exact(x[1])).abs())
            });
        println!(
            "two-layer poiseuille {shape}: largest velocity error {worst:.2e} of peak {peak:.4}; one layer off by {off:.3}"
        );
        assert!(worst < 1e-10 * peak, "{shape}: {worst:.2e}");
        assert!(off > 0.1 * peak, "{shape}: {off}");
    }
    let bad = |box_: &str, eta: &str| {
        let t = format!("{base}\n[[fluid.artificial_viscosity]]\neta = {eta}\nbox = {box_}\n");
        Scene::parse(&t, "test.toml", &[])
            .and_then(|s| FluidSolver::new(&s).map(|_| ()))
            .unwrap_err()
            .0
    };
    let e = bad("[2.0, 3.0, 0.0, 1.0]", "0.1");
    assert!(
        e.contains("fluid.artificial_viscosity[0].box") && e.contains("no cell"),
        "{e}"
    );
    let e = bad("[0.0, 1.0, 0.0]", "0.1");
    assert!(e.contains("box") && e.contains("4 numbers"), "{e}");
    let e = bad("[1.0, 0.0, 0.0, 1.0]", "0.1");
    assert!(e.contains("min < max"), "{e}");
    let e = bad("[0.0, 1.0, 0.0, 1.0]", "-1.0");
    assert!(e.contains("eta = -1") && e.contains("> 0"), "{e}");
    // waiting for a valve in a run without one
    let t = format!(
        "{base}\n[[fluid.artificial_viscosity]]\neta = 0.1\nbox = [0.0, 1.0, 0.0, 1.0]\nwhile_closed = \"valve\"\n"
    );
    let e = run(&scene(&t, &[]), None).unwrap_err().0;
    assert!(
        e.contains("while_closed = \"valve\"") && e.contains("fictitious-domain"),
        "{e}"
    );
}

/// Newton does not depend on the units: steady Poiseuille flow with density, viscosity
/// and pressure scaled by κ = 10⁻⁹ … 10⁹ (the same velocity, the pressure times κ) takes
/// the same Newton iterations and is exact alike, with the symmetric and the Jacobian
/// corrections. Before (measured): the Jacobian corrections stopped after one iteration
/// at κ = 10⁻⁹ (velocity error 2.4e-2: the absolute `atol = 1e-12`), 4.4e-3 at 10⁻⁷,
/// 4.7e-8 at 10⁻³ (the unit-free continuity rows ∫ q div v set the reference); the
/// symmetric ones failed with a zero pivot at κ ≤ 10⁻⁷ (the LDLᵀ's regularization
/// relative to its largest entry) and gave 1.2e-8 at 10⁻³, 5.4e-10 at 10⁹. Now the
/// continuity rows are weighted by η/h, the floor is the round-off of the assembled
/// residual (no absolute default), and the LDLᵀ factors the equilibrated matrix.
#[test]
fn newton_convergence_is_independent_of_the_units() {
    let mut iterations = Vec::new();
    for (matrix, kappa) in ["symmetric", "jacobian"]
        .into_iter()
        .flat_map(|m| [1e-9, 1e-3, 1.0, 1e9].map(|k| (m, k)))
    {
        let k = |v: f64| format!("{:e}", v * kappa);
        let s = scene(
            POISEUILLE,
            &[
                ("fluid.density", &k(1.0)),
                ("fluid.viscosity.eta0", &k(0.1)),
                ("fluid.boundary[3].value.pressure", &k(2.0)),
                ("fluid.newton.matrix", &format!("{matrix:?}")),
            ],
        );
        let mut f = FluidSolver::new(&s).unwrap();
        let its = f.step(1.0).unwrap();
        let mut worst: f64 = 0.0;
        for (n, x) in f.dm.vnode_coords.iter().enumerate() {
            let ue = 1.0 - (x[1] - 0.5).powi(2) / 0.25;
            worst = worst.max((f.u[2 * n] - ue).abs()).max(f.u[2 * n + 1].abs());
        }
        let c = 0;
        let xc = (0..f.mesh.shape.num_vertices())
            .map(|i| f.mesh.nodes[f.mesh.cell_nodes(c)[i]][0])
            .sum::<f64>()
            / f.mesh.shape.num_vertices() as f64;
        let pe = kappa * (2.0 + 0.8 * (1.0 - xc));
        let perr = (f.u[f.dm.pressure_dof(c, 0)] - pe).abs() / pe;
        println!("poiseuille, {matrix} corrections, κ = {kappa:e}: {its} Newton iterations, velocity error {worst:.2e}, relative pressure error {perr:.2e}");
        assert!(
            worst < 1e-10 && perr < 1e-9,
            "{matrix}, κ = {kappa:e}: {worst:.2e} {perr:.2e}"
        );
        iterations.push((matrix, its));
    }
    for m in ["symmetric", "jacobian"] {
        let its: Vec<usize> = iterations
            .iter()
            .filter(|(x, _)| *x == m)
            .map(|(_, i)| *i)
            .collect();
        assert!(its.iter().all(|&i| i == its[0]), "{m}: {its:?}");
    }
}

/// `[fluid.history]` on steady Poiseuille flow (exact in the discrete space): flow rates
/// ∓2/3 through inlet and outlet, mean pressures 2 + 8μ = 2.8 and 2, unit areas and
/// volume, a probe at the centre (p = 2.4, u = 1), and the consistent forces of the fluid
/// on the bottom wall and the outlet, and the wall's moment about the origin. With 3 quadratic cells along a side a boundary's
/// corner node has the 1D Simpson weight h/6 = 1/18 of each of its two facets, so the
/// wall carries a share of the inflow and outflow pressures (2.8 − 2)/18 against its
/// shear μ u'(0) = 0.4, the outlet a share of both walls' shear; the wall's normal force
/// is −∫p dx = −2.4 (the inlet's and outlet's shear shares at its corners cancel).
#[test]
fn history_gives_poiseuille_flow_pressure_area_and_forces() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let out = root.join(format!(
        "target/test-scratch/fluid-history-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    let text = format!(
        "{POISEUILLE}\n[fluid.history]\nboundaries = [\"xmin\", \"xmax\", \"ymin\"]\nprobes = [[0.5, 0.5, 0.0], [0.49, 0.02, 0.0]]\n"
    );
    let s = scene(&text, &[]);
    let summary = run(&s, Some(&out)).unwrap();
    let read = |file: &str| {
        let t = std::fs::read_to_string(out.join(file)).unwrap();
        let mut lines = t.lines();
        let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 1, "{file}: one steady step");
        move |col: &str| rows[0][header.iter().position(|h| h == col).unwrap()]
    };
    let b = read("boundaries.csv");
    let p = read("probes.csv");
    let (mu, w) = (0.1, 1.0 / 18.0);
    let expected = [
        ("volume", b("volume"), 1.0),
        ("xmin.flow", b("xmin.flow"), -2.0 / 3.0),
        ("xmax.flow", b("xmax.flow"), 2.0 / 3.0),
        ("ymin.flow", b("ymin.flow"), 0.0),
        ("xmin.pressure", b("xmin.pressure"), 2.0 + 8.0 * mu),
        ("xmax.pressure", b("xmax.pressure"), 2.0),
        ("xmin.area", b("xmin.area"), 1.0),
        ("ymin.area", b("ymin.area"), 1.0),
        ("ymin.fx", b("ymin.fx"), 4.0 * mu - (2.8 - 2.0) * w),
        ("ymin.fy", b("ymin.fy"), -2.4),
        ("xmax.fx", b("xmax.fx"), 2.0 + 2.0 * 4.0 * mu * w),
        ("xmax.fy", b("xmax.fy"), 0.0),
        // the moment about the origin: the wall's −∫ x p dx and, at its corner (1, 0),
        // the outlet's shear share −μ u'(0) w
        (
            "ymin.mz",
            b("ymin.mz"),
            -(1.0 + 8.0 * mu / 6.0) - 4.0 * mu * w,
        ),
        ("ymin.mx", b("ymin.mx"), 0.0),
        ("0.p", p("0.p"), 2.4),
        ("0.vx", p("0.vx"), 1.0),
        ("0.x", p("0.x"), 0.5),
        // the second probe snaps to the node (1/2, 0) on the wall
        ("1.y", p("1.y"), 0.0),
        ("1.vx", p("1.vx"), 0.0),
    ];
    for (name, got, want) in expected {
        println!("history {name}: {got:.12} (exact {want:.12})");
        assert!((got - want).abs() < 1e-9, "{name}: {got} against {want}");
    }
    assert_eq!(summary.probes.len(), 2);
    assert!(
        (summary.probes[1].distance - (0.01f64.powi(2) + 0.02f64.powi(2)).sqrt()).abs() < 1e-12
    );
    // a region that does not exist is named
    let bad = text.replace("\"ymin\"]", "\"ymim\"]");
    let e = FluidSolver::new(&scene(&bad, &[]))
        .and_then(|_| run(&scene(&bad, &[]), None))
        .err()
        .unwrap()
        .0;
    assert!(
        e.contains("fluid.history.boundaries") && e.contains("ymim"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// The wall shear stress of Poiseuille flow in the pipe (the O-grid lumen, curved
/// hexahedra): μ du/dr = 2μU/a = 0.2 along +z at every wall node (the consistent force
/// inside the wall, the projected gradient traction on its edges with the inflow, the
/// outflow and the symmetry planes), converging under refinement; in the VTU as
/// `wall_shear_stress`; refused on tetrahedra.
#[test]
fn wall_shear_stress_is_poiseuilles() {
    let text = include_str!("../../runs/pipe-poiseuille.toml");
    let mut errs = Vec::new();
    for n in [1, 2] {
        let cells = format!("[{n}, {n}, {}]", 2 * n);
        let s = scene(
            text,
            &[
                ("fluid.mesh.cells", &cells),
                ("fluid.history.wall_shear_stress", "[\"wall\"]"),
            ],
        );
        let mut f = FluidSolver::new(&s).unwrap();
        f.step(1.0).unwrap();
        let wss = f.wall_shear_stress("wall").unwrap();
        let mut worst: f64 = 0.0;
        let mut count = 0;
        for (_, t) in &wss {
            count += 1;
            worst = worst
                .max((t[2] - 0.2).abs() / 0.2)
                .max(t[0].hypot(t[1]) / 0.2);
        }
        println!(
            "pipe poiseuille, O-grid {n}: wall shear stress at all {count} wall nodes within {worst:.3e} of 2 mu U / a = 0.2"
        );
        errs.push(worst);
        if n == 2 {
            let dir = std::env::temp_dir().join(format!("fluid-wss-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("wss.vtu");
            f.write_vtu(&fem::io::Frame::new(&path)).unwrap();
            let vtu = std::fs::read_to_string(&path).unwrap();
            assert!(vtu.contains("Name=\"wall_shear_stress\""));
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    assert!(errs[1] < 0.02 && errs[1] < errs[0] / 2.0, "{errs:?}");
    let tet = scene(
        text,
        &[
            ("fluid.mesh.shape", "\"tet\""),
            ("fluid.history.wall_shear_stress", "[\"wall\"]"),
        ],
    );
    let e = run(&tet, None).err().unwrap().0;
    assert!(
        e.contains("fluid.history.wall_shear_stress") && e.contains("not on tetrahedra"),
        "{e}"
    );
}

/// The VTU keeps the discrete solution: from its point velocity, cell pressure, pressure
/// gradient and centre, and (simplices) the velocity's bubble values, the velocity and
/// pressure at every quadrature point of every cell are the solver's, to round-off
/// (Taylor–Green after 5 steps: convection, a pressure gradient in every cell; triangles
/// and quadrilaterals).
#[test]
fn the_vtu_keeps_the_discrete_velocity_and_pressure() {
    for shape in ["tri", "quad"] {
        let s = scene(
            TAYLOR_GREEN,
            &[
                ("fluid.mesh.shape", &format!("\"{shape}\"")),
                ("scene.steps", "5"),
                ("scene.t_end", "0.1"),
            ],
        );
        let mut f = FluidSolver::new(&s).unwrap();
        for _ in 0..5 {
            f.step(0.02).unwrap();
        }
        let dir =
            std::env::temp_dir().join(format!("fluid-vtu-exact-{shape}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.vtu");
        f.write_vtu(&fem::io::Frame::new(&path)).unwrap();
        let point = fem::io::vtu::read_point_data(&path).unwrap();
        let cell = fem::io::vtu::read_cell_data(&path).unwrap();
        let (dm, mut cv) = fem::verify::cell_values(&f.mesh, 0);
        let ng = f.mesh.shape.num_nodes();
        let nb = dm.nodes_per_cell - ng;
        let (mut eu, mut ep, mut scale) = (0.0f64, 0.0f64, 0.0f64);
        for c in 0..f.mesh.num_cells() {
            cv.reinit(&f.mesh, c).unwrap();
            let vn = dm.cell_vnodes(c);
            for q in 0..cv.nq() {
                // the solver's values
                let mut u = [0.0; 2];
                let mut uv = [0.0; 2];
                for (i, &n) in vn.iter().enumerate() {
                    for k in 0..2 {
                        u[k] += cv.phi(q, i) * f.u[2 * n + k];
                        // from the file: mesh nodes' point data, bubbles' cell data
                        let v = if i < ng {
                            point["velocity"][3 * f.mesh.cell_nodes(c)[i] + k]
                        } else {
                            cell["velocity_bubbles"][c * 3 * nb + 3 * (i - ng) + k]
                        };
                        uv[k] += cv.phi(q, i) * v;
                    }
                }
                let p: f64 = (0..3)
                    .map(|k| cv.psi[q * 3 + k] * f.u[dm.pressure_dof(c, k)])
                    .sum();
                let x = cv.x[q];
                let pv = cell["pressure"][c]
                    + (0..2)
                        .map(|a| {
                            cell["pressure_gradient"][3 * c + a]
                                * (x[a] - cell["pressure_centre"][3 * c + a])
                        })
                        .sum::<f64>();
                eu = eu.max((u[0] - uv[0]).abs()).max((u[1] - uv[1]).abs());
                ep = ep.max((p - pv).abs());
                scale = scale.max(u[0].abs()).max(p.abs());
            }
        }
        println!("{shape}: the VTU's velocity within {eu:.1e}, pressure within {ep:.1e} of the solver's (scale {scale:.2})");
        assert!(
            eu < 1e-12 * scale.max(1.0) && ep < 1e-12 * scale.max(1.0),
            "{eu:e} {ep:e}"
        );
        assert_eq!(cell.contains_key("velocity_bubbles"), shape == "tri");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Time-averaged wall shear stress and oscillatory shear index over one period of
/// Womersley flow between plates (runs/womersley.toml, BDF2, 80 steps): at every wall
/// node TAWSS and OSI against those of the exact wall shear stress `μ ∂u/∂y` sampled at
/// the same steps (the exact OSI is ½, a purely oscillating shear, up to the
/// sampling); then the same window over a steady Poiseuille flow: OSI 0 and TAWSS the
/// steady shear. Written to `wss-average.vtu` and summarised in summary.json.
#[test]
fn tawss_and_osi_of_womersley_and_poiseuille_flow() {
    let text = include_str!("../../runs/womersley.toml");
    let steps = 80;
    let s = scene(
        text,
        &[
            ("fluid.time_scheme", "\"bdf2\""),
            ("scene.steps", &steps.to_string()),
            ("fluid.history.wall_shear_stress", "[\"ymin\", \"ymax\"]"),
            ("fluid.history.wss_average", "[0.0, 1.0]"),
        ],
    );
    let dir = std::env::temp_dir().join(format!("fluid-tawss-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let sum = run(&s, Some(&dir)).unwrap();
    let w = sum.wss_average.expect("the window is over");
    // the exact wall shear stress at the walls, sampled at the steps
    let ex = fluid::exact::Womersley {
        amplitude: 1.0,
        omega: 2.0 * std::f64::consts::PI,
        centre: 0.5,
        half_width: 0.5,
        nu: 0.1,
        rho: 1.0,
    };
    let (mu, dt, d) = (0.1, 1.0 / steps as f64, 1e-5);
    let tau = |t: f64| {
        mu * (ex.velocity([0.5, d, 0.0], t)[0] - ex.velocity([0.5, -d, 0.0], t)[0]) / (2.0 * d)
    };
    let (mut net, mut mag) = (0.0, 0.0);
    for k in 1..=steps {
        let v = tau(k as f64 * dt);
        net += v * dt;
        mag += v.abs() * dt;
    }
    let (tawss_e, osi_e) = (mag, 0.5 * (1.0 - net.abs() / mag));
    let vtu = fem::io::vtu::read_point_data(&dir.join("wss-average.vtu")).unwrap();
    let (tawss, osi) = (&vtu["tawss"], &vtu["osi"]);
    let f = FluidSolver::new(&s).unwrap();
    let mut worst: (f64, f64) = (0.0, 0.0);
    let mut walls = 0;
    for (n, x) in f.mesh.nodes.iter().enumerate() {
        if x[1].abs() < 1e-12 || (x[1] - 1.0).abs() < 1e-12 {
            walls += 1;
            worst.0 = worst.0.max((tawss[n] - tawss_e).abs() / tawss_e);
            worst.1 = worst.1.max((osi[n] - osi_e).abs());
        } else {
            assert_eq!((tawss[n], osi[n]), (0.0, 0.0), "off the walls");
        }
    }
    println!(
        "womersley, one period, {steps} BDF2 steps: exact TAWSS {tawss_e:.5e}, OSI {osi_e:.5}; at all {walls} wall nodes TAWSS within {:.2e} (relative), OSI within {:.2e}; summary {w:?}",
        worst.0, worst.1
    );
    assert_eq!(w.steps, steps);
    assert!((w.duration - 1.0).abs() < 1e-12);
    assert!(worst.0 < 2e-2 && worst.1 < 1e-2, "{worst:?}");
    assert!((osi_e - 0.5).abs() < 1e-2, "{osi_e}");
    let _ = std::fs::remove_dir_all(&dir);
    // a window that does not end on a step's end counts the straddling step's part in it
    let odd = scene(
        text,
        &[
            ("fluid.time_scheme", "\"bdf2\""),
            ("scene.steps", &steps.to_string()),
            ("fluid.history.wall_shear_stress", "[\"ymin\", \"ymax\"]"),
            ("fluid.history.wss_average", "[0.003, 0.995]"),
        ],
    );
    let w = run(&odd, None)
        .unwrap()
        .wss_average
        .expect("the window is over");
    assert!((w.duration - 0.992).abs() < 1e-12, "{w:?}");
    // steady Poiseuille over the same window: a shear of fixed direction
    let text = include_str!("../../runs/pipe-poiseuille.toml");
    let s = scene(
        text,
        &[
            ("fluid.mesh.cells", "[2, 2, 4]"),
            ("fluid.history.wall_shear_stress", "[\"wall\"]"),
            ("fluid.history.wss_average", "[0.0, 1.0]"),
        ],
    );
    let w = run(&s, None)
        .unwrap()
        .wss_average
        .expect("the window is over");
    println!("pipe poiseuille: {w:?}");
    assert!(w.osi_max < 1e-12, "{w:?}");
    assert!((w.tawss_mean - 0.2).abs() < 0.02 * 0.2, "{w:?}");
    let bad = scene(text, &[("fluid.history.wss_average", "[1.0, 0.5]")]);
    let e = FluidSolver::new(&bad)
        .and_then(|f| fluid::history::History::new(&bad.fluid.history, &f, None).map(|_| ()));
    assert!(e.unwrap_err().0.contains("fluid.history.wss_average"));
}

/// Shear-thinning channel flow driven by a body force G between walls at y = 0, 1:
/// τ(y) = G (1/2 − y) = η(γ̇) γ̇ u'(y); the 1D profile is integrated independently
/// (bisection for γ̇ at each y, Simpson's rule on a fine grid).
#[test]
fn carreau_yasuda_channel_matches_the_1d_profile() {
    use fluid::viscosity::CarreauYasuda;
    let cy = CarreauYasuda {
        eta0: 0.056,
        eta_inf: 0.00345,
        lambda: 3.313,
        a: 2.0,
        n: 0.3568,
    };
    let g = 0.5; // fluid.body_force of the scene
                 // independent 1D profile: u(y) = ∫_0^y γ̇(s) sign ds, symmetric about 1/2
    let shear = |tau: f64| {
        let (mut lo, mut hi) = (0.0f64, 1e6f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if cy.eval(mid).0 * mid < tau {
                lo = mid
            } else {
                hi = mid
            }
        }
        0.5 * (lo + hi)
    };
    let profile = |y: f64| {
        // u(y) = ∫_0^y γ̇(τ(s)) ds for y <= 1/2 (mirror above), Simpson with 2000 panels
        let yy = if y <= 0.5 { y } else { 1.0 - y };
        let m = 2000;
        let h = yy / m as f64;
        let f = |s: f64| shear(g * (0.5 - s));
        let mut sum = f(0.0) + f(yy);
        for i in 1..m {
            sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
        }
        sum * h / 3.0
    };
    let text = include_str!("../../runs/carreau-yasuda-channel.toml");
    let mut errs = Vec::new();
    for cells in ["[2, 8]", "[2, 16]"] {
        let s = scene(text, &[("fluid.mesh.cells", cells)]);
        let mut f = FluidSolver::new(&s).unwrap();
        let its = f.step(1.0).unwrap();
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (n, x) in f.dm.vnode_coords.iter().enumerate() {
            let ue = profile(x[1]);
            num = num.max((f.u[2 * n] - ue).abs());
            den = den.max(ue.abs());
        }
        println!("carreau-yasuda channel {cells}: max |u - u_1d| / max u = {:.3e} ({its} Newton iterations, peak {den:.4})", num / den);
        errs.push(num / den);
    }
    assert!(errs[1] < 2e-3, "fine-mesh error {:.2e}", errs[1]);
    assert!(order(errs[0], errs[1], 2.0) > 2.0, "{errs:?}");
}

#[test]
fn newton_failure_is_a_clear_error() {
    let s = scene(
        BELTRAMI,
        &[
            ("fluid.mesh.cells", "2"),
            ("fluid.newton.max_iterations", "1"),
            ("fluid.newton.rtol", "1e-15"),
            ("fluid.newton.utol", "0.0"),
            ("fluid.newton.atol", "0.0"),
        ],
    );
    let e = run(&s, None).unwrap_err().to_string();
    assert!(
        e.contains("step 1") && e.contains("did not converge") && e.contains("residual history"),
        "{e}"
    );
}

#[test]
fn bad_scene_values_name_the_key() {
    fsi_tests::assert_scene_errors("fluid", |sets| {
        Scene::parse(BELTRAMI, "beltrami.toml", sets)
    });
    // a moving mesh needs a time-dependent flow, a 2D mesh moves in its plane
    let cases = [
        (
            "fluid.time_scheme",
            "\"steady\"",
            "fluid.mesh_motion: a steady flow's mesh has no velocity",
        ),
        (
            "scene.dim",
            "2",
            "fluid.mesh_motion.velocity = [0.1, 0.0, 0.2]: allowed finite, its z component 0 in 2D",
        ),
    ];
    for (key, value, expected) in cases {
        let sets = [
            (
                "fluid.mesh_motion".to_string(),
                "{ velocity = [0.1, 0.0, 0.2] }".to_string(),
            ),
            (key.to_string(), value.to_string()),
        ];
        let e = Scene::parse(BELTRAMI, "beltrami.toml", &sets)
            .unwrap_err()
            .to_string();
        assert!(e.contains(expected), "{key} = {value}: {e}");
    }
}

/// Nothing silently ignored: a misspelled or unknown top-level section, and a `--set`
/// path under no section, are errors naming it and the sections allowed; a process the
/// scene names a command for has a section of its own; an unknown key inside a section
/// is named by the section's reader.
#[test]
fn unknown_sections_and_set_paths_are_refused() {
    let parse = |text: &str, sets: &[(&str, &str)]| {
        let sets: Vec<(String, String)> = sets
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Scene::parse(text, "beltrami.toml", &sets).map(|_| ())
    };
    let e = parse(BELTRAMI, &[("nosuch.key", "1")]).unwrap_err().0;
    assert!(
        e.contains("unknown section [nosuch]") && e.contains("[fluid], [solid], [grid]"),
        "{e}"
    );
    let e = parse(&format!("{BELTRAMI}\n[solver]\ntolerance = 1e-6\n"), &[])
        .unwrap_err()
        .0;
    assert!(e.contains("unknown section [solver]"), "{e}");
    // a second solid is a body of the fictitious domain only: here a misspelt section
    let e = parse(BELTRAMI, &[("solid_seat.stiffness", "1")])
        .unwrap_err()
        .0;
    assert!(e.contains("unknown section [solid_seat]"), "{e}");
    let e = parse(BELTRAMI, &[("fluid.nosuch", "1")]).unwrap_err().0;
    assert!(e.contains("nosuch"), "{e}");
    // a process of the scene's own
    parse(
        &format!("{BELTRAMI}\n[valve]\nangle = 1.0\n"),
        &[("coupling.valve_command", "\"/bin/valve\"")],
    )
    .unwrap();
}

#[test]
fn the_binary_writes_a_summary_and_vtu_and_rejects_bad_input() {
    use std::process::Command;
    let exe = env!("CARGO_BIN_EXE_fluid");
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let out = root.join(format!(
        "target/test-scratch/fluid-bin-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    let r = Command::new(exe)
        .args([
            "run",
            root.join("runs/beltrami.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "fluid.mesh.cells=2",
            "--set",
            "scene.steps=5",
            "--set",
            "scene.t_end=0.005",
            "--set",
            "fluid.output.interval=2",
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    for key in [
        "\"wall_s\"",
        "\"dofs\"",
        "\"steps\": 5",
        "\"newton_iterations\"",
        "\"linear_solve_s\"",
        "\"eps_v\"",
        "\"eps_p\"",
    ] {
        assert!(summary.contains(key), "summary.json lacks {key}: {summary}");
    }
    let pvd = std::fs::read_to_string(out.join("fluid.pvd")).unwrap();
    assert_eq!(
        pvd.matches("<DataSet").count(),
        3,
        "steps 2, 4 and the last: {pvd}"
    );
    assert!(out.join("fluid-00005.vtu").exists());
    let r = Command::new(exe)
        .args([
            "run",
            root.join("runs/beltrami.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "fluid.mesh.shape=\"prism\"",
        ])
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("fluid.mesh.shape") && err.trim().lines().count() == 1,
        "{err}"
    );
}

#[test]
fn study_writes_csv_and_plots() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let out = root.join(format!(
        "target/test-scratch/fluid-study-{}",
        std::process::id()
    ));
    let args = wire::cli::StudyArgs {
        scene: root.join("runs/beltrami.toml"),
        cells: vec![2, 3],
        shapes: vec!["hex".to_string()],
        // the time step swept too: 5 and 10 steps to t = 0.005
        steps: vec![5, 10],
        out: out.clone(),
        sets: vec![("scene.t_end".to_string(), "0.005".to_string())],
        peers: Some(out.with_extension("peers.csv")),
    };
    // another package's runs, on the plots against DOFs and run time (`--peers`)
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    std::fs::write(
        out.with_extension("peers.csv"),
        "package,element,cell,N,dofs,steps,wall_s,eps_v,eps_p\nother,P2-P1,hex,2,400,5,0.5,4e-3,0.3\n",
    )
    .unwrap();
    let rows = fluid::study::study(&args, &[0.0]).unwrap();
    let plot = std::fs::read_to_string(out.join("error_vs_time.svg")).unwrap();
    assert!(
        plot.contains("other P2-P1 hex eps_v"),
        "the peer on the plot"
    );
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[2].summary.steps, 10);
    assert!(rows[1].summary.errors.unwrap().eps_v < rows[0].summary.errors.unwrap().eps_v);
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.starts_with("shape,cells,angle_deg,h,dofs"));
    fsi_tests::assert_study_plots(&out);
}

const WOMERSLEY: &str = include_str!("../../runs/womersley.toml");

/// Pulsatile channel flow against the analytic Womersley profile after one period:
/// backward Euler first order, BDF2 second order in time (BDF2 approaches 2 from below:
/// 1.84 between 80 and 160 steps, 1.92 between 160 and 320 on 48 cells across; the
/// spatial error of 16 cells across, 5e-5, would hide it, hence 32 cells).
#[test]
fn womersley_time_orders() {
    for (scheme, expect, steps) in [
        ("\"backward_euler\"", 1.0, ["20", "40", "80"]),
        ("\"bdf2\"", 2.0, ["40", "80", "160"]),
    ] {
        let mut e = Vec::new();
        for st in steps {
            let s = scene(
                WOMERSLEY,
                &[
                    ("fluid.time_scheme", scheme),
                    ("scene.steps", st),
                    ("fluid.mesh.cells", "[2, 32]"),
                ],
            );
            e.push(run(&s, None).unwrap().errors.unwrap().eps_v);
        }
        let (o1, o2) = (order(e[0], e[1], 2.0), order(e[1], e[2], 2.0));
        println!(
            "womersley {scheme} steps {steps:?}: eps_v {:.3e} {:.3e} {:.3e} orders {o1:.2} {o2:.2}",
            e[0], e[1], e[2]
        );
        assert!(
            (o2 - expect).abs() < 0.2,
            "{scheme}: time order {o2:.2}, expected {expect}"
        );
    }
}

/// Steady Poiseuille flow in the pipe on the O-grid lumen (curved hexahedra): the nodal
/// velocity error against u_z = 1 − r² and the pressure error against 4μ(L − z) converge
/// as the mesh is refined (the parabola is not in the isoparametric space exactly).
#[test]
fn pipe_poiseuille_on_the_o_grid_lumen_converges() {
    let text = include_str!("../../runs/pipe-poiseuille.toml");
    let mut errs = Vec::new();
    for n in [1, 2] {
        let cells = format!("[{n}, {n}, {n}]");
        let s = scene(text, &[("fluid.mesh.cells", &cells)]);
        let mut f = FluidSolver::new(&s).unwrap();
        f.step(1.0).unwrap();
        let mut worst: f64 = 0.0;
        for (k, x) in f.dm.vnode_coords.iter().enumerate() {
            let ue = 1.0 - x[0] * x[0] - x[1] * x[1];
            worst = worst
                .max((f.u[3 * k + 2] - ue).abs())
                .max(f.u[3 * k].abs())
                .max(f.u[3 * k + 1].abs());
        }
        let mut pworst: f64 = 0.0;
        for c in 0..f.mesh.num_cells() {
            let nv = f.mesh.shape.num_vertices();
            let z = f.mesh.cell_nodes(c)[..nv]
                .iter()
                .map(|&i| f.mesh.nodes[i][2])
                .sum::<f64>()
                / nv as f64;
            pworst = pworst.max((f.u[f.dm.pressure_dof(c, 0)] - 0.4 * (2.0 - z)).abs());
        }
        println!(
            "pipe poiseuille, O-grid {n}: {} DOFs, max velocity error {worst:.3e}, max pressure error {pworst:.3e}",
            f.dm.num_dofs()
        );
        // the fluid's force on the wall: axial drag πμUL of the quarter pipe (μ = 0.1, U = 1,
        // L = 2), uniform along z. The wall nodes on the inflow edge also carry the
        // inflow's reaction, so they are left out; with quadratic elements of n cells
        // along z they hold the Simpson weight 1/(6n) of a uniform load
        let (nodes, forces) = f.boundary_forces("wall").unwrap();
        let fz: f64 = nodes
            .iter()
            .zip(&forces)
            .filter(|(&n, _)| f.dm.vnode_coords[n][2] > 1e-9)
            .map(|(_, fo)| fo[2])
            .sum();
        let drag = std::f64::consts::PI * 0.1 * 2.0 * (1.0 - 1.0 / (6.0 * n as f64));
        println!(
            "pipe poiseuille, O-grid {n}: wall drag off the inflow edge {fz:.6} (exact {drag:.6})"
        );
        errs.push((worst, pworst, (fz - drag).abs() / drag));
    }
    assert!(errs[1].2 < 1e-4 && errs[1].2 < errs[0].2 / 4.0, "{errs:?}");
    assert!(errs[1].0 < 5e-4 && errs[1].0 < errs[0].0 / 6.0, "{errs:?}");
    assert!(errs[1].1 < errs[0].1 / 6.0, "{errs:?}");
}

/// The wall forces a process hands over at the exchange (geometry) nodes of its
/// interface keep the total of all the wall's velocity nodes: on P2+ tetrahedra the face
/// bubbles' share (which a transfer at the geometry nodes alone drops) is condensed onto
/// the geometry nodes, not lost.
#[test]
fn interface_forces_keep_the_wall_total_with_the_face_bubbles() {
    use fem::interface::{total, Interface};
    let text = include_str!("../../runs/pipe-poiseuille.toml");
    for shape in ["tet", "hex"] {
        let s = scene(
            text,
            &[
                ("fluid.mesh.shape", &format!("\"{shape}\"")),
                ("fluid.mesh.cells", "[1, 1, 1]"),
            ],
        );
        let mut f = FluidSolver::new(&s).unwrap();
        f.step(1.0).unwrap();
        let iface = Interface::new(&f.mesh, &f.dm, "wall").unwrap();
        let handed = total(&f.interface_forces(&iface).unwrap());
        let (nodes, forces) = f.boundary_forces("wall").unwrap();
        let all = total(&forces);
        let geometry: Vec<[f64; 3]> = nodes
            .iter()
            .zip(&forces)
            .filter(|(&n, _)| n < f.dm.num_mesh_nodes)
            .map(|(_, fo)| *fo)
            .collect();
        let geometry = total(&geometry);
        let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let err = norm([0, 1, 2].map(|a| handed[a] - all[a])) / norm(all);
        let dropped = norm([0, 1, 2].map(|a| geometry[a] - all[a])) / norm(all);
        println!(
            "{shape} wall: {} exchange nodes of {} velocity nodes; total force {all:.6?}, handed over {err:.1e} off; the geometry nodes alone {dropped:.1e} off",
            iface.len(),
            nodes.len()
        );
        assert!(err < 1e-13, "{shape}: {err:e}");
        if shape == "tet" {
            assert!(dropped > 1e-3, "{shape}: {dropped:e}");
        }
    }
}

/// The fluid's step interface: a step rolled back and solved again gives the same
/// solution (to the Newton tolerance: the factorization is reused); one Newton iteration at a time (the Jacobian factored and kept) converges to
/// the exact Poiseuille flow; the response to a load direction (`K⁻¹ d`, what the
/// multiplier solve asks for) matches the finite difference of the solution under that
/// load.
#[test]
fn newton_one_iteration_at_a_time_rollback_and_the_response_to_a_load() {
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for shape in ["quad", "tri"] {
        let s = scene(POISEUILLE, &[("fluid.mesh.shape", &format!("\"{shape}\""))]);
        let mut f = FluidSolver::new(&s).unwrap();
        f.begin_step(1.0, 1.0).unwrap();
        f.solve().unwrap();
        let solved = f.u.clone();
        f.rollback();
        f.solve().unwrap();
        // the factorizations the first solve left are reused (modified Newton): the same
        // solution to the Newton tolerance, not bit for bit
        let diff: Vec<f64> = f.u.iter().zip(&solved).map(|(a, b)| a - b).collect();
        assert!(
            norm(&diff) < 1e-9 * norm(&solved),
            "{shape}: the repeated solve"
        );
        f.rollback();
        let mut norms = Vec::new();
        for _ in 0..6 {
            norms.push(f.newton_iteration().unwrap());
        }
        let mut worst: f64 = 0.0;
        for (n, x) in f.dm.vnode_coords.iter().enumerate() {
            let ue = 1.0 - (x[1] - 0.5).powi(2) / 0.25;
            worst = worst.max((f.u[2 * n] - ue).abs()).max(f.u[2 * n + 1].abs());
        }
        println!(
            "{shape}: residual norms one iteration at a time {norms:?}; velocity error {worst:.1e}"
        );
        assert!(worst < 1e-10, "{shape}: {worst:e}");
        // the inflow's exchange nodes carry the parabola
        let inflow = fem::interface::Interface::new(&f.mesh, &f.dm, "xmin").unwrap();
        for (k, v) in inflow.nodes.iter().zip(f.interface_velocity(&inflow)) {
            let y = f.mesh.nodes[*k][1];
            assert!((v[0] - (1.0 - (y - 0.5).powi(2) / 0.25)).abs() < 1e-12 && v[1].abs() < 1e-12);
        }
        // a load on the x components of the interior nodes
        let d: Vec<f64> = (0..f.u.len())
            .map(|i| {
                if i < f.dm.num_velocity_dofs() && i % 2 == 0 {
                    (i as f64 * 0.37).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let x = f.response(&d).unwrap();
        let eps = 1e-6;
        let mut g = FluidSolver::new(&s).unwrap();
        g.set_load(d.iter().map(|v| eps * v).collect()).unwrap();
        g.begin_step(1.0, 1.0).unwrap();
        for _ in 0..6 {
            g.newton_iteration().unwrap();
        }
        let err: Vec<f64> = (0..x.len())
            .map(|i| x[i] - (g.u[i] - f.u[i]) / eps)
            .collect();
        let rel = norm(&err) / norm(&x);
        println!("{shape}: response against the finite difference of the solution {rel:.1e}");
        assert!(rel < 1e-5, "{shape}: {rel:e}");
        assert!(g.set_load(vec![1.0; 3]).unwrap_err().0.contains("DOFs"));
    }
}

/// Fuzzing the fluid's scene reader (issue: hardening, item 8): 3000 mutations of
/// `runs/beltrami.toml` and of `runs/womersley-pipe.toml` are each read or refused with
/// an error, never a panic (the validation runs too: no mesh is built).
#[test]
fn the_fluid_scene_reader_never_panics() {
    for (k, text) in [BELTRAMI, include_str!("../../runs/womersley-pipe.toml")]
        .into_iter()
        .enumerate()
    {
        let inputs = fsi_tests::mutations(text.as_bytes(), 3000, 0x77 + k as u64);
        fsi_tests::assert_never_panics("fluid scene", &inputs, |b| {
            Scene::parse(&String::from_utf8_lossy(b), "s.toml", &[]).is_ok()
        });
    }
}

/// Size guards (issue: hardening, item 4): a run that cannot fit is refused before it
/// allocates, with its estimate and the limit — the Beltrami cube at 100 cells per edge
/// (2.8·10⁷ DOFs; it used to grow at 250 MB/s until the allocation failed) against this
/// machine's memory, and a small one against a `scene.max_memory_gib` set below it.
#[test]
fn runs_that_cannot_fit_are_refused_with_their_estimate() {
    let big = scene(BELTRAMI, &[("fluid.mesh.cells", "100")]);
    let e = FluidSolver::new(&big).err().expect("refused").0;
    assert!(
        e.contains("28361803 DOFs on 1000000 cells") && e.contains("GiB, more than the"),
        "{e}"
    );
    let small = scene(
        BELTRAMI,
        &[("fluid.mesh.cells", "4"), ("scene.max_memory_gib", "0.001")],
    );
    let e = FluidSolver::new(&small).err().expect("refused").0;
    assert!(e.contains("0.0 GiB of scene.max_memory_gib"), "{e}");
    let ok = scene(
        BELTRAMI,
        &[("fluid.mesh.cells", "4"), ("scene.max_memory_gib", "1")],
    );
    assert!(FluidSolver::new(&ok).is_ok());
}

/// Unresolved runs are flagged, not reported as results (issue: hardening, item 5): the
/// Womersley channel at viscosity 1e-5 (Stokes layer 1.8e-3 against cells of 0.06 across
/// the channel; it exited 0 with eps_v 2.3e5) and 1e-6 (it failed with "residual is
/// not finite at DOF 0": cosh(λh) of the exact solution overflowed) run and say
/// `trustworthy: false` with the cause and the remedy; the default scene is trusted.
#[test]
fn unresolved_runs_are_flagged_with_the_cause() {
    let ok = run(&scene(WOMERSLEY, &[]), None).unwrap();
    assert!(
        ok.trustworthy && ok.concerns.is_empty(),
        "{:?}",
        ok.concerns
    );
    for nu in ["1e-5", "1e-6"] {
        let s = run(&scene(WOMERSLEY, &[("fluid.viscosity.eta0", nu)]), None)
            .unwrap_or_else(|e| panic!("viscosity {nu}: {e}"));
        println!(
            "womersley viscosity {nu}: mesh Reynolds {:.3e}, concerns {:?}",
            s.mesh_reynolds, s.concerns
        );
        assert!(!s.trustworthy, "viscosity {nu}");
        assert!(
            s.concerns
                .iter()
                .any(|c| c.contains("Stokes layer") && c.contains("cells of at most")),
            "{:?}",
            s.concerns
        );
        assert!(s.mesh_reynolds > 1e3, "{}", s.mesh_reynolds);
        assert!(s.errors.unwrap().eps_v.is_finite());
    }
}

/// The blow-up check's scale (issue: hardening, item 5): the speed the data can drive
/// (`FluidSolver::data_speed`: prescribed velocities, body force, boundary pressures,
/// each by its inertial and viscous scale) is at or above the largest speed of every
/// kind of scene — velocity-driven (Poiseuille channel at 1.0 of 1.0; Beltrami 3.38 of
/// 3.46), pressure-driven (the pipe's parabolic 1.0 of 1.0; Windkessel outlets 1.50 of
/// 41.5), body-force-driven (Womersley 0.187 of 20, also at viscosity 1e-6, where the
/// wall layer is unresolved) — so the run stops only for growth that is 100 times
/// beyond anything the data explain, and a non-finite velocity always stops it.
#[test]
fn the_blow_up_check_leaves_every_kind_of_scene_alone() {
    let cases: Vec<(&str, Scene)> = vec![
        ("poiseuille", scene(POISEUILLE, &[])),
        ("womersley", scene(WOMERSLEY, &[])),
        (
            "womersley 1e-6",
            scene(WOMERSLEY, &[("fluid.viscosity.eta0", "1e-6")]),
        ),
        (
            "windkessel",
            scene(include_str!("../../runs/windkessel-channel.toml"), &[]),
        ),
        (
            "pipe",
            scene(include_str!("../../runs/pipe-poiseuille.toml"), &[]),
        ),
        (
            "beltrami",
            scene(
                BELTRAMI,
                &[("fluid.mesh.cells", "3"), ("scene.steps", "10")],
            ),
        ),
    ];
    for (name, sc) in cases {
        let s = run(&sc, None).unwrap_or_else(|e| panic!("{name}: {e}"));
        let ratio = s.max_speed / s.data_speed;
        println!(
            "{name}: max speed {:.3e}, data speed {:.3e}, ratio {ratio:.3e}, Courant {:.3e}",
            s.max_speed, s.data_speed, s.courant
        );
        assert!(ratio.is_finite() && ratio <= 1.1, "{name}: {ratio}");
    }
    assert!(fluid::run::blown_up(1.0, 1.0).is_none());
    let e = fluid::run::blown_up(101.0, 1.0).expect("blown up");
    assert!(e.contains("1.010e2 times the 1.000e0"), "{e}");
    assert!(fluid::run::blown_up(f64::NAN, 1.0).is_some());
    assert!(fluid::run::blown_up(f64::INFINITY, 0.0).is_some());
}

/// Output schedules, fields, encodings and the per-step history (issue: long runs,
/// items 3–5): frames by time (`every = 0.2` from `start = 0.25` to `end = 0.85` over
/// 20 steps of 0.05 writes the first steps that reach 0.25, 0.45, 0.65, 0.85, and the
/// last step is not written outside the window), only the chosen `fields`, the PVD
/// listing exactly the files written; the compressed binary frame read back equals the
/// solver's state bit for bit, a single-precision one to float rounding; `history.csv`
/// has one row per step with the Newton iterations the summary counts; bad settings
/// are named.
#[test]
fn output_by_time_with_chosen_fields_and_the_step_history() {
    let root = fsi_tests::workspace_root();
    let out = root.join(format!(
        "target/test-scratch/fluid-schedule-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    let sets = [
        ("scene.steps", "20"),
        (
            "fluid.output",
            r#"{ every = 0.2, start = 0.25, end = 0.85, fields = ["velocity", "pressure_centre"] }"#,
        ),
    ];
    let s = run(&scene(TAYLOR_GREEN, &sets), Some(&out)).unwrap();
    let pvd = std::fs::read_to_string(out.join("fluid.pvd")).unwrap();
    let mut written: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".vtu"))
        .collect();
    written.sort();
    println!("frames {written:?}\n{pvd}");
    assert_eq!(
        written,
        [
            "fluid-00005.vtu",
            "fluid-00009.vtu",
            "fluid-00013.vtu",
            "fluid-00017.vtu"
        ]
    );
    assert_eq!(pvd.matches("<DataSet").count(), written.len());
    for (f, t) in written.iter().zip([0.25, 0.45, 0.65, 0.85]) {
        let line = pvd.lines().find(|l| l.contains(f.as_str())).unwrap();
        let at: f64 = line.split('"').nth(1).unwrap().parse().unwrap();
        assert!((at - t).abs() < 1e-12, "{f} at {at}, not {t}");
    }
    let last = out.join("fluid-00017.vtu");
    let point = fem::io::vtu::read_point_data(&last).unwrap();
    let cell = fem::io::vtu::read_cell_data(&last).unwrap();
    let mut names: Vec<&String> = point.keys().chain(cell.keys()).collect();
    names.sort();
    assert_eq!(names, ["pressure_centre", "velocity"]);
    // history.csv: a row per step
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let mut lines = history.lines();
    assert_eq!(lines.next().unwrap(), fluid::run::STEP_HEADER);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 20);
    let newton: f64 = rows.iter().map(|r| r[3]).sum();
    assert_eq!(newton as usize, s.newton_iterations);
    assert!(
        rows.iter().all(|r| r[5] <= r[4] && r[9] >= 0.0),
        "{history}"
    );
    assert!((rows[19][1] - 1.0).abs() < 1e-12);
    // the encodings: double is exact, single is float rounding, inline base64 or raw
    // appended alike
    let mut solver = FluidSolver::new(&scene(TAYLOR_GREEN, &[])).unwrap();
    solver.step(0.1).unwrap();
    let mut sizes = Vec::new();
    for (format, precision, tolerance) in [
        ("binary", "double", 0.0),
        ("binary", "single", 6e-8),
        ("appended", "double", 0.0),
        ("appended", "single", 6e-8),
    ] {
        let sc = scene(
            TAYLOR_GREEN,
            &[(
                "fluid.output",
                &format!("{{ precision = \"{precision}\", format = \"{format}\" }}"),
            )],
        );
        let dir = out.join(format!("{format}-{precision}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut od = fem::io::OutputDir::create(
            Some(&dir),
            "fluid",
            &sc.fluid.output,
            0,
            &fluid::run::FIELDS,
        )
        .unwrap();
        od.frame((1, 1), 1, 0.1, |f| solver.write_vtu(f)).unwrap();
        let file = dir.join("fluid-00001.vtu");
        sizes.push(std::fs::metadata(&file).unwrap().len());
        // the coordinates exact in double precision, rounded to Float32 in single
        let nodes = fem::io::vtu::read(&file).unwrap().nodes;
        for (a, b) in nodes.iter().zip(&solver.mesh.nodes) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= tolerance * b[k].abs(), "{a:?} {b:?}");
            }
        }
        let v = &fem::io::vtu::read_point_data(&file).unwrap()["velocity"];
        let d = solver.dim;
        let mut worst = 0.0f64;
        for (n, x) in v.chunks(3).enumerate() {
            for c in 0..d {
                let u = solver.u[n * d + c];
                worst = worst.max((x[c] - u).abs() / u.abs().max(1e-300));
            }
        }
        println!("{format} {precision}: largest relative difference {worst:.2e}");
        assert!(worst <= tolerance, "{precision}: {worst}");
    }
    // bytes: binary double, single; appended double, single (no base64: a quarter less)
    println!("frame sizes {sizes:?}");
    assert!(sizes[2] < sizes[0] && sizes[3] < sizes[1] && sizes[1] < sizes[0]);
    // bad settings are named with what is allowed
    for (value, expect) in [
        ("{ every = 0.1, interval = 2 }", "give one"),
        ("{ every = -1.0 }", "every = -1"),
        ("{ start = 0.5, end = 0.2 }", "start = 0.5 after end = 0.2"),
        (
            "{ fields = [\"vorticity\"] }",
            "'vorticity' is not written (allowed: velocity",
        ),
        (
            "{ format = \"hdf5\" }",
            "unknown variant `hdf5`, expected one of `binary`, `ascii`, `appended`",
        ),
    ] {
        let sets = [("fluid.output".to_string(), value.to_string())];
        let e = Scene::parse(TAYLOR_GREEN, "test.toml", &sets)
            .and_then(|sc| run(&sc, Some(&out.join("bad"))))
            .err()
            .unwrap_or_else(|| panic!("{value} accepted"))
            .0;
        assert!(e.contains(expect), "{value}: {e}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

const CAVITY: &str = r#"[{ regions = ["ymax"], type = "velocity", value = [1.0, 0.0] }, { regions = ["xmin", "xmax", "ymin"], type = "velocity", value = "zero" }]"#;

/// Initial conditions from a frame (issue: long runs, item 6): a run started from the
/// frame an earlier run wrote at step 5 on the same mesh (a driven cavity from rest,
/// still developing, backward Euler) reaches that run's step 10 to the Newton tolerance
/// (the restart's
/// first predictor has no history), on quadrilaterals and on triangles (the bubble
/// velocities and the P1 pressure come back from the cell data); a frame of another mesh,
/// one without the fields needed and a missing file are named.
#[test]
fn a_run_starts_from_a_frame_of_an_earlier_run() {
    let root = fsi_tests::workspace_root();
    let out = root.join(format!(
        "target/test-scratch/fluid-initial-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    for shape in ["quad", "tri"] {
        let shape_set = format!("\"{shape}\"");
        // a driven cavity from rest (the lid moves at t = 0): still developing at t = 1
        let base = [
            ("fluid.time_scheme", "\"backward_euler\""),
            ("fluid.mesh.shape", shape_set.as_str()),
            ("fluid.mesh.cells", "4"),
            ("fluid.viscosity.eta0", "0.01"),
            ("fluid.boundary", CAVITY),
        ];
        let mut whole = base.to_vec();
        whole.extend([
            ("scene.t_end", "1.0"),
            ("scene.steps", "10"),
            ("fluid.output.interval", "1"),
        ]);
        let a = out.join(format!("{shape}-whole"));
        run(&scene(POISEUILLE, &whole), Some(&a)).unwrap();
        let frame5 = a.join("fluid-00005.vtu").display().to_string();
        let quoted = format!("\"{frame5}\"");
        let mut rest = base.to_vec();
        rest.extend([
            ("scene.t_end", "0.5"),
            ("scene.steps", "5"),
            ("fluid.initial", quoted.as_str()),
        ]);
        let b = out.join(format!("{shape}-rest"));
        run(&scene(POISEUILLE, &rest), Some(&b)).unwrap();
        let mut worst = 0.0f64;
        for (file, cell) in [
            ("velocity", false),
            ("pressure", true),
            ("velocity_bubbles", true),
        ] {
            let read = |dir: &std::path::Path, f: &str| {
                let path = dir.join(f);
                let data = if cell {
                    fem::io::vtu::read_cell_data(&path).unwrap()
                } else {
                    fem::io::vtu::read_point_data(&path).unwrap()
                };
                data.get(file).cloned()
            };
            let (Some(x), Some(y)) = (read(&a, "fluid-00010.vtu"), read(&b, "fluid-00005.vtu"))
            else {
                assert!(
                    shape == "quad" && file == "velocity_bubbles",
                    "{shape} {file}"
                );
                continue;
            };
            let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (p, q) in x.iter().zip(&y) {
                worst = worst.max((p - q).abs() / scale);
            }
        }
        // (the flow still develops: steps 5 and 10 differ far beyond that)
        let v = |f: &str| fem::io::vtu::read_point_data(&a.join(f)).unwrap()["velocity"].clone();
        let (v5, v10) = (v("fluid-00005.vtu"), v("fluid-00010.vtu"));
        let change = v5
            .iter()
            .zip(&v10)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        println!(
            "{shape}: restarted at step 5, step 10 differs by {worst:.2e} (relative); the flow changed by {change:.2e} from step 5 to 10"
        );
        assert!(worst < 1e-8 && change > 1e-3, "{shape}: {worst} {change}");
        // a frame of another mesh, a frame without the fields, no file
        let mut other = base.to_vec();
        other[2] = ("fluid.mesh.cells", "3");
        other.extend([("scene.t_end", "0.5"), ("fluid.initial", quoted.as_str())]);
        let e = FluidSolver::new(&scene(POISEUILLE, &other))
            .err()
            .unwrap()
            .0;
        assert!(
            e.contains("fluid.initial") && e.contains("same mesh"),
            "{e}"
        );
    }
    let mut only_velocity = vec![
        ("fluid.time_scheme", "\"backward_euler\""),
        ("fluid.mesh.cells", "4"),
        ("scene.t_end", "0.1"),
        ("fluid.output", "{ fields = [\"velocity\"] }"),
    ];
    let c = out.join("velocity-only");
    run(&scene(POISEUILLE, &only_velocity), Some(&c)).unwrap();
    let quoted = format!("\"{}\"", c.join("fluid-00001.vtu").display());
    only_velocity[3] = ("fluid.initial", quoted.as_str());
    let e = FluidSolver::new(&scene(POISEUILLE, &only_velocity))
        .err()
        .unwrap()
        .0;
    assert!(e.contains("no field 'pressure'"), "{e}");
    only_velocity[3] = ("fluid.initial", "\"no-such-frame.vtu\"");
    let e = FluidSolver::new(&scene(POISEUILLE, &only_velocity))
        .err()
        .unwrap()
        .0;
    assert!(
        e.contains("no-such-frame.vtu") && e.contains("cannot read"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// The wall force of a pipe (issue: vascular outputs, item 1): steady Poiseuille flow in
/// the quarter pipe (radius 1, length 2, μ = 0.1, the O-grid lumen of curved hexahedra),
/// the consistent force of the fluid on the wall region against the pressure drop times
/// the cross-section, `F_z = Δp π R²/4 = 8μ π/4 = 0.2π`, and the radial pressure's
/// resultant `F_x = F_y = R ∫ p dz = 0.8`. The region's force is the residual tested with
/// a function that is one at the region's nodes, so the rim nodes it shares with the
/// inflow carry a share of the inflow pressure there, a strip one cell wide: the error is
/// first order in h (relative 1.42e-1, 7.11e-2, 3.56e-2 in F_z, 8.2e-2, 4.2e-2, 2.1e-2 in F_x
/// at 1, 2, 4 core cells), and
/// the forces of the regions add up to the balance of the whole boundary only as h → 0.
#[test]
fn the_wall_force_of_a_pipe_is_the_pressure_drop_times_the_section() {
    let root = fsi_tests::workspace_root();
    let text = include_str!("../../runs/pipe-poiseuille.toml");
    let exact = [0.8, 0.8, 0.2 * std::f64::consts::PI];
    let mut errors = Vec::new();
    for n in [1, 2, 4] {
        let out = root.join(format!(
            "target/test-scratch/pipe-wall-{n}-{}",
            std::process::id()
        ));
        let cells = format!("[{n}, {n}, {n}]");
        let sets = [
            ("fluid.mesh.cells", cells.as_str()),
            ("fluid.history.boundaries", "[\"wall\"]"),
        ];
        run(&scene(text, &sets), Some(&out)).unwrap();
        let csv = std::fs::read_to_string(out.join("boundaries.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let row: Vec<f64> = lines
            .next()
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        let f: Vec<f64> = ["wall.fx", "wall.fy", "wall.fz"]
            .iter()
            .map(|k| row[header.iter().position(|h| h == k).unwrap()])
            .collect();
        let e: Vec<f64> = (0..3).map(|k| (f[k] - exact[k]).abs() / exact[k]).collect();
        println!(
            "pipe wall force, {n} core cells: ({:.6}, {:.6}, {:.6}) against ({:.6}, {:.6}, {:.6}); relative errors {:.2e} {:.2e}",
            f[0], f[1], f[2], exact[0], exact[1], exact[2], e[0], e[2]
        );
        assert!((f[0] - f[1]).abs() < 1e-12, "symmetric: {f:?}");
        errors.push(e);
        let _ = std::fs::remove_dir_all(&out);
    }
    for k in [0, 2] {
        let orders: Vec<f64> = errors
            .windows(2)
            .map(|w| (w[0][k] / w[1][k]).log2())
            .collect();
        println!("component {k}: observed orders {orders:?}");
        assert!(
            orders.iter().all(|&p| (0.9..1.2).contains(&p)),
            "{orders:?}"
        );
    }
    assert!(errors[2][0] < 0.025 && errors[2][2] < 0.04, "{errors:?}");
}

/// Newton corrections by GMRES preconditioned with the last LU (issue: long runs, item
/// 1; `newton.linear = "gmres"`): on the channel whose inflow reverses at Re = 1000
/// (runs/backflow-channel.toml, the Jacobian path) the run reaches the direct solves'
/// state to the Newton tolerance with fewer factorizations; bad settings are named.
#[test]
fn gmres_corrections_reach_the_direct_solution_with_fewer_factorizations() {
    let text = include_str!("../../runs/backflow-channel.toml");
    let base = [
        ("scene.steps", "40"),
        ("scene.t_end", "0.8"),
        ("fluid.newton.matrix", "\"jacobian\""),
    ];
    let mut solvers = Vec::new();
    for linear in ["direct", "gmres"] {
        let quoted = format!("\"{linear}\"");
        let mut sets = base.to_vec();
        sets.push(("fluid.newton.linear", quoted.as_str()));
        let sc = scene(text, &sets);
        let mut s = FluidSolver::new(&sc).unwrap();
        for _ in 0..40 {
            s.step(0.02).unwrap();
        }
        let f = s.lu_stats().factorizations;
        println!(
            "{linear}: {} Newton iterations, {} GMRES iterations, {f} factorizations",
            s.newton_iterations, s.krylov_iterations
        );
        solvers.push((s, f));
    }
    let (d, g) = (&solvers[0], &solvers[1]);
    let scale = d.0.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff =
        d.0.u
            .iter()
            .zip(&g.0.u)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!(
        "largest difference of the states {:.2e} (relative)",
        diff / scale
    );
    assert!(diff / scale < 1e-7, "{}", diff / scale);
    assert!(
        g.1 < d.1 && g.0.krylov_iterations > 0,
        "{} against {}",
        g.1,
        d.1
    );
    for (key, value, expect) in [
        (
            "fluid.newton.linear",
            "\"cg\"",
            "allowed \"direct\", \"gmres\"",
        ),
        ("fluid.newton.gmres_rtol", "2.0", "gmres_rtol = 2"),
        ("fluid.newton.gmres_iterations", "0", "gmres_iterations = 0"),
    ] {
        let sets = [(key.to_string(), value.to_string())];
        let e = Scene::parse(text, "test.toml", &sets).err().unwrap().0;
        assert!(e.contains(expect), "{e}");
    }
}

/// The symmetric corrections without a factorization (`newton.linear = "iterative"`,
/// issue 13 item 4: flexible GMRES with the block preconditioner of `fem::saddle`): on
/// Beltrami, hexahedra and tetrahedra, ten steps reach the LDLᵀ run's state to the
/// Newton tolerance with the same errors, no factorization of the system (the only
/// factor is the pressure operator's, one per preconditioner), and a bad pairing named.
#[test]
fn iterative_symmetric_corrections_reach_the_ldlt_state() {
    for shape in ["hex", "tet"] {
        let shape_q = format!("\"{shape}\"");
        let mut runs = Vec::new();
        for linear in ["\"direct\"", "\"iterative\""] {
            let sc = scene(
                BELTRAMI,
                &[
                    ("fluid.mesh.cells", "3"),
                    ("fluid.mesh.shape", &shape_q),
                    ("scene.steps", "10"),
                    ("scene.t_end", "0.01"),
                    ("fluid.newton.linear", linear),
                ],
            );
            let mut s = FluidSolver::new(&sc).unwrap();
            for _ in 0..10 {
                s.step(0.001).unwrap();
            }
            let e = s.errors().unwrap().unwrap();
            println!(
                "{shape} {linear}: {} Newton, {} GMRES iterations, eps_v {:.6e}, eps_p {:.6e}",
                s.newton_iterations, s.krylov_iterations, e.eps_v, e.eps_p
            );
            runs.push((s, e));
        }
        let ((d, ed), (it, ei)) = (&runs[0], &runs[1]);
        let scale = d.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff =
            d.u.iter()
                .zip(&it.u)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!(
            "{shape}: largest difference of the states {:.2e} (relative)",
            diff / scale
        );
        assert!(diff / scale < 1e-6, "{shape}: {:e}", diff / scale);
        assert!(
            (ed.eps_v - ei.eps_v).abs() < 1e-4 * ed.eps_v,
            "{shape}: {ed:?} {ei:?}"
        );
        let stats = it.saddle_stats();
        assert!(it.krylov_iterations > 0 && stats.solves > 0);
        assert_eq!(it.krylov_unconverged, 0, "{shape}");
        assert_eq!(
            it.lu_stats().factorizations,
            stats.setups,
            "{shape}: a factorization besides the preconditioner's"
        );
    }
    // GMRES held to 2 iterations stops short of gmres_rtol: each such solve is counted,
    // and Newton still reaches the state with the corrections it gets
    let sc = scene(
        BELTRAMI,
        &[
            ("fluid.mesh.cells", "3"),
            ("scene.steps", "10"),
            ("scene.t_end", "0.01"),
            ("fluid.newton.linear", "\"iterative\""),
            ("fluid.newton.gmres_iterations", "2"),
        ],
    );
    let mut s = FluidSolver::new(&sc).unwrap();
    for _ in 0..2 {
        s.step(0.001).unwrap();
    }
    println!(
        "GMRES at most 2 iterations: {} Newton, {} GMRES, {} solves unconverged",
        s.newton_iterations, s.krylov_iterations, s.krylov_unconverged
    );
    assert!(s.krylov_unconverged > 0 && s.krylov_unconverged <= s.newton_iterations);
    let sets = [
        (
            "fluid.newton.linear".to_string(),
            "\"iterative\"".to_string(),
        ),
        (
            "fluid.newton.matrix".to_string(),
            "\"jacobian\"".to_string(),
        ),
    ];
    let e = Scene::parse(BELTRAMI, "test.toml", &sets).err().unwrap().0;
    assert!(
        e.contains("needs fluid.newton.matrix = \"symmetric\""),
        "{e}"
    );
    // a tangential condition on a slanted wall (the skewed box's x = 1 side leans by
    // 20°) is not Cartesian: the symmetric corrections cannot eliminate it, refused
    let sc = scene(
        POISEUILLE,
        &[
            (
                "fluid.mesh",
                "{ generator = \"skewed\", shape = \"quad\", cells = 3, angle = 20.0 }",
            ),
            ("fluid.time_scheme", "\"backward_euler\""),
            ("scene.steps", "2"),
            ("scene.t_end", "0.1"),
            ("fluid.newton.linear", "\"iterative\""),
        ],
    );
    let e = FluidSolver::new(&sc)
        .and_then(|mut s| s.step(0.05))
        .err()
        .unwrap()
        .0;
    assert!(
        e.contains("normal or tangential velocity constraints need the Jacobian's LU"),
        "{e}"
    );
}

const BACKFLOW_CHANNEL: &str = include_str!("../../runs/backflow-channel.toml");

/// The semi-implicit step (`fluid.convection = "extrapolated"`) where convection matters:
/// the pulsatile channel at Re 1000 (runs/backflow-channel.toml, 20 × 4 cells, backward
/// Euler to t = 2, the flow reversing). Against a run of 400 implicit steps the velocity
/// at t = 2 converges with either convection (orders 0.72 and 0.81 from 25 to 50 steps:
/// the reversal and the backflow term), the extrapolated step's error within a factor
/// 1.5 of the implicit one's at the same step; and with the Jacobian's corrections and
/// no reused factorization the extrapolated step is one linear solve, one correction a
/// step — on Taylor–Green and on the backflow channel, whose backflow term takes the
/// extrapolated `(v*·n)₋` (fluid enters through the outlet in its reversal).
#[test]
fn the_extrapolated_convection_keeps_the_time_error_of_the_implicit_step() {
    let velocity = |steps: usize, convection: &str| -> Vec<f64> {
        let s = scene(
            BACKFLOW_CHANNEL,
            &[
                ("scene.steps", &steps.to_string()),
                ("fluid.convection", convection),
                ("fluid.newton.matrix", "\"jacobian\""),
            ],
        );
        let mut solver = FluidSolver::new(&s).unwrap();
        let dt = s.scene.t_end / steps as f64;
        for _ in 0..steps {
            solver.step(dt).unwrap();
        }
        solver.u[..solver.dm.num_velocity_dofs()].to_vec()
    };
    let reference = velocity(400, "\"implicit\"");
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let error = |u: &[f64]| {
        let d: Vec<f64> = u.iter().zip(&reference).map(|(a, b)| a - b).collect();
        norm(&d) / norm(&reference)
    };
    let mut errors = Vec::new();
    for convection in ["\"implicit\"", "\"extrapolated\""] {
        let e: Vec<f64> = [25, 50]
            .iter()
            .map(|&n| error(&velocity(n, convection)))
            .collect();
        let o = order(e[0], e[1], 2.0);
        println!(
            "backflow channel, convection {convection}: velocity error {:.3e} (25 steps) {:.3e} (50) order {o:.2}",
            e[0], e[1]
        );
        // (the reversal and the backflow term keep the order below one at these steps)
        assert!(e[1] < 0.75 * e[0], "{convection}: {e:?}");
        errors.push(e);
    }
    for k in 0..2 {
        assert!(errors[1][k] < 1.5 * errors[0][k], "{errors:?}");
    }
    // one linear solve a step
    for base in [TAYLOR_GREEN, BACKFLOW_CHANNEL] {
        let s = scene(
            base,
            &[
                ("fluid.convection", "\"extrapolated\""),
                ("fluid.newton.matrix", "\"jacobian\""),
                ("fluid.newton.reuse_factorization", "false"),
            ],
        );
        let sum = run(&s, None).unwrap();
        assert_eq!(
            sum.newton_iterations, s.scene.steps,
            "{}: one correction a step",
            s.scene.name
        );
    }
}
