//! The fictitious-domain interface Γ_fd in the fluid (paper section 2.4, eq. 46, 48, 51,
//! 53 and 65): an immersed interface, given as a polyline of segments (2D) that need not
//! follow the fluid mesh, on which the fluid's velocity is constrained to the
//! interface's velocity `v_s` by a Lagrange multiplier.
//!
//! The multiplier is the traction `s_fd` the interface exerts on the fluid, piecewise
//! constant per segment (eq. 65, the paper's choice against over-constraining the
//! velocity): `λ_j ∈ R^dim` on segment `Γ_j`. With the coupling operator
//!
//! `(C_f)_{(j,a),(i,b)} = δ_ab ∫_{Γ_j} φ_i dΓ`,
//!
//! the fluid's momentum equation gets the interface force, `R_f(v, p) − C_fᵀ λ = 0` (eq. 46
//! with the term `∫ w·s_fd dΓ`; [`crate::solver::FluidSolver::set_load`]), and the
//! constraint tested with the piecewise constants reads `C_f v − g = 0`,
//! `g_j = ∫_{Γ_j} v_s dΓ` (eq. 48). Per Newton iteration, with `K` the fluid's Jacobian:
//!
//! `K δv − C_fᵀ δλ = −(R_f − C_fᵀ λ)`,  `C_f δv = −(C_f v − g)`,
//!
//! and eliminating `δv` gives the interface system `(C_f K⁻¹ C_fᵀ) δλ = −(C_f v* − g)` at
//! the state `v*` after the plain Newton update (the "multiplier solve"; a flexible
//! interface adds its own `C_s K_s⁻¹ C_sᵀ`). The quadrature on each segment is
//! Gauss–Legendre, its points located in the fluid mesh by [`fem::locate`] (the inverse
//! isoparametric map on curved cells); the fluid's basis there is its reference basis at
//! the located point. A segment that crosses cells is integrated by its own Gauss points
//! (exact for a segment within one cell or on a cell facet) or, per cell
//! (`coupling.quadrature = "cell"`), cut where it crosses the cells' edges and
//! integrated piece by piece ([`Locator::pieces`]): exact for any straight segment in
//! straight (affine) cells with enough Gauss points (the fluid's basis along a line is
//! of degree 3 on P2+ triangles, 4 on Q2 parallelograms: 2 and 3 points), where the
//! fluid's velocity along the segment has a kink at each edge that a segment's own rule
//! smears (a closed valve whose segments span two cells' edges leaks through it).

use crate::solver::FluidSolver;
use fem::locate::{Crossing, Locator, END_OUTSIDE};
use fem::{DofMap, Error, Mesh};

/// One quadrature point of the interface: its segment, weight (the segment's length
/// element), position, and the fluid's velocity nodes and basis values there.
#[derive(Clone, Debug)]
struct Point {
    segment: usize,
    weight: f64,
    x: [f64; 3],
    vnodes: Vec<usize>,
    phi: Vec<f64>,
}

/// An immersed polyline located in the fluid mesh.
#[derive(Clone, Debug)]
pub struct ImmersedInterface {
    pub dim: usize,
    pub segments: usize,
    points: Vec<Point>,
}

impl ImmersedInterface {
    /// The polyline through `vertices` (segment `j` from vertex `j` to `j + 1`), with
    /// `gauss` Gauss points per segment (`per_cell`: per piece of a segment in one fluid
    /// cell, [`Locator::pieces`]), located in `mesh` (its `dm`). Fails naming the first
    /// point outside the fluid mesh, or a segment of zero length.
    pub fn polyline(
        mesh: &Mesh,
        dm: &DofMap,
        locator: &Locator,
        vertices: &[[f64; 3]],
        gauss: usize,
        per_cell: bool,
    ) -> Result<ImmersedInterface, Error> {
        let dim = mesh.dim();
        if dim != 2 {
            return Err(Error::new(
                "immersed interface: a polyline is an interface of a 2D fluid (dim = 2)",
            ));
        }
        if vertices.len() < 2 || gauss == 0 {
            return Err(Error::new(format!(
                "immersed interface: {} vertices and {gauss} Gauss points per segment (at least 2 and 1)",
                vertices.len()
            )));
        }
        let q = fem::quadrature::line(2 * gauss - 1);
        let element = &dm.element;
        let mut vals = vec![0.0; element.len()];
        let mut grads = vec![[0.0; 3]; element.len()];
        let mut points = Vec::new();
        for (j, w) in vertices.windows(2).enumerate() {
            let (a, b) = (w[0], w[1]);
            let length = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            if !(length > 0.0) {
                return Err(Error::new(format!(
                    "immersed interface: segment {j} from {a:?} to {b:?} has no length"
                )));
            }
            let pieces = if per_cell {
                let pieces = locator.pieces(mesh, a, b).map_err(|e| match e {
                    Crossing::Outside { s } => Error::new(format!(
                        "immersed interface: segment {j}: the point at {s:.6} of the way from {a:?} to {b:?} is outside the fluid mesh (an end may stick out by {END_OUTSIDE} of its segment's length)"
                    )),
                    Crossing::Lost { s } => Error::new(format!(
                        "immersed interface: segment {j} from {a:?} to {b:?}: cutting it at the fluid cells' edges lost its way at {s:.6} of the way (a strongly curved cell?); coupling.quadrature = \"segment\" integrates it without the cut"
                    )),
                })?;
                pieces
                    .into_iter()
                    .map(|(s0, s1, c)| (s0, s1, Some(c)))
                    .collect()
            } else {
                vec![(0.0, 1.0, None)]
            };
            for (s0, s1, cell) in pieces {
                for (p, wq) in q.points.iter().zip(&q.weights) {
                    let s = s0 + (s1 - s0) * 0.5 * (p[0] + 1.0);
                    let x = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), 0.0];
                    let (cell, xi) = match cell {
                        Some(c) => match locator.reference_point(mesh, c, x) {
                            Some(xi) => (c, xi),
                            None => {
                                return Err(Error::new(format!(
                                    "immersed interface: segment {j}: the point {x:?} of its piece in fluid cell {c} has no reference point there (the inverse map did not converge)"
                                )))
                            }
                        },
                        None => locator.locate(mesh, x).ok_or_else(|| {
                            Error::new(format!(
                                "immersed interface: segment {j}: the point {x:?} is outside the fluid mesh"
                            ))
                        })?,
                    };
                    element.eval(xi, &mut vals, &mut grads);
                    points.push(Point {
                        segment: j,
                        weight: 0.5 * wq * length * (s1 - s0),
                        x,
                        vnodes: dm.cell_vnodes(cell).to_vec(),
                        phi: vals.clone(),
                    });
                }
            }
        }
        Ok(ImmersedInterface {
            dim,
            segments: vertices.len() - 1,
            points,
        })
    }

    /// Several polylines as one interface: their segments one after the other (the
    /// multipliers of several immersed bodies, in order).
    pub fn concat(parts: Vec<ImmersedInterface>) -> ImmersedInterface {
        let dim = parts.first().map_or(2, |p| p.dim);
        let mut segments = 0;
        let mut points = Vec::new();
        for part in parts {
            points.extend(part.points.into_iter().map(|mut q| {
                q.segment += segments;
                q
            }));
            segments += part.segments;
        }
        ImmersedInterface {
            dim,
            segments,
            points,
        }
    }

    /// Multiplier unknowns: `dim` per segment (`j * dim + a`).
    pub fn len(&self) -> usize {
        self.segments * self.dim
    }

    pub fn is_empty(&self) -> bool {
        self.segments == 0
    }

    /// `C_f v`: the integral of the fluid velocity over each segment (`u` the fluid's
    /// state, velocity DOFs first).
    pub fn apply(&self, u: &[f64]) -> Vec<f64> {
        let d = self.dim;
        let mut out = vec![0.0; self.len()];
        for p in &self.points {
            for (n, phi) in p.vnodes.iter().zip(&p.phi) {
                for a in 0..d {
                    out[p.segment * d + a] += p.weight * phi * u[n * d + a];
                }
            }
        }
        out
    }

    /// `C_fᵀ λ`: the interface force on the fluid's DOFs (`ndofs` of them, zero at the
    /// pressures).
    pub fn transpose(&self, lambda: &[f64], ndofs: usize) -> Vec<f64> {
        let d = self.dim;
        let mut out = vec![0.0; ndofs];
        for p in &self.points {
            for (n, phi) in p.vnodes.iter().zip(&p.phi) {
                for a in 0..d {
                    out[n * d + a] += p.weight * phi * lambda[p.segment * d + a];
                }
            }
        }
        out
    }

    /// `g_j = ∫_{Γ_j} v_s dΓ` for an interface velocity given as a function of position.
    pub fn interface_integral(&self, v_s: impl Fn([f64; 3]) -> [f64; 3]) -> Vec<f64> {
        let d = self.dim;
        let mut out = vec![0.0; self.len()];
        for p in &self.points {
            let v = v_s(p.x);
            for a in 0..d {
                out[p.segment * d + a] += p.weight * v[a];
            }
        }
        out
    }

    /// The dense interface compliance `C_f K⁻¹ C_fᵀ` (row-major, `len × len`), one column
    /// per multiplier unknown from the fluid's factorization of the last Newton iteration
    /// ([`FluidSolver::response`]).
    pub fn compliance(&self, f: &mut FluidSolver) -> Result<Vec<f64>, Error> {
        let m = self.len();
        let ndofs = f.u.len();
        let mut s = vec![0.0; m * m];
        // the columns in blocks, each block one pass through the factors
        const BLOCK: usize = 32;
        for start in (0..m).step_by(BLOCK) {
            let cols: Vec<usize> = (start..m.min(start + BLOCK)).collect();
            let loads: Vec<Vec<f64>> = cols
                .iter()
                .map(|&c| {
                    let mut e = vec![0.0; m];
                    e[c] = 1.0;
                    self.transpose(&e, ndofs)
                })
                .collect();
            for (&col, x) in cols.iter().zip(f.responses(&loads)?) {
                for (row, v) in self.apply(&x).into_iter().enumerate() {
                    s[row * m + col] = v;
                }
            }
        }
        Ok(s)
    }
}

/// Residual norms of one Newton iteration of the constrained step: the fluid's
/// (constrained, before the update) and the constraint's `|C_f v − g|` (before).
#[derive(Clone, Copy, Debug)]
pub struct Iterate {
    pub fluid: f64,
    pub constraint: f64,
}

/// Newton for a fluid step with the velocity prescribed on an immersed interface (a rigid
/// or prescribed-motion body: `g` from [`ImmersedInterface::interface_integral`]): per
/// iteration the fluid's Newton update, then the multiplier solve
/// `(C_f K⁻¹ C_fᵀ) δλ = −(C_f v* − g)` (dense) and the fluid's response to `C_fᵀ δλ`.
/// `lambda` holds the multipliers (the traction on the fluid per segment), updated.
/// Stops when both residuals are below `tol` (absolute); the history of the iterations.
pub fn solve_prescribed(
    f: &mut FluidSolver,
    iface: &ImmersedInterface,
    g: &[f64],
    lambda: &mut [f64],
    tol: f64,
    max_iterations: usize,
) -> Result<Vec<Iterate>, Error> {
    let ndofs = f.u.len();
    let m = iface.len();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let mut history = Vec::new();
    // the constraint's residual C_f v − g
    let gap =
        |u: &[f64]| -> Vec<f64> { iface.apply(u).iter().zip(g).map(|(a, b)| a - b).collect() };
    for _ in 0..max_iterations {
        let gap0 = gap(&f.u);
        f.set_load(iface.transpose(lambda, ndofs))?;
        let fluid = f.newton_iteration()?;
        let it = Iterate {
            fluid,
            constraint: norm(&gap0),
        };
        history.push(it);
        if it.fluid < tol && it.constraint < tol {
            return Ok(history);
        }
        let gap = gap(&f.u);
        let s = iface.compliance(f)?;
        let s = nalgebra::DMatrix::from_row_slice(m, m, &s);
        let rhs = nalgebra::DVector::from_iterator(m, gap.iter().map(|v| -v));
        let dl = s.lu().solve(&rhs).ok_or_else(|| {
            Error::new("immersed interface: the interface compliance C_f K⁻¹ C_fᵀ is singular (too many multipliers for the fluid mesh, or a segment outside its velocity space)")
        })?;
        let du = f.response(&iface.transpose(dl.as_slice(), ndofs))?;
        for (u, d) in f.u.iter_mut().zip(&du) {
            *u += d;
        }
        for (l, d) in lambda.iter_mut().zip(dl.iter()) {
            *l += d;
        }
    }
    let last = history.last().copied();
    Err(Error::new(format!(
        "immersed interface: Newton did not converge in {max_iterations} iterations (last residuals {last:?}, tolerance {tol:e})"
    )))
}

/// The most multiplier unknowns for which the fluid computes the dense interface
/// compliance (one solve with its factorization per unknown).
pub const MAX_DENSE: usize = 4000;

/// The fluid's side of the coupler's fictitious-domain scheme (serve mode, `[serve]
/// immersed`): per Newton iteration of a step, the interface of the step (a Geometry at
/// its first iteration: the vertices of the body's polyline where the body is at the
/// start of the step), the correction `δλ` of the last multiplier solve applied as the
/// response `δv = K⁻¹ C_fᵀ δλ`, the load `C_fᵀ λ` of the multipliers, one Newton
/// iteration; then `C_f v*` and the compliance `C_f K⁻¹ C_fᵀ` for the coupler, which adds
/// the body's and solves for the next correction. Over the processes this is the
/// monolithic Newton of fluid, body and constraint (the elimination of `δv` and of the
/// body's unknowns is exact).
pub struct Coupled {
    /// Gauss points per segment (per piece of a segment in one cell, with `per_cell`)
    pub gauss: usize,
    /// the Gauss points per piece of a segment in one cell ([`ImmersedInterface::polyline`])
    pub per_cell: bool,
    locator: Locator,
    pub iface: Option<ImmersedInterface>,
    /// the weighted residual of the step's first iteration (Newton's relative tolerance)
    reference: f64,
    /// the compliance as an operator (`[serve] compliance = "operator"`: the coupler's
    /// Krylov multiplier solve applies it to directions) instead of dense
    pub operator: bool,
    /// iterations of the step begun
    pub iterations: usize,
}

impl Coupled {
    pub fn new(mesh: &Mesh, gauss: usize) -> Coupled {
        Coupled {
            gauss,
            per_cell: false,
            locator: Locator::new(mesh),
            iface: None,
            reference: 0.0,
            operator: false,
            iterations: 0,
        }
    }

    pub fn begin_step(&mut self) {
        self.iterations = 0;
        self.reference = 0.0;
    }

    /// One Newton iteration: `geometry` (one polyline per immersed body, x y z per
    /// vertex, the first iteration of a step), `correction` (δλ, from the second), the multipliers `lambda` (`dim` per
    /// segment). Returns the weighted residual before the update, whether it meets the
    /// Newton tolerances, the largest fluid speed after it, and whether it updated (a
    /// converged residual after the first iteration is not updated: the test costs no
    /// factorization, and the compliance is the last iteration's).
    pub fn iterate(
        &mut self,
        f: &mut FluidSolver,
        geometry: &[&[f64]],
        correction: Option<&[f64]>,
        lambda: &[f64],
    ) -> Result<[f64; 4], Error> {
        if !geometry.is_empty() {
            if self.iterations > 0 {
                return Err(Error::new(format!(
                    "immersed interface: a geometry in iteration {} of the step (the interface of a step is given at its first iteration)",
                    self.iterations
                )));
            }
            let mut parts = Vec::new();
            for (b, g) in geometry.iter().enumerate() {
                if g.len() % 3 != 0 || g.len() < 6 {
                    return Err(Error::new(format!(
                        "immersed interface: geometry {b}: {} values (x y z per vertex, at least 2 vertices)",
                        g.len()
                    )));
                }
                let vertices: Vec<[f64; 3]> = g.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
                let part = ImmersedInterface::polyline(
                    &f.mesh,
                    &f.dm,
                    &self.locator,
                    &vertices,
                    self.gauss,
                    self.per_cell,
                )
                .map_err(|e| match geometry.len() {
                    1 => e,
                    _ => Error::new(format!("body {b}: {}", e.0)),
                })?;
                parts.push(part);
            }
            let iface = ImmersedInterface::concat(parts);
            if iface.len() > MAX_DENSE && !self.operator {
                return Err(Error::new(format!(
                    "immersed interface: {} multiplier unknowns ({} segments); the fluid gives a dense compliance for at most {MAX_DENSE} (fewer segments, or coupling.multiplier_solve = \"krylov\")",
                    iface.len(),
                    iface.segments
                )));
            }
            self.iface = Some(iface);
        } else if self.iterations == 0 {
            return Err(Error::new(
                "immersed interface: the first iteration of a step needs the geometry of the interface",
            ));
        }
        let iface = self.iface.as_ref().expect("set above");
        let m = iface.len();
        for (what, v) in [("multipliers", Some(lambda)), ("correction", correction)] {
            match v {
                Some(v) if v.len() != m => {
                    return Err(Error::new(format!(
                    "immersed interface: {} {what} for {} segments ({m} expected: {} per segment)",
                    v.len(),
                    iface.segments,
                    iface.dim
                )))
                }
                _ => {}
            }
        }
        let ndofs = f.u.len();
        match correction {
            Some(dl) if self.iterations == 0 => {
                return Err(Error::new(format!(
                "immersed interface: a correction of {} values before the step's first iteration",
                dl.len()
            )))
            }
            Some(dl) => {
                let du = f.response(&iface.transpose(dl, ndofs))?;
                for (u, d) in f.u.iter_mut().zip(&du) {
                    *u += d;
                }
            }
            None if self.iterations > 0 => return Err(Error::new(
                "immersed interface: iteration after the first without the multipliers' correction",
            )),
            None => {}
        }
        f.set_load(iface.transpose(lambda, ndofs))?;
        // the first iteration always updates (no Jacobian of the step is factored: its
        // compliance is needed); a later one whose residual meets the tolerances is the
        // step's convergence test and keeps the last factorization
        let (_, updated) = f.newton_iteration_unless_converged(self.reference)?;
        if self.iterations == 0 {
            self.reference = f.newton_converged(0.0).1;
        }
        self.iterations += 1;
        let (converged, norm) = f.newton_converged(self.reference);
        Ok([
            norm,
            f64::from(u8::from(converged)),
            f.max_speed(),
            f64::from(u8::from(updated)),
        ])
    }

    /// After an iteration: `C_f v*` and the dense compliance `C_f K⁻¹ C_fᵀ` (row-major;
    /// none with the compliance as an operator).
    pub fn outputs(&self, f: &mut FluidSolver) -> Result<(Vec<f64>, Option<Vec<f64>>), Error> {
        let iface = self
            .iface
            .as_ref()
            .ok_or_else(|| Error::new("immersed interface: outputs before an iteration"))?;
        let s = match self.operator {
            true => None,
            false => Some(iface.compliance(f)?),
        };
        Ok((iface.apply(&f.u), s))
    }

    /// After an iteration: its compliance applied to the direction `d`,
    /// `C_f K⁻¹ C_fᵀ d` (one solve with the factors).
    pub fn apply_compliance(&self, f: &mut FluidSolver, d: &[f64]) -> Result<Vec<f64>, Error> {
        let iface = self.iface.as_ref().ok_or_else(|| {
            Error::new("immersed interface: a compliance request before an iteration")
        })?;
        if d.len() != iface.len() {
            return Err(Error::new(format!(
                "immersed interface: a compliance request of {} values for {} multiplier unknowns",
                d.len(),
                iface.len()
            )));
        }
        let x = f.response(&iface.transpose(d, f.u.len()))?;
        Ok(iface.apply(&x))
    }
}
