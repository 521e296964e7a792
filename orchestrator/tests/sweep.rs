//! `myoflow experiment sweep` end to end on three robots (identities), each experiment a
//! real lockstep pipeline in its own namespace: the table's JSON, the rates and the report,
//! and the outcomes on robots other than the shipped one. Needs the stage binaries next to
//! `myoflow` (`cargo build --workspace --bins`).
//!
//! Identity 14 is the shipped robot. On 42 the racket marker is not seen at the hit time:
//! before the agonist modifier estimated the racket's model error from every frame that saw
//! it, the modifier skipped its correction there and all swings missed by 157-193 mm.
//! Identity 1's planned swing hits: a robot the modifiers must not spoil.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn sweep_corrects_robots_other_than_the_shipped_one() {
    let out = std::env::temp_dir().join(format!("myoflow-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args([
            "experiment",
            "sweep",
            "--identities",
            "1,14,42",
            "--jobs",
            "2",
            "--json",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let json: Value = serde_json::from_slice(&run.stdout)
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {stderr}"));
    let rows = json["identities"].as_array().expect("identities");
    let ids: Vec<u64> = rows
        .iter()
        .map(|r| r["identity"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, [1, 14, 42], "{json}");
    for r in rows {
        assert!(r["error"].is_null(), "{r}");
        let miss = r["planned_miss_m"].as_f64().expect("planned_miss_m");
        assert_eq!(r["planned_miss"] == true, miss > 0.0, "{r}");
        // Every robot whose planned swing misses hits by swing 3; one that hits as planned
        // keeps hitting from swing 1.
        assert_eq!(r["hit_by_swing_3"], true, "{r}");
        let first = r["first_hit_swing"].as_u64().unwrap();
        assert_eq!(first, if miss > 0.0 { 2 } else { 1 }, "{r}");
        for key in [
            "antagonist_peak_ratio",
            "antagonist_mean_ratio",
            "agonist_mean_ratio",
            "hand_error_ratio",
        ] {
            let x = r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}"));
            assert!(x.is_finite() && x > 0.0, "{key} in {r}");
        }
        // Experiment 1 on every robot: the antagonists' internal force comes down.
        assert!(r["antagonist_mean_ratio"].as_f64().unwrap() < 0.7, "{r}");
    }
    let row = |id: u64| rows.iter().find(|r| r["identity"] == id).unwrap();
    assert_eq!(row(14)["planned_miss"], true);
    assert_eq!(row(42)["planned_miss"], true);
    assert_eq!(row(1)["planned_miss"], false);
    // The shipped robot meets both experiments as the paper reports them.
    assert_eq!(row(14)["experiment1_met"], true, "{json}");
    assert_eq!(row(14)["experiment2_met"], true, "{json}");
    // Robot 42: miss, hit, hit, and swing 3's antagonist mean at least 30 % lower.
    assert_eq!(row(42)["experiment2_met"], true, "{json}");
    // The ideal robot (no path error) ran experiment 1 beside them: its corrected peak is
    // the floor, what the motion itself needs. The modifier does not raise it there, and
    // the shipped robot's first peak is more than twice it, most of its excess removed.
    let ideal = &json["ideal_robot"];
    assert!(ideal["error"].is_null(), "{ideal}");
    let floor = ideal["floor_N"].as_f64().expect("floor_N");
    let first = ideal["antagonist_peak_N"][0]
        .as_f64()
        .expect("ideal motion 1");
    assert!(floor > 0.0 && floor <= first, "{ideal}");
    assert_eq!(row(14)["experiment1_halvable"], true, "{json}");
    assert!(row(14)["antagonist_peak_N"].as_f64().unwrap() >= 2.0 * floor);
    assert!(
        row(14)["experiment1_excess_ratio"].as_f64().unwrap() < 0.5,
        "{json}"
    );
    // What each motion needed of an antagonist on its own robot (the plant's truth), over
    // motion 1's peak: an offset's worth at least, never the whole uncorrected peak, whose
    // internal force is not needed; on the shipped robot, which met experiment 1, low
    // enough in motion 2 for the peak criterion.
    for r in rows {
        for key in ["experiment1_need1_ratio", "experiment1_need2_ratio"] {
            let x = r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}"));
            assert!(x > 0.05 && x < 1.0, "{key} in {r}");
        }
    }
    assert!(
        row(14)["experiment1_need2_ratio"].as_f64().unwrap() <= 0.5,
        "{json}"
    );
    let rates = &json["rates"];
    assert_eq!(rates["identities"], 3);
    assert_eq!(rates["planned_misses"], 2);
    assert_eq!(rates["hit_by_swing_3"], 1.0, "{rates}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("(sweep_outcomes.png)"), "{md}");
    assert!(md.contains("| 42 |"), "{md}");
    assert!(md.contains("The ideal robot"), "{md}");
    assert!(
        md.contains("pose hold"),
        "the report names the departures: {md}"
    );
    for f in ["sweep_outcomes.svg", "sweep_outcomes.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 0, "{f}");
    }
    assert!(
        !out.join("identity-14/badminton/run.mcap").exists(),
        "recordings are deleted once read"
    );
    let _ = std::fs::remove_dir_all(&out);
}
