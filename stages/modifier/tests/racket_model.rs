//! The default racket estimate: the model's racket along the commanded swing plus the
//! racket's model error fitted to every frame that saw the marker, so that the agonist
//! modifier corrects even when the marker was not seen at the hit itself.

mod common;

use common::*;
use glam::DVec3;
use myoflow_model::{Kinematics, Motion, Robot};
use myoflow_modifier::{AgonistOutcome, AgonistSkip, Modifier, ModifierParams, RacketEstimate};
use myoflow_schema::{MotionEventKind as K, Targets};

const START: u64 = 5_000 * MS;
/// forehand.toml: hit_time_s = 1.25.
const HIT: u64 = START + 1_250 * MS;

/// The model's racket face centre at `t_s` into the plan, m.
fn model_racket(robot: &Robot, motion: &Motion, t_s: f64) -> DVec3 {
    let mut q = vec![0.0; robot.dof()];
    motion.sample(t_s, &mut q);
    let mut kin = Kinematics::new(robot);
    kin.update(robot, &q);
    kin.racket_face_center(robot)
}

fn play(md: &mut Modifier, seen: &[Targets]) -> AgonistOutcome {
    let cycles = md.cycles();
    md.on_event(&event(K::STARTED, 1, cycles, START)).unwrap();
    for t in seen {
        md.on_targets(t);
    }
    md.on_event(&event(K::ENDED, 1, cycles, START + (cycles - 1) * MS))
        .unwrap();
    md.poll(START + cycles * MS + 200 * MS)
        .expect("timeout finishes")
        .agonist
}

/// The marker seen only 230-130 ms before the hit, each frame the model's racket there
/// plus the same 4 cm error; the shuttle hanging 2 cm beside the model's racket at the hit.
fn frames(robot: &Robot, motion: &Motion, error: DVec3) -> (Vec<Targets>, DVec3) {
    let shuttle = model_racket(robot, motion, 1.25) + DVec3::new(0.0, 0.02, 0.0);
    let mut seen: Vec<Targets> = [-400i64, -200, -60]
        .iter()
        .map(|&dt| {
            let t = (HIT as i64 + dt * MS as i64) as u64;
            targets(t, None, Some(shuttle.to_array()))
        })
        .collect();
    for k in 0..4u64 {
        let t = HIT - 230 * MS + k * 33 * MS;
        let p = model_racket(robot, motion, (t - START) as f64 / 1e9) + error;
        seen.push(targets(t, Some(p.to_array()), None));
    }
    (seen, shuttle)
}

#[test]
fn a_racket_unseen_at_the_hit_is_the_model_plus_its_error_from_earlier_frames() {
    let robot = robot();
    let motion = forehand(&robot);
    let params = ModifierParams {
        antagonist_enabled: false,
        ..ModifierParams::default()
    };
    assert_eq!(params.racket_estimate, RacketEstimate::ModelError);
    let mut md = Modifier::new(&robot, &motion, params.clone()).unwrap();
    let error = DVec3::new(0.0, -0.04, 0.0);
    let (seen, shuttle) = frames(&robot, &motion, error);
    let e = match play(&mut md, &seen) {
        AgonistOutcome::Computed(e) => e,
        other => panic!("no estimate: {other:?}"),
    };
    assert_eq!(e.racket_frames, 4);
    assert_eq!(e.racket_bracket_ns, [HIT - 230 * MS, HIT - 131 * MS]);
    // The constant error carried to the closest approach of the model's track plus it.
    let at = model_racket(&robot, &motion, (e.closest_ns - START) as f64 / 1e9) + error;
    assert!((e.racket_m - at).length() < 1e-9, "{} vs {at}", e.racket_m);
    assert!((e.p_diff_m - (shuttle - e.racket_m)).length() < 1e-12);
    // At the planned instant the racket is 6 cm from the shuttle; the closest approach is
    // no farther, and the error keeps it off the shuttle.
    let d = e.p_diff_m.length();
    assert!(d > 0.01 && d <= 0.06 + 1e-9, "{}", e.p_diff_m);
    assert!(e.theta_diff_rad.iter().any(|&d| d != 0.0));

    // The two-frame interpolation has nothing to interpolate between.
    let bracket = ModifierParams {
        racket_estimate: RacketEstimate::Bracket,
        ..params
    };
    let mut md = Modifier::new(&robot, &motion, bracket).unwrap();
    match play(&mut md, &seen) {
        AgonistOutcome::Skipped(AgonistSkip::NoRacketAfter { hit_ns }) => assert_eq!(hit_ns, HIT),
        other => panic!("{other:?}"),
    }
}

#[test]
fn no_racket_near_the_hit_means_no_correction_and_says_why() {
    let robot = robot();
    let motion = forehand(&robot);
    let params = ModifierParams {
        antagonist_enabled: false,
        ..ModifierParams::default()
    };
    let mut md = Modifier::new(&robot, &motion, params).unwrap();
    let (mut seen, _) = frames(&robot, &motion, DVec3::ZERO);
    // Only frames beyond the fit's 0.5 s window.
    seen.retain(|t| t.racket.valid == 0);
    seen.push(targets(HIT - 700 * MS, Some([0.5, -0.4, 1.2]), None));
    match play(&mut md, &seen) {
        AgonistOutcome::Skipped(AgonistSkip::NoRacketNear { hit_ns, window_ns }) => {
            assert_eq!((hit_ns, window_ns), (HIT, 500 * MS));
        }
        other => panic!("{other:?}"),
    }
}

/// Eq. (4)'s theta_diff with the racket Jacobian at `t_s` into the plan.
fn theta_at(
    robot: &Robot,
    motion: &Motion,
    t_s: f64,
    p_diff: DVec3,
    params: &ModifierParams,
) -> Vec<f64> {
    let mut q = vec![0.0; robot.dof()];
    motion.sample(t_s, &mut q);
    let mut kin = Kinematics::new(robot);
    kin.update(robot, &q);
    let mut j = nalgebra::DMatrix::zeros(3, robot.dof());
    kin.racket_jacobian(robot, &mut j);
    let mut out = vec![0.0; robot.dof()];
    myoflow_model::laws::theta_diff(&j, p_diff, &params.agonist, &mut out).unwrap();
    out
}

#[test]
fn the_miss_at_the_closest_approach_is_corrected_with_that_instants_jacobian() {
    let robot = robot();
    let motion = forehand(&robot);
    let mut params = ModifierParams {
        antagonist_enabled: false,
        ..ModifierParams::default()
    };
    params.agonist.joints = vec![6, 9];
    assert!(params.jacobian_at_closest);
    let (seen, _) = frames(&robot, &motion, DVec3::new(0.0, -0.04, 0.0));
    let estimate = |params: &ModifierParams| {
        let mut md = Modifier::new(&robot, &motion, params.clone()).unwrap();
        match play(&mut md, &seen) {
            AgonistOutcome::Computed(e) => e,
            other => panic!("no estimate: {other:?}"),
        }
    };
    let e = estimate(&params);
    assert_ne!(
        e.closest_ns, HIT,
        "the closest approach must lie off the planned hit"
    );
    let at_closest = theta_at(
        &robot,
        &motion,
        (e.closest_ns - START) as f64 / 1e9,
        e.p_diff_m,
        &params,
    );
    let at_hit = theta_at(&robot, &motion, 1.25, e.p_diff_m, &params);
    let differ = at_closest
        .iter()
        .zip(&at_hit)
        .any(|(a, b)| (a - b).abs() > 1e-3);
    assert!(
        differ,
        "{at_closest:?} vs {at_hit:?}: the two poses must tell apart"
    );
    for (got, want) in e.theta_diff_rad.iter().zip(&at_closest) {
        assert!(
            (got - want).abs() < 1e-12,
            "{:?} vs {at_closest:?}",
            e.theta_diff_rad
        );
    }
    // The paper's: the Jacobian at the planned hit pose, whatever the instant of the miss.
    let hit = ModifierParams {
        jacobian_at_closest: false,
        ..params
    };
    let e = estimate(&hit);
    for (got, want) in e.theta_diff_rad.iter().zip(&at_hit) {
        assert!(
            (got - want).abs() < 1e-12,
            "{:?} vs {at_hit:?}",
            e.theta_diff_rad
        );
    }
}
