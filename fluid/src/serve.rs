//! Serve mode: the fluid as a process of a coupled run (launched by the coupler), the
//! conversation of [`wire::serve`]. Each time step's StepDone carries `[Newton
//! iterations]`; the run is the standalone [`crate::solver::run`], so a single-physics
//! scene gives the same numbers either way.
//!
//! With `[serve] interface = REGION` the Ready carries the coordinates of the region's
//! (geometry) nodes, and after each step a Traction message carries the force the fluid
//! exerts on each of them ([`crate::solver::FluidSolver::boundary_forces`], 3 per node,
//! in that order): consistent nodal forces whose sum is the region's total force.

use crate::scene::Scene;
use crate::solver::{build_mesh, run_with};
use fem::Error;
use std::collections::HashMap;
use std::time::Duration;
use wire::Kind;

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str = "fluid protocol=1 capabilities=setup,step,summary,traction";

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(
        run_id,
        name,
        CAPABILITIES,
        timeout,
        |text| {
            let scene = Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0)?;
            let region = wire::serve::serve_key(text, "interface");
            let (mut nodes, mut coords) = (Vec::new(), Vec::new());
            if let Some(r) = &region {
                let mesh = build_mesh(&scene).map_err(|e| e.0)?;
                let facets = mesh
                    .facets_of(r)
                    .map_err(|e| format!("[serve] interface = \"{r}\": {e}"))?;
                nodes = facets.iter().flat_map(|f| mesh.facet_node_ids(f)).collect();
                nodes.sort_unstable();
                nodes.dedup();
                coords = nodes.iter().flat_map(|&n| mesh.nodes[n]).collect();
            }
            Ok(((scene, region, nodes), coords))
        },
        |(scene, region, nodes), out, _first, after| {
            let summary = run_with(&scene, out.as_deref(), &mut |f, index, steps, its| {
                let mut outgoing = Vec::new();
                if let Some(r) = &region {
                    let (vnodes, forces) = f.boundary_forces(r)?;
                    let by_node: HashMap<usize, [f64; 3]> =
                        vnodes.into_iter().zip(forces).collect();
                    let flat: Vec<f64> = nodes
                        .iter()
                        .flat_map(|n| by_node.get(n).copied().unwrap_or([0.0; 3]))
                        .collect();
                    outgoing.push((Kind::Traction, flat));
                }
                after(&wire::serve::Report {
                    index,
                    steps,
                    time: f.t,
                    numbers: &[its as f64],
                    outgoing,
                })
                .map(|_| ())
                .map_err(Error::new)
            })
            .map_err(|e| e.0)?;
            Ok(serde_json::to_string_pretty(&summary).expect("summary serializes"))
        },
    )
    .map_err(Error::new)
}
