//! Badminton world of the fake hardware: one shuttle (hanging or dropped), the racket face
//! pose supplied by the plant each step, continuous hit detection and the trial's outcome
//! (one hit, or how close the face came). Pure and deterministic: no I/O, no clocks.

pub mod face;
pub mod hit;
pub mod shuttle;

use glam::DVec3;
use serde::{Deserialize, Serialize};

pub use face::RacketFace;
pub use hit::{Crossing, Hit, closest_approach, plane_crossing, rebound};
pub use shuttle::{GRAVITY_M_S2, Launch, Shuttle, ShuttleConfig};

/// Steps longer than this many substeps are integrated with fewer, longer substeps.
const MAX_SUBSTEPS: usize = 100_000;

/// The scene, as read from the scene TOML (every field optional).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    pub shuttle: ShuttleConfig,
    pub launch: Launch,
    /// Racket-shuttle coefficient of restitution along the face normal, 0..1.
    pub restitution: f64,
    /// Longest integration substep, s; [`World::step`] splits longer steps. The default 0.25 ms
    /// keeps the string's numerical damping (proportional to the substep) well below drag's.
    pub max_substep_s: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            shuttle: ShuttleConfig::default(),
            launch: Launch::default(),
            restitution: 0.8,
            max_substep_s: 2.5e-4,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldConfigError {
    #[error("world config: {field} must be {requirement}, got {value}")]
    OutOfRange {
        field: &'static str,
        requirement: &'static str,
        value: f64,
    },
}

/// Ok if `ok` and `value` is finite, else the error naming `field`.
fn require(
    field: &'static str,
    requirement: &'static str,
    value: f64,
    ok: bool,
) -> Result<(), WorldConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(WorldConfigError::OutOfRange {
            field,
            requirement,
            value,
        })
    }
}

impl WorldConfig {
    pub fn validate(&self) -> Result<(), WorldConfigError> {
        let positive = |field, v: f64| require(field, "> 0", v, v > 0.0);
        let non_negative = |field, v: f64| require(field, ">= 0", v, v >= 0.0);
        let finite = |field, v: f64| require(field, "finite", v, true);
        let s = &self.shuttle;
        positive("shuttle.mass_kg", s.mass_kg)?;
        non_negative("shuttle.reference_area_m2", s.reference_area_m2)?;
        non_negative("shuttle.drag_coefficient", s.drag_coefficient)?;
        non_negative("shuttle.air_density_kg_m3", s.air_density_kg_m3)?;
        non_negative("shuttle.cork_radius_m", s.cork_radius_m)?;
        let e = self.restitution;
        require("restitution", "in [0, 1]", e, (0.0..=1.0).contains(&e))?;
        positive("max_substep_s", self.max_substep_s)?;
        match self.launch {
            Launch::Hanging {
                pivot_m,
                string_length_m,
                swing_angle_rad,
                swing_azimuth_rad,
            } => {
                positive("launch.string_length_m", string_length_m)?;
                finite("launch.pivot_m", pivot_m.element_sum())?;
                finite("launch.swing_angle_rad", swing_angle_rad)?;
                finite("launch.swing_azimuth_rad", swing_azimuth_rad)
            }
            Launch::Dropped {
                start_m,
                release_time_s,
            } => {
                finite("launch.start_m", start_m.element_sum())?;
                finite("launch.release_time_s", release_time_s)
            }
        }
    }
}

/// Closest the shuttle centre came to the face disc.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Approach {
    /// Distance from the cork centre to the (unenlarged) face ellipse, m; subtract the cork
    /// radius for the surface gap. See [`RacketFace::in_plane_distance_m`] for the approximation.
    pub distance_m: f64,
    /// Sim time, s.
    pub time_s: f64,
}

/// What happened in the trial so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The trial's one counted hit.
    pub hit: Option<Hit>,
    /// Closest approach up to the hit (or so far); None before the first step.
    pub closest: Option<Approach>,
}

impl Outcome {
    /// "Missed by X m": centre-to-disc distance of the closest approach, None after a hit.
    pub fn miss_distance_m(&self) -> Option<f64> {
        match self.hit {
            Some(_) => None,
            None => self.closest.map(|a| a.distance_m),
        }
    }

    fn note_approach(&mut self, distance_m: f64, time_s: f64) {
        if self.closest.is_none_or(|a| distance_m < a.distance_m) {
            self.closest = Some(Approach { distance_m, time_s });
        }
    }
}

/// The shuttle plus the trial's hit/miss bookkeeping.
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    config: WorldConfig,
    shuttle: Shuttle,
    time_s: f64,
    previous_face: Option<RacketFace>,
    outcome: Outcome,
}

impl World {
    pub fn new(config: WorldConfig) -> Result<Self, WorldConfigError> {
        config.validate()?;
        Ok(Self {
            config,
            shuttle: Shuttle::new(config.shuttle, config.launch),
            time_s: 0.0,
            previous_face: None,
            outcome: Outcome::default(),
        })
    }

    /// Starts the next trial: shuttle back at launch, outcome cleared, sim time 0.
    pub fn reset(&mut self) {
        self.shuttle.reset();
        self.time_s = 0.0;
        self.previous_face = None;
        self.outcome = Outcome::default();
    }

    /// Advances by `dt_s` (s) with the racket face now at `face_now`; the face is taken to have
    /// moved from the previous call's pose (interpolated in between). Non-positive or NaN
    /// `dt_s` does nothing.
    pub fn step(&mut self, dt_s: f64, face_now: &RacketFace) {
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        let face_then = self.previous_face.unwrap_or(*face_now);
        let n = ((dt_s / self.config.max_substep_s).ceil() as usize).clamp(1, MAX_SUBSTEPS);
        let h = dt_s / n as f64;
        let mut face_a = face_then;
        for i in 0..n {
            let face_b = if i + 1 == n {
                *face_now
            } else {
                face_then.interpolate(face_now, (i + 1) as f64 / n as f64)
            };
            self.substep(self.time_s + i as f64 * h, h, &face_a, &face_b);
            face_a = face_b;
        }
        self.time_s += dt_s;
        self.previous_face = Some(*face_now);
    }

    fn substep(&mut self, t0_s: f64, h_s: f64, face0: &RacketFace, face1: &RacketFace) {
        let p0 = self.shuttle.position_m();
        self.shuttle.step(t0_s, h_s);
        if self.outcome.hit.is_some() {
            return;
        }
        let p1 = self.shuttle.position_m();
        let (s, d) = closest_approach(face0, face1, p0, p1);
        self.outcome.note_approach(d, t0_s + s * h_s);
        let Some(c) = plane_crossing(face0, face1, p0, p1) else {
            return;
        };
        let t_hit = t0_s + c.fraction * h_s;
        self.outcome
            .note_approach(c.face.in_plane_distance_m(c.face_uv_m), t_hit);
        if !c
            .face
            .contains(c.face_uv_m, self.config.shuttle.cork_radius_m)
        {
            return;
        }
        let (v_out, normal_speed) = rebound(
            face0,
            face1,
            h_s,
            &c,
            self.shuttle.velocity_m_s(),
            self.config.restitution,
        );
        self.shuttle.release_with(c.point_m, v_out);
        self.shuttle.step(t_hit, (1.0 - c.fraction) * h_s);
        self.outcome.hit = Some(Hit {
            time_s: t_hit,
            point_m: c.point_m,
            face_uv_m: c.face_uv_m,
            normal_speed_m_s: normal_speed,
            velocity_after_m_s: v_out,
        });
    }

    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    pub fn shuttle(&self) -> &Shuttle {
        &self.shuttle
    }

    /// Cork centre, world, m.
    pub fn shuttle_position_m(&self) -> DVec3 {
        self.shuttle.position_m()
    }

    /// Shuttle velocity, world, m/s.
    pub fn shuttle_velocity_m_s(&self) -> DVec3 {
        self.shuttle.velocity_m_s()
    }

    pub fn outcome(&self) -> &Outcome {
        &self.outcome
    }

    pub fn hit(&self) -> Option<&Hit> {
        self.outcome.hit.as_ref()
    }

    /// Sim time since construction or the last reset, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
}

/// Test helper: face with normal +x (towards the shuttle), long axis up, short axis along -y.
#[cfg(test)]
pub(crate) fn facing_forward(centre_m: DVec3) -> RacketFace {
    use glam::{DMat3, DQuat};
    RacketFace::new(
        centre_m,
        DQuat::from_mat3(&DMat3::from_cols(DVec3::Z, -DVec3::Y, DVec3::X)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec2};

    const DT: f64 = 1e-3;

    /// Face swinging along +x at `speed` m/s through x = 0.55 at t = 50 ms, offset by `offset`.
    fn swing_face(t: f64, speed: f64, offset: DVec3) -> RacketFace {
        let start = DVec3::new(0.55 - speed * 0.05, -0.45, 1.20) - offset;
        facing_forward(start + DVec3::new(speed * t, 0.0, 0.0))
    }

    fn run(world: &mut World, speed: f64, offset: DVec3, steps: usize) {
        for i in 0..steps {
            let face = swing_face((i + 1) as f64 * DT, speed, offset);
            world.step(DT, &face);
        }
    }

    #[test]
    fn default_scene_hangs_still_in_the_hitting_area() {
        let mut w = World::new(WorldConfig::default()).expect("valid default");
        let far = facing_forward(DVec3::new(0.0, -0.45, 1.2));
        for _ in 0..1000 {
            w.step(DT, &far);
        }
        assert!((w.shuttle_position_m() - DVec3::new(0.55, -0.45, 1.2)).length() < 1e-12);
        assert!((w.time_s() - 1.0).abs() < 1e-9);
        assert!(w.hit().is_none());
        assert!((w.outcome().miss_distance_m().expect("tracked") - 0.55).abs() < 1e-9);
    }

    #[test]
    fn swing_hits_and_shuttle_flies_off_along_the_normal() {
        let mut w = World::new(WorldConfig::default()).expect("valid");
        run(&mut w, 15.0, DVec3::new(0.0, 0.0, 0.03), 60);
        let hit = *w.hit().expect("hit");
        assert!((hit.time_s - 0.05).abs() < 1e-9, "t {}", hit.time_s);
        assert!((hit.face_uv_m - DVec2::new(0.03, 0.0)).length() < 1e-9);
        assert!((hit.normal_speed_m_s - 15.0).abs() < 1e-6);
        assert!((hit.velocity_after_m_s - DVec3::new(27.0, 0.0, 0.0)).length() < 1e-6);
        let v = w.shuttle_velocity_m_s();
        assert!(
            v.normalize().dot(DVec3::X) > 0.99 && v.length() > 20.0,
            "{v}"
        );
        assert!(w.shuttle().is_free());
        // Drag slows it (k v^2 ~ 150 m/s^2) but it is well ahead of the face after 10 ms.
        assert!(w.shuttle_position_m().x > 0.55 + 0.2);
        assert_eq!(w.outcome().miss_distance_m(), None);
        assert_eq!(w.outcome().closest.map(|a| a.distance_m), Some(0.0));

        // Only one hit per trial, even if the face comes through again.
        run(&mut w, 15.0, DVec3::ZERO, 60);
        assert_eq!(w.hit(), Some(&hit));

        w.reset();
        assert_eq!(w.hit(), None);
        assert_eq!(w.time_s(), 0.0);
        assert!((w.shuttle_position_m() - DVec3::new(0.55, -0.45, 1.2)).length() < 1e-12);
        assert_eq!(w.shuttle_velocity_m_s(), DVec3::ZERO);
        assert!(!w.shuttle().is_free());
    }

    #[test]
    fn swing_passing_below_misses_and_reports_by_how_much() {
        let mut w = World::new(WorldConfig::default()).expect("valid");
        // Face centre 0.2 m above the shuttle: rim 0.06 m away, more than the cork radius.
        run(&mut w, 15.0, DVec3::new(0.0, 0.0, -0.2), 100);
        assert!(w.hit().is_none());
        let miss = w.outcome().miss_distance_m().expect("tracked");
        assert!((miss - 0.06).abs() < 1e-6, "missed by {miss}");
        let t = w.outcome().closest.expect("tracked").time_s;
        assert!((t - 0.05).abs() < 1e-3, "closest at {t}");
    }

    #[test]
    fn long_steps_are_substepped_and_still_hit() {
        let config = WorldConfig {
            max_substep_s: 1e-3,
            ..WorldConfig::default()
        };
        let mut w = World::new(config).expect("valid");
        // 20 ms frames at 15 m/s: 30 cm between the poses the caller gives.
        for i in 0..5 {
            w.step(0.02, &swing_face((i + 1) as f64 * 0.02, 15.0, DVec3::ZERO));
        }
        let hit = w.hit().expect("hit");
        assert!((hit.time_s - 0.05).abs() < 1e-9);
        assert!(hit.face_uv_m.length() < 1e-9);
    }

    #[test]
    fn same_inputs_give_bit_identical_states() {
        let trial = || {
            let mut w = World::new(WorldConfig::default()).expect("valid");
            for i in 0..400 {
                let t = (i + 1) as f64 * DT;
                let mut face = swing_face(t, 12.0, DVec3::new(0.0, 0.02, 0.04));
                face.orientation =
                    DQuat::from_rotation_z(0.3 * (10.0 * t).sin()) * face.orientation;
                w.step(DT, &face);
            }
            let (p, v) = (w.shuttle_position_m(), w.shuttle_velocity_m_s());
            let hit = w.hit().map(|h| h.time_s.to_bits());
            ([p.x, p.y, p.z, v.x, v.y, v.z].map(f64::to_bits), hit)
        };
        let a = trial();
        assert!(a.1.is_some(), "the trial should hit");
        assert_eq!(a, trial());
    }

    #[test]
    fn config_round_trips_and_partial_config_gets_defaults() {
        let c = WorldConfig::default();
        let json = serde_json::to_string(&c).expect("serialise");
        let back: WorldConfig = serde_json::from_str(&json).expect("parse");
        assert_eq!(back, c);
        let partial: WorldConfig = serde_json::from_str(
            r#"{"restitution": 0.7, "launch": {"mode": "dropped", "start_m": [0.5, -0.4, 1.5], "release_time_s": 0.2}}"#,
        )
        .expect("parse partial");
        assert_eq!(partial.restitution, 0.7);
        assert_eq!(partial.shuttle, ShuttleConfig::default());
        assert!(
            matches!(partial.launch, Launch::Dropped { release_time_s, .. } if release_time_s == 0.2)
        );
        assert!(serde_json::from_str::<WorldConfig>(r#"{"restitusion": 0.7}"#).is_err());
    }

    #[test]
    fn invalid_config_names_the_field() {
        let mut c = WorldConfig::default();
        c.shuttle.mass_kg = 0.0;
        let err = World::new(c).expect_err("zero mass");
        assert!(err.to_string().contains("shuttle.mass_kg"), "{err}");
        let c = WorldConfig {
            launch: Launch::Hanging {
                pivot_m: DVec3::ZERO,
                string_length_m: -1.0,
                swing_angle_rad: 0.0,
                swing_azimuth_rad: 0.0,
            },
            ..WorldConfig::default()
        };
        assert!(
            World::new(c)
                .expect_err("bad string")
                .to_string()
                .contains("string_length_m")
        );
    }
}
