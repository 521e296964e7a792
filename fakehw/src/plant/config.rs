//! The plant's tuning, read from the fake-hardware TOML (every field optional).
//!
//! Defaults are chosen so that the paper's Eq. 2 at 1 kHz, closed around this plant, is
//! stable and tracks: the boards' tension loop settles in ~0.5 ms, the elastic element is
//! several times stiffer than Eq. 2's k so that k decides the joint stiffness, and the
//! path errors are large enough that the antagonists' internal force clearly exceeds the
//! paper's 1 kgf threshold (DOMAIN.md, "Why the errors exist").

use serde::Deserialize;

use super::PlantError;

/// The shipped robot's identity: the seed of its tendon-path errors (see
/// [`PathErrorConfig::default`] for why this one). `--identity` on the experiments and on
/// `myoflow sim track` picks another robot with the same error distribution.
pub const SHIPPED_IDENTITY: u64 = 14;

/// Everything the plant can be tuned with.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Integration substeps per 1 ms control period (semi-implicit Euler), count.
    pub substeps: u32,
    /// Extra joint damping while [`super::Plant::settle_held`] brings the arm to rest,
    /// N m s/rad (not used otherwise).
    pub settle_damping_n_m_s_per_rad: f64,
    pub errors: PathErrorConfig,
    pub elastic: ElasticConfig,
    pub motor: MotorConfig,
    pub sensors: SensorConfig,
    pub watchdog: WatchdogConfig,
    pub limits: LimitConfig,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            substeps: 10,
            settle_damping_n_m_s_per_rad: 3.0,
            errors: PathErrorConfig::default(),
            elastic: ElasticConfig::default(),
            motor: MotorConfig::default(),
            sensors: SensorConfig::default(),
            watchdog: WatchdogConfig::default(),
            limits: LimitConfig::default(),
        }
    }
}

/// How the true robot's tendon paths and wire zeros differ from the model's.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathErrorConfig {
    /// Seed of the path errors: the identity of "this" robot. Kept apart from the plant's
    /// noise seed so that trials with different noise run on the same body.
    pub seed: u64,
    /// Smallest displacement of a via point not on the base link, m.
    pub via_point_min_m: f64,
    /// Largest displacement of a via point not on the base link, m.
    pub via_point_max_m: f64,
    /// Each joint's error in the pose the wire lengths were zeroed at, uniform in
    /// +-this, rad (see [`super::PathErrors`]).
    pub calibration_pose_error_max_rad: f64,
    /// Each muscle's own zero error left after the calibration (encoder, wire seated on
    /// the pulley), uniform in +-this, m.
    pub wire_offset_max_m: f64,
}

impl Default for PathErrorConfig {
    fn default() -> Self {
        // The shipped robot must be one on which the forehand planned on the model misses
        // (issue 3, the paper's swing 1), yet near enough to be corrected from the cameras,
        // and whose antagonists pull hard in the dynamic motion (experiment 1).
        // - Via points 2-8 mm off (DOMAIN.md): the moment arms are wrong, so antagonists
        //   are stretched more or less than the model says as the joints move.
        // - The wires were zeroed in a calibration pose that the arm held only to within
        //   +-0.2 rad (11 deg) per joint, a tendon-driven arm having no joint sensors to
        //   check it: every wire across a joint then carries the same joint-angle error,
        //   which moves the arm without tensing it. Calibrating also cancels the via-point
        //   errors at that pose, so the rest of the internal force grows with the motion.
        // - A residual +-8 mm per wire: the encoder's and the elastic unit's zero, the wire
        //   seated on its pulley, creep since the calibration.
        // The seed is the robot's identity. With these sizes few robots miss: most passes
        // still cross the 0.28 x 0.22 m face somewhere along the swing. Seed 14 is the
        // first of seeds 1-40 whose forehand misses by more than the face's half width
        // (0.12 m; `cargo run --release -p myoflow-fakehw --example identity_scan -- 1 40`);
        // fakehw/tests/swing.rs checks what it must show.
        Self {
            seed: SHIPPED_IDENTITY,
            via_point_min_m: 0.002,
            via_point_max_m: 0.008,
            calibration_pose_error_max_rad: 0.2,
            wire_offset_max_m: 0.008,
        }
    }
}

impl PlantConfig {
    /// The same plant on another robot: `identity` seeds the tendon-path errors (the error
    /// sizes stay the configured ones), so robots differ only by their draw.
    pub fn with_identity(mut self, identity: u64) -> Self {
        self.errors.seed = identity;
        self
    }
}

impl PathErrorConfig {
    /// No error at all: the true robot is the model.
    pub fn none() -> Self {
        Self {
            seed: 0,
            via_point_min_m: 0.0,
            via_point_max_m: 0.0,
            calibration_pose_error_max_rad: 0.0,
            wire_offset_max_m: 0.0,
        }
    }
}

/// The nonlinear elastic unit in series with each wire:
/// stretch x = l_true(q) - L - slack; T = 0 if x <= 0, else
/// clamp(k1 x + k2 x^2 + c xdot, 0, t_max_scale * T_max).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ElasticConfig {
    /// Linear stiffness k1, N/m.
    pub k1_n_per_m: f64,
    /// Quadratic stiffening k2, N/m^2.
    pub k2_n_per_m2: f64,
    /// Damping c on the stretch rate, N s/m.
    pub damping_n_s_per_m: f64,
    /// Stretch at which the element starts to carry load, m.
    pub slack_m: f64,
    /// The element saturates at this multiple of the muscle's T_max, factor.
    pub t_max_scale: f64,
}

impl Default for ElasticConfig {
    fn default() -> Self {
        Self {
            // 300 N/mm at zero stretch, ~310 N/mm at T_max (1 mm): many times Eq. 2's k
            // (18 N/mm), so the controller decides the joint stiffness (series stiffness
            // 17 N/mm; at 100 N/mm it was 15 N/mm and the arm sagged that much more under
            // gravity, Eq. 2 being a pure spring).
            k1_n_per_m: 300_000.0,
            k2_n_per_m2: 5.0e6,
            damping_n_s_per_m: 20.0,
            slack_m: 0.0,
            t_max_scale: 1.0,
        }
    }
}

/// The motor board's inner tension loop: wire speed dL/dt = -gain (T_target - T),
/// saturated at +-max_speed.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorConfig {
    /// Wire speed per newton of tension error, m/(s N).
    pub tension_gain_m_per_s_n: f64,
    /// Largest wire speed either way, m/s.
    pub max_speed_m_per_s: f64,
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            // The wire yields at 1/gain = 150 N per m/s of speed beyond its target: that
            // drag is most of the arm's damping and also what a stretched antagonist
            // resists a fast motion with. Tension time constant 1 / (k1 gain) = 0.5 ms.
            tension_gain_m_per_s_n: 1.0 / 150.0,
            max_speed_m_per_s: 0.4,
        }
    }
}

/// What the boards report.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Encoder resolution of the wire length, m (0: exact).
    pub length_resolution_m: f64,
    /// Tension sensor resolution, N (0: exact).
    pub tension_resolution_n: f64,
    /// Standard deviation of the tension sensor's Gaussian noise, N.
    pub tension_noise_std_n: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            length_resolution_m: 1e-5,
            tension_resolution_n: 0.1,
            tension_noise_std_n: 0.3,
        }
    }
}

/// The board watchdog: without a new target for `timeout_ns`, relax to T_offset.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    pub enabled: bool,
    /// Longest time without a command before the motors relax, ns of simulated time.
    pub timeout_ns: u64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            timeout_ns: 50_000_000,
        }
    }
}

/// The joint-limit stops: a stiff one-sided spring-damper beyond each limit.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitConfig {
    /// Stop stiffness, N m/rad.
    pub stiffness_n_m_per_rad: f64,
    /// Stop damping while penetrating, N m s/rad.
    pub damping_n_m_s_per_rad: f64,
}

impl Default for LimitConfig {
    fn default() -> Self {
        Self {
            stiffness_n_m_per_rad: 5_000.0,
            damping_n_m_s_per_rad: 20.0,
        }
    }
}

fn invalid(item: &str, problem: String) -> PlantError {
    PlantError::InvalidConfig {
        item: item.to_owned(),
        problem,
    }
}

fn finite_at_least(item: &str, v: f64, min: f64) -> Result<(), PlantError> {
    if v.is_finite() && v >= min {
        Ok(())
    } else {
        Err(invalid(
            item,
            format!("must be finite and >= {min}, got {v}"),
        ))
    }
}

fn finite_positive(item: &str, v: f64) -> Result<(), PlantError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(item, format!("must be finite and > 0, got {v}")))
    }
}

impl PlantConfig {
    /// Checks every field; the error names the field (`plant.elastic.k1_n_per_m`...).
    pub fn validate(&self) -> Result<(), PlantError> {
        if !(1..=1000).contains(&self.substeps) {
            return Err(invalid(
                "plant.substeps",
                format!("must be in 1..=1000, got {}", self.substeps),
            ));
        }
        finite_at_least(
            "plant.settle_damping_n_m_s_per_rad",
            self.settle_damping_n_m_s_per_rad,
            0.0,
        )?;
        let e = &self.errors;
        finite_at_least("plant.errors.via_point_min_m", e.via_point_min_m, 0.0)?;
        finite_at_least("plant.errors.via_point_max_m", e.via_point_max_m, 0.0)?;
        if e.via_point_min_m > e.via_point_max_m {
            return Err(invalid(
                "plant.errors",
                format!(
                    "via_point_min_m {} exceeds via_point_max_m {}",
                    e.via_point_min_m, e.via_point_max_m
                ),
            ));
        }
        finite_at_least("plant.errors.wire_offset_max_m", e.wire_offset_max_m, 0.0)?;
        finite_at_least(
            "plant.errors.calibration_pose_error_max_rad",
            e.calibration_pose_error_max_rad,
            0.0,
        )?;
        let el = &self.elastic;
        finite_positive("plant.elastic.k1_n_per_m", el.k1_n_per_m)?;
        finite_at_least("plant.elastic.k2_n_per_m2", el.k2_n_per_m2, 0.0)?;
        finite_at_least("plant.elastic.damping_n_s_per_m", el.damping_n_s_per_m, 0.0)?;
        finite_at_least("plant.elastic.slack_m", el.slack_m, 0.0)?;
        finite_positive("plant.elastic.t_max_scale", el.t_max_scale)?;
        let m = &self.motor;
        finite_positive(
            "plant.motor.tension_gain_m_per_s_n",
            m.tension_gain_m_per_s_n,
        )?;
        finite_positive("plant.motor.max_speed_m_per_s", m.max_speed_m_per_s)?;
        // The tension loop is integrated explicitly at the substep: its pole k1 gain must
        // stay well inside the explicit-Euler region, and the damping feed-through
        // c gain (tension now from tension one substep ago) must stay below 1.
        let dt = super::CONTROL_PERIOD_S / f64::from(self.substeps);
        let k_top = el.k1_n_per_m + 2.0 * el.k2_n_per_m2 * 0.02;
        let pole = k_top * m.tension_gain_m_per_s_n * dt;
        if pole > 0.5 {
            return Err(invalid(
                "plant.motor.tension_gain_m_per_s_n",
                format!(
                    "tension loop too fast for {} substeps: (k1 + 2 k2 * 0.02 m) * gain * dt = {pole:.3} > 0.5; lower the gain or add substeps",
                    self.substeps
                ),
            ));
        }
        let feed = el.damping_n_s_per_m * m.tension_gain_m_per_s_n;
        if feed >= 0.5 {
            return Err(invalid(
                "plant.elastic.damping_n_s_per_m",
                format!("damping * motor gain = {feed:.3} must stay below 0.5"),
            ));
        }
        let s = &self.sensors;
        finite_at_least(
            "plant.sensors.length_resolution_m",
            s.length_resolution_m,
            0.0,
        )?;
        finite_at_least(
            "plant.sensors.tension_resolution_n",
            s.tension_resolution_n,
            0.0,
        )?;
        finite_at_least(
            "plant.sensors.tension_noise_std_n",
            s.tension_noise_std_n,
            0.0,
        )?;
        if self.watchdog.enabled && self.watchdog.timeout_ns == 0 {
            return Err(invalid(
                "plant.watchdog.timeout_ns",
                "must be > 0 when the watchdog is enabled".to_owned(),
            ));
        }
        let l = &self.limits;
        finite_at_least(
            "plant.limits.stiffness_n_m_per_rad",
            l.stiffness_n_m_per_rad,
            0.0,
        )?;
        finite_at_least(
            "plant.limits.damping_n_m_s_per_rad",
            l.damping_n_m_s_per_rad,
            0.0,
        )?;
        Ok(())
    }
}
