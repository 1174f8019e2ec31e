//! Exchange speed: the round trip of a small request and of an 8 MB field between the
//! coupler side and an echoing process side (another thread, so another core), over the
//! wire protocol on iceoryx2, with and without MCAP recording of both directions.
//!
//! `cargo run --release -p coupler --example wire_bench`

use coupler::record::{Direction, Recorder};
use std::time::{Duration, Instant};
use wire::{Kind, Link, Message, Side};

fn main() {
    let run = wire::new_run_id();
    let coupler = Link::open(run, "bench", Side::Coupler).expect("link");
    let echo = std::thread::spawn(move || {
        let p = Link::open(run, "bench", Side::Process).expect("link");
        p.send(&Message::new(Kind::Hello, run, 0, 0.0, "", &[]))
            .unwrap();
        loop {
            if let Ok(Some(m)) = p.receive(Duration::from_secs(10)) {
                if m.kind() == Some(Kind::Shutdown) {
                    break;
                }
                let mut r = m.clone();
                r.header.kind = Kind::StepDone as u16;
                p.send(&r).unwrap();
            }
        }
    });
    let wait = |l: &Link| loop {
        if let Some(m) = l.receive(Duration::from_secs(10)).unwrap() {
            return m;
        }
    };
    wait(&coupler); // hello
    let dir = std::env::temp_dir().join(format!("wire-bench-{run:x}"));
    std::fs::create_dir_all(&dir).unwrap();
    println!("| payload | MCAP | round trips | mean round trip | throughput |");
    println!("|---|---|---|---|---|");
    for (label, words, n) in [
        ("10 values", 10usize, 5000usize),
        ("8 MB field", 1 << 20, 40),
    ] {
        for record in [false, true] {
            let mut rec = Recorder::create(&dir.join("bench.mcap")).unwrap();
            let data: Vec<f64> = (0..words).map(|i| i as f64).collect();
            let m = Message::new(Kind::Traction, run, 0, 0.0, "", &data);
            // warm up (the first large loan grows the segment)
            coupler.send(&m).unwrap();
            wait(&coupler);
            let t = Instant::now();
            for _ in 0..n {
                if record {
                    rec.record("bench", Direction::Down, &m).unwrap();
                }
                coupler.send(&m).unwrap();
                let r = wait(&coupler);
                if record {
                    rec.record("bench", Direction::Up, &r).unwrap();
                }
            }
            let dt = t.elapsed().as_secs_f64() / n as f64;
            rec.finish().unwrap();
            let mb = (words * 8) as f64 * 2.0 / 1e6;
            println!(
                "| {label} | {} | {n} | {:.1} µs | {:.2} GB/s |",
                if record { "yes" } else { "no" },
                dt * 1e6,
                mb / dt / 1e3
            );
        }
    }
    coupler
        .send(&Message::new(Kind::Shutdown, run, 0, 0.0, "", &[]))
        .unwrap();
    echo.join().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
