//! The modifier's one error type.

use myoflow_model::laws::LawError;

/// Why the modifier refused a configuration, an event or a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModifierError {
    #[error("modifier: motion '{motion}' has {got} joints, robot '{robot}' has {want}")]
    JointMismatch {
        motion: String,
        robot: String,
        got: usize,
        want: usize,
    },
    #[error(
        "modifier: robot '{robot}' has {muscles} muscles and {joints} joints; the wire \
         carries 1..={max_muscles} muscles and 1..={max_joints} joints"
    )]
    RobotTooLarge {
        robot: String,
        muscles: usize,
        joints: usize,
        max_muscles: usize,
        max_joints: usize,
    },
    #[error("modifier: parameter `{param}` {problem}")]
    Param {
        param: &'static str,
        problem: String,
    },
    #[error(
        "modifier: motion '{motion}' is {cycles} cycles at {period_ns} ns; it must have 2..={max}"
    )]
    MotionLength {
        motion: String,
        cycles: u64,
        period_ns: u64,
        max: usize,
    },
    /// A motion event describes another motion than the one configured (the converter and
    /// the modifier were started with different motion files or periods).
    #[error(
        "modifier: motion event for trial {trial} says {cycles} cycles at {period_ns} ns, \
         the modifier was configured for {want_cycles} cycles at {want_period_ns} ns"
    )]
    EventMismatch {
        trial: u32,
        cycles: u64,
        period_ns: u64,
        want_cycles: u64,
        want_period_ns: u64,
    },
    #[error("modifier: no trial has finished yet, there are no corrections to publish")]
    NoTrialFinished,
    #[error(
        "modifier: corrections payload has {got} values, expected {expected} (cycles x muscles)"
    )]
    PayloadLength { got: usize, expected: usize },
    #[error("modifier: {0}")]
    Law(#[from] LawError),
}
