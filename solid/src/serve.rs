//! Serve mode: the solid as a process of a coupled run (launched by the coupler), the
//! conversation of [`wire::serve`]. Each level's StepDone carries
//! `[load factor, max |J − 1|]`; the run is the standalone [`crate::run::run`], so a
//! scene gives the same numbers either way.

use crate::run::run_with;
use crate::scene::Scene;
use fem::Error;
use std::time::Duration;

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str = "solid protocol=1 capabilities=setup,step,summary";

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: Duration) -> Result<(), Error> {
    wire::serve::serve(
        run_id,
        name,
        CAPABILITIES,
        timeout,
        |text| Scene::parse(text, "setup from the coupler", &[]).map_err(|e| e.0),
        |scene, out, after| {
            let summary = run_with(&scene, out.as_deref(), &mut |r| {
                after(&wire::serve::Report {
                    index: r.index,
                    steps: r.levels,
                    time: r.time,
                    numbers: &r.numbers(),
                })
                .map_err(Error::new)
            })
            .map_err(|e| e.0)?;
            Ok(serde_json::to_string_pretty(&summary).expect("summary serializes"))
        },
    )
    .map_err(Error::new)
}
