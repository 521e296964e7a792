//! The pipeline benchmark as a person reads it: the terminal table, a CSV of the hop
//! percentiles (the summaries carry percentiles, not whole histograms) and an SVG of hop
//! latency and consumer processing per link.

use super::PipelineReport;
use super::analysis::{Analysis, ChainSum, Hop};
use crate::Error;
use crate::report::us;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt::Write;
use std::path::Path;

/// The 1 kHz loop's target: missed deadlines below this fraction of the deadlines.
pub const MISS_TARGET: f64 = 0.001;

fn percent(x: f64) -> String {
    format!("{:.3} %", 100.0 * x)
}

fn chain_lines(t: &mut String, c: &ChainSum) {
    let _ = writeln!(
        t,
        "{}: p50 {} us, p99 <= {} us (sum of p99s: an upper bound)",
        c.name,
        us(c.p50_ns),
        us(c.p99_upper_ns)
    );
    let _ = writeln!(
        t,
        "  consumers' processing p50 {} us, p99 {} us; transport share p50 {}, p99 {}",
        us(c.processing_p50_ns),
        us(c.processing_p99_ns),
        percent(c.transport_share_p50),
        percent(c.transport_share_p99)
    );
    let _ = writeln!(t, "  along {}", c.links.join(", "));
    if !c.missing.is_empty() {
        let _ = writeln!(
            t,
            "  NO SAMPLES (left out of the sums): {}",
            c.missing.join(", ")
        );
    }
}

impl PipelineReport {
    /// The terminal table.
    pub fn table(&self) -> String {
        let a = &self.analysis;
        let mut t = String::new();
        let _ = writeln!(
            t,
            "pipeline {} for {:.1} s (namespace {}), {} CPUs",
            self.settings.pipeline.display(),
            a.wall_s,
            self.settings.namespace,
            self.cpus_available
        );
        let _ = writeln!(
            t,
            "\nhop latency: publish_ns -> consumer takes the sample, us"
        );
        let _ = writeln!(
            t,
            "{:<46} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8}",
            "hop", "p50", "p99", "p99.9", "max", "samples", "dropped"
        );
        for h in &a.hops {
            let l = &h.latency;
            let _ = writeln!(
                t,
                "{:<46} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8}",
                h.label(),
                us(l.p50_ns),
                us(l.p99_ns),
                us(l.p999_ns),
                us(l.max_ns),
                l.count,
                h.dropped
            );
        }
        let _ = writeln!(
            t,
            "\nstage step processing (us), wake-up lateness = jitter (us), deadline misses \
             (missed = the step was not complete when the next period began: skipped + overran)"
        );
        let _ = writeln!(
            t,
            "{:<14} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>9} {:>8} {:>6} {:>9} {:>9} {:>9}",
            "stage",
            "p50",
            "p99",
            "max",
            "steps",
            "rate Hz",
            "late p50",
            "late p99",
            "late p99.9",
            "late max",
            "missed",
            "skip+over",
            "missed %",
            "late>T/2"
        );
        for s in &a.stages {
            let late = |f: fn(&super::analysis::Percentiles) -> u64| {
                s.wake_late.as_ref().map_or("-".into(), |w| us(f(w)))
            };
            let periodic = s.wake_late.is_some();
            let _ = writeln!(
                t,
                "{:<14} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>9} {:>8} {:>6} {:>9} {:>9} {:>9}",
                s.stage,
                us(s.processing_ns[0]),
                us(s.processing_ns[1]),
                us(s.processing_ns[2]),
                s.steps,
                if periodic {
                    format!("{:.0}", s.rate_hz)
                } else {
                    "event".into()
                },
                late(|w| w.p50_ns),
                late(|w| w.p99_ns),
                late(|w| w.p999_ns),
                late(|w| w.max_ns),
                s.deadline_misses,
                format!("{}+{}", s.skipped, s.overruns),
                if periodic {
                    percent(s.miss_fraction())
                } else {
                    "-".into()
                },
                if periodic {
                    percent(s.late_half_fraction())
                } else {
                    "-".into()
                }
            );
        }
        if let Some(v) = &a.vision {
            let _ = writeln!(
                t,
                "\n{} per stereo pair (its own clock, the library step only), us: step p50 {} \
                 p99 {} max {}; {} frames, racket seen {}, shuttle seen {}, reacquisitions \
                 marker {} shuttle {}",
                v.stage,
                us(v.step_ns[0]),
                us(v.step_ns[1]),
                us(v.step_ns[2]),
                v.frames,
                v.racket_seen,
                v.shuttle_seen,
                v.marker_reacquisitions,
                v.shuttle_reacquisitions
            );
            for (name, [p50, p99, max]) in &v.parts {
                let _ = writeln!(
                    t,
                    "  {:<14} p50 {:>8}  p99 {:>8}  max {:>8}",
                    name,
                    us(*p50),
                    us(*p99),
                    us(*max)
                );
            }
        }
        let _ = writeln!(
            t,
            "\ninput age at the step (now - trace.origin_capture_ns of the newest input: the \
             frame or sensor sample behind it), us"
        );
        for s in &a.stages {
            if let Some([p50, p99, max]) = s.input_age_ns.filter(|a| a[2] > 0) {
                let _ = writeln!(
                    t,
                    "{:<14} p50 {:>8}  p99 {:>8}  max {:>8}",
                    s.stage,
                    us(p50),
                    us(p99),
                    us(max)
                );
            }
        }
        let _ = writeln!(t);
        chain_lines(&mut t, &a.end_to_end);
        chain_lines(&mut t, &a.control_loop);
        let fast: Vec<_> = a
            .stages
            .iter()
            .filter(|s| a.fast_loop.contains(&s.stage))
            .collect();
        if !fast.is_empty() {
            let worst = fast
                .iter()
                .map(|s| s.miss_fraction())
                .fold(0.0f64, f64::max);
            let _ = writeln!(
                t,
                "1 kHz loop ({}): worst deadline misses {} (target < {}): {}",
                a.fast_loop.join(", "),
                percent(worst),
                percent(MISS_TARGET),
                if worst < MISS_TARGET { "met" } else { "MISSED" }
            );
        }
        if let Some(r) = &self.reference_loop {
            let _ = writeln!(
                t,
                "reference: a bare 1 kHz loop on CPU {} ({}) beside it missed {} ({} of {}; \
                 late>T/2 {}), lateness p50 {} us, p99 {} us, p99.9 {} us, max {} us: the \
                 machine's floor",
                r.cpu,
                r.fifo_priority
                    .map_or("normal scheduling".into(), |p| format!("SCHED_FIFO {p}")),
                percent(r.miss_fraction()),
                r.deadline_misses,
                r.deadlines,
                percent(r.late_half_fraction()),
                us(r.wake_late.p50_ns),
                us(r.wake_late.p99_ns),
                us(r.wake_late.p999_ns),
                us(r.wake_late.max_ns)
            );
        }
        if let Some(f) = &self.failure {
            let _ = writeln!(t, "FAILED: {f}");
        }
        if self.leftover_shm_files > 0 {
            let _ = writeln!(
                t,
                "{} iceoryx2 files were left behind",
                self.leftover_shm_files
            );
        }
        if let (Some(a), Some(b)) = (self.load_before, self.load_after) {
            let _ = writeln!(t, "load average before {:.2}, after {:.2}", a[0], b[0]);
        }
        if !self.steal_ms_per_cpu.is_empty() {
            let per_cpu: Vec<String> = self
                .steal_ms_per_cpu
                .iter()
                .map(|ms| format!("{ms:.0}"))
                .collect();
            let _ = writeln!(
                t,
                "CPU time stolen by the hypervisor during the run, ms per CPU: {}",
                per_cpu.join(", ")
            );
        }
        if !self.device_irqs_per_cpu.is_empty() {
            let per_cpu: Vec<String> = self
                .device_irqs_per_cpu
                .iter()
                .map(u64::to_string)
                .collect();
            let _ = writeln!(
                t,
                "device interrupts during the run, per CPU: {}",
                per_cpu.join(", ")
            );
        }
        let _ = writeln!(t, "\nnotes:");
        for n in &a.notes {
            let _ = writeln!(t, "- {n}");
        }
        t
    }
}

/// One row per hop: service, producer, consumer, p50, p99, p99.9, max (ns), the count and the
/// samples dropped.
pub fn percentiles_csv(a: &Analysis) -> String {
    let mut s =
        String::from("service,producer,consumer,p50_ns,p99_ns,p999_ns,max_ns,count,dropped\n");
    for h in &a.hops {
        let l = &h.latency;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            h.service,
            h.producer,
            h.consumer,
            l.p50_ns,
            l.p99_ns,
            l.p999_ns,
            l.max_ns,
            l.count,
            h.dropped
        );
    }
    s
}

/// The bars of one link: hop p50 and p99, the consumer's processing p50 and p99, µs.
struct Group {
    top: String,
    bottom: String,
    values: [f64; 4],
}

const SERIES: [(&str, RGBColor); 4] = [
    ("hop p50", RGBColor(31, 119, 180)),
    ("hop p99", RGBColor(174, 199, 232)),
    ("consumer processing p50", RGBColor(255, 127, 14)),
    ("consumer processing p99", RGBColor(255, 187, 120)),
];

fn groups(a: &Analysis) -> Vec<Group> {
    let processing = |stage: &str| {
        a.stages
            .iter()
            .find(|s| s.stage == stage)
            .map_or([0, 0], |s| [s.processing_ns[0], s.processing_ns[1]])
    };
    a.hops
        .iter()
        .filter(|h: &&Hop| h.latency.count > 0)
        .map(|h| {
            let [p50, p99] = processing(&h.consumer);
            let v = |ns: u64| ns as f64 / 1000.0;
            Group {
                top: h.service.clone(),
                bottom: format!("-> {}", h.consumer),
                values: [v(h.latency.p50_ns), v(h.latency.p99_ns), v(p50), v(p99)],
            }
        })
        .collect()
}

/// Grouped bars, one group per hop with samples, log scale in µs.
pub fn breakdown_plot(path: &Path, a: &Analysis) -> Result<(), Error> {
    let err = |e: &dyn std::fmt::Debug| Error::Plot {
        file: path.to_path_buf(),
        detail: format!("{e:?}"),
    };
    let groups = groups(a);
    let n = groups.len().max(1);
    let positive = groups.iter().flat_map(|g| g.values).filter(|v| *v > 0.0);
    let (lo, hi) = positive.fold((f64::MAX, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if hi > 0.0 {
        (lo * 0.5, hi * 2.0)
    } else {
        (0.1, 10.0)
    };
    let root = SVGBackend::new(path, (180 * n as u32 + 160, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "pipeline, {:.0} s: hop latency and the consumer's processing",
                a.wall_s
            ),
            ("sans-serif", 22),
        )
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..n as f64, (lo..hi).log_scale())
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("us (log scale)")
        .draw()
        .map_err(|e| err(&e))?;
    let width = 0.8 / SERIES.len() as f64;
    for (k, (label, colour)) in SERIES.iter().enumerate() {
        let c = *colour;
        let bars = groups.iter().enumerate().filter_map(|(i, g)| {
            let v = g.values[k];
            let x0 = i as f64 + 0.1 + k as f64 * width;
            (v > 0.0).then(|| Rectangle::new([(x0, lo), (x0 + width * 0.9, v)], c.filled()))
        });
        chart
            .draw_series(bars)
            .map_err(|e| err(&e))?
            .label(*label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    let style = TextStyle::from(("sans-serif", 13).into_font())
        .pos(Pos::new(HPos::Center, VPos::Top))
        .color(&BLACK);
    for (i, g) in groups.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(i as f64 + 0.5, lo));
        root.draw(&Text::new(g.top.clone(), (x, y + 8), style.clone()))
            .map_err(|e| err(&e))?;
        root.draw(&Text::new(g.bottom.clone(), (x, y + 26), style.clone()))
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}
