//! The pipeline file: which stages to start, with which binaries and arguments.
//!
//! ```toml
//! [pipeline]
//! name = "fake"
//! namespace = "fake"        # iceoryx2 services live under myoflow/<namespace>/
//! clock = "realtime"        # "lockstep" comes with the supervisor
//!
//! [[stage]]
//! name = "motor-driver"
//! binary = "myoflow-motor-driver"   # next to `myoflow`, else on PATH, or a path
//! args = ["--robot", "config/robots/kengoro-right-arm.toml"]
//! stop_order = 9                    # stopped after lower numbers (motor driver last)
//! cpu = 1                           # optional affinity
//! priority = 80                     # optional SCHED_FIFO priority
//! ```
//!
//! The supervisor appends `--namespace <ns> --stage-name <name>` (and `--cpu`,
//! `--priority` when given) to each stage's arguments.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A pipeline file that could not be used (names the file, item and problem).
pub use myoflow_model::FileError as PipelineError;

/// Clock of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// Periodic stages keep deadlines on the monotonic clock; the others wake on events.
    #[default]
    Realtime,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    pipeline: PipelineSection,
    stage: Vec<StageSpec>,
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
}

fn one() -> u32 {
    1
}

fn one_u64() -> u64 {
    1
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
}

/// A validated pipeline.
#[derive(Debug, Clone)]
pub struct Pipeline {
    pub file: PathBuf,
    pub section: PipelineSection,
    pub stages: Vec<StageSpec>,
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
                Some(s) => format!(
                    "line {}: {}",
                    text[..s.start.min(text.len())].matches('\n').count() + 1,
                    e.message().trim()
                ),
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
        let mut names = std::collections::BTreeSet::new();
        for s in &raw.stage {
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
            stages: raw.stage,
        })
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
