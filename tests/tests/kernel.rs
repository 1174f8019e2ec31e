//! Assembly, constraints, boundary integrals and the linear solver, against exact answers.

use fem::assembly::{assemble_cells, facet_vnodes, l2_errors, nodal_normals, Local};
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues, FacetValues};
use fem::linsolve::SparseLu;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{CellShape, DofMap, Mesh};
use fsi_tests::order;
use mesher::{structured, Layer, BOX_FACES};
use std::sync::Arc;

const SHAPES: [CellShape; 4] = [
    CellShape::Tri,
    CellShape::Quad,
    CellShape::Tet,
    CellShape::Hex,
];

/// Rotation by 30° about the axis (1,1,1)/√3 in 3D, about z in 2D.
fn rotation(dim: usize) -> [[f64; 3]; 3] {
    let th = 30f64.to_radians();
    let (c, s) = (th.cos(), th.sin());
    if dim == 2 {
        return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = 1.0 / 3f64.sqrt();
    let a = [k, k, k];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let cross = match (i, j) {
                (0, 1) => -a[2],
                (0, 2) => a[1],
                (1, 0) => a[2],
                (1, 2) => -a[0],
                (2, 0) => -a[1],
                (2, 1) => a[0],
                _ => 0.0,
            };
            r[i][j] = c * f64::from(u8::from(i == j)) + s * cross + (1.0 - c) * a[i] * a[j];
        }
    }
    r
}

fn rot(r: &[[f64; 3]; 3], x: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2])
}

fn rot_t(r: &[[f64; 3]; 3], x: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[0][i] * x[0] + r[1][i] * x[1] + r[2][i] * x[2])
}

/// Newton step from zero for the Stokes problem with constraints; returns the solution.
fn solve(
    mesh: &Mesh,
    dm: &DofMap,
    cons: &Constraints,
    f: &dyn Fn([f64; 3]) -> [f64; 3],
) -> Vec<f64> {
    let pattern = Arc::new(Pattern::from_dofmap(dm));
    let mut a = SparseMatrix::zeros(pattern.clone());
    let n = dm.num_dofs();
    let u = vec![0.0; n];
    let mut r = vec![0.0; n];
    let q = Quadrature::for_shape(mesh.shape, default_degree(mesh.shape) + 2);
    let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
    assemble_cells(mesh, dm, &mut cv, &u, Some(&mut a), &mut r, |cv, l| {
        fem::stokes::element(1.0, f, cv, l)
    })
    .unwrap();
    r.iter_mut().for_each(|v| *v = -*v);
    cons.apply(dm, &mut a, &mut r, &u);
    let mut lu = SparseLu::new(pattern).unwrap();
    lu.factor(&a).unwrap();
    lu.solve_in_place(&mut r).unwrap();
    r
}

/// Poiseuille flow in a channel inclined by a rotation, with the centre plane (and in 3D
/// the side planes) as slip planes: normal velocity prescribed on inclined boundaries
/// (eq. 4). The solution lies in the discrete spaces: exact to round-off.
#[test]
fn slip_on_inclined_planes_reproduces_poiseuille_exactly() {
    for shape in SHAPES {
        let dim = shape.dim();
        let r = rotation(dim);
        let len = 3.0;
        let map = move |s: [f64; 3]| rot(&r, [len * s[0], s[1], if dim == 3 { s[2] } else { 0.0 }]);
        let counts = if dim == 2 { [4, 3, 1] } else { [3, 2, 2] };
        let mesh = structured(
            shape,
            counts,
            &map,
            &BOX_FACES,
            &|_| 0,
            &["channel".to_string()],
        )
        .unwrap();
        let dm = DofMap::new(&mesh);
        // local coordinates: s along, t across (t = 0 centre plane, t = 1 wall)
        let u_exact = move |x: [f64; 3]| {
            let l = rot_t(&r, x);
            rot(&r, [1.0 - l[1] * l[1], 0.0, 0.0])
        };
        let p_exact = move |x: [f64; 3]| -2.0 * rot_t(&r, x)[0];
        let mut cons = Constraints::new(dim);
        let mut dirichlet = vec!["xmin", "xmax", "ymax"];
        let mut slip = vec!["ymin"];
        if dim == 3 {
            slip.extend(["zmin", "zmax"]);
        }
        for name in &slip {
            let facets = mesh.facets_of(name).unwrap();
            for (node, n) in nodal_normals(&mesh, &dm, &facets).unwrap() {
                cons.normal(node, n, 0.0);
            }
        }
        // Dirichlet after slip: at shared nodes the slip direction holds first and the
        // full vector completes it (same exact data)
        for name in dirichlet.drain(..) {
            for node in facet_vnodes(&dm, &mesh.facets_of(name).unwrap()) {
                cons.vector(node, u_exact(dm.vnode_coords[node]));
            }
        }
        cons.dof(dm.pressure_dof(0, 0), 0.0);
        let sol = solve(&mesh, &dm, &cons, &|_| [0.0; 3]);
        let q = Quadrature::for_shape(shape, default_degree(shape) + 2);
        let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
        let e = l2_errors(&mesh, &dm, &mut cv, &sol, u_exact, p_exact).unwrap();
        println!(
            "inclined Poiseuille {:4}: velocity {:.2e} pressure {:.2e}",
            shape.name(),
            e.velocity_rel(),
            e.pressure_rel()
        );
        assert!(
            e.velocity_rel() < 1e-11,
            "{shape:?} velocity {:.2e}",
            e.velocity_rel()
        );
        assert!(
            e.pressure_rel() < 1e-10,
            "{shape:?} pressure {:.2e}",
            e.pressure_rel()
        );
    }
}

/// Circular Couette flow between the curved walls of the quarter annulus (Stokes):
/// `u_θ = A r + B / r`, normal and tangential components prescribed separately on the
/// curved walls with the isoparametric nodal normals.
#[test]
fn normal_and_tangential_constraints_on_curved_walls_converge() {
    let (a, b) = (-1.0 / 3.0, 4.0 / 3.0);
    let u_exact = move |x: [f64; 3]| {
        let r = (x[0] * x[0] + x[1] * x[1]).sqrt();
        let ut = a * r + b / r;
        [-ut * x[1] / r, ut * x[0] / r, 0.0]
    };
    let wall = [Layer {
        name: "fluid".into(),
        thickness: 1.0,
    }];
    for shape in SHAPES {
        let dim = shape.dim();
        let ns = if dim == 2 { [4, 8] } else { [2, 4] };
        let mut errs = Vec::new();
        for n in ns {
            let mesh = mesher::quarter_tube(shape, 1.0, 0.5, [n, 2 * n, 1], &wall).unwrap();
            let dm = DofMap::new(&mesh);
            let mut cons = Constraints::new(dim);
            for name in ["inner", "outer"] {
                let facets = mesh.facets_of(name).unwrap();
                for (node, nrm) in nodal_normals(&mesh, &dm, &facets).unwrap() {
                    cons.normal(node, nrm, 0.0);
                    cons.tangential(node, nrm, u_exact(dm.vnode_coords[node]));
                }
            }
            let mut ends = vec!["xsym", "ysym"];
            if dim == 3 {
                ends.extend(["zmin", "zmax"]);
            }
            for name in ends {
                for node in facet_vnodes(&dm, &mesh.facets_of(name).unwrap()) {
                    cons.vector(node, u_exact(dm.vnode_coords[node]));
                }
            }
            cons.dof(dm.pressure_dof(0, 0), 0.0);
            let sol = solve(&mesh, &dm, &cons, &|_| [0.0; 3]);
            let q = Quadrature::for_shape(shape, default_degree(shape) + 2);
            let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
            let e = l2_errors(&mesh, &dm, &mut cv, &sol, u_exact, |_| 0.0).unwrap();
            errs.push(e.velocity_rel());
        }
        let o = order(errs[0], errs[1], 2.0, 1.0);
        println!(
            "Couette {:4} n={:?}: velocity {:.2e} {:.2e} order {o:.2}",
            shape.name(),
            ns,
            errs[0],
            errs[1]
        );
        assert!(o > 2.5, "{shape:?}: order {o:.2}");
    }
}

/// Boundary integrals on the curved tube: closed surface, divergence theorem to round-off,
/// inner surface area and pressure-load resultant against the exact cylinder.
#[test]
fn boundary_integrals_on_curved_facets() {
    let (ri, l) = (1.0, 0.5);
    let wall = [Layer {
        name: "wall".into(),
        thickness: 1.0,
    }];
    for shape in [
        CellShape::Tet,
        CellShape::Hex,
        CellShape::Tri,
        CellShape::Quad,
    ] {
        let dim = shape.dim();
        let mut area_err = Vec::new();
        for n in [2, 4] {
            let mesh = mesher::quarter_tube(shape, ri, l, [n, 2 * n, n], &wall).unwrap();
            let dm = DofMap::new(&mesh);
            let q = Quadrature::for_shape(shape, 6);
            let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
            let vol: f64 = (0..mesh.num_cells())
                .map(|c| {
                    cv.reinit(&mesh, c).unwrap();
                    cv.jxw.iter().sum::<f64>()
                })
                .sum();
            let mut fv = FacetValues::new(&dm.geometry, &dm.element, 6);
            let (mut flux, mut closed) = (0.0, [0.0; 3]);
            for f in &mesh.boundary {
                fv.reinit(&mesh, f.cell, f.facet).unwrap();
                for k in 0..fv.nq() {
                    let (x, nn) = (fv.x[k], fv.normals[k]);
                    flux += fv.jxw[k] * (0..dim).map(|i| x[i] * nn[i]).sum::<f64>();
                    for i in 0..3 {
                        closed[i] += fv.jxw[k] * nn[i];
                    }
                }
            }
            assert!(
                (flux - dim as f64 * vol).abs() < 1e-12,
                "{shape:?}: {flux} vs {}",
                dim as f64 * vol
            );
            assert!(
                closed.iter().all(|c| c.abs() < 1e-12),
                "{shape:?}: {closed:?}"
            );
            // inner surface: area (length in 2D) and resultant of a unit pressure
            let (mut area, mut force) = (0.0, [0.0; 3]);
            for f in mesh.facets_of("inner").unwrap() {
                fv.reinit(&mesh, f.cell, f.facet).unwrap();
                for k in 0..fv.nq() {
                    area += fv.jxw[k];
                    for i in 0..3 {
                        force[i] -= fv.jxw[k] * fv.normals[k][i];
                    }
                }
            }
            let depth = if dim == 3 { l } else { 1.0 };
            let exact = std::f64::consts::FRAC_PI_2 * ri * depth;
            area_err.push((area - exact).abs() / exact);
            // p n pointing into the lumen: resultant of -n is +ri*depth*(1,1)
            for comp in force.iter().take(2) {
                assert!(
                    (comp - ri * depth).abs() < 5e-3 * ri * depth,
                    "{shape:?}: {force:?}"
                );
            }
        }
        let o = order(area_err[0], area_err[1], 2.0, 1.0);
        println!(
            "tube {:4}: inner area error {:.2e} {:.2e} order {o:.2}",
            shape.name(),
            area_err[0],
            area_err[1]
        );
        assert!(o > 3.5, "{shape:?}: isoparametric area order {o:.2}");
    }
}

/// The Stokes element: residual and Jacobian from one routine agree (directional finite
/// difference) and the Jacobian is symmetric (saddle point).
#[test]
fn element_jacobian_matches_residual_and_is_symmetric() {
    for shape in SHAPES {
        let mesh = mesher::wavy_box(shape, 2, 0.05).unwrap();
        let dm = DofMap::new(&mesh);
        let q = Quadrature::for_shape(shape, default_degree(shape));
        let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
        cv.reinit(&mesh, 1).unwrap();
        let n = dm.dofs_per_cell();
        let f = |x: [f64; 3]| [x[1], x[0] * x[2], 1.0];
        let state: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.4)
            .collect();
        let dir: Vec<f64> = (0..n)
            .map(|i| ((i * 104729) % 17) as f64 / 17.0 - 0.5)
            .collect();
        let eval = |s: &[f64]| {
            let (mut ke, mut re) = (vec![0.0; n * n], vec![0.0; n]);
            fem::stokes::element(
                2.0,
                &f,
                &cv,
                &mut Local {
                    state: s,
                    ke: &mut ke,
                    re: &mut re,
                },
            );
            (ke, re)
        };
        let worst = fem::verify::jacobian_mismatch(&state, &dir, 1e-6, eval);
        assert!(worst < 1e-7, "{shape:?}: relative mismatch {worst:.2e}");
        let (ke, _) = eval(&state);
        let scale = ke.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for a in 0..n {
            for b in 0..n {
                assert!((ke[a * n + b] - ke[b * n + a]).abs() < 1e-12 * scale);
            }
        }
    }
}

/// The symbolic factorization is reused for new values; singular and non-finite matrices
/// give an error, not a NaN solution.
#[test]
fn lu_reuses_the_symbolic_factorization_and_reports_singular_systems() {
    let mesh = mesher::box_mesh(CellShape::Quad, &[3], [0.0; 3], [1.0; 3]).unwrap();
    let dm = DofMap::new(&mesh);
    let pattern = Arc::new(Pattern::from_dofmap(&dm));
    assert!(pattern.is_structurally_symmetric());
    let n = pattern.n;
    let mut lu = SparseLu::new(pattern.clone()).unwrap();
    // a diagonally dominant nonsymmetric matrix on the pattern, two value sets
    for scale in [1.0, 3.0] {
        let mut a = SparseMatrix::zeros(pattern.clone());
        for i in 0..n {
            for k in pattern.row_ptr[i]..pattern.row_ptr[i + 1] {
                let j = pattern.col_idx[k];
                a.values[k] = if i == j {
                    50.0 * scale
                } else {
                    ((i + 2 * j) % 5) as f64 * 0.1 - 0.2
                };
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut b = vec![0.0; n];
        a.mul_vec(&x, &mut b);
        lu.factor(&a).unwrap();
        lu.solve_in_place(&mut b).unwrap();
        let err = x
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "solve error {err}");
    }
    assert_eq!(lu.stats.factorizations, 2);
    // singular: a zero row
    let mut a = SparseMatrix::zeros(pattern.clone());
    for i in 1..n {
        a.values[pattern.find(i, i).unwrap()] = 1.0;
    }
    let mut b = vec![1.0; n];
    let singular = lu.factor(&a).and_then(|_| lu.solve_in_place(&mut b));
    assert!(
        singular.is_err(),
        "a singular matrix must not give a solution"
    );
    a.values[0] = f64::NAN;
    let e = lu.factor(&a).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
}

/// A traction boundary (the outlet of a Poiseuille channel, `t = σ·n` of the exact
/// solution) assembled with `assemble_facets`: the pressure level is then fixed by the
/// traction and the exact solution is reproduced to round-off, pressure included.
#[test]
fn traction_outlet_by_facet_assembly_reproduces_poiseuille() {
    use fem::assembly::assemble_facets;
    for shape in SHAPES {
        let dim = shape.dim();
        let (len, mu, p_out) = (2.0, 0.7, 3.0);
        let mesh = mesher::box_mesh(shape, &[3], [0.0; 3], [1.0; 3]).unwrap();
        // stretch to the channel [0, len] x [0, 1] (x [0, 1])
        let mut mesh = mesh;
        mesh.nodes.iter_mut().for_each(|x| x[0] *= len);
        let dm = DofMap::new(&mesh);
        let u_exact = |x: [f64; 3]| [1.0 - x[1] * x[1], 0.0, 0.0];
        let p_exact = move |x: [f64; 3]| p_out + 2.0 * mu * (len - x[0]);
        // traction σ·n at x = len, n = e_x: (−p + 2μ ∂u/∂x, μ ∂u/∂y, 0) = (−p, −2μy, 0)
        let traction = move |x: [f64; 3]| [-p_exact(x), -2.0 * mu * x[1], 0.0];
        let pattern = Arc::new(Pattern::from_dofmap(&dm));
        let mut a = SparseMatrix::zeros(pattern.clone());
        let n = dm.num_dofs();
        let u = vec![0.0; n];
        let mut r = vec![0.0; n];
        let q = Quadrature::for_shape(shape, default_degree(shape));
        let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
        assemble_cells(&mesh, &dm, &mut cv, &u, Some(&mut a), &mut r, |cv, l| {
            fem::stokes::element(mu, &|_| [0.0; 3], cv, l)
        })
        .unwrap();
        let mut fv = FacetValues::new(&dm.geometry, &dm.element, 6);
        let outlet = mesh.facets_of("xmax").unwrap();
        assemble_facets(&mesh, &dm, &mut fv, &outlet, &u, None, &mut r, |fv, l| {
            // residual −∫ t·w dΓ
            let d = fv.dim;
            for qp in 0..fv.nq() {
                let t = traction(fv.x[qp]);
                for i in 0..fv.tab().nv {
                    for c in 0..d {
                        l.re[i * d + c] -= fv.jxw[qp] * t[c] * fv.phi(qp, i);
                    }
                }
            }
        })
        .unwrap();
        let mut cons = Constraints::new(dim);
        let mut walls = vec!["xmin", "ymin", "ymax"];
        if dim == 3 {
            walls.extend(["zmin", "zmax"]);
        }
        for name in walls {
            for node in facet_vnodes(&dm, &mesh.facets_of(name).unwrap()) {
                let x = dm.vnode_coords[node];
                if name.starts_with('z') {
                    cons.component(node, 2, 0.0); // slip side walls: only w = 0
                } else {
                    cons.vector(node, u_exact(x));
                }
            }
        }
        r.iter_mut().for_each(|v| *v = -*v);
        cons.apply(&dm, &mut a, &mut r, &u);
        let mut lu = SparseLu::new(pattern).unwrap();
        lu.factor(&a).unwrap();
        lu.solve_in_place(&mut r).unwrap();
        // absolute pressure (no mean adjustment): compare the constant coefficients
        let mut worst: f64 = 0.0;
        for c in 0..mesh.num_cells() {
            cv.reinit(&mesh, c).unwrap();
            for qp in 0..cv.nq() {
                let ph: f64 = (0..cv.np())
                    .map(|k| cv.psi[qp * cv.np() + k] * r[dm.pressure_dof(c, k)])
                    .sum();
                worst = worst.max((ph - p_exact(cv.x[qp])).abs());
            }
        }
        let e = l2_errors(&mesh, &dm, &mut cv, &r, u_exact, p_exact).unwrap();
        println!(
            "traction outlet {:4}: velocity {:.2e}, max |p_h - p| {worst:.2e}",
            shape.name(),
            e.velocity_rel()
        );
        assert!(
            e.velocity_rel() < 1e-11 && worst < 1e-10,
            "{shape:?}: {} {worst}",
            e.velocity_rel()
        );
    }
}
