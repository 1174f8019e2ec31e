//! The fictitious-domain scheme (paper sections 2.4–2.5, eq. 44–53 and 65): a body
//! immersed in the fluid — the valve process's rigid body, or one side of the solid
//! process's flexible leaflet (`solid::immersed`) — coupled through the
//! multiplier λ, the traction on the interface Γ_fd, constant per segment. No grid
//! process: the fluid mesh stays where it is.
//!
//! Per Newton iteration `k` of a step, with `K_f`, `K_s` the processes' Jacobians and
//! `C_f`, `C_s` their coupling operators (DESIGN.md, Coupling):
//!
//! `K_f δv − C_fᵀ δλ = −r_f`,  `K_s δx_s + C_sᵀ δλ = −r_s`,  `C_f δv − C_s δx_s = −(C_f v − C_s x_s)`.
//!
//! Each process does its own Newton update at the multipliers λ_k (`v*`, `x_s*`) and
//! returns its interface velocity (`C_f v*`; the body's `g = C_s x_s*`) and, with its own
//! factorization, its dense interface compliance (`C_f K_f⁻¹ C_fᵀ`, `C_s K_s⁻¹ C_sᵀ`).
//! Eliminating `δv` and `δx_s` exactly leaves the interface system — the multiplier solve:
//!
//! `(C_f K_f⁻¹ C_fᵀ + C_s K_s⁻¹ C_sᵀ) δλ = −(C_f v* − g)`,
//!
//! solved here by a dense LU; `λ_{k+1} = λ_k + δλ` and δλ go back with the next
//! iteration's Traction and Response, and each process adds its response to δλ
//! (`K_f⁻¹ C_fᵀ δλ`, `−K_s⁻¹ C_sᵀ δλ`) before its next Newton update. Over the processes
//! this is the monolithic Newton of fluid, body and constraint: the same iterates to
//! round-off, quadratic convergence (tested against a monolithic assembly in one
//! process).
//!
//! A step has converged when the fluid's residual meets its Newton tolerances, the
//! body's is the round-off of its terms, and either the velocity mismatch
//! `‖C_f v* − g‖` is at most `coupling.tolerance` times the interface's velocity scale
//! (the largest speed of fluid and body times the interface's length) or
//! `coupling.absolute_tolerance`, or the multiplier solve's correction is at most
//! `coupling.tolerance` times the multipliers (a flow at rest behind a closed valve has
//! no velocity scale); the last correction is then not applied. The first iterate of a
//! step's multipliers is the last step's.
//!
//! A body that gives no compliance (a black box: `valve.compliance = false`, or an
//! alternative solid that cannot) is solved for by interface quasi-Newton on the velocity
//! mismatch: its block of the interface system is a multi-secant model `B ≈ C_s K_s⁻¹
//! C_sᵀ = −∂g/∂λ` ([`Secant`]) — the least change of the last step's model that maps
//! every multiplier change `Δλ` of the step to the body's velocity change `−Δg` (zero
//! at the run's first step: the first iterate then holds the body's velocity fixed) —
//! and it gets no Response (it solves at the multipliers it is sent). The fluid's
//! compliance stays exact, so the iteration is Newton's but for the body's model; its
//! iterations are reported beside the interface Newton's.
//!
//! The Geometry each body's interface goes to the fluid with at a step's first
//! iteration carries the body's name, and ` closed` when the body reports (`closed` in
//! its Ready's report: the valve, and a solid with a seat, `solid::seat`) that it begins
//! the step held on its closing stop or seat: the
//! fluid's artificial viscosities that wait for it (`fluid.artificial_viscosity`,
//! `while_closed`) are on in that step (paper section 5.3).
//!
//! Every message is in the log: per iteration the Traction (λ) and Response (δλ) sent,
//! the StepDone residuals, the interface velocities and the compliances received, and a
//! diagnostics record (residuals, mismatch, multiplier-solve time).

use crate::process::Process;
use crate::record::Recorder;
use crate::scheme::{
    commit, output, solve, solve_texts, steps, Checkpoints, OnNonConvergence, Step,
};
use fem::krylov::dot;
use fem::Error;
use serde_json::json;
use std::time::Instant;
use wire::Kind;

/// The scheme's settings (`[coupling]`).
#[derive(Clone, Debug)]
pub struct Settings {
    pub tolerance: f64,
    pub absolute_tolerance: f64,
    pub max_iterations: usize,
    pub on_nonconvergence: OnNonConvergence,
    /// `coupling.multiplier_solve = "krylov"`: the least GMRES residual relative to the
    /// velocity mismatch an inexact Newton correction is solved to (none: the dense LU)
    pub krylov: Option<f64>,
}

/// What a process reports per iteration: the positions of `residual`, `converged`,
/// `speed` in its StepDone, and of `updated` where it reports it (the fluid: whether the
/// iteration updated its state, or only tested a converged residual).
struct Reports([usize; 3], Option<usize>);

impl Reports {
    fn of(p: &Process) -> Result<Reports, Error> {
        let at = |name: &str| {
            p.report_index(name).ok_or_else(|| {
                Error::new(format!(
                    "{}: its Ready reports {:?}; the fictitious-domain scheme needs \"residual\", \"converged\" and \"speed\" (is it a fluid with an immersed interface or a valve?)",
                    p.name, p.ready.report
                ))
            })
        };
        Ok(Reports(
            [at("residual")?, at("converged")?, at("speed")?],
            p.report_index("updated"),
        ))
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The run's statistics.
#[derive(Default)]
struct Stats {
    /// Newton iterations per step
    iterations: Vec<usize>,
    multiplier_s: f64,
    /// per process (the fluid, then the bodies): seconds waited for its replies
    solve_s: Vec<f64>,
    worst_mismatch: f64,
    unconverged: Vec<u64>,
    /// the Krylov multiplier solve: GMRES iterations per step
    krylov_iterations: Vec<usize>,
}

/// The immersed bodies: their multiplier blocks in λ (2 per segment each, in order).
struct Blocks {
    /// (first multiplier, count) per body
    ranges: Vec<(usize, usize)>,
    len: usize,
}

impl Blocks {
    fn of(bodies: &[&mut Process]) -> Result<Blocks, Error> {
        let mut ranges = Vec::new();
        let mut len = 0;
        for b in bodies {
            let vertices = b.ready.coordinates.len() / 3;
            if vertices < 2 {
                return Err(Error::new(format!(
                    "{}: its Ready gives {vertices} interface vertices (a polyline needs at least 2)",
                    b.name
                )));
            }
            // 2 multiplier unknowns per segment (2D)
            let m = 2 * (vertices - 1);
            ranges.push((len, m));
            len += m;
        }
        Ok(Blocks { ranges, len })
    }
}

/// Run the steps of `fluid` and the immersed `bodies` (their multipliers one block
/// after the other).
pub fn fictitious_domain(
    fluid: &mut Process,
    bodies: &mut [&mut Process],
    settings: &Settings,
    rec: &mut Recorder,
    run_id: u64,
    t_end: f64,
    ck: &Checkpoints,
) -> Result<serde_json::Value, Error> {
    for b in bodies.iter() {
        if fluid.ready.steps != b.ready.steps {
            return Err(Error::new(format!(
                "{} takes {} steps, {} takes {}: a coupled run needs the same steps",
                fluid.name, fluid.ready.steps, b.name, b.ready.steps
            )));
        }
    }
    let fr = Reports::of(fluid)?;
    let br = bodies
        .iter()
        .map(|b| Reports::of(b))
        .collect::<Result<Vec<_>, _>>()?;
    let blocks = Blocks::of(bodies)?;
    let m = blocks.len;
    if settings.krylov.is_none() && !fluid.ready.outputs.contains(&Kind::Compliance) {
        return Err(Error::new(format!(
            "{}: its Ready offers {:?} and no compliance; the fictitious-domain scheme needs the fluid's interface compliance (interface quasi-Newton is for black-box bodies)",
            fluid.name, fluid.ready.outputs
        )));
    }
    // the black boxes' multi-secant models
    let mut secants: Vec<Option<Secant>> = bodies
        .iter()
        .zip(&blocks.ranges)
        .map(|(b, &(_, n))| {
            (settings.krylov.is_none() && !b.ready.outputs.contains(&Kind::Compliance))
                .then(|| Secant::new(n))
        })
        .collect();
    let mut lambda = vec![0.0; m];
    let mut stats = Stats {
        solve_s: vec![0.0; 1 + bodies.len()],
        ..Default::default()
    };
    if let Some(c) = &ck.start {
        lambda = c.get("lambda", Some(m)).map_err(Error::new)?.to_vec();
        let s = c.get("stats", Some(3 + bodies.len())).map_err(Error::new)?;
        stats.multiplier_s = s[0];
        stats.worst_mismatch = s[1];
        stats.solve_s = s[2..].to_vec();
        stats.iterations = c
            .get("iterations", None)
            .map_err(Error::new)?
            .iter()
            .map(|&k| k as usize)
            .collect();
        // (none in a checkpoint from before the Krylov solve)
        stats.krylov_iterations = c
            .get("krylov_iterations", None)
            .unwrap_or(&[])
            .iter()
            .map(|&k| k as usize)
            .collect();
        stats.unconverged = c
            .get("unconverged", None)
            .map_err(Error::new)?
            .iter()
            .map(|&k| k as u64)
            .collect();
        for (i, q) in secants.iter_mut().enumerate() {
            if let Some(q) = q {
                let n = q.n;
                q.model = c
                    .get(&format!("secant_{i}"), Some(n * n))
                    .map_err(Error::new)?
                    .to_vec();
            }
        }
    }
    let mut recycled = Recycled::new(m);
    let mut progress = wire::cli::Progress::new();
    for step in steps(t_end, fluid.ready.steps).skip(ck.first()) {
        let its = one_step(
            fluid,
            bodies,
            &fr,
            &br,
            &blocks,
            settings,
            rec,
            run_id,
            step,
            &mut lambda,
            &mut stats,
            &mut secants,
            &mut recycled,
        )?;
        let mut all: Vec<&mut Process> = vec![&mut *fluid];
        all.extend(bodies.iter_mut().map(|b| &mut **b));
        commit(&mut all, rec, run_id, step)?;
        stats.iterations.push(its);
        let n = all[0].ready.steps;
        progress.step(step.index as usize + 1, n, || {
            format!(
                "[coupler] step {}/{n} t = {:.4e}: {its} Newton iterations",
                step.index + 1,
                step.t
            )
        });
        ck.after_commit(&mut all, rec, run_id, step, |c| {
            c.put("lambda", &lambda);
            let mut s = vec![stats.multiplier_s, stats.worst_mismatch];
            s.extend(&stats.solve_s);
            c.put("stats", &s);
            let f = |v: &[usize]| v.iter().map(|&k| k as f64).collect::<Vec<_>>();
            c.put("iterations", &f(&stats.iterations));
            c.put("krylov_iterations", &f(&stats.krylov_iterations));
            let u: Vec<f64> = stats.unconverged.iter().map(|&k| k as f64).collect();
            c.put("unconverged", &u);
            for (i, q) in secants.iter().enumerate() {
                if let Some(q) = q {
                    c.put(&format!("secant_{i}"), &q.model);
                }
            }
            Ok(())
        })?;
    }
    progress.finish();
    let total: usize = stats.iterations.iter().sum();
    let mut solve_s = serde_json::Map::new();
    solve_s.insert(fluid.name.clone(), json!(stats.solve_s[0]));
    for (b, s) in bodies.iter().zip(&stats.solve_s[1..]) {
        solve_s.insert(b.name.clone(), json!(s));
    }
    let segments: serde_json::Map<String, serde_json::Value> = bodies
        .iter()
        .zip(&blocks.ranges)
        .map(|(b, (_, n))| (b.name.clone(), json!(n / 2)))
        .collect();
    Ok(json!({
        "scheme": "fictitious_domain",
        "multipliers": m,
        "segments": segments,
        "quasi_newton": bodies
            .iter()
            .zip(&secants)
            .filter(|(_, q)| q.is_some())
            .map(|(b, _)| b.name.clone())
            .collect::<Vec<_>>(),
        "tolerance": settings.tolerance,
        "absolute_tolerance": settings.absolute_tolerance,
        "newton_iterations": stats.iterations,
        "coupling_iterations": total,
        "iterations_mean": total as f64 / stats.iterations.len().max(1) as f64,
        "iterations_max": stats.iterations.iter().copied().max().unwrap_or(0),
        "unconverged_steps": stats.unconverged,
        "max_final_mismatch": stats.worst_mismatch,
        "multiplier_solve_s": stats.multiplier_s,
        "multiplier_solve": if settings.krylov.is_some() { "krylov" } else { "dense" },
        "krylov_iterations": stats.krylov_iterations,
        "solve_s": solve_s,
    }))
}

/// The Krylov multiplier solve `(Σ_p C_p K_p⁻¹ C_pᵀ) δλ = −gap` by flexible GMRES
/// ([`fem::krylov::fgmres`], preconditioned by the [`Recycled`] directions) to `rtol`
/// of `‖gap‖`: the operator is
/// the processes' compliances applied to each direction — a Compliance request with the
/// direction (the body's block of it to a body) answered by the compliance applied to
/// it, one solve with the process's factors. No dense compliance is formed: the cost
/// is a solve per process per GMRES iteration, for interfaces past the dense limit.
/// A solve that does not reach `rtol` in [`MAX_GMRES`] iterations (or breaks down) is
/// repeated without the recycled directions; one that ends above 1e-2 of `‖gap‖`
/// stops the run, named (a singular or too ill-conditioned interface system: more
/// multipliers than the fluid mesh resolves); between, it is an inexact Newton
/// correction, in the diagnostics.
#[allow(clippy::too_many_arguments)]
fn krylov_solve(
    fluid: &mut Process,
    bodies: &mut [&mut Process],
    blocks: &Blocks,
    rec: &mut Recorder,
    run_id: u64,
    step: Step,
    k: u32,
    gap: &[f64],
    rtol: f64,
    recycled: &mut Recycled,
) -> Result<(Vec<f64>, fem::krylov::Outcome), Error> {
    let m = gap.len();
    let mut pairs = Vec::new();
    let mut apply = |d: &[f64], y: &mut [f64]| -> Result<(), Error> {
        let mut ask = |p: &mut Process, d: &[f64]| -> Result<Vec<f64>, Error> {
            let msg = wire::Message::new(Kind::Compliance, run_id, step.index, step.t, "", d)
                .iteration(k);
            p.send(rec, &msg)?;
            let reply = p.receive(rec, &[Kind::Compliance])?;
            if reply.numbers.len() != d.len() {
                return Err(Error::new(format!(
                    "{}: a compliance applied to {} values has {}",
                    p.name,
                    d.len(),
                    reply.numbers.len()
                )));
            }
            Ok(reply.numbers)
        };
        y.copy_from_slice(&ask(fluid, d)?);
        for (b, &(first, n)) in bodies.iter_mut().zip(&blocks.ranges) {
            for (yi, x) in y[first..first + n]
                .iter_mut()
                .zip(ask(b, &d[first..first + n])?)
            {
                *yi += x;
            }
        }
        pairs.push((d.to_vec(), y.to_vec()));
        Ok(())
    };
    let rhs: Vec<f64> = gap.iter().map(|g| -g).collect();
    let mut dl = vec![0.0; m];
    let mut o = fem::krylov::fgmres(
        &mut apply,
        |v| {
            recycled.precondition(v);
            Ok(())
        },
        &rhs,
        &mut dl,
        rtol,
        m.min(MAX_GMRES),
    )?;
    if !o.converged && !recycled.w.is_empty() {
        // the recycled directions misled it: again without them
        recycled.clear();
        o = fem::krylov::fgmres(
            &mut apply,
            |_| Ok(()),
            &rhs,
            &mut dl,
            rtol,
            m.min(MAX_GMRES),
        )?;
    }
    if !o.converged && !(o.relative_residual <= 1e-2) {
        return Err(Error::new(format!(
            "step {} iteration {k}: the Krylov multiplier solve did not converge: residual {:.2e} of the mismatch after {} GMRES iterations ({m} multipliers; a singular or too ill-conditioned interface system: more multipliers than the fluid mesh resolves?)",
            step.index + 1,
            o.relative_residual,
            o.iterations
        )));
    }
    recycled.renew(pairs, o.iterations, rtol);
    Ok((dl, o))
}

/// The most GMRES iterations of one Krylov multiplier solve (its directions are kept:
/// memory `2 × MAX_GMRES × m`).
const MAX_GMRES: usize = 2000;

/// The Krylov multiplier solve's preconditioner: the interface system's earlier
/// directions `z_i` and their images `w_i = S z_i` (made orthonormal, `z_i` combined
/// alike), `P v = Z Wᵀ v + (v − W Wᵀ v)` — the inverse of `S` as it was, on the span of
/// the images kept, and the identity off it. Kept across the Newton iterations and the
/// steps (the interface system changes little from one to the next), at most `cap`
/// pairs, the newest first: each solve's directions (of the system as it is now)
/// replace what they span of the older ones.
pub struct Recycled {
    z: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
    cap: usize,
    /// GMRES iterations per digit of residual reduction of the solve that began the
    /// pairs kept (the first after they were dropped)
    fresh: f64,
}

impl Recycled {
    pub fn new(m: usize) -> Recycled {
        Recycled {
            z: Vec::new(),
            w: Vec::new(),
            cap: m.min(400),
            fresh: 0.0,
        }
    }

    fn clear(&mut self) {
        self.z.clear();
        self.w.clear();
    }

    /// After a solve of `iterations` to `rtol`: its directions `(z, S z)` first, then
    /// the older pairs where they add to their span, to at most `cap` — unless the older
    /// pairs made the solve take more iterations per digit of `rtol` than the solve that
    /// began them (the system has changed too much: a body moved, the flow turned):
    /// then they are dropped, and this solve begins the pairs kept.
    pub fn renew(&mut self, pairs: Vec<(Vec<f64>, Vec<f64>)>, iterations: usize, rtol: f64) {
        if pairs.is_empty() {
            return;
        }
        let rate = iterations as f64 / (1.0 / rtol).log10().max(1.0);
        if self.w.is_empty() || rate > self.fresh {
            self.clear();
            self.fresh = rate;
        }
        let old: Vec<_> = self.z.drain(..).zip(self.w.drain(..)).collect();
        for (z, w) in pairs.into_iter().chain(old) {
            self.keep(z, w);
        }
    }

    /// `v ← P v`.
    pub fn precondition(&self, v: &mut [f64]) {
        if self.w.is_empty() {
            return;
        }
        let c: Vec<f64> = self.w.iter().map(|w| dot(w, v)).collect();
        for (ci, w) in c.iter().zip(&self.w) {
            for (vi, wi) in v.iter_mut().zip(w) {
                *vi -= ci * wi;
            }
        }
        for (ci, z) in c.iter().zip(&self.z) {
            for (vi, zi) in v.iter_mut().zip(z) {
                *vi += ci * zi;
            }
        }
    }

    /// Keep the pair `(z, w = S z)`: `w` orthogonalized against the images kept (twice,
    /// modified Gram–Schmidt) and normalized, `z` combined alike; a `w` (nearly) in
    /// their span adds nothing and is not kept.
    pub fn keep(&mut self, mut z: Vec<f64>, mut w: Vec<f64>) {
        if self.w.len() >= self.cap {
            return;
        }
        let size = dot(&w, &w).sqrt();
        for _ in 0..2 {
            for (wk, zk) in self.w.iter().zip(&self.z) {
                let c = dot(wk, &w);
                for (a, b) in w.iter_mut().zip(wk) {
                    *a -= c * b;
                }
                for (a, b) in z.iter_mut().zip(zk) {
                    *a -= c * b;
                }
            }
        }
        let left = dot(&w, &w).sqrt();
        if !(left > 1e-10 * size) {
            return;
        }
        w.iter_mut().for_each(|x| *x /= left);
        z.iter_mut().for_each(|x| *x /= left);
        self.w.push(w);
        self.z.push(z);
    }
}

/// The Newton iterations of one step; λ updated. Returns the iterations: those that
/// update the coupled state — the fluid's Newton update, or a multiplier correction
/// sent to every process (an iteration that only tests its converged residuals is not
/// one). A fluid linear in the step (a Stokes or extrapolated-convection fluid)
/// updates once; the later updates are the bodies' nonlinearity, which only the
/// multiplier corrections show.
#[allow(clippy::too_many_arguments)]
fn one_step(
    fluid: &mut Process,
    bodies: &mut [&mut Process],
    fr: &Reports,
    br: &[Reports],
    blocks: &Blocks,
    settings: &Settings,
    rec: &mut Recorder,
    run_id: u64,
    step: Step,
    lambda: &mut [f64],
    stats: &mut Stats,
    secants: &mut [Option<Secant>],
    recycled: &mut Recycled,
) -> Result<usize, Error> {
    let m = lambda.len();
    for q in secants.iter_mut().flatten() {
        q.begin_step();
    }
    let step_at = stats.krylov_iterations.len();
    stats.krylov_iterations.push(0);
    let label = step.index + 1;
    let mut correction: Option<Vec<f64>> = None;
    let mut history = Vec::new();
    let mut updates = 0;
    for k in 0..settings.max_iterations as u32 {
        // the bodies first: the interface of the step, their velocity and compliance
        let (mut geometries, mut names) = (Vec::new(), Vec::new());
        let mut g = vec![0.0; m];
        let mut s = vec![0.0; if settings.krylov.is_some() { 0 } else { m * m }];
        let (mut speed, mut length, mut bodies_converged) = (0.0f64, 0.0, true);
        let mut body_residuals = Vec::new();
        for (i, ((b, r), &(first, n))) in bodies.iter_mut().zip(br).zip(&blocks.ranges).enumerate()
        {
            let waited = b.wait_s;
            let lambda_b = &lambda[first..first + n];
            let mut data = vec![(Kind::Traction, lambda_b.to_vec())];
            if let (Some(dl), None) = (&correction, &secants[i]) {
                data.push((Kind::Response, dl[first..first + n].to_vec()));
            }
            let (done, out) = solve(b, rec, run_id, step, k, &data)?;
            // a valve begun held on its closing stop, a leaflet begun on its seat: the
            // fluid's artificial viscosities that wait for it are on
            if k == 0 {
                let closed = b
                    .report_index("closed")
                    .is_some_and(|i| done.numbers[i] != 0.0);
                names.push(if closed {
                    format!("{} closed", b.name)
                } else {
                    b.name.clone()
                });
            }
            let geometry = output(b, &out, Kind::Geometry, 3 * (n / 2 + 1))?.to_vec();
            let g_b = output(b, &out, Kind::Velocity, n)?;
            g[first..first + n].copy_from_slice(g_b);
            let sb = match &mut secants[i] {
                Some(q) => Some(q.update(lambda_b, g_b)),
                None if settings.krylov.is_some() => None,
                None => Some(output(b, &out, Kind::Compliance, n * n)?),
            };
            for (i, row) in sb.iter().flat_map(|sb| sb.chunks(n)).enumerate() {
                s[(first + i) * m + first..(first + i) * m + first + n].copy_from_slice(row);
            }
            length += geometry
                .chunks(3)
                .collect::<Vec<_>>()
                .windows(2)
                .map(|w| norm(&[w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]]))
                .sum::<f64>();
            speed = speed.max(done.numbers[r.0[2]]);
            bodies_converged &= done.numbers[r.0[1]] != 0.0;
            body_residuals.push(done.numbers[r.0[0]]);
            geometries.push(geometry);
            stats.solve_s[1 + i] += b.wait_s - waited;
        }
        let waited = fluid.wait_s;
        let mut data: Vec<(Kind, &str, &[f64])> = Vec::new();
        if k == 0 {
            data.extend(
                geometries
                    .iter()
                    .zip(&names)
                    .map(|(x, name)| (Kind::Geometry, name.as_str(), &x[..])),
            );
        }
        data.push((Kind::Traction, "", &lambda[..]));
        if let Some(dl) = &correction {
            data.push((Kind::Response, "", &dl[..]));
        }
        let (fdone, fout) = solve_texts(fluid, rec, run_id, step, k, &data)?;
        let v = output(fluid, &fout, Kind::Velocity, m)?;
        let s_fluid = match settings.krylov {
            Some(_) => &[][..],
            None => output(fluid, &fout, Kind::Compliance, m * m)?,
        };
        stats.solve_s[0] += fluid.wait_s - waited;
        let gap: Vec<f64> = v.iter().zip(&g).map(|(a, b)| a - b).collect();
        let f = &fdone.numbers;
        let fluid_updated = fr.1.is_none_or(|i| f[i] != 0.0);
        let speed = f[fr.0[2]].max(speed);
        let mismatch = norm(&gap);
        let allowed = settings
            .absolute_tolerance
            .max(settings.tolerance * speed * length);
        let processes = f[fr.0[1]] != 0.0 && bodies_converged;
        let mut converged = processes && mismatch <= allowed;
        let body_residual = body_residuals.iter().fold(0.0f64, |a, b| a.max(*b));
        history.push((f[fr.0[0]], body_residual, mismatch));
        let mut solve_s = 0.0;
        let mut change = None;
        let mut krylov = None;
        if !converged {
            let started = Instant::now();
            let dl = match settings.krylov {
                Some(floor) => {
                    // inexact Newton: the linear residual a tenth of what the step may
                    // end with, at most 1e-3 of the mismatch (quadratic convergence
                    // kept), at least coupling.krylov_tolerance
                    let rtol = (0.1 * allowed / mismatch.max(1e-300)).min(1e-3).max(floor);
                    let (dl, o) = krylov_solve(
                        fluid, bodies, blocks, rec, run_id, step, k, &gap, rtol, recycled,
                    )?;
                    stats.krylov_iterations[step_at] += o.iterations;
                    krylov = Some(o);
                    dl
                }
                None => {
                    for (a, b) in s.iter_mut().zip(s_fluid) {
                        *a += b;
                    }
                    multiplier_solve(&s, &gap, m)
                        .map_err(|e| Error::new(format!("step {label} iteration {k}: {e}")))?
                }
            };
            solve_s = started.elapsed().as_secs_f64();
            stats.multiplier_s += solve_s;
            // a flow at rest has no velocity scale: then the multipliers' Newton
            // correction against the multipliers says it
            let relative = norm(&dl) / norm(lambda).max(1e-300);
            change = Some(relative);
            converged = processes && (relative <= settings.tolerance || norm(&dl) == 0.0);
            if !converged {
                for (l, d) in lambda.iter_mut().zip(&dl) {
                    *l += d;
                }
                correction = Some(dl);
            }
        }
        updates += usize::from(fluid_updated || !converged);
        rec.diagnostics(&json!({
            "step": step.index,
            "iteration": k,
            "t": step.t,
            "residual": mismatch / (speed * length).max(1e-300),
            "fluid_residual": f[fr.0[0]],
            "body_residuals": body_residuals,
            "mismatch": mismatch,
            "allowed": allowed,
            "multiplier_change": change,
            "multiplier_solve_s": solve_s,
            "krylov_iterations": krylov.map(|o: fem::krylov::Outcome| o.iterations),
            "krylov_residual": krylov.map(|o| o.relative_residual),
            "converged": converged,
        }))?;
        if converged {
            stats.worst_mismatch = stats
                .worst_mismatch
                .max(mismatch / (speed * length).max(1e-300));
            return Ok(updates);
        }
    }
    let h: Vec<String> = history
        .iter()
        .map(|(f, b, g)| format!("({f:.2e}, {b:.2e}, {g:.2e})"))
        .collect();
    let names: Vec<&str> = bodies.iter().map(|b| b.name.as_str()).collect();
    let what = format!(
        "step {label} (t = {}): the fictitious-domain Newton did not converge in {} iterations; (fluid residual, {} residual, velocity mismatch) per iteration: {} (coupling.max_iterations, coupling.tolerance, or coupling.on_nonconvergence = \"continue\")",
        step.t,
        settings.max_iterations,
        names.join("/"),
        h.join(" ")
    );
    match settings.on_nonconvergence {
        OnNonConvergence::Stop => Err(Error::new(what)),
        OnNonConvergence::Continue => {
            eprintln!("[coupler] warning: {what}");
            stats.unconverged.push(label);
            Ok(updates)
        }
    }
}

/// The multiplier solve `S δλ = −gap` (dense LU with partial pivoting), `S` row-major
/// `m × m`; a singular `S` is named.
pub fn multiplier_solve(s: &[f64], gap: &[f64], m: usize) -> Result<Vec<f64>, String> {
    let a = nalgebra::DMatrix::from_row_slice(m, m, s);
    let rhs = nalgebra::DVector::from_iterator(m, gap.iter().map(|g| -g));
    let scale = s.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let lu = a.lu();
    // a pivot at round-off of the largest entry: a multiplier the velocity space
    // cannot resolve
    let u = lu.u();
    let smallest = (0..m)
        .map(|i| u[(i, i)].abs())
        .fold(f64::INFINITY, f64::min);
    if !(smallest > 1e-13 * scale) {
        return Err(format!(
            "the interface compliance (C_f K_f⁻¹ C_fᵀ + C_s K_s⁻¹ C_sᵀ, {m} × {m}) is singular: smallest pivot {smallest:.2e} against its largest entry {scale:.2e} — more multipliers than the fluid mesh resolves (fewer segments, or a finer fluid mesh near the interface)"
        ));
    }
    let x = lu
        .solve(&rhs)
        .ok_or("the interface compliance is singular")?;
    Ok(x.iter().copied().collect())
}

/// The multi-secant model `B` of a black-box body's interface compliance `−∂g/∂λ` (its
/// block, `n × n`, row-major): per step the pairs `(Δλ_i, Δg_i)` of its successive
/// iterates, and `B = B₀ + (−ΔG − B₀ ΔΛ) ΔΛ⁺` — the least change (Frobenius) of the
/// step's prior `B₀` (the last step's model) with `B Δλ_i = −Δg_i` for every pair
/// (generalized Broyden; ΔΛ⁺ the pseudo-inverse, singular values below 1e-10 of the
/// largest dropped, at most `n` newest pairs). For a body linear in λ (the rigid valve
/// within a step) it is exact on the span of the multiplier changes seen.
struct Secant {
    n: usize,
    prior: Vec<f64>,
    model: Vec<f64>,
    pairs: std::collections::VecDeque<(Vec<f64>, Vec<f64>)>,
    last: Option<(Vec<f64>, Vec<f64>)>,
}

impl Secant {
    fn new(n: usize) -> Secant {
        Secant {
            n,
            prior: vec![0.0; n * n],
            model: vec![0.0; n * n],
            pairs: Default::default(),
            last: None,
        }
    }

    fn begin_step(&mut self) {
        self.prior = self.model.clone();
        self.pairs.clear();
        self.last = None;
    }

    /// The model after the iterate `(λ, g)`.
    fn update(&mut self, lambda: &[f64], g: &[f64]) -> &[f64] {
        let n = self.n;
        if let Some((l0, g0)) = self.last.take() {
            let dl: Vec<f64> = lambda.iter().zip(&l0).map(|(a, b)| a - b).collect();
            if norm(&dl) > 0.0 {
                let dg = g.iter().zip(&g0).map(|(a, b)| a - b).collect();
                self.pairs.push_back((dl, dg));
                if self.pairs.len() > n {
                    self.pairs.pop_front();
                }
            }
        }
        self.last = Some((lambda.to_vec(), g.to_vec()));
        let p = self.pairs.len();
        if p == 0 {
            self.model = self.prior.clone();
            return &self.model;
        }
        let dl = nalgebra::DMatrix::from_fn(n, p, |i, j| self.pairs[j].0[i]);
        let dg = nalgebra::DMatrix::from_fn(n, p, |i, j| self.pairs[j].1[i]);
        let b0 = nalgebra::DMatrix::from_row_slice(n, n, &self.prior);
        let svd = dl.clone().svd(true, true);
        let largest = svd.singular_values.max();
        let pinv = svd
            .pseudo_inverse(1e-10 * largest)
            .expect("the SVD has both factors");
        let b = &b0 - (dg + &b0 * &dl) * pinv;
        for r in 0..n {
            for c in 0..n {
                self.model[r * n + c] = b[(r, c)];
            }
        }
        &self.model
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recycled directions of a solve precondition the next solve with the same
    /// operator to one iteration, and with an operator 1 % off to a few.
    #[test]
    fn recycled_directions_precondition_the_next_solve() {
        let m = 30;
        // an ill-conditioned nonsymmetric operator: eigenvalues from 1 down to 1e-3
        let op = |scale: f64| {
            move |x: &[f64], y: &mut [f64]| {
                for i in 0..m {
                    let left = if i > 0 { x[i - 1] } else { 0.0 };
                    y[i] = (1.0 + scale * (i as f64 * 0.7).sin())
                        * 10f64.powf(-3.0 * i as f64 / m as f64)
                        * x[i]
                        + 0.01 * left;
                }
            }
        };
        let b: Vec<f64> = (0..m).map(|i| ((i * 7) % 5) as f64 - 2.0).collect();
        let mut r = Recycled::new(m);
        let mut its = Vec::new();
        for scale in [0.0, 0.0, 0.01] {
            let mut pairs = Vec::new();
            let mut x = vec![0.0; m];
            let o = fem::krylov::fgmres(
                |d, y| {
                    op(scale)(d, y);
                    pairs.push((d.to_vec(), y.to_vec()));
                    Ok(())
                },
                |v| {
                    r.precondition(v);
                    Ok(())
                },
                &b,
                &mut x,
                1e-10,
                m,
            )
            .unwrap();
            assert!(o.converged, "{o:?}");
            r.renew(pairs, o.iterations, 1e-10);
            its.push(o.iterations);
        }
        println!("iterations: {its:?}");
        assert!(its[0] >= 20 && its[1] <= 2 && its[2] <= 8, "{its:?}");
    }
}
