//! Shared helpers of the verification tests: manufactured solutions, observed orders,
//! and how to reach the workspace binaries and the Python checkers.

use std::f64::consts::PI;
use std::path::PathBuf;

/// Observed order between two meshes of spacing ratio `h1/h2`.
pub fn order(e1: f64, e2: f64, h1: f64, h2: f64) -> f64 {
    (e1 / e2).ln() / (h1 / h2).ln()
}

/// Divergence-free manufactured Stokes solution on `[0,1]^d` with `−μΔu = 2π²μ u`
/// (2D) or `3π²μ u` (3D), and a smooth pressure.
pub struct Manufactured {
    pub dim: usize,
    pub mu: f64,
}

impl Manufactured {
    pub fn u(&self, x: [f64; 3]) -> [f64; 3] {
        let (s, c) = (|t: f64| (PI * t).sin(), |t: f64| (PI * t).cos());
        if self.dim == 2 {
            [s(x[0]) * c(x[1]), -c(x[0]) * s(x[1]), 0.0]
        } else {
            [
                2.0 * s(x[0]) * c(x[1]) * c(x[2]),
                -c(x[0]) * s(x[1]) * c(x[2]),
                -c(x[0]) * c(x[1]) * s(x[2]),
            ]
        }
    }

    pub fn p(&self, x: [f64; 3]) -> f64 {
        (PI * x[0]).cos() * (PI * x[1]).sin() + if self.dim == 3 { x[2] * x[2] } else { 0.0 }
    }

    fn grad_p(&self, x: [f64; 3]) -> [f64; 3] {
        [
            -PI * (PI * x[0]).sin() * (PI * x[1]).sin(),
            PI * (PI * x[0]).cos() * (PI * x[1]).cos(),
            if self.dim == 3 { 2.0 * x[2] } else { 0.0 },
        ]
    }

    /// Body force `f = −μΔu + ∇p`.
    pub fn f(&self, x: [f64; 3]) -> [f64; 3] {
        let k = self.dim as f64 * PI * PI * self.mu;
        let u = self.u(x);
        let g = self.grad_p(x);
        [k * u[0] + g[0], k * u[1] + g[1], k * u[2] + g[2]]
    }
}

/// Workspace root (the parent of this crate).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// `runs/NAME` of the workspace and `--set` overrides as the scene readers take them.
pub fn scene_file(name: &str, sets: &[(&str, &str)]) -> (PathBuf, Vec<(String, String)>) {
    let sets = sets
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    (workspace_root().join("runs").join(name), sets)
}

/// Path of a workspace binary built by cargo for the integration tests.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    // target/<profile>/deps/test-xxxx -> target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} not built: run the tests with `cargo nextest run --workspace` (or build the workspace first)",
        p.display()
    );
    p
}

/// Python interpreter that has meshio (and gmsh): `$FSI_PYTHON`, else the workspace
/// `.venv` made by `.ci/run`, else `python3`.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("FSI_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = workspace_root().join(".venv/bin/python");
    if venv.exists() {
        return venv;
    }
    PathBuf::from("python3")
}

/// The child processes of `pid` (from /proc).
pub fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for t in tasks.flatten() {
            if let Ok(s) = std::fs::read_to_string(t.path().join("children")) {
                out.extend(s.split_whitespace().filter_map(|v| v.parse::<u32>().ok()));
            }
        }
    }
    out
}

/// A fresh scratch directory under the target directory.
pub fn scratch(name: &str) -> PathBuf {
    let d = workspace_root()
        .join("target")
        .join("test-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// The four plots of a study (`fem::study`) are SVG files with data in `dir`.
pub fn assert_study_plots(dir: &std::path::Path) {
    for svg in [
        "error_vs_spacing.svg",
        "error_vs_dofs.svg",
        "time_vs_dofs.svg",
        "error_vs_time.svg",
    ] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("polyline"),
            "{svg}"
        );
    }
}

/// The cases of `process` in `tests/scene-errors.toml`: each `[key, value, expected]`
/// override makes `parse` fail with one line that contains `expected`.
pub fn assert_scene_errors<T, E: std::fmt::Display>(
    process: &str,
    parse: impl Fn(&[(String, String)]) -> Result<T, E>,
) {
    let table: toml::Table =
        toml::from_str(include_str!("../scene-errors.toml")).expect("scene-errors.toml");
    let cases = table
        .get(process)
        .and_then(|c| c.as_array())
        .unwrap_or_else(|| panic!("scene-errors.toml: no list `{process}`"));
    for case in cases {
        let case: Vec<&str> = case
            .as_array()
            .map(|c| c.iter().filter_map(|v| v.as_str()).collect())
            .unwrap_or_default();
        let [key, value, expect] = case[..] else {
            panic!("scene-errors.toml: {process}: {case:?} is not [key, value, expected]");
        };
        let Err(e) = parse(&[(key.to_string(), value.to_string())]) else {
            panic!("{key} = {value} accepted");
        };
        let e = e.to_string();
        assert!(
            e.contains(expect),
            "{key} = {value}: '{e}' should name {expect}"
        );
        assert_eq!(e.lines().count(), 1, "one line: {e}");
    }
}

/// The four cell shapes of the element pairs.
pub const SHAPES: [fem::CellShape; 4] = [
    fem::CellShape::Tri,
    fem::CellShape::Quad,
    fem::CellShape::Tet,
    fem::CellShape::Hex,
];

/// Cell 1 of a curved 2 × 2 (× 2) `shape` mesh ([`mesher::wavy_box`]): its dof map
/// and values, where element tangents are checked against finite differences.
pub fn curved_cell(shape: fem::CellShape) -> (fem::DofMap, fem::fe::CellValues) {
    let mesh = mesher::wavy_box(shape, 2, 0.05).expect("wavy box");
    fem::verify::cell_values(&mesh, 1)
}

/// `len` deterministic pseudo-random bytes (xorshift from `seed`), most of them not
/// UTF-8: a file that is no format at all.
pub fn noise(len: usize, seed: u64) -> Vec<u8> {
    let mut x = seed | 1;
    (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}

/// Deterministic mutations of a valid input for the decoders' fuzz tests: `count`
/// variants of `base`, each with a few of: a flipped bit, a byte set to 0x00, 0xff or a
/// random value, a truncation, a duplicated or deleted span, random bytes inserted, a
/// digit run replaced by a huge or negative number (a length field). The same seed gives
/// the same inputs, so a failure reproduces.
pub fn mutations(base: &[u8], count: usize, seed: u64) -> Vec<Vec<u8>> {
    let mut x = seed | 1;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    (0..count)
        .map(|_| {
            let mut v = base.to_vec();
            for _ in 0..1 + next() % 4 {
                let len = v.len().max(1);
                let at = (next() as usize) % len;
                match next() % 8 {
                    0 if !v.is_empty() => v[at] ^= 1 << (next() % 8),
                    1 if !v.is_empty() => v[at] = [0x00, 0xff, next() as u8][(next() % 3) as usize],
                    2 => v.truncate(at),
                    3 if !v.is_empty() => {
                        let end = (at + 1 + (next() as usize) % 64).min(v.len());
                        let span = v[at..end].to_vec();
                        v.splice(at..at, span);
                    }
                    4 if !v.is_empty() => {
                        let end = (at + 1 + (next() as usize) % 64).min(v.len());
                        v.drain(at..end);
                    }
                    5 => {
                        let junk: Vec<u8> = (0..1 + next() % 16).map(|_| next() as u8).collect();
                        let at = at.min(v.len());
                        v.splice(at..at, junk);
                    }
                    _ => {
                        // a run of digits becomes a huge or a negative number
                        if let Some(start) = (at..v.len()).find(|&i| v[i].is_ascii_digit()) {
                            let end = (start..v.len())
                                .find(|&i| !v[i].is_ascii_digit())
                                .unwrap_or(v.len());
                            let n: &[u8] = match next() % 3 {
                                0 => b"18446744073709551615",
                                1 => b"-1",
                                _ => b"999999999999",
                            };
                            v.splice(start..end, n.iter().copied());
                        }
                    }
                }
            }
            v
        })
        .collect()
}

/// Run `decode` on every input inside `catch_unwind`: it must answer (Ok or Err), never
/// panic. Returns how many inputs were tried and how many decoded without error.
pub fn assert_never_panics(
    what: &str,
    inputs: &[Vec<u8>],
    decode: impl Fn(&[u8]) -> bool + std::panic::RefUnwindSafe,
) -> (usize, usize) {
    let mut ok = 0;
    for (k, input) in inputs.iter().enumerate() {
        match std::panic::catch_unwind(|| decode(input)) {
            Ok(true) => ok += 1,
            Ok(false) => {}
            Err(_) => panic!(
                "{what}: input {k} of {} ({} bytes) panicked: {:?}",
                inputs.len(),
                input.len(),
                String::from_utf8_lossy(&input[..input.len().min(200)])
            ),
        }
    }
    println!(
        "{what}: {} inputs, {ok} decoded, the rest refused with an error, no panic",
        inputs.len()
    );
    (inputs.len(), ok)
}
