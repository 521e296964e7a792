//! The antagonist side: tensions recorded per cycle, Eq. (1) and smoothing by the laws'
//! recorder, accumulation over trials, robustness to dropped and repeated samples.

mod common;

use common::*;
use myoflow_model::laws::{
    AntagonistLaw, AntagonistParams, AntagonistRecorder, CorrectionTrajectory, KGF_N, Role,
    RoleGatedLaw,
};
use myoflow_model::{Motion, WireFitError};
use myoflow_modifier::{
    AntagonistOutcome, AntagonistSkip, FinishCause, Modifier, ModifierError, ModifierParams,
    TrialReport,
};
use myoflow_schema::{CorrectionsHeader, MotionEventKind as K, MuscleRef};

/// Hand-built tensions and roles of one trial: 21 cycles x m muscles.
struct Trial {
    tensions: Vec<Vec<f64>>,
    masks: Vec<u32>,
}

fn trial(m: usize, seed: usize) -> Trial {
    let cycles = 21;
    Trial {
        tensions: (0..cycles)
            .map(|c| {
                (0..m)
                    .map(|i| KGF_N + ((c * 3 + i * 7 + seed) % 23) as f64 - 6.0)
                    .collect()
            })
            .collect(),
        // Roles change within the motion: a moving band of antagonists.
        masks: (0..cycles)
            .map(|c| (0b1_0110_1101u32 << (c % 9)) & (u32::MAX >> (32 - m)))
            .collect(),
    }
}

fn params() -> ModifierParams {
    ModifierParams {
        antagonist: AntagonistParams {
            gain_m_per_n: 1e-4,
            threshold_n: KGF_N,
            window_cycles: 5,
            hold_edges: true,
            // The role-gated Eq. (1), not the internal-force law; Eq. (1) alone (these tests
            // compare the payload with the laws' recorder) with the paper's fixed
            // threshold, as the laws' recorder has it.
            law: AntagonistLaw::RoleGated(RoleGatedLaw {
                pose_hold: false,
                need_threshold: false,
                ..RoleGatedLaw::default()
            }),
            ..AntagonistParams::default()
        },
        agonist_enabled: false,
        ..ModifierParams::default()
    }
}

/// What the laws' recorder makes of `t`, cycle by cycle from the given source rows.
fn expected(t: &Trial, p: &AntagonistParams, rows: &[usize]) -> CorrectionTrajectory {
    let m = t.tensions[0].len();
    let mut rec = AntagonistRecorder::new(m, rows.len(), *p).unwrap();
    for &c in rows {
        let roles: Vec<Role> = (0..m)
            .map(|i| {
                if t.masks[c] & (1 << i) != 0 {
                    Role::Antagonist
                } else {
                    Role::Agonist
                }
            })
            .collect();
        rec.record(&roles, &t.tensions[c]).unwrap();
    }
    rec.finish()
}

fn play(md: &mut Modifier, n: u32, t: &Trial, order: &[usize]) -> TrialReport {
    let start = n as u64 * 10_000 * MS;
    assert!(
        md.on_event(&event(K::STARTED, n, 21, start))
            .unwrap()
            .is_none()
    );
    for &c in order {
        let s = state(
            n,
            c as u64,
            t.masks[c],
            &t.tensions[c],
            start + (c as u64 + 1) * MS,
        );
        assert!(
            md.on_state(&s).is_none(),
            "cycle {c} must not finish the trial"
        );
    }
    md.on_event(&event(K::ENDED, n, 21, start + 20 * MS))
        .unwrap()
        .expect("ENDED after the last cycle's state finishes the trial")
}

fn payload(md: &Modifier) -> (CorrectionsHeader, Vec<f64>) {
    let mut h = blank_corrections(0.0);
    let mut p = vec![f64::NAN; md.corrections_len()];
    md.fill_corrections(&mut h, &mut p).unwrap();
    (h, p)
}

#[test]
fn corrections_equal_the_laws_recorder_output() {
    let robot = robot();
    let m = robot.muscle_count();
    let mut md = Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    let t = trial(m, 0);
    let all: Vec<usize> = (0..21).collect();
    let r = play(&mut md, 1, &t, &all);
    assert_eq!((r.trial, r.for_trial, r.recorded_cycles), (1, 2, 21));
    assert_eq!(r.finished_by, FinishCause::LastCycle);
    assert!(matches!(
        r.antagonist,
        AntagonistOutcome::Updated {
            filled_cycles: 0,
            ..
        }
    ));
    let (h, p) = payload(&md);
    assert_eq!((h.for_trial, h.muscles as usize, h.cycles), (2, m, 21));
    assert_eq!(h.agonist_valid, 0);
    let want = expected(&t, &params().antagonist, &all);
    assert_eq!(p, want.as_slice());
    // Not a vacuous comparison: some corrections are non-zero, and only where a muscle
    // was an antagonist above threshold within the window.
    assert!(p.iter().filter(|&&x| x > 0.0).count() > 50);
}

#[test]
fn without_smoothing_it_is_eq1_by_hand() {
    let robot = robot();
    let m = robot.muscle_count();
    let mut p = params();
    p.antagonist.window_cycles = 1;
    let mut md = Modifier::new(&robot, &short_motion(&robot), p).unwrap();
    let t = trial(m, 3);
    play(&mut md, 1, &t, &(0..21).collect::<Vec<_>>());
    let (_, out) = payload(&md);
    for c in 0..21 {
        for i in 0..m {
            let want = if t.masks[c] & (1 << i) != 0 {
                1e-4 * (t.tensions[c][i] - KGF_N).max(0.0)
            } else {
                0.0
            };
            assert_eq!(out[c * m + i], want, "cycle {c} muscle {i}");
        }
    }
}

#[test]
fn dropped_repeated_and_reordered_samples_are_indexed_by_cycle() {
    let robot = robot();
    let m = robot.muscle_count();
    let mut md = Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    let t = trial(m, 1);
    let n = 1;
    let start = 7_000 * MS;
    md.on_event(&event(K::STARTED, n, 21, start)).unwrap();
    let send = |md: &mut Modifier, c: usize, tens: &[f64]| {
        md.on_state(&state(n, c as u64, t.masks[c], tens, start + c as u64 * MS))
    };
    // Cycle 7 dropped; cycle 4 first arrives with garbage, then again with the right value
    // (the newest wins); cycles 10 and 11 swapped; a state past the end, one outside any
    // trial and one during the driver's watchdog are not recorded.
    for c in 0..21 {
        match c {
            7 => continue,
            4 => {
                send(&mut md, 4, &vec![250.0; m]);
                send(&mut md, 4, &t.tensions[4]);
            }
            10 => send(&mut md, 11, &t.tensions[11]).map_or((), |_| panic!()),
            11 => send(&mut md, 10, &t.tensions[10]).map_or((), |_| panic!()),
            _ => send(&mut md, c, &t.tensions[c]).map_or((), |_| panic!()),
        }
    }
    let mut late = state(n, 21, 0, &vec![250.0; m], start);
    assert!(md.on_state(&late).is_none());
    late.cycle = 3;
    late.watchdog = 1;
    assert!(md.on_state(&late).is_none());
    late.watchdog = 0;
    late.trial = 0;
    assert!(
        md.on_state(&late).is_none(),
        "no ENDED yet: the trial stays open"
    );
    assert_eq!(md.ignored().states, 3);
    // Back on the trial (the driver is still on it), then ENDED.
    assert!(send(&mut md, 20, &t.tensions[20]).is_none());
    let r = md
        .on_event(&event(K::ENDED, n, 21, start + 20 * MS))
        .unwrap()
        .unwrap();
    assert_eq!((r.recorded_cycles, r.repeated_samples), (20, 2));
    // The state during the driver's watchdog is counted as such.
    assert_eq!(r.watchdog_samples, 1);
    // One of the motion's 21 cycles had no state: the coverage says so.
    assert_eq!(r.cycles, 21);
    assert!(
        (r.coverage() - 20.0 / 21.0).abs() < 1e-12,
        "{}",
        r.coverage()
    );
    assert!(matches!(
        r.antagonist,
        AntagonistOutcome::Updated {
            filled_cycles: 1,
            ..
        }
    ));
    // The dropped cycle 7 holds cycle 6's sample.
    let rows: Vec<usize> = (0..21).map(|c| if c == 7 { 6 } else { c }).collect();
    let (_, p) = payload(&md);
    assert_eq!(p, expected(&t, &params().antagonist, &rows).as_slice());
}

/// Real time: the boards sample every period on their own clock, the driver labels each
/// sample with the reference it had, and the converter's clock is not phase-locked to the
/// boards', so a reference is now and then seen at two samples and the next skipped. Filed
/// by their sample time, every cycle still has its own sample; filed by the label, a hole.
#[test]
fn states_are_filed_by_their_sample_time_not_by_the_reference_in_use() {
    let robot = robot();
    let m = robot.muscle_count();
    let mut md = Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    let t = trial(m, 2);
    let n = 1;
    let start = 3_000 * MS;
    md.on_event(&event(K::STARTED, n, 21, start)).unwrap();
    // The boards' grid is 0.4 ms off the converter's; reference 2 is still in use at the
    // sample of cycle 3 and reference 6 is skipped at it (two came between samples).
    let label = |c: u64| match c {
        3 => 2,
        6 => 7,
        c => c,
    };
    let sample = |c: u64| start + c * MS + 400_000;
    let mut before = state(n, 0, t.masks[0], &vec![250.0; m], start);
    before.header.trace.origin_capture_ns = sample(0) - MS;
    let mut reports = Vec::new();
    for c in 0..21u64 {
        let l = label(c);
        let mut s = state(
            n,
            l,
            t.masks[l as usize],
            &t.tensions[c as usize],
            sample(c),
        );
        s.header.trace.origin_capture_ns = sample(c);
        reports.extend(md.on_state(&s));
        if c == 0 {
            // Anchored on the first sample: one from the period before the motion is not
            // part of it.
            assert!(md.on_state(&before).is_none());
            assert_eq!(md.ignored().states, 1);
        }
    }
    let r = md
        .on_event(&event(K::ENDED, n, 21, start + 20 * MS))
        .unwrap()
        .expect("the last cycle's sample is in");
    assert!(reports.is_empty());
    assert_eq!((r.recorded_cycles, r.repeated_samples), (21, 0));
    assert!((r.coverage() - 1.0).abs() < 1e-12);
    // Each cycle's tensions are that sample's; the roles are those of the label's cycle.
    let mut filed = trial(m, 2);
    for c in 0..21 {
        filed.masks[c] = t.masks[label(c as u64) as usize];
    }
    let rows: Vec<usize> = (0..21).collect();
    let (_, p) = payload(&md);
    assert_eq!(p, expected(&filed, &params().antagonist, &rows).as_slice());
}

#[test]
fn accumulates_over_two_trials_or_replaces() {
    let robot = robot();
    let m = robot.muscle_count();
    let all: Vec<usize> = (0..21).collect();
    let (t1, t2) = (trial(m, 0), trial(m, 5));
    let ap = params().antagonist;
    let mut sum = expected(&t1, &ap, &all);
    sum.accumulate(&expected(&t2, &ap, &all)).unwrap();

    let mut md = Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    play(&mut md, 1, &t1, &all);
    let r = play(&mut md, 2, &t2, &all);
    assert_eq!(r.for_trial, 3);
    let (h, p) = payload(&md);
    assert_eq!(h.for_trial, 3);
    assert_eq!(p, sum.as_slice());

    let mut p2 = params();
    p2.accumulate_antagonist = false;
    let mut md = Modifier::new(&robot, &short_motion(&robot), p2).unwrap();
    play(&mut md, 1, &t1, &all);
    play(&mut md, 2, &t2, &all);
    assert_eq!(payload(&md).1, expected(&t2, &ap, &all).as_slice());
}

#[test]
fn too_few_recorded_cycles_learn_nothing() {
    let robot = robot();
    let m = robot.muscle_count();
    let mut md = Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    let t = trial(m, 0);
    // 18 of 21 cycles < 90 %: ceil(0.9 * 21) = 19 needed.
    let r = play(&mut md, 1, &t, &(3..21).collect::<Vec<_>>());
    assert_eq!(
        r.antagonist,
        AntagonistOutcome::Skipped(AntagonistSkip::TooFewCycles {
            recorded: 18,
            cycles: 21,
            needed: 19
        })
    );
    assert!(payload(&md).1.iter().all(|&x| x == 0.0));
}

#[test]
fn how_a_trial_finishes() {
    let robot = robot();
    let m = robot.muscle_count();
    let t = trial(m, 0);
    let new = || Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    let st = |n: u32, c: usize| state(n, c as u64, t.masks[c], &t.tensions[c], 0);
    // ENDED first, then the last cycle's state finishes it.
    let mut md = new();
    md.on_event(&event(K::STARTED, 1, 21, 0)).unwrap();
    for c in 0..20 {
        md.on_state(&st(1, c));
    }
    assert!(
        md.on_event(&event(K::ENDED, 1, 21, 20 * MS))
            .unwrap()
            .is_none()
    );
    let r = md.on_state(&st(1, 20)).unwrap();
    assert_eq!(r.finished_by, FinishCause::LastCycle);
    // Last state lost: the driver's next state (no trial) finishes it.
    let mut md = new();
    md.on_event(&event(K::STARTED, 1, 21, 0)).unwrap();
    for c in 0..20 {
        md.on_state(&st(1, c));
    }
    md.on_event(&event(K::ENDED, 1, 21, 20 * MS)).unwrap();
    let mut pause = st(1, 0);
    pause.trial = 0;
    let r = md.on_state(&pause).unwrap();
    assert_eq!(r.finished_by, FinishCause::DriverMovedOn);
    assert_eq!(r.recorded_cycles, 20);
    // Nothing after ENDED: poll's timeout finishes it.
    let mut md = new();
    md.on_event(&event(K::STARTED, 1, 21, 0)).unwrap();
    for c in 0..20 {
        md.on_state(&st(1, c));
    }
    md.on_event(&event(K::ENDED, 1, 21, 20 * MS)).unwrap();
    assert!(md.poll(20 * MS + 99 * MS).is_none());
    assert_eq!(
        md.poll(20 * MS + 100 * MS).unwrap().finished_by,
        FinishCause::Timeout
    );
    // Late states of the finished trial change nothing.
    let before = md.antagonist_total().clone();
    assert!(md.on_state(&st(1, 20)).is_none());
    assert_eq!(md.antagonist_total(), &before);
}

#[test]
fn events_of_another_motion_are_errors_and_nothing_is_there_before_a_trial() {
    let robot = robot();
    let md0 = Modifier::new(&robot, &short_motion(&robot), params()).unwrap();
    let mut h = blank_corrections(0.0);
    let mut p = vec![0.0; md0.corrections_len()];
    assert!(md0.fill_corrections(&mut h, &mut p).is_err());
    let mut md = md0.clone();
    let e = md.on_event(&event(K::STARTED, 1, 2401, 0)).unwrap_err();
    assert!(e.to_string().contains("2401 cycles"), "{e}");
    let mut ev = event(K::STARTED, 1, 21, 0);
    ev.period_ns = 2 * PERIOD_NS;
    assert!(md.on_event(&ev).is_err());
    let t = trial(robot.muscle_count(), 0);
    play(&mut md, 1, &t, &(0..21).collect::<Vec<_>>());
    assert!(md.fill_corrections(&mut h, &mut p[1..]).is_err());
}

#[test]
fn a_robot_and_motion_that_do_not_fit_are_refused_by_name() {
    let robot = robot();
    let wrong = Motion::from_keyframes(
        "wrong".into(),
        None,
        vec![0.0, 1.0],
        vec![vec![0.0; robot.dof() + 1]; 2],
    );
    let e = Modifier::new(&robot, &wrong, params()).unwrap_err();
    assert!(
        matches!(e, ModifierError::Fit(WireFitError::JointMismatch { .. })),
        "{e}"
    );
    let text = e.to_string();
    assert!(text.starts_with("modifier: motion 'wrong'"), "{text}");
    assert!(text.contains(&robot.name), "{text}");
    let p = ModifierParams {
        period_ns: 50 * MS, // 20 ms motion at 50 ms: one cycle
        ..params()
    };
    let e = Modifier::new(&robot, &short_motion(&robot), p).unwrap_err();
    assert!(
        matches!(
            e,
            ModifierError::Fit(WireFitError::MotionLength { cycles: 1, .. })
        ),
        "{e}"
    );
}

/// The pose hold only adds: every entry at least Eq. (1)'s, the extra on agonists that carry
/// load, none on a muscle that never rises above the threshold.
#[test]
fn the_pose_hold_lengthens_loaded_agonists_on_top_of_eq_1() {
    let robot = robot();
    let m = robot.muscle_count();
    let mut t = trial(m, 0);
    // Muscle 3 stays at its offset tension the whole motion: no spring engaged.
    for row in &mut t.tensions {
        row[3] = 7.0;
    }
    let all: Vec<usize> = (0..21).collect();
    let run = |hold: bool| {
        let mut p = params();
        p.antagonist.law = AntagonistLaw::RoleGated(RoleGatedLaw {
            pose_hold: hold,
            need_threshold: false,
            ..RoleGatedLaw::default()
        });
        let mut md = Modifier::new(&robot, &short_motion(&robot), p).unwrap();
        let r = play(&mut md, 1, &t, &all);
        (r, payload(&md).1)
    };
    let (off_report, off) = run(false);
    let (on_report, on) = run(true);
    assert!(matches!(
        off_report.antagonist,
        AntagonistOutcome::Updated { max_pose_hold_m, .. } if max_pose_hold_m == 0.0
    ));
    let AntagonistOutcome::Updated {
        max_pose_hold_m, ..
    } = on_report.antagonist
    else {
        panic!("{on_report:?}");
    };
    assert!(max_pose_hold_m > 0.0, "{on_report:?}");
    let mut extra = 0.0;
    for (c, (a, b)) in on.chunks(m).zip(off.chunks(m)).enumerate() {
        for i in 0..m {
            let d = a[i] - b[i];
            assert!(d >= -1e-15, "cycle {c} muscle {i}: {} < {}", a[i], b[i]);
            if i == 3 {
                assert_eq!(d, 0.0, "cycle {c}: the unloaded muscle was lengthened");
            }
            extra += d;
        }
    }
    assert!(extra > 0.0);
}

/// The internal-force law in the modifier: the converter's references are filed by cycle
/// and, with the measured wire lengths, give a slack twin's slack, so that the twin is
/// shortened to share its loaded twin's load; without the references it is left alone.
/// When the test sends the converter's references.
#[derive(Clone, Copy)]
enum Refs {
    Before,
    AfterTheStates,
    None,
}

#[test]
fn a_slack_twin_is_shortened_when_its_references_are_known() {
    let robot = robot();
    let m = robot.muscle_count();
    let (a, b) = (
        robot.muscle_index("deltoid_anterior").unwrap(),
        robot.muscle_index("deltoid_anterior_2").unwrap(),
    );
    let offsets: Vec<f64> = robot.muscles.iter().map(|mu| mu.t_offset).collect();
    let (k, slack_m) = (robot.muscles[b].k, 0.005);
    let run = |refs: Refs| {
        let p = ModifierParams {
            antagonist: AntagonistParams {
                window_cycles: 1,
                ..AntagonistParams::default()
            },
            agonist_enabled: false,
            ..ModifierParams::default()
        };
        assert!(
            p.antagonist.law.internal_force().is_some(),
            "the default law"
        );
        let mut md = Modifier::new(&robot, &short_motion(&robot), p).unwrap();
        let start = 10_000 * MS;
        md.on_event(&event(K::STARTED, 1, 21, start)).unwrap();
        let mut late = Vec::new();
        for c in 0..21u64 {
            // Every muscle at its offset but the loaded twin.
            let mut t = offsets.clone();
            t[a] = 120.0;
            let s = state(1, c, 0, &t, start + (c + 1) * MS);
            // The slack twin's wire is 5 mm shorter than its reference.
            let mut r = MuscleRef::zeroed();
            (r.trial, r.cycle, r.count) = (1, c, m as u32);
            r.length_ref_m[..m].copy_from_slice(&s.length_m[..m]);
            // The loaded twin's spring carries its load, the slack twin's wire is short.
            r.length_ref_m[a] -= (t[a] - offsets[a]) / robot.muscles[a].k;
            r.length_ref_m[b] += slack_m;
            match refs {
                Refs::Before => md.on_ref(&r),
                Refs::AfterTheStates => late.push(r),
                Refs::None => {}
            }
            assert!(md.on_state(&s).is_none());
        }
        for r in &late {
            md.on_ref(r);
        }
        let report = md
            .on_event(&event(K::ENDED, 1, 21, start + 20 * MS))
            .unwrap()
            .expect("the trial ends");
        let AntagonistOutcome::Updated {
            unreferenced_cycles,
            end_cycles,
            ..
        } = report.antagonist
        else {
            panic!("{report:?}");
        };
        (payload(&md).1, unreferenced_cycles, end_cycles)
    };
    let (known, none_missing, end) = run(Refs::Before);
    let (unknown, all_missing, _) = run(Refs::None);
    assert_eq!(
        (none_missing, all_missing),
        (0, 21),
        "cycles without a reference are counted"
    );
    // The law ran as the states came: the end of the motion computed the last cycle only.
    assert_eq!(end, 1);
    // References that come after their states: the rows that ran without them run again,
    // and the result is the one in order.
    let (late, late_missing, late_end) = run(Refs::AfterTheStates);
    assert_eq!((late_missing, late_end), (0, 21));
    assert_eq!(late, known);
    for c in known.chunks(m) {
        assert!(c[a] > 0.0, "the loaded twin is loosened: {}", c[a]);
        // Shortened by more than its slack: it is taut again and takes load.
        assert!(c[b] < -slack_m * k * 6e-5, "{}", c[b]);
    }
    for (c, u) in known.chunks(m).zip(unknown.chunks(m)) {
        assert_eq!(
            u[b], 0.0,
            "without a reference the slack twin is left alone"
        );
        assert!(u[a] < c[a], "and its loaded twin keeps more of the load");
    }
}

/// The internal-force law's corrections, once clipped at T_threshold and smoothed, still
/// turn the joints in the model; the torque-neutral compensation takes that torque off, so
/// that the corrected motion's arm keeps the first one's path.
#[test]
fn the_torque_neutral_compensation_leaves_the_corrections_little_model_torque() {
    use myoflow_model::Kinematics;
    use nalgebra::DMatrix;
    let robot = robot();
    let motion = short_motion(&robot);
    let (m, n) = (robot.muscle_count(), robot.dof());
    let k: Vec<f64> = robot.muscles.iter().map(|mu| mu.k).collect();
    let off: Vec<f64> = robot.muscles.iter().map(|mu| mu.t_offset).collect();
    // Loads of 14 to 80 N, every spring engaged at its measured tension; loads and roles
    // (every third muscle an antagonist) that hold over the motion, as a reach's change
    // little over tens of cycles: what is left to balance is what the law itself leaves.
    let loads: Vec<f64> = trial(m, 5).tensions[0].iter().map(|x| 3.0 * x).collect();
    let steady = vec![loads.clone(); 21];
    // The same loads rising and falling by 40 % from cycle to cycle: each cycle's
    // compensation differs from its neighbours', and its own moving average mixes them.
    let varying: Vec<Vec<f64>> = (0..21)
        .map(|c| {
            let f = 1.0 + 0.4 * (0.9 * c as f64).sin();
            loads.iter().map(|x| x * f).collect()
        })
        .collect();
    let mask = (0..m)
        .filter(|i| i % 3 == 0)
        .fold(0u32, |a, i| a | (1 << i));
    let run = |neutral: bool, passes: u32, tensions: &[Vec<f64>]| {
        let mut p = ModifierParams {
            antagonist: AntagonistParams {
                window_cycles: 5,
                ..AntagonistParams::default()
            },
            agonist_enabled: false,
            ..ModifierParams::default()
        };
        let AntagonistLaw::InternalForce(l) = &mut p.antagonist.law else {
            panic!("the default law is the internal-force law");
        };
        l.torque_neutral = neutral;
        l.torque_neutral_passes = passes;
        let mut md = Modifier::new(&robot, &motion, p).unwrap();
        let start = 10_000 * MS;
        md.on_event(&event(K::STARTED, 1, 21, start)).unwrap();
        for c in 0..21u64 {
            let s = state(1, c, mask, &tensions[c as usize], start + (c + 1) * MS);
            let mut r = MuscleRef::zeroed();
            (r.trial, r.cycle, r.count) = (1, c, m as u32);
            for i in 0..m {
                r.length_ref_m[i] = s.length_m[i] - (s.tension_n[i] - off[i]) / k[i];
            }
            md.on_ref(&r);
            assert!(md.on_state(&s).is_none());
        }
        let report = md
            .on_event(&event(K::ENDED, 1, 21, start + 20 * MS))
            .unwrap()
            .expect("the trial ends");
        (payload(&md).1, report.antagonist)
    };
    // The largest joint torque a correction makes through Eq. (2) with the arm where it
    // was, in the model at the planned pose, N m, and the sum of their squares over the
    // joints and cycles, N² m².
    let mut kin = Kinematics::new(&robot);
    let mut g = DMatrix::zeros(m, n);
    let mut q = vec![0.0; n];
    let mut torques = |p: &[f64], tensions: &[Vec<f64>]| {
        let (mut largest, mut squares) = (0.0f64, 0.0);
        for (c, d) in p.chunks(m).enumerate() {
            motion.sample(c as f64 * 1e-3, &mut q);
            kin.update(&robot, &q);
            kin.muscle_jacobian(&robot, &mut g);
            let row = &tensions[c];
            for j in 0..n {
                let tau: f64 = (0..m)
                    .map(|i| g[(i, j)] * ((row[i] - k[i] * d[i]).max(off[i]) - row[i].max(off[i])))
                    .sum();
                largest = largest.max(tau.abs());
                squares += tau * tau;
            }
        }
        (largest, squares)
    };
    let (plain, plain_outcome) = run(false, 2, &steady);
    let (neutral, outcome) = run(true, 2, &steady);
    let (before, after) = (torques(&plain, &steady).0, torques(&neutral, &steady).0);
    assert!(before > 0.05, "not a vacuous test: {before} N m before");
    // Not all of it: an antagonist is only loosened and an agonist gets back no more than
    // the law took off it, and some joint directions would need more.
    assert!(after < 0.5 * before, "{after} N m left of {before}");
    // The second pass takes off part of what the first one's smoothing put back.
    let (once, _) = run(true, 1, &varying);
    let (twice, _) = run(true, 2, &varying);
    let (plain_varying, _) = run(false, 1, &varying);
    let (raw, once, twice) = (
        torques(&plain_varying, &varying),
        torques(&once, &varying),
        torques(&twice, &varying),
    );
    assert!(once.1 < raw.1, "one pass balances: {once:?} of {raw:?}");
    assert!(
        twice.1 < 0.95 * once.1 && twice.0 < once.0,
        "two passes leave less than one: {twice:?} against {once:?} (largest N m, squares N² m²)"
    );
    for (c, (p, q)) in plain.chunks(m).zip(neutral.chunks(m)).enumerate() {
        for i in (0..m).filter(|i| mask & (1 << i) != 0) {
            assert!(
                q[i] >= p[i] - 1e-12,
                "antagonist {i} tightened at cycle {c}"
            );
        }
    }
    let balanced = |o: &AntagonistOutcome| match o {
        AntagonistOutcome::Updated {
            max_neutral_torque_n_m,
            ..
        } => *max_neutral_torque_n_m,
        other => panic!("{other:?}"),
    };
    assert_eq!(balanced(&plain_outcome), 0.0);
    assert!(balanced(&outcome) > 0.05, "the log says what it balanced");
    // It changes the references, but no muscle by more than the corrections themselves.
    let largest = |p: &[f64]| p.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(neutral != plain && largest(&neutral) <= 2.0 * largest(&plain));
}

/// The internal-force law's stages after its rows (role edges, smoothing, the compensation
/// passes) run while the motion goes on; states and references that come late, out of
/// order or twice must leave the corrections the in-order motion gives, to the bit.
#[test]
fn the_corrections_do_not_depend_on_the_order_states_and_references_come_in() {
    let robot = robot();
    let motion = short_motion(&robot);
    let m = robot.muscle_count();
    let k: Vec<f64> = robot.muscles.iter().map(|mu| mu.k).collect();
    let off: Vec<f64> = robot.muscles.iter().map(|mu| mu.t_offset).collect();
    let t = trial(m, 3);
    // Loads that change from cycle to cycle, roles that change within the motion.
    let tensions: Vec<Vec<f64>> = t
        .tensions
        .iter()
        .enumerate()
        .map(|(c, row)| {
            let f = 3.0 + (0.9 * c as f64).sin();
            row.iter().map(|x| x * f).collect()
        })
        .collect();
    let reference = |c: usize| {
        let mut r = MuscleRef::zeroed();
        (r.trial, r.cycle, r.count) = (1, c as u64, m as u32);
        for i in 0..m {
            // Springs a few newtons either side of engaging, so that some hang slack.
            r.length_ref_m[i] = 0.3 - (tensions[c][i] - off[i] - 4.0 * (i % 3) as f64) / k[i];
        }
        r
    };
    enum In {
        State(usize, f64),
        Ref(usize),
    }
    let run = |inputs: &[In]| {
        let p = ModifierParams {
            antagonist: AntagonistParams {
                window_cycles: 5,
                ..AntagonistParams::default()
            },
            agonist_enabled: false,
            ..ModifierParams::default()
        };
        let mut md = Modifier::new(&robot, &motion, p).unwrap();
        let start = 10_000 * MS;
        md.on_event(&event(K::STARTED, 1, 21, start)).unwrap();
        for input in inputs {
            match *input {
                In::State(c, scale) => {
                    let row: Vec<f64> = tensions[c].iter().map(|x| x * scale).collect();
                    let s = state(1, c as u64, t.masks[c], &row, start + (c as u64 + 1) * MS);
                    assert!(md.on_state(&s).is_none());
                }
                In::Ref(c) => md.on_ref(&reference(c)),
            }
        }
        let report = md
            .on_event(&event(K::ENDED, 1, 21, start + 20 * MS))
            .unwrap()
            .expect("the trial ends");
        let (balanced, end) = match report.antagonist {
            AntagonistOutcome::Updated {
                max_neutral_torque_n_m,
                end_cycles,
                ..
            } => (max_neutral_torque_n_m, end_cycles),
            other => panic!("{other:?}"),
        };
        (payload(&md).1, balanced, end)
    };
    let in_order: Vec<In> = (0..21)
        .flat_map(|c| [In::Ref(c), In::State(c, 1.0)])
        .collect();
    let (expected, balanced, end) = run(&in_order);
    // In order, each state makes one row final: only the last is left for the end.
    assert_eq!(end, 1);
    assert!(
        balanced > 0.0,
        "not a vacuous test: the compensation balanced nothing"
    );
    assert!(expected.iter().any(|&x| x != 0.0));
    // Every state before all the earlier ones: each one recomputes every row.
    let mut reversed: Vec<In> = (0..21).map(In::Ref).collect();
    reversed.extend((0..21).rev().map(|c| In::State(c, 1.0)));
    // In order, but cycle 7's state after cycle 15's, cycle 4's reference after cycle
    // 12's state, and cycle 10 first with other tensions, put right after cycle 18.
    let mut late = Vec::new();
    for c in 0..21 {
        if c != 4 {
            late.push(In::Ref(c));
        }
        match c {
            7 => {}
            10 => late.push(In::State(10, 1.7)),
            _ => late.push(In::State(c, 1.0)),
        }
        match c {
            12 => late.push(In::Ref(4)),
            15 => late.push(In::State(7, 1.0)),
            18 => late.push(In::State(10, 1.0)),
            _ => {}
        }
    }
    for (name, inputs) in [("reversed", reversed), ("late", late)] {
        let (got, b, end) = run(&inputs);
        assert!(got == expected, "{name}: the corrections differ");
        assert_eq!(b, balanced, "{name}");
        if name == "reversed" {
            // The first state put back all 20 rows before it, and so did each one after:
            // a state computes a few of them, the end of the motion the rest.
            assert!(end > 1, "{name}: every row computed as the states came");
        }
    }
}
