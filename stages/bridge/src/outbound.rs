//! Local iceoryx2 -> Zenoh: a subscriber per service, its samples' wire bytes put on the
//! service's key.

use crate::wire::{Bridged, Counters, with_wire_type};
use crate::{BridgeError, keys};
use myoflow_runtime::{
    Element, Keep, Message, Qos, SliceSubscriber, Stage, Subscriber, bytes_of, slice_bytes,
};
use myoflow_schema::{STAGE_NAME_LEN, Service};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use zenoh::Wait;
use zenoh::pubsub::Publisher;

/// One service sent to Zenoh.
pub(crate) trait OutRoute {
    /// Forwards every queued sample (none of a stage in `skip`: remote stages' heartbeats
    /// that this bridge brought in), counting those taken while no remote subscriber
    /// matches as lost.
    fn drain(&mut self, skip: &[[u8; STAGE_NAME_LEN]]) -> Result<(), BridgeError>;
    /// Asks Zenoh whether a remote subscriber matches the key now.
    fn refresh(&self) -> Result<bool, BridgeError>;
}

/// What both kinds of route share: the Zenoh publisher and the counters.
struct Sender {
    publisher: Publisher<'static>,
    counters: Arc<Counters>,
}

impl Sender {
    fn new(
        session: &zenoh::Session,
        namespace: &str,
        service: Service,
        counters: Arc<Counters>,
    ) -> Result<Self, BridgeError> {
        let publisher = crate::link::declare_publisher(
            session,
            keys::key(namespace, service),
            service == Service::StereoFrame,
        )?;
        Ok(Sender {
            publisher,
            counters,
        })
    }

    /// Puts `bytes`, or counts them lost while no remote subscriber matches.
    fn send(&self, bytes: &[u8]) -> Result<(), BridgeError> {
        if !self.counters.matching.load(Ordering::Relaxed) {
            Counters::add(&self.counters.lost, 1);
            return Ok(());
        }
        self.publisher
            .put(bytes)
            .wait()
            .map_err(BridgeError::zenoh("put a sample"))?;
        Counters::add(&self.counters.forwarded, 1);
        Ok(())
    }

    fn refresh(&self) -> Result<bool, BridgeError> {
        let matching = self
            .publisher
            .matching_status()
            .wait()
            .map_err(BridgeError::zenoh("read the matching status"))?
            .matching();
        self.counters.matching.store(matching, Ordering::Relaxed);
        Ok(matching)
    }
}

struct FixedOut<T: Bridged> {
    sub: Subscriber<T>,
    sender: Sender,
}

impl<T: Bridged> OutRoute for FixedOut<T> {
    fn drain(&mut self, skip: &[[u8; STAGE_NAME_LEN]]) -> Result<(), BridgeError> {
        while let Some(sample) = self.sub.take()? {
            if sample.origin().is_some_and(|o| skip.contains(o)) {
                continue;
            }
            self.sender.send(bytes_of(&*sample))?;
        }
        Ok(())
    }

    fn refresh(&self) -> Result<bool, BridgeError> {
        self.sender.refresh()
    }
}

struct SliceOut<E: Element, H: Message> {
    sub: SliceSubscriber<E, H>,
    sender: Sender,
    /// The user header's bytes then the slice's, reused: after the first sample of the
    /// largest size nothing is allocated here.
    buf: Vec<u8>,
}

impl<E: Element, H: Message> OutRoute for SliceOut<E, H> {
    fn drain(&mut self, _skip: &[[u8; STAGE_NAME_LEN]]) -> Result<(), BridgeError> {
        while let Some(sample) = self.sub.take()? {
            self.buf.clear();
            self.buf.extend_from_slice(bytes_of(sample.header()));
            self.buf.extend_from_slice(slice_bytes(sample.payload()));
            self.sender.send(&self.buf)?;
        }
        Ok(())
    }

    fn refresh(&self) -> Result<bool, BridgeError> {
        self.sender.refresh()
    }
}

/// Where a route's samples go and how the stage reads them.
pub(crate) struct OutSpec<'a> {
    pub session: &'a zenoh::Session,
    pub namespace: &'a str,
    pub service: Service,
    pub counters: Arc<Counters>,
    /// Wake the stage on the service's samples (false: the caller polls).
    pub wake: bool,
}

/// The route sending `spec.service`: a subscriber as deep as the service allows (a queue
/// that overflows is counted by the runtime as dropped), its Zenoh publisher.
pub(crate) fn out_route(
    stage: &mut Stage,
    spec: OutSpec<'_>,
) -> Result<Box<dyn OutRoute>, BridgeError> {
    fn fixed<T: Bridged>(
        stage: &mut Stage,
        spec: OutSpec<'_>,
    ) -> Result<Box<dyn OutRoute>, BridgeError> {
        let keep = Keep::All(Qos::of(spec.service).max_buffer);
        let sub = stage.subscriber::<T>(spec.service, keep)?;
        if spec.wake {
            stage.wake_on(&sub)?;
        }
        let sender = Sender::new(spec.session, spec.namespace, spec.service, spec.counters)?;
        Ok(Box::new(FixedOut { sub, sender }))
    }
    fn slice<E: Element, H: Message>(
        stage: &mut Stage,
        spec: OutSpec<'_>,
    ) -> Result<Box<dyn OutRoute>, BridgeError> {
        let keep = Keep::All(Qos::of(spec.service).max_buffer);
        let sub = stage.slice_subscriber::<E, H>(spec.service, keep)?;
        if spec.wake {
            stage.wake_on(&sub)?;
        }
        let sender = Sender::new(spec.session, spec.namespace, spec.service, spec.counters)?;
        Ok(Box::new(SliceOut {
            sub,
            sender,
            buf: Vec::new(),
        }))
    }
    let service = spec.service;
    with_wire_type!(
        service,
        fixed,
        slice,
        Err(BridgeError::Route {
            route: service.suffix().into(),
            problem: "lockstep services cannot be bridged".into()
        }),
        (stage, spec)
    )
}
