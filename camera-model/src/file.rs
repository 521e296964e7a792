//! The calibration file: an OpenCV `cv::FileStorage` YAML (`%YAML:1.0`, `!!opencv-matrix`
//! nodes), the way OpenCV's stereo samples store it, so that a calibration made on the real
//! robot with `cv::stereoCalibrate` (and saved with `FileStorage`) drops in unchanged.
//! `config/cameras/kengoro-head.yaml` is one. Nodes:
//!
//! | node | shape | meaning |
//! |---|---|---|
//! | `image_width`, `image_height` | int | image size, px |
//! | `K1`, `K2` | 3x3 | camera matrices of the left and right camera, px |
//! | `D1`, `D2` | 1x5 or 5x1 | distortion (k1, k2, p1, p2, k3), OpenCV's radial-tangential model |
//! | `R` | 3x3 | rotation left camera -> right camera: `x_right = R x_left + T` |
//! | `T` | 3x1 or 1x3 | translation of the same transform, m |
//! | `R_base_left` | 3x3 | rotation left camera -> robot base frame: `x_base = R_base_left x_left + T_base_left` |
//! | `T_base_left` | 3x1 or 1x3 | position of the left camera's optical centre in the base frame, m |
//!
//! The last two are this project's extension: `stereoCalibrate` only knows the cameras relative
//! to each other, but triangulated points must land in the robot's base frame (x forward,
//! y left, z up, origin on the floor under the robot), where the modifiers work.

use std::path::Path;

use glam::{DMat3, DVec3};
use opencv::core::{
    self, FileNodeTraitConst, FileStorageTrait, FileStorageTraitConst, Mat, MatTraitConst,
};

use crate::calibration::StereoCalibration;
use crate::error::CalibrationError;

impl StereoCalibration {
    /// Reads a calibration written by [`StereoCalibration::save`] or by OpenCV's stereo samples
    /// (plus the two base-frame nodes), and checks it for shapes, finiteness and consistency
    /// ([`StereoCalibration::validate`]).
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let open_err = |reason: String| CalibrationError::Open {
            path: path.to_path_buf(),
            reason,
        };
        if !path.is_file() {
            return Err(open_err("no such file".to_string()));
        }
        let fs = core::FileStorage::new(path, core::FileStorage_READ, "").map_err(|e| {
            CalibrationError::Parse {
                path: path.to_path_buf(),
                reason: e.message,
            }
        })?;
        if !fs.is_opened().unwrap_or(false) {
            return Err(open_err("OpenCV could not open it".to_string()));
        }
        let reader = Reader { fs: &fs, path };
        let calib = Self {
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
        calib.validate(path)?;
        Ok(calib)
    }

    /// Writes the calibration as OpenCV YAML; the file extension should be `.yaml` or `.yml`
    /// (OpenCV picks the format from it).
    pub fn save(&self, path: &Path) -> Result<(), CalibrationError> {
        let write_err = |e: opencv::Error| CalibrationError::Write {
            path: path.to_path_buf(),
            reason: e.message,
        };
        let mut fs =
            core::FileStorage::new(path, core::FileStorage_WRITE, "").map_err(write_err)?;
        if !fs.is_opened().map_err(write_err)? {
            return Err(CalibrationError::Write {
                path: path.to_path_buf(),
                reason: "OpenCV could not open it for writing".to_string(),
            });
        }
        let comment = "myoflow stereo calibration. x_right = R x_left + T (T in m); \
                       x_base = R_base_left x_left + T_base_left (m); base frame: x forward, \
                       y left, z up, origin on the floor under the robot. D = (k1, k2, p1, p2, k3).";
        fs.write_comment(comment, false).map_err(write_err)?;
        let size_err = |what: &str| CalibrationError::Write {
            path: path.to_path_buf(),
            reason: format!("{what} does not fit an OpenCV int"),
        };
        let w = i32::try_from(self.image_width).map_err(|_| size_err("image_width"))?;
        let h = i32::try_from(self.image_height).map_err(|_| size_err("image_height"))?;
        core::write_i32(&mut fs, "image_width", w).map_err(write_err)?;
        core::write_i32(&mut fs, "image_height", h).map_err(write_err)?;
        let nodes: [(&str, Mat); 8] = [
            ("K1", mat3_to_cv(&self.k1).map_err(write_err)?),
            ("D1", Mat::from_slice_2d(&[self.d1]).map_err(write_err)?),
            ("K2", mat3_to_cv(&self.k2).map_err(write_err)?),
            ("D2", Mat::from_slice_2d(&[self.d2]).map_err(write_err)?),
            ("R", mat3_to_cv(&self.r).map_err(write_err)?),
            ("T", vec3_to_cv(self.t).map_err(write_err)?),
            (
                "R_base_left",
                mat3_to_cv(&self.r_base_left).map_err(write_err)?,
            ),
            (
                "T_base_left",
                vec3_to_cv(self.t_base_left).map_err(write_err)?,
            ),
        ];
        for (name, mat) in &nodes {
            core::write_mat(&mut fs, name, mat).map_err(write_err)?;
        }
        fs.release().map_err(write_err)?;
        Ok(())
    }
}

/// Node reader that turns OpenCV's loosely typed nodes into named errors.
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
            return Err(self.shape_err(name, "an integer", describe_node(&node)));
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

    /// Reads a numeric matrix node as f64, row-major, with its shape.
    fn matrix(
        &self,
        name: &'static str,
        expected: &'static str,
    ) -> Result<(usize, usize, Vec<f64>), CalibrationError> {
        let node = self.node(name)?;
        if !node.is_map().map_err(|e| self.parse_err(e))? {
            return Err(self.shape_err(name, expected, describe_node(&node)));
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
        // `d` is row-major; glam is column-major.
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
fn describe_node(node: &core::FileNode) -> String {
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

fn mat3_to_cv(m: &DMat3) -> opencv::Result<Mat> {
    let rows = m.transpose().to_cols_array_2d();
    Mat::from_slice_2d(&rows)
}

fn vec3_to_cv(v: DVec3) -> opencv::Result<Mat> {
    Mat::from_slice_2d(&[[v.x], [v.y], [v.z]])
}
