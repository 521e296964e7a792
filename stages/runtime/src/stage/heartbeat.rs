//! The heartbeat: every `heartbeat_period` (100 ms by default) on the monotonic clock, in
//! both clock modes, a `Heartbeat` with the stage's health, messages in and out, deadline
//! misses, dropped samples and p50/p99/max of step processing time and input age. The
//! supervisor's hang detection and `myoflow status` read it; the last one goes out with
//! health STOPPING when the stage is dropped.

use super::Stage;
use crate::Error;
use crate::stats::Histograms;
use myoflow_schema::{Header, Heartbeat, Trace};

impl Stage {
    fn fill_heartbeat(&self, hb: &mut Heartbeat) {
        *hb = self.template;
        hb.header = Header {
            tick: self.steps,
            seq: self.heartbeat_seq,
            publish_ns: self.now_ns(),
            trace: Trace::ZERO,
        };
        hb.health = self.health;
        hb.messages_in = self.shared.messages_in.get();
        hb.messages_out = self.shared.messages_out.get();
        hb.deadline_misses = self.deadline_misses;
        hb.dropped = self.shared.dropped_total();
        hb.processing_ns = Histograms::summary(&self.hist.processing);
        hb.input_age_ns = Histograms::summary(&self.hist.input_age);
    }

    pub(super) fn publish_heartbeat(&mut self, mono: u64) -> Result<(), Error> {
        self.heartbeat_seq += 1;
        let period = self.config.heartbeat_period.as_nanos() as u64;
        // Next beat on the original grid, never in the past (no bursts after a stall).
        self.next_heartbeat_ns = if self.next_heartbeat_ns == 0 {
            mono + period
        } else {
            let mut next = self.next_heartbeat_ns + period;
            if next <= mono {
                next = mono + period;
            }
            next
        };
        let mut loan = self.heartbeat.loan()?;
        self.fill_heartbeat(&mut loan);
        loan.send()
    }

    /// The epoll timeout that ends a wait when the next heartbeat is due (at `mono` now).
    pub(super) fn ms_to_heartbeat(&self, mono: u64) -> i32 {
        let ns = self.next_heartbeat_ns.saturating_sub(mono);
        ns.div_ceil(1_000_000).min(i32::MAX as u64) as i32
    }

    /// The statistics as the next heartbeat would report them.
    pub fn stats(&self) -> Heartbeat {
        let mut hb = self.template;
        self.fill_heartbeat(&mut hb);
        hb
    }
}
