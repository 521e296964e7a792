//! Tracking a motion on the fake hardware without the pipeline: the model's reference
//! muscle lengths, the motor law of Eq. (2) at 1 kHz, the plant and the world — the
//! baseline that shows what the paper's two modifiers must fix (a swing planned on the
//! model misses, and antagonists pull hard), and the loop `myoflow sim track` runs.

use crate::plant::{CONTROL_PERIOD_S, Plant, PlantConfig, PlantError};
use crate::world::{RacketFace, World, WorldConfig, WorldConfigError};
use glam::DQuat;
use myoflow_model::laws::motor::{clamp_tensions, target_tensions};
use myoflow_model::laws::roles::{Role, classify};
use myoflow_model::{Kinematics, Motion, Robot};
use serde::Serialize;

/// The tracking run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    #[error("{0}")]
    World(#[from] WorldConfigError),
    #[error("motion '{motion}' has {got} joints, robot '{robot}' has {want}")]
    Mismatch {
        motion: String,
        robot: String,
        got: usize,
        want: usize,
    },
}

/// Outcome of a tracking run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackReport {
    /// FNV-1a over the plant's and the shuttle's state bits at the end: equal runs, equal hash.
    pub state_hash: String,
    /// Largest measured tension of any muscle, N.
    pub peak_tension_n: f64,
    /// Largest measured tension of a muscle while it was an antagonist, N.
    pub antagonist_peak_tension_n: f64,
    /// The muscle that reached the antagonist peak, and when, s.
    pub antagonist_peak_muscle: String,
    pub antagonist_peak_time_s: f64,
    /// Mean measured tension of muscles while antagonists, N.
    pub antagonist_mean_tension_n: f64,
    /// Mean measured tension of muscles while agonists, N.
    pub agonist_mean_tension_n: f64,
    pub hit: bool,
    /// Closest approach of the shuttle to the face disc, m (0 on a hit).
    pub miss_distance_m: f64,
    /// RMS over cycles and joints of true minus reference joint angle, rad.
    pub joint_rms_error_rad: f64,
    /// RMS over cycles of the true racket face centre's distance from the model's, m.
    pub face_rms_error_m: f64,
    /// Simulated time, s.
    pub duration_s: f64,
}

/// Plant, world and Eq. (2) tracking the model's reference lengths of a motion.
pub struct Tracker {
    model: Robot,
    motion: Motion,
    plant: Plant,
    world: World,
    kin: Kinematics,
    cycle: u64,
    q_ref: Vec<f64>,
    l_ref: Vec<f64>,
    l_ref_prev: Vec<f64>,
    roles: Vec<Role>,
    length: Vec<f64>,
    tension: Vec<f64>,
    target: Vec<f64>,
    k: Vec<f64>,
    offset: Vec<f64>,
    t_max: Vec<f64>,
    stats: Stats,
}

#[derive(Default)]
struct Stats {
    peak: f64,
    antagonist_peak: f64,
    antagonist_peak_at: (usize, u64),
    antagonist_sum: f64,
    antagonist_n: u64,
    agonist_sum: f64,
    agonist_n: u64,
    joint_sq: f64,
    face_sq: f64,
    cycles: u64,
}

impl Tracker {
    /// The plant settled at the motion's first pose, the world at its start.
    pub fn new(
        model: Robot,
        motion: Motion,
        plant: &PlantConfig,
        world: WorldConfig,
        seed: u64,
    ) -> Result<Self, TrackError> {
        if motion.dof() != model.dof() {
            return Err(TrackError::Mismatch {
                motion: motion.name.clone(),
                robot: model.name.clone(),
                got: motion.dof(),
                want: model.dof(),
            });
        }
        let mut plant = Plant::new(&model, plant, seed)?;
        let (n, m) = (model.dof(), model.muscle_count());
        let mut q_ref = vec![0.0; n];
        motion.sample(0.0, &mut q_ref);
        plant.settle_held(&model, &q_ref, 3.0)?;
        let mut kin = Kinematics::new(&model);
        kin.update(&model, &q_ref);
        let mut l_ref = vec![0.0; m];
        kin.muscle_lengths(&model, &mut l_ref);
        Ok(Self {
            k: model.muscles.iter().map(|mu| mu.k).collect(),
            offset: model.muscles.iter().map(|mu| mu.t_offset).collect(),
            t_max: model.muscles.iter().map(|mu| mu.t_max).collect(),
            l_ref_prev: l_ref.clone(),
            l_ref,
            q_ref,
            roles: vec![Role::Agonist; m],
            length: vec![0.0; m],
            tension: vec![0.0; m],
            target: vec![0.0; m],
            world: World::new(world)?,
            model,
            motion,
            plant,
            kin,
            cycle: 0,
            stats: Stats::default(),
        })
    }

    /// One 1 ms control cycle: reference, sensors, Eq. (2), plant and world step.
    pub fn step(&mut self) -> Result<(), TrackError> {
        let t = self.cycle as f64 * CONTROL_PERIOD_S;
        self.motion.sample(t, &mut self.q_ref);
        self.kin.update(&self.model, &self.q_ref);
        std::mem::swap(&mut self.l_ref, &mut self.l_ref_prev);
        self.kin.muscle_lengths(&self.model, &mut self.l_ref);
        if self.cycle > 0 {
            // Shape errors cannot happen: every buffer is sized for the model's muscles.
            let _ = classify(
                &self.l_ref_prev,
                &self.l_ref,
                CONTROL_PERIOD_S,
                1e-4,
                &mut self.roles,
            );
        }
        self.plant
            .read_sensors(&mut self.length, &mut self.tension)?;
        let _ = target_tensions(
            &self.k,
            &self.length,
            &self.l_ref,
            &self.offset,
            &mut self.target,
        );
        let _ = clamp_tensions(&mut self.target, &self.t_max);
        self.plant.set_targets(&self.target)?;
        self.plant.step();
        let (rot, face) = self
            .plant
            .kinematics()
            .racket_face_frame(self.plant.true_robot());
        let semi = self.plant.true_robot().racket.face_semi_axes;
        let mut rf = RacketFace::new(face, DQuat::from_mat3(&rot));
        rf.semi_axes_m = glam::DVec2::from_array(semi);
        self.world.step(CONTROL_PERIOD_S, &rf);
        self.record(face);
        self.cycle += 1;
        Ok(())
    }

    fn record(&mut self, true_face: glam::DVec3) {
        let s = &mut self.stats;
        for (i, &t) in self.tension.iter().enumerate() {
            s.peak = s.peak.max(t);
            match self.roles[i] {
                Role::Antagonist => {
                    if t > s.antagonist_peak {
                        s.antagonist_peak = t;
                        s.antagonist_peak_at = (i, self.cycle);
                    }
                    s.antagonist_sum += t;
                    s.antagonist_n += 1;
                }
                Role::Agonist => {
                    s.agonist_sum += t;
                    s.agonist_n += 1;
                }
            }
        }
        let q = self.plant.q();
        s.joint_sq += q
            .iter()
            .zip(&self.q_ref)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            / q.len() as f64;
        s.face_sq += (true_face - self.kin.racket_face_center(&self.model)).length_squared();
        s.cycles += 1;
    }

    /// Runs until `duration_s` of simulated time have passed.
    pub fn run_for(&mut self, duration_s: f64) -> Result<(), TrackError> {
        self.run_for_each(duration_s, |_| {})
    }

    /// Runs the whole motion, handing the tracker to `after_step` after every cycle: the
    /// way to look at the truth at instants of interest (around the planned hit, say)
    /// without writing the cycle loop again.
    pub fn run_motion(&mut self, after_step: impl FnMut(&Self)) -> Result<(), TrackError> {
        self.run_for_each(self.motion.duration_s(), after_step)
    }

    fn run_for_each(
        &mut self,
        duration_s: f64,
        mut after_step: impl FnMut(&Self),
    ) -> Result<(), TrackError> {
        let cycles = (duration_s / CONTROL_PERIOD_S).round() as u64;
        while self.cycle < cycles {
            self.step()?;
            after_step(self);
        }
        Ok(())
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Control cycles run so far.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// The report so far.
    pub fn report(&self) -> TrackReport {
        let s = &self.stats;
        let mean = |sum: f64, n: u64| if n > 0 { sum / n as f64 } else { 0.0 };
        let outcome = self.world.outcome();
        let mut h = Fnv::new();
        h.u64(self.plant.state_hash());
        for v in self.world.shuttle_position_m().to_array() {
            h.u64(v.to_bits());
        }
        for v in self.world.shuttle_velocity_m_s().to_array() {
            h.u64(v.to_bits());
        }
        TrackReport {
            state_hash: format!("{:016x}", h.finish()),
            peak_tension_n: s.peak,
            antagonist_peak_tension_n: s.antagonist_peak,
            antagonist_peak_muscle: self.model.muscles[s.antagonist_peak_at.0].name.clone(),
            antagonist_peak_time_s: s.antagonist_peak_at.1 as f64 * CONTROL_PERIOD_S,
            antagonist_mean_tension_n: mean(s.antagonist_sum, s.antagonist_n),
            agonist_mean_tension_n: mean(s.agonist_sum, s.agonist_n),
            hit: outcome.hit.is_some(),
            miss_distance_m: if outcome.hit.is_some() {
                0.0
            } else {
                outcome.miss_distance_m().unwrap_or(f64::INFINITY)
            },
            joint_rms_error_rad: mean(s.joint_sq, s.cycles).sqrt(),
            face_rms_error_m: mean(s.face_sq, s.cycles).sqrt(),
            duration_s: self.cycle as f64 * CONTROL_PERIOD_S,
        }
    }
}

/// FNV-1a, 64 bit: stable across builds and platforms, unlike std's hasher.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn finish(&self) -> u64 {
        self.0
    }
}
