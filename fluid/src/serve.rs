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

use crate::run::FluidRun;
use crate::scene::Scene;
use fem::Error;
use std::path::PathBuf;
use std::time::Duration;
use wire::serve::{Lifecycle, Participant, Ready};
use wire::{Kind, Message};

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str = "fluid protocol=2 capabilities=setup,step,summary,nodal_force";

/// The Setup: the scene, the output directory, the interface.
fn setup(text: &str, out: Option<PathBuf>) -> Result<FluidRun, String> {
    let scene = Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0)?;
    let region = wire::serve::serve_key(text, "interface");
    FluidRun::new(&scene, out.as_deref())
        .map_err(|e| e.0)?
        .with_interface(region.as_deref())
        .map_err(|e| format!("[serve] {e}"))
}

impl Participant for FluidRun {
    fn ready(&self) -> Ready {
        let iface = self.interface.as_ref();
        Ready {
            steps: self.steps(),
            report: vec!["newton_iterations".into()],
            outputs: iface.map_or(Vec::new(), |_| vec![Kind::NodalForce]),
            interface: iface.map_or(String::new(), |i| i.region.clone()),
            coordinates: iface.map_or(Vec::new(), |i| i.coordinates(&self.solver.mesh)),
        }
    }

    fn solve_with(&mut self, data: &[Message]) -> Result<Vec<f64>, String> {
        if let Some(m) = data.first() {
            return Err(format!(
                "{} for a fluid on a fixed mesh (it takes no interface data)",
                m.kind().expect("validated").name()
            ));
        }
        let its = Lifecycle::solve(self).map_err(|e| e.0)?;
        Ok(vec![its as f64])
    }

    fn outputs(&mut self) -> Result<Vec<(Kind, Vec<f64>)>, String> {
        let Some(iface) = &self.interface else {
            return Ok(Vec::new());
        };
        let forces = self.solver.interface_forces(iface).map_err(|e| e.0)?;
        Ok(vec![(Kind::NodalForce, forces.concat())])
    }
}

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(run_id, name, CAPABILITIES, timeout, setup).map_err(Error::new)
}
