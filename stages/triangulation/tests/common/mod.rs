//! Shared fixtures: the shipped robot and calibration, scenes built from the robot
//! description at a pose (so the marker the renderer draws is the one the description
//! defines), rendering into frame buffers.

#![allow(dead_code)]

use std::path::PathBuf;

use glam::DVec3;
use myoflow_fakehw::camera::{RenderOptions, Scene, Shuttle, StereoCalibration, StereoRenderer};
use myoflow_fakehw::truth::scene_from_kinematics;
use myoflow_model::{Kinematics, Robot};
use myoflow_schema::{FrameHeader, Header, PixelFormat, Targets, Trace};
use myoflow_triangulation::{RacketGeometry, Triangulator, TriangulatorParams};

/// The forehand hit pose (config/motions/forehand.toml at hit_time_s): the marker faces the
/// eyes.
pub const Q_HIT: [f64; 13] = [
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.9, 0.9, 0.5, -0.8, 0.0, 0.0,
];

/// A hanging shuttle beside the racket at the hit, in view of both eyes, m.
pub const CORK: DVec3 = DVec3::new(0.64, -0.25, 1.22);

pub fn workspace_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

pub fn calibration_file() -> PathBuf {
    workspace_path("config/cameras/kengoro-head.yaml")
}

pub fn robot() -> Robot {
    Robot::load(workspace_path("config/robots/kengoro-right-arm.toml")).expect("shipped robot")
}

/// What the cameras see with the arm at `q` and the cork at `cork`, and the true racket face
/// centre (m, base frame), as the fake hardware's ground truth builds it.
pub fn scene_at(robot: &Robot, q: &[f64], cork: DVec3) -> (Scene, DVec3) {
    let mut kin = Kinematics::new(robot);
    kin.update(robot, q);
    let scene = scene_from_kinematics(robot, &kin, Shuttle::hanging(cork));
    (scene, scene.racket.centre)
}

pub struct Fixture {
    pub calib: StereoCalibration,
    pub renderer: StereoRenderer,
    pub robot: Robot,
    /// The same calibration as read back from its file, what the stage is built from.
    pub rig: StereoCalibration,
    pub racket: RacketGeometry,
    pub left: Vec<u8>,
    pub right: Vec<u8>,
    pub sequence: u64,
}

impl Fixture {
    pub fn new(seed: u64) -> Self {
        let calib = StereoCalibration::kengoro_head();
        Self::with_calibration(calib, calibration_file(), seed)
    }

    /// A renderer drawing with `calib` and a rig read from `file` (the same calibration saved).
    pub fn with_calibration(calib: StereoCalibration, file: PathBuf, seed: u64) -> Self {
        let renderer = StereoRenderer::new(
            &calib,
            RenderOptions {
                seed,
                ..RenderOptions::default()
            },
        )
        .expect("renderer");
        let n = renderer.image_bytes();
        let robot = robot();
        let racket = RacketGeometry::from_robot(&robot).expect("racket geometry");
        Self {
            calib,
            renderer,
            racket,
            robot,
            rig: StereoCalibration::load(&file).expect("calibration file"),
            left: vec![0; n],
            right: vec![0; n],
            sequence: 0,
        }
    }

    pub fn triangulator(&self) -> Triangulator {
        Triangulator::new(&self.rig, &self.racket, TriangulatorParams::default())
            .expect("triangulator")
    }

    /// Renders the next frame and returns its header.
    pub fn render(&mut self, scene: &Scene) -> FrameHeader {
        self.renderer
            .render(scene, &mut self.left, &mut self.right)
            .expect("render");
        self.sequence += 1;
        header(
            self.sequence,
            self.calib.image_width,
            self.calib.image_height,
        )
    }
}

/// A frame header as the camera stage writes it (33.3 ms frames, the cameras 0.2 ms apart).
pub fn header(sequence: u64, width: u32, height: u32) -> FrameHeader {
    let capture = 1_000_000_000 + sequence * 33_333_333;
    FrameHeader {
        header: Header {
            tick: sequence * 33,
            seq: sequence,
            publish_ns: capture + 2_000_000,
            trace: Trace {
                origin_seq: sequence,
                origin_capture_ns: capture,
            },
        },
        sequence,
        capture_ns: [capture, capture + 200_001],
        width,
        height,
        stride: width * 3,
        pixel_format: PixelFormat::BGR8,
    }
}

pub fn position(t: &Targets, racket: bool) -> DVec3 {
    DVec3::from_array(if racket {
        t.racket.position_m
    } else {
        t.shuttle.position_m
    })
}

/// DOMAIN.md's depth error at depth `z` (m) for a disparity error `dd` (px) on the Kengoro
/// head rig: dZ = Z² dd / (f B), m.
pub fn depth_error_m(z: f64, dd: f64) -> f64 {
    z * z * dd / (840.0 * 0.065)
}
