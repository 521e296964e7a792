//! The real-time clock: absolute periodic deadlines on CLOCK_MONOTONIC, kept by a timerfd
//! in the epoll (event-driven) or by reading the clock on every spin (busy-poll), with the
//! deadlines that passed without a step counted and skipped, never run late one after
//! another; and how late each periodic step woke and whether it completed in its period.
//!
//! Apart from lockstep (`lockstep.rs`), whose deadlines are on simulated time and which
//! never reads this clock for what a stage sees.

use super::{Inputs, Stage, Tick, Wake, probed_inputs};
use crate::Error;
use std::time::Duration;

/// Busy-poll spins between two epoll_wait(0) calls: enough to keep the syscall off the data
/// path, few enough that the lockstep listener and fallback listeners stay drained (stop and
/// signals are atomic flags, checked on every spin).
const SPINS_PER_EPOLL: u32 = 1024;

impl Stage {
    /// The first deadline one period after `now` (the loop's start): armed on the timerfd,
    /// or (busy-poll) compared with the clock on every spin.
    pub(super) fn start_deadlines(&mut self, now: u64) -> Result<(), Error> {
        if self.period_ns > 0 {
            self.t0_ns = now;
            self.next_deadline_ns = now + self.period_ns;
            if !self.config.busy_poll {
                let period = Duration::from_nanos(self.period_ns);
                self.waker.start_timer(now + self.period_ns, period)?;
            }
        }
        Ok(())
    }

    /// Event-driven wait: the epoll (timer, input listeners, stop, signals) until the next
    /// heartbeat is due. `None`: nothing to step on, look again.
    pub(super) fn wait_events(&mut self, mono: u64) -> Result<Option<Wake>, Error> {
        let (timer, inputs) = self.service_epoll(self.ms_to_heartbeat(mono))?;
        let mut tick = None;
        if timer {
            let expirations = self.waker.take_expirations();
            if expirations > 0 {
                tick = Some(self.advance_ticks(expirations));
            }
        }
        if tick.is_some() || inputs != 0 {
            return Ok(Some(Wake {
                now_ns: self.now_ns(),
                tick,
                inputs: Inputs(inputs),
            }));
        }
        Ok(None)
    }

    /// One busy-poll round: the inputs' queues and the deadline from shared memory and the
    /// (vDSO) clock, the epoll only every [`SPINS_PER_EPOLL`] rounds or at a deadline.
    /// `None`: nothing yet (after a spin-loop hint), spin again.
    pub(super) fn spin(&mut self, mono: u64) -> Result<Option<Wake>, Error> {
        let mut inputs = probed_inputs(&self.sources);
        let mut tick = None;
        if self.period_ns > 0 && mono >= self.next_deadline_ns {
            let due = (mono - self.t0_ns) / self.period_ns;
            let expirations = due.saturating_sub(self.tick_index).max(1);
            tick = Some(self.advance_ticks(expirations));
            self.next_deadline_ns = self.t0_ns + (self.tick_index + 1) * self.period_ns;
        }
        self.spins += 1;
        if self.listener_inputs || self.spins >= SPINS_PER_EPOLL || tick.is_some() {
            self.spins = 0;
            let (_, polled) = self.service_epoll(0)?;
            inputs |= polled;
        }
        if tick.is_none() && inputs == 0 {
            std::hint::spin_loop();
            return Ok(None);
        }
        // `mono` was read this round: a second clock read would only add its own cost to
        // every hop (busy-poll stages never run in lockstep, so it is the stage's clock).
        Ok(Some(Wake {
            now_ns: mono,
            tick,
            inputs: Inputs(inputs),
        }))
    }

    /// Real time, periodic: moves the deadline grid so that its deadlines fall at `at_ns`
    /// plus whole periods, by the smaller of the two shifts that get there unless it would
    /// put the next deadline in the past. The tick count goes on from where it is, so no
    /// tick is lost or doubled: the one period that absorbs the shift is shorter or longer.
    /// Why: a stage that turns another's samples into its own output at the same rate
    /// (the converter after the motor boards) must not wake in step with them, or which of
    /// the two comes first within a period is left to scheduling jitter and outputs are
    /// replaced before they are read. Returns whether it moved (not in lockstep, without a
    /// period, before the loop started or when already there).
    pub fn align_deadlines(&mut self, at_ns: u64) -> Result<bool, Error> {
        let p = self.period_ns;
        if p == 0 || self.lockstep.is_some() || !self.started {
            return Ok(false);
        }
        let next = self.t0_ns + (self.tick_index + 1) * p;
        let forward = (at_ns % p + p - next % p) % p;
        if forward == 0 {
            return Ok(false);
        }
        let earlier = next.saturating_sub(p - forward);
        let moved = if p - forward < forward && earlier > super::monotonic_ns() {
            earlier
        } else {
            next + forward
        };
        self.t0_ns = moved.saturating_sub((self.tick_index + 1) * p);
        self.next_deadline_ns = moved;
        if !self.config.busy_poll {
            self.waker.rearm_timer(moved, Duration::from_nanos(p))?;
        }
        Ok(true)
    }

    /// Counts `expirations` deadlines as one tick (the extra ones are misses).
    fn advance_ticks(&mut self, expirations: u64) -> Tick {
        self.tick_index += expirations;
        self.deadline_misses += expirations - 1;
        Tick {
            index: self.tick_index,
            deadline_ns: self.t0_ns + self.tick_index * self.period_ns,
            missed: expirations - 1,
        }
    }

    /// Records how late the periodic step for `tick` woke at `now_ns` and returns when it
    /// must be complete (its deadline + one period, CLOCK_MONOTONIC ns). Against the oldest
    /// deadline this wake-up serves: a stall shows its whole length (a missed deadline as
    /// lateness past the period), not its remainder.
    pub(super) fn record_lateness(&mut self, tick: Tick, now_ns: u64) -> u64 {
        let first_due = tick.deadline_ns - tick.missed * self.period_ns;
        let late = now_ns.saturating_sub(first_due);
        self.hist.wake_late.saturating_record(late);
        if 2 * late > self.period_ns {
            self.lateness.late_half += 1;
        }
        tick.deadline_ns + self.period_ns
    }
}
