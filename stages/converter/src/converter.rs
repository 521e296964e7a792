//! The converter's schedule (lead-in, trials, pauses) and its per-cycle reference.

use myoflow_model::kinematics::muscle_lengths_along;
use myoflow_model::laws::{
    Role, agonist_length_corrections, classify, mask_from_roles, roles_from_mask,
};
use myoflow_model::{EstimateReport, JointEstimator, Kinematics, Motion, Robot, wire_fit};
use myoflow_schema::{
    CorrectionsHeader, Header, MotionEvent, MotionEventKind, MuscleRef, MuscleState, Trace,
};
use nalgebra::DMatrix;

use crate::corrections::{CorrectionSet, CorrectionsDisposition, validate};
use crate::error::ConverterError;
use crate::params::ConverterParams;

/// Where the converter is in its schedule (what the *next* step will publish).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Holding the first pose before `next_trial` (the lead-in when it is 1, a pause
    /// otherwise); `elapsed` hold cycles so far.
    Waiting { next_trial: u32, elapsed: u64 },
    /// Playing `cycle` of `trial`.
    Playing { trial: u32, cycle: u64 },
    /// Every trial played; holding the last pose.
    Done,
}

/// What one step produced besides the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// STARTED with cycle 0 of a trial, ENDED with its last cycle, to publish now.
    pub event: Option<MotionEvent>,
    /// Every trial has been played (stays true from the step of the last cycle on).
    pub done: bool,
}

/// The converter for one robot and one motion. See the crate documentation.
#[derive(Debug, Clone)]
pub struct Converter {
    robot: Robot,
    params: ConverterParams,
    muscles: usize,
    cycles: usize,
    period_s: f64,
    /// l(q_ref(cycle)), m, cycle-major.
    l_model: Vec<f64>,
    /// Antagonist mask per cycle, from the uncorrected model lengths.
    masks: Vec<u32>,
    estimator: JointEstimator,
    theta_hat: Vec<f64>,
    last_estimate: Option<EstimateReport>,
    /// Header (seq, publish time) of the last state estimated from, to skip repeats.
    last_state_stamp: Option<(u64, u64)>,
    state_trace: Trace,
    scratch: Scratch,
    pending: CorrectionSet,
    active: CorrectionSet,
    /// The reference sent last cycle, m.
    last_out: Vec<f64>,
    /// The reference a pause starts from (the last one of the trial before), m.
    hold_from: Vec<f64>,
    phase: Phase,
    last_started: u32,
}

impl Converter {
    /// Precomputes the model reference and the roles of the whole motion and allocates
    /// everything the steps need.
    pub fn new(
        robot: &Robot,
        motion: &Motion,
        params: ConverterParams,
    ) -> Result<Self, ConverterError> {
        wire_fit::check(robot, motion)?;
        let (m, n) = (robot.muscle_count(), robot.dof());
        if params.period_ns == 0 {
            return Err(ConverterError::Param {
                param: "period_ns",
                problem: "must be > 0 ns".into(),
            });
        }
        if !(params.dead_band_m_per_s.is_finite() && params.dead_band_m_per_s >= 0.0) {
            return Err(ConverterError::Param {
                param: "dead_band_m_per_s",
                problem: format!(
                    "must be finite and >= 0 m/s, got {}",
                    params.dead_band_m_per_s
                ),
            });
        }
        let period_s = params.period_ns as f64 / 1e9;
        let cycles = wire_fit::motion_cycles(motion, params.period_ns)?;

        let l_model = muscle_lengths_along(robot, motion, cycles, params.period_ns);
        // Cycle 0 follows the hold of the first pose, so its "previous" reference is itself:
        // all agonist, as laws::roles::classify documents for a first cycle.
        let mut masks = vec![0u32; cycles];
        let mut roles = vec![Role::Agonist; m];
        for c in 1..cycles {
            classify(
                &l_model[(c - 1) * m..c * m],
                &l_model[c * m..(c + 1) * m],
                period_s,
                params.dead_band_m_per_s,
                &mut roles,
            )?;
            masks[c] = mask_from_roles(&roles);
        }
        roles.fill(Role::Agonist);

        let mut q = vec![0.0; n];
        motion.sample(0.0, &mut q);
        Ok(Self {
            estimator: JointEstimator::new(robot, params.estimator),
            theta_hat: q,
            last_estimate: None,
            last_state_stamp: None,
            state_trace: Trace::ZERO,
            scratch: Scratch {
                kin_hat: Kinematics::new(robot),
                g: DMatrix::zeros(m, n),
                roles,
                agonist_m: vec![0.0; m],
                failures: 0,
            },
            pending: CorrectionSet::empty(cycles, m, n),
            active: CorrectionSet::empty(cycles, m, n),
            last_out: vec![0.0; m],
            hold_from: vec![0.0; m],
            phase: Phase::Waiting {
                next_trial: 1,
                elapsed: 0,
            },
            last_started: 0,
            robot: robot.clone(),
            params,
            muscles: m,
            cycles,
            period_s,
            l_model,
            masks,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &ConverterParams {
        &self.params
    }

    /// Cycles per trial.
    pub fn cycles(&self) -> u64 {
        self.cycles as u64
    }

    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// What the next step publishes.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The current joint estimate theta_hat, rad (starts at the motion's first pose).
    pub fn theta_hat(&self) -> &[f64] {
        &self.theta_hat
    }

    /// What the last estimation did, if one ran.
    pub fn last_estimate(&self) -> Option<&EstimateReport> {
        self.last_estimate.as_ref()
    }

    /// The trial whose corrections are being played (`None`: the current or last trial plays
    /// without corrections).
    pub fn corrections_in_use(&self) -> Option<u32> {
        (self.active.for_trial != 0).then_some(self.active.for_trial)
    }

    /// Cycles where the agonist correction could not be computed (non-finite Jacobian) and
    /// was left out, since start.
    pub fn agonist_failures(&self) -> u64 {
        self.scratch.failures
    }

    /// Takes the modifier's corrections for trial `header.for_trial`, checking their shape
    /// (muscles, cycles, payload length, joint count) and that every value is finite, and
    /// copies them (not the hot path: once per trial). A message for a trial that has
    /// already started is dropped ([`CorrectionsDisposition::Late`]); otherwise it replaces
    /// any earlier queued one.
    pub fn apply_corrections(
        &mut self,
        header: &CorrectionsHeader,
        payload: &[f64],
    ) -> Result<CorrectionsDisposition, ConverterError> {
        // Shape first, so a malformed message is reported even when it is also late.
        validate(header, payload, self.cycles, self.muscles, self.robot.dof())?;
        if header.for_trial <= self.last_started {
            return Ok(CorrectionsDisposition::Late {
                for_trial: header.for_trial,
                started: self.last_started,
            });
        }
        self.pending.copy_validated(header, payload);
        Ok(CorrectionsDisposition::Queued {
            for_trial: header.for_trial,
        })
    }

    /// One control cycle: writes the reference for this cycle into `out`.
    ///
    /// `state`: the newest muscle state from the motor driver, if any; it warm-starts the
    /// joint estimate (skipped when it is the same sample as last time). Writes every field
    /// of `out` except `header.tick` and `header.seq` (the publisher's): `publish_ns =
    /// now_ns`, `trace` = the trace of the newest state used (the sensor sample behind
    /// theta_hat). While no trial plays, `trial` is 0 and the lengths hold the first pose
    /// (the last pose after the final trial). Does not allocate.
    pub fn step(
        &mut self,
        now_ns: u64,
        state: Option<&MuscleState>,
        out: &mut MuscleRef,
    ) -> StepOutput {
        if let Some(s) = state {
            self.update_estimate(s);
        }
        if let Phase::Waiting {
            next_trial,
            elapsed,
        } = self.phase
        {
            let p = &self.params;
            let hold = if next_trial == 1 {
                p.lead_in_cycles
            } else {
                p.pause_cycles
            };
            let have = self.pending.for_trial == next_trial;
            let may_start = next_trial == 1 || have || elapsed >= hold + p.max_wait_cycles;
            if elapsed >= hold && may_start {
                self.start_trial(next_trial);
            }
        }
        let m = self.muscles;
        out.header.publish_ns = now_ns;
        out.header.trace = self.state_trace;
        out.count = m as u32;
        out.reserved = 0;
        out.length_ref_m[m..].fill(0.0);
        match self.phase {
            Phase::Waiting {
                next_trial,
                elapsed,
            } => {
                self.write_hold(next_trial, elapsed, out);
                self.phase = Phase::Waiting {
                    next_trial,
                    elapsed: elapsed + 1,
                };
                StepOutput {
                    event: None,
                    done: false,
                }
            }
            Phase::Playing { trial, cycle } => {
                self.write_cycle(trial, cycle as usize, out);
                let last = cycle as usize + 1 == self.cycles;
                let event = if cycle == 0 {
                    Some(self.event(now_ns, MotionEventKind::STARTED, trial))
                } else if last {
                    Some(self.event(now_ns, MotionEventKind::ENDED, trial))
                } else {
                    None
                };
                self.phase = if !last {
                    Phase::Playing {
                        trial,
                        cycle: cycle + 1,
                    }
                } else if self.params.trials != 0 && trial >= self.params.trials {
                    Phase::Done
                } else {
                    Phase::Waiting {
                        next_trial: trial + 1,
                        elapsed: 0,
                    }
                };
                StepOutput {
                    event,
                    done: self.phase == Phase::Done,
                }
            }
            Phase::Done => {
                let last = self.cycles - 1;
                out.length_ref_m[..m].copy_from_slice(&self.l_model[last * m..(last + 1) * m]);
                (out.trial, out.cycle, out.antagonist_mask) = (0, 0, 0);
                StepOutput {
                    event: None,
                    done: true,
                }
            }
        }
    }

    fn update_estimate(&mut self, s: &MuscleState) {
        let m = self.muscles;
        if s.count as usize != m {
            return;
        }
        let stamp = (s.header.seq, s.header.publish_ns);
        if stamp != (0, 0) && self.last_state_stamp == Some(stamp) {
            return;
        }
        self.last_state_stamp = Some(stamp);
        self.state_trace = s.header.trace;
        let report = self.estimator.estimate(
            &self.robot,
            &s.length_m[..m],
            Some(&s.tension_n[..m]),
            &mut self.theta_hat,
        );
        self.last_estimate = Some(report);
    }

    fn start_trial(&mut self, trial: u32) {
        if self.pending.for_trial == trial {
            std::mem::swap(&mut self.pending, &mut self.active);
            self.pending.for_trial = 0;
        } else {
            self.active.for_trial = 0;
        }
        self.last_started = trial;
        self.phase = Phase::Playing { trial, cycle: 0 };
    }

    /// The first pose before the first trial. Between trials, a smooth move from the last
    /// reference sent to the next trial's first reference *with its corrections* (once they
    /// have arrived), so that neither the end of the motion nor the start of a corrected one
    /// steps the motor driver: a muscle the antagonist modifier loosens is loosened before
    /// the motion starts, not at its first cycle.
    fn write_hold(&mut self, next_trial: u32, elapsed: u64, out: &mut MuscleRef) {
        let m = self.muscles;
        let o = &mut out.length_ref_m[..m];
        o.copy_from_slice(&self.l_model[..m]);
        if next_trial > 1 {
            if elapsed == 0 {
                self.hold_from.copy_from_slice(&self.last_out);
            }
            if self.pending.for_trial == next_trial {
                let mask = self.masks[0];
                add_corrections(
                    &self.pending,
                    0,
                    mask,
                    &self.robot,
                    &self.theta_hat,
                    &mut self.scratch,
                    o,
                );
            }
            let p = self.params.pause_cycles.max(1);
            let x = ((elapsed + 1) as f64 / p as f64).min(1.0);
            let f = x * x * (3.0 - 2.0 * x);
            for (o, &a) in o.iter_mut().zip(&self.hold_from) {
                *o = a + f * (*o - a);
            }
        }
        self.last_out.copy_from_slice(o);
        (out.trial, out.cycle, out.antagonist_mask) = (0, 0, 0);
    }

    fn write_cycle(&mut self, trial: u32, c: usize, out: &mut MuscleRef) {
        let m = self.muscles;
        let mask = self.masks[c];
        let o = &mut out.length_ref_m[..m];
        o.copy_from_slice(&self.l_model[c * m..(c + 1) * m]);
        if self.active.for_trial == trial {
            add_corrections(
                &self.active,
                c,
                mask,
                &self.robot,
                &self.theta_hat,
                &mut self.scratch,
                o,
            );
        }
        self.last_out.copy_from_slice(o);
        out.trial = trial;
        out.cycle = c as u64;
        out.antagonist_mask = mask;
    }

    fn event(&self, now_ns: u64, kind: MotionEventKind, trial: u32) -> MotionEvent {
        MotionEvent {
            header: Header {
                publish_ns: now_ns,
                ..Header::ZERO
            },
            kind,
            trial,
            cycles: self.cycles as u64,
            period_ns: self.params.period_ns,
        }
    }
}

/// The buffers the agonist correction is computed in, allocated once, and how often it
/// could not be computed.
#[derive(Debug, Clone)]
struct Scratch {
    kin_hat: Kinematics,
    g: DMatrix<f64>,
    roles: Vec<Role>,
    agonist_m: Vec<f64>,
    failures: u64,
}

/// Adds `set`'s corrections for cycle `c` to `o`: the antagonist lengths, and the agonist
/// ones G(theta_hat) theta_diff on the muscles that are agonists at that cycle (`mask`).
fn add_corrections(
    set: &CorrectionSet,
    c: usize,
    mask: u32,
    robot: &Robot,
    theta_hat: &[f64],
    s: &mut Scratch,
    o: &mut [f64],
) {
    let m = o.len();
    for (o, &a) in o.iter_mut().zip(&set.antagonist_m[c * m..(c + 1) * m]) {
        *o += a;
    }
    if !set.agonist_valid {
        return;
    }
    roles_from_mask(mask, &mut s.roles);
    s.kin_hat.update(robot, theta_hat);
    s.kin_hat.muscle_jacobian(robot, &mut s.g);
    match agonist_length_corrections(&s.g, &set.theta_diff_rad, &s.roles, &mut s.agonist_m) {
        Ok(()) => {
            for (o, &d) in o.iter_mut().zip(s.agonist_m.iter()) {
                *o += d;
            }
        }
        Err(_) => s.failures += 1,
    }
}
