//! The run's own floor: a raw one-hop ping-pong over
//! iceoryx2, measured for about 100 ms after the chain connected and
//! before the first tick, with the run's placement and wait strategies
//! (the orchestrator's thread pings, a thread pinned to the plant's core
//! answers). A latency budget relative to the floor holds on a machine
//! twice as slow as one where it was written. Cheaper than the bench's
//! raw ping-pong: no process is spawned.

use std::time::Duration;

use hdrhistogram::Histogram;
use serde::Serialize;

use quad_wire::transport::{TransportError, WaitStrategy, WakeEvent};

use crate::pingpong::{self, Patience, PingError, Side, Sides};

/// Round trips at most (the time budget usually ends the measurement first).
const MAX_ROUND_TRIPS: u64 = 5000;

/// How long the orchestrator's thread waits for the pong thread.
const PATIENCE: Patience = Patience {
    connect: Duration::from_secs(2),
    answer: Duration::from_secs(1),
    relay: Duration::from_secs(2),
};

/// What the floor measurement found.
#[derive(Debug, Clone, Serialize)]
pub struct Floor {
    /// Median of the one-way hops (both directions) \[ns].
    pub raw_hop_p50_ns: u64,
    /// 99th percentile of the one-way hops \[ns].
    pub raw_hop_p99_ns: u64,
    /// Round trips measured.
    pub round_trips: u64,
    /// How long it was measured \[ms].
    pub measured_ms: f64,
    /// How it was measured, for the report.
    pub method: &'static str,
}

/// Why the floor could not be measured (the run goes on without one).
#[derive(Debug, thiserror::Error)]
pub enum FloorError {
    /// A node, service or port of the ping-pong.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The pong thread did not start, connect, answer or end.
    #[error("the floor's pong thread {0}")]
    Pong(&'static str),
    /// The pong thread could not pin itself to the plant's core.
    #[error("cannot pin the floor's pong thread: {0}")]
    Pin(#[source] quad_wire::host::PinError),
}

impl From<PingError> for FloorError {
    fn from(e: PingError) -> Self {
        match e {
            PingError::Transport(e) => FloorError::Transport(e),
            PingError::Pin(e) => FloorError::Pin(e),
            PingError::Connect => FloorError::Pong("did not connect"),
            PingError::Unanswered { .. } => FloorError::Pong("did not answer"),
            PingError::Unheard => FloorError::Pong("heard nothing for 2 s"),
            PingError::Spawn(_) => FloorError::Pong("cannot start"),
            PingError::Panicked => FloorError::Pong("panicked"),
            PingError::StopLost | PingError::Args(_) => FloorError::Pong("ended unexpectedly"),
        }
    }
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
    let sides = Sides {
        ping: Side {
            core: None,
            wait: ping_wait,
        },
        pong: Side {
            core: pong_core,
            wait: pong_wait,
        },
        event,
    };
    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .expect("static histogram bounds are valid");
    let ran = pingpong::in_thread("floor", sides, PATIENCE, (MAX_ROUND_TRIPS, budget), |r| {
        for hop in r.hops() {
            h.saturating_record(hop);
        }
        Ok::<(), FloorError>(())
    })?;
    Ok(Floor {
        raw_hop_p50_ns: h.value_at_quantile(0.5),
        raw_hop_p99_ns: h.value_at_quantile(0.99),
        round_trips: ran.rounds,
        measured_ms: ran.took.as_secs_f64() * 1e3,
        method: "raw one-hop ping-pong over iceoryx2 before the first tick: the orchestrator's thread and a thread on the plant's core, with their wait strategies",
    })
}
