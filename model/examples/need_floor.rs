//! How low experiment 1's antagonist peak can go on the model: the tension the planned
//! motion needs ([`myoflow_model::dynamics::needed_tensions_along`]) on the muscles the
//! paper's velocity rule calls antagonists. Where that floor is above half a robot's first
//! peak, no antagonist modifier that keeps the arm on its path can halve the peak.
//! Prints the floor (muscle, time, N) and each muscle's largest need while an antagonist.
//!
//! `cargo run --release --example need_floor -- [ROBOT.toml] [MOTION.toml]` from the
//! workspace root (defaults: the shipped robot and `config/motions/reach.toml`).

use myoflow_model::dynamics::needed_tensions_along;
use myoflow_model::kinematics::muscle_lengths_along;
use myoflow_model::laws::Role;
use myoflow_model::laws::{DEFAULT_DEAD_BAND_M_PER_S, DEFAULT_NEED_WEIGHT_M, classify_trajectory};
use myoflow_model::{Motion, Robot};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let robot_file = args
        .next()
        .unwrap_or("config/robots/kengoro-right-arm.toml".into());
    let motion_file = args.next().unwrap_or("config/motions/reach.toml".into());
    let robot = Robot::load(&robot_file)?;
    let motion = Motion::load(&motion_file, &robot)?;
    let (m, dt) = (robot.muscle_count(), 1e-3);
    let need = needed_tensions_along(&robot, &motion, dt, DEFAULT_NEED_WEIGHT_M)?;
    let cycles = need.len() / m;
    let lengths = muscle_lengths_along(&robot, &motion, cycles, (dt * 1e9) as u64);
    let mut roles = vec![Role::Agonist; cycles * m];
    classify_trajectory(&lengths, m, dt, DEFAULT_DEAD_BAND_M_PER_S, &mut roles)?;
    let mut per_muscle = vec![(0.0f64, 0usize); m];
    for c in 0..cycles {
        for i in (0..m).filter(|&i| roles[c * m + i].is_antagonist()) {
            if need[c * m + i] > per_muscle[i].0 {
                per_muscle[i] = (need[c * m + i], c);
            }
        }
    }
    let (floor_muscle, &(floor, at)) = per_muscle
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.0.total_cmp(&b.1.0))
        .ok_or("no muscles")?;
    println!(
        "floor: {:.1} N on {} at {:.3} s (the largest need of a muscle while an antagonist)",
        floor,
        robot.muscles[floor_muscle].name,
        at as f64 * dt
    );
    for (i, &(t, c)) in per_muscle.iter().enumerate().filter(|(_, p)| p.0 > 0.0) {
        println!(
            "{:>24} {:6.1} N at {:.3} s",
            robot.muscles[i].name,
            t,
            c as f64 * dt
        );
    }
    Ok(())
}
