//! Bounded fuzzing of the file decoders (issue: hardening, item 8): mutations of valid
//! inputs — flipped bits, bytes set to 0 or 0xff, truncations, duplicated and deleted
//! spans, inserted junk, digit runs made huge or negative (length and count fields) —
//! must each be decoded or refused with an error, never panic and never allocate from
//! an unchecked count. The MSH reader, the VTU reader and the scene parser here; the
//! wire decoder and the MCAP log reader in `coupler/tests/edges.rs`. Deterministic
//! seeds: a failure reproduces.

use fem::CellShape;
use fsi_tests::{assert_never_panics, mutations};

const COUNT: usize = 3000;

fn small_mesh(shape: CellShape) -> fem::Mesh {
    mesher::box_mesh(shape, &[1], [0.0; 3], [1.0; 3]).expect("box")
}

#[test]
fn the_msh_reader_never_panics() {
    for (k, shape) in [CellShape::Quad, CellShape::Tet].into_iter().enumerate() {
        let text = fem::io::msh::to_string(&small_mesh(shape)).unwrap();
        assert!(fem::io::msh::from_str(&text, "m.msh").is_ok());
        let inputs = mutations(text.as_bytes(), COUNT, 0x5eed + k as u64);
        assert_never_panics(&format!("MSH ({shape:?})"), &inputs, |b| {
            fem::io::msh::from_str(&String::from_utf8_lossy(b), "m.msh").is_ok()
        });
    }
}

#[test]
fn the_vtu_reader_never_panics() {
    let dir = fsi_tests::scratch("fuzz-vtu");
    // mutations of the file at `path`, each read as a mesh and as point data
    let fuzz = |label: &str, path: &std::path::Path, seed: u64| {
        let bytes = std::fs::read(path).unwrap();
        let inputs = mutations(&bytes, COUNT / 2, seed);
        let probe = path.with_extension("probe.vtu");
        assert_never_panics(label, &inputs, |b| {
            std::fs::write(&probe, b).unwrap();
            let mesh = fem::io::vtu::read(&probe).is_ok();
            let fields = fem::io::vtu::read_point_data(&probe).is_ok();
            mesh || fields
        });
    };
    for (k, shape) in [CellShape::Tri, CellShape::Hex].into_iter().enumerate() {
        let path = dir.join(format!("m{k}.vtu"));
        fem::io::vtu::write_mesh(&path, &small_mesh(shape)).unwrap();
        fuzz(&format!("VTU ({shape:?})"), &path, 0xfeed + k as u64);
    }
    // a result file in the compressed binary form: headers, base64 and zlib blocks
    let mesh = small_mesh(CellShape::Quad);
    let values: Vec<f64> = (0..mesh.nodes.len()).map(|n| n as f64 * 0.25).collect();
    let path = dir.join("binary.vtu");
    let field = fem::io::vtu::Field {
        name: "p",
        ncomp: 1,
        values: &values,
    };
    let binary = fem::io::vtu::Encoding::default();
    fem::io::vtu::write_fields(&path, &mesh, &[field], &[], binary).unwrap();
    assert_eq!(fem::io::vtu::read_point_data(&path).unwrap()["p"], values);
    fuzz("binary VTU", &path, 0xb64);
    // the same raw appended: offsets, unencoded headers and blocks
    let path = dir.join("appended.vtu");
    let appended = fem::io::vtu::Encoding {
        format: fem::io::vtu::VtuFormat::Appended,
        ..binary
    };
    fem::io::vtu::write_fields(&path, &mesh, &[field], &[], appended).unwrap();
    assert_eq!(fem::io::vtu::read_point_data(&path).unwrap()["p"], values);
    fuzz("appended VTU", &path, 0xa99);
}

#[test]
fn the_scene_parser_never_panics() {
    let root = fsi_tests::workspace_root();
    for (k, name) in ["beltrami.toml", "fsi-tube-ale.toml", "solid-carotid.toml"]
        .into_iter()
        .enumerate()
    {
        let text = std::fs::read(root.join("runs").join(name)).unwrap();
        let inputs = mutations(&text, COUNT, 0xabc + k as u64);
        assert_never_panics(&format!("scene {name}"), &inputs, |b| {
            fem::scene::table(&String::from_utf8_lossy(b), name, &[]).is_ok()
        });
    }
}
