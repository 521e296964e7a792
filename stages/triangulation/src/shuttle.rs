//! The shuttle's cork in one image: an HSV colour threshold (the cork is a saturated orange
//! that nothing else in the scene shares) and the centroid of the thresholded pixels.
//!
//! Near the prediction the centroid comes straight from the window's moments. An image that
//! lost it while the other has it searches the epipolar band of the other's cork; lost in
//! both, one image per frame (alternating) is thresholded whole, downscaled, and the largest
//! connected blob wins (so that a stray orange pixel elsewhere cannot drag the centroid),
//! then its centroid is taken again in a full-resolution window.

use glam::DVec2;
use opencv::core::{self, Mat, Rect, Scalar, VecN};
use opencv::imgproc;
use opencv::prelude::*;

use crate::search::{Search, Track, epipolar_band, is_most_of, window};
use myoflow_camera_model::PinholeCamera;

/// Smallest window side worth searching, px.
const MIN_WINDOW_PX: i32 = 8;
/// Fewest pixels the smallest cork may cover in the downscaled whole-image search, px²:
/// what bounds the downscaling (see [`full_frame_scale`]).
const MIN_SMALL_AREA_PX: f64 = 3.0;
/// Largest downscaling of the whole-image search.
const MAX_FULL_FRAME_SCALE: i32 = 4;

/// How much a whole image can be shrunk for the lost-cork search: the smallest cork the
/// thresholds accept (`min_area_px`, px²) must still cover [`MIN_SMALL_AREA_PX`] once
/// shrunk (area falls with the square of the scale). 1 = full resolution.
pub fn full_frame_scale(min_area_px: f64) -> i32 {
    let s = (min_area_px / MIN_SMALL_AREA_PX).sqrt().floor();
    if s.is_finite() {
        (s as i32).clamp(1, MAX_FULL_FRAME_SCALE)
    } else {
        1
    }
}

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
    blobs: Blobs,
    tracks: [Track; 2],
    radius_px: [f64; 2],
    /// Downscaling of the whole-image search (1 = none) and its preallocated images.
    scale: i32,
    small_bgr: Mat,
    small_hsv: Mat,
    small_mask: Mat,
    /// Which image the next whole-image search (lost in both) looks at.
    next_full_frame: usize,
    ever_found: bool,
    reacquisitions: u64,
}

impl ShuttleDetector {
    pub fn new(
        thresholds: CorkThresholds,
        half_window_px: f64,
        width: i32,
        height: i32,
    ) -> opencv::Result<Self> {
        let img = |t| Mat::new_rows_cols_with_default(height, width, t, Scalar::all(0.0));
        let scale = full_frame_scale(thresholds.min_area_px);
        let small =
            |t| Mat::new_rows_cols_with_default(height / scale, width / scale, t, Scalar::all(0.0));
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
            blobs: Blobs {
                labels: img(core::CV_32SC1)?,
                stats: Mat::default(),
                centroids: Mat::default(),
            },
            tracks: [Track::default(); 2],
            radius_px: [0.0; 2],
            scale,
            small_bgr: small(core::CV_8UC3)?,
            small_hsv: small(core::CV_8UC3)?,
            small_mask: small(core::CV_8UC1)?,
            next_full_frame: 0,
            ever_found: false,
            reacquisitions: 0,
        })
    }

    /// Forgets the tracks: the next frame searches whole images.
    pub fn reset(&mut self) {
        self.tracks = [Track::default(); 2];
        self.next_full_frame = 0;
    }

    /// Finds from lost in both images after the first find, since start-up.
    pub fn reacquisitions(&self) -> u64 {
        self.reacquisitions
    }

    /// The whole-image search's downscaling (1 = none).
    pub fn scale(&self) -> i32 {
        self.scale
    }

    /// The cork centre in both BGR images (raw pixels) and how each was searched: windows
    /// around the predictions, then the epipolar band of the other image's cork (over
    /// `depth_m`, m), the whole of one image (alternating) only when lost in both, and the
    /// other image along its band if that found it.
    pub fn detect_pair(
        &mut self,
        images: [&impl MatTraitConst; 2],
        cameras: &[PinholeCamera; 2],
        depth_m: (f64, f64),
    ) -> opencv::Result<[(Option<DVec2>, Search); 2]> {
        let mut found: [Option<(DVec2, f64)>; 2] = [None, None];
        let mut search = [Search::NotRun; 2];
        let was_lost = self.tracks.iter().all(|t| t.predict().is_none());
        for cam in 0..2 {
            if let Some((centre, velocity)) = self.tracks[cam].predict() {
                search[cam] = Search::Window;
                found[cam] = self.in_window(cam, images[cam], centre, self.half(cam, velocity))?;
            }
        }
        if found[0].is_none() && found[1].is_none() {
            let cam = self.next_full_frame;
            self.next_full_frame = 1 - cam;
            search[cam] = Search::FullFrame;
            found[cam] = self.in_full_frame(cam, images[cam])?;
        }
        for cam in 0..2 {
            let other = 1 - cam;
            let (None, Some((seen, area))) = (found[cam], found[other]) else {
                continue;
            };
            let radius = (area / std::f64::consts::PI).sqrt();
            if let Some(rect) = epipolar_band(
                &cameras[other],
                &cameras[cam],
                &[seen],
                depth_m,
                2.5 * radius + f64::from(MIN_WINDOW_PX),
                self.width,
                self.height,
            ) {
                search[cam] = Search::Band;
                found[cam] = self.in_band(cam, images[cam], rect)?;
            }
        }
        for (cam, f) in found.iter().enumerate() {
            match f {
                Some((c, area)) => {
                    self.radius_px[cam] = (area / std::f64::consts::PI).sqrt();
                    self.tracks[cam].update(Some(*c));
                }
                None => self.tracks[cam].update(None),
            }
        }
        if found.iter().any(Option::is_some) {
            if was_lost && self.ever_found {
                self.reacquisitions += 1;
            }
            self.ever_found = true;
        }
        Ok([
            (found[0].map(|f| f.0), search[0]),
            (found[1].map(|f| f.0), search[1]),
        ])
    }

    /// Half size of the window around camera `cam`'s predicted cork: the configured
    /// minimum or 2.5 radii, whichever is larger, plus the frame's motion.
    fn half(&self, cam: usize, velocity: DVec2) -> DVec2 {
        DVec2::splat(self.half_window_px.max(2.5 * self.radius_px[cam])) + velocity.abs()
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

    /// The largest cork-coloured blob in the band `rect` of the image (full resolution).
    fn in_band(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        rect: Rect,
    ) -> opencv::Result<Option<(DVec2, f64)>> {
        self.threshold(cam, bgr, rect)?;
        let mask = Mat::roi(&self.mask[cam], rect)?;
        let offset = DVec2::new(f64::from(rect.x), f64::from(rect.y));
        let min_area = self.thresholds.min_area_px;
        Ok(self
            .blobs
            .largest(&mask, min_area)?
            .map(|(c, area)| (c + offset, area)))
    }

    /// The largest cork-coloured blob in the whole image: found in the image shrunk by
    /// `scale`, then its centroid and area taken again in a full-resolution window around
    /// it (so that the result is as exact as a tracked one).
    fn in_full_frame(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
    ) -> opencv::Result<Option<(DVec2, f64)>> {
        if self.scale == 1 {
            return self.in_band(cam, bgr, Rect::new(0, 0, self.width, self.height));
        }
        let size = self.small_bgr.size()?;
        let src = Mat::roi(bgr, Rect::new(0, 0, self.width, self.height))?;
        imgproc::resize(
            &src,
            &mut self.small_bgr,
            size,
            0.0,
            0.0,
            imgproc::INTER_AREA,
        )?;
        imgproc::cvt_color(
            &self.small_bgr,
            &mut self.small_hsv,
            imgproc::COLOR_BGR2HSV,
            0,
        )?;
        core::in_range(
            &self.small_hsv,
            &self.lower,
            &self.upper,
            &mut self.small_mask,
        )?;
        let s = f64::from(self.scale);
        let blob = self
            .blobs
            .largest(&self.small_mask, self.thresholds.min_area_px / (s * s))?;
        let Some((c, area)) = blob else {
            return Ok(None);
        };
        // A small pixel's centre is the middle of the block it averages.
        let centre = (c + 0.5) * s - 0.5;
        let radius = (area / std::f64::consts::PI).sqrt() * s;
        let half = DVec2::splat(self.half_window_px.max(2.5 * radius) + s);
        self.in_window(cam, bgr, centre, half)
    }
}

/// Label images and statistics of the connected-components pass, reused across frames.
struct Blobs {
    /// Full-size labels; a smaller mask is labelled into its top-left corner (an OpenCV
    /// `create` of the same size on a view of it is free, a new size would reallocate).
    labels: Mat,
    /// Grown by OpenCV to the number of blobs; a lost shuttle is the rare path.
    stats: Mat,
    centroids: Mat,
}

impl Blobs {
    /// Centroid and area (px², in `mask`'s pixels) of the largest blob of `mask` if it
    /// covers `min_area` px².
    fn largest(
        &mut self,
        mask: &(impl MatTraitConst + core::ToInputArray),
        min_area: f64,
    ) -> opencv::Result<Option<(DVec2, f64)>> {
        let size = mask.size()?;
        let mut labels = Mat::roi_mut(&mut self.labels, Rect::new(0, 0, size.width, size.height))?;
        let n = imgproc::connected_components_with_stats(
            mask,
            &mut labels,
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
        if f64::from(area) < min_area {
            return Ok(None);
        }
        let cx = *self.centroids.at_2d::<f64>(label, 0)?;
        let cy = *self.centroids.at_2d::<f64>(label, 1)?;
        Ok(Some((DVec2::new(cx, cy), f64::from(area))))
    }
}
