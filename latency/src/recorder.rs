//! The histograms of a run and its interval log, kept in memory V2-encoded.

use hdrhistogram::serialization::{Serializer, V2Serializer};
use hdrhistogram::Histogram;
use serde::Serialize;

use super::sequence::Seen;
use super::Metric;

/// Late ticks kept for the attribution (136 bytes each with their timings:
/// 4.5 MB, written before the flight); later ones are counted, not kept.
const LATE_CAPACITY: usize = 32_768;

/// Largest value recorded [ns]; larger ones are clamped (60 s).
const MAX_NS: u64 = 60_000_000_000;
/// Longest interval of the interval log [ns]. The total histograms have 3
/// significant digits, the per-interval ones 2.
const INTERVAL_NS: u64 = 1_000_000_000;
/// A flight is cut into at least this many intervals (shorter than a second
/// when it is short), so that a comparison of two runs can resample them
/// (`compare-latency`: a bootstrap over intervals needs more than one).
pub const MIN_INTERVALS: u64 = 20;

fn new_hist() -> Histogram<u64> {
    // 3 significant digits from 1 ns to 60 s: fixed size, recording never allocates.
    prefaulted(Histogram::new_with_bounds(1, MAX_NS, 3).expect("static histogram bounds are valid"))
}

/// The counts of a new histogram are zeroed pages the kernel maps only when
/// first written: a rare outlier (a machine stall of milliseconds) would then
/// fault in a new page during the run, and resident memory would creep up by
/// ~220 kB per histogram. Writing every count once maps them all before the
/// first tick.
fn prefaulted(mut h: Histogram<u64>) -> Histogram<u64> {
    h.reset();
    h
}

/// Histograms of one interval of the interval log: 2 significant digits
/// (1 % resolution), about 16 kB each instead of 300 kB, so that a long run's
/// log stays small in memory (9 of them close every second).
fn new_interval_hist() -> Histogram<u64> {
    prefaulted(Histogram::new_with_bounds(1, MAX_NS, 2).expect("static histogram bounds are valid"))
}

/// An empty vector of `n` slots whose pages are already written (no page
/// fault when it fills while flying).
fn touched<T: Copy + Default>(n: usize) -> Vec<T> {
    let mut v = vec![T::default(); n];
    v.clear();
    v
}

/// One closed interval of the interval log.
pub(super) struct Interval {
    pub(super) start_ns: u64,
    pub(super) duration_ns: u64,
    pub(super) metric: Metric,
    /// The interval's histogram in HdrHistogram's V2 encoding (run-length
    /// encoded counts: a few hundred bytes instead of the ~37 kB of the
    /// histogram), so that an hour-long run keeps its log in a few MB.
    pub(super) encoded: Vec<u8>,
}

/// What was recorded for each metric during one tick \[ns\] (for the
/// flight log's per-tick timing channel, `quad_record::mcap`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TickLatencies([u64; Metric::ALL.len()]);

impl TickLatencies {
    /// The value of `m` in this tick (clamped to 1 ns .. 60 s as in the
    /// histograms), `None` if it was not recorded.
    pub fn get(&self, m: Metric) -> Option<u64> {
        Some(self.0[m.index()]).filter(|v| *v != 0)
    }

    /// Set the value of `m` \[ns\] (0: not recorded).
    pub fn set(&mut self, m: Metric, ns: u64) {
        self.0[m.index()] = ns;
    }
}

/// Records the latencies of a run. `record` is allocation-free; closing an
/// interval (once a second) copies the interval histograms.
pub struct Recorder {
    total: Vec<Histogram<u64>>,
    current: Vec<Histogram<u64>>,
    interval_start_ns: u64,
    /// Ticks in the current interval, and the most an interval holds.
    interval_ticks: u64,
    max_interval_ticks: u64,
    run_start_ns: u64,
    pub(super) intervals: Vec<Interval>,
    /// Samples missing from the tick sequence, per stream.
    pub lost_samples: u64,
    /// Samples whose tick was seen before.
    pub duplicate_samples: u64,
    /// Samples older than the newest one seen (not counted as duplicates).
    pub out_of_order_samples: u64,
    /// Real time: ticks whose chain was not done within the period.
    pub deadline_misses: u64,
    /// Real time: deadline misses and late starts with their windows (and a
    /// miss with its tick's timings), for their causes ([`crate::cause::attribute`]).
    pub late: Vec<Late>,
    /// Late ticks that did not fit into `late` (not attributed).
    pub late_not_kept: u64,
    /// Lockstep: when the last command was taken [ns], for [`Metric::OrchestratorBetweenTicks`].
    last_recv_ns: Option<u64>,
    /// The values recorded since the last [`Recorder::take_tick`].
    this_tick: TickLatencies,
}

impl Recorder {
    /// An empty recorder whose first interval starts at `start_ns` [ns, CLOCK_MONOTONIC].
    pub fn new(start_ns: u64) -> Self {
        Recorder {
            total: Metric::ALL.iter().map(|_| new_hist()).collect(),
            current: Metric::ALL.iter().map(|_| new_interval_hist()).collect(),
            interval_start_ns: start_ns,
            interval_ticks: 0,
            max_interval_ticks: u64::MAX,
            run_start_ns: start_ns,
            intervals: Vec::with_capacity(4096),
            lost_samples: 0,
            duplicate_samples: 0,
            out_of_order_samples: 0,
            deadline_misses: 0,
            late: touched(LATE_CAPACITY),
            late_not_kept: 0,
            last_recv_ns: None,
            this_tick: TickLatencies::default(),
        }
    }

    /// A flight of `ticks` ticks: an interval closes after a second or after
    /// `ticks / MIN_INTERVALS` ticks, whichever comes first, so a short
    /// flight still has [`MIN_INTERVALS`] intervals (a long one has one a
    /// second, and its log stays small).
    pub fn with_flight_ticks(mut self, ticks: u64) -> Self {
        self.max_interval_ticks = (ticks / MIN_INTERVALS).max(1);
        self
    }

    /// The run's first tick is due at `start_ns` (a recorder is built
    /// before, its buffers written, so that building it delays no tick).
    pub fn set_run_start(&mut self, start_ns: u64) {
        self.run_start_ns = start_ns;
        self.interval_start_ns = start_ns;
    }

    /// Real time: tick `k` due at `deadline_ns` left at `sent_ns`; a start
    /// later than `late_start_ns` is kept as a late start.
    pub fn start(&mut self, k: u64, deadline_ns: u64, sent_ns: u64, late_start_ns: u64) {
        let jitter = sent_ns.saturating_sub(deadline_ns);
        self.record(Metric::StartJitter, jitter);
        if jitter > late_start_ns {
            let none = TickLatencies::default();
            self.keep_late(k, Lateness::LateStart, deadline_ns, sent_ns, none);
        }
    }

    /// Real time: tick `k`, due at `deadline_ns`, was through at `recv_ns`;
    /// later than one `period_ns` is a deadline miss.
    pub fn through(&mut self, k: u64, deadline_ns: u64, recv_ns: u64, period_ns: u64) {
        if recv_ns > deadline_ns + period_ns {
            self.deadline_misses += 1;
            let timings = self.this_tick;
            self.keep_late(k, Lateness::DeadlineMiss, deadline_ns, recv_ns, timings);
        }
    }

    fn keep_late(
        &mut self,
        tick: u64,
        kind: Lateness,
        from_ns: u64,
        to_ns: u64,
        timings: TickLatencies,
    ) {
        if self.late.len() < LATE_CAPACITY {
            self.late.push(Late {
                tick,
                kind,
                from_ns,
                to_ns,
                timings,
            });
        } else {
            self.late_not_kept += 1;
        }
    }

    /// Lockstep: tick `k + 1` left at `sent_ns`; records the orchestrator's
    /// time since it took command `k` ([`Metric::OrchestratorBetweenTicks`]).
    pub fn next_tick_sent(&mut self, sent_ns: u64) {
        if let Some(r) = self.last_recv_ns {
            self.record(Metric::OrchestratorBetweenTicks, sent_ns.saturating_sub(r));
        }
    }

    /// Record `ns` for `m` (clamped to the histogram range).
    #[inline]
    pub fn record(&mut self, m: Metric, ns: u64) {
        let v = ns.clamp(1, MAX_NS);
        self.total[m.index()].saturating_record(v);
        self.current[m.index()].saturating_record(v);
        self.this_tick.0[m.index()] = v;
    }

    /// The values recorded since the last call (one tick's), and start afresh.
    pub fn take_tick(&mut self) -> TickLatencies {
        std::mem::take(&mut self.this_tick)
    }

    /// A tick is through: close the current interval if a second has passed
    /// or it holds its share of the flight's ticks.
    pub fn tick(&mut self, now_ns: u64) {
        self.last_recv_ns = Some(now_ns);
        self.interval_ticks += 1;
        if now_ns.saturating_sub(self.interval_start_ns) >= INTERVAL_NS
            || self.interval_ticks >= self.max_interval_ticks
        {
            self.close_interval(now_ns);
        }
    }

    fn close_interval(&mut self, now_ns: u64) {
        let duration_ns = now_ns.saturating_sub(self.interval_start_ns);
        for m in Metric::ALL {
            let h = &mut self.current[m.index()];
            if !h.is_empty() {
                let mut encoded = Vec::new();
                // Serialising into a Vec cannot fail for a valid histogram; if it
                // did, the interval would be missing from the log, not the run.
                if V2Serializer::new().serialize(h, &mut encoded).is_ok() {
                    self.intervals.push(Interval {
                        start_ns: self.interval_start_ns - self.run_start_ns,
                        duration_ns,
                        metric: m,
                        encoded,
                    });
                }
                h.reset();
            }
        }
        self.interval_start_ns = now_ns;
        self.interval_ticks = 0;
    }

    /// Close the last interval.
    pub fn finish(&mut self, now_ns: u64) {
        self.close_interval(now_ns);
    }

    /// When the run's first tick was due [ns, CLOCK_MONOTONIC].
    pub fn run_start_ns(&self) -> u64 {
        self.run_start_ns
    }

    /// The whole run's histogram of `m` \[ns\].
    pub fn histogram(&self, m: Metric) -> &Histogram<u64> {
        &self.total[m.index()]
    }

    /// The median of every histogram \[ns\] (0 where nothing was recorded).
    pub fn medians(&self) -> TickLatencies {
        let mut t = TickLatencies::default();
        for m in Metric::ALL {
            let h = &self.total[m.index()];
            if !h.is_empty() {
                t.set(m, h.value_at_quantile(0.5));
            }
        }
        t
    }

    /// Summaries of every non-empty histogram, in chain order.
    pub fn summaries(&self) -> Vec<(Metric, Summary)> {
        Metric::ALL
            .iter()
            .filter(|m| !self.total[m.index()].is_empty())
            .map(|m| (*m, Summary::of(&self.total[m.index()])))
            .collect()
    }
}

/// The figures of one histogram \[ns\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Summary {
    /// Values recorded.
    pub count: u64,
    /// Smallest.
    pub min_ns: u64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
    /// Standard deviation.
    pub stdev_ns: f64,
}

impl Summary {
    /// The figures of `h`.
    pub fn of(h: &Histogram<u64>) -> Self {
        Summary {
            count: h.len(),
            min_ns: h.min(),
            p50_ns: h.value_at_quantile(0.5),
            p90_ns: h.value_at_quantile(0.9),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            max_ns: h.max(),
            mean_ns: h.mean(),
            stdev_ns: h.stdev(),
        }
    }
}

impl Recorder {
    /// Count what `seen` says into the loss / duplicate / reorder counters.
    pub fn count(&mut self, seen: Seen) {
        match seen {
            Seen::InOrder => {}
            Seen::Gap(n) => self.lost_samples += n,
            Seen::Duplicate => self.duplicate_samples += 1,
            Seen::OutOfOrder => self.out_of_order_samples += 1,
        }
    }
}

/// Which kind of lateness a [`Late`] tick is.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Lateness {
    /// The chain was not through within the period: `recv > deadline + period`.
    #[default]
    DeadlineMiss,
    /// The tick left later than the late-start threshold after its deadline.
    LateStart,
}

/// A late tick and its window [ns, CLOCK_MONOTONIC]: from its deadline to
/// the command's arrival (a miss) or to the tick's departure (a late start).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Late {
    /// The late tick.
    pub tick: u64,
    /// A deadline miss or a late start.
    pub kind: Lateness,
    /// Its window: from its deadline \[ns\] ...
    pub from_ns: u64,
    /// ... to its command's arrival (a miss) or its departure (a late start) \[ns\].
    pub to_ns: u64,
    /// A deadline miss: what the tick's parts took (for [`crate::cause::attribute`]);
    /// a late start: empty (the tick's chain had not run yet).
    #[serde(skip)]
    pub timings: TickLatencies,
}
