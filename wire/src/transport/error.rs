//! [`TransportError`]: what failed, on which node or service, with
//! iceoryx2's own error as the source.

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError,
};
use iceoryx2::service::service_name::ServiceNameError;

use super::SUBSCRIBER_BUFFER;

/// Transport failure, always naming the node or service concerned; where
/// iceoryx2 refused, its own error is the [`std::error::Error::source`]
/// (and is shown in the message too, since most callers print only this).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    /// `node` is not a valid iceoryx2 node name.
    #[error("cannot create iceoryx2 node '{node}': invalid node name ({source:?})")]
    NodeName {
        /// The node name asked for.
        node: String,
        /// iceoryx2's refusal.
        #[source]
        source: SemanticStringError,
    },
    /// iceoryx2 could not create the node.
    #[error("cannot create iceoryx2 node '{node}': {source}")]
    Node {
        /// The node name.
        node: String,
        /// iceoryx2's refusal.
        #[source]
        source: NodeCreationFailure,
    },
    /// SIGINT/SIGTERM arrived while the node was being created.
    #[error("cannot create iceoryx2 node '{node}': terminated (SIGINT/SIGTERM) while starting")]
    NodeTerminated {
        /// The node name.
        node: String,
    },
    /// `service` is not a valid iceoryx2 service name.
    #[error("cannot open service '{service}' with payload '{type_name}': invalid service name ({source:?})")]
    ServiceName {
        /// The service name asked for.
        service: String,
        /// The payload's iceoryx2 type name (`event` for an event service).
        type_name: String,
        /// iceoryx2's refusal.
        #[source]
        source: ServiceNameError,
    },
    /// A pub/sub service could not be opened; the message adds the common
    /// causes of the refusal.
    #[error(
        "cannot open service '{service}' with payload '{type_name}': {source}{}",
        hint_suffix(open_hint(source))
    )]
    Open {
        /// The service name.
        service: String,
        /// The payload's iceoryx2 type name.
        type_name: String,
        /// iceoryx2's refusal.
        #[source]
        source: PublishSubscribeOpenError,
    },
    /// A pub/sub service could not be created (by the run's owner).
    #[error("cannot create service '{service}' with payload '{type_name}': {source}")]
    Create {
        /// The service name.
        service: String,
        /// The payload's iceoryx2 type name.
        type_name: String,
        /// iceoryx2's refusal.
        #[source]
        source: PublishSubscribeCreateError,
    },
    /// A wake-up event service could not be opened.
    #[error(
        "cannot open event service '{service}': {source}{}",
        hint_suffix(event_open_hint(source))
    )]
    OpenEvent {
        /// The event service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: EventOpenError,
    },
    /// A wake-up event service could not be created (by the run's owner).
    #[error("cannot create event service '{service}': {source}")]
    CreateEvent {
        /// The event service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: EventCreateError,
    },
    /// The publisher of an [`Outbox`](super::Outbox) could not be created.
    #[error("cannot create publisher on service '{service}': {source}")]
    Publisher {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: PublisherCreateError,
    },
    /// The notifier of an [`Outbox`](super::Outbox) could not be created.
    #[error("cannot create notifier on service '{service}': {source}")]
    Notifier {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: NotifierCreateError,
    },
    /// The subscriber of an [`Inbox`](super::Inbox) could not be created.
    #[error("cannot create subscriber on service '{service}': {source}")]
    Subscriber {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: SubscriberCreateError,
    },
    /// The listener of an [`Inbox`](super::Inbox) could not be created.
    #[error("cannot create listener on service '{service}': {source}")]
    Listener {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: ListenerCreateError,
    },
    /// No shared-memory slot could be loaned for a sample.
    #[error("send on service '{service}' failed: loan: {source}")]
    Loan {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: LoanError,
    },
    /// A loaned sample could not be sent.
    #[error("send on service '{service}' failed: send: {source}")]
    Send {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: SendError,
    },
    /// The wake-up notification after a sample could not be sent.
    #[error("send on service '{service}' failed: notify: {source}")]
    Notify {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: NotifierNotifyError,
    },
    /// Delivered to fewer subscribers than are attached: a subscriber buffer was
    /// full, the sample was dropped for it (no queued sample was overwritten).
    #[error(
        "overflow on service '{service}': delivered to {delivered} of {subscribers} \
         subscribers (a subscriber buffer of {SUBSCRIBER_BUFFER} was full; sample dropped for it)"
    )]
    Overflow {
        /// The service name.
        service: String,
        /// Subscribers the sample reached.
        delivered: usize,
        /// Live subscribers attached.
        subscribers: usize,
    },
    /// A sample could not be received.
    #[error("receive on service '{service}' failed: {source}")]
    Receive {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: ReceiveError,
    },
    /// Waiting on the listener failed (not by a termination request).
    #[error("receive on service '{service}' failed: wait: {source}")]
    Wait {
        /// The service name.
        service: String,
        /// iceoryx2's refusal.
        #[source]
        source: ListenerWaitError,
    },
    /// SIGINT/SIGTERM arrived while waiting (iceoryx2 handles these signals;
    /// drop the ports and exit so that the resources are removed).
    #[error("termination requested while waiting on service '{service}'")]
    Terminated {
        /// The service waited on.
        service: String,
    },
}

impl TransportError {
    /// Whether this is a termination request (SIGINT/SIGTERM) rather than a
    /// failure: [`TransportError::Terminated`] or [`TransportError::NodeTerminated`].
    pub fn is_termination(&self) -> bool {
        matches!(
            self,
            TransportError::Terminated { .. } | TransportError::NodeTerminated { .. }
        )
    }
}

fn hint_suffix(hint: &str) -> String {
    if hint.is_empty() {
        String::new()
    } else {
        format!(" ({hint})")
    }
}

/// The common causes of an open refusal, for the message.
fn open_hint(e: &PublishSubscribeOpenError) -> &'static str {
    use PublishSubscribeOpenError as O;
    match e {
        O::IncompatibleTypes => {
            "the service exists with a different payload type: the peer speaks another \
             quadpipe protocol version or has a different struct layout \
             (this process speaks protocol v1)"
        }
        O::DoesNotExist => NOT_CREATED_HINT,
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

/// Why a run's service may be missing.
const NOT_CREATED_HINT: &str = "the run's services are created by the orchestrator before it \
     starts its stages: is the run still going?";

/// The common causes of an event open refusal, for the message.
fn event_open_hint(e: &EventOpenError) -> &'static str {
    match e {
        EventOpenError::DoesNotExist => NOT_CREATED_HINT,
        _ => "",
    }
}
