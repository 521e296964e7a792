//! What a motion needed of its antagonists on the robot that played it.
//!
//! Why: experiment 1 asks the antagonist modifier to halve the antagonist peak, but part of
//! any peak is load the motion needs (a muscle that brakes the arm or holds it up while the
//! motion lengthens it is an antagonist by the paper's roles). The ideal robot's corrected
//! peak measures that need along the plan only. A robot with model error moves off its plan
//! (up to 0.6 rad over the 13 joints on the fake robots), and the torque its own trajectory
//! needs can put 60 N on one antagonist where the ideal robot needs 43 N. This measures it
//! per motion, so that a sweep can tell a law that left internal force from a robot that
//! needed the load: spread as the internal-force law spreads it (weighted least squares),
//! and its floor, the least largest antagonist tension any spread allows, which is what no
//! modifier that leaves the motion as it went can take off.
//!
//! What: at each cycle, the joint torque the measured tensions applied through the true
//! robot's moment arms at the true pose (the plant's ground truth: analysis only, no stage
//! sees it); the least tensions that apply the same torque, by the modifier's own
//! internal-force solve ([`InternalForce`], antagonists weighted as in the pipeline, every
//! muscle free to take load down to its offset); the largest of them over the muscles the
//! converter called antagonists. The need peak is the largest of those over the motion.

use super::metrics::TrialData;
use myoflow_model::dynamics::{needed_tensions_along_weighted, planned_torques_along};
use myoflow_model::kinematics::muscle_lengths_along;
use myoflow_model::laws::internal::InternalForce;
use myoflow_model::laws::{
    AntagonistLaw, AntagonistParams, DEFAULT_DEAD_BAND_M_PER_S, InternalForceLaw, LawError, Role,
    classify_trajectory, roles_from_mask,
};
use myoflow_model::{Kinematics, Motion, Robot};
use myoflow_schema::MAX_MUSCLES;
use nalgebra::DMatrix;

/// The weight of tension against torque error in the need's solve, m: 0.1 mm, so that the
/// least tensions apply the measured torque to within 0.3 % even on an antagonist (weighted
/// 10 times) with a 20 mm moment arm. The law's own weight, 1 mm, lets a correction trade
/// some torque for less tension; a need must not.
const NEED_WEIGHT_M: f64 = 1e-4;

/// What a motion needed of its antagonists at most, N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeedPeak {
    /// The largest least tension of an antagonist, the load spread as the internal-force
    /// law spreads it (weighted least squares).
    pub least_squares_n: f64,
    /// The least largest antagonist tension any spread of the same torque allows, per
    /// cycle, over the motion ([`plan_antagonist_floor_peak`]'s program): the floor itself.
    pub floor_n: f64,
}

/// What `trial` needed of its antagonists at most on `truth` (the robot that played it),
/// N; `None` without a cycle that has both a muscle state and a world state. `params`: the
/// antagonist law's role weights and threshold (the pipeline's modifier's).
pub fn antagonist_need_peak(
    trial: &TrialData,
    truth: &Robot,
    params: &AntagonistParams,
) -> Result<Option<NeedPeak>, FloorError> {
    // The pipeline's role weight (under the role-gated law, which has none, the
    // internal-force law's default), every muscle free to take load whatever the law did
    // with slack ones.
    let law = params.law.internal_force().copied().unwrap_or_default();
    let params = &AntagonistParams {
        need_weight_m: NEED_WEIGHT_M,
        law: AntagonistLaw::InternalForce(InternalForceLaw {
            slack_shortening: true,
            ..law
        }),
        ..*params
    };
    let (m, n) = (truth.muscle_count().min(MAX_MUSCLES), truth.dof());
    let mut kin = Kinematics::new(truth);
    let mut g = DMatrix::zeros(m, n);
    let mut law = InternalForce::new(m, n);
    let mut roles = vec![Role::Agonist; m];
    let offsets: Vec<f64> = truth.muscles.iter().take(m).map(|mu| mu.t_offset).collect();
    let mut q = vec![0.0; n];
    let mut world = trial.world.iter().peekable();
    let mut pose = None;
    let mut peak: Option<NeedPeak> = None;
    let mut tau = vec![0.0; n];
    for (c, state) in trial.states.iter().enumerate() {
        let t = trial.cycle_time_s(c);
        // The last world state at or before the cycle (both come from the plant's step).
        while let Some(w) = world.next_if(|w| trial.time_s(w.header.publish_ns) <= t + 1e-9) {
            pose = Some(w);
        }
        let (Some(s), Some(w)) = (state, pose) else {
            continue;
        };
        let joints = (w.joint_count as usize).min(n);
        q[..joints].copy_from_slice(&w.joint_angles_rad[..joints]);
        kin.update(truth, &q);
        kin.muscle_jacobian(truth, &mut g);
        roles_from_mask(s.antagonist_mask, &mut roles);
        let tensions = &s.tension_n[..m];
        // The measured tensions as every muscle's spring: a slack muscle may take load.
        let least =
            law.least_tensions(&g, None, tensions, Some(tensions), &roles, &offsets, params)?;
        let Some(least_squares_n) = least
            .iter()
            .zip(&roles)
            .filter(|(l, r)| r.is_antagonist() && l.is_finite())
            .map(|(l, _)| *l)
            .reduce(f64::max)
        else {
            continue;
        };
        // The torque the measured tensions applied, -G^T T, spread the least-peak way.
        for (j, t) in tau.iter_mut().enumerate() {
            *t = -(0..m)
                .filter(|&i| tensions[i].is_finite())
                .map(|i| g[(i, j)] * tensions[i])
                .sum::<f64>();
        }
        let floor_n = least_largest_antagonist_n(&g, &tau, &roles, truth)
            .map_err(|source| FloorError::Program { cycle: c, source })?;
        peak = Some(peak.map_or(
            NeedPeak {
                least_squares_n,
                floor_n,
            },
            |p| NeedPeak {
                least_squares_n: p.least_squares_n.max(least_squares_n),
                floor_n: p.floor_n.max(floor_n),
            },
        ));
    }
    Ok(peak)
}

/// The pipelines' control period, s (1 kHz): the plan's need is sampled at every cycle.
const PERIOD_S: f64 = 1e-3;

/// The largest tension an antagonist needs along `motion`'s plan on `truth`, N: the plan's
/// joint torque (inverse dynamics) spread over `truth`'s muscles at the planned pose as the
/// least tensions, antagonists weighted `antagonist_weight` times (>= 1) as in the
/// internal-force law, roles as the converter gives them from `model`'s planned lengths
/// (the paper's velocity rule, default dead band).
///
/// Why: [`antagonist_need_peak`] measures a motion as it went; this measures a motion that
/// keeps to its plan, on the robot's own tendon paths, with the load spread as the law
/// spreads it. The floor under the plan, whatever the spread, is
/// [`plan_antagonist_floor_peak`]: on the fake robots 10–20 % lower. Allocates (analysis,
/// once per robot).
pub fn plan_antagonist_need_peak(
    model: &Robot,
    truth: &Robot,
    motion: &Motion,
    antagonist_weight: f64,
) -> Result<f64, LawError> {
    let m = model.muscle_count();
    let roles = plan_roles(model, motion)?;
    let weight = |c: usize, i: usize| {
        NEED_WEIGHT_M
            * if roles[c * m + i].is_antagonist() {
                antagonist_weight
            } else {
                1.0
            }
    };
    let need = needed_tensions_along_weighted(truth, motion, PERIOD_S, weight)?;
    Ok(need
        .iter()
        .zip(&roles)
        .filter(|(_, r)| r.is_antagonist())
        .map(|(t, _)| *t)
        .fold(0.0, f64::max))
}

/// A torque the muscles cannot apply costs this much per N m in [`plan_antagonist_floor_peak`]'s
/// program, N: far above any tension, so the torque is met wherever the muscles can meet
/// it, and a cycle where they cannot (a joint pushed past what offset tensions allow) gives
/// its least-violating floor instead of no answer.
const TORQUE_SLACK_COST_N_PER_N_M: f64 = 1e4;

/// Why [`plan_antagonist_floor_peak`] gave no floor.
#[derive(Debug, thiserror::Error)]
pub enum FloorError {
    #[error(transparent)]
    Law(#[from] LawError),
    #[error("need::plan_antagonist_floor_peak: the linear program of cycle {cycle}: {source}")]
    Program {
        cycle: usize,
        #[source]
        source: microlp::Error,
    },
}

/// The least largest tension an antagonist can have along `motion`'s plan on `truth`, N: per
/// cycle, the smallest `t` for which tensions `T_offset <= T <= T_max` exist that apply the
/// plan's joint torque ([`planned_torques_along`] on `truth`) with every antagonist (roles as
/// [`plan_antagonist_need_peak`]'s) at most `t`, a linear program; the largest over the
/// motion.
///
/// Why: [`plan_antagonist_need_peak`] spreads the load as the internal-force law would, by
/// weighted least squares, which can load one antagonist more than it must. This is the
/// floor itself: any tensions that keep the arm on its plan on this robot put at least this
/// much on some antagonist at some cycle, whatever law chose them. Where it is above half
/// of a robot's first peak, no antagonist modifier whose corrected motion keeps to the plan
/// can halve that peak. Allocates (analysis, once per robot; a few seconds for the reach).
pub fn plan_antagonist_floor_peak(
    model: &Robot,
    truth: &Robot,
    motion: &Motion,
) -> Result<f64, FloorError> {
    let m = model.muscle_count();
    let roles = plan_roles(model, motion)?;
    let mut peak = 0.0f64;
    planned_torques_along(truth, motion, PERIOD_S, |c, g, tau| {
        let floor = least_largest_antagonist_n(g, tau, &roles[c * m..(c + 1) * m], truth)
            .map_err(|source| FloorError::Program { cycle: c, source })?;
        peak = peak.max(floor);
        Ok::<(), FloorError>(())
    })?;
    Ok(peak)
}

/// Each cycle's roles along `motion`'s plan as the converter gives them: the paper's
/// velocity rule on `model`'s planned lengths, default dead band; cycle-major.
fn plan_roles(model: &Robot, motion: &Motion) -> Result<Vec<Role>, LawError> {
    let m = model.muscle_count();
    let cycles = motion.cycles(PERIOD_S) as usize;
    let lengths = muscle_lengths_along(model, motion, cycles, (PERIOD_S * 1e9) as u64);
    let mut roles = vec![Role::Agonist; cycles * m];
    classify_trajectory(&lengths, m, PERIOD_S, DEFAULT_DEAD_BAND_M_PER_S, &mut roles)?;
    Ok(roles)
}

/// The least largest tension of an antagonist (by `roles`) among tensions
/// `T_offset <= T <= T_max` of `truth`'s first `roles.len()` muscles that apply the joint
/// torque `tau_n_m` (N m, what the muscles must apply: `-G^T T`) through `g` (muscles x
/// joints, m/rad), N; 0 without an antagonist. A linear program: minimise `t` with every
/// antagonist's `T <= t`; a torque the muscles cannot apply is met as nearly as they can
/// ([`TORQUE_SLACK_COST_N_PER_N_M`]).
fn least_largest_antagonist_n(
    g: &DMatrix<f64>,
    tau_n_m: &[f64],
    roles: &[Role],
    truth: &Robot,
) -> Result<f64, microlp::Error> {
    use microlp::{ComparisonOp, OptimizationDirection, Problem};
    if !roles.iter().any(|r| r.is_antagonist()) {
        return Ok(0.0);
    }
    let mut lp = Problem::new(OptimizationDirection::Minimize);
    let t = lp.add_var(1.0, (0.0, f64::INFINITY));
    let tension: Vec<_> = truth
        .muscles
        .iter()
        .take(roles.len())
        .map(|mu| lp.add_var(0.0, (mu.t_offset, mu.t_max)))
        .collect();
    for (j, &tau_j) in tau_n_m.iter().enumerate() {
        let (over, under) = (
            lp.add_var(TORQUE_SLACK_COST_N_PER_N_M, (0.0, f64::INFINITY)),
            lp.add_var(TORQUE_SLACK_COST_N_PER_N_M, (0.0, f64::INFINITY)),
        );
        let mut row: Vec<_> = tension
            .iter()
            .enumerate()
            .map(|(i, &v)| (v, -g[(i, j)]))
            .collect();
        row.extend([(over, 1.0), (under, -1.0)]);
        lp.add_constraint(row.as_slice(), ComparisonOp::Eq, tau_j);
    }
    for (&v, r) in tension.iter().zip(roles) {
        if r.is_antagonist() {
            lp.add_constraint(&[(v, 1.0), (t, -1.0)][..], ComparisonOp::Le, 0.0);
        }
    }
    let solved = lp.solve()?;
    let solution = solved
        .solution()
        .ok_or_else(|| microlp::Error::InternalError("the solve was interrupted".into()))?;
    Ok(solution.var_value(t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use myoflow_schema::{MuscleState, WorldState};

    /// A one-joint arm: a flexor and an extensor 20 mm either side of the elbow.
    fn pair_robot() -> Robot {
        Robot::from_toml_str(PAIR_TOML, std::path::Path::new("pair.toml")).expect("test robot")
    }

    const PAIR_TOML: &str = r#"
[robot]
name = "pair"
gravity = [0.0, 0.0, 0.0]

[[link]]
name = "torso"
mass = 1.0
com = [0, 0, 0]
inertia = [0.01, 0.01, 0.01]

[[link]]
name = "hand"
parent = "torso"
mass = 0.1
com = [0, 0, -0.1]
inertia = [1e-4, 1e-4, 1e-4]
[link.joint]
name = "elbow"
origin = [0, 0, 0]
axis = [0, 1, 0]
lower = -1.0
upper = 1.0
damping = 0.1
stiffness = 0.0

[[muscle]]
name = "flexor"
k = 18000.0
t_offset = 5.0
t_max = 300.0
path = [
  { link = "torso", pos = [0.02, 0, 0.2] },
  { link = "hand", pos = [0.02, 0, -0.1] },
]

[[muscle]]
name = "extensor"
k = 18000.0
t_offset = 5.0
t_max = 300.0
path = [
  { link = "torso", pos = [-0.02, 0, 0.2] },
  { link = "hand", pos = [-0.02, 0, -0.1] },
]

[racket]
link = "hand"
grip = [0.0, 0.0, -0.2]
face_center = [0.3, 0.0, -0.2]
face_normal = [0.0, -1.0, 0.0]
face_long_axis = [1.0, 0.0, 0.0]
face_semi_axes = [0.14, 0.11]

[racket.marker]
dictionary = "DICT_4X4_50"
id = 7
size = 0.05
center = [0.2, 0.0, -0.2]
x_axis = [1.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
"#;

    fn trial(tensions: [f64; 2], antagonist_mask: u32) -> TrialData {
        let mut s = MuscleState::zeroed();
        s.count = 2;
        s.antagonist_mask = antagonist_mask;
        s.tension_n[..2].copy_from_slice(&tensions);
        let w = WorldState {
            joint_count: 1,
            ..WorldState::default()
        };
        TrialData {
            trial: 1,
            start_ns: 0,
            cycles: 1,
            period_ns: 1_000_000,
            states: vec![Some(s)],
            refs: vec![None],
            world: vec![w],
            targets: Vec::new(),
        }
    }

    #[test]
    fn the_need_is_the_net_torque_not_the_co_contraction() {
        let robot = pair_robot();
        let params = AntagonistParams::default();
        // Co-contracted 100 N against 60 N: the net torque is the flexor's 40 N above the
        // extensor's, so the extensor (the antagonist, bit 1) needs only its offset.
        let need = antagonist_need_peak(&trial([100.0, 60.0], 0b10), &robot, &params)
            .unwrap()
            .unwrap();
        // With one muscle a side there is one spread: the floor is the least-squares need.
        for n in [need.least_squares_n, need.floor_n] {
            assert!((n - 5.0).abs() < 0.5, "{need:?}");
        }
        // The same tensions with the flexor the antagonist: it carries the net torque,
        // which no other muscle can, so its need is about 45 N of its 100.
        let need = antagonist_need_peak(&trial([100.0, 60.0], 0b01), &robot, &params)
            .unwrap()
            .unwrap();
        for n in [need.least_squares_n, need.floor_n] {
            assert!((n - 45.0).abs() < 1.0, "{need:?}");
        }
        // No antagonist: nothing needed of one.
        let none = antagonist_need_peak(&trial([100.0, 60.0], 0), &robot, &params).unwrap();
        assert_eq!(none, None);
    }

    /// The pair robot's elbow swung from rest at -0.1 to rest at 0.1 rad (where its moment arms stay
    /// about 20 mm) in `duration_s`
    /// (a cubic: peak acceleration 1.2 / duration^2 rad/s^2 at either end).
    fn swing(robot: &Robot, duration_s: f64) -> Motion {
        let text = format!(
            "[motion]\nname = \"swing\"\njoints = [\"elbow\"]\n\
             [[keyframe]]\nt = 0.0\nq = [-0.1]\n\
             [[keyframe]]\nt = {duration_s}\nq = [0.1]\n"
        );
        Motion::from_toml_str(&text, std::path::Path::new("swing.toml"), robot).expect("motion")
    }

    #[test]
    fn the_plan_needs_of_an_antagonist_what_braking_the_swing_takes() {
        // A heavy hand, so that braking the swing outweighs the joint's damping.
        let text_robot = pair_robot();
        let mut heavy = text_robot.clone();
        heavy.links[1].mass = 2.0;
        let slow = plan_antagonist_need_peak(&heavy, &heavy, &swing(&heavy, 0.4), 10.0).unwrap();
        let fast = plan_antagonist_need_peak(&heavy, &heavy, &swing(&heavy, 0.15), 10.0).unwrap();
        // Braking torque grows with the square of the speed: 2.7 times as fast needs 7 times
        // the braking, damping aside (it helps brake and grows only with the speed).
        assert!(slow > 5.0 + 1.0, "the slow swing brakes: {slow}");
        assert!(
            fast - 5.0 > 3.0 * (slow - 5.0),
            "slow {slow} N, fast {fast} N"
        );
        // A lighter hand takes less braking.
        let light =
            plan_antagonist_need_peak(&text_robot, &text_robot, &swing(&text_robot, 0.4), 10.0)
                .unwrap();
        assert!(light < slow, "light {light} N, heavy {slow} N");
    }

    #[test]
    fn the_floor_shares_a_braking_load_evenly_where_least_squares_loads_the_longer_arm() {
        // A second flexor three times as far off the joint as the first: least squares
        // (equal weights, both antagonists while the swing lengthens them) gives the longer
        // arm three times the shorter's share of the braking; the floor loads both alike.
        let text = format!(
            "{PAIR_TOML}\n[[muscle]]\nname = \"flexor2\"\nk = 18000.0\nt_offset = 5.0\n\
             t_max = 300.0\npath = [\n  {{ link = \"torso\", pos = [0.06, 0, 0.2] }},\n  \
             {{ link = \"hand\", pos = [0.06, 0, -0.1] }},\n]\n"
        );
        let mut robot = Robot::from_toml_str(&text, std::path::Path::new("triple.toml")).unwrap();
        robot.links[1].mass = 2.0;
        let motion = swing(&robot, 0.15);
        let l2 = plan_antagonist_need_peak(&robot, &robot, &motion, 10.0).unwrap();
        let floor = plan_antagonist_floor_peak(&robot, &robot, &motion).unwrap();
        assert!(floor > 5.0 + 1.0, "the swing brakes: {floor} N");
        // Above offset, per N m with arms r and 3r: 3 / (10 r) against 1 / (4 r), so the
        // floor is 5/6 of least squares' (the arms are not exactly in that ratio at every
        // angle).
        let r = (floor - 5.0) / (l2 - 5.0);
        assert!(
            (0.78..0.88).contains(&r),
            "floor {floor} N, least squares {l2} N"
        );
        // With one flexor the braking has one way: the floor is the least-squares need.
        let pair = {
            let mut p = pair_robot();
            p.links[1].mass = 2.0;
            p
        };
        let m = swing(&pair, 0.15);
        let (l2, floor) = (
            plan_antagonist_need_peak(&pair, &pair, &m, 10.0).unwrap(),
            plan_antagonist_floor_peak(&pair, &pair, &m).unwrap(),
        );
        assert!(
            (floor - l2).abs() < 0.01 * l2,
            "floor {floor} N, least squares {l2} N"
        );
    }
}
