//! Every wire type is free of padding: the lockstep log hash and the MCAP recorder read a
//! message's bytes, and a padding byte would carry whatever the stack or a copy left there.

use myoflow_schema::*;
use std::mem::{size_of, size_of_val};

/// Asserts that the fields listed add up to the type's size (forgetting a field fails too,
/// so the lists must follow the structs).
macro_rules! no_padding {
    ($t:ty, [$($f:ident),* $(,)?]) => {{
        let v: $t = zeroed();
        let fields = 0 $(+ size_of_val(&v.$f))*;
        assert_eq!(size_of::<$t>(), fields, "{} has padding", stringify!($t));
    }};
}

fn zeroed<T: Copy>() -> T {
    // SAFETY: the schema's types are plain numbers; all-zero is valid for each.
    unsafe { std::mem::MaybeUninit::<T>::zeroed().assume_init() }
}

#[test]
fn wire_types_have_no_padding() {
    no_padding!(Trace, [origin_seq, origin_capture_ns]);
    no_padding!(Header, [tick, seq, publish_ns, trace]);
    no_padding!(
        MuscleRef,
        [
            header,
            trial,
            count,
            cycle,
            antagonist_mask,
            reserved,
            length_ref_m
        ]
    );
    no_padding!(MotorCommand, [header, count, safe_state, target_tension_n]);
    no_padding!(
        SensorReading,
        [
            header,
            count,
            board_watchdog,
            command_seq,
            length_m,
            tension_n
        ]
    );
    no_padding!(
        MuscleState,
        [
            header,
            trial,
            count,
            cycle,
            antagonist_mask,
            watchdog,
            length_m,
            tension_n,
            target_tension_n
        ]
    );
    no_padding!(
        FrameHeader,
        [
            header,
            sequence,
            capture_ns,
            width,
            height,
            stride,
            pixel_format
        ]
    );
    no_padding!(
        Observation,
        [position_m, valid, detections, reprojection_px]
    );
    no_padding!(
        Targets,
        [header, frame_sequence, capture_ns, racket, shuttle]
    );
    no_padding!(
        WorldState,
        [
            header,
            sim_time_ns,
            joint_count,
            hit,
            marker_id,
            reserved,
            joint_angles_rad,
            racket_face_m,
            racket_face_quat,
            racket_grip_m,
            marker_corners_m,
            shuttle_m,
            shuttle_velocity_mps
        ]
    );
    no_padding!(MotionEvent, [header, kind, trial, cycles, period_ns]);
    no_padding!(
        CorrectionsHeader,
        [
            header,
            for_trial,
            muscles,
            cycles,
            joint_count,
            agonist_valid,
            theta_diff_rad
        ]
    );
    no_padding!(LockstepTick, [tick, sim_time_ns]);
    no_padding!(LockstepDone, [tick, stage_index, published, log_hash]);
    no_padding!(
        Heartbeat,
        [
            header,
            stage,
            pid,
            health,
            schema_version,
            restarts,
            messages_in,
            messages_out,
            deadline_misses,
            dropped,
            processing_ns,
            input_age_ns
        ]
    );
}
