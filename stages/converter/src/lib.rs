//! Converter stage: plays the planned motion trial after trial at the control rate, turns
//! the reference joint angles into reference muscle lengths with the kinematic model, and
//! adds the two modifiers' corrections (paper, section II):
//!
//! `L_ref(t) = l(q_ref(t)) + dl_antagonist(t) + [agonist] G(theta_hat) theta_diff`
//!
//! - `l(q_ref(t))`: the model's tendon lengths at the planned pose (computed once for the
//!   whole motion in [`Converter::new`]); its velocity classifies every muscle as agonist or
//!   antagonist at every cycle (`laws::roles::classify`), published as the reference's
//!   `antagonist_mask` so that every stage uses the same roles;
//! - `dl_antagonist(t)`: the modifier's smoothed Eq. (1) trajectory for this trial, added to
//!   every muscle as it is (it is zero where no muscle was a loaded antagonist);
//! - `G(theta_hat) theta_diff` (Eq. 5): the agonist modifier's joint correction mapped to
//!   muscle lengths with the muscle Jacobian at the joint angles estimated from the
//!   measured muscle state (there are no joint sensors), added to agonists only.
//!
//! Corrections for trial n arrive from the modifier after trial n-1 ended; they are copied
//! into a preallocated buffer when they arrive and take effect at the start of their trial,
//! never in the middle of one. The step reads no clock and does not allocate.

mod args;
mod converter;
mod corrections;
mod error;
mod params;
mod phase;
mod stage;

pub use args::*;
pub use converter::{Converter, Phase, StepOutput};
pub use corrections::CorrectionsDisposition;
pub use error::ConverterError;
pub use myoflow_model::wire_fit::MAX_MOTION_CYCLES;
pub use params::ConverterParams;
pub use phase::{PERSISTENCE, PhaseLock};
pub use stage::{ConverterStage, ConverterSummary, ConverterTask};
