//! The process shell shared by the stage binaries (`plant`, `estimator`,
//! `controller`, and any external controller that speaks the protocol).
//!
//! # The stage protocol (version [`crate::wire::PROTOCOL_VERSION`])
//!
//! A stage is started by the orchestrator as
//!
//! ```text
//! STAGE --run-id <16 hex digits> --wait block|spin|hybrid[:us] [--core N] [--no-notify]
//! ```
//!
//! with its job (a JSON document: the stage's validated config) on standard
//! input. It opens its ports on the run's services (see
//! [`crate::wire::service_name`]), then loops: take one input sample, step
//! its library, publish one output sample with the same tick, its
//! `recv_ns` and `compute_ns`. A sample flagged STOP or ERROR is forwarded
//! and ends the loop. The stage exits by itself when the orchestrator goes
//! away (parent-death signal, and a check of the parent every 100 ms).
//!
//! A controller must also honour the hot-swap routing: it publishes only for
//! estimates whose `Header::route` equals the `slot` of its job, and exits
//! when the route moves away from it. Started as the stand-by (job
//! `takeover_tick` set) it subscribes to the commands (to drain, and to take
//! over the previous command) and then to the estimates, both with
//! `Node::inbox_*watcher` queues, and stays silent until routed to.
//! `tests/src/bin/pd_controller.rs` is a minimal complete example.

use std::io::Read;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use crate::transport::{Inbox, Node, TransportError, WaitStrategy};
use crate::wire::{self, WireMsg};
use iceoryx2::prelude::ZeroCopySend;

/// Command-line arguments every stage takes.
#[derive(Debug, Clone, PartialEq)]
pub struct StageArgs {
    /// Run id (hex on the command line).
    pub run_id: u64,
    pub wait: WaitStrategy,
    /// Core to pin this process to.
    pub core: Option<usize>,
    /// Whether this stage's output must wake its receiver (false when the
    /// receiver spins: saves a syscall per sample).
    pub notify: bool,
}

impl StageArgs {
    /// Parse `--run-id HEX --wait S [--core N]` from `args` (without the program name).
    pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<Self, String> {
        let mut run_id = None;
        let mut wait = WaitStrategy::Block;
        let mut core = None;
        let mut notify = true;
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut val = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
            match a.as_str() {
                "--run-id" => {
                    let v = val("--run-id")?;
                    run_id = Some(
                        u64::from_str_radix(v.trim_start_matches("0x"), 16)
                            .map_err(|e| format!("--run-id {v}: {e}"))?,
                    );
                }
                "--wait" => wait = val("--wait")?.parse()?,
                "--core" => {
                    let v = val("--core")?;
                    core = Some(v.parse().map_err(|e| format!("--core {v}: {e}"))?);
                }
                "--no-notify" => notify = false,
                other => return Err(format!("unknown argument `{other}`")),
            }
        }
        Ok(Self {
            run_id: run_id.ok_or("--run-id is required")?,
            wait,
            core,
            notify,
        })
    }

    /// The arguments as the orchestrator passes them.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--run-id".into(),
            format!("{:016x}", self.run_id),
            "--wait".into(),
            self.wait.to_string(),
        ];
        if let Some(c) = self.core {
            v.push("--core".into());
            v.push(c.to_string());
        }
        if !self.notify {
            v.push("--no-notify".into());
        }
        v
    }
}

/// Read the job (JSON) from standard input.
pub fn read_job<T: serde::de::DeserializeOwned>() -> Result<T, String> {
    let mut s = String::new();
    std::io::stdin()
        .read_to_string(&mut s)
        .map_err(|e| format!("reading the job from stdin: {e}"))?;
    serde_json::from_str(&s).map_err(|e| format!("the job on stdin is not valid: {e}"))
}

/// Pin the calling thread (the whole single-threaded process) to `core`.
/// Cores are numbered as the machine has them online, whatever affinity
/// mask this process inherited.
pub fn pin_to_core(core: usize) -> Result<(), String> {
    // SAFETY: sysconf has no preconditions.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if online > 0 && core >= online as usize {
        return Err(format!(
            "core {core} does not exist (this machine has {online})"
        ));
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
        Ok(())
    } else {
        Err(format!("cannot pin to core {core}"))
    }
}

/// The calling thread's affinity mask, to restore later with [`set_affinity`].
pub fn affinity() -> libc::cpu_set_t {
    // SAFETY: sched_getaffinity fills the set we own.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set);
        set
    }
}

/// Restore an affinity mask saved with [`affinity`].
pub fn set_affinity(set: &libc::cpu_set_t) {
    // SAFETY: sched_setaffinity with a mask obtained from sched_getaffinity.
    unsafe {
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set);
    }
}

/// Ask the kernel to send SIGTERM when the parent dies, and remember the
/// parent so that [`Waiter`] can notice a re-parenting as well.
fn watch_parent() -> i32 {
    // SAFETY: prctl with PR_SET_PDEATHSIG and a valid signal number.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        libc::getppid()
    }
}

/// Everything a stage loop needs from the shell.
pub struct Stage {
    pub args: StageArgs,
    pub node: Node,
    parent: i32,
}

/// How often a waiting stage checks that the orchestrator is still there.
pub const PARENT_CHECK: Duration = Duration::from_millis(100);

/// Why a stage loop ended with an error.
#[derive(Debug)]
pub enum StageError {
    /// Transport failure.
    Transport(TransportError),
    /// The orchestrator is gone.
    Orphaned,
    /// SIGINT/SIGTERM.
    Terminated,
    /// Anything else, with context.
    Other(String),
}

impl std::fmt::Display for StageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StageError::Transport(e) => write!(f, "{e}"),
            StageError::Orphaned => write!(f, "the orchestrator is gone; exiting"),
            StageError::Terminated => write!(f, "terminated by signal"),
            StageError::Other(s) => write!(f, "{s}"),
        }
    }
}

impl From<TransportError> for StageError {
    fn from(e: TransportError) -> Self {
        match e {
            TransportError::Terminated { .. } => StageError::Terminated,
            e => StageError::Transport(e),
        }
    }
}

impl Stage {
    /// Open the output port of this stage, honouring `--no-notify`.
    pub fn outbox<T: WireMsg + ZeroCopySend>(
        &self,
    ) -> Result<crate::transport::Outbox<T>, StageError> {
        let mut o = self.node.outbox::<T>()?;
        o.set_notify(self.args.notify);
        Ok(o)
    }

    /// Parse the arguments, watch the parent, pin, create the node.
    pub fn start(name: &str) -> Result<Self, String> {
        let args = StageArgs::parse(std::env::args().skip(1))?;
        let parent = watch_parent();
        if let Some(c) = args.core {
            pin_to_core(c)?;
        }
        let node = Node::new(args.run_id, name).map_err(|e| e.to_string())?;
        Ok(Self { args, node, parent })
    }

    fn orphaned(&self) -> bool {
        // SAFETY: getppid has no preconditions.
        unsafe { libc::getppid() != self.parent }
    }

    /// Wait for the next sample of `inbox` for as long as it takes, checking
    /// every [`PARENT_CHECK`] that the orchestrator is alive. Refuses samples
    /// of another run or protocol.
    pub fn recv<T: WireMsg + ZeroCopySend>(&self, inbox: &Inbox<T>) -> Result<T, StageError> {
        loop {
            let deadline = Instant::now() + PARENT_CHECK;
            if let Some(v) = inbox.recv(self.args.wait, Some(deadline))? {
                v.header()
                    .check(self.args.run_id)
                    .map_err(|e| StageError::Other(format!("{}: {e}", inbox.name())))?;
                return Ok(v);
            }
            if self.orphaned() {
                return Err(StageError::Orphaned);
            }
        }
    }

    /// Wait at most `timeout` for a sample of `inbox`.
    pub fn recv_within<T: WireMsg + ZeroCopySend>(
        &self,
        inbox: &Inbox<T>,
        timeout: Duration,
    ) -> Result<Option<T>, StageError> {
        let v = inbox.recv(self.args.wait, Some(Instant::now() + timeout))?;
        if let Some(v) = &v {
            v.header()
                .check(self.args.run_id)
                .map_err(|e| StageError::Other(format!("{}: {e}", inbox.name())))?;
        }
        Ok(v)
    }
}

/// Run a stage: start the shell, run `body`, report. Exit codes: 0 for a
/// clean stop (STOP, SIGTERM), 1 for a failure, 2 for bad arguments or job.
pub fn main<F>(name: &str, body: F) -> ExitCode
where
    F: FnOnce(&Stage) -> Result<(), StageError>,
{
    let stage = match Stage::start(name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            return ExitCode::from(2);
        }
    };
    let r = body(&stage);
    drop(stage);
    if matches!(r, Err(StageError::Orphaned) | Err(StageError::Terminated)) {
        // The orchestrator is gone (or stopping us): remove what its dead
        // node left, so that nothing of the run outlives the last stage.
        crate::transport::cleanup_dead_nodes();
    }
    crate::transport::release_idle_domain();
    match r {
        Ok(()) | Err(StageError::Terminated) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            ExitCode::from(1)
        }
    }
}

/// `(pid, command line)` of every process, other than this one, whose
/// command line mentions `needle` (e.g. a run id: stages get it as `--run-id`).
pub fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let me = std::process::id();
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if pid == me {
                continue;
            }
            if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&c).replace('\0', " ");
                if cmd.contains(needle) {
                    v.push((pid, cmd));
                }
            }
        }
    }
    v
}

/// Nanoseconds elapsed since `start_ns` (a [`wire::monotonic_ns`] value).
#[inline]
pub fn since(start_ns: u64) -> u64 {
    wire::monotonic_ns().saturating_sub(start_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn args_round_trip() {
        let a = StageArgs {
            run_id: 0xabc,
            wait: WaitStrategy::Hybrid { spin_ns: 20_000 },
            core: Some(1),
            notify: false,
        };
        assert_eq!(StageArgs::parse(a.to_args()).expect("parse"), a);
        assert!(StageArgs::parse(vec!["--wait".into(), "block".into()]).is_err());
        assert!(StageArgs::parse(vec!["--bogus".into()]).is_err());
    }
}
