//! Uniaxial tension and compression of the unit cube (section 4.2.1), symmetry on
//! x = 0, y = 0, z = 0: one Q2P1 hexahedron and six P2+P1 tetrahedra against
//! σ_xx = G(λ² − 1/λ), volume preserved; displacement controlled (stretch 0.6 to 4 on
//! the hexahedron) and stress controlled (a normal Cauchy stress on the current face),
//! for shear moduli from 1 Pa to 1 GPa.

use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues};
use fem::quadrature::Quadrature;
use fem::{CellShape, DofMap, Mesh};
use solid::material::Material;
use solid::solver::{deformation_gradient, Outcome, Problem};

fn symmetry(mesh: &Mesh, dm: &DofMap, stretch: Option<f64>) -> Constraints {
    let mut c = Constraints::new(3);
    for (name, comp) in [("xmin", 0), ("ymin", 1), ("zmin", 2)] {
        for node in facet_vnodes(dm, &mesh.facets_of(name).unwrap()) {
            c.component(node, comp, 0.0);
        }
    }
    if let Some(u) = stretch {
        for node in facet_vnodes(dm, &mesh.facets_of("xmax").unwrap()) {
            c.component(node, 0, u);
        }
    }
    c
}

/// (max displacement error, max relative stress error) against the homogeneous
/// solution of stretch `lam`.
fn check(mesh: &Mesh, law: &Material, g: f64, out: &Outcome, lam: f64) -> (f64, f64) {
    let dm = &out.dofmap;
    let t = 1.0 / lam.sqrt();
    let mut worst: f64 = 0.0;
    for (node, x) in dm.vnode_coords.iter().enumerate() {
        let e = [(lam - 1.0) * x[0], (t - 1.0) * x[1], (t - 1.0) * x[2]];
        for c in 0..3 {
            worst = worst.max((out.state[node * 3 + c] - e[c]).abs());
        }
    }
    let q = Quadrature::for_shape(mesh.shape, default_degree(mesh.shape));
    let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
    let exact = g * (lam * lam - 1.0 / lam);
    let mut serr: f64 = 0.0;
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c).unwrap();
        for qp in 0..cv.nq() {
            let f = deformation_gradient(dm, &cv, &out.state, qp);
            let (tau, _) = law.eval(&f, &[]);
            let pr: f64 = (0..4)
                .map(|k| cv.psi[qp * 4 + k] * out.state[dm.pressure_dof(c, k)])
                .sum();
            serr = serr
                .max(((tau[0][0] - pr) - exact).abs() / exact.abs())
                .max((tau[1][1] - pr).abs() / exact.abs());
        }
    }
    (worst, serr)
}

#[test]
fn displacement_controlled_stretch_from_0_6_to_4() {
    for shape in [CellShape::Hex, CellShape::Tet] {
        let mesh = mesher::box_mesh(shape, &[1], [0.0; 3], [1.0; 3]).unwrap();
        let top = if shape == CellShape::Hex { 4.0 } else { 2.0 };
        for lam in [top, 0.6] {
            for g in [1.0, 1e3, 1e6, 1e9] {
                let law = Material::NeoHookean { g };
                let m = mesh.clone();
                let cons = move |dm: &DofMap, s: f64| symmetry(&m, dm, Some(s * (lam - 1.0)));
                let p = Problem::new(mesh.clone(), law.clone(), cons);
                let out = p.solve(20).unwrap();
                let (du, ds) = check(&mesh, &law, g, &out, lam);
                println!("uniaxial {shape:?} G={g:e} stretch {lam}: displacement error {du:.2e}, stress error {ds:.2e}, max |J-1| {:.2e}, {} Newton iterations, {} cutbacks", out.max_volume_change, out.newton_iterations, out.cutbacks);
                assert!(
                    du < 1e-9 && ds < 1e-8 && out.max_volume_change < 1e-9,
                    "{shape:?} G={g} {lam}: {du:.2e} {ds:.2e}"
                );
            }
        }
    }
}

/// Stress control: the normal Cauchy stress σ on the current loaded face (a follower
/// "pressure" −σ). The stretch solves G(λ² − 1/λ) = σ.
#[test]
fn stress_controlled_stretch() {
    let g = 3.0;
    let law = Material::NeoHookean { g };
    for shape in [CellShape::Hex, CellShape::Tet] {
        let mesh = mesher::box_mesh(shape, &[1], [0.0; 3], [1.0; 3]).unwrap();
        // 100 % (hex) and 60 % (tet) tension, 23 % compression: the paper's limits
        let stretches = if shape == CellShape::Hex {
            [2.0, 0.77]
        } else {
            [1.6, 0.77]
        };
        for lam in stretches {
            let sigma = g * (lam * lam - 1.0 / lam);
            let m = mesh.clone();
            let cons = move |dm: &DofMap, _s: f64| symmetry(&m, dm, None);
            let p = Problem {
                pressures: vec![(mesh.facets_of("xmax").unwrap(), -sigma)],
                ..Problem::new(mesh.clone(), law.clone(), cons)
            };
            let out = p.solve(10).unwrap();
            let (du, ds) = check(&mesh, &law, g, &out, lam);
            println!("stress-controlled {shape:?} stretch {lam}: displacement error {du:.2e}, stress error {ds:.2e}, {} cutbacks", out.cutbacks);
            assert!(du < 1e-9 && ds < 1e-8, "{shape:?} {lam}: {du:.2e} {ds:.2e}");
        }
    }
}

/// The patch test (section 4.2.1): eight irregular hexahedra (the interior node and the
/// face and edge nodes moved off their regular places, cells curved) give the same
/// homogeneous answer, exactly — the isoparametric space contains the linear field.
#[test]
fn patch_test_with_eight_irregular_hexahedra() {
    let g = 1.5;
    let law = Material::NeoHookean { g };
    let mut mesh = mesher::box_mesh(CellShape::Hex, &[2], [0.0; 3], [1.0; 3]).unwrap();
    // move every node off its regular place, keeping it on the boundary planes it lies on
    let shift = |v: f64, w: f64| {
        if v > 1e-12 && v < 1.0 - 1e-12 {
            0.05 * (w).sin()
        } else {
            0.0
        }
    };
    for x in mesh.nodes.iter_mut() {
        let (a, b, c) = (x[0], x[1], x[2]);
        x[0] += shift(a, 7.0 * b + 3.0 * c + 1.0);
        x[1] += shift(b, 5.0 * a + 2.0 * c + 2.0);
        x[2] += shift(c, 3.0 * a + 4.0 * b + 3.0);
    }
    let lam = 1.8;
    let m = mesh.clone();
    let cons = move |dm: &DofMap, s: f64| symmetry(&m, dm, Some(s * (lam - 1.0)));
    let p = Problem::new(mesh.clone(), law.clone(), cons);
    let out = p.solve(10).unwrap();
    let (du, ds) = check(&mesh, &law, g, &out, lam);
    println!("patch test, 8 irregular hexahedra, stretch {lam}: displacement error {du:.2e}, stress error {ds:.2e}, max |J-1| {:.2e}", out.max_volume_change);
    assert!(du < 1e-10 && ds < 1e-9 && out.max_volume_change < 1e-10);
}
