//! Backflow stabilization (`[fluid.backflow]`, runs/backflow-channel.toml): a 2D channel
//! whose inflow reverses. While the flow leaves through the outlet the term is zero, so
//! the run is the unstabilized one (to Newton's tolerance); once fluid enters through the
//! outlet the term acts, as a traction against the velocity there that takes out the
//! convective energy inflow `(ρ/2)|v·n||v|²`.

use fluid::scene::Scene;
use fluid::solver::FluidSolver;

const CHANNEL: &str = include_str!("../../runs/backflow-channel.toml");

#[test]
fn backflow_stabilization_acts_only_where_fluid_enters_the_outlet() {
    let with = Scene::parse(CHANNEL, "b.toml", &[]).unwrap();
    let strip = |s: &Scene| {
        let mut s = s.clone();
        s.fluid.backflow = None;
        s
    };
    // a steady inflow (no reversal) at Re = 10: the flow leaves everywhere on the outlet
    // (v·n ≥ 0 but at a few near-wall points in the impulsive start): the unstabilized
    // run within 1e-6
    let mut steady = with.clone();
    if let fluid::scene::Value::Profile(p) = &mut steady.fluid.boundary[0].value {
        p.omega = 0.0;
    }
    steady.fluid.viscosity = fluid::viscosity::CarreauYasuda::newtonian(0.1);
    let (mut a, mut b) = (
        FluidSolver::new(&steady).unwrap(),
        FluidSolver::new(&strip(&steady)).unwrap(),
    );
    let mut outward: f64 = 0.0;
    for _ in 0..40 {
        a.step(0.05).unwrap();
        b.step(0.05).unwrap();
        let diff: f64 =
            a.u.iter()
                .zip(&b.u)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
        outward = outward.max(diff);
    }
    // the reversing inflow: once fluid enters through the outlet the term acts
    let (mut a, mut b) = (
        FluidSolver::new(&with).unwrap(),
        FluidSolver::new(&strip(&with)).unwrap(),
    );
    let outlet = ["outlet".to_string()];
    let (mut first, mut during) = (f64::NAN, 0.0f64);
    for _ in 0..60 {
        a.step(0.02).unwrap();
        b.step(0.02).unwrap();
        let q = a.boundary_quantities(&outlet).unwrap()[0].flow;
        let diff: f64 =
            a.u.iter()
                .zip(&b.u)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
        if diff > 0.0 && first.is_nan() {
            first = a.t;
            println!("backflow: first acts at t = {first:.2}, where the net outflow is {q:.3e} (locally v·n < 0 near the walls)");
        }
        if q < 0.0 {
            during = during.max(diff);
        }
    }
    println!("backflow: an outward flow is the unstabilized one within {outward:.1e} over 40 steps; during the reversal the velocity differs by up to {during:.2e}");
    // (7e-8: the impulsive start's profile has v·n slightly below zero at a few points
    // near the walls in the first steps)
    assert!(outward < 1e-6, "{outward:e}");
    assert!(during > 1e-2, "{during}");
}

/// With the term's derivative in the Jacobian (checked against finite differences in
/// `fluid::solver`'s tests) Newton needs no more iterations over the reversal than
/// without the term; a backflow region with a velocity condition is refused.
#[test]
fn the_backflow_term_is_in_the_newton_jacobian() {
    // with the term in the Jacobian Newton converges as fast as without it
    let with = Scene::parse(CHANNEL, "b.toml", &[]).unwrap();
    let mut without = with.clone();
    without.fluid.backflow = None;
    let its = |s: &Scene| {
        let mut f = FluidSolver::new(s).unwrap();
        let mut n = Vec::new();
        for _ in 0..60 {
            n.push(f.step(0.02).unwrap());
        }
        n
    };
    let (a, b) = (its(&with), its(&without));
    let (sa, sb): (usize, usize) = (a[30..].iter().sum(), b[30..].iter().sum());
    println!("backflow: Newton iterations over the reversal with the term {sa}, without {sb}");
    assert!(sa <= sb + 5, "{a:?} {b:?}");
    let bad = Scene::parse(
        CHANNEL,
        "b.toml",
        &[(
            "fluid.backflow.regions".to_string(),
            "[\"inlet\"]".to_string(),
        )],
    )
    .map(|_| ())
    .unwrap_err();
    assert!(bad.0.contains("fluid.backflow.regions"), "{}", bad.0);
}

/// A pulsatile case with flow reversal that fails without the stabilization and runs
/// with it: the coronary bend (runs/coronary-bend.toml, rigid), Newtonian blood-like
/// viscosity 3e-3 Pa s, an inflow curve that reverses from t ≈ 0.22 s, so that fluid
/// carrying the bend's secondary flow enters through the traction-free outlet. Without
/// `[fluid.backflow]` Newton fails in the reversal (step 24, t = 0.281 s) and the error
/// names the inflow through the outlet as its likely cause, with the remedy; with the
/// stabilization the run goes on (30 steps here, 96 — one and a half cycles — measured).
#[test]
fn flow_reversal_at_the_outlet_fails_without_backflow_stabilization_and_runs_with_it() {
    let text = include_str!("../../runs/coronary-bend.toml");
    let sets: Vec<(String, String)> = [
        (
            "fluid.boundary[0].value.curve",
            "[[0.0, 1.0], [0.15, 3.0], [0.3, -2.0], [0.5, -2.0], [0.75, 1.0]]",
        ),
        ("fluid.viscosity", "{ eta0 = 3e-3 }"),
        ("fluid.output.interval", "0"),
        ("fluid.history.wall_shear_stress", "[]"),
        ("fluid.history.probes", "[]"),
        ("scene.steps", "30"),
        ("scene.t_end", "0.3515625"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    let mut plain = Scene::parse(text, "runs/coronary-bend.toml", &sets).unwrap();
    // (no time average: the history's wall regions are cleared)
    plain.fluid.history.wss_average = None;
    let e = fluid::run::run(&plain, None).map(|_| ()).unwrap_err();
    println!(
        "without backflow stabilization: {}",
        e.0.lines().next().unwrap_or("")
    );
    assert!(e.0.contains("Newton did not converge"), "{}", e.0);
    // the failure names its likely cause and the remedy (issue: hardening, item 5)
    println!("{}", e.0);
    assert!(
        e.0.contains("likely cause: fluid enters through the open boundary 'outlet'")
            && e.0.contains(r#"add [fluid.backflow] regions = ["outlet"]"#),
        "{}",
        e.0
    );
    // a symmetry plane (normal velocity prescribed) is not taken for an open boundary
    assert!(!e.0.contains("'ysym'"), "{}", e.0);
    let mut stabilized = plain.clone();
    stabilized.fluid.backflow = Some(fluid::scene::Backflow {
        regions: vec!["outlet".into()],
        beta: 1.0,
    });
    let s = fluid::run::run(&stabilized, None).unwrap();
    println!(
        "with it: {} steps to t = {}, {} Newton iterations",
        s.steps, s.t_end, s.newton_iterations
    );
    assert_eq!(s.steps, 30);
}
