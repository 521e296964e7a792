//! Everything checked before a single stage starts, so bad input fails with a clear message
//! (exit code 2) instead of a half-started pipeline: the binaries exist, the pipeline's values
//! fit this machine, and every stage accepts its arguments and files (`--check`) and was built
//! from the same schema as this `myoflow`.

use crate::InputError;
use crate::pipeline::{Pipeline, StageKind};
use crate::supervise::child::{describe, die_with_supervisor};
use crate::supervise::{Plan, StagePlan};
use anyhow::anyhow;
use myoflow_runtime::CHECK_PREFIX;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A `--check` that takes longer is reported as hanging (a stage opening a device?).
pub const CHECK_TIMEOUT: Duration = Duration::from_secs(60);

/// Why a pipeline with fake parts is refused by a robot build, and how to build them in.
pub const FAKE_NOT_BUILT: &str = "needs the fake hardware, which this build of myoflow leaves \
     out (built without the cargo feature `fake`): build with default features, \
     `cargo build --release`, to run simulated pipelines";

/// Every problem of `plan` found before starting, all of them in one [`InputError`].
pub fn check(pipeline: &Pipeline, plan: &Plan) -> anyhow::Result<()> {
    let file = pipeline.file.display().to_string();
    let mut problems: Vec<String> = Vec::new();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    // SAFETY: sysconf has no preconditions.
    let configured = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    let cpus = if configured > 0 {
        configured as usize
    } else {
        cpus
    };
    if pipeline.bridged && plan.lockstep {
        problems.push(format!(
            "{file}: [[bridge]]: a pipeline split over two computers runs in real time (clock = \
             \"realtime\"): the lockstep clock is a tick gate inside one namespace"
        ));
    }
    let mut runnable = Vec::new();
    for s in &plan.stages {
        let name = &s.spec.name;
        if let Some(c) = s.spec.cpu
            && c >= cpus
        {
            problems.push(format!(
                "{file}: stage '{name}': cpu: {c} does not exist on this machine (CPUs 0..{})",
                cpus - 1
            ));
        }
        if !cfg!(feature = "fake")
            && StageKind::of_binary(&s.binary) == Some(StageKind::FakeHardware)
        {
            problems.push(format!("{file}: stage '{name}': {FAKE_NOT_BUILT}"));
            continue;
        }
        match locate(&s.binary) {
            Some(_) => runnable.push(s),
            None if s.binary.components().count() > 1 => problems.push(format!(
                "{file}: stage '{name}': binary {} does not exist (build it: cargo build --release)",
                s.binary.display()
            )),
            None => problems.push(format!(
                "{file}: stage '{name}': binary: unknown stage binary '{}': not next to myoflow \
                 nor on PATH (a typo, or not built: cargo build --release)",
                s.binary.display()
            )),
        }
    }
    problems.extend(check_all(&file, &runnable));
    if problems.is_empty() {
        Ok(())
    } else {
        Err(InputError(anyhow!("{}", problems.join("\n"))).into())
    }
}

/// The file `bin` names: itself when it has a directory part, else the first match on PATH.
fn locate(bin: &Path) -> Option<PathBuf> {
    if bin.components().count() > 1 {
        return bin.is_file().then(|| bin.to_owned());
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(bin))
            .find(|p| p.is_file())
    })
}

/// Runs every stage's `--check` at once and returns the problems, in file order.
fn check_all(file: &str, stages: &[&StagePlan]) -> Vec<String> {
    let (tx, rx) = mpsc::channel::<(usize, std::io::Result<Output>)>();
    let mut pids = vec![None; stages.len()];
    let mut results: Vec<Option<std::io::Result<Output>>> = stages.iter().map(|_| None).collect();
    for (i, s) in stages.iter().enumerate() {
        let mut cmd = Command::new(&s.binary);
        cmd.args(s.args_for(0))
            .arg("--check")
            // The message, not anyhow's backtrace of where main returned it.
            .env("RUST_LIB_BACKTRACE", "0")
            .env("RUST_BACKTRACE", "0")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        die_with_supervisor(&mut cmd);
        match cmd.spawn() {
            Ok(child) => {
                pids[i] = Some(child.id());
                let tx = tx.clone();
                std::thread::spawn(move || {
                    let _ = tx.send((i, child.wait_with_output()));
                });
            }
            Err(e) => results[i] = Some(Err(e)),
        }
    }
    drop(tx);
    let deadline = Instant::now() + CHECK_TIMEOUT;
    while results.iter().any(Option::is_none) {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok((i, r)) => results[i] = Some(r),
            Err(_) => break,
        }
    }
    let mut problems = Vec::new();
    for (i, s) in stages.iter().enumerate() {
        let name = &s.spec.name;
        let bin = s.binary.display();
        match results[i].take() {
            None => {
                if let Some(pid) = pids[i] {
                    // SAFETY: our child, still running (its waiter has not returned).
                    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
                }
                problems.push(format!(
                    "{file}: stage '{name}': `{bin} … --check` did not finish within {} s",
                    CHECK_TIMEOUT.as_secs()
                ));
            }
            Some(Err(e)) => problems.push(format!("{file}: stage '{name}': cannot run {bin}: {e}")),
            Some(Ok(out)) => {
                if let Some(p) = judge(file, s, &out) {
                    problems.push(p);
                }
            }
        }
    }
    problems
}

/// The problem a stage's `--check` output shows, if any.
fn judge(file: &str, s: &StagePlan, out: &Output) -> Option<String> {
    let name = &s.spec.name;
    let bin = s.binary.display();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stderr = stderr.trim();
    if !out.status.success() {
        return Some(format!(
            "{file}: stage '{name}' rejects its configuration ({}):\n  {}",
            describe(Some(out.status)),
            if stderr.is_empty() {
                "(no message)".to_owned()
            } else {
                stderr
                    .lines()
                    .filter(|l| !l.trim().is_empty())
                    .collect::<Vec<_>>()
                    .join("\n  ")
            }
        ));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let Some(line) = stdout.lines().find_map(|l| l.strip_prefix(CHECK_PREFIX)) else {
        return Some(format!(
            "{file}: stage '{name}': {bin} printed no `{}` line for --check: not a myoflow \
             stage, or built from an older tree (cargo build --release)",
            CHECK_PREFIX.trim()
        ));
    };
    let version = serde_json::from_str::<serde_json::Value>(line)
        .ok()
        .and_then(|v| v.get("schema_version").and_then(|x| x.as_u64()));
    match version {
        None => Some(format!(
            "{file}: stage '{name}': {bin} answered --check with an unreadable line: {line}"
        )),
        Some(v) if v != u64::from(myoflow_schema::SCHEMA_VERSION) => Some(format!(
            "{file}: stage '{name}': {bin} was built with schema version {v}, this myoflow with \
             version {}: rebuild the workspace (cargo build --release)",
            myoflow_schema::SCHEMA_VERSION
        )),
        Some(_) => None,
    }
}
