//! `fluid`: run a fluid scene standalone.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "fluid",
    version,
    about = "Incompressible (ALE) Navier-Stokes with Carreau-Yasuda blood on P2+P1 / Q2P1 Crouzeix-Raviart elements",
    long_about = "Incompressible (ALE) Navier-Stokes with Carreau-Yasuda blood on P2+P1 / Q2P1 Crouzeix-Raviart elements.\n\nA scene is a TOML file with [scene] and [fluid] sections (see runs/beltrami.toml). The run writes DIR/summary.json (wall time, DOFs, steps, Newton iterations, time in assembly and in the linear solver, and errors eps_v, eps_p of eq. 68-69 where the scene has an exact solution) and VTU/PVD files for ParaView."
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
        /// Override a scene key by its full path, e.g. --set fluid.mesh.cells=8 (value in TOML syntax); repeatable
        #[arg(long = "set", value_name = "KEY=VALUE", value_parser = fem::scene::parse_set)]
        sets: Vec<(String, String)>,
    },
    /// Serve a coupled run: launched by the coupler, speaks the wire protocol over iceoryx2
    Serve(wire::serve::ServeArgs),
    /// Sweep mesh sizes (and shapes, skew angles): DIR/study.csv and SVG plots of error against spacing, DOFs and run time
    Study {
        /// Scene file (TOML)
        scene: PathBuf,
        /// Cells per edge, comma separated
        #[arg(long, value_delimiter = ',', required = true)]
        cells: Vec<usize>,
        /// Cell shapes, comma separated (hex,tet in 3D; quad,tri in 2D)
        #[arg(long, value_delimiter = ',', default_value = "hex,tet")]
        shapes: Vec<String>,
        /// Lean angles of the vertical edges in degrees (skewed meshes, Figure 11), comma separated
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "0",
            allow_negative_numbers = true
        )]
        angles: Vec<f64>,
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
        Command::Serve(args) => args.run("fluid", |id, name, timeout| {
            fluid::serve::serve(id, name, timeout).map_err(|e| e.0)
        }),
        Command::Study {
            scene,
            cells,
            shapes,
            angles,
            out,
            sets,
        } => match fluid::study::study(&scene, &sets, &cells, &shapes, &angles, &out) {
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
                eprintln!("fluid: {e}");
                ExitCode::from(if e.to_string().contains(".toml") {
                    2
                } else {
                    1
                })
            }
        },
        Command::Run { scene, out, sets } => {
            let scene = match fluid::scene::Scene::read(&scene, &sets) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("fluid: {e}");
                    return ExitCode::from(2);
                }
            };
            match fluid::solver::run(&scene, Some(&out)) {
                Ok(s) => {
                    let err = s
                        .errors
                        .map(|e| format!(", eps_v {:.3e}, eps_p {:.3e}", e.eps_v, e.eps_p))
                        .unwrap_or_default();
                    println!(
                        "{}: {} {} cells, {} DOFs, {} steps, {} Newton iterations, {:.2} s (assembly {:.2} s, linear solver {:.2} s){err}",
                        s.scene, s.cells, s.shape, s.dofs, s.steps, s.newton_iterations, s.wall_s, s.assembly_s, s.linear_solve_s
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("fluid: {e}");
                    ExitCode::from(1)
                }
            }
        }
    }
}
