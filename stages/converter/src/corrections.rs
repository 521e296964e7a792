//! The modifier's corrections for one trial, copied off the wire into storage sized once
//! for the motion.

use myoflow_schema::{CorrectionsHeader, MAX_JOINTS};

use crate::error::ConverterError;

/// What [`crate::Converter::apply_corrections`] did with a well-formed message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CorrectionsDisposition {
    /// Stored; used when trial `for_trial` starts (a newer message for the same or a later
    /// trial replaces it).
    Queued { for_trial: u32 },
    /// Its trial has already started (or finished): dropped, because switching corrections
    /// in the middle of a motion would put a step into the reference lengths.
    Late { for_trial: u32, started: u32 },
}

/// One trial's corrections.
#[derive(Debug, Clone)]
pub(crate) struct CorrectionSet {
    /// Trial they are for; 0 = empty (no corrections).
    pub for_trial: u32,
    /// Whether `theta_diff_rad` holds an agonist correction.
    pub agonist_valid: bool,
    /// theta_diff, rad, one per joint.
    pub theta_diff_rad: Vec<f64>,
    /// Antagonist corrections, m, cycle-major (`cycle * muscles + i`).
    pub antagonist_m: Vec<f64>,
}

impl CorrectionSet {
    pub fn empty(cycles: usize, muscles: usize, joints: usize) -> Self {
        Self {
            for_trial: 0,
            agonist_valid: false,
            theta_diff_rad: vec![0.0; joints],
            antagonist_m: vec![0.0; cycles * muscles],
        }
    }

    /// Copies a message that [`validate`] accepted for this set's shape (no allocation).
    pub fn copy_validated(&mut self, header: &CorrectionsHeader, payload: &[f64]) {
        let joints = self.theta_diff_rad.len();
        let agonist_valid = header.agonist_valid != 0;
        self.antagonist_m.copy_from_slice(payload);
        if agonist_valid {
            self.theta_diff_rad
                .copy_from_slice(&header.theta_diff_rad[..joints]);
        } else {
            self.theta_diff_rad.fill(0.0);
        }
        self.agonist_valid = agonist_valid;
        self.for_trial = header.for_trial;
    }
}

/// Checks a corrections message against the motion: `cycles` x `muscles` payload, `joints`
/// angles when it carries an agonist correction, every value finite, a trial number.
pub(crate) fn validate(
    header: &CorrectionsHeader,
    payload: &[f64],
    cycles: usize,
    muscles: usize,
    joints: usize,
) -> Result<(), ConverterError> {
    let bad = |problem: String| ConverterError::Corrections {
        for_trial: header.for_trial,
        problem,
    };
    if header.for_trial == 0 {
        return Err(bad("for_trial is 0 (trials are numbered from 1)".into()));
    }
    if header.muscles as usize != muscles || header.cycles != cycles as u64 {
        return Err(bad(format!(
            "header says {} cycles x {} muscles, the motion is {cycles} x {muscles}",
            header.cycles, header.muscles
        )));
    }
    if payload.len() != cycles * muscles {
        return Err(bad(format!(
            "payload has {} values, expected {cycles} cycles x {muscles} muscles = {}",
            payload.len(),
            cycles * muscles
        )));
    }
    if let Some(k) = payload.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!(
            "payload value {k} (cycle {}, muscle {}) is not finite",
            k / muscles,
            k % muscles
        )));
    }
    let agonist_valid = header.agonist_valid != 0;
    if header.joint_count as usize > MAX_JOINTS {
        return Err(bad(format!(
            "joint_count {} exceeds the wire's {MAX_JOINTS}",
            header.joint_count
        )));
    }
    if agonist_valid {
        if header.joint_count as usize != joints {
            return Err(bad(format!(
                "agonist correction for {} joints, the robot has {joints}",
                header.joint_count
            )));
        }
        if let Some(j) = header.theta_diff_rad[..joints]
            .iter()
            .position(|v| !v.is_finite())
        {
            return Err(bad(format!("theta_diff_rad[{j}] is not finite")));
        }
    }
    Ok(())
}
