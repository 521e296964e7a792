//! Racket face: the strung area as a planar ellipse with a pose in the world.

use glam::{DQuat, DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Half of the largest legal strung area (Law 4: 280 x 220 mm), m.
pub const DEFAULT_SEMI_AXES_M: DVec2 = DVec2::new(0.14, 0.11);

/// Pose and size of the strung area. Face frame: z = normal, x = long axis of the head.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RacketFace {
    /// Centre of the strung ellipse, world, m.
    pub centre_m: DVec3,
    /// Unit quaternion face -> world.
    pub orientation: DQuat,
    /// Semi-axes along face x and face y, m; both must be positive.
    pub semi_axes_m: DVec2,
}

impl Default for RacketFace {
    fn default() -> Self {
        Self::new(DVec3::ZERO, DQuat::IDENTITY)
    }
}

impl RacketFace {
    /// A face of the default (largest legal) size.
    pub fn new(centre_m: DVec3, orientation: DQuat) -> Self {
        Self {
            centre_m,
            orientation,
            semi_axes_m: DEFAULT_SEMI_AXES_M,
        }
    }

    /// Face normal (face z), world, unit.
    pub fn normal(&self) -> DVec3 {
        self.orientation * DVec3::Z
    }

    /// Distance of `p_m` (world, m) from the face plane, positive on the normal's side, m.
    pub fn signed_distance_m(&self, p_m: DVec3) -> f64 {
        (p_m - self.centre_m).dot(self.normal())
    }

    /// Coordinates (u along face x, v along face y) of the projection of `p_m` onto the plane, m.
    pub fn face_coords_m(&self, p_m: DVec3) -> DVec2 {
        (self.orientation.conjugate() * (p_m - self.centre_m)).truncate()
    }

    /// World point (m) at face coordinates `uv_m` (m) in the plane.
    pub fn point_at(&self, uv_m: DVec2) -> DVec3 {
        self.centre_m + self.orientation * uv_m.extend(0.0)
    }

    /// Whether `uv_m` lies in the ellipse with both semi-axes enlarged by `margin_m` (m).
    pub fn contains(&self, uv_m: DVec2, margin_m: f64) -> bool {
        (uv_m / (self.semi_axes_m + DVec2::splat(margin_m))).length_squared() <= 1.0
    }

    /// In-plane distance from `uv_m` to the filled ellipse, m (0 inside). Approximation: measured
    /// along the ray from the centre, so it is exact on the axes and never too small; for the
    /// 0.14 x 0.11 m face it is at most ~3 % too large (the ray and the boundary normal differ
    /// by at most atan((a^2 - b^2) / 2ab) = 13.7 deg), which is fine for "missed by X m".
    pub fn in_plane_distance_m(&self, uv_m: DVec2) -> f64 {
        let rho = (uv_m / self.semi_axes_m).length();
        if rho <= 1.0 {
            0.0
        } else {
            uv_m.length() * (1.0 - 1.0 / rho)
        }
    }

    /// Distance from `p_m` (world, m) to the face disc (the filled ellipse in its plane), m; see
    /// [`Self::in_plane_distance_m`] for the approximation.
    pub fn distance_to_disc_m(&self, p_m: DVec3) -> f64 {
        let h = self.signed_distance_m(p_m);
        h.hypot(self.in_plane_distance_m(self.face_coords_m(p_m)))
    }

    /// Pose at fraction `s` (0..1) of the way to `other`: lerp centre, slerp rotation (shortest
    /// arc). The size is taken from `self`.
    pub fn interpolate(&self, other: &RacketFace, s: f64) -> RacketFace {
        RacketFace {
            centre_m: self.centre_m.lerp(other.centre_m, s),
            orientation: self.orientation.slerp(other.orientation, s),
            semi_axes_m: self.semi_axes_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::facing_forward;
    use super::*;

    #[test]
    fn signed_distance_and_face_coords() {
        let f = facing_forward(DVec3::new(0.5, -0.4, 1.2));
        let p = DVec3::new(0.53, -0.45, 1.3);
        assert!((f.signed_distance_m(p) - 0.03).abs() < 1e-12);
        let uv = f.face_coords_m(p);
        assert!((uv - DVec2::new(0.1, 0.05)).length() < 1e-12, "{uv}");
        assert!((f.point_at(uv) - DVec3::new(0.5, -0.45, 1.3)).length() < 1e-12);
        assert!(f.signed_distance_m(DVec3::new(0.4, 0.0, 0.0)) < 0.0);
    }

    #[test]
    fn contains_uses_the_enlarged_ellipse() {
        let f = RacketFace::default();
        assert!(f.contains(DVec2::new(0.0, 0.0), 0.0));
        assert!(!f.contains(DVec2::new(0.145, 0.0), 0.0));
        assert!(f.contains(DVec2::new(0.145, 0.0), 0.013));
        assert!(!f.contains(DVec2::new(0.0, 0.125), 0.013));
        assert!(
            !f.contains(DVec2::new(0.11, 0.08), 0.0),
            "corner of the bounding box"
        );
    }

    #[test]
    fn disc_distance_is_an_upper_bound_within_3_percent() {
        let f = RacketFace::default();
        let (a, b) = (f.semi_axes_m.x, f.semi_axes_m.y);
        let boundary: Vec<DVec2> = (0..20_000)
            .map(|i| {
                let t = i as f64 * std::f64::consts::TAU / 20_000.0;
                DVec2::new(a * t.cos(), b * t.sin())
            })
            .collect();
        let mut worst: f64 = 1.0;
        for i in 0..40 {
            for r in [1.01, 1.1, 1.5, 3.0] {
                let t = i as f64 * std::f64::consts::TAU / 40.0 + 0.01;
                let uv = DVec2::new(a * r * t.cos(), b * r * t.sin());
                let exact = boundary
                    .iter()
                    .map(|q| (uv - *q).length())
                    .fold(f64::INFINITY, f64::min);
                let approx = f.in_plane_distance_m(uv);
                assert!(approx >= exact - 1e-5, "{uv}: {approx} < {exact}");
                worst = worst.max(approx / exact);
            }
        }
        assert!(worst < 1.03, "worst ratio {worst}");
        assert_eq!(f.in_plane_distance_m(DVec2::new(0.1, 0.0)), 0.0);
        assert!((f.in_plane_distance_m(DVec2::new(0.2, 0.0)) - 0.06).abs() < 1e-12);
        let above = f.distance_to_disc_m(DVec3::new(0.0, 0.17, 0.08));
        assert!((above - 0.1).abs() < 1e-12);
    }

    #[test]
    fn interpolation_takes_the_short_arc() {
        let a = RacketFace::new(DVec3::ZERO, DQuat::from_rotation_z(0.2));
        let b = RacketFace::new(DVec3::new(0.3, 0.0, 0.0), -DQuat::from_rotation_z(0.6));
        let m = a.interpolate(&b, 0.5);
        assert!((m.centre_m - DVec3::new(0.15, 0.0, 0.0)).length() < 1e-12);
        assert!(m.orientation.angle_between(DQuat::from_rotation_z(0.4)) < 1e-9);
    }
}
