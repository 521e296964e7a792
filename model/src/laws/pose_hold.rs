//! Pose hold: the agonist lengthening that keeps Eq. (1)'s loosening from turning the joints.
//!
//! Why: Eq. (2) makes every muscle a spring of stiffness k. Lengthening an antagonist's
//! reference by `dl` releases the torque `k g dl` (g its moment arms, m/rad) that it held
//! against its agonists, so the joint turns towards the agonists until the two springs are
//! in balance again. On a pair of equal springs each gives up half: the internal tension
//! falls by only `k dl / 2` and the joint moves by `dl / 2r`. One motion of Eq. (1) can
//! then take at most half of the excess tension off a pair (`C k / 2` of it), and the arm
//! the loosened muscles let move stretches other muscles later in the motion: on the fake
//! arm that put the second motion's peak on muscles the first motion had not loaded.
//!
//! What: at each cycle, lengthen the agonists that carry load by `dl_ag = G_ag theta`, with
//! theta chosen so that the springs' net torque change is zero in the kinematic model:
//! `G^T K (dl + dl_ag) = 0`, i.e. `(G_ag^T K G_ag + lambda I) theta = -G^T K dl`. On a pair
//! that is `dl_ag = dl`: both muscles lose `k dl` of tension and the joint stays where it
//! was, which is what cutting internal force means. This is the agonist modifier's Eq. (5)
//! form (`dl' = G theta` on agonists only) with theta taken from the model's stiffness
//! instead of from vision, so the two corrections add in the converter without conflict.
//!
//! Limits, each a guard against the linear model being wrong:
//! - only muscles above T_threshold count (their Eq. (2) spring is engaged; a muscle at
//!   its offset tension has no stiffness to give back);
//! - an agonist is only ever lengthened (a shorter reference would add internal force),
//!   and by no more than Eq. (1) applied to its own tension at that cycle,
//!   `C max(T - T_threshold, 0)`, so no muscle is loosened below the threshold the paper
//!   keeps for holding the pose;
//! - `lambda` (N m/rad) keeps the solve finite where no loaded agonist spans a joint: a
//!   joint direction stiffer than lambda is held, a softer one is left alone.

use nalgebra::DMatrix;

use super::antagonist::AntagonistParams;
use super::error::{LawError, check_len};
use super::normal::NormalEquations;
use super::roles::Role;

/// Workspace of the pose-hold solve for one robot (muscles x joints), allocated once.
#[derive(Debug, Clone)]
pub struct PoseHold {
    muscles: usize,
    joints: usize,
    normal: NormalEquations,
}

impl PoseHold {
    /// A workspace for `muscles` muscles on `joints` joints.
    pub fn new(muscles: usize, joints: usize) -> Self {
        Self {
            muscles,
            joints,
            normal: NormalEquations::new(joints),
        }
    }

    /// The agonist lengthening of one cycle, m, into `out` (0 for antagonists and for
    /// muscles at or below the threshold).
    ///
    /// `g`: the model's moment arms at the cycle's planned pose, muscles x joints, m/rad;
    /// `stiffness_n_per_m`: each muscle's Eq. (2) gain k, N/m; `tensions_n`: the tensions
    /// measured at this cycle of the last motion, N; `roles`: the cycle's roles;
    /// `correction_m`: the antagonist correction of this cycle (Eq. 1, smoothed), m.
    /// Does not allocate, except to replace the workspace when the solve fails, which only
    /// a non-finite stiffness or moment arm can cause (then `out` is all 0 and the error
    /// says so).
    #[allow(clippy::too_many_arguments)]
    pub fn compensate(
        &mut self,
        g: &DMatrix<f64>,
        stiffness_n_per_m: &[f64],
        tensions_n: &[f64],
        roles: &[Role],
        correction_m: &[f64],
        params: &AntagonistParams,
        out: &mut [f64],
    ) -> Result<(), LawError> {
        const ITEM: &str = "pose_hold::PoseHold::compensate";
        let (m, n) = (self.muscles, self.joints);
        check_len(ITEM, "g rows", g.nrows(), m)?;
        check_len(ITEM, "g columns", g.ncols(), n)?;
        check_len(ITEM, "stiffness_n_per_m", stiffness_n_per_m.len(), m)?;
        check_len(ITEM, "tensions_n", tensions_n.len(), m)?;
        check_len(ITEM, "roles", roles.len(), m)?;
        check_len(ITEM, "correction_m", correction_m.len(), m)?;
        check_len(ITEM, "out", out.len(), m)?;
        out.fill(0.0);
        let lambda = params
            .role_gated_law(ITEM)?
            .pose_hold_regularization_n_m_per_rad;
        let loaded = |i: usize| tensions_n[i].is_finite() && tensions_n[i] > params.threshold_n;
        let ne = &mut self.normal;
        ne.clear();
        ne.rhs.fill(0.0);
        let mut any_agonist = false;
        for i in 0..m {
            if !loaded(i) {
                continue;
            }
            let k = stiffness_n_per_m[i];
            if correction_m[i] != 0.0 && correction_m[i].is_finite() {
                // -G^T K dl: the torque the loosening releases, with its sign flipped.
                for (r, &gij) in ne.rhs.iter_mut().zip(g.row(i).iter()) {
                    *r -= k * correction_m[i] * gij;
                }
            }
            if roles[i] == Role::Agonist {
                any_agonist = true;
                ne.add_row(k, g, i);
            }
        }
        if !any_agonist || ne.rhs.iter().all(|&r| r == 0.0) {
            return Ok(());
        }
        ne.add_diagonal(lambda);
        ne.solve(ITEM)?;
        for i in 0..m {
            if roles[i] != Role::Agonist || !loaded(i) {
                continue;
            }
            let lengthening = ne.row_dot(g, i);
            let cap = params.gain_m_per_n * (tensions_n[i] - params.threshold_n);
            out[i] = lengthening.clamp(0.0, cap.max(0.0));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Role::{Agonist, Antagonist};

    const K: f64 = 18_000.0;

    fn params() -> AntagonistParams {
        AntagonistParams {
            law: crate::laws::AntagonistLaw::RoleGated(Default::default()),
            ..AntagonistParams::default()
        }
    }

    /// One joint, two muscles on 40 mm arms: muscle 0 lengthens with q, muscle 1 shortens.
    fn pair() -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 1, &[0.04, -0.04])
    }

    #[test]
    fn a_loaded_pair_is_loosened_on_both_sides_by_the_same_length() {
        let mut ph = PoseHold::new(2, 1);
        let mut out = [9.0; 2];
        let dl = 0.003;
        ph.compensate(
            &pair(),
            &[K, K],
            &[150.0, 150.0],
            &[Antagonist, Agonist],
            &[dl, 0.0],
            &params(),
            &mut out,
        )
        .unwrap();
        assert_eq!(out[0], 0.0, "the antagonist gets nothing more");
        // lambda = 1 N m/rad against k r^2 = 28.8 N m/rad: a few per cent short of dl.
        let expected = dl * 28.8 / (28.8 + 1.0);
        assert!((out[1] - expected).abs() < 1e-9, "{} vs {expected}", out[1]);
        // The springs' net torque change is what lambda leaves, not the whole release.
        let released = K * 0.04 * dl;
        let net = K * 0.04 * dl - K * 0.04 * out[1];
        assert!(net.abs() < 0.04 * released, "net {net} of {released} N m");
    }

    #[test]
    fn an_agonist_at_its_offset_tension_is_not_touched() {
        let mut ph = PoseHold::new(2, 1);
        let mut out = [0.0; 2];
        ph.compensate(
            &pair(),
            &[K, K],
            &[150.0, 7.0],
            &[Antagonist, Agonist],
            &[0.003, 0.0],
            &params(),
            &mut out,
        )
        .unwrap();
        assert_eq!(out, [0.0, 0.0]);
    }

    #[test]
    fn an_agonist_is_never_loosened_below_the_threshold() {
        let mut ph = PoseHold::new(2, 1);
        let mut out = [0.0; 2];
        // 20 N on the agonist: Eq. (1) on it would give C (20 - 9.8) = 0.61 mm.
        let p = params();
        ph.compensate(
            &pair(),
            &[K, K],
            &[150.0, 20.0],
            &[Antagonist, Agonist],
            &[0.003, 0.0],
            &p,
            &mut out,
        )
        .unwrap();
        let cap = p.gain_m_per_n * (20.0 - p.threshold_n);
        assert!((out[1] - cap).abs() < 1e-12, "{} vs cap {cap}", out[1]);
    }

    #[test]
    fn an_agonist_that_would_have_to_shorten_is_left_alone() {
        // Two joints; muscle 2 is an agonist on joint 0 whose moment arm on joint 1 points
        // the other way, muscle 1 holds joint 1. Loosening muscle 0 (joint 1 only) must be
        // made up by muscle 1, and muscle 2 may not be shortened to help.
        let g = DMatrix::from_row_slice(3, 2, &[0.0, 0.04, 0.0, -0.04, -0.04, 0.04]);
        let mut ph = PoseHold::new(3, 2);
        let mut out = [0.0; 3];
        ph.compensate(
            &g,
            &[K, K, K],
            &[150.0, 150.0, 150.0],
            &[Antagonist, Agonist, Agonist],
            &[0.003, 0.0, 0.0],
            &params(),
            &mut out,
        )
        .unwrap();
        assert!(
            out[1] > 0.002,
            "the joint's own agonist takes it up: {out:?}"
        );
        assert!(
            out[2] < 1e-4,
            "the cross-joint agonist is not loosened: {out:?}"
        );
    }

    #[test]
    fn no_correction_gives_no_compensation_and_shapes_are_checked() {
        let mut ph = PoseHold::new(2, 1);
        let mut out = [1.0; 2];
        ph.compensate(
            &pair(),
            &[K, K],
            &[150.0, 150.0],
            &[Antagonist, Agonist],
            &[0.0, 0.0],
            &params(),
            &mut out,
        )
        .unwrap();
        assert_eq!(out, [0.0, 0.0]);
        let err = ph.compensate(
            &pair(),
            &[K],
            &[150.0, 150.0],
            &[Antagonist, Agonist],
            &[0.0, 0.0],
            &params(),
            &mut out,
        );
        assert!(err.is_err());
    }
}
