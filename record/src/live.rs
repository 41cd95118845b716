//! The live view: the flight served to the Foxglove app while it flies,
//! over Foxglove's WebSocket protocol (`foxglove.sdk.v1`, the SDK's server
//! without TLS), on the same channels and schemas as `flight.mcap`
//! ([`crate::channels`]).
//!
//! * Decimated: every `stride`-th tick is served, `stride = round(1 /
//!   (rate_hz dt_s))` (default [`DEFAULT_RATE_HZ`]: every 10th tick at
//!   `dt = 1 ms`), with the app's clock following the simulated time
//!   (the server's Time capability, one time message per served tick).
//! * Never in the way of the flight: the recorder thread ([`crate::sink`])
//!   logs to the server, which only puts each message in each subscribed
//!   client's bounded queue ([`BACKLOG`] messages, the oldest dropped when
//!   full). A slow or stalled client loses only its own messages; a client
//!   that stops reading altogether is disconnected once its control queue
//!   (the time messages) is full.
//! * The server runs on its own one-worker tokio runtime (`live` thread, at
//!   the recorder's lowered priority), not on the tick thread.
//! * `wait`: the flight's first tick waits until a client subscribes
//!   ([`LiveView::wait_for_subscriber`]), and the end until the clients have
//!   left, at most [`LINGER_S`], so that a viewer sees the whole flight.
//! * `/trajectory` (the reference path) is served again every
//!   [`PATH_EVERY`] served ticks, for clients that join late.

use std::net::SocketAddr;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use foxglove::schemas::SceneUpdate;
use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle};

use crate::channels::{nanos, reference_line, Encoder, Streams, Topic};
use quad_flight::Row;
use quad_latency::TickLatencies;

/// Where `--live` serves without an address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Served ticks per second of simulated time [Hz] without `--live-rate`.
pub const DEFAULT_RATE_HZ: f64 = 100.0;
/// How long the end of a `wait` view waits for its clients to leave [s].
pub const LINGER_S: u64 = 10;
/// Messages each client's queue holds before the oldest are dropped.
pub const BACKLOG: usize = 1024;
/// `/trajectory` is served at the first served tick and every this many after.
pub const PATH_EVERY: u64 = 100;

/// What the live view is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// Address to listen on (port 0: any free port, see [`LiveView::addr`]).
    pub addr: SocketAddr,
    /// Served ticks per second of simulated time [Hz].
    pub rate_hz: f64,
    /// Hold the first tick until a client subscribes, and the end until the clients leave.
    pub wait: bool,
}

/// Why the live view did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("--live-rate must be a positive, finite number of Hz, not {0}")]
    Rate(f64),
    #[error("cannot start the live view's runtime: {0}")]
    Runtime(#[source] std::io::Error),
    #[error("cannot serve the live view on {addr}: {source}")]
    Serve {
        addr: SocketAddr,
        #[source]
        source: foxglove::FoxgloveError,
    },
    #[error("cannot declare the live view's channels: {0}")]
    Channels(#[source] std::io::Error),
}

/// Whether a client has subscribed yet (what a `wait` view starts on).
#[derive(Default)]
struct Subscribed {
    any: Mutex<bool>,
    cv: Condvar,
}

impl ServerListener for Subscribed {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        if let Ok(mut any) = self.any.lock() {
            *any = true;
        }
        self.cv.notify_all();
    }
}

/// Ticks kept by a view of `rate_hz` over ticks of `dt_s`: every `stride`-th.
pub fn stride(rate_hz: f64, dt_s: f64) -> u64 {
    (1.0 / (rate_hz * dt_s)).round().max(1.0) as u64
}

/// The view's channels on its own context, one per [`Topic`] it serves.
struct Channels([Option<Arc<RawChannel>>; Topic::ALL.len()]);

impl Channels {
    fn new(ctx: &Arc<Context>, streams: Streams) -> std::io::Result<Self> {
        let descriptors = crate::proto::descriptor_set();
        let mut all: [Option<Arc<RawChannel>>; Topic::ALL.len()] = Default::default();
        for topic in Topic::of(streams) {
            let ch = ctx
                .channel_builder(topic.name())
                .message_encoding("protobuf")
                .schema(topic.schema(&descriptors))
                .build_raw()
                .map_err(std::io::Error::other)?;
            all[topic.index()] = Some(ch);
        }
        Ok(Channels(all))
    }

    fn log(&self, topic: Topic, t_ns: u64, data: &[u8]) {
        if let Some(ch) = &self.0[topic.index()] {
            if ch.has_sinks() {
                ch.log_with_meta(data, PartialMetadata::with_log_time(t_ns));
            }
        }
    }
}

/// A running live view (its server, runtime and channels).
pub struct LiveView {
    /// The view's own context: its channels reach only its server.
    _ctx: Arc<Context>,
    channels: Channels,
    encoder: Encoder,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    subscribed: Arc<Subscribed>,
    addr: SocketAddr,
    /// `/trajectory`, if there is a path to draw.
    path: Option<SceneUpdate>,
    stride: u64,
    served: u64,
    wait: bool,
    /// Whether it has the `/timing` channel.
    timing: bool,
}

impl LiveView {
    /// Serve the channels of `streams` at `opts.addr`, for ticks of `dt_s`
    /// [s] along the reference path `path_m` [m].
    pub fn start(
        opts: &LiveOptions,
        streams: Streams,
        dt_s: f64,
        path_m: &[[f64; 3]],
    ) -> Result<Self, LiveError> {
        if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0) {
            return Err(LiveError::Rate(opts.rate_hz));
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .max_blocking_threads(1)
            .thread_name("live")
            .on_thread_start(|| crate::sink::lower_priority(None))
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let ctx = Context::new();
        let channels = Channels::new(&ctx, streams).map_err(LiveError::Channels)?;
        let subscribed = Arc::new(Subscribed::default());
        let server = WebSocketServer::new()
            .name("quadpipe")
            .bind(opts.addr.ip().to_string(), opts.addr.port())
            .capabilities([Capability::Time])
            .message_backlog_size(BACKLOG)
            .listener(subscribed.clone())
            .context(&ctx)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| LiveError::Serve {
                addr: opts.addr,
                source,
            })?;
        let addr = SocketAddr::new(opts.addr.ip(), server.port());
        Ok(LiveView {
            _ctx: ctx,
            channels,
            encoder: Encoder::new(),
            server: Some(server),
            runtime: Some(runtime),
            subscribed,
            addr,
            path: (!path_m.is_empty()).then(|| reference_line(path_m)),
            stride: stride(opts.rate_hz, dt_s),
            served: 0,
            wait: opts.wait,
            timing: streams == Streams::FlightAndTiming,
        })
    }

    /// The address it listens on (the real port when asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Every how many ticks one is served.
    pub fn stride(&self) -> u64 {
        self.stride
    }

    /// Whether it serves the tick's latencies (`/timing`).
    pub fn has_timing(&self) -> bool {
        self.timing
    }

    /// Block until a client has subscribed to a channel.
    pub fn wait_for_subscriber(&self) {
        let Ok(mut any) = self.subscribed.any.lock() else {
            return;
        };
        while !*any {
            match self.subscribed.cv.wait(any) {
                Ok(a) => any = a,
                Err(_) => return,
            }
        }
    }

    /// Serve `r` if its tick is one of the view's.
    pub fn push(&mut self, r: &Row) {
        if !r.tick.is_multiple_of(self.stride) {
            return;
        }
        let t = nanos(r.t_s);
        if let Some(s) = &self.server {
            s.broadcast_time(t);
        }
        let ch = &self.channels;
        let mut log = |topic, data: &[u8]| ch.log(topic, t, data);
        if let Some(path) = self
            .path
            .as_ref()
            .filter(|_| self.served.is_multiple_of(PATH_EVERY))
        {
            self.encoder.path(path, &mut log);
        }
        self.encoder.row(r, true, &mut log);
        self.served += 1;
    }

    /// Serve tick `tick`'s hop and compute times if it is one of the view's.
    pub fn push_latencies(&mut self, tick: u64, t_s: f64, l: &TickLatencies) {
        if tick.is_multiple_of(self.stride) {
            let ch = &self.channels;
            let t = nanos(t_s);
            self.encoder
                .latencies(tick, l, &mut |topic, data| ch.log(topic, t, data));
        }
    }

    /// Stop the server (a `wait` view first waits, at most [`LINGER_S`],
    /// for its clients to leave) and its runtime.
    pub fn finish(&mut self) {
        let Some(server) = self.server.take() else {
            return;
        };
        if self.wait {
            let until = Instant::now() + Duration::from_secs(LINGER_S);
            while server.client_count() > 0 && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        server.stop().wait_blocking();
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_secs(1));
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.wait = false;
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stride_keeps_the_asked_rate_and_never_less_than_every_tick() {
        assert_eq!(stride(100.0, 1e-3), 10);
        assert_eq!(stride(100.0, 5e-3), 2);
        assert_eq!(stride(1000.0, 1e-3), 1);
        assert_eq!(stride(5000.0, 1e-3), 1);
        assert_eq!(stride(30.0, 1e-3), 33);
    }

    #[test]
    fn a_bad_rate_is_refused_before_anything_starts() {
        let opts = LiveOptions {
            addr: "127.0.0.1:0".parse().expect("addr"),
            rate_hz: 0.0,
            wait: false,
        };
        let e = LiveView::start(&opts, Streams::Flight, 1e-3, &[[0.0; 3]]);
        assert!(matches!(e, Err(LiveError::Rate(r)) if r == 0.0));
    }
}
