//! Uniaxial tension and compression of the unit cube (section 4.2.1), displacement
//! controlled, symmetry on x = 0, y = 0, z = 0: one Q2P1 hexahedron and six P2+P1
//! tetrahedra against σ_xx = G(λ² − 1/λ), volume preserved.

use fem::assembly::{assemble_cells, facet_vnodes};
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues};
use fem::linsolve::SparseLu;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{CellShape, DofMap};
use solid::kernel::{element, Params};
use solid::material::Material;
use std::sync::Arc;

#[test]
fn displacement_controlled_uniaxial_stretch_matches_the_neo_hookean_law() {
    let g = 2.0;
    let law = Material::NeoHookean { g };
    for shape in [CellShape::Hex, CellShape::Tet] {
        let mesh = mesher::box_mesh(shape, &[1], [0.0; 3], [1.0; 3]).unwrap();
        let dm = DofMap::new(&mesh);
        let pattern = Arc::new(Pattern::from_dofmap(&dm));
        let mut lu = SparseLu::new(pattern.clone()).unwrap();
        let mut a = SparseMatrix::zeros(pattern);
        let q = Quadrature::for_shape(shape, default_degree(shape));
        let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
        let n = dm.num_dofs();
        let mut u = vec![0.0; n];
        let mut r = vec![0.0; n];
        let p = Params {
            material: &law,
            fibres: &[],
            body_force: [0.0; 3],
        };
        // load paths: tension to 4 and compression to 0.6 (hexahedron), 2 and 0.6 (tets)
        let top = if shape == CellShape::Hex { 4.0 } else { 2.0 };
        for target in [top, 0.6] {
            u.fill(0.0);
            let steps = 20;
            let mut its_total = 0;
            for k in 1..=steps {
                let lam = 1.0 + (target - 1.0) * k as f64 / steps as f64;
                let mut cons = Constraints::new(3);
                for (name, comp, value) in [
                    ("xmin", 0, 0.0),
                    ("ymin", 1, 0.0),
                    ("zmin", 2, 0.0),
                    ("xmax", 0, lam - 1.0),
                ] {
                    for node in facet_vnodes(&dm, &mesh.facets_of(name).unwrap()) {
                        cons.component(node, comp, value);
                    }
                }
                cons.set_values(&dm, &mut u);
                let mut converged = false;
                for _ in 0..25 {
                    r.fill(0.0);
                    a.clear();
                    assemble_cells(&mesh, &dm, &mut cv, &u, Some(&mut a), &mut r, |cv, l| {
                        element(&p, cv, l)
                    })
                    .unwrap();
                    r.iter_mut().for_each(|v| *v = -*v);
                    cons.apply(&dm, &mut a, &mut r, &u);
                    let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
                    if norm < 1e-12 {
                        converged = true;
                        break;
                    }
                    lu.factor(&a).unwrap();
                    lu.solve_in_place(&mut r).unwrap();
                    for i in 0..n {
                        u[i] += r[i];
                    }
                    its_total += 1;
                }
                assert!(converged, "{shape:?}: stretch {lam} did not converge");
            }
            // the homogeneous deformation is in the discrete space: exact
            let lam = target;
            let t = 1.0 / lam.sqrt();
            let mut worst: f64 = 0.0;
            for (node, x) in dm.vnode_coords.iter().enumerate() {
                let e = [(lam - 1.0) * x[0], (t - 1.0) * x[1], (t - 1.0) * x[2]];
                for c in 0..3 {
                    worst = worst.max((u[node * 3 + c] - e[c]).abs());
                }
            }
            // Cauchy stress at every integration point, and J
            let (mut serr, mut jerr): (f64, f64) = (0.0, 0.0);
            let exact = g * (lam * lam - 1.0 / lam);
            for c in 0..mesh.num_cells() {
                cv.reinit(&mesh, c).unwrap();
                let vn = dm.cell_vnodes(c);
                for qp in 0..cv.nq() {
                    let mut f = [[0.0; 3]; 3];
                    for a in 0..3 {
                        f[a][a] = 1.0;
                    }
                    for (i, &nd) in vn.iter().enumerate() {
                        for a in 0..3 {
                            for b in 0..3 {
                                f[a][b] += u[nd * 3 + a] * cv.grads[qp * cv.nv() + i][b];
                            }
                        }
                    }
                    let (tau, _) = law.eval(&f, &[]);
                    let pr: f64 = (0..4)
                        .map(|k| cv.psi[qp * 4 + k] * u[dm.pressure_dof(c, k)])
                        .sum();
                    let sxx = tau[0][0] - pr;
                    let syy = tau[1][1] - pr;
                    serr = serr
                        .max((sxx - exact).abs() / exact.abs())
                        .max(syy.abs() / exact.abs());
                    jerr = jerr.max((solid::material::det(&f) - 1.0).abs());
                }
            }
            println!(
                "uniaxial {shape:?} stretch {lam}: displacement error {worst:.2e}, stress error {serr:.2e}, max |J-1| {jerr:.2e}, {its_total} Newton iterations in 20 steps"
            );
            assert!(
                worst < 1e-10 && serr < 1e-9 && jerr < 1e-10,
                "{shape:?} {lam}"
            );
        }
    }
}
