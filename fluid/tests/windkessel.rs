//! Windkessel (RCR) and resistance outlets, implicit in the fluid's Newton
//! (`[[fluid.windkessel]]`): a 2D channel with a parabolic inflow of known flow `Q(t)`
//! (incompressible: the outlet's flow is the inflow's) and an RCR outlet
//! `P = R_p Q + P_c`, `C dP_c/dt = Q − (P_c − P_d)/R_d`.
//!
//! - steady flow: `P = Q (R_p + R_d) + P_d`, and the outlet's mean pressure is `P`
//!   (the fully developed outflow has no viscous normal stress);
//! - a step in flow: `P_c` relaxes to `P_d + R_d Q` with the time constant `R_d C` (the
//!   backward-Euler recursion to round-off, the exponential to the scheme's error);
//! - a sinusoidal flow: in the periodic state `P` has the RCR impedance's amplitude and
//!   phase, `Z = R_p + R_d / (1 + iωR_dC)`.

use fluid::run::run;
use fluid::scene::Scene;

const CHANNEL: &str = include_str!("../../runs/windkessel-channel.toml");

fn columns(path: &std::path::Path) -> std::collections::HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: std::collections::HashMap<String, Vec<f64>> =
        names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for l in lines {
        for (n, v) in names.iter().zip(l.split(',')) {
            cols.get_mut(n).unwrap().push(v.parse().unwrap());
        }
    }
    cols
}

fn run_scene(name: &str, sets: &[(&str, &str)]) -> (std::path::PathBuf, fluid::run::Summary) {
    let sets: Vec<(String, String)> = sets
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let s = Scene::parse(CHANNEL, "windkessel.toml", &sets).unwrap();
    let dir = std::env::temp_dir().join(format!("fluid-windkessel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let sum = run(&s, Some(&dir)).unwrap();
    (dir, sum)
}

#[test]
fn steady_flow_through_an_rcr_outlet_gives_q_times_the_resistances() {
    let (dir, sum) = run_scene("steady", &[("fluid.time_scheme", "\"steady\"")]);
    let w = columns(&dir.join("windkessel.csv"));
    let b = columns(&dir.join("boundaries.csv"));
    let q = w["xmax.flow"][0];
    let p = w["xmax.pressure"][0];
    let expect = q * (0.5 + 2.0) + 1.0;
    println!(
        "steady: Q = {q:.12} (inflow {:.12}), P = {p:.12} against Q (R_p + R_d) + P_d = {expect:.12}; outlet mean pressure {:.12}; {} Newton iterations",
        -b["xmin.flow"][0],
        b["xmax.pressure"][0],
        sum.newton_iterations
    );
    assert!((q - 1.0).abs() < 1e-12, "Q = {q}");
    assert!((q + b["xmin.flow"][0]).abs() < 1e-12);
    assert!((p - expect).abs() < 1e-11, "{p} against {expect}");
    assert!(
        (b["xmax.pressure"][0] - p).abs() < 1e-9,
        "the traction's pressure"
    );
    // the history's plots against time, one line per region
    for svg in ["boundaries-flow.svg", "boundaries-pressure.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("xmin") && text.contains("xmax"),
            "{svg}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    // the outlet's term is in the Jacobian: with a proximal resistance 200 times larger,
    // Newton on the full Jacobian needs no more iterations than with the converged
    // pressure prescribed as a plain traction (4 on this channel: the convective term
    // from the zero start)
    let (dir, sum) = run_scene(
        "steady-jacobian",
        &[
            ("fluid.time_scheme", "\"steady\""),
            ("fluid.newton.matrix", "\"jacobian\""),
            ("fluid.windkessel[0].proximal_resistance", "100.0"),
        ],
    );
    let p = columns(&dir.join("windkessel.csv"))["xmax.pressure"][0];
    let traction = CHANNEL.split("[[fluid.windkessel]]").next().unwrap().to_string()
        + &format!("[[fluid.boundary]]\nregions = [\"xmax\"]\ntype = \"traction\"\nvalue = {{ pressure = {p} }}\n");
    let sets = [
        ("fluid.time_scheme".to_string(), "\"steady\"".to_string()),
        (
            "fluid.newton.matrix".to_string(),
            "\"jacobian\"".to_string(),
        ),
    ];
    let plain = run(&Scene::parse(&traction, "t.toml", &sets).unwrap(), None).unwrap();
    println!(
        "steady, R_p = 100, Newton on the Jacobian: {} iterations (P = {p:.6}); the same pressure as a plain traction: {}",
        sum.newton_iterations, plain.newton_iterations
    );
    assert!((p - (100.0 + 2.0) * 1.0 - 1.0).abs() < 1e-9, "{p}");
    assert!(
        sum.newton_iterations <= plain.newton_iterations,
        "{}",
        sum.newton_iterations
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_step_in_flow_relaxes_with_the_time_constant_rd_c() {
    let (dir, sum) = run_scene("step", &[]);
    let w = columns(&dir.join("windkessel.csv"));
    let (pc, q, t) = (&w["xmax.pc"], &w["xmax.flow"], &w["t"]);
    let (rd, c, pd, dt) = (2.0, 0.2, 1.0, 0.01);
    let tau = rd * c;
    // the backward-Euler recursion from P_c(0) = P_d
    let (mut prev, mut worst_recursion, mut worst_exp) = (pd, 0.0f64, 0.0f64);
    for k in 0..pc.len() {
        let next = (c / dt * prev + q[k] + pd / rd) / (c / dt + 1.0 / rd);
        worst_recursion = worst_recursion.max((pc[k] - next).abs());
        prev = pc[k];
        let exact = pd + rd * q[k] * (1.0 - (-t[k] / tau).exp());
        worst_exp = worst_exp.max((pc[k] - exact).abs() / (rd * q[k]));
    }
    // the time constant fitted to the decay of P_c towards P_d + R_d Q
    let inf = pd + rd * q[0];
    let fit = |k: usize| (inf - pc[k]).ln();
    let (k0, k1) = (10, 60);
    let tau_fit = -(t[k1] - t[k0]) / (fit(k1) - fit(k0));
    println!(
        "step: P_c against the backward-Euler recursion {worst_recursion:.1e}, against P_d + R_d Q (1 − exp(−t/R_dC)) {worst_exp:.2e} of R_d Q; fitted time constant {tau_fit:.5} against R_d C = {tau} ({:+.2} %); {} Newton iterations in {} steps",
        100.0 * (tau_fit / tau - 1.0),
        sum.newton_iterations,
        sum.steps
    );
    // (the CSV carries 11 digits)
    assert!(worst_recursion < 1e-9, "{worst_recursion:e}");
    assert!(worst_exp < 0.02, "{worst_exp}");
    assert!((tau_fit / tau - 1.0).abs() < 0.015, "{tau_fit}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sinusoidal_flow_gives_the_rcr_impedance() {
    let omega = 2.0 * std::f64::consts::PI;
    let (rp, rd) = (0.5, 2.0);
    // ω R_d C = 1: Z = R_p + R_d / (1 + i) = 1.5 − i
    let c = 1.0 / (omega * rd);
    let (dir, sum) = run_scene(
        "sine",
        &[
            ("fluid.time_scheme", "\"bdf2\""),
            ("scene.t_end", "4.0"),
            ("scene.steps", "400"),
            ("fluid.windkessel[0].capacitance", &c.to_string()),
            ("fluid.boundary[0].value.omega", &omega.to_string()),
        ],
    );
    let w = columns(&dir.join("windkessel.csv"));
    let (p, q, t) = (&w["xmax.pressure"], &w["xmax.flow"], &w["t"]);
    // least squares of the last period: P = a cos ωt + b sin ωt + m
    let last: Vec<usize> = (0..t.len()).filter(|&k| t[k] > 3.0 + 1e-9).collect();
    let basis = |k: usize| [(omega * t[k]).cos(), (omega * t[k]).sin(), 1.0];
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &k in &last {
        let f = nalgebra::Vector3::from(basis(k));
        ata += f * f.transpose();
        atb += f * p[k];
    }
    let x = ata.lu().solve(&atb).unwrap();
    let (amp, phase) = ((x[0] * x[0] + x[1] * x[1]).sqrt(), x[1].atan2(x[0]));
    // Q = cos ωt; P − P_d = Re(Z e^{iωt}) = |Z| cos(ωt + arg Z): a = |Z| cos arg Z, b = −|Z| sin arg Z
    let z_re = rp + rd / (1.0 + (omega * rd * c).powi(2));
    let z_im = -rd * omega * rd * c / (1.0 + (omega * rd * c).powi(2));
    let (z_abs, z_arg) = ((z_re * z_re + z_im * z_im).sqrt(), z_im.atan2(z_re));
    let q_amp = last.iter().map(|&k| q[k].abs()).fold(0.0, f64::max);
    println!(
        "sine: |P| = {amp:.5} against |Z| Q = {:.5} ({:+.3} %), phase {:.3}° against arg Z = {:.3}°, mean {:.5} (P_d = 1); {} Newton iterations in {} steps",
        z_abs * q_amp,
        100.0 * (amp / (z_abs * q_amp) - 1.0),
        -phase.to_degrees(),
        z_arg.to_degrees(),
        x[2],
        sum.newton_iterations,
        sum.steps
    );
    assert!((amp / (z_abs * q_amp) - 1.0).abs() < 0.01);
    assert!((-phase - z_arg).abs().to_degrees() < 1.0);
    assert!((x[2] - 1.0).abs() < 1e-2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_windkessel_parameters_are_named() {
    for (key, value, expect) in [
        (
            "fluid.windkessel[0].distal_resistance",
            "0.0",
            "distal_resistance = 0",
        ),
        (
            "fluid.windkessel[0].capacitance",
            "-1.0",
            "capacitance = -1",
        ),
        ("fluid.windkessel[0].region", "\"ymax\"", "has a velocity"),
    ] {
        let e = Scene::parse(CHANNEL, "w.toml", &[(key.to_string(), value.to_string())])
            .map(|_| ())
            .unwrap_err();
        assert!(e.0.contains(expect), "{key}: {}", e.0);
    }
    let s = Scene::parse(
        CHANNEL,
        "w.toml",
        &[("fluid.windkessel[0].region".into(), "\"nowhere\"".into())],
    )
    .unwrap();
    let e = fluid::solver::FluidSolver::new(&s).map(|_| ()).unwrap_err();
    assert!(
        e.0.contains("fluid.windkessel") && e.0.contains("nowhere"),
        "{}",
        e.0
    );
}
