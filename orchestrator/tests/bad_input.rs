//! Bad input gets a clear error naming the file and the line or field, exit code 2, and
//! nothing starts. Needs the stage binaries next to `myoflow` (`cargo build --workspace --bins`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn config(rel: &str) -> String {
    root().join("config").join(rel).display().to_string()
}

/// A scratch directory for one test's files, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir =
            std::env::temp_dir().join(format!("myoflow-badinput-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn stage_binary(name: &str) -> String {
    let dir = Path::new(env!("CARGO_BIN_EXE_myoflow")).parent().unwrap();
    let bin = dir.join(name);
    assert!(
        bin.is_file(),
        "{} not built: run `cargo build --workspace --bins`",
        bin.display()
    );
    bin.display().to_string()
}

fn namespace(tag: &str) -> String {
    format!("bad-{}-{tag}", std::process::id())
}

/// `myoflow run FILE --duration 1 --namespace NS`: (exit code, stderr).
fn run(file: &Path, ns: &str) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(["run", file.to_str().unwrap(), "--duration", "1"])
        .args(["--namespace", ns])
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `text` as a pipeline file and expects exit code 2 with every one of `needles` in the
/// message and no stage started.
fn refused(s: &Scratch, tag: &str, text: &str, needles: &[&str]) {
    let file = s.write(&format!("{tag}.toml"), text);
    let (code, err) = run(&file, &namespace(tag));
    assert_eq!(code, Some(2), "{tag}: {err}");
    for n in needles {
        assert!(err.contains(n), "{tag}: '{n}' not in: {err}");
    }
    assert!(
        !err.contains("started"),
        "{tag}: a stage was started: {err}"
    );
}

const HEAD: &str = "[pipeline]\nname = \"t\"\nnamespace = \"bad\"\n";

#[test]
fn unknown_and_missing_binaries() {
    let s = Scratch::new("bin");
    refused(
        &s,
        "unknown",
        &format!("{HEAD}[[stage]]\nname = \"a\"\nbinary = \"myoflow-no-such-stage\"\n"),
        &[
            "unknown.toml",
            "stage 'a'",
            "unknown stage binary 'myoflow-no-such-stage'",
        ],
    );
    refused(
        &s,
        "missing",
        &format!("{HEAD}[[stage]]\nname = \"a\"\nbinary = \"/nonexistent/stage\"\n"),
        &["missing.toml", "/nonexistent/stage", "does not exist"],
    );
}

#[test]
fn wrong_types_units_and_values_in_the_pipeline_file() {
    let s = Scratch::new("types");
    let stage = "[[stage]]\nname = \"a\"\nbinary = \"x\"\n";
    // Line 7 is the bad one in each of these.
    refused(
        &s,
        "unit",
        &format!("{HEAD}{stage}backoff_ms = \"100 ms\"\n"),
        &["unit.toml", "line 7", "backoff_ms", "expected u64"],
    );
    refused(
        &s,
        "policy",
        &format!("{HEAD}{stage}restart = \"sometimes\"\n"),
        &["policy.toml", "line 7", "on-failure"],
    );
    refused(
        &s,
        "negative",
        &format!("{HEAD}{stage}max_restarts = -1\n"),
        &["negative.toml", "line 7", "max_restarts"],
    );
    refused(
        &s,
        "priority",
        &format!("{HEAD}{stage}priority = 120\n"),
        &["priority.toml", "stage 'a': priority", "1..=99"],
    );
    refused(
        &s,
        "backoff",
        &format!("{HEAD}{stage}backoff_ms = 3600000\n"),
        &["backoff.toml", "stage 'a': backoff_ms"],
    );
    refused(
        &s,
        "timeout",
        &format!("{HEAD}heartbeat_timeout_ms = 10\n{stage}"),
        &["timeout.toml", "pipeline.heartbeat_timeout_ms"],
    );
    refused(
        &s,
        "clock",
        "[pipeline]\nname = \"t\"\nnamespace = \"bad\"\nclock = \"fast\"\n",
        &["clock.toml", "line 4", "lockstep"],
    );
    refused(
        &s,
        "cpu",
        &format!("{HEAD}{stage}cpu = 4000\n"),
        &["cpu.toml", "stage 'a': cpu"],
    );
}

/// A converter stage with `motion` (and the shipped robot).
fn converter_with(motion: &Path) -> String {
    format!(
        "{HEAD}[[stage]]\nname = \"converter\"\nbinary = \"{}\"\nargs = [\"--robot\", \"{}\", \"--motion\", \"{}\"]\n",
        stage_binary("myoflow-converter"),
        config("robots/kengoro-right-arm.toml"),
        motion.display()
    )
}

#[test]
fn motions_that_do_not_fit_the_robot() {
    let s = Scratch::new("motion");
    let good = std::fs::read_to_string(root().join("config/motions/forehand.toml")).unwrap();
    let cases = [
        (
            "count",
            good.replace("\"sc_elevation\", ", ""),
            "motion.joints",
        ),
        (
            "names",
            good.replace("\"elbow_flexion\"", "\"knee_flexion\""),
            "knee_flexion",
        ),
        ("nan", good.replacen("0.300000", "nan", 1), "not finite"),
        ("limits", good.replacen("0.300000", "9.0", 1), "outside"),
    ];
    for (tag, text, problem) in cases {
        let motion = s.write(&format!("{tag}-motion.toml"), &text);
        refused(
            &s,
            tag,
            &converter_with(&motion),
            &[
                &format!("{tag}.toml"),
                "stage 'converter'",
                &format!("{tag}-motion.toml"),
                problem,
            ],
        );
    }
}

#[test]
fn a_calibration_that_does_not_parse() {
    let s = Scratch::new("calib");
    let calib = s.write(
        "broken.yaml",
        "%YAML:1.0\n---\nimage_width: 960\nimage_height: [oops\n",
    );
    let text = format!(
        "{HEAD}[[stage]]\nname = \"triangulation\"\nbinary = \"{}\"\nargs = [\"--robot\", \"{}\", \"--calibration\", \"{}\"]\n",
        stage_binary("myoflow-triangulation"),
        config("robots/kengoro-right-arm.toml"),
        calib.display()
    );
    refused(
        &s,
        "calib",
        &text,
        &["calib.toml", "stage 'triangulation'", "broken.yaml"],
    );
}

#[test]
fn stages_built_from_another_schema_version() {
    let s = Scratch::new("schema");
    let fake = s.write(
        "old-stage.sh",
        "#!/bin/sh\necho 'MYOFLOW-CHECK {\"schema_version\":999,\"stage\":\"old\"}'\n",
    );
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    refused(
        &s,
        "schema",
        &format!(
            "{HEAD}[[stage]]\nname = \"old\"\nbinary = \"{}\"\n",
            fake.display()
        ),
        &["schema.toml", "stage 'old'", "schema version 999"],
    );
}

#[test]
fn two_pipelines_on_one_namespace() {
    let s = Scratch::new("twice");
    let ns = namespace("twice");
    // The cheapest live pipeline: the motor driver alone (it waits for references).
    let file = s.write(
        "one.toml",
        &format!(
            "{HEAD}[[stage]]\nname = \"motor-driver\"\nbinary = \"{}\"\nargs = [\"--robot\", \"{}\", \"--backend\", \"fake\"]\n",
            stage_binary("myoflow-motor-driver"),
            config("robots/kengoro-right-arm.toml")
        ),
    );
    let mut first = Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(["run", file.to_str().unwrap(), "--duration", "60"])
        .args(["--namespace", &ns])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(first.stderr.take().unwrap()).lines();
    let started = lines
        .by_ref()
        .map_while(Result::ok)
        .any(|l| l.contains("started"));
    assert!(started, "the first pipeline did not start");
    std::thread::spawn(move || lines.for_each(drop));

    let (code, err) = run(&file, &ns);
    // SAFETY: our own child.
    unsafe { libc::kill(first.id() as libc::pid_t, libc::SIGTERM) };
    let status = first.wait().unwrap();
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains(&format!("namespace '{ns}' is in use by another pipeline"))
            && err.contains(&format!("myoflow pid {}", first.id())),
        "{err}"
    );
    assert!(
        status.success(),
        "the first pipeline did not stop cleanly: {status}"
    );
}
