//! The valve seat ([`solid::seat`]): a one-sided support of a region's nodes by a
//! penalty. A cantilever strip (incompressible neo-Hookean, plane strain, 20 × 2 Q2P1
//! cells, 10 × 1) lies with its lower side on a seat: pressed down by a traction on its
//! upper side it is carried by the seat and tends, as the penalty grows, to the same
//! strip on rollers (its lower side held in y), first order in 1/k; pulled up it lifts
//! off and is the free cantilever bit for bit. Bad seats are named.

use solid::run::SolidRun;
use solid::scene::Scene;
use wire::serve::Lifecycle;

const STRIP: &str = r#"
[scene]
name = "seat"
dim = 2
t_end = 1.0
steps = 1

[solid]
material = { law = "neo_hookean", g = 1.0 }
mesh = { generator = "beam", shape = "quad", cells = 2, size = [10.0, 1.0, 1.0] }
output = { vtu = false }

[[solid.boundary]]
regions = ["fixed"]
value = 0.0
"#;

/// The displacements (velocity DOFs) after the one load step, with the scene's
/// overrides, and the seat's deepest sinking (0 without a seat). Measured: the free
/// cantilever's largest displacement 0.374; on the seat, against the rollers, 3.25e-6,
/// 3.39e-7, 3.40e-8, 3.40e-9 at k = 1e1 … 1e4, each its deepest sinking.
fn solve(sets: &[(&str, &str)]) -> (Vec<f64>, f64) {
    let sets: Vec<(String, String)> = sets
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let scene = Scene::parse(STRIP, "seat", &sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"));
    let mut run = SolidRun::new(&scene, None).unwrap();
    run.begin_step().unwrap();
    run.solve().unwrap_or_else(|e| panic!("{sets:?}: {e}"));
    let depth = run.solver.seat_state().map_or(0.0, |(_, d)| d);
    let nv = run.solver.dofmap().num_velocity_dofs();
    (run.solver.state()[..nv].to_vec(), depth)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

const DOWN: (&str, &str) = (
    "solid.load",
    r#"[{ regions = ["ymax"], type = "traction", value = [0.0, -1e-4, 0.0] }]"#,
);
const UP: (&str, &str) = (
    "solid.load",
    r#"[{ regions = ["ymax"], type = "traction", value = [0.0, 1e-4, 0.0] }]"#,
);
const ROLLERS: (&str, &str) = (
    "solid.boundary",
    r#"[{ regions = ["fixed"], value = 0.0 }, { regions = ["ymin"], value = 0.0, components = [1] }]"#,
);

fn seat(k: f64) -> String {
    format!(r#"[{{ regions = ["ymin"], direction = [0.0, 1.0, 0.0], stiffness = {k:e} }}]"#)
}

#[test]
fn a_pressed_strip_rests_on_its_seat_and_a_pulled_one_lifts_off() {
    let (free, _) = solve(&[DOWN]);
    let (rollers, _) = solve(&[DOWN, ROLLERS]);
    let sag = free.iter().map(|v| v.abs()).fold(0.0, f64::max);
    println!(
        "free cantilever: largest displacement {sag:.4e}; on rollers {:.3e}",
        { rollers.iter().map(|v| v.abs()).fold(0.0, f64::max) }
    );
    let mut last = f64::INFINITY;
    for k in [1e1, 1e2, 1e3, 1e4] {
        let s = seat(k);
        let (u, depth) = solve(&[DOWN, ("solid.seat", &s)]);
        let d = max_diff(&u, &rollers);
        println!(
            "k = {k:e}: against the rollers {d:.3e}, deepest sinking {depth:.3e} (ratio {:.2})",
            last / d
        );
        // carried by the seat: it sinks far less than the free cantilever sags
        assert!(depth < 0.1 * sag, "k = {k:e}: {depth:e} against {sag:e}");
        // first order in 1/k (measured 9.61, 9.95, 10.00 from k = 1e2): the node
        // pressed hardest sinks its reaction over k, and the rest follow
        if k >= 1e2 {
            assert!(last / d > 9.5, "k = {k:e}: ratio {}", last / d);
        }
        if k >= 1e3 {
            assert!(
                (last / d - 10.0).abs() < 0.1,
                "k = {k:e}: ratio {}",
                last / d
            );
        }
        assert!(
            (depth - d).abs() <= 1e-3 * d,
            "k = {k:e}: {depth:e} against {d:e}"
        );
        last = d;
    }
    // pulled up the strip lifts off its seat: no node on it, the free cantilever exactly
    let (free_up, _) = solve(&[UP]);
    let s = seat(1e2);
    let (u, depth) = solve(&[UP, ("solid.seat", &s)]);
    assert_eq!(depth, 0.0);
    assert_eq!(u, free_up);
}

#[test]
fn bad_seats_are_refused_by_name() {
    for (value, expected) in [
        (
            r#"[{ regions = [], direction = [0.0, 1.0, 0.0], stiffness = 1.0 }]"#,
            "solid.seat[0].regions",
        ),
        (
            r#"[{ regions = ["ymin"], direction = [0.0, 0.0, 0.0], stiffness = 1.0 }]"#,
            "solid.seat[0].direction",
        ),
        (
            r#"[{ regions = ["ymin"], direction = [0.0, 1.0, 1.0], stiffness = 1.0 }]"#,
            "third component 0",
        ),
        (
            r#"[{ regions = ["ymin"], direction = [0.0, 1.0, 0.0], stiffness = -1.0 }]"#,
            "solid.seat[0].stiffness = -1",
        ),
        (
            r#"[{ regions = ["ymin"], direction = [0.0, 1.0, 0.0], stiffness = 1.0, gap = 0.1 }]"#,
            "gap",
        ),
    ] {
        let sets = vec![("solid.seat".to_string(), value.to_string())];
        let e = Scene::parse(STRIP, "seat", &sets).expect_err(value).0;
        assert!(e.contains(expected), "{value}: {e}");
    }
    let sets = vec![(
        "solid.seat".to_string(),
        r#"[{ regions = ["bottom"], direction = [0.0, 1.0, 0.0], stiffness = 1.0 }]"#.to_string(),
    )];
    let scene = Scene::parse(STRIP, "seat", &sets).unwrap();
    let e = SolidRun::new(&scene, None).err().expect("refused").0;
    assert!(
        e.contains("solid.seat[0].regions") && e.contains("bottom"),
        "{e}"
    );
}
