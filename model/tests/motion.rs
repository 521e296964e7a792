//! The shipped motions: valid for the shipped robot, and the swing hits in the model.

mod common;

use common::shipped;
use myoflow_model::{Kinematics, Motion, MotionError};
use std::path::{Path, PathBuf};

fn config(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

/// The cork position from the scene file (pivot minus the string, hanging at rest).
fn shuttle_in_scene() -> glam::DVec3 {
    let text = std::fs::read_to_string(config("config/scenes/badminton.toml")).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let launch = &v["world"]["launch"];
    let p: Vec<f64> = launch["pivot_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_float().unwrap())
        .collect();
    let l = launch["string_length_m"].as_float().unwrap();
    glam::DVec3::new(p[0], p[1], p[2] - l)
}

#[test]
fn the_planned_swing_passes_through_the_shuttle_in_the_model() {
    let robot = shipped();
    let swing = Motion::load(config("config/motions/forehand.toml"), &robot).unwrap();
    let hit = swing.hit_time_s.expect("the swing has a hit time");
    let mut q = vec![0.0; robot.dof()];
    let mut kin = Kinematics::new(&robot);
    swing.sample(hit, &mut q);
    kin.update(&robot, &q);
    let (rot, face) = kin.racket_face_frame(&robot);
    let shuttle = shuttle_in_scene();
    assert!(
        (face - shuttle).length() < 1e-3,
        "face {face} shuttle {shuttle}"
    );
    // The face moves along its normal through the hit, so it does not graze the shuttle.
    let (mut qa, mut qb) = (q.clone(), q.clone());
    swing.sample(hit - 0.005, &mut qa);
    swing.sample(hit + 0.005, &mut qb);
    kin.update(&robot, &qa);
    let pa = kin.racket_face_center(&robot);
    kin.update(&robot, &qb);
    let pb = kin.racket_face_center(&robot);
    let v = (pb - pa) / 0.01;
    assert!(
        v.length() > 0.5,
        "the swing is too slow at the hit: {} m/s",
        v.length()
    );
    assert!(
        v.normalize().dot(rot.col(2)) > 0.7,
        "the face moves sideways at the hit"
    );
    // Before and after the hit the shuttle is on opposite sides of the face.
    let side = |qq: &[f64], kin: &mut Kinematics| {
        kin.update(&robot, qq);
        let (r, c) = kin.racket_face_frame(&robot);
        (shuttle - c).dot(r.col(2))
    };
    assert!(side(&qa, &mut kin) > 0.0 && side(&qb, &mut kin) < 0.0);
}

#[test]
fn the_motions_stay_within_the_joint_limits_between_keyframes() {
    let robot = shipped();
    for file in ["config/motions/forehand.toml", "config/motions/reach.toml"] {
        let m = Motion::load(config(file), &robot).unwrap();
        let mut q = vec![0.0; robot.dof()];
        for c in 0..m.cycles(0.001) {
            m.sample(c as f64 * 0.001, &mut q);
            for (v, j) in q.iter().zip(&robot.joints) {
                assert!(
                    *v >= j.lower - 1e-9 && *v <= j.upper + 1e-9,
                    "{file}: {} = {v} at {} s",
                    j.name,
                    c as f64 * 0.001
                );
            }
        }
    }
}

#[test]
fn sampling_interpolates_through_the_keyframes() {
    let robot = shipped();
    let m = Motion::load(config("config/motions/reach.toml"), &robot).unwrap();
    let mut q = vec![0.0; robot.dof()];
    m.sample(0.0, &mut q);
    assert_eq!(q[9], 0.3);
    m.sample(1.65, &mut q);
    assert!((q[9] - 1.5).abs() < 1e-12);
    m.sample(10.0, &mut q); // past the end: the last keyframe
    assert!((q[9] - 0.3).abs() < 1e-12);
    assert_eq!(m.cycles(0.001), 3451);
}

#[test]
fn bad_motions_are_rejected_with_the_item() {
    let robot = shipped();
    let text = std::fs::read_to_string(config("config/motions/reach.toml")).unwrap();
    let check = |t: &str, want: &str| match Motion::from_toml_str(t, Path::new("m.toml"), &robot) {
        Err(e @ MotionError::Invalid { .. }) => {
            let s = e.to_string();
            assert!(s.starts_with("m.toml: ") && s.contains(want), "{s}");
        }
        other => panic!("expected an invalid-motion error, got {other:?}"),
    };
    check(
        &text.replacen("\"elbow_flexion\"", "\"elbow\"", 1),
        "does not match the robot's joint 'elbow_flexion'",
    );
    check(
        &text.replacen("0.30, 0.00, 0.00, 0.00]", "0.30, nan, 0.00, 0.00]", 1),
        "is not finite",
    );
    check(
        &text.replacen("1.50, 0.30", "2.50, 0.30", 1),
        "outside its limits",
    );
    check(
        &text.replacen("t = 1.65", "t = 0.5", 1),
        "strictly increase",
    );
    check(
        &text.replacen("\"wrist_deviation\"]", "]", 1),
        "12 joints listed",
    );
}
