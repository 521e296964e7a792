//! The stage runtime over iceoryx2, used as the stages use it: a [`Stage`] per pipeline
//! namespace, `SlicePublisher<u8, FrameHeader>` / `SliceSubscriber<u8, FrameHeader>` on
//! `Service::StereoFrame` (the camera's service and QoS), `Schedule::Event` with `wake_on`,
//! and `busy_poll = true` for the busy-poll mode.
//!
//! The runtime names its services after the schema, and a namespace has one StereoFrame
//! service, so each direction gets its own namespace (`…-f` ping → pong, `…-b` back) and each
//! side runs two stages: one publishing, one subscribed and waited on.

use super::{Endpoint, HopSpec, STALL, Side};
use crate::Error;
use core::mem::MaybeUninit;
use myoflow_runtime::{
    Keep, Schedule, SlicePublisher, SliceSubscriber, Stage, StageConfig, StopHandle,
};
use myoflow_schema::{FrameHeader, Service};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

pub(crate) struct RuntimeEndpoint {
    // Drop order = field order: the ports before their stages.
    publisher: SlicePublisher<u8, FrameHeader>,
    subscriber: SliceSubscriber<u8, FrameHeader>,
    inbound: Stage,
    _outbound: Stage,
    watchdog: Watchdog,
    transport: &'static str,
    seq: u64,
}

impl RuntimeEndpoint {
    pub(crate) fn new(spec: &HopSpec, side: Side) -> Result<Self, Error> {
        let transport = spec.kind.name();
        let rt = |source| Error::Runtime { transport, source };
        let ns = spec.namespaces();
        let (out_ns, in_ns) = match side {
            Side::Ping => (&ns[0], &ns[1]),
            Side::Pong => (&ns[1], &ns[0]),
        };
        let stage = |ns: &str| {
            let mut config = StageConfig::new(ns, side.name(), Schedule::Event);
            config.busy_poll = spec.kind.busy_poll();
            Stage::new(config)
        };
        let outbound = stage(out_ns).map_err(rt)?;
        let mut inbound = stage(in_ns).map_err(rt)?;
        let publisher = outbound
            .slice_publisher::<u8, FrameHeader>(Service::StereoFrame, spec.size)
            .map_err(rt)?;
        let subscriber = inbound
            .slice_subscriber::<u8, FrameHeader>(Service::StereoFrame, Keep::Latest)
            .map_err(rt)?;
        inbound.wake_on(&subscriber).map_err(rt)?;
        let watchdog = Watchdog::start(inbound.stop_handle(), transport)?;
        Ok(RuntimeEndpoint {
            publisher,
            subscriber,
            inbound,
            _outbound: outbound,
            watchdog,
            transport,
            seq: 0,
        })
    }
}

impl Endpoint for RuntimeEndpoint {
    fn send(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), Error> {
        let transport = self.transport;
        let rt = |source| Error::Runtime { transport, source };
        self.seq += 1;
        let mut loan = self.publisher.loan_uninit(len).map_err(rt)?;
        let (header, payload) = loan.parts_mut();
        header.header.seq = self.seq;
        header.sequence = self.seq;
        let payload: *mut [MaybeUninit<u8>] = payload;
        // SAFETY: the loaned bytes are initialised shared memory (see raw.rs); the borrow
        // ends before the loan is used again.
        fill(unsafe { &mut *(payload as *mut [u8]) });
        // SAFETY: as above, every byte is initialised.
        let loan = unsafe { loan.assume_init() };
        loan.send().map_err(rt)
    }

    fn recv<R>(&mut self, read: impl FnOnce(&[u8]) -> R) -> Result<R, Error> {
        let transport = self.transport;
        let rt = |source| Error::Runtime { transport, source };
        self.watchdog.enter();
        // The stage loop: wake, then take what arrived.
        let result = loop {
            match self.inbound.wait() {
                Err(e) => break Err(rt(e)),
                Ok(None) => {
                    break Err(if self.watchdog.fired() {
                        Error::Stalled {
                            transport,
                            seconds: STALL.as_secs(),
                        }
                    } else {
                        Error::Interrupted
                    });
                }
                Ok(Some(_wake)) => match self.subscriber.take() {
                    Err(e) => break Err(rt(e)),
                    Ok(Some(s)) => break Ok(read(s.payload())),
                    Ok(None) => {}
                },
            }
        };
        self.watchdog.leave();
        result
    }
}

/// Stops the stage (so a blocked `wait` returns) when a receive has waited [`STALL`] without
/// a message: `Stage::wait` has no timeout of its own in event mode.
struct Watchdog {
    state: Arc<WatchState>,
    thread: Option<JoinHandle<()>>,
}

#[derive(Default)]
struct WatchState {
    waiting: AtomicBool,
    received: AtomicU64,
    fired: AtomicBool,
    quit: AtomicBool,
}

impl Watchdog {
    const CHECK: Duration = Duration::from_millis(250);

    fn start(stop: StopHandle, transport: &'static str) -> Result<Watchdog, Error> {
        let state = Arc::new(WatchState::default());
        let s = state.clone();
        let thread = std::thread::Builder::new()
            .name(format!("{transport}-watchdog"))
            .spawn(move || {
                let (mut last, mut idle) = (u64::MAX, Duration::ZERO);
                while !s.quit.load(Ordering::Relaxed) {
                    std::thread::park_timeout(Self::CHECK);
                    let received = s.received.load(Ordering::Relaxed);
                    if s.waiting.load(Ordering::Relaxed) && received == last {
                        idle += Self::CHECK;
                        if idle >= STALL {
                            s.fired.store(true, Ordering::SeqCst);
                            stop.stop();
                            return;
                        }
                    } else {
                        (last, idle) = (received, Duration::ZERO);
                    }
                }
            })
            .map_err(|e| Error::io(format!("{transport}: starting the watchdog thread"), e))?;
        Ok(Watchdog {
            state,
            thread: Some(thread),
        })
    }

    fn enter(&self) {
        self.state.waiting.store(true, Ordering::Relaxed);
    }

    fn leave(&self) {
        // One writer: a plain load and store, no locked read-modify-write on the data path.
        let received = self.state.received.load(Ordering::Relaxed);
        self.state.received.store(received + 1, Ordering::Relaxed);
        self.state.waiting.store(false, Ordering::Relaxed);
    }

    fn fired(&self) -> bool {
        self.state.fired.load(Ordering::SeqCst)
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.state.quit.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}
