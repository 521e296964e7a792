//! Heartbeat and statistics every stage publishes.

use crate::Header;
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Capacity of the stage name, bytes (UTF-8, zero padded).
pub const STAGE_NAME_LEN: usize = 32;

/// Coarse health of a stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::StageHealth@v2")]
pub struct StageHealth(pub u32);

impl StageHealth {
    pub const STARTING: Self = Self(0);
    pub const RUNNING: Self = Self(1);
    /// The motor driver's watchdog holds the last reference.
    pub const WATCHDOG_HOLD: Self = Self(2);
    /// The motor driver's watchdog ramps to offset tension.
    pub const WATCHDOG_RAMP: Self = Self(3);
    pub const STOPPING: Self = Self(4);
    /// A bridge stage whose Zenoh link to the other computer is down: what crosses it is
    /// lost (and counted) until the link is back. A new value, not a new layout: older
    /// readers show it as an unknown health.
    pub const LINK_DOWN: Self = Self(5);
}

/// Periodic heartbeat with the stage's statistics (every stage -> supervisor, status).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::Heartbeat@v2")]
pub struct Heartbeat {
    pub header: Header,
    /// Stage name, UTF-8, zero padded.
    pub stage: [u8; STAGE_NAME_LEN],
    /// Operating-system process id.
    pub pid: u32,
    pub health: StageHealth,
    /// Schema version the stage was built with.
    pub schema_version: u32,
    /// How often the supervisor has restarted this stage, count.
    pub restarts: u32,
    /// Samples received since start.
    pub messages_in: u64,
    /// Samples published since start.
    pub messages_out: u64,
    /// Periodic deadlines missed since start.
    pub deadline_misses: u64,
    /// Samples lost on the stage's inputs since start, count: gaps in the publishers'
    /// `header.seq` (a full subscriber queue drops its oldest sample for a new one). Not
    /// the samples a sampled input passes over by design (the run summary's `superseded`).
    pub dropped: u64,
    /// Processing time per step, ns: p50, p99, max.
    pub processing_ns: [u64; 3],
    /// Age of the newest input when the step ran, ns: p50, p99, max.
    pub input_age_ns: [u64; 3],
}

impl Heartbeat {
    /// Zero statistics for `stage` (truncated to [`STAGE_NAME_LEN`] bytes at a char boundary).
    pub fn new(stage: &str, pid: u32) -> Self {
        let mut name = [0u8; STAGE_NAME_LEN];
        let mut end = stage.len().min(STAGE_NAME_LEN);
        while !stage.is_char_boundary(end) {
            end -= 1;
        }
        name[..end].copy_from_slice(&stage.as_bytes()[..end]);
        Self {
            header: Header::ZERO,
            stage: name,
            pid,
            health: StageHealth::STARTING,
            schema_version: crate::SCHEMA_VERSION,
            restarts: 0,
            messages_in: 0,
            messages_out: 0,
            deadline_misses: 0,
            dropped: 0,
            processing_ns: [0; 3],
            input_age_ns: [0; 3],
        }
    }

    /// The stage name as text (up to the first zero byte).
    pub fn stage_name(&self) -> &str {
        let end = self
            .stage
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(STAGE_NAME_LEN);
        std::str::from_utf8(&self.stage[..end]).unwrap_or("<invalid utf-8>")
    }
}
