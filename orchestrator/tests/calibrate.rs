//! `myoflow sim calibration-images` and `myoflow calibrate stereo` as a user runs them: the
//! calibration recovers the rig that rendered the images, and bad input is refused with
//! exit code 2 and a message naming the file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use myoflow_camera_model::StereoCalibration;
use opencv::core::{Mat, Scalar, Vector};
use opencv::imgcodecs;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn myoflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(args)
        .output()
        .unwrap()
}

/// A fresh directory for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("myoflow-calib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn render(dir: &Path, pairs: usize, seed: u64) {
    let out = myoflow(&[
        "sim",
        "calibration-images",
        "--out",
        dir.to_str().unwrap(),
        "--pairs",
        &pairs.to_string(),
        "--seed",
        &seed.to_string(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn calibrate(images: &Path, output: &Path) -> Output {
    myoflow(&[
        "calibrate",
        "stereo",
        "--images",
        images.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--json",
    ])
}

/// Exit code 2 and a message containing every one of `needles`.
fn assert_refused(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{n:?} not in: {stderr}");
    }
}

#[test]
fn calibration_recovers_the_rig_that_rendered_the_images() {
    let dir = temp_dir("roundtrip");
    let images = dir.join("pairs");
    render(&images, 20, 3);
    let cal_path = dir.join("cal.yaml");
    let out = calibrate(&images, &cal_path);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let truth = StereoCalibration::load(&root().join("config/cameras/kengoro-head.yaml")).unwrap();
    let cal = StereoCalibration::load(&cal_path).unwrap();

    let rms = report["rms_px"].as_f64().unwrap();
    assert!(rms <= 0.5, "stereo RMS {rms} px");
    for key in ["left_rms_px", "right_rms_px"] {
        assert!(report[key].as_f64().unwrap() <= 0.5, "{key}: {report}");
    }
    assert_eq!(
        report["pairs_used"].as_u64().unwrap() + report["pairs_rejected"].as_u64().unwrap(),
        20
    );
    assert!(report["pairs_used"].as_u64().unwrap() >= 15, "{report}");

    for (name, k, k_true) in [("K1", cal.k1, truth.k1), ("K2", cal.k2, truth.k2)] {
        for (axis, f, f_true) in [
            ("fx", k.x_axis.x, k_true.x_axis.x),
            ("fy", k.y_axis.y, k_true.y_axis.y),
        ] {
            let err = (f - f_true).abs() / f_true;
            assert!(err <= 0.005, "{name} {axis}: {f} px vs {f_true} px");
        }
    }
    let dt = (cal.t - truth.t).length();
    assert!(dt <= 1e-3, "T {:?} m vs {:?} m", cal.t, truth.t);
    // The left camera's pose on the robot is copied, not estimated.
    assert_eq!(cal.r_base_left, truth.r_base_left);
    assert_eq!(cal.t_base_left, truth.t_base_left);
    assert_eq!((cal.image_width, cal.image_height), (960, 540));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A pair whose right image belongs to another view still shows the board in both images,
/// so only its reprojection error can give it away; it must not spoil the rest.
#[test]
fn a_mismatched_pair_is_dropped_as_an_outlier() {
    let dir = temp_dir("outlier");
    let images = dir.join("pairs");
    render(&images, 12, 2);
    std::fs::copy(images.join("right-005.png"), images.join("right-006.png")).unwrap();
    let cal_path = dir.join("cal.yaml");
    let out = calibrate(&images, &cal_path);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["pairs_used"], 11, "{report}");
    assert_eq!(report["pairs_rejected"], 1, "{report}");
    assert_eq!(report["rejected"][0]["id"], "006", "{report}");
    let truth = StereoCalibration::load(&root().join("config/cameras/kengoro-head.yaml")).unwrap();
    let cal = StereoCalibration::load(&cal_path).unwrap();
    assert!((cal.t - truth.t).length() <= 1e-3, "T {:?} m", cal.t);
    assert!(report["rms_px"].as_f64().unwrap() <= 0.5, "{report}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_same_seed_renders_the_same_images() {
    let dir = temp_dir("determinism");
    let (a, b, c) = (dir.join("a"), dir.join("b"), dir.join("c"));
    render(&a, 2, 5);
    render(&b, 2, 5);
    render(&c, 2, 6);
    let bytes = |d: &Path| std::fs::read(d.join("right-002.png")).unwrap();
    assert_eq!(bytes(&a), bytes(&b));
    assert_ne!(bytes(&a), bytes(&c));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn too_few_pairs_are_refused() {
    let dir = temp_dir("few");
    render(&dir, 3, 1);
    let out = calibrate(&dir, &dir.join("cal.yaml"));
    assert_refused(
        &out,
        &[
            dir.to_str().unwrap(),
            "only 3 usable pair(s), need at least 8",
        ],
    );
    assert!(!dir.join("cal.yaml").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn images_of_different_sizes_are_refused() {
    let dir = temp_dir("sizes");
    render(&dir, 2, 1);
    let small = Mat::new_rows_cols_with_default(80, 100, opencv::core::CV_8UC3, Scalar::all(128.0))
        .unwrap();
    let right = dir.join("right-002.png");
    assert!(imgcodecs::imwrite(right.to_str().unwrap(), &small, &Vector::new()).unwrap());
    let out = calibrate(&dir, &dir.join("cal.yaml"));
    assert_refused(&out, &["right-002.png", "100x80", "960x540"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unreadable_image_is_refused() {
    let dir = temp_dir("unreadable");
    render(&dir, 2, 1);
    std::fs::write(dir.join("left-002.png"), b"not a PNG").unwrap();
    let out = calibrate(&dir, &dir.join("cal.yaml"));
    assert_refused(&out, &["left-002.png", "cannot read the image"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn missing_empty_and_unpaired_directories_are_refused() {
    let dir = temp_dir("empty");
    let missing = dir.join("nowhere");
    assert_refused(
        &calibrate(&missing, &dir.join("cal.yaml")),
        &["nowhere", "no such directory"],
    );
    std::fs::write(dir.join("notes.txt"), b"boards tomorrow").unwrap();
    assert_refused(
        &calibrate(&dir, &dir.join("cal.yaml")),
        &[dir.to_str().unwrap(), "no calibration images"],
    );
    render(&dir, 1, 1);
    std::fs::remove_file(dir.join("right-001.png")).unwrap();
    assert_refused(
        &calibrate(&dir, &dir.join("cal.yaml")),
        &["left-001.png", "right-001"],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
