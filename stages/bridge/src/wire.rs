//! What the bridge needs to know of each service's wire type: the exact type (its name
//! carries the schema version, so the local service opens only with the right one), where
//! a sample came from, and the sample counters both directions keep.

use myoflow_runtime::Message;
use myoflow_schema::{
    Heartbeat, MotionEvent, MotorCommand, MuscleRef, MuscleState, STAGE_NAME_LEN, SensorReading,
    Targets, WorldState,
};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// A fixed-size message the bridge forwards.
pub(crate) trait Bridged: Message {
    /// The stage that published it, for services that many stages publish (heartbeats):
    /// sequence numbers are per publisher, and a remote stage's heartbeat is never sent back.
    fn origin(&self) -> Option<&[u8; STAGE_NAME_LEN]> {
        None
    }
}

impl Bridged for Targets {}
impl Bridged for MuscleRef {}
impl Bridged for MotorCommand {}
impl Bridged for SensorReading {}
impl Bridged for MuscleState {}
impl Bridged for WorldState {}
impl Bridged for MotionEvent {}
impl Bridged for Heartbeat {
    fn origin(&self) -> Option<&[u8; STAGE_NAME_LEN]> {
        Some(&self.stage)
    }
}

/// Calls `$fixed::<T>(args)` or `$slice::<E, H>(args)` with `$service`'s wire type; the
/// lockstep services give `$refused`.
macro_rules! with_wire_type {
    ($service:expr, $fixed:ident, $slice:ident, $refused:expr, ($($arg:expr),*)) => {{
        use myoflow_schema::*;
        match $service {
            Service::StereoFrame => $slice::<u8, FrameHeader>($($arg),*),
            Service::Corrections => $slice::<f64, CorrectionsHeader>($($arg),*),
            Service::Targets => $fixed::<Targets>($($arg),*),
            Service::MuscleRef => $fixed::<MuscleRef>($($arg),*),
            Service::MotorCommand => $fixed::<MotorCommand>($($arg),*),
            Service::SensorReading => $fixed::<SensorReading>($($arg),*),
            Service::MuscleState => $fixed::<MuscleState>($($arg),*),
            Service::WorldState => $fixed::<WorldState>($($arg),*),
            Service::MotionEvent => $fixed::<MotionEvent>($($arg),*),
            Service::Heartbeat => $fixed::<Heartbeat>($($arg),*),
            Service::LockstepTick | Service::LockstepDone => $refused,
        }
    }};
}
pub(crate) use with_wire_type;

/// Counters of one route's service, shared by the thread that forwards and the one that
/// reports (atomics: no lock on the data path).
#[derive(Debug, Default)]
pub(crate) struct Counters {
    /// Samples forwarded (out: put on Zenoh; in: published locally), count.
    pub forwarded: AtomicU64,
    /// Samples lost: out, taken while no remote subscriber matched (the link is down);
    /// in, gaps in the publishers' `header.seq`, count.
    pub lost: AtomicU64,
    /// Out: a remote subscriber matches the key now.
    pub matching: AtomicBool,
}

impl Counters {
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }
}

/// Sequence numbers seen per publisher (a stage name, or one unnamed publisher): a gap is
/// samples that never arrived. A smaller number is a restarted publisher, not a loss.
#[derive(Debug, Default)]
pub(crate) struct Gaps {
    last: Vec<([u8; STAGE_NAME_LEN], u64)>,
}

impl Gaps {
    /// Notes `seq` from `origin` and returns how many samples are missing before it.
    pub fn note(&mut self, origin: Option<&[u8; STAGE_NAME_LEN]>, seq: u64) -> u64 {
        if seq == 0 {
            return 0;
        }
        let origin = origin.copied().unwrap_or([0; STAGE_NAME_LEN]);
        let Some(entry) = self.last.iter_mut().find(|(o, _)| *o == origin) else {
            self.last.push((origin, seq));
            return 0;
        };
        let lost = if seq > entry.1 + 1 {
            seq - entry.1 - 1
        } else {
            0
        };
        entry.1 = seq;
        lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_count_missing_samples_per_publisher() {
        let mut g = Gaps::default();
        let (a, b) = ([1u8; STAGE_NAME_LEN], [2u8; STAGE_NAME_LEN]);
        assert_eq!(g.note(Some(&a), 1), 0);
        assert_eq!(g.note(Some(&b), 7), 0);
        assert_eq!(g.note(Some(&a), 2), 0);
        assert_eq!(g.note(Some(&a), 6), 3);
        assert_eq!(g.note(Some(&b), 8), 0);
        // A restarted publisher starts again at 1: no loss.
        assert_eq!(g.note(Some(&a), 1), 0);
        assert_eq!(g.note(None, 4), 0);
        assert_eq!(g.note(None, 9), 4);
    }
}
