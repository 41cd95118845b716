//! The live view: the flight served to the Foxglove app while it flies,
//! over Foxglove's WebSocket protocol (`foxglove.sdk.v1`, no TLS), on the
//! same channels and schemas as `flight.mcap` ([`crate::channels`]).
//!
//! * Decimated: every `stride`-th tick is served, `stride = round(1 /
//!   (rate_hz dt_s))` (default [`DEFAULT_RATE_HZ`]: every 10th tick at
//!   `dt = 1 ms`), with the app's clock following the simulated time
//!   (the server's Time capability, one time message per served tick).
//! * Never in the way of the flight: the recorder thread ([`crate::sink`])
//!   hands each message to the server, which only puts it in each
//!   subscribed client's bounded queue ([`BACKLOG`] messages, the oldest
//!   dropped when full). A slow or stalled client loses only its own
//!   messages; a client that stops reading altogether is disconnected once
//!   its queue of time messages is full.
//! * The server (`server`) runs on its own one-worker tokio runtime
//!   (`live` thread, at the recorder's lowered priority), not on the tick
//!   thread.
//! * It advertises only what it sends: `/timing` with the tick's latencies
//!   (`launch`), `/trajectory` with a reference path (not the observer of
//!   `orchestrator live`, which has none), served again every
//!   [`PATH_EVERY`] served ticks for clients that join late.
//! * `wait`: the flight's first tick waits until a client subscribes
//!   ([`LiveView::wait_for_subscriber`]), and the end until the clients have
//!   left, at most [`LINGER_S`], so that a viewer sees the whole flight.
//! * At the end every client gets what is queued for it, then a close frame
//!   with status 1000 (normal closure).

mod server;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use foxglove::schemas::SceneUpdate;
use foxglove::ws_protocol::schema::Schema;
use foxglove::ws_protocol::server::Channel;

use crate::channels::{nanos, reference_line, stride, Encoder, Streams, Topic};
use quad_flight::Row;
use quad_latency::TickLatencies;
use server::Server;

/// Where `--live` serves without an address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Served ticks per second of simulated time \[Hz\] without `--live-rate`.
pub const DEFAULT_RATE_HZ: f64 = 100.0;
/// How long the end of a `wait` view waits for its clients to leave \[s\].
pub const LINGER_S: u64 = 10;
/// Messages each client's queue holds before the oldest are dropped.
pub const BACKLOG: usize = 1024;
/// `/trajectory` is served at the first served tick and every this many after.
pub const PATH_EVERY: u64 = 100;
/// The WebSocket subprotocol it speaks.
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// What the live view is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// Address to listen on (port 0: any free port, see [`LiveView::addr`]).
    pub addr: SocketAddr,
    /// Served ticks per second of simulated time \[Hz\].
    pub rate_hz: f64,
    /// Hold the first tick until a client subscribes, and the end until the clients leave.
    pub wait: bool,
}

/// Why the live view did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// `--live-rate` is not a positive, finite number.
    #[error("--live-rate must be a positive, finite number of Hz, not {0}")]
    Rate(f64),
    /// Its tokio runtime could not be built.
    #[error("cannot start the live view's runtime: {0}")]
    Runtime(#[source] std::io::Error),
    /// Its address could not be listened on.
    #[error("cannot serve the live view on {addr}: {source}")]
    Serve {
        /// The address asked for.
        addr: SocketAddr,
        /// Why binding or listening failed.
        #[source]
        source: std::io::Error,
    },
    /// A channel's advertisement could not be built from its schema.
    #[error("cannot declare the live view's channel {topic}: {source}")]
    Channels {
        /// The channel's topic.
        topic: &'static str,
        /// Why its schema could not be encoded.
        #[source]
        source: foxglove::ws_protocol::schema::EncodeError,
    },
}

/// The channel id a topic is advertised with (ids start at 1).
fn channel_id(topic: Topic) -> u64 {
    topic.index() as u64 + 1
}

/// The advertisements of `topics`.
fn channels(topics: &[Topic]) -> Result<Vec<Channel<'static>>, LiveError> {
    let descriptors = crate::proto::descriptor_set();
    let mut all = Vec::with_capacity(topics.len());
    for &topic in topics {
        let mut b = Channel::builder(channel_id(topic), topic.name(), "protobuf");
        if let Some(s) = topic.schema(&descriptors) {
            b = b.with_schema(Schema::new(s.name, s.encoding, s.data));
        }
        let ch = b.build().map_err(|source| LiveError::Channels {
            topic: topic.name(),
            source,
        })?;
        all.push(ch.into_owned());
    }
    Ok(all)
}

/// A running live view (its server, and what it serves).
pub struct LiveView {
    server: Server,
    encoder: Encoder,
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
    /// \[s\] along the reference path `path_m` \[m\] (none: no `/trajectory`).
    pub fn start(
        opts: &LiveOptions,
        streams: Streams,
        dt_s: f64,
        path_m: &[[f64; 3]],
    ) -> Result<Self, LiveError> {
        if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0) {
            return Err(LiveError::Rate(opts.rate_hz));
        }
        let topics: Vec<Topic> = Topic::of(streams)
            .filter(|t| *t != Topic::Trajectory || !path_m.is_empty())
            .collect();
        let server = Server::start(opts.addr, channels(&topics)?)?;
        Ok(LiveView {
            server,
            encoder: Encoder::new(),
            path: (!path_m.is_empty()).then(|| reference_line(path_m)),
            stride: stride(opts.rate_hz, dt_s),
            served: 0,
            wait: opts.wait,
            timing: streams == Streams::FlightAndTiming,
        })
    }

    /// The address it listens on (the real port when asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.server.addr()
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
        self.server.wait_for_subscriber();
    }

    /// Serve `r` if its tick is one of the view's.
    pub fn push(&mut self, r: &Row) {
        if !r.tick.is_multiple_of(self.stride) {
            return;
        }
        let t = nanos(r.t_s);
        self.server.broadcast_time(t);
        let server = &self.server;
        let mut log = |topic, data: &[u8]| server.log(channel_id(topic), t, data);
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
        if self.timing && tick.is_multiple_of(self.stride) {
            let server = &self.server;
            let t = nanos(t_s);
            self.encoder.latencies(tick, l, &mut |topic, data| {
                server.log(channel_id(topic), t, data)
            });
        }
    }

    /// Close every connection (a `wait` view first waits, at most
    /// [`LINGER_S`], for its clients to leave) and stop the server.
    pub fn finish(&mut self) {
        if self.wait {
            let until = Instant::now() + Duration::from_secs(LINGER_S);
            while self.server.client_count() > 0 && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10));
            }
            self.wait = false;
        }
        self.server.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn every_channel_is_advertised_with_its_schema_under_its_own_id() {
        let all: Vec<Topic> = Topic::ALL.to_vec();
        let chans = channels(&all).expect("channels");
        for (ch, topic) in chans.iter().zip(all) {
            assert_eq!(
                (ch.id, ch.topic.as_ref()),
                (channel_id(topic), topic.name())
            );
            assert_eq!(ch.encoding, "protobuf");
            assert_eq!(ch.schema_encoding.as_deref(), Some("protobuf"));
            assert!(
                !ch.decode_schema().expect("base64").is_empty(),
                "{}",
                ch.topic
            );
        }
    }
}
