//! The bridge process: its stage, the routes out on the main thread, the routes in on the
//! worker, the link state in the heartbeat, and the summary.

use crate::inbound::{Worker, WorkerSpec};
use crate::outbound::{OutRoute, OutSpec, out_route};
use crate::wire::Counters;
use crate::{Args, BridgeError, DEFAULT_SCHEDULE, Direction, keys, link};
use myoflow_runtime::{Clock, Stage, print_summary};
use myoflow_schema::{Service, StageHealth};
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How often the link state is read (peers, matching subscribers).
const LINK_CHECK: Duration = Duration::from_millis(100);

/// One route's service in the summary.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RouteReport {
    pub direction: &'static str,
    pub service: &'static str,
    pub key: String,
    /// Samples forwarded, count.
    pub forwarded: u64,
    /// Samples lost: out, taken while the link was down; in, gaps in `header.seq`, count.
    pub lost: u64,
}

/// The bridge's `extra` in its `MYOFLOW-SUMMARY`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BridgeReport {
    /// A peer was connected at the end.
    pub link_up: bool,
    /// Times the link went down after being up, count.
    pub link_losses: u64,
    pub routes: Vec<RouteReport>,
}

struct Counted {
    direction: Direction,
    service: Service,
    key: String,
    counters: Arc<Counters>,
}

/// Runs the bridge until SIGINT/SIGTERM (or a refused peer, or an error) and prints its
/// summary.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let routes = args.routes()?;
    let config = args.stage.config(
        &format!("bridge-{}", args.stage.namespace),
        DEFAULT_SCHEDULE,
    )?;
    if config.clock != Clock::Realtime {
        anyhow::bail!(
            "bridge: lockstep is a tick gate inside one namespace; bridged pipelines run in \
             real time (clock = \"realtime\")"
        );
    }
    let namespace = config.namespace.clone();
    let remote_namespace = args
        .remote_namespace
        .clone()
        .unwrap_or_else(|| namespace.clone());
    let mut counted = Vec::new();
    for r in &routes {
        for &service in &r.services {
            let key = match r.direction {
                Direction::Out => keys::key(&namespace, service),
                Direction::In => keys::any_version(&remote_namespace, service),
            };
            counted.push(Counted {
                direction: r.direction,
                service,
                key,
                counters: Arc::new(Counters::default()),
            });
        }
    }
    let session = link::open(&routes)?;
    let mut stage = Stage::new(config.clone())?;
    let mut outs: Vec<Box<dyn OutRoute>> = Vec::new();
    for c in counted
        .iter()
        .filter(|c| c.direction == Direction::Out && c.service != Service::Heartbeat)
    {
        outs.push(out_route(
            &mut stage,
            OutSpec {
                session: &session,
                namespace: &namespace,
                service: c.service,
                counters: c.counters.clone(),
                wake: true,
            },
        )?);
    }
    let heartbeat_out = counted
        .iter()
        .find(|c| c.direction == Direction::Out && c.service == Service::Heartbeat)
        .map(|c| c.counters.clone());
    let mut worker = Worker::spawn(WorkerSpec {
        config,
        session: session.clone(),
        remote_namespace,
        inbound: counted
            .iter()
            .filter(|c| c.direction == Direction::In)
            .map(|c| (c.service, c.counters.clone()))
            .collect(),
        heartbeat_out,
    })?;
    let mut up = false;
    let mut link_losses = 0u64;
    let mut checked = Instant::now() - LINK_CHECK;
    let result = (|| -> Result<(), BridgeError> {
        while let Some(wake) = stage.wait()? {
            if wake.tick.is_some() && checked.elapsed() >= LINK_CHECK {
                checked = Instant::now();
                for o in &outs {
                    o.refresh()?;
                }
                let now_up = link::peers(&session) > 0;
                if up && !now_up {
                    link_losses += 1;
                    eprintln!("bridge: the link to the peer is down; what crosses it is lost");
                } else if !up && now_up {
                    eprintln!("bridge: the link to the peer is up");
                }
                up = now_up;
                stage.set_health(if up {
                    StageHealth::RUNNING
                } else {
                    StageHealth::LINK_DOWN
                });
            }
            for o in outs.iter_mut() {
                o.drain(&[])?;
            }
            if worker.ended() {
                return worker.finish();
            }
        }
        Ok(())
    })();
    let ended = worker.finish();
    drop(outs);
    let report = BridgeReport {
        link_up: up,
        link_losses,
        routes: counted
            .iter()
            .map(|c| RouteReport {
                direction: c.direction.as_str(),
                service: c.service.suffix(),
                key: c.key.clone(),
                forwarded: c.counters.forwarded.load(Ordering::Relaxed),
                lost: c.counters.lost.load(Ordering::Relaxed),
            })
            .collect(),
    };
    print_summary(&stage, json!({ "bridge": report }));
    drop(stage);
    drop(session);
    result?;
    ended?;
    Ok(())
}
