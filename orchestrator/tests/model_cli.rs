//! `myoflow model …` as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn robot() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/robots/kengoro-right-arm.toml")
}

fn myoflow(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn check_summarises_the_shipped_robot() {
    let out = myoflow(&["model", "check", robot().to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("13 joints, 32 muscles"), "{text}");
    assert!(
        text.contains("elbow_flexion") && text.contains("racket on 'hand'"),
        "{text}"
    );
}

#[test]
fn eval_json_has_the_documented_shape_and_values() {
    let q = "0.1,-0.1,0.05,0,0.1,-0.05,0.6,0.5,0.2,1.2,0.3,-0.2,0.1";
    let out = myoflow(&[
        "model",
        "eval",
        robot().to_str().unwrap(),
        "--q",
        q,
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let joints = v["joints"].as_array().unwrap();
    let muscles = v["muscles"].as_array().unwrap();
    assert_eq!(joints.len(), 13);
    assert_eq!(joints[9], "elbow_flexion");
    assert_eq!(v["lengths"].as_array().unwrap().len(), muscles.len());
    let g = v["G"].as_array().unwrap();
    assert_eq!(g.len(), muscles.len());
    assert!(g.iter().all(|row| row.as_array().unwrap().len() == 13));
    let j = v["J"].as_array().unwrap();
    assert_eq!(j.len(), 3);
    assert!(j.iter().all(|row| row.as_array().unwrap().len() == 13));
    // Same numbers as the library at that pose.
    let r = myoflow_model::Robot::load(robot()).unwrap();
    let qv: Vec<f64> = q.split(',').map(|s| s.parse().unwrap()).collect();
    let mut k = myoflow_model::Kinematics::new(&r);
    k.update(&r, &qv);
    let p = k.racket_face_center(&r);
    let rp: Vec<f64> = v["racket_position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    // serde_json parses decimals to within an ulp
    for (a, b) in rp.iter().zip([p.x, p.y, p.z]) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    assert!((v["lengths"][0].as_f64().unwrap() - k.muscle_length(&r, 0)).abs() < 1e-12);
}

#[test]
fn bad_input_exits_with_code_2_and_says_why() {
    let out = myoflow(&[
        "model",
        "eval",
        robot().to_str().unwrap(),
        "--q",
        "0,0",
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("2 values given") && err.contains("13 joints"),
        "{err}"
    );
    let out = myoflow(&["model", "check", "/nonexistent.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("/nonexistent.toml")
    );
}

#[test]
fn export_mjcf_writes_a_model_with_every_tendon() {
    let dir = std::env::temp_dir().join(format!("myoflow-mjcf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("robot.xml");
    let out = myoflow(&[
        "model",
        "export-mjcf",
        robot().to_str().unwrap(),
        "-o",
        file.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let xml = std::fs::read_to_string(&file).unwrap();
    assert_eq!(xml.matches("<spatial ").count(), 32);
    assert!(xml.contains("site name=\"racket_face\""));
    std::fs::remove_dir_all(&dir).unwrap();
}
