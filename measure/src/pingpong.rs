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

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;

use quad_flight::config::{Placement, Wait};
use quad_wire::host::{self, PinError};
use quad_wire::stage::{StageArgs, StageError};
use quad_wire::transport::{
    self, Inbox, Node, Outbox, RunServices, TransportError, WaitStrategy, WakeEvent,
};
use quad_wire::wire::{self, flags, who, CommandMsg, Header, RunLimits, TickMsg, WireMsg};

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

/// Where one side runs and how it waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Side {
    /// The core it is pinned to (`None`: where the scheduler puts it).
    pub core: Option<usize>,
    /// How it waits for its next sample.
    pub wait: WaitStrategy,
}

/// The two sides of a one-hop ping-pong and the event that wakes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sides {
    /// The sender.
    pub ping: Side,
    /// The relay.
    pub pong: Side,
    /// The wake-up event of both.
    pub event: WakeEvent,
}

impl Sides {
    /// A run's first hop: the orchestrator pings, the plant answers, placed
    /// and waiting as `placement` and `wait` say.
    pub fn first_hop(placement: &Placement, wait: &Wait, event: WakeEvent) -> Self {
        let side = |i: usize| Side {
            core: placement.cores[i],
            wait: wait.0[i],
        };
        Sides {
            ping: side(0),
            pong: side(1),
            event,
        }
    }
}

/// How long each side waits for the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Patience {
    /// The sender, for the relay's ports to attach.
    pub connect: Duration,
    /// The sender, for each answer.
    pub answer: Duration,
    /// A relay, for its next sample.
    pub relay: Duration,
}

/// A paced ping-pong: round `k` starts at the `k + 1`-th deadline after
/// the first round's start, waiting for it with the run's clock.
#[derive(Debug, Clone, Copy)]
pub struct Pace {
    /// The run's tick period [ns].
    pub period_ns: u64,
    /// How long before each deadline the run's clock spins instead of sleeping [ns].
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
        let inbox = node.inbox::<CommandMsg>()?;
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
        let inbox = node.inbox::<I>()?;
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

fn pin(core: Option<usize>) -> Result<(), PingError> {
    match core {
        Some(c) => host::pin_to_core(c).map_err(PingError::Pin),
        None => Ok(()),
    }
}

/// A one-hop ping-pong from this thread (placed and waiting as
/// `sides.ping` says already) to a relay thread, nodes `{name}-ping` and
/// `{name}-pong` on the services of a fresh run, gone when this returns.
pub fn in_thread<E: From<PingError>>(
    name: &str,
    sides: Sides,
    patience: Patience,
    (max_rounds, budget): (u64, Duration),
    each: impl FnMut(&Round) -> Result<(), E>,
) -> Result<Ran, E> {
    let run_id = transport::unique_run_id();
    let mut ping =
        Ping::open(run_id, &format!("{name}-ping"), sides.event).map_err(PingError::from)?;
    ping.set_notify(sides.pong.wait.needs_notify());
    let (pong, notify_back) = (sides.pong, sides.ping.wait.needs_notify());
    let relay_name = format!("{name}-pong");
    let relay = std::thread::Builder::new()
        .name(relay_name.clone())
        .spawn(move || -> Result<(), PingError> {
            pin(pong.core)?;
            let mut r = Relay::<TickMsg, CommandMsg>::open(
                run_id,
                &relay_name,
                sides.event,
                who::CONTROLLER,
            )?;
            r.set_notify(notify_back);
            r.serve(pong.wait, patience.relay)
        })
        .map_err(PingError::Spawn)?;
    let result = ping
        .connect(patience.connect)
        .map_err(E::from)
        .and_then(|()| {
            ping.rounds(
                &Plan::within(max_rounds, budget),
                sides.ping.wait,
                patience.answer,
                each,
            )
        });
    ping.stop();
    let served = relay.join().map_err(|_| PingError::Panicked)?;
    let ran = result?;
    served?;
    Ok(ran)
}

/// A one-hop ping-pong from this thread to a relay process started as
/// `relay` with a stage's arguments ([`StageArgs`], for [`pong_process`])
/// appended. This thread pins itself to `sides.ping.core` once the relay
/// is connected, and takes its affinity back before it returns.
pub fn in_process<E: From<PingError>>(
    mut relay: Command,
    sides: Sides,
    patience: Patience,
    (max_rounds, budget): (u64, Duration),
    each: impl FnMut(&Round) -> Result<(), E>,
) -> Result<Ran, E> {
    let run_id = transport::unique_run_id();
    let mut ping = Ping::open(run_id, "ping", sides.event).map_err(PingError::from)?;
    ping.set_notify(sides.pong.wait.needs_notify());
    let args = StageArgs {
        run_id,
        wait: sides.pong.wait,
        core: sides.pong.core,
        notify: sides.ping.wait.needs_notify(),
        rt_priority: None,
        mlock: false,
        event: sides.event,
    };
    let child = relay
        .args(args.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .map_err(PingError::Spawn)?;
    let mask = host::affinity();
    let result = ping
        .connect(patience.connect)
        .and_then(|()| pin(sides.ping.core))
        .map_err(E::from)
        .and_then(|()| {
            ping.rounds(
                &Plan::within(max_rounds, budget),
                sides.ping.wait,
                patience.answer,
                each,
            )
        });
    ping.stop();
    reap(child, Duration::from_secs(2));
    // Unpinned again for what this thread does next.
    host::set_affinity(&mask);
    result
}

/// Waits up to `grace` for `child` to end by itself, then kills it.
fn reap(mut child: Child, grace: Duration) {
    let until = Instant::now() + grace;
    while child.try_wait().ok().flatten().is_none() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The relay process of [`in_process`]: `args` are a stage's
/// ([`StageArgs`]); it pins itself, opens node `pong` and answers every
/// tick until the STOP, waiting at most `silent` for each.
pub fn pong_process(args: &[String], silent: Duration) -> Result<(), PingError> {
    let a = StageArgs::parse(args.iter().cloned()).map_err(PingError::Args)?;
    pin(a.core)?;
    let mut relay = Relay::<TickMsg, CommandMsg>::open(a.run_id, "pong", a.event, who::CONTROLLER)?;
    relay.set_notify(a.notify);
    relay.serve(a.wait, silent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_wire::wire::MeasurementMsg;

    #[test]
    fn a_plan_ends_at_its_count_its_time_or_after_its_minimum() {
        let now = Instant::now();
        let p = Plan::within(3, Duration::from_secs(60));
        assert!(p.more(0, now) && p.more(2, now));
        assert!(!p.more(3, now), "three rounds at most");
        let late = now + Duration::from_secs(61);
        assert!(!p.more(0, late), "the budget is spent");
        let p = Plan {
            max_rounds: u64::MAX,
            until: now,
            min_rounds: 10,
            hard_until: now + Duration::from_secs(1),
            pace: None,
        };
        assert!(p.more(9, now), "past `until`, short of the minimum");
        assert!(!p.more(10, now), "the minimum done");
        assert!(
            !p.more(0, now + Duration::from_secs(2)),
            "past `hard_until`"
        );
    }

    #[test]
    fn a_round_reads_its_hops_from_both_clocks() {
        let mut answer = Header::new(who::CONTROLLER, 1, 0, 0.0);
        answer.recv_ns = 1_500;
        answer.publish_ns = 1_700;
        let r = Round {
            k: 0,
            began: Instant::now(),
            sent_ns: 1_000,
            answer,
            back_ns: 2_000,
        };
        assert_eq!(r.hops(), [500, 300]);
        assert_eq!(r.round_ns(), 1_000);
        // Clocks that do not agree give 1 ns, never an underflow.
        answer.recv_ns = 900;
        let skewed = Round { answer, ..r };
        assert_eq!(skewed.hops()[0], 1);
    }

    fn patience() -> Patience {
        Patience {
            connect: Duration::from_secs(10),
            answer: Duration::from_secs(10),
            relay: Duration::from_secs(10),
        }
    }

    /// One relay on a thread answers every tick with a command of the same
    /// tick, stamped with its arrival.
    #[test]
    fn a_relay_thread_answers_every_tick() {
        let block = Side {
            core: None,
            wait: WaitStrategy::Block,
        };
        let sides = Sides {
            ping: block,
            pong: block,
            event: WakeEvent::Socket,
        };
        let mut ticks = Vec::new();
        let ran = in_thread(
            "pingpong-test",
            sides,
            patience(),
            (40, Duration::from_secs(60)),
            |r| {
                assert!(r.answer.recv_ns >= r.sent_ns && r.back_ns >= r.answer.publish_ns);
                assert_eq!(r.answer.stage, who::CONTROLLER);
                ticks.push(r.answer.tick);
                Ok::<(), PingError>(())
            },
        )
        .expect("ping-pong");
        assert_eq!(ran.rounds, 40);
        assert_eq!(ticks, (0..40).collect::<Vec<u64>>());
    }

    /// Two relays in a chain: the STOP goes round and comes back, and the
    /// relays end.
    #[test]
    fn the_stop_goes_round_a_chain_of_relays() {
        let run_id = transport::unique_run_id();
        let ping = Ping::open(run_id, "chain-test-ping", WakeEvent::Socket).expect("ping");
        let first = std::thread::spawn(move || {
            Relay::<TickMsg, MeasurementMsg>::open(
                run_id,
                "chain-test-a",
                WakeEvent::Socket,
                who::PLANT,
            )
            .expect("relay a")
            .serve(WaitStrategy::Block, Duration::from_secs(10))
        });
        let second = std::thread::spawn(move || {
            Relay::<MeasurementMsg, CommandMsg>::open(
                run_id,
                "chain-test-b",
                WakeEvent::Socket,
                who::CONTROLLER,
            )
            .expect("relay b")
            .serve(WaitStrategy::Block, Duration::from_secs(10))
        });
        // Each relay opens its input before its output: both ends attached
        // to the sender means the whole chain is.
        ping.connect(Duration::from_secs(10)).expect("connected");
        let ran = ping
            .rounds(
                &Plan::within(10, Duration::from_secs(60)),
                WaitStrategy::Block,
                Duration::from_secs(10),
                |r| {
                    assert_eq!(r.answer.tick, r.k);
                    Ok::<(), PingError>(())
                },
            )
            .expect("rounds");
        assert_eq!(ran.rounds, 10);
        ping.stop_and_drain(WaitStrategy::Block, Duration::from_secs(10))
            .expect("the STOP came back");
        first
            .join()
            .expect("relay a")
            .expect("relay a ended at the STOP");
        second
            .join()
            .expect("relay b")
            .expect("relay b ended at the STOP");
    }
}
