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
//! nodal-force term on the solid's DOFs).

use crate::run::SolidRun;
use crate::scene::Scene;
use fem::interface::{total, Interface};
use fem::Error;
use std::path::PathBuf;
use std::time::Duration;
use wire::serve::{Lifecycle, Participant, Ready};
use wire::{Kind, Message};

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str = "solid protocol=2 capabilities=setup,step,summary,nodal_force";

struct Served {
    run: SolidRun,
    interface: Option<Interface>,
}

impl Served {
    fn setup(text: &str, out: Option<PathBuf>) -> Result<Served, String> {
        let scene = Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0)?;
        let region = wire::serve::serve_key(text, "interface");
        if region.is_some() && scene.solid.residual_stress.is_some() {
            return Err("solid.residual_stress: not in a coupled run (its initial equilibrium is a step of its own)".into());
        }
        let run = SolidRun::new(&scene, out.as_deref()).map_err(|e| e.0)?;
        let interface = match region {
            Some(r) => Some(
                Interface::new(&run.solver.problem.mesh, run.solver.dofmap(), &r)
                    .map_err(|e| format!("[serve] {e}"))?,
            ),
            None => None,
        };
        Ok(Served { run, interface })
    }

    /// The step's NodalForce as the solver's interface forces.
    fn take_forces(&mut self, data: &[Message]) -> Result<(), String> {
        let Some(iface) = &self.interface else {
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
        self.run
            .solver
            .set_interface_forces(forces)
            .map_err(|e| e.0)
    }
}

impl Participant for Served {
    type Run = SolidRun;

    fn run(&mut self) -> &mut SolidRun {
        &mut self.run
    }

    fn ready(&self) -> Ready {
        let iface = self.interface.as_ref();
        let mut report = vec!["newton_iterations".to_string(), "load_factor".into()];
        if iface.is_some() {
            report.extend(["x", "y", "z"].map(|a| format!("interface_force_{a}")));
        }
        let mesh = &self.run.solver.problem.mesh;
        Ready {
            steps: self.run.steps(),
            report,
            outputs: Vec::new(),
            interface: iface.map_or(String::new(), |i| i.region.clone()),
            coordinates: iface.map_or(Vec::new(), |i| i.coordinates(mesh)),
        }
    }

    fn solve(&mut self, data: &[Message]) -> Result<Vec<f64>, String> {
        self.take_forces(data)?;
        let its = self.run.solve().map_err(|e| e.0)?;
        let mut numbers = vec![its as f64, self.run.solver.load_factor()];
        if let Some(iface) = &self.interface {
            numbers.extend(total(&self.run.solver.interface_load(iface)));
        }
        Ok(numbers)
    }
}

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(run_id, name, CAPABILITIES, timeout, Served::setup).map_err(Error::new)
}
