//! Serve mode: the solid as a process of a coupled run (launched by the coupler), the
//! conversation of [`wire::serve`]. Each level's StepDone carries `[load factor,
//! max |J − 1|, ΣF_x, ΣF_y, ΣF_z]` (the last three: the interface forces applied). The run
//! is the standalone [`crate::run::run`], so a single-physics scene gives the same
//! numbers either way.
//!
//! With `[serve] interface = REGION` the Ready carries the coordinates of the region's
//! (geometry) nodes, and each step's Traction message carries the force on each of them
//! (3 per node, in that order), applied as dead nodal forces; between two levels (a
//! cutback) they are interpolated in the load factor.

use crate::run::run_with;
use crate::scene::Scene;
use fem::Error;
use std::cell::RefCell;
use std::time::Duration;
use wire::{Kind, Message};

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str = "solid protocol=1 capabilities=setup,step,summary,traction";

/// The interface of a coupled run: its nodes, and the forces of the previous and the
/// current level.
struct Interface {
    nodes: Vec<usize>,
    prev: Vec<[f64; 3]>,
    next: Vec<[f64; 3]>,
    s_prev: f64,
    s_next: f64,
}

impl Interface {
    /// Take the Traction among a step's messages as the forces of load factor `s`.
    fn take(&mut self, msgs: &[Message], s: f64) -> Result<(), String> {
        let m = msgs
            .iter()
            .find(|m| m.kind() == Some(Kind::Traction))
            .ok_or("the coupler sent no traction for the step")?;
        if m.numbers.len() != 3 * self.nodes.len() {
            return Err(format!(
                "traction with {} values for {} interface nodes (3 per node expected)",
                m.numbers.len(),
                self.nodes.len()
            ));
        }
        self.prev = std::mem::take(&mut self.next);
        self.s_prev = self.s_next;
        self.next = m.numbers.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        self.s_next = s;
        Ok(())
    }

    fn forces(&self, s: f64) -> Vec<(usize, [f64; 3])> {
        let w = if self.s_next > self.s_prev {
            ((s - self.s_prev) / (self.s_next - self.s_prev)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.nodes
            .iter()
            .enumerate()
            .map(|(k, &n)| {
                let p = self.prev.get(k).copied().unwrap_or([0.0; 3]);
                let q = self.next[k];
                (n, [0, 1, 2].map(|a| p[a] + w * (q[a] - p[a])))
            })
            .collect()
    }

    fn total(&self) -> [f64; 3] {
        self.next
            .iter()
            .fold([0.0; 3], |t, f| [t[0] + f[0], t[1] + f[1], t[2] + f[2]])
    }
}

/// The interface nodes (geometry nodes of the region's facets, ascending) and their
/// coordinates, flat.
fn interface_nodes(scene: &Scene, region: &str) -> Result<(Vec<usize>, Vec<f64>), String> {
    let mesh = scene.build_mesh().map_err(|e| e.0)?;
    let facets = mesh
        .facets_of(region)
        .map_err(|e| format!("[serve] interface = \"{region}\": {e}"))?;
    let mut nodes: Vec<usize> = facets.iter().flat_map(|f| mesh.facet_node_ids(f)).collect();
    nodes.sort_unstable();
    nodes.dedup();
    let coords = nodes.iter().flat_map(|&n| mesh.nodes[n]).collect();
    Ok((nodes, coords))
}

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
            let (nodes, coords) = match &region {
                Some(r) => {
                    if scene.solid.residual_stress.is_some() {
                        return Err("solid.residual_stress: not in a coupled run (its initial equilibrium is a step of its own)".into());
                    }
                    interface_nodes(&scene, r)?
                }
                None => (Vec::new(), Vec::new()),
            };
            Ok(((scene, region.is_some(), nodes), coords))
        },
        |(scene, coupled, nodes), out, first, after| {
            let (t_end, steps) = (scene.scene.t_end, scene.scene.steps);
            let factor = |k: usize| {
                scene
                    .solid
                    .load_curve
                    .factor((k + 1) as f64 * t_end / steps as f64, t_end)
            };
            let iface = RefCell::new(Interface {
                nodes,
                prev: Vec::new(),
                next: Vec::new(),
                s_prev: 0.0,
                s_next: 0.0,
            });
            if coupled {
                iface.borrow_mut().take(&first, factor(0))?;
            }
            let forces = |s: f64| iface.borrow().forces(s);
            let summary = run_with(
                &scene,
                out.as_deref(),
                &mut |r| {
                    let t = if coupled { iface.borrow().total() } else { [0.0; 3] };
                    let numbers = [r.load_factor, r.max_volume_change, t[0], t[1], t[2]];
                    let next = after(&wire::serve::Report {
                        index: r.index,
                        steps: r.levels,
                        time: r.time,
                        numbers: &numbers,
                        outgoing: Vec::new(),
                    })
                    .map_err(Error::new)?;
                    if coupled && r.index + 1 < r.levels {
                        iface
                            .borrow_mut()
                            .take(&next, factor(r.index + 1))
                            .map_err(Error::new)?;
                    }
                    Ok(())
                },
                if coupled { Some(&forces) } else { None },
            )
            .map_err(|e| e.0)?;
            Ok(serde_json::to_string_pretty(&summary).expect("summary serializes"))
        },
    )
    .map_err(Error::new)
}
