//! What the runtime needs to know about the schema's types to loan them in place.

use core::fmt::Debug;
use iceoryx2::prelude::ZeroCopySend;
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, Header, Heartbeat, LockstepDone, LockstepTick, MotionEvent,
    MotorCommand, MuscleRef, MuscleState, SensorReading, Targets, WorldState,
};

/// A schema message that can be loaned in shared memory and filled in place.
///
/// # Safety
///
/// The all-zero bit pattern must be a valid value (the runtime zeroes a loaned sample in place
/// instead of copying a default value into it), the type must hold no pointers, and it must
/// have no padding bytes (the lockstep log hash reads every byte; the schema pairs its u32
/// fields and pads with explicit `reserved` fields, and its tests check the sizes).
pub unsafe trait Message: Copy + Debug + ZeroCopySend + 'static {
    /// The common header, when the type has one; the runtime reads `trace` from it to measure
    /// input age.
    fn header(&self) -> Option<&Header>;
}

macro_rules! message_with_header {
    ($($t:ty),*) => {$(
        // SAFETY: schema types are #[repr(C)] numbers, arrays and u32 newtypes only.
        unsafe impl Message for $t {
            fn header(&self) -> Option<&Header> {
                Some(&self.header)
            }
        }
    )*};
}

message_with_header!(
    MuscleRef,
    MotorCommand,
    SensorReading,
    MuscleState,
    WorldState,
    Targets,
    MotionEvent,
    Heartbeat,
    FrameHeader,
    CorrectionsHeader
);

// SAFETY: two u64 counters.
unsafe impl Message for LockstepTick {
    fn header(&self) -> Option<&Header> {
        None
    }
}

// SAFETY: integers only.
unsafe impl Message for LockstepDone {
    fn header(&self) -> Option<&Header> {
        None
    }
}

/// An element of a slice payload (`[u8]` frames, `[f64]` corrections).
///
/// # Safety
///
/// The all-zero bit pattern must be a valid value.
pub unsafe trait Element: Copy + Debug + ZeroCopySend + 'static {}

// SAFETY: plain numbers.
unsafe impl Element for u8 {}
// SAFETY: plain numbers.
unsafe impl Element for u16 {}
// SAFETY: plain numbers.
unsafe impl Element for f32 {}
// SAFETY: plain numbers.
unsafe impl Element for f64 {}

/// A zeroed message (what a loan starts as).
pub fn zeroed<T: Message>() -> T {
    // SAFETY: `Message` guarantees that all-zero is a valid value.
    unsafe { core::mem::MaybeUninit::<T>::zeroed().assume_init() }
}

/// The user header as iceoryx2 stores it: iceoryx2 writes `Default::default()` into every
/// loaned user header, and the schema's headers have no `Default`, so this transparent wrapper
/// supplies a zeroed one. It keeps the schema's type name, so the wire contract is unchanged.
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
pub struct UserHeader<H>(pub H);

impl<H: Message> Default for UserHeader<H> {
    fn default() -> Self {
        UserHeader(zeroed())
    }
}

// SAFETY: same layout as `H` (repr(transparent)), and the same type name as `H`.
unsafe impl<H: Message> ZeroCopySend for UserHeader<H> {
    unsafe fn type_name() -> &'static str {
        // SAFETY: forwarding the schema's own name.
        unsafe { <H as ZeroCopySend>::type_name() }
    }
}
