//! Experiment 2's pipeline split over two "computers": two namespaces on this machine, each
//! with its own `myoflow run`, bridged over 127.0.0.1 (config/pipelines/split-*.toml, with
//! this test's own namespaces and free ports). The vision (fake cameras, triangulation) is
//! on one side, the 1 kHz loop and the modifier on the other: the swings must come out as
//! in the single-host real-time run (miss, hit, hit), which needs the world state to reach
//! the cameras and the targets to reach the modifier through the bridges, and each side's
//! `myoflow status` must show the other side's stages.

use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{myoflow, root};

/// Two distinct free TCP ports on 127.0.0.1 (held together while chosen).
fn free_ports() -> (u16, u16) {
    let a = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let b = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// A copy of `file` with this test's namespaces and ports.
fn adapt(file: &str, dir: &std::path::Path, names: [(&str, &str); 4]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(root().join(file)).unwrap();
    for (from, to) in names {
        text = text.replace(from, to);
    }
    let out = dir.join(std::path::Path::new(file).file_name().unwrap());
    std::fs::write(&out, text).unwrap();
    out
}

fn status(ns: &str) -> Value {
    let out = Command::new(myoflow())
        .args(["status", "--namespace", ns, "--once", "--json"])
        .output()
        .unwrap();
    serde_json::from_slice(&out.stdout).unwrap_or(Value::Null)
}

fn shows(status: &Value, stage: &str) -> bool {
    status["stages"].as_array().is_some_and(|s| {
        s.iter()
            .any(|s| s["stage"] == stage && s["health"] == "RUNNING" && s["remote"] == true)
    })
}

#[test]
fn the_split_pipeline_swings_as_the_single_host_one_through_two_bridges() {
    let pid = std::process::id();
    let (vision_ns, control_ns) = (format!("e2e-sv-{pid}"), format!("e2e-sc-{pid}"));
    let (pv, pc) = free_ports();
    let dir = std::env::temp_dir().join(format!("myoflow-split-{pid}"));
    std::fs::create_dir_all(&dir).unwrap();
    let names = [
        ("\"split-vision\"", &*format!("\"{vision_ns}\"")),
        ("\"split-control\"", &*format!("\"{control_ns}\"")),
        ("127.0.0.1:7447", &*format!("127.0.0.1:{pv}")),
        ("127.0.0.1:7448", &*format!("127.0.0.1:{pc}")),
    ];
    let vision_file = adapt("config/pipelines/split-vision.toml", &dir, names);
    let control_file = adapt("config/pipelines/split-control.toml", &dir, names);
    let run = |file: &std::path::Path| {
        Command::new(myoflow())
            .current_dir(root())
            .args(["run"])
            .arg(file)
            .args(["--json", "--seed", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let vision = run(&vision_file);
    let control = run(&control_file);
    // While it runs, each side's status shows the other side's stages.
    let t0 = Instant::now();
    let (mut remote_vision, mut remote_control) = (false, false);
    while !(remote_vision && remote_control) && t0.elapsed() < Duration::from_secs(20) {
        // Each status is a process that joins the namespace: a few, not a busy loop (the
        // swings run in real time on this machine's two cores).
        std::thread::sleep(Duration::from_secs(1));
        let c = status(&control_ns);
        remote_vision |= shows(&c, "triangulation") && shows(&c, "camera");
        let v = status(&vision_ns);
        remote_control |= shows(&v, "motor-driver") && shows(&v, "fake-hardware");
    }
    let control = control.wait_with_output().unwrap();
    let vision = vision.wait_with_output().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let report = |out: &std::process::Output, side: &str| -> Value {
        assert!(
            out.status.success(),
            "{side} failed: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            String::from_utf8_lossy(&out.stdout)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let (c, v) = (report(&control, "control"), report(&vision, "vision"));
    assert!(
        remote_vision,
        "control's status never showed the vision stages"
    );
    assert!(
        remote_control,
        "vision's status never showed the control stages"
    );
    let swings: Vec<(u64, bool)> = c["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["trial"].as_u64().unwrap(), t["hit"].as_bool().unwrap()))
        .collect();
    assert_eq!(
        swings,
        [(1, false), (2, true), (3, true)],
        "{}",
        c["trials"]
    );
    // The vision side saw the trials end through the bridged motion events.
    assert_eq!(v["trials_ended"], 3, "{v}");
    let bridge = |r: &Value, ns: &str| -> Value {
        r["stages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == format!("bridge-{ns}").as_str())
            .map(|s| s["extra"]["bridge"].clone())
            .unwrap_or_else(|| panic!("no bridge stage in {r}"))
    };
    let routes = |b: &Value, dir: &str, service: &str| -> u64 {
        b["routes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["direction"] == dir && r["service"] == service)
            .and_then(|r| r["forwarded"].as_u64())
            .unwrap_or(0)
    };
    let (bc, bv) = (bridge(&c, &control_ns), bridge(&v, &vision_ns));
    // Targets at the cameras' 30 Hz for the three swings crossed vision -> control.
    let targets = routes(&bc, "in", "targets");
    assert!(targets > 100, "{bc}");
    assert!(routes(&bv, "out", "targets") >= targets, "{bv}");
    assert!(routes(&bv, "in", "world_state") > 1000, "{bv}");
    assert!(routes(&bv, "in", "motion_event") >= 6, "{bv}");
}
