//! Tests across the camera module: the shipped calibration, what the rendered images contain
//! as OpenCV's detectors see it, determinism, and calibration file errors.

use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec2, DVec3};
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

use super::*;

const SHIPPED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../config/cameras/kengoro-head.yaml"
);

/// A scratch directory unique to this test process and test name.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("myoflow-camera-{}-{name}", std::process::id()));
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

// ---------------------------------------------------------------- calibration

#[test]
fn shipped_calibration_equals_the_kengoro_head() {
    let shipped = StereoCalibration::load(Path::new(SHIPPED)).unwrap();
    assert_calibrations_close(&shipped, &StereoCalibration::kengoro_head(), 1e-9);
}

/// Regenerates the shipped file: `cargo test -p myoflow-fakehw write_shipped_calibration -- --ignored`.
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

// ---------------------------------------------------------------- rendering

/// Camera-aligned directions of the rig: image right, image down, optical axis.
fn view_axes() -> (DVec3, DVec3, DVec3) {
    let cam = StereoCalibration::kengoro_head().left_camera();
    (
        cam.rot_cam_base.row(0),
        cam.rot_cam_base.row(1),
        cam.rot_cam_base.row(2),
    )
}

/// Racket face square to the cameras, marker centre `dist` m in front of the eyes and a
/// little left of the image centre, head to the right; a hanging shuttle up left.
fn facing_scene(dist: f64, tilt: f64) -> Scene {
    let (right, down, axis) = view_axes();
    let marker_centre = KENGORO_EYE_MIDPOINT_M + axis * dist - right * 0.08;
    // Face x (long axis) along image right, face z towards the cameras; `tilt` turns the face
    // about the image-vertical axis.
    let base = DQuat::from_mat3(&DMat3::from_cols(right, -down, -axis));
    let orientation = DQuat::from_axis_angle(down, tilt) * base;
    let long = orientation * DVec3::X;
    let normal = orientation * DVec3::Z;
    let centre = marker_centre + long * (HEAD_SEMI_AXES_M.x + MARKER_BELOW_RIM_M)
        - normal * MARKER_STANDOFF_M;
    let cork = KENGORO_EYE_MIDPOINT_M + axis * (dist + 0.05) - right * 0.21 - down * 0.08;
    Scene::new(centre, orientation, Shuttle::hanging(cork))
}

fn render_pair(renderer: &mut StereoRenderer, scene: &Scene) -> [Vec<u8>; 2] {
    let n = renderer.image_bytes();
    let (mut l, mut r) = (vec![0u8; n], vec![0u8; n]);
    renderer.render(scene, &mut l, &mut r).unwrap();
    [l, r]
}

fn bgr_mat(img: &[u8]) -> opencv::boxed_ref::BoxedRef<'_, Mat> {
    Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(
        KENGORO_IMAGE_HEIGHT as i32,
        KENGORO_IMAGE_WIDTH as i32,
        img,
    )
    .unwrap()
}

fn detect(img: &[u8]) -> Vec<(i32, [DVec2; 4])> {
    let mut grey = Mat::default();
    imgproc::cvt_color_def(&bgr_mat(img), &mut grey, imgproc::COLOR_BGR2GRAY).unwrap();
    let dict =
        aruco::get_predefined_dictionary(aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50).unwrap();
    let mut params = aruco::DetectorParameters::create().unwrap();
    params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
    params.set_corner_refinement_min_accuracy(0.01);
    params.set_corner_refinement_max_iterations(50);
    let mut corners: Vector<Vector<Point2f>> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    let mut rejected: Vector<Vector<Point2f>> = Vector::new();
    aruco::detect_markers(&grey, &dict, &mut corners, &mut ids, &params, &mut rejected).unwrap();
    ids.iter()
        .zip(corners.iter())
        .map(|(id, c)| {
            let p = |k: usize| {
                let q = c.get(k).unwrap();
                DVec2::new(f64::from(q.x), f64::from(q.y))
            };
            (id, [p(0), p(1), p(2), p(3)])
        })
        .collect()
}

#[test]
fn detected_marker_corners_match_the_calibrated_projection() {
    let calib = StereoCalibration::kengoro_head();
    let mut renderer = StereoRenderer::new(&calib, RenderOptions::default()).unwrap();
    let mut worst: f64 = 0.0;
    for (dist, tilt) in [(0.6, 0.0), (0.6, 0.5), (0.75, -0.35)] {
        let scene = facing_scene(dist, tilt);
        let images = render_pair(&mut renderer, &scene);
        let detections = [detect(&images[0]), detect(&images[1])];
        // Triangulated with P1, P2, the detected corners land on the true ones.
        if let ([(_, left)], [(_, right)]) = (&detections[0][..], &detections[1][..]) {
            for k in 0..4 {
                let p = triangulate(&calib.projection_matrices(), [left[k], right[k]]);
                let err = (p - scene.marker.corners[k]).length();
                assert!(
                    err < 0.004,
                    "dist {dist} tilt {tilt} corner {k}: triangulated {err:.4} m off"
                );
            }
        }
        for (cam, found) in calib.cameras().iter().zip(detections) {
            assert_eq!(
                found.len(),
                1,
                "dist {dist} tilt {tilt}: detections {found:?}"
            );
            let (id, corners) = found[0];
            assert_eq!(id, scene.marker.id);
            for (k, (found, world)) in corners.iter().zip(&scene.marker.corners).enumerate() {
                let expected = cam.project(*world).unwrap();
                let err = (*found - expected).length();
                worst = worst.max(err);
                assert!(
                    err < 0.5,
                    "dist {dist} tilt {tilt} corner {k}: {found:?} vs {expected:?} ({err:.3} px)"
                );
            }
        }
    }
    eprintln!("worst marker corner error {worst:.3} px");
}

/// Linear (DLT) triangulation from two views.
fn triangulate(p: &[nalgebra::Matrix3x4<f64>; 2], px: [DVec2; 2]) -> DVec3 {
    let mut a = nalgebra::Matrix4::<f64>::zeros();
    for v in 0..2 {
        a.set_row(2 * v, &(p[v].row(2) * px[v].x - p[v].row(0)));
        a.set_row(2 * v + 1, &(p[v].row(2) * px[v].y - p[v].row(1)));
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.unwrap();
    let (i, _) = svd.singular_values.argmin();
    let h = v_t.row(i);
    DVec3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3])
}

fn is_cork(px: &[u8]) -> bool {
    let (b, g, r) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
    r >= 170 && r - b >= 100 && g >= 90 && g + 40 <= r
}

/// Centroid and count of cork-coloured pixels.
fn cork_centroid(img: &[u8]) -> (DVec2, usize) {
    let (mut sum, mut n) = (DVec2::ZERO, 0usize);
    let w = KENGORO_IMAGE_WIDTH as usize;
    for (i, px) in img.chunks_exact(3).enumerate() {
        if is_cork(px) {
            sum += DVec2::new((i % w) as f64, (i / w) as f64);
            n += 1;
        }
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn cork_centroid_matches_the_projected_cork_centre() {
    let calib = StereoCalibration::kengoro_head();
    let mut renderer = StereoRenderer::new(&calib, RenderOptions::default()).unwrap();
    let (right, down, axis) = view_axes();
    let mut scenes = vec![facing_scene(0.6, 0.0)];
    // A shuttle in flight (axis along the view, feathers towards the cameras) and one lying
    // sideways, farther away.
    let mut s = facing_scene(0.7, 0.2);
    s.shuttle = Shuttle {
        cork: KENGORO_EYE_MIDPOINT_M + axis * 0.8 - right * 0.15 + down * 0.12,
        axis: (-axis + right * 0.3).normalize(),
    };
    scenes.push(s);
    let mut s = facing_scene(0.55, -0.3);
    s.shuttle = Shuttle {
        cork: KENGORO_EYE_MIDPOINT_M + axis * 1.0 - right * 0.3 - down * 0.12,
        axis: right,
    };
    scenes.push(s);
    for scene in &scenes {
        let images = render_pair(&mut renderer, scene);
        for (cam, img) in calib.cameras().iter().zip(&images) {
            let expected = cam.project(scene.shuttle.cork).unwrap();
            let (centroid, n) = cork_centroid(img);
            let dist = (scene.shuttle.cork - cam.centre()).length();
            let r = cam.fx() * CORK_RADIUS_M / dist;
            let area = std::f64::consts::PI * r * r;
            assert!(
                (n as f64) > 0.8 * area && (n as f64) < 1.2 * area,
                "{n} cork pixels, expected about {area:.0}"
            );
            let err = (centroid - expected).length();
            eprintln!("cork centroid error {err:.3} px ({n} pixels)");
            assert!(
                err < 1.0,
                "cork centroid {centroid:?} vs projected {expected:?} ({err:.3} px)"
            );
        }
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_noise() {
    let calib = StereoCalibration::kengoro_head();
    let scene = facing_scene(0.6, 0.2);
    let options = RenderOptions {
        seed: 42,
        ..RenderOptions::default()
    };
    let mut a = StereoRenderer::new(&calib, options).unwrap();
    let mut b = StereoRenderer::new(&calib, options).unwrap();
    let a1 = render_pair(&mut a, &scene);
    let a2 = render_pair(&mut a, &scene);
    let b1 = render_pair(&mut b, &scene);
    let b2 = render_pair(&mut b, &scene);
    assert!(a1 == b1 && a2 == b2, "same seed rendered different bytes");
    assert!(a1 != a2, "consecutive frames share their noise");
    let mut c = StereoRenderer::new(
        &calib,
        RenderOptions {
            seed: 43,
            ..options
        },
    )
    .unwrap();
    let c1 = render_pair(&mut c, &scene);
    for (x, y) in a1.iter().zip(&c1) {
        assert_ne!(x, y);
        // Only the noise differs: two independent sigma = 2.5 fields differ by ~2.8 on average.
        let mean_abs = x
            .iter()
            .zip(y)
            .map(|(p, q)| (i32::from(*p) - i32::from(*q)).abs() as f64)
            .sum::<f64>()
            / x.len() as f64;
        assert!(
            mean_abs > 1.5 && mean_abs < 4.5,
            "mean |difference| {mean_abs}"
        );
    }
}

#[test]
fn motion_blur_smears_the_racket_only() {
    let calib = StereoCalibration::kengoro_head();
    let options = RenderOptions {
        noise_sigma: 0.0,
        ..RenderOptions::default()
    };
    let mut renderer = StereoRenderer::new(&calib, options).unwrap();
    let mut scene = facing_scene(0.6, 0.0);
    let sharp = render_pair(&mut renderer, &scene);
    // 30 px of blur to the right during the 8 ms exposure.
    scene.racket_image_velocity_px_s = Some(DVec2::new(30.0 / options.exposure_s, 0.0));
    let blurred = render_pair(&mut renderer, &scene);
    let w = KENGORO_IMAGE_WIDTH as usize;
    let cam = calib.left_camera();
    let px = |img: &[u8], p: DVec2| {
        let i = (p.y.round() as usize * w + p.x.round() as usize) * 3;
        [img[i], img[i + 1], img[i + 2]]
    };
    // Background far from the racket and the shuttle (drawn after) are untouched.
    let far = DVec2::new(20.0, 520.0);
    assert_eq!(px(&sharp[0], far), px(&blurred[0], far));
    assert_eq!(cork_centroid(&sharp[0]), cork_centroid(&blurred[0]));
    // The marker's black/white structure is washed out: the spread of grey levels over its
    // black square drops.
    let centre = cam.project(scene.marker.centre()).unwrap();
    let spread = |img: &[u8]| {
        let mut v = Vec::new();
        for dy in -20..=20 {
            for dx in -20..=20 {
                v.push(f64::from(
                    px(img, centre + DVec2::new(f64::from(dx), f64::from(dy)))[1],
                ));
            }
        }
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let (s_sharp, s_blur) = (spread(&sharp[0]), spread(&blurred[0]));
    assert!(s_sharp > 80.0, "sharp marker spread {s_sharp}");
    assert!(
        s_blur < 0.75 * s_sharp,
        "blurred spread {s_blur} vs sharp {s_sharp}"
    );
    let differs = sharp[0]
        .iter()
        .zip(&blurred[0])
        .filter(|(a, b)| a != b)
        .count();
    assert!(differs > 1000, "blur changed only {differs} bytes");
}

#[test]
fn wrong_buffers_and_marker_ids_are_errors() {
    let calib = StereoCalibration::kengoro_head();
    let mut renderer = StereoRenderer::new(&calib, RenderOptions::default()).unwrap();
    let n = renderer.image_bytes();
    let (mut l, mut r) = (vec![0u8; n], vec![0u8; n - 3]);
    let scene = facing_scene(0.6, 0.0);
    let e = renderer.render(&scene, &mut l, &mut r).unwrap_err();
    assert!(
        matches!(
            e,
            RenderError::BufferSize {
                camera: "right",
                ..
            }
        ),
        "{e}"
    );
    let mut r = vec![0u8; n];
    let mut bad = scene;
    bad.marker.id = 50;
    let e = renderer.render(&bad, &mut l, &mut r).unwrap_err();
    assert!(matches!(e, RenderError::MarkerId { id: 50 }), "{e}");
    // Another valid id is drawn and detected.
    let mut other = scene;
    other.marker.id = 23;
    renderer.render(&other, &mut l, &mut r).unwrap();
    assert_eq!(detect(&l).first().map(|d| d.0), Some(23));
}

/// Writes a sample pair for people to look at: `cargo test -p myoflow-fakehw
/// write_sample_pngs -- --ignored`, then open /tmp/render-left.png and /tmp/render-right.png.
#[test]
#[ignore = "writes /tmp/render-left.png and /tmp/render-right.png"]
fn write_sample_pngs() {
    let calib = StereoCalibration::kengoro_head();
    let mut renderer = StereoRenderer::new(&calib, RenderOptions::default()).unwrap();
    let mut scene = Scene::sample_forehand();
    let images = render_pair(&mut renderer, &scene);
    for (name, img) in ["left", "right"].iter().zip(&images) {
        write_png(
            Path::new(&format!("/tmp/render-{name}.png")),
            img,
            calib.image_width,
            calib.image_height,
        )
        .unwrap();
    }
    // The same racket moving at ~4 m/s across the view.
    scene.racket_image_velocity_px_s = Some(DVec2::new(4000.0, -1500.0));
    let images = render_pair(&mut renderer, &scene);
    write_png(
        Path::new("/tmp/render-blur-left.png"),
        &images[0],
        calib.image_width,
        calib.image_height,
    )
    .unwrap();
}

/// Poses anywhere around the head, including behind the cameras, half out of the image and
/// touching the lens, must render (or leave things out) without error or panic.
#[test]
fn any_pose_renders_without_error() {
    use rand::{Rng, SeedableRng};
    let calib = StereoCalibration::kengoro_head();
    let mut renderer = StereoRenderer::new(&calib, RenderOptions::default()).unwrap();
    let n = renderer.image_bytes();
    let (mut l, mut r) = (vec![0u8; n], vec![0u8; n]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * (rng.next_u32() as f64 / u32::MAX as f64);
    for i in 0..60 {
        let centre = KENGORO_EYE_MIDPOINT_M
            + DVec3::new(uniform(-0.6, 1.5), uniform(-1.0, 1.0), uniform(-0.8, 0.6));
        let q = DQuat::from_euler(
            glam::EulerRot::ZYX,
            uniform(-3.1, 3.1),
            uniform(-1.5, 1.5),
            uniform(-3.1, 3.1),
        );
        let cork = KENGORO_EYE_MIDPOINT_M
            + DVec3::new(uniform(-0.3, 1.5), uniform(-1.0, 1.0), uniform(-0.8, 0.6));
        let axis = DVec3::new(uniform(-1.0, 1.0), uniform(-1.0, 1.0), uniform(-1.0, 1.0));
        let mut scene = Scene::new(centre, q, Shuttle { cork, axis });
        if i % 2 == 0 {
            scene.racket_image_velocity_px_s = Some(DVec2::new(
                uniform(-9000.0, 9000.0),
                uniform(-9000.0, 9000.0),
            ));
        }
        renderer.render(&scene, &mut l, &mut r).unwrap();
    }
    // Degenerate inputs: zero shuttle axis, racket centred on the lens, shaft of zero length.
    let mut scene = Scene::new(
        KENGORO_EYE_MIDPOINT_M,
        DQuat::IDENTITY,
        Shuttle {
            cork: KENGORO_EYE_MIDPOINT_M,
            axis: DVec3::ZERO,
        },
    );
    scene.racket.shaft = [scene.racket.centre; 2];
    scene.racket_image_velocity_px_s = Some(DVec2::new(f64::NAN, 1.0e12));
    renderer.render(&scene, &mut l, &mut r).unwrap();
    scene.racket_image_velocity_px_s = Some(DVec2::new(1.0e300, -1.0e300));
    renderer.render(&scene, &mut l, &mut r).unwrap();
}
