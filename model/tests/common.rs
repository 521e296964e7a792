//! Shared helpers of the model's integration tests.
#![allow(dead_code)]

use myoflow_model::Robot;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

pub fn shipped_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/robots/kengoro-right-arm.toml")
}

pub fn shipped() -> Robot {
    Robot::load(shipped_path()).expect("the shipped robot loads")
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A pose drawn uniformly within the joint limits.
pub fn random_pose(robot: &Robot, rng: &mut ChaCha8Rng) -> Vec<f64> {
    robot
        .joints
        .iter()
        .map(|j| rng.random_range(j.lower..j.upper))
        .collect()
}
