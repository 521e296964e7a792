//! The racket's ArUco marker in both images: OpenCV's detector (4.6 contrib) for the
//! candidates and the id, then sub-pixel corners by `cornerSubPix` with a window scaled to
//! the marker (see `refine_corners`), and the sharpness of its edges as a motion-blur gauge.
//! Searched in a window around the prediction first, then along the epipolar band of the
//! other image, the whole image only when lost in both.

use glam::DVec2;
use opencv::core::{self, Mat, Point2f, Ptr, Rect, Scalar, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

use crate::search::{Search, Track, epipolar_band, is_most_of, window};
use myoflow_camera_model::PinholeCamera;

/// Sub-pixel refinement stops when a corner moves less than this, px (OpenCV's default of
/// 0.1 px would leave most of the accuracy the triangulation needs on the table).
const CORNER_MIN_ACCURACY_PX: f64 = 0.01;
/// Iterations of the sub-pixel refinement (OpenCV's default is 30).
const CORNER_MAX_ITERATIONS: i32 = 50;
/// Corner refinement half-window as a fraction of the marker's bit size (OpenCV 4.7's
/// `relativeCornerRefinmentWinSize`).
const RELATIVE_CORNER_WINDOW: f64 = 0.3;
/// Largest half-size of the corner refinement window, px (OpenCV's default).
const MAX_CORNER_WINDOW_PX: i32 = 5;
/// Smallest window side worth searching, px: a marker the detector can decode is larger.
const MIN_WINDOW_PX: i32 = 24;

/// The marker as found in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    /// Corners, raw pixels, OpenCV's order.
    pub corners: [DVec2; 4],
    /// Widest of its outer edges, px (see `edge_width_px`).
    pub edge_width_px: f64,
}

/// Detector state for both cameras; the grey images are preallocated full-size so that a
/// window converts into a view of them without allocating.
pub struct MarkerDetector {
    dictionary: Ptr<aruco::Dictionary>,
    params: Ptr<aruco::DetectorParameters>,
    id: i32,
    margin_px: f64,
    width: i32,
    height: i32,
    grey: [Mat; 2],
    corners: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    tracks: [Track; 2],
    side_px: [f64; 2],
    /// Which image the next full-frame search (lost in both) looks at.
    next_full_frame: usize,
    /// The chosen quad being refined.
    quad: Vector<Point2f>,
    /// Data bits per marker side (4 for DICT_4X4_*), without the one-bit black border.
    marker_bits: i32,
}

impl MarkerDetector {
    pub fn new(
        dictionary: i32,
        id: i32,
        margin_px: f64,
        width: i32,
        height: i32,
    ) -> opencv::Result<Self> {
        let dictionary = aruco::get_predefined_dictionary_i32(dictionary)?;
        let mut params = aruco::DetectorParameters::create()?;
        // Sub-pixel refinement is done here (see `refine_corners`), on the chosen marker only.
        params.set_corner_refinement_method(aruco::CORNER_REFINE_NONE);
        let marker_bits = dictionary.marker_size();
        let grey =
            || Mat::new_rows_cols_with_default(height, width, core::CV_8UC1, Scalar::all(0.0));
        Ok(Self {
            dictionary,
            params,
            id,
            margin_px,
            width,
            height,
            grey: [grey()?, grey()?],
            corners: Vector::with_capacity(8),
            ids: Vector::with_capacity(8),
            tracks: [Track::default(); 2],
            side_px: [0.0; 2],
            next_full_frame: 0,
            quad: Vector::with_capacity(4),
            marker_bits,
        })
    }

    /// Forgets the tracks: the next frame searches whole images.
    pub fn reset(&mut self) {
        self.tracks = [Track::default(); 2];
    }

    /// The configured marker's corners in both BGR images (raw pixels, OpenCV's corner
    /// order), and how each image was searched.
    ///
    /// Each image with a track is searched in a window around the prediction. An image
    /// without a result is then searched along the epipolar band of the other image's
    /// corners. Lost in both, one whole image is searched per frame (alternating), and the
    /// other along its band if that found it: a full-frame search is the expensive case, and
    /// one per frame halves the cost of the frames where the marker faces away.
    pub fn detect_pair(
        &mut self,
        images: [&impl MatTraitConst; 2],
        cameras: &[PinholeCamera; 2],
        depth_m: (f64, f64),
    ) -> opencv::Result<[(Option<Found>, Search); 2]> {
        let mut found: [Option<Found>; 2] = [None, None];
        let mut search = [Search::NotRun; 2];
        for cam in 0..2 {
            let Some((centre, velocity)) = self.tracks[cam].predict() else {
                continue;
            };
            // The marker's half-diagonal, its expected motion and a margin for acceleration.
            let half = DVec2::splat(self.side_px[cam] * 0.75 + self.margin_px) + velocity.abs();
            if let Some(rect) = window(centre, half, self.width, self.height, MIN_WINDOW_PX)
                && !is_most_of(rect, self.width, self.height)
            {
                search[cam] = Search::Window;
                found[cam] = self.detect_in(cam, images[cam], rect, Some(centre))?;
            }
        }
        if found[0].is_none() && found[1].is_none() {
            let cam = self.next_full_frame;
            self.next_full_frame = 1 - cam;
            let full = Rect::new(0, 0, self.width, self.height);
            let near = self.tracks[cam].predict().map(|p| p.0);
            search[cam] = Search::FullFrame;
            found[cam] = self.detect_in(cam, images[cam], full, near)?;
        }
        for cam in 0..2 {
            let other = 1 - cam;
            let (None, Some(seen)) = (found[cam], found[other]) else {
                continue;
            };
            let side = mean_side_px(&seen.corners).max(MIN_WINDOW_PX as f64);
            if let Some(rect) = epipolar_band(
                &cameras[other],
                &cameras[cam],
                &seen.corners,
                depth_m,
                side + self.margin_px,
                self.width,
                self.height,
            ) {
                search[cam] = Search::Band;
                let near = self.tracks[cam].predict().map(|p| p.0);
                found[cam] = self.detect_in(cam, images[cam], rect, near)?;
            }
        }
        for (cam, result) in found.iter().enumerate() {
            match result {
                Some(f) => {
                    let c = &f.corners;
                    self.side_px[cam] = mean_side_px(c);
                    self.tracks[cam].update(Some((c[0] + c[1] + c[2] + c[3]) / 4.0));
                }
                None => self.tracks[cam].update(None),
            }
        }
        Ok([(found[0], search[0]), (found[1], search[1])])
    }

    fn detect_in(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        rect: Rect,
        near: Option<DVec2>,
    ) -> opencv::Result<Option<Found>> {
        let src = Mat::roi(bgr, rect)?;
        {
            let mut grey = Mat::roi_mut(&mut self.grey[cam], rect)?;
            imgproc::cvt_color(&src, &mut grey, imgproc::COLOR_BGR2GRAY, 0)?;
        }
        let grey = Mat::roi(&self.grey[cam], rect)?;
        aruco::detect_markers(
            &grey,
            &self.dictionary,
            &mut self.corners,
            &mut self.ids,
            &self.params,
            &mut core::no_array(),
        )?;
        let offset = DVec2::new(f64::from(rect.x), f64::from(rect.y));
        let mut best: Option<(usize, f64)> = None;
        for (k, id) in self.ids.iter().enumerate() {
            if id != self.id {
                continue;
            }
            let quad = self.corners.get(k)?;
            if quad.len() != 4 {
                continue;
            }
            let c = quad_px(&quad, offset);
            // Two copies of the id (a reflection, a second racket): take the one nearest the
            // prediction, else the largest.
            let centre = (c[0] + c[1] + c[2] + c[3]) / 4.0;
            let score = match near {
                Some(n) => (centre - n).length(),
                None => -(c[2] - c[0]).length(),
            };
            if best.is_none_or(|(_, s)| score < s) {
                best = Some((k, score));
            }
        }
        let Some((k, _)) = best else {
            return Ok(None);
        };
        self.quad.clear();
        for p in self.corners.get(k)? {
            self.quad.push(p);
        }
        refine_corners(&grey, &mut self.quad, self.marker_bits)?;
        let corners = quad_px(&self.quad, offset);
        let width = edge_width_px(
            self.grey[cam].data_bytes()?,
            self.width as usize,
            rect,
            &corners,
            f64::from(self.marker_bits + 2),
        );
        Ok(Some(Found {
            corners,
            edge_width_px: width,
        }))
    }
}

/// `cornerSubPix` on the chosen quad with a window scaled to the marker's bit size.
///
/// OpenCV 4.6's own CORNER_REFINE_SUBPIX uses a fixed window (5 px half-size): on a
/// marker under ~60 px or seen obliquely, that window reaches the next corner of the
/// white quiet zone or of the inner bits and the refinement jumps there — 3-4 px errors
/// measured on rendered frames, 20-50 mm of triangulated error. OpenCV 4.7 fixed it by
/// scaling the window with the module (bit) size (`relativeCornerRefinmentWinSize`,
/// default 0.3); this is that rule.
fn refine_corners(
    grey: &impl core::ToInputArray,
    quad: &mut Vector<Point2f>,
    marker_bits: i32,
) -> opencv::Result<()> {
    let side = mean_side_px(&quad_px(quad, DVec2::ZERO));
    let module = side / f64::from(marker_bits + 2);
    let win = ((RELATIVE_CORNER_WINDOW * module).round() as i32).clamp(1, MAX_CORNER_WINDOW_PX);
    imgproc::corner_sub_pix(
        grey,
        quad,
        Size::new(win, win),
        Size::new(-1, -1),
        TermCriteria {
            typ: core::TermCriteria_COUNT + core::TermCriteria_EPS,
            max_count: CORNER_MAX_ITERATIONS,
            epsilon: CORNER_MIN_ACCURACY_PX,
        },
    )
}

/// Largest half-length of an edge profile, px.
const PROFILE_REACH_MAX_PX: f64 = 15.0;
/// Spacing of the profile samples, px.
const PROFILE_STEP_PX: f64 = 0.5;
const PROFILE_SAMPLES_MAX: usize = (2.0 * PROFILE_REACH_MAX_PX / PROFILE_STEP_PX) as usize + 1;
/// Black-to-white difference below which an edge is not an edge, grey levels.
const MIN_EDGE_CONTRAST: f64 = 20.0;

/// How wide the marker's outer edges are, px: the black border's step to the white quiet
/// zone around it, as contrast over steepest slope (a linear ramp of width w gives w), the
/// widest of the four edges, each profiled at three places. A sharp edge is 1-1.5 px
/// (anti-aliasing, optics); motion blur widens the edges across the motion by the smear
/// length, and corners refined on smeared edges are off by a good part of it, which the
/// 0.2 m lever to the face centre turns into centimetres. Infinite when an edge has no
/// contrast, NaN when no edge could be profiled inside `valid` (the converted region).
fn edge_width_px(grey: &[u8], stride: usize, valid: Rect, c: &[DVec2; 4], modules: f64) -> f64 {
    let centre = (c[0] + c[1] + c[2] + c[3]) / 4.0;
    let sample = |q: DVec2| -> Option<f64> {
        let (x0, y0) = (q.x.floor(), q.y.floor());
        let inside = x0 >= f64::from(valid.x)
            && y0 >= f64::from(valid.y)
            && x0 + 1.0 < f64::from(valid.x + valid.width)
            && y0 + 1.0 < f64::from(valid.y + valid.height);
        if !inside {
            return None;
        }
        let (fx, fy) = (q.x - x0, q.y - y0);
        let i = y0 as usize * stride + x0 as usize;
        let px = |k: usize| grey.get(k).map(|v| f64::from(*v));
        let (a, b, c, d) = (px(i)?, px(i + 1)?, px(i + stride)?, px(i + stride + 1)?);
        Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
    };
    let mut worst = f64::NAN;
    for e in 0..4 {
        let (a, b) = (c[e], c[(e + 1) % 4]);
        // Inside: the one-module black border; outside: the quiet zone (at least one module).
        // Modules across this edge, from the two edges that run across it (foreshortening
        // narrows the border on the far side of an oblique marker).
        let across = (c[(e + 3) % 4] - a)
            .length()
            .min((c[(e + 2) % 4] - b).length());
        let reach = (0.8 * across / modules).clamp(1.0, PROFILE_REACH_MAX_PX);
        let n = ((2.0 * reach / PROFILE_STEP_PX) as usize + 1).min(PROFILE_SAMPLES_MAX);
        let mut normal = (b - a).normalize_or_zero().perp();
        if normal.dot((a + b) / 2.0 - centre) < 0.0 {
            normal = -normal;
        }
        let mut profile = [0.0; PROFILE_SAMPLES_MAX];
        let mut lines = 0.0;
        for f in [0.3, 0.5, 0.7] {
            let p0 = a + (b - a) * f;
            let mut line = [0.0; PROFILE_SAMPLES_MAX];
            let complete = (0..n).all(|k| {
                let s = -reach + k as f64 * PROFILE_STEP_PX;
                sample(p0 + normal * s).map(|v| line[k] = v).is_some()
            });
            if complete {
                for k in 0..n {
                    profile[k] += line[k];
                }
                lines += 1.0;
            }
        }
        if lines == 0.0 {
            continue;
        }
        let p = &mut profile[..n];
        p.iter_mut().for_each(|v| *v /= lines);
        let contrast = (p[n - 1] + p[n - 2]) / 2.0 - (p[0] + p[1]) / 2.0;
        let width = if contrast < MIN_EDGE_CONTRAST {
            f64::INFINITY
        } else {
            let slope = p
                .windows(3)
                .map(|w| (w[2] - w[0]) / (2.0 * PROFILE_STEP_PX))
                .fold(0.0, f64::max);
            contrast / slope.max(1e-9)
        };
        worst = if worst.is_nan() {
            width
        } else {
            worst.max(width)
        };
    }
    worst
}

fn quad_px(quad: &Vector<Point2f>, offset: DVec2) -> [DVec2; 4] {
    let mut c = [DVec2::ZERO; 4];
    for (i, p) in quad.iter().take(4).enumerate() {
        c[i] = DVec2::new(f64::from(p.x), f64::from(p.y)) + offset;
    }
    c
}

/// Mean side of a quad, px.
fn mean_side_px(c: &[DVec2; 4]) -> f64 {
    ((c[1] - c[0]).length()
        + (c[2] - c[1]).length()
        + (c[3] - c[2]).length()
        + (c[0] - c[3]).length())
        / 4.0
}
