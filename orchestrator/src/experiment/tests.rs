//! The experiments' analysis on synthetic recordings with known answers: roles, peak and
//! mean tensions, RMS hand error, figures and report. (The full-pipeline experiments with
//! their outcomes asserted need the lockstep run and the physics; they call
//! [`super::antagonist`] / [`super::badminton`] with short [`super::Options`].)

use super::antagonist::analyse_antagonist;
use super::badminton::analyse_badminton;
use super::metrics::{self, MetricsError};
use super::*;
use crate::record::{RecordedMessage, Recorder};
use glam::DVec3;
use myoflow_model::laws::AntagonistParams;
use myoflow_runtime::{Schedule, Stage, StageConfig, bytes_of, leftover_files};
use myoflow_schema::{
    Header, MotionEvent, MotionEventKind, MuscleRef, MuscleState, Service, Targets, WorldState,
};
use serde_json::json;
use std::sync::atomic::{AtomicU32, Ordering};

const PERIOD_NS: u64 = 1_000_000;
/// Trial k starts at k s on the pipeline clock.
const fn start_ns(trial: u32) -> u64 {
    trial as u64 * 1_000_000_000
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn temp_dir(tag: &str) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("myoflow-exp-{tag}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn header(publish_ns: u64, seq: u64) -> Header {
    Header {
        tick: publish_ns / PERIOD_NS,
        seq,
        publish_ns,
        ..Header::default()
    }
}

/// Roles per cycle: muscle 0 antagonist in cycles 0-1, muscle 1 in cycles 2-3; muscle 2
/// always an agonist.
const MASKS: [u32; 4] = [0b001, 0b001, 0b010, 0b010];
/// Trial 1's tensions, N, [cycle][muscle].
const TENSION_1: [[f64; 3]; 4] = [
    [20.0, 4.0, 6.0],
    [30.0, 4.0, 6.0],
    [5.0, 12.0, 6.0],
    [5.0, 16.0, 10.0],
];

/// Messages of a two-trial run in publish order: per trial a STARTED event, per cycle a
/// reference, a muscle state and a world state; trial 2 has half of trial 1's tensions. The
/// true joint 0 is off the plan `q0 = t` by +3 mm-equivalents on even cycles and -4 on odd
/// ones. Decoys the analysis must ignore: a state of no trial, a state under the watchdog,
/// an earlier state of cycle 1 with a huge tension (the last one per cycle counts), a world
/// state before the trial with a huge error.
fn synthetic(dof: usize, plan: &dyn Fn(f64, &mut [f64])) -> Vec<(Service, Vec<u8>)> {
    let mut out = Vec::new();
    let mut seq = 0u64;
    let mut push = |service: Service, bytes: Vec<u8>| out.push((service, bytes));
    for trial in 1..=2u32 {
        let t0 = start_ns(trial);
        seq += 1;
        let mut before = WorldState {
            header: header(t0 - PERIOD_NS, seq),
            joint_count: dof as u32,
            ..WorldState::default()
        };
        before.joint_angles_rad[0] = 100.0;
        push(Service::WorldState, bytes_of(&before).to_vec());
        let e = MotionEvent {
            header: header(t0, seq),
            kind: MotionEventKind::STARTED,
            trial,
            cycles: 4,
            period_ns: PERIOD_NS,
        };
        push(Service::MotionEvent, bytes_of(&e).to_vec());
        let scale = if trial == 1 { 1.0 } else { 0.5 };
        for c in 0..4usize {
            let now = t0 + c as u64 * PERIOD_NS;
            seq += 1;
            let mut r = MuscleRef::zeroed();
            r.header = header(now, seq);
            r.trial = trial;
            r.count = 3;
            r.cycle = c as u64;
            r.antagonist_mask = MASKS[c];
            for i in 0..3 {
                r.length_ref_m[i] = 0.3 + 0.01 * i as f64 + 0.001 * c as f64;
            }
            push(Service::MuscleRef, bytes_of(&r).to_vec());
            let mut s = MuscleState::zeroed();
            s.header = header(now + PERIOD_NS, seq);
            s.trial = trial;
            s.count = 3;
            s.cycle = c as u64;
            s.antagonist_mask = MASKS[c];
            for (i, &t) in TENSION_1[c].iter().enumerate() {
                s.length_m[i] = r.length_ref_m[i] + 0.002;
                s.tension_n[i] = t * scale;
            }
            if c == 1 {
                let mut early = s;
                early.tension_n[0] = 1000.0;
                push(Service::MuscleState, bytes_of(&early).to_vec());
                let mut held = s;
                held.watchdog = 1;
                held.tension_n[2] = 1000.0;
                push(Service::MuscleState, bytes_of(&held).to_vec());
            }
            push(Service::MuscleState, bytes_of(&s).to_vec());
            let mut w = WorldState {
                header: header(now, seq),
                sim_time_ns: now,
                joint_count: dof as u32,
                ..WorldState::default()
            };
            plan(c as f64 * 1e-3, &mut w.joint_angles_rad[..dof]);
            w.joint_angles_rad[0] += if c % 2 == 0 { 0.003 } else { -0.004 };
            w.racket_face_m = [0.5 + 0.01 * c as f64, -0.4, 1.2];
            w.shuttle_m = [0.6, -0.45, 1.3 - 0.01 * c as f64];
            push(Service::WorldState, bytes_of(&w).to_vec());
            if c == 2 {
                let mut v = Targets {
                    header: header(now, seq),
                    frame_sequence: seq,
                    capture_ns: now,
                    ..Targets::default()
                };
                v.racket.valid = 1;
                v.racket.position_m = [0.52, -0.41, 1.21];
                v.shuttle.valid = 1;
                v.shuttle.position_m = [0.61, -0.44, 1.29];
                push(Service::Targets, bytes_of(&v).to_vec());
            }
        }
        let mut idle = MuscleState::zeroed();
        idle.header = header(t0 + 5 * PERIOD_NS, seq);
        idle.count = 3;
        idle.tension_n = [1000.0; 32];
        push(Service::MuscleState, bytes_of(&idle).to_vec());
    }
    out
}

fn in_memory(messages: Vec<(Service, Vec<u8>)>) -> Recording {
    Recording {
        frames: FrameRecording::Off,
        messages: messages
            .into_iter()
            .enumerate()
            .map(|(k, (service, bytes))| RecordedMessage {
                service,
                sequence: k as u32,
                log_time_ns: 0,
                bytes,
            })
            .collect(),
    }
}

fn plan_q0_is_t(t: f64, q: &mut [f64]) {
    q.fill(0.0);
    q[0] = t;
}

#[test]
fn tensions_split_by_role_per_trial() {
    let rec = in_memory(synthetic(2, &plan_q0_is_t));
    let trials = metrics::trials(&rec).unwrap();
    assert_eq!(trials.iter().map(|t| t.trial).collect::<Vec<_>>(), [1, 2]);
    let s1 = metrics::tension_stats(&trials[0]);
    // Antagonists: 20, 30 (muscle 0), 12, 16 (muscle 1). Agonists: the other 8 values.
    assert_eq!(s1.cycles, 4);
    assert_eq!(s1.tensions.antagonist_peak_n, 30.0);
    assert_eq!(s1.tensions.antagonist_mean_n, 19.5);
    assert_eq!(s1.tensions.agonist_mean_n, 46.0 / 8.0);
    let s2 = metrics::tension_stats(&trials[1]);
    assert_eq!(s2.tensions.antagonist_peak_n, 15.0);
    assert_eq!(s2.tensions.antagonist_mean_n, 9.75);
    assert_eq!(s2.tensions.agonist_mean_n, 23.0 / 8.0);
    // The most loaded antagonist is muscle 0 (30 N at cycle 1); against it pull muscle 2
    // (6 N) then muscle 1 (4 N).
    assert_eq!(
        metrics::featured_muscles(&trials[0], 2),
        Some((0, vec![2, 1]))
    );
    assert_eq!(metrics::featured_muscles(&trials[0], 1), Some((0, vec![2])));
    let series = metrics::role_tension_series(&trials[0]);
    assert_eq!(series.len(), 4);
    assert_eq!(series[3], (0.003, 16.0, 7.5));
}

#[test]
fn hand_error_is_the_rms_over_the_trial_only() {
    let rec = in_memory(synthetic(2, &plan_q0_is_t));
    let trials = metrics::trials(&rec).unwrap();
    assert_eq!(
        trials[0].world.len(),
        4,
        "the state before the start is not the trial's"
    );
    let hand = |q: &[f64]| DVec3::new(q[0], 0.0, 0.0);
    let rms = metrics::hand_rms_error(&trials[0], 2, plan_q0_is_t, hand).unwrap();
    // Errors +3, -4, +3, -4 mm: sqrt((9 + 16) / 2) mm.
    assert!((rms - (12.5e-6f64).sqrt()).abs() < 1e-12, "{rms}");
    // A hand that ignores joint 0 sees no error.
    let still = |q: &[f64]| DVec3::new(q[1], 1.0, 2.0);
    assert_eq!(
        metrics::hand_rms_error(&trials[0], 2, plan_q0_is_t, still),
        Some(0.0)
    );
}

#[test]
fn recordings_without_motions_or_states_are_errors() {
    assert!(matches!(
        metrics::trials(&in_memory(vec![])),
        Err(MetricsError::NoTrial)
    ));
    let e = MotionEvent {
        header: header(5, 1),
        kind: MotionEventKind::STARTED,
        trial: 3,
        cycles: 10,
        period_ns: PERIOD_NS,
    };
    let err = metrics::trials(&in_memory(vec![(
        Service::MotionEvent,
        bytes_of(&e).to_vec(),
    )]))
    .unwrap_err();
    assert!(matches!(err, MetricsError::NoStates { trial: 3 }), "{err}");
    assert!(err.to_string().contains("trial 3"), "{err}");
}

/// The same messages through the stage runtime, the recorder and the MCAP file.
#[test]
fn metrics_from_a_recorded_file() {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let ns = format!("exp-rec-{}-{n}", std::process::id());
    let dir = temp_dir("rec");
    let path = dir.join("run.mcap");
    let messages = synthetic(2, &plan_q0_is_t);
    {
        let cfg = |name| StageConfig::new(&ns, name, Schedule::Event);
        let src = Stage::new(cfg("source")).unwrap();
        let sup = Stage::new(cfg("supervisor")).unwrap();
        let mut rec = Recorder::new(&sup, &path, FrameRecording::Off).unwrap();
        let refs = src.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
        let states = src.publisher::<MuscleState>(Service::MuscleState).unwrap();
        let world = src.publisher::<WorldState>(Service::WorldState).unwrap();
        let targets = src.publisher::<Targets>(Service::Targets).unwrap();
        let events = src.publisher::<MotionEvent>(Service::MotionEvent).unwrap();
        for (service, bytes) in &messages {
            let m = in_memory(vec![(*service, bytes.clone())]);
            let msg = &m.messages[0];
            match service {
                Service::MuscleRef => refs.publish(&msg.decode().unwrap()).unwrap(),
                Service::MuscleState => states.publish(&msg.decode().unwrap()).unwrap(),
                Service::WorldState => world.publish(&msg.decode().unwrap()).unwrap(),
                Service::Targets => targets.publish(&msg.decode().unwrap()).unwrap(),
                Service::MotionEvent => events.publish(&msg.decode().unwrap()).unwrap(),
                other => panic!("unexpected {other:?}"),
            }
            rec.poll().unwrap();
        }
        let stats = rec.finish().unwrap();
        assert_eq!(stats.messages, messages.len() as u64);
        drop((refs, states, world, targets, events));
    }
    assert_eq!(leftover_files(&ns).unwrap(), Vec::<PathBuf>::new());
    let rec = record::read(&path).unwrap();
    let trials = metrics::trials(&rec).unwrap();
    let s1 = metrics::tension_stats(&trials[0]);
    assert_eq!(
        (
            s1.tensions.antagonist_peak_n,
            s1.tensions.antagonist_mean_n,
            s1.tensions.agonist_mean_n
        ),
        (30.0, 19.5, 5.75)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn robot_and_motion(motion: &str) -> (Robot, Motion) {
    let robot = Robot::load(root().join("config/robots/kengoro-right-arm.toml")).unwrap();
    let motion =
        Motion::load(root().join(format!("config/motions/{motion}.toml")), &robot).unwrap();
    (robot, motion)
}

fn assert_figure(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") => {
            let text = String::from_utf8(bytes).unwrap();
            assert!(
                text.contains("<svg") && text.contains("<polyline"),
                "{}",
                path.display()
            );
        }
        Some("png") => {
            assert!(
                bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
                "{}",
                path.display()
            );
            let img = opencv::imgcodecs::imread(path, opencv::imgcodecs::IMREAD_COLOR).unwrap();
            use opencv::prelude::*;
            assert!(img.rows() > 100 && img.cols() > 100);
            // Something was drawn: not all white.
            let mean = opencv::core::mean(&img, &opencv::core::no_array()).unwrap();
            assert!(mean[0] < 254.0, "{} is blank", path.display());
        }
        other => panic!("unexpected figure {other:?}"),
    }
}

/// The shipped robot with noise seed `seed`.
fn subject(seed: u64) -> Subject {
    Subject {
        seed,
        identity: SHIPPED_IDENTITY,
        ideal_robot: false,
        clock: crate::pipeline::ClockMode::Lockstep,
    }
}

#[test]
fn antagonist_analysis_writes_figure_and_report() {
    let (robot, motion) = robot_and_motion("reach");
    let dof = robot.dof();
    // True angles = plan + the synthetic offset of joint 0: the hand error is the offset's.
    let rec = in_memory(synthetic(dof, &|t, q| motion.sample(t, q)));
    let dir = temp_dir("ant");
    // The model as the played robot: the need is computed on it.
    let s =
        analyse_antagonist(&rec, &robot, &motion, None, Some(&robot), subject(7), &dir).unwrap();
    assert_eq!(s.trials.len(), 2);
    assert_eq!(s.trials[0].tensions.antagonist_peak_n, 30.0);
    assert_eq!(s.trials[1].tensions.agonist_mean_n, 23.0 / 8.0);
    // Joint 0 (scapula elevation) off by 3-4 mrad moves the grip by millimetres.
    let e = s.trials[0].hand_rms_error_m.unwrap();
    assert!(e > 1e-4 && e < 1e-2, "{e}");
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["motions"][0]["antagonist_peak_N"], 30.0);
    assert_eq!(json["motions"][1]["antagonist_mean_N"], 9.75);
    assert!(json["motions"][0]["hand_rms_error_m"].is_f64());
    assert!(json["motions"][0]["agonist_mean_N"].is_f64());
    // Every motion has an antagonist need, at least an antagonist's offset (6-8 N).
    for m in &s.trials {
        let need = m.antagonist_need_peak_n.unwrap();
        assert!((6.0..300.0).contains(&need), "{need}");
    }
    assert!(json["motions"][1]["antagonist_need_peak_N"].is_f64());

    let names: Vec<String> = s
        .files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "report.md",
            "muscle_length_tension.svg",
            "muscle_length_tension.png",
            "per_motion.svg",
            "per_motion.png",
        ]
    );
    for f in &s.files[1..] {
        assert_figure(f);
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("](muscle_length_tension.png)"), "{md}");
    assert!(md.contains("(muscle_length_tension.svg)"), "{md}");
    assert!(md.contains("| 1 | 30.0 | 19.50 | 5.75 |"), "{md}");
    assert!(md.contains("| 2 | 15.0 | 9.75 | 2.88 |"), "{md}");
    assert!(md.contains("robot 14, seed 7"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn badminton_analysis_takes_hits_from_the_run_report() {
    let (robot, motion) = robot_and_motion("forehand");
    let rec = in_memory(synthetic(robot.dof(), &|t, q| motion.sample(t, q)));
    let report = json!({
        "log_hash": "00ff",
        "trials": [
            {"trial": 1, "hit": false, "miss_distance_m": 0.125, "hit_point_on_face_m": null},
            {"trial": 2, "hit": true, "miss_distance_m": null, "hit_point_on_face_m": [0.01, -0.02]},
        ]
    });
    let dir = temp_dir("bad");
    // Centre the figure window on the synthetic trial (it is only 4 ms long).
    let mut short = motion.clone();
    short.hit_time_s = Some(0.002);
    let s = analyse_badminton(
        &rec,
        &report,
        &short,
        Some(&AntagonistParams::default()),
        subject(3),
        &dir,
    )
    .unwrap();
    assert_eq!(s.trials.len(), 2);
    assert!(!s.trials[0].hit && s.trials[1].hit);
    assert_eq!(s.trials[0].miss_distance_m, Some(0.125));
    assert_eq!(s.trials[0].hit_point_on_face_m, None);
    assert_eq!(s.trials[1].hit_point_on_face_m, Some([0.01, -0.02]));
    assert_eq!(s.trials[1].tensions.antagonist_peak_n, 15.0);
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(
        json["swings"][1]["hit_point_on_face_m"],
        json!([0.01, -0.02])
    );
    assert_eq!(json["swings"][0]["miss_distance_m"], 0.125);
    assert!(json["swings"][1]["miss_distance_m"].is_null());
    assert_eq!(json["swings"][0]["agonist_mean_N"], 5.75);
    for f in &s.files[1..] {
        assert_figure(f);
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert_eq!(s.files.len(), 7, "{:?}", s.files);
    for stem in ["swing_trajectories", "swing_tensions", "per_swing"] {
        assert!(md.contains(&format!("]({stem}.png)")), "{md}");
        assert!(md.contains(&format!("({stem}.svg)")), "{md}");
    }
    assert!(md.contains("| 1 | no | 125.0 | - |"), "{md}");
    assert!(md.contains("| 2 | yes | - | 10.0,-20.0 |"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scaled_pipeline_points_every_stage_at_the_scaled_motion() {
    let dir = temp_dir("scale");
    let motion = root().join("config/motions/forehand.toml");
    let m = toml::Value::String(motion.to_string_lossy().into_owned()).to_string();
    let pipeline = dir.join("p.toml");
    std::fs::write(
        &pipeline,
        format!(
            "[pipeline]\nname = \"t\"\nnamespace = \"t\"\n\n[[stage]]\nname = \"converter\"\n\
             binary = \"myoflow-converter\"\nargs = [\"--motion\", {m}]\n\n[[stage]]\n\
             name = \"modifier\"\nbinary = \"myoflow-modifier\"\nargs = [\"--motion\", {m}]\n"
        ),
    )
    .unwrap();
    let out = scaled_pipeline(&pipeline, 0.5, &dir).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    let scaled = dir.join("motion-scaled.toml");
    assert_eq!(
        text.matches(&*scaled.to_string_lossy()).count(),
        2,
        "{text}"
    );
    assert!(!text.contains("forehand.toml"), "{text}");
    let (robot, original) = robot_and_motion("forehand");
    let half = Motion::load(&scaled, &robot).unwrap();
    assert!((half.duration_s() - 0.5 * original.duration_s()).abs() < 1e-12);
    assert_eq!(half.hit_time_s, original.hit_time_s.map(|h| h * 0.5));
    let (mut a, mut b) = (vec![0.0; robot.dof()], vec![0.0; robot.dof()]);
    original.sample(1.0, &mut a);
    half.sample(0.5, &mut b);
    assert_eq!(a, b);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn zero_iterations_is_an_input_error() {
    let opts = Options {
        seed: 1,
        identity: SHIPPED_IDENTITY,
        ideal_robot: false,
        overrides: Vec::new(),
        out: temp_dir("zero"),
        iterations: 0,
        duration_scale: 1.0,
        namespace: None,
        clock: crate::pipeline::ClockMode::Lockstep,
    };
    let err = antagonist(&opts).unwrap_err();
    assert!(err.downcast_ref::<InputError>().is_some(), "{err}");
    let _ = std::fs::remove_dir_all(&opts.out);
}

#[test]
fn the_report_names_the_antagonist_law_the_modifier_stage_ran() {
    let (robot, _) = robot_and_motion("reach");
    let shipped = Pipeline::load(&root().join(antagonist::ANTAGONIST_PIPELINE)).unwrap();
    let p = modifier_antagonist(&shipped, &robot).unwrap().unwrap();
    assert!(
        p.law.internal_force().is_some(),
        "the shipped experiment runs the internal-force law"
    );
    assert!(antagonist_law(Some(&p)).contains("internal-force law"));
    let mut shipped = shipped.clone();
    modifier_of(&mut shipped)
        .args
        .extend(["--antagonist-internal-force".into(), "false".into()]);
    let p = modifier_antagonist(&shipped, &robot).unwrap().unwrap();
    assert!(!antagonist_law(Some(&p)).contains("internal-force"));
    let gated = *p.law.role_gated().unwrap();
    assert!(gated.pose_hold, "the role-gated law runs the pose hold");
    assert!(antagonist_law(Some(&p)).contains("with the pose hold"));
    assert!(gated.need_threshold, "and leaves what the motion needs");
    assert!(antagonist_law(Some(&p)).contains("the tension the planned motion needs"));
    let mut paper_threshold = shipped.clone();
    modifier_of(&mut paper_threshold)
        .args
        .extend(["--antagonist-need-threshold".into(), "false".into()]);
    let p = modifier_antagonist(&paper_threshold, &robot)
        .unwrap()
        .unwrap();
    assert!(!p.law.role_gated().unwrap().need_threshold);
    assert!(!antagonist_law(Some(&p)).contains("needs"));
    let mut eq1_alone = shipped.clone();
    modifier_of(&mut eq1_alone)
        .args
        .extend(["--antagonist-pose-hold".into(), "false".into()]);
    let p = modifier_antagonist(&eq1_alone, &robot).unwrap().unwrap();
    assert!(!p.law.role_gated().unwrap().pose_hold);
    assert!(antagonist_law(Some(&p)).contains("Eq. 1 alone, without the pose hold"));
    modifier_of(&mut eq1_alone)
        .args
        .push("--antagonist-gain=x".into());
    assert!(modifier_antagonist(&eq1_alone, &robot).is_err());
    eq1_alone.stages.retain(|s| s.name != "modifier");
    assert!(modifier_antagonist(&eq1_alone, &robot).unwrap().is_none());
}

fn modifier_of(p: &mut Pipeline) -> &mut crate::pipeline::StageSpec {
    p.stages.iter_mut().find(|s| s.name == "modifier").unwrap()
}

#[test]
fn the_losses_are_the_non_zero_counts_of_each_named_stage_apart_from_the_superseded() {
    let report = json!({"stages": [
        {"name": "camera", "extra": {"runtime": {
            "dropped": {"world_state": 0, "motion_event": 0},
            "superseded": {"world_state": 12}}}},
        {"name": "modifier", "extra": {"runtime": {"dropped": {"muscle_state": 0}}}},
        {"name": "converter", "extra": {"runtime": {"dropped": {"muscle_state": 2}, "superseded": {}}}},
        {"name": "motor-driver", "extra": {"runtime": {"dropped": {"muscle_ref": 1}}}},
        {"extra": {"runtime": {"dropped": {"muscle_ref": 5}}}},
        {"name": "bridge", "extra": "not an object"},
    ]});
    let dropped = counts_by_stage(&report, "dropped");
    let superseded = counts_by_stage(&report, "superseded");
    assert_eq!(
        dropped,
        json!({"converter": {"muscle_state": 2}, "motor-driver": {"muscle_ref": 1}})
    );
    assert_eq!(superseded, json!({"camera": {"world_state": 12}}));
    assert_eq!(counts_by_stage(&json!({}), "dropped"), json!({}));
    let dir = temp_dir("losses");
    let md = dir.join("report.md");
    std::fs::write(&md, "# Report\n").unwrap();
    append_losses(&md, &json!("realtime"), &dropped, &superseded).unwrap();
    let text = std::fs::read_to_string(&md).unwrap();
    assert!(
        text.starts_with("# Report\n")
            && text.contains("Samples lost (realtime clock)")
            && text.contains("converter `muscle_state` 2, motor-driver `muscle_ref` 1.")
            && text.contains("Superseded by design, not lost: camera `world_state` 12 ("),
        "{text}"
    );
    append_losses(&md, &json!("lockstep"), &json!({}), &json!({})).unwrap();
    assert!(
        std::fs::read_to_string(&md)
            .unwrap()
            .ends_with("none on any stage's input.\n")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn restarted_stages_are_named_in_the_report_and_a_run_without_is_silent() {
    let report = json!({"stages": [
        {"name": "camera", "restarts": 0},
        {"name": "modifier", "restarts": 2},
        {"name": "converter", "restarts": 1},
        {"restarts": 4},
    ]});
    let restarts = restarts_by_stage(&report);
    assert_eq!(restarts, json!({"modifier": 2, "converter": 1}));
    assert_eq!(
        listed_restarts(&restarts),
        ["stage 'converter' 1 time", "stage 'modifier' 2 times"]
    );
    let dir = temp_dir("restarts");
    let md = dir.join("report.md");
    std::fs::write(&md, "# Report\n").unwrap();
    append_restarts(
        &md,
        &restarts_by_stage(&json!({"stages": [{"name": "camera", "restarts": 0}]})),
    )
    .unwrap();
    assert_eq!(std::fs::read_to_string(&md).unwrap(), "# Report\n");
    append_restarts(&md, &restarts).unwrap();
    let text = std::fs::read_to_string(&md).unwrap();
    assert!(
        text.contains(
            "**The supervisor restarted stage 'converter' 1 time, stage 'modifier' 2 times during the run.**"
        ) && text.contains("do not measure the modifiers"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
