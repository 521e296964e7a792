//! Plans the shipped forehand swing on the kinematic model alone and prints it as a motion
//! file:
//! `cargo run -p myoflow-model --example plan_swing -- ROBOT.toml Q_HIT [BACK_M FOLLOW_M] > swing.toml`
//! (Q_HIT: the hit pose, comma-separated rad in joint order; BACK_M, FOLLOW_M: how far behind
//! and ahead of the shuttle the back swing and follow-through put the face centre along its
//! normal, m, default 0.30 and 0.25).
//!
//! The hit pose fixes where the face centre is at the planned hit time — the shuttle is
//! hung exactly there (the scene file takes the printed position) — and the swing runs
//! along the face normal: back swing BACK_M behind, follow-through FOLLOW_M ahead, both
//! solved by IK on the racket face. So, in the model, the face passes through the shuttle
//! at the hit time, squarely. (The shipped swing uses 0.2 and 0.15 m: with the scapula
//! braced the arm alone makes the swing, and a longer one runs into the joint limits or
//! drives the shoulder so fast that Eq. 2 lags far behind.)
//!
//! Joints with a stiff passive spring (the braced scapula, `stiffness` >= 100 N m/rad) take
//! no part in the plan: the IK keeps them at q = 0, where the plant holds them.

use glam::DVec3;
use myoflow_model::ik::{FaceTarget, solve_face};
use myoflow_model::{Kinematics, Robot};

/// Passive stiffness from which a joint counts as braced, N m/rad.
const BRACED_N_M_PER_RAD: f64 = 100.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 && args.len() != 5 {
        return Err("usage: plan_swing ROBOT.toml Q_HIT [BACK_M FOLLOW_M]".into());
    }
    let (back_m, follow_m): (f64, f64) = if args.len() == 5 {
        (args[3].parse()?, args[4].parse()?)
    } else {
        (0.30, 0.25)
    };
    let robot = Robot::load(&args[1])?;
    let hit: Vec<f64> = args[2]
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    if !robot.within_limits(&hit) {
        return Err("the hit pose is outside the joint limits".into());
    }
    // The IK clamps into the limits, so a zero-width range keeps a braced joint at 0.
    let mut planner = robot.clone();
    for (j, v) in planner.joints.iter_mut().zip(&hit) {
        if j.stiffness >= BRACED_N_M_PER_RAD {
            if *v != 0.0 {
                return Err(format!("{} is braced: the hit pose must keep it at 0", j.name).into());
            }
            j.lower = 0.0;
            j.upper = 0.0;
        }
    }
    let mut kin = Kinematics::new(&robot);
    kin.update(&robot, &hit);
    let (rot, shuttle) = kin.racket_face_frame(&robot);
    let normal = rot.col(2);
    let marker_normal = kin.link_rotation(robot.racket.link) * robot.racket.marker.normal;
    let eyes = DVec3::new(0.08, 0.0, 1.54);
    let to_eyes = (eyes - kin.point(robot.racket.link, robot.racket.marker.center)).normalize();
    // The marker plate turns about the shaft (the hand's x axis); report the mounting
    // angle that faces the eyes best at the hit, for the description's racket.marker.normal.
    let hand_rot = kin.link_rotation(robot.racket.link);
    let local_eyes = hand_rot.transpose() * to_eyes;
    let best = DVec3::new(0.0, local_eyes.y, local_eyes.z).normalize();
    eprintln!(
        "best marker normal in the hand frame: [0.0, {:.4}, {:.4}] ({:.0} deg off the eyes)",
        best.y,
        best.z,
        best.dot(local_eyes).clamp(-1.0, 1.0).acos().to_degrees()
    );
    let solve = |center: DVec3| {
        let s = solve_face(
            &planner,
            &FaceTarget {
                center,
                normal,
                normal_weight: 0.3,
            },
            &hit,
            200,
            1e-3,
        );
        eprintln!(
            "target {center:.3}: position error {:.2e} m, normal error {:.3} rad",
            s.position_error_m, s.normal_error_rad
        );
        s.q
    };
    let back = solve(shuttle - normal * back_m);
    let follow = solve(shuttle + normal * follow_m);
    let n = robot.dof();
    let mut rest = vec![0.0; n];
    rest[robot
        .joint_index("elbow_flexion")
        .ok_or("no elbow_flexion joint")?] = 0.3;
    let frames = [
        (0.0, &rest),
        (1.0, &back),
        (1.25, &hit),
        (1.5, &follow),
        (2.4, &rest),
    ];
    println!("# Forehand swing planned offline on the kinematic model alone");
    println!(
        "# (cargo run -p myoflow-model --example plan_swing -- ROBOT.toml Q_HIT {back_m} {follow_m})."
    );
    println!(
        "# At the hit the face centre is at ({:.4}, {:.4}, {:.4}) m, normal ({:.3}, {:.3}, {:.3});",
        shuttle.x, shuttle.y, shuttle.z, normal.x, normal.y, normal.z
    );
    println!(
        "# the marker faces the eyes at {:.0} deg off its normal. Angles in rad.",
        marker_normal
            .dot(to_eyes)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    );
    println!("[motion]\nname = \"forehand\"\nhit_time_s = 1.25");
    let names: Vec<String> = robot.joint_names().map(|j| format!("\"{j}\"")).collect();
    println!("joints = [{}]\n", names.join(", "));
    for (t, q) in frames {
        let v: Vec<String> = q.iter().map(|x| format!("{x:.6}")).collect();
        println!("[[keyframe]]\nt = {t}\nq = [{}]\n", v.join(", "));
    }
    Ok(())
}
