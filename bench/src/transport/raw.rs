//! iceoryx2 alone, as its own benchmark uses it: a `[u8]` publish-subscribe service per
//! direction (history 0, queue 1, safe overflow), `loan_slice_uninit`, write, `send`; the
//! receiver either spins on `receive()` or blocks on an event listener woken by the sender's
//! notifier after every send.
//!
//! Why the loaned bytes may be handed out as `&mut [u8]` without zeroing them: they live in a
//! shared-memory mapping that the kernel zero-filled when iceoryx2 created it and that only
//! ever holds bytes written since, so every byte is initialised, and `u8` has no invalid
//! values. (The camera stage relies on the same to write frames without a zeroing pass.)

use super::{Endpoint, HopSpec, STALL, Side};
use crate::Error;
use core::mem::MaybeUninit;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Node, NodeBuilder, NodeName, ServiceName, SignalHandlingMode, ipc};
use std::time::Instant;

type Ipc = ipc::Service;

/// Spins between two looks at the clock while busy-polling (a clock read costs about as much
/// as a `receive()` that finds nothing).
const SPINS_PER_CLOCK_CHECK: u32 = 1 << 16;

pub(crate) struct RawEndpoint {
    // Drop order = field order: ports before the node.
    publisher: Publisher<Ipc, [u8], ()>,
    subscriber: Subscriber<Ipc, [u8], ()>,
    notifier: Option<Notifier<Ipc>>,
    listener: Option<Listener<Ipc>>,
    _node: Node<Ipc>,
    transport: &'static str,
}

impl RawEndpoint {
    /// Creates (ping) or opens (pong) both directions' services in the run's own namespace.
    pub(crate) fn new(spec: &HopSpec, side: Side) -> Result<Self, Error> {
        let t = spec.kind.name();
        let ns = spec.namespaces().remove(0);
        let config = myoflow_runtime::iceoryx_config(&ns).map_err(|source| Error::Runtime {
            transport: t,
            source,
        })?;
        let node = NodeBuilder::new()
            .name(
                &NodeName::new(&format!("myoflow-bench/{}", side.name()))
                    .map_err(|e| Error::iox(t, "name node", e))?,
            )
            .config(&config)
            // iceoryx2's handler would swallow Ctrl-C for the rest of the run; the stage
            // runtime's (installed by the first runtime measurement) sets a flag we poll.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| Error::iox(t, "create node", e))?;
        let (out, inp) = match side {
            Side::Ping => ("fwd", "back"),
            Side::Pong => ("back", "fwd"),
        };
        let name = |dir: &str| {
            ServiceName::new(&format!("myoflow-bench/{dir}"))
                .map_err(|e| Error::iox(t, "name service", e))
        };
        let (out, inp) = (name(out)?, name(inp)?);
        let pubsub = |n: &ServiceName| {
            node.service_builder(n)
                .publish_subscribe::<[u8]>()
                .history_size(0)
                .subscriber_max_buffer_size(1)
                .enable_safe_overflow(true)
                .max_publishers(1)
                .max_subscribers(1)
                .open_or_create()
                .map_err(|e| Error::iox(t, "open or create publish-subscribe service", e))
        };
        let publisher = pubsub(&out)?
            .publisher_builder()
            .initial_max_slice_len(spec.size)
            .create()
            .map_err(|e| Error::iox(t, "create publisher", e))?;
        let subscriber = pubsub(&inp)?
            .subscriber_builder()
            .create()
            .map_err(|e| Error::iox(t, "create subscriber", e))?;
        let (notifier, listener) = if spec.kind.busy_poll() {
            (None, None)
        } else {
            let event = |n: &ServiceName| {
                node.service_builder(n)
                    .event()
                    .open_or_create()
                    .map_err(|e| Error::iox(t, "open or create event service", e))
            };
            let notifier = event(&out)?
                .notifier_builder()
                .create()
                .map_err(|e| Error::iox(t, "create notifier", e))?;
            let listener = event(&inp)?
                .listener_builder()
                .create()
                .map_err(|e| Error::iox(t, "create listener", e))?;
            (Some(notifier), Some(listener))
        };
        Ok(RawEndpoint {
            publisher,
            subscriber,
            notifier,
            listener,
            _node: node,
            transport: t,
        })
    }

    fn stalled(&self) -> Error {
        Error::Stalled {
            transport: self.transport,
            seconds: STALL.as_secs(),
        }
    }
}

impl Endpoint for RawEndpoint {
    fn send(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), Error> {
        let t = self.transport;
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| Error::iox(t, "loan slice", e))?;
        let payload: *mut [MaybeUninit<u8>] = sample.payload_mut();
        // SAFETY: initialised shared memory (module doc); the borrow ends before the send.
        fill(unsafe { &mut *(payload as *mut [u8]) });
        // SAFETY: as above, every byte is initialised.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| Error::iox(t, "send", e))?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| Error::iox(t, "notify", e))?;
        }
        Ok(())
    }

    fn recv<R>(&mut self, read: impl FnOnce(&[u8]) -> R) -> Result<R, Error> {
        let t = self.transport;
        let mut since: Option<Instant> = None;
        match &self.listener {
            None => {
                let mut spins = 0u32;
                loop {
                    if let Some(s) = self
                        .subscriber
                        .receive()
                        .map_err(|e| Error::iox(t, "receive", e))?
                    {
                        return Ok(read(s.payload()));
                    }
                    spins = spins.wrapping_add(1);
                    if spins % SPINS_PER_CLOCK_CHECK == 0 {
                        if myoflow_runtime::termination_requested() {
                            return Err(Error::Interrupted);
                        }
                        if since.get_or_insert_with(Instant::now).elapsed() > STALL {
                            return Err(self.stalled());
                        }
                    }
                }
            }
            Some(listener) => loop {
                // Wait first: every message comes with a notification, so looking before
                // waiting would leave a stale one for the next message.
                listener
                    .timed_wait(|_| {}, STALL)
                    .map_err(|e| Error::iox(t, "wait on listener", e))?;
                if let Some(s) = self
                    .subscriber
                    .receive()
                    .map_err(|e| Error::iox(t, "receive", e))?
                {
                    return Ok(read(s.payload()));
                }
                if since.get_or_insert_with(Instant::now).elapsed() > STALL {
                    return Err(self.stalled());
                }
            },
        }
    }
}
