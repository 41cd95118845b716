//! The run's own floor: a raw one-hop ping-pong over
//! iceoryx2, measured for about 100 ms after the chain connected and
//! before the first tick, with the run's placement and wait strategies
//! (the orchestrator's thread pings, a thread pinned to the plant's core
//! answers). A latency budget relative to the floor holds on a machine
//! twice as slow as one where it was written. Cheaper than the bench's
//! raw ping-pong: no process is spawned.

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::Serialize;

use quad_wire::transport::{self, Node, TransportError, WaitStrategy, WakeEvent};
use quad_wire::wire::{self, who, CommandMsg, Header, RunLimits, TickMsg};

/// Round trips at most (the time budget usually ends the measurement first).
const MAX_ROUND_TRIPS: u64 = 5000;

/// What the floor measurement found.
#[derive(Debug, Clone, Serialize)]
pub struct Floor {
    /// Median of the one-way hops (both directions) [ns].
    pub raw_hop_p50_ns: u64,
    pub raw_hop_p99_ns: u64,
    pub round_trips: u64,
    /// How long it was measured [ms].
    pub measured_ms: f64,
    pub method: &'static str,
}

/// Why the floor could not be measured (the run goes on without one).
#[derive(Debug, thiserror::Error)]
pub enum FloorError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("the floor's pong thread {0}")]
    Pong(&'static str),
    #[error("cannot pin the floor's pong thread: {0}")]
    Pin(#[source] quad_wire::host::PinError),
}

/// Ping-pong for about `budget` from this thread (already placed where the
/// orchestrator runs, waiting with `ping_wait`) to a thread on `pong_core`
/// waiting with `pong_wait`, on services of a fresh run id that are gone
/// when this returns, woken by `event`.
pub fn measure(
    budget: Duration,
    ping_wait: WaitStrategy,
    pong_core: Option<usize>,
    pong_wait: WaitStrategy,
    event: WakeEvent,
) -> Result<Floor, FloorError> {
    let run_id = transport::unique_run_id();
    let node = Node::new(run_id, "floor-ping", event)?;
    let _services = node.create_services(&RunLimits::default())?;
    let mut out = node.outbox::<TickMsg>()?;
    out.set_notify(pong_wait.needs_notify());
    let inbox = node.inbox::<CommandMsg>().open()?;
    let notify_back = ping_wait.needs_notify();
    let pong = std::thread::Builder::new()
        .name("floor-pong".into())
        .spawn(move || pong(run_id, pong_core, pong_wait, notify_back, event))
        .map_err(|_| FloorError::Pong("cannot start"))?;
    let result = ping(&out, &inbox, run_id, ping_wait, budget);
    let mut stop = Header::new(who::ORCHESTRATOR, run_id, 0, 0.0);
    stop.flags = wire::flags::STOP;
    let _ = out.send(TickMsg {
        header: stop,
        ..Default::default()
    });
    let ponged = pong.join().map_err(|_| FloorError::Pong("panicked"))?;
    let floor = result?;
    ponged?;
    Ok(floor)
}

fn ping(
    out: &transport::Outbox<TickMsg>,
    inbox: &transport::Inbox<CommandMsg>,
    run_id: u64,
    wait: WaitStrategy,
    budget: Duration,
) -> Result<Floor, FloorError> {
    let connect_by = Instant::now() + Duration::from_secs(2);
    while inbox.publishers() < 1 || out.subscribers() < 1 {
        if Instant::now() > connect_by {
            return Err(FloorError::Pong("did not connect"));
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .expect("static histogram bounds are valid");
    let started = Instant::now();
    let mut k = 0;
    while k < MAX_ROUND_TRIPS && started.elapsed() < budget {
        let sent = out.send(TickMsg {
            header: Header::new(who::ORCHESTRATOR, run_id, k, 0.0),
            ..Default::default()
        })?;
        let r = inbox
            .recv(wait, Some(Instant::now() + Duration::from_secs(1)))?
            .ok_or(FloorError::Pong("did not answer"))?;
        let now = wire::monotonic_ns();
        h.saturating_record(r.header.recv_ns.saturating_sub(sent.publish_ns).max(1));
        h.saturating_record(now.saturating_sub(r.header.publish_ns).max(1));
        k += 1;
    }
    Ok(Floor {
        raw_hop_p50_ns: h.value_at_quantile(0.5),
        raw_hop_p99_ns: h.value_at_quantile(0.99),
        round_trips: k,
        measured_ms: started.elapsed().as_secs_f64() * 1e3,
        method: "raw one-hop ping-pong over iceoryx2 before the first tick: the orchestrator's thread and a thread on the plant's core, with their wait strategies",
    })
}

/// Echo every tick as a command stamped with its arrival, until STOP.
fn pong(
    run_id: u64,
    core: Option<usize>,
    wait: WaitStrategy,
    notify: bool,
    event: WakeEvent,
) -> Result<(), FloorError> {
    if let Some(c) = core {
        quad_wire::host::pin_to_core(c).map_err(FloorError::Pin)?;
    }
    let node = Node::new(run_id, "floor-pong", event)?;
    let inbox = node.inbox::<TickMsg>().open()?;
    let mut out = node.outbox::<CommandMsg>()?;
    out.set_notify(notify);
    loop {
        let Some(t) = inbox.recv(wait, Some(Instant::now() + Duration::from_secs(2)))? else {
            return Err(FloorError::Pong("heard nothing for 2 s"));
        };
        let recv_ns = wire::monotonic_ns();
        if t.header.is_stop() {
            return Ok(());
        }
        let mut h = Header::new(who::CONTROLLER, run_id, t.header.tick, 0.0);
        h.recv_ns = recv_ns;
        out.send(CommandMsg {
            header: h,
            ..Default::default()
        })?;
    }
}
