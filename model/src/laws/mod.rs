//! The paper's control laws (Koga et al. 2019, section II) as pure functions: no I/O, no
//! clocks, no robot types, only slices, `nalgebra` matrices and `glam` vectors, so every
//! stage can call them and tests can check them against hand-computed numbers.
//!
//! Flow over one motion (trial) and into the next:
//!
//! - **Every control cycle** (1 kHz):
//!   - [`roles::classify`] sorts muscles into agonists and antagonists from the model's
//!     reference-length velocity (stretched = antagonist).
//!   - [`antagonist::AntagonistRecorder::record`] stores Eq. (1) for the antagonists from the
//!     measured tensions.
//!   - [`agonist::agonist_length_corrections`] turns the current joint correction into
//!     muscle-length corrections with `G(theta_hat)` (Eq. 5), agonists only.
//!   - The converter sends `L_ref = model reference + accumulated antagonist correction of
//!     this cycle + agonist correction`; the motor driver applies [`motor::target_tensions`]
//!     (Eq. 2), then [`motor::clamp_tensions`].
//! - **Per vision estimate / at the planned hit time**: [`agonist::position_error`] (Eq. 3)
//!   and [`agonist::theta_diff`] (Eq. 4) give the joint correction theta_diff; the racket
//!   at the hit is the model's prediction plus the model error
//!   [`racket_error::fit_racket_error`] fits to every frame that saw the marker.
//! - **At the end of a motion**: [`antagonist::AntagonistRecorder::finish`] smooths the
//!   record into a [`antagonist::CorrectionTrajectory`] (cycle-major, the wire layout).
//! - **Into the next motion**: [`antagonist::CorrectionTrajectory::accumulate`] adds it to
//!   the corrections of the earlier trials; that total, and theta_diff, are what the next
//!   trial plays with.
//!
//! All slice functions check lengths and return [`LawError`] rather than panic, write into
//! caller buffers and do not allocate, except the pseudo-inverse (small, per vision
//! estimate) and the end-of-motion smoothing result.

pub mod agonist;
pub mod antagonist;
mod error;
pub mod internal;
pub mod motor;
pub mod need;
pub mod neutral;
mod normal;
pub mod pose_hold;
pub mod racket_error;
pub mod roles;

pub use agonist::{
    AgonistParams, DEFAULT_ELBOW_JOINT, JointCorrectionInfo, agonist_length_corrections,
    position_error, selected_damped_inverse, selected_pseudo_inverse, theta_diff,
};
pub use antagonist::{
    AntagonistLaw, AntagonistParams, AntagonistRecorder, CorrectionTrajectory, InternalForceLaw,
    KGF_N, RoleGatedLaw, antagonist_correction, antagonist_corrections, hold_edges,
    hold_edges_rows, hold_role_edges, hold_role_edges_rows, moving_average, moving_average_rows,
};
pub use error::LawError;
pub use motor::{clamp_tension, clamp_tensions, target_tension, target_tensions};
pub use need::{DEFAULT_NEED_WEIGHT_M, NeededTensions};
pub use neutral::TorqueNeutral;
pub use pose_hold::PoseHold;
pub use racket_error::{RacketErrorFit, RacketErrorParams, fit_racket_error};
pub use roles::{
    DEFAULT_DEAD_BAND_M_PER_S, Role, classify, classify_trajectory, mask_from_roles,
    near_antagonist_mask, roles_from_mask,
};
