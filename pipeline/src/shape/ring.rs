//! Measuring the candidate shapes: a token goes round the chain's four roles
//! (orchestrator -> plant -> estimator -> controller -> orchestrator) over
//! the run's own kind of services, each role a thread pinned where the
//! candidate puts its process, waiting with its strategy, woken by the run's
//! event, computing nothing. A round is the chain's raw cost (four hops; a
//! lockstep tick is this plus the stages' computes). Threads, not
//! processes: nothing is spawned, and the machine's scheduler treats them
//! the same (`sched_yield` hands the core round-robin among all of them).
//!
//! The services and the four threads are set up once and serve every
//! candidate in turn (each re-pins itself and takes the candidate's wait):
//! creating iceoryx2 services is what takes milliseconds, not the rounds.

use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;

use quad_wire::transport::{self, Inbox, Node, Outbox, TransportError, WaitStrategy, WakeEvent};
use quad_wire::wire::{
    self, who, CommandMsg, EstimateMsg, Header, MeasurementMsg, RunLimits, TickMsg, WireMsg,
};

use super::{Candidate, Figures, Measured};

/// Rounds discarded before measuring (first wake-ups, page faults).
const WARM_UP_ROUNDS: u64 = 32;
/// Rounds measured at least, past a candidate's share of the budget but not
/// past twice that share (a round takes microseconds; on a core shared with
/// programs that never sleep a yielding round took milliseconds, and 288 of
/// them for each of four candidates took 10-13 s).
const MIN_ROUNDS: u64 = 256;
/// How far past its share a candidate may go for its `MIN_ROUNDS`, in shares.
const OVERRUN_SHARES: u32 = 1;
/// How long a role waits for its next sample or order before it gives up [s].
const SILENT: Duration = Duration::from_secs(2);
/// The tick number of the token that ends a candidate's rounds.
const END: u64 = u64::MAX;

/// Why a candidate could not be measured.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RingError {
    #[error("{0}")]
    Transport(String),
    #[error("cannot pin a ring thread: {0}")]
    Pin(String),
    #[error("a ring thread {0}")]
    Thread(&'static str),
}

impl From<TransportError> for RingError {
    fn from(e: TransportError) -> Self {
        RingError::Transport(e.to_string())
    }
}

/// Every candidate measured in turn on one ring, `budget` in all (set-up
/// included), each candidate an equal share of what is left.
pub fn measure_all(
    cands: &[Candidate],
    event: WakeEvent,
    budget: Duration,
    pace: Option<Pace>,
) -> Vec<Measured> {
    let started = Instant::now();
    let mut ring = Ring::start(event);
    let mut out = Vec::with_capacity(cands.len());
    for (i, &candidate) in cands.iter().enumerate() {
        let left = budget.saturating_sub(started.elapsed());
        let each = left / (cands.len() - i) as u32;
        let figures = match &mut ring {
            Ok(r) => r.measure(candidate, each, pace),
            Err(e) => Err(e.clone()),
        };
        if figures.is_err() {
            // A broken ring (a thread gave up) is rebuilt for the next candidate.
            ring = Ring::start(event);
        }
        out.push(Measured {
            candidate,
            figures: figures.map_err(|e| e.to_string()),
        });
    }
    out
}

/// A real-time run's pacing, which its candidates are measured at: the head
/// starts round `k` at the `k`-th deadline, waiting as the run's clock does,
/// so that each role sleeps between rounds as the run's processes do (an
/// idle core is halted on a VM, and waking it is what a real-time hop costs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pace {
    /// The run's tick period [ns].
    pub period_ns: u64,
    /// How long before each deadline the run's clock spins instead of sleeping [ns].
    pub spin_ns: u64,
}

/// What a role is told for one candidate.
#[derive(Debug, Clone, Copy)]
struct Order {
    core: Option<usize>,
    wait: WaitStrategy,
    /// Whether its sends wake the next role (which blocks).
    notify: bool,
    /// The head only: measure until then (and at least `MIN_ROUNDS`)...
    until: Instant,
    /// ...but never past this.
    hard_until: Instant,
    /// Rounds count once `WARM_UP_ROUNDS` are done or this has passed.
    warm_until: Instant,
    /// The head only: rounds at the run's deadlines, or back to back.
    pace: Option<Pace>,
}

/// One role's thread, its orders and its answers (a relay answers `None`
/// once set for an order; the head answers with the figures).
struct Role {
    orders: Sender<Order>,
    answers: Receiver<Result<Option<Figures>, RingError>>,
    thread: JoinHandle<()>,
}

impl Role {
    fn spawn<F>(name: &str, body: F) -> Result<Self, RingError>
    where
        F: FnOnce(Receiver<Order>, &Sender<Result<Option<Figures>, RingError>>) + Send + 'static,
    {
        let (orders, order_rx) = mpsc::channel();
        let (answer_tx, answers) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || body(order_rx, &answer_tx))
            .map_err(|_| RingError::Thread("cannot start"))?;
        Ok(Role {
            orders,
            answers,
            thread,
        })
    }

    fn answer(&self) -> Result<Option<Figures>, RingError> {
        self.answers
            .recv_timeout(SILENT)
            .unwrap_or(Err(RingError::Thread("did not answer")))
    }
}

/// The four roles on one run's services. Dropping it ends the threads.
struct Ring {
    /// Orchestrator, plant, estimator, controller.
    roles: Vec<Role>,
}

impl Ring {
    /// Creates the services (the head) and opens every role's ports.
    fn start(event: WakeEvent) -> Result<Self, RingError> {
        let run_id = transport::unique_run_id();
        let head = Role::spawn("auto-orchestrator", move |o, a| {
            head(run_id, event, o, a);
        })?;
        head.answer()?;
        let mut roles = vec![head];
        roles.push(Role::spawn("auto-plant", move |o, a| {
            relay::<TickMsg, MeasurementMsg>(run_id, "auto-plant", event, o, a);
        })?);
        roles.push(Role::spawn("auto-estimator", move |o, a| {
            relay::<MeasurementMsg, EstimateMsg>(run_id, "auto-estimator", event, o, a);
        })?);
        roles.push(Role::spawn("auto-controller", move |o, a| {
            relay::<EstimateMsg, CommandMsg>(run_id, "auto-controller", event, o, a);
        })?);
        for r in &roles[1..] {
            r.answer()?;
        }
        Ok(Ring { roles })
    }

    /// One candidate's rounds for about `budget`: the relays are set first,
    /// then the head goes round.
    fn measure(
        &mut self,
        c: Candidate,
        budget: Duration,
        pace: Option<Pace>,
    ) -> Result<Figures, RingError> {
        let until = Instant::now() + budget;
        // Paced rounds take a period each: `MIN_ROUNDS` would take most of
        // the budget, so a paced candidate keeps to its share.
        let hard_until = match pace {
            Some(_) => until,
            None => until + budget * OVERRUN_SHARES,
        };
        let warm_until = Instant::now() + budget / 4;
        let waits = c.wait.0;
        let order = |i: usize| Order {
            core: c.placement.cores[i],
            wait: waits[i],
            notify: waits[(i + 1) % 4].needs_notify(),
            until,
            hard_until,
            warm_until,
            pace,
        };
        for i in (0..4).rev() {
            let role = &self.roles[i];
            role.orders
                .send(order(i))
                .map_err(|_| RingError::Thread("hung up"))?;
            if i > 0 {
                role.answer()?;
            }
        }
        self.roles[0]
            .answer()?
            .ok_or(RingError::Thread("measured nothing"))
    }
}

impl Drop for Ring {
    fn drop(&mut self) {
        // Closing the order channels ends each thread's loop.
        for r in std::mem::take(&mut self.roles) {
            drop(r.orders);
            let _ = r.thread.join();
        }
    }
}

/// Tells the coordinator whether a role's set-up worked; its ports if so.
fn announce<T>(
    set_up: Result<T, RingError>,
    answers: &Sender<Result<Option<Figures>, RingError>>,
) -> Option<T> {
    let answer = set_up.as_ref().map(|_| None).map_err(Clone::clone);
    let _ = answers.send(answer);
    set_up.ok()
}

fn pin(core: Option<usize>) -> Result<(), RingError> {
    match core {
        Some(c) => quad_wire::host::pin_to_core(c).map_err(|e| RingError::Pin(e.to_string())),
        None => Ok(()),
    }
}

/// The orchestrator's role: create the services, then for each order send a
/// tick and wait for its command, round after round, then the END token.
fn head(
    run_id: u64,
    event: WakeEvent,
    orders: Receiver<Order>,
    answers: &Sender<Result<Option<Figures>, RingError>>,
) {
    let set_up = || -> Result<_, RingError> {
        let node = Node::new(run_id, "auto-orchestrator", event)?;
        let services = node.create_services(&RunLimits::default())?;
        let out = node.outbox::<TickMsg>()?;
        let inbox = node.inbox::<CommandMsg>().open()?;
        Ok((node, services, out, inbox))
    };
    let Some((_node, _services, mut out, inbox)) = announce(set_up(), answers) else {
        return;
    };
    while let Ok(o) = orders.recv() {
        let r = pin(o.core).and_then(|()| {
            out.set_notify(o.notify);
            rounds(run_id, &out, &inbox, o)
        });
        if answers.send(r.map(Some)).is_err() {
            return;
        }
    }
}

/// The head's rounds for one order, closed by the END token coming back.
fn rounds(
    run_id: u64,
    out: &Outbox<TickMsg>,
    inbox: &Inbox<CommandMsg>,
    o: Order,
) -> Result<Figures, RingError> {
    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .map_err(|_| RingError::Thread("histogram"))?;
    let tick = |k: u64| TickMsg {
        header: Header::new(who::ORCHESTRATOR, run_id, k, 0.0),
        ..Default::default()
    };
    let mut k = 0;
    let start_ns = wire::monotonic_ns();
    let mut gaps = quad_latency::stall::CoreGaps::new(u64::MAX / 2);
    loop {
        let now = Instant::now();
        let more = now < o.until || (k < WARM_UP_ROUNDS + MIN_ROUNDS && now < o.hard_until);
        if !more {
            break;
        }
        if let Some(p) = o.pace {
            let due = start_ns + (k + 1) * p.period_ns;
            crate::clock::sleep_until(due, p.spin_ns, &mut gaps);
        }
        let sent = out.send(tick(k))?;
        inbox
            .recv(o.wait, Some(Instant::now() + SILENT))?
            .ok_or(RingError::Thread("went silent"))?;
        if k >= WARM_UP_ROUNDS || now >= o.warm_until {
            let round_ns = wire::monotonic_ns().saturating_sub(sent.publish_ns).max(1);
            h.record(round_ns)
                .map_err(|_| RingError::Thread("took a round over the histogram's 60 s"))?;
        }
        k += 1;
    }
    out.send(tick(END))?;
    loop {
        let back = inbox
            .recv(o.wait, Some(Instant::now() + SILENT))?
            .ok_or(RingError::Thread("lost the end token"))?;
        if back.header.tick == END {
            break;
        }
    }
    if h.is_empty() {
        return Err(RingError::Thread(
            "measured no round past the warm-up in its time",
        ));
    }
    Ok(Figures {
        // Rounds follow one another without a gap (or paced: then this is
        // the rate the shape could reach, not the run's): the rate is 1 / the
        // median round (the mean would be the machine's: a few stalls of a
        // millisecond among rounds of microseconds, which hit every shape alike).
        per_s: 1e9 / (h.value_at_quantile(0.5).max(1) as f64),
        p50_ns: h.value_at_quantile(0.5),
        p90_ns: h.value_at_quantile(0.9),
        p99_ns: h.value_at_quantile(0.99),
        rounds: h.len(),
    })
}

/// A stage's role: for each order, pass every sample of `I` on as an `O` of
/// the same tick until the END token (passed on too).
fn relay<I, O>(
    run_id: u64,
    name: &str,
    event: WakeEvent,
    orders: Receiver<Order>,
    answers: &Sender<Result<Option<Figures>, RingError>>,
) where
    I: WireMsg + ZeroCopySend,
    O: WireMsg + ZeroCopySend + Default,
{
    let set_up = || -> Result<_, RingError> {
        let node = Node::new(run_id, name, event)?;
        let inbox = node.inbox::<I>().open()?;
        let out = node.outbox::<O>()?;
        Ok((node, inbox, out))
    };
    let Some((_node, inbox, mut out)) = announce(set_up(), answers) else {
        return;
    };
    while let Ok(o) = orders.recv() {
        out.set_notify(o.notify);
        let set = pin(o.core);
        let failed = set.is_err();
        if answers.send(set.map(|()| None)).is_err() || failed {
            return;
        }
        if pass_on(&inbox, &out, o.wait).is_err() {
            return;
        }
    }
}

/// Passes samples on until the END token has gone by.
fn pass_on<I, O>(inbox: &Inbox<I>, out: &Outbox<O>, wait: WaitStrategy) -> Result<(), RingError>
where
    I: WireMsg + ZeroCopySend,
    O: WireMsg + ZeroCopySend + Default,
{
    loop {
        let v = inbox
            .recv(wait, Some(Instant::now() + SILENT))?
            .ok_or(RingError::Thread("heard nothing"))?;
        let mut o = O::default();
        *o.header_mut() = *v.header();
        out.send(o)?;
        if v.header().tick == END {
            return Ok(());
        }
    }
}
