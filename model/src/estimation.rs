//! Joint-angle estimation from measured muscle lengths.
//!
//! Kengoro has no joint sensors, so θ̂ comes from the muscles: weighted Gauss–Newton on
//! `min_θ Σ_i w_i (L_i - l_i(θ))² + λ |θ - θ_prev|²`, where slack muscles (tension at or
//! below a threshold) get w_i = 0 because a slack wire's length says nothing about the
//! pose, and the small λ term keeps the problem well posed when many muscles are slack.
//! It is warm started from the previous estimate and runs a bounded number of iterations,
//! so its cost per control cycle is fixed. Because it uses the kinematic model, it inherits
//! the model's tendon-path errors — which is why the agonist modifier needs vision.

use crate::kinematics::Kinematics;
use crate::robot::Robot;
use nalgebra::DMatrix;
use serde::Deserialize;

/// Tuning of the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorParams {
    /// Most Gauss–Newton iterations per call.
    pub max_iterations: u32,
    /// Stop when no joint moves more than this in an iteration, rad.
    pub tolerance_rad: f64,
    /// Weight λ of the pull towards the previous estimate, m²/rad².
    pub prior_weight: f64,
    /// Levenberg–Marquardt damping added to the normal matrix for the step only (it does
    /// not move the minimum), m²/rad².
    pub step_damping: f64,
    /// Muscles at or below this measured tension count as slack (weight 0), N.
    pub slack_tension_n: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            max_iterations: 3,
            tolerance_rad: 1e-9,
            prior_weight: 1e-8,
            step_damping: 1e-6,
            slack_tension_n: 1.0,
        }
    }
}

/// What one estimation did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateReport {
    /// Iterations run.
    pub iterations: u32,
    /// Muscles that were not slack and so informed the estimate.
    pub used_muscles: usize,
    /// Root-mean-square length residual over the used muscles after the last step, m.
    pub residual_rms_m: f64,
    /// Whether the last step was below the tolerance.
    pub converged: bool,
}

/// Preallocated estimator for one robot.
#[derive(Debug, Clone)]
pub struct JointEstimator {
    params: EstimatorParams,
    kin: Kinematics,
    g: DMatrix<f64>,
    lengths: Vec<f64>,
    weights: Vec<f64>,
    normal: Vec<f64>,
    rhs: Vec<f64>,
    prev: Vec<f64>,
}

impl JointEstimator {
    pub fn new(robot: &Robot, params: EstimatorParams) -> Self {
        let (m, n) = (robot.muscle_count(), robot.dof());
        Self {
            params,
            kin: Kinematics::new(robot),
            g: DMatrix::zeros(m, n),
            lengths: vec![0.0; m],
            weights: vec![0.0; m],
            normal: vec![0.0; n * n],
            rhs: vec![0.0; n],
            prev: vec![0.0; n],
        }
    }

    pub fn params(&self) -> &EstimatorParams {
        &self.params
    }

    /// Refines `theta` (rad, in: the previous estimate, out: the new one) from measured
    /// muscle lengths (m) and, when given, tensions (N) for the slack test. Does not
    /// allocate. Slices shorter than the robot's muscle count leave the missing muscles
    /// unused.
    pub fn estimate(
        &mut self,
        robot: &Robot,
        measured_lengths: &[f64],
        tensions: Option<&[f64]>,
        theta: &mut [f64],
    ) -> EstimateReport {
        let (m, n) = (robot.muscle_count(), robot.dof().min(theta.len()));
        let p = self.params;
        for (i, w) in self.weights.iter_mut().enumerate() {
            let slack = tensions
                .and_then(|t| t.get(i))
                .is_some_and(|&t| t <= p.slack_tension_n);
            let present = measured_lengths.get(i).is_some_and(|l| l.is_finite());
            *w = if present && !slack { 1.0 } else { 0.0 };
        }
        let used = self.weights.iter().filter(|&&w| w > 0.0).count();
        self.prev[..n].copy_from_slice(&theta[..n]);
        let mut report = EstimateReport {
            iterations: 0,
            used_muscles: used,
            residual_rms_m: f64::NAN,
            converged: false,
        };
        for _ in 0..p.max_iterations {
            self.kin.update(robot, theta);
            self.kin.muscle_lengths(robot, &mut self.lengths);
            self.kin.muscle_jacobian(robot, &mut self.g);
            self.normal.fill(0.0);
            for (r, rhs) in self.rhs.iter_mut().enumerate().take(n) {
                *rhs = p.prior_weight * (self.prev[r] - theta[r]);
                self.normal[r * n + r] = p.prior_weight + p.step_damping;
            }
            for (i, &w) in self.weights.iter().enumerate().take(m) {
                if w == 0.0 {
                    continue;
                }
                let res = measured_lengths[i] - self.lengths[i];
                for r in 0..n {
                    let gr = self.g[(i, r)];
                    if gr == 0.0 {
                        continue;
                    }
                    self.rhs[r] += w * gr * res;
                    for c in 0..n {
                        self.normal[r * n + c] += w * gr * self.g[(i, c)];
                    }
                }
            }
            if !cholesky_solve(&mut self.normal, &mut self.rhs, n) {
                break;
            }
            let mut step_max = 0.0f64;
            for (j, t) in theta.iter_mut().enumerate().take(n) {
                let next = robot.joints[j].clamp(*t + self.rhs[j]);
                step_max = step_max.max((next - *t).abs());
                *t = next;
            }
            report.iterations += 1;
            if step_max < p.tolerance_rad {
                report.converged = true;
                break;
            }
        }
        self.kin.update(robot, theta);
        self.kin.muscle_lengths(robot, &mut self.lengths);
        let sum: f64 = (0..m)
            .filter(|&i| self.weights[i] > 0.0)
            .map(|i| (measured_lengths[i] - self.lengths[i]).powi(2))
            .sum();
        report.residual_rms_m = if used > 0 {
            (sum / used as f64).sqrt()
        } else {
            0.0
        };
        report
    }
}

/// Solves `a x = b` in place (`b` becomes x) for a symmetric positive-definite n x n `a`
/// (row-major, overwritten by its Cholesky factor). False when `a` is not positive definite.
pub(crate) fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::cholesky_solve;

    #[test]
    fn cholesky_solves_a_spd_system() {
        // [[4,2],[2,3]] x = [2,1] -> x = [0.5, 0]
        let mut a = [4.0, 2.0, 2.0, 3.0];
        let mut b = [2.0, 1.0];
        assert!(cholesky_solve(&mut a, &mut b, 2));
        assert!((b[0] - 0.5).abs() < 1e-12 && b[1].abs() < 1e-12);
        let mut not_pd = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut not_pd, &mut [0.0, 0.0], 2));
    }
}
