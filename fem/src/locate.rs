//! Point location: the cell of a mesh that holds a physical point, and the point's
//! reference coordinates in it — the inverse of the isoparametric map `x(ξ) = Σ N_i(ξ) x_i`
//! by Newton's method, so curved (quadratic) cells are located exactly.
//!
//! This is how a fictitious-domain interface Γ_fd, given as points by another process,
//! is found in the fluid mesh (paper section 2.4: the fluid's velocity and test functions
//! evaluated on the immersed interface, eq. 46–53). Cells are binned by their node boxes
//! (padded for the bulge of a curved edge) on a uniform grid; a point is tried in the
//! cells of its bin.

use crate::element::{CellShape, RefElement};
use crate::fe::{inverse, isoparametric};
use crate::mesh::Mesh;

/// How far outside the reference cell (in reference coordinates) a point still counts
/// as inside: points on a shared facet are found in either cell.
pub const INSIDE_TOLERANCE: f64 = 1e-10;

/// The bins of a mesh's cells, for [`Locator::locate`].
#[derive(Clone, Debug)]
pub struct Locator {
    geometry: RefElement,
    lo: [f64; 3],
    size: [f64; 3],
    n: [usize; 3],
    bins: Vec<Vec<usize>>,
}

/// Whether reference point `xi` lies in the reference cell of `shape`, within `tol`.
pub fn inside(shape: CellShape, xi: [f64; 3], tol: f64) -> bool {
    let dim = shape.dim();
    if shape.is_simplex() {
        xi[..dim].iter().all(|&v| v >= -tol) && xi[..dim].iter().sum::<f64>() <= 1.0 + tol
    } else {
        xi[..dim].iter().all(|&v| v.abs() <= 1.0 + tol)
    }
}

impl Locator {
    pub fn new(mesh: &Mesh) -> Locator {
        let dim = mesh.dim();
        let (mut lo, mut hi) = mesh.bounding_box();
        let ncell = mesh.num_cells().max(1);
        let per_dim = (ncell as f64).powf(1.0 / dim as f64).ceil().max(1.0) as usize;
        let mut n = [1usize; 3];
        let mut size = [1.0; 3];
        for k in 0..dim {
            let pad = 1e-9 * (hi[k] - lo[k]).abs().max(1.0);
            lo[k] -= pad;
            hi[k] += pad;
            n[k] = per_dim;
            size[k] = (hi[k] - lo[k]) / per_dim as f64;
        }
        let mut bins = vec![Vec::new(); n[0] * n[1] * n[2]];
        for c in 0..mesh.num_cells() {
            let (mut a, mut b) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for &p in mesh.cell_nodes(c) {
                for k in 0..dim {
                    a[k] = a[k].min(mesh.nodes[p][k]);
                    b[k] = b[k].max(mesh.nodes[p][k]);
                }
            }
            // a curved edge bulges past its nodes by less than a quarter of the box
            let mut range = [(0, 0); 3];
            for k in 0..dim {
                let pad = 0.25 * (b[k] - a[k]);
                let i0 = ((a[k] - pad - lo[k]) / size[k]).floor().max(0.0) as usize;
                let i1 = (((b[k] + pad - lo[k]) / size[k]).floor().max(0.0) as usize).min(n[k] - 1);
                range[k] = (i0.min(n[k] - 1), i1);
            }
            for i in range[0].0..=range[0].1 {
                for j in range[1].0..=range[1].1 {
                    for l in range[2].0..=range[2].1 {
                        bins[(l * n[1] + j) * n[0] + i].push(c);
                    }
                }
            }
        }
        Locator {
            geometry: RefElement::geometry(mesh.shape),
            lo,
            size,
            n,
            bins,
        }
    }

    /// The cell holding `x` and the reference coordinates of `x` in it; none outside the
    /// mesh. A point on a facet shared by cells is given in the first cell found.
    pub fn locate(&self, mesh: &Mesh, x: [f64; 3]) -> Option<(usize, [f64; 3])> {
        let dim = mesh.dim();
        let mut idx = [0usize; 3];
        for k in 0..dim {
            let v = ((x[k] - self.lo[k]) / self.size[k]).floor();
            if !(v >= 0.0 && (v as usize) < self.n[k]) {
                return None;
            }
            idx[k] = v as usize;
        }
        let bin = &self.bins[(idx[2] * self.n[1] + idx[1]) * self.n[0] + idx[0]];
        bin.iter().find_map(|&c| {
            self.reference_point(mesh, c, x)
                .filter(|xi| inside(mesh.shape, *xi, INSIDE_TOLERANCE))
                .map(|xi| (c, xi))
        })
    }

    /// The reference point of cell `c` that the isoparametric map takes to `x` (Newton
    /// from the cell's centre, to 1e-13 of the cell's size); none if Newton does not
    /// converge (far outside a strongly curved cell).
    pub fn reference_point(&self, mesh: &Mesh, c: usize, x: [f64; 3]) -> Option<[f64; 3]> {
        let dim = mesh.dim();
        let nodes = mesh.cell_nodes(c);
        let ng = self.geometry.len();
        let (mut vals, mut grads) = (vec![0.0; ng], vec![[0.0; 3]; ng]);
        let mut xi = crate::element::mean(&mesh.shape.reference_vertices());
        let scale = nodes
            .iter()
            .map(|&p| {
                (0..dim)
                    .map(|k| (mesh.nodes[p][k] - mesh.nodes[nodes[0]][k]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        for _ in 0..30 {
            self.geometry.eval(xi, &mut vals, &mut grads);
            let (y, f) = isoparametric(&vals, &grads, nodes, &mesh.nodes, dim);
            let r: Vec<f64> = (0..dim).map(|k| x[k] - y[k]).collect();
            let (inv, det) = inverse(dim, &f);
            if !(det.abs() > 0.0) || !det.is_finite() {
                return None;
            }
            let mut step = 0.0f64;
            for a in 0..dim {
                let d: f64 = (0..dim).map(|b| inv[a][b] * r[b]).sum();
                xi[a] += d;
                step = step.max(d.abs());
            }
            if r.iter().fold(0.0f64, |m, v| m.max(v.abs())) <= 1e-13 * scale && step < 1e-10 {
                return Some(xi);
            }
            if xi.iter().any(|v| !v.is_finite() || v.abs() > 10.0) {
                return None;
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random reference points of every curved test cell are mapped forward and found
    /// again: the same cell, the same reference point to 1e-12; points outside the cell
    /// are not in it.
    #[test]
    fn the_inverse_isoparametric_map_finds_points_of_curved_cells() {
        for shape in [
            CellShape::Tri,
            CellShape::Quad,
            CellShape::Tet,
            CellShape::Hex,
        ] {
            // one cell, its quadratic geometry nodes on a smooth warp of the reference cell
            let warp = |x: [f64; 3]| {
                [
                    x[0] + 0.08 * (1.3 * x[1]).sin(),
                    x[1] + 0.08 * (1.1 * x[0]).cos() + 0.05 * x[2],
                    x[2] + 0.06 * (0.9 * x[0] * x[1]).sin(),
                ]
            };
            let nodes: Vec<[f64; 3]> = shape
                .reference_nodes()
                .into_iter()
                .map(|x| {
                    let w = warp(x);
                    [0, 1, 2].map(|k| if k < shape.dim() { w[k] } else { 0.0 })
                })
                .collect();
            let mesh = Mesh {
                shape,
                cells: (0..nodes.len()).collect(),
                nodes,
                cell_tags: vec![0],
                cell_regions: Vec::new(),
                boundary: Vec::new(),
                boundary_regions: Vec::new(),
            };
            let loc = Locator::new(&mesh);
            let geometry = RefElement::geometry(shape);
            let ng = geometry.len();
            let (mut vals, mut grads) = (vec![0.0; ng], vec![[0.0; 3]; ng]);
            let dim = shape.dim();
            let mut worst: f64 = 0.0;
            for k in 0..50 {
                // a point inside the reference cell
                let s = |j: usize| ((k * 7 + j * 13) % 17) as f64 / 17.0;
                let mut xi = [0.0; 3];
                if shape.is_simplex() {
                    let mut left = 1.0;
                    for (a, v) in xi.iter_mut().enumerate().take(dim) {
                        *v = 0.9 * left * s(a);
                        left -= *v;
                    }
                } else {
                    for (a, v) in xi.iter_mut().enumerate().take(dim) {
                        *v = 1.8 * s(a) - 0.9;
                    }
                }
                geometry.eval(xi, &mut vals, &mut grads);
                let (x, _) = isoparametric(&vals, &grads, mesh.cell_nodes(0), &mesh.nodes, dim);
                let (c, found) = loc.locate(&mesh, x).expect("inside");
                assert_eq!(c, 0);
                for a in 0..dim {
                    worst = worst.max((found[a] - xi[a]).abs());
                }
            }
            assert!(worst < 1e-12, "{shape:?}: {worst:e}");
            // far outside the cell
            let (_, hi) = mesh.bounding_box();
            assert!(loc
                .locate(&mesh, [hi[0] + 1.0, hi[1] + 1.0, hi[2] + 1.0])
                .is_none());
        }
    }
}
