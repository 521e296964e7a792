//! Counters the ports bump and the histograms the heartbeat reports.

use crate::log_hash::LogHash;
use hdrhistogram::Histogram;
use std::cell::Cell;

/// Highest value the histograms resolve, ns (60 s); larger values are clamped to it.
const HIGHEST_NS: u64 = 60_000_000_000;
/// Two significant digits: 1 % resolution keeps the histogram small (a few thousand
/// buckets) so that computing percentiles for each heartbeat stays cheap inside a 1 kHz loop.
const SIGFIG: u8 = 2;

/// State shared by a stage and its ports (single thread: plain cells, no locks).
#[derive(Debug, Default)]
pub(crate) struct Shared {
    /// Samples received by counted subscribers since start.
    pub(crate) messages_in: Cell<u64>,
    /// Samples published by counted publishers since start.
    pub(crate) messages_out: Cell<u64>,
    /// Newest `trace.origin_capture_ns` among the inputs taken in the current step (0 = none).
    pub(crate) newest_origin_ns: Cell<u64>,
    /// Lockstep only: the hash over every counted message sent (None: not hashing).
    pub(crate) log: Cell<Option<LogHash>>,
    /// Lockstep only: the tick being stepped or looked at; subscribers hold back samples
    /// stamped with it or later (None in real time).
    pub(crate) step_tick: Cell<Option<u64>>,
}

impl Shared {
    pub(crate) fn count_in(&self, origin_capture_ns: Option<u64>) {
        self.messages_in.set(self.messages_in.get() + 1);
        if let Some(origin) = origin_capture_ns
            && origin > self.newest_origin_ns.get()
        {
            self.newest_origin_ns.set(origin);
        }
    }

    pub(crate) fn count_out(&self) {
        self.messages_out.set(self.messages_out.get() + 1);
    }
}

/// Processing-time and input-age histograms, allocated once.
pub(crate) struct Histograms {
    pub(crate) processing: Histogram<u64>,
    pub(crate) input_age: Histogram<u64>,
}

impl Histograms {
    pub(crate) fn new() -> Result<Self, hdrhistogram::CreationError> {
        let make = || Histogram::<u64>::new_with_bounds(1, HIGHEST_NS, SIGFIG);
        Ok(Histograms {
            processing: make()?,
            input_age: make()?,
        })
    }

    /// p50, p99 and max of `h`, ns (zeros while empty).
    pub(crate) fn summary(h: &Histogram<u64>) -> [u64; 3] {
        if h.is_empty() {
            return [0; 3];
        }
        [h.value_at_quantile(0.5), h.value_at_quantile(0.99), h.max()]
    }
}
