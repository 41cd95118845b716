//! Settling the run's shape before the first tick: the wake-up
//! event (`pipeline.event`, see `FlightConfig::wake_event`) and, with
//! `pipeline.placement = "auto"` (the default), the placement (and in real
//! time with `--cpu-budget busy` the wait strategy) that is fastest on the
//! machine the run is on.
//!
//! * [`candidates`]: the shapes worth measuring for the mode and the cores;
//! * [`ring`]: measuring each candidate's raw chain (a token round the four
//!   roles on the candidate's cores, with its wait strategies and event,
//!   no stage computing: the ping-pong of [`crate::pingpong`] with three
//!   relays), [`AUTO_BUDGET`] in all; in real time at the run's own rate
//!   ([`crate::pingpong::Pace`], with the run's [`RunClock`]), with its
//!   `ahead` waits settled first ([`AheadLead`]: the lead from the
//!   machine's timer overshoot);
//! * [`cache`]: or, in lockstep, the figures `orchestrator bench --save`
//!   wrote for this machine (CPU model, core count, kernel);
//! * [`choose`]: the pure choice from the figures: lockstep the highest
//!   rate, real time the lowest tail among what the CPU budget allows.
//!
//! Results never depend on the choice: every shape flies the same ticks
//! (launch == sim, byte for byte); only the time they take differs.

pub mod cache;
pub mod ring;

use std::time::{Duration, Instant};

use serde::Serialize;

use quad_flight::config::{CpuBudget, FlightConfig, Placement, PlacementChoice, Wait, WakeEvent};
use quad_wire::transport::WaitStrategy;

use crate::pingpong::Pace;
use crate::RunClock;

/// The whole calibration's time budget: measuring every candidate, their
/// set-up included, before the first tick (the issue allows 300 ms; a
/// quiet machine takes about 15 ms more than this, a loaded one more).
pub const AUTO_BUDGET: Duration = Duration::from_millis(200);

/// One shape `auto` may choose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Candidate {
    /// Where the four processes run.
    #[serde(serialize_with = "as_text")]
    pub placement: Placement,
    /// How each of them waits.
    #[serde(serialize_with = "as_text")]
    pub wait: Wait,
}

fn as_text<T: std::fmt::Display, S: serde::Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(v)
}

/// What was measured of one candidate: its chain's round trips (all four
/// hops, no compute) or, from the cache, the bench's lockstep ticks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Figures {
    /// Rounds per second: 1 / the median round (from the cache: the bench's ticks/s).
    pub per_s: f64,
    /// Median round \[ns].
    pub p50_ns: u64,
    /// 90th percentile of a round \[ns].
    pub p90_ns: u64,
    /// 99th percentile of a round \[ns].
    pub p99_ns: u64,
    /// Rounds measured.
    pub rounds: u64,
}

/// Rounds from which the p99 tells the tail; below, the p90 does.
pub const P99_ROUNDS: u64 = 500;

impl Figures {
    /// The tail real time is judged by \[ns]: the p99 of [`P99_ROUNDS`] rounds
    /// or more, else the p90. The p99 of the 40 or so rounds a real-time
    /// candidate has at 1 kHz is its largest round or two: one machine stall
    /// in a candidate's 70 ms decided the choice (one-core chosen at a round
    /// p99 of 33 us against alternate's 76, flying 45-90 us against 19-30).
    pub fn tail_ns(&self) -> u64 {
        if self.rounds >= P99_ROUNDS {
            self.p99_ns
        } else {
            self.p90_ns
        }
    }
}

/// A candidate and what was found of it (`Err`: why it could not be measured).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measured {
    /// The shape measured.
    pub candidate: Candidate,
    /// Its figures, or why it could not be measured.
    pub figures: Result<Figures, String>,
}

/// What `choose` optimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Goal {
    /// Lockstep: the highest tick rate.
    Rate,
    /// Real time: the lowest tail among the shapes the CPU budget allows.
    Tail(CpuBudget),
}

impl std::fmt::Display for Goal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Goal::Rate => f.write_str("lockstep: the highest tick rate"),
            Goal::Tail(b) => write!(f, "real time: the lowest tail (p99, or p90 of under {P99_ROUNDS} rounds) with cpu budget {b}"),
        }
    }
}

impl Goal {
    /// The goal of a run of `cfg`.
    pub fn of(cfg: &FlightConfig) -> Self {
        match cfg.pipeline.rate_hz {
            None => Goal::Rate,
            Some(_) => Goal::Tail(cfg.pipeline.cpu_budget),
        }
    }
}

/// Whether every process of `wait` sleeps between its samples (an idle CPU budget allows only these).
fn idles(wait: &Wait) -> bool {
    wait.0.iter().all(|w| w.needs_notify())
}

/// The orchestrator spinning alone on its core, the stages blocking on the
/// other: in lockstep on some machines the fastest of all.
const SPIN_BLOCK: Wait = Wait([
    WaitStrategy::Spin,
    WaitStrategy::Block,
    WaitStrategy::Block,
    WaitStrategy::Block,
]);

/// The candidates for `goal` on a machine of `cores` online cores, the run
/// waiting with `wait`: one-core always; orch-alone and alternate with two
/// cores or more; in real time with a busy budget each also yielding; in
/// lockstep with the default wait (`yield`) each also blocking, and with two
/// cores or more also orch-alone with `SPIN_BLOCK`.
pub fn candidates(goal: Goal, cores: usize, wait: Wait) -> Vec<Candidate> {
    let preset = |n: &str| {
        Placement::PRESETS
            .iter()
            .find(|(name, _)| *name == n)
            .map(|(_, c)| Placement { cores: *c })
    };
    let mut placements: Vec<Placement> = preset("one-core").into_iter().collect();
    if cores >= 2 {
        placements.extend(preset("alternate"));
        placements.extend(preset("orch-alone"));
    }
    let mut waits = vec![wait];
    if goal == Goal::Tail(CpuBudget::Busy) && wait != Wait::all(WaitStrategy::Yield) {
        waits.push(Wait::all(WaitStrategy::Yield));
    }
    // Lockstep with the default wait: blocking too. With the futex event a
    // blocked chain on one core is a directed hand-off (each process wakes
    // the next), and on some machines it is the fastest row.
    if goal == Goal::Rate && wait == Wait::all(WaitStrategy::Yield) {
        waits.push(Wait::all(WaitStrategy::Block));
    }
    let mut all: Vec<Candidate> = placements
        .iter()
        .flat_map(|&placement| waits.iter().map(move |&wait| Candidate { placement, wait }))
        .collect();
    if goal == Goal::Rate && cores >= 2 && wait == Wait::all(WaitStrategy::Yield) {
        all.extend(preset("orch-alone").map(|placement| Candidate {
            placement,
            wait: SPIN_BLOCK,
        }));
    }
    all
}

/// The index of the best measured candidate for `goal`, `None` when none
/// was measured. Rate: the most rounds per second (ties: the lower p99).
/// Tail: the lowest [`Figures::tail_ns`] (ties: the lower p50) among the candidates whose
/// wait the budget allows (`idle`: every process sleeps between samples);
/// when none is allowed, among all.
pub fn choose(goal: Goal, measured: &[Measured]) -> Option<usize> {
    let ok = measured
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.figures.as_ref().ok().map(|f| (i, m.candidate, *f)));
    match goal {
        Goal::Rate => ok
            .max_by(|a, b| {
                a.2.per_s
                    .total_cmp(&b.2.per_s)
                    .then(b.2.p99_ns.cmp(&a.2.p99_ns))
            })
            .map(|(i, ..)| i),
        Goal::Tail(budget) => {
            let all: Vec<_> = ok.collect();
            let allowed: Vec<_> = all
                .iter()
                .filter(|(_, c, _)| budget == CpuBudget::Busy || idles(&c.wait))
                .copied()
                .collect();
            let pool = if allowed.is_empty() { all } else { allowed };
            pool.iter()
                .min_by_key(|(_, _, f)| (f.tail_ns(), f.p50_ns))
                .map(|(i, ..)| *i)
        }
    }
}

/// How the run's shape was settled, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct Settled {
    /// Where the four processes run.
    #[serde(serialize_with = "as_text")]
    pub placement: Placement,
    /// How each of them waits.
    #[serde(serialize_with = "as_text")]
    pub wait: Wait,
    /// The wake-up event of every port.
    #[serde(serialize_with = "as_text")]
    pub event: WakeEvent,
    /// Why this event (`pipeline.event`, or what `auto` saw).
    pub event_reason: &'static str,
    /// With `placement = "auto"`: what was measured and chosen.
    pub auto: Option<AutoChoice>,
    /// With an `ahead` wait: its lead and what it was settled from.
    pub ahead: Option<AheadLead>,
}

/// How an `ahead` wait's lead was settled (docs/iceoryx2.md, "The `ahead` wait").
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AheadLead {
    /// The lead every `ahead` process wakes with before its sample is due \[us].
    pub lead_us: u64,
    /// The period the samples are due at \[us].
    pub period_us: f64,
    /// `pipeline.wait` (`ahead:<us>`), or measured: the timer sleeps' overshoot.
    pub source: &'static str,
    /// Median of the measured overshoots \[us] (0 when given).
    pub wake_p50_us: f64,
    /// 90th percentile of the measured overshoots \[us] (0 when given).
    pub wake_p90_us: f64,
}

/// Timer sleeps measured for an `ahead` lead, and their length \[ns].
const LEAD_SAMPLES: usize = 40;
const LEAD_SLEEP_NS: u64 = 200_000;
/// The lead: this many times the 90th-percentile timer overshoot, plus
/// [`LEAD_MARGIN_NS`], within [`LEAD_MIN_NS`] and a quarter of the period.
const LEAD_P90_TIMES: u64 = 2;
const LEAD_MARGIN_NS: u64 = 10_000;
const LEAD_MIN_NS: u64 = 20_000;

/// Settles every `ahead` wait of `cfg` (period from the rate; a lead not
/// given is measured from this machine's timer wake-ups with the run's
/// `clock`: 40 sleeps of 200 us, about 9 ms); the controller's becomes
/// `block` when the controller is an outside program (it may not know `ahead`).
fn settle_ahead(cfg: &mut FlightConfig, clock: RunClock) -> Option<AheadLead> {
    let rate = cfg.pipeline.rate_hz?;
    let period_ns = (1e9 / rate).round() as u64;
    let given = cfg.pipeline.wait.0.iter().find_map(|w| match *w {
        WaitStrategy::Ahead { lead_ns, .. } => Some(lead_ns),
        _ => None,
    })?;
    let lead = if given > 0 {
        AheadLead {
            lead_us: given / 1000,
            period_us: period_ns as f64 / 1e3,
            source: "pipeline.wait",
            wake_p50_us: 0.0,
            wake_p90_us: 0.0,
        }
    } else {
        let o = (clock.timer_overshoots)(LEAD_SAMPLES, LEAD_SLEEP_NS);
        let (p50, p90) = (o[o.len() / 2], o[o.len() * 9 / 10]);
        let ns = (LEAD_P90_TIMES * p90 + LEAD_MARGIN_NS)
            .clamp(LEAD_MIN_NS, (period_ns / 4).max(LEAD_MIN_NS));
        AheadLead {
            lead_us: ns.div_ceil(1000),
            period_us: period_ns as f64 / 1e3,
            source: "measured: twice the 90th percentile of 40 timer sleeps' overshoot, plus 10 us",
            wake_p50_us: p50 as f64 / 1e3,
            wake_p90_us: p90 as f64 / 1e3,
        }
    };
    let outside = cfg.has_outside_stage();
    for (i, w) in cfg.pipeline.wait.0.iter_mut().enumerate() {
        if w.is_ahead() {
            *w = if i == 3 && outside {
                WaitStrategy::Block
            } else {
                WaitStrategy::Ahead {
                    lead_ns: lead.lead_us * 1000,
                    period_ns,
                }
            };
        }
    }
    Some(lead)
}

/// What `auto` measured (or read) and chose.
#[derive(Debug, Clone, Serialize)]
pub struct AutoChoice {
    /// What the choice optimised.
    #[serde(serialize_with = "as_text")]
    pub goal: Goal,
    /// `measured before the first tick` or the cache file's path.
    pub source: String,
    /// How long settling took \[ms] (measuring, or reading the cache).
    pub took_ms: f64,
    /// Every candidate and its figures.
    pub candidates: Vec<Measured>,
    /// Index into `candidates`; `None`: nothing could be measured, the fallback (one-core) was taken.
    pub chosen: Option<usize>,
}

/// The run's config with its shape settled (placement fixed, wait as
/// chosen), and how. A fixed placement is kept as it is. A real-time run
/// is measured with its `clock`.
pub fn settle(cfg: &FlightConfig, clock: RunClock) -> (FlightConfig, Settled) {
    let (event, event_reason) = cfg.wake_event();
    let mut out = cfg.clone();
    // `ahead` first: the candidates are measured with the waits the run flies.
    let ahead = settle_ahead(&mut out, clock);
    let auto = match cfg.pipeline.placement {
        PlacementChoice::Fixed(_) => None,
        PlacementChoice::Auto => {
            let a = auto_choice(&out, event, clock);
            let pick = a
                .chosen
                .map(|i| a.candidates[i].candidate)
                .unwrap_or(Candidate {
                    placement: Placement::default(),
                    wait: out.pipeline.wait,
                });
            out.pipeline.placement = PlacementChoice::Fixed(pick.placement);
            out.pipeline.wait = pick.wait;
            Some(a)
        }
    };
    let settled = Settled {
        placement: out.pipeline.placement.fixed().unwrap_or_default(),
        wait: out.pipeline.wait,
        event,
        event_reason,
        auto,
        ahead,
    };
    (out, settled)
}

/// Online cores of this machine.
pub fn online_cores() -> usize {
    // SAFETY: sysconf has no preconditions.
    unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize
}

/// A real-time run's pacing (its candidates are measured at its deadlines,
/// waiting with its `clock`).
fn pace_of(cfg: &FlightConfig, clock: RunClock) -> Option<Pace> {
    let period_ns = (1e9 / cfg.pipeline.rate_hz?).round() as u64;
    Some(Pace {
        period_ns,
        spin_ns: cfg.pipeline.rt_clock.spin_ns(period_ns),
        clock,
    })
}

/// The cache's figures for this machine if they cover the candidates,
/// else a measurement of each; then the choice.
fn auto_choice(cfg: &FlightConfig, event: WakeEvent, clock: RunClock) -> AutoChoice {
    let started = Instant::now();
    let goal = Goal::of(cfg);
    let cands = candidates(goal, online_cores(), cfg.pipeline.wait);
    // The cache holds `bench`'s back-to-back figures: lockstep's. A real-time
    // run's candidates are measured at its own pace.
    let cached = match goal {
        Goal::Rate => cache::lookup(&cands, event),
        Goal::Tail(_) => None,
    };
    let (source, candidates) = match cached {
        Some((path, m)) => (format!("cache {}", path.display()), m),
        None => (
            "measured before the first tick".to_string(),
            ring::measure_all(&cands, event, AUTO_BUDGET, pace_of(cfg, clock)),
        ),
    };
    let chosen = choose(goal, &candidates);
    AutoChoice {
        goal,
        source,
        took_ms: started.elapsed().as_secs_f64() * 1e3,
        candidates,
        chosen,
    }
}

#[cfg(test)]
mod tests;
