//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::Parser;
use myoflow_runtime::StageArgs;
use std::path::PathBuf;

#[derive(Parser)]
#[command(about = "Antagonist and agonist modifier")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    #[arg(long)]
    pub robot: PathBuf,
    #[arg(long)]
    pub motion: PathBuf,
}
