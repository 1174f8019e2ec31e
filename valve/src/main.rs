//! `valve`: the rigid-valve process — run a valve scene standalone (no fluid: a free
//! torsional oscillator) or serve the coupler's fictitious-domain scheme.

use clap::{Parser, Subcommand};
use wire::cli::{Failure, RunArgs};

const LONG_ABOUT: &str = "Rigid valve for the fictitious-domain scheme (coupling.scheme = \"fictitious_domain\"): a rigid body whose interface is a polyline (a leaflet, a circle or given points), fixed, moving at a prescribed velocity, or hinged with a moment of inertia, a torsional spring, damping and closing/opening stops (backward Euler). Under the coupler it returns per Newton iteration its interface velocity and its interface compliance B K^-1 B^T for the multiplier solve.\n\nA scene is a TOML file with [scene] (dim = 2, t_end, steps) and [valve] (shape, motion, inertia, stiffness, damping, rest_angle_deg, stops_deg, velocity, angular_velocity, output). The run writes DIR/summary.json, DIR/history.csv (angle, angular velocity, moment and force per step) and DIR/valve-NNNNN.vtu + valve.pvd (the polyline) for ParaView.\n\nExit codes: 0 done, 2 a bad argument or scene (one line naming the key and what is allowed), 1 the run failed.";

#[derive(Parser, Debug)]
#[command(name = "valve", version, about = "Rigid valve (fixed, prescribed or hinged with spring, damping and stops) for fictitious-domain FSI", long_about = LONG_ABOUT)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a valve scene alone (no fluid: the multipliers zero)
    Run(RunArgs),
    /// Serve a coupled run: launched by the coupler, speaks the wire protocol over iceoryx2
    Serve(wire::serve::ServeArgs),
}

fn describe(s: &valve::run::Summary) -> String {
    format!(
        "{}: {} valve, {} segments, {} steps, angle {:.6} deg (min {:.6}, max {:.6}), {} steps on a stop, {:.3} s",
        s.scene, s.motion, s.segments, s.steps, s.angle_deg, s.min_angle_deg, s.max_angle_deg, s.steps_on_stop, s.wall_s
    )
}

fn main() -> std::process::ExitCode {
    wire::cli::main("valve", |c: Cli| match c.command {
        Command::Serve(args) => {
            args.run(|id, name, timeout| valve::run::serve(id, name, timeout).map_err(|e| e.0))
        }
        Command::Run(a) => a
            .run(
                "valve",
                valve::Scene::read,
                valve::run::ValveRun::new,
                describe,
            )
            .map_err(|e: Failure| e),
    })
}
