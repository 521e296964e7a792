//! The one line a stage prints on stdout when it stops, for the supervisor's summary.

use crate::Stage;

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
pub fn summary_json(stage: &Stage, extra_json: &str) -> String {
    let hb = stage.stats();
    format!(
        "{{\"stage\":\"{}\",\"pid\":{},\"messages_in\":{},\"messages_out\":{},\"deadline_misses\":{},\"processing_ns\":[{},{},{}],\"input_age_ns\":[{},{},{}],\"extra\":{}}}",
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
        if extra_json.is_empty() {
            "null"
        } else {
            extra_json
        },
    )
}
