//! The protocol between the coupler and each process (fluid, solid, grid), version
//! [`VERSION`].
//!
//! A message is a plain `#[repr(C)]` [`Header`] (magic, version, kind, run id, step,
//! iteration, time, lengths) and a slice of `f64`, sent zero-copy over iceoryx2
//! publish–subscribe with an event service to wake the receiver. Text (a scene section,
//! a summary, an error) travels as UTF-8 bytes packed eight to an `f64` word at the start
//! of the payload (`Header::text_len` bytes); numbers follow.
//!
//! The conversation (star topology: processes only talk to the coupler). Each process
//! is a solver with one lifecycle (`begin_step` → `solve` → interface outputs → `commit`
//! or `rollback`); the messages are its calls:
//!
//! ```text
//! process  -> Hello        text: "<name> protocol=2 capabilities=..."
//! coupler  -> Setup        text: the scene header, the process's section and [serve] (TOML)
//! process  -> Ready        text: TOML `steps`, `report` (names of the StepDone numbers),
//!                          `outputs` (kinds sent after each StepDone), `interface`,
//!                          `interface_nodes`; numbers: exchange-node coordinates, x y z
//!                          per node      | Error text: what is wrong, naming the key
//! per step n:
//!   coupler -> BeginStep   step n, time t^{n+1} (the coupler's), numbers [dt]
//!   per coupling iteration k:
//!     coupler -> data      NodalForce, Displacement, Velocity, ... (iteration k)
//!     coupler -> Solve     iteration k
//!     process -> StepDone  step n, iteration k, the process's own time t^{n+1},
//!                          numbers: the report named in Ready
//!     process -> outputs   the kinds named in Ready (e.g. NodalForce on the exchange nodes)
//!     coupler -> Rollback  (before iteration k + 1 when the step is solved again)
//!   coupler -> Commit      the step is accepted: the process commits and writes its output
//!   coupler -> Checkpoint  (where the scene's checkpoints are due; capability
//!                          `checkpoint`) text: a directory; the process writes
//!                          `DIR/NAME.ckpt` ([`checkpoint`]) and answers Checkpoint,
//!                          text: the file
//! coupler  -> Shutdown
//! process  -> Summary      text: the process's summary.json
//! coupler  -> Shutdown     (the process may exit)
//! ```
//!
//! Kinds say what they carry: `NodalForce` is consistent nodal forces (force units) at
//! the exchange nodes of an interface (`fem::interface`); `Traction` is a traction
//! per unit area; `Displacement` and `Velocity` are nodal values at the exchange nodes.
//! `Response`, `Compliance` and `Output` are reserved for the fictitious-domain
//! multiplier solve.
//!
//! Every message is validated on receipt ([`Message::validate`]): magic, version, kind,
//! lengths, UTF-8 text, finite numbers; a bad one is an error that names what is wrong.

use iceoryx2::prelude::*;
use std::time::Duration;

pub mod checkpoint;
pub mod cli;
pub mod lifetime;
pub mod serve;

/// Protocol version; a peer with another version is refused at the handshake.
pub const VERSION: u16 = 2;
/// "FSIW"
pub const MAGIC: u32 = 0x4653_4957;

/// What a message is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum Kind {
    Hello = 1,
    Setup = 2,
    Ready = 3,
    BeginStep = 4,
    StepDone = 5,
    Shutdown = 6,
    Summary = 7,
    Error = 8,
    Geometry = 20,
    Traction = 21,
    Velocity = 22,
    Displacement = 23,
    GridVelocity = 24,
    Response = 25,
    Compliance = 26,
    Commit = 27,
    /// write the step's output files now
    Output = 28,
    /// consistent nodal forces at the interface's exchange nodes (force units, x y z per
    /// node, in the order of the Ready's coordinates) — not a traction
    NodalForce = 29,
    /// solve the step begun with the interface data sent since
    Solve = 30,
    /// return to the start of the step begun
    Rollback = 31,
    /// coupler: write a checkpoint of the committed state into the directory the text
    /// names; process: done, the text the file written ([`checkpoint`])
    Checkpoint = 32,
}

impl Kind {
    pub const ALL: [Kind; 21] = [
        Kind::Hello,
        Kind::Setup,
        Kind::Ready,
        Kind::BeginStep,
        Kind::StepDone,
        Kind::Shutdown,
        Kind::Summary,
        Kind::Error,
        Kind::Geometry,
        Kind::Traction,
        Kind::Velocity,
        Kind::Displacement,
        Kind::GridVelocity,
        Kind::Response,
        Kind::Compliance,
        Kind::Commit,
        Kind::Output,
        Kind::NodalForce,
        Kind::Solve,
        Kind::Rollback,
        Kind::Checkpoint,
    ];

    /// Whether a message of this kind asks the receiver for something (the coupler's
    /// requests, a process's last reply): sent with a wake-up. A BeginStep, interface
    /// data and a Rollback always have a request after them ([`Link::post`]): a
    /// wake-up costs 30–90 µs on this 2-core machine, more than the solve of a small
    /// 2D step's grid.
    pub fn wakes(self) -> bool {
        !matches!(
            self,
            Kind::BeginStep
                | Kind::Rollback
                | Kind::Geometry
                | Kind::Traction
                | Kind::Velocity
                | Kind::Displacement
                | Kind::GridVelocity
                | Kind::Response
                | Kind::NodalForce
        )
    }

    pub fn from_u16(v: u16) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| *k as u16 == v)
    }

    /// snake_case name (MCAP topics)
    pub fn name(self) -> &'static str {
        match self {
            Kind::Hello => "hello",
            Kind::Setup => "setup",
            Kind::Ready => "ready",
            Kind::BeginStep => "begin_step",
            Kind::StepDone => "step_done",
            Kind::Shutdown => "shutdown",
            Kind::Summary => "summary",
            Kind::Error => "error",
            Kind::Geometry => "geometry",
            Kind::Traction => "traction",
            Kind::Velocity => "velocity",
            Kind::Displacement => "displacement",
            Kind::GridVelocity => "grid_velocity",
            Kind::Response => "response",
            Kind::Compliance => "compliance",
            Kind::Commit => "commit",
            Kind::Output => "output",
            Kind::NodalForce => "nodal_force",
            Kind::Solve => "solve",
            Kind::Rollback => "rollback",
            Kind::Checkpoint => "checkpoint",
        }
    }
}

/// The message header, as it lies in shared memory (and, little endian, in the log).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    pub magic: u32,
    pub version: u16,
    pub kind: u16,
    /// the coupler's run id
    pub run_id: u64,
    pub step: u64,
    /// coupling iteration within the step
    pub iteration: u32,
    pub flags: u32,
    pub time: f64,
    /// payload length in f64 words
    pub len: u64,
    /// bytes of text at the start of the payload
    pub text_len: u64,
}

/// Bytes of a header in the log.
pub const HEADER_BYTES: usize = 56;

impl Header {
    pub fn new(kind: Kind, run_id: u64, step: u64, iteration: u32, time: f64) -> Header {
        Header {
            magic: MAGIC,
            version: VERSION,
            kind: kind as u16,
            run_id,
            step,
            iteration,
            flags: 0,
            time,
            len: 0,
            text_len: 0,
        }
    }

    pub fn to_bytes(&self) -> [u8; HEADER_BYTES] {
        let mut b = [0u8; HEADER_BYTES];
        b[0..4].copy_from_slice(&self.magic.to_le_bytes());
        b[4..6].copy_from_slice(&self.version.to_le_bytes());
        b[6..8].copy_from_slice(&self.kind.to_le_bytes());
        b[8..16].copy_from_slice(&self.run_id.to_le_bytes());
        b[16..24].copy_from_slice(&self.step.to_le_bytes());
        b[24..28].copy_from_slice(&self.iteration.to_le_bytes());
        b[28..32].copy_from_slice(&self.flags.to_le_bytes());
        b[32..40].copy_from_slice(&self.time.to_le_bytes());
        b[40..48].copy_from_slice(&self.len.to_le_bytes());
        b[48..56].copy_from_slice(&self.text_len.to_le_bytes());
        b
    }

    pub fn from_bytes(b: &[u8]) -> Result<Header, String> {
        if b.len() < HEADER_BYTES {
            return Err(format!(
                "a message of {} bytes is shorter than the {HEADER_BYTES}-byte header",
                b.len()
            ));
        }
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        Ok(Header {
            magic: u32::from_le_bytes(b[0..4].try_into().expect("4")),
            version: u16::from_le_bytes(b[4..6].try_into().expect("2")),
            kind: u16::from_le_bytes(b[6..8].try_into().expect("2")),
            run_id: u64_at(8),
            step: u64_at(16),
            iteration: u32::from_le_bytes(b[24..28].try_into().expect("4")),
            flags: u32::from_le_bytes(b[28..32].try_into().expect("4")),
            time: f64::from_le_bytes(b[32..40].try_into().expect("8")),
            len: u64_at(40),
            text_len: u64_at(48),
        })
    }
}

/// A received (or recorded) message: header, text and numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub header: Header,
    pub text: String,
    pub numbers: Vec<f64>,
}

/// Pack text and numbers into one payload.
pub fn pack(text: &str, numbers: &[f64]) -> Vec<f64> {
    let bytes = text.as_bytes();
    let mut out: Vec<f64> = bytes
        .chunks(8)
        .map(|c| {
            let mut w = [0u8; 8];
            w[..c.len()].copy_from_slice(c);
            f64::from_bits(u64::from_le_bytes(w))
        })
        .collect();
    out.extend_from_slice(numbers);
    out
}

impl Message {
    pub fn new(
        kind: Kind,
        run_id: u64,
        step: u64,
        time: f64,
        text: &str,
        numbers: &[f64],
    ) -> Message {
        let mut header = Header::new(kind, run_id, step, 0, time);
        header.text_len = text.len() as u64;
        header.len = (text.len().div_ceil(8) + numbers.len()) as u64;
        Message {
            header,
            text: text.to_string(),
            numbers: numbers.to_vec(),
        }
    }

    /// The same message as coupling iteration `k` of its step.
    pub fn iteration(mut self, k: u32) -> Message {
        self.header.iteration = k;
        self
    }

    pub fn kind(&self) -> Option<Kind> {
        Kind::from_u16(self.header.kind)
    }

    /// Decode a header and payload, checking everything a peer could get wrong.
    pub fn decode(header: Header, payload: &[f64]) -> Result<Message, String> {
        if header.magic != MAGIC {
            return Err(format!(
                "not a protocol message (magic {:#x}, expected {MAGIC:#x})",
                header.magic
            ));
        }
        if header.version != VERSION {
            return Err(format!(
                "protocol version {} (this side speaks version {VERSION})",
                header.version
            ));
        }
        let kind = Kind::from_u16(header.kind)
            .ok_or_else(|| format!("unknown message kind {}", header.kind))?;
        if header.len as usize != payload.len() {
            return Err(format!(
                "{}: header says {} payload words, {} arrived",
                kind.name(),
                header.len,
                payload.len()
            ));
        }
        let words = (header.text_len as usize).div_ceil(8);
        if words > payload.len() {
            return Err(format!(
                "{}: {} text bytes do not fit in {} payload words",
                kind.name(),
                header.text_len,
                payload.len()
            ));
        }
        let mut bytes: Vec<u8> = payload[..words]
            .iter()
            .flat_map(|w| w.to_bits().to_le_bytes())
            .collect();
        bytes.truncate(header.text_len as usize);
        let text = String::from_utf8(bytes)
            .map_err(|_| format!("{}: the text is not UTF-8", kind.name()))?;
        let numbers = payload[words..].to_vec();
        if let Some(k) = numbers.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "{}: non-finite value {} at entry {k} of {}",
                kind.name(),
                numbers[k],
                numbers.len()
            ));
        }
        Ok(Message {
            header,
            text,
            numbers,
        })
    }

    /// Bytes of the message as logged: header, then the payload words, little endian.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = self.header.to_bytes().to_vec();
        for w in pack(&self.text, &self.numbers) {
            b.extend_from_slice(&w.to_le_bytes());
        }
        b
    }

    pub fn from_bytes(b: &[u8]) -> Result<Message, String> {
        let header = Header::from_bytes(b)?;
        let rest = &b[HEADER_BYTES..];
        if !rest.len().is_multiple_of(8) {
            return Err(format!(
                "payload of {} bytes is not whole f64 words",
                rest.len()
            ));
        }
        let payload: Vec<f64> = rest
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
            .collect();
        Message::decode(header, &payload)
    }
}

/// How long [`Link::receive`] polls before it sleeps on the event.
pub const SPIN: Duration = Duration::from_micros(200);

/// Which side of a link this is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Coupler,
    Process,
}

/// One side of the link between the coupler and one process: a publisher and a
/// subscriber of `[f64]` with the [`Header`], and events to wake the other side.
pub struct Link {
    _node: Node<ipc::Service>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [f64], Header>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [f64], Header>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    pub run_id: u64,
}

/// The service names of a link: `fsi/<run>/<process>/{down,up}`.
fn service(run_id: u64, process: &str, dir: &str) -> Result<ServiceName, String> {
    format!("fsi/{run_id:016x}/{process}/{dir}")
        .as_str()
        .try_into()
        .map_err(|e| format!("service name for {process}: {e:?}"))
}

impl Link {
    /// Open (or create) the link of `process` in run `run_id` from `side`.
    pub fn open(run_id: u64, process: &str, side: Side) -> Result<Link, String> {
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
        let (out_dir, in_dir) = match side {
            Side::Coupler => ("down", "up"),
            Side::Process => ("up", "down"),
        };
        let pubsub = |dir: &str| {
            node.service_builder(&service(run_id, process, dir)?)
                .publish_subscribe::<[f64]>()
                .user_header::<Header>()
                .subscriber_max_buffer_size(16)
                .enable_safe_overflow(false)
                .open_or_create()
                .map_err(|e| format!("iceoryx2 service {process}/{dir}: {e:?}"))
        };
        let event = |dir: &str| {
            node.service_builder(&service(run_id, process, &format!("{dir}-event"))?)
                .event()
                .open_or_create()
                .map_err(|e| format!("iceoryx2 event {process}/{dir}: {e:?}"))
        };
        let out = pubsub(out_dir)?;
        let inp = pubsub(in_dir)?;
        let publisher = out
            .publisher_builder()
            .initial_max_slice_len(1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| format!("iceoryx2 publisher {process}/{out_dir}: {e:?}"))?;
        let subscriber = inp
            .subscriber_builder()
            .create()
            .map_err(|e| format!("iceoryx2 subscriber {process}/{in_dir}: {e:?}"))?;
        let notifier = event(out_dir)?
            .notifier_builder()
            .create()
            .map_err(|e| format!("iceoryx2 notifier: {e:?}"))?;
        let listener = event(in_dir)?
            .listener_builder()
            .create()
            .map_err(|e| format!("iceoryx2 listener: {e:?}"))?;
        Ok(Link {
            _node: node,
            publisher,
            subscriber,
            notifier,
            listener,
            run_id,
        })
    }

    /// Send a message (zero-copy: written once into shared memory) and wake the peer.
    pub fn send(&self, m: &Message) -> Result<(), String> {
        self.post(m)?;
        self.notifier
            .notify()
            .map_err(|e| format!("notify: {e:?}"))?;
        Ok(())
    }

    /// Send a message without waking the peer: for a message that another follows at
    /// once (a step's interface data before its Solve, a StepDone before its outputs),
    /// which the peer takes, in order, when the last one's [`Link::send`] wakes it (or
    /// while it spins). A wake-up costs a system call and, on a busy machine, a
    /// context switch: one per request instead of one per message.
    pub fn post(&self, m: &Message) -> Result<(), String> {
        let payload = pack(&m.text, &m.numbers);
        let mut sample = self
            .publisher
            .loan_slice_uninit(payload.len())
            .map_err(|e| format!("loan of {} words: {e:?}", payload.len()))?;
        *sample.user_header_mut() = m.header;
        let sample = sample.write_from_slice(&payload);
        sample.send().map_err(|e| format!("send: {e:?}"))?;
        Ok(())
    }

    /// The next message, waiting at most `timeout` (None: nothing arrived). A message
    /// that fails validation is an error.
    pub fn receive(&self, timeout: Duration) -> Result<Option<Message>, String> {
        // a reply that follows within SPIN is taken without going to sleep: waking a
        // sleeping peer through the event costs about 75 µs on two cores
        let start = std::time::Instant::now();
        while start.elapsed() < SPIN.min(timeout) {
            if let Some(m) = self.try_receive()? {
                return Ok(Some(m));
            }
            std::hint::spin_loop();
        }
        if let Some(m) = self.try_receive()? {
            return Ok(Some(m));
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) => {}
            // a signal that does not end the run (SIGCONT after a stop: Ctrl-Z, fg)
            // interrupts the wait: nothing arrived (the callers wait again)
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal)
                if lifetime::termination().is_none() => {}
            Err(e) => return Err(format!("wait: {e:?}")),
        }
        self.try_receive()
    }

    fn try_receive(&self) -> Result<Option<Message>, String> {
        match self
            .subscriber
            .receive()
            .map_err(|e| format!("receive: {e:?}"))?
        {
            Some(sample) => Message::decode(*sample.user_header(), sample.payload()).map(Some),
            None => Ok(None),
        }
    }
}

/// Remove the shared-memory resources of dead nodes (a killed process leaves its ports
/// behind); the number of nodes cleaned.
pub fn remove_dead_nodes() -> usize {
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                n += 1;
            }
        }
        CallbackProgression::Continue
    });
    n
}

/// The names of the services of run `run_id` that still exist.
pub fn services_of_run(run_id: u64) -> Vec<String> {
    let prefix = format!("fsi/{run_id:016x}/");
    let mut out = Vec::new();
    let _ = <ipc::Service as iceoryx2::service::Service>::list(Config::global_config(), |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(&prefix) {
            out.push(name);
        }
        CallbackProgression::Continue
    });
    out
}

/// A fresh run id: process id and clock, so that a rerun never meets the services of an
/// earlier (crashed) run.
pub fn new_run_id() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    t ^ ((std::process::id() as u64) << 40)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_through_bytes_and_bad_ones_are_named() {
        let m = Message::new(
            Kind::Setup,
            7,
            3,
            0.25,
            "[solid]\nmesh = 1 # é",
            &[1.0, -2.5],
        );
        assert_eq!(Message::from_bytes(&m.to_bytes()).unwrap(), m);
        let payload = pack(&m.text, &m.numbers);
        let mut h = m.header;
        h.version = 9;
        assert!(Message::decode(h, &payload)
            .unwrap_err()
            .contains("version 9"));
        let mut h = m.header;
        h.kind = 999;
        assert!(Message::decode(h, &payload)
            .unwrap_err()
            .contains("kind 999"));
        let mut h = m.header;
        h.magic = 1;
        assert!(Message::decode(h, &payload).unwrap_err().contains("magic"));
        let mut h = m.header;
        h.len += 1;
        assert!(Message::decode(h, &payload)
            .unwrap_err()
            .contains("payload words"));
        let bad = Message::new(Kind::Traction, 7, 3, 0.25, "", &[1.0, f64::NAN]);
        let e = Message::decode(bad.header, &pack("", &bad.numbers)).unwrap_err();
        assert!(e.contains("non-finite") && e.contains("entry 1"), "{e}");
        assert_eq!(std::mem::size_of::<Header>(), HEADER_BYTES);
    }

    #[test]
    fn a_link_carries_messages_both_ways() {
        let run = new_run_id();
        let coupler = Link::open(run, "test", Side::Coupler).unwrap();
        let process = Link::open(run, "test", Side::Process).unwrap();
        let big: Vec<f64> = (0..100_000).map(|i| i as f64 * 0.5).collect();
        coupler
            .send(&Message::new(Kind::Setup, run, 0, 0.0, "hello", &big))
            .unwrap();
        let m = process.receive(Duration::from_secs(5)).unwrap().unwrap();
        assert_eq!(m.text, "hello");
        assert_eq!(m.numbers, big);
        process
            .send(&Message::new(Kind::Ready, run, 0, 0.0, "", &[42.0]))
            .unwrap();
        let r = coupler.receive(Duration::from_secs(5)).unwrap().unwrap();
        assert_eq!((r.kind(), r.numbers), (Some(Kind::Ready), vec![42.0]));
        assert!(coupler
            .receive(Duration::from_millis(20))
            .unwrap()
            .is_none());
    }
}
