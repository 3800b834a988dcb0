//! iceoryx2 plumbing shared by the processes of a run: nodes bound to the run's resource prefix,
//! services created by their owner (an existing service is an error, not a silent open) and
//! marked with the run id, and opened by the others (verifying the run id).

use std::fmt::Debug;
use std::path::Path;
use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeCreationFailure};
use iceoryx2::port::listener::{Listener, ListenerCreateError};
use iceoryx2::port::notifier::{Notifier, NotifierCreateError};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeDefinitionError, AttributeKey, AttributeValue};
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError};
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeCreateError, PublishSubscribeOpenError};
use iceoryx2::service::port_factory::{event as event_factory, publish_subscribe as pubsub_factory};

use crate::names::{RUN_ID_ATTRIBUTE, RunIdentity};

/// A failure setting up communication. Each variant names the service (or node) and keeps
/// iceoryx2's own error as its [`std::error::Error::source`]; the message shows it too, the
/// way iceoryx2 spells it (`ExceedsMaxSupportedPublishers`, ...), since that is what its
/// documentation and issues search for.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The node name is not a valid iceoryx2 node name.
    #[error("node: bad node name {name}: {source:?}")]
    NodeName {
        /// The name asked for.
        name: String,
        /// iceoryx2's reason.
        source: SemanticStringError,
    },
    /// iceoryx2 could not create the node.
    #[error("node: cannot create node {name}: {source:?}")]
    Node {
        /// The node's name.
        name: String,
        /// iceoryx2's reason.
        source: NodeCreationFailure,
    },
    /// The run's shared-memory files could not be made owner-only.
    #[error("node: cannot restrict {dir}: {source}")]
    Restrict {
        /// The directory.
        dir: String,
        /// The file-system error.
        source: std::io::Error,
    },
    /// The service name is not a valid iceoryx2 service name.
    #[error("{service}: bad service name: {source:?}")]
    ServiceName {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: iceoryx2::service::service_name::ServiceNameError,
    },
    /// The run-id attribute's key or value is not a valid iceoryx2 string.
    #[error("{service}: bad run attribute: {source:?}")]
    Name {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: SemanticStringError,
    },
    /// The run-id attribute could not be defined or required.
    #[error("{service}: {source:?}")]
    Attribute {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: AttributeDefinitionError,
    },
    /// The service exists already: another process owns it. A run never shares a service it
    /// should own (a second plant, a stale run, an intruder).
    #[error("{service}: already exists: another process owns this service (refusing to share it)")]
    AlreadyExists {
        /// The service.
        service: String,
    },
    /// A publish-subscribe service could not be created.
    #[error("{service}: cannot create: {source:?}")]
    CreatePubSub {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: PublishSubscribeCreateError,
    },
    /// A publish-subscribe service could not be opened (or did not appear before the timeout:
    /// `DoesNotExist`).
    #[error("{service}: cannot open: {source:?}")]
    OpenPubSub {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: PublishSubscribeOpenError,
    },
    /// An event service could not be created.
    #[error("{service}: cannot create: {source:?}")]
    CreateEvent {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: EventCreateError,
    },
    /// An event service could not be opened (or did not appear before the timeout).
    #[error("{service}: cannot open: {source:?}")]
    OpenEvent {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: EventOpenError,
    },
    /// No publisher: most often a second publisher on a one-writer service.
    #[error("{service}: cannot create publisher: {source:?} (is another process already publishing here?)")]
    Publisher {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: PublisherCreateError,
    },
    /// No subscriber.
    #[error("{service}: cannot create subscriber: {source:?}")]
    Subscriber {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: SubscriberCreateError,
    },
    /// No notifier.
    #[error("{service}: cannot create notifier: {source:?}")]
    Notifier {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: NotifierCreateError,
    },
    /// No listener.
    #[error("{service}: cannot create listener: {source:?}")]
    Listener {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        source: ListenerCreateError,
    },
}

impl IpcError {
    /// Whether the service did not exist (yet): its owner has not created it.
    pub fn is_absent(&self) -> bool {
        matches!(
            self,
            IpcError::OpenPubSub { source: PublishSubscribeOpenError::DoesNotExist, .. }
                | IpcError::OpenEvent { source: EventOpenError::DoesNotExist, .. }
        )
    }

    /// The service (or `node`) the failure is about.
    pub fn service(&self) -> &str {
        match self {
            IpcError::NodeName { .. } | IpcError::Node { .. } | IpcError::Restrict { .. } => "node",
            IpcError::ServiceName { service, .. }
            | IpcError::Name { service, .. }
            | IpcError::Attribute { service, .. }
            | IpcError::AlreadyExists { service }
            | IpcError::CreatePubSub { service, .. }
            | IpcError::OpenPubSub { service, .. }
            | IpcError::CreateEvent { service, .. }
            | IpcError::OpenEvent { service, .. }
            | IpcError::Publisher { service, .. }
            | IpcError::Subscriber { service, .. }
            | IpcError::Notifier { service, .. }
            | IpcError::Listener { service, .. } => service,
        }
    }
}

/// A node of this run (signal handling is the caller's: see [`crate::wait`]). Afterwards the
/// run's shared-memory files are owner-only (see [`restrict_to_owner`]).
pub fn node(run: &RunIdentity, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let node_name = NodeName::new(name).map_err(|source| IpcError::NodeName { name: name.to_string(), source })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&run.iceoryx_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|source| IpcError::Node { name: name.to_string(), source })?;
    restrict_to_owner(run, Path::new(SHM_DIR)).map_err(|source| IpcError::Restrict { dir: SHM_DIR.to_string(), source })?;
    Ok(node)
}

/// Where iceoryx2 0.10 puts its POSIX shared memory on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// Removes group and other access from every file of this run in `dir`; returns how many it
/// changed. iceoryx2 0.10 creates every data segment owner-only (0600) except the 16-byte node
/// counter `*_node.<version>.global_mgmt`, which it opens to everyone (0666) by design; a run
/// needs no other user, so the first node of each process closes it (the window between its
/// creation and this call is the one moment another user could open it). docs/protocol.md.
pub fn restrict_to_owner(run: &RunIdentity, dir: &Path) -> std::io::Result<usize> {
    use std::os::unix::fs::PermissionsExt;
    let prefix = run.resource_prefix();
    let mut changed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(0) };
    for e in entries.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0 {
            std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(mode & 0o700))?;
            changed += 1;
        }
    }
    Ok(changed)
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|source| IpcError::ServiceName { service: name.to_string(), source })
}

fn run_key_value(run: &RunIdentity, name: &str) -> Result<(AttributeKey, AttributeValue), IpcError> {
    let bad = |source| IpcError::Name { service: name.to_string(), source };
    Ok((RUN_ID_ATTRIBUTE.try_into().map_err(bad)?, run.id().try_into().map_err(bad)?))
}

fn run_attribute(run: &RunIdentity, name: &str) -> Result<AttributeSpecifier, IpcError> {
    let (key, value) = run_key_value(run, name)?;
    AttributeSpecifier::new().define(&key, &value).map_err(|source| IpcError::Attribute { service: name.to_string(), source })
}

fn run_verifier(run: &RunIdentity, name: &str) -> Result<AttributeVerifier, IpcError> {
    let (key, value) = run_key_value(run, name)?;
    AttributeVerifier::new().require(&key, &value).map_err(|source| IpcError::Attribute { service: name.to_string(), source })
}

/// Quality of service of a publish-subscribe service.
#[derive(Clone, Copy, Debug)]
pub struct PubSubQos {
    /// Publishers allowed (1: the service has one owner-writer).
    pub max_publishers: usize,
    /// Subscribers allowed.
    pub max_subscribers: usize,
    /// Per-subscriber queue length.
    pub buffer: usize,
    /// Samples a late subscriber receives.
    pub history: usize,
}

/// A publish-subscribe service handle.
pub type PubSub<T> = pubsub_factory::PortFactory<ipc::Service, T, ()>;
/// An event service handle.
pub type Event = event_factory::PortFactory<ipc::Service>;

/// Creates a publish-subscribe service this process owns. An existing service of the same
/// name in this run is an error (someone else got there first).
pub fn create_pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    run: &RunIdentity,
    name: &str,
    qos: PubSubQos,
) -> Result<PubSub<T>, IpcError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .subscriber_max_buffer_size(qos.buffer)
        .history_size(qos.history)
        .max_nodes(qos.max_subscribers + qos.max_publishers + 2)
        .create_with_attributes(&run_attribute(run, name)?)
        .map_err(|source| match source {
            PublishSubscribeCreateError::AlreadyExists => IpcError::AlreadyExists { service: name.to_string() },
            source => IpcError::CreatePubSub { service: name.to_string(), source },
        })
}

/// Opens a publish-subscribe service of this run, retrying until it exists or `timeout`.
pub fn open_pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    run: &RunIdentity,
    name: &str,
    timeout: Duration,
) -> Result<PubSub<T>, IpcError> {
    let sname = service_name(name)?;
    let verifier = run_verifier(run, name)?;
    let start = Instant::now();
    loop {
        match node.service_builder(&sname).publish_subscribe::<T>().open_with_attributes(&verifier) {
            Ok(s) => return Ok(s),
            Err(PublishSubscribeOpenError::DoesNotExist) if start.elapsed() < timeout => {
                std::thread::sleep(Duration::from_millis(5))
            }
            Err(source) => return Err(IpcError::OpenPubSub { service: name.to_string(), source }),
        }
    }
}

/// Creates an event service this process owns.
pub fn create_event(
    node: &Node<ipc::Service>,
    run: &RunIdentity,
    name: &str,
    max_notifiers: usize,
    max_listeners: usize,
) -> Result<Event, IpcError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(max_notifiers)
        .max_listeners(max_listeners)
        .max_nodes(max_notifiers + max_listeners + 2)
        .event_id_max_value(4095)
        .create_with_attributes(&run_attribute(run, name)?)
        .map_err(|source| IpcError::CreateEvent { service: name.to_string(), source })
}

/// Opens an event service of this run, retrying until it exists or `timeout`.
pub fn open_event(node: &Node<ipc::Service>, run: &RunIdentity, name: &str, timeout: Duration) -> Result<Event, IpcError> {
    let sname = service_name(name)?;
    let verifier = run_verifier(run, name)?;
    let start = Instant::now();
    loop {
        match node.service_builder(&sname).event().open_with_attributes(&verifier) {
            Ok(s) => return Ok(s),
            Err(EventOpenError::DoesNotExist) if start.elapsed() < timeout => std::thread::sleep(Duration::from_millis(5)),
            Err(source) => return Err(IpcError::OpenEvent { service: name.to_string(), source }),
        }
    }
}

/// A publisher on `service`.
pub fn publisher<T: Debug + ZeroCopySend + 'static>(
    service: &PubSub<T>,
    name: &str,
) -> Result<Publisher<ipc::Service, T, ()>, IpcError> {
    service.publisher_builder().create().map_err(|source| IpcError::Publisher { service: name.to_string(), source })
}

/// A subscriber on `service`.
pub fn subscriber<T: Debug + ZeroCopySend + 'static>(
    service: &PubSub<T>,
    name: &str,
) -> Result<Subscriber<ipc::Service, T, ()>, IpcError> {
    service.subscriber_builder().create().map_err(|source| IpcError::Subscriber { service: name.to_string(), source })
}

/// A notifier on `service`.
pub fn notifier(service: &Event, name: &str) -> Result<Notifier<ipc::Service>, IpcError> {
    service.notifier_builder().create().map_err(|source| IpcError::Notifier { service: name.to_string(), source })
}

/// A listener on `service`.
pub fn listener(service: &Event, name: &str) -> Result<Listener<ipc::Service>, IpcError> {
    service.listener_builder().create().map_err(|source| IpcError::Listener { service: name.to_string(), source })
}

/// Publishes one value (copy into a loaned sample).
#[inline]
pub fn send<T: Debug + ZeroCopySend + Copy + 'static>(publisher: &Publisher<ipc::Service, T, ()>, value: T) -> bool {
    match publisher.loan_uninit() {
        Ok(sample) => sample.write_payload(value).send().is_ok(),
        Err(_) => false,
    }
}

/// Receives every queued sample, keeping the newest (`None` if the queue was empty).
#[inline]
pub fn receive_latest<T: Debug + ZeroCopySend + Copy + 'static>(subscriber: &Subscriber<ipc::Service, T, ()>) -> Option<T> {
    let mut latest = None;
    while let Ok(Some(sample)) = subscriber.receive() {
        latest = Some(*sample.payload());
    }
    latest
}
