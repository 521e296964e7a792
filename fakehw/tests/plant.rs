//! The fake hardware's plant: true robot, rigid-body dynamics, muscles, sensors, watchdog,
//! determinism, and the closed loop with the paper's Eq. 2.

use glam::DVec3;
use myoflow_fakehw::plant::dynamics::Dynamics;
use myoflow_fakehw::plant::{
    PathErrorConfig, PathErrors, Plant, PlantConfig, PlantError, TrueRobot,
};
use myoflow_model::laws::KGF_N;
use myoflow_model::laws::motor::{clamp_tensions, target_tensions};
use myoflow_model::laws::roles::{DEFAULT_DEAD_BAND_M_PER_S, Role, classify};
use myoflow_model::{Kinematics, Robot};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

const SHOULDER_FLEXION: usize = 6;
const ELBOW: usize = 9;

fn shipped() -> Robot {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/robots/kengoro-right-arm.toml");
    Robot::load(path).expect("the shipped robot loads")
}

fn zero_error_config() -> PlantConfig {
    PlantConfig {
        errors: PathErrorConfig::none(),
        ..PlantConfig::default()
    }
}

fn random_pose(robot: &Robot, rng: &mut ChaCha8Rng) -> Vec<f64> {
    robot
        .joints
        .iter()
        .map(|j| rng.random_range(j.lower..j.upper))
        .collect()
}

/// The hold pose of the tracking tests: shoulder flexed 0.3 rad, elbow 1 rad.
fn hold_pose(robot: &Robot) -> Vec<f64> {
    let mut q = vec![0.0; robot.dof()];
    q[SHOULDER_FLEXION] = 0.3;
    q[ELBOW] = 1.0;
    q
}

/// The paper's motor controller around the plant: Eq. 2 on the measured lengths against
/// `l_ref`, clamped, sent as the next targets.
struct Eq2 {
    k: Vec<f64>,
    offset: Vec<f64>,
    t_max: Vec<f64>,
    length: Vec<f64>,
    tension: Vec<f64>,
    target: Vec<f64>,
}

impl Eq2 {
    fn new(model: &Robot) -> Self {
        let m = model.muscle_count();
        Self {
            k: model.muscles.iter().map(|x| x.k).collect(),
            offset: model.muscles.iter().map(|x| x.t_offset).collect(),
            t_max: model.muscles.iter().map(|x| x.t_max).collect(),
            length: vec![0.0; m],
            tension: vec![0.0; m],
            target: vec![0.0; m],
        }
    }

    /// One 1 kHz cycle: read, Eq. 2, clamp, command, step.
    fn cycle(&mut self, plant: &mut Plant, l_ref: &[f64]) {
        plant
            .read_sensors(&mut self.length, &mut self.tension)
            .unwrap();
        target_tensions(&self.k, &self.length, l_ref, &self.offset, &mut self.target).unwrap();
        clamp_tensions(&mut self.target, &self.t_max).unwrap();
        plant.set_targets(&self.target).unwrap();
        plant.step();
    }
}

fn all_finite(p: &Plant) -> bool {
    p.q()
        .iter()
        .chain(p.qd())
        .chain(p.true_tension())
        .chain(p.wire_length())
        .all(|v| v.is_finite())
}

// ---------------------------------------------------------------- true robot

#[test]
fn zero_error_plant_has_exactly_the_model_paths() {
    let model = shipped();
    let mut plant = Plant::new(&model, &zero_error_config(), 5).unwrap();
    assert_eq!(plant.true_robot(), &model);
    let mut kin = Kinematics::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut want = vec![0.0; model.muscle_count()];
    for _ in 0..20 {
        let q = random_pose(&model, &mut rng);
        plant.settle_at(&q).unwrap();
        kin.update(&model, &q);
        kin.muscle_lengths(&model, &mut want);
        // Bit-identical, not just close: zero error means the model's own computation.
        assert_eq!(plant.path_length(), want);
        assert_eq!(
            plant.kinematics().racket_face_center(plant.true_robot()),
            kin.racket_face_center(&model)
        );
    }
}

#[test]
fn default_errors_move_non_base_via_points_by_2_to_8_mm() {
    let model = shipped();
    let cfg = PathErrorConfig::default();
    let errors = PathErrors::draw(&model, &cfg);
    let truth = TrueRobot::new(&model, errors.clone()).unwrap();
    let mut moved = 0;
    for (mi, (m, offs)) in model
        .muscles
        .iter()
        .zip(&errors.via_point_offsets_m)
        .enumerate()
    {
        for (pi, (p, o)) in m.path.iter().zip(offs).enumerate() {
            let tp = truth.robot().muscles[mi].path[pi];
            assert_eq!(tp.link, p.link);
            assert!(
                (tp.pos - p.pos - *o).length() < 1e-15,
                "{} point {pi}",
                m.name
            );
            if p.link == 0 {
                assert_eq!(*o, DVec3::ZERO, "{}: base points stay", m.name);
            } else {
                let d = o.length();
                assert!((0.002..=0.008).contains(&d), "{} point {pi}: {d} m", m.name);
                moved += 1;
            }
        }
    }
    assert!(moved > 40, "only {moved} via points moved");
    // The same seed draws the same robot, another seed another one.
    assert_eq!(PathErrors::draw(&model, &cfg), errors);
    let other = PathErrors::draw(&model, &PathErrorConfig { seed: 1, ..cfg });
    assert_ne!(other, errors);
    // Length errors at a pose are of the size DOMAIN.md asks for.
    let mut e = vec![0.0; model.muscle_count()];
    truth.length_errors(&model, &hold_pose(&model), &mut e);
    let max = e.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(max > 0.003 && max < 0.025, "largest length error {max} m");
}

/// The wires are zeroed in the calibration pose (the model's q = 0) that the arm held only
/// to within the pose error: there the true paths read the model's lengths exactly
/// (residual zero errors aside), so the via-point errors cancel at that pose and show away
/// from it.
#[test]
fn wires_are_zeroed_in_a_calibration_pose_held_within_its_error() {
    let model = shipped();
    let cfg = PathErrorConfig::default();
    let errors = PathErrors::draw(&model, &cfg);
    let d = &errors.calibration_pose_error_rad;
    assert_eq!(d.len(), model.dof());
    assert!(
        d.iter()
            .all(|x| x.abs() <= cfg.calibration_pose_error_max_rad)
    );
    assert!(
        d.iter()
            .any(|x| x.abs() > 0.5 * cfg.calibration_pose_error_max_rad)
    );
    let q_cal: Vec<f64> = model.joints.iter().map(|j| j.clamp(0.0)).collect();
    let held: Vec<f64> = model
        .joints
        .iter()
        .zip(q_cal.iter().zip(d))
        .map(|(j, (q, e))| j.clamp(q + e))
        .collect();
    // Without the residual: true path + offset in the held pose = model length at q_cal.
    let exact = PathErrorConfig {
        wire_offset_max_m: 0.0,
        ..cfg
    };
    let no_residual = PathErrors::draw(&model, &exact);
    assert_eq!(no_residual.via_point_offsets_m, errors.via_point_offsets_m);
    let truth = TrueRobot::new(&model, no_residual.clone()).unwrap();
    let (mut kt, mut km) = (Kinematics::new(truth.robot()), Kinematics::new(&model));
    kt.update(truth.robot(), &held);
    km.update(&model, &q_cal);
    for i in 0..model.muscle_count() {
        let l_true = kt.muscle_length(truth.robot(), i) + no_residual.wire_offsets_m[i];
        assert!(
            (l_true - km.muscle_length(&model, i)).abs() < 1e-12,
            "muscle {i}"
        );
    }
    // The residual is each wire's own, within its bound.
    for (a, b) in errors
        .wire_offsets_m
        .iter()
        .zip(&no_residual.wire_offsets_m)
    {
        assert!((a - b).abs() <= cfg.wire_offset_max_m + 1e-15);
    }
    // A calibration held exactly: no length error at q_cal, via-point errors elsewhere.
    let held_exactly = PathErrorConfig {
        calibration_pose_error_max_rad: 0.0,
        ..exact
    };
    let truth = TrueRobot::from_config(&model, &held_exactly).unwrap();
    let mut e = vec![0.0; model.muscle_count()];
    truth.length_errors(&model, &q_cal, &mut e);
    assert!(e.iter().all(|x| x.abs() < 1e-12), "{e:?}");
    truth.length_errors(&model, &hold_pose(&model), &mut e);
    assert!(e.iter().any(|x| x.abs() > 1e-3), "{e:?}");
}

// ---------------------------------------------------------------- dynamics

#[test]
fn mass_matrix_gravity_and_bias_agree_with_energy_derivatives() {
    let model = shipped();
    let n = model.dof();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..3 {
        let q = random_pose(&model, &mut rng);
        let qd: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let at = |q: &[f64]| {
            let mut kin = Kinematics::new(&model);
            kin.update(&model, q);
            let mut d = Dynamics::new(&model);
            d.update(&kin, &qd);
            (kin, d)
        };
        let (kin, d) = at(&q);
        // Kinetic energy from M equals the one summed over the links.
        let mut ke = 0.0;
        for i in 0..n {
            for j in 0..n {
                ke += 0.5 * qd[i] * d.mass_matrix[i * n + j] * qd[j];
            }
        }
        let ke_links = d.kinetic_energy(&kin, &qd);
        assert!(
            (ke - ke_links).abs() < 1e-9 * ke_links.max(1.0),
            "{ke} vs {ke_links}"
        );
        // Gravity torque = -dV/dq; bias = dM/dt qd - 1/2 d(qd^T M qd)/dq (Lagrange).
        let h = 1e-6;
        let v0 = d.potential_energy(&kin);
        let qs: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
        let (_, ds) = at(&qs);
        for k in 0..n {
            let mut qk = q.clone();
            qk[k] += h;
            let (kk, dk) = at(&qk);
            let g_fd = -(dk.potential_energy(&kk) - v0) / h;
            assert!(
                (d.gravity_torque[k] - g_fd).abs() < 1e-4,
                "joint {k}: gravity {} vs {g_fd}",
                d.gravity_torque[k]
            );
            let mut quad = 0.0;
            for i in 0..n {
                for j in 0..n {
                    quad +=
                        qd[i] * (dk.mass_matrix[i * n + j] - d.mass_matrix[i * n + j]) / h * qd[j];
                }
            }
            let mdot_qd: f64 = (0..n)
                .map(|j| (ds.mass_matrix[k * n + j] - d.mass_matrix[k * n + j]) / h * qd[j])
                .sum();
            let c_fd = mdot_qd - 0.5 * quad;
            assert!(
                (d.bias[k] - c_fd).abs() < 1e-4,
                "joint {k}: bias {} vs {c_fd}",
                d.bias[k]
            );
        }
    }
}

/// The shipped robot with its muscles taken out: a bare jointed arm.
fn bare_arm(damping: bool) -> Robot {
    let mut r = shipped();
    r.muscles.clear();
    if !damping {
        // Nothing dissipates: no damping, and limits too wide to reach. Without muscles
        // the scapula would collapse onto its stops, so stiff (conservative, counted)
        // springs hold it; they also keep the free swing away from gimbal locks, where
        // the tiny intermediate links make the dynamics arbitrarily stiff.
        for (i, j) in r.joints.iter_mut().enumerate() {
            j.damping = 0.0;
            j.lower = -10.0;
            j.upper = 10.0;
            if i < 6 {
                j.stiffness = j.stiffness.max(300.0);
            }
        }
    }
    r
}

#[test]
fn undamped_bare_arm_conserves_energy() {
    let robot = bare_arm(false);
    let mut plant = Plant::new(&robot, &PlantConfig::default(), 1).unwrap();
    let mut q = vec![0.0; robot.dof()];
    q[SHOULDER_FLEXION] = 0.4;
    q[ELBOW] = 0.8;
    q[7] = 0.3;
    plant.settle_at(&q).unwrap();
    let e0 = plant.energy();
    let (mut worst, mut ke_max) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        plant.step();
        worst = worst.max((plant.energy() - e0).abs());
        let pe = Dynamics::new(&robot).potential_energy(plant.kinematics());
        ke_max = ke_max.max(plant.energy() - pe);
    }
    println!("undamped bare arm: largest energy error {worst:.2e} J, kinetic up to {ke_max:.2} J");
    assert!(ke_max > 1.0, "the arm hardly moved");
    // Semi-implicit Euler at 0.1 ms keeps the error near 0.6 % of the kinetic energy
    // (it shrinks with the substep); dropping the velocity-product terms makes it ~30 %.
    assert!(worst < 0.02 * ke_max, "energy drifted by {worst} J");
}

#[test]
fn damped_bare_arm_released_from_a_raised_pose_settles_and_never_gains_energy() {
    let robot = bare_arm(true);
    let mut plant = Plant::new(&robot, &PlantConfig::default(), 1).unwrap();
    let mut q = vec![0.0; robot.dof()];
    q[SHOULDER_FLEXION] = 1.4;
    q[ELBOW] = 1.2;
    q[7] = 0.6;
    q[0] = 0.2;
    plant.settle_at(&q).unwrap();
    let e0 = plant.energy();
    let mut prev = e0;
    let mut max_gain = 0.0f64;
    for _ in 0..20_000 {
        plant.step();
        let e = plant.energy();
        max_gain = max_gain.max(e - prev);
        prev = e;
        assert!(all_finite(&plant));
    }
    println!("bare arm: energy {e0:.3} J -> {prev:.3} J, largest one-step gain {max_gain:.2e} J");
    assert!(max_gain < 1e-6, "energy grew by {max_gain} J in one step");
    assert!(prev < e0 - 1.0, "the arm lost only {} J", e0 - prev);
    let speed = plant.qd().iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(speed < 0.05, "still moving at {speed} rad/s after 20 s");
    assert_eq!(plant.faults(), 0);
}

#[test]
fn slack_wires_leave_the_arm_to_fall_without_tension() {
    let model = shipped();
    let mut plant = Plant::new(&model, &zero_error_config(), 1).unwrap();
    let mut q = hold_pose(&model);
    q[SHOULDER_FLEXION] = 1.0;
    plant.settle_at(&q).unwrap();
    let zeros = vec![0.0; model.muscle_count()];
    for _ in 0..3000 {
        plant.set_targets(&zeros).unwrap();
        plant.step();
        assert!(all_finite(&plant));
    }
    // The wires pay out and the arm hangs; what tension is left is the drag of wires
    // still being paid out, small.
    let t = plant.true_tension().iter().fold(0.0f64, |a, v| a.max(*v));
    assert!(t < 3.0, "tension {t} N with zero targets");
    assert!(plant.q()[SHOULDER_FLEXION] < 0.5, "{:?}", plant.q());
}

// ---------------------------------------------------------------- robustness

#[test]
fn zero_maximal_and_bang_bang_targets_stay_finite_and_bounded() {
    let model = shipped();
    let m = model.muscle_count();
    let t_max: Vec<f64> = model.muscles.iter().map(|x| x.t_max).collect();
    let mut plant = Plant::new(&model, &PlantConfig::default(), 9).unwrap();
    plant.settle_at(&hold_pose(&model)).unwrap();
    let (mut l, mut t) = (vec![0.0; m], vec![0.0; m]);
    let odd: Vec<f64> = (0..m)
        .map(|i| if i % 2 == 1 { t_max[i] } else { 0.0 })
        .collect();
    let even: Vec<f64> = (0..m)
        .map(|i| if i % 2 == 0 { t_max[i] } else { 0.0 })
        .collect();
    for phase in 0..3 {
        for c in 0..2000 {
            let targets = match phase {
                0 => vec![0.0; m],
                1 => t_max.clone(),
                _ if (c / 10) % 2 == 0 => odd.clone(),
                _ => even.clone(),
            };
            plant.set_targets(&targets).unwrap();
            plant.step();
            plant.read_sensors(&mut l, &mut t).unwrap();
            assert!(all_finite(&plant), "phase {phase} cycle {c}");
            assert!(l.iter().chain(&t).all(|v| v.is_finite()));
            for (i, &tt) in plant.true_tension().iter().enumerate() {
                assert!((0.0..=t_max[i]).contains(&tt), "muscle {i}: {tt} N");
            }
        }
    }
    assert_eq!(plant.faults(), 0);
}

#[test]
fn joint_limits_hold_under_maximal_tensions() {
    let model = shipped();
    let m = model.muscle_count();
    let t_max: Vec<f64> = model.muscles.iter().map(|x| x.t_max).collect();
    let offset: Vec<f64> = model.muscles.iter().map(|x| x.t_offset).collect();
    let check = |plant: &Plant, what: &str| {
        for (j, (q, joint)) in plant.q().iter().zip(&model.joints).enumerate() {
            assert!(
                *q > joint.lower - 0.05 && *q < joint.upper + 0.05,
                "{what}: joint {j} ({}) at {q} outside [{}, {}] + 0.05",
                joint.name,
                joint.lower,
                joint.upper
            );
        }
    };
    // Everything at T_max, then each muscle alone at T_max against offset antagonists:
    // the single pulls drive every joint into the stops its muscles can reach.
    let mut plant = Plant::new(&model, &PlantConfig::default(), 2).unwrap();
    plant.settle_at(&hold_pose(&model)).unwrap();
    for _ in 0..1500 {
        plant.set_targets(&t_max).unwrap();
        plant.step();
        check(&plant, "all at T_max");
    }
    let mut worst = 0.0f64;
    for i in 0..m {
        let mut plant = Plant::new(&model, &PlantConfig::default(), 2).unwrap();
        plant.settle_at(&hold_pose(&model)).unwrap();
        let mut targets = offset.clone();
        targets[i] = t_max[i];
        for _ in 0..400 {
            plant.set_targets(&targets).unwrap();
            plant.step();
            check(&plant, &model.muscles[i].name);
        }
        for (q, joint) in plant.q().iter().zip(&model.joints) {
            worst = worst.max(q - joint.upper).max(joint.lower - q);
        }
    }
    println!("deepest stop penetration with one muscle at T_max: {worst:.4} rad");
}

// ---------------------------------------------------------------- boards

#[test]
fn watchdog_relaxes_to_offset_until_the_next_command() {
    let model = shipped();
    let m = model.muscle_count();
    let offset: Vec<f64> = model.muscles.iter().map(|x| x.t_offset).collect();
    let mut plant = Plant::new(&model, &zero_error_config(), 4).unwrap();
    plant.settle_at(&hold_pose(&model)).unwrap();
    let high = vec![40.0; m];
    for _ in 0..100 {
        plant.set_targets(&high).unwrap();
        plant.step();
        assert!(!plant.watchdog_active());
    }
    assert_eq!(plant.effective_targets(), &high[..]);
    // Silence: 50 ms of the last command, then the offsets.
    for c in 1..=49 {
        plant.step();
        assert!(!plant.watchdog_active(), "tripped after {c} ms");
    }
    plant.step();
    assert!(plant.watchdog_active());
    assert_eq!(plant.effective_targets(), &offset[..]);
    for _ in 0..300 {
        plant.step();
    }
    assert!(plant.watchdog_active());
    let mean: f64 = plant.true_tension().iter().sum::<f64>() / m as f64;
    assert!(mean < 20.0, "mean tension {mean} N long after relaxing");
    plant.set_targets(&high).unwrap();
    plant.step();
    assert!(!plant.watchdog_active());
    assert_eq!(plant.effective_targets(), &high[..]);
}

#[test]
fn targets_are_clamped_like_the_boards_do() {
    let model = shipped();
    let m = model.muscle_count();
    let mut plant = Plant::new(&model, &PlantConfig::default(), 4).unwrap();
    let mut t = vec![50.0; m];
    t[0] = 1e6;
    t[1] = -5.0;
    t[2] = f64::NAN;
    plant.set_targets(&t).unwrap();
    plant.step();
    let e = plant.effective_targets();
    assert_eq!(e[0], model.muscles[0].t_max);
    assert_eq!(e[1], 0.0);
    assert_eq!(e[2], 0.0);
    assert_eq!(e[3], 50.0);
    let err = plant.set_targets(&t[..3]).unwrap_err();
    assert!(
        matches!(err, PlantError::LengthMismatch { got: 3, .. }),
        "{err}"
    );
}

#[test]
fn sensors_are_quantised_and_the_tension_noise_is_as_configured() {
    let model = shipped();
    let m = model.muscle_count();
    let cfg = zero_error_config();
    let mut plant = Plant::new(&model, &cfg, 8).unwrap();
    plant.settle_at(&hold_pose(&model)).unwrap();
    let (mut l, mut t) = (vec![0.0; m], vec![0.0; m]);
    let (mut sum, mut sum2, mut count) = (0.0, 0.0, 0usize);
    for _ in 0..200 {
        plant.read_sensors(&mut l, &mut t).unwrap();
        for i in 0..m {
            let lc = l[i] / cfg.sensors.length_resolution_m;
            let tc = t[i] / cfg.sensors.tension_resolution_n;
            assert!(
                (lc - lc.round()).abs() < 1e-6,
                "length {} not on the grid",
                l[i]
            );
            assert!(
                (tc - tc.round()).abs() < 1e-6,
                "tension {} not on the grid",
                t[i]
            );
            assert!((l[i] - plant.wire_length()[i]).abs() <= 0.5e-5 + 1e-12);
            let d = t[i] - plant.true_tension()[i];
            sum += d;
            sum2 += d * d;
            count += 1;
        }
    }
    let mean = sum / count as f64;
    let std = (sum2 / count as f64 - mean * mean).sqrt();
    assert!(mean.abs() < 0.05, "noise mean {mean} N");
    assert!((std - 0.3).abs() < 0.03, "noise std {std} N");
    let mut short = vec![0.0; m - 1];
    assert!(plant.read_sensors(&mut short, &mut t).is_err());
}

#[test]
fn config_rejects_bad_values_and_unknown_fields_by_name() {
    let model = shipped();
    let mut cfg = PlantConfig::default();
    assert!(cfg.validate().is_ok());
    cfg.substeps = 0;
    let e = Plant::new(&model, &cfg, 1).unwrap_err().to_string();
    assert!(e.contains("plant.substeps"), "{e}");
    let mut cfg = PlantConfig::default();
    cfg.errors.via_point_min_m = 0.01;
    assert!(
        cfg.validate()
            .unwrap_err()
            .to_string()
            .contains("via_point_min_m")
    );
    let mut cfg = PlantConfig::default();
    cfg.elastic.k1_n_per_m = f64::NAN;
    assert!(
        cfg.validate()
            .unwrap_err()
            .to_string()
            .contains("k1_n_per_m")
    );
    let mut cfg = PlantConfig::default();
    cfg.motor.tension_gain_m_per_s_n = 1.0;
    assert!(
        cfg.validate()
            .unwrap_err()
            .to_string()
            .contains("tension loop too fast")
    );
    let parsed: PlantConfig =
        serde_json::from_str(r#"{"substeps": 20, "errors": {"seed": 9}}"#).unwrap();
    assert_eq!(parsed.substeps, 20);
    assert_eq!(parsed.errors.seed, 9);
    assert_eq!(parsed.errors.via_point_max_m, 0.008);
    let bad = serde_json::from_str::<PlantConfig>(r#"{"elastic": {"k3": 1.0}}"#);
    assert!(bad.unwrap_err().to_string().contains("k3"));
    let bad_pose = vec![5.0; model.dof()];
    let mut plant = Plant::new(&model, &PlantConfig::default(), 1).unwrap();
    let e = plant.settle_at(&bad_pose).unwrap_err().to_string();
    assert!(e.contains("sc_elevation"), "{e}");
}

// ---------------------------------------------------------------- determinism

fn run_closed_loop(model: &Robot, seed: u64, seconds: usize) -> (u64, Plant, f64) {
    let mut plant = Plant::new(model, &PlantConfig::default(), seed).unwrap();
    let q0 = hold_pose(model);
    plant.settle_at(&q0).unwrap();
    let mut ctl = Eq2::new(model);
    let mut kin = Kinematics::new(model);
    let mut l_ref = vec![0.0; model.muscle_count()];
    let mut tension_sum = 0.0;
    for c in 0..seconds * 1000 {
        let mut q = q0.clone();
        q[ELBOW] += 0.4 * (c as f64 * 1e-3 * std::f64::consts::TAU).sin();
        kin.update(model, &q);
        kin.muscle_lengths(model, &mut l_ref);
        ctl.cycle(&mut plant, &l_ref);
        tension_sum += ctl.tension.iter().sum::<f64>();
    }
    (plant.state_hash(), plant, tension_sum)
}

#[test]
fn same_seed_same_state_bit_for_bit_other_seed_differs() {
    let model = shipped();
    let (ha, a, sa) = run_closed_loop(&model, 42, 10);
    let (hb, b, sb) = run_closed_loop(&model, 42, 10);
    assert_eq!(ha, hb);
    assert_eq!(sa.to_bits(), sb.to_bits());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a.q()), bits(b.q()));
    assert_eq!(bits(a.true_tension()), bits(b.true_tension()));
    assert_eq!(a.time_ns(), 10_000_000_000);
    assert!(all_finite(&a));
    let (hc, _, sc) = run_closed_loop(&model, 43, 10);
    assert_ne!(ha, hc);
    assert_ne!(sa, sc, "another seed must give other tension readings");
}

// ---------------------------------------------------------------- closed loop

struct Tracking {
    /// RMS over shoulder flexion and elbow, rad.
    rms_moving: f64,
    /// RMS over all joints, rad.
    rms_all: f64,
    /// Largest shoulder-flexion or elbow error, rad.
    max_moving: f64,
    /// Peak-to-peak excursion of shoulder flexion and elbow, rad.
    excursion: [f64; 2],
    /// Per muscle: peak true tension over the motion, N.
    peak: Vec<f64>,
    /// Per muscle: peak true tension while it was an antagonist, N.
    peak_antagonist: Vec<f64>,
    /// Largest joint speed during the last second before the motion, rad/s.
    hold_speed: f64,
}

/// Eq. 2 at 1 kHz tracking `L_ref(t) = l_model(q_ref(t))`: after settling and a 1 s hold
/// at the start pose, shoulder flexion and elbow go through one 1 s raised-cosine cycle
/// of 0.6 rad each (peak 1.9 rad/s) while every other joint holds, then 0.5 s of hold.
fn track(model: &Robot, config: &PlantConfig) -> Tracking {
    let (n, m) = (model.dof(), model.muscle_count());
    let q0 = hold_pose(model);
    let q_ref = |t: f64| {
        let mut q = q0.clone();
        if (0.0..1.0).contains(&t) {
            let s = 0.5 * (1.0 - (std::f64::consts::TAU * t).cos());
            q[SHOULDER_FLEXION] += 0.6 * s;
            q[ELBOW] += 0.6 * s;
        }
        q
    };
    let mut plant = Plant::new(model, config, 3).unwrap();
    plant.settle_held(model, &q0, 3.0).unwrap();
    let mut ctl = Eq2::new(model);
    let mut kin = Kinematics::new(model);
    let (mut l_ref, mut l_prev) = (vec![0.0; m], vec![0.0; m]);
    kin.update(model, &q0);
    kin.muscle_lengths(model, &mut l_ref);
    let mut roles = vec![Role::Agonist; m];
    let (pre, motion) = (1000usize, 1500usize);
    let mut out = Tracking {
        rms_moving: 0.0,
        rms_all: 0.0,
        max_moving: 0.0,
        excursion: [0.0; 2],
        peak: vec![0.0; m],
        peak_antagonist: vec![0.0; m],
        hold_speed: 0.0,
    };
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for c in 0..pre + motion {
        let t = (c as f64 - pre as f64) * 1e-3;
        l_prev.copy_from_slice(&l_ref);
        kin.update(model, &q_ref(t));
        kin.muscle_lengths(model, &mut l_ref);
        classify(&l_prev, &l_ref, 1e-3, DEFAULT_DEAD_BAND_M_PER_S, &mut roles).unwrap();
        ctl.cycle(&mut plant, &l_ref);
        if c < pre {
            out.hold_speed = plant
                .qd()
                .iter()
                .fold(out.hold_speed, |a, v| a.max(v.abs()));
            continue;
        }
        // The plant is now 1 ms further on: compare with the reference of that instant.
        let want = q_ref(t + 1e-3);
        for (j, (q, w)) in plant.q().iter().zip(&want).enumerate() {
            let e = q - w;
            out.rms_all += e * e;
            if j == SHOULDER_FLEXION || j == ELBOW {
                out.rms_moving += e * e;
                out.max_moving = out.max_moving.max(e.abs());
            }
        }
        for (k, j) in [SHOULDER_FLEXION, ELBOW].into_iter().enumerate() {
            lo[k] = lo[k].min(plant.q()[j]);
            hi[k] = hi[k].max(plant.q()[j]);
        }
        for (i, (&tt, role)) in plant.true_tension().iter().zip(&roles).enumerate() {
            out.peak[i] = out.peak[i].max(tt);
            if role.is_antagonist() {
                out.peak_antagonist[i] = out.peak_antagonist[i].max(tt);
            }
        }
        assert!(all_finite(&plant));
    }
    out.rms_moving = (out.rms_moving / (2 * motion) as f64).sqrt();
    out.rms_all = (out.rms_all / (n * motion) as f64).sqrt();
    out.excursion = [hi[0] - lo[0], hi[1] - lo[1]];
    out
}

#[test]
fn eq2_tracks_with_a_perfect_model_and_path_errors_make_internal_force() {
    let model = shipped();
    let exact = track(&model, &zero_error_config());
    let wrong = track(&model, &PlantConfig::default());
    let peak_ant = |t: &Tracking| t.peak_antagonist.iter().fold(0.0f64, |a, v| a.max(*v));
    let (rise, worst) = exact
        .peak
        .iter()
        .zip(&wrong.peak)
        .enumerate()
        .map(|(i, (a, b))| (b - a, i))
        .fold(
            (f64::NEG_INFINITY, 0),
            |acc, x| if x.0 > acc.0 { x } else { acc },
        );
    for (name, t) in [("zero error", &exact), ("default error", &wrong)] {
        println!(
            "{name}: rms(sf, elbow) {:.4} rad, max {:.4} rad, rms(all) {:.4} rad, \
             excursion {:.3}/{:.3} rad, hold speed {:.4} rad/s, peak antagonist {:.1} N",
            t.rms_moving,
            t.max_moving,
            t.rms_all,
            t.excursion[0],
            t.excursion[1],
            t.hold_speed,
            peak_ant(t)
        );
    }
    println!(
        "largest peak-tension rise from the path errors: {rise:.1} N ({}: {:.1} -> {:.1} N)",
        model.muscles[worst].name, exact.peak[worst], wrong.peak[worst]
    );
    // With a perfect model the arm settles, follows the motion through most of its range,
    // and stays within Eq. 2's gravity sag and lag of the reference (measured: rms 0.076
    // rad over the two moving joints, at most 0.235 rad while they move fastest, 0.037
    // rad over all joints; before the arm was stiffened 0.095, 0.237 and 0.129 rad).
    assert!(exact.hold_speed < 0.05, "hold speed {}", exact.hold_speed);
    for (k, e) in exact.excursion.iter().enumerate() {
        assert!(*e > 0.5 && *e < 0.8, "joint {k} moved {e} rad of 0.6");
    }
    assert!(exact.rms_moving < 0.09, "rms {}", exact.rms_moving);
    assert!(exact.max_moving < 0.27, "max {}", exact.max_moving);
    assert!(
        exact.rms_all < 0.045,
        "rms over all joints {}",
        exact.rms_all
    );
    // With the default path errors the joints are clearly further off, and some muscle
    // pulls more than 1 kgf harder than with the perfect model.
    assert!(
        wrong.rms_all > 1.3 * exact.rms_all,
        "rms {} vs {}",
        wrong.rms_all,
        exact.rms_all
    );
    assert!(rise > KGF_N, "largest tension rise {rise} N");
}

/// `cargo test --release -p myoflow-fakehw --test plant -- --ignored --nocapture step_time`
#[test]
#[ignore = "timing report, not a check"]
fn step_time() {
    let model = shipped();
    let mut plant = Plant::new(&model, &PlantConfig::default(), 1).unwrap();
    plant.settle_at(&hold_pose(&model)).unwrap();
    let mut ctl = Eq2::new(&model);
    let mut kin = Kinematics::new(&model);
    let mut l_ref = vec![0.0; model.muscle_count()];
    kin.update(&model, &hold_pose(&model));
    kin.muscle_lengths(&model, &mut l_ref);
    let steps = 10_000u32;
    let start = std::time::Instant::now();
    for _ in 0..steps {
        ctl.cycle(&mut plant, &l_ref);
    }
    let per = start.elapsed() / steps;
    println!(
        "Plant::step with {} substeps plus Eq. 2: {per:?} per 1 ms control period",
        plant.config().substeps
    );
}
