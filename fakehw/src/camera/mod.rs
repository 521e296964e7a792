//! The fake stereo eye cameras: a renderer of the racket and shuttle as the two head cameras
//! see them. The calibration and the camera model are `myoflow_camera_model`'s, re-exported
//! here because the renderer's API takes them.
//!
//! [`board`] draws chessboard calibration images through the same cameras, for checking the
//! stereo calibration tool against the rig that drew them.
//!
//! Frames: everything is in the robot's base frame (x forward, y left, z up, origin on the
//! floor under the robot), m. Camera frames follow OpenCV (x right, y down, z forward); the
//! left camera is the robot's left eye.
//!
//! The renderer draws exactly what [`StereoCalibration`] projects, so vision run on its
//! frames with the same calibration (the triangulation stage uses the same crate) recovers
//! the ground truth up to pixel noise.

mod background;
mod blur;
pub mod board;
mod noise;
mod png;
mod render;
mod scene;

#[cfg(test)]
mod tests;

pub use myoflow_camera_model::{
    CalibrationError, KENGORO_AIM_POINT_M, KENGORO_BASELINE_M, KENGORO_EYE_MIDPOINT_M,
    KENGORO_FOCAL_PX, KENGORO_IMAGE_HEIGHT, KENGORO_IMAGE_WIDTH, MIN_DEPTH_M, PinholeCamera,
    StereoCalibration,
};
pub use png::{ImageError, write_png};
pub use render::{CORK_BGR, RenderError, RenderOptions, StereoRenderer};
pub use scene::{
    CORK_RADIUS_M, DEFAULT_MARKER_ID, GRIP_LENGTH_M, HEAD_SEMI_AXES_M, MARKER_BELOW_RIM_M,
    MARKER_SIDE_M, MARKER_STANDOFF_M, Marker, Racket, SHAFT_LENGTH_M, Scene, Shuttle,
};
