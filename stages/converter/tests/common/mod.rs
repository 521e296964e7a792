//! Shared by the converter's tests: the shipped robot and motions, and the model reference
//! computed independently of the converter.

#![allow(dead_code)]

use myoflow_model::laws::{DEFAULT_DEAD_BAND_M_PER_S, Role, classify};
use myoflow_model::{Kinematics, Motion, Robot};
use myoflow_schema::{CorrectionsHeader, Header, MAX_JOINTS};

pub const PERIOD_NS: u64 = 1_000_000;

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

/// A 20 ms elbow flexion (21 cycles at 1 kHz) that ends where it starts only if `closed`.
pub fn short_motion(robot: &Robot, closed: bool) -> Motion {
    let n = robot.dof();
    let elbow = robot.joint_index("elbow_flexion").unwrap();
    let mut a = vec![0.0; n];
    a[elbow] = 0.3;
    let mut b = a.clone();
    b[elbow] = 0.6;
    let c = if closed { a.clone() } else { b.clone() };
    Motion::from_keyframes(
        "short".into(),
        Some(0.01),
        vec![0.0, 0.01, 0.02],
        vec![a, b, c],
    )
}

/// The model's lengths l(q_ref(cycle * period)), m, one row per cycle.
pub fn model_lengths(robot: &Robot, motion: &Motion) -> Vec<Vec<f64>> {
    let cycles = motion.cycles(PERIOD_NS as f64 / 1e9) as usize;
    let mut kin = Kinematics::new(robot);
    let mut q = vec![0.0; robot.dof()];
    (0..cycles)
        .map(|c| {
            motion.sample((c as u64 * PERIOD_NS) as f64 / 1e9, &mut q);
            kin.update(robot, &q);
            let mut l = vec![0.0; robot.muscle_count()];
            kin.muscle_lengths(robot, &mut l);
            l
        })
        .collect()
}

/// Roles per cycle by `roles::classify` on consecutive model lengths (cycle 0: against
/// itself, the held first pose).
pub fn expected_roles(l: &[Vec<f64>]) -> Vec<Vec<Role>> {
    (0..l.len())
        .map(|c| {
            let prev = &l[c.saturating_sub(1)];
            let mut r = vec![Role::Agonist; l[c].len()];
            classify(prev, &l[c], 1e-3, DEFAULT_DEAD_BAND_M_PER_S, &mut r).unwrap();
            r
        })
        .collect()
}

pub fn mask(roles: &[Role]) -> u32 {
    roles
        .iter()
        .enumerate()
        .filter(|(_, r)| **r == Role::Antagonist)
        .map(|(i, _)| 1u32 << i)
        .sum()
}

/// A corrections header for `for_trial` on `cycles` x `muscles`, with `theta` as the agonist
/// correction when given.
pub fn header(
    for_trial: u32,
    cycles: usize,
    muscles: usize,
    theta: Option<&[f64]>,
) -> CorrectionsHeader {
    let mut h = CorrectionsHeader {
        header: Header::ZERO,
        for_trial,
        muscles: muscles as u32,
        cycles: cycles as u64,
        joint_count: 0,
        agonist_valid: 0,
        theta_diff_rad: [0.0; MAX_JOINTS],
    };
    if let Some(t) = theta {
        h.joint_count = t.len() as u32;
        h.agonist_valid = 1;
        h.theta_diff_rad[..t.len()].copy_from_slice(t);
    }
    h
}
