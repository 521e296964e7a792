//! Typed publishers and subscribers over iceoryx2, each paired with an event service so that
//! consumers can sleep until data arrives.
//!
//! Every publisher owns an iceoryx2 `Notifier` on the event service of the same name (iceoryx2
//! keys services by name *and* messaging pattern, so the pub-sub and event services share the
//! schema's name) and notifies after each send; a stage that calls [`crate::Stage::wake_on`]
//! owns the matching `Listener`. Notifications coalesce in iceoryx2 (no syscall while the
//! listener has not drained the previous one), so a 1 kHz publisher costs at most one datagram
//! per consumer wake-up. A busy-polling stage creates no listener (it reads the queue through a
//! [`PendingProbe`]); iceoryx2's notify with no listener sends nothing, so a publisher whose
//! consumers all busy-poll makes no syscall, and one with an event-driven consumer still wakes it.

use crate::Error;
use crate::stats::Shared;
use crate::wire::{Element, Message, UserHeader};
use core::mem::MaybeUninit;
use core::ops::{Deref, DerefMut};
use iceoryx2::port::ReceiveError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::ipc;
use iceoryx2::sample::Sample as IoxSample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use myoflow_schema::Service;
use std::cell::Cell;
use std::cell::RefCell;
use std::rc::{Rc, Weak};

type Ipc = ipc::Service;

/// What a port needs for bookkeeping and error messages.
pub(crate) struct PortCtx {
    pub(crate) shared: Rc<Shared>,
    pub(crate) stage: Rc<str>,
    pub(crate) service: Service,
    /// Counted in the heartbeat's messages in/out (the runtime's own ports are not).
    pub(crate) counted: bool,
    /// Subscribers: `header.seq` of the last sample taken (0: none yet), to count the
    /// samples lost between two (see [`crate::Stage::dropped`]).
    pub(crate) last_seq: Cell<u64>,
    /// Subscribers: a [`crate::Keep::Sampled`] input, whose seq gaps are samples superseded by
    /// design (counted in [`crate::Stage::superseded`]) rather than lost.
    pub(crate) sampled: bool,
}

impl PortCtx {
    pub(crate) fn err(&self, action: &'static str, detail: impl core::fmt::Debug) -> Error {
        Error::iox(&self.stage, Some(self.service), action, detail)
    }

    fn sent(&self, notifier: &Notifier<Ipc>) -> Result<(), Error> {
        if self.counted {
            self.shared.count_out();
        }
        notifier
            .notify()
            .map(|_| ())
            .map_err(|e| self.err("notify listeners", e))
    }

    /// Lockstep: folds a message about to be sent into the stage's log hash.
    fn hash(&self, mix: impl FnOnce(&mut crate::log_hash::LogHash)) {
        if self.counted
            && let Some(mut h) = self.shared.log.get()
        {
            mix(&mut h);
            self.shared.log.set(Some(h));
        }
    }

    fn received(&self, header: Option<&myoflow_schema::Header>) {
        if self.counted {
            if let Some(h) = header {
                self.shared.record_hop(self.service, h);
                self.count_gap(h.seq);
            }
            self.shared.count_in(
                header
                    .map(|h| h.trace.origin_capture_ns)
                    .filter(|&o| o != 0),
            );
        }
    }
}

impl PortCtx {
    /// Every publisher numbers its samples of a service 1, 2, 3, … (`header.seq`), so a gap
    /// between two samples this subscriber took is samples its queue dropped (safe overflow:
    /// the oldest goes when a full queue gets a new one). A seq that does not grow is a new
    /// publisher (a restarted stage): a new count, no loss. On a sampled input the gap is
    /// what the stage chose not to read: superseded.
    fn count_gap(&self, seq: u64) {
        let last = self.last_seq.get();
        if seq == 0 {
            return;
        }
        if last != 0 && seq > last + 1 {
            let gap = seq - last - 1;
            if self.sampled {
                self.shared.count_superseded(self.service, gap);
            } else {
                self.shared.count_dropped(self.service, gap);
            }
        }
        self.last_seq.set(seq);
    }
}

/// Something a stage can wake on.
pub trait Input {
    /// The service it reads.
    fn service(&self) -> Service;

    /// How a busy-polling stage checks this input for queued samples without holding it.
    /// `None` (the default) makes the stage fall back to an iceoryx2 listener.
    fn pending_probe(&self) -> Option<PendingProbe> {
        None
    }
}

/// Asks a subscriber's queue (in shared memory, no syscall) whether samples are waiting.
///
/// A busy-polling stage keeps one per input instead of an iceoryx2 listener: with no listener
/// on the event service, the publishers' notify sends nothing, so the data path makes no
/// syscall at all. It holds the port weakly: a dropped subscriber never reports samples and is
/// not kept alive past its owner.
pub struct PendingProbe(Weak<dyn Queue>);

impl PendingProbe {
    /// True if samples are queued; an error also counts, so the stage's next `take` reports it.
    pub(crate) fn pending(&self) -> bool {
        self.0.upgrade().is_some_and(|q| q.has_samples())
    }
}

/// The part of a subscriber port a [`PendingProbe`] reads.
trait Queue {
    fn has_samples(&self) -> bool;
}

/// What the lockstep gate needs from an iceoryx2 subscriber port.
pub(crate) trait RawPort {
    type Sample;
    fn recv(&self) -> Result<Option<Self::Sample>, ReceiveError>;
    fn queued(&self) -> bool;
    /// The tick stamped in the sample's header (None: a message without header).
    fn tick_of(sample: &Self::Sample) -> Option<u64>;
}

impl<T: Message> RawPort for IoxSubscriber<Ipc, T, ()> {
    type Sample = IoxSample<Ipc, T, ()>;
    fn recv(&self) -> Result<Option<Self::Sample>, ReceiveError> {
        self.receive()
    }
    fn queued(&self) -> bool {
        IoxSubscriber::has_samples(self).unwrap_or(true)
    }
    fn tick_of(sample: &Self::Sample) -> Option<u64> {
        sample.payload().header().map(|h| h.tick)
    }
}

impl<E: Element, H: Message> RawPort for IoxSubscriber<Ipc, [E], UserHeader<H>> {
    type Sample = IoxSample<Ipc, [E], UserHeader<H>>;
    fn recv(&self) -> Result<Option<Self::Sample>, ReceiveError> {
        self.receive()
    }
    fn queued(&self) -> bool {
        IoxSubscriber::has_samples(self).unwrap_or(true)
    }
    fn tick_of(sample: &Self::Sample) -> Option<u64> {
        sample.user_header().0.header().map(|h| h.tick)
    }
}

/// A subscriber port behind the lockstep rule "a stage at tick k sees only what was
/// published at ticks before k". Stages of one tick run in parallel, so a fast producer's
/// tick-k sample can already be queued while a consumer steps tick k: the gate holds such a
/// sample back (one slot, so the queue's order is kept) until the consumer's next tick. In
/// real time it passes everything through.
pub(crate) struct Gate<P: RawPort> {
    pub(crate) port: P,
    deferred: RefCell<Option<P::Sample>>,
    shared: Rc<Shared>,
}

impl<P: RawPort> Gate<P> {
    pub(crate) fn new(port: P, shared: Rc<Shared>) -> Self {
        Self {
            port,
            deferred: RefCell::new(None),
            shared,
        }
    }

    pub(crate) fn receive(&self) -> Result<Option<P::Sample>, ReceiveError> {
        let Some(tick) = self.shared.step_tick.get() else {
            return self.port.recv();
        };
        let mut deferred = self.deferred.borrow_mut();
        if let Some(s) = deferred.take() {
            if P::tick_of(&s).is_some_and(|t| t >= tick) {
                *deferred = Some(s);
                return Ok(None);
            }
            return Ok(Some(s));
        }
        match self.port.recv()? {
            Some(s) if P::tick_of(&s).is_some_and(|t| t >= tick) => {
                *deferred = Some(s);
                Ok(None)
            }
            other => Ok(other),
        }
    }

    /// Lockstep: samples from before the current tick are queued (pulls one into the slot
    /// to look at its tick). Real time: anything is queued.
    pub(crate) fn pending(&self) -> bool {
        let Some(tick) = self.shared.step_tick.get() else {
            return self.port.queued();
        };
        let mut deferred = self.deferred.borrow_mut();
        if deferred.is_none() {
            match self.port.recv() {
                Ok(s) => *deferred = s,
                Err(_) => return true, // the stage's next take reports it
            }
        }
        deferred
            .as_ref()
            .is_some_and(|s| P::tick_of(s).is_none_or(|t| t < tick))
    }
}

impl<P: RawPort> Queue for Gate<P> {
    fn has_samples(&self) -> bool {
        self.pending()
    }
}

// ---------------------------------------------------------------------------------------------
// Fixed-size messages
// ---------------------------------------------------------------------------------------------

/// Publishes a fixed-size schema message.
pub struct Publisher<T: Message> {
    pub(crate) port: IoxPublisher<Ipc, T, ()>,
    pub(crate) notifier: Notifier<Ipc>,
    pub(crate) ctx: PortCtx,
}

impl<T: Message> Publisher<T> {
    /// Loans a zeroed sample in shared memory; fill it through `DerefMut` and [`Loan::send`] it.
    /// Nothing is copied: subscribers read the very bytes written here.
    pub fn loan(&self) -> Result<Loan<'_, T>, Error> {
        let mut uninit: SampleMutUninit<Ipc, MaybeUninit<T>, ()> = self
            .port
            .loan_uninit()
            .map_err(|e| self.ctx.err("loan sample", e))?;
        // SAFETY: `Message` guarantees that all-zero bytes are a valid T.
        let sample = unsafe {
            uninit.payload_mut().as_mut_ptr().write_bytes(0, 1);
            uninit.assume_init()
        };
        Ok(Loan {
            sample,
            owner: self,
        })
    }

    /// Copies `value` into a loaned sample and sends it (for small messages built on the stack).
    pub fn publish(&self, value: &T) -> Result<(), Error> {
        self.ctx.hash(|h| h.mix_message(self.ctx.service, value));
        let uninit = self
            .port
            .loan_uninit()
            .map_err(|e| self.ctx.err("loan sample", e))?;
        uninit
            .write_payload(*value)
            .send()
            .map_err(|e| self.ctx.err("send sample", e))?;
        self.ctx.sent(&self.notifier)
    }

    /// The service this publisher writes.
    pub fn service(&self) -> Service {
        self.ctx.service
    }
}

/// A loaned, zero-initialised message in shared memory.
pub struct Loan<'a, T: Message> {
    sample: SampleMut<Ipc, T, ()>,
    owner: &'a Publisher<T>,
}

impl<T: Message> Loan<'_, T> {
    /// Delivers the sample to every subscriber and wakes their stages.
    pub fn send(self) -> Result<(), Error> {
        let owner = self.owner;
        owner
            .ctx
            .hash(|h| h.mix_message(owner.ctx.service, self.sample.payload()));
        self.sample
            .send()
            .map_err(|e| owner.ctx.err("send sample", e))?;
        owner.ctx.sent(&owner.notifier)
    }
}

impl<T: Message> Deref for Loan<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: Message> DerefMut for Loan<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        self.sample.payload_mut()
    }
}

/// A received fixed-size message, read in place in shared memory; dropping it returns the
/// memory to the publisher.
pub struct Received<T: Message>(IoxSample<Ipc, T, ()>);

impl<T: Message> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0.payload()
    }
}

impl<T: Message> core::fmt::Debug for Received<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(&**self, f)
    }
}

/// Subscribes to a fixed-size schema message.
///
/// Use either the `take*` calls (the caller holds the samples) or [`Subscriber::refresh`] +
/// [`Subscriber::last`] (the subscriber holds the newest one), not both at once: a subscriber may
/// hold only a few samples (the service's `max_borrowed`).
pub struct Subscriber<T: Message> {
    pub(crate) port: Rc<Gate<IoxSubscriber<Ipc, T, ()>>>,
    pub(crate) held: Option<IoxSample<Ipc, T, ()>>,
    pub(crate) ctx: PortCtx,
}

impl<T: Message> Subscriber<T> {
    fn receive(&self) -> Result<Option<IoxSample<Ipc, T, ()>>, Error> {
        let sample = self
            .port
            .receive()
            .map_err(|e| self.ctx.err("receive sample", e))?;
        if let Some(s) = &sample {
            self.ctx.received(s.payload().header());
        }
        Ok(sample)
    }

    /// The oldest sample not yet taken (call until `None` to drain the queue).
    pub fn take(&self) -> Result<Option<Received<T>>, Error> {
        Ok(self.receive()?.map(Received))
    }

    /// The newest sample, dropping the older ones still queued.
    pub fn take_latest(&self) -> Result<Option<Received<T>>, Error> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest.map(Received))
    }

    /// Moves the newest queued sample (if any) into [`Subscriber::last`]; true if there was one.
    pub fn refresh(&mut self) -> Result<bool, Error> {
        let mut fresh = false;
        while let Some(s) = self.receive()? {
            // Dropping the previous one first keeps at most two samples borrowed.
            self.held = Some(s);
            fresh = true;
        }
        Ok(fresh)
    }

    /// The newest sample seen by [`Subscriber::refresh`], read in place (latest-value semantics:
    /// stays available across steps until a newer one arrives).
    pub fn last(&self) -> Option<&T> {
        self.held.as_ref().map(|s| s.payload())
    }

    /// True if samples are queued (lockstep: samples from before the current tick).
    pub fn has_pending(&self) -> Result<bool, Error> {
        Ok(self.port.pending())
    }
}

impl<T: Message> Input for Subscriber<T> {
    fn service(&self) -> Service {
        self.ctx.service
    }

    fn pending_probe(&self) -> Option<PendingProbe> {
        let queue: Weak<dyn Queue> = Rc::downgrade(&self.port) as Weak<dyn Queue>;
        Some(PendingProbe(queue))
    }
}

// ---------------------------------------------------------------------------------------------
// Slices with a user header
// ---------------------------------------------------------------------------------------------

/// Publishes `[E]` slices (up to a length fixed at creation) with a user header `H`.
pub struct SlicePublisher<E: Element, H: Message> {
    pub(crate) port: IoxPublisher<Ipc, [E], UserHeader<H>>,
    pub(crate) notifier: Notifier<Ipc>,
    pub(crate) ctx: PortCtx,
    pub(crate) max_len: usize,
}

impl<E: Element, H: Message> SlicePublisher<E, H> {
    /// Loans `len` zeroed elements and a zeroed header in shared memory.
    pub fn loan(&self, len: usize) -> Result<SliceLoan<'_, E, H>, Error> {
        let mut uninit = self.loan_uninit(len)?;
        let payload = uninit.sample.payload_mut();
        // SAFETY: `Element` guarantees that all-zero bytes are a valid E.
        unsafe { payload.as_mut_ptr().write_bytes(0, payload.len()) };
        // SAFETY: every element was just initialised.
        Ok(unsafe { uninit.assume_init() })
    }

    /// Loans `len` uninitialised elements (the header is zeroed): for writers that fill every
    /// byte anyway (a camera writing a whole frame), saving the zeroing pass.
    pub fn loan_uninit(&self, len: usize) -> Result<SliceLoanUninit<'_, E, H>, Error> {
        if len > self.max_len {
            return Err(Error::Config(format!(
                "stage {:?}: slice of {len} elements on service {:?} exceeds the publisher's \
                 maximum of {}",
                &*self.ctx.stage, self.ctx.service, self.max_len
            )));
        }
        let sample = self
            .port
            .loan_slice_uninit(len)
            .map_err(|e| self.ctx.err("loan slice", e))?;
        Ok(SliceLoanUninit {
            sample,
            owner: self,
        })
    }

    /// The longest slice this publisher can loan.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// The service this publisher writes.
    pub fn service(&self) -> Service {
        self.ctx.service
    }
}

/// A loaned slice whose elements are not initialised yet.
pub struct SliceLoanUninit<'a, E: Element, H: Message> {
    sample: SampleMutUninit<Ipc, [MaybeUninit<E>], UserHeader<H>>,
    owner: &'a SlicePublisher<E, H>,
}

impl<'a, E: Element, H: Message> SliceLoanUninit<'a, E, H> {
    /// The header and the uninitialised payload, both writable at once.
    pub fn parts_mut(&mut self) -> (&mut H, &mut [MaybeUninit<E>]) {
        let payload = self.sample.payload_mut();
        let (ptr, len) = (payload.as_mut_ptr(), payload.len());
        let header: *mut H = &mut self.sample.user_header_mut().0;
        // SAFETY: header and payload are disjoint regions of the loaned chunk, both owned by
        // this loan for as long as the returned borrows live.
        unsafe { (&mut *header, core::slice::from_raw_parts_mut(ptr, len)) }
    }

    /// Declares every element written.
    ///
    /// # Safety
    ///
    /// Every element of the payload must have been initialised.
    pub unsafe fn assume_init(self) -> SliceLoan<'a, E, H> {
        SliceLoan {
            // SAFETY: forwarded to the caller.
            sample: unsafe { self.sample.assume_init() },
            owner: self.owner,
        }
    }
}

/// A loaned slice with its user header, ready to fill in place and send.
pub struct SliceLoan<'a, E: Element, H: Message> {
    sample: SampleMut<Ipc, [E], UserHeader<H>>,
    owner: &'a SlicePublisher<E, H>,
}

impl<E: Element, H: Message> SliceLoan<'_, E, H> {
    pub fn header(&self) -> &H {
        &self.sample.user_header().0
    }

    pub fn header_mut(&mut self) -> &mut H {
        &mut self.sample.user_header_mut().0
    }

    pub fn payload(&self) -> &[E] {
        self.sample.payload()
    }

    pub fn payload_mut(&mut self) -> &mut [E] {
        self.sample.payload_mut()
    }

    /// The header and the payload, both writable at once.
    pub fn parts_mut(&mut self) -> (&mut H, &mut [E]) {
        let payload = self.sample.payload_mut();
        let (ptr, len) = (payload.as_mut_ptr(), payload.len());
        let header: *mut H = &mut self.sample.user_header_mut().0;
        // SAFETY: header and payload are disjoint regions of the loaned chunk, both owned by
        // this loan for as long as the returned borrows live.
        unsafe { (&mut *header, core::slice::from_raw_parts_mut(ptr, len)) }
    }

    /// Delivers the slice to every subscriber and wakes their stages.
    pub fn send(self) -> Result<(), Error> {
        let owner = self.owner;
        owner.ctx.hash(|h| {
            h.mix_slice(
                owner.ctx.service,
                &self.sample.user_header().0,
                self.sample.payload(),
            )
        });
        self.sample
            .send()
            .map_err(|e| owner.ctx.err("send slice", e))?;
        owner.ctx.sent(&owner.notifier)
    }
}

/// A received slice with its user header, read in place in shared memory.
pub struct ReceivedSlice<E: Element, H: Message>(IoxSample<Ipc, [E], UserHeader<H>>);

impl<E: Element, H: Message> ReceivedSlice<E, H> {
    pub fn header(&self) -> &H {
        &self.0.user_header().0
    }

    pub fn payload(&self) -> &[E] {
        self.0.payload()
    }
}

impl<E: Element, H: Message> core::fmt::Debug for ReceivedSlice<E, H> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ReceivedSlice")
            .field("header", self.header())
            .field("len", &self.payload().len())
            .finish()
    }
}

/// The iceoryx2 port of a slice subscriber.
pub(crate) type SlicePort<E, H> = IoxSubscriber<Ipc, [E], UserHeader<H>>;

/// Subscribes to `[E]` slices with user header `H`.
pub struct SliceSubscriber<E: Element, H: Message> {
    pub(crate) port: Rc<Gate<SlicePort<E, H>>>,
    pub(crate) ctx: PortCtx,
}

impl<E: Element, H: Message> SliceSubscriber<E, H> {
    fn receive(&self) -> Result<Option<ReceivedSlice<E, H>>, Error> {
        let sample = self
            .port
            .receive()
            .map_err(|e| self.ctx.err("receive slice", e))?;
        if let Some(s) = &sample {
            self.ctx.received(s.user_header().0.header());
        }
        Ok(sample.map(ReceivedSlice))
    }

    /// The oldest slice not yet taken.
    pub fn take(&self) -> Result<Option<ReceivedSlice<E, H>>, Error> {
        self.receive()
    }

    /// The newest slice, dropping the older ones still queued.
    pub fn take_latest(&self) -> Result<Option<ReceivedSlice<E, H>>, Error> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    /// True if slices are queued (lockstep: slices from before the current tick).
    pub fn has_pending(&self) -> Result<bool, Error> {
        Ok(self.port.pending())
    }
}

impl<E: Element, H: Message> Input for SliceSubscriber<E, H> {
    fn service(&self) -> Service {
        self.ctx.service
    }

    fn pending_probe(&self) -> Option<PendingProbe> {
        let queue: Weak<dyn Queue> = Rc::downgrade(&self.port) as Weak<dyn Queue>;
        Some(PendingProbe(queue))
    }
}
