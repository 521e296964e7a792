//! Inverse kinematics of the racket face, for planning motions offline on the model.
//!
//! Damped least squares on the face centre position and, with a weight, the face normal
//! direction; joints stay within their limits. This is how the shipped swing was planned
//! "on the kinematic model alone", and how a user plans a new one for another shuttle.

use crate::kinematics::Kinematics;
use crate::robot::Robot;
use glam::DVec3;
use nalgebra::{DMatrix, DVector};

/// What to reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceTarget {
    /// Face centre in the base frame, m.
    pub center: DVec3,
    /// Desired face normal (unit) in the base frame, and its weight relative to position
    /// (m per unit of normal error); 0 ignores the orientation.
    pub normal: DVec3,
    pub normal_weight: f64,
}

/// Result of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint angles, rad.
    pub q: Vec<f64>,
    /// Remaining face centre error, m.
    pub position_error_m: f64,
    /// Angle between the face normal and the target normal, rad.
    pub normal_error_rad: f64,
}

/// Solves from `q_start` (rad) with at most `iterations` damped Gauss–Newton steps;
/// `damping` (m²/rad²) trades convergence speed for staying near `q_start`.
pub fn solve_face(
    robot: &Robot,
    target: &FaceTarget,
    q_start: &[f64],
    iterations: usize,
    damping: f64,
) -> IkSolution {
    let n = robot.dof();
    let mut q: Vec<f64> = q_start.to_vec();
    q.resize(n, 0.0);
    let mut kin = Kinematics::new(robot);
    let mut jp = DMatrix::zeros(3, n);
    let w = target.normal_weight;
    let goal_n = target.normal.normalize_or_zero();
    for _ in 0..iterations {
        kin.update(robot, &q);
        kin.racket_jacobian(robot, &mut jp);
        let (rot, p) = kin.racket_face_frame(robot);
        let normal = rot.col(2);
        let mut a = DMatrix::zeros(6, n);
        let mut e = DVector::zeros(6);
        let dp = target.center - p;
        let dn = (goal_n - normal) * w;
        for r in 0..3 {
            e[r] = dp[r];
            e[3 + r] = dn[r];
        }
        let mask = robot.links[robot.racket.link].ancestor_joints;
        for j in 0..n {
            for r in 0..3 {
                a[(r, j)] = jp[(r, j)];
            }
            if mask & (1 << j) != 0 {
                let dnj = kin.joint_axis(j).cross(normal) * w;
                for r in 0..3 {
                    a[(3 + r, j)] = dnj[r];
                }
            }
        }
        let lhs = a.transpose() * &a + DMatrix::identity(n, n) * damping;
        let rhs = a.transpose() * e;
        let Some(step) = lhs.cholesky().map(|c| c.solve(&rhs)) else {
            break;
        };
        for (j, qj) in q.iter_mut().enumerate() {
            *qj = robot.joints[j].clamp(*qj + step[j]);
        }
    }
    kin.update(robot, &q);
    let (rot, p) = kin.racket_face_frame(robot);
    IkSolution {
        position_error_m: (p - target.center).length(),
        normal_error_rad: rot.col(2).dot(goal_n).clamp(-1.0, 1.0).acos(),
        q,
    }
}
