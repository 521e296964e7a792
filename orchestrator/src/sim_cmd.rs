//! `myoflow sim …`: the fake hardware on its own — what the cameras see, and a motion
//! tracked under Eq. (2) without modifiers.

use crate::InputError;
use crate::model_cmd::load;
use anyhow::{Context, Result, anyhow};
use clap::{Args, Subcommand};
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

pub fn run(cmd: SimCommand) -> Result<()> {
    match cmd {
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
