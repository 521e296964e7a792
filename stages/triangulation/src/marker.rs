//! The racket's ArUco marker in both images: OpenCV's detector (4.6 contrib) for the
//! candidates and the id, then sub-pixel corners by `cornerSubPix` with a window scaled to
//! the marker (see `refine_corners`), then by the four outer edges fitted as lines over their
//! whole length (see `fit_edges`), and the sharpness of its edges as a motion-blur gauge.
//! Searched in a window around the prediction first, then along the epipolar band of the
//! other image, the whole image only when lost in both. That lost search runs on a copy
//! downscaled as far as the marker's last seen size allows, looks only at what changed since
//! the last one of that image found nothing, and is refined in a full-resolution window;
//! every [`TILE_EVERY`]-th lost search that finds nothing looks at one of [`TILES`]
//! overlapping full-resolution tiles as well, whatever changed (see [`MarkerDetector`]).

use glam::DVec2;
use opencv::core::{self, Mat, Point2f, Ptr, Rect, Scalar, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

use crate::cost::Clock;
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
/// Pixels per marker module the detector needs to decode the bits reliably: what bounds
/// how far a whole image may be shrunk before searching it.
const MIN_MODULE_PX: f64 = 2.0;
/// How much smaller than last seen (smallest edge) the marker may come back and still be
/// found by the downscaled whole-image search.
const REAPPEAR_SHRINK: f64 = 0.5;
/// Every this many lost searches, when the downscaled search finds nothing, one
/// full-resolution tile is searched too: with [`TILES`] tiles, a marker that comes back
/// smaller than the downscaled search can decode, or without changing the image enough to
/// be looked for there, is found within `TILE_EVERY * TILES` lost searches (16: about half
/// a second at 30 Hz), while no frame pays for a whole full-resolution image (about 2 ms,
/// more than twice a whole downscaled one).
pub const TILE_EVERY: u64 = 4;
/// Full-resolution tiles the periodic search cycles through: two fifths of the image wide,
/// a fifth apart, so that every marker up to a fifth of the image wide (192 px at 960: a
/// marker seen so large decodes in the downscaled search) lies whole in one of them.
pub const TILES: usize = 4;
/// Grey-level change (in the downscaled image the lost search looks at) below which a
/// pixel counts as unchanged since the last lost search of that image: far above sensor
/// noise (about 1 level there after averaging), far below the step from a marker's black
/// border to its white quiet zone (over 100 levels in any view it decodes in). Anything
/// subtler is left to the full-resolution tiles.
const CHANGE_MIN_GREY: f64 = 32.0;
/// Largest downscaling of the whole-image search: beyond it the image resampling itself
/// stops being the cheap part.
pub const MAX_FULL_FRAME_SCALE: i32 = 4;
/// Adaptive-threshold window of the whole-image search, px: the marker's size is unknown
/// there, and this finds the black border's inner edge from the smallest decodable marker
/// (2-3 px modules) up (a window smaller than a module still marks the dark side of its
/// edges); one window instead of OpenCV's three (3, 13, 23) costs a third.
const FULL_FRAME_THRESHOLD_WINDOW_PX: i32 = 7;
/// Smallest marker side, as a fraction of the expected one, a window search accepts: the
/// marker may shrink between frames (moving away, turning edge-on) by up to this much.
const MIN_SIDE_RATIO: f64 = 0.5;
/// OpenCV's `minMarkerPerimeterRate` default: for whole-image searches (size unknown).
const DEFAULT_MIN_PERIMETER_RATE: f64 = 0.03;
/// Adaptive-threshold window of a window search, in marker modules: wide enough that the
/// one-module black border thresholds solid, so that the contour (where the sub-pixel
/// refinement starts) lies on its outer edge; a narrower window marks only the border's
/// inner side and starts the refinement up to half a window off.
const THRESHOLD_WINDOW_MODULES: f64 = 2.5;
/// Largest adaptive-threshold window (OpenCV's default maximum), px.
const MAX_THRESHOLD_WINDOW_PX: i32 = 23;

/// How far a whole image may be shrunk for the lost-marker search when the marker's
/// smallest edge is expected to be at least `min_edge_px` (px) over `modules` (bits and
/// border): it must keep [`MIN_MODULE_PX`] per module. 1 = full resolution (also when the
/// size is unknown).
pub fn full_frame_scale(min_edge_px: f64, modules: f64) -> i32 {
    let s = (min_edge_px / (modules * MIN_MODULE_PX)).floor();
    if s.is_finite() {
        (s as i32).clamp(1, MAX_FULL_FRAME_SCALE)
    } else {
        1
    }
}

/// The adaptive-threshold window for a marker of mean side `side_px` over `modules`:
/// [`THRESHOLD_WINDOW_MODULES`] modules, odd, within OpenCV's usual range.
fn threshold_window_px(side_px: f64, modules: f64) -> i32 {
    let w = (THRESHOLD_WINDOW_MODULES * side_px / modules).round();
    let w = if w.is_finite() { w as i32 } else { 3 };
    let w = w.clamp(3, MAX_THRESHOLD_WINDOW_PX);
    if w % 2 == 0 { w + 1 } else { w }
}

/// Half size of the window around a marker of mean side `side_px` moving `velocity` px per
/// frame: its half-diagonal (0.71 side), the quiet zone and the detector's border distance
/// (half a side more), the frame's motion again for a prediction that overshoots or
/// undershoots (an acceleration of up to the velocity itself per frame), and `margin_px`.
pub fn window_half(side_px: f64, velocity: DVec2, margin_px: f64) -> DVec2 {
    DVec2::splat(side_px * 1.25 + margin_px) + velocity.abs()
}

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
    /// The whole image shrunk by 2, 3, .. [`MAX_FULL_FRAME_SCALE`], BGR and grey,
    /// preallocated (index: scale - 2).
    small_bgr: [Mat; MAX_FULL_FRAME_SCALE as usize - 1],
    small_grey: [Mat; MAX_FULL_FRAME_SCALE as usize - 1],
    /// Smallest edge the marker is expected to show when it comes back, px: before the
    /// first find the marker facing the eyes at the arm's reach, after it
    /// [`REAPPEAR_SHRINK`] of its smallest edge when last found.
    expected_min_edge_px: f64,
    /// Lost searches (lost in both images) since the marker was last found.
    lost_searches: u64,
    /// Per camera, the downscaled grey image its last lost search looked at and found no
    /// marker in (top-left corner of a full-size buffer), and at which downscaling (0: none
    /// valid). What has not changed since cannot hold a marker that search would decode.
    reference: [Mat; 2],
    reference_scale: [i32; 2],
    /// Absolute difference to the reference and its thresholded mask, preallocated.
    difference: Mat,
    changed: Mat,
    /// The full-resolution tile the next periodic tile search looks at.
    next_tile: usize,
    /// Downscaling of the last whole-image search (0: none ran yet).
    last_scale: i32,
    /// Whether the marker has been found at least once (a later find from lost is a
    /// reacquisition).
    ever_found: bool,
    /// Finds from lost in both images after the first, since start-up.
    reacquisitions: u64,
    /// Time spent in sub-pixel refinement and the blur gauge in the current frame, ns.
    refine_ns: u64,
    /// Both cameras (left, right): the edge fit (`fit_edges`) straightens the marker's
    /// edges by their lens distortion.
    cameras: [PinholeCamera; 2],
}

impl MarkerDetector {
    /// `farthest_side_px`: the marker's side facing the eyes at the farthest the arm
    /// reaches, px (what the lost search expects before the first find); `cameras`: the
    /// images' cameras (left, right), whose distortion the corner fit undoes.
    pub fn new(
        dictionary: i32,
        id: i32,
        margin_px: f64,
        width: i32,
        height: i32,
        farthest_side_px: f64,
        cameras: [PinholeCamera; 2],
    ) -> opencv::Result<Self> {
        let dictionary = aruco::get_predefined_dictionary_i32(dictionary)?;
        let mut params = aruco::DetectorParameters::create()?;
        // Sub-pixel refinement is done here (see `refine_corners`), on the chosen marker only.
        params.set_corner_refinement_method(aruco::CORNER_REFINE_NONE);
        let marker_bits = dictionary.marker_size();
        let grey =
            || Mat::new_rows_cols_with_default(height, width, core::CV_8UC1, Scalar::all(0.0));
        let small =
            |s: i32, t| Mat::new_rows_cols_with_default(height / s, width / s, t, Scalar::all(0.0));
        Ok(Self {
            small_bgr: [
                small(2, core::CV_8UC3)?,
                small(3, core::CV_8UC3)?,
                small(4, core::CV_8UC3)?,
            ],
            small_grey: [
                small(2, core::CV_8UC1)?,
                small(3, core::CV_8UC1)?,
                small(4, core::CV_8UC1)?,
            ],
            expected_min_edge_px: farthest_side_px,
            lost_searches: 0,
            reference: [grey()?, grey()?],
            reference_scale: [0; 2],
            difference: grey()?,
            changed: grey()?,
            next_tile: 0,
            last_scale: 0,
            ever_found: false,
            reacquisitions: 0,
            refine_ns: 0,
            cameras,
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

    /// Forgets the tracks and what the lost search has seen: the next frame searches whole
    /// images.
    pub fn reset(&mut self) {
        self.tracks = [Track::default(); 2];
        self.next_full_frame = 0;
        self.reference_scale = [0; 2];
    }

    /// Finds from lost in both images after the first find, since start-up.
    pub fn reacquisitions(&self) -> u64 {
        self.reacquisitions
    }

    /// Time the last [`MarkerDetector::detect_pair`] spent refining corners, ns (0 without
    /// a clock).
    pub fn refine_ns(&self) -> u64 {
        self.refine_ns
    }

    /// Downscaling of the last whole-image search (1 = none, 0 = none ran yet).
    pub fn last_scale(&self) -> i32 {
        self.last_scale
    }

    /// The configured marker's corners in both BGR images (raw pixels, OpenCV's corner
    /// order), and how each image was searched.
    ///
    /// Each image with a track is searched in a window around the prediction. An image
    /// without a result is then searched along the epipolar band of the other image's
    /// corners. Lost in both, one image is searched whole per frame (alternating; downscaled
    /// and where it changed, or one full-resolution tile: see `full_frame`), and the other
    /// along its band if that found it: the lost search is the expensive case, and one image
    /// per frame halves the cost of the frames where the marker faces away.
    /// The `clock` times the corner refinement ([`MarkerDetector::refine_ns`]).
    pub fn detect_pair(
        &mut self,
        images: [&impl MatTraitConst; 2],
        cameras: &[PinholeCamera; 2],
        depth_m: (f64, f64),
        clock: Clock,
    ) -> opencv::Result<[(Option<Found>, Search); 2]> {
        self.refine_ns = 0;
        let mut found: [Option<Found>; 2] = [None, None];
        let mut search = [Search::NotRun; 2];
        let was_lost = self.tracks.iter().all(|t| t.predict().is_none());
        for cam in 0..2 {
            let Some((centre, velocity)) = self.tracks[cam].predict() else {
                continue;
            };
            let half = window_half(self.side_px[cam], velocity, self.margin_px);
            if let Some(rect) = window(centre, half, self.width, self.height, MIN_WINDOW_PX)
                && !is_most_of(rect, self.width, self.height)
            {
                search[cam] = Search::Window;
                found[cam] = self.detect_in(
                    cam,
                    images[cam],
                    rect,
                    Some(centre),
                    Some(self.side_px[cam]),
                    clock,
                )?;
            }
        }
        if found[0].is_none() && found[1].is_none() {
            let cam = self.next_full_frame;
            self.next_full_frame = 1 - cam;
            let near = self.tracks[cam].predict().map(|p| p.0);
            search[cam] = Search::FullFrame;
            found[cam] = self.full_frame(cam, images[cam], near, clock)?;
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
                found[cam] = self.detect_in(cam, images[cam], rect, near, Some(side), clock)?;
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
        if found.iter().any(Option::is_some) {
            // The marker is in view (and its expected size changes): the lost search starts
            // afresh from whole images.
            self.reference_scale = [0; 2];
            if was_lost && self.ever_found {
                self.reacquisitions += 1;
            }
            self.ever_found = true;
            self.lost_searches = 0;
            self.expected_min_edge_px = REAPPEAR_SHRINK
                * found
                    .iter()
                    .flatten()
                    .map(|f| min_edge_px(&f.corners))
                    .fold(f64::INFINITY, f64::min);
        }
        Ok([(found[0], search[0]), (found[1], search[1])])
    }

    /// The lost search in one image: the image shrunk as far as the marker's expected size
    /// allows ([`full_frame_scale`]; full resolution for the very first search, when nothing
    /// is known yet), searched where it changed since this image's last lost search found
    /// nothing (see `changed_region`); a marker found there is detected again in a
    /// full-resolution window around it, which gives the corners their sub-pixel accuracy
    /// and re-checks the id. Every [`TILE_EVERY`]-th time, when that finds nothing, one
    /// full-resolution tile as well (see `tile`).
    ///
    /// Most lost frames see the racket out of view or facing away: the unchanged background
    /// was searched already, and searching it again (the adaptive threshold and contours of
    /// every speck of texture) was most of what a lost frame cost.
    fn full_frame(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        near: Option<DVec2>,
        clock: Clock,
    ) -> opencv::Result<Option<Found>> {
        self.lost_searches += 1;
        let first_ever = !self.ever_found && self.lost_searches == 1;
        let found = self.downscaled(cam, bgr, near, first_ever, clock)?;
        if found.is_none() && !first_ever && self.lost_searches % TILE_EVERY == 0 {
            return self.tile(cam, bgr, near, clock);
        }
        Ok(found)
    }

    /// The whole-image settings: OpenCV's perimeter floor over the image's larger side
    /// `extent_px` (in the pixels searched) as a rate of the searched region `rect`, and one
    /// adaptive-threshold window ([`FULL_FRAME_THRESHOLD_WINDOW_PX`]).
    fn whole_image_settings(&mut self, extent_px: i32, rect: Rect) {
        let floor = DEFAULT_MIN_PERIMETER_RATE * f64::from(extent_px);
        self.params
            .set_min_marker_perimeter_rate(floor / f64::from(rect.width.max(rect.height).max(1)));
        self.params
            .set_adaptive_thresh_win_size_min(FULL_FRAME_THRESHOLD_WINDOW_PX);
        self.params
            .set_adaptive_thresh_win_size_max(FULL_FRAME_THRESHOLD_WINDOW_PX);
    }

    /// The change-driven, downscaled part of the lost search (see `full_frame`).
    fn downscaled(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        near: Option<DVec2>,
        first_ever: bool,
        clock: Clock,
    ) -> opencv::Result<Option<Found>> {
        let modules = f64::from(self.marker_bits + 2);
        let scale = if first_ever {
            1
        } else {
            full_frame_scale(self.expected_min_edge_px, modules)
        };
        self.last_scale = scale;
        self.shrink(cam, bgr, scale)?;
        let (w, h) = (self.width / scale, self.height / scale);
        let Some(rect) = self.changed_region(cam, scale)? else {
            return Ok(None);
        };
        self.whole_image_settings(w.max(h), rect);
        let s = f64::from(scale);
        let offset = DVec2::new(f64::from(rect.x), f64::from(rect.y));
        {
            let img = if scale == 1 {
                &self.grey[cam]
            } else {
                &self.small_grey[(scale - 2) as usize]
            };
            let roi = Mat::roi(img, rect)?;
            aruco::detect_markers(
                &roi,
                &self.dictionary,
                &mut self.corners,
                &mut self.ids,
                &self.params,
                &mut core::no_array(),
            )?;
        }
        let Some(c) = self.best_quad(offset, near.map(|n| n / s))? else {
            // Nothing here: what this image shows now need not be searched again until it
            // changes.
            let img = if scale == 1 {
                &self.grey[cam]
            } else {
                &self.small_grey[(scale - 2) as usize]
            };
            let full = Rect::new(0, 0, w, h);
            let mut reference = Mat::roi_mut(&mut self.reference[cam], full)?;
            Mat::roi(img, full)?.copy_to(&mut reference)?;
            self.reference_scale[cam] = scale;
            return Ok(None);
        };
        // The id is in view: search all of this image again next time.
        self.reference_scale[cam] = 0;
        // A small pixel's centre maps to the middle of the `scale` x `scale` block it averages.
        let c = c.map(|p| (p + 0.5) * s - 0.5);
        let centre = (c[0] + c[1] + c[2] + c[3]) / 4.0;
        // The found quad is good to a small pixel; one more of those covers it.
        let half = window_half(mean_side_px(&c), DVec2::splat(s), self.margin_px);
        let Some(rect) = window(centre, half, self.width, self.height, MIN_WINDOW_PX) else {
            return Ok(None);
        };
        self.detect_in(cam, bgr, rect, Some(centre), Some(mean_side_px(&c)), clock)
    }

    /// The whole of image `cam` in grey, shrunk by `scale` (1: into the full-size grey
    /// image), into the preallocated images. A shrink by 4 is two by 2: OpenCV's area
    /// resampling has a fast path for halving only, and two halvings average the same
    /// 4 x 4 blocks.
    fn shrink(&mut self, cam: usize, bgr: &impl MatTraitConst, scale: i32) -> opencv::Result<()> {
        let src = Mat::roi(bgr, Rect::new(0, 0, self.width, self.height))?;
        if scale == 1 {
            return imgproc::cvt_color(&src, &mut self.grey[cam], imgproc::COLOR_BGR2GRAY, 0);
        }
        let k = (scale - 2) as usize;
        let size = self.small_bgr[k].size()?;
        let area = imgproc::INTER_AREA;
        if scale == 4 {
            let half = self.small_bgr[0].size()?;
            let [two, _, four] = &mut self.small_bgr;
            imgproc::resize(&src, two, half, 0.0, 0.0, area)?;
            imgproc::resize(&*two, four, size, 0.0, 0.0, area)?;
        } else {
            imgproc::resize(&src, &mut self.small_bgr[k], size, 0.0, 0.0, area)?;
        }
        imgproc::cvt_color(
            &self.small_bgr[k],
            &mut self.small_grey[k],
            imgproc::COLOR_BGR2GRAY,
            0,
        )
    }

    /// Where image `cam`, shrunk by `scale` (see `shrink`), differs from what its last lost
    /// search at that scale looked at and found nothing in: the box of the pixels that
    /// changed by [`CHANGE_MIN_GREY`] or more, grown by the marker's last seen side (a marker
    /// that changed any of its pixels lies within a side of them); `None` when nothing
    /// changed, the whole image when there is no such search to compare with or the box
    /// would be most of it.
    fn changed_region(&mut self, cam: usize, scale: i32) -> opencv::Result<Option<Rect>> {
        let (w, h) = (self.width / scale, self.height / scale);
        let full = Rect::new(0, 0, w, h);
        if self.reference_scale[cam] != scale {
            return Ok(Some(full));
        }
        let img = if scale == 1 {
            &self.grey[cam]
        } else {
            &self.small_grey[(scale - 2) as usize]
        };
        let mut difference = Mat::roi_mut(&mut self.difference, full)?;
        core::absdiff(
            &Mat::roi(img, full)?,
            &Mat::roi(&self.reference[cam], full)?,
            &mut difference,
        )?;
        let mut changed = Mat::roi_mut(&mut self.changed, full)?;
        imgproc::threshold(
            &difference,
            &mut changed,
            CHANGE_MIN_GREY - 1.0,
            255.0,
            imgproc::THRESH_BINARY,
        )?;
        // On an 8-bit single-channel image: the box of its non-zero pixels.
        let changed = imgproc::bounding_rect(&changed)?;
        if changed.width <= 0 || changed.height <= 0 {
            return Ok(None);
        }
        let side = (self.expected_min_edge_px / REAPPEAR_SHRINK).max(MIN_WINDOW_PX as f64);
        let grow = (side + self.margin_px) / f64::from(scale);
        let centre = DVec2::new(
            f64::from(changed.x) + f64::from(changed.width) / 2.0,
            f64::from(changed.y) + f64::from(changed.height) / 2.0,
        );
        let half = DVec2::new(f64::from(changed.width), f64::from(changed.height)) / 2.0
            + DVec2::splat(grow);
        Ok(Some(match window(centre, half, w, h, 1) {
            Some(r) if !is_most_of(r, w, h) => r,
            _ => full,
        }))
    }

    /// The periodic full-resolution search: the next of the [`TILES`] tiles, whether or not
    /// it changed (what the downscaled, change-driven search cannot see: markers too small
    /// for its scale, or that appeared without changing the pixels by
    /// [`CHANGE_MIN_GREY`]), with the whole image's perimeter floor.
    fn tile(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        near: Option<DVec2>,
        clock: Clock,
    ) -> opencv::Result<Option<Found>> {
        let k = self.next_tile;
        self.next_tile = (k + 1) % TILES;
        // Tile k spans steps k and k + 1 of TILES + 1 across the image.
        let step = self.width / (TILES as i32 + 1);
        let x = k as i32 * step;
        let rect = Rect::new(x, 0, (self.width - x).min(2 * step), self.height);
        self.whole_image_settings(self.width.max(self.height), rect);
        self.detect_in(cam, bgr, rect, near, None, clock)
    }

    /// Tells the detector how large the marker is expected (mean side `side_px`, px) in the
    /// region `rect`: contours under half that perimeter are not candidates (in a window
    /// OpenCV's default, 3 % of the region's larger side, makes every speck of texture a
    /// candidate whose bits get sampled), and one adaptive-threshold window of about a
    /// module instead of three sizes. `None` (a whole image): `full_frame`'s settings stand.
    fn expect_side(&mut self, side_px: Option<f64>, rect: Rect) {
        let Some(side) = side_px.filter(|s| s.is_finite() && *s > 0.0) else {
            // A whole image: what `full_frame` set stands.
            return;
        };
        let extent = f64::from(rect.width.max(rect.height).max(1));
        let rate = (4.0 * side * MIN_SIDE_RATIO / extent).max(DEFAULT_MIN_PERIMETER_RATE);
        self.params.set_min_marker_perimeter_rate(rate);
        let w = threshold_window_px(side, f64::from(self.marker_bits + 2));
        self.params.set_adaptive_thresh_win_size_min(w);
        self.params.set_adaptive_thresh_win_size_max(w);
    }

    /// The configured id's quad among the detector's last results (pixels + `offset`): the
    /// one nearest `near` (a reflection, a second racket), else the largest.
    fn best_quad(&self, offset: DVec2, near: Option<DVec2>) -> opencv::Result<Option<[DVec2; 4]>> {
        let mut best: Option<([DVec2; 4], f64)> = None;
        for (k, id) in self.ids.iter().enumerate() {
            if id != self.id {
                continue;
            }
            let quad = self.corners.get(k)?;
            if quad.len() != 4 {
                continue;
            }
            let c = quad_px(&quad, offset);
            let centre = (c[0] + c[1] + c[2] + c[3]) / 4.0;
            let score = match near {
                Some(n) => (centre - n).length(),
                None => -(c[2] - c[0]).length(),
            };
            if best.is_none_or(|(_, s)| score < s) {
                best = Some((c, score));
            }
        }
        Ok(best.map(|b| b.0))
    }

    fn detect_in(
        &mut self,
        cam: usize,
        bgr: &impl MatTraitConst,
        rect: Rect,
        near: Option<DVec2>,
        side_px: Option<f64>,
        clock: Clock,
    ) -> opencv::Result<Option<Found>> {
        self.expect_side(side_px, rect);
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
        // Two copies of the id (a reflection, a second racket): the one nearest the
        // prediction, else the largest; in window coordinates for the refinement.
        let Some(c) = self.best_quad(DVec2::ZERO, near.map(|n| n - offset))? else {
            return Ok(None);
        };
        let t0 = clock.now_ns();
        self.quad.clear();
        for p in c {
            self.quad.push(Point2f::new(p.x as f32, p.y as f32));
        }
        refine_corners(&grey, &mut self.quad, self.marker_bits)?;
        let corners = quad_px(&self.quad, offset);
        let modules = f64::from(self.marker_bits + 2);
        let pixels = self.grey[cam].data_bytes()?;
        let stride = self.width as usize;
        // The corner window sees a few pixels of each edge; the fit sees all of them. When
        // the fit fails (an edge without contrast, out of the converted region) or strays,
        // the window's corners stand.
        let corners = fit_edges(pixels, stride, rect, &corners, modules, &self.cameras[cam])
            .unwrap_or(corners);
        let width = edge_width_px(pixels, stride, rect, &corners, modules);
        self.refine_ns += clock.now_ns().saturating_sub(t0);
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

/// Profiles across each outer edge the edge fit takes: enough that the sensor noise
/// averages out (each profile's step is good to a few hundredths of a pixel).
const FIT_SAMPLES: usize = 16;
/// Part of each edge left out at either end by the edge fit, as a fraction of its length:
/// near a corner the profile runs into the other edge's ramp (and blur rounds the corner).
const FIT_END_FRACTION: f64 = 0.15;
/// Half-length of the edge fit's profiles, in marker modules: the black border is one
/// module wide (data bits, possibly white, begin beyond it) and the white quiet zone at
/// least one, so half a module either side sees only the border's own step, while still
/// reaching past the start corners' error (a fraction of a pixel after `cornerSubPix`) and
/// half a blurred ramp (`TriangulatorParams::marker_max_edge_width_px`).
const FIT_REACH_MODULES: f64 = 0.5;
/// Spacing of the edge fit's profile samples, px: the step's area is integrated over
/// bilinear samples, which half a pixel apart already follow the pixels exactly (a quarter
/// pixel measured no better, at twice the cost).
const FIT_STEP_PX: f64 = 0.5;
const FIT_PROFILE_MAX: usize = (2.0 * PROFILE_REACH_MAX_PX / FIT_STEP_PX) as usize + 1;
/// Fits per marker: one. A second, profiling straight across the lines the first found,
/// measured no more accurate on the rendered swing and doubles the cost (the `cornerSubPix`
/// corners the first starts from are already within a fraction of a pixel).
const FIT_PASSES: usize = 1;
/// Largest move of a corner by the edge fit, in modules: further, the fit has locked onto
/// something other than the border's edge and the `cornerSubPix` corner stands.
const FIT_MAX_SHIFT_MODULES: f64 = 0.5;

/// The marker's corners as the intersections of its four outer edges, each a line fitted
/// through [`FIT_SAMPLES`] sub-pixel positions of the black border's step to the quiet
/// zone (see `step_offset`), in undistorted pixels (under the pinhole model the edges are
/// straight only there), then distorted back to raw pixels.
///
/// `cornerSubPix` locates each corner from the gradients in a window of a fraction of a
/// module, a handful of noisy pixels right where the two edges' blur meet; the marker's
/// pose hangs on those corners (the face centre is 0.2 m from the marker), so a few tenths
/// of a pixel there are millimetres at the face. The edges' whole length pins them down
/// several times better (on the rendered swing: about 1 mm RMS at the face
/// instead of 3.1), and a blur (defocus, motion) leaves each step at the blur's centre.
/// `None` when an edge has too few usable profiles
/// (no contrast, outside `valid`: the converted region), the lines do not meet, or a corner
/// would move more than [`FIT_MAX_SHIFT_MODULES`] from `c`.
fn fit_edges(
    grey: &[u8],
    stride: usize,
    valid: Rect,
    c: &[DVec2; 4],
    modules: f64,
    camera: &PinholeCamera,
) -> Option<[DVec2; 4]> {
    let sample = |q: DVec2| bilinear(grey, stride, valid, q);
    let mut current = *c;
    for _ in 0..FIT_PASSES {
        let centre = (current[0] + current[1] + current[2] + current[3]) / 4.0;
        // Each edge as a point and a unit direction, undistorted px.
        let mut lines = [(DVec2::ZERO, DVec2::ZERO); 4];
        for (e, line) in lines.iter_mut().enumerate() {
            let (a, b) = (current[e], current[(e + 1) % 4]);
            let across = (current[(e + 3) % 4] - a)
                .length()
                .min((current[(e + 2) % 4] - b).length());
            let reach = (FIT_REACH_MODULES * across / modules).clamp(1.0, PROFILE_REACH_MAX_PX);
            let mut normal = (b - a).normalize_or_zero().perp();
            if normal.dot((a + b) / 2.0 - centre) < 0.0 {
                normal = -normal;
            }
            let mut points = [DVec2::ZERO; FIT_SAMPLES];
            let mut n = 0;
            for i in 0..FIT_SAMPLES {
                let f = FIT_END_FRACTION
                    + (1.0 - 2.0 * FIT_END_FRACTION) * i as f64 / (FIT_SAMPLES - 1) as f64;
                let p0 = a + (b - a) * f;
                if let Some(s) = step_offset(&sample, p0, normal, reach) {
                    points[n] = camera.undistort_pixel(p0 + normal * s);
                    n += 1;
                }
            }
            if n < FIT_SAMPLES / 2 {
                return None;
            }
            *line = fit_line(&points[..n])?;
        }
        for (k, corner) in current.iter_mut().enumerate() {
            // Corner k joins edge k - 1 (ending at it) and edge k (starting at it).
            *corner = camera.distort_pixel(intersect(lines[(k + 3) % 4], lines[k])?);
        }
    }
    let module = mean_side_px(c) / modules;
    let stays = current
        .iter()
        .zip(c)
        .all(|(p, q)| p.is_finite() && (*p - *q).length() <= FIT_MAX_SHIFT_MODULES * module);
    stays.then_some(current)
}

/// Where, along `normal` from `p0` (dark side at negative offsets), the black-to-white
/// step lies in the profile over `reach` px either side, px: the offset that leaves as much
/// "missing white" below it as the profile has, the profile's area between its dark and its
/// light level (both from its ends). Unlike the half-way crossing this is linear in the grey
/// levels, so a pixel the edge cuts counts by the part it covers (a crossing interpolated
/// between pixel centres is off by up to a tenth of a pixel, by an amount that drifts along
/// a slightly slanted edge and so tilts the fitted line), and any blur leaves it at the
/// blur's centre. `None` without [`MIN_EDGE_CONTRAST`] or with a sample outside.
fn step_offset(
    sample: &impl Fn(DVec2) -> Option<f64>,
    p0: DVec2,
    normal: DVec2,
    reach: f64,
) -> Option<f64> {
    let n = ((2.0 * reach / FIT_STEP_PX) as usize + 1).min(FIT_PROFILE_MAX);
    let mut p = [0.0; FIT_PROFILE_MAX];
    for (k, v) in p.iter_mut().take(n).enumerate() {
        *v = sample(p0 + normal * (-reach + k as f64 * FIT_STEP_PX))?;
    }
    let p = &p[..n];
    let (dark, light) = ((p[0] + p[1]) / 2.0, (p[n - 1] + p[n - 2]) / 2.0);
    if light - dark < MIN_EDGE_CONTRAST {
        return None;
    }
    // Trapezoid rule over the samples: the white fraction's integral from the first sample.
    let white: f64 = p
        .windows(2)
        .map(|w| ((w[0] + w[1]) / 2.0 - dark) / (light - dark))
        .sum::<f64>()
        * FIT_STEP_PX;
    let span = (n - 1) as f64 * FIT_STEP_PX;
    // An ideal step at offset e gives white = (-reach + span) - e.
    Some(-reach + span - white)
}

/// Total-least-squares line through `points`: their centroid and principal direction.
fn fit_line(points: &[DVec2]) -> Option<(DVec2, DVec2)> {
    let m = points.iter().copied().sum::<DVec2>() / points.len() as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = *p - m;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    if sxx + syy <= 0.0 {
        return None;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some((m, DVec2::new(angle.cos(), angle.sin())))
}

/// Where two lines (point, unit direction) meet; `None` when (nearly) parallel.
fn intersect((p, d): (DVec2, DVec2), (q, e): (DVec2, DVec2)) -> Option<DVec2> {
    let det = d.perp_dot(e);
    if det.abs() < 1e-6 {
        return None;
    }
    Some(p + d * ((q - p).perp_dot(e) / det))
}

/// The grey level at `q` (px, pixel centres at integers), bilinear; `None` unless the 2 x 2
/// pixels it reads lie inside `valid`.
fn bilinear(grey: &[u8], stride: usize, valid: Rect, q: DVec2) -> Option<f64> {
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
    let sample = |q: DVec2| bilinear(grey, stride, valid, q);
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

/// Shortest edge of a quad, px: how small a foreshortened marker gets.
fn min_edge_px(c: &[DVec2; 4]) -> f64 {
    (0..4)
        .map(|i| (c[(i + 1) % 4] - c[i]).length())
        .fold(f64::INFINITY, f64::min)
}

/// Mean side of a quad, px.
fn mean_side_px(c: &[DVec2; 4]) -> f64 {
    ((c[1] - c[0]).length()
        + (c[2] - c[1]).length()
        + (c[3] - c[2]).length()
        + (c[0] - c[3]).length())
        / 4.0
}
