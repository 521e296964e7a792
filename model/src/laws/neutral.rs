//! Torque-neutral corrections: the joint torque the internal-force law's *smoothed*
//! trajectory would still apply in the model, taken back off.
//!
//! Why: the law's per-cycle change `T - T*` has no torque by construction, but what reaches
//! the next motion does. A muscle is loosened only to T_threshold where T* is lower, a wire
//! on drag keeps its drag, the role edges hold a correction where its neighbours change,
//! and the 51-cycle average mixes cycles whose moment arms and loads differ. Measured on
//! robot 36 (`myoflow experiment antagonist --identity 36`, the tension change each
//! corrected reference makes through Eq. (2) at motion 1's wire lengths): 1.05 N m rms about
//! shoulder flexion and 0.74 N m about the elbow through the model at the plan, against
//! 1.70 and 0.70 N m through the true robot at its true pose. A torque the law did not mean
//! turns the joint against Eq. (2)'s stiffness, and the arm of the corrected motion moves
//! off the path of the first.
//!
//! What: at each cycle, the tension change `dT` the correction makes in Eq. (2)'s one-sided
//! spring (motion 1's wire lengths, its references, the correction), and its joint torque
//! `tau = G^T dT` in the model at the planned pose. The least weighted tension change `u`
//! with `G^T u = -tau` (antagonists weighing [`InternalForceLaw::antagonist_weight`] times
//! an agonist, as in T*), on the muscles whose spring is engaged after the correction (the
//! others have no stiffness to give), is a length change `-u / k`: the joints keep the
//! torque they had. Bounds, each solved by a few active-set rounds (a muscle past one is
//! held at it and the rest solved again):
//! - an antagonist is only loosened, never tightened: its tension is what experiment 1
//!   measures, and loading it is what the law is there to undo;
//! - an agonist gets back at most what the correction took off it, so no muscle ends
//!   tighter than the first motion had it, and giving back weighs as much as an
//!   antagonist's tension: the solve loosens where it can and gives back only the rest;
//! - a muscle is loosened at most to engaging its spring.
//!
//! A torque only a bound muscle could balance is left. Measured on robots 1-100 (one
//! correction, `myoflow experiment sweep --identities 1-100 --experiments antagonist`; the
//! README has the figures): loosening alone (no giving back) met experiment 1 on 73
//! instead of 72 and kept the hand error within +10 % on 96 instead of 95; with the giving
//! back 74 and 98; letting every muscle be tightened without bound balanced the most but
//! put the corrected motion's peak at up to 2.8 times the first's (robot 93).

use nalgebra::DMatrix;

use super::antagonist::AntagonistParams;
#[cfg(doc)]
use super::antagonist::InternalForceLaw;
use super::error::{LawError, check_len};
use super::normal::NormalEquations;
use super::roles::Role;

/// Active-set rounds per cycle: each takes out every muscle the last solve would tighten or
/// loosen past its spring.
const ROUNDS: usize = 8;

/// A torque below this is nothing to balance, N m (what rounding leaves of a balanced one).
const NEGLIGIBLE_N_M: f64 = 1e-9;

/// Regularization of the solve, m²/rad² (against about 4e-4 for one muscle on a 20 mm
/// arm): keeps it finite about a joint that no engaged muscle spans, and leaves that
/// joint's torque as it is.
const REGULARIZATION_M2_PER_RAD2: f64 = 1e-8;

/// Workspace of the torque-neutral compensation for one robot, allocated once.
#[derive(Debug, Clone)]
pub struct TorqueNeutral {
    muscles: usize,
    joints: usize,
    /// The solve; its right-hand side holds the residual's torque with its sign flipped,
    /// then each round's joint-space solution.
    normal: NormalEquations,
    /// The torque the compensation must still give, N m.
    tau_left: Vec<f64>,
    /// One cycle's tension change, N.
    dt: Vec<f64>,
    /// One cycle's engaged spring after the correction: how far above offset, N (0: not).
    headroom: Vec<f64>,
    /// One cycle's most tension the compensation may give back, N: what the correction took
    /// off an agonist, 0 for an antagonist.
    ceiling: Vec<f64>,
    /// Whether the last solve gave the muscle tension back (its weight is then raised).
    tight: Vec<bool>,
    /// One cycle's inverse weights (0: not in the solve).
    inv_w: Vec<f64>,
}

impl TorqueNeutral {
    /// A workspace for `muscles` muscles on `joints` joints.
    pub fn new(muscles: usize, joints: usize) -> Self {
        Self {
            muscles,
            joints,
            normal: NormalEquations::new(joints),
            tau_left: vec![0.0; joints],
            dt: vec![0.0; muscles],
            headroom: vec![0.0; muscles],
            ceiling: vec![0.0; muscles],
            tight: vec![false; muscles],
            inv_w: vec![0.0; muscles],
        }
    }

    /// The model torque, N m (per joint, the muscles' `G^T dT`, sign as G), that
    /// `correction_m` makes at one cycle through Eq. (2) with the arm where it was, into
    /// the workspace; returns its largest magnitude. Arguments as [`Self::compensate`].
    fn residual(
        &mut self,
        g: &DMatrix<f64>,
        stiffness_n_per_m: &[f64],
        spring_n: &[f64],
        t_offset_n: &[f64],
        correction_m: &[f64],
    ) -> f64 {
        for i in 0..self.muscles {
            let (s, off, k) = (spring_n[i], t_offset_n[i], stiffness_n_per_m[i]);
            let d = if correction_m[i].is_finite() {
                correction_m[i]
            } else {
                0.0
            };
            if !(s.is_finite() && k.is_finite()) {
                self.dt[i] = 0.0;
                self.headroom[i] = 0.0;
                continue;
            }
            let after = s - k * d;
            self.dt[i] = after.max(off) - s.max(off);
            self.headroom[i] = (after - off).max(0.0);
        }
        let mut largest = 0.0f64;
        for j in 0..self.joints {
            let tau: f64 = (0..self.muscles).map(|i| g[(i, j)] * self.dt[i]).sum();
            self.normal.rhs[j] = -tau;
            largest = largest.max(tau.abs());
        }
        largest
    }

    /// One cycle's compensation, m, into `out` (positive lengthens), and the largest joint
    /// torque the correction made before it, N m.
    ///
    /// - `g`: the model's moment arms at the cycle's planned pose, muscles x joints, m/rad;
    /// - `stiffness_n_per_m`: Eq. (2)'s gain k, N/m;
    /// - `spring_n`: Eq. (2)'s spring with its sign kept at this cycle of the motion that
    ///   was measured, `T_offset + k (L - L_ref)`, N (non-finite: the muscle is left out);
    /// - `t_offset_n`: offsets, N; `roles`: the cycle's roles;
    /// - `correction_m`: the smoothed correction of this cycle, m.
    ///
    /// Does not allocate, except to replace the workspace when the solve fails, which only
    /// a non-finite moment arm can cause (then `out` is all 0 and the error says so).
    #[allow(clippy::too_many_arguments)]
    pub fn compensate(
        &mut self,
        g: &DMatrix<f64>,
        stiffness_n_per_m: &[f64],
        spring_n: &[f64],
        t_offset_n: &[f64],
        roles: &[Role],
        correction_m: &[f64],
        params: &AntagonistParams,
        out: &mut [f64],
    ) -> Result<f64, LawError> {
        const ITEM: &str = "neutral::TorqueNeutral::compensate";
        let (m, n) = (self.muscles, self.joints);
        check_len(ITEM, "g rows", g.nrows(), m)?;
        check_len(ITEM, "g columns", g.ncols(), n)?;
        check_len(ITEM, "stiffness_n_per_m", stiffness_n_per_m.len(), m)?;
        check_len(ITEM, "spring_n", spring_n.len(), m)?;
        check_len(ITEM, "t_offset_n", t_offset_n.len(), m)?;
        check_len(ITEM, "roles", roles.len(), m)?;
        check_len(ITEM, "correction_m", correction_m.len(), m)?;
        check_len(ITEM, "out", out.len(), m)?;
        let weight = params.internal_force_law(ITEM)?.antagonist_weight;
        out.fill(0.0);
        let largest = self.residual(g, stiffness_n_per_m, spring_n, t_offset_n, correction_m);
        if largest <= NEGLIGIBLE_N_M {
            return Ok(largest);
        }
        self.tight.fill(false);
        for (i, role) in roles.iter().enumerate() {
            self.ceiling[i] = match role {
                Role::Agonist => (-self.dt[i]).max(0.0),
                Role::Antagonist => 0.0,
            };
            self.inv_w[i] = if self.headroom[i] > 0.0 {
                match role {
                    Role::Antagonist => 1.0 / weight,
                    Role::Agonist => 1.0,
                }
            } else {
                0.0
            };
        }
        // The torque still to balance: the residual less what the held muscles give.
        for j in 0..n {
            self.tau_left[j] = self.normal.rhs[j];
        }
        for round in 0..ROUNDS {
            if self.inv_w.iter().all(|&w| w == 0.0) {
                break;
            }
            self.solve(g)?;
            let mut changed = false;
            for i in 0..m {
                if self.inv_w[i] == 0.0 {
                    continue;
                }
                let u = self.u_of(g, i);
                if u > 0.0 && u <= self.ceiling[i] && !self.tight[i] {
                    // Giving tension back costs what loading an antagonist does: the
                    // solve loosens where it can and gives back only the rest.
                    self.tight[i] = true;
                    self.inv_w[i] /= weight;
                    changed = true;
                    continue;
                }
                let bound = if u > self.ceiling[i] {
                    self.ceiling[i]
                } else if u < -self.headroom[i] {
                    -self.headroom[i]
                } else {
                    continue;
                };
                // Past a bound: held there, out of the set.
                out[i] = -bound / stiffness_n_per_m[i];
                for j in 0..n {
                    self.tau_left[j] -= g[(i, j)] * bound;
                }
                self.inv_w[i] = 0.0;
                changed = true;
            }
            if !changed || round + 1 == ROUNDS {
                // The last round's set, within its bounds (the last round may still have
                // wanted to change it).
                for i in 0..m {
                    if self.inv_w[i] != 0.0 {
                        let u = self.u_of(g, i).clamp(-self.headroom[i], self.ceiling[i]);
                        out[i] = -u / stiffness_n_per_m[i];
                    }
                }
                break;
            }
        }
        Ok(largest)
    }

    /// Solves `(G_s^T W^-1 G_s + r I) y = tau_left` over the muscles in the set; `y` in
    /// the solve's right-hand side.
    fn solve(&mut self, g: &DMatrix<f64>) -> Result<(), LawError> {
        let ne = &mut self.normal;
        ne.clear();
        for (i, &w) in self.inv_w.iter().enumerate() {
            if w != 0.0 {
                ne.add_row(w, g, i);
            }
        }
        ne.add_diagonal(REGULARIZATION_M2_PER_RAD2);
        ne.rhs.copy_from_slice(&self.tau_left);
        ne.solve("neutral::TorqueNeutral::compensate")
    }

    /// Muscle i's tension change from the last solve, N.
    fn u_of(&self, g: &DMatrix<f64>, i: usize) -> f64 {
        self.inv_w[i] * self.normal.row_dot(g, i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Role::{Agonist, Antagonist};

    const K: f64 = 18_000.0;

    /// One joint: a flexor on a 30 mm arm and two extensors on 20 and 10 mm arms.
    fn joint() -> DMatrix<f64> {
        DMatrix::from_row_slice(3, 1, &[0.03, -0.02, -0.01])
    }

    const OFF: [f64; 3] = [8.0; 3];
    const SPRING: [f64; 3] = [120.0, 90.0, 60.0];

    fn torque(spring: &[f64], d: &[f64]) -> f64 {
        let g = joint();
        (0..3)
            .map(|i| g[(i, 0)] * ((spring[i] - K * d[i]).max(OFF[i]) - spring[i].max(OFF[i])))
            .sum()
    }

    /// The compensation on [`joint`] (k = 18 N/mm, offsets 8 N, default parameters) and the
    /// torque it balanced.
    fn on_joint(spring: &[f64], roles: &[Role], d: &[f64]) -> ([f64; 3], f64) {
        let mut out = [9.0; 3];
        let before = TorqueNeutral::new(3, 1)
            .compensate(
                &joint(),
                &[K; 3],
                spring,
                &OFF,
                roles,
                d,
                &AntagonistParams::default(),
                &mut out,
            )
            .unwrap();
        (out, before)
    }

    #[test]
    fn a_correction_that_turns_the_joint_is_balanced_on_the_engaged_muscles() {
        // Loosening the flexor by 50 N alone releases 1.5 N m.
        let d = [50.0 / K, 0.0, 0.0];
        let (out, before) = on_joint(&SPRING, &[Agonist; 3], &d);
        assert!((before - 1.5).abs() < 1e-9, "{before}");
        let total: Vec<f64> = d.iter().zip(&out).map(|(a, b)| a + b).collect();
        let after = torque(&SPRING, &total);
        assert!(after.abs() < 1e-3 * 1.5, "{after} N m left of 1.5");
        // The least change: the flexor gets back part of its 50 N (a shorter reference),
        // the extensors are loosened, the one on the longer arm more.
        assert!(out[0] < 0.0 && -out[0] * K < 50.0, "{out:?}");
        assert!(out[1] > out[2] && out[2] > 0.0, "{out:?}");
    }

    #[test]
    fn antagonists_are_only_loosened_and_springs_only_down_to_engaging() {
        let d = [50.0 / K, 0.0, 0.0];
        let (ag, _) = on_joint(&SPRING, &[Agonist; 3], &d);
        // Extensor 1 an antagonist: it weighs 10 times as much, so it gives less and the
        // others more.
        let (an, _) = on_joint(&SPRING, &[Agonist, Antagonist, Agonist], &d);
        assert!(
            an[1] < ag[1] && an[2] > ag[2] && an[0] < ag[0],
            "{ag:?} vs {an:?}"
        );
        // The flexor an antagonist: never tightened, so the extensors take it all, and
        // extensor 1 with its wire 2 mm short of its reference (no stiffness) gets
        // nothing: extensor 2 is loosened to its spring's 52 N and no further.
        let slack = [120.0, 8.0 - K * 0.002, 60.0];
        let (out, _) = on_joint(&slack, &[Antagonist, Agonist, Agonist], &d);
        assert_eq!(out[0], 0.0, "{out:?}");
        assert_eq!(out[1], 0.0, "{out:?}");
        assert!((out[2] - 52.0 / K).abs() < 1e-12, "{out:?}");
        // An agonist gets back no more than the correction took off it: 1 N off the flexor
        // and 30 N onto extensor 1 leave 0.63 N m, of which the flexor alone would take
        // 13.5 N; it gets its 1 N back, the extensors the rest.
        let (out, _) = on_joint(&SPRING, &[Agonist; 3], &[1.0 / K, -30.0 / K, 0.0]);
        assert!((out[0] + 1.0 / K).abs() < 1e-12, "{out:?}");
        assert!(out[1] > 0.0 && out[2] > 0.0, "{out:?}");
    }

    #[test]
    fn a_torque_free_correction_is_left_alone_and_sizes_are_checked() {
        // 20 N off the flexor, 30 N off the 20 mm extensor: 0.6 - 0.6 = 0 N m.
        let d = [20.0 / K, 30.0 / K, 0.0];
        let (out, before) = on_joint(&SPRING, &[Agonist; 3], &d);
        assert!(
            before < 1e-12 && out.iter().all(|x| x.abs() < 1e-15),
            "{out:?}"
        );
        let (g, params, mut out) = (joint(), AntagonistParams::default(), [0.0; 3]);
        let mut tn = TorqueNeutral::new(3, 1);
        assert!(
            tn.compensate(
                &g,
                &[K; 2],
                &SPRING,
                &OFF,
                &[Agonist; 3],
                &d,
                &params,
                &mut out
            )
            .is_err()
        );
    }
}
