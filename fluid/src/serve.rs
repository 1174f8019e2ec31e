//! Serve mode: the fluid as a process of a coupled run (launched by the coupler), the
//! conversation of [`wire::serve`]. Each time step's StepDone carries `[Newton
//! iterations]`; the run is the standalone [`crate::solver::run`], so a scene gives the
//! same numbers either way.

use crate::scene::Scene;
use crate::solver::run_with;
use fem::Error;
use std::time::Duration;

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str = "fluid protocol=1 capabilities=setup,step,summary";

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(
        run_id,
        name,
        CAPABILITIES,
        timeout,
        |text| Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0),
        |scene, out, after| {
            let summary = run_with(&scene, out.as_deref(), &mut |index, steps, time, its| {
                after(&wire::serve::Report {
                    index,
                    steps,
                    time,
                    numbers: &[its as f64],
                })
                .map_err(Error::new)
            })
            .map_err(|e| e.0)?;
            Ok(serde_json::to_string_pretty(&summary).expect("summary serializes"))
        },
    )
    .map_err(Error::new)
}
