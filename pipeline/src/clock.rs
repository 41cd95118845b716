//! Real-time pacing: waiting for a tick's absolute deadline, per
//! [`RtClock`] (sleep, spin, or sleep then spin the last microseconds).

use quad_wire::wire;

use quad_flight::config::RtClock;
use quad_latency::stall::CoreGaps;

/// An absolute timer sleep until CLOCK_MONOTONIC reaches `t_ns` (a signal
/// may end it early).
fn sleep_to(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec; absolute sleep on CLOCK_MONOTONIC; EINTR just ends the sleep early.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns`: a timer sleep to
/// `deadline_ns - spin_ns`, then a busy wait (yielding) for the rest, whose
/// gaps go into `gaps` (stalls of the orchestrator's core).
pub(crate) fn sleep_until(deadline_ns: u64, spin_ns: u64, gaps: &mut CoreGaps) {
    let wake = deadline_ns.saturating_sub(spin_ns);
    if wire::monotonic_ns() < wake {
        sleep_to(wake);
    }
    let mut prev = wire::monotonic_ns();
    while prev < deadline_ns {
        // Yield, not a bare spin: a stage sharing this core that waits
        // `ahead` polls for its sample before the deadline and must get the
        // core; alone on the core this returns at once.
        // SAFETY: sched_yield has no preconditions.
        unsafe { libc::sched_yield() };
        let now = wire::monotonic_ns();
        gaps.observe(prev, now);
        prev = now;
    }
}

/// How late this thread's absolute timer sleeps of `sleep_ns` end: `n`
/// sleeps one after the other, their overshoots [ns] sorted (timer slack
/// set to 1 ns first). On a VM an idle vCPU is halted, so this is what a
/// process pays to be woken by a timer on this machine.
pub(crate) fn timer_overshoots(n: usize, sleep_ns: u64) -> Vec<u64> {
    quad_wire::rt::precise_timers();
    let mut out: Vec<u64> = (0..n)
        .map(|_| {
            let due = wire::monotonic_ns() + sleep_ns;
            sleep_to(due);
            wire::monotonic_ns().saturating_sub(due)
        })
        .collect();
    out.sort_unstable();
    out
}

/// The absolute deadlines of a real-time run: tick `k` is due at
/// `start_ns + k period_ns` (CLOCK_MONOTONIC).
pub(super) struct Schedule {
    /// Tick period [ns].
    pub(super) period_ns: u64,
    /// Deadline of tick 0 [ns].
    start_ns: u64,
    /// Busy-wait this long before each deadline instead of sleeping [ns].
    spin_ns: u64,
    /// The gaps of the busy waits.
    pub(super) gaps: CoreGaps,
}

impl Schedule {
    /// A schedule at `rate_hz`, waiting per `clock`; the orchestrator's
    /// timer slack goes to 1 ns for precise absolute sleeps.
    pub(super) fn new(rate_hz: f64, clock: RtClock, threshold_ns: u64) -> Self {
        quad_wire::rt::precise_timers();
        let period_ns = (1e9 / rate_hz).round() as u64;
        Schedule {
            period_ns,
            start_ns: 0,
            spin_ns: clock.spin_ns(period_ns),
            gaps: CoreGaps::new(threshold_ns),
        }
    }

    /// Tick 0 is due at `start_ns`.
    pub(super) fn start_at(&mut self, start_ns: u64) {
        self.start_ns = start_ns;
    }

    /// After a restart: tick `k` is due one period from now, and the rest follow.
    pub(super) fn resume_at(&mut self, k: u64) {
        self.start_ns = (wire::monotonic_ns() + self.period_ns).wrapping_sub(k * self.period_ns);
    }

    /// Wait for the deadline of tick `k`, and return it. The chain is idle
    /// then (the previous tick is done), so the final spin costs no stage
    /// any time even when it shares the orchestrator's core.
    pub(super) fn wait_for(&mut self, k: u64) -> u64 {
        let d = self.start_ns.wrapping_add(k * self.period_ns);
        sleep_until(d, self.spin_ns, &mut self.gaps);
        d
    }
}
