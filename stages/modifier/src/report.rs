//! What the modifier learned from a finished trial, and why it learned nothing when it did
//! not: the diagnostics a stage logs and `myoflow run` summarises.

use glam::DVec3;
use myoflow_model::laws::LawError;
use myoflow_schema::MAX_JOINTS;

/// Where the motion's start time (the origin of the planned hit time) came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartSource {
    /// The converter's STARTED event (`header.publish_ns`).
    Event,
    /// No STARTED event was seen: the first muscle state of the trial, `publish_ns -
    /// cycle * period` (about one control period late: the driver publishes a cycle after
    /// the converter).
    FirstState,
    /// Neither: no agonist correction.
    Unknown,
}

/// What finished the trial's recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FinishCause {
    /// The muscle state of the last cycle arrived (after or before ENDED).
    LastCycle,
    /// After ENDED a muscle state of another trial (or of no trial) arrived: the driver
    /// moved on, the last cycles' states were dropped.
    DriverMovedOn,
    /// The next trial started before the last state arrived.
    NextTrialStarted,
    /// `end_timeout_ns` passed after ENDED ([`crate::Modifier::poll`]).
    Timeout,
}

/// Why the antagonist corrections were not updated by this trial.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AntagonistSkip {
    #[error("antagonist modifier disabled")]
    Disabled,
    #[error("the antagonist modifier learns from trial {from} on")]
    BeforeFirstTrial { from: u32 },
    #[error("only {recorded} of {cycles} cycles have a muscle state, {needed} needed")]
    TooFewCycles {
        recorded: u64,
        cycles: u64,
        needed: u64,
    },
    #[error("{0}")]
    Law(LawError),
}

/// The antagonist side of a trial.
#[derive(Debug, Clone, PartialEq)]
pub enum AntagonistOutcome {
    /// Eq. (1) was recorded and smoothed; the total now includes it.
    Updated {
        /// Largest smoothed correction of this trial alone (Eq. 1 and pose hold), m.
        max_correction_m: f64,
        /// Largest shortening in it, m (>= 0; the internal-force law shortens the muscles
        /// that its least tensions load more than they carried, slack ones by their slack).
        max_shortening_m: f64,
        /// Largest agonist lengthening of the pose hold in it, m (0 with it off).
        max_pose_hold_m: f64,
        /// Largest joint torque the smoothed corrections applied in the model before the
        /// torque-neutral compensation balanced it, N m (0 with it off).
        max_neutral_torque_n_m: f64,
        /// Cycles without a state, filled from the nearest earlier recorded cycle (the
        /// first recorded one for a leading gap).
        filled_cycles: u64,
        /// Cycles the internal-force law had no reference for (lost or not sent), whose
        /// slack muscles it left as measured.
        unreferenced_cycles: u64,
        /// Cycles whose law row ran at the end of the motion; the others ran as their
        /// states came in (normally only the last cycle and any without a state after it
        /// are left, plus rows a late input put back that the per-state budget had not
        /// caught up: the end of a motion must not stall the stage).
        end_cycles: u64,
    },
    Skipped(AntagonistSkip),
}

impl AntagonistOutcome {
    /// One line for the stage's log: how far the next motion loosens, and how much of it is
    /// the pose hold's lengthening of agonists.
    pub fn describe(&self) -> String {
        match self {
            AntagonistOutcome::Skipped(why) => format!("antagonist skipped: {why}"),
            AntagonistOutcome::Updated {
                max_correction_m,
                max_shortening_m,
                max_pose_hold_m,
                max_neutral_torque_n_m,
                filled_cycles,
                unreferenced_cycles,
                ..
            } => {
                let mut line = format!(
                    "antagonist: loosening up to {:.2} mm",
                    max_correction_m * 1e3
                );
                if *max_shortening_m > 0.0 {
                    line.push_str(&format!(
                        ", shortening up to {:.2} mm",
                        max_shortening_m * 1e3
                    ));
                }
                if *max_pose_hold_m > 0.0 {
                    line.push_str(&format!(
                        " (pose hold up to {:.2} mm on agonists)",
                        max_pose_hold_m * 1e3
                    ));
                }
                if *max_neutral_torque_n_m > 0.0 {
                    line.push_str(&format!(
                        " (torque-neutral: up to {max_neutral_torque_n_m:.2} N m balanced)"
                    ));
                }
                if *filled_cycles > 0 {
                    line.push_str(&format!(", {filled_cycles} cycles without a state filled"));
                }
                if *unreferenced_cycles > 0 {
                    line.push_str(&format!(
                        ", {unreferenced_cycles} cycles without a reference (slack left as measured)"
                    ));
                }
                line
            }
        }
    }
}

/// Why there is no agonist estimate from this trial.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgonistSkip {
    #[error("agonist modifier disabled")]
    Disabled,
    #[error("the agonist modifier learns from trial {from} on")]
    BeforeFirstTrial { from: u32 },
    #[error("the agonist modifier learns until trial {until}; its correction is kept")]
    AfterLastTrial { until: u32 },
    #[error("the motion has no planned hit time (hit_time_s)")]
    NoHitTime,
    #[error("the motion's start time is unknown (no STARTED event, no muscle state)")]
    NoStartTime,
    #[error("no valid racket observation captured at or before the hit time {hit_ns} ns")]
    NoRacketBefore { hit_ns: u64 },
    #[error("no valid racket observation captured at or after the hit time {hit_ns} ns")]
    NoRacketAfter { hit_ns: u64 },
    #[error(
        "the racket observations around the hit time ({before_ns} and {after_ns} ns) are \
         more than {max_gap_ns} ns apart"
    )]
    BracketTooWide {
        before_ns: u64,
        after_ns: u64,
        max_gap_ns: u64,
    },
    #[error(
        "no valid racket observation within {window_ns} ns of the hit time {hit_ns} ns during \
         the motion, so the racket's model error is unknown"
    )]
    NoRacketNear { hit_ns: u64, window_ns: u64 },
    #[error("no valid shuttle observation captured in [{from_ns}, {to_ns}] ns")]
    NoShuttle { from_ns: u64, to_ns: u64 },
    #[error("{0}")]
    Law(LawError),
}

/// The agonist modifier's estimate from one trial (Eqs. 3-4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgonistEstimate {
    /// Planned hit time on the pipeline clock, ns.
    pub hit_ns: u64,
    /// When the racket passed closest to the shuttle, ns (pipeline clock).
    pub closest_ns: u64,
    /// Racket face centre at its closest approach to the shuttle, interpolated, m (robot
    /// base frame).
    pub racket_m: DVec3,
    /// Capture times of the racket observations the estimate rests on, ns: the two
    /// interpolated between, or the first and last the model-error fit used.
    pub racket_bracket_ns: [u64; 2],
    /// Racket observations the model-error fit used (0: interpolated between two frames).
    pub racket_frames: u32,
    /// Mean shuttle position, m.
    pub shuttle_m: DVec3,
    /// Shuttle observations averaged.
    pub shuttle_samples: u32,
    /// Eq. (3), m.
    pub p_diff_m: DVec3,
    /// Eq. (4) from this trial alone, rad per joint (entries past the robot's joints 0).
    pub theta_diff_rad: [f64; MAX_JOINTS],
    /// Rank kept by the pseudo-inverse.
    pub rank: usize,
    /// Factor the laws' limit applied (1 = not limited).
    pub limit_scale: f64,
}

/// The agonist side of a trial.
#[derive(Debug, Clone, PartialEq)]
pub enum AgonistOutcome {
    Computed(AgonistEstimate),
    Skipped(AgonistSkip),
}

/// A finished trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialReport {
    /// The trial that finished.
    pub trial: u32,
    /// The trial the corrections now available from `fill_corrections` are for.
    pub for_trial: u32,
    /// What closed the recording.
    pub finished_by: FinishCause,
    /// Cycles in the motion.
    pub cycles: u64,
    /// Distinct cycles that had a muscle state.
    pub recorded_cycles: u64,
    /// States for a cycle that already had one (the newest was kept).
    pub repeated_samples: u64,
    /// States of this trial taken while the driver's reference watchdog held or ramped
    /// (its references stopped: the 1 kHz loop stalled longer than the watchdog): not
    /// recorded, because the boards held a command rather than tracked the motion. The
    /// usual reason a real-time trial's coverage is below 1.
    pub watchdog_samples: u64,
    /// Where `start_ns` came from.
    pub start_source: StartSource,
    /// Motion start on the pipeline clock, ns.
    pub start_ns: Option<u64>,
    /// Largest measured tension of a muscle while an antagonist, N (0 if none).
    pub peak_antagonist_tension_n: f64,
    /// Mean measured tension over antagonist samples, N (0 if none).
    pub mean_antagonist_tension_n: f64,
    /// What this trial added to the antagonist corrections.
    pub antagonist: AntagonistOutcome,
    /// What this trial estimated for the agonist correction.
    pub agonist: AgonistOutcome,
    /// Whether the corrections for `for_trial` carry an agonist correction.
    pub agonist_valid: bool,
}

impl TrialReport {
    /// Share of the motion's cycles that had a muscle state (1 = every one), the measure of
    /// whether the recording lost anything Eq. 1 needs.
    pub fn coverage(&self) -> f64 {
        if self.cycles == 0 {
            return 0.0;
        }
        self.recorded_cycles as f64 / self.cycles as f64
    }
}

impl AgonistOutcome {
    /// One line for the stage's log: how far from the shuttle the cameras saw the racket
    /// face's centre pass, when, and the joint correction that implies, by joint name
    /// (`joint_names` in the robot's order). The centre's distance is not the miss: a
    /// swing hits while the shuttle is anywhere on the face.
    pub fn describe<'a>(&self, joint_names: impl IntoIterator<Item = &'a str>) -> String {
        let e = match self {
            AgonistOutcome::Skipped(why) => return format!("agonist skipped: {why}"),
            AgonistOutcome::Computed(e) => e,
        };
        let mm = e.p_diff_m * 1e3;
        let lead_ms = (e.closest_ns as f64 - e.hit_ns as f64) / 1e6;
        let mut line = format!(
            "agonist (vision): racket face centre {:.0} mm from the shuttle at its closest \
             (shuttle - face = {:+.0}, {:+.0}, {:+.0} mm), {:.1} ms {} the planned hit; joint \
             correction",
            mm.length(),
            mm.x,
            mm.y,
            mm.z,
            lead_ms.abs(),
            if lead_ms < 0.0 { "before" } else { "after" },
        );
        let mut any = false;
        for (name, d) in joint_names.into_iter().zip(e.theta_diff_rad) {
            if d != 0.0 {
                line.push_str(&format!(" {name} {d:+.3} rad"));
                any = true;
            }
        }
        if !any {
            line.push_str(" none");
        }
        if e.limit_scale < 1.0 {
            line.push_str(&format!(" (scaled by {:.2} to the limit)", e.limit_scale));
        }
        if e.racket_frames > 0 {
            line.push_str(&format!(
                "; racket = model + its error fitted to {} frames",
                e.racket_frames
            ));
        }
        line
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate() -> AgonistEstimate {
        let mut theta = [0.0; MAX_JOINTS];
        theta[1] = 0.25;
        theta[2] = -0.0625;
        AgonistEstimate {
            hit_ns: 1_000_000_000,
            closest_ns: 991_500_000,
            racket_m: DVec3::ZERO,
            racket_bracket_ns: [0, 0],
            racket_frames: 0,
            shuttle_m: DVec3::ZERO,
            shuttle_samples: 3,
            p_diff_m: DVec3::new(0.03, -0.04, 0.0),
            theta_diff_rad: theta,
            rank: 2,
            limit_scale: 1.0,
        }
    }

    #[test]
    fn the_log_line_names_the_miss_its_timing_and_the_corrected_joints() {
        let line = AgonistOutcome::Computed(estimate()).describe(["a", "b", "c"]);
        assert_eq!(
            line,
            "agonist (vision): racket face centre 50 mm from the shuttle at its closest \
             (shuttle - face = +30, -40, +0 mm), 8.5 ms before the planned hit; joint \
             correction b +0.250 rad c -0.062 rad"
        );
    }

    #[test]
    fn a_limited_or_skipped_estimate_says_so() {
        let mut e = estimate();
        e.limit_scale = 0.5;
        e.closest_ns = e.hit_ns + 2_000_000;
        let line = AgonistOutcome::Computed(e).describe(["a", "b", "c"]);
        assert!(line.contains("2.0 ms after the planned hit"), "{line}");
        assert!(line.ends_with("(scaled by 0.50 to the limit)"), "{line}");
        let skipped = AgonistOutcome::Skipped(AgonistSkip::NoHitTime).describe(["a"]);
        assert_eq!(
            skipped,
            "agonist skipped: the motion has no planned hit time (hit_time_s)"
        );
    }

    #[test]
    fn the_antagonist_line_gives_the_loosening_in_millimetres() {
        let updated = AntagonistOutcome::Updated {
            max_correction_m: 0.00842,
            max_shortening_m: 0.0,
            max_pose_hold_m: 0.0051,
            max_neutral_torque_n_m: 0.0,
            filled_cycles: 0,
            unreferenced_cycles: 0,
            end_cycles: 1,
        };
        assert_eq!(
            updated.describe(),
            "antagonist: loosening up to 8.42 mm (pose hold up to 5.10 mm on agonists)"
        );
        let filled = AntagonistOutcome::Updated {
            max_correction_m: 0.001,
            max_shortening_m: 0.0032,
            max_pose_hold_m: 0.0,
            max_neutral_torque_n_m: 1.234,
            filled_cycles: 3,
            unreferenced_cycles: 2,
            end_cycles: 1,
        };
        assert_eq!(
            filled.describe(),
            "antagonist: loosening up to 1.00 mm, shortening up to 3.20 mm (torque-neutral: \
             up to 1.23 N m balanced), 3 cycles without a state filled, 2 cycles without a reference (slack left as \
             measured)"
        );

        let skipped = AntagonistOutcome::Skipped(AntagonistSkip::Disabled).describe();
        assert!(skipped.starts_with("antagonist skipped: "), "{skipped}");
    }
}
