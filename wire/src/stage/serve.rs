//! [`serve`], the one protocol loop of every stage, over a [`Step`].

use std::process::ExitCode;

use crate::transport::{Inbox, Outbox};
use crate::wire::{self, flags, CommandMsg, Header, WireMsg};
use iceoryx2::prelude::ZeroCopySend;

use super::{main, since, Stage, StageError, COMMAND_WAIT};

/// Why a step could not answer its input.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// Publish the output flagged ERROR with `code` (a [`wire::error_code`]),
    /// then end the stage with `what`.
    Flagged {
        /// The [`wire::error_code`] to flag.
        code: u32,
        /// The stage's message, naming the tick and the value.
        what: String,
    },
    /// End the stage with `what` without publishing: the failure is already
    /// visible to the orchestrator (e.g. an error command from the controller).
    Quiet(String),
}

impl Fault {
    /// [`Fault::Flagged`] with [`wire::error_code::MALFORMED`]: the input was malformed.
    pub fn malformed(what: impl Into<String>) -> Self {
        Fault::Flagged {
            code: wire::error_code::MALFORMED,
            what: what.into(),
        }
    }
    /// [`Fault::Flagged`] with [`wire::error_code::INTERNAL`]: any other failure.
    pub fn internal(what: impl Into<String>) -> Self {
        Fault::Flagged {
            code: wire::error_code::INTERNAL,
            what: what.into(),
        }
    }
    /// [`Fault::Flagged`] with [`wire::error_code::DIVERGED`]: the plant diverged.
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
    Controller {
        /// The hot-swap slot served (`Header::route`).
        slot: u32,
        /// Whether this is the stand-by that takes over.
        standby: bool,
    },
}

/// One stage's computation, as [`serve`] drives it. The implementations are
/// thin adapters over the stage libraries (no transport in them).
pub trait Step {
    /// Input sample (the stage's lockstep trigger).
    type In: WireMsg + ZeroCopySend;
    /// Output sample.
    type Out: WireMsg + ZeroCopySend + Default;
    /// Publishing stage, see [`wire::who`].
    const WHO: u32;
    /// Whether the stage takes arguments of its own ([`Stage::user_args`]);
    /// without (the default), an argument that is not a stage option is
    /// refused at start-up.
    const USER_ARGS: bool = false;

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
    main(name, S::USER_ARGS, |st| {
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
                let input = st.node.inbox::<S::In>().open()?;
                let commands = Some(st.node.inbox::<CommandMsg>().polled().open()?);
                let out = st.outbox::<S::Out>()?;
                Self {
                    input,
                    out,
                    commands,
                }
            }
            Role::Controller { standby, .. } => {
                let commands = match standby {
                    true => Some(st.node.inbox::<CommandMsg>().polled().watcher().open()?),
                    false => None,
                };
                let out = st.outbox::<S::Out>()?;
                let input = st.node.inbox::<S::In>();
                let input = match standby {
                    true => input.watcher().open()?,
                    false => input.open()?,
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
            compute_command(step, k, &cmd, out)?;
        }
    }
    compute(step, input, out)?;
    Ok(())
}

/// The stage's own computation of one input. Never inlined: `orchestrator
/// cost` counts a stage's compute as the instructions of this function and
/// [`compute_command`] under callgrind, by their symbol names.
#[inline(never)]
fn compute<S: Step>(step: &mut S, input: &S::In, out: &mut S::Out) -> Result<(), Fault> {
    step.step(input, out)
}

/// A command applied to the stage's state (the plant integrates it, the
/// estimator propagates with it); never inlined, as [`compute`].
#[inline(never)]
fn compute_command<S: Step>(
    step: &mut S,
    k: u64,
    cmd: &CommandMsg,
    out: &mut S::Out,
) -> Result<(), Fault> {
    step.apply_command(k, cmd, out)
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
