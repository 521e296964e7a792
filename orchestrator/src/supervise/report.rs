//! The run's summary: per-stage JSON and the terminal table.

use myoflow_schema::Heartbeat;
use serde_json::{Map, Value, json};

/// A stage's counters for the summary: from its closing summary line where it printed one,
/// else from its last heartbeat (a stage that was killed prints none).
pub fn stage_counters(summary: Option<&Value>, hb: Option<&Heartbeat>) -> Map<String, Value> {
    let field = |k: &str| summary.and_then(|s| s.get(k).cloned());
    let num = |k: &str, v: u64| field(k).and_then(|x| x.as_u64()).unwrap_or(v);
    let proc_ns =
        field("processing_ns").unwrap_or_else(|| json!(hb.map_or([0; 3], |h| h.processing_ns)));
    let mut m = Map::new();
    for (k, v) in [
        (
            "messages_in",
            json!(num("messages_in", hb.map_or(0, |h| h.messages_in))),
        ),
        (
            "messages_out",
            json!(num("messages_out", hb.map_or(0, |h| h.messages_out))),
        ),
        (
            "deadline_misses",
            json!(num("deadline_misses", hb.map_or(0, |h| h.deadline_misses))),
        ),
        ("processing_ns_p50_p99_max", proc_ns),
        ("extra", field("extra").unwrap_or(Value::Null)),
    ] {
        m.insert(k.to_owned(), v);
    }
    m
}

pub fn print_table(report: &Value) {
    println!(
        "pipeline '{}' (namespace '{}'): {:.2} s, {} trial(s) ended",
        report["pipeline"].as_str().unwrap_or(""),
        report["namespace"].as_str().unwrap_or(""),
        report["wall_s"].as_f64().unwrap_or(0.0),
        report["trials_ended"]
    );
    println!(
        "{:16} {:>8} {:>10} {:>10} {:>10} {:>10} {:>8} {:>8} {:>10} {:>8}",
        "stage",
        "pid",
        "in",
        "out",
        "p50 us",
        "p99 us",
        "missed",
        "dropped",
        "superseded",
        "restarts"
    );
    for s in report["stages"].as_array().into_iter().flatten() {
        let p = |i: usize| s["processing_ns_p50_p99_max"][i].as_f64().unwrap_or(0.0) / 1000.0;
        println!(
            "{:16} {:>8} {:>10} {:>10} {:>10.1} {:>10.1} {:>8} {:>8} {:>10} {:>8}",
            s["name"].as_str().unwrap_or(""),
            s["pid"].to_string(),
            s["messages_in"].to_string(),
            s["messages_out"].to_string(),
            p(0),
            p(1),
            s["deadline_misses"].to_string(),
            s["dropped"].to_string(),
            s["superseded"].to_string(),
            s["restarts"].to_string()
        );
    }
    println!(
        "{:16} {:>10} {:>10} {:>8} {:>10}",
        "service", "messages", "rate Hz", "dropped", "superseded"
    );
    for (name, f) in report["services"].as_object().into_iter().flatten() {
        println!(
            "{:16} {:>10} {:>10.1} {:>8} {:>10}",
            name,
            f["messages"].to_string(),
            f["rate_hz"].as_f64().unwrap_or(f64::NAN),
            f["dropped"].as_u64().unwrap_or(0),
            f["superseded"].as_u64().unwrap_or(0)
        );
    }
    if let Some(s) = report["stopped_by"].as_str() {
        println!("stopped by {s}");
    }
    if let Some(f) = report["failure"].as_str() {
        println!("FAILED: {f}");
    }
    for t in report["trials"].as_array().into_iter().flatten() {
        println!(
            "  trial {}: {}",
            t["trial"],
            if t["hit"].as_bool() == Some(true) {
                "HIT".to_owned()
            } else {
                format!("miss by {} m", t["miss_distance_m"])
            }
        );
    }
}
