//! The antagonist modifier's side of a trial: the law's row per cycle as the states come
//! in ([`Frontier`](crate::frontier::Frontier)), and at the end the internal-force law's
//! last stages ([`passes`](super::passes)) or the role-gated law's recorder and pose hold,
//! and the running total.

use myoflow_model::laws::{
    CorrectionTrajectory, LawError, antagonist_corrections, roles_from_mask,
};

use super::Modifier;
use crate::report::{AntagonistOutcome, AntagonistSkip};
use myoflow_model::kinematics::moment_arm_spread;

/// Most law rows computed per muscle state while the motion plays. Why: in order, each state
/// makes one row final, but a state that comes late, or a reference that comes after its
/// cycle's row ran, puts the rows back to its cycle, and every row from there to the newest
/// is computed again, about 50 us each: the state after a reference 100 cycles late took
/// 7.1 ms, and 0.71 ms at this budget with the stages behind the rows (`cargo bench -p
/// myoflow-bench --bench modifier`). The rows catch up 7 per state, and the end of the
/// motion computes whatever is left, so the result is the same.
pub(super) const LAW_ROWS_PER_STATE: usize = 8;

impl Modifier {
    /// Computes the law rows from the frontier up to cycle `to` (exclusive), at most
    /// `budget` of them (None: no limit, the end of the motion), each from its source
    /// cycle's state ([`Frontier`](crate::frontier::Frontier)); a failed row is kept in
    /// `law_error`.
    pub(super) fn advance_rows(&mut self, to: usize, budget: Option<usize>) {
        let from = self.frontier.done();
        let to = budget.map_or(to, |b| to.min(from.saturating_add(b)));
        let Some(first) = self.frontier.first() else {
            return;
        };
        if from >= to {
            return;
        }
        if self.law_error.as_ref().is_some_and(|(c, _)| *c >= from) {
            self.law_error = None;
        }
        let mut source = (0..=from)
            .rev()
            .find(|&s| self.rec.have[s])
            .unwrap_or(first);
        for c in from..to.min(self.cycles) {
            if self.rec.have[c] {
                source = c;
            }
            self.work.source[c] = source;
            // The cycle's roles are its source state's.
            self.work.masks[c] = self.rec.masks[source];
            match self.law_row(c, source) {
                Ok(referenced) => self.work.referenced[c] = referenced,
                Err(e) => {
                    self.work.referenced[c] = false;
                    if self.law_error.is_none() {
                        self.law_error = Some((c, e));
                    }
                }
            }
        }
        self.frontier.advanced(to);
    }

    /// Cycle `c`'s law row from the state of cycle `source`: the internal-force law's
    /// corrections, or Eq. (1) (on what is above the plan's need with the role-gated law's
    /// need threshold). Returns whether the reference was known (the internal-force law's
    /// slack; always true for Eq. (1), which does not read it).
    pub(super) fn law_row(&mut self, c: usize, source: usize) -> Result<bool, LawError> {
        let m = self.muscles;
        roles_from_mask(self.rec.masks[source], &mut self.roles);
        if self.params.antagonist.law.internal_force().is_some() {
            return self.internal_cycle(c, source);
        }
        let h = &mut self.work;
        let mut t = &self.rec.tension_n[source * m..(source + 1) * m];
        if let Some(need) = h.need_n.get(c * m..(c + 1) * m) {
            // Eq. (1) on what is above max(T_threshold, need): T less the need's part
            // above the threshold.
            let threshold = self.params.antagonist.threshold_n;
            for ((a, &ti), &ni) in h.above_need_n.iter_mut().zip(t).zip(need) {
                *a = ti - (ni - threshold).max(0.0);
            }
            t = &h.above_need_n;
        }
        antagonist_corrections(
            &self.roles,
            t,
            &self.params.antagonist,
            &mut h.rows_m[c * m..(c + 1) * m],
        )?;
        Ok(true)
    }

    pub(super) fn antagonist_tension_stats(&self) -> (f64, f64) {
        let m = self.muscles;
        let (mut peak, mut sum, mut n) = (0.0f64, 0.0, 0u64);
        for c in (0..self.cycles).filter(|&c| self.rec.have[c]) {
            for i in (0..m).filter(|i| self.rec.masks[c] & (1 << i) != 0) {
                let t = self.rec.tension_n[c * m + i];
                if t.is_finite() {
                    peak = peak.max(t);
                    sum += t;
                    n += 1;
                }
            }
        }
        (peak, if n > 0 { sum / n as f64 } else { 0.0 })
    }

    pub(super) fn finish_antagonist(&mut self) -> AntagonistOutcome {
        if !self.params.antagonist_enabled {
            return AntagonistOutcome::Skipped(AntagonistSkip::Disabled);
        }
        if self.rec.trial < self.params.antagonist_from_trial {
            return AntagonistOutcome::Skipped(AntagonistSkip::BeforeFirstTrial {
                from: self.params.antagonist_from_trial,
            });
        }
        let cycles = self.cycles as u64;
        let needed = ((self.params.min_recorded_fraction * cycles as f64).ceil() as u64).max(1);
        if self.rec.recorded < needed {
            return AntagonistOutcome::Skipped(AntagonistSkip::TooFewCycles {
                recorded: self.rec.recorded,
                cycles,
                needed,
            });
        }
        // The rows the motion's states left: normally the last cycle and any without a
        // state after it, plus what the rows' budget had not caught up after a late input.
        let end_cycles = (self.cycles - self.frontier.done()) as u64;
        self.advance_rows(self.cycles, None);
        if let Some((_, e)) = self.law_error.take() {
            return AntagonistOutcome::Skipped(AntagonistSkip::Law(e));
        }
        let m = self.muscles;
        let internal = self.params.antagonist.law.internal_force().is_some();
        let mut filled = 0u64;
        let mut unreferenced = 0u64;
        for c in 0..self.cycles {
            filled += u64::from(!self.rec.have[c]);
            unreferenced += u64::from(internal && !self.work.referenced[c]);
        }
        let mut max_pose_hold_m = 0.0;
        let mut max_neutral_torque_n_m = 0.0;
        let mut trajectory = if internal {
            // The stages behind the rows: only the last cycles' are left to run.
            self.advance_passes(None);
            match self.passes_result() {
                Ok((trajectory, balanced)) => {
                    max_neutral_torque_n_m = balanced;
                    trajectory
                }
                Err(e) => return AntagonistOutcome::Skipped(AntagonistSkip::Law(e)),
            }
        } else {
            self.recorder.clear();
            for c in 0..self.cycles {
                let row = &self.work.rows_m[c * m..(c + 1) * m];
                if let Err(e) = self.recorder.record_corrections(row) {
                    self.recorder.clear();
                    return AntagonistOutcome::Skipped(AntagonistSkip::Law(e));
                }
            }
            self.recorder.finish()
        };
        if self
            .params
            .antagonist
            .law
            .role_gated()
            .is_some_and(|l| l.pose_hold)
        {
            match self.pose_hold(&mut trajectory) {
                Ok(max) => max_pose_hold_m = max,
                Err(e) => return AntagonistOutcome::Skipped(AntagonistSkip::Law(e)),
            }
        }
        let max_correction_m = trajectory.as_slice().iter().copied().fold(0.0, f64::max);
        let max_shortening_m = -trajectory.as_slice().iter().copied().fold(0.0, f64::min);
        if self.params.accumulate_antagonist {
            if let Err(e) = self.antagonist_total.accumulate(&trajectory) {
                return AntagonistOutcome::Skipped(AntagonistSkip::Law(e));
            }
        } else {
            self.antagonist_total = trajectory;
        }
        AntagonistOutcome::Updated {
            max_correction_m,
            max_shortening_m,
            max_pose_hold_m,
            max_neutral_torque_n_m,
            filled_cycles: filled,
            unreferenced_cycles: unreferenced,
            end_cycles,
        }
    }

    /// Cycle `c`'s row from the internal-force law, with the tensions and wire lengths
    /// measured at cycle `source` and the model at the cycle's planned pose.
    /// Returns whether the cycle's reference was known (without it a slack muscle's slack
    /// is not, and it is left as measured).
    pub(super) fn internal_cycle(&mut self, c: usize, source: usize) -> Result<bool, LawError> {
        let m = self.muscles;
        let h = &mut self.work;
        let tensions = &self.rec.tension_n[source * m..(source + 1) * m];
        let spring = h
            .spring_at(self.rec.trial, source, &self.rec.length_m)
            .then_some(&h.spring_n[..]);
        let referenced = spring.is_some();
        let spread = if h.spread_m2.is_empty() {
            None
        } else {
            let n = h.q.len();
            h.q.copy_from_slice(&h.q_plan[c * n..(c + 1) * n]);
            moment_arm_spread(
                &h.robot,
                &h.spans,
                &mut h.kin,
                &mut h.q,
                &mut h.spread_work,
                &mut h.spread_m2,
            );
            Some(&h.spread_m2[..])
        };
        h.internal.corrections(
            &h.g_plan[c],
            spread,
            tensions,
            spring,
            &self.roles,
            &h.t_offset_n,
            &self.params.antagonist,
            &mut h.rows_m[c * m..(c + 1) * m],
        )?;
        Ok(referenced)
    }

    /// Adds the pose hold to Eq. (1)'s smoothed corrections: per cycle from the model at the
    /// planned pose and the tensions the motion measured, then smoothed with Eq. (1)'s
    /// window, because the set of loaded agonists changes from one cycle to the next and
    /// the reference must not step with it. Returns the largest compensation, m.
    pub(super) fn pose_hold(
        &mut self,
        trajectory: &mut CorrectionTrajectory,
    ) -> Result<f64, LawError> {
        let m = self.muscles;
        let h = &mut self.work;
        for c in 0..self.cycles {
            let source = h.source[c];
            roles_from_mask(self.rec.masks[source], &mut self.roles);
            let correction = trajectory_row(trajectory, c, self.cycles, "modifier::pose_hold")?;
            h.solver.compensate(
                &h.g_plan[c],
                &h.stiffness_n_per_m,
                &self.rec.tension_n[source * m..(source + 1) * m],
                &self.roles,
                correction,
                &self.params.antagonist,
                &mut h.raw_m[c * m..(c + 1) * m],
            )?;
        }
        h.add_smoothed_raw(trajectory, self.params.antagonist.window_cycles)
    }
}

/// Row `c` of `trajectory`, or the error naming `item` when it has fewer than `cycles`.
fn trajectory_row<'a>(
    trajectory: &'a CorrectionTrajectory,
    c: usize,
    cycles: usize,
    item: &'static str,
) -> Result<&'a [f64], LawError> {
    trajectory.cycle(c).ok_or(LawError::LengthMismatch {
        item,
        arg: "trajectory",
        got: trajectory.cycles(),
        expected: cycles,
    })
}
