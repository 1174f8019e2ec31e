//! Serve mode: the fluid as a process of a coupled run (launched by the coupler). The
//! coupler's messages are the calls of [`crate::run::FluidRun`] (the solver's
//! lifecycle), through [`wire::serve`]; a single-physics scene gives the standalone
//! numbers.
//!
//! Ready: `steps` (the scene's), `report = ["newton_iterations"]`; with
//! `[serve] interface = REGION`, the coordinates of the region's exchange nodes
//! ([`fem::interface::Interface`]) and `outputs = ["nodal_force"]`: after each StepDone
//! the consistent nodal forces the fluid exerts on each exchange node (3 per node, face
//! bubbles condensed onto the geometry nodes), whose sum is the region's total force.
//! The Ready then also gives `mesh_nodes` and `mesh_checksum` of the reference mesh, for
//! the coupler to check that the grid process deforms this very mesh.
//!
//! Interface data (ALE, two-way): before a Solve the coupler may send a Geometry — the
//! position of every mesh node, 3 per node, from the grid process (eq. 42–43) — and a
//! Velocity — the wall velocity at the exchange nodes, 3 per node, from the solid
//! (eq. 47, v_f = v_s on Γ_fs); a Geometry alone makes the wall move with the mesh (its
//! grid velocity, the time scheme's derivative of the positions). The fluid moves its mesh there (the grid velocity from
//! the positions of the last commit, [`crate::solver::FluidSolver::move_mesh`]), sets
//! the wall velocity on the interface's velocity nodes (extended isoparametrically from
//! the exchange nodes) and solves; a Rollback and a new Geometry/Velocity repeat the step
//! from its start (a coupling iteration). Without them the mesh stays where it is.

use crate::run::FluidRun;
use crate::scene::Scene;
use fem::Error;
use std::path::PathBuf;
use std::time::Duration;
use wire::serve::{Lifecycle, Participant, Ready};
use wire::{Kind, Message};

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str =
    "fluid protocol=2 capabilities=setup,step,rollback,checkpoint,summary,nodal_force,geometry,velocity,multiplier,compliance_operator";

/// The Setup: the scene, the output directory, the interface.
fn setup(text: &str, out: Option<PathBuf>) -> Result<FluidRun, String> {
    let scene = Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0)?;
    let region = wire::serve::serve_key(text, "interface");
    let immersed = wire::serve::serve_key(text, "immersed");
    if scene.fluid.mesh_motion.is_some() && (region.is_some() || immersed.is_some()) {
        return Err(
            "fluid.mesh_motion translates the mesh of a fluid alone; in a coupled scene the coupler moves it (the grid process, or the fixed mesh of a fictitious-domain scene): leave mesh_motion out".into(),
        );
    }
    let mut run = FluidRun::new(&scene, out.as_deref())
        .map_err(|e| e.0)?
        .with_interface(region.as_deref())
        .map_err(|e| format!("[serve] {e}"))?;
    if let Some(kind) = immersed {
        if kind != "polyline" {
            return Err(format!(
                "[serve] immersed = {kind:?}: allowed \"polyline\" (a 2D fluid's immersed interface)"
            ));
        }
        let t: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let gauss = t["serve"]
            .get("gauss")
            .and_then(|g| g.as_integer())
            .unwrap_or(3);
        if !(1..=10).contains(&gauss) {
            return Err(format!(
                "[serve] gauss = {gauss}: allowed 1..=10 Gauss points per segment"
            ));
        }
        if run.solver.mesh.dim() != 2 {
            return Err(
                "[serve] immersed: a polyline is the interface of a 2D fluid (scene.dim = 2)"
                    .into(),
            );
        }
        let mut coupled = crate::immersed::Coupled::new(&run.solver.mesh, gauss as usize);
        coupled.per_cell = match wire::serve::serve_key(text, "quadrature").as_deref() {
            None | Some("segment") => false,
            Some("cell") => true,
            Some(v) => {
                return Err(format!(
                    "[serve] quadrature = {v:?}: allowed \"segment\" (Gauss points per segment) or \"cell\" (per piece of a segment in one cell)"
                ))
            }
        };
        coupled.operator = wire::serve::compliance_operator(text)?;
        run.immersed = Some(coupled);
    }
    Ok(run)
}

impl Participant for FluidRun {
    fn ready(&self) -> Ready {
        if let Some(i) = &self.immersed {
            return Ready {
                steps: self.steps(),
                report: vec![
                    "residual".into(),
                    "converged".into(),
                    "speed".into(),
                    "updated".into(),
                ],
                outputs: match i.operator {
                    true => vec![Kind::Velocity],
                    false => vec![Kind::Velocity, Kind::Compliance],
                },
                interface: "immersed".into(),
                ..Ready::default()
            };
        }
        let iface = self.interface.as_ref();
        Ready {
            steps: self.steps(),
            report: vec!["newton_iterations".into()],
            outputs: iface.map_or(Vec::new(), |_| vec![Kind::NodalForce]),
            interface: iface.map_or(String::new(), |i| i.region.clone()),
            coordinates: iface.map_or(Vec::new(), |_| self.interface_coordinates.clone()),
            mesh_nodes: iface.map_or(0, |_| self.solver.mesh.nodes.len()),
            mesh_checksum: iface.map_or(0, |_| self.reference_checksum),
        }
    }

    fn apply_compliance(&mut self, d: &[f64]) -> Result<Vec<f64>, String> {
        match &self.immersed {
            Some(i) if i.operator => i.apply_compliance(&mut self.solver, d).map_err(|e| e.0),
            _ => Err(format!(
                "a Compliance request ({} values): the fluid gives its compliance as an operator only with [serve] compliance = \"operator\" in a fictitious-domain run",
                d.len()
            )),
        }
    }

    fn solve_with(&mut self, data: &[Message]) -> Result<Vec<f64>, String> {
        if self.immersed.is_some() {
            return immersed_iteration(self, data);
        }
        take_motion(self, data)?;
        let its = Lifecycle::solve(self).map_err(|e| e.0)?;
        Ok(vec![its as f64])
    }

    fn outputs(&mut self) -> Result<Vec<(Kind, Vec<f64>)>, String> {
        if let Some(i) = &self.immersed {
            let (v, s) = i.outputs(&mut self.solver).map_err(|e| e.0)?;
            let mut out = vec![(Kind::Velocity, v)];
            out.extend(s.map(|s| (Kind::Compliance, s)));
            return Ok(out);
        }
        let Some(iface) = &self.interface else {
            return Ok(Vec::new());
        };
        let forces = self.solver.interface_forces(iface).map_err(|e| e.0)?;
        Ok(vec![(Kind::NodalForce, forces.concat())])
    }
}

/// The coupling iteration's Geometry and Velocity, if sent: the mesh moved and the wall
/// velocity set.
fn take_motion(run: &mut FluidRun, data: &[Message]) -> Result<(), String> {
    let find = |k: Kind| data.iter().find(|m| m.kind() == Some(k));
    if let Some(m) = data
        .iter()
        .find(|m| !matches!(m.kind(), Some(Kind::Geometry | Kind::Velocity)))
    {
        return Err(format!(
            "{}: the fluid takes geometry and velocity only",
            m.kind().expect("validated").name()
        ));
    }
    let (geometry, velocity) = (find(Kind::Geometry), find(Kind::Velocity));
    if geometry.is_none() && velocity.is_none() {
        return Ok(());
    }
    let Some(iface) = &run.interface else {
        return Err(
            "geometry or velocity for a fluid without an interface ([serve] interface)".into(),
        );
    };
    let mesh = &run.solver.mesh;
    let nodes: Vec<[f64; 3]> = match geometry {
        Some(m) if m.numbers.len() != 3 * mesh.nodes.len() => {
            return Err(format!(
                "geometry with {} values for {} mesh nodes (3 per node expected)",
                m.numbers.len(),
                mesh.nodes.len()
            ))
        }
        Some(m) => m.numbers.chunks(3).map(|c| [c[0], c[1], c[2]]).collect(),
        None => mesh.nodes.clone(),
    };
    use crate::solver::Wall;
    let wall = match velocity {
        Some(m) if m.numbers.len() != 3 * iface.len() => {
            return Err(format!(
                "velocity with {} values for {} interface nodes (3 per node expected)",
                m.numbers.len(),
                iface.len()
            ))
        }
        Some(m) => {
            let v: Vec<[f64; 3]> = m.numbers.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            Wall::Given(iface.extend(&v))
        }
        // the wall moves with the mesh
        None => Wall::Mesh(iface.vnodes.clone()),
    };
    let dt = run.dt();
    run.solver
        .set_interface_motion(&nodes, wall, dt)
        .map_err(|e| e.0)
}

/// One Newton iteration of the fictitious-domain scheme ([`crate::immersed::Coupled`]):
/// the Geometries (one per immersed body, at the first iteration of a step), the Response δλ (the others) and the
/// Traction λ.
///
/// A Geometry's text names its body (its process) and, followed by ` closed`, that the
/// body begins the step held on its closing stop: the artificial viscosities that wait
/// for it (`while_closed`) are on in that step.
fn immersed_iteration(run: &mut FluidRun, data: &[Message]) -> Result<Vec<f64>, String> {
    let (mut geometry, mut correction, mut lambda) = (Vec::new(), None, None);
    let (mut bodies, mut closed) = (Vec::new(), Vec::new());
    for m in data {
        match m.kind().expect("validated") {
            // one per immersed body, in order
            Kind::Geometry => {
                geometry.push(&m.numbers[..]);
                let mut words = m.text.split_whitespace();
                let body = words.next().unwrap_or("");
                bodies.push(body);
                match words.next() {
                    None => {}
                    Some("closed") => closed.push(body),
                    Some(w) => {
                        return Err(format!(
                            "Geometry {:?}: \"{w}\" after the body's name (allowed: \"closed\" or nothing)",
                            m.text
                        ))
                    }
                }
            }
            Kind::Response => correction = Some(&m.numbers[..]),
            Kind::Traction => lambda = Some(&m.numbers[..]),
            k => {
                return Err(format!(
                    "{}: the fluid of a fictitious-domain run takes the interface's geometry, the multipliers (traction) and their correction (response) only",
                    k.name()
                ))
            }
        }
    }
    let lambda = lambda.ok_or("Solve without the multipliers (a traction, 2 per segment)")?;
    if !geometry.is_empty() {
        for b in run.solver.artificial_viscosity_bodies() {
            if !bodies.contains(&b) {
                return Err(format!(
                    "fluid.artificial_viscosity: while_closed = \"{b}\": no immersed body of that name (the bodies: {bodies:?})"
                ));
            }
        }
        let before = run.artificial_cells;
        run.artificial_cells = run.solver.set_closed_bodies(&closed);
        if run.artificial_cells != before {
            eprintln!(
                "[fluid] t = {:.4e}: artificial viscosity in {} cells (closed: {closed:?})",
                run.solver.t, run.artificial_cells
            );
        }
        run.artificial_steps += usize::from(run.artificial_cells > 0);
    }
    let i = run.immersed.as_mut().expect("immersed");
    let numbers = i
        .iterate(&mut run.solver, &geometry, correction, lambda)
        .map_err(|e| e.0)?;
    run.last_iterations = i.iterations;
    Ok(numbers.to_vec())
}

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(run_id, name, CAPABILITIES, timeout, setup).map_err(Error::new)
}
