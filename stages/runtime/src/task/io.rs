//! The ports a [`crate::Task`] reads and writes, as traits, so that one stage definition runs
//! over iceoryx2 in its own process and over the in-process bus alike.
//!
//! A stage's task is generic over a [`Ports`] factory: it asks it for its subscribers and
//! publishers once, at build time, and holds what it gets (`P::Sub<MuscleState>`, …). The
//! process executor hands it [`crate::Stage`]'s iceoryx2 ports (zero copy: loans in shared
//! memory, samples read in place), the in-process runner its queues. The traits only name
//! what the stages call; each method behaves as the iceoryx2 port's method of the same name.

use crate::config::StageConfig;
use crate::error::Error;
use crate::ports::{
    Loan, Received, ReceivedSlice, SliceLoan, SliceLoanUninit, SlicePublisher, SliceSubscriber,
    Subscriber,
};
use crate::qos::Keep;
use crate::wire::{Element, Message};
use crate::{Publisher, Stage};
use core::mem::MaybeUninit;
use core::ops::{Deref, DerefMut};
use myoflow_schema::Service;

/// Whether samples on an input wake the stage (its step then sees them in
/// [`crate::Wake::inputs`]) or are only read when the stage runs anyway.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// Arrivals wake the stage.
    Wake,
    /// Read at the stage's own pace (its schedule or another input).
    Poll,
}

/// Where a stage gets its ports from: the executor it runs on.
pub trait Ports {
    type Sub<T: Message>: Reader<T>;
    type Pub<T: Message>: Writer<T>;
    type SliceSub<E: Element, H: Message>: SliceReader<E, H>;
    type SlicePub<E: Element, H: Message>: SliceWriter<E, H>;

    /// The stage's configuration (clock, schedule, real-time settings).
    fn config(&self) -> &StageConfig;
    fn subscriber<T: Message>(
        &mut self,
        service: Service,
        keep: Keep,
        trigger: Trigger,
    ) -> Result<Self::Sub<T>, Error>;
    fn slice_subscriber<E: Element, H: Message>(
        &mut self,
        service: Service,
        keep: Keep,
        trigger: Trigger,
    ) -> Result<Self::SliceSub<E, H>, Error>;
    fn publisher<T: Message>(&mut self, service: Service) -> Result<Self::Pub<T>, Error>;
    /// Slices of at most `max_len` elements.
    fn slice_publisher<E: Element, H: Message>(
        &mut self,
        service: Service,
        max_len: usize,
    ) -> Result<Self::SlicePub<E, H>, Error>;
}

/// A subscriber of fixed-size messages (see [`Subscriber`]).
pub trait Reader<T: Message> {
    type Sample: Deref<Target = T>;
    /// The oldest sample not yet taken.
    fn take(&self) -> Result<Option<Self::Sample>, Error>;
    /// The newest sample, dropping the older ones.
    fn take_latest(&self) -> Result<Option<Self::Sample>, Error>;
    /// Moves the newest sample into [`Reader::last`]; true if there was one.
    fn refresh(&mut self) -> Result<bool, Error>;
    /// The newest sample [`Reader::refresh`] saw.
    fn last(&self) -> Option<&T>;
}

/// A received slice with its user header.
pub trait SliceView<E, H> {
    fn header(&self) -> &H;
    fn payload(&self) -> &[E];
}

/// A subscriber of slices with a user header (see [`SliceSubscriber`]).
pub trait SliceReader<E: Element, H: Message> {
    type Sample: SliceView<E, H>;
    fn take(&self) -> Result<Option<Self::Sample>, Error>;
    fn take_latest(&self) -> Result<Option<Self::Sample>, Error>;
}

/// A loan that goes out when sent.
pub trait Sendable {
    fn send(self) -> Result<(), Error>;
}

/// A publisher of fixed-size messages (see [`Publisher`]).
pub trait Writer<T: Message> {
    type Loan<'a>: DerefMut<Target = T> + Sendable
    where
        Self: 'a;
    /// A zeroed message to fill in place and send.
    fn loan(&self) -> Result<Self::Loan<'_>, Error>;
    /// Copies `value` out.
    fn publish(&self, value: &T) -> Result<(), Error>;
}

/// A loaned slice, written in place.
pub trait SliceLoanMut<E, H>: Sendable {
    fn header_mut(&mut self) -> &mut H;
    /// The header and the payload, both writable at once.
    fn parts_mut(&mut self) -> (&mut H, &mut [E]);
}

/// A loaned slice whose elements are not initialised yet (see [`SliceLoanUninit`]).
pub trait UninitSliceLoan<E, H> {
    type Init;
    fn parts_mut(&mut self) -> (&mut H, &mut [MaybeUninit<E>]);
    /// # Safety
    ///
    /// Every element of the payload must have been initialised.
    unsafe fn assume_init(self) -> Self::Init;
}

/// A publisher of slices with a user header (see [`SlicePublisher`]).
pub trait SliceWriter<E: Element, H: Message> {
    type Loan<'a>: SliceLoanMut<E, H>
    where
        Self: 'a;
    type Uninit<'a>: UninitSliceLoan<E, H, Init = Self::Loan<'a>>
    where
        Self: 'a;
    /// `len` zeroed elements and a zeroed header.
    fn loan(&self, len: usize) -> Result<Self::Loan<'_>, Error>;
    /// `len` elements the writer fills completely (no zeroing pass), a zeroed header.
    fn loan_uninit(&self, len: usize) -> Result<Self::Uninit<'_>, Error>;
}

// ---------------------------------------------------------------------------------------------
// iceoryx2: the process executor's ports
// ---------------------------------------------------------------------------------------------

/// A stage process's ports: [`Stage`]'s iceoryx2 publishers and subscribers. It holds the
/// stage while the task is built (so the task's type carries no borrow of it).
pub struct StagePorts(pub Stage);

impl Ports for StagePorts {
    type Sub<T: Message> = Subscriber<T>;
    type Pub<T: Message> = Publisher<T>;
    type SliceSub<E: Element, H: Message> = SliceSubscriber<E, H>;
    type SlicePub<E: Element, H: Message> = SlicePublisher<E, H>;

    fn config(&self) -> &StageConfig {
        self.0.config()
    }

    fn subscriber<T: Message>(
        &mut self,
        service: Service,
        keep: Keep,
        trigger: Trigger,
    ) -> Result<Subscriber<T>, Error> {
        let s = self.0.subscriber(service, keep)?;
        if trigger == Trigger::Wake {
            self.0.wake_on(&s)?;
        }
        Ok(s)
    }

    fn slice_subscriber<E: Element, H: Message>(
        &mut self,
        service: Service,
        keep: Keep,
        trigger: Trigger,
    ) -> Result<SliceSubscriber<E, H>, Error> {
        let s = self.0.slice_subscriber(service, keep)?;
        if trigger == Trigger::Wake {
            self.0.wake_on(&s)?;
        }
        Ok(s)
    }

    fn publisher<T: Message>(&mut self, service: Service) -> Result<Publisher<T>, Error> {
        self.0.publisher(service)
    }

    fn slice_publisher<E: Element, H: Message>(
        &mut self,
        service: Service,
        max_len: usize,
    ) -> Result<SlicePublisher<E, H>, Error> {
        self.0.slice_publisher(service, max_len)
    }
}

impl<T: Message> Reader<T> for Subscriber<T> {
    type Sample = Received<T>;
    fn take(&self) -> Result<Option<Received<T>>, Error> {
        Subscriber::take(self)
    }
    fn take_latest(&self) -> Result<Option<Received<T>>, Error> {
        Subscriber::take_latest(self)
    }
    fn refresh(&mut self) -> Result<bool, Error> {
        Subscriber::refresh(self)
    }
    fn last(&self) -> Option<&T> {
        Subscriber::last(self)
    }
}

impl<E: Element, H: Message> SliceView<E, H> for ReceivedSlice<E, H> {
    fn header(&self) -> &H {
        ReceivedSlice::header(self)
    }
    fn payload(&self) -> &[E] {
        ReceivedSlice::payload(self)
    }
}

impl<E: Element, H: Message> SliceReader<E, H> for SliceSubscriber<E, H> {
    type Sample = ReceivedSlice<E, H>;
    fn take(&self) -> Result<Option<ReceivedSlice<E, H>>, Error> {
        SliceSubscriber::take(self)
    }
    fn take_latest(&self) -> Result<Option<ReceivedSlice<E, H>>, Error> {
        SliceSubscriber::take_latest(self)
    }
}

impl<T: Message> Sendable for Loan<'_, T> {
    fn send(self) -> Result<(), Error> {
        Loan::send(self)
    }
}

impl<T: Message> Writer<T> for Publisher<T> {
    type Loan<'a> = Loan<'a, T>;
    fn loan(&self) -> Result<Loan<'_, T>, Error> {
        Publisher::loan(self)
    }
    fn publish(&self, value: &T) -> Result<(), Error> {
        Publisher::publish(self, value)
    }
}

impl<E: Element, H: Message> Sendable for SliceLoan<'_, E, H> {
    fn send(self) -> Result<(), Error> {
        SliceLoan::send(self)
    }
}

impl<E: Element, H: Message> SliceLoanMut<E, H> for SliceLoan<'_, E, H> {
    fn header_mut(&mut self) -> &mut H {
        SliceLoan::header_mut(self)
    }
    fn parts_mut(&mut self) -> (&mut H, &mut [E]) {
        SliceLoan::parts_mut(self)
    }
}

impl<'a, E: Element, H: Message> UninitSliceLoan<E, H> for SliceLoanUninit<'a, E, H> {
    type Init = SliceLoan<'a, E, H>;
    fn parts_mut(&mut self) -> (&mut H, &mut [MaybeUninit<E>]) {
        SliceLoanUninit::parts_mut(self)
    }
    unsafe fn assume_init(self) -> SliceLoan<'a, E, H> {
        // SAFETY: forwarded to the caller.
        unsafe { SliceLoanUninit::assume_init(self) }
    }
}

impl<E: Element, H: Message> SliceWriter<E, H> for SlicePublisher<E, H> {
    type Loan<'a> = SliceLoan<'a, E, H>;
    type Uninit<'a> = SliceLoanUninit<'a, E, H>;
    fn loan(&self, len: usize) -> Result<SliceLoan<'_, E, H>, Error> {
        SlicePublisher::loan(self, len)
    }
    fn loan_uninit(&self, len: usize) -> Result<SliceLoanUninit<'_, E, H>, Error> {
        SlicePublisher::loan_uninit(self, len)
    }
}
