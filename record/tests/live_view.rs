//! The live view reached by a WebSocket client speaking Foxglove's
//! protocol: what it advertises, what it sends on each channel, and how it
//! closes when the flight ends.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use quad_flight::config::{self, parse_set, Overrides, Scenario};
use quad_flight::Row;
use quad_record::channels::{Streams, Topic};
use quad_record::live::{LiveOptions, LiveView, PATH_EVERY, SUBPROTOCOL};
use quad_record::reference_path;
use serde_json::{json, Value};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::header::SEC_WEBSOCKET_PROTOCOL;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::{Error, Message};

/// Guard against a hung server (not a time that is asserted).
const GUARD: Duration = Duration::from_secs(120);

/// What a client saw of a live view.
#[derive(Debug, Default)]
struct Seen {
    /// `serverInfo`'s capabilities.
    capabilities: Vec<String>,
    /// The advertised topics, by channel id.
    topics: BTreeMap<u64, String>,
    /// Messages received per topic.
    messages: BTreeMap<String, usize>,
    /// The time messages [ns].
    times: Vec<u64>,
    /// The server's close frame.
    close: Option<CloseFrame>,
}

fn flight(scenario: Scenario) -> (config::FlightConfig, Vec<Row>) {
    let o = Overrides {
        scenario: Some(scenario),
        config_file: None,
        sets: vec![parse_set("duration_s=0.5").expect("set")],
    };
    let cfg = config::load(&o).expect("config");
    let (rows, err) = quad_flight::run(&cfg);
    assert!(err.is_none(), "{err:?}");
    (cfg, rows)
}

fn options() -> LiveOptions {
    LiveOptions {
        addr: "127.0.0.1:0".parse().expect("addr"),
        rate_hz: 100.0,
        wait: false,
    }
}

async fn json_text<S>(ws: &mut S) -> Value
where
    S: StreamExt<Item = Result<Message, Error>> + Unpin,
{
    match ws.next().await {
        Some(Ok(Message::Text(t))) => serde_json::from_str(t.as_str()).expect("JSON"),
        other => panic!("expected a text message, got {other:?}"),
    }
}

/// Connect, subscribe to every advertised channel, and read until the server closes.
async fn watch(addr: SocketAddr) -> Seen {
    let tcp = TcpStream::connect(addr).await.expect("connect");
    let mut req = format!("ws://{addr}")
        .into_client_request()
        .expect("request");
    req.headers_mut().insert(
        SEC_WEBSOCKET_PROTOCOL,
        HeaderValue::from_static(SUBPROTOCOL),
    );
    let (mut ws, res) = tokio_tungstenite::client_async(req, tcp)
        .await
        .expect("handshake");
    assert_eq!(res.headers()[SEC_WEBSOCKET_PROTOCOL], SUBPROTOCOL);
    let mut seen = Seen::default();
    let info = json_text(&mut ws).await;
    assert_eq!(info["op"], "serverInfo", "{info}");
    seen.capabilities = serde_json::from_value(info["capabilities"].clone()).expect("capabilities");
    let adv = json_text(&mut ws).await;
    assert_eq!(adv["op"], "advertise", "{adv}");
    for c in adv["channels"].as_array().expect("channels") {
        let id = c["id"].as_u64().expect("id");
        seen.topics
            .insert(id, c["topic"].as_str().expect("topic").into());
    }
    let subs: Vec<Value> = seen
        .topics
        .keys()
        .map(|id| json!({"id": id + 100, "channelId": id}))
        .collect();
    let subscribe = json!({"op": "subscribe", "subscriptions": subs});
    ws.send(Message::text(subscribe.to_string()))
        .await
        .expect("subscribe");
    while let Some(m) = ws.next().await {
        match m.expect("a message") {
            Message::Binary(b) if b[0] == 1 => {
                let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
                let topic = seen.topics[&(u64::from(sub) - 100)].clone();
                *seen.messages.entry(topic).or_default() += 1;
            }
            Message::Binary(b) if b[0] == 2 => {
                seen.times
                    .push(u64::from_le_bytes(b[1..9].try_into().expect("8 bytes")));
            }
            Message::Close(frame) => seen.close = frame,
            other => panic!("unexpected {other:?}"),
        }
    }
    seen
}

/// Serve `rows` on `view` to one client that subscribes to everything.
fn serve(mut view: LiveView, rows: &[Row]) -> Seen {
    let addr = view.addr();
    let client = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        rt.block_on(async {
            tokio::time::timeout(GUARD, watch(addr))
                .await
                .expect("guard against a hung server")
        })
    });
    view.wait_for_subscriber();
    for r in rows {
        view.push(r);
    }
    view.finish();
    client.join().expect("client")
}

fn served(rows: &[Row], stride: u64) -> usize {
    rows.iter().filter(|r| r.tick % stride == 0).count()
}

#[test]
fn a_view_without_a_path_advertises_what_it_sends_and_closes_with_1000() {
    let (cfg, rows) = flight(Scenario::B);
    let view = LiveView::start(&options(), Streams::Flight, cfg.dt_s, &[]).expect("start");
    let n = served(&rows, view.stride());
    let seen = serve(view, &rows);
    assert_eq!(seen.capabilities, ["time"]);
    let advertised: Vec<&str> = seen.topics.values().map(String::as_str).collect();
    let expected: Vec<&str> = Topic::of(Streams::Flight)
        .filter(|t| *t != Topic::Trajectory)
        .map(Topic::name)
        .collect();
    assert_eq!(
        advertised, expected,
        "no /trajectory without a path, no /timing in sim"
    );
    for topic in &advertised {
        assert_eq!(
            seen.messages.get(*topic),
            Some(&n),
            "{topic}: one message a served tick"
        );
    }
    assert_eq!(seen.times.len(), n);
    assert!(
        seen.times.windows(2).all(|w| w[0] < w[1]),
        "{:?}",
        seen.times
    );
    let close = seen.close.expect("a close frame with a status");
    assert_eq!(close.code, CloseCode::Normal, "{close:?}");
    assert_eq!(u16::from(close.code), 1000);
    assert!(!close.reason.is_empty());
}

#[test]
fn a_view_with_a_path_sends_it_on_trajectory() {
    let (cfg, rows) = flight(Scenario::B);
    let path = reference_path(&cfg);
    let view = LiveView::start(&options(), Streams::Flight, cfg.dt_s, &path).expect("start");
    let n = served(&rows, view.stride());
    let seen = serve(view, &rows);
    assert!(seen.topics.values().any(|t| t == "/trajectory"));
    let paths = n.div_ceil(PATH_EVERY as usize);
    assert_eq!(seen.messages.get("/trajectory"), Some(&paths));
    assert_eq!(seen.messages.get("/pose"), Some(&n));
    assert_eq!(seen.close.map(|c| c.code), Some(CloseCode::Normal));
}

#[test]
fn a_client_without_the_subprotocol_is_refused() {
    let (cfg, _) = flight(Scenario::A);
    let mut view = LiveView::start(&options(), Streams::Flight, cfg.dt_s, &[]).expect("start");
    let addr = view.addr();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let refused = rt.block_on(async {
        let tcp = TcpStream::connect(addr).await.expect("connect");
        tokio_tungstenite::client_async(format!("ws://{addr}"), tcp).await
    });
    match refused {
        Err(Error::Http(res)) => assert_eq!(res.status(), 400),
        other => panic!("expected an HTTP 400, got {other:?}"),
    }
    view.finish();
}
