//! The transport benchmark's results as a person reads them (a table, the ratios the project's
//! targets are stated in) and as a machine reads them (JSON), and the files of a run.

use crate::transport::{HopResult, Kind};
use crate::{Error, hgrm, plot};
use serde::Serialize;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// How the latencies were taken (also in the JSON).
pub const METHOD: &str = "one-way: receiver's CLOCK_MONOTONIC on receipt minus the sender's \
    just before it loans or writes the message (one system-wide clock on Linux); both hops of \
    every ping-pong round trip recorded, warm-up excluded";

/// The payload sizes the targets name.
pub const FRAME_BYTES: usize = 3_110_400;
pub const SMALL_BYTES: usize = 64;

/// One transport at one size.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub transport: &'static str,
    pub label: &'static str,
    pub busy_poll: bool,
    pub size_bytes: usize,
    pub round_trips: u64,
    /// Recorded one-way hops (two per round trip).
    pub hops: u64,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
    pub mean_ns: f64,
    /// Median round trip, ns (about two hops plus the pong's turnaround: a cross-check).
    pub rtt_p50_ns: u64,
    /// Messages per second with one in flight.
    pub msgs_per_s: f64,
    /// The `.hgrm` file of the hop latencies, relative to the output folder.
    pub hgrm: String,
}

impl Summary {
    pub fn of(r: &HopResult) -> Summary {
        let h = &r.hops;
        Summary {
            transport: r.kind.name(),
            label: r.kind.label(),
            busy_poll: r.kind.busy_poll(),
            size_bytes: r.size,
            round_trips: r.round_trips,
            hops: h.len(),
            p50_ns: h.value_at_quantile(0.5),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            max_ns: h.max(),
            mean_ns: h.mean(),
            rtt_p50_ns: r.rtt.value_at_quantile(0.5),
            msgs_per_s: r.msgs_per_s(),
            hgrm: hgrm_name(r.kind, r.size),
        }
    }
}

fn hgrm_name(kind: Kind, size: usize) -> String {
    format!("hgrm/{}-{size}.hgrm", kind.name())
}

/// A ratio of two medians, with the project's target when it has one.
#[derive(Debug, Clone, Serialize)]
pub struct Ratio {
    /// What is compared.
    pub what: String,
    /// Payload size, bytes (of the numerator for size ratios).
    pub size_bytes: usize,
    pub numerator: String,
    pub denominator: String,
    pub numerator_p50_ns: u64,
    pub denominator_p50_ns: u64,
    pub value: f64,
    /// The target, e.g. "<= 1.3".
    pub target: Option<String>,
    /// Whether the target is met; `None` without a target or when a side has too few hops
    /// (or a zero median) to judge by (see `note`).
    pub met: Option<bool>,
    /// Why a ratio with a target has no verdict.
    pub note: Option<String>,
}

/// Fewer one-way hops than this on either side make a median too noisy to judge a target
/// by (a loaded machine can leave a busy-poll row with a few dozen hops of 4 ms slices).
pub const MIN_HOPS_FOR_VERDICT: u64 = 1000;

enum Goal {
    AtMost(f64),
    AtLeast(f64),
}

fn ratio(
    what: String,
    size: usize,
    (num_name, (num, num_hops)): (String, (u64, u64)),
    (den_name, (den, den_hops)): (String, (u64, u64)),
    goal: Option<Goal>,
) -> Ratio {
    let value = num as f64 / den.max(1) as f64;
    let (target, mut met) = match goal {
        Some(Goal::AtMost(x)) => (Some(format!("<= {x}")), Some(value <= x)),
        Some(Goal::AtLeast(x)) => (Some(format!(">= {x}")), Some(value >= x)),
        None => (None, None),
    };
    let hops = num_hops.min(den_hops);
    let note = if target.is_none() {
        None
    } else if num == 0 || den == 0 {
        met = None;
        Some("a zero median: no verdict".to_owned())
    } else if hops < MIN_HOPS_FOR_VERDICT {
        met = None;
        Some(format!(
            "only {hops} hops (< {MIN_HOPS_FOR_VERDICT}): no verdict"
        ))
    } else {
        None
    };
    Ratio {
        what,
        size_bytes: size,
        numerator: num_name,
        denominator: den_name,
        numerator_p50_ns: num,
        denominator_p50_ns: den,
        value,
        target,
        met,
        note,
    }
}

/// The median one-way latency, ns, and the number of hops it is over.
fn p50(results: &[HopResult], kind: Kind, size: usize) -> Option<(u64, u64)> {
    results
        .iter()
        .find(|r| r.kind == kind && r.size == size)
        .map(|r| (r.hops.value_at_quantile(0.5), r.hops.len()))
}

/// The ratios of the targets, on the medians: runtime / raw iceoryx2 in the same mode
/// at each size (target <= 1.3), socket / iceoryx2 at each size (target >= 20 at one stereo
/// frame; against the raw event mode, which sleeps in the kernel as the socket does, and the
/// raw busy-poll mode), and 3,110,400 B / 64 B for every iceoryx2 transport (target <= 1.3).
pub fn ratios(results: &[HopResult]) -> Vec<Ratio> {
    let mut sizes: Vec<usize> = results.iter().map(|r| r.size).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut out = Vec::new();
    for rt in [Kind::RuntimePoll, Kind::RuntimeEvent] {
        let Some(raw) = rt.raw_counterpart() else {
            continue;
        };
        for &size in &sizes {
            if let (Some(a), Some(b)) = (p50(results, rt, size), p50(results, raw, size)) {
                out.push(ratio(
                    format!("{} / {}", rt.label(), raw.label()),
                    size,
                    (rt.name().into(), a),
                    (raw.name().into(), b),
                    Some(Goal::AtMost(1.3)),
                ));
            }
        }
    }
    for raw in [Kind::RawEvent, Kind::RawPoll] {
        for &size in &sizes {
            if let (Some(a), Some(b)) = (p50(results, Kind::Socket, size), p50(results, raw, size))
            {
                out.push(ratio(
                    format!("{} / {}", Kind::Socket.label(), raw.label()),
                    size,
                    (Kind::Socket.name().into(), a),
                    (raw.name().into(), b),
                    (size == FRAME_BYTES).then_some(Goal::AtLeast(20.0)),
                ));
            }
        }
    }
    for kind in Kind::ALL.into_iter().filter(|k| k.is_iceoryx2()) {
        if let (Some(a), Some(b)) = (
            p50(results, kind, FRAME_BYTES),
            p50(results, kind, SMALL_BYTES),
        ) {
            out.push(ratio(
                format!("{}: {FRAME_BYTES} B / {SMALL_BYTES} B", kind.label()),
                FRAME_BYTES,
                (format!("{} @ {FRAME_BYTES} B", kind.name()), a),
                (format!("{} @ {SMALL_BYTES} B", kind.name()), b),
                Some(Goal::AtMost(1.3)),
            ));
        }
    }
    out
}

/// How the run was set up.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub sizes: Vec<usize>,
    pub transports: Vec<&'static str>,
    pub iterations: u64,
    pub warmup: u64,
    pub budget_s: f64,
    /// CPUs of the ping and pong side, if pinned.
    pub pinned_cpus: Option<[usize; 2]>,
    pub cpus_available: usize,
    pub verify: bool,
}

/// Everything `transport --json` prints and `transport.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct TransportReport {
    pub method: &'static str,
    pub settings: Settings,
    /// /proc/loadavg (1, 5, 15 min) before and after the run: other load skews latencies.
    pub load_before: Option<[f64; 3]>,
    pub load_after: Option<[f64; 3]>,
    pub duration_s: f64,
    pub results: Vec<Summary>,
    pub ratios: Vec<Ratio>,
    /// Measurements that failed, with the reason.
    pub failures: Vec<String>,
}

/// The load averages of the machine, if readable.
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|w| w.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

/// Microseconds with a precision that suits the magnitude.
pub fn us(ns: u64) -> String {
    let v = ns as f64 / 1000.0;
    if v < 10.0 {
        format!("{v:.3}")
    } else if v < 1000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

impl TransportReport {
    /// The terminal table: one block per size, then the ratios.
    pub fn table(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(t, "one hop ({METHOD})");
        let _ = writeln!(
            t,
            "{:<26} {:>10} {:>10} {:>10} {:>10} {:>10} {:>11} {:>8}",
            "transport", "size B", "p50 us", "p99 us", "p99.9 us", "max us", "msgs/s", "hops"
        );
        let mut last_size = None;
        for s in &self.results {
            if last_size.is_some_and(|l| l != s.size_bytes) {
                t.push('\n');
            }
            last_size = Some(s.size_bytes);
            let _ = writeln!(
                t,
                "{:<26} {:>10} {:>10} {:>10} {:>10} {:>10} {:>11.0} {:>8}",
                s.label,
                s.size_bytes,
                us(s.p50_ns),
                us(s.p99_ns),
                us(s.p999_ns),
                us(s.max_ns),
                s.msgs_per_s,
                s.hops
            );
        }
        let _ = writeln!(t, "\nratios of the medians");
        let _ = writeln!(
            t,
            "{:<66} {:>10} {:>8} {:>8}",
            "ratio", "size B", "value", "target"
        );
        for r in &self.ratios {
            let verdict = match (r.met, &r.note) {
                (Some(true), _) => " met".to_owned(),
                (Some(false), _) => " MISSED".to_owned(),
                (None, Some(note)) => format!(" ({note})"),
                (None, None) => String::new(),
            };
            let _ = writeln!(
                t,
                "{:<66} {:>10} {:>8.2} {:>8}{verdict}",
                r.what,
                r.size_bytes,
                r.value,
                r.target.as_deref().unwrap_or("")
            );
        }
        for f in &self.failures {
            let _ = writeln!(t, "FAILED: {f}");
        }
        if let (Some(a), Some(b)) = (self.load_before, self.load_after) {
            let _ = writeln!(
                t,
                "\nload average before {:.2}, after {:.2} on {} CPUs{}; {:.1} s",
                a[0],
                b[0],
                self.settings.cpus_available,
                match self.settings.pinned_cpus {
                    Some([p, q]) => format!(", ping pinned to CPU {p}, pong to CPU {q}"),
                    None => ", unpinned".into(),
                },
                self.duration_s
            );
        }
        t
    }
}

/// Writes the `.hgrm` files, `transport.json` and the SVG plots into `dir`; returns the
/// files written.
pub fn write_outputs(
    dir: &Path,
    results: &[HopResult],
    report: &TransportReport,
) -> Result<Vec<PathBuf>, Error> {
    let io = |what: &Path, e| Error::io(format!("writing {}", what.display()), e);
    std::fs::create_dir_all(dir.join("hgrm")).map_err(|e| io(dir, e))?;
    let mut written = Vec::new();
    for r in results {
        let path = dir.join(hgrm_name(r.kind, r.size));
        std::fs::write(&path, hgrm::percentile_distribution(&r.hops, 1000.0))
            .map_err(|e| io(&path, e))?;
        written.push(path);
    }
    let json = dir.join("transport.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| Error::Histogram {
        what: "report".into(),
        detail: e.to_string(),
    })?;
    std::fs::write(&json, text + "\n").map_err(|e| io(&json, e))?;
    written.push(json);
    written.extend(plot::transport_plots(dir, results)?);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::latency_histogram;

    fn result(kind: Kind, size: usize, p50_ns: u64) -> HopResult {
        let mut hops = latency_histogram().unwrap();
        hops.record_n(p50_ns, 2 * MIN_HOPS_FOR_VERDICT).unwrap();
        HopResult {
            kind,
            size,
            rtt: hops.clone(),
            hops,
            round_trips: 5,
            elapsed_ns: 1000,
        }
    }

    #[test]
    fn ratios_pair_runtime_with_raw_and_frame_with_small() {
        let results = vec![
            result(Kind::RawPoll, 64, 1000),
            result(Kind::RuntimePoll, 64, 1400),
            result(Kind::RawPoll, FRAME_BYTES, 1100),
            result(Kind::RuntimePoll, FRAME_BYTES, 1200),
            result(Kind::Socket, FRAME_BYTES, 30_000),
        ];
        let r = ratios(&results);
        let find = |num: &str, den: &str| {
            r.iter()
                .find(|x| x.numerator == num && x.denominator == den)
                .unwrap_or_else(|| panic!("{num}/{den} in {r:?}"))
        };
        let rt64 = r
            .iter()
            .find(|x| x.numerator == "rt-poll" && x.size_bytes == 64)
            .unwrap();
        assert!((rt64.value - 1.4).abs() < 0.01);
        assert_eq!(rt64.met, Some(false));
        let sock = find("uds", "raw-poll");
        assert!((sock.value - 30_000.0 / 1100.0).abs() < 0.1);
        assert_eq!(sock.met, Some(true));
        let flat = find("raw-poll @ 3110400 B", "raw-poll @ 64 B");
        assert_eq!(flat.met, Some(true));
        // No event-mode results: no event-mode ratios.
        assert!(r.iter().all(|x| !x.numerator.contains("event")));
    }

    #[test]
    fn a_row_with_too_few_hops_gets_no_verdict() {
        let mut few = result(Kind::RuntimePoll, 64, 5_000);
        few.hops = latency_histogram().unwrap();
        few.hops.record_n(5_000, 90).unwrap();
        let r = ratios(&[result(Kind::RawPoll, 64, 1000), few]);
        let rt = r.iter().find(|x| x.numerator == "rt-poll").unwrap();
        assert_eq!(rt.met, None, "{rt:?}");
        assert!(
            rt.note.as_deref().unwrap().contains("only 90 hops"),
            "{rt:?}"
        );
    }
}
