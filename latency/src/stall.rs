//! The machine's own stalls, as data and their analysis: what the probe
//! threads saw ([`Stalls`], one [`CoreStalls`] per probed core, each gap
//! with its start [ns, CLOCK_MONOTONIC] and length), their summary for the
//! report (the late ticks whose causes [`crate::cause::attribute`] finds
//! are [`crate::recorder::Late`]). The probe itself, which pins threads
//! and reads the clock, is `quad_pipeline::probe`.

use hdrhistogram::Histogram;
use serde::Serialize;

use crate::Summary;

/// Gaps kept per probed core (16 bytes each: 4 MB per core). The machine
/// measured ~330 gaps over 10 us per second, so this holds about 13 minutes
/// at the default threshold; later gaps are counted as dropped, not kept.
pub const GAP_CAPACITY: usize = 262_144;
/// Gaps listed in `latency.json` (all of them go into the histogram and the attribution).
pub const LISTED_GAPS: usize = 1000;
/// Bucket bounds of the gap counts in the report \[us\].
pub const BUCKETS_US: [u64; 6] = [10, 20, 50, 100, 1000, 10_000];
/// Smallest gap recorded into the histogram \[ns\].
pub const HIST_FLOOR_NS: u64 = 1000;

/// One gap in a probe's clock reads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Gap {
    /// The last read before the gap [ns, CLOCK_MONOTONIC].
    pub start_ns: u64,
    /// Length of the gap \[ns\].
    pub len_ns: u64,
}

impl Gap {
    /// When the gap ended (CLOCK_MONOTONIC) \[ns\].
    pub fn end_ns(&self) -> u64 {
        self.start_ns.saturating_add(self.len_ns)
    }

    /// Does the gap overlap the closed window `[a_ns, b_ns]`?
    pub fn overlaps(&self, a_ns: u64, b_ns: u64) -> bool {
        self.start_ns <= b_ns && self.end_ns() >= a_ns
    }
}

/// What one core's probe saw.
pub struct CoreStalls {
    /// The core probed.
    pub core: usize,
    /// Gaps over the threshold, in time order (at most [`GAP_CAPACITY`]).
    pub gaps: Vec<Gap>,
    /// Gaps over the threshold that did not fit into `gaps`.
    pub dropped: u64,
    /// Every gap of 1 us or more \[ns\].
    pub hist: Histogram<u64>,
    /// How long the probe ran \[ns\].
    pub probed_ns: u64,
    /// CPU time the probe thread used \[ns\] (to take out of a bench row's CPU figure).
    pub cpu_ns: u64,
    /// Pinning failed: what was refused (the probe then did not run).
    pub refused: Option<String>,
}

/// The stalls of every probed core, for the report.
pub struct Stalls {
    /// Gaps over this are stalls \[ns\].
    pub threshold_ns: u64,
    /// Each probed core's stalls.
    pub cores: Vec<CoreStalls>,
}

/// The gaps of the orchestrator's own spin wait for a deadline:
/// while it waits, the chain is idle, so a gap between two of its
/// clock reads longer than the threshold is a stall of the pipeline's core.
/// Kept like a probe's, in a buffer written before the flight.
#[derive(Debug, Clone, Default)]
pub struct CoreGaps {
    /// Gaps over this are stalls \[ns\] (0: not recording).
    pub threshold_ns: u64,
    /// Gaps over the threshold, in time order (at most [`GAP_CAPACITY`]).
    pub gaps: Vec<Gap>,
    /// Gaps over the threshold that did not fit into `gaps`.
    pub dropped: u64,
    /// Time spent spinning, i.e. watched \[ns\].
    pub watched_ns: u64,
}

impl CoreGaps {
    /// Ready to record gaps over `threshold_ns` (allocates and writes the buffer).
    pub fn new(threshold_ns: u64) -> Self {
        let mut gaps = vec![Gap::default(); GAP_CAPACITY];
        gaps.clear();
        CoreGaps {
            threshold_ns,
            gaps,
            dropped: 0,
            watched_ns: 0,
        }
    }

    /// Two consecutive clock reads of the wait loop \[ns\].
    #[inline]
    pub fn observe(&mut self, prev_ns: u64, now_ns: u64) {
        let len_ns = now_ns.saturating_sub(prev_ns);
        self.watched_ns += len_ns;
        if self.threshold_ns == 0 || len_ns <= self.threshold_ns {
            return;
        }
        if self.gaps.len() < GAP_CAPACITY {
            self.gaps.push(Gap {
                start_ns: prev_ns,
                len_ns,
            });
        } else {
            self.dropped += 1;
        }
    }

    /// The figures for `latency.json`.
    pub fn to_json(&self) -> serde_json::Value {
        let over = self.gaps.len() as u64 + self.dropped;
        serde_json::json!({
            "threshold_us": self.threshold_ns as f64 / 1000.0,
            "method": "the gaps between the clock reads of the orchestrator's spin wait for a deadline (the chain is idle then); a stall while a stage computes shows as its compute time instead",
            "watched_s": self.watched_ns as f64 * 1e-9,
            "gaps_over_threshold": over,
            "max_us": self.gaps.iter().map(|g| g.len_ns).max().unwrap_or(0) as f64 / 1000.0,
            "gaps_not_kept": self.dropped,
        })
    }
}

impl Stalls {
    /// The gap lists of the probed cores, for [`crate::cause::attribute`].
    pub fn gap_lists(&self) -> Vec<&[Gap]> {
        self.cores.iter().map(|c| c.gaps.as_slice()).collect()
    }

    /// The figures for `latency.json` (gap starts relative to `run_start_ns`).
    pub fn to_json(&self, run_start_ns: u64) -> serde_json::Value {
        let cores: Vec<serde_json::Value> = self
            .cores
            .iter()
            .map(|c| {
                let listed: Vec<serde_json::Value> = c
                    .gaps
                    .iter()
                    .take(LISTED_GAPS)
                    .map(|g| {
                        serde_json::json!({
                            "start_s": (g.start_ns as f64 - run_start_ns as f64) * 1e-9,
                            "len_us": g.len_ns as f64 / 1000.0,
                        })
                    })
                    .collect();
                let over = c.gaps.len() as u64 + c.dropped;
                serde_json::json!({
                    "core": c.core,
                    "refused": c.refused,
                    "probed_s": c.probed_ns as f64 * 1e-9,
                    "probe_cpu_s": c.cpu_ns as f64 * 1e-9,
                    "gaps_over_threshold": over,
                    "gaps_over_us": bucket_counts(&c.hist)
                        .iter()
                        .map(|(b, n)| (b.to_string(), serde_json::json!(n)))
                        .collect::<serde_json::Map<_, _>>(),
                    "histogram": (!c.hist.is_empty()).then(|| Summary::of(&c.hist)),
                    "gaps": listed,
                    "gaps_not_listed": over.saturating_sub(listed.len() as u64),
                    "gaps_not_kept": c.dropped,
                })
            })
            .collect();
        serde_json::json!({
            "threshold_us": self.threshold_ns as f64 / 1000.0,
            "method": "one pinned SCHED_OTHER thread per probed core reading CLOCK_MONOTONIC in a loop; a gap between two reads over the threshold is a stall",
            "cores": cores,
        })
    }

    /// One line per probed core: `core 1: 12.0 s, 3400 gaps > 10 us (280/s), max 1.71 ms, >100 us: 14, >1 ms: 2`.
    pub fn summary_lines(&self) -> Vec<String> {
        self.cores
            .iter()
            .map(|c| {
                if let Some(r) = &c.refused {
                    return format!("core {}: not probed ({r})", c.core);
                }
                let s = c.probed_ns as f64 * 1e-9;
                let over = c.gaps.len() as u64 + c.dropped;
                let b = bucket_counts(&c.hist);
                format!(
                    "core {}: {:.1} s, {} gaps > {} us ({:.0}/s), max {:.1} us, > 50 us: {}, > 100 us: {}, > 1 ms: {}",
                    c.core,
                    s,
                    over,
                    self.threshold_ns / 1000,
                    over as f64 / s.max(1e-9),
                    c.hist.max() as f64 / 1000.0,
                    b[2].1,
                    b[3].1,
                    b[4].1
                )
            })
            .collect()
    }
}

/// Gaps longer than each of [`BUCKETS_US`], as `(bound_us, count)`.
pub fn bucket_counts(h: &Histogram<u64>) -> [(u64, u64); 6] {
    BUCKETS_US.map(|b| {
        let ns = b * 1000;
        let n: u64 = h
            .iter_recorded()
            .filter(|v| v.value_iterated_to() > ns)
            .map(|v| v.count_at_value())
            .sum();
        (b, n)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wait_keeps_only_the_gaps_over_its_threshold() {
        let mut g = CoreGaps::new(10_000);
        for (a, b) in [(0, 500), (500, 20_500), (20_500, 30_500), (30_500, 30_600)] {
            g.observe(a, b);
        }
        assert_eq!(
            g.gaps,
            [Gap {
                start_ns: 500,
                len_ns: 20_000
            }]
        );
        assert_eq!(g.watched_ns, 30_600);
        let mut off = CoreGaps::default();
        off.observe(0, 1_000_000);
        assert!(off.gaps.is_empty());
    }

    #[test]
    fn buckets_count_the_gaps_above_each_bound() {
        let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).expect("bounds");
        for us in [15, 30, 30, 60, 200, 2_000, 20_000] {
            h.record(us * 1000).expect("in range");
        }
        let b = bucket_counts(&h);
        assert_eq!(b.map(|x| x.1), [7, 6, 4, 3, 2, 1]);
    }
}
