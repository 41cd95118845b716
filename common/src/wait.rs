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
    Hybrid {
        /// How long to spin before blocking \[ns\].
        spin_ns: u64,
    },
    /// For a real-time run: block until `lead_ns` before the next sample is
    /// due, then poll with `sched_yield` (as [`WaitStrategy::Yield`]) until
    /// it comes, for at most `2 lead_ns` past its due time, then block. The
    /// next sample is due `period_ns` after the previous one's publish stamp
    /// (`Header::publish_ns`, CLOCK_MONOTONIC), so the window follows the
    /// upstream's phase, not this receiver's own lateness. The receiver is
    /// awake and polling when its sample arrives (a hop costs a yield poll,
    /// not a wake-up from idle) and sleeps for the rest of the period. With
    /// no previous sample it blocks. `lead_ns = 0` or `period_ns = 0`: not
    /// yet settled (the orchestrator sets both before a run: the lead from
    /// its measured timer wake-up latency, the period from the rate).
    Ahead {
        /// How long before the next sample is due the polling starts \[ns\].
        lead_ns: u64,
        /// The upstream's period \[ns\].
        period_ns: u64,
    },
}

impl WaitStrategy {
    /// Whether a publisher must notify for a receiver using this strategy.
    pub fn needs_notify(self) -> bool {
        !matches!(self, WaitStrategy::Spin | WaitStrategy::Yield)
    }

    /// Whether this is [`WaitStrategy::Ahead`] (settled or not).
    pub fn is_ahead(self) -> bool {
        matches!(self, WaitStrategy::Ahead { .. })
    }
}

impl fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitStrategy::Block => write!(f, "block"),
            WaitStrategy::Spin => write!(f, "spin"),
            WaitStrategy::Yield => write!(f, "yield"),
            WaitStrategy::Hybrid { spin_ns } => write!(f, "hybrid:{}", spin_ns / 1000),
            WaitStrategy::Ahead {
                lead_ns: 0,
                period_ns: 0,
            } => write!(f, "ahead"),
            WaitStrategy::Ahead {
                lead_ns,
                period_ns: 0,
            } => write!(f, "ahead:{}", lead_ns / 1000),
            WaitStrategy::Ahead { lead_ns, period_ns } => {
                write!(f, "ahead:{}@{period_ns}ns", lead_ns / 1000)
            }
        }
    }
}

/// `"block" | "spin" | "yield" | "hybrid" | "hybrid:<us>" | "ahead" | "ahead:<us>"`
/// (`hybrid` = 50 us of spinning; `ahead` = a lead the orchestrator measures;
/// the stages get `ahead:<lead us>@<period>ns`).
impl FromStr for WaitStrategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "block" => Ok(WaitStrategy::Block),
            "spin" => Ok(WaitStrategy::Spin),
            "yield" => Ok(WaitStrategy::Yield),
            "hybrid" => Ok(WaitStrategy::Hybrid { spin_ns: 50_000 }),
            "ahead" => Ok(WaitStrategy::Ahead {
                lead_ns: 0,
                period_ns: 0,
            }),
            other => {
                if let Some(us) = other.strip_prefix("hybrid:") {
                    return us
                        .parse::<u64>()
                        .map(|us| WaitStrategy::Hybrid { spin_ns: us * 1000 })
                        .map_err(|e| format!("wait strategy {other:?}: bad microseconds ({e})"));
                }
                match other.strip_prefix("ahead:") {
                    Some(rest) => {
                        parse_ahead(rest).map_err(|e| format!("wait strategy {other:?}: {e}"))
                    }
                    None => Err(format!(
                        "wait strategy {other:?}: expected block, spin, yield, hybrid, \
                         hybrid:<us>, ahead or ahead:<us>"
                    )),
                }
            }
        }
    }
}

/// `<lead us>` or `<lead us>@<period>ns` (what follows `ahead:`); a lead of
/// at least 1 us.
fn parse_ahead(rest: &str) -> Result<WaitStrategy, String> {
    let (lead, period) = match rest.split_once('@') {
        Some((l, p)) => (l, Some(p)),
        None => (rest, None),
    };
    let lead_us: u64 = lead
        .parse()
        .map_err(|e| format!("bad lead microseconds ({e})"))?;
    if lead_us == 0 {
        return Err("the lead must be at least 1 us".into());
    }
    let period_ns = match period {
        None => 0,
        Some(p) => p
            .strip_suffix("ns")
            .ok_or("the period needs its unit: <n>ns")?
            .parse::<u64>()
            .map_err(|e| format!("bad period nanoseconds ({e})"))?,
    };
    Ok(WaitStrategy::Ahead {
        lead_ns: lead_us * 1000,
        period_ns,
    })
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

#[cfg(test)]
mod tests {
    use super::WaitStrategy;

    #[test]
    fn ahead_round_trips_through_its_text() {
        for w in [
            WaitStrategy::Ahead {
                lead_ns: 0,
                period_ns: 0,
            },
            WaitStrategy::Ahead {
                lead_ns: 40_000,
                period_ns: 0,
            },
            WaitStrategy::Ahead {
                lead_ns: 40_000,
                period_ns: 3_333_333,
            },
        ] {
            assert_eq!(w.to_string().parse::<WaitStrategy>(), Ok(w), "{w}");
            assert!(w.needs_notify() && w.is_ahead());
        }
        assert_eq!(
            "ahead:25@1000000ns".parse::<WaitStrategy>(),
            Ok(WaitStrategy::Ahead {
                lead_ns: 25_000,
                period_ns: 1_000_000
            })
        );
    }

    #[test]
    fn a_bad_ahead_names_what_is_wrong() {
        for (text, why) in [
            ("ahead:0", "at least 1 us"),
            ("ahead:x", "bad lead"),
            ("ahead:5@100", "unit"),
            ("ahead:5@xns", "bad period"),
            ("ahed", "expected block"),
        ] {
            let e = text.parse::<WaitStrategy>().unwrap_err();
            assert!(e.contains(why) && e.contains(text), "{text}: {e}");
        }
    }
}
