//! The wire between myoflow's processes.
//!
//! Every type here is `#[repr(C)]`, holds no pointer and no heap memory, and derives
//! iceoryx2's `ZeroCopySend`, so that a publisher can loan it in shared memory and a
//! subscriber in another process can read it in place. Variable-length data (stereo frames,
//! per-motion corrections) travel as `[u8]`/`[f64]` slices with one of the headers below as
//! the iceoryx2 user header.
//!
//! Units are SI (m, rad, N, s) and timestamps are integer nanoseconds; every field's doc
//! names its unit. Fixed capacities ([`MAX_MUSCLES`], [`MAX_JOINTS`]) always come with an
//! explicit count, and entries past the count are zero.
//!
//! The schema version is part of every type name that iceoryx2 compares when a port opens
//! a service, so two stages built from different schema versions refuse to talk instead of
//! misreading each other's bytes.

mod control;
mod header;
mod muscle;
mod services;
mod stats;
mod vision;
mod world;

pub use control::{CorrectionsHeader, LockstepDone, LockstepTick, MotionEvent, MotionEventKind};
pub use header::{Header, Trace};
pub use muscle::{MotorCommand, MuscleRef, MuscleState, SensorReading};
pub use services::{Service, ServiceName};
pub use stats::{Heartbeat, STAGE_NAME_LEN, StageHealth};
pub use vision::{FrameHeader, Observation, PixelFormat, Targets};
pub use world::WorldState;

/// Version of the wire format. Bump on any change to a type in this crate; it is baked into
/// every iceoryx2 type name (`…@v2`) so that mismatched builds fail to connect.
pub const SCHEMA_VERSION: u32 = 2;

/// Capacity of every per-muscle array on the wire.
pub const MAX_MUSCLES: usize = 32;

/// Capacity of every per-joint array on the wire.
pub const MAX_JOINTS: usize = 16;

/// Number of cameras in a stereo frame.
pub const STEREO_CAMERAS: usize = 2;

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

    fn name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: type_name only reads the name the derive attached.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    /// A schema change must bump the version everywhere, or old and new stages would connect.
    #[test]
    fn every_type_name_carries_the_schema_version() {
        let suffix = format!("@v{SCHEMA_VERSION}");
        for n in [
            name::<Header>(),
            name::<Trace>(),
            name::<MuscleRef>(),
            name::<MotorCommand>(),
            name::<SensorReading>(),
            name::<MuscleState>(),
            name::<FrameHeader>(),
            name::<Targets>(),
            name::<Observation>(),
            name::<WorldState>(),
            name::<MotionEvent>(),
            name::<CorrectionsHeader>(),
            name::<LockstepTick>(),
            name::<LockstepDone>(),
            name::<Heartbeat>(),
        ] {
            assert!(n.starts_with("myoflow::") && n.ends_with(&suffix), "{n}");
        }
    }

    #[test]
    fn heartbeat_name_round_trips_and_truncates() {
        assert_eq!(Heartbeat::new("converter", 1).stage_name(), "converter");
        let long = "ä".repeat(40);
        let hb = Heartbeat::new(&long, 1);
        assert_eq!(hb.stage_name(), "ä".repeat(16));
    }

    #[test]
    fn frame_sizes() {
        let h = FrameHeader {
            header: Header::ZERO,
            sequence: 1,
            capture_ns: [0; 2],
            width: 960,
            height: 540,
            stride: 960 * 3,
            pixel_format: PixelFormat::BGR8,
        };
        assert_eq!(h.payload_bytes(), 3_110_400);
    }
}
