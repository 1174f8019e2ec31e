//! Quadrature rules on the reference cells, each with a stated exact degree.
//!
//! * line and tensor cells (`[-1,1]^d`): Gauss–Legendre, `n = ceil((q+1)/2)` points per
//!   direction integrate every polynomial of degree `q` in each variable exactly;
//! * simplices (unit triangle `x,y >= 0, x+y <= 1`, unit tetrahedron): Stroud conical
//!   products of Gauss–Jacobi rules through the collapsed (Duffy) map, exact for every
//!   polynomial of total degree `q` with `n = ceil((q+1)/2)` points per direction.
//!
//! The rules are computed (Golub–Welsch: eigenvalues of the Jacobi matrix of the
//! orthogonal polynomials), so every degree is available. What the elements need:
//! the P2+ triangle has a cubic bubble, so its mass matrix is degree 6 and the convective
//! trilinear form degree 8 on affine cells; the P2+ tetrahedron has a quartic cell bubble
//! (mass degree 8, convection 11); Q2 cells need degree 4 (mass) to 6 (convection) per
//! direction. Curved isoparametric cells add the degree of the geometry map.

use crate::element::CellShape;
use nalgebra::{DMatrix, SymmetricEigen};

/// Points (reference coordinates, unused components zero) and weights.
#[derive(Clone, Debug)]
pub struct Quadrature {
    pub points: Vec<[f64; 3]>,
    pub weights: Vec<f64>,
    /// Every polynomial of this degree is integrated exactly (total degree on simplices,
    /// degree per variable on tensor cells).
    pub degree: usize,
}

impl Quadrature {
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Rule on the reference cell of `shape`, exact to `degree`.
    pub fn for_shape(shape: CellShape, degree: usize) -> Quadrature {
        match shape {
            CellShape::Line => line(degree),
            CellShape::Tri => triangle(degree),
            CellShape::Quad => tensor(2, degree),
            CellShape::Tet => tetrahedron(degree),
            CellShape::Hex => tensor(3, degree),
        }
    }
}

/// Gauss–Jacobi rule with `n` points for the weight `(1-x)^alpha` on `[-1,1]`.
/// Returns (points, weights), points ascending.
pub fn gauss_jacobi(n: usize, alpha: f64) -> (Vec<f64>, Vec<f64>) {
    assert!(n >= 1);
    let beta = 0.0;
    let mut jac = DMatrix::<f64>::zeros(n, n);
    for k in 0..n {
        let kf = k as f64;
        let s = 2.0 * kf + alpha + beta;
        jac[(k, k)] = if s.abs() < 1e-300 || (s + 2.0).abs() < 1e-300 || alpha == beta {
            0.0
        } else {
            (beta * beta - alpha * alpha) / (s * (s + 2.0))
        };
        if k >= 1 {
            let num = 4.0 * kf * (kf + alpha) * (kf + beta) * (kf + alpha + beta);
            let den = s * s * (s + 1.0) * (s - 1.0);
            let b = (num / den).sqrt();
            jac[(k, k - 1)] = b;
            jac[(k - 1, k)] = b;
        }
    }
    // mu0 = int_{-1}^{1} (1-x)^alpha dx = 2^(alpha+1)/(alpha+1)
    let mu0 = 2f64.powf(alpha + 1.0) / (alpha + 1.0);
    let eig = SymmetricEigen::new(jac);
    let mut pw: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let v0 = eig.eigenvectors[(0, i)];
            (eig.eigenvalues[i], mu0 * v0 * v0)
        })
        .collect();
    pw.sort_by(|a, b| a.0.total_cmp(&b.0));
    pw.into_iter().unzip()
}

/// `n` Gauss points are exact to degree `2n - 1`.
fn points_for_degree(degree: usize) -> usize {
    degree / 2 + 1
}

/// Gauss–Legendre on `[-1,1]`, exact to `degree`.
pub fn line(degree: usize) -> Quadrature {
    let (x, w) = gauss_jacobi(points_for_degree(degree), 0.0);
    Quadrature {
        points: x.iter().map(|&x| [x, 0.0, 0.0]).collect(),
        weights: w,
        degree,
    }
}

/// Tensor Gauss–Legendre on `[-1,1]^dim`, exact to `degree` in each variable.
pub fn tensor(dim: usize, degree: usize) -> Quadrature {
    let (x, w) = gauss_jacobi(points_for_degree(degree), 0.0);
    let n = x.len();
    let mut points = Vec::new();
    let mut weights = Vec::new();
    let nz = if dim == 3 { n } else { 1 };
    for k in 0..nz {
        for j in 0..n {
            for i in 0..n {
                let (z, wz) = if dim == 3 { (x[k], w[k]) } else { (0.0, 1.0) };
                points.push([x[i], x[j], z]);
                weights.push(w[i] * w[j] * wz);
            }
        }
    }
    Quadrature {
        points,
        weights,
        degree,
    }
}

/// Conical product rule on the unit triangle, exact to total `degree`.
pub fn triangle(degree: usize) -> Quadrature {
    let n = points_for_degree(degree);
    let (a, wa) = gauss_jacobi(n, 0.0);
    let (b, wb) = gauss_jacobi(n, 1.0);
    let mut points = Vec::new();
    let mut weights = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let x = 0.25 * (1.0 + a[i]) * (1.0 - b[j]);
            let y = 0.5 * (1.0 + b[j]);
            points.push([x, y, 0.0]);
            weights.push(wa[i] * wb[j] / 8.0);
        }
    }
    Quadrature {
        points,
        weights,
        degree,
    }
}

/// Conical product rule on the unit tetrahedron, exact to total `degree`.
pub fn tetrahedron(degree: usize) -> Quadrature {
    let n = points_for_degree(degree);
    let (a, wa) = gauss_jacobi(n, 0.0);
    let (b, wb) = gauss_jacobi(n, 1.0);
    let (c, wc) = gauss_jacobi(n, 2.0);
    let mut points = Vec::new();
    let mut weights = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let x = 0.125 * (1.0 + a[i]) * (1.0 - b[j]) * (1.0 - c[k]);
                let y = 0.25 * (1.0 + b[j]) * (1.0 - c[k]);
                let z = 0.5 * (1.0 + c[k]);
                points.push([x, y, z]);
                weights.push(wa[i] * wb[j] * wc[k] / 64.0);
            }
        }
    }
    Quadrature {
        points,
        weights,
        degree,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn factorial(n: usize) -> f64 {
        (1..=n).map(|k| k as f64).product()
    }

    /// Exact integral of x^a y^b z^c over the reference cell.
    fn exact(shape: CellShape, e: [usize; 3]) -> f64 {
        let line = |a: usize| {
            if a % 2 == 1 {
                0.0
            } else {
                2.0 / (a as f64 + 1.0)
            }
        };
        match shape {
            CellShape::Line => line(e[0]),
            CellShape::Quad => line(e[0]) * line(e[1]),
            CellShape::Hex => line(e[0]) * line(e[1]) * line(e[2]),
            CellShape::Tri => factorial(e[0]) * factorial(e[1]) / factorial(e[0] + e[1] + 2),
            CellShape::Tet => {
                factorial(e[0]) * factorial(e[1]) * factorial(e[2])
                    / factorial(e[0] + e[1] + e[2] + 3)
            }
        }
    }

    fn check(shape: CellShape, degree: usize) {
        let q = Quadrature::for_shape(shape, degree);
        let dim = shape.dim();
        let tensor = matches!(shape, CellShape::Line | CellShape::Quad | CellShape::Hex);
        let max = degree;
        for a in 0..=max {
            for b in 0..=if dim >= 2 { max } else { 0 } {
                for c in 0..=if dim == 3 { max } else { 0 } {
                    if !tensor && a + b + c > degree {
                        continue;
                    }
                    let num: f64 = q
                        .points
                        .iter()
                        .zip(&q.weights)
                        .map(|(p, w)| {
                            w * p[0].powi(a as i32) * p[1].powi(b as i32) * p[2].powi(c as i32)
                        })
                        .sum();
                    let ex = exact(shape, [a, b, c]);
                    assert!(
                        (num - ex).abs() <= 1e-14 + 1e-13 * ex.abs(),
                        "{shape:?} degree {degree}: x^{a} y^{b} z^{c}: {num} vs {ex}"
                    );
                }
            }
        }
    }

    #[test]
    fn every_monomial_up_to_the_claimed_degree_is_exact() {
        for shape in [
            CellShape::Line,
            CellShape::Tri,
            CellShape::Quad,
            CellShape::Tet,
            CellShape::Hex,
        ] {
            for degree in 0..=12 {
                check(shape, degree);
            }
        }
    }

    #[test]
    fn point_counts_are_minimal_for_gauss() {
        assert_eq!(line(1).len(), 1);
        assert_eq!(line(2).len(), 2);
        assert_eq!(line(3).len(), 2);
        assert_eq!(line(5).len(), 3);
        assert_eq!(tetrahedron(8).len(), 125);
        assert_eq!(triangle(6).len(), 16);
    }

    #[test]
    fn points_lie_inside_the_reference_cells() {
        for p in tetrahedron(9).points {
            assert!(p.iter().all(|&c| c > 0.0) && p[0] + p[1] + p[2] < 1.0);
        }
        for p in triangle(9).points {
            assert!(p[0] > 0.0 && p[1] > 0.0 && p[0] + p[1] < 1.0);
        }
    }
}
