//! The one line a stage prints on stdout when it stops, for the supervisor's summary.

use crate::Stage;
use crate::stats::Histograms;
use std::fmt::Write;

/// Prefix of the summary line; the supervisor reads the JSON object after it.
pub const SUMMARY_PREFIX: &str = "MYOFLOW-SUMMARY ";

/// Prints `MYOFLOW-SUMMARY {…}` with the stage's final statistics and `extra_json` (a JSON
/// value the stage adds: trial outcomes, counters) to stdout.
/// A closed stdout (the supervisor gone) is ignored: the stage is stopping anyway.
pub fn print_summary(stage: &Stage, extra_json: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{SUMMARY_PREFIX}{}", summary_json(stage, extra_json));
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
/// keeps only `extra` of the stage's own fields, so the same object is also put first into
/// `extra` as `"runtime"` (with `input_age_ns`): `myoflow run --json` then carries it.
pub fn summary_json(stage: &Stage, extra_json: &str) -> String {
    let hb = stage.stats();
    let runtime = runtime_json(stage);
    format!(
        "{{\"stage\":\"{}\",\"pid\":{},\"messages_in\":{},\"messages_out\":{},\"deadline_misses\":{},\"processing_ns\":[{},{},{}],\"input_age_ns\":[{},{},{}],{},\"extra\":{}}}",
        hb.stage_name().replace('"', "'"),
        hb.pid,
        hb.messages_in,
        hb.messages_out,
        hb.deadline_misses,
        hb.processing_ns[0],
        hb.processing_ns[1],
        hb.processing_ns[2],
        hb.input_age_ns[0],
        hb.input_age_ns[1],
        hb.input_age_ns[2],
        &runtime[1..runtime.len() - 1],
        with_runtime(extra_json, &runtime, hb.input_age_ns),
    )
}

/// `{"steps":…,"deadlines":…,"period_ns":…,"overruns":…,"late_half_period":…,"wake_late_ns":[…],"hops":{…},
/// "dropped":{service: samples lost},"realtime":{"pinned_cpu":…,"fifo_priority":…,
/// "memory_locked":…}}`.
fn runtime_json(stage: &Stage) -> String {
    let (hist, shared, steps, deadlines, period_ns, late) = stage.summary_stats();
    let mut s = format!(
        "{{\"steps\":{steps},\"deadlines\":{deadlines},\"period_ns\":{period_ns},\"overruns\":{},\
         \"late_half_period\":{},\"wake_late_ns\":{},\"hops\":{{",
        late.overran,
        late.late_half,
        Histograms::percentiles_json(&hist.wake_late)
    );
    for (i, (service, h)) in shared.hops.borrow().iter().enumerate() {
        let _ = write!(
            s,
            "{}\"{}\":{}",
            if i == 0 { "" } else { "," },
            service.suffix(),
            Histograms::percentiles_json(h)
        );
    }
    // Samples lost per input service (publisher seq gaps): loss is counted, never silent.
    s.push_str("},\"dropped\":{");
    for (i, (service, n)) in shared.dropped.borrow().iter().enumerate() {
        let _ = write!(
            s,
            "{}\"{}\":{n}",
            if i == 0 { "" } else { "," },
            service.suffix()
        );
    }
    // What of the configured real-time settings is in force (null: not asked for, or refused).
    let rt = stage.realtime();
    let opt = |v: Option<i64>| v.map_or_else(|| "null".to_owned(), |v| v.to_string());
    let _ = write!(
        s,
        "}},\"realtime\":{{\"pinned_cpu\":{},\"fifo_priority\":{},\"memory_locked\":{}}}}}",
        opt(rt.pinned_cpu.map(|c| c as i64)),
        opt(rt.fifo_priority.map(i64::from)),
        rt.memory_locked
    );
    s
}

/// The stage's `extra` object with `"runtime"` as its first member (a non-object extra is
/// left as it is).
fn with_runtime(extra_json: &str, runtime: &str, input_age_ns: [u64; 3]) -> String {
    let runtime = format!(
        "\"runtime\":{},\"input_age_ns\":[{},{},{}]}}",
        &runtime[..runtime.len() - 1],
        input_age_ns[0],
        input_age_ns[1],
        input_age_ns[2]
    );
    let extra = extra_json.trim();
    if extra.is_empty() || extra == "null" {
        return format!("{{{runtime}}}");
    }
    match extra.strip_prefix('{') {
        Some(rest) if rest.trim_start().starts_with('}') => format!("{{{runtime}}}"),
        Some(rest) => format!("{{{runtime},{rest}"),
        None => extra.to_owned(),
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
        assert!(
            json.contains(&format!("\"overruns\":{},", before + 1)),
            "{json}"
        );
        assert!(!json.contains("\"late_half_period\":0,"), "{json}");
        assert!(stage.deadline_misses() >= next.missed);
    }

    #[test]
    fn runtime_goes_first_into_any_extra_object() {
        let rt = "{\"steps\":3,\"hops\":{}}";
        let age = [1, 2, 3];
        let want = "\"runtime\":{\"steps\":3,\"hops\":{},\"input_age_ns\":[1,2,3]}";
        assert_eq!(with_runtime("", rt, age), format!("{{{want}}}"));
        assert_eq!(with_runtime("null", rt, age), format!("{{{want}}}"));
        assert_eq!(with_runtime("{ }", rt, age), format!("{{{want}}}"));
        assert_eq!(
            with_runtime("{\"echoed\":4}", rt, age),
            format!("{{{want},\"echoed\":4}}")
        );
        assert_eq!(with_runtime("[1]", rt, age), "[1]");
    }
}
