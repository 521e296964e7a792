//! Tests of the stereo pair: the shipped calibration and the Kengoro rig, the file format
//! (round trip, errors) and the epipolar geometry.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use nalgebra::Vector3;

use super::*;

const SHIPPED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../config/cameras/kengoro-head.yaml"
);

/// A scratch directory unique to this test process and test name.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "myoflow-camera-model-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn assert_calibrations_close(a: &StereoCalibration, b: &StereoCalibration, tol: f64) {
    assert_eq!(
        (a.image_width, a.image_height),
        (b.image_width, b.image_height)
    );
    let m = |x: &DMat3, y: &DMat3| (*x - *y).to_cols_array().iter().all(|d| d.abs() < tol);
    let v = |x: DVec3, y: DVec3| (x - y).abs().max_element() < tol;
    let d = |x: &[f64; 5], y: &[f64; 5]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < tol);
    assert!(
        m(&a.k1, &b.k1) && m(&a.k2, &b.k2),
        "K differs: {a:?} vs {b:?}"
    );
    assert!(
        d(&a.d1, &b.d1) && d(&a.d2, &b.d2),
        "D differs: {a:?} vs {b:?}"
    );
    assert!(m(&a.r, &b.r) && v(a.t, b.t), "R, T differ: {a:?} vs {b:?}");
    assert!(
        m(&a.r_base_left, &b.r_base_left) && v(a.t_base_left, b.t_base_left),
        "base pose differs"
    );
}

#[test]
fn shipped_calibration_equals_the_kengoro_head() {
    let shipped = StereoCalibration::load(Path::new(SHIPPED)).unwrap();
    assert_calibrations_close(&shipped, &StereoCalibration::kengoro_head(), 1e-9);
}

/// Regenerates the shipped file: `cargo test -p myoflow-camera-model write_shipped_calibration -- --ignored`.
#[test]
#[ignore = "writes config/cameras/kengoro-head.yaml"]
fn write_shipped_calibration() {
    StereoCalibration::kengoro_head()
        .save(Path::new(SHIPPED))
        .unwrap();
}

#[test]
fn kengoro_head_is_a_textbook_rig_looking_at_the_hitting_area() {
    let c = StereoCalibration::kengoro_head();
    let [left, right] = c.cameras();
    assert!(((left.centre() - right.centre()).length() - KENGORO_BASELINE_M).abs() < 1e-12);
    assert!(((left.centre() + right.centre()) / 2.0 - KENGORO_EYE_MIDPOINT_M).length() < 1e-12);
    // Left eye is the robot's left (+y); both at eye height.
    assert!(left.centre().y > right.centre().y);
    assert!((left.centre().z - 1.54).abs() < 1e-12 && (right.centre().z - 1.54).abs() < 1e-12);
    // Both axes point at the aim point from the eye midpoint.
    let to_aim = (KENGORO_AIM_POINT_M - KENGORO_EYE_MIDPOINT_M).normalize();
    assert!((left.optical_axis() - to_aim).length() < 1e-12);
    assert!((right.optical_axis() - to_aim).length() < 1e-12);
    // Looking forward, down and to the right.
    assert!(to_aim.x > 0.0 && to_aim.y < 0.0 && to_aim.z < 0.0);
    // Image "up" is world up-ish (no roll, not upside down).
    assert!(left.rot_cam_base.row(1).z < 0.0);
    assert!(left.rot_cam_base.row(0).z.abs() < 1e-12);
}

/// Both cameras must see the hitting area. The brief's ±0.3 m cube around the aim point
/// cannot fit: at its ~0.75 m distance the 35.6° vertical field of view spans only ±0.24 m,
/// and its near corners come within 0.2 m of the eyes. What is checked is the region a
/// ±0.3 m margin allows across the view: every point within ±0.3 m horizontally (image x)
/// and ±0.2 m vertically (image y) of the aim point, from 0.2 m nearer to 0.3 m farther,
/// and the largest world-aligned box of racket/shuttle positions that fits.
#[test]
fn hitting_area_is_in_view_of_both_cameras() {
    let calib = StereoCalibration::kengoro_head();
    let cams = calib.cameras();
    let axis = cams[0].optical_axis();
    let right = cams[0].rot_cam_base.row(0);
    let down = cams[0].rot_cam_base.row(1);
    let aim_dist = (KENGORO_AIM_POINT_M - KENGORO_EYE_MIDPOINT_M).length();
    for i in -3..=3 {
        for j in -2..=2 {
            for k in [-0.2, 0.0, 0.3] {
                // Lateral extents scale with distance along the view.
                let s = (aim_dist + k) / aim_dist;
                let p = KENGORO_AIM_POINT_M
                    + axis * k
                    + right * (0.1 * f64::from(i) * s)
                    + down * (0.1 * f64::from(j) * s);
                for (n, cam) in cams.iter().enumerate() {
                    let px = cam.project(p).unwrap();
                    assert!(
                        cam.in_image(px),
                        "camera {n} does not see {p:?} (pixel {px:?})"
                    );
                }
            }
        }
    }
    // Where the shipped swing meets the shuttle (config/scenes/badminton.toml), with the
    // racket's reach around it: 0.5-0.8 m forward, 0.3-0.55 m right, 1.12-1.32 m high.
    for x in [0.5, 0.65, 0.8] {
        for y in [-0.3, -0.42, -0.55] {
            for z in [1.12, 1.22, 1.32] {
                let p = DVec3::new(x, y, z);
                for (n, cam) in cams.iter().enumerate() {
                    let px = cam.project(p).unwrap();
                    assert!(
                        cam.in_image(px),
                        "camera {n} does not see {p:?} (pixel {px:?})"
                    );
                }
            }
        }
    }
}

#[test]
fn calibration_round_trips_through_opencv_yaml() {
    let dir = scratch_dir("roundtrip");
    let path = dir.join("rig.yaml");
    let mut c = StereoCalibration::kengoro_head();
    c.d1 = [-0.2, 0.05, 0.001, -0.002, 0.01];
    c.d2 = [-0.19, 0.04, -0.001, 0.0015, 0.0];
    c.k2.x_axis.x = 842.25;
    c.r = DMat3::from_euler(glam::EulerRot::XYZ, 0.002, -0.004, 0.001);
    c.t = DVec3::new(-0.0651, 0.0004, -0.0002);
    c.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("%YAML:1.0"), "{text}");
    for node in [
        "K1:",
        "D1:",
        "K2:",
        "D2:",
        "R:",
        "T:",
        "R_base_left:",
        "T_base_left:",
    ] {
        assert!(text.contains(node), "{node} missing from\n{text}");
    }
    assert!(text.contains("!!opencv-matrix"));
    let back = StereoCalibration::load(&path).unwrap();
    assert_calibrations_close(&back, &c, 1e-12);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A minimal valid file in the layout OpenCV writes, with `edit` applied to its text.
fn write_variant(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let path = dir.join(format!("{name}.yaml"));
    let reference = dir.join("reference.yaml");
    if !reference.exists() {
        StereoCalibration::kengoro_head().save(&reference).unwrap();
    }
    let text = std::fs::read_to_string(&reference).unwrap();
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// Replaces the `data` list of matrix node `node` with `data` (and optionally its shape).
fn set_matrix(text: &str, node: &str, rows: u32, cols: u32, data: &str) -> String {
    let start = text.find(&format!("\n{node}: ")).unwrap() + 1;
    let end = text[start..].find("\n   data: [").unwrap() + start;
    let close = text[end..].find(']').unwrap() + end + 1;
    format!(
        "{}{node}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {data} ]{}",
        &text[..start],
        &text[close..]
    )
}

fn remove_node(text: &str, node: &str) -> String {
    let key = format!("{node}:");
    let mut out = String::new();
    let mut skipping = false;
    for line in text.split_inclusive('\n') {
        if line.starts_with(&key) {
            skipping = true;
            continue;
        }
        if skipping && line.starts_with(' ') {
            continue;
        }
        skipping = false;
        out.push_str(line);
    }
    out
}

#[test]
fn bad_calibration_files_give_clear_errors() {
    let dir = scratch_dir("bad");
    let load = |p: &Path| StereoCalibration::load(p).unwrap_err();

    let missing_file = dir.join("nope.yaml");
    let e = load(&missing_file);
    assert!(matches!(e, CalibrationError::Open { .. }), "{e}");
    assert!(e.to_string().contains("nope.yaml"), "{e}");

    let garbage = write_variant(&dir, "garbage", |_| {
        "%YAML:1.0\n---\nK1: [1, 2\n  :: }\n".to_string()
    });
    let e = load(&garbage);
    assert!(matches!(e, CalibrationError::Parse { .. }), "{e}");
    assert!(e.to_string().contains("garbage.yaml"), "{e}");

    let p = write_variant(&dir, "no-r", |t| remove_node(&t, "R"));
    let e = load(&p);
    assert!(
        matches!(e, CalibrationError::MissingNode { node: "R", .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("no-r.yaml") && e.to_string().contains("`R`"),
        "{e}"
    );

    let p = write_variant(&dir, "no-base", |t| remove_node(&t, "T_base_left"));
    let e = load(&p);
    assert!(
        matches!(
            e,
            CalibrationError::MissingNode {
                node: "T_base_left",
                ..
            }
        ),
        "{e}"
    );

    let p = write_variant(&dir, "k-2x3", |t| {
        set_matrix(&t, "K1", 2, 3, "840., 0., 480., 0., 840., 270.")
    });
    let e = load(&p);
    assert!(
        matches!(e, CalibrationError::WrongShape { node: "K1", .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("2x3") && e.to_string().contains("3x3"),
        "{e}"
    );

    let p = write_variant(&dir, "d-4", |t| {
        set_matrix(&t, "D2", 1, 4, "0., 0., 0., 0.")
    });
    let e = load(&p);
    assert!(
        matches!(e, CalibrationError::WrongShape { node: "D2", .. }),
        "{e}"
    );

    let p = write_variant(&dir, "k-scalar", |t| {
        remove_node(&t, "K2").replace("\nR:", "\nK2: 840.\nR:")
    });
    let e = load(&p);
    assert!(
        matches!(e, CalibrationError::WrongShape { node: "K2", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("840"), "{e}");

    let p = write_variant(&dir, "nan", |t| {
        set_matrix(&t, "T", 3, 1, "-0.065, .Nan, 0.")
    });
    let e = load(&p);
    assert!(
        matches!(
            e,
            CalibrationError::NonFinite {
                node: "T",
                row: 1,
                col: 0,
                ..
            }
        ),
        "{e}"
    );

    let p = write_variant(&dir, "inf", |t| {
        set_matrix(&t, "K1", 3, 3, "840., 0., 480., 0., .Inf, 270., 0., 0., 1.")
    });
    let e = load(&p);
    assert!(
        matches!(
            e,
            CalibrationError::NonFinite {
                node: "K1",
                row: 1,
                col: 1,
                ..
            }
        ),
        "{e}"
    );

    let p = write_variant(&dir, "width-text", |t| {
        t.replace("image_width: 960", "image_width: wide")
    });
    let e = load(&p);
    assert!(
        matches!(
            e,
            CalibrationError::WrongShape {
                node: "image_width",
                ..
            }
        ),
        "{e}"
    );

    let p = write_variant(&dir, "width-zero", |t| {
        t.replace("image_height: 540", "image_height: 0")
    });
    let e = load(&p);
    assert!(
        matches!(
            e,
            CalibrationError::Invalid {
                node: "image_height",
                ..
            }
        ),
        "{e}"
    );

    let p = write_variant(&dir, "not-rotation", |t| {
        set_matrix(&t, "R", 3, 3, "1., 0., 0., 0., 1., 0.1, 0., 0., 1.")
    });
    let e = load(&p);
    assert!(
        matches!(e, CalibrationError::Invalid { node: "R", .. }),
        "{e}"
    );

    let p = write_variant(&dir, "bad-k", |t| {
        set_matrix(
            &t,
            "K2",
            3,
            3,
            "-840., 0., 480., 0., 840., 270., 0., 0., 1.",
        )
    });
    let e = load(&p);
    assert!(
        matches!(e, CalibrationError::Invalid { node: "K2", .. }),
        "{e}"
    );

    // Files written by other tools lay D out as a column and T as a row: both are fine.
    let p = write_variant(&dir, "transposed", |t| {
        let t = set_matrix(&t, "D1", 5, 1, "0., 0., 0., 0., 0.");
        set_matrix(&t, "T", 1, 3, "-0.065, 0., 0.")
    });
    assert_calibrations_close(
        &StereoCalibration::load(&p).unwrap(),
        &StereoCalibration::kengoro_head(),
        1e-9,
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_zero_baseline_is_rejected() {
    let dir = scratch_dir("baseline");
    let p = write_variant(&dir, "no-baseline", |t| {
        set_matrix(&t, "T", 3, 1, "0., 0., 0.")
    });
    let e = StereoCalibration::load(&p).unwrap_err();
    assert!(
        matches!(e, CalibrationError::Invalid { node: "T", .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("no-baseline.yaml") && e.to_string().contains("baseline"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unwritable_paths_give_a_write_error_naming_the_file() {
    let dir = scratch_dir("write");
    let path = dir.join("missing-dir").join("rig.yaml");
    let e = StereoCalibration::kengoro_head().save(&path).unwrap_err();
    assert!(matches!(e, CalibrationError::Write { .. }), "{e}");
    assert!(e.to_string().contains("rig.yaml"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// True correspondences satisfy `x_right^T F x_left = 0` on undistorted pixels, also for a
/// rig whose cameras are not parallel and whose intrinsics differ.
#[test]
fn fundamental_matrix_holds_for_true_correspondences() {
    let mut c = StereoCalibration::kengoro_head();
    c.d1 = [-0.2, 0.05, 0.001, -0.002, 0.01];
    c.k2.x_axis.x = 842.25;
    c.k2.z_axis.y = 266.0;
    c.r = DMat3::from_euler(glam::EulerRot::XYZ, 0.02, -0.04, 0.01);
    c.t = DVec3::new(-0.0651, 0.004, -0.002);
    let f = c.fundamental();
    let [left, right] = c.cameras();
    for p in [
        DVec3::new(0.6, -0.4, 1.2),
        DVec3::new(1.5, 0.3, 0.9),
        DVec3::new(0.7, -0.6, 1.4),
    ] {
        let (l, r) = (
            left.project_undistorted(p).unwrap(),
            right.project_undistorted(p).unwrap(),
        );
        // Distance of the right pixel from the left pixel's epipolar line, px.
        let line = f * Vector3::new(l.x, l.y, 1.0);
        let dist = |q: glam::DVec2| Vector3::new(q.x, q.y, 1.0).dot(&line).abs() / line.xy().norm();
        assert!(dist(r) < 1e-6, "{p:?}: {} px", dist(r));
        // A pixel 5 px off the (nearly horizontal) epipolar line is measured as such.
        let off = dist(r + glam::DVec2::new(0.0, 5.0));
        assert!((off - 5.0).abs() < 0.2, "{p:?}: {off} px");
    }
}
