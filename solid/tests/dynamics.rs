//! The dynamic solid (generalized-α, [`solid::dynamics`]):
//! * observed second order in time on a manufactured motion — homogeneous finite simple
//!   shear `u = sin(ωt) γ X₂ e₁`, held on the whole boundary, driven by the body force
//!   `ρ₀ ü`: the stress is uniform and the element spaces hold the motion, so the only
//!   error is the integrator's (2D and 3D, ρ∞ = 1 and 0.5);
//! * the damping that ρ∞ < 1 gives: the decay per step of a one-mode oscillation
//!   against the spectral radius of the scheme's amplification matrix at the measured
//!   `ωΔt` (and no decay with ρ∞ = 1);
//! * the energy of the undamped scheme over 100 periods of a nonlinear free vibration;
//! * the scenes of the first two, `runs/solid-shear-motion-2d.toml` and
//!   `runs/solid-damping.toml`, report the same checks (`errors.motion_rel`,
//!   `errors.decay_per_step` against `decay_per_step_ref`), and refuse bad values.

use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::{CellShape, DofMap, Mesh};
use solid::dynamics::GeneralizedAlpha;
use solid::material::Material;
use solid::solver::{Problem, SolidSolver};
use std::f64::consts::PI;

/// u held to `value(X, s)` on the regions.
fn held(
    mesh: &Mesh,
    regions: &'static [&'static str],
    value: impl Fn([f64; 3], f64) -> [f64; 3] + 'static,
) -> impl Fn(&DofMap, f64) -> Constraints + 'static {
    let m = mesh.clone();
    move |dm: &DofMap, s: f64| {
        let mut c = Constraints::new(dm.dim);
        for r in regions {
            if let Ok(f) = m.facets_of(r) {
                for node in facet_vnodes(dm, &f) {
                    c.vector(node, value(dm.vnode_coords[node], s));
                }
            }
        }
        c
    }
}

const ALL: &[&str] = &["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"];

/// The manufactured shear over `periods` periods in `steps` steps: the largest nodal
/// error at the end relative to the amplitude γ.
fn shear(shape: CellShape, law: &Material, rho_inf: f64, steps: usize, periods: f64) -> f64 {
    let (gamma, omega, rho) = (0.3, 2.0 * PI, 1.2);
    let mesh = mesher::box_mesh(shape, &[2], [0.0; 3], [1.0; 3]).unwrap();
    let cons = held(&mesh, ALL, move |x, s| [s * gamma * x[1], 0.0, 0.0]);
    let mut p = Problem::new(mesh, law.clone(), cons);
    p.density = vec![rho];
    p.dynamics = Some(GeneralizedAlpha::new(rho_inf));
    p.rtol = 1e-13;
    // ρ₀ ü = −ρ₀ ω² sin(ωt) γ X₂ e₁: the field times the load factor sin(ωt)
    p.body_force_field = Some(Box::new(move |x: [f64; 3]| {
        [-rho * omega * omega * gamma * x[1], 0.0, 0.0]
    }));
    let mut s = SolidSolver::new(p).unwrap();
    s.start_dynamics(0.0).unwrap();
    let dm = s.dofmap().clone();
    let d = dm.dim;
    let mut v = vec![0.0; dm.num_dofs()];
    for (n, x) in dm.vnode_coords.iter().enumerate() {
        v[n * d] = omega * gamma * x[1];
    }
    s.set_velocity(&v).unwrap();
    let t_end = periods * 2.0 * PI / omega;
    let dt = t_end / steps as f64;
    for k in 1..=steps {
        let t = k as f64 * dt;
        s.begin_dynamic_step((omega * t).sin(), dt).unwrap();
        s.solve().unwrap();
        s.commit().unwrap();
    }
    let phi = (omega * t_end).sin();
    let u = s.state();
    dm.vnode_coords
        .iter()
        .enumerate()
        .map(|(n, x)| {
            (0..d)
                .map(|a| {
                    let exact = if a == 0 { phi * gamma * x[1] } else { 0.0 };
                    (u[n * d + a] - exact).abs()
                })
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
        / gamma
}

#[test]
fn a_manufactured_motion_converges_at_second_order_in_time() {
    let laws = [
        Material::NeoHookean { g: 1.0 },
        Material::CompressibleNeoHookean {
            mu: 1.0,
            lambda: 4.0,
        },
    ];
    // 3D (slower to assemble): hexahedra with the incompressible law, three steps
    let cases = [
        (CellShape::Quad, &laws[..], &[32, 64, 128, 256][..]),
        (CellShape::Tri, &laws[..], &[32, 64, 128, 256][..]),
        (CellShape::Hex, &laws[..1], &[32, 64, 128][..]),
    ];
    for (shape, laws, steps) in cases {
        for law in laws {
            for rho_inf in [1.0, 0.5] {
                let e: Vec<f64> = steps
                    .iter()
                    .map(|&n| shear(shape, law, rho_inf, n, 1.25))
                    .collect();
                let orders: Vec<f64> = e.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
                println!(
                    "manufactured shear {shape:?} {law:?} rho_inf {rho_inf}: errors {:?}, orders {orders:.2?}",
                    e.iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>()
                );
                // asymptotically second order (the coarsest, 26 steps a period, still
                // pre-asymptotic)
                let last = orders[orders.len() - 1];
                assert!(
                    (last - 2.0).abs() < 0.1 && orders.iter().all(|&o| o > 1.3),
                    "{shape:?} {law:?} {rho_inf}: {orders:?}"
                );
            }
        }
    }
}

/// One Q2 quadrilateral held on its boundary: its centre node alone moves, a linear
/// oscillator at small amplitude (SVK, ν = 0.3), started with a small velocity. The
/// solver, and the centre node.
fn oscillator_solver(rho_inf: f64) -> (SolidSolver, usize) {
    let mesh = mesher::box_mesh(CellShape::Quad, &[1], [0.0; 3], [1.0; 3]).unwrap();
    let cons = held(&mesh, ALL, |_, _| [0.0; 3]);
    let law = Material::StVenantKirchhoff {
        mu: 1.0,
        lambda: 1.5,
    };
    let mut p = Problem::new(mesh, law, cons);
    p.density = vec![1.0];
    p.dynamics = Some(GeneralizedAlpha::new(rho_inf));
    p.rtol = 1e-13;
    let mut s = SolidSolver::new(p).unwrap();
    s.start_dynamics(0.0).unwrap();
    let dm = s.dofmap().clone();
    let centre = dm
        .vnode_coords
        .iter()
        .position(|x| (x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.5).abs() < 1e-12)
        .unwrap();
    let mut v = vec![0.0; dm.num_dofs()];
    v[centre * 2] = 1e-4;
    s.set_velocity(&v).unwrap();
    (s, centre)
}

/// The oscillator's total energy `½ vᵀMv + W` after each of `periods` periods of
/// `steps_per_period` steps.
fn oscillator(rho_inf: f64, steps_per_period: usize, period: f64, periods: usize) -> Vec<f64> {
    let (mut s, _) = oscillator_solver(rho_inf);
    let dt = period / steps_per_period as f64;
    let mut energies = vec![s.kinetic_energy()];
    for k in 1..=periods * steps_per_period {
        s.begin_dynamic_step(0.0, dt).unwrap();
        s.solve().unwrap();
        s.commit().unwrap();
        if k % steps_per_period == 0 {
            energies.push(s.kinetic_energy() + s.strain_energy().unwrap());
        }
    }
    energies
}

/// The oscillator's period, measured as the time between zero crossings of its
/// displacement with ρ∞ = 1 and a fine step.
fn oscillator_period() -> f64 {
    let (mut s, centre) = oscillator_solver(1.0);
    let dt = 1e-3;
    let (mut prev, mut crossings) = (0.0, Vec::new());
    for k in 1..20000 {
        s.begin_dynamic_step(0.0, dt).unwrap();
        s.solve().unwrap();
        s.commit().unwrap();
        let x = s.state()[centre * 2];
        if k > 1 && prev > 0.0 && x <= 0.0 {
            crossings.push((k as f64 - 1.0 + prev / (prev - x)) * dt);
            if crossings.len() == 3 {
                break;
            }
        }
        prev = x;
    }
    (crossings[2] - crossings[0]) / 2.0
}

#[test]
fn numerical_damping_matches_the_amplification_matrix() {
    let period = oscillator_period();
    println!("one-node oscillator: period {period:.6}");
    // the formula's limits
    for rho in [0.0, 0.5, 0.8, 1.0] {
        let r = GeneralizedAlpha::new(rho).spectral_radius(1e6);
        assert!((r - rho).abs() < 1e-3, "rho_inf {rho}: {r}");
    }
    for (rho_inf, steps) in [(1.0, 8), (0.5, 8), (0.5, 4), (0.8, 2), (0.0, 4)] {
        let e = oscillator(rho_inf, steps, period, 6);
        let omega_dt = 2.0 * PI / steps as f64;
        let radius = GeneralizedAlpha::new(rho_inf).spectral_radius(omega_dt);
        // energy ∝ amplitude²: per period the spectral radius to the power 2·steps
        let measured = (e[6] / e[1]).powf(1.0 / (5.0 * 2.0 * steps as f64));
        println!(
            "rho_inf {rho_inf}, {steps} steps per period: decay per step {measured:.6}, amplification spectral radius {radius:.6}"
        );
        assert!((measured - radius).abs() < 2e-3, "{rho_inf} {steps}");
        if rho_inf == 1.0 {
            assert!((e[6] / e[1] - 1.0).abs() < 1e-6, "undamped: {e:?}");
        }
    }
}

/// A compressible neo-Hookean square (one Q2P1 cell, symmetry on x = 0 and y = 0)
/// stretched by a traction on x = 1, released at rest and left free for `periods`
/// periods in steps of `dt`: the steps taken, the stretch released and the largest
/// relative change of the total energy over the first half of the periods and over all.
fn free_vibration(dt: f64, periods: usize) -> (usize, f64, f64, f64) {
    let mesh = mesher::box_mesh(CellShape::Quad, &[1], [0.0; 3], [1.0; 3]).unwrap();
    let m = mesh.clone();
    let cons = move |dm: &DofMap, _s: f64| {
        let mut c = Constraints::new(2);
        for (r, comp) in [("xmin", 0), ("ymin", 1)] {
            for node in facet_vnodes(dm, &m.facets_of(r).unwrap()) {
                c.component(node, comp, 0.0);
            }
        }
        c
    };
    let law = Material::CompressibleNeoHookean {
        mu: 1.0,
        lambda: 2.0,
    };
    let mut p = Problem::new(mesh.clone(), law, cons);
    let pull: Box<solid::solver::TractionFn> = Box::new(|_| [0.3, 0.0, 0.0]);
    p.tractions = vec![(mesh.facets_of("xmax").unwrap(), pull)];
    p.density = vec![1.0];
    p.dynamics = Some(GeneralizedAlpha::new(1.0));
    let mut s = SolidSolver::new(p).unwrap();
    // the static stretch, then the release (load factor 0) at rest
    s.begin_step(1.0).unwrap();
    s.solve().unwrap();
    s.commit().unwrap();
    // the corner (1, 0): its displacement u₀ at the release; a period is counted when
    // it falls through u₀/2 after rising above 3u₀/4
    let corner = s
        .dofmap()
        .vnode_coords
        .iter()
        .position(|x| (x[0] - 1.0).abs() < 1e-12 && x[1].abs() < 1e-12)
        .unwrap();
    let u0 = s.state()[corner * 2];
    s.start_dynamics(0.0).unwrap();
    let e0 = s.strain_energy().unwrap();
    let (mut worst, mut first_half, mut counted, mut armed) = (0.0f64, 0.0, 0, false);
    let mut steps = 0;
    while counted < periods && steps < 1_000_000 {
        steps += 1;
        s.begin_dynamic_step(0.0, dt).unwrap();
        s.solve().unwrap();
        s.commit().unwrap();
        let e = s.kinetic_energy() + s.strain_energy().unwrap();
        worst = worst.max((e - e0).abs() / e0);
        let x = s.state()[corner * 2];
        if x > 0.75 * u0 {
            armed = true;
        } else if armed && x < 0.5 * u0 {
            counted += 1;
            armed = false;
            if counted == periods / 2 {
                first_half = worst;
            }
        }
    }
    (steps, 1.0 + u0, first_half, worst)
}

/// Average acceleration (ρ∞ = 1) is not exactly energy-conserving for a nonlinear law;
/// its energy error stays bounded over 100 periods (no drift: the second half adds
/// little to the first's) and is second order in the step.
#[test]
fn the_undamped_scheme_keeps_the_energy_of_a_nonlinear_free_vibration() {
    let (n1, stretch, h1, e1) = free_vibration(0.04, 100);
    let (n2, _, h2, e2) = free_vibration(0.02, 100);
    println!(
        "nonlinear free vibration (stretch {stretch:.3} released), 100 periods: dt 0.04 ({n1} steps): max |E - E0|/E0 {e1:.3e} ({h1:.3e} over the first 50); dt 0.02 ({n2} steps): {e2:.3e} ({h2:.3e}); ratio {:.2}",
        e1 / e2
    );
    assert!(stretch > 1.05, "nonlinear: {stretch}");
    assert!(e1 < 2e-2 && e2 < 5e-3, "{e1:e} {e2:e}");
    assert!(e1 < 2.0 * h1 && e2 < 2.0 * h2, "drift");
    assert!(e1 / e2 > 3.0, "second order: {}", e1 / e2);
}

/// `runs/NAME` with `--set` overrides, run without output: its errors.
fn scene_errors(name: &str, sets: &[(&str, String)]) -> solid::run::Errors {
    let sets: Vec<(&str, &str)> = sets.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let (path, sets) = fsi_tests::scene_file(name, &sets);
    let scene = solid::scene::Scene::read(&path, &sets).unwrap();
    let s = solid::run::run(&scene, None).unwrap_or_else(|e| panic!("{name} {sets:?}: {e}"));
    s.errors.expect("errors")
}

#[test]
fn the_shear_motion_scene_converges_at_second_order() {
    for (dim, shape) in [("2", "quad"), ("2", "tri"), ("3", "hex")] {
        let e: Vec<f64> = [24, 48, 96]
            .iter()
            .map(|n| {
                let sets = [
                    ("scene.steps", n.to_string()),
                    ("scene.dim", dim.to_string()),
                    ("solid.mesh.shape", format!("\"{shape}\"")),
                ];
                scene_errors("solid-shear-motion-2d.toml", &sets)
                    .motion_rel
                    .unwrap()
            })
            .collect();
        let orders: Vec<f64> = e.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        println!(
            "shear-motion scene {shape}: motion_rel {:?}, orders {orders:.3?}",
            e.iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>()
        );
        assert!(
            orders.iter().all(|o| (o - 2.0).abs() < 0.1),
            "{shape}: {orders:?}"
        );
    }
}

#[test]
fn the_damping_scene_reports_the_schemes_decay() {
    let mut omegas = Vec::new();
    for (rho_inf, steps) in [(1.0, 48), (0.5, 48), (0.5, 26), (0.8, 13), (0.0, 26)] {
        let sets = [
            ("solid.dynamics.rho_infinity", format!("{rho_inf}")),
            ("scene.steps", steps.to_string()),
        ];
        let e = scene_errors("solid-damping.toml", &sets);
        let (w, decay, radius) = (
            e.omega_dt.unwrap(),
            e.decay_per_step.unwrap(),
            e.decay_per_step_ref.unwrap(),
        );
        println!(
            "damping scene rho_inf {rho_inf}, {steps} steps: omega dt {w:.4}, decay per step {decay:.6}, spectral radius {radius:.6}"
        );
        omegas.push(w * steps as f64 / 6.0);
        assert!(
            (decay - radius).abs() < 2e-3,
            "{rho_inf} {steps}: {decay} {radius}"
        );
        if rho_inf == 1.0 {
            assert!((decay - 1.0).abs() < 1e-6, "undamped: {decay}");
        }
    }
    // the Rayleigh quotient of the one free node (linear at this amplitude): the same ω
    // whatever the step and the damping
    assert!(
        omegas.iter().all(|w| (w / omegas[0] - 1.0).abs() < 1e-6),
        "{omegas:?}"
    );
}

#[test]
fn dynamic_scene_errors_name_the_key() {
    let (path, _) = fsi_tests::scene_file("solid-shear-motion-2d.toml", &[]);
    let text = std::fs::read_to_string(path).unwrap();
    fsi_tests::assert_scene_errors("solid-dynamic", |sets| {
        solid::scene::Scene::parse(&text, "shear-motion-2d.toml", sets)
    });
}
