//! The dynamic plane-strain cantilever (`runs/solid-cantilever-vibration.toml`): its
//! first natural period (fitted to the tip deflection of the free motion,
//! `errors.period`) against Euler–Bernoulli beam theory, on three meshes; and the
//! stiff and extreme cases in time.

use solid::run::run;
use solid::scene::Scene;
use std::f64::consts::PI;
use std::path::PathBuf;

#[test]
fn cantilever_vibration_has_the_beam_theory_period() {
    // Euler–Bernoulli, plane strain: E' = 4G, I = h³/12, A = h, L = 10, ρ = G = h = 1
    let omega_eb = 1.8751f64.powi(2) * (4.0 / 12.0 / 1e4f64).sqrt();
    let t_eb = solid::reference::cantilever_period(4.0, 1.0, 10.0, 1.0);
    assert!((t_eb * omega_eb / (2.0 * PI) - 1.0).abs() < 1e-4, "{t_eb}");
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../runs/solid-cantilever-vibration.toml");
    let mut periods = Vec::new();
    for cells in ["1", "2", "3"] {
        let scene = Scene::read(&path, &[("solid.mesh.cells".into(), cells.into())]).unwrap();
        let s = run(&scene, None).unwrap();
        let e = s.errors.clone().unwrap();
        let (period, rel) = (e.period.unwrap(), e.period_rel.unwrap());
        let d = s.dynamics.as_ref().unwrap();
        println!(
            "cantilever vibration, cells {cells} ({} DOFs, {:.2} s): period {period:.3}, Euler-Bernoulli {t_eb:.3} ({:+.3} %), energy change {:.2e}",
            s.dofs,
            s.wall_s,
            100.0 * rel,
            d.max_energy_change
        );
        assert!(
            (period / t_eb - 1.0 - rel).abs() < 1e-12,
            "the reported reference"
        );
        assert!(rel.abs() < 0.01, "cells {cells}: {period}");
        periods.push(period);
    }
    // refinement softens the discrete beam: the period grows towards the continuum's
    assert!(periods.windows(2).all(|w| w[1] > w[0]), "{periods:?}");
}

/// Stiff and extreme cases in time: steps from 1e-9 of the period to three periods, a
/// stiffness of 1 GPa with the load scaled, nearly incompressible compressible laws
/// (ν = 0.4999); each converges with finite energies. A load far beyond the beam's
/// range stops with one clear error naming the time step.
#[test]
fn dynamic_stiff_and_extreme_cases_converge_or_stop_with_a_clear_error() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../runs/solid-cantilever-vibration.toml");
    let nearly = |law: &str| format!("{{ law = \"{law}\", mu = 1.0, lambda = 4999.0 }}");
    let cases: Vec<Vec<(String, String)>> = vec![
        vec![("scene.steps".into(), "1".into())],
        vec![
            ("scene.t_end".into(), "3e-7".into()),
            ("scene.steps".into(), "10".into()),
        ],
        vec![
            ("solid.material.g".into(), "1e9".into()),
            ("solid.load[0].value".into(), "[0.0, -1e4, 0.0]".into()),
            ("scene.steps".into(), "10".into()),
        ],
        vec![
            ("solid.material".into(), nearly("compressible_neo_hookean")),
            ("scene.steps".into(), "10".into()),
        ],
        vec![
            ("solid.material".into(), nearly("st_venant_kirchhoff")),
            ("scene.steps".into(), "10".into()),
        ],
    ];
    for sets in &cases {
        let scene = Scene::read(&path, sets).unwrap();
        let s = run(&scene, None).unwrap_or_else(|e| panic!("{sets:?}: {e}"));
        let d = s.dynamics.unwrap();
        println!(
            "{sets:?}: {} Newton iterations, energy change {:.3e}, max displacement {:.3e}",
            s.newton_iterations, d.max_energy_change, s.max_displacement
        );
        assert!(d.kinetic_energy.is_finite() && d.strain_energy.is_finite());
    }
    let far = [
        (
            "solid.load[0].value".to_string(),
            "[0.0, -0.05, 0.0]".to_string(),
        ),
        ("scene.steps".into(), "60".into()),
    ];
    let e = run(&Scene::read(&path, &far).unwrap(), None).unwrap_err();
    println!("far beyond: {e}");
    assert!(e.0.contains("time step") && e.0.lines().count() == 1, "{e}");
}
