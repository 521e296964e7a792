//! The agonist side: the racket's closest approach to the shuttle, interpolated between the
//! timestamped targets near the planned hit time, the shuttle averaged before it (until it
//! is struck), theta_diff = J# P_diff with the model's racket
//! Jacobian at the planned hit pose, accumulation over trials.

mod common;

use common::*;
use glam::DVec3;
use myoflow_model::laws::{AgonistParams, theta_diff};
use myoflow_model::{Kinematics, Motion, Robot};
use myoflow_modifier::{
    AgonistOutcome, AgonistSkip, Modifier, ModifierParams, RacketEstimate, StartSource, TrialReport,
};
use myoflow_schema::{CorrectionsHeader, MotionEventKind as K, Targets};
use nalgebra::DMatrix;

const START: u64 = 5_000 * MS;
/// forehand.toml: hit_time_s = 1.25.
const HIT: u64 = START + 1_250 * MS;

/// The two-frame interpolation these tests are about, with Eq. (4)'s Jacobian at the planned
/// hit pose (the defaults, the model's racket plus its fitted error and the Jacobian at the
/// closest approach's pose, are tests/racket_model.rs').
fn params() -> ModifierParams {
    ModifierParams {
        antagonist_enabled: false,
        racket_estimate: RacketEstimate::Bracket,
        jacobian_at_closest: false,
        ..ModifierParams::default()
    }
}

/// The model's racket Jacobian at q_ref(1.25 s), computed here on its own.
fn jacobian_at_hit(robot: &Robot, motion: &Motion) -> DMatrix<f64> {
    let mut q = vec![0.0; robot.dof()];
    motion.sample(1.25, &mut q);
    let mut kin = Kinematics::new(robot);
    kin.update(robot, &q);
    let mut j = DMatrix::zeros(3, robot.dof());
    kin.racket_jacobian(robot, &mut j);
    j
}

/// Plays one trial of `cycles` with no muscle states: STARTED at `start`, the targets,
/// ENDED, then a pause state to finish it.
fn trial(md: &mut Modifier, n: u32, start: u64, seen: &[Targets]) -> TrialReport {
    let cycles = md.cycles();
    md.on_event(&event(K::STARTED, n, cycles, start)).unwrap();
    for t in seen {
        md.on_targets(t);
    }
    md.on_event(&event(K::ENDED, n, cycles, start + (cycles - 1) * MS))
        .unwrap();
    md.poll(start + cycles * MS + 200 * MS)
        .expect("timeout finishes")
}

fn corrections(md: &Modifier) -> CorrectionsHeader {
    let mut h = blank_corrections(9.0);
    let mut p = vec![0.0; md.corrections_len()];
    md.fill_corrections(&mut h, &mut p).unwrap();
    h
}

fn computed(r: &TrialReport) -> myoflow_modifier::AgonistEstimate {
    match &r.agonist {
        AgonistOutcome::Computed(e) => *e,
        other => panic!("no agonist estimate: {other:?}"),
    }
}

fn shuttle_frames(hit: u64) -> Vec<Targets> {
    vec![
        // Before the 500 ms window: not used.
        targets(hit - 600 * MS, None, Some([2.0, 2.0, 2.0])),
        targets(hit - 400 * MS, None, Some([0.67, -0.45, 1.28])),
        targets(hit - 200 * MS, None, Some([0.69, -0.45, 1.30])),
        targets(hit - 50 * MS, None, Some([0.68, -0.44, 1.29])),
        // After the hit (the shuttle is struck): not used.
        targets(hit + 5 * MS, None, Some([3.0, 3.0, 3.0])),
    ]
}

#[test]
fn racket_closest_approach_is_interpolated_and_theta_diff_follows_the_laws() {
    let robot = robot();
    let motion = forehand(&robot);
    let mut md = Modifier::new(&robot, &motion, params()).unwrap();
    let mut seen = shuttle_frames(HIT);
    // The racket 10 ms before and 30 ms after the hit, arriving out of order; a closer
    // frame that vision rejected; frames further out.
    let (p0, p1) = (DVec3::new(0.60, -0.40, 1.20), DVec3::new(0.68, -0.44, 1.32));
    seen.push(targets(HIT + 30 * MS, Some(p1.to_array()), None));
    seen.push(targets(HIT - 10 * MS, Some(p0.to_array()), None));
    let mut rejected = targets(HIT + MS, Some([9.0, 9.0, 9.0]), None);
    rejected.racket.valid = 0;
    seen.push(rejected);
    seen.push(targets(HIT - 43 * MS, Some([0.1, 0.1, 0.1]), None));
    seen.push(targets(HIT + 63 * MS, Some([0.68, -0.44, 2.0]), None));
    // Beyond the 150 ms search: it would pass through the shuttle.
    seen.push(targets(HIT + 200 * MS, Some([0.68, -0.4467, 1.29]), None));
    let r = trial(&mut md, 1, START, &seen);
    let e = computed(&r);
    assert_eq!(r.start_source, StartSource::Event);
    assert_eq!(e.hit_ns, HIT);
    // Mean of the three shuttle frames in the window.
    let shuttle = DVec3::new(0.68, (-0.45 - 0.45 - 0.44) / 3.0, 1.29);
    // The closest point to it lies on the piece between the bracketing frames.
    let d = p1 - p0;
    let f = (shuttle - p0).dot(d) / d.length_squared();
    assert!(f > 0.5 && f < 1.0, "{f}");
    assert_eq!(e.racket_bracket_ns, [HIT - 10 * MS, HIT + 30 * MS]);
    let racket = p0 + d * f;
    assert!((e.racket_m - racket).length() < 1e-12, "{}", e.racket_m);
    assert_eq!(
        e.closest_ns,
        HIT - 10 * MS + (40.0 * MS as f64 * f).round() as u64
    );
    assert_eq!(e.shuttle_samples, 3);
    assert!((e.shuttle_m - shuttle).length() < 1e-12, "{}", e.shuttle_m);
    assert!((e.p_diff_m - (shuttle - racket)).length() < 1e-12);

    // Eq. (4) on the elbow with the model's Jacobian at the planned hit pose.
    let mut want = vec![0.0; robot.dof()];
    theta_diff(
        &jacobian_at_hit(&robot, &motion),
        e.p_diff_m,
        &AgonistParams::default(),
        &mut want,
    )
    .unwrap();
    let elbow = robot.joint_index("elbow_flexion").unwrap();
    assert!(want[elbow] != 0.0);
    assert!(
        want.iter()
            .enumerate()
            .all(|(j, &t)| j == elbow || t == 0.0)
    );
    let h = corrections(&md);
    assert_eq!(h.agonist_valid, 1);
    assert_eq!(h.joint_count as usize, robot.dof());
    assert_eq!(&h.theta_diff_rad[..robot.dof()], &want[..]);
    assert!(h.theta_diff_rad[robot.dof()..].iter().all(|&x| x == 0.0));
    // The header traces the frame that completed the estimate.
    assert_eq!(h.header.trace.origin_capture_ns, HIT + 30 * MS);
}

/// The estimate follows the targets it was given, wherever the model puts the racket:
/// nothing else (no ground truth, no model pose) enters P_racket or P_shuttle.
#[test]
fn the_estimate_uses_only_the_targets_given() {
    let robot = robot();
    let motion = forehand(&robot);
    let mut q = vec![0.0; robot.dof()];
    motion.sample(1.25, &mut q);
    let mut kin = Kinematics::new(&robot);
    kin.update(&robot, &q);
    let model_racket = kin.racket_face_center(&robot);
    for offset in [DVec3::ZERO, DVec3::new(-0.1, 0.05, -0.2)] {
        let r0 = model_racket + offset;
        let mut md = Modifier::new(&robot, &motion, params()).unwrap();
        let mut seen = shuttle_frames(HIT);
        seen.push(targets(HIT, Some(r0.to_array()), None)); // captured exactly at the hit
        let e = computed(&trial(&mut md, 1, START, &seen));
        assert_eq!(e.racket_bracket_ns, [HIT, HIT]);
        assert_eq!(e.racket_m, r0);
    }
}

#[test]
fn no_bracket_means_no_agonist_correction_and_says_why() {
    let robot = robot();
    let motion = forehand(&robot);
    let cases: Vec<(Vec<Targets>, AgonistSkip)> = vec![
        (
            vec![targets(HIT - 5 * MS, Some([0.6, -0.4, 1.2]), None)],
            AgonistSkip::NoRacketAfter { hit_ns: HIT },
        ),
        (
            vec![targets(HIT + 5 * MS, Some([0.6, -0.4, 1.2]), None)],
            AgonistSkip::NoRacketBefore { hit_ns: HIT },
        ),
        (
            vec![
                targets(HIT - 70 * MS, Some([0.6, -0.4, 1.2]), None),
                targets(HIT + 40 * MS, Some([0.6, -0.4, 1.2]), None),
            ],
            AgonistSkip::BracketTooWide {
                before_ns: HIT - 70 * MS,
                after_ns: HIT + 40 * MS,
                max_gap_ns: 100 * MS,
            },
        ),
    ];
    for (racket, why) in cases {
        let mut md = Modifier::new(&robot, &motion, params()).unwrap();
        let mut seen = shuttle_frames(HIT);
        seen.extend(racket);
        let r = trial(&mut md, 1, START, &seen);
        assert_eq!(r.agonist, AgonistOutcome::Skipped(why.clone()));
        assert!(!r.agonist_valid);
        let h = corrections(&md);
        assert_eq!(h.agonist_valid, 0);
        assert!(h.theta_diff_rad.iter().all(|&x| x == 0.0));
        assert!(!why.to_string().is_empty());
    }
    // A racket bracket but no shuttle in the window.
    let mut md = Modifier::new(&robot, &motion, params()).unwrap();
    let seen = vec![
        targets(HIT - 5 * MS, Some([0.6, -0.4, 1.2]), Some([0.7, -0.4, 1.3])),
        targets(HIT + 5 * MS, Some([0.6, -0.4, 1.2]), None),
    ];
    let mut seen_late_shuttle = seen.clone();
    seen_late_shuttle[0].shuttle.valid = 0;
    let r = trial(&mut md, 1, START, &seen_late_shuttle);
    assert_eq!(
        r.agonist,
        AgonistOutcome::Skipped(AgonistSkip::NoShuttle {
            from_ns: HIT - 500 * MS,
            to_ns: HIT
        })
    );
    // A motion without a hit time never has one.
    let mut plain = motion.clone();
    plain.hit_time_s = None;
    let mut md = Modifier::new(&robot, &plain, params()).unwrap();
    let r = trial(&mut md, 1, START, &seen);
    assert_eq!(r.agonist, AgonistOutcome::Skipped(AgonistSkip::NoHitTime));
}

fn racket_pair(hit: u64, p: DVec3) -> Vec<Targets> {
    let mut v = shuttle_frames(hit);
    v.push(targets(hit - 10 * MS, Some(p.to_array()), None));
    v.push(targets(hit + 10 * MS, Some(p.to_array()), None));
    v
}

#[test]
fn theta_diff_accumulates_over_two_trials() {
    let robot = robot();
    let motion = forehand(&robot);
    let n = robot.dof();
    let start2 = START + 5_000 * MS;
    let hit2 = start2 + 1_250 * MS;
    let (p1, p2) = (DVec3::new(0.60, -0.40, 1.20), DVec3::new(0.66, -0.43, 1.26));
    let (s1, s2) = (
        trial_once(&robot, &motion, p1),
        trial_once(&robot, &motion, p2),
    );

    let mut md = Modifier::new(&robot, &motion, params()).unwrap();
    trial(&mut md, 1, START, &racket_pair(HIT, p1));
    let r = trial(&mut md, 2, start2, &racket_pair(hit2, p2));
    assert_eq!(computed(&r).hit_ns, hit2);
    let h = corrections(&md);
    assert_eq!(h.for_trial, 3);
    for j in 0..n {
        assert_eq!(h.theta_diff_rad[j], s1[j] + s2[j]);
    }
    // A trial without an estimate keeps the accumulated total.
    let r = trial(&mut md, 3, start2 + 5_000 * MS, &[]);
    assert!(matches!(r.agonist, AgonistOutcome::Skipped(_)));
    assert!(r.agonist_valid);
    assert_eq!(
        &corrections(&md).theta_diff_rad[..n],
        &h.theta_diff_rad[..n]
    );

    // Without accumulation: the newest only, and none after a trial without one.
    let p = ModifierParams {
        accumulate_agonist: false,
        ..params()
    };
    let mut md = Modifier::new(&robot, &motion, p).unwrap();
    trial(&mut md, 1, START, &racket_pair(HIT, p1));
    trial(&mut md, 2, start2, &racket_pair(hit2, p2));
    assert_eq!(&corrections(&md).theta_diff_rad[..n], &s2[..]);
    trial(&mut md, 3, start2 + 5_000 * MS, &[]);
    assert_eq!(corrections(&md).agonist_valid, 0);
}

fn trial_once(robot: &Robot, motion: &Motion, p: DVec3) -> Vec<f64> {
    let mut md = Modifier::new(robot, motion, params()).unwrap();
    let e = computed(&trial(&mut md, 1, START, &racket_pair(HIT, p)));
    e.theta_diff_rad[..robot.dof()].to_vec()
}

#[test]
fn start_time_falls_back_to_the_first_muscle_state() {
    let robot = robot();
    let motion = forehand(&robot);
    let m = robot.muscle_count();
    let mut md = Modifier::new(&robot, &motion, params()).unwrap();
    // No STARTED: the driver's first state of the trial is cycle 3, published 1 ms after
    // the converter's cycle 3 -> start = START + 1 ms.
    let s = state(1, 3, 0, &vec![10.0; m], START + 3 * MS + MS);
    md.on_state(&s);
    for t in racket_pair(HIT + MS, DVec3::new(0.6, -0.4, 1.2)) {
        md.on_targets(&t);
    }
    md.on_event(&event(K::ENDED, 1, md.cycles(), START + 2_400 * MS))
        .unwrap();
    let r = md.poll(START + 3_000 * MS).unwrap();
    assert_eq!(r.start_source, StartSource::FirstState);
    assert_eq!(r.start_ns, Some(START + MS));
    assert_eq!(computed(&r).hit_ns, HIT + MS);
}

/// A swing that arrives early strikes the shuttle before the planned hit time: the frames
/// from the one where it has moved on are not averaged into where it hung.
#[test]
fn a_struck_shuttle_is_left_out_of_its_rest_position() {
    let robot = robot();
    let motion = forehand(&robot);
    let mut md = Modifier::new(&robot, &motion, params()).unwrap();
    let mut seen = shuttle_frames(HIT);
    seen.push(targets(HIT - 30 * MS, None, Some([0.80, -0.40, 1.40])));
    // Back within 3 cm of the rest position, but after the strike: still left out.
    seen.push(targets(HIT - 20 * MS, None, Some([0.68, -0.45, 1.29])));
    seen.extend(
        racket_pair(HIT, DVec3::new(0.60, -0.40, 1.20))
            .into_iter()
            .skip(5),
    );
    let e = computed(&trial(&mut md, 1, START, &seen));
    assert_eq!(e.shuttle_samples, 3);
    let rest = DVec3::new(0.68, (-0.45 - 0.45 - 0.44) / 3.0, 1.29);
    assert!((e.shuttle_m - rest).length() < 1e-12, "{}", e.shuttle_m);
}
