//! `myoflow sim …` as a user runs it, from the repository root.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn myoflow(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(args)
        .output()
        .unwrap()
}

fn track(seed: &str) -> serde_json::Value {
    let out = myoflow(&[
        "sim",
        "track",
        "--motion",
        "config/motions/forehand.toml",
        "--duration",
        "1.5",
        "--seed",
        seed,
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn track_is_deterministic_per_seed_and_reports_the_outcome() {
    let (a, b, c) = (track("3"), track("3"), track("4"));
    assert_eq!(a, b);
    assert_ne!(a["state_hash"], c["state_hash"]);
    for key in [
        "peak_tension_N",
        "antagonist_peak_tension_N",
        "miss_distance_m",
    ] {
        assert!(a[key].as_f64().unwrap().is_finite(), "{key}");
    }
    assert!(a["hit"].is_boolean());
}

#[test]
fn snapshot_writes_images_calibration_and_truth() {
    let dir = std::env::temp_dir().join(format!("myoflow-snapshot-{}", std::process::id()));
    let out = myoflow(&[
        "sim",
        "snapshot",
        "--at",
        "1.0",
        "--out",
        dir.to_str().unwrap(),
        "--seed",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["left.png", "right.png", "calibration.yaml"] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
    }
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    assert!((truth["t"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert_eq!(truth["marker_corners_world"].as_array().unwrap().len(), 4);
    assert_eq!(truth["racket_face"].as_array().unwrap().len(), 3);
    assert_eq!(truth["shuttle"].as_array().unwrap().len(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_motion_is_an_input_error() {
    let out = myoflow(&[
        "sim",
        "track",
        "--motion",
        "config/robots/kengoro-right-arm.toml",
        "--duration",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("kengoro-right-arm.toml"));
}
