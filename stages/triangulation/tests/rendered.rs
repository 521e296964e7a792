//! The triangulator on frames rendered by the fake cameras, against the ground truth.
//!
//! Tolerances come from DOMAIN.md's depth-error table, dZ = Z² dd / (f B) (f = 840 px,
//! B = 65 mm): at the hit the marker is ~0.76 m and the cork ~0.69 m from the eyes, where
//! 0.5 px of disparity error is 5.3 mm and 4.4 mm of depth.
//! - Shuttle: the centroid of a ~16 px-radius disc is good to ~0.1 px, so 0.5 px of
//!   disparity is already generous; the bound is 2 x dZ(0.5 px), ~9 mm (the brief's 1 cm).
//! - Racket face: the marker centre has the same depth error, and the face centre is
//!   extrapolated 0.22 m from it by the marker's orientation, which four corners 5 cm apart
//!   fix only to a few mrad (each mrad is 0.22 mm at the face); the bound is 3 x dZ(0.5 px),
//!   ~16 mm (the brief's 1.5 cm).

mod common;

use common::*;
use glam::DVec3;
use myoflow_fakehw::camera::{Scene, StereoCalibration};
use myoflow_model::Motion;
use myoflow_schema::{FrameHeader, Targets};
use myoflow_triangulation::{Search, Triangulator};

/// Distance of a base-frame point along the left camera's optical axis, m.
fn depth(fx: &Fixture, p: DVec3) -> f64 {
    fx.calib.left_camera().to_camera(p).z
}

fn racket_tolerance_m(z: f64) -> f64 {
    3.0 * depth_error_m(z, 0.5)
}

fn shuttle_tolerance_m(z: f64) -> f64 {
    2.0 * depth_error_m(z, 0.5)
}

fn step(tri: &mut Triangulator, fx: &Fixture, h: &FrameHeader) -> Targets {
    let mut out = Targets::default();
    tri.step(h, &fx.left, &fx.right, &mut out).expect("step");
    out
}

/// The helper reproduces the table itself, so the tolerances below are the table's.
#[test]
fn depth_error_helper_matches_the_domain_table() {
    for (z, mm) in [(0.5, 2.3), (1.0, 9.2), (1.5, 20.6)] {
        assert!((depth_error_m(z, 0.5) * 1e3 - mm).abs() < 0.05, "{z} m");
    }
}

/// The swing around the hit at 30 fps: every frame where the marker faces the eyes gives
/// the face centre and the cork within the table's bounds, and over the swing they are as
/// accurate as issue 16 requires (RMS and worst error).
#[test]
fn recovers_racket_face_and_shuttle_over_the_swing() {
    let mut fx = Fixture::new(1);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let motion = Motion::load(workspace_path("config/motions/forehand.toml"), &robot).unwrap();
    let hit = motion.hit_time_s.unwrap();
    let mut q = vec![0.0; robot.dof()];
    let (mut racket_sq, mut racket_max, mut racket_n) = (0.0, 0.0f64, 0);
    let (mut shuttle_sq, mut shuttle_max, mut shuttle_n) = (0.0, 0.0f64, 0);
    for i in 0..=11 {
        let t = hit - 0.1 + f64::from(i) / 30.0;
        motion.sample(t, &mut q);
        let (scene, face) = scene_at(&robot, &q, CORK);
        let h = fx.render(&scene);
        let out = step(&mut tri, &fx, &h);

        assert_eq!(out.racket.valid, 1, "t = {t:.3} s: racket not seen");
        assert_eq!(out.racket.detections, 2);
        let z = depth(&fx, scene.marker.centre());
        let err = (position(&out, true) - face).length();
        assert!(
            err < racket_tolerance_m(z),
            "t = {t:.3} s, marker at {z:.3} m: face centre {:.1} mm off (bound {:.1} mm)",
            err * 1e3,
            racket_tolerance_m(z) * 1e3
        );
        assert!(
            out.racket.reprojection_px < 0.5,
            "{}",
            out.racket.reprojection_px
        );
        racket_sq += err * err;
        racket_max = racket_max.max(err);
        racket_n += 1;

        assert_eq!(out.shuttle.valid, 1, "t = {t:.3} s: shuttle not seen");
        let z = depth(&fx, CORK);
        let err = (position(&out, false) - CORK).length();
        assert!(
            err < shuttle_tolerance_m(z),
            "t = {t:.3} s: cork {:.1} mm off (bound {:.1} mm)",
            err * 1e3,
            shuttle_tolerance_m(z) * 1e3
        );
        shuttle_sq += err * err;
        shuttle_max = shuttle_max.max(err);
        shuttle_n += 1;
    }
    let racket_rms = (racket_sq / f64::from(racket_n)).sqrt();
    let shuttle_rms = (shuttle_sq / f64::from(shuttle_n)).sqrt();
    eprintln!(
        "racket face: rms {:.2} mm, max {:.2} mm over {racket_n} frames; cork: rms {:.2} mm, max {:.2} mm",
        racket_rms * 1e3,
        racket_max * 1e3,
        shuttle_rms * 1e3,
        shuttle_max * 1e3,
    );
    // Issue 16's accuracy floor, well inside the per-frame bounds above: a change to the
    // detection or the corner refinement that gives accuracy back fails here, not only one
    // that breaks the table's bounds. (The edge fit gives about 0.9 mm RMS, 1.4 mm worst;
    // `cornerSubPix` corners alone gave 3.1 mm and 7 mm.)
    assert!(
        racket_rms <= RACKET_RMS_MAX_M && racket_max <= RACKET_WORST_MAX_M,
        "racket face: rms {:.2} mm (at most {:.1}), worst {:.2} mm (at most {:.1})",
        racket_rms * 1e3,
        RACKET_RMS_MAX_M * 1e3,
        racket_max * 1e3,
        RACKET_WORST_MAX_M * 1e3,
    );
    assert!(
        shuttle_rms <= SHUTTLE_RMS_MAX_M,
        "cork: rms {:.3} mm (at most {:.1})",
        shuttle_rms * 1e3,
        SHUTTLE_RMS_MAX_M * 1e3,
    );
}

/// Issue 16's accuracy over the swing: the face centre's RMS and worst error, m.
const RACKET_RMS_MAX_M: f64 = 1.8e-3;
const RACKET_WORST_MAX_M: f64 = 3.4e-3;
/// And the cork's RMS error, m.
const SHUTTLE_RMS_MAX_M: f64 = 0.4e-3;

/// The fitted marker frame is the description's, not just its centre: its normal matches
/// the true marker normal (a mirrored or rotated corner order would flip or turn it).
#[test]
fn fitted_marker_frame_matches_the_true_marker() {
    let mut fx = Fixture::new(2);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    let h = fx.render(&scene);
    step(&mut tri, &fx, &h);
    let (rot, centre) = tri.last_report().marker_pose.expect("marker pose");
    let c = scene.marker.corners;
    let true_x = (c[1] - c[0]).normalize();
    let angle = |a: DVec3, b: DVec3| a.angle_between(b).to_degrees();
    assert!(angle(rot.col(2), scene.marker.normal()) < 3.0);
    assert!(angle(rot.col(0), true_x) < 3.0);
    let z = depth(&fx, centre);
    assert!((centre - scene.marker.centre()).length() < 2.0 * depth_error_m(z, 0.5));
}

/// Lost: one image searched whole, the other along its epipolar band, both found in the
/// first frame; from then on both are tracked in windows.
#[test]
fn first_frame_acquires_then_windows_track() {
    let mut fx = Fixture::new(3);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    let h = fx.render(&scene);
    let out = step(&mut tri, &fx, &h);
    let r = *tri.last_report();
    assert_eq!(r.marker_search, [Search::FullFrame, Search::Band]);
    assert_eq!(r.shuttle_search, [Search::FullFrame, Search::Band]);
    assert_eq!((out.racket.valid, out.shuttle.valid), (1, 1));
    for _ in 0..2 {
        let h = fx.render(&scene);
        let out = step(&mut tri, &fx, &h);
        let r = tri.last_report();
        assert_eq!(r.marker_search, [Search::Window; 2]);
        assert_eq!(r.shuttle_search, [Search::Window; 2]);
        assert_eq!((out.racket.valid, out.shuttle.valid), (1, 1));
    }
    // After a reset the search starts over.
    tri.reset();
    let h = fx.render(&scene);
    step(&mut tri, &fx, &h);
    assert_eq!(
        tri.last_report().shuttle_search,
        [Search::FullFrame, Search::Band]
    );
}

/// Only the configured marker counts; with none visible the racket is "not seen", the
/// shuttle unaffected, and the marker is found again when it comes back.
#[test]
fn missing_marker_means_racket_not_seen() {
    let mut fx = Fixture::new(4);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, face) = scene_at(&robot, &Q_HIT, CORK);

    let mut other_id = scene;
    other_id.marker.id = 3;
    // Behind the cameras: not drawn at all.
    let mut hidden = scene;
    hidden.marker.corners = scene.marker.corners.map(|c| DVec3::new(-c.x, c.y, c.z));
    for s in [other_id, hidden, other_id] {
        for _ in 0..2 {
            let h = fx.render(&s);
            let out = step(&mut tri, &fx, &h);
            assert_eq!(out.racket.valid, 0);
            assert_eq!(out.racket.detections, 0);
            assert_eq!(out.racket.position_m, [0.0; 3]);
            assert_eq!(out.shuttle.valid, 1);
        }
    }
    let h = fx.render(&scene);
    let out = step(&mut tri, &fx, &h);
    assert_eq!((out.racket.valid, out.racket.detections), (1, 2));
    assert!((position(&out, true) - face).length() < 0.016);
}

/// Paints over the cork in one image with the wall's grey.
fn hide_cork(fx: &mut Fixture, calib: &StereoCalibration, right: bool) {
    let cam = if right {
        calib.right_camera()
    } else {
        calib.left_camera()
    };
    let c = cam.project(CORK).unwrap();
    let img = if right { &mut fx.right } else { &mut fx.left };
    let w = calib.image_width as i64;
    for y in (c.y as i64 - 25)..(c.y as i64 + 25) {
        for x in (c.x as i64 - 25)..(c.x as i64 + 25) {
            let i = ((y * w + x) * 3) as usize;
            img[i..i + 3].copy_from_slice(&[128, 128, 128]);
        }
    }
}

#[test]
fn shuttle_hidden_in_one_image_is_not_valid_with_one_detection() {
    let mut fx = Fixture::new(5);
    let calib = fx.calib;
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    for right in [true, true, false] {
        let h = fx.render(&scene);
        hide_cork(&mut fx, &calib, right);
        let out = step(&mut tri, &fx, &h);
        assert_eq!(out.shuttle.valid, 0);
        assert_eq!(out.shuttle.detections, 1);
        assert_eq!(out.shuttle.position_m, [0.0; 3]);
        assert_eq!(out.racket.valid, 1, "the racket is still seen");
    }
    let h = fx.render(&scene);
    let out = step(&mut tri, &fx, &h);
    assert_eq!((out.shuttle.valid, out.shuttle.detections), (1, 2));
}

/// Moves the right image down by `rows` (a camera knocked out of calibration).
fn shift_right_down(fx: &mut Fixture, rows: usize) {
    let row = fx.calib.image_width as usize * 3;
    let n = fx.right.len();
    fx.right.copy_within(0..n - rows * row, rows * row);
}

#[test]
fn epipolar_check_rejects_a_shifted_right_image() {
    let robot = robot();
    let (scene, face) = scene_at(&robot, &Q_HIT, CORK);
    // 5 rows: Sampson distance 5 / sqrt(2) = 3.5 px > 2 px for every corner and the cork.
    let mut fx = Fixture::new(6);
    let mut tri = fx.triangulator();
    for _ in 0..2 {
        let h = fx.render(&scene);
        shift_right_down(&mut fx, 5);
        let out = step(&mut tri, &fx, &h);
        let r = tri.last_report();
        assert_eq!((out.racket.valid, out.racket.detections), (0, 2));
        assert_eq!((out.shuttle.valid, out.shuttle.detections), (0, 2));
        assert!(
            r.marker_epipolar_px > 3.0 && r.shuttle_epipolar_px > 3.0,
            "{r:?}"
        );
    }
    // One row (0.7 px) is within the check: accepted, and still roughly right.
    let mut fx = Fixture::new(6);
    let mut tri = fx.triangulator();
    let h = fx.render(&scene);
    shift_right_down(&mut fx, 1);
    let out = step(&mut tri, &fx, &h);
    assert_eq!((out.racket.valid, out.shuttle.valid), (1, 1));
    assert!((position(&out, true) - face).length() < 0.03);
    assert!((position(&out, false) - CORK).length() < 0.02);
}

/// The same frames give the same targets, bit for bit, from a fresh triangulator.
#[test]
fn deterministic() {
    let robot = robot();
    let motion = Motion::load(workspace_path("config/motions/forehand.toml"), &robot).unwrap();
    let mut q = vec![0.0; robot.dof()];
    let scenes: Vec<Scene> = (0..6)
        .map(|i| {
            motion.sample(1.1 + f64::from(i) / 30.0, &mut q);
            scene_at(&robot, &q, CORK).0
        })
        .collect();
    let run = || {
        let mut fx = Fixture::new(7);
        let mut tri = fx.triangulator();
        scenes
            .iter()
            .map(|s| {
                let h = fx.render(s);
                step(&mut tri, &fx, &h)
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    assert!(a.iter().filter(|t| t.racket.valid == 1).count() >= 3);
}

#[test]
fn frame_bookkeeping_is_copied_from_the_frame_header() {
    let mut fx = Fixture::new(8);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    let h = fx.render(&scene);
    let mut out = Targets::default();
    out.header.seq = 99;
    out.header.publish_ns = 12345;
    tri.step(&h, &fx.left, &fx.right, &mut out).unwrap();
    assert_eq!(out.header.trace, h.header.trace);
    assert_eq!(out.header.tick, h.header.tick);
    assert_eq!((out.header.seq, out.header.publish_ns), (99, 12345));
    assert_eq!(out.frame_sequence, h.sequence);
    // (a + a + 200001) / 2, rounded down.
    assert_eq!(out.capture_ns, h.capture_ns[0] + 100_000);
}

/// Rows padded beyond width * 3 (a capture stride) and the camera's one-slice payload give
/// the same result as packed separate images.
#[test]
fn padded_strides_and_payloads_read_the_same() {
    let mut fx = Fixture::new(9);
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    let h = fx.render(&scene);
    let packed = step(&mut fx.triangulator(), &fx, &h);

    let row = fx.calib.image_width as usize * 3;
    let stride = row + 64;
    let pad = |img: &[u8]| {
        let mut out = vec![0xAB; stride * fx.calib.image_height as usize];
        for (dst, src) in out.chunks_exact_mut(stride).zip(img.chunks_exact(row)) {
            dst[..row].copy_from_slice(src);
        }
        out
    };
    let mut hp = h;
    hp.stride = stride as u32;
    let mut padded = Targets::default();
    fx.triangulator()
        .step(&hp, &pad(&fx.left), &pad(&fx.right), &mut padded)
        .unwrap();
    assert_eq!(padded, packed);

    let payload = [fx.left.clone(), fx.right.clone()].concat();
    let mut from_payload = Targets::default();
    fx.triangulator()
        .step_payload(&h, &payload, &mut from_payload)
        .unwrap();
    assert_eq!(from_payload, packed);
    assert_eq!(packed.racket.valid, 1);
}

#[test]
fn malformed_frames_are_errors_and_not_seen() {
    let mut fx = Fixture::new(10);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    let h = fx.render(&scene);
    let mut cases: Vec<(FrameHeader, usize, &str)> = Vec::new();
    let mut grey = h;
    grey.pixel_format = myoflow_schema::PixelFormat::GRAY8;
    cases.push((grey, fx.left.len(), "pixel format"));
    let mut small = h;
    small.width = 640;
    cases.push((small, fx.left.len(), "640x540"));
    let mut narrow = h;
    narrow.stride = 100;
    cases.push((narrow, fx.left.len(), "stride"));
    cases.push((h, fx.left.len() - 1, "left image holds"));
    for (header, len, words) in cases {
        let mut out = Targets::default();
        out.racket.valid = 1;
        out.shuttle.valid = 1;
        let e = tri
            .step(&header, &fx.left[..len], &fx.right, &mut out)
            .unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(words) && msg.contains("frame 1"), "{msg}");
        assert_eq!((out.racket.valid, out.shuttle.valid), (0, 0));
        assert_eq!(out.frame_sequence, 1);
    }
    let mut out = Targets::default();
    let e = tri.step_payload(&h, &fx.left, &mut out).unwrap_err();
    assert!(e.to_string().contains("payload"), "{e}");
    // A good frame afterwards is fine.
    let out = step(&mut tri, &fx, &h);
    assert_eq!((out.racket.valid, out.shuttle.valid), (1, 1));
}

/// A rig with lens distortion, saved and read back as a file: corners and centroids are
/// undistorted before triangulation (ignoring the distortion would cost centimetres).
#[test]
fn distorted_cameras_are_undistorted() {
    let mut calib = StereoCalibration::kengoro_head();
    calib.d1 = [-0.12, 0.05, 0.0008, -0.0005, 0.0];
    calib.d2 = [-0.10, 0.04, -0.0006, 0.0004, 0.0];
    let dir = std::env::temp_dir().join(format!("myoflow-triangulation-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("distorted.yaml");
    calib.save(&file).unwrap();
    let mut fx = Fixture::with_calibration(calib, file, 11);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(fx.rig.cameras()[0].has_distortion());

    let robot = fx.robot.clone();
    let (scene, face) = scene_at(&robot, &Q_HIT, CORK);
    let h = fx.render(&scene);
    let mut tri = fx.triangulator();
    let out = step(&mut tri, &fx, &h);
    assert_eq!((out.racket.valid, out.shuttle.valid), (1, 1));
    let (zr, zs) = (depth(&fx, scene.marker.centre()), depth(&fx, CORK));
    let (er, es) = (
        (position(&out, true) - face).length(),
        (position(&out, false) - CORK).length(),
    );
    assert!(er < racket_tolerance_m(zr), "{er}");
    assert!(es < shuttle_tolerance_m(zs), "{es}");

    // The same pixels read as if the lenses were ideal land far off.
    let mut ideal = fx.rig;
    ideal.d1 = [0.0; 5];
    ideal.d2 = [0.0; 5];
    let mut naive = Triangulator::new(
        &ideal,
        &fx.racket,
        myoflow_triangulation::TriangulatorParams::default(),
    )
    .unwrap();
    let out = step(&mut naive, &fx, &h);
    let naive_err = (position(&out, false) - CORK).length();
    eprintln!(
        "distorted rig: face {:.2} mm, cork {:.2} mm; cork without undistortion {:.1} mm",
        er * 1e3,
        es * 1e3,
        naive_err * 1e3
    );
    assert!(naive_err > 3.0 * es.max(0.002));
}

/// A racket smeared by motion blur is either found where it is or reported not seen, never
/// a confident wrong position: corners refined on smeared edges are off by a good part of
/// the smear, which the lever to the face centre turns into centimetres (unchecked, 5 px of
/// blur put the face 5 cm off), so smeared markers are refused by their edge width.
#[test]
fn motion_blur_never_gives_a_wrong_racket() {
    let mut fx = Fixture::new(12);
    let robot = fx.robot.clone();
    let (scene, face) = scene_at(&robot, &Q_HIT, CORK);
    let z = depth(&fx, scene.marker.centre());
    let mut seen = Vec::new();
    // 100 px/s steps: 0.8 px of smear per step in the 8 ms exposure, up to 16 px.
    for speed in (3..=20).map(|k| f64::from(k) * 100.0) {
        let mut s = scene;
        s.racket_image_velocity_px_s = Some(glam::DVec2::new(speed, -0.4 * speed));
        let mut tri = fx.triangulator();
        let h = fx.render(&s);
        let out = step(&mut tri, &fx, &h);
        let err = (position(&out, true) - face).length();
        let widths = tri.last_report().marker_edge_width_px;
        seen.push((speed, out.racket.valid));
        if out.racket.valid == 1 {
            assert!(
                err < racket_tolerance_m(z),
                "{speed} px/s (edges {widths:?} px): face {:.1} mm off",
                err * 1e3
            );
        }
    }
    eprintln!("blur (px/s, racket valid): {seen:?}");
    assert_eq!(seen[0].1, 1, "2.4 px of smear must not lose the marker");
    assert!(seen.iter().any(|s| s.1 == 0), "heavy smear must be refused");
}

/// The marker pose alone, over the distances and tilts the arm reaches and beyond (the
/// fake hardware's standard racket, marker square to the face): every pose reported valid
/// puts a point at the face-centre lever (0.216 m) within the table's bound at that
/// distance; markers too small or too face-on to do so are refused, not guessed.
#[test]
fn marker_poses_over_distance_and_tilt_are_right_or_refused() {
    let mut fx = Fixture::new(13);
    let cam = fx.calib.left_camera();
    let (right, down, axis) = (
        cam.rot_cam_base.row(0),
        cam.rot_cam_base.row(1),
        cam.rot_cam_base.row(2),
    );
    let eyes = myoflow_fakehw::camera::KENGORO_EYE_MIDPOINT_M;
    let lever = fx.racket.face_offset_marker.length();
    let mut table = Vec::new();
    for dist in [0.5, 0.75, 1.0, 1.25, 1.5] {
        for tilt in [0.0, 0.5, 0.9] {
            let (mut valid, mut worst) = (0, 0.0f64);
            for k in 0..4 {
                let base = glam::DQuat::from_mat3(&glam::DMat3::from_cols(right, -down, -axis));
                let orientation = glam::DQuat::from_axis_angle(down, tilt)
                    * glam::DQuat::from_axis_angle(right, 0.07 * f64::from(k))
                    * base;
                let centre = eyes + axis * dist + right * 0.1 - down * 0.1;
                let cork = eyes + axis * dist - right * 0.2;
                let scene = Scene::new(
                    centre,
                    orientation,
                    myoflow_fakehw::camera::Shuttle::hanging(cork),
                );
                let mut tri = fx.triangulator();
                let h = fx.render(&scene);
                let out = step(&mut tri, &fx, &h);
                assert_eq!(out.racket.detections, 2, "{dist} m, tilt {tilt}");
                let Some((rot, c)) = tri
                    .last_report()
                    .marker_pose
                    .filter(|_| out.racket.valid == 1)
                else {
                    continue;
                };
                let m = scene.marker;
                let angle = rot.col(2).angle_between(m.normal()).max(
                    rot.col(0)
                        .angle_between((m.corners[1] - m.corners[0]).normalize()),
                );
                let err = (c - m.centre()).length() + lever * angle;
                let z = depth(&fx, m.centre());
                assert!(
                    err < racket_tolerance_m(z),
                    "{dist} m, tilt {tilt}, frame {k}: face-lever error {:.1} mm (bound {:.1} mm)",
                    err * 1e3,
                    racket_tolerance_m(z) * 1e3
                );
                valid += 1;
                worst = worst.max(err);
            }
            if dist <= 1.0 {
                assert_eq!(
                    valid, 4,
                    "{dist} m, tilt {tilt}: the arm's range must be seen"
                );
            }
            table.push(format!(
                "{dist} m/{tilt} rad: {valid}/4 valid, worst {:.1} mm",
                worst * 1e3
            ));
        }
    }
    eprintln!("{}", table.join("\n"));
}
