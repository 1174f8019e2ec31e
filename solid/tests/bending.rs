//! Pure bending of the 10×1×1 cantilever (section 4.2.2): fixed at x = 0, the linear
//! normal load σ(y) = σ₁ (1 − 2y/h) on x = L (a pure moment), small deflection against
//! the beam-theory value v = σ₁ L² / (E h), E = 3G (incompressible).

use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::{CellShape, DofMap};
use solid::material::Material;
use solid::solver::Problem;

/// Signed relative deviation (v_h − v)/v and the DOF count.
fn deflection(shape: CellShape, n_len: usize, n_cross: usize) -> (f64, usize) {
    let (len, h, g, s1) = (10.0, 1.0, 1.0, 1e-4);
    let mesh = mesher::beam(shape, n_len, n_cross, [len, h, h]).unwrap();
    let law = Material::NeoHookean { g };
    let fixed = mesh.facets_of("fixed").unwrap();
    let cons = move |dm: &DofMap, _s: f64| {
        let mut c = Constraints::new(3);
        for node in facet_vnodes(dm, &fixed) {
            c.vector(node, [0.0; 3]);
        }
        c
    };
    // compression on top, tension below: the beam bends towards +y
    let load = move |x: [f64; 3]| [s1 * (1.0 - 2.0 * x[1] / h), 0.0, 0.0];
    let problem = Problem {
        tractions: vec![(mesh.facets_of("loaded").unwrap(), &load)],
        max_iterations: 20,
        rtol: 1e-10,
        ..Problem::new(&mesh, &law, &cons)
    };
    let out = problem.solve(1).unwrap();
    // mean deflection of the end-face nodes on the neutral surface y = h/2
    let (mut sum, mut count) = (0.0, 0);
    for (node, x) in out.dofmap.vnode_coords.iter().enumerate() {
        if (x[0] - len).abs() < 1e-12 && (x[1] - 0.5 * h).abs() < 1e-12 {
            sum += out.state[node * 3 + 1];
            count += 1;
        }
    }
    let v = s1 * len * len / (3.0 * g * h);
    ((sum / count as f64 - v) / v, out.dofmap.num_dofs())
}

/// The 3D solution converges (hexahedra and tetrahedra approach each other) to a
/// deflection about 1.7 % below beam theory, which is itself approximate (shear, the
/// clamped end). Measured: hex −1.42 % → −1.67 %, tet −3.32 % → −2.13 %.
#[test]
fn cantilever_deflection_approaches_beam_theory() {
    let mut fine = Vec::new();
    for shape in [CellShape::Hex, CellShape::Tet] {
        let (e1, d1) = deflection(shape, 10, 1);
        let (e2, d2) = deflection(shape, 20, 2);
        println!("bending {shape:?}: deviation from beam theory {e1:.3e} ({d1} DOFs) -> {e2:.3e} ({d2} DOFs)");
        assert!(
            e2.abs() < 0.025,
            "{shape:?}: within 2.5 % of beam theory, got {e2:.3e}"
        );
        fine.push(e2);
    }
    assert!(
        (fine[0] - fine[1]).abs() < 6e-3,
        "hexahedra and tetrahedra agree: {fine:?}"
    );
}
