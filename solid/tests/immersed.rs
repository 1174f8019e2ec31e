//! The solid as an immersed body of the fictitious domain ([`solid::immersed`]): the
//! interface compliance it gives the coupler against finite differences of its
//! converged interface velocity, and the polyline of a region.

use solid::immersed::Immersed;
use solid::run::SolidRun;
use solid::scene::Scene;
use std::cell::RefCell;
use wire::serve::Lifecycle;

/// A clamped strip, 0.05 × 0.5, incompressible neo-Hookean with inertia (the leaflet
/// of runs/fd-flexible-leaflet-2d.toml).
const STRIP: &str = r#"
[scene]
name = "strip"
dim = 2
t_end = 0.2
steps = 4

[solid]
material = { law = "neo_hookean", g = 2000.0 }
mesh = { generator = "channel", shape = "quad", cells = [1, 4], size = [0.05, 0.5, 1.0], origin = [0.975, 0.0, 0.0] }
density = 1.0
dynamics = { rho_infinity = 0.5 }

[[solid.boundary]]
regions = ["ymin"]
value = 0.0
"#;

fn strip(per_edge: bool) -> (SolidRun, Immersed) {
    let scene = Scene::parse(STRIP, "strip", &[]).unwrap();
    let run = SolidRun::new(&scene, None).unwrap();
    let im = Immersed::new(&run.solver.problem.mesh, "outlet", per_edge).unwrap();
    (run, im)
}

/// Iterate at `lambda` until the solid's Newton converges: `(g, compliance)`.
fn converged(run: &mut SolidRun, im: &mut Immersed, lambda: &[f64]) -> (Vec<f64>, Vec<f64>) {
    run.solver.rollback();
    let dt = run.step_length();
    for _ in 0..20 {
        let r = im.iterate(&mut run.solver, 0, dt, lambda, None).unwrap();
        if r[1] != 0.0 {
            return im.last.clone().unwrap();
        }
    }
    panic!("the solid's Newton did not converge at {lambda:?}");
}

/// The polyline runs along the strip's downstream side, root to tip, through the
/// mid-edge nodes: 9 vertices, 8 segments, at x = 1.025; with a segment per edge, the
/// corners only: 5 vertices, 4 segments.
#[test]
fn the_polyline_of_a_region_runs_along_it_in_order() {
    let (run, edges) = strip(true);
    assert_eq!(edges.len(), 8);
    let g = edges.geometry(&run.solver);
    assert_eq!(g.len(), 15);
    for (k, v) in g.chunks(3).enumerate() {
        let expected = [1.025, 0.125 * k as f64, 0.0];
        assert!(
            v.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-14),
            "{g:?}"
        );
    }
    let (run, im) = strip(false);
    assert_eq!(im.chain.len(), 9);
    assert_eq!(im.len(), 16);
    let x = &run.solver.problem.mesh.nodes;
    let ys: Vec<f64> = im.chain.iter().map(|&n| x[n][1]).collect();
    for (k, &n) in im.chain.iter().enumerate() {
        assert!((x[n][0] - 1.025).abs() < 1e-14, "{:?}", x[n]);
        // from the end of the lower node number: the root, for the generated strip
        let y = 0.0625 * k as f64;
        assert!((x[n][1] - y).abs() < 1e-14, "{ys:?}");
    }
    // a region that is not one chain is named
    let e = Immersed::new(&run.solver.problem.mesh, "nowhere", false).unwrap_err();
    assert!(e.0.contains("immersed interface \"nowhere\""), "{}", e.0);
}

/// The compliance `C_s K_s⁻¹ C_sᵀ` at the converged state of a loaded dynamic step is
/// minus the derivative of the converged interface velocity `g = ∫ v_s dΓ` with respect
/// to the multipliers (central differences along random directions, each evaluation
/// Newton to convergence from the step's start): the nodal loads, their transpose, the
/// velocity factor γ/(βΔt) and the dynamic scaling c_k consistent. Both polylines: a
/// segment between neighbouring nodes, and a segment per edge (Simpson's weights).
#[test]
fn the_solid_compliance_is_the_derivative_of_its_interface_velocity() {
    for per_edge in [false, true] {
        compliance_against_differences(per_edge);
    }
}

fn compliance_against_differences(per_edge: bool) {
    let (mut run, im) = strip(per_edge);
    Lifecycle::begin_step(&mut run).unwrap();
    let m = im.len();
    // a traction pushing the strip downstream, growing to the tip
    let lambda: Vec<f64> = (0..m)
        .map(|k| {
            if k % 2 == 0 {
                -4.0 * (1.0 + (k / 2) as f64 / (m / 2) as f64)
            } else {
                0.3
            }
        })
        .collect();
    let cell = RefCell::new((run, im));
    let eval = |l: &[f64]| {
        let (run, im) = &mut *cell.borrow_mut();
        let (g, s) = converged(run, im, l);
        // ∂g/∂λ = −S
        (s.iter().map(|x| -x).collect::<Vec<f64>>(), g)
    };
    let (_, g0) = eval(&lambda);
    let speed = g0.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(speed > 1e-3, "the load should move the strip: {g0:?}");
    let mut worst = 0.0f64;
    for seed in 0..3 {
        let dir = fem::verify::sample(m, seed, -1.0, 1.0);
        let e = fem::verify::jacobian_mismatch(&lambda, &dir, 1e-3, eval);
        worst = worst.max(e);
    }
    println!("immersed solid (a segment per edge: {per_edge}): compliance against central differences of the converged interface velocity: {worst:.2e} (relative to its largest entry)");
    assert!(worst < 1e-6, "{worst:e}");
    // symmetric, positive definite on the moving directions: it is C K⁻¹ Cᵀ of a
    // symmetric tangent
    let (run, im) = &mut *cell.borrow_mut();
    let (_, s) = converged(run, im, &lambda);
    let scale = s.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let asym = (0..m)
        .flat_map(|r| (0..m).map(move |c| (r, c)))
        .map(|(r, c)| (s[r * m + c] - s[c * m + r]).abs())
        .fold(0.0f64, f64::max);
    println!(
        "compliance asymmetry {:.2e} of its largest entry",
        asym / scale
    );
    assert!(asym < 1e-10 * scale, "asymmetric: {asym:e} of {scale:e}");
}
