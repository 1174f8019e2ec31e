//! The processes of a run die with the coupler, however it ends (`wire::lifetime`):
//! SIGTERM or SIGINT to the coupler alone stops the run through its error path (the
//! children stopped, the run's shared memory removed, the MCAP finished so that the
//! official reader reads it, exit 128 + signal); SIGKILL to the coupler alone takes its
//! children with it, a wrapper script's own children included, and the next run
//! removes what the killed one left in shared memory.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fsi_tests::children_of;

/// A long fluid run under the coupler (the Beltrami cube, 100 000 steps), its fluid
/// process started by `fluid_command` if given.
fn long_run(out: &Path, fluid_command: Option<&Path>) -> Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_coupler"));
    cmd.args([
        "run",
        "runs/beltrami.toml",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "fluid.mesh.cells=3",
        "--set",
        "scene.steps=100000",
        "--set",
        "scene.t_end=100.0",
    ]);
    if let Some(c) = fluid_command {
        cmd.args(["--command", &format!("fluid={}", c.display())]);
    }
    cmd.current_dir(fsi_tests::workspace_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until the coupler has a child and the run has recorded some steps.
fn wait_for_steps(coupler: &Child, out: &Path) -> u32 {
    let start = Instant::now();
    loop {
        let kids = children_of(coupler.id());
        let log = out.join("exchange.mcap");
        if !kids.is_empty() && std::fs::metadata(&log).map_or(0, |m| m.len()) > 50_000 {
            return kids[0];
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(pid: u32, sig: &str) {
    let s = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(s.success());
}

/// Gone, or a zombie nobody reaps (this sandbox's init does not).
fn dead(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).map_or(true, |s| {
        s.rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z'))
    })
}

fn wait_dead(pid: u32, within: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < within {
        if dead(pid) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    dead(pid)
}

/// The run id of a served process, from its command line (`--run-id HEX`).
fn run_id_of(pid: u32) -> u64 {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap();
    let args: Vec<String> = cmdline
        .split(|&b| b == 0)
        .map(|a| String::from_utf8_lossy(a).to_string())
        .collect();
    let k = args.iter().position(|a| a == "--run-id").expect("--run-id");
    u64::from_str_radix(&args[k + 1], 16).unwrap()
}

#[test]
fn sigterm_or_sigint_to_the_coupler_stops_the_children_and_closes_the_log() {
    let dir = fsi_tests::scratch("lifetime-term");
    for (sig, code) in [("TERM", 143), ("INT", 130)] {
        let out = dir.join(sig);
        let child = long_run(&out, None);
        let pid = child.id();
        let fluid = wait_for_steps(&child, &out);
        let run_id = run_id_of(fluid);
        signal(pid, sig);
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| l.starts_with("coupler:"))
            .unwrap_or("");
        println!("SIG{sig}: exit {:?}; {last}", o.status.code());
        assert_eq!(o.status.code(), Some(code), "{err}");
        assert!(last.contains(&format!("interrupted by SIG{sig}")), "{err}");
        assert!(children_of(pid).is_empty(), "a child is left");
        assert!(
            wait_dead(fluid, Duration::from_secs(5)),
            "the fluid lives on"
        );
        let left = wire::services_of_run(run_id);
        assert!(left.is_empty(), "shared memory left: {left:?}");
        // the official Python reader reads the whole log
        let check = r#"
import sys
from mcap.reader import make_reader
n = 0
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        n += 1
print(n)
"#;
        let r = Command::new(fsi_tests::python())
            .args(["-c", check, out.join("exchange.mcap").to_str().unwrap()])
            .output()
            .expect("python with mcap");
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let n: usize = String::from_utf8_lossy(&r.stdout).trim().parse().unwrap();
        println!("SIG{sig}: the official reader reads {n} messages");
        assert!(n > 10, "{n}");
    }
}

#[test]
fn sigkill_to_the_coupler_takes_its_children_and_a_wrappers_children_with_it() {
    let dir = fsi_tests::scratch("lifetime-kill");
    let fluid_bin: PathBuf = Path::new(env!("CARGO_BIN_EXE_coupler"))
        .parent()
        .unwrap()
        .join("fluid");
    // a wrapper that does not exec: the fluid is the coupler's grandchild
    let wrapper = dir.join("wrapped-fluid.sh");
    std::fs::write(
        &wrapper,
        format!("#!/bin/sh\n{} \"$@\"\nexit $?\n", fluid_bin.display()),
    )
    .unwrap();
    std::fs::set_permissions(
        &wrapper,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    for wrapped in [false, true] {
        let out = dir.join(format!("run-{wrapped}"));
        let mut child = long_run(&out, wrapped.then_some(wrapper.as_path()));
        let pid = child.id();
        let direct = wait_for_steps(&child, &out);
        let fluid = if wrapped {
            let start = Instant::now();
            loop {
                if let Some(&g) = children_of(direct).first() {
                    break g;
                }
                assert!(start.elapsed() < Duration::from_secs(30), "no grandchild");
                std::thread::sleep(Duration::from_millis(20));
            }
        } else {
            direct
        };
        let run_id = run_id_of(fluid);
        signal(pid, "KILL");
        let _ = child.wait();
        let gone =
            wait_dead(direct, Duration::from_secs(5)) && wait_dead(fluid, Duration::from_secs(5));
        println!("SIGKILL (wrapper: {wrapped}): child {direct} and fluid {fluid} dead: {gone}");
        assert!(
            gone,
            "wrapper {wrapped}: a process of the killed run lives on"
        );
        // what the killed run left in shared memory, the next run's node removes; a
        // test running beside this one may be removing the same dead nodes at this
        // moment (its cleaner holds them, this one's pass skips them), so retry a while
        let start = Instant::now();
        let left = loop {
            wire::remove_dead_nodes();
            let left = wire::services_of_run(run_id);
            if left.is_empty() || start.elapsed() > Duration::from_secs(10) {
                break left;
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        assert!(left.is_empty(), "shared memory left: {left:?}");
    }
}

/// A signal the user has the coupler ignore stays ignored (`nohup` ignores SIGHUP): a
/// SIGHUP to a coupler started under `trap '' HUP` does not end the run; SIGTERM does.
#[test]
fn an_ignored_sighup_stays_ignored() {
    let dir = fsi_tests::scratch("lifetime-nohup");
    let out = dir.join("run");
    let mut child = Command::new("sh")
        .args([
            "-c",
            &format!(
                "trap '' HUP; exec {} run runs/beltrami.toml --out {} --set fluid.mesh.cells=3 --set scene.steps=100000 --set scene.t_end=100.0",
                env!("CARGO_BIN_EXE_coupler"),
                out.display()
            ),
        ])
        .current_dir(fsi_tests::workspace_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    wait_for_steps(&child, &out);
    signal(pid, "HUP");
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "SIGHUP ended a nohup run"
    );
    signal(pid, "TERM");
    let o = child.wait_with_output().unwrap();
    println!(
        "nohup: SIGHUP ignored; then SIGTERM: exit {:?}",
        o.status.code()
    );
    assert_eq!(o.status.code(), Some(143));
    assert!(children_of(pid).is_empty());
}

/// A run stopped and continued (SIGSTOP, SIGCONT: what Ctrl-Z and `fg` do, or a
/// debugger's attach) goes on: the waits the continue interrupts are taken up again,
/// where they ended the run with "wait: InterruptSignal" before. Stopped twice, each
/// time the coupler and the fluid together, then the coupler alone; SIGTERM ends it.
#[test]
fn a_run_stopped_and_continued_goes_on() {
    let dir = fsi_tests::scratch("lifetime-stop");
    let out = dir.join("run");
    let mut child = long_run(&out, None);
    let pid = child.id();
    let fluid = wait_for_steps(&child, &out);
    let log = out.join("exchange.mcap");
    for group in [vec![pid, fluid], vec![pid]] {
        for p in &group {
            signal(*p, "STOP");
        }
        std::thread::sleep(Duration::from_millis(300));
        for p in group.iter().rev() {
            signal(*p, "CONT");
        }
        // the run records steps again
        std::thread::sleep(Duration::from_millis(300));
        let before = std::fs::metadata(&log).map_or(0, |m| m.len());
        let start = Instant::now();
        while std::fs::metadata(&log).map_or(0, |m| m.len()) <= before {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the continued run ended: {:?}",
                child
                    .wait_with_output()
                    .map(|o| String::from_utf8_lossy(&o.stderr).to_string())
            );
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "the continued run is stuck"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    signal(pid, "TERM");
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    println!(
        "stopped and continued twice; then SIGTERM: exit {:?}",
        o.status.code()
    );
    assert_eq!(o.status.code(), Some(143), "{err}");
    assert!(!err.contains("InterruptSignal"), "{err}");
}
