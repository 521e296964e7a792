//! What a robot engineer meets moving to the robot computer: the systemd service
//! (`myoflow deploy systemd`), real-time settings that are required rather than hoped for
//! (`--require-realtime`), and a build without the simulator (`--no-default-features`).
//! Needs the stage binaries next to `myoflow` (`cargo build --release --workspace --bins`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A scratch directory for one test's files, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("myoflow-robot-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn myoflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .current_dir(root())
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn deploy_writes_a_unit_that_keeps_the_stop_order_and_grants_real_time() {
    let s = Scratch::new("deploy");
    let units = s.0.join("units");
    let out = myoflow(&[
        "deploy",
        "systemd",
        "config/pipelines/kengoro.toml",
        "-o",
        units.to_str().unwrap(),
        "--",
        "--trials",
        "5",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let unit = std::fs::read_to_string(units.join("myoflow-kengoro.service")).unwrap();
    let me = std::fs::canonicalize(env!("CARGO_BIN_EXE_myoflow")).unwrap();
    let pipeline = std::fs::canonicalize(root().join("config/pipelines/kengoro.toml")).unwrap();
    let exec = format!(
        "ExecStart={} run {} --require-realtime --trials 5",
        me.display(),
        pipeline.display()
    );
    let workdir = format!(
        "WorkingDirectory={}",
        std::fs::canonicalize(root()).unwrap().display()
    );
    for line in [
        exec.as_str(),
        workdir.as_str(),
        "Restart=on-failure",
        "KillMode=mixed",
        "KillSignal=SIGTERM",
        "LimitRTPRIO=99",
        "LimitMEMLOCK=infinity",
        "WantedBy=multi-user.target",
    ] {
        assert!(
            unit.lines().any(|l| l == line),
            "no line {line:?} in the unit:\n{unit}"
        );
    }
    // The stop order the supervisor keeps, named where an engineer reads the unit.
    assert!(
        unit.contains("camera, triangulation, modifier, converter, motor-driver"),
        "{unit}"
    );
    // Root by default; a named user gets the capabilities instead.
    assert!(!unit.contains("User="), "{unit}");
    let note = std::fs::read_to_string(units.join("INSTALL.md")).unwrap();
    assert!(
        note.contains("systemctl enable --now myoflow-kengoro.service"),
        "{note}"
    );
    assert!(
        note.contains("`motor-driver`: CPU 1, SCHED_FIFO 80, locked memory"),
        "{note}"
    );

    let out = myoflow(&[
        "deploy",
        "systemd",
        "config/pipelines/kengoro.toml",
        "-o",
        units.to_str().unwrap(),
        "--user",
        "robot",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let unit = std::fs::read_to_string(units.join("myoflow-kengoro.service")).unwrap();
    assert!(unit.lines().any(|l| l == "User=robot"), "{unit}");
    assert!(
        unit.lines()
            .any(|l| l == "AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK"),
        "{unit}"
    );
}

#[test]
fn deploy_refuses_a_lockstep_pipeline_and_a_missing_file() {
    let s = Scratch::new("deploy-bad");
    let out_dir = s.0.join("units");
    let out = myoflow(&[
        "deploy",
        "systemd",
        "config/pipelines/fake.toml",
        "-o",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("lockstep"),
        "{}",
        text(&out.stderr)
    );
    assert!(!out_dir.exists());
    let out = myoflow(&[
        "deploy",
        "systemd",
        "config/pipelines/nope.toml",
        "-o",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("nope.toml"),
        "{}",
        text(&out.stderr)
    );
}

/// `setpriv` runs `myoflow` without CAP_SYS_NICE (and with no rtprio limit), as an
/// unprivileged robot account would be: SCHED_FIFO is then refused by the kernel.
fn without_sys_nice(args: &[&str]) -> Output {
    let setpriv = Path::new("/usr/bin/setpriv");
    assert!(
        setpriv.is_file(),
        "these tests need util-linux's setpriv to drop CAP_SYS_NICE"
    );
    Command::new(setpriv)
        .args(["--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"])
        .arg(env!("CARGO_BIN_EXE_myoflow"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

fn priority_pipeline(s: &Scratch, require: bool) -> PathBuf {
    let file = s.0.join("rt.toml");
    std::fs::write(
        &file,
        format!(
            "[pipeline]\nname = \"rt\"\nnamespace = \"rt\"\nrequire_realtime = {require}\n\n\
             [[stage]]\nname = \"converter\"\nbinary = \"myoflow-converter\"\n\
             args = [\"--robot\", \"config/robots/kengoro-right-arm.toml\", \"--motion\", \
             \"config/motions/forehand.toml\", \"--trials\", \"1\"]\npriority = 70\n"
        ),
    )
    .unwrap();
    file
}

#[test]
fn a_required_priority_that_is_not_permitted_refuses_the_pipeline_before_it_starts() {
    let s = Scratch::new("require");
    let ns = format!("rt-{}", std::process::id());
    // The pipeline key.
    let file = priority_pipeline(&s, true);
    let out = without_sys_nice(&["run", file.to_str().unwrap(), "--namespace", &ns]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("stage 'converter'"), "{err}");
    assert!(
        err.contains("SCHED_FIFO priority 70 not permitted"),
        "{err}"
    );
    assert!(err.contains("--require-realtime"), "{err}");
    // The command-line flag, on a file that does not ask for it.
    let file = priority_pipeline(&s, false);
    let out = without_sys_nice(&[
        "run",
        file.to_str().unwrap(),
        "--namespace",
        &ns,
        "--require-realtime",
    ]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("SCHED_FIFO priority 70 not permitted"),
        "{err}"
    );
}

#[test]
fn a_stage_that_must_run_real_time_fails_rather_than_running_without_it() {
    let ns = format!("rt-stage-{}", std::process::id());
    let converter = Path::new(env!("CARGO_BIN_EXE_myoflow"))
        .parent()
        .unwrap()
        .join("myoflow-converter");
    let out = Command::new("/usr/bin/setpriv")
        .args(["--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"])
        .arg(&converter)
        .args([
            "--robot",
            "config/robots/kengoro-right-arm.toml",
            "--motion",
            "config/motions/forehand.toml",
            "--trials",
            "1",
            "--namespace",
            &ns,
            "--priority",
            "70",
            "--require-realtime",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    let err = text(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("real-time settings required"), "{err}");
    assert!(
        err.contains("SCHED_FIFO priority 70 not permitted"),
        "{err}"
    );
}

/// The robot build: no crate of the simulator in the stages' or `myoflow`'s dependencies.
#[test]
fn the_robot_build_leaves_the_simulator_out() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    for package in [
        "myoflow",
        "myoflow-camera",
        "myoflow-triangulation",
        "myoflow-modifier",
        "myoflow-converter",
        "myoflow-motor-driver",
    ] {
        let out = Command::new(&cargo)
            .current_dir(root())
            .args([
                "tree",
                "--offline",
                "--locked",
                "-e",
                "normal",
                "--no-default-features",
            ])
            .args(["-p", package, "--prefix", "none", "--format", "{p}"])
            .output()
            .unwrap();
        let tree = text(&out.stdout);
        assert!(out.status.success(), "{package}: {}", text(&out.stderr));
        assert!(tree.contains(package), "{package}: {tree}");
        for sim in ["myoflow-fakehw", "myoflow-fake-hardware"] {
            assert!(
                !tree.lines().any(|l| l.starts_with(&format!("{sim} "))),
                "{package} depends on {sim} without default features:\n{tree}"
            );
        }
    }
    // And with them, the development build still has it (the check above can fail).
    let out = Command::new(&cargo)
        .current_dir(root())
        .args([
            "tree",
            "--offline",
            "--locked",
            "-e",
            "normal",
            "-p",
            "myoflow-camera",
        ])
        .args(["--prefix", "none", "--format", "{p}"])
        .output()
        .unwrap();
    assert!(
        text(&out.stdout)
            .lines()
            .any(|l| l.starts_with("myoflow-fakehw "))
    );
}
