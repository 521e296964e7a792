//! The `transport` command end to end, with the pong side in real child processes: a tiny
//! verified run of every transport writes its table data, `.hgrm` files and plots.

mod common;

#[test]
fn transport_runs_every_transport_across_processes_and_writes_its_files() {
    let out = common::scratch("cli");
    let (report, stderr) = common::bench_json(
        &[
            "transport",
            "--sizes",
            "64,5000",
            "--iterations",
            "20",
            "--warmup",
            "2",
            "--budget",
            "0",
            "--verify",
        ],
        &out,
    );
    let results = report["results"].as_array().expect("results");
    assert_eq!(results.len(), 14, "7 transports x 2 sizes:\n{stderr}");
    for r in results {
        assert_eq!(r["hops"], 40, "{r}");
        assert_eq!(r["round_trips"], 20, "{r}");
        let hgrm = out.join(r["hgrm"].as_str().expect("hgrm path"));
        let text = std::fs::read_to_string(&hgrm).expect("the .hgrm file");
        assert!(text.contains("Total count    =           40]"), "{hgrm:?}");
    }
    assert!(report["failures"].as_array().is_some_and(|f| f.is_empty()));
    // The 3,110,400 B ratios need that size; with 64 and 5000 B only the per-size ones exist.
    assert!(!report["ratios"].as_array().expect("ratios").is_empty());
    for svg in [
        "transport-64.svg",
        "transport-5000.svg",
        "transport-p50.svg",
    ] {
        let text = std::fs::read_to_string(out.join(svg)).expect("plot");
        assert!(text.contains("stage runtime, event"), "{svg} has a legend");
    }
    let _ = std::fs::remove_dir_all(&out);
}
