//! Shared by the driver's integration tests: the project's robot and message builders.

#![allow(dead_code)]

use myoflow_model::Robot;
use myoflow_schema::{Header, MuscleRef, SensorReading};

pub fn robot() -> Robot {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/kengoro-right-arm.toml"
    );
    Robot::load(path).expect("the shipped robot loads")
}

/// A reference of `lengths` published at `publish_ns`.
pub fn reference(publish_ns: u64, lengths: &[f64]) -> MuscleRef {
    let mut r = MuscleRef::zeroed();
    r.header = Header {
        publish_ns,
        ..Header::ZERO
    };
    r.count = lengths.len() as u32;
    r.length_ref_m[..lengths.len()].copy_from_slice(lengths);
    r
}

/// A sensor reading with lengths `lengths` and tension 20 N everywhere.
pub fn sensors(lengths: &[f64]) -> SensorReading {
    let mut s = SensorReading::zeroed();
    s.count = lengths.len() as u32;
    s.length_m[..lengths.len()].copy_from_slice(lengths);
    for t in &mut s.tension_n[..lengths.len()] {
        *t = 20.0;
    }
    s
}
