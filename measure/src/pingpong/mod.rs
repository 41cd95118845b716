//! The one raw ping-pong: a tick goes from the sender ([`Ping`]) round one
//! or more relays ([`Relay`]) and back, over the run's own kind of services
//! (the transport of `quad_wire`, the run's wake-up event and wait
//! strategies), nothing computing. A round is the transport's own cost.
//! Every raw figure of the project is measured on it:
//!
//! * [`in_thread`]: one relay on a thread of this process, the run's floor
//!   ([`crate::floor`]);
//! * [`in_process`]: one relay in a process of its own ([`pong_process`],
//!   `orchestrator pong`), the bench's raw hop ([`crate::bench`]) and
//!   `examples/pingpong.rs`;
//! * three relays, one thread each for the chain's stages, the calibration
//!   rounds of `placement = "auto"` (`shape::ring`).
//!
//! The sender publishes [`TickMsg`]s and takes [`CommandMsg`]s; a relay
//! answers each sample with the next type of the chain, stamped with its
//! arrival (`recv_ns`), and passes the STOP on before it ends. With one
//! relay a round is two one-way hops ([`Round::hops`]): the answer's
//! `recv_ns` minus the tick's `publish_ns`, and the sender's clock at the
//! answer's arrival minus the answer's `publish_ns` (CLOCK_MONOTONIC,
//! comparable across processes).

use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;

use quad_wire::host::{self, PinError};
use quad_wire::stage::StageError;
use quad_wire::transport::{
    Inbox, Node, Outbox, RunServices, TransportError, WaitStrategy, WakeEvent,
};
use quad_wire::wire::{self, flags, who, CommandMsg, Header, RunLimits, TickMsg, WireMsg};

mod one_hop;
pub use one_hop::{in_process, in_thread, pong_process, Patience, Side, Sides};

/// How often the sender looks whether its relay has connected.
const CONNECT_POLL: Duration = Duration::from_micros(200);

/// Why a ping-pong stopped. Each caller names the side in its own words.
#[derive(Debug, thiserror::Error)]
pub enum PingError {
    /// A node, service or port of either side (the error names it).
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The relay's ports were not attached within [`Patience::connect`].
    #[error("the relay did not connect")]
    Connect,
    /// No answer to the tick within [`Patience::answer`].
    #[error("no answer to tick {tick}")]
    Unanswered {
        /// The tick that went unanswered.
        tick: u64,
    },
    /// A relay heard nothing within [`Patience::relay`].
    #[error("the relay heard nothing")]
    Unheard,
    /// The STOP sent round did not come back.
    #[error("the STOP did not come back")]
    StopLost,
    /// A side could not pin itself to its core.
    #[error(transparent)]
    Pin(PinError),
    /// The relay's thread or process could not be started.
    #[error("cannot start the relay: {0}")]
    Spawn(#[source] std::io::Error),
    /// The relay's thread panicked.
    #[error("the relay panicked")]
    Panicked,
    /// The relay process's command line.
    #[error(transparent)]
    Args(StageError),
}

/// A paced ping-pong: round `k` starts at the `k + 1`-th deadline after
/// the first round's start, waiting for it with the run's clock.
#[derive(Debug, Clone, Copy)]
pub struct Pace {
    /// The run's tick period \[ns].
    pub period_ns: u64,
    /// How long before each deadline the run's clock spins instead of sleeping \[ns].
    pub spin_ns: u64,
    /// The clock the run waits with.
    pub clock: crate::RunClock,
}

/// How long a ping-pong goes on: round after round while fewer than
/// `max_rounds` are done and `until` has not passed, or while fewer than
/// `min_rounds` are done and `hard_until` has not passed.
#[derive(Debug, Clone, Copy)]
pub struct Plan {
    /// Rounds at most.
    pub max_rounds: u64,
    /// Rounds go on until then...
    pub until: Instant,
    /// ...and past it for this many rounds at least...
    pub min_rounds: u64,
    /// ...but never past this.
    pub hard_until: Instant,
    /// Rounds at a run's deadlines (`None`: back to back).
    pub pace: Option<Pace>,
}

impl Plan {
    /// Back to back, `max_rounds` or for `budget` from now, whichever ends first.
    pub fn within(max_rounds: u64, budget: Duration) -> Self {
        let until = Instant::now() + budget;
        Plan {
            max_rounds,
            until,
            min_rounds: 0,
            hard_until: until,
            pace: None,
        }
    }

    /// Whether round `k` (from 0) is to start at `now`.
    pub fn more(&self, k: u64, now: Instant) -> bool {
        k < self.max_rounds && (now < self.until || (k < self.min_rounds && now < self.hard_until))
    }
}

/// One round: what the sender stamped and what came back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Round {
    /// Its number, from 0.
    pub k: u64,
    /// When it was due to start (before a paced round's wait).
    pub began: Instant,
    /// The tick's `publish_ns` [ns, CLOCK_MONOTONIC].
    pub sent_ns: u64,
    /// The answer's header (`recv_ns`: when the last relay took its input).
    pub answer: Header,
    /// When the answer was taken [ns, CLOCK_MONOTONIC].
    pub back_ns: u64,
}

impl Round {
    /// The two one-way hops of a one-relay round [ns, at least 1]: there and back.
    pub fn hops(&self) -> [u64; 2] {
        [
            self.answer.recv_ns.saturating_sub(self.sent_ns).max(1),
            self.back_ns.saturating_sub(self.answer.publish_ns).max(1),
        ]
    }

    /// The whole round [ns, at least 1].
    pub fn round_ns(&self) -> u64 {
        self.back_ns.saturating_sub(self.sent_ns).max(1)
    }
}

/// What [`Ping::rounds`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ran {
    /// Rounds completed.
    pub rounds: u64,
    /// From the first round's start to the last one's end.
    pub took: Duration,
}

/// The sender's ports, on the services of a run it creates.
pub struct Ping {
    run_id: u64,
    out: Outbox<TickMsg>,
    inbox: Inbox<CommandMsg>,
    _services: RunServices,
    _node: Node,
}

impl Ping {
    /// Node `name` creates the services of run `run_id` (default limits)
    /// and opens its ports.
    pub fn open(run_id: u64, name: &str, event: WakeEvent) -> Result<Self, TransportError> {
        let node = Node::new(run_id, name, event)?;
        let services = node.create_services(&RunLimits::default())?;
        let out = node.outbox::<TickMsg>()?;
        let inbox = node.inbox::<CommandMsg>().open()?;
        Ok(Ping {
            run_id,
            out,
            inbox,
            _services: services,
            _node: node,
        })
    }

    /// Whether its ticks wake the relay (which then blocks). Default: on.
    pub fn set_notify(&mut self, on: bool) {
        self.out.set_notify(on);
    }

    /// Waits until the relay's ports are attached both ways, at most `within`.
    pub fn connect(&self, within: Duration) -> Result<(), PingError> {
        let by = Instant::now() + within;
        while self.inbox.publishers() < 1 || self.out.subscribers() < 1 {
            if Instant::now() > by {
                return Err(PingError::Connect);
            }
            std::thread::sleep(CONNECT_POLL);
        }
        Ok(())
    }

    fn tick(&self, k: u64) -> TickMsg {
        TickMsg {
            header: Header::new(who::ORCHESTRATOR, self.run_id, k, 0.0),
            ..Default::default()
        }
    }

    /// Rounds as `plan` says, waiting with `wait` for each answer (at most
    /// `answer`); `each` sees every round as it ends.
    pub fn rounds<E: From<PingError>>(
        &self,
        plan: &Plan,
        wait: WaitStrategy,
        answer: Duration,
        mut each: impl FnMut(&Round) -> Result<(), E>,
    ) -> Result<Ran, E> {
        let (started, start_ns) = (Instant::now(), wire::monotonic_ns());
        let mut k = 0;
        loop {
            let began = Instant::now();
            if !plan.more(k, began) {
                break;
            }
            if let Some(p) = &plan.pace {
                (p.clock.sleep_until)(start_ns + (k + 1) * p.period_ns, p.spin_ns);
            }
            let sent = self.out.send(self.tick(k)).map_err(PingError::from)?;
            let back = self
                .inbox
                .recv(wait, Some(Instant::now() + answer))
                .map_err(PingError::from)?
                .ok_or(PingError::Unanswered { tick: k })?;
            let back_ns = wire::monotonic_ns();
            each(&Round {
                k,
                began,
                sent_ns: sent.publish_ns,
                answer: back.header,
                back_ns,
            })?;
            k += 1;
        }
        Ok(Ran {
            rounds: k,
            took: started.elapsed(),
        })
    }

    /// Sends the STOP round (each relay passes it on and ends), without
    /// waiting for it.
    pub fn stop(&self) {
        let mut stop = self.tick(0);
        stop.header.flags = flags::STOP;
        let _ = self.out.send(stop);
    }

    /// Sends the STOP round and takes every answer until it is back (the
    /// relays are then ready for the next rounds).
    pub fn stop_and_drain(&self, wait: WaitStrategy, answer: Duration) -> Result<(), PingError> {
        let mut stop = self.tick(0);
        stop.header.flags = flags::STOP;
        self.out.send(stop)?;
        loop {
            let back = self
                .inbox
                .recv(wait, Some(Instant::now() + answer))?
                .ok_or(PingError::StopLost)?;
            if back.header.is_stop() {
                return Ok(());
            }
        }
    }
}

/// A relay's ports: takes `I`, answers with `O` as stage `stage`.
pub struct Relay<I: WireMsg + ZeroCopySend, O: WireMsg + ZeroCopySend> {
    out: Outbox<O>,
    inbox: Inbox<I>,
    stage: u32,
    _node: Node,
}

impl<I, O> Relay<I, O>
where
    I: WireMsg + ZeroCopySend,
    O: WireMsg + ZeroCopySend + Default,
{
    /// Node `name` opens the relay's ports on run `run_id`'s services.
    pub fn open(
        run_id: u64,
        name: &str,
        event: WakeEvent,
        stage: u32,
    ) -> Result<Self, TransportError> {
        let node = Node::new(run_id, name, event)?;
        let inbox = node.inbox::<I>().open()?;
        let out = node.outbox::<O>()?;
        Ok(Relay {
            out,
            inbox,
            stage,
            _node: node,
        })
    }

    /// Whether its answers wake the next side (which then blocks). Default: on.
    pub fn set_notify(&mut self, on: bool) {
        self.out.set_notify(on);
    }

    /// Answers every sample, waiting with `wait` (at most `silent` for
    /// each), until the STOP, which it passes on as well as it can.
    pub fn serve(&self, wait: WaitStrategy, silent: Duration) -> Result<(), PingError> {
        loop {
            let v = self
                .inbox
                .recv(wait, Some(Instant::now() + silent))?
                .ok_or(PingError::Unheard)?;
            let recv_ns = wire::monotonic_ns();
            let up = v.header();
            let mut o = O::default();
            let h = o.header_mut();
            *h = Header::answering(up, self.stage);
            h.recv_ns = recv_ns;
            h.forward_flags(up);
            let sent = self.out.send(o);
            if v.is_stop() {
                return Ok(());
            }
            sent?;
        }
    }
}

/// Pins the calling thread to `core`, if one is given.
fn pin(core: Option<usize>) -> Result<(), PingError> {
    match core {
        Some(c) => host::pin_to_core(c).map_err(PingError::Pin),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests;
