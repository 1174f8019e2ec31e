//! The grid deformation of the ALE method (paper section 2.3, eq. 42–43): the fluid
//! mesh's node displacement `u_g` solves linear elasticity on the reference fluid mesh,
//!
//! ```text
//! ∫_Ω ε(w_g) : (τ_e ⁴C) : ε(u_g) dΩ = 0,    u_g = δx on Γ_fs,  u_g = 0 on Γ_f \ Γ_fs   (42–43)
//! ```
//!
//! with `⁴C` Hooke's (Young's modulus 1, Poisson's ratio ν) and the Jacobian-based
//! stiffening `τ_e = (V_max / V_e)^χ` per cell (Stein, Tezduyar & Benney 2003): small
//! cells — the boundary layer at the wall — are stiffer and move nearly rigidly, so
//! they survive large wall motion; χ = 0 is the paper's plain elasticity. Boundary
//! regions given as sliding hold only the displacement normal to them (planes normal
//! to a coordinate axis: symmetry planes, straight inlets and outlets).
//!
//! The problem is posed on the reference mesh in total displacement, so its matrix is
//! assembled and factored (LDLᵀ) once per run; each coupling iteration is one pair of
//! triangular solves with the new interface displacement as Dirichlet data. The
//! basis is the mesh's own quadratic geometry (P2, Q2): the displacement is given at
//! every mesh node, as [`fem`]'s isoparametric map and the fluid's `move_mesh` take it.
//!
//! Mesh quality: the scaled Jacobian `det F / ∏_k |F ê_k|` (ê_k the reference axes) at
//! the quadrature points and vertices of each cell of the moved mesh — 1 for a
//! right-angled corner, smaller as the cell shears, ≤ 0 where it inverts.
//! [`Grid::deform`] refuses a moved mesh with an inverted cell, naming it.

use fem::element::RefElement;
use fem::fe::{inverse, isoparametric, CellValues};
use fem::linsolve::SymmetricLdlt;
use fem::mesh::BoundaryFacet;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{Error, Mesh};
use std::collections::HashSet;
use std::sync::Arc;

/// The grid-deformation problem on a fluid mesh.
pub struct Grid {
    /// the reference mesh
    pub mesh: Mesh,
    /// the mesh nodes of the moving interface, sorted
    moving: Vec<usize>,
    /// per DOF (node · d + component): held to the interface value (1), to zero (2), free (0)
    held: Vec<u8>,
    /// the assembled matrix before the elimination (for the lifting of the data)
    stiffness: SparseMatrix,
    ldlt: SymmetricLdlt,
    /// the stiffening factors τ_e per cell
    pub stiffening: Vec<f64>,
    pub factor_s: f64,
    pub solve_s: f64,
}

/// The node-blocked pattern of a vector field of `dim` components on the mesh nodes.
fn node_pattern(mesh: &Mesh) -> Pattern {
    let (nn, d) = (mesh.nodes.len(), mesh.dim());
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); nn];
    for c in 0..mesh.num_cells() {
        let cn = mesh.cell_nodes(c);
        for &i in cn {
            neighbours[i].extend_from_slice(cn);
        }
    }
    let mut row_ptr = vec![0];
    let mut col_idx = Vec::new();
    for nb in &mut neighbours {
        nb.sort_unstable();
        nb.dedup();
        let cols: Vec<usize> = nb
            .iter()
            .flat_map(|&j| (0..d).map(move |b| j * d + b))
            .collect();
        for _ in 0..d {
            col_idx.extend_from_slice(&cols);
            row_ptr.push(col_idx.len());
        }
    }
    Pattern {
        n: nn * d,
        row_ptr,
        col_idx,
    }
}

/// The facets of the boundary regions `names` (`"all"`: the whole boundary), naming
/// `key[k]` on failure.
fn facets_of(mesh: &Mesh, names: &[String], key: &str) -> Result<Vec<BoundaryFacet>, Error> {
    let mut out = Vec::new();
    for (k, r) in names.iter().enumerate() {
        out.extend(
            mesh.facets_of(r)
                .map_err(|e| e.context(format!("{key}[{k}]")))?,
        );
    }
    Ok(out)
}

/// What holds each DOF (node · d + component): 1 the interface data, 2 zero, 0 free —
/// a component is held where any of the node's boundaries holds it: the normal one of
/// each sliding plane, all of them on the boundaries neither moving nor sliding (eq.
/// 43), the interface data over everything. And the moving nodes, sorted.
fn holds(
    mesh: &Mesh,
    moving: &[String],
    sliding: &[String],
) -> Result<(Vec<u8>, Vec<usize>), Error> {
    let d = mesh.dim();
    let mut held = vec![0u8; mesh.nodes.len() * d];
    let mut special: HashSet<(usize, usize)> = HashSet::new();
    let (lo, hi) = mesh.bounding_box();
    let size = (0..d).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    for (k, r) in sliding.iter().enumerate() {
        let facets = mesh
            .facets_of(r)
            .map_err(|e| e.context(format!("grid.sliding[{k}]")))?;
        special.extend(facets.iter().map(|f| (f.cell, f.facet)));
        let nodes = mesh.facets_node_ids(&facets);
        // the axis along which the region's nodes share a coordinate
        let axis = (0..d).find(|&a| {
            let (mn, mx) = nodes
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |m, &n| {
                    (m.0.min(mesh.nodes[n][a]), m.1.max(mesh.nodes[n][a]))
                });
            mx - mn <= 1e-9 * size
        });
        let Some(axis) = axis else {
            return Err(Error::new(format!(
                "grid.sliding[{k}] = \"{r}\": not a plane normal to x, y or z (sliding is supported on such planes only)"
            )));
        };
        for n in nodes {
            held[n * d + axis] = 2;
        }
    }
    let moving_facets = facets_of(mesh, moving, "grid.moving")?;
    special.extend(moving_facets.iter().map(|f| (f.cell, f.facet)));
    let fixed: Vec<BoundaryFacet> = mesh
        .exterior_boundary()
        .into_iter()
        .filter(|f| !special.contains(&(f.cell, f.facet)))
        .collect();
    for n in mesh.facets_node_ids(&fixed) {
        held[n * d..n * d + d].fill(2);
    }
    let moving_nodes = mesh.facets_node_ids(&moving_facets);
    for &n in &moving_nodes {
        held[n * d..n * d + d].fill(1);
    }
    Ok((held, moving_nodes))
}

/// The stiffness of eq. 42 with Jacobian stiffening, in one pass over the cells:
/// `τ_e (μ (∇φ_i·∇φ_j δ_ab + ∂_b φ_i ∂_a φ_j) + λ ∂_a φ_i ∂_b φ_j)` with
/// `τ_e = V_max^χ V_e^−χ`, the cells assembled with `V_e^−χ` and the sum scaled by
/// `V_max^χ` at the end. And the factors τ_e.
fn stiffness(mesh: &Mesh, chi: f64, nu: f64) -> Result<(SparseMatrix, Vec<f64>), Error> {
    let d = mesh.dim();
    let (lambda, mu) = (nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), 0.5 / (1.0 + nu));
    let geo = RefElement::geometry(mesh.shape);
    let quad = Quadrature::for_shape(mesh.shape, fem::fe::default_degree(mesh.shape));
    let mut cv = CellValues::new(&geo, &geo, &quad);
    let mut k_mat = SparseMatrix::zeros(Arc::new(node_pattern(mesh)));
    let nv = geo.len();
    let mut ke = vec![0.0; nv * d * nv * d];
    let mut dofs = vec![0usize; nv * d];
    let mut volumes = Vec::with_capacity(mesh.num_cells());
    for c in 0..mesh.num_cells() {
        cv.reinit(mesh, c)
            .map_err(|e| e.context("grid: the reference fluid mesh"))?;
        volumes.push(cv.volume);
        let scale = cv.volume.powf(-chi);
        let (lam, m) = (scale * lambda, scale * mu);
        ke.fill(0.0);
        for q in 0..cv.nq() {
            let w = cv.jxw[q];
            let g = &cv.grads[q * nv..(q + 1) * nv];
            for i in 0..nv {
                for j in 0..nv {
                    let gg: f64 = (0..d).map(|k| g[i][k] * g[j][k]).sum();
                    for a in 0..d {
                        let row = (i * d + a) * nv * d;
                        ke[row + j * d + a] += w * m * gg;
                        for b in 0..d {
                            ke[row + j * d + b] +=
                                w * (m * g[i][b] * g[j][a] + lam * g[i][a] * g[j][b]);
                        }
                    }
                }
            }
        }
        for (i, &n) in mesh.cell_nodes(c).iter().enumerate() {
            for a in 0..d {
                dofs[i * d + a] = n * d + a;
            }
        }
        k_mat.add_element(&dofs, &ke);
    }
    let vmax = volumes.iter().fold(0.0f64, |m, &v| m.max(v));
    let top = vmax.powf(chi);
    for v in &mut k_mat.values {
        *v *= top;
    }
    let stiffening = volumes.iter().map(|&v| (vmax / v).powf(chi)).collect();
    Ok((k_mat, stiffening))
}

impl Grid {
    /// Set up and factor the problem: `moving` the interface regions, `sliding` the
    /// regions whose nodes may move in their plane, every other boundary node held at
    /// zero (eq. 43); `chi` the stiffening exponent, `nu` Poisson's ratio.
    pub fn new(
        mesh: &Mesh,
        moving: &[String],
        sliding: &[String],
        chi: f64,
        nu: f64,
    ) -> Result<Grid, Error> {
        if !(chi >= 0.0 && chi.is_finite()) {
            return Err(Error::new(format!(
                "grid.stiffening = {chi}: allowed 0 (plain elasticity) or more (1 or 2 are usual)"
            )));
        }
        if !(nu > -1.0 && nu < 0.5) {
            return Err(Error::new(format!(
                "grid.poisson_ratio = {nu}: allowed -1 < nu < 0.5"
            )));
        }
        if moving.is_empty() {
            return Err(Error::new(
                "grid.moving: at least one boundary region (the fluid-solid interface)",
            ));
        }
        let (held, moving_nodes) = holds(mesh, moving, sliding)?;
        let (k_mat, stiffening) = stiffness(mesh, chi, nu)?;
        let pattern = k_mat.pattern.clone();
        // the held rows and columns replaced by the identity (the data enter the
        // right-hand side through the kept matrix)
        let mut a = k_mat.clone();
        for i in 0..pattern.n {
            for k in pattern.row_ptr[i]..pattern.row_ptr[i + 1] {
                let j = pattern.col_idx[k];
                if held[i] != 0 || held[j] != 0 {
                    a.values[k] = if i == j { 1.0 } else { 0.0 };
                }
            }
        }
        let t = std::time::Instant::now();
        let mut ldlt = SymmetricLdlt::new(pattern.clone())?;
        ldlt.factor(&a, &vec![1i8; pattern.n])
            .map_err(|e| e.context("grid: the stiffness factorization"))?;
        Ok(Grid {
            mesh: mesh.clone(),
            moving: moving_nodes,
            held,
            stiffness: k_mat,
            ldlt,
            stiffening,
            factor_s: t.elapsed().as_secs_f64(),
            solve_s: 0.0,
        })
    }

    /// The mesh nodes of the moving interface (sorted): the order of
    /// [`deform`](Self::deform)'s data.
    pub fn moving_nodes(&self) -> &[usize] {
        &self.moving
    }

    /// The node displacements of the mesh for the interface displacement `interface`
    /// (one vector per [`moving_nodes`](Self::moving_nodes) entry).
    pub fn displacement(&mut self, interface: &[[f64; 3]]) -> Result<Vec<[f64; 3]>, Error> {
        if interface.len() != self.moving.len() {
            return Err(Error::new(format!(
                "grid: {} interface displacements for {} interface nodes",
                interface.len(),
                self.moving.len()
            )));
        }
        if let Some(k) = interface
            .iter()
            .position(|u| u.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::new(format!(
                "grid: non-finite interface displacement at interface node {k} (mesh node {})",
                self.moving[k]
            )));
        }
        let t = std::time::Instant::now();
        let d = self.mesh.dim();
        let n = self.held.len();
        let mut data = vec![0.0; n];
        for (&node, u) in self.moving.iter().zip(interface) {
            data[node * d..node * d + d].copy_from_slice(&u[..d]);
        }
        // b = −K u_data on the free rows, the data on the held ones
        let mut ku = vec![0.0; n];
        self.stiffness.mul_vec(&data, &mut ku);
        let mut b: Vec<f64> = (0..n)
            .map(|i| if self.held[i] != 0 { data[i] } else { -ku[i] })
            .collect();
        self.ldlt.solve_in_place(&mut b)?;
        self.solve_s += t.elapsed().as_secs_f64();
        Ok((0..self.mesh.nodes.len())
            .map(|i| {
                let mut u = [0.0; 3];
                u[..d].copy_from_slice(&b[i * d..i * d + d]);
                u
            })
            .collect())
    }

    /// The moved node positions for the interface displacement, and the moved mesh's
    /// quality (the smallest scaled Jacobian and its cell); an inverted cell is an error
    /// that names it.
    pub fn deform(&mut self, interface: &[[f64; 3]]) -> Result<(Vec<[f64; 3]>, f64, usize), Error> {
        let u = self.displacement(interface)?;
        let nodes: Vec<[f64; 3]> = self
            .mesh
            .nodes
            .iter()
            .zip(&u)
            .map(|(x, v)| [x[0] + v[0], x[1] + v[1], x[2] + v[2]])
            .collect();
        let (q, cell) = min_scaled_jacobian(&self.mesh, &nodes);
        if !(q > 0.0) {
            let x = self.mesh.cell_nodes(cell)[0];
            return Err(Error::new(format!(
                "grid: cell {cell} inverted by the interface motion (scaled Jacobian {q:.3e}; first node {x} at {:?}): the wall moved too far for the fluid mesh (a finer mesh near the wall, grid.stiffening, or smaller time steps)",
                nodes[x]
            )));
        }
        Ok((nodes, q, cell))
    }
}

/// The smallest scaled Jacobian `det F / ∏_k |F ê_k|` over the cells of `mesh` with its
/// nodes at `nodes`, sampled at each cell's quadrature points and vertices, and the cell
/// where it is.
pub fn min_scaled_jacobian(mesh: &Mesh, nodes: &[[f64; 3]]) -> (f64, usize) {
    let geo = RefElement::geometry(mesh.shape);
    let d = mesh.dim();
    let quad = Quadrature::for_shape(mesh.shape, fem::fe::default_degree(mesh.shape));
    let points: Vec<[f64; 3]> = quad
        .points
        .iter()
        .copied()
        .chain(mesh.shape.reference_vertices())
        .collect();
    let ng = geo.len();
    let mut vals = vec![0.0; points.len() * ng];
    let mut grads = vec![[0.0; 3]; points.len() * ng];
    for (p, x) in points.iter().enumerate() {
        geo.eval(
            *x,
            &mut vals[p * ng..(p + 1) * ng],
            &mut grads[p * ng..(p + 1) * ng],
        );
    }
    let mut worst = (f64::INFINITY, 0);
    for c in 0..mesh.num_cells() {
        let cn = mesh.cell_nodes(c);
        for p in 0..points.len() {
            let r = p * ng..(p + 1) * ng;
            let (_, f) = isoparametric(&vals[r.clone()], &grads[r], cn, nodes, d);
            let (_, det) = inverse(d, &f);
            let lengths: f64 = (0..d)
                .map(|k| (0..d).map(|a| f[a][k] * f[a][k]).sum::<f64>().sqrt())
                .product();
            let q = det / lengths.max(1e-300);
            if q < worst.0 || q.is_nan() {
                worst = (q, c);
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use fem::CellShape;

    const SHAPES: [CellShape; 4] = [
        CellShape::Quad,
        CellShape::Tri,
        CellShape::Hex,
        CellShape::Tet,
    ];

    fn unit_box(shape: CellShape, n: usize) -> Mesh {
        crate::box_mesh(shape, &[n], [0.0; 3], [1.0; 3]).unwrap()
    }

    #[test]
    fn an_affine_boundary_motion_is_reproduced_inside() {
        // plain elasticity (χ = 0): an affine displacement has a uniform stress, so held
        // on the whole boundary it is the solution, and P2/Q2 hold it exactly
        for shape in SHAPES {
            let mesh = crate::wavy_box(shape, 2, 0.05).unwrap();
            let affine = |x: [f64; 3]| {
                [
                    0.1 * x[0] - 0.05 * x[1] + 0.02 * x[2] + 0.01,
                    0.03 * x[0] + 0.08 * x[1] - 0.04 * x[2],
                    if shape.dim() == 3 {
                        -0.02 * x[0] + 0.05 * x[2]
                    } else {
                        0.0
                    },
                ]
            };
            let mut g = Grid::new(&mesh, &["all".into()], &[], 0.0, 0.3).unwrap();
            let data: Vec<[f64; 3]> = g
                .moving_nodes()
                .iter()
                .map(|&n| affine(mesh.nodes[n]))
                .collect();
            let u = g.displacement(&data).unwrap();
            let err = mesh
                .nodes
                .iter()
                .zip(&u)
                .map(|(x, v)| {
                    let e = affine(*x);
                    (0..3).map(|k| (v[k] - e[k]).abs()).fold(0.0, f64::max)
                })
                .fold(0.0, f64::max);
            println!("grid, {shape:?}: affine motion reproduced to {err:.2e}");
            assert!(err < 1e-12, "{shape:?}: {err}");
        }
    }

    /// A channel [0, 1] × [0, 1] graded towards the wall y = 0 (vertices at y = s³:
    /// wall cells 1/216 of the height, the top ones 0.42), the wall pushed up by
    /// `amplitude`, the sides sliding, the top held: the smallest scaled Jacobian, and
    /// the largest relative volume change of the cells at the wall (plain elasticity
    /// compresses every cell by about the same ratio; stiffened, the thin wall cells
    /// move rigidly and the coarse ones far from the wall take the compression).
    fn bump(shape: CellShape, chi: f64, amplitude: f64) -> Result<(f64, f64), Error> {
        let n = 6;
        let mut mesh = unit_box(shape, n);
        // vertices at y = s³ of the lattice's s, midside nodes halfway (straight edges)
        let g = |j: f64| (j / (2 * n) as f64).powi(3);
        for x in &mut mesh.nodes {
            let j = (x[1] * (2 * n) as f64).round();
            x[1] = if (j as usize).is_multiple_of(2) {
                g(j)
            } else {
                0.5 * (g(j - 1.0) + g(j + 1.0))
            };
        }
        let mut grid = Grid::new(
            &mesh,
            &["ymin".into()],
            &["xmin".into(), "xmax".into()],
            chi,
            0.3,
        )?;
        let data: Vec<[f64; 3]> = grid
            .moving_nodes()
            .iter()
            .map(|_| [0.0, amplitude, 0.0])
            .collect();
        let (nodes, q, _) = grid.deform(&data)?;
        // the held top wall stays put, its corners on the sliding sides included
        let top = mesh.facets_node_ids(&mesh.facets_of("ymax").unwrap());
        for n in top {
            assert_eq!(nodes[n], mesh.nodes[n], "top node {n}");
        }
        let mut moved = mesh.clone();
        moved.nodes = nodes;
        let geo = RefElement::geometry(shape);
        let quad = Quadrature::for_shape(shape, fem::fe::default_degree(shape));
        let (mut before, mut after) = (
            CellValues::new(&geo, &geo, &quad),
            CellValues::new(&geo, &geo, &quad),
        );
        let mut worst: f64 = 0.0;
        for f in mesh.facets_of("ymin").unwrap() {
            before.reinit(&mesh, f.cell)?;
            after.reinit(&moved, f.cell)?;
            worst = worst.max((after.volume / before.volume - 1.0).abs());
        }
        Ok((q, worst))
    }

    #[test]
    fn stiffening_keeps_the_small_wall_cells_and_inversion_is_named() {
        for shape in [CellShape::Quad, CellShape::Tri] {
            let (q0, v0) = bump(shape, 0.0, 0.2).unwrap();
            let (q1, v1) = bump(shape, 1.0, 0.2).unwrap();
            let (q2, v2) = bump(shape, 2.0, 0.2).unwrap();
            println!(
                "graded channel {shape:?}, wall moved by 20 % of the height: wall cells' largest volume change chi 0: {v0:.3e}, chi 1: {v1:.3e}, chi 2: {v2:.3e}; min scaled Jacobian {q0:.3}, {q1:.3}, {q2:.3}"
            );
            // the stiffened small cells move nearly rigidly
            assert!(v1 < 0.5 * v0 && v2 < 0.5 * v1, "{shape:?}: {v0} {v1} {v2}");
            // through the top wall: inverted, named
            let e = bump(shape, 1.0, 1.2).unwrap_err().to_string();
            assert!(e.contains("grid: cell ") && e.contains("inverted"), "{e}");
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let mesh = unit_box(CellShape::Quad, 2);
        let e = |m: &[&str], s: &[&str], chi: f64, nu: f64| {
            let m: Vec<String> = m.iter().map(|s| s.to_string()).collect();
            let s: Vec<String> = s.iter().map(|s| s.to_string()).collect();
            Grid::new(&mesh, &m, &s, chi, nu)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default()
        };
        assert!(e(&["ymin"], &[], -1.0, 0.3).contains("grid.stiffening = -1"));
        assert!(e(&["ymin"], &[], 0.0, 0.5).contains("grid.poisson_ratio = 0.5"));
        assert!(e(&[], &[], 0.0, 0.3).contains("grid.moving"));
        assert!(e(&["wal"], &[], 0.0, 0.3).contains("grid.moving[0]"));
        let mut g = Grid::new(&mesh, &["ymin".into()], &[], 0.0, 0.3).unwrap();
        let n = g.moving_nodes().len();
        assert!(g
            .displacement(&vec![[0.0; 3]; n + 1])
            .unwrap_err()
            .to_string()
            .contains("interface displacements"));
        let mut bad = vec![[0.0; 3]; n];
        bad[1][0] = f64::NAN;
        assert!(g
            .displacement(&bad)
            .unwrap_err()
            .to_string()
            .contains("non-finite"));
        // a curved region cannot slide
        let tube = crate::lumen(CellShape::Hex, 1.0, 2.0, [2, 2, 2]).unwrap();
        let m = vec!["inlet".to_string()];
        let s = vec!["wall".to_string()];
        let msg = Grid::new(&tube, &m, &s, 0.0, 0.3)
            .err()
            .unwrap()
            .to_string();
        assert!(
            msg.contains("grid.sliding[0] = \"wall\": not a plane"),
            "{msg}"
        );
    }
}
