//! Time stepping and Newton iteration for the fluid (shape `setup -> assemble -> solve ->
//! output -> run`).
//!
//! Per step: boundary data at `t^{n+1}`, a predictor `2vⁿ − vⁿ⁻¹`, then Newton on the
//! element residual/Jacobian of [`crate::kernel`]. The Jacobian's LU is reused across
//! iterations and steps (modified Newton) while the residual contracts by at least
//! `reuse_ratio` per iteration; otherwise it is refactored (the symbolic factorization
//! is computed once per mesh). A residual that grows is backtracked (step halved); a step
//! that does not converge, or a non-finite residual, stops the run with the step, the
//! time and the residual history — nothing non-finite is written.

use crate::exact::ExactSolution;
use crate::history::BoundaryQuantities;
use crate::kernel::{element, Params};
use crate::scene::{
    AleContinuity, BcType, Convection, CorrectionMatrix, Exact, Profile, Scene, TimeScheme, Value,
    ViscosityTangent,
};
use fem::assembly::{assemble_cached, assemble_facets, facet_vnodes, nodal_normals, CellCache};
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues, FacetValues};
use fem::interface::Interface;
use fem::linsolve::{Lu, SymmetricLdlt};
use fem::mesh::BoundaryFacet;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{DofMap, Error, Mesh};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Errors against an exact solution (paper eq. 68–69 and continuous L2 norms).
#[derive(Clone, Copy, Debug, Serialize, Default)]
pub struct Errors {
    /// max over components of the discrete L2 error over all velocity nodes, relative (eq. 68)
    pub eps_v: f64,
    /// discrete L2 error of the pressure at the cell centroids, means matched, relative to
    /// ‖p‖ (absolute RMS where the exact pressure is zero)
    pub eps_p: f64,
    /// continuous ‖v_h − v‖/‖v‖
    pub l2_v: f64,
    /// continuous ‖p_h − p‖/‖p − mean p‖, means matched
    pub l2_p: f64,
}

/// Build the scene's mesh ([`mesher::spec`]; a tube's single layer is the region
/// `fluid`).
pub fn build_mesh(scene: &Scene) -> Result<Mesh, Error> {
    scene
        .fluid
        .mesh
        .build("fluid.mesh", &scene.base, scene.scene.dim, "fluid", None)
        .map_err(|e| {
            if e.0.starts_with("fluid.mesh") {
                e
            } else {
                e.context("fluid.mesh")
            }
        })
}

/// A step begun: its time, the scheme's coefficient and history, the essential
/// conditions, and the iterate it started from.
struct Step {
    t: f64,
    c0: f64,
    hist: Vec<f64>,
    cons: Constraints,
    start: Vec<f64>,
    /// the mesh positions, grid velocity and wall velocity at the start of the step,
    /// kept at its first [`FluidSolver::set_interface_motion`] (for the rollback)
    motion_start: Option<Motion>,
    /// rolled back after a motion: the start's motion returns at the next solve unless a
    /// new one is set first
    restore: bool,
    /// the last converged solution of this step: a rolled-back step's Newton starts
    /// there (a coupling iteration's interface data change a little between iterations)
    last: Option<Vec<f64>>,
}

/// Mesh positions, grid velocity and wall velocity.
type Motion = (Vec<[f64; 3]>, Vec<f64>, Vec<(usize, [f64; 3])>);

/// The wall velocity of a coupling iteration ([`FluidSolver::set_interface_motion`]).
pub enum Wall {
    /// (velocity node, value): given, e.g. the solid's
    Given(Vec<(usize, [f64; 3])>),
    /// the grid velocity at these velocity nodes
    Mesh(Vec<usize>),
}

/// A Windkessel outlet resolved on the mesh ([`crate::scene::Windkessel`]).
struct Outlet {
    spec: crate::scene::Windkessel,
    facets: Vec<BoundaryFacet>,
    /// its velocity nodes: the group the Jacobian's `α N Nᵀ` couples
    nodes: Vec<usize>,
    /// the capacitor's pressure at the last commit and one step before
    pc: f64,
    pc_prev: f64,
    /// this step's `P_c = a Q + b` (the scheme's discrete ODE solved for P_c)
    a: f64,
    b: f64,
}

/// A boundary condition resolved on the mesh.
struct Bc {
    kind: BcType,
    value: Value,
    components: Option<Vec<usize>>,
    facets: Vec<BoundaryFacet>,
    /// a Womersley profile's series (computed once)
    womersley: Option<crate::exact::WomersleyPipe>,
}

pub struct FluidSolver {
    pub mesh: Mesh,
    pub dm: DofMap,
    pub dim: usize,
    /// the most threads for assembly (`scene.threads`)
    threads: usize,
    scheme: TimeScheme,
    rho: f64,
    params_visc: crate::viscosity::CarreauYasuda,
    /// the continuity rows' weight in the Newton norms, η/h (see `FluidSolver::weight`)
    continuity_weight: f64,
    viscosity_tangent: ViscosityTangent,
    exact: Option<ExactSolution>,
    body_force: [f64; 3],
    body_force_omega: f64,
    bcs: Vec<Bc>,
    /// the cell whose constant pressure coefficient fixes the level, and its centroid
    fix_pressure: Option<(usize, [f64; 3])>,
    matrix: SparseMatrix,
    lu: Lu,
    factored: bool,
    /// symmetric corrections: the LDLᵀ, the c₀ it was factored for, pivot signs
    ldlt: Option<SymmetricLdlt>,
    ldlt_c0: f64,
    signs: Vec<i8>,
    /// the pivot signs the LDLᵀ was factored with (the Cartesian constraints' rows +)
    ldlt_signs: Vec<i8>,
    /// with GMRES (`newton.linear = "gmres"`), whose operator is the Jacobian assembled
    /// last: the matrix the LU was factored from (for a checkpoint)
    lu_values: Vec<f64>,
    use_symmetric: bool,
    /// `newton.linear = "iterative"`: the block preconditioner of the symmetric matrix
    /// in place of the LDLᵀ, its settings, and the counters of those replaced
    saddle: Option<fem::saddle::BlockPreconditioner>,
    saddle_stats: fem::saddle::SaddleStats,
    cv: CellValues,
    /// cell values of the (fixed) mesh, computed once
    cache: CellCache,
    fv: FacetValues,
    pub(crate) newton: crate::scene::Newton,
    /// current iterate / solution at tⁿ⁺¹, and the previous solutions
    pub u: Vec<f64>,
    pub u_n: Vec<f64>,
    pub u_nm1: Vec<f64>,
    u_nm2: Vec<f64>,
    /// grid velocity at the velocity nodes (velocity-DOF layout), zero on a fixed mesh
    pub grid: Vec<f64>,
    /// Windkessel outlets (`fluid.windkessel`)
    outlets: Vec<Outlet>,
    /// backflow stabilization: β ρ and the outlet facets (`fluid.backflow`), the regions
    backflow: Option<(f64, Vec<BoundaryFacet>)>,
    backflow_regions: Vec<String>,
    /// the artificial viscosities (`fluid.artificial_viscosity`): η_a, the cells of its
    /// box, the immersed body whose closing switches it on (none: always on)
    pub(crate) artificial: Vec<(f64, Vec<usize>, Option<String>)>,
    /// η_a per cell in the step begun (empty: none anywhere)
    added_eta: Vec<f64>,
    /// an external load per DOF added to the residual as `−load` (the multiplier term
    /// `C_fᵀ λ` of a fictitious-domain coupling); empty: none
    load: Vec<f64>,
    /// the LU holds the Jacobian of this step's last [`FluidSolver::newton_iteration`]
    kept: bool,
    /// mesh node positions at the last commit (xⁿ) and one step before (xⁿ⁻¹, for the
    /// BDF2 grid velocity)
    x_n: Vec<[f64; 3]>,
    x_prev: Vec<[f64; 3]>,
    /// the continuity equation on a moving mesh (`fluid.ale_continuity`)
    ale_continuity: AleContinuity,
    /// the convective velocity (`fluid.convection`) and, semi-implicit, the step's
    /// extrapolated `v*` (velocity DOFs)
    convection: Convection,
    extrapolated: Vec<f64>,
    /// the mesh has moved (the conservative continuity's volume rate applies from then on)
    moving: bool,
    /// `|J| w` at the quadrature points of each cell (cell-major) at the last commit and
    /// one step before: the history of the cells' volume rate `δₜJ`
    jxw_n: Vec<f64>,
    jxw_prev: Vec<f64>,
    /// the length of the step begun
    last_dt: f64,
    /// the mesh was moved for the step begun (before or after begin_step)
    moved_this_step: bool,
    /// wall velocities set by the coupler (velocity node, value): they replace the
    /// scene's values there (eq. 47, v_f = v_s on the interface)
    wall: Vec<(usize, [f64; 3])>,
    pub t: f64,
    pub steps_done: usize,
    /// boundary regions whose wall shear stress goes into the VTU
    /// (`fluid.history.wall_shear_stress`)
    pub wss_regions: Vec<String>,
    /// the time, time-derivative coefficient and history of the last step begun (for
    /// the reactions)
    last_t: f64,
    last_c0: f64,
    last_hist: Vec<f64>,
    /// the step begun and not yet committed
    current: Option<Step>,
    pub newton_iterations: usize,
    /// the weighted residual norm before the last `newton_iteration` and its round-off
    /// floor ([`FluidSolver::newton_converged`])
    iteration_norms: [f64; 2],
    /// the weighted residual norms of the last Newton solve, first and last
    pub last_residuals: [f64; 2],
    /// GMRES iterations so far (`newton.linear = "gmres"` or `"iterative"`)
    pub krylov_iterations: usize,
    /// iterative corrections (`newton.linear = "iterative"`) that stopped short of
    /// `gmres_rtol`
    pub krylov_unconverged: usize,
    pub assembly_s: f64,
}

/// The fluid's default quadrature degree: the element's ([`default_degree`]), but 5 on
/// tetrahedra — the collapsed rule of 27 points instead of 64: on Beltrami (11 cells,
/// 142 497 DOFs) ε_v 2.286e-4 and ε_p 3.671e-3 against 2.287e-4 and 3.669e-3 with
/// degree 6, the assembly 12.5 s instead of 22.1 s. `fluid.quadrature` overrides it.
pub fn fluid_degree(shape: fem::CellShape) -> usize {
    match shape {
        fem::CellShape::Tet => 5,
        s => default_degree(s),
    }
}

fn fmt_history(h: &[f64]) -> String {
    h.iter()
        .map(|v| format!("{v:.3e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn profile_velocity(
    p: &Profile,
    womersley: Option<&crate::exact::WomersleyPipe>,
    x: [f64; 3],
    t: f64,
    dim: usize,
) -> [f64; 3] {
    let e = p.direction.unwrap_or([1.0, 0.0, 0.0]);
    let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let e = e.map(|v| v / len);
    let c = p.centre.unwrap_or([0.0; 3]);
    let d = [
        x[0] - c[0],
        x[1] - c[1],
        if dim == 3 { x[2] - c[2] } else { 0.0 },
    ];
    let along = d[0] * e[0] + d[1] * e[1] + d[2] * e[2];
    let r2 = (d.iter().map(|v| v * v).sum::<f64>() - along * along).max(0.0);
    let speed = if let Some(w) = womersley {
        // the series carries the time dependence
        w.axial_velocity(r2.sqrt(), t)
    } else if let Some(peak) = p.parabolic {
        let r = p.radius.unwrap_or(1.0);
        peak * (1.0 - r2 / (r * r)) * p.amplitude(t)
    } else {
        p.plug.unwrap_or(0.0) * p.amplitude(t)
    };
    e.map(|v| v * speed)
}

/// The boundary conditions of the scene, resolved on the mesh (`"all"`: the whole
/// exterior boundary, [`fem::mesh::ALL`]).
fn boundary_conditions(mesh: &Mesh, f: &crate::scene::FluidSection) -> Result<Vec<Bc>, Error> {
    let mut bcs = Vec::new();
    for (i, b) in f.boundary.iter().enumerate() {
        let mut facets = Vec::new();
        for r in &b.regions {
            facets.extend(
                mesh.facets_of(r)
                    .map_err(|e| e.context(format!("fluid.boundary[{i}].regions")))?,
            );
        }
        let womersley = match &b.value {
            Value::Profile(p) if p.womersley.is_some() => {
                let period = match (&p.curve, p.period) {
                    (Some(_), Some(t)) => t,
                    _ => 2.0 * std::f64::consts::PI / p.omega,
                };
                let mu = p.viscosity.unwrap_or(f.viscosity.eta0);
                let scale = p.womersley.expect("womersley");
                Some(
                    crate::exact::WomersleyPipe::from_flow(
                        |t| scale * p.amplitude(t),
                        period,
                        p.harmonics.unwrap_or(16),
                        p.radius.unwrap_or(1.0),
                        f.density,
                        mu,
                    )
                    .map_err(|e| Error::new(format!("fluid.boundary[{i}].value: {e}")))?,
                )
            }
            _ => None,
        };
        bcs.push(Bc {
            kind: b.kind,
            value: b.value.clone(),
            components: b.components.clone(),
            facets,
            womersley,
        });
    }
    Ok(bcs)
}

/// The pressure level: fixed in the cell nearest the domain centre (and its centroid)
/// when the normal velocity is prescribed on the whole boundary (no natural boundary
/// determines it; the paper fixes it in one central node).
fn pressure_level(
    mesh: &Mesh,
    cv: &CellValues,
    bcs: &[Bc],
) -> Result<Option<(usize, [f64; 3])>, Error> {
    let mut covered: std::collections::HashSet<(usize, usize)> = Default::default();
    for b in bcs.iter().filter(|b| {
        matches!(b.kind, BcType::Velocity | BcType::NormalVelocity) && b.components.is_none()
    }) {
        covered.extend(b.facets.iter().map(|f| (f.cell, f.facet)));
    }
    let enclosed = mesh
        .exterior_boundary()
        .iter()
        .all(|f| covered.contains(&(f.cell, f.facet)));
    if !enclosed {
        return Ok(None);
    }
    let (lo, hi) = mesh.bounding_box();
    let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let mut probe = cv.clone();
    let mut best = (f64::INFINITY, 0, [0.0; 3]);
    for c in 0..mesh.num_cells() {
        probe.reinit(mesh, c)?;
        let m = probe.centroid;
        let d: f64 = (0..3).map(|k| (m[k] - centre[k]).powi(2)).sum();
        if d < best.0 {
            best = (d, c, m);
        }
    }
    Ok(Some((best.1, best.2)))
}

/// The scene's exact solution, if it has one.
fn exact_solution(f: &crate::scene::FluidSection) -> Option<ExactSolution> {
    let nu = f.viscosity.eta0 / f.density;
    f.exact.map(|e| match e {
        Exact::Beltrami { a, d } => ExactSolution::Beltrami(crate::exact::Beltrami {
            a,
            d,
            nu,
            rho: f.density,
        }),
        Exact::TaylorGreen { k } => ExactSolution::TaylorGreen(crate::exact::TaylorGreen {
            k,
            nu,
            rho: f.density,
        }),
        Exact::Womersley { centre, half_width } => {
            ExactSolution::Womersley(crate::exact::Womersley {
                amplitude: f.body_force.map_or(0.0, |b| b[0]),
                omega: f.body_force_omega,
                centre,
                half_width,
                nu,
                rho: f.density,
            })
        }
    })
}

impl FluidSolver {
    pub fn new(scene: &Scene) -> Result<FluidSolver, Error> {
        let mesh = build_mesh(scene)?;
        let f = &scene.fluid;
        let dim = mesh.dim();
        let dm = DofMap::new(&mesh);
        // the system's size before it is built, and the limit its factorizations check
        // their own size against (fem::size)
        fem::size::set_scene_limit(scene.scene.max_memory_gib);
        // (the iterative corrections factor no system: the matrix and the Krylov basis
        // FGMRES keeps between restarts)
        let estimate = match f.newton.iterative {
            Some((_, max)) => fem::size::system_iterative(
                dm.num_dofs(),
                dm.num_cells,
                dm.dofs_per_cell(),
                max.min(fem::saddle::KRYLOV_BASIS),
            ),
            None => fem::size::system(dm.num_dofs(), dm.num_cells, dm.dofs_per_cell(), dim),
        };
        fem::size::check("fluid", &estimate, scene.scene.max_memory_gib)?;
        let mut outlets = Vec::new();
        for w in &f.windkessel {
            let facets = mesh
                .facets_of(&w.region)
                .map_err(|e| Error::new(format!("fluid.windkessel: {}", e.0)))?;
            let pc = w.initial_pressure.unwrap_or(w.distal_pressure);
            outlets.push(Outlet {
                nodes: facet_vnodes(&dm, &facets),
                facets,
                spec: w.clone(),
                pc,
                pc_prev: pc,
                a: 0.0,
                b: pc,
            });
        }
        let groups: Vec<Vec<usize>> = outlets.iter().map(|o| o.nodes.clone()).collect();
        let backflow = match &f.backflow {
            None => None,
            Some(b) => {
                let mut facets = Vec::new();
                for r in &b.regions {
                    facets.extend(
                        mesh.facets_of(r)
                            .map_err(|e| Error::new(format!("fluid.backflow: {}", e.0)))?,
                    );
                }
                Some((b.beta * f.density, facets))
            }
        };
        let mut artificial = Vec::new();
        for (i, a) in f.artificial_viscosity.iter().enumerate() {
            let inside = |c: usize| {
                let nodes = mesh.cell_nodes(c);
                (0..dim).all(|k| {
                    let x =
                        nodes.iter().map(|&n| mesh.nodes[n][k]).sum::<f64>() / nodes.len() as f64;
                    a.region[2 * k] <= x && x <= a.region[2 * k + 1]
                })
            };
            let cells: Vec<usize> = (0..mesh.num_cells()).filter(|&c| inside(c)).collect();
            if cells.is_empty() {
                return Err(Error::new(format!(
                    "fluid.artificial_viscosity[{i}].box = {:?}: no cell's centroid lies in it",
                    a.region
                )));
            }
            artificial.push((a.eta, cells, a.while_closed.clone()));
        }
        let pattern = Arc::new(Pattern::with_groups(&dm, &groups));
        let factor_threads =
            fem::linsolve::factor_threads(dim, dm.num_dofs(), scene.scene.threads());
        let matrix = SparseMatrix::zeros(pattern.clone());
        let nvel_dofs = dm.num_velocity_dofs();
        let signs: Vec<i8> = (0..dm.num_dofs())
            .map(|i| if i < nvel_dofs { 1 } else { -1 })
            .collect();
        // analysed at its first factorization: the LDLᵀ of the symmetric part may serve
        // the whole run
        let lu = Lu::deferred(
            f.newton.pivoting,
            pattern.clone(),
            signs.clone(),
            factor_threads,
        );
        let degree = f.quadrature.unwrap_or(fluid_degree(mesh.shape));
        let quad = Quadrature::for_shape(mesh.shape, degree);
        let cv = CellValues::new(&dm.geometry, &dm.element, &quad);
        let fv = FacetValues::new(&dm.geometry, &dm.element, degree);
        let bcs = boundary_conditions(&mesh, f)?;
        let fix_pressure = pressure_level(&mesh, &cv, &bcs)?;
        let exact = exact_solution(f);
        let n = dm.num_dofs();
        let nvel = dm.num_velocity_dofs();
        let mut s = FluidSolver {
            dim,
            threads: scene.scene.threads(),
            scheme: f.time_scheme,
            rho: f.density,
            params_visc: f.viscosity,
            continuity_weight: f.viscosity.eta0.max(f.viscosity.eta_inf) / mesh.diameter(),
            viscosity_tangent: f.newton.viscosity,
            exact,
            body_force: f.body_force.unwrap_or([0.0; 3]),
            body_force_omega: f.body_force_omega,
            bcs,
            fix_pressure,
            ldlt: if f.newton.matrix == CorrectionMatrix::Symmetric && f.newton.iterative.is_none()
            {
                Some(SymmetricLdlt::new(pattern.clone())?.with_threads(factor_threads))
            } else {
                None
            },
            ldlt_c0: f64::NAN,
            signs,
            ldlt_signs: Vec::new(),
            lu_values: Vec::new(),
            use_symmetric: f.newton.matrix == CorrectionMatrix::Symmetric,
            saddle: None,
            saddle_stats: Default::default(),
            matrix,
            lu,
            factored: false,
            cache: CellCache::new(&mesh, &cv)?,
            cv,
            fv,
            newton: f.newton.clone(),
            u: vec![0.0; n],
            u_n: vec![0.0; n],
            u_nm1: vec![0.0; n],
            u_nm2: vec![0.0; n],
            grid: vec![0.0; nvel],
            outlets,
            backflow,
            backflow_regions: f
                .backflow
                .as_ref()
                .map_or(Vec::new(), |b| b.regions.clone()),
            artificial,
            added_eta: Vec::new(),
            load: Vec::new(),
            kept: false,
            x_n: mesh.nodes.clone(),
            x_prev: mesh.nodes.clone(),
            ale_continuity: f.ale_continuity,
            convection: f.convection,
            extrapolated: Vec::new(),
            moving: false,
            jxw_n: Vec::new(),
            jxw_prev: Vec::new(),
            last_dt: 0.0,
            moved_this_step: false,
            wall: Vec::new(),
            t: 0.0,
            steps_done: 0,
            wss_regions: f.history.wall_shear_stress.clone(),
            last_t: 0.0,
            last_c0: 0.0,
            last_hist: Vec::new(),
            current: None,
            newton_iterations: 0,
            iteration_norms: [0.0; 2],
            last_residuals: [0.0; 2],
            krylov_iterations: 0,
            krylov_unconverged: 0,
            assembly_s: 0.0,
            mesh,
            dm,
        };
        // initial condition: a frame of an earlier run, else the exact solution where
        // there is one
        if let Some(file) = &f.initial {
            let path = scene.base.join(file);
            s.u = s
                .state_from_frame(&path)
                .map_err(|e| e.context("fluid.initial"))?;
        } else if let Some(b) = s.exact {
            s.u = s.exact_state(&b, 0.0)?;
        }
        s.u_n.clone_from(&s.u);
        s.u_nm1.clone_from(&s.u);
        s.set_closed_bodies(&[]);
        s.jxw_n = s.cell_measures();
        s.jxw_prev.clone_from(&s.jxw_n);
        if let (Some(b), TimeScheme::Bdf2) = (s.exact, s.scheme) {
            let dt = scene.scene.t_end / scene.scene.steps as f64;
            s.u_nm1 = s.exact_state(&b, -dt)?;
        }
        Ok(s)
    }

    /// The immersed bodies that artificial viscosities wait for (`while_closed`), in the
    /// scene's order.
    pub fn artificial_viscosity_bodies(&self) -> Vec<&str> {
        self.artificial
            .iter()
            .filter_map(|(_, _, b)| b.as_deref())
            .collect()
    }

    /// Switch the artificial viscosities for the step begun: those without a body on,
    /// those of a body on while it is in `closed` (the immersed bodies that begin this
    /// step held on their closing stops). Returns the cells with an artificial viscosity.
    pub fn set_closed_bodies(&mut self, closed: &[&str]) -> usize {
        self.added_eta.clear();
        let mut on = 0;
        for (eta, cells, body) in &self.artificial {
            if body.as_deref().is_some_and(|b| !closed.contains(&b)) {
                continue;
            }
            if self.added_eta.is_empty() {
                self.added_eta = vec![0.0; self.mesh.num_cells()];
            }
            for &c in cells {
                on += usize::from(self.added_eta[c] == 0.0);
                self.added_eta[c] += eta;
            }
        }
        on
    }

    /// The state written in frame `path` ([`write_vtu`](Self::write_vtu) of a run on the
    /// same mesh): the velocity at the mesh nodes and, on simplices, at the bubble nodes
    /// (`velocity_bubbles`), the P1 pressure of each cell from `pressure` (its value at
    /// the centroid) and `pressure_gradient`. The file's mesh must be this one (nodes
    /// within 1e-9 of the mesh size, the same cells); each missing field is named.
    fn state_from_frame(&mut self, path: &Path) -> Result<Vec<f64>, Error> {
        let name = path.display().to_string();
        let err = |m: String| Error::new(format!("{name}: {m}"));
        let (mesh, point, cell) = fem::io::vtu::read_frame(path)?;
        let tol = 1e-9 * self.mesh.diameter();
        if mesh.nodes.len() != self.mesh.nodes.len() || mesh.shape != self.mesh.shape {
            return Err(err(format!(
                "{} {} nodes, the scene's mesh {} {}: a frame of a run on the same mesh is needed",
                mesh.nodes.len(),
                mesh.shape.name(),
                self.mesh.nodes.len(),
                self.mesh.shape.name()
            )));
        }
        let moved = (0..mesh.nodes.len())
            .find(|&n| (0..3).any(|k| (mesh.nodes[n][k] - self.mesh.nodes[n][k]).abs() > tol));
        if let Some(n) = moved {
            return Err(err(format!(
                "node {n} is at {:?}, the scene's mesh has it at {:?}: not the same mesh (or a frame written with output.precision = \"single\", whose coordinates are rounded: an initial condition needs \"double\")",
                mesh.nodes[n], self.mesh.nodes[n]
            )));
        }
        if mesh.cells != self.mesh.cells {
            return Err(err(
                "the cells differ from the scene's mesh: not the same mesh".into(),
            ));
        }
        let (d, nc) = (self.dim, self.mesh.num_cells());
        let ng = self.mesh.shape.num_nodes();
        let nb = self.dm.nodes_per_cell - ng;
        let field = |data: &fem::io::vtu::Arrays, key: &str, len: usize| {
            match data.get(key) {
                Some(v) if v.len() == len => Ok(v.clone()),
                Some(v) => Err(err(format!("'{key}' has {} values, {len} expected", v.len()))),
                None => Err(err(format!(
                    "no field '{key}' (the frame needs velocity, pressure and pressure_gradient{}: write it with every field)",
                    if nb > 0 { ", velocity_bubbles" } else { "" }
                ))),
            }
        };
        let vel = field(&point, "velocity", 3 * self.mesh.nodes.len())?;
        let pc = field(&cell, "pressure", nc)?;
        let grad = field(&cell, "pressure_gradient", 3 * nc)?;
        let bubbles = if nb > 0 {
            field(&cell, "velocity_bubbles", 3 * nb * nc)?
        } else {
            Vec::new()
        };
        let mut u = vec![0.0; self.dm.num_dofs()];
        for n in 0..self.mesh.nodes.len() {
            u[n * d..(n + 1) * d].copy_from_slice(&vel[3 * n..3 * n + d]);
        }
        for c in 0..nc {
            for (j, &n) in self.dm.cell_vnodes(c)[ng..].iter().enumerate() {
                let b = &bubbles[3 * (c * nb + j)..];
                u[n * d..(n + 1) * d].copy_from_slice(&b[..d]);
            }
            // the P1 basis of a cell: 1 and (x − centroid)/h (see write_vtu)
            self.cv.reinit(&self.mesh, c)?;
            u[self.dm.pressure_dof(c, 0)] = pc[c];
            for a in 0..d {
                u[self.dm.pressure_dof(c, 1 + a)] = grad[3 * c + a] * self.cv.h;
            }
        }
        Ok(u)
    }

    /// Exact velocity at the nodes and pressure projected, at time t.
    fn exact_state(&mut self, b: &ExactSolution, t: f64) -> Result<Vec<f64>, Error> {
        let mut u = vec![0.0; self.dm.num_dofs()];
        fem::assembly::interpolate_velocity(&self.dm, |x| b.velocity(x, t), &mut u);
        fem::assembly::project_pressure(
            &self.mesh,
            &self.dm,
            &mut self.cv,
            |x| b.pressure(x, t),
            &mut u,
        )?;
        Ok(u)
    }

    fn velocity_value(&self, b: &Bc, x: [f64; 3], t: f64) -> [f64; 3] {
        match &b.value {
            Value::Name(n) if n == "exact" => self.exact.expect("validated").velocity(x, t),
            Value::Vector(c) => [c[0], c[1], *c.get(2).unwrap_or(&0.0)],
            Value::Profile(p) => profile_velocity(p, b.womersley.as_ref(), x, t, self.dim),
            _ => [0.0; 3],
        }
    }

    /// Essential conditions at time t.
    fn constraints(&self, t: f64) -> Result<Constraints, Error> {
        let mut cons = Constraints::new(self.dim);
        // the coupler's wall velocity first: it holds over the scene's values there (the
        // first prescription of a direction at a node wins)
        for &(node, v) in &self.wall {
            cons.vector(node, v);
        }
        // normal components next (they hold where a node is also on a velocity region)
        for b in self.bcs.iter().filter(|b| b.kind == BcType::NormalVelocity) {
            let vn = if let Value::Number(v) = b.value {
                v
            } else {
                0.0
            };
            for (node, n) in nodal_normals(&self.mesh, &self.dm, &b.facets)? {
                cons.normal(node, n, vn);
            }
        }
        for b in self
            .bcs
            .iter()
            .filter(|b| b.kind == BcType::TangentialVelocity)
        {
            for (node, n) in nodal_normals(&self.mesh, &self.dm, &b.facets)? {
                let v = self.velocity_value(b, self.dm.vnode_coords[node], t);
                cons.tangential(node, n, v);
            }
        }
        for b in self.bcs.iter().filter(|b| b.kind == BcType::Velocity) {
            for node in facet_vnodes(&self.dm, &b.facets) {
                let v = self.velocity_value(b, self.dm.vnode_coords[node], t);
                match &b.components {
                    Some(comps) => comps.iter().for_each(|&c| cons.component(node, c, v[c])),
                    None => cons.vector(node, v),
                }
            }
        }
        if let Some((c, centroid)) = self.fix_pressure {
            // the constant coefficient is the value at the centroid
            let p = self.exact.map_or(0.0, |b| b.pressure(centroid, t));
            cons.dof(self.dm.pressure_dof(c, 0), p);
        }
        Ok(cons)
    }

    /// Residual R(u) at time t (and the Jacobian into `self.matrix` if `jacobian`).
    fn assemble(
        &mut self,
        t: f64,
        c0: f64,
        hist: &[f64],
        jacobian: bool,
        r: &mut [f64],
    ) -> Result<(), Error> {
        self.assemble_with(t, c0, hist, jacobian, false, r)
    }

    fn assemble_with(
        &mut self,
        t: f64,
        c0: f64,
        hist: &[f64],
        jacobian: bool,
        symmetric_only: bool,
        r: &mut [f64],
    ) -> Result<(), Error> {
        let start = Instant::now();
        r.fill(0.0);
        if jacobian {
            self.matrix.clear();
        }
        let amp = (self.body_force_omega * t).cos();
        let bf = self.body_force.map(|v| v * amp);
        let body = move |_: [f64; 3]| bf;
        let params = Params {
            rho: self.rho,
            viscosity: self.params_visc,
            c0,
            full_newton_viscosity: self.viscosity_tangent == ViscosityTangent::Newton,
            jacobian,
            symmetric_only,
            body_force: &body,
        };
        let d = self.dim;
        let nvd = self.dm.nodes_per_cell * d;
        let nq = self.cv.nq();
        let volume_rate = self.volume_rate();
        let volume_rate = volume_rate.as_deref();
        let dm = &self.dm;
        let grid = &self.grid;
        let ext = (!self.extrapolated.is_empty()).then_some(self.extrapolated.as_slice());
        let added = &self.added_eta;
        // each thread gets its own gather buffers
        let make_kernel = || {
            let (mut lh, mut lg, mut le) = (vec![0.0; nvd], vec![0.0; nvd], vec![0.0; nvd]);
            let params = &params;
            move |cv: &CellValues, l: &mut fem::assembly::Local| {
                for (i, &n) in dm.cell_vnodes(cv.cell).iter().enumerate() {
                    for c in 0..d {
                        lh[i * d + c] = hist[n * d + c];
                        lg[i * d + c] = grid[n * d + c];
                        if let Some(e) = ext {
                            le[i * d + c] = e[n * d + c];
                        }
                    }
                }
                let rate = volume_rate.map(|r| &r[cv.cell * nq..(cv.cell + 1) * nq]);
                let eta_a = added.get(cv.cell).copied().unwrap_or(0.0);
                element(
                    params,
                    cv,
                    &lh,
                    &lg,
                    rate,
                    ext.map(|_| le.as_slice()),
                    eta_a,
                    l,
                )
            }
        };
        if jacobian {
            assemble_cached(
                &self.cache,
                dm,
                &self.u,
                Some(&mut self.matrix),
                r,
                make_kernel(),
            )?;
        } else {
            fem::assembly::assemble_residual_parallel(
                &self.cache,
                dm,
                &self.u,
                r,
                self.threads,
                make_kernel,
            )?;
        }
        // (the backflow term is not symmetric: left out of the symmetric matrix)
        self.boundary_terms(t, r, jacobian, jacobian && !symmetric_only)?;
        for (r, l) in r.iter_mut().zip(&self.load) {
            *r -= l;
        }
        self.assembly_s += start.elapsed().as_secs_f64();
        if let Some(k) = r.iter().position(|v| !v.is_finite()) {
            return Err(Error::new(format!(
                "residual is not finite at DOF {k} (t = {t})"
            )));
        }
        Ok(())
    }

    /// Advance to `t + dt`: [`begin_step`](Self::begin_step), [`solve`](Self::solve),
    /// [`commit`](Self::commit). Returns the Newton iterations used.
    pub fn step(&mut self, dt: f64) -> Result<usize, Error> {
        self.begin_step(self.t + dt, dt)?;
        let its = self.solve()?;
        self.commit();
        Ok(its)
    }

    /// `N_i = ∫_Γ φ_i n dΓ` of outlet `k` at its velocity DOFs (node-major, `dim` per
    /// node, in the order of its nodes), on the current mesh: `Q = N·u`.
    fn outlet_normals(&mut self, k: usize) -> Result<(Vec<usize>, Vec<f64>), Error> {
        let d = self.dim;
        let o = &self.outlets[k];
        let dofs: Vec<usize> = o
            .nodes
            .iter()
            .flat_map(|&n| (0..d).map(move |c| n * d + c))
            .collect();
        let index: std::collections::HashMap<usize, usize> =
            dofs.iter().enumerate().map(|(i, &g)| (g, i)).collect();
        let mut n = vec![0.0; dofs.len()];
        for f in &o.facets {
            self.fv.reinit(&self.mesh, f.cell, f.facet)?;
            let vn = self.dm.cell_vnodes(f.cell);
            for q in 0..self.fv.nq() {
                for (i, &node) in vn.iter().enumerate() {
                    let w = self.fv.jxw[q] * self.fv.phi(q, i);
                    if w == 0.0 {
                        continue;
                    }
                    for c in 0..d {
                        if let Some(&j) = index.get(&(node * d + c)) {
                            n[j] += w * self.fv.normals[q][c];
                        }
                    }
                }
            }
        }
        Ok((dofs, n))
    }

    /// `Q = N·u`: an outlet's flow from its [`outlet_normals`](Self::outlet_normals).
    fn outlet_flow(&self, dofs: &[usize], n: &[f64]) -> f64 {
        dofs.iter().zip(n).map(|(&g, v)| v * self.u[g]).sum()
    }

    /// The Windkessel outlets: `P(Q) ∫ w·n dΓ` into `r` (the traction `−P n`, `P = (R_p +
    /// a) Q + b` by this step's discrete ODE), and with `jacobian` its derivative
    /// `(R_p + a) N Nᵀ` into the matrix.
    fn outlet_terms(&mut self, r: &mut [f64], jacobian: bool) -> Result<(), Error> {
        for k in 0..self.outlets.len() {
            let (dofs, n) = self.outlet_normals(k)?;
            let o = &self.outlets[k];
            let alpha = o.spec.proximal_resistance + o.a;
            let q = self.outlet_flow(&dofs, &n);
            let p = alpha * q + o.b;
            for (&g, v) in dofs.iter().zip(&n) {
                r[g] += p * v;
            }
            if jacobian {
                let m = dofs.len();
                let mut ke = vec![0.0; m * m];
                for i in 0..m {
                    for j in 0..m {
                        ke[i * m + j] = alpha * n[i] * n[j];
                    }
                }
                self.matrix.add_element(&dofs, &ke);
            }
        }
        Ok(())
    }

    /// The regions of the Windkessel outlets.
    pub fn windkessel_regions(&self) -> Vec<String> {
        self.outlets.iter().map(|o| o.spec.region.clone()).collect()
    }

    /// Each Windkessel outlet's flow `Q`, pressure `P = R_p Q + P_c`, capacitor pressure
    /// `P_c` and stored volume `C P_c` at the last commit (`region, [Q, P, P_c, C P_c]`).
    pub fn windkessels(&mut self) -> Result<Vec<(String, [f64; 4])>, Error> {
        let mut out = Vec::new();
        for k in 0..self.outlets.len() {
            let (dofs, n) = self.outlet_normals(k)?;
            let q = self.outlet_flow(&dofs, &n);
            let o = &self.outlets[k];
            let w = &o.spec;
            out.push((
                w.region.clone(),
                [
                    q,
                    w.proximal_resistance * q + o.pc,
                    o.pc,
                    w.capacitance * o.pc,
                ],
            ));
        }
        Ok(out)
    }

    /// The applied boundary terms at time t into `r` — the tractions `−∫ w·s dΓ`, the
    /// backflow stabilization and the Windkessel outlets — and the derivatives of the
    /// outlets (`outlet_jacobian`) and of the backflow term (`backflow_jacobian`) into
    /// the matrix.
    fn boundary_terms(
        &mut self,
        t: f64,
        r: &mut [f64],
        outlet_jacobian: bool,
        backflow_jacobian: bool,
    ) -> Result<(), Error> {
        for b in self.bcs.iter().filter(|b| b.kind == BcType::Traction) {
            let value = b.value.clone();
            assemble_facets(
                &self.mesh,
                &self.dm,
                &mut self.fv,
                &b.facets,
                &self.u,
                None,
                r,
                |fv, l| {
                    for q in 0..fv.nq() {
                        let s = match &value {
                            Value::Vector(v) => [v[0], v[1], *v.get(2).unwrap_or(&0.0)],
                            Value::Profile(p) => {
                                let pr = p.pressure.unwrap_or(0.0) * p.amplitude(t);
                                fv.normals[q].map(|n| -pr * n)
                            }
                            _ => [0.0; 3],
                        };
                        for i in 0..fv.tab().nv {
                            let w = fv.jxw[q] * fv.phi(q, i);
                            for c in 0..fv.dim {
                                l.re[i * fv.dim + c] -= w * s[c];
                            }
                        }
                    }
                },
            )?;
        }
        self.backflow_terms(r, backflow_jacobian)?;
        self.outlet_terms(r, outlet_jacobian)
    }

    /// The backflow stabilization ([`crate::kernel::backflow_facet`]) into `r`, and with
    /// `jacobian` its derivative into the matrix.
    fn backflow_terms(&mut self, r: &mut [f64], jacobian: bool) -> Result<(), Error> {
        let Some((beta_rho, facets)) = &self.backflow else {
            return Ok(());
        };
        let beta_rho = *beta_rho;
        // the semi-implicit step's v* at the cell's velocity nodes (`l.state`'s layout)
        let (dm, d) = (&self.dm, self.dim);
        let ext = (!self.extrapolated.is_empty()).then_some(self.extrapolated.as_slice());
        let mut local = vec![0.0; dm.nodes_per_cell * d];
        assemble_facets(
            &self.mesh,
            dm,
            &mut self.fv,
            facets,
            &self.u,
            jacobian.then_some(&mut self.matrix),
            r,
            |fv, l| {
                let convective = ext.map(|e| {
                    for (i, &n) in dm.cell_vnodes(fv.cell).iter().enumerate() {
                        local[i * d..i * d + d].copy_from_slice(&e[n * d..n * d + d]);
                    }
                    &local[..]
                });
                crate::kernel::backflow_facet(beta_rho, fv, convective, jacobian, l)
            },
        )
    }

    /// The time-derivative coefficient `c₀` and the history term of the scheme for a
    /// step of length `dt` from the committed solutions.
    fn time_terms(&self, dt: f64) -> (f64, Vec<f64>) {
        let nv = self.dm.num_velocity_dofs();
        let euler = || (1.0 / dt, self.u_n[..nv].iter().map(|v| -v / dt).collect());
        match self.scheme {
            TimeScheme::Steady => (0.0, vec![0.0; nv]),
            TimeScheme::BackwardEuler => euler(),
            TimeScheme::Bdf2 if self.steps_done == 0 && self.exact.is_none() => euler(),
            TimeScheme::Bdf2 => (
                1.5 / dt,
                (0..nv)
                    .map(|i| -(4.0 * self.u_n[i] - self.u_nm1[i]) / (2.0 * dt))
                    .collect(),
            ),
        }
    }

    /// Begin the step from the committed state to time `t` (`dt` after it): the scheme's
    /// history, the predictor (quadratic extrapolation from three steps, linear from two)
    /// and the essential conditions at `t`. Nothing is committed until
    /// [`commit`](Self::commit); [`rollback`](Self::rollback) returns to the predictor.
    pub fn begin_step(&mut self, t: f64, dt: f64) -> Result<(), Error> {
        if !(dt > 0.0) || !t.is_finite() {
            return Err(Error::new(format!(
                "step {}: time step {dt} to t = {t} (must be positive and finite)",
                self.steps_done + 1
            )));
        }
        let (c0, hist) = self.time_terms(dt);
        self.kept = false;
        self.last_dt = dt;
        // a mesh that has moved and gets no motion for this step stays where it is: its
        // grid velocity is that of standing still at xⁿ (zero for backward Euler), so
        // that it matches the conservative continuity's volume rate
        if self.moving && !self.moved_this_step {
            let x_n = self.x_n.clone();
            self.set_grid_velocity(&x_n, dt);
        }
        // the outlets' discrete ODE C δₜP_c = Q − (P_c − P_d)/R_d by the step's scheme,
        // solved for P_c = a Q + b
        let bdf2 =
            self.scheme == TimeScheme::Bdf2 && (self.steps_done >= 1 || self.exact.is_some());
        for o in &mut self.outlets {
            let w = &o.spec;
            let h = if c0 == 0.0 {
                0.0
            } else if bdf2 {
                -(4.0 * o.pc - o.pc_prev) / (2.0 * dt)
            } else {
                -o.pc / dt
            };
            o.a = 1.0 / (w.capacitance * c0 + 1.0 / w.distal_resistance);
            o.b = o.a * (w.distal_pressure / w.distal_resistance - w.capacitance * h);
        }
        if self.scheme != TimeScheme::Steady {
            if self.steps_done >= 2 {
                for i in 0..self.u.len() {
                    self.u[i] = 3.0 * self.u_n[i] - 3.0 * self.u_nm1[i] + self.u_nm2[i];
                }
            } else if self.steps_done == 1 {
                for i in 0..self.u.len() {
                    self.u[i] = 2.0 * self.u_n[i] - self.u_nm1[i];
                }
            }
        }
        if self.convection == Convection::Extrapolated {
            // v* = 2vⁿ − vⁿ⁻¹ where BDF2 has its history (the outlets' `bdf2`), vⁿ
            // (backward Euler)
            let nv = self.dm.num_velocity_dofs();
            self.extrapolated = (0..nv)
                .map(|i| match bdf2 {
                    true => 2.0 * self.u_n[i] - self.u_nm1[i],
                    false => self.u_n[i],
                })
                .collect();
        }
        let cons = self.constraints(t)?;
        cons.set_values(&self.dm, &mut self.u);
        self.last_c0 = c0;
        self.last_hist.clone_from(&hist);
        self.last_t = t;
        // symmetric corrections need Cartesian constraints (symmetric elimination)
        if self.use_symmetric && !cons.is_cartesian() {
            self.refuse_iterative("normal or tangential velocity constraints")?;
            self.use_symmetric = false;
        }
        self.current = Some(Step {
            t,
            c0,
            hist,
            cons,
            start: self.u.clone(),
            motion_start: None,
            restore: false,
            last: None,
        });
        Ok(())
    }

    /// Newton from the current iterate to the step's solution (eq. 11–14). Returns the
    /// iterations used; the iterate stays uncommitted.
    pub fn solve(&mut self) -> Result<usize, Error> {
        self.restore_motion()?;
        let Some(step) = self.current.take() else {
            return Err(Error::new("solve: no step begun (begin_step first)"));
        };
        let result = self.newton(&step);
        let mut step = step;
        step.last = result.is_ok().then(|| self.u.clone());
        self.current = Some(step);
        result
    }

    /// Newton iterations of one step.
    fn newton(&mut self, step: &Step) -> Result<usize, Error> {
        let Step {
            t, c0, hist, cons, ..
        } = step;
        let (t, c0) = (*t, *c0);
        let n = self.u.len();
        let mut r = vec![0.0; n];
        let mut history = Vec::new();
        let mut reference = 0.0f64;
        if self.use_symmetric && (self.ldlt_c0 != c0 || !self.params_visc.is_newtonian()) {
            self.factor_symmetric(t, c0, hist, cons)?;
        }
        let mut need_jacobian =
            !self.use_symmetric && (!self.factored || !self.newton.reuse_factorization);
        let mut prev_norm = f64::INFINITY;
        let mut rebuilt = false;
        let mut du = vec![0.0; n];
        // one unit for the norms: the continuity rows ∫ q div v weighted by η0/h into
        // the momentum rows' force units, the pressure by h/η0 into velocity units, so
        // that the tests do not depend on the units of the scene (tested: the same
        // iterations for density, viscosity and pressure scaled by 1e-9 … 1e9)
        let weight = self.row_weight();
        let constrained = cons.row_mask(&self.dm);
        // GMRES on the current Jacobian needs it assembled every iteration
        let gmres = self.newton.gmres;
        for it in 0..=self.newton.max_iterations {
            let gmres_operator = gmres.is_some() && !self.use_symmetric && self.factored;
            self.residual(t, c0, hist, cons, need_jacobian || gmres_operator, &mut r)?;
            let mut norm = weighted_norm(&r, weight);
            history.push(norm);
            self.last_residuals = [history[0], norm];
            if it == 0 {
                reference = norm;
            }
            // the round-off of the assembled residual, from the matrix at hand (the
            // Jacobian or the symmetric part: the size of the terms that cancel)
            let floor =
                self.matrix
                    .residual_floor(&self.u, |i| if constrained[i] { 0.0 } else { weight(i) });
            let tolerance = self
                .newton
                .atol
                .max(self.newton.rtol * reference)
                .max(floor);
            if norm <= tolerance || norm == 0.0 {
                self.newton_iterations += it;
                return Ok(it);
            }
            let mut backtracked = false;
            if it > 0 && norm >= prev_norm {
                norm = self.backtrack(step, &du, prev_norm, &mut r)?;
                self.last_residuals[1] = norm;
                backtracked = true;
            }
            // the iterative symmetric corrections factor nothing: on slow contraction
            // their matrix and preconditioner are rebuilt at the current state (a moved
            // mesh, a changed viscosity), once a step
            let iterative = self.use_symmetric && self.newton.iterative.is_some();
            let slow = it > 0 && norm > self.newton.reuse_ratio * prev_norm;
            if iterative && slow && !rebuilt {
                self.factor_symmetric(t, c0, hist, cons)?;
                rebuilt = true;
            }
            if slow && !iterative {
                // slow contraction: the symmetric corrections give way to the Jacobian,
                // a stale Jacobian is refactored
                self.use_symmetric = false;
                if !need_jacobian {
                    need_jacobian = true;
                    self.residual(t, c0, hist, cons, true, &mut r)?;
                }
            } else if backtracked && gmres_operator {
                // GMRES's operator is the Jacobian at the backtracked state
                self.residual(t, c0, hist, cons, true, &mut r)?;
            }
            prev_norm = norm;
            du.copy_from_slice(&r);
            if self.use_symmetric {
                self.symmetric_correction(&mut du)?;
            } else {
                // a Jacobian assembled this iteration: for the refactorization, or as
                // GMRES's operator; a GMRES that fails or breaks down gives way to the
                // refactorization
                let krylov = gmres.filter(|_| self.factored && !need_jacobian);
                let fresh = need_jacobian || krylov.is_some();
                if fresh {
                    cons.apply_matrix(&self.dm, &mut self.matrix);
                }
                let solved = krylov.is_some_and(|(rtol, max)| {
                    self.gmres_correction(&mut du, rtol, max).unwrap_or(false)
                });
                if !solved {
                    if fresh {
                        self.lu.factor(&self.matrix)?;
                        if gmres.is_some() {
                            self.lu_values.clone_from(&self.matrix.values);
                        }
                        self.factored = true;
                        self.kept = false;
                        need_jacobian = false;
                    }
                    du.copy_from_slice(&r);
                    self.lu.solve_in_place(&mut du)?;
                }
            }
            for i in 0..n {
                self.u[i] += du[i];
            }
            // converged on the update: the correction is below utol of the state
            let state = |i: usize| 1.0 / weight(i);
            let (dnorm, unorm) = (weighted_norm(&du, state), weighted_norm(&self.u, state));
            if it > 0 && dnorm <= self.newton.utol * unorm {
                self.newton_iterations += it + 1;
                return Ok(it + 1);
            }
        }
        Err(Error::new(format!(
            "step {} (t = {t}): Newton did not converge in {} iterations; residual history {}",
            self.steps_done + 1,
            self.newton.max_iterations,
            fmt_history(&history)
        )))
    }

    /// The weight of row `i` in Newton's norms: 1 for the momentum rows, η/h for the
    /// continuity rows (force units).
    fn row_weight(&self) -> impl Fn(usize) -> f64 + Copy + use<> {
        let (nv, wp) = (self.dm.num_velocity_dofs(), self.continuity_weight);
        move |i: usize| if i < nv { 1.0 } else { wp }
    }

    /// A Jacobian correction by GMRES ([`fem::krylov::fgmres`]): `du` holds the
    /// constrained right-hand side and becomes the correction; the constrained matrix
    /// just assembled is the operator, the last LU the preconditioner. False when GMRES
    /// did not reach `rtol` in `max` iterations (the caller refactorizes).
    fn gmres_correction(&mut self, du: &mut [f64], rtol: f64, max: usize) -> Result<bool, Error> {
        // the system weighted as Newton's norms weigh it (continuity rows by η/h), so
        // that GMRES's tolerance does not depend on the units: (W A) du = W b, with the
        // preconditioner A⁻¹ W⁻¹
        let w = self.row_weight();
        let b: Vec<f64> = du.iter().enumerate().map(|(i, v)| w(i) * v).collect();
        let (matrix, lu) = (&self.matrix, &mut self.lu);
        let o = fem::krylov::fgmres(
            |x, y| {
                matrix.mul_vec(x, y);
                for (i, yi) in y.iter_mut().enumerate() {
                    *yi *= w(i);
                }
                Ok(())
            },
            |v| {
                for (i, vi) in v.iter_mut().enumerate() {
                    *vi /= w(i);
                }
                lu.solve_in_place(v)
            },
            &b,
            du,
            rtol,
            max,
        )?;
        self.krylov_iterations += o.iterations;
        // (unconverged, the direct solve follows: the normal signal to refactorize)
        Ok(o.converged)
    }

    /// `newton.linear = "iterative"` solves the symmetric corrections only: where `what`
    /// needs the Jacobian's LU instead, one error that says so (not a silent LU).
    fn refuse_iterative(&self, what: &str) -> Result<(), Error> {
        if self.newton.iterative.is_none() {
            return Ok(());
        }
        Err(Error::new(format!(
            "fluid.newton.linear = \"iterative\" solves the symmetric corrections, and {what} \
             need the Jacobian's LU: use fluid.newton.linear = \"direct\" (or \"gmres\")"
        )))
    }

    /// The symmetric correction: `du` in, the LDLᵀ's or the iterative solve's answer out.
    /// An iterative solve that does not reach its tolerance leaves its best correction
    /// (Newton's contraction check decides what follows: a rebuild at the current state,
    /// then the iteration limit).
    fn symmetric_correction(&mut self, du: &mut [f64]) -> Result<(), Error> {
        let Some((rtol, max)) = self.newton.iterative else {
            return self
                .ldlt
                .as_mut()
                .expect("symmetric factorization")
                .solve_in_place(du);
        };
        let w = self.row_weight();
        let prec = self.saddle.as_mut().expect("block preconditioner");
        let o = fem::saddle::solve(&self.matrix, prec, w, du, rtol, max)?;
        self.krylov_iterations += o.iterations;
        self.count_unconverged(&o, rtol, max);
        Ok(())
    }

    /// An iterative correction that stopped short of its tolerance (at its iteration
    /// limit, or a breakdown) is counted (the summary's `gmres_unconverged`), and the
    /// first one said on stderr.
    fn count_unconverged(&mut self, o: &fem::krylov::Outcome, rtol: f64, max: usize) {
        if o.converged {
            return;
        }
        if self.krylov_unconverged == 0 {
            eprintln!(
                "[fluid] warning: in the step from t = {:.4e}: GMRES stopped after {} of fluid.newton.gmres_iterations = {max} with the relative residual {:.2e} (gmres_rtol {rtol:.1e}); Newton goes on with that correction (the summary counts such solves in gmres_unconverged)",
                self.t, o.iterations, o.relative_residual
            );
        }
        self.krylov_unconverged += 1;
    }

    /// The constrained right-hand side `−R(u)` (and the Jacobian if `jacobian`).
    fn residual(
        &mut self,
        t: f64,
        c0: f64,
        hist: &[f64],
        cons: &Constraints,
        jacobian: bool,
        r: &mut [f64],
    ) -> Result<(), Error> {
        self.assemble(t, c0, hist, jacobian, r)?;
        r.iter_mut().for_each(|v| *v = -*v);
        self.constrain_rhs(cons, r);
        Ok(())
    }

    /// The residual grew: backtrack along the last correction `du`, halving, until it is
    /// below `prev_norm` or `max_backtracks` halvings are spent (then go on from the
    /// shortest step; the Jacobian is refreshed by the caller and the step fails at
    /// `max_iterations`). Returns the norm of the residual left in `r`.
    fn backtrack(
        &mut self,
        step: &Step,
        du: &[f64],
        prev_norm: f64,
        r: &mut [f64],
    ) -> Result<f64, Error> {
        let mut lambda = 0.5;
        let mut norm = f64::INFINITY;
        for _ in 0..self.newton.max_backtracks {
            for (u, d) in self.u.iter_mut().zip(du) {
                *u -= lambda * d;
            }
            self.residual(step.t, step.c0, &step.hist, &step.cons, false, r)?;
            norm = self.residual_norm(r);
            if norm < prev_norm {
                break;
            }
            lambda *= 0.5;
        }
        if self.newton.max_backtracks == 0 {
            norm = self.residual_norm(r);
        }
        Ok(norm)
    }

    /// The Newton norm of a residual: momentum rows in force units, the continuity rows
    /// `∫ q div v` times η/h in the same units.
    fn residual_norm(&self, r: &[f64]) -> f64 {
        let (nv, wp) = (self.dm.num_velocity_dofs(), self.continuity_weight);
        weighted_norm(r, |i| if i < nv { 1.0 } else { wp })
    }

    /// Set an external load per DOF (force units, node-blocked velocity DOFs then
    /// pressures; the residual gets `−load`): the interface term of a coupled step, e.g.
    /// `C_fᵀ λ` of the fictitious-domain multiplier. An empty vector removes it.
    pub fn set_load(&mut self, load: Vec<f64>) -> Result<(), Error> {
        if !load.is_empty() && load.len() != self.u.len() {
            return Err(Error::new(format!(
                "set_load: {} values for {} DOFs",
                load.len(),
                self.u.len()
            )));
        }
        if let Some(k) = load.iter().position(|v| !v.is_finite()) {
            return Err(Error::new(format!(
                "set_load: value {} at DOF {k}",
                load[k]
            )));
        }
        self.load = load;
        Ok(())
    }

    /// One Newton iteration of the step begun with the full Jacobian, factored and kept
    /// for [`response`](Self::response) (the multiplier solve goes one iteration at a
    /// time). Returns the norm of the constrained residual before the update.
    pub fn newton_iteration(&mut self) -> Result<f64, Error> {
        let Some(step) = self.current.take() else {
            return Err(Error::new(
                "newton_iteration: no step begun (begin_step first)",
            ));
        };
        let result = self.full_newton_iteration(&step);
        self.current = Some(step);
        result
    }

    /// The constrained Jacobian (in `self.matrix`) and right-hand side `−R` at the
    /// current iterate, with Newton's norms of the residual; the plain norm.
    fn linearize(&mut self, step: &Step) -> Result<(Vec<f64>, f64), Error> {
        self.refuse_iterative("the Jacobian iterations of a fictitious-domain coupling")?;
        let mut r = vec![0.0; self.u.len()];
        self.assemble(step.t, step.c0, &step.hist, true, &mut r)?;
        r.iter_mut().for_each(|v| *v = -*v);
        step.cons.apply_rhs(&self.dm, &mut r, &self.u);
        let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        // Newton's own measures (see `newton`): the weighted norm and its round-off floor
        let weight = self.row_weight();
        let constrained = step.cons.row_mask(&self.dm);
        let floor =
            self.matrix
                .residual_floor(&self.u, |i| if constrained[i] { 0.0 } else { weight(i) });
        self.iteration_norms = [weighted_norm(&r, weight), floor];
        step.cons.apply_matrix(&self.dm, &mut self.matrix);
        Ok((r, norm))
    }

    /// A Newton iteration that stops short of the update where the residual already
    /// meets the tolerances ([`newton_converged`](Self::newton_converged) with
    /// `reference`) and a Jacobian of this step is factored: the coupled step's
    /// convergence test costs no factorization. The plain norm and whether it updated.
    pub fn newton_iteration_unless_converged(
        &mut self,
        reference: f64,
    ) -> Result<(f64, bool), Error> {
        let Some(step) = self.current.take() else {
            return Err(Error::new(
                "newton_iteration: no step begun (begin_step first)",
            ));
        };
        let result = self.linearize(&step).and_then(|(mut r, norm)| {
            if self.kept && self.newton_converged(reference).0 {
                return Ok((norm, false));
            }
            self.solve_update(&mut r)?;
            Ok((norm, true))
        });
        self.current = Some(step);
        result
    }

    /// Factor the Jacobian just linearized, solve for the correction `r` and update.
    fn solve_update(&mut self, r: &mut [f64]) -> Result<(), Error> {
        self.lu.factor(&self.matrix)?;
        self.factored = true;
        self.kept = true;
        self.lu.solve_in_place(r)?;
        for (u, d) in self.u.iter_mut().zip(r.iter()) {
            *u += d;
        }
        self.newton_iterations += 1;
        Ok(())
    }

    fn full_newton_iteration(&mut self, step: &Step) -> Result<f64, Error> {
        let (mut r, norm) = self.linearize(step)?;
        self.solve_update(&mut r)?;
        Ok(norm)
    }

    /// The linear system of a Newton iteration at the current iterate without solving
    /// it: the constrained Jacobian and right-hand side `−R` (constrained rows: the
    /// conditions' residuals), as [`newton_iteration`](Self::newton_iteration) factors
    /// and solves them — for a monolithic assembly of the fluid with other unknowns (the
    /// fictitious-domain tests). [`newton_converged`](Self::newton_converged) then
    /// judges this residual.
    pub fn linearization(&mut self) -> Result<(&fem::sparse::SparseMatrix, Vec<f64>), Error> {
        let Some(step) = self.current.take() else {
            return Err(Error::new(
                "linearization: no step begun (begin_step first)",
            ));
        };
        let result = self.linearize(&step);
        self.current = Some(step);
        Ok((&self.matrix, result?.0))
    }

    /// A load `b` per DOF as the constrained system takes it (rows of the conditions
    /// zero, rotated rows projected): the column of a coupling term `C_fᵀ` in the
    /// monolithic system of [`linearization`](Self::linearization).
    pub fn constrained_load(&self, b: &[f64]) -> Result<Vec<f64>, Error> {
        let step = self
            .current
            .as_ref()
            .ok_or_else(|| Error::new("constrained_load: no step begun"))?;
        let x = step.cons.response_rhs(&self.dm, b, &self.u)?;
        let zero = step
            .cons
            .response_rhs(&self.dm, &vec![0.0; b.len()], &self.u)?;
        Ok(x.iter().zip(&zero).map(|(a, z)| a - z).collect())
    }

    /// Whether the residual before the last [`newton_iteration`](Self::newton_iteration)
    /// meets the scene's Newton tolerances as [`solve`](Self::solve) measures them (the
    /// weighted norm against `atol`, `rtol` times `reference` — the step's first such
    /// norm — and the round-off floor of the assembled terms); that norm.
    pub fn newton_converged(&self, reference: f64) -> (bool, f64) {
        let [norm, floor] = self.iteration_norms;
        let tolerance = self
            .newton
            .atol
            .max(self.newton.rtol * reference)
            .max(floor);
        (norm <= tolerance || norm == 0.0, norm)
    }

    /// The response of the state to a load `b` per DOF (a multiplier direction
    /// `C_fᵀ dλ`): `K⁻¹ b` with the Jacobian of the last
    /// [`newton_iteration`](Self::newton_iteration), the essential conditions held.
    pub fn response(&mut self, b: &[f64]) -> Result<Vec<f64>, Error> {
        let (Some(step), true) = (&self.current, self.kept) else {
            return Err(Error::new(
                "response: no Jacobian factored in this step (newton_iteration first)",
            ));
        };
        let mut x = step.cons.response_rhs(&self.dm, b, &self.u)?;
        self.lu.solve_in_place(&mut x)?;
        Ok(x)
    }

    /// [`response`](Self::response) to several loads at once ([`fem::linsolve::Lu::solve_columns_in_place`]:
    /// one pass through the factors for all of them with the partial-pivoting LU, one per
    /// load with the restricted one).
    pub fn responses(&mut self, loads: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, Error> {
        let (Some(step), true) = (&self.current, self.kept) else {
            return Err(Error::new(
                "response: no Jacobian factored in this step (newton_iteration first)",
            ));
        };
        let n = self.u.len();
        let mut x = Vec::with_capacity(n * loads.len());
        for b in loads {
            x.extend(step.cons.response_rhs(&self.dm, b, &self.u)?);
        }
        self.lu.solve_columns_in_place(&mut x, loads.len())?;
        Ok(x.chunks(n).map(<[f64]>::to_vec).collect())
    }

    /// The committed state into a checkpoint (`wire::checkpoint`): the solutions of the
    /// time scheme's history, the mesh positions and cell measures of the moving mesh,
    /// the outlets' capacitor pressures, the wall velocities set, and the matrix the
    /// kept factorization was computed from with the flags that say which it is — so
    /// that [`restore_state`](Self::restore_state) continues with the same iterates to
    /// the last bit (modified Newton goes on using that factorization; with GMRES, whose
    /// operator is the Jacobian assembled last, the LU's own matrix is kept beside it).
    pub fn save_state(&self, c: &mut wire::checkpoint::Checkpoint) -> Result<(), Error> {
        if self.current.is_some() {
            return Err(Error::new("checkpoint: a step is begun and not committed"));
        }
        let flat = |x: &[[f64; 3]]| x.iter().flatten().copied().collect::<Vec<f64>>();
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        for (name, v) in [
            ("u", &self.u),
            ("u_n", &self.u_n),
            ("u_nm1", &self.u_nm1),
            ("u_nm2", &self.u_nm2),
            ("grid", &self.grid),
            ("jxw_n", &self.jxw_n),
            ("jxw_prev", &self.jxw_prev),
            ("matrix", &self.matrix.values),
            ("lu_matrix", &self.lu_values),
        ] {
            c.put(name, v);
        }
        c.put("x_n", &flat(&self.x_n));
        c.put("x_prev", &flat(&self.x_prev));
        c.put(
            "outlets",
            &self
                .outlets
                .iter()
                .flat_map(|o| [o.pc, o.pc_prev])
                .collect::<Vec<_>>(),
        );
        c.put(
            "wall",
            &self
                .wall
                .iter()
                .flat_map(|(n, v)| [*n as f64, v[0], v[1], v[2]])
                .collect::<Vec<_>>(),
        );
        c.put(
            "ldlt_signs",
            &self
                .ldlt_signs
                .iter()
                .map(|&s| s as f64)
                .collect::<Vec<_>>(),
        );
        c.put(
            "scalars",
            &[
                self.t,
                self.steps_done as f64,
                flag(self.moving),
                flag(self.use_symmetric),
                flag(self.factored),
                self.ldlt_c0,
                self.newton_iterations as f64,
                self.krylov_iterations as f64,
            ],
        );
        // the counts the summary gives over the whole run (the times are of the
        // continued steps only)
        let st = self.saddle_stats();
        c.put(
            "krylov_counts",
            &[
                self.krylov_unconverged as f64,
                st.velocity_iterations as f64,
                st.pressure_solves as f64,
            ],
        );
        Ok(())
    }

    /// Continue from the state [`save_state`](Self::save_state) wrote (before the first
    /// step begun): the mesh placed, the kept factorization computed again from its
    /// matrix.
    pub fn restore_state(&mut self, c: &wire::checkpoint::Checkpoint) -> Result<(), Error> {
        let n = self.u.len();
        for (name, v) in [
            ("u", &mut self.u),
            ("u_n", &mut self.u_n),
            ("u_nm1", &mut self.u_nm1),
            ("u_nm2", &mut self.u_nm2),
            ("grid", &mut self.grid),
            ("matrix", &mut self.matrix.values),
        ] {
            c.get_into(name, v)?;
        }
        debug_assert_eq!(n, self.u.len());
        let nodes = |name: &str| -> Result<Vec<[f64; 3]>, Error> {
            let v = c.get(name, Some(3 * self.mesh.nodes.len()))?;
            Ok(v.chunks(3).map(|x| [x[0], x[1], x[2]]).collect())
        };
        let (x_n, x_prev) = (nodes("x_n")?, nodes("x_prev")?);
        let s = c.get("scalars", Some(8))?;
        let (t, steps_done, moving, symmetric, factored, ldlt_c0) = (
            s[0],
            s[1] as usize,
            s[2] != 0.0,
            s[3] != 0.0,
            s[4] != 0.0,
            s[5],
        );
        let outlets = c.get("outlets", Some(2 * self.outlets.len()))?;
        for (o, p) in self.outlets.iter_mut().zip(outlets.chunks(2)) {
            (o.pc, o.pc_prev) = (p[0], p[1]);
        }
        let wall = c.get("wall", None)?;
        let nv = self.dm.num_velocity_dofs() / self.dim;
        if wall.len() % 4 != 0 || wall.chunks(4).any(|w| w[0] as usize >= nv) {
            return Err(Error::new(
                "the checkpoint's wall velocities do not fit this mesh's velocity nodes",
            ));
        }
        self.wall = wall
            .chunks(4)
            .map(|w| (w[0] as usize, [w[1], w[2], w[3]]))
            .collect();
        let cells: usize = self.cache.cells.iter().map(|cv| cv.jxw.len()).sum();
        for (name, v) in [("jxw_n", &mut self.jxw_n), ("jxw_prev", &mut self.jxw_prev)] {
            let w = c.get(name, None)?;
            if !w.is_empty() && w.len() != cells {
                return Err(Error::new(format!(
                    "the checkpoint's '{name}' has {} values, this mesh {cells} quadrature points",
                    w.len()
                )));
            }
            *v = w.to_vec();
        }
        self.place_nodes(&x_n)?;
        self.x_n = x_n;
        self.x_prev = x_prev;
        self.t = t;
        self.steps_done = steps_done;
        self.moving = moving;
        self.moved_this_step = false;
        self.newton_iterations = s[6] as usize;
        self.krylov_iterations = s[7] as usize;
        // (absent from a checkpoint written before the counts were kept); the
        // preconditioner is built again from the restored state
        self.saddle = None;
        if c.arrays.contains_key("krylov_counts") {
            let k = c.get("krylov_counts", Some(3))?;
            self.krylov_unconverged = k[0] as usize;
            self.saddle_stats = fem::saddle::SaddleStats {
                velocity_iterations: k[1] as usize,
                pressure_solves: k[2] as usize,
                ..Default::default()
            };
        }
        self.use_symmetric = symmetric;
        self.ldlt_signs = c
            .get("ldlt_signs", None)?
            .iter()
            .map(|&v| v as i8)
            .collect();
        // the factorization modified Newton goes on using, from its matrix
        self.factored = false;
        self.ldlt_c0 = f64::NAN;
        let lu_values = c.get("lu_matrix", None)?;
        if factored && lu_values.len() == self.matrix.values.len() {
            let current = std::mem::replace(&mut self.matrix.values, lu_values.to_vec());
            let done = self.lu.factor(&self.matrix);
            self.lu_values = std::mem::replace(&mut self.matrix.values, current);
            done?;
            self.factored = true;
        } else if factored {
            self.lu.factor(&self.matrix)?;
            self.factored = true;
        } else if symmetric && ldlt_c0.is_finite() && self.ldlt_signs.len() == n {
            if let Some(l) = self.ldlt.as_mut() {
                l.factor(&self.matrix, &self.ldlt_signs)?;
                self.ldlt_c0 = ldlt_c0;
            }
        }
        self.kept = false;
        Ok(())
    }

    /// Accept the step's solution: it becomes the state at `t`.
    pub fn commit(&mut self) {
        if let Some(step) = self.current.take() {
            self.finish_step(step.t);
        }
    }

    /// Return to the start of the step (the predictor, the essential conditions set):
    /// the next [`solve`](Self::solve) solves the step again. The factorizations are
    /// kept (modified Newton reuses them), so the repeated solve reaches the same
    /// solution to the Newton tolerance, not bit for bit.
    pub fn rollback(&mut self) {
        if let Some(step) = self.current.as_mut() {
            self.u.clone_from(&step.start);
            step.restore = step.motion_start.is_some();
        }
        self.kept = false;
    }

    /// [`rollback`](Self::rollback) for a coupling iteration: the repeated solve's
    /// Newton starts from the step's last converged solution if it has one (the
    /// interface data change a little between iterations; the essential conditions of
    /// a new motion are set on it), so it reaches the same solution to the Newton
    /// tolerance, in fewer iterations.
    pub fn rollback_warm(&mut self) {
        self.rollback();
        if let Some(last) = self.current.as_ref().and_then(|s| s.last.as_ref()) {
            self.u.clone_from(last);
        }
    }

    /// Impose the constraints on the right-hand side in the row order of the matrix in
    /// use: natural order for the symmetric elimination, the constrained directions first
    /// for the row-combined Jacobian (same norm for Cartesian constraints).
    fn constrain_rhs(&self, cons: &Constraints, r: &mut [f64]) {
        if self.use_symmetric {
            cons.apply_rhs_symmetric(&self.dm, r, &self.u);
        } else {
            cons.apply_rhs(&self.dm, r, &self.u);
        }
    }

    /// The block preconditioner of the symmetric matrix at hand (`newton.linear =
    /// "iterative"`), in place of its LDLᵀ; `fixed` the constrained rows.
    fn build_saddle(&mut self, c0: f64, fixed: &[bool]) -> Result<(), Error> {
        // (on the mesh of the moment: a moved mesh changes them; timed with the setup)
        let started = Instant::now();
        let (mass, pressure_mass) =
            fem::assembly::mass_diagonals(&self.mesh, &self.dm, &mut self.cv)?;
        if let Some(old) = self.saddle.take() {
            self.saddle_stats += old.stats;
        }
        let mut p = fem::saddle::BlockPreconditioner::new(
            &self.matrix,
            self.dm.num_velocity_dofs(),
            fixed,
            &mass,
            &pressure_mass,
            c0 * self.rho,
            self.params_visc.eta0,
            self.threads,
        )?;
        p.stats.setup_s = started.elapsed().as_secs_f64();
        self.saddle = Some(p);
        Ok(())
    }

    /// The iterative corrections' counters so far (`newton.linear = "iterative"`).
    pub fn saddle_stats(&self) -> fem::saddle::SaddleStats {
        let mut total = self.saddle_stats;
        if let Some(p) = &self.saddle {
            total += p.stats;
        }
        total
    }

    /// Assemble and factor the symmetric part at the current state.
    fn factor_symmetric(
        &mut self,
        t: f64,
        c0: f64,
        hist: &[f64],
        cons: &Constraints,
    ) -> Result<(), Error> {
        let mut r = vec![0.0; self.u.len()];
        self.assemble_with(t, c0, hist, true, true, &mut r)?;
        cons.apply_matrix_symmetric(&self.dm, &mut self.matrix)?;
        // the constrained rows as the symmetric elimination made them
        let mut signs = self.signs.clone();
        let mut fixed = vec![false; signs.len()];
        for d in cons.cartesian_dofs(&self.dm) {
            signs[d] = 1;
            fixed[d] = true;
        }
        match self.newton.iterative {
            Some(_) => self.build_saddle(c0, &fixed)?,
            None => self
                .ldlt
                .as_mut()
                .expect("symmetric factorization")
                .factor(&self.matrix, &signs)?,
        }
        self.ldlt_signs = signs;
        self.ldlt_c0 = c0;
        // the Jacobian LU, if any, no longer matches self.matrix
        self.factored = false;
        Ok(())
    }

    /// Move the mesh nodes to `nodes` at the end of the step (ALE): the grid velocity at
    /// the mesh nodes — the time scheme's derivative of the node positions from those of
    /// the last commit, `(xⁿ⁺¹ − xⁿ)/Δt` (backward Euler) or `(3xⁿ⁺¹ − 4xⁿ + xⁿ⁻¹)/(2Δt)`
    /// (BDF2) — extended isoparametrically to all velocity nodes, enters the convective
    /// velocity `v − v_g` (eq. 39–41); zero for a steady flow. Called again within a step (a coupling
    /// iteration), it replaces the positions of the last call.
    pub fn move_mesh(&mut self, nodes: &[[f64; 3]], dt: f64) -> Result<(), Error> {
        if nodes.len() != self.mesh.nodes.len() {
            return Err(Error::new(format!(
                "move_mesh: {} node positions for {} nodes",
                nodes.len(),
                self.mesh.nodes.len()
            )));
        }
        if let Some(k) = nodes.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
            return Err(Error::new(format!(
                "move_mesh: node {k} at {:?} (positions must be finite)",
                nodes[k]
            )));
        }
        self.set_grid_velocity(nodes, dt);
        self.moved_this_step = true;
        self.place_nodes(nodes)
    }

    /// The grid velocity of a mesh at `nodes` at the step's end: the scheme's derivative
    /// from the positions of the last commits, extended to all velocity nodes; zero for
    /// a steady flow.
    fn set_grid_velocity(&mut self, nodes: &[[f64; 3]], dt: f64) {
        let d = self.dim;
        let mut vg = vec![0.0; nodes.len() * d];
        // a steady flow on a moved mesh: the mesh has no velocity
        if let Some(rate) = self.mesh_rate(dt) {
            for (i, (new, old)) in nodes.iter().zip(&self.x_n).enumerate() {
                for k in 0..d {
                    vg[i * d + k] = rate(new[k], old[k], self.x_prev[i][k]);
                }
            }
            self.moving = true;
        }
        self.dm
            .extend_from_mesh_nodes(&self.mesh, &vg, &mut self.grid);
    }

    /// The time scheme's derivative of a mesh quantity (a node coordinate, a cell's
    /// `|J| w`) from its values at the step's end, at the last commit and one step
    /// before: `(yⁿ⁺¹ − yⁿ)/Δt` (backward Euler, and BDF2's first step) or
    /// `(3yⁿ⁺¹ − 4yⁿ + yⁿ⁻¹)/(2Δt)` (BDF2); none for a steady flow. One formula for the
    /// grid velocity and the volume rate, so that they are the same scheme's.
    fn mesh_rate(&self, dt: f64) -> Option<impl Fn(f64, f64, f64) -> f64> {
        let bdf2 = match self.scheme {
            TimeScheme::Steady => return None,
            TimeScheme::Bdf2 => self.steps_done >= 1,
            TimeScheme::BackwardEuler => false,
        };
        Some(move |new: f64, old: f64, prev: f64| {
            if bdf2 {
                (3.0 * new - 4.0 * old + prev) / (2.0 * dt)
            } else {
                (new - old) / dt
            }
        })
    }

    /// `|J| w` at the quadrature points of every cell of the current mesh (cell-major).
    fn cell_measures(&self) -> Vec<f64> {
        self.cache
            .cells
            .iter()
            .flat_map(|cv| cv.jxw.iter().copied())
            .collect()
    }

    /// The conservative continuity's `δₜJ/J` at the quadrature points of every cell
    /// (cell-major) for the step begun, once the mesh has moved; none otherwise.
    fn volume_rate(&self) -> Option<Vec<f64>> {
        if !self.moving || self.ale_continuity != AleContinuity::Conservative {
            return None;
        }
        let rate = self.mesh_rate(self.last_dt)?;
        let jxw = self.cell_measures();
        Some(
            (0..jxw.len())
                .map(|k| rate(jxw[k], self.jxw_n[k], self.jxw_prev[k]) / jxw[k])
                .collect(),
        )
    }

    /// The mesh nodes at `nodes`: coordinates and cell values updated.
    fn place_nodes(&mut self, nodes: &[[f64; 3]]) -> Result<(), Error> {
        self.mesh.nodes.copy_from_slice(nodes);
        self.dm.update_coords(&self.mesh);
        self.cache.update(&self.mesh)?;
        if let Some((c, centroid)) = self.fix_pressure.as_mut() {
            *centroid = self.cache.cells[*c].centroid;
        }
        // the matrices depend on the geometry: the factorizations are those of a nearby
        // geometry now (the last coupling iteration's or step's), which modified Newton
        // may go on using — the residual is always that of the new geometry, and a
        // contraction slower than `newton.reuse_ratio` refactors (see `newton`); without
        // reuse they are dropped
        self.kept = false;
        if !self.newton.reuse_factorization {
            self.factored = false;
            self.ldlt_c0 = f64::NAN;
        }
        Ok(())
    }

    /// The step's essential conditions set again (the wall velocity changed).
    fn reset_constraints(&mut self, t: f64) -> Result<(), Error> {
        let cons = self.constraints(t)?;
        cons.set_values(&self.dm, &mut self.u);
        if self.use_symmetric && !cons.is_cartesian() {
            self.refuse_iterative("normal or tangential velocity constraints")?;
            self.use_symmetric = false;
        }
        if let Some(step) = self.current.as_mut() {
            step.cons = cons;
        }
        Ok(())
    }

    /// After a rollback with no new motion: the motion of the step's start back.
    fn restore_motion(&mut self) -> Result<(), Error> {
        let Some(step) = self.current.as_mut().filter(|s| s.restore) else {
            return Ok(());
        };
        step.restore = false;
        let t = step.t;
        let (nodes, grid, wall) = step.motion_start.clone().expect("kept with the motion");
        self.grid = grid;
        self.wall = wall;
        self.place_nodes(&nodes)?;
        self.reset_constraints(t)
    }

    /// The interface motion of a coupling iteration of the step begun: the mesh moved to
    /// `nodes` ([`move_mesh`](Self::move_mesh)) and the wall velocity prescribed on the
    /// interface's velocity nodes: `Wall::Given` values (the solid's, eq. 47; zero for a
    /// steady flow), or `Wall::Mesh` the grid velocity there (the wall moves with the
    /// mesh, as the ALE kinematics assume). The step's essential conditions are set again
    /// with them; a [`rollback`](Self::rollback) returns to the step's start, mesh and
    /// wall included, unless a new motion is set before the next solve.
    pub fn set_interface_motion(
        &mut self,
        nodes: &[[f64; 3]],
        wall: Wall,
        dt: f64,
    ) -> Result<(), Error> {
        let Some(t) = self.current.as_ref().map(|s| s.t) else {
            return Err(Error::new(
                "set_interface_motion: no step begun (begin_step first)",
            ));
        };
        let nv = self.dm.vnode_coords.len();
        let bad = match &wall {
            Wall::Given(w) => w.iter().map(|(n, _)| *n).find(|&n| n >= nv),
            Wall::Mesh(v) => v.iter().copied().find(|&n| n >= nv),
        };
        if let Some(n) = bad {
            return Err(Error::new(format!(
                "set_interface_motion: velocity node {n} of {nv}"
            )));
        }
        if let Some((k, _)) = match &wall {
            Wall::Given(w) => w.iter().find(|(_, v)| v.iter().any(|x| !x.is_finite())),
            Wall::Mesh(_) => None,
        } {
            return Err(Error::new(format!(
                "set_interface_motion: non-finite wall velocity at velocity node {k}"
            )));
        }
        if let Some(step) = self.current.as_mut() {
            if step.motion_start.is_none() {
                step.motion_start = Some((
                    self.mesh.nodes.clone(),
                    self.grid.clone(),
                    self.wall.clone(),
                ));
            }
            step.restore = false;
        }
        self.move_mesh(nodes, dt)?;
        let d = self.dim;
        let steady = self.scheme == TimeScheme::Steady;
        let wall = match wall {
            // a steady flow's wall does not move in time
            Wall::Given(w) if steady => w.into_iter().map(|(n, _)| (n, [0.0; 3])).collect(),
            Wall::Given(w) => w,
            Wall::Mesh(vnodes) => vnodes
                .iter()
                .map(|&n| {
                    (
                        n,
                        [0, 1, 2].map(|c| if c < d { self.grid[n * d + c] } else { 0.0 }),
                    )
                })
                .collect(),
        };
        self.wall = wall;
        self.reset_constraints(t)
    }

    fn finish_step(&mut self, t: f64) {
        self.t = t;
        self.moved_this_step = false;
        for k in 0..self.outlets.len() {
            // (the normals were computed in this step's assemblies: they do not fail here)
            if let Ok((dofs, n)) = self.outlet_normals(k) {
                let q = self.outlet_flow(&dofs, &n);
                let o = &mut self.outlets[k];
                o.pc_prev = o.pc;
                o.pc = o.a * q + o.b;
            }
        }
        std::mem::swap(&mut self.x_prev, &mut self.x_n);
        self.x_n.copy_from_slice(&self.mesh.nodes);
        if self.moving {
            std::mem::swap(&mut self.jxw_prev, &mut self.jxw_n);
            self.jxw_n = self.cell_measures();
        }
        self.steps_done += 1;
        std::mem::swap(&mut self.u_nm2, &mut self.u_nm1);
        std::mem::swap(&mut self.u_nm1, &mut self.u_n);
        self.u_n.clone_from(&self.u);
    }

    /// The momentum residual (unconstrained) of the current state with the time terms of
    /// the last step begun: at the constrained nodes, minus the force the fluid exerts.
    fn step_residual(&mut self) -> Result<Vec<f64>, Error> {
        let mut r = vec![0.0; self.u.len()];
        let hist = if self.last_hist.is_empty() {
            vec![0.0; self.dm.num_velocity_dofs()]
        } else {
            self.last_hist.clone()
        };
        self.assemble(self.last_t, self.last_c0, &hist, false, &mut r)?;
        Ok(r)
    }

    /// The force the fluid exerts on each node of a boundary region at the current state:
    /// minus the momentum residual there (eq. 9 without the constraint), i.e. the
    /// consistent nodal tractions `−∫ σn φ_i dΓ`. They sum to the region's total force
    /// exactly, so handing them on node by node is conservative. Nodes the region shares
    /// with another constrained region (an inflow edge, a symmetry plane) carry that
    /// region's reaction too. Returns the velocity nodes and their forces (3D vectors).
    pub fn boundary_forces(&mut self, region: &str) -> Result<(Vec<usize>, Vec<[f64; 3]>), Error> {
        let facets = self.mesh.facets_of(region)?;
        let nodes = facet_vnodes(&self.dm, &facets);
        let r = self.step_residual()?;
        let d = self.dim;
        let forces = nodes
            .iter()
            .map(|&n| [0, 1, 2].map(|c| if c < d { -r[n * d + c] } else { 0.0 }))
            .collect();
        Ok((nodes, forces))
    }

    /// The consistent nodal forces the fluid exerts on an interface's exchange nodes at
    /// the current state (the velocity-node forces of [`boundary_forces`](Self::boundary_forces),
    /// face bubbles condensed onto the geometry nodes: [`fem::interface`]).
    pub fn interface_forces(&mut self, iface: &Interface) -> Result<Vec<[f64; 3]>, Error> {
        let r = self.step_residual()?;
        Ok(iface.forces_from_residual(&self.dm, &r))
    }

    /// The velocity at an interface's exchange nodes (3D vectors).
    pub fn interface_velocity(&self, iface: &Interface) -> Vec<[f64; 3]> {
        let d = self.dim;
        iface
            .nodes
            .iter()
            .map(|&n| [0, 1, 2].map(|c| if c < d { self.u[n * d + c] } else { 0.0 }))
            .collect()
    }

    /// The fluid domain's volume ∫_Ω dx on the current mesh.
    pub fn volume(&mut self) -> Result<f64, Error> {
        let mut v = 0.0;
        for c in 0..self.mesh.num_cells() {
            self.cv.reinit(&self.mesh, c)?;
            v += self.cv.jxw.iter().sum::<f64>();
        }
        Ok(v)
    }

    /// Flow ∫ v·n dΓ (n outward), mean pressure, area and consistent force of each of the
    /// boundary `regions` at the current state ([`crate::history`]); the residual behind
    /// the forces is assembled once for all.
    pub fn boundary_quantities(
        &mut self,
        regions: &[String],
    ) -> Result<Vec<BoundaryQuantities>, Error> {
        let r = self.volume_residual()?;
        regions
            .iter()
            .map(|region| self.region_quantities(region, &r))
            .collect()
    }

    /// [`boundary_quantities`](Self::boundary_quantities) of one region, with the volume
    /// residual `r`.
    fn region_quantities(&mut self, region: &str, r: &[f64]) -> Result<BoundaryQuantities, Error> {
        let d = self.dim;
        let np = self.dm.pressure_per_cell();
        let mut psi = vec![0.0; np];
        let (mut flow, mut pint, mut area) = (0.0, 0.0, 0.0);
        for f in self.mesh.facets_of(region)? {
            self.fv.reinit(&self.mesh, f.cell, f.facet)?;
            self.cv.reinit(&self.mesh, f.cell)?;
            for q in 0..self.fv.nq() {
                let vdotn = self.normal_velocity(&self.u, f.cell, q);
                let p = self.pressure_at(f.cell, self.fv.x[q], &mut psi);
                let w = self.fv.jxw[q];
                flow += w * vdotn;
                pint += w * p;
                area += w;
            }
        }
        let (mut force, mut moment) = ([0.0; 3], [0.0; 3]);
        for n in facet_vnodes(&self.dm, &self.mesh.facets_of(region)?) {
            let mut f = [0.0; 3];
            for c in 0..d {
                f[c] = -r[n * d + c];
                force[c] += f[c];
            }
            let x = self.dm.vnode_coords[n];
            moment[0] += x[1] * f[2] - x[2] * f[1];
            moment[1] += x[2] * f[0] - x[0] * f[2];
            moment[2] += x[0] * f[1] - x[1] * f[0];
        }
        Ok(BoundaryQuantities {
            flow,
            pressure: pint / area,
            area,
            force,
            moment,
        })
    }

    /// The discontinuous P1 pressure of cell `c` at point `x`; `self.cv` must be at `c`
    /// (`psi`: work space for the pressure basis).
    fn pressure_at(&self, c: usize, x: [f64; 3], psi: &mut [f64]) -> f64 {
        self.cv.psi_at(x, psi);
        (0..psi.len())
            .map(|k| psi[k] * self.u[self.dm.pressure_dof(c, k)])
            .sum()
    }

    /// The residual of the volume terms at the current state: the step's residual with
    /// the applied tractions taken back out. Minus its entries at a boundary's nodes are
    /// the fluid's consistent forces there, on traction regions too (where the full
    /// residual vanishes at the free DOFs).
    fn volume_residual(&mut self) -> Result<Vec<f64>, Error> {
        let mut r = self.step_residual()?;
        let mut applied = vec![0.0; r.len()];
        self.boundary_terms(self.last_t, &mut applied, false, false)?;
        for (r, a) in r.iter_mut().zip(&applied) {
            *r -= a;
        }
        Ok(r)
    }

    /// The wall shear stress on boundary region `region` at its mesh nodes: the
    /// tangential part of the fluid's consistent nodal force over the node's share of the
    /// area, `(f_i − (f_i·n_i) n_i) / ∫ φ_i dΓ` (n_i the nodal normal of the curved
    /// surface) — a weighted mean of the traction about the node, exact for a uniform
    /// one. At nodes the region shares with another boundary region (an inflow edge, a
    /// symmetry plane) the nodal force also carries that region's reaction, so there the
    /// traction of the velocity gradient, `−2η(γ̇) D(v) n`, tangential part, is projected
    /// onto the node instead (lumped). Not on tetrahedra (the P2 functions of a
    /// triangular facet's vertices integrate to zero over it).
    pub fn wall_shear_stress(&mut self, region: &str) -> Result<Vec<(usize, [f64; 3])>, Error> {
        let r = self.volume_residual()?;
        self.wall_shear_stress_with(region, &r)
    }

    /// [`wall_shear_stress`](Self::wall_shear_stress) of several regions, the volume
    /// residual assembled once (a node shared by two regions: the last region's value).
    pub fn wall_shear_stress_of(
        &mut self,
        regions: &[String],
    ) -> Result<Vec<(usize, [f64; 3])>, Error> {
        let r = self.volume_residual()?;
        let mut out = Vec::new();
        for region in regions {
            out.extend(self.wall_shear_stress_with(region, &r)?);
        }
        Ok(out)
    }

    /// [`wall_shear_stress`](Self::wall_shear_stress) with the volume residual `r`.
    fn wall_shear_stress_with(
        &mut self,
        region: &str,
        r: &[f64],
    ) -> Result<Vec<(usize, [f64; 3])>, Error> {
        if self.mesh.shape == fem::CellShape::Tet {
            return Err(Error::new(format!(
                "wall shear stress on {region}: not on tetrahedra (the P2 functions of a triangular facet's vertices integrate to zero over it)"
            )));
        }
        let d = self.dim;
        let facets = self.mesh.facets_of(region)?;
        let mut area: std::collections::BTreeMap<usize, f64> = Default::default();
        let mut projected: std::collections::BTreeMap<usize, [f64; 3]> = Default::default();
        for f in &facets {
            self.fv.reinit(&self.mesh, f.cell, f.facet)?;
            let vn = self.dm.cell_vnodes(f.cell);
            let on_facet = self.dm.element.facet_nodes(f.facet);
            let nv = self.fv.tab().nv;
            for q in 0..self.fv.nq() {
                // 2η(γ̇) D(v) at the point
                let mut g = [[0.0; 3]; 3];
                for (i, &n) in vn.iter().enumerate() {
                    let gi = self.fv.grads[q * nv + i];
                    for a in 0..d {
                        for b in 0..d {
                            g[a][b] += self.u[n * d + a] * gi[b];
                        }
                    }
                }
                let dd = |a: usize, b: usize| 0.5 * (g[a][b] + g[b][a]);
                let dsq: f64 = (0..3)
                    .flat_map(|a| (0..3).map(move |b| (a, b)))
                    .map(|(a, b)| dd(a, b).powi(2))
                    .sum();
                let (eta, _) = self.params_visc.eval((2.0 * dsq).sqrt());
                let nq = self.fv.normals[q];
                // the fluid's traction on the wall: −σn (n out of the fluid)
                let t =
                    [0, 1, 2].map(|a| -2.0 * eta * (0..3).map(|b| dd(a, b) * nq[b]).sum::<f64>());
                let tn: f64 = (0..3).map(|a| t[a] * nq[a]).sum();
                for &i in &on_facet {
                    let w = self.fv.jxw[q] * self.fv.phi(q, i);
                    *area.entry(vn[i]).or_insert(0.0) += w;
                    let e = projected.entry(vn[i]).or_insert([0.0; 3]);
                    for a in 0..3 {
                        e[a] += w * (t[a] - tn * nq[a]);
                    }
                }
            }
        }
        // the nodes this region shares with the other boundary regions
        let mut shared = std::collections::BTreeSet::new();
        for other in self
            .mesh
            .boundary_regions
            .iter()
            .filter(|r| r.name != region)
        {
            let f = self.mesh.facets_of(&other.name)?;
            shared.extend(self.mesh.facets_node_ids(&f));
        }
        let normals = nodal_normals(&self.mesh, &self.dm, &facets)?;
        let mut out = Vec::new();
        for (&n, &a) in area
            .iter()
            .filter(|(&n, &a)| n < self.mesh.nodes.len() && a > 0.0)
        {
            if shared.contains(&n) {
                out.push((n, projected[&n].map(|v| v / a)));
                continue;
            }
            let f = [0, 1, 2].map(|c| if c < d { -r[n * d + c] } else { 0.0 });
            let nn = normals[&n];
            let fn_: f64 = (0..3).map(|c| f[c] * nn[c]).sum();
            out.push((n, [0, 1, 2].map(|c| (f[c] - fn_ * nn[c]) / a)));
        }
        Ok(out)
    }

    /// Pressure and velocity at mesh node `node`, whose cells are `cells`: their P1
    /// pressures at the node, averaged (as in the VTU).
    pub fn node_state(&mut self, node: usize, cells: &[usize]) -> Result<(f64, [f64; 3]), Error> {
        let d = self.dim;
        let mut psi = vec![0.0; self.dm.pressure_per_cell()];
        let x = self.mesh.nodes[node];
        let mut p = 0.0;
        for &c in cells {
            self.cv.reinit(&self.mesh, c)?;
            p += self.pressure_at(c, x, &mut psi);
        }
        let v = [0, 1, 2].map(|c| if c < d { self.u[node * d + c] } else { 0.0 });
        Ok((p / cells.len() as f64, v))
    }

    /// Errors against the exact solution at the current time.
    pub fn errors(&mut self) -> Result<Option<Errors>, Error> {
        let Some(b) = self.exact else { return Ok(None) };
        let t = self.t;
        let d = self.dim;
        // per component k: ‖v_k^h − v_k‖ / ‖v_k‖ (eq. 68); a component that vanishes
        // exactly is measured against the norm of the whole velocity
        let mut num = vec![0.0; d];
        let mut den = vec![0.0; d];
        for (node, x) in self.dm.vnode_coords.iter().enumerate() {
            let ue = b.velocity(*x, t);
            for k in 0..d {
                num[k] += (self.u[node * d + k] - ue[k]).powi(2);
                den[k] += ue[k] * ue[k];
            }
        }
        let total: f64 = den.iter().sum();
        let mut eps_v: f64 = 0.0;
        for k in 0..d {
            let dk = if den[k] > 1e-24 * total {
                den[k]
            } else {
                total
            };
            eps_v = eps_v.max((num[k] / dk).sqrt());
        }
        let nc = self.mesh.num_cells();
        let (mut ph, mut pe) = (vec![0.0; nc], vec![0.0; nc]);
        for c in 0..nc {
            self.cv.reinit(&self.mesh, c)?;
            ph[c] = self.u[self.dm.pressure_dof(c, 0)];
            pe[c] = b.pressure(self.cv.centroid, t);
        }
        let shift = (pe.iter().sum::<f64>() - ph.iter().sum::<f64>()) / nc as f64;
        let num: f64 = ph
            .iter()
            .zip(&pe)
            .map(|(h, e)| (h + shift - e).powi(2))
            .sum();
        let den: f64 = pe.iter().map(|e| e * e).sum();
        let l2 = fem::assembly::l2_errors(
            &self.mesh,
            &self.dm,
            &mut self.cv,
            &self.u,
            |x| b.velocity(x, t),
            |x| b.pressure(x, t),
        )?;
        // where the exact pressure vanishes the pressure errors are absolute (RMS, L2)
        let eps_p = if den > 0.0 {
            (num / den).sqrt()
        } else {
            (num / nc as f64).sqrt()
        };
        let l2_p = if l2.pressure_norm > 0.0 {
            l2.pressure_rel()
        } else {
            l2.pressure
        };
        Ok(Some(Errors {
            eps_v,
            eps_p,
            l2_v: l2.velocity_rel(),
            l2_p,
        }))
    }

    /// Write velocity (point data on the mesh nodes), pressure (cell data at the centroid
    /// and point data averaged over the cells around a node) to a VTU file.
    pub fn write_vtu(&mut self, frame: &fem::io::Frame) -> Result<(), Error> {
        use fem::io::vtu::Field;
        let d = self.dim;
        let nn = self.mesh.nodes.len();
        let vel: Vec<f64> = (0..nn)
            .flat_map(|i| [0, 1, 2].map(|k| if k < d { self.u[i * d + k] } else { 0.0 }))
            .collect();
        let nc = self.mesh.num_cells();
        let np = self.dm.pressure_per_cell();
        let mut pc = vec![0.0; nc];
        let mut pn = vec![0.0; nn];
        let mut count = vec![0.0; nn];
        let mut psi = vec![0.0; np];
        for c in 0..nc {
            self.cv.reinit(&self.mesh, c)?;
            pc[c] = self.u[self.dm.pressure_dof(c, 0)];
            for &n in self.mesh.cell_nodes(c) {
                pn[n] += self.pressure_at(c, self.mesh.nodes[n], &mut psi);
                count[n] += 1.0;
            }
        }
        for (p, c) in pn.iter_mut().zip(&count) {
            *p /= c;
        }
        let mut wss = vec![0.0; 3 * nn];
        if !self.wss_regions.is_empty() {
            for (n, t) in self.wall_shear_stress_of(&self.wss_regions.clone())? {
                wss[3 * n..3 * n + 3].copy_from_slice(&t);
            }
        }
        let wss_field = Field {
            name: "wall_shear_stress",
            ncomp: 3,
            values: &wss,
        };
        let mut point_fields = vec![
            Field {
                name: "velocity",
                ncomp: 3,
                values: &vel,
            },
            Field {
                name: "pressure",
                ncomp: 1,
                values: &pn,
            },
        ];
        if !self.wss_regions.is_empty() {
            point_fields.push(wss_field);
        }
        // the discrete solution exactly: the P1 pressure of each cell,
        // p(x) = pressure + pressure_gradient · (x − pressure_centre), and on simplices the
        // velocity's bubble coefficients (the values at the face centres of a
        // tetrahedron, in the order of its facets, then at the cell's centre)
        let (mut grad, mut centre) = (vec![0.0; 3 * nc], vec![0.0; 3 * nc]);
        for c in 0..nc {
            self.cv.reinit(&self.mesh, c)?;
            for a in 0..d {
                grad[3 * c + a] = self.u[self.dm.pressure_dof(c, 1 + a)] / self.cv.h;
            }
            centre[3 * c..3 * c + 3].copy_from_slice(&self.cv.centroid);
        }
        let ng = self.mesh.shape.num_nodes();
        let nb = self.dm.nodes_per_cell - ng;
        let bubbles: Vec<f64> = (0..nc)
            .flat_map(|c| {
                self.dm.cell_vnodes(c)[ng..]
                    .iter()
                    .flat_map(|&n| [0, 1, 2].map(|k| if k < d { self.u[n * d + k] } else { 0.0 }))
                    .collect::<Vec<f64>>()
            })
            .collect();
        let mut cell_fields = vec![
            Field {
                name: "pressure",
                ncomp: 1,
                values: &pc,
            },
            Field {
                name: "pressure_gradient",
                ncomp: 3,
                values: &grad,
            },
            Field {
                name: "pressure_centre",
                ncomp: 3,
                values: &centre,
            },
        ];
        if nb > 0 {
            cell_fields.push(Field {
                name: "velocity_bubbles",
                ncomp: 3 * nb,
                values: &bubbles,
            });
        }
        frame.write(&self.mesh, &point_fields, &cell_fields)
    }

    /// Solver time of the LU and the LDLᵀ together.
    pub fn lu_stats(&self) -> fem::linsolve::LuStats {
        let mut s = self.lu.stats();
        if let Some(l) = &self.ldlt {
            s.symbolic_s += l.stats.symbolic_s;
            s.factor_s += l.stats.factor_s;
            s.solve_s += l.stats.solve_s;
            s.factorizations += l.stats.factorizations;
            s.solves += l.stats.solves;
        }
        let it = self.saddle_stats();
        s.factor_s += it.setup_s;
        s.solve_s += it.solve_s;
        s.factorizations += it.setups;
        s.solves += it.solves;
        s
    }

    /// The time of the step begun, or of the last committed one.
    pub fn step_time(&self) -> f64 {
        self.current.as_ref().map_or(self.t, |s| s.t)
    }

    /// The flow's scales for a resolution check: density, the smallest viscosity the
    /// law gives (η∞ where a shear-thinning law has one, else η0), and the body force's
    /// angular frequency (0: steady).
    pub fn flow_scales(&self) -> (f64, f64, f64) {
        let v = &self.params_visc;
        let eta = if v.is_newtonian() || v.eta_inf <= 0.0 {
            v.eta0
        } else {
            v.eta_inf.min(v.eta0)
        };
        (self.rho, eta, self.body_force_omega)
    }

    /// The speed the data of the step begun can drive, for the blow-up check of a run
    /// ([`crate::run`]): the largest prescribed velocity, plus for a body force `|f|` and
    /// a boundary pressure `P` (the tractions, the Windkessel outlets' pressures) the
    /// larger of their inertial and viscous speeds, `|f| max(t/ρ, ℓ²/η)` and
    /// `max(sqrt(2P/ρ), P ℓ/η)` (ℓ the mesh's bounding-box diagonal, η the smallest
    /// viscosity). An order of magnitude, not a bound: a run that exceeds it a hundred
    /// times has blown up. Infinite under an applied load (a multiplier's force, whose
    /// scale the solver does not know).
    pub fn data_speed(&self) -> f64 {
        if self.load.iter().any(|&l| l != 0.0) {
            return f64::INFINITY;
        }
        let t = self.step_time();
        let (rho, eta, _) = self.flow_scales();
        let (lo, hi) = self.mesh.bounding_box();
        let l = (0..3).map(|c| (hi[c] - lo[c]).powi(2)).sum::<f64>().sqrt();
        let prescribed = self
            .current
            .as_ref()
            .map_or(0.0, |s| s.cons.largest_value());
        let f = self.body_force.iter().map(|v| v * v).sum::<f64>().sqrt();
        let body = f * (t.abs() / rho).max(l * l / eta);
        let mut p: f64 = 0.0;
        for b in self.bcs.iter().filter(|b| b.kind == BcType::Traction) {
            p = p.max(match &b.value {
                Value::Vector(v) => v.iter().map(|x| x * x).sum::<f64>().sqrt(),
                Value::Profile(q) => (q.pressure.unwrap_or(0.0) * q.amplitude(t)).abs(),
                _ => 0.0,
            });
        }
        for o in &self.outlets {
            p = p.max(o.pc.abs()).max(o.spec.distal_pressure.abs());
        }
        let pressure = (2.0 * p / rho).sqrt().max(p * l / eta);
        prescribed + body + pressure
    }

    /// Likely causes of an unstable or failed step, each with its remedy, judged on the
    /// last committed state and the step's length `dt` (none when steady): fluid entering through an open
    /// boundary without backflow stabilization (its convective energy flux is unbounded,
    /// the classic backflow divergence; judged against the flux through the whole
    /// boundary), a cell's Courant number above 1 or mesh Reynolds number above 100
    /// ([`cell_numbers`](Self::cell_numbers); the Galerkin method has no convection
    /// stabilization).
    pub fn likely_causes(&mut self, dt: Option<f64>) -> Vec<String> {
        let mut causes = Vec::new();
        let u = self.u_n.clone();
        if let Ok(cons) = self.constraints(self.step_time()) {
            let regions: Vec<String> = self
                .mesh
                .boundary_regions
                .iter()
                .map(|r| r.name.clone())
                .collect();
            // (the flux through the whole boundary is the scale of a region's inflow)
            let mut fluxes = Vec::new();
            for region in regions {
                let Ok(facets) = self.mesh.facets_of(&region) else {
                    continue;
                };
                // the region's flux, and its inflow and outflow through the facets
                // where the velocity is not prescribed (open)
                let (mut all, mut inflow, mut outflow) = (0.0, 0.0, 0.0);
                for f in &facets {
                    let Ok((i, o)) = self.flux_split(f, &u) else {
                        continue;
                    };
                    all += i + o;
                    let open = facet_vnodes(&self.dm, std::slice::from_ref(f))
                        .iter()
                        .any(|&n| !cons.is_fully_constrained(n));
                    if open {
                        (inflow, outflow) = (inflow + i, outflow + o);
                    }
                }
                fluxes.push((region, all, inflow, outflow));
            }
            let total: f64 = fluxes.iter().map(|f| f.1).sum();
            for (region, _, inflow, outflow) in fluxes {
                if inflow > 1e-3 * total && !self.backflow_regions.contains(&region) {
                    causes.push(format!(
                        "fluid enters through the open boundary '{region}' (inflow {inflow:.3e} against outflow {outflow:.3e}) and its convective energy flux is not bounded there (backflow divergence): add [fluid.backflow] regions = [\"{region}\"]"
                    ));
                }
            }
        }
        let [courant, re_h] = self.cell_numbers(&u, dt.unwrap_or(0.0));
        if let Some(dt) = dt.filter(|_| courant > 1.0) {
            causes.push(format!(
                "the Courant number |v| Δt / h of a cell is {courant:.3e} (Δt {dt:.3e}): the step carries the flow across more than a cell, so the extrapolated predictor starts Newton far from the solution: {:.0}× more steps",
                courant.ceil()
            ));
        }
        if re_h > 100.0 {
            causes.push(format!(
                "the mesh Reynolds number ρ |v| h / η of a cell is {re_h:.3e}: convection dominates at the cell scale and the Galerkin method has no convection stabilization: cells {:.0}× smaller where the flow is fast, or a larger viscosity",
                (re_h / 100.0).ceil()
            ));
        }
        causes
    }

    /// The largest Courant number `|v| Δt / h` and mesh Reynolds number `ρ |v| h / η`
    /// of a cell for the state `u`: v the velocity at the cell's fastest velocity node,
    /// h the cell's extent along v (its vertices projected on v: the streamwise length,
    /// not a thin cell's short side across the flow), η the smallest viscosity.
    pub fn cell_numbers(&self, u: &[f64], dt: f64) -> [f64; 2] {
        let (rho, eta, _) = self.flow_scales();
        let d = self.dim;
        let nv = self.mesh.shape.num_vertices();
        let mut out = [0.0f64; 2];
        for c in 0..self.mesh.num_cells() {
            let (mut v, mut v2) = ([0.0; 3], 0.0);
            for &n in self.dm.cell_vnodes(c) {
                let w: [f64; 3] = std::array::from_fn(|k| if k < d { u[n * d + k] } else { 0.0 });
                let w2 = w.iter().map(|x| x * x).sum::<f64>();
                if w2 > v2 {
                    (v, v2) = (w, w2);
                }
            }
            let speed = v2.sqrt();
            if speed == 0.0 {
                continue;
            }
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for &a in &self.mesh.cell_nodes(c)[..nv] {
                let x = self.mesh.nodes[a];
                let s = (0..3).map(|k| x[k] * v[k]).sum::<f64>() / speed;
                (lo, hi) = (lo.min(s), hi.max(s));
            }
            let h = hi - lo;
            out[0] = out[0].max(speed * dt / h);
            out[1] = out[1].max(rho * speed * h / eta);
        }
        out
    }

    /// Inflow `−∫ min(v·n, 0) dΓ` and outflow `∫ max(v·n, 0) dΓ` of the state `u`
    /// through facet `f` (n outward).
    fn flux_split(&mut self, f: &BoundaryFacet, u: &[f64]) -> Result<(f64, f64), Error> {
        let (mut inflow, mut outflow) = (0.0, 0.0);
        self.fv.reinit(&self.mesh, f.cell, f.facet)?;
        for q in 0..self.fv.nq() {
            let w = self.fv.jxw[q] * self.normal_velocity(u, f.cell, q);
            if w < 0.0 {
                inflow -= w;
            } else {
                outflow += w;
            }
        }
        Ok((inflow, outflow))
    }

    /// `v·n` of the state `u` at facet quadrature point `q` of `cell` (`self.fv` at the
    /// facet).
    fn normal_velocity(&self, u: &[f64], cell: usize, q: usize) -> f64 {
        let d = self.dim;
        let mut vdotn = 0.0;
        for (i, &n) in self.dm.cell_vnodes(cell).iter().enumerate() {
            let phi = self.fv.phi(q, i);
            for c in 0..d {
                vdotn += phi * u[n * d + c] * self.fv.normals[q][c];
            }
        }
        vdotn
    }

    /// The largest velocity magnitude at the velocity nodes.
    pub fn max_speed(&self) -> f64 {
        let d = self.dim;
        (0..self.dm.num_vnodes())
            .map(|n| {
                (0..d)
                    .map(|c| self.u[n * d + c].powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max)
    }

    pub fn num_dofs(&self) -> usize {
        self.dm.num_dofs()
    }
}

/// `sqrt(Σ (w(i) v_i)²)`.
fn weighted_norm(v: &[f64], w: impl Fn(usize) -> f64) -> f64 {
    v.iter()
        .enumerate()
        .map(|(i, x)| (w(i) * x).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The assembled Jacobian, the Windkessel outlet's `(R_p + a) N Nᵀ` and the backflow
    /// term included, is the derivative of the assembled residual: central differences
    /// along a direction, at a state with convection and fluid entering through the
    /// outlet, in the middle of a BDF2 run with a capacitor — with the implicit
    /// convection, and with the semi-implicit one, whose residual is then linear (the
    /// backflow term's `(v*·n)₋` extrapolated too): one step along the direction is the
    /// Jacobian's to round-off.
    #[test]
    fn the_jacobian_with_windkessel_and_backflow_outlets_matches_finite_differences() {
        for convection in ["implicit", "extrapolated"] {
            let text = format!(
                r#"
[scene]
name = "wk"
dim = 2
t_end = 1.0
steps = 10
[fluid]
density = 1.3
viscosity = {{ eta0 = 0.1 }}
time_scheme = "bdf2"
convection = "{convection}"
mesh = {{ generator = "box", shape = "quad", cells = 3 }}
[[fluid.boundary]]
regions = ["xmin", "ymin", "ymax"]
type = "velocity"
value = "zero"
[fluid.backflow]
regions = ["xmax"]
beta = 0.7
[[fluid.windkessel]]
region = "xmax"
proximal_resistance = 3.0
capacitance = 0.4
distal_resistance = 2.0
distal_pressure = 0.5
"#
            );
            let s = Scene::parse(&text, "wk.toml", &[]).unwrap();
            let mut f = FluidSolver::new(&s).unwrap();
            f.outlets[0].pc = 0.7;
            f.outlets[0].pc_prev = 0.2;
            f.steps_done = 3;
            f.begin_step(0.4, 0.1).unwrap();
            let n = f.u.len();
            let state: Vec<f64> = (0..n).map(|i| (i as f64 * 0.73).sin()).collect();
            let dir: Vec<f64> = (0..n).map(|i| (i as f64 * 1.37).cos()).collect();
            if convection == "extrapolated" {
                // a v* that enters through the outlet at some of its points
                let nv = f.dm.num_velocity_dofs();
                f.extrapolated = (0..nv).map(|i| (i as f64 * 0.41).cos()).collect();
            }
            let (c0, hist) = (f.last_c0, f.last_hist.clone());
            let mut r = vec![0.0; n];
            f.u.clone_from(&state);
            f.assemble(0.4, c0, &hist, true, &mut r).unwrap();
            let mut jd = vec![0.0; n];
            f.matrix.mul_vec(&dir, &mut jd);
            let eps = 1e-6;
            let mut plus = vec![0.0; n];
            let mut minus = vec![0.0; n];
            f.u = state.iter().zip(&dir).map(|(u, d)| u + eps * d).collect();
            f.assemble(0.4, c0, &hist, false, &mut plus).unwrap();
            f.u = state.iter().zip(&dir).map(|(u, d)| u - eps * d).collect();
            f.assemble(0.4, c0, &hist, false, &mut minus).unwrap();
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let diff: Vec<f64> = (0..n)
                .map(|i| (plus[i] - minus[i]) / (2.0 * eps) - jd[i])
                .collect();
            let rel = norm(&diff) / norm(&jd);
            // the outlet terms alone are large here (R_p + a = 3.17): dropping them must show
            let mut without = vec![0.0; n];
            f.u.clone_from(&state);
            let outlets = std::mem::take(&mut f.outlets);
            let backflow = f.backflow.take();
            f.assemble(0.4, c0, &hist, true, &mut without).unwrap();
            let mut jd0 = vec![0.0; n];
            f.matrix.mul_vec(&dir, &mut jd0);
            // and the backflow term alone, that it is there
            f.outlets = outlets;
            f.assemble(0.4, c0, &hist, true, &mut without).unwrap();
            f.backflow = backflow;
            let mut jd1 = vec![0.0; n];
            f.matrix.mul_vec(&dir, &mut jd1);
            let gap: Vec<f64> = jd.iter().zip(&jd0).map(|(a, b)| a - b).collect();
            let gap_backflow: Vec<f64> = jd.iter().zip(&jd1).map(|(a, b)| a - b).collect();
            println!(
                "{convection}: windkessel and backflow Jacobian: relative mismatch {rel:.2e}; the outlets' terms {:.2e} of J d, the backflow term's {:.2e}",
                norm(&gap) / norm(&jd),
                norm(&gap_backflow) / norm(&jd)
            );
            assert!(rel < 1e-7, "{convection}: {rel:e}");
            assert!(norm(&gap) > 1e-2 * norm(&jd));
            assert!(norm(&gap_backflow) > 1e-3 * norm(&jd), "{convection}");
            if convection == "extrapolated" {
                // linear: a whole step along the direction is J d
                let mut far = vec![0.0; n];
                f.u = state.iter().zip(&dir).map(|(u, d)| u + d).collect();
                f.assemble(0.4, c0, &hist, false, &mut far).unwrap();
                let step: Vec<f64> = (0..n).map(|i| far[i] - r[i] - jd[i]).collect();
                println!(
                    "  r(u + d) − r(u) − J d: {:.2e} of J d",
                    norm(&step) / norm(&jd)
                );
                assert!(norm(&step) < 1e-12 * norm(&jd));
            }
        }
    }
}
