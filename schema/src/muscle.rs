//! Muscle vectors: references, motor commands, sensor readings and the combined state.

use crate::{Header, MAX_MUSCLES};
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Reference muscle lengths for one control cycle (converter -> motor driver).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::MuscleRef@v2")]
pub struct MuscleRef {
    pub header: Header,
    /// Trial (motion execution) number, starting at 1; 0 while no motion plays.
    pub trial: u32,
    /// Number of valid entries in the arrays.
    pub count: u32,
    /// Cycle index within the motion (0 at its start).
    pub cycle: u64,
    /// Bit i set: muscle i is an antagonist at this cycle (the uncorrected model reference
    /// lengthens it), else an agonist; classified once, by the converter, for everyone.
    pub antagonist_mask: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Reference muscle (wire) length L_ref, m, corrections included.
    pub length_ref_m: [f64; MAX_MUSCLES],
}

/// Target tensions for the motors (motor driver -> hardware backend).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::MotorCommand@v2")]
pub struct MotorCommand {
    pub header: Header,
    /// Number of valid entries in the arrays.
    pub count: u32,
    /// Non-zero when the driver is in a safe state (watchdog hold/ramp, shutdown).
    pub safe_state: u32,
    /// Target tension T_target, N, already clamped to [0, T_max].
    pub target_tension_n: [f64; MAX_MUSCLES],
}

/// What the motor boards measure (hardware -> motor driver).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::SensorReading@v2")]
pub struct SensorReading {
    pub header: Header,
    /// Number of valid entries in the arrays.
    pub count: u32,
    /// Non-zero when the board-level watchdog has relaxed the motors.
    pub board_watchdog: u32,
    /// `header.seq` of the last motor command the boards took (0: none yet): how the driver
    /// knows its safe stop arrived before it exits.
    pub command_seq: u64,
    /// Measured muscle (wire) length L from the motor encoder, m.
    pub length_m: [f64; MAX_MUSCLES],
    /// Measured muscle tension T from the tension sensor, N.
    pub tension_n: [f64; MAX_MUSCLES],
}

/// Muscle state as the motor driver sees it (motor driver -> converter, modifier).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::MuscleState@v2")]
pub struct MuscleState {
    pub header: Header,
    /// Trial the reference in use belonged to (0 = none).
    pub trial: u32,
    /// Number of valid entries in the arrays.
    pub count: u32,
    /// Motion cycle of the reference in use (copied from its `MuscleRef`).
    pub cycle: u64,
    /// Roles at that cycle (copied from its `MuscleRef`): bit i set = antagonist.
    pub antagonist_mask: u32,
    /// Non-zero while the motor driver's watchdog holds or ramps.
    pub watchdog: u32,
    /// Measured muscle length L, m.
    pub length_m: [f64; MAX_MUSCLES],
    /// Measured tension T, N.
    pub tension_n: [f64; MAX_MUSCLES],
    /// Target tension commanded this cycle, N.
    pub target_tension_n: [f64; MAX_MUSCLES],
}

macro_rules! zeroed_default {
    ($($t:ty),*) => {$(
        impl Default for $t {
            fn default() -> Self {
                Self::zeroed()
            }
        }
    )*};
}

impl MuscleRef {
    /// All zero: no motion, no muscles.
    pub const fn zeroed() -> Self {
        Self {
            header: Header::ZERO,
            trial: 0,
            count: 0,
            cycle: 0,
            antagonist_mask: 0,
            reserved: 0,
            length_ref_m: [0.0; MAX_MUSCLES],
        }
    }
}

impl MotorCommand {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            header: Header::ZERO,
            count: 0,
            safe_state: 0,
            target_tension_n: [0.0; MAX_MUSCLES],
        }
    }
}

impl SensorReading {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            header: Header::ZERO,
            count: 0,
            board_watchdog: 0,
            command_seq: 0,
            length_m: [0.0; MAX_MUSCLES],
            tension_n: [0.0; MAX_MUSCLES],
        }
    }
}

impl MuscleState {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            header: Header::ZERO,
            trial: 0,
            count: 0,
            cycle: 0,
            antagonist_mask: 0,
            watchdog: 0,
            length_m: [0.0; MAX_MUSCLES],
            tension_n: [0.0; MAX_MUSCLES],
            target_tension_n: [0.0; MAX_MUSCLES],
        }
    }
}

zeroed_default!(MuscleRef, MotorCommand, SensorReading, MuscleState);

// The role masks carry one bit per muscle.
const _: () = assert!(MAX_MUSCLES <= 32);
