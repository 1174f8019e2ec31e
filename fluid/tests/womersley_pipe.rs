//! Womersley's pulsatile flow in a straight pipe (runs/womersley-pipe.toml): the inlet
//! carries the analytic profile of a flow curve's Fourier series (6 harmonics, α = 4,
//! flow reversal; BDF2, 100 steps per period); in the periodic state (the third period)
//! the computed flow is the analytic one: the velocity at mid-length within 9.2e-4 of
//! its peak, the pressure drop `G(t) L` within 7.5e-3 (1.8e-3 at half the time step),
//! the wall shear stress within 5.0e-2 (2.4e-2 on 3 × 3 core cells: the Stokes layer
//! is under-resolved by two outer cells). `WP_SETS="key=value;…"` overrides scene keys
//! for such studies.

use fluid::exact::WomersleyPipe;
use fluid::scene::{Scene, Value};
use fluid::solver::FluidSolver;

#[test]
fn womersley_inflow_gives_womersley_flow_in_a_straight_pipe() {
    let text = include_str!("../../runs/womersley-pipe.toml");
    let sets: Vec<(String, String)> = std::env::var("WP_SETS")
        .unwrap_or_default()
        .split(';')
        .filter(|v| !v.is_empty())
        .map(|kv| {
            let (k, v) = kv.split_once('=').unwrap();
            (k.to_string(), v.to_string())
        })
        .collect();
    let s = Scene::parse(text, "runs/womersley-pipe.toml", &sets).unwrap();
    let Value::Profile(p) = &s.fluid.boundary[0].value else {
        panic!("the inlet's profile")
    };
    let (a, mu, length) = (0.5, s.fluid.viscosity.eta0, 2.0);
    let scale = p.womersley.unwrap();
    let exact = WomersleyPipe::from_flow(
        |t| scale * p.amplitude(t),
        1.0,
        p.harmonics.unwrap_or(16),
        a,
        1.0,
        mu,
    )
    .unwrap();
    let mut f = FluidSolver::new(&s).unwrap();
    let dt = s.scene.t_end / s.scene.steps as f64;
    let (mut eu, mut ep, mut et, mut umax, mut gmax, mut tmax) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for _ in 1..=s.scene.steps {
        f.step(dt).unwrap();
        let t = f.t;
        if t <= 2.0 + 1e-9 {
            continue;
        }
        // the velocity at the nodes of the middle cross-section
        for (n, x) in f.dm.vnode_coords.iter().enumerate() {
            if (x[2] - 1.0).abs() > 1e-9 {
                continue;
            }
            let r = x[0].hypot(x[1]);
            let ue = exact.axial_velocity(r, t);
            umax = umax.max(ue.abs());
            eu = eu
                .max((f.u[3 * n + 2] - ue).abs())
                .max(f.u[3 * n].abs())
                .max(f.u[3 * n + 1].abs());
        }
        // the pressure drop and the wall shear stress
        let q = f
            .boundary_quantities(&["inlet".to_string(), "outlet".to_string()])
            .unwrap();
        let drop = q[0].pressure - q[1].pressure;
        let ge = exact.pressure_gradient(t) * length;
        gmax = gmax.max(ge.abs());
        ep = ep.max((drop - ge).abs());
        let te = exact.wall_shear(t);
        tmax = tmax.max(te.abs());
        for (_, tau) in f.wall_shear_stress("wall").unwrap() {
            // the fluid's traction on the wall is along the flow: +τ e_z
            et = et.max((tau[2] - te).abs());
        }
    }
    let (eu, ep, et) = (eu / umax, ep / gmax, et / tmax);
    println!(
        "womersley pipe, third period: velocity at mid-length within {eu:.2e} of the largest, pressure drop within {ep:.2e}, wall shear stress within {et:.2e} (relative to their peaks {umax:.3}, {gmax:.3}, {tmax:.3})"
    );
    assert!(eu < 5e-3, "{eu}");
    assert!(ep < 2e-2, "{ep}");
    assert!(et < 7e-2, "{et}");
}

/// Bad profiles are named: a Womersley profile in 2D, without a periodic flow, with too
/// many harmonics; a flow curve of one point, a period ≤ 0.
#[test]
fn bad_womersley_profiles_and_flow_curves_are_named() {
    let text = include_str!("../../runs/womersley-pipe.toml");
    for (key, value, expect) in [
        ("fluid.boundary[0].value.period", "0.0", "period = 0"),
        (
            "fluid.boundary[0].value.curve",
            "[[0.0, 1.0]]",
            "two or more",
        ),
        ("fluid.boundary[0].value.harmonics", "100", "harmonics"),
        (
            "fluid.viscosity",
            "{ eta0 = 0.05, eta_inf = 0.004, lambda = 3.0, n = 0.4 }",
            "Newtonian viscosity",
        ),
    ] {
        let e = Scene::parse(text, "w.toml", &[(key.to_string(), value.to_string())])
            .map(|_| ())
            .unwrap_err();
        assert!(e.0.contains(expect), "{key}: {}", e.0);
    }
    // a harmonic beyond the series' reach
    let s = Scene::parse(
        text,
        "w.toml",
        &[("fluid.viscosity".to_string(), "{ eta0 = 1e-5 }".to_string())],
    )
    .unwrap();
    let e = FluidSolver::new(&s).map(|_| ()).unwrap_err();
    assert!(e.0.contains("Womersley number"), "{}", e.0);
    // a pure cos ωt has one harmonic: 16 asked for, the absent ones are left out
    let s = Scene::parse(
        text,
        "w.toml",
        &[
            (
                "fluid.boundary[0].value.curve".to_string(),
                "[[0.0, 1.0], [1.0, 1.0]]".to_string(),
            ),
            (
                "fluid.boundary[0].value.harmonics".to_string(),
                "16".to_string(),
            ),
            ("fluid.viscosity".to_string(), "{ eta0 = 5e-3 }".to_string()),
        ],
    )
    .unwrap();
    FluidSolver::new(&s).unwrap();
}
