//! The coupler (DESIGN.md, Coupling): launches the processes a scene needs, drives the
//! time stepping over the [`wire`] protocol (iceoryx2 shared memory, star topology),
//! records every message to MCAP, and inspects and replays the logs.
//!
//! * [`run`]: `coupler run` — which processes, launch, handshake, setup, steps, summary;
//! * [`process`]: a launched process: its link, its stderr, the watch on its life;
//! * [`record`]: the MCAP log (one channel per process, direction and kind);
//! * [`replay`]: `coupler inspect` and `coupler replay`.
//!
//! So far the coupled conversation carries single-physics scenes (the solid process);
//! the interface exchanges (tractions, velocities, displacements, the multiplier solve)
//! have their message kinds in the protocol but no driver yet.

pub mod process;
pub mod record;
pub mod replay;
pub mod run;
