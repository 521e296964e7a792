//! The driver's control cycle: Eq. (2), the clamp and the watchdog.
//!
//! Watchdog timeline, all derived from the reference in use and `now_ns` (so it is exact
//! and independent of how often `step` runs): the reference was published at `p`; it is
//! fresh while `now - p <= watchdog_ns`. The watchdog trips at `trip = p + watchdog_ns`;
//!
//! - `trip < now < trip + hold_ns`: HOLD, Eq. (2) on the last reference with the live
//!   lengths (the muscles keep their length control, the arm stays where it is);
//! - `trip + hold_ns <= now < trip + hold_ns + ramp_ns`: RAMP, the spring part of Eq. (2)
//!   is scaled by `1 - f`, `f = (now - trip - hold_ns) / ramp_ns`, so every target goes
//!   linearly in time (for a still arm) from the hold value to its offset tension, with
//!   no step at either end;
//! - afterwards: OFFSET, every muscle at T_offset.
//!
//! A fresh valid reference ends any of these at once. A reference only becomes "the one
//! in use" if it is fresh and valid when it arrives: a stale one never starts tracking, and
//! an out-of-order older one never replaces a newer one.

use myoflow_model::Robot;
use myoflow_model::laws::motor::{clamp_tensions, target_tensions};
use myoflow_schema::{
    MAX_MUSCLES, MotorCommand, MuscleRef, MuscleState, SensorReading, StageHealth, Trace,
};

use crate::params::MotorDriverParams;

/// The driver could not be built: the robot or the parameters are unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriverError {
    #[error("motor driver: robot '{robot}' has {muscles} muscles, the wire carries 1..={max}")]
    MuscleCount {
        robot: String,
        muscles: usize,
        max: usize,
    },
    #[error("motor driver: robot '{robot}', muscle '{muscle}': {problem}")]
    Muscle {
        robot: String,
        muscle: String,
        problem: String,
    },
    #[error("motor driver: parameter `{param}` {problem}")]
    Param {
        param: &'static str,
        problem: String,
    },
}

/// What the driver commands this cycle. [`DriverMode::code`] is what goes into
/// `MotorCommand::safe_state` and `MuscleState::watchdog` (0 only while tracking).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriverMode {
    /// No reference has been accepted yet: offset tensions.
    Idle,
    /// Eq. (2) on a fresh reference.
    Tracking,
    /// Watchdog tripped: Eq. (2) on the last reference.
    Hold,
    /// Watchdog: spring part of Eq. (2) ramping to zero.
    Ramp,
    /// Watchdog ramp finished: offset tensions until a fresh reference arrives.
    Offset,
    /// [`MotorDriver::shutdown`] was called: offset tensions for good.
    Shutdown,
}

impl DriverMode {
    /// Wire code: Tracking 0, Hold 1, Ramp 2, Offset 3, Idle 4, Shutdown 5.
    pub const fn code(self) -> u32 {
        match self {
            DriverMode::Tracking => 0,
            DriverMode::Hold => 1,
            DriverMode::Ramp => 2,
            DriverMode::Offset => 3,
            DriverMode::Idle => 4,
            DriverMode::Shutdown => 5,
        }
    }

    /// The stage health the heartbeat should report in this mode.
    pub const fn health(self) -> StageHealth {
        match self {
            DriverMode::Idle => StageHealth::STARTING,
            DriverMode::Tracking => StageHealth::RUNNING,
            DriverMode::Hold => StageHealth::WATCHDOG_HOLD,
            DriverMode::Ramp | DriverMode::Offset => StageHealth::WATCHDOG_RAMP,
            DriverMode::Shutdown => StageHealth::STOPPING,
        }
    }
}

/// What one [`MotorDriver::step`] did, for statistics and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// What was commanded this cycle.
    pub mode: DriverMode,
    /// Progress of the watchdog ramp, 0..=1 (0 while tracking or holding, 1 at offset).
    pub ramp_fraction: f64,
    /// Age of the reference in use, ns (0 when there is none).
    pub reference_age_ns: u64,
    /// The reference passed in was refused (wrong muscle count or a non-finite length); the
    /// previous one stays in use and the watchdog keeps counting.
    pub reference_rejected: bool,
    /// Muscles commanded their offset because their measured length was missing, not
    /// finite, or implausibly far from the reference.
    pub sensor_faults: usize,
    /// Targets the `[0, T_max]` clamp changed this cycle (saturation count).
    pub clamped: usize,
}

/// Eq. (2) with limits and watchdog for one robot; all storage is fixed at construction.
#[derive(Debug, Clone)]
pub struct MotorDriver {
    params: MotorDriverParams,
    muscles: usize,
    k_n_per_m: Vec<f64>,
    offset_n: Vec<f64>,
    t_max_n: Vec<f64>,
    /// The reference in use: the last one that was valid and fresh when it arrived.
    held: Option<MuscleRef>,
    shut_down: bool,
    rejected_references: u64,
}

impl MotorDriver {
    /// A driver for `robot`'s muscles (k, T_offset and T_max from its description).
    /// Refuses gains or tensions that would let Eq. (2) command something unsafe.
    pub fn new(robot: &Robot, params: MotorDriverParams) -> Result<Self, DriverError> {
        let m = robot.muscle_count();
        if m == 0 || m > MAX_MUSCLES {
            return Err(DriverError::MuscleCount {
                robot: robot.name.clone(),
                muscles: m,
                max: MAX_MUSCLES,
            });
        }
        for mu in &robot.muscles {
            let bad = |problem: String| DriverError::Muscle {
                robot: robot.name.clone(),
                muscle: mu.name.clone(),
                problem,
            };
            if !(mu.k.is_finite() && mu.k >= 0.0) {
                return Err(bad(format!("k must be finite and >= 0 N/m, got {}", mu.k)));
            }
            if !(mu.t_max.is_finite() && mu.t_max > 0.0) {
                return Err(bad(format!(
                    "t_max must be finite and > 0 N, got {}",
                    mu.t_max
                )));
            }
            if !(mu.t_offset.is_finite() && mu.t_offset >= 0.0 && mu.t_offset <= mu.t_max) {
                return Err(bad(format!(
                    "t_offset must be within [0, t_max = {}] N, got {}",
                    mu.t_max, mu.t_offset
                )));
            }
        }
        if params.watchdog_ns == 0 {
            return Err(DriverError::Param {
                param: "watchdog_ns",
                problem: "must be > 0 ns".into(),
            });
        }
        if !(params.max_length_error_m.is_finite() && params.max_length_error_m > 0.0) {
            return Err(DriverError::Param {
                param: "max_length_error_m",
                problem: format!(
                    "must be finite and > 0 m, got {}",
                    params.max_length_error_m
                ),
            });
        }
        Ok(Self {
            params,
            muscles: m,
            k_n_per_m: robot.muscles.iter().map(|mu| mu.k).collect(),
            offset_n: robot.muscles.iter().map(|mu| mu.t_offset).collect(),
            t_max_n: robot.muscles.iter().map(|mu| mu.t_max).collect(),
            held: None,
            shut_down: false,
            rejected_references: 0,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &MotorDriverParams {
        &self.params
    }

    /// Number of muscles driven.
    pub fn muscles(&self) -> usize {
        self.muscles
    }

    /// Offset tension T_offset per muscle, N.
    pub fn offset_tensions(&self) -> &[f64] {
        &self.offset_n
    }

    /// The reference in use (held during the watchdog), if any.
    pub fn reference_in_use(&self) -> Option<&MuscleRef> {
        self.held.as_ref()
    }

    /// References refused since start (wrong count or non-finite lengths).
    pub fn rejected_references(&self) -> u64 {
        self.rejected_references
    }

    /// One control cycle.
    ///
    /// `reference`: the newest reference from the converter (the same one as last cycle if
    /// nothing new arrived; `None` if none ever did). `sensors`: the newest reading.
    /// Writes every field of `cmd` and `state` except `header.tick` and `header.seq`, which
    /// belong to the publisher: `publish_ns = now_ns`; `cmd.header.trace` is the trace of the
    /// reference in use (so capture-to-command latency follows the whole loop),
    /// `state.header.trace` the sensor reading's.
    ///
    /// Invalid inputs, documented because they decide what the arm does:
    /// - a reference with the wrong `count` or a non-finite length is refused; the previous
    ///   reference stays in use and ages, so the watchdog handles a converter that only
    ///   sends garbage exactly like one that sends nothing;
    /// - a sensor reading with the wrong `count` puts every muscle at its offset; a single
    ///   muscle whose length is not finite or further than `max_length_error_m` from its
    ///   reference gets its offset (the others keep Eq. (2)); in `state` a muscle the
    ///   reading does not cover has NaN length and tension (= not measured);
    /// - whatever survives, `clamp_tensions` bounds every target to `[0, T_max]` (NaN -> 0).
    ///
    /// Does not allocate.
    pub fn step(
        &mut self,
        now_ns: u64,
        reference: Option<&MuscleRef>,
        sensors: &SensorReading,
        cmd: &mut MotorCommand,
        state: &mut MuscleState,
    ) -> StepReport {
        let m = self.muscles;
        let mut report = StepReport {
            mode: DriverMode::Idle,
            ramp_fraction: 0.0,
            reference_age_ns: 0,
            reference_rejected: false,
            sensor_faults: 0,
            clamped: 0,
        };
        if let Some(r) = reference {
            if !self.valid_reference(r) {
                report.reference_rejected = true;
                self.rejected_references += 1;
            } else if now_ns.saturating_sub(r.header.publish_ns) <= self.params.watchdog_ns
                && self
                    .held
                    .is_none_or(|h| r.header.publish_ns >= h.header.publish_ns)
            {
                self.held = Some(*r);
            }
        }

        let (mode, spring_scale) = self.mode_at(now_ns);
        report.mode = mode;
        report.ramp_fraction = match mode {
            DriverMode::Ramp => 1.0 - spring_scale,
            DriverMode::Offset => 1.0,
            _ => 0.0,
        };
        let in_use = match mode {
            DriverMode::Tracking | DriverMode::Hold | DriverMode::Ramp => self.held.as_ref(),
            _ => None,
        };
        if let Some(h) = in_use {
            report.reference_age_ns = now_ns.saturating_sub(h.header.publish_ns);
        }

        let out = &mut cmd.target_tension_n[..m];
        match in_use {
            None => out.copy_from_slice(&self.offset_n),
            Some(_) if sensors.count as usize != m => {
                out.copy_from_slice(&self.offset_n);
                report.sensor_faults = m;
            }
            Some(h) => {
                let l = &sensors.length_m[..m];
                let l_ref = &h.length_ref_m[..m];
                // Cannot fail: every slice has m entries.
                if target_tensions(&self.k_n_per_m, l, l_ref, &self.offset_n, out).is_err() {
                    out.copy_from_slice(&self.offset_n);
                    report.sensor_faults = m;
                }
                for i in 0..m {
                    let off = self.offset_n[i];
                    let plausible = l[i].is_finite()
                        && (l[i] - l_ref[i]).abs() <= self.params.max_length_error_m;
                    if !plausible {
                        out[i] = off;
                        report.sensor_faults += 1;
                    } else if spring_scale < 1.0 {
                        out[i] = off + spring_scale * (out[i] - off);
                    }
                }
            }
        }
        // Cannot fail: both slices have m entries. On the impossible error relax fully.
        report.clamped = match clamp_tensions(out, &self.t_max_n) {
            Ok(n) => n,
            Err(_) => {
                out.fill(0.0);
                m
            }
        };
        cmd.target_tension_n[m..].fill(0.0);
        cmd.header.publish_ns = now_ns;
        cmd.header.trace = in_use.map_or(Trace::ZERO, |h| h.header.trace);
        cmd.count = m as u32;
        cmd.safe_state = mode.code();

        state.header.publish_ns = now_ns;
        state.header.trace = sensors.header.trace;
        state.count = m as u32;
        state.watchdog = mode.code();
        (state.trial, state.cycle, state.antagonist_mask) =
            in_use.map_or((0, 0, 0), |h| (h.trial, h.cycle, h.antagonist_mask));
        let covered = (sensors.count as usize).min(m);
        state.length_m[..covered].copy_from_slice(&sensors.length_m[..covered]);
        state.tension_n[..covered].copy_from_slice(&sensors.tension_n[..covered]);
        state.length_m[covered..m].fill(f64::NAN);
        state.tension_n[covered..m].fill(f64::NAN);
        state.length_m[m..].fill(0.0);
        state.tension_n[m..].fill(0.0);
        state.target_tension_n = cmd.target_tension_n;
        report
    }

    /// Offset tensions for every muscle, and the driver stays there: every later `step`
    /// commands the offset too, whatever reference arrives.
    pub fn shutdown(&mut self, cmd: &mut MotorCommand) {
        self.shut_down = true;
        let m = self.muscles;
        cmd.target_tension_n[..m].copy_from_slice(&self.offset_n);
        cmd.target_tension_n[m..].fill(0.0);
        cmd.header.trace = Trace::ZERO;
        cmd.count = m as u32;
        cmd.safe_state = DriverMode::Shutdown.code();
    }

    fn valid_reference(&self, r: &MuscleRef) -> bool {
        r.count as usize == self.muscles
            && r.length_ref_m[..self.muscles].iter().all(|l| l.is_finite())
    }

    /// The mode at `now_ns` and the factor on the spring part of Eq. (2) (1 outside the ramp).
    fn mode_at(&self, now_ns: u64) -> (DriverMode, f64) {
        if self.shut_down {
            return (DriverMode::Shutdown, 0.0);
        }
        let Some(h) = &self.held else {
            return (DriverMode::Idle, 0.0);
        };
        let p = &self.params;
        let age = now_ns.saturating_sub(h.header.publish_ns);
        if age <= p.watchdog_ns {
            return (DriverMode::Tracking, 1.0);
        }
        let since_trip = age - p.watchdog_ns;
        if since_trip < p.hold_ns {
            return (DriverMode::Hold, 1.0);
        }
        let into_ramp = since_trip - p.hold_ns;
        if into_ramp < p.ramp_ns {
            let f = into_ramp as f64 / p.ramp_ns as f64;
            (DriverMode::Ramp, 1.0 - f)
        } else {
            (DriverMode::Offset, 0.0)
        }
    }
}
