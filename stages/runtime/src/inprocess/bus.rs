//! The in-process bus: every message as its wire bytes, one bounded queue per subscriber,
//! read through the same lockstep [`Gate`] as an iceoryx2 subscriber in a stage process.

use crate::config::StageConfig;
use crate::error::Error;
use crate::ports::{Gate, RawPort};
use crate::qos::{Keep, Qos};
use crate::stats::Shared;
use crate::task::io::{
    Ports, Reader, Sendable, SliceLoanMut, SliceReader, SliceView, SliceWriter, Trigger,
    UninitSliceLoan, Writer,
};
use crate::wire::{Element, Message, zeroed};
use crate::{bytes_of, slice_bytes};
use core::mem::MaybeUninit;
use core::ops::{Deref, DerefMut};
use iceoryx2::port::ReceiveError;
use myoflow_schema::{CorrectionsHeader, FrameHeader, Service};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

/// A message on the bus: its service and exact wire bytes (a slice's user header, then its
/// payload), as iceoryx2 carries them and a recording holds them.
#[derive(Debug, Clone)]
pub struct WireMsg {
    pub service: Service,
    bytes: Rc<[u8]>,
    /// Bytes of the message (fixed-size) or of the slice's user header.
    header_len: usize,
}

impl WireMsg {
    pub fn message<T: Message>(service: Service, value: &T) -> Self {
        Self {
            service,
            bytes: bytes_of(value).into(),
            header_len: size_of::<T>(),
        }
    }

    pub fn slice<E: Element, H: Message>(service: Service, header: &H, payload: &[E]) -> Self {
        Self {
            service,
            bytes: [bytes_of(header), slice_bytes(payload)].concat().into(),
            header_len: size_of::<H>(),
        }
    }

    /// Recorded wire bytes of `service` (a slice service's user header by its schema type).
    pub fn recorded(service: Service, bytes: &[u8]) -> Self {
        let header_len = match service {
            Service::StereoFrame => size_of::<FrameHeader>(),
            Service::Corrections => size_of::<CorrectionsHeader>(),
            _ => bytes.len(),
        };
        Self {
            service,
            bytes: bytes.into(),
            header_len: header_len.min(bytes.len()),
        }
    }

    /// The whole message, as recorded.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The message (fixed-size) or the slice's user header, and the payload (empty for a
    /// fixed-size message).
    pub fn parts(&self) -> (&[u8], &[u8]) {
        self.bytes.split_at(self.header_len)
    }

    /// The tick stamped in the message: every bus message starts with its `Header`, whose
    /// first field is the tick (schema/src/header.rs).
    pub fn tick(&self) -> u64 {
        self.bytes
            .get(..8)
            .and_then(|b| b.try_into().ok())
            .map_or(0, u64::from_le_bytes)
    }

    /// The message as `T` (None: not `T`'s size).
    pub fn decode<T: Message>(&self) -> Option<T> {
        (self.bytes.len() == size_of::<T>()).then(|| read_pod(&self.bytes))
    }

    /// The slice's user header and payload as `H` and `[E]`.
    pub fn decode_slice<E: Element, H: Message>(&self) -> Option<(H, Vec<E>)> {
        let (header, payload) = self.parts();
        if header.len() != size_of::<H>() || payload.len() % size_of::<E>().max(1) != 0 {
            return None;
        }
        let n = payload.len() / size_of::<E>().max(1);
        let mut out = Vec::<E>::with_capacity(n);
        // SAFETY: the buffer holds `n` elements' bytes; elements are plain numbers, so any
        // bytes are a valid value, and the copy is byte-wise (no alignment needed of the
        // source).
        unsafe {
            core::ptr::copy_nonoverlapping(
                payload.as_ptr(),
                out.as_mut_ptr().cast::<u8>(),
                payload.len(),
            );
            out.set_len(n);
        }
        Some((read_pod(header), out))
    }

    /// A copy whose fixed-size message is `f(decoded)` (replay's perturbations).
    pub fn map<T: Message>(&self, f: impl FnOnce(&mut T)) -> Option<Self> {
        let mut v = self.decode::<T>()?;
        f(&mut v);
        Some(Self::message(self.service, &v))
    }
}

fn read_pod<T: Message>(bytes: &[u8]) -> T {
    debug_assert!(bytes.len() >= size_of::<T>());
    // SAFETY: callers check the length; schema types are plain numbers without padding, so
    // any bytes are a valid value; read_unaligned because the bytes have no alignment.
    unsafe { bytes.as_ptr().cast::<T>().read_unaligned() }
}

type Queue = Rc<RefCell<VecDeque<WireMsg>>>;

/// Every subscriber queue of the run, by service.
#[derive(Default)]
pub(crate) struct Bus {
    queues: Vec<(Service, Queue, usize)>,
}

impl Bus {
    fn subscribe(&mut self, service: Service, depth: usize) -> Queue {
        let q: Queue = Rc::new(RefCell::new(VecDeque::with_capacity(depth)));
        self.queues.push((service, q.clone(), depth.max(1)));
        q
    }

    /// Delivery to every subscriber of the service; a full queue drops its oldest sample
    /// (iceoryx2's safe overflow).
    pub(crate) fn deliver(&self, msg: &WireMsg) {
        for (service, q, depth) in &self.queues {
            if *service == msg.service {
                let mut q = q.borrow_mut();
                if q.len() == *depth {
                    q.pop_front();
                }
                q.push_back(msg.clone());
            }
        }
    }
}

/// A subscriber's queue as the lockstep gate reads it.
pub(crate) struct BusQueue(Queue);

impl RawPort for BusQueue {
    type Sample = WireMsg;
    fn recv(&self) -> Result<Option<WireMsg>, ReceiveError> {
        Ok(self.0.borrow_mut().pop_front())
    }
    fn queued(&self) -> bool {
        !self.0.borrow().is_empty()
    }
    fn tick_of(sample: &WireMsg) -> Option<u64> {
        Some(sample.tick())
    }
}

/// What one stage's ports share with the runner.
pub(crate) struct Wiring {
    pub(crate) bus: Rc<RefCell<Bus>>,
    /// The stage's lockstep state (the tick its gates hold back from).
    pub(crate) shared: Rc<Shared>,
    /// The inputs whose samples make the stage step.
    pub(crate) wakes: Vec<Rc<Gate<BusQueue>>>,
    /// What the stage sent in its current step, in order.
    pub(crate) outbox: Rc<RefCell<Vec<WireMsg>>>,
    /// The services it publishes.
    pub(crate) outputs: Vec<Service>,
}

/// A stage's ports on the in-process bus.
pub struct BusPorts {
    pub(crate) config: StageConfig,
    pub(crate) wiring: Wiring,
}

impl BusPorts {
    fn gate(&mut self, service: Service, keep: Keep, trigger: Trigger) -> Rc<Gate<BusQueue>> {
        // Sized as the runtime sizes a lockstep subscriber, so both drop alike when full.
        let depth = Qos::of(service).lockstep_buffer_for(keep);
        let q = self.wiring.bus.borrow_mut().subscribe(service, depth);
        let gate = Rc::new(Gate::new(BusQueue(q), self.wiring.shared.clone()));
        if trigger == Trigger::Wake {
            self.wiring.wakes.push(gate.clone());
        }
        gate
    }

    fn output(&mut self, service: Service) -> Rc<RefCell<Vec<WireMsg>>> {
        self.wiring.outputs.push(service);
        self.wiring.outbox.clone()
    }
}

impl Ports for BusPorts {
    type Sub<T: Message> = BusSub<T>;
    type Pub<T: Message> = BusPub<T>;
    type SliceSub<E: Element, H: Message> = BusSliceSub<E, H>;
    type SlicePub<E: Element, H: Message> = BusSlicePub<E, H>;

    fn config(&self) -> &StageConfig {
        &self.config
    }

    fn subscriber<T: Message>(
        &mut self,
        service: Service,
        keep: Keep,
        trigger: Trigger,
    ) -> Result<BusSub<T>, Error> {
        Ok(BusSub {
            gate: self.gate(service, keep, trigger),
            service,
            held: None,
        })
    }

    fn slice_subscriber<E: Element, H: Message>(
        &mut self,
        service: Service,
        keep: Keep,
        trigger: Trigger,
    ) -> Result<BusSliceSub<E, H>, Error> {
        Ok(BusSliceSub {
            gate: self.gate(service, keep, trigger),
            service,
            _types: core::marker::PhantomData,
        })
    }

    fn publisher<T: Message>(&mut self, service: Service) -> Result<BusPub<T>, Error> {
        Ok(BusPub {
            service,
            outbox: self.output(service),
            _type: core::marker::PhantomData,
        })
    }

    fn slice_publisher<E: Element, H: Message>(
        &mut self,
        service: Service,
        max_len: usize,
    ) -> Result<BusSlicePub<E, H>, Error> {
        Ok(BusSlicePub {
            service,
            max_len,
            outbox: self.output(service),
            _types: core::marker::PhantomData,
        })
    }
}

fn malformed(service: Service, msg: &WireMsg, what: &str) -> Error {
    Error::Config(format!(
        "in-process message on {service:?} of {} bytes is not a {what}",
        msg.bytes().len()
    ))
}

/// A received message, by value.
#[derive(Debug, Clone, Copy)]
pub struct Owned<T>(pub T);

impl<T> Deref for Owned<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

pub struct BusSub<T: Message> {
    gate: Rc<Gate<BusQueue>>,
    service: Service,
    held: Option<T>,
}

impl<T: Message> BusSub<T> {
    fn receive(&self) -> Result<Option<T>, Error> {
        let Some(msg) = self.gate.receive().unwrap_or(None) else {
            return Ok(None);
        };
        msg.decode::<T>()
            .map(Some)
            .ok_or_else(|| malformed(self.service, &msg, core::any::type_name::<T>()))
    }
}

impl<T: Message> Reader<T> for BusSub<T> {
    type Sample = Owned<T>;
    fn take(&self) -> Result<Option<Owned<T>>, Error> {
        Ok(self.receive()?.map(Owned))
    }
    fn take_latest(&self) -> Result<Option<Owned<T>>, Error> {
        let mut newest = None;
        while let Some(v) = self.receive()? {
            newest = Some(v);
        }
        Ok(newest.map(Owned))
    }
    fn refresh(&mut self) -> Result<bool, Error> {
        let newest = self.take_latest()?;
        let fresh = newest.is_some();
        if let Some(v) = newest {
            self.held = Some(v.0);
        }
        Ok(fresh)
    }
    fn last(&self) -> Option<&T> {
        self.held.as_ref()
    }
}

/// A received slice, by value.
#[derive(Debug, Clone)]
pub struct OwnedSlice<E, H> {
    pub header: H,
    pub payload: Vec<E>,
}

impl<E, H> SliceView<E, H> for OwnedSlice<E, H> {
    fn header(&self) -> &H {
        &self.header
    }
    fn payload(&self) -> &[E] {
        &self.payload
    }
}

pub struct BusSliceSub<E, H> {
    gate: Rc<Gate<BusQueue>>,
    service: Service,
    _types: core::marker::PhantomData<(E, H)>,
}

impl<E: Element, H: Message> BusSliceSub<E, H> {
    fn receive(&self) -> Result<Option<OwnedSlice<E, H>>, Error> {
        let Some(msg) = self.gate.receive().unwrap_or(None) else {
            return Ok(None);
        };
        let (header, payload) = msg
            .decode_slice::<E, H>()
            .ok_or_else(|| malformed(self.service, &msg, core::any::type_name::<H>()))?;
        Ok(Some(OwnedSlice { header, payload }))
    }
}

impl<E: Element, H: Message> SliceReader<E, H> for BusSliceSub<E, H> {
    type Sample = OwnedSlice<E, H>;
    fn take(&self) -> Result<Option<OwnedSlice<E, H>>, Error> {
        self.receive()
    }
    fn take_latest(&self) -> Result<Option<OwnedSlice<E, H>>, Error> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }
}

pub struct BusPub<T> {
    service: Service,
    outbox: Rc<RefCell<Vec<WireMsg>>>,
    _type: core::marker::PhantomData<T>,
}

/// A message being written, sent to the outbox.
pub struct BusLoan<'a, T: Message> {
    value: T,
    owner: &'a BusPub<T>,
}

impl<T: Message> Deref for BusLoan<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.value
    }
}

impl<T: Message> DerefMut for BusLoan<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.value
    }
}

impl<T: Message> Sendable for BusLoan<'_, T> {
    fn send(self) -> Result<(), Error> {
        self.owner.publish(&self.value)
    }
}

impl<T: Message> Writer<T> for BusPub<T> {
    type Loan<'a> = BusLoan<'a, T>;
    fn loan(&self) -> Result<BusLoan<'_, T>, Error> {
        Ok(BusLoan {
            value: zeroed(),
            owner: self,
        })
    }
    fn publish(&self, value: &T) -> Result<(), Error> {
        self.outbox
            .borrow_mut()
            .push(WireMsg::message(self.service, value));
        Ok(())
    }
}

pub struct BusSlicePub<E, H> {
    service: Service,
    max_len: usize,
    outbox: Rc<RefCell<Vec<WireMsg>>>,
    _types: core::marker::PhantomData<(E, H)>,
}

/// A slice being written.
pub struct BusSliceLoan<'a, E: Element, H: Message> {
    header: H,
    payload: Vec<E>,
    owner: &'a BusSlicePub<E, H>,
}

impl<E: Element, H: Message> Sendable for BusSliceLoan<'_, E, H> {
    fn send(self) -> Result<(), Error> {
        let o = self.owner;
        o.outbox
            .borrow_mut()
            .push(WireMsg::slice(o.service, &self.header, &self.payload));
        Ok(())
    }
}

impl<E: Element, H: Message> SliceLoanMut<E, H> for BusSliceLoan<'_, E, H> {
    fn header_mut(&mut self) -> &mut H {
        &mut self.header
    }
    fn parts_mut(&mut self) -> (&mut H, &mut [E]) {
        (&mut self.header, &mut self.payload)
    }
}

/// On the bus an "uninitialised" slice is a zeroed one: there is no shared memory to skip
/// zeroing in.
pub struct BusSliceUninit<'a, E: Element, H: Message>(BusSliceLoan<'a, E, H>);

impl<'a, E: Element, H: Message> UninitSliceLoan<E, H> for BusSliceUninit<'a, E, H> {
    type Init = BusSliceLoan<'a, E, H>;
    fn parts_mut(&mut self) -> (&mut H, &mut [MaybeUninit<E>]) {
        let payload = &mut self.0.payload;
        let (ptr, len) = (payload.as_mut_ptr().cast::<MaybeUninit<E>>(), payload.len());
        // SAFETY: an initialised `[E]` viewed as `[MaybeUninit<E>]` (same layout); whatever
        // is written through it is an `E`, so the elements stay initialised.
        (&mut self.0.header, unsafe {
            core::slice::from_raw_parts_mut(ptr, len)
        })
    }
    unsafe fn assume_init(self) -> BusSliceLoan<'a, E, H> {
        self.0
    }
}

impl<E: Element, H: Message> BusSlicePub<E, H> {
    fn zeroed_loan(&self, len: usize) -> Result<BusSliceLoan<'_, E, H>, Error> {
        if len > self.max_len {
            return Err(Error::Config(format!(
                "slice of {len} elements on service {:?} exceeds the publisher's maximum of {}",
                self.service, self.max_len
            )));
        }
        // SAFETY: `Element` guarantees that all-zero bytes are a valid E.
        let zero: E = unsafe { MaybeUninit::zeroed().assume_init() };
        Ok(BusSliceLoan {
            header: zeroed(),
            payload: vec![zero; len],
            owner: self,
        })
    }
}

impl<E: Element, H: Message> SliceWriter<E, H> for BusSlicePub<E, H> {
    type Loan<'a> = BusSliceLoan<'a, E, H>;
    type Uninit<'a> = BusSliceUninit<'a, E, H>;
    fn loan(&self, len: usize) -> Result<BusSliceLoan<'_, E, H>, Error> {
        self.zeroed_loan(len)
    }
    fn loan_uninit(&self, len: usize) -> Result<BusSliceUninit<'_, E, H>, Error> {
        self.zeroed_loan(len).map(BusSliceUninit)
    }
}
