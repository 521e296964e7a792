//! How one trial went, for the run summary.

use serde::Serialize;

/// One trial (one execution of the motion, from its STARTED to its ENDED event).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialOutcome {
    /// Trial number from the motion events, starting at 1.
    pub trial: u32,
    /// Whether the racket face hit the shuttle.
    pub hit: bool,
    /// Closest approach of the cork centre to the face disc, m; `None` on a hit (or if the
    /// trial ended before a single step).
    pub miss_distance_m: Option<f64>,
    /// Time of the hit after the trial started, s.
    pub hit_time_s: Option<f64>,
    /// Where the cork centre met the face, in the face frame [u along the head's long axis,
    /// v across it], m from the face centre; `None` without a hit. Tells how far off centre
    /// a hit was (the face's semi-axes are 0.14 m x 0.11 m).
    pub hit_point_on_face_m: Option<[f64; 2]>,
    /// Speed of the face into the shuttle along its normal at the hit, m/s.
    pub hit_normal_speed_m_s: Option<f64>,
    /// Largest true (ground-truth, noise-free) tension of any muscle during the trial, N.
    /// The fake hardware does not know the roles, so this is not restricted to antagonists.
    pub peak_true_tension_n: f64,
    /// The muscle that reached it.
    pub peak_tension_muscle: String,
    /// When it was reached after the trial started, s.
    pub peak_tension_time_s: f64,
    /// Control cycles stepped during the trial.
    pub cycles: u64,
    /// Whether the trial's ENDED event arrived (false: the next trial started, or the run
    /// stopped, first).
    pub ended: bool,
}
