//! Values of the basis functions on physical cells and facets.
//!
//! With the isoparametric map `x(ξ) = Σ_i N_i(ξ) x_i` and `F = ∂x/∂ξ`:
//! `∇φ = F^{-T} ∇_ξ φ`, `dΩ = det F dξ`, and on a facet with reference outward normal `N`
//! (Nanson) `n dΓ = det F F^{-T} N dΓ_ξ`: curved facets get their exact isoparametric
//! normals and surface Jacobians.
//!
//! Facet values use the *cell's* basis at the facet's quadrature points, so a traction or
//! pressure load `∫_Γ t·w dΓ` acts on every velocity node of the facet (face bubbles of
//! tetrahedra included).

use crate::element::{CellShape, RefElement};
use crate::mesh::Mesh;
use crate::quadrature::Quadrature;
use crate::Error;

/// Basis values and reference gradients tabulated at quadrature points.
#[derive(Clone, Debug)]
pub struct Tabulation {
    pub points: Vec<[f64; 3]>,
    pub weights: Vec<f64>,
    pub geo_vals: Vec<f64>,
    pub geo_grads: Vec<[f64; 3]>,
    pub vals: Vec<f64>,
    pub grads: Vec<[f64; 3]>,
    pub ng: usize,
    pub nv: usize,
}

impl Tabulation {
    pub fn new(
        geometry: &RefElement,
        element: &RefElement,
        points: &[[f64; 3]],
        weights: &[f64],
    ) -> Self {
        let (ng, nv) = (geometry.len(), element.len());
        let nq = points.len();
        let mut t = Tabulation {
            points: points.to_vec(),
            weights: weights.to_vec(),
            geo_vals: vec![0.0; nq * ng],
            geo_grads: vec![[0.0; 3]; nq * ng],
            vals: vec![0.0; nq * nv],
            grads: vec![[0.0; 3]; nq * nv],
            ng,
            nv,
        };
        for (q, p) in points.iter().enumerate() {
            geometry.eval(*p, &mut t.geo_vals[q * ng..], &mut t.geo_grads[q * ng..]);
            element.eval(*p, &mut t.vals[q * nv..], &mut t.grads[q * nv..]);
        }
        t
    }

    pub fn len(&self) -> usize {
        self.weights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }
}

/// Point `x = Σ N_i x_i` and Jacobian `F = Σ x_i ⊗ ∇_ξ N_i` of the isoparametric map, from
/// the geometry basis values and reference gradients at one point.
pub fn isoparametric(
    vals: &[f64],
    grads: &[[f64; 3]],
    cell_nodes: &[usize],
    coords: &[[f64; 3]],
    dim: usize,
) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut x = [0.0; 3];
    let mut f = [[0.0; 3]; 3];
    for (i, &n) in cell_nodes.iter().enumerate() {
        let p = coords[n];
        for a in 0..dim {
            x[a] += vals[i] * p[a];
            for b in 0..dim {
                f[a][b] += p[a] * grads[i][b];
            }
        }
    }
    (x, f)
}

/// `F^{-T} g`: a reference gradient (or normal) pushed to physical coordinates.
#[inline]
pub fn push_forward(inv: &[[f64; 3]; 3], dim: usize, g: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for a in 0..dim {
        for b in 0..dim {
            out[a] += inv[b][a] * g[b];
        }
    }
    out
}

/// Inverse and determinant of the leading `dim x dim` block.
pub fn inverse(dim: usize, f: &[[f64; 3]; 3]) -> ([[f64; 3]; 3], f64) {
    let mut inv = [[0.0; 3]; 3];
    match dim {
        1 => {
            inv[0][0] = 1.0 / f[0][0];
            (inv, f[0][0])
        }
        2 => {
            let det = f[0][0] * f[1][1] - f[0][1] * f[1][0];
            inv[0][0] = f[1][1] / det;
            inv[0][1] = -f[0][1] / det;
            inv[1][0] = -f[1][0] / det;
            inv[1][1] = f[0][0] / det;
            (inv, det)
        }
        _ => {
            let c00 = f[1][1] * f[2][2] - f[1][2] * f[2][1];
            let c01 = f[1][2] * f[2][0] - f[1][0] * f[2][2];
            let c02 = f[1][0] * f[2][1] - f[1][1] * f[2][0];
            let det = f[0][0] * c00 + f[0][1] * c01 + f[0][2] * c02;
            inv[0][0] = c00 / det;
            inv[1][0] = c01 / det;
            inv[2][0] = c02 / det;
            inv[0][1] = (f[0][2] * f[2][1] - f[0][1] * f[2][2]) / det;
            inv[1][1] = (f[0][0] * f[2][2] - f[0][2] * f[2][0]) / det;
            inv[2][1] = (f[0][1] * f[2][0] - f[0][0] * f[2][1]) / det;
            inv[0][2] = (f[0][1] * f[1][2] - f[0][2] * f[1][1]) / det;
            inv[1][2] = (f[0][2] * f[1][0] - f[0][0] * f[1][2]) / det;
            inv[2][2] = (f[0][0] * f[1][1] - f[0][1] * f[1][0]) / det;
            (inv, det)
        }
    }
}

/// Physical values on one cell at the quadrature points of a [`Tabulation`].
#[derive(Clone, Debug)]
pub struct CellValues {
    /// reference tabulation, shared by all clones (a per-cell cache clones these values)
    pub tab: std::sync::Arc<Tabulation>,
    pub dim: usize,
    /// Quadrature points in physical space.
    pub x: Vec<[f64; 3]>,
    /// Quadrature weight times det F.
    pub jxw: Vec<f64>,
    /// Physical gradients of the velocity basis, `grads[q * nv + i]`.
    pub grads: Vec<[f64; 3]>,
    /// Pressure basis values `psi[q * np + k]`, `np = dim + 1`.
    pub psi: Vec<f64>,
    /// Centroid and size `h = |Ω_e|^(1/dim)` of the pressure basis.
    pub centroid: [f64; 3],
    pub h: f64,
    pub volume: f64,
    pub cell: usize,
    centre_geo: Vec<f64>,
}

impl CellValues {
    pub fn new(geometry: &RefElement, element: &RefElement, quad: &Quadrature) -> CellValues {
        let tab = std::sync::Arc::new(Tabulation::new(
            geometry,
            element,
            &quad.points,
            &quad.weights,
        ));
        let dim = geometry.shape.dim();
        let nq = tab.len();
        let mut centre_geo = vec![0.0; geometry.len()];
        let mut g = vec![[0.0; 3]; geometry.len()];
        let c = crate::element::mean(&geometry.shape.reference_vertices());
        geometry.eval(c, &mut centre_geo, &mut g);
        CellValues {
            x: vec![[0.0; 3]; nq],
            jxw: vec![0.0; nq],
            grads: vec![[0.0; 3]; nq * tab.nv],
            psi: vec![0.0; nq * (dim + 1)],
            tab,
            dim,
            centroid: [0.0; 3],
            h: 1.0,
            volume: 0.0,
            cell: 0,
            centre_geo,
        }
    }

    pub fn nq(&self) -> usize {
        self.tab.len()
    }

    pub fn nv(&self) -> usize {
        self.tab.nv
    }

    /// Velocity basis value `φ_i` at quadrature point `q`.
    #[inline]
    pub fn phi(&self, q: usize, i: usize) -> f64 {
        self.tab.vals[q * self.tab.nv + i]
    }

    pub fn np(&self) -> usize {
        self.dim + 1
    }

    /// Evaluate on cell `c` of `mesh`; fails on a non-positive Jacobian.
    pub fn reinit(&mut self, mesh: &Mesh, c: usize) -> Result<(), Error> {
        let cn = mesh.cell_nodes(c);
        let (ng, nv, dim) = (self.tab.ng, self.tab.nv, self.dim);
        self.cell = c;
        let mut centroid = [0.0; 3];
        for (i, &n) in cn.iter().enumerate() {
            for k in 0..3 {
                centroid[k] += self.centre_geo[i] * mesh.nodes[n][k];
            }
        }
        self.centroid = centroid;
        let mut volume = 0.0;
        for q in 0..self.tab.len() {
            let g = q * ng..(q + 1) * ng;
            let (x, f) = isoparametric(
                &self.tab.geo_vals[g.clone()],
                &self.tab.geo_grads[g],
                cn,
                &mesh.nodes,
                dim,
            );
            let (inv, det) = inverse(dim, &f);
            if !(det > 0.0) {
                return Err(Error::new(format!(
                    "cell {c} has a non-positive Jacobian det F = {det:.3e} at quadrature point {q} (inverted or degenerate cell)"
                )));
            }
            self.x[q] = x;
            self.jxw[q] = det * self.tab.weights[q];
            volume += self.jxw[q];
            for i in 0..nv {
                self.grads[q * nv + i] = push_forward(&inv, dim, self.tab.grads[q * nv + i]);
            }
        }
        self.volume = volume;
        self.h = volume.powf(1.0 / dim as f64);
        let np = dim + 1;
        for q in 0..self.tab.len() {
            self.psi[q * np] = 1.0;
            for a in 0..dim {
                self.psi[q * np + 1 + a] = (self.x[q][a] - self.centroid[a]) / self.h;
            }
        }
        Ok(())
    }

    /// Pressure basis at an arbitrary physical point of the current cell.
    pub fn psi_at(&self, x: [f64; 3], out: &mut [f64]) {
        out[0] = 1.0;
        for a in 0..self.dim {
            out[1 + a] = (x[a] - self.centroid[a]) / self.h;
        }
    }
}

/// Values on boundary facets: the cell basis at the facet's quadrature points.
#[derive(Clone, Debug)]
pub struct FacetValues {
    /// One tabulation per local facet of the cell shape.
    tabs: Vec<Tabulation>,
    ref_normals: Vec<[f64; 3]>,
    ref_area: Vec<f64>,
    pub dim: usize,
    /// the cell and its local facet of the last [`FacetValues::reinit`]
    pub cell: usize,
    pub facet: usize,
    pub x: Vec<[f64; 3]>,
    /// Unit outward normals.
    pub normals: Vec<[f64; 3]>,
    /// Quadrature weight times surface Jacobian.
    pub jxw: Vec<f64>,
    pub grads: Vec<[f64; 3]>,
}

impl FacetValues {
    pub fn new(geometry: &RefElement, element: &RefElement, degree: usize) -> FacetValues {
        let shape = geometry.shape;
        let fq = Quadrature::for_shape(shape.facet_shape(), degree);
        let mut tabs = Vec::new();
        let mut ref_normals = Vec::new();
        let mut ref_area = Vec::new();
        for f in 0..shape.num_facets() {
            let m = shape.facet_map(f);
            let pts: Vec<_> = fq.points.iter().map(|p| m.apply(*p)).collect();
            tabs.push(Tabulation::new(geometry, element, &pts, &fq.weights));
            ref_normals.push(m.normal);
            ref_area.push(if shape.dim() == 2 {
                (m.a[0] * m.a[0] + m.a[1] * m.a[1]).sqrt()
            } else {
                let c = crate::element::cross(m.a, m.b);
                (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
            });
        }
        let nq = fq.len();
        FacetValues {
            dim: shape.dim(),
            cell: 0,
            facet: 0,
            x: vec![[0.0; 3]; nq],
            normals: vec![[0.0; 3]; nq],
            jxw: vec![0.0; nq],
            grads: vec![[0.0; 3]; nq * element.len()],
            tabs,
            ref_normals,
            ref_area,
        }
    }

    pub fn nq(&self) -> usize {
        self.jxw.len()
    }

    pub fn tab(&self) -> &Tabulation {
        &self.tabs[self.facet]
    }

    #[inline]
    pub fn phi(&self, q: usize, i: usize) -> f64 {
        let t = &self.tabs[self.facet];
        t.vals[q * t.nv + i]
    }

    /// Evaluate on local facet `facet` of cell `c`.
    pub fn reinit(&mut self, mesh: &Mesh, c: usize, facet: usize) -> Result<(), Error> {
        self.cell = c;
        self.facet = facet;
        let tab = &self.tabs[facet];
        let cn = mesh.cell_nodes(c);
        let (ng, nv, dim) = (tab.ng, tab.nv, self.dim);
        let nref = self.ref_normals[facet];
        for q in 0..tab.len() {
            let g = q * ng..(q + 1) * ng;
            let (x, f) = isoparametric(
                &tab.geo_vals[g.clone()],
                &tab.geo_grads[g],
                cn,
                &mesh.nodes,
                dim,
            );
            let (inv, det) = inverse(dim, &f);
            if !(det > 0.0) {
                return Err(Error::new(format!(
                    "cell {c} has a non-positive Jacobian det F = {det:.3e} on facet {facet}"
                )));
            }
            // m = det F F^{-T} N
            let m = push_forward(&inv, dim, nref).map(|v| det * v);
            let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            self.x[q] = x;
            self.normals[q] = [m[0] / len, m[1] / len, m[2] / len];
            self.jxw[q] = len * self.ref_area[facet] * tab.weights[q];
            for i in 0..nv {
                self.grads[q * nv + i] = push_forward(&inv, dim, tab.grads[q * nv + i]);
            }
        }
        Ok(())
    }
}

/// Default volume quadrature degree: exact for the Stokes matrix on affine cells
/// (P2+ triangle: mass of the cubic bubble, 6; P2+ tetrahedron: stiffness of the quartic
/// bubble, 6; Q2: mass, 4 per direction, one more for the quadratic geometry).
pub fn default_degree(shape: CellShape) -> usize {
    match shape {
        CellShape::Line => 5,
        CellShape::Tri => 6,
        CellShape::Quad => 5,
        CellShape::Tet => 6,
        CellShape::Hex => 5,
    }
}
