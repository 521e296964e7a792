//! The shuttle's cork in one image: an HSV colour threshold (the cork is a saturated orange
//! that nothing else in the scene shares) and the centroid of the thresholded pixels.
//!
//! Near the prediction the centroid comes straight from the window's moments; when lost,
//! the whole image is thresholded and the largest connected blob wins, so that a stray
//! orange pixel elsewhere cannot drag the centroid.

use glam::DVec2;
use opencv::core::{self, Mat, Rect, Scalar, VecN};
use opencv::imgproc;
use opencv::prelude::*;

use crate::search::{Search, Track, is_most_of, window};

/// Smallest window side worth searching, px.
const MIN_WINDOW_PX: i32 = 8;

/// Colour and size thresholds of the cork.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorkThresholds {
    /// Lower HSV bound (OpenCV 8-bit ranges: H 0..180, S and V 0..255).
    pub lower: [f64; 3],
    /// Upper HSV bound.
    pub upper: [f64; 3],
    /// Fewest pixels a cork may cover, px².
    pub min_area_px: f64,
}

pub struct ShuttleDetector {
    thresholds: CorkThresholds,
    lower: VecN<f64, 4>,
    upper: VecN<f64, 4>,
    half_window_px: f64,
    width: i32,
    height: i32,
    hsv: [Mat; 2],
    mask: [Mat; 2],
    labels: Mat,
    stats: Mat,
    centroids: Mat,
    tracks: [Track; 2],
    radius_px: [f64; 2],
}

impl ShuttleDetector {
    pub fn new(
        thresholds: CorkThresholds,
        half_window_px: f64,
        width: i32,
        height: i32,
    ) -> opencv::Result<Self> {
        let img = |t| Mat::new_rows_cols_with_default(height, width, t, Scalar::all(0.0));
        let v = |c: [f64; 3]| VecN::from([c[0], c[1], c[2], 0.0]);
        Ok(Self {
            thresholds,
            lower: v(thresholds.lower),
            upper: v(thresholds.upper),
            half_window_px,
            width,
            height,
            hsv: [img(core::CV_8UC3)?, img(core::CV_8UC3)?],
            mask: [img(core::CV_8UC1)?, img(core::CV_8UC1)?],
            labels: img(core::CV_32SC1)?,
            // Grown by OpenCV to the number of blobs; a lost shuttle is the rare path.
            stats: Mat::default(),
            centroids: Mat::default(),
            tracks: [Track::default(); 2],
            radius_px: [0.0; 2],
        })
    }

    pub fn reset(&mut self) {
        self.tracks = [Track::default(); 2];
    }

    /// The cork centre in camera `cam`'s BGR image (raw pixels) and how it was searched.
    pub fn detect(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
    ) -> opencv::Result<(Option<DVec2>, Search)> {
        let mut found = None;
        let mut search = Search::FullFrame;
        if let Some((centre, velocity)) = self.tracks[cam].predict() {
            let half =
                DVec2::splat(self.half_window_px.max(2.5 * self.radius_px[cam])) + velocity.abs();
            found = self.in_window(cam, bgr, centre, half)?;
            if found.is_some() {
                search = Search::Window;
            }
        }
        if found.is_none() {
            found = self.in_full_frame(cam, bgr)?;
        }
        match found {
            Some((c, area)) => {
                self.radius_px[cam] = (area / std::f64::consts::PI).sqrt();
                self.tracks[cam].update(Some(c));
            }
            None => self.tracks[cam].update(None),
        }
        Ok((found.map(|f| f.0), search))
    }

    /// Thresholds `rect` of the image into the preallocated HSV and mask images.
    fn threshold(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        rect: Rect,
    ) -> opencv::Result<()> {
        let src = Mat::roi(bgr, rect)?;
        let mut hsv = Mat::roi_mut(&mut self.hsv[cam], rect)?;
        imgproc::cvt_color(&src, &mut hsv, imgproc::COLOR_BGR2HSV, 0)?;
        let mut mask = Mat::roi_mut(&mut self.mask[cam], rect)?;
        core::in_range(&hsv, &self.lower, &self.upper, &mut mask)
    }

    /// Centroid and area (px²) of the cork in a window around `centre`, re-centred once if
    /// the blob reaches the window's edge (a fast shuttle ahead of its prediction).
    fn in_window(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        mut centre: DVec2,
        half: DVec2,
    ) -> opencv::Result<Option<(DVec2, f64)>> {
        for attempt in 0..2 {
            let Some(rect) = window(centre, half, self.width, self.height, MIN_WINDOW_PX) else {
                return Ok(None);
            };
            if is_most_of(rect, self.width, self.height) {
                return Ok(None);
            }
            self.threshold(cam, bgr, rect)?;
            let mask = Mat::roi(&self.mask[cam], rect)?;
            let m = imgproc::moments(&mask, true)?;
            if m.m00 < self.thresholds.min_area_px {
                return Ok(None);
            }
            let c = DVec2::new(m.m10 / m.m00, m.m01 / m.m00)
                + DVec2::new(f64::from(rect.x), f64::from(rect.y));
            let reach = (m.m00 / std::f64::consts::PI).sqrt() * 1.2 + 2.0;
            let cut = |lo: f64, hi: f64, v: f64, image: i32| {
                (v - reach < lo && lo > 0.0) || (v + reach > hi && hi < f64::from(image))
            };
            let (x0, y0) = (f64::from(rect.x), f64::from(rect.y));
            let (x1, y1) = (x0 + f64::from(rect.width), y0 + f64::from(rect.height));
            if attempt == 0 && (cut(x0, x1, c.x, self.width) || cut(y0, y1, c.y, self.height)) {
                centre = c;
                continue;
            }
            return Ok(Some((c, m.m00)));
        }
        Ok(None)
    }

    /// The largest cork-coloured blob in the whole image.
    fn in_full_frame(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
    ) -> opencv::Result<Option<(DVec2, f64)>> {
        self.threshold(cam, bgr, Rect::new(0, 0, self.width, self.height))?;
        let n = imgproc::connected_components_with_stats(
            &self.mask[cam],
            &mut self.labels,
            &mut self.stats,
            &mut self.centroids,
            8,
            core::CV_32S,
        )?;
        let mut best: Option<(i32, i32)> = None;
        for label in 1..n {
            let area = *self.stats.at_2d::<i32>(label, imgproc::CC_STAT_AREA)?;
            if best.is_none_or(|(_, a)| area > a) {
                best = Some((label, area));
            }
        }
        let Some((label, area)) = best else {
            return Ok(None);
        };
        if f64::from(area) < self.thresholds.min_area_px {
            return Ok(None);
        }
        let cx = *self.centroids.at_2d::<f64>(label, 0)?;
        let cy = *self.centroids.at_2d::<f64>(label, 1)?;
        Ok(Some((DVec2::new(cx, cy), f64::from(area))))
    }
}
