//! Corrections messages: shape checks, lateness, which trial they apply to.

mod common;

use common::*;
use myoflow_converter::{Converter, ConverterError, ConverterParams, CorrectionsDisposition};
use myoflow_model::WireFitError;
use myoflow_schema::{MAX_JOINTS, MuscleRef};

fn setup() -> (Converter, Vec<Vec<f64>>, usize, usize, usize) {
    let robot = robot();
    let motion = short_motion(&robot, true);
    let l = model_lengths(&robot, &motion);
    let p = ConverterParams {
        trials: 3,
        lead_in_cycles: 0,
        pause_cycles: 1,
        ..ConverterParams::default()
    };
    let conv = Converter::new(&robot, &motion, p).unwrap();
    let (m, n, c) = (robot.muscle_count(), robot.dof(), l.len());
    (conv, l, m, n, c)
}

fn problem(e: ConverterError) -> String {
    match &e {
        ConverterError::Corrections { problem, .. } => problem.clone(),
        other => panic!("unexpected error {other}"),
    }
}

#[test]
fn wrong_shapes_and_values_are_rejected_with_the_reason() {
    let (mut conv, _, m, n, c) = setup();
    let good = vec![0.0; c * m];
    let theta = vec![0.01; n];
    let h = header(2, c, m, Some(&theta));
    let e = conv
        .apply_corrections(&header(2, c, m - 1, None), &good)
        .unwrap_err();
    assert!(problem(e).contains("muscles"));
    let e = conv
        .apply_corrections(&header(2, c + 1, m, None), &good)
        .unwrap_err();
    assert!(problem(e).contains("cycles"));
    let e = conv.apply_corrections(&h, &good[1..]).unwrap_err();
    assert!(problem(e).contains("payload has"), "");
    let mut nan = good.clone();
    nan[3 * m + 2] = f64::NAN;
    let e = conv.apply_corrections(&h, &nan).unwrap_err();
    assert!(problem(e).contains("cycle 3, muscle 2"));
    let e = conv
        .apply_corrections(&header(2, c, m, Some(&vec![0.0; n - 1])), &good)
        .unwrap_err();
    assert!(problem(e).contains("joints"));
    let mut bad_theta = h;
    bad_theta.theta_diff_rad[4] = f64::INFINITY;
    let e = conv.apply_corrections(&bad_theta, &good).unwrap_err();
    assert!(problem(e).contains("theta_diff_rad[4]"));
    let mut too_many = header(2, c, m, None);
    too_many.joint_count = MAX_JOINTS as u32 + 1;
    assert!(conv.apply_corrections(&too_many, &good).is_err());
    let e = conv
        .apply_corrections(&header(0, c, m, None), &good)
        .unwrap_err();
    assert!(e.to_string().contains("numbered from 1"), "{e}");
    // Nothing was stored: trial 1 and 2 play uncorrected.
    assert_eq!(conv.corrections_in_use(), None);
}

#[test]
fn a_rejected_message_keeps_the_earlier_good_one() {
    let (mut conv, l, m, _, c) = setup();
    let good = vec![2e-4; c * m];
    conv.apply_corrections(&header(1, c, m, None), &good)
        .unwrap();
    assert!(
        conv.apply_corrections(&header(1, c, m, None), &good[2..])
            .is_err()
    );
    let mut out = MuscleRef::zeroed();
    conv.step(0, None, &mut out);
    assert_eq!(conv.corrections_in_use(), Some(1));
    let want: Vec<f64> = l[0].iter().map(|x| x + 2e-4).collect();
    assert_eq!(&out.length_ref_m[..m], &want[..]);
}

#[test]
fn corrections_apply_to_their_trial_only_and_late_ones_are_dropped() {
    let (mut conv, l, m, _, c) = setup();
    let mut out = MuscleRef::zeroed();
    // Trial 1 starts uncorrected.
    conv.step(0, None, &mut out);
    assert_eq!(out.trial, 1);
    // A message for trial 1 now is late: switching mid-motion would step L_ref.
    let d = conv
        .apply_corrections(&header(1, c, m, None), &vec![1e-3; c * m])
        .unwrap();
    assert_eq!(
        d,
        CorrectionsDisposition::Late {
            for_trial: 1,
            started: 1
        }
    );
    conv.step(0, None, &mut out);
    assert_eq!(&out.length_ref_m[..m], &l[1][..]);
    // For trial 3 (not the next one): trial 2 plays uncorrected, trial 3 with it.
    conv.apply_corrections(&header(3, c, m, None), &vec![5e-4; c * m])
        .unwrap();
    for _ in 2..c {
        conv.step(0, None, &mut out);
    }
    conv.step(0, None, &mut out); // pause
    conv.step(0, None, &mut out);
    assert_eq!(out.trial, 2);
    assert_eq!(&out.length_ref_m[..m], &l[0][..]);
    for _ in 1..c {
        conv.step(0, None, &mut out);
    }
    conv.step(0, None, &mut out); // pause
    conv.step(0, None, &mut out);
    assert_eq!(out.trial, 3);
    assert_eq!(conv.corrections_in_use(), Some(3));
    let want: Vec<f64> = l[0].iter().map(|x| x + 5e-4).collect();
    assert_eq!(&out.length_ref_m[..m], &want[..]);
}

#[test]
fn bad_configuration_is_refused() {
    let robot = robot();
    let motion = short_motion(&robot, true);
    let p = ConverterParams {
        period_ns: 0,
        ..ConverterParams::default()
    };
    assert!(Converter::new(&robot, &motion, p).is_err());
    let p = ConverterParams {
        period_ns: 50_000_000, // 20 ms motion at 50 ms: one cycle
        ..ConverterParams::default()
    };
    let e = Converter::new(&robot, &motion, p).unwrap_err();
    assert!(
        matches!(e, ConverterError::Fit(WireFitError::MotionLength { .. })),
        "{e}"
    );
    let wrong = myoflow_model::Motion::from_keyframes(
        "wrong".into(),
        None,
        vec![0.0, 1.0],
        vec![vec![0.0; 3], vec![0.0; 3]],
    );
    let e = Converter::new(&robot, &wrong, ConverterParams::default()).unwrap_err();
    assert!(
        matches!(e, ConverterError::Fit(WireFitError::JointMismatch { .. })),
        "{e}"
    );
    let text = e.to_string();
    assert!(text.starts_with("converter: motion 'wrong'"), "{text}");
    assert!(text.contains("3 joints"), "{text}");
}
