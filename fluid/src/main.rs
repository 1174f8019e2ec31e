//! `fluid`: run a fluid scene standalone, sweep it in a study, or serve a coupled run.

use wire::cli::{Failure, ProcessCommand, StudyArgs};

const ABOUT: &str = "Incompressible (ALE) Navier-Stokes with Carreau-Yasuda blood on P2+P1 / Q2P1 Crouzeix-Raviart elements";
const LONG_ABOUT: &str = "Incompressible (ALE) Navier-Stokes with Carreau-Yasuda blood on P2+P1 / Q2P1 Crouzeix-Raviart elements.\n\nA scene is a TOML file with [scene] and [fluid] sections (see runs/beltrami.toml). The run writes DIR/summary.json (wall time, DOFs, steps, Newton iterations, time in assembly and in the linear solver, and errors eps_v, eps_p of eq. 68-69 where the scene has an exact solution) and VTU/PVD files for ParaView.\n\nExit codes: 0 done, 2 a bad argument or scene (one line naming the key and what is allowed), 1 the run failed.";

/// The fluid's study: the common sweep and skew angles.
#[derive(clap::Args, Debug)]
struct FluidStudy {
    #[command(flatten)]
    study: StudyArgs,
    /// Lean angles of the vertical edges in degrees (skewed meshes, Figure 11), comma separated
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0",
        allow_negative_numbers = true
    )]
    angles: Vec<f64>,
}

/// The line a run prints.
fn describe(s: &fluid::run::Summary) -> String {
    let err = s
        .errors
        .map(|e| format!(", eps_v {:.3e}, eps_p {:.3e}", e.eps_v, e.eps_p))
        .unwrap_or_default();
    format!(
        "{}: {} {} cells, {} DOFs, {} steps, {} Newton iterations, {:.2} s (assembly {:.2} s, linear solver {:.2} s){err}",
        s.scene, s.cells, s.shape, s.dofs, s.steps, s.newton_iterations, s.wall_s, s.assembly_s, s.linear_solve_s
    )
}

fn main() -> std::process::ExitCode {
    wire::cli::process_main("fluid", ABOUT, LONG_ABOUT, |command| match command {
        ProcessCommand::Serve(args) => {
            args.run(|id, name, timeout| fluid::serve::serve(id, name, timeout).map_err(|e| e.0))
        }
        ProcessCommand::Study(FluidStudy { study: a, angles }) => {
            let rows = fluid::study::study(&a, &angles).map_err(|e| {
                if e.0.contains(".toml") {
                    Failure::Usage(e.0)
                } else {
                    Failure::Run(e.0)
                }
            })?;
            Ok(a.written(rows.len()))
        }
        ProcessCommand::Run(a) => a.run(
            "fluid",
            fluid::scene::Scene::read,
            fluid::run::FluidRun::new,
            describe,
        ),
    })
}
