//! The shipped motions on the fake hardware under Eq. 2 (what `myoflow sim track` runs):
//! with a perfect model the arm follows its reference closely and the planned swing hits;
//! with the shipped path errors the swing misses and antagonists pull hard, but the racket
//! stays near the shuttle and in the head cameras' view, so that vision can correct it.

use glam::DVec3;
use myoflow_fakehw::camera::{PinholeCamera, StereoCalibration};
use myoflow_fakehw::plant::{PathErrorConfig, PlantConfig};
use myoflow_fakehw::track::{TrackReport, Tracker};
use myoflow_fakehw::truth::GroundTruth;
use myoflow_fakehw::world::WorldConfig;
use myoflow_model::laws::KGF_N;
use myoflow_model::{Motion, Robot};
use std::path::PathBuf;

fn workspace(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

fn robot() -> Robot {
    Robot::load(workspace("config/robots/kengoro-right-arm.toml")).expect("the shipped robot")
}

fn motion(robot: &Robot, name: &str) -> Motion {
    Motion::load(workspace(&format!("config/motions/{name}.toml")), robot).expect("a motion")
}

/// The shipped scene's world: the shuttle hangs where the planned swing's face passes.
fn world() -> WorldConfig {
    #[derive(serde::Deserialize)]
    struct Scene {
        world: WorldConfig,
    }
    let text = std::fs::read_to_string(workspace("config/scenes/badminton.toml")).unwrap();
    toml::from_str::<Scene>(&text).unwrap().world
}

fn cameras() -> [PinholeCamera; 2] {
    StereoCalibration::load(&workspace("config/cameras/kengoro-head.yaml"))
        .expect("the shipped calibration")
        .cameras()
}

fn zero_error() -> PlantConfig {
    PlantConfig {
        errors: PathErrorConfig::none(),
        ..PlantConfig::default()
    }
}

/// The truth at one instant near the planned hit.
#[derive(Debug)]
struct NearHit {
    /// Time from the planned hit, s.
    dt_s: f64,
    /// True face centre to the cork, m.
    face_to_shuttle_m: f64,
    /// Per camera: all four marker corners project inside the image.
    inside: [bool; 2],
    /// Per camera: angle between the marker's normal and the direction to the camera, deg.
    facing_deg: [f64; 2],
}

/// Instants around the planned hit at which the truth is checked, ms.
const NEAR_HIT_MS: [i64; 5] = [-100, -50, 0, 50, 100];

/// Tracks the whole motion; records the truth at the instants of [`NEAR_HIT_MS`] when the
/// motion has a hit time.
fn track(
    robot: &Robot,
    name: &str,
    config: &PlantConfig,
    seed: u64,
) -> (TrackReport, Vec<NearHit>) {
    let motion = motion(robot, name);
    let hit_ms = motion.hit_time_s.map(|h| (h * 1000.0).round() as i64);
    let mut tracker = Tracker::new(robot.clone(), motion, config, world(), seed).unwrap();
    let cams = cameras();
    let mut near = Vec::new();
    let mut look = |tracker: &Tracker| {
        let Some(hit_ms) = hit_ms else { return };
        let now_ms = (tracker.plant().time_ns() / 1_000_000) as i64;
        let Some(&dt) = NEAR_HIT_MS.iter().find(|&&k| hit_ms + k == now_ms) else {
            return;
        };
        let truth = GroundTruth::of(tracker.plant(), tracker.world());
        let corners = truth.marker_corners_world.map(DVec3::from_array);
        let centre = corners.iter().copied().sum::<DVec3>() / 4.0;
        // OpenCV order top-left, top-right, bottom-right, bottom-left: x right, y up.
        let normal = (corners[1] - corners[0])
            .cross(corners[0] - corners[3])
            .normalize();
        let inside = cams.map(|c| {
            corners
                .iter()
                .all(|p| c.project(*p).is_some_and(|px| c.in_image(px)))
        });
        let facing_deg = cams.map(|c| {
            normal
                .dot((c.centre() - centre).normalize())
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        });
        near.push(NearHit {
            dt_s: dt as f64 * 1e-3,
            face_to_shuttle_m: (DVec3::from_array(truth.racket_face)
                - DVec3::from_array(truth.shuttle))
            .length(),
            inside,
            facing_deg,
        });
    };
    tracker.run_motion(&mut look).unwrap();
    (tracker.report(), near)
}

fn assert_marker_seen(near: &[NearHit], what: &str) {
    assert_eq!(near.len(), NEAR_HIT_MS.len(), "{what}: {near:?}");
    for n in near {
        assert!(
            n.inside == [true, true] && n.facing_deg.iter().all(|a| *a < 60.0),
            "{what}: the marker is not seen well by both cameras at {:+.2} s: {n:?}",
            n.dt_s
        );
    }
}

#[test]
fn with_a_perfect_model_eq2_follows_the_motions_closely_and_the_swing_hits() {
    let robot = robot();
    // Measured: forehand 0.026 rad / 0.048 m, reach 0.028 rad / 0.051 m (before the arm
    // was stiffened: 0.107 rad / 0.33 m and 0.137 rad / 0.37 m). The face error is mostly
    // the shoulder's residual sag of 0.04-0.07 rad at the raised hit pose, and lag.
    let (swing, near) = track(&robot, "forehand", &zero_error(), 1);
    println!("forehand, zero error: {swing:?}\n{near:?}");
    assert!(swing.joint_rms_error_rad < 0.028, "{swing:?}");
    assert!(swing.face_rms_error_m < 0.052, "{swing:?}");
    assert!(
        swing.hit,
        "the planned swing misses on a perfect model: {swing:?}"
    );
    assert_marker_seen(&near, "forehand, zero error");
}

#[test]
fn with_the_shipped_errors_the_swing_misses_within_reach_of_the_cameras() {
    let robot = robot();
    for seed in 1..=5 {
        let (r, near) = track(&robot, "forehand", &PlantConfig::default(), seed);
        println!("forehand, shipped error, seed {seed}: {r:?}\n{near:?}");
        // The paper's swing 1: a miss by more than the face's half width, antagonists
        // above 3 kgf.
        assert!(!r.hit && r.miss_distance_m > 0.11, "seed {seed}: {r:?}");
        assert!(
            r.antagonist_peak_tension_n > 3.0 * KGF_N,
            "seed {seed}: {r:?}"
        );
        // Correctable: near the shuttle at the planned hit, and the marker in view of both
        // eyes, facing them, from 0.1 s before to 0.1 s after it.
        let at_hit = near.iter().find(|n| n.dt_s == 0.0).unwrap();
        assert!(at_hit.face_to_shuttle_m < 0.3, "seed {seed}: {at_hit:?}");
        assert_marker_seen(&near, &format!("forehand, shipped error, seed {seed}"));
    }
}

/// Experiment 1 measures the internal force that the path errors cause, which is what the
/// antagonist modifier removes. The tension the motion itself needs (braking, holding the
/// arm up) it must leave, so the reach may need little of it: on the ideal robot its
/// antagonists peak below 35 % of the shipped robot's, or no modifier could halve the peak.
/// The first, faster reach needed 61 % (93 N on infraspinatus).
#[test]
fn the_reach_loads_its_antagonists_mostly_through_the_path_errors() {
    let robot = robot();
    let (ideal, _) = track(&robot, "reach", &zero_error(), 1);
    println!("reach, zero error: {ideal:?}");
    assert!(ideal.joint_rms_error_rad < 0.031, "{ideal:?}");
    assert!(ideal.face_rms_error_m < 0.056, "{ideal:?}");
    let (shipped, _) = track(&robot, "reach", &PlantConfig::default(), 1);
    println!("reach, shipped error: {shipped:?}");
    assert!(
        ideal.antagonist_peak_tension_n < 0.35 * shipped.antagonist_peak_tension_n,
        "ideal {ideal:?}\nshipped {shipped:?}"
    );
}
