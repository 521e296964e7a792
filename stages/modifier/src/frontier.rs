//! Which cycles of the open trial have their final inputs, so that the antagonist law can
//! run on them while the motion goes on.
//!
//! Why: run on a whole motion at its end, the internal-force law took 130-240 ms on this
//! 2-core machine (3451 cycles of least-tension solves), one stage step with no heartbeat.
//! In real time the supervisor's 300 ms hang timeout killed the modifier there, and the
//! next motion played uncorrected. Cycle by cycle as the states come in, the same solves
//! cost a few tens of microseconds per state (the stages after them, the smoothing and the
//! torque-neutral passes, follow a few window halves behind: `modifier::passes`).
//!
//! A cycle's law row reads the state of its source cycle: its own, or for a cycle without
//! one the last earlier cycle that has one (before the first, the first). Every cycle
//! before the newest filed one has its source, unless a state comes late (out of order)
//! or a reference comes after its cycle's row ran: then the rows from there are computed
//! again, so that the result is the one the whole motion at its end would give.

/// The bookkeeping of one trial: rows `[0, done)` are computed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Frontier {
    done: usize,
    first: Option<usize>,
    newest: Option<usize>,
    /// The lowest row put back to be computed again since [`Frontier::take_redone`].
    redone: Option<usize>,
}

impl Frontier {
    /// A new trial: nothing filed, nothing computed.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Rows computed so far: `[0, done)`.
    pub fn done(&self) -> usize {
        self.done
    }

    /// The first cycle with a state, if any.
    pub fn first(&self) -> Option<usize> {
        self.first
    }

    /// A state was filed at cycle `c`.
    pub fn filed(&mut self, c: usize) {
        if self.first.is_none_or(|f| c < f) {
            // The cycles before the first take its state: all of them change.
            self.first = Some(c);
            self.back_to(0);
        } else {
            self.invalidate(c);
        }
        self.newest = Some(self.newest.map_or(c, |n| n.max(c)));
    }

    /// What cycle `c`'s rows read changed (its state or its reference): every row from it,
    /// or from 0 when the cycles before the first read it, is computed again.
    pub fn invalidate(&mut self, c: usize) {
        if self.first.is_some_and(|f| c <= f) {
            self.back_to(0);
        } else if c < self.done {
            self.back_to(c);
        }
    }

    fn back_to(&mut self, c: usize) {
        self.done = self.done.min(c);
        self.redone = Some(self.redone.map_or(c, |r| r.min(c)));
    }

    /// The lowest row put back to be computed again since the last call, if any: what is
    /// derived from the rows (their smoothing, the compensation) is stale from there, less
    /// its look-ahead.
    pub fn take_redone(&mut self) -> Option<usize> {
        self.redone.take()
    }

    /// The rows whose inputs are final now: up to, not including, the newest filed cycle
    /// (whose state a repeated sample may still replace). Empty before the first state.
    pub fn ready(&self) -> std::ops::Range<usize> {
        let to = self.newest.unwrap_or(0).max(self.done);
        self.done..to
    }

    /// Rows `[done, to)` were computed.
    pub fn advanced(&mut self, to: usize) {
        self.done = self.done.max(to);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_behind_the_newest_state_are_ready_in_order() {
        let mut f = Frontier::default();
        assert!(f.ready().is_empty());
        f.filed(3);
        // Cycles 0-2 take cycle 3's state: ready now.
        assert_eq!(f.ready(), 0..3);
        f.advanced(3);
        f.filed(4);
        assert_eq!(f.ready(), 3..4);
        f.advanced(4);
        // A repeated sample of the newest cycle changes nothing computed.
        f.filed(4);
        assert!(f.ready().is_empty());
        // A gap: 5 and 6 take 4's state once 7 is in.
        f.filed(7);
        assert_eq!(f.ready(), 4..7);
    }

    #[test]
    fn a_late_state_or_reference_recomputes_from_its_cycle() {
        let mut f = Frontier::default();
        f.filed(2);
        f.filed(5);
        f.filed(9);
        f.advanced(9);
        f.take_redone();
        // Cycle 7 comes late: 7 and 8 read it now.
        f.filed(7);
        assert_eq!(f.ready(), 7..9);
        assert_eq!((f.take_redone(), f.take_redone()), (Some(7), None));
        f.advanced(9);
        // A reference of cycle 5 comes late.
        f.invalidate(5);
        assert_eq!(f.ready(), 5..9);
        f.advanced(9);
        // The first cycle's reference, or an earlier first state: from 0.
        f.invalidate(2);
        assert_eq!(f.ready(), 0..9);
        f.advanced(9);
        f.filed(1);
        assert_eq!((f.first(), f.ready()), (Some(1), 0..9));
        // A reference of a cycle not yet computed changes nothing.
        f.advanced(9);
        f.take_redone();
        f.invalidate(12);
        assert!(f.ready().is_empty());
        assert_eq!(f.take_redone(), None);
        f.reset();
        assert_eq!((f.done(), f.first()), (0, None));
    }
}
