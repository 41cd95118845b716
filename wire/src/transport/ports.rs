//! The ports: [`Outbox`] (publisher and notifier) and [`Inbox`] (subscriber
//! and listener, [`Inbox::recv`] waiting per [`WaitStrategy`]).

use std::rc::Rc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use iceoryx2::service::Service;

use super::{
    cleanup_dead_nodes, on_event, open_event, open_pubsub, ByEvent, EventFactory, Futex, IoxNode,
    Ipc, Node, TransportError, WaitStrategy,
};
use crate::wire::{monotonic_ns, Topic, WireMsg};

/// The iceoryx2 ports of an [`Outbox`] of service type `S`.
struct OutPorts<S: Service, T: WireMsg + ZeroCopySend> {
    // field order = drop order: ports before their services, node last.
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
    service: PubSubFactory<S, T, ()>,
    _event: EventFactory<S>,
    _node: Rc<IoxNode<S>>,
}

impl<S: Service, T: WireMsg + ZeroCopySend> OutPorts<S, T> {
    fn open(node: &Rc<IoxNode<S>>, name: &str) -> Result<Self, TransportError> {
        let service = open_pubsub::<S, T>(node, name)?;
        let event = open_event(node, name)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| TransportError::Publisher {
                service: name.to_string(),
                source,
            })?;
        let notifier =
            event
                .notifier_builder()
                .create()
                .map_err(|source| TransportError::Notifier {
                    service: name.to_string(),
                    source,
                })?;
        Ok(Self {
            publisher,
            notifier,
            service,
            _event: event,
            _node: node.clone(),
        })
    }

    fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Loan, write, stamp `publish_ns` last, send, notify if asked:
    /// (subscribers delivered to, `publish_ns`), or what failed on `service`.
    fn publish(
        &self,
        value: T,
        notify: bool,
        service: &str,
    ) -> Result<(usize, u64), TransportError> {
        let service = || service.to_string();
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| TransportError::Loan {
                service: service(),
                source,
            })?;
        let mut sample = sample.write_payload(value);
        let publish_ns = monotonic_ns();
        sample.payload_mut().header_mut().publish_ns = publish_ns;
        let delivered = sample.send().map_err(|source| TransportError::Send {
            service: service(),
            source,
        })?;
        if notify {
            self.notifier
                .notify()
                .map_err(|source| TransportError::Notify {
                    service: service(),
                    source,
                })?;
        }
        Ok((delivered, publish_ns))
    }
}

/// Publisher side of one topic.
pub struct Outbox<T: WireMsg + ZeroCopySend> {
    ports: ByEvent<OutPorts<Ipc, T>, OutPorts<Futex, T>>,
    name: String,
    notify: bool,
    /// Observers' topic: no delivery check (see [`Topic::lossy`]).
    lossy: bool,
}

impl<T: WireMsg + ZeroCopySend> Outbox<T> {
    pub(super) fn open(node: &Node, name: &str, topic: Topic) -> Result<Self, TransportError> {
        let ports = match &node.node {
            ByEvent::Socket(n) => ByEvent::Socket(OutPorts::open(n, name)?),
            ByEvent::Futex(n) => ByEvent::Futex(OutPorts::open(n, name)?),
        };
        Ok(Self {
            ports,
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
        on_event!(&self.ports, |p| p.subscribers())
    }

    /// Zero-copy send: loan a slot in shared memory, write `value` into it, stamp
    /// `header.publish_ns` (CLOCK_MONOTONIC) last, publish, notify. Returns the
    /// number of subscribers it was delivered to and the `publish_ns` stamped.
    /// Never inlined: `orchestrator cost` counts a stage's send by this symbol.
    #[inline(never)]
    pub fn send(&self, value: T) -> Result<Sent, TransportError> {
        let (delivered, publish_ns) =
            on_event!(&self.ports, |p| p.publish(value, self.notify, &self.name))?;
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

/// The iceoryx2 ports of an [`Inbox`] of service type `S`.
struct InPorts<S: Service, T: WireMsg + ZeroCopySend> {
    subscriber: Subscriber<S, T, ()>,
    listener: Option<Listener<S>>,
    service: PubSubFactory<S, T, ()>,
    _event: EventFactory<S>,
    node: Rc<IoxNode<S>>,
}

impl<S: Service, T: WireMsg + ZeroCopySend> InPorts<S, T> {
    fn open(
        node: &Rc<IoxNode<S>>,
        name: &str,
        with_listener: bool,
        buffer: usize,
    ) -> Result<Self, TransportError> {
        let service = open_pubsub::<S, T>(node, name)?;
        let event = open_event(node, name)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|source| TransportError::Subscriber {
                service: name.to_string(),
                source,
            })?;
        let listener = match with_listener {
            true => Some(event.listener_builder().create().map_err(|source| {
                TransportError::Listener {
                    service: name.to_string(),
                    source,
                }
            })?),
            false => None,
        };
        Ok(Self {
            subscriber,
            listener,
            service,
            _event: event,
            node: node.clone(),
        })
    }

    /// One sample of `service` if one is queued (copied out, slot released at once).
    fn try_recv(&self, service: &str) -> Result<Option<T>, TransportError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(source) => Err(TransportError::Receive {
                service: service.to_string(),
                source,
            }),
        }
    }

    /// Sleep on the listener for at most `slice` (without one: yield the core once).
    fn wait(&self, slice: Duration) -> Result<(), ListenerWaitError> {
        match &self.listener {
            Some(listener) => listener.timed_wait(|_| {}, slice).map(|_| ()),
            None => {
                std::thread::yield_now();
                Ok(())
            }
        }
    }

    fn terminated(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// Takes every notification queued on the listener (without waiting):
    /// how many times a sender notified it.
    #[cfg(test)]
    fn take_wakeups(&self) -> Result<u64, ListenerWaitError> {
        let Some(listener) = &self.listener else {
            return Ok(0);
        };
        let mut n = 0;
        listener.try_wait(|a| n += a.count)?;
        Ok(n)
    }
}

/// Subscriber side of one topic.
pub struct Inbox<T: WireMsg + ZeroCopySend> {
    ports: ByEvent<InPorts<Ipc, T>, InPorts<Futex, T>>,
    name: String,
    /// `publish_ns` of the last sample [`Inbox::recv`] returned (0: none yet),
    /// the phase a [`WaitStrategy::Ahead`] wait follows.
    last_publish_ns: std::cell::Cell<u64>,
}

/// A [`WaitStrategy::Ahead`] receiver's polling window, in ns from `now_ns`
/// (0: already open): from `lead_ns` before the next sample is due (one
/// `period_ns` after the last one's publish stamp `last_publish_ns`) to
/// `2 lead_ns` after it. `None` (block) without a previous sample or
/// with the wait not settled.
pub(crate) fn ahead_window(
    last_publish_ns: u64,
    now_ns: u64,
    lead_ns: u64,
    period_ns: u64,
) -> Option<(u64, u64)> {
    if last_publish_ns == 0 || lead_ns == 0 || period_ns == 0 {
        return None;
    }
    let due = last_publish_ns + period_ns;
    let from = due.saturating_sub(lead_ns).saturating_sub(now_ns);
    let until = (due + 2 * lead_ns).saturating_sub(now_ns);
    Some((from, until))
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
    pub(super) fn open(
        node: &Node,
        name: &str,
        with_listener: bool,
        buffer: usize,
    ) -> Result<Self, TransportError> {
        let ports = match &node.node {
            ByEvent::Socket(n) => ByEvent::Socket(InPorts::open(n, name, with_listener, buffer)?),
            ByEvent::Futex(n) => ByEvent::Futex(InPorts::open(n, name, with_listener, buffer)?),
        };
        Ok(Self {
            ports,
            name: name.to_string(),
            last_publish_ns: std::cell::Cell::new(0),
        })
    }

    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Publishers currently attached to the service.
    pub fn publishers(&self) -> usize {
        on_event!(&self.ports, |p| p
            .service
            .dynamic_config()
            .number_of_publishers())
    }

    /// Subscribers currently attached to the service (this one included).
    pub fn subscribers(&self) -> usize {
        on_event!(&self.ports, |p| p
            .service
            .dynamic_config()
            .number_of_subscribers())
    }

    fn terminated(&self) -> bool {
        on_event!(&self.ports, |p| p.terminated())
    }

    /// Takes the notifications queued on the listener: how many senders'
    /// wake-ups reached it (a test of the event itself, not of the data).
    #[cfg(test)]
    pub(super) fn take_wakeups(&self) -> Result<u64, TransportError> {
        on_event!(&self.ports, |p| p.take_wakeups()).map_err(|source| self.wait_error(source))
    }

    /// [`TransportError::Wait`] on this inbox's service.
    fn wait_error(&self, source: ListenerWaitError) -> TransportError {
        TransportError::Wait {
            service: self.name.clone(),
            source,
        }
    }

    /// Takes one sample if one is queued (copied out, slot released at once).
    /// Never inlined, as [`Outbox::send`].
    #[inline(never)]
    pub fn try_recv(&self) -> Result<Option<T>, TransportError> {
        on_event!(&self.ports, |p| p.try_recv(&self.name))
    }

    /// Takes the oldest queued sample, waiting per `strategy` until `deadline`
    /// (`None` = forever). `Ok(None)` = deadline passed without a sample.
    pub fn recv(
        &self,
        strategy: WaitStrategy,
        deadline: Option<Instant>,
    ) -> Result<Option<T>, TransportError> {
        let got = self.recv_inner(strategy, deadline)?;
        if let Some(v) = &got {
            self.last_publish_ns.set(v.header().publish_ns);
        }
        Ok(got)
    }

    /// When [`Inbox::recv`] polls instead of blocking, from `start`: `None`
    /// never, `(from, None)` from `from` on, `(from, Some(until))` in between.
    fn poll_window(
        &self,
        strategy: WaitStrategy,
        start: Instant,
    ) -> Option<(Instant, Option<Instant>)> {
        match strategy {
            WaitStrategy::Block => None,
            WaitStrategy::Spin | WaitStrategy::Yield => Some((start, None)),
            WaitStrategy::Hybrid { spin_ns } => {
                Some((start, Some(start + Duration::from_nanos(spin_ns))))
            }
            WaitStrategy::Ahead { lead_ns, period_ns } => {
                let (from, until) = ahead_window(
                    self.last_publish_ns.get(),
                    monotonic_ns(),
                    lead_ns,
                    period_ns,
                )?;
                let at = |ns: u64| start + Duration::from_nanos(ns);
                Some((at(from), Some(at(until))))
            }
        }
    }

    fn recv_inner(
        &self,
        strategy: WaitStrategy,
        deadline: Option<Instant>,
    ) -> Result<Option<T>, TransportError> {
        let start = Instant::now();
        let window = self.poll_window(strategy, start);
        let yielding = matches!(strategy, WaitStrategy::Yield | WaitStrategy::Ahead { .. });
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
            let spinning =
                window.is_some_and(|(from, until)| now >= from && until.is_none_or(|u| now < u));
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
            // Before an `ahead` window: block until it opens at the latest.
            let wake = window.map(|(from, _)| from).filter(|&f| f > now);
            // Block. A notification sent after our empty receive() is latched by
            // the event, so the wake-up cannot be lost; spurious wake-ups just loop.
            let mut slice = match deadline {
                Some(d) => (d - now).min(BLOCK_SLICE),
                None => BLOCK_SLICE,
            };
            if let Some(w) = wake {
                slice = slice.min(w - now);
            }
            // No listener: poll, giving the core away between polls.
            if let Err(e) = on_event!(&self.ports, |p| p.wait(slice)) {
                if self.terminated() {
                    return Err(TransportError::Terminated {
                        service: self.name.clone(),
                    });
                }
                return Err(self.wait_error(e));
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
