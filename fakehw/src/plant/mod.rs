//! The plant of the fake hardware: a simulated musculoskeletal arm with the *true* tendon
//! paths, its motor boards and their sensors.
//!
//! Per 1 ms control period ([`Plant::step`]) the plant runs `substeps` semi-implicit Euler
//! steps of
//!
//! `M(q) qdd = -G_true(q)^T T + tau_gravity(q) - C(q, qd) qd - D qd - K q + tau_limits(q)`
//!
//! where T comes from each muscle's elastic element, stretched between the true tendon
//! path l_true(q) and the wire the motor reels (length L). The minus sign on G^T T: a
//! tension pulls its path shorter, and G = dl/dq. Damping and the limit stops are taken
//! implicitly (added to M's diagonal, scaled by the substep), so stiff stops cannot make
//! the explicit part unstable.
//!
//! The motor boards follow the last targets of [`Plant::set_targets`], clamped to
//! [0, T_max], until their watchdog trips; the sensors report L quantised and T noisy and
//! quantised (seeded). Everything else is ground truth for tests and for the world and
//! camera simulation: joint state, true tensions, the true robot and its frames.
//!
//! Determinism: the state evolves by a fixed sequence of f64 operations from the seed and
//! the inputs; there is no clock, no hash-map iteration, and [`Plant::state_hash`] is an
//! FNV-1a over the bit patterns of the whole state.

mod config;
/// The arm's rigid-body dynamics, the model crate's (the plant and the modifier share it).
pub use myoflow_model::dynamics;
mod errors;
pub mod muscle;
pub mod sensors;
mod watchdog;

pub use config::{
    ElasticConfig, LimitConfig, MotorConfig, PathErrorConfig, PlantConfig, SHIPPED_IDENTITY,
    SensorConfig, WatchdogConfig,
};
pub use errors::{PathErrors, TrueRobot};
pub use watchdog::Watchdog;

use dynamics::{Cholesky, Dynamics};
use myoflow_model::laws::motor::{clamp_tension, target_tension};
use myoflow_model::{Kinematics, Robot};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One control period, ns.
pub const CONTROL_PERIOD_NS: u64 = 1_000_000;
/// One control period, s.
pub const CONTROL_PERIOD_S: f64 = 1e-3;

/// The ChaCha stream of the sensor noise (the path errors use their own seed).
const NOISE_STREAM: u64 = 7;

/// Something the plant could not accept.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("plant config: {item}: {problem}")]
    InvalidConfig { item: String, problem: String },
    #[error("plant: robot '{item}': {problem}")]
    Robot { item: String, problem: String },
    #[error("plant: {item}: {arg} has {got} entries, expected {expected}")]
    LengthMismatch {
        item: &'static str,
        arg: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("plant: {item}: joint '{joint}': {problem}")]
    InvalidPose {
        item: &'static str,
        joint: String,
        problem: String,
    },
}

fn check_len(
    item: &'static str,
    arg: &'static str,
    got: usize,
    expected: usize,
) -> Result<(), PlantError> {
    if got == expected {
        Ok(())
    } else {
        Err(PlantError::LengthMismatch {
            item,
            arg,
            got,
            expected,
        })
    }
}

/// The simulated arm. See the module documentation.
#[derive(Debug, Clone)]
pub struct Plant {
    config: PlantConfig,
    truth: TrueRobot,
    kin: Kinematics,
    dynamics: Dynamics,
    chol: Cholesky,
    /// True muscle Jacobian at the current pose, m/rad.
    g: DMatrix<f64>,
    t_offset: Vec<f64>,
    t_max: Vec<f64>,
    wire_offset: Vec<f64>,
    // State.
    q: Vec<f64>,
    qd: Vec<f64>,
    wire: Vec<f64>,
    tension: Vec<f64>,
    commanded: Vec<f64>,
    effective: Vec<f64>,
    watchdog: Watchdog,
    rng: ChaCha8Rng,
    time_ns: u64,
    faults: u64,
    /// Joint damping added by [`Plant::settle_held`] while it runs, N m s/rad.
    extra_damping: f64,
    // Scratch.
    path: Vec<f64>,
    path_rate: Vec<f64>,
    speed: Vec<f64>,
    tau: Vec<f64>,
    a: Vec<f64>,
    noise: Vec<f64>,
}

impl Plant {
    /// A plant of the true robot drawn from `model` and `config.errors`, at rest at q = 0
    /// (clamped into the limits) with every muscle at its offset tension. `seed` drives the
    /// sensor noise.
    pub fn new(model: &Robot, config: &PlantConfig, seed: u64) -> Result<Plant, PlantError> {
        config.validate()?;
        if model.dof() == 0 || model.dof() > 32 {
            return Err(PlantError::Robot {
                item: model.name.clone(),
                problem: format!("needs 1..=32 joints, has {}", model.dof()),
            });
        }
        let truth = TrueRobot::from_config(model, &config.errors)?;
        let robot = truth.robot();
        let (n, m) = (robot.dof(), robot.muscle_count());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(NOISE_STREAM);
        let mut plant = Plant {
            config: *config,
            kin: Kinematics::new(robot),
            dynamics: Dynamics::new(robot),
            chol: Cholesky::new(n),
            g: DMatrix::zeros(m, n),
            t_offset: robot.muscles.iter().map(|x| x.t_offset).collect(),
            t_max: robot.muscles.iter().map(|x| x.t_max).collect(),
            wire_offset: truth.errors().wire_offsets_m.clone(),
            q: vec![0.0; n],
            qd: vec![0.0; n],
            wire: vec![0.0; m],
            tension: vec![0.0; m],
            commanded: vec![0.0; m],
            effective: vec![0.0; m],
            watchdog: Watchdog::new(&config.watchdog, 0),
            rng,
            time_ns: 0,
            faults: 0,
            extra_damping: 0.0,
            path: vec![0.0; m],
            path_rate: vec![0.0; m],
            speed: vec![0.0; m],
            tau: vec![0.0; n],
            a: vec![0.0; n * n],
            noise: vec![0.0; m],
            truth,
        };
        let q0: Vec<f64> = plant
            .truth
            .robot()
            .joints
            .iter()
            .map(|j| j.clamp(0.0))
            .collect();
        plant.settle_at(&q0)?;
        Ok(plant)
    }

    /// Puts the arm at rest at `q` (rad, within the limits) with every wire at the length
    /// that gives its offset tension, and the boards commanding that offset (watchdog fed
    /// now), so that a run starts without a jerk of the motors. Gravity still acts: a
    /// controller should hold the pose for a moment before a motion starts.
    pub fn settle_at(&mut self, q: &[f64]) -> Result<(), PlantError> {
        const ITEM: &str = "Plant::settle_at";
        check_len(ITEM, "q", q.len(), self.q.len())?;
        for (v, j) in q.iter().zip(&self.truth.robot().joints) {
            if !v.is_finite() || *v < j.lower || *v > j.upper {
                return Err(PlantError::InvalidPose {
                    item: ITEM,
                    joint: j.name.clone(),
                    problem: format!("{v} rad is outside [{}, {}]", j.lower, j.upper),
                });
            }
        }
        self.q.copy_from_slice(q);
        self.qd.fill(0.0);
        self.kin.update(self.truth.robot(), &self.q);
        self.path_lengths_into_scratch();
        let e = self.config.elastic;
        for i in 0..self.wire.len() {
            let x = muscle::stretch_for(&e, self.t_offset[i]);
            self.wire[i] = self.path[i] - e.slack_m - x;
            let cap = e.t_max_scale * self.t_max[i];
            self.tension[i] = muscle::element_tension(&e, x, 0.0, cap);
        }
        self.commanded.copy_from_slice(&self.t_offset);
        self.effective.copy_from_slice(&self.t_offset);
        self.watchdog.feed(self.time_ns);
        Ok(())
    }

    /// Brings the arm to rest where the paper's Eq. 2, holding the model's pose `q` (rad),
    /// leaves it: starts as [`Plant::settle_at`], then runs Eq. 2 on the true wire lengths
    /// against `L_ref = l_model(q)` (k, T_offset, T_max from `model`) for `duration_s` of
    /// settling with `settle_damping_n_m_s_per_rad` added to every joint, so the drop
    /// under gravity and the offset-tension imbalance die out before a run instead of
    /// ringing through its first seconds. The damping only speeds the settling; the rest
    /// pose is Eq. 2's static equilibrium. Simulated time does not advance and no noise is
    /// drawn; the boards end commanding the last Eq. 2 targets with the watchdog fed.
    /// Allocates a kinematics cache for the model: call it before a run, not in one.
    pub fn settle_held(
        &mut self,
        model: &Robot,
        q: &[f64],
        duration_s: f64,
    ) -> Result<(), PlantError> {
        const ITEM: &str = "Plant::settle_held";
        check_len(ITEM, "model.joints", model.dof(), self.q.len())?;
        check_len(ITEM, "model.muscles", model.muscle_count(), self.wire.len())?;
        if !(0.0..=600.0).contains(&duration_s) {
            return Err(PlantError::InvalidConfig {
                item: format!("{ITEM}: duration_s"),
                problem: format!("must be within [0, 600] s, got {duration_s}"),
            });
        }
        self.settle_at(q)?;
        let mut km = Kinematics::new(model);
        km.update(model, q);
        let mut l_ref = vec![0.0; model.muscle_count()];
        km.muscle_lengths(model, &mut l_ref);
        let cycles = (duration_s / CONTROL_PERIOD_S).round() as u64;
        let dt = CONTROL_PERIOD_S / f64::from(self.config.substeps);
        self.extra_damping = self.config.settle_damping_n_m_s_per_rad;
        for _ in 0..cycles {
            for (i, m) in model.muscles.iter().enumerate() {
                let t = target_tension(m.k, self.wire[i], l_ref[i], m.t_offset);
                self.commanded[i] = clamp_tension(t, m.t_max.min(self.t_max[i]));
            }
            self.effective.copy_from_slice(&self.commanded);
            for _ in 0..self.config.substeps {
                self.substep(dt);
            }
        }
        self.extra_damping = 0.0;
        self.watchdog.feed(self.time_ns);
        Ok(())
    }

    /// New target tensions from the motor driver, N, one per muscle. Each is clamped to
    /// [0, T_max] as the boards do (NaN relaxes to 0), and the watchdog is fed.
    pub fn set_targets(&mut self, target_tension_n: &[f64]) -> Result<(), PlantError> {
        check_len(
            "Plant::set_targets",
            "target_tension_n",
            target_tension_n.len(),
            self.commanded.len(),
        )?;
        for ((c, &t), &max) in self
            .commanded
            .iter_mut()
            .zip(target_tension_n)
            .zip(&self.t_max)
        {
            *c = clamp_tension(t, max);
        }
        self.watchdog.feed(self.time_ns);
        Ok(())
    }

    /// Advances exactly one control period (1 ms of simulated time).
    pub fn step(&mut self) {
        if self.watchdog.check(self.time_ns) {
            self.effective.copy_from_slice(&self.t_offset);
        } else {
            self.effective.copy_from_slice(&self.commanded);
        }
        let dt = CONTROL_PERIOD_S / f64::from(self.config.substeps);
        for _ in 0..self.config.substeps {
            self.substep(dt);
        }
        self.time_ns += CONTROL_PERIOD_NS;
    }

    fn path_lengths_into_scratch(&mut self) {
        let robot = self.truth.robot();
        self.kin.muscle_lengths(robot, &mut self.path);
        for (p, o) in self.path.iter_mut().zip(&self.wire_offset) {
            *p += o;
        }
    }

    fn substep(&mut self, dt: f64) {
        let (n, e, mc) = (self.q.len(), self.config.elastic, self.config.motor);
        // The frames in `kin` are those of the current q (kept so after every substep).
        self.path_lengths_into_scratch();
        let robot = self.truth.robot();
        self.kin.muscle_jacobian(robot, &mut self.g);
        for (i, rate) in self.path_rate.iter_mut().enumerate() {
            *rate = (0..n).map(|j| self.g[(i, j)] * self.qd[j]).sum();
        }
        // Muscles: the board reacts to the tension of the previous substep, the element
        // to the stretch now.
        for i in 0..self.wire.len() {
            let v = muscle::wire_speed(&mc, self.effective[i], self.tension[i]);
            let x = self.path[i] - self.wire[i] - e.slack_m;
            let cap = e.t_max_scale * self.t_max[i];
            self.tension[i] = muscle::element_tension(&e, x, self.path_rate[i] - v, cap);
            self.speed[i] = v;
        }
        // Joint torques.
        self.dynamics.update(&self.kin, &self.qd);
        let lim = self.config.limits;
        self.a.copy_from_slice(&self.dynamics.mass_matrix);
        for (j, joint) in robot.joints.iter().enumerate() {
            let (q, qd) = (self.q[j], self.qd[j]);
            let muscles: f64 = (0..self.tension.len())
                .map(|i| self.g[(i, j)] * self.tension[i])
                .sum();
            let mut t = -muscles + self.dynamics.gravity_torque[j]
                - self.dynamics.bias[j]
                - joint.damping * qd
                - joint.stiffness * q;
            t -= self.extra_damping * qd;
            let mut implicit_d = joint.damping + self.extra_damping;
            let mut implicit_k = joint.stiffness;
            let stop = if q > joint.upper {
                (-(lim.stiffness_n_m_per_rad * (q - joint.upper)) - lim.damping_n_m_s_per_rad * qd)
                    .min(0.0)
            } else if q < joint.lower {
                (lim.stiffness_n_m_per_rad * (joint.lower - q) - lim.damping_n_m_s_per_rad * qd)
                    .max(0.0)
            } else {
                0.0
            };
            if stop != 0.0 {
                implicit_d += lim.damping_n_m_s_per_rad;
                implicit_k += lim.stiffness_n_m_per_rad;
            }
            t += stop;
            self.tau[j] = t;
            self.a[j * n + j] += dt * implicit_d + dt * dt * implicit_k;
        }
        if self.chol.factor(&self.a) {
            self.chol.solve_in_place(&mut self.tau);
        } else {
            // Only a broken state gets here (non-finite numbers); keep it from spreading
            // further by not accelerating, and count it.
            self.faults += 1;
            self.tau.fill(0.0);
        }
        for j in 0..n {
            self.qd[j] += dt * self.tau[j];
            self.q[j] += dt * self.qd[j];
        }
        for (l, v) in self.wire.iter_mut().zip(&self.speed) {
            *l += dt * v;
        }
        self.kin.update(self.truth.robot(), &self.q);
    }

    /// The board readings: wire lengths (encoder, m) and tensions (N, noisy, quantised),
    /// one per muscle each. Consumes noise samples, so it changes the state hash.
    pub fn read_sensors(
        &mut self,
        length_m: &mut [f64],
        tension_n: &mut [f64],
    ) -> Result<(), PlantError> {
        const ITEM: &str = "Plant::read_sensors";
        let m = self.wire.len();
        check_len(ITEM, "length_m", length_m.len(), m)?;
        check_len(ITEM, "tension_n", tension_n.len(), m)?;
        let s = self.config.sensors;
        sensors::fill_noise(&mut self.rng, s.tension_noise_std_n, &mut self.noise);
        for i in 0..m {
            length_m[i] = sensors::quantise(self.wire[i], s.length_resolution_m);
            tension_n[i] =
                sensors::quantise(self.tension[i] + self.noise[i], s.tension_resolution_n);
        }
        Ok(())
    }

    /// Simulated time since the plant was made, ns.
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// Joint angles, rad (ground truth; the robot has no joint sensors).
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Joint velocities, rad/s.
    pub fn qd(&self) -> &[f64] {
        &self.qd
    }

    /// True tensions, N.
    pub fn true_tension(&self) -> &[f64] {
        &self.tension
    }

    /// True wire lengths L (what the encoders measure, before quantisation), m.
    pub fn wire_length(&self) -> &[f64] {
        &self.wire
    }

    /// True tendon path lengths l_true(q), wire offsets included, m. Computed at the
    /// current pose into a new vector (for tests and analysis).
    pub fn path_length(&self) -> Vec<f64> {
        let robot = self.truth.robot();
        (0..robot.muscle_count())
            .map(|i| self.kin.muscle_length(robot, i) + self.wire_offset[i])
            .collect()
    }

    /// The targets the boards follow now (after the clamp and the watchdog), N.
    pub fn effective_targets(&self) -> &[f64] {
        &self.effective
    }

    /// The true robot (perturbed tendon paths).
    pub fn true_robot(&self) -> &Robot {
        self.truth.robot()
    }

    /// The true robot together with the errors it was made with.
    pub fn truth(&self) -> &TrueRobot {
        &self.truth
    }

    /// True frames at the current pose: racket face pose, marker corners, any link.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// Whether the boards relax to the offset because commands stopped coming.
    pub fn watchdog_active(&self) -> bool {
        self.watchdog.active()
    }

    /// Substeps whose mass matrix could not be factorised (a broken state), count.
    pub fn faults(&self) -> u64 {
        self.faults
    }

    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// Mechanical energy of the rigid arm, J: kinetic + gravitational + the joints'
    /// passive springs and limit stops (conservative joint-level terms; the muscles'
    /// elastic elements are not included). Allocates: for tests.
    pub fn energy(&self) -> f64 {
        let robot = self.truth.robot();
        let lim = self.config.limits.stiffness_n_m_per_rad;
        let springs: f64 = robot
            .joints
            .iter()
            .zip(&self.q)
            .map(|(j, &q)| {
                let pen = (q - j.upper).max(0.0) + (j.lower - q).max(0.0);
                0.5 * j.stiffness * q * q + 0.5 * lim * pen * pen
            })
            .sum();
        self.dynamics.kinetic_energy(&self.kin, &self.qd)
            + self.dynamics.potential_energy(&self.kin)
            + springs
    }

    /// A stable hash of the full state: FNV-1a over the bit patterns of time, q, qd, L, T,
    /// commanded and effective targets, watchdog, fault count and the noise generator's
    /// position. Equal hashes on equal inputs on every platform and run.
    pub fn state_hash(&self) -> u64 {
        let mut h = Fnv1a::new();
        h.u64(self.time_ns);
        for v in [
            &self.q,
            &self.qd,
            &self.wire,
            &self.tension,
            &self.commanded,
            &self.effective,
        ] {
            h.u64(v.len() as u64);
            for x in v.iter() {
                h.u64(x.to_bits());
            }
        }
        h.u64(self.watchdog.last_command_ns());
        h.u64(u64::from(self.watchdog.active()));
        h.u64(self.faults);
        h.u64(self.extra_damping.to_bits());
        let pos = self.rng.get_word_pos();
        h.u64(pos as u64);
        h.u64((pos >> 64) as u64);
        h.u64(self.rng.get_stream());
        for b in self.rng.get_seed() {
            h.byte(b);
        }
        h.finish()
    }
}

/// 64-bit FNV-1a, byte-wise: tiny and specified, unlike std's hashers.
struct Fnv1a(u64);

impl Fnv1a {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn byte(&mut self, b: u8) {
        self.0 ^= u64::from(b);
        self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
    }
    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.byte(b);
        }
    }
    fn finish(&self) -> u64 {
        self.0
    }
}
