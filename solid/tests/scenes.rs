//! The `runs/solid-*.toml` scenes, run through the library as the binary runs them, each
//! checked against its reference: uniaxial tension and compression (exact), the patch
//! test, bending with rollers (beam theory is exact there), the clamped cantilever, the
//! inflated tube (exact plane-strain solution), the two-layer carotid artery with
//! residual stress (the semi-analytic layered tube), and the stiff and extreme cases.

use solid::run::{run, Summary};
use solid::scene::Scene;

fn scene(name: &str, sets: &[(&str, &str)]) -> Scene {
    let (path, sets) = fsi_tests::scene_file(name, sets);
    Scene::read(&path, &sets).unwrap_or_else(|e| panic!("{name} {sets:?}: {e}"))
}

fn solve(name: &str, sets: &[(&str, &str)]) -> Summary {
    let s = run(&scene(name, sets), None).unwrap_or_else(|e| panic!("{name} {sets:?}: {e}"));
    println!(
        "{name} {sets:?}: {} {} cells, {} DOFs, {} Newton iterations, {} cutbacks, max |J-1| {:.2e}, {:.2} s, errors {:?}",
        s.cells, s.shape, s.dofs, s.newton_iterations, s.cutbacks, s.max_volume_change, s.wall_s, s.errors
    );
    s
}

fn errors(s: &Summary) -> solid::run::Errors {
    s.errors.clone().expect("the scene has a reference")
}

#[test]
fn uniaxial_scenes_reproduce_the_exact_stress_and_keep_the_volume() {
    for (name, sets) in [
        ("solid-uniaxial.toml", vec![]),
        ("solid-uniaxial.toml", vec![("solid.mesh.shape", "\"tet\"")]),
        ("solid-compression.toml", vec![]),
        (
            "solid-compression.toml",
            vec![("solid.mesh.shape", "\"tet\"")],
        ),
        ("solid-uniaxial-stress.toml", vec![]),
        (
            "solid-uniaxial-stress.toml",
            vec![("solid.load[0].value", "-0.7058")],
        ),
        ("solid-uniaxial-stress-tet.toml", vec![]),
        ("solid-patch.toml", vec![]),
    ] {
        let s = solve(name, &sets);
        let e = errors(&s);
        assert!(e.stress_rel.unwrap() < 1e-8, "{name} {sets:?}: {e:?}");
        assert!(
            e.stretch_rel.unwrap_or(0.0) < 1e-9,
            "{name} {sets:?}: {e:?}"
        );
        assert!(s.max_volume_change < 1e-9, "{name} {sets:?}");
        assert!(
            !s.warnings.iter().any(|w| w.contains("|J-1|")),
            "{:?}",
            s.warnings
        );
    }
}

/// With rollers at x = 0 the small-strain solution is quadratic: both element pairs
/// reproduce beam theory to round-off (hexahedra) or 1e-7 (tetrahedra), on one cell
/// across — no locking in bending.
#[test]
fn bending_on_rollers_matches_beam_theory_on_the_coarsest_mesh() {
    for (shape, tol) in [("\"hex\"", 1e-9), ("\"tet\"", 1e-6)] {
        let s = solve("solid-bending-roller.toml", &[("solid.mesh.shape", shape)]);
        let e = errors(&s).deflection_rel.unwrap();
        assert!(e < tol, "{shape}: {e:e}");
    }
}

/// The compressible laws on the same rollers: small-strain pure bending is quadratic for
/// any Poisson ratio, so the deflection matches `σ₁L²/(Eh)` with `E = μ(3λ + 2μ)/(λ + μ)`
/// (ν = 0.3 and 0.45 here) — the benchmarks with ν < 0.5.
#[test]
fn compressible_laws_bend_as_beam_theory_says() {
    for law in ["compressible_neo_hookean", "st_venant_kirchhoff"] {
        for (mu, lambda) in [(1.0, 1.5), (1.0, 9.0)] {
            let m = format!("{{ law = \"{law}\", mu = {mu}, lambda = {lambda} }}");
            let s = solve(
                "solid-bending-roller.toml",
                &[("solid.material", m.as_str())],
            );
            let e = errors(&s).deflection_rel.unwrap();
            assert!(e < 1e-8, "{law} mu {mu} lambda {lambda}: {e:e}");
        }
    }
}

/// The clamped cantilever of the paper: the clamp restrains the lateral (Poisson)
/// contraction, so the 3D deflection converges to a value about 1.4 % below beam
/// theory; hexahedra and tetrahedra approach it from the same side.
#[test]
fn clamped_cantilever_is_within_two_percent_of_beam_theory() {
    let hex = errors(&solve("solid-bending.toml", &[]))
        .deflection_signed
        .unwrap();
    let tet = errors(&solve(
        "solid-bending.toml",
        &[("solid.mesh.shape", "\"tet\"")],
    ))
    .deflection_signed
    .unwrap();
    assert!(hex < 0.0 && hex > -0.02, "hex {hex:e}");
    assert!(tet < 0.0 && tet > -0.03, "tet {tet:e}");
    assert!((hex - tet).abs() < 6e-3, "hex {hex:e} tet {tet:e}");
}

/// Inner radius against the exact plane-strain inflation, P/G up to 0.4: observed
/// order above 2 for both shapes; radial stress at the integration points within a few
/// percent of P; hexahedra and tetrahedra agree to O(1e-4) (the paper).
#[test]
fn tube_radii_converge_to_the_exact_inflation() {
    for shape in ["\"hex\"", "\"tet\""] {
        let coarse = errors(&solve(
            "solid-tube.toml",
            &[
                ("solid.mesh.shape", shape),
                ("solid.mesh.cells", "[2, 2, 1]"),
            ],
        ));
        let fine = errors(&solve(
            "solid-tube.toml",
            &[
                ("solid.mesh.shape", shape),
                ("solid.mesh.cells", "[4, 4, 1]"),
            ],
        ));
        let (e1, e2) = (coarse.radius_rel.unwrap(), fine.radius_rel.unwrap());
        let order = (e1 / e2).log2();
        println!("tube {shape}: inner radius error {e1:.3e} -> {e2:.3e}, order {order:.2}");
        assert!(e2 < 2e-4 && order > 1.8, "{shape}: {e1:e} {e2:e}");
        assert!(fine.stress_rel.unwrap() < 0.03, "{shape}: {fine:?}");
        assert!(fine.outer_radius_rel.unwrap() < 2e-5, "{shape}: {fine:?}");
    }
}

/// The two-layer carotid artery with residual stress (opening angle 160°) and axial
/// pre-stretch, pressure quadratic to 20 kPa: radii and the mean axial stress against
/// the semi-analytic layered tube at every step, the radial stress at 20 kPa at every
/// integration point; hexahedra and tetrahedra within 2 % of each other (Figure 20).
#[test]
fn carotid_artery_matches_the_layered_tube_and_hexahedra_agree_with_tetrahedra() {
    let coarse = [("solid.mesh.cells", "[4, 4, 1]"), ("scene.steps", "4")];
    let hex = errors(&solve("solid-carotid.toml", &coarse));
    let mut tet_sets = coarse.to_vec();
    tet_sets.push(("solid.mesh.shape", "\"tet\""));
    let tet = errors(&solve("solid-carotid.toml", &tet_sets));
    for (name, e) in [("hex", &hex), ("tet", &tet)] {
        assert!(e.radius_rel.unwrap() < 5e-4, "{name}: {e:?}");
        assert!(e.outer_radius_rel.unwrap() < 5e-4, "{name}: {e:?}");
        assert!(e.axial_stress_rel.unwrap() < 1e-3, "{name}: {e:?}");
        assert!(e.stress_rel.unwrap() < 0.06, "{name}: {e:?}");
    }
}

/// Stiff and extreme cases: each converges to the right answer or stops with an error
/// that names the level and the reason.
#[test]
fn stiff_and_extreme_cases_converge_or_stop_with_a_clear_error() {
    // a stiff solid under a small load: Newton stops at round-off of G (not rtol)
    let s = solve("solid-uniaxial-stress.toml", &[("solid.material.g", "1e9")]);
    assert!(errors(&s).stretch_rel.unwrap() < 1e-12, "{:?}", s.errors);
    // shear moduli 1 Pa .. 1 GPa with the pressure scaled alike: the same tube
    let mut radius = Vec::new();
    for g in ["1.0", "1e9"] {
        let p = format!("{}", 0.4 * g.parse::<f64>().unwrap());
        let mat = format!("{{ law = \"neo_hookean\", g = {g} }}");
        let e = errors(&solve(
            "solid-tube.toml",
            &[
                ("solid.layer[0].material", mat.as_str()),
                ("solid.load[0].value", p.as_str()),
            ],
        ));
        radius.push(e.radius_rel.unwrap());
    }
    assert!(
        (radius[0] - radius[1]).abs() < 1e-9 * radius[0].max(1e-12),
        "{radius:?}"
    );
    // a thin wall, R/h = 1000, cells of aspect ratio 200
    let e = errors(&solve(
        "solid-tube.toml",
        &[
            ("solid.layer[0].thickness", "0.001"),
            ("solid.mesh.cells", "[1, 8, 1]"),
            ("solid.load[0].value", "0.0005"),
        ],
    ));
    assert!(
        e.radius_rel.unwrap() < 1e-6 && e.stress_rel.unwrap() < 0.02,
        "{e:?}"
    );
    // strongly distorted hexahedra (nodes moved by up to 20 % of a cell), stretch 4
    let s = solve(
        "solid-patch.toml",
        &[
            ("solid.mesh.perturb", "0.2"),
            ("solid.boundary[3].value", "3.0"),
            ("scene.steps", "20"),
        ],
    );
    assert!(errors(&s).stress_rel.unwrap() < 1e-8, "{:?}", s.errors);
    // compression far beyond the paper's 23 % (stress controlled, stretch 0.3)
    let s = solve(
        "solid-uniaxial-stress.toml",
        &[("solid.load[0].value", "-3.2433")],
    );
    assert!(errors(&s).stretch_rel.unwrap() < 1e-9, "{:?}", s.errors);
    // an inverted mesh is refused before any load, naming the cell
    let e = run(
        &scene("solid-patch.toml", &[("solid.mesh.perturb", "0.24")]),
        None,
    )
    .expect_err("an inverted mesh");
    assert!(
        e.0.contains("non-positive Jacobian") && e.0.contains("cell"),
        "{e}"
    );
    // a load Newton cannot carry: the error names the level, the load factor reached
    // and the reason
    let e = run(
        &scene(
            "solid-uniaxial-stress.toml",
            &[
                ("solid.newton.max_iterations", "2"),
                ("solid.newton.min_increment", "0.01"),
            ],
        ),
        None,
    )
    .expect_err("two Newton iterations are too few");
    assert!(
        e.0.contains("load level 1") && e.0.contains("no convergence in 2 Newton iterations"),
        "{e}"
    );
}

/// Newton's convergence test fits the problem's scale: a tube wall of R/h = 10⁵ (the
/// hoop stress 10⁵ times the pressure) has its residual at round-off of the wall's
/// internal forces, 10⁻¹¹, far above `rtol` times its first residual, 4·10⁻¹⁷; it
/// converged never before (25 iterations, then cut-backs to "no convergence … residual
/// 1.2e-13, first 5.0e-11") and now stops at the round-off floor of the assembled
/// residual (fem::sparse::residual_floor); the symmetric corrections that contract
/// slowly there give way to the LU after 7 iterations, not 25.
#[test]
fn convergence_tests_fit_the_problem_scale() {
    let s = solve(
        "solid-tube.toml",
        &[
            ("solid.layer[0].thickness", "1e-5"),
            ("solid.load[0].value", "4e-6"),
            ("scene.steps", "2"),
        ],
    );
    let e = errors(&s);
    assert!(e.radius_rel.unwrap() < 1e-5, "{e:?}");
    assert!(s.newton_iterations < 25, "{}", s.newton_iterations);
}

/// Modified Newton (`solid.newton.reuse_factorization`): the inflated tube (quasi-static,
/// ten load levels) and the vibrating cantilever (dynamic, generalized-α) reach the
/// full-Newton solutions to the Newton tolerance with fewer factorizations.
#[test]
fn modified_newton_reaches_the_full_newton_solution_with_fewer_factorizations() {
    for (name, sets) in [
        ("solid-tube.toml", vec![("solid.mesh.cells", "[2, 2, 1]")]),
        (
            "solid-cantilever-vibration.toml",
            vec![("scene.steps", "40"), ("scene.t_end", "200.0")],
        ),
    ] {
        let full = solve(name, &sets);
        let mut reuse = sets.clone();
        reuse.push(("solid.newton.reuse_factorization", "true"));
        let modified = solve(name, &reuse);
        // every error measure of the scene's reference, full against modified Newton
        let measures = |s: &Summary| -> Vec<(String, f64)> {
            let v = serde_json::to_value(s.errors.as_ref().expect("a reference")).unwrap();
            v.as_object()
                .unwrap()
                .iter()
                .filter_map(|(k, x)| x.as_f64().map(|x| (k.clone(), x)))
                .collect()
        };
        let (a, b) = (measures(&full), measures(&modified));
        assert!(!a.is_empty() && a.len() == b.len(), "{a:?} {b:?}");
        let mut worst: f64 = 0.0;
        for ((k, x), (_, y)) in a.iter().zip(&b) {
            worst = worst.max((x - y).abs() / x.abs().max(1e-300));
            println!("{name}: {k} {x:.10e} (full) {y:.10e} (modified)");
        }
        println!(
            "{name}: full Newton {} iterations, {} factorizations; modified {} iterations, {} factorizations; error measures differ by {worst:.2e} (relative)",
            full.newton_iterations,
            full.factorizations,
            modified.newton_iterations,
            modified.factorizations
        );
        assert!(worst < 1e-6, "{name}: {worst:e}");
        assert!(
            2 * modified.factorizations <= full.factorizations,
            "{name}: {} against {}",
            modified.factorizations,
            full.factorizations
        );
    }
    // the ratio is checked
    let e = Scene::read(
        &fsi_tests::scene_file("solid-tube.toml", &[]).0,
        &[("solid.newton.reuse_ratio".into(), "1.5".into())],
    )
    .err()
    .unwrap()
    .0;
    assert!(e.contains("solid.newton.reuse_ratio = 1.5"), "{e}");
}

/// Fuzzing the solid's scene reader (issue: hardening, item 8): 3000 mutations each of
/// the carotid and the dynamic shear-motion scenes are read or refused with an error,
/// never a panic.
#[test]
fn the_solid_scene_reader_never_panics() {
    let root = fsi_tests::workspace_root();
    for (k, name) in ["solid-carotid.toml", "solid-shear-motion-2d.toml"]
        .into_iter()
        .enumerate()
    {
        let text = std::fs::read(root.join("runs").join(name)).unwrap();
        let inputs = fsi_tests::mutations(&text, 3000, 0x99 + k as u64);
        fsi_tests::assert_never_panics(name, &inputs, |b| {
            Scene::parse(&String::from_utf8_lossy(b), name, &[]).is_ok()
        });
    }
}

/// On tetrahedra the tube's radius check is over the positions ParaView shows (issue:
/// hardening, item 10): the mean deformed inner radius in `history.csv` — the one behind
/// `radius_rel` — is the mean of `|x + u|` over the VTU's inner-surface points at every
/// level (the P2+ face bubbles, amplitudes rather than positions, are not among them),
/// and `radius_rel` is its largest error against the exact inflation.
#[test]
fn tet_tube_radius_check_is_over_the_radii_in_the_vtu() {
    let out = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!(
        "../target/test-scratch/tet-tube-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    let sc = scene(
        "solid-tube.toml",
        &[
            ("solid.mesh.shape", "\"tet\""),
            ("solid.mesh.cells", "[2, 2, 1]"),
            ("solid.load_curve", "\"linear\""),
            ("scene.steps", "2"),
            ("solid.output.interval", "1"),
        ],
    );
    let s = run(&sc, Some(&out)).unwrap();
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let mut lines = history.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ri, ri_ref) = (col("inner_radius"), col("inner_radius_ref"));
    let mut worst = 0.0f64;
    for (level, line) in lines.enumerate() {
        let row: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        let vtu = out.join(format!("solid-{:05}.vtu", level + 1));
        let mesh = fem::io::vtu::read(&vtu).unwrap();
        let u = &fem::io::vtu::read_point_data(&vtu).unwrap()["displacement"];
        let radii: Vec<f64> = mesh
            .nodes
            .iter()
            .enumerate()
            .filter(|(_, x)| (x[0].hypot(x[1]) - 1.0).abs() < 1e-9)
            .map(|(n, x)| (x[0] + u[3 * n]).hypot(x[1] + u[3 * n + 1]))
            .collect();
        let mean = radii.iter().sum::<f64>() / radii.len() as f64;
        println!(
            "tet tube level {}: history r_i {:.12}, VTU mean over {} inner points {mean:.12}, exact {:.12}",
            level + 1,
            row[ri],
            radii.len(),
            row[ri_ref]
        );
        assert!((mean - row[ri]).abs() < 1e-12, "{mean} against {}", row[ri]);
        worst = worst.max((mean - row[ri_ref]).abs() / row[ri_ref]);
    }
    let reported = s.errors.unwrap().radius_rel.unwrap();
    assert!(
        (reported - worst).abs() < 1e-12 * worst.max(1e-300),
        "{reported} against {worst}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A compressible law changes volume by design: the free vibration of the compressible
/// neo-Hookean square (|J − 1| up to 0.17) gives no "incompressibility is poorly
/// resolved" warning (issue: hardening, item 2: it did), and reports no volume change.
#[test]
fn a_compressible_law_gives_no_incompressibility_warning() {
    let s = solve(
        "solid-free-vibration.toml",
        &[("scene.steps", "50"), ("scene.t_end", "2.0")],
    );
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.max_volume_change, 0.0);
}

/// `solid.volume_constraint` on the inflated quarter tube (plane strain): the cavity the
/// inner surface closes with the symmetry lines keeps its volume, so the uniform pressure
/// Newton solves for cancels the applied one, `p₀ = −p`, and the wall does not move;
/// without the constraint the same load inflates it. Triangles and quadrilaterals, and a
/// bad region named.
#[test]
fn a_held_cavity_cancels_a_uniform_pressure_with_its_own() {
    for shape in ["quad", "tri"] {
        let shape_set = format!("\"{shape}\"");
        let held = solve(
            "solid-tube-2d.toml",
            &[
                ("solid.mesh.shape", &shape_set),
                ("solid.volume_constraint", "{ region = \"inner\" }"),
            ],
        );
        let c = held.cavity.as_ref().expect("a cavity summary");
        println!("{shape}: cavity {c:?}");
        // the peak of the half-sine load: p = 0.4
        assert!((c.pressure_min + 0.4).abs() < 1e-14, "{shape}: {c:?}");
        assert!(c.max_abs_volume_change < 1e-14, "{shape}: {c:?}");
        assert!(
            held.max_displacement < 1e-14,
            "{shape}: {}",
            held.max_displacement
        );
        // Newton on the bordered system: one correction and the check per step
        assert!(
            held.newton_iterations <= 2 * 10,
            "{}",
            held.newton_iterations
        );
        let free = solve("solid-tube-2d.toml", &[("solid.mesh.shape", &shape_set)]);
        assert!(free.cavity.is_none());
        assert!(free.max_displacement > 0.1, "{}", free.max_displacement);
    }
    let bad = solid::run::run(
        &scene(
            "solid-tube-2d.toml",
            &[("solid.volume_constraint", "{ region = \"lumen\" }")],
        ),
        None,
    );
    let e = bad.expect_err("refused").0;
    assert!(
        e.contains("solid.volume_constraint.region") && e.contains("lumen"),
        "{e}"
    );
}
