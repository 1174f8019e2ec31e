//! The thick-walled quarter tube under internal pressure (section 5.1.1), isotropic
//! neo-Hookean, plane strain, against the exact inflation of an incompressible
//! neo-Hookean tube.
//!
//! Exact solution (derived here): with no axial stretch, incompressibility gives
//! `r² = R² + c` for a constant c; with `λ_θ = r/R = 1/λ_r` and
//! `σ_θθ − σ_rr = G(λ_θ² − λ_θ⁻²)`, radial equilibrium `dσ_rr/dr = (σ_θθ − σ_rr)/r`
//! integrated from the inner (`σ_rr = −P`) to the outer (`σ_rr = 0`) radius gives, with
//! `s = r²`, `P/G = ½ ∫ (1/(s−c) − 1/s + c/s²) ds`, i.e.
//! `P/G = ½ [ln(R²/r²) − c/r²]` between `r_i` and `r_o`.

use fem::constraints::Constraints;
use fem::{CellShape, DofMap};
use solid::material::Material;
use solid::solver::Problem;

fn pressure_of(c: f64, ri: f64, ro: f64, g: f64) -> f64 {
    let term = |rr: f64| {
        let r2 = rr * rr + c;
        (rr * rr / r2).ln() - c / r2
    };
    0.5 * g * (term(ro) - term(ri))
}

/// c with P(c) = p (bisection; P grows with c).
fn exact_c(p: f64, ri: f64, ro: f64, g: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 10.0 * ri * ri);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if pressure_of(mid, ri, ro, g) < p {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// (inner-radius error, outer-radius error, max |σ_rr + P|/P on the inner surface,
/// max |σ_rr|/P on the outer surface)
fn solve(shape: CellShape, cells: [usize; 3], p: f64) -> (f64, f64, f64, f64) {
    let (ri, ro, g) = (1.0, 2.0, 1.0);
    let wall = [mesher::Layer {
        name: "wall".into(),
        thickness: ro - ri,
    }];
    let mesh = mesher::quarter_tube(shape, ri, 0.25, cells, &wall).unwrap();
    let law = Material::NeoHookean { g };
    let xsym = mesh.facets_of("xsym").unwrap();
    let ysym = mesh.facets_of("ysym").unwrap();
    let cons = move |dm: &DofMap, _s: f64| {
        let mut c = Constraints::new(3);
        for node in fem::assembly::facet_vnodes(dm, &xsym) {
            c.component(node, 0, 0.0);
        }
        for node in fem::assembly::facet_vnodes(dm, &ysym) {
            c.component(node, 1, 0.0);
        }
        for node in 0..dm.num_vnodes() {
            c.component(node, 2, 0.0); // plane strain
        }
        c
    };
    let problem = Problem {
        pressures: vec![(mesh.facets_of("inner").unwrap(), p)],
        max_iterations: 20,
        rtol: 1e-11,
        min_increment: 1e-4,
        ..Problem::new(&mesh, &law, &cons)
    };
    let out = problem.solve(8).unwrap();
    // deformed inner and outer radii at the geometry nodes of those surfaces
    let radius = |name: &str| {
        let nodes = fem::assembly::facet_vnodes(&out.dofmap, &mesh.facets_of(name).unwrap());
        let mut worst: f64 = 0.0;
        let c = exact_c(p, ri, ro, g);
        for node in nodes {
            let x = out.dofmap.vnode_coords[node];
            let (px, py) = (x[0] + out.state[node * 3], x[1] + out.state[node * 3 + 1]);
            let r0 = (x[0] * x[0] + x[1] * x[1]).sqrt();
            let exact = (r0 * r0 + c).sqrt();
            worst = worst.max(((px * px + py * py).sqrt() - exact).abs() / exact);
        }
        worst
    };
    // radial (normal) Cauchy stress on the deformed surfaces
    let dm = &out.dofmap;
    let deg = fem::fe::default_degree(shape);
    let mut fv = fem::fe::FacetValues::new(&dm.geometry, &dm.element, deg);
    let q = fem::quadrature::Quadrature::for_shape(shape, deg);
    let mut cv = fem::fe::CellValues::new(&dm.geometry, &dm.element, &q);
    let mut traction = |name: &str, target: f64| {
        let mut worst: f64 = 0.0;
        for f in mesh.facets_of(name).unwrap() {
            fv.reinit(&mesh, f.cell, f.facet).unwrap();
            cv.reinit(&mesh, f.cell).unwrap();
            let vn = dm.cell_vnodes(f.cell);
            let nv = dm.nodes_per_cell;
            for qp in 0..fv.nq() {
                let mut fm = [[0.0; 3]; 3];
                for a in 0..3 {
                    fm[a][a] = 1.0;
                }
                for (i, &node) in vn.iter().enumerate() {
                    for a in 0..3 {
                        for b in 0..3 {
                            fm[a][b] += out.state[node * 3 + a] * fv.grads[qp * nv + i][b];
                        }
                    }
                }
                let (tau, _) = law.eval(&fm, &[]);
                let mut psi = [0.0; 4];
                cv.psi_at(fv.x[qp], &mut psi);
                let pr: f64 = (0..4)
                    .map(|k| psi[k] * out.state[dm.pressure_dof(f.cell, k)])
                    .sum();
                let (finv, _) = fem::fe::inverse(3, &fm);
                let n = fem::fe::push_forward(&finv, 3, fv.normals[qp]);
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let n = n.map(|v| v / len);
                let mut snn = 0.0;
                for a in 0..3 {
                    for b in 0..3 {
                        snn += n[a] * (tau[a][b] - if a == b { pr } else { 0.0 }) * n[b];
                    }
                }
                worst = worst.max((snn - target).abs() / p);
            }
        }
        worst
    };
    let (si, so) = (traction("inner", -p), traction("outer", 0.0));
    (radius("inner"), radius("outer"), si, so)
}

#[test]
fn inflated_tube_radii_converge_to_the_exact_solution() {
    let p = 0.6;
    let c = exact_c(p, 1.0, 2.0, 1.0);
    println!(
        "exact: r_i = {:.6}, r_o = {:.6} at P/G = {p}",
        (1.0 + c).sqrt(),
        (4.0 + c).sqrt()
    );
    for shape in [CellShape::Hex, CellShape::Tet] {
        let (i1, o1, si1, so1) = solve(shape, [2, 4, 1], p);
        let (i2, o2, si2, so2) = solve(shape, [4, 8, 1], p);
        let order = (i1 / i2).log2();
        println!("tube {shape:?}: radius errors inner {i1:.2e} -> {i2:.2e} (order {order:.2}), outer {o1:.2e} -> {o2:.2e}");
        println!("tube {shape:?}: radial stress, max |σ_rr + P|/P inner {si1:.2e} -> {si2:.2e}, max |σ_rr|/P outer {so1:.2e} -> {so2:.2e}");
        assert!(
            si2 < si1 && so2 < so1,
            "{shape:?}: surface stresses converge"
        );
        // measured: hex 3.9e-5 (order 3.3), tet 1.2e-4 (order 2.1)
        let tol = if shape == CellShape::Hex { 1e-4 } else { 2e-4 };
        assert!(i2 < tol && o2 < tol, "{shape:?}: {i2:.2e} {o2:.2e}");
        assert!(order > 1.8, "{shape:?}: order {order:.2}");
    }
}
