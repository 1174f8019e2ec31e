//! The solid's step interface: a step solved, rolled back and solved again gives the
//! same state; one Newton iteration at a time converges quadratically to the state
//! `solve` reaches; the response to a load direction (`K⁻¹ d`, what the multiplier
//! solve asks for) matches the finite difference of the equilibrium under the
//! interface forces; interface displacements are read at the exchange nodes; the
//! residual at the interface (the equilibrium the coupler checks) is round-off once solved.

use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::interface::Interface;
use fem::{CellShape, DofMap, Mesh};
use solid::material::Material;
use solid::solver::{NodalForces, Problem, SolidSolver};

/// A cube held by symmetry on x = 0, y = 0, z = 0, neo-Hookean G = 1.
fn solver(shape: CellShape) -> (SolidSolver, Mesh) {
    let mesh = mesher::box_mesh(shape, &[2], [0.0; 3], [1.0; 3]).unwrap();
    let m = mesh.clone();
    let cons = move |dm: &DofMap, _s: f64| {
        let mut c = Constraints::new(3);
        for (name, comp) in [("xmin", 0), ("ymin", 1), ("zmin", 2)] {
            for node in facet_vnodes(dm, &m.facets_of(name).unwrap()) {
                c.component(node, comp, 0.0);
            }
        }
        c
    };
    let p = Problem::new(mesh.clone(), Material::NeoHookean { g: 1.0 }, cons);
    (SolidSolver::new(p).unwrap(), mesh)
}

/// Forces on the exchange nodes of the face x = 1: a pull along x and a shear along y.
fn forces(iface: &Interface, scale: f64) -> NodalForces {
    let n = iface.len() as f64;
    iface
        .nodes
        .iter()
        .enumerate()
        .map(|(k, &node)| (node, [0.4 * scale / n, 0.05 * scale * (k as f64 / n), 0.0]))
        .collect()
}

/// The solver with the step to load factor 1 solved under `forces(.., 1)` on the face
/// x = 1, and that face's interface.
fn solved(shape: CellShape) -> (SolidSolver, Interface) {
    let (mut s, mesh) = solver(shape);
    let iface = Interface::new(&mesh, s.dofmap(), "xmax").unwrap();
    s.begin_step(1.0).unwrap();
    s.set_interface_forces(forces(&iface, 1.0)).unwrap();
    s.solve().unwrap();
    (s, iface)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn rollback_repeats_the_step_and_newton_iterations_converge_to_solve() {
    for shape in [CellShape::Hex, CellShape::Tet] {
        let (mut s, iface) = solved(shape);
        let first = s.state().to_vec();
        s.rollback();
        assert!(
            norm(s.state()) == 0.0,
            "{shape:?}: rollback returns to the start"
        );
        s.solve().unwrap();
        assert_eq!(s.state(), &first[..], "{shape:?}: the repeated solve");
        // one iteration at a time from the start
        s.rollback();
        let mut norms = Vec::new();
        for _ in 0..8 {
            norms.push(s.newton_iteration().unwrap());
        }
        let diff: Vec<f64> = s.state().iter().zip(&first).map(|(a, b)| a - b).collect();
        let rel = norm(&diff) / norm(&first);
        println!(
            "{shape:?}: residual norms one iteration at a time {norms:?}; against solve {rel:.1e}"
        );
        assert!(rel < 1e-10, "{shape:?}: {rel:e}");
        // quadratic: the error squares from one iteration to the next near the solution
        let k = norms.iter().position(|&r| r < 1e-3 * norms[0]).unwrap();
        assert!(
            norms[k + 1] < 10.0 * norms[k] * norms[k] / norms[0],
            "{norms:?}"
        );
        let disp = s.interface_displacement(&iface);
        let mean = disp.iter().map(|d| d[0]).sum::<f64>() / disp.len() as f64;
        println!("{shape:?}: mean displacement of the face x = 1 along x: {mean:.4e}");
        assert!(mean > 0.0, "{shape:?}: the face is pulled out ({mean:e})");
        // from rest: the velocity over the step is the displacement over Δt
        let v = s.interface_velocity(&iface, 0.5);
        for (vk, dk) in v.iter().zip(&disp) {
            assert_eq!(*vk, dk.map(|x| x / 0.5), "{shape:?}");
        }
        s.commit().unwrap();
    }
}

#[test]
fn the_response_to_a_load_direction_is_the_derivative_of_the_equilibrium() {
    for shape in [CellShape::Hex, CellShape::Tet] {
        let (mut a, iface) = solved(shape);
        a.newton_iteration().unwrap();
        // the direction: forces on the exchange nodes, as a load per DOF
        let dir = forces(&iface, 0.7);
        let mut d = vec![0.0; a.state().len()];
        for (node, f) in &dir {
            for c in 0..3 {
                d[node * 3 + c] = f[c] + 0.01 * c as f64;
            }
        }
        let x = a.response(&d).unwrap();
        let eps = 1e-6;
        let (mut b, _) = solver(shape);
        b.begin_step(1.0).unwrap();
        let perturbed: NodalForces = forces(&iface, 1.0)
            .iter()
            .map(|(n, f)| (*n, [0, 1, 2].map(|c| f[c] + eps * d[n * 3 + c])))
            .collect();
        b.set_interface_forces(perturbed).unwrap();
        b.solve().unwrap();
        let fd: Vec<f64> = (0..x.len())
            .map(|i| (b.state()[i] - a.state()[i]) / eps)
            .collect();
        let err: Vec<f64> = x.iter().zip(&fd).map(|(r, f)| r - f).collect();
        let rel = norm(&err) / norm(&x);
        println!("{shape:?}: response against the finite difference of the equilibrium {rel:.1e}");
        assert!(rel < 1e-5, "{shape:?}: {rel:e}");
    }
}

#[test]
fn the_lifecycle_refuses_calls_out_of_order() {
    let (mut s, _) = solver(CellShape::Hex);
    assert!(s.solve().unwrap_err().0.contains("begin_step first"));
    assert!(s.commit().unwrap_err().0.contains("no step begun"));
    s.begin_step(0.5).unwrap();
    let n = s.state().len();
    assert!(s
        .response(&vec![0.0; n])
        .unwrap_err()
        .0
        .contains("newton_iteration first"));
    assert!(s
        .begin_step(f64::NAN)
        .unwrap_err()
        .0
        .contains("must be finite"));
    let e = s
        .set_interface_forces(vec![(usize::MAX, [0.0; 3])])
        .unwrap_err();
    assert!(e.0.contains("the solid has"), "{e}");
}

#[test]
fn the_interface_imbalance_is_round_off_once_solved_and_not_before() {
    for shape in [CellShape::Hex, CellShape::Tet] {
        let (mut s, iface) = solved(shape);
        let balanced = s.interface_imbalance(&iface).unwrap();
        // 1.25 times the forces, not yet solved for: out of equilibrium by 0.25/1.25 of
        // the largest
        s.set_interface_forces(forces(&iface, 1.25)).unwrap();
        let unsolved = s.interface_imbalance(&iface).unwrap();
        s.solve().unwrap();
        let resolved = s.interface_imbalance(&iface).unwrap();
        println!(
            "{shape:?}: interface imbalance solved {balanced:.2e}, forces × 1.25 {unsolved:.3}, solved again {resolved:.2e}"
        );
        assert!(balanced < 1e-9 && resolved < 1e-9, "{shape:?}");
        assert!((unsolved - 0.2).abs() < 0.02, "{shape:?}: {unsolved}");
    }
}

/// The interface response in plane strain and in a dynamic step: `K⁻¹ df` at the
/// exchange nodes against the finite difference of the solved step under perturbed
/// forces.
#[test]
fn the_interface_response_is_the_derivative_in_plane_strain_and_in_time() {
    let build = |dynamic: bool| {
        let mesh = mesher::box_mesh(CellShape::Quad, &[2], [0.0; 3], [1.0; 3]).unwrap();
        let m = mesh.clone();
        let cons = move |dm: &DofMap, _s: f64| {
            let mut c = Constraints::new(2);
            for (name, comp) in [("xmin", 0), ("ymin", 1)] {
                for node in facet_vnodes(dm, &m.facets_of(name).unwrap()) {
                    c.component(node, comp, 0.0);
                }
            }
            c
        };
        let mut p = Problem::new(mesh.clone(), Material::NeoHookean { g: 1.0 }, cons);
        if dynamic {
            p.density = vec![1.0];
            p.dynamics = Some(solid::dynamics::GeneralizedAlpha::new(0.8));
        }
        let mut s = SolidSolver::new(p).unwrap();
        let iface = Interface::new(&mesh, s.dofmap(), "xmax").unwrap();
        if dynamic {
            s.start_dynamics(0.0).unwrap();
            s.begin_dynamic_step(1.0, 0.3).unwrap();
        } else {
            s.begin_step(1.0).unwrap();
        }
        (s, iface)
    };
    for dynamic in [false, true] {
        let (mut a, iface) = build(dynamic);
        a.set_interface_forces(forces(&iface, 1.0)).unwrap();
        a.solve().unwrap();
        a.newton_iteration().unwrap();
        let df: Vec<[f64; 3]> = (0..iface.len())
            .map(|k| [0.3 + 0.1 * k as f64, -0.2, 0.0])
            .collect();
        let x = a.interface_response(&iface, &df).unwrap();
        let eps = 1e-6;
        let (mut b, _) = build(dynamic);
        let perturbed: NodalForces = forces(&iface, 1.0)
            .iter()
            .zip(&df)
            .map(|((n, f), d)| (*n, [0, 1, 2].map(|c| f[c] + eps * d[c])))
            .collect();
        b.set_interface_forces(perturbed).unwrap();
        b.solve().unwrap();
        let (ua, ub) = (
            a.interface_displacement(&iface),
            b.interface_displacement(&iface),
        );
        let (mut err, mut size) = (0.0f64, 0.0f64);
        for k in 0..x.len() {
            for c in 0..2 {
                let fd = (ub[k][c] - ua[k][c]) / eps;
                err = err.max((fd - x[k][c]).abs());
                size = size.max(x[k][c].abs());
            }
        }
        println!(
            "plane strain, dynamic {dynamic}: interface response against the finite difference {:.1e}",
            err / size
        );
        assert!(err / size < 1e-5, "dynamic {dynamic}: {}", err / size);
    }
}
