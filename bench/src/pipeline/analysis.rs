//! What the pipeline benchmark derives from a `myoflow run --json` report: per-hop latencies,
//! per-stage processing, the end-to-end sums along the vision and control chains, and the
//! 1 kHz loops' jitter and deadline misses. Pure: a report in, numbers out.

use crate::Error;
use serde::Serialize;
use serde_json::Value;

/// Which stage publishes each service in the myoflow pipelines (the consumers are read from
/// the report: every stage lists the services it took samples of).
pub const PRODUCERS: [(&str, &str); 9] = [
    ("stereo_frame", "camera"),
    ("targets", "triangulation"),
    ("corrections", "modifier"),
    ("muscle_ref", "converter"),
    ("motor_command", "motor-driver"),
    ("sensor_reading", "fake-hardware"),
    ("muscle_state", "motor-driver"),
    ("world_state", "fake-hardware"),
    ("motion_event", "converter"),
];

/// The hops the benchmark must show, as (service, consumer), in pipeline order.
pub const REQUIRED_HOPS: [(&str, &str); 8] = [
    ("stereo_frame", "triangulation"),
    ("targets", "modifier"),
    ("corrections", "converter"),
    ("muscle_ref", "motor-driver"),
    ("motor_command", "fake-hardware"),
    ("sensor_reading", "motor-driver"),
    ("muscle_state", "converter"),
    ("muscle_state", "modifier"),
];

/// One step of a chain: the hop of `service` into `consumer`, then (if `processing`) the
/// consumer's step.
struct Link {
    service: &'static str,
    consumer: &'static str,
    processing: bool,
}

/// Capture → triangulation → modifier → converter → motor driver (the motor command is
/// published at the end of the motor driver's step).
const VISION_CHAIN: [Link; 4] = [
    Link {
        service: "stereo_frame",
        consumer: "triangulation",
        processing: true,
    },
    Link {
        service: "targets",
        consumer: "modifier",
        processing: true,
    },
    Link {
        service: "corrections",
        consumer: "converter",
        processing: true,
    },
    Link {
        service: "muscle_ref",
        consumer: "motor-driver",
        processing: true,
    },
];

/// Sensor reading → motor driver → motor command → applied (taken by the fake hardware).
const CONTROL_LOOP: [Link; 2] = [
    Link {
        service: "sensor_reading",
        consumer: "motor-driver",
        processing: true,
    },
    Link {
        service: "motor_command",
        consumer: "fake-hardware",
        processing: false,
    },
];

/// Rate above which a periodic stage counts as part of the 1 kHz loop, Hz.
const FAST_LOOP_HZ: f64 = 500.0;

/// p50, p99, p99.9 and max of a histogram, ns, with its sample count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
    pub count: u64,
}

impl Percentiles {
    /// From the runtime summary's `[p50, p99, p99.9, max, count]`.
    fn from_json(v: &Value) -> Option<Percentiles> {
        let a = v.as_array()?;
        let at = |i: usize| a.get(i).and_then(Value::as_u64);
        Some(Percentiles {
            p50_ns: at(0)?,
            p99_ns: at(1)?,
            p999_ns: at(2)?,
            max_ns: at(3)?,
            count: at(4)?,
        })
    }
}

/// One service into one consumer: publish (`header.publish_ns`) → the consumer takes it.
#[derive(Debug, Clone, Serialize)]
pub struct Hop {
    pub service: String,
    pub producer: String,
    pub consumer: String,
    pub latency: Percentiles,
    /// Samples of the service the consumer's queue dropped (publisher seq gaps), count.
    pub dropped: u64,
}

impl Hop {
    /// "stereo_frame (camera → triangulation)".
    pub fn label(&self) -> String {
        format!("{} ({} -> {})", self.service, self.producer, self.consumer)
    }
}

/// One stage's step timing and loop statistics.
#[derive(Debug, Clone, Serialize)]
pub struct StageTiming {
    pub stage: String,
    /// Step processing time p50, p99, max, ns.
    pub processing_ns: [u64; 3],
    pub steps: u64,
    /// Deadlines passed (periodic stages; missed ones included).
    pub deadlines: u64,
    /// Deadlines missed in the usual sense: the period's step was not complete when the next
    /// period began (`skipped` + `overruns`).
    pub deadline_misses: u64,
    /// Deadlines at which no step started before the next one passed (the runtime skips
    /// them; the heartbeat's `deadline_misses`).
    pub skipped: u64,
    /// Steps that started in their period but completed after it ended.
    pub overruns: u64,
    /// Wake-ups more than half a period after their deadline (the early warning).
    pub late_half_period: u64,
    /// The rate the stage delivered while its loop ran, Hz: deadlines that got a step per
    /// second of deadlines, `(1 - skipped / deadlines) / period` (0: not periodic). Not
    /// deadlines over the run's wall time, which counts the stage's start-up and shutdown
    /// as if it had been slow (a camera with no miss showed 28.6 Hz over a 20 s run).
    pub rate_hz: f64,
    /// Wake-up minus deadline (periodic stages), ns.
    pub wake_late: Option<Percentiles>,
    /// Age of the newest input's origin at the step, p50, p99, max, ns.
    pub input_age_ns: Option<[u64; 3]>,
}

/// [`StageTiming::rate_hz`]: from the stage's period when its summary has one, else
/// (binaries older than `period_ns` in the summary) deadlines over the run's wall time.
fn delivered_rate_hz(
    deadlines: u64,
    skipped: u64,
    period_ns: Option<u64>,
    wall_s: f64,
    periodic: bool,
) -> f64 {
    match period_ns {
        _ if !periodic || deadlines == 0 => 0.0,
        Some(p) if p > 0 => {
            (deadlines.saturating_sub(skipped)) as f64 / (deadlines as f64 * p as f64 * 1e-9)
        }
        _ if wall_s > 0.0 => deadlines as f64 / wall_s,
        _ => 0.0,
    }
}

impl StageTiming {
    /// Missed deadlines as a fraction of the deadlines passed.
    pub fn miss_fraction(&self) -> f64 {
        self.deadline_misses as f64 / self.deadlines.max(1) as f64
    }

    /// Wake-ups over half a period late as a fraction of the deadlines passed.
    pub fn late_half_fraction(&self) -> f64 {
        self.late_half_period as f64 / self.deadlines.max(1) as f64
    }
}

/// A chain's latency as the sum of its hops and its consumers' processing.
#[derive(Debug, Clone, Serialize)]
pub struct ChainSum {
    pub name: &'static str,
    /// The hops summed, as labels.
    pub links: Vec<String>,
    /// Hops missing from the report (no samples taken): the sums leave them out.
    pub missing: Vec<String>,
    /// Σ hop p50 + Σ processing p50, ns.
    pub p50_ns: u64,
    /// Σ hop p99 + Σ processing p99, ns: an upper bound (percentiles do not add).
    pub p99_upper_ns: u64,
    pub processing_p50_ns: u64,
    pub processing_p99_ns: u64,
    /// (end-to-end − processing) / end-to-end on the p50 sums.
    pub transport_share_p50: f64,
    /// The same on the p99 sums.
    pub transport_share_p99: f64,
}

/// The triangulation stage's parts in the order a frame runs them (its `PartCosts::NAMES`).
const VISION_PARTS: [&str; 4] = ["detection", "refinement", "triangulation", "cork"];

/// The triangulation stage's cost per part of its step, from its summary's `extra` (stage
/// binaries that report it; see stages/triangulation/src/main.rs).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct VisionParts {
    /// The stage that reported it.
    pub stage: String,
    /// The library step per stereo pair (all parts), p50, p99, max, ns.
    pub step_ns: [u64; 3],
    /// Per part (detection, refinement, triangulation, cork, as the stage names them):
    /// p50, p99, max, ns. Percentiles of parts do not add up to the step's.
    pub parts: Vec<(String, [u64; 3])>,
    /// Times the marker was found again after being lost in both images.
    pub marker_reacquisitions: u64,
    /// The same for the cork.
    pub shuttle_reacquisitions: u64,
    /// Frames triangulated, and those with the racket and the shuttle seen.
    pub frames: u64,
    pub racket_seen: u64,
    pub shuttle_seen: u64,
}

impl VisionParts {
    /// From a stage entry whose `extra` carries `parts_ns_p50_p99_max`; `None` otherwise.
    fn from_stage(name: &str, stage: &Value) -> Option<VisionParts> {
        let extra = stage.get("extra")?;
        let triple = |v: &Value| -> Option<[u64; 3]> {
            let a = v.as_array()?;
            let at = |i: usize| a.get(i).and_then(Value::as_u64);
            Some([at(0)?, at(1)?, at(2)?])
        };
        let mut parts: Vec<(String, [u64; 3])> = extra
            .get("parts_ns_p50_p99_max")?
            .as_object()?
            .iter()
            .filter_map(|(k, v)| Some((k.clone(), triple(v)?)))
            .collect();
        // In the order a frame runs them; parts this list does not know last, by name.
        let rank = |name: &str| {
            VISION_PARTS
                .iter()
                .position(|p| *p == name)
                .unwrap_or(VISION_PARTS.len())
        };
        parts.sort_by(|a, b| (rank(&a.0), &a.0).cmp(&(rank(&b.0), &b.0)));
        let count = |v: &Value| v.as_u64().unwrap_or(0);
        Some(VisionParts {
            stage: name.to_owned(),
            step_ns: triple(&extra["step_ns_p50_p99_max"]).unwrap_or_default(),
            parts,
            marker_reacquisitions: count(&extra["reacquisitions"]["marker"]),
            shuttle_reacquisitions: count(&extra["reacquisitions"]["shuttle"]),
            frames: count(&extra["frames"]),
            racket_seen: count(&extra["racket_seen"]),
            shuttle_seen: count(&extra["shuttle_seen"]),
        })
    }
}

/// Everything the benchmark derives from one run.
#[derive(Debug, Clone, Serialize)]
pub struct Analysis {
    pub wall_s: f64,
    /// Every hop with samples, the required ones first (in pipeline order).
    pub hops: Vec<Hop>,
    pub stages: Vec<StageTiming>,
    pub end_to_end: ChainSum,
    pub control_loop: ChainSum,
    /// Stages of the 1 kHz loop (periodic above 500 Hz).
    pub fast_loop: Vec<String>,
    /// The vision stage's cost per part, when its summary reports one.
    pub vision: Option<VisionParts>,
    pub notes: Vec<&'static str>,
}

/// How the figures are to be read (also in the JSON).
pub const NOTES: [&str; 5] = [
    "missed deadline = the period's step was not complete when the next period began: \
     skipped (no step started before the next deadline) + overran (started in time, completed \
     after it); late>T/2 = wake-ups more than half a period after their deadline (an early \
     warning, not counted as missed)",
    "hop = consumer's CLOCK_MONOTONIC when it takes the sample - the sample's header.publish_ns; \
     it includes waiting for the consumer's next step (periodic consumers: up to one period)",
    "every stage stamps publish_ns as it sends, so a hop holds no processing of its \
     publisher: the sums add each stage's processing once",
    "p99 sums are an upper bound: percentiles of a sum are at most the sum of percentiles",
    "transport share = (end-to-end - consumers' processing) / end-to-end",
];

fn producer_of(service: &str) -> &'static str {
    PRODUCERS
        .iter()
        .find(|(s, _)| *s == service)
        .map_or("?", |(_, p)| *p)
}

/// The runtime statistics of a stage entry: the summary's own fields where the supervisor
/// kept them, else the copy the runtime puts into `extra.runtime`.
fn runtime_of(stage: &Value) -> Option<&Value> {
    if stage.get("hops").is_some() {
        Some(stage)
    } else {
        stage.get("extra").and_then(|e| e.get("runtime"))
    }
}

/// Derives the benchmark's figures from a `myoflow run --json` report.
pub fn analyse(report: &Value) -> Result<Analysis, Error> {
    let bad = |problem: String| Error::Report { problem };
    let wall_s = report["wall_s"].as_f64().unwrap_or(0.0);
    let entries = report["stages"]
        .as_array()
        .ok_or_else(|| bad("no \"stages\" array".into()))?;
    let mut stages = Vec::new();
    let mut hops = Vec::new();
    let mut vision = None;
    for s in entries {
        let name = s["name"]
            .as_str()
            .ok_or_else(|| bad(format!("a stage without a name: {s}")))?;
        if vision.is_none() {
            vision = VisionParts::from_stage(name, s);
        }
        let rt = runtime_of(s).ok_or_else(|| {
            bad(format!(
                "stage {name}: no runtime statistics (\"hops\" or \"extra\".\"runtime\"): \
                 stage binaries older than the runtime, or the stage was killed"
            ))
        })?;
        let processing = &s["processing_ns_p50_p99_max"];
        let p = |i: usize| processing[i].as_u64().unwrap_or(0);
        let deadlines = rt["deadlines"].as_u64().unwrap_or(0);
        let skipped = s["deadline_misses"].as_u64().unwrap_or(0);
        let overruns = rt["overruns"].as_u64().unwrap_or(0);
        let wake_late = Percentiles::from_json(&rt["wake_late_ns"]).filter(|w| w.count > 0);
        let input_age_ns = rt["input_age_ns"].as_array().and_then(|a| {
            let v: Vec<u64> = a.iter().filter_map(Value::as_u64).collect();
            <[u64; 3]>::try_from(v).ok()
        });
        stages.push(StageTiming {
            stage: name.to_owned(),
            processing_ns: [p(0), p(1), p(2)],
            steps: rt["steps"].as_u64().unwrap_or(0),
            deadlines,
            deadline_misses: skipped + overruns,
            skipped,
            overruns,
            late_half_period: rt["late_half_period"].as_u64().unwrap_or(0),
            rate_hz: delivered_rate_hz(
                deadlines,
                skipped,
                rt["period_ns"].as_u64(),
                wall_s,
                wake_late.is_some(),
            ),
            wake_late,
            input_age_ns,
        });
        if let Some(map) = rt["hops"].as_object() {
            for (service, v) in map {
                let latency = Percentiles::from_json(v)
                    .ok_or_else(|| bad(format!("stage {name}: hop {service}: {v}")))?;
                hops.push(Hop {
                    service: service.clone(),
                    producer: producer_of(service).to_owned(),
                    consumer: name.to_owned(),
                    latency,
                    dropped: rt["dropped"][service.as_str()].as_u64().unwrap_or(0),
                });
            }
        }
    }
    // Required hops first, in pipeline order; then the rest as the report lists them.
    let rank = |h: &Hop| {
        REQUIRED_HOPS
            .iter()
            .position(|(s, c)| *s == h.service && *c == h.consumer)
            .unwrap_or(REQUIRED_HOPS.len())
    };
    hops.sort_by_key(rank);
    let end_to_end = chain("capture -> motor command", &VISION_CHAIN, &hops, &stages);
    let control_loop = chain(
        "sensor reading -> motor command -> applied",
        &CONTROL_LOOP,
        &hops,
        &stages,
    );
    let fast_loop = stages
        .iter()
        .filter(|s| s.rate_hz > FAST_LOOP_HZ)
        .map(|s| s.stage.clone())
        .collect();
    Ok(Analysis {
        wall_s,
        hops,
        stages,
        end_to_end,
        control_loop,
        fast_loop,
        vision,
        notes: NOTES.to_vec(),
    })
}

fn chain(name: &'static str, links: &[Link], hops: &[Hop], stages: &[StageTiming]) -> ChainSum {
    let (mut hop50, mut hop99, mut proc50, mut proc99) = (0u64, 0u64, 0u64, 0u64);
    let (mut labels, mut missing) = (Vec::new(), Vec::new());
    for link in links {
        let hop = hops
            .iter()
            .find(|h| h.service == link.service && h.consumer == link.consumer)
            .filter(|h| h.latency.count > 0);
        let label = format!(
            "{} ({} -> {})",
            link.service,
            producer_of(link.service),
            link.consumer
        );
        match hop {
            Some(h) => {
                hop50 += h.latency.p50_ns;
                hop99 += h.latency.p99_ns;
                labels.push(label);
            }
            None => missing.push(label),
        }
        if link.processing
            && let Some(s) = stages.iter().find(|s| s.stage == link.consumer)
        {
            proc50 += s.processing_ns[0];
            proc99 += s.processing_ns[1];
        }
    }
    let share = |total: u64, processing: u64| {
        if total == 0 {
            0.0
        } else {
            total.saturating_sub(processing) as f64 / total as f64
        }
    };
    ChainSum {
        name,
        links: labels,
        missing,
        p50_ns: hop50 + proc50,
        p99_upper_ns: hop99 + proc99,
        processing_p50_ns: proc50,
        processing_p99_ns: proc99,
        transport_share_p50: share(hop50 + proc50, proc50),
        transport_share_p99: share(hop99 + proc99, proc99),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn stage(name: &str, proc: [u64; 3], misses: u64, runtime: Value) -> Value {
        json!({"name": name, "processing_ns_p50_p99_max": proc, "deadline_misses": misses,
               "extra": {"runtime": runtime}})
    }

    fn hand_made() -> Value {
        let none = json!([0, 0, 0, 0, 0]);
        json!({
            "wall_s": 2.0,
            "stages": [
                stage("camera", [5_000, 9_000, 10_000], 0,
                      json!({"steps": 60, "deadlines": 60, "wake_late_ns": [100, 200, 300, 400, 60],
                             "hops": {"world_state": [50, 60, 70, 80, 60]}})),
                stage("triangulation", [2_000_000, 3_000_000, 4_000_000], 0,
                      json!({"steps": 60, "deadlines": 0, "wake_late_ns": none,
                             "hops": {"stereo_frame": [100_000, 300_000, 400_000, 500_000, 60]}})),
                stage("modifier", [1_000, 2_000, 3_000], 0,
                      json!({"steps": 300, "deadlines": 200, "wake_late_ns": [10, 20, 30, 40, 200],
                             "hops": {"targets": [20_000, 40_000, 50_000, 60_000, 60],
                                      "muscle_state": [5_000, 9_000, 9_500, 9_900, 2000]}})),
                // Converter took no corrections: that hop is missing from the sum.
                stage("converter", [10_000, 20_000, 30_000], 4,
                      json!({"steps": 1996, "deadlines": 2000, "overruns": 2, "late_half_period": 7,
                             "wake_late_ns": [50_000, 90_000, 95_000, 99_000, 1996],
                             "hops": {"corrections": none, "muscle_state": [500_000, 900_000, 950_000, 990_000, 1996]}})),
                stage("motor-driver", [30_000, 60_000, 70_000], 1,
                      json!({"steps": 1999, "deadlines": 2000, "wake_late_ns": [40_000, 80_000, 85_000, 89_000, 1999],
                             "hops": {"muscle_ref": [400_000, 800_000, 900_000, 950_000, 1999],
                                      "sensor_reading": [300_000, 700_000, 800_000, 850_000, 1999]}})),
                stage("fake-hardware", [100_000, 200_000, 300_000], 0,
                      json!({"steps": 2000, "deadlines": 2000, "wake_late_ns": [30_000, 70_000, 75_000, 79_000, 2000],
                             "hops": {"motor_command": [600_000, 950_000, 990_000, 999_000, 2000]}})),
            ]
        })
    }

    /// The delivered rate is the loop's, not the run's: a 30 Hz camera that started late
    /// and missed nothing delivered 30 Hz; one that skipped a tenth of its deadlines, 27 Hz.
    #[test]
    fn the_rate_is_what_the_loop_delivered() {
        let period = 1_000_000_000 / 30;
        let hz = |skipped| delivered_rate_hz(570, skipped, Some(period), 20.0, true);
        assert!((hz(0) - 30.0).abs() < 1e-6, "{}", hz(0));
        assert!((hz(57) - 27.0).abs() < 1e-6, "{}", hz(57));
        // Binaries without `period_ns`: deadlines over the wall time, as before.
        assert!((delivered_rate_hz(570, 0, None, 20.0, true) - 28.5).abs() < 1e-9);
        assert_eq!(delivered_rate_hz(570, 0, Some(period), 20.0, false), 0.0);
    }

    #[test]
    fn end_to_end_sums_the_chain_and_reports_the_missing_hop() {
        let a = analyse(&hand_made()).unwrap();
        let e = &a.end_to_end;
        // Hops: 100 + 20 + (corrections missing) + 400 µs; processing of triangulation,
        // modifier, converter and motor driver: 2000 + 1 + 10 + 30 µs.
        assert_eq!(e.processing_p50_ns, 2_041_000);
        assert_eq!(e.p50_ns, 520_000 + 2_041_000);
        assert_eq!(e.processing_p99_ns, 3_082_000);
        assert_eq!(e.p99_upper_ns, 1_140_000 + 3_082_000);
        assert_eq!(e.missing, vec!["corrections (modifier -> converter)"]);
        assert_eq!(e.links.len(), 3);
        let share = 520_000.0 / 2_561_000.0;
        assert!((e.transport_share_p50 - share).abs() < 1e-12);

        // Control loop: sensor hop + driver processing + command hop (no fake-hardware
        // processing: "applied" is when it takes the command).
        let c = &a.control_loop;
        assert_eq!(c.p50_ns, 300_000 + 30_000 + 600_000);
        assert_eq!(c.p99_upper_ns, 700_000 + 60_000 + 950_000);
        assert!(c.missing.is_empty());
        assert!((c.transport_share_p50 - 900_000.0 / 930_000.0).abs() < 1e-12);
    }

    #[test]
    fn hops_are_ordered_and_fast_loop_found_with_miss_fractions() {
        let a = analyse(&hand_made()).unwrap();
        let order: Vec<(String, String)> = a
            .hops
            .iter()
            .map(|h| (h.service.clone(), h.consumer.clone()))
            .collect();
        let want: Vec<(String, String)> = REQUIRED_HOPS
            .iter()
            .map(|(s, c)| (s.to_string(), c.to_string()))
            .chain([("world_state".into(), "camera".into())])
            .collect();
        assert_eq!(order, want);
        assert_eq!(a.hops[0].producer, "camera");
        // 2000 deadlines in 2 s: 1 kHz; the modifier's 100 Hz and the camera are not.
        assert_eq!(a.fast_loop, ["converter", "motor-driver", "fake-hardware"]);
        let conv = a.stages.iter().find(|s| s.stage == "converter").unwrap();
        // 4 skipped deadlines and 2 steps completed after their period: 6 misses.
        assert_eq!((conv.skipped, conv.overruns), (4, 2));
        assert!((conv.miss_fraction() - 0.003).abs() < 1e-12);
        assert!((conv.late_half_fraction() - 0.0035).abs() < 1e-12);
        // A summary without the overrun count (older stage binaries): the skipped ones only.
        let md = a.stages.iter().find(|s| s.stage == "motor-driver").unwrap();
        assert_eq!((md.deadline_misses, md.overruns), (1, 0));
        assert_eq!(conv.wake_late.unwrap().p99_ns, 90_000);
        let tri = a
            .stages
            .iter()
            .find(|s| s.stage == "triangulation")
            .unwrap();
        assert!(tri.wake_late.is_none(), "event-driven: no lateness");
    }

    #[test]
    fn vision_parts_come_from_the_triangulation_summary() {
        let mut r = hand_made();
        assert_eq!(
            analyse(&r).unwrap().vision,
            None,
            "no parts reported: none shown"
        );
        r["stages"][1]["extra"]["frames"] = json!(60);
        r["stages"][1]["extra"]["racket_seen"] = json!(50);
        r["stages"][1]["extra"]["reacquisitions"] = json!({"marker": 3, "shuttle": 1});
        r["stages"][1]["extra"]["step_ns_p50_p99_max"] = json!([900, 2000, 3000]);
        r["stages"][1]["extra"]["parts_ns_p50_p99_max"] =
            json!({"detection": [500, 1500, 2500], "cork": [200, 300, 400]});
        let v = analyse(&r).unwrap().vision.unwrap();
        assert_eq!(v.stage, "triangulation");
        assert_eq!(v.step_ns, [900, 2000, 3000]);
        assert_eq!(
            v.parts,
            vec![
                ("detection".to_owned(), [500, 1500, 2500]),
                ("cork".to_owned(), [200, 300, 400])
            ]
        );
        assert_eq!((v.marker_reacquisitions, v.shuttle_reacquisitions), (3, 1));
        assert_eq!((v.frames, v.racket_seen, v.shuttle_seen), (60, 50, 0));
    }

    #[test]
    fn top_level_runtime_fields_win_and_a_stage_without_them_is_an_error() {
        let r = json!({"wall_s": 1.0, "stages": [
            {"name": "x", "processing_ns_p50_p99_max": [1, 2, 3], "deadline_misses": 0,
             "steps": 5, "deadlines": 0, "wake_late_ns": [0, 0, 0, 0, 0],
             "hops": {"targets": [1, 2, 3, 4, 5]}}]});
        let a = analyse(&r).unwrap();
        assert_eq!(a.hops[0].latency.count, 5);
        let r = json!({"stages": [{"name": "x", "extra": null}]});
        let e = analyse(&r).unwrap_err().to_string();
        assert!(e.contains("stage x"), "{e}");
    }
}
