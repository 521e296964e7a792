//! Whether a robot and a motion fit the wire messages and the per-motion buffers of the
//! stages that play and learn the motion (the converter and the modifier): checked here
//! once, so that both refuse the same inputs with the same words.

use crate::{Motion, Robot};
use myoflow_schema::{MAX_JOINTS, MAX_MUSCLES};

/// Longest motion the converter and the modifier accept, cycles (5 min at 1 kHz). Both
/// hold per-cycle buffers for the whole motion (the converter's model lengths and two
/// correction buffers reach ~250 MB for 32 muscles), so a typo in a motion file is refused
/// instead of exhausting memory.
pub const MAX_MOTION_CYCLES: usize = 300_000;

/// Why a robot or a motion does not fit; each stage's error wraps it with the stage's name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireFitError {
    #[error(
        "robot '{robot}' has {muscles} muscles and {joints} joints; the wire carries \
         1..={max_muscles} muscles and 1..={max_joints} joints"
    )]
    RobotTooLarge {
        robot: String,
        muscles: usize,
        joints: usize,
        max_muscles: usize,
        max_joints: usize,
    },
    #[error("motion '{motion}' has {got} joints, robot '{robot}' has {want}")]
    JointMismatch {
        motion: String,
        robot: String,
        got: usize,
        want: usize,
    },
    #[error(
        "motion '{motion}' is {cycles} cycles at {period_ns} ns; it must have 2..={max} cycles"
    )]
    MotionLength {
        motion: String,
        cycles: u64,
        period_ns: u64,
        max: usize,
    },
}

/// Checks that `robot` fits the wire (1..=`MAX_MUSCLES` muscles, 1..=`MAX_JOINTS` joints)
/// and that `motion` moves exactly its joints.
pub fn check(robot: &Robot, motion: &Motion) -> Result<(), WireFitError> {
    let (m, n) = (robot.muscle_count(), robot.dof());
    if m == 0 || m > MAX_MUSCLES || n == 0 || n > MAX_JOINTS {
        return Err(WireFitError::RobotTooLarge {
            robot: robot.name.clone(),
            muscles: m,
            joints: n,
            max_muscles: MAX_MUSCLES,
            max_joints: MAX_JOINTS,
        });
    }
    if motion.dof() != n {
        return Err(WireFitError::JointMismatch {
            motion: motion.name.clone(),
            robot: robot.name.clone(),
            got: motion.dof(),
            want: n,
        });
    }
    Ok(())
}

/// The motion's length in control cycles at `period_ns` (ns, checked > 0 by the caller),
/// refused outside 2..=[`MAX_MOTION_CYCLES`]: a motion needs a first and a last cycle.
pub fn motion_cycles(motion: &Motion, period_ns: u64) -> Result<usize, WireFitError> {
    let cycles = motion.cycles(period_ns as f64 / 1e9);
    if !(2..=MAX_MOTION_CYCLES as u64).contains(&cycles) {
        return Err(WireFitError::MotionLength {
            motion: motion.name.clone(),
            cycles,
            period_ns,
            max: MAX_MOTION_CYCLES,
        });
    }
    Ok(cycles as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Robot {
        Robot::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/robots/kengoro-right-arm.toml"
        ))
        .expect("the shipped robot loads")
    }

    fn still(joints: usize, duration_s: f64) -> Motion {
        Motion::from_keyframes(
            "still".into(),
            None,
            vec![0.0, duration_s],
            vec![vec![0.0; joints]; 2],
        )
    }

    #[test]
    fn a_motion_of_other_joints_is_named_with_both_counts() {
        let robot = robot();
        let e = check(&robot, &still(robot.dof() + 1, 1.0)).unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, WireFitError::JointMismatch { .. }), "{text}");
        assert!(
            text.contains("'still'") && text.contains(&robot.name),
            "{text}"
        );
        assert!(
            text.contains(&format!("has {} joints", robot.dof() + 1)),
            "{text}"
        );
        assert!(check(&robot, &still(robot.dof(), 1.0)).is_ok());
    }

    #[test]
    fn motion_length_is_bounded_on_both_sides() {
        let robot = robot();
        let n = robot.dof();
        // 20 ms at 1 ms: 21 cycles, the last sample on the end.
        assert_eq!(motion_cycles(&still(n, 0.02), 1_000_000), Ok(21));
        // At 50 ms the same motion is one cycle: no first and last.
        let e = motion_cycles(&still(n, 0.02), 50_000_000).unwrap_err();
        assert!(e.to_string().contains("1 cycles at 50000000 ns"), "{e}");
        let long_s = MAX_MOTION_CYCLES as f64 * 1e-3;
        let e = motion_cycles(&still(n, long_s), 1_000_000).unwrap_err();
        assert!(
            matches!(e, WireFitError::MotionLength { cycles, .. } if cycles == MAX_MOTION_CYCLES as u64 + 1),
            "{e}"
        );
    }
}
