//! The `mesher` command line: what it writes is read by the Python package meshio (cell
//! counts, cell types, region tags and names), and bad arguments give one line and exit
//! code 2.

use fem::CellShape;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

fn mesher(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mesher"))
        .args(args)
        .output()
        .expect("run mesher")
}

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace")
        .to_path_buf()
}

/// Python with meshio: `$FSI_PYTHON`, else the workspace `.venv` made by `.ci/run`, else
/// `python3`.
fn python() -> PathBuf {
    if let Ok(p) = std::env::var("FSI_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = workspace_root().join(".venv/bin/python");
    if venv.exists() {
        venv
    } else {
        PathBuf::from("python3")
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = workspace_root()
        .join("target/test-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

const MESHIO_CHECK: &str = r#"
import sys, json, meshio, numpy
path, expect = sys.argv[1], json.loads(sys.argv[2])
m = meshio.read(path)
types = {}
for block in m.cells:
    types[block.type] = types.get(block.type, 0) + len(block.data)
assert types == expect["types"], (types, expect["types"])
if path.endswith(".msh"):
    tags = m.cell_data["gmsh:physical"]
    names = {name: int(v[0]) for name, v in m.field_data.items()}
    assert names == expect["names"], (names, expect["names"])
else:
    tags = m.cell_data["region"]
counts = {}
for block, t in zip(m.cells, tags):
    for v in numpy.asarray(t).ravel():
        key = block.type + ":" + str(int(v))
        counts[key] = counts.get(key, 0) + 1
assert counts == expect["tags"], (counts, expect["tags"])
assert len(m.points) == expect["points"], (len(m.points), expect["points"])
print("ok", path)
"#;

fn meshio_type(shape: CellShape) -> &'static str {
    match shape {
        CellShape::Line => "line3",
        CellShape::Tri => "triangle6",
        CellShape::Quad => "quad9",
        CellShape::Tet => "tetra10",
        CellShape::Hex => "hexahedron27",
    }
}

fn json_map<V: std::fmt::Display>(m: &BTreeMap<String, V>) -> String {
    let items: Vec<String> = m.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
    format!("{{{}}}", items.join(", "))
}

#[test]
fn meshio_reads_what_mesher_writes() {
    let dir = scratch("meshio");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["box", "--dim", "2", "--cells", "3,2", "--shape", "tri"],
            "box-tri",
        ),
        (
            vec!["box", "--dim", "2", "--cells", "3", "--shape", "quad"],
            "box-quad",
        ),
        (
            vec![
                "box", "--dim", "3", "--cells", "2", "--shape", "tet", "--min", "-1",
            ],
            "box-tet",
        ),
        (
            vec![
                "skewed", "--dim", "3", "--cells", "2", "--shape", "hex", "--angle", "20",
            ],
            "skewed-hex",
        ),
        (
            vec!["beam", "--shape", "hex", "--cells-length", "5"],
            "beam-hex",
        ),
        (
            vec![
                "lumen",
                "--radius",
                "1.5",
                "--cells-core",
                "2",
                "--length",
                "2",
            ],
            "lumen-hex",
        ),
        (
            vec![
                "tube",
                "--shape",
                "tet",
                "--inner-radius",
                "0.71",
                "--layer",
                "media:0.26",
                "--layer",
                "adventitia:0.13",
                "--cells-radial",
                "3",
                "--cells-circ",
                "4",
            ],
            "tube-tet",
        ),
    ];
    for (args, name) in cases {
        for ext in ["msh", "vtu"] {
            let out = dir.join(format!("{name}.{ext}"));
            let mut a = args.clone();
            let o = out.to_str().unwrap().to_string();
            a.extend(["--out", &o]);
            let r = mesher(&a);
            assert!(
                r.status.success(),
                "mesher {a:?}: {}",
                String::from_utf8_lossy(&r.stderr)
            );
            // what meshio must find, from our own reader
            let mesh = fem::io::read_mesh(&out).unwrap();
            let ct = meshio_type(mesh.shape);
            let ft = meshio_type(mesh.shape.facet_shape());
            let mut tags = BTreeMap::new();
            for &t in &mesh.cell_tags {
                *tags.entry(format!("{ct}:{t}")).or_insert(0) += 1;
            }
            for f in &mesh.boundary {
                *tags.entry(format!("{ft}:{}", f.tag)).or_insert(0) += 1;
            }
            let names: BTreeMap<_, _> = mesh
                .cell_regions
                .iter()
                .chain(&mesh.boundary_regions)
                .map(|r| (r.name.clone(), r.tag))
                .collect();
            let expect = format!(
                "{{\"types\": {{\"{ct}\": {}, \"{ft}\": {}}}, \"tags\": {}, \"names\": {}, \"points\": {}}}",
                mesh.num_cells(),
                mesh.boundary.len(),
                json_map(&tags),
                json_map(&names),
                mesh.nodes.len()
            );
            let r = Command::new(python())
                .args(["-c", MESHIO_CHECK, out.to_str().unwrap(), &expect])
                .output()
                .expect("run python with meshio (see .ci/run)");
            assert!(
                r.status.success(),
                "meshio check of {}: {}{}",
                out.display(),
                String::from_utf8_lossy(&r.stdout),
                String::from_utf8_lossy(&r.stderr)
            );
        }
    }
}

#[test]
fn mesh_counts_match_the_paper() {
    // section 4.1.1: 2 to 10 cells per edge give 48 to 6000 tetrahedra; Figure 8
    let dir = scratch("counts");
    for (n, tets) in [("2", 48), ("10", 6000)] {
        let out = dir.join(format!("t{n}.msh"));
        let r = mesher(&[
            "box",
            "--dim",
            "3",
            "--cells",
            n,
            "--shape",
            "tet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(r.status.success());
        assert!(String::from_utf8_lossy(&r.stdout).contains(&format!("{tets} tet cells")));
        assert_eq!(fem::io::read_mesh(&out).unwrap().num_cells(), tets);
    }
}

#[test]
fn bad_arguments_give_one_line_and_exit_code_2() {
    let out = scratch("badargs").join("m.msh");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (
            vec![
                "box", "--dim", "3", "--cells", "2", "--shape", "pent", "--out", o,
            ],
            "quad, tri, hex, tet",
        ),
        (
            vec![
                "box", "--dim", "2", "--cells", "2", "--shape", "hex", "--out", o,
            ],
            "--dim",
        ),
        (
            vec![
                "box", "--dim", "5", "--cells", "2", "--shape", "hex", "--out", o,
            ],
            "--dim",
        ),
        (
            vec!["box", "--dim", "3", "--shape", "hex", "--out", o],
            "--cells",
        ),
        (
            vec![
                "box", "--dim", "3", "--cells", "2", "--shape", "hex", "--out", "m.stl",
            ],
            ".msh, .vtu",
        ),
        (
            vec![
                "box", "--dim", "3", "--cells", "2,3", "--shape", "hex", "--out", o,
            ],
            "cell counts",
        ),
        (
            vec![
                "skewed", "--dim", "3", "--cells", "2", "--shape", "hex", "--angle", "95", "--out",
                o,
            ],
            "angle",
        ),
        (
            vec!["tube", "--shape", "hex", "--layer", "media", "--out", o],
            "NAME:THICKNESS",
        ),
        (
            vec![
                "box", "--dim", "3", "--cells", "1000", "--shape", "hex", "--out", o,
            ],
            "a mesh of 1.000e9 cells and 8.012e9 nodes would need about 380.2 GiB",
        ),
        (
            vec![
                "box", "--dim", "2", "--cells", "2", "--shape", "quad", "--min", "1", "--max",
                "-1", "--out", o,
            ],
            "box extent [1, -1] in direction 0: allowed finite min < max",
        ),
        (
            vec![
                "skewed", "--dim", "3", "--cells", "2", "--shape", "hex", "--angle", "10", "--max",
                "0", "--out", o,
            ],
            "allowed finite min < max",
        ),
    ] {
        let r = mesher(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{args:?}: one line, got {err}"
        );
        assert!(
            err.contains(needle),
            "{args:?}: '{err}' should name {needle}"
        );
    }
    assert!(!out.exists(), "nothing written on bad input");
    let r = mesher(&["convert", "/nonexistent.msh", o]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("/nonexistent.msh"));
}

/// Files that are not ASCII MSH or VTU — random bytes, a binary MSH, an empty file, a
/// JSON file — are named with what they are and what is read, exit code 1, no panic.
#[test]
fn unreadable_mesh_files_are_named() {
    let dir = scratch("unreadable");
    // deterministic "random" bytes (xorshift), most of them not UTF-8
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let noise: Vec<u8> = (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    let mut binary_msh = b"$MeshFormat\n4.1 1 8\n".to_vec();
    binary_msh.extend_from_slice(&[1, 0, 0, 0, 0xff, 0xfe, 0x80]);
    binary_msh.extend_from_slice(b"\n$EndMeshFormat\n");
    for (file, bytes, needle) in [
        ("noise.msh", noise.clone(), "not a Gmsh MSH file"),
        ("noise.vtu", noise, "not a VTK XML file"),
        ("binary.msh", binary_msh, "binary MSH is not supported"),
        ("empty.msh", Vec::new(), "not a Gmsh MSH file"),
        ("empty.vtu", Vec::new(), "not a VTK XML file"),
        ("json.vtu", b"{\"cells\": 4}".to_vec(), "not a VTK XML file"),
    ] {
        let path = dir.join(file);
        std::fs::write(&path, bytes).unwrap();
        let r = mesher(&["info", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{file}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{file}: one line, got {err}");
        assert!(
            err.contains(file) && err.contains(needle),
            "{file}: '{err}' should name {needle}"
        );
    }
}

const GMSH_CHECK: &str = r#"
import sys, gmsh
path, volume = sys.argv[1], float(sys.argv[2])
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(path)
total, worst = 0.0, float("inf")
for etype in gmsh.model.mesh.getElementTypes(dim=gmsh.model.getDimension()):
    pts, w = gmsh.model.mesh.getIntegrationPoints(etype, "Gauss6")
    _, dets, _ = gmsh.model.mesh.getJacobians(etype, pts)
    nq = len(w)
    for k, d in enumerate(dets):
        total += d * w[k % nq]
        worst = min(worst, d)
gmsh.finalize()
assert worst > 0, f"non-positive Jacobian {worst}: node order wrong"
assert abs(total - volume) < 1e-10 * volume, (total, volume)
print("ok", path, total)
"#;

/// Our volume of a mesh file, by quadrature on the isoparametric cells.
fn volume(path: &std::path::Path) -> f64 {
    let mesh = fem::io::read_mesh(path).unwrap();
    let dm = fem::DofMap::new(&mesh);
    let q = fem::quadrature::Quadrature::for_shape(mesh.shape, 6);
    let mut cv = fem::fe::CellValues::new(&dm.geometry, &dm.element, &q);
    (0..mesh.num_cells())
        .map(|c| {
            cv.reinit(&mesh, c).unwrap();
            cv.jxw.iter().sum::<f64>()
        })
        .sum()
}

/// Gmsh itself reads our MSH 4.1 files: positive Jacobians at its own quadrature points
/// (so our tetra10/hexahedron27 node order is Gmsh's), the same volume as ours, and the
/// exact volume of the box and, to the isoparametric error, of the quarter annulus.
#[test]
fn gmsh_reads_what_mesher_writes_with_positive_jacobians() {
    let dir = scratch("gmsh");
    let quarter_annulus = std::f64::consts::PI / 4.0 * (4.0 - 1.0);
    for (args, exact) in [
        (
            vec!["box", "--dim", "3", "--cells", "2", "--shape", "tet"],
            1.0,
        ),
        (
            vec![
                "skewed", "--dim", "3", "--cells", "2", "--shape", "hex", "--angle", "20",
            ],
            1.0,
        ),
        (
            vec!["box", "--dim", "2", "--cells", "3", "--shape", "quad"],
            1.0,
        ),
        (
            vec!["tube", "--shape", "hex", "--cells-circ", "8"],
            quarter_annulus,
        ),
        (
            vec!["tube", "--shape", "tet", "--cells-circ", "8"],
            quarter_annulus,
        ),
        (
            vec!["tube", "--dim", "2", "--shape", "tri", "--cells-circ", "8"],
            quarter_annulus,
        ),
    ] {
        let exact: f64 = exact;
        let out = dir.join(format!("{}-{}.msh", args[0], args.len()));
        let mut a = args.clone();
        let o = out.to_str().unwrap().to_string();
        a.extend(["--out", &o]);
        assert!(mesher(&a).status.success());
        let ours = volume(&out);
        assert!(
            (ours - exact).abs() < 1e-5 * exact,
            "{a:?}: {ours} vs {exact}"
        );
        let r = Command::new(python())
            .args(["-c", GMSH_CHECK, &o, &ours.to_string()])
            .output()
            .expect("run python with gmsh (see .ci/run)");
        assert!(
            r.status.success(),
            "gmsh check of {o} ({a:?}): {}{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        );
    }
}

/// `mesher info FILE | head` and the like: a closed pipe on stdout ends the program
/// quietly with success (it panicked with "failed printing to stdout").
#[test]
fn a_closed_stdout_pipe_is_not_a_panic() {
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    let fixture = workspace_root().join("tests/fixtures/bent_tube.msh");
    let o = Command::new(env!("CARGO_BIN_EXE_mesher"))
        .args(["info", fixture.to_str().unwrap()])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("run mesher");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && !err.contains("panicked"),
        "{:?} {err}",
        o.status
    );
}
