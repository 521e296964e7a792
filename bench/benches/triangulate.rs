//! One stereo pair through the triangulation stage's core on rendered frames:
//! `cargo bench -p myoflow-bench -- triangulate` (add `--warm-up-time 1 --measurement-time 3`
//! after the filter for a quick run).
//!
//! * `triangulate/tracked`: the steady state, marker and cork found in windows around their
//!   predictions (the same pair again, so the prediction is exact and the windows smallest:
//!   a moving racket widens them by its motion per frame).
//! * `triangulate/full_frame`: from scratch after a loss (`reset`): the whole-image search in
//!   one image (downscaled, then refined in a full-resolution window), the other along its
//!   epipolar band, for the marker and the cork.
//! * `triangulate/marker_lost`: the marker out of view (facing away, the backswing) while the
//!   cork is tracked, in a still scene: what a frame costs until it comes back when nothing
//!   moves (the lost search only shrinks the image and finds nothing changed), with the
//!   full-resolution tile every fourth lost search.
//! * `triangulate/marker_lost_moving`: the same with the racket moving (three poses in turn,
//!   so that each image changes between its lost searches): the lost search looks at the
//!   region that changed.
//!
//! OpenCV runs on one thread, as the stage does when pinned to one CPU: the figures are per
//! core. The pair is rendered once, outside the timing.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use myoflow_fakehw::camera::{RenderOptions, Scene, Shuttle, StereoCalibration, StereoRenderer};
use myoflow_fakehw::truth::scene_from_kinematics;
use myoflow_model::{Kinematics, Robot};
use myoflow_schema::{FrameHeader, Header, PixelFormat, Targets, Trace};
use myoflow_triangulation::{Triangulator, TriangulatorParams};
use std::hint::black_box;
use std::path::PathBuf;

/// The forehand hit pose (config/motions/forehand.toml at hit_time_s), rad: the racket's
/// marker faces the eyes.
const Q_HIT: [f64; 13] = [
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.9, 0.9, 0.5, -0.8, 0.0, 0.0,
];
/// A hanging shuttle beside the racket at the hit, in view of both eyes, m.
const CORK: DVec3 = DVec3::new(0.64, -0.25, 1.22);

fn workspace(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

fn hit_scene(robot: &Robot) -> Scene {
    let mut kin = Kinematics::new(robot);
    kin.update(robot, &Q_HIT);
    scene_from_kinematics(robot, &kin, Shuttle::hanging(CORK))
}

fn frame_header(width: u32, height: u32) -> FrameHeader {
    FrameHeader {
        header: Header {
            tick: 1,
            seq: 1,
            publish_ns: 1,
            trace: Trace {
                origin_seq: 1,
                origin_capture_ns: 1,
            },
        },
        sequence: 1,
        capture_ns: [1, 1],
        width,
        height,
        stride: width * 3,
        pixel_format: PixelFormat::BGR8,
    }
}

fn triangulate(c: &mut Criterion) {
    opencv::core::set_num_threads(1).expect("setting OpenCV to one thread");
    let robot_file = workspace("config/robots/kengoro-right-arm.toml");
    let calibration_file = workspace("config/cameras/kengoro-head.yaml");
    let robot = Robot::load(&robot_file).expect("the shipped robot");
    let calib = StereoCalibration::load(&calibration_file).expect("the shipped calibration");
    let mut renderer = StereoRenderer::new(
        &calib,
        RenderOptions {
            seed: 3,
            ..RenderOptions::default()
        },
    )
    .expect("building the renderer");
    let n = renderer.image_bytes();
    let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
    let scene = hit_scene(&robot);
    renderer
        .render(&scene, &mut left, &mut right)
        .expect("rendering the hit scene");
    let header = frame_header(calib.image_width, calib.image_height);
    let mut tri = Triangulator::from_files(
        &calibration_file,
        &robot_file,
        TriangulatorParams::default(),
    )
    .expect("the triangulator from the shipped files");
    let mut out = Targets::default();
    tri.step(&header, &left, &right, &mut out)
        .expect("triangulating the rendered pair");
    assert!(
        out.racket.valid == 1 && out.shuttle.valid == 1,
        "the rendered racket and cork must be seen for the benchmark to mean anything"
    );
    let mut group = c.benchmark_group("triangulate");
    group.bench_function("tracked", |b| {
        b.iter(|| {
            tri.step(&header, black_box(&left), &right, &mut out)
                .expect("triangulate")
        })
    });
    group.bench_function("full_frame", |b| {
        b.iter(|| {
            tri.reset();
            tri.step(&header, black_box(&left), &right, &mut out)
                .expect("triangulate")
        })
    });
    // Another id in the marker's place: the racket is drawn, the marker never found.
    let mut away = scene;
    away.marker.id = (scene.marker.id + 1) % 50;
    renderer
        .render(&away, &mut left, &mut right)
        .expect("rendering the scene without the marker");
    tri.reset();
    tri.step(&header, &left, &right, &mut out)
        .expect("triangulating the pair without the marker");
    assert!(out.racket.detections == 0 && out.shuttle.valid == 1);
    group.bench_function("marker_lost", |b| {
        b.iter(|| {
            tri.step(&header, black_box(&left), &right, &mut out)
                .expect("triangulate")
        })
    });
    // The racket without its marker in three poses along the swing, 5 cm apart.
    let poses: Vec<(Vec<u8>, Vec<u8>)> = (0..3)
        .map(|k| {
            let d = DVec3::new(0.0, 0.05 * f64::from(k), 0.0);
            let mut s = away;
            s.racket.centre += d;
            s.racket.shaft = s.racket.shaft.map(|p| p + d);
            s.marker.corners = s.marker.corners.map(|c| c + d);
            let (mut l, mut r) = (vec![0u8; n], vec![0u8; n]);
            renderer
                .render(&s, &mut l, &mut r)
                .expect("rendering the moving racket");
            (l, r)
        })
        .collect();
    let mut k = 0;
    group.bench_function("marker_lost_moving", |b| {
        b.iter(|| {
            k = (k + 1) % poses.len();
            let (l, r) = &poses[k];
            tri.step(&header, black_box(l), r, &mut out)
                .expect("triangulate")
        })
    });
    group.finish();
}

criterion_group!(benches, triangulate);
criterion_main!(benches);
