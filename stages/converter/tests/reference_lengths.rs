//! The converter's L_ref is the model's lengths l(q_ref(t)) plus exactly the corrections
//! given: the antagonist trajectory on every muscle, G(theta_hat) theta_diff on agonists
//! only. The expectation is computed here independently, with Kinematics and
//! JointEstimator, from the same inputs.

// Index loops mirror the equations' subscripts (cycle c, muscle i, joint j).
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use myoflow_converter::{Converter, ConverterParams, CorrectionsDisposition};
use myoflow_model::laws::Role;
use myoflow_model::{EstimatorParams, JointEstimator, Kinematics};
use myoflow_schema::{MotionEventKind, MuscleRef, MuscleState};
use nalgebra::DMatrix;

fn params() -> ConverterParams {
    ConverterParams {
        period_ns: PERIOD_NS,
        trials: 2,
        lead_in_cycles: 0,
        pause_cycles: 5,
        ..ConverterParams::default()
    }
}

#[test]
fn reference_is_model_lengths_plus_exactly_the_corrections() {
    let robot = robot();
    let motion = forehand(&robot);
    let (m, n) = (robot.muscle_count(), robot.dof());
    let l = model_lengths(&robot, &motion);
    let roles = expected_roles(&l);
    let cycles = l.len();
    assert_eq!(cycles, 2401);
    let mut conv = Converter::new(&robot, &motion, params()).unwrap();
    assert_eq!(conv.cycles(), cycles as u64);
    let mut out = MuscleRef::zeroed();
    let mut now = 10_000_000_000u64;

    // Trial 1: no corrections, no muscle state: exactly the model.
    for c in 0..cycles {
        let o = conv.step(now, None, &mut out);
        now += PERIOD_NS;
        assert_eq!((out.trial, out.cycle, out.count as usize), (1, c as u64, m));
        assert_eq!(&out.length_ref_m[..m], &l[c][..], "cycle {c}");
        assert_eq!(out.antagonist_mask, mask(&roles[c]), "cycle {c}");
        assert_eq!(out.header.publish_ns, now - PERIOD_NS);
        let kind = o.event.map(|e| e.kind);
        match c {
            0 => assert_eq!(kind, Some(MotionEventKind::STARTED)),
            _ if c == cycles - 1 => assert_eq!(kind, Some(MotionEventKind::ENDED)),
            _ => assert_eq!(kind, None),
        }
    }
    // The motion really has antagonist phases for the agonist gating to matter.
    let antagonist_samples: usize = roles
        .iter()
        .map(|r| r.iter().filter(|x| **x == Role::Antagonist).count())
        .sum();
    assert!(antagonist_samples > cycles, "{antagonist_samples}");

    // Corrections for trial 2, arriving in the pause: a distinctive antagonist pattern on
    // every muscle and cycle, and an elbow + shoulder-flexion theta_diff.
    let antag: Vec<f64> = (0..cycles * m)
        .map(|k| 1e-4 * ((k % 97) as f64 - 40.0) / 57.0)
        .collect();
    let mut theta = vec![0.0; n];
    theta[robot.joint_index("elbow_flexion").unwrap()] = 0.05;
    theta[robot.joint_index("shoulder_flexion").unwrap()] = -0.02;
    let mut payload = antag.clone();
    let disp = conv
        .apply_corrections(&header(2, cycles, m, Some(&theta)), &payload)
        .unwrap();
    assert_eq!(disp, CorrectionsDisposition::Queued { for_trial: 2 });
    // The converter copied them: changing the sender's buffer afterwards changes nothing.
    payload.fill(1.0);

    // The pause moves smoothly (smoothstep over its 5 cycles) from trial 1's last reference
    // to trial 2's first one with its corrections (theta_hat still the start pose), so the
    // corrected motion starts without a step.
    let mut q0 = vec![0.0; n];
    motion.sample(0.0, &mut q0);
    let mut kin = Kinematics::new(&robot);
    let mut g = DMatrix::zeros(m, n);
    kin.update(&robot, &q0);
    kin.muscle_jacobian(&robot, &mut g);
    let start: Vec<f64> = (0..m)
        .map(|i| {
            let agonist = if roles[0][i] == Role::Agonist {
                (0..n).map(|j| g[(i, j)] * theta[j]).sum::<f64>()
            } else {
                0.0
            };
            l[0][i] + antag[i] + agonist
        })
        .collect();
    for k in 0..5 {
        conv.step(now, None, &mut out);
        now += PERIOD_NS;
        assert_eq!(out.trial, 0);
        let x = (k + 1) as f64 / 5.0;
        let f = x * x * (3.0 - 2.0 * x);
        for i in 0..m {
            let want = l[cycles - 1][i] + f * (start[i] - l[cycles - 1][i]);
            assert!(
                (out.length_ref_m[i] - want).abs() <= 1e-12,
                "pause cycle {k} muscle {i}: {} vs {want}",
                out.length_ref_m[i]
            );
        }
    }

    // Trial 2 with a muscle state every cycle: the model lengths plus offsets (so theta_hat
    // leaves q_ref), 30 N everywhere (no muscle slack). The replica estimator sees the same.
    let mut est = JointEstimator::new(&robot, EstimatorParams::default());
    let mut theta_hat = q0.clone();
    let mut agonist_nonzero = 0;
    let mut max_err = 0.0f64;
    for c in 0..cycles {
        let mut st = MuscleState::zeroed();
        st.count = m as u32;
        st.header.seq = c as u64 + 1;
        st.header.publish_ns = now;
        for i in 0..m {
            st.length_m[i] = l[c][i] + 4e-4 * ((i % 5) as f64 - 2.0);
            st.tension_n[i] = 30.0;
        }
        conv.step(now, Some(&st), &mut out);
        now += PERIOD_NS;
        assert_eq!((out.trial, out.cycle), (2, c as u64));
        assert_eq!(out.antagonist_mask, mask(&roles[c]), "cycle {c}");

        est.estimate(
            &robot,
            &st.length_m[..m],
            Some(&st.tension_n[..m]),
            &mut theta_hat,
        );
        assert_eq!(conv.theta_hat(), &theta_hat[..]);
        kin.update(&robot, &theta_hat);
        kin.muscle_jacobian(&robot, &mut g);
        for i in 0..m {
            let agonist = if roles[c][i] == Role::Agonist {
                (0..n).map(|j| g[(i, j)] * theta[j]).sum::<f64>()
            } else {
                0.0
            };
            if agonist.abs() > 1e-6 {
                agonist_nonzero += 1;
            }
            let want = l[c][i] + antag[c * m + i] + agonist;
            let err = (out.length_ref_m[i] - want).abs();
            max_err = max_err.max(err);
            assert!(
                err <= 1e-15,
                "cycle {c} muscle {i}: {} vs {want}",
                out.length_ref_m[i]
            );
        }
    }
    assert!(agonist_nonzero > cycles, "{agonist_nonzero}");
    assert_eq!(conv.corrections_in_use(), Some(2));
    eprintln!("largest |L_ref - expected| = {max_err:e} m");
}

/// Outside antagonist phases an agonist gets G theta_diff and an antagonist does not,
/// checked on single cycles where the roles differ: the gating is per muscle and cycle.
#[test]
fn agonist_correction_skips_antagonists_cycle_by_cycle() {
    let robot = robot();
    let motion = short_motion(&robot, true);
    let (m, n) = (robot.muscle_count(), robot.dof());
    let l = model_lengths(&robot, &motion);
    let roles = expected_roles(&l);
    let cycles = l.len();
    let mut p = params();
    p.trials = 1;
    let mut conv = Converter::new(&robot, &motion, p).unwrap();
    let mut theta = vec![0.0; n];
    theta[robot.joint_index("elbow_flexion").unwrap()] = 0.1;
    conv.apply_corrections(&header(1, cycles, m, Some(&theta)), &vec![0.0; cycles * m])
        .unwrap();
    let mut kin = Kinematics::new(&robot);
    let mut q0 = vec![0.0; n];
    motion.sample(0.0, &mut q0);
    kin.update(&robot, &q0); // no state: theta_hat stays at the first pose
    let mut g = DMatrix::zeros(m, n);
    kin.muscle_jacobian(&robot, &mut g);
    let mut out = MuscleRef::zeroed();
    let mut seen = [false; 2];
    for c in 0..cycles {
        conv.step(c as u64 * PERIOD_NS, None, &mut out);
        for i in 0..m {
            let gt = (0..n).map(|j| g[(i, j)] * theta[j]).sum::<f64>();
            let d = out.length_ref_m[i] - l[c][i];
            if gt.abs() < 1e-4 {
                continue; // muscles the elbow does not move
            }
            match roles[c][i] {
                Role::Antagonist => {
                    assert_eq!(d, 0.0, "cycle {c} antagonist {i}");
                    seen[0] = true;
                }
                Role::Agonist => {
                    assert!((d - gt).abs() < 1e-15, "cycle {c} agonist {i}");
                    seen[1] = true;
                }
            }
        }
    }
    assert_eq!(
        seen,
        [true, true],
        "both roles occurred among the elbow's muscles"
    );
}
