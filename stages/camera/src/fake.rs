//! The fake eye cameras: the fake hardware's renderer drawing the newest [`WorldState`]
//! straight into the two halves of the payload (no intermediate image, no copy).
//!
//! Capture time is the world state's `sim_time_ns`: the instant the rendered world was
//! true, on the pipeline clock the fake hardware runs on (simulated time in lockstep mode).

use crate::{CameraError, CaptureStatus, FrameLayout, FrameSource};
use glam::{DQuat, DVec2, DVec3};
use myoflow_fakehw::camera::{
    Marker, PinholeCamera, Racket, RenderOptions, Scene, Shuttle, StereoCalibration, StereoRenderer,
};
use myoflow_model::Robot;
use myoflow_schema::{FrameHeader, WorldState};
use std::path::Path;

/// Shuttle speed above which it is drawn feathers-first-away along its flight, m/s (below,
/// it hangs feathers up), as the ground truth's scene does.
const FLYING_SPEED_M_S: f64 = 0.5;
/// World states further apart than this do not give a racket velocity for motion blur, ns.
const BLUR_MAX_GAP_NS: u64 = 100_000_000;
/// Time step over which the racket's image velocity is differentiated, s.
const BLUR_PROBE_S: f64 = 1e-3;

/// Renders fake world states.
pub struct FakeSource {
    renderer: StereoRenderer,
    left_camera: PinholeCamera,
    semi_axes_m: DVec2,
    motion_blur: bool,
    world: Option<WorldState>,
    /// Racket face centre (m) and sim time (ns) of the world state before `world`.
    previous_face: Option<(DVec3, u64)>,
    layout: FrameLayout,
    sequence: u64,
}

impl FakeSource {
    /// A renderer for `calibration` (its image size is the frame size) drawing racket heads
    /// of `semi_axes_m` (face x, face y, m), noise seeded by `seed`. Builds the background
    /// and noise tables now, which takes a moment.
    pub fn new(
        calibration: &StereoCalibration,
        semi_axes_m: DVec2,
        seed: u64,
        motion_blur: bool,
    ) -> Result<Self, CameraError> {
        let renderer = StereoRenderer::new(
            calibration,
            RenderOptions {
                seed,
                ..RenderOptions::default()
            },
        )?;
        Ok(Self {
            renderer,
            left_camera: calibration.left_camera(),
            semi_axes_m,
            motion_blur,
            world: None,
            previous_face: None,
            layout: FrameLayout::bgr8(calibration.image_width, calibration.image_height),
            sequence: 0,
        })
    }

    /// Reads the calibration file and the racket's head size from the robot description.
    pub fn load(
        calibration: &Path,
        robot: &Path,
        seed: u64,
        motion_blur: bool,
    ) -> Result<Self, CameraError> {
        let calibration = StereoCalibration::load(calibration)?;
        let robot = Robot::load(robot)?;
        let semi = DVec2::from_array(robot.racket.face_semi_axes);
        Self::new(&calibration, semi, seed, motion_blur)
    }

    /// The calibration the frames are rendered with.
    pub fn calibration(&self) -> &StereoCalibration {
        self.renderer.calibration()
    }

    /// The racket's velocity in the left image, px/s, from the last two world states.
    fn racket_image_velocity(&self, world: &WorldState) -> Option<DVec2> {
        let (before, t_before) = self.previous_face?;
        let dt_ns = world.sim_time_ns.checked_sub(t_before)?;
        if dt_ns == 0 || dt_ns > BLUR_MAX_GAP_NS {
            return None;
        }
        let now = DVec3::from_array(world.racket_face_m);
        let v = (now - before) / (dt_ns as f64 * 1e-9);
        let a = self.left_camera.project(now - v * BLUR_PROBE_S)?;
        let b = self.left_camera.project(now)?;
        Some((b - a) / BLUR_PROBE_S)
    }
}

/// The scene a world state shows: the racket head (`semi_axes_m`, m) and its shaft from the
/// bottom of the rim to the grip, the marker, and the shuttle — the same scene
/// [`myoflow_fakehw::truth::GroundTruth::scene`] builds from the plant and world. Rejects
/// non-finite numbers and a quaternion that is not unit.
pub fn scene_from_world(world: &WorldState, semi_axes_m: DVec2) -> Result<Scene, CameraError> {
    let finite = world
        .racket_face_m
        .iter()
        .chain(&world.racket_face_quat)
        .chain(&world.racket_grip_m)
        .chain(world.marker_corners_m.iter().flatten())
        .chain(&world.shuttle_m)
        .chain(&world.shuttle_velocity_mps)
        .all(|v| v.is_finite());
    if !finite {
        return Err(CameraError::World {
            problem: "a pose or position is not finite".to_owned(),
        });
    }
    let q = DQuat::from_array(world.racket_face_quat);
    if (q.length() - 1.0).abs() > 1e-6 {
        return Err(CameraError::World {
            problem: format!(
                "racket_face_quat {:?} is not a unit quaternion",
                world.racket_face_quat
            ),
        });
    }
    let orientation = q.normalize();
    let centre = DVec3::from_array(world.racket_face_m);
    let rim_bottom = centre - (orientation * DVec3::X) * semi_axes_m.x;
    let v = DVec3::from_array(world.shuttle_velocity_mps);
    let axis = if v.length() > FLYING_SPEED_M_S {
        -v.normalize()
    } else {
        DVec3::Z
    };
    Ok(Scene {
        racket: Racket {
            centre,
            orientation,
            semi_axes: semi_axes_m,
            shaft: [rim_bottom, DVec3::from_array(world.racket_grip_m)],
        },
        marker: Marker {
            id: i32::try_from(world.marker_id).unwrap_or(i32::MAX),
            corners: world.marker_corners_m.map(DVec3::from_array),
        },
        shuttle: Shuttle {
            cork: DVec3::from_array(world.shuttle_m),
            axis,
        },
        racket_image_velocity_px_s: None,
    })
}

impl FrameSource for FakeSource {
    fn layout(&self) -> FrameLayout {
        self.layout
    }

    fn wants_world(&self) -> bool {
        true
    }

    fn set_world(&mut self, world: &WorldState) {
        if let Some(prev) = &self.world {
            self.previous_face = Some((DVec3::from_array(prev.racket_face_m), prev.sim_time_ns));
        }
        self.world = Some(*world);
    }

    fn capture(
        &mut self,
        _now_ns: u64,
        frame: &mut [u8],
        header: &mut FrameHeader,
    ) -> Result<CaptureStatus, CameraError> {
        let layout = self.layout;
        let (left, right) = layout.halves(frame)?;
        let Some(world) = self.world else {
            return Ok(CaptureStatus::Waiting);
        };
        let mut scene = scene_from_world(&world, self.semi_axes_m)?;
        if self.motion_blur {
            scene.racket_image_velocity_px_s = self.racket_image_velocity(&world);
        }
        self.renderer.render(&scene, left, right)?;
        self.sequence += 1;
        layout.fill_header(header, self.sequence, [world.sim_time_ns; 2]);
        Ok(CaptureStatus::Frame)
    }
}
