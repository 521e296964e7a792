//! The shipped robot's geometry, the closed-form Jacobians and the joint estimator.

mod common;

use common::{random_pose, rng, shipped};
use myoflow_model::kinematics::{moment_arm_spread, spanned_joints};
use myoflow_model::{EstimatorParams, JointEstimator, Kinematics, Robot};
use nalgebra::DMatrix;
use rand::RngExt;

fn lengths(robot: &Robot, q: &[f64]) -> Vec<f64> {
    let mut k = Kinematics::new(robot);
    k.update(robot, q);
    let mut l = vec![0.0; robot.muscle_count()];
    k.muscle_lengths(robot, &mut l);
    l
}

fn racket(robot: &Robot, q: &[f64]) -> [f64; 3] {
    let mut k = Kinematics::new(robot);
    k.update(robot, q);
    k.racket_face_center(robot).to_array()
}

fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn shipped_robot_has_the_required_structure() {
    let r = shipped();
    assert_eq!(r.dof(), 13);
    assert!(r.muscle_count() >= 24);
    let mut k = Kinematics::new(&r);
    let mut g = DMatrix::zeros(0, 0);
    k.update(&r, &[0.0; 13]);
    k.muscle_jacobian(&r, &mut g);
    // Every DOF has muscles pulling each way (moment arm > 10 mm on both sides).
    for j in 0..r.dof() {
        let col = g.column(j);
        assert!(
            col.max() > 0.01 && col.min() < -0.01,
            "joint {}",
            r.joints[j].name
        );
    }
    let multi = (0..r.muscle_count())
        .filter(|&i| {
            // joints whose children the path spans
            g.row(i).iter().filter(|v| v.abs() > 0.005).count() >= 2 && r.muscles[i].path.len() >= 3
        })
        .count();
    assert!(multi >= 2, "only {multi} bi-articular muscles");
    assert!(g.amax() < 0.05, "a moment arm exceeds 50 mm");
    // Kengoro's shoulder is at 1.31 m, the hand ends 0.27 + 0.292 + 0.161 m below it.
    let shoulder = k.joint_origin(r.joint_index("shoulder_flexion").unwrap());
    assert!((shoulder.z - 1.31).abs() < 1e-9);
}

#[test]
fn muscle_jacobian_matches_finite_differences() {
    let r = shipped();
    let mut rng = rng(1);
    let mut k = Kinematics::new(&r);
    let mut g = DMatrix::zeros(0, 0);
    let h = 1e-6;
    for _ in 0..100 {
        let q = random_pose(&r, &mut rng);
        k.update(&r, &q);
        k.muscle_jacobian(&r, &mut g);
        let mut fd = DMatrix::zeros(r.muscle_count(), r.dof());
        for j in 0..r.dof() {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += h;
            qm[j] -= h;
            let (lp, lm) = (lengths(&r, &qp), lengths(&r, &qm));
            for i in 0..r.muscle_count() {
                fd[(i, j)] = (lp[i] - lm[i]) / (2.0 * h);
            }
        }
        let e = rel_err(&g, &fd);
        assert!(e < 1e-6, "relative error {e} at {q:?}");
    }
}

#[test]
fn moment_arm_spread_is_the_squared_hessian_of_the_tensions_path_length() {
    // For tensions d, d^T S d = sum_j |dG/dq_j^T d|^2, and dG/dq_j^T d is the j-th column of
    // the Hessian of f(q) = d . l(q): checked against second differences of the lengths.
    let r = shipped();
    let (m, n) = (r.muscle_count(), r.dof());
    let mut rng = rng(2);
    let mut k = Kinematics::new(&r);
    let mut work = [DMatrix::zeros(m, n), DMatrix::zeros(m, n)];
    let mut spread = vec![0.0; m * m];
    let spans: Vec<u32> = (0..m).map(|i| spanned_joints(&r, i)).collect();
    let h = 1e-4;
    for _ in 0..4 {
        let mut q = random_pose(&r, &mut rng);
        let q0 = q.clone();
        moment_arm_spread(&r, &spans, &mut k, &mut q, &mut work, &mut spread);
        assert_eq!(q, q0, "the pose is given back");
        let d: Vec<f64> = (0..m).map(|_| rng.random_range(-50.0..50.0)).collect();
        let f = |q: &[f64]| -> f64 { lengths(&r, q).iter().zip(&d).map(|(l, t)| l * t).sum() };
        let mut hessian_sq = 0.0;
        for j in 0..n {
            for kk in 0..n {
                let at = |sj: f64, sk: f64| {
                    let mut p = q.clone();
                    p[j] += sj * h;
                    p[kk] += sk * h;
                    f(&p)
                };
                let hjk =
                    (at(1.0, 1.0) - at(1.0, -1.0) - at(-1.0, 1.0) + at(-1.0, -1.0)) / (4.0 * h * h);
                hessian_sq += hjk * hjk;
            }
        }
        let quad: f64 = (0..m)
            .map(|a| (0..m).map(|b| d[a] * spread[a * m + b] * d[b]).sum::<f64>())
            .sum();
        assert!(
            (quad - hessian_sq).abs() < 1e-4 * hessian_sq,
            "d^T S d {quad} against the Hessian's {hessian_sq} at {q:?}"
        );
        for a in 0..m {
            for b in 0..m {
                assert_eq!(spread[a * m + b], spread[b * m + a], "symmetric");
            }
        }
    }
}

#[test]
fn racket_jacobian_matches_finite_differences() {
    let r = shipped();
    let mut rng = rng(2);
    let mut k = Kinematics::new(&r);
    let mut jac = DMatrix::zeros(0, 0);
    let h = 1e-6;
    for _ in 0..100 {
        let q = random_pose(&r, &mut rng);
        k.update(&r, &q);
        k.racket_jacobian(&r, &mut jac);
        let mut fd = DMatrix::zeros(3, r.dof());
        for j in 0..r.dof() {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += h;
            qm[j] -= h;
            let (pp, pm) = (racket(&r, &qp), racket(&r, &qm));
            for a in 0..3 {
                fd[(a, j)] = (pp[a] - pm[a]) / (2.0 * h);
            }
        }
        let e = rel_err(&jac, &fd);
        assert!(e < 1e-6, "relative error {e} at {q:?}");
    }
}

fn perturbed_start(r: &Robot, q: &[f64], rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
    q.iter()
        .zip(&r.joints)
        .map(|(&v, j)| j.clamp(v + rng.random_range(-0.05..0.05)))
        .collect()
}

#[test]
fn estimator_recovers_the_pose_from_noise_free_lengths() {
    let r = shipped();
    let mut rng = rng(3);
    let params = EstimatorParams {
        max_iterations: 50,
        prior_weight: 0.0,
        ..EstimatorParams::default()
    };
    let mut est = JointEstimator::new(&r, params);
    for _ in 0..30 {
        let q = random_pose(&r, &mut rng);
        let l = lengths(&r, &q);
        let mut theta = perturbed_start(&r, &q, &mut rng);
        let rep = est.estimate(&r, &l, None, &mut theta);
        let err = q
            .iter()
            .zip(&theta)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-6, "error {err} rad after {rep:?}");
    }
}

#[test]
fn estimator_stays_within_a_hundredth_of_a_radian_with_length_noise() {
    let r = shipped();
    let mut rng = rng(4);
    let params = EstimatorParams {
        max_iterations: 20,
        ..EstimatorParams::default()
    };
    let mut est = JointEstimator::new(&r, params);
    for _ in 0..30 {
        let q = random_pose(&r, &mut rng);
        // 0.1 mm standard deviation (Box-Muller), as a tension-sensing encoder would give
        let l: Vec<f64> = lengths(&r, &q)
            .into_iter()
            .map(|v| {
                let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
                v + 1e-4 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect();
        let mut theta = perturbed_start(&r, &q, &mut rng);
        est.estimate(&r, &l, None, &mut theta);
        let err = q
            .iter()
            .zip(&theta)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let worst = q
            .iter()
            .zip(&theta)
            .enumerate()
            .max_by(|a, b| (a.1.0 - a.1.1).abs().total_cmp(&(b.1.0 - b.1.1).abs()))
            .map(|x| x.0);
        assert!(err < 0.01, "error {err} rad at joint {worst:?} pose {q:?}");
    }
}

#[test]
fn slack_muscles_do_not_inform_the_estimate() {
    let r = shipped();
    let mut rng = rng(5);
    let q = random_pose(&r, &mut rng);
    let mut l = lengths(&r, &q);
    let mut t = vec![20.0; r.muscle_count()];
    // A slack wire is longer than its path: its length is no evidence of the pose.
    let biceps = r.muscle_index("biceps").unwrap();
    l[biceps] += 0.02;
    t[biceps] = 0.0;
    let mut est = JointEstimator::new(
        &r,
        EstimatorParams {
            max_iterations: 50,
            prior_weight: 0.0,
            ..EstimatorParams::default()
        },
    );
    let mut theta = perturbed_start(&r, &q, &mut rng);
    let rep = est.estimate(&r, &l, Some(&t), &mut theta);
    assert_eq!(rep.used_muscles, r.muscle_count() - 1);
    let err = q
        .iter()
        .zip(&theta)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-6, "error {err} rad");
    // Counting it would pull the estimate off.
    let mut theta2 = perturbed_start(&r, &q, &mut rng);
    est.estimate(&r, &l, None, &mut theta2);
    let err2 = q
        .iter()
        .zip(&theta2)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        err2 > 1e-3,
        "a 2 cm slack wire should have biased the estimate ({err2})"
    );
}

#[test]
fn marker_corners_are_a_square_of_the_marker_size() {
    let r = shipped();
    let mut k = Kinematics::new(&r);
    k.update(&r, &random_pose(&r, &mut rng(6)));
    let c = k.marker_corners(&r);
    let s = r.racket.marker.size;
    for i in 0..4 {
        assert!(((c[(i + 1) % 4] - c[i]).length() - s).abs() < 1e-12);
    }
    assert!(((c[2] - c[0]).length() - s * 2f64.sqrt()).abs() < 1e-12);
    // OpenCV's corner order turns clockwise seen from the front (against the normal).
    let (rot, _) = k.racket_face_frame(&r);
    let n = k.link_rotation(r.racket.link) * r.racket.marker.normal;
    assert!((c[1] - c[0]).cross(c[2] - c[1]).dot(n) < 0.0);
    assert!((rot.col(2).length() - 1.0).abs() < 1e-12);
}
