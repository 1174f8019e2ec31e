//! The solid as an immersed body of the fictitious domain (paper eq. 49 and 52; a
//! flexible leaflet, beyond the paper's rigid valves): one boundary region of the solid
//! — one side of a thin leaflet, the side the paper couples (section 5.3) — is the
//! interface Γ_fd, a polyline through the region's mesh nodes in order: for quadratic
//! cells the mid-edge nodes too, two straight segments per edge, the nodal velocities
//! interpolated linearly along each; or (`coupling.solid_segments = "edges"`, `[serve]
//! segments = "edges"`) one segment per edge, the chord from corner to corner, the
//! velocity the edge's quadratic trace (Simpson's rule on the chord: exact for a
//! straight edge with its mid-edge node at the middle; a region of linear edges keeps
//! a segment per edge) — half the multipliers, so that the multiplier space stays
//! coarser than the fluid's velocity on the interface where the fluid's cells are
//! half the leaflet's edges (the paper's remark against over-constraining, section
//! 2.4). With the multiplier λ_j constant on segment j (eq. 65):
//!
//! * the coupling operator, `g_j = (C_s v_s)_j = ∫_{Γ_j} v_s dΓ = L_j Σ_k w_k v_k` over
//!   the segment's nodes `k` (`w = (1/2, 1/2)` from vertex to vertex; Simpson's
//!   `(1/6, 2/3, 1/6)` over an edge's corner, mid-edge node and corner), of length
//!   `L_j` at the step's start (the geometry is explicit per step, as the fluid's and
//!   the valve's);
//! * the fluid's load on the solid, the dead nodal forces `F_k = −Σ_j w_k L_j λ_j` over
//!   the segments at node `k` (the work `−∫ w · λ dΓ`, `C_sᵀ λ` with the fluid's
//!   traction on the body `−λ`, as for the valve);
//! * the compliance `C_s K_s⁻¹ C_sᵀ`: with `N` the nodal loads of unit multipliers and
//!   `κ = ∂v_{n+1}/∂u_{n+1}` (`γ/(βΔt)` in a dynamic step, `1/Δt` quasi-static), column
//!   `c` is `κ Nᵀ K⁻¹ c_k N e_c` ([`crate::solver::SolidSolver::response`], one solve
//!   per multiplier unknown with the factorization of the iteration).
//!
//! Per coupler iteration (the fictitious-domain scheme, `coupler::fictitious`) the solid
//! adds its response to the last correction δλ (`u += K⁻¹ c_k (−N δλ)`), takes the
//! multipliers as its interface forces and does one Newton iteration
//! ([`crate::solver::SolidSolver::newton_iteration`]); it reports the residual norm
//! before the update, whether it is at `solid.newton.rtol` of the step's largest (or at
//! round-off: of the inertia terms, or stalled at the assembled residual's or below
//! 1e-8 of the step's largest), and the largest interface speed; with seats
//! ([`crate::seat`]) also whether it began the step closed on them and how deep a node
//! has sunk into one.

use crate::solver::SolidSolver;
use fem::mesh::Mesh;
use fem::Error;

/// The interface polyline of a boundary region and the state of the step's iterations.
#[derive(Clone, Debug)]
pub struct Immersed {
    pub region: String,
    /// the mesh (and velocity) nodes along the region, in order
    pub chain: Vec<usize>,
    /// chain nodes per segment: 1 (a segment between neighbouring nodes) or 2 (a segment
    /// per quadratic edge, through its mid-edge node)
    stride: usize,
    /// the step whose geometry `positions`, `lengths` are (steps done when it began)
    step: Option<usize>,
    positions: Vec<[f64; 3]>,
    lengths: Vec<f64>,
    /// the largest residual norm of the step's iterations
    reference: f64,
    /// the last iteration's residual norm
    previous: f64,
    /// the last iteration's `(g, compliance)` (the compliance empty as an operator)
    pub last: Option<(Vec<f64>, Vec<f64>)>,
    /// the compliance as an operator (`[serve] compliance = "operator"`: the coupler's
    /// Krylov multiplier solve applies it to directions) instead of dense
    pub operator: bool,
    /// the step's `κ = γ/(βΔt)` of the last iteration
    kappa: f64,
}

/// 2D: two multiplier unknowns per segment.
const D: usize = 2;

impl Immersed {
    /// The polyline of boundary region `region` of a 2D mesh: its facets (edges) must
    /// form one open chain, walked from its end of the lower node number (for a strip
    /// from the `channel` generator, the `ymin` end); `per_edge`, a segment per edge.
    pub fn new(mesh: &Mesh, region: &str, per_edge: bool) -> Result<Immersed, Error> {
        if mesh.dim() != 2 {
            return Err(Error::new(format!(
                "immersed interface \"{region}\": a {}D solid; the immersed interface is a polyline (2D)",
                mesh.dim()
            )));
        }
        let facets = mesh
            .facets_of(region)
            .map_err(|e| e.context(format!("immersed interface \"{region}\"")))?;
        // each edge: its corners and the nodes between them in order
        let mut edges: Vec<Vec<usize>> = Vec::new();
        for f in &facets {
            let n = mesh.facet_node_ids(f);
            let e = match n.len() {
                2 => n,
                3 => vec![n[0], n[2], n[1]],
                k => {
                    return Err(Error::new(format!(
                        "immersed interface \"{region}\": an edge of {k} nodes (allowed 2 or 3)"
                    )))
                }
            };
            edges.push(e);
        }
        let mut count = std::collections::BTreeMap::<usize, usize>::new();
        for e in &edges {
            *count.entry(e[0]).or_default() += 1;
            *count.entry(*e.last().unwrap()).or_default() += 1;
        }
        let ends: Vec<usize> = count
            .iter()
            .filter(|(_, &c)| c == 1)
            .map(|(&n, _)| n)
            .collect();
        if ends.len() != 2 || count.values().any(|&c| c > 2) {
            return Err(Error::new(format!(
                "immersed interface \"{region}\": its {} edges do not form one open chain ({} ends; a leaflet's side is one chain from root to tip)",
                edges.len(),
                ends.len()
            )));
        }
        let mut chain = vec![ends[0]];
        let mut used = vec![false; edges.len()];
        for _ in 0..edges.len() {
            let at = *chain.last().unwrap();
            let Some(k) = (0..edges.len())
                .find(|&k| !used[k] && (edges[k][0] == at || *edges[k].last().unwrap() == at))
            else {
                break;
            };
            used[k] = true;
            let mut e = edges[k].clone();
            if e[0] != at {
                e.reverse();
            }
            chain.extend(&e[1..]);
        }
        if used.iter().any(|u| !u) {
            return Err(Error::new(format!(
                "immersed interface \"{region}\": its edges do not form one connected chain"
            )));
        }
        let quadratic = edges.iter().all(|e| e.len() == 3);
        Ok(Immersed {
            region: region.into(),
            chain,
            stride: if per_edge && quadratic { 2 } else { 1 },
            step: None,
            positions: Vec::new(),
            lengths: Vec::new(),
            reference: 0.0,
            previous: f64::INFINITY,
            last: None,
            operator: false,
            kappa: 0.0,
        })
    }

    /// Multiplier unknowns: 2 per segment.
    pub fn len(&self) -> usize {
        D * self.segments()
    }

    fn segments(&self) -> usize {
        (self.chain.len() - 1) / self.stride
    }

    /// The segment's chain positions and their weights `w_k` (its trace's integral).
    fn nodes_of(&self, j: usize) -> impl Iterator<Item = (usize, f64)> {
        const LINEAR: [f64; 2] = [0.5, 0.5];
        const SIMPSON: [f64; 3] = [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0];
        let w: &'static [f64] = if self.stride == 1 { &LINEAR } else { &SIMPSON };
        let first = self.stride * j;
        w.iter().enumerate().map(move |(k, &w)| (first + k, w))
    }

    pub fn is_empty(&self) -> bool {
        self.chain.len() < 2
    }

    /// The polyline's vertices at the step's start (x y z each).
    pub fn geometry(&self, solver: &SolidSolver) -> Vec<f64> {
        let p = match self.step {
            Some(_) => self.positions.clone(),
            None => solver.committed_positions(&self.chain),
        };
        p.iter().step_by(self.stride).flatten().copied().collect()
    }

    /// The step's geometry: the chain's nodes at `positions`, the segments' lengths
    /// between every `stride`-th of them (an edge's chord).
    fn begin_step(&mut self, positions: Vec<[f64; 3]>) {
        self.positions = positions;
        self.lengths = self
            .positions
            .iter()
            .step_by(self.stride)
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .collect();
    }

    /// The loads per DOF `N l` of multipliers `l` (`w_k L_j` of segment j's at its
    /// node `k`).
    fn load(&self, l: &[f64], dofs: usize) -> Vec<f64> {
        let mut b = vec![0.0; dofs];
        for j in 0..self.segments() {
            for (k, w) in self.nodes_of(j) {
                let n = self.chain[k];
                for a in 0..D {
                    b[n * D + a] += w * self.lengths[j] * l[D * j + a];
                }
            }
        }
        b
    }

    /// `Nᵀ x`: the segment integrals of a field given at the chain's nodes.
    fn integrals(&self, x: &[[f64; 3]]) -> Vec<f64> {
        (0..self.segments())
            .flat_map(|j| {
                let mut g = [0.0; D];
                for (k, w) in self.nodes_of(j) {
                    for (a, ga) in g.iter_mut().enumerate() {
                        *ga += w * self.lengths[j] * x[k][a];
                    }
                }
                g
            })
            .collect()
    }

    /// One iteration at the multipliers `lambda` after the correction `correction`
    /// (step `step`, of length `dt`): `[residual, converged, speed]` (and with seats
    /// `closed`, `seat_depth`: [`SolidSolver::seat_state`]); the interface
    /// velocity and compliance kept for the outputs.
    pub fn iterate(
        &mut self,
        solver: &mut SolidSolver,
        step: usize,
        dt: f64,
        lambda: &[f64],
        correction: Option<&[f64]>,
    ) -> Result<Vec<f64>, Error> {
        let m = self.len();
        for (what, v) in [("multipliers", Some(lambda)), ("correction", correction)] {
            let Some(v) = v else { continue };
            if v.len() != m {
                return Err(Error::new(format!(
                    "solid: {} {what} for {} segments ({m} expected: {D} per segment)",
                    v.len(),
                    m / D
                )));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::new(format!(
                    "solid: {what}: value {} at {k} (segment {})",
                    v[k],
                    k / D
                )));
            }
        }
        if self.step != Some(step) {
            self.step = Some(step);
            self.begin_step(solver.committed_positions(&self.chain));
            self.reference = 0.0;
            self.previous = f64::INFINITY;
        }
        let dofs = solver.state().len();
        if let Some(dl) = correction {
            let minus: Vec<f64> = dl.iter().map(|x| -x).collect();
            solver.add_response(&self.load(&minus, dofs))?;
        }
        let f = self.load(lambda, dofs);
        let forces = (self.chain.iter())
            .map(|&n| (n, [-f[n * D], -f[n * D + 1], 0.0]))
            .collect();
        solver.set_interface_forces(forces)?;
        let norm = solver.newton_iteration()?;
        self.reference = self.reference.max(norm);
        // as the solid's Newton: at rtol of the step's largest residual, at round-off
        // of the inertia terms, or stalled (falling less than 4× in an iteration) at
        // the round-off of the assembled residual or below 1e-8 of the step's largest:
        // the round-off of a stiff solid's stress G (B − I) lies above the assembled
        // estimate (seen at G = 2e6–2e8 against fluid tractions of order 1)
        let floor = 1e-12 * solver.inertia_scale();
        let stalled =
            norm > 0.25 * self.previous && norm <= solver.roundoff().max(1e-8 * self.reference);
        self.previous = norm;
        let converged = norm <= solver.problem.rtol * self.reference || norm <= floor || stalled;
        let v = solver.node_velocities(&self.chain, dt);
        let g = self.integrals(&v);
        let speed = (v.iter())
            .map(|x| (x[0].powi(2) + x[1].powi(2)).sqrt())
            .fold(0.0, f64::max);
        self.kappa = solver.velocity_factor(dt);
        let mut compliance = vec![0.0; if self.operator { 0 } else { m * m }];
        let mut unit = vec![0.0; m];
        for c in (0..m).filter(|_| !self.operator) {
            unit[c] = 1.0;
            for (r, s) in self
                .compliance_times(solver, &unit)?
                .into_iter()
                .enumerate()
            {
                compliance[r * m + c] = s;
            }
            unit[c] = 0.0;
        }
        self.last = Some((g, compliance));
        let mut report = vec![norm, f64::from(u8::from(converged)), speed];
        if let Some((closed, depth)) = solver.seat_state() {
            report.extend([f64::from(u8::from(closed)), depth]);
        }
        Ok(report)
    }

    /// After an iteration: its compliance applied to the direction `d`,
    /// `κ Nᵀ K⁻¹ N d` (one solve with the factors).
    pub fn apply_compliance(&self, solver: &mut SolidSolver, d: &[f64]) -> Result<Vec<f64>, Error> {
        let m = self.len();
        if self.last.is_none() || d.len() != m {
            return Err(Error::new(format!(
                "solid: a compliance request of {} values for {m} multiplier unknowns{}",
                d.len(),
                if self.last.is_none() {
                    " before an iteration"
                } else {
                    ""
                }
            )));
        }
        self.compliance_times(solver, d)
    }

    /// `κ Nᵀ K⁻¹ N d` with the iteration's factors: a dense column (`d` a unit vector)
    /// or a Krylov request.
    fn compliance_times(&self, solver: &mut SolidSolver, d: &[f64]) -> Result<Vec<f64>, Error> {
        let x = solver.response(&self.load(d, solver.state().len()))?;
        let at: Vec<[f64; 3]> = (self.chain.iter())
            .map(|&n| [x[n * D], x[n * D + 1], 0.0])
            .collect();
        Ok(self.integrals(&at).iter().map(|s| self.kappa * s).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::SolidRun;
    use crate::scene::Scene;

    /// A strip's downstream side, x = 1.025, y from 0 to 0.5 along 4 quadratic edges.
    const STRIP: &str = r#"
[scene]
name = "strip"
dim = 2
t_end = 0.2
steps = 4

[solid]
material = { law = "neo_hookean", g = 2000.0 }
mesh = { generator = "channel", shape = "quad", cells = [1, 4], size = [0.05, 0.5, 1.0], origin = [0.975, 0.0, 0.0] }

[[solid.boundary]]
regions = ["ymin"]
value = 0.0
"#;

    /// The weights integrate the trace: a uniform velocity to `L_j v` on each segment,
    /// a linear one exactly (2 segments per edge) and a quadratic one exactly (a segment
    /// per edge, Simpson), against the integrals in closed form; and the loads are the
    /// transpose, `x · N l = l · Nᵀ x`, their total `Σ_j L_j l_j`.
    #[test]
    fn the_segment_weights_integrate_the_trace() {
        let scene = Scene::parse(STRIP, "strip", &[]).unwrap();
        let run = SolidRun::new(&scene, None).unwrap();
        let mesh = &run.solver.problem.mesh;
        for per_edge in [false, true] {
            let mut im = Immersed::new(mesh, "outlet", per_edge).unwrap();
            let positions: Vec<[f64; 3]> = im.chain.iter().map(|&n| mesh.nodes[n]).collect();
            im.begin_step(positions.clone());
            let vertices: Vec<f64> = positions.iter().step_by(im.stride).map(|p| p[1]).collect();
            assert_eq!(im.segments(), if per_edge { 4 } else { 8 });
            // the exact integral over each segment of a trace f(y) with antiderivative F
            let check = |f: &dyn Fn(f64) -> f64, big_f: &dyn Fn(f64) -> f64, what: &str| {
                let x: Vec<[f64; 3]> = positions
                    .iter()
                    .map(|p| [f(p[1]), 2.0 * f(p[1]), 0.0])
                    .collect();
                let g = im.integrals(&x);
                for (j, w) in vertices.windows(2).enumerate() {
                    let exact = big_f(w[1]) - big_f(w[0]);
                    for a in 0..D {
                        let e = (g[D * j + a] - (a + 1) as f64 * exact).abs();
                        assert!(e < 1e-15, "{what}, per edge {per_edge}, segment {j}: {e:e}");
                    }
                }
            };
            check(&|_| 0.3, &|y| 0.3 * y, "uniform");
            check(&|y| 1.0 - 2.0 * y, &|y| y - y * y, "linear");
            if per_edge {
                check(&|y| y * y, &|y| y * y * y / 3.0, "quadratic");
            }
            let dofs = D * mesh.nodes.len();
            let l: Vec<f64> = (0..im.len()).map(|k| (0.7 * k as f64).sin()).collect();
            let b = im.load(&l, dofs);
            let x: Vec<[f64; 3]> = (0..positions.len())
                .map(|k| [(1.3 * k as f64).cos(), (0.4 * k as f64).sin(), 0.0])
                .collect();
            let mut xb = 0.0;
            for (k, &n) in im.chain.iter().enumerate() {
                xb += x[k][0] * b[n * D] + x[k][1] * b[n * D + 1];
            }
            let lg: f64 = l.iter().zip(im.integrals(&x)).map(|(l, g)| l * g).sum();
            assert!(
                (xb - lg).abs() < 1e-14,
                "per edge {per_edge}: {xb} against {lg}"
            );
            for a in 0..D {
                let total: f64 = (0..mesh.nodes.len()).map(|n| b[n * D + a]).sum();
                let exact: f64 = (0..im.segments())
                    .map(|j| im.lengths[j] * l[D * j + a])
                    .sum();
                assert!(
                    (total - exact).abs() < 1e-14,
                    "per edge {per_edge}: {total} against {exact}"
                );
            }
        }
    }
}
