//! The coupler (DESIGN.md, Coupling): launches the processes a scene needs, drives the
//! time stepping over the [`wire`] protocol (iceoryx2 shared memory, star topology),
//! records every message to MCAP, and inspects and replays the logs. It knows the
//! protocol and the documented payloads, never the fluid or solid code.
//!
//! Layered as preCICE:
//!
//! * [`process`]: one participant — a launched process, its link, its stderr, the watch
//!   on its life, its handshake (protocol version, capabilities) and its Ready (steps,
//!   report names, outputs, interface exchange nodes);
//! * [`mapping`]: interface node maps between two participants (conforming node
//!   matching, one to one);
//! * [`acceleration`]: the next iterate of an implicit coupling step (constant
//!   relaxation, Aitken, IQN-ILS with reuse and filtering);
//! * [`scheme`]: coupling schemes — the order of BeginStep, data, Solve, StepDone and
//!   Commit across the participants (single process; explicit one-way staggered;
//!   implicit two-way ALE with sub-iterations and [`acceleration`]);
//! * [`fictitious`]: the fictitious-domain scheme — bodies immersed in the fluid (rigid
//!   valves, flexible leaflets of solid processes, black boxes by quasi-Newton), the
//!   multiplier solve of the interface system per Newton iteration (dense, or Krylov);
//! * [`run`]: `coupler run` — the scene's processes, launch, set-up, scheme, summary;
//! * [`record`]: the MCAP log (one channel per process, direction and kind);
//! * [`replay`]: `coupler inspect` and `coupler replay`.
//!
//! Not yet: a preconditioner for the Krylov multiplier solve, 3D immersed surfaces.

pub mod acceleration;
pub mod fictitious;
pub mod mapping;
pub mod process;
pub mod record;
pub mod replay;
pub mod run;
pub mod scheme;
