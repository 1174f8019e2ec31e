//! Kernel benchmark: Stokes residual + Jacobian assembly throughput and sparse LU
//! factor/solve times.
//!
//! `cargo run --release -p fsi-tests --example kernel_bench -- SHAPE N [N ...]`
//! prints one line per mesh: DOFs, nnz, pattern time, assembly time and elements per
//! second, symbolic, numeric factorization and solve times.

use fem::assembly::assemble_cells;
use fem::fe::{default_degree, CellValues};
use fem::linsolve::SparseLu;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{CellShape, DofMap};
use fsi_tests::Manufactured;
use std::sync::Arc;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: kernel_bench SHAPE(tri|quad|tet|hex) N [N ...] [--no-lu]";
    let shape = args.first().and_then(|s| CellShape::parse(s)).expect(usage);
    let no_lu = args.iter().any(|a| a == "--no-lu");
    let ldlt = args.iter().any(|a| a == "--ldlt");
    println!(
        "shape cells dofs nnz pattern_s assembly_s elements_per_s symbolic_s factor_s solve_s{}",
        if ldlt {
            " ldlt_symbolic_s ldlt_factor_s"
        } else {
            ""
        }
    );
    for n in args[1..].iter().filter(|a| !a.starts_with("--")) {
        let n: usize = n.parse().expect(usage);
        let mesh = mesher::box_mesh(shape, &[n], [0.0; 3], [1.0; 3]).unwrap();
        let dm = DofMap::new(&mesh);
        let t = Instant::now();
        let pattern = Arc::new(Pattern::from_dofmap(&dm));
        let pattern_s = t.elapsed().as_secs_f64();
        let mut a = SparseMatrix::zeros(pattern.clone());
        let ms = Manufactured {
            dim: mesh.dim(),
            mu: 1.0,
        };
        let q = Quadrature::for_shape(shape, default_degree(shape));
        let mut cv = CellValues::new(&dm.geometry, &dm.element, &q);
        let u = vec![0.0; dm.num_dofs()];
        let mut r = vec![0.0; dm.num_dofs()];
        // best of 3 assemblies
        let mut assembly_s = f64::INFINITY;
        for _ in 0..3 {
            a.clear();
            r.fill(0.0);
            let t = Instant::now();
            assemble_cells(&mesh, &dm, &mut cv, &u, Some(&mut a), &mut r, |cv, l| {
                fem::stokes::element(1.0, &|x| ms.f(x), cv, l)
            })
            .unwrap();
            assembly_s = assembly_s.min(t.elapsed().as_secs_f64());
        }
        let (mut sym, mut fac, mut sol) = (f64::NAN, f64::NAN, f64::NAN);
        if !no_lu {
            // a solvable system: fix the boundary velocity and one pressure
            let facets = mesh.exterior_boundary();
            let mut cons = fem::constraints::Constraints::new(dm.dim);
            for node in fem::assembly::facet_vnodes(&dm, &facets) {
                cons.vector(node, [0.0; 3]);
            }
            cons.dof(dm.pressure_dof(0, 0), 0.0);
            cons.apply(&dm, &mut a, &mut r, &u);
            let mut lu = SparseLu::new(pattern.clone()).unwrap();
            lu.factor(&a).unwrap();
            lu.solve_in_place(&mut r).unwrap();
            if ldlt {
                let (s, f) = ldlt_times(&a, dm.num_velocity_dofs());
                print!("(ldlt {s:.3} {f:.3}) ");
            }
            sym = lu.stats.symbolic_s;
            fac = lu.stats.factor_s;
            sol = lu.stats.solve_s;
        }
        println!(
            "{} {} {} {} {:.3} {:.3} {:.0} {:.3} {:.3} {:.3}",
            shape.name(),
            mesh.num_cells(),
            dm.num_dofs(),
            pattern.nnz(),
            pattern_s,
            assembly_s,
            mesh.num_cells() as f64 / assembly_s,
            sym,
            fac,
            sol
        );
    }
}

/// Timing only: a supernodal LDLᵀ (AMD ordering, dynamic regularization with the
/// velocity block positive and the pressure block negative) of the same pattern, to
/// compare with the LU's cost.
fn ldlt_times(a: &SparseMatrix, nvel: usize) -> (f64, f64) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
    use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, SymmetricOrdering};
    use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
    use faer::{Par, Side};
    let p = &a.pattern;
    let n = p.n;
    let sym = SymbolicSparseColMatRef::new_checked(n, n, &p.row_ptr, None, &p.col_idx);
    let t = Instant::now();
    let s =
        factorize_symbolic_cholesky(sym, Side::Upper, SymmetricOrdering::Amd, Default::default())
            .unwrap();
    let ts = t.elapsed().as_secs_f64();
    let mut l = vec![0.0; s.len_val()];
    let signs: Vec<i8> = (0..n).map(|i| if i < nvel { 1 } else { -1 }).collect();
    let mut mem =
        MemBuffer::new(s.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()));
    let t = Instant::now();
    s.factorize_numeric_ldlt(
        &mut l,
        SparseColMatRef::new(sym, &a.values),
        Side::Upper,
        LdltRegularization {
            dynamic_regularization_signs: Some(&signs),
            dynamic_regularization_delta: 1e-10,
            dynamic_regularization_epsilon: 1e-13,
        },
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .unwrap();
    (ts, t.elapsed().as_secs_f64())
}
