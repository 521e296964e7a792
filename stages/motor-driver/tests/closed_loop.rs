//! The driver closed around the fake plant through the backend trait: it holds a pose,
//! and when the references stop the watchdog brings the motors to their offset tension.

mod common;

use common::{reference, robot};
use myoflow_fakehw::plant::{Plant, PlantConfig};
use myoflow_model::laws::motor::{clamp_tension, target_tension};
use myoflow_model::{Kinematics, Motion};
use myoflow_motor_driver::{
    BackendError, DriverMode, MotorBackend, MotorDriver, MotorDriverParams,
};
use myoflow_schema::{MotorCommand, MuscleState, SensorReading, Trace};

/// An in-process backend: `send` hands the targets to the plant and steps it one control
/// period, `receive` reads its sensors.
struct PlantBackend {
    plant: Plant,
    muscles: usize,
    seq: u64,
}

impl MotorBackend for PlantBackend {
    fn send(&mut self, cmd: &MotorCommand) -> Result<(), BackendError> {
        self.plant
            .set_targets(&cmd.target_tension_n[..self.muscles])
            .map_err(|e| BackendError::Mismatch {
                backend: "in-process plant",
                detail: e.to_string(),
            })?;
        self.plant.step();
        Ok(())
    }

    fn receive(&mut self, out: &mut SensorReading) -> Result<bool, BackendError> {
        let m = self.muscles;
        self.plant
            .read_sensors(&mut out.length_m[..m], &mut out.tension_n[..m])
            .map_err(|e| BackendError::Mismatch {
                backend: "in-process plant",
                detail: e.to_string(),
            })?;
        self.seq += 1;
        out.count = m as u32;
        out.header.trace = Trace {
            origin_seq: self.seq,
            origin_capture_ns: self.plant.time_ns(),
        };
        Ok(true)
    }
}

#[test]
fn holds_a_pose_then_relaxes_to_offset_when_references_stop() {
    let robot = robot();
    let motion = Motion::load(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/motions/forehand.toml"
        ),
        &robot,
    )
    .unwrap();
    let (m, n) = (robot.muscle_count(), robot.dof());
    let mut q0 = vec![0.0; n];
    motion.sample(0.0, &mut q0);
    let mut kin = Kinematics::new(&robot);
    kin.update(&robot, &q0);
    let mut l_ref = vec![0.0; m];
    kin.muscle_lengths(&robot, &mut l_ref);

    let mut plant = Plant::new(&robot, &PlantConfig::default(), 7).unwrap();
    plant.settle_held(&robot, &q0, 3.0).unwrap();
    // Where Eq. (2) holding the model's pose leaves the TRUE arm (not exactly q0: the true
    // tendon paths differ from the model's, which is what the modifiers are for).
    let q_rest = plant.q().to_vec();
    let mut hw = PlantBackend {
        plant,
        muscles: m,
        seq: 0,
    };
    let params = MotorDriverParams::default();
    let mut d = MotorDriver::new(&robot, params).unwrap();
    let (mut s, mut cmd, mut st) = (
        SensorReading::zeroed(),
        MotorCommand::zeroed(),
        MuscleState::zeroed(),
    );
    let track_cycles = 500u64;
    let stop_ns = hw.plant.time_ns() + track_cycles * 1_000_000;
    let mut last_ref = None;
    let mut q_err_tracking = 0.0f64;
    let mut mode = DriverMode::Idle;
    let (mut qd_hold, mut qd_offset) = (0.0f64, 0.0f64);
    while hw.plant.time_ns() < stop_ns + 700_000_000 {
        let now = hw.plant.time_ns();
        assert!(hw.receive(&mut s).unwrap());
        if now < stop_ns {
            last_ref = Some(reference(now, &l_ref));
        }
        let rep = d.step(now, last_ref.as_ref(), &s, &mut cmd, &mut st);
        mode = rep.mode;
        // The state carries the sensors' L and T and the commanded targets.
        assert_eq!(&st.length_m[..m], &s.length_m[..m]);
        assert_eq!(&st.tension_n[..m], &s.tension_n[..m]);
        assert_eq!(st.header.trace, s.header.trace);
        if mode == DriverMode::Tracking {
            for (i, mu) in robot.muscles.iter().enumerate() {
                let want = clamp_tension(
                    target_tension(mu.k, s.length_m[i], l_ref[i], mu.t_offset),
                    mu.t_max,
                );
                assert_eq!(cmd.target_tension_n[i], want, "muscle {i}");
            }
            let err = hw
                .plant
                .q()
                .iter()
                .zip(&q_rest)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            q_err_tracking = q_err_tracking.max(err);
        }
        let qd = hw.plant.qd().iter().fold(0.0f64, |a, b| a.max(b.abs()));
        match mode {
            DriverMode::Hold => qd_hold = qd_hold.max(qd),
            DriverMode::Offset => qd_offset = qd,
            _ => {}
        }
        for (i, &t) in cmd.target_tension_n[..m].iter().enumerate() {
            assert!((0.0..=robot.muscles[i].t_max).contains(&t));
        }
        hw.send(&cmd).unwrap();
    }
    // The driver's Eq. (2) keeps the arm near where the same law settled it (the forearm
    // rotation, weakly loaded, creeps ~0.2 rad to its undamped equilibrium).
    assert!(
        q_err_tracking < 0.3,
        "joint drift while tracking {q_err_tracking} rad"
    );
    // HOLD keeps the arm up; after the ramp only the offset tension is left and it sinks.
    assert!(qd_hold < 0.15, "joint speed during hold {qd_hold} rad/s");
    assert!(
        qd_offset > 2.0 * qd_hold,
        "relaxed arm speed {qd_offset} rad/s"
    );
    assert_eq!(mode, DriverMode::Offset);
    let offsets: Vec<f64> = robot.muscles.iter().map(|mu| mu.t_offset).collect();
    assert_eq!(hw.plant.effective_targets(), &offsets[..]);
    assert!(
        !hw.plant.watchdog_active(),
        "the driver kept feeding the board watchdog"
    );
}
