//! The stereo eye cameras in one place: the calibration file (OpenCV `FileStorage` YAML), the
//! stereo pair it describes, and the pinhole model with OpenCV's distortion that both the
//! fake cameras' renderer and the triangulation stage project and back-project with.
//!
//! One model for both sides keeps the renderer and the vision consistent by construction:
//! what the fake hardware draws, triangulation recovers up to pixel noise, and a real
//! robot's `cv::stereoCalibrate` output goes through the same reader.
//!
//! [`calibrate`] makes that file from chessboard image pairs (`myoflow calibrate stereo`).
//!
//! Frames: everything is in the robot's base frame (x forward, y left, z up, origin on the
//! floor under the robot), m. Camera frames follow OpenCV (x right, y down, z forward); the
//! left camera is the robot's left eye.

pub mod calibrate;
mod calibration;
mod error;
mod file;
mod kengoro;
mod pinhole;

#[cfg(test)]
mod tests;

pub use calibration::StereoCalibration;
pub use error::CalibrationError;
pub use kengoro::{
    KENGORO_AIM_POINT_M, KENGORO_BASELINE_M, KENGORO_EYE_MIDPOINT_M, KENGORO_FOCAL_PX,
    KENGORO_IMAGE_HEIGHT, KENGORO_IMAGE_WIDTH,
};
pub use pinhole::{MIN_DEPTH_M, PinholeCamera};
