//! Kengoro's eye cameras: the default rig of the fake hardware and the shipped
//! `config/cameras/kengoro-head.yaml`.

use glam::{DMat3, DVec3};

use crate::calibration::StereoCalibration;

/// Image width of the eye cameras after thinning 1920x1080 to half, px.
pub const KENGORO_IMAGE_WIDTH: u32 = 960;
/// Image height of the eye cameras after thinning, px.
pub const KENGORO_IMAGE_HEIGHT: u32 = 540;
/// Focal length at 960x540: 5.4 mm lens on a 6.17 mm wide sensor, px.
pub const KENGORO_FOCAL_PX: f64 = 840.0;
/// Distance between the two optical centres, m.
pub const KENGORO_BASELINE_M: f64 = 0.065;
/// Midpoint between the two optical centres in the base frame (eye height 1.54 m), m.
pub const KENGORO_EYE_MIDPOINT_M: DVec3 = DVec3::new(0.08, 0.0, 1.54);
/// Where both optical axes point: the middle of the hitting area, base frame, m. With it the
/// racket's marker is in both images, facing them, from 0.1 s before to 0.1 s after the
/// forehand's planned hit (face centre at (0.670, -0.450, 1.287) m), both with a perfect
/// model and on the shipped robot's missing swing (`fakehw/tests/swing.rs`).
pub const KENGORO_AIM_POINT_M: DVec3 = DVec3::new(0.62, -0.42, 1.22);

impl StereoCalibration {
    /// The default rig: ideal pinholes (no distortion) with Kengoro's eye camera numbers.
    ///
    /// **[choice]** The head is turned towards the hitting area rather than the cameras toed in
    /// their sockets: both optical axes are parallel, pointing from the eye midpoint at
    /// [`KENGORO_AIM_POINT_M`], with no roll, and the 65 mm baseline is perpendicular to them.
    /// That keeps the textbook stereo geometry (`R = I`, `T = (-0.065, 0, 0)`) the depth error
    /// figures assume. The optical centres therefore sit at the brief's `y = ±0.0325` rotated by
    /// the head's yaw about the midpoint.
    pub fn kengoro_head() -> Self {
        let axis_z = (KENGORO_AIM_POINT_M - KENGORO_EYE_MIDPOINT_M).normalize();
        // Image x points right, image y down: x = z × up is horizontal, so the rig has no roll.
        let axis_x = axis_z.cross(DVec3::Z).normalize();
        let axis_y = axis_z.cross(axis_x);
        let r_base_left = DMat3::from_cols(axis_x, axis_y, axis_z);
        // The left eye is on the image-left side of the midpoint.
        let t_base_left = KENGORO_EYE_MIDPOINT_M - axis_x * (KENGORO_BASELINE_M / 2.0);
        let k = DMat3::from_cols(
            DVec3::new(KENGORO_FOCAL_PX, 0.0, 0.0),
            DVec3::new(0.0, KENGORO_FOCAL_PX, 0.0),
            DVec3::new(
                f64::from(KENGORO_IMAGE_WIDTH) / 2.0,
                f64::from(KENGORO_IMAGE_HEIGHT) / 2.0,
                1.0,
            ),
        );
        Self {
            image_width: KENGORO_IMAGE_WIDTH,
            image_height: KENGORO_IMAGE_HEIGHT,
            k1: k,
            d1: [0.0; 5],
            k2: k,
            d2: [0.0; 5],
            r: DMat3::IDENTITY,
            t: DVec3::new(-KENGORO_BASELINE_M, 0.0, 0.0),
            r_base_left,
            t_base_left,
        }
    }
}
