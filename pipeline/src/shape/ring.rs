//! Measuring a candidate shape: a token goes round the chain's four roles
//! (orchestrator -> plant -> estimator -> controller -> orchestrator) over
//! the run's own services, each role a thread pinned where the candidate
//! puts its process, waiting with its strategy, woken by the run's event,
//! computing nothing. A round is the chain's raw cost (four hops; a
//! lockstep tick is this plus the stages' computes). Threads, not
//! processes: nothing is spawned, and the machine's scheduler treats them
//! the same (`sched_yield` hands the core round-robin among all of them).

use std::sync::mpsc;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;

use quad_wire::transport::{self, Node, TransportError, WaitStrategy, WakeEvent};
use quad_wire::wire::{
    self, who, CommandMsg, EstimateMsg, Header, MeasurementMsg, RunLimits, TickMsg, WireMsg,
};

use super::{Candidate, Figures, Measured};

/// Rounds discarded before measuring (first wake-ups, page faults).
const WARM_UP_ROUNDS: u64 = 32;
/// Rounds measured at least, even past the budget (a round takes
/// microseconds: set-up, not rounds, is what a busy machine makes slow).
const MIN_ROUNDS: u64 = 256;
/// How long a role waits for its next sample before it gives up [s].
const SILENT: Duration = Duration::from_secs(2);

/// Why a candidate could not be measured.
#[derive(Debug, thiserror::Error)]
pub enum RingError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("cannot pin a ring thread: {0}")]
    Pin(#[from] quad_wire::host::PinError),
    #[error("a ring thread {0}")]
    Thread(&'static str),
}

/// Every candidate measured in turn, `budget` shared equally among them.
pub fn measure_all(cands: &[Candidate], event: WakeEvent, budget: Duration) -> Vec<Measured> {
    let each = budget / cands.len().max(1) as u32;
    cands
        .iter()
        .map(|&candidate| Measured {
            candidate,
            figures: measure(candidate, event, each).map_err(|e| e.to_string()),
        })
        .collect()
}

/// The rounds of one candidate for about `budget`, set-up included.
pub fn measure(c: Candidate, event: WakeEvent, budget: Duration) -> Result<Figures, RingError> {
    let until = Instant::now() + budget;
    let run_id = transport::unique_run_id();
    let cores = c.placement.cores;
    let waits = c.wait.0;
    let notify = move |to: usize| waits[to % 4].needs_notify();
    let (ready_tx, ready_rx) = mpsc::channel::<()>();
    let (conn_tx, conn_rx) = mpsc::channel::<()>();
    let ends = Ends {
        ready: ready_tx,
        connected: conn_rx,
    };
    let head = std::thread::Builder::new()
        .name("auto-orchestrator".into())
        .spawn({
            let n = notify(1);
            move || head(run_id, cores[0], waits[0], n, event, ends, until)
        })
        .map_err(|_| RingError::Thread("cannot start"))?;
    // The services exist once the head says so (or it failed: then it hung up).
    let ready = ready_rx.recv_timeout(SILENT).is_ok();
    let mut relays = Vec::new();
    if ready {
        let spawn = |name: &str, f: Box<dyn FnOnce() -> Result<(), RingError> + Send>| {
            std::thread::Builder::new()
                .name(name.into())
                .spawn(f)
                .map_err(|_| RingError::Thread("cannot start"))
        };
        let (w, n) = (waits, [notify(2), notify(3), notify(4)]);
        let [c1, c2, c3] = [conn_tx.clone(), conn_tx.clone(), conn_tx];
        relays.push(spawn(
            "auto-plant",
            Box::new(move || {
                relay::<TickMsg, MeasurementMsg>(
                    run_id,
                    ("auto-plant", c1),
                    cores[1],
                    w[1],
                    n[0],
                    event,
                )
            }),
        )?);
        relays.push(spawn(
            "auto-estimator",
            Box::new(move || {
                relay::<MeasurementMsg, EstimateMsg>(
                    run_id,
                    ("auto-estimator", c2),
                    cores[2],
                    w[2],
                    n[1],
                    event,
                )
            }),
        )?);
        relays.push(spawn(
            "auto-controller",
            Box::new(move || {
                relay::<EstimateMsg, CommandMsg>(
                    run_id,
                    ("auto-controller", c3),
                    cores[3],
                    w[3],
                    n[2],
                    event,
                )
            }),
        )?);
    }
    let figures = head.join().map_err(|_| RingError::Thread("panicked"))?;
    for r in relays {
        r.join().map_err(|_| RingError::Thread("panicked"))??;
    }
    figures
}

/// The head's two channels: it says when the services exist, and hears
/// each relay say that its ports are open.
struct Ends {
    ready: mpsc::Sender<()>,
    connected: mpsc::Receiver<()>,
}

/// The orchestrator's role: create the services, wait for the three relays,
/// then send a tick and wait for its command, round after round, until
/// `until`; then STOP.
fn head(
    run_id: u64,
    core: Option<usize>,
    wait: WaitStrategy,
    notify: bool,
    event: WakeEvent,
    ends: Ends,
    until: Instant,
) -> Result<Figures, RingError> {
    if let Some(c) = core {
        quad_wire::host::pin_to_core(c)?;
    }
    let node = Node::new(run_id, "auto-orchestrator", event)?;
    let _services = node.create_services(&RunLimits::default())?;
    let mut out = node.outbox::<TickMsg>()?;
    out.set_notify(notify);
    let inbox = node.inbox::<CommandMsg>()?;
    let _ = ends.ready.send(());
    for _ in 0..3 {
        ends.connected
            .recv_timeout(SILENT)
            .map_err(|_| RingError::Thread("did not connect"))?;
    }
    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .map_err(|_| RingError::Thread("histogram"))?;
    let mut k = 0;
    let result = loop {
        if k >= WARM_UP_ROUNDS + MIN_ROUNDS && Instant::now() >= until {
            break Ok(());
        }
        let sent = match out.send(TickMsg {
            header: Header::new(who::ORCHESTRATOR, run_id, k, 0.0),
            ..Default::default()
        }) {
            Ok(s) => s,
            Err(e) => break Err(e.into()),
        };
        match inbox.recv(wait, Some(Instant::now() + SILENT)) {
            Ok(Some(_)) => {}
            Ok(None) => break Err(RingError::Thread("went silent")),
            Err(e) => break Err(e.into()),
        }
        if k >= WARM_UP_ROUNDS {
            let round_ns = wire::monotonic_ns().saturating_sub(sent.publish_ns).max(1);
            if h.record(round_ns).is_err() {
                break Err(RingError::Thread("took a round over the histogram's 60 s"));
            }
        }
        k += 1;
    };
    let mut stop = Header::new(who::ORCHESTRATOR, run_id, k, 0.0);
    stop.flags = wire::flags::STOP;
    let _ = out.send(TickMsg {
        header: stop,
        ..Default::default()
    });
    result?;
    Ok(Figures {
        // Rounds follow one another without a gap: the rate is 1 / the mean round.
        per_s: 1e9 / h.mean().max(1.0),
        p50_ns: h.value_at_quantile(0.5),
        p99_ns: h.value_at_quantile(0.99),
        rounds: h.len(),
    })
}

/// A stage's role: pass every sample of `I` on as an `O` of the same tick, until STOP.
fn relay<I, O>(
    run_id: u64,
    (name, connected): (&str, mpsc::Sender<()>),
    core: Option<usize>,
    wait: WaitStrategy,
    notify: bool,
    event: WakeEvent,
) -> Result<(), RingError>
where
    I: WireMsg + ZeroCopySend,
    O: WireMsg + ZeroCopySend + Default,
{
    if let Some(c) = core {
        quad_wire::host::pin_to_core(c)?;
    }
    let node = Node::new(run_id, name, event)?;
    let inbox = node.inbox::<I>()?;
    let mut out = node.outbox::<O>()?;
    out.set_notify(notify);
    let _ = connected.send(());
    loop {
        let Some(v) = inbox.recv(wait, Some(Instant::now() + SILENT))? else {
            return Err(RingError::Thread("heard nothing"));
        };
        let mut o = O::default();
        *o.header_mut() = *v.header();
        out.send(o)?;
        if v.is_stop() {
            return Ok(());
        }
    }
}
