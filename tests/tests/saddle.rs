//! The iterative saddle-point solve (`fem::saddle`) against the direct LU of the same
//! matrix: the backward-Euler Stokes corrections `[c₀M + A_μ, Bᵀ; B, 0]` on all four
//! element shapes, viscous (`c₀ = 0`) and mass-dominated (`c₀ μ⁻¹ h² ≫ 1`), on a mesh and
//! its refinement. The solution equals the factorization's to the Krylov tolerance, and
//! the outer iterations stay bounded under refinement (the Cahouet–Chabard Schur
//! complement is spectrally equivalent uniformly in h and c₀).

use fem::assembly::{assemble_cells, mass_diagonals};
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues};
use fem::linsolve::SparseLu;
use fem::quadrature::Quadrature;
use fem::saddle::{solve, BlockPreconditioner};
use fem::sparse::{Pattern, SparseMatrix};
use fem::{CellShape, DofMap};
use mesher::box_mesh;
use std::sync::Arc;

/// The constrained correction `A x = b` of one step from rest towards the boundary
/// velocity `g` with body force `f`; the preconditioner's data with it.
struct System {
    a: SparseMatrix,
    b: Vec<f64>,
    nv: usize,
    fixed: Vec<bool>,
    mass: Vec<f64>,
    pressure_mass: Vec<f64>,
}

fn system(shape: CellShape, n: usize, mu: f64, c0: f64) -> System {
    let mesh = box_mesh(shape, &[n], [0.0; 3], [1.0; 3]).unwrap();
    let dm = DofMap::new(&mesh);
    let pattern = Arc::new(Pattern::from_dofmap(&dm));
    let mut a = SparseMatrix::zeros(pattern);
    let nd = dm.num_dofs();
    let u = vec![0.0; nd];
    let mut r = vec![0.0; nd];
    let quad = Quadrature::for_shape(mesh.shape, default_degree(mesh.shape) + 2);
    let mut cv = CellValues::new(&dm.geometry, &dm.element, &quad);
    let d = dm.dim;
    let f = |x: [f64; 3]| [(3.0 * x[1]).sin(), x[0] * x[2] - 0.5, (2.0 * x[0]).cos()];
    assemble_cells(&mesh, &dm, &mut cv, &u, Some(&mut a), &mut r, |cv, l| {
        fem::stokes::element(mu, &f, cv, l);
        let (nv, np) = (cv.nv(), cv.np());
        let ne = nv * d + np;
        for q in 0..cv.nq() {
            for i in 0..nv {
                for j in 0..nv {
                    let m = c0 * cv.jxw[q] * cv.phi(q, i) * cv.phi(q, j);
                    for c in 0..d {
                        l.ke[(i * d + c) * ne + j * d + c] += m;
                    }
                }
            }
        }
    })
    .unwrap();
    let mut cons = Constraints::new(d);
    for node in fem::assembly::facet_vnodes(&dm, &mesh.exterior_boundary()) {
        let x = dm.vnode_coords[node];
        cons.vector(node, [x[1] * (1.0 - x[1]), 0.3 * x[0], 0.0]);
    }
    cons.dof(dm.pressure_dof(0, 0), 0.0);
    for v in r.iter_mut() {
        *v = -*v;
    }
    cons.apply_matrix_symmetric(&dm, &mut a).unwrap();
    cons.apply_rhs_symmetric(&dm, &mut r, &u);
    let fixed = cons.row_mask(&dm);
    let nv = dm.num_velocity_dofs();
    let (mass, pressure_mass) = mass_diagonals(&mesh, &dm, &mut cv).unwrap();
    System {
        a,
        b: r,
        nv,
        fixed,
        mass,
        pressure_mass,
    }
}

/// The relative difference from the LU's solution and the outer iterations.
fn compare(s: &System, mu: f64, c0: f64) -> (f64, usize) {
    let mut reference = s.b.clone();
    let mut lu = SparseLu::new(s.a.pattern.clone()).unwrap();
    lu.factor(&s.a).unwrap();
    lu.solve_in_place(&mut reference).unwrap();
    let mut prec =
        BlockPreconditioner::new(&s.a, s.nv, &s.fixed, &s.mass, &s.pressure_mass, c0, mu, 1)
            .unwrap();
    let mut x = s.b.clone();
    let o = solve(&s.a, &mut prec, |_| 1.0, &mut x, 1e-10, 300).unwrap();
    assert!(o.converged, "{o:?}");
    let res = |v: &[f64]| {
        let mut y = vec![0.0; v.len()];
        s.a.mul_vec(v, &mut y);
        let r: f64 = y.iter().zip(&s.b).map(|(a, b)| (a - b).powi(2)).sum();
        r.sqrt() / s.b.iter().map(|a| a * a).sum::<f64>().sqrt()
    };
    let (r_lu, r_it) = (res(&reference), res(&x));
    assert!(
        r_lu < 1e-11 && r_it < 1e-9,
        "residuals: LU {r_lu:e}, iterative {r_it:e}"
    );
    let diff: f64 = x.iter().zip(&reference).map(|(a, b)| (a - b).powi(2)).sum();
    let norm: f64 = reference.iter().map(|a| a * a).sum();
    (diff.sqrt() / norm.sqrt(), o.iterations)
}

#[test]
fn iterative_saddle_point_solve_equals_the_lu_with_iterations_bounded_under_refinement() {
    let mu = 0.01;
    for (shape, n) in [
        (CellShape::Tri, 4),
        (CellShape::Quad, 4),
        (CellShape::Tet, 2),
        (CellShape::Hex, 3),
    ] {
        for c0 in [0.0, 1e3] {
            let mut counts = Vec::new();
            for m in [n, 2 * n] {
                let s = system(shape, m, mu, c0);
                let (rel, its) = compare(&s, mu, c0);
                eprintln!("{shape:?} {m} cells c0 = {c0}: {its} iterations, difference {rel:.2e}");
                assert!(rel < 1e-6, "{shape:?} {m}: differs from the LU by {rel:e}");
                counts.push(its);
            }
            assert!(
                counts[1] <= 60 && 4 * counts[1] <= 5 * counts[0] + 8,
                "{shape:?} c0 = {c0}: {counts:?} iterations on the mesh and its refinement"
            );
        }
    }
}
