//! The dynamic plane-strain cantilever (`runs/solid-cantilever-vibration.toml`): its
//! first natural period, fitted to the tip deflection history, against
//! Euler–Bernoulli beam theory, on three meshes.

use solid::run::run;
use solid::scene::Scene;
use std::f64::consts::PI;
use std::path::PathBuf;

/// The period of the sinusoid `a cos ωt + b sin ωt + c` that fits `(t, v)` best in least
/// squares, searched in `[0.8, 1.2] ω₀` (a grid, then golden sections).
fn fitted_period(t: &[f64], v: &[f64], omega0: f64) -> f64 {
    let misfit = |w: f64| {
        // normal equations of the three coefficients
        let rows: Vec<[f64; 3]> = t
            .iter()
            .map(|&x| [(w * x).cos(), (w * x).sin(), 1.0])
            .collect();
        let mut a = [[0.0; 3]; 3];
        let mut b = [0.0; 3];
        for (r, &y) in rows.iter().zip(v) {
            for i in 0..3 {
                b[i] += r[i] * y;
                for j in 0..3 {
                    a[i][j] += r[i] * r[j];
                }
            }
        }
        let c = solve3(a, b);
        rows.iter()
            .zip(v)
            .map(|(r, &y)| (r[0] * c[0] + r[1] * c[1] + r[2] * c[2] - y).powi(2))
            .sum::<f64>()
    };
    let (lo, hi) = (0.8 * omega0, 1.2 * omega0);
    let k = (0..=400)
        .min_by(|&i, &j| {
            let w = |k: usize| lo + (hi - lo) * k as f64 / 400.0;
            misfit(w(i)).total_cmp(&misfit(w(j)))
        })
        .unwrap();
    let h = (hi - lo) / 400.0;
    let (mut a, mut b) = (lo + h * (k as f64 - 1.0), lo + h * (k as f64 + 1.0));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (x1, x2) = (b - g * (b - a), a + g * (b - a));
        if misfit(x1) < misfit(x2) {
            b = x2;
        } else {
            a = x1;
        }
    }
    2.0 * PI / (0.5 * (a + b))
}

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    [0, 1, 2].map(|k| {
        let mut m = a;
        for i in 0..3 {
            m[i][k] = b[i];
        }
        det(m) / d
    })
}

#[test]
fn cantilever_vibration_has_the_beam_theory_period() {
    // Euler–Bernoulli, plane strain: E' = 4G, I = h³/12, A = h, L = 10, ρ = G = h = 1
    let omega_eb = 1.8751f64.powi(2) * (4.0 / 12.0 / 1e4f64).sqrt();
    let t_eb = 2.0 * PI / omega_eb;
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../runs/solid-cantilever-vibration.toml");
    let mut periods = Vec::new();
    for cells in ["1", "2", "3"] {
        let dir = fsi_tests::scratch(&format!("cantilever-vibration-{cells}"));
        let scene = Scene::read(&path, &[("solid.mesh.cells".into(), cells.into())]).unwrap();
        let s = run(&scene, Some(&dir)).unwrap();
        let history = std::fs::read_to_string(dir.join("history.csv")).unwrap();
        let header: Vec<&str> = history.lines().next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (ct, cv) = (col("time"), col("deflection"));
        // the free motion: the rows after the static start
        let (t, v): (Vec<f64>, Vec<f64>) = history
            .lines()
            .skip(2)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[ct].parse::<f64>().unwrap(), f[cv].parse::<f64>().unwrap())
            })
            .unzip();
        let period = fitted_period(&t, &v, omega_eb);
        let d = s.dynamics.as_ref().unwrap();
        println!(
            "cantilever vibration, cells {cells} ({} DOFs, {:.2} s): period {period:.3}, Euler-Bernoulli {t_eb:.3} ({:+.3} %), energy change {:.2e}",
            s.dofs,
            s.wall_s,
            100.0 * (period / t_eb - 1.0),
            d.max_energy_change
        );
        assert!(
            (period / t_eb - 1.0).abs() < 0.01,
            "cells {cells}: {period}"
        );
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
