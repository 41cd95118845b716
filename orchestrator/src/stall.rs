//! The machine's own stalls, measured while a run flies (issue 9 item 3;
//! the idea of jitterdebugger and hwlatdetect): one probe thread per probed
//! core, pinned, SCHED_OTHER, reading CLOCK_MONOTONIC in a tight loop. Any
//! gap between two reads longer than the threshold is time the core was
//! taken from the probe: a hypervisor preemption of the vCPU, an interrupt,
//! or another process of the machine. Each such gap is kept with its start
//! [ns, CLOCK_MONOTONIC] and length, in a buffer allocated and touched
//! before probing (no allocation, no page fault while probing), and every
//! gap of 1 us or more goes into an HdrHistogram.
//!
//! **Where the probe runs** (measured, see `docs/stall-probe.md`): by
//! default only on the online cores the pipeline's placement leaves idle. A
//! probe spinning on a pipeline core steals that core (CFS shares it
//! between the probe and the stage that wakes up) and so distorts what it
//! measures; a yielding probe on a pipeline core cannot tell the pipeline's
//! own running time from a stall. The idle-core probe sees machine-wide
//! stalls (the host descheduling the whole VM, shared interrupts) and
//! misses stalls private to a pipeline core: a miss it does not explain is
//! counted as the pipeline's (the attribution errs towards blaming the
//! pipeline). `pipeline.stall_probe_cores` probes chosen cores instead.
//!
//! Attribution ([`attribute`]) is a pure function of the late ticks and
//! the gaps: a late tick is the machine's when a gap overlaps its window.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::thread::JoinHandle;

use hdrhistogram::Histogram;
use quad_wire::wire;
use serde::Serialize;

use crate::latency::Summary;

/// Gaps kept per probed core (16 bytes each: 4 MB per core). The machine
/// measured ~330 gaps over 10 us per second, so this holds about 13 minutes
/// at the default threshold; later gaps are counted as dropped, not kept.
pub const GAP_CAPACITY: usize = 262_144;
/// Gaps listed in `latency.json` (all of them go into the histogram and the attribution).
pub const LISTED_GAPS: usize = 1000;
/// Bucket bounds of the gap counts in the report [us].
pub const BUCKETS_US: [u64; 6] = [10, 20, 50, 100, 1000, 10_000];
/// Smallest gap recorded into the histogram [ns].
const HIST_FLOOR_NS: u64 = 1000;

/// One gap in a probe's clock reads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Gap {
    /// The last read before the gap [ns, CLOCK_MONOTONIC].
    pub start_ns: u64,
    /// Length of the gap [ns].
    pub len_ns: u64,
}

impl Gap {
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
    pub core: usize,
    /// Gaps over the threshold, in time order (at most [`GAP_CAPACITY`]).
    pub gaps: Vec<Gap>,
    /// Gaps over the threshold that did not fit into `gaps`.
    pub dropped: u64,
    /// Every gap of 1 us or more [ns].
    pub hist: Histogram<u64>,
    /// How long the probe ran [ns].
    pub probed_ns: u64,
    /// CPU time the probe thread used [ns] (to take out of a bench row's CPU figure).
    pub cpu_ns: u64,
    /// Pinning failed: what was refused (the probe then did not run).
    pub refused: Option<String>,
}

/// The stalls of every probed core, for the report.
pub struct Stalls {
    /// Gaps over this are stalls [ns].
    pub threshold_ns: u64,
    pub cores: Vec<CoreStalls>,
}

/// The probe threads, running until [`StallProbe::stop`].
pub struct StallProbe {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<CoreStalls>>,
    threshold_ns: u64,
}

impl StallProbe {
    /// Start one probe thread on each of `cores`; returns once every probe
    /// is pinned and its buffer touched.
    pub fn start(cores: &[usize], threshold_ns: u64) -> std::io::Result<StallProbe> {
        let stop = Arc::new(AtomicBool::new(false));
        let ready = Arc::new(Barrier::new(cores.len() + 1));
        let mut threads = Vec::with_capacity(cores.len());
        for &core in cores {
            let (stop, ready) = (stop.clone(), ready.clone());
            let t = std::thread::Builder::new()
                .name(format!("stall-probe-{core}"))
                .spawn(move || probe_core(core, threshold_ns, &stop, &ready))?;
            threads.push(t);
        }
        ready.wait();
        Ok(StallProbe {
            stop,
            threads,
            threshold_ns,
        })
    }

    /// Stop the probes and collect what they saw.
    pub fn stop(self) -> Stalls {
        self.stop.store(true, Ordering::Relaxed);
        let cores = self
            .threads
            .into_iter()
            .filter_map(|t| t.join().ok())
            .collect();
        Stalls {
            threshold_ns: self.threshold_ns,
            cores,
        }
    }
}

/// CPU time of the calling thread [ns].
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_THREAD_CPUTIME_ID always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The body of one probe thread: pin, touch the buffer, meet the others at
/// `ready`, then read the clock until `stop`.
fn probe_core(core: usize, threshold_ns: u64, stop: &AtomicBool, ready: &Barrier) -> CoreStalls {
    let mut gaps = vec![Gap::default(); GAP_CAPACITY];
    gaps.clear(); // keeps the touched pages
    let mut hist = Histogram::new_with_bounds(1, 60_000_000_000, 3)
        .expect("static histogram bounds are valid");
    let refused = quad_wire::host::pin_to_core(core)
        .err()
        .map(|e| e.to_string());
    ready.wait();
    let mut dropped = 0;
    let cpu0 = thread_cpu_ns();
    let t0 = wire::monotonic_ns();
    let mut last = t0;
    let mut n: u32 = 0;
    while refused.is_none() {
        let now = wire::monotonic_ns();
        let gap = now.wrapping_sub(last);
        if gap >= HIST_FLOOR_NS {
            hist.saturating_record(gap);
            if gap > threshold_ns {
                if gaps.len() < GAP_CAPACITY {
                    gaps.push(Gap {
                        start_ns: last,
                        len_ns: gap,
                    });
                } else {
                    dropped += 1;
                }
            }
        }
        last = now;
        n = n.wrapping_add(1);
        if n.is_multiple_of(256) && stop.load(Ordering::Relaxed) {
            break;
        }
    }
    CoreStalls {
        core,
        gaps,
        dropped,
        hist,
        probed_ns: last - t0,
        cpu_ns: thread_cpu_ns() - cpu0,
        refused,
    }
}

/// The cores to probe by default: the online cores this process may use
/// that no pipeline process is pinned to; none if a process is unpinned
/// (it may run anywhere).
pub fn idle_cores(placement: &[Option<usize>]) -> Vec<usize> {
    if placement.iter().any(|c| c.is_none()) {
        return Vec::new();
    }
    let mask = quad_wire::host::affinity();
    // SAFETY: sysconf has no preconditions.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(0) as usize;
    (0..online)
        // SAFETY: CPU_ISSET reads the mask we own; c < online <= CPU_SETSIZE.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &mask) })
        .filter(|c| !placement.contains(&Some(*c)))
        .collect()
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
    pub tick: u64,
    pub kind: Lateness,
    pub from_ns: u64,
    pub to_ns: u64,
}

/// Late ticks, split by who is to blame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Attribution {
    pub deadline_misses_machine: u64,
    pub deadline_misses_pipeline: u64,
    pub late_starts_machine: u64,
    pub late_starts_pipeline: u64,
}

/// Attribute each late tick: the machine's if any of `gaps` (each list in
/// time order, as a probe records them) overlaps its window, else the
/// pipeline's. Without gaps (no probe), everything is the pipeline's.
pub fn attribute(late: &[Late], gaps: &[&[Gap]]) -> Attribution {
    let mut a = Attribution::default();
    for l in late {
        let machine = gaps.iter().any(|g| overlapping(g, l.from_ns, l.to_ns));
        match (l.kind, machine) {
            (Lateness::DeadlineMiss, true) => a.deadline_misses_machine += 1,
            (Lateness::DeadlineMiss, false) => a.deadline_misses_pipeline += 1,
            (Lateness::LateStart, true) => a.late_starts_machine += 1,
            (Lateness::LateStart, false) => a.late_starts_pipeline += 1,
        }
    }
    a
}

/// Does a gap of the time-ordered `gaps` overlap `[a_ns, b_ns]`? Gaps of
/// one probe do not overlap each other, so their ends are ordered too:
/// binary search for the first gap ending at or after `a_ns`.
fn overlapping(gaps: &[Gap], a_ns: u64, b_ns: u64) -> bool {
    let i = gaps.partition_point(|g| g.end_ns() < a_ns);
    gaps.get(i).is_some_and(|g| g.overlaps(a_ns, b_ns))
}

impl Stalls {
    /// The gap lists of the probed cores, for [`attribute`].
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

    fn late(tick: u64, kind: Lateness, from_ns: u64, to_ns: u64) -> Late {
        Late {
            tick,
            kind,
            from_ns,
            to_ns,
        }
    }

    #[test]
    fn a_stall_overlapping_the_window_makes_the_miss_the_machines() {
        let gaps = [
            Gap {
                start_ns: 1_000,
                len_ns: 500,
            },
            Gap {
                start_ns: 10_000,
                len_ns: 2_000,
            },
        ];
        let late = [
            // inside the second gap
            late(0, Lateness::DeadlineMiss, 10_500, 11_000),
            // window covers the first gap entirely
            late(1, Lateness::DeadlineMiss, 900, 1_600),
            // between the gaps: the pipeline's own
            late(2, Lateness::DeadlineMiss, 2_000, 9_999),
            // touches the end of the second gap
            late(3, Lateness::LateStart, 12_000, 12_100),
            // after everything
            late(4, Lateness::LateStart, 12_001, 13_000),
        ];
        let a = attribute(&late, &[&gaps]);
        assert_eq!(a.deadline_misses_machine, 2);
        assert_eq!(a.deadline_misses_pipeline, 1);
        assert_eq!(a.late_starts_machine, 1);
        assert_eq!(a.late_starts_pipeline, 1);
    }

    #[test]
    fn any_probed_core_can_explain_a_miss_and_no_probe_blames_the_pipeline() {
        let core0 = [Gap {
            start_ns: 100,
            len_ns: 10,
        }];
        let core1 = [Gap {
            start_ns: 5_000,
            len_ns: 10,
        }];
        let late = [late(7, Lateness::DeadlineMiss, 4_990, 5_001)];
        assert_eq!(
            attribute(&late, &[&core0, &core1]).deadline_misses_machine,
            1
        );
        assert_eq!(attribute(&late, &[&core0]).deadline_misses_pipeline, 1);
        assert_eq!(attribute(&late, &[]).deadline_misses_pipeline, 1);
    }

    #[test]
    fn attribution_agrees_with_a_linear_scan_on_many_gaps() {
        // Gaps of 3 units every 10; windows of every length at every offset.
        let gaps: Vec<Gap> = (0..100)
            .map(|i| Gap {
                start_ns: i * 10,
                len_ns: 3,
            })
            .collect();
        for a in 0..1000u64 {
            for w in [0, 1, 5, 7, 20] {
                let b = a + w;
                let expect = gaps.iter().any(|g| g.start_ns <= b && g.end_ns() >= a);
                assert_eq!(overlapping(&gaps, a, b), expect, "window [{a}, {b}]");
            }
        }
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

    #[test]
    fn idle_cores_leave_out_the_pipelines_and_need_every_process_pinned() {
        assert!(idle_cores(&[Some(0), None, Some(0), Some(0)]).is_empty());
        let idle = idle_cores(&[Some(0), Some(0), Some(0), Some(0)]);
        assert!(!idle.contains(&0));
    }
}
