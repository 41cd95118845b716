//! The one-hop ping-pong between two sides (the orchestrator's and the
//! plant's, as a run places them): the relay on a thread of this process
//! ([`in_thread`]) or in a process of its own ([`in_process`], whose relay
//! runs [`pong_process`]).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use quad_flight::config::{Placement, Wait};
use quad_wire::host;
use quad_wire::stage::StageArgs;
use quad_wire::transport::{self, WaitStrategy, WakeEvent};
use quad_wire::wire::{who, CommandMsg, TickMsg};

use super::{pin, Ping, PingError, Plan, Ran, Relay, Round};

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

/// A one-hop ping-pong from this thread (placed where the run wants it
/// already: `sides.ping.core` is not used, only its wait) to a relay thread
/// that pins itself to `sides.pong.core`, nodes `{name}-ping` and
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
