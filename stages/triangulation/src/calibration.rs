//! The stereo calibration file, read with OpenCV's `FileStorage`, and the camera models the
//! stage derives from it once at start-up.
//!
//! The file is the one `cv::stereoCalibrate` users save (`%YAML:1.0`, `!!opencv-matrix`
//! nodes) plus two base-frame nodes of this project; `config/cameras/kengoro-head.yaml`
//! documents it:
//!
//! | node | shape | meaning |
//! |---|---|---|
//! | `image_width`, `image_height` | int | image size, px |
//! | `K1`, `K2` | 3x3 | camera matrices of the left and right camera, px |
//! | `D1`, `D2` | 1x5 or 5x1 | distortion (k1, k2, p1, p2, k3) |
//! | `R`, `T` | 3x3, 3x1 | `x_right = R x_left + T`, m |
//! | `R_base_left`, `T_base_left` | 3x3, 3x1 | `x_base = R_base_left x_left + T_base_left`, m |
//!
//! The reader is this crate's own (the library must not depend on the fake hardware, which
//! has a twin of it): a real robot's calibration goes through exactly this code.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec2, DVec3};
use nalgebra::{Matrix3, Matrix3x4};
use opencv::core::{self, FileNodeTraitConst, FileStorageTraitConst, Mat, MatTraitConst};

/// Tolerance of the rotation checks: a calibration printed with 16 digits is far inside it,
/// a hand-edited typo far outside.
const ROTATION_TOLERANCE: f64 = 1e-6;

/// Iterations of the fixed-point distortion inversion (OpenCV's `undistortPoints` uses 5 by
/// default; more costs nothing for the handful of points per frame and converges further).
const UNDISTORT_ITERATIONS: usize = 20;

/// Why a calibration file could not be used. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("{}: cannot open the calibration file: {reason}", .path.display())]
    Open { path: PathBuf, reason: String },
    #[error("{}: not a readable OpenCV YAML calibration: {reason}", .path.display())]
    Parse { path: PathBuf, reason: String },
    #[error("{}: node `{node}` is missing", .path.display())]
    MissingNode { path: PathBuf, node: &'static str },
    #[error("{}: node `{node}` must be {expected}, found {found}", .path.display())]
    WrongShape {
        path: PathBuf,
        node: &'static str,
        expected: &'static str,
        found: String,
    },
    #[error("{}: node `{node}` holds a non-finite number at row {row}, column {col}", .path.display())]
    NonFinite {
        path: PathBuf,
        node: &'static str,
        row: usize,
        col: usize,
    },
    #[error("{}: node `{node}` is invalid: {reason}", .path.display())]
    Invalid {
        path: PathBuf,
        node: &'static str,
        reason: String,
    },
}

/// The stereo pair as the calibration file gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoRig {
    /// Image width of both cameras, px.
    pub image_width: u32,
    /// Image height of both cameras, px.
    pub image_height: u32,
    /// Left camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]], px.
    pub k1: DMat3,
    /// Left distortion (k1, k2, p1, p2, k3), dimensionless.
    pub d1: [f64; 5],
    /// Right camera matrix, px.
    pub k2: DMat3,
    /// Right distortion (k1, k2, p1, p2, k3), dimensionless.
    pub d2: [f64; 5],
    /// Rotation left camera -> right camera (`x_right = r x_left + t`).
    pub r: DMat3,
    /// Translation left camera -> right camera, m.
    pub t: DVec3,
    /// Rotation left camera -> base frame (`x_base = r_base_left x_left + t_base_left`).
    pub r_base_left: DMat3,
    /// Left optical centre in the base frame, m.
    pub t_base_left: DVec3,
}

/// One camera of the rig, placed in the base frame: what detection and triangulation need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Camera matrix, px.
    pub k: DMat3,
    /// Distortion (k1, k2, p1, p2, k3), dimensionless.
    pub dist: [f64; 5],
    /// Rotation base -> camera (`x_cam = rot_cam_base x_base + t_cam_base`).
    pub rot_cam_base: DMat3,
    /// Translation of the same transform, m.
    pub t_cam_base: DVec3,
    /// P = K [R | t]: homogeneous base-frame point -> homogeneous undistorted pixel.
    pub projection: Matrix3x4<f64>,
}

impl StereoRig {
    /// Reads and checks a calibration file (shapes, finiteness, camera matrices, rotations).
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let open_err = |reason: &str| CalibrationError::Open {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        if !path.is_file() {
            return Err(open_err("no such file"));
        }
        let fs = core::FileStorage::new(path, core::FileStorage_READ, "").map_err(|e| {
            CalibrationError::Parse {
                path: path.to_path_buf(),
                reason: e.message,
            }
        })?;
        if !fs.is_opened().unwrap_or(false) {
            return Err(open_err("OpenCV could not open it"));
        }
        let reader = Reader { fs: &fs, path };
        let rig = Self {
            image_width: reader.positive_int("image_width")?,
            image_height: reader.positive_int("image_height")?,
            k1: reader.mat3("K1")?,
            d1: reader.distortion("D1")?,
            k2: reader.mat3("K2")?,
            d2: reader.distortion("D2")?,
            r: reader.mat3("R")?,
            t: reader.vec3("T")?,
            r_base_left: reader.mat3("R_base_left")?,
            t_base_left: reader.vec3("T_base_left")?,
        };
        rig.validate(path)?;
        Ok(rig)
    }

    /// The left and right cameras in the base frame.
    pub fn cameras(&self) -> [Camera; 2] {
        let rot_left = self.r_base_left.transpose();
        let t_left = -(rot_left * self.t_base_left);
        [
            Camera::new(self.k1, self.d1, rot_left, t_left),
            Camera::new(
                self.k2,
                self.d2,
                self.r * rot_left,
                self.r * t_left + self.t,
            ),
        ]
    }

    /// Fundamental matrix on undistorted pixels: `x_right^T F x_left = 0`.
    pub fn fundamental(&self) -> Matrix3<f64> {
        let t = self.t;
        let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
        let essential = tx * to_na(&self.r);
        let inv = |k: &DMat3| to_na(&k.inverse());
        inv(&self.k2).transpose() * essential * inv(&self.k1)
    }

    /// Checks what shapes cannot: positive focal lengths, proper camera matrices, rotations,
    /// a non-zero baseline.
    fn validate(&self, path: &Path) -> Result<(), CalibrationError> {
        let invalid = |node: &'static str, reason: String| CalibrationError::Invalid {
            path: path.to_path_buf(),
            node,
            reason,
        };
        for (node, k) in [("K1", &self.k1), ("K2", &self.k2)] {
            let rows = k.transpose();
            if (rows.z_axis - DVec3::Z).abs().max_element() > 1e-9 || k.x_axis.y.abs() > 1e-9 {
                return Err(invalid(
                    node,
                    format!(
                        "not an upper-triangular camera matrix with last row (0, 0, 1): rows {rows:?}"
                    ),
                ));
            }
            if k.x_axis.x <= 0.0 || k.y_axis.y <= 0.0 {
                return Err(invalid(
                    node,
                    format!(
                        "focal lengths must be positive, got fx = {}, fy = {}",
                        k.x_axis.x, k.y_axis.y
                    ),
                ));
            }
        }
        for (node, r) in [("R", &self.r), ("R_base_left", &self.r_base_left)] {
            let d = r.transpose() * *r - DMat3::IDENTITY;
            let worst = d
                .x_axis
                .abs()
                .max_element()
                .max(d.y_axis.abs().max_element())
                .max(d.z_axis.abs().max_element());
            let det = r.determinant();
            if worst > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
                return Err(invalid(
                    node,
                    format!("not a rotation matrix (|R^T R - I| = {worst:.3e}, det = {det:.9})"),
                ));
            }
        }
        if self.t.length() < 1e-6 {
            return Err(invalid(
                "T",
                format!(
                    "the baseline must not be zero (got {:?} m): depth needs two viewpoints",
                    self.t
                ),
            ));
        }
        Ok(())
    }
}

impl Camera {
    fn new(k: DMat3, dist: [f64; 5], rot_cam_base: DMat3, t_cam_base: DVec3) -> Self {
        let kr = k * rot_cam_base;
        let kt = k * t_cam_base;
        let projection = Matrix3x4::from_fn(|r, c| if c < 3 { kr.col(c)[r] } else { kt[r] });
        Self {
            k,
            dist,
            rot_cam_base,
            t_cam_base,
            projection,
        }
    }

    /// Whether any distortion coefficient is non-zero.
    pub fn has_distortion(&self) -> bool {
        self.dist.iter().any(|&d| d != 0.0)
    }

    /// The pixel an ideal pinhole with the same K would have recorded (OpenCV's
    /// `undistortPoints` with `P = K`), px. Identity without distortion.
    pub fn undistort_pixel(&self, px: DVec2) -> DVec2 {
        if !self.has_distortion() {
            return px;
        }
        let k = &self.k;
        let (fx, fy, s, cx, cy) = (k.x_axis.x, k.y_axis.y, k.y_axis.x, k.z_axis.x, k.z_axis.y);
        let yd = (px.y - cy) / fy;
        let xd = (px.x - cx - s * yd) / fx;
        let [k1, k2, p1, p2, k3] = self.dist;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..UNDISTORT_ITERATIONS {
            let r2 = x * x + y * y;
            let icdist = 1.0 / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (xd - dx) * icdist;
            y = (yd - dy) * icdist;
        }
        DVec2::new(fx * x + s * y + cx, fy * y + cy)
    }

    /// Where the camera records a point whose undistorted pixel is `px` (the inverse of
    /// [`Camera::undistort_pixel`]), px.
    pub fn distort_pixel(&self, px: DVec2) -> DVec2 {
        if !self.has_distortion() {
            return px;
        }
        let k = &self.k;
        let (fx, fy, s, cx, cy) = (k.x_axis.x, k.y_axis.y, k.y_axis.x, k.z_axis.x, k.z_axis.y);
        let y = (px.y - cy) / fy;
        let x = (px.x - cx - s * y) / fx;
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        DVec2::new(fx * xd + s * yd + cx, fy * yd + cy)
    }

    /// The base-frame point at depth `z` (m, along the optical axis) seen at undistorted
    /// pixel `px`.
    pub fn point_at_depth(&self, px: DVec2, z: f64) -> DVec3 {
        let n = self.k.inverse() * DVec3::new(px.x, px.y, 1.0);
        self.rot_cam_base.transpose() * (n * z - self.t_cam_base)
    }

    /// Undistorted pixel of a base-frame point, or `None` behind (or on) the image plane.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        let c = self.rot_cam_base * p + self.t_cam_base;
        if c.z <= 1e-6 {
            return None;
        }
        let h = self.k * c;
        Some(DVec2::new(h.x / h.z, h.y / h.z))
    }

    /// Optical centre in the base frame, m.
    pub fn centre(&self) -> DVec3 {
        -(self.rot_cam_base.transpose() * self.t_cam_base)
    }

    /// Depth of a base-frame point along the optical axis, m.
    pub fn depth(&self, p: DVec3) -> f64 {
        (self.rot_cam_base * p + self.t_cam_base).z
    }
}

fn to_na(m: &DMat3) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| m.col(c)[r])
}

/// Turns OpenCV's loosely typed nodes into named errors.
struct Reader<'a> {
    fs: &'a core::FileStorage,
    path: &'a Path,
}

impl Reader<'_> {
    fn parse_err(&self, e: opencv::Error) -> CalibrationError {
        CalibrationError::Parse {
            path: self.path.to_path_buf(),
            reason: e.message,
        }
    }

    fn shape_err(
        &self,
        node: &'static str,
        expected: &'static str,
        found: String,
    ) -> CalibrationError {
        CalibrationError::WrongShape {
            path: self.path.to_path_buf(),
            node,
            expected,
            found,
        }
    }

    fn node(&self, name: &'static str) -> Result<core::FileNode, CalibrationError> {
        let node = self.fs.get(name).map_err(|e| self.parse_err(e))?;
        if node.empty().map_err(|e| self.parse_err(e))?
            || node.is_none().map_err(|e| self.parse_err(e))?
        {
            return Err(CalibrationError::MissingNode {
                path: self.path.to_path_buf(),
                node: name,
            });
        }
        Ok(node)
    }

    fn positive_int(&self, name: &'static str) -> Result<u32, CalibrationError> {
        let node = self.node(name)?;
        if !node.is_int().map_err(|e| self.parse_err(e))? {
            return Err(self.shape_err(name, "an integer", describe(&node)));
        }
        let v = node.to_i32().map_err(|e| self.parse_err(e))?;
        u32::try_from(v)
            .ok()
            .filter(|&v| v > 0)
            .ok_or_else(|| CalibrationError::Invalid {
                path: self.path.to_path_buf(),
                node: name,
                reason: format!("must be a positive number of pixels, got {v}"),
            })
    }

    /// A numeric matrix node as f64, row-major, with its shape.
    fn matrix(
        &self,
        name: &'static str,
        expected: &'static str,
    ) -> Result<(usize, usize, Vec<f64>), CalibrationError> {
        let node = self.node(name)?;
        if !node.is_map().map_err(|e| self.parse_err(e))? {
            return Err(self.shape_err(name, expected, describe(&node)));
        }
        let mat = node.mat().map_err(|e| self.parse_err(e))?;
        if mat.empty() || mat.channels() != 1 || mat.dims() != 2 {
            return Err(self.shape_err(
                name,
                expected,
                format!(
                    "a node that is not a single-channel !!opencv-matrix ({} channels)",
                    mat.channels()
                ),
            ));
        }
        let mut m64 = Mat::default();
        mat.convert_to(&mut m64, core::CV_64F, 1.0, 0.0)
            .map_err(|e| self.parse_err(e))?;
        let (rows, cols) = (m64.rows().max(0) as usize, m64.cols().max(0) as usize);
        let mut data = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                let v = *m64
                    .at_2d::<f64>(r as i32, c as i32)
                    .map_err(|e| self.parse_err(e))?;
                if !v.is_finite() {
                    return Err(CalibrationError::NonFinite {
                        path: self.path.to_path_buf(),
                        node: name,
                        row: r,
                        col: c,
                    });
                }
                data.push(v);
            }
        }
        Ok((rows, cols, data))
    }

    fn mat3(&self, name: &'static str) -> Result<DMat3, CalibrationError> {
        const EXPECTED: &str = "a 3x3 matrix";
        let (rows, cols, d) = self.matrix(name, EXPECTED)?;
        if (rows, cols) != (3, 3) {
            return Err(self.shape_err(name, EXPECTED, format!("{rows}x{cols}")));
        }
        // `d` is row-major, glam column-major.
        Ok(
            DMat3::from_cols_array(&[d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8]])
                .transpose(),
        )
    }

    fn vec3(&self, name: &'static str) -> Result<DVec3, CalibrationError> {
        const EXPECTED: &str = "a 3x1 or 1x3 vector";
        let (rows, cols, d) = self.matrix(name, EXPECTED)?;
        if !matches!((rows, cols), (3, 1) | (1, 3)) {
            return Err(self.shape_err(name, EXPECTED, format!("{rows}x{cols}")));
        }
        Ok(DVec3::new(d[0], d[1], d[2]))
    }

    fn distortion(&self, name: &'static str) -> Result<[f64; 5], CalibrationError> {
        const EXPECTED: &str = "a 1x5 or 5x1 vector (k1, k2, p1, p2, k3)";
        let (rows, cols, d) = self.matrix(name, EXPECTED)?;
        if !matches!((rows, cols), (5, 1) | (1, 5)) {
            return Err(self.shape_err(name, EXPECTED, format!("{rows}x{cols}")));
        }
        Ok([d[0], d[1], d[2], d[3], d[4]])
    }
}

/// What a node holds, for error messages.
fn describe(node: &core::FileNode) -> String {
    let s = |r: opencv::Result<bool>| r.unwrap_or(false);
    if s(node.is_int()) {
        format!("the integer {}", node.to_i32().unwrap_or_default())
    } else if s(node.is_real()) {
        format!("the number {}", node.to_f64().unwrap_or_default())
    } else if s(node.is_string()) {
        format!("the string {:?}", node.string().unwrap_or_default())
    } else if s(node.is_seq()) {
        "a sequence".to_string()
    } else if s(node.is_map()) {
        "a map".to_string()
    } else {
        "an unknown node".to_string()
    }
}
