//! The stereo pair as the calibration file describes it, and the two cameras placed in the
//! robot's base frame (x forward, y left, z up, origin on the floor under the robot).

use std::path::Path;

use glam::{DMat3, DVec3};
use nalgebra::{Matrix3, Matrix3x4};

use crate::error::CalibrationError;
use crate::pinhole::PinholeCamera;

/// Tolerance of the rotation checks (orthonormality and determinant); a calibration printed
/// with 16 significant digits is far inside it, a hand-edited typo is far outside.
const ROTATION_TOLERANCE: f64 = 1e-6;

/// Shortest baseline accepted, m: depth needs two viewpoints.
const MIN_BASELINE_M: f64 = 1e-6;

/// Intrinsics and extrinsics of the stereo pair (the nodes of the calibration file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoCalibration {
    /// Image width of both cameras, px.
    pub image_width: u32,
    /// Image height of both cameras, px.
    pub image_height: u32,
    /// Left camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]], px.
    pub k1: DMat3,
    /// Left distortion (k1, k2, p1, p2, k3), dimensionless.
    pub d1: [f64; 5],
    /// Right camera matrix, px.
    pub k2: DMat3,
    /// Right distortion (k1, k2, p1, p2, k3), dimensionless.
    pub d2: [f64; 5],
    /// Rotation left camera frame -> right camera frame (`x_right = r x_left + t`).
    pub r: DMat3,
    /// Translation left camera frame -> right camera frame, in the right camera frame, m.
    pub t: DVec3,
    /// Rotation left camera frame -> base frame (`x_base = r_base_left x_left + t_base_left`).
    pub r_base_left: DMat3,
    /// Left optical centre in the base frame, m.
    pub t_base_left: DVec3,
}

impl StereoCalibration {
    /// The left camera with its pose in the base frame.
    pub fn left_camera(&self) -> PinholeCamera {
        let rot_cam_base = self.r_base_left.transpose();
        PinholeCamera {
            width: self.image_width,
            height: self.image_height,
            k: self.k1,
            dist: self.d1,
            rot_cam_base,
            t_cam_base: -(rot_cam_base * self.t_base_left),
        }
    }

    /// The right camera with its pose in the base frame (left pose chained with R, T).
    pub fn right_camera(&self) -> PinholeCamera {
        let left = self.left_camera();
        PinholeCamera {
            width: self.image_width,
            height: self.image_height,
            k: self.k2,
            dist: self.d2,
            rot_cam_base: self.r * left.rot_cam_base,
            t_cam_base: self.r * left.t_cam_base + self.t,
        }
    }

    /// Both cameras, left first.
    pub fn cameras(&self) -> [PinholeCamera; 2] {
        [self.left_camera(), self.right_camera()]
    }

    /// P1, P2: base frame -> undistorted pixels of the left and right camera (3x4), what
    /// DLT triangulation takes.
    pub fn projection_matrices(&self) -> [Matrix3x4<f64>; 2] {
        self.cameras().map(|c| c.projection_matrix())
    }

    /// Fundamental matrix on undistorted pixels: `x_right^T F x_left = 0`.
    pub fn fundamental(&self) -> Matrix3<f64> {
        let t = self.t;
        let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
        let essential = tx * to_na(&self.r);
        let inv = |k: &DMat3| to_na(&k.inverse());
        inv(&self.k2).transpose() * essential * inv(&self.k1)
    }

    /// Checks what the node shapes cannot: proper camera matrices with positive focal
    /// lengths, rotations, a non-zero baseline. `path` only names the file in the error.
    pub fn validate(&self, path: &Path) -> Result<(), CalibrationError> {
        let invalid = |node: &'static str, reason: String| CalibrationError::Invalid {
            path: path.to_path_buf(),
            node,
            reason,
        };
        for (node, k) in [("K1", &self.k1), ("K2", &self.k2)] {
            let rows = k.transpose();
            if (rows.z_axis - DVec3::Z).abs().max_element() > 1e-9 || k.x_axis.y.abs() > 1e-9 {
                return Err(invalid(
                    node,
                    format!(
                        "not an upper-triangular camera matrix with last row (0, 0, 1): rows {rows:?}"
                    ),
                ));
            }
            if k.x_axis.x <= 0.0 || k.y_axis.y <= 0.0 {
                return Err(invalid(
                    node,
                    format!(
                        "focal lengths must be positive, got fx = {}, fy = {}",
                        k.x_axis.x, k.y_axis.y
                    ),
                ));
            }
        }
        for (node, r) in [("R", &self.r), ("R_base_left", &self.r_base_left)] {
            let orth = (r.transpose() * *r - DMat3::IDENTITY).abs();
            let worst = orth
                .x_axis
                .max_element()
                .max(orth.y_axis.max_element())
                .max(orth.z_axis.max_element());
            let det = r.determinant();
            if worst > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
                return Err(invalid(
                    node,
                    format!("not a rotation matrix (|R^T R - I| = {worst:.3e}, det = {det:.9})"),
                ));
            }
        }
        if self.t.length() < MIN_BASELINE_M {
            return Err(invalid(
                "T",
                format!(
                    "the baseline must not be zero (got {:?} m): depth needs two viewpoints",
                    self.t
                ),
            ));
        }
        Ok(())
    }
}

fn to_na(m: &DMat3) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| m.col(c)[r])
}
