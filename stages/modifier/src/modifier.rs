//! Recording a trial and turning it into the next trial's corrections.

use glam::DVec3;
use myoflow_model::dynamics::needed_tensions_along;
use myoflow_model::laws::internal::InternalForce;
use myoflow_model::laws::{
    AntagonistRecorder, CorrectionTrajectory, LawError, PoseHold, Role, antagonist_corrections,
    fit_racket_error, moving_average, position_error, roles_from_mask, theta_diff,
};
use myoflow_model::{Kinematics, Motion, Robot, wire_fit};
use myoflow_schema::{
    CorrectionsHeader, MAX_JOINTS, MotionEvent, MotionEventKind, MuscleRef, MuscleState, Targets,
    Trace,
};
use nalgebra::DMatrix;

use crate::error::ModifierError;
use crate::frontier::Frontier;
use crate::params::{ModifierParams, RacketEstimate};
use crate::report::{
    AgonistEstimate, AgonistOutcome, AgonistSkip, AntagonistOutcome, AntagonistSkip, FinishCause,
    StartSource, TrialReport,
};
use crate::vision::{RacketAt, VisionLog};

/// The open trial's record, indexed by cycle.
#[derive(Debug, Clone)]
struct Recording {
    /// Trial being recorded; 0 = none open.
    trial: u32,
    /// Measured tension, N, cycle-major.
    tension_n: Vec<f64>,
    /// Measured wire length L, m, cycle-major.
    length_m: Vec<f64>,
    /// Antagonist mask per cycle, as the driver reported it.
    masks: Vec<u32>,
    have: Vec<bool>,
    recorded: u64,
    repeats: u64,
    /// States of the open trial during the driver's watchdog (not recorded).
    watchdog: u64,
    start_ns: Option<u64>,
    start_source: StartSource,
    /// Publish time of the ENDED event, once seen.
    ended_ns: Option<u64>,
    /// The newest muscle state belonged to another trial than this one.
    driver_elsewhere: bool,
    /// Sensor sample time of the motion's cycle 0, ns, from the trial's first state: the
    /// states are filed by their sample time from it (see [`Recording::cycle_of`]).
    anchor_ns: Option<u64>,
    /// The latest cycle a state was filed at or past (the motion's time has reached it).
    reached: Option<u64>,
}

impl Recording {
    fn new(cycles: usize, muscles: usize) -> Self {
        Self {
            trial: 0,
            tension_n: vec![0.0; cycles * muscles],
            length_m: vec![0.0; cycles * muscles],
            masks: vec![0; cycles],
            have: vec![false; cycles],
            recorded: 0,
            repeats: 0,
            watchdog: 0,
            start_ns: None,
            start_source: StartSource::Unknown,
            ended_ns: None,
            driver_elsewhere: false,
            anchor_ns: None,
            reached: None,
        }
    }

    fn open(&mut self, trial: u32) {
        self.trial = trial;
        self.have.fill(false);
        self.recorded = 0;
        self.repeats = 0;
        self.watchdog = 0;
        self.start_ns = None;
        self.start_source = StartSource::Unknown;
        self.ended_ns = None;
        self.driver_elsewhere = false;
        self.anchor_ns = None;
        self.reached = None;
    }

    /// The motion cycle a state's tensions were measured in: its sensor sample time
    /// (`header.trace.origin_capture_ns`) in control periods from the trial's first sample,
    /// rounded to the nearest; `None` for a sample before cycle 0.
    ///
    /// Why time and not the cycle of the reference in use: in real time the converter's and
    /// the boards' 1 kHz clocks are not phase-locked, so the driver now and then sees one
    /// reference at two readings and skips the next. Filing by that label left a cycle
    /// without a state for each skip (99.5 % coverage); the boards' samples are one per
    /// period on their own clock, so filed by time each cycle gets one. The anchor is the
    /// first state's sample time less its label's cycles: in lockstep, where each state is
    /// sampled exactly `cycle` periods after the motion start, both give the same cycle.
    /// A backend that does not stamp its samples (time 0) is filed by the label.
    fn cycle_of(&mut self, s: &MuscleState, period_ns: u64) -> Option<u64> {
        let t = s.header.trace.origin_capture_ns;
        if t == 0 || period_ns == 0 {
            return Some(s.cycle);
        }
        let anchor = *self
            .anchor_ns
            .get_or_insert_with(|| t.saturating_sub(s.cycle.saturating_mul(period_ns)));
        let since = (t + period_ns / 2).checked_sub(anchor)?;
        Some(since / period_ns)
    }
}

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

/// What the antagonist law (per cycle, as the states come in) and the end of a motion need,
/// allocated with the modifier so that the laws run without allocating: the model at each
/// cycle's planned pose, the law rows, the internal-force law's and the pose hold's
/// workspaces, the trial's references (for the slack) and the racket's errors.
#[derive(Debug, Clone)]
struct TrialEndWork {
    robot: Robot,
    kin: Kinematics,
    /// Planned joint angles, rad, cycle-major (`cycle * joints + j`).
    q_plan: Vec<f64>,
    /// Each muscle's Eq. (2) gain k, N/m.
    stiffness_n_per_m: Vec<f64>,
    g: DMatrix<f64>,
    solver: PoseHold,
    /// Compensation per cycle, then its moving average, m, cycle-major.
    raw_m: Vec<f64>,
    smooth_m: Vec<f64>,
    /// The recorded cycle each cycle's tensions come from (missing ones take the last).
    source: Vec<usize>,
    /// The antagonist law's row per cycle (Eq. (1), or the internal-force law's
    /// corrections), m, cycle-major: computed as the states come in ([`Frontier`]).
    rows_m: Vec<f64>,
    /// Per cycle: whether its row knew the reference (the internal-force law's slack).
    referenced: Vec<bool>,
    /// The racket's model error per observation, (s from the hit, m), for the fit;
    /// room for every observation the vision ring holds.
    racket_errors: Vec<(f64, DVec3)>,
    /// A pose, rad (joints).
    q: Vec<f64>,
    /// The tension the plan needs per cycle, N, cycle-major; empty without
    /// the role-gated law's `need_threshold` ([`myoflow_model::dynamics::needed_tensions_along`]).
    need_n: Vec<f64>,
    /// One cycle's tensions less what the plan needs above T_threshold, N: what Eq. (1)
    /// sees with the role-gated law's `need_threshold`.
    above_need_n: Vec<f64>,
    /// The internal-force law's workspace ([`myoflow_model::laws::internal`]).
    internal: InternalForce,
    /// Each muscle's offset tension, N.
    t_offset_n: Vec<f64>,
    /// One cycle's signed Eq. (2) spring, `T_offset + k (L - L_ref)`, N.
    spring_n: Vec<f64>,
    /// The references of the trial being recorded, by their cycle.
    refs: RefLog,
}

/// The converter's references of one trial, m, cycle-major, filed by their cycle: with the
/// measured wire lengths they give each muscle's slack (Eq. (2)'s spring with its sign).
#[derive(Debug, Clone)]
struct RefLog {
    trial: u32,
    length_ref_m: Vec<f64>,
    have: Vec<bool>,
}

impl TrialEndWork {
    fn new(
        robot: &Robot,
        motion: &Motion,
        cycles: usize,
        period_ns: u64,
        vision_capacity: usize,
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
            g: DMatrix::zeros(m, n),
            solver: PoseHold::new(m, n),
            raw_m: vec![0.0; cycles * m],
            smooth_m: vec![0.0; cycles * m],
            source: vec![0; cycles],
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

    /// Poses the model at cycle `c` of the plan with `theta_rad` added to its first joints
    /// (the agonist correction the trial played); false past the motion.
    fn pose_at(&mut self, c: usize, theta_rad: &[f64]) -> bool {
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
    fn racket_at(&mut self, c: usize, theta_rad: &[f64]) -> Option<DVec3> {
        self.pose_at(c, theta_rad)
            .then(|| self.kin.racket_face_center(&self.robot))
    }

    /// The model's racket Jacobian at that pose, m/rad, into `j`; false (and `j` untouched)
    /// past the motion.
    fn racket_jacobian_at(&mut self, c: usize, theta_rad: &[f64], j: &mut DMatrix<f64>) -> bool {
        let posed = self.pose_at(c, theta_rad);
        if posed {
            self.kin.racket_jacobian(&self.robot, j);
        }
        posed
    }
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
        let mut work = TrialEndWork::new(
            robot,
            motion,
            cycles,
            params.period_ns,
            params.vision_capacity,
        );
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
            self.advance_rows(self.frontier.ready().end);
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
        self.law_error = None;
    }

    /// Whether the open trial's tensions turn into antagonist corrections.
    fn learns_antagonist(&self) -> bool {
        self.params.antagonist_enabled && self.rec.trial >= self.params.antagonist_from_trial
    }

    /// Computes the law rows from the frontier up to cycle `to` (exclusive), each from its
    /// source cycle's state ([`Frontier`]); a failed row is kept in `law_error`.
    fn advance_rows(&mut self, to: usize) {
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
    fn law_row(&mut self, c: usize, source: usize) -> Result<bool, LawError> {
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

    fn antagonist_tension_stats(&self) -> (f64, f64) {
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

    fn finish_antagonist(&mut self) -> AntagonistOutcome {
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
        let internal = self.params.antagonist.law.internal_force().is_some();
        let mut filled = 0u64;
        let mut unreferenced = 0u64;
        self.recorder.clear();
        for c in 0..self.cycles {
            filled += u64::from(!self.rec.have[c]);
            unreferenced += u64::from(internal && !self.work.referenced[c]);
            if let Err(e) = self
                .recorder
                .record_corrections(&self.work.rows_m[c * m..(c + 1) * m])
            {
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
            filled_cycles: filled,
            unreferenced_cycles: unreferenced,
            end_cycles,
        }
    }

    /// Cycle `c`'s row from the internal-force law, with the tensions and wire lengths
    /// measured at cycle `source` and the model at the cycle's planned pose.
    /// Returns whether the cycle's reference was known (without it a slack muscle's slack
    /// is not, and it is left as measured).
    fn internal_cycle(&mut self, c: usize, source: usize) -> Result<bool, LawError> {
        let (m, n) = (self.muscles, self.joints);
        let h = &mut self.work;
        h.kin.update(&h.robot, &h.q_plan[c * n..(c + 1) * n]);
        h.kin.muscle_jacobian(&h.robot, &mut h.g);
        let tensions = &self.rec.tension_n[source * m..(source + 1) * m];
        let spring = if h.refs.trial == self.rec.trial && h.refs.have[source] {
            let lengths = &self.rec.length_m[source * m..(source + 1) * m];
            let refs = &h.refs.length_ref_m[source * m..(source + 1) * m];
            for i in 0..m {
                h.spring_n[i] = h.t_offset_n[i] + h.stiffness_n_per_m[i] * (lengths[i] - refs[i]);
            }
            Some(&h.spring_n[..])
        } else {
            None
        };
        let referenced = spring.is_some();
        h.internal.corrections(
            &h.g,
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
    fn pose_hold(&mut self, trajectory: &mut CorrectionTrajectory) -> Result<f64, LawError> {
        let (m, n) = (self.muscles, self.joints);
        let h = &mut self.work;
        for c in 0..self.cycles {
            let source = h.source[c];
            roles_from_mask(self.rec.masks[source], &mut self.roles);
            h.kin.update(&h.robot, &h.q_plan[c * n..(c + 1) * n]);
            h.kin.muscle_jacobian(&h.robot, &mut h.g);
            let correction = trajectory.cycle(c).ok_or(LawError::LengthMismatch {
                item: "modifier::pose_hold",
                arg: "trajectory",
                got: trajectory.cycles(),
                expected: self.cycles,
            })?;
            h.solver.compensate(
                &h.g,
                &h.stiffness_n_per_m,
                &self.rec.tension_n[source * m..(source + 1) * m],
                &self.roles,
                correction,
                &self.params.antagonist,
                &mut h.raw_m[c * m..(c + 1) * m],
            )?;
        }
        moving_average(
            &h.raw_m,
            m,
            self.params.antagonist.window_cycles,
            &mut h.smooth_m,
        )?;
        let mut max = 0.0f64;
        for (d, &s) in trajectory.as_mut_slice().iter_mut().zip(&h.smooth_m) {
            *d += s;
            max = max.max(s);
        }
        Ok(max)
    }

    fn finish_agonist(&mut self) -> AgonistOutcome {
        let outcome = self.estimate_agonist();
        match &outcome {
            Ok((est, trace)) => {
                let n = self.joints;
                if self.params.accumulate_agonist && self.theta_valid {
                    for (t, d) in self.theta_total[..n].iter_mut().zip(&est.theta_diff_rad) {
                        *t += d;
                    }
                } else {
                    self.theta_total = est.theta_diff_rad;
                }
                self.theta_valid = true;
                self.agonist_trace = *trace;
            }
            Err(_) if !self.params.accumulate_agonist => {
                self.theta_valid = false;
                self.theta_total = [0.0; MAX_JOINTS];
            }
            Err(_) => {}
        }
        match outcome {
            Ok((est, _)) => AgonistOutcome::Computed(est),
            Err(skip) => AgonistOutcome::Skipped(skip),
        }
    }

    fn estimate_agonist(&mut self) -> Result<(AgonistEstimate, Trace), AgonistSkip> {
        let p = &self.params;
        if !p.agonist_enabled {
            return Err(AgonistSkip::Disabled);
        }
        if self.rec.trial < p.agonist_from_trial {
            return Err(AgonistSkip::BeforeFirstTrial {
                from: p.agonist_from_trial,
            });
        }
        if self.rec.trial > p.agonist_until_trial {
            return Err(AgonistSkip::AfterLastTrial {
                until: p.agonist_until_trial,
            });
        }
        let offset = self.hit_offset_ns.ok_or(AgonistSkip::NoHitTime)?;
        let start = self.rec.start_ns.ok_or(AgonistSkip::NoStartTime)?;
        let hit_ns = start.saturating_add(offset);
        let from_ns = hit_ns.saturating_sub(p.shuttle_window_ns);
        let (shuttle_m, shuttle_samples) = self
            .vision
            .shuttle_at_rest(from_ns, hit_ns, p.shuttle_moved_m)
            .ok_or(AgonistSkip::NoShuttle {
                from_ns,
                to_ns: hit_ns,
            })?;
        let (racket, racket_frames) = match p.racket_estimate {
            RacketEstimate::Bracket => (
                self.vision.racket_closest(
                    shuttle_m,
                    hit_ns,
                    p.racket_search_ns,
                    p.max_bracket_gap_ns,
                )?,
                0,
            ),
            RacketEstimate::ModelError => self.racket_from_model(shuttle_m, start, hit_ns)?,
        };
        let p = &self.params;
        let p_diff_m: DVec3 = position_error(shuttle_m, racket.position_m);
        let at_closest = p.jacobian_at_closest
            && racket.time_ns >= start
            && self.work.racket_jacobian_at(
                ((racket.time_ns - start) / p.period_ns) as usize,
                &self.theta_total[..self.joints],
                &mut self.j_closest,
            );
        let p = &self.params;
        let mut theta_diff_rad = [0.0; MAX_JOINTS];
        let info = theta_diff(
            if at_closest {
                &self.j_closest
            } else {
                &self.j_hit
            },
            p_diff_m,
            &p.agonist,
            &mut theta_diff_rad[..self.joints],
        )
        .map_err(AgonistSkip::Law)?;
        Ok((
            AgonistEstimate {
                hit_ns,
                closest_ns: racket.time_ns,
                racket_m: racket.position_m,
                racket_bracket_ns: racket.bracket_ns,
                racket_frames: u32::try_from(racket_frames).unwrap_or(u32::MAX),
                shuttle_m,
                shuttle_samples: u32::try_from(shuttle_samples).unwrap_or(u32::MAX),
                p_diff_m,
                theta_diff_rad,
                rank: info.rank,
                limit_scale: info.limit_scale,
            },
            racket.trace,
        ))
    }

    /// The racket at its closest approach to the shuttle from the model and the racket's
    /// model error: each observation captured during the motion is compared with the
    /// model's racket at the commanded pose of its cycle (the plan plus the agonist
    /// correction this trial played), the errors are fitted by
    /// [`fit_racket_error`] around the hit, and the model's racket track plus the fitted
    /// error is searched cycle by cycle within `racket_search_ns` of the hit. Returns it
    /// and the number of frames the fit used. Allocates nothing (start-up buffers).
    fn racket_from_model(
        &mut self,
        shuttle_m: DVec3,
        start_ns: u64,
        hit_ns: u64,
    ) -> Result<(RacketAt, usize), AgonistSkip> {
        let period = self.params.period_ns;
        let mut theta = [0.0; MAX_JOINTS];
        if self.theta_valid {
            theta = self.theta_total;
        }
        let theta = &theta[..self.joints];
        let window_ns = (self.params.racket_error.window_s * 1e9) as u64;
        let h = &mut self.work;
        h.racket_errors.clear();
        let (mut first, mut last) = (u64::MAX, 0u64);
        let mut nearest: Option<(u64, Trace)> = None;
        for (t, seen, trace) in self.vision.rackets() {
            if t < start_ns || t.abs_diff(hit_ns) > window_ns {
                continue;
            }
            let c = ((t - start_ns) as f64 / period as f64).round() as usize;
            if h.racket_errors.len() == h.racket_errors.capacity() {
                break;
            }
            let Some(model) = h.racket_at(c, theta) else {
                continue;
            };
            h.racket_errors
                .push(((t as f64 - hit_ns as f64) / 1e9, seen - model));
            first = first.min(t);
            last = last.max(t);
            if nearest.is_none_or(|(n, _)| t.abs_diff(hit_ns) < n.abs_diff(hit_ns)) {
                nearest = Some((t, trace));
            }
        }
        let fit = fit_racket_error(h.racket_errors.iter().copied(), &self.params.racket_error)
            .map_err(AgonistSkip::Law)?;
        let (Some(fit), Some((_, trace))) = (fit, nearest) else {
            return Err(AgonistSkip::NoRacketNear { hit_ns, window_ns });
        };
        let search = self.params.racket_search_ns;
        let lo = hit_ns.saturating_sub(search).max(start_ns);
        let hi = hit_ns.saturating_add(search);
        let mut best: Option<(f64, u64, DVec3)> = None;
        let mut t = lo;
        while t <= hi {
            let c = ((t - start_ns) / period) as usize;
            let Some(model) = h.racket_at(c, theta) else {
                break;
            };
            let p = model + fit.at((t as f64 - hit_ns as f64) / 1e9);
            let d = (shuttle_m - p).length();
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, t, p));
            }
            t += period;
        }
        let (_, time_ns, position_m) =
            best.ok_or(AgonistSkip::NoRacketNear { hit_ns, window_ns })?;
        Ok((
            RacketAt {
                position_m,
                time_ns,
                bracket_ns: [first, last],
                trace,
            },
            fit.frames,
        ))
    }
}
