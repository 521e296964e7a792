//! The driver's configuration: the watchdog's three time constants.

use serde::{Deserialize, Serialize};

/// Watchdog timing. `serde(default)`: fields left out take [`MotorDriverParams::default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorDriverParams {
    /// A reference older than this (its `header.publish_ns` against `now_ns`) trips the
    /// watchdog, ns (> 0). Default 20 ms: 20 missed converter cycles at 1 kHz, far above the
    /// 1-2 ms a healthy pipeline takes, short enough that the arm has not gone far on a
    /// reference that no longer follows the motion.
    pub watchdog_ns: u64,
    /// After the watchdog trips, Eq. (2) keeps holding the last reference for this long, ns.
    /// Default 100 ms: a converter that restarts or a scheduling hiccup recovers without the
    /// arm moving at all.
    pub hold_ns: u64,
    /// Then the spring part of Eq. (2) ramps linearly to zero over this long, leaving the
    /// offset tension, ns (0 = drop to offset at once). Default 500 ms: slow enough that the
    /// arm sinks gently under gravity instead of falling.
    pub ramp_ns: u64,
    /// A measured length further than this from its reference is taken as a broken
    /// encoder reading and that muscle gets its offset tension instead of Eq. (2), m (> 0).
    /// Default 0.1 m: with 15-45 mm moment arms that is 2-7 rad of joint error, beyond any
    /// pose the arm can reach, while Eq. (2) saturates at T_max after about 17 mm anyway, so
    /// a plausible length never comes near the bound.
    pub max_length_error_m: f64,
    /// No new sensor reading for longer than this trips the driver to offset tensions at
    /// that deadline ([`crate::ReadingWatch`]), ns. Default 5 ms: five board samples, well
    /// past a late wake-up, and far too short for the arm to move on stale lengths.
    pub reading_timeout_ns: u64,
}

impl Default for MotorDriverParams {
    fn default() -> Self {
        Self {
            watchdog_ns: 20_000_000,
            hold_ns: 100_000_000,
            ramp_ns: 500_000_000,
            reading_timeout_ns: 5_000_000,
            max_length_error_m: 0.1,
        }
    }
}
