//! Typed helpers over iceoryx2 (ipc::Service) so that stage binaries stay thin.
//!
//! * [`Node`]: one iceoryx2 node per process, named `quadpipe-v1-<run>-<stage>`.
//! * [`Outbox<T>`]: publisher of one topic + event notifier (wakes blocked receivers).
//! * [`Inbox<T>`]: subscriber + event listener; [`Inbox::recv`] waits per [`WaitStrategy`].
//! * [`cleanup_dead_nodes`], [`leftovers`]: housekeeping after crashes / for tests,
//!   including nodes a process was killed while creating ([`HalfCreatedNode`]).
//!
//! Services: the run's owner (the orchestrator) creates them all with
//! [`Node::create_services`] before any stage starts, with exactly the ports
//! and nodes the run's processes need ([`RunLimits`]: publishers per
//! [`Topic::max_publishers`], subscribers [`Topic::max_subscribers`], nodes
//! [`Topic::max_nodes`]), history 0, safe overflow **off** (on for the
//! observers' lossy `telemetry`); every other process only opens them, without
//! requirements, so a foreign process cannot attach to the chain.
//! With safe overflow off and `BackpressureStrategy::DiscardData`, a sample sent to a
//! subscriber whose buffer is full is *not delivered to that subscriber* (nothing
//! already queued is overwritten) and [`Outbox::send`] reports
//! [`TransportError::Overflow`]. In lockstep the buffer holds at most 1-2 samples,
//! so an overflow means a consumer stalled for [`SUBSCRIBER_BUFFER`] ticks.
//! See `docs/iceoryx2.md`.

use std::rc::Rc;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::wire::{
    self, monotonic_ns, CommandMsg, EstimateMsg, MeasurementMsg, RunLimits, TelemetryMsg, TickMsg,
    Topic, WireMsg, OBSERVER_BUFFER,
};

/// Per-subscriber queue depth. Lockstep needs 1; the rest is slack for a consumer
/// that is late by a few ticks. Never overwritten (safe overflow is off).
pub const SUBSCRIBER_BUFFER: usize = 16;
/// Queue depth of a watcher that is not part of the lockstep chain and may
/// lag behind it (the stand-by controller of a hot swap, while it starts):
/// 1024 ticks, about 25 ms of lockstep.
pub const WATCHER_BUFFER: usize = 1024;
/// Samples a subscriber may hold at once (`Inbox` copies out and releases at once).
pub const SUBSCRIBER_BORROWED: usize = 2;

type Ipc = ipc::Service;
type IoxNode = iceoryx2::node::Node<Ipc>;

pub use quad_common::wait::WaitStrategy;

/// Transport failure, always naming the node or service concerned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    /// The node could not be created.
    #[error("cannot create iceoryx2 node '{node}': {reason}")]
    Node { node: String, reason: String },
    /// A service could not be opened or created. `hint` explains common causes.
    #[error(
        "cannot open service '{service}' with payload '{type_name}': {reason}{}",
        hint_suffix(hint)
    )]
    Open {
        service: String,
        type_name: String,
        reason: String,
        hint: &'static str,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("cannot create {port} on service '{service}': {reason}")]
    Port {
        service: String,
        port: &'static str,
        reason: String,
    },
    /// Loan / send / notify failed.
    #[error("send on service '{service}' failed: {reason}")]
    Send { service: String, reason: String },
    /// Delivered to fewer subscribers than are attached: a subscriber buffer was
    /// full, the sample was dropped for it (no queued sample was overwritten).
    #[error(
        "overflow on service '{service}': delivered to {delivered} of {subscribers} \
         subscribers (a subscriber buffer of {SUBSCRIBER_BUFFER} was full; sample dropped for it)"
    )]
    Overflow {
        service: String,
        delivered: usize,
        subscribers: usize,
    },
    /// Receive / wait failed.
    #[error("receive on service '{service}' failed: {reason}")]
    Receive { service: String, reason: String },
    /// SIGINT/SIGTERM arrived while waiting (iceoryx2 handles these signals;
    /// drop the ports and exit so that the resources are removed).
    #[error("termination requested while waiting on service '{service}'")]
    Terminated { service: String },
}

fn hint_suffix(hint: &str) -> String {
    if hint.is_empty() {
        String::new()
    } else {
        format!(" ({hint})")
    }
}

fn iox_service_name(name: &str) -> Result<ServiceName, String> {
    ServiceName::new(name).map_err(|e| format!("invalid service name ({e:?})"))
}

fn open_hint(e: &PublishSubscribeOpenError) -> &'static str {
    use PublishSubscribeOpenError as O;
    match e {
        O::IncompatibleTypes => {
            "the service exists with a different payload type: the peer speaks another \
             quadpipe protocol version or has a different struct layout \
             (this process speaks protocol v1)"
        }
        O::DoesNotExist => {
            "the run's services are created by the orchestrator before it starts its \
             stages: is the run still going?"
        }
        O::ExceedsMaxNumberOfNodes => {
            "the pipeline's services admit exactly the run's own processes; \
             observers subscribe to the run's `telemetry` service"
        }
        O::IncompatibleOverflowBehavior
        | O::DoesNotSupportRequestedMinBufferSize
        | O::DoesNotSupportRequestedAmountOfPublishers
        | O::DoesNotSupportRequestedAmountOfSubscribers
        | O::DoesNotSupportRequestedMinHistorySize
        | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples => {
            "the existing service was created with other QoS settings (not by quad_wire::transport?)"
        }
        O::ServiceInCorruptedState | O::HangsInCreation => {
            "stale resources of a crashed process? run transport::cleanup_dead_nodes()"
        }
        _ => "",
    }
}

/// The services of one run, created by their one owner (the orchestrator)
/// before any stage starts, with exactly the ports and nodes the run's
/// processes need ([`RunLimits`]); every other process only opens them.
/// Dropping this (and every port) removes them.
pub struct RunServices {
    _held: Vec<Box<dyn std::any::Any>>,
    _node: Rc<IoxNode>,
}

/// One iceoryx2 node per process. Ports created from it keep it alive.
pub struct Node {
    node: Rc<IoxNode>,
    run_id: u64,
    name: String,
}

impl Node {
    /// Creates the node `quadpipe-v1-<run hex>-<stage_name>` (see [`wire::node_name`]).
    /// iceoryx2 removes stale resources of dead nodes while creating a node.
    pub fn new(run_id: u64, stage_name: &str) -> Result<Self, TransportError> {
        quiet_iceoryx2_logs();
        let name = wire::node_name(run_id, stage_name);
        let err = |reason: String| TransportError::Node {
            node: name.clone(),
            reason,
        };
        let node_name =
            NodeName::new(&name).map_err(|e| err(format!("invalid node name ({e:?})")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .create::<Ipc>()
            .map_err(|e| err(e.to_string()))?;
        // iceoryx2 installs its SIGINT/SIGTERM handler lazily, at the first
        // termination check (`Node::wait`). A process that never waited long
        // enough to check (a yielding stage in lockstep polls only a few times
        // per sample) was killed by the default action of the parent-death
        // SIGTERM and left its node behind: install the handler now.
        if node.wait(Duration::ZERO).is_err() {
            return Err(err("terminated (SIGINT/SIGTERM) while starting".into()));
        }
        Ok(Self {
            node: Rc::new(node),
            run_id,
            name,
        })
    }

    pub fn run_id(&self) -> u64 {
        self.run_id
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The underlying iceoryx2 node (for anything these helpers do not cover).
    pub fn raw(&self) -> &IoxNode {
        &self.node
    }

    /// Publisher of `T::TOPIC` for this run.
    pub fn outbox<T: WireMsg + ZeroCopySend>(&self) -> Result<Outbox<T>, TransportError> {
        Outbox::open(self, &wire::service_name(self.run_id, T::TOPIC), T::TOPIC)
    }

    /// Subscriber of `T::TOPIC` for this run, with a listener to block on.
    pub fn inbox<T: WireMsg + ZeroCopySend>(&self) -> Result<Inbox<T>, TransportError> {
        Inbox::open(
            self,
            &wire::service_name(self.run_id, T::TOPIC),
            true,
            SUBSCRIBER_BUFFER,
        )
    }

    /// Subscriber with a listener and a [`WATCHER_BUFFER`]-deep queue, for a
    /// process that is not in the lockstep chain and may lag behind it.
    pub fn inbox_watcher<T: WireMsg + ZeroCopySend>(&self) -> Result<Inbox<T>, TransportError> {
        Inbox::open(
            self,
            &wire::service_name(self.run_id, T::TOPIC),
            true,
            WATCHER_BUFFER,
        )
    }

    /// [`Node::inbox_polled`] with a [`WATCHER_BUFFER`]-deep queue.
    pub fn inbox_polled_watcher<T: WireMsg + ZeroCopySend>(
        &self,
    ) -> Result<Inbox<T>, TransportError> {
        Inbox::open(
            self,
            &wire::service_name(self.run_id, T::TOPIC),
            false,
            WATCHER_BUFFER,
        )
    }

    /// Subscriber of `T::TOPIC` without a listener, for samples that are
    /// normally queued before they are looked for (the orchestrator's copies
    /// of the measurement and estimate, the stages' copies of the command).
    /// Publishers then wake one listener fewer: a syscall saved per sample.
    /// [`Inbox::recv`] on it polls (yielding the core between polls).
    pub fn inbox_polled<T: WireMsg + ZeroCopySend>(&self) -> Result<Inbox<T>, TransportError> {
        Inbox::open(
            self,
            &wire::service_name(self.run_id, T::TOPIC),
            false,
            SUBSCRIBER_BUFFER,
        )
    }

    /// An observer's subscriber of the run's `telemetry` (every completed
    /// tick, [`OBSERVER_BUFFER`] deep, oldest overwritten when full), with a listener.
    pub fn observe(&self) -> Result<Inbox<TelemetryMsg>, TransportError> {
        Inbox::open(
            self,
            &wire::service_name(self.run_id, Topic::Telemetry),
            true,
            OBSERVER_BUFFER,
        )
    }

    /// Create every service of the run with the run's limits (the owner,
    /// the orchestrator, does this once, before it starts the stages).
    pub fn create_services(&self, limits: &RunLimits) -> Result<RunServices, TransportError> {
        let mut held: Vec<Box<dyn std::any::Any>> = vec![
            Box::new(self.create_pubsub::<TickMsg>(limits)?),
            Box::new(self.create_pubsub::<MeasurementMsg>(limits)?),
            Box::new(self.create_pubsub::<EstimateMsg>(limits)?),
            Box::new(self.create_pubsub::<CommandMsg>(limits)?),
            Box::new(self.create_pubsub::<TelemetryMsg>(limits)?),
        ];
        for topic in Topic::ALL {
            held.push(Box::new(self.create_event(topic, limits)?));
        }
        Ok(RunServices {
            _held: held,
            _node: self.node.clone(),
        })
    }

    fn create_pubsub<P: WireMsg + ZeroCopySend>(
        &self,
        l: &RunLimits,
    ) -> Result<PubSubFactory<Ipc, P, ()>, TransportError> {
        let topic = P::TOPIC;
        let name = wire::service_name(self.run_id, topic);
        let err = |reason: String| open_error::<P>(&name, reason, "");
        let sn = iox_service_name(&name).map_err(err)?;
        self.node
            .service_builder(&sn)
            .publish_subscribe::<P>()
            .history_size(0)
            .subscriber_max_buffer_size(WATCHER_BUFFER.max(OBSERVER_BUFFER))
            .subscriber_max_borrowed_samples(SUBSCRIBER_BORROWED)
            // The chain never loses a sample silently; observers lose their oldest.
            .enable_safe_overflow(topic.lossy())
            .max_publishers(topic.max_publishers(l))
            .max_subscribers(topic.max_subscribers(l))
            .max_nodes(topic.max_nodes(l))
            .create()
            .map_err(|e| err(e.to_string()))
    }

    fn create_event(
        &self,
        topic: Topic,
        l: &RunLimits,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, TransportError> {
        let name = wake_name(&wire::service_name(self.run_id, topic));
        let err = |reason: String| event_error(&name, reason);
        let sn = iox_service_name(&name).map_err(err)?;
        self.node
            .service_builder(&sn)
            .event()
            .max_notifiers(topic.max_publishers(l))
            .max_listeners(topic.max_subscribers(l))
            .max_nodes(topic.max_nodes(l))
            .create()
            .map_err(|e| err(e.to_string()))
    }

    /// Opens the pub/sub service `name` (created by the run's owner, see
    /// [`Node::create_services`]); its limits are the owner's.
    fn pubsub<P: core::fmt::Debug + ZeroCopySend>(
        &self,
        name: &str,
    ) -> Result<PubSubFactory<Ipc, P, ()>, TransportError> {
        let sn = iox_service_name(name).map_err(|r| open_error::<P>(name, r, ""))?;
        self.node
            .service_builder(&sn)
            .publish_subscribe::<P>()
            .open()
            .map_err(|e| open_error::<P>(name, e.to_string(), open_hint(&e)))
    }

    /// Opens the wake-up event service of `service`.
    fn event(
        &self,
        service: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, TransportError> {
        let name = wake_name(service);
        let err = |reason: String| event_error(&name, reason);
        let sn = iox_service_name(&name).map_err(err)?;
        self.node
            .service_builder(&sn)
            .event()
            .open()
            .map_err(|e| err(e.to_string()))
    }
}

/// The wake-up event service that goes with pub/sub service `service`.
fn wake_name(service: &str) -> String {
    format!("{service}/wake")
}

/// [`TransportError::Open`] of pub/sub service `service` with payload `P`.
fn open_error<P: ZeroCopySend>(
    service: &str,
    reason: String,
    hint: &'static str,
) -> TransportError {
    TransportError::Open {
        service: service.to_string(),
        type_name: wire::type_name_of::<P>(),
        reason,
        hint,
    }
}

/// [`TransportError::Open`] of event service `service`.
fn event_error(service: &str, reason: String) -> TransportError {
    TransportError::Open {
        service: service.to_string(),
        type_name: "event".into(),
        reason,
        hint: "",
    }
}

/// Publisher side of one topic.
pub struct Outbox<T: WireMsg + ZeroCopySend> {
    // field order = drop order: ports before their services, node last.
    publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    service: PubSubFactory<Ipc, T, ()>,
    _event: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    _node: Rc<IoxNode>,
    name: String,
    notify: bool,
    /// Observers' topic: no delivery check (see [`Topic::lossy`]).
    lossy: bool,
}

impl<T: WireMsg + ZeroCopySend> Outbox<T> {
    fn open(node: &Node, name: &str, topic: Topic) -> Result<Self, TransportError> {
        let service = node.pubsub::<T>(name)?;
        let event = node.event(name)?;
        let port_err = |port: &'static str, reason: String| TransportError::Port {
            service: name.to_string(),
            port,
            reason,
        };
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| port_err("publisher", e.to_string()))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| port_err("notifier", e.to_string()))?;
        Ok(Self {
            publisher,
            notifier,
            service,
            _event: event,
            _node: node.node.clone(),
            name: name.to_string(),
            notify: true,
            lossy: topic.lossy(),
        })
    }

    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Turn the wake-up notification off when every receiver spins
    /// (saves one `sendto` per sample). Default: on.
    pub fn set_notify(&mut self, on: bool) {
        self.notify = on;
    }

    /// Subscribers currently attached to the service.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Zero-copy send: loan a slot in shared memory, write `value` into it, stamp
    /// `header.publish_ns` (CLOCK_MONOTONIC) last, publish, notify. Returns the
    /// number of subscribers it was delivered to and the `publish_ns` stamped.
    pub fn send(&self, value: T) -> Result<Sent, TransportError> {
        let err = |reason: String| TransportError::Send {
            service: self.name.clone(),
            reason,
        };
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err(format!("loan: {e}")))?;
        let mut sample = sample.write_payload(value);
        let publish_ns = monotonic_ns();
        sample.payload_mut().header_mut().publish_ns = publish_ns;
        let delivered = sample.send().map_err(|e| err(format!("send: {e}")))?;
        if self.notify {
            self.notifier
                .notify()
                .map_err(|e| err(format!("notify: {e}")))?;
        }
        if !self.lossy && delivered < self.subscribers() {
            // A subscriber did not get it. The stale port of a process that
            // died (iceoryx2 removes a dead node's ports only when asked)
            // fills up and refuses samples: remove dead nodes and count again.
            // Only a live subscriber with a full queue is an overflow.
            cleanup_dead_nodes();
            let subscribers = self.subscribers();
            if delivered < subscribers {
                return Err(TransportError::Overflow {
                    service: self.name.clone(),
                    delivered,
                    subscribers,
                });
            }
        }
        Ok(Sent {
            delivered,
            publish_ns,
        })
    }
}

/// What [`Outbox::send`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sent {
    /// Subscribers the sample was delivered to.
    pub delivered: usize,
    /// The `header.publish_ns` stamped into the sample (CLOCK_MONOTONIC ns).
    pub publish_ns: u64,
}

/// Subscriber side of one topic.
pub struct Inbox<T: WireMsg + ZeroCopySend> {
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Option<Listener<Ipc>>,
    _service: PubSubFactory<Ipc, T, ()>,
    _event: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    node: Rc<IoxNode>,
    name: String,
}

/// Longest single sleep while blocking without deadline, so that SIGINT/SIGTERM
/// are noticed even if the wait is restarted after the signal.
const BLOCK_SLICE: Duration = Duration::from_millis(100);
/// Spin iterations between termination checks.
const SPIN_CHECK_EVERY: u32 = 1 << 16;
/// Yielding polls between termination checks (a `sched_yield` costs about
/// 0.3-1 us alone on a core, so this is a check every 0.3 ms or more).
const YIELD_CHECK_EVERY: u32 = 1 << 10;

impl<T: WireMsg + ZeroCopySend> Inbox<T> {
    fn open(
        node: &Node,
        name: &str,
        with_listener: bool,
        buffer: usize,
    ) -> Result<Self, TransportError> {
        let service = node.pubsub::<T>(name)?;
        let event = node.event(name)?;
        let port_err = |port: &'static str, reason: String| TransportError::Port {
            service: name.to_string(),
            port,
            reason,
        };
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| port_err("subscriber", e.to_string()))?;
        let listener = if with_listener {
            Some(
                event
                    .listener_builder()
                    .create()
                    .map_err(|e| port_err("listener", e.to_string()))?,
            )
        } else {
            None
        };
        Ok(Self {
            subscriber,
            listener,
            _service: service,
            _event: event,
            node: node.node.clone(),
            name: name.to_string(),
        })
    }

    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Publishers currently attached to the service.
    pub fn publishers(&self) -> usize {
        self._service.dynamic_config().number_of_publishers()
    }

    /// Subscribers currently attached to the service (this one included).
    pub fn subscribers(&self) -> usize {
        self._service.dynamic_config().number_of_subscribers()
    }

    fn err(&self, reason: String) -> TransportError {
        TransportError::Receive {
            service: self.name.clone(),
            reason,
        }
    }

    fn terminated(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// Takes one sample if one is queued (copied out, slot released at once).
    pub fn try_recv(&self) -> Result<Option<T>, TransportError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(self.err(e.to_string())),
        }
    }

    /// Takes the oldest queued sample, waiting per `strategy` until `deadline`
    /// (`None` = forever). `Ok(None)` = deadline passed without a sample.
    pub fn recv(
        &self,
        strategy: WaitStrategy,
        deadline: Option<Instant>,
    ) -> Result<Option<T>, TransportError> {
        let start = Instant::now();
        let spin_until = match strategy {
            WaitStrategy::Block => None,
            WaitStrategy::Spin | WaitStrategy::Yield => Some(None), // forever
            WaitStrategy::Hybrid { spin_ns } => Some(Some(start + Duration::from_nanos(spin_ns))),
        };
        let yielding = strategy == WaitStrategy::Yield;
        let check_every = if yielding {
            YIELD_CHECK_EVERY
        } else {
            SPIN_CHECK_EVERY
        };
        let mut spins: u32 = 0;
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            let now = Instant::now();
            if deadline.is_some_and(|d| now >= d) {
                return Ok(None);
            }
            let spinning = match spin_until {
                None => false,
                Some(None) => true,
                Some(Some(until)) => now < until,
            };
            if spinning {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(check_every) && self.terminated() {
                    return Err(TransportError::Terminated {
                        service: self.name.clone(),
                    });
                }
                if yielding {
                    // SAFETY: sched_yield has no preconditions.
                    unsafe { libc::sched_yield() };
                } else {
                    core::hint::spin_loop();
                }
                continue;
            }
            // Block. A notification sent after our empty receive() is latched by
            // the event, so the wake-up cannot be lost; spurious wake-ups just loop.
            let slice = match deadline {
                Some(d) => (d - now).min(BLOCK_SLICE),
                None => BLOCK_SLICE,
            };
            match &self.listener {
                Some(listener) => match listener.timed_wait(|_| {}, slice) {
                    Ok(_) => {}
                    Err(e) => {
                        if self.terminated() {
                            return Err(TransportError::Terminated {
                                service: self.name.clone(),
                            });
                        }
                        return Err(self.err(format!("wait: {e}")));
                    }
                },
                // No listener: poll, giving the core away between polls.
                None => std::thread::yield_now(),
            }
            // Fast path after a wake-up: the sample is there; check for a
            // termination request (a syscall) only when it is not.
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            if self.terminated() {
                return Err(TransportError::Terminated {
                    service: self.name.clone(),
                });
            }
        }
    }
}

/// The default `Config` (no config file) makes iceoryx2 warn on first use; keep
/// warnings unless `IOX2_LOG_LEVEL` says otherwise, but drop that one by
/// defaulting to `Error`.
fn quiet_iceoryx2_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// Removes the stale resources of every dead iceoryx2 node on this machine
/// (process gone without dropping its node, e.g. SIGKILL), and every
/// [`HalfCreatedNode`] whose creator is gone. Returns how many nodes were
/// cleaned. Safe to call at any time; alive nodes are untouched.
pub fn cleanup_dead_nodes() -> usize {
    quiet_iceoryx2_logs();
    remove_stuck_dynamic_segments();
    let mut dead = Vec::new();
    let _ = iceoryx2::node::Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let mut cleaned = remove_half_created_nodes();
    for view in dead {
        let id = view.id().value();
        let without_details = view.details().is_none();
        match view.blocking_remove_stale_resources(Duration::from_millis(500)) {
            Ok(_) => cleaned += 1,
            Err(_) if without_details => cleaned += usize::from(remove_abandoned_node(id)),
            Err(_) => {}
        }
    }
    cleaned
}

/// How old an empty, unreadable dynamic segment must be to count as abandoned.
const STUCK_AFTER: Duration = Duration::from_secs(10);

/// Removes every `/dev/shm/iox2_*.dynamic` that is empty (0 bytes) and not
/// readable by its owner (mode `--w-------`: iceoryx2 creates a service's
/// dynamic config so, sizes it at once and makes it readable once
/// initialised) and older than [`STUCK_AFTER`]: what a process killed
/// between creating and sizing the segment leaves. Run as root, iceoryx2
/// 0.10 opens such a segment in spite of its mode, finds a zero size
/// (`MappingSizeIsZero`) and retries every millisecond **without** its
/// timeout check (iceoryx2-cal `posix_shared_memory::Builder::open_impl`),
/// so `Service::list` (and with it [`release_idle_domain`], [`leftovers`],
/// every later run's clean-up) hangs for ever. Returns how many were removed.
pub fn remove_stuck_dynamic_segments() -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    rd.flatten()
        .filter(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.starts_with("iox2_") && n.ends_with(".dynamic")
        })
        .filter(|e| {
            e.metadata().is_ok_and(|m| {
                m.len() == 0
                    && m.permissions().mode() & 0o400 == 0
                    && m.modified()
                        .ok()
                        .and_then(|t| t.elapsed().ok())
                        .is_some_and(|age| age > STUCK_AFTER)
            })
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// A node that was never finished: its folder `<root>/nodes/<id>/` exists
/// but its monitor (`<root>/nodes/<prefix><id>.node_monitor`) does not.
/// iceoryx2 creates a node's folder and details file *before* its monitor
/// token, so a process killed in between leaves this behind; `Node::list`
/// (which enumerates monitors) never sees it and iceoryx2's clean-up never
/// removes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HalfCreatedNode {
    /// iceoryx2 node id (the folder's name).
    pub id: u128,
    /// The creating process (bits 64..96 of the id: iceoryx2's
    /// `UniqueSystemId` is `seconds, nanoseconds, pid, counter`).
    pub pid: u32,
    /// Node name from the details file, when that was written completely.
    pub name: Option<String>,
    /// Whether the creating process is still running.
    pub owner_alive: bool,
    pub dir: std::path::PathBuf,
}

/// iceoryx2's node folder (`/tmp/iceoryx2/nodes` by default): one
/// sub-folder per node id, beside the nodes' monitor files.
pub fn node_dir() -> std::path::PathBuf {
    quiet_iceoryx2_logs();
    std::path::PathBuf::from(Config::global_config().global.node_dir().to_string())
}

/// Every [`HalfCreatedNode`] on this machine.
pub fn half_created_nodes() -> Vec<HalfCreatedNode> {
    let node_dir = node_dir();
    let prefix = Config::global_config().global.prefix.to_string();
    let Ok(rd) = std::fs::read_dir(&node_dir) else {
        return Vec::new();
    };
    let mut v = Vec::new();
    for e in rd.flatten() {
        let dir = e.path();
        let Some(id) = e.file_name().to_str().and_then(|n| n.parse::<u128>().ok()) else {
            continue;
        };
        if !dir.is_dir() || monitor_complete(&node_dir.join(format!("{prefix}{id}.node_monitor"))) {
            continue;
        }
        let pid = (id >> 64) as u32;
        v.push(HalfCreatedNode {
            id,
            pid,
            name: details_name(&dir),
            owner_alive: process_alive(pid),
            dir,
        });
    }
    v
}

/// Whether a node's monitor exists and is initialised. iceoryx2 creates the
/// monitor files write-only (`--w-------`) and makes them readable once
/// initialised: a process killed in between leaves a monitor that `Node::list`
/// cannot classify as dead, so iceoryx2's clean-up never removes that node
/// (seen in `stage_shell::a_stage_killed_while_creating_its_node_*`, 3 of 5 runs).
fn monitor_complete(monitor: &std::path::Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(monitor).is_ok_and(|m| m.permissions().mode() & 0o400 != 0)
}

/// `name = "..."` of a node's details file (TOML written by iceoryx2), if complete.
fn details_name(dir: &std::path::Path) -> Option<String> {
    let rd = std::fs::read_dir(dir).ok()?;
    let file = rd
        .flatten()
        .find(|e| e.file_name().to_string_lossy().ends_with(".details"))?;
    let text = std::fs::read_to_string(file.path()).ok()?;
    text.lines().find_map(|l| {
        let rest = l
            .trim()
            .strip_prefix("name")?
            .trim_start()
            .strip_prefix('=')?;
        Some(rest.trim().trim_matches('"').to_string())
    })
}

/// Whether process `pid` exists (a zombie counts as gone: it runs no code).
fn process_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // Field 3, after the parenthesised command name, is the state.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// Removes every [`HalfCreatedNode`] whose creating process is gone (it can
/// never be finished). Returns how many were removed. A pid reused by
/// another process keeps its node until that process ends, too.
pub fn remove_half_created_nodes() -> usize {
    let node_dir = node_dir();
    let prefix = Config::global_config().global.prefix.to_string();
    half_created_nodes()
        .into_iter()
        .filter(|n| !n.owner_alive && std::fs::remove_dir_all(&n.dir).is_ok())
        .inspect(|n| {
            // Its monitor files, if it got as far as creating them.
            for suffix in ["", "_context", "_owner_lock"] {
                let _ = std::fs::remove_file(
                    node_dir.join(format!("{prefix}{}.node_monitor{suffix}", n.id)),
                );
            }
        })
        .count()
}

/// How old a half-removed node must be before it counts as abandoned.
const ABANDONED_AFTER: Duration = Duration::from_secs(60);

/// Removes what is left of a dead node whose details file is already gone
/// (seen after several processes cleaned the same dead node at once and one
/// gave up half-way): iceoryx2's own removal fails on it, and it would stay
/// for ever. Only once it is older than [`ABANDONED_AFTER`], so that a node
/// another process is removing right now is left alone.
fn remove_abandoned_node(id: u128) -> bool {
    let config = Config::global_config();
    let node_dir = std::path::PathBuf::from(config.global.node_dir().to_string());
    let dir = node_dir.join(id.to_string());
    let old = std::fs::metadata(&dir)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|age| age > ABANDONED_AFTER);
    if !old {
        return false;
    }
    let prefix = config.global.prefix.to_string();
    let _ = std::fs::remove_dir_all(&dir);
    for suffix in [
        "node_monitor",
        "node_monitor_context",
        "node_monitor_owner_lock",
    ] {
        let _ = std::fs::remove_file(node_dir.join(format!("{prefix}{id}.{suffix}")));
    }
    true
}

/// Removes iceoryx2's global management segment (`/dev/shm/iox2_*.global_mgmt`,
/// 16 bytes: a counter for unique node ids) when no iceoryx2 node and no
/// service exists on the machine any more, so that a finished run leaves
/// nothing in `/dev/shm`. iceoryx2 recreates it with the next node. Returns
/// whether it was removed. Called only by the last process of a run: the
/// orchestrator at the end of `launch` and `bench`, or a stage that outlived
/// its orchestrator (see `stage::main`).
///
/// # Why iceoryx2's `testing` module
///
/// iceoryx2 0.10 creates this segment without ownership (it is meant to
/// persist across processes) and offers no supported way to remove it: the
/// segment type is crate-private, `Node::cleanup_dead_nodes` /
/// `NodeView::blocking_remove_stale_resources` remove only the resources of
/// dead nodes, and a service's `remove_stale_resources` only its own. The one
/// public function that knows its name and storage type is
/// `iceoryx2::testing::remove_global_mgmt_segment`. Rebuilding that name by
/// hand through iceoryx2-cal (`NamedConceptMgmt::remove_cfg` with a copied
/// prefix, `node` and `.<version>.global_mgmt` suffix) would duplicate a
/// private naming scheme, which is worse. So the call stays, here only, and
/// only when the domain is idle; dropping it would cost 16 bytes in
/// `/dev/shm` that every later run reuses.
///
/// The check and the removal are not atomic: a node created by another
/// process in between keeps its open segment, and the next node creates a
/// new one whose counter restarts; node ids also carry the process id and
/// a timestamp, so they stay unique.
pub fn release_idle_domain() -> bool {
    quiet_iceoryx2_logs();
    remove_stuck_dynamic_segments();
    let config = Config::global_config();
    let mut busy = false;
    let _ = iceoryx2::node::Node::<Ipc>::list(config, |_| {
        busy = true;
        CallbackProgression::Stop
    });
    let _ = <Ipc as iceoryx2::service::Service>::list(config, |_| {
        busy = true;
        CallbackProgression::Stop
    });
    if busy {
        return false;
    }
    // SAFETY: no node exists in this domain, so no process uses the segment
    // (see the race note above).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(config) }.unwrap_or(false)
}

/// What iceoryx2 still has of run `run_id`: services (static configs in
/// `<root>/services/`), nodes of the run (alive or dead, `<root>/nodes/<id>/`),
/// and every file in `/dev/shm` or `<root>` carrying the id of one of their
/// services or ports. Empty = clean. Root is `/tmp/iceoryx2` by default.
pub fn leftovers(run_id: u64) -> Vec<String> {
    quiet_iceoryx2_logs();
    remove_stuck_dynamic_segments();
    let mut out = Vec::new();
    let mut ids: Vec<String> = Vec::new();
    run_services(run_id, &mut out, &mut ids);
    run_nodes(run_id, &mut out, &mut ids);
    // Nodes of the run that were never finished (invisible to `Node::list`).
    let node_prefix = wire::node_name_prefix(run_id);
    for n in half_created_nodes() {
        if let Some(name) = n.name.as_deref().filter(|n| n.starts_with(&node_prefix)) {
            let owner = if n.owner_alive { "alive" } else { "dead" };
            out.push(format!(
                "node {name} (half-created: no monitor; creator pid {} {owner}; {})",
                n.pid,
                n.dir.display()
            ));
        }
    }
    out.extend(files_named_after(&ids));
    out
}

/// Services of run `run_id` (any protocol version) into `out`, their ids into `ids`.
fn run_services(run_id: u64, out: &mut Vec<String>, ids: &mut Vec<String>) {
    let run_hex = format!("/{run_id:016x}/");
    let _ = <Ipc as iceoryx2::service::Service>::list(Config::global_config(), |details| {
        let s = &details.static_details;
        let name = s.name().as_str();
        if name.starts_with(wire::NAMESPACE) && name.contains(&run_hex) {
            out.push(format!(
                "service {name} ({:?}, hash {})",
                s.messaging_pattern(),
                s.service_hash()
            ));
            ids.push(s.unique_service_id().value().to_string());
        }
        CallbackProgression::Continue
    });
}

/// Nodes of run `run_id` (alive or dead) into `out`; their ids and their
/// ports' ids (port tag files name them) into `ids`.
fn run_nodes(run_id: u64, out: &mut Vec<String>, ids: &mut Vec<String>) {
    let config = Config::global_config();
    let node_dir = config.global.node_dir().to_string();
    let node_prefix = wire::node_name_prefix(run_id);
    let prefix = config.global.prefix.to_string();
    let _ = iceoryx2::node::Node::<Ipc>::list(config, |state| {
        let (id, details, kind) = match &state {
            NodeState::Alive(v) => (v.id().value(), v.details().clone(), "alive"),
            NodeState::Dead(v) => (v.id().value(), v.details().clone(), "dead"),
            NodeState::Inaccessible(id) => (id.value(), None, "inaccessible"),
            NodeState::Undefined(id) => (id.value(), None, "undefined"),
        };
        let Some(name) = details.map(|d| d.name().as_str().to_string()) else {
            return CallbackProgression::Continue;
        };
        if name.starts_with(&node_prefix) {
            out.push(format!("node {name} ({kind}, id {id})"));
            let dir = std::path::Path::new(&node_dir).join(id.to_string());
            for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
                let f = e.file_name().to_string_lossy().to_string();
                if let Some(port) = f
                    .strip_prefix(&prefix)
                    .and_then(|r| r.strip_suffix(".port_tag"))
                {
                    ids.push(port.to_string());
                }
            }
            ids.push(id.to_string());
        }
        CallbackProgression::Continue
    });
}

/// Files in `/dev/shm` or iceoryx2's root named after one of `ids` (data
/// segments, connections, dynamic configs, event sockets, node dirs).
fn files_named_after(ids: &[String]) -> Vec<String> {
    if ids.is_empty() {
        return Vec::new();
    }
    let root = Config::global_config().global.root_path().to_string();
    let mut files = Vec::new();
    collect_files(std::path::Path::new("/dev/shm"), &mut files, 0);
    collect_files(std::path::Path::new(&root), &mut files, 0);
    files
        .into_iter()
        .filter(|f| {
            let file_name = f.rsplit('/').next().unwrap_or(f);
            ids.iter().any(|id| {
                file_name.split(['_', '.']).any(|part| part == id)
                    || f.split('/').any(|part| part == id)
            })
        })
        .map(|f| format!("file {f}"))
        .collect()
}

fn collect_files(dir: &std::path::Path, out: &mut Vec<String>, depth: u32) {
    if depth > 3 {
        return;
    }
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                collect_files(&p, out, depth + 1);
            } else {
                out.push(p.to_string_lossy().to_string());
            }
        }
    }
}

/// A run id that is unique on this machine: pid in the high bits, ns clock in the low.
pub fn unique_run_id() -> u64 {
    ((std::process::id() as u64) << 40) ^ (monotonic_ns() & ((1u64 << 40) - 1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{CommandMsg, Header, TelemetryMsg, TickMsg};
    use std::sync::atomic::{AtomicU64, Ordering};

    fn run_id() -> u64 {
        static N: AtomicU64 = AtomicU64::new(0);
        unique_run_id() ^ (N.fetch_add(1, Ordering::Relaxed) << 32)
    }

    #[test]
    fn wait_strategy_parses() {
        assert_eq!("block".parse::<WaitStrategy>(), Ok(WaitStrategy::Block));
        assert_eq!("spin".parse::<WaitStrategy>(), Ok(WaitStrategy::Spin));
        assert_eq!("yield".parse::<WaitStrategy>(), Ok(WaitStrategy::Yield));
        for w in ["block", "spin", "yield", "hybrid:20"] {
            assert_eq!(
                w.parse::<WaitStrategy>().map(|s| s.to_string()),
                Ok(w.into())
            );
        }
        assert_eq!(
            "hybrid:20".parse::<WaitStrategy>(),
            Ok(WaitStrategy::Hybrid { spin_ns: 20_000 })
        );
        assert!("hybrid:x".parse::<WaitStrategy>().is_err());
        assert!("nap".parse::<WaitStrategy>().is_err());
    }

    #[test]
    fn pubsub_round_trip_and_clean_after_drop() {
        let run = run_id();
        {
            let node = Node::new(run, "test").unwrap();
            let _services = node.create_services(&RunLimits::default()).unwrap();
            let out = node.outbox::<TickMsg>().unwrap();
            let inbox = node.inbox::<TickMsg>().unwrap();
            assert!(!leftovers(run).is_empty(), "resources visible while alive");
            for strategy in [
                WaitStrategy::Block,
                WaitStrategy::Spin,
                WaitStrategy::Yield,
                WaitStrategy::Hybrid { spin_ns: 1000 },
            ] {
                for tick in 0..20u64 {
                    let msg = TickMsg {
                        header: Header::new(
                            wire::stage::ORCHESTRATOR,
                            run,
                            tick,
                            tick as f64 * 0.01,
                        ),
                        kind: wire::tick_kind::STEP,
                        reserved: 0,
                        arg: [1.0, 2.0, 3.0, 4.0],
                    };
                    assert_eq!(out.send(msg).unwrap().delivered, 1);
                    let got = inbox
                        .recv(strategy, Some(Instant::now() + Duration::from_secs(2)))
                        .unwrap()
                        .expect("sample");
                    assert_eq!(got.header.tick, tick);
                    assert_eq!(got.header.protocol, wire::PROTOCOL_VERSION);
                    assert!(got.header.publish_ns > 0);
                    assert_eq!(got.arg, msg.arg);
                }
            }
            // Deadline without sample.
            let t0 = Instant::now();
            let none = inbox
                .recv(WaitStrategy::Block, Some(t0 + Duration::from_millis(20)))
                .unwrap();
            assert!(none.is_none());
            assert!(t0.elapsed() >= Duration::from_millis(20));
        }
        let left = leftovers(run);
        assert!(left.is_empty(), "leftovers after drop: {left:#?}");
        // Tests run one at a time: the domain is idle now, leave /dev/shm empty.
        release_idle_domain();
    }

    #[test]
    fn services_admit_exactly_the_runs_processes_and_observers_apart() {
        let run = run_id();
        {
            let owner = Node::new(run, "orchestrator").unwrap();
            let _services = owner.create_services(&RunLimits::default()).unwrap();
            let ticks = owner.outbox::<TickMsg>().unwrap();
            let plant = Node::new(run, "plant").unwrap();
            let _inbox = plant.inbox::<TickMsg>().unwrap();
            // tick: the orchestrator and the plant, nobody else.
            let foreign = Node::new(run, "foreign").unwrap();
            let e = foreign
                .inbox::<TickMsg>()
                .err()
                .expect("a third node is refused");
            assert!(
                e.to_string().contains("telemetry"),
                "the refusal names the way in: {e}"
            );
            // Observers have their own lossy service: a full queue never fails the sender.
            let telemetry = owner.outbox::<TelemetryMsg>().unwrap();
            let watch = foreign.observe().unwrap();
            for tick in 0..(2 * OBSERVER_BUFFER) as u64 {
                let mut m = TelemetryMsg::default();
                m.header.tick = tick;
                telemetry.send(m).expect("lossy send never overflows");
            }
            let first = watch.try_recv().unwrap().expect("queued");
            assert_eq!(
                first.header.tick, OBSERVER_BUFFER as u64,
                "oldest overwritten"
            );
            drop(ticks);
        }
        assert!(leftovers(run).is_empty());
        release_idle_domain();
    }

    #[test]
    fn overflow_is_reported_not_overwritten() {
        let run = run_id();
        {
            let node = Node::new(run, "test").unwrap();
            let _services = node.create_services(&RunLimits::default()).unwrap();
            let out = node.outbox::<CommandMsg>().unwrap();
            let inbox = node.inbox::<CommandMsg>().unwrap();
            let mut msg = CommandMsg::default();
            for tick in 0..SUBSCRIBER_BUFFER as u64 {
                msg.header.tick = tick;
                out.send(msg).unwrap();
            }
            msg.header.tick = 999;
            let e = out.send(msg).unwrap_err();
            assert!(
                matches!(
                    e,
                    TransportError::Overflow {
                        delivered: 0,
                        subscribers: 1,
                        ..
                    }
                ),
                "{e}"
            );
            // The queued samples are intact and in order; the overflowing one is absent.
            for tick in 0..SUBSCRIBER_BUFFER as u64 {
                assert_eq!(inbox.try_recv().unwrap().unwrap().header.tick, tick);
            }
            assert!(inbox.try_recv().unwrap().is_none());
        }
        assert!(leftovers(run).is_empty());
        release_idle_domain();
    }

    /// Same layout as `TickMsg`, but the type identity of another protocol version.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("quadpipe.v0.TickMsg")]
    struct OldTickMsg {
        header: Header,
        kind: u32,
        reserved: u32,
        arg: [f64; 4],
    }

    #[test]
    fn version_mismatch_is_refused() {
        let run = run_id();
        {
            let node = Node::new(run, "test").unwrap();
            let _services = node.create_services(&RunLimits::default()).unwrap();
            let _current = node.outbox::<TickMsg>().unwrap();
            let name = wire::service_name(run, Topic::Tick);
            let err = node
                .pubsub::<OldTickMsg>(&name)
                .expect_err("must be refused");
            let text = err.to_string();
            eprintln!("version mismatch error: {text}");
            assert!(text.contains("IncompatibleTypes"), "{text}");
            assert!(text.contains("quadpipe.v0.TickMsg"), "{text}");
            assert!(text.contains(&name), "{text}");
        }
        assert!(leftovers(run).is_empty());
        release_idle_domain();
    }
}
