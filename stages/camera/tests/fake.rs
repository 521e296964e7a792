//! The fake source: world state in, rendered stereo pair in the caller's buffer out, exactly
//! what the fake hardware's renderer draws for the ground-truth scene.

use common::empty_header;
use glam::{DVec2, DVec3};
use myoflow_camera::{
    CameraError, CaptureStatus, FakeSource, FrameLayout, FrameSource, SourceConfig, open,
    scene_from_world,
};
use myoflow_fake_hardware::{FakeHardware, SceneFile};
use myoflow_fakehw::camera::{RenderOptions, Scene, StereoCalibration, StereoRenderer};
use myoflow_fakehw::truth::GroundTruth;
use myoflow_model::Robot;
use myoflow_schema::{PixelFormat, SensorReading, WorldState};
use opencv::core::{Mat, Point2f, Vec3b, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};
use std::path::{Path, PathBuf};

mod common;

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(name)
}

fn calibration() -> StereoCalibration {
    StereoCalibration::load(&config("cameras/kengoro-head.yaml")).unwrap()
}

/// The fake hardware's forehand sample as the fake hardware would publish it.
fn sample_world(sim_time_ns: u64) -> (WorldState, Scene) {
    let scene = Scene::sample_forehand();
    let w = WorldState {
        sim_time_ns,
        marker_id: scene.marker.id as u32,
        racket_face_m: scene.racket.centre.to_array(),
        racket_face_quat: scene.racket.orientation.to_array(),
        racket_grip_m: scene.racket.shaft[1].to_array(),
        marker_corners_m: scene.marker.corners.map(|c| c.to_array()),
        shuttle_m: scene.shuttle.cork.to_array(),
        ..WorldState::default()
    };
    (w, scene)
}

fn fake(seed: u64) -> FakeSource {
    FakeSource::load(
        &config("cameras/kengoro-head.yaml"),
        &config("robots/kengoro-right-arm.toml"),
        seed,
        false,
    )
    .unwrap()
}

fn detect(img: &[u8]) -> Vec<(i32, [Point2f; 4])> {
    let l = FrameLayout::EYES;
    let bgr = Mat::new_rows_cols_with_bytes::<Vec3b>(l.height as i32, l.width as i32, img).unwrap();
    let mut grey = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut grey, imgproc::COLOR_BGR2GRAY).unwrap();
    let dict =
        aruco::get_predefined_dictionary(aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50).unwrap();
    let mut params = aruco::DetectorParameters::create().unwrap();
    params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
    let mut corners: Vector<Vector<Point2f>> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    let mut rejected: Vector<Vector<Point2f>> = Vector::new();
    aruco::detect_markers(&grey, &dict, &mut corners, &mut ids, &params, &mut rejected).unwrap();
    ids.iter()
        .zip(corners.iter())
        .map(|(id, c)| (id, [0, 1, 2, 3].map(|k| c.get(k).unwrap())))
        .collect()
}

fn assert_scenes_close(a: &Scene, b: &Scene) {
    let v = |x: DVec3, y: DVec3| (x - y).length() < 1e-12;
    assert!(v(a.racket.centre, b.racket.centre));
    assert!(a.racket.orientation.dot(b.racket.orientation).abs() > 1.0 - 1e-12);
    assert!((a.racket.semi_axes - b.racket.semi_axes).length() < 1e-15);
    assert!(v(a.racket.shaft[0], b.racket.shaft[0]) && v(a.racket.shaft[1], b.racket.shaft[1]));
    assert_eq!(a.marker.id, b.marker.id);
    for (x, y) in a.marker.corners.iter().zip(&b.marker.corners) {
        assert!(v(*x, *y));
    }
    assert!(v(a.shuttle.cork, b.shuttle.cork) && v(a.shuttle.axis, b.shuttle.axis));
    assert_eq!(a.racket_image_velocity_px_s, b.racket_image_velocity_px_s);
}

#[test]
fn renders_the_world_state_into_the_buffer_with_the_header_filled() {
    let mut src = fake(5);
    assert!(src.wants_world());
    let layout = src.layout();
    assert_eq!(layout, FrameLayout::EYES);
    assert_eq!(layout.frame_bytes(), 2 * 540 * 2880);
    let mut buf = vec![0u8; layout.frame_bytes()];
    let mut header = empty_header();
    // Nothing to render before the first world state.
    assert_eq!(
        src.capture(1, &mut buf, &mut header).unwrap(),
        CaptureStatus::Waiting
    );
    assert!(buf.iter().all(|&b| b == 0));

    let (world, scene) = sample_world(1_250_000_000);
    src.set_world(&world);
    let status = src.capture(1_260_000_000, &mut buf, &mut header).unwrap();
    assert_eq!(status, CaptureStatus::Frame);
    assert_eq!(header.sequence, 1);
    assert_eq!(header.capture_ns, [1_250_000_000; 2]);
    assert_eq!(
        (header.width, header.height, header.stride),
        (960, 540, 2880)
    );
    assert_eq!(header.pixel_format, PixelFormat::BGR8);
    assert_eq!(header.header.trace.origin_seq, 1);
    assert_eq!(header.header.trace.origin_capture_ns, 1_250_000_000);
    assert_eq!(header.payload_bytes(), buf.len());

    let (left, right) = buf.split_at(layout.image_bytes());
    for (name, img) in [("left", left), ("right", right)] {
        let nonzero = img.iter().filter(|&&b| b != 0).count();
        assert!(
            nonzero > img.len() * 9 / 10,
            "{name}: {nonzero} non-zero bytes"
        );
        let found = detect(img);
        assert_eq!(found.len(), 1, "{name}: {found:?}");
        assert_eq!(found[0].0, scene.marker.id, "{name}");
    }
    // The marker's detected corners are where the calibration projects the true ones.
    let cam = calibration().left_camera();
    for (k, c) in detect(left)[0].1.iter().enumerate() {
        let p = cam.project(scene.marker.corners[k]).unwrap();
        let err = (DVec2::new(f64::from(c.x), f64::from(c.y)) - p).length();
        assert!(err < 0.5, "corner {k} off by {err} px");
    }

    // Exactly what the renderer draws for that scene with that seed: no other processing.
    let built = scene_from_world(&world, DVec2::new(0.14, 0.11)).unwrap();
    assert_scenes_close(&built, &scene);
    let mut renderer = StereoRenderer::new(
        &calibration(),
        RenderOptions {
            seed: 5,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    let n = layout.image_bytes();
    let (mut l, mut r) = (vec![0u8; n], vec![0u8; n]);
    renderer.render(&built, &mut l, &mut r).unwrap();
    assert!(l == left && r == right);

    // The next frame: new sequence, same world, new sensor noise.
    let first = buf.clone();
    src.capture(1_300_000_000, &mut buf, &mut header).unwrap();
    assert_eq!(header.sequence, 2);
    assert_ne!(first, buf);
}

#[test]
fn same_seed_and_world_give_identical_bytes() {
    let (world, _) = sample_world(7);
    let run = |seed| {
        let mut src = fake(seed);
        src.set_world(&world);
        let mut buf = vec![0u8; src.layout().frame_bytes()];
        let mut header = empty_header();
        for _ in 0..2 {
            src.capture(0, &mut buf, &mut header).unwrap();
        }
        buf
    };
    let a = run(9);
    assert!(a == run(9), "same seed, same bytes");
    assert!(a != run(10), "the seed drives the sensor noise");
}

#[test]
fn bad_buffers_and_world_states_are_errors() {
    let mut src = fake(1);
    let (mut world, _) = sample_world(0);
    src.set_world(&world);
    let mut header = empty_header();
    let mut short = vec![0u8; src.layout().frame_bytes() - 1];
    let err = src.capture(0, &mut short, &mut header).unwrap_err();
    assert!(
        matches!(err, CameraError::BufferSize { got, .. } if got == short.len()),
        "{err}"
    );
    let mut buf = vec![0u8; src.layout().frame_bytes()];
    world.racket_face_quat = [0.0, 0.0, 0.0, 2.0];
    src.set_world(&world);
    let err = src.capture(0, &mut buf, &mut header).unwrap_err();
    assert!(err.to_string().contains("unit quaternion"), "{err}");
    world.racket_face_quat = [0.0, 0.0, 0.0, 1.0];
    world.shuttle_m[1] = f64::NAN;
    src.set_world(&world);
    assert!(matches!(
        src.capture(0, &mut buf, &mut header),
        Err(CameraError::World { .. })
    ));
    world.shuttle_m[1] = 0.0;
    world.marker_id = 50;
    src.set_world(&world);
    let err = src.capture(0, &mut buf, &mut header).unwrap_err();
    assert!(err.to_string().contains("marker id 50"), "{err}");
}

#[test]
fn config_errors_name_the_file() {
    let bad = |calibration: PathBuf, robot: PathBuf| {
        open(&SourceConfig::Fake {
            calibration,
            robot,
            seed: 1,
            motion_blur: false,
        })
        .err()
        .unwrap()
        .to_string()
    };
    let err = bad(
        PathBuf::from("/nonexistent/head.yaml"),
        config("robots/kengoro-right-arm.toml"),
    );
    assert!(err.contains("/nonexistent/head.yaml"), "{err}");
    let err = bad(
        config("cameras/kengoro-head.yaml"),
        PathBuf::from("/nonexistent/arm.toml"),
    );
    assert!(err.contains("/nonexistent/arm.toml"), "{err}");
}

/// What the fake hardware publishes renders the scene the ground truth describes.
#[test]
fn fake_hardware_world_states_render_the_ground_truth_scene() {
    let robot = Robot::load(config("robots/kengoro-right-arm.toml")).unwrap();
    let scene = SceneFile::load(&config("scenes/badminton.toml")).unwrap();
    let mut hw = FakeHardware::new(robot, scene, 1).unwrap();
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    for c in 0..20 {
        hw.step(c * 1_000_000, None, &mut s, &mut w).unwrap();
    }
    let semi = DVec2::from_array(hw.plant().true_robot().racket.face_semi_axes);
    let built = scene_from_world(&w, semi).unwrap();
    assert_scenes_close(&built, &GroundTruth::scene(hw.plant(), hw.world()));
}

#[test]
fn motion_blur_follows_the_racket_between_world_states() {
    let (world, _) = sample_world(1_000_000_000);
    let render = |blur: bool, world: &WorldState, moved: &WorldState| {
        let mut src = FakeSource::new(&calibration(), DVec2::new(0.14, 0.11), 3, blur).unwrap();
        src.set_world(world);
        src.set_world(moved);
        let mut buf = vec![0u8; src.layout().frame_bytes()];
        src.capture(0, &mut buf, &mut empty_header()).unwrap();
        buf
    };
    let mut moved = world;
    // 8 m/s across the view: 8 mm in 1 ms.
    let shift = DVec3::new(0.0, -0.008, 0.0);
    for p in [&mut moved.racket_face_m, &mut moved.racket_grip_m] {
        *p = (DVec3::from_array(*p) + shift).to_array();
    }
    for c in &mut moved.marker_corners_m {
        *c = (DVec3::from_array(*c) + shift).to_array();
    }
    moved.sim_time_ns += 1_000_000;
    let sharp = render(false, &world, &moved);
    let blurred = render(true, &world, &moved);
    assert!(sharp != blurred, "a moving racket is blurred");
    // Without a time difference there is no velocity: sharp.
    let still = render(true, &moved, &moved);
    assert!(still == sharp);
}
