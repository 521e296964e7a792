//! Where to look in the next frame: a constant-velocity prediction in image space and the
//! window around it, and the epipolar band where the other camera's detection must appear.
//!
//! Detection over a whole 960x540 image costs milliseconds; the racket and the shuttle cover
//! a few thousand pixels of it. Searching a window around where they are about to be, and
//! the whole image only when that fails, keeps a frame well under the camera period.

use glam::DVec2;
use opencv::core::Rect;

use myoflow_camera_model::PinholeCamera;

/// Depths sampled along each viewing ray when bounding an epipolar band; uniform in
/// inverse depth (i.e. in disparity), enough to follow a distorted epipolar curve.
const BAND_SAMPLES: usize = 8;

/// How an object was looked for in one image in the last frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Search {
    /// Not looked for (the frame was rejected before detection).
    #[default]
    NotRun,
    /// Found in the region of interest around the prediction.
    Window,
    /// Looked for along the epipolar band of where the other image saw it (over the
    /// configured depth range).
    Band,
    /// Looked for by the lost search (lost in both images): the whole image, downscaled
    /// (for the marker: where it changed since the last lost search of that image, and now
    /// and then one full-resolution tile).
    FullFrame,
}

/// An object's last two image positions in one camera, for predicting the next.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Track {
    last: Option<DVec2>,
    prev: Option<DVec2>,
}

impl Track {
    /// Records this frame's result (`None` = not found, which loses the track).
    pub fn update(&mut self, seen: Option<DVec2>) {
        self.prev = if seen.is_some() { self.last } else { None };
        self.last = seen;
    }

    /// Expected position in the next frame and the image motion per frame, px; `None` when
    /// lost.
    pub fn predict(&self) -> Option<(DVec2, DVec2)> {
        let last = self.last?;
        let velocity = self.prev.map_or(DVec2::ZERO, |p| last - p);
        Some((last + velocity, velocity))
    }
}

/// The integer pixel box `centre ± half` (half per axis, px) clipped to the image, or `None`
/// if it leaves less than `min_side` px on either axis.
pub fn window(centre: DVec2, half: DVec2, width: i32, height: i32, min_side: i32) -> Option<Rect> {
    let x0 = (centre.x - half.x).floor().max(0.0);
    let y0 = (centre.y - half.y).floor().max(0.0);
    let x1 = (centre.x + half.x).ceil().min(f64::from(width));
    let y1 = (centre.y + half.y).ceil().min(f64::from(height));
    if !(x1 - x0 >= f64::from(min_side) && y1 - y0 >= f64::from(min_side)) {
        return None;
    }
    Some(Rect::new(
        x0 as i32,
        y0 as i32,
        (x1 - x0) as i32,
        (y1 - y0) as i32,
    ))
}

/// The box in camera `to`'s image (raw pixels) where points seen at raw pixels `pts` in
/// camera `from` can appear when they lie between `depth_m.0` and `depth_m.1` from `from`,
/// grown by `margin` px and clipped to the image.
pub fn epipolar_band(
    from: &PinholeCamera,
    to: &PinholeCamera,
    pts: &[DVec2],
    depth_m: (f64, f64),
    margin: f64,
    width: i32,
    height: i32,
) -> Option<Rect> {
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    let (inv_near, inv_far) = (1.0 / depth_m.0, 1.0 / depth_m.1);
    for p in pts {
        let u = from.undistort_pixel(*p);
        for k in 0..BAND_SAMPLES {
            let a = k as f64 / (BAND_SAMPLES - 1) as f64;
            let z = 1.0 / (inv_near + a * (inv_far - inv_near));
            if let Some(q) = to.project_undistorted(from.point_at_depth(u, z)) {
                let q = to.distort_pixel(q);
                lo = lo.min(q);
                hi = hi.max(q);
            }
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let centre = (lo + hi) / 2.0;
    let half = (hi - lo) / 2.0 + DVec2::splat(margin);
    window(centre, half, width, height, 1)
}

/// Whether a window covers so much of the image that searching it saves nothing.
pub fn is_most_of(rect: Rect, width: i32, height: i32) -> bool {
    i64::from(rect.width) * i64::from(rect.height) * 2 > i64::from(width) * i64::from(height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_extrapolates_and_loses_on_a_miss() {
        let mut t = Track::default();
        assert!(t.predict().is_none());
        t.update(Some(DVec2::new(100.0, 50.0)));
        assert_eq!(t.predict(), Some((DVec2::new(100.0, 50.0), DVec2::ZERO)));
        t.update(Some(DVec2::new(110.0, 45.0)));
        assert_eq!(
            t.predict(),
            Some((DVec2::new(120.0, 40.0), DVec2::new(10.0, -5.0)))
        );
        t.update(None);
        assert!(t.predict().is_none());
        t.update(Some(DVec2::new(1.0, 2.0)));
        assert_eq!(t.predict(), Some((DVec2::new(1.0, 2.0), DVec2::ZERO)));
    }

    #[test]
    fn windows_clip_to_the_image() {
        let r = window(DVec2::new(5.0, 530.0), DVec2::splat(60.0), 960, 540, 8).unwrap();
        assert_eq!((r.x, r.y, r.x + r.width, r.y + r.height), (0, 470, 65, 540));
        assert!(window(DVec2::new(-100.0, 10.0), DVec2::splat(60.0), 960, 540, 8).is_none());
        assert!(!is_most_of(r, 960, 540));
        assert!(is_most_of(Rect::new(0, 0, 800, 400), 960, 540));
    }
}
