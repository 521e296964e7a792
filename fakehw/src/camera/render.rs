//! Renders a [`Scene`] into the two eye images, straight into caller-owned BGR8 buffers.
//!
//! The buffers are meant to be iceoryx2 loaned samples, so each one is wrapped in an OpenCV
//! `Mat` header without copying, and everything else (background, noise table, marker
//! image, scratch buffers) is built once in [`StereoRenderer::new`]. Per frame and camera:
//! copy the precomputed background, draw the farther of racket and shuttle first, then the
//! nearer one, then add sensor noise. Objects are flat-shaded; what matters for the pipeline
//! is that the marker's corners and the cork's centre land exactly where the calibration
//! projects them.

use glam::{DVec2, DVec3};
use opencv::boxed_ref::BoxedRefMut;
use opencv::core::{self, Mat, Point, Point2f, Ptr, Rect, Scalar, Vec3b, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

use myoflow_camera_model::{PinholeCamera, StereoCalibration};

use super::background::render_background;
use super::blur::{BlurScratch, Roi};
use super::noise::NoiseTable;
use super::scene::{CORK_RADIUS_M, GRIP_LENGTH_M, Marker, Racket, Scene, Shuttle};

/// Fractional bits of the fixed-point coordinates handed to OpenCV's drawing functions, so
/// that primitives land with 1/16 px precision instead of being snapped to whole pixels.
const SHIFT: i32 = 4;
const ONE: f64 = (1 << SHIFT) as f64;

/// Points on the projected rim ellipse.
const RIM_POINTS: usize = 48;
/// Width of the head's frame seen from the front, m.
const RIM_WIDTH_M: f64 = 0.008;
/// Diameter of the shaft, m.
const SHAFT_DIAMETER_M: f64 = 0.0075;
/// Diameter of the grip, m.
const GRIP_DIAMETER_M: f64 = 0.026;
/// Spacing of the strings, m.
const STRING_SPACING_M: f64 = 0.012;
/// Most strings either way (0.28 m / 12 mm, with margin for larger heads).
const MAX_STRINGS: usize = 64;

/// Feathers of the shuttle's skirt (Law 2: 16).
const FEATHERS: usize = 16;
/// Skirt geometry along the shuttle axis from the cork centre, and ring radii, m.
const SKIRT_BASE_OFFSET_M: f64 = 0.006;
const SKIRT_BASE_RADIUS_M: f64 = 0.0125;
const SKIRT_TIP_OFFSET_M: f64 = 0.068;
const SKIRT_TIP_RADIUS_M: f64 = 0.032;

/// Pixels of one marker bit in the marker source image; DICT_4X4_50 markers are 6 bits wide
/// with their black border.
const MARKER_BIT_PX: i32 = 20;
const MARKER_BITS: i32 = 6;
/// White quiet zone around the marker, in bits: detection needs contrast outside the border.
const MARKER_QUIET_BITS: i32 = 1;

// Flat colours (BGR). The cork's orange occurs nowhere else, so vision can threshold it.
const RIM_BGR: [f64; 3] = [75.0, 38.0, 28.0];
const RIM_HIGHLIGHT_BGR: [f64; 3] = [140.0, 95.0, 80.0];
const STRING_BGR: [f64; 3] = [215.0, 228.0, 228.0];
const SHAFT_BGR: [f64; 3] = [150.0, 150.0, 155.0];
const GRIP_BGR: [f64; 3] = [45.0, 45.0, 50.0];
const MARKER_BACK_BGR: [f64; 3] = [160.0, 160.0, 160.0];
const SKIRT_BGR: [f64; 3] = [238.0, 242.0, 242.0];
const FEATHER_BGR: [f64; 3] = [198.0, 204.0, 204.0];
const THREAD_BGR: [f64; 3] = [120.0, 120.0, 125.0];
/// Colour of the cork (BGR): a saturated skin-orange.
pub const CORK_BGR: [u8; 3] = [60, 140, 230];

/// Settings fixed for the life of a renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Seed of the sensor noise; the same seed renders the same frame sequence byte for byte.
    pub seed: u64,
    /// Seed of the lab's texture (the room itself, not the sensor).
    pub background_seed: u64,
    /// Standard deviation of the sensor noise, grey levels.
    pub noise_sigma: f64,
    /// Exposure time, s; motion blur length is image velocity times this.
    pub exposure_s: f64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            background_seed: 0x1AB,
            noise_sigma: 2.5,
            exposure_s: 0.008,
        }
    }
}

/// Why a frame could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "{camera} image buffer holds {got} bytes, expected {expected} ({width}x{height} BGR8, stride = width * 3)"
    )]
    BufferSize {
        camera: &'static str,
        expected: usize,
        got: usize,
        width: u32,
        height: u32,
    },
    #[error("marker id {id} is not in DICT_4X4_50 (0..50)")]
    MarkerId { id: i32 },
    #[error("image size {width}x{height} is not supported (1..=16384 px per side)")]
    ImageSize { width: u32, height: u32 },
    #[error("OpenCV failed while {what}: {source}")]
    OpenCv {
        what: &'static str,
        #[source]
        source: opencv::Error,
    },
}

/// Wraps an OpenCV error with what the renderer was doing.
fn cv(what: &'static str) -> impl FnOnce(opencv::Error) -> RenderError {
    move |source| RenderError::OpenCv { what, source }
}

/// Per-camera projection of the racket, recomputed each frame into preallocated storage.
struct RacketPx {
    visible: bool,
    depth_m: f64,
    rim: [DVec2; RIM_POINTS],
    strings: Vec<[DVec2; 2]>,
    shaft: [DVec2; 2],
    grip: [DVec2; 2],
    rim_px: i32,
    shaft_px: i32,
    grip_px: i32,
    marker_visible: bool,
    marker_front: bool,
    marker: [DVec2; 4],
    marker_outer: [DVec2; 4],
    bbox_min: DVec2,
    bbox_max: DVec2,
}

/// Per-camera projection of the shuttle.
struct ShuttlePx {
    visible: bool,
    depth_m: f64,
    cork: DVec2,
    cork_radius_px: f64,
    base: [DVec2; FEATHERS],
    tip: [DVec2; FEATHERS],
    thread: [DVec2; FEATHERS],
    hull: Vec<DVec2>,
    hull_scratch: Vec<DVec2>,
}

/// Draws stereo frames of a [`Scene`] as the calibrated eye cameras see it.
pub struct StereoRenderer {
    calibration: StereoCalibration,
    cameras: [PinholeCamera; 2],
    width: usize,
    height: usize,
    backgrounds: [Vec<u8>; 2],
    noise: NoiseTable,
    options: RenderOptions,
    dictionary: Ptr<aruco::Dictionary>,
    marker_image: Mat,
    marker_id: i32,
    marker_src: Vector<Point2f>,
    marker_dst: Vector<Point2f>,
    homography_roi: Mat,
    poly: Vector<Point>,
    racket: RacketPx,
    shuttle: ShuttlePx,
    blur: BlurScratch,
}

/// The image size `calibration` gives, checked, and the lab background ray-cast once per
/// camera (left, right; BGR8, no padding): what every renderer of the fake cameras starts
/// from.
pub(crate) fn cast_backgrounds(
    calibration: &StereoCalibration,
    seed: u64,
) -> Result<(usize, usize, [Vec<u8>; 2]), RenderError> {
    let (w, h) = (calibration.image_width, calibration.image_height);
    if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
        return Err(RenderError::ImageSize {
            width: w,
            height: h,
        });
    }
    let (width, height) = (w as usize, h as usize);
    let image_bytes = width * height * 3;
    let mut backgrounds = [vec![0u8; image_bytes], vec![0u8; image_bytes]];
    for (cam, bg) in calibration.cameras().iter().zip(backgrounds.iter_mut()) {
        render_background(cam, seed, bg);
    }
    Ok((width, height, backgrounds))
}

impl StereoRenderer {
    /// Builds everything a frame needs: this takes a moment (the background is ray-cast).
    pub fn new(
        calibration: &StereoCalibration,
        options: RenderOptions,
    ) -> Result<Self, RenderError> {
        let (width, height, backgrounds) = cast_backgrounds(calibration, options.background_seed)?;
        let cameras = calibration.cameras();
        let dictionary =
            aruco::get_predefined_dictionary(aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50)
                .map_err(cv("loading DICT_4X4_50"))?;
        let side = MARKER_BITS * MARKER_BIT_PX + 2 * MARKER_QUIET_BITS * MARKER_BIT_PX;
        let marker_image =
            Mat::new_rows_cols_with_default(side, side, core::CV_8UC3, Scalar::all(255.0))
                .map_err(cv("allocating the marker image"))?;
        // Black-square corners in the marker image, pixel centres at integers.
        let q = (MARKER_QUIET_BITS * MARKER_BIT_PX) as f32 - 0.5;
        let s = (MARKER_BITS * MARKER_BIT_PX) as f32;
        let marker_src: Vector<Point2f> = [(q, q), (q + s, q), (q + s, q + s), (q, q + s)]
            .into_iter()
            .map(|(x, y)| Point2f::new(x, y))
            .collect();
        let mut renderer = Self {
            calibration: *calibration,
            cameras,
            width,
            height,
            backgrounds,
            noise: NoiseTable::new(width * height * 3, options.noise_sigma, options.seed),
            options,
            dictionary,
            marker_image,
            marker_id: -1,
            marker_src,
            marker_dst: Vector::with_capacity(4),
            homography_roi: Mat::new_rows_cols_with_default(3, 3, core::CV_64F, Scalar::all(0.0))
                .map_err(cv("allocating the homography"))?,
            poly: Vector::with_capacity(4 * RIM_POINTS),
            racket: RacketPx {
                visible: false,
                depth_m: 0.0,
                rim: [DVec2::ZERO; RIM_POINTS],
                strings: Vec::with_capacity(2 * MAX_STRINGS),
                shaft: [DVec2::ZERO; 2],
                grip: [DVec2::ZERO; 2],
                rim_px: 1,
                shaft_px: 1,
                grip_px: 1,
                marker_visible: false,
                marker_front: false,
                marker: [DVec2::ZERO; 4],
                marker_outer: [DVec2::ZERO; 4],
                bbox_min: DVec2::ZERO,
                bbox_max: DVec2::ZERO,
            },
            shuttle: ShuttlePx {
                visible: false,
                depth_m: 0.0,
                cork: DVec2::ZERO,
                cork_radius_px: 0.0,
                base: [DVec2::ZERO; FEATHERS],
                tip: [DVec2::ZERO; FEATHERS],
                thread: [DVec2::ZERO; FEATHERS],
                hull: Vec::with_capacity(2 * FEATHERS + 2),
                hull_scratch: Vec::with_capacity(2 * FEATHERS),
            },
            blur: BlurScratch::new(width, height),
        };
        renderer.ensure_marker(super::scene::DEFAULT_MARKER_ID)?;
        Ok(renderer)
    }

    /// The calibration the renderer projects with (what vision should be given).
    pub fn calibration(&self) -> &StereoCalibration {
        &self.calibration
    }

    /// The settings it was built with.
    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// Bytes of one image (`width * height * 3`).
    pub fn image_bytes(&self) -> usize {
        self.width * self.height * 3
    }

    /// Renders the next stereo pair into `left` and `right` (BGR8, stride = width * 3).
    /// Each call advances the noise sequence, so frame n of a renderer is reproducible.
    pub fn render(
        &mut self,
        scene: &Scene,
        left: &mut [u8],
        right: &mut [u8],
    ) -> Result<(), RenderError> {
        check_buffers(self.width, self.height, left, right)?;
        self.ensure_marker(scene.marker.id)?;
        self.render_one(0, scene, left)?;
        self.render_one(1, scene, right)
    }

    /// Draws the marker image once per id (a new id costs one `drawMarker`).
    fn ensure_marker(&mut self, id: i32) -> Result<(), RenderError> {
        if id == self.marker_id {
            return Ok(());
        }
        if !(0..50).contains(&id) {
            return Err(RenderError::MarkerId { id });
        }
        let side = MARKER_BITS * MARKER_BIT_PX;
        let mut grey = Mat::default();
        aruco::draw_marker(&self.dictionary, id, side, &mut grey, 1)
            .map_err(cv("drawing the marker"))?;
        let mut bgr = Mat::default();
        imgproc::cvt_color_def(&grey, &mut bgr, imgproc::COLOR_GRAY2BGR)
            .map_err(cv("colouring the marker"))?;
        let offset = MARKER_QUIET_BITS * MARKER_BIT_PX;
        let mut inner = Mat::roi_mut(
            &mut self.marker_image,
            Rect::new(offset, offset, side, side),
        )
        .map_err(cv("marker ROI"))?;
        bgr.copy_to(&mut inner).map_err(cv("placing the marker"))?;
        self.marker_id = id;
        Ok(())
    }

    fn render_one(
        &mut self,
        index: usize,
        scene: &Scene,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        out.copy_from_slice(&self.backgrounds[index]);
        let cam = self.cameras[index];
        project_racket(&cam, &scene.racket, &scene.marker, &mut self.racket);
        project_shuttle(&cam, &scene.shuttle, &mut self.shuttle);
        let (rows, cols) = (self.height as i32, self.width as i32);
        let blur = scene
            .racket_image_velocity_px_s
            .map(|v| v * self.options.exposure_s)
            .filter(|d| d.is_finite() && d.length() >= 1.0)
            // Beyond an image diagonal the racket is a faint streak anyway; bounding the length
            // keeps the pixel offsets far from integer overflow.
            .map(|d| d.clamp_length_max((self.width + self.height) as f64));
        {
            let mut img = Mat::new_rows_cols_with_bytes_mut::<Vec3b>(rows, cols, out)
                .map_err(cv("wrapping the image buffer"))?;
            let shuttle_first = self.shuttle.depth_m > self.racket.depth_m;
            if shuttle_first {
                paint_shuttle(&mut img, &self.shuttle, &mut self.poly)
                    .map_err(cv("drawing the shuttle"))?;
            }
            if self.racket.visible {
                match blur {
                    Some(d) => self.paint_blurred_racket(&mut img, d)?,
                    None => self.paint_racket(&mut img)?,
                }
            }
            if !shuttle_first {
                paint_shuttle(&mut img, &self.shuttle, &mut self.poly)
                    .map_err(cv("drawing the shuttle"))?;
            }
        }
        self.noise.apply(out);
        Ok(())
    }

    fn paint_racket(&mut self, img: &mut BoxedRefMut<'_, Mat>) -> Result<(), RenderError> {
        paint_racket_body(img, &self.racket, &mut self.poly, false)
            .map_err(cv("drawing the racket"))?;
        self.paint_marker(img)
    }

    fn paint_marker(&mut self, img: &mut BoxedRefMut<'_, Mat>) -> Result<(), RenderError> {
        let g = &self.racket;
        if !g.marker_visible {
            return Ok(());
        }
        if !g.marker_front {
            self.poly.clear();
            for p in g.marker_outer {
                self.poly.push(fixed(p));
            }
            return imgproc::fill_convex_poly(
                img,
                &self.poly,
                scalar(MARKER_BACK_BGR),
                imgproc::LINE_AA,
                SHIFT,
            )
            .map_err(cv("drawing the marker's back"));
        }
        let Some(roi) = pixel_box(&g.marker_outer, 1.0, self.width, self.height) else {
            return Ok(());
        };
        self.marker_dst.clear();
        for p in g.marker {
            self.marker_dst.push(Point2f::new(p.x as f32, p.y as f32));
        }
        let h =
            imgproc::get_perspective_transform(&self.marker_src, &self.marker_dst, core::DECOMP_LU)
                .map_err(cv("computing the marker homography"))?;
        // Shift the homography into the ROI's coordinates: H_roi = T(-x0, -y0) H.
        for c in 0..3 {
            let h0 = *h.at_2d::<f64>(0, c).map_err(cv("reading the homography"))?;
            let h1 = *h.at_2d::<f64>(1, c).map_err(cv("reading the homography"))?;
            let h2 = *h.at_2d::<f64>(2, c).map_err(cv("reading the homography"))?;
            let rows = [h0 - f64::from(roi.x) * h2, h1 - f64::from(roi.y) * h2, h2];
            for (r, v) in rows.into_iter().enumerate() {
                *self
                    .homography_roi
                    .at_2d_mut::<f64>(r as i32, c)
                    .map_err(cv("writing the homography"))? = v;
            }
        }
        let mut dst = Mat::roi_mut(img, roi).map_err(cv("marker ROI"))?;
        imgproc::warp_perspective(
            &self.marker_image,
            &mut dst,
            &self.homography_roi,
            roi.size(),
            imgproc::INTER_LINEAR,
            core::BORDER_TRANSPARENT,
            Scalar::default(),
        )
        .map_err(cv("warping the marker"))
    }

    /// Motion blur of the racket alone: drawn sharp with its coverage mask, then smeared
    /// along `d` (px) over the background saved from under it (see `blur`).
    fn paint_blurred_racket(
        &mut self,
        img: &mut BoxedRefMut<'_, Mat>,
        d: DVec2,
    ) -> Result<(), RenderError> {
        let pad = d.abs() / 2.0 + DVec2::splat(2.0);
        let (lo, hi) = (self.racket.bbox_min - pad, self.racket.bbox_max + pad);
        let Some(rect) = pixel_box(&[lo, hi], 0.0, self.width, self.height) else {
            return Ok(());
        };
        let roi = Roi {
            x0: rect.x as usize,
            y0: rect.y as usize,
            width: rect.width as usize,
            height: rect.height as usize,
        };
        let frame = img.data_bytes().map_err(cv("reading the image"))?;
        self.blur.save_background(frame, self.width, roi);
        self.paint_racket(img)?;
        {
            let mut mask = Mat::new_rows_cols_with_bytes_mut::<u8>(
                self.height as i32,
                self.width as i32,
                &mut self.blur.mask,
            )
            .map_err(cv("wrapping the blur mask"))?;
            paint_racket_body(&mut mask, &self.racket, &mut self.poly, true)
                .map_err(cv("drawing the racket mask"))?;
            if self.racket.marker_visible {
                self.poly.clear();
                for p in self.racket.marker_outer {
                    self.poly.push(fixed(p));
                }
                imgproc::fill_convex_poly(
                    &mut mask,
                    &self.poly,
                    Scalar::all(255.0),
                    imgproc::LINE_8,
                    SHIFT,
                )
                .map_err(cv("drawing the marker mask"))?;
            }
        }
        let frame = img.data_bytes_mut().map_err(cv("writing the image"))?;
        self.blur.apply(frame, self.width, roi, d);
        Ok(())
    }
}

fn scalar(c: [f64; 3]) -> Scalar {
    Scalar::new(c[0], c[1], c[2], 0.0)
}

/// Fixed-point pixel for OpenCV's `shift` argument, clamped far outside any image so that
/// wild projections cannot overflow.
fn fixed(p: DVec2) -> Point {
    let c = |v: f64| (v.clamp(-1.0e5, 1.0e5) * ONE).round() as i32;
    Point::new(c(p.x), c(p.y))
}

/// Integer pixel box covering `pts` plus `margin`, clipped to the image; `None` if empty.
fn pixel_box(pts: &[DVec2], margin: f64, width: usize, height: usize) -> Option<Rect> {
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for p in pts {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let x0 = (lo.x - margin).floor().max(0.0);
    let y0 = (lo.y - margin).floor().max(0.0);
    let x1 = (hi.x + margin).ceil().min(width as f64 - 1.0);
    let y1 = (hi.y + margin).ceil().min(height as f64 - 1.0);
    if !(x1 >= x0 && y1 >= y0) {
        return None;
    }
    Some(Rect::new(
        x0 as i32,
        y0 as i32,
        (x1 - x0) as i32 + 1,
        (y1 - y0) as i32 + 1,
    ))
}

/// Line width in pixels of something `size_m` wide at `depth_m`.
fn width_px(cam: &PinholeCamera, size_m: f64, depth_m: f64) -> i32 {
    ((cam.fx() * size_m / depth_m.max(1e-3)).round() as i32).clamp(1, 255)
}

fn project_racket(cam: &PinholeCamera, racket: &Racket, marker: &Marker, out: &mut RacketPx) {
    out.visible = false;
    out.marker_visible = false;
    out.strings.clear();
    out.depth_m = cam.to_camera(racket.centre).z;
    let (a, b) = (racket.semi_axes.x, racket.semi_axes.y);
    for (i, p) in out.rim.iter_mut().enumerate() {
        let phi = std::f64::consts::TAU * i as f64 / RIM_POINTS as f64;
        match cam.project(racket.face_point(a * phi.cos(), b * phi.sin())) {
            Some(px) => *p = px,
            None => return,
        }
    }
    let long = racket.orientation * DVec3::X;
    let grip_end =
        racket.shaft[1] + (racket.shaft[1] - racket.shaft[0]).normalize_or(-long) * GRIP_LENGTH_M;
    let (Some(s0), Some(s1), Some(g1)) = (
        cam.project(racket.shaft[0]),
        cam.project(racket.shaft[1]),
        cam.project(grip_end),
    ) else {
        return;
    };
    out.shaft = [s0, s1];
    out.grip = [s1, g1];
    out.rim_px = width_px(cam, RIM_WIDTH_M, out.depth_m);
    let shaft_depth = cam.to_camera((racket.shaft[0] + racket.shaft[1]) / 2.0).z;
    out.shaft_px = width_px(cam, SHAFT_DIAMETER_M, shaft_depth);
    out.grip_px = width_px(
        cam,
        GRIP_DIAMETER_M,
        cam.to_camera((racket.shaft[1] + grip_end) / 2.0).z,
    );
    // Strings end under the rim's inner edge.
    let (ia, ib) = (a - RIM_WIDTH_M / 2.0, b - RIM_WIDTH_M / 2.0);
    let push = |p: DVec3, q: DVec3, strings: &mut Vec<[DVec2; 2]>| {
        if let (Some(p), Some(q)) = (cam.project(p), cam.project(q))
            && strings.len() < strings.capacity()
        {
            strings.push([p, q]);
        }
    };
    let mains = ((2.0 * ib / STRING_SPACING_M) as usize).min(MAX_STRINGS);
    for j in 1..mains {
        let y = -ib + j as f64 * STRING_SPACING_M;
        let half = ia * (1.0 - (y / ib).powi(2)).max(0.0).sqrt();
        push(
            racket.face_point(-half, y),
            racket.face_point(half, y),
            &mut out.strings,
        );
    }
    let crosses = ((2.0 * ia / STRING_SPACING_M) as usize).min(MAX_STRINGS);
    for j in 1..crosses {
        let x = -ia + j as f64 * STRING_SPACING_M;
        let half = ib * (1.0 - (x / ia).powi(2)).max(0.0).sqrt();
        push(
            racket.face_point(x, -half),
            racket.face_point(x, half),
            &mut out.strings,
        );
    }
    let mut lo = out.rim[0];
    let mut hi = out.rim[0];
    for p in out.rim.iter().chain(&[s0, s1, g1]) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let centre = marker.centre();
    let scale = f64::from(MARKER_BITS + 2 * MARKER_QUIET_BITS) / f64::from(MARKER_BITS);
    let mut marker_ok = true;
    for k in 0..4 {
        let outer = centre + (marker.corners[k] - centre) * scale;
        match (cam.project(marker.corners[k]), cam.project(outer)) {
            (Some(p), Some(o)) => {
                out.marker[k] = p;
                out.marker_outer[k] = o;
                lo = lo.min(o);
                hi = hi.max(o);
            }
            _ => marker_ok = false,
        }
    }
    out.marker_visible = marker_ok;
    out.marker_front = marker.normal().dot(cam.centre() - centre) > 0.0;
    let half_width = f64::from(out.grip_px.max(out.rim_px)) / 2.0 + 1.0;
    out.bbox_min = lo - DVec2::splat(half_width);
    out.bbox_max = hi + DVec2::splat(half_width);
    out.visible = true;
}

/// Strings, rim, shaft and grip; in `mask` mode all in 255 without anti-aliasing.
fn paint_racket_body(
    img: &mut BoxedRefMut<'_, Mat>,
    g: &RacketPx,
    poly: &mut Vector<Point>,
    mask: bool,
) -> opencv::Result<()> {
    let (line_type, colour): (i32, fn([f64; 3]) -> Scalar) = if mask {
        (imgproc::LINE_8, |_| Scalar::all(255.0))
    } else {
        (imgproc::LINE_AA, scalar)
    };
    for s in &g.strings {
        imgproc::line(
            img,
            fixed(s[0]),
            fixed(s[1]),
            colour(STRING_BGR),
            1,
            line_type,
            SHIFT,
        )?;
    }
    poly.clear();
    for p in &g.rim {
        poly.push(fixed(*p));
    }
    imgproc::polylines(
        img,
        &*poly,
        true,
        colour(RIM_BGR),
        g.rim_px,
        line_type,
        SHIFT,
    )?;
    if !mask && g.rim_px >= 3 {
        imgproc::polylines(
            img,
            &*poly,
            true,
            colour(RIM_HIGHLIGHT_BGR),
            g.rim_px / 3,
            line_type,
            SHIFT,
        )?;
    }
    imgproc::line(
        img,
        fixed(g.shaft[0]),
        fixed(g.shaft[1]),
        colour(SHAFT_BGR),
        g.shaft_px,
        line_type,
        SHIFT,
    )?;
    imgproc::line(
        img,
        fixed(g.grip[0]),
        fixed(g.grip[1]),
        colour(GRIP_BGR),
        g.grip_px,
        line_type,
        SHIFT,
    )?;
    Ok(())
}

/// Any unit vector perpendicular to `axis` and a second completing the right-handed pair.
fn perpendiculars(axis: DVec3) -> (DVec3, DVec3) {
    let helper = if axis.z.abs() < 0.9 {
        DVec3::Z
    } else {
        DVec3::X
    };
    let u = axis.cross(helper).normalize();
    (u, axis.cross(u))
}

fn project_shuttle(cam: &PinholeCamera, shuttle: &Shuttle, out: &mut ShuttlePx) {
    out.visible = false;
    let cork_cam = cam.to_camera(shuttle.cork);
    out.depth_m = cork_cam.z;
    let Some(cork) = cam.project_camera_point(cork_cam) else {
        return;
    };
    let axis = shuttle.axis.normalize_or(DVec3::Z);
    let (u, v) = perpendiculars(axis);
    let ring = |offset: f64, radius: f64, k: usize| {
        let phi = std::f64::consts::TAU * k as f64 / FEATHERS as f64;
        shuttle.cork + axis * offset + (u * phi.cos() + v * phi.sin()) * radius
    };
    let thread_offset = SKIRT_BASE_OFFSET_M + 0.45 * (SKIRT_TIP_OFFSET_M - SKIRT_BASE_OFFSET_M);
    let thread_radius = SKIRT_BASE_RADIUS_M + 0.45 * (SKIRT_TIP_RADIUS_M - SKIRT_BASE_RADIUS_M);
    for k in 0..FEATHERS {
        let (Some(b), Some(t), Some(th)) = (
            cam.project(ring(SKIRT_BASE_OFFSET_M, SKIRT_BASE_RADIUS_M, k)),
            cam.project(ring(SKIRT_TIP_OFFSET_M, SKIRT_TIP_RADIUS_M, k)),
            cam.project(ring(thread_offset, thread_radius, k)),
        ) else {
            return;
        };
        out.base[k] = b;
        out.tip[k] = t;
        out.thread[k] = th;
    }
    out.hull_scratch.clear();
    out.hull_scratch.extend_from_slice(&out.base);
    out.hull_scratch.extend_from_slice(&out.tip);
    convex_hull(&mut out.hull_scratch, &mut out.hull);
    // Silhouette of a sphere: a cone of half-angle asin(r / distance).
    let dist = cork_cam.length();
    out.cork = cork;
    out.cork_radius_px = cam.fx() * CORK_RADIUS_M
        / (dist * dist - CORK_RADIUS_M * CORK_RADIUS_M)
            .max(1e-12)
            .sqrt();
    out.visible = true;
}

/// Andrew's monotone chain; `pts` is sorted in place, the hull (counter-clockwise in image
/// coordinates' sense of orientation) goes to `hull`. No allocation once capacities suffice.
fn convex_hull(pts: &mut [DVec2], hull: &mut Vec<DVec2>) {
    hull.clear();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    for &p in pts.iter() {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    let lower = hull.len() + 1;
    for &p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    hull.pop();
}

fn paint_shuttle(
    img: &mut BoxedRefMut<'_, Mat>,
    g: &ShuttlePx,
    poly: &mut Vector<Point>,
) -> opencv::Result<()> {
    if !g.visible {
        return Ok(());
    }
    poly.clear();
    for p in &g.hull {
        poly.push(fixed(*p));
    }
    if poly.len() >= 3 {
        imgproc::fill_convex_poly(img, &*poly, scalar(SKIRT_BGR), imgproc::LINE_AA, SHIFT)?;
    }
    for k in 0..FEATHERS {
        imgproc::line(
            img,
            fixed(g.base[k]),
            fixed(g.tip[k]),
            scalar(FEATHER_BGR),
            1,
            imgproc::LINE_AA,
            SHIFT,
        )?;
    }
    for (ring, colour) in [(&g.tip, FEATHER_BGR), (&g.thread, THREAD_BGR)] {
        poly.clear();
        for p in ring.iter() {
            poly.push(fixed(*p));
        }
        imgproc::polylines(
            img,
            &*poly,
            true,
            scalar(colour),
            1,
            imgproc::LINE_AA,
            SHIFT,
        )?;
    }
    // The cork goes on top: vision must always see it whole. (In reality the skirt hides
    // part of it when seen from the feather side; the tracker's job is the same either way.)
    let cork = [
        f64::from(CORK_BGR[0]),
        f64::from(CORK_BGR[1]),
        f64::from(CORK_BGR[2]),
    ];
    let radius = (g.cork_radius_px * ONE).round().clamp(ONE, 1.0e6) as i32;
    imgproc::circle(
        img,
        fixed(g.cork),
        radius,
        scalar(cork),
        imgproc::FILLED,
        imgproc::LINE_AA,
        SHIFT,
    )
}

/// Both output images hold exactly `width x height` BGR8 pixels, else the error naming the
/// camera: the one size check of every renderer (the stereo pair and the calibration board).
pub(crate) fn check_buffers(
    width: usize,
    height: usize,
    left: &[u8],
    right: &[u8],
) -> Result<(), RenderError> {
    let expected = width * height * 3;
    for (camera, buf) in [("left", left), ("right", right)] {
        if buf.len() != expected {
            return Err(RenderError::BufferSize {
                camera,
                expected,
                got: buf.len(),
                width: width as u32,
                height: height as u32,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convex_hull_of_a_square_with_inner_points() {
        let mut pts = vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(0.5, 0.5),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
            DVec2::new(0.2, 0.7),
        ];
        let mut hull = Vec::new();
        convex_hull(&mut pts, &mut hull);
        assert_eq!(hull.len(), 4);
        for corner in [DVec2::ZERO, DVec2::X, DVec2::ONE, DVec2::Y] {
            assert!(hull.contains(&corner));
        }
    }
}
