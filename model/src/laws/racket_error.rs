//! The racket's model error carried to the hit time: what the agonist modifier's Eq. (3)
//! needs when the cameras did not see the marker exactly at the hit.
//!
//! Vision sees the racket face at a frame's capture time; the kinematic model predicts
//! where the face should have been at that instant (the pose the converter commanded then).
//! Their difference, `e_k = observed_k - predicted(t_k)`, is the racket's model error at
//! that frame: the true tendon paths turning the joints other than planned. It changes
//! slowly along a swing (it follows the pose), so every frame in which the marker was seen
//! says something about it at the hit, the nearer frames more. The estimate here is a
//! weighted straight line `e(t) = a + b (t - t_hit)` through the frames' errors: Gaussian
//! weights in the time from the hit (width `sigma_s`), and a ridge on the slope `b`, so
//! that frames on one side of the hit only give a nearly constant error instead of an
//! extrapolated line. The racket at the hit is then the model's prediction plus `e(t)`,
//! evaluated along the predicted track for the closest approach to the shuttle.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::error::LawError;

/// How the racket's model error is fitted. `serde(default)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RacketErrorParams {
    /// Width of the Gaussian weight over a frame's time from the hit, s (> 0). Default
    /// 0.1 s: three frames at 30 fps either side count fully, frames half a second away
    /// hardly at all (the swing's pose, hence the error, has changed by then).
    pub sigma_s: f64,
    /// The slope is trusted as if the frames spread at least this far in time, s (> 0):
    /// the ridge on `b` is `weight sum * slope_span_s^2`. Default 0.05 s.
    pub slope_span_s: f64,
    /// Frames farther than this from the hit are not used, s (> 0). Default 0.5 s.
    pub window_s: f64,
}

impl Default for RacketErrorParams {
    fn default() -> Self {
        Self {
            sigma_s: 0.1,
            slope_span_s: 0.05,
            window_s: 0.5,
        }
    }
}

impl RacketErrorParams {
    pub fn validate(&self) -> Result<(), LawError> {
        for (param, v) in [
            ("sigma_s", self.sigma_s),
            ("slope_span_s", self.slope_span_s),
            ("window_s", self.window_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LawError::InvalidParameter {
                    item: "racket_error::RacketErrorParams",
                    param,
                    problem: format!("must be finite and > 0 s, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// The fitted error line, `e(t) = offset + slope (t - t_hit)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RacketErrorFit {
    /// The error at the hit time, m.
    pub offset_m: DVec3,
    /// Its change per second, m/s.
    pub slope_m_per_s: DVec3,
    /// Frames used.
    pub frames: usize,
    /// The used frame nearest the hit, s from it (negative: before).
    pub nearest_s: f64,
}

impl RacketErrorFit {
    /// The error `dt_s` seconds after the hit, m.
    pub fn at(&self, dt_s: f64) -> DVec3 {
        self.offset_m + self.slope_m_per_s * dt_s
    }
}

/// Fits [`RacketErrorFit`] to `(time from the hit s, observed - predicted m)` pairs; frames
/// outside `window_s` or not finite are skipped. `None` without a usable frame. Pure, no
/// allocation.
pub fn fit_racket_error(
    frames: impl IntoIterator<Item = (f64, DVec3)>,
    params: &RacketErrorParams,
) -> Result<Option<RacketErrorFit>, LawError> {
    params.validate()?;
    let (mut s0, mut s1, mut s2) = (0.0f64, 0.0f64, 0.0f64);
    let (mut y0, mut y1) = (DVec3::ZERO, DVec3::ZERO);
    let mut n = 0usize;
    let mut nearest = f64::INFINITY;
    for (t, e) in frames {
        if !(t.is_finite() && e.is_finite()) || t.abs() > params.window_s {
            continue;
        }
        let w = (-0.5 * (t / params.sigma_s).powi(2)).exp();
        s0 += w;
        s1 += w * t;
        s2 += w * t * t;
        y0 += e * w;
        y1 += e * (w * t);
        n += 1;
        if t.abs() < nearest.abs() {
            nearest = t;
        }
    }
    if n == 0 || s0 <= 0.0 {
        return Ok(None);
    }
    let ridge = s0 * params.slope_span_s * params.slope_span_s;
    // [s0 s1; s1 s2 + ridge] [a; b] = [y0; y1], per axis; positive definite (ridge > 0).
    let det = s0 * (s2 + ridge) - s1 * s1;
    if !(det.is_finite() && det > 0.0) {
        return Err(LawError::NotPositiveDefinite {
            item: "racket_error::fit_racket_error",
        });
    }
    let offset_m = (y0 * (s2 + ridge) - y1 * s1) / det;
    let slope_m_per_s = (y1 * s0 - y0 * s1) / det;
    Ok(Some(RacketErrorFit {
        offset_m,
        slope_m_per_s,
        frames: n,
        nearest_s: nearest,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> RacketErrorParams {
        RacketErrorParams::default()
    }

    #[test]
    fn a_constant_error_is_found_from_frames_on_one_side() {
        let e = DVec3::new(0.03, -0.02, 0.01);
        let frames = [-0.3, -0.25, -0.2].map(|t| (t, e));
        let f = fit_racket_error(frames, &p()).unwrap().unwrap();
        assert!((f.at(0.0) - e).length() < 1e-12, "{f:?}");
        assert!(f.slope_m_per_s.length() < 1e-9);
        assert_eq!(f.frames, 3);
        assert!((f.nearest_s + 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_line_through_frames_around_the_hit_is_interpolated() {
        let e = |t: f64| DVec3::new(0.01 + 0.1 * t, 0.0, -0.2 * t);
        let frames = [-0.066, -0.033, 0.0, 0.033, 0.066].map(|t| (t, e(t)));
        let f = fit_racket_error(frames, &p()).unwrap().unwrap();
        // Frames symmetric about the hit: the value at the hit is the line's, and the ridge
        // shrinks the slope by s2 / (s2 + s0 span^2), the weighted spread over itself plus
        // the span the slope is trusted at.
        assert!((f.at(0.0) - e(0.0)).length() < 1e-12, "{f:?}");
        let w = |t: f64| (-0.5 * (t / 0.1f64).powi(2)).exp();
        let ts = [-0.066, -0.033, 0.0, 0.033, 0.066];
        let s0: f64 = ts.iter().map(|&t| w(t)).sum();
        let s2: f64 = ts.iter().map(|&t| w(t) * t * t).sum();
        let shrink = s2 / (s2 + s0 * 0.05 * 0.05);
        assert!((f.slope_m_per_s.x - 0.1 * shrink).abs() < 1e-12, "{f:?}");
        assert!((f.slope_m_per_s.z + 0.2 * shrink).abs() < 1e-12, "{f:?}");
    }

    #[test]
    fn nearer_frames_weigh_more_and_far_ones_are_left_out() {
        let near = DVec3::new(0.02, 0.0, 0.0);
        let far = DVec3::new(-0.5, 0.0, 0.0);
        let frames = [(-0.05, near), (0.05, near), (-0.45, far), (0.9, far)];
        let f = fit_racket_error(frames, &p()).unwrap().unwrap();
        assert_eq!(f.frames, 3, "the frame 0.9 s away is outside the window");
        assert!((f.at(0.0).x - 0.02).abs() < 0.01, "{f:?}");
    }

    #[test]
    fn nothing_usable_is_none_and_bad_params_are_errors() {
        assert!(fit_racket_error([], &p()).unwrap().is_none());
        let nan = [(0.0, DVec3::NAN), (f64::NAN, DVec3::ZERO)];
        assert!(fit_racket_error(nan, &p()).unwrap().is_none());
        let bad = RacketErrorParams {
            sigma_s: 0.0,
            ..p()
        };
        assert!(fit_racket_error([], &bad).is_err());
    }
}
