//! The buffers the antagonist law and the end of a motion work in, allocated with the
//! modifier, and the model posed along the plan.

use glam::DVec3;
use myoflow_model::kinematics::{moment_arms_along, spanned_joints};

use super::passes::Passes;
use myoflow_model::laws::internal::InternalForce;
use myoflow_model::laws::{
    CorrectionTrajectory, LawError, PoseHold, TorqueNeutral, moving_average,
};
use myoflow_model::{Kinematics, Motion, Robot};
use nalgebra::DMatrix;

/// What the antagonist law (per cycle, as the states come in) and the end of a motion need,
/// allocated with the modifier so that the laws run without allocating: the model at each
/// cycle's planned pose, the law rows, the internal-force law's and the pose hold's
/// workspaces, the trial's references (for the slack) and the racket's errors.
#[derive(Debug, Clone)]
pub(super) struct TrialEndWork {
    pub(super) robot: Robot,
    pub(super) kin: Kinematics,
    /// Planned joint angles, rad, cycle-major (`cycle * joints + j`).
    pub(super) q_plan: Vec<f64>,
    /// Each muscle's Eq. (2) gain k, N/m.
    pub(super) stiffness_n_per_m: Vec<f64>,
    /// The model's moment arms at each cycle's planned pose, m/rad (muscles x joints), posed
    /// once at start-up ([`myoflow_model::kinematics::moment_arms_along`]): the law rows at
    /// 1 kHz and the end of each motion read them without posing the model again.
    pub(super) g_plan: Vec<DMatrix<f64>>,
    /// How the moment arms change with the pose at one cycle's planned pose, m^2/rad^2,
    /// muscles x muscles ([`myoflow_model::kinematics::moment_arm_spread`]), posed per law
    /// row: empty unless the internal-force law guards against the arm being off its plan.
    pub(super) spread_m2: Vec<f64>,
    /// The joints each muscle spans, bit masks, for the spread.
    pub(super) spans: Vec<u32>,
    /// The spread's two muscles x joints workspaces.
    pub(super) spread_work: [DMatrix<f64>; 2],
    pub(super) solver: PoseHold,
    /// The internal-force law's torque-neutral compensation's workspace.
    pub(super) neutral: TorqueNeutral,
    /// The internal-force law's stages after its rows, run as the rows come.
    pub(super) passes: Passes,
    /// The pose hold's compensation per cycle (role-gated law), m, cycle-major.
    pub(super) raw_m: Vec<f64>,
    /// Its moving average, or the rows a torque-neutral pass's moving average is adding
    /// (internal-force law, [`Passes`]), m, cycle-major.
    pub(super) smooth_m: Vec<f64>,
    /// The recorded cycle each cycle's tensions come from (missing ones take the last).
    pub(super) source: Vec<usize>,
    /// Each cycle's antagonist mask (its source's), for the role edges and the
    /// torque-neutral compensation's near-antagonists.
    pub(super) masks: Vec<u32>,
    /// The antagonist law's row per cycle (Eq. (1), or the internal-force law's
    /// corrections), m, cycle-major: computed as the states come in
    /// ([`Frontier`](crate::frontier::Frontier)).
    pub(super) rows_m: Vec<f64>,
    /// Per cycle: whether its row knew the reference (the internal-force law's slack).
    pub(super) referenced: Vec<bool>,
    /// The racket's model error per observation, (s from the hit, m), for the fit;
    /// room for every observation the vision ring holds.
    pub(super) racket_errors: Vec<(f64, DVec3)>,
    /// A pose, rad (joints).
    pub(super) q: Vec<f64>,
    /// The tension the plan needs per cycle, N, cycle-major; empty without
    /// the role-gated law's `need_threshold` ([`myoflow_model::dynamics::needed_tensions_along`]).
    pub(super) need_n: Vec<f64>,
    /// One cycle's tensions less what the plan needs above T_threshold, N: what Eq. (1)
    /// sees with the role-gated law's `need_threshold`.
    pub(super) above_need_n: Vec<f64>,
    /// The internal-force law's workspace ([`myoflow_model::laws::internal`]).
    pub(super) internal: InternalForce,
    /// Each muscle's offset tension, N.
    pub(super) t_offset_n: Vec<f64>,
    /// One cycle's signed Eq. (2) spring, `T_offset + k (L - L_ref)`, N.
    pub(super) spring_n: Vec<f64>,
    /// The references of the trial being recorded, by their cycle.
    pub(super) refs: RefLog,
}

/// The converter's references of one trial, m, cycle-major, filed by their cycle: with the
/// measured wire lengths they give each muscle's slack (Eq. (2)'s spring with its sign).
#[derive(Debug, Clone)]
pub(super) struct RefLog {
    pub(super) trial: u32,
    pub(super) length_ref_m: Vec<f64>,
    pub(super) have: Vec<bool>,
}

impl TrialEndWork {
    pub(super) fn new(
        robot: &Robot,
        motion: &Motion,
        cycles: usize,
        period_ns: u64,
        vision_capacity: usize,
        passes: Passes,
    ) -> Self {
        let (m, n) = (robot.muscle_count(), robot.dof());
        let mut q_plan = vec![0.0; cycles * n];
        for (c, q) in q_plan.chunks_exact_mut(n.max(1)).enumerate() {
            motion.sample((c as u64 * period_ns) as f64 / 1e9, q);
        }
        Self {
            robot: robot.clone(),
            kin: Kinematics::new(robot),
            q_plan,
            stiffness_n_per_m: robot.muscles.iter().map(|mu| mu.k).collect(),
            g_plan: moment_arms_along(robot, motion, cycles, period_ns),
            spread_m2: Vec::new(),
            spans: (0..m).map(|i| spanned_joints(robot, i)).collect(),
            spread_work: [DMatrix::zeros(m, n), DMatrix::zeros(m, n)],
            solver: PoseHold::new(m, n),
            neutral: TorqueNeutral::new(m, n),
            passes,
            raw_m: vec![0.0; cycles * m],
            smooth_m: vec![0.0; cycles * m],
            source: vec![0; cycles],
            masks: vec![0; cycles],
            rows_m: vec![0.0; cycles * m],
            referenced: vec![false; cycles],
            racket_errors: Vec::with_capacity(vision_capacity),
            q: vec![0.0; n],
            need_n: Vec::new(),
            above_need_n: vec![0.0; m],
            internal: InternalForce::new(m, n),
            t_offset_n: robot.muscles.iter().map(|mu| mu.t_offset).collect(),
            spring_n: vec![0.0; m],
            refs: RefLog {
                trial: 0,
                length_ref_m: vec![0.0; cycles * m],
                have: vec![false; cycles],
            },
        }
    }

    /// Eq. (2)'s spring with its sign kept at recorded cycle `source` of `trial`,
    /// `T_offset + k (L - L_ref)`, N, into `spring_n`, from the recorded wire lengths
    /// `lengths_m` (m, cycle-major) and the trial's references; false, and `spring_n` left
    /// as it was, where that cycle's reference is not known.
    pub(super) fn spring_at(&mut self, trial: u32, source: usize, lengths_m: &[f64]) -> bool {
        if !(self.refs.trial == trial && self.refs.have[source]) {
            return false;
        }
        let m = self.spring_n.len();
        let lengths = &lengths_m[source * m..(source + 1) * m];
        let refs = &self.refs.length_ref_m[source * m..(source + 1) * m];
        for i in 0..m {
            self.spring_n[i] =
                self.t_offset_n[i] + self.stiffness_n_per_m[i] * (lengths[i] - refs[i]);
        }
        true
    }

    /// Adds `raw_m`, smoothed with Eq. (1)'s `window_cycles`, to `trajectory`; returns the
    /// largest value added, m.
    pub(super) fn add_smoothed_raw(
        &mut self,
        trajectory: &mut CorrectionTrajectory,
        window_cycles: usize,
    ) -> Result<f64, LawError> {
        let m = self.spring_n.len();
        moving_average(&self.raw_m, m, window_cycles, &mut self.smooth_m)?;
        let mut max = 0.0f64;
        for (d, &s) in trajectory.as_mut_slice().iter_mut().zip(&self.smooth_m) {
            *d += s;
            max = max.max(s);
        }
        Ok(max)
    }

    /// Poses the model at cycle `c` of the plan with `theta_rad` added to its first joints
    /// (the agonist correction the trial played); false past the motion.
    pub(super) fn pose_at(&mut self, c: usize, theta_rad: &[f64]) -> bool {
        let n = self.q.len();
        let Some(plan) = self.q_plan.get(c * n..(c + 1) * n) else {
            return false;
        };
        self.q.copy_from_slice(plan);
        for (q, &d) in self.q.iter_mut().zip(theta_rad) {
            *q += d;
        }
        self.kin.update(&self.robot, &self.q);
        true
    }

    /// The model's racket face centre at that pose ([`Self::pose_at`]), m; None past the
    /// motion.
    pub(super) fn racket_at(&mut self, c: usize, theta_rad: &[f64]) -> Option<DVec3> {
        self.pose_at(c, theta_rad)
            .then(|| self.kin.racket_face_center(&self.robot))
    }

    /// The model's racket Jacobian at that pose, m/rad, into `j`; false (and `j` untouched)
    /// past the motion.
    pub(super) fn racket_jacobian_at(
        &mut self,
        c: usize,
        theta_rad: &[f64],
        j: &mut DMatrix<f64>,
    ) -> bool {
        let posed = self.pose_at(c, theta_rad);
        if posed {
            self.kin.racket_jacobian(&self.robot, j);
        }
        posed
    }
}
