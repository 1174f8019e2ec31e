//! `solid`: run a solid scene standalone.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "solid",
    version,
    about = "Quasi-static finite-strain solid (updated Lagrange, mixed u-p, Q2P1 / P2+P1): neo-Hookean, fibre-reinforced and layered arterial walls",
    long_about = "Quasi-static finite-strain solid (updated Lagrange, mixed u-p, Q2P1 hexahedra / P2+P1 tetrahedra): incompressible neo-Hookean, fibre-reinforced (Holzapfel-Gasser-Ogden) and layered arterial walls with residual stress; compressible neo-Hookean and St Venant-Kirchhoff.\n\nA scene is a TOML file with [scene] and [solid] sections (see runs/solid-*.toml). The load curve is stepped over [0, scene.t_end] in scene.steps levels, Newton per level with automatic cutback. The run writes DIR/summary.json (wall time, DOFs, steps, Newton iterations, max |J-1|, time in assembly/factorization/solves, errors.* against the scene's reference), DIR/history.csv, DIR/profile.csv (tube scenes) and VTU/PVD files (displacement, Cauchy stress) for ParaView."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene
    Run {
        /// Scene file (TOML)
        scene: PathBuf,
        /// Output directory (created)
        #[arg(long)]
        out: PathBuf,
        /// Override a scene key by its full path, e.g. --set solid.mesh.cells=2 (value in TOML syntax); repeatable
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = fem::scene::parse_set)]
        sets: Vec<(String, String)>,
    },
    /// Serve a coupled run: launched by the coupler, speaks the wire protocol over iceoryx2
    Serve(wire::serve::ServeArgs),
    /// Sweep mesh sizes and shapes: DIR/study.csv and SVG plots of error against element size, DOFs and run time
    Study {
        /// Scene file (TOML)
        scene: PathBuf,
        /// Refinements, comma separated: box and beam cells = n (the beam n*length/height along), tube [n, n, 1]
        #[arg(long, value_delimiter = ',', required = true)]
        cells: Vec<usize>,
        /// Cell shapes, comma separated
        #[arg(long, value_delimiter = ',', default_value = "hex,tet")]
        shapes: Vec<String>,
        /// Output directory (created)
        #[arg(long)]
        out: PathBuf,
        /// Override a scene key, as for run; repeatable
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = fem::scene::parse_set)]
        sets: Vec<(String, String)>,
    },
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Serve(args) => args.run("solid", |id, name, timeout| {
            solid::serve::serve(id, name, timeout).map_err(|e| e.0)
        }),
        Command::Study {
            scene,
            cells,
            shapes,
            out,
            sets,
        } => match solid::study::study(&scene, &sets, &cells, &shapes, &out) {
            Ok(rows) => {
                println!(
                    "{} runs; {} and plots in {}",
                    rows.len(),
                    out.join("study.csv").display(),
                    out.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("solid: {e}");
                ExitCode::from(1)
            }
        },
        Command::Run { scene, out, sets } => {
            let scene = match solid::scene::Scene::read(&scene, &sets) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("solid: {e}");
                    return ExitCode::from(2);
                }
            };
            match solid::run::run(&scene, Some(&out)) {
                Ok(s) => {
                    let err = s
                        .errors
                        .as_ref()
                        .map(|e| {
                            format!(", errors {}", serde_json::to_string(e).unwrap_or_default())
                        })
                        .unwrap_or_default();
                    println!(
                        "{}: {} {} cells, {} DOFs, {} steps, {} Newton iterations, {} cutbacks, max |J-1| {:.2e}, {:.2} s (assembly {:.2} s, factorization {:.2} s, solves {:.2} s, {}){err}",
                        s.scene, s.cells, s.shape, s.dofs, s.steps, s.newton_iterations, s.cutbacks, s.max_volume_change, s.wall_s, s.assembly_s, s.factor_s, s.solve_s, s.linear_solver
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("solid: {e}");
                    ExitCode::from(1)
                }
            }
        }
    }
}
