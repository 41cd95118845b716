//! Measuring the machine a pipeline runs on, over the pipeline's own
//! transport: what a run's latencies are judged against, and what its shape
//! is chosen from.
//!
//! * [`pingpong`]: the one raw ping-pong (a tick sent round one or more
//!   relays and back, nothing computing), on which every raw figure below is
//!   measured;
//! * [`floor`]: the run's floor, a raw one-hop ping-pong before the first
//!   tick (relative latency budgets);
//! * [`shape`]: settling `placement = "auto"`, the wake-up event and an
//!   `ahead` lead before the first tick (calibration rounds on the
//!   ping-pong, or the figures `orchestrator bench --save` cached);
//! * [`probe`]: the machine-stall probe threads (their analysis is
//!   `quad_latency::stall`);
//! * [`bench`](mod@bench): `orchestrator bench`, the lockstep tick time of each
//!   placement and wait strategy beside its raw hop.
//!
//! The crate starts no stage process. `quad-pipeline` settles its shape,
//! measures its floor and runs the probe with it, handing in its clock
//! ([`RunClock`]); the bench flies the pipeline through [`bench::Fly`],
//! which the caller implements.

#![warn(missing_docs)]

pub mod bench;
pub mod floor;
pub mod pingpong;
pub mod probe;
pub mod shape;

/// How a run waits for its deadlines, handed in by the pipeline that flies
/// it: a real-time calibration paces its rounds with it and settles an
/// `ahead` lead from its timer's overshoot, so that both are measured with
/// the clock the run flies with.
#[derive(Debug, Clone, Copy)]
pub struct RunClock {
    /// Sleep until CLOCK_MONOTONIC reaches `deadline_ns`, busy-waiting its
    /// last `spin_ns`.
    pub sleep_until: fn(deadline_ns: u64, spin_ns: u64),
    /// `n` absolute timer sleeps of `sleep_ns`, one after the other: how
    /// late each ended \[ns], sorted.
    pub timer_overshoots: fn(n: usize, sleep_ns: u64) -> Vec<u64>,
}
