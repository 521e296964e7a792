//! Recording a trial and turning it into the next trial's corrections.
//!
//! The [`Modifier`] and its inputs are here; `recording` holds the per-cycle record,
//! `work` the law's preallocated buffers and the model along the plan, `antagonist` the
//! law's rows as the states come in and the end of a motion's antagonist corrections,
//! `passes` the internal-force law's smoothing and torque-neutral passes behind its rows,
//! `agonist` Eqs. 3-5 from the trial's vision.

use myoflow_model::dynamics::needed_tensions_along;
use myoflow_model::laws::{AntagonistRecorder, CorrectionTrajectory, LawError, Role};
use myoflow_model::{Kinematics, Motion, Robot, wire_fit};
use myoflow_schema::{
    CorrectionsHeader, MAX_JOINTS, MotionEvent, MotionEventKind, MuscleRef, MuscleState, Targets,
    Trace,
};
use nalgebra::DMatrix;

use crate::error::ModifierError;
use crate::frontier::Frontier;
use crate::params::ModifierParams;
use crate::report::{FinishCause, StartSource, TrialReport};
use crate::vision::VisionLog;

mod agonist;
mod antagonist;
mod passes;
mod recording;
mod work;

use recording::Recording;
use work::TrialEndWork;

/// Counters of inputs the modifier did not use, for the stage's statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ignored {
    /// Muscle states outside a trial, during the driver's watchdog, of a finished or older
    /// trial, with the wrong count, or past the motion's last cycle.
    pub states: u64,
    /// Targets with neither a valid racket nor a valid shuttle.
    pub targets: u64,
    /// Events of finished or older trials, or of an unknown kind.
    pub events: u64,
    /// Trials that started recording but never ended (the next one began first).
    pub aborted_trials: u64,
}

/// The modifier for one robot and one motion. See the crate documentation.
#[derive(Debug, Clone)]
pub struct Modifier {
    params: ModifierParams,
    muscles: usize,
    joints: usize,
    cycles: usize,
    /// Planned hit time from the motion start, ns.
    hit_offset_ns: Option<u64>,
    /// The model's racket Jacobian at the planned hit pose, 3 x joints, m/rad.
    j_hit: DMatrix<f64>,
    /// Eq. (4)'s Jacobian at the closest approach's pose, 3 x joints, m/rad (work buffer).
    j_closest: DMatrix<f64>,
    rec: Recording,
    recorder: AntagonistRecorder,
    roles: Vec<Role>,
    vision: VisionLog,
    antagonist_total: CorrectionTrajectory,
    theta_total: [f64; MAX_JOINTS],
    theta_valid: bool,
    agonist_trace: Trace,
    last_done: u32,
    ignored: Ignored,
    work: TrialEndWork,
    /// The open trial's law rows computed so far ([`Frontier`]).
    frontier: Frontier,
    /// The first cycle whose law row failed, and why: the trial then learns nothing.
    law_error: Option<(usize, LawError)>,
}

impl Modifier {
    /// Checks the configuration against the robot and motion and allocates every buffer:
    /// the per-cycle record, the laws' recorder, the vision ring and the totals.
    pub fn new(
        robot: &Robot,
        motion: &Motion,
        params: ModifierParams,
    ) -> Result<Self, ModifierError> {
        wire_fit::check(robot, motion)?;
        let (m, n) = (robot.muscle_count(), robot.dof());
        let param = |param: &'static str, problem: String| ModifierError::Param { param, problem };
        if params.period_ns == 0 {
            return Err(param("period_ns", "must be > 0 ns".into()));
        }
        if !(0.0..=1.0).contains(&params.min_recorded_fraction) {
            return Err(param(
                "min_recorded_fraction",
                format!(
                    "must be within [0, 1], got {}",
                    params.min_recorded_fraction
                ),
            ));
        }
        if params.vision_capacity < 2 {
            return Err(param(
                "vision_capacity",
                format!("must be >= 2, got {}", params.vision_capacity),
            ));
        }
        params.antagonist.validate()?;
        params.agonist.validate(n)?;
        params.racket_error.validate()?;
        let cycles = wire_fit::motion_cycles(motion, params.period_ns)?;
        let mut j_hit = DMatrix::zeros(3, n);
        if let Some(h) = motion.hit_time_s {
            let mut q = vec![0.0; n];
            motion.sample(h, &mut q);
            let mut kin = Kinematics::new(robot);
            kin.update(robot, &q);
            kin.racket_jacobian(robot, &mut j_hit);
        }
        let internal = params.antagonist.law.internal_force();
        let passes = passes::Passes::new(
            if internal.is_some() { cycles } else { 0 },
            m,
            params.antagonist.window_cycles / 2,
            internal.is_some_and(|l| l.role_edges),
            params.antagonist.hold_edges,
            internal
                .filter(|l| l.torque_neutral)
                .map_or(0, |l| l.torque_neutral_passes as usize),
        );
        let mut work = TrialEndWork::new(
            robot,
            motion,
            cycles,
            params.period_ns,
            params.vision_capacity,
            passes,
        );
        // The internal-force law's guard against the arm being off its plan reads how the
        // moment arms change with the pose, posed per row: along the whole plan at start-up
        // it took the modifier about a second in real time, and the converter's 0.5 s
        // lead-in does not wait (robot 5: 431 states of the first motion missed).
        if internal.is_some_and(|l| l.pose_spread_rad > 0.0) {
            work.spread_m2 = vec![0.0; m * m];
        }
        // The plan's need is the role-gated law's threshold; the internal-force law does not
        // use it, so its start-up inverse dynamics is skipped.
        if params
            .antagonist
            .law
            .role_gated()
            .is_some_and(|l| l.need_threshold)
        {
            let period_s = params.period_ns as f64 / 1e9;
            work.need_n =
                needed_tensions_along(robot, motion, period_s, params.antagonist.need_weight_m)?;
            work.need_n.resize(cycles * m, 0.0);
        }
        Ok(Self {
            hit_offset_ns: motion.hit_time_s.map(|h| (h * 1e9).round() as u64),
            j_closest: j_hit.clone(),
            j_hit,
            rec: Recording::new(cycles, m),
            recorder: AntagonistRecorder::new(m, cycles, params.antagonist)?,
            roles: vec![Role::Agonist; m],
            vision: VisionLog::new(params.vision_capacity),
            antagonist_total: CorrectionTrajectory::zeros(cycles, m),
            theta_total: [0.0; MAX_JOINTS],
            theta_valid: false,
            agonist_trace: Trace::ZERO,
            last_done: 0,
            ignored: Ignored::default(),
            work,
            frontier: Frontier::default(),
            law_error: None,
            params,
            muscles: m,
            joints: n,
            cycles,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &ModifierParams {
        &self.params
    }

    /// Cycles per motion.
    pub fn cycles(&self) -> u64 {
        self.cycles as u64
    }

    /// Length of the corrections payload, values (cycles x muscles).
    pub fn corrections_len(&self) -> usize {
        self.cycles * self.muscles
    }

    /// The trial being recorded, if any.
    pub fn recording_trial(&self) -> Option<u32> {
        (self.rec.trial != 0).then_some(self.rec.trial)
    }

    /// The trial the available corrections are for (the last finished one + 1), if any.
    pub fn corrections_for_trial(&self) -> Option<u32> {
        (self.last_done != 0).then_some(self.last_done + 1)
    }

    /// Accumulated antagonist corrections, m, cycle-major (the payload).
    pub fn antagonist_total(&self) -> &CorrectionTrajectory {
        &self.antagonist_total
    }

    /// Accumulated theta_diff, rad per joint, when there is an agonist correction.
    pub fn theta_diff_total(&self) -> Option<&[f64]> {
        self.theta_valid.then_some(&self.theta_total[..self.joints])
    }

    /// Inputs not used so far.
    pub fn ignored(&self) -> Ignored {
        self.ignored
    }

    /// Records one muscle state under its trial and the cycle of its sample time (see
    /// `Recording::cycle_of`; a repeated cycle keeps the newest sample, a missing one is
    /// filled at the end). States outside a trial (`trial == 0`), during the driver's
    /// watchdog, with the wrong muscle count, of a finished or older trial, or before the
    /// first or past the last cycle are not recorded. Returns the report when this state
    /// finishes an ended trial (its time has reached the last cycle). Does not allocate.
    pub fn on_state(&mut self, s: &MuscleState) -> Option<TrialReport> {
        let mut report = None;
        if self.rec.trial != 0 {
            self.rec.driver_elsewhere = s.trial != self.rec.trial;
            if self.rec.driver_elsewhere && self.rec.ended_ns.is_some() {
                report = Some(self.finish(FinishCause::DriverMovedOn));
            }
        }
        let usable = s.trial != 0
            && s.watchdog == 0
            && s.count as usize == self.muscles
            && s.trial > self.last_done
            && (s.cycle as usize) < self.cycles;
        if !usable || (self.rec.trial != 0 && s.trial < self.rec.trial) {
            self.ignored.states += 1;
            if s.watchdog != 0 && s.trial != 0 && s.trial == self.rec.trial {
                self.rec.watchdog += 1;
            }
            return report;
        }
        if s.trial != self.rec.trial {
            self.open(s.trial);
        }
        let period_ns = self.params.period_ns;
        let Some(c) = self.rec.cycle_of(s, period_ns) else {
            self.ignored.states += 1;
            return report;
        };
        let last = self.cycles as u64 - 1;
        self.rec.reached = Some(self.rec.reached.map_or(c, |r| r.max(c)));
        if c > last {
            self.ignored.states += 1;
            if self.rec.ended_ns.is_some() {
                report = Some(self.finish(FinishCause::LastCycle));
            }
            return report;
        }
        let (m, c) = (self.muscles, c as usize);
        let rec = &mut self.rec;
        rec.tension_n[c * m..(c + 1) * m].copy_from_slice(&s.tension_n[..m]);
        rec.length_m[c * m..(c + 1) * m].copy_from_slice(&s.length_m[..m]);
        rec.masks[c] = s.antagonist_mask;
        if rec.have[c] {
            rec.repeats += 1;
        } else {
            rec.have[c] = true;
            rec.recorded += 1;
        }
        if rec.start_ns.is_none() {
            rec.start_ns = Some(
                s.header
                    .publish_ns
                    .saturating_sub((c as u64).saturating_mul(period_ns)),
            );
            rec.start_source = StartSource::FirstState;
        }
        if self.learns_antagonist() {
            self.frontier.filed(c);
            self.advance_rows(
                self.frontier.ready().end,
                Some(antagonist::LAW_ROWS_PER_STATE),
            );
            self.advance_passes(Some(passes::ROWS_PER_STATE));
        }
        if self.rec.ended_ns.is_some() && c + 1 == self.cycles {
            report = Some(self.finish(FinishCause::LastCycle));
        }
        report
    }

    /// Files one reference of the converter under its trial and cycle, for the slack of each
    /// muscle at the end of the motion. References outside a trial or past the motion's
    /// last cycle are not kept. Does not allocate.
    pub fn on_ref(&mut self, r: &MuscleRef) {
        let (m, c) = (self.muscles, r.cycle as usize);
        if r.trial == 0 || c >= self.cycles || r.count as usize != m {
            return;
        }
        let log = &mut self.work.refs;
        if r.trial != log.trial {
            log.trial = r.trial;
            log.have.fill(false);
        }
        log.length_ref_m[c * m..(c + 1) * m].copy_from_slice(&r.length_ref_m[..m]);
        log.have[c] = true;
        if log.trial == self.rec.trial {
            // A row that ran without this reference runs again with it.
            self.frontier.invalidate(c);
        }
    }

    /// Keeps a vision observation (racket and/or shuttle with its capture time).
    /// Returns whether it held anything valid.
    pub fn on_targets(&mut self, t: &Targets) -> bool {
        let kept = self.vision.push(t);
        if !kept {
            self.ignored.targets += 1;
        }
        kept
    }

    /// A motion event from the converter. STARTED opens the trial's recording and fixes the
    /// motion start time (`header.publish_ns`); ENDED finishes it as soon as the state of
    /// its last cycle is in (or the driver has moved on). Returns the report when this
    /// event finishes a trial. An event for another motion (cycles or period) is an error.
    pub fn on_event(&mut self, e: &MotionEvent) -> Result<Option<TrialReport>, ModifierError> {
        if e.cycles != self.cycles as u64 || e.period_ns != self.params.period_ns {
            return Err(ModifierError::EventMismatch {
                trial: e.trial,
                cycles: e.cycles,
                period_ns: e.period_ns,
                want_cycles: self.cycles as u64,
                want_period_ns: self.params.period_ns,
            });
        }
        let known = e.kind == MotionEventKind::STARTED || e.kind == MotionEventKind::ENDED;
        if !known || e.trial == 0 || e.trial <= self.last_done || e.trial < self.rec.trial {
            self.ignored.events += 1;
            return Ok(None);
        }
        let mut report = None;
        if e.trial != self.rec.trial {
            if self.rec.trial != 0 && self.rec.ended_ns.is_some() {
                report = Some(self.finish(FinishCause::NextTrialStarted));
            }
            self.open(e.trial);
        }
        if e.kind == MotionEventKind::STARTED {
            self.rec.start_ns = Some(e.header.publish_ns);
            self.rec.start_source = StartSource::Event;
        } else {
            self.rec.ended_ns = Some(e.header.publish_ns);
            if self.rec.reached >= Some(self.cycles as u64 - 1) {
                report = Some(self.finish(FinishCause::LastCycle));
            } else if self.rec.driver_elsewhere {
                report = Some(self.finish(FinishCause::DriverMovedOn));
            }
        }
        Ok(report)
    }

    /// Finishes an ended trial whose last state has not come within `end_timeout_ns` of
    /// its ENDED event. Call it periodically with the pipeline clock.
    pub fn poll(&mut self, now_ns: u64) -> Option<TrialReport> {
        let ended = self.rec.ended_ns?;
        if self.rec.trial != 0 && now_ns >= ended.saturating_add(self.params.end_timeout_ns) {
            Some(self.finish(FinishCause::Timeout))
        } else {
            None
        }
    }

    /// Writes the corrections for the next trial: header fields `for_trial`, `muscles`,
    /// `cycles`, `joint_count`, `agonist_valid`, `theta_diff_rad` and `header.trace` (the
    /// frame behind the agonist estimate; zero without one), and the payload (cycle-major
    /// antagonist corrections, m). `header.tick`, `seq` and `publish_ns` are left to the
    /// publisher. Errors before the first trial has finished or on a wrong payload length.
    pub fn fill_corrections(
        &self,
        header: &mut CorrectionsHeader,
        payload: &mut [f64],
    ) -> Result<(), ModifierError> {
        if self.last_done == 0 {
            return Err(ModifierError::NoTrialFinished);
        }
        if payload.len() != self.corrections_len() {
            return Err(ModifierError::PayloadLength {
                got: payload.len(),
                expected: self.corrections_len(),
            });
        }
        payload.copy_from_slice(self.antagonist_total.as_slice());
        header.for_trial = self.last_done + 1;
        header.muscles = self.muscles as u32;
        header.cycles = self.cycles as u64;
        header.joint_count = self.joints as u32;
        header.agonist_valid = u32::from(self.theta_valid);
        header.theta_diff_rad = if self.theta_valid {
            self.theta_total
        } else {
            [0.0; MAX_JOINTS]
        };
        header.header.trace = if self.theta_valid {
            self.agonist_trace
        } else {
            Trace::ZERO
        };
        Ok(())
    }

    fn open(&mut self, trial: u32) {
        if self.rec.trial != 0 {
            self.ignored.aborted_trials += 1;
        }
        self.rec.open(trial);
        self.frontier.reset();
        self.work.passes.reset();
        self.law_error = None;
    }

    /// Whether the open trial's tensions turn into antagonist corrections.
    fn learns_antagonist(&self) -> bool {
        self.params.antagonist_enabled && self.rec.trial >= self.params.antagonist_from_trial
    }

    /// End of a trial: both modifiers, the totals, the report; closes the recording.
    fn finish(&mut self, finished_by: FinishCause) -> TrialReport {
        let (peak, mean) = self.antagonist_tension_stats();
        let antagonist = self.finish_antagonist();
        let agonist = self.finish_agonist();
        let rec = &self.rec;
        let report = TrialReport {
            trial: rec.trial,
            for_trial: rec.trial + 1,
            finished_by,
            cycles: self.cycles as u64,
            recorded_cycles: rec.recorded,
            repeated_samples: rec.repeats,
            watchdog_samples: rec.watchdog,
            start_source: rec.start_source,
            start_ns: rec.start_ns,
            peak_antagonist_tension_n: peak,
            mean_antagonist_tension_n: mean,
            antagonist,
            agonist,
            agonist_valid: self.theta_valid,
        };
        self.last_done = self.rec.trial;
        self.rec.trial = 0;
        self.rec.ended_ns = None;
        report
    }
}
