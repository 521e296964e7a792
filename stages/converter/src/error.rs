//! The converter's one error type.

use myoflow_model::WireFitError;
use myoflow_model::laws::LawError;

/// Why the converter refused a configuration or a corrections message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConverterError {
    /// The robot or the motion does not fit the wire or the per-motion buffers.
    #[error("converter: {0}")]
    Fit(#[from] WireFitError),
    #[error("converter: parameter `{param}` {problem}")]
    Param {
        param: &'static str,
        problem: String,
    },
    /// A corrections message does not fit the motion being played; nothing was copied.
    #[error("converter: corrections for trial {for_trial} rejected: {problem}")]
    Corrections { for_trial: u32, problem: String },
    #[error("converter: {0}")]
    Law(#[from] LawError),
}
