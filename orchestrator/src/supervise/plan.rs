//! What the supervisor starts: each stage's binary and full command line.

use crate::pipeline::{ClockMode, Pipeline, RestartPolicy, StageSpec};
use std::path::PathBuf;
use std::time::Duration;

/// One stage as it will be started: everything but `--restarts`.
#[derive(Debug, Clone)]
pub struct StagePlan {
    pub spec: StageSpec,
    /// Position in the pipeline file (the lockstep index).
    pub index: u32,
    pub binary: PathBuf,
    /// The file's arguments with `{trials}`/`{seed}` replaced, then `--namespace`,
    /// `--stage-name`, `--cpu`, `--priority`, `--lock-memory`, `--require-realtime` and
    /// (lockstep) `--lockstep-index`.
    pub args: Vec<String>,
    /// The restart policy as the clock allows (never in lockstep).
    pub policy: RestartPolicy,
}

impl StagePlan {
    /// The arguments of start number `restarts` (0 for the first start).
    pub fn args_for(&self, restarts: u32) -> Vec<String> {
        let mut a = self.args.clone();
        a.extend(["--restarts".to_owned(), restarts.to_string()]);
        a
    }
}

/// What the supervisor starts, in file order.
#[derive(Debug, Clone)]
pub struct Plan {
    pub namespace: String,
    pub lockstep: bool,
    /// No heartbeat for longer than this: the stage is hung.
    pub heartbeat_timeout: Duration,
    pub stages: Vec<StagePlan>,
}

impl Plan {
    /// The plan for `pipeline` under namespace `ns`, `binaries[i]` for stage `i`.
    pub fn new(
        pipeline: &Pipeline,
        binaries: &[PathBuf],
        ns: &str,
        trials: u32,
        seed: u64,
    ) -> Plan {
        let lockstep = pipeline.section.clock == ClockMode::Lockstep;
        let stages = pipeline
            .stages
            .iter()
            .zip(binaries)
            .enumerate()
            .map(|(i, (spec, bin))| {
                let mut args = spec.expanded_args(trials, seed);
                args.extend(["--namespace", ns, "--stage-name", &spec.name].map(String::from));
                // Lockstep: no pinning or priorities. Scheduling cannot change a lockstep
                // result, and pinning the 1 kHz stages of every pipeline to one CPU would
                // only serialise the lockstep runs of a test suite on it.
                if !lockstep {
                    if let Some(c) = spec.cpu {
                        args.extend(["--cpu".to_owned(), c.to_string()]);
                    }
                    if let Some(p) = spec.priority {
                        args.extend(["--priority".to_owned(), p.to_string()]);
                    }
                    if spec.lock_memory {
                        args.push("--lock-memory".to_owned());
                    }
                }
                if pipeline.section.require_realtime {
                    args.push("--require-realtime".to_owned());
                }
                if lockstep {
                    args.extend(["--lockstep-index".to_owned(), i.to_string()]);
                }
                StagePlan {
                    spec: spec.clone(),
                    index: i as u32,
                    binary: bin.clone(),
                    args,
                    policy: pipeline.effective_policy(spec),
                }
            })
            .collect();
        Plan {
            namespace: ns.to_owned(),
            lockstep,
            // Lockstep: the clock notices a stage that stops answering (and fails the run);
            // heartbeats that a loaded machine delays must not kill a deterministic run.
            heartbeat_timeout: if lockstep {
                Duration::from_millis(pipeline.section.heartbeat_timeout_ms.max(10_000))
            } else {
                Duration::from_millis(pipeline.section.heartbeat_timeout_ms)
            },
            stages,
        }
    }
}
