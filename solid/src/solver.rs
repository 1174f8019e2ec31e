//! The solid solver, one load step at a time: [`SolidSolver`] with the lifecycle of
//! every process (`begin_step` → `solve` → interface outputs → `commit` or `rollback`).
//!
//! A [`Problem`] (mesh, laws, fibres and `F₀`, loads, essential conditions) is solved
//! quasi-statically: loads and prescribed displacements are scaled by a load factor
//! `s ∈ [0, 1]`; a step goes from the committed load factor to the step's, by Newton with
//! the consistent Jacobian of [`crate::kernel`] and the follower pressure of
//! [`follower_pressure`]. An increment that does not converge (or inverts an element, or
//! produces a non-finite value) is halved, down to `min_increment`, where the step fails
//! with the load factor and the reason. Interface forces (dead nodal forces from a
//! coupled run) are given per step and interpolated in the load factor from the last
//! committed step's.

use crate::dynamics::{mass_element, GeneralizedAlpha, Inertia, StepTerms};
use crate::kernel::{element, Params};
use crate::material::{Material, M3};
use fem::assembly::{assemble_facets, assemble_parallel, CellCache, Local};
use fem::constraints::Constraints;
use fem::fe::{default_degree, CellValues, FacetValues};
use fem::interface::Interface;
use fem::linsolve::{SparseLu, SymmetricLdlt};
use fem::mesh::BoundaryFacet;
use fem::quadrature::Quadrature;
use fem::sparse::{Pattern, SparseMatrix};
use fem::{DofMap, Error, Mesh};
use std::sync::Arc;
use std::time::Instant;

/// Follower pressure `P` on the current boundary (traction `s = −P n`): residual
/// `+∫ P n·w dΓ` with `n dΓ = J F^{-T} N dΓ₀`, Jacobian
/// `∫ P φ_i (∂_b φ_j n_a − ∂_a φ_j n_b) dΓ` (from `δ(n dΓ) = (tr L − Lᵀ) n dΓ`).
///
/// `fv` is evaluated on the reference mesh: its gradients are `∇_X φ`, its normals `N`
/// and its weights `dΓ₀`.
pub fn follower_pressure(pressure: f64, fv: &FacetValues, l: &mut Local) {
    let (nv, d) = (fv.tab().nv, fv.dim);
    let n = l.re.len();
    for q in 0..fv.nq() {
        let (finv, nda) = current_area(fv, l.state, q);
        let g0 = &fv.grads[q * nv..(q + 1) * nv];
        let g: Vec<[f64; 3]> = (0..nv)
            .map(|i| fem::fe::push_forward(&finv, 3, g0[i]))
            .collect();
        for i in 0..nv {
            let phi = fv.phi(q, i);
            for a in 0..d {
                l.re[i * d + a] += pressure * phi * nda[a];
                let row = (i * d + a) * n;
                for jn in 0..nv {
                    for b in 0..d {
                        l.ke[row + jn * d + b] +=
                            pressure * phi * (g[jn][b] * nda[a] - g[jn][a] * nda[b]);
                    }
                }
            }
        }
    }
}

/// At quadrature point `q` of a facet (`fv` on the reference mesh, `state` the facet's
/// cell displacements): `F⁻¹` and the current area vector `n dΓ = J F^{-T} N dΓ₀`.
fn current_area(fv: &FacetValues, state: &[f64], q: usize) -> ([[f64; 3]; 3], [f64; 3]) {
    let (nv, d) = (fv.tab().nv, fv.dim);
    let g0 = &fv.grads[q * nv..(q + 1) * nv];
    let mut f = [[0.0; 3]; 3];
    for a in 0..3 {
        f[a][a] = 1.0;
    }
    for i in 0..nv {
        for a in 0..d {
            for b in 0..d {
                f[a][b] += state[i * d + a] * g0[i][b];
            }
        }
    }
    let (finv, j) = fem::fe::inverse(3, &f);
    let nda = fem::fe::push_forward(&finv, 3, fv.normals[q]).map(|v| v * j * fv.jxw[q]);
    (finv, nda)
}

/// `solid.volume_constraint`: the cavity a boundary region closes with walls that do not
/// move (an enclosed fluid's: incompressible, with no inflow) keeps its volume. Without
/// it a partitioned solid deforms the cavity freely under the fluid's forces, whose
/// pressure level the fluid cannot know (its velocity is given on its whole boundary),
/// and no wall motion the fluid could follow results (the incompressibility dilemma of
/// Dirichlet–Neumann coupling, Küttler, Förster & Wall 2006). With it a uniform
/// pressure `p₀` on the region is one more unknown of Newton's, with the constraint
///
/// `V(u) − V(0) = −(S(u) − S(0))/d = 0`, `S(u) = ∫_Γ x·n dΓ` on the current region
///
/// (`n` the solid's outward normal: the cavity lies on its other side; the divergence
/// theorem over the cavity). This is the cavity's volume change when every other wall
/// of the cavity is fixed, edges included, or is a plane through the coordinate origin
/// that the region's edges slide on (`x·n = 0` there); an edge sliding on a wall away
/// from the origin changes that wall's `∫ x·n` too, which the measure misses. Its gradient
/// `G = ∂V/∂u = −∫_Γ φ n dΓ` is minus the residual of a unit follower pressure, so the
/// bordered system `[K −G; −Gᵀ 0] [δu; δp₀] = [−R; ΔV]` is symmetric; it is solved with
/// the factorization of `K` at hand: `δu = a + b δp₀`, `K a = −R`, `K b = G`,
/// `δp₀ = −(ΔV + Gᵀa)/(Gᵀb)` (in a dynamic step, whose residual weights the loads by
/// the generalized-α `c_k`, `K b = c_k G`).
pub struct VolumeConstraint {
    pub region: String,
    pub facets: Vec<BoundaryFacet>,
}

/// The cavity pressure's part of a Newton correction ([`VolumeConstraint`]): with `r`
/// holding `a = K⁻¹(−R)` (solved by the factorization at hand, LDLᵀ when `symmetric`),
/// `b = K⁻¹(c_k G)` — its right-hand side constrained as the residual was (the held
/// rows' increments zero: the iterate meets the essential conditions) — and
/// `δp₀ = −(ΔV + Gᵀa)/(Gᵀb)`; `r` becomes `δu = a + b δp₀`. Returns `δp₀`.
fn bordered_correction(
    w: &mut Work,
    cons: &Constraints,
    symmetric: bool,
    u: &[f64],
    (dv, g, weight): (f64, &[f64], f64),
    r: &mut [f64],
) -> Result<f64, String> {
    let mut b: Vec<f64> = g.iter().map(|v| weight * v).collect();
    if symmetric {
        cons.apply_rhs_symmetric(&w.dm, &mut b, u);
    } else {
        cons.apply_rhs(&w.dm, &mut b, u);
    }
    match (&mut w.ldlt, symmetric) {
        (Some((ldlt, _)), true) => ldlt.solve_in_place(&mut b),
        _ => w.lu.solve_in_place(&mut b),
    }
    .map_err(|e| e.to_string())?;
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    let (gb, ga) = (dot(g, &b), dot(g, r));
    if !(gb > 0.0) {
        return Err(format!(
            "solid.volume_constraint: the cavity's compliance Gᵀ K⁻¹ G = {gb:e} is not positive (the region must close a cavity with walls that do not move, and the solid must be able to change its volume)"
        ));
    }
    let dp0 = -(dv + ga) / gb;
    for (ri, bi) in r.iter_mut().zip(&b) {
        *ri += bi * dp0;
    }
    Ok(dp0)
}

/// A body force per unit reference volume as a function of the reference position.
pub type BodyForceFn = dyn Fn([f64; 3]) -> [f64; 3] + Send + Sync;

/// A dead traction as a function of the reference position.
pub type TractionFn = dyn Fn([f64; 3]) -> [f64; 3];

/// Essential conditions at load factor s.
pub type ConstraintFn = dyn Fn(&DofMap, f64) -> Constraints;

/// The material frame at an integration point: fibre directions in the stress-free state
/// and the initial deformation `F₀` from the stress-free state to the mesh (residual
/// stress, pre-stretch).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub fibres: Vec<[f64; 3]>,
    pub f0: Option<M3>,
}

/// Dead nodal forces `(velocity node, force)`.
pub type NodalForces = Vec<(usize, [f64; 3])>;

/// The frame as a function of the cell and the reference (mesh) position.
pub type FrameFn = dyn Fn(usize, [f64; 3]) -> Frame;

/// A quasi-static problem.
pub struct Problem {
    pub mesh: Mesh,
    /// the material of cells without an entry in `region_materials`
    pub material: Material,
    /// (cell-region tag, material): layered walls
    pub region_materials: Vec<(u32, Material)>,
    /// fibre directions and initial deformation at the integration points (None: no
    /// fibres, `F₀ = I`)
    pub frame: Option<Box<FrameFn>>,
    /// follower pressures (full-load values) on boundary facets
    pub pressures: Vec<(Vec<BoundaryFacet>, f64)>,
    /// dead tractions (full-load values, per unit reference area, as functions of the
    /// reference position) on boundary facets
    pub tractions: Vec<(Vec<BoundaryFacet>, Box<TractionFn>)>,
    /// body force per unit reference volume (full-load value)
    pub body_force: [f64; 3],
    /// a body force field of the reference position (full-load value; a manufactured
    /// solution's)
    pub body_force_field: Option<Box<BodyForceFn>>,
    /// essential conditions at load factor s
    pub constraints: Box<ConstraintFn>,
    pub max_iterations: usize,
    pub rtol: f64,
    /// modified Newton: go on with the last factorization (of an earlier iterate, step
    /// or coupling iteration) while the residual contracts by at least this ratio per
    /// iteration, refactoring the Jacobian when it does not; None: full Newton
    pub reuse_ratio: Option<f64>,
    pub min_increment: f64,
    /// the most threads for assembly
    pub threads: usize,
    /// mass density per unit reference volume of each material entry (`[0]`:
    /// `material`, `[k]`: `region_materials[k − 1]`); used with `dynamics`
    pub density: Vec<f64>,
    /// the time integrator of a dynamic problem ([`crate::dynamics`]); None: quasi-static
    pub dynamics: Option<GeneralizedAlpha>,
    /// a cavity whose volume is held ([`VolumeConstraint`])
    pub volume: Option<VolumeConstraint>,
    /// one-sided supports of nodes (valve seats, [`crate::seat`])
    pub seats: Vec<crate::seat::Seat>,
}

/// Where the time went, in seconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timing {
    pub assembly_s: f64,
    pub factor_s: f64,
    pub solve_s: f64,
    /// numerical factorizations (LU and LDLᵀ)
    pub factorizations: usize,
    /// the run ended on the symmetric LDLᵀ (else the LU of the Jacobian)
    pub symmetric: bool,
}

pub struct Outcome {
    /// max |J − 1| over the integration points and the load levels
    pub max_volume_change: f64,
    pub dofmap: DofMap,
    /// displacements (node-major) and pressures at the last load level
    pub state: Vec<f64>,
    /// load increments solved (cutback halves included)
    pub increments: usize,
    pub newton_iterations: usize,
    pub cutbacks: usize,
    pub timing: Timing,
    /// increments where the LDLᵀ stalled and the LU took over
    pub fallbacks: Vec<String>,
}

/// Cauchy stress at an integration point of the deformed body.
#[derive(Clone, Copy, Debug)]
pub struct PointStress {
    pub cell: usize,
    /// current position
    pub x: [f64; 3],
    /// current volume of the point (quadrature weight)
    pub dv: f64,
    pub sigma: M3,
    /// `det(∂x/∂X)`
    pub j: f64,
}

/// Per cell: the material entry, fibres (point-major) and F₀ at the integration points.
struct Frames {
    materials: Vec<usize>,
    fibres: Vec<Vec<[f64; 3]>>,
    families: usize,
    f0: Vec<Vec<M3>>,
}

impl Frames {
    /// At point `q` of cell `c` with the deformation gradient `fe` from the mesh state:
    /// the total `F = fe F₀` the laws see, and the fibres there.
    fn at(&self, c: usize, q: usize, fe: M3) -> (M3, &[[f64; 3]]) {
        let f = match self.f0[c].get(q) {
            Some(f0) => crate::material::mul(&fe, f0),
            None => fe,
        };
        let fib = match self.families {
            0 => &[][..],
            k => &self.fibres[c][q * k..(q + 1) * k],
        };
        (f, fib)
    }
}

struct Work {
    dm: DofMap,
    a: SparseMatrix,
    lu: SparseLu,
    /// the LDLᵀ for symmetric Jacobians (hyperelastic laws with dead loads), with the
    /// pivot signs (+ displacements, − pressures); None: the Jacobian is not symmetric
    ldlt: Option<(SymmetricLdlt, Vec<i8>)>,
    /// whether the LDLᵀ is still in use (a failed increment falls back to the LU)
    use_ldlt: bool,
    /// the symmetry of the Jacobian has been checked
    checked_symmetry: bool,
    /// a factorization of an earlier Jacobian is at hand: whether it is the LDLᵀ (true)
    /// or the LU (false); None: none
    factored: Option<bool>,
    /// with modified Newton (`newton.reuse_factorization`): the matrix and the pivot
    /// signs that factorization was computed from (for a checkpoint to compute it again)
    factored_from: Vec<f64>,
    factored_signs: Vec<i8>,
    /// the cavity's pressure `p₀` at the current iterate and `S(0)`
    /// ([`VolumeConstraint`])
    p0: f64,
    s0: f64,
    /// the first residual of the step's first (cold) solve, and whether a warm-started
    /// repeat measures its convergence against it (the warm start's own first residual
    /// is only the change of the loads, which vanishes as the coupling converges)
    step_reference: (Option<f64>, bool),
    cv: CellValues,
    fv: FacetValues,
    /// the reference cells' values (the updated-Lagrange integrals are pulled back)
    cache: CellCache,
    frames: Frames,
    /// diagonal of the mesh's bounding box
    size: f64,
    /// the largest shear modulus of the incompressible laws (1 without): the weight of
    /// the incompressibility residual in the convergence test
    modulus: f64,
}

impl Problem {
    /// A problem with no loads yet, one material, no fibres, and Newton to 1e-12 of the
    /// first residual in at most 25 iterations per increment, increments halved down to
    /// 1e-3.
    pub fn new(
        mesh: Mesh,
        material: Material,
        constraints: impl Fn(&DofMap, f64) -> Constraints + 'static,
    ) -> Problem {
        Problem {
            mesh,
            material,
            region_materials: Vec::new(),
            frame: None,
            pressures: Vec::new(),
            tractions: Vec::new(),
            body_force: [0.0; 3],
            body_force_field: None,
            constraints: Box::new(constraints),
            max_iterations: 25,
            rtol: 1e-12,
            reuse_ratio: None,
            min_increment: 1e-3,
            threads: 2,
            density: Vec::new(),
            dynamics: None,
            volume: None,
            seats: Vec::new(),
        }
    }

    /// The material of each region entry (`0` is `self.material`).
    fn material(&self, k: usize) -> &Material {
        match k {
            0 => &self.material,
            k => &self.region_materials[k - 1].1,
        }
    }

    fn cell_values(&self, dm: &DofMap) -> CellValues {
        let q = Quadrature::for_shape(self.mesh.shape, default_degree(self.mesh.shape));
        CellValues::new(&dm.geometry, &dm.element, &q)
    }

    fn work(&self) -> Result<Work, Error> {
        let dm = DofMap::new(&self.mesh);
        let pattern = Arc::new(Pattern::from_dofmap(&dm));
        let mut cv = self.cell_values(&dm);
        // every cell must be valid at its integration points before any load
        for c in 0..self.mesh.num_cells() {
            cv.reinit(&self.mesh, c)
                .map_err(|e| e.context("the mesh (before loading)"))?;
        }
        let frames = self.frames(&mut cv)?;
        let cache = CellCache::new(&self.mesh, &cv)?;
        let nv = dm.num_velocity_dofs();
        let signs: Vec<i8> = (0..dm.num_dofs())
            .map(|i| if i < nv { 1 } else { -1 })
            .collect();
        let threads = fem::linsolve::factor_threads(self.mesh.dim(), dm.num_dofs(), self.threads);
        Ok(Work {
            ldlt: Some((
                SymmetricLdlt::new(pattern.clone())?.with_threads(threads),
                signs,
            )),
            use_ldlt: true,
            checked_symmetry: false,
            factored: None,
            factored_from: Vec::new(),
            factored_signs: Vec::new(),
            p0: 0.0,
            s0: 0.0,
            step_reference: (None, false),
            lu: SparseLu::new(pattern.clone())?.with_threads(threads),
            a: SparseMatrix::zeros(pattern),
            cv,
            fv: FacetValues::new(&dm.geometry, &dm.element, default_degree(self.mesh.shape)),
            dm,
            cache,
            frames,
            modulus: (0..=self.region_materials.len())
                .map(|k| self.material(k).incompressible_modulus())
                .fold(0.0, f64::max),
            size: {
                let (lo, hi) = self.mesh.bounding_box();
                (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt()
            },
        })
    }

    /// The consistent mass (densities per material entry) and the rates at rest.
    fn inertia(&self, w: &mut Work, scheme: GeneralizedAlpha) -> Result<Inertia, Error> {
        let entries = self.region_materials.len() + 1;
        let used = |k: usize| w.frames.materials.contains(&k);
        if self.density.len() != entries
            || (0..entries).any(|k| used(k) && !(self.density[k] > 0.0))
        {
            return Err(Error::new(format!(
                "a dynamic problem needs a positive density for each of its {entries} material entries (given {:?}; the first is that of cells outside the layers)",
                self.density
            )));
        }
        let n = w.dm.num_dofs();
        let mut mass = SparseMatrix::zeros(w.a.pattern.clone());
        let mut r = vec![0.0; n];
        let (rho, mats) = (&self.density, &w.frames.materials);
        assemble_parallel(
            &w.cache,
            &w.dm,
            &r.clone(),
            Some(&mut mass),
            &mut r,
            self.threads,
            || |cv: &CellValues, l: &mut Local| mass_element(rho[mats[cv.cell]], cv, l),
        )?;
        Ok(Inertia {
            scheme,
            mass,
            v_n: vec![0.0; n],
            a_n: vec![0.0; n],
            r_n: vec![0.0; n],
            started: false,
        })
    }

    fn frames(&self, cv: &mut CellValues) -> Result<Frames, Error> {
        let nc = self.mesh.num_cells();
        let materials: Vec<usize> = (0..nc)
            .map(|c| {
                let tag = self.mesh.cell_tags[c];
                self.region_materials
                    .iter()
                    .position(|(t, _)| *t == tag)
                    .map_or(0, |k| k + 1)
            })
            .collect();
        let (mut fibres, mut f0, mut families) = (vec![Vec::new(); nc], vec![Vec::new(); nc], 0);
        if let Some(frame) = &self.frame {
            for c in 0..nc {
                cv.reinit(&self.mesh, c)?;
                for qp in 0..cv.nq() {
                    let fr = frame(c, cv.x[qp]);
                    if c == 0 && qp == 0 {
                        families = fr.fibres.len();
                    }
                    if fr.fibres.len() != families {
                        return Err(Error::new(format!(
                            "cell {c}: {} fibre families at an integration point, {families} elsewhere",
                            fr.fibres.len()
                        )));
                    }
                    fibres[c].extend_from_slice(&fr.fibres);
                    if let Some(m) = fr.f0 {
                        let d = crate::material::det(&m);
                        if !d.is_finite() || d <= 0.0 {
                            return Err(Error::new(format!(
                                "cell {c}, point {:?}: initial deformation F0 has det {d:e} (must be positive)",
                                cv.x[qp]
                            )));
                        }
                        if self.material(materials[c]).is_incompressible() && (d - 1.0).abs() > 1e-8
                        {
                            return Err(Error::new(format!(
                                "cell {c}, point {:?}: initial deformation F0 has det {d:.9} but the incompressible law needs det F0 = 1",
                                cv.x[qp]
                            )));
                        }
                        f0[c].push(m);
                    }
                }
                if !f0[c].is_empty() && f0[c].len() != cv.nq() {
                    return Err(Error::new(format!(
                        "cell {c}: initial deformation given at some integration points only"
                    )));
                }
            }
        }
        Ok(Frames {
            materials,
            fibres,
            families,
            f0,
        })
    }

    /// Residual and, with `jacobian`, the Jacobian (into `w.a`) at load factor s, with
    /// the dead nodal forces `nodal`.
    fn assemble(
        &self,
        w: &mut Work,
        u: &[f64],
        s: f64,
        nodal: &[(usize, [f64; 3])],
        r: &mut [f64],
        jacobian: bool,
    ) -> Result<(), Error> {
        r.fill(0.0);
        if jacobian {
            w.a.clear();
        }
        let Frames {
            materials: mats,
            fibres,
            families,
            f0,
        } = &w.frames;
        let families = *families;
        let body_force = self.body_force.map(|v| v * s);
        let body_force_field = self.body_force_field.as_deref().map(|f| (f, s));
        // the laws of the cells' entries (plain data: the threads share them)
        let laws: Vec<&Material> = (0..=self.region_materials.len())
            .map(|k| self.material(k))
            .collect();
        let a = if jacobian { Some(&mut w.a) } else { None };
        assemble_parallel(&w.cache, &w.dm, u, a, r, self.threads, || {
            |cv: &CellValues, l: &mut Local| {
                element(
                    &Params {
                        material: laws[mats[cv.cell]],
                        fibres: &fibres[cv.cell],
                        families,
                        f0: &f0[cv.cell],
                        body_force,
                        body_force_field,
                        jacobian,
                    },
                    cv,
                    l,
                )
            }
        })?;
        for (facets, p) in &self.pressures {
            assemble_facets(
                &self.mesh,
                &w.dm,
                &mut w.fv,
                facets,
                u,
                if jacobian { Some(&mut w.a) } else { None },
                r,
                |fv, l| follower_pressure(p * s, fv, l),
            )?;
        }
        // the cavity's pressure (not scaled by the load factor)
        if let (Some(vc), true) = (&self.volume, w.p0 != 0.0) {
            let p0 = w.p0;
            assemble_facets(
                &self.mesh,
                &w.dm,
                &mut w.fv,
                &vc.facets,
                u,
                if jacobian { Some(&mut w.a) } else { None },
                r,
                |fv, l| follower_pressure(p0, fv, l),
            )?;
        }
        // dead tractions: −∫_Γ₀ s t₀·w dΓ₀
        for (facets, t) in &self.tractions {
            assemble_facets(&self.mesh, &w.dm, &mut w.fv, facets, u, None, r, |fv, l| {
                for q in 0..fv.nq() {
                    let tq = t(fv.x[q]);
                    for i in 0..fv.tab().nv {
                        let wq = s * fv.phi(q, i) * fv.jxw[q];
                        for a in 0..fv.dim {
                            l.re[i * fv.dim + a] -= wq * tq[a];
                        }
                    }
                }
            })?;
        }
        add_nodal_forces(w.dm.dim, nodal, r);
        for seat in &self.seats {
            seat.add(w.dm.dim, u, r, if jacobian { Some(&mut w.a) } else { None });
        }
        if let Some(k) = r.iter().position(|v| !v.is_finite()) {
            return Err(Error::new(format!(
                "non-finite residual at DOF {k} (an inverted element?)"
            )));
        }
        Ok(())
    }

    /// `S(u) = ∫_Γ x·n dΓ` over the cavity's region on the current configuration, and the
    /// residual of a unit follower pressure there, `∫_Γ φ n dΓ` ([`VolumeConstraint`]).
    fn cavity_integrals(&self, w: &mut Work, u: &[f64]) -> Result<(f64, Vec<f64>), Error> {
        let Some(vc) = &self.volume else {
            return Ok((0.0, Vec::new()));
        };
        let mut unit = vec![0.0; u.len()];
        assemble_facets(
            &self.mesh,
            &w.dm,
            &mut w.fv,
            &vc.facets,
            u,
            None,
            &mut unit,
            |fv, l| follower_pressure(1.0, fv, l),
        )?;
        let mut integral = 0.0;
        let mut none = vec![0.0; u.len()];
        assemble_facets(
            &self.mesh,
            &w.dm,
            &mut w.fv,
            &vc.facets,
            u,
            None,
            &mut none,
            |fv, l| {
                let (nv, d) = (fv.tab().nv, fv.dim);
                for q in 0..fv.nq() {
                    let (_, nda) = current_area(fv, l.state, q);
                    let mut x = fv.x[q];
                    for i in 0..nv {
                        for a in 0..d {
                            x[a] += fv.phi(q, i) * l.state[i * d + a];
                        }
                    }
                    integral += (0..d).map(|a| x[a] * nda[a]).sum::<f64>();
                }
            },
        )?;
        Ok((integral, unit))
    }

    /// The cavity's volume change `ΔV` and its gradient `G` at `u` ([`VolumeConstraint`]).
    fn cavity(&self, w: &mut Work, u: &[f64]) -> Result<(f64, Vec<f64>), Error> {
        let (integral, mut g) = self.cavity_integrals(w, u)?;
        g.iter_mut().for_each(|v| *v = -*v);
        Ok((-(integral - w.s0) / w.dm.dim as f64, g))
    }

    /// Solve at load factors `i/increments`, `i = 1..=increments`.
    pub fn solve(self, increments: usize) -> Result<Outcome, Error> {
        let n = increments.max(1);
        let mut solver = SolidSolver::new(self)?;
        for i in 1..=n {
            solver.begin_step(i as f64 / n as f64)?;
            solver.solve()?;
            solver.commit()?;
        }
        Ok(solver.outcome())
    }

    /// Whether the Jacobian is symmetric once the held DOFs are eliminated. The laws are
    /// hyperelastic (their part is symmetric, tested); a follower pressure's stiffness in
    /// general is not, but it is when the loaded surface's edges cannot move normal to it
    /// (the quarter tube's). Checked once, under load, on the pressure stiffness alone
    /// (relative to its own size: in a stiff solid it is small against the material part
    /// but not against the response).
    fn symmetric_load_stiffness(
        &self,
        w: &mut Work,
        u: &[f64],
        s: f64,
        cons: &Constraints,
    ) -> Result<bool, String> {
        if self.pressures.is_empty() {
            return Ok(true);
        }
        let mut b = SparseMatrix::zeros(w.a.pattern.clone());
        let mut r = vec![0.0; u.len()];
        for (facets, p) in &self.pressures {
            assemble_facets(
                &self.mesh,
                &w.dm,
                &mut w.fv,
                facets,
                u,
                Some(&mut b),
                &mut r,
                |fv, l| follower_pressure(p * s, fv, l),
            )
            .map_err(|e| e.to_string())?;
        }
        let mut held = vec![false; u.len()];
        for d in cons.cartesian_dofs(&w.dm) {
            held[d] = true;
        }
        Ok(b.asymmetry(&held) <= 1e-10)
    }

    /// Newton at load factor `s` from `u`; the number of iterations, or why it failed.
    #[allow(clippy::too_many_arguments)]
    fn newton(
        &self,
        w: &mut Work,
        u: &mut [f64],
        r: &mut [f64],
        s: f64,
        nodal: &[(usize, [f64; 3])],
        inertia: Option<(&SparseMatrix, &StepTerms)>,
        timing: &mut Timing,
    ) -> Result<usize, String> {
        let n = u.len();
        let cons = (self.constraints)(&w.dm, s);
        cons.set_values(&w.dm, u);
        let (mut reference, mut floor) = (0.0, 0.0);
        let mut prev_norm = f64::INFINITY;
        let mut slow_symmetric = 0;
        let constrained = cons.row_mask(&w.dm);
        // the cavity's volume change and gradient at the iterate ([`VolumeConstraint`]),
        // and how far the mesh lies from the origin (the round-off of its measure)
        let mut cavity: Option<(f64, Vec<f64>)> = None;
        let reach = match self.volume {
            Some(_) => (self.mesh.nodes.iter())
                .map(|x| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt())
                .fold(0.0, f64::max),
            None => 0.0,
        };
        for it in 0..self.max_iterations {
            // modified Newton: the factorization at hand while it contracts fast enough
            let mut fresh = self.reuse_ratio.is_none() || w.factored.is_none();
            let (norm, symmetric) = loop {
                let t = Instant::now();
                let assembled = self.assemble(w, u, s, nodal, r, fresh);
                if let (Ok(()), Some((m, terms))) = (&assembled, inertia) {
                    add_inertia(m, terms, u, r, fresh.then_some(&mut w.a));
                }
                timing.assembly_s += t.elapsed().as_secs_f64();
                assembled.map_err(|e| e.to_string())?;
                r.iter_mut().for_each(|v| *v = -*v);
                if self.volume.is_some() {
                    cavity = Some(self.cavity(w, u).map_err(|e| e.to_string())?);
                }
                if fresh && !w.checked_symmetry && (s != 0.0 || self.pressures.is_empty()) {
                    w.checked_symmetry = true;
                    if !(cons.is_cartesian() && self.symmetric_load_stiffness(w, u, s, &cons)?) {
                        w.ldlt = None;
                    }
                }
                let symmetric = w.checked_symmetry && w.use_ldlt && w.ldlt.is_some();
                if !fresh && w.factored != Some(symmetric) {
                    // the factorization at hand is of the other kind
                    fresh = true;
                    continue;
                }
                match (symmetric, fresh) {
                    (true, true) => {
                        cons.apply_matrix_symmetric(&w.dm, &mut w.a)
                            .map_err(|e| e.to_string())?;
                        cons.apply_rhs_symmetric(&w.dm, r, u);
                    }
                    (true, false) => cons.apply_rhs_symmetric(&w.dm, r, u),
                    (false, true) => cons.apply(&w.dm, &mut w.a, r, u),
                    (false, false) => cons.apply_rhs(&w.dm, r, u),
                }
                // momentum in force units, the incompressibility ∫ q (J − 1) weighted by
                // the modulus so that both count alike
                let nv = w.dm.num_velocity_dofs();
                let norm = (r[..nv].iter().map(|v| v * v).sum::<f64>()
                    + r[nv..].iter().map(|v| (w.modulus * v).powi(2)).sum::<f64>())
                .sqrt();
                let slow = self.reuse_ratio.is_some_and(|q| norm > q * prev_norm);
                if !fresh && it > 0 && slow {
                    // too slow a contraction: the Jacobian of this iterate
                    fresh = true;
                    continue;
                }
                break (norm, symmetric);
            };
            if it == 0 {
                reference = match w.step_reference {
                    (Some(r), true) => norm.max(r),
                    _ => norm.max(1e-300),
                };
                w.step_reference.0.get_or_insert(reference);
                // a dynamic step's residual is the difference of the inertia terms
                // c_m M u and b, large for short steps: round-off of their size is
                // convergence
                if let Some((m, terms)) = inertia {
                    floor = 1e-12 * inertia_size(m, terms, u);
                }
            }
            let roundoff = residual_roundoff(w, u, &constrained);
            // at the round-off floor only where Newton has stopped contracting: the
            // floor bounds the round-off from above (the stall sits 10²–10³ below it),
            // so a residual still falling fast goes on to rtol
            let stalled = it > 0 && norm > 0.25 * prev_norm;
            // the cavity's volume held to round-off of its measure (the region's area
            // times its distance from the origin and the solid's size: S sums x·n)
            let volume_held = cavity.as_ref().is_none_or(|(dv, g)| {
                dv.abs() <= 1e-12 * g.iter().map(|v| v.abs()).sum::<f64>() * (w.size + reach)
            });
            if volume_held
                && (norm <= self.rtol * reference || norm <= floor || (stalled && norm <= roundoff))
            {
                return Ok(it);
            }
            // symmetric corrections that contract slowly are not Newton's (a regularized
            // LDLᵀ of an ill-conditioned stiffness): the LU takes over now, not after
            // max_iterations
            slow_symmetric = match symmetric && norm > 0.5 * prev_norm {
                true => slow_symmetric + 1,
                false => 0,
            };
            if slow_symmetric == 3 {
                return Err(format!(
                    "the symmetric corrections contract slowly (residual {norm:.3e} after {} iterations, first {reference:.3e})",
                    it + 1
                ));
            }
            prev_norm = norm;
            match (&mut w.ldlt, symmetric) {
                (Some((ldlt, signs)), true) => {
                    if fresh {
                        let mut sg = signs.clone();
                        for d in cons.cartesian_dofs(&w.dm) {
                            sg[d] = 1;
                        }
                        ldlt.factor(&w.a, &sg).map_err(|e| e.to_string())?;
                        if self.reuse_ratio.is_some() {
                            w.factored_from.clone_from(&w.a.values);
                            w.factored_signs = sg;
                        }
                    }
                    ldlt.solve_in_place(r).map_err(|e| e.to_string())?
                }
                _ => {
                    if fresh {
                        w.lu.factor(&w.a).map_err(|e| e.to_string())?;
                        if self.reuse_ratio.is_some() {
                            w.factored_from.clone_from(&w.a.values);
                        }
                    }
                    w.lu.solve_in_place(r).map_err(|e| e.to_string())?
                }
            }
            if fresh {
                w.factored = Some(symmetric);
            }
            if let Some((dv, g)) = &cavity {
                // (a dynamic step's residual carries the loads weighted by c_k)
                let weight = inertia.map_or(1.0, |(_, t)| t.c_k);
                w.p0 += bordered_correction(w, &cons, symmetric, u, (*dv, g, weight), r)?;
            }
            let mut step: f64 = 0.0;
            for i in 0..n {
                u[i] += r[i];
                if i < w.dm.num_velocity_dofs() {
                    step = step.max(r[i].abs());
                }
            }
            // an exact (LU) correction at round-off of the geometry is convergence: a
            // stiff solid under a small load has its residual at round-off of G before
            // rtol is met
            if fresh && !symmetric && step <= 1e-14 * w.size {
                return Ok(it + 1);
            }
            if it + 1 == self.max_iterations {
                return Err(format!(
                    "no convergence in {} Newton iterations (residual {norm:.3e}, first {reference:.3e})",
                    self.max_iterations
                ));
            }
        }
        Err(format!(
            "no convergence in {} Newton iterations",
            self.max_iterations
        ))
    }

    /// Cauchy stress `σ = τ(F) − p I` (compressible laws: `σ(F)`) at every integration
    /// point of the state `u`.
    pub fn point_stresses(&self, dm: &DofMap, u: &[f64]) -> Result<Vec<PointStress>, Error> {
        let mut cv = self.cell_values(dm);
        let fr = self.frames(&mut cv)?;
        let mut out = Vec::new();
        for c in 0..self.mesh.num_cells() {
            cv.reinit(&self.mesh, c)?;
            let mat = self.material(fr.materials[c]);
            let nodes = dm.cell_vnodes(c);
            for q in 0..cv.nq() {
                let fe = deformation_gradient(dm, &cv, u, q);
                let j = crate::material::det(&fe);
                let (f, fib) = fr.at(c, q, fe);
                let (mut sigma, _) = mat.eval(&f, fib);
                if mat.is_incompressible() {
                    let np = cv.np();
                    let p: f64 = (0..np)
                        .map(|k| cv.psi[q * np + k] * u[dm.pressure_dof(c, k)])
                        .sum();
                    for a in 0..3 {
                        sigma[a][a] -= p;
                    }
                }
                let mut x = cv.x[q];
                for (i, &node) in nodes.iter().enumerate() {
                    let phi = cv.phi(q, i);
                    for a in 0..dm.dim {
                        x[a] += phi * u[node * dm.dim + a];
                    }
                }
                out.push(PointStress {
                    cell: c,
                    x,
                    dv: cv.jxw[q] * j,
                    sigma,
                    j,
                });
            }
        }
        Ok(out)
    }
}

/// The solid, one load step at a time. A step goes from the committed load factor to the
/// one given to [`begin_step`](Self::begin_step); [`solve`](Self::solve) gets there by
/// Newton with cutback; [`commit`](Self::commit) accepts it and
/// [`rollback`](Self::rollback) returns to its start. The mesh, spaces, pattern and
/// symbolic factorizations are built once in [`new`](Self::new).
pub struct SolidSolver {
    pub problem: Problem,
    w: Work,
    /// the current iterate (displacements node-major, then pressures) and its load factor
    u: Vec<f64>,
    s: f64,
    /// the committed state and load factor (the start of the step)
    u_n: Vec<f64>,
    s_n: f64,
    /// the cavity's pressure ([`VolumeConstraint`]): current iterate, last commit, the
    /// step's last converged solve
    p0: f64,
    p0_n: f64,
    last_p0: f64,
    /// the step's load factor, once begun
    target: Option<f64>,
    /// interface forces at the step's end and at the committed step
    forces: NodalForces,
    forces_n: NodalForces,
    r: Vec<f64>,
    steps_done: usize,
    increments: usize,
    newton_iterations: usize,
    cutbacks: usize,
    timing: Timing,
    fallbacks: Vec<String>,
    worst_volume: f64,
    /// the LU holds the Jacobian of the last [`SolidSolver::newton_iteration`]
    kept: bool,
    /// the last converged state of the step begun: a rolled-back step's Newton starts
    /// there (a coupling iteration's loads change a little between iterations)
    last: Option<Vec<f64>>,
    /// a dynamic problem's mass, committed rates and residual
    inertia: Option<Inertia>,
    /// the terms of the dynamic step begun
    terms: Option<StepTerms>,
}

impl SolidSolver {
    /// Set the problem up: spaces, frames at the integration points (checked), pattern,
    /// factorizations; the state is the undeformed body at load factor 0.
    pub fn new(problem: Problem) -> Result<SolidSolver, Error> {
        let mut w = problem.work()?;
        let n = w.dm.num_dofs();
        w.s0 = problem.cavity_integrals(&mut w, &vec![0.0; n])?.0;
        let inertia = match problem.dynamics {
            Some(scheme) => Some(problem.inertia(&mut w, scheme)?),
            None => None,
        };
        Ok(SolidSolver {
            problem,
            w,
            u: vec![0.0; n],
            s: 0.0,
            u_n: vec![0.0; n],
            s_n: 0.0,
            p0: 0.0,
            p0_n: 0.0,
            last_p0: 0.0,
            target: None,
            forces: Vec::new(),
            forces_n: Vec::new(),
            r: vec![0.0; n],
            steps_done: 0,
            increments: 0,
            newton_iterations: 0,
            cutbacks: 0,
            timing: Timing::default(),
            fallbacks: Vec::new(),
            worst_volume: 0.0,
            kept: false,
            last: None,
            inertia,
            terms: None,
        })
    }

    pub fn dofmap(&self) -> &DofMap {
        &self.w.dm
    }

    /// The cavity's pressure `p₀` and volume change at the current iterate
    /// ([`VolumeConstraint`]); None without one.
    pub fn cavity(&mut self) -> Result<Option<(f64, f64)>, Error> {
        if self.problem.volume.is_none() {
            return Ok(None);
        }
        let (dv, _) = self.problem.cavity(&mut self.w, &self.u)?;
        Ok(Some((self.p0, dv)))
    }

    /// The current state: displacements (node-major, 3 per velocity node), then pressures.
    pub fn state(&self) -> &[f64] {
        &self.u
    }

    /// The load factor of the current state.
    pub fn load_factor(&self) -> f64 {
        self.s
    }

    /// Begin a step to `load_factor` (a first step of 0 solves the initial equilibrium,
    /// e.g. of residual stresses). The interface forces of the step are those of the
    /// last committed step until [`set_interface_forces`](Self::set_interface_forces).
    pub fn begin_step(&mut self, load_factor: f64) -> Result<(), Error> {
        if !load_factor.is_finite() {
            return Err(Error::new(format!(
                "load level {} is {load_factor}: must be finite",
                self.steps_done + 1
            )));
        }
        self.target = Some(load_factor);
        self.kept = false;
        self.last = None;
        self.w.step_reference = (None, false);
        self.terms = None;
        self.forces.clone_from(&self.forces_n);
        Ok(())
    }

    /// Begin a time step of length `dt` to `load_factor` (a dynamic problem, after
    /// [`start_dynamics`](Self::start_dynamics)): the loads act at the step's end, the
    /// inertia by the generalized-α method ([`crate::dynamics`]).
    pub fn begin_dynamic_step(&mut self, load_factor: f64, dt: f64) -> Result<(), Error> {
        let index = self.steps_done;
        let Some(inertia) = &self.inertia else {
            return Err(Error::new(
                "begin_dynamic_step: the problem has no inertia (no density and dynamics)",
            ));
        };
        if !inertia.started {
            return Err(Error::new(
                "begin_dynamic_step: no initial acceleration (start_dynamics first)",
            ));
        }
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(Error::new(format!(
                "time step {}: length {dt}: must be positive",
                index + 1
            )));
        }
        let terms = inertia.step_terms(&self.u_n, dt);
        // Newton from the motion at constant acceleration, u_n + Δt v_n + Δt²/2 a_n; with
        // seats from the committed state: after a leaflet lands on its seat the constant
        // acceleration carries the first iterate far into it (measured: 0.515 of the
        // leaflet's length, an element inverted, in the flexible cavity's step 323)
        let nv = self.w.dm.num_velocity_dofs();
        let seated = !self.problem.seats.is_empty();
        for i in 0..nv {
            self.u[i] = match seated {
                true => self.u_n[i],
                false => self.u_n[i] + dt * inertia.v_n[i] + 0.5 * dt * dt * inertia.a_n[i],
            };
        }
        self.begin_step(load_factor)?;
        // the whole step at once: no load increments within a time step
        self.s = load_factor;
        self.terms = Some(terms);
        Ok(())
    }

    /// Start the motion from the committed state at rest under the loads of
    /// `load_factor`: the consistent initial acceleration and pressure,
    /// `[M Bᵀ; B 0] [a₀; δp] = −R(u₀; s₀)`, the held unknowns not accelerating.
    pub fn start_dynamics(&mut self, load_factor: f64) -> Result<(), Error> {
        if self.target.is_some() {
            return Err(Error::new(
                "start_dynamics: a step is begun (commit or roll it back first)",
            ));
        }
        let Some(inertia) = &mut self.inertia else {
            return Err(Error::new(
                "start_dynamics: the problem has no inertia (no density and dynamics)",
            ));
        };
        let p = &self.problem;
        let w = &mut self.w;
        let cons = (p.constraints)(&w.dm, load_factor);
        cons.set_values(&w.dm, &mut self.u);
        let nodal = self.forces_n.clone();
        let t = Instant::now();
        p.assemble(w, &self.u, load_factor, &nodal, &mut self.r, true)?;
        self.timing.assembly_s += t.elapsed().as_secs_f64();
        // the displacement block of the Jacobian replaced by the mass
        let nv = w.dm.num_velocity_dofs();
        let pattern = w.a.pattern.clone();
        for i in 0..nv {
            for k in pattern.row_ptr[i]..pattern.row_ptr[i + 1] {
                if pattern.col_idx[k] < nv {
                    w.a.values[k] = inertia.mass.values[k];
                }
            }
        }
        let mut x: Vec<f64> = self.r.iter().map(|v| -v).collect();
        cons.apply(&w.dm, &mut w.a, &mut x, &self.u);
        w.lu.factor(&w.a)?;
        // not the Jacobian: modified Newton must not go on with it
        w.factored = None;
        w.lu.solve_in_place(&mut x)?;
        self.kept = false;
        for (k, xk) in x.iter().enumerate().skip(nv) {
            self.u[k] += xk;
        }
        inertia.a_n = x
            .iter()
            .take(nv)
            .copied()
            .chain(std::iter::repeat(0.0))
            .take(x.len())
            .collect();
        inertia.v_n = vec![0.0; x.len()];
        // M a₀ + R(u₀) = 0 on the free unknowns
        let mut ma = vec![0.0; x.len()];
        inertia.mass.mul_vec(&inertia.a_n, &mut ma);
        inertia.r_n = ma.iter().map(|v| -v).collect();
        inertia.started = true;
        self.u_n.clone_from(&self.u);
        self.s = load_factor;
        self.s_n = load_factor;
        Ok(())
    }

    /// Give the committed state the velocity `v` (per unknown, the pressures' ignored) —
    /// an initial velocity, after [`start_dynamics`](Self::start_dynamics) and before the
    /// first step.
    pub fn set_velocity(&mut self, v: &[f64]) -> Result<(), Error> {
        let nv = self.w.dm.num_velocity_dofs();
        let Some(inertia) = self.inertia.as_mut().filter(|i| i.started) else {
            return Err(Error::new(
                "set_velocity: the motion has not started (start_dynamics first)",
            ));
        };
        if v.len() != inertia.v_n.len() || v[..nv].iter().any(|x| !x.is_finite()) {
            return Err(Error::new(format!(
                "set_velocity: {} values for {} unknowns (finite)",
                v.len(),
                inertia.v_n.len()
            )));
        }
        inertia.v_n[..nv].copy_from_slice(&v[..nv]);
        Ok(())
    }

    /// Whether the motion has started ([`start_dynamics`](Self::start_dynamics)).
    pub fn dynamics_started(&self) -> bool {
        self.inertia.as_ref().is_some_and(|i| i.started)
    }

    /// `xᵀ M x` with the consistent mass (None without inertia): twice the kinetic
    /// energy of the velocity `x`, or the mass norm of a displacement.
    pub fn mass_inner(&self, x: &[f64]) -> Option<f64> {
        let inertia = self.inertia.as_ref()?;
        let mut mx = vec![0.0; x.len()];
        inertia.mass.mul_vec(x, &mut mx);
        Some(x.iter().zip(&mx).map(|(a, b)| a * b).sum())
    }

    /// The kinetic energy `½ vᵀ M v` of the committed state (0 without inertia).
    pub fn kinetic_energy(&self) -> f64 {
        self.inertia.as_ref().map_or(0.0, Inertia::kinetic_energy)
    }

    /// The strain energy `∫ W(F F₀) dΩ₀` of the current state ([`Material::energy`]).
    pub fn strain_energy(&mut self) -> Result<f64, Error> {
        let p = &self.problem;
        let w = &mut self.w;
        let fr = &w.frames;
        let mut total = 0.0;
        for c in 0..p.mesh.num_cells() {
            w.cv.reinit(&p.mesh, c)?;
            let mat = p.material(fr.materials[c]);
            for q in 0..w.cv.nq() {
                let fe = deformation_gradient(&w.dm, &w.cv, &self.u, q);
                let (f, fib) = fr.at(c, q, fe);
                total += mat.energy(&f, fib) * w.cv.jxw[q];
            }
        }
        Ok(total)
    }

    /// Dead nodal forces `(velocity node, force)` at the end of the step begun (a
    /// coupled run's interface forces); within the step they are interpolated in the
    /// load factor from the last committed step's.
    pub fn set_interface_forces(&mut self, forces: NodalForces) -> Result<(), Error> {
        let nv = self.w.dm.num_vnodes();
        if let Some((node, _)) = forces.iter().find(|(n, _)| *n >= nv) {
            return Err(Error::new(format!(
                "interface force at velocity node {node}: the solid has {nv}"
            )));
        }
        self.forces = forces;
        Ok(())
    }

    /// The interface forces at load factor `s`: linear in `s` between the committed
    /// step's (zero before any) and the step's.
    fn nodal_forces(&self, s: f64, level: f64) -> NodalForces {
        let w = if level > self.s_n {
            ((s - self.s_n) / (level - self.s_n)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.forces
            .iter()
            .enumerate()
            .map(|(k, &(n, q))| {
                let p = self.forces_n.get(k).map_or([0.0; 3], |f| f.1);
                (n, [0, 1, 2].map(|a| p[a] + w * (q[a] - p[a])))
            })
            .collect()
    }

    /// Solve the step begun from the current iterate: Newton at the step's load factor,
    /// approached in halved increments where Newton fails, down to `min_increment`
    /// (then an error naming the step, the load factor reached and the reason). Returns
    /// the Newton iterations.
    pub fn solve(&mut self) -> Result<usize, Error> {
        let Some(level) = self.target else {
            return Err(Error::new("solve: no step begun (begin_step first)"));
        };
        let index = self.steps_done;
        // the Newton solves below refactor the LU
        self.kept = false;
        let mut ds = level - self.s;
        let mut first = true;
        let mut its = 0;
        // a dynamic step tried from the committed state (after its predictor failed)
        let mut from_committed = false;
        // at least one Newton solve per step (also for an unchanged load factor)
        while first || (level - self.s).abs() > 1e-14 * level.abs().max(1.0) {
            first = false;
            let target = if (level - self.s).abs() <= ds.abs() {
                level
            } else {
                self.s + ds
            };
            let saved = self.u.clone();
            self.w.p0 = self.p0;
            let nodal = self.nodal_forces(target, level);
            let p = &self.problem;
            let inertia = match (&self.inertia, &self.terms) {
                (Some(i), Some(t)) => Some((&i.mass, t)),
                _ => None,
            };
            match p.newton(
                &mut self.w,
                &mut self.u,
                &mut self.r,
                target,
                &nodal,
                inertia,
                &mut self.timing,
            ) {
                Ok(k) => {
                    its += k;
                    self.s = target;
                    self.p0 = self.w.p0;
                    self.increments += 1;
                }
                Err(failure) if self.w.use_ldlt && self.w.ldlt.is_some() => {
                    // the regularized LDLᵀ (an indefinite stiffness: compression,
                    // instability) may stall Newton: retry with the LU
                    self.u = saved;
                    self.w.use_ldlt = false;
                    self.fallbacks
                        .push(format!("load factor {target:.6}: {failure}"));
                    first = true;
                }
                Err(_) if self.terms.is_some() && !from_committed => {
                    // the constant-acceleration predictor can be far off where the step
                    // is long against the periods (a stiff solid): Newton again from the
                    // committed state
                    from_committed = true;
                    self.u.clone_from(&self.u_n);
                    self.p0 = self.p0_n;
                    first = true;
                }
                Err(failure) if self.terms.is_some() => {
                    // a time step is not cut into load increments: the loads of a
                    // dynamic step act at its end
                    self.u = saved;
                    return Err(Error::new(format!(
                        "time step {} (load factor {level:.6}): {failure}; a shorter time step (more scene.steps) may converge",
                        index + 1
                    )));
                }
                Err(failure) => {
                    self.u = saved;
                    ds *= 0.5;
                    self.cutbacks += 1;
                    if ds.abs() < p.min_increment {
                        return Err(Error::new(format!(
                            "load level {} (load factor {level:.6}): stopped at load factor {:.6} trying {target:.6}: {failure}; increment cut below the minimum {:.1e}",
                            index + 1, self.s, p.min_increment
                        )));
                    }
                    first = true;
                }
            }
        }
        self.newton_iterations += its;
        self.last = Some(self.u.clone());
        self.last_p0 = self.p0;
        Ok(its)
    }

    /// One Newton iteration at the step's load factor (no cutback) with the LU of the
    /// Jacobian, factored and kept for [`response`](Self::response): the multiplier solve
    /// goes one iteration at a time. Returns the norm of the constrained residual before
    /// the update.
    pub fn newton_iteration(&mut self) -> Result<f64, Error> {
        let Some(level) = self.target else {
            return Err(Error::new(
                "newton_iteration: no step begun (begin_step first)",
            ));
        };
        let nodal = self.nodal_forces(level, level);
        let p = &self.problem;
        let w = &mut self.w;
        let cons = (p.constraints)(&w.dm, level);
        cons.set_values(&w.dm, &mut self.u);
        let t = Instant::now();
        p.assemble(w, &self.u, level, &nodal, &mut self.r, true)?;
        if let (Some(i), Some(terms)) = (&self.inertia, &self.terms) {
            add_inertia(&i.mass, terms, &self.u, &mut self.r, Some(&mut w.a));
        }
        self.timing.assembly_s += t.elapsed().as_secs_f64();
        self.r.iter_mut().for_each(|v| *v = -*v);
        cons.apply(&w.dm, &mut w.a, &mut self.r, &self.u);
        let norm = self.r.iter().map(|v| v * v).sum::<f64>().sqrt();
        w.lu.factor(&w.a)?;
        w.factored = Some(false);
        w.lu.solve_in_place(&mut self.r)?;
        for (u, d) in self.u.iter_mut().zip(&self.r) {
            *u += d;
        }
        self.kept = true;
        self.s = level;
        self.newton_iterations += 1;
        Ok(norm)
    }

    /// The response of the state to a load `b` per DOF acting at the step's end (a
    /// multiplier direction `C_sᵀ dλ`, or an interface force direction): `K⁻¹ b` with
    /// the Jacobian of the last [`newton_iteration`](Self::newton_iteration), the held
    /// DOFs held; in a dynamic step `(c_k K + c_m M)⁻¹ c_k b` ([`crate::dynamics`]: the
    /// loads enter the averaged residual with `c_k = 1 − α_f`).
    pub fn response(&mut self, b: &[f64]) -> Result<Vec<f64>, Error> {
        let (Some(level), true) = (self.target, self.kept) else {
            return Err(Error::new(
                "response: no Jacobian factored in this step (newton_iteration first)",
            ));
        };
        let cons = (self.problem.constraints)(&self.w.dm, level);
        let c_k = self.terms.as_ref().map_or(1.0, |t| t.c_k);
        let scaled: Vec<f64> = b.iter().map(|v| c_k * v).collect();
        let mut x = cons.response_rhs(&self.w.dm, &scaled, &self.u)?;
        self.w.lu.solve_in_place(&mut x)?;
        Ok(x)
    }

    /// The response of the displacements at an interface's exchange nodes to forces
    /// `df` there (a coupling scheme's interface Jacobian, one direction at a time):
    /// `K⁻¹ df` with the Jacobian of the last
    /// [`newton_iteration`](Self::newton_iteration), dynamic where the step is (the
    /// velocity's response is then `γ/(βΔt)` times it).
    pub fn interface_response(
        &mut self,
        iface: &Interface,
        df: &[[f64; 3]],
    ) -> Result<Vec<[f64; 3]>, Error> {
        if df.len() != iface.nodes.len() {
            return Err(Error::new(format!(
                "interface_response: {} forces for {} exchange nodes",
                df.len(),
                iface.nodes.len()
            )));
        }
        let d = self.w.dm.dim;
        let mut b = vec![0.0; self.u.len()];
        for (&n, f) in iface.nodes.iter().zip(df) {
            for a in 0..d {
                b[n * d + a] = f[a];
            }
        }
        let x = self.response(&b)?;
        Ok(iface.nodes.iter().map(|&n| self.nodal(&x, n)).collect())
    }

    /// Add to the iterate its response to a load `b` per DOF
    /// ([`response`](Self::response)): the monolithic Newton's correction for a change
    /// of the multipliers (`b = −C_sᵀ δλ`, the fictitious domain).
    pub fn add_response(&mut self, b: &[f64]) -> Result<(), Error> {
        let x = self.response(b)?;
        for (u, d) in self.u.iter_mut().zip(&x) {
            *u += d;
        }
        Ok(())
    }

    /// The round-off floor of the residual norm at the iterate, with the Jacobian of the
    /// last [`newton_iteration`](Self::newton_iteration) (`fem::sparse` residual floor,
    /// the incompressibility rows weighted by the modulus, as Newton's stall test has
    /// it): a stiff solid's residual stalls there.
    pub fn roundoff(&self) -> f64 {
        let level = self.target.unwrap_or(self.s);
        let cons = (self.problem.constraints)(&self.w.dm, level);
        residual_roundoff(&self.w, &self.u, &cons.row_mask(&self.w.dm))
    }

    /// The size of a dynamic step's inertia terms at the iterate, `c_m ‖M u‖ + ‖b‖`
    /// (their round-off bounds the residual; 0 in a quasi-static step).
    pub fn inertia_scale(&self) -> f64 {
        match (&self.inertia, &self.terms) {
            (Some(i), Some(t)) => inertia_size(&i.mass, t, &self.u),
            _ => 0.0,
        }
    }

    /// `∂v_{n+1}/∂u_{n+1}` in the step begun of length `dt`: `γ/(βΔt)` in a dynamic step
    /// (the Newmark relations), `1/Δt` in a quasi-static one (backward Euler).
    pub fn velocity_factor(&self, dt: f64) -> f64 {
        match (&self.inertia, &self.terms) {
            (Some(i), Some(t)) => i.scheme.gamma / (i.scheme.beta * t.dt),
            _ => 1.0 / dt,
        }
    }

    /// The velocity at velocity nodes `nodes` over a step of length `dt`: `(u − uⁿ)/Δt`
    /// (the quasi-static solid's, backward Euler in time); in a dynamic step, the
    /// integrator's velocity `v_{n+1}` of the current iterate.
    pub fn node_velocities(&self, nodes: &[usize], dt: f64) -> Vec<[f64; 3]> {
        if let (Some(i), Some(t)) = (&self.inertia, &self.terms) {
            let (_, v) = i.rates(&self.u, &self.u_n, t.dt);
            return nodes.iter().map(|&n| self.nodal(&v, n)).collect();
        }
        nodes
            .iter()
            .map(|&n| {
                let (u, u_n) = (self.nodal(&self.u, n), self.nodal(&self.u_n, n));
                [0, 1, 2].map(|a| (u[a] - u_n[a]) / dt)
            })
            .collect()
    }

    /// With seats ([`crate::seat`]): whether every seat node was on its seat at the
    /// step's start (the committed state), and the deepest a node has sunk into one in
    /// the current iterate; None without seats.
    pub fn seat_state(&self) -> Option<(bool, f64)> {
        let seats = &self.problem.seats;
        let d = self.w.dm.dim;
        (!seats.is_empty()).then(|| {
            let closed = (seats.iter())
                .filter(|s| s.closes)
                .all(|s| s.closed(d, &self.u_n));
            let depth = seats
                .iter()
                .map(|s| s.depth(d, &self.u))
                .fold(0.0, f64::max);
            (closed, depth)
        })
    }

    /// The positions of mesh nodes `nodes` in the committed configuration (the
    /// reference mesh moved by `uⁿ`).
    pub fn committed_positions(&self, nodes: &[usize]) -> Vec<[f64; 3]> {
        let x = &self.problem.mesh.nodes;
        nodes
            .iter()
            .map(|&n| {
                let u = self.nodal(&self.u_n, n);
                [0, 1, 2].map(|a| x[n][a] + u[a])
            })
            .collect()
    }

    /// The displacement of velocity node `n` in `u` (3 components, the third 0 in 2D).
    fn nodal(&self, u: &[f64], n: usize) -> [f64; 3] {
        let d = self.w.dm.dim;
        [0, 1, 2].map(|a| if a < d { u[n * d + a] } else { 0.0 })
    }

    /// The displacement at an interface's exchange nodes.
    pub fn interface_displacement(&self, iface: &Interface) -> Vec<[f64; 3]> {
        iface
            .nodes
            .iter()
            .map(|&n| self.nodal(&self.u, n))
            .collect()
    }

    /// The velocity at an interface's exchange nodes over a step of length `dt`:
    /// `(u − uⁿ)/Δt` (the quasi-static solid's, backward Euler in time); in a dynamic
    /// step, the integrator's velocity `v_{n+1}` of the current iterate.
    pub fn interface_velocity(&self, iface: &Interface, dt: f64) -> Vec<[f64; 3]> {
        self.node_velocities(&iface.nodes, dt)
    }

    /// Back to the start of the step begun (a factorization kept for
    /// [`response`](Self::response) is dropped with the iterate).
    pub fn rollback(&mut self) {
        self.u.clone_from(&self.u_n);
        self.s = self.s_n;
        self.p0 = self.p0_n;
        self.kept = false;
    }

    /// [`rollback`](Self::rollback) for a coupling iteration: the repeated solve's
    /// Newton starts from the step's last converged state if it has one (the loads
    /// change a little between iterations) and measures its convergence against the
    /// first residual of the step's first solve, so it reaches the same solution to the
    /// Newton tolerance, in fewer iterations.
    pub fn rollback_warm(&mut self) {
        self.rollback();
        if let Some(last) = &self.last {
            self.u.clone_from(last);
            self.p0 = self.last_p0;
            self.w.step_reference.1 = true;
        }
    }

    /// The committed state into a checkpoint (`wire::checkpoint`): displacements,
    /// pressures and load factor, the interface forces, the generalized-α history, the
    /// choices of factorization made so far and, with modified Newton, the matrix of the
    /// factorization at hand — so that [`restore_state`](Self::restore_state) continues
    /// with the same iterates to the last bit.
    pub fn save_state(&self, c: &mut wire::checkpoint::Checkpoint) -> Result<(), Error> {
        if self.target.is_some() {
            return Err(Error::new("checkpoint: a step is begun and not committed"));
        }
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        c.put("u", &self.u_n);
        c.put(
            "forces",
            &(self.forces_n.iter())
                .flat_map(|(n, f)| [*n as f64, f[0], f[1], f[2]])
                .collect::<Vec<_>>(),
        );
        if let Some(i) = &self.inertia {
            c.put("v_n", &i.v_n);
            c.put("a_n", &i.a_n);
            c.put("r_n", &i.r_n);
        }
        let w = &self.w;
        c.put("factored_from", &w.factored_from);
        c.put(
            "factored_signs",
            &w.factored_signs
                .iter()
                .map(|&v| v as f64)
                .collect::<Vec<_>>(),
        );
        c.put(
            "scalars",
            &[
                self.s_n,
                self.steps_done as f64,
                flag(self.inertia.as_ref().is_some_and(|i| i.started)),
                flag(w.use_ldlt),
                flag(w.checked_symmetry),
                flag(w.ldlt.is_some()),
                match w.factored {
                    None => -1.0,
                    Some(symmetric) => flag(symmetric),
                },
                self.increments as f64,
                self.newton_iterations as f64,
                self.cutbacks as f64,
                self.worst_volume,
                self.p0_n,
            ],
        );
        Ok(())
    }

    /// Continue from the state [`save_state`](Self::save_state) wrote, before the first
    /// step begun.
    pub fn restore_state(&mut self, c: &wire::checkpoint::Checkpoint) -> Result<(), Error> {
        c.get_into("u", &mut self.u_n)?;
        self.u.clone_from(&self.u_n);
        let forces = c.get("forces", None)?;
        let nn = self.w.dm.num_velocity_dofs() / self.w.dm.dim;
        if forces.len() % 4 != 0 || forces.chunks(4).any(|f| f[0] as usize >= nn) {
            return Err(Error::new(
                "the checkpoint's interface forces do not fit this mesh's nodes",
            ));
        }
        self.forces_n = forces
            .chunks(4)
            .map(|f| (f[0] as usize, [f[1], f[2], f[3]]))
            .collect();
        let s = c.get("scalars", Some(12))?;
        match &mut self.inertia {
            Some(i) => {
                c.get_into("v_n", &mut i.v_n)?;
                c.get_into("a_n", &mut i.a_n)?;
                c.get_into("r_n", &mut i.r_n)?;
                i.started = s[2] != 0.0;
            }
            None if s[2] != 0.0 => {
                return Err(Error::new(
                    "the checkpoint is of a moving solid; this one has no inertia",
                ))
            }
            None => {}
        }
        self.s_n = s[0];
        self.s = s[0];
        self.steps_done = s[1] as usize;
        (self.increments, self.newton_iterations, self.cutbacks) =
            (s[7] as usize, s[8] as usize, s[9] as usize);
        self.worst_volume = s[10];
        (self.p0, self.p0_n) = (s[11], s[11]);
        self.w.p0 = s[11];
        let w = &mut self.w;
        w.use_ldlt = s[3] != 0.0;
        w.checked_symmetry = s[4] != 0.0;
        if s[5] == 0.0 {
            w.ldlt = None;
        }
        w.factored = None;
        let from = c.get("factored_from", None)?;
        if s[6] >= 0.0 && from.len() == w.a.values.len() {
            // the factorization modified Newton goes on using, from its matrix
            // w.a as at the commit: the factored matrix (the round-off floor reads it)
            w.a.values.copy_from_slice(from);
            let symmetric = s[6] != 0.0;
            let signs: Vec<i8> = c
                .get("factored_signs", None)?
                .iter()
                .map(|&v| v as i8)
                .collect();
            let done = match (&mut w.ldlt, symmetric) {
                (Some((ldlt, _)), true) => ldlt.factor(&w.a, &signs),
                (_, true) => Err(Error::new(
                    "the checkpoint's factorization is symmetric, this solid has none",
                )),
                (_, false) => w.lu.factor(&w.a),
            };
            done?;
            w.factored_from = from.to_vec();
            w.factored_signs = signs;
            w.factored = Some(symmetric);
        }
        self.target = None;
        self.terms = None;
        self.last = None;
        self.kept = false;
        Ok(())
    }

    /// Accept the step solved; returns its max |J − 1|.
    pub fn commit(&mut self) -> Result<f64, Error> {
        if self.target.take().is_none() {
            return Err(Error::new("commit: no step begun"));
        }
        let p = &self.problem;
        let incompressible: Vec<bool> = (self.w.frames.materials.iter())
            .map(|&k| p.material(k).is_incompressible())
            .collect();
        let vc = volume_change(
            &p.mesh,
            &self.w.dm,
            &mut self.w.cv,
            &self.u,
            &incompressible,
        )?;
        self.worst_volume = self.worst_volume.max(vc);
        if let (Some(i), Some(t)) = (&mut self.inertia, self.terms.take()) {
            i.commit(&self.u, &self.u_n, &t);
        }
        self.u_n.clone_from(&self.u);
        self.s_n = self.s;
        self.p0_n = self.p0;
        self.forces_n = std::mem::take(&mut self.forces);
        self.steps_done += 1;
        Ok(vc)
    }

    /// The interface forces as the solid's residual carries them at the current load
    /// factor: its nodal-force term assembled on the solid's DOFs (the routine Newton
    /// uses), condensed onto the interface's exchange nodes.
    pub fn interface_load(&self, iface: &Interface) -> Vec<[f64; 3]> {
        let level = self.target.unwrap_or(self.s);
        let mut r = vec![0.0; self.u.len()];
        add_nodal_forces(self.w.dm.dim, &self.nodal_forces(self.s, level), &mut r);
        iface.forces_from_residual(&self.w.dm, &r)
    }

    /// The equilibrium at the interface after a solve: the residual of the solved state
    /// (assembled by the routine Newton uses, the interface forces and in a dynamic step
    /// the inertia included, held DOFs excluded) condensed onto the exchange nodes, its largest nodal norm relative to
    /// the largest interface force. Round-off to Newton's tolerance when the solid
    /// carries the forces it received; 0 without interface forces.
    pub fn interface_imbalance(&mut self, iface: &Interface) -> Result<f64, Error> {
        let level = self.target.unwrap_or(self.s);
        let nodal = self.nodal_forces(self.s, level);
        let norm = |f: &[f64; 3]| f.iter().map(|v| v * v).sum::<f64>().sqrt();
        let scale = nodal.iter().map(|(_, f)| norm(f)).fold(0.0, f64::max);
        if scale == 0.0 {
            return Ok(0.0);
        }
        let p = &self.problem;
        let w = &mut self.w;
        let mut r = vec![0.0; self.u.len()];
        let t = Instant::now();
        p.assemble(w, &self.u, self.s, &nodal, &mut r, false)?;
        if let (Some(i), Some(terms)) = (&self.inertia, &self.terms) {
            // a dynamic step's residual carries the inertia (generalized-α weights),
            // here in force units
            let mut mu = vec![0.0; r.len()];
            i.mass.mul_vec(&self.u, &mut mu);
            for k in 0..r.len() {
                r[k] += (terms.c_m * mu[k] + terms.b[k]) / terms.c_k;
            }
        }
        self.timing.assembly_s += t.elapsed().as_secs_f64();
        (p.constraints)(&w.dm, self.s).apply_rhs(&w.dm, &mut r, &self.u);
        let worst = iface
            .forces_from_residual(&w.dm, &r)
            .iter()
            .map(norm)
            .fold(0.0, f64::max);
        Ok(worst / scale)
    }

    /// Where the time went so far.
    pub fn timing(&self) -> Timing {
        let mut t = self.timing;
        t.factor_s = self.w.lu.stats.factor_s;
        t.solve_s = self.w.lu.stats.solve_s;
        t.factorizations = self.w.lu.stats.factorizations;
        if let Some((l, _)) = &self.w.ldlt {
            t.factor_s += l.stats.factor_s;
            t.solve_s += l.stats.solve_s;
            t.factorizations += l.stats.factorizations;
        }
        t.symmetric = self.w.checked_symmetry && self.w.ldlt.is_some() && self.w.use_ldlt;
        t
    }

    /// Cauchy stresses at every integration point of the current state.
    pub fn point_stresses(&self) -> Result<Vec<PointStress>, Error> {
        self.problem.point_stresses(&self.w.dm, &self.u)
    }

    /// The counts and times of the run so far, and the current state.
    pub fn outcome(self) -> Outcome {
        let timing = self.timing();
        Outcome {
            max_volume_change: self.worst_volume,
            dofmap: self.w.dm,
            state: self.u,
            increments: self.increments,
            newton_iterations: self.newton_iterations,
            cutbacks: self.cutbacks,
            timing,
            fallbacks: self.fallbacks,
        }
    }

    /// Solves, Newton iterations, cutbacks so far, and the LDLᵀ fallbacks.
    pub fn counts(&self) -> (usize, usize, usize, &[String]) {
        (
            self.increments,
            self.newton_iterations,
            self.cutbacks,
            &self.fallbacks,
        )
    }

    /// max |J − 1| over the committed steps.
    pub fn max_volume_change(&self) -> f64 {
        self.worst_volume
    }
}

/// The residual term of dead nodal forces: `r[3 n + a] −= f_a` at velocity node `n`.
/// The dynamic residual and Jacobian of a step from the quasi-static ones:
/// `r ← c_k r + c_m M u + b`, `A ← c_k A + c_m M` ([`crate::dynamics`]).
fn add_inertia(
    m: &SparseMatrix,
    t: &StepTerms,
    u: &[f64],
    r: &mut [f64],
    a: Option<&mut SparseMatrix>,
) {
    let mut mu = vec![0.0; u.len()];
    m.mul_vec(u, &mut mu);
    for i in 0..r.len() {
        r[i] = t.c_k * r[i] + t.c_m * mu[i] + t.b[i];
    }
    if let Some(a) = a {
        for (av, mv) in a.values.iter_mut().zip(&m.values) {
            *av = t.c_k * *av + t.c_m * mv;
        }
    }
}

fn add_nodal_forces(dim: usize, nodal: &[(usize, [f64; 3])], r: &mut [f64]) {
    for (node, force) in nodal {
        for a in 0..dim {
            r[node * dim + a] -= force[a];
        }
    }
}

/// The round-off of the assembled residual at `u` (`fem::sparse` residual floor), weighted
/// as Newton's norm is: below it no iteration gets, whatever rtol asks. The stress of a
/// nearly unloaded solid, G (B − I), carries the round-off ε G whatever u is: the
/// pressure coupling ∫ q div w (the matrix's u–p block) applied to |p| + G gives its
/// size at every node.
fn residual_roundoff(w: &Work, u: &[f64], constrained: &[bool]) -> f64 {
    let nv = w.dm.num_velocity_dofs();
    let sizes: Vec<f64> = (u.iter().enumerate())
        .map(|(i, v)| v.abs() + if i < nv { 0.0 } else { w.modulus })
        .collect();
    w.a.residual_floor(&sizes, |i| match (constrained[i], i < nv) {
        (true, _) => 0.0,
        (false, true) => 1.0,
        (false, false) => w.modulus,
    })
}

/// The size `c_m ‖M u‖ + ‖b‖` of a dynamic step's inertia terms at `u`: a dynamic
/// residual is their difference, large for short steps.
fn inertia_size(mass: &SparseMatrix, terms: &StepTerms, u: &[f64]) -> f64 {
    let mut mu = vec![0.0; u.len()];
    mass.mul_vec(u, &mut mu);
    let size = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    terms.c_m * size(&mu) + size(&terms.b)
}

/// Deformation gradient `F = I + Σ u_i ⊗ ∇_X φ_i` at quadrature point `q` of the current
/// cell values (evaluated on the reference mesh).
pub fn deformation_gradient(dm: &DofMap, cv: &CellValues, u: &[f64], q: usize) -> [[f64; 3]; 3] {
    let mut f = [[0.0; 3]; 3];
    for a in 0..3 {
        f[a][a] = 1.0;
    }
    let d = dm.dim;
    for (i, &node) in dm.cell_vnodes(cv.cell).iter().enumerate() {
        let g = cv.grads[q * cv.nv() + i];
        for a in 0..d {
            for b in 0..d {
                f[a][b] += u[node * d + a] * g[b];
            }
        }
    }
    f
}

/// max |J − 1| over the integration points of the cells `c` with `cells[c]` (those of
/// incompressible laws: a compressible law changes the volume by design).
pub fn volume_change(
    mesh: &Mesh,
    dm: &DofMap,
    cv: &mut CellValues,
    u: &[f64],
    cells: &[bool],
) -> Result<f64, Error> {
    let mut worst: f64 = 0.0;
    for c in (0..mesh.num_cells()).filter(|&c| cells[c]) {
        cv.reinit(mesh, c)?;
        for q in 0..cv.nq() {
            worst =
                worst.max((crate::material::det(&deformation_gradient(dm, cv, u, q)) - 1.0).abs());
        }
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fem::CellShape;

    /// The follower-pressure Jacobian against central differences of its residual.
    #[test]
    fn follower_pressure_jacobian_matches_finite_differences() {
        for shape in [
            CellShape::Hex,
            CellShape::Tet,
            CellShape::Quad,
            CellShape::Tri,
        ] {
            let wall = [mesher::Layer {
                name: "wall".into(),
                thickness: 1.0,
            }];
            let mesh = mesher::quarter_tube(shape, 1.0, 0.5, [1, 2, 1], &wall).unwrap();
            let dm = DofMap::new(&mesh);
            let mut fv = FacetValues::new(&dm.geometry, &dm.element, 5);
            let f = mesh.facets_of("inner").unwrap()[0];
            fv.reinit(&mesh, f.cell, f.facet).unwrap();
            let n = dm.dofs_per_cell();
            let state: Vec<f64> = (0..n)
                .map(|i| 0.05 * ((i * 7919) % 13) as f64 / 13.0)
                .collect();
            let dir: Vec<f64> = (0..n)
                .map(|i| ((i * 104729) % 17) as f64 / 17.0 - 0.5)
                .collect();
            let worst = fem::verify::jacobian_mismatch(&state, &dir, 1e-6, |s: &[f64]| {
                let (mut ke, mut re) = (vec![0.0; n * n], vec![0.0; n]);
                follower_pressure(
                    1.7,
                    &fv,
                    &mut Local {
                        state: s,
                        ke: &mut ke,
                        re: &mut re,
                    },
                );
                (ke, re)
            });
            assert!(worst < 1e-7, "{shape:?}: relative mismatch {worst:.2e}");
        }
    }

    /// The cavity's volume change is exact for a homogeneous dilation of the quarter
    /// tube (the symmetry planes through the axis add nothing to `∮ x·n`), and its
    /// gradient `G` matches central differences of it.
    #[test]
    fn the_cavity_volume_and_its_gradient_are_exact() {
        for shape in [
            CellShape::Quad,
            CellShape::Tri,
            CellShape::Hex,
            CellShape::Tet,
        ] {
            let wall = [mesher::Layer {
                name: "wall".into(),
                thickness: 0.5,
            }];
            let mesh = mesher::quarter_tube(shape, 1.0, 0.5, [2, 3, 1], &wall).unwrap();
            let d = mesh.dim();
            let facets = mesh.facets_of("inner").unwrap();
            let mut p = Problem::new(mesh, Material::NeoHookean { g: 1.0 }, |_, _| {
                Constraints::new(0)
            });
            p.volume = Some(VolumeConstraint {
                region: "inner".into(),
                facets,
            });
            let mut w = p.work().unwrap();
            let n = w.dm.num_dofs();
            w.s0 = p.cavity_integrals(&mut w, &vec![0.0; n]).unwrap().0;
            // the region's share of the cavity's −∮ x·n / d: a quarter disc (2D); a quarter
            // cylinder of length 0.5 less its end cap's z = 0.5 share, 0.5 (π/4) / 3 (3D)
            let v0 = -w.s0 / d as f64;
            let pi = std::f64::consts::PI;
            let exact = if d == 2 {
                pi / 4.0
            } else {
                pi / 8.0 - 0.5 * pi / 12.0
            };
            assert!(
                (v0 - exact).abs() < 2e-2 * exact,
                "{shape:?}: {v0} against {exact}"
            );
            // x = (1 + c) X in the cross-section: the area scales by (1 + c)² (2D: the
            // ends of the arc slide on the symmetry lines; in 3D the end cap at z = 0.5
            // would grow, a wall that moves)
            let c = if d == 2 { 0.03 } else { 0.0 };
            let mut u = vec![0.0; n];
            for (k, x) in w.dm.vnode_coords.iter().enumerate() {
                for a in 0..2 {
                    u[k * d + a] = c * x[a];
                }
            }
            let (dv, g) = p.cavity(&mut w, &u).unwrap();
            let expected = ((1.0 + c) * (1.0 + c) - 1.0) * v0;
            assert!(
                (dv - expected).abs() < 1e-14,
                "{shape:?}: {dv} against {expected}"
            );
            // G against central differences along a direction that keeps the region's
            // edges on the walls it meets (the symmetry planes; the end z = 0.5 held)
            let mut dir = fem::verify::sample(n, 3, -0.01, 0.01);
            for (k, x) in w.dm.vnode_coords.iter().enumerate() {
                for a in 0..d {
                    let on_plane = x[a].abs() < 1e-12;
                    if on_plane || (d == 3 && (x[2] - 0.5).abs() < 1e-12) {
                        dir[k * d + a] = 0.0;
                    }
                }
            }
            let h = 1e-6;
            let at = |t: f64, w: &mut Work| {
                let v: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a + t * b).collect();
                p.cavity(w, &v).unwrap().0
            };
            let fd = (at(h, &mut w) - at(-h, &mut w)) / (2.0 * h);
            let an: f64 = g.iter().zip(&dir).map(|(a, b)| a * b).sum();
            assert!(
                (fd - an).abs() < 1e-7 * an.abs().max(1e-3),
                "{shape:?}: {fd} against {an}"
            );
        }
    }
}
