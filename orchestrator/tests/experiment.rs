//! `myoflow experiment antagonist|badminton` end to end: the real pipeline (lockstep, every
//! stage its own process), its recording, the JSON, the figures and the report. Needs the
//! stage binaries next to `myoflow` (`cargo build --workspace --bins`).
//!
//! The first two check what the commands produce and that it is self-consistent; the last
//! two assert the paper's outcomes that issue 6 asks of the shipped robot.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn stage_binaries_built() {
    let dir = Path::new(env!("CARGO_BIN_EXE_myoflow")).parent().unwrap();
    for name in [
        "myoflow-fake-hardware",
        "myoflow-camera",
        "myoflow-triangulation",
        "myoflow-modifier",
        "myoflow-converter",
        "myoflow-motor-driver",
    ] {
        assert!(
            dir.join(name).is_file(),
            "{name} not built: run `cargo build --workspace --bins`"
        );
    }
}

/// Runs `myoflow experiment <which> --json` from the repository root into a scratch folder.
fn experiment(which: &str, tag: &str, extra: &[&str]) -> (Value, PathBuf) {
    stage_binaries_built();
    let out = std::env::temp_dir().join(format!("myoflow-experiment-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let ns = format!("exp-{}-{tag}", std::process::id());
    let run = Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(["experiment", which, "--json", "--namespace", &ns, "--out"])
        .arg(&out)
        .args(extra)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{which}: {stderr}");
    let json: Value = serde_json::from_slice(&run.stdout)
        .unwrap_or_else(|e| panic!("{which}: stdout is not JSON ({e}): {stderr}"));
    (json, out)
}

fn assert_files(out: &Path, names: &[&str]) {
    for name in names {
        let path = out.join(name);
        let len = std::fs::metadata(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .len();
        assert!(len > 0, "{} is empty", path.display());
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for name in names
        .iter()
        .filter(|n| n.ends_with(".png") || n.ends_with(".svg"))
    {
        assert!(
            md.contains(&format!("({name})")),
            "report.md links no {name}:\n{md}"
        );
    }
}

fn finite(v: &Value, key: &str) -> f64 {
    let x = v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"));
    assert!(x.is_finite() && x >= 0.0, "{key} = {x}");
    x
}

#[test]
fn antagonist_experiment_reports_every_motion_and_writes_its_figure() {
    let (json, out) = experiment("antagonist", "ant", &["--seed", "2"]);
    let motions = json["motions"].as_array().expect("motions");
    assert_eq!(motions.len(), 2, "{json}");
    for (k, m) in motions.iter().enumerate() {
        assert_eq!(m["trial"], k as u64 + 1);
        let peak = finite(m, "antagonist_peak_N");
        let mean = finite(m, "antagonist_mean_N");
        assert!(peak >= mean, "{m}");
        finite(m, "agonist_mean_N");
        // The hand moves: the error is some millimetres at least, and under a metre.
        let e = finite(m, "hand_rms_error_m");
        assert!(e > 1e-4 && e < 1.0, "{m}");
    }
    assert_eq!(json["seed"], 2);
    assert_eq!(
        json["identity"], 14,
        "the shipped robot unless --identity says otherwise"
    );
    assert!(json["log_hash"].is_string(), "{json}");
    assert_files(
        &out,
        &[
            "report.md",
            "muscle_length_tension.svg",
            "muscle_length_tension.png",
            "per_motion.svg",
            "per_motion.png",
            "run.mcap",
        ],
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn badminton_experiment_reports_every_swing_and_writes_its_figures() {
    let (json, out) = experiment("badminton", "bad", &[]);
    let swings = json["swings"].as_array().expect("swings");
    assert_eq!(swings.len(), 3, "{json}");
    for (k, s) in swings.iter().enumerate() {
        assert_eq!(s["trial"], k as u64 + 1);
        // Exactly one of a miss distance and a hit point, as hit says.
        let hit = s["hit"].as_bool().expect("hit");
        assert_eq!(s["miss_distance_m"].is_null(), hit, "{s}");
        let uv = &s["hit_point_on_face_m"];
        assert_eq!(uv.is_null(), !hit, "{s}");
        if hit {
            let uv = uv.as_array().unwrap();
            assert_eq!(uv.len(), 2);
            // Inside the face ellipse (0.14 x 0.11 m) enlarged by the cork radius.
            let (u, v) = (uv[0].as_f64().unwrap(), uv[1].as_f64().unwrap());
            assert!((u / 0.155).powi(2) + (v / 0.125).powi(2) <= 1.0, "{s}");
        } else {
            assert!(finite(s, "miss_distance_m") > 0.0, "{s}");
        }
        assert!(finite(s, "antagonist_peak_N") >= finite(s, "antagonist_mean_N"));
        finite(s, "agonist_mean_N");
    }
    // Lockstep loses nothing: every stage's input counts no gap. The camera renders 30 Hz
    // frames from the newest of the 1 kHz world states on purpose, and counts the rest as
    // superseded, apart from losses, in the JSON and the report.
    assert_eq!(json["dropped"], serde_json::json!({}), "{json}");
    // No stage was restarted (a restarted one would have lost what it learned).
    assert_eq!(json["restarts"], serde_json::json!({}), "{json}");
    let superseded = json["superseded"]["camera"]["world_state"].as_u64();
    assert!(superseded.is_some_and(|n| n > 0), "{}", json["superseded"]);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("Samples lost (lockstep clock): none on any stage's input.")
            && md.contains("Superseded by design, not lost: camera `world_state`"),
        "{md}"
    );
    assert_files(
        &out,
        &[
            "report.md",
            "swing_trajectories.svg",
            "swing_trajectories.png",
            "swing_tensions.svg",
            "swing_tensions.png",
            "per_swing.svg",
            "per_swing.png",
            "run.mcap",
        ],
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Experiment 2's outcomes (issue 6) on the shipped robot, for two seeds: the swing planned
/// on the model alone misses, the agonist modifier's correction from what the cameras saw
/// makes swing 2 hit, and swing 3 (both modifiers) hits with the antagonist mean at least
/// 30 % below swing 2's. Measured for seeds 1-5: -72 %.
#[test]
fn badminton_swing_one_misses_and_the_corrected_swings_hit() {
    for seed in ["3", "4"] {
        let (json, out) = experiment("badminton", &format!("outcome{seed}"), &["--seed", seed]);
        let swings = json["swings"].as_array().expect("swings");
        let hits: Vec<bool> = swings.iter().map(|s| s["hit"] == true).collect();
        assert_eq!(hits, [false, true, true], "seed {seed}: {json}");
        let mean = |k: usize| swings[k]["antagonist_mean_N"].as_f64().unwrap();
        assert!(mean(2) <= 0.7 * mean(1), "seed {seed}: {json}");
        let _ = std::fs::remove_dir_all(&out);
    }
}

/// Experiment 1's outcomes (issue 6) on the shipped robot, for two seeds: after one
/// correction the antagonist peak is at most half, the mean far lower, the agonists pull
/// less, and the hand tracks the plan no more than 10 % worse. Measured for seeds 1-5: peak
/// x0.46, mean -74 %, agonist mean -40 %, hand error +1.7 %. Without the pose hold (the
/// paper's Eq. 1 alone) the peak is x0.58: on an antagonistic pair one correction then
/// removes only C*k/2 of the tension above the threshold.
#[test]
fn antagonist_modifier_cuts_internal_force_without_losing_the_hand() {
    for seed in ["1", "5"] {
        let (json, out) = experiment("antagonist", &format!("outcome{seed}"), &["--seed", seed]);
        let m = json["motions"].as_array().expect("motions");
        let get = |k: usize, key: &str| m[k][key].as_f64().unwrap();
        assert!(
            get(1, "antagonist_peak_N") <= 0.5 * get(0, "antagonist_peak_N"),
            "seed {seed}: {json}"
        );
        assert!(
            get(1, "antagonist_mean_N") <= 0.4 * get(0, "antagonist_mean_N"),
            "seed {seed}: {json}"
        );
        assert!(
            get(1, "agonist_mean_N") < get(0, "agonist_mean_N"),
            "seed {seed}: {json}"
        );
        assert!(
            get(1, "hand_rms_error_m") <= 1.1 * get(0, "hand_rms_error_m"),
            "seed {seed}: {json}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}
