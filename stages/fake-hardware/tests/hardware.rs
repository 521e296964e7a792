//! The fake-hardware cycle against the plant and world it wraps: sensors under commands,
//! closed-loop holding, the board watchdog, determinism, trial resets and outcomes, and the
//! world state against the ground truth.

use glam::{DQuat, DVec3};
use myoflow_fake_hardware::{FakeHardware, FakeHardwareError, SceneFile};
use myoflow_fakehw::truth::GroundTruth;
use myoflow_model::laws::motor::{clamp_tensions, target_tensions};
use myoflow_model::{Kinematics, Motion, Robot};
use myoflow_schema::{
    Header, MotionEvent, MotionEventKind, MotorCommand, SensorReading, WorldState,
};
use std::path::Path;

const ROBOT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/robots/kengoro-right-arm.toml"
);
const SCENE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/scenes/badminton.toml"
);
const MOTION: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/motions/forehand.toml"
);
const MS: u64 = 1_000_000;

fn robot() -> Robot {
    Robot::load(ROBOT).unwrap()
}

fn shipped_scene() -> SceneFile {
    SceneFile::load(Path::new(SCENE)).unwrap()
}

fn start_pose(robot: &Robot) -> Vec<f64> {
    let motion = Motion::load(MOTION, robot).unwrap();
    let mut q = vec![0.0; robot.dof()];
    motion.sample(0.0, &mut q);
    q
}

fn command(seq: u64, targets: &[f64]) -> MotorCommand {
    let mut c = MotorCommand::zeroed();
    c.header.seq = seq;
    c.count = targets.len() as u32;
    c.target_tension_n[..targets.len()].copy_from_slice(targets);
    c
}

fn event(kind: MotionEventKind, trial: u32) -> MotionEvent {
    MotionEvent {
        header: Header::ZERO,
        kind,
        trial,
        cycles: 2000,
        period_ns: MS,
    }
}

/// Eq. 2 closed around the fake hardware, as the motor driver will run it: each cycle's
/// command comes from the previous cycle's sensor reading.
struct Holder {
    k: Vec<f64>,
    offset: Vec<f64>,
    t_max: Vec<f64>,
    l_ref: Vec<f64>,
    target: Vec<f64>,
}

impl Holder {
    fn new(robot: &Robot, q: &[f64]) -> Self {
        let mut kin = Kinematics::new(robot);
        kin.update(robot, q);
        let mut l_ref = vec![0.0; robot.muscle_count()];
        kin.muscle_lengths(robot, &mut l_ref);
        Self {
            k: robot.muscles.iter().map(|m| m.k).collect(),
            offset: robot.muscles.iter().map(|m| m.t_offset).collect(),
            t_max: robot.muscles.iter().map(|m| m.t_max).collect(),
            target: vec![0.0; l_ref.len()],
            l_ref,
        }
    }

    fn command(&mut self, seq: u64, sensors: &SensorReading) -> MotorCommand {
        let m = self.l_ref.len();
        target_tensions(
            &self.k,
            &sensors.length_m[..m],
            &self.l_ref,
            &self.offset,
            &mut self.target,
        )
        .unwrap();
        clamp_tensions(&mut self.target, &self.t_max).unwrap();
        command(seq, &self.target)
    }
}

/// Runs `cycles` cycles of Eq. 2 holding the pose `q` from cycle `first` on.
fn hold(
    hw: &mut FakeHardware,
    holder: &mut Holder,
    first: u64,
    cycles: u64,
    s: &mut SensorReading,
    w: &mut WorldState,
) {
    for c in first..first + cycles {
        let cmd = if c == 0 {
            command(1, hw.plant().effective_targets())
        } else {
            holder.command(c + 1, s)
        };
        hw.step(c * MS, Some(&cmd), s, w).unwrap();
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn shipped_scene_parses_and_errors_name_the_file() {
    let scene = shipped_scene();
    assert_eq!(scene.world.restitution, 0.8);
    let start = scene.world.launch.start_position_m();
    assert!((start - DVec3::new(0.6697, -0.4495, 1.2865)).length() < 1e-12);
    let err = SceneFile::from_toml_str(
        "[world]\nrestitution = 0.5\nbouncy = 1\n",
        Path::new("x.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("x.toml") && err.contains("line 3") && err.contains("bouncy"),
        "{err}"
    );
    let err = SceneFile::load(Path::new("/nonexistent/scene.toml")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/scene.toml"), "{err}");
    // Values are checked when the hardware is built.
    let bad =
        SceneFile::from_toml_str("[world]\nrestitution = 2.0\n", Path::new("y.toml")).unwrap();
    let err = FakeHardware::new(robot(), bad, 1)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("restitution"), "{err}");
}

/// Offset tensions do not hold the arm against gravity (Eq. 2's length feedback does, see
/// below): it sags onto its hanging pose. What must hold: the boards track the commanded
/// tension, every reading is finite and complete, the watchdog stays fed, the arm stays
/// inside its joint limits and comes nearly to rest.
#[test]
fn offset_tension_commands_give_finite_sensors_tracking_the_offsets() {
    let robot = robot();
    let mut hw = FakeHardware::new(robot.clone(), shipped_scene(), 1).unwrap();
    let offsets: Vec<f64> = robot.muscles.iter().map(|m| m.t_offset).collect();
    let m = robot.muscle_count();
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    s.length_m.fill(f64::NAN);
    s.tension_n.fill(f64::NAN);
    w.joint_angles_rad.fill(f64::NAN);
    for c in 0..1500u64 {
        hw.step(c * MS, Some(&command(c + 1, &offsets)), &mut s, &mut w)
            .unwrap();
        assert_eq!(s.count as usize, m);
        assert_eq!(s.board_watchdog, 0, "cycle {c}");
        assert_eq!(s.header.trace.origin_seq, c + 1);
        assert_eq!(s.header.trace.origin_capture_ns, c * MS);
        assert!(s.length_m.iter().chain(&s.tension_n).all(|v| v.is_finite()));
        assert!(
            s.length_m[m..]
                .iter()
                .chain(&s.tension_n[m..])
                .all(|&v| v == 0.0)
        );
        assert!(w.joint_angles_rad.iter().all(|v| v.is_finite()));
        for (i, mu) in robot.muscles.iter().enumerate() {
            assert!(
                s.length_m[i] > 0.0,
                "muscle {} length {}",
                mu.name,
                s.length_m[i]
            );
            // Sensor noise can read a slack wire slightly negative.
            let t = s.tension_n[i];
            assert!(
                (-2.0..=mu.t_max).contains(&t),
                "cycle {c}: {} reads {t} N",
                mu.name
            );
        }
        // The boards' wire speed is finite: while the arm falls (up to ~4 rad/s) the
        // tension lags by up to ~20 N; once it slows (the hanging wrist creeps longest,
        // against the wire drag of its moment arms), within a few newtons of noise and lag.
        let worst = max_abs_diff(&s.tension_n[..m], &offsets);
        let bound = if c > 1300 { 4.0 } else { 30.0 };
        assert!(worst < bound, "cycle {c}: tension {worst} N off the offset");
    }
    for (q, j) in hw.plant().q().iter().zip(&robot.joints) {
        assert!(
            *q > j.lower - 0.05 && *q < j.upper + 0.05,
            "{}: {q}",
            j.name
        );
    }
    let speed = hw.plant().qd().iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(speed < 0.5, "still moving at {speed} rad/s after 1.5 s");
    assert_eq!(hw.plant().faults(), 0);
}

/// With the motor driver's Eq. 2 closed through `step` (sensors of one cycle -> command of
/// the next), the arm holds the pose it was settled at.
#[test]
fn eq2_closed_through_step_holds_the_settled_pose() {
    let robot = robot();
    let q0 = start_pose(&robot);
    let mut hw = FakeHardware::new(robot.clone(), shipped_scene(), 1).unwrap();
    // 3 s (SETTLE_S) leaves a slow forearm-rotation mode creeping ~0.2 rad; 10 s does not.
    hw.settle_at_for(&q0, 10.0).unwrap();
    let settled = hw.plant().q().to_vec();
    let mut holder = Holder::new(&robot, &q0);
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    hold(&mut hw, &mut holder, 0, 1000, &mut s, &mut w);
    let drift = max_abs_diff(hw.plant().q(), &settled);
    assert!(drift < 0.02, "drifted {drift} rad in 1 s");
    assert_eq!(s.board_watchdog, 0);
    assert_eq!(w.hit, 0);
}

#[test]
fn board_watchdog_relaxes_when_commands_stop_or_repeat() {
    let robot = robot();
    let mut hw = FakeHardware::new(robot.clone(), shipped_scene(), 1).unwrap();
    let m = robot.muscle_count();
    let strong = vec![20.0; m];
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    let same = command(7, &strong);
    // The same sample (same seq) passed every cycle is one command: it feeds once.
    for c in 0..60 {
        hw.step(c * MS, Some(&same), &mut s, &mut w).unwrap();
    }
    assert_eq!(
        s.board_watchdog, 1,
        "a repeated seq must not feed the watchdog"
    );
    assert!(
        hw.plant()
            .effective_targets()
            .iter()
            .zip(&robot.muscles)
            .all(|(t, mu)| *t == mu.t_offset)
    );
    // A new command feeds it again.
    hw.step(60 * MS, Some(&command(8, &strong)), &mut s, &mut w)
        .unwrap();
    hw.step(61 * MS, None, &mut s, &mut w).unwrap();
    assert_eq!(s.board_watchdog, 0);
    assert!(hw.plant().effective_targets().iter().all(|&t| t == 20.0));
    // No commands at all: relaxed after the timeout (50 ms by default).
    for c in 62..120 {
        hw.step(c * MS, None, &mut s, &mut w).unwrap();
    }
    assert_eq!(s.board_watchdog, 1);
}

#[test]
fn a_command_for_the_wrong_muscle_count_is_reported_and_ignored() {
    let robot = robot();
    let mut hw = FakeHardware::new(robot.clone(), shipped_scene(), 1).unwrap();
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    let before = hw.plant().effective_targets().to_vec();
    let bad = command(1, &[30.0; 3]);
    let err = hw.step(0, Some(&bad), &mut s, &mut w).unwrap_err();
    assert!(
        matches!(err, FakeHardwareError::Command { got: 3, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("3 muscles"), "{err}");
    // The cycle ran anyway and the outputs are valid.
    assert_eq!(hw.cycle(), 1);
    assert_eq!(s.count as usize, robot.muscle_count());
    assert_eq!(w.header.trace.origin_seq, 1);
    assert_eq!(hw.plant().effective_targets(), &before[..]);
}

fn run_commanded(seed: u64, cycles: u64) -> (FakeHardware, SensorReading, WorldState) {
    let robot = robot();
    let mut hw = FakeHardware::new(robot.clone(), shipped_scene(), seed).unwrap();
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    let m = robot.muscle_count();
    for c in 0..cycles {
        // Varying targets, with gaps, so that commands, watchdog and noise all take part.
        let targets: Vec<f64> = (0..m)
            .map(|i| 6.0 + ((i as u64 * 7 + c) % 13) as f64)
            .collect();
        let cmd = command(c + 1, &targets);
        let cmd = (c % 5 != 4).then_some(&cmd);
        hw.step(c * MS, cmd, &mut s, &mut w).unwrap();
    }
    (hw, s, w)
}

#[test]
fn same_seed_same_state_different_seed_different_noise() {
    let (a, sa, wa) = run_commanded(3, 300);
    let (b, sb, wb) = run_commanded(3, 300);
    assert_eq!(a.state_hash(), b.state_hash());
    assert_eq!(a.plant().state_hash(), b.plant().state_hash());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&sa.tension_n), bits(&sb.tension_n));
    assert_eq!(bits(&sa.length_m), bits(&sb.length_m));
    assert_eq!(wa, wb);
    let (c, sc, _) = run_commanded(4, 300);
    assert_ne!(a.state_hash(), c.state_hash());
    assert_ne!(
        bits(&sa.tension_n),
        bits(&sc.tension_n),
        "the seed drives the tension noise"
    );
}

#[test]
fn world_state_matches_the_ground_truth() {
    let robot = robot();
    let (hw, _, w) = run_commanded(1, 200);
    let truth = GroundTruth::of(hw.plant(), hw.world());
    let n = robot.dof();
    assert_eq!(w.joint_count as usize, n);
    assert_eq!(&w.joint_angles_rad[..n], &truth.q[..]);
    assert!(w.joint_angles_rad[n..].iter().all(|&v| v == 0.0));
    assert_eq!(w.racket_face_m, truth.racket_face);
    let q = DQuat::from_array(w.racket_face_quat);
    assert!((q.length() - 1.0).abs() < 1e-12);
    let normal = q * DVec3::Z;
    assert!((normal - DVec3::from_array(truth.racket_normal)).length() < 1e-12);
    let rot = GroundTruth::face_rotation(hw.plant());
    assert!((q * DVec3::X - rot.col(0)).length() < 1e-12);
    assert_eq!(w.marker_corners_m, truth.marker_corners_world);
    assert_eq!(w.marker_id, truth.marker_id);
    assert_eq!(w.shuttle_m, truth.shuttle);
    assert_eq!(w.shuttle_velocity_mps, truth.shuttle_velocity);
    let kin = hw.plant().kinematics();
    assert_eq!(
        w.racket_grip_m,
        kin.racket_grip(hw.plant().true_robot()).to_array()
    );
    assert_eq!(w.sim_time_ns, 199 * MS);
    assert_eq!(w.header.trace.origin_seq, 200);
    assert_eq!(w.hit, 0);
}

/// A scene whose shuttle is held 5 cm above the settled racket face centre and dropped at
/// 50 ms of each trial, so a still racket is hit at its centre ~0.15 s into every trial.
fn drop_on_face(robot: &Robot, q0: &[f64]) -> (SceneFile, DVec3) {
    let mut probe = FakeHardware::new(robot.clone(), shipped_scene(), 1).unwrap();
    probe.settle_at_for(q0, 10.0).unwrap();
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    probe.step(0, None, &mut s, &mut w).unwrap();
    let start = DVec3::from_array(w.racket_face_m) + DVec3::new(0.0, 0.0, 0.05);
    let text = format!(
        "[world.launch]\nmode = \"dropped\"\nstart_m = [{}, {}, {}]\nrelease_time_s = 0.05\n",
        start.x, start.y, start.z
    );
    (
        SceneFile::from_toml_str(&text, Path::new("drop.toml")).unwrap(),
        start,
    )
}

#[test]
fn every_trial_meets_the_same_shuttle_and_outcomes_are_recorded() {
    let robot = robot();
    let q0 = start_pose(&robot);
    let (scene, start) = drop_on_face(&robot, &q0);
    let mut hw = FakeHardware::new(robot.clone(), scene, 1).unwrap();
    hw.settle_at_for(&q0, 10.0).unwrap();
    let mut holder = Holder::new(&robot, &q0);
    let (mut s, mut w) = (SensorReading::zeroed(), WorldState::default());
    // Before the first trial the shuttle may already fall (world time runs from start-up)...
    hold(&mut hw, &mut holder, 0, 400, &mut s, &mut w);
    assert!(
        w.shuttle_m[2] < start.z - 0.01,
        "the pre-trial drop happened"
    );
    // ...but each STARTED puts it back, and the drop is timed from the trial's start.
    let mut cycle = 400;
    for trial in 1..=2 {
        hw.on_motion_event(&event(MotionEventKind::STARTED, trial));
        assert_eq!(hw.world().shuttle_position_m(), start, "trial {trial}");
        assert_eq!(hw.world().time_s(), 0.0);
        hold(&mut hw, &mut holder, cycle, 40, &mut s, &mut w);
        assert_eq!(DVec3::from_array(w.shuttle_m), start, "still held at 40 ms");
        assert_eq!(w.hit, 0);
        hold(&mut hw, &mut holder, cycle + 40, 360, &mut s, &mut w);
        assert_eq!(
            w.hit, 1,
            "trial {trial}: the dropped shuttle lands on the face"
        );
        // A repeated STARTED of the running trial changes nothing.
        hw.on_motion_event(&event(MotionEventKind::STARTED, trial));
        assert!(hw.world().hit().is_some());
        hw.on_motion_event(&event(MotionEventKind::ENDED, trial));
        cycle += 400;
    }
    let out = hw.outcomes();
    assert_eq!(out.len(), 2);
    for (k, o) in out.iter().enumerate() {
        assert_eq!(o.trial, k as u32 + 1);
        assert!(o.hit && o.ended);
        assert_eq!(o.miss_distance_m, None);
        assert_eq!(o.cycles, 400);
        // Dropped at 50 ms from 5 cm above the centre of a face that is nearly vertical
        // (normal z ~ -0.12), so the crossing height is sensitive to mm of arm drift.
        let t = o.hit_time_s.unwrap();
        assert!((0.1..0.3).contains(&t), "hit at {t} s");
        assert!(o.peak_true_tension_n > 6.0 && o.peak_true_tension_n <= 300.0);
        assert!(robot.muscle_index(&o.peak_tension_muscle).is_some());
    }
    // The same shuttle and a racket held still to within mm (the face is nearly vertical,
    // so mm of drift shift the crossing by cm of drop): hit times within 20 ms.
    let dt = (out[0].hit_time_s.unwrap() - out[1].hit_time_s.unwrap()).abs();
    assert!(dt < 0.02, "hit times differ by {dt} s");
    // A trial that never ends is closed as not ended when the next one starts.
    hw.on_motion_event(&event(MotionEventKind::STARTED, 3));
    hold(&mut hw, &mut holder, cycle, 30, &mut s, &mut w);
    assert_eq!(hw.current_outcome().unwrap().cycles, 30);
    hw.on_motion_event(&event(MotionEventKind::ENDED, 2)); // stale: ignored
    hw.on_motion_event(&event(MotionEventKind::STARTED, 4));
    let out = hw.outcomes();
    assert_eq!(out.len(), 3);
    assert!(!out[2].ended && !out[2].hit && out[2].trial == 3);
    assert!(out[2].miss_distance_m.is_some());
    let json = serde_json::to_value(&out[0]).unwrap();
    assert_eq!(json["hit"], true);
    assert!(json["miss_distance_m"].is_null());
}
