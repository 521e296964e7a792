//! Before a run: what an earlier run on the namespace left behind.
//!
//! * A live `myoflow/<ns>/supervisor` node: another pipeline runs there → input error.
//! * Live stage nodes without a live supervisor: orphans of a supervisor that was SIGKILLed
//!   (normally they die with it, PR_SET_PDEATHSIG; a stopped or stuck one does not). They are
//!   ours if their command line says `--namespace <ns> --stage-name <stage>` for a stage of this
//!   pipeline: SIGTERM (+SIGCONT), then SIGKILL, then their resources are removed.
//! * Dead nodes (a killed supervisor or stage): their resources are removed.
//!
//! Other live nodes (`myoflow status`, a recorder, a test's probe) are left alone.

use crate::InputError;
use crate::supervise::Plan;
use anyhow::{Context, Result, anyhow};
use myoflow_runtime::{NodeInfo, cleanup_dead_nodes, list_nodes};
use std::time::{Duration, Instant};

/// The name of the supervisor's own node in the namespace.
pub const SUPERVISOR_STAGE: &str = "supervisor";

/// Makes the namespace ready for `plan`, saying on stderr what it cleaned.
pub fn clear_namespace(plan: &Plan) -> Result<()> {
    let ns = &plan.namespace;
    let nodes = list_nodes(ns).context("listing the namespace's nodes")?;
    let prefix = format!("myoflow/{ns}/");
    let live: Vec<(&str, &NodeInfo)> = nodes
        .iter()
        .filter(|n| n.alive)
        .filter_map(|n| n.name.strip_prefix(&prefix).map(|stage| (stage, n)))
        .collect();
    if let Some((_, sup)) = live.iter().find(|(s, _)| *s == SUPERVISOR_STAGE) {
        let stages: Vec<String> = live
            .iter()
            .filter(|(s, _)| *s != SUPERVISOR_STAGE)
            .map(|(s, n)| format!("{s} pid {}", n.pid))
            .collect();
        return Err(InputError(anyhow!(
            "namespace '{ns}' is in use by another pipeline: supervisor pid {}{}; stop it or \
             choose another with --namespace",
            sup.pid,
            if stages.is_empty() {
                String::new()
            } else {
                format!(", stages {}", stages.join(", "))
            }
        ))
        .into());
    }
    let strangers: Vec<String> = live
        .iter()
        .filter(|(s, n)| {
            plan.stages.iter().any(|p| p.spec.name == *s) && !is_stage_process(n.pid, ns, s)
        })
        .map(|(s, n)| format!("node '{s}' of pid {}", n.pid))
        .collect();
    if !strangers.is_empty() {
        return Err(InputError(anyhow!(
            "namespace '{ns}' is in use: {} (not a stage started for this namespace); stop it \
             or choose another with --namespace",
            strangers.join(", ")
        ))
        .into());
    }
    let orphans: Vec<(&str, i32)> = live
        .iter()
        .filter(|(s, n)| {
            plan.stages.iter().any(|p| p.spec.name == *s) && is_stage_process(n.pid, ns, s)
        })
        .map(|(s, n)| (*s, n.pid))
        .collect();
    // Dead nodes first: an orphan that stops cleanly would remove them itself (its last
    // node releases the namespace) and the message would not say so.
    let early = cleanup_dead_nodes(ns).context("cleaning up dead nodes")?;
    if !orphans.is_empty() {
        let killed = stop_orphans(&orphans);
        let list: Vec<String> = orphans
            .iter()
            .map(|(s, p)| format!("{s} pid {p}"))
            .collect();
        eprintln!(
            "run: cleaned namespace '{ns}': stopped {} orphaned stage(s) of a killed supervisor \
             ({}){}",
            orphans.len(),
            list.join(", "),
            if killed > 0 {
                format!(", {killed} needed SIGKILL")
            } else {
                String::new()
            }
        );
    }
    for (s, n) in live
        .iter()
        .filter(|(s, _)| !plan.stages.iter().any(|p| p.spec.name == *s))
    {
        eprintln!(
            "run: note: node '{s}' (pid {}) is live in namespace '{ns}' and left alone",
            n.pid
        );
    }
    // Again: orphans that needed SIGKILL left dead nodes too.
    let again = cleanup_dead_nodes(ns).context("cleaning up dead nodes")?;
    report_dead(ns, early.removed + again.removed, again.failed);
    Ok(())
}

/// True if `pid`'s command line has `--namespace <ns>` and `--stage-name <stage>`: a stage
/// process some supervisor started for this namespace (not someone else's process).
fn is_stage_process(pid: i32, ns: &str, stage: &str) -> bool {
    let Ok(raw) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
        return false;
    };
    let args: Vec<&[u8]> = raw.split(|b| *b == 0).collect();
    let has = |flag: &str, value: &str| {
        args.windows(2)
            .any(|w| w[0] == flag.as_bytes() && w[1] == value.as_bytes())
    };
    has("--namespace", ns) && has("--stage-name", stage)
}

/// Whether `pid` is gone (or a zombie: it ended, its parent has not reaped it yet).
fn gone(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the parenthesised command name.
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => true,
    }
}

/// SIGTERM (and SIGCONT, in case they are stopped) to every orphan, then SIGKILL to those
/// still there after 2 s. Returns how many needed SIGKILL.
fn stop_orphans(orphans: &[(&str, i32)]) -> usize {
    let wait = |limit: Duration| {
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline && !orphans.iter().all(|(_, p)| gone(*p)) {
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    for (_, pid) in orphans {
        // SAFETY: plain kill(2) on a process whose command line we just checked.
        unsafe {
            libc::kill(*pid, libc::SIGTERM);
            libc::kill(*pid, libc::SIGCONT);
        }
    }
    wait(Duration::from_secs(2));
    let mut killed = 0;
    for (_, pid) in orphans {
        if !gone(*pid) {
            // SAFETY: as above.
            unsafe { libc::kill(*pid, libc::SIGKILL) };
            killed += 1;
        }
    }
    wait(Duration::from_secs(1));
    killed
}

fn report_dead(ns: &str, removed: u64, failed: u64) {
    if removed > 0 {
        eprintln!(
            "run: cleaned namespace '{ns}': removed the resources of {removed} dead node(s) left \
             by a killed run"
        );
    }
    if failed > 0 {
        eprintln!(
            "run: warning: the resources of {failed} dead node(s) of namespace '{ns}' could not \
             be removed"
        );
    }
}
