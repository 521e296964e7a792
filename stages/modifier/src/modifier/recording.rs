//! The open trial's record: tensions, wire lengths and roles per motion cycle, filed by
//! each state's sample time.

use myoflow_schema::MuscleState;

use crate::report::StartSource;

/// The open trial's record, indexed by cycle.
#[derive(Debug, Clone)]
pub(super) struct Recording {
    /// Trial being recorded; 0 = none open.
    pub(super) trial: u32,
    /// Measured tension, N, cycle-major.
    pub(super) tension_n: Vec<f64>,
    /// Measured wire length L, m, cycle-major.
    pub(super) length_m: Vec<f64>,
    /// Antagonist mask per cycle, as the driver reported it.
    pub(super) masks: Vec<u32>,
    pub(super) have: Vec<bool>,
    pub(super) recorded: u64,
    pub(super) repeats: u64,
    /// States of the open trial during the driver's watchdog (not recorded).
    pub(super) watchdog: u64,
    pub(super) start_ns: Option<u64>,
    pub(super) start_source: StartSource,
    /// Publish time of the ENDED event, once seen.
    pub(super) ended_ns: Option<u64>,
    /// The newest muscle state belonged to another trial than this one.
    pub(super) driver_elsewhere: bool,
    /// Sensor sample time of the motion's cycle 0, ns, from the trial's first state: the
    /// states are filed by their sample time from it (see [`Recording::cycle_of`]).
    pub(super) anchor_ns: Option<u64>,
    /// The latest cycle a state was filed at or past (the motion's time has reached it).
    pub(super) reached: Option<u64>,
}

impl Recording {
    pub(super) fn new(cycles: usize, muscles: usize) -> Self {
        Self {
            trial: 0,
            tension_n: vec![0.0; cycles * muscles],
            length_m: vec![0.0; cycles * muscles],
            masks: vec![0; cycles],
            have: vec![false; cycles],
            recorded: 0,
            repeats: 0,
            watchdog: 0,
            start_ns: None,
            start_source: StartSource::Unknown,
            ended_ns: None,
            driver_elsewhere: false,
            anchor_ns: None,
            reached: None,
        }
    }

    pub(super) fn open(&mut self, trial: u32) {
        self.trial = trial;
        self.have.fill(false);
        self.recorded = 0;
        self.repeats = 0;
        self.watchdog = 0;
        self.start_ns = None;
        self.start_source = StartSource::Unknown;
        self.ended_ns = None;
        self.driver_elsewhere = false;
        self.anchor_ns = None;
        self.reached = None;
    }

    /// The motion cycle a state's tensions were measured in: its sensor sample time
    /// (`header.trace.origin_capture_ns`) in control periods from the trial's first sample,
    /// rounded to the nearest; `None` for a sample before cycle 0.
    ///
    /// Why time and not the cycle of the reference in use: in real time the converter's and
    /// the boards' 1 kHz clocks are not phase-locked, so the driver now and then sees one
    /// reference at two readings and skips the next. Filing by that label left a cycle
    /// without a state for each skip (99.5 % coverage); the boards' samples are one per
    /// period on their own clock, so filed by time each cycle gets one. The anchor is the
    /// first state's sample time less its label's cycles: in lockstep, where each state is
    /// sampled exactly `cycle` periods after the motion start, both give the same cycle.
    /// A backend that does not stamp its samples (time 0) is filed by the label.
    pub(super) fn cycle_of(&mut self, s: &MuscleState, period_ns: u64) -> Option<u64> {
        let t = s.header.trace.origin_capture_ns;
        if t == 0 || period_ns == 0 {
            return Some(s.cycle);
        }
        let anchor = *self
            .anchor_ns
            .get_or_insert_with(|| t.saturating_sub(s.cycle.saturating_mul(period_ns)));
        let since = (t + period_ns / 2).checked_sub(anchor)?;
        Some(since / period_ns)
    }
}
