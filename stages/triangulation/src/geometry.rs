//! Two-view geometry on undistorted pixels: DLT triangulation, the Sampson epipolar
//! distance, and the rigid fit of the marker square to its triangulated corners.
//!
//! All of it is fixed-size nalgebra/glam math on the stack: nothing here allocates, so it
//! can run every frame.

use glam::{DMat3, DVec2, DVec3};
use nalgebra::{Matrix3, Matrix3x4, Matrix4, Matrix6, RowVector4, Vector3, Vector6};

use myoflow_camera_model::PinholeCamera;

/// Linear (DLT) triangulation from two views, as DOMAIN.md describes it: rows `x P3 - P1`
/// and `y P3 - P2` per view, the point is the right singular vector of the smallest singular
/// value. Each row is scaled to unit length first, so that the two views weigh the same
/// whatever their projection matrices' scale. `None` for a point at infinity (parallel rays).
pub fn triangulate(p: [&Matrix3x4<f64>; 2], px: [DVec2; 2]) -> Option<DVec3> {
    let mut a = Matrix4::<f64>::zeros();
    for v in 0..2 {
        let rows: [RowVector4<f64>; 2] = [
            p[v].row(2) * px[v].x - p[v].row(0),
            p[v].row(2) * px[v].y - p[v].row(1),
        ];
        for (k, row) in rows.iter().enumerate() {
            let n = row.norm();
            if !(n > 0.0 && n.is_finite()) {
                return None;
            }
            a.set_row(2 * v + k, &(row / n));
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let (i, _) = svd.singular_values.argmin();
    let h = v_t.row(i);
    if h[3].abs() < 1e-12 * h.norm() {
        return None;
    }
    let p = DVec3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    p.is_finite().then_some(p)
}

/// Sampson distance of a left/right pixel pair from the epipolar constraint, px: the
/// first-order estimate of the smallest total pixel correction that makes the pair
/// consistent. For a rectified rig it is |row difference| / sqrt(2).
pub fn sampson_px(f: &Matrix3<f64>, left: DVec2, right: DVec2) -> f64 {
    let x1 = Vector3::new(left.x, left.y, 1.0);
    let x2 = Vector3::new(right.x, right.y, 1.0);
    let fx1 = f * x1;
    let ftx2 = f.transpose() * x2;
    let e = x2.dot(&fx1);
    let d = fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
    if d <= 0.0 {
        return f64::INFINITY;
    }
    e.abs() / d.sqrt()
}

/// Mean distance of a point's projections from its pixels in both views, px.
pub fn reprojection_px(cameras: &[PinholeCamera; 2], p: DVec3, px: [DVec2; 2]) -> f64 {
    let mut sum = 0.0;
    for (cam, obs) in cameras.iter().zip(px) {
        match cam.project_undistorted(p) {
            Some(q) => sum += (q - obs).length(),
            None => return f64::INFINITY,
        }
    }
    sum / 2.0
}

/// A rigid frame: `x_base = rotation x_local + origin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: DMat3,
    /// m.
    pub origin: DVec3,
}

impl Pose {
    pub fn apply(&self, local: DVec3) -> DVec3 {
        self.rotation * local + self.origin
    }
}

/// Least-squares rigid fit (Kabsch, no scale) of the model points to the measured ones.
/// `model` must be centred on its origin (the marker's corners are). `None` when the
/// measured points are degenerate.
pub fn fit_rigid(model: &[DVec3; 4], measured: &[DVec3; 4]) -> Option<Pose> {
    let centre = measured.iter().copied().sum::<DVec3>() / 4.0;
    let mut h = Matrix3::<f64>::zeros();
    for (m, p) in model.iter().zip(measured) {
        let q = *p - centre;
        h += Vector3::new(m.x, m.y, m.z) * Vector3::new(q.x, q.y, q.z).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    rotation.is_finite().then_some(Pose {
        rotation,
        origin: centre,
    })
}

/// The pose tilted the other way about the line of sight from `eye` (its normal mirrored
/// about that line), the second solution of a small planar target; `None` when the normal
/// is (anti)parallel to the line of sight, where both coincide.
pub fn mirrored_tilt(pose: &Pose, eye: DVec3) -> Option<Pose> {
    let v = (eye - pose.origin).normalize_or_zero();
    let n = pose.rotation.col(2);
    let mirrored = v * (2.0 * n.dot(v)) - n;
    let axis = n.cross(mirrored);
    let len = axis.length();
    if len < 1e-9 {
        return None;
    }
    let angle = len.atan2(n.dot(mirrored));
    Some(Pose {
        rotation: DMat3::from_axis_angle(axis / len, angle) * pose.rotation,
        origin: pose.origin,
    })
}

/// Gauss-Newton normal equations (J^T J, J^T r) of the reprojection error of the model
/// points at `pose` in both views (undistorted pixels), for a pose update
/// `(omega, delta)`: `R <- exp([omega]) R`, `t <- t + delta`. `None` when a point is behind
/// a camera.
pub fn normal_equations(
    cameras: &[PinholeCamera; 2],
    model: &[DVec3; 4],
    pixels: &[[DVec2; 4]; 2],
    pose: &Pose,
) -> Option<(Matrix6<f64>, Vector6<f64>)> {
    let mut jtj = Matrix6::<f64>::zeros();
    let mut jtr = Vector6::<f64>::zeros();
    for (cam, obs) in cameras.iter().zip(pixels) {
        let p = cam.projection_matrix();
        for (m, u) in model.iter().zip(obs) {
            let rm = pose.rotation * *m;
            let x = rm + pose.origin;
            let h = p * nalgebra::Vector4::new(x.x, x.y, x.z, 1.0);
            if h.z <= 1e-9 {
                return None;
            }
            let (pu, pv) = (h.x / h.z, h.y / h.z);
            // d(pixel)/dX for each image axis.
            let row = |k: usize, val: f64| {
                DVec3::new(
                    (p[(k, 0)] - val * p[(2, 0)]) / h.z,
                    (p[(k, 1)] - val * p[(2, 1)]) / h.z,
                    (p[(k, 2)] - val * p[(2, 2)]) / h.z,
                )
            };
            for (g, r) in [(row(0, pu), pu - u.x), (row(1, pv), pv - u.y)] {
                // dX/domega = -[Rm]x, so d/domega (g . X) = Rm x g.
                let gw = rm.cross(g);
                let j = Vector6::new(gw.x, gw.y, gw.z, g.x, g.y, g.z);
                jtj += j * j.transpose();
                jtr += j * r;
            }
        }
    }
    Some((jtj, jtr))
}

/// Refines a pose of the model points by Gauss-Newton on the reprojection error in both
/// views (undistorted pixels). Triangulated corners are noisy mostly along depth, and a 5 cm
/// square's depth noise becomes a tilt that the face-centre lever (~0.2 m) magnifies; the
/// reprojection error weighs every pixel measurement alike instead, which is the maximum
/// likelihood estimate under pixel noise.
pub fn refine_pose(
    cameras: &[PinholeCamera; 2],
    model: &[DVec3; 4],
    pixels: &[[DVec2; 4]; 2],
    start: Pose,
    iterations: usize,
) -> Pose {
    let mut pose = start;
    for _ in 0..iterations {
        let Some((jtj, jtr)) = normal_equations(cameras, model, pixels, &pose) else {
            break;
        };
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else {
            break;
        };
        let omega = DVec3::new(step[0], step[1], step[2]);
        let delta = DVec3::new(step[3], step[4], step[5]);
        let angle = omega.length();
        if angle > 1e-15 {
            pose.rotation = DMat3::from_axis_angle(omega / angle, angle) * pose.rotation;
        }
        pose.origin += delta;
        if angle < 1e-10 && delta.length() < 1e-10 {
            break;
        }
    }
    pose
}

/// Standard deviation (m, root of the covariance trace) of a point fixed in the posed
/// frame (`local`, m), given the pose's J^T J and the pixel noise `sigma_px`: first-order
/// propagation of Cov(pose) = sigma² (J^T J)^-1 through `x = R local + t`. Infinite when
/// J^T J is singular. This is how well four corners a few tens of pixels apart can place a
/// point 0.2 m away: it grows with distance, and for a marker seen face-on, whose tilt the
/// images barely constrain.
pub fn point_sigma_m(jtj: &Matrix6<f64>, pose: &Pose, local: DVec3, sigma_px: f64) -> f64 {
    let Some(cov) = jtj.try_inverse() else {
        return f64::INFINITY;
    };
    let lever = pose.rotation * local;
    // dx/domega = -[lever]x, dx/ddelta = I.
    let a = nalgebra::Matrix3x6::new(
        0.0, lever.z, -lever.y, 1.0, 0.0, 0.0, //
        -lever.z, 0.0, lever.x, 0.0, 1.0, 0.0, //
        lever.y, -lever.x, 0.0, 0.0, 0.0, 1.0,
    );
    let var = (a * cov * a.transpose()).trace() * sigma_px * sigma_px;
    if var.is_finite() && var >= 0.0 {
        var.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Mean reprojection error of the model points at a pose over both views, px.
pub fn pose_reprojection_px(
    cameras: &[PinholeCamera; 2],
    model: &[DVec3; 4],
    pixels: &[[DVec2; 4]; 2],
    pose: &Pose,
) -> f64 {
    let mut sum = 0.0;
    for (cam, obs) in cameras.iter().zip(pixels) {
        for (m, u) in model.iter().zip(obs) {
            match cam.project_undistorted(pose.apply(*m)) {
                Some(q) => sum += (q - *u).length(),
                None => return f64::INFINITY,
            }
        }
    }
    sum / 8.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rectified, distortion-free 960x540 rig with a 65 mm baseline, its left camera at
    /// `r_base_left`, `t_base_left` (m) in the base frame.
    fn rectified_rig(
        r_base_left: DMat3,
        t_base_left: DVec3,
    ) -> myoflow_camera_model::StereoCalibration {
        let k = DMat3::from_cols(
            DVec3::new(840.0, 0.0, 0.0),
            DVec3::new(0.0, 840.0, 0.0),
            DVec3::new(480.0, 270.0, 1.0),
        );
        myoflow_camera_model::StereoCalibration {
            image_width: 960,
            image_height: 540,
            k1: k,
            d1: [0.0; 5],
            k2: k,
            d2: [0.0; 5],
            r: DMat3::IDENTITY,
            t: DVec3::new(-0.065, 0.0, 0.0),
            r_base_left,
            t_base_left,
        }
    }

    fn rig_cameras() -> [PinholeCamera; 2] {
        rectified_rig(
            DMat3::from_rotation_y(0.2) * DMat3::from_rotation_x(0.1),
            DVec3::new(0.1, 0.02, 1.5),
        )
        .cameras()
    }

    #[test]
    fn dlt_recovers_exact_points() {
        let cams = rig_cameras();
        let p = DVec3::new(0.3, -0.1, 2.3);
        let px = [
            cams[0].project_undistorted(p).unwrap(),
            cams[1].project_undistorted(p).unwrap(),
        ];
        let q = triangulate(
            [&cams[0].projection_matrix(), &cams[1].projection_matrix()],
            px,
        )
        .unwrap();
        assert!((p - q).length() < 1e-9, "{q:?}");
        assert!(reprojection_px(&cams, q, px) < 1e-6);
    }

    #[test]
    fn sampson_measures_vertical_disparity_on_a_rectified_rig() {
        let rig = rectified_rig(DMat3::IDENTITY, DVec3::ZERO);
        let f = rig.fundamental();
        let d = sampson_px(&f, DVec2::new(500.0, 300.0), DVec2::new(440.0, 303.0));
        assert!((d - 3.0 / 2f64.sqrt()).abs() < 1e-9, "{d}");
        assert!(sampson_px(&f, DVec2::new(500.0, 300.0), DVec2::new(410.0, 300.0)) < 1e-9);
    }

    #[test]
    fn rigid_fit_and_refinement_recover_a_pose() {
        let cams = rig_cameras();
        let h = 0.025;
        let model = [
            DVec3::new(-h, h, 0.0),
            DVec3::new(h, h, 0.0),
            DVec3::new(h, -h, 0.0),
            DVec3::new(-h, -h, 0.0),
        ];
        let truth = Pose {
            rotation: DMat3::from_rotation_z(0.3) * DMat3::from_rotation_x(2.8),
            origin: DVec3::new(0.25, 0.05, 2.2),
        };
        let measured = model.map(|m| truth.apply(m));
        let fit = fit_rigid(&model, &measured).unwrap();
        assert!((fit.origin - truth.origin).length() < 1e-12);
        assert!(
            (fit.rotation - truth.rotation)
                .abs()
                .to_cols_array()
                .iter()
                .all(|v| *v < 1e-9)
        );
        let pixels = [0, 1].map(|c| measured.map(|p| cams[c].project_undistorted(p).unwrap()));
        let start = Pose {
            rotation: DMat3::from_rotation_y(0.05) * truth.rotation,
            origin: truth.origin + DVec3::new(0.01, -0.005, 0.02),
        };
        let refined = refine_pose(&cams, &model, &pixels, start, 10);
        let err = pose_reprojection_px(&cams, &model, &pixels, &refined);
        assert!(err < 1e-6, "{err}");
        assert!((refined.origin - truth.origin).length() < 1e-9);
    }
}
