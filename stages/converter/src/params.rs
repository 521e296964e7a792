//! The converter's configuration.

use myoflow_model::EstimatorParams;
use myoflow_model::laws::DEFAULT_DEAD_BAND_M_PER_S;
use serde::Deserialize;

/// Converter settings. `serde(default)`: fields left out take [`ConverterParams::default`].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConverterParams {
    /// Control period, ns (> 0). Default 1 ms: the paper's 1 kHz muscle loop.
    pub period_ns: u64,
    /// Trials to play, 0 = keep repeating. Default 3: the paper's experiment 2 (plain,
    /// agonist-corrected, both corrections).
    pub trials: u32,
    /// Cycles holding the first pose before trial 1. Default 500 (0.5 s): the arm settles
    /// on the first pose before it starts to move.
    pub lead_in_cycles: u64,
    /// Cycles between the last cycle of a trial and the first of the next, holding the
    /// first pose. Default 1000 (1 s): the arm comes to rest, and the modifier has the
    /// time to compute and send the corrections (a few ms).
    pub pause_cycles: u64,
    /// After a pause, cycles to keep waiting for the modifier's corrections for the next
    /// trial before playing it without them. Default 0: never wait (a deterministic
    /// schedule; the pause is long enough in practice).
    pub max_wait_cycles: u64,
    /// Dead band of the role classification on dL_ref/dt, m/s (>= 0). Default: the laws'
    /// `DEFAULT_DEAD_BAND_M_PER_S` (0.1 mm/s).
    pub dead_band_m_per_s: f64,
    /// The joint estimator for theta_hat (warm started every cycle).
    pub estimator: EstimatorParams,
}

impl Default for ConverterParams {
    fn default() -> Self {
        Self {
            period_ns: 1_000_000,
            trials: 3,
            lead_in_cycles: 500,
            pause_cycles: 1000,
            max_wait_cycles: 0,
            dead_band_m_per_s: DEFAULT_DEAD_BAND_M_PER_S,
            estimator: EstimatorParams::default(),
        }
    }
}
