//! Observed convergence orders of the four Crouzeix–Raviart pairs:
//! interpolation (velocity O(h^3), discontinuous pressure O(h^2)) on regular, skewed and
//! curved meshes, and steady Stokes against a manufactured solution (velocity O(h^3),
//! pressure O(h^2) in L2: inf–sup stability and the mixed assembly).

use fem::assembly::{interpolate_velocity, l2_errors, project_pressure};
use fem::fe::{default_degree, CellValues};
use fem::quadrature::Quadrature;
use fem::{CellShape, DofMap, Mesh};
use fsi_tests::{order, Manufactured};
use mesher::{box_mesh, quarter_tube, skewed_box, wavy_box, Layer};

const SHAPES: [CellShape; 4] = [
    CellShape::Tri,
    CellShape::Quad,
    CellShape::Tet,
    CellShape::Hex,
];

/// Mesh sizes (cells per edge) of the two meshes an order is observed between: the
/// coarsest pair in the asymptotic range (the P2+P1 pressure error is driven by the
/// velocity error through the bubbles and needs finer 2D meshes than Q2P1).
fn sizes(shape: CellShape, stokes: bool) -> [usize; 2] {
    match (shape, stokes) {
        (CellShape::Tri | CellShape::Quad, false) => [8, 16],
        (CellShape::Tri | CellShape::Quad, true) => [16, 32],
        (CellShape::Tet, true) => [3, 6],
        _ => [4, 8],
    }
}

fn error_cv(dm: &DofMap) -> CellValues {
    let q = Quadrature::for_shape(dm.shape, default_degree(dm.shape) + 3);
    CellValues::new(&dm.geometry, &dm.element, &q)
}

/// (velocity, pressure) relative L2 interpolation errors of a smooth field.
fn interpolation_error(mesh: &Mesh) -> (f64, f64) {
    let dm = DofMap::new(mesh);
    let mut cv = error_cv(&dm);
    let u = |x: [f64; 3]| {
        [
            (1.3 * x[0]).sin() * x[1].cos(),
            (x[0] + 2.0 * x[1]).exp() * 0.1,
            (x[2] - x[0]).cos(),
        ]
    };
    let p = |x: [f64; 3]| (2.0 * x[0] - x[1] + 0.5 * x[2]).sin();
    let mut sol = vec![0.0; dm.num_dofs()];
    interpolate_velocity(&dm, u, &mut sol);
    project_pressure(mesh, &dm, &mut cv, p, &mut sol).unwrap();
    let e = l2_errors(mesh, &dm, &mut cv, &sol, u, p).unwrap();
    (e.velocity_rel(), e.pressure_rel())
}

fn check_orders(label: &str, make: &dyn Fn(CellShape, usize) -> Mesh) {
    for shape in SHAPES {
        let [n1, n2] = sizes(shape, false);
        let (v1, p1) = interpolation_error(&make(shape, n1));
        let (v2, p2) = interpolation_error(&make(shape, n2));
        let (ov, op) = (
            order(v1, v2, 1.0 / n1 as f64, 1.0 / n2 as f64),
            order(p1, p2, 1.0 / n1 as f64, 1.0 / n2 as f64),
        );
        println!("interpolation {label:8} {:4} n={n1},{n2}: velocity {v1:.3e} {v2:.3e} order {ov:.2}; pressure {p1:.3e} {p2:.3e} order {op:.2}", shape.name());
        assert!(
            ov > 2.8,
            "{label} {shape:?}: velocity interpolation order {ov:.2}"
        );
        assert!(
            op > 1.8,
            "{label} {shape:?}: pressure projection order {op:.2}"
        );
    }
}

#[test]
fn interpolation_orders_on_regular_meshes() {
    check_orders("regular", &|s, n| {
        box_mesh(s, &[n], [0.0; 3], [1.0; 3]).unwrap()
    });
}

#[test]
fn interpolation_orders_on_skewed_meshes() {
    check_orders("skewed", &|s, n| {
        skewed_box(s, &[n], [0.0; 3], [1.0; 3], 30.0).unwrap()
    });
}

#[test]
fn interpolation_orders_on_curved_meshes() {
    check_orders("wavy", &|s, n| wavy_box(s, n, 0.08).unwrap());
    let wall = [Layer {
        name: "wall".into(),
        thickness: 1.0,
    }];
    check_orders("tube", &|s, n| {
        quarter_tube(s, 1.0, 1.0, [n, n, n], &wall).unwrap()
    });
}

fn stokes_errors(mesh: &Mesh) -> (f64, f64, usize) {
    let ms = Manufactured {
        dim: mesh.dim(),
        mu: 1.0,
    };
    let s = fem::stokes::solve_dirichlet(mesh, ms.mu, &|x| ms.f(x), &|x| ms.u(x)).unwrap();
    let mut cv = error_cv(&s.dofmap);
    let e = l2_errors(
        mesh,
        &s.dofmap,
        &mut cv,
        &s.solution,
        |x| ms.u(x),
        |x| ms.p(x),
    )
    .unwrap();
    (e.velocity_rel(), e.pressure_rel(), s.dofmap.num_dofs())
}

fn stokes_orders(label: &str, make: &dyn Fn(CellShape, usize) -> Mesh) {
    for shape in SHAPES {
        let [n1, n2] = sizes(shape, true);
        let (v1, p1, d1) = stokes_errors(&make(shape, n1));
        let (v2, p2, d2) = stokes_errors(&make(shape, n2));
        let h = |n: usize| 1.0 / n as f64;
        let (ov, op) = (order(v1, v2, h(n1), h(n2)), order(p1, p2, h(n1), h(n2)));
        println!("stokes {label:8} {:4} n={n1},{n2} dofs {d1},{d2}: velocity {v1:.3e} {v2:.3e} order {ov:.2}; pressure {p1:.3e} {p2:.3e} order {op:.2}", shape.name());
        assert!(ov > 2.7, "{label} {shape:?}: Stokes velocity order {ov:.2}");
        assert!(op > 1.7, "{label} {shape:?}: Stokes pressure order {op:.2}");
    }
}

#[test]
fn stokes_orders_on_regular_meshes() {
    stokes_orders("regular", &|s, n| {
        box_mesh(s, &[n], [0.0; 3], [1.0; 3]).unwrap()
    });
}

#[test]
fn stokes_orders_on_curved_meshes() {
    stokes_orders("wavy", &|s, n| wavy_box(s, n, 0.08).unwrap());
}
