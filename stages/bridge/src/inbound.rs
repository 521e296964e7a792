//! Zenoh -> local iceoryx2, on a worker thread.
//!
//! Zenoh delivers samples on its own threads, and iceoryx2 ports belong to the thread that
//! made them, so the Zenoh callbacks only hand each sample (a reference-counted buffer, not
//! a copy) through a bounded channel to this thread, which blocks on it: a sample is
//! published locally as soon as it arrives, not at the stage's next tick. The thread has its
//! own runtime `Stage` under the bridge's stage name, used for ports only (the main thread's
//! stage sends the heartbeat). It also sends the local heartbeats out, so that the names of
//! the remote stages whose heartbeats it brought in never go back to where they came from.

use crate::outbound::{OutSpec, out_route};
use crate::wire::{Bridged, Counters, Gaps, with_wire_type};
use crate::{BridgeError, keys};
use myoflow_runtime::{Element, Message, Publisher, SlicePublisher, Stage, StageConfig};
use myoflow_schema::{STAGE_NAME_LEN, Service};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::bytes::ZBytes;

/// Samples in flight between Zenoh's threads and the worker: a second of heartbeats and
/// small streams at their rates; frames beyond the newest two are dropped (and counted by
/// their sequence gap).
const CHANNEL: usize = 1024;
/// The worker's longest wait for a sample before it looks at the local heartbeats and the
/// stop flag.
const POLL: Duration = Duration::from_millis(10);
/// How often the heartbeat route asks whether a remote subscriber matches.
const REFRESH: Duration = Duration::from_millis(100);

enum Incoming {
    /// A sample of the route at this index, schema version checked.
    Sample(usize, ZBytes),
    /// A sample on a key of another schema version.
    Refused(String),
}

/// One service brought in.
trait InRoute {
    /// Publishes `bytes` (one sample's wire bytes) locally; returns the publishing stage's
    /// name for heartbeats.
    fn publish(
        &mut self,
        stage: &Stage,
        bytes: &[u8],
    ) -> Result<Option<[u8; STAGE_NAME_LEN]>, BridgeError>;
}

struct FixedIn<T: Bridged> {
    publisher: Publisher<T>,
    gaps: Gaps,
    counters: Arc<Counters>,
}

impl<T: Bridged> InRoute for FixedIn<T> {
    fn publish(
        &mut self,
        _stage: &Stage,
        bytes: &[u8],
    ) -> Result<Option<[u8; STAGE_NAME_LEN]>, BridgeError> {
        if bytes.len() != size_of::<T>() {
            return Err(BridgeError::Size {
                service: self.publisher.service(),
                got: bytes.len(),
                what: std::any::type_name::<T>(),
            });
        }
        let mut loan = self.publisher.loan()?;
        // SAFETY: the loan is one T, exactly `bytes.len()` bytes; schema messages are plain
        // numbers (`Message`), so the bytes a peer's T of the same schema version was sent as
        // are a valid T.
        unsafe {
            std::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                (&mut *loan as *mut T).cast::<u8>(),
                bytes.len(),
            )
        };
        let origin = loan.origin().copied();
        let seq = loan.header().map_or(0, |h| h.seq);
        Counters::add(&self.counters.lost, self.gaps.note(origin.as_ref(), seq));
        loan.send()?;
        Counters::add(&self.counters.forwarded, 1);
        Ok(origin)
    }
}

struct SliceIn<E: Element, H: Message> {
    service: Service,
    /// Made at the first sample, as long as it (and again when a longer one comes).
    publisher: Option<SlicePublisher<E, H>>,
    gaps: Gaps,
    counters: Arc<Counters>,
}

impl<E: Element, H: Message> InRoute for SliceIn<E, H> {
    fn publish(
        &mut self,
        stage: &Stage,
        bytes: &[u8],
    ) -> Result<Option<[u8; STAGE_NAME_LEN]>, BridgeError> {
        let (h, e) = (size_of::<H>(), size_of::<E>());
        if bytes.len() < h || (bytes.len() - h) % e != 0 {
            return Err(BridgeError::Size {
                service: self.service,
                got: bytes.len(),
                what: std::any::type_name::<H>(),
            });
        }
        let len = (bytes.len() - h) / e;
        if self.publisher.as_ref().is_none_or(|p| p.max_len() < len) {
            // The service allows one publisher: the old one goes first.
            self.publisher = None;
            self.publisher = Some(stage.slice_publisher::<E, H>(self.service, len)?);
        }
        let Some(publisher) = self.publisher.as_ref() else {
            return Ok(None);
        };
        let mut loan = publisher.loan_uninit(len)?;
        let (header, payload) = loan.parts_mut();
        // SAFETY: the header is one H of `h` bytes and the payload `len` elements of `e`
        // bytes, together exactly `bytes`; both are plain numbers (`Message`, `Element`), so
        // the bytes a peer of the same schema version sent are valid values, and every
        // element is written before `assume_init`.
        let seq = unsafe {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), (header as *mut H).cast::<u8>(), h);
            std::ptr::copy_nonoverlapping(
                bytes[h..].as_ptr(),
                payload.as_mut_ptr().cast::<u8>(),
                len * e,
            );
            header.header().map_or(0, |hd| hd.seq)
        };
        Counters::add(&self.counters.lost, self.gaps.note(None, seq));
        // SAFETY: every element was written above.
        unsafe { loan.assume_init() }.send()?;
        Counters::add(&self.counters.forwarded, 1);
        Ok(None)
    }
}

fn in_route(
    stage: &Stage,
    service: Service,
    counters: Arc<Counters>,
) -> Result<Box<dyn InRoute>, BridgeError> {
    fn fixed<T: Bridged>(
        stage: &Stage,
        service: Service,
        counters: Arc<Counters>,
    ) -> Result<Box<dyn InRoute>, BridgeError> {
        Ok(Box::new(FixedIn::<T> {
            publisher: stage.publisher::<T>(service)?,
            gaps: Gaps::default(),
            counters,
        }))
    }
    fn slice<E: Element, H: Message>(
        _stage: &Stage,
        service: Service,
        counters: Arc<Counters>,
    ) -> Result<Box<dyn InRoute>, BridgeError> {
        Ok(Box::new(SliceIn::<E, H> {
            service,
            publisher: None,
            gaps: Gaps::default(),
            counters,
        }))
    }
    with_wire_type!(
        service,
        fixed,
        slice,
        Err(BridgeError::Route {
            route: service.suffix().into(),
            problem: "lockstep services cannot be bridged".into()
        }),
        (stage, service, counters)
    )
}

/// What the worker forwards.
pub(crate) struct WorkerSpec {
    /// The bridge stage's configuration (the worker's stage takes its name).
    pub config: StageConfig,
    pub session: zenoh::Session,
    /// The peer's namespace: the keys brought in are `myoflow/<it>/…`.
    pub remote_namespace: String,
    /// Services brought in, with their counters.
    pub inbound: Vec<(Service, Arc<Counters>)>,
    /// The local heartbeats' route out, if heartbeats are sent.
    pub heartbeat_out: Option<Arc<Counters>>,
}

/// The running worker thread and the Zenoh subscribers that feed it.
pub(crate) struct Worker {
    handle: Option<JoinHandle<Result<(), BridgeError>>>,
    stop: Arc<AtomicBool>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Worker {
    /// Starts the thread (its ports exist when this returns) and subscribes on Zenoh.
    pub fn spawn(spec: WorkerSpec) -> Result<Worker, BridgeError> {
        let (tx, rx) = sync_channel::<Incoming>(CHANNEL);
        let (ready_tx, ready_rx) = sync_channel::<Result<(), BridgeError>>(1);
        let stop = Arc::new(AtomicBool::new(false));
        let services: Vec<Service> = spec.inbound.iter().map(|(s, _)| *s).collect();
        let (session, remote_ns) = (spec.session.clone(), spec.remote_namespace.clone());
        let thread_stop = stop.clone();
        let handle = std::thread::Builder::new()
            .name("bridge-in".into())
            .spawn(move || work(spec, rx, ready_tx, thread_stop))
            .map_err(|e| BridgeError::Thread(format!("cannot start: {e}")))?;
        let mut worker = Worker {
            handle: Some(handle),
            stop,
            subscribers: Vec::new(),
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => {
                return Err(worker.finish().err().unwrap_or(BridgeError::Thread(
                    "it ended before its ports were ready".into(),
                )));
            }
        }
        for (index, service) in services.into_iter().enumerate() {
            worker
                .subscribers
                .push(subscribe(&session, &remote_ns, index, service, tx.clone())?);
        }
        Ok(worker)
    }

    /// Whether the thread ended (an error, a refused peer): [`Worker::finish`] says why.
    pub fn ended(&self) -> bool {
        self.handle.as_ref().is_none_or(|h| h.is_finished())
    }

    /// Stops the Zenoh subscribers and the thread and returns how it ended.
    pub fn finish(&mut self) -> Result<(), BridgeError> {
        self.subscribers.clear();
        self.stop.store(true, Ordering::Relaxed);
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| BridgeError::Thread("it panicked".into()))?,
            None => Ok(()),
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// A Zenoh subscriber on every schema version of `service`'s key under `namespace`, handing
/// its samples to the worker (a sample of another version as a refusal).
fn subscribe(
    session: &zenoh::Session,
    namespace: &str,
    index: usize,
    service: Service,
    tx: SyncSender<Incoming>,
) -> Result<zenoh::pubsub::Subscriber<()>, BridgeError> {
    session
        .declare_subscriber(keys::any_version(namespace, service))
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if !keys::is_ours(key) {
                let _ = tx.try_send(Incoming::Refused(key.to_owned()));
                return;
            }
            let item = Incoming::Sample(index, sample.payload().clone());
            if service == Service::StereoFrame {
                // A frame the worker has no room for is dropped here (its gap is counted).
                if let Err(TrySendError::Disconnected(_)) = tx.try_send(item) {}
            } else {
                // Small streams wait for room: back-pressure to the link, not a loss.
                let _ = tx.send(item);
            }
        })
        .wait()
        .map_err(BridgeError::zenoh("declare a subscriber"))
}

/// The worker thread: its stage and ports, then samples in, heartbeats out, until stopped.
fn work(
    spec: WorkerSpec,
    rx: Receiver<Incoming>,
    ready: SyncSender<Result<(), BridgeError>>,
    stop: Arc<AtomicBool>,
) -> Result<(), BridgeError> {
    let setup = || -> Result<_, BridgeError> {
        let mut stage = Stage::new(spec.config.clone())?;
        let mut routes = Vec::with_capacity(spec.inbound.len());
        for (service, counters) in &spec.inbound {
            routes.push(in_route(&stage, *service, counters.clone())?);
        }
        let heartbeats = match &spec.heartbeat_out {
            Some(counters) => Some(out_route(
                &mut stage,
                OutSpec {
                    session: &spec.session,
                    namespace: &spec.config.namespace,
                    service: Service::Heartbeat,
                    counters: counters.clone(),
                    wake: false,
                },
            )?),
            None => None,
        };
        Ok((stage, routes, heartbeats))
    };
    let (stage, mut routes, mut heartbeats) = match setup() {
        Ok(parts) => {
            let _ = ready.send(Ok(()));
            parts
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Ok(());
        }
    };
    // The remote stages whose heartbeats came in: never sent back out.
    let mut remote: Vec<[u8; STAGE_NAME_LEN]> = Vec::with_capacity(64);
    let mut refreshed = Instant::now() - REFRESH;
    while !stop.load(Ordering::Relaxed) {
        match rx.recv_timeout(POLL) {
            Ok(Incoming::Sample(index, bytes)) => {
                let bytes = bytes.to_bytes();
                if let Some(route) = routes.get_mut(index)
                    && let Some(name) = route.publish(&stage, &bytes)?
                    && !remote.contains(&name)
                {
                    remote.push(name);
                }
            }
            Ok(Incoming::Refused(key)) => {
                return Err(BridgeError::SchemaMismatch {
                    peer: keys::version_of(&key).to_owned(),
                    key,
                    ours: myoflow_schema::SCHEMA_VERSION,
                });
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                // No inbound route (or its subscribers are gone): pace the heartbeat route.
                std::thread::sleep(POLL);
            }
        }
        if let Some(route) = heartbeats.as_mut() {
            if refreshed.elapsed() >= REFRESH {
                route.refresh()?;
                refreshed = Instant::now();
            }
            route.drain(&remote)?;
        }
    }
    drop(heartbeats);
    drop(routes);
    drop(stage);
    Ok(())
}
