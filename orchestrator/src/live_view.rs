//! `--live`, `--live-rate`, `--live-wait` of `sim` and `launch`: the flight
//! served to the Foxglove app while it flies ([`quad_record::live`]).

use std::net::SocketAddr;

use clap::Args;
use quad_flight::config::FlightConfig;
use quad_record::live::{LiveOptions, LiveView, DEFAULT_ADDR, DEFAULT_RATE_HZ, LINGER_S};
use quad_record::{reference_path, FlightRecord, Streams};

use crate::error::CliError;

/// The live view's options.
#[derive(Debug, Clone, Args)]
pub struct LiveViewArgs {
    /// Serve the flight live to the Foxglove app (WebSocket, `foxglove.sdk.v1`)
    /// on IP:PORT [default: 127.0.0.1:8765; port 0: any free port].
    #[arg(long, value_name = "IP:PORT", num_args = 0..=1, default_missing_value = DEFAULT_ADDR)]
    pub live: Option<SocketAddr>,
    /// Live view: ticks served per second of simulated time [Hz] (decimated from the ticks).
    #[arg(long, value_name = "HZ", default_value_t = DEFAULT_RATE_HZ, requires = "live")]
    pub live_rate: f64,
    /// Live view: hold the first tick until a client subscribes, and the end
    /// until the clients have left (at most 10 s).
    #[arg(long, requires = "live")]
    pub live_wait: bool,
}

impl LiveViewArgs {
    /// The options, when `--live` was given.
    pub fn options(&self) -> Option<LiveOptions> {
        self.live.map(|addr| LiveOptions {
            addr,
            rate_hz: self.live_rate,
            wait: self.live_wait,
        })
    }
}

/// Start the live view `args` asks for (if any) and hand it to `record`;
/// with `--live-wait`, return once a client has subscribed.
pub fn attach(
    record: FlightRecord,
    args: &LiveViewArgs,
    cfg: &FlightConfig,
    streams: Streams,
) -> Result<FlightRecord, CliError> {
    let Some(opts) = args.options() else {
        return Ok(record);
    };
    let view = LiveView::start(&opts, streams, cfg.dt_s, &reference_path(cfg))?;
    eprintln!(
        "orchestrator: live view on ws://{} (foxglove.sdk.v1, 1 tick in {}): in Foxglove, Open connection, Foxglove WebSocket",
        view.addr(),
        view.stride()
    );
    if opts.wait {
        eprintln!(
            "orchestrator: waiting for a client to subscribe (the end waits up to {LINGER_S} s for the clients to leave)"
        );
        view.wait_for_subscriber();
    }
    Ok(record.with_live(view))
}
