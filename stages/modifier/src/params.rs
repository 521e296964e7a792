//! The modifier's configuration.

use myoflow_model::laws::{AgonistParams, AntagonistParams, RacketErrorParams};
use serde::{Deserialize, Serialize};

/// Where Eq. (3)'s racket position comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RacketEstimate {
    /// The model's racket along the commanded swing plus the racket's model error fitted to
    /// every frame that saw the marker ([`myoflow_model::laws::fit_racket_error`]): works
    /// when the marker was not seen at the hit itself (it turns away from the cameras or
    /// leaves their view on some robots). Default.
    #[default]
    ModelError,
    /// The observations themselves, linear between the two frames around the hit (they
    /// must exist and be at most `max_bracket_gap_ns` apart): the first implementation.
    Bracket,
}

/// Modifier settings. `serde(default)`: fields left out take [`ModifierParams::default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModifierParams {
    /// Control period of the motion, ns (> 0); must match the converter's, which every
    /// motion event carries and is checked against.
    pub period_ns: u64,
    /// Eq. (1) and its smoothing.
    pub antagonist: AntagonistParams,
    /// Eq. (4): joint set (default: the elbow only, as in the paper), gain, limit.
    pub agonist: AgonistParams,
    /// Compute antagonist corrections. Default true.
    pub antagonist_enabled: bool,
    /// First trial whose tensions Eq. (1) learns from, >= 1. Default 1; the paper's
    /// experiment 2 learns from swing 2 on (swing 2 runs with the agonist correction only).
    pub antagonist_from_trial: u32,
    /// First trial whose vision Eqs. (3)-(4) learn from, >= 1. Default 1.
    pub agonist_from_trial: u32,
    /// Last trial whose vision Eqs. (3)-(4) learn from (the correction is kept after it).
    /// Default `u32::MAX`: every swing refines it. The paper corrects once, from swing 1
    /// (1).
    pub agonist_until_trial: u32,
    /// Compute agonist corrections. Default true.
    pub agonist_enabled: bool,
    /// Add each trial's antagonist corrections to the earlier ones (true, default: trial
    /// n+1 is measured with the corrections of 1..n applied, so Eq. (1) gives what is
    /// left) or replace them (false).
    pub accumulate_antagonist: bool,
    /// The same for theta_diff. When a trial yields no agonist estimate, an accumulated
    /// total is kept; without accumulation the next trial gets none.
    pub accumulate_agonist: bool,
    /// The two racket observations around the hit time may be at most this far apart, ns.
    /// Default 100 ms: one lost frame at 30 fps (a 67 ms gap) still interpolates, a longer
    /// blackout does not (at swing speed the racket moves tens of cm in that time).
    pub max_bracket_gap_ns: u64,
    /// The shuttle position is the mean of the valid observations captured in
    /// `[hit - shuttle_window_ns, hit]`, ns. Default 500 ms (~15 frames): the hanging
    /// shuttle is still before the hit, so averaging only removes vision noise.
    pub shuttle_window_ns: u64,
    /// A shuttle observation this far from the mean of the earlier ones means the racket
    /// struck it; it and later ones are left out, m. Default 0.03: ten times the vision
    /// stage's cork error, far less than a struck shuttle's travel between frames.
    pub shuttle_moved_m: f64,
    /// The racket's closest approach to the shuttle is searched within this much of the
    /// planned hit time, ns. Default 150 ms: a swing early or late by a few frames.
    pub racket_search_ns: u64,
    /// How the racket at the hit is found.
    pub racket_estimate: RacketEstimate,
    /// Eq. (4)'s Jacobian at the pose of the racket's closest approach (the plan at that
    /// cycle plus the correction the trial played; true, default) or at the planned hit
    /// pose (false, the paper's). A constant joint offset moves the racket at time t by
    /// J(q(t)) theta_diff, so the miss found at the closest approach is corrected with the
    /// Jacobian of that instant's pose.
    pub jacobian_at_closest: bool,
    /// The model-error fit of [`RacketEstimate::ModelError`].
    pub racket_error: RacketErrorParams,
    /// Fraction of the motion's cycles that must have a muscle state for the antagonist
    /// corrections to be updated, 0..=1. Default 0.9: a few dropped samples are filled from
    /// their neighbour, a trial the driver mostly missed is not learned from.
    pub min_recorded_fraction: f64,
    /// After the motion's ENDED event, the trial is finished when the state of its last
    /// cycle arrives or the driver moves on, or at the latest after this long, ns
    /// ([`crate::Modifier::poll`]). Default 100 ms.
    pub end_timeout_ns: u64,
    /// Vision observations kept, count (>= 2). Default 1024: 34 s at 30 fps, several
    /// trials.
    pub vision_capacity: usize,
}

impl Default for ModifierParams {
    fn default() -> Self {
        Self {
            period_ns: 1_000_000,
            antagonist: AntagonistParams::default(),
            agonist: AgonistParams::default(),
            antagonist_enabled: true,
            antagonist_from_trial: 1,
            agonist_from_trial: 1,
            agonist_until_trial: u32::MAX,
            agonist_enabled: true,
            accumulate_antagonist: true,
            accumulate_agonist: true,
            max_bracket_gap_ns: 100_000_000,
            shuttle_window_ns: 500_000_000,
            shuttle_moved_m: 0.03,
            racket_search_ns: 150_000_000,
            racket_estimate: RacketEstimate::default(),
            jacobian_at_closest: true,
            racket_error: RacketErrorParams::default(),
            min_recorded_fraction: 0.9,
            end_timeout_ns: 100_000_000,
            vision_capacity: 1024,
        }
    }
}
