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
//! The flow is the same for both (`conduct`: run and record; `Output`: figures and report;
//! `print`: table or JSON); what sets each apart (its pipeline, its analysis, its table and
//! figures) is in its own module, and its rows tell the common flow the rest ([`Trial`]).

mod antagonist;
mod badminton;
mod figures;
pub mod metrics;
mod need;
mod png_backend;
mod report;
pub mod sweep;
#[cfg(test)]
mod tests;

pub use antagonist::{MotionResult, antagonist};
pub use badminton::{SwingResult, badminton};

use crate::InputError;
use crate::inprocess;
use crate::pipeline::{ClockMode, Pipeline, StageKind};
use crate::record::{self, FrameRecording, Recording};
use crate::run_cmd::{self, RunArgs};
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use figures::{Figure, Trend, TrialTensions};
pub use metrics::RoleTensions;
use metrics::TrialData;
use myoflow_fakehw::plant::{SHIPPED_IDENTITY, TrueRobot};
use myoflow_model::laws::{AntagonistLaw, AntagonistParams};
use myoflow_model::{Motion, Robot};
use report::{FigureRef, Report, Table, num};
use serde::Serialize;
use serde::ser::{SerializeStruct, Serializer};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Every how many cycles the figures take a sample (5 ms: smooth curves, small SVGs).
const FIGURE_STEP: usize = 5;

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Experiment 1: the dynamic hand motion played iterations + 1 times, the antagonist
    /// modifier correcting each next motion from the tensions of the last.
    Antagonist(ExperimentArgs),
    /// Experiment 2: the forehand swing played iterations + 2 times: as planned on the
    /// model, then with the agonist correction from vision, then with both modifiers.
    Badminton(ExperimentArgs),
    /// Both experiments on each of a range of robots (identities), side by side: which
    /// robots the modifiers correct, with success rates, a table and a figure.
    Sweep(sweep::SweepArgs),
}

#[derive(Args)]
pub struct ExperimentArgs {
    /// Seed of the fake hardware's sensor noise and the cameras' pixel noise. The robot's
    /// model error is not seeded here: it is `--identity`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The robot: the seed of the fake plant's tendon-path errors (default the shipped
    /// robot's). Every identity draws from the same error distribution.
    #[arg(long, default_value_t = SHIPPED_IDENTITY)]
    pub identity: u64,
    /// Run on the ideal robot instead: the model itself, no path error (`--identity` is
    /// then moot). What the motion needs of the muscles there is the floor under what a
    /// modifier can remove on any robot.
    #[arg(long)]
    pub ideal_robot: bool,
    /// A stage argument on top of the pipeline file's, `STAGE:FLAG=VALUE` (STAGE without
    /// the `myoflow-` prefix), e.g. `modifier:--antagonist-slack-shortening=false`; repeatable.
    #[arg(long = "stage-arg")]
    pub stage_args: Vec<String>,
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
    /// The pipeline's clock: lockstep (simulated ticks, deterministic: the default) or
    /// realtime (the monotonic clock, as on the robot; results vary run to run).
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: ClockMode,
}

/// What an experiment needs besides its pipeline file.
#[derive(Debug, Clone)]
pub struct Options {
    pub seed: u64,
    /// The robot: the fake plant's tendon-path error seed, given to the fake-hardware
    /// stage as `--identity`.
    pub identity: u64,
    /// The ideal robot (no path error) instead of `identity`: `--ideal-robot true` to the
    /// fake-hardware stage.
    pub ideal_robot: bool,
    /// Stage arguments set on top of the pipeline file's (a flag's value replaced, or the
    /// flag added): the sweep's switches for the departures from the paper.
    pub overrides: Vec<StageOverride>,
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
    /// The clock the pipeline runs on.
    pub clock: ClockMode,
}

/// One argument of one stage set for a run: `flag value` in the arguments of the stage
/// whose binary is `binary` (its value replaced when the pipeline file gives the flag).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StageOverride {
    pub binary: String,
    pub flag: String,
    pub value: String,
}

/// Who and what a run was: what a report's introduction names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Subject {
    /// Noise seed.
    pub seed: u64,
    /// Robot identity (tendon-path error seed).
    pub identity: u64,
    /// The ideal robot (no path error) played, not `identity`.
    pub ideal_robot: bool,
    /// The pipeline's clock.
    pub clock: ClockMode,
}

impl Subject {
    /// The robot in words, for a report: "robot 14" or the ideal robot.
    pub fn robot(&self) -> String {
        if self.ideal_robot {
            "the ideal robot (no model error)".into()
        } else {
            format!("robot {}", self.identity)
        }
    }
}

impl RoleTensions {
    /// The table columns of [`RoleTensions::cells`].
    const HEADER: [&'static str; 3] = ["antagonist peak N", "antagonist mean N", "agonist mean N"];

    fn of(trial: &TrialData) -> Self {
        metrics::tension_stats(trial).tensions
    }

    /// The numbers as table cells, N: the peak to 0.1, the means to 0.01.
    fn cells(&self) -> [String; 3] {
        [
            num(Some(self.antagonist_peak_n), 1),
            num(Some(self.antagonist_mean_n), 2),
            num(Some(self.agonist_mean_n), 2),
        ]
    }

    /// The numbers in [`RoleTensions::HEADER`]'s order, N.
    fn values(&self) -> [f64; 3] {
        [
            self.antagonist_peak_n,
            self.antagonist_mean_n,
            self.agonist_mean_n,
        ]
    }
}

/// One trial's row of an experiment: what the flow both experiments share needs to know of
/// it to serialise, tabulate and plot it.
pub trait Trial: Serialize + Sized {
    /// What one trial is ("motion", "swing"): the trend figure's axis, caption and file.
    const NAME: &'static str;
    /// The rows' key in the JSON ("motions", "swings").
    const KEY: &'static str;
    /// What the trend figure's right panel shows, with its unit.
    const ERROR_NAME: &'static str;
    /// The trial's number and tensions.
    fn tensions(&self) -> TrialTensions;
    /// The trial's value in the trend's right panel, in the unit of [`Trial::ERROR_NAME`].
    fn error(&self) -> Option<f64>;
    /// The rows as the table of report.md and of the terminal.
    fn table(rows: &[Self]) -> Table;
}

/// An experiment's result, what `--json` prints.
#[derive(Debug, Clone)]
pub struct Summary<R> {
    /// One row per trial, under the key [`Trial::KEY`] in the JSON.
    pub trials: Vec<R>,
    pub seed: u64,
    /// The robot the run played on (its tendon-path error seed).
    pub identity: u64,
    /// The run played on the ideal robot (no path error), not on `identity`.
    pub ideal_robot: bool,
    /// The clock the pipeline ran on ("lockstep" or "realtime").
    pub clock: Value,
    /// The run's lockstep log hash (null when the run has none).
    pub log_hash: Value,
    /// Samples lost per stage and input service (`{"converter": {"muscle_state": 3}}`),
    /// the stages' own counts of publisher seq gaps; only the non-zero ones.
    pub dropped: Value,
    /// The same for the samples newer ones superseded, by design, on inputs read at their
    /// stage's own rate (`{"camera": {"world_state":
    /// 9273}}`: the camera renders at 30 Hz from the newest 1 kHz world state).
    pub superseded: Value,
    /// How often the supervisor restarted each stage that it restarted (`{"modifier": 1}`):
    /// a restarted stage lost what it had learned or queued, so a run with any is not the
    /// pipeline's result and the command fails after printing it.
    pub restarts: Value,
    /// report.md, the figures (SVG and PNG) and the recording.
    pub files: Vec<PathBuf>,
}

/// Experiment 1's result.
pub type AntagonistSummary = Summary<MotionResult>;
/// Experiment 2's result.
pub type BadmintonSummary = Summary<SwingResult>;

/// By hand: the rows' key depends on the experiment.
impl<R: Trial> Serialize for Summary<R> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut s = serializer.serialize_struct("Summary", 10)?;
        s.serialize_field(R::KEY, &self.trials)?;
        s.serialize_field("seed", &self.seed)?;
        s.serialize_field("identity", &self.identity)?;
        s.serialize_field("ideal_robot", &self.ideal_robot)?;
        s.serialize_field("clock", &self.clock)?;
        s.serialize_field("log_hash", &self.log_hash)?;
        s.serialize_field("dropped", &self.dropped)?;
        s.serialize_field("superseded", &self.superseded)?;
        s.serialize_field("restarts", &self.restarts)?;
        s.serialize_field("files", &self.files)?;
        s.end()
    }
}

pub fn run(cmd: ExperimentCommand) -> Result<()> {
    let (args, name) = match &cmd {
        ExperimentCommand::Antagonist(a) => (a, "antagonist"),
        ExperimentCommand::Badminton(a) => (a, "badminton"),
        ExperimentCommand::Sweep(a) => return sweep::run(a),
    };
    let opts = Options {
        seed: args.seed,
        identity: args.identity,
        ideal_robot: args.ideal_robot,
        overrides: args
            .stage_args
            .iter()
            .map(|a| sweep::parse_stage_arg(a).map_err(|e| InputError(anyhow!(e))))
            .collect::<Result<_, _>>()?,
        out: args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("out/experiment-{name}"))),
        iterations: args.iterations,
        duration_scale: 1.0,
        namespace: args.namespace.clone(),
        clock: args.clock,
    };
    match cmd {
        ExperimentCommand::Antagonist(_) => conclude(&antagonist(&opts)?, args.json, &opts.out),
        ExperimentCommand::Badminton(_) => conclude(&badminton(&opts)?, args.json, &opts.out),
        ExperimentCommand::Sweep(_) => unreachable!("returned above"),
    }
}

/// Prints a summary ([`print`]), then fails if the supervisor restarted a stage: the
/// results are shown either way, but a run with a restart is not the pipeline's result.
fn conclude<R: Trial>(summary: &Summary<R>, json: bool, out: &Path) -> Result<()> {
    print(summary, json, out)?;
    let restarted = listed_restarts(&summary.restarts);
    if !restarted.is_empty() {
        bail!(
            "the supervisor restarted {} during the experiment (the run log above says why): \
             a restarted stage lost what it had learned or queued, so the results above are \
             not the pipeline's",
            restarted.join(", ")
        );
    }
    Ok(())
}

/// Prints a summary: as one JSON object, or as the table and the files written into `out`.
fn print<R: Trial>(summary: &Summary<R>, json: bool, out: &Path) -> Result<()> {
    if json {
        println!("{}", serde_json::to_value(summary)?);
    } else {
        print!("{}", R::table(&summary.trials).plain());
        let names: Vec<String> = summary
            .files
            .iter()
            .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        println!("in {}: {}", out.display(), names.join(", "));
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

/// An experiment from start to end: runs `pipeline` for the `lead` uncorrected trials plus
/// the corrected repetitions, recording it, analyses the run with `analyse` (which writes
/// the figures and report) and adds the run's log hash and recording to the summary.
fn conduct<R>(
    opts: &Options,
    pipeline: &str,
    lead: u32,
    analyse: impl FnOnce(&Run) -> Result<Summary<R>>,
) -> Result<Summary<R>> {
    check(opts)?;
    let run = execute(opts, Path::new(pipeline), opts.iterations + lead)?;
    let mut s = analyse(&run)?;
    s.log_hash = run.report["log_hash"].clone();
    s.clock = run.report["clock"].clone();
    s.dropped = counts_by_stage(&run.report, "dropped");
    s.superseded = counts_by_stage(&run.report, "superseded");
    s.restarts = restarts_by_stage(&run.report);
    if let Some(report_md) = s.files.first() {
        append_losses(report_md, &s.clock, &s.dropped, &s.superseded)?;
        append_restarts(report_md, &s.restarts)?;
    }
    s.files.push(run.record_path);
    Ok(s)
}

/// The non-zero per-service counts under `key` ("dropped" or "superseded") of each stage in a
/// `myoflow run` report.
fn counts_by_stage(report: &Value, key: &str) -> Value {
    let mut out = serde_json::Map::new();
    for stage in report["stages"].as_array().into_iter().flatten() {
        let Some(name) = stage["name"].as_str() else {
            continue;
        };
        let lost: serde_json::Map<String, Value> = stage["extra"]["runtime"][key]
            .as_object()
            .into_iter()
            .flatten()
            .filter(|(_, n)| n.as_u64().is_some_and(|n| n > 0))
            .map(|(service, n)| (service.clone(), n.clone()))
            .collect();
        if !lost.is_empty() {
            out.insert(name.to_owned(), Value::Object(lost));
        }
    }
    Value::Object(out)
}

/// Each stage the supervisor restarted, with how often, from a `myoflow run` report.
fn restarts_by_stage(report: &Value) -> Value {
    let restarted = report["stages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|stage| {
            let n = stage["restarts"].as_u64().filter(|&n| n > 0)?;
            Some((stage["name"].as_str()?.to_owned(), Value::from(n)))
        });
    Value::Object(restarted.collect())
}

/// `stage n time(s)` for each stage of [`restarts_by_stage`]'s result.
fn listed_restarts(restarts: &Value) -> Vec<String> {
    restarts
        .as_object()
        .into_iter()
        .flatten()
        .map(|(stage, n)| {
            let n = n.as_u64().unwrap_or(0);
            format!("stage '{stage}' {n} time{}", if n == 1 { "" } else { "s" })
        })
        .collect()
}

/// Adds to report.md the stages that were restarted, if any: their results are not the
/// pipeline's, and the report must not read as if they were.
fn append_restarts(report_md: &Path, restarts: &Value) -> Result<()> {
    let restarted = listed_restarts(restarts);
    if restarted.is_empty() {
        return Ok(());
    }
    let text = format!(
        "\n**The supervisor restarted {} during the run.** A restarted stage starts \
         without what it had learned or queued (the modifier its recording, the converter \
         its corrections), so the trials after it are not what the pipeline would have \
         played: these results do not measure the modifiers.\n",
        restarted.join(", ")
    );
    append_to(report_md, &text)
}

/// Adds to report.md what the run lost, so that a real-time run's report says where, and
/// apart from it what newer samples superseded, by design, on sampled inputs.
fn append_losses(
    report_md: &Path,
    clock: &Value,
    dropped: &Value,
    superseded: &Value,
) -> Result<()> {
    let clock = clock.as_str().unwrap_or("unknown");
    let lost = listed(dropped);
    let mut text = if lost.is_empty() {
        format!("\nSamples lost ({clock} clock): none on any stage's input.\n")
    } else {
        format!(
            "\nSamples lost ({clock} clock), per stage and input service (publisher seq gaps: \
             a full queue dropped them, or a newer sample replaced them before the stage read \
             it): {}.\n",
            lost.join(", ")
        )
    };
    let passed = listed(superseded);
    if !passed.is_empty() {
        text.push_str(&format!(
            "\nSuperseded by design, not lost: {} (a stage that reads a stream at its own, \
             slower rate, such as the camera rendering at 30 Hz from the 1 kHz world state).\n",
            passed.join(", ")
        ));
    }
    append_to(report_md, &text)
}

/// Appends `text` to report.md.
fn append_to(report_md: &Path, text: &str) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(report_md)
        .with_context(|| format!("opening {}", report_md.display()))?;
    std::io::Write::write_all(&mut f, text.as_bytes())
        .with_context(|| format!("writing {}", report_md.display()))
}

/// `stage `service` n` for each count of [`counts_by_stage`]'s result.
fn listed(counts: &Value) -> Vec<String> {
    counts
        .as_object()
        .into_iter()
        .flatten()
        .flat_map(|(stage, services)| {
            services
                .as_object()
                .into_iter()
                .flatten()
                .map(move |(service, n)| format!("{stage} `{service}` {n}"))
        })
        .collect()
}

/// What an analysis writes into its folder: its figures (SVG and PNG each) in the order
/// given, then the trend over the trials, then report.md, which the file list names first.
struct Output<'a> {
    dir: &'a Path,
    files: Vec<PathBuf>,
    figures: Vec<FigureRef>,
}

impl<'a> Output<'a> {
    fn create(dir: &'a Path) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self {
            dir,
            files: Vec::new(),
            figures: Vec::new(),
        })
    }

    /// Writes `<stem>.svg` and `<stem>.png`, shown in the report under `caption`.
    fn figure(&mut self, figure: &impl Figure, stem: &str, caption: &str) -> Result<()> {
        let written = figures::write(figure, self.dir, stem).map_err(|e| anyhow!(e))?;
        self.files.extend(written);
        self.figures.push(FigureRef {
            caption: caption.into(),
            stem: stem.into(),
        });
        Ok(())
    }

    /// Writes the trend figure `per_<trial>` and report.md (`intro`, then the trials' table
    /// and the figures); returns the summary without the run's facts ([`conduct`] adds them).
    fn finish<R: Trial>(
        mut self,
        title: &str,
        intro: Vec<String>,
        trials: Vec<R>,
        subject: Subject,
    ) -> Result<Summary<R>> {
        let trend = Trend {
            trial_name: R::NAME,
            tensions: trials.iter().map(R::tensions).collect(),
            error_name: R::ERROR_NAME,
            error: trials
                .iter()
                .filter_map(|t| Some((t.tensions().0, t.error()?)))
                .collect(),
        };
        let name = R::NAME;
        self.figure(&trend, &format!("per_{name}"), &format!("Per {name}"))?;
        let report = Report {
            title: title.into(),
            intro,
            table: R::table(&trials),
            figures: self.figures,
        };
        self.files
            .insert(0, report.write(self.dir).map_err(|e| anyhow!(e))?);
        Ok(Summary {
            trials,
            seed: subject.seed,
            identity: subject.identity,
            ideal_robot: subject.ideal_robot,
            clock: Value::Null,
            log_hash: Value::Null,
            dropped: Value::Null,
            superseded: Value::Null,
            restarts: Value::Null,
            files: self.files,
        })
    }
}

/// A finished run: its report, its recording and the robot and motion it played.
struct Run {
    report: Value,
    recording: Recording,
    record_path: PathBuf,
    robot: Robot,
    motion: Motion,
    /// The antagonist modifier's parameters the pipeline gave its modifier stage.
    antagonist: Option<AntagonistParams>,
    /// The robot the fake hardware played (the model with its path errors), for the
    /// analyses that compare with the plant's truth; `None` without a fake-hardware stage.
    truth: Option<Robot>,
}

fn execute(opts: &Options, pipeline: &Path, trials: u32) -> Result<Run> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating the output folder {}", opts.out.display()))?;
    let pipeline = if opts.duration_scale == 1.0 {
        pipeline.to_owned()
    } else {
        scaled_pipeline(pipeline, opts.duration_scale, &opts.out)?
    };
    let mut overrides = vec![StageOverride {
        binary: StageKind::FakeHardware.binary().into(),
        flag: "--identity".into(),
        value: opts.identity.to_string(),
    }];
    if opts.ideal_robot {
        overrides.push(StageOverride {
            binary: StageKind::FakeHardware.binary().into(),
            flag: "--ideal-robot".into(),
            value: "true".into(),
        });
    }
    overrides.extend(opts.overrides.iter().cloned());
    let pipeline = overridden_pipeline(&pipeline, &overrides, &opts.out)?;
    let spec = Pipeline::load(&pipeline).map_err(|e| InputError(anyhow!(e)))?;
    let robot_path = stage_arg(&spec, "--robot")
        .with_context(|| format!("{}: no stage has a --robot argument", pipeline.display()))?;
    let motion_path = stage_arg(&spec, "--motion")
        .with_context(|| format!("{}: no stage has a --motion argument", pipeline.display()))?;
    let robot = Robot::load(&robot_path).map_err(|e| InputError(anyhow!(e)))?;
    let motion = Motion::load(&motion_path, &robot).map_err(|e| InputError(anyhow!(e)))?;
    let antagonist = modifier_antagonist(&spec, &robot)
        .with_context(|| format!("{}: stage modifier", pipeline.display()))?;
    let truth = plant_truth(&spec, opts.seed, trials)
        .with_context(|| format!("{}: the fake hardware's robot", pipeline.display()))?;
    let record_path = opts.out.join("run.mcap");
    let report = run_pipeline(
        &pipeline,
        opts.seed,
        trials,
        opts.namespace.clone(),
        opts.clock,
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
        antagonist,
        truth,
    })
}

/// The robot the fake-hardware stage plays: its `--robot` with the scene's path errors as
/// `--identity` and `--ideal-robot` set them, built as the stage builds it (`{seed}` and
/// `{trials}` in its arguments replaced as the supervisor replaces them).
fn plant_truth(spec: &Pipeline, seed: u64, trials: u32) -> Result<Option<Robot>> {
    let kind = StageKind::FakeHardware;
    let Some(stage) = spec.stage_of(kind) else {
        return Ok(None);
    };
    let args = stage.expanded_args(trials, seed);
    let args: myoflow_fake_hardware::Args = inprocess::parse(kind.binary(), &args)?;
    let model = Robot::load(&args.robot).map_err(|e| InputError(anyhow!(e)))?;
    let scene = args.scene().map_err(|e| InputError(anyhow!(e)))?;
    let truth = TrueRobot::from_config(&model, &scene.plant.errors)?;
    Ok(Some(truth.robot().clone()))
}

/// The antagonist modifier's parameters from the modifier stage's arguments, parsed as the
/// stage parses them (`None` without a modifier stage), so that the report says which law
/// ran.
fn modifier_antagonist(spec: &Pipeline, robot: &Robot) -> Result<Option<AntagonistParams>> {
    let modifier = StageKind::Modifier;
    let Some(stage) = spec.stage_of(modifier) else {
        return Ok(None);
    };
    let args: myoflow_modifier::Args = inprocess::parse(modifier.binary(), &stage.args)?;
    Ok(Some(args.params(robot)?.antagonist))
}

/// The antagonist modifier in words, for a report's introduction.
fn antagonist_law(p: Option<&AntagonistParams>) -> String {
    let Some(p) = p else {
        return "the antagonist modifier (Eq. 1)".into();
    };
    let gated = match &p.law {
        AntagonistLaw::RoleGated(l) => l,
        AntagonistLaw::InternalForce(l) => {
            return format!(
                "the antagonist modifier's internal-force law (Eq. 1, C = {:e} m/N, on every \
             muscle against the least tensions that apply the joint torque the measured ones \
             applied{}, an antagonist's tension weighing {} times an agonist's, never below \
             T_threshold = {:.2} N; {}; a {}-cycle moving average{}{})",
                p.gain_m_per_n,
                if l.pose_spread_rad > 0.0 {
                    format!(
                        " and keep small the torque their change would apply with the arm \
                         {} rad off its plan in each joint",
                        l.pose_spread_rad
                    )
                } else {
                    String::new()
                },
                l.antagonist_weight,
                p.threshold_n,
                if l.slack_shortening {
                    "a muscle that hung slack shortened by its slack where those tensions load it"
                } else {
                    "a muscle that hung slack held as measured"
                },
                p.window_cycles,
                if l.role_edges {
                    " that spreads no agonist phase's shortening into the antagonist cycles \
                     beside it"
                } else {
                    ""
                },
                if l.torque_neutral {
                    format!(
                        "; then, cycle by cycle, the least loosening of the engaged muscles \
                         that takes off the joint torque the smoothed corrections still apply \
                         in the model, {} over",
                        match l.torque_neutral_passes {
                            1 => "once".to_owned(),
                            2 => "twice".to_owned(),
                            n => format!("{n} times"),
                        }
                    )
                } else {
                    String::new()
                }
            );
        }
    };
    let hold = if gated.pose_hold {
        "with the pose hold: the loaded agonists are lengthened too, by what keeps the \
         model's joint torques unchanged"
    } else {
        "Eq. 1 alone, without the pose hold"
    };
    let need = if gated.need_threshold {
        "; each muscle's threshold raised, cycle by cycle, to the tension the planned motion \
         needs (inverse dynamics on the model), so Eq. 1 takes off only the tension above it"
    } else {
        ""
    };
    format!(
        "the antagonist modifier (Eq. 1, C = {:e} m/N, T_threshold = {:.2} N, a {}-cycle \
         moving average; {hold}{need})",
        p.gain_m_per_n, p.threshold_n, p.window_cycles
    )
}

/// The one place the experiments start a pipeline: `myoflow run PIPELINE --seed --trials
/// --record FILE` (frames off), returning the run's JSON report.
fn run_pipeline(
    pipeline: &Path,
    seed: u64,
    trials: u32,
    namespace: Option<String>,
    clock: ClockMode,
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
        require_realtime: false,
        clock: Some(clock),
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

/// Writes `out/pipeline-run.toml`: `pipeline` with `overrides` set in its stages'
/// arguments (a flag the stage already has gets the new value, else flag and value are
/// appended), so that the run's own pipeline file says what it ran. An override for a
/// binary no stage runs is an error.
fn overridden_pipeline(
    pipeline: &Path,
    overrides: &[StageOverride],
    out: &Path,
) -> Result<PathBuf> {
    let text = std::fs::read_to_string(pipeline)
        .with_context(|| format!("reading {}", pipeline.display()))?;
    let mut doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", pipeline.display()))?;
    let stages = doc
        .get_mut("stage")
        .and_then(|s| s.as_array_mut())
        .with_context(|| format!("{}: no [[stage]]", pipeline.display()))?;
    for o in overrides {
        let mut found = false;
        for stage in stages.iter_mut() {
            let binary = stage.get("binary").and_then(|b| b.as_str()).unwrap_or("");
            if inprocess::base_name(binary) != o.binary {
                continue;
            }
            found = true;
            let args = stage
                .as_table_mut()
                .map(|t| t.entry("args").or_insert(toml::Value::Array(Vec::new())))
                .and_then(|a| a.as_array_mut())
                .with_context(|| {
                    format!(
                        "{}: stage {}: args is not a list",
                        pipeline.display(),
                        o.binary
                    )
                })?;
            set_arg(args, &o.flag, &o.value);
        }
        if !found {
            bail!(
                "{}: no stage runs {} (for its {} {})",
                pipeline.display(),
                o.binary,
                o.flag,
                o.value
            );
        }
    }
    let path = out.join("pipeline-run.toml");
    std::fs::write(&path, toml::to_string(&doc)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Sets `flag value` in a stage's argument list: `--flag value` and `--flag=value` forms
/// are replaced, otherwise both are appended.
fn set_arg(args: &mut Vec<toml::Value>, flag: &str, value: &str) {
    let eq = format!("{flag}=");
    let at = args
        .iter()
        .position(|a| a.as_str().is_some_and(|a| a == flag || a.starts_with(&eq)));
    match at {
        Some(i) if args[i].as_str() == Some(flag) && i + 1 < args.len() => {
            args[i + 1] = toml::Value::String(value.into());
        }
        Some(i) => args[i] = toml::Value::String(format!("{flag}={value}")),
        None => {
            args.push(toml::Value::String(flag.into()));
            args.push(toml::Value::String(value.into()));
        }
    }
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
