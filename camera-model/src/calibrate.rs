//! Stereo calibration from chessboard image pairs: pair discovery, corner detection and
//! OpenCV's `calibrateCamera` per camera followed by `stereoCalibrate` refining both
//! cameras and the pair together, producing the
//! [`StereoCalibration`] the triangulation stage reads.
//!
//! It depends on nothing but OpenCV and this crate, so the robot build (without the fake
//! hardware) can calibrate its real eyes.
//!
//! Board images of a stereo pair say nothing about where the pair sits on the robot, so the
//! left camera's pose in the base frame is an input ([`LeftPose`]), usually copied from an
//! existing calibration file.
//!
//! Image pairs follow one naming convention in one directory: `left-<id>.<ext>` and
//! `right-<id>.<ext>`, `<id>` a string of ASCII digits shared by the two images of a pair,
//! `<ext>` one of [`IMAGE_EXTENSIONS`] (any case). Other files are ignored, so the
//! directory may also hold notes or the rig that rendered the images.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec2, DVec3};
use opencv::core::{
    self, Mat, MatTraitConst, MatTraitConstManual, Point2f, Point3f, Size, TermCriteria,
    TermCriteria_Type, Vector,
};
use opencv::{calib3d, imgcodecs, imgproc};

use crate::calibration::StereoCalibration;

/// Extensions of the image files a pair may use (compared case-insensitively).
pub const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "pgm"];

/// Fewest usable pairs accepted by default: each view fixes 6 pose parameters plus its share
/// of the 9 intrinsics per camera; below about eight views the focal length and the
/// distortion trade off against each other and the result depends on chance.
pub const DEFAULT_MIN_PAIRS: usize = 8;

/// Fewest usable pairs accepted at all (OpenCV's own minimum for a full model is 3 views).
pub const ABSOLUTE_MIN_PAIRS: usize = 3;

/// A pair whose stereo reprojection error exceeds this many times the median over all
/// pairs (and [`OUTLIER_FLOOR_PX`]) is taken for a misdetection and dropped once.
const OUTLIER_FACTOR: f64 = 4.0;

/// Per-pair error below which a pair is never called an outlier, px: sub-pixel errors are
/// what good detections look like, whatever the median.
const OUTLIER_FLOOR_PX: f64 = 1.0;

/// A planar chessboard target, described by its inner corners (where four squares meet),
/// which is what OpenCV detects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChessBoard {
    /// Inner corners along a row of the board (squares per row minus one).
    pub inner_cols: u32,
    /// Inner corners along a column of the board (squares per column minus one).
    pub inner_rows: u32,
    /// Side of one square, m; it sets the scale of the recovered baseline.
    pub square_m: f64,
}

impl Default for ChessBoard {
    /// 9 x 6 inner corners (10 x 7 squares) of 25 mm: 0.25 x 0.175 m of squares, large
    /// enough to fill a good part of a 960 x 540 eye image at 0.5-1 m, small enough to be
    /// tilted in front of the head. Odd by even, so the pattern has no 90 degree symmetry.
    fn default() -> Self {
        Self {
            inner_cols: 9,
            inner_rows: 6,
            square_m: 0.025,
        }
    }
}

impl ChessBoard {
    /// Checks the board is one OpenCV can detect and match between the cameras (at least
    /// 3 x 3 inner corners, not square) and has a real size.
    pub fn validate(&self) -> Result<(), CalibrateError> {
        if self.inner_cols < 3
            || self.inner_rows < 3
            || self.inner_cols > 1000
            || self.inner_rows > 1000
        {
            return Err(CalibrateError::Board(format!(
                "{} x {} inner corners: need 3 to 1000 each way",
                self.inner_cols, self.inner_rows
            )));
        }
        if self.inner_cols == self.inner_rows {
            return Err(CalibrateError::Board(format!(
                "{0} x {0} inner corners: a square pattern looks the same turned by 90 degrees, \
                 so its corners cannot be matched between the two cameras; use different counts",
                self.inner_cols
            )));
        }
        if !(self.square_m.is_finite() && self.square_m > 0.0) {
            return Err(CalibrateError::Board(format!(
                "square size {} m: must be a positive length",
                self.square_m
            )));
        }
        Ok(())
    }

    /// Inner corners in total.
    pub fn corner_count(&self) -> usize {
        self.inner_cols as usize * self.inner_rows as usize
    }

    /// Inner corner `(col, row)` in the board's own frame (z = 0 on the printed face), m, in
    /// the order OpenCV reports them: row by row.
    pub fn corners_m(&self) -> Vec<DVec2> {
        (0..self.inner_rows)
            .flat_map(|r| {
                (0..self.inner_cols).map(move |c| {
                    DVec2::new(f64::from(c) * self.square_m, f64::from(r) * self.square_m)
                })
            })
            .collect()
    }
}

/// Where the left camera sits on the robot (board images cannot tell).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeftPose {
    /// Rotation left camera frame -> base frame.
    pub r_base_left: DMat3,
    /// Left optical centre in the base frame, m.
    pub t_base_left: DVec3,
}

impl LeftPose {
    /// The left camera's pose from an existing calibration.
    pub fn of(calibration: &StereoCalibration) -> Self {
        Self {
            r_base_left: calibration.r_base_left,
            t_base_left: calibration.t_base_left,
        }
    }
}

/// The two image files of one pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImagePair {
    /// The digits shared by both names.
    pub id: String,
    /// The left camera's image.
    pub left: PathBuf,
    /// The right camera's image.
    pub right: PathBuf,
}

/// Inner corners found in both images of a pair, in the same board order, raw pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct PairCorners {
    /// The pair's id (see [`ImagePair`]).
    pub id: String,
    /// Corners in the left image, raw (distorted) pixels, px, in [`ChessBoard::corners_m`]
    /// order.
    pub left: Vec<DVec2>,
    /// The same corners in the right image, px.
    pub right: Vec<DVec2>,
}

/// A pair left out of the calibration, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct RejectedPair {
    /// The pair's id (see [`ImagePair`]).
    pub id: String,
    /// Why, for people.
    pub reason: String,
}

/// What [`detect_pairs`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Detections {
    /// Image width shared by every image, px.
    pub width: u32,
    /// Image height shared by every image, px.
    pub height: u32,
    /// Pairs with the whole board found in both images, in id order.
    pub usable: Vec<PairCorners>,
    /// Pairs without, and why.
    pub rejected: Vec<RejectedPair>,
}

/// The calibration and how well it explains the corners.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoFit {
    /// The result, with the left camera's pose on the robot as given.
    pub calibration: StereoCalibration,
    /// RMS reprojection error of the final joint fit (`stereoCalibrate`) over both cameras,
    /// px.
    pub rms_px: f64,
    /// RMS reprojection error of the left camera's own `calibrateCamera` fit (the start of
    /// the joint fit), px.
    pub left_rms_px: f64,
    /// The same for the right camera, px.
    pub right_rms_px: f64,
    /// Ids of the pairs the calibration used.
    pub used: Vec<String>,
    /// Pairs dropped as outliers after a first fit (their reprojection error was far above
    /// the others').
    pub outliers: Vec<RejectedPair>,
}

/// Why a calibration could not be made. Every variant about a file names it.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error("{}: cannot read the image directory: {reason}", .path.display())]
    Directory { path: PathBuf, reason: String },
    #[error(
        "{}: no calibration images (expected pairs named left-<digits>.png and right-<digits>.png)",
        .path.display()
    )]
    NoImages { path: PathBuf },
    #[error("{}: has no partner image {partner} in the same directory", .path.display())]
    Unpaired { path: PathBuf, partner: String },
    #[error("{}: another file has the same camera and id ({})", .path.display(), .other.display())]
    Duplicate { path: PathBuf, other: PathBuf },
    #[error("{}: cannot read the image: {reason}", .path.display())]
    Unreadable { path: PathBuf, reason: String },
    #[error(
        "{}: image is {width}x{height} px but {} is {first_width}x{first_height} px; all images must come from the same camera mode",
        .path.display(), .first.display()
    )]
    SizeMismatch {
        path: PathBuf,
        width: u32,
        height: u32,
        first: PathBuf,
        first_width: u32,
        first_height: u32,
    },
    #[error(
        "{}: only {used} usable pair(s), need at least {required}{}",
        .path.display(), rejected_summary(.rejected)
    )]
    TooFewPairs {
        path: PathBuf,
        used: usize,
        required: usize,
        rejected: Vec<RejectedPair>,
    },
    #[error("board: {0}")]
    Board(String),
    #[error("{}: the images do not give a usable calibration: {reason}", .path.display())]
    Degenerate { path: PathBuf, reason: String },
    #[error("OpenCV failed while {what}: {source}")]
    OpenCv {
        what: &'static str,
        #[source]
        source: opencv::Error,
    },
}

fn rejected_summary(rejected: &[RejectedPair]) -> String {
    if rejected.is_empty() {
        return String::new();
    }
    let listed: Vec<String> = rejected
        .iter()
        .take(5)
        .map(|r| format!("{}: {}", r.id, r.reason))
        .collect();
    let more = if rejected.len() > 5 {
        format!("; and {} more", rejected.len() - 5)
    } else {
        String::new()
    };
    format!(" (rejected {}{more})", listed.join("; "))
}

fn cv(what: &'static str) -> impl FnOnce(opencv::Error) -> CalibrateError {
    move |source| CalibrateError::OpenCv { what, source }
}

/// `left-<id>.<ext>` or `right-<id>.<ext>` -> (is_left, id).
fn parse_name(name: &str) -> Option<(bool, String)> {
    let (stem, ext) = name.rsplit_once('.')?;
    if !IMAGE_EXTENSIONS.iter().any(|e| e.eq_ignore_ascii_case(ext)) {
        return None;
    }
    let (is_left, id) = if let Some(id) = stem.strip_prefix("left-") {
        (true, id)
    } else {
        (false, stem.strip_prefix("right-")?)
    };
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((is_left, id.to_string()))
}

/// Pairs the images of `dir` by the naming convention of this module, ordered by id
/// (numerically, so `left-10` comes after `left-9`).
pub fn find_pairs(dir: &Path) -> Result<Vec<ImagePair>, CalibrateError> {
    let dir_err = |reason: String| CalibrateError::Directory {
        path: dir.to_path_buf(),
        reason,
    };
    if !dir.is_dir() {
        return Err(dir_err(if dir.exists() {
            "not a directory".to_string()
        } else {
            "no such directory".to_string()
        }));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| dir_err(e.to_string()))?;
    // id -> (left, right)
    let mut found: BTreeMap<(usize, String), (Option<PathBuf>, Option<PathBuf>)> = BTreeMap::new();
    for entry in entries {
        let entry = entry.map_err(|e| dir_err(e.to_string()))?;
        let name = entry.file_name();
        let Some((is_left, id)) = name.to_str().and_then(parse_name) else {
            continue;
        };
        let path = entry.path();
        let key = (id.trim_start_matches('0').len(), id);
        let slot = found.entry(key).or_default();
        let side = if is_left { &mut slot.0 } else { &mut slot.1 };
        if let Some(other) = side {
            // Report in a stable order whatever order the directory lists them in.
            let (a, b) = if *other < path {
                (path, other.clone())
            } else {
                (other.clone(), path)
            };
            return Err(CalibrateError::Duplicate { path: a, other: b });
        }
        *side = Some(path);
    }
    if found.is_empty() {
        return Err(CalibrateError::NoImages {
            path: dir.to_path_buf(),
        });
    }
    found
        .into_iter()
        .map(|((_, id), pair)| match pair {
            (Some(left), Some(right)) => Ok(ImagePair { id, left, right }),
            (Some(path), None) => Err(CalibrateError::Unpaired {
                path,
                partner: format!("right-{id}.<ext>"),
            }),
            (None, Some(path)) => Err(CalibrateError::Unpaired {
                path,
                partner: format!("left-{id}.<ext>"),
            }),
            (None, None) => unreachable!("a slot is only made for a file"),
        })
        .collect()
}

/// Reads one image as grey levels.
pub fn read_grey(path: &Path) -> Result<Mat, CalibrateError> {
    let unreadable = |reason: String| CalibrateError::Unreadable {
        path: path.to_path_buf(),
        reason,
    };
    let name = path
        .to_str()
        .ok_or_else(|| unreadable("the path is not valid UTF-8".to_string()))?;
    // imread says nothing about why it failed; tell a missing or unreadable file apart from
    // one OpenCV cannot decode.
    std::fs::File::open(path).map_err(|e| unreadable(e.to_string()))?;
    let img =
        imgcodecs::imread(name, imgcodecs::IMREAD_GRAYSCALE).map_err(|e| unreadable(e.message))?;
    if img.empty() {
        return Err(unreadable(
            "not an image OpenCV can decode (corrupt or not PNG/JPEG/BMP/TIFF/PGM)".to_string(),
        ));
    }
    Ok(img)
}

fn term(count: i32, eps: f64) -> Result<TermCriteria, CalibrateError> {
    TermCriteria::new(
        i32::from(TermCriteria_Type::COUNT) + i32::from(TermCriteria_Type::EPS),
        count,
        eps,
    )
    .map_err(cv("building termination criteria"))
}

/// Finds the board's inner corners in a grey image with sub-pixel refinement, or `None`
/// when the whole board is not found.
pub fn detect_corners(
    grey: &Mat,
    board: &ChessBoard,
) -> Result<Option<Vec<DVec2>>, CalibrateError> {
    let pattern = Size::new(board.inner_cols as i32, board.inner_rows as i32);
    let mut corners = Vector::<Point2f>::new();
    let flags = calib3d::CALIB_CB_ADAPTIVE_THRESH
        | calib3d::CALIB_CB_NORMALIZE_IMAGE
        | calib3d::CALIB_CB_FAST_CHECK;
    let found = calib3d::find_chessboard_corners(grey, pattern, &mut corners, flags)
        .map_err(cv("looking for the chessboard"))?;
    if !found || corners.len() != board.corner_count() {
        return Ok(None);
    }
    // The refinement window must stay inside the four squares around a corner, whose size
    // in pixels varies with distance and tilt: take it from the closest pair of neighbours.
    let pts: Vec<DVec2> = corners
        .iter()
        .map(|p| DVec2::new(f64::from(p.x), f64::from(p.y)))
        .collect();
    let cols = board.inner_cols as usize;
    let mut spacing = f64::INFINITY;
    for (i, p) in pts.iter().enumerate() {
        if (i + 1) % cols != 0 {
            spacing = spacing.min(p.distance(pts[i + 1]));
        }
        if i + cols < pts.len() {
            spacing = spacing.min(p.distance(pts[i + cols]));
        }
    }
    let half = ((spacing * 0.4).floor() as i32).clamp(2, 11);
    imgproc::corner_sub_pix(
        grey,
        &mut corners,
        Size::new(half, half),
        Size::new(-1, -1),
        term(50, 1e-3)?,
    )
    .map_err(cv("refining the corners"))?;
    Ok(Some(
        corners
            .iter()
            .map(|p| DVec2::new(f64::from(p.x), f64::from(p.y)))
            .collect(),
    ))
}

fn size_of(img: &Mat) -> (u32, u32) {
    (img.cols().max(0) as u32, img.rows().max(0) as u32)
}

/// Reads every pair, checks all images share one size, and detects the board in each.
/// A pair is rejected (not an error) when the board is not found whole in either image;
/// `dir` only names the directory in the error.
pub fn detect_pairs(
    dir: &Path,
    pairs: &[ImagePair],
    board: &ChessBoard,
) -> Result<Detections, CalibrateError> {
    board.validate()?;
    let mut first: Option<(PathBuf, u32, u32)> = None;
    let mut usable = Vec::new();
    let mut rejected = Vec::new();
    for pair in pairs {
        let mut found = [None, None];
        for (k, path) in [&pair.left, &pair.right].into_iter().enumerate() {
            let img = read_grey(path)?;
            let (w, h) = size_of(&img);
            match &first {
                None => first = Some((path.clone(), w, h)),
                Some((fp, fw, fh)) if (w, h) != (*fw, *fh) => {
                    return Err(CalibrateError::SizeMismatch {
                        path: path.clone(),
                        width: w,
                        height: h,
                        first: fp.clone(),
                        first_width: *fw,
                        first_height: *fh,
                    });
                }
                Some(_) => {}
            }
            found[k] = detect_corners(&img, board)?;
        }
        match found {
            [Some(left), Some(mut right)] => {
                // findChessboardCorners may start from either end of a board seen at a
                // slant; the grid is symmetric under a half turn, so reversing one list
                // matches the two cameras' corners again.
                let dl = left[left.len() - 1] - left[0];
                let dr = right[right.len() - 1] - right[0];
                if dl.dot(dr) < 0.0 {
                    right.reverse();
                }
                usable.push(PairCorners {
                    id: pair.id.clone(),
                    left,
                    right,
                });
            }
            [l, r] => {
                let missing = match (l.is_none(), r.is_none()) {
                    (true, true) => "both images",
                    (true, false) => "the left image",
                    _ => "the right image",
                };
                rejected.push(RejectedPair {
                    id: pair.id.clone(),
                    reason: format!("board not found whole in {missing}"),
                });
            }
        }
    }
    let Some((_, width, height)) = first else {
        return Err(CalibrateError::NoImages {
            path: dir.to_path_buf(),
        });
    };
    Ok(Detections {
        width,
        height,
        usable,
        rejected,
    })
}

fn mat_to_dmat3(m: &Mat, what: &'static str) -> Result<DMat3, CalibrateError> {
    let mut cols = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            cols[c * 3 + r] = *m.at_2d::<f64>(r as i32, c as i32).map_err(cv(what))?;
        }
    }
    Ok(DMat3::from_cols_array(&cols))
}

fn mat_values(m: &Mat, what: &'static str) -> Result<Vec<f64>, CalibrateError> {
    let mut m64 = Mat::default();
    m.convert_to(&mut m64, core::CV_64F, 1.0, 0.0)
        .map_err(cv(what))?;
    // convert_to allocates a fresh, hence continuous, matrix.
    Ok(m64.data_typed::<f64>().map_err(cv(what))?.to_vec())
}

fn distortion(m: &Mat, what: &'static str, dir: &Path) -> Result<[f64; 5], CalibrateError> {
    let v = mat_values(m, what)?;
    if v.len() < 5 {
        return Err(CalibrateError::Degenerate {
            path: dir.to_path_buf(),
            reason: format!(
                "{what}: OpenCV returned {} distortion coefficients, expected 5",
                v.len()
            ),
        });
    }
    Ok([v[0], v[1], v[2], v[3], v[4]])
}

struct Fit {
    k: [Mat; 2],
    d: [Mat; 2],
    /// Each camera's own `calibrateCamera` RMS error, px.
    rms: [f64; 2],
    stereo_rms: f64,
    r: Mat,
    t: Mat,
    /// RMS error of each pair over its two images, px.
    per_pair_px: Vec<f64>,
}

/// The corners as OpenCV takes them: board points per view, image points per camera.
struct Views {
    objects: Vector<Vector<Point3f>>,
    images: [Vector<Vector<Point2f>>; 2],
}

impl Views {
    fn new(pairs: &[PairCorners], board: &ChessBoard) -> Self {
        let object: Vector<Point3f> = board
            .corners_m()
            .into_iter()
            .map(|p| Point3f::new(p.x as f32, p.y as f32, 0.0))
            .collect();
        let to_cv = |pts: &[DVec2]| -> Vector<Point2f> {
            pts.iter()
                .map(|p| Point2f::new(p.x as f32, p.y as f32))
                .collect()
        };
        Self {
            objects: pairs.iter().map(|_| object.clone()).collect(),
            images: [
                pairs.iter().map(|p| to_cv(&p.left)).collect(),
                pairs.iter().map(|p| to_cv(&p.right)).collect(),
            ],
        }
    }
}

/// Each camera on its own, then the pair with those intrinsics fixed: robust (a bad pair
/// cannot pull the intrinsics), so its per-pair errors are what outliers are judged by.
fn fit_fixed(views: &Views, size: Size) -> Result<Fit, CalibrateError> {
    let mut k = [Mat::default(), Mat::default()];
    let mut d = [Mat::default(), Mat::default()];
    let mut rms = [0.0; 2];
    for cam in 0..2 {
        let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
        rms[cam] = calib3d::calibrate_camera(
            &views.objects,
            &views.images[cam],
            size,
            &mut k[cam],
            &mut d[cam],
            &mut rvecs,
            &mut tvecs,
            0,
            term(100, f64::EPSILON)?,
        )
        .map_err(cv("calibrating one camera (calibrateCamera)"))?;
    }
    stereo(views, size, k, d, rms, calib3d::CALIB_FIX_INTRINSIC)
}

/// `stereoCalibrate` from the intrinsics `k`, `d` (fixed or refined, per `flags`).
fn stereo(
    views: &Views,
    size: Size,
    mut k: [Mat; 2],
    mut d: [Mat; 2],
    rms: [f64; 2],
    flags: i32,
) -> Result<Fit, CalibrateError> {
    let [k1, k2] = &mut k;
    let [d1, d2] = &mut d;
    let (mut r, mut t, mut e, mut f, mut per_view) = (
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    );
    let stereo_rms = calib3d::stereo_calibrate_extended(
        &views.objects,
        &views.images[0],
        &views.images[1],
        k1,
        d1,
        k2,
        d2,
        size,
        &mut r,
        &mut t,
        &mut e,
        &mut f,
        &mut per_view,
        flags,
        term(100, 1e-9)?,
    )
    .map_err(cv("calibrating the pair (stereoCalibrate)"))?;
    let errs = mat_values(&per_view, "reading the per-pair errors")?;
    // perViewErrors is N x 2 (left, right RMS of each pair).
    let per_pair_px = errs
        .chunks(2)
        .map(|c| (c.iter().map(|e| e * e).sum::<f64>() / c.len() as f64).sqrt())
        .collect();
    Ok(Fit {
        k,
        d,
        rms,
        stereo_rms,
        r,
        t,
        per_pair_px,
    })
}

/// The fixed-intrinsics fit refined jointly: the joint fit sees each board through both
/// cameras at once, tied by one rigid transform. Fitted apart, each camera's principal
/// point errs on its own (about a pixel on 20 views), and the difference, which fixed
/// intrinsics cannot absorb, comes out as a rotation between the cameras and a
/// millimetre-scale error of T along the optical axis. Kept only if it explains the
/// corners about as well as the fixed fit: a joint fit that wandered off is not used.
fn refine(views: &Views, size: Size, fixed: Fit) -> Result<Fit, CalibrateError> {
    let copy = |m: &Mat| m.try_clone().map_err(cv("copying the intrinsics"));
    let k = [copy(&fixed.k[0])?, copy(&fixed.k[1])?];
    let d = [copy(&fixed.d[0])?, copy(&fixed.d[1])?];
    let joint = stereo(
        views,
        size,
        k,
        d,
        fixed.rms,
        calib3d::CALIB_USE_INTRINSIC_GUESS,
    )?;
    if joint.stereo_rms.is_finite() && joint.stereo_rms <= fixed.stereo_rms * 1.05 + 0.01 {
        Ok(joint)
    } else {
        Ok(fixed)
    }
}

/// Calibrates both cameras and the pair from the detected corners; the left camera's pose on
/// the robot comes from `left_pose`. Needs `min_pairs` usable pairs (after dropping outliers);
/// `dir` only names the image directory in errors.
pub fn calibrate_stereo(
    dir: &Path,
    detections: &Detections,
    board: &ChessBoard,
    left_pose: LeftPose,
    min_pairs: usize,
) -> Result<StereoFit, CalibrateError> {
    board.validate()?;
    let required = min_pairs.max(ABSOLUTE_MIN_PAIRS);
    let too_few = |used: usize, extra: &[RejectedPair]| CalibrateError::TooFewPairs {
        path: dir.to_path_buf(),
        used,
        required,
        rejected: detections.rejected.iter().chain(extra).cloned().collect(),
    };
    if detections.usable.len() < required {
        return Err(too_few(detections.usable.len(), &[]));
    }
    let degenerate = |reason: String| CalibrateError::Degenerate {
        path: dir.to_path_buf(),
        reason,
    };
    let (Ok(w), Ok(h)) = (
        i32::try_from(detections.width),
        i32::try_from(detections.height),
    ) else {
        return Err(degenerate("image size does not fit OpenCV".to_string()));
    };
    let size = Size::new(w, h);
    let mut pairs = detections.usable.clone();
    let mut views = Views::new(&pairs, board);
    let mut fixed = fit_fixed(&views, size)?;
    // One round of outlier removal: a misdetected or mismatched pair drags every parameter.
    let mut sorted = fixed.per_pair_px.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let limit = (OUTLIER_FACTOR * median).max(OUTLIER_FLOOR_PX);
    let mut outliers = Vec::new();
    if fixed.per_pair_px.iter().any(|&e| e > limit) {
        let mut kept = Vec::new();
        for (p, &e) in pairs.into_iter().zip(&fixed.per_pair_px) {
            if e > limit {
                outliers.push(RejectedPair {
                    id: p.id.clone(),
                    reason: format!(
                        "reprojection error {e:.2} px, over {OUTLIER_FACTOR} x the median {median:.2} px"
                    ),
                });
            } else {
                kept.push(p);
            }
        }
        if kept.len() < required {
            return Err(too_few(kept.len(), &outliers));
        }
        pairs = kept;
        views = Views::new(&pairs, board);
        fixed = fit_fixed(&views, size)?;
    }
    let result = refine(&views, size, fixed)?;
    let t = mat_values(&result.t, "reading T")?;
    if t.len() != 3 {
        return Err(degenerate(format!("T has {} elements", t.len())));
    }
    let calibration = StereoCalibration {
        image_width: detections.width,
        image_height: detections.height,
        k1: mat_to_dmat3(&result.k[0], "reading K1")?,
        d1: distortion(&result.d[0], "reading D1", dir)?,
        k2: mat_to_dmat3(&result.k[1], "reading K2")?,
        d2: distortion(&result.d[1], "reading D2", dir)?,
        r: mat_to_dmat3(&result.r, "reading R")?,
        t: DVec3::new(t[0], t[1], t[2]),
        r_base_left: left_pose.r_base_left,
        t_base_left: left_pose.t_base_left,
    };
    let finite = calibration.k1.is_finite()
        && calibration.k2.is_finite()
        && calibration.r.is_finite()
        && calibration.t.is_finite()
        && calibration
            .d1
            .iter()
            .chain(&calibration.d2)
            .all(|v| v.is_finite())
        && [result.stereo_rms, result.rms[0], result.rms[1]]
            .iter()
            .all(|v| v.is_finite());
    if !finite {
        return Err(degenerate(
            "OpenCV returned non-finite parameters".to_string(),
        ));
    }
    calibration
        .validate(dir)
        .map_err(|e| degenerate(e.to_string()))?;
    Ok(StereoFit {
        calibration,
        rms_px: result.stereo_rms,
        left_rms_px: result.rms[0],
        right_rms_px: result.rms[1],
        used: pairs.into_iter().map(|p| p.id).collect(),
        outliers,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_convention() {
        assert_eq!(parse_name("left-001.png"), Some((true, "001".to_string())));
        assert_eq!(parse_name("right-7.JPG"), Some((false, "7".to_string())));
        for bad in [
            "left-.png",
            "left-01a.png",
            "left-01.yaml",
            "middle-01.png",
            "left01.png",
        ] {
            assert_eq!(parse_name(bad), None, "{bad}");
        }
    }

    #[test]
    fn pairs_are_matched_and_ordered_numerically() {
        let dir = std::env::temp_dir().join(format!("myoflow-pairs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for n in [
            "left-9.png",
            "right-9.png",
            "left-10.png",
            "right-10.png",
            "notes.txt",
        ] {
            std::fs::write(dir.join(n), b"").unwrap();
        }
        let pairs = find_pairs(&dir).unwrap();
        let ids: Vec<&str> = pairs.iter().map(|p| p.id.as_str()).collect();
        assert_eq!(ids, ["9", "10"]);
        std::fs::remove_file(dir.join("right-10.png")).unwrap();
        let err = find_pairs(&dir).unwrap_err().to_string();
        assert!(
            err.contains("left-10.png") && err.contains("right-10"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_square_board_is_refused() {
        let board = ChessBoard {
            inner_cols: 7,
            inner_rows: 7,
            square_m: 0.02,
        };
        assert!(board.validate().is_err());
        assert!(ChessBoard::default().validate().is_ok());
    }
}
