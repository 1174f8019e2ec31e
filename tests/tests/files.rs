//! Mesh files: what we write is read back exactly by our readers; a tetrahedral MSH 4.1
//! mesh made by Gmsh (a curved 90° bend of a tube) is imported and used. (meshio reading
//! what `mesher` writes is tested in `mesher/tests/cli.rs`.)

use fem::assembly::{l2_errors, nodal_normals};
use fem::fe::{CellValues, FacetValues};
use fem::quadrature::Quadrature;
use fem::{CellShape, DofMap, Mesh};
use fsi_tests::{scratch, workspace_root};

fn same_mesh(a: &Mesh, b: &Mesh) {
    assert_eq!(a.shape, b.shape);
    assert_eq!(a.cells, b.cells);
    assert_eq!(a.cell_tags, b.cell_tags);
    assert_eq!(a.cell_regions, b.cell_regions);
    assert_eq!(a.boundary_regions, b.boundary_regions);
    let key = |m: &Mesh| {
        let mut v: Vec<_> = m
            .boundary
            .iter()
            .map(|f| (f.cell, f.facet, f.tag))
            .collect();
        v.sort_unstable();
        v
    };
    assert_eq!(key(a), key(b));
    for (p, q) in a.nodes.iter().zip(&b.nodes) {
        assert_eq!(p, q, "coordinates round-trip exactly");
    }
}

#[test]
fn msh_and_vtu_round_trip_through_our_readers() {
    let dir = scratch("roundtrip");
    for shape in [
        CellShape::Tri,
        CellShape::Quad,
        CellShape::Tet,
        CellShape::Hex,
    ] {
        let layers = [
            mesher::Layer {
                name: "media".into(),
                thickness: 0.2,
            },
            mesher::Layer {
                name: "adventitia".into(),
                thickness: 0.1,
            },
        ];
        let m = mesher::quarter_tube(shape, 1.0, 0.5, [3, 4, 2], &layers).unwrap();
        for ext in ["msh", "vtu"] {
            let p = dir.join(format!("tube-{}.{ext}", shape.name()));
            fem::io::write_mesh(&p, &m).unwrap();
            let back = fem::io::read_mesh(&p).unwrap();
            same_mesh(&m, &back);
        }
    }
}

/// The Gmsh bend: curved P2 tetrahedra, node order converted from Gmsh's.
#[test]
fn gmsh_bent_tube_is_imported_and_used() {
    let path = workspace_root().join("tests/fixtures/bent_tube.msh");
    let mesh = fem::io::read_mesh(&path).unwrap();
    assert_eq!(mesh.shape, CellShape::Tet);
    let names: Vec<_> = mesh
        .boundary_regions
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(names, ["inlet", "outlet", "wall"]);
    let dm = DofMap::new(&mesh);
    // volume of the curved mesh against the torus section pi r^2 (pi/2) R
    let (r, big_r) = (0.5f64, 2.0f64);
    let exact = std::f64::consts::PI.powi(2) * r * r * big_r / 2.0;
    let q = Quadrature::for_shape(CellShape::Tet, 6);
    let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
    let mut vol = 0.0;
    for c in 0..mesh.num_cells() {
        cv.reinit(&mesh, c).unwrap();
        vol += cv.jxw.iter().sum::<f64>();
    }
    let rel = (vol - exact).abs() / exact;
    println!(
        "bent tube: {} tets, volume {vol:.6} vs {exact:.6}, rel {rel:.2e}",
        mesh.num_cells()
    );
    assert!(
        rel < 2e-3,
        "curved (isoparametric) volume within 0.2 %: {rel:.2e}"
    );
    // divergence theorem on the curved surface: closed, and ∮ x·n = 3 |Ω_h|
    let mut fv = FacetValues::new(&dm.geometry, &dm.element, 6);
    let (mut flux, mut closed) = (0.0, [0.0; 3]);
    for f in &mesh.boundary {
        fv.reinit(&mesh, f.cell, f.facet).unwrap();
        for qp in 0..fv.nq() {
            let (x, n, w) = (fv.x[qp], fv.normals[qp], fv.jxw[qp]);
            flux += w * (x[0] * n[0] + x[1] * n[1] + x[2] * n[2]);
            for k in 0..3 {
                closed[k] += w * n[k];
            }
        }
    }
    assert!(
        (flux - 3.0 * vol).abs() < 1e-10 * vol,
        "{flux} vs {}",
        3.0 * vol
    );
    assert!(closed.iter().all(|c| c.abs() < 1e-12));
    // the wall normals at the wall nodes are radial about the tube centreline
    let normals = nodal_normals(&mesh, &dm, &mesh.facets_of("wall").unwrap()).unwrap();
    let mut worst: f64 = 0.0;
    for (&node, n) in &normals {
        let x = dm.vnode_coords[node];
        let rho = (x[0] * x[0] + x[1] * x[1]).sqrt();
        let radial = [x[0] - big_r * x[0] / rho, x[1] - big_r * x[1] / rho, x[2]];
        let len = (radial.iter().map(|v| v * v).sum::<f64>()).sqrt();
        let cos = (0..3).map(|k| n[k] * radial[k] / len).sum::<f64>();
        worst = worst.max(1.0 - cos);
    }
    println!("bent tube: worst wall normal deviation 1 - cos = {worst:.2e}");
    assert!(worst < 0.02);
    // Stokes with an exact solution in the discrete space (linear velocity, linear
    // pressure): reproduced to round-off on the curved Gmsh mesh
    let u = |x: [f64; 3]| [x[1] + 0.5 * x[2], -x[0], 0.3 * x[0]];
    let p = |x: [f64; 3]| 2.0 * x[0] - x[2];
    let f = |_: [f64; 3]| [2.0, 0.0, -1.0];
    let s = fem::stokes::solve_dirichlet(&mesh, 1.0, &f, &u).unwrap();
    let e = l2_errors(&mesh, &s.dofmap, &mut cv, &s.solution, u, p).unwrap();
    println!(
        "bent tube Stokes: velocity {:.2e} pressure {:.2e} ({} DOFs)",
        e.velocity_rel(),
        e.pressure_rel(),
        s.dofmap.num_dofs()
    );
    assert!(e.velocity_rel() < 1e-10 && e.pressure_rel() < 1e-9);
}

/// Result files: point and cell data on a quadratic mesh, a PVD series that names them,
/// read back by meshio; a non-finite value is refused and no file is left behind.
#[test]
fn result_vtu_and_pvd_series() {
    use fem::io::vtu::{write_fields, write_pvd, Encoding, Field, Precision, VtuFormat};
    let dir = scratch("results");
    let mesh = mesher::box_mesh(CellShape::Hex, &[2], [0.0; 3], [1.0; 3]).unwrap();
    let nn = mesh.nodes.len();
    let mut entries = Vec::new();
    for step in 0..3 {
        let t = 0.1 * step as f64;
        let vel: Vec<f64> = mesh
            .nodes
            .iter()
            .flat_map(|x| [x[1] * t, -x[0], x[2]])
            .collect();
        let p: Vec<f64> = mesh.nodes.iter().map(|x| x[0] + t).collect();
        let tags: Vec<f64> = mesh.cell_tags.iter().map(|&t| t as f64).collect();
        let name = format!("flow-{step:04}.vtu");
        // the first frame as text, the second raw appended, the last inline binary
        let format = Encoding {
            format: [VtuFormat::Ascii, VtuFormat::Appended, VtuFormat::Binary][step],
            precision: Precision::Double,
        };
        write_fields(
            &dir.join(&name),
            &mesh,
            &[
                Field {
                    name: "velocity",
                    ncomp: 3,
                    values: &vel,
                },
                Field {
                    name: "pressure",
                    ncomp: 1,
                    values: &p,
                },
            ],
            &[Field {
                name: "region",
                ncomp: 1,
                values: &tags,
            }],
            format,
        )
        .unwrap();
        if step > 0 {
            // our reader gives back every bit of the binary arrays
            let path = dir.join(&name);
            let back = fem::io::vtu::read_point_data(&path).unwrap();
            assert_eq!(back["velocity"], vel);
            assert_eq!(back["pressure"], p);
            let m = fem::io::vtu::read(&path).unwrap();
            assert_eq!(m.nodes, mesh.nodes);
            assert_eq!(m.cells, mesh.cells);
        }
        if step == 1 {
            let bytes = std::fs::read(dir.join(&name)).unwrap();
            let (at, _) = bytes
                .windows(13)
                .enumerate()
                .find(|(_, w)| *w == b"<AppendedData")
                .unwrap();
            let head = String::from_utf8(bytes[..at].to_vec()).unwrap();
            let edited = |head: String| [head.as_bytes(), &bytes[at..]].concat();
            // VTK's empty elements `<DataArray .../>` read the same
            let empty = dir.join("empty-elements.vtu");
            std::fs::write(&empty, edited(head.replace(">\n</DataArray>", "/>"))).unwrap();
            assert_eq!(
                fem::io::vtu::read_point_data(&empty).unwrap()["velocity"],
                vel
            );
            assert_eq!(fem::io::vtu::read(&empty).unwrap().nodes, mesh.nodes);
            // two arrays at one offset: refused (a block could be inflated many times)
            let first = |h: &str| {
                let k = h.find("offset=\"").unwrap() + 8;
                h[k..].split('"').next().unwrap().to_string()
            };
            let pressure = head.find("Name=\"pressure\"").unwrap();
            let (a, b) = head.split_at(pressure);
            let shared = format!(
                "{a}{}",
                b.replacen(
                    &format!("offset=\"{}\"", first(b)),
                    &format!("offset=\"{}\"", first(&head)),
                    1,
                )
            );
            let twice = dir.join("shared-offset.vtu");
            std::fs::write(&twice, edited(shared)).unwrap();
            let e = fem::io::vtu::read_point_data(&twice)
                .unwrap_err()
                .to_string();
            assert!(e.contains("a second array at appended offset 0"), "{e}");
        }
        entries.push((t, name));
    }
    write_pvd(&dir.join("flow.pvd"), &entries).unwrap();
    let pvd = std::fs::read_to_string(dir.join("flow.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 3);
    assert!(pvd.contains("timestep=\"0.2\"") && pvd.contains("file=\"flow-0002.vtu\""));
    let check = r#"
import sys, meshio, numpy
m = meshio.read(sys.argv[1])
assert m.cells[0].type == "hexahedron27" and len(m.cells[0].data) == 8
v, p = m.point_data["velocity"], m.point_data["pressure"]
assert v.shape == (125, 3) and p.shape == (125,)
x, t = m.points, float(sys.argv[3])
assert numpy.array_equal(v[:, 0], t * x[:, 1]) and numpy.array_equal(v[:, 1], -x[:, 0])
assert numpy.array_equal(p, x[:, 0] + t)
if sys.argv[2] != "-":
    meshio.write(sys.argv[2], m)  # meshio's own binary: zlib, UInt32 headers
print("ok")
"#;
    // meshio reads the raw appended frame
    let r = std::process::Command::new(fsi_tests::python())
        .args([
            "-c",
            check,
            dir.join("flow-0001.vtu").to_str().unwrap(),
            "-",
            "0.1",
        ])
        .output()
        .expect("python with meshio");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let theirs = dir.join("meshio-binary.vtu");
    let r = std::process::Command::new(fsi_tests::python())
        .args([
            "-c",
            check,
            dir.join("flow-0002.vtu").to_str().unwrap(),
            theirs.to_str().unwrap(),
            "0.2",
        ])
        .output()
        .expect("python with meshio");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&theirs).unwrap();
    assert!(text.contains("vtkZLibDataCompressor") && text.contains("format=\"binary\""));
    let back = fem::io::vtu::read_point_data(&theirs).unwrap();
    let x = &mesh.nodes;
    for (n, v) in back["velocity"].chunks(3).enumerate() {
        assert_eq!(v, [x[n][1] * 0.2, -x[n][0], x[n][2]]);
    }
    // NaN: refused with the field named, nothing written
    let mut bad = vec![0.0; nn];
    bad[7] = f64::NAN;
    let e = write_fields(
        &dir.join("bad.vtu"),
        &mesh,
        &[Field {
            name: "pressure",
            ncomp: 1,
            values: &bad,
        }],
        &[],
        Encoding::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("'pressure'") && e.to_string().contains("entry 7"),
        "{e}"
    );
    assert!(!dir.join("bad.vtu").exists());
}
