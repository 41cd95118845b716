//! Per-stage latency and jitter of a pipeline run, recorded in
//! HdrHistograms, and the latency report: `latency.json`, `latency.md` and
//! `latency.hlog` (an HdrHistogram interval log, one tagged interval per
//! second of run time per histogram, readable by the standard HdrHistogram
//! tools, e.g. `HistogramLogProcessor -csv -tag hop.plant_to_estimator`).
//!
//! Hops are measured from the CLOCK_MONOTONIC stamps in the sample headers:
//! `hop = receiver's recv_ns - sender's publish_ns`; compute times are what
//! each stage reports in `compute_ns`.

use std::io::{self, Write};
use std::path::Path;
use std::time::{Duration, SystemTime};

use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer, V2Serializer};
use hdrhistogram::Histogram;
use serde::Serialize;

/// What is measured, in chain order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    HopOrchestratorToPlant,
    ComputePlant,
    HopPlantToEstimator,
    ComputeEstimator,
    HopEstimatorToController,
    ComputeController,
    HopControllerToOrchestrator,
    /// Tick sent to command received, at the orchestrator.
    EndToEnd,
    /// Real time only: tick sent minus its deadline.
    StartJitter,
}

impl Metric {
    pub const ALL: [Metric; 9] = [
        Metric::HopOrchestratorToPlant,
        Metric::ComputePlant,
        Metric::HopPlantToEstimator,
        Metric::ComputeEstimator,
        Metric::HopEstimatorToController,
        Metric::ComputeController,
        Metric::HopControllerToOrchestrator,
        Metric::EndToEnd,
        Metric::StartJitter,
    ];

    /// Name in the report and tag in the interval log.
    pub fn name(self) -> &'static str {
        match self {
            Metric::HopOrchestratorToPlant => "hop.orchestrator_to_plant",
            Metric::ComputePlant => "compute.plant",
            Metric::HopPlantToEstimator => "hop.plant_to_estimator",
            Metric::ComputeEstimator => "compute.estimator",
            Metric::HopEstimatorToController => "hop.estimator_to_controller",
            Metric::ComputeController => "compute.controller",
            Metric::HopControllerToOrchestrator => "hop.controller_to_orchestrator",
            Metric::EndToEnd => "tick.end_to_end",
            Metric::StartJitter => "tick.start_jitter",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Largest value recorded [ns]; larger ones are clamped (60 s).
const MAX_NS: u64 = 60_000_000_000;
/// Interval of the interval log [ns]. The total histograms have 3
/// significant digits, the per-interval ones 2.
const INTERVAL_NS: u64 = 1_000_000_000;

fn new_hist() -> Histogram<u64> {
    // 3 significant digits from 1 ns to 60 s: fixed size, recording never allocates.
    Histogram::new_with_bounds(1, MAX_NS, 3).expect("static histogram bounds are valid")
}

/// Histograms of one interval of the interval log: 2 significant digits
/// (1 % resolution), about 16 kB each instead of 300 kB, so that a long run's
/// log stays small in memory (9 of them close every second).
fn new_interval_hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, MAX_NS, 2).expect("static histogram bounds are valid")
}

/// One closed interval of the interval log.
struct Interval {
    start_ns: u64,
    duration_ns: u64,
    metric: Metric,
    /// The interval's histogram in HdrHistogram's V2 encoding (run-length
    /// encoded counts: a few hundred bytes instead of the ~37 kB of the
    /// histogram), so that an hour-long run keeps its log in a few MB.
    encoded: Vec<u8>,
}

/// Records the latencies of a run. `record` is allocation-free; closing an
/// interval (once a second) copies the interval histograms.
pub struct Recorder {
    total: Vec<Histogram<u64>>,
    current: Vec<Histogram<u64>>,
    interval_start_ns: u64,
    run_start_ns: u64,
    intervals: Vec<Interval>,
    /// Samples missing from the tick sequence, per stream.
    pub lost_samples: u64,
    /// Samples whose tick was seen before.
    pub duplicate_samples: u64,
    /// Samples older than the newest one seen (not counted as duplicates).
    pub out_of_order_samples: u64,
    /// Real time: ticks whose chain was not done within the period.
    pub deadline_misses: u64,
}

impl Recorder {
    pub fn new(start_ns: u64) -> Self {
        Recorder {
            total: Metric::ALL.iter().map(|_| new_hist()).collect(),
            current: Metric::ALL.iter().map(|_| new_interval_hist()).collect(),
            interval_start_ns: start_ns,
            run_start_ns: start_ns,
            intervals: Vec::with_capacity(4096),
            lost_samples: 0,
            duplicate_samples: 0,
            out_of_order_samples: 0,
            deadline_misses: 0,
        }
    }

    /// Record `ns` for `m` (clamped to the histogram range).
    #[inline]
    pub fn record(&mut self, m: Metric, ns: u64) {
        let v = ns.clamp(1, MAX_NS);
        self.total[m.index()].saturating_record(v);
        self.current[m.index()].saturating_record(v);
    }

    /// Close the current interval if a second has passed.
    pub fn tick(&mut self, now_ns: u64) {
        if now_ns.saturating_sub(self.interval_start_ns) >= INTERVAL_NS {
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
    }

    /// Close the last interval.
    pub fn finish(&mut self, now_ns: u64) {
        self.close_interval(now_ns);
    }

    pub fn histogram(&self, m: Metric) -> &Histogram<u64> {
        &self.total[m.index()]
    }

    /// Summaries of every non-empty histogram, in chain order.
    pub fn summaries(&self) -> Vec<(Metric, Summary)> {
        Metric::ALL
            .iter()
            .filter(|m| !self.total[m.index()].is_empty())
            .map(|m| (*m, Summary::of(&self.total[m.index()])))
            .collect()
    }

    /// Write the interval log.
    pub fn write_hlog(&self, path: &Path, start: SystemTime) -> io::Result<()> {
        let mut f = io::BufWriter::new(std::fs::File::create(path)?);
        let mut ser = V2DeflateSerializer::new();
        let mut w = IntervalLogWriterBuilder::new()
            .add_comment("quadpipe latency log: values in ns, one interval per second per tag")
            .with_start_time(start)
            .with_base_time(start)
            .with_max_value_divisor(1.0)
            .begin_log_with(&mut f, &mut ser)?;
        let mut de = Deserializer::new();
        for i in &self.intervals {
            let hist: Histogram<u64> = de
                .deserialize(&mut i.encoded.as_slice())
                .map_err(|e| io::Error::other(format!("interval histogram: {e:?}")))?;
            w.write_histogram(
                &hist,
                Duration::from_nanos(i.start_ns),
                Duration::from_nanos(i.duration_ns),
                Tag::new(i.metric.name()),
            )
            .map_err(|e| io::Error::other(format!("{e:?}")))?;
        }
        drop(w);
        f.flush()
    }
}

/// The figures of one histogram [ns].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub count: u64,
    pub min_ns: u64,
    pub p50_ns: u64,
    pub p90_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
    pub mean_ns: f64,
    pub stdev_ns: f64,
}

impl Summary {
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

/// Checks a stream's tick numbers: losses, duplicates, reordering.
#[derive(Debug, Clone, Copy, Default)]
pub struct SequenceCheck {
    next: u64,
    started: bool,
}

/// What [`SequenceCheck::observe`] concluded about one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// The expected tick.
    InOrder,
    /// Ahead of the expected tick by this many (those are lost).
    Gap(u64),
    /// A tick seen before: the newest one again.
    Duplicate,
    /// An older tick than the newest seen.
    OutOfOrder,
}

impl SequenceCheck {
    pub fn starting_at(tick: u64) -> Self {
        SequenceCheck {
            next: tick,
            started: true,
        }
    }

    pub fn observe(&mut self, tick: u64) -> Seen {
        if !self.started {
            self.started = true;
            self.next = tick + 1;
            return Seen::InOrder;
        }
        if tick == self.next {
            self.next += 1;
            Seen::InOrder
        } else if tick > self.next {
            let gap = tick - self.next;
            self.next = tick + 1;
            Seen::Gap(gap)
        } else if tick + 1 == self.next {
            Seen::Duplicate
        } else {
            Seen::OutOfOrder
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

/// The machine's CPU, from `/proc/cpuinfo`, and its core count.
pub fn cpu_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    // Online CPUs of the machine (not the affinity mask of this pinned process).
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    format!("{model}, {n} cores")
}

/// Format ns as microseconds with 2 decimals.
pub fn us(ns: f64) -> String {
    format!("{:.2}", ns / 1000.0)
}

/// The markdown table of the latency report.
pub fn markdown_table(summaries: &[(Metric, Summary)]) -> String {
    let mut s = String::from(
        "| histogram | count | min | p50 | p90 | p99 | p99.9 | max | mean | stdev |\n",
    );
    s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (m, x) in summaries {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            m.name(),
            x.count,
            us(x.min_ns as f64),
            us(x.p50_ns as f64),
            us(x.p90_ns as f64),
            us(x.p99_ns as f64),
            us(x.p999_ns as f64),
            us(x.max_ns as f64),
            us(x.mean_ns),
            us(x.stdev_ns)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_check_counts_gaps_duplicates_and_reordering() {
        let mut r = Recorder::new(0);
        let mut c = SequenceCheck::starting_at(0);
        for t in [0, 1, 2, 2, 5, 3, 6] {
            let s = c.observe(t);
            r.count(s);
        }
        assert_eq!(r.lost_samples, 2, "3 and 4 skipped");
        assert_eq!(r.duplicate_samples, 1);
        assert_eq!(r.out_of_order_samples, 1, "3 arrived after 5");
    }

    #[test]
    fn summaries_and_interval_log() {
        let mut r = Recorder::new(0);
        for i in 1..=1000u64 {
            r.record(Metric::EndToEnd, i * 1000);
            r.tick(i * 2_000_000); // 2 s in total: two intervals
        }
        r.finish(2_000_000_001);
        let s = r.summaries();
        assert_eq!(s.len(), 1);
        let e = s[0].1;
        assert_eq!(e.count, 1000);
        assert!(
            (e.p50_ns as f64 - 500_000.0).abs() < 1000.0,
            "p50 {}",
            e.p50_ns
        );
        let dir = std::env::temp_dir().join(format!("hlog-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("l.hlog");
        r.write_hlog(&p, SystemTime::UNIX_EPOCH).expect("write");
        let text = std::fs::read(&p).expect("read");
        let n = hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&text)
            .filter_map(|e| match e {
                Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(i)) => {
                    Some(i.tag().map(|t| t.as_str().to_string()))
                }
                _ => None,
            })
            .count();
        assert!(n >= 2, "at least two intervals, got {n}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
