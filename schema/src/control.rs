//! Motion events, per-motion corrections and the lockstep clock.

use crate::{Header, MAX_JOINTS};
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// What happened to a motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::MotionEventKind@v2")]
pub struct MotionEventKind(pub u32);

impl MotionEventKind {
    /// The converter started playing the motion of `trial`.
    pub const STARTED: Self = Self(1);
    /// The converter played the last cycle of `trial`.
    pub const ENDED: Self = Self(2);
}

/// Motion start/end (converter -> modifier, fake hardware).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::MotionEvent@v2")]
pub struct MotionEvent {
    pub header: Header,
    pub kind: MotionEventKind,
    /// Trial number, starting at 1.
    pub trial: u32,
    /// Number of control cycles in the motion.
    pub cycles: u64,
    /// Control period, ns.
    pub period_ns: u64,
}

/// User header of the corrections service (modifier -> converter). The `[f64]` payload holds
/// the antagonist length corrections over the whole next motion, cycle-major:
/// `payload[cycle * muscles + i]` is Δl_antagonist of muscle i at that cycle, m.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::CorrectionsHeader@v2")]
pub struct CorrectionsHeader {
    pub header: Header,
    /// The trial these corrections are for (the next one to play).
    pub for_trial: u32,
    /// Number of muscles per cycle in the payload.
    pub muscles: u32,
    /// Number of cycles in the payload.
    pub cycles: u64,
    /// Number of valid entries in `theta_diff_rad`.
    pub joint_count: u32,
    /// Non-zero when `theta_diff_rad` holds an agonist correction.
    pub agonist_valid: u32,
    /// Joint-angle correction θ_diff of the agonist modifier (Eq. 4), rad, per joint.
    pub theta_diff_rad: [f64; MAX_JOINTS],
}

/// Lockstep clock tick (supervisor -> every stage).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::LockstepTick@v2")]
pub struct LockstepTick {
    /// Tick to execute, starting at 1.
    pub tick: u64,
    /// Simulated time at this tick, ns.
    pub sim_time_ns: u64,
}

/// A stage's report that it finished a tick (every stage -> supervisor).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::LockstepDone@v2")]
pub struct LockstepDone {
    /// The tick finished.
    pub tick: u64,
    /// Index of the stage in the pipeline file.
    pub stage_index: u32,
    /// Number of samples the stage published in this tick.
    pub published: u32,
    /// Running hash of everything the stage has published so far.
    pub log_hash: u64,
}
