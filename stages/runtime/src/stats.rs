//! Counters the ports bump and the histograms the heartbeat reports.

use crate::log_hash::LogHash;
use crate::waker::monotonic_ns;
use hdrhistogram::Histogram;
use myoflow_schema::{Header, Service};
use std::cell::{Cell, RefCell};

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
    /// Real time only: per input service, CLOCK_MONOTONIC when the stage takes a sample minus
    /// the sample's `header.publish_ns` (one clock across processes), ns. Allocated when the
    /// subscriber is created (a linear search over a handful of services on the data path).
    pub(crate) hops: RefCell<Vec<(Service, Histogram<u64>)>>,
    /// Per input service, samples lost between two taken (publisher seq gaps). Every input
    /// service gets its entry when its subscriber is created, so the data path never grows it.
    pub(crate) dropped: RefCell<Vec<(Service, u64)>>,
    /// Per [`crate::Keep::Sampled`] input service, samples a newer one replaced between two
    /// reads: superseded by design, not lost. Prepared with the subscriber, as `dropped`.
    pub(crate) superseded: RefCell<Vec<(Service, u64)>>,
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

    pub(crate) fn count_dropped(&self, service: Service, n: u64) {
        add_count(&self.dropped, service, n);
    }

    pub(crate) fn count_superseded(&self, service: Service, n: u64) {
        add_count(&self.superseded, service, n);
    }

    pub(crate) fn dropped_total(&self) -> u64 {
        self.dropped.borrow().iter().map(|(_, n)| n).sum()
    }

    pub(crate) fn count_out(&self) {
        self.messages_out.set(self.messages_out.get() + 1);
    }

    /// Creates the hop histogram of `service` (once per service, however many subscribers).
    /// Lockstep (`log` set): none, since `publish_ns` is simulated time there.
    pub(crate) fn prepare_hop(&self, service: Service) -> Result<(), hdrhistogram::CreationError> {
        if self.log.get().is_some() {
            return Ok(());
        }
        let mut hops = self.hops.borrow_mut();
        if hops.iter().all(|(s, _)| *s != service) {
            hops.push((service, latency_histogram()?));
        }
        Ok(())
    }

    /// The drop count of `service` (and its superseded count for a sampled input), created with
    /// its subscriber (real time and lockstep).
    pub(crate) fn prepare_gap_counts(&self, service: Service, sampled: bool) {
        add_count(&self.dropped, service, 0);
        if sampled {
            add_count(&self.superseded, service, 0);
        }
    }

    /// Records the hop latency of a sample of `service` being taken now.
    pub(crate) fn record_hop(&self, service: Service, header: &Header) {
        if header.publish_ns == 0 {
            return;
        }
        let mut hops = self.hops.borrow_mut();
        if let Some((_, h)) = hops.iter_mut().find(|(s, _)| *s == service) {
            h.saturating_record(monotonic_ns().saturating_sub(header.publish_ns));
        }
    }
}

/// Adds `n` to `service`'s count, creating it at zero first (only at start-up: every input
/// prepares its counts when its subscriber is created).
fn add_count(counts: &RefCell<Vec<(Service, u64)>>, service: Service, n: u64) {
    let mut d = counts.borrow_mut();
    match d.iter_mut().find(|(s, _)| *s == service) {
        Some((_, c)) => *c += n,
        None => d.push((service, n)),
    }
}

fn latency_histogram() -> Result<Histogram<u64>, hdrhistogram::CreationError> {
    Histogram::<u64>::new_with_bounds(1, HIGHEST_NS, SIGFIG)
}

/// Real-time periodic stages: how late the steps were, beside `deadline_misses`.
///
/// What counts as a missed deadline. Each period's step is released at its deadline
/// `t0 + k * period` and must be complete when the next period begins (`+ period`), the usual
/// meaning for a control loop: a command computed later than that is a cycle late. A deadline
/// is therefore missed when
/// * no step started for it before the next deadline passed (the runtime skips it rather than
///   run it late: `Stage::deadline_misses`, the heartbeat's `deadline_misses`), or
/// * its step started in time but finished after the next deadline (`overran` here).
///
/// The two never count one deadline twice. `late_half` is the early warning: wake-ups more
/// than half a period after the (oldest) deadline they serve, skipped ones included.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct Lateness {
    /// Steps that started within their period but completed after it ended.
    pub(crate) overran: u64,
    /// Wake-ups later than half a period after the oldest deadline they serve.
    pub(crate) late_half: u64,
}

/// Processing-time, input-age and wake-lateness histograms, allocated once.
pub(crate) struct Histograms {
    pub(crate) processing: Histogram<u64>,
    pub(crate) input_age: Histogram<u64>,
    /// Periodic stages in real time: CLOCK_MONOTONIC at the wake-up minus the oldest deadline
    /// it serves, ns (the loop's jitter; a missed deadline shows as lateness past the period).
    pub(crate) wake_late: Histogram<u64>,
}

impl Histograms {
    pub(crate) fn new() -> Result<Self, hdrhistogram::CreationError> {
        Ok(Histograms {
            processing: latency_histogram()?,
            input_age: latency_histogram()?,
            wake_late: latency_histogram()?,
        })
    }

    /// p50, p99 and max of `h`, ns (zeros while empty).
    pub(crate) fn summary(h: &Histogram<u64>) -> [u64; 3] {
        if h.is_empty() {
            return [0; 3];
        }
        [h.value_at_quantile(0.5), h.value_at_quantile(0.99), h.max()]
    }

    /// p50, p99, p99.9, max (ns) and count of `h`, as the summary line's JSON array.
    pub(crate) fn percentiles(h: &Histogram<u64>) -> serde_json::Value {
        if h.is_empty() {
            return serde_json::json!([0, 0, 0, 0, 0]);
        }
        serde_json::json!([
            h.value_at_quantile(0.5),
            h.value_at_quantile(0.99),
            h.value_at_quantile(0.999),
            h.max(),
            h.len()
        ])
    }
}
