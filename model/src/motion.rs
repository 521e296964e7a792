//! Reference motions: joint-angle keyframes and their interpolation.
//!
//! A motion file (TOML) names the robot's joints in order and lists keyframes:
//!
//! ```toml
//! [motion]
//! name = "forehand"
//! joints = ["sc_elevation", …]   # exactly the robot's joints, in its order
//! hit_time_s = 1.2               # optional: when the racket face should meet the shuttle
//!
//! [[keyframe]]
//! t = 0.0                        # s, strictly increasing, the first at 0
//! q = [0.0, …]                   # rad, within the joint limits
//! ```
//!
//! Between keyframes the angles follow a cubic Hermite spline with Catmull–Rom tangents
//! (zero velocity at the first and last keyframe): smooth velocities, and a swing keeps
//! its speed through the hit keyframe instead of stopping there. The motion ends at the
//! last keyframe's time.

use crate::robot::Robot;
use serde::Deserialize;
use std::path::Path;

pub use crate::file_error::FileError as MotionError;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    motion: RawMotion,
    keyframe: Vec<RawKeyframe>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMotion {
    name: String,
    joints: Vec<String>,
    hit_time_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKeyframe {
    t: f64,
    q: Vec<f64>,
}

/// A validated motion for one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub name: String,
    /// Planned hit time, s from the start, if the motion is a swing.
    pub hit_time_s: Option<f64>,
    /// Keyframe times, s.
    times: Vec<f64>,
    /// Keyframe angles, rad, keyframe-major.
    angles: Vec<Vec<f64>>,
    /// Catmull–Rom tangents at each keyframe, rad/s.
    tangents: Vec<Vec<f64>>,
}

impl Motion {
    /// Reads a motion file and checks it against `robot`.
    pub fn load(path: impl AsRef<Path>, robot: &Robot) -> Result<Motion, MotionError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| MotionError::Io {
            file: path.to_owned(),
            source,
        })?;
        Self::from_toml_str(&text, path, robot)
    }

    /// Parses motion text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &Path, robot: &Robot) -> Result<Motion, MotionError> {
        let raw: RawFile = toml::from_str(text).map_err(|e| MotionError::Parse {
            file: file.to_owned(),
            message: crate::description::toml_message(text, &e),
        })?;
        let err = |item: String, problem: String| MotionError::Invalid {
            file: file.to_owned(),
            item,
            problem,
        };
        let names: Vec<&str> = robot.joint_names().collect();
        if raw.motion.joints.len() != names.len() {
            return Err(err(
                "motion.joints".into(),
                format!(
                    "{} joints listed, robot '{}' has {}",
                    raw.motion.joints.len(),
                    robot.name,
                    names.len()
                ),
            ));
        }
        for (i, (given, want)) in raw.motion.joints.iter().zip(&names).enumerate() {
            if given != want {
                return Err(err(
                    format!("motion.joints[{i}]"),
                    format!("'{given}' does not match the robot's joint '{want}' at that place"),
                ));
            }
        }
        if raw.keyframe.len() < 2 {
            return Err(err(
                "keyframe".into(),
                "a motion needs at least two keyframes".into(),
            ));
        }
        let mut times = Vec::with_capacity(raw.keyframe.len());
        let mut angles = Vec::with_capacity(raw.keyframe.len());
        for (k, kf) in raw.keyframe.iter().enumerate() {
            let item = format!("keyframe {} (t = {})", k + 1, kf.t);
            if !kf.t.is_finite() || (k == 0 && kf.t != 0.0) {
                return Err(err(
                    item,
                    "the first keyframe must be at t = 0 and every t finite".into(),
                ));
            }
            if k > 0 && kf.t <= times[k - 1] {
                return Err(err(item, "keyframe times must strictly increase".into()));
            }
            if kf.q.len() != names.len() {
                return Err(err(
                    item,
                    format!("{} angles, expected {}", kf.q.len(), names.len()),
                ));
            }
            for (j, (&v, joint)) in kf.q.iter().zip(&robot.joints).enumerate() {
                if !v.is_finite() {
                    return Err(err(item, format!("q[{j}] ({}) is not finite", joint.name)));
                }
                if v < joint.lower || v > joint.upper {
                    return Err(err(
                        item,
                        format!(
                            "q[{j}] ({}) = {v} rad is outside its limits [{}, {}]",
                            joint.name, joint.lower, joint.upper
                        ),
                    ));
                }
            }
            times.push(kf.t);
            angles.push(kf.q.clone());
        }
        let duration = *times.last().unwrap_or(&0.0);
        if let Some(h) = raw.motion.hit_time_s
            && !(h.is_finite() && h > 0.0 && h < duration)
        {
            return Err(err(
                "motion.hit_time_s".into(),
                format!("{h} s is not inside the motion (0, {duration}) s"),
            ));
        }
        Ok(Self::from_keyframes(
            raw.motion.name,
            raw.motion.hit_time_s,
            times,
            angles,
        ))
    }

    /// A motion from already validated keyframes (times strictly increasing from 0).
    pub fn from_keyframes(
        name: String,
        hit_time_s: Option<f64>,
        times: Vec<f64>,
        angles: Vec<Vec<f64>>,
    ) -> Motion {
        let n = angles.first().map_or(0, Vec::len);
        let last = times.len().saturating_sub(1);
        let tangents = (0..times.len())
            .map(|k| {
                if k == 0 || k == last {
                    vec![0.0; n]
                } else {
                    (0..n)
                        .map(|j| {
                            (angles[k + 1][j] - angles[k - 1][j]) / (times[k + 1] - times[k - 1])
                        })
                        .collect()
                }
            })
            .collect();
        Motion {
            name,
            hit_time_s,
            times,
            angles,
            tangents,
        }
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        *self.times.last().unwrap_or(&0.0)
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.angles.first().map_or(0, Vec::len)
    }

    /// Number of control cycles at `period_s` (the last sample lands on the end).
    pub fn cycles(&self, period_s: f64) -> u64 {
        (self.duration_s() / period_s).round() as u64 + 1
    }

    /// Angles (rad) at time `t` (s; clamped into the motion) into `out`.
    pub fn sample(&self, t: f64, out: &mut [f64]) {
        let t = t.clamp(0.0, self.duration_s());
        let k = match self.times.iter().rposition(|&tk| tk <= t) {
            Some(k) if k + 1 < self.times.len() => k,
            _ => self.times.len().saturating_sub(2),
        };
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let h = t1 - t0;
        let s = ((t - t0) / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        for (j, o) in out.iter_mut().enumerate().take(self.dof()) {
            *o = h00 * self.angles[k][j]
                + h10 * h * self.tangents[k][j]
                + h01 * self.angles[k + 1][j]
                + h11 * h * self.tangents[k + 1][j];
        }
    }
}
