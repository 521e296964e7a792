//! Eq. (2) and the [0, T_max] clamp as the driver applies them, and what it does with
//! broken inputs.

mod common;

use common::{reference, robot, sensors};
use myoflow_motor_driver::{DriverMode, MotorDriver, MotorDriverParams};
use myoflow_schema::{MAX_MUSCLES, MotorCommand, MuscleState, Trace};

const NOW: u64 = 5_000_000_000;

fn driver() -> (MotorDriver, usize) {
    let r = robot();
    // The hand values below rely on the shipped gains: k = 18 N/mm, T_offset = 6 N for the
    // first muscles, T_max = 300 N.
    assert_eq!(r.muscles[0].k, 18_000.0);
    for i in 0..4 {
        assert_eq!(r.muscles[i].t_offset, 6.0);
        assert_eq!(r.muscles[i].t_max, 300.0);
    }
    let m = r.muscle_count();
    (
        MotorDriver::new(&r, MotorDriverParams::default()).unwrap(),
        m,
    )
}

#[test]
fn eq2_and_clamp_through_step() {
    let (mut d, m) = driver();
    let l_ref = vec![0.3; m];
    let mut l = l_ref.clone();
    l[0] = 0.302; // +2 mm: 18000 * 0.002 = 36 N + 6 = 42 N
    l[1] = 0.299; // -1 mm: slack side of the one-sided spring -> offset 6 N
    l[3] = 0.330; // +30 mm: 540 + 6 = 546 N -> clamped to 300 N
    let mut r = reference(NOW - 1_000_000, &l_ref);
    r.trial = 2;
    r.cycle = 17;
    r.antagonist_mask = 0b1010;
    r.header.trace = Trace {
        origin_seq: 9,
        origin_capture_ns: 11,
    };
    let mut s = sensors(&l);
    s.header.trace = Trace {
        origin_seq: 4,
        origin_capture_ns: 3,
    };
    let (mut cmd, mut st) = (MotorCommand::zeroed(), MuscleState::zeroed());
    let rep = d.step(NOW, Some(&r), &s, &mut cmd, &mut st);
    assert_eq!(rep.mode, DriverMode::Tracking);
    assert_eq!(rep.clamped, 1);
    assert_eq!(rep.reference_age_ns, 1_000_000);
    let t = &cmd.target_tension_n;
    assert!((t[0] - 42.0).abs() < 1e-9, "{}", t[0]);
    assert_eq!(t[1], 6.0);
    assert_eq!(t[2], 6.0);
    assert_eq!(t[3], 300.0);
    assert!(t[m..].iter().all(|&x| x == 0.0));
    assert_eq!(cmd.count as usize, m);
    assert_eq!(cmd.safe_state, 0);
    assert_eq!(cmd.header.publish_ns, NOW);
    assert_eq!(cmd.header.trace, r.header.trace);
    // The state: identifiers of the reference in use, L and T of the sensors, the targets.
    assert_eq!((st.trial, st.cycle, st.antagonist_mask), (2, 17, 0b1010));
    assert_eq!(st.watchdog, 0);
    assert_eq!(st.header.trace, s.header.trace);
    assert_eq!(st.length_m, s.length_m);
    assert_eq!(st.tension_n, s.tension_n);
    assert_eq!(st.target_tension_n, cmd.target_tension_n);
}

#[test]
fn non_finite_and_implausible_lengths_get_the_offset_alone() {
    let (mut d, m) = driver();
    let l_ref = vec![0.3; m];
    let mut l = vec![0.302; m]; // 42 N everywhere ...
    l[0] = f64::NAN; // ... except these
    l[1] = f64::INFINITY;
    l[2] = f64::NEG_INFINITY;
    l[3] = 0.3 + 0.2; // 200 mm off: a broken encoder, not a pose
    let r = reference(NOW, &l_ref);
    let (mut cmd, mut st) = (MotorCommand::zeroed(), MuscleState::zeroed());
    let rep = d.step(NOW, Some(&r), &sensors(&l), &mut cmd, &mut st);
    assert_eq!(rep.sensor_faults, 4);
    assert_eq!(rep.mode, DriverMode::Tracking);
    for i in 0..4 {
        assert_eq!(cmd.target_tension_n[i], 6.0, "muscle {i}");
    }
    for i in 4..m {
        let want = 18_000.0 * 0.002 + d.offset_tensions()[i];
        assert!((cmd.target_tension_n[i] - want).abs() < 1e-9);
    }
}

#[test]
fn wrong_sensor_count_puts_every_muscle_at_offset() {
    let (mut d, m) = driver();
    let r = reference(NOW, &vec![0.3; m]);
    let short = sensors(&vec![0.302; m - 1]);
    let (mut cmd, mut st) = (MotorCommand::zeroed(), MuscleState::zeroed());
    let rep = d.step(NOW, Some(&r), &short, &mut cmd, &mut st);
    assert_eq!(rep.sensor_faults, m);
    assert_eq!(&cmd.target_tension_n[..m], d.offset_tensions());
    // The state marks the muscle the reading did not cover as not measured.
    assert!(st.length_m[m - 1].is_nan() && st.tension_n[m - 1].is_nan());
    assert_eq!(st.length_m[0], 0.302);
}

#[test]
fn broken_reference_is_refused_and_the_previous_one_kept() {
    let (mut d, m) = driver();
    let (mut cmd, mut st) = (MotorCommand::zeroed(), MuscleState::zeroed());
    let l = vec![0.302; m];
    // Nothing valid yet: a NaN reference leaves the driver idle at offset.
    let mut bad = reference(NOW, &vec![0.3; m]);
    bad.length_ref_m[5] = f64::NAN;
    let rep = d.step(NOW, Some(&bad), &sensors(&l), &mut cmd, &mut st);
    assert!(rep.reference_rejected);
    assert_eq!(rep.mode, DriverMode::Idle);
    assert_eq!(&cmd.target_tension_n[..m], d.offset_tensions());
    assert_eq!(cmd.safe_state, DriverMode::Idle.code());
    // A good one, then a bad one with a wrong count: the good one stays in use.
    let good = reference(NOW, &vec![0.3; m]);
    d.step(NOW, Some(&good), &sensors(&l), &mut cmd, &mut st);
    let mut short = reference(NOW + 1_000_000, &vec![0.1; m]);
    short.count -= 1;
    let rep = d.step(
        NOW + 1_000_000,
        Some(&short),
        &sensors(&l),
        &mut cmd,
        &mut st,
    );
    assert!(rep.reference_rejected);
    assert_eq!(rep.mode, DriverMode::Tracking);
    assert!((cmd.target_tension_n[0] - 42.0).abs() < 1e-9);
    assert_eq!(d.rejected_references(), 2);
}

/// Whatever the numbers, every target is finite and inside [0, T_max].
#[test]
fn a_target_never_leaves_zero_to_t_max() {
    let (mut d, m) = driver();
    let r = robot();
    let weird = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MAX,
        f64::MIN,
        f64::MIN_POSITIVE,
        -0.0,
        0.0,
        1e-300,
        0.3,
        0.31,
        0.29,
        1e6,
        -1e6,
    ];
    let (mut cmd, mut st) = (MotorCommand::zeroed(), MuscleState::zeroed());
    let mut now = NOW;
    for (a, &lr) in weird.iter().enumerate() {
        for (b, &l) in weird.iter().enumerate() {
            now += 1_000_000;
            // Mix the weird pair with ordinary values so both paths run in one step.
            let mut lref = vec![0.3; m];
            let mut len = vec![0.305; m];
            lref[(a + b) % m] = lr;
            len[(a + b) % m] = l;
            len[(a + 2 * b + 1) % m] = l;
            let rf = reference(now, &lref);
            d.step(now, Some(&rf), &sensors(&len), &mut cmd, &mut st);
            for i in 0..MAX_MUSCLES {
                let t = cmd.target_tension_n[i];
                let max = if i < m { r.muscles[i].t_max } else { 0.0 };
                assert!(
                    t.is_finite() && (0.0..=max).contains(&t),
                    "L_ref {lr}, L {l}: muscle {i} target {t}"
                );
            }
        }
    }
}
