//! The valve program standalone: a hinged leaflet released from its spring's rest angle
//! in vacuum (no fluid: the multipliers zero) is the damped torsional oscillator
//! `I θ'' + c θ' + k (θ − θ_r) = 0`, `θ(0) = θ'(0) = 0`; backward Euler converges to its
//! exact solution at first order.

use std::path::Path;
use std::process::Command;

const SCENE: &str = r#"
[scene]
name = "valve-oscillator"
dim = 2
t_end = 2.0
steps = 100

[valve]
shape = { type = "leaflet", hinge = [0.0, 0.0], length = 1.0, angle_deg = 90.0, segments = 2 }
motion = "hinged"
inertia = 0.5
stiffness = 8.0
damping = 0.4
rest_angle_deg = 20.0
"#;

/// The exact angle in degrees at `t`.
fn exact(t: f64) -> f64 {
    let (i, c, k, rest) = (0.5f64, 0.4, 8.0, 20.0);
    let w0 = (k / i).sqrt();
    let zeta = c / (2.0 * (k * i).sqrt());
    let wd = w0 * (1.0 - zeta * zeta).sqrt();
    let a = zeta * w0;
    rest * (1.0 - (-a * t).exp() * ((wd * t).cos() + a / wd * (wd * t).sin()))
}

fn run(dir: &Path, steps: usize) -> Vec<(f64, f64)> {
    let scene = dir.join("valve.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.join(format!("out-{steps}"));
    let o = Command::new(env!("CARGO_BIN_EXE_valve"))
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--set", &format!("scene.steps={steps}")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("hinged valve"));
    // the polyline for ParaView, one frame per step, indexed by the pvd
    let pvd = std::fs::read_to_string(out.join("valve.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), steps);
    let text = std::fs::read_to_string(out.join("history.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[1], v[2])
        })
        .collect()
}

#[test]
fn a_released_hinged_valve_is_the_damped_oscillator_at_first_order() {
    let dir = fsi_tests::scratch("valve-oscillator");
    let mut errors = Vec::new();
    for steps in [100, 200, 400] {
        let rows = run(&dir, steps);
        assert_eq!(rows.len(), steps);
        let e = rows
            .iter()
            .map(|(t, a)| (a - exact(*t)).abs())
            .fold(0.0, f64::max);
        errors.push(e);
    }
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("largest angle error (deg) at dt = 0.02, 0.01, 0.005: {errors:?}; observed orders {orders:?}");
    assert!(errors[2] < 1.0, "{errors:?}");
    for p in orders {
        assert!((0.9..1.2).contains(&p), "order {p}");
    }
}

#[test]
fn a_bad_valve_scene_is_a_usage_error_naming_the_key() {
    let dir = fsi_tests::scratch("valve-bad");
    let scene = dir.join("valve.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_valve"))
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            dir.join("o").to_str().unwrap(),
        ])
        .args(["--set", "valve.stops_deg=[10.0, 5.0]"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("valve.stops_deg = [10, 5]: the closing stop first"),
        "{err}"
    );
}
