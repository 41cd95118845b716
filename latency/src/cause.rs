//! One cause per late tick, explained by length: a pure
//! function of the late ticks with their per-tick timings, the run's
//! medians, and the stalls the probes saw.
//!
//! For each late tick, in this order:
//!
//! 1. **`stage_overrun`**: a part of the chain (a stage's compute or
//!    overhead, or a hop) took more than its share of the period, and the
//!    tick would have been on time without that excess (within the slack).
//!    The shares split the period by the run's medians: each part gets its
//!    median, unless the medians do not fit, then the largest are capped at
//!    one common level so that the shares fill the period exactly (max-min
//!    fair, "water-filling"). The tick's start gets `start_allowance_ns`
//!    (the late-start threshold). A tick that left late because the
//!    previous tick was still in flight inherits that backlog with its
//!    composition (ns per cause): a controller that takes 5 ms at 1 kHz
//!    makes every later tick late, and they are its overruns.
//! 2. **`machine`**: a stall seen by a probe overlaps the tick's window and
//!    is at least as long as the lateness, within the slack.
//! 3. **`pipeline_core`**: the same, for the gaps of the orchestrator's own
//!    spin wait (the pipeline's core, seen while the chain was idle).
//! 4. **`unexplained`**.
//!
//! The lateness of a deadline miss is `recv - deadline - period`; of a late
//! start, `sent - deadline` (a tick is due to leave at its deadline).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::recorder::{Late, Lateness};
use crate::stall::Gap;
use crate::{Metric, TickLatencies};

/// The parts of a tick's chain (see [`crate::breakdown`]).
pub const CHAIN: [Metric; 10] = Metric::CHAIN;

/// The fraction of a tick's lateness an explanation may fall short by.
pub const SLACK_FRACTION: f64 = 0.05;

/// Why one tick was late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cause {
    /// This part of the chain took more than its share.
    StageOverrun(Metric),
    /// A probe on another core saw a stall as long as the lateness.
    Machine,
    /// The orchestrator's spin wait saw a gap as long as the lateness.
    PipelineCore,
    /// Nothing measured covers the lateness.
    Unexplained,
}

impl Cause {
    /// `stage_overrun compute.controller`, `machine`, `pipeline_core`, `unexplained`.
    pub fn name(&self) -> String {
        match self {
            Cause::StageOverrun(m) => format!("stage_overrun {}", m.name()),
            Cause::Machine => "machine".into(),
            Cause::PipelineCore => "pipeline_core".into(),
            Cause::Unexplained => "unexplained".into(),
        }
    }
}

/// Late ticks listed one by one in `latency.json` (the first ones).
pub const LISTED_LATE: usize = 200;

/// The first [`LISTED_LATE`] late ticks with their lateness and cause, for `latency.json`.
pub fn listed(late: &[Late], causes: &[Cause], period_ns: u64) -> serde_json::Value {
    late.iter()
        .zip(causes)
        .take(LISTED_LATE)
        .map(|(l, c)| {
            let window = l.to_ns.saturating_sub(l.from_ns);
            let lateness = match l.kind {
                Lateness::DeadlineMiss => window.saturating_sub(period_ns),
                Lateness::LateStart => window,
            };
            serde_json::json!({
                "tick": l.tick,
                "kind": l.kind,
                "lateness_us": lateness as f64 / 1000.0,
                "cause": c.name(),
            })
        })
        .collect()
}

/// What the attribution needs besides the late ticks.
#[derive(Debug, Clone)]
pub struct Rules {
    /// The tick period \[ns\].
    pub period_ns: u64,
    /// How late a tick may leave and still be on time: the late-start threshold \[ns\].
    pub start_allowance_ns: u64,
    /// The run's median of each chain part \[ns\] (0: not recorded).
    pub medians: TickLatencies,
    /// An explanation may fall short of the lateness by this much \[ns\]
    /// (plus [`SLACK_FRACTION`] of the lateness).
    pub slack_ns: u64,
}

impl Rules {
    fn slack(&self, lateness_ns: u64) -> u64 {
        self.slack_ns
            .max((lateness_ns as f64 * SLACK_FRACTION) as u64)
    }

    /// Each chain part's share of the period \[ns\], in [`CHAIN`] order.
    pub fn shares(&self) -> [u64; CHAIN.len()] {
        let medians = CHAIN.map(|m| self.medians.get(m).unwrap_or(0));
        water_fill(
            &medians,
            self.period_ns.saturating_sub(self.start_allowance_ns),
        )
    }
}

/// Max-min fair shares of `budget` for `wants`: everyone gets what it
/// wants if it all fits; otherwise the largest wants are capped at one
/// common level and the shares add up to `budget`.
pub fn water_fill<const N: usize>(wants: &[u64; N], budget: u64) -> [u64; N] {
    let mut order: Vec<usize> = (0..N).collect();
    order.sort_by_key(|&i| wants[i]);
    let mut shares = [0; N];
    let mut left = budget;
    for (j, &i) in order.iter().enumerate() {
        let fair = left / (N - j) as u64;
        shares[i] = wants[i].min(fair);
        left -= shares[i];
    }
    shares
}

/// The longest gap of the time-ordered `gaps` overlapping `[a_ns, b_ns]` [ns].
fn longest_overlap(gaps: &[Gap], a_ns: u64, b_ns: u64) -> u64 {
    let i = gaps.partition_point(|g| g.end_ns() < a_ns);
    gaps[i..]
        .iter()
        .take_while(|g| g.start_ns <= b_ns)
        .map(|g| g.len_ns)
        .max()
        .unwrap_or(0)
}

/// The cause of each of `late` (same order). `late` is in the order the
/// tick loop kept them (tick order, a tick's late start before its miss);
/// `machine` holds one time-ordered gap list per probed core,
/// `pipeline_core` the gaps of the orchestrator's wait.
pub fn attribute(
    late: &[Late],
    rules: &Rules,
    machine: &[&[Gap]],
    pipeline_core: &[Gap],
) -> Vec<Cause> {
    let shares = rules.shares();
    // The last deadline miss so far: (tick, recv_ns, what its lateness was made of).
    let mut last_miss: Option<(u64, u64, Mix)> = None;
    let mut causes = Vec::with_capacity(late.len());
    for l in late {
        let window = l.to_ns.saturating_sub(l.from_ns);
        let jitter = match l.kind {
            Lateness::DeadlineMiss => l.timings.get(Metric::StartJitter).unwrap_or(0),
            Lateness::LateStart => window,
        };
        let lateness = match l.kind {
            Lateness::DeadlineMiss => window.saturating_sub(rules.period_ns),
            Lateness::LateStart => window,
        };
        let slack = rules.slack(lateness);
        let mut mix = Mix::default();
        let mut inherited = false;
        // The backlog this tick inherited (the previous tick was still in
        // flight at this tick's deadline), made of what the previous one's was.
        if let Some((_, recv, prev)) = last_miss
            .as_ref()
            .filter(|(k, recv, _)| *k + 1 == l.tick && *recv > l.from_ns)
        {
            let allowance = match l.kind {
                Lateness::DeadlineMiss => rules.start_allowance_ns,
                Lateness::LateStart => 0,
            };
            let carried = jitter.saturating_sub(allowance).min(recv - l.from_ns);
            mix.add_scaled(prev, carried);
            inherited = carried > 0;
        }
        if l.kind == Lateness::DeadlineMiss {
            for (m, share) in CHAIN.iter().zip(shares) {
                let c = l.timings.get(*m).unwrap_or(0);
                mix.add(Cause::StageOverrun(*m), c.saturating_sub(share));
            }
        }
        let seen = |gaps: &[Gap]| longest_overlap(gaps, l.from_ns, l.to_ns) + slack >= lateness;
        // Explained when one part makes up the lateness or, for a tick that
        // inherited a backlog, when the backlog and its own parts together
        // do; the cause named is the largest part.
        let covered =
            |one: u64| one + slack >= lateness || (inherited && mix.total() + slack >= lateness);
        let cause = match mix.largest() {
            Some((c, one)) if covered(one) => c,
            _ if machine.iter().any(|g| seen(g)) => Cause::Machine,
            _ if seen(pipeline_core) => Cause::PipelineCore,
            _ => Cause::Unexplained,
        };
        if l.kind == Lateness::DeadlineMiss {
            // What no part explains is this tick's cause's, for the ticks after it.
            mix.add(cause, lateness.saturating_sub(mix.total()));
            last_miss = Some((l.tick, l.to_ns, mix));
        }
        causes.push(cause);
    }
    causes
}

/// What a tick's lateness is made of: nanoseconds per cause. A backlog
/// carried over many ticks keeps its composition, so that one odd tick
/// does not give its cause to every tick of the backlog after it.
#[derive(Debug, Clone, Default)]
struct Mix(Vec<(Cause, u64)>);

impl Mix {
    fn add(&mut self, c: Cause, ns: u64) {
        if ns == 0 {
            return;
        }
        match self.0.iter_mut().find(|(x, _)| *x == c) {
            Some(e) => e.1 += ns,
            None => self.0.push((c, ns)),
        }
    }

    /// Add `ns` split like `other`.
    fn add_scaled(&mut self, other: &Mix, ns: u64) {
        let total = other.total();
        if total == 0 {
            return;
        }
        for (c, v) in &other.0 {
            self.add(*c, (*v as u128 * ns as u128 / total as u128) as u64);
        }
    }

    fn total(&self) -> u64 {
        self.0.iter().map(|(_, v)| v).sum()
    }

    fn largest(&self) -> Option<(Cause, u64)> {
        self.0.iter().copied().max_by_key(|(_, v)| *v)
    }
}

/// Late ticks of one kind, by cause.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct CauseCounts {
    /// By chain part (`compute.controller`, `hop.plant_to_estimator`, ...).
    pub stage_overrun: BTreeMap<&'static str, u64>,
    /// Explained by a stall the probes saw on another core.
    pub machine: u64,
    /// Explained by a gap of the orchestrator's own core.
    pub pipeline_core: u64,
    /// Explained by nothing measured.
    pub unexplained: u64,
}

impl CauseCounts {
    fn add(&mut self, c: Cause) {
        match c {
            Cause::StageOverrun(m) => *self.stage_overrun.entry(m.name()).or_default() += 1,
            Cause::Machine => self.machine += 1,
            Cause::PipelineCore => self.pipeline_core += 1,
            Cause::Unexplained => self.unexplained += 1,
        }
    }

    /// Every late tick counted, whatever its cause.
    pub fn total(&self) -> u64 {
        self.stage_overrun.values().sum::<u64>()
            + self.machine
            + self.pipeline_core
            + self.unexplained
    }

    /// The cause with the most ticks, as `(name, count)`, e.g.
    /// `("stage_overrun compute.controller", 2000)`; `None` when empty.
    pub fn main(&self) -> Option<(String, u64)> {
        let overruns = self
            .stage_overrun
            .iter()
            .map(|(m, n)| (format!("stage_overrun {m}"), *n));
        let rest = [
            ("machine", self.machine),
            ("pipeline_core", self.pipeline_core),
            ("unexplained", self.unexplained),
        ]
        .map(|(c, n)| (c.to_string(), n));
        overruns
            .chain(rest)
            .filter(|(_, n)| *n > 0)
            .max_by_key(|(_, n)| *n)
    }
}

/// The late ticks of a run by cause: all of them, and per kind.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct LateCauses {
    /// Every late tick.
    #[serde(flatten)]
    pub all: CauseCounts,
    /// The ticks that missed their deadline.
    pub deadline_misses: CauseCounts,
    /// The ticks that started late but met their deadline.
    pub late_starts: CauseCounts,
}

impl LateCauses {
    /// Count `causes` (from [`attribute`]) of `late`.
    pub fn count(late: &[Late], causes: &[Cause]) -> Self {
        let mut c = LateCauses::default();
        for (l, cause) in late.iter().zip(causes) {
            c.all.add(*cause);
            match l.kind {
                Lateness::DeadlineMiss => c.deadline_misses.add(*cause),
                Lateness::LateStart => c.late_starts.add(*cause),
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const US: u64 = 1_000;

    /// A healthy 1 kHz run: every part 5 us, the controller 10 us (60 us in all).
    fn rules() -> Rules {
        let mut medians = TickLatencies::default();
        for m in CHAIN {
            medians.set(m, 5 * US);
        }
        medians.set(Metric::ComputeController, 10 * US);
        Rules {
            period_ns: MS,
            start_allowance_ns: 20 * US,
            medians,
            slack_ns: 10 * US,
        }
    }

    /// A tick due at `deadline`, left `jitter` later, with the medians of
    /// [`rules`] except `slow` parts; returns its late entries (a late
    /// start if `jitter > 20 us`, a miss if through after one period).
    fn tick(k: u64, deadline: u64, jitter: u64, slow: &[(Metric, u64)]) -> Vec<Late> {
        let mut t = rules().medians;
        for (m, v) in slow {
            t.set(*m, *v);
        }
        t.set(Metric::StartJitter, jitter.max(1));
        let chain: u64 = CHAIN.iter().map(|m| t.get(*m).unwrap_or(0)).sum();
        let sent = deadline + jitter;
        let recv = sent + chain;
        let mut v = Vec::new();
        if jitter > 20 * US {
            v.push(Late {
                tick: k,
                kind: Lateness::LateStart,
                from_ns: deadline,
                to_ns: sent,
                timings: TickLatencies::default(),
            });
        }
        if recv > deadline + MS {
            v.push(Late {
                tick: k,
                kind: Lateness::DeadlineMiss,
                from_ns: deadline,
                to_ns: recv,
                timings: t,
            });
        }
        v
    }

    #[test]
    fn shares_are_the_medians_when_they_fit_and_capped_fairly_when_not() {
        assert_eq!(water_fill(&[10, 20, 30], 100), [10, 20, 30]);
        // 5 ms of controller in a 1 ms budget: the small ones keep theirs.
        assert_eq!(water_fill(&[10, 5000, 20], 1000), [10, 970, 20]);
        assert_eq!(water_fill(&[600, 700, 10], 1000), [495, 495, 10]);
        assert_eq!(water_fill(&[1, 2, 3], 0), [0, 0, 0]);
        let s: u64 = water_fill(&[400, 900, 300, 50], 1000).iter().sum();
        assert_eq!(s, 1000);
    }

    #[test]
    fn a_5_ms_controller_at_1_khz_is_the_cause_of_every_late_tick() {
        let mut r = rules();
        r.medians.set(Metric::ComputeController, 5 * MS);
        // Each tick leaves when the previous is through (plus 2 us of the orchestrator).
        let mut late = Vec::new();
        let mut sent = 0u64;
        for k in 0..200u64 {
            let deadline = k * MS;
            let jitter = sent.saturating_sub(deadline);
            let mut l = tick(k, deadline, jitter, &[(Metric::ComputeController, 5 * MS)]);
            sent = l.last().map_or(deadline, |x| x.to_ns) + 2 * US;
            late.append(&mut l);
        }
        // And a probe that sees stalls everywhere (as long as 50 us): they explain nothing.
        let gaps: Vec<Gap> = (0..2000)
            .map(|i| Gap {
                start_ns: i * 500 * US,
                len_ns: 50 * US,
            })
            .collect();
        let causes = attribute(&late, &r, &[&gaps], &[]);
        let c = LateCauses::count(&late, &causes);
        assert_eq!(c.deadline_misses.total(), 200);
        assert_eq!(c.late_starts.total(), 199);
        assert_eq!(
            c.all.stage_overrun.get("compute.controller"),
            Some(&399),
            "{c:?}"
        );
        assert_eq!(
            c.all.main(),
            Some(("stage_overrun compute.controller".to_string(), 399))
        );
    }

    #[test]
    fn a_hop_spike_is_its_overrun_and_a_spread_out_lateness_is_unexplained() {
        let r = rules();
        // One hop takes 1 ms instead of 5 us: the tick is 65 us late, the hop explains it.
        let spike = tick(3, 3 * MS, 0, &[(Metric::HopPlantToEstimator, MS)]);
        // Every part 150 us instead of 5-10: 1.5 ms in all, no one part explains 500 us.
        let all: Vec<(Metric, u64)> = CHAIN.iter().map(|m| (*m, 150 * US)).collect();
        let spread = tick(9, 9 * MS, 0, &all);
        let late: Vec<Late> = spike.into_iter().chain(spread).collect();
        assert_eq!(late.len(), 2);
        let causes = attribute(&late, &r, &[], &[]);
        assert_eq!(
            causes,
            [
                Cause::StageOverrun(Metric::HopPlantToEstimator),
                Cause::Unexplained
            ]
        );
    }

    #[test]
    fn a_stall_explains_a_late_tick_only_when_it_is_as_long_as_the_lateness() {
        let r = rules();
        // Late starts of 300 us (the orchestrator woke late, the previous tick was on time).
        let late: Vec<Late> = (0..4u64)
            .flat_map(|k| tick(k, k * 10 * MS, 300 * US, &[]))
            .collect();
        assert!(late.iter().all(|l| l.kind == Lateness::LateStart));
        let at = |k: u64, off: u64, len: u64| Gap {
            start_ns: k * 10 * MS + off,
            len_ns: len,
        };
        // Tick 0: a 295 us stall (within the slack); tick 1: ten 50 us stalls;
        // tick 2: a long stall on the pipeline's core; tick 3: a long stall after the window.
        let probe = [at(0, 2 * US, 295 * US)];
        let probe2: Vec<Gap> = (0..10).map(|i| at(1, i * 25 * US, 20 * US)).collect();
        let wait = [at(2, 0, 400 * US), at(3, 301 * US, MS)];
        let causes = attribute(&late, &r, &[&probe, &probe2], &wait);
        assert_eq!(
            causes,
            [
                Cause::Machine,
                Cause::Unexplained,
                Cause::PipelineCore,
                Cause::Unexplained
            ]
        );
    }

    #[test]
    fn a_miss_after_a_machine_stall_inherits_it_and_the_stage_comes_first() {
        let r = rules();
        // Tick 0 is late by 400 us during a 450 us stall of the probed core,
        // with no part over its share (the stall fell between two stamps, e.g. in a wake-up).
        let mut timings = rules().medians;
        timings.set(Metric::StartJitter, 1);
        let miss0 = Late {
            tick: 0,
            kind: Lateness::DeadlineMiss,
            from_ns: 0,
            to_ns: MS + 400 * US,
            timings,
        };
        // Tick 1 leaves 402 us late (the backlog), then runs normally: on time? No:
        // 402 + 60 us < 1 ms, so only a late start, which inherits the machine.
        let start1 = tick(1, MS, 402 * US, &[]);
        assert_eq!(start1.len(), 1);
        // Tick 2: its controller takes 2 ms while the probe also saw a 1.5 ms stall.
        let slow2 = tick(2, 2 * MS, 0, &[(Metric::ComputeController, 2 * MS)]);
        let gaps = [
            Gap {
                start_ns: 100 * US,
                len_ns: 450 * US,
            },
            Gap {
                start_ns: 2 * MS + 100 * US,
                len_ns: 1_500 * US,
            },
        ];
        let late: Vec<Late> = [miss0].into_iter().chain(start1).chain(slow2).collect();
        let causes = attribute(&late, &r, &[&gaps], &[]);
        assert_eq!(
            causes,
            [
                Cause::Machine,
                Cause::Machine,
                Cause::StageOverrun(Metric::ComputeController)
            ]
        );
    }

    #[test]
    fn an_odd_first_tick_does_not_make_the_backlog_after_it_unexplained() {
        let mut r = rules();
        r.medians.set(Metric::ComputeController, 5 * MS);
        // Tick 0 leaves 4 ms late for no reason seen, and every tick's controller takes 5 ms.
        let mut late = Vec::new();
        let mut sent = 4 * MS;
        for k in 0..50u64 {
            let deadline = k * MS;
            let jitter = sent - deadline;
            let mut l = tick(k, deadline, jitter, &[(Metric::ComputeController, 5 * MS)]);
            sent = l.last().map_or(deadline, |x| x.to_ns) + 2 * US;
            late.append(&mut l);
        }
        let causes = attribute(&late, &r, &[], &[]);
        // The first ticks' lateness is mostly the odd start; as the
        // controller's overruns pile up they explain the backlog, and once
        // the odd 4 ms are within the slack every later tick is its.
        assert_eq!(causes[0], Cause::Unexplained);
        let overrun = Cause::StageOverrun(Metric::ComputeController);
        let first = causes.iter().position(|c| *c == overrun).expect("some");
        assert!(causes[first..].iter().all(|c| *c == overrun), "{causes:?}");
        assert!(first < 40, "from late tick {first} on: {causes:?}");
    }

    #[test]
    fn the_longest_overlap_agrees_with_a_linear_scan() {
        // Gaps of growing length every 10 units; windows of every length at every offset.
        let gaps: Vec<Gap> = (0..100)
            .map(|i| Gap {
                start_ns: i * 10,
                len_ns: 1 + i % 7,
            })
            .collect();
        for a in 0..1000u64 {
            for w in [0, 1, 5, 7, 20, 35] {
                let b = a + w;
                let expect = gaps
                    .iter()
                    .filter(|g| g.overlaps(a, b))
                    .map(|g| g.len_ns)
                    .max()
                    .unwrap_or(0);
                assert_eq!(longest_overlap(&gaps, a, b), expect, "window [{a}, {b}]");
            }
        }
    }
}
