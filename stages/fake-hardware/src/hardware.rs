//! The 1 ms cycle of the fake hardware and its trial bookkeeping.

use crate::{FakeHardwareError, SceneFile, TrialOutcome};
use glam::{DQuat, DVec2};
use myoflow_fakehw::plant::{CONTROL_PERIOD_S, Plant};
use myoflow_fakehw::world::{RacketFace, World};
use myoflow_model::{Motion, Robot};
use myoflow_schema::{
    MAX_JOINTS, MAX_MUSCLES, MotionEvent, MotionEventKind, MotorCommand, SensorReading, Trace,
    WorldState,
};

/// Settling time of [`FakeHardware::settle_at`], s of simulated settling (as `sim track`).
pub const SETTLE_S: f64 = 3.0;

/// A trial in progress.
#[derive(Debug, Clone, Copy)]
struct TrialRun {
    trial: u32,
    cycles: u64,
    peak_n: f64,
    peak_muscle: usize,
    peak_cycle: u64,
}

impl TrialRun {
    fn new(trial: u32) -> Self {
        Self {
            trial,
            cycles: 0,
            peak_n: 0.0,
            peak_muscle: 0,
            peak_cycle: 0,
        }
    }
}

/// What the boards last took from the driver, in the stage's summary.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LastCommand {
    /// The command's `header.seq`.
    pub seq: u64,
    /// The driver's mode code (non-zero: a safe state; shutdown after a safe stop).
    pub safe_state: u32,
    /// Largest target tension of the command, N.
    pub max_tension_n: f64,
    /// Sum of the target tensions, N (equals the robot's summed offset tensions after a
    /// safe stop).
    pub tension_sum_n: f64,
}

/// Plant and world, stepped by the motor driver's commands. See the crate documentation.
pub struct FakeHardware {
    model: Robot,
    plant: Plant,
    world: World,
    /// Racket head semi-axes of the true robot, m (what the world's hit test uses).
    face_semi_axes_m: DVec2,
    joints: usize,
    muscles: usize,
    /// Cycles stepped so far; the sequence number of the last sensor reading.
    cycle: u64,
    /// `header.seq` of the last command applied (0: none yet or unsequenced).
    last_command_seq: u64,
    /// The last command the boards took, for the summary: whether the driver's last word
    /// was its safe stop.
    last_command: Option<LastCommand>,
    trial: Option<TrialRun>,
    outcomes: Vec<TrialOutcome>,
}

impl FakeHardware {
    /// The plant of the true robot drawn from `robot` and `scene.plant` (sensor noise seeded
    /// by `seed`), at rest at q = 0 clamped into the limits, and the world at its launch
    /// state. Call [`FakeHardware::settle_at`] with the motion's first pose before running.
    pub fn new(robot: Robot, scene: SceneFile, seed: u64) -> Result<Self, FakeHardwareError> {
        let too_large = |what, got, max| FakeHardwareError::TooLarge {
            robot: robot.name.clone(),
            what,
            got,
            max,
        };
        if robot.dof() > MAX_JOINTS {
            return Err(too_large("joints", robot.dof(), MAX_JOINTS));
        }
        if robot.muscle_count() > MAX_MUSCLES {
            return Err(too_large("muscles", robot.muscle_count(), MAX_MUSCLES));
        }
        let plant = Plant::new(&robot, &scene.plant, seed)?;
        let world = World::new(scene.world)?;
        Ok(Self {
            face_semi_axes_m: DVec2::from_array(plant.true_robot().racket.face_semi_axes),
            joints: robot.dof(),
            muscles: robot.muscle_count(),
            model: robot,
            plant,
            world,
            cycle: 0,
            last_command_seq: 0,
            last_command: None,
            trial: None,
            outcomes: Vec::with_capacity(64),
        })
    }

    /// Brings the arm to rest where Eq. 2 holding the model's pose `q` (rad) leaves it
    /// ([`Plant::settle_held`], [`SETTLE_S`] of settling that takes no simulated time), and
    /// puts the shuttle back at its launch state, so the jump to the settled pose is not
    /// taken for a racket swing through it. Allocates: call before the run.
    pub fn settle_at(&mut self, q: &[f64]) -> Result<(), FakeHardwareError> {
        self.settle_at_for(q, SETTLE_S)
    }

    /// [`FakeHardware::settle_at`] the first pose of `motion`: where the converter holds
    /// the arm before the first trial, so that the run starts without a jump.
    pub fn settle_at_start_of(&mut self, motion: &Motion) -> Result<(), FakeHardwareError> {
        let mut q0 = vec![0.0; self.model.dof()];
        motion.sample(0.0, &mut q0);
        self.settle_at(&q0)
    }

    /// [`FakeHardware::settle_at`] with `duration_s` (s, 0..=600) of settling: longer
    /// settles the arm's slow modes too (3 s leaves the shipped arm's forearm rotation
    /// creeping ~0.2 rad over the next half second; 10 s leaves ~0.01 rad).
    pub fn settle_at_for(&mut self, q: &[f64], duration_s: f64) -> Result<(), FakeHardwareError> {
        self.plant.settle_held(&self.model, q, duration_s)?;
        self.world.reset();
        Ok(())
    }

    /// One 1 ms cycle at pipeline time `now_ns`: applies `cmd` if it is new (the boards keep
    /// the previous targets otherwise, and relax to the offset tensions once their watchdog
    /// sees no new command for its timeout), steps plant and world, then reads the sensors
    /// into `sensors` and the ground truth into `world`, both traced to this cycle
    /// (`origin_seq` = cycle number from 1, `origin_capture_ns` = `now_ns`). The publisher's
    /// header fields (tick, seq, publish_ns) are left to the caller.
    ///
    /// A command is new unless it carries the same non-zero `header.seq` as the last one
    /// applied, so passing the latest sample every cycle does not keep the watchdog fed. A
    /// command for the wrong number of muscles is ignored and returned as the error, after
    /// the cycle has run as if it had not come: the outputs are valid either way.
    pub fn step(
        &mut self,
        now_ns: u64,
        cmd: Option<&MotorCommand>,
        sensors: &mut SensorReading,
        world: &mut WorldState,
    ) -> Result<(), FakeHardwareError> {
        let rejected = cmd.and_then(|c| self.apply(c).err());
        self.plant.step();
        let (rot, face) = self
            .plant
            .kinematics()
            .racket_face_frame(self.plant.true_robot());
        let orientation = DQuat::from_mat3(&rot);
        let mut racket = RacketFace::new(face, orientation);
        racket.semi_axes_m = self.face_semi_axes_m;
        self.world.step(CONTROL_PERIOD_S, &racket);
        self.cycle += 1;
        self.track_trial();
        let trace = Trace {
            origin_seq: self.cycle,
            origin_capture_ns: now_ns,
        };
        self.read_sensors(trace, sensors)?;
        self.fill_world(now_ns, trace, orientation, world);
        match rejected {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn apply(&mut self, cmd: &MotorCommand) -> Result<(), FakeHardwareError> {
        let seq = cmd.header.seq;
        if seq != 0 && seq == self.last_command_seq {
            return Ok(());
        }
        let n = cmd.count as usize;
        if n != self.muscles {
            return Err(FakeHardwareError::Command {
                seq,
                got: cmd.count,
                expected: self.muscles,
            });
        }
        self.plant.set_targets(&cmd.target_tension_n[..n])?;
        self.last_command_seq = seq;
        self.last_command = Some(LastCommand {
            seq,
            safe_state: cmd.safe_state,
            max_tension_n: cmd.target_tension_n[..n]
                .iter()
                .copied()
                .fold(0.0, f64::max),
            tension_sum_n: cmd.target_tension_n[..n].iter().sum(),
        });
        Ok(())
    }

    /// The boards take `cmd` now, as real boards latch a target on arrival; the plant runs
    /// on it from its next step (each 1 ms period is integrated at its tick, with the
    /// command latched by then). A command already taken (same `seq`) changes nothing.
    pub fn latch(&mut self, cmd: &MotorCommand) -> Result<(), FakeHardwareError> {
        self.apply(cmd)
    }

    /// The last command the boards took (None before the first).
    pub fn last_command(&self) -> Option<LastCommand> {
        self.last_command
    }

    fn read_sensors(
        &mut self,
        trace: Trace,
        out: &mut SensorReading,
    ) -> Result<(), FakeHardwareError> {
        let m = self.muscles;
        // Entries past the count are zero on the wire; a loaned sample may hold old data.
        out.length_m[m..].fill(0.0);
        out.tension_n[m..].fill(0.0);
        self.plant
            .read_sensors(&mut out.length_m[..m], &mut out.tension_n[..m])?;
        out.header.trace = trace;
        out.count = m as u32;
        out.board_watchdog = u32::from(self.plant.watchdog_active());
        out.command_seq = self.last_command_seq;
        Ok(())
    }

    fn fill_world(&self, now_ns: u64, trace: Trace, orientation: DQuat, out: &mut WorldState) {
        let robot = self.plant.true_robot();
        let kin = self.plant.kinematics();
        let n = self.joints;
        out.header.trace = trace;
        out.sim_time_ns = now_ns;
        out.joint_count = n as u32;
        out.hit = u32::from(self.world.hit().is_some());
        out.marker_id = robot.racket.marker.id;
        out.reserved = 0;
        out.joint_angles_rad[..n].copy_from_slice(self.plant.q());
        out.joint_angles_rad[n..].fill(0.0);
        out.racket_face_m = kin.racket_face_center(robot).to_array();
        out.racket_face_quat = orientation.to_array();
        out.racket_grip_m = kin.racket_grip(robot).to_array();
        out.marker_corners_m = kin.marker_corners(robot).map(|c| c.to_array());
        out.shuttle_m = self.world.shuttle_position_m().to_array();
        out.shuttle_velocity_mps = self.world.shuttle_velocity_m_s().to_array();
    }

    fn track_trial(&mut self) {
        let Some(run) = &mut self.trial else {
            return;
        };
        run.cycles += 1;
        for (i, &t) in self.plant.true_tension().iter().enumerate() {
            if t > run.peak_n {
                run.peak_n = t;
                run.peak_muscle = i;
                run.peak_cycle = run.cycles;
            }
        }
    }

    /// A motion event from the converter. STARTED opens a trial and puts the shuttle back
    /// at its launch state, so that every trial (the first included: with a dropped shuttle
    /// the drop is timed from the motion's start) meets the same shuttle; a trial still open
    /// is closed first as not ended. ENDED closes the open trial into
    /// [`FakeHardware::outcomes`]. A repeated STARTED of the open trial, an ENDED of another
    /// trial and unknown kinds are ignored. Allocates one outcome record per trial.
    pub fn on_motion_event(&mut self, event: &MotionEvent) {
        match event.kind {
            MotionEventKind::STARTED => {
                if self.trial.is_some_and(|t| t.trial == event.trial) {
                    return;
                }
                if let Some(run) = self.trial.take() {
                    let outcome = self.outcome_of(&run, false);
                    self.outcomes.push(outcome);
                }
                self.world.reset();
                self.trial = Some(TrialRun::new(event.trial));
            }
            MotionEventKind::ENDED => {
                if let Some(run) = self.trial.filter(|t| t.trial == event.trial) {
                    let outcome = self.outcome_of(&run, true);
                    self.outcomes.push(outcome);
                    self.trial = None;
                }
            }
            _ => {}
        }
    }

    fn outcome_of(&self, run: &TrialRun, ended: bool) -> TrialOutcome {
        let outcome = self.world.outcome();
        let hit = outcome.hit;
        TrialOutcome {
            trial: run.trial,
            hit: hit.is_some(),
            miss_distance_m: outcome.miss_distance_m(),
            hit_time_s: hit.map(|h| h.time_s),
            hit_point_on_face_m: hit.map(|h| h.face_uv_m.to_array()),
            hit_normal_speed_m_s: hit.map(|h| h.normal_speed_m_s),
            peak_true_tension_n: run.peak_n,
            peak_tension_muscle: self
                .model
                .muscles
                .get(run.peak_muscle)
                .map(|m| m.name.clone())
                .unwrap_or_default(),
            peak_tension_time_s: run.peak_cycle as f64 * CONTROL_PERIOD_S,
            cycles: run.cycles,
            ended,
        }
    }

    /// Trials closed so far, in order.
    pub fn outcomes(&self) -> &[TrialOutcome] {
        &self.outcomes
    }

    /// The open trial as it stands now (for a summary when the run stops mid-trial).
    pub fn current_outcome(&self) -> Option<TrialOutcome> {
        self.trial.map(|run| self.outcome_of(&run, false))
    }

    /// Cycles stepped so far.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// The kinematic model the plant was drawn from.
    pub fn model(&self) -> &Robot {
        &self.model
    }

    /// The plant (ground truth: for tests and reports, never for the control path).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The world (ground truth).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// FNV-1a over the plant's full state, the shuttle's state and the world's time and
    /// outcome: equal seeds and inputs give equal hashes.
    pub fn state_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut put = |v: u64| {
            for b in v.to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        };
        put(self.plant.state_hash());
        for v in self.world.shuttle_position_m().to_array() {
            put(v.to_bits());
        }
        for v in self.world.shuttle_velocity_m_s().to_array() {
            put(v.to_bits());
        }
        put(self.world.time_s().to_bits());
        put(u64::from(self.world.hit().is_some()));
        put(self.cycle);
        h
    }
}
