//! `myoflow`: the command line of the pipeline (and, in later issues, its supervisor).

mod calibrate_cmd;
mod deploy_cmd;
mod error_text;
#[cfg(feature = "fake")]
mod experiment;
mod inprocess;
mod lockstep;
mod model_cmd;
mod pipeline;
mod preflight;
mod record;
mod replay_cmd;
mod run_cmd;
#[cfg(feature = "fake")]
mod sim_cmd;
mod status_cmd;
mod supervise;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "myoflow",
    version,
    about = "Zero-copy dataflow pipeline for a musculoskeletal humanoid"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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

fn main() -> ExitCode {
    let cli = Cli::parse();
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
