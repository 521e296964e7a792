//! `myoflow`: the command line of the pipeline and its supervisor, as a library.
//!
//! Everything the `myoflow` binary does lives here; `main.rs` only parses the command line
//! and hands it to [`run`]. A library so that the orchestrator's own tests (and the bench)
//! use its modules as a crate, e.g. `myoflow::record`, instead of compiling its source
//! files a second time.

pub mod calibrate_cmd;
pub mod deploy_cmd;
pub mod error_text;
#[cfg(feature = "fake")]
pub mod experiment;
pub mod inprocess;
pub mod lockstep;
pub mod model_cmd;
pub mod pipeline;
pub mod preflight;
pub mod record;
pub mod replay_cmd;
pub mod run_cmd;
#[cfg(feature = "fake")]
pub mod sim_cmd;
pub mod status_cmd;
pub mod supervise;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// The `myoflow` command line.
#[derive(Parser)]
#[command(
    name = "myoflow",
    version,
    about = "Zero-copy dataflow pipeline for a musculoskeletal humanoid"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Calibrate the eye cameras from chessboard images.
    #[command(subcommand)]
    Calibrate(calibrate_cmd::CalibrateCommand),
    /// Inspect and export a robot description.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// The paper's experiments on the fake-hardware pipeline: numbers, figures, report.
    #[cfg(feature = "fake")]
    #[command(subcommand)]
    Experiment(experiment::ExperimentCommand),
    /// Start every stage of a pipeline as its own process, stop them, summarise.
    Run(run_cmd::RunArgs),
    /// The fake hardware on its own: camera snapshots, motion tracking.
    #[cfg(feature = "fake")]
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
    /// Feed a lockstep recording into the stages from one on; check they reproduce it.
    Replay(replay_cmd::ReplayArgs),
    /// The running pipeline's stages: pids, health, rates, latencies, restarts (live).
    Status(status_cmd::StatusArgs),
    /// Install a pipeline on the robot computer: a systemd service for its supervisor.
    #[command(subcommand)]
    Deploy(deploy_cmd::DeployCommand),
}

/// Errors in what the user gave us (files, arguments): exit code 2, as for usage errors.
#[derive(Debug)]
pub struct InputError(pub anyhow::Error);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&error_text::one_line(&self.0))
    }
}

impl std::error::Error for InputError {}

/// Runs one `myoflow` command; its exit code: 0 done, 2 bad input ([`InputError`]), 1 any
/// other error (printed on stderr as one line).
pub fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Calibrate(cmd) => calibrate_cmd::run(cmd),
        Command::Model(cmd) => model_cmd::run(cmd),
        #[cfg(feature = "fake")]
        Command::Sim(cmd) => sim_cmd::run(cmd),
        Command::Run(args) => run_cmd::run(args),
        #[cfg(feature = "fake")]
        Command::Experiment(cmd) => experiment::run(cmd),
        Command::Replay(args) => replay_cmd::run(args),
        Command::Status(args) => status_cmd::run(args),
        Command::Deploy(cmd) => deploy_cmd::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_text::one_line(&e));
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
