//! Tests across the camera module: what the rendered images contain as OpenCV's detectors
//! see it, and determinism. The calibration and projection tests live with the camera model
//! (`camera-model/`).

use std::path::Path;

use glam::{DMat3, DQuat, DVec2, DVec3};
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

use super::*;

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
