//! The plane-strain solid (P2+P1 triangles, Q2P1 quadrilaterals) on the scenes of
//! `runs/solid-*-2d.toml`: uniaxial tension (displacement and stress controlled) and
//! the patch test exact; bending on
//! rollers exact against plane-strain beam theory (`E' = 4G`, and
//! `4μ(λ + μ)/(λ + 2μ)` for the compressible laws); the tube and the two-layer carotid
//! against the exact and semi-analytic inflations, with observed orders; and every 2D
//! run against the same problem as a one-cell-thick 3D slab held in z (hexahedra: the
//! same discrete solution, so equal to round-off).

use solid::run::{run, Summary};
use solid::scene::Scene;

/// `runs/NAME` with the overrides `sets`.
fn scene(name: &str, sets: &[(&str, &str)]) -> Scene {
    let (path, sets) = fsi_tests::scene_file(name, sets);
    Scene::read(&path, &sets).unwrap_or_else(|e| panic!("{name} {sets:?}: {e}"))
}

fn solve(name: &str, sets: &[(&str, &str)]) -> Summary {
    let scene = scene(name, sets);
    let s = run(&scene, None).unwrap_or_else(|e| panic!("{name} {sets:?}: {e}"));
    println!(
        "{name} {sets:?}: {} {} cells, {} DOFs, {} Newton iterations, max |J-1| {:.2e}, {:.2} s, errors {}",
        s.cells,
        s.shape,
        s.dofs,
        s.newton_iterations,
        s.max_volume_change,
        s.wall_s,
        serde_json::to_string(&s.errors).unwrap()
    );
    s
}

fn errors(s: &Summary) -> solid::run::Errors {
    s.errors.clone().expect("the scene has a reference")
}

#[test]
fn plane_strain_uniaxial_tension_and_the_patch_test_are_exact() {
    for shape in ["\"quad\"", "\"tri\""] {
        for (name, extra) in [
            ("solid-uniaxial-2d.toml", None),
            // compression to stretch 0.6
            (
                "solid-uniaxial-2d.toml",
                Some(("solid.boundary[2].value", "-0.4")),
            ),
            ("solid-patch-2d.toml", None),
            // stress controlled: a follower normal stress to stretch 2, and 0.8
            ("solid-uniaxial-stress-2d.toml", None),
            (
                "solid-uniaxial-stress-2d.toml",
                Some(("solid.load[0].value", "-0.5")),
            ),
        ] {
            let mut sets = vec![("solid.mesh.shape", shape)];
            sets.extend(extra);
            let s = solve(name, &sets);
            let e = errors(&s);
            assert!(e.stress_rel.unwrap() < 1e-9, "{name} {shape}: {e:?}");
            assert!(
                e.stretch_rel.unwrap_or(0.0) < 1e-10,
                "{name} {shape}: {e:?}"
            );
            assert!(s.max_volume_change < 1e-10, "{name} {shape}");
        }
    }
}

#[test]
fn plane_strain_bending_on_rollers_is_beam_theory_with_the_plane_strain_modulus() {
    for (shape, tol) in [("\"quad\"", 1e-8), ("\"tri\"", 1e-5)] {
        for law in [
            "{ law = \"neo_hookean\", g = 1.0 }",
            "{ law = \"compressible_neo_hookean\", mu = 1.0, lambda = 1.5 }",
            "{ law = \"st_venant_kirchhoff\", mu = 1.0, lambda = 9.0 }",
        ] {
            let s = solve(
                "solid-bending-roller-2d.toml",
                &[("solid.mesh.shape", shape), ("solid.material", law)],
            );
            let e = errors(&s).deflection_rel.unwrap();
            assert!(e < tol, "{shape} {law}: {e:e}");
        }
    }
}

/// The tip deflection (the last history row) of a bending run.
fn tip(name: &str) -> f64 {
    let dir = fsi_tests::scratch(&format!("plane-strain-{}", name.replace('.', "-")));
    let scene = scene(name, &[]);
    run(&scene, Some(&dir)).unwrap();
    let history = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    let header: Vec<&str> = history.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "deflection").unwrap();
    let last = history.lines().last().unwrap();
    last.split(',').nth(col).unwrap().parse().unwrap()
}

#[test]
fn plane_strain_equals_a_held_slab() {
    // the clamped cantilever: 20 x 2 quadrilaterals against 20 x 2 x 1 hexahedra
    let (v2, v3) = (tip("solid-bending-2d.toml"), tip("solid-bending-slab.toml"));
    let rel = (v2 - v3).abs() / v3.abs();
    println!("clamped cantilever tip deflection: plane strain {v2:.12e}, slab {v3:.12e}, relative difference {rel:.1e}");
    assert!(rel < 1e-9, "{rel:e}");
    // the inflated tube and the layered, residually stressed carotid
    for (d2, d3) in [
        ("solid-tube-2d.toml", "solid-tube.toml"),
        ("solid-carotid-2d.toml", "solid-carotid.toml"),
    ] {
        let (a, b) = (errors(&solve(d2, &[])), errors(&solve(d3, &[])));
        let pairs = [
            (a.radius_rel, b.radius_rel),
            (a.outer_radius_rel, b.outer_radius_rel),
            (a.stress_rel, b.stress_rel),
            (a.axial_stress_rel, b.axial_stress_rel),
        ];
        for (x, y) in pairs {
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!(
                (x - y).abs() < 1e-9 * y.abs().max(1e-3),
                "{d2}: {x:e} vs {y:e}"
            );
        }
    }
}

#[test]
fn plane_strain_tube_converges_to_the_exact_inflation() {
    for shape in ["\"quad\"", "\"tri\""] {
        let e: Vec<solid::run::Errors> = ["[2, 2, 1]", "[4, 4, 1]", "[8, 8, 1]"]
            .iter()
            .map(|c| {
                errors(&solve(
                    "solid-tube-2d.toml",
                    &[("solid.mesh.shape", shape), ("solid.mesh.cells", c)],
                ))
            })
            .collect();
        let r: Vec<f64> = e.iter().map(|e| e.radius_rel.unwrap()).collect();
        let orders: Vec<f64> = r.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        let shown: Vec<String> = r.iter().map(|v| format!("{v:.3e}")).collect();
        println!("plane-strain tube {shape}: inner radius errors {shown:?}, orders {orders:.2?}");
        assert!(orders.iter().all(|&o| o > 1.8), "{shape}: {orders:?}");
        assert!(e[2].stress_rel.unwrap() < 0.02, "{shape}: {:?}", e[2]);
    }
}

#[test]
fn plane_strain_scene_errors_name_the_key() {
    let (path, _) = fsi_tests::scene_file("solid-tube-2d.toml", &[]);
    let text = std::fs::read_to_string(&path).unwrap();
    fsi_tests::assert_scene_errors("solid-2d", |sets| Scene::parse(&text, "tube-2d.toml", sets));
}

/// The summary's largest displacement is over the run: under the tube's half-sine load
/// the last level is unloaded (it was 1.4e-16 there), the peak level is not.
#[test]
fn the_largest_displacement_is_over_the_run() {
    let s = solve("solid-tube-2d.toml", &[]);
    println!(
        "half-sine tube: max displacement over the run {:.4e}",
        s.max_displacement
    );
    // the plane-strain tube of inner radius 1 moves by 0.44 at the peak (measured)
    assert!(s.max_displacement > 1e-3, "{}", s.max_displacement);
}
