//! The motor driver's safe stop on every exit path of the real process: a panic, an error
//! returned from its loop, and a backend whose readings stop. Each time the fake hardware
//! (the motor boards) must have taken the offset tensions of every muscle as the driver's
//! last command, and the run must say how the driver ended. Needs the stage binaries next to
//! `myoflow` (`cargo build --release --workspace --bins`).

use myoflow_model::Robot;
use myoflow_motor_driver::{DriverMode, MotorDriver, MotorDriverParams};
use myoflow_schema::MotorCommand;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

const ROBOT: &str = "config/robots/kengoro-right-arm.toml";

/// The 1 kHz loop alone (fake hardware, converter, motor driver) in real time, the driver
/// with `driver_args` and never restarted, so that its first exit ends the run.
fn pipeline(tag: &str, driver_args: &str) -> PathBuf {
    let text = format!(
        r#"[pipeline]
name = "safe-stop"
namespace = "unused"
clock = "realtime"
trials = 1

[[stage]]
name = "fake-hardware"
binary = "myoflow-fake-hardware"
args = ["--robot", "{ROBOT}", "--scene", "config/scenes/badminton.toml",
        "--motion", "config/motions/forehand.toml", "--seed", "1"]
stop_order = 10

[[stage]]
name = "converter"
binary = "myoflow-converter"
args = ["--robot", "{ROBOT}", "--motion", "config/motions/forehand.toml", "--trials", "1"]
stop_order = 4

[[stage]]
name = "motor-driver"
binary = "myoflow-motor-driver"
args = ["--robot", "{ROBOT}", "--backend", "fake", {driver_args}]
restart = "never"
stop_order = 9
"#
    );
    let file = std::env::temp_dir().join(format!(
        "myoflow-safe-stop-{}-{tag}.toml",
        std::process::id()
    ));
    std::fs::write(&file, text).unwrap();
    file
}

/// `myoflow run FILE --json`: (exit code, report, stderr).
fn run(tag: &str, driver_args: &str) -> (Option<i32>, Value, String) {
    let file = pipeline(tag, driver_args);
    let ns = format!("safe-stop-{}-{tag}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(["run", file.to_str().unwrap(), "--json", "--duration", "20"])
        .args(["--namespace", &ns])
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&file);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let report = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{tag}: no JSON report ({e}); stderr:\n{stderr}"));
    (out.status.code(), report, stderr)
}

fn stage<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["stages"]
        .as_array()
        .and_then(|s| s.iter().find(|s| s["name"] == name))
        .unwrap_or_else(|| panic!("no stage {name} in {report}"))
}

/// What the driver commands in its safe stop: every muscle at its offset tension.
fn offset_command() -> MotorCommand {
    let robot = Robot::load(root().join(ROBOT)).unwrap();
    let mut driver = MotorDriver::new(&robot, MotorDriverParams::default()).unwrap();
    let mut cmd = MotorCommand::zeroed();
    driver.shutdown(&mut cmd);
    cmd
}

/// The boards' last command is the safe stop, and the run reports how the driver ended.
fn assert_safe_stop(tag: &str, report: &Value, stderr: &str, cause: &str) {
    let want = offset_command();
    let m = want.count as usize;
    let sum: f64 = want.target_tension_n[..m].iter().sum();
    let max = want.target_tension_n[..m]
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let last = &stage(report, "fake-hardware")["extra"]["last_command"];
    assert_eq!(
        last["safe_state"].as_u64(),
        Some(u64::from(DriverMode::Shutdown.code())),
        "{tag}: the boards' last command is not the safe stop: {last}\n{stderr}"
    );
    let near = |v: &Value, x: f64| v.as_f64().is_some_and(|v| (v - x).abs() < 1e-9);
    assert!(
        near(&last["tension_sum_n"], sum),
        "{tag}: {last}, offsets sum {sum}"
    );
    assert!(
        near(&last["max_tension_n"], max),
        "{tag}: {last}, offsets max {max}"
    );
    let driver = &stage(report, "motor-driver")["extra"]["safe_stop"];
    assert_eq!(driver["cause"], cause, "{tag}: {driver}\n{stderr}");
    assert_eq!(driver["sent"], true, "{tag}: {driver}");
    // The boards confirm it in their readings, unless the readings are what broke.
    assert_eq!(
        driver["acknowledged"],
        !tag.contains("backend"),
        "{tag}: {driver}"
    );
    assert!(
        report["failure"]
            .as_str()
            .is_some_and(|f| f.contains("motor-driver")),
        "{tag}: the run does not fail on the driver's exit: {}",
        report["failure"]
    );
}

#[test]
fn a_panic_in_the_driver_still_commands_the_offset_tensions() {
    let (code, report, stderr) = run("panic", r#""--inject-fault", "panic@300""#);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("injected panic at step 300"), "{stderr}");
    assert_safe_stop("panic", &report, &stderr, "panic");
}

#[test]
fn an_error_out_of_the_driver_loop_still_commands_the_offset_tensions() {
    let (code, report, stderr) = run("error", r#""--inject-fault", "error@300""#);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("injected error at step 300"), "{stderr}");
    assert_safe_stop("error", &report, &stderr, "error");
}

#[test]
fn a_backend_whose_readings_stop_trips_then_ends_in_the_safe_stop() {
    let (code, report, stderr) = run(
        "backend",
        r#""--inject-fault", "backend@300", "--backend-failure-ms", "200""#,
    );
    assert_eq!(code, Some(1), "{stderr}");
    assert_safe_stop("backend", &report, &stderr, "error");
    let extra = &stage(&report, "motor-driver")["extra"];
    // At 1 kHz for 200 ms the backend failed some 200 times: printed throttled, not each.
    let failures = extra["backend_errors"].as_u64().unwrap_or(0);
    assert!(failures >= 150, "{extra}");
    // The reading watchdog tripped at its deadline, once per gap rather than on every cycle
    // of it. A loaded machine (the suite runs in parallel) may delay a reading past the 5 ms
    // timeout before the fault too: that is a gap of its own and counts, so not exactly 1.
    let timeouts = extra["reading_timeouts"].as_u64().unwrap_or(0);
    assert!(
        timeouts >= 1 && timeouts * 10 <= failures,
        "{timeouts} timeouts for {failures} failed cycles: {extra}"
    );
    let printed = stderr.matches("injected fault: no readings").count();
    assert!(
        (1..=3).contains(&printed),
        "{printed} of {failures} backend errors printed:\n{stderr}"
    );
    assert!(stderr.contains("failed on every cycle for"), "{stderr}");
}
