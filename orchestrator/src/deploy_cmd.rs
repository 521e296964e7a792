//! `myoflow deploy systemd PIPELINE -o DIR`: a systemd service that runs the supervisor for
//! one pipeline on the robot computer, and the note that says how to install it.
//!
//! What the unit must get right, and why:
//! - `KillMode=mixed`: `systemctl stop` sends SIGTERM to the supervisor alone, which stops the
//!   stages in the pipeline's `stop_order` (the motor driver last, after commanding offset
//!   tension). The default (`control-group`) would signal every stage at once, so the
//!   motor driver could stop while the converter still commands it, or before it.
//! - `LimitRTPRIO`, `LimitMEMLOCK`, `CAP_SYS_NICE`, `CAP_IPC_LOCK`: what SCHED_FIFO and
//!   `mlockall` need, and `--require-realtime`, so that a stage that does not get them is
//!   refused at start instead of running at normal priority unnoticed.
//! - `Restart=on-failure`: the supervisor restarts stages itself; systemd restarts the
//!   supervisor when the whole run fails.

use crate::InputError;
use crate::pipeline::{ClockMode, Pipeline};
use anyhow::{Context, Result, anyhow};
use clap::{Args, Subcommand};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum DeployCommand {
    /// Write a systemd service for a real-time pipeline, with its install note.
    Systemd(SystemdArgs),
}

#[derive(Args)]
pub struct SystemdArgs {
    /// The pipeline file the service runs (clock = "realtime").
    pub pipeline: PathBuf,
    /// Folder to write the unit and INSTALL.md into (created if missing).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The folder the pipeline's relative paths (robot, motion, calibration files) are
    /// taken from; default: the current one.
    #[arg(long)]
    pub workdir: Option<PathBuf>,
    /// Run as this user (given CAP_SYS_NICE and CAP_IPC_LOCK, and the video group for the
    /// cameras) instead of root.
    #[arg(long)]
    pub user: Option<String>,
    /// More arguments for `myoflow run` (e.g. `--trials 10`), after `--`.
    #[arg(last = true)]
    pub run_args: Vec<String>,
}

pub fn run(cmd: DeployCommand) -> Result<()> {
    match cmd {
        DeployCommand::Systemd(args) => systemd(&args),
    }
}

fn input(e: impl Into<anyhow::Error>) -> anyhow::Error {
    InputError(e.into()).into()
}

fn systemd(args: &SystemdArgs) -> Result<()> {
    let pipeline = Pipeline::load(&args.pipeline).map_err(input)?;
    if pipeline.section.clock == ClockMode::Lockstep {
        return Err(input(anyhow!(
            "{}: clock = \"lockstep\" is the simulated clock of tests; a service on the robot \
             runs a clock = \"realtime\" pipeline",
            args.pipeline.display()
        )));
    }
    let abs = |p: &Path, what: &str| {
        std::fs::canonicalize(p).map_err(|e| input(anyhow!("{what} {}: {e}", p.display())))
    };
    let pipeline_file = abs(&args.pipeline, "pipeline file")?;
    let workdir = abs(
        args.workdir.as_deref().unwrap_or_else(|| Path::new(".")),
        "--workdir",
    )?;
    let myoflow = std::env::current_exe().context("finding this myoflow binary")?;
    let mut missing = Vec::new();
    for s in &pipeline.stages {
        let bin = pipeline.resolve_binary(s);
        if !bin.is_file() {
            missing.push(format!("stage '{}': {}", s.name, bin.display()));
        }
    }
    if !missing.is_empty() {
        return Err(input(anyhow!(
            "{}: the service would start stage binaries that are not next to {} (build them: \
             cargo build --release --no-default-features for the robot): {}",
            args.pipeline.display(),
            myoflow.display(),
            missing.join(", ")
        )));
    }
    let name = format!("myoflow-{}", pipeline.section.name);
    let unit = unit_text(
        &pipeline,
        &myoflow,
        &pipeline_file,
        &workdir,
        args.user.as_deref(),
        &args.run_args,
    );
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let unit_file = args.output.join(format!("{name}.service"));
    std::fs::write(&unit_file, unit).with_context(|| format!("writing {}", unit_file.display()))?;
    let note_file = args.output.join("INSTALL.md");
    std::fs::write(&note_file, install_note(&pipeline, &name, &pipeline_file))
        .with_context(|| format!("writing {}", note_file.display()))?;
    println!("wrote {} and {}", unit_file.display(), note_file.display());
    Ok(())
}

/// The unit file. Paths are absolute: systemd resolves nothing against a working folder.
fn unit_text(
    pipeline: &Pipeline,
    myoflow: &Path,
    pipeline_file: &Path,
    workdir: &Path,
    user: Option<&str>,
    run_args: &[String],
) -> String {
    let mut stops: Vec<_> = pipeline.stages.iter().collect();
    stops.sort_by_key(|s| s.stop_order);
    let order: Vec<&str> = stops.iter().map(|s| s.name.as_str()).collect();
    let mut exec = format!(
        "{} run {} --require-realtime",
        quote(myoflow),
        quote(pipeline_file)
    );
    for a in run_args {
        let _ = write!(exec, " {}", quote_str(a));
    }
    let mut u = String::new();
    let _ = writeln!(
        u,
        "# Written by `myoflow deploy systemd {}`.\n\
         # The supervisor stops the stages in stop_order on SIGTERM: {}.\n\
         [Unit]\n\
         Description=myoflow pipeline {} ({})\n\
         After=local-fs.target\n\
         \n\
         [Service]\n\
         Type=simple",
        pipeline.file.display(),
        order.join(", "),
        pipeline.section.name,
        pipeline_file.display(),
    );
    if let Some(user) = user {
        let _ = writeln!(
            u,
            "User={user}\n\
             SupplementaryGroups=video\n\
             # SCHED_FIFO and mlockall for a user that is not root; inherited by every stage.\n\
             AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK"
        );
    }
    let _ = writeln!(
        u,
        "WorkingDirectory={}\n\
         ExecStart={exec}\n\
         Restart=on-failure\n\
         RestartSec=2\n\
         # SIGTERM to the supervisor only: it stops the stages in order, motor driver last.\n\
         KillMode=mixed\n\
         KillSignal=SIGTERM\n\
         TimeoutStopSec=15\n\
         # Real-time priorities (SCHED_FIFO 1..99) and locked memory for the 1 kHz stages.\n\
         LimitRTPRIO=99\n\
         LimitMEMLOCK=infinity\n\
         # iceoryx2 keeps its segments in /dev/shm and its state in /tmp/iceoryx2, shared by\n\
         # every stage and `myoflow status`: no private /tmp.\n\
         PrivateTmp=no\n\
         Environment=RUST_BACKTRACE=1\n\
         \n\
         [Install]\n\
         WantedBy=multi-user.target",
        workdir.display()
    );
    u
}

fn quote(p: &Path) -> String {
    quote_str(&p.display().to_string())
}

/// systemd's quoting: double quotes, with `\` and `"` escaped, for words with spaces.
fn quote_str(s: &str) -> String {
    if !s.is_empty() && !s.contains([' ', '"', '\\', '\t', '\'']) {
        return s.to_owned();
    }
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

fn install_note(pipeline: &Pipeline, name: &str, pipeline_file: &Path) -> String {
    let realtime: Vec<String> = pipeline
        .stages
        .iter()
        .filter(|s| s.priority.is_some() || s.cpu.is_some() || s.lock_memory)
        .map(|s| {
            let mut parts = Vec::new();
            if let Some(c) = s.cpu {
                parts.push(format!("CPU {c}"));
            }
            if let Some(p) = s.priority {
                parts.push(format!("SCHED_FIFO {p}"));
            }
            if s.lock_memory {
                parts.push("locked memory".to_owned());
            }
            format!("- `{}`: {}", s.name, parts.join(", "))
        })
        .collect();
    format!(
        "# Installing `{name}.service`\n\
         \n\
         The service runs `myoflow run {}` as the robot's supervisor: it starts every stage,\n\
         restarts the ones that fail, and on `systemctl stop` stops them in `stop_order`, the\n\
         motor driver last after commanding offset tension.\n\
         \n\
         1. Build the robot binaries, without the simulator, and keep them where the unit's\n\
            `ExecStart` points (the stage binaries next to `myoflow`):\n\
            `cargo build --release --no-default-features -p myoflow -p myoflow-camera \\\n\
            -p myoflow-triangulation -p myoflow-modifier -p myoflow-converter -p myoflow-motor-driver`\n\
         2. Calibrate the eye cameras (`myoflow calibrate stereo`) and point the pipeline's\n\
            `--calibration` at the result.\n\
         3. Install and start:\n\
            ```sh\n\
            sudo cp {name}.service /etc/systemd/system/\n\
            sudo systemctl daemon-reload\n\
            sudo systemctl enable --now {name}.service\n\
            journalctl -u {name} -f          # the supervisor's and the stages' output\n\
            myoflow status --namespace {}    # the stages live\n\
            ```\n\
         \n\
         The unit passes `--require-realtime`: a stage whose CPU, priority or memory lock\n\
         cannot be applied is refused before anything starts (see the journal), instead of\n\
         running without them. The real-time stages of this pipeline:\n\
         \n\
         {}\n\
         \n\
         For a kernel with `PREEMPT_RT`, also isolate the control CPUs (`isolcpus=`,\n\
         `nohz_full=`, `rcu_nocbs=` on the kernel command line) so that nothing else runs there.\n",
        pipeline_file.display(),
        pipeline.section.namespace,
        if realtime.is_empty() {
            "- none (no stage sets cpu, priority or lock_memory)".to_owned()
        } else {
            realtime.join("\n")
        }
    )
}

#[cfg(test)]
mod tests {
    use super::quote_str;

    #[test]
    fn words_with_spaces_or_quotes_are_quoted_for_systemd() {
        assert_eq!(
            quote_str("/opt/myoflow/bin/myoflow"),
            "/opt/myoflow/bin/myoflow"
        );
        assert_eq!(quote_str("/opt/my flow/x"), "\"/opt/my flow/x\"");
        assert_eq!(quote_str("a\"b"), "\"a\\\"b\"");
        assert_eq!(quote_str(""), "\"\"");
    }
}
