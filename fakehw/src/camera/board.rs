//! Chessboard calibration images as the fake eye cameras would record them
//! (`myoflow sim calibration-images`), so that the stereo calibration tool can be checked
//! against the rig that drew them.
//!
//! Each pixel is cast back through the camera model (undistortion included) onto the board
//! plane, 4 x 4 times per pixel: the squares' edges are then anti-aliased the way a lens
//! and a sensor would average them, which is what sub-pixel corner refinement relies on,
//! and the distortion the image shows is exactly the calibration's. The board sits over
//! the same lab background as the racket frames, may be smeared by a small motion blur
//! (a hand-held board is never quite still) and gets the same sensor noise.

use glam::{DMat3, DVec2, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use myoflow_camera_model::calibrate::ChessBoard;
use myoflow_camera_model::{PinholeCamera, StereoCalibration};

use super::blur::{BlurScratch, Roi};
use super::noise::NoiseTable;
use super::render::{RenderError, RenderOptions, cast_backgrounds};

/// White border around the outer squares, in squares: the corner detector needs a light
/// frame around the pattern to close the outer quads.
pub const BOARD_MARGIN_SQUARES: f64 = 1.0;

/// Samples per pixel along each axis.
const SUPERSAMPLING: usize = 4;

/// Grey levels of the printed squares under full light.
const BLACK: f64 = 28.0;
const WHITE: f64 = 226.0;

/// Board distances from the left camera, m: near enough for large squares, far enough for
/// the whole tilted board to fit both images.
const MIN_DISTANCE_M: f64 = 0.35;
const MAX_DISTANCE_M: f64 = 1.2;
/// Range of the board's tilt out of the image plane, rad: the tilt is what separates focal
/// length from distance, so no view is left nearly fronto-parallel.
const MIN_TILT_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
const MAX_TILT_RAD: f64 = 40.0 * std::f64::consts::PI / 180.0;
/// In-plane rotation range, rad (either way).
const MAX_ROLL_RAD: f64 = 20.0 * std::f64::consts::PI / 180.0;
/// Longest motion blur, px.
const MAX_BLUR_PX: f64 = 1.5;
/// Lighting gain range (room light varies over a calibration session).
const GAIN_RANGE: (f64, f64) = (0.75, 1.0);
/// The whole board must be at least this far inside both images, px.
const IMAGE_MARGIN_PX: f64 = 6.0;
/// Adjacent corners must be at least this far apart in both images, px (smaller squares
/// defeat the detector).
const MIN_CORNER_SPACING_PX: f64 = 10.0;
/// Attempts to place one board before giving up.
const MAX_TRIES: usize = 10_000;

/// Where a board is, in the robot's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardPose {
    /// Rotation board frame (x along a row of squares, y down the columns, z through the
    /// board) -> base frame.
    pub rot_base_board: DMat3,
    /// Origin of the board frame (the first inner corner) in the base frame, m.
    pub origin_base_m: DVec3,
}

impl BoardPose {
    /// A point of the board plane given in board coordinates (m), in the base frame.
    pub fn point(&self, uv: DVec2) -> DVec3 {
        self.origin_base_m + self.rot_base_board * DVec3::new(uv.x, uv.y, 0.0)
    }
}

/// One calibration view: where the board is and how it was recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardShot {
    /// Where the board is.
    pub pose: BoardPose,
    /// Image displacement of the board during the exposure, px (same for both eyes).
    pub blur_px: DVec2,
    /// Brightness of the light on the board, fraction of full.
    pub gain: f64,
}

/// Why no board views could be made.
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    #[error("invalid board: {0}")]
    Board(#[from] myoflow_camera_model::calibrate::CalibrateError),
    #[error(
        "no pose found in {tries} tries that shows the whole {cols}x{rows} board ({square_m} m squares) in both images"
    )]
    NoPose {
        tries: usize,
        cols: u32,
        rows: u32,
        square_m: f64,
    },
}

/// The printed plate's rectangle in board coordinates (min, max), m.
pub fn board_extent(board: &ChessBoard) -> (DVec2, DVec2) {
    let s = board.square_m;
    let m = s * (1.0 + BOARD_MARGIN_SQUARES);
    (
        DVec2::splat(-m),
        DVec2::new(
            f64::from(board.inner_cols) * s - s + m,
            f64::from(board.inner_rows) * s - s + m,
        ),
    )
}

/// Points along the plate's outline, board coordinates, m (distortion bends straight edges,
/// so corners alone do not bound the image of the board).
fn outline(board: &ChessBoard) -> Vec<DVec2> {
    let (lo, hi) = board_extent(board);
    let n = 16;
    let mut pts = Vec::with_capacity(4 * n);
    for k in 0..n {
        let t = k as f64 / n as f64;
        pts.push(DVec2::new(lo.x + t * (hi.x - lo.x), lo.y));
        pts.push(DVec2::new(hi.x, lo.y + t * (hi.y - lo.y)));
        pts.push(DVec2::new(hi.x - t * (hi.x - lo.x), hi.y));
        pts.push(DVec2::new(lo.x, hi.y - t * (hi.y - lo.y)));
    }
    pts
}

/// Whether both cameras see the whole board, from its front, with squares large enough.
fn acceptable(cams: &[PinholeCamera; 2], board: &ChessBoard, pose: &BoardPose) -> bool {
    let normal = pose.rot_base_board * DVec3::Z;
    let centre = {
        let (lo, hi) = board_extent(board);
        pose.point((lo + hi) / 2.0)
    };
    let corners = board.corners_m();
    let cols = board.inner_cols as usize;
    cams.iter().all(|cam| {
        // Seen at most 60 degrees off its normal, from either face (the render is two-sided).
        let view = (centre - cam.centre()).normalize();
        if view.dot(normal).abs() < 0.5 {
            return false;
        }
        let inside = outline(board).iter().all(|&uv| {
            cam.project(pose.point(uv)).is_some_and(|px| {
                px.x >= IMAGE_MARGIN_PX
                    && px.y >= IMAGE_MARGIN_PX
                    && px.x <= f64::from(cam.width) - 1.0 - IMAGE_MARGIN_PX
                    && px.y <= f64::from(cam.height) - 1.0 - IMAGE_MARGIN_PX
            })
        });
        if !inside {
            return false;
        }
        let px: Vec<Option<DVec2>> = corners
            .iter()
            .map(|&uv| cam.project(pose.point(uv)))
            .collect();
        (0..px.len()).all(|i| {
            let near = |j: usize| match (px[i], px[j]) {
                (Some(a), Some(b)) => a.distance(b) >= MIN_CORNER_SPACING_PX,
                _ => false,
            };
            ((i + 1) % cols == 0 || near(i + 1)) && (i + cols >= px.len() || near(i + cols))
        })
    })
}

/// `n` varied views of `board` that both cameras of `calibration` see whole, from a seeded
/// generator: the same seed gives the same views.
pub fn random_shots(
    calibration: &StereoCalibration,
    board: &ChessBoard,
    n: usize,
    seed: u64,
) -> Result<Vec<BoardShot>, BoardError> {
    board.validate()?;
    let cams = calibration.cameras();
    let left = cams[0];
    let rot_base_cam = left.rot_cam_base.transpose();
    let (lo, hi) = board_extent(board);
    let board_centre = (lo + hi) / 2.0;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut shots = Vec::with_capacity(n);
    for _ in 0..n {
        let mut placed = None;
        for _ in 0..MAX_TRIES {
            let distance = rng.random_range(MIN_DISTANCE_M..MAX_DISTANCE_M);
            let px = DVec2::new(
                rng.random_range(0.0..f64::from(left.width)),
                rng.random_range(0.0..f64::from(left.height)),
            );
            let ray = left.undistort(left.pixel_to_normalized(px));
            let centre_cam = DVec3::new(ray.x, ray.y, 1.0) * distance;
            // Tilt about a random in-plane axis, then roll about the board normal.
            let tilt = rng.random_range(MIN_TILT_RAD..MAX_TILT_RAD);
            let axis_angle = rng.random_range(0.0..std::f64::consts::TAU);
            let roll = rng.random_range(-MAX_ROLL_RAD..MAX_ROLL_RAD);
            let axis = DVec3::new(axis_angle.cos(), axis_angle.sin(), 0.0);
            let rot_cam_board = DMat3::from_axis_angle(axis, tilt) * DMat3::from_rotation_z(roll);
            let origin_cam =
                centre_cam - rot_cam_board * DVec3::new(board_centre.x, board_centre.y, 0.0);
            let pose = BoardPose {
                rot_base_board: rot_base_cam * rot_cam_board,
                origin_base_m: rot_base_cam * (origin_cam - left.t_cam_base),
            };
            if acceptable(&cams, board, &pose) {
                placed = Some(pose);
                break;
            }
        }
        let Some(pose) = placed else {
            return Err(BoardError::NoPose {
                tries: MAX_TRIES,
                cols: board.inner_cols,
                rows: board.inner_rows,
                square_m: board.square_m,
            });
        };
        let blur_len = rng.random_range(0.0..MAX_BLUR_PX);
        let blur_dir = rng.random_range(0.0..std::f64::consts::TAU);
        shots.push(BoardShot {
            pose,
            blur_px: DVec2::new(blur_dir.cos(), blur_dir.sin()) * blur_len,
            gain: rng.random_range(GAIN_RANGE.0..GAIN_RANGE.1),
        });
    }
    Ok(shots)
}

/// Draws board views through the two calibrated eye cameras.
pub struct BoardRenderer {
    cameras: [PinholeCamera; 2],
    width: usize,
    height: usize,
    backgrounds: [Vec<u8>; 2],
    noise: NoiseTable,
    blur: BlurScratch,
}

impl BoardRenderer {
    /// Casts the lab background once per camera (this takes a moment).
    pub fn new(
        calibration: &StereoCalibration,
        options: RenderOptions,
    ) -> Result<Self, RenderError> {
        let (width, height, backgrounds) = cast_backgrounds(calibration, options.background_seed)?;
        let cameras = calibration.cameras();
        Ok(Self {
            cameras,
            width,
            height,
            backgrounds,
            noise: NoiseTable::new(width * height * 3, options.noise_sigma, options.seed),
            blur: BlurScratch::new(width, height),
        })
    }

    /// Bytes of one image (`width * height * 3`).
    pub fn image_bytes(&self) -> usize {
        self.width * self.height * 3
    }

    /// Renders one view into `left` and `right` (BGR8, stride = width * 3). Each call
    /// advances the noise sequence, so view n of a renderer is reproducible.
    pub fn render(
        &mut self,
        board: &ChessBoard,
        shot: &BoardShot,
        left: &mut [u8],
        right: &mut [u8],
    ) -> Result<(), RenderError> {
        super::render::check_buffers(self.width, self.height, left, right)?;
        for (index, out) in [(0, left), (1, right)] {
            out.copy_from_slice(&self.backgrounds[index]);
            let cam = self.cameras[index];
            if let Some(roi) = self.roi(&cam, board, shot) {
                self.blur.save_background(out, self.width, roi);
                paint_board(&cam, board, shot, roi, self.width, out, &mut self.blur.mask);
                if shot.blur_px.length() >= 0.5 {
                    self.blur.apply(out, self.width, roi, shot.blur_px);
                }
            }
            self.noise.apply(out);
        }
        Ok(())
    }

    /// Pixels the board (and its blur) may touch, or `None` when it is out of sight.
    fn roi(&self, cam: &PinholeCamera, board: &ChessBoard, shot: &BoardShot) -> Option<Roi> {
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for uv in outline(board) {
            let px = cam.project(shot.pose.point(uv))?;
            lo = lo.min(px);
            hi = hi.max(px);
        }
        let pad = shot.blur_px.abs() / 2.0 + DVec2::splat(3.0);
        let (lo, hi) = (lo - pad, hi + pad);
        let x0 = lo.x.floor().max(0.0);
        let y0 = lo.y.floor().max(0.0);
        let x1 = hi.x.ceil().min(self.width as f64 - 1.0);
        let y1 = hi.y.ceil().min(self.height as f64 - 1.0);
        if !(x1 >= x0 && y1 >= y0) {
            return None;
        }
        Some(Roi {
            x0: x0 as usize,
            y0: y0 as usize,
            width: (x1 - x0) as usize + 1,
            height: (y1 - y0) as usize + 1,
        })
    }
}

/// Grey level of the board at board coordinates `uv` (m), or `None` off the plate.
fn board_grey(board: &ChessBoard, extent: (DVec2, DVec2), uv: DVec2) -> Option<f64> {
    let (lo, hi) = extent;
    if uv.x < lo.x || uv.y < lo.y || uv.x > hi.x || uv.y > hi.y {
        return None;
    }
    let s = board.square_m;
    let (i, j) = ((uv.x / s).floor(), (uv.y / s).floor());
    let in_squares = i >= -1.0
        && j >= -1.0
        && i < f64::from(board.inner_cols)
        && j < f64::from(board.inner_rows);
    if in_squares && (i + j).rem_euclid(2.0) == 0.0 {
        Some(BLACK)
    } else {
        Some(WHITE)
    }
}

/// Supersampled board over the background already in `out`, inside `roi`; `mask` (full
/// image) gets 255 wherever the board covers part of a pixel, for the motion blur.
fn paint_board(
    cam: &PinholeCamera,
    board: &ChessBoard,
    shot: &BoardShot,
    roi: Roi,
    width: usize,
    out: &mut [u8],
    mask: &mut [u8],
) {
    // Board frame in the camera frame: x_cam = rot x_board + t.
    let rot = cam.rot_cam_base * shot.pose.rot_base_board;
    let t = cam.to_camera(shot.pose.origin_base_m);
    let inv = rot.transpose();
    let t_board = inv * t;
    let extent = board_extent(board);
    let samples = (SUPERSAMPLING * SUPERSAMPLING) as f64;
    let step = 1.0 / SUPERSAMPLING as f64;
    for y in roi.y0..roi.y0 + roi.height {
        for x in roi.x0..roi.x0 + roi.width {
            let (mut sum, mut hits) = (0.0, 0usize);
            for sy in 0..SUPERSAMPLING {
                for sx in 0..SUPERSAMPLING {
                    let px = DVec2::new(
                        x as f64 + (sx as f64 + 0.5) * step - 0.5,
                        y as f64 + (sy as f64 + 0.5) * step - 0.5,
                    );
                    let n = cam.undistort(cam.pixel_to_normalized(px));
                    // Ray x_cam = l (n, 1) meets the board plane z_board = 0.
                    let dir = inv * DVec3::new(n.x, n.y, 1.0);
                    if dir.z.abs() < 1e-12 {
                        continue;
                    }
                    let l = t_board.z / dir.z;
                    if l <= 0.0 {
                        continue;
                    }
                    let q = dir * l - t_board;
                    if let Some(g) = board_grey(board, extent, DVec2::new(q.x, q.y)) {
                        sum += g * shot.gain;
                        hits += 1;
                    }
                }
            }
            if hits == 0 {
                continue;
            }
            mask[y * width + x] = 255;
            let miss = (samples - hits as f64) / samples;
            let p = &mut out[(y * width + x) * 3..][..3];
            for c in p.iter_mut() {
                let v = sum / samples + f64::from(*c) * miss;
                *c = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Kengoro's head rig with some lens distortion, at the base origin.
    fn rig() -> StereoCalibration {
        StereoCalibration {
            d1: [-0.05, 0.01, 0.0, 0.0, 0.0],
            d2: [-0.05, 0.01, 0.0, 0.0, 0.0],
            r_base_left: DMat3::IDENTITY,
            t_base_left: DVec3::ZERO,
            ..StereoCalibration::kengoro_head()
        }
    }

    #[test]
    fn shots_are_seeded_and_show_the_board_in_both_eyes() {
        let board = ChessBoard::default();
        let a = random_shots(&rig(), &board, 5, 11).unwrap();
        assert_eq!(a, random_shots(&rig(), &board, 5, 11).unwrap());
        assert_ne!(a, random_shots(&rig(), &board, 5, 12).unwrap());
        let cams = rig().cameras();
        for s in &a {
            assert!(acceptable(&cams, &board, &s.pose));
        }
    }

    /// The first inner corner is where four squares meet: the pixels diagonally around it
    /// are dark, light, dark, light, in the image of either camera.
    #[test]
    fn squares_meet_at_the_projected_corner() {
        let board = ChessBoard::default();
        let calib = rig();
        let shot = BoardShot {
            blur_px: DVec2::ZERO,
            gain: 1.0,
            ..random_shots(&calib, &board, 1, 3).unwrap()[0]
        };
        let mut r = BoardRenderer::new(
            &calib,
            RenderOptions {
                noise_sigma: 0.0,
                ..RenderOptions::default()
            },
        )
        .unwrap();
        let n = r.image_bytes();
        let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
        r.render(&board, &shot, &mut left, &mut right).unwrap();
        let s = board.square_m;
        for (cam, img) in calib.cameras().iter().zip([&left, &right]) {
            let at = |uv: DVec2| {
                let p = cam.project(shot.pose.point(uv)).unwrap();
                img[(p.y.round() as usize * cam.width as usize + p.x.round() as usize) * 3]
            };
            let q = s * 0.4;
            let quads = [
                at(DVec2::new(-q, -q)),
                at(DVec2::new(q, -q)),
                at(DVec2::new(q, q)),
                at(DVec2::new(-q, q)),
            ];
            assert!(quads[0] < 60 && quads[2] < 60, "{quads:?}");
            assert!(quads[1] > 180 && quads[3] > 180, "{quads:?}");
        }
    }
}
