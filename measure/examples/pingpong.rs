//! The raw one-hop ping-pong between two processes, as a table:
//! `quad_measure::pingpong::in_process`, the bench's raw hop, for chosen
//! placements, wait strategies and events.
//!
//! `cargo run --release -p quad-measure --example pingpong -- \
//!     [--placement same|split|all] [--strategy block|spin|yield|hybrid[:us]|all] [--n 20000] [--max-s 10]
//!     [--event socket|futex|all]`
//!
//! `--event` picks the iceoryx2 event behind the wake-ups: `socket` is
//! `ipc::Service` (a unix datagram socket per listener, iceoryx2's default and
//! what the Python bindings use), `futex` a service type that differs from it
//! only in `Event = SemaphoreShmCountingBitSet` (a process-shared semaphore
//! in shared memory, i.e. a futex). The two do not interoperate: a service
//! is opened with one or the other by every side.
//!
//! The ping side re-executes its own binary with `--pong ...` as the pong side.
//! `pingpong --cleanup` removes stale resources of dead nodes (after `kill -9`).
//! `same` pins both processes to core 0, `split` pins ping to core 0 and pong to core 1.
//! One-way hop = receiver's CLOCK_MONOTONIC at receive - sender's `publish_ns`
//! (both directions pooled); round trip = measured by ping.

use std::process::Command;
use std::time::Duration;

use hdrhistogram::Histogram;
use quad_measure::pingpong::{self, Patience, PingError, Side, Sides};
use quad_wire::transport::{WaitStrategy, WakeEvent};

/// How long each side waits for the other.
const PATIENCE: Patience = Patience {
    connect: Duration::from_secs(10),
    answer: Duration::from_secs(10),
    relay: Duration::from_secs(30),
};

type Error = Box<dyn std::error::Error>;

/// One row: `n` round trips (after a warm-up) or `max_s` seconds.
fn row(
    event: WakeEvent,
    placement: &str,
    wait: WaitStrategy,
    n: u64,
    max_s: f64,
) -> Result<(), Error> {
    let pong_core = if placement == "same" { 0 } else { 1 };
    let side = |core| Side {
        core: Some(core),
        wait,
    };
    let sides = Sides {
        ping: side(0),
        pong: side(pong_core),
        event,
    };
    let warm_up = 200.min(n / 10);
    let mut hops = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
    let mut rtts = hops.clone();
    let mut pong = Command::new(std::env::current_exe()?);
    pong.arg("--pong");
    let budget = Duration::from_secs_f64(max_s);
    let ran = pingpong::in_process(pong, sides, PATIENCE, (n + warm_up, budget), |r| {
        if r.k >= warm_up {
            for hop in r.hops() {
                hops.saturating_record(hop);
            }
            rtts.saturating_record(r.round_ns());
        }
        Ok::<(), PingError>(())
    })?;
    let us = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    println!(
        "| {event} | {placement} | {wait} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} |",
        ran.rounds.saturating_sub(warm_up),
        us(&hops, 0.5),
        us(&hops, 0.99),
        us(&rtts, 0.5),
        us(&rtts, 0.99),
        ran.took.as_secs_f64()
    );
    Ok(())
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("--cleanup") => {
            // After a SIGKILL: remove what dead nodes left behind.
            let n = quad_wire::transport::cleanup_dead_nodes();
            println!("cleaned {n} dead node(s)");
            return Ok(());
        }
        Some("--pong") => return Ok(pingpong::pong_process(&args[2..], PATIENCE.relay)?),
        _ => {}
    }
    let (mut placement, mut strategy, mut event) =
        ("all".to_string(), "all".to_string(), "all".to_string());
    let (mut n, mut max_s) = (20_000u64, 10.0f64);
    let mut it = args.iter().skip(1);
    while let Some(a) = it.next() {
        let v = it.next().ok_or_else(|| format!("{a} needs a value"))?;
        match a.as_str() {
            "--placement" => placement = v.clone(),
            "--strategy" => strategy = v.clone(),
            "--n" => n = v.parse()?,
            "--max-s" => max_s = v.parse()?,
            "--event" => event = v.clone(),
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let placements = match placement.as_str() {
        "all" => vec!["same", "split"],
        p => vec![p],
    };
    let strategies = match strategy.as_str() {
        "all" => vec![
            WaitStrategy::Block,
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Hybrid { spin_ns: 50_000 },
        ],
        s => vec![s.parse()?],
    };
    let events = match event.as_str() {
        "all" => WakeEvent::ALL.to_vec(),
        e => vec![e
            .parse()
            .map_err(|_| format!("--event {e}: expected socket, futex or all"))?],
    };
    println!("| event | placement | strategy | round trips | hop p50 us | hop p99 us | rtt p50 us | rtt p99 us | wall s |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for p in &placements {
        for &s in &strategies {
            // Interleaved: the events of one row back to back.
            for &ev in &events {
                row(ev, p, s, n, max_s)?;
            }
        }
    }
    Ok(())
}
