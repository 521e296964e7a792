//! Keeping the converter's deadlines half a period from the motor boards' samples.
//!
//! Why: in real time the converter (its own 1 kHz timer) and the boards (theirs, or on the
//! robot a clock the computer does not own) run at one rate with a phase that is whatever
//! the start gave and, on the robot, drifts. The motor driver runs Eq. (2) on each board
//! reading with the newest reference. When the converter's deadline falls next to the
//! readings, which of the two comes first in a period is left to scheduling jitter: then a
//! reference is often replaced before the driver used it, and a period goes by without a
//! new one (measured: 508 of 2850 references on one real-time run of `fake-realtime.toml`).
//! Half a period after the board sample is as far from that race as a deadline can be: a
//! reference computed from state k reaches the driver before reading k+1.

/// Steps in a row with the deadline near a sample before the deadlines move: one late
/// reading (a stalled board loop) does not move them, a phase that is really there does
/// within a few milliseconds.
pub const PERSISTENCE: u32 = 8;

/// The phase-lock state of one converter.
#[derive(Debug, Clone)]
pub struct PhaseLock {
    period_ns: u64,
    near: u32,
    alignments: u64,
}

impl PhaseLock {
    /// A lock for deadlines every `period_ns` (0: not periodic, never moves them).
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            near: 0,
            alignments: 0,
        }
    }

    /// One step served the deadline `deadline_ns` and read a new muscle state whose board
    /// sample is `sample_ns` (its `header.trace.origin_capture_ns`), ns on one clock.
    /// Returns where the deadlines should go, half a period after the sample, once the
    /// deadline has been within a quarter period of a sample (either side) for
    /// [`PERSISTENCE`] such steps in a row. Report a move with [`Self::moved`].
    pub fn observe(&mut self, deadline_ns: u64, sample_ns: u64) -> Option<u64> {
        let p = self.period_ns;
        if p == 0 || sample_ns == 0 {
            return None;
        }
        let lag = (deadline_ns % p + p - sample_ns % p) % p;
        if lag.abs_diff(p / 2) <= p / 4 {
            self.near = 0;
            return None;
        }
        self.near += 1;
        (self.near >= PERSISTENCE).then_some(sample_ns + p / 2)
    }

    /// The deadlines moved where [`Self::observe`] said.
    pub fn moved(&mut self) {
        self.near = 0;
        self.alignments += 1;
    }

    /// How often the deadlines moved.
    pub fn alignments(&self) -> u64 {
        self.alignments
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn a_deadline_between_the_samples_stays() {
        let mut lock = PhaseLock::new(P);
        // Samples on the grid k P + 100 us; deadlines 300 to 700 us after them.
        for k in 1..100u64 {
            let sample = k * P + 100_000;
            for lag in [300_000, 500_000, 700_000] {
                assert_eq!(lock.observe(sample + lag, sample), None);
            }
        }
    }

    #[test]
    fn a_deadline_next_to_the_samples_moves_half_a_period_after_them() {
        for lag in [0, 50_000, 240_000, 760_000, 990_000] {
            let mut lock = PhaseLock::new(P);
            let mut moved = None;
            for k in 1..=PERSISTENCE as u64 {
                let sample = k * P + 123;
                // The deadline is the one after the sample (lag ahead of it).
                moved = lock.observe(sample + lag, sample);
                if k < PERSISTENCE as u64 {
                    assert_eq!(moved, None, "lag {lag}: not before {PERSISTENCE} steps");
                }
            }
            let last = PERSISTENCE as u64 * P + 123;
            assert_eq!(moved, Some(last + P / 2), "lag {lag}");
            lock.moved();
            assert_eq!(lock.alignments(), 1);
            // Where it moved to, it stays.
            for k in 9..50u64 {
                let sample = k * P + 123;
                assert_eq!(lock.observe(sample + P / 2, sample), None);
            }
        }
    }

    #[test]
    fn one_late_sample_does_not_move_the_deadlines() {
        let mut lock = PhaseLock::new(P);
        for k in 1..200u64 {
            // Every 20th reading comes 400 us late (a stalled board loop).
            let sample = k * P + if k % 20 == 0 { 400_000 } else { 0 };
            assert_eq!(lock.observe(k * P + P / 2, sample), None, "k {k}");
        }
        assert_eq!(lock.alignments(), 0);
    }

    #[test]
    fn without_a_period_or_a_sample_time_nothing_moves() {
        let mut none = PhaseLock::new(0);
        let mut unstamped = PhaseLock::new(P);
        for _ in 0..2 * PERSISTENCE {
            assert_eq!(none.observe(5 * P, 5 * P), None);
            assert_eq!(unstamped.observe(5 * P, 0), None);
        }
    }
}
