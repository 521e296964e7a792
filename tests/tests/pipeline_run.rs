//! `myoflow run`: every stage in its own process over iceoryx2, on fake hardware.

use serde_json::Value;
use std::process::{Command, Output};

mod support;
use support::{myoflow, root};

fn namespace(tag: &str) -> String {
    format!("e2e-{}-{tag}", std::process::id())
}

fn run(pipeline: &str, ns: &str, duration: &str) -> std::process::Child {
    Command::new(myoflow())
        .current_dir(root())
        .args([
            "run",
            pipeline,
            "--duration",
            duration,
            "--json",
            "--namespace",
            ns,
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn report(out: Output) -> Value {
    assert!(
        out.status.success(),
        "myoflow run failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn rate(r: &Value, service: &str) -> f64 {
    r["services"][service]["rate_hz"].as_f64().unwrap_or(0.0)
}

/// No iceoryx2 file of the namespace is left in /dev/shm.
fn assert_clean(ns: &str) {
    let prefix = format!("iox2_mf_{ns}.");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(&prefix))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn the_fake_pipeline_runs_as_separate_processes_at_its_rates() {
    let ns = namespace("full");
    let r = report(
        run("config/pipelines/fake-realtime.toml", &ns, "4")
            .wait_with_output()
            .unwrap(),
    );
    let stages = r["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 6);
    let mut pids: Vec<u64> = stages.iter().map(|s| s["pid"].as_u64().unwrap()).collect();
    pids.sort();
    pids.dedup();
    assert_eq!(pids.len(), 6, "every stage in its own process");
    assert!(!pids.contains(&u64::from(std::process::id())));
    for s in stages {
        assert_eq!(s["exit"], "exit status: 0", "{s}");
        assert!(
            s["messages_out"].as_u64().unwrap() > 0,
            "{} published nothing",
            s["name"]
        );
    }
    // Loose bounds: a loaded 2-core CI machine still keeps these within a factor of two.
    for svc in [
        "muscle_ref",
        "muscle_state",
        "motor_command",
        "sensor_reading",
    ] {
        let hz = rate(&r, svc);
        assert!((500.0..1100.0).contains(&hz), "{svc} at {hz} Hz");
    }
    for svc in ["stereo_frame", "targets"] {
        let hz = rate(&r, svc);
        assert!((15.0..40.0).contains(&hz), "{svc} at {hz} Hz");
    }
    // The shuttle is always in view; the triangulation sees it.
    let tri = stages
        .iter()
        .find(|s| s["name"] == "triangulation")
        .unwrap();
    assert!(tri["extra"]["shuttle_seen"].as_u64().unwrap() > 0, "{tri}");
    assert_eq!(r["leftover_shm_files"].as_array().unwrap().len(), 0);
    assert_clean(&ns);
}

#[test]
fn two_pipelines_in_different_namespaces_do_not_interfere() {
    // The control loop only (no vision), twice at once.
    let dir = std::env::temp_dir().join(format!("myoflow-two-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let full = std::fs::read_to_string(root().join("config/pipelines/fake.toml")).unwrap();
    let control: String = full
        .split("[[stage]]")
        .enumerate()
        .filter(|(i, part)| {
            *i == 0 || !(part.contains("myoflow-camera") || part.contains("myoflow-triangulation"))
        })
        .map(|(i, part)| {
            if i == 0 {
                part.to_owned()
            } else {
                format!("[[stage]]{part}")
            }
        })
        .collect();
    let file = dir.join("control.toml");
    std::fs::write(&file, control).unwrap();
    let (a, b) = (namespace("a"), namespace("b"));
    let pa = run(file.to_str().unwrap(), &a, "2.5");
    let pb = run(file.to_str().unwrap(), &b, "2.5");
    let (ra, rb) = (
        report(pa.wait_with_output().unwrap()),
        report(pb.wait_with_output().unwrap()),
    );
    for (r, ns) in [(&ra, &a), (&rb, &b)] {
        assert_eq!(r["namespace"], ns.as_str());
        assert_eq!(r["stages"].as_array().unwrap().len(), 4);
        // Had the two converters shared a service, each monitor would see twice the rate.
        let hz = rate(r, "muscle_ref");
        assert!((500.0..1100.0).contains(&hz), "{ns}: muscle_ref at {hz} Hz");
        assert_eq!(
            r["services"]["stereo_frame"]["messages"], 0,
            "no camera in this pipeline"
        );
        assert_clean(ns);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
