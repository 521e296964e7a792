//! The hot math of the pipeline, one call each, on the shipped robot and head cameras:
//! `cargo bench -p myoflow-bench --bench hot_math` (add `-- --warm-up-time 1
//! --measurement-time 3` for a quick run).
//!
//! * G(θ): forward kinematics + muscle Jacobian (converter, modifier, motor driver).
//! * θ̂: joint estimation from muscle lengths, default parameters (motor driver, 1 kHz).
//! * Eq. (2) over all muscles, then the tension clamp (motor driver, 1 kHz).
//! * Triangulation of one rendered stereo pair: its own bench, `benches/triangulate.rs`
//!   (`cargo bench -p myoflow-bench -- triangulate`).
//! * The internal-force law on one cycle: the least tensions with the measured torque, and
//!   again with the pull of `--antagonist-pose-spread-rad` (modifier, once per cycle as the
//!   states come in; G at the planned pose is posed once at start-up, so it is given here,
//!   and so is how it changes with the pose); and that spread posed at one pose, which the
//!   modifier does per law row when the pull is on.
//! * Eq. (1)'s record held at its role edges and smoothed, over the reach's 3451 cycles (what
//!   the end of a motion did before the modifier ran these stages as the states come); and
//!   one cycle of the torque-neutral compensation after it, the bounded least loosening
//!   (modifier, once per cycle and pass, a few window halves behind the states).
//! * Rendering one stereo pair (fake camera, 30 Hz).
//! * The plant step: 1 ms of simulated arm (fake hardware, 1 kHz).
//!
//! OpenCV runs on one thread so the figures are per core.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use glam::DVec3;
use myoflow_fakehw::camera::{RenderOptions, Scene, Shuttle, StereoCalibration, StereoRenderer};
use myoflow_fakehw::plant::{Plant, PlantConfig};
use myoflow_fakehw::truth::scene_from_kinematics;
use myoflow_model::kinematics::{moment_arm_spread, spanned_joints};
use myoflow_model::laws::internal::InternalForce;
use myoflow_model::laws::motor::{clamp_tensions, target_tensions};
use myoflow_model::laws::{
    AntagonistLaw, AntagonistParams, Role, TorqueNeutral, hold_role_edges, moving_average,
};
use myoflow_model::{EstimatorParams, JointEstimator, Kinematics, Robot};
use nalgebra::DMatrix;
use std::hint::black_box;
use std::path::PathBuf;

/// The forehand hit pose (config/motions/forehand.toml at hit_time_s), rad: the racket's
/// marker faces the eyes.
const Q_HIT: [f64; 13] = [
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.9, 0.9, 0.5, -0.8, 0.0, 0.0,
];
/// A hanging shuttle beside the racket at the hit, in view of both eyes, m.
const CORK: DVec3 = DVec3::new(0.64, -0.25, 1.22);

fn workspace(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

fn robot() -> Robot {
    Robot::load(workspace("config/robots/kengoro-right-arm.toml")).expect("the shipped robot")
}

fn calibration_file() -> PathBuf {
    workspace("config/cameras/kengoro-head.yaml")
}

/// The pose with every joint moved by `d` rad (clamped into the limits).
fn offset_pose(robot: &Robot, d: f64) -> Vec<f64> {
    robot
        .joints
        .iter()
        .zip(Q_HIT)
        .map(|(j, q)| j.clamp(q + d))
        .collect()
}

fn kinematics(c: &mut Criterion) {
    let robot = robot();
    let (m, n) = (robot.muscle_count(), robot.dof());
    let mut kin = Kinematics::new(&robot);
    let mut g = DMatrix::zeros(m, n);
    let q = offset_pose(&robot, 0.0);
    c.bench_function("G(theta): kinematics update + muscle jacobian", |b| {
        b.iter(|| {
            kin.update(&robot, black_box(&q));
            kin.muscle_jacobian(&robot, &mut g);
        })
    });
}

fn estimation(c: &mut Criterion) {
    let robot = robot();
    let mut kin = Kinematics::new(&robot);
    kin.update(&robot, &offset_pose(&robot, 0.0));
    let mut lengths = vec![0.0; robot.muscle_count()];
    kin.muscle_lengths(&robot, &mut lengths);
    // Every muscle taut (above the slack threshold), the previous estimate 0.02 rad off.
    let tensions: Vec<f64> = robot.muscles.iter().map(|m| m.t_offset + 10.0).collect();
    let start = offset_pose(&robot, 0.02);
    let mut est = JointEstimator::new(&robot, EstimatorParams::default());
    let mut theta = start.clone();
    c.bench_function(
        "theta-hat: JointEstimator::estimate (default params)",
        |b| {
            b.iter(|| {
                theta.copy_from_slice(&start);
                black_box(est.estimate(&robot, black_box(&lengths), Some(&tensions), &mut theta))
            })
        },
    );
}

fn motor_law(c: &mut Criterion) {
    let robot = robot();
    let m = robot.muscle_count();
    let mut kin = Kinematics::new(&robot);
    kin.update(&robot, &offset_pose(&robot, 0.0));
    let mut length_ref = vec![0.0; m];
    kin.muscle_lengths(&robot, &mut length_ref);
    // Half the wires longer than their reference (spring active), half shorter (offset only).
    let length: Vec<f64> = length_ref
        .iter()
        .enumerate()
        .map(|(i, l)| l + if i % 2 == 0 { 0.004 } else { -0.004 })
        .collect();
    let k: Vec<f64> = robot.muscles.iter().map(|x| x.k).collect();
    let offset: Vec<f64> = robot.muscles.iter().map(|x| x.t_offset).collect();
    let t_max: Vec<f64> = robot.muscles.iter().map(|x| x.t_max).collect();
    let mut out = vec![0.0; m];
    c.bench_function(
        "Eq. (2): target_tensions + clamp_tensions, all muscles",
        |b| {
            b.iter(|| {
                target_tensions(&k, black_box(&length), &length_ref, &offset, &mut out)
                    .expect("equal lengths");
                black_box(clamp_tensions(&mut out, &t_max).expect("equal lengths"))
            })
        },
    );
}

/// One cycle of the antagonist laws as the modifier sees it: the model's moment arms at the
/// hit pose (posed once, as the modifier poses its plan at start-up), a third of the muscles
/// antagonists, the offsets and gains, default parameters.
struct LawCycle {
    g: DMatrix<f64>,
    /// How G changes with the pose there, m^2/rad^2 (muscles^2), as the modifier poses it
    /// per row for the internal-force law with `--antagonist-pose-spread-rad`.
    spread: Vec<f64>,
    roles: Vec<Role>,
    offset: Vec<f64>,
    stiffness: Vec<f64>,
    params: AntagonistParams,
}

impl LawCycle {
    fn new(robot: &Robot) -> Self {
        let mut kin = Kinematics::new(robot);
        let mut g = DMatrix::zeros(robot.muscle_count(), robot.dof());
        let mut q = offset_pose(robot, 0.0);
        kin.update(robot, &q);
        kin.muscle_jacobian(robot, &mut g);
        let (m, n) = g.shape();
        let mut spread = vec![0.0; m * m];
        let mut work = [DMatrix::zeros(m, n), DMatrix::zeros(m, n)];
        let spans: Vec<u32> = (0..m).map(|i| spanned_joints(robot, i)).collect();
        moment_arm_spread(robot, &spans, &mut kin, &mut q, &mut work, &mut spread);
        Self {
            g,
            spread,
            roles: (0..robot.muscle_count())
                .map(|i| {
                    if i % 3 == 0 {
                        Role::Antagonist
                    } else {
                        Role::Agonist
                    }
                })
                .collect(),
            offset: robot.muscles.iter().map(|x| x.t_offset).collect(),
            stiffness: robot.muscles.iter().map(|x| x.k).collect(),
            params: AntagonistParams::default(),
        }
    }
}

fn internal_force(c: &mut Criterion) {
    let f = LawCycle::new(&robot());
    let (m, n) = f.g.shape();
    // Every muscle loaded above its offset; the spring term known, some wires slack.
    let tensions: Vec<f64> = (0..m).map(|i| 15.0 + 7.0 * (i % 5) as f64).collect();
    let spring: Vec<f64> = (0..m).map(|i| 5.0 + 10.0 * (i % 4) as f64 - 12.0).collect();
    let mut law = InternalForce::new(m, n);
    let mut out = vec![0.0; m];
    let mut guarded = f.params;
    if let AntagonistLaw::InternalForce(l) = &mut guarded.law {
        l.pose_spread_rad = 0.1;
    }
    for (name, params, spread) in [
        (
            "internal-force law, one cycle: least tensions (weighted NNLS), G given",
            &f.params,
            None,
        ),
        (
            "internal-force law, one cycle, --antagonist-pose-spread-rad 0.1: G and its spread given",
            &guarded,
            Some(&f.spread[..]),
        ),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| {
                law.corrections(
                    black_box(&f.g),
                    spread,
                    &tensions,
                    Some(&spring),
                    &f.roles,
                    &f.offset,
                    params,
                    &mut out,
                )
                .expect("consistent sizes");
                black_box(&out);
            })
        });
    }
    let robot = robot();
    let mut kin = Kinematics::new(&robot);
    let mut q = offset_pose(&robot, 0.0);
    let spans: Vec<u32> = (0..m).map(|i| spanned_joints(&robot, i)).collect();
    let mut work = [DMatrix::zeros(m, n), DMatrix::zeros(m, n)];
    let mut spread = vec![0.0; m * m];
    c.bench_function(
        "moment-arm spread at one pose (--antagonist-pose-spread-rad, per law row)",
        |b| {
            b.iter(|| {
                moment_arm_spread(&robot, &spans, &mut kin, &mut q, &mut work, &mut spread);
                black_box(&spread);
            })
        },
    );
}

/// The reach of experiment 1 (3451 cycles), all 32 muscles: corrections that change every
/// cycle, roles that change every 200 cycles, as the modifier's end of motion sees them.
fn end_of_motion(c: &mut Criterion) {
    let (cycles, m) = (3451usize, 32usize);
    let w = AntagonistParams::default().window_cycles;
    let raw: Vec<f64> = (0..cycles * m)
        .map(|k| 1e-3 * ((k % 97) as f64 / 97.0 - 0.3))
        .collect();
    let masks: Vec<u32> = (0..cycles)
        .map(|c| {
            if (c / 200) % 2 == 0 {
                0x5555_5555
            } else {
                0xaaaa_aaaa
            }
        })
        .collect();
    let (mut held, mut out) = (vec![0.0; cycles * m], vec![0.0; cycles * m]);
    c.bench_function(
        "end of motion: role edges + moving average (3451 cycles x 32 muscles, W 51)",
        |b| {
            b.iter(|| {
                hold_role_edges(black_box(&raw), &masks, m, w / 2, &mut held)
                    .expect("consistent sizes");
                moving_average(&held, m, w, &mut out).expect("consistent sizes");
                black_box(&out);
            })
        },
    );
}

/// One cycle of the torque-neutral compensation (one pass, one cycle behind the states).
fn torque_neutral(c: &mut Criterion) {
    let f = LawCycle::new(&robot());
    let (m, n) = f.g.shape();
    // Springs engaged 10-70 N above offset (some disengaged), a correction of up to 2 mm
    // either way that is not torque-free.
    let spring: Vec<f64> = (0..m)
        .map(|i| f.offset[i] + 15.0 * (i % 5) as f64 - 10.0)
        .collect();
    let correction: Vec<f64> = (0..m)
        .map(|i| 1e-3 * ((i % 7) as f64 / 3.0 - 0.8))
        .collect();
    let mut neutral = TorqueNeutral::new(m, n);
    let mut row = vec![0.0; m];
    c.bench_function(
        "torque-neutral compensation, one cycle: bounded least loosening, G given",
        |b| {
            b.iter(|| {
                neutral
                    .compensate(
                        black_box(&f.g),
                        &f.stiffness,
                        &spring,
                        &f.offset,
                        &f.roles,
                        &correction,
                        &f.params,
                        &mut row,
                    )
                    .expect("consistent sizes");
                black_box(&row);
            })
        },
    );
}

/// What the cameras see at the hit pose, built from the robot description as the fake
/// hardware's ground truth builds it.
fn hit_scene(robot: &Robot) -> Scene {
    let mut kin = Kinematics::new(robot);
    kin.update(robot, &offset_pose(robot, 0.0));
    scene_from_kinematics(robot, &kin, Shuttle::hanging(CORK))
}

fn vision(c: &mut Criterion) {
    opencv::core::set_num_threads(1).expect("setting OpenCV to one thread");
    let robot = robot();
    let calib = StereoCalibration::load(&calibration_file()).expect("the shipped calibration");
    let mut renderer = StereoRenderer::new(
        &calib,
        RenderOptions {
            seed: 3,
            ..RenderOptions::default()
        },
    )
    .expect("building the renderer");
    let n = renderer.image_bytes();
    let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
    let scene = hit_scene(&robot);
    // Once outside the timing, so that the triangulation below has a rendered pair even when
    // a filter skips the rendering benchmark.
    renderer
        .render(&scene, &mut left, &mut right)
        .expect("rendering the hit scene");
    c.bench_function("render one stereo pair (960x540 BGR8)", |b| {
        b.iter(|| {
            renderer
                .render(black_box(&scene), &mut left, &mut right)
                .expect("render")
        })
    });
}

fn plant(c: &mut Criterion) {
    let robot = robot();
    let mut plant = Plant::new(&robot, &PlantConfig::default(), 1).expect("the default plant");
    plant
        .settle_held(&robot, &offset_pose(&robot, 0.0), 0.5)
        .expect("settling at the hit pose");
    // Every step starts from the same settled state (cloned outside the timing).
    c.bench_function("plant step (1 ms simulated, default substeps)", |b| {
        b.iter_batched_ref(|| plant.clone(), |p| p.step(), BatchSize::SmallInput)
    });
}

criterion_group!(
    benches,
    kinematics,
    estimation,
    motor_law,
    internal_force,
    end_of_motion,
    torque_neutral,
    vision,
    plant
);
criterion_main!(benches);
