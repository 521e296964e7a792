//! The one error type of the control laws.
//!
//! The laws run inside stage loops, so a bad input must come back as a value the stage can
//! log and survive, never as a panic. Every variant names the law (`item`) and the argument
//! at fault so a log line points at the caller that passed it.

use thiserror::Error;

/// Why a control law refused its inputs. Nothing is written to the output on error.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LawError {
    /// A slice or matrix dimension disagrees with the others.
    #[error("laws::{item}: `{arg}` has {got} entries, expected {expected}")]
    LengthMismatch {
        item: &'static str,
        arg: &'static str,
        got: usize,
        expected: usize,
    },
    /// A parameter is outside its documented range.
    #[error("laws::{item}: parameter `{param}` {problem}")]
    InvalidParameter {
        item: &'static str,
        param: &'static str,
        problem: String,
    },
    /// An input that feeds a matrix decomposition is NaN or infinite.
    #[error("laws::{item}: `{arg}` contains a non-finite value")]
    NonFinite {
        item: &'static str,
        arg: &'static str,
    },
    /// The antagonist recorder was asked to record more cycles than it was built for.
    #[error(
        "laws::AntagonistRecorder::record: full after {capacity} cycles \
         (motion longer than the capacity it was built with); cycle dropped"
    )]
    RecorderFull { capacity: usize },
    /// A joint index of the agonist selection is not a joint of the Jacobian.
    #[error("laws::{item}: joint index {joint} out of range (the Jacobian has {joints} joints)")]
    JointOutOfRange {
        item: &'static str,
        joint: usize,
        joints: usize,
    },
    /// A joint appears twice in the agonist selection.
    #[error("laws::{item}: joint index {joint} selected twice")]
    DuplicateJoint { item: &'static str, joint: usize },
    /// Two correction trajectories of different shapes cannot be added.
    #[error(
        "laws::{item}: trajectory is {got_cycles} cycles x {got_muscles} muscles, \
         expected {expected_cycles} x {expected_muscles}"
    )]
    ShapeMismatch {
        item: &'static str,
        got_cycles: usize,
        got_muscles: usize,
        expected_cycles: usize,
        expected_muscles: usize,
    },
    /// The SVD of the selected Jacobian did not converge.
    #[error("laws::{item}: the stiffness matrix is not positive definite (a non-finite input?)")]
    NotPositiveDefinite { item: &'static str },
    #[error("laws::{item}: SVD of the selected Jacobian columns did not converge")]
    SvdFailed { item: &'static str },
}

/// Checks one slice length; shared by every law.
pub(crate) fn check_len(
    item: &'static str,
    arg: &'static str,
    got: usize,
    expected: usize,
) -> Result<(), LawError> {
    if got == expected {
        Ok(())
    } else {
        Err(LawError::LengthMismatch {
            item,
            arg,
            got,
            expected,
        })
    }
}
