//! `myoflow-bench`: latency benchmarks of the myoflow pipeline.
//!
//! `myoflow-bench transport` measures one hop between two processes over every transport and
//! payload size, prints a table (or `--json`) and writes `.hgrm` files, `transport.json` and
//! SVG plots into `--out`. `myoflow-bench pipeline PIPELINE` runs the pipeline with
//! `myoflow run` and reports per-hop and end-to-end latency, processing, jitter and deadline
//! misses (table or `--json`; `pipeline.json`, a CSV and an SVG in `--out`).

use clap::{Args, Parser, Subcommand};
use myoflow_bench::report::{self, Settings, Summary, TransportReport};
use myoflow_bench::transport::{
    self, DEFAULT_SIZES, HopSpec, Kind, PeerMode, RunConfig, available_cpus, pin_current_thread,
};
use myoflow_bench::{Error, pipeline, plot};
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "myoflow-bench",
    version,
    about = "Latency benchmarks of the myoflow pipeline"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One hop as a ping-pong between two processes, every transport and payload size side by
    /// side: raw iceoryx2, the stage runtime, a Unix socket copy, a crossbeam channel.
    Transport(TransportArgs),
    /// The real multi-process pipeline in real time: each hop's latency, each stage's
    /// processing, end-to-end sums, the 1 kHz loop's jitter and deadline misses.
    Pipeline(PipelineArgs),
    /// The pong side of one measurement (started by `transport`).
    #[command(hide = true)]
    Pong(PongArgs),
}

#[derive(Args)]
struct TransportArgs {
    /// Payload sizes, bytes, comma-separated (at least 24: sequence number and timestamps).
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_SIZES)]
    sizes: Vec<usize>,
    /// Transports, comma-separated.
    #[arg(long, value_delimiter = ',', value_enum, default_values_t = Kind::ALL)]
    transports: Vec<Kind>,
    /// Most recorded round trips per transport and size (each gives two one-way hops).
    #[arg(long, default_value_t = 100_000)]
    iterations: u64,
    /// Unrecorded round trips before recording.
    #[arg(long, default_value_t = 1000)]
    warmup: u64,
    /// Seconds of recording per transport and size, whichever of this and --iterations ends
    /// first (0: no limit); the warm-up gets at most a quarter of it. Default 2: the Unix
    /// socket copy of a stereo frame takes ~1.2 ms a hop, and a ratio needs 1000 hops.
    #[arg(long, default_value_t = 2.0)]
    budget: f64,
    /// Output folder for the .hgrm files, transport.json and the SVG plots.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
    /// Print the report as JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Pin this process to CPU 0 and the pong side to CPU 1.
    #[arg(long)]
    pin: bool,
    /// Fill, echo and check every payload byte (adds copies to every transport).
    #[arg(long)]
    verify: bool,
}

#[derive(Args)]
struct PipelineArgs {
    /// The pipeline file (real-time clock), e.g. config/pipelines/fake-realtime.toml.
    pipeline: PathBuf,
    /// Seconds to run the pipeline.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Output folder for pipeline.json, pipeline-hops.csv and pipeline-breakdown.svg.
    #[arg(long, default_value = "out/bench/pipeline")]
    out: PathBuf,
    /// Print the report as JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// The myoflow binary (default: next to this one; build with `cargo build --release`).
    #[arg(long)]
    myoflow: Option<PathBuf>,
    /// Also run a bare 1 kHz SCHED_FIFO loop on this CPU during the run: the deadline misses
    /// the machine itself causes (a floor for the pipeline's 1 kHz stages).
    #[arg(long)]
    reference_cpu: Option<usize>,
}

#[derive(Args)]
struct PongArgs {
    #[arg(long, value_enum)]
    kind: Kind,
    #[arg(long)]
    size: usize,
    #[arg(long)]
    tag: String,
    #[arg(long)]
    verify: bool,
    #[arg(long, default_value_t = 0)]
    port: u16,
    #[arg(long)]
    cpu: Option<usize>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Transport(args) => run_transport(args),
        Command::Pipeline(args) => run_pipeline(args),
        Command::Pong(args) => transport::serve_process(
            &HopSpec {
                kind: args.kind,
                size: args.size,
                tag: args.tag.clone(),
                verify: args.verify,
                port: args.port,
            },
            args.cpu,
        )
        .map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("myoflow-bench: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_transport(args: &TransportArgs) -> Result<ExitCode, Error> {
    if !(args.budget.is_finite() && args.budget >= 0.0) {
        return Err(Error::Usage(format!(
            "--budget {}: must be a number of seconds >= 0",
            args.budget
        )));
    }
    if args.sizes.is_empty() || args.transports.is_empty() {
        return Err(Error::Usage(
            "nothing to measure: no sizes or no transports".into(),
        ));
    }
    for &size in &args.sizes {
        HopSpec::new(Kind::Socket, size, false).check()?;
    }
    let exe = std::env::current_exe()
        .map_err(|e| Error::io("finding this executable (the pong side)", e))?;
    // Before pinning: afterwards this process sees only its own CPU.
    let cpus_available = available_cpus();
    let cpus = if args.pin {
        if cpus_available >= 2 {
            pin_current_thread(0)?;
            Some([0, 1])
        } else {
            eprintln!("warning: --pin needs two CPUs, running unpinned");
            None
        }
    } else {
        None
    };
    let cfg = RunConfig {
        warmup: args.warmup,
        iterations: args.iterations,
        budget_ns: (args.budget * 1e9) as u64,
        peer: PeerMode::Process(exe),
        cpus,
    };
    let load_before = report::load_average();
    let started = Instant::now();
    let (mut results, mut failures) = (Vec::new(), Vec::new());
    'sizes: for &size in &args.sizes {
        eprintln!("{} B:", plot::thousands(size));
        for &kind in &args.transports {
            if myoflow_runtime::termination_requested() {
                failures.push("interrupted: the remaining measurements were not run".into());
                break 'sizes;
            }
            let spec = HopSpec::new(kind, size, args.verify);
            match transport::measure(&spec, &cfg) {
                Ok(r) => {
                    let s = Summary::of(&r);
                    eprintln!(
                        "  {:<26} p50 {:>9} us  p99 {:>9} us  ({} round trips)",
                        kind.label(),
                        report::us(s.p50_ns),
                        report::us(s.p99_ns),
                        r.round_trips
                    );
                    results.push(r);
                }
                Err(e) => {
                    eprintln!("  {:<26} FAILED: {e}", kind.label());
                    failures.push(format!("{} at {size} B: {e}", kind.name()));
                }
            }
            let left = transport::leftovers(&spec);
            if !left.is_empty() {
                failures.push(format!(
                    "{} at {size} B left iceoryx2 files: {left:?}",
                    kind.name()
                ));
            }
        }
    }
    let mut transports = args.transports.clone();
    transports.dedup();
    let report = TransportReport {
        method: report::METHOD,
        settings: Settings {
            sizes: args.sizes.clone(),
            transports: transports.iter().map(|k| k.name()).collect(),
            iterations: args.iterations,
            warmup: args.warmup,
            budget_s: args.budget,
            pinned_cpus: cpus,
            cpus_available,
            verify: args.verify,
        },
        load_before,
        load_after: report::load_average(),
        duration_s: started.elapsed().as_secs_f64(),
        ratios: report::ratios(&results),
        results: results.iter().map(Summary::of).collect(),
        failures,
    };
    let written = report::write_outputs(&args.out, &results, &report)?;
    finish(
        &report,
        args.json,
        |e| Error::Histogram {
            what: "report".into(),
            detail: e.to_string(),
        },
        || report.table(),
        &format!(
            "{} files in {} (hgrm/, transport.json, transport-*.svg)",
            written.len(),
            args.out.display()
        ),
        report.failures.is_empty(),
    )
}

fn run_pipeline(args: &PipelineArgs) -> Result<ExitCode, Error> {
    if !(args.duration.is_finite() && args.duration > 0.0) {
        return Err(Error::Usage(format!(
            "--duration {}: must be a positive number of seconds",
            args.duration
        )));
    }
    let settings = pipeline::RunSettings {
        pipeline: args.pipeline.clone(),
        duration_s: args.duration,
        namespace: format!("bench-{}", std::process::id()),
        myoflow: match &args.myoflow {
            Some(p) => p.clone(),
            None => pipeline::default_myoflow()?,
        },
        reference_cpu: args.reference_cpu,
    };
    let report = pipeline::measure(&settings)?;
    let written = pipeline::write_outputs(&args.out, &report)?;
    finish(
        &report,
        args.json,
        |e| Error::Report {
            problem: format!("serialising the report: {e}"),
        },
        || report.table(),
        &format!(
            "{} files in {} (pipeline.json, pipeline-hops.csv, pipeline-breakdown.svg)",
            written.len(),
            args.out.display()
        ),
        report.failure.is_none(),
    )
}

/// Ends a measuring command: prints `report` as pretty JSON with `--json` (`json_error`
/// names a failure to serialise it), else its `table` and the line saying where the `files`
/// went; a run that was not `ok` exits with failure.
fn finish(
    report: &impl Serialize,
    json: bool,
    json_error: impl FnOnce(serde_json::Error) -> Error,
    table: impl FnOnce() -> String,
    files: &str,
    ok: bool,
) -> Result<ExitCode, Error> {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(report).map_err(json_error)?
        );
    } else {
        print!("{}", table());
        println!("\n{files}");
    }
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
