//! The smallest stage: echoes every `MuscleRef` as a `MuscleState` (same tick, seq, trace,
//! cycle and lengths), event-driven, until SIGINT/SIGTERM. Prints "ready" once subscribed and
//! the summary line when it stops.

use clap::Parser;
use myoflow_runtime::{Error, Keep, Schedule, Stage, StageArgs, print_summary};
use myoflow_schema::{MuscleRef, MuscleState, Service};
use std::io::Write;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "Echo MuscleRef as MuscleState (runtime test stage)")]
struct Cli {
    #[command(flatten)]
    stage: StageArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("myoflow-ping: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> Result<(), Error> {
    let mut stage = Stage::new(cli.stage.config("ping", Schedule::Event)?)?;
    let refs = stage.subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(64))?;
    let states = stage.publisher::<MuscleState>(Service::MuscleState)?;
    let input = stage.wake_on(&refs)?;
    let mut echoed = 0u64;
    println!("ready");
    let _ = std::io::stdout().flush();
    while let Some(wake) = stage.wait()? {
        if !wake.inputs.contains(input) {
            continue;
        }
        while let Some(r) = refs.take()? {
            let mut s = states.loan()?;
            s.header = r.header;
            s.header.publish_ns = stage.now_ns();
            s.trial = r.trial;
            s.count = r.count;
            s.cycle = r.cycle;
            s.antagonist_mask = r.antagonist_mask;
            s.length_m = r.length_ref_m;
            s.send()?;
            echoed += 1;
        }
    }
    print_summary(&stage, serde_json::json!({ "echoed": echoed }));
    Ok(())
}
