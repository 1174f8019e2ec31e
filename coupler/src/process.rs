//! A participant of the run: a launched process, its command, its link, its stderr
//! (echoed as progress, the last lines kept for error messages), the watch on its life
//! while the coupler waits, and what its handshake said (protocol, capabilities) and its
//! Ready (steps, report names, outputs, interface nodes).

use crate::record::{Direction, Recorder};
use fem::Error;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use wire::{Kind, Link, Message, Side};

/// stderr lines kept for the error message of a failed process
const TAIL: usize = 12;

/// The default time a launched program has for its Hello, in seconds
/// (`coupling.handshake_timeout_s`): the processes send it before any work.
pub const HANDSHAKE_S: u64 = 30;

pub struct Process {
    pub name: String,
    pub command: String,
    child: Child,
    link: Link,
    tail: Arc<Mutex<VecDeque<String>>>,
    reader: Option<std::thread::JoinHandle<()>>,
    /// seconds the coupler waited for this process's replies (its compute time)
    pub wait_s: f64,
    /// the part of `wait_s` between the set-up and the shutdown (the steps), against
    /// which the process's own busy time is compared
    pub steps_wait_s: f64,
    /// whether the steps are under way ([`Process::steps_wait_s`])
    pub stepping: bool,
    /// seconds in sending, receiving (decode) and recording
    pub exchange_s: f64,
    /// the part of `exchange_s` spent handing the messages to the log ([`Recorder`])
    pub log_s: f64,
    pub messages: usize,
    pub timeout: Duration,
    /// how long its Hello may take (a program that never speaks the protocol is named
    /// after this, not after `timeout`)
    pub handshake: Duration,
    /// the capabilities its Hello named
    pub capabilities: Vec<String>,
    /// what its Ready said (after [`Process::set_up`])
    pub ready: wire::serve::Ready,
    /// the last message sent to it: its kind, step, coupling iteration and time (named
    /// when it does not answer)
    last_sent: Option<(Kind, u64, u32, f64)>,
}

impl Process {
    /// Open the link, then launch `COMMAND… serve --run-id RUN --name NAME` (`command`:
    /// the program and its arguments, as words).
    pub fn launch(
        name: &str,
        command: &[String],
        run_id: u64,
        timeout: Duration,
    ) -> Result<Process, Error> {
        let link = Link::open(run_id, name, Side::Coupler).map_err(Error::new)?;
        let (program, words) = command
            .split_first()
            .ok_or_else(|| Error::new(format!("{name}: empty command")))?;
        let shown = wire::cli::shell_join(command);
        let mut command_line = Command::new(program);
        // its own process group, SIGKILL when the coupler dies (wire::lifetime)
        wire::lifetime::own_group_dying_with_parent(&mut command_line);
        let mut child = command_line
            .args(words)
            .args(["serve", "--run-id", &format!("{run_id:x}"), "--name", name])
            .args(["--timeout", &timeout.as_secs_f64().to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| Error::new(format!("{name}: cannot start {shown}: {e}")))?;
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let stderr = child.stderr.take().expect("piped");
        let t = tail.clone();
        let reader = std::thread::spawn(move || {
            // bytes, shown lossily: a byte that is not UTF-8 must not stop the reading
            // (the child would block on a full pipe, its last words would be lost)
            let mut stderr = BufReader::new(stderr);
            let mut bytes = Vec::new();
            loop {
                bytes.clear();
                match stderr.read_until(b'\n', &mut bytes) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {}
                }
                let line = String::from_utf8_lossy(&bytes)
                    .trim_end_matches(['\n', '\r'])
                    .to_string();
                eprintln!("{line}");
                let mut q = t.lock().expect("tail");
                if q.len() == TAIL {
                    q.pop_front();
                }
                q.push_back(line);
            }
        });
        Ok(Process {
            name: name.to_string(),
            command: shown,
            child,
            link,
            tail,
            reader: Some(reader),
            wait_s: 0.0,
            steps_wait_s: 0.0,
            stepping: false,
            exchange_s: 0.0,
            log_s: 0.0,
            messages: 0,
            timeout,
            handshake: timeout.min(Duration::from_secs(HANDSHAKE_S)),
            capabilities: Vec::new(),
            ready: Default::default(),
            last_sent: None,
        })
    }

    fn stderr_tail(&mut self) -> String {
        // let the reader drain what the process wrote before it died
        if let Some(h) = self.reader.take() {
            let start = Instant::now();
            while !h.is_finished() && start.elapsed() < Duration::from_millis(500) {
                std::thread::sleep(Duration::from_millis(10));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
        let q = self.tail.lock().expect("tail");
        if q.is_empty() {
            "(no stderr output)".into()
        } else {
            q.iter().cloned().collect::<Vec<_>>().join("\n  ")
        }
    }

    pub fn send(&mut self, rec: &mut Recorder, m: &Message) -> Result<(), Error> {
        let t = Instant::now();
        rec.record(&self.name, Direction::Down, m)?;
        self.log_s += t.elapsed().as_secs_f64();
        // interface data and a Rollback wait for the request after them: no wake-up
        let sent = match m.kind().is_some_and(Kind::wakes) {
            true => self.link.send(m),
            false => self.link.post(m),
        };
        sent.map_err(|e| {
            Error::new(format!(
                "{}: sending {}: {e}",
                self.name,
                m.kind().expect("kind").name()
            ))
        })?;
        self.messages += 1;
        self.exchange_s += t.elapsed().as_secs_f64();
        self.last_sent = m
            .kind()
            .map(|k| (k, m.header.step, m.header.iteration, m.header.time));
        Ok(())
    }

    /// What the process was last asked: " after its solve of step 9 (iteration 2, t =
    /// 0.45)", or nothing before the first message.
    fn asked(&self) -> String {
        match self.last_sent {
            // the wire counts from 0, the coupler's messages from 1
            Some((k, step, iteration, t)) => format!(
                " after its {} of step {} (iteration {}, t = {t})",
                k.name(),
                step + 1,
                iteration + 1
            ),
            None => String::new(),
        }
    }

    /// The process's next message, which must be one of `kinds` (an Error message, a
    /// malformed message, the process's death or the timeout are errors naming the
    /// process and the reason).
    pub fn receive(&mut self, rec: &mut Recorder, kinds: &[Kind]) -> Result<Message, Error> {
        self.receive_within(rec, kinds, self.timeout)
    }

    /// [`Process::receive`] with its own timeout.
    fn receive_within(
        &mut self,
        rec: &mut Recorder,
        kinds: &[Kind],
        timeout: Duration,
    ) -> Result<Message, Error> {
        let start = Instant::now();
        let interrupted = |p: &Process, name: &str| {
            Error::new(format!(
                "interrupted by {name} while waiting for {}'s {:?}{}: the processes are stopped and the log is closed",
                p.name,
                kinds.iter().map(|k| k.name()).collect::<Vec<_>>(),
                p.asked()
            ))
        };
        loop {
            if let Some((_, name)) = wire::lifetime::termination() {
                return Err(interrupted(self, name));
            }
            match self.link.receive(Duration::from_millis(50)) {
                Ok(Some(m)) => {
                    let waited = start.elapsed().as_secs_f64();
                    self.wait_s += waited;
                    if self.stepping {
                        self.steps_wait_s += waited;
                    }
                    let t = Instant::now();
                    rec.record(&self.name, Direction::Up, &m)?;
                    self.messages += 1;
                    let logged = t.elapsed().as_secs_f64();
                    self.exchange_s += logged;
                    self.log_s += logged;
                    let k = m.kind().expect("validated");
                    if k == Kind::Error {
                        return Err(Error::new(format!("{}: {}", self.name, m.text)));
                    }
                    if !kinds.contains(&k) {
                        return Err(Error::new(format!(
                            "{}: sent {} where the coupler expected {:?}",
                            self.name,
                            k.name(),
                            kinds.iter().map(|k| k.name()).collect::<Vec<_>>()
                        )));
                    }
                    return Ok(m);
                }
                Ok(None) => {}
                // the signal interrupted the wait
                Err(_) if wire::lifetime::termination().is_some() => {
                    let (_, name) = wire::lifetime::termination().expect("caught");
                    return Err(interrupted(self, name));
                }
                Err(e) => {
                    return Err(Error::new(format!(
                        "{}: a malformed message: {e}",
                        self.name
                    )))
                }
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                let tail = self.stderr_tail();
                return Err(Error::new(format!(
                    "{} ({}) exited ({status}) while the coupler waited for {:?}{}; its last stderr lines:\n  {tail}",
                    self.name,
                    self.command,
                    kinds.iter().map(|k| k.name()).collect::<Vec<_>>(),
                    self.asked()
                )));
            }
            if start.elapsed() > timeout && kinds == [Kind::Hello] {
                let tail = self.stderr_tail();
                return Err(Error::new(format!(
                    "{}: no Hello within the handshake timeout of {:.1} s: {} does not speak the protocol (it is started as `… serve --run-id ID --name {}` and must answer with a Hello, see wire::serve), or starts slowly (coupling.handshake_timeout_s); its last stderr lines:\n  {tail}",
                    self.name,
                    timeout.as_secs_f64(),
                    self.command,
                    self.name
                )));
            }
            if start.elapsed() > timeout {
                let tail = self.stderr_tail();
                return Err(Error::new(format!(
                    "{}: no reply within the timeout of {:.1} s (waiting for {:?}{}); its last stderr lines:\n  {tail}",
                    self.name,
                    timeout.as_secs_f64(),
                    kinds.iter().map(|k| k.name()).collect::<Vec<_>>(),
                    self.asked()
                )));
            }
        }
    }

    /// The handshake: the Hello must speak this protocol version and have the
    /// capabilities in `needs` (what the coupling scheme asks of this process); then
    /// Setup with `setup` (TOML text) and the Ready, kept in `self.ready`.
    pub fn set_up(
        &mut self,
        rec: &mut Recorder,
        run_id: u64,
        setup: &str,
        needs: &[&str],
    ) -> Result<(), Error> {
        let hello = self.receive_within(rec, &[Kind::Hello], self.handshake)?;
        let protocol = format!("protocol={}", wire::VERSION);
        if !hello.text.split_whitespace().any(|w| w == protocol) {
            return Err(Error::new(format!(
                "{}: speaks '{}', not protocol {}",
                self.name,
                hello.text,
                wire::VERSION
            )));
        }
        self.capabilities = hello
            .text
            .split_whitespace()
            .find_map(|w| w.strip_prefix("capabilities="))
            .map(|c| c.split(',').map(str::to_string).collect())
            .unwrap_or_default();
        if let Some(missing) = needs
            .iter()
            .find(|n| !self.capabilities.iter().any(|c| c == *n))
        {
            return Err(Error::new(format!(
                "{}: the coupling scheme needs capability '{missing}', the process has {:?}",
                self.name, self.capabilities
            )));
        }
        self.send(rec, &Message::new(Kind::Setup, run_id, 0, 0.0, setup, &[]))?;
        let ready = self.receive(rec, &[Kind::Ready])?;
        self.ready = wire::serve::Ready::parse(&ready)
            .map_err(|e| Error::new(format!("{}: {e}", self.name)))?;
        Ok(())
    }

    /// Position of a StepDone number by its name in the Ready's report.
    pub fn report_index(&self, name: &str) -> Option<usize> {
        self.ready.report.iter().position(|r| r == name)
    }

    /// Wait for the process to exit (after Shutdown); kill it after `grace`.
    pub fn finish(mut self, grace: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                if let Some(h) = self.reader.take() {
                    let _ = h.join();
                }
                return Some(s);
            }
            if start.elapsed() > grace {
                wire::lifetime::kill_group(self.child.id());
                let s = self.child.wait().ok();
                if let Some(h) = self.reader.take() {
                    let _ = h.join();
                }
                return s;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Stop the process now (a failed run): SIGKILL to its process group (a wrapper's
    /// children too), then reap it.
    pub fn kill(self) {
        drop(self)
    }
}

impl Drop for Process {
    /// A process not finished is killed with its group and reaped, whatever path drops
    /// it (an error, a panic unwinding the coupler).
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            wire::lifetime::kill_group(self.child.id());
            let _ = self.child.wait();
        }
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }
}
