//! Continuous racket-shuttle contact within one step. The racket moves 1-2 cm per millisecond
//! (and a caller may skip frames), so comparing positions at step ends would let the face tunnel
//! through the shuttle; instead both are interpolated across the step and the plane crossing
//! is solved for.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use super::face::RacketFace;

/// A counted racket-shuttle contact.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hit {
    /// Sim time of the contact, interpolated within the step, s.
    pub time_s: f64,
    /// Cork centre at contact, world, m.
    pub point_m: DVec3,
    /// Contact point in face coordinates (u along the long axis, v), m.
    pub face_uv_m: DVec2,
    /// Closing speed of shuttle and face along the face normal, m/s (>= 0).
    pub normal_speed_m_s: f64,
    /// Shuttle velocity just after the rebound, world, m/s.
    pub velocity_after_m_s: DVec3,
}

/// Where, within one step, the shuttle centre passes through the (infinite) face plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    /// Fraction of the step, 0..1.
    pub fraction: f64,
    /// Shuttle centre at the crossing, world, m.
    pub point_m: DVec3,
    /// Crossing point in face coordinates, m.
    pub face_uv_m: DVec2,
    /// Interpolated face pose at the crossing.
    pub face: RacketFace,
    /// Side of the face the shuttle came from: +1 (normal side) or -1.
    pub side: f64,
}

/// Tolerance on the signed distance at the refined crossing, m.
const ROOT_TOLERANCE_M: f64 = 1e-12;

/// Signed distance at fraction `s` with the face pose slerped and the shuttle lerped.
fn distance_at(face0: &RacketFace, face1: &RacketFace, p0: DVec3, p1: DVec3, s: f64) -> f64 {
    face0
        .interpolate(face1, s)
        .signed_distance_m(p0.lerp(p1, s))
}

/// Finds a sign change of the shuttle's signed distance between the previous pose
/// (`face0`, `p0_m`) and the current one (`face1`, `p1_m`), refined with the Illinois variant of
/// regula falsi. Starting exactly on the plane does not count (that touch was the previous
/// step's end); ending exactly on it does. Two crossings within one step cancel and are missed.
pub fn plane_crossing(
    face0: &RacketFace,
    face1: &RacketFace,
    p0_m: DVec3,
    p1_m: DVec3,
) -> Option<Crossing> {
    let (h0, h1) = (face0.signed_distance_m(p0_m), face1.signed_distance_m(p1_m));
    if !((h0 > 0.0 && h1 <= 0.0) || (h0 < 0.0 && h1 >= 0.0)) {
        return None;
    }
    let (mut a, mut fa, mut b, mut fb) = (0.0, h0, 1.0, h1);
    let mut s = 1.0;
    let mut kept_a_last = None;
    for _ in 0..60 {
        if fb.abs() <= ROOT_TOLERANCE_M {
            s = b;
            break;
        }
        s = b - fb * (b - a) / (fb - fa);
        let fs = distance_at(face0, face1, p0_m, p1_m, s);
        if fs.abs() <= ROOT_TOLERANCE_M || b - a <= f64::EPSILON {
            break;
        }
        if (fs > 0.0) == (fb > 0.0) {
            (b, fb) = (s, fs);
            if kept_a_last == Some(true) {
                fa *= 0.5;
            }
            kept_a_last = Some(true);
        } else {
            (a, fa) = (s, fs);
            if kept_a_last == Some(false) {
                fb *= 0.5;
            }
            kept_a_last = Some(false);
        }
    }
    let face = face0.interpolate(face1, s);
    let point_m = p0_m.lerp(p1_m, s);
    Some(Crossing {
        fraction: s,
        point_m,
        face_uv_m: face.face_coords_m(point_m),
        face,
        side: h0.signum(),
    })
}

/// Smallest distance from the shuttle centre to the face disc over the step, as
/// (fraction, distance m): 9 samples, then golden-section search around the best one.
pub fn closest_approach(
    face0: &RacketFace,
    face1: &RacketFace,
    p0_m: DVec3,
    p1_m: DVec3,
) -> (f64, f64) {
    let dist = |s: f64| {
        face0
            .interpolate(face1, s)
            .distance_to_disc_m(p0_m.lerp(p1_m, s))
    };
    const SAMPLES: usize = 8;
    let mut best = (0.0, dist(0.0));
    for i in 1..=SAMPLES {
        let s = i as f64 / SAMPLES as f64;
        let d = dist(s);
        if d < best.1 {
            best = (s, d);
        }
    }
    let step = 1.0 / SAMPLES as f64;
    let (mut lo, mut hi) = ((best.0 - step).max(0.0), (best.0 + step).min(1.0));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut d1, mut d2) = (dist(x1), dist(x2));
    for _ in 0..30 {
        if d1 < d2 {
            (hi, x2, d2) = (x2, x1, d1);
            x1 = hi - g * (hi - lo);
            d1 = dist(x1);
        } else {
            (lo, x1, d1) = (x1, x2, d2);
            x2 = lo + g * (hi - lo);
            d2 = dist(x2);
        }
    }
    for (s, d) in [(x1, d1), (x2, d2)] {
        if d < best.1 {
            best = (s, d);
        }
    }
    best
}

/// Shuttle velocity (world, m/s) after a frictionless rebound at `crossing`, and the closing
/// normal speed (m/s). The face velocity is that of the material face point under the contact,
/// from its positions at the step ends; the relative normal velocity is reversed and scaled by
/// `restitution`, always sending the shuttle back to the side it came from.
pub fn rebound(
    face0: &RacketFace,
    face1: &RacketFace,
    dt_s: f64,
    crossing: &Crossing,
    shuttle_velocity_m_s: DVec3,
    restitution: f64,
) -> (DVec3, f64) {
    let uv = crossing.face_uv_m;
    let v_face = (face1.point_at(uv) - face0.point_at(uv)) / dt_s;
    let n = crossing.face.normal();
    let v_rel = shuttle_velocity_m_s - v_face;
    let v_n = v_rel.dot(n);
    let v_out = v_face + (v_rel - v_n * n) + crossing.side * restitution * v_n.abs() * n;
    (v_out, v_n.abs())
}

#[cfg(test)]
mod tests {
    use super::super::facing_forward;
    use super::*;
    use glam::DQuat;

    const CORK: f64 = 0.013;
    const SHUTTLE: DVec3 = DVec3::new(0.55, -0.45, 1.20);

    /// Face moving +x from x0 to x1 with its centre offset from the shuttle by (dy, dz) in world.
    fn sweep(x0: f64, x1: f64, offset: DVec3) -> (RacketFace, RacketFace) {
        let c = SHUTTLE - offset;
        (
            facing_forward(DVec3::new(x0, c.y, c.z)),
            facing_forward(DVec3::new(x1, c.y, c.z)),
        )
    }

    fn hit_uv(f0: &RacketFace, f1: &RacketFace, p0: DVec3, p1: DVec3) -> Option<DVec2> {
        plane_crossing(f0, f1, p0, p1)
            .filter(|c| c.face.contains(c.face_uv_m, CORK))
            .map(|c| c.face_uv_m)
    }

    #[test]
    fn hit_at_the_centre() {
        let (f0, f1) = sweep(0.53, 0.56, DVec3::ZERO);
        let c = plane_crossing(&f0, &f1, SHUTTLE, SHUTTLE).expect("crossing");
        assert!((c.fraction - 2.0 / 3.0).abs() < 1e-9, "{}", c.fraction);
        assert!(c.face_uv_m.length() < 1e-12);
        assert!(c.face.contains(c.face_uv_m, CORK));
        assert_eq!(c.side, 1.0);
    }

    #[test]
    fn rim_inside_the_cork_margin_hits_and_just_outside_misses() {
        // Face long axis is world z: offset the shuttle upwards past the rim.
        let inside = DVec3::new(0.0, 0.0, 0.14 + 0.5 * CORK);
        let (f0, f1) = sweep(0.54, 0.56, inside);
        let uv = hit_uv(&f0, &f1, SHUTTLE, SHUTTLE).expect("hit near the rim");
        assert!((uv - DVec2::new(0.14 + 0.5 * CORK, 0.0)).length() < 1e-9);

        let outside = DVec3::new(0.0, 0.0, 0.14 + 1.5 * CORK);
        let (f0, f1) = sweep(0.54, 0.56, outside);
        assert!(
            plane_crossing(&f0, &f1, SHUTTLE, SHUTTLE).is_some(),
            "plane crossed"
        );
        assert_eq!(hit_uv(&f0, &f1, SHUTTLE, SHUTTLE), None);
        let (_, d) = closest_approach(&f0, &f1, SHUTTLE, SHUTTLE);
        assert!((d - 1.5 * CORK).abs() < 1e-9, "missed by {d}");
        // Short axis is world -y.
        let side = DVec3::new(0.0, -(0.11 + 1.5 * CORK), 0.0);
        let (f0, f1) = sweep(0.54, 0.56, side);
        assert_eq!(hit_uv(&f0, &f1, SHUTTLE, SHUTTLE), None);
    }

    #[test]
    fn parallel_motion_never_hits_and_reports_the_gap() {
        let f = facing_forward(DVec3::new(0.545, -0.45, 1.20));
        let (p0, p1) = (
            SHUTTLE + DVec3::new(0.0, 0.3, 0.0),
            SHUTTLE - DVec3::new(0.0, 0.3, 0.0),
        );
        assert!(plane_crossing(&f, &f, p0, p1).is_none());
        let (s, d) = closest_approach(&f, &f, p0, p1);
        assert!((d - 0.005).abs() < 1e-9 && s > 0.3 && s < 0.7, "{s} {d}");
    }

    #[test]
    fn ending_exactly_on_the_face_is_a_touch_and_starting_there_is_not() {
        let f = facing_forward(SHUTTLE);
        let p0 = SHUTTLE + DVec3::new(0.01, 0.02, 0.0);
        let p1 = SHUTTLE + DVec3::new(0.0, 0.02, 0.0);
        let c = plane_crossing(&f, &f, p0, p1).expect("touch");
        assert_eq!(c.fraction, 1.0);
        assert!((c.face_uv_m - DVec2::new(0.0, -0.02)).length() < 1e-12);
        assert!(plane_crossing(&f, &f, p1, p1 - DVec3::new(0.01, 0.0, 0.0)).is_none());
    }

    #[test]
    fn fast_sweep_of_30_cm_in_one_step_does_not_tunnel() {
        let offset = DVec3::new(0.0, 0.03, 0.05);
        let (f0, f1) = sweep(0.40, 0.70, offset);
        // The step ends alone say nothing: 15 cm in front, 15 cm behind.
        assert!(f0.distance_to_disc_m(SHUTTLE) > 0.14 && f1.distance_to_disc_m(SHUTTLE) > 0.14);
        let c = plane_crossing(&f0, &f1, SHUTTLE, SHUTTLE).expect("crossing");
        assert!((c.fraction - 0.5).abs() < 1e-9);
        // World +z is face u, world +y is face -v.
        assert!(
            (c.face_uv_m - DVec2::new(0.05, -0.03)).length() < 1e-9,
            "{}",
            c.face_uv_m
        );
        let (v, n) = rebound(&f0, &f1, 1e-3, &c, DVec3::ZERO, 0.8);
        assert!((n - 300.0).abs() < 1e-6);
        assert!((v - DVec3::new(540.0, 0.0, 0.0)).length() < 1e-6, "{v}");
    }

    #[test]
    fn rotating_fast_sweep_refines_the_crossing_on_the_slerped_pose() {
        let (mut f0, mut f1) = sweep(0.40, 0.70, DVec3::new(0.0, 0.02, -0.04));
        f0.orientation = DQuat::from_rotation_z(-0.4) * f0.orientation;
        f1.orientation = DQuat::from_rotation_z(0.3) * f1.orientation;
        let c = plane_crossing(&f0, &f1, SHUTTLE, SHUTTLE).expect("crossing");
        assert!(c.face.signed_distance_m(c.point_m).abs() < 1e-12);
        assert!(c.fraction > 0.3 && c.fraction < 0.7);
        assert!(c.face.contains(c.face_uv_m, 0.0), "{}", c.face_uv_m);
        assert!(closest_approach(&f0, &f1, SHUTTLE, SHUTTLE).1 < 1e-6);
    }

    #[test]
    fn rebound_keeps_tangential_velocity_and_returns_to_the_incoming_side() {
        // Face still, shuttle arriving from the back side (-x) at 5 m/s with 1 m/s sideways.
        let f = facing_forward(SHUTTLE);
        let v_in = DVec3::new(5.0, 1.0, 0.0);
        let c =
            plane_crossing(&f, &f, SHUTTLE - v_in * 1e-3, SHUTTLE + v_in * 1e-3).expect("crossing");
        assert_eq!(c.side, -1.0);
        let (v, n) = rebound(&f, &f, 2e-3, &c, v_in, 0.8);
        assert!((n - 5.0).abs() < 1e-12);
        assert!((v - DVec3::new(-4.0, 1.0, 0.0)).length() < 1e-12, "{v}");
    }
}
