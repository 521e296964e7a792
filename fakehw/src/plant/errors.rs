//! The true robot: the model with its tendon paths perturbed and its wires zeroed in a
//! slightly wrong pose.
//!
//! The paper's modifiers exist because the kinematic model's tendon paths are not the real
//! ones (body deformation, tendon route changes). Here every via point that is not on the
//! base link moves by a seeded random vector; joints, links and the racket stay exact, so
//! all of the plant's model error is in the tendons, as in DOMAIN.md "Why the errors
//! exist". Base-link points stay because the base is the frame everything (cameras
//! included) is measured in.
//!
//! The wire lengths are zeroed as on the real robot: in a calibration pose (the model's
//! q = 0, where the plant also starts), each encoder is set so that it reads the model's
//! length there. The arm held that pose only approximately, so each joint was off by a
//! seeded angle, and each wire keeps a small zero error of its own. A wire's constant
//! offset (added to the true path, so that `l_true(q) + offset - L` is the elastic unit's
//! stretch with L the encoder reading) is therefore `l_model(q_cal) - l_true(q_cal + dq) + e`:
//! at the calibration pose the via-point errors cancel, and the pose error shifts all the
//! wires across a joint alike, which moves the arm instead of tensing it.

use glam::DVec3;
use myoflow_model::{Kinematics, Robot};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::PlantError;
use super::config::PathErrorConfig;

/// What was changed to turn the model into the true robot.
#[derive(Debug, Clone, PartialEq)]
pub struct PathErrors {
    /// Per muscle, per via point: true minus model position, in that point's link frame, m.
    /// Zero for base-link points.
    pub via_point_offsets_m: Vec<Vec<DVec3>>,
    /// Per joint: the true pose minus the model's q = 0 when the wires were zeroed, rad.
    pub calibration_pose_error_rad: Vec<f64>,
    /// Per muscle: true path length minus encoder reading at equal stretch, independent of
    /// the pose (the calibration's result, see the module doc), m.
    pub wire_offsets_m: Vec<f64>,
}

impl PathErrors {
    /// Draws the errors for `model` from `config` (deterministic in `config.seed`).
    ///
    /// Directions are uniform on the sphere, magnitudes uniform in [min, max]; the draw
    /// order is fixed (muscles in order, their points in order, then the wires' residual
    /// zero errors, then the joints' calibration-pose errors), so the same seed gives the
    /// same robot on every platform. Allocates kinematics caches: call it at start-up.
    pub fn draw(model: &Robot, config: &PathErrorConfig) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let (lo, hi) = (config.via_point_min_m, config.via_point_max_m);
        let via_point_offsets_m: Vec<Vec<DVec3>> = model
            .muscles
            .iter()
            .map(|m| {
                m.path
                    .iter()
                    .map(|p| {
                        // Draw for base points too, so that the other points' errors do
                        // not depend on which points happen to sit on the base.
                        let dir = unit_vector(&mut rng);
                        let mag = lo + (hi - lo) * rng.random::<f64>();
                        if p.link == 0 || hi == 0.0 {
                            DVec3::ZERO
                        } else {
                            dir * mag
                        }
                    })
                    .collect()
            })
            .collect();
        let residual = symmetric_draws(&mut rng, model.muscle_count(), config.wire_offset_max_m);
        let calibration_pose_error_rad =
            symmetric_draws(&mut rng, model.dof(), config.calibration_pose_error_max_rad);
        let q_cal: Vec<f64> = model.joints.iter().map(|j| j.clamp(0.0)).collect();
        let q_held: Vec<f64> = model
            .joints
            .iter()
            .zip(q_cal.iter().zip(&calibration_pose_error_rad))
            .map(|(j, (q, d))| j.clamp(q + d))
            .collect();
        let truth = perturbed(model, &via_point_offsets_m);
        let mut km = Kinematics::new(model);
        let mut kt = Kinematics::new(&truth);
        km.update(model, &q_cal);
        kt.update(&truth, &q_held);
        let wire_offsets_m = residual
            .iter()
            .enumerate()
            .map(|(i, e)| km.muscle_length(model, i) - kt.muscle_length(&truth, i) + e)
            .collect();
        Self {
            via_point_offsets_m,
            calibration_pose_error_rad,
            wire_offsets_m,
        }
    }

    /// No error: the true robot equals the model.
    pub fn zero(model: &Robot) -> Self {
        Self {
            via_point_offsets_m: model
                .muscles
                .iter()
                .map(|m| vec![DVec3::ZERO; m.path.len()])
                .collect(),
            calibration_pose_error_rad: vec![0.0; model.dof()],
            wire_offsets_m: vec![0.0; model.muscle_count()],
        }
    }
}

/// `n` draws uniform in +-`max` (exactly 0 when `max` is 0, so "no error" is exact).
fn symmetric_draws(rng: &mut ChaCha8Rng, n: usize, max: f64) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let u: f64 = rng.random();
            if max == 0.0 {
                0.0
            } else {
                max * (2.0 * u - 1.0)
            }
        })
        .collect()
}

/// `model` with its via points moved by `offsets` (shapes already checked or drawn so).
fn perturbed(model: &Robot, offsets: &[Vec<DVec3>]) -> Robot {
    let mut robot = model.clone();
    for (m, offs) in robot.muscles.iter_mut().zip(offsets) {
        for (p, o) in m.path.iter_mut().zip(offs) {
            p.pos += *o;
        }
    }
    robot
}

/// A uniformly distributed unit vector (Marsaglia 1972), with a bounded number of draws so
/// that a pathological generator cannot hang the loop.
fn unit_vector(rng: &mut ChaCha8Rng) -> DVec3 {
    for _ in 0..64 {
        let a = 2.0 * rng.random::<f64>() - 1.0;
        let b = 2.0 * rng.random::<f64>() - 1.0;
        let s = a * a + b * b;
        if s < 1.0 && s > 1e-12 {
            let r = 2.0 * (1.0 - s).sqrt();
            return DVec3::new(a * r, b * r, 1.0 - 2.0 * s);
        }
    }
    DVec3::Z
}

/// The robot the plant simulates: the model with [`PathErrors`] applied.
#[derive(Debug, Clone)]
pub struct TrueRobot {
    robot: Robot,
    errors: PathErrors,
}

impl TrueRobot {
    /// Applies `errors` to a clone of `model`.
    pub fn new(model: &Robot, errors: PathErrors) -> Result<Self, PlantError> {
        let shape_ok = errors.via_point_offsets_m.len() == model.muscle_count()
            && errors.wire_offsets_m.len() == model.muscle_count()
            && errors.calibration_pose_error_rad.len() == model.dof()
            && errors
                .via_point_offsets_m
                .iter()
                .zip(&model.muscles)
                .all(|(o, m)| o.len() == m.path.len());
        if !shape_ok {
            return Err(PlantError::Robot {
                item: model.name.clone(),
                problem: "path errors do not match the robot's muscles and via points".into(),
            });
        }
        let robot = perturbed(model, &errors.via_point_offsets_m);
        Ok(Self { robot, errors })
    }

    /// Draws the errors from `config` and applies them.
    pub fn from_config(model: &Robot, config: &PathErrorConfig) -> Result<Self, PlantError> {
        Self::new(model, PathErrors::draw(model, config))
    }

    /// The perturbed robot (true via points; joints, links and racket as in the model).
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    pub fn errors(&self) -> &PathErrors {
        &self.errors
    }

    /// True minus model muscle length at pose `q` (rad) into `out` (m, one per muscle).
    /// Allocates two kinematics caches: for analysis and tests, not the control loop.
    pub fn length_errors(&self, model: &Robot, q: &[f64], out: &mut [f64]) {
        let mut kt = Kinematics::new(&self.robot);
        let mut km = Kinematics::new(model);
        kt.update(&self.robot, q);
        km.update(model, q);
        for (i, o) in out.iter_mut().enumerate().take(model.muscle_count()) {
            *o = kt.muscle_length(&self.robot, i) + self.errors.wire_offsets_m[i]
                - km.muscle_length(model, i);
        }
    }
}
