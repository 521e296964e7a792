//! Shuttlecock as a point mass at the cork centre: gravity, quadratic drag, and either an
//! inextensible (slack-allowed) string, a hold until a release time, or free flight.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Gravity in the world frame (z up), m/s^2.
pub const GRAVITY_M_S2: DVec3 = DVec3::new(0.0, 0.0, -9.81);

/// Aerodynamic and geometric constants; defaults from Cohen et al. 2015 and Law 2.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShuttleConfig {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Drag reference area S, m^2.
    pub reference_area_m2: f64,
    /// Drag coefficient C_D, dimensionless.
    pub drag_coefficient: f64,
    /// Air density rho, kg/m^3.
    pub air_density_kg_m3: f64,
    /// Cork (base) radius, m; enlarges the racket ellipse in the hit test and keeps the cork above the floor.
    pub cork_radius_m: f64,
}

impl Default for ShuttleConfig {
    fn default() -> Self {
        Self {
            mass_kg: 0.005,
            reference_area_m2: 28e-4,
            drag_coefficient: 0.6,
            air_density_kg_m3: 1.2,
            cork_radius_m: 0.013,
        }
    }
}

impl ShuttleConfig {
    /// k in dv/dt = g - k |v| v, 1/m: the whole drag law in one number.
    pub fn drag_per_metre(&self) -> f64 {
        0.5 * self.air_density_kg_m3 * self.drag_coefficient * self.reference_area_m2 / self.mass_kg
    }

    /// Speed at which drag balances gravity, m/s (infinite without drag).
    pub fn terminal_speed_m_s(&self) -> f64 {
        (GRAVITY_M_S2.length() / self.drag_per_metre()).sqrt()
    }
}

/// How a trial starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum Launch {
    /// Cork hanging on a string of `string_length_m` from `pivot_m` (world, m), at rest but
    /// displaced `swing_angle_rad` from the vertical towards the horizontal direction
    /// `swing_azimuth_rad` (0 = +x, pi/2 = +y).
    Hanging {
        pivot_m: DVec3,
        string_length_m: f64,
        #[serde(default)]
        swing_angle_rad: f64,
        #[serde(default)]
        swing_azimuth_rad: f64,
    },
    /// Held still at `start_m` (world, m) until `release_time_s` (s of sim time), then dropped.
    Dropped { start_m: DVec3, release_time_s: f64 },
}

impl Default for Launch {
    /// Cork at (0.55, -0.45, 1.20), inside the hitting area, on a 1 m string.
    fn default() -> Self {
        Launch::Hanging {
            pivot_m: DVec3::new(0.55, -0.45, 2.20),
            string_length_m: 1.0,
            swing_angle_rad: 0.0,
            swing_azimuth_rad: 0.0,
        }
    }
}

impl Launch {
    /// Cork position at the start of the trial, world, m.
    pub fn start_position_m(&self) -> DVec3 {
        match *self {
            Launch::Hanging {
                pivot_m,
                string_length_m,
                swing_angle_rad: a,
                swing_azimuth_rad: az,
            } => {
                let dir = DVec3::new(a.sin() * az.cos(), a.sin() * az.sin(), -a.cos());
                pivot_m + string_length_m * dir
            }
            Launch::Dropped { start_m, .. } => start_m,
        }
    }
}

/// What constrains the shuttle right now.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Tether {
    String { pivot_m: DVec3, length_m: f64 },
    HeldUntil { release_time_s: f64 },
    Free,
}

/// Shuttle state; stepped by [`Shuttle::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct Shuttle {
    config: ShuttleConfig,
    launch: Launch,
    position_m: DVec3,
    velocity_m_s: DVec3,
    tether: Tether,
}

impl Shuttle {
    pub fn new(config: ShuttleConfig, launch: Launch) -> Self {
        let tether = match launch {
            Launch::Hanging {
                pivot_m,
                string_length_m,
                ..
            } => Tether::String {
                pivot_m,
                length_m: string_length_m,
            },
            Launch::Dropped { release_time_s, .. } => Tether::HeldUntil { release_time_s },
        };
        Self {
            config,
            launch,
            position_m: launch.start_position_m(),
            velocity_m_s: DVec3::ZERO,
            tether,
        }
    }

    /// Back to the launch state (string re-attached, held again).
    pub fn reset(&mut self) {
        *self = Self::new(self.config, self.launch);
    }

    /// Cork centre, world, m.
    pub fn position_m(&self) -> DVec3 {
        self.position_m
    }

    /// Velocity, world, m/s.
    pub fn velocity_m_s(&self) -> DVec3 {
        self.velocity_m_s
    }

    pub fn config(&self) -> &ShuttleConfig {
        &self.config
    }

    /// True while neither string nor hold acts (after a hit, a release, or a drop).
    pub fn is_free(&self) -> bool {
        self.tether == Tether::Free
    }

    /// Kinetic plus potential energy (zero at the floor), J.
    pub fn energy_j(&self) -> f64 {
        self.config.mass_kg
            * (0.5 * self.velocity_m_s.length_squared() - GRAVITY_M_S2.dot(self.position_m))
    }

    /// Cuts the string / ends the hold and sets a new state (the racket's rebound).
    pub fn release_with(&mut self, position_m: DVec3, velocity_m_s: DVec3) {
        self.tether = Tether::Free;
        self.position_m = position_m;
        self.velocity_m_s = velocity_m_s;
    }

    /// Advances from sim time `time_s` by `dt_s` (s). Semi-implicit Euler; drag is implicit in
    /// the speed factor so the terminal speed is a fixed point for any dt. The string is a
    /// position projection (position-based dynamics) with velocity = displacement / dt: slack
    /// and re-tautening need no special cases, and it only ever removes energy (a swing loses
    /// ~1 % per second at dt = 1 ms, proportional to dt; drag removes ~7x more).
    pub fn step(&mut self, time_s: f64, dt_s: f64) {
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        let h = match self.tether {
            Tether::HeldUntil { release_time_s } => {
                let end = time_s + dt_s;
                if end <= release_time_s {
                    return;
                }
                self.tether = Tether::Free;
                end - release_time_s.max(time_s)
            }
            _ => dt_s,
        };
        let k = self.config.drag_per_metre();
        let v = self.velocity_m_s;
        let v_free = (v + h * GRAVITY_M_S2) / (1.0 + h * k * v.length());
        let mut x = self.position_m + h * v_free;
        let mut v_new = v_free;
        if let Tether::String { pivot_m, length_m } = self.tether {
            let r = x - pivot_m;
            let d = r.length();
            if d > length_m {
                x = pivot_m + r * (length_m / d);
                v_new = (x - self.position_m) / h;
            }
        }
        // The floor stops the shuttle dead: the trial is over once it lands.
        if x.z < self.config.cork_radius_m {
            x.z = self.config.cork_radius_m;
            v_new = DVec3::ZERO;
        }
        self.position_m = x;
        self.velocity_m_s = v_new;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    fn no_drag() -> ShuttleConfig {
        ShuttleConfig {
            drag_coefficient: 0.0,
            ..ShuttleConfig::default()
        }
    }

    fn pendulum(config: ShuttleConfig, angle: f64) -> Shuttle {
        Shuttle::new(
            config,
            Launch::Hanging {
                pivot_m: DVec3::new(0.55, -0.45, 2.2),
                string_length_m: 1.0,
                swing_angle_rad: angle,
                swing_azimuth_rad: 0.0,
            },
        )
    }

    #[test]
    fn pendulum_energy_does_not_grow_without_drag() {
        // Swing energy m g L (1 - cos 0.3) ~ 2.2 mJ. PBD may only lose energy, at a rate
        // proportional to dt (measured ~10 % per 10 s at 1 ms; drag alone takes ~70 %).
        let swing = 0.005 * 9.81 * (1.0 - 0.3f64.cos());
        for dt in [1e-3, 2.5e-4] {
            let mut s = pendulum(no_drag(), 0.3);
            let e0 = s.energy_j();
            let mut e_max = e0;
            for i in 0..(10.0 / dt) as usize {
                s.step(i as f64 * dt, dt);
                e_max = e_max.max(s.energy_j());
            }
            assert!(
                e_max <= e0 + 1e-12,
                "dt {dt}: energy grew {e0} -> max {e_max}"
            );
            let lost = (e0 - s.energy_j()) / swing;
            assert!(
                lost < 110.0 * dt,
                "dt {dt}: lost {lost} of the swing energy in 10 s"
            );
            assert!((s.position_m() - DVec3::new(0.55, -0.45, 2.2)).length() <= 1.0 + 1e-12);
        }
    }

    #[test]
    fn one_metre_pendulum_period_is_about_two_seconds() {
        let amp: f64 = 0.1;
        let mut s = pendulum(no_drag(), amp);
        let mut crossings = Vec::new();
        let mut prev = s.position_m().x - 0.55;
        for i in 0..10_000 {
            let t = i as f64 * DT;
            s.step(t, DT);
            let x = s.position_m().x - 0.55;
            if prev > 0.0 && x <= 0.0 {
                crossings.push(t + DT * prev / (prev - x));
            }
            prev = x;
        }
        assert!(crossings.len() >= 4, "crossings {crossings:?}");
        let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        let expected =
            2.0 * std::f64::consts::PI * (1.0 / 9.81f64).sqrt() * (1.0 + amp * amp / 16.0);
        assert!(
            (period - expected).abs() < 0.005,
            "period {period} s, expected {expected} s"
        );
    }

    fn drop_from(z: f64, release: f64) -> Shuttle {
        Shuttle::new(
            ShuttleConfig::default(),
            Launch::Dropped {
                start_m: DVec3::new(0.5, -0.4, z),
                release_time_s: release,
            },
        )
    }

    #[test]
    fn dropped_shuttle_is_held_then_reaches_2_35_m_s_after_0_3_m() {
        let mut s = drop_from(2.0, 0.1005);
        let mut t = 0.0;
        let (mut prev_drop, mut prev_speed) = (0.0, 0.0);
        let speed_at_03 = loop {
            s.step(t, DT);
            t += DT;
            if t < 0.1 {
                assert_eq!(s.position_m(), DVec3::new(0.5, -0.4, 2.0));
                assert!(!s.is_free());
            }
            let (drop, speed) = (2.0 - s.position_m().z, s.velocity_m_s().length());
            if drop >= 0.3 {
                break prev_speed + (speed - prev_speed) * (0.3 - prev_drop) / (drop - prev_drop);
            }
            (prev_drop, prev_speed) = (drop, speed);
            assert!(t < 2.0, "never fell 0.3 m");
        };
        // Analytic: v_t sqrt(1 - exp(-2 k h)) = 2.3546 m/s; without drag it would be 2.426 m/s.
        let k = ShuttleConfig::default().drag_per_metre();
        let analytic = ShuttleConfig::default().terminal_speed_m_s()
            * (1.0 - (-2.0 * k * 0.3f64).exp()).sqrt();
        assert!((analytic - 2.35).abs() < 0.01);
        assert!(
            (speed_at_03 - analytic).abs() < 0.01,
            "{speed_at_03} vs {analytic}"
        );
    }

    #[test]
    fn terminal_speed_is_about_7_m_s() {
        let mut s = drop_from(100.0, 0.0);
        for i in 0..5000 {
            s.step(i as f64 * DT, DT);
        }
        let v = s.velocity_m_s();
        assert!((v.length() - 6.976).abs() < 0.02, "speed {v}");
        assert!(v.z < 0.0 && v.x == 0.0 && v.y == 0.0);
        assert!((ShuttleConfig::default().terminal_speed_m_s() - 6.976).abs() < 0.001);
    }

    #[test]
    fn slack_string_lets_the_shuttle_fall_freely_until_taut() {
        let mut s = pendulum(ShuttleConfig::default(), 0.0);
        // Thrown upwards at 2 m/s: the string goes slack, the cork rises ~0.2 m and falls back.
        s.velocity_m_s = DVec3::new(0.0, 0.0, 2.0);
        let mut z_max: f64 = 0.0;
        for i in 0..1000 {
            s.step(i as f64 * DT, DT);
            z_max = z_max.max(s.position_m().z);
        }
        assert!(z_max > 1.35 && z_max < 1.41, "peak {z_max}");
        assert!(
            (s.position_m().z - 1.2).abs() < 1e-9,
            "back on the taut string"
        );
    }
}
