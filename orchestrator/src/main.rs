//! `myoflow`, the binary: parses the command line and runs it with the `myoflow` library
//! (orchestrator/src/lib.rs), where every command and the supervisor live.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    myoflow::run(myoflow::Cli::parse())
}
