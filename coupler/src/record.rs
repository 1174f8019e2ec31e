//! The MCAP log of a run: every message between the coupler and a process, one channel
//! per process, direction and kind (`/solid/down/begin_step`, `/solid/up/step_done`),
//! chunked and zstd-compressed. A message's bytes are its [`wire::Header`] (56 bytes, little
//! endian) followed by its payload words (f64, little endian), schema `fsi.wire.Message`,
//! encoding `fsi-wire-v1`; log and publish time are nanoseconds since the Unix epoch.
//!
//! When a process fails the coupler finishes the log (summary and index). Against a
//! crash of the coupler itself the open chunk is closed at the end of a step once a
//! second has passed since the last (linear readers recover every closed chunk).
//! A thread of the [`Recorder`]'s own compresses and writes the log: recording a
//! message is a copy into its queue, stamped with the time it was recorded. The
//! once-a-second chunk close is queued like the messages, so a coupler killed outright
//! (SIGKILL) loses what was still queued besides the open chunk: the writer keeps up
//! within milliseconds on the runs measured, and a coupler that ends by a signal it
//! catches, or an error, finishes the log with everything queued.

use fem::Error;
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use wire::{Kind, Message};

pub const SCHEMA: &str = "fsi.wire.Message";
pub const ENCODING: &str = "fsi-wire-v1";
pub const SCHEMA_TEXT: &str = "fsi wire protocol v2: header (little endian, 56 bytes: u32 magic 0x46534957, u16 version, u16 kind, u64 run_id, u64 step, u32 iteration, u32 flags, f64 time, u64 len (payload words), u64 text_len (bytes)) then len f64 words: text_len bytes of UTF-8 text packed 8 per word, then the numbers";

/// Which way a message went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// coupler to process
    Down,
    /// process to coupler
    Up,
}

impl Direction {
    pub fn name(self) -> &'static str {
        match self {
            Direction::Down => "down",
            Direction::Up => "up",
        }
    }
}

pub fn topic(process: &str, dir: Direction, kind: Kind) -> String {
    format!("/{process}/{}/{}", dir.name(), kind.name())
}

/// Parse a topic back into (process, direction, kind).
pub fn parse_topic(t: &str) -> Option<(String, Direction, Kind)> {
    let mut parts = t.trim_start_matches('/').split('/');
    let process = parts.next()?.to_string();
    let dir = match parts.next()? {
        "down" => Direction::Down,
        "up" => Direction::Up,
        _ => return None,
    };
    let name = parts.next()?;
    let kind = Kind::ALL.into_iter().find(|k| k.name() == name)?;
    Some((process, dir, kind))
}

/// The topic of the coupler's diagnostics: one JSON record per coupling iteration.
pub const DIAGNOSTICS_TOPIC: &str = "/coupler/diagnostics";
/// Its schema (JSON Schema, encoding `jsonschema`; messages encoded `json`), for MCAP
/// viewers (Foxglove) and the official readers to plot the convergence history without
/// our decoder.
pub const DIAGNOSTICS_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "fsi.coupler.Iteration",
  "description": "One coupling iteration of an implicit (two-way) step",
  "type": "object",
  "properties": {
    "step": {"type": "integer", "description": "time step, from 0"},
    "iteration": {"type": "integer", "description": "coupling iteration within the step, from 0"},
    "t": {"type": "number", "description": "end time of the step"},
    "residual": {"type": "number", "description": "relative interface displacement residual |d~ - d| / |d~|"},
    "force_change": {"type": ["number", "null"], "description": "relative change of the fluid's interface forces since the last iteration"},
    "relaxation": {"type": "number", "description": "relaxation factor of the update (IQN-ILS: of its relaxed first iteration)"},
    "columns": {"type": "integer", "description": "IQN-ILS columns used in the update"},
    "filtered": {"type": "integer", "description": "IQN-ILS columns filtered out in the update"},
    "converged": {"type": "boolean"},
    "solve_s": {"type": "object", "description": "seconds each process took for this iteration", "additionalProperties": {"type": "number"}}
  },
  "required": ["step", "iteration", "t", "residual", "relaxation", "converged", "solve_s"]
}"#;

pub struct Recorder {
    /// the writer thread's queue, and the thread (its result: the first MCAP error)
    queue: Option<Arc<Queue>>,
    writer: Option<std::thread::JoinHandle<Result<(), Error>>>,
    pub messages: usize,
    pub bytes: usize,
    last_flush: std::time::Instant,
}

/// The jobs recorded and not yet written, the bytes they hold (bounded by
/// [`QUEUED_MAX`]) and whether the log is to be finished. The writer takes them in
/// batches every [`POLL`]: recording wakes no thread (a wake-up per message cost as
/// much as the recording it saved).
#[derive(Default)]
struct Queue {
    jobs: Mutex<Vec<Job>>,
    bytes: AtomicUsize,
    done: AtomicBool,
}

const POLL: std::time::Duration = std::time::Duration::from_millis(2);
const IDLE_MAX: std::time::Duration = std::time::Duration::from_millis(50);

/// What the writer thread is asked to write.
enum Job {
    Message {
        process: String,
        dir: Direction,
        kind: Kind,
        bytes: Vec<u8>,
        time: u64,
    },
    Diagnostics {
        bytes: Vec<u8>,
        time: u64,
    },
    Metadata(mcap::records::Metadata),
    /// close the open chunk and write it out
    Flush,
}

/// At most this many bytes wait for the writer thread; a sender waits beyond it.
const QUEUED_MAX: usize = 256 << 20;

fn mcap_err(e: mcap::McapError) -> Error {
    Error::new(format!("MCAP: {e}"))
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The writer thread's side: the MCAP writer, its channels and sequence numbers; the
/// zstd compression and the file writes happen here, off the coupler's exchange path.
struct LogWriter {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    schema: u16,
    channels: HashMap<String, u16>,
    diagnostics: Option<u16>,
    sequence: u32,
}

impl LogWriter {
    fn write(&mut self, channel: u16, bytes: &[u8], time: u64) -> Result<(), Error> {
        self.sequence += 1;
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: time,
                    publish_time: time,
                },
                bytes,
            )
            .map_err(mcap_err)
    }

    /// One job; the bytes it held.
    fn job(&mut self, job: Job) -> Result<usize, Error> {
        match job {
            Job::Message {
                process,
                dir,
                kind,
                bytes,
                time,
            } => {
                let topic = topic(&process, dir, kind);
                let channel = match self.channels.get(&topic) {
                    Some(&c) => c,
                    None => {
                        let meta: BTreeMap<String, String> = [
                            ("process".to_string(), process),
                            ("direction".to_string(), dir.name().to_string()),
                            ("kind".to_string(), kind.name().to_string()),
                        ]
                        .into();
                        let c = self
                            .w
                            .add_channel(self.schema, &topic, ENCODING, &meta)
                            .map_err(mcap_err)?;
                        self.channels.insert(topic, c);
                        c
                    }
                };
                self.write(channel, &bytes, time)?;
                Ok(bytes.len())
            }
            Job::Diagnostics { bytes, time } => {
                let channel = match self.diagnostics {
                    Some(c) => c,
                    None => {
                        let schema = self
                            .w
                            .add_schema(
                                "fsi.coupler.Iteration",
                                "jsonschema",
                                DIAGNOSTICS_SCHEMA.as_bytes(),
                            )
                            .map_err(mcap_err)?;
                        let c = self
                            .w
                            .add_channel(schema, DIAGNOSTICS_TOPIC, "json", &BTreeMap::new())
                            .map_err(mcap_err)?;
                        self.diagnostics = Some(c);
                        c
                    }
                };
                self.write(channel, &bytes, time)?;
                Ok(bytes.len())
            }
            Job::Metadata(m) => self.w.write_metadata(&m).map_err(mcap_err).map(|_| 0),
            Job::Flush => self.w.flush().map_err(mcap_err).map(|_| 0),
        }
    }

    /// The thread: batches from the queue until it is done, then the summary and index.
    fn run(mut self, queue: Arc<Queue>) -> Result<(), Error> {
        let mut idle = POLL;
        loop {
            // `done` read before the batch is taken: a job queued before `finish` set it
            // is in this batch or an earlier one
            let done = queue.done.load(Ordering::Acquire);
            let batch = std::mem::take(&mut *queue.jobs.lock().expect("log queue"));
            if batch.is_empty() {
                if done {
                    break;
                }
                // idle: back off to IDLE_MAX, so a quiet log costs no core
                std::thread::sleep(idle);
                idle = (2 * idle).min(IDLE_MAX);
                continue;
            }
            idle = POLL;
            for job in batch {
                let n = self.job(job)?;
                queue.bytes.fetch_sub(n, Ordering::Relaxed);
            }
        }
        self.w.finish().map_err(mcap_err).map(|_| ())
    }
}

impl Recorder {
    /// Create the log at `path`; a thread of its own compresses and writes it (the
    /// messages are copied and stamped when recorded, in the order recorded).
    pub fn create(path: &Path) -> Result<Recorder, Error> {
        let file = std::fs::File::create(path)
            .map_err(|e| Error::new(format!("{}: cannot create: {e}", path.display())))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(1 << 20))
            .profile("fsi")
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let schema = w
            .add_schema(SCHEMA, ENCODING, SCHEMA_TEXT.as_bytes())
            .map_err(mcap_err)?;
        let writer = LogWriter {
            w,
            schema,
            channels: HashMap::new(),
            diagnostics: None,
            sequence: 0,
        };
        let queue = Arc::new(Queue::default());
        let q = queue.clone();
        let handle = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || writer.run(q))
            .map_err(|e| Error::new(format!("{}: the log's writer thread: {e}", path.display())))?;
        Ok(Recorder {
            queue: Some(queue),
            writer: Some(handle),
            messages: 0,
            bytes: 0,
            last_flush: std::time::Instant::now(),
        })
    }

    /// Queue a job for the writer thread; the writer's error if it has stopped on one.
    fn submit(&mut self, job: Job, bytes: usize) -> Result<(), Error> {
        let Some(queue) = self.queue.as_ref() else {
            return Ok(());
        };
        let stopped =
            |w: &Option<std::thread::JoinHandle<_>>| w.as_ref().is_none_or(|h| h.is_finished());
        while queue.bytes.load(Ordering::Relaxed) > QUEUED_MAX && !stopped(&self.writer) {
            std::thread::sleep(POLL);
        }
        if stopped(&self.writer) {
            // the writer stopped on an error: that error
            return self
                .finish()
                .and(Err(Error::new("MCAP: the log's writer stopped")));
        }
        queue.bytes.fetch_add(bytes, Ordering::Relaxed);
        queue.jobs.lock().expect("log queue").push(job);
        Ok(())
    }

    pub fn record(&mut self, process: &str, dir: Direction, m: &Message) -> Result<(), Error> {
        if self.queue.is_none() {
            return Ok(());
        }
        let kind = m.kind().expect("validated");
        let bytes = m.to_bytes();
        let n = bytes.len();
        let job = Job::Message {
            process: process.to_string(),
            dir,
            kind,
            bytes,
            time: now_ns(),
        };
        self.submit(job, n)?;
        self.bytes += n;
        self.messages += 1;
        Ok(())
    }

    /// Record one JSON diagnostics message on [`DIAGNOSTICS_TOPIC`].
    pub fn diagnostics(&mut self, value: &serde_json::Value) -> Result<(), Error> {
        let bytes = serde_json::to_vec(value).expect("json");
        let n = bytes.len();
        self.submit(
            Job::Diagnostics {
                bytes,
                time: now_ns(),
            },
            n,
        )?;
        self.bytes += n;
        Ok(())
    }

    /// A metadata record `name` with the pairs `entries` (the start of a continued run).
    pub fn metadata(&mut self, name: &str, entries: &[(&str, String)]) -> Result<(), Error> {
        let metadata = entries
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        let m = mcap::records::Metadata {
            name: name.to_string(),
            metadata,
        };
        self.submit(Job::Metadata(m), 0)
    }

    /// Close the current chunk and write it out if a second has passed since the last
    /// time (called after each step).
    pub fn flush(&mut self) -> Result<(), Error> {
        if self.last_flush.elapsed() < std::time::Duration::from_secs(1) {
            return Ok(());
        }
        self.last_flush = std::time::Instant::now();
        self.submit(Job::Flush, 0)
    }

    /// Write what is queued, the summary and the index; the log is complete.
    pub fn finish(&mut self) -> Result<(), Error> {
        if let Some(q) = self.queue.take() {
            q.done.store(true, Ordering::Release);
        }
        match self.writer.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err(Error::new("MCAP: the log's writer thread panicked"))),
            None => Ok(()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// A recorded message.
pub struct Recorded {
    pub process: String,
    pub direction: Direction,
    pub log_time: u64,
    pub message: Message,
}

/// Read a log linearly (also an unfinished one: every whole chunk). The flag says
/// whether the log was finished.
/// The MCAP records' framing, walked before the mcap reader sees the file: a chunk
/// whose declared uncompressed size no compression ratio can give (the mcap crate 0.26
/// reserves that size before it decompresses: 7·10¹⁸ bytes from one damaged field
/// aborted the process) is refused. Truncation is not an error here (an unfinished log
/// is read up to its last whole record). Returns the longest record or chunk content
/// that reading may need.
fn check_chunk_sizes(buf: &[u8]) -> Result<usize, String> {
    const CHUNK: u8 = 0x06;
    // zstd of our payloads compresses some 3–10×; a thousand is beyond any real log
    const RATIO: u64 = 1000;
    let u64_at = |b: &[u8], at: usize| -> Option<u64> {
        b.get(at..at + 8)
            .map(|s| u64::from_le_bytes(s.try_into().expect("8 bytes")))
    };
    let mut at = 8; // the magic
    let mut largest = buf.len();
    while at < buf.len() {
        let Some(len) = u64_at(buf, at + 1) else {
            return Ok(largest);
        };
        let body = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)) else {
            return Err(format!(
                "record at byte {at} declares {len} bytes, beyond the file"
            ));
        };
        if end > buf.len() {
            return Ok(largest); // a truncated last record
        }
        if buf[at] == CHUNK {
            let uncompressed = u64_at(buf, body + 16).unwrap_or(0);
            if uncompressed > RATIO * len + (1 << 20) {
                return Err(format!(
                    "chunk at byte {at} declares {uncompressed} uncompressed bytes from {len}: a damaged log"
                ));
            }
            largest = largest.max(uncompressed as usize);
        }
        at = end;
    }
    Ok(largest)
}

/// A message record of a log: its channel's topic and the record's fields.
struct Raw {
    topic: String,
    sequence: u32,
    log_time: u64,
    data: Vec<u8>,
}

/// The message records of a log in file order, read with the mcap crate's sans-io
/// reader: each chunk's CRC checked before its records are parsed and no record longer
/// than `limit` ([`check_chunk_sizes`]; a damaged length inside a chunk made the
/// streaming reader reserve 7·10¹⁸ bytes), and the first error, where reading stopped.
fn raw_messages(buf: &[u8], limit: usize) -> (Vec<Raw>, Option<String>) {
    let mut metadata = Vec::new();
    raw_records(buf, limit, &mut metadata)
}

/// A metadata record: its name and pairs.
pub type Metadata = (String, BTreeMap<String, String>);

/// The metadata records of a log, in file order (also an unfinished log's) — a
/// continued run's [`crate::run::RESTART_METADATA`].
pub fn metadata(path: &Path) -> Result<Vec<Metadata>, Error> {
    let buf = std::fs::read(path)
        .map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))?;
    let limit =
        check_chunk_sizes(&buf).map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
    let mut out = Vec::new();
    raw_records(&buf, limit, &mut out);
    Ok(out)
}

/// [`raw_messages`], the metadata records into `metadata`.
fn raw_records(
    buf: &[u8],
    limit: usize,
    metadata: &mut Vec<Metadata>,
) -> (Vec<Raw>, Option<String>) {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut topics: std::collections::HashMap<u16, String> = Default::default();
    let (mut out, mut at) = (Vec::new(), 0usize);
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let n = n.min(buf.len() - at);
                reader.insert(n).copy_from_slice(&buf[at..at + n]);
                reader.notify_read(n);
                at += n;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(mcap::records::Record::Channel(c)) => {
                        topics.insert(c.id, c.topic);
                    }
                    Ok(mcap::records::Record::Metadata(m)) => {
                        metadata.push((m.name, m.metadata));
                    }
                    Ok(mcap::records::Record::Message { header, data }) => {
                        let Some(topic) = topics.get(&header.channel_id) else {
                            return (
                                out,
                                Some(format!(
                                    "a message on unknown channel {}",
                                    header.channel_id
                                )),
                            );
                        };
                        out.push(Raw {
                            topic: topic.clone(),
                            sequence: header.sequence,
                            log_time: header.log_time,
                            data: data.into_owned(),
                        });
                    }
                    Ok(_) => {}
                    Err(e) => return (out, Some(e.to_string())),
                }
            }
            Err(e) => return (out, Some(e.to_string())),
        }
    }
    (out, None)
}

pub fn read(path: &Path) -> Result<(Vec<Recorded>, bool), Error> {
    let buf = std::fs::read(path)
        .map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))?;
    // the MCAP magic first: an empty file, a JSON file, random bytes are not logs
    if !buf.starts_with(b"\x89MCAP0\r\n") {
        return Err(Error::new(format!(
            "{}: not an MCAP log of the coupler ({}; a log is the DIR/exchange.mcap of `coupler run`)",
            path.display(),
            if buf.is_empty() { "the file is empty".to_string() } else { format!("{} bytes without the MCAP magic", buf.len()) }
        )));
    }
    let limit =
        check_chunk_sizes(&buf).map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
    let finished = mcap::Summary::read(&buf).ok().flatten().is_some();
    let (records, stopped) = raw_messages(&buf, limit);
    if let (true, Some(e)) = (records.is_empty() && !finished, &stopped) {
        // nothing readable at all: not a log
        return Err(Error::new(format!(
            "{}: not an MCAP log of the coupler ({e}; a log is the DIR/exchange.mcap of `coupler run`)",
            path.display()
        )));
    }
    let mut out = Vec::new();
    // the unfinished tail of a log whose writer died (or a damaged chunk) ends the list
    for m in records {
        let Some((process, direction, _)) = parse_topic(&m.topic) else {
            continue;
        };
        if let Ok(h) = wire::Header::from_bytes(&m.data) {
            if h.magic == wire::MAGIC && h.version != wire::VERSION {
                return Err(Error::new(format!(
                    "{}: recorded with protocol version {}; this coupler speaks version {} (its lifecycle messages differ): record the run again with this coupler",
                    path.display(),
                    h.version,
                    wire::VERSION
                )));
            }
        }
        let message = Message::from_bytes(&m.data).map_err(|e| {
            Error::new(format!(
                "{}: message {} on {}: {e}",
                path.display(),
                m.sequence,
                m.topic
            ))
        })?;
        out.push(Recorded {
            process,
            direction,
            log_time: m.log_time,
            message,
        });
    }
    Ok((out, finished))
}
