//! `orchestrator live RUN_ID`: serve a flight that is already running to
//! the Foxglove app, as an observer of the run's lossy `telemetry` service
//! (`quad_wire::transport::Node::observe`): out of the run's processes, so
//! out of its tick loop by construction. A slow observer loses its oldest
//! samples, never the run; the run publishes telemetry only while an
//! observer is attached.
//!
//! The same live view as `launch --live` ([`quad_record::live`]): the same
//! channels but `/timing` and `/trajectory` (the sample has neither the
//! hop times nor the run's configuration, so no reference path), and three of the law's values
//! the sample does not carry served as 0 ([`quad_pipeline::telemetry`]).

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use clap::Args;
use quad_pipeline::telemetry;
use quad_record::live::{LiveOptions, LiveView, DEFAULT_ADDR, DEFAULT_RATE_HZ};
use quad_record::Streams;
use quad_wire::transport::{self, Inbox, Node, WakeEvent};
use quad_wire::wire::TelemetryMsg;

use crate::cmd::check_clean::parse_run_id;
use crate::error::CliError;
use crate::signals;

/// How often the observer looks for samples.
const POLL: Duration = Duration::from_millis(1);

/// `live RUN_ID`'s options.
#[derive(Debug, Clone, Args)]
pub struct LiveArgs {
    /// The run to watch: the 16 hex digits `launch` prints (`run 0056c019772cca97: stages connected`).
    pub run_id: String,
    /// Serve on IP:PORT (port 0: any free port).
    #[arg(long, value_name = "IP:PORT", default_value = DEFAULT_ADDR)]
    pub addr: SocketAddr,
    /// Ticks served per second of simulated time [Hz] (decimated from the ticks).
    #[arg(long, value_name = "HZ", default_value_t = DEFAULT_RATE_HZ)]
    pub live_rate: f64,
    /// Stop once the run has sent nothing for this long [s] (it has ended).
    #[arg(long, value_name = "S", default_value_t = 3.0)]
    pub idle: f64,
}

/// Watch run `a.run_id` until it stops sending (or SIGINT/SIGTERM, which
/// end it with `128 + signal`), then release iceoryx2's global segment if
/// nothing else uses it (as the orchestrator does at the end of a run: the
/// observer may be the last).
pub fn live(a: &LiveArgs) -> Result<(), CliError> {
    let id = parse_run_id(&a.run_id)?;
    if !(a.idle.is_finite() && a.idle > 0.0) {
        return Err(CliError::Usage(format!(
            "--idle {}: must be a positive number of seconds",
            a.idle
        )));
    }
    signals::catch_stop_over_iceoryx2()
        .map_err(|e| CliError::Failed(format!("catching SIGINT/SIGTERM: {e}")))?;
    let watched = watch(a, id, Duration::from_secs_f64(a.idle));
    transport::release_idle_domain();
    let served = watched?;
    match (signals::caught(), served) {
        (Some(signal), served) => {
            let served = served.unwrap_or(0);
            eprintln!(
                "orchestrator: run {}: {served} samples seen; stopped by signal {signal}",
                a.run_id
            );
            Err(CliError::Interrupted {
                signal,
                msg: format!("live view of run {} stopped by signal {signal}", a.run_id),
            })
        }
        (None, Some(served)) => {
            eprintln!(
                "orchestrator: run {}: {served} samples seen; nothing for {} s, done",
                a.run_id, a.idle
            );
            Ok(())
        }
        (None, None) => Ok(()),
    }
}

/// Serve the run's samples until it stops sending or a signal comes; how
/// many were served (`None`: nothing came, no view was started).
fn watch(a: &LiveArgs, id: u64, idle: Duration) -> Result<Option<u64>, CliError> {
    let (node, inbox) = open(id).map_err(|source| CliError::Observe {
        run: a.run_id.clone(),
        source,
    })?;
    let opts = LiveOptions {
        addr: a.addr,
        rate_hz: a.live_rate,
        wait: false,
    };
    // The control period, from the first sample past tick 0.
    let mut early = Vec::new();
    let dt_s = loop {
        match next(&node, &inbox, idle, &a.run_id)? {
            Some(m) if m.header.tick > 0 => {
                early.push(m);
                break m.header.sim_time_s / m.header.tick as f64;
            }
            Some(m) => early.push(m),
            None => return Ok(None),
        }
    };
    let mut view = LiveView::start(&opts, Streams::Flight, dt_s, &[])?;
    eprintln!(
        "orchestrator: live view of run {} on ws://{} (foxglove.sdk.v1, 1 tick in {}): in Foxglove, Open connection, Foxglove WebSocket",
        a.run_id,
        view.addr(),
        view.stride()
    );
    let mut served = 0u64;
    for m in early {
        view.push(&telemetry::row(&m));
        served += 1;
    }
    while let Some(m) = next(&node, &inbox, idle, &a.run_id)? {
        view.push(&telemetry::row(&m));
        served += 1;
    }
    view.finish();
    Ok(Some(served))
}

/// The run's telemetry, on whichever event its processes use.
fn open(id: u64) -> Result<(Node, Inbox<TelemetryMsg>), quad_wire::transport::TransportError> {
    let name = format!("live{}", std::process::id());
    let mut last = None;
    for event in WakeEvent::ALL {
        let node = Node::new(id, &name, event)?;
        match node.inbox::<TelemetryMsg>().open() {
            Ok(inbox) => return Ok((node, inbox)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least one wake event"))
}

/// The next sample; `None` once nothing came for `idle`, or on SIGINT/SIGTERM.
fn next(
    node: &Node,
    inbox: &Inbox<TelemetryMsg>,
    idle: Duration,
    run: &str,
) -> Result<Option<TelemetryMsg>, CliError> {
    let since = Instant::now();
    loop {
        match inbox.try_recv() {
            Ok(Some(m)) => return Ok(Some(m)),
            Ok(None) if node.terminated() || since.elapsed() >= idle => return Ok(None),
            Ok(None) => std::thread::sleep(POLL),
            Err(source) => {
                return Err(CliError::Observe {
                    run: run.to_string(),
                    source,
                })
            }
        }
    }
}
