//! The `solid` binary: what a run writes (summary, history, profile, VTU/PVD read back
//! by meshio), `study`, and one clear error with a non-zero exit for bad input.

use std::path::Path;
use std::process::Command;

fn solid(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_solid"))
        .args(args)
        .current_dir(fsi_tests::workspace_root())
        .output()
        .expect("run solid")
}

fn text(o: &std::process::Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("summary.json"))
        .expect("summary.json parses")
}

#[test]
fn run_writes_summary_history_profile_and_vtu_that_meshio_reads() {
    let dir = fsi_tests::scratch("solid-run");
    let out = dir.to_str().unwrap();
    let o = solid(&[
        "run",
        "runs/solid-carotid.toml",
        "--out",
        out,
        "--set",
        "solid.mesh.cells=[2, 2, 1]",
        "--set",
        "scene.steps=2",
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("[solid] step 3/3"), "progress: {stderr}");
    let s = json(&dir.join("summary.json"));
    for key in [
        "wall_s",
        "dofs",
        "steps",
        "newton_iterations",
        "max_volume_change",
        "assembly_s",
        "factor_s",
    ] {
        assert!(s[key].is_number(), "summary.json lacks {key}: {s}");
    }
    assert_eq!(s["steps"], 3, "initial equilibrium and two pressure levels");
    assert!(s["errors"]["radius_rel"].as_f64().unwrap() < 1e-3, "{s}");
    let history = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    assert_eq!(history.lines().count(), 4, "{history}");
    let profile = std::fs::read_to_string(dir.join("profile.csv")).unwrap();
    assert!(profile.starts_with("r,sigma_rr,"), "{profile}");
    let pvd = std::fs::read_to_string(dir.join("solid.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 3);
    // the radial stress at the inner surface is about -P, the wall moved outwards
    let check = r#"
import sys, meshio, numpy
m = meshio.read(sys.argv[1])
assert m.cells[0].type == "hexahedron27", m.cells[0].type
u = m.point_data["displacement"]
s = m.cell_data["cauchy_stress"][0].reshape(-1, 3, 3)
assert u.shape[1] == 3 and numpy.isfinite(u).all() and numpy.isfinite(s).all()
assert numpy.allclose(s, s.transpose(0, 2, 1), atol=1e-9 * abs(s).max())
x = m.points + u
r0 = numpy.hypot(m.points[:, 0], m.points[:, 1])
r1 = numpy.hypot(x[:, 0], x[:, 1])
assert (r1[r0 < r0.min() + 1e-9] > r0.min()).all()
print("ok", len(m.cells[0].data))
"#;
    let r = Command::new(fsi_tests::python())
        .args(["-c", check, dir.join("solid-00003.vtu").to_str().unwrap()])
        .output()
        .expect("python with meshio");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

#[test]
fn study_writes_the_table_and_the_plots() {
    let dir = fsi_tests::scratch("solid-study");
    let o = solid(&[
        "study",
        "runs/solid-bending-roller.toml",
        "--cells",
        "1,2",
        "--shapes",
        "hex",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    let csv = std::fs::read_to_string(dir.join("study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    fsi_tests::assert_study_plots(&dir);
}

#[test]
fn bad_input_gives_one_clear_error_and_a_non_zero_exit() {
    let dir = fsi_tests::scratch("solid-bad");
    let out = dir.to_str().unwrap();
    for (args, code, expect) in [
        (
            vec!["--set", "solid.material.g=-2.0"],
            2,
            "solid.material.g",
        ),
        (
            vec!["--set", "solid.mesh.shape=\"prism\""],
            2,
            "allowed hex, tet",
        ),
        (
            vec!["--set", "solid.boundary[9].value=0"],
            2,
            "has 4 entries",
        ),
        (
            vec!["--set", "solid.load_curve=\"cubic\""],
            2,
            "solid.load_curve",
        ),
        (
            vec!["--set", "solid.boundary[0].regions=[\"nowhere\"]"],
            1,
            "solid.boundary[0].regions",
        ),
        (
            vec![
                "--set",
                "solid.newton.max_iterations=1",
                "--set",
                "solid.newton.min_increment=0.1",
            ],
            1,
            "load level 1",
        ),
    ] {
        let mut a = vec!["run", "runs/solid-uniaxial.toml", "--out", out];
        a.extend(args.iter());
        let o = solid(&a);
        let (_, stderr) = text(&o);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert_eq!(
            stderr.lines().filter(|l| l.starts_with("solid: ")).count(),
            1,
            "{args:?}: one error line: {stderr}"
        );
    }
    let o = solid(&["run", "runs/missing.toml", "--out", out]);
    assert_eq!(o.status.code(), Some(2));
    let o = solid(&["--help"]);
    assert!(o.status.success() && text(&o).0.contains("summary.json"));
}
