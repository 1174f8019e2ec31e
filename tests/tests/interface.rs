//! Interfaces as spaces (`fem::interface`): the consistent nodal forces of a traction,
//! condensed onto the exchange (geometry) nodes, keep the total force and the moment of
//! the boundary integral to round-off on curved P2+ tetrahedral and Q2 hexahedral walls
//! (bubbles included), and the extension of nodal values reproduces the geometry space.

use fem::interface::{total, Interface};
use fem::{CellShape, DofMap, Mesh};
use mesher::Layer;

fn tube(shape: CellShape) -> Mesh {
    let wall = [Layer {
        name: "wall".into(),
        thickness: 0.3,
    }];
    mesher::quarter_tube(shape, 1.0, 2.0, [1, 3, 2], &wall).unwrap()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(v: [f64; 3]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A traction that varies over the wall: a pressure growing along z plus a shear.
fn traction(x: [f64; 3], n: [f64; 3]) -> [f64; 3] {
    let p = 2.0 + x[2] * x[2] - 0.5 * x[0] * x[1];
    [
        -p * n[0] + 0.3 * x[2],
        -p * n[1] - 0.2 * x[0] * x[2],
        -p * n[2] + 0.1,
    ]
}

#[test]
fn condensed_forces_keep_the_total_force_and_moment_of_the_boundary_integral() {
    for shape in [CellShape::Tet, CellShape::Hex] {
        let mesh = tube(shape);
        let dm = DofMap::new(&mesh);
        for region in ["inner", "outer", "zmax"] {
            let mut iface = Interface::new(&mesh, &dm, region).unwrap();
            let forces = iface.traction_forces(&mesh, &dm, traction).unwrap();
            let exact = iface.integrate(&mesh, traction).unwrap();
            let moment = iface
                .integrate(&mesh, |x, n| cross(x, traction(x, n)))
                .unwrap();
            let sum = total(&forces);
            let m: Vec<[f64; 3]> = iface
                .nodes
                .iter()
                .zip(&forces)
                .map(|(&k, f)| cross(mesh.nodes[k], *f))
                .collect();
            let msum = total(&m);
            let ef = norm([0, 1, 2].map(|a| sum[a] - exact[a])) / norm(exact);
            let em = norm([0, 1, 2].map(|a| msum[a] - moment[a])) / norm(moment);
            // the bubbles' share, as a transfer that dropped them would lose it
            let bubbles = iface.vnodes.len() - iface.nodes.len();
            let mut f = vec![[0.0; 3]; dm.num_vnodes()];
            let mut fv = fem::fe::FacetValues::new(
                &dm.geometry,
                &dm.element,
                fem::fe::default_degree(shape),
            );
            for bf in &iface.facets {
                fv.reinit(&mesh, bf.cell, bf.facet).unwrap();
                let vn = dm.cell_vnodes(bf.cell);
                for q in 0..fv.nq() {
                    let s = traction(fv.x[q], fv.normals[q]);
                    for l in dm.element.facet_nodes(bf.facet) {
                        for a in 0..3 {
                            f[vn[l]][a] += fv.phi(q, l) * fv.jxw[q] * s[a];
                        }
                    }
                }
            }
            let dropped = total(&iface.nodes.iter().map(|&k| f[k]).collect::<Vec<_>>());
            let ed = norm([0, 1, 2].map(|a| dropped[a] - exact[a])) / norm(exact);
            println!(
                "{shape:?} {region}: {} exchange nodes, {bubbles} bubbles; total force error {ef:.1e}, moment error {em:.1e}; without the bubbles' forces {ed:.1e}",
                iface.len()
            );
            assert!(
                ef < 1e-13 && em < 1e-13,
                "{shape:?} {region}: {ef:e} {em:e}"
            );
            if shape == CellShape::Tet {
                assert!(bubbles > 0 && ed > 1e-2, "{shape:?} {region}: {ed:e}");
            } else {
                assert_eq!(bubbles, 0);
            }
        }
    }
}

#[test]
fn extension_reproduces_the_geometry_space_at_the_bubbles() {
    for shape in [CellShape::Tet, CellShape::Hex] {
        let mesh = tube(shape);
        let dm = DofMap::new(&mesh);
        let iface = Interface::new(&mesh, &dm, "inner").unwrap();
        // the position is in the geometry space: its extension is the bubbles' position
        let x: Vec<[f64; 3]> = iface.nodes.iter().map(|&k| mesh.nodes[k]).collect();
        let ext = iface.extend(&x);
        assert_eq!(ext.len(), iface.vnodes.len());
        let worst = ext
            .iter()
            .map(|(v, e)| norm([0, 1, 2].map(|a| e[a] - dm.vnode_coords[*v][a])))
            .fold(0.0, f64::max);
        println!("{shape:?}: extension of x to the wall's velocity nodes off by {worst:.1e}");
        assert!(worst < 1e-14, "{shape:?}: {worst:e}");
    }
}

#[test]
fn an_unknown_region_is_named_with_the_regions_there_are() {
    let mesh = tube(CellShape::Hex);
    let dm = DofMap::new(&mesh);
    let e = Interface::new(&mesh, &dm, "lumen").unwrap_err().to_string();
    assert!(e.contains("\"lumen\"") && e.contains("inner"), "{e}");
}
