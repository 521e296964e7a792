//! Why a calibration file could not be read or written.

use std::path::PathBuf;

/// Why a calibration file could not be read or written. Every variant names the file, and
/// every variant about its content names the node.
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
    #[error("{}: cannot write the calibration: {reason}", .path.display())]
    Write { path: PathBuf, reason: String },
}
