//! Shared by the modifier's tests: the shipped robot and motion, message builders.

#![allow(dead_code)]

use myoflow_model::{Motion, Robot};
use myoflow_schema::{
    CorrectionsHeader, Header, MAX_JOINTS, MotionEvent, MotionEventKind, MuscleState, Observation,
    Targets, Trace,
};

pub const PERIOD_NS: u64 = 1_000_000;
pub const MS: u64 = 1_000_000;

pub fn robot() -> Robot {
    Robot::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/kengoro-right-arm.toml"
    ))
    .expect("the shipped robot loads")
}

pub fn forehand(robot: &Robot) -> Motion {
    Motion::load(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/motions/forehand.toml"
        ),
        robot,
    )
    .expect("the shipped forehand loads")
}

/// A 20 ms motion (21 cycles), hit planned at 10 ms.
pub fn short_motion(robot: &Robot) -> Motion {
    let n = robot.dof();
    let elbow = robot.joint_index("elbow_flexion").unwrap();
    let mut a = vec![0.0; n];
    a[elbow] = 0.3;
    let mut b = a.clone();
    b[elbow] = 0.6;
    Motion::from_keyframes(
        "short".into(),
        Some(0.01),
        vec![0.0, 0.01, 0.02],
        vec![a.clone(), b, a],
    )
}

/// A corrections header for `fill_corrections` to fill: every count zero, every
/// `theta_diff_rad` slot `theta` (a value other than 0 shows which slots it left alone).
pub fn blank_corrections(theta: f64) -> CorrectionsHeader {
    CorrectionsHeader {
        header: Header::ZERO,
        for_trial: 0,
        muscles: 0,
        cycles: 0,
        joint_count: 0,
        agonist_valid: 0,
        theta_diff_rad: [theta; MAX_JOINTS],
    }
}

pub fn event(kind: MotionEventKind, trial: u32, cycles: u64, publish_ns: u64) -> MotionEvent {
    MotionEvent {
        header: Header {
            publish_ns,
            ..Header::ZERO
        },
        kind,
        trial,
        cycles,
        period_ns: PERIOD_NS,
    }
}

pub fn state(trial: u32, cycle: u64, mask: u32, tensions: &[f64], publish_ns: u64) -> MuscleState {
    let mut s = MuscleState::zeroed();
    s.header.publish_ns = publish_ns;
    s.trial = trial;
    s.cycle = cycle;
    s.antagonist_mask = mask;
    s.count = tensions.len() as u32;
    s.tension_n[..tensions.len()].copy_from_slice(tensions);
    for l in &mut s.length_m[..tensions.len()] {
        *l = 0.3;
    }
    s
}

pub fn seen(p: [f64; 3]) -> Observation {
    Observation {
        position_m: p,
        valid: 1,
        detections: 2,
        reprojection_px: 0.3,
    }
}

pub fn targets(capture_ns: u64, racket: Option<[f64; 3]>, shuttle: Option<[f64; 3]>) -> Targets {
    Targets {
        header: Header {
            trace: Trace {
                origin_seq: capture_ns / MS,
                origin_capture_ns: capture_ns,
            },
            ..Header::ZERO
        },
        frame_sequence: capture_ns / MS,
        capture_ns,
        racket: racket.map(seen).unwrap_or_default(),
        shuttle: shuttle.map(seen).unwrap_or_default(),
    }
}
