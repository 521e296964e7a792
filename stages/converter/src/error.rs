//! The converter's one error type.

use myoflow_model::laws::LawError;

/// Why the converter refused a configuration or a corrections message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConverterError {
    #[error("converter: motion '{motion}' has {got} joints, robot '{robot}' has {want}")]
    JointMismatch {
        motion: String,
        robot: String,
        got: usize,
        want: usize,
    },
    #[error(
        "converter: robot '{robot}' has {muscles} muscles and {joints} joints; the wire \
         carries 1..={max_muscles} muscles and 1..={max_joints} joints"
    )]
    RobotTooLarge {
        robot: String,
        muscles: usize,
        joints: usize,
        max_muscles: usize,
        max_joints: usize,
    },
    #[error("converter: parameter `{param}` {problem}")]
    Param {
        param: &'static str,
        problem: String,
    },
    #[error(
        "converter: motion '{motion}' is {cycles} cycles at {period_ns} ns; it must have \
         2..={max} cycles"
    )]
    MotionLength {
        motion: String,
        cycles: u64,
        period_ns: u64,
        max: usize,
    },
    /// A corrections message does not fit the motion being played; nothing was copied.
    #[error("converter: corrections for trial {for_trial} rejected: {problem}")]
    Corrections { for_trial: u32, problem: String },
    #[error("converter: {0}")]
    Law(#[from] LawError),
}
