//! Solid element assembly rate: residual + consistent Jacobian of the mixed element
//! (`solid::kernel`) over a clamped beam under gravity, assembled in every Newton
//! iteration of one load step on `threads` threads (default 2), against the
//! factorization of the same iterations.
//!
//! `cargo run --release -p solid --example element_bench -- hex 4 [threads] [law]`
//! (`shape` hex, tet, quad, tri; `n` cells across the 10 × 1 (× 1) beam, 10 n along;
//! `law` neo_hookean (default), svk).

use fem::assembly::facet_vnodes;
use fem::constraints::Constraints;
use fem::{CellShape, DofMap};
use solid::material::Material;
use solid::solver::{Problem, SolidSolver};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let shape = CellShape::parse(args.get(1).map_or("hex", |s| s.as_str())).expect("shape");
    let n: usize = args.get(2).map_or(2, |s| s.parse().expect("n"));
    let threads: usize = args.get(3).map_or(2, |s| s.parse().expect("threads"));
    let law = match args.get(4).map_or("neo_hookean", |s| s.as_str()) {
        "svk" => Material::StVenantKirchhoff {
            mu: 1.0,
            lambda: 1.5,
        },
        _ => Material::NeoHookean { g: 1.0 },
    };
    let mesh = mesher::beam(shape, 10 * n, n, [10.0, 1.0, 1.0]).expect("mesh");
    let m = mesh.clone();
    let cons = move |dm: &DofMap, _s: f64| {
        let mut c = Constraints::new(dm.dim);
        for node in facet_vnodes(dm, &m.facets_of("fixed").unwrap()) {
            c.vector(node, [0.0; 3]);
        }
        c
    };
    let cells = mesh.num_cells();
    let mut p = Problem::new(mesh, law, cons);
    p.body_force = [0.0, -1e-4, 0.0];
    p.threads = threads;
    let t = Instant::now();
    let mut s = SolidSolver::new(p).expect("set-up");
    let setup = t.elapsed().as_secs_f64();
    s.begin_step(1.0).expect("step");
    // the quasi-static solve: Newton with the symmetric LDLᵀ where the Jacobian is
    let its = s.solve().expect("solve");
    let timing = s.timing();
    let assemblies = (its + 1) as f64;
    println!(
        "{shape:?} n={n} cells={cells} dofs={} threads={threads}: set-up {setup:.3} s; {its} Newton iterations: assembly {:.3} s ({:.0} elements/s), factorization {:.3} s ({}), solves {:.3} s",
        s.dofmap().num_dofs(),
        timing.assembly_s,
        cells as f64 * assemblies / timing.assembly_s,
        timing.factor_s,
        if timing.symmetric { "LDLT" } else { "LU" },
        timing.solve_s
    );
}
