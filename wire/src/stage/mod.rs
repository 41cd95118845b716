//! The process shell shared by the stage binaries (`plant`, `estimator`,
//! `controller`, and any external controller that speaks the protocol), and
//! [`serve`], the one loop that speaks the protocol for all of them.
//!
//! # The stage protocol (version [`crate::wire::PROTOCOL_VERSION`])
//!
//! A stage is started by the orchestrator as
//!
//! ```text
//! STAGE [OWN ARGS...] --run-id <16 hex digits> --wait block|spin|yield|hybrid[:us]
//!       [--core N] [--no-notify] [--rt-priority P] [--mlock] [--event socket|futex]
//!       [--protocol V]
//! ```
//!
//! (`OWN ARGS`: those of an external program's `--controller-cmd "PROGRAM
//! ARGS..."`; the stage options' names are reserved ([`WITH_VALUE`],
//! [`FLAGS`]), every other argument is the stage's own, see
//! [`Step::USER_ARGS`] and [`crate::controller::Job::args`]; a built-in
//! stage takes none.)
//!
//! (`--rt-priority` and `--mlock` only when the run asks for real-time
//! privileges: the stage makes itself SCHED_FIFO at `P` and locks its memory
//! when permitted, and runs on without them, silently, when not: the
//! orchestrator reads back what every process got and reports it.)
//!
//! with its job (a JSON document: the stage's validated config) on standard
//! input. A stage whose protocol version is not `V` exits at once with code
//! [`PROTOCOL_EXIT_BASE`]` + its version` and a message naming both versions
//! (the orchestrator reads the stage's version from that code, see
//! [`protocol_of_exit`]). It opens its ports on the run's services (see
//! [`crate::wire::service_name`]), then loops: take one input sample, step
//! its library, publish one output sample with the same tick, its
//! `recv_ns` and `compute_ns`. A sample flagged STOP or ERROR is forwarded
//! and ends the loop. The plant and the estimator need the command of tick
//! `k - 1` before they answer tick `k` ([`Step::command_needed`]). The stage
//! exits by itself when the orchestrator goes away (parent-death signal, and
//! a check of the parent every 100 ms).
//!
//! A controller must also honour the hot-swap routing: it publishes only for
//! estimates whose `Header::route` equals the `slot` of its job, and exits
//! when the route moves away from it. Started as the stand-by (job
//! `takeover_tick` set) it subscribes to the commands (to drain, and to take
//! over the previous command) and then to the estimates, both with
//! [`crate::transport::InboxBuilder::watcher`] queues, and stays silent
//! until routed to.
//!
//! [`serve`] does all of this; a stage binary implements [`Step`] for its
//! library and calls it. A controller has a shorter way:
//! [`crate::controller::serve`] over a [`crate::controller::Law`]
//! (`examples/rust-controller/` is a complete example, a template crate).

use std::io::Read;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use crate::host::{self, PinError};
use crate::transport::{Inbox, Node, Outbox, TransportError};
use crate::wire::{self, HeaderError, WireMsg};
use iceoryx2::prelude::ZeroCopySend;

mod args;
mod serve;

pub use args::{protocol_of_exit, split_args, StageArgs, FLAGS, PROTOCOL_EXIT_BASE, WITH_VALUE};
pub use serve::{serve, Fault, Role, Step};

/// Why a stage's job (JSON on stdin) was refused.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// Standard input could not be read.
    #[error("reading the job from stdin: {0}")]
    Read(#[source] std::io::Error),
    /// The job is not JSON, or not of the stage's job type.
    #[error("the job on stdin is not valid: {0}")]
    Parse(#[source] serde_json::Error),
    /// A value out of range, naming its field.
    #[error(transparent)]
    Invalid(#[from] quad_common::ConfigError),
    /// Refused by the stage's own checks (e.g. a user's controller).
    #[error("the job is refused: {0}")]
    Refused(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// Read the job (JSON) from standard input.
pub fn read_job<T: serde::de::DeserializeOwned>() -> Result<T, StageError> {
    let mut s = String::new();
    std::io::stdin()
        .read_to_string(&mut s)
        .map_err(JobError::Read)?;
    Ok(serde_json::from_str(&s).map_err(JobError::Parse)?)
}

/// Ask the kernel to send SIGTERM when the parent dies, and remember the
/// parent so that [`Stage::recv`] can notice a re-parenting as well.
fn watch_parent() -> i32 {
    // SAFETY: prctl with PR_SET_PDEATHSIG and a valid signal number.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        libc::getppid()
    }
}

/// Everything a stage loop needs from the shell.
pub struct Stage {
    /// The stage options the orchestrator passed.
    pub args: StageArgs,
    /// The stage's own arguments, in order: every argument that is not a
    /// stage option (empty unless the stage takes some, see [`Step::USER_ARGS`]).
    pub user_args: Vec<String>,
    /// This process's iceoryx2 node.
    pub node: Node,
    parent: i32,
}

/// How often a waiting stage checks that the orchestrator is still there.
pub const PARENT_CHECK: Duration = Duration::from_millis(100);

/// How long the command of tick `k - 1` may lag behind the input of tick `k`
/// (it is normally queued before the tick is even sent).
pub const COMMAND_WAIT: Duration = Duration::from_secs(2);

/// Why a stage ended with an error. [`StageError::exit_code`] is the only
/// place that turns it into the process's exit status.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// Bad command line (exit 2).
    #[error("{0}")]
    Args(String),
    /// The orchestrator speaks another protocol version (exit
    /// [`PROTOCOL_EXIT_BASE`]` + ours`).
    #[error("this stage speaks protocol v{ours}, the orchestrator v{theirs}")]
    Protocol {
        /// This stage's [`PROTOCOL_VERSION`](crate::wire::PROTOCOL_VERSION).
        ours: u32,
        /// The orchestrator's (`--protocol`).
        theirs: u32,
    },
    /// The job on stdin is unreadable or invalid (exit 2).
    #[error(transparent)]
    Job(#[from] JobError),
    /// Pinning to the requested core failed (exit 2).
    #[error(transparent)]
    Pin(#[from] PinError),
    /// Transport failure.
    #[error(transparent)]
    Transport(TransportError),
    /// A sample of another run or protocol version on `service`.
    #[error("{service}: {source}")]
    Malformed {
        /// The service the sample came on.
        service: String,
        /// What is wrong with its header.
        #[source]
        source: HeaderError,
    },
    /// An upstream stage flagged an error at `tick`; forwarded.
    #[error("upstream error at tick {tick}; stopping")]
    Upstream {
        /// The tick of the flagged sample.
        tick: u64,
    },
    /// The step failed (the message names the tick and the value).
    #[error("{0}")]
    Failed(String),
    /// The orchestrator is gone.
    #[error("the orchestrator is gone; exiting")]
    Orphaned,
    /// SIGINT/SIGTERM.
    #[error("terminated by signal")]
    Terminated,
}

impl StageError {
    /// Exit status of a stage that ended with this error: 2 for bad input,
    /// [`PROTOCOL_EXIT_BASE`]` + PROTOCOL_VERSION` for a protocol refusal,
    /// 0 for a termination request, 1 for any other failure.
    pub fn exit_code(&self) -> u8 {
        match self {
            StageError::Args(_) | StageError::Job(_) | StageError::Pin(_) => 2,
            StageError::Protocol { ours, .. } => {
                PROTOCOL_EXIT_BASE.saturating_add(u8::try_from(*ours).unwrap_or(u8::MAX))
            }
            StageError::Terminated => 0,
            _ => 1,
        }
    }
}

impl From<TransportError> for StageError {
    fn from(e: TransportError) -> Self {
        match e.is_termination() {
            true => StageError::Terminated,
            false => StageError::Transport(e),
        }
    }
}

impl Stage {
    /// Open the output port of this stage, honouring `--no-notify`.
    pub fn outbox<T: WireMsg + ZeroCopySend>(&self) -> Result<Outbox<T>, StageError> {
        let mut o = self.node.outbox::<T>()?;
        o.set_notify(self.args.notify);
        Ok(o)
    }

    /// Parse the arguments (with `user_args`, keeping the stage's own, see
    /// [`StageArgs::parse_with_user`]; without, refusing any), watch the
    /// parent, pin, take the real-time privileges asked for (refusals are
    /// not errors: the orchestrator reads back and reports what this process
    /// got), create the node.
    pub fn start(name: &str, user_args: bool) -> Result<Self, StageError> {
        let argv = std::env::args().skip(1);
        let (args, user_args) = match user_args {
            true => StageArgs::parse_with_user(argv)?,
            false => (StageArgs::parse(argv)?, Vec::new()),
        };
        let parent = watch_parent();
        if let Some(c) = args.core {
            host::pin_to_core(c)?;
        }
        let _refused = crate::rt::apply(args.rt_priority, args.mlock);
        if args.wait.is_ahead() {
            crate::rt::precise_timers();
        }
        let node = Node::new(args.run_id, name, args.event)?;
        Ok(Self {
            args,
            user_args,
            node,
            parent,
        })
    }

    fn orphaned(&self) -> bool {
        // SAFETY: getppid has no preconditions.
        unsafe { libc::getppid() != self.parent }
    }

    fn check<T: WireMsg + ZeroCopySend>(&self, inbox: &Inbox<T>, v: &T) -> Result<(), StageError> {
        v.header()
            .check(self.args.run_id)
            .map_err(|source| StageError::Malformed {
                service: inbox.name().to_string(),
                source,
            })
    }

    /// Wait for the next sample of `inbox` for as long as it takes, checking
    /// every [`PARENT_CHECK`] that the orchestrator is alive. Refuses samples
    /// of another run or protocol.
    pub fn recv<T: WireMsg + ZeroCopySend>(&self, inbox: &Inbox<T>) -> Result<T, StageError> {
        loop {
            let deadline = Instant::now() + PARENT_CHECK;
            if let Some(v) = inbox.recv(self.args.wait, Some(deadline))? {
                self.check(inbox, &v)?;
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
            self.check(inbox, v)?;
        }
        Ok(v)
    }
}

/// Run a stage: start the shell (`user_args`: keep the stage's own
/// arguments, see [`Stage::start`]), run `body`, report. The only place where
/// a stage's error becomes its exit code ([`StageError::exit_code`]).
///
/// A transport failure after a termination request (the orchestrator
/// stopping the run, e.g. because another stage refused to start) is the
/// termination's doing: it ends the stage like the request itself, silently.
pub fn main<F>(name: &str, user_args: bool, body: F) -> ExitCode
where
    F: FnOnce(&Stage) -> Result<(), StageError>,
{
    let stage = match Stage::start(name, user_args) {
        Ok(s) => s,
        Err(e) => {
            if !matches!(e, StageError::Terminated) {
                eprintln!("{name}: error: {e}");
            }
            return ExitCode::from(e.exit_code());
        }
    };
    let r = match body(&stage) {
        Err(StageError::Transport(_)) if stage.node.terminated() => Err(StageError::Terminated),
        r => r,
    };
    let orphaned = matches!(r, Err(StageError::Orphaned)) || stage.orphaned();
    drop(stage);
    if orphaned {
        // The orchestrator is gone (killed: we got SIGTERM by the parent-death
        // signal, or noticed it): it cannot clean up after the run, so the
        // last of its stages does. Otherwise the orchestrator, which outlives
        // its stages, does it at the end of the run.
        crate::transport::cleanup_dead_nodes();
        crate::transport::release_idle_domain();
    }
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !matches!(e, StageError::Terminated) {
                eprintln!("{name}: error: {e}");
            }
            ExitCode::from(e.exit_code())
        }
    }
}

/// Nanoseconds elapsed since `start_ns` (a [`wire::monotonic_ns`] value).
#[inline]
pub fn since(start_ns: u64) -> u64 {
    wire::monotonic_ns().saturating_sub(start_ns)
}
