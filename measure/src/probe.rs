//! The machine's own stalls, measured while a run flies (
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
//! What the probe saw and its analysis are `quad_latency::stall`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::thread::JoinHandle;

use hdrhistogram::Histogram;
use quad_flight::config::{FlightConfig, StallProbeWhen};
use quad_latency::stall::{CoreStalls, Gap, Stalls, GAP_CAPACITY, HIST_FLOOR_NS};
use quad_wire::wire;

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

    /// The probe of a run of `cfg`, if `pipeline.stall_probe` asks for one
    /// (`auto`: real-time runs) and there is a core to probe (default: the
    /// cores the placement leaves idle). A probe that cannot start is a
    /// warning, not a failure.
    pub fn for_run(cfg: &FlightConfig) -> Option<StallProbe> {
        let p = &cfg.pipeline;
        let wanted = match p.stall_probe {
            StallProbeWhen::Auto => p.rate_hz.is_some(),
            StallProbeWhen::On => true,
            StallProbeWhen::Off => false,
        };
        if !wanted {
            return None;
        }
        let cores = p
            .stall_probe_cores
            .clone()
            .unwrap_or_else(|| idle_cores(&p.placement.cores()));
        if cores.is_empty() {
            eprintln!("orchestrator: no stall probe: the placement leaves no core idle (set pipeline.stall_probe_cores to probe a pipeline core; it then competes with the stages)");
            return None;
        }
        match StallProbe::start(&cores, p.stall_threshold_us * 1000) {
            Ok(probe) => Some(probe),
            Err(e) => {
                eprintln!("orchestrator: no stall probe: cannot start its threads: {e}");
                None
            }
        }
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

/// CPU time of the calling thread \[ns].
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn idle_cores_leave_out_the_pipelines_and_need_every_process_pinned() {
        assert!(idle_cores(&[Some(0), None, Some(0), Some(0)]).is_empty());
        let idle = idle_cores(&[Some(0), Some(0), Some(0), Some(0)]);
        assert!(!idle.contains(&0));
    }
}
