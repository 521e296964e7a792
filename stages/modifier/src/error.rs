//! The modifier's one error type.

use myoflow_model::WireFitError;
use myoflow_model::laws::LawError;

/// Why the modifier refused a configuration, an event or a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModifierError {
    /// The robot or the motion does not fit the wire or the per-motion buffers.
    #[error("modifier: {0}")]
    Fit(#[from] WireFitError),
    #[error("modifier: parameter `{param}` {problem}")]
    Param {
        param: &'static str,
        problem: String,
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
