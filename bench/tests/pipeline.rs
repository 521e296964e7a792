//! The `pipeline` command end to end: a short real-time run of the fake pipeline as processes
//! (`myoflow run`) reports every hop and writes its files. No timing asserts.

mod common;

use std::path::PathBuf;

#[test]
fn pipeline_reports_every_hop_with_non_negative_latencies() {
    let bench = PathBuf::from(env!("CARGO_BIN_EXE_myoflow-bench"));
    let myoflow = bench.with_file_name("myoflow");
    assert!(
        myoflow.is_file(),
        "{} not built: run `cargo build --workspace --bins` (the stages too)",
        myoflow.display()
    );
    let out = common::scratch("pipeline");
    let (report, _) = common::bench_json(
        &[
            "pipeline",
            "config/pipelines/fake-realtime.toml",
            "--duration",
            "2.5",
        ],
        &out,
    );
    let hops = report["hops"].as_array().expect("hops");
    let has = |service: &str, consumer: &str| {
        hops.iter()
            .find(|h| h["service"] == service && h["consumer"] == consumer)
            .unwrap_or_else(|| panic!("hop {service} -> {consumer} in {hops:?}"))
    };
    for (service, consumer) in myoflow_bench::pipeline::analysis::REQUIRED_HOPS {
        let h = has(service, consumer);
        let l = &h["latency"];
        for k in ["p50_ns", "p99_ns", "p999_ns", "max_ns", "count"] {
            assert!(
                l[k].as_u64().is_some(),
                "{service}: {k} is a count >= 0: {h}"
            );
        }
        assert!(l["p99_ns"].as_u64() >= l["p50_ns"].as_u64(), "{h}");
        assert!(l["max_ns"].as_u64() >= l["p99_ns"].as_u64(), "{h}");
    }
    // The 1 kHz hops carry data in 2.5 s (corrections only come at a trial's end).
    for (service, consumer) in [
        ("muscle_ref", "motor-driver"),
        ("sensor_reading", "motor-driver"),
        ("motor_command", "fake-hardware"),
        ("stereo_frame", "triangulation"),
    ] {
        assert!(has(service, consumer)["latency"]["count"].as_u64() > Some(0));
    }
    let fast = report["fast_loop"].as_array().expect("fast_loop");
    for stage in ["converter", "motor-driver", "fake-hardware"] {
        assert!(fast.iter().any(|s| s == stage), "{stage} in {fast:?}");
    }
    assert!(report["end_to_end"]["p50_ns"].as_u64() > Some(0));
    assert!(report["control_loop"]["p50_ns"].as_u64() > Some(0));
    for f in [
        "pipeline.json",
        "pipeline-hops.csv",
        "pipeline-breakdown.svg",
    ] {
        let text = std::fs::read_to_string(out.join(f)).expect(f);
        assert!(!text.is_empty(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("pipeline-hops.csv")).unwrap();
    assert!(csv.contains("stereo_frame,camera,triangulation,"), "{csv}");
    let _ = std::fs::remove_dir_all(&out);
}
