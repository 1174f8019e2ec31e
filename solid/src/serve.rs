//! Serve mode: the solid as a process of a coupled run (launched by the coupler). The
//! coupler's messages are the calls of [`crate::run::SolidRun`] (the solver's
//! lifecycle), through [`wire::serve`]; a single-physics scene gives the standalone
//! numbers.
//!
//! Ready: `steps` (the load levels), `report = ["newton_iterations", "load_factor"]`.
//! With `[serve] interface = REGION` the Ready carries the coordinates of the region's
//! exchange nodes ([`fem::interface::Interface`]), each step takes a NodalForce (3 per
//! exchange node, in that order) as dead nodal forces at the step's end (interpolated in
//! the load factor within it), and the report adds `interface_force_x`, `_y`, `_z`: the
//! total interface force as the solid's residual carries it at the solution (its
//! nodal-force term on the solid's DOFs). After each StepDone it sends the interface's
//! Displacement (from the reference configuration) and Velocity at the exchange nodes
//! (3 per node): what the grid and the fluid take in a two-way coupled run (eq. 47).
//! Each coupling iteration brings the fluid's forces on the current configuration
//! (follower loads, recomputed every iteration).
//!
//! With `[serve] immersed = REGION` (the fictitious-domain scheme) the solid is an
//! immersed body ([`crate::immersed`]): Ready `report = ["residual", "converged",
//! "speed"]` (and `"closed"`, `"seat_depth"` with `[[solid.seat]]`), `outputs = ["geometry", "velocity", "compliance"]`, `interface =
//! "polyline"` and the region's vertices (`[serve] segments = "edges"`: the corners of
//! its edges only, [`crate::immersed`]); each Solve brings the multipliers (a Traction,
//! 2 per segment) and, from the second iteration of a step, their correction (a
//! Response), and the solid does one Newton iteration.

use crate::run::SolidRun;
use crate::scene::Scene;
use fem::interface::total;
use fem::Error;
use std::path::PathBuf;
use std::time::Duration;
use wire::serve::{Lifecycle, Participant, Ready};
use wire::{Kind, Message};

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str =
    "solid protocol=2 capabilities=setup,step,rollback,checkpoint,summary,nodal_force,displacement,velocity,multiplier,compliance_operator";

/// The Setup: the scene, the output directory, the interface.
fn setup(text: &str, out: Option<PathBuf>) -> Result<SolidRun, String> {
    let scene = Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0)?;
    let region = wire::serve::serve_key(text, "interface");
    let immersed = wire::serve::serve_key(text, "immersed");
    if region.is_some() && scene.solid.residual_stress.is_some() {
        return Err("solid.residual_stress: not in a coupled run (its initial equilibrium is a step of its own)".into());
    }
    let mut run = SolidRun::new(&scene, out.as_deref())
        .map_err(|e| e.0)?
        .with_interface(region.as_deref())
        .map_err(|e| format!("[serve] {e}"))?;
    if let Some(r) = immersed {
        let per_edge = match wire::serve::serve_key(text, "segments").as_deref() {
            None | Some("nodes") => false,
            Some("edges") => true,
            Some(v) => {
                return Err(format!(
                    "[serve] segments = {v:?}: allowed \"nodes\" (a segment between neighbouring nodes) or \"edges\" (a segment per edge)"
                ))
            }
        };
        let mut im = crate::immersed::Immersed::new(&run.solver.problem.mesh, &r, per_edge)
            .map_err(|e| format!("[serve] {e}"))?;
        im.operator = wire::serve::compliance_operator(text)?;
        run.immersed = Some(im);
    }
    Ok(run)
}

/// One iteration of the immersed solid on the coupler's multipliers.
fn immersed_iteration(run: &mut SolidRun, data: &[Message]) -> Result<Vec<f64>, String> {
    let (lambda, correction) = wire::serve::multipliers(data, "the immersed solid")?;
    let (step, dt) = (Lifecycle::done(run), run.step_length());
    let mut im = run.immersed.take().expect("immersed");
    let out = im.iterate(&mut run.solver, step, dt, lambda, correction);
    run.immersed = Some(im);
    out.map_err(|e| e.0)
}

/// The step's NodalForce as the solver's interface forces.
fn take_forces(run: &mut SolidRun, data: &[Message]) -> Result<(), String> {
    let Some(iface) = &run.interface else {
        return match data.first() {
            Some(m) => Err(format!(
                "{} for a solid without an interface ([serve] interface)",
                m.kind().expect("validated").name()
            )),
            None => Ok(()),
        };
    };
    let m = data
        .iter()
        .find(|m| m.kind() == Some(Kind::NodalForce))
        .ok_or("the coupler sent no nodal_force for the step")?;
    if m.numbers.len() != 3 * iface.len() {
        return Err(format!(
            "nodal_force with {} values for {} interface nodes (3 per node expected)",
            m.numbers.len(),
            iface.len()
        ));
    }
    let forces = iface
        .nodes
        .iter()
        .zip(m.numbers.chunks(3))
        .map(|(&n, c)| (n, [c[0], c[1], c[2]]))
        .collect();
    run.solver.set_interface_forces(forces).map_err(|e| e.0)
}

impl Participant for SolidRun {
    fn ready(&self) -> Ready {
        if let Some(im) = &self.immersed {
            return Ready {
                steps: self.steps(),
                report: match self.solver.problem.seats.is_empty() {
                    true => vec!["residual".into(), "converged".into(), "speed".into()],
                    false => ["residual", "converged", "speed", "closed", "seat_depth"]
                        .map(String::from)
                        .to_vec(),
                },
                outputs: match im.operator {
                    true => vec![Kind::Geometry, Kind::Velocity],
                    false => vec![Kind::Geometry, Kind::Velocity, Kind::Compliance],
                },
                interface: "polyline".into(),
                coordinates: im.geometry(&self.solver),
                ..Ready::default()
            };
        }
        let iface = self.interface.as_ref();
        let mut report = vec!["newton_iterations".to_string(), "load_factor".into()];
        if iface.is_some() {
            report.extend(["x", "y", "z"].map(|a| format!("interface_force_{a}")));
            report.push("interface_imbalance".into());
        }
        if self.solver.problem.volume.is_some() {
            report.extend(["cavity_pressure".into(), "cavity_volume_change".into()]);
        }
        let mesh = &self.solver.problem.mesh;
        Ready {
            steps: self.steps(),
            report,
            outputs: iface.map_or(Vec::new(), |_| vec![Kind::Displacement, Kind::Velocity]),
            interface: iface.map_or(String::new(), |i| i.region.clone()),
            coordinates: iface.map_or(Vec::new(), |i| i.coordinates(mesh)),
            ..Ready::default()
        }
    }

    fn outputs(&mut self) -> Result<Vec<(Kind, Vec<f64>)>, String> {
        if let Some(im) = &self.immersed {
            let (g, s) = im.last.clone().ok_or("outputs before a solve")?;
            let mut out = vec![
                (Kind::Geometry, im.geometry(&self.solver)),
                (Kind::Velocity, g),
            ];
            if !im.operator {
                out.push((Kind::Compliance, s));
            }
            return Ok(out);
        }
        let Some(iface) = &self.interface else {
            return Ok(Vec::new());
        };
        let dt = self.step_length();
        let u = self.solver.interface_displacement(iface);
        let v = self.solver.interface_velocity(iface, dt);
        Ok(vec![
            (Kind::Displacement, u.concat()),
            (Kind::Velocity, v.concat()),
        ])
    }

    fn apply_compliance(&mut self, d: &[f64]) -> Result<Vec<f64>, String> {
        match &self.immersed {
            Some(im) if im.operator => {
                im.apply_compliance(&mut self.solver, d).map_err(|e| e.0)
            }
            _ => Err(format!(
                "a Compliance request ({} values): the solid gives its compliance as an operator only as an immersed body with [serve] compliance = \"operator\"",
                d.len()
            )),
        }
    }

    fn solve_with(&mut self, data: &[Message]) -> Result<Vec<f64>, String> {
        if self.immersed.is_some() {
            return immersed_iteration(self, data);
        }
        take_forces(self, data)?;
        let its = Lifecycle::solve(self).map_err(|e| e.0)?;
        let mut numbers = vec![its as f64, self.solver.load_factor()];
        if let Some(iface) = &self.interface {
            numbers.extend(total(&self.solver.interface_load(iface)));
            let imbalance = self.solver.interface_imbalance(iface).map_err(|e| e.0)?;
            numbers.push(imbalance);
        }
        if let Some((p0, dv)) = self.solver.cavity().map_err(|e| e.0)? {
            numbers.extend([p0, dv]);
        }
        Ok(numbers)
    }
}

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(run_id, name, CAPABILITIES, timeout, setup).map_err(Error::new)
}
