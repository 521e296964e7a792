//! Pinhole projection with OpenCV's 5-coefficient distortion model, in plain f64 math.
//!
//! The renderer projects a few hundred points per frame and the triangulation stage needs
//! the same model for thousands of pixels; going through OpenCV's `projectPoints` for each
//! would cost an FFI call and `Mat` allocations per point, so the model lives here instead.
//! The tests check it against `projectPoints`.

use glam::{DMat3, DVec2, DVec3};
use nalgebra::Matrix3x4;

/// Points closer to the image plane than this are treated as behind the camera, m.
pub const MIN_DEPTH_M: f64 = 1e-3;

/// Iterations of the fixed-point distortion inversion, as in OpenCV's `undistortPoints`.
const UNDISTORT_ITERATIONS: usize = 20;

/// One calibrated camera placed in the robot's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]], px.
    pub k: DMat3,
    /// Distortion (k1, k2, p1, p2, k3), dimensionless.
    pub dist: [f64; 5],
    /// Rotation base frame -> camera frame (camera x right, y down, z along the optical axis).
    pub rot_cam_base: DMat3,
    /// Translation of the same transform (`x_cam = rot_cam_base x_base + t_cam_base`), m.
    pub t_cam_base: DVec3,
}

impl PinholeCamera {
    /// Focal length along x, px.
    pub fn fx(&self) -> f64 {
        self.k.x_axis.x
    }

    /// Focal length along y, px.
    pub fn fy(&self) -> f64 {
        self.k.y_axis.y
    }

    /// Whether any distortion coefficient is non-zero (otherwise the cheap path is taken).
    pub fn has_distortion(&self) -> bool {
        self.dist.iter().any(|&d| d != 0.0)
    }

    /// A base-frame point in this camera's frame, m.
    pub fn to_camera(&self, p_base: DVec3) -> DVec3 {
        self.rot_cam_base * p_base + self.t_cam_base
    }

    /// Optical centre in the base frame, m.
    pub fn centre(&self) -> DVec3 {
        -(self.rot_cam_base.transpose() * self.t_cam_base)
    }

    /// Optical axis (unit, pointing into the scene) in the base frame.
    pub fn optical_axis(&self) -> DVec3 {
        self.rot_cam_base.row(2)
    }

    /// Pixel of a base-frame point (distorted, as the camera records it), or `None` when the
    /// point is not in front of the camera. Pixel centres are at integer coordinates (OpenCV).
    pub fn project(&self, p_base: DVec3) -> Option<DVec2> {
        self.project_camera_point(self.to_camera(p_base))
    }

    /// Pixel of a point given in the camera frame (m), or `None` behind the camera.
    pub fn project_camera_point(&self, p_cam: DVec3) -> Option<DVec2> {
        if p_cam.z < MIN_DEPTH_M {
            return None;
        }
        let normalized = DVec2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        Some(self.normalized_to_pixel(self.distort(normalized)))
    }

    /// Applies the radial-tangential model to normalized image coordinates (x/z, y/z).
    pub fn distort(&self, n: DVec2) -> DVec2 {
        if !self.has_distortion() {
            return n;
        }
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Inverts [`PinholeCamera::distort`] by the same fixed-point iteration as OpenCV's
    /// `undistortPoints` (accurate to far below a pixel inside the image).
    pub fn undistort(&self, distorted: DVec2) -> DVec2 {
        if !self.has_distortion() {
            return distorted;
        }
        let [k1, k2, p1, p2, k3] = self.dist;
        let mut n = distorted;
        for _ in 0..UNDISTORT_ITERATIONS {
            let (x, y) = (n.x, n.y);
            let r2 = x * x + y * y;
            let icdist = 1.0 / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            n = DVec2::new((distorted.x - dx) * icdist, (distorted.y - dy) * icdist);
        }
        n
    }

    /// Camera matrix applied to (distorted) normalized coordinates, px.
    pub fn normalized_to_pixel(&self, n: DVec2) -> DVec2 {
        let k = &self.k;
        DVec2::new(
            k.x_axis.x * n.x + k.y_axis.x * n.y + k.z_axis.x,
            k.y_axis.y * n.y + k.z_axis.y,
        )
    }

    /// Inverse of [`PinholeCamera::normalized_to_pixel`].
    pub fn pixel_to_normalized(&self, px: DVec2) -> DVec2 {
        let k = &self.k;
        let y = (px.y - k.z_axis.y) / k.y_axis.y;
        let x = (px.x - k.z_axis.x - k.y_axis.x * y) / k.x_axis.x;
        DVec2::new(x, y)
    }

    /// Undistorted pixel: where an ideal pinhole with the same K would have seen the point.
    /// Feed these, not raw pixels, to [`PinholeCamera::projection_matrix`]-based triangulation.
    pub fn undistort_pixel(&self, px: DVec2) -> DVec2 {
        self.normalized_to_pixel(self.undistort(self.pixel_to_normalized(px)))
    }

    /// Unit viewing ray through a (distorted) pixel, in the base frame.
    pub fn pixel_ray(&self, px: DVec2) -> DVec3 {
        let n = self.undistort(self.pixel_to_normalized(px));
        (self.rot_cam_base.transpose() * DVec3::new(n.x, n.y, 1.0)).normalize()
    }

    /// Whether a pixel lies inside the image (pixel centres 0..width-1, with the half-pixel
    /// rim around them).
    pub fn in_image(&self, px: DVec2) -> bool {
        px.x >= -0.5
            && px.y >= -0.5
            && px.x < f64::from(self.width) - 0.5
            && px.y < f64::from(self.height) - 0.5
    }

    /// P = K [R | t], mapping homogeneous base-frame points to homogeneous undistorted pixels.
    pub fn projection_matrix(&self) -> Matrix3x4<f64> {
        let kr = self.k * self.rot_cam_base;
        let kt = self.k * self.t_cam_base;
        Matrix3x4::from_fn(|r, c| if c < 3 { kr.col(c)[r] } else { kt[r] })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::StereoCalibration;
    use nalgebra::Vector4;
    use opencv::core::{Mat, MatTraitConst, Point2d, Point3d, Vector};

    fn distorted_camera() -> PinholeCamera {
        let mut cam = StereoCalibration::kengoro_head().left_camera();
        cam.dist = [-0.21, 0.08, 0.0012, -0.0007, -0.015];
        // OpenCV's projectPoints ignores skew (its calibrations never have any), so none here.
        cam.k.y_axis.y = 836.0;
        cam.k.z_axis.x = 478.5;
        cam
    }

    fn sample_points() -> Vec<DVec3> {
        let mut pts = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                for k in 0..3 {
                    pts.push(DVec3::new(
                        0.3 + 0.12 * f64::from(i),
                        -0.1 - 0.15 * f64::from(j),
                        0.95 + 0.15 * f64::from(k),
                    ));
                }
            }
        }
        pts
    }

    /// The pure model must agree with OpenCV's, or triangulation would be biased.
    #[test]
    fn projection_matches_opencv_project_points() {
        let cam = distorted_camera();
        let pts = sample_points();
        let object: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
        let r = cam.rot_cam_base.transpose().to_cols_array_2d(); // rows of rot_cam_base
        let rmat = Mat::from_slice_2d(&r).unwrap();
        let mut rvec = Mat::default();
        opencv::calib3d::rodrigues(&rmat, &mut rvec, &mut opencv::core::no_array()).unwrap();
        let t = cam.t_cam_base;
        let tvec = Mat::from_slice_2d(&[[t.x], [t.y], [t.z]]).unwrap();
        let kmat = Mat::from_slice_2d(&cam.k.transpose().to_cols_array_2d()).unwrap();
        let dmat = Mat::from_slice_2d(&[cam.dist]).unwrap();
        let mut image: Vector<Point2d> = Vector::new();
        opencv::calib3d::project_points(
            &object,
            &rvec,
            &tvec,
            &kmat,
            &dmat,
            &mut image,
            &mut opencv::core::no_array(),
            0.0,
        )
        .unwrap();
        assert_eq!(image.len(), pts.len());
        for (p, cv) in pts.iter().zip(image.iter()) {
            let ours = cam.project(*p).unwrap();
            assert!(
                (ours - DVec2::new(cv.x, cv.y)).length() < 1e-6,
                "{p:?}: ours {ours:?} opencv {cv:?}"
            );
        }
        assert_eq!(rmat.rows(), 3);
    }

    #[test]
    fn undistort_inverts_distort_inside_the_image() {
        let cam = distorted_camera();
        for p in sample_points() {
            let px = cam.project(p).unwrap();
            let ray = cam.pixel_ray(px);
            let expected = (p - cam.centre()).normalize();
            assert!(
                (ray - expected).length() < 1e-7,
                "{p:?}: {ray:?} vs {expected:?}"
            );
        }
    }

    /// P must reproduce the undistorted projection, since triangulation only sees P.
    #[test]
    fn projection_matrices_reproduce_the_pinhole_projection() {
        let calib = StereoCalibration::kengoro_head();
        for cam in calib.cameras() {
            let p = cam.projection_matrix();
            for x in sample_points() {
                let h = p * Vector4::new(x.x, x.y, x.z, 1.0);
                let px = DVec2::new(h.x / h.z, h.y / h.z);
                assert!((px - cam.project(x).unwrap()).length() < 1e-9);
            }
        }
    }

    #[test]
    fn points_behind_the_camera_do_not_project() {
        let cam = StereoCalibration::kengoro_head().left_camera();
        let behind = cam.centre() - cam.optical_axis() * 0.5;
        assert!(cam.project(behind).is_none());
        assert!(cam.project(cam.centre() + cam.optical_axis()).is_some());
    }
}
