//! Reference cells and the Crouzeix–Raviart elements of the paper (section 3.2, Figure 7).
//!
//! Velocity (or displacement) spaces, all nodal (Lagrange) so that a nodal value is the
//! field at that node and Dirichlet data are imposed by interpolation:
//!
//! | element | velocity nodes | space |
//! |---|---|---|
//! | P2+ triangle | 6 quadratic nodes + centroid = 7 | P2 ⊕ cubic bubble λ0λ1λ2 |
//! | Q2 quadrilateral | 9 | Q2 |
//! | P2+ tetrahedron | 10 quadratic nodes + 4 face centroids + centroid = 15 | P2 ⊕ face bubbles λaλbλc ⊕ cell bubble λ0λ1λ2λ3 |
//! | Q2 hexahedron | 27 | Q2 |
//!
//! The pressure is discontinuous linear, `ψ = (1, (x-xc)/h, (y-yc)/h[, (z-zc)/h])` in
//! *physical* coordinates about the element centroid `xc` (scaled by the element size
//! `h` for conditioning), see [`crate::fe::CellValues`]: a mapped P1 pressure would lose
//! its order on curved or distorted cells.
//!
//! The geometry is isoparametric-quadratic: P2 (6/10 nodes) on simplices, Q2 (9/27 nodes) on
//! tensor cells. Node order is VTK's (`VTK_QUADRATIC_TRIANGLE`, `VTK_BIQUADRATIC_QUAD`,
//! `VTK_QUADRATIC_TETRA`, `VTK_TRIQUADRATIC_HEXAHEDRON`); the bubble and face nodes follow.
//!
//! The nodal basis is built by inverting the Vandermonde matrix of a spanning set of the
//! space at the nodes, so the same code serves all four elements.

use nalgebra::DMatrix;

/// Reference cell shape. Reference cells: `[-1,1]^d` for lines, quadrilaterals and
/// hexahedra; the unit simplex for triangles and tetrahedra.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CellShape {
    Line,
    Tri,
    Quad,
    Tet,
    Hex,
}

impl CellShape {
    pub fn dim(self) -> usize {
        match self {
            CellShape::Line => 1,
            CellShape::Tri | CellShape::Quad => 2,
            CellShape::Tet | CellShape::Hex => 3,
        }
    }

    pub fn is_simplex(self) -> bool {
        matches!(self, CellShape::Tri | CellShape::Tet)
    }

    pub fn num_vertices(self) -> usize {
        match self {
            CellShape::Line => 2,
            CellShape::Tri => 3,
            CellShape::Quad => 4,
            CellShape::Tet => 4,
            CellShape::Hex => 8,
        }
    }

    /// Number of nodes of the quadratic geometry (line3, tri6, quad9, tet10, hex27).
    pub fn num_nodes(self) -> usize {
        match self {
            CellShape::Line => 3,
            CellShape::Tri => 6,
            CellShape::Quad => 9,
            CellShape::Tet => 10,
            CellShape::Hex => 27,
        }
    }

    /// Lower-case name used on the command line and in messages.
    pub fn name(self) -> &'static str {
        match self {
            CellShape::Line => "line",
            CellShape::Tri => "tri",
            CellShape::Quad => "quad",
            CellShape::Tet => "tet",
            CellShape::Hex => "hex",
        }
    }

    /// Shape of the facets (boundary edges in 2D, faces in 3D).
    pub fn facet_shape(self) -> CellShape {
        match self {
            CellShape::Tri | CellShape::Quad => CellShape::Line,
            CellShape::Tet => CellShape::Tri,
            CellShape::Hex => CellShape::Quad,
            CellShape::Line => panic!("a line has no facets of its own shape"),
        }
    }

    /// VTK cell type of the quadratic cell.
    pub fn vtk_type(self) -> u8 {
        match self {
            CellShape::Line => 21,
            CellShape::Tri => 22,
            CellShape::Quad => 28,
            CellShape::Tet => 24,
            CellShape::Hex => 29,
        }
    }

    /// Gmsh element type of the quadratic cell.
    pub fn gmsh_type(self) -> u32 {
        match self {
            CellShape::Line => 8,
            CellShape::Tri => 9,
            CellShape::Quad => 10,
            CellShape::Tet => 11,
            CellShape::Hex => 12,
        }
    }

    /// Vertex coordinates of the reference cell.
    pub fn reference_vertices(self) -> Vec<[f64; 3]> {
        match self {
            CellShape::Line => vec![[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            CellShape::Tri => vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            CellShape::Quad => vec![
                [-1.0, -1.0, 0.0],
                [1.0, -1.0, 0.0],
                [1.0, 1.0, 0.0],
                [-1.0, 1.0, 0.0],
            ],
            CellShape::Tet => vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            CellShape::Hex => {
                let mut v = Vec::new();
                for z in [-1.0, 1.0] {
                    for (x, y) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                        v.push([x, y, z]);
                    }
                }
                v
            }
        }
    }

    /// Edges as vertex pairs, in the order of the edge nodes.
    pub fn edges(self) -> &'static [[usize; 2]] {
        match self {
            CellShape::Line => &[[0, 1]],
            CellShape::Tri => &[[0, 1], [1, 2], [2, 0]],
            CellShape::Quad => &[[0, 1], [1, 2], [2, 3], [3, 0]],
            CellShape::Tet => &[[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]],
            CellShape::Hex => &[
                [0, 1],
                [1, 2],
                [2, 3],
                [3, 0],
                [4, 5],
                [5, 6],
                [6, 7],
                [7, 4],
                [0, 4],
                [1, 5],
                [2, 6],
                [3, 7],
            ],
        }
    }

    /// Facet vertex lists, ordered so that the facet's right-hand normal points outward.
    pub fn facet_vertices(self) -> &'static [&'static [usize]] {
        match self {
            CellShape::Line => &[&[0], &[1]],
            CellShape::Tri => &[&[0, 1], &[1, 2], &[2, 0]],
            CellShape::Quad => &[&[0, 1], &[1, 2], &[2, 3], &[3, 0]],
            CellShape::Tet => &[&[1, 2, 3], &[0, 3, 2], &[0, 1, 3], &[0, 2, 1]],
            // -x, +x, -y, +y, -z, +z: the order of the face nodes 20..25
            CellShape::Hex => &[
                &[0, 4, 7, 3],
                &[1, 2, 6, 5],
                &[0, 1, 5, 4],
                &[3, 7, 6, 2],
                &[0, 3, 2, 1],
                &[4, 5, 6, 7],
            ],
        }
    }

    pub fn num_facets(self) -> usize {
        self.facet_vertices().len()
    }

    /// Reference coordinates of the quadratic geometry nodes, VTK order.
    pub fn reference_nodes(self) -> Vec<[f64; 3]> {
        let v = self.reference_vertices();
        let mut nodes = v.clone();
        if self == CellShape::Line {
            nodes.push([0.0; 3]);
            return nodes;
        }
        for e in self.edges() {
            nodes.push(mean(&[v[e[0]], v[e[1]]]));
        }
        match self {
            CellShape::Quad => nodes.push([0.0; 3]),
            CellShape::Hex => {
                for f in self.facet_vertices() {
                    let pts: Vec<_> = f.iter().map(|&i| v[i]).collect();
                    nodes.push(mean(&pts));
                }
                nodes.push([0.0; 3]);
            }
            _ => {}
        }
        nodes
    }

    /// Local geometry-node indices of each facet, in the facet's own (VTK) node order:
    /// vertices, edge midpoints, and the face centre for quadrilateral faces.
    pub fn facet_nodes(self) -> Vec<Vec<usize>> {
        let edge_node = |a: usize, b: usize| -> usize {
            let nv = self.num_vertices();
            self.edges()
                .iter()
                .position(|e| (e[0] == a && e[1] == b) || (e[0] == b && e[1] == a))
                .map(|k| nv + k)
                .expect("facet edge is a cell edge")
        };
        self.facet_vertices()
            .iter()
            .enumerate()
            .map(|(f, fv)| {
                let mut nodes: Vec<usize> = fv.to_vec();
                match fv.len() {
                    1 => {}
                    2 => nodes.push(edge_node(fv[0], fv[1])),
                    n => {
                        for k in 0..n {
                            nodes.push(edge_node(fv[k], fv[(k + 1) % n]));
                        }
                        if self == CellShape::Hex {
                            nodes.push(20 + f);
                        }
                    }
                }
                nodes
            })
            .collect()
    }

    /// Reference-coordinate map of facet `f`: returns the origin and the tangent vectors
    /// `x(s,t) = o + s a + t b` for the facet reference cell (line/quad: `[-1,1]^k`,
    /// triangle: unit triangle), plus the unit outward reference normal.
    pub fn facet_map(self, f: usize) -> FacetMap {
        let v = self.reference_vertices();
        let fv = self.facet_vertices()[f];
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let (origin, a, b) = match self.facet_shape() {
            CellShape::Line => {
                let o = mean(&[v[fv[0]], v[fv[1]]]);
                let a = scale(sub(v[fv[1]], v[fv[0]]), 0.5);
                (o, a, [0.0; 3])
            }
            CellShape::Tri => (v[fv[0]], sub(v[fv[1]], v[fv[0]]), sub(v[fv[2]], v[fv[0]])),
            CellShape::Quad => {
                let o = mean(&[v[fv[0]], v[fv[2]]]);
                (
                    o,
                    scale(sub(v[fv[1]], v[fv[0]]), 0.5),
                    scale(sub(v[fv[3]], v[fv[0]]), 0.5),
                )
            }
            _ => unreachable!(),
        };
        let mut n = if self.dim() == 2 {
            [a[1], -a[0], 0.0]
        } else {
            cross(a, b)
        };
        let centre = mean(&v);
        let d = sub(origin, centre);
        let s = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
        if s < 0.0 {
            n = scale(n, -1.0);
        }
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        FacetMap {
            origin,
            a,
            b,
            normal: scale(n, 1.0 / len),
        }
    }

    /// Parse a command-line or scene name.
    pub fn parse(s: &str) -> Option<CellShape> {
        match s {
            "line" => Some(CellShape::Line),
            "tri" | "triangle" => Some(CellShape::Tri),
            "quad" | "quadrilateral" => Some(CellShape::Quad),
            "tet" | "tetrahedron" => Some(CellShape::Tet),
            "hex" | "hexahedron" => Some(CellShape::Hex),
            _ => None,
        }
    }
}

/// Affine map from a facet's reference cell into the cell's reference coordinates.
#[derive(Clone, Copy, Debug)]
pub struct FacetMap {
    pub origin: [f64; 3],
    pub a: [f64; 3],
    pub b: [f64; 3],
    /// Unit outward normal of the facet in reference coordinates.
    pub normal: [f64; 3],
}

impl FacetMap {
    pub fn apply(&self, st: [f64; 3]) -> [f64; 3] {
        let mut x = self.origin;
        for (k, xk) in x.iter_mut().enumerate() {
            *xk += st[0] * self.a[k] + st[1] * self.b[k];
        }
        x
    }
}

pub(crate) fn mean(p: &[[f64; 3]]) -> [f64; 3] {
    let mut m = [0.0; 3];
    for q in p {
        for k in 0..3 {
            m[k] += q[k] / p.len() as f64;
        }
    }
    m
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A spanning function of a polynomial space.
#[derive(Clone, Debug)]
enum Span {
    /// x^a y^b z^c
    Monomial([i32; 3]),
    /// product of barycentric coordinates λ_i of the reference simplex,
    /// λ_0 = 1 - x - y (- z), λ_k = x_{k-1}
    Bary(Vec<usize>),
}

impl Span {
    fn eval(&self, dim: usize, x: [f64; 3]) -> (f64, [f64; 3]) {
        match self {
            Span::Monomial(e) => {
                let p = |k: usize, n: i32| if n == 0 { 1.0 } else { x[k].powi(n) };
                let dp = |k: usize, n: i32| {
                    if n == 0 {
                        0.0
                    } else {
                        n as f64 * x[k].powi(n - 1)
                    }
                };
                let v = [p(0, e[0]), p(1, e[1]), p(2, e[2])];
                let d = [dp(0, e[0]), dp(1, e[1]), dp(2, e[2])];
                (
                    v[0] * v[1] * v[2],
                    [d[0] * v[1] * v[2], v[0] * d[1] * v[2], v[0] * v[1] * d[2]],
                )
            }
            Span::Bary(idx) => {
                let lam = |i: usize| {
                    if i == 0 {
                        1.0 - x[..dim].iter().sum::<f64>()
                    } else {
                        x[i - 1]
                    }
                };
                let dlam = |i: usize, k: usize| {
                    if i == 0 {
                        if k < dim {
                            -1.0
                        } else {
                            0.0
                        }
                    } else if k == i - 1 {
                        1.0
                    } else {
                        0.0
                    }
                };
                let l: Vec<f64> = idx.iter().map(|&i| lam(i)).collect();
                let v: f64 = l.iter().product();
                let mut g = [0.0; 3];
                for (m, &i) in idx.iter().enumerate() {
                    let others: f64 = l
                        .iter()
                        .enumerate()
                        .filter(|(j, _)| *j != m)
                        .map(|(_, v)| v)
                        .product();
                    for (k, gk) in g.iter_mut().enumerate() {
                        *gk += dlam(i, k) * others;
                    }
                }
                (v, g)
            }
        }
    }
}

/// Which finite-element space a [`RefElement`] spans.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Space {
    /// Quadratic geometry: P2 on simplices, Q2 on tensor cells.
    Geometry,
    /// Velocity/displacement of the Crouzeix–Raviart pair: P2+ on simplices, Q2 on tensor
    /// cells.
    Velocity,
}

/// A nodal reference element: node coordinates and basis functions with gradients.
#[derive(Clone, Debug)]
pub struct RefElement {
    pub shape: CellShape,
    pub space: Space,
    /// Reference coordinates of the nodes.
    pub nodes: Vec<[f64; 3]>,
    span: Vec<Span>,
    /// `coeff[j * n + i]`: coefficient of spanning function j in basis function i.
    coeff: Vec<f64>,
}

impl RefElement {
    /// The geometry (isoparametric quadratic) element of a shape.
    pub fn geometry(shape: CellShape) -> RefElement {
        Self::build(shape, Space::Geometry)
    }

    /// The velocity element of the Crouzeix–Raviart pair on a shape.
    pub fn velocity(shape: CellShape) -> RefElement {
        Self::build(shape, Space::Velocity)
    }

    fn build(shape: CellShape, space: Space) -> RefElement {
        let dim = shape.dim();
        let mut span = Vec::new();
        if shape.is_simplex() {
            // P2: total degree <= 2
            for a in 0..=2 {
                for b in 0..=2 {
                    for c in 0..=2 {
                        let used = [a, b, c];
                        if used[dim..].iter().any(|&e| e > 0) || a + b + c > 2 {
                            continue;
                        }
                        span.push(Span::Monomial([a, b, c]));
                    }
                }
            }
        } else {
            for c in 0..=2 {
                for b in 0..=2 {
                    for a in 0..=2 {
                        let used = [a, b, c];
                        if used[dim..].iter().any(|&e| e > 0) {
                            continue;
                        }
                        span.push(Span::Monomial([a, b, c]));
                    }
                }
            }
        }
        let mut nodes = shape.reference_nodes();
        if space == Space::Velocity && shape.is_simplex() {
            let v = shape.reference_vertices();
            if shape == CellShape::Tet {
                for f in shape.facet_vertices() {
                    let pts: Vec<_> = f.iter().map(|&i| v[i]).collect();
                    nodes.push(mean(&pts));
                    // barycentric index of vertex i is i (λ_0 = 1 - x - y - z, λ_i = x_i)
                    span.push(Span::Bary(f.to_vec()));
                }
            }
            nodes.push(mean(&v));
            span.push(Span::Bary((0..=dim).collect()));
        }
        let n = nodes.len();
        assert_eq!(n, span.len(), "space dimension matches the node count");
        let mut vander = DMatrix::<f64>::zeros(n, n);
        for (i, x) in nodes.iter().enumerate() {
            for (j, s) in span.iter().enumerate() {
                vander[(i, j)] = s.eval(dim, *x).0;
            }
        }
        let inv = vander
            .try_inverse()
            .expect("nodes are unisolvent for the space");
        // phi_i = sum_j C[j][i] span_j with C = V^-1 (V C = I)
        let mut coeff = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                coeff[j * n + i] = inv[(j, i)];
            }
        }
        RefElement {
            shape,
            space,
            nodes,
            span,
            coeff,
        }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Values and reference gradients of all basis functions at reference point `x`.
    pub fn eval(&self, x: [f64; 3], vals: &mut [f64], grads: &mut [[f64; 3]]) {
        let n = self.len();
        let dim = self.shape.dim();
        vals[..n].fill(0.0);
        grads[..n].fill([0.0; 3]);
        for (j, s) in self.span.iter().enumerate() {
            let (v, g) = s.eval(dim, x);
            let row = &self.coeff[j * n..(j + 1) * n];
            for i in 0..n {
                let c = row[i];
                if c != 0.0 {
                    vals[i] += c * v;
                    for k in 0..3 {
                        grads[i][k] += c * g[k];
                    }
                }
            }
        }
    }

    /// Local velocity-node indices lying on facet `f` (geometry facet nodes, plus the face
    /// bubble node on tetrahedra).
    pub fn facet_nodes(&self, f: usize) -> Vec<usize> {
        let mut nodes = self.shape.facet_nodes()[f].clone();
        if self.space == Space::Velocity && self.shape == CellShape::Tet {
            nodes.push(10 + f);
        }
        nodes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrature::Quadrature;

    const SHAPES: [CellShape; 4] = [
        CellShape::Tri,
        CellShape::Quad,
        CellShape::Tet,
        CellShape::Hex,
    ];

    #[test]
    fn node_counts_match_figure_7() {
        let counts: Vec<_> = SHAPES
            .iter()
            .map(|&s| (RefElement::velocity(s).len(), RefElement::geometry(s).len()))
            .collect();
        assert_eq!(counts, vec![(7, 6), (9, 9), (15, 10), (27, 27)]);
    }

    #[test]
    fn basis_is_nodal_and_a_partition_of_unity() {
        for shape in SHAPES {
            for el in [RefElement::velocity(shape), RefElement::geometry(shape)] {
                let n = el.len();
                let mut v = vec![0.0; n];
                let mut g = vec![[0.0; 3]; n];
                for (k, x) in el.nodes.iter().enumerate() {
                    el.eval(*x, &mut v, &mut g);
                    for i in 0..n {
                        let e = if i == k { 1.0 } else { 0.0 };
                        assert!(
                            (v[i] - e).abs() < 1e-12,
                            "{shape:?} phi_{i}(x_{k}) = {}",
                            v[i]
                        );
                    }
                }
                // sum phi = 1, sum grad phi = 0, sum phi x_i = x (linear reproduction)
                for x in [[0.2, 0.1, 0.3], [0.1, 0.6, 0.05]] {
                    el.eval(x, &mut v, &mut g);
                    assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                    for k in 0..shape.dim() {
                        assert!(g.iter().map(|gi| gi[k]).sum::<f64>().abs() < 1e-11);
                        let xr: f64 = (0..n).map(|i| v[i] * el.nodes[i][k]).sum();
                        assert!((xr - x[k]).abs() < 1e-12);
                    }
                }
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        for shape in SHAPES {
            let el = RefElement::velocity(shape);
            let n = el.len();
            let x = [0.21, 0.17, 0.13];
            let (mut v, mut g) = (vec![0.0; n], vec![[0.0; 3]; n]);
            let (mut vp, mut vm, mut gd) = (vec![0.0; n], vec![0.0; n], vec![[0.0; 3]; n]);
            el.eval(x, &mut v, &mut g);
            let h = 1e-6;
            for k in 0..shape.dim() {
                let mut xp = x;
                xp[k] += h;
                let mut xm = x;
                xm[k] -= h;
                el.eval(xp, &mut vp, &mut gd);
                el.eval(xm, &mut vm, &mut gd);
                for i in 0..n {
                    let fd = (vp[i] - vm[i]) / (2.0 * h);
                    assert!((fd - g[i][k]).abs() < 1e-7, "{shape:?} d phi_{i}/dx_{k}");
                }
            }
        }
    }

    #[test]
    fn bubble_and_face_functions_vanish_on_the_other_facets() {
        // the tetrahedron's face node f lies on facet f only; its function vanishes on
        // every other facet, so face bubbles couple exactly the two cells sharing a face
        let el = RefElement::velocity(CellShape::Tet);
        let q = Quadrature::for_shape(CellShape::Tri, 4);
        let (mut v, mut g) = (vec![0.0; 15], vec![[0.0; 3]; 15]);
        for f in 0..4 {
            let map = CellShape::Tet.facet_map(f);
            let on: Vec<usize> = el.facet_nodes(f);
            for p in &q.points {
                el.eval(map.apply(*p), &mut v, &mut g);
                for i in 0..15 {
                    if !on.contains(&i) {
                        assert!(v[i].abs() < 1e-12, "phi_{i} on facet {f}");
                    }
                }
            }
        }
    }

    #[test]
    fn reference_normals_point_outward() {
        for shape in SHAPES {
            let c = mean(&shape.reference_vertices());
            for f in 0..shape.num_facets() {
                let m = shape.facet_map(f);
                let d: f64 = (0..3).map(|k| (m.origin[k] - c[k]) * m.normal[k]).sum();
                assert!(d > 0.0);
                // the right-hand orientation of the facet's vertex list agrees
                let v = shape.reference_vertices();
                let fv = shape.facet_vertices()[f];
                let t = |i: usize| [0, 1, 2].map(|k| v[fv[i]][k] - v[fv[0]][k]);
                let n = if shape.dim() == 2 {
                    let a = t(1);
                    [a[1], -a[0], 0.0]
                } else {
                    cross(t(1), t(fv.len() - 1))
                };
                let s: f64 = (0..3).map(|k| n[k] * m.normal[k]).sum();
                assert!(s > 0.0, "{shape:?} facet {f} vertex order is inward");
            }
        }
    }
}
