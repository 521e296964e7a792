//! The antagonist modifier's side of a trial: the law's row per cycle as the states come
//! in ([`Frontier`](crate::frontier::Frontier)), and at the end the recorder, the
//! role-gated law's pose hold and the running total.

use myoflow_model::laws::{
    CorrectionTrajectory, LawError, antagonist_corrections, hold_role_edges, near_antagonist_mask,
    roles_from_mask,
};

use super::Modifier;
use crate::report::{AntagonistOutcome, AntagonistSkip};

impl Modifier {
    /// Computes the law rows from the frontier up to cycle `to` (exclusive), each from its
    /// source cycle's state ([`Frontier`](crate::frontier::Frontier)); a failed row is kept
    /// in `law_error`.
    pub(super) fn advance_rows(&mut self, to: usize) {
        let from = self.frontier.done();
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
        // The rows the motion's states left (normally the last cycle and any without a
        // state after it), then the record in cycle order.
        let end_cycles = (self.cycles - self.frontier.done()) as u64;
        self.advance_rows(self.cycles);
        if let Some((_, e)) = self.law_error.take() {
            return AntagonistOutcome::Skipped(AntagonistSkip::Law(e));
        }
        let m = self.muscles;
        let internal = self.params.antagonist.law.internal_force();
        let role_edges = internal.is_some_and(|l| l.role_edges);
        // Zero passes without the compensation.
        let torque_neutral_passes = internal
            .filter(|l| l.torque_neutral)
            .map_or(0, |l| l.torque_neutral_passes);
        // Each cycle's roles are its source state's.
        let h = &mut self.work;
        for (mask, &s) in h.masks.iter_mut().zip(&h.source).take(self.cycles) {
            *mask = self.rec.masks[s];
        }
        if role_edges {
            // The held rows go to the scratch.
            let h = &mut self.work;
            let n = self.cycles * m;
            let half = self.params.antagonist.window_cycles / 2;
            if let Err(e) = hold_role_edges(
                &h.rows_m[..n],
                &h.masks[..self.cycles],
                m,
                half,
                &mut h.raw_m[..n],
            ) {
                return AntagonistOutcome::Skipped(AntagonistSkip::Law(e));
            }
        }
        let rows = if role_edges {
            &self.work.raw_m
        } else {
            &self.work.rows_m
        };
        let mut filled = 0u64;
        let mut unreferenced = 0u64;
        self.recorder.clear();
        for c in 0..self.cycles {
            filled += u64::from(!self.rec.have[c]);
            unreferenced += u64::from(internal.is_some() && !self.work.referenced[c]);
            if let Err(e) = self.recorder.record_corrections(&rows[c * m..(c + 1) * m]) {
                self.recorder.clear();
                return AntagonistOutcome::Skipped(AntagonistSkip::Law(e));
            }
        }
        let mut trajectory = self.recorder.finish();
        let mut max_pose_hold_m = 0.0;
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
        let mut max_neutral_torque_n_m = 0.0;
        for pass in 0..torque_neutral_passes {
            match self.torque_neutral(&mut trajectory) {
                // The outcome says what the smoothed law left; a later pass balances what
                // the compensation's own smoothing and bounds left.
                Ok(max) if pass == 0 => max_neutral_torque_n_m = max,
                Ok(_) => {}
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
        h.internal.corrections(
            &h.g_plan[c],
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

    /// Adds the torque-neutral compensation to the internal-force law's smoothed
    /// corrections ([`myoflow_model::laws::neutral`]): per cycle from the model at the
    /// planned pose and Eq. (2)'s spring as the motion measured it (a cycle without its
    /// reference is left as it is), then smoothed with Eq. (1)'s window, because the set of
    /// engaged muscles changes from one cycle to the next and the reference must not step
    /// with it. Returns the largest joint torque balanced, N m.
    pub(super) fn torque_neutral(
        &mut self,
        trajectory: &mut CorrectionTrajectory,
    ) -> Result<f64, LawError> {
        let mut largest = 0.0f64;
        let m = self.muscles;
        let half = self.params.antagonist.window_cycles / 2;
        let h = &mut self.work;
        for c in 0..self.cycles {
            let source = h.source[c];
            if !h.spring_at(self.rec.trial, source, &self.rec.length_m) {
                h.raw_m[c * m..(c + 1) * m].fill(0.0);
                continue;
            }
            // A muscle that is an antagonist within W/2 cycles counts as one here: the
            // compensation is smoothed over W cycles too, and what it gave back to an
            // agonist must not reach the antagonist cycles beside it.
            let near = near_antagonist_mask(&h.masks[..self.cycles], c, half);
            roles_from_mask(near, &mut self.roles);
            let correction =
                trajectory_row(trajectory, c, self.cycles, "modifier::torque_neutral")?;
            let balanced = h.neutral.compensate(
                &h.g_plan[c],
                &h.stiffness_n_per_m,
                &h.spring_n,
                &h.t_offset_n,
                &self.roles,
                correction,
                &self.params.antagonist,
                &mut h.raw_m[c * m..(c + 1) * m],
            )?;
            largest = largest.max(balanced);
        }
        h.add_smoothed_raw(trajectory, self.params.antagonist.window_cycles)?;
        Ok(largest)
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
