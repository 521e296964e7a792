//! The one line a stage prints on stdout when it stops, for the supervisor's summary.

use crate::Stage;
use crate::stats::Histograms;
use serde_json::{Map, Value, json};

/// Prefix of the summary line; the supervisor reads the JSON object after it.
pub const SUMMARY_PREFIX: &str = "MYOFLOW-SUMMARY ";

/// Prints `MYOFLOW-SUMMARY {…}` with the stage's final statistics and `extra` (what the
/// stage adds: trial outcomes, counters; serialised, so any value makes valid JSON: a NaN
/// becomes null) to stdout. A closed stdout (the supervisor gone) is ignored: the stage is
/// stopping anyway.
pub fn print_summary(stage: &Stage, extra: Value) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{SUMMARY_PREFIX}{}", summary_json(stage, extra));
    let _ = out.flush();
}

/// The summary object itself (without the prefix).
///
/// Beyond the heartbeat's counters it carries `steps`, `deadlines` (periodic: deadlines
/// passed, missed ones included), `overruns` (periodic, real time: steps completed after
/// their period ended; with `deadline_misses`, the skipped deadlines, the deadlines missed),
/// `late_half_period` (wake-ups over half a period late), `wake_late_ns` (periodic, real
/// time: wake-up minus deadline)
/// and `hops` (real time: per input service suffix, take time minus the sample's
/// `publish_ns`), the arrays being `[p50, p99, p99.9, max, count]` in ns. The supervisor
/// keeps only `extra` of the stage's own fields, so the same object is also put into
/// `extra` as `"runtime"` (with `input_age_ns`): `myoflow run --json` then carries it.
pub fn summary_json(stage: &Stage, extra: Value) -> Value {
    let hb = stage.stats();
    let Value::Object(runtime) = runtime_json(stage) else {
        unreachable!("runtime_json builds an object")
    };
    let mut top = Map::new();
    top.insert("stage".into(), json!(hb.stage_name()));
    top.insert("pid".into(), json!(hb.pid));
    top.insert("messages_in".into(), json!(hb.messages_in));
    top.insert("messages_out".into(), json!(hb.messages_out));
    top.insert("deadline_misses".into(), json!(hb.deadline_misses));
    top.insert("processing_ns".into(), json!(hb.processing_ns));
    top.insert("input_age_ns".into(), json!(hb.input_age_ns));
    top.extend(runtime.clone());
    top.insert(
        "extra".into(),
        with_runtime(extra, runtime, hb.input_age_ns),
    );
    Value::Object(top)
}

/// `{"steps":…,"deadlines":…,"period_ns":…,"overruns":…,"late_half_period":…,"wake_late_ns":[…],"hops":{…},
/// "dropped":{service: samples lost},"superseded":{sampled service: samples superseded by design},
/// "realtime":{"pinned_cpu":…,"fifo_priority":…,
/// "memory_locked":…}}`.
fn runtime_json(stage: &Stage) -> Value {
    let (hist, shared, steps, deadlines, period_ns, late) = stage.summary_stats();
    let hops: Map<String, Value> = shared
        .hops
        .borrow()
        .iter()
        .map(|(service, h)| (service.suffix().to_owned(), Histograms::percentiles(h)))
        .collect();
    // Samples lost per input service (publisher seq gaps): loss is counted, never silent.
    let dropped = per_service(&shared.dropped.borrow());
    // What a sampled input chose not to read: by design, apart from the losses.
    let superseded = per_service(&shared.superseded.borrow());
    // What of the configured real-time settings is in force (null: not asked for, or refused).
    let rt = stage.realtime();
    json!({
        "steps": steps,
        "deadlines": deadlines,
        "period_ns": period_ns,
        "overruns": late.overran,
        "late_half_period": late.late_half,
        "wake_late_ns": Histograms::percentiles(&hist.wake_late),
        "hops": hops,
        "dropped": dropped,
        "superseded": superseded,
        "realtime": {
            "pinned_cpu": rt.pinned_cpu,
            "fifo_priority": rt.fifo_priority,
            "memory_locked": rt.memory_locked,
        },
    })
}

fn per_service(counts: &[(myoflow_schema::Service, u64)]) -> Map<String, Value> {
    counts
        .iter()
        .map(|(service, n)| (service.suffix().to_owned(), json!(n)))
        .collect()
}

/// The stage's `extra` object with `"runtime"` added (a non-object extra is left as it is;
/// null becomes an object of its own).
fn with_runtime(extra: Value, runtime: Map<String, Value>, input_age_ns: [u64; 3]) -> Value {
    let mut runtime = runtime;
    runtime.insert("input_age_ns".into(), json!(input_age_ns));
    let mut out = Map::new();
    out.insert("runtime".into(), Value::Object(runtime));
    match extra {
        Value::Null => Value::Object(out),
        Value::Object(fields) => {
            out.extend(fields);
            Value::Object(out)
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Schedule, StageConfig};
    use std::time::Duration;

    #[test]
    fn a_step_past_the_next_deadline_is_an_overrun_and_its_successor_a_late_wake() {
        let ns = format!("rt-overrun-{}", std::process::id());
        let period = Duration::from_millis(1);
        let mut stage = Stage::new(StageConfig::new(
            &ns,
            "clock",
            Schedule::Periodic { period },
        ))
        .unwrap();
        let tick = stage
            .wait()
            .unwrap()
            .unwrap()
            .tick
            .expect("a periodic tick");
        let before = stage.overruns();
        // Three periods inside one step: it completes two deadlines after its period ended
        // however late it started, so it overran, and the next wake-up is over half a period
        // behind the oldest deadline it serves (the one it skipped).
        std::thread::sleep(3 * period);
        let next = stage
            .wait()
            .unwrap()
            .unwrap()
            .tick
            .expect("a periodic tick");
        assert!(
            next.index > tick.index + 1,
            "deadlines passed during the step"
        );
        assert_eq!(stage.overruns(), before + 1);
        let json = runtime_json(&stage);
        assert_eq!(json["overruns"], before + 1, "{json}");
        assert_ne!(json["late_half_period"], 0, "{json}");
        assert!(stage.deadline_misses() >= next.missed);
    }

    #[test]
    fn runtime_goes_into_any_extra_object() {
        let rt = |steps| {
            let Value::Object(m) = json!({"steps": steps, "hops": {}}) else {
                unreachable!()
            };
            m
        };
        let age = [1, 2, 3];
        let want = json!({"steps": 3, "hops": {}, "input_age_ns": [1, 2, 3]});
        assert_eq!(
            with_runtime(Value::Null, rt(3), age),
            json!({ "runtime": want })
        );
        assert_eq!(
            with_runtime(json!({}), rt(3), age),
            json!({ "runtime": want })
        );
        let merged = with_runtime(json!({"echoed": 4}), rt(3), age);
        assert_eq!(merged, json!({"runtime": want, "echoed": 4}));
        assert_eq!(with_runtime(json!([1]), rt(3), age), json!([1]));
    }

    #[test]
    fn a_nan_or_a_quote_in_a_summary_is_still_json() {
        let extra = serde_json::to_value(json!({"ratio": f64::NAN, "name": "a \"b\""})).unwrap();
        let text = with_runtime(extra, Map::new(), [0; 3]).to_string();
        let back: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back["ratio"], Value::Null);
        assert_eq!(back["name"], "a \"b\"");
    }
}
