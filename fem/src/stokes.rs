//! Steady Stokes flow, the linear part of the fluid weak form (eq. 9 without inertia):
//! find `(u, p)` with
//!
//! `∫ 2μ D(u):D(w) dΩ − ∫ p ∇·w dΩ − ∫ f·w dΩ = 0` and `−∫ q ∇·u dΩ = 0`
//!
//! for all `(w, q)`, `D(u) = (∇u + ∇uᵀ)/2`. Used to verify the mixed assembly and the
//! inf–sup stability of the element pairs (observed orders against manufactured solutions)
//! and as the reference kernel for assembly throughput.

use crate::assembly::{assemble_cells, Local};
use crate::constraints::Constraints;
use crate::dofmap::DofMap;
use crate::fe::{default_degree, CellValues};
use crate::linsolve::{LuStats, SparseLu};
use crate::mesh::Mesh;
use crate::quadrature::Quadrature;
use crate::sparse::{Pattern, SparseMatrix};
use crate::Error;
use std::sync::Arc;
use std::time::Instant;

/// Element residual and Jacobian of the Stokes operator with viscosity `mu` and body
/// force `f`: `re = ke · state − fe`.
pub fn element(mu: f64, f: &dyn Fn([f64; 3]) -> [f64; 3], cv: &CellValues, l: &mut Local) {
    let (d, nv, np) = (cv.dim, cv.nv(), cv.np());
    let n = nv * d + np;
    let pofs = nv * d;
    let ke = &mut *l.ke;
    ke.fill(0.0);
    let mut fe = vec![0.0; n];
    for q in 0..cv.nq() {
        let w = cv.jxw[q];
        let g = &cv.grads[q * nv..(q + 1) * nv];
        let psi = &cv.psi[q * np..(q + 1) * np];
        let fq = f(cv.x[q]);
        for i in 0..nv {
            let phi_i = cv.phi(q, i);
            for a in 0..d {
                fe[i * d + a] += w * fq[a] * phi_i;
            }
            for j in 0..nv {
                let gij = w * mu * (g[i][0] * g[j][0] + g[i][1] * g[j][1] + g[i][2] * g[j][2]);
                for a in 0..d {
                    let row = (i * d + a) * n;
                    ke[row + j * d + a] += gij;
                    for b in 0..d {
                        ke[row + j * d + b] += w * mu * g[i][b] * g[j][a];
                    }
                }
            }
            for a in 0..d {
                for k in 0..np {
                    let v = -w * psi[k] * g[i][a];
                    ke[(i * d + a) * n + pofs + k] += v;
                    ke[(pofs + k) * n + i * d + a] += v;
                }
            }
        }
    }
    for a in 0..n {
        let row = &ke[a * n..(a + 1) * n];
        l.re[a] = row.iter().zip(l.state).map(|(k, s)| k * s).sum::<f64>() - fe[a];
    }
}

/// Where the time of a solve went.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveTimes {
    pub pattern_s: f64,
    pub assembly_s: f64,
    pub lu: LuStats,
}

/// Solution of a Stokes problem with velocity `g` prescribed on the whole boundary and
/// the pressure fixed by its constant coefficient in cell 0 (compare with the same mean).
pub struct StokesSolution {
    pub dofmap: DofMap,
    pub solution: Vec<f64>,
    pub times: SolveTimes,
}

pub fn solve_dirichlet(
    mesh: &Mesh,
    mu: f64,
    f: &dyn Fn([f64; 3]) -> [f64; 3],
    g: &dyn Fn([f64; 3]) -> [f64; 3],
) -> Result<StokesSolution, Error> {
    let dm = DofMap::new(mesh);
    let t = Instant::now();
    let pattern = Arc::new(Pattern::from_dofmap(&dm));
    let pattern_s = t.elapsed().as_secs_f64();
    let mut lu = SparseLu::new(pattern.clone())?;
    let mut a = SparseMatrix::zeros(pattern);
    let n = dm.num_dofs();
    let u = vec![0.0; n];
    let mut r = vec![0.0; n];
    let quad = Quadrature::for_shape(mesh.shape, default_degree(mesh.shape) + 2);
    let mut cv = CellValues::new(&dm.geometry, &dm.element, &quad);
    let t = Instant::now();
    assemble_cells(mesh, &dm, &mut cv, &u, Some(&mut a), &mut r, |cv, l| {
        element(mu, f, cv, l)
    })?;
    let assembly_s = t.elapsed().as_secs_f64();
    let facets = mesh.exterior_boundary();
    let mut cons = Constraints::new(dm.dim);
    for node in crate::assembly::facet_vnodes(&dm, &facets) {
        cons.vector(node, g(dm.vnode_coords[node]));
    }
    cons.dof(dm.pressure_dof(0, 0), 0.0);
    // Newton step from u = 0: A du = -R
    for v in r.iter_mut() {
        *v = -*v;
    }
    cons.apply(&dm, &mut a, &mut r, &u);
    lu.factor(&a)?;
    lu.solve_in_place(&mut r)?;
    Ok(StokesSolution {
        dofmap: dm,
        solution: r,
        times: SolveTimes {
            pattern_s,
            assembly_s,
            lu: lu.stats,
        },
    })
}
