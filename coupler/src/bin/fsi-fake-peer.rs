//! A protocol peer that misbehaves on purpose, for the coupler's fault tests:
//! `fsi-fake-peer MODE [CAPABILITIES] serve --run-id HEX --name NAME` with MODE one of
//! `wrong-version` (a Hello of protocol version 99), `nan` (a StepDone with a NaN),
//! `crash` (exits with status 3 after the handshake), `hang` (never answers Setup);
//! CAPABILITIES (default `setup,step`) is what its Hello claims, so that it passes the
//! handshake of a scheme that needs more (the two-way grid's `rollback,displacement,…`).

use std::time::Duration;
use wire::{Kind, Link, Message, Side};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).cloned().unwrap_or_default();
    const USAGE: &str = "fsi-fake-peer MODE [CAPABILITIES] serve --run-id HEX --name NAME\n  MODE: wrong-version | nan | crash | hang (a misbehaving protocol peer for the coupler's fault tests; the coupler starts it)";
    if matches!(mode.as_str(), "--help" | "-h" | "help") {
        println!("{USAGE}");
        return;
    }
    if !["wrong-version", "nan", "crash", "hang"].contains(&mode.as_str())
        || !args.iter().any(|a| a == "--run-id")
    {
        eprintln!("fsi-fake-peer: {USAGE}");
        std::process::exit(2);
    }
    let capabilities = match args.get(2) {
        Some(c) if c != "serve" => c.clone(),
        _ => "setup,step".to_string(),
    };
    let arg = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
            .unwrap_or_default()
    };
    let run_id = u64::from_str_radix(&arg("--run-id"), 16).expect("--run-id");
    let name = arg("--name");
    let link = Link::open(run_id, &name, Side::Process).expect("link");
    let mut hello = Message::new(
        Kind::Hello,
        run_id,
        0,
        0.0,
        &format!("fake protocol=2 capabilities={capabilities}"),
        &[],
    );
    if mode == "wrong-version" {
        hello.header.version = 99;
    }
    link.send(&hello).expect("send");
    if mode == "crash" {
        eprintln!("fake peer: crashing on purpose");
        std::process::exit(3);
    }
    let wait = || loop {
        if let Ok(Some(m)) = link.receive(Duration::from_millis(100)) {
            return m;
        }
    };
    let _setup = wait();
    if mode == "hang" {
        std::thread::sleep(Duration::from_secs(600));
    }
    let ready = wire::serve::Ready {
        steps: 1,
        report: vec!["a".into(), "b".into()],
        ..Default::default()
    };
    link.send(&ready.message(run_id)).expect("send");
    let _begin = wait();
    let _solve = wait();
    let mut done = Message::new(Kind::StepDone, run_id, 0, 0.0, "", &[1.0, 2.0]);
    if mode == "nan" {
        // bypass the encoder's checks: a NaN in the payload
        done.numbers[1] = f64::NAN;
    }
    link.send(&done).expect("send");
    std::thread::sleep(Duration::from_secs(5));
}
