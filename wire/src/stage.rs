//! The process shell shared by the stage binaries (`plant`, `estimator`,
//! `controller`, and any external controller that speaks the protocol), and
//! [`serve`], the one loop that speaks the protocol for all of them.
//!
//! # The stage protocol (version [`crate::wire::PROTOCOL_VERSION`])
//!
//! A stage is started by the orchestrator as
//!
//! ```text
//! STAGE --run-id <16 hex digits> --wait block|spin|yield|hybrid[:us] [--core N] [--no-notify]
//!       [--rt-priority P] [--mlock] [--protocol V]
//! ```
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
//! `Node::inbox_*watcher` queues, and stays silent until routed to.
//!
//! [`serve`] does all of this; a stage binary implements [`Step`] for its
//! library and calls it. `tests/src/bin/pd_controller.rs` is a minimal
//! complete example of a user's controller.

use std::io::Read;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use crate::transport::{Inbox, Node, Outbox, TransportError, WaitStrategy};
use crate::wire::{self, flags, CommandMsg, Header, WireMsg, PROTOCOL_VERSION};
use iceoryx2::prelude::ZeroCopySend;

/// A stage of another protocol version exits with this code plus its version
/// (e.g. 162 for a v2 stage), so that the orchestrator can name both versions.
pub const PROTOCOL_EXIT_BASE: u8 = 160;

/// The protocol version a stage claims by its exit code (see [`PROTOCOL_EXIT_BASE`]),
/// if the code is one of a protocol refusal.
pub fn protocol_of_exit(code: i32) -> Option<u32> {
    let base = i32::from(PROTOCOL_EXIT_BASE);
    (base < code && code <= 255).then(|| (code - base) as u32)
}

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
    /// SCHED_FIFO priority to take, when permitted (see [`crate::rt`]).
    pub rt_priority: Option<u32>,
    /// Lock this process's memory, when permitted.
    pub mlock: bool,
}

impl StageArgs {
    /// Parse `--run-id HEX --wait S [--core N] [--no-notify] [--protocol V]` from
    /// `args` (without the program name). `--protocol` other than this
    /// process's [`PROTOCOL_VERSION`] is refused with [`StageError::Protocol`];
    /// anything else that is wrong with [`StageError::Args`].
    pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<Self, StageError> {
        Self::parse_inner(args).map_err(|e| match e {
            ArgsOrProtocol::Args(s) => StageError::Args(s),
            ArgsOrProtocol::Protocol(theirs) => StageError::Protocol {
                ours: PROTOCOL_VERSION,
                theirs,
            },
        })
    }

    fn parse_inner<I: IntoIterator<Item = String>>(args: I) -> Result<Self, ArgsOrProtocol> {
        let mut run_id = None;
        let mut wait = WaitStrategy::Block;
        let mut core = None;
        let mut notify = true;
        let mut rt_priority = None;
        let mut mlock = false;
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut val = |name: &str| {
                it.next()
                    .ok_or_else(|| ArgsOrProtocol::Args(format!("{name} needs a value")))
            };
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
                "--rt-priority" => {
                    let v = val("--rt-priority")?;
                    let p: u32 = v.parse().map_err(|e| format!("--rt-priority {v}: {e}"))?;
                    if !(1..=99).contains(&p) {
                        return Err(
                            format!("--rt-priority {v}: a SCHED_FIFO priority is 1..=99").into(),
                        );
                    }
                    rt_priority = Some(p);
                }
                "--mlock" => mlock = true,
                "--protocol" => {
                    let v = val("--protocol")?;
                    let theirs: u32 = v.parse().map_err(|e| format!("--protocol {v}: {e}"))?;
                    if theirs != PROTOCOL_VERSION {
                        return Err(ArgsOrProtocol::Protocol(theirs));
                    }
                }
                other => return Err(format!("unknown argument `{other}`").into()),
            }
        }
        Ok(Self {
            run_id: run_id.ok_or_else(|| "--run-id is required".to_string())?,
            wait,
            core,
            notify,
            rt_priority,
            mlock,
        })
    }

    /// The arguments as the orchestrator passes them (with `--protocol` of
    /// this process's [`PROTOCOL_VERSION`], so that a stage of another version
    /// refuses at once).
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
        if let Some(p) = self.rt_priority {
            v.push("--rt-priority".into());
            v.push(p.to_string());
        }
        if self.mlock {
            v.push("--mlock".into());
        }
        v.push("--protocol".into());
        v.push(PROTOCOL_VERSION.to_string());
        v
    }
}

/// Why [`StageArgs::parse_inner`] refused.
enum ArgsOrProtocol {
    Args(String),
    Protocol(u32),
}

impl From<String> for ArgsOrProtocol {
    fn from(s: String) -> Self {
        ArgsOrProtocol::Args(s)
    }
}

/// Read the job (JSON) from standard input.
pub fn read_job<T: serde::de::DeserializeOwned>() -> Result<T, StageError> {
    let mut s = String::new();
    std::io::stdin()
        .read_to_string(&mut s)
        .map_err(|e| StageError::Job(format!("reading the job from stdin: {e}")))?;
    serde_json::from_str(&s)
        .map_err(|e| StageError::Job(format!("the job on stdin is not valid: {e}")))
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
    Protocol { ours: u32, theirs: u32 },
    /// The job on stdin is unreadable or invalid (exit 2).
    #[error("{0}")]
    Job(String),
    /// Pinning to the requested core failed (exit 2).
    #[error("{0}")]
    Pin(String),
    /// Transport failure.
    #[error(transparent)]
    Transport(TransportError),
    /// A sample of another run or protocol version on `service`.
    #[error("{service}: {what}")]
    Malformed { service: String, what: String },
    /// An upstream stage flagged an error at `tick`; forwarded.
    #[error("upstream error at tick {tick}; stopping")]
    Upstream { tick: u64 },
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
        match e {
            TransportError::Terminated { .. } => StageError::Terminated,
            e => StageError::Transport(e),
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

    /// Parse the arguments, watch the parent, pin, take the real-time
    /// privileges asked for (refusals are not errors: the orchestrator reads
    /// back and reports what this process got), create the node.
    pub fn start(name: &str) -> Result<Self, StageError> {
        let args = StageArgs::parse(std::env::args().skip(1))?;
        let parent = watch_parent();
        if let Some(c) = args.core {
            pin_to_core(c).map_err(StageError::Pin)?;
        }
        let _refused = crate::rt::apply(args.rt_priority, args.mlock);
        let node = Node::new(args.run_id, name)?;
        Ok(Self { args, node, parent })
    }

    fn orphaned(&self) -> bool {
        // SAFETY: getppid has no preconditions.
        unsafe { libc::getppid() != self.parent }
    }

    fn check<T: WireMsg + ZeroCopySend>(&self, inbox: &Inbox<T>, v: &T) -> Result<(), StageError> {
        v.header()
            .check(self.args.run_id)
            .map_err(|what| StageError::Malformed {
                service: inbox.name().to_string(),
                what,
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

/// Run a stage: start the shell, run `body`, report. The only place where
/// a stage's error becomes its exit code ([`StageError::exit_code`]).
pub fn main<F>(name: &str, body: F) -> ExitCode
where
    F: FnOnce(&Stage) -> Result<(), StageError>,
{
    let stage = match Stage::start(name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            return ExitCode::from(e.exit_code());
        }
    };
    let r = body(&stage);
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

/// Why a step could not answer its input.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// Publish the output flagged ERROR with `code` (a [`wire::error_code`]),
    /// then end the stage with `what`.
    Flagged { code: u32, what: String },
    /// End the stage with `what` without publishing: the failure is already
    /// visible to the orchestrator (e.g. an error command from the controller).
    Quiet(String),
}

impl Fault {
    pub fn malformed(what: impl Into<String>) -> Self {
        Fault::Flagged {
            code: wire::error_code::MALFORMED,
            what: what.into(),
        }
    }
    pub fn internal(what: impl Into<String>) -> Self {
        Fault::Flagged {
            code: wire::error_code::INTERNAL,
            what: what.into(),
        }
    }
    pub fn diverged(what: impl Into<String>) -> Self {
        Fault::Flagged {
            code: wire::error_code::DIVERGED,
            what: what.into(),
        }
    }
}

/// Where a stage sits in the run: which ports [`serve`] opens and how it
/// routes the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Plant or estimator, in the lockstep chain. Opens its input (woken by a
    /// listener), the commands (polled: they are queued before they are
    /// looked for, see [`Step::command_needed`]) and then its output.
    Chain,
    /// A controller in hot-swap slot `slot`: answers only inputs routed to it
    /// and exits when the route moves away. As the stand-by it first
    /// subscribes to the commands (deep queue, drained every tick, the last
    /// one handed to [`Step::take_over`] on the first routed tick), then opens
    /// its output, then subscribes to its input with a deep queue.
    Controller { slot: u32, standby: bool },
}

/// One stage's computation, as [`serve`] drives it. The implementations are
/// thin adapters over the stage libraries (no transport in them).
pub trait Step {
    /// Input sample (the stage's lockstep trigger).
    type In: WireMsg + ZeroCopySend;
    /// Output sample.
    type Out: WireMsg + ZeroCopySend + Default;
    /// Publishing stage, see [`wire::stage`].
    const WHO: u32;

    /// Ports and routing of this stage.
    fn role(&self) -> Role;

    /// The tick of a command this stage still needs before it can answer an
    /// input of tick `k` (plant: each tick it has not integrated yet;
    /// estimator: `k - 1` once it holds a correction). [`serve`] waits for
    /// it (at most [`COMMAND_WAIT`]), checks it and hands it to
    /// [`Step::apply_command`], for as long as this returns `Some`.
    fn command_needed(&self, _k: u64) -> Option<u64> {
        None
    }

    /// Use the (finite, error-free) command of the tick returned by
    /// [`Step::command_needed`], on the way to answering tick `k`. `out` is
    /// published (flagged) if this fails.
    fn apply_command(
        &mut self,
        _k: u64,
        _cmd: &CommandMsg,
        _out: &mut Self::Out,
    ) -> Result<(), Fault> {
        Ok(())
    }

    /// A stand-by controller's first routed tick `k`: take over from the
    /// last command of the controller being replaced (`None` if none was seen).
    fn take_over(&mut self, _k: u64, _last_seen: Option<&CommandMsg>) -> Result<(), Fault> {
        Ok(())
    }

    /// Answer `input` (header of `out` already set: tick, route, `recv_ns`);
    /// write the payload of `out`.
    fn step(&mut self, input: &Self::In, out: &mut Self::Out) -> Result<(), Fault>;
}

/// Run the stage `name`: the shell ([`main`]), then `build` its step (read
/// and validate the job), then the protocol loop. This is what a stage
/// binary's `main` returns.
pub fn serve<S: Step>(name: &str, build: impl FnOnce(&Stage) -> Result<S, StageError>) -> ExitCode {
    main(name, |st| {
        let mut step = build(st)?;
        serve_loop(st, &mut step)
    })
}

/// The ports [`serve`] opens for a [`Role`].
struct Ports<S: Step> {
    input: Inbox<S::In>,
    out: Outbox<S::Out>,
    /// Chain: the commands, waited for. Stand-by controller: the active
    /// controller's commands, drained every tick.
    commands: Option<Inbox<CommandMsg>>,
}

impl<S: Step> Ports<S> {
    /// Open in the order the orchestrator's connection check relies on (see [`Role`]).
    fn open(st: &Stage, role: Role) -> Result<Self, StageError> {
        Ok(match role {
            Role::Chain => {
                let input = st.node.inbox::<S::In>()?;
                let commands = Some(st.node.inbox_polled::<CommandMsg>()?);
                let out = st.outbox::<S::Out>()?;
                Self {
                    input,
                    out,
                    commands,
                }
            }
            Role::Controller { standby, .. } => {
                let commands = match standby {
                    true => Some(st.node.inbox_polled_watcher::<CommandMsg>()?),
                    false => None,
                };
                let out = st.outbox::<S::Out>()?;
                let input = match standby {
                    true => st.node.inbox_watcher::<S::In>()?,
                    false => st.node.inbox::<S::In>()?,
                };
                Self {
                    input,
                    out,
                    commands,
                }
            }
        })
    }
}

/// How one tick ended when it did not publish normally.
enum Stop {
    Fault(Fault),
    Stage(StageError),
}

impl From<Fault> for Stop {
    fn from(f: Fault) -> Self {
        Stop::Fault(f)
    }
}

impl From<StageError> for Stop {
    fn from(e: StageError) -> Self {
        Stop::Stage(e)
    }
}

/// The protocol loop (see the module doc): receive, route, forward
/// STOP/ERROR, wait for earlier commands, step, publish with `recv_ns` and
/// `compute_ns`; a [`Fault`] is published as a flagged sample.
fn serve_loop<S: Step>(st: &Stage, step: &mut S) -> Result<(), StageError> {
    let role = step.role();
    let ports = Ports::<S>::open(st, role)?;
    let mut active = !matches!(role, Role::Controller { standby: true, .. });
    let mut last_seen: Option<CommandMsg> = None;
    loop {
        let input = st.recv(&ports.input)?;
        let recv_ns = wire::monotonic_ns();
        let up = *input.header();
        let k = up.tick;
        if let Role::Controller { slot, .. } = role {
            if let Some(watch) = &ports.commands {
                // Drain every tick so the active controller's sends never overflow our queue.
                while let Some(c) = watch.try_recv()? {
                    last_seen = Some(c);
                }
            }
            if up.route != slot {
                if active || up.is_stop() || up.is_error() {
                    // Swapped out (the orchestrator routes this tick elsewhere), or the run ends.
                    return Ok(());
                }
                continue;
            }
        }
        let mut out = S::Out::default();
        *out.header_mut() = Header::answering(&up, S::WHO);
        out.header_mut().recv_ns = recv_ns;
        if up.is_error() || input.is_stop() {
            out.header_mut().forward_flags(&up);
            if !up.is_error() {
                out.header_mut().flags |= flags::STOP;
            }
            ports.out.send(out)?;
            return match up.is_error() {
                true => Err(StageError::Upstream { tick: k }),
                false => Ok(()),
            };
        }
        let r = answer(
            st,
            step,
            &ports,
            &input,
            &mut out,
            &mut active,
            last_seen.as_ref(),
        );
        match r {
            Ok(()) => {
                out.header_mut().compute_ns = since(recv_ns);
                ports.out.send(out)?;
            }
            Err(Stop::Fault(Fault::Flagged { code, what })) => {
                out.header_mut().set_error(S::WHO, code);
                let _ = ports.out.send(out);
                return Err(StageError::Failed(what));
            }
            Err(Stop::Fault(Fault::Quiet(what))) => return Err(StageError::Failed(what)),
            Err(Stop::Stage(e)) => return Err(e),
        }
    }
}

/// One routed, unflagged input: take over (stand-by), bring the stage up to
/// tick `k` with the earlier commands, step.
fn answer<S: Step>(
    st: &Stage,
    step: &mut S,
    ports: &Ports<S>,
    input: &S::In,
    out: &mut S::Out,
    active: &mut bool,
    last_seen: Option<&CommandMsg>,
) -> Result<(), Stop> {
    let k = input.header().tick;
    if !*active {
        step.take_over(k, last_seen)?;
        *active = true;
    }
    if let (Role::Chain, Some(commands)) = (step.role(), &ports.commands) {
        while let Some(want) = step.command_needed(k) {
            let cmd = wait_command(st, commands, want)?;
            step.apply_command(k, &cmd, out)?;
        }
    }
    step.step(input, out)?;
    Ok(())
}

/// The command of tick `want` (the one wait for the command of tick `k - 1`
/// of the whole pipeline): skips commands of earlier ticks (a controller
/// being swapped out), refuses later ticks, error commands and non-finite inputs.
fn wait_command(st: &Stage, commands: &Inbox<CommandMsg>, want: u64) -> Result<CommandMsg, Stop> {
    let cmd = loop {
        match st.recv_within(commands, COMMAND_WAIT)? {
            Some(c) if c.header.tick < want => continue,
            Some(c) if c.header.tick == want => break c,
            Some(c) => {
                return Err(Fault::internal(format!(
                    "expected the command of tick {want}, got tick {}",
                    c.header.tick
                ))
                .into())
            }
            None => {
                return Err(Fault::internal(format!(
                    "no command for tick {want} within {COMMAND_WAIT:?}"
                ))
                .into())
            }
        }
    };
    if cmd.header.is_error() {
        // The controller failed: the orchestrator sees that on the command itself.
        return Err(Fault::Quiet(format!(
            "controller reported an error at tick {want}; stopping"
        ))
        .into());
    }
    if !quad_common::all_finite(&cmd.u) {
        return Err(Fault::malformed(format!(
            "command of tick {want} has non-finite inputs {:?}",
            cmd.u
        ))
        .into());
    }
    Ok(cmd)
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
            rt_priority: Some(50),
            mlock: true,
        };
        assert_eq!(StageArgs::parse(a.to_args()).expect("parse"), a);
        assert!(matches!(
            StageArgs::parse(vec!["--wait".into(), "block".into()]),
            Err(StageError::Args(_))
        ));
        assert!(matches!(
            StageArgs::parse(vec!["--bogus".into()]),
            Err(StageError::Args(_))
        ));
        let mut bad = a.to_args();
        let i = bad
            .iter()
            .position(|s| s == "--rt-priority")
            .expect("passed")
            + 1;
        bad[i] = "0".into();
        assert!(matches!(StageArgs::parse(bad), Err(StageError::Args(m)) if m.contains("1..=99")));
    }

    #[test]
    fn another_protocol_is_refused_with_its_exit_code() {
        let mut args = StageArgs {
            run_id: 1,
            wait: WaitStrategy::Block,
            core: None,
            notify: true,
            rt_priority: None,
            mlock: false,
        }
        .to_args();
        let n = args.len();
        assert_eq!(
            args[n - 2..],
            ["--protocol".to_string(), PROTOCOL_VERSION.to_string()]
        );
        args[n - 1] = (PROTOCOL_VERSION + 1).to_string();
        let e = StageArgs::parse(args).expect_err("must refuse");
        assert!(
            matches!(e, StageError::Protocol { ours, theirs } if ours == PROTOCOL_VERSION && theirs == PROTOCOL_VERSION + 1),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains(&format!("v{PROTOCOL_VERSION}")), "{text}");
        assert!(
            text.contains(&format!("v{}", PROTOCOL_VERSION + 1)),
            "{text}"
        );
        assert_eq!(
            protocol_of_exit(i32::from(e.exit_code())),
            Some(PROTOCOL_VERSION)
        );
        assert_eq!(protocol_of_exit(1), None);
        assert_eq!(protocol_of_exit(101), None);
    }
}
