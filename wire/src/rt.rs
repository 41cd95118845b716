//! Real-time privileges of a pipeline process: SCHED_FIFO and memory
//! locking, applied when the machine grants them, never a failure when it
//! does not (the caller reports what was refused, see [`Refused`]).
//!
//! * [`apply`]: `sched_setscheduler(0, SCHED_FIFO, priority)` and
//!   `mlockall(MCL_CURRENT | MCL_FUTURE)` for the calling process;
//! * [`state_of`]: what a process (any pid) actually runs with, read back
//!   from the kernel (`sched_getscheduler`, `sched_getparam`, `VmLck` of
//!   `/proc/<pid>/status`), so that the orchestrator can record what every
//!   stage got without a protocol round trip;
//! * [`Saved`]: the calling process's scheduling and locking before
//!   [`apply`], to restore after a run (`bench` runs several in one process).

use serde::Serialize;

/// Sets the calling thread's timer slack to 1 ns (`PR_SET_TIMERSLACK`; the
/// default 50 us would let a timed wait end that much after its time), for
/// processes whose timed waits must end on time: a real-time orchestrator,
/// a stage waiting [`crate::transport::WaitStrategy::Ahead`].
pub fn precise_timers() {
    // SAFETY: prctl with PR_SET_TIMERSLACK and a plain integer argument.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1);
    }
}

/// What [`apply`] could not get.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Refused {
    /// `SCHED_FIFO <priority>: <errno text>`, if refused.
    pub fifo: Option<String>,
    /// `mlockall: <errno text>`, if refused.
    pub mlock: Option<String>,
}

impl Refused {
    /// Nothing refused.
    pub fn is_empty(&self) -> bool {
        self.fifo.is_none() && self.mlock.is_none()
    }

    /// `SCHED_FIFO 50: Operation not permitted; mlockall: ...` (empty if nothing was refused).
    pub fn describe(&self) -> String {
        [self.fifo.as_deref(), self.mlock.as_deref()]
            .into_iter()
            .flatten()
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// Make the calling process SCHED_FIFO at `priority` (1-99) if given, and
/// lock its memory if `mlock`. Returns what was refused (EPERM on a machine
/// without CAP_SYS_NICE / CAP_IPC_LOCK or a too small RLIMIT_MEMLOCK).
pub fn apply(priority: Option<u32>, mlock: bool) -> Refused {
    let mut r = Refused::default();
    if let Some(p) = priority {
        let param = libc::sched_param {
            sched_priority: p as libc::c_int,
        };
        // SAFETY: sched_setscheduler on this process with a valid param struct.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc != 0 {
            r.fifo = Some(format!(
                "SCHED_FIFO {p}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if mlock {
        // SAFETY: mlockall with valid flags.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc != 0 {
            r.mlock = Some(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    r
}

/// The scheduling and memory locking a process runs with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RtState {
    /// `other`, `fifo`, `rr`, `batch`, `idle` (or the number), `unknown` if the process is gone.
    pub policy: String,
    /// Static priority (0 for the normal scheduler).
    pub priority: i32,
    /// Locked memory \[kB\] (`VmLck`): non-zero once `mlockall` took effect.
    pub locked_kb: u64,
}

/// What process `pid` (0: the calling one) runs with now.
pub fn state_of(pid: u32) -> RtState {
    let pid_t = pid as libc::pid_t;
    // SAFETY: sched_getscheduler has no memory preconditions.
    let policy = unsafe { libc::sched_getscheduler(pid_t) };
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_getparam fills the struct we own.
    let ok = unsafe { libc::sched_getparam(pid_t, &mut param) } == 0;
    let status_pid = if pid == 0 {
        "self".to_string()
    } else {
        pid.to_string()
    };
    let locked_kb = std::fs::read_to_string(format!("/proc/{status_pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmLck:"))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
        })
        .unwrap_or(0);
    RtState {
        policy: match policy {
            libc::SCHED_OTHER => "other".into(),
            libc::SCHED_FIFO => "fifo".into(),
            libc::SCHED_RR => "rr".into(),
            libc::SCHED_BATCH => "batch".into(),
            libc::SCHED_IDLE => "idle".into(),
            -1 => "unknown".into(),
            n => n.to_string(),
        },
        priority: if ok { param.sched_priority } else { 0 },
        locked_kb,
    }
}

/// The calling process's scheduling before [`apply`], to [`Saved::restore`] after a run.
pub struct Saved {
    policy: libc::c_int,
    param: libc::sched_param,
}

impl Saved {
    /// The calling process's scheduling policy and priority now.
    pub fn now() -> Self {
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: plain getters on this process; param is ours.
        let policy = unsafe {
            libc::sched_getparam(0, &mut param);
            libc::sched_getscheduler(0)
        };
        Saved { policy, param }
    }

    /// Back to the saved policy and priority, and unlock the memory.
    pub fn restore(&self) {
        if self.policy >= 0 {
            // SAFETY: the policy and param were read from this process.
            unsafe { libc::sched_setscheduler(0, self.policy, &self.param) };
        }
        // SAFETY: munlockall has no preconditions.
        unsafe { libc::munlockall() };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_requested_changes_nothing() {
        let before = state_of(0);
        assert!(apply(None, false).is_empty());
        assert_eq!(state_of(0).policy, before.policy);
    }

    #[test]
    fn fifo_is_applied_or_refused_and_restored() {
        let saved = Saved::now();
        let r = apply(Some(10), false);
        let s = state_of(0);
        match &r.fifo {
            None => assert_eq!((s.policy.as_str(), s.priority), ("fifo", 10)),
            Some(why) => {
                assert!(why.starts_with("SCHED_FIFO 10: "), "{why}");
                assert_eq!(s.policy, "other");
            }
        }
        saved.restore();
        assert_eq!(state_of(0).policy, "other");
    }

    #[test]
    fn refusals_are_described_on_one_line() {
        let r = Refused {
            fifo: Some("SCHED_FIFO 50: Operation not permitted (os error 1)".into()),
            mlock: Some("mlockall: Cannot allocate memory (os error 12)".into()),
        };
        let d = r.describe();
        assert!(!d.contains('\n') && d.contains("SCHED_FIFO 50") && d.contains("mlockall"));
    }
}
