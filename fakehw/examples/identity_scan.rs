//! Which robot identities (path-error seeds) give the experiments their starting point: the
//! forehand planned on the model misses the shuttle, and the antagonists pull. For each
//! seed, tracks the forehand and the reach with Eq. 2 (no modifiers) and prints the miss,
//! the antagonist peak and the face-to-shuttle distance at the planned hit.
//!
//! `cargo run --release -p myoflow-fakehw --example identity_scan -- [FIRST LAST]`
//! from the workspace root (default seeds 1..=20); `POSE_RAD`, `WIRE_M`, `VIA_MAX_M`
//! override the error sizes of [`PathErrorConfig::default`].

use myoflow_fakehw::plant::{PathErrorConfig, PlantConfig};
use myoflow_fakehw::track::{TrackReport, Tracker};
use myoflow_fakehw::world::WorldConfig;
use myoflow_model::{Motion, Robot};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

#[derive(serde::Deserialize)]
struct Scene {
    world: WorldConfig,
}

fn env_or(name: &str, default: f64) -> Result<f64> {
    Ok(match std::env::var(name) {
        Ok(v) => v.parse()?,
        Err(_) => default,
    })
}

/// Runs `motion` to its end; returns the report and the true face-to-shuttle distance at
/// the planned hit (m), if the motion has one.
fn track(
    robot: &Robot,
    motion: &Motion,
    config: &PlantConfig,
    world: WorldConfig,
) -> Result<(TrackReport, Option<f64>)> {
    let mut tracker = Tracker::new(robot.clone(), motion.clone(), config, world, 1)?;
    let hit_cycle = motion.hit_time_s.map(|h| (h * 1000.0).round() as u64);
    let mut at_hit = None;
    tracker.run_motion(|t| {
        if Some(t.cycle()) == hit_cycle {
            let face = t
                .plant()
                .kinematics()
                .racket_face_center(t.plant().true_robot());
            at_hit = Some((face - t.world().shuttle_position_m()).length());
        }
    })?;
    Ok((tracker.report(), at_hit))
}

fn main() -> Result<()> {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<std::result::Result<_, _>>()?;
    let (first, last) = match args[..] {
        [a, b] => (a, b),
        _ => (1, 20),
    };
    let robot = Robot::load("config/robots/kengoro-right-arm.toml")?;
    let scene: Scene = toml::from_str(&std::fs::read_to_string("config/scenes/badminton.toml")?)?;
    let forehand = Motion::load("config/motions/forehand.toml", &robot)?;
    let reach = Motion::load("config/motions/reach.toml", &robot)?;
    let base = PathErrorConfig::default();
    let errors = PathErrorConfig {
        calibration_pose_error_max_rad: env_or("POSE_RAD", base.calibration_pose_error_max_rad)?,
        wire_offset_max_m: env_or("WIRE_M", base.wire_offset_max_m)?,
        via_point_max_m: env_or("VIA_MAX_M", base.via_point_max_m)?,
        ..base
    };
    println!("{errors:?}");
    println!(
        "seed  hit  miss_m  face_to_shuttle_m  swing_ant_peak_N (muscle)  reach_ant_peak_N (muscle)  reach_face_rms_m"
    );
    for seed in first..=last {
        let config = PlantConfig {
            errors: PathErrorConfig { seed, ..errors },
            ..PlantConfig::default()
        };
        let (s, at_hit) = track(&robot, &forehand, &config, scene.world)?;
        let (r, _) = track(&robot, &reach, &config, scene.world)?;
        println!(
            "{seed:4}  {:5}  {:.3}  {:.3}  {:6.1} ({})  {:6.1} ({})  {:.3}",
            s.hit,
            s.miss_distance_m,
            at_hit.unwrap_or(f64::NAN),
            s.antagonist_peak_tension_n,
            s.antagonist_peak_muscle,
            r.antagonist_peak_tension_n,
            r.antagonist_peak_muscle,
            r.face_rms_error_m,
        );
    }
    Ok(())
}
