//! How far Eq. 2 leaves the arm from its reference: the static sag at the forehand's hit
//! pose and the tracking errors of the shipped motions, with a perfect model and with the
//! shipped path errors. `cargo run --release -p myoflow-fakehw --example sag` from the
//! workspace root; `ROBOT=path.toml` tries another description.

use myoflow_fakehw::plant::{PathErrorConfig, Plant, PlantConfig};
use myoflow_fakehw::track::Tracker;
use myoflow_fakehw::world::WorldConfig;
use myoflow_model::{Motion, Robot};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

#[derive(serde::Deserialize)]
struct Scene {
    world: WorldConfig,
}

fn track(robot: &Robot, file: &str, config: &PlantConfig, world: WorldConfig) -> Result<()> {
    let motion = Motion::load(file, robot)?;
    let (n, duration) = (robot.dof(), motion.duration_s());
    let mut tracker = Tracker::new(robot.clone(), motion.clone(), config, world, 1)?;
    let (mut sq, mut q) = (vec![0.0; n], vec![0.0; n]);
    let cycles = (duration * 1000.0).round() as u64;
    tracker.run_motion(|t| {
        // The plant is 1 ms further on than the reference it was given.
        motion.sample(t.cycle() as f64 * 1e-3, &mut q);
        for (s, (a, b)) in sq.iter_mut().zip(t.plant().q().iter().zip(&q)) {
            *s += (a - b) * (a - b);
        }
    })?;
    let r = tracker.report();
    println!(
        "{file}: joint rms {:.4} rad, face rms {:.4} m, hit {}, miss {:.3} m, antagonist peak {:.1} N ({} at {:.2} s)",
        r.joint_rms_error_rad,
        r.face_rms_error_m,
        r.hit,
        r.miss_distance_m,
        r.antagonist_peak_tension_n,
        r.antagonist_peak_muscle,
        r.antagonist_peak_time_s
    );
    for (j, s) in robot.joints.iter().zip(&sq) {
        print!(" {}:{:.3}", j.name, (s / cycles as f64).sqrt());
    }
    println!();
    Ok(())
}

fn main() -> Result<()> {
    let path = std::env::var("ROBOT").unwrap_or("config/robots/kengoro-right-arm.toml".into());
    let robot = Robot::load(&path)?;
    let scene: Scene = toml::from_str(&std::fs::read_to_string("config/scenes/badminton.toml")?)?;
    let exact = PlantConfig {
        errors: PathErrorConfig::none(),
        ..PlantConfig::default()
    };
    let motion = Motion::load("config/motions/forehand.toml", &robot)?;
    let mut hit = vec![0.0; robot.dof()];
    motion.sample(motion.hit_time_s.unwrap_or(0.0), &mut hit);
    let mut plant = Plant::new(&robot, &exact, 1)?;
    plant.settle_held(&robot, &hit, 5.0)?;
    print!("sag at the hit pose, rad:");
    for ((j, a), b) in robot.joints.iter().zip(plant.q()).zip(&hit) {
        print!(" {}:{:+.3}", j.name, a - b);
    }
    println!();
    for (what, config) in [
        ("perfect model", exact),
        ("shipped errors", PlantConfig::default()),
    ] {
        println!("-- {what}");
        for file in ["config/motions/forehand.toml", "config/motions/reach.toml"] {
            track(&robot, file, &config, scene.world)?;
        }
    }
    Ok(())
}
