//! Antagonist modifier, Eq. (1): loosen the muscles the motion stretches, learned over trials.
//!
//! `dl_antagonist[i](t) = C * max(T[i](t) - T_threshold, 0)` for muscles that are antagonists
//! at cycle t, 0 for agonists. The value is recorded every cycle of a motion, smoothed over
//! time at the end of the motion and added to the reference lengths of the next motion (a
//! longer reference loosens the muscle). The threshold keeps the minimum tension the robot
//! needs to hold its pose: below it nothing is corrected, which is also what stops the
//! trial-to-trial learning once the antagonist tension is down.
//!
//! Convergence and the default C: raising an antagonist's reference by `dl` lowers its
//! tension by about `k_eff dl`. `k_eff` is the Eq. (2) spring k in series with the
//! muscle's elastic unit (17 N/mm on the shipped robot, k = 18 N/mm) when the joint is held
//! (a braced joint), and about half of that when the loosened muscle's agonist moves the
//! joint towards it as it gives (a free antagonistic pair: both springs share the
//! change). Repeating a motion then shrinks the excess tension by `1 - C k_eff` per trial;
//! it converges without overshoot for `0 < C k_eff < 1` and without ringing for
//! `C k_eff < 2`, and since corrections only ever lengthen and Eq. (2) never goes below
//! T_offset, an overshoot ends as a slack muscle, not an oscillation. The default
//! C = 6e-5 m/N (0.06 mm/N) gives `C k_eff` = 1.0 on a held joint and 0.5 on a free pair
//! with Eq. (1) alone. The pose hold ([`super::pose_hold`], on by default) lengthens the
//! pair's loaded agonist too, so that the joint stays put and the pair also loses `k dl`:
//! `C k_eff` is then about 1 everywhere, the most one trial can take off without
//! overshoot. Measured on the shipped fake arm (experiment 1 with its first, faster reach,
//! one correction), Eq. (1) alone with C = 5e-5, 6e-5, 7.5e-5 and 1e-4 cut the antagonist
//! mean by 39, 47, 55 and 66 % but the peak only to x0.60, x0.58, x0.60 and x0.68, while
//! the hand's tracking error grew by 3, 5, 10 and 22 %: loosened antagonists let the arm
//! move, and the arm they let move stretches other muscles. On the current reach, Eq. (1)
//! alone takes the peak to x0.58; with the pose hold the mean falls by 74 %, the peak to
//! x0.46, and the hand error grows by 2 %.
//!
//! Smoothing: a centred moving average over W cycles (W odd). At the ends of the motion the
//! window is truncated to the samples that exist (cycle 0 averages cycles 0..=W/2): this
//! keeps a constant correction constant up to the ends, where zero padding would pull it
//! towards 0 and reflection would count boundary samples twice. The smoothing is what
//! keeps the learned reference free of the tension sensor's noise and of steps where a
//! muscle changes role; the smoothed trajectory is meant to be added to *all* muscles of
//! the next motion as it is (it is zero where no muscle was an antagonist above
//! threshold, apart from the W/2-cycle tails the filter spreads), not re-gated by role,
//! which would reintroduce the steps.
//!
//! Held edges: a centred average of a correction that stops at a role change is half of it
//! at the change, and it ramps the reference back in over the last W/2 cycles of the phase,
//! while the muscle is still being stretched: a few millimetres in 50 ms, which made the
//! corrected motion's highest antagonist tension right there (experiment 1 on the shipped
//! fake arm: peak x0.85 of the first motion's with plain averaging, x0.58 with held edges). So, before averaging, each uncorrected cycle takes the largest correction within
//! W/2 cycles of it ([`hold_edges`]); the average then reaches the full value at the
//! phase's first cycle and leaves it only after its last, during the neighbouring agonist
//! phase. Inside a phase nothing changes. The internal-force law corrects agonists too, so
//! it holds its edges by role as well ([`hold_role_edges`], before the same held edges and
//! average): an agonist phase's shortening is kept out of the antagonist cycles beside it.

use serde::{Deserialize, Serialize};

use super::error::{LawError, check_len};
use super::roles::Role;

/// One kilogram-force, N: the paper's T_threshold (1 kg).
pub const KGF_N: f64 = 9.80665;

/// Parameters of Eq. (1) and of the smoothing. `serde(default)`: any field left out of a
/// config file takes the value of [`AntagonistParams::default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntagonistParams {
    /// Coefficient C, m/N (>= 0). Default 6e-5 (see the module doc for why).
    pub gain_m_per_n: f64,
    /// Tension threshold T_threshold, N (>= 0). Default 1 kgf = 9.80665 N, as in the paper.
    pub threshold_n: f64,
    /// Moving-average window W, cycles; odd, >= 1 (1 = no smoothing). Default 51, i.e. 51 ms
    /// at 1 kHz: long against sensor noise and quantisation, short against the 0.3-0.5 s
    /// phases of a swing.
    pub window_cycles: usize,
    /// Hold each run of corrections for W/2 cycles past both of its ends before averaging
    /// ([`hold_edges`]), so that the average ramps outside the antagonist phase instead of
    /// halving the correction at its first and last cycles. Default true.
    pub hold_edges: bool,
    /// Which form of Eq. (1) runs, with the switches of that form only (a switch of the
    /// other would change nothing). Default the internal-force law.
    pub law: AntagonistLaw,
    /// The need solve's weight w of tension against torque error, m (> 0). Default
    /// [`super::need::DEFAULT_NEED_WEIGHT_M`].
    pub need_weight_m: f64,
}

impl Default for AntagonistParams {
    fn default() -> Self {
        Self {
            gain_m_per_n: 6e-5,
            threshold_n: KGF_N,
            window_cycles: 51,
            hold_edges: true,
            law: AntagonistLaw::default(),
            need_weight_m: super::need::DEFAULT_NEED_WEIGHT_M,
        }
    }
}

impl AntagonistParams {
    /// Checks the documented ranges; call once after loading a config.
    pub fn validate(&self) -> Result<(), LawError> {
        const ITEM: &str = "antagonist::AntagonistParams";
        if !(self.gain_m_per_n.is_finite() && self.gain_m_per_n >= 0.0) {
            return Err(LawError::InvalidParameter {
                item: ITEM,
                param: "gain_m_per_n",
                problem: format!("must be finite and >= 0 m/N, got {}", self.gain_m_per_n),
            });
        }
        if !(self.threshold_n.is_finite() && self.threshold_n >= 0.0) {
            return Err(LawError::InvalidParameter {
                item: ITEM,
                param: "threshold_n",
                problem: format!("must be finite and >= 0 N, got {}", self.threshold_n),
            });
        }
        match &self.law {
            AntagonistLaw::InternalForce(l) => {
                if l.torque_neutral_passes == 0 {
                    return Err(LawError::InvalidParameter {
                        item: ITEM,
                        param: "law.torque_neutral_passes",
                        problem: "must be >= 1, got 0".into(),
                    });
                }
                let sigma = l.pose_spread_rad;
                if !(sigma.is_finite() && sigma >= 0.0) {
                    return Err(LawError::InvalidParameter {
                        item: ITEM,
                        param: "law.pose_spread_rad",
                        problem: format!("must be finite and >= 0 rad, got {sigma}"),
                    });
                }
                let w = l.antagonist_weight;
                if !(w.is_finite() && w >= 1.0) {
                    return Err(LawError::InvalidParameter {
                        item: ITEM,
                        param: "law.antagonist_weight",
                        problem: format!("must be finite and >= 1, got {w}"),
                    });
                }
            }
            AntagonistLaw::RoleGated(l) => {
                let lambda = l.pose_hold_regularization_n_m_per_rad;
                if !(lambda.is_finite() && lambda > 0.0) {
                    return Err(LawError::InvalidParameter {
                        item: ITEM,
                        param: "law.pose_hold_regularization_n_m_per_rad",
                        problem: format!("must be finite and > 0 N m/rad, got {lambda}"),
                    });
                }
            }
        }
        if !(self.need_weight_m.is_finite() && self.need_weight_m > 0.0) {
            return Err(LawError::InvalidParameter {
                item: ITEM,
                param: "need_weight_m",
                problem: format!("must be finite and > 0 m, got {}", self.need_weight_m),
            });
        }
        check_window(ITEM, self.window_cycles)
    }
}

/// The form of Eq. (1) the antagonist modifier runs. One enum rather than a flag per form:
/// a switch of the form that does not run cannot be set, so a run meant to measure it
/// cannot measure nothing and say it did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AntagonistLaw {
    /// Eq. (1) on every muscle, against the least tensions that apply the joint torque the
    /// measured ones applied ([`super::internal`]): only internal force is taken off,
    /// whatever the muscle's role, and the correction turns no joint of the model, so
    /// neither the pose hold nor the need threshold is used. The default.
    InternalForce(InternalForceLaw),
    /// The paper's role-gated Eq. (1): the muscles the motion stretches, above T_threshold.
    RoleGated(RoleGatedLaw),
}

impl Default for AntagonistLaw {
    fn default() -> Self {
        Self::InternalForce(InternalForceLaw::default())
    }
}

impl AntagonistLaw {
    /// The internal-force law's switches, if it is the one that runs.
    pub fn internal_force(&self) -> Option<&InternalForceLaw> {
        match self {
            Self::InternalForce(l) => Some(l),
            Self::RoleGated(_) => None,
        }
    }

    /// The role-gated law's switches, if it is the one that runs.
    pub fn role_gated(&self) -> Option<&RoleGatedLaw> {
        match self {
            Self::RoleGated(l) => Some(l),
            Self::InternalForce(_) => None,
        }
    }
}

/// The internal-force law's switches. `serde(default)`: fields left out take
/// [`InternalForceLaw::default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InternalForceLaw {
    /// How many times an antagonist's tension weighs an agonist's in the least equivalent
    /// tensions (factor, >= 1), so that a load both can carry goes to the agonists.
    /// Default 10 (measured on robots 1-40: 3 met experiment 1 on 23, 10 on 25, 30 on 24,
    /// 1 on 20).
    pub antagonist_weight: f64,
    /// A muscle that hung slack (at or below T_threshold, its Eq. (2) spring below its
    /// offset) may take load in the least tensions and is shortened by its slack plus what
    /// they give it, so that twin wires share a load; so is one above T_threshold whose
    /// spring is below its offset (its tension is the motor's drag), where the least
    /// tensions load it more. Default true; false holds a slack muscle at its measured
    /// tension (measured on robots 1-100: experiment 1 met on 69 with it and 27 without,
    /// the peak halved on 74 and 28; the sharing moves the arm, so the motion-2 antagonist
    /// need rose on 77 with it and 68 without).
    pub slack_shortening: bool,
    /// Keep a correction of an agonist phase that shortens more than the antagonist phase
    /// beside it out of that antagonist phase's last (or first) cycles, where the moving
    /// average would otherwise spread it while the muscle is still being stretched
    /// ([`hold_role_edges`]). Default true (measured: experiment 1 met on 72 of robots
    /// 1-100 with it and 69 without, 36 and 34 of 101-150; experiment 2 on the 30 planned
    /// misses of 1-100 the same either way).
    pub role_edges: bool,
    /// Take off the joint torque the smoothed corrections still apply in the model
    /// ([`super::neutral`]): at each cycle the least loosening of the engaged muscles that
    /// balances it, so that the corrected motion's arm keeps the first one's path.
    /// Default true.
    pub torque_neutral: bool,
    /// How many times the compensation runs over the trajectory (>= 1), each on what the
    /// last left: its own moving average mixes cycles whose moment arms and engaged muscles
    /// differ, and so puts back part of the torque it took off. Default 2 (measured on
    /// robots 1-100: experiment 1 met on 77 with 2 and 74 with 1, the corrected peak's
    /// median x0.414 and x0.426; on 101-150 see the README).
    pub torque_neutral_passes: u32,
    /// How far the arm may be off its plan in each joint, rad (>= 0; 0: the least tensions
    /// as the plan's pose alone has them): the least equivalent tensions also keep small
    /// the torque their change from the measured ones would apply with the arm that far
    /// off ([`super::internal`]), since the model error puts the arm 0.2-0.4 rad off
    /// its plan and the law cannot know where. Default 0 (measured on robots 1-100: 0.1
    /// met experiment 1 on 78 instead of 77, seven won and six lost; 0.05 on 77, three
    /// each way; on 101-150 0.1 met 36 instead of 38).
    pub pose_spread_rad: f64,
}

impl Default for InternalForceLaw {
    fn default() -> Self {
        Self {
            antagonist_weight: 10.0,
            slack_shortening: true,
            role_edges: true,
            torque_neutral: true,
            torque_neutral_passes: 2,
            pose_spread_rad: 0.0,
        }
    }
}

/// The role-gated law's switches. `serde(default)`: fields left out take
/// [`RoleGatedLaw::default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoleGatedLaw {
    /// Lengthen the loaded agonists too, so that the loosening does not turn the joints
    /// ([`super::pose_hold`]). Default true; false is the paper's Eq. (1) alone.
    pub pose_hold: bool,
    /// The pose hold's lambda, N m/rad (> 0): joint directions that the loaded agonists
    /// hold less stiffly than this are not compensated. Default 1, against k r^2 of about
    /// 30 N m/rad for one muscle of the shipped arm.
    pub pose_hold_regularization_n_m_per_rad: f64,
    /// Raise each muscle's threshold, cycle by cycle, to the tension the planned motion
    /// needs from it ([`super::need`]: inverse dynamics on the model spread over the
    /// muscles as the least tensions above offset), so that Eq. (1) takes off only the
    /// tension above what the motion needs. Default true; false is the paper's fixed
    /// T_threshold.
    pub need_threshold: bool,
}

impl Default for RoleGatedLaw {
    fn default() -> Self {
        Self {
            pose_hold: true,
            pose_hold_regularization_n_m_per_rad: 1.0,
            need_threshold: true,
        }
    }
}

impl AntagonistParams {
    /// The internal-force law's switches; an error naming `item` for the role-gated law's
    /// parameters, which would run that law with switches nobody set.
    pub fn internal_force_law(&self, item: &'static str) -> Result<&InternalForceLaw, LawError> {
        self.law
            .internal_force()
            .ok_or_else(|| wrong_law(item, "internal-force", "role-gated"))
    }

    /// The role-gated law's switches; an error naming `item` for the internal-force law's.
    pub fn role_gated_law(&self, item: &'static str) -> Result<&RoleGatedLaw, LawError> {
        self.law
            .role_gated()
            .ok_or_else(|| wrong_law(item, "role-gated", "internal-force"))
    }
}

fn wrong_law(item: &'static str, wanted: &str, got: &str) -> LawError {
    LawError::InvalidParameter {
        item,
        param: "law",
        problem: format!("this runs with the {wanted} law's parameters, got the {got} law's"),
    }
}

fn check_window(item: &'static str, window_cycles: usize) -> Result<(), LawError> {
    if window_cycles % 2 == 1 {
        Ok(())
    } else {
        Err(LawError::InvalidParameter {
            item,
            param: "window_cycles",
            problem: format!("must be odd and >= 1, got {window_cycles}"),
        })
    }
}

/// Eq. (1) for one muscle at one cycle, m.
///
/// `tension_n`: measured tension T, N. Agonists get 0. A non-finite tension gets 0: a broken
/// sensor reading must not loosen a muscle by an unbounded amount.
#[inline]
pub fn antagonist_correction(role: Role, tension_n: f64, params: &AntagonistParams) -> f64 {
    if role != Role::Antagonist || !tension_n.is_finite() {
        return 0.0;
    }
    params.gain_m_per_n * (tension_n - params.threshold_n).max(0.0)
}

/// Eq. (1) for every muscle at one cycle: `out[i] = antagonist_correction(roles[i], tensions_n[i])`,
/// m. Equal lengths required; does not allocate; nothing is written on error.
pub fn antagonist_corrections(
    roles: &[Role],
    tensions_n: &[f64],
    params: &AntagonistParams,
    out: &mut [f64],
) -> Result<(), LawError> {
    const ITEM: &str = "antagonist::antagonist_corrections";
    check_len(ITEM, "roles", roles.len(), out.len())?;
    check_len(ITEM, "tensions_n", tensions_n.len(), out.len())?;
    for ((o, &r), &t) in out.iter_mut().zip(roles).zip(tensions_n) {
        *o = antagonist_correction(r, t, params);
    }
    Ok(())
}

/// Centred moving average over time, per muscle, of a cycle-major trajectory
/// (`src[cycle * muscles + i]`), written to `out` in the same layout. `window_cycles` odd;
/// truncated at the ends (see the module doc). Direct sums, no running sum, so a stretch of
/// zeros more than W/2 cycles from any non-zero sample stays exactly 0. Cost
/// `cycles x muscles x W`, summed a whole cycle's row at a time (contiguous memory: 4-5
/// times faster than a muscle at a time, with the same sums in the same order); does not
/// allocate.
pub fn moving_average(
    src: &[f64],
    muscles: usize,
    window_cycles: usize,
    out: &mut [f64],
) -> Result<(), LawError> {
    let cycles = cycles_of("antagonist::moving_average", src.len(), muscles)?;
    moving_average_rows(src, muscles, window_cycles, 0..cycles, out)
}

/// Rows `rows` of [`moving_average`] only, into the same rows of `out` (the others are left
/// as they are), with the same sums in the same order: a caller that has the source up to
/// W/2 cycles past `rows` can smooth a motion as it goes and get the whole motion's result.
pub fn moving_average_rows(
    src: &[f64],
    muscles: usize,
    window_cycles: usize,
    rows: std::ops::Range<usize>,
    out: &mut [f64],
) -> Result<(), LawError> {
    const ITEM: &str = "antagonist::moving_average";
    check_len(ITEM, "out", out.len(), src.len())?;
    check_window(ITEM, window_cycles)?;
    let cycles = cycles_of(ITEM, src.len(), muscles)?;
    let h = window_cycles / 2;
    for c in rows.start..rows.end.min(cycles) {
        let row = &mut out[c * muscles..(c + 1) * muscles];
        let lo = c.saturating_sub(h);
        let hi = (c + h).min(cycles - 1);
        row.fill(0.0);
        for sample in src[lo * muscles..(hi + 1) * muscles].chunks_exact(muscles) {
            for (sum, &x) in row.iter_mut().zip(sample) {
                *sum += x;
            }
        }
        let n = (hi - lo + 1) as f64;
        for sum in row.iter_mut() {
            *sum /= n;
        }
    }
    Ok(())
}

fn cycles_of(item: &'static str, len: usize, muscles: usize) -> Result<usize, LawError> {
    if muscles == 0 {
        return if len == 0 {
            Ok(0)
        } else {
            Err(LawError::InvalidParameter {
                item,
                param: "muscles",
                problem: "is 0 but the trajectory is not empty".into(),
            })
        };
    }
    if len % muscles != 0 {
        return Err(LawError::InvalidParameter {
            item,
            param: "muscles",
            problem: format!("{muscles} does not divide the trajectory length {len}"),
        });
    }
    Ok(len / muscles)
}

/// Length corrections over a whole motion, m, cycle-major: entry `cycle * muscles + i` is
/// the correction of muscle i at that cycle, exactly the layout of the corrections payload
/// on the wire (`myoflow_schema::CorrectionsHeader`).
#[derive(Debug, Clone, PartialEq)]
pub struct CorrectionTrajectory {
    cycles: usize,
    muscles: usize,
    data_m: Vec<f64>,
}

impl CorrectionTrajectory {
    /// No correction: the start of the first trial.
    pub fn zeros(cycles: usize, muscles: usize) -> Self {
        Self {
            cycles,
            muscles,
            data_m: vec![0.0; cycles * muscles],
        }
    }

    /// Wraps a cycle-major flat vector (e.g. a received payload), m; its length must be
    /// `cycles * muscles`.
    pub fn from_flat(cycles: usize, muscles: usize, data_m: Vec<f64>) -> Result<Self, LawError> {
        check_len(
            "antagonist::CorrectionTrajectory::from_flat",
            "data_m",
            data_m.len(),
            cycles * muscles,
        )?;
        Ok(Self {
            cycles,
            muscles,
            data_m,
        })
    }

    /// Number of control cycles.
    pub fn cycles(&self) -> usize {
        self.cycles
    }

    /// Number of muscles per cycle.
    pub fn muscles(&self) -> usize {
        self.muscles
    }

    /// The flat cycle-major data, m: what goes into the corrections payload.
    pub fn as_slice(&self) -> &[f64] {
        &self.data_m
    }

    /// The flat data, m, to add to in place (same layout as [`Self::as_slice`]).
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data_m
    }

    /// The flat data, m, by value.
    pub fn into_vec(self) -> Vec<f64> {
        self.data_m
    }

    /// Corrections of every muscle at `cycle`, m; `None` past the end of the motion.
    pub fn cycle(&self, cycle: usize) -> Option<&[f64]> {
        if cycle < self.cycles {
            Some(&self.data_m[cycle * self.muscles..(cycle + 1) * self.muscles])
        } else {
            None
        }
    }

    /// Correction of `muscle` at `cycle`, m; `None` out of range.
    pub fn get(&self, cycle: usize, muscle: usize) -> Option<f64> {
        if muscle < self.muscles {
            self.cycle(cycle).map(|c| c[muscle])
        } else {
            None
        }
    }

    /// Adds the corrections learned in one more trial to the accumulated ones.
    ///
    /// The tensions of trial n+1 are measured with the corrections of trials 1..n already
    /// applied, so what Eq. (1) returns is the remaining excess: the total is the sum.
    /// Shapes must be equal: corrections are indexed by cycle of the *same* motion, and
    /// silently stretching them onto a motion of another length would put the loosening at
    /// the wrong phase. A caller that knows the two motions are the same movement at a
    /// different duration resamples explicitly with [`CorrectionTrajectory::resampled`].
    pub fn accumulate(&mut self, next: &CorrectionTrajectory) -> Result<(), LawError> {
        if next.cycles != self.cycles || next.muscles != self.muscles {
            return Err(LawError::ShapeMismatch {
                item: "antagonist::CorrectionTrajectory::accumulate",
                got_cycles: next.cycles,
                got_muscles: next.muscles,
                expected_cycles: self.cycles,
                expected_muscles: self.muscles,
            });
        }
        for (a, &b) in self.data_m.iter_mut().zip(&next.data_m) {
            *a += b;
        }
        Ok(())
    }

    /// The same corrections on `cycles` cycles, linearly interpolated in motion phase
    /// (cycle c of the result samples phase `c / (cycles - 1)` of this one). A one-cycle
    /// result takes cycle 0; resampling an empty trajectory gives zeros.
    pub fn resampled(&self, cycles: usize) -> Self {
        let m = self.muscles;
        let mut out = Self::zeros(cycles, m);
        if self.cycles == 0 || cycles == 0 {
            return out;
        }
        for c in 0..cycles {
            let x = if cycles == 1 {
                0.0
            } else {
                c as f64 * (self.cycles - 1) as f64 / (cycles - 1) as f64
            };
            let k0 = (x.floor() as usize).min(self.cycles - 1);
            let k1 = (k0 + 1).min(self.cycles - 1);
            let f = x - k0 as f64;
            for i in 0..m {
                let a = self.data_m[k0 * m + i];
                let b = self.data_m[k1 * m + i];
                out.data_m[c * m + i] = a + f * (b - a);
            }
        }
        out
    }
}

/// Extends every run of non-zero corrections by `h` cycles at both ends, per muscle, of a
/// cycle-major trajectory: `out[c] = src[c]` where it is non-zero, else the largest
/// `src[k]` with `|k - c| <= h` (0 if none). Does not allocate.
pub fn hold_edges(src: &[f64], muscles: usize, h: usize, out: &mut [f64]) -> Result<(), LawError> {
    let cycles = cycles_of("antagonist::hold_edges", src.len(), muscles)?;
    hold_edges_rows(src, muscles, h, 0..cycles, out)
}

/// Rows `rows` of [`hold_edges`] only (as [`moving_average_rows`]).
pub fn hold_edges_rows(
    src: &[f64],
    muscles: usize,
    h: usize,
    rows: std::ops::Range<usize>,
    out: &mut [f64],
) -> Result<(), LawError> {
    const ITEM: &str = "antagonist::hold_edges";
    check_len(ITEM, "out", out.len(), src.len())?;
    let cycles = cycles_of(ITEM, src.len(), muscles)?;
    for c in rows.start..rows.end.min(cycles) {
        let lo = c.saturating_sub(h);
        let hi = (c + h).min(cycles.saturating_sub(1));
        for i in 0..muscles {
            let v = src[c * muscles + i];
            out[c * muscles + i] = if v != 0.0 {
                v
            } else {
                (lo..=hi).map(|k| src[k * muscles + i]).fold(0.0, f64::max)
            };
        }
    }
    Ok(())
}

/// The internal-force law's held edges at role changes, per muscle of a cycle-major
/// trajectory: an agonist cycle within `h` cycles of the muscle's antagonist cycles takes
/// the largest correction among those antagonist cycles where that is larger than its own;
/// every other entry is copied. `antagonist_masks[c]`: bit i set where muscle i was an
/// antagonist at cycle c.
///
/// Why: the law shortens a muscle that the least tensions load in its agonist phase (a
/// slack one by its slack, several millimetres). A centred average of W = 2h + 1 cycles
/// spreads that step h cycles back into the antagonist phase before it, while the motion
/// still stretches the muscle, and a stretched muscle with a shorter reference is loaded:
/// the corrected motion's antagonist peak then sits in those h cycles (robot 15: a
/// brachioradialis given 120 N for its agonist phase from 0.65 s carried 66 N in the 25 ms
/// before it). Holding the antagonist's value over the first h agonist cycles moves the
/// average's ramp into the agonist phase. Does not allocate.
pub fn hold_role_edges(
    src: &[f64],
    antagonist_masks: &[u32],
    muscles: usize,
    h: usize,
    out: &mut [f64],
) -> Result<(), LawError> {
    let cycles = cycles_of("antagonist::hold_role_edges", src.len(), muscles)?;
    hold_role_edges_rows(src, antagonist_masks, muscles, h, 0..cycles, out)
}

/// Rows `rows` of [`hold_role_edges`] only (as [`moving_average_rows`]; the masks too must
/// be final W/2 cycles past them).
pub fn hold_role_edges_rows(
    src: &[f64],
    antagonist_masks: &[u32],
    muscles: usize,
    h: usize,
    rows: std::ops::Range<usize>,
    out: &mut [f64],
) -> Result<(), LawError> {
    const ITEM: &str = "antagonist::hold_role_edges";
    check_len(ITEM, "out", out.len(), src.len())?;
    let cycles = cycles_of(ITEM, src.len(), muscles)?;
    check_len(ITEM, "antagonist_masks", antagonist_masks.len(), cycles)?;
    // Muscles past the mask's 32 bits have no role and are copied.
    let valid = if muscles >= 32 {
        u32::MAX
    } else {
        (1u32 << muscles) - 1
    };
    for c in rows.start..rows.end.min(cycles) {
        let row = &mut out[c * muscles..(c + 1) * muscles];
        row.copy_from_slice(&src[c * muscles..(c + 1) * muscles]);
        let lo = c.saturating_sub(h);
        let hi = (c + h).min(cycles - 1);
        // Only the agonists of cycle c that are an antagonist at cycle k are raised to its
        // value, so the cost follows the role changes, not cycles x muscles x W; the
        // cycles are visited in order, as a fold over them would.
        let agonists = !antagonist_masks[c] & valid;
        for k in lo..=hi {
            let mut raise = antagonist_masks[k] & agonists;
            while raise != 0 {
                let i = raise.trailing_zeros() as usize;
                raise &= raise - 1;
                row[i] = row[i].max(src[k * muscles + i]);
            }
        }
    }
    Ok(())
}

/// Records Eq. (1) every cycle of a motion and smooths the record at its end.
///
/// Built for a known number of muscles and a capacity of cycles; all storage is allocated
/// in [`AntagonistRecorder::new`], so [`AntagonistRecorder::record`] never allocates and can
/// run in the 1 kHz loop.
#[derive(Debug, Clone)]
pub struct AntagonistRecorder {
    params: AntagonistParams,
    muscles: usize,
    capacity_cycles: usize,
    cycles: usize,
    raw_m: Vec<f64>,
    /// The record with its edges held, before averaging (scratch), m.
    held_m: Vec<f64>,
}

impl AntagonistRecorder {
    /// `muscles`: muscles per cycle; `capacity_cycles`: the longest motion to record, cycles.
    /// Validates `params`.
    pub fn new(
        muscles: usize,
        capacity_cycles: usize,
        params: AntagonistParams,
    ) -> Result<Self, LawError> {
        params.validate()?;
        let len =
            muscles
                .checked_mul(capacity_cycles)
                .ok_or_else(|| LawError::InvalidParameter {
                    item: "antagonist::AntagonistRecorder::new",
                    param: "capacity_cycles",
                    problem: format!("{capacity_cycles} x {muscles} muscles overflows"),
                })?;
        Ok(Self {
            params,
            muscles,
            capacity_cycles,
            cycles: 0,
            raw_m: vec![0.0; len],
            held_m: vec![0.0; len],
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &AntagonistParams {
        &self.params
    }

    /// Muscles per cycle.
    pub fn muscles(&self) -> usize {
        self.muscles
    }

    /// Longest motion the recorder holds, cycles.
    pub fn capacity_cycles(&self) -> usize {
        self.capacity_cycles
    }

    /// Cycles recorded since the last [`finish`](Self::finish) or [`clear`](Self::clear).
    pub fn cycles(&self) -> usize {
        self.cycles
    }

    /// Records one cycle: Eq. (1) of every muscle from its role and measured tension (N).
    /// Errors (nothing recorded) on a length mismatch or when the capacity is reached.
    pub fn record(&mut self, roles: &[Role], tensions_n: &[f64]) -> Result<(), LawError> {
        const ITEM: &str = "antagonist::AntagonistRecorder::record";
        check_len(ITEM, "roles", roles.len(), self.muscles)?;
        check_len(ITEM, "tensions_n", tensions_n.len(), self.muscles)?;
        let params = self.params;
        self.push_row(|row| antagonist_corrections(roles, tensions_n, &params, row))
    }

    /// Records one cycle's corrections as the caller computed them, m (e.g.
    /// [`super::internal::InternalForce::corrections`]). Errors (nothing recorded) on a
    /// length mismatch or when the capacity is reached.
    pub fn record_corrections(&mut self, corrections_m: &[f64]) -> Result<(), LawError> {
        const ITEM: &str = "antagonist::AntagonistRecorder::record_corrections";
        check_len(ITEM, "corrections_m", corrections_m.len(), self.muscles)?;
        self.push_row(|row| {
            row.copy_from_slice(corrections_m);
            Ok(())
        })
    }

    /// Fills the next cycle's row with `fill` and counts it; nothing is recorded when the
    /// capacity is reached or `fill` fails.
    fn push_row(
        &mut self,
        fill: impl FnOnce(&mut [f64]) -> Result<(), LawError>,
    ) -> Result<(), LawError> {
        if self.cycles >= self.capacity_cycles {
            return Err(LawError::RecorderFull {
                capacity: self.capacity_cycles,
            });
        }
        let start = self.cycles * self.muscles;
        fill(&mut self.raw_m[start..start + self.muscles])?;
        self.cycles += 1;
        Ok(())
    }

    /// The unsmoothed record so far, m, cycle-major (`cycles() * muscles()` entries).
    pub fn raw(&self) -> &[f64] {
        &self.raw_m[..self.cycles * self.muscles]
    }

    /// Writes the smoothed record into `out` (`cycles() * muscles()` entries), m, without
    /// allocating or clearing the record.
    pub fn smoothed_into(&mut self, out: &mut [f64]) -> Result<(), LawError> {
        let n = self.cycles * self.muscles;
        let w = self.params.window_cycles;
        if !self.params.hold_edges {
            return moving_average(&self.raw_m[..n], self.muscles, w, out);
        }
        hold_edges(&self.raw_m[..n], self.muscles, w / 2, &mut self.held_m[..n])?;
        moving_average(&self.held_m[..n], self.muscles, w, out)
    }

    /// End of motion: the smoothed correction trajectory of the recorded cycles, and the
    /// recorder is cleared for the next motion. Allocates the result (once per motion).
    pub fn finish(&mut self) -> CorrectionTrajectory {
        let mut out = CorrectionTrajectory::zeros(self.cycles, self.muscles);
        // Cannot fail: the window was validated in `new`, and the shapes match by construction.
        if self.smoothed_into(&mut out.data_m).is_err() {
            out.data_m.fill(0.0);
        }
        self.clear();
        out
    }

    /// Drops the record (an aborted motion).
    pub fn clear(&mut self) {
        self.cycles = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Role::{Agonist, Antagonist};

    fn params(c: f64, w: usize) -> AntagonistParams {
        AntagonistParams {
            gain_m_per_n: c,
            threshold_n: KGF_N,
            window_cycles: w,
            hold_edges: false,
            ..AntagonistParams::default()
        }
    }

    fn close(a: &[f64], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-12, "{a:?} != {b:?}");
        }
    }

    #[test]
    fn held_edges_reach_the_full_correction_inside_the_phase() {
        // One muscle: a correction of 1 on cycles 10..=19, 0 elsewhere.
        let raw: Vec<f64> = (0..30)
            .map(|c| if (10..20).contains(&c) { 1.0 } else { 0.0 })
            .collect();
        let mut held = vec![0.0; 30];
        hold_edges(&raw, 1, 2, &mut held).unwrap();
        for (c, h) in held.iter().enumerate() {
            let want = if (8..22).contains(&c) { 1.0 } else { 0.0 };
            assert_eq!(*h, want, "cycle {c}");
        }
        // Averaged over 5 cycles: plain smoothing halves the first and last cycle...
        let mut plain = vec![0.0; 30];
        moving_average(&raw, 1, 5, &mut plain).unwrap();
        assert!((plain[10] - 0.6).abs() < 1e-12 && (plain[19] - 0.6).abs() < 1e-12);
        // ...the recorder with held edges keeps the whole phase at 1 and ramps outside it.
        let mut p = params(1.0, 5);
        p.hold_edges = true;
        let mut rec = AntagonistRecorder::new(1, 30, p).unwrap();
        for &r in &raw {
            let role = if r > 0.0 { Antagonist } else { Agonist };
            rec.record(&[role], &[KGF_N + r]).unwrap();
        }
        let out = rec.finish();
        let out = out.as_slice();
        assert!(
            out[10..20].iter().all(|&x| (x - 1.0).abs() < 1e-12),
            "{out:?}"
        );
        assert!(out[8] > 0.0 && out[8] < 1.0 && out[21] > 0.0 && out[21] < 1.0);
        assert_eq!(out[5], 0.0);
        assert_eq!(out[24], 0.0);
        // Inside a phase a varying correction is left as it was.
        let ramp: Vec<f64> = (0..30).map(|c| c as f64).collect();
        let mut held = vec![0.0; 30];
        hold_edges(&ramp, 1, 3, &mut held).unwrap();
        assert_eq!(held[1..], ramp[1..]);
        assert_eq!(held[0], 3.0);
    }

    #[test]
    fn an_agonist_phase_shortening_stays_out_of_the_antagonist_phase_before_it() {
        // Muscle 0: an antagonist on cycles 0..10 with no correction, then an agonist that
        // the law shortens by 6 mm. Muscle 1: an agonist on 0..10 corrected +1 mm, then an
        // antagonist loosened by 3 mm (the role-gated law's held edge). Muscle 2: an
        // agonist whose own correction is larger than its antagonist neighbour's.
        let (m, cycles, h) = (3, 20, 2);
        let masks: Vec<u32> = (0..cycles)
            .map(|c| if c < 10 { 0b001 } else { 0b110 })
            .collect();
        let mut src = vec![0.0; cycles * m];
        for c in 0..cycles {
            let row = &mut src[c * m..(c + 1) * m];
            row[0] = if c < 10 { 0.0 } else { -6e-3 };
            row[1] = if c < 10 { 1e-3 } else { 3e-3 };
            row[2] = if c < 10 { 5e-3 } else { 1e-3 };
        }
        let mut held = vec![0.0; cycles * m];
        hold_role_edges(&src, &masks, m, h, &mut held).unwrap();
        let at = |v: &[f64], c: usize, i: usize| v[c * m + i];
        // The first h agonist cycles take the antagonist's 0; the rest keep -6 mm.
        assert_eq!(at(&held, 10, 0), 0.0);
        assert_eq!(at(&held, 11, 0), 0.0);
        assert_eq!(at(&held, 12, 0), -6e-3);
        // Muscle 1's last h agonist cycles take the loosening, as the held edges do.
        assert_eq!(at(&held, 7, 1), 1e-3);
        assert_eq!(at(&held, 8, 1), 3e-3);
        assert_eq!(at(&held, 9, 1), 3e-3);
        // Muscle 2 keeps its larger agonist correction; antagonist cycles never change.
        assert_eq!(at(&held, 9, 2), 5e-3);
        assert_eq!(at(&held, 10, 2), 1e-3);
        // Averaged over 2h + 1 cycles: without the hold the last antagonist cycle of muscle 0
        // is shortened (2/5 of 6 mm), with it not at all.
        let mut plain = vec![0.0; cycles * m];
        moving_average(&src, m, 2 * h + 1, &mut plain).unwrap();
        assert!((at(&plain, 9, 0) + 2.4e-3).abs() < 1e-12);
        let mut smooth = vec![0.0; cycles * m];
        moving_average(&held, m, 2 * h + 1, &mut smooth).unwrap();
        assert_eq!(at(&smooth, 9, 0), 0.0);
        assert!((at(&smooth, 14, 0) + 6e-3).abs() < 1e-12);
        assert!(hold_role_edges(&src, &masks[1..], m, h, &mut held).is_err());
    }

    #[test]
    fn threshold_below_at_above() {
        let p = params(1e-4, 1);
        assert_eq!(antagonist_correction(Antagonist, 5.0, &p), 0.0);
        assert_eq!(antagonist_correction(Antagonist, 9.80665, &p), 0.0);
        // 29.80665 N - 9.80665 N = 20 N -> 1e-4 * 20 = 2e-3 m.
        let d = antagonist_correction(Antagonist, 29.80665, &p);
        assert!((d - 2e-3).abs() < 1e-15, "{d}");
    }

    #[test]
    fn agonist_with_high_tension_gets_nothing() {
        let p = params(1e-4, 1);
        assert_eq!(antagonist_correction(Agonist, 250.0, &p), 0.0);
        let mut out = [9.0; 3];
        antagonist_corrections(
            &[Agonist, Antagonist, Agonist],
            &[250.0, 19.80665, 1e9],
            &p,
            &mut out,
        )
        .unwrap();
        close(&out, &[0.0, 1e-3, 0.0]);
    }

    #[test]
    fn non_finite_tension_gives_no_correction() {
        let p = params(1e-4, 1);
        assert_eq!(antagonist_correction(Antagonist, f64::NAN, &p), 0.0);
        assert_eq!(antagonist_correction(Antagonist, f64::INFINITY, &p), 0.0);
    }

    #[test]
    fn role_change_within_a_motion_corrects_only_while_antagonist() {
        // 1 muscle, 6 cycles at 19.80665 N (10 N over threshold) throughout; antagonist for
        // cycles 0..3, agonist for 3..6. C = 1e-4 -> 1e-3 m while antagonist.
        let mut rec = AntagonistRecorder::new(1, 6, params(1e-4, 1)).unwrap();
        for c in 0..6 {
            let role = if c < 3 { Antagonist } else { Agonist };
            rec.record(&[role], &[19.80665]).unwrap();
        }
        close(rec.raw(), &[1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0]);
        // W = 1: the trajectory is the raw record.
        let t = rec.finish();
        close(t.as_slice(), &[1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0]);
        assert_eq!(rec.cycles(), 0);
    }

    #[test]
    fn moving_average_by_hand_including_edges() {
        // x = [0, 3, 6, 0, 0, 9], W = 3 (h = 1), truncated at the ends:
        // c0: (0+3)/2 = 1.5      c1: (0+3+6)/3 = 3    c2: (3+6+0)/3 = 3
        // c3: (6+0+0)/3 = 2      c4: (0+0+9)/3 = 3    c5: (0+9)/2 = 4.5
        let x = [0.0, 3.0, 6.0, 0.0, 0.0, 9.0];
        let mut out = [0.0; 6];
        moving_average(&x, 1, 3, &mut out).unwrap();
        close(&out, &[1.5, 3.0, 3.0, 2.0, 3.0, 4.5]);
        // W = 5 (h = 2): c0: (0+3+6)/3 = 3   c1: (0+3+6+0)/4 = 2.25   c2: (0+3+6+0+0)/5 = 1.8
        // c3: (3+6+0+0+9)/5 = 3.6   c4: (6+0+0+9)/4 = 3.75   c5: (0+0+9)/3 = 3
        moving_average(&x, 1, 5, &mut out).unwrap();
        close(&out, &[3.0, 2.25, 1.8, 3.6, 3.75, 3.0]);
    }

    #[test]
    fn moving_average_is_per_muscle_in_cycle_major_layout() {
        // 2 muscles x 3 cycles: muscle 0 = [3, 0, 0], muscle 1 = [0, 0, 6]; W = 3.
        let x = [3.0, 0.0, 0.0, 0.0, 0.0, 6.0];
        let mut out = [0.0; 6];
        moving_average(&x, 2, 3, &mut out).unwrap();
        // muscle 0: [1.5, 1, 0], muscle 1: [0, 2, 3].
        close(&out, &[1.5, 0.0, 1.0, 2.0, 0.0, 3.0]);
        assert!(moving_average(&x, 2, 4, &mut out).is_err());
        assert!(moving_average(&x, 4, 3, &mut out).is_err());
    }

    /// Why bit for bit: the lockstep runs' log hashes and the exact zeros far from any
    /// correction depend on the same sums in the same order, whatever the loop layout.
    #[test]
    fn row_sums_and_role_edges_equal_the_per_muscle_fold_bit_for_bit() {
        use rand::{RngExt, SeedableRng};
        let (cycles, m, w) = (301usize, 7usize, 51usize);
        let h = w / 2;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // Corrections with stretches of exact zeros, roles that change now and then.
        let src: Vec<f64> = (0..cycles * m)
            .map(|k| {
                if (k / m) % 120 < 60 {
                    0.0
                } else {
                    rng.random_range(-2e-3..2e-3)
                }
            })
            .collect();
        let masks: Vec<u32> = (0..cycles)
            .map(|c| {
                if (c / 37) % 2 == 0 {
                    0b0101_0011
                } else {
                    0b0010_1100
                }
            })
            .collect();
        let mut held = vec![0.0; cycles * m];
        hold_role_edges(&src, &masks, m, h, &mut held).unwrap();
        let mut smooth = vec![0.0; cycles * m];
        moving_average(&held, m, w, &mut smooth).unwrap();
        for c in 0..cycles {
            let (lo, hi) = (c.saturating_sub(h), (c + h).min(cycles - 1));
            for i in 0..m {
                let is_anta = |k: usize| masks[k] & (1 << i) != 0;
                let v = src[c * m + i];
                let want_held = if is_anta(c) {
                    v
                } else {
                    (lo..=hi)
                        .filter(|&k| is_anta(k))
                        .map(|k| src[k * m + i])
                        .fold(v, f64::max)
                };
                assert_eq!(
                    held[c * m + i].to_bits(),
                    want_held.to_bits(),
                    "c {c} i {i}"
                );
                let mut sum = 0.0;
                for k in lo..=hi {
                    sum += held[k * m + i];
                }
                let want = sum / (hi - lo + 1) as f64;
                assert_eq!(smooth[c * m + i].to_bits(), want.to_bits(), "c {c} i {i}");
            }
        }
        // Some rows far from any non-zero sample are exactly 0, some edges were raised.
        assert!(smooth[..m].iter().all(|&x| x == 0.0));
        assert!(held.iter().zip(&src).any(|(a, b)| a > b));
    }

    #[test]
    fn recorder_smooths_at_finish() {
        // 1 muscle, antagonist, tensions give raw [0, 3, 6, 0, 0, 9] mm with C = 1e-3 m/N
        // (T - thr = 0, 3, 6, 0, 0, 9 N) -> same smoothing as the hand case, in mm.
        let mut rec = AntagonistRecorder::new(1, 8, params(1e-3, 3)).unwrap();
        for over in [0.0, 3.0, 6.0, 0.0, 0.0, 9.0] {
            rec.record(&[Antagonist], &[KGF_N + over]).unwrap();
        }
        let t = rec.finish();
        assert_eq!((t.cycles(), t.muscles()), (6, 1));
        close(t.as_slice(), &[1.5e-3, 3e-3, 3e-3, 2e-3, 3e-3, 4.5e-3]);
    }

    #[test]
    fn recorder_full_and_mismatch_are_errors() {
        let mut rec = AntagonistRecorder::new(2, 1, AntagonistParams::default()).unwrap();
        assert!(rec.record(&[Agonist], &[0.0, 0.0]).is_err());
        assert_eq!(rec.cycles(), 0);
        rec.record(&[Agonist; 2], &[0.0; 2]).unwrap();
        assert_eq!(
            rec.record(&[Agonist; 2], &[0.0; 2]),
            Err(LawError::RecorderFull { capacity: 1 })
        );
        assert!(AntagonistRecorder::new(2, 1, params(1e-4, 2)).is_err());
        assert!(AntagonistRecorder::new(2, 1, params(-1.0, 3)).is_err());
    }

    #[test]
    fn accumulation_over_two_trials() {
        let mut acc = CorrectionTrajectory::zeros(3, 2);
        let t1 =
            CorrectionTrajectory::from_flat(3, 2, vec![1e-3, 0.0, 2e-3, 0.0, 0.0, 5e-4]).unwrap();
        let t2 =
            CorrectionTrajectory::from_flat(3, 2, vec![5e-4, 0.0, 0.0, 1e-4, 0.0, 5e-4]).unwrap();
        acc.accumulate(&t1).unwrap();
        acc.accumulate(&t2).unwrap();
        close(acc.as_slice(), &[1.5e-3, 0.0, 2e-3, 1e-4, 0.0, 1e-3]);
        assert_eq!(acc.get(2, 1), Some(1e-3));
        assert_eq!(acc.cycle(1), Some(&[2e-3, 1e-4][..]));
        assert_eq!(acc.cycle(3), None);
        let short = CorrectionTrajectory::zeros(2, 2);
        assert!(matches!(
            acc.accumulate(&short),
            Err(LawError::ShapeMismatch {
                got_cycles: 2,
                expected_cycles: 3,
                ..
            })
        ));
        // Unchanged by the refused accumulation.
        close(acc.as_slice(), &[1.5e-3, 0.0, 2e-3, 1e-4, 0.0, 1e-3]);
    }

    #[test]
    fn resample_is_linear_in_phase() {
        // 1 muscle [0, 2, 4] on 5 cycles -> phases 0, .5, 1, 1.5, 2 -> [0, 1, 2, 3, 4].
        let t = CorrectionTrajectory::from_flat(3, 1, vec![0.0, 2.0, 4.0]).unwrap();
        close(t.resampled(5).as_slice(), &[0.0, 1.0, 2.0, 3.0, 4.0]);
        close(t.resampled(2).as_slice(), &[0.0, 4.0]);
        close(t.resampled(1).as_slice(), &[0.0]);
        assert!(from_flat_err());
    }

    fn from_flat_err() -> bool {
        CorrectionTrajectory::from_flat(3, 2, vec![0.0; 5]).is_err()
    }

    #[test]
    fn params_deserialize_with_defaults() {
        let p: AntagonistParams = toml::from_str("window_cycles = 21").unwrap();
        assert_eq!(p.window_cycles, 21);
        assert_eq!(p.threshold_n, 9.80665);
        assert_eq!(p.gain_m_per_n, 6e-5);
        assert_eq!(
            p.law,
            AntagonistLaw::InternalForce(InternalForceLaw::default()),
            "the internal-force law by default"
        );
        assert!(toml::from_str::<AntagonistParams>("windw = 3").is_err());
        p.validate().unwrap();
        // A law with some of its switches: the rest take their defaults.
        let p: AntagonistParams =
            toml::from_str("law = { role-gated = { need_threshold = false } }").unwrap();
        let gated = p.law.role_gated().unwrap();
        assert!(gated.pose_hold && !gated.need_threshold, "{gated:?}");
        assert!(p.internal_force_law("test").is_err());
        // A switch of the other law is refused, not ignored.
        let wrong =
            toml::from_str::<AntagonistParams>("law = { internal-force = { pose_hold = false } }");
        assert!(wrong.is_err(), "{wrong:?}");
        let bad_weight = AntagonistParams {
            law: AntagonistLaw::InternalForce(InternalForceLaw {
                antagonist_weight: 0.5,
                ..InternalForceLaw::default()
            }),
            ..AntagonistParams::default()
        };
        assert!(bad_weight.validate().is_err());
        let no_pass = AntagonistParams {
            law: AntagonistLaw::InternalForce(InternalForceLaw {
                torque_neutral_passes: 0,
                ..InternalForceLaw::default()
            }),
            ..AntagonistParams::default()
        };
        assert!(no_pass.validate().is_err());
    }
}
