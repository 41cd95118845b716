//! The live view's WebSocket server: Foxglove's protocol
//! ([`SUBPROTOCOL`]) as far as the view needs it, on the SDK's own message
//! types (`foxglove::ws_protocol`) over tokio-tungstenite.
//!
//! Its own rather than the SDK's `WebSocketServer`, which ends every
//! connection with a close frame without a status (1005 at the client) and
//! takes no other: this one closes with 1000 (normal closure) when the
//! flight ends, after what was queued for the client, and with 1008
//! (policy) a client too slow to take its time messages.
//!
//! * At connect: `serverInfo` (capability `time`), then `advertise` of every channel.
//! * From a client: `subscribe` (one subscription a channel) and
//!   `unsubscribe`; anything else is ignored.
//! * To a client: message data on its subscriptions and the time messages,
//!   through its [`Outbox`].

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, SystemTime};

use foxglove::ws_protocol::client::ClientMessage;
use foxglove::ws_protocol::server::server_info::Capability;
use foxglove::ws_protocol::server::{Advertise, Channel, MessageData, ServerInfo, Status, Time};
use foxglove::ws_protocol::JsonMessage;
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::runtime::Runtime;
use tokio::sync::{watch, Notify};
use tokio::task::{JoinHandle, JoinSet};
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::header::SEC_WEBSOCKET_PROTOCOL;
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::WebSocketStream;

use super::{LiveError, BACKLOG, SUBPROTOCOL};

/// How long a closing connection may take to send what is queued and
/// receive the client's close frame.
const CLOSE_WAIT: Duration = Duration::from_secs(2);
/// How long [`Server::stop`] waits for every connection to close.
const STOP_WAIT: Duration = Duration::from_secs(3);
/// The pause after a failed `accept` (out of file descriptors, say).
const ACCEPT_RETRY: Duration = Duration::from_millis(10);
/// The reason of the close frame at the end of the flight.
const FLIGHT_ENDED: &str = "the flight has ended";
/// What a client too slow for its time messages is told.
const TOO_SLOW: &str = "disconnected: the client did not keep up with the time messages";

type Ws = WebSocketStream<TcpStream>;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// What waits to be sent to one client.
#[derive(Default)]
struct Outbox {
    queues: Mutex<Queues>,
    ready: Notify,
}

#[derive(Default)]
struct Queues {
    /// Time messages: never dropped, [`BACKLOG`] at most.
    control: VecDeque<Message>,
    /// Message data: [`BACKLOG`] at most, the oldest dropped.
    data: VecDeque<Message>,
    /// More than [`BACKLOG`] time messages waited: the client is disconnected.
    overflowed: bool,
}

impl Outbox {
    fn push_data(&self, m: Message) {
        let mut q = lock(&self.queues);
        if q.data.len() >= BACKLOG {
            q.data.pop_front();
        }
        q.data.push_back(m);
        drop(q);
        self.ready.notify_one();
    }

    fn push_control(&self, m: Message) {
        let mut q = lock(&self.queues);
        if q.control.len() >= BACKLOG {
            q.overflowed = true;
        } else {
            q.control.push_back(m);
        }
        drop(q);
        self.ready.notify_one();
    }

    /// The next message to send, time messages first; `None` once the
    /// time messages overflowed.
    async fn next(&self) -> Option<Message> {
        loop {
            {
                let mut q = lock(&self.queues);
                if q.overflowed {
                    return None;
                }
                if let Some(m) = q.control.pop_front().or_else(|| q.data.pop_front()) {
                    return Some(m);
                }
            }
            self.ready.notified().await;
        }
    }

    /// Everything still queued.
    fn drain(&self) -> Vec<Message> {
        let mut q = lock(&self.queues);
        let Queues { control, data, .. } = &mut *q;
        control.drain(..).chain(data.drain(..)).collect()
    }
}

/// One connected client.
#[derive(Default)]
struct Client {
    /// (channel id, subscription id) of each of its subscriptions.
    subs: Mutex<Vec<(u64, u32)>>,
    outbox: Outbox,
}

/// What the server's tasks and its handle share.
struct Shared {
    /// `serverInfo` and `advertise`, sent to every client at connect.
    greeting: [String; 2],
    /// The ids of the advertised channels.
    channel_ids: Vec<u64>,
    clients: Mutex<Vec<Arc<Client>>>,
    /// Whether any client has subscribed yet.
    subscribed: Mutex<bool>,
    subscribed_cv: Condvar,
}

impl Shared {
    fn join(&self) -> Arc<Client> {
        let c = Arc::new(Client::default());
        lock(&self.clients).push(c.clone());
        c
    }

    fn leave(&self, c: &Arc<Client>) {
        lock(&self.clients).retain(|x| !Arc::ptr_eq(x, c));
    }

    /// Act on a client's text message.
    fn request(&self, client: &Client, text: &str) {
        match ClientMessage::parse_json(text) {
            Ok(ClientMessage::Subscribe(s)) => {
                let mut subs = lock(&client.subs);
                let before = subs.len();
                for s in s.subscriptions {
                    let known = self.channel_ids.contains(&s.channel_id);
                    let taken = subs
                        .iter()
                        .any(|(ch, id)| *id == s.id || *ch == s.channel_id);
                    if known && !taken {
                        subs.push((s.channel_id, s.id));
                    }
                }
                if subs.len() > before {
                    drop(subs);
                    *lock(&self.subscribed) = true;
                    self.subscribed_cv.notify_all();
                }
            }
            Ok(ClientMessage::Unsubscribe(u)) => {
                lock(&client.subs).retain(|(_, id)| !u.subscription_ids.contains(id));
            }
            _ => {}
        }
    }
}

/// A running server: its runtime, and the task that accepts connections.
pub(super) struct Server {
    shared: Arc<Shared>,
    addr: SocketAddr,
    stop: watch::Sender<bool>,
    accept: Option<JoinHandle<()>>,
    runtime: Option<Runtime>,
}

impl Server {
    /// Listen on `addr` and advertise `channels` to every client.
    pub(super) fn start(
        addr: SocketAddr,
        channels: Vec<Channel<'static>>,
    ) -> Result<Self, LiveError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .max_blocking_threads(1)
            .thread_name("live")
            .on_thread_start(|| crate::sink::lower_priority(None))
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let serve = |source| LiveError::Serve { addr, source };
        let listener = runtime.block_on(TcpListener::bind(addr)).map_err(serve)?;
        let local = listener.local_addr().map_err(serve)?;
        let shared = Arc::new(Shared {
            channel_ids: channels.iter().map(|c| c.id).collect(),
            greeting: greeting(channels),
            clients: Mutex::default(),
            subscribed: Mutex::default(),
            subscribed_cv: Condvar::new(),
        });
        let (stop, stopped) = watch::channel(false);
        let accept = runtime.spawn(accept(listener, shared.clone(), stopped));
        Ok(Server {
            shared,
            addr: local,
            stop,
            accept: Some(accept),
            runtime: Some(runtime),
        })
    }

    /// The address it listens on.
    pub(super) fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub(super) fn client_count(&self) -> usize {
        lock(&self.shared.clients).len()
    }

    /// Block until a client has subscribed to a channel.
    pub(super) fn wait_for_subscriber(&self) {
        let mut any = lock(&self.shared.subscribed);
        while !*any {
            any = self
                .shared
                .subscribed_cv
                .wait(any)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }

    /// Queue `data`, logged at `t_ns`, for every client subscribed to `channel`.
    pub(super) fn log(&self, channel: u64, t_ns: u64, data: &[u8]) {
        for c in lock(&self.shared.clients).iter() {
            for &(ch, sub) in lock(&c.subs).iter() {
                if ch == channel {
                    let m = Message::from(&MessageData::new(sub, t_ns, data));
                    c.outbox.push_data(m);
                }
            }
        }
    }

    /// Queue a time message of `t_ns` for every client.
    pub(super) fn broadcast_time(&self, t_ns: u64) {
        let m = Message::from(&Time::new(t_ns));
        for c in lock(&self.shared.clients).iter() {
            c.outbox.push_control(m.clone());
        }
    }

    /// Close every connection (1000, after what is queued for it), at most
    /// [`STOP_WAIT`], and stop the runtime. Later calls do nothing.
    pub(super) fn stop(&mut self) {
        let Some(runtime) = self.runtime.take() else {
            return;
        };
        let _ = self.stop.send(true);
        if let Some(accept) = self.accept.take() {
            let _ = runtime.block_on(async { tokio::time::timeout(STOP_WAIT, accept).await });
        }
        runtime.shutdown_timeout(Duration::from_secs(1));
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop();
    }
}

/// `serverInfo` and `advertise` of `channels`, as sent.
fn greeting(channels: Vec<Channel<'static>>) -> [String; 2] {
    // A new session id for every view, so that the app forgets the last one's state.
    let session = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_millis().to_string())
        .unwrap_or_default();
    let info = ServerInfo::new("quadpipe")
        .with_capabilities([Capability::Time])
        .with_session_id(session);
    [
        JsonMessage::to_string(&info),
        JsonMessage::to_string(&Advertise::new(channels)),
    ]
}

/// Return once the server is stopped (or its handle is gone).
async fn until_stopped(stopped: &mut watch::Receiver<bool>) {
    let _ = stopped.wait_for(|s| *s).await;
}

/// Take the connections until stopped, then wait for them to close.
async fn accept(listener: TcpListener, shared: Arc<Shared>, mut stopped: watch::Receiver<bool>) {
    let mut clients = JoinSet::new();
    let to_clients = stopped.clone();
    loop {
        tokio::select! {
            conn = listener.accept() => match conn {
                Ok((stream, _)) => {
                    clients.spawn(connection(stream, shared.clone(), to_clients.clone()));
                }
                Err(_) => tokio::time::sleep(ACCEPT_RETRY).await,
            },
            () = until_stopped(&mut stopped) => break,
        }
        while clients.try_join_next().is_some() {}
    }
    drop(listener);
    while clients.join_next().await.is_some() {}
}

/// Why a connection ended.
enum End {
    /// The client closed it, or it broke.
    Left,
    /// The server stopped: the flight has ended.
    Stopped,
    /// The client's time messages overflowed.
    Overflowed,
}

/// Accept the handshake if the client offers [`SUBPROTOCOL`].
#[allow(clippy::result_large_err)] // tungstenite's callback type
fn negotiate(req: &Request, mut res: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all(SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|h| h.to_str().ok())
        .flat_map(|h| h.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut e = ErrorResponse::new(Some(format!("expected the subprotocol {SUBPROTOCOL}")));
        *e.status_mut() = StatusCode::BAD_REQUEST;
        return Err(e);
    }
    res.headers_mut().insert(
        SEC_WEBSOCKET_PROTOCOL,
        HeaderValue::from_static(SUBPROTOCOL),
    );
    Ok(res)
}

/// One client, from its handshake to its close frame.
async fn connection(stream: TcpStream, shared: Arc<Shared>, mut stopped: watch::Receiver<bool>) {
    let Ok(ws) = tokio_tungstenite::accept_hdr_async(stream, negotiate).await else {
        return;
    };
    let (mut tx, mut rx) = ws.split();
    for text in &shared.greeting {
        if tx.send(Message::text(text.as_str())).await.is_err() {
            return;
        }
    }
    let client = shared.join();
    let end = tokio::select! {
        end = write(&client.outbox, &mut tx) => end,
        end = read(&shared, &client, &mut rx) => end,
        () = until_stopped(&mut stopped) => End::Stopped,
    };
    shared.leave(&client);
    let _ = tokio::time::timeout(CLOSE_WAIT, close(&client.outbox, tx, rx, end)).await;
}

/// Send the client what is queued for it, until its time messages overflow.
async fn write(outbox: &Outbox, tx: &mut SplitSink<Ws, Message>) -> End {
    while let Some(m) = outbox.next().await {
        if tx.send(m).await.is_err() {
            return End::Left;
        }
    }
    End::Overflowed
}

/// Act on the client's messages until it closes.
async fn read(shared: &Shared, client: &Client, rx: &mut SplitStream<Ws>) -> End {
    while let Some(Ok(m)) = rx.next().await {
        match m {
            Message::Text(t) => shared.request(client, t.as_str()),
            Message::Close(_) => break,
            _ => {}
        }
    }
    End::Left
}

/// End a connection the server ends: what is still queued (at the end of
/// the flight) or a status (too slow), the close frame, then the client's.
async fn close(
    outbox: &Outbox,
    mut tx: SplitSink<Ws, Message>,
    mut rx: SplitStream<Ws>,
    end: End,
) -> Result<(), tungstenite::Error> {
    let (code, reason) = match end {
        End::Left => return Ok(()),
        End::Stopped => {
            for m in outbox.drain() {
                tx.feed(m).await?;
            }
            (CloseCode::Normal, FLIGHT_ENDED)
        }
        End::Overflowed => {
            tx.feed(Message::from(&Status::error(TOO_SLOW))).await?;
            (CloseCode::Policy, TOO_SLOW)
        }
    };
    let frame = CloseFrame {
        code,
        reason: reason.into(),
    };
    tx.send(Message::Close(Some(frame))).await?;
    while let Some(Ok(m)) = rx.next().await {
        if m.is_close() {
            break;
        }
    }
    Ok(())
}
