//! The experiments' numbers, computed from a recording: per trial (one motion or swing) the
//! tensions split by role and the hand's tracking error. Pure functions of the recorded
//! messages: no I/O, no clock.
//!
//! A trial is what the converter's motion events delimit: STARTED (published with cycle 0)
//! gives its start on the pipeline clock, its cycle count and control period. Muscle states
//! and references belong to a trial by their own `trial` and `cycle` fields; world states
//! and vision targets by time, inside `[start, start + (cycles - 1) period]`.

use crate::record::Recording;
use glam::DVec3;
use myoflow_schema::{
    MAX_MUSCLES, MotionEvent, MotionEventKind, MuscleRef, MuscleState, Service, Targets, WorldState,
};
use serde::Serialize;

/// Why a recording cannot be analysed.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    #[error("the recording has no STARTED motion event: no motion was played")]
    NoTrial,
    #[error("trial {trial}: STARTED says {cycles} cycles of {period_ns} ns, which is no motion")]
    BadEvent {
        trial: u32,
        cycles: u64,
        period_ns: u64,
    },
    #[error("trial {trial}: the recording has no muscle state of the trial")]
    NoStates { trial: u32 },
}

/// One trial's messages, indexed by cycle where the message has one.
#[derive(Debug, Clone)]
pub struct TrialData {
    /// Trial number, from 1.
    pub trial: u32,
    /// Publish time of the STARTED event (cycle 0), ns on the pipeline clock.
    pub start_ns: u64,
    /// Cycles of the motion, count.
    pub cycles: u64,
    /// Control period, ns.
    pub period_ns: u64,
    /// The driver's muscle state of each cycle (the last one published for it; states under
    /// the driver's watchdog are left out, as the modifier does).
    pub states: Vec<Option<MuscleState>>,
    /// The converter's reference of each cycle.
    pub refs: Vec<Option<MuscleRef>>,
    /// Ground truth published during the trial, in order.
    pub world: Vec<WorldState>,
    /// Vision's targets captured during the trial, in order.
    pub targets: Vec<Targets>,
}

impl TrialData {
    /// Time of cycle `c` after the start, s.
    pub fn cycle_time_s(&self, c: usize) -> f64 {
        c as f64 * self.period_ns as f64 * 1e-9
    }

    /// Time of pipeline instant `ns` after the start, s (negative before it).
    pub fn time_s(&self, ns: u64) -> f64 {
        (ns as f64 - self.start_ns as f64) * 1e-9
    }

    /// The last instant of the trial, ns on the pipeline clock.
    pub fn end_ns(&self) -> u64 {
        self.start_ns + self.cycles.saturating_sub(1) * self.period_ns
    }
}

/// Splits a recording into its trials, in trial order. A repeated STARTED of the same trial
/// counts once (the first); a trial without any muscle state is an error, since every number
/// below needs them.
pub fn trials(rec: &Recording) -> Result<Vec<TrialData>, MetricsError> {
    let mut out: Vec<TrialData> = Vec::new();
    for e in rec
        .of(Service::MotionEvent)
        .filter_map(|m| m.decode::<MotionEvent>())
    {
        if e.kind != MotionEventKind::STARTED || out.iter().any(|t| t.trial == e.trial) {
            continue;
        }
        // Longer than an hour of 1 kHz cycles is a corrupt event, not a motion.
        if e.cycles == 0 || e.period_ns == 0 || e.cycles > 3_600_000 {
            return Err(MetricsError::BadEvent {
                trial: e.trial,
                cycles: e.cycles,
                period_ns: e.period_ns,
            });
        }
        let n = e.cycles as usize;
        out.push(TrialData {
            trial: e.trial,
            start_ns: e.header.publish_ns,
            cycles: e.cycles,
            period_ns: e.period_ns,
            states: vec![None; n],
            refs: vec![None; n],
            world: Vec::new(),
            targets: Vec::new(),
        });
    }
    if out.is_empty() {
        return Err(MetricsError::NoTrial);
    }
    out.sort_by_key(|t| t.trial);
    let index = |out: &[TrialData], trial: u32| out.iter().position(|t| t.trial == trial);
    for s in rec
        .of(Service::MuscleState)
        .filter_map(|m| m.decode::<MuscleState>())
    {
        if s.trial == 0 || s.watchdog != 0 {
            continue;
        }
        if let Some(k) = index(&out, s.trial)
            && let Some(slot) = out[k].states.get_mut(s.cycle as usize)
        {
            *slot = Some(s);
        }
    }
    for r in rec
        .of(Service::MuscleRef)
        .filter_map(|m| m.decode::<MuscleRef>())
    {
        if let Some(k) = index(&out, r.trial)
            && let Some(slot) = out[k].refs.get_mut(r.cycle as usize)
        {
            *slot = Some(r);
        }
    }
    for w in rec
        .of(Service::WorldState)
        .filter_map(|m| m.decode::<WorldState>())
    {
        let t = w.header.publish_ns;
        if let Some(trial) = out.iter_mut().find(|d| t >= d.start_ns && t <= d.end_ns()) {
            trial.world.push(w);
        }
    }
    for v in rec
        .of(Service::Targets)
        .filter_map(|m| m.decode::<Targets>())
    {
        let t = v.capture_ns;
        if let Some(trial) = out.iter_mut().find(|d| t >= d.start_ns && t <= d.end_ns()) {
            trial.targets.push(v);
        }
    }
    if let Some(t) = out.iter().find(|t| t.states.iter().all(Option::is_none)) {
        return Err(MetricsError::NoStates { trial: t.trial });
    }
    Ok(out)
}

/// A trial's measured tensions split by the converter's roles, which both experiments
/// report per trial (in the JSON beside the trial's other numbers).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RoleTensions {
    /// Largest measured tension of a muscle while it was an antagonist, N.
    #[serde(rename = "antagonist_peak_N")]
    pub antagonist_peak_n: f64,
    /// Mean measured antagonist tension over the trial's (cycle, muscle) pairs, N.
    #[serde(rename = "antagonist_mean_N")]
    pub antagonist_mean_n: f64,
    /// Mean measured agonist tension, N.
    #[serde(rename = "agonist_mean_N")]
    pub agonist_mean_n: f64,
}

/// Tensions of one trial by role, over its cycles with a muscle state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensionStats {
    pub tensions: RoleTensions,
    /// Cycles that had a muscle state, count.
    pub cycles: u64,
}

/// Whether muscle `i` is an antagonist in `s` (its role bit is set).
pub fn is_antagonist(s: &MuscleState, i: usize) -> bool {
    i < 32 && s.antagonist_mask & (1u32 << i) != 0
}

/// The roles as the converter classified them and the driver reported them (the
/// `antagonist_mask` of each muscle state); the modifier's report uses the same definition.
pub fn tension_stats(trial: &TrialData) -> TensionStats {
    let (mut peak, mut ant, mut n_ant, mut ago, mut n_ago, mut cycles) =
        (0.0f64, 0.0, 0u64, 0.0, 0u64, 0u64);
    for s in trial.states.iter().flatten() {
        cycles += 1;
        for i in 0..(s.count as usize).min(MAX_MUSCLES) {
            let t = s.tension_n[i];
            if !t.is_finite() {
                continue;
            }
            if is_antagonist(s, i) {
                peak = peak.max(t);
                ant += t;
                n_ant += 1;
            } else {
                ago += t;
                n_ago += 1;
            }
        }
    }
    let mean = |sum: f64, n: u64| if n > 0 { sum / n as f64 } else { 0.0 };
    TensionStats {
        tensions: RoleTensions {
            antagonist_peak_n: peak,
            antagonist_mean_n: mean(ant, n_ant),
            agonist_mean_n: mean(ago, n_ago),
        },
        cycles,
    }
}

/// RMS over the trial's world states of `|hand(true q) - hand(planned q(t))|`, m, with `t`
/// the state's time after the trial's start; `plan` writes the planned angles at `t` (s),
/// `hand` maps joint angles (rad) to the hand point (m). `None` without world states. The
/// pipeline's few cycles of delay between a reference and the plant count as error: they
/// are part of how well the hand follows the plan.
pub fn hand_rms_error(
    trial: &TrialData,
    dof: usize,
    mut plan: impl FnMut(f64, &mut [f64]),
    mut hand: impl FnMut(&[f64]) -> DVec3,
) -> Option<f64> {
    let dof = dof.min(myoflow_schema::MAX_JOINTS);
    let mut q_plan = vec![0.0; dof];
    let (mut sum, mut n) = (0.0, 0u64);
    for w in &trial.world {
        let n_true = (w.joint_count as usize).min(dof);
        plan(trial.time_s(w.header.publish_ns), &mut q_plan);
        let mut q_true = q_plan.clone();
        q_true[..n_true].copy_from_slice(&w.joint_angles_rad[..n_true]);
        let d = hand(&q_true) - hand(&q_plan);
        sum += d.length_squared();
        n += 1;
    }
    (n > 0).then(|| (sum / n as f64).sqrt())
}

/// Where `trial`'s antagonist peak is: the muscle and the cycle of the highest measured
/// tension of a muscle while an antagonist (the first of equal ones). `None` when no
/// muscle was an antagonist.
pub fn antagonist_peak(trial: &TrialData) -> Option<(usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (c, s) in trial.states.iter().enumerate() {
        let Some(s) = s else { continue };
        for i in 0..(s.count as usize).min(MAX_MUSCLES) {
            let t = s.tension_n[i];
            if is_antagonist(s, i) && t.is_finite() && best.is_none_or(|(b, _, _)| t > b) {
                best = Some((t, i, c));
            }
        }
    }
    best.map(|(_, i, c)| (i, c))
}

/// The muscles experiment 1's figure shows: the antagonist with the highest peak in `trial`
/// and up to `agonists` muscles that were agonists at the cycle of that peak, the most
/// loaded first (the ones pulling against it). `None` when no muscle was an antagonist.
pub fn featured_muscles(trial: &TrialData, agonists: usize) -> Option<(usize, Vec<usize>)> {
    let (ant, cycle) = antagonist_peak(trial)?;
    let s = trial.states[cycle].as_ref()?;
    let mut ago: Vec<usize> = (0..(s.count as usize).min(MAX_MUSCLES))
        .filter(|&i| !is_antagonist(s, i) && s.tension_n[i].is_finite())
        .collect();
    ago.sort_by(|&a, &b| s.tension_n[b].total_cmp(&s.tension_n[a]).then(a.cmp(&b)));
    ago.truncate(agonists);
    Some((ant, ago))
}

/// Per cycle with a state: time after the start (s), the largest antagonist tension (N) and
/// the mean agonist tension (N); for the tension-per-swing figure.
pub fn role_tension_series(trial: &TrialData) -> Vec<(f64, f64, f64)> {
    trial
        .states
        .iter()
        .enumerate()
        .filter_map(|(c, s)| {
            let s = s.as_ref()?;
            let (mut peak, mut sum, mut n) = (0.0f64, 0.0, 0u32);
            for i in 0..(s.count as usize).min(MAX_MUSCLES) {
                if is_antagonist(s, i) {
                    peak = peak.max(s.tension_n[i]);
                } else {
                    sum += s.tension_n[i];
                    n += 1;
                }
            }
            let mean = if n > 0 { sum / f64::from(n) } else { 0.0 };
            Some((trial.cycle_time_s(c), peak, mean))
        })
        .collect()
}
