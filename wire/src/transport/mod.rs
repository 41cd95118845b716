//! Typed helpers over iceoryx2 so that stage binaries stay thin, over
//! either of two service types chosen per run ([`WakeEvent`]):
//! `ipc::Service` (iceoryx2's default, a unix datagram socket wakes a
//! blocked receiver; what the Python bindings speak) or [`Futex`] (the same
//! with a futex-based semaphore; only this project's Rust processes).
//!
//! * [`Node`]: one iceoryx2 node per process, named `quadpipe-v1-<run>-<stage>`.
//! * [`Outbox<T>`]: publisher of one topic + event notifier (wakes blocked receivers).
//! * [`Inbox<T>`]: subscriber + event listener, opened by the one builder
//!   [`Node::inbox`] (polled, watcher); [`Inbox::recv`] waits per [`WaitStrategy`].
//! * [`TransportError`]: what failed where, with iceoryx2's error as its source.
//! * [`cleanup_dead_nodes`], [`leftovers`]: housekeeping after crashes / for tests,
//!   including nodes a process was killed while creating ([`HalfCreatedNode`])
//!   and node files whose owner is dead, whatever their state ([`orphan_nodes`]).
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
use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::Service;

use crate::wire::{
    self, monotonic_ns, CommandMsg, EstimateMsg, MeasurementMsg, RunLimits, TelemetryMsg, TickMsg,
    Topic, WireMsg, OBSERVER_BUFFER,
};

mod clean;
mod error;
mod futex;
mod orphans;
mod ports;
#[cfg(test)]
mod tests;

pub use clean::{
    cleanup_dead_nodes, half_created_nodes, leftovers, node_dir, release_idle_domain,
    remove_half_created_nodes, remove_stuck_dynamic_segments, HalfCreatedNode,
};
pub use orphans::{
    orphan_nodes, remove_orphan_nodes, OrphanNode, OrphanReport, OrphanScope, RemoveFailure,
};
pub use ports::{Inbox, Outbox, Sent};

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
type IoxNode<S> = iceoryx2::node::Node<S>;
type EventFactory<S> = iceoryx2::service::port_factory::event::PortFactory<S>;

pub use error::TransportError;
pub use futex::Futex;
pub use quad_common::wait::{WaitStrategy, WakeEvent};

/// The iceoryx2 name of service `name`, or [`TransportError::ServiceName`]
/// naming the payload `type_name`.
fn iox_service_name(
    name: &str,
    type_name: impl FnOnce() -> String,
) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|source| TransportError::ServiceName {
        service: name.to_string(),
        type_name: type_name(),
        source,
    })
}

/// The services of one run, created by their one owner (the orchestrator)
/// before any stage starts, with exactly the ports and nodes the run's
/// processes need ([`RunLimits`]); every other process only opens them.
/// Dropping this (and every port) removes them.
pub struct RunServices {
    _held: Vec<Box<dyn std::any::Any>>,
    _node: Box<dyn std::any::Any>,
}

/// One value per iceoryx2 service type: [`WakeEvent::Socket`] is
/// `ipc::Service`, [`WakeEvent::Futex`] is [`Futex`].
pub(super) enum ByEvent<A, B> {
    Socket(A),
    Futex(B),
}

/// `on_event!(value, |x| body)`: `body` for whichever service type `value`
/// (a [`ByEvent`] or a reference to one) holds, `x` bound to its content.
macro_rules! on_event {
    ($v:expr, |$x:ident| $body:expr) => {
        match $v {
            $crate::transport::ByEvent::Socket($x) => $body,
            $crate::transport::ByEvent::Futex($x) => $body,
        }
    };
}
pub(super) use on_event;

/// One iceoryx2 node per process. Ports created from it keep it alive.
pub struct Node {
    node: ByEvent<Rc<IoxNode<Ipc>>, Rc<IoxNode<Futex>>>,
    run_id: u64,
    name: String,
}

impl Node {
    /// Creates the node `quadpipe-v1-<run hex>-<stage_name>` (see
    /// [`wire::node_name`]) of the service type that `event` names; every
    /// process of a run must use the same `event`.
    /// iceoryx2 removes stale resources of dead nodes while creating a node.
    pub fn new(run_id: u64, stage_name: &str, event: WakeEvent) -> Result<Self, TransportError> {
        quiet_iceoryx2_logs();
        let name = wire::node_name(run_id, stage_name);
        let node = match event {
            WakeEvent::Socket => ByEvent::Socket(Rc::new(create_node::<Ipc>(&name)?)),
            WakeEvent::Futex => ByEvent::Futex(Rc::new(create_node::<Futex>(&name)?)),
        };
        Ok(Self { node, run_id, name })
    }

    /// The run this node belongs to.
    pub fn run_id(&self) -> u64 {
        self.run_id
    }

    /// The node's iceoryx2 name, `quadpipe-v1-<run hex>-<stage_name>`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The event this node's ports wake with.
    pub fn event(&self) -> WakeEvent {
        match self.node {
            ByEvent::Socket(_) => WakeEvent::Socket,
            ByEvent::Futex(_) => WakeEvent::Futex,
        }
    }

    /// Whether SIGINT/SIGTERM arrived (iceoryx2's handler; a syscall-free check
    /// of its flag after the first call).
    pub fn terminated(&self) -> bool {
        on_event!(&self.node, |n| n.wait(Duration::ZERO).is_err())
    }

    /// Publisher of `T::TOPIC` for this run.
    pub fn outbox<T: WireMsg + ZeroCopySend>(&self) -> Result<Outbox<T>, TransportError> {
        Outbox::open(self, &wire::service_name(self.run_id, T::TOPIC), T::TOPIC)
    }

    /// Subscriber of `T::TOPIC` for this run, opened by [`InboxBuilder::open`]:
    /// by default with a listener to block on and the topic's queue depth
    /// ([`SUBSCRIBER_BUFFER`]; [`OBSERVER_BUFFER`] for the observers'
    /// lossy `telemetry`, whose oldest samples are overwritten when full).
    ///
    /// ```no_run
    /// # use quad_wire::transport::{Node, WakeEvent};
    /// # use quad_wire::wire::{CommandMsg, TickMsg};
    /// # fn main() -> Result<(), quad_wire::TransportError> {
    /// let node = Node::new(0x1234, "plant", WakeEvent::Socket)?;
    /// let ticks = node.inbox::<TickMsg>().open()?;
    /// let commands = node.inbox::<CommandMsg>().polled().open()?;
    /// # Ok(()) }
    /// ```
    pub fn inbox<T: WireMsg + ZeroCopySend>(&self) -> InboxBuilder<'_, T> {
        let depth = match T::TOPIC.lossy() {
            true => OBSERVER_BUFFER,
            false => SUBSCRIBER_BUFFER,
        };
        InboxBuilder {
            node: self,
            listener: true,
            depth,
            _payload: std::marker::PhantomData,
        }
    }

    /// Create every service of the run with the run's limits (the owner,
    /// the orchestrator, does this once, before it starts the stages).
    pub fn create_services(&self, limits: &RunLimits) -> Result<RunServices, TransportError> {
        on_event!(&self.node, |n| Ok(RunServices {
            _held: create_services_of(n, self.run_id, limits)?,
            _node: Box::new(n.clone()),
        }))
    }
}

/// How [`Node::inbox`] subscribes: with or without a listener, how deep a queue.
#[must_use = "an InboxBuilder subscribes only when opened"]
pub struct InboxBuilder<'a, T> {
    node: &'a Node,
    listener: bool,
    depth: usize,
    _payload: std::marker::PhantomData<T>,
}

impl<T: WireMsg + ZeroCopySend> InboxBuilder<'_, T> {
    /// Without a listener, for samples that are normally queued before they
    /// are looked for (the orchestrator's copies of the measurement and
    /// estimate, the stages' copies of the command). Publishers then wake one
    /// listener fewer: a syscall saved per sample. [`Inbox::recv`] on it
    /// polls (yielding the core between polls).
    pub fn polled(mut self) -> Self {
        self.listener = false;
        self
    }

    /// With a [`WATCHER_BUFFER`]-deep queue, for a process that is not in
    /// the lockstep chain and may lag behind it (the stand-by controller).
    pub fn watcher(mut self) -> Self {
        self.depth = WATCHER_BUFFER;
        self
    }

    /// Subscribe (and, unless [`InboxBuilder::polled`], attach the listener).
    pub fn open(self) -> Result<Inbox<T>, TransportError> {
        let name = wire::service_name(self.node.run_id, T::TOPIC);
        Inbox::open(self.node, &name, self.listener, self.depth)
    }
}

/// The iceoryx2 node `name` of service type `S`, with its signal handler installed.
fn create_node<S: Service>(name: &str) -> Result<IoxNode<S>, TransportError> {
    let node_name = NodeName::new(name).map_err(|source| TransportError::NodeName {
        node: name.to_string(),
        source,
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .create::<S>()
        .map_err(|source| TransportError::Node {
            node: name.to_string(),
            source,
        })?;
    // iceoryx2 installs its SIGINT/SIGTERM handler lazily, at the first
    // termination check (`Node::wait`). A process that never waited long
    // enough to check (a yielding stage in lockstep polls only a few times
    // per sample) was killed by the default action of the parent-death
    // SIGTERM and left its node behind: install the handler now.
    if node.wait(Duration::ZERO).is_err() {
        return Err(TransportError::NodeTerminated {
            node: name.to_string(),
        });
    }
    Ok(node)
}

/// Every pub/sub and event service of run `run_id`, created by `node`.
fn create_services_of<S: Service + 'static>(
    node: &IoxNode<S>,
    run_id: u64,
    limits: &RunLimits,
) -> Result<Vec<Box<dyn std::any::Any>>, TransportError> {
    let mut held: Vec<Box<dyn std::any::Any>> = vec![
        Box::new(create_pubsub::<S, TickMsg>(node, run_id, limits)?),
        Box::new(create_pubsub::<S, MeasurementMsg>(node, run_id, limits)?),
        Box::new(create_pubsub::<S, EstimateMsg>(node, run_id, limits)?),
        Box::new(create_pubsub::<S, CommandMsg>(node, run_id, limits)?),
        Box::new(create_pubsub::<S, TelemetryMsg>(node, run_id, limits)?),
    ];
    for topic in Topic::ALL {
        held.push(Box::new(create_event(node, run_id, topic, limits)?));
    }
    Ok(held)
}

fn create_pubsub<S: Service, P: WireMsg + ZeroCopySend>(
    node: &IoxNode<S>,
    run_id: u64,
    l: &RunLimits,
) -> Result<PubSubFactory<S, P, ()>, TransportError> {
    let topic = P::TOPIC;
    let name = wire::service_name(run_id, topic);
    let sn = iox_service_name(&name, wire::type_name_of::<P>)?;
    node.service_builder(&sn)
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
        .map_err(|source| TransportError::Create {
            service: name.clone(),
            type_name: wire::type_name_of::<P>(),
            source,
        })
}

fn create_event<S: Service>(
    node: &IoxNode<S>,
    run_id: u64,
    topic: Topic,
    l: &RunLimits,
) -> Result<EventFactory<S>, TransportError> {
    let name = wake_name(&wire::service_name(run_id, topic));
    let sn = iox_service_name(&name, || EVENT_TYPE.into())?;
    node.service_builder(&sn)
        .event()
        .max_notifiers(topic.max_publishers(l))
        .max_listeners(topic.max_subscribers(l))
        .max_nodes(topic.max_nodes(l))
        .create()
        .map_err(|source| TransportError::CreateEvent {
            service: name.clone(),
            source,
        })
}

/// What [`TransportError::ServiceName`] names as the payload of an event service.
const EVENT_TYPE: &str = "event";

/// Opens the pub/sub service `name` (created by the run's owner, see
/// [`Node::create_services`]); its limits are the owner's.
pub(super) fn open_pubsub<S: Service, P: core::fmt::Debug + ZeroCopySend>(
    node: &IoxNode<S>,
    name: &str,
) -> Result<PubSubFactory<S, P, ()>, TransportError> {
    let sn = iox_service_name(name, wire::type_name_of::<P>)?;
    node.service_builder(&sn)
        .publish_subscribe::<P>()
        .open()
        .map_err(|source| TransportError::Open {
            service: name.to_string(),
            type_name: wire::type_name_of::<P>(),
            source,
        })
}

/// Opens the wake-up event service of `service`.
pub(super) fn open_event<S: Service>(
    node: &IoxNode<S>,
    service: &str,
) -> Result<EventFactory<S>, TransportError> {
    let name = wake_name(service);
    let sn = iox_service_name(&name, || EVENT_TYPE.into())?;
    node.service_builder(&sn)
        .event()
        .open()
        .map_err(|source| TransportError::OpenEvent {
            service: name.clone(),
            source,
        })
}

/// The wake-up event service that goes with pub/sub service `service`.
fn wake_name(service: &str) -> String {
    format!("{service}/wake")
}

/// The default `Config` (no config file) makes iceoryx2 warn on first use; keep
/// warnings unless `IOX2_LOG_LEVEL` says otherwise, but drop that one by
/// defaulting to `Error`.
fn quiet_iceoryx2_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// A run id that is unique on this machine: pid in the high bits, ns clock in the low.
pub fn unique_run_id() -> u64 {
    ((std::process::id() as u64) << 40) ^ (monotonic_ns() & ((1u64 << 40) - 1))
}
