//! Raw iceoryx2 one-hop ping-pong between two processes.
//!
//! `cargo run --release -p quad-wire --example pingpong -- \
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

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
// `ipc::Service` with the futex-based semaphore event (the transport's own).
use quad_wire::transport::{Futex, WaitStrategy};
use quad_wire::wire::monotonic_ns;

#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("quadpipe.pingpong.v1.Stamp")]
struct Stamp {
    seq: u64,
    publish_ns: u64,
    /// pong -> ping: the ping->pong hop measured by pong.
    hop_ns: u64,
}

const STOP: u64 = u64::MAX;

struct Ends<S: iceoryx2::service::Service> {
    publisher: iceoryx2::port::publisher::Publisher<S, Stamp, ()>,
    notifier: iceoryx2::port::notifier::Notifier<S>,
    subscriber: Subscriber<S, Stamp, ()>,
    listener: Listener<S>,
    tx: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, Stamp, ()>,
    rx: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, Stamp, ()>,
}

fn ends<S: iceoryx2::service::Service>(
    node: &Node<S>,
    base: &str,
    tx: &str,
    rx: &str,
) -> Result<Ends<S>, Box<dyn std::error::Error>> {
    let ps = |name: &str| {
        node.service_builder(&format!("{base}/{name}").as_str().try_into().unwrap())
            .publish_subscribe::<Stamp>()
            .history_size(0)
            .subscriber_max_buffer_size(16)
            .enable_safe_overflow(false)
            .max_publishers(1)
            .max_subscribers(1)
            .open_or_create()
    };
    let ev = |name: &str| {
        node.service_builder(&format!("{base}/{name}/wake").as_str().try_into().unwrap())
            .event()
            .open_or_create()
    };
    let txs = ps(tx)?;
    let rxs = ps(rx)?;
    let txe = ev(tx)?;
    let rxe = ev(rx)?;
    Ok(Ends {
        publisher: txs.publisher_builder().create()?,
        notifier: txe.notifier_builder().create()?,
        subscriber: rxs.subscriber_builder().create()?,
        listener: rxe.listener_builder().create()?,
        tx: txs,
        rx: rxs,
    })
}

impl<S: iceoryx2::service::Service> Ends<S> {
    fn send(&self, mut s: Stamp, notify: bool) {
        let sample = self.publisher.loan_uninit().unwrap();
        s.publish_ns = monotonic_ns();
        let sample = sample.write_payload(s);
        sample.send().unwrap();
        if notify {
            self.notifier.notify().unwrap();
        }
    }

    /// Returns the sample and the receive time.
    fn recv(&self, strategy: WaitStrategy, deadline: Instant) -> Option<(Stamp, u64)> {
        let spin_until = match strategy {
            // Back-to-back ping-pong: an `ahead` receiver never reaches its window.
            WaitStrategy::Block | WaitStrategy::Ahead { .. } => Instant::now(),
            WaitStrategy::Spin | WaitStrategy::Yield => deadline,
            WaitStrategy::Hybrid { spin_ns } => Instant::now() + Duration::from_nanos(spin_ns),
        };
        loop {
            if let Some(s) = self.subscriber.receive().unwrap() {
                return Some((*s, monotonic_ns()));
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            if now < spin_until {
                if strategy == WaitStrategy::Yield {
                    // SAFETY: sched_yield has no preconditions.
                    unsafe { libc::sched_yield() };
                } else {
                    core::hint::spin_loop();
                }
            } else {
                let _ = self
                    .listener
                    .timed_wait(|_| {}, (deadline - now).min(Duration::from_millis(100)));
            }
        }
    }
}

fn pin(core: usize) {
    let ok = core_affinity::set_for_current(core_affinity::CoreId { id: core });
    assert!(ok, "cannot pin to core {core}");
}

fn pong<S: iceoryx2::service::Service>(
    base: &str,
    core: usize,
    strategy: WaitStrategy,
) -> Result<(), Box<dyn std::error::Error>> {
    pin(core);
    let node = NodeBuilder::new().create::<S>()?;
    let e = ends(&node, base, "pong", "ping")?;
    let notify = strategy.needs_notify();
    loop {
        let Some((s, t)) = e.recv(strategy, Instant::now() + Duration::from_secs(30)) else {
            return Err("pong: no ping for 30 s".into());
        };
        if s.seq == STOP {
            return Ok(());
        }
        e.send(
            Stamp {
                seq: s.seq,
                publish_ns: 0,
                hop_ns: t - s.publish_ns,
            },
            notify,
        );
    }
}

fn pct(v: &mut [u64], p: f64) -> f64 {
    v.sort_unstable();
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i] as f64 / 1000.0
}

/// Wait until both directions are connected.
fn wait_connected<S: iceoryx2::service::Service>(e: &Ends<S>) {
    let t0 = Instant::now();
    while e.tx.dynamic_config().number_of_subscribers() < 1
        || e.rx.dynamic_config().number_of_publishers() < 1
    {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "pong did not show up"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn ping<S: iceoryx2::service::Service>(
    event: &str,
    placement: &str,
    strategy: WaitStrategy,
    n: usize,
    max_s: f64,
) -> Result<(), Box<dyn std::error::Error>> {
    let (ping_core, pong_core) = if placement == "same" { (0, 0) } else { (0, 1) };
    pin(ping_core);
    let base = format!(
        "quadpipe/pingpong/{:x}-{:x}",
        std::process::id(),
        monotonic_ns()
    );
    let node = NodeBuilder::new().create::<S>()?;
    let e = ends(&node, &base, "ping", "pong")?;
    let mut child = Command::new(std::env::current_exe()?)
        .args([
            "--pong",
            event,
            &base,
            &pong_core.to_string(),
            &strategy.to_string(),
        ])
        .stdin(Stdio::null())
        .spawn()?;
    wait_connected(&e);
    let notify = strategy.needs_notify();
    let warmup = 200.min(n / 10);
    let (mut hops, mut rtts) = (Vec::with_capacity(2 * n), Vec::with_capacity(n));
    let start = Instant::now();
    let mut done = 0;
    for seq in 0..(n + warmup) as u64 {
        if start.elapsed().as_secs_f64() > max_s {
            break;
        }
        let sent = monotonic_ns();
        e.send(
            Stamp {
                seq,
                publish_ns: 0,
                hop_ns: 0,
            },
            notify,
        );
        let Some((s, t)) = e.recv(strategy, Instant::now() + Duration::from_secs(10)) else {
            return Err(format!("ping: lost pong {seq}").into());
        };
        assert_eq!(s.seq, seq);
        if seq as usize >= warmup {
            hops.push(s.hop_ns);
            hops.push(t - s.publish_ns);
            rtts.push(t - sent);
            done += 1;
        }
    }
    e.send(
        Stamp {
            seq: STOP,
            publish_ns: 0,
            hop_ns: 0,
        },
        true,
    );
    child.wait()?;
    let wall = start.elapsed().as_secs_f64();
    println!(
        "| {event} | {placement} | {strategy} | {done} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} |",
        pct(&mut hops, 0.5),
        pct(&mut hops, 0.99),
        pct(&mut rtts, 0.5),
        pct(&mut rtts, 0.99),
        wall
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    set_log_level_from_env_or(LogLevel::Error);
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--cleanup") {
        // After a SIGKILL: remove what dead nodes left behind.
        println!(
            "cleaned {} dead node(s)",
            quad_wire::transport::cleanup_dead_nodes()
        );
        return Ok(());
    }
    if args.get(1).map(String::as_str) == Some("--pong") {
        let (base, core, strategy) = (&args[3], args[4].parse()?, args[5].parse()?);
        return match args[2].as_str() {
            "futex" => pong::<Futex>(base, core, strategy),
            _ => pong::<ipc::Service>(base, core, strategy),
        };
    }
    let mut placement = "all".to_string();
    let mut strategy = "all".to_string();
    let mut n = 20_000usize;
    let mut max_s = 10.0f64;
    let mut event = "all".to_string();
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
    let placements: Vec<&str> = if placement == "all" {
        vec!["same", "split"]
    } else {
        vec![placement.as_str()]
    };
    let strategies: Vec<WaitStrategy> = if strategy == "all" {
        vec![
            WaitStrategy::Block,
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Hybrid { spin_ns: 50_000 },
        ]
    } else {
        vec![strategy.parse()?]
    };
    let events: Vec<&str> = match event.as_str() {
        "all" => vec!["socket", "futex"],
        "socket" | "futex" => vec![event.as_str()],
        other => return Err(format!("--event {other}: expected socket, futex or all").into()),
    };
    println!("| event | placement | strategy | round trips | hop p50 us | hop p99 us | rtt p50 us | rtt p99 us | wall s |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for p in &placements {
        for s in &strategies {
            // Interleaved: the two events of one row back to back.
            for ev in &events {
                match *ev {
                    "futex" => ping::<Futex>(ev, p, *s, n, max_s)?,
                    _ => ping::<ipc::Service>(ev, p, *s, n, max_s)?,
                }
            }
        }
    }
    Ok(())
}
