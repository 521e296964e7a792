//! Fault injection on real processes: SIGKILLed stages come back within their policy and no
//! muscle is ever commanded above T_max; a SIGKILLed supervisor leaves nothing the next run
//! cannot clean. Needs the stage binaries next to `myoflow` (`cargo build --workspace --bins`).

use myoflow_model::Robot;
use myoflow_runtime::{Keep, Schedule, Stage, StageConfig, leftover_files, list_nodes};
use myoflow_schema::{MotorCommand, Service};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn stage_binary(name: &str) -> PathBuf {
    let bin = Path::new(env!("CARGO_BIN_EXE_myoflow"))
        .parent()
        .unwrap()
        .join(name);
    assert!(
        bin.is_file(),
        "{} not built: run `cargo build --workspace --bins`",
        bin.display()
    );
    bin
}

fn namespace(tag: &str) -> String {
    format!("faults-{}-{tag}", std::process::id())
}

/// The shipped fake pipeline in real time, minus the stages named in `drop`, with `extra` added to its
/// `[pipeline]` section, written to a scratch file.
fn pipeline_file(tag: &str, drop: &[&str], extra: &str) -> PathBuf {
    let full = std::fs::read_to_string(root().join("config/pipelines/fake.toml")).unwrap();
    let mut text = String::new();
    for (i, part) in full.split("[[stage]]").enumerate() {
        if i == 0 {
            // Real time whatever the shipped default: restarts are a real-time feature.
            let head: String = part
                .lines()
                .filter(|l| !l.trim_start().starts_with("clock"))
                .map(|l| format!("{l}\n"))
                .collect();
            text.push_str(&head.replace(
                "[pipeline]\n",
                &format!("[pipeline]\nclock = \"realtime\"\n{extra}\n"),
            ));
        } else if !drop
            .iter()
            .any(|d| part.contains(&format!("name = \"{d}\"")))
        {
            text.push_str("[[stage]]");
            text.push_str(part);
        }
    }
    let file =
        std::env::temp_dir().join(format!("myoflow-faults-{}-{tag}.toml", std::process::id()));
    std::fs::write(&file, text).unwrap();
    file
}

/// A `myoflow run` whose stderr is collected (and forwarded line by line to `lines`).
struct Run {
    child: Child,
    lines: Receiver<String>,
    stderr: Arc<Mutex<String>>,
}

impl Run {
    fn start(file: &Path, ns: &str, duration: &str) -> Run {
        let mut child = Command::new(env!("CARGO_BIN_EXE_myoflow"))
            .current_dir(root())
            .args(["run", file.to_str().unwrap(), "--json"])
            .args(["--duration", duration, "--namespace", ns])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, lines) = channel();
        let stderr = Arc::new(Mutex::new(String::new()));
        let (out, all) = (child.stderr.take().unwrap(), Arc::clone(&stderr));
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                all.lock().unwrap().push_str(&format!("{line}\n"));
                let _ = tx.send(line);
            }
        });
        Run {
            child,
            lines,
            stderr,
        }
    }

    /// Waits for the supervisor's `started …` line: `(stage, pid)` in file order.
    fn started(&self) -> Vec<(String, i32)> {
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            let Ok(line) = self.lines.recv_timeout(Duration::from_secs(1)) else {
                continue;
            };
            if let Some(list) = line.split_once(": started ").map(|(_, l)| l.to_owned()) {
                return list
                    .split(", ")
                    .map(|e| {
                        let (name, pid) = e.split_once(" pid ").unwrap();
                        (name.to_owned(), pid.parse().unwrap())
                    })
                    .collect();
            }
        }
        panic!(
            "the pipeline did not start: {}",
            self.stderr.lock().unwrap()
        );
    }

    /// Exit code, the JSON report (if printed) and the whole stderr.
    fn finish(mut self) -> (Option<i32>, Option<Value>, String) {
        let mut stdout = String::new();
        use std::io::Read;
        self.child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut stdout)
            .unwrap();
        let status = self.child.wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let err = self.stderr.lock().unwrap().clone();
        (status.code(), serde_json::from_str(&stdout).ok(), err)
    }
}

/// The process of `stage` in namespace `ns` whose parent is `parent`, if it runs.
fn stage_pid(parent: u32, ns: &str, stage: &str) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
        if fields.first() == Some(&"Z") || fields.get(1)?.parse::<u32>().ok()? != parent {
            return None;
        }
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
        let has = |k: &str, v: &str| {
            args.windows(2)
                .any(|w| w[0] == k.as_bytes() && w[1] == v.as_bytes())
        };
        (has("--namespace", ns) && has("--stage-name", stage)).then_some(pid)
    })
}

/// Gone, or a zombie waiting for init to reap it.
fn gone(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            s.rsplit_once(')')
                .is_some_and(|(_, r)| r.trim_start().starts_with(['Z', 'X']))
        })
        .unwrap_or(true)
}

fn wait_gone(pids: &[i32]) -> bool {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if pids.iter().all(|p| gone(*p)) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

fn kill(pid: i32, signal: i32) {
    // SAFETY: kill(2) on a process of this test's pipeline.
    unsafe { libc::kill(pid, signal) };
}

#[test]
fn each_stage_killed_in_turn_is_restarted_and_no_target_exceeds_t_max() {
    let ns = namespace("kill");
    // Only the SIGKILLs below may count as ends: a generous hang timeout keeps a slow,
    // loaded CI machine from adding restarts of its own.
    let file = pipeline_file("kill", &[], "heartbeat_timeout_ms = 3000");
    let robot = Robot::load(root().join("config/robots/kengoro-right-arm.toml")).unwrap();
    let t_max: Vec<f64> = robot.muscles.iter().map(|m| m.t_max).collect();
    let mut run = Run::start(&file, &ns, "11");
    let stages = run.started();
    assert_eq!(stages.len(), 6);
    let supervisor = run.child.id();

    let probe = Stage::new(StageConfig::new(&ns, "fault-probe", Schedule::Event)).unwrap();
    let commands = probe
        .subscriber::<MotorCommand>(Service::MotorCommand, Keep::All(256))
        .unwrap();
    let (mut received, mut worst) = (0u64, None::<String>);
    // Safe-state commands while the converter was down (the watchdog, 20 ms, trips long
    // before the restart back-off, 100 ms, has passed).
    let (mut converter_down, mut safe_while_down) = (false, 0u64);
    let t0 = Instant::now();
    let mut next = 0;
    while run.child.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(40) {
        if next < stages.len() && t0.elapsed() >= Duration::from_millis(1500 + 1300 * next as u64) {
            let name = &stages[next].0;
            let pid = stage_pid(supervisor, &ns, name)
                .unwrap_or_else(|| panic!("stage {name} is not running"));
            kill(pid, libc::SIGKILL);
            converter_down = name == "converter";
            next += 1;
        }
        while let Some(c) = commands.take().unwrap() {
            received += 1;
            if converter_down && c.safe_state != 0 {
                safe_while_down += 1;
            }
            assert_eq!(c.count as usize, t_max.len());
            for (i, (&t, &max)) in c.target_tension_n.iter().zip(&t_max).enumerate() {
                if !(t.is_finite() && (0.0..=max).contains(&t)) && worst.is_none() {
                    worst = Some(format!("muscle {i}: target {t} N, T_max {max} N"));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let (code, report, err) = run.finish();
    drop(commands);
    drop(probe);
    assert_eq!(code, Some(0), "{err}");
    assert!(worst.is_none(), "{worst:?}");
    assert!(received > 1000, "only {received} motor commands seen");
    assert!(
        safe_while_down > 0,
        "the motor driver never went to its safe state while the converter was down"
    );
    let report = report.unwrap();
    for s in report["stages"].as_array().unwrap() {
        assert_eq!(s["restarts"], 1, "{s}\n{err}");
        assert_eq!(s["exits"].as_array().unwrap().len(), 1, "{s}");
        assert!(
            s["exits"][0]["status"]
                .as_str()
                .unwrap()
                .contains("SIGKILL"),
            "{s}"
        );
        assert_eq!(s["exit"], "exit status: 0", "{s}");
    }
    assert!(err.contains("restart 1/3"), "{err}");
    assert_eq!(leftover_files(&ns).unwrap(), Vec::<PathBuf>::new());
    std::fs::remove_file(file).unwrap();
}

#[test]
fn after_a_killed_supervisor_the_next_run_cleans_up_and_starts() {
    let ns = namespace("sup");
    // The control loop only: no camera or triangulation (cheap on two cores).
    let file = pipeline_file("sup", &["camera", "triangulation"], "");

    // 1. SIGKILL of the supervisor alone: its stages die with it (PR_SET_PDEATHSIG).
    let run = Run::start(&file, &ns, "60");
    let pids: Vec<i32> = run.started().into_iter().map(|(_, p)| p).collect();
    kill(run.child.id() as i32, libc::SIGKILL);
    let _ = run.finish();
    assert!(wait_gone(&pids), "stages outlived their supervisor");

    // 2. SIGKILL of everything at once (a crash, `kill -9` of the group): dead nodes remain.
    let run = Run::start(&file, &ns, "60");
    let pids: Vec<i32> = run.started().into_iter().map(|(_, p)| p).collect();
    // Let every stage create its services before they all die.
    std::thread::sleep(Duration::from_millis(800));
    kill(run.child.id() as i32, libc::SIGKILL);
    for p in &pids {
        kill(*p, libc::SIGKILL);
    }
    let _ = run.finish();
    assert!(wait_gone(&pids));
    assert!(
        !leftover_files(&ns).unwrap().is_empty(),
        "nothing left to clean: the test proves nothing"
    );

    // The next run says it removed them, runs and leaves nothing.
    let (code, report, err) = Run::start(&file, &ns, "1").finish();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("removed the resources of"), "{err}");
    assert_eq!(report.unwrap()["leftover_shm_files"], serde_json::json!([]));

    // 3. An orphaned stage of a killed supervisor, still alive.
    let mut orphan = Command::new(stage_binary("myoflow-converter"))
        .current_dir(root())
        .args(["--robot", "config/robots/kengoro-right-arm.toml"])
        .args(["--motion", "config/motions/forehand.toml"])
        .args(["--namespace", &ns, "--stage-name", "converter"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !list_nodes(&ns)
        .unwrap()
        .iter()
        .any(|n| n.alive && n.name.ends_with("/converter"))
    {
        assert!(Instant::now() < deadline, "the orphan did not start");
        std::thread::sleep(Duration::from_millis(20));
    }

    // 4. The next run stops the orphan (creating its node cleaned any dead ones), runs and
    //    leaves nothing.
    let run = Run::start(&file, &ns, "1.5");
    let (code, report, err) = run.finish();
    let orphan_status = orphan.wait().unwrap();
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("stopped 1 orphaned stage(s)") && err.contains("converter pid"),
        "{err}"
    );
    assert!(orphan_status.success(), "orphan ended with {orphan_status}");
    let report = report.unwrap();
    assert_eq!(report["stages"].as_array().unwrap().len(), 4);
    assert_eq!(report["leftover_shm_files"].as_array().unwrap().len(), 0);
    assert_eq!(leftover_files(&ns).unwrap(), Vec::<PathBuf>::new());
    std::fs::remove_file(file).unwrap();
}

/// A stage that passes `--check` and then ends at once with `code`.
fn crashing_stage(dir: &Path, code: i32) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let file = dir.join(format!("crash-{code}.sh"));
    std::fs::write(
        &file,
        format!(
            "#!/bin/sh\ncase \"$*\" in *--check*) echo 'MYOFLOW-CHECK {{\"schema_version\":{},\"stage\":\"c\"}}';; *) exit {code};; esac\n",
            myoflow_schema::SCHEMA_VERSION
        ),
    )
    .unwrap();
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o755)).unwrap();
    file
}

#[test]
fn a_stage_beyond_its_policy_fails_the_run() {
    let dir = std::env::temp_dir().join(format!("myoflow-faults-{}-policy", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let crash = crashing_stage(&dir, 3);
    let clean = crashing_stage(&dir, 0);
    let cases = [
        // (policy lines, binary, restarts expected, message)
        (
            "max_restarts = 2\nbackoff_ms = 1",
            &crash,
            2,
            "has used up its 2 restart(s)",
        ),
        ("restart = \"never\"", &crash, 0, "\"never\""),
        ("", &clean, 0, "does not restart a clean exit"),
        (
            "restart = \"always\"\nmax_restarts = 1\nbackoff_ms = 1",
            &clean,
            1,
            "has used up its 1 restart(s)",
        ),
    ];
    for (i, (policy, bin, restarts, message)) in cases.into_iter().enumerate() {
        let file = dir.join(format!("p{i}.toml"));
        std::fs::write(
            &file,
            format!(
                "[pipeline]\nname = \"t\"\nnamespace = \"x\"\n[[stage]]\nname = \"crashy\"\nbinary = \"{}\"\n{policy}\n",
                bin.display()
            ),
        )
        .unwrap();
        let ns = namespace(&format!("policy{i}"));
        let (code, report, err) = Run::start(&file, &ns, "30").finish();
        assert_eq!(code, Some(1), "case {i}: {err}");
        assert!(
            err.contains("stage 'crashy'") && err.contains(message),
            "case {i}: {err}"
        );
        let report = report.unwrap();
        let stage = &report["stages"][0];
        assert_eq!(stage["restarts"], restarts, "case {i}: {stage}");
        assert_eq!(
            stage["exits"].as_array().unwrap().len(),
            restarts + 1,
            "case {i}: {stage}"
        );
        assert!(report["failure"].as_str().unwrap().contains(message));
        assert_eq!(leftover_files(&ns).unwrap(), Vec::<PathBuf>::new());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
