//! The stage's pure core: one stereo frame in, racket and shuttle positions out.

use std::path::Path;

use glam::{DVec2, DVec3};
use myoflow_model::{DescriptionError, Robot};
use myoflow_schema::{FrameHeader, Observation, PixelFormat, Targets};
use nalgebra::{Matrix3, Matrix3x4};
use opencv::boxed_ref::BoxedRef;
use opencv::core::{self, Mat};

use crate::cost::{Clock, PartCosts};
use crate::geometry::{self, Pose};
use crate::marker::MarkerDetector;
use crate::racket::{RacketError, RacketGeometry};
use crate::search::Search;
use crate::shuttle::{CorkThresholds, ShuttleDetector};
use myoflow_camera_model::{CalibrationError, PinholeCamera, StereoCalibration};

/// Tunable settings; the defaults suit the Kengoro head cameras at 960x540.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TriangulatorParams {
    /// Largest Sampson distance of a left/right pair (every marker corner, the cork), px.
    /// A true match on this rig is within ~0.3 px; a wrong match (another blob, a mismatched
    /// corner, a camera knocked out of calibration) is off by many.
    pub epipolar_max_px: f64,
    /// Largest mean reprojection error of the fitted marker square, px: catches corner sets
    /// that are each on their epipolar lines but do not form the printed square.
    pub marker_max_reprojection_px: f64,
    /// Widest the marker's outer edges may be in either image, px: a sharp edge is 1-2 px,
    /// motion blur widens it by the smear, and corners on smeared edges are off by enough
    /// that the 0.2 m lever to the face centre makes centimetres of them.
    pub marker_max_edge_width_px: f64,
    /// Largest reprojection ratio of the best marker pose to the other planar solution when
    /// they place the face apart (`StepReport::marker_ambiguity`).
    pub marker_max_ambiguity: f64,
    /// Window margin around the predicted marker beyond what its own size (1.25 sides: the
    /// half-diagonal, quiet zone and detector border) and its motion (twice the last frame's)
    /// already give, px: a floor for tiny markers.
    pub marker_window_margin_px: f64,
    /// Half side of the window around the predicted cork, px (grown for large corks and
    /// fast motion).
    pub shuttle_window_half_px: f64,
    /// Lower HSV bound of the cork colour (OpenCV 8-bit: H 0..180, S, V 0..255).
    pub shuttle_hsv_lower: [f64; 3],
    /// Upper HSV bound of the cork colour.
    pub shuttle_hsv_upper: [f64; 3],
    /// Fewest pixels a cork may cover, px² (the 13 mm cork covers ~40 px² at 3 m).
    pub shuttle_min_area_px: f64,
    /// Farthest the racket's marker gets from the eyes, m (the arm's reach): with the marker
    /// size and the focal length, how small the marker can appear facing the eyes, hence
    /// how far a whole image may be shrunk for the lost-marker search before the first find.
    pub racket_max_depth_m: f64,
    /// Nearest depth the racket is searched at along the other image's epipolar band, m.
    pub min_depth_m: f64,
    /// Farthest depth of that band, m.
    pub max_depth_m: f64,
    /// Corner noise assumed when propagating it to the face centre, px.
    pub corner_sigma_px: f64,
    /// Largest expected error of the face centre (`StepReport::racket_sigma_m`), m: beyond
    /// it the marker is too small or too face-on in the images to place a point 0.2 m away.
    pub racket_max_sigma_m: f64,
    /// Gauss-Newton iterations refining the marker pose on the stereo reprojection error
    /// (0 = the rigid fit to the triangulated corners only).
    pub marker_pose_iterations: usize,
}

impl Default for TriangulatorParams {
    fn default() -> Self {
        Self {
            epipolar_max_px: 2.0,
            marker_max_reprojection_px: 2.0,
            marker_max_edge_width_px: 3.0,
            marker_max_ambiguity: 0.8,
            marker_window_margin_px: 8.0,
            shuttle_window_half_px: 60.0,
            // The cork's BGR (60, 140, 230) is H 14, S 188, V 230; the saturation bound sits
            // half-way to the white skirt so anti-aliased edges split evenly.
            shuttle_hsv_lower: [5.0, 100.0, 90.0],
            shuttle_hsv_upper: [25.0, 255.0, 255.0],
            shuttle_min_area_px: 12.0,
            // The racket on the arm is 0.3-1.2 m from the eyes; the band covers more.
            min_depth_m: 0.2,
            // Shoulder to racket face is under 1 m; the eyes sit 0.23 m above the shoulder.
            racket_max_depth_m: 1.5,
            max_depth_m: 4.0,
            marker_pose_iterations: 5,
            corner_sigma_px: 0.3,
            racket_max_sigma_m: 0.01,
        }
    }
}

/// Why the stage could not start or could not read a frame.
#[derive(Debug, thiserror::Error)]
pub enum TriangulationError {
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error(transparent)]
    Robot(#[from] DescriptionError),
    #[error(transparent)]
    Racket(#[from] RacketError),
    #[error("parameter `{name}` is invalid: {reason}")]
    Params { name: &'static str, reason: String },
    #[error(
        "frame {sequence}: {problem} (the calibration expects {width}x{height} BGR8, stride >= {min_stride} bytes)"
    )]
    Frame {
        sequence: u64,
        problem: String,
        width: u32,
        height: u32,
        min_stride: usize,
    },
    #[error("OpenCV failed while {what}: {source}")]
    OpenCv {
        what: &'static str,
        #[source]
        source: opencv::Error,
    },
}

fn cv(what: &'static str) -> impl FnOnce(opencv::Error) -> TriangulationError {
    move |source| TriangulationError::OpenCv { what, source }
}

/// What the last [`Triangulator::step`] did, for tests, logs and statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    /// How the marker was searched in the left and right image.
    pub marker_search: [Search; 2],
    /// How the cork was searched in the left and right image.
    pub shuttle_search: [Search; 2],
    /// Marker corners as detected (raw pixels, OpenCV order), per camera.
    pub marker_px: [Option<[DVec2; 4]>; 2],
    /// Widest outer edge of the marker per camera, px (NaN when not found): motion blur.
    pub marker_edge_width_px: [f64; 2],
    /// Cork centroid as detected (raw pixels), per camera.
    pub shuttle_px: [Option<DVec2>; 2],
    /// Worst Sampson distance over the marker's four corners, px (NaN unless seen twice).
    pub marker_epipolar_px: f64,
    /// Sampson distance of the cork pair, px (NaN unless seen twice).
    pub shuttle_epipolar_px: f64,
    /// Expected error of the racket face centre from the marker's pose, m (see
    /// `TriangulatorParams::racket_max_sigma_m`; NaN unless a pose was fitted).
    pub racket_sigma_m: f64,
    /// Reprojection error of the best marker pose over that of the other planar solution,
    /// when the two place the face centre apart (0 when they agree); near 1 = ambiguous.
    pub marker_ambiguity: f64,
    /// Fitted marker pose in the base frame (columns of the rotation: marker x, y, normal),
    /// whenever one was fitted, also when the checks then refused it.
    pub marker_pose: Option<(glam::DMat3, DVec3)>,
    /// Whether this frame found the marker again after it was lost in both images.
    pub marker_reacquired: bool,
    /// Whether this frame found the cork again after it was lost in both images.
    pub shuttle_reacquired: bool,
    /// Time per part, ns (0 without a clock).
    pub costs: PartCosts,
}

/// Counts since start-up, for the stage summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackCounts {
    /// Times the marker was found again (whole-image search) after being lost in both
    /// images, the first acquisition not counted.
    pub marker_reacquisitions: u64,
    /// The same for the cork.
    pub shuttle_reacquisitions: u64,
}

/// A vetted marker pose: the face centre it places, m, and its reprojection error, px.
struct MarkerPose {
    face: DVec3,
    reprojection_px: f64,
}

/// Racket face and shuttle from stereo frames.
pub struct Triangulator {
    cameras: [PinholeCamera; 2],
    /// P = K [R | t] of both cameras, computed once: what DLT triangulation takes.
    projections: [Matrix3x4<f64>; 2],
    fundamental: Matrix3<f64>,
    width: u32,
    height: u32,
    racket: RacketGeometry,
    params: TriangulatorParams,
    markers: MarkerDetector,
    shuttle: ShuttleDetector,
    report: StepReport,
    clock: Clock,
}

impl Triangulator {
    /// Builds the detectors and every buffer a frame needs.
    pub fn new(
        rig: &StereoCalibration,
        racket: &RacketGeometry,
        params: TriangulatorParams,
    ) -> Result<Self, TriangulationError> {
        check_params(&params)?;
        let (w, h) = (
            i32::try_from(rig.image_width).map_err(|_| size_err("image_width"))?,
            i32::try_from(rig.image_height).map_err(|_| size_err("image_height"))?,
        );
        let cameras = rig.cameras();
        let focal_px = cameras
            .iter()
            .map(|c| c.fx().min(c.fy()))
            .fold(f64::INFINITY, f64::min);
        let markers = MarkerDetector::new(
            racket.dictionary,
            racket.marker_id,
            params.marker_window_margin_px,
            w,
            h,
            focal_px * racket.marker_side_m / params.racket_max_depth_m,
            cameras,
        )
        .map_err(cv("setting up the ArUco detector"))?;
        let shuttle = ShuttleDetector::new(
            CorkThresholds {
                lower: params.shuttle_hsv_lower,
                upper: params.shuttle_hsv_upper,
                min_area_px: params.shuttle_min_area_px,
            },
            params.shuttle_window_half_px,
            w,
            h,
        )
        .map_err(cv("allocating the cork detector's images"))?;
        Ok(Self {
            cameras,
            projections: rig.projection_matrices(),
            fundamental: rig.fundamental(),
            width: rig.image_width,
            height: rig.image_height,
            racket: racket.clone(),
            params,
            markers,
            shuttle,
            report: StepReport::default(),
            clock: Clock::NONE,
        })
    }

    /// Times each frame's parts with `clock` (`StepReport::costs`). Without one (the
    /// default: lockstep, tests) every cost is 0; the results never depend on it.
    pub fn set_clock(&mut self, clock: Clock) {
        self.clock = clock;
    }

    /// Reacquisition counts since start-up.
    pub fn counts(&self) -> TrackCounts {
        TrackCounts {
            marker_reacquisitions: self.markers.reacquisitions(),
            shuttle_reacquisitions: self.shuttle.reacquisitions(),
        }
    }

    /// The whole-image searches' downscaling, marker (the last one run; 0 = none yet) and
    /// cork (1 = full resolution).
    pub fn full_frame_scales(&self) -> [i32; 2] {
        [self.markers.last_scale(), self.shuttle.scale()]
    }

    /// Reads the calibration file and the robot description, then [`Triangulator::new`].
    pub fn from_files(
        calibration: &Path,
        robot: &Path,
        params: TriangulatorParams,
    ) -> Result<Self, TriangulationError> {
        let rig = StereoCalibration::load(calibration)?;
        let robot = Robot::load(robot)?;
        let racket = RacketGeometry::from_robot(&robot)?;
        Self::new(&rig, &racket, params)
    }

    /// The settings in use.
    pub fn params(&self) -> &TriangulatorParams {
        &self.params
    }

    /// The cameras in the base frame (left, right).
    pub fn cameras(&self) -> &[PinholeCamera; 2] {
        &self.cameras
    }

    /// What the last step did.
    pub fn last_report(&self) -> &StepReport {
        &self.report
    }

    /// Forgets where the racket and shuttle were (after a gap in the frame stream).
    pub fn reset(&mut self) {
        self.markers.reset();
        self.shuttle.reset();
    }

    /// [`Triangulator::step`] on the stereo payload as the camera publishes it: the left
    /// image followed by the right one, `header.image_bytes()` each.
    pub fn step_payload(
        &mut self,
        header: &FrameHeader,
        payload: &[u8],
        out: &mut Targets,
    ) -> Result<(), TriangulationError> {
        let n = header.image_bytes();
        if payload.len() < 2 * n {
            self.not_seen(header, out);
            return Err(self.frame_err(
                header,
                format!(
                    "the payload holds {} bytes, two images of {}x{} rows of {} bytes need {}",
                    payload.len(),
                    header.width,
                    header.height,
                    header.stride,
                    2 * n
                ),
            ));
        }
        let (left, right) = payload.split_at(n);
        self.step(header, left, &right[..n], out)
    }

    /// Detects and triangulates the racket face centre and the cork in one stereo frame
    /// (BGR8 images with the header's stride, wrapped in place) and writes `out`: the
    /// observations, the frame's sequence and mean capture time, and the header's tick and
    /// trace (its `seq` and `publish_ns` belong to the publisher and are left alone).
    /// On an error both observations are "not seen".
    pub fn step(
        &mut self,
        header: &FrameHeader,
        left: &[u8],
        right: &[u8],
        out: &mut Targets,
    ) -> Result<(), TriangulationError> {
        self.not_seen(header, out);
        self.report = StepReport {
            marker_epipolar_px: f64::NAN,
            shuttle_epipolar_px: f64::NAN,
            marker_ambiguity: f64::NAN,
            marker_edge_width_px: [f64::NAN; 2],
            racket_sigma_m: f64::NAN,
            ..StepReport::default()
        };
        self.check_frame(header, left, right)?;
        let (w, h, stride) = (
            self.width as i32,
            self.height as i32,
            header.stride as usize,
        );
        let images = [
            wrap_bgr(left, w, h, stride)?,
            wrap_bgr(right, w, h, stride)?,
        ];
        let clock = self.clock;
        let t0 = clock.now_ns();
        let before = self.counts();
        let markers = self
            .markers
            .detect_pair(
                [&images[0], &images[1]],
                &self.cameras,
                self.depth_range(),
                clock,
            )
            .map_err(cv("detecting the ArUco marker"))?;
        let t1 = clock.now_ns();
        let shuttles = self
            .shuttle
            .detect_pair([&images[0], &images[1]], &self.cameras, self.depth_range())
            .map_err(cv("thresholding the cork"))?;
        let t2 = clock.now_ns();
        for cam in 0..2 {
            self.report.marker_px[cam] = markers[cam].0.map(|f| f.corners);
            self.report.marker_edge_width_px[cam] =
                markers[cam].0.map_or(f64::NAN, |f| f.edge_width_px);
            self.report.marker_search[cam] = markers[cam].1;
            self.report.shuttle_px[cam] = shuttles[cam].0;
            self.report.shuttle_search[cam] = shuttles[cam].1;
        }
        let after = self.counts();
        self.report.marker_reacquired = after.marker_reacquisitions > before.marker_reacquisitions;
        self.report.shuttle_reacquired =
            after.shuttle_reacquisitions > before.shuttle_reacquisitions;
        out.racket = self.racket_observation();
        out.shuttle = self.shuttle_observation();
        let t3 = clock.now_ns();
        let refine = self.markers.refine_ns();
        self.report.costs = PartCosts {
            detection_ns: t1.saturating_sub(t0).saturating_sub(refine),
            refinement_ns: refine,
            triangulation_ns: t3.saturating_sub(t2),
            cork_ns: t2.saturating_sub(t1),
        };
        Ok(())
    }

    fn racket_observation(&mut self) -> Observation {
        let [l, r] = self.report.marker_px;
        let mut obs = Observation {
            detections: u32::from(l.is_some()) + u32::from(r.is_some()),
            ..Observation::default()
        };
        let (Some(l), Some(r)) = (l, r) else {
            return obs;
        };
        let [wl, wr] = self.report.marker_edge_width_px;
        if !(within(wl, self.params.marker_max_edge_width_px)
            && within(wr, self.params.marker_max_edge_width_px))
        {
            return obs;
        }
        let undistort = |cam: &PinholeCamera, c: [DVec2; 4]| c.map(|p| cam.undistort_pixel(p));
        let pixels = [
            undistort(&self.cameras[0], l),
            undistort(&self.cameras[1], r),
        ];
        // A NaN (degenerate input) must win, so that it fails the check below.
        let worst = pixels[0]
            .iter()
            .zip(&pixels[1])
            .map(|(l, r)| geometry::sampson_px(&self.fundamental, *l, *r))
            .fold(0.0, |a: f64, b| if b.is_nan() || b > a { b } else { a });
        self.report.marker_epipolar_px = worst;
        if !within(worst, self.params.epipolar_max_px) {
            return obs;
        }
        let p = [&self.projections[0], &self.projections[1]];
        let mut corners = [DVec3::ZERO; 4];
        for (k, c) in corners.iter_mut().enumerate() {
            match geometry::triangulate(p, [pixels[0][k], pixels[1][k]]) {
                Some(x) if self.in_front(x) => *c = x,
                _ => return obs,
            }
        }
        let Some(fit) = geometry::fit_rigid(&self.racket.corners_marker, &corners) else {
            return obs;
        };
        let Some(pose) = self.marker_pose(fit, &pixels, &corners) else {
            return obs;
        };
        obs.position_m = pose.face.to_array();
        obs.reprojection_px = pose.reprojection_px;
        obs.valid = 1;
        obs
    }

    /// Refines the marker pose from the rigid fit and from its mirrored tilt (a small planar
    /// target has two poses that explain its images almost equally: tilted towards or away
    /// from the line of sight), keeps the better, and vets it: reprojection, ambiguity and
    /// the expected error at the face centre. Fills the report's pose diagnostics.
    /// `corners`: the four corners triangulated on their own (base frame, m), whose
    /// reprojection error is the floor no pose can go under (see `ambiguity`).
    fn marker_pose(
        &mut self,
        fit: Pose,
        pixels: &[[DVec2; 4]; 2],
        corners: &[DVec3; 4],
    ) -> Option<MarkerPose> {
        let model = &self.racket.corners_marker;
        let offset = self.racket.face_offset_marker;
        let eyes = (self.cameras[0].centre() + self.cameras[1].centre()) / 2.0;
        let mut candidates = [None, None];
        for (slot, start) in candidates
            .iter_mut()
            .zip([Some(fit), geometry::mirrored_tilt(&fit, eyes)])
        {
            *slot = start.map(|start| {
                let pose = geometry::refine_pose(
                    &self.cameras,
                    model,
                    pixels,
                    start,
                    self.params.marker_pose_iterations,
                );
                let e = geometry::pose_reprojection_px(&self.cameras, model, pixels, &pose);
                (pose, e)
            });
        }
        let (best, other) = match candidates {
            [Some(a), Some(b)] if b.1 < a.1 => (b, Some(a)),
            [Some(a), b] => (a, b),
            [None, Some(b)] => (b, None),
            [None, None] => return None,
        };
        let (pose, reprojection_px) = best;
        let face = pose.apply(offset);
        // Ambiguous: the other solution explains the pixels nearly as well and puts the face
        // somewhere else (when both starts converge to one pose it is not ambiguous).
        self.report.marker_ambiguity = match other {
            Some((o, e)) if (o.apply(offset) - face).length() > self.params.racket_max_sigma_m => {
                let floor = self.free_reprojection_px(corners, pixels);
                ambiguity(reprojection_px, e, floor)
            }
            _ => 0.0,
        };
        let (jtj, _) = geometry::normal_equations(&self.cameras, model, pixels, &pose)?;
        let sigma = geometry::point_sigma_m(&jtj, &pose, offset, self.params.corner_sigma_px);
        self.report.racket_sigma_m = sigma;
        self.report.marker_pose = Some((pose.rotation, pose.origin));
        let ok = within(reprojection_px, self.params.marker_max_reprojection_px)
            && within(
                self.report.marker_ambiguity,
                self.params.marker_max_ambiguity,
            )
            && within(sigma, self.params.racket_max_sigma_m)
            && pose_is_sane(&pose);
        ok.then_some(MarkerPose {
            face,
            reprojection_px,
        })
    }

    /// Mean reprojection error of `corners` triangulated each on its own (base frame, m)
    /// against `pixels` (undistorted), px: what the two images disagree by along the epipolar
    /// direction (a calibration error, a shifted image), which no 3D point, so no pose,
    /// explains away.
    fn free_reprojection_px(&self, corners: &[DVec3; 4], pixels: &[[DVec2; 4]; 2]) -> f64 {
        let mut sum = 0.0;
        for (cam, obs) in self.cameras.iter().zip(pixels) {
            for (c, u) in corners.iter().zip(obs) {
                match cam.project_undistorted(*c) {
                    Some(q) => sum += (q - *u).length(),
                    None => return f64::NAN,
                }
            }
        }
        sum / 8.0
    }

    fn shuttle_observation(&mut self) -> Observation {
        let [l, r] = self.report.shuttle_px;
        let mut obs = Observation {
            detections: u32::from(l.is_some()) + u32::from(r.is_some()),
            ..Observation::default()
        };
        let (Some(l), Some(r)) = (l, r) else {
            return obs;
        };
        let px = [
            self.cameras[0].undistort_pixel(l),
            self.cameras[1].undistort_pixel(r),
        ];
        let d = geometry::sampson_px(&self.fundamental, px[0], px[1]);
        self.report.shuttle_epipolar_px = d;
        if !within(d, self.params.epipolar_max_px) {
            return obs;
        }
        let p = [&self.projections[0], &self.projections[1]];
        let Some(x) = geometry::triangulate(p, px).filter(|x| self.in_front(*x)) else {
            return obs;
        };
        obs.position_m = x.to_array();
        obs.reprojection_px = geometry::reprojection_px(&self.cameras, x, px);
        obs.valid = 1;
        obs
    }

    fn depth_range(&self) -> (f64, f64) {
        (self.params.min_depth_m, self.params.max_depth_m)
    }

    fn in_front(&self, x: DVec3) -> bool {
        self.cameras.iter().all(|c| c.depth(x) > 0.0)
    }

    /// Frame bookkeeping and both observations "not seen".
    fn not_seen(&self, header: &FrameHeader, out: &mut Targets) {
        out.header.tick = header.header.tick;
        out.header.trace = header.header.trace;
        out.frame_sequence = header.sequence;
        let [a, b] = header.capture_ns;
        out.capture_ns = ((u128::from(a) + u128::from(b)) / 2) as u64;
        out.racket = Observation::default();
        out.shuttle = Observation::default();
    }

    fn frame_err(&self, header: &FrameHeader, problem: String) -> TriangulationError {
        TriangulationError::Frame {
            sequence: header.sequence,
            problem,
            width: self.width,
            height: self.height,
            min_stride: self.width as usize * 3,
        }
    }

    fn check_frame(
        &self,
        header: &FrameHeader,
        left: &[u8],
        right: &[u8],
    ) -> Result<(), TriangulationError> {
        if header.pixel_format != PixelFormat::BGR8 {
            return Err(self.frame_err(
                header,
                format!("pixel format {} is not BGR8", header.pixel_format.0),
            ));
        }
        if (header.width, header.height) != (self.width, self.height) {
            return Err(self.frame_err(
                header,
                format!("the images are {}x{}", header.width, header.height),
            ));
        }
        let row = self.width as usize * 3;
        let stride = header.stride as usize;
        if stride < row {
            return Err(self.frame_err(header, format!("the stride is {stride} bytes")));
        }
        let need = (self.height as usize - 1) * stride + row;
        for (camera, img) in [("left", left), ("right", right)] {
            if img.len() < need {
                return Err(self.frame_err(
                    header,
                    format!(
                        "the {camera} image holds {} bytes, {need} needed",
                        img.len()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A BGR8 image buffer as an OpenCV `Mat` header over the same bytes: no copy.
fn wrap_bgr(
    buf: &[u8],
    width: i32,
    height: i32,
    stride: usize,
) -> Result<BoxedRef<'_, Mat>, TriangulationError> {
    debug_assert!(buf.len() >= (height as usize - 1) * stride + width as usize * 3);
    // SAFETY: `check_frame` made sure `buf` covers `height` rows of `stride` bytes (the last
    // one at least `width * 3`); the Mat only reads (it is handed out as a `BoxedRef`, which
    // gives no mutable access) and cannot outlive `buf`, whose lifetime the `BoxedRef` carries.
    let mat = unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            height,
            width,
            core::CV_8UC3,
            buf.as_ptr().cast_mut().cast(),
            stride,
        )
    }
    .map_err(cv("wrapping the image buffer"))?;
    Ok(BoxedRef::from(mat))
}

/// `value <= max`, false for NaN: a measure that cannot be computed does not pass.
fn within(value: f64, max: f64) -> bool {
    value <= max
}

/// A rotation that drifted (a diverging refinement on a degenerate view) is not a pose.
/// How nearly the other planar pose (reprojection error `other_px`) explains the pixels as
/// well as the best one (`best_px`): the ratio of what each adds to the `floor_px` that the
/// corners triangulated on their own already leave (in quadrature: a pose's residual is the
/// floor's, across the epipolar lines, plus its own, along them). The plain ratio
/// `best / other` tends to 1 as the floor grows: a fraction of a pixel of calibration error
/// would make every marker look ambiguous, however clearly its shape picks one pose; the
/// floor is not evidence for either pose. A NaN floor (a corner behind a camera) counts as
/// none.
fn ambiguity(best_px: f64, other_px: f64, floor_px: f64) -> f64 {
    let floor = if floor_px.is_finite() { floor_px } else { 0.0 };
    let excess = |e: f64| (e * e - floor * floor).max(0.0).sqrt();
    let (b, o) = (excess(best_px), excess(other_px));
    if o > 0.0 { b / o } else { best_px / other_px }
}

fn pose_is_sane(pose: &Pose) -> bool {
    let r = pose.rotation;
    pose.origin.is_finite()
        && r.is_finite()
        && (r.determinant() - 1.0).abs() < 1e-6
        && (r.transpose() * r - glam::DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|v| v.abs() < 1e-6)
}

fn size_err(node: &'static str) -> TriangulationError {
    TriangulationError::Params {
        name: node,
        reason: "the calibration's image size does not fit an OpenCV int".to_string(),
    }
}

fn check_params(p: &TriangulatorParams) -> Result<(), TriangulationError> {
    let positive = |name: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(TriangulationError::Params {
                name,
                reason: format!("must be a positive number, got {v}"),
            })
        }
    };
    positive("epipolar_max_px", p.epipolar_max_px)?;
    positive("marker_max_reprojection_px", p.marker_max_reprojection_px)?;
    positive("marker_window_margin_px", p.marker_window_margin_px)?;
    positive("marker_max_edge_width_px", p.marker_max_edge_width_px)?;
    positive("marker_max_ambiguity", p.marker_max_ambiguity)?;
    positive("corner_sigma_px", p.corner_sigma_px)?;
    positive("racket_max_sigma_m", p.racket_max_sigma_m)?;
    positive("shuttle_window_half_px", p.shuttle_window_half_px)?;
    positive("shuttle_min_area_px", p.shuttle_min_area_px)?;
    positive("min_depth_m", p.min_depth_m)?;
    positive("racket_max_depth_m", p.racket_max_depth_m)?;
    if !(p.max_depth_m > p.min_depth_m && p.max_depth_m.is_finite()) {
        return Err(TriangulationError::Params {
            name: "max_depth_m",
            reason: format!(
                "must be finite and beyond min_depth_m = {} m, got {}",
                p.min_depth_m, p.max_depth_m
            ),
        });
    }
    let (lo, hi) = (p.shuttle_hsv_lower, p.shuttle_hsv_upper);
    let max = [180.0, 255.0, 255.0];
    if !(0..3).all(|i| lo[i] >= 0.0 && hi[i] <= max[i] && lo[i] <= hi[i]) {
        return Err(TriangulationError::Params {
            name: "shuttle_hsv_lower",
            reason: format!(
                "the HSV range {lo:?}..{hi:?} (with shuttle_hsv_upper) must satisfy 0 <= lower <= upper <= (180, 255, 255)"
            ),
        });
    }
    Ok(())
}
