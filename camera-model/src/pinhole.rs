//! One calibrated camera placed in the robot's base frame: projection with OpenCV's
//! 5-coefficient radial-tangential distortion, its inversion, back-projection and depth, in
//! plain f64 math.
//!
//! The renderer projects a few hundred points per frame and the triangulation stage undoes
//! the distortion of every detected corner; going through OpenCV's `projectPoints` /
//! `undistortPoints` for each would cost an FFI call and `Mat` allocations per point, so the
//! model lives here instead. The tests check it against both OpenCV functions.
//!
//! Two pixel kinds appear: *raw* (distorted) pixels, as the camera records them, and
//! *undistorted* pixels, where an ideal pinhole with the same K would have seen the point
//! (what the projection matrix and the fundamental matrix work on).

use glam::{DMat3, DVec2, DVec3};
use nalgebra::Matrix3x4;

/// Points closer to the image plane than this are treated as behind the camera, m.
pub const MIN_DEPTH_M: f64 = 1e-3;

/// Iterations of the fixed-point distortion inversion (OpenCV's `undistortPoints` uses 5 by
/// default; more costs nothing for a handful of points and converges further).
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

    /// Depth of a base-frame point along the optical axis, m (negative behind the camera).
    pub fn depth(&self, p_base: DVec3) -> f64 {
        self.to_camera(p_base).z
    }

    /// Optical centre in the base frame, m.
    pub fn centre(&self) -> DVec3 {
        -(self.rot_cam_base.transpose() * self.t_cam_base)
    }

    /// Optical axis (unit, pointing into the scene) in the base frame.
    pub fn optical_axis(&self) -> DVec3 {
        self.rot_cam_base.row(2)
    }

    /// Raw pixel of a base-frame point (distorted, as the camera records it), or `None` when
    /// the point is not in front of the camera. Pixel centres are at integer coordinates
    /// (OpenCV).
    pub fn project(&self, p_base: DVec3) -> Option<DVec2> {
        self.project_camera_point(self.to_camera(p_base))
    }

    /// Raw pixel of a point given in the camera frame (m), or `None` behind the camera.
    pub fn project_camera_point(&self, p_cam: DVec3) -> Option<DVec2> {
        if p_cam.z < MIN_DEPTH_M {
            return None;
        }
        let normalized = DVec2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        Some(self.normalized_to_pixel(self.distort(normalized)))
    }

    /// Undistorted pixel of a base-frame point (the ideal pinhole, what
    /// [`PinholeCamera::projection_matrix`] gives), or `None` behind the camera.
    pub fn project_undistorted(&self, p_base: DVec3) -> Option<DVec2> {
        let c = self.to_camera(p_base);
        if c.z < MIN_DEPTH_M {
            return None;
        }
        let h = self.k * c;
        Some(DVec2::new(h.x / h.z, h.y / h.z))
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

    /// Undistorted pixel of a raw pixel (OpenCV's `undistortPoints` with `P = K`), px.
    /// Exactly the identity without distortion. Feed these, not raw pixels, to
    /// [`PinholeCamera::projection_matrix`]-based triangulation and the fundamental matrix.
    pub fn undistort_pixel(&self, px: DVec2) -> DVec2 {
        if !self.has_distortion() {
            return px;
        }
        self.normalized_to_pixel(self.undistort(self.pixel_to_normalized(px)))
    }

    /// Raw pixel the camera records for a point whose undistorted pixel is `px` (the inverse
    /// of [`PinholeCamera::undistort_pixel`]), px. Exactly the identity without distortion.
    pub fn distort_pixel(&self, px: DVec2) -> DVec2 {
        if !self.has_distortion() {
            return px;
        }
        self.normalized_to_pixel(self.distort(self.pixel_to_normalized(px)))
    }

    /// The base-frame point at depth `z` (m, along the optical axis) seen at undistorted
    /// pixel `px`.
    pub fn point_at_depth(&self, px: DVec2, z: f64) -> DVec3 {
        let n = self.k.inverse() * DVec3::new(px.x, px.y, 1.0);
        self.rot_cam_base.transpose() * (n * z - self.t_cam_base)
    }

    /// Unit viewing ray through a raw pixel, in the base frame.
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
    use crate::StereoCalibration;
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

    fn k_mat(cam: &PinholeCamera) -> Mat {
        Mat::from_slice_2d(&cam.k.transpose().to_cols_array_2d()).unwrap()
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
        let dmat = Mat::from_slice_2d(&[cam.dist]).unwrap();
        let mut image: Vector<Point2d> = Vector::new();
        opencv::calib3d::project_points(
            &object,
            &rvec,
            &tvec,
            &k_mat(&cam),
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

    /// `undistort_pixel` is what OpenCV's `undistortPoints` gives with `P = K`.
    #[test]
    fn undistort_pixel_matches_opencv_undistort_points() {
        let cam = distorted_camera();
        let raw: Vec<DVec2> = sample_points()
            .iter()
            .map(|p| cam.project(*p).unwrap())
            .collect();
        let src: Vector<Point2d> = raw.iter().map(|p| Point2d::new(p.x, p.y)).collect();
        let mut dst: Vector<Point2d> = Vector::new();
        let dmat = Mat::from_slice_2d(&[cam.dist]).unwrap();
        let criteria = opencv::core::TermCriteria::new(
            opencv::core::TermCriteria_COUNT | opencv::core::TermCriteria_EPS,
            100,
            1e-14,
        )
        .unwrap();
        opencv::calib3d::undistort_points_iter(
            &src,
            &mut dst,
            &k_mat(&cam),
            &dmat,
            &opencv::core::no_array(),
            &k_mat(&cam),
            criteria,
        )
        .unwrap();
        for (px, cv) in raw.iter().zip(dst.iter()) {
            let ours = cam.undistort_pixel(*px);
            assert!(
                (ours - DVec2::new(cv.x, cv.y)).length() < 1e-6,
                "{px:?}: ours {ours:?} opencv {cv:?}"
            );
        }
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
            // The pixel-level pair: raw -> undistorted is the ideal pinhole's pixel, and back.
            let ideal = cam.project_undistorted(p).unwrap();
            let u = cam.undistort_pixel(px);
            assert!((u - ideal).length() < 1e-6, "{p:?}: {u:?} vs {ideal:?}");
            assert!((cam.distort_pixel(ideal) - px).length() < 1e-9);
        }
    }

    #[test]
    fn without_distortion_pixels_pass_unchanged() {
        let cam = StereoCalibration::kengoro_head().left_camera();
        let px = DVec2::new(123.456, 321.987);
        assert_eq!(cam.undistort_pixel(px), px);
        assert_eq!(cam.distort_pixel(px), px);
        let p = DVec3::new(0.7, -0.4, 1.2);
        assert!((cam.project(p).unwrap() - cam.project_undistorted(p).unwrap()).length() < 1e-9);
    }

    /// Back-projection at a depth lands on the point, and `depth` measures along the axis.
    #[test]
    fn point_at_depth_inverts_the_undistorted_projection() {
        let cam = distorted_camera();
        for p in sample_points() {
            let z = cam.depth(p);
            assert!((z - (p - cam.centre()).dot(cam.optical_axis())).abs() < 1e-12);
            let px = cam.project_undistorted(p).unwrap();
            let q = cam.point_at_depth(px, z);
            assert!((q - p).length() < 1e-9, "{p:?}: {q:?}");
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
        let cam = distorted_camera();
        let p = cam.projection_matrix();
        for x in sample_points() {
            let h = p * Vector4::new(x.x, x.y, x.z, 1.0);
            let px = DVec2::new(h.x / h.z, h.y / h.z);
            assert!((px - cam.project_undistorted(x).unwrap()).length() < 1e-9);
        }
    }

    #[test]
    fn points_behind_the_camera_do_not_project() {
        let cam = StereoCalibration::kengoro_head().left_camera();
        let behind = cam.centre() - cam.optical_axis() * 0.5;
        assert!(cam.project(behind).is_none());
        assert!(cam.project_undistorted(behind).is_none());
        assert!(cam.depth(behind) < 0.0);
        let ahead = cam.centre() + cam.optical_axis();
        assert!(cam.project(ahead).is_some() && cam.project_undistorted(ahead).is_some());
    }
}
