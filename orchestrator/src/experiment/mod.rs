//! `myoflow experiment antagonist|badminton`: the paper's two experiments (section III) on
//! the whole pipeline in lockstep fake-hardware mode, with their numbers, figures and a
//! `report.md`.
//!
//! Each experiment runs its pipeline file once, recording every message (frames off) to
//! `DIR/run.mcap`, and computes everything from that recording ([`metrics`]) and the run's
//! report (the fake hardware's trial outcomes): the numbers are what the pipeline's own
//! messages say, the same bytes a replay would see.
//!
//! - antagonist: the dynamic hand motion, `iterations + 1` motions; per motion the
//!   antagonist peak and mean tension, the agonist mean tension and the hand's tracking
//!   error against the plan.
//! - badminton: the forehand swing, `iterations + 2` swings; per swing hit or miss, miss
//!   distance, hit point on the face and the same tensions.
//!
//! The hand is the racket's grip point (where the hand holds the racket, at the end of the
//! kinematic chain), computed with the kinematic model both from the true joint angles
//! (world state) and from the planned ones: the error is the joint tracking error seen at
//! the hand, free of the model's tendon errors, which only the plant knows.

mod figures;
pub mod metrics;
mod png_backend;
mod report;
#[cfg(test)]
mod tests;

use crate::InputError;
use crate::pipeline::Pipeline;
use crate::record::{self, FrameRecording, Recording};
use crate::run_cmd::{self, RunArgs};
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use figures::{
    FeaturedMuscle, LengthTension, MotionCurves, SwingPaths, SwingTension, SwingTensions,
    Trajectories,
};
use metrics::TrialData;
use myoflow_model::{Kinematics, Motion, Robot};
use report::{FigureRef, Report, Table, num};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Experiment 1's pipeline file.
pub const ANTAGONIST_PIPELINE: &str = "config/pipelines/experiment-antagonist.toml";
/// Experiment 2's pipeline file.
pub const BADMINTON_PIPELINE: &str = "config/pipelines/experiment-badminton.toml";

/// Every how many cycles the figures take a sample (5 ms: smooth curves, small SVGs).
const FIGURE_STEP: usize = 5;
/// Window of the trajectory figure around the planned hit time, s before and after.
const HIT_WINDOW_S: (f64, f64) = (0.3, 0.2);

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Experiment 1: the dynamic hand motion played iterations + 1 times, the antagonist
    /// modifier correcting each next motion from the tensions of the last.
    Antagonist(ExperimentArgs),
    /// Experiment 2: the forehand swing played iterations + 2 times: as planned on the
    /// model, then with the agonist correction from vision, then with both modifiers.
    Badminton(ExperimentArgs),
}

#[derive(Args)]
pub struct ExperimentArgs {
    /// Seed of the fake hardware's model error and sensor noise, and of the cameras.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder for run.mcap, the figures and report.md (default out/experiment-<name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the results as one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Corrected repetitions after the first motion (antagonist) or the first two swings
    /// (badminton), to see whether the corrections converge.
    #[arg(long, default_value_t = 1)]
    pub iterations: u32,
    /// Run under another iceoryx2 namespace than the pipeline file's (runs side by side).
    #[arg(long)]
    pub namespace: Option<String>,
}

/// What an experiment needs besides its pipeline file.
#[derive(Debug, Clone)]
pub struct Options {
    pub seed: u64,
    /// Output folder (created).
    pub out: PathBuf,
    /// Corrected repetitions, >= 1.
    pub iterations: u32,
    /// Factor on the motion's keyframe times (1 = as planned; < 1 = a shorter, faster
    /// motion for quick tests). Only the motion scales: a scaled swing meets the shuttle at
    /// another time than planned, so keep 1 for the badminton experiment.
    pub duration_scale: f64,
    /// iceoryx2 namespace instead of the pipeline file's (tests running side by side).
    pub namespace: Option<String>,
}

/// One motion of experiment 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionResult {
    pub trial: u32,
    /// Largest measured tension of a muscle while it was an antagonist, N.
    #[serde(rename = "antagonist_peak_N")]
    pub antagonist_peak_n: f64,
    /// Mean measured antagonist tension over the motion's (cycle, muscle) pairs, N.
    #[serde(rename = "antagonist_mean_N")]
    pub antagonist_mean_n: f64,
    /// Mean measured agonist tension, N.
    #[serde(rename = "agonist_mean_N")]
    pub agonist_mean_n: f64,
    /// RMS distance of the true hand (racket grip) from the planned one, m; null without
    /// world states.
    pub hand_rms_error_m: Option<f64>,
}

/// Experiment 1's result.
#[derive(Debug, Clone, Serialize)]
pub struct AntagonistSummary {
    pub motions: Vec<MotionResult>,
    pub seed: u64,
    /// The run's lockstep log hash (null when the run has none).
    pub log_hash: Value,
    /// report.md, the figures (SVG and PNG) and the recording.
    pub files: Vec<PathBuf>,
}

/// One swing of experiment 2.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwingResult {
    pub trial: u32,
    pub hit: bool,
    /// Closest approach of the cork to the face disc, m; null on a hit.
    pub miss_distance_m: Option<f64>,
    /// Hit point in the face frame [u along the long axis, v], m; null without a hit.
    pub hit_point_on_face_m: Option<[f64; 2]>,
    #[serde(rename = "antagonist_peak_N")]
    pub antagonist_peak_n: f64,
    #[serde(rename = "antagonist_mean_N")]
    pub antagonist_mean_n: f64,
    #[serde(rename = "agonist_mean_N")]
    pub agonist_mean_n: f64,
}

/// Experiment 2's result.
#[derive(Debug, Clone, Serialize)]
pub struct BadmintonSummary {
    pub swings: Vec<SwingResult>,
    pub seed: u64,
    pub log_hash: Value,
    pub files: Vec<PathBuf>,
}

pub fn run(cmd: ExperimentCommand) -> Result<()> {
    let (args, name) = match &cmd {
        ExperimentCommand::Antagonist(a) => (a, "antagonist"),
        ExperimentCommand::Badminton(a) => (a, "badminton"),
    };
    let opts = Options {
        seed: args.seed,
        out: args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("out/experiment-{name}"))),
        iterations: args.iterations,
        duration_scale: 1.0,
        namespace: args.namespace.clone(),
    };
    let (json, table, files) = match cmd {
        ExperimentCommand::Antagonist(_) => {
            let s = antagonist(&opts)?;
            (
                serde_json::to_value(&s)?,
                antagonist_table(&s.motions),
                s.files,
            )
        }
        ExperimentCommand::Badminton(_) => {
            let s = badminton(&opts)?;
            (
                serde_json::to_value(&s)?,
                badminton_table(&s.swings),
                s.files,
            )
        }
    };
    if args.json {
        println!("{json}");
    } else {
        print!("{}", table.plain());
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        println!("in {}: {}", opts.out.display(), names.join(", "));
    }
    Ok(())
}

fn check(opts: &Options) -> Result<()> {
    if opts.iterations == 0 {
        return Err(InputError(anyhow!("--iterations must be at least 1")).into());
    }
    if !(opts.duration_scale.is_finite() && opts.duration_scale > 0.0) {
        bail!(
            "duration scale {} must be a positive number",
            opts.duration_scale
        );
    }
    Ok(())
}

/// Experiment 1: runs [`ANTAGONIST_PIPELINE`] and writes figures and report into `opts.out`.
pub fn antagonist(opts: &Options) -> Result<AntagonistSummary> {
    check(opts)?;
    let run = execute(opts, Path::new(ANTAGONIST_PIPELINE), opts.iterations + 1)?;
    let mut s = analyse_antagonist(
        &run.recording,
        &run.robot,
        &run.motion,
        opts.seed,
        &opts.out,
    )?;
    s.log_hash = run.report["log_hash"].clone();
    s.files.push(run.record_path);
    Ok(s)
}

/// Experiment 2: runs [`BADMINTON_PIPELINE`] and writes figures and report into `opts.out`.
pub fn badminton(opts: &Options) -> Result<BadmintonSummary> {
    check(opts)?;
    let run = execute(opts, Path::new(BADMINTON_PIPELINE), opts.iterations + 2)?;
    let mut s = analyse_badminton(
        &run.recording,
        &run.report,
        &run.motion,
        opts.seed,
        &opts.out,
    )?;
    s.log_hash = run.report["log_hash"].clone();
    s.files.push(run.record_path);
    Ok(s)
}

/// A finished run: its report, its recording and the robot and motion it played.
struct Run {
    report: Value,
    recording: Recording,
    record_path: PathBuf,
    robot: Robot,
    motion: Motion,
}

fn execute(opts: &Options, pipeline: &Path, trials: u32) -> Result<Run> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating the output folder {}", opts.out.display()))?;
    let pipeline = if opts.duration_scale == 1.0 {
        pipeline.to_owned()
    } else {
        scaled_pipeline(pipeline, opts.duration_scale, &opts.out)?
    };
    let spec = Pipeline::load(&pipeline).map_err(|e| InputError(anyhow!(e)))?;
    let robot_path = stage_arg(&spec, "--robot")
        .with_context(|| format!("{}: no stage has a --robot argument", pipeline.display()))?;
    let motion_path = stage_arg(&spec, "--motion")
        .with_context(|| format!("{}: no stage has a --motion argument", pipeline.display()))?;
    let robot = Robot::load(&robot_path).map_err(|e| InputError(anyhow!(e)))?;
    let motion = Motion::load(&motion_path, &robot).map_err(|e| InputError(anyhow!(e)))?;
    let record_path = opts.out.join("run.mcap");
    let report = run_pipeline(
        &pipeline,
        opts.seed,
        trials,
        opts.namespace.clone(),
        &record_path,
    )?;
    if let Some(f) = report["failure"].as_str() {
        bail!("{}: the run failed: {f}", pipeline.display());
    }
    let recording = record::read(&record_path)?;
    Ok(Run {
        report,
        recording,
        record_path,
        robot,
        motion,
    })
}

/// The one place the experiments start a pipeline: `myoflow run PIPELINE --seed --trials
/// --record FILE` (frames off), returning the run's JSON report.
fn run_pipeline(
    pipeline: &Path,
    seed: u64,
    trials: u32,
    namespace: Option<String>,
    record: &Path,
) -> Result<Value> {
    run_cmd::execute(&RunArgs {
        pipeline: pipeline.to_owned(),
        duration: None,
        trials: Some(trials),
        seed: Some(seed),
        namespace,
        json: false,
        record: Some(record.to_owned()),
        record_frames: FrameRecording::Off,
        in_process: false,
    })
}

/// The value of `flag` in the converter's arguments (else in the first stage that has it).
fn stage_arg(pipeline: &Pipeline, flag: &str) -> Option<PathBuf> {
    let find = |args: &[String]| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map(PathBuf::from)
    };
    pipeline
        .stages
        .iter()
        .find(|s| s.name == "converter")
        .and_then(|s| find(&s.args))
        .or_else(|| pipeline.stages.iter().find_map(|s| find(&s.args)))
}

/// Writes `out/motion-scaled.toml` (keyframe and hit times times `scale`) and
/// `out/pipeline.toml` (the pipeline with every use of the motion file pointing at it).
fn scaled_pipeline(pipeline: &Path, scale: f64, out: &Path) -> Result<PathBuf> {
    let spec = Pipeline::load(pipeline).map_err(|e| InputError(anyhow!(e)))?;
    let motion = stage_arg(&spec, "--motion")
        .with_context(|| format!("{}: no stage has a --motion argument", pipeline.display()))?;
    let text = std::fs::read_to_string(&motion)
        .with_context(|| format!("reading the motion {}", motion.display()))?;
    let mut doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", motion.display()))?;
    let scale_value = |v: &mut toml::Value| {
        if let Some(x) = v.as_float().or_else(|| v.as_integer().map(|i| i as f64)) {
            *v = toml::Value::Float(x * scale);
        }
    };
    if let Some(h) = doc.get_mut("motion").and_then(|m| m.get_mut("hit_time_s")) {
        scale_value(h);
    }
    if let Some(kfs) = doc.get_mut("keyframe").and_then(|k| k.as_array_mut()) {
        for kf in kfs {
            if let Some(t) = kf.get_mut("t") {
                scale_value(t);
            }
        }
    }
    let scaled = out.join("motion-scaled.toml");
    std::fs::write(&scaled, toml::to_string(&doc)?)
        .with_context(|| format!("writing {}", scaled.display()))?;
    let quoted = |p: &Path| toml::Value::String(p.to_string_lossy().into_owned()).to_string();
    let ptext = std::fs::read_to_string(pipeline)
        .with_context(|| format!("reading {}", pipeline.display()))?
        .replace(&quoted(&motion), &quoted(&scaled));
    let path = out.join("pipeline.toml");
    std::fs::write(&path, ptext).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Experiment 1's numbers, figure and report from a recording of its run.
pub fn analyse_antagonist(
    rec: &Recording,
    robot: &Robot,
    motion: &Motion,
    seed: u64,
    out: &Path,
) -> Result<AntagonistSummary> {
    let trials = metrics::trials(rec)?;
    let mut kin = Kinematics::new(robot);
    let dof = robot.dof();
    let motions: Vec<MotionResult> = trials
        .iter()
        .map(|t| {
            let stats = metrics::tension_stats(t);
            let rms = metrics::hand_rms_error(
                t,
                dof,
                |time, q| motion.sample(time, q),
                |q| {
                    kin.update(robot, q);
                    kin.racket_grip(robot)
                },
            );
            MotionResult {
                trial: t.trial,
                antagonist_peak_n: stats.antagonist_peak_n,
                antagonist_mean_n: stats.antagonist_mean_n,
                agonist_mean_n: stats.agonist_mean_n,
                hand_rms_error_m: rms,
            }
        })
        .collect();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    let mut figs = Vec::new();
    if let Some(fig) = length_tension(&trials, robot) {
        files.extend(figures::write(&fig, out, "muscle_length_tension").map_err(|e| anyhow!(e))?);
        figs.push(FigureRef {
            caption: "Transition of muscle length and tension".into(),
            stem: "muscle_length_tension".into(),
        });
    }
    let trend = figures::Trend {
        trial_name: "motion",
        tensions: motions
            .iter()
            .map(|m| {
                (
                    m.trial,
                    m.antagonist_peak_n,
                    m.antagonist_mean_n,
                    m.agonist_mean_n,
                )
            })
            .collect(),
        error_name: "hand RMS error, mm",
        error: motions
            .iter()
            .filter_map(|m| Some((m.trial, m.hand_rms_error_m? * 1e3)))
            .collect(),
    };
    files.extend(figures::write(&trend, out, "per_motion").map_err(|e| anyhow!(e))?);
    figs.push(FigureRef {
        caption: "Per motion".into(),
        stem: "per_motion".into(),
    });
    let report = Report {
        title: "Experiment 1: antagonist modifier".into(),
        intro: vec![
            format!(
                "The dynamic hand motion `{}` played {} times on the fake hardware (lockstep, \
                 seed {seed}); after each motion the antagonist modifier (Eq. 1) lengthens the \
                 next motion's references of the muscles that were loaded antagonists.",
                motion.name,
                trials.len()
            ),
            "Tensions are the motor driver's measured tensions, split by the role the \
             converter gave each muscle at each cycle (antagonist = its reference lengthens). \
             Hand error: RMS over the motion of the distance between the racket grip at the \
             true joint angles and at the planned ones (kinematic model, both)."
                .into(),
        ],
        table: antagonist_table(&motions),
        figures: figs,
    };
    files.insert(0, report.write(out).map_err(|e| anyhow!(e))?);
    Ok(AntagonistSummary {
        motions,
        seed,
        log_hash: Value::Null,
        files,
    })
}

fn antagonist_table(motions: &[MotionResult]) -> Table {
    Table {
        header: [
            "motion",
            "antagonist peak N",
            "antagonist mean N",
            "agonist mean N",
            "hand RMS error mm",
        ]
        .map(String::from)
        .to_vec(),
        rows: motions
            .iter()
            .map(|m| {
                vec![
                    m.trial.to_string(),
                    num(Some(m.antagonist_peak_n), 1),
                    num(Some(m.antagonist_mean_n), 2),
                    num(Some(m.agonist_mean_n), 2),
                    num(m.hand_rms_error_m.map(|e| e * 1e3), 1),
                ]
            })
            .collect(),
    }
}

/// The first motion's most loaded antagonist and the two agonists pulling against it, over
/// the first motions (all up to three, else the first, second and last).
fn length_tension(trials: &[TrialData], robot: &Robot) -> Option<LengthTension> {
    let first = trials.first()?;
    let (ant, agonists) = metrics::featured_muscles(first, 2)?;
    let muscles: Vec<usize> = std::iter::once(ant).chain(agonists).collect();
    let base: Vec<f64> = muscles
        .iter()
        .map(|&i| {
            first
                .refs
                .iter()
                .flatten()
                .next()
                .map_or(0.0, |r| r.length_ref_m[i])
        })
        .collect();
    let shown: Vec<&TrialData> = if trials.len() <= 3 {
        trials.iter().collect()
    } else {
        vec![&trials[0], &trials[1], &trials[trials.len() - 1]]
    };
    let motions = shown
        .into_iter()
        .map(|t| {
            let mut c = MotionCurves {
                trial: t.trial,
                t_s: Vec::new(),
                ref_mm: vec![Vec::new(); muscles.len()],
                measured_mm: vec![Vec::new(); muscles.len()],
                tension_n: vec![Vec::new(); muscles.len()],
            };
            for k in (0..t.states.len()).step_by(FIGURE_STEP) {
                let (Some(s), Some(r)) = (&t.states[k], &t.refs[k]) else {
                    continue;
                };
                c.t_s.push(t.cycle_time_s(k));
                for (j, &i) in muscles.iter().enumerate() {
                    c.ref_mm[j].push((r.length_ref_m[i] - base[j]) * 1e3);
                    c.measured_mm[j].push((s.length_m[i] - base[j]) * 1e3);
                    c.tension_n[j].push(s.tension_n[i]);
                }
            }
            c
        })
        .collect();
    let name = |i: usize| {
        robot
            .muscles
            .get(i)
            .map_or_else(|| format!("muscle {i}"), |m| m.name.clone())
    };
    Some(LengthTension {
        muscles: muscles
            .iter()
            .enumerate()
            .map(|(j, &i)| FeaturedMuscle {
                name: name(i),
                role: if j == 0 { "antagonist" } else { "agonist" },
            })
            .collect(),
        motions,
    })
}

/// The fake hardware's outcome of `trial` in a run report (`trials` array).
fn outcome(report: &Value, trial: u32) -> Option<&Value> {
    report["trials"]
        .as_array()?
        .iter()
        .find(|o| o["trial"].as_u64() == Some(u64::from(trial)))
}

/// Experiment 2's numbers, figures and report from a recording of its run and its report
/// (hit, miss distance and hit point come from the fake hardware's trial outcomes).
pub fn analyse_badminton(
    rec: &Recording,
    run_report: &Value,
    motion: &Motion,
    seed: u64,
    out: &Path,
) -> Result<BadmintonSummary> {
    let trials = metrics::trials(rec)?;
    let swings: Vec<SwingResult> = trials
        .iter()
        .map(|t| {
            let stats = metrics::tension_stats(t);
            let o = outcome(run_report, t.trial);
            let hit_point = o.and_then(|o| {
                let uv = o["hit_point_on_face_m"].as_array()?;
                Some([uv.first()?.as_f64()?, uv.get(1)?.as_f64()?])
            });
            SwingResult {
                trial: t.trial,
                hit: o.and_then(|o| o["hit"].as_bool()).unwrap_or(false),
                miss_distance_m: o.and_then(|o| o["miss_distance_m"].as_f64()),
                hit_point_on_face_m: hit_point,
                antagonist_peak_n: stats.antagonist_peak_n,
                antagonist_mean_n: stats.antagonist_mean_n,
                agonist_mean_n: stats.agonist_mean_n,
            }
        })
        .collect();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let label = |t: &TrialData| {
        let hit = swings.iter().any(|s| s.trial == t.trial && s.hit);
        format!("swing {} ({})", t.trial, if hit { "hit" } else { "miss" })
    };
    let (from, to) = match motion.hit_time_s {
        Some(h) => (h - HIT_WINDOW_S.0, h + HIT_WINDOW_S.1),
        None => (f64::NEG_INFINITY, f64::INFINITY),
    };
    let paths = Trajectories {
        swings: trials
            .iter()
            .map(|t| {
                let inside = |ns: u64| (from..=to).contains(&t.time_s(ns));
                let world: Vec<_> = t
                    .world
                    .iter()
                    .filter(|w| inside(w.header.publish_ns))
                    .step_by(FIGURE_STEP)
                    .collect();
                let seen = t.targets.iter().filter(|v| inside(v.capture_ns));
                SwingPaths {
                    label: label(t),
                    truth_racket: world.iter().map(|w| w.racket_face_m).collect(),
                    truth_shuttle: world.iter().map(|w| w.shuttle_m).collect(),
                    vision_racket: seen
                        .clone()
                        .filter(|v| v.racket.valid != 0)
                        .map(|v| v.racket.position_m)
                        .collect(),
                    vision_shuttle: seen
                        .filter(|v| v.shuttle.valid != 0)
                        .map(|v| v.shuttle.position_m)
                        .collect(),
                    racket_at_hit: motion.hit_time_s.and_then(|h| {
                        t.world
                            .iter()
                            .min_by(|a, b| {
                                let d = |w: &&myoflow_schema::WorldState| {
                                    (t.time_s(w.header.publish_ns) - h).abs()
                                };
                                d(a).total_cmp(&d(b))
                            })
                            .map(|w| w.racket_face_m)
                    }),
                }
            })
            .collect(),
    };
    let tensions = SwingTensions {
        swings: trials
            .iter()
            .map(|t| SwingTension {
                label: label(t),
                series: metrics::role_tension_series(t)
                    .into_iter()
                    .step_by(FIGURE_STEP)
                    .collect(),
            })
            .collect(),
    };
    let trend = figures::Trend {
        trial_name: "swing",
        tensions: swings
            .iter()
            .map(|s| {
                (
                    s.trial,
                    s.antagonist_peak_n,
                    s.antagonist_mean_n,
                    s.agonist_mean_n,
                )
            })
            .collect(),
        error_name: "miss distance, mm (0: hit)",
        error: swings
            .iter()
            .filter_map(|s| {
                let d = if s.hit { Some(0.0) } else { s.miss_distance_m };
                Some((s.trial, d? * 1e3))
            })
            .collect(),
    };
    let mut files = Vec::new();
    files.extend(figures::write(&paths, out, "swing_trajectories").map_err(|e| anyhow!(e))?);
    files.extend(figures::write(&tensions, out, "swing_tensions").map_err(|e| anyhow!(e))?);
    files.extend(figures::write(&trend, out, "per_swing").map_err(|e| anyhow!(e))?);
    let report = Report {
        title: "Experiment 2: agonist and antagonist modifiers (badminton)".into(),
        intro: vec![
            format!(
                "The forehand swing `{}`, planned on the kinematic model alone, played {} times \
                 on the fake hardware (lockstep, seed {seed}); swing 1 as planned. After each \
                 swing the modifier computes the next one's corrections: the agonist \
                 correction (Eqs. 3-5) from what vision saw of the racket and the shuttle, the \
                 antagonist correction (Eq. 1) from the measured tensions.",
                motion.name,
                trials.len()
            ),
            "Hit, miss distance (closest approach of the cork to the face disc) and hit point \
             on the face ([u along the head's long axis, v], m from the face centre) are the \
             fake hardware's ground truth; tensions are the motor driver's measurements, \
             split by the converter's roles."
                .into(),
        ],
        table: badminton_table(&swings),
        figures: vec![
            FigureRef {
                caption: "Racket face and shuttle trajectories".into(),
                stem: "swing_trajectories".into(),
            },
            FigureRef {
                caption: "Tensions per swing".into(),
                stem: "swing_tensions".into(),
            },
            FigureRef {
                caption: "Per swing".into(),
                stem: "per_swing".into(),
            },
        ],
    };
    files.insert(0, report.write(out).map_err(|e| anyhow!(e))?);
    Ok(BadmintonSummary {
        swings,
        seed,
        log_hash: Value::Null,
        files,
    })
}

fn badminton_table(swings: &[SwingResult]) -> Table {
    Table {
        header: [
            "swing",
            "hit",
            "miss distance mm",
            "hit point u,v mm",
            "antagonist peak N",
            "antagonist mean N",
            "agonist mean N",
        ]
        .map(String::from)
        .to_vec(),
        rows: swings
            .iter()
            .map(|s| {
                vec![
                    s.trial.to_string(),
                    if s.hit { "yes" } else { "no" }.to_owned(),
                    num(s.miss_distance_m.map(|d| d * 1e3), 1),
                    s.hit_point_on_face_m.map_or_else(
                        || "-".to_owned(),
                        |[u, v]| format!("{:.1},{:.1}", u * 1e3, v * 1e3),
                    ),
                    num(Some(s.antagonist_peak_n), 1),
                    num(Some(s.antagonist_mean_n), 2),
                    num(Some(s.agonist_mean_n), 2),
                ]
            })
            .collect(),
    }
}
