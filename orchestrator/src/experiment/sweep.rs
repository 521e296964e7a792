//! `myoflow experiment sweep`: both experiments on each robot of a range of identities, to
//! see whether the modifiers correct any robot rather than only the shipped one.
//!
//! Every identity is one robot: the fake plant's tendon-path errors drawn with that seed
//! from the same distribution as the shipped robot's. Each experiment runs as its own
//! `myoflow experiment <which> --identity N --json` child (lockstep, its own iceoryx2
//! namespace and folder), as many at once as the machine has cores (`--jobs`); the sweep
//! reads their JSON, prints a row per identity and the success rates, and writes report.md
//! with a figure of the outcome against the planned swing's miss and the model error.
//! The recordings (~30 MB a run) are deleted once read unless `--keep-recordings`.

use super::figures::{SweepOutcomes, SweepPoint};
use super::need;
use super::report::{Report, Table, num};
use super::{Output, StageOverride};
use crate::InputError;
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use myoflow_fakehw::plant::{PlantConfig, TrueRobot};
use myoflow_model::laws::InternalForceLaw;
use myoflow_model::{Motion, Robot};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Experiment 1 is met when the second motion's antagonist peak is at most this fraction
/// of the first's (the paper: about half).
pub const PEAK_RATIO_MET: f64 = 0.5;
/// ... and its hand error at most this fraction above the first's (+10 %).
pub const HAND_ERROR_RATIO_MET: f64 = 1.1;
/// Experiment 2's antagonist correction counts when swing 3's antagonist mean is at least
/// this much below swing 2's (30 %).
pub const SWING3_MEAN_DROP: f64 = 0.3;

#[derive(Args)]
pub struct SweepArgs {
    /// Robots to run: `A-B` (inclusive), or a comma-separated list of identities and ranges.
    #[arg(long)]
    pub identities: String,
    /// Corrected repetitions per experiment (as `experiment --iterations`).
    #[arg(long, default_value_t = 1)]
    pub iterations: u32,
    /// Noise seed for every run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Which experiments to run (comma-separated; default both): a switch that acts on one
    /// experiment only is measured without running the other.
    #[arg(long, value_delimiter = ',', default_values_t = [String::from("badminton"), String::from("antagonist")])]
    pub experiments: Vec<String>,
    /// Experiments run at once (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// A stage argument for every run, `STAGE:FLAG=VALUE` (STAGE without the `myoflow-`
    /// prefix), e.g. `modifier:--antagonist-slack-shortening=false`: to measure a switch.
    #[arg(long = "stage-arg")]
    pub stage_args: Vec<String>,
    /// Folder for report.md, the figure and each run's folder (default out/experiment-sweep).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep each run's run.mcap.
    #[arg(long)]
    pub keep_recordings: bool,
    /// Print the results as one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One robot's outcome in both experiments. Ratios are motion 2 over motion 1 (experiment
/// 1); `None` where a run failed or lacked the trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentityResult {
    pub identity: u64,
    /// Swing 1, planned on the model alone, missed.
    pub planned_miss: bool,
    /// Swing 1's miss distance, m (0 on a hit).
    pub planned_miss_m: Option<f64>,
    /// A swing among the first three hit.
    pub hit_by_swing_3: bool,
    /// The first swing that hit (1-based); null if none did.
    pub first_hit_swing: Option<u32>,
    /// Swing 3's antagonist mean over swing 2's, dimensionless.
    pub swing3_antagonist_mean_ratio: Option<f64>,
    /// Experiment 2 as in the paper: miss, hit, hit, and swing 3's antagonist mean at least
    /// 30 % below swing 2's.
    pub experiment2_met: bool,
    /// Experiment 1's peak <= x0.5, agonist mean lower, hand error <= +10 %.
    pub experiment1_met: bool,
    /// Experiment 1's first motion's antagonist peak, N.
    #[serde(rename = "antagonist_peak_N")]
    pub antagonist_peak_n: Option<f64>,
    /// That peak is at least twice the ideal robot's after its modifier (the floor, see
    /// [`IdealReference`]): only then can a modifier that leaves the motion's own torque
    /// halve it. Null without the ideal robot's run.
    pub experiment1_halvable: Option<bool>,
    /// Motion 2's antagonist peak above the floor over motion 1's, dimensionless: how much
    /// of the internal force the model error added the modifier left (not the issue's
    /// criterion; what explains it). Null without the floor or when motion 1 is at it.
    pub experiment1_excess_ratio: Option<f64>,
    /// What motion 1 needed of an antagonist at most on this robot over motion 1's peak,
    /// dimensionless (experiment 1's `antagonist_need_peak_N`, the load spread as the law
    /// spreads it): above 0.5, the law cannot halve the peak of motion 1 as it went (the
    /// floor under any law is [`Self::experiment1_need1_floor_ratio`]).
    pub experiment1_need1_ratio: Option<f64>,
    /// The same of motion 2 over motion 1's peak: above 0.5, motion 2 as it went could not
    /// meet the peak criterion with the load spread as the law spreads it. Above the motion-1 ratio, the correction moved the arm into
    /// a motion that needs more (the model's torque-free correction is not torque-free on
    /// the robot).
    pub experiment1_need2_ratio: Option<f64>,
    /// The floor under motion 1 as it went (experiment 1's `antagonist_floor_peak_N`, the
    /// least largest antagonist tension any spread of its torque allows) over motion 1's
    /// peak: above 0.5, no modifier that leaves motion 1 as it went can halve the peak,
    /// whatever law spreads the load. The need ratio above spreads it as the law does.
    pub experiment1_need1_floor_ratio: Option<f64>,
    /// The same floor under motion 2 as it went, over motion 1's peak.
    pub experiment1_need2_floor_ratio: Option<f64>,
    /// What the reach needs of an antagonist at most along its plan on this robot's own
    /// tendon paths ([`need::plan_antagonist_need_peak`]) over motion 1's peak,
    /// dimensionless: above 0.5, the law could not halve the peak even with the arm back
    /// on its plan (the floor under any law is [`Self::experiment1_plan_floor_ratio`]).
    pub experiment1_plan_need_ratio: Option<f64>,
    /// The least largest antagonist tension the reach's plan allows on this robot
    /// ([`need::plan_antagonist_floor_peak`], a linear program per cycle) over motion 1's
    /// peak, dimensionless: the floor itself, whatever law spreads the load. Above 0.5, no
    /// modifier whose corrected motion keeps to the plan can halve the peak. The
    /// least-squares ratio above is the load as the internal-force law spreads it, and can
    /// be above 0.5 where this is not.
    pub experiment1_plan_floor_ratio: Option<f64>,
    /// The muscle of motion 2's antagonist peak (experiment 1's `antagonist_peak_muscle`):
    /// where the corrected motion's load ended up. On the robots that fall short it is
    /// mostly one muscle at one phase of the motion (report.md counts them).
    pub experiment1_peak2_muscle: Option<String>,
    /// When in motion 2 that peak was, s from the motion's start.
    pub experiment1_peak2_s: Option<f64>,
    pub antagonist_peak_ratio: Option<f64>,
    pub antagonist_mean_ratio: Option<f64>,
    pub agonist_mean_ratio: Option<f64>,
    pub hand_error_ratio: Option<f64>,
    /// RMS over the muscles of the true minus the model's tendon length at the forehand's
    /// planned hit pose, m: the size of this robot's model error.
    pub model_error_rms_m: Option<f64>,
    /// Why a run gave no result, if one did not.
    pub error: Option<String>,
}

/// Success rates over the identities.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rates {
    pub identities: usize,
    /// Robots whose planned swing missed.
    pub planned_misses: usize,
    /// Of those, the fraction that hit by swing 3, 0..=1.
    pub hit_by_swing_3: Option<f64>,
    /// Of those, the fraction that hit by swing 5 (needs `--iterations` >= 3).
    pub hit_by_swing_5: Option<f64>,
    /// Of those, the fraction with experiment 2's paper outcome.
    pub experiment2_met: Option<f64>,
    /// Of all robots, the fraction meeting experiment 1.
    pub experiment1_met: Option<f64>,
    /// Of all robots, the fraction whose experiment 1 peak could be halved at all
    /// ([`IdentityResult::experiment1_halvable`]).
    pub experiment1_halvable: Option<f64>,
    /// Of all robots, the fraction whose peak above the floor was at least halved
    /// ([`IdentityResult::experiment1_excess_ratio`] <= 0.5).
    pub experiment1_excess_halved: Option<f64>,
    /// Of all robots, the fraction whose motion 1 needed at most half of its peak
    /// ([`IdentityResult::experiment1_need1_ratio`] <= 0.5).
    pub experiment1_need1_halvable: Option<f64>,
    /// Of all robots, the fraction whose motion 2 needed at most half of motion 1's peak
    /// ([`IdentityResult::experiment1_need2_ratio`] <= 0.5).
    pub experiment1_need2_halvable: Option<f64>,
    /// Of all robots, the fraction whose plan needed at most half of motion 1's peak
    /// ([`IdentityResult::experiment1_plan_need_ratio`] <= 0.5).
    pub experiment1_plan_need_halvable: Option<f64>,
    /// Of all robots, the fraction whose plan's floor is at most half of motion 1's peak
    /// ([`IdentityResult::experiment1_plan_floor_ratio`] <= 0.5): the most robots a
    /// modifier that keeps the arm on its plan can meet experiment 1's peak criterion on.
    pub experiment1_plan_floor_halvable: Option<f64>,
    /// Of all robots, the fraction whose floor under motion 1 as it went is at most half
    /// its peak ([`IdentityResult::experiment1_need1_floor_ratio`] <= 0.5): the most robots a
    /// modifier that leaves motion 1 as it went can meet the peak criterion on.
    pub experiment1_need1_floor_halvable: Option<f64>,
}

/// What the reach's plan needs of the antagonists on one robot, N.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanNeed {
    /// The largest antagonist tension with the load spread as the internal-force law
    /// spreads it ([`need::plan_antagonist_need_peak`]).
    pub least_squares_n: Option<f64>,
    /// The least largest antagonist tension any spread allows
    /// ([`need::plan_antagonist_floor_peak`]).
    pub floor_n: Option<f64>,
}

/// Experiment 1 on the ideal robot (no path error), run once per sweep beside the others.
///
/// Why: Eq. (1) removes the internal force the model error causes, not the tension the
/// motion itself needs (braking, holding the bent forearm up). On the ideal robot all of
/// the antagonists' load after the modifier is the motion's own, so its corrected peak is
/// the floor: a robot whose first motion peaks below twice that floor cannot have its peak
/// halved by any modifier that leaves the motion as planned.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdealReference {
    /// Each motion's antagonist peak, N (motion 1 uncorrected).
    #[serde(rename = "antagonist_peak_N")]
    pub antagonist_peak_n: Vec<Option<f64>>,
    /// Motion 2's peak: the floor, N.
    #[serde(rename = "floor_N")]
    pub floor_n: Option<f64>,
    /// Why the run gave no result, if it did not.
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepSummary {
    pub identities: Vec<IdentityResult>,
    pub rates: Rates,
    /// Experiment 1 on the ideal robot; null when experiment 1 was not run.
    pub ideal_robot: Option<IdealReference>,
    pub seed: u64,
    pub iterations: u32,
    /// The stage arguments every run had on top of the pipeline files'.
    pub stage_args: Vec<String>,
    pub files: Vec<PathBuf>,
}

/// `A-B`, `N` or a comma-separated list of both, in the order given, duplicates dropped.
pub fn parse_identities(text: &str) -> Result<Vec<u64>, String> {
    let mut out: Vec<u64> = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let num = |s: &str| {
            s.trim()
                .parse::<u64>()
                .map_err(|e| format!("--identities: '{s}' in '{text}': {e}"))
        };
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (num(a)?, num(b)?),
            None => (num(part)?, num(part)?),
        };
        if a > b {
            return Err(format!("--identities: range '{part}' runs backwards"));
        }
        if b - a >= 10_000 {
            return Err(format!("--identities: range '{part}' is too long"));
        }
        for i in a..=b {
            if !out.contains(&i) {
                out.push(i);
            }
        }
    }
    if out.is_empty() {
        return Err(format!("--identities: '{text}' names no identity"));
    }
    Ok(out)
}

/// `STAGE:FLAG=VALUE` as an override of stage binary `myoflow-STAGE`.
pub fn parse_stage_arg(text: &str) -> Result<StageOverride, String> {
    let bad = || format!("--stage-arg '{text}': expected STAGE:FLAG=VALUE");
    let (stage, rest) = text.split_once(':').ok_or_else(bad)?;
    let (flag, value) = rest.split_once('=').ok_or_else(bad)?;
    if stage.is_empty() || !flag.starts_with("--") {
        return Err(bad());
    }
    Ok(StageOverride {
        binary: format!("myoflow-{}", stage.trim_start_matches("myoflow-")),
        flag: flag.into(),
        value: value.into(),
    })
}

/// A child run's JSON, or why there is none.
type RunResult = Result<Value, String>;

const EXPERIMENTS: [&str; 2] = ["badminton", "antagonist"];

/// What the shipped pipelines do that the paper does not, each with the stage argument that
/// turns it off (`--stage-arg modifier:FLAG=VALUE` on a sweep); the README gives what a
/// sweep measured with each off.
const DEPARTURES: &str = "Departures from the paper, each with its switch (the README has the \
     effect a sweep measured with it off): (0) the internal-force law, Eq. 1 on every muscle \
     towards the least tensions (antagonists weighted 10 times) that apply the joint torque \
     the measured ones applied, a slack muscle shortened by its slack where those load it \
     (`--antagonist-internal-force false`: the role-gated Eq. 1 with items 1 and 7; \
     measured on robots 1-100, experiment 1 met on 77 with it and 34 without; the slack \
     shortening alone off, `--antagonist-slack-shortening false`, 27 before the role edges), its edges held by \
     role, an agonist phase's shortening kept out of the antagonist cycles beside it before \
     the moving average (`--antagonist-role-edges false`: 69), and the torque the smoothed \
     corrections still apply in the model balanced per cycle by loosening the engaged muscles, \
     twice, the second pass on what the first left (`--antagonist-torque-neutral false`: 72 \
     instead of 77; `--antagonist-torque-neutral-passes 1`: 74); with the \
     role-gated law, (1) the pose hold, the loaded agonists lengthened \
     with Eq. 1's antagonists so the model's joint torques stay (`--antagonist-pose-hold \
     false`: Eq. 1 alone); (2) the held edges, each antagonist phase's corrections held W/2 \
     cycles past its ends before the moving average (`--antagonist-hold-edges false`); (3) \
     the agonist joint set shoulder flexion plus elbow (`--agonist-joints elbow_flexion`: the \
     paper's elbow-only J#); (4) the agonist modifier learning after swing 1, every swing \
     refining the correction (`--agonist-until-trial 1`: the paper's single correction); (5) \
     the racket at the hit taken as the model's racket plus its model error fitted to every \
     frame that saw the marker (`--agonist-racket bracket`: the two frames around the hit); \
     (6) the joint state theta_hat of Eq. 5 estimated by Gauss-Newton on the model from the \
     measured muscle lengths (the converter; no switch); (7) Eq. 1's threshold raised per \
     muscle and cycle to the tension the planned motion needs (inverse dynamics on the model \
     spread over the muscles as the least tensions above offset), so only the tension above \
     it is loosened (`--antagonist-need-threshold false`: the paper's fixed 1 kgf; measured \
     on robots 1-100, experiment 1 met on 34 with it and 23 without, the hand error within \
     +10 % on 89 and 67, the peak halved on 41 and 43); (8) Eq. 4's Jacobian at the pose of \
     the racket's closest approach instead of the planned hit pose \
     (`--agonist-jacobian-at-closest false`; measured on robots 1-100 with `--iterations 3`, \
     with the helper joint of item 9, 29 of 30 planned misses hit by swing 3 and 30 by \
     swing 5 either way; with two free joints 29 and 28 by swing 3); (9) shoulder abduction \
     as a helper agonist joint at a cost of 0.3 m/rad, moving only for the part of the miss \
     the two free joints cannot reach \
     (`--agonist-joints shoulder_flexion,elbow_flexion`: no helper; measured on robots \
     1-100 with `--iterations 3`, 29 of 30 planned misses hit by swing 3 either way, 30 by \
     swing 5 with it and 29 without). Experiment 2's antagonist modifier \
     learns from swing 2 on as in the paper (`--antagonist-from-trial 2` in its pipeline).";

pub fn run(args: &SweepArgs) -> Result<()> {
    let summary = sweep(args)?;
    if args.json {
        println!("{}", serde_json::to_value(&summary)?);
    } else {
        print!("{}", table(&summary.identities).plain());
        println!("{}", rates_line(&summary.rates));
        if let Some(dir) = summary.files.first().and_then(|f| f.parent()) {
            println!("in {}: report.md, sweep_outcomes.svg/png", dir.display());
        }
    }
    Ok(())
}

/// Runs the sweep and writes its report; the summary is what `--json` prints.
pub fn sweep(args: &SweepArgs) -> Result<SweepSummary> {
    let ids = parse_identities(&args.identities).map_err(|e| InputError(anyhow!(e)))?;
    if args.iterations == 0 {
        return Err(InputError(anyhow!("--iterations must be at least 1")).into());
    }
    for a in &args.stage_args {
        parse_stage_arg(a).map_err(|e| InputError(anyhow!(e)))?;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/experiment-sweep"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let exe = std::env::current_exe().context("finding the myoflow binary")?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    for e in &args.experiments {
        if !EXPERIMENTS.contains(&e.as_str()) {
            return Err(InputError(anyhow!(
                "--experiments: '{e}' is not one of {}",
                EXPERIMENTS.join(", ")
            ))
            .into());
        }
    }
    let chosen: Vec<&str> = EXPERIMENTS
        .into_iter()
        .filter(|e| args.experiments.iter().any(|a| a == e))
        .collect();
    // The ideal robot's experiment 1 first (None = the ideal robot): the floor that every
    // robot's row is judged against.
    let tasks: Vec<(Option<u64>, &str)> = chosen
        .iter()
        .filter(|&&w| w == "antagonist")
        .map(|&w| (None, w))
        .chain(
            ids.iter()
                .flat_map(|&i| chosen.iter().map(move |&w| (Some(i), w))),
        )
        .collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<BTreeMap<(Option<u64>, &str), RunResult>> = Mutex::new(BTreeMap::new());
    let started = Instant::now();
    let tag = std::process::id();
    std::thread::scope(|s| {
        for _ in 0..jobs.min(tasks.len()) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(identity, which)) = tasks.get(k) else {
                        break;
                    };
                    let robot = identity
                        .map_or_else(|| "ideal-robot".to_owned(), |i| format!("identity-{i}"));
                    let dir = out.join(&robot).join(which);
                    let t0 = Instant::now();
                    let r = run_one(&exe, args, identity, which, &dir, tag);
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    eprintln!(
                        "sweep [{n}/{}] {} {which}: {} ({:.1} s; {:.0} s in)",
                        tasks.len(),
                        robot.replace('-', " "),
                        match &r {
                            Ok(v) => brief(which, v),
                            Err(e) => format!("failed: {e}"),
                        },
                        t0.elapsed().as_secs_f64(),
                        started.elapsed().as_secs_f64()
                    );
                    if let Ok(mut m) = results.lock() {
                        m.insert((identity, which), r);
                    }
                }
            });
        }
    });
    let results = results
        .into_inner()
        .map_err(|_| anyhow!("a sweep worker panicked"))?;
    let robot = Robot::load("config/robots/kengoro-right-arm.toml").ok();
    let forehand = robot
        .as_ref()
        .and_then(|r| Motion::load("config/motions/forehand.toml", r).ok());
    let reach = robot
        .as_ref()
        .and_then(|r| Motion::load("config/motions/reach.toml", r).ok())
        .filter(|_| chosen.contains(&"antagonist"));
    let ideal = chosen
        .contains(&"antagonist")
        .then(|| ideal_reference(results.get(&(None, "antagonist"))));
    let floor_n = ideal.as_ref().and_then(|r| r.floor_n);
    let rows: Vec<IdentityResult> = ids
        .iter()
        .map(|&i| {
            // An experiment the sweep did not run is an empty result, not a failure.
            let get = |w: &str| match results.get(&(Some(i), w)) {
                Some(r) => r.clone(),
                None if !chosen.contains(&w) => Ok(Value::Null),
                None => Err(format!("{w} not run")),
            };
            // The robot that played: built once per identity for both analyses.
            let truth = robot.as_ref().and_then(|r| {
                let config = PlantConfig::default().with_identity(i);
                Some((r, TrueRobot::from_config(r, &config.errors).ok()?))
            });
            let size = truth
                .as_ref()
                .zip(forehand.as_ref())
                .and_then(|((r, t), m)| model_error_rms_m(r, t, m));
            let plan_need = truth
                .as_ref()
                .zip(reach.as_ref())
                .map(|((r, t), m)| plan_need(r, t, m))
                .unwrap_or_default();
            result(
                i,
                get("badminton"),
                get("antagonist"),
                size,
                floor_n,
                plan_need,
            )
        })
        .collect();
    let mut rates = rates(&rows, &chosen);
    if args.iterations + 2 < 5 {
        // Fewer than five swings: "by swing 5" would only repeat "by swing 3".
        rates.hit_by_swing_5 = None;
    }
    let files = write_report(&out, &rows, &rates, ideal.as_ref(), args)?;
    Ok(SweepSummary {
        identities: rows,
        rates,
        ideal_robot: ideal,
        seed: args.seed,
        iterations: args.iterations,
        stage_args: args.stage_args.clone(),
        files,
    })
}

/// One experiment on one robot (`None`: the ideal robot), as a child `myoflow experiment`
/// in its own namespace.
fn run_one(
    exe: &Path,
    args: &SweepArgs,
    identity: Option<u64>,
    which: &str,
    dir: &Path,
    tag: u32,
) -> Result<Value, String> {
    let mut cmd = Command::new(exe);
    cmd.args(["experiment", which, "--json"]);
    let robot = match identity {
        Some(i) => {
            cmd.args(["--identity", &i.to_string()]);
            i.to_string()
        }
        None => {
            cmd.arg("--ideal-robot");
            "ideal".to_owned()
        }
    };
    cmd.args(["--seed", &args.seed.to_string()])
        .args(["--iterations", &args.iterations.to_string()])
        .args(["--namespace", &format!("sweep-{tag}-{robot}-{which}")])
        .arg("--out")
        .arg(dir);
    for a in &args.stage_args {
        cmd.args(["--stage-arg", a]);
    }
    let output = cmd
        .output()
        .map_err(|e| format!("starting {}: {e}", exe.display()))?;
    if !args.keep_recordings {
        let _ = std::fs::remove_file(dir.join("run.mcap"));
    }
    // The stages' log (the modifier's per-trial lines) beside the run's report.
    let _ = std::fs::write(dir.join("stderr.log"), &output.stderr);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if !output.status.success() {
        let last = stderr.lines().rev().find(|l| !l.trim().is_empty());
        return Err(format!(
            "exit {}: {}",
            output.status,
            last.unwrap_or("no message")
        ));
    }
    serde_json::from_slice(&output.stdout).map_err(|e| format!("its output is not JSON: {e}"))
}

/// A run in a few words, for the progress line.
fn brief(which: &str, v: &Value) -> String {
    if which == "badminton" {
        swings(v)
            .iter()
            .map(|s| match s {
                Swing { hit: true, .. } => "hit".to_owned(),
                Swing { miss_m, .. } => format!("miss {}", num(miss_m.map(|m| m * 1e3), 0)),
            })
            .collect::<Vec<_>>()
            .join(", ")
    } else {
        let m = motions(v);
        match (m.first(), m.get(1)) {
            (Some(a), Some(b)) => format!(
                "antagonist peak x{}, mean x{}",
                num(ratio(b.peak, a.peak), 2),
                num(ratio(b.mean, a.mean), 2)
            ),
            _ => "no motions".into(),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Swing {
    hit: bool,
    miss_m: Option<f64>,
    antagonist_mean_n: Option<f64>,
}

#[derive(Debug, Clone)]
struct MotionNumbers {
    peak: Option<f64>,
    peak_muscle: Option<String>,
    peak_s: Option<f64>,
    mean: Option<f64>,
    agonist: Option<f64>,
    hand: Option<f64>,
    need: Option<f64>,
    floor: Option<f64>,
}

fn swings(v: &Value) -> Vec<Swing> {
    v["swings"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|s| Swing {
                    hit: s["hit"].as_bool().unwrap_or(false),
                    miss_m: s["miss_distance_m"].as_f64(),
                    antagonist_mean_n: s["antagonist_mean_N"].as_f64(),
                })
                .collect()
        })
        .unwrap_or_default()
}

fn motions(v: &Value) -> Vec<MotionNumbers> {
    v["motions"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|m| MotionNumbers {
                    peak: m["antagonist_peak_N"].as_f64(),
                    peak_muscle: m["antagonist_peak_muscle"].as_str().map(String::from),
                    peak_s: m["antagonist_peak_s"].as_f64(),
                    mean: m["antagonist_mean_N"].as_f64(),
                    agonist: m["agonist_mean_N"].as_f64(),
                    hand: m["hand_rms_error_m"].as_f64(),
                    need: m["antagonist_need_peak_N"].as_f64(),
                    floor: m["antagonist_floor_peak_N"].as_f64(),
                })
                .collect()
        })
        .unwrap_or_default()
}

fn ratio(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    let (a, b) = (a?, b?);
    (b > 0.0 && a.is_finite()).then(|| a / b)
}

/// The ideal robot's experiment 1 from its run's JSON (`None`: not run).
fn ideal_reference(run: Option<&RunResult>) -> IdealReference {
    match run {
        Some(Ok(v)) => {
            let peaks: Vec<Option<f64>> = motions(v).iter().map(|m| m.peak).collect();
            IdealReference {
                floor_n: peaks.get(1).copied().flatten(),
                antagonist_peak_n: peaks,
                error: None,
            }
        }
        other => IdealReference {
            antagonist_peak_n: Vec::new(),
            floor_n: None,
            error: Some(match other {
                Some(Err(e)) => e.clone(),
                _ => "not run".into(),
            }),
        },
    }
}

/// The row of one identity from its two runs' JSON; `floor_n` is the ideal robot's
/// corrected antagonist peak, N ([`IdealReference::floor_n`]).
fn result(
    identity: u64,
    badminton: Result<Value, String>,
    antagonist: Result<Value, String>,
    model_error_rms_m: Option<f64>,
    floor_n: Option<f64>,
    plan: PlanNeed,
) -> IdentityResult {
    let mut errors = Vec::new();
    let sw = match &badminton {
        Ok(v) => swings(v),
        Err(e) => {
            errors.push(format!("badminton: {e}"));
            Vec::new()
        }
    };
    let mo = match &antagonist {
        Ok(v) => motions(v),
        Err(e) => {
            errors.push(format!("antagonist: {e}"));
            Vec::new()
        }
    };
    let first = sw.first();
    let first_hit_swing = sw.iter().position(|s| s.hit).map(|k| k as u32 + 1);
    let swing3_antagonist_mean_ratio = sw
        .get(2)
        .zip(sw.get(1))
        .and_then(|(c, b)| ratio(c.antagonist_mean_n, b.antagonist_mean_n));
    let experiment2_met = sw.len() >= 3
        && !sw[0].hit
        && sw[1].hit
        && sw[2].hit
        && swing3_antagonist_mean_ratio.is_some_and(|r| r <= 1.0 - SWING3_MEAN_DROP);
    let (m1, m2) = (mo.first(), mo.get(1));
    let r = |f: fn(&MotionNumbers) -> Option<f64>| ratio(m2.and_then(f), m1.and_then(f));
    let antagonist_peak_ratio = r(|m| m.peak);
    let antagonist_mean_ratio = r(|m| m.mean);
    let agonist_mean_ratio = r(|m| m.agonist);
    let hand_error_ratio = r(|m| m.hand);
    let experiment1_met = antagonist_peak_ratio.is_some_and(|x| x <= PEAK_RATIO_MET)
        && agonist_mean_ratio.is_some_and(|x| x < 1.0)
        && hand_error_ratio.is_some_and(|x| x <= HAND_ERROR_RATIO_MET);
    let antagonist_peak_n = m1.and_then(|m| m.peak);
    let experiment1_halvable = antagonist_peak_n
        .zip(floor_n)
        .map(|(p, floor)| p * PEAK_RATIO_MET >= floor);
    let experiment1_excess_ratio = antagonist_peak_n
        .zip(m2.and_then(|m| m.peak))
        .zip(floor_n)
        .and_then(|((p1, p2), floor)| ratio(Some(p2 - floor), Some(p1 - floor)));
    let experiment1_need1_ratio = ratio(m1.and_then(|m| m.need), antagonist_peak_n);
    let experiment1_need2_ratio = ratio(m2.and_then(|m| m.need), antagonist_peak_n);
    let experiment1_need1_floor_ratio = ratio(m1.and_then(|m| m.floor), antagonist_peak_n);
    let experiment1_need2_floor_ratio = ratio(m2.and_then(|m| m.floor), antagonist_peak_n);
    let experiment1_plan_need_ratio = ratio(plan.least_squares_n, antagonist_peak_n);
    let experiment1_plan_floor_ratio = ratio(plan.floor_n, antagonist_peak_n);
    IdentityResult {
        identity,
        planned_miss: first.is_some_and(|s| !s.hit),
        planned_miss_m: first.and_then(|s| if s.hit { Some(0.0) } else { s.miss_m }),
        hit_by_swing_3: first_hit_swing.is_some_and(|k| k <= 3),
        first_hit_swing,
        swing3_antagonist_mean_ratio,
        experiment2_met,
        experiment1_met,
        antagonist_peak_n,
        experiment1_halvable,
        experiment1_excess_ratio,
        experiment1_need1_ratio,
        experiment1_need2_ratio,
        experiment1_need1_floor_ratio,
        experiment1_need2_floor_ratio,
        experiment1_plan_need_ratio,
        experiment1_plan_floor_ratio,
        experiment1_peak2_muscle: m2.and_then(|m| m.peak_muscle.clone()),
        experiment1_peak2_s: m2.and_then(|m| m.peak_s),
        antagonist_peak_ratio,
        antagonist_mean_ratio,
        agonist_mean_ratio,
        hand_error_ratio,
        model_error_rms_m,
        error: (!errors.is_empty()).then(|| errors.join("; ")),
    }
}

/// The size of a robot's model error (`truth`, drawn from the model `robot`): RMS over the
/// muscles of the true minus the model's length at the forehand's planned hit pose, m.
fn model_error_rms_m(robot: &Robot, truth: &TrueRobot, forehand: &Motion) -> Option<f64> {
    let mut q = vec![0.0; robot.dof()];
    forehand.sample(forehand.hit_time_s?, &mut q);
    let mut e = vec![0.0; robot.muscle_count()];
    truth.length_errors(robot, &q, &mut e);
    let n = e.len().max(1) as f64;
    Some((e.iter().map(|x| x * x).sum::<f64>() / n).sqrt())
}

/// What the reach needs of the antagonists along its plan on `truth` (drawn from the model
/// `robot`), N: as the internal-force law spreads it (its role weight) and the floor.
fn plan_need(robot: &Robot, truth: &TrueRobot, reach: &Motion) -> PlanNeed {
    let weight = InternalForceLaw::default().antagonist_weight;
    PlanNeed {
        least_squares_n: need::plan_antagonist_need_peak(robot, truth.robot(), reach, weight).ok(),
        floor_n: need::plan_antagonist_floor_peak(robot, truth.robot(), reach).ok(),
    }
}

/// The fraction of `rows` for which `yes` holds, None without rows.
fn fraction<'a>(
    rows: impl Iterator<Item = &'a IdentityResult>,
    yes: impl Fn(&IdentityResult) -> bool,
) -> Option<f64> {
    let (mut n, mut k) = (0usize, 0usize);
    for r in rows {
        n += 1;
        k += usize::from(yes(r));
    }
    (n > 0).then(|| k as f64 / n as f64)
}

/// The rates of the experiments in `ran` (the others' are null).
fn rates(rows: &[IdentityResult], ran: &[&str]) -> Rates {
    let missed = || rows.iter().filter(|r| r.planned_miss);
    let (b, a) = (ran.contains(&"badminton"), ran.contains(&"antagonist"));
    // The floor's rates need the ideal robot's run.
    let floor_known = a && rows.iter().any(|r| r.experiment1_halvable.is_some());
    Rates {
        identities: rows.len(),
        planned_misses: missed().count(),
        hit_by_swing_3: fraction(missed(), |r| r.hit_by_swing_3).filter(|_| b),
        hit_by_swing_5: fraction(missed(), |r| r.first_hit_swing.is_some_and(|k| k <= 5))
            .filter(|_| b),
        experiment2_met: fraction(missed(), |r| r.experiment2_met).filter(|_| b),
        experiment1_met: fraction(rows.iter(), |r| r.experiment1_met).filter(|_| a),
        experiment1_halvable: fraction(rows.iter(), |r| r.experiment1_halvable == Some(true))
            .filter(|_| floor_known),
        experiment1_excess_halved: fraction(rows.iter(), |r| {
            r.experiment1_excess_ratio.is_some_and(|x| x <= 0.5)
        })
        .filter(|_| floor_known),
        experiment1_need1_halvable: need_rate(rows, a, |r| r.experiment1_need1_ratio),
        experiment1_need2_halvable: need_rate(rows, a, |r| r.experiment1_need2_ratio),
        experiment1_plan_need_halvable: need_rate(rows, a, |r| r.experiment1_plan_need_ratio),
        experiment1_plan_floor_halvable: need_rate(rows, a, |r| r.experiment1_plan_floor_ratio),
        experiment1_need1_floor_halvable: need_rate(rows, a, |r| r.experiment1_need1_floor_ratio),
    }
}

/// The fraction of `rows` whose need ratio is at most [`PEAK_RATIO_MET`]; null unless
/// experiment 1 ran (`ran`) and some row has the ratio.
fn need_rate(
    rows: &[IdentityResult],
    ran: bool,
    need: fn(&IdentityResult) -> Option<f64>,
) -> Option<f64> {
    fraction(rows.iter(), |r| {
        need(r).is_some_and(|x| x <= PEAK_RATIO_MET)
    })
    .filter(|_| ran && rows.iter().any(|r| need(r).is_some()))
}

fn pct(x: Option<f64>) -> String {
    x.map_or_else(|| "-".into(), |x| format!("{:.0} %", x * 100.0))
}

fn rates_line(r: &Rates) -> String {
    format!(
        "{} robots, {} whose planned swing misses: of those {} hit by swing 3, {} by swing 5, \
         {} show experiment 2's outcome; experiment 1 met on {} of all (its peak \
         halvable at all on {}, its peak above the ideal robot's halved on {}; motion 1 \
         needed at most half its peak on {}, motion 2 on {}, its plan on {}; the floor \
         under motion 1 was at most half on {}, under the plan on {})",
        r.identities,
        r.planned_misses,
        pct(r.hit_by_swing_3),
        pct(r.hit_by_swing_5),
        pct(r.experiment2_met),
        pct(r.experiment1_met),
        pct(r.experiment1_halvable),
        pct(r.experiment1_excess_halved),
        pct(r.experiment1_need1_halvable),
        pct(r.experiment1_need2_halvable),
        pct(r.experiment1_plan_need_halvable),
        pct(r.experiment1_need1_floor_halvable),
        pct(r.experiment1_plan_floor_halvable)
    )
}

/// What the ideal robot's experiment 1 says of the others, for report.md.
fn ideal_line(ideal: &IdealReference, rows: &[IdentityResult]) -> String {
    let Some(floor) = ideal.floor_n else {
        return format!(
            "The ideal robot's experiment 1 gave no floor: {}.",
            ideal.error.as_deref().unwrap_or("no second motion")
        );
    };
    let peaks: Vec<String> = ideal.antagonist_peak_n.iter().map(|p| num(*p, 1)).collect();
    let halvable = rows
        .iter()
        .filter(|r| r.experiment1_halvable == Some(true))
        .count();
    format!(
        "The ideal robot (no path error; `myoflow experiment antagonist --ideal-robot`): \
         experiment 1's antagonist peak {} N per motion. Its corrected peak, {} N, is what \
         the motion itself needs (braking, holding the arm up), the floor under what the \
         modifier can remove: a robot whose first motion peaks below {} N (the floor over \
         {PEAK_RATIO_MET}) cannot meet experiment 1's peak criterion however well the \
         modifier works. {halvable} of the {} robots are above it (exp1 halvable). exp1 \
         excess x = motion 2's peak above the floor over motion 1's: how much of the \
         internal force the model error added the modifier left.",
        peaks.join(", "),
        num(Some(floor), 1),
        num(Some(floor / PEAK_RATIO_MET), 1),
        rows.len()
    )
}

/// Where motion 2's antagonist peak was, "muscle t s", for the table.
fn peak_at(r: &IdentityResult) -> String {
    match (&r.experiment1_peak2_muscle, r.experiment1_peak2_s) {
        (Some(m), Some(t)) => format!("{m} {t:.2} s"),
        (Some(m), None) => m.clone(),
        _ => "-".into(),
    }
}

/// Which muscles carried motion 2's antagonist peak on the robots that did not meet
/// experiment 1, most frequent first (ties by name), with counts; None when every robot
/// with experiment 1 met it. Why: a law that falls short for one reason falls short on the
/// same muscle at the same phase, and that points at the cause.
fn unmet_peak_muscles(rows: &[IdentityResult]) -> Option<String> {
    let mut counts: BTreeMap<&str, (usize, f64, f64)> = BTreeMap::new();
    for r in rows.iter().filter(|r| !r.experiment1_met) {
        let (Some(m), Some(t)) = (r.experiment1_peak2_muscle.as_deref(), r.experiment1_peak2_s)
        else {
            continue;
        };
        let e = counts
            .entry(m)
            .or_insert((0, f64::INFINITY, f64::NEG_INFINITY));
        e.0 += 1;
        e.1 = e.1.min(t);
        e.2 = e.2.max(t);
    }
    let total: usize = counts.values().map(|c| c.0).sum();
    if total == 0 {
        return None;
    }
    let mut by_count: Vec<_> = counts.into_iter().collect();
    by_count.sort_by(|a, b| b.1.0.cmp(&a.1.0).then(a.0.cmp(b.0)));
    let parts: Vec<String> = by_count
        .iter()
        .map(|(m, (n, lo, hi))| {
            if n > &1 {
                format!("{m} {n} ({lo:.2}-{hi:.2} s)")
            } else {
                format!("{m} 1 ({lo:.2} s)")
            }
        })
        .collect();
    Some(format!(
        "Motion 2's antagonist peak on the {total} robots that did not meet experiment 1 \
         (muscle, robots, when): {}.",
        parts.join(", ")
    ))
}

fn yes(b: bool) -> String {
    if b { "yes" } else { "no" }.into()
}

fn table(rows: &[IdentityResult]) -> Table {
    Table {
        header: [
            "identity",
            "planned miss mm",
            "first hit swing",
            "exp2 met",
            "swing3/2 ant mean",
            "ant peak x",
            "ant mean x",
            "agonist mean x",
            "hand error x",
            "exp1 met",
            "exp1 halvable",
            "exp1 excess x",
            "exp1 need1 x",
            "exp1 need2 x",
            "exp1 floor1 x",
            "exp1 plan need x",
            "exp1 plan floor x",
            "exp1 peak2 at",
            "model error mm",
        ]
        .into_iter()
        .map(String::from)
        .collect(),
        rows: rows
            .iter()
            .map(|r| {
                vec![
                    r.identity.to_string(),
                    num(r.planned_miss_m.map(|m| m * 1e3), 0),
                    r.first_hit_swing
                        .map_or_else(|| "none".into(), |k| k.to_string()),
                    yes(r.experiment2_met),
                    num(r.swing3_antagonist_mean_ratio, 2),
                    num(r.antagonist_peak_ratio, 2),
                    num(r.antagonist_mean_ratio, 2),
                    num(r.agonist_mean_ratio, 2),
                    num(r.hand_error_ratio, 2),
                    yes(r.experiment1_met),
                    r.experiment1_halvable.map_or_else(|| "-".into(), yes),
                    num(r.experiment1_excess_ratio, 2),
                    num(r.experiment1_need1_ratio, 2),
                    num(r.experiment1_need2_ratio, 2),
                    num(r.experiment1_need1_floor_ratio, 2),
                    num(r.experiment1_plan_need_ratio, 2),
                    num(r.experiment1_plan_floor_ratio, 2),
                    peak_at(r),
                    num(r.model_error_rms_m.map(|m| m * 1e3), 1),
                ]
            })
            .collect(),
    }
}

fn write_report(
    out: &Path,
    rows: &[IdentityResult],
    rates: &Rates,
    ideal: Option<&IdealReference>,
    args: &SweepArgs,
) -> Result<Vec<PathBuf>> {
    let swings = args.iterations + 2;
    let fig = SweepOutcomes {
        swings,
        points: rows
            .iter()
            .map(|r| SweepPoint {
                planned_miss_mm: r.planned_miss_m.map(|m| m * 1e3),
                model_error_mm: r.model_error_rms_m.map(|m| m * 1e3),
                first_hit_swing: r.first_hit_swing,
                experiment1_met: r.experiment1_met,
            })
            .collect(),
    };
    let mut output = Output::create(out)?;
    output.figure(
        &fig,
        "sweep_outcomes",
        "Outcome against the planned miss and the model error",
    )?;
    let failed: Vec<String> = rows
        .iter()
        .filter_map(|r| Some(format!("{}: {}", r.identity, r.error.as_ref()?)))
        .collect();
    let mut intro = vec![
        format!(
            "Both experiments on {} robots (identities {}: the fake plant's tendon-path \
             errors drawn with that seed, same distribution as the shipped robot 14), noise \
             seed {}, {} corrected repetition(s), every run lockstep in its own namespace. \
             Stage arguments on top of the pipeline files: {}.",
            rows.len(),
            args.identities,
            args.seed,
            args.iterations,
            if args.stage_args.is_empty() {
                "none (the shipped modifiers)".to_owned()
            } else {
                args.stage_args.join(" ")
            }
        ),
        format!("Rates: {}.", rates_line(rates)),
        format!(
            "Columns: planned miss = swing 1's miss distance (0 = hit); first hit swing; exp2 \
             met = miss, hit, hit and swing 3's antagonist mean >= {:.0} % below swing 2's; \
             experiment 1's ratios are motion 2 over motion 1, met = peak <= x{PEAK_RATIO_MET}, \
             agonist mean lower, hand error <= x{HAND_ERROR_RATIO_MET}; exp1 need1 x and need2 \
             x = the most motion 1 and motion 2 needed of an antagonist on the robot (least \
             tensions with the torque the measured ones applied, the robot's true moment arms \
             at its true pose) over motion 1's peak: above {PEAK_RATIO_MET}, no modifier \
             that leaves that motion as it went could meet the peak criterion; exp1 peak2 at = \
             the muscle of motion 2's antagonist peak and its time; model error = \
             RMS of the true minus the model's tendon lengths at the planned hit pose.",
            SWING3_MEAN_DROP * 100.0
        ),
    ];
    if let Some(ideal) = ideal {
        intro.push(ideal_line(ideal, rows));
    }
    intro.extend(unmet_peak_muscles(rows));
    intro.push(DEPARTURES.into());
    if !failed.is_empty() {
        intro.push(format!("Runs that failed: {}.", failed.join("; ")));
    }
    let report = Report {
        title: "Experiment sweep: the modifiers on many robots".into(),
        intro,
        table: table(rows),
        figures: output.figures,
    };
    let md = report.write(out).map_err(|e| anyhow!(e))?;
    let mut files = vec![md];
    files.extend(output.files);
    if rows.iter().all(|r| r.error.is_some()) {
        bail!(
            "every run of the sweep failed; the first: {}",
            failed.first().map_or("-", String::as_str)
        );
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identities_parse_ranges_and_lists() {
        assert_eq!(parse_identities("1-3").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_identities("7, 2-3,7").unwrap(), vec![7, 2, 3]);
        assert!(parse_identities("3-1").is_err());
        assert!(parse_identities("x").is_err());
        assert!(parse_identities("").is_err());
    }

    #[test]
    fn stage_args_name_stage_flag_and_value() {
        let o = parse_stage_arg("modifier:--antagonist-pose-hold=false").unwrap();
        assert_eq!(o.binary, crate::pipeline::StageKind::Modifier.binary());
        assert_eq!(o.flag, "--antagonist-pose-hold");
        assert_eq!(o.value, "false");
        assert!(parse_stage_arg("modifier--x=1").is_err());
        assert!(parse_stage_arg("modifier:x=1").is_err());
    }

    #[test]
    fn a_row_says_what_the_runs_showed() {
        let b = serde_json::json!({"swings": [
            {"hit": false, "miss_distance_m": 0.12, "antagonist_mean_N": 10.0},
            {"hit": true, "miss_distance_m": null, "antagonist_mean_N": 10.0},
            {"hit": true, "miss_distance_m": null, "antagonist_mean_N": 6.0},
        ]});
        let a = serde_json::json!({"motions": [
            {"antagonist_peak_N": 40.0, "antagonist_mean_N": 10.0, "agonist_mean_N": 5.0, "hand_rms_error_m": 0.010},
            {"antagonist_peak_N": 19.0, "antagonist_mean_N": 3.0, "agonist_mean_N": 4.0, "hand_rms_error_m": 0.0105},
        ]});
        let r = result(
            5,
            Ok(b.clone()),
            Ok(a.clone()),
            Some(0.003),
            Some(19.0),
            PlanNeed::default(),
        );
        assert!(r.planned_miss && r.hit_by_swing_3 && r.experiment1_met && r.experiment2_met);
        assert_eq!(r.first_hit_swing, Some(2));
        assert_eq!(r.planned_miss_m, Some(0.12));
        assert!((r.antagonist_peak_ratio.unwrap() - 0.475).abs() < 1e-12);
        // Swing 3's mean only 20 % lower: not experiment 2's outcome.
        let mut b2 = b.clone();
        b2["swings"][2]["antagonist_mean_N"] = 8.0.into();
        assert!(!result(5, Ok(b2), Ok(a.clone()), None, None, PlanNeed::default()).experiment2_met);
        // The peak above half: experiment 1 not met.
        let mut a2 = a.clone();
        a2["motions"][1]["antagonist_peak_N"] = 21.0.into();
        assert!(!result(5, Ok(b.clone()), Ok(a2), None, None, PlanNeed::default()).experiment1_met);
        // Halvable: motion 1's 40 N peak is at least twice the ideal robot's 19 N floor, not
        // twice a 21 N one; without the ideal robot's run it is not known.
        assert_eq!(r.experiment1_halvable, Some(true));
        let high_floor = result(
            5,
            Ok(b.clone()),
            Ok(a.clone()),
            None,
            Some(21.0),
            PlanNeed::default(),
        );
        assert_eq!(high_floor.experiment1_halvable, Some(false));
        assert_eq!(
            result(
                5,
                Ok(b.clone()),
                Ok(a.clone()),
                None,
                None,
                PlanNeed::default()
            )
            .experiment1_halvable,
            None
        );
        let ideal = ideal_reference(Some(&Ok(a.clone())));
        assert_eq!(ideal.floor_n, Some(19.0));
        assert_eq!(ideal.antagonist_peak_n, vec![Some(40.0), Some(19.0)]);
        assert!(ideal_reference(None).error.is_some());
        // (19 - 19) / (40 - 19): all of the error's excess removed.
        assert_eq!(r.experiment1_excess_ratio, Some(0.0));
        let high = ratio(Some(19.0 - 21.0), Some(40.0 - 21.0));
        assert_eq!(high_floor.experiment1_excess_ratio, high);
        let failed = result(
            6,
            Err("boom".into()),
            Ok(a),
            None,
            None,
            PlanNeed::default(),
        );
        assert!(!failed.planned_miss && failed.error.unwrap().contains("boom"));
        let rates = rates(&[r, high_floor], &EXPERIMENTS);
        assert_eq!(rates.planned_misses, 2);
        assert_eq!(rates.hit_by_swing_3, Some(1.0));
        assert_eq!(rates.experiment1_halvable, Some(0.5));
        assert_eq!(rates.experiment1_excess_halved, Some(1.0));
        // No need in the runs' JSON: no need ratios, no need rates.
        assert_eq!(rates.experiment1_need1_halvable, None);
    }

    #[test]
    fn the_need_ratios_say_whether_a_motion_as_it_went_could_meet_the_peak() {
        let a = serde_json::json!({"motions": [
            {"antagonist_peak_N": 100.0, "antagonist_mean_N": 10.0, "agonist_mean_N": 5.0,
             "hand_rms_error_m": 0.010, "antagonist_need_peak_N": 40.0,
             "antagonist_floor_peak_N": 30.0},
            {"antagonist_peak_N": 62.0, "antagonist_mean_N": 3.0, "agonist_mean_N": 4.0,
             "hand_rms_error_m": 0.0105, "antagonist_need_peak_N": 60.0,
             "antagonist_peak_muscle": "infraspinatus", "antagonist_peak_s": 1.45},
        ]});
        let r = result(
            5,
            Err("not run".into()),
            Ok(a.clone()),
            None,
            None,
            PlanNeed {
                least_squares_n: Some(40.0),
                floor_n: Some(35.0),
            },
        );
        assert_eq!(r.experiment1_need1_ratio, Some(0.4));
        assert_eq!(r.experiment1_plan_need_ratio, Some(0.4));
        assert_eq!(r.experiment1_plan_floor_ratio, Some(0.35));
        assert_eq!(r.experiment1_need2_ratio, Some(0.6));
        assert_eq!(r.experiment1_need1_floor_ratio, Some(0.3));
        assert_eq!(
            r.experiment1_need2_floor_ratio, None,
            "motion 2 has no floor here"
        );
        assert!(!r.experiment1_met);
        assert_eq!(r.experiment1_peak2_muscle.as_deref(), Some("infraspinatus"));
        assert_eq!(peak_at(&r), "infraspinatus 1.45 s");
        let mut a2 = a;
        a2["motions"][1]["antagonist_need_peak_N"] = 45.0.into();
        let plan = PlanNeed {
            least_squares_n: Some(55.0),
            floor_n: Some(45.0),
        };
        let r2 = result(6, Err("not run".into()), Ok(a2), None, None, plan);
        let both = rates(&[r, r2], &["antagonist"]);
        // The second robot's plan needs 55 % of its first peak: not halvable even on plan.
        assert_eq!(both.experiment1_plan_need_halvable, Some(0.5));
        // Its floor is 45 %: a spread other than the law's could halve it on plan.
        assert_eq!(both.experiment1_plan_floor_halvable, Some(1.0));
        assert_eq!(both.experiment1_need1_halvable, Some(1.0));
        assert_eq!(both.experiment1_need1_floor_halvable, Some(1.0));
        assert_eq!(both.experiment1_need2_halvable, Some(0.5));
        // Without experiment 1 the rates are not known.
        assert_eq!(rates(&[], &["badminton"]).experiment1_need2_halvable, None);
    }

    #[test]
    fn the_unmet_robots_peak_muscles_are_counted_most_frequent_first() {
        let row = |id: u64, met: bool, muscle: &str, t: f64| {
            let a = serde_json::json!({"motions": [
                {"antagonist_peak_N": 100.0, "agonist_mean_N": 5.0, "hand_rms_error_m": 0.01},
                {"antagonist_peak_N": if met { 40.0 } else { 60.0 }, "agonist_mean_N": 4.0,
                 "hand_rms_error_m": 0.01, "antagonist_peak_muscle": muscle,
                 "antagonist_peak_s": t},
            ]});
            result(
                id,
                Err("not run".into()),
                Ok(a),
                None,
                None,
                PlanNeed::default(),
            )
        };
        let rows = [
            row(1, false, "infraspinatus", 1.5),
            row(2, false, "biceps", 2.8),
            row(3, true, "biceps", 1.0),
            row(4, false, "infraspinatus", 1.4),
        ];
        assert!(rows[2].experiment1_met && !rows[0].experiment1_met);
        let line = unmet_peak_muscles(&rows).unwrap();
        assert!(
            line.contains("the 3 robots")
                && line.contains("infraspinatus 2 (1.40-1.50 s), biceps 1 (2.80 s)"),
            "{line}"
        );
        assert_eq!(unmet_peak_muscles(&rows[2..3]), None, "every robot met");
    }
}
