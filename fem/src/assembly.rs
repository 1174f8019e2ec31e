//! Assembly loops. A kernel computes the element residual and Jacobian *together* (one
//! routine, so they cannot disagree); the loops gather the element state, call the kernel
//! and scatter into the global residual and the matrix on its fixed pattern.
//!
//! Also: interpolation into the velocity space, local L2 projection onto the discontinuous
//! pressure space, and L2 norms computed by quadrature.

use crate::dofmap::DofMap;
use crate::fe::{CellValues, FacetValues};
use crate::mesh::{BoundaryFacet, Mesh};
use crate::sparse::SparseMatrix;
use crate::Error;

/// Element-level work arrays handed to a kernel.
pub struct Local<'a> {
    /// Element state in element-local DOF order (velocity `i*dim+c`, then pressure).
    pub state: &'a [f64],
    /// Element Jacobian, row-major `n x n` (zeroed before the call when a matrix is
    /// assembled; otherwise its contents are unspecified and ignored).
    pub ke: &'a mut [f64],
    /// Element residual (zeroed before the call).
    pub re: &'a mut [f64],
}

/// Work arrays of one element: gather the state, call the kernel, scatter the result.
struct ElementWork {
    dofs: Vec<usize>,
    local: Vec<f64>,
    ke: Vec<f64>,
    re: Vec<f64>,
}

impl ElementWork {
    fn new(dm: &DofMap) -> ElementWork {
        let n = dm.dofs_per_cell();
        ElementWork {
            dofs: Vec::with_capacity(n),
            local: vec![0.0; n],
            ke: vec![0.0; n * n],
            re: vec![0.0; n],
        }
    }

    fn run(
        &mut self,
        dm: &DofMap,
        cell: usize,
        state: &[f64],
        mat: Option<&mut SparseMatrix>,
        residual: &mut [f64],
        kernel: impl FnOnce(&mut Local),
    ) {
        dm.cell_dofs(cell, &mut self.dofs);
        for (l, &g) in self.local.iter_mut().zip(&self.dofs) {
            *l = state[g];
        }
        // the Jacobian is zeroed (and scattered) only when one is assembled
        if mat.is_some() {
            self.ke.fill(0.0);
        }
        self.re.fill(0.0);
        kernel(&mut Local {
            state: &self.local,
            ke: &mut self.ke,
            re: &mut self.re,
        });
        for (a, &g) in self.dofs.iter().enumerate() {
            residual[g] += self.re[a];
        }
        if let Some(m) = mat {
            m.add_element(&self.dofs, &self.ke);
        }
    }
}

/// Assemble residual (and Jacobian if `mat` is given) over all cells.
pub fn assemble_cells<K>(
    mesh: &Mesh,
    dm: &DofMap,
    cv: &mut CellValues,
    state: &[f64],
    mut mat: Option<&mut SparseMatrix>,
    residual: &mut [f64],
    mut kernel: K,
) -> Result<(), Error>
where
    K: FnMut(&CellValues, &mut Local),
{
    let mut work = ElementWork::new(dm);
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)?;
        work.run(dm, c, state, mat.as_deref_mut(), residual, |l| {
            kernel(cv, l)
        });
    }
    Ok(())
}

/// Cell values of every cell, computed once for a mesh that does not move (or again
/// with [`CellCache::update`] after it moved): assembly then skips the geometry.
pub struct CellCache {
    pub cells: Vec<CellValues>,
}

impl CellCache {
    pub fn new(mesh: &Mesh, template: &CellValues) -> Result<CellCache, Error> {
        let mut cells = Vec::with_capacity(mesh.num_cells());
        for c in 0..mesh.num_cells() {
            let mut cv = template.clone();
            cv.reinit(mesh, c)?;
            cells.push(cv);
        }
        Ok(CellCache { cells })
    }

    pub fn update(&mut self, mesh: &Mesh) -> Result<(), Error> {
        for (c, cv) in self.cells.iter_mut().enumerate() {
            cv.reinit(mesh, c)?;
        }
        Ok(())
    }
}

/// [`assemble_cells`] with the cell values taken from a cache.
pub fn assemble_cached<K>(
    cache: &CellCache,
    dm: &DofMap,
    state: &[f64],
    mut mat: Option<&mut SparseMatrix>,
    residual: &mut [f64],
    mut kernel: K,
) -> Result<(), Error>
where
    K: FnMut(&CellValues, &mut Local),
{
    let mut work = ElementWork::new(dm);
    for (c, cv) in cache.cells.iter().enumerate() {
        work.run(dm, c, state, mat.as_deref_mut(), residual, |l| {
            kernel(cv, l)
        });
    }
    Ok(())
}

/// Residual-only assembly from a cache on several threads: [`assemble_parallel`]
/// without a matrix.
pub fn assemble_residual_parallel<M, K>(
    cache: &CellCache,
    dm: &DofMap,
    state: &[f64],
    residual: &mut [f64],
    max_threads: usize,
    make_kernel: M,
) -> Result<(), Error>
where
    M: Fn() -> K + Sync,
    K: FnMut(&CellValues, &mut Local),
{
    assemble_parallel(cache, dm, state, None, residual, max_threads, make_kernel)
}

/// Assembly from a cache on several threads (`max_threads` parts, at most 64,
/// `max_threads`): each thread makes its own kernel (own work arrays) with
/// `make_kernel`, sums into its own residual (and matrix values, when `mat` is given),
/// and the parts are added. The same sums as [`assemble_cached`] up to the order of
/// the additions.
pub fn assemble_parallel<M, K>(
    cache: &CellCache,
    dm: &DofMap,
    state: &[f64],
    mat: Option<&mut SparseMatrix>,
    residual: &mut [f64],
    max_threads: usize,
    make_kernel: M,
) -> Result<(), Error>
where
    M: Fn() -> K + Sync,
    K: FnMut(&CellValues, &mut Local),
{
    // the cells are split into `max_threads` parts whatever the machine: the sums (and
    // so the results, to the last bit) depend on the setting, not on the cores
    let threads = max_threads.clamp(1, 64);
    let ncell = cache.cells.len();
    if threads == 1 || ncell < 64 {
        return assemble_cached(cache, dm, state, mat, residual, make_kernel());
    }
    let chunk = ncell.div_ceil(threads);
    let pattern = mat.as_ref().map(|m| m.pattern.clone());
    let parts: Vec<(Vec<f64>, Option<SparseMatrix>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let make_kernel = &make_kernel;
                let pattern = pattern.clone();
                scope.spawn(move || {
                    let mut r = vec![0.0; residual_len(dm)];
                    let mut m = pattern.map(SparseMatrix::zeros);
                    let mut kernel = make_kernel();
                    let mut work = ElementWork::new(dm);
                    let end = ((t + 1) * chunk).min(ncell);
                    for c in t * chunk..end {
                        let cv = &cache.cells[c];
                        work.run(dm, c, state, m.as_mut(), &mut r, |l| kernel(cv, l));
                    }
                    (r, m)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("assembly thread"))
            .collect()
    });
    let mut mat = mat;
    for (part, m) in parts {
        for (r, p) in residual.iter_mut().zip(part) {
            *r += p;
        }
        if let (Some(total), Some(m)) = (mat.as_deref_mut(), m) {
            for (a, b) in total.values.iter_mut().zip(m.values) {
                *a += b;
            }
        }
    }
    Ok(())
}

fn residual_len(dm: &DofMap) -> usize {
    dm.num_dofs()
}

/// Assemble a boundary term over the given facets; the kernel sees the cell's DOFs.
pub fn assemble_facets<K>(
    mesh: &Mesh,
    dm: &DofMap,
    fv: &mut FacetValues,
    facets: &[BoundaryFacet],
    state: &[f64],
    mut mat: Option<&mut SparseMatrix>,
    residual: &mut [f64],
    mut kernel: K,
) -> Result<(), Error>
where
    K: FnMut(&FacetValues, &mut Local),
{
    let mut work = ElementWork::new(dm);
    for f in facets {
        fv.reinit(mesh, f.cell, f.facet)?;
        work.run(dm, f.cell, state, mat.as_deref_mut(), residual, |l| {
            kernel(fv, l)
        });
    }
    Ok(())
}

/// Nodal interpolation of a vector field into the velocity space.
pub fn interpolate_velocity(dm: &DofMap, f: impl Fn([f64; 3]) -> [f64; 3], u: &mut [f64]) {
    for (n, x) in dm.vnode_coords.iter().enumerate() {
        let v = f(*x);
        for c in 0..dm.dim {
            u[dm.velocity_dof(n, c)] = v[c];
        }
    }
}

/// Cell-wise L2 projection of a scalar field onto the discontinuous linear pressure space.
pub fn project_pressure(
    mesh: &Mesh,
    dm: &DofMap,
    cv: &mut CellValues,
    p: impl Fn([f64; 3]) -> f64,
    u: &mut [f64],
) -> Result<(), Error> {
    let np = dm.pressure_per_cell();
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)?;
        let mut m = nalgebra::DMatrix::<f64>::zeros(np, np);
        let mut b = nalgebra::DVector::<f64>::zeros(np);
        for q in 0..cv.nq() {
            let psi = &cv.psi[q * np..(q + 1) * np];
            let pv = p(cv.x[q]);
            for a in 0..np {
                b[a] += cv.jxw[q] * psi[a] * pv;
                for k in 0..np {
                    m[(a, k)] += cv.jxw[q] * psi[a] * psi[k];
                }
            }
        }
        let x = m
            .lu()
            .solve(&b)
            .ok_or_else(|| Error::new(format!("cell {c}: singular pressure mass matrix")))?;
        for k in 0..np {
            u[dm.pressure_dof(c, k)] = x[k];
        }
    }
    Ok(())
}

/// L2 errors of a mixed solution against exact fields, computed by quadrature.
#[derive(Clone, Copy, Debug, Default)]
pub struct L2Errors {
    /// ‖u_h − u‖
    pub velocity: f64,
    /// ‖u‖
    pub velocity_norm: f64,
    /// ‖(p_h − mean p_h) − (p − mean p)‖: pressures compared with the same mean
    pub pressure: f64,
    /// ‖p − mean p‖
    pub pressure_norm: f64,
    pub volume: f64,
}

impl L2Errors {
    pub fn velocity_rel(&self) -> f64 {
        self.velocity / self.velocity_norm
    }
    pub fn pressure_rel(&self) -> f64 {
        self.pressure / self.pressure_norm
    }
}

pub fn l2_errors(
    mesh: &Mesh,
    dm: &DofMap,
    cv: &mut CellValues,
    sol: &[f64],
    u: impl Fn([f64; 3]) -> [f64; 3],
    p: impl Fn([f64; 3]) -> f64,
) -> Result<L2Errors, Error> {
    let (dim, np, nv) = (dm.dim, dm.pressure_per_cell(), dm.nodes_per_cell);
    // pass 1: means of p_h and p
    let (mut vol, mut mph, mut mp) = (0.0, 0.0, 0.0);
    let ph_at = |cv: &CellValues, c: usize, q: usize| -> f64 {
        (0..np)
            .map(|k| cv.psi[q * np + k] * sol[dm.pressure_dof(c, k)])
            .sum()
    };
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)?;
        for q in 0..cv.nq() {
            vol += cv.jxw[q];
            mph += cv.jxw[q] * ph_at(cv, c, q);
            mp += cv.jxw[q] * p(cv.x[q]);
        }
    }
    mph /= vol;
    mp /= vol;
    let mut e = L2Errors {
        volume: vol,
        ..Default::default()
    };
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)?;
        let vn = dm.cell_vnodes(c);
        for q in 0..cv.nq() {
            let ue = u(cv.x[q]);
            for k in 0..dim {
                let uh: f64 = (0..nv)
                    .map(|i| cv.phi(q, i) * sol[dm.velocity_dof(vn[i], k)])
                    .sum();
                e.velocity += cv.jxw[q] * (uh - ue[k]).powi(2);
                e.velocity_norm += cv.jxw[q] * ue[k].powi(2);
            }
            let pe = p(cv.x[q]) - mp;
            e.pressure += cv.jxw[q] * (ph_at(cv, c, q) - mph - pe).powi(2);
            e.pressure_norm += cv.jxw[q] * pe * pe;
        }
    }
    e.velocity = e.velocity.sqrt();
    e.velocity_norm = e.velocity_norm.sqrt();
    e.pressure = e.pressure.sqrt();
    e.pressure_norm = e.pressure_norm.sqrt();
    Ok(e)
}

/// Velocity-node normals of a boundary region: Nanson normals `det F F^{-T} N` of every
/// facet of the region evaluated at the node, summed (weighted by the local surface
/// Jacobian) and normalised. On curved isoparametric boundaries these are the normals of
/// the curved surface.
pub fn nodal_normals(
    mesh: &Mesh,
    dm: &DofMap,
    facets: &[BoundaryFacet],
) -> Result<std::collections::BTreeMap<usize, [f64; 3]>, Error> {
    let shape = mesh.shape;
    let dim = shape.dim();
    let geo = &dm.geometry;
    let mut gv = vec![0.0; geo.len()];
    let mut gg = vec![[0.0; 3]; geo.len()];
    let mut out: std::collections::BTreeMap<usize, [f64; 3]> = Default::default();
    for f in facets {
        let map = shape.facet_map(f.facet);
        let cn = mesh.cell_nodes(f.cell);
        let vn = dm.cell_vnodes(f.cell);
        for local in dm.element.facet_nodes(f.facet) {
            geo.eval(dm.element.nodes[local], &mut gv, &mut gg);
            let (_, fm) = crate::fe::isoparametric(&gv, &gg, cn, &mesh.nodes, dim);
            let (inv, det) = crate::fe::inverse(dim, &fm);
            if !(det > 0.0) {
                return Err(Error::new(format!(
                    "cell {} has a non-positive Jacobian",
                    f.cell
                )));
            }
            let m = crate::fe::push_forward(&inv, dim, map.normal);
            let e = out.entry(vn[local]).or_insert([0.0; 3]);
            for a in 0..dim {
                e[a] += det * m[a];
            }
        }
    }
    for v in out.values_mut() {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        *v = v.map(|x| x / l);
    }
    Ok(out)
}

/// Velocity nodes on the given facets, sorted.
pub fn facet_vnodes(dm: &DofMap, facets: &[BoundaryFacet]) -> Vec<usize> {
    let mut out: Vec<usize> = facets
        .iter()
        .flat_map(|f| {
            let vn = dm.cell_vnodes(f.cell);
            dm.element
                .facet_nodes(f.facet)
                .into_iter()
                .map(move |l| vn[l])
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The diagonal of the velocity mass matrix, `∫ φ_i²` per velocity unknown (unit
/// density), and the pressure mass `∫ ψ_k ψ_l` of every cell (row-major blocks of
/// `(d+1)²`, cell order): the data of the block preconditioner
/// ([`crate::saddle::BlockPreconditioner`]).
pub fn mass_diagonals(
    mesh: &Mesh,
    dm: &DofMap,
    cv: &mut CellValues,
) -> Result<(Vec<f64>, Vec<f64>), Error> {
    let (dim, np) = (dm.dim, dm.pressure_per_cell());
    let mut velocity = vec![0.0; dm.num_velocity_dofs()];
    let mut pressure = vec![0.0; mesh.num_cells() * np * np];
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)?;
        let nodes = dm.cell_vnodes(c);
        for q in 0..cv.nq() {
            for (a, &node) in nodes.iter().enumerate() {
                let v = cv.jxw[q] * cv.phi(q, a) * cv.phi(q, a);
                for k in 0..dim {
                    velocity[dm.velocity_dof(node, k)] += v;
                }
            }
            let psi = &cv.psi[q * np..(q + 1) * np];
            let block = &mut pressure[c * np * np..(c + 1) * np * np];
            for a in 0..np {
                for b in 0..np {
                    block[a * np + b] += cv.jxw[q] * psi[a] * psi[b];
                }
            }
        }
    }
    Ok((velocity, pressure))
}
