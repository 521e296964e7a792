//! The watchdog: hold, ramp, offset, resume, with hand-computed targets at chosen times.
//!
//! Defaults: watchdog 20 ms, hold 100 ms, ramp 500 ms. The reference is published at P; it
//! trips at P + 20 ms, holds until P + 120 ms, ramps until P + 620 ms. Muscle 0 is 2 mm
//! longer than its reference: Eq. (2) gives 18 N/mm * 2 mm = 36 N + 6 N offset = 42 N;
//! during the ramp it is 6 + (1 - f) * 36 N.

mod common;

use common::{reference, robot, sensors};
use myoflow_motor_driver::{DriverMode, MotorDriver, MotorDriverParams};
use myoflow_schema::{MotorCommand, MuscleRef, MuscleState};

const P: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

struct Rig {
    d: MotorDriver,
    m: usize,
    r: MuscleRef,
    l: Vec<f64>,
    cmd: MotorCommand,
    st: MuscleState,
}

impl Rig {
    fn new() -> Self {
        let robot = robot();
        assert_eq!(robot.muscles[0].k, 18_000.0);
        assert_eq!(robot.muscles[0].t_offset, 6.0);
        let m = robot.muscle_count();
        let mut l = vec![0.3; m];
        l[0] = 0.302;
        let mut r = reference(P, &vec![0.3; m]);
        r.trial = 1;
        r.cycle = 400;
        Self {
            d: MotorDriver::new(&robot, MotorDriverParams::default()).unwrap(),
            m,
            r,
            l,
            cmd: MotorCommand::zeroed(),
            st: MuscleState::zeroed(),
        }
    }

    /// Steps at `now` with the same (newest) reference as always; returns muscle 0's target.
    fn at(&mut self, now: u64) -> (DriverMode, f64) {
        let rep = self.d.step(
            now,
            Some(&self.r),
            &sensors(&self.l),
            &mut self.cmd,
            &mut self.st,
        );
        assert_eq!(self.cmd.safe_state, rep.mode.code());
        assert_eq!(self.st.watchdog, rep.mode.code());
        (rep.mode, self.cmd.target_tension_n[0])
    }
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() < 1e-9, "{a} != {b}");
}

#[test]
fn holds_then_ramps_then_stays_at_offset() {
    let mut g = Rig::new();
    use DriverMode::*;
    let (mode, t) = g.at(P + 20 * MS); // age exactly the limit: still fresh
    assert_eq!(mode, Tracking);
    close(t, 42.0);
    let (mode, t) = g.at(P + 20 * MS + 1); // 1 ns too old: hold
    assert_eq!(mode, Hold);
    close(t, 42.0);
    assert_eq!(
        (g.st.trial, g.st.cycle),
        (1, 400),
        "hold keeps the reference in use"
    );
    // Hold is Eq. (2) on the held reference with the LIVE length: 3 mm -> 54 + 6 = 60 N.
    g.l[0] = 0.303;
    let (mode, t) = g.at(P + 70 * MS);
    assert_eq!(mode, Hold);
    close(t, 60.0);
    g.l[0] = 0.302;
    let (mode, t) = g.at(P + 120 * MS - 1);
    assert_eq!(mode, Hold);
    close(t, 42.0);
    let (mode, t) = g.at(P + 120 * MS); // ramp starts, f = 0: no step
    assert_eq!(mode, Ramp);
    close(t, 42.0);
    let (mode, t) = g.at(P + 245 * MS); // f = 125 / 500 = 0.25: 6 + 0.75 * 36 = 33 N
    assert_eq!(mode, Ramp);
    close(t, 33.0);
    let (mode, t) = g.at(P + 370 * MS); // f = 0.5: 6 + 18 = 24 N
    assert_eq!(mode, Ramp);
    close(t, 24.0);
    let (mode, t) = g.at(P + 570 * MS); // f = 0.9: 6 + 3.6 = 9.6 N
    assert_eq!(mode, Ramp);
    close(t, 9.6);
    let (mode, t) = g.at(P + 620 * MS); // ramp done
    assert_eq!(mode, Offset);
    assert_eq!(t, 6.0);
    assert_eq!(g.st.trial, 0, "at offset no reference is in use");
    for now in [P + 621 * MS, P + 5_000 * MS, P + 3_600_000 * MS] {
        let (mode, _) = g.at(now);
        assert_eq!(mode, Offset);
        assert_eq!(&g.cmd.target_tension_n[..g.m], g.d.offset_tensions());
    }
}

#[test]
fn fresh_reference_resumes_from_hold_ramp_and_offset() {
    for stale_for in [50 * MS, 300 * MS, 2_000 * MS] {
        let mut g = Rig::new();
        g.at(P);
        let now = P + stale_for;
        let (mode, _) = g.at(now);
        assert_ne!(mode, DriverMode::Tracking);
        // A new reference, 1 mm shorter than the wire: 18 + 6 = 24 N on muscle 0.
        let mut lr = vec![0.3; g.m];
        lr[0] = 0.301;
        g.r = reference(now + MS, &lr);
        g.r.trial = 2;
        let (mode, t) = g.at(now + MS);
        assert_eq!(mode, DriverMode::Tracking);
        close(t, 24.0);
        assert_eq!(g.st.trial, 2);
    }
}

#[test]
fn refused_references_do_not_feed_the_watchdog() {
    let mut g = Rig::new();
    g.at(P);
    // From now on only NaN references, freshly stamped: the watchdog still trips at P + 20 ms.
    g.r.length_ref_m[2] = f64::NAN;
    g.r.header.publish_ns = P + 30 * MS;
    let (mode, t) = g.at(P + 30 * MS);
    assert_eq!(mode, DriverMode::Hold);
    close(t, 42.0);
}

#[test]
fn a_stale_first_reference_never_starts_tracking() {
    let mut g = Rig::new();
    let (mode, t) = g.at(P + 21 * MS);
    assert_eq!(mode, DriverMode::Idle);
    assert_eq!(t, 6.0);
}

#[test]
fn an_older_reference_does_not_replace_a_newer_one() {
    let mut g = Rig::new();
    g.at(P);
    let old = reference(P - 5 * MS, &vec![0.25; g.m]);
    let rep =
        g.d.step(P + MS, Some(&old), &sensors(&g.l), &mut g.cmd, &mut g.st);
    assert_eq!(rep.mode, DriverMode::Tracking);
    close(g.cmd.target_tension_n[0], 42.0);
    assert_eq!(g.d.reference_in_use().unwrap().header.publish_ns, P);
}

#[test]
fn shutdown_commands_offset_for_good() {
    let mut g = Rig::new();
    g.at(P);
    let mut cmd = MotorCommand::zeroed();
    g.d.shutdown(&mut cmd);
    assert_eq!(&cmd.target_tension_n[..g.m], g.d.offset_tensions());
    assert_eq!(cmd.safe_state, DriverMode::Shutdown.code());
    g.r.header.publish_ns = P + MS;
    let (mode, t) = g.at(P + MS);
    assert_eq!(mode, DriverMode::Shutdown);
    assert_eq!(t, 6.0);
}

#[test]
fn zero_ramp_drops_to_offset_after_the_hold() {
    let robot = robot();
    let params = MotorDriverParams {
        ramp_ns: 0,
        ..MotorDriverParams::default()
    };
    let mut d = MotorDriver::new(&robot, params).unwrap();
    let m = robot.muscle_count();
    let mut l = vec![0.3; m];
    l[0] = 0.302;
    let r = reference(P, &vec![0.3; m]);
    let (mut cmd, mut st) = (MotorCommand::zeroed(), MuscleState::zeroed());
    let rep = d.step(P + 120 * MS - 1, Some(&r), &sensors(&l), &mut cmd, &mut st);
    assert_eq!(rep.mode, DriverMode::Idle, "stale on arrival");
    d.step(P, Some(&r), &sensors(&l), &mut cmd, &mut st);
    let rep = d.step(P + 120 * MS - 1, Some(&r), &sensors(&l), &mut cmd, &mut st);
    assert_eq!(rep.mode, DriverMode::Hold);
    let rep = d.step(P + 120 * MS, Some(&r), &sensors(&l), &mut cmd, &mut st);
    assert_eq!(rep.mode, DriverMode::Offset);
    assert_eq!(cmd.target_tension_n[0], 6.0);
}

#[test]
fn bad_robot_or_parameters_are_refused() {
    let mut robot = robot();
    let p = MotorDriverParams {
        watchdog_ns: 0,
        ..MotorDriverParams::default()
    };
    assert!(MotorDriver::new(&robot, p).is_err());
    robot.muscles[3].t_offset = 400.0;
    let e = MotorDriver::new(&robot, MotorDriverParams::default()).unwrap_err();
    assert!(e.to_string().contains(&robot.muscles[3].name), "{e}");
    robot.muscles[3].t_offset = 6.0;
    robot.muscles[4].k = f64::NAN;
    assert!(MotorDriver::new(&robot, MotorDriverParams::default()).is_err());
}
