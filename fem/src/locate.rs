//! Point location: the cell of a mesh that holds a physical point, and the point's
//! reference coordinates in it — the inverse of the isoparametric map `x(ξ) = Σ N_i(ξ) x_i`
//! by Newton's method, so curved (quadratic) cells are located exactly.
//!
//! This is how a fictitious-domain interface Γ_fd, given as points by another process,
//! is found in the fluid mesh (paper section 2.4: the fluid's velocity and test functions
//! evaluated on the immersed interface, eq. 46–53). Cells are binned by their node boxes
//! (padded for the bulge of a curved edge) on a uniform grid; a point is tried in the
//! cells of its bin. A straight segment is cut where it passes from cell to cell
//! ([`Locator::pieces`]), so a quadrature per piece integrates the fluid's basis exactly.

use crate::element::{CellShape, RefElement};
use crate::fe::{inverse, isoparametric};
use crate::mesh::Mesh;

/// How far outside the reference cell (in reference coordinates) a point still counts
/// as inside: points on a shared facet are found in either cell.
pub const INSIDE_TOLERANCE: f64 = 1e-10;

/// How much of a segment's length may lie outside the mesh at either end in
/// [`Locator::pieces`].
pub const END_OUTSIDE: f64 = 1e-2;

/// The shortest piece of a segment in one cell that [`Locator::pieces`] keeps (of the
/// segment's parameter `s`): shorter, it joins the piece before it.
pub const SHORTEST_PIECE: f64 = 1e-12;

/// Why [`Locator::pieces`] could not cut a segment: at the segment's parameter `s`, the
/// point is in no cell of the mesh (`Outside`: past the [`END_OUTSIDE`] allowed at an
/// end), or the walk from cell to cell lost its way in the mesh (`Lost`: a cell whose
/// exit leads to no neighbour, a cell crossed twice — a strongly curved cell).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Crossing {
    Outside { s: f64 },
    Lost { s: f64 },
}

/// The bins of a mesh's cells, for [`Locator::locate`].
#[derive(Clone, Debug)]
pub struct Locator {
    geometry: RefElement,
    lo: [f64; 3],
    size: [f64; 3],
    n: [usize; 3],
    bins: Vec<Vec<usize>>,
}

/// Where `below` changes from true (at `lo`) to false (at `hi`), to 1e-14: the last
/// point found true and the first found false.
fn bisect(mut lo: f64, mut hi: f64, below: impl Fn(f64) -> bool) -> (f64, f64) {
    while hi - lo > 1e-14 {
        let mid = 0.5 * (lo + hi);
        if below(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, hi)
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
        self.bin(mesh, x)?.iter().find_map(|&c| {
            self.reference_point(mesh, c, x)
                .filter(|xi| inside(mesh.shape, *xi, INSIDE_TOLERANCE))
                .map(|xi| (c, xi))
        })
    }

    /// The cells of the bin of `x`; none outside the bins.
    fn bin(&self, mesh: &Mesh, x: [f64; 3]) -> Option<&[usize]> {
        let mut idx = [0usize; 3];
        for k in 0..mesh.dim() {
            let v = ((x[k] - self.lo[k]) / self.size[k]).floor();
            if !(v >= 0.0 && (v as usize) < self.n[k]) {
                return None;
            }
            idx[k] = v as usize;
        }
        Some(&self.bins[(idx[2] * self.n[1] + idx[1]) * self.n[0] + idx[0]])
    }

    /// The straight segment from `a` to `b` cut where it passes from cell to cell: its
    /// pieces `(s0, s1, cell)` in order, `x(s) = a + s (b − a)` in `cell` for `s0 ≤ s ≤ s1`,
    /// from `s = 0` to `1`, each piece starting where the last ended. The exits are found
    /// by bisection on `s` to 1e-14 (a cell is convex along the segment, its straight
    /// cells exactly, curved ones to the bulge of their edges), so a quadrature rule per
    /// piece integrates the fluid's basis, a polynomial in each cell, as if the segment
    /// were one cell's. A segment along a facet is cut at the facets' ends; a piece
    /// shorter than [`SHORTEST_PIECE`] (a segment through a vertex, touching a cell
    /// within the inside tolerance) joins the piece before it. An end of the segment may
    /// lie outside the mesh by up to [`END_OUTSIDE`] of its length (a leaflet's tip
    /// pressed onto a curved wall, the mesh's chords inside it): that bit belongs to the
    /// piece next to it, the cell's map extended.
    pub fn pieces(
        &self,
        mesh: &Mesh,
        a: [f64; 3],
        b: [f64; 3],
    ) -> Result<Vec<(f64, f64, usize)>, Crossing> {
        let at = |s: f64| [0, 1, 2].map(|k| a[k] + s * (b[k] - a[k]));
        let holds = |c: usize, s: f64| {
            self.reference_point(mesh, c, at(s))
                .is_some_and(|xi| inside(mesh.shape, xi, INSIDE_TOLERANCE))
        };
        let (mut start, mut cell) = match self.locate(mesh, at(0.0)) {
            Some((c, _)) => (0.0, c),
            None if self.locate(mesh, at(END_OUTSIDE)).is_some() => {
                // the start outside: the walk from where the segment enters the mesh
                let (_, entry) = bisect(0.0, END_OUTSIDE, |s| self.locate(mesh, at(s)).is_none());
                match self.locate(mesh, at(entry)) {
                    Some((c, _)) => (entry, c),
                    None => return Err(Crossing::Lost { s: entry }),
                }
            }
            None => return Err(Crossing::Outside { s: 0.0 }),
        };
        let mut pieces: Vec<(f64, f64, usize)> = Vec::new();
        let push = |pieces: &mut Vec<(f64, f64, usize)>, s0: f64, s1: f64, c: usize| match pieces
            .last_mut()
        {
            Some(last) if s1 - s0 < SHORTEST_PIECE => last.1 = s1,
            _ => pieces.push((s0, s1, c)),
        };
        // a bound on the pieces: a segment crosses each cell once
        for _ in 0..=mesh.num_cells() {
            if holds(cell, 1.0) {
                push(&mut pieces, start, 1.0, cell);
                break;
            }
            let (lo, hi) = bisect(start, 1.0, |s| holds(cell, s));
            if lo > start {
                push(&mut pieces, start, lo, cell);
            }
            // the next cell: the one past the exit (beyond the inside tolerance)
            let probe = (hi + 1e-9).min(1.0);
            match self.locate_other(mesh, at(probe), cell) {
                Some(next) => cell = next,
                None if 1.0 - lo <= END_OUTSIDE && self.locate(mesh, at(1.0)).is_none() => {
                    // the end outside the mesh
                    if pieces.is_empty() {
                        pieces.push((start, lo, cell));
                    }
                    pieces.last_mut().expect("a piece").1 = 1.0;
                    break;
                }
                None if self.locate(mesh, at(probe)).is_none() => {
                    return Err(Crossing::Outside { s: probe })
                }
                None => return Err(Crossing::Lost { s: probe }),
            }
            start = lo;
        }
        if pieces.last().map(|p| p.1) != Some(1.0) {
            return Err(Crossing::Lost { s: start });
        }
        pieces[0].0 = 0.0;
        Ok(pieces)
    }

    /// The cell holding `x` other than `not` (a point near a facet of `not`).
    fn locate_other(&self, mesh: &Mesh, x: [f64; 3], not: usize) -> Option<usize> {
        self.bin(mesh, x)?.iter().copied().find(|&c| {
            c != not
                && self
                    .reference_point(mesh, c, x)
                    .is_some_and(|xi| inside(mesh.shape, xi, INSIDE_TOLERANCE))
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
