//! `myoflow status`: what the running pipeline's stages report in their heartbeats.
//!
//! It joins the pipeline as one more node (`status-<pid>`) and reads `Service::Heartbeat`; it
//! publishes nothing but its own heartbeat (which it leaves out of the table). Stages that
//! have a node but have not sent a heartbeat yet are listed from iceoryx2's node list, so a
//! stage hanging in start-up still shows its pid.

use anyhow::{Context, Result, bail};
use clap::Args;
use myoflow_runtime::{Keep, NodeInfo, Schedule, Stage, StageConfig, list_nodes, monotonic_ns};
use myoflow_schema::{Heartbeat, Service, StageHealth};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct StatusArgs {
    /// Pipeline namespace to inspect.
    #[arg(long, default_value = "default")]
    namespace: String,
    /// Print one table (after ~1.5 heartbeat periods) and exit.
    #[arg(long)]
    once: bool,
    /// With --once: print one JSON object instead of a table.
    #[arg(long, requires = "once")]
    json: bool,
    /// Redraw period of the live view, ms.
    #[arg(long, default_value_t = 500)]
    interval_ms: u64,
    /// The stages' heartbeat period, ms (the stages' --heartbeat-ms): --once waits 1.5 of
    /// them, and a stage silent for 3 of them is shown STALE.
    #[arg(long, default_value_t = 100)]
    heartbeat_ms: u64,
}

/// What status knows about one stage.
#[derive(Debug, Clone, Default)]
struct StageView {
    /// Newest heartbeat, if any.
    last: Option<Heartbeat>,
    /// The heartbeat before `last` (for the rate).
    previous: Option<Heartbeat>,
    /// When `last` arrived, ns on CLOCK_MONOTONIC (the stage's own `publish_ns` is simulated
    /// time in lockstep mode, so it cannot date the heartbeat).
    received_mono_ns: u64,
    /// Pid from the node list, for stages without a heartbeat yet.
    node_pid: Option<i32>,
    /// The stage's iceoryx2 node is alive (None: no node seen).
    node_alive: Option<bool>,
}

/// Restart count the supervisor passes each stage (carried in the heartbeat).
fn restarts(hb: &Heartbeat) -> u32 {
    hb.restarts
}

fn health_name(h: StageHealth) -> String {
    match h {
        StageHealth::STARTING => "STARTING".into(),
        StageHealth::RUNNING => "RUNNING".into(),
        StageHealth::WATCHDOG_HOLD => "WATCHDOG_HOLD".into(),
        StageHealth::WATCHDOG_RAMP => "WATCHDOG_RAMP".into(),
        StageHealth::STOPPING => "STOPPING".into(),
        StageHealth::LINK_DOWN => "LINK_DOWN".into(),
        StageHealth(n) => format!("UNKNOWN({n})"),
    }
}

impl StageView {
    /// Samples published per second between the last two heartbeats, Hz, on the pipeline
    /// clock (simulated seconds in lockstep mode).
    fn rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.previous.as_ref()?, self.last.as_ref()?);
        let dt = b.header.publish_ns.checked_sub(a.header.publish_ns)?;
        let dn = b.messages_out.checked_sub(a.messages_out)?;
        (dt > 0).then(|| dn as f64 / (dt as f64 * 1e-9))
    }

    fn age_ns(&self, now_mono_ns: u64) -> Option<u64> {
        self.last
            .as_ref()
            .map(|_| now_mono_ns.saturating_sub(self.received_mono_ns))
    }

    /// The health to show: the stage's own, STALE when it fell silent or its node died,
    /// NO_HEARTBEAT while only its node exists.
    fn shown_health(&self, now_mono_ns: u64, stale_after_ns: u64) -> String {
        match &self.last {
            None => "NO_HEARTBEAT".into(),
            Some(hb) => {
                let silent = self.age_ns(now_mono_ns).unwrap_or(0) > stale_after_ns;
                if silent || self.node_alive == Some(false) {
                    "STALE".into()
                } else {
                    health_name(hb.health)
                }
            }
        }
    }

    /// A stage of the other computer: its heartbeat came through a bridge, and this
    /// computer has no node of it.
    fn remote(&self) -> bool {
        self.last.is_some() && self.node_alive.is_none()
    }

    fn pid(&self) -> Option<i64> {
        self.last
            .as_ref()
            .map(|h| h.pid as i64)
            .or(self.node_pid.map(|p| p as i64))
    }

    fn json(&self, name: &str, now_mono_ns: u64, stale_after_ns: u64) -> Value {
        let us = |v: [u64; 3]| json!({"p50": v[0] as f64 / 1e3, "p99": v[1] as f64 / 1e3, "max": v[2] as f64 / 1e3});
        let hb = self.last.as_ref();
        json!({
            "stage": name,
            "pid": self.pid(),
            "health": self.shown_health(now_mono_ns, stale_after_ns),
            "node_alive": self.node_alive,
            "remote": self.remote(),
            "schema_version": hb.map(|h| h.schema_version),
            "rate_hz": self.rate_hz(),
            "messages_in": hb.map(|h| h.messages_in),
            "messages_out": hb.map(|h| h.messages_out),
            "deadline_misses": hb.map(|h| h.deadline_misses),
            "dropped": hb.map(|h| h.dropped),
            "processing_us": hb.map(|h| us(h.processing_ns)),
            "input_age_us": hb.map(|h| us(h.input_age_ns)),
            "restarts": hb.map(restarts),
            "heartbeat_age_ms": self.age_ns(now_mono_ns).map(|a| a as f64 / 1e6),
        })
    }
}

/// Everything seen so far, by stage name (sorted, so the table's order is stable).
#[derive(Debug, Default)]
struct Board {
    stages: BTreeMap<String, StageView>,
}

impl Board {
    fn heartbeat(&mut self, hb: Heartbeat, now_mono_ns: u64) {
        let view = self.stages.entry(hb.stage_name().to_owned()).or_default();
        // A replayed (history) sample or a duplicate must not zero the rate.
        if view
            .last
            .is_some_and(|l| l.header.seq == hb.header.seq && l.pid == hb.pid)
        {
            return;
        }
        // A restarted stage (new pid) starts a new rate baseline.
        view.previous = view.last.filter(|l| l.pid == hb.pid);
        view.last = Some(hb);
        view.received_mono_ns = now_mono_ns;
    }

    /// Folds in iceoryx2's node list (`myoflow/<ns>/<stage>`), skipping `me`.
    fn nodes(&mut self, namespace: &str, nodes: &[NodeInfo], me: &str) {
        let prefix = format!("myoflow/{namespace}/");
        for v in self.stages.values_mut() {
            v.node_alive = None;
        }
        for n in nodes {
            let Some(stage) = n.name.strip_prefix(&prefix) else {
                continue;
            };
            if stage == me {
                continue;
            }
            let v = self.stages.entry(stage.to_owned()).or_default();
            // Several nodes of one name (a restart's dead predecessor): alive wins.
            if v.node_alive != Some(true) {
                v.node_alive = Some(n.alive);
                v.node_pid = Some(n.pid);
            }
        }
    }

    /// Some stage is alive: its node is, or its heartbeat is fresh.
    fn running(&self, now_mono_ns: u64, stale_after_ns: u64) -> bool {
        self.stages.values().any(|v| {
            v.node_alive == Some(true) || v.age_ns(now_mono_ns).is_some_and(|a| a <= stale_after_ns)
        })
    }

    fn json(&self, namespace: &str, now_mono_ns: u64, stale_after_ns: u64) -> Value {
        json!({
            "namespace": namespace,
            "stages": self
                .stages
                .iter()
                .map(|(n, v)| v.json(n, now_mono_ns, stale_after_ns))
                .collect::<Vec<_>>(),
        })
    }
}

fn table(board: &Board, namespace: &str, now_mono_ns: u64, stale_after_ns: u64) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "pipeline namespace '{namespace}': {} stage(s)",
        board.stages.len()
    );
    let _ = writeln!(
        s,
        "{:<16} {:>8} {:<13} {:>3} {:>9} {:>10} {:>10} {:>6} {:>7} {:>26} {:>26} {:>4} {:>8}",
        "stage",
        "pid",
        "health",
        "sv",
        "rate Hz",
        "in",
        "out",
        "missed",
        "dropped",
        "proc p50/p99/max us",
        "input age p50/p99/max us",
        "rst",
        "age ms"
    );
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    let triple = |v: [u64; 3]| {
        format!(
            "{:.0}/{:.0}/{:.0}",
            v[0] as f64 / 1e3,
            v[1] as f64 / 1e3,
            v[2] as f64 / 1e3
        )
    };
    for (name, v) in &board.stages {
        let hb = v.last.as_ref();
        let _ = writeln!(
            s,
            "{:<16} {:>8} {:<13} {:>3} {:>9} {:>10} {:>10} {:>6} {:>7} {:>26} {:>26} {:>4} {:>8}",
            if v.remote() {
                format!("{name}*")
            } else {
                name.clone()
            },
            opt(v.pid().map(|p| p.to_string())),
            v.shown_health(now_mono_ns, stale_after_ns),
            opt(hb.map(|h| h.schema_version.to_string())),
            opt(v.rate_hz().map(|r| format!("{r:.1}"))),
            opt(hb.map(|h| h.messages_in.to_string())),
            opt(hb.map(|h| h.messages_out.to_string())),
            opt(hb.map(|h| h.deadline_misses.to_string())),
            opt(hb.map(|h| h.dropped.to_string())),
            opt(hb.map(|h| triple(h.processing_ns))),
            opt(hb.map(|h| triple(h.input_age_ns))),
            opt(hb.map(|h| restarts(h).to_string())),
            opt(v
                .age_ns(now_mono_ns)
                .map(|a| format!("{:.0}", a as f64 / 1e6))),
        );
    }
    if board.stages.values().any(StageView::remote) {
        let _ = writeln!(
            s,
            "* on the other computer (its heartbeat came through a bridge)"
        );
    }
    s
}

pub fn run(args: StatusArgs) -> Result<()> {
    if args.interval_ms == 0 || args.heartbeat_ms == 0 {
        bail!("--interval-ms and --heartbeat-ms must be positive");
    }
    let ns = args.namespace.clone();
    let me = format!("status-{}", std::process::id());
    // --once only needs two heartbeats of each stage: wake often enough not to overshoot.
    let period = if args.once {
        Duration::from_millis((args.heartbeat_ms / 4).clamp(1, args.interval_ms))
    } else {
        Duration::from_millis(args.interval_ms)
    };
    let mut stage = Stage::new(StageConfig::new(&ns, &me, Schedule::Periodic { period }))
        .with_context(|| format!("joining pipeline namespace '{ns}'"))?;
    let heartbeats = stage
        .subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))
        .context("subscribing to the heartbeats")?;
    let heartbeat_ns = args.heartbeat_ms * 1_000_000;
    let stale_after_ns = 3 * heartbeat_ns;
    let once_after_ns = heartbeat_ns * 3 / 2;
    let started = monotonic_ns();
    let mut board = Board::default();
    let mut stdout = std::io::stdout();
    while let Some(_wake) = stage.wait()? {
        let now = monotonic_ns();
        while let Some(hb) = heartbeats.take()? {
            if hb.stage_name() != me {
                board.heartbeat(*hb, now);
            }
        }
        board.nodes(&ns, &list_nodes(&ns)?, &me);
        if args.once {
            if now.saturating_sub(started) < once_after_ns {
                continue;
            }
            if !board.running(now, stale_after_ns) {
                bail!(
                    "no pipeline running in namespace '{ns}': no stage sent a heartbeat within \
                     {} ms and no node of it is alive",
                    args.heartbeat_ms * 3 / 2
                );
            }
            if args.json {
                println!("{}", board.json(&ns, now, stale_after_ns));
            } else {
                print!("{}", table(&board, &ns, now, stale_after_ns));
            }
            return Ok(());
        }
        let body = if board.stages.is_empty() {
            format!("no pipeline running in namespace '{ns}' (waiting; Ctrl-C to quit)\n")
        } else {
            table(&board, &ns, now, stale_after_ns)
        };
        // Clear the screen and home the cursor: a live view without a TUI crate.
        let _ = write!(stdout, "\x1b[2J\x1b[H{body}");
        let _ = stdout.flush();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hb(name: &str, pid: u32, seq: u64, publish_ns: u64, out: u64) -> Heartbeat {
        let mut h = Heartbeat::new(name, pid);
        h.header.seq = seq;
        h.header.publish_ns = publish_ns;
        h.messages_out = out;
        h.health = StageHealth::RUNNING;
        h
    }

    #[test]
    fn rate_from_two_heartbeats_and_stale_after_silence() {
        let mut b = Board::default();
        b.heartbeat(hb("conv", 7, 1, 1_000_000_000, 100), 10);
        // A duplicate (history replay) does not become the baseline.
        b.heartbeat(hb("conv", 7, 1, 1_000_000_000, 100), 20);
        assert_eq!(b.stages["conv"].rate_hz(), None);
        b.heartbeat(hb("conv", 7, 2, 1_100_000_000, 200), 30);
        let r = b.stages["conv"].rate_hz().unwrap();
        assert!((r - 1000.0).abs() < 1e-9, "{r}");
        assert_eq!(b.stages["conv"].shown_health(40, 100), "RUNNING");
        assert_eq!(b.stages["conv"].shown_health(200, 100), "STALE");
        // A restart (new pid) starts over.
        b.heartbeat(hb("conv", 8, 1, 1_200_000_000, 5), 50);
        assert_eq!(b.stages["conv"].rate_hz(), None);
    }

    #[test]
    fn nodes_without_heartbeat_are_listed_and_self_is_skipped() {
        let mut b = Board::default();
        let nodes = [
            NodeInfo {
                name: "myoflow/x/camera".into(),
                pid: 42,
                alive: true,
            },
            NodeInfo {
                name: "myoflow/x/status-1".into(),
                pid: 1,
                alive: true,
            },
            NodeInfo {
                name: "myoflow/other/camera".into(),
                pid: 3,
                alive: true,
            },
        ];
        b.nodes("x", &nodes, "status-1");
        assert_eq!(b.stages.keys().collect::<Vec<_>>(), ["camera"]);
        let v = &b.stages["camera"];
        assert_eq!(v.pid(), Some(42));
        assert_eq!(v.shown_health(0, 1), "NO_HEARTBEAT");
    }
}
