//! `solid`: run a solid scene standalone, sweep it in a study, or serve a coupled run.

use wire::cli::{Failure, ProcessCommand, StudyArgs};

const ABOUT: &str = "Finite-strain solid (updated Lagrange, mixed u-p, Q2P1 / P2+P1; 3D and plane strain; quasi-static or generalized-alpha dynamics): neo-Hookean, fibre-reinforced and layered arterial walls";
const LONG_ABOUT: &str = "Finite-strain solid (updated Lagrange, mixed u-p: Q2P1 hexahedra and quadrilaterals, P2+P1 tetrahedra and triangles; scene.dim = 2 is plane strain): incompressible neo-Hookean, fibre-reinforced (Holzapfel-Gasser-Ogden) and layered arterial walls with residual stress; compressible neo-Hookean and St Venant-Kirchhoff.\n\nA scene is a TOML file with [scene] and [solid] sections (see runs/solid-*.toml). The load curve is stepped over [0, scene.t_end] in scene.steps levels, Newton per level with automatic cutback; with solid.density and solid.dynamics = { rho_infinity, start } the steps are time steps of the generalized-alpha method (rho_infinity = 1: Newmark average acceleration). The run writes DIR/summary.json (wall time, DOFs, steps, Newton iterations, max |J-1|, time in assembly/factorization/solves, errors.* against the scene's reference), DIR/history.csv, DIR/profile.csv (tube scenes) and VTU/PVD files (displacement, Cauchy stress) for ParaView.\n\nExit codes: 0 done, 2 a bad argument or scene (one line naming the key and what is allowed), 1 the run failed.";

/// The line a run prints.
fn describe(s: &solid::run::Summary) -> String {
    let err = s
        .errors
        .as_ref()
        .map(|e| format!(", errors {}", serde_json::to_string(e).unwrap_or_default()))
        .unwrap_or_default();
    format!(
        "{}: {} {} cells, {} DOFs, {} steps, {} Newton iterations, {} cutbacks, max |J-1| {:.2e}, {:.2} s (assembly {:.2} s, factorization {:.2} s, solves {:.2} s, {}){err}",
        s.scene, s.cells, s.shape, s.dofs, s.steps, s.newton_iterations, s.cutbacks, s.max_volume_change, s.wall_s, s.assembly_s, s.factor_s, s.solve_s, s.linear_solver
    )
}

fn main() -> std::process::ExitCode {
    wire::cli::process_main::<StudyArgs>("solid", ABOUT, LONG_ABOUT, |command| match command {
        ProcessCommand::Serve(args) => {
            args.run(|id, name, timeout| solid::serve::serve(id, name, timeout).map_err(|e| e.0))
        }
        ProcessCommand::Study(a) => {
            let rows = solid::study::study(&a).map_err(Failure::run)?;
            Ok(a.written(rows.len()))
        }
        ProcessCommand::Run(a) => a.run(
            "solid",
            solid::scene::Scene::read,
            solid::run::SolidRun::new,
            describe,
        ),
    })
}
