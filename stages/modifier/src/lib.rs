//! Modifier stage: learns, from one trial of the motion, the corrections the converter
//! plays in the next one (paper, section II).
//!
//! - **Antagonist modifier** (Eq. 1): every muscle's measured tension is recorded per cycle
//!   of the motion, indexed by the cycle the motor driver reports (so a dropped or repeated
//!   sample neither shifts nor stretches the record), with the roles the converter
//!   classified for that cycle. At the end of the motion the laws' recorder turns it into
//!   `C max(T - T_threshold, 0)` on antagonists and smooths it; with the need threshold (on
//!   by default, `myoflow_model::laws::need`) T_threshold is, per muscle and cycle, at least
//!   the tension the planned motion needs from that muscle (inverse dynamics on the model,
//!   computed once at start-up), so a muscle that carries the arm while the motion
//!   lengthens it keeps that load. With the pose hold (on by
//!   default, `myoflow_model::laws::pose_hold`) the loaded agonists of each cycle are
//!   lengthened too, by what keeps the model's joint torques unchanged, so that the
//!   loosening cuts the internal force instead of turning the joints. The result is added
//!   to the corrections of the earlier trials (configurable).
//! - **Agonist modifier** (Eqs. 3-4): vision's timestamped racket and shuttle positions are
//!   kept; at the end of the motion the racket position at the *planned* hit time (motion
//!   start + `hit_time_s`) is interpolated linearly in time between the two valid
//!   observations around it, the shuttle position is the mean of the valid observations
//!   in a window before it, and `theta_diff = J# (P_shuttle - P_racket)` with J the model's
//!   racket Jacobian at the planned hit pose; accumulated over trials (configurable).
//!   Eq. (5), `G(theta_hat) theta_diff` on agonists, is the converter's, because theta_hat
//!   changes every cycle.
//!
//! Only what the stage is given is used: muscle states, motion events and vision targets.
//! The core reads no clock, does no I/O, and after [`Modifier::new`] allocates only at the
//! end of a motion (the corrections' trajectory and the pose hold's solves, once per trial).
//! The antagonist law's per-cycle solves run as the states come in (`frontier`), and so do
//! the internal-force law's smoothing and torque-neutral passes behind them
//! (`modifier::passes`), so that the end of a motion, one stage step, stays short enough
//! for the supervisor's heartbeat.

mod args;
mod error;
mod frontier;
mod modifier;
mod params;
mod report;
mod stage;
mod vision;

pub use args::*;
pub use error::ModifierError;
pub use modifier::{Ignored, Modifier};
pub use params::{ModifierParams, RacketEstimate};
pub use report::{
    AgonistEstimate, AgonistOutcome, AgonistSkip, AntagonistOutcome, AntagonistSkip, FinishCause,
    StartSource, TrialReport,
};
pub use stage::{ModifierStage, ModifierSummary, ModifierTask, TrialLine};
