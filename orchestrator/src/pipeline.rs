//! The pipeline file: which stages to start, with which binaries and arguments.
//!
//! ```toml
//! [pipeline]
//! name = "fake"
//! namespace = "fake"        # iceoryx2 services live under myoflow/<namespace>/
//! clock = "realtime"        # or "lockstep": the supervisor is the clock (no restarts)
//! heartbeat_timeout_ms = 300   # no heartbeat for this long = hung (SIGKILL, restart)
//! require_realtime = false  # true: a cpu, priority or lock_memory not applied is an error
//!
//! [[stage]]
//! name = "motor-driver"
//! binary = "myoflow-motor-driver"   # next to `myoflow`, else on PATH, or a path
//! args = ["--robot", "config/robots/kengoro-right-arm.toml"]
//! stop_order = 9                    # stopped after lower numbers (motor driver last)
//! cpu = 1                           # optional affinity
//! priority = 80                     # optional SCHED_FIFO priority
//! lock_memory = true                # optional: mlockall when its loop starts
//! restart = "on-failure"            # "never" | "on-failure" (default) | "always"
//! max_restarts = 3                  # then the run fails
//! backoff_ms = 100                  # before restart n: backoff_ms * 2^(n-1), at most 5 s
//! ```
//!
//!
//! A pipeline split over two computers has one file per computer, each with the stages that
//! run there and `[[bridge]]` sections naming what crosses (see `config/pipelines/split-*.toml`):
//!
//! ```toml
//! [[bridge]]
//! services = ["targets", "heartbeat"]   # sent: this computer -> the other
//! direction = "out"                     # listens on the endpoint
//! endpoint = "tcp/0.0.0.0:7447"
//!
//! [[bridge]]
//! services = ["world_state", "motion_event", "heartbeat"]
//! direction = "in"                      # connects to the other computer's endpoint
//! endpoint = "tcp/control-pc:7448"
//! remote_namespace = "kengoro-control"  # the other file's namespace (default: this one's)
//! ```
//!
//! All sections together are one stage, `bridge-<namespace>`, of the binary `myoflow-bridge`
//! (real time only), started, checked, restarted and stopped like any other.
//!
//! The supervisor appends `--namespace <ns> --stage-name <name> --restarts <n>` (and
//! `--cpu`, `--priority`, `--lock-memory`, `--require-realtime` when given,
//! `--lockstep-index <i>` in lockstep mode, i = the stage's position in the file) to each
//! stage's arguments.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A pipeline file that could not be used (names the file, item and problem).
pub use myoflow_model::FileError as PipelineError;

/// Clock of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// Periodic stages keep deadlines on the monotonic clock; the others wake on events.
    #[default]
    Realtime,
    /// The supervisor publishes simulated ticks and waits for every stage to finish each.
    Lockstep,
}

/// When the supervisor restarts a stage whose process ended while the pipeline runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Any end of the stage fails the run.
    Never,
    /// Restart after a crash, a signal or a hang; a clean exit (status 0) fails the run,
    /// since a pipeline missing a stage cannot do its job.
    #[default]
    OnFailure,
    /// Restart after any end, clean exits included.
    Always,
}

impl ClockMode {
    /// The name in pipeline files and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

impl RestartPolicy {
    /// Whether an end with `clean` (exit status 0) is restarted under this policy.
    pub fn restarts(self, clean: bool) -> bool {
        match self {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !clean,
            RestartPolicy::Always => true,
        }
    }
}

/// Upper bound of the doubling back-off (unless `backoff_ms` itself is larger).
pub const MAX_BACKOFF: Duration = Duration::from_secs(5);
/// Largest accepted `max_restarts`.
pub const MAX_RESTARTS_LIMIT: u32 = 1000;
/// Largest accepted `backoff_ms`.
pub const MAX_BACKOFF_MS: u64 = 60_000;
/// Accepted range of `heartbeat_timeout_ms`: above the 100 ms heartbeat period.
pub const HEARTBEAT_TIMEOUT_MS: std::ops::RangeInclusive<u64> = 150..=60_000;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    pipeline: PipelineSection,
    stage: Vec<StageSpec>,
    #[serde(default)]
    bridge: Vec<BridgeSpec>,
}

/// The bridge stage's binary (not a [`StageKind`]: it has no in-process form, since it
/// runs in real time only).
pub const BRIDGE_BINARY: &str = "myoflow-bridge";

/// Which way a `[[bridge]]` forwards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BridgeDirection {
    /// This computer's services to the other; the bridge listens on `endpoint`.
    Out,
    /// The other computer's services into this pipeline; the bridge connects to `endpoint`.
    In,
}

/// One `[[bridge]]`: services that cross to or from the other computer over Zenoh.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeSpec {
    /// Service names (`targets`, `world_state`, `heartbeat`, …).
    pub services: Vec<String>,
    pub direction: BridgeDirection,
    /// Zenoh endpoint `tcp/HOST:PORT`: listened on (out) or connected to (in).
    pub endpoint: String,
    /// The other computer's pipeline namespace (in only; default: this file's).
    pub remote_namespace: Option<String>,
    /// Stop order of the bridge stage (the smallest of the sections; default 0).
    #[serde(default)]
    pub stop_order: i32,
}

/// The stage that runs a file's `[[bridge]]` sections: one `myoflow-bridge` process.
fn bridge_stage(
    namespace: &str,
    bridges: &[BridgeSpec],
) -> Result<Option<StageSpec>, (String, String)> {
    if bridges.is_empty() {
        return Ok(None);
    }
    let name = format!("bridge-{namespace}");
    if name.len() > myoflow_schema::STAGE_NAME_LEN {
        return Err((
            "pipeline.namespace".into(),
            format!(
                "with [[bridge]] sections the bridge stage is named '{name}', longer than {}                  bytes: shorten the namespace",
                myoflow_schema::STAGE_NAME_LEN
            ),
        ));
    }
    let mut args = Vec::new();
    let mut remote: Option<&str> = None;
    for (i, b) in bridges.iter().enumerate() {
        let item = format!("bridge[{i}]");
        if b.services.is_empty() {
            return Err((format!("{item}.services"), "names no service".into()));
        }
        let flag = match b.direction {
            BridgeDirection::Out => {
                if b.remote_namespace.is_some() {
                    return Err((
                        format!("{item}.remote_namespace"),
                        "only a direction = \"in\" section names the other computer's namespace"
                            .into(),
                    ));
                }
                "--out"
            }
            BridgeDirection::In => "--in",
        };
        if let Some(r) = &b.remote_namespace {
            myoflow_schema::ServiceName::new(r)
                .map_err(|e| (format!("{item}.remote_namespace"), e.to_string()))?;
            if remote.is_some_and(|o| o != r) {
                return Err((
                    format!("{item}.remote_namespace"),
                    format!("'{r}' differs from another section's: one bridge, one other computer"),
                ));
            }
            remote = Some(r);
        }
        args.push(flag.to_owned());
        args.push(format!("{}={}", b.services.join(","), b.endpoint));
    }
    if let Some(r) = remote {
        args.extend(["--remote-namespace".to_owned(), r.to_owned()]);
    }
    Ok(Some(StageSpec {
        name,
        binary: BRIDGE_BINARY.into(),
        args,
        stop_order: bridges.iter().map(|b| b.stop_order).min().unwrap_or(0),
        cpu: None,
        priority: None,
        lock_memory: false,
        restart: RestartPolicy::OnFailure,
        max_restarts: three(),
        backoff_ms: hundred(),
    }))
}

/// `[pipeline]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineSection {
    pub name: String,
    pub namespace: String,
    #[serde(default)]
    pub clock: ClockMode,
    /// Default number of trials, substituted for `{trials}` in stage arguments.
    #[serde(default = "one")]
    pub trials: u32,
    /// Default seed, substituted for `{seed}`.
    #[serde(default = "one_u64")]
    pub seed: u64,
    /// A running stage that sent no heartbeat for this long is hung, ms (default 300: three
    /// 100 ms heartbeat periods).
    #[serde(default = "heartbeat_timeout_ms")]
    pub heartbeat_timeout_ms: u64,
    /// Every stage must get the CPU, priority and memory lock the file gives it: one that
    /// cannot is refused before the pipeline starts (its `--check`), not run without them.
    /// What the robot's pipeline sets; `myoflow run --require-realtime` does the same.
    #[serde(default)]
    pub require_realtime: bool,
}

fn heartbeat_timeout_ms() -> u64 {
    300
}

fn three() -> u32 {
    3
}

fn hundred() -> u64 {
    100
}

fn one() -> u32 {
    1
}

fn one_u64() -> u64 {
    1
}

/// The stage programs myoflow ships, known by their binary's file name. The one place their
/// names are spelled: the in-process runner, the preflight, replay and the experiments ask
/// a stage for its kind instead of comparing strings, so a renamed binary is one edit here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    FakeHardware,
    Camera,
    Triangulation,
    Modifier,
    Converter,
    MotorDriver,
}

impl StageKind {
    /// Every kind, in pipeline order.
    pub const ALL: [StageKind; 6] = [
        StageKind::FakeHardware,
        StageKind::Camera,
        StageKind::Triangulation,
        StageKind::Modifier,
        StageKind::Converter,
        StageKind::MotorDriver,
    ];

    /// The binary's file name.
    pub const fn binary(self) -> &'static str {
        match self {
            StageKind::FakeHardware => "myoflow-fake-hardware",
            StageKind::Camera => "myoflow-camera",
            StageKind::Triangulation => "myoflow-triangulation",
            StageKind::Modifier => "myoflow-modifier",
            StageKind::Converter => "myoflow-converter",
            StageKind::MotorDriver => "myoflow-motor-driver",
        }
    }

    /// The kind of a stage's `binary` (a file name or a path); `None` for a program
    /// myoflow does not ship (the supervisor still runs it, with no in-process form).
    pub fn of_binary(binary: impl AsRef<Path>) -> Option<Self> {
        let name = binary.as_ref().file_name()?.to_str()?;
        Self::ALL.into_iter().find(|k| k.binary() == name)
    }
}

/// One `[[stage]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    pub name: String,
    pub binary: String,
    #[serde(default)]
    pub args: Vec<String>,
    /// Stages stop in increasing order; the motor driver should come last.
    #[serde(default)]
    pub stop_order: i32,
    pub cpu: Option<usize>,
    pub priority: Option<i32>,
    /// Lock the stage's memory (`mlockall`) when its loop starts: no page faults on the
    /// 1 kHz path.
    #[serde(default)]
    pub lock_memory: bool,
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Restarts allowed before the run fails.
    #[serde(default = "three")]
    pub max_restarts: u32,
    /// Wait before the first restart, ms (doubling per restart, at most [`MAX_BACKOFF`]).
    #[serde(default = "hundred")]
    pub backoff_ms: u64,
}

impl StageSpec {
    /// The stage's arguments with `{trials}` and `{seed}` replaced, as the stage is started
    /// with them.
    pub fn expanded_args(&self, trials: u32, seed: u64) -> Vec<String> {
        self.args
            .iter()
            .map(|a| {
                a.replace("{trials}", &trials.to_string())
                    .replace("{seed}", &seed.to_string())
            })
            .collect()
    }

    /// Wait before restart number `n` (1-based): `backoff_ms * 2^(n-1)`, capped at
    /// [`MAX_BACKOFF`] (or at `backoff_ms` when that is larger), so a stage that crashes at
    /// once does not spin but a one-off crash comes back quickly.
    pub fn backoff(&self, n: u32) -> Duration {
        let base = Duration::from_millis(self.backoff_ms);
        let cap = MAX_BACKOFF.max(base);
        let factor = 1u32 << n.saturating_sub(1).min(16);
        base.saturating_mul(factor).min(cap)
    }
}

/// A validated pipeline.
#[derive(Debug, Clone)]
pub struct Pipeline {
    pub file: PathBuf,
    pub section: PipelineSection,
    /// The stages in file order, the bridge stage (from the `[[bridge]]` sections) last.
    pub stages: Vec<StageSpec>,
    /// The file has `[[bridge]]` sections: it is one computer's part of a split pipeline.
    pub bridged: bool,
}

impl Pipeline {
    pub fn load(file: &Path) -> Result<Pipeline, PipelineError> {
        let text = std::fs::read_to_string(file).map_err(|source| PipelineError::Io {
            file: file.to_owned(),
            source,
        })?;
        let raw: RawFile = toml::from_str(&text).map_err(|e| PipelineError::Parse {
            file: file.to_owned(),
            message: match e.span() {
                Some(s) => {
                    let start = s.start.min(text.len());
                    let line = text[..start].matches('\n').count() + 1;
                    // The line itself names the field (serde's type errors do not).
                    let source = text.lines().nth(line - 1).unwrap_or("").trim();
                    format!("line {line} (`{source}`): {}", e.message().trim())
                }
                None => e.message().trim().to_owned(),
            },
        })?;
        let invalid = |item: String, problem: String| PipelineError::Invalid {
            file: file.to_owned(),
            item,
            problem,
        };
        myoflow_schema::ServiceName::new(&raw.pipeline.namespace)
            .map_err(|e| invalid("pipeline.namespace".into(), e.to_string()))?;
        if raw.stage.is_empty() {
            return Err(invalid("stage".into(), "the pipeline has no stages".into()));
        }
        let p = &raw.pipeline;
        if !HEARTBEAT_TIMEOUT_MS.contains(&p.heartbeat_timeout_ms) {
            return Err(invalid(
                "pipeline.heartbeat_timeout_ms".into(),
                format!(
                    "{} ms is outside {}..={} ms",
                    p.heartbeat_timeout_ms,
                    HEARTBEAT_TIMEOUT_MS.start(),
                    HEARTBEAT_TIMEOUT_MS.end()
                ),
            ));
        }
        let mut stages = raw.stage;
        let bridge = bridge_stage(&raw.pipeline.namespace, &raw.bridge)
            .map_err(|(item, problem)| invalid(item, problem))?;
        let bridged = bridge.is_some();
        stages.extend(bridge);
        let mut names = std::collections::BTreeSet::new();
        for s in &stages {
            check_stage(s).map_err(|(field, problem)| {
                invalid(format!("stage '{}': {field}", s.name), problem)
            })?;
            if !names.insert(s.name.as_str()) {
                return Err(invalid(
                    format!("stage '{}'", s.name),
                    "duplicate stage name".into(),
                ));
            }
            if s.name.is_empty() || s.name.len() > myoflow_schema::STAGE_NAME_LEN {
                return Err(invalid(
                    format!("stage '{}'", s.name),
                    format!(
                        "a stage name has 1 to {} bytes",
                        myoflow_schema::STAGE_NAME_LEN
                    ),
                ));
            }
        }
        Ok(Pipeline {
            file: file.to_owned(),
            section: raw.pipeline,
            stages,
            bridged,
        })
    }

    /// The first stage that runs `kind`'s binary.
    pub fn stage_of(&self, kind: StageKind) -> Option<&StageSpec> {
        self.stages
            .iter()
            .find(|s| StageKind::of_binary(&s.binary) == Some(kind))
    }

    /// The stage's restart policy as the clock allows: lockstep runs never restart (a
    /// restart cannot be deterministic).
    pub fn effective_policy(&self, stage: &StageSpec) -> RestartPolicy {
        match self.section.clock {
            ClockMode::Lockstep => RestartPolicy::Never,
            ClockMode::Realtime => stage.restart,
        }
    }

    /// Where a stage's binary is: a path as given if it has a slash, else next to the
    /// running `myoflow`, else the bare name for the PATH search.
    pub fn resolve_binary(&self, stage: &StageSpec) -> PathBuf {
        if stage.binary.contains('/') {
            return PathBuf::from(&stage.binary);
        }
        if let Ok(me) = std::env::current_exe()
            && let Some(dir) = me.parent()
        {
            let candidate = dir.join(&stage.binary);
            if candidate.is_file() {
                return candidate;
            }
        }
        PathBuf::from(&stage.binary)
    }
}

/// Value checks serde cannot express: (field, problem).
fn check_stage(s: &StageSpec) -> Result<(), (&'static str, String)> {
    myoflow_schema::ServiceName::new(&s.name).map_err(|e| ("name", e.to_string()))?;
    if s.binary.trim().is_empty() {
        return Err(("binary", "is empty".into()));
    }
    if let Some(p) = s.priority
        && !(1..=99).contains(&p)
    {
        return Err((
            "priority",
            format!("{p} is not a SCHED_FIFO priority (1..=99)"),
        ));
    }
    if let Some(c) = s.cpu
        && c >= libc::CPU_SETSIZE as usize
    {
        return Err(("cpu", format!("{c} is not a CPU number")));
    }
    if s.max_restarts > MAX_RESTARTS_LIMIT {
        return Err((
            "max_restarts",
            format!("{} is more than {MAX_RESTARTS_LIMIT}", s.max_restarts),
        ));
    }
    if s.backoff_ms > MAX_BACKOFF_MS {
        return Err((
            "backoff_ms",
            format!("{} ms is more than {MAX_BACKOFF_MS} ms", s.backoff_ms),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(backoff_ms: u64) -> StageSpec {
        StageSpec {
            name: "a".into(),
            binary: "b".into(),
            args: vec![],
            stop_order: 0,
            cpu: None,
            priority: None,
            lock_memory: false,
            restart: RestartPolicy::OnFailure,
            max_restarts: 3,
            backoff_ms,
        }
    }

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let s = spec(100);
        let ms = |n| s.backoff(n).as_millis();
        assert_eq!([ms(1), ms(2), ms(3), ms(4)], [100, 200, 400, 800]);
        assert_eq!(ms(7), 5000);
        assert_eq!(ms(40), 5000);
        assert_eq!(spec(9000).backoff(3).as_millis(), 9000);
        assert_eq!(spec(0).backoff(5).as_millis(), 0);
    }

    #[test]
    fn bridge_sections_become_one_bridge_stage() {
        let dir = std::env::temp_dir().join(format!("myoflow-bridge-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        let head = "[pipeline]\nname = \"v\"\nnamespace = \"lab-v\"\n\n[[stage]]\nname = \"camera\"\nbinary = \"myoflow-camera\"\n";
        let ok = write(
            "ok.toml",
            &format!(
                "{head}\n[[bridge]]\nservices = [\"targets\", \"heartbeat\"]\ndirection = \"out\"\nendpoint = \"tcp/0.0.0.0:7447\"\n\n[[bridge]]\nservices = [\"world_state\"]\ndirection = \"in\"\nendpoint = \"tcp/robot:7448\"\nremote_namespace = \"lab-c\"\n"
            ),
        );
        let p = Pipeline::load(&ok).unwrap();
        assert!(p.bridged);
        let b = p.stages.last().unwrap();
        assert_eq!(
            (b.name.as_str(), b.binary.as_str()),
            ("bridge-lab-v", BRIDGE_BINARY)
        );
        assert_eq!(
            b.args,
            [
                "--out",
                "targets,heartbeat=tcp/0.0.0.0:7447",
                "--in",
                "world_state=tcp/robot:7448",
                "--remote-namespace",
                "lab-c"
            ]
        );
        let bad = write(
            "bad.toml",
            &format!(
                "{head}\n[[bridge]]\nservices = [\"targets\"]\ndirection = \"out\"\nendpoint = \"tcp/a:1\"\nremote_namespace = \"x\"\n"
            ),
        );
        let e = Pipeline::load(&bad).unwrap_err().to_string();
        assert!(e.contains("bridge[0].remote_namespace"), "{e}");
        assert!(!Pipeline::load(&write("plain.toml", head)).unwrap().bridged);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn policies_restart_what_they_say() {
        use RestartPolicy::*;
        assert_eq!(
            [Never, OnFailure, Always].map(|p| (p.restarts(true), p.restarts(false))),
            [(false, false), (false, true), (true, true)]
        );
    }
}
