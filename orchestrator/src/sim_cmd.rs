//! `myoflow sim …`: the fake hardware on its own — what the cameras see, and a motion
//! tracked under Eq. (2) without modifiers.

use crate::InputError;
use crate::calibrate_cmd::BoardArgs;
use crate::model_cmd::load;
use anyhow::{Context, Result, anyhow};
use clap::{Args, Subcommand};
use myoflow_fakehw::camera::board::{BoardRenderer, random_shots};
use myoflow_fakehw::camera::{RenderOptions, StereoCalibration, StereoRenderer, write_png};
use myoflow_fakehw::plant::PlantConfig;
use myoflow_fakehw::track::Tracker;
use myoflow_fakehw::truth::GroundTruth;
use myoflow_fakehw::world::WorldConfig;
use myoflow_model::Motion;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum SimCommand {
    /// Render what the head cameras see at a time of the shipped swing, with ground truth.
    Snapshot {
        /// Simulated time into the swing, s.
        #[arg(long)]
        at: f64,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value = "config/motions/forehand.toml")]
        motion: PathBuf,
        #[arg(long, default_value = "config/cameras/kengoro-head.yaml")]
        calibration: PathBuf,
        #[command(flatten)]
        files: SimFiles,
    },
    /// Render chessboard image pairs through the stereo rig, for `myoflow calibrate stereo`.
    ///
    /// Writes left-NNN.png / right-NNN.png (the naming `calibrate stereo` reads) and
    /// rig.yaml, the calibration they were rendered with. The board is placed at seeded
    /// random distances (0.35-1.2 m), positions and tilts (10-40 degrees), fully in both
    /// images, with the rig's distortion, a little motion blur, lighting changes and the
    /// fake cameras' sensor noise: the same seed writes the same images.
    CalibrationImages {
        #[arg(long)]
        out: PathBuf,
        /// Image pairs to render.
        #[arg(long, default_value_t = 20)]
        pairs: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The rig to render with.
        #[arg(long, default_value = "config/cameras/kengoro-head.yaml")]
        calibration: PathBuf,
        #[command(flatten)]
        board: BoardArgs,
    },
    /// Track a motion's model reference lengths with Eq. (2) on the plant; no modifiers.
    Track {
        #[arg(long)]
        motion: PathBuf,
        /// Simulated time, s.
        #[arg(long)]
        duration: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The robot's identity: the seed of the plant's tendon-path errors, in place of
        /// the scene's `[plant.errors] seed` (default: the scene's, else the shipped 14).
        #[arg(long)]
        identity: Option<u64>,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        files: SimFiles,
    },
}

#[derive(Args)]
pub struct SimFiles {
    /// Robot description (the kinematic model; the plant perturbs its tendon paths).
    #[arg(long, default_value = "config/robots/kengoro-right-arm.toml")]
    robot: PathBuf,
    /// Scene: `[world]` (shuttle, launch) and optional `[plant]` settings.
    #[arg(long, default_value = "config/scenes/badminton.toml")]
    scene: PathBuf,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    world: WorldConfig,
    #[serde(default)]
    plant: PlantConfig,
}

fn input(e: impl Into<anyhow::Error>) -> anyhow::Error {
    InputError(e.into()).into()
}

fn load_scene(path: &Path) -> Result<SceneFile> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| input(anyhow!("{}: cannot read: {e}", path.display())))?;
    toml::from_str(&text).map_err(|e| input(anyhow!("{}: {}", path.display(), e.message().trim())))
}

/// The tracker on the scene's robot, or on robot `identity` (its tendon-path error seed).
fn tracker(files: &SimFiles, motion: &Path, seed: u64, identity: Option<u64>) -> Result<Tracker> {
    let robot = load(&files.robot)?;
    let motion = Motion::load(motion, &robot).map_err(input)?;
    let scene = load_scene(&files.scene)?;
    let plant = match identity {
        Some(i) => scene.plant.with_identity(i),
        None => scene.plant,
    };
    Tracker::new(robot, motion, &plant, scene.world, seed).map_err(input)
}

fn positive_time(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(input(anyhow!("--{name}: {v} is not a time >= 0 s")))
    }
}

fn calibration_images(
    out: &Path,
    pairs: usize,
    seed: u64,
    calibration: &Path,
    board: &BoardArgs,
) -> Result<()> {
    if pairs == 0 {
        return Err(input(anyhow!("--pairs: must be at least 1")));
    }
    let board = board.board()?;
    let calib = StereoCalibration::load(calibration).map_err(input)?;
    let shots = random_shots(&calib, &board, pairs, seed).map_err(input)?;
    let mut renderer = BoardRenderer::new(
        &calib,
        RenderOptions {
            seed,
            ..RenderOptions::default()
        },
    )?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let n = renderer.image_bytes();
    let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
    let digits = pairs.to_string().len().max(3);
    let (w, h) = (calib.image_width, calib.image_height);
    for (i, shot) in shots.iter().enumerate() {
        renderer.render(&board, shot, &mut left, &mut right)?;
        let id = format!("{:0digits$}", i + 1);
        write_png(&out.join(format!("left-{id}.png")), &left, w, h)?;
        write_png(&out.join(format!("right-{id}.png")), &right, w, h)?;
    }
    calib.save(&out.join("rig.yaml"))?;
    println!(
        "wrote {pairs} pairs (left-*.png, right-*.png) and rig.yaml to {} \
         (board {}x{} inner corners of {} m, seed {seed})",
        out.display(),
        board.inner_cols,
        board.inner_rows,
        board.square_m
    );
    Ok(())
}

pub fn run(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::CalibrationImages {
            out,
            pairs,
            seed,
            calibration,
            board,
        } => calibration_images(&out, pairs, seed, &calibration, &board),
        SimCommand::Track {
            motion,
            duration,
            seed,
            identity,
            json,
            files,
        } => {
            let duration = positive_time("duration", duration)?;
            let mut t = tracker(&files, &motion, seed, identity)?;
            let identity = t.plant().config().errors.seed;
            t.run_for(duration)?;
            let r = t.report();
            if json {
                println!(
                    "{}",
                    serde_json::json!({
                        "identity": identity,
                        "state_hash": r.state_hash,
                        "peak_tension_N": r.peak_tension_n,
                        "antagonist_peak_tension_N": r.antagonist_peak_tension_n,
                        "antagonist_peak_muscle": r.antagonist_peak_muscle,
                        "antagonist_peak_time_s": r.antagonist_peak_time_s,
                        "antagonist_mean_tension_N": r.antagonist_mean_tension_n,
                        "agonist_mean_tension_N": r.agonist_mean_tension_n,
                        "hit": r.hit,
                        "miss_distance_m": r.miss_distance_m,
                        "joint_rms_error_rad": r.joint_rms_error_rad,
                        "face_rms_error_m": r.face_rms_error_m,
                        "duration_s": r.duration_s,
                    })
                );
            } else {
                println!(
                    "{} s of {} on the fake arm (robot {identity}, seed {seed}):",
                    r.duration_s,
                    motion.display()
                );
                println!(
                    "  {}",
                    if r.hit {
                        "HIT".to_owned()
                    } else {
                        format!("miss by {:.3} m", r.miss_distance_m)
                    }
                );
                println!(
                    "  peak tension {:.1} N, antagonist peak {:.1} N (mean {:.1} N), agonist mean {:.1} N",
                    r.peak_tension_n,
                    r.antagonist_peak_tension_n,
                    r.antagonist_mean_tension_n,
                    r.agonist_mean_tension_n
                );
                println!(
                    "  tracking: joints {:.4} rad RMS, racket face {:.4} m RMS; state hash {}",
                    r.joint_rms_error_rad, r.face_rms_error_m, r.state_hash
                );
            }
            Ok(())
        }
        SimCommand::Snapshot {
            at,
            out,
            seed,
            motion,
            calibration,
            files,
        } => {
            let at = positive_time("at", at)?;
            let calib = StereoCalibration::load(&calibration).map_err(input)?;
            let mut t = tracker(&files, &motion, seed, None)?;
            t.run_for(at)?;
            let scene = GroundTruth::scene(t.plant(), t.world());
            let truth = GroundTruth::of(t.plant(), t.world());
            let mut renderer = StereoRenderer::new(
                &calib,
                RenderOptions {
                    seed,
                    ..RenderOptions::default()
                },
            )?;
            let n = renderer.image_bytes();
            let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
            renderer.render(&scene, &mut left, &mut right)?;
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {}", out.display()))?;
            let (w, h) = (calib.image_width, calib.image_height);
            write_png(&out.join("left.png"), &left, w, h)?;
            write_png(&out.join("right.png"), &right, w, h)?;
            calib.save(&out.join("calibration.yaml"))?;
            std::fs::write(
                out.join("truth.json"),
                serde_json::to_string_pretty(&truth)? + "\n",
            )
            .with_context(|| format!("cannot write {}", out.join("truth.json").display()))?;
            println!(
                "wrote left.png, right.png, calibration.yaml, truth.json to {} (t = {:.3} s)",
                out.display(),
                truth.t
            );
            Ok(())
        }
    }
}
