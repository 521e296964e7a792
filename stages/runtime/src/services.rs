//! The iceoryx2 side of a pipeline, written once: its configuration (every file prefixed by
//! the namespace), its node and service names, and the builders that open or create a
//! service with its QoS and make the ports on it.
//!
//! Every iceoryx2 service has one creator and many openers, and an opener must ask for
//! exactly what the creator configured. So every port the runtime makes (a stage's own, its
//! heartbeat, the lockstep tick and answer) is built here, from the service's [`Qos`], and
//! nowhere else.

use crate::Error;
use crate::config::StageConfig;
use crate::ports::{Gate, PortCtx, Publisher, SlicePublisher, SliceSubscriber, Subscriber};
use crate::qos::{Keep, Qos};
use crate::wire::{Element, Message, UserHeader};
use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{
    AllocationStrategy, FileName, IceoryxSend, NodeBuilder, NodeName, SemanticString,
    SignalHandlingMode, ZeroCopySend, ipc,
};
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use myoflow_schema::{Service, ServiceName};
use std::fmt::Debug;
use std::rc::Rc;

pub(crate) type Ipc = ipc::Service;

/// Most nodes (processes/stages) that may open one service.
const MAX_NODES: usize = 40;
/// Most listeners and notifiers on one event service.
const MAX_EVENT_PORTS: usize = 40;

/// The iceoryx2 configuration of a pipeline: iceoryx2's defaults, with every file it creates
/// (in /dev/shm and under /tmp/iceoryx2) prefixed `iox2_mf_<namespace>.`. Namespaces cannot
/// contain '.', so no namespace's prefix is a prefix of another's: node lists, dead-node
/// cleanup and leftover checks see exactly one pipeline.
pub fn iceoryx_config(namespace: &str) -> Result<Config, Error> {
    names_of(namespace)?;
    let mut config = Config::default();
    config.global.prefix = FileName::new(file_prefix(namespace).as_bytes()).map_err(|e| {
        Error::Config(format!(
            "namespace {namespace:?} gives no valid iceoryx2 file prefix: {e:?}"
        ))
    })?;
    Ok(config)
}

/// The schema's service names of `namespace`, or why the namespace is invalid.
pub(crate) fn names_of(namespace: &str) -> Result<ServiceName, Error> {
    ServiceName::new(namespace).map_err(|e| Error::Namespace(e.to_string()))
}

/// The file-name prefix of every iceoryx2 file of the pipeline `namespace`.
pub fn file_prefix(namespace: &str) -> String {
    format!("iox2_mf_{namespace}.")
}

/// The stage's node, `myoflow/<namespace>/<name>`, in its pipeline's configuration. The
/// runtime handles SIGINT/SIGTERM itself (`signals`), so iceoryx2's handling is off.
pub(crate) fn create_node(config: &StageConfig) -> Result<Node<Ipc>, Error> {
    let stage = config.name.as_str();
    let iox_config = iceoryx_config(&config.namespace)?;
    let node_name = NodeName::new(&format!("myoflow/{}/{}", config.namespace, config.name))
        .map_err(|e| Error::iox(stage, None, "name node", e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&iox_config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| Error::iox(stage, None, "create node", e))
}

fn iox_name(
    names: &ServiceName,
    service: Service,
    stage: &str,
) -> Result<iceoryx2::prelude::ServiceName, Error> {
    iceoryx2::prelude::ServiceName::new(&names.of(service))
        .map_err(|e| Error::iox(stage, Some(service), "name service", e))
}

/// The event service beside the data service `service`: its publishers notify, the
/// stages that wake on it listen.
fn event_service(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    stage: &str,
) -> Result<EventFactory<Ipc>, Error> {
    node.service_builder(&iox_name(names, service, stage)?)
        .event()
        .max_listeners(MAX_EVENT_PORTS)
        .max_notifiers(MAX_EVENT_PORTS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| Error::iox(stage, Some(service), "open or create event service", e))
}

/// A listener on `service`'s event service (its fd goes into the stage's epoll).
pub(crate) fn make_listener(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    stage: &str,
) -> Result<Listener<Ipc>, Error> {
    event_service(node, names, service, stage)?
        .listener_builder()
        .create()
        .map_err(|e| Error::iox(stage, Some(service), "create listener", e))
}

/// The notifier a publisher on `service` wakes its listeners with.
fn make_notifier(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: &PortCtx,
) -> Result<Notifier<Ipc>, Error> {
    event_service(node, names, service, &ctx.stage)?
        .notifier_builder()
        .create()
        .map_err(|e| ctx.err("create notifier", e))
}

/// The service settings every pub-sub port applies, from the service's QoS: an opener
/// must ask for what the creator configured, so they are written once.
fn with_qos<P: Debug + IceoryxSend + ?Sized, U: Debug + ZeroCopySend>(
    builder: PubSubBuilder<P, U, Ipc>,
    qos: &Qos,
) -> PubSubBuilder<P, U, Ipc> {
    builder
        .enable_safe_overflow(true)
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.max_buffer)
        .subscriber_max_borrowed_samples(qos.max_borrowed)
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(MAX_NODES)
}

/// The service of fixed-size messages `T` on `service`, opened or created with its QoS.
fn fixed_service<T: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: &PortCtx,
) -> Result<PubSubFactory<Ipc, T, ()>, Error> {
    with_qos(
        node.service_builder(&iox_name(names, service, &ctx.stage)?)
            .publish_subscribe::<T>(),
        &Qos::of(service),
    )
    .open_or_create()
    .map_err(|e| ctx.err("open or create service", e))
}

/// The service of `[E]` slices with user header `H` on `service`, opened or created with
/// its QoS.
fn slice_service<E: Element, H: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: &PortCtx,
) -> Result<PubSubFactory<Ipc, [E], UserHeader<H>>, Error> {
    with_qos(
        node.service_builder(&iox_name(names, service, &ctx.stage)?)
            .publish_subscribe::<[E]>()
            .user_header::<UserHeader<H>>(),
        &Qos::of(service),
    )
    .open_or_create()
    .map_err(|e| ctx.err("open or create service", e))
}

/// The subscriber's queue depth (deeper in lockstep, see [`Qos::lockstep_buffer_for`]).
fn buffer_size(qos: &Qos, keep: Keep, ctx: &PortCtx) -> usize {
    if ctx.shared.log.get().is_some() {
        qos.lockstep_buffer_for(keep)
    } else {
        qos.buffer_for(keep)
    }
}

/// A publisher of fixed-size messages `T` on `service`, with its notifier.
pub(crate) fn make_publisher<T: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: PortCtx,
) -> Result<Publisher<T>, Error> {
    let factory = fixed_service::<T>(node, names, service, &ctx)?;
    let port = factory
        .publisher_builder()
        .create()
        .map_err(|e| ctx.err("create publisher", e))?;
    let notifier = make_notifier(node, names, service, &ctx)?;
    Ok(Publisher {
        port,
        notifier,
        ctx,
    })
}

/// A publisher of `[E]` slices of at most `max_len` elements with user header `H`, its
/// memory allocated once (static allocation: the data path never grows it).
pub(crate) fn make_slice_publisher<E: Element, H: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    max_len: usize,
    ctx: PortCtx,
) -> Result<SlicePublisher<E, H>, Error> {
    let factory = slice_service::<E, H>(node, names, service, &ctx)?;
    let port = factory
        .publisher_builder()
        .initial_max_slice_len(max_len.max(1))
        .allocation_strategy(AllocationStrategy::Static)
        .create()
        .map_err(|e| ctx.err("create slice publisher", e))?;
    let notifier = make_notifier(node, names, service, &ctx)?;
    Ok(SlicePublisher {
        port,
        notifier,
        ctx,
        max_len,
    })
}

/// A subscriber of fixed-size messages `T` on `service`, its queue sized by `keep`.
pub(crate) fn make_subscriber<T: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    keep: Keep,
    ctx: PortCtx,
) -> Result<Subscriber<T>, Error> {
    let qos = Qos::of(service);
    let factory = fixed_service::<T>(node, names, service, &ctx)?;
    let port = factory
        .subscriber_builder()
        .buffer_size(buffer_size(&qos, keep, &ctx))
        .create()
        .map_err(|e| ctx.err("create subscriber", e))?;
    Ok(Subscriber {
        port: Rc::new(Gate::new(port, ctx.shared.clone())),
        held: None,
        ctx,
    })
}

/// A subscriber of `[E]` slices with user header `H` on `service`, its queue sized by
/// `keep`.
pub(crate) fn make_slice_subscriber<E: Element, H: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    keep: Keep,
    ctx: PortCtx,
) -> Result<SliceSubscriber<E, H>, Error> {
    let qos = Qos::of(service);
    let factory = slice_service::<E, H>(node, names, service, &ctx)?;
    let port = factory
        .subscriber_builder()
        .buffer_size(buffer_size(&qos, keep, &ctx))
        .create()
        .map_err(|e| ctx.err("create slice subscriber", e))?;
    Ok(SliceSubscriber {
        port: Rc::new(Gate::new(port, ctx.shared.clone())),
        ctx,
    })
}
