//! How a receiver waits for its next sample: a plain value of the config and
//! of the stage arguments (`--wait`), shared by the orchestrator's config and
//! the transport that implements it (`quad_wire::transport::Inbox::recv`).

use std::fmt;
use std::str::FromStr;

/// How a receiver (`quad_wire::transport::Inbox::recv`) waits for the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitStrategy {
    /// Sleep on the event listener (a unix datagram socket): costs a wake-up.
    #[default]
    Block,
    /// Busy-poll `Subscriber::receive`. Needs a core of its own.
    Spin,
    /// Cooperative spin: poll `Subscriber::receive`, `sched_yield` between
    /// polls (the core goes to whoever else is runnable, e.g. the stage this
    /// one waits for when they share a core). Same termination and deadline
    /// checks as [`WaitStrategy::Spin`]; like it, needs no notification.
    Yield,
    /// Spin for `spin_ns`, then block.
    Hybrid { spin_ns: u64 },
}

impl WaitStrategy {
    /// Whether a publisher must notify for a receiver using this strategy.
    pub fn needs_notify(self) -> bool {
        !matches!(self, WaitStrategy::Spin | WaitStrategy::Yield)
    }
}

impl fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitStrategy::Block => write!(f, "block"),
            WaitStrategy::Spin => write!(f, "spin"),
            WaitStrategy::Yield => write!(f, "yield"),
            WaitStrategy::Hybrid { spin_ns } => write!(f, "hybrid:{}", spin_ns / 1000),
        }
    }
}

/// `"block" | "spin" | "yield" | "hybrid" | "hybrid:<us>"` (`hybrid` = 50 us of spinning).
impl FromStr for WaitStrategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "block" => Ok(WaitStrategy::Block),
            "spin" => Ok(WaitStrategy::Spin),
            "yield" => Ok(WaitStrategy::Yield),
            "hybrid" => Ok(WaitStrategy::Hybrid { spin_ns: 50_000 }),
            other => match other.strip_prefix("hybrid:") {
                Some(us) => us
                    .parse::<u64>()
                    .map(|us| WaitStrategy::Hybrid { spin_ns: us * 1000 })
                    .map_err(|e| format!("wait strategy {other:?}: bad microseconds ({e})")),
                None => Err(format!(
                    "wait strategy {other:?}: expected block, spin, yield, hybrid or hybrid:<us>"
                )),
            },
        }
    }
}

/// Which iceoryx2 event wakes a blocked receiver (`pipeline.event`, the
/// stages' `--event`). Every process of a run must use the same: a listener
/// of one never hears a notifier of the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum WakeEvent {
    /// iceoryx2's default (`ipc::Service`): a unix datagram socket per
    /// listener, a `sendto` per notification. The only one the iceoryx2
    /// Python bindings (and so the Python SDK) speak.
    #[default]
    Socket,
    /// A process-shared semaphore in shared memory (iceoryx2-cal's
    /// `SemaphoreShmCountingBitSet`, a futex on Linux): cheaper wake-ups,
    /// most of all across cores; only this project's Rust processes speak it.
    Futex,
}

impl WakeEvent {
    /// Both, in the order the bench shows them.
    pub const ALL: [WakeEvent; 2] = [WakeEvent::Socket, WakeEvent::Futex];
}

impl fmt::Display for WakeEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            WakeEvent::Socket => "socket",
            WakeEvent::Futex => "futex",
        })
    }
}

/// `"socket" | "futex"`.
impl FromStr for WakeEvent {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "socket" => Ok(WakeEvent::Socket),
            "futex" => Ok(WakeEvent::Futex),
            other => Err(format!("event {other:?}: expected socket or futex")),
        }
    }
}
