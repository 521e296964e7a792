//! `myoflow calibrate …`: calibrating the eye cameras from board images. The math is
//! `myoflow_camera_model::calibrate` (OpenCV only), so this command works on the robot
//! build without the fake hardware.

use crate::InputError;
use anyhow::Result;
use clap::{Args, Subcommand};
use myoflow_camera_model::StereoCalibration;
use myoflow_camera_model::calibrate::{
    self, CalibrateError, ChessBoard, DEFAULT_MIN_PAIRS, LeftPose,
};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum CalibrateCommand {
    /// Calibrate the stereo pair from chessboard image pairs; write the calibration file.
    ///
    /// DIR holds pairs named left-<digits>.<ext> and right-<digits>.<ext> (png, jpg, bmp,
    /// tif or pgm); the two images of a pair share the digits, other files are ignored.
    /// Each camera is calibrated on its own (cv::calibrateCamera), then both together with
    /// the pair (cv::stereoCalibrate, refining the intrinsics). Pairs where the board is not found whole in
    /// both images are skipped; so, once, are pairs whose error is far above the others'.
    ///
    /// Board images cannot tell where the cameras sit on the robot: the left camera's pose
    /// in the base frame (R_base_left, T_base_left) is copied from --left-pose-from.
    Stereo {
        /// Directory of the image pairs.
        #[arg(long, value_name = "DIR")]
        images: PathBuf,
        #[command(flatten)]
        board: BoardArgs,
        /// Calibration file to copy the left camera's pose on the robot from (only
        /// R_base_left and T_base_left are used).
        #[arg(
            long,
            value_name = "FILE.yaml",
            default_value = "config/cameras/kengoro-head.yaml"
        )]
        left_pose_from: PathBuf,
        /// Fewest usable pairs to accept.
        #[arg(long, default_value_t = DEFAULT_MIN_PAIRS)]
        min_pairs: usize,
        /// Where to write the calibration (OpenCV FileStorage YAML, what triangulation reads).
        #[arg(short = 'o', long, value_name = "FILE.yaml")]
        output: PathBuf,
        /// Print the result as one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// The chessboard, shared with `myoflow sim calibration-images` so both default to the
/// same board.
#[derive(Args, Clone, Copy)]
pub struct BoardArgs {
    /// Inner corners of the chessboard, COLSxROWS (squares per row and column minus one).
    #[arg(long, value_name = "COLSxROWS", default_value = "9x6", value_parser = parse_corners)]
    board: (u32, u32),
    /// Side of one square, m.
    #[arg(long, value_name = "M", default_value_t = ChessBoard::default().square_m)]
    square_m: f64,
}

impl BoardArgs {
    pub fn board(&self) -> Result<ChessBoard> {
        let board = ChessBoard {
            inner_cols: self.board.0,
            inner_rows: self.board.1,
            square_m: self.square_m,
        };
        board.validate().map_err(input)?;
        Ok(board)
    }
}

fn parse_corners(s: &str) -> Result<(u32, u32), String> {
    let (c, r) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected COLSxROWS, e.g. 9x6"))?;
    let n = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|e| format!("{s:?}: {v:?} is not a corner count: {e}"))
    };
    Ok((n(c)?, n(r)?))
}

fn input(e: impl Into<anyhow::Error>) -> anyhow::Error {
    InputError(e.into()).into()
}

/// Problems with what the user gave (exit 2) apart from OpenCV failing or a result that
/// cannot be written.
fn classify(e: CalibrateError) -> anyhow::Error {
    match e {
        CalibrateError::OpenCv { .. } => e.into(),
        _ => input(e),
    }
}

pub fn run(cmd: CalibrateCommand) -> Result<()> {
    match cmd {
        CalibrateCommand::Stereo {
            images,
            board,
            left_pose_from,
            min_pairs,
            output,
            json,
        } => {
            let board = board.board()?;
            let pose_source = StereoCalibration::load(&left_pose_from).map_err(input)?;
            let pairs = calibrate::find_pairs(&images).map_err(classify)?;
            let detections = calibrate::detect_pairs(&images, &pairs, &board).map_err(classify)?;
            let fit = calibrate::calibrate_stereo(
                &images,
                &detections,
                &board,
                LeftPose::of(&pose_source),
                min_pairs,
            )
            .map_err(classify)?;
            fit.calibration.save(&output)?;
            let c = &fit.calibration;
            let rejected: Vec<_> = detections.rejected.iter().chain(&fit.outliers).collect();
            if json {
                let cam = |k: &glam::DMat3, d: &[f64; 5]| {
                    serde_json::json!({
                        "fx_px": k.x_axis.x,
                        "fy_px": k.y_axis.y,
                        "cx_px": k.z_axis.x,
                        "cy_px": k.z_axis.y,
                        "dist": d,
                    })
                };
                println!(
                    "{}",
                    serde_json::json!({
                        "rms_px": fit.rms_px,
                        "left_rms_px": fit.left_rms_px,
                        "right_rms_px": fit.right_rms_px,
                        "pairs_used": fit.used.len(),
                        "pairs_rejected": rejected.len(),
                        "rejected": rejected
                            .iter()
                            .map(|r| serde_json::json!({"id": r.id, "reason": r.reason}))
                            .collect::<Vec<_>>(),
                        "image_width": c.image_width,
                        "image_height": c.image_height,
                        "left": cam(&c.k1, &c.d1),
                        "right": cam(&c.k2, &c.d2),
                        "T_m": [c.t.x, c.t.y, c.t.z],
                        "baseline_m": c.t.length(),
                        "output": output.display().to_string(),
                        "left_pose_from": left_pose_from.display().to_string(),
                    })
                );
            } else {
                println!(
                    "{} of {} pairs used ({}x{} px, board {}x{} inner corners of {} m)",
                    fit.used.len(),
                    pairs.len(),
                    c.image_width,
                    c.image_height,
                    board.inner_cols,
                    board.inner_rows,
                    board.square_m
                );
                for r in &rejected {
                    println!("  skipped pair {}: {}", r.id, r.reason);
                }
                println!(
                    "  left:  fx {:.2} fy {:.2} cx {:.2} cy {:.2} px, RMS {:.3} px",
                    c.k1.x_axis.x, c.k1.y_axis.y, c.k1.z_axis.x, c.k1.z_axis.y, fit.left_rms_px
                );
                println!(
                    "  right: fx {:.2} fy {:.2} cx {:.2} cy {:.2} px, RMS {:.3} px",
                    c.k2.x_axis.x, c.k2.y_axis.y, c.k2.z_axis.x, c.k2.z_axis.y, fit.right_rms_px
                );
                println!(
                    "  stereo: T = ({:.5}, {:.5}, {:.5}) m, baseline {:.2} mm, RMS {:.3} px",
                    c.t.x,
                    c.t.y,
                    c.t.z,
                    c.t.length() * 1e3,
                    fit.rms_px
                );
                println!(
                    "wrote {} (left camera pose on the robot from {})",
                    output.display(),
                    left_pose_from.display()
                );
            }
            Ok(())
        }
    }
}
