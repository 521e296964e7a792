//! Trials, pauses and events: when the converter starts and ends a motion, what it holds
//! in between, and when it waits for the modifier.

mod common;

use common::*;
use myoflow_converter::{Converter, ConverterParams, CorrectionsDisposition, Phase};
use myoflow_schema::{MotionEvent, MotionEventKind, MuscleRef};

fn run(conv: &mut Converter, steps: usize) -> Vec<(MuscleRef, Option<MotionEvent>, bool)> {
    let mut out = MuscleRef::zeroed();
    (0..steps)
        .map(|k| {
            let o = conv.step(1_000 + k as u64 * PERIOD_NS, None, &mut out);
            (out, o.event, o.done)
        })
        .collect()
}

#[test]
fn events_trials_and_pauses_at_the_right_cycles() {
    let robot = robot();
    let motion = short_motion(&robot, true);
    let l = model_lengths(&robot, &motion);
    let cycles = l.len();
    assert_eq!(cycles, 21);
    let m = robot.muscle_count();
    let p = ConverterParams {
        trials: 2,
        lead_in_cycles: 3,
        pause_cycles: 4,
        ..ConverterParams::default()
    };
    let mut conv = Converter::new(&robot, &motion, p).unwrap();
    let steps = run(&mut conv, 3 + cycles + 4 + cycles + 5);
    let mut events = Vec::new();
    for (k, (r, e, done)) in steps.iter().enumerate() {
        if let Some(e) = e {
            assert_eq!((e.cycles, e.period_ns), (cycles as u64, PERIOD_NS));
            assert_eq!(e.header.publish_ns, 1_000 + k as u64 * PERIOD_NS);
            events.push((k, e.kind, e.trial));
        }
        let (trial, cycle) = match k {
            0..3 => (0, 0),
            k if k < 3 + cycles => (1, k - 3),
            k if k < 3 + cycles + 4 => (0, 0),
            k if k < 3 + 2 * cycles + 4 => (2, k - 7 - cycles),
            _ => (0, 0),
        };
        assert_eq!((r.trial, r.cycle), (trial, cycle as u64), "step {k}");
        if trial == 0 {
            // Held: the first pose (this motion ends where it starts), no roles.
            assert_eq!(&r.length_ref_m[..m], &l[0][..], "step {k}");
            assert_eq!(r.antagonist_mask, 0);
        }
        assert_eq!(*done, k >= 3 + 2 * cycles + 4 - 1, "step {k}");
    }
    use MotionEventKind as K;
    assert_eq!(
        events,
        vec![
            (3, K::STARTED, 1),
            (3 + cycles - 1, K::ENDED, 1),
            (3 + cycles + 4, K::STARTED, 2),
            (3 + 2 * cycles + 4 - 1, K::ENDED, 2),
        ]
    );
    assert_eq!(conv.phase(), Phase::Done);
}

#[test]
fn pause_after_an_open_motion_moves_smoothly_back_to_the_first_pose() {
    let robot = robot();
    let motion = short_motion(&robot, false);
    let l = model_lengths(&robot, &motion);
    let (m, cycles) = (robot.muscle_count(), l.len());
    let p = ConverterParams {
        trials: 2,
        lead_in_cycles: 0,
        pause_cycles: 4,
        ..ConverterParams::default()
    };
    let mut conv = Converter::new(&robot, &motion, p).unwrap();
    let steps = run(&mut conv, cycles + 4 + 1);
    let (first, last) = (&l[0], &l[cycles - 1]);
    for k in 0..4 {
        let r = &steps[cycles + k].0;
        // Smoothstep: no velocity step at either end of the pause.
        let x = (k + 1) as f64 / 4.0;
        let f = x * x * (3.0 - 2.0 * x);
        for i in 0..m {
            let want = last[i] + f * (first[i] - last[i]);
            assert!((r.length_ref_m[i] - want).abs() < 1e-15, "pause step {k}");
        }
    }
    assert_eq!(&steps[cycles + 3].0.length_ref_m[..m], &first[..]);
    assert_eq!(steps[cycles + 4].0.trial, 2);
}

#[test]
fn after_the_last_trial_it_holds_the_last_pose() {
    let robot = robot();
    let motion = short_motion(&robot, false);
    let l = model_lengths(&robot, &motion);
    let (m, cycles) = (robot.muscle_count(), l.len());
    let p = ConverterParams {
        trials: 1,
        lead_in_cycles: 0,
        ..ConverterParams::default()
    };
    let mut conv = Converter::new(&robot, &motion, p).unwrap();
    let steps = run(&mut conv, cycles + 3);
    for (r, e, done) in &steps[cycles..] {
        assert!(*done && e.is_none());
        assert_eq!(r.trial, 0);
        assert_eq!(&r.length_ref_m[..m], &l[cycles - 1][..]);
    }
}

#[test]
fn zero_trials_repeats_forever() {
    let robot = robot();
    let motion = short_motion(&robot, true);
    let p = ConverterParams {
        trials: 0,
        lead_in_cycles: 0,
        pause_cycles: 0,
        ..ConverterParams::default()
    };
    let mut conv = Converter::new(&robot, &motion, p).unwrap();
    let steps = run(&mut conv, 21 * 10);
    let started: Vec<u32> = steps
        .iter()
        .filter_map(|(_, e, _)| e.filter(|e| e.kind == MotionEventKind::STARTED))
        .map(|e| e.trial)
        .collect();
    assert_eq!(started, (1..=10).collect::<Vec<_>>());
    assert!(steps.iter().all(|(_, _, done)| !done));
}

#[test]
fn waits_for_the_modifier_up_to_max_wait_cycles() {
    let robot = robot();
    let motion = short_motion(&robot, true);
    let (m, cycles) = (robot.muscle_count(), 21);
    let p = ConverterParams {
        trials: 3,
        lead_in_cycles: 0,
        pause_cycles: 2,
        max_wait_cycles: 5,
        ..ConverterParams::default()
    };
    let mut conv = Converter::new(&robot, &motion, p).unwrap();
    let mut out = MuscleRef::zeroed();
    let mut step = |conv: &mut Converter| {
        conv.step(0, None, &mut out);
        out.trial
    };
    for _ in 0..cycles {
        assert_eq!(step(&mut conv), 1);
    }
    // Pause of 2, then 3 more cycles of waiting; the corrections arrive; trial 2 starts
    // on the next step, with them.
    for _ in 0..5 {
        assert_eq!(step(&mut conv), 0);
    }
    let d = conv
        .apply_corrections(&header(2, cycles, m, None), &vec![1e-4; cycles * m])
        .unwrap();
    assert_eq!(d, CorrectionsDisposition::Queued { for_trial: 2 });
    assert_eq!(step(&mut conv), 2);
    assert_eq!(conv.corrections_in_use(), Some(2));
    for _ in 1..cycles {
        assert_eq!(step(&mut conv), 2);
    }
    // Nothing for trial 3: pause 2 + wait 5, then it plays uncorrected.
    for _ in 0..7 {
        assert_eq!(step(&mut conv), 0);
    }
    assert_eq!(step(&mut conv), 3);
    assert_eq!(conv.corrections_in_use(), None);
}
