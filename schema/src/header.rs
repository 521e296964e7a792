//! The header every message carries: its tick and the trace of the sample it derives from.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Where a message's data came from, copied unchanged from input to output along the
/// pipeline, so that any stage can tell how old the originating sensor sample is.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::Trace@v2")]
pub struct Trace {
    /// Sequence number of the originating frame or sensor sample (0 = none).
    pub origin_seq: u64,
    /// Capture time of the originating frame or sensor sample, ns on the pipeline clock
    /// (monotonic in real-time mode, simulated time in lockstep mode).
    pub origin_capture_ns: u64,
}

/// Common header of every message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::Header@v2")]
pub struct Header {
    /// Lockstep tick this message was produced at (real-time mode: the publisher's cycle
    /// counter).
    pub tick: u64,
    /// Publisher's own sequence number for this service, starting at 1 and growing by one
    /// per sample it publishes on the service: subscribers count a gap as samples lost.
    pub seq: u64,
    /// Publish time, ns on the pipeline clock; with the previous hop's stamp this gives the
    /// hop latency.
    pub publish_ns: u64,
    /// Origin of the data.
    pub trace: Trace,
}

impl Trace {
    /// No origin.
    pub const ZERO: Self = Self {
        origin_seq: 0,
        origin_capture_ns: 0,
    };
}

impl Header {
    /// All zero, usable in `const` initialisers.
    pub const ZERO: Self = Self {
        tick: 0,
        seq: 0,
        publish_ns: 0,
        trace: Trace::ZERO,
    };
}
