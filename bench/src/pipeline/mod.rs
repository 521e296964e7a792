//! `myoflow-bench pipeline`: runs a real multi-process pipeline with `myoflow run --json` and
//! reads the runtime's own measurements back from the stages' closing summaries (hop latency
//! per input service, processing time, wake-up lateness, deadline misses).
//!
//! * [`analysis`]: the figures derived from a report (pure).
//! * [`output`]: the terminal table, the CSV of percentiles and the SVG breakdown.
//! * [`reference`]: a bare 1 kHz SCHED_FIFO loop beside the pipeline (`--reference-cpu`).

pub mod analysis;
pub mod output;
pub mod reference;

use crate::{Error, report};
use analysis::Analysis;
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// How the pipeline run is set up.
#[derive(Debug, Clone, Serialize)]
pub struct RunSettings {
    /// The pipeline file given to `myoflow run`.
    pub pipeline: PathBuf,
    /// Wall time of the run, s.
    pub duration_s: f64,
    /// The namespace the run uses (its own, so it never meets another pipeline).
    pub namespace: String,
    /// The `myoflow` binary.
    pub myoflow: PathBuf,
    /// Run the bare reference loop on this CPU during the pipeline run.
    pub reference_cpu: Option<usize>,
}

/// Everything `pipeline --json` prints and `pipeline.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct PipelineReport {
    pub settings: RunSettings,
    pub load_before: Option<[f64; 3]>,
    pub load_after: Option<[f64; 3]>,
    pub cpus_available: usize,
    /// CPU time the hypervisor took from each (virtual) CPU during the run, ms (/proc/stat
    /// "steal"; empty where not reported): a stolen vCPU stalls whatever runs on it, real-time
    /// priority or not, so deadline misses cannot go below what it causes.
    pub steal_ms_per_cpu: Vec<f64>,
    /// Device interrupts (the numbered lines of /proc/interrupts: disk, network, ...) each CPU
    /// took during the run: their handlers and soft interrupts run before any task, real-time
    /// or not, on that CPU.
    pub device_irqs_per_cpu: Vec<u64>,
    /// The bare 1 kHz loop beside the pipeline, if asked for: the machine's own floor.
    pub reference_loop: Option<reference::ReferenceLoop>,
    /// `myoflow run`'s failure, if it reported one (the figures are still those it printed).
    pub failure: Option<String>,
    pub leftover_shm_files: usize,
    #[serde(flatten)]
    pub analysis: Analysis,
}

/// SCHED_FIFO priority of the reference loop: that of the pipeline's 1 kHz stages.
pub const REFERENCE_PRIORITY: i32 = 80;

/// The `myoflow` binary next to this one (both in target/<profile>).
pub fn default_myoflow() -> Result<PathBuf, Error> {
    let exe =
        std::env::current_exe().map_err(|e| Error::io("finding this executable's folder", e))?;
    Ok(exe.with_file_name("myoflow"))
}

/// Runs `myoflow run PIPELINE --duration D --json --namespace NS` (stage output on this
/// process's stderr) and returns its report.
pub fn run_pipeline(settings: &RunSettings) -> Result<(Value, bool), Error> {
    if !settings.myoflow.is_file() {
        return Err(Error::Usage(format!(
            "{}: no myoflow binary (build it first: `cargo build --release`)",
            settings.myoflow.display()
        )));
    }
    let out = Command::new(&settings.myoflow)
        .arg("run")
        .arg(&settings.pipeline)
        .arg("--duration")
        .arg(settings.duration_s.to_string())
        .args(["--json", "--namespace", &settings.namespace])
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .output()
        .map_err(|e| Error::io(format!("starting {}", settings.myoflow.display()), e))?;
    let report: Value = serde_json::from_slice(&out.stdout).map_err(|e| Error::Report {
        problem: format!(
            "myoflow run {} ({}) printed no JSON report: {e}",
            settings.pipeline.display(),
            out.status
        ),
    })?;
    Ok((report, out.status.success()))
}

/// Runs the pipeline and derives the benchmark's figures.
pub fn measure(settings: &RunSettings) -> Result<PipelineReport, Error> {
    let load_before = report::load_average();
    let steal_before = steal_ticks();
    let irqs_before = device_irqs();
    let reference = settings
        .reference_cpu
        .map(|cpu| reference::start(cpu, REFERENCE_PRIORITY))
        .transpose()?;
    let run = run_pipeline(settings);
    let reference_loop = reference.map(reference::Running::finish).transpose()?;
    let (run, ok) = run?;
    let steal_after = steal_ticks();
    let irqs_after = device_irqs();
    if run["clock"].as_str() == Some("lockstep") {
        return Err(Error::Usage(format!(
            "{}: a lockstep pipeline: latencies need the real-time clock",
            settings.pipeline.display()
        )));
    }
    let mut failure = run["failure"].as_str().map(str::to_owned);
    if !ok && failure.is_none() {
        failure = Some("myoflow run exited with an error".into());
    }
    Ok(PipelineReport {
        settings: settings.clone(),
        load_before,
        load_after: report::load_average(),
        cpus_available: crate::transport::available_cpus(),
        steal_ms_per_cpu: steal_ms(&steal_before, &steal_after),
        device_irqs_per_cpu: if irqs_before.len() == irqs_after.len() {
            irqs_after
                .iter()
                .zip(&irqs_before)
                .map(|(a, b)| a.saturating_sub(*b))
                .collect()
        } else {
            Vec::new()
        },
        reference_loop,
        failure,
        leftover_shm_files: run["leftover_shm_files"].as_array().map_or(0, Vec::len),
        analysis: analysis::analyse(&run)?,
    })
}

/// The "steal" column (8th value) of every `cpuN` line of /proc/stat, clock ticks.
fn steal_ticks() -> Vec<u64> {
    let text = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    parse_steal(&text)
}

fn parse_steal(stat: &str) -> Vec<u64> {
    stat.lines()
        .filter(|l| l.starts_with("cpu") && !l.starts_with("cpu "))
        .filter_map(|l| l.split_whitespace().nth(8)?.parse().ok())
        .collect()
}

/// Per CPU, the device interrupts so far (empty where /proc/interrupts is not readable).
fn device_irqs() -> Vec<u64> {
    let text = std::fs::read_to_string("/proc/interrupts").unwrap_or_default();
    parse_device_irqs(&text)
}

/// Sums the per-CPU columns of the lines whose label is an IRQ number (the named lines, LOC,
/// RES, CAL, ..., are the kernel's own: timer ticks and inter-processor calls).
fn parse_device_irqs(text: &str) -> Vec<u64> {
    let mut lines = text.lines();
    let cpus = lines.next().map_or(0, |h| h.split_whitespace().count());
    let mut sums = vec![0u64; cpus];
    for line in lines {
        let mut fields = line.split_whitespace();
        let Some(label) = fields.next() else { continue };
        let Some(number) = label.strip_suffix(':') else {
            continue;
        };
        if number.parse::<u32>().is_err() {
            continue;
        }
        for (sum, count) in sums.iter_mut().zip(fields) {
            *sum += count.parse::<u64>().unwrap_or(0);
        }
    }
    sums
}

fn steal_ms(before: &[u64], after: &[u64]) -> Vec<f64> {
    // SAFETY: sysconf only reads a constant.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    if before.len() != after.len() {
        return Vec::new();
    }
    before
        .iter()
        .zip(after)
        .map(|(b, a)| a.saturating_sub(*b) as f64 * 1000.0 / hz)
        .collect()
}

/// Writes `pipeline.json`, `pipeline-hops.csv` and `pipeline-breakdown.svg` into `dir`.
pub fn write_outputs(dir: &Path, report: &PipelineReport) -> Result<Vec<PathBuf>, Error> {
    let io = |what: &Path, e| Error::io(format!("writing {}", what.display()), e);
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let json = dir.join("pipeline.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| Error::Report {
        problem: format!("serialising the report: {e}"),
    })?;
    std::fs::write(&json, text + "\n").map_err(|e| io(&json, e))?;
    let csv = dir.join("pipeline-hops.csv");
    std::fs::write(&csv, output::percentiles_csv(&report.analysis)).map_err(|e| io(&csv, e))?;
    let svg = dir.join("pipeline-breakdown.svg");
    output::breakdown_plot(&svg, &report.analysis)?;
    Ok(vec![json, csv, svg])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_is_the_eighth_value_of_each_cpu_line() {
        let stat = "cpu  10 0 5 100 1 0 2 9 0 0\ncpu0 5 0 2 50 1 0 1 4 0 0\n\
                    cpu1 5 0 3 50 0 0 1 5 0 0\nintr 12\n";
        assert_eq!(parse_steal(stat), [4, 5]);
        assert!(steal_ms(&[1], &[1, 2]).is_empty());
    }

    #[test]
    fn device_irqs_sum_the_numbered_lines_per_cpu() {
        let text = "           CPU0       CPU1
                    24:          1          0  IO-APIC   5-edge      ACPI:Ged
                    36:          0       1093  PCI-MSIX-0000:00:02.0   1-edge      virtio1-req.0
                    42:          5         39  PCI-MSIX-0000:00:04.0   2-edge      virtio3-tx
                    LOC:    4637912    6061777   Local timer interrupts
                    ERR:          0
";
        assert_eq!(parse_device_irqs(text), [6, 1132]);
    }
}
