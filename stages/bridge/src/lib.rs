//! The bridge stage: stages on two computers.
//!
//! iceoryx2 is shared memory, so one pipeline namespace is one computer. The bridge forwards
//! chosen services of its local namespace to Zenoh (`--out`) and from Zenoh into it (`--in`),
//! so that a pipeline can be split over two hosts (vision on a GPU box, the 1 kHz loop on the
//! robot's computer), each host running its part under its own supervisor.
//!
//! - Key expressions are `myoflow/<namespace>/<service>/v<schema version>` ([`keys`]): the
//!   publishing side's namespace, so two pipelines on one network stay apart, and the schema
//!   version, so that a peer built from another schema is seen and refused
//!   ([`BridgeError::SchemaMismatch`]) instead of misread.
//! - The payload is the exact wire bytes (`repr(C)`, little endian; a slice service's user
//!   header then its slice), as `myoflow run --record` stores them: the receiving bridge
//!   opens the local service with the schema's exact type and copies the bytes into a loan.
//!   Headers (sequence numbers, publish and capture times, traces) go through unchanged.
//! - Nothing is lost silently: a sample taken while no remote subscriber matches is counted
//!   lost at the sender (`lost_link`), and the receiver counts the gaps in each publisher's
//!   `header.seq` (`lost`), which covers what the link dropped in flight.
//! - The heartbeat's health is `LINK_DOWN` while no peer is connected; remote stages'
//!   heartbeats are forwarded like any service, so `myoflow status` on either host shows the
//!   other's stages.
//!
//! The bridge runs in real time only: the lockstep clock is a tick gate inside one
//! namespace, which a network hop cannot join.

mod inbound;
pub mod keys;
mod link;
mod outbound;
mod run;
mod wire;

pub use link::{declare_publisher, session_config};
pub use run::{BridgeReport, RouteReport, run};

use myoflow_runtime::{Schedule, StageArgs};
use myoflow_schema::Service;
use std::time::Duration;

/// Why the bridge cannot start or stopped; every message names the route, key or service.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("bridge route `{route}`: {problem}")]
    Route { route: String, problem: String },
    #[error(
        "bridge: refused the peer publishing on `{key}`: it was built from schema version \
         {peer}, this bridge from schema version {ours}; build both computers from the same \
         myoflow version"
    )]
    SchemaMismatch {
        key: String,
        peer: String,
        ours: u32,
    },
    #[error("bridge: Zenoh {action}: {detail}")]
    Zenoh {
        action: &'static str,
        detail: String,
    },
    #[error(
        "bridge: service {service:?}: a sample of {got} bytes, which is no {what} of this \
         schema"
    )]
    Size {
        service: Service,
        got: usize,
        what: &'static str,
    },
    #[error("bridge: {0}")]
    Runtime(#[from] myoflow_runtime::Error),
    #[error("bridge: the inbound thread ended: {0}")]
    Thread(String),
}

impl BridgeError {
    /// `map_err` adapter for a Zenoh failure while doing `action`.
    pub(crate) fn zenoh<E: std::fmt::Display>(action: &'static str) -> impl Fn(E) -> Self {
        move |e| BridgeError::Zenoh {
            action,
            detail: e.to_string(),
        }
    }
}

/// Which way a route forwards.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Local iceoryx2 -> Zenoh; the bridge listens on the route's endpoint.
    Out,
    /// Zenoh -> local iceoryx2; the bridge connects to the route's endpoint.
    In,
}

impl Direction {
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Out => "out",
            Direction::In => "in",
        }
    }
}

/// One `--out` / `--in`: services and the Zenoh endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Route {
    pub direction: Direction,
    pub services: Vec<Service>,
    /// A Zenoh endpoint, `tcp/HOST:PORT`: listened on (out) or connected to (in).
    pub endpoint: String,
}

/// The service named `name` (its suffix, e.g. `targets`); the lockstep services cannot be
/// bridged (the tick gate is one namespace's).
pub fn service_named(name: &str) -> Result<Service, String> {
    let service = Service::ALL
        .into_iter()
        .find(|s| s.suffix() == name)
        .ok_or_else(|| {
            let known: Vec<&str> = Service::ALL.iter().map(|s| s.suffix()).collect();
            format!("unknown service `{name}` (services: {})", known.join(", "))
        })?;
    match service {
        Service::LockstepTick | Service::LockstepDone => Err(format!(
            "`{name}` cannot be bridged: the lockstep clock is a tick gate inside one namespace"
        )),
        s => Ok(s),
    }
}

impl Route {
    /// Parses `SERVICES=ENDPOINT`, e.g. `targets,heartbeat=tcp/0.0.0.0:7447`.
    pub fn parse(direction: Direction, text: &str) -> Result<Route, BridgeError> {
        let err = |problem: String| BridgeError::Route {
            route: format!("--{} {text}", direction.as_str()),
            problem,
        };
        let (services, endpoint) = text.split_once('=').ok_or_else(|| {
            err("expected SERVICES=ENDPOINT, e.g. targets=tcp/0.0.0.0:7447".into())
        })?;
        let endpoint = endpoint.trim();
        if !endpoint.starts_with("tcp/") || !endpoint[4..].contains(':') {
            return Err(err(format!(
                "endpoint `{endpoint}` is not tcp/HOST:PORT (the bridge is built with Zenoh's \
                 TCP transport only)"
            )));
        }
        let mut list = Vec::new();
        for name in services.split(',').map(str::trim) {
            let service = service_named(name).map_err(&err)?;
            if list.contains(&service) {
                return Err(err(format!("`{name}` is named twice")));
            }
            list.push(service);
        }
        Ok(Route {
            direction,
            services: list,
            endpoint: endpoint.to_owned(),
        })
    }
}

/// The bridge's command line.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "myoflow-bridge",
    about = "Forwards iceoryx2 services to and from Zenoh"
)]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    /// Services to send, and the endpoint to listen on: `SERVICES=tcp/HOST:PORT`
    /// (comma-separated service names, e.g. `targets,heartbeat=tcp/0.0.0.0:7447`). Repeatable.
    #[arg(long = "out", value_name = "SERVICES=ENDPOINT")]
    pub out: Vec<String>,
    /// Services to receive, and the peer's endpoint to connect to. Repeatable.
    #[arg(long = "in", value_name = "SERVICES=ENDPOINT")]
    pub inbound: Vec<String>,
    /// The other computer's pipeline namespace (its keys are `myoflow/<it>/…`); default: this
    /// one's (the same pipeline namespace on both computers).
    #[arg(long)]
    pub remote_namespace: Option<String>,
}

impl Args {
    /// Every route, checked: at least one, and no data service both sent and received (it
    /// would come straight back). The heartbeat may go both ways: the bridge never sends a
    /// remote stage's heartbeat back.
    pub fn routes(&self) -> Result<Vec<Route>, BridgeError> {
        let mut routes = Vec::new();
        for t in &self.out {
            routes.push(Route::parse(Direction::Out, t)?);
        }
        for t in &self.inbound {
            routes.push(Route::parse(Direction::In, t)?);
        }
        if routes.is_empty() {
            return Err(BridgeError::Route {
                route: String::new(),
                problem: "no route: give --out SERVICES=ENDPOINT and/or --in SERVICES=ENDPOINT"
                    .into(),
            });
        }
        for r in routes.iter().filter(|r| r.direction == Direction::Out) {
            for s in &r.services {
                let back = routes
                    .iter()
                    .any(|o| o.direction == Direction::In && o.services.contains(s));
                if back && *s != Service::Heartbeat {
                    return Err(BridgeError::Route {
                        route: format!("--out/--in {}", s.suffix()),
                        problem: "a data service cannot be sent and received by one bridge".into(),
                    });
                }
            }
        }
        if let Some(ns) = &self.remote_namespace {
            myoflow_schema::ServiceName::new(ns).map_err(|e| BridgeError::Route {
                route: format!("--remote-namespace {ns}"),
                problem: e.to_string(),
            })?;
        }
        Ok(routes)
    }
}

/// The bridge's loop period: it forwards on events; the period only paces the link checks.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Periodic {
    period: Duration::from_millis(10),
};

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn routes_parse_and_refuse_what_cannot_work() {
        let r = Route::parse(Direction::Out, "targets, heartbeat=tcp/0.0.0.0:7447").unwrap();
        assert_eq!(r.services, [Service::Targets, Service::Heartbeat]);
        assert_eq!(r.endpoint, "tcp/0.0.0.0:7447");
        for bad in [
            "targets",
            "targets=udp/1.2.3.4:5",
            "targets=tcp/host",
            "lockstep_tick=tcp/a:1",
            "target=tcp/a:1",
            "targets,targets=tcp/a:1",
        ] {
            assert!(Route::parse(Direction::In, bad).is_err(), "{bad}");
        }
        let args = |v: &[&str]| Args::try_parse_from([&["myoflow-bridge"], v].concat()).unwrap();
        assert!(args(&[]).routes().is_err());
        assert!(
            args(&["--out", "targets=tcp/a:1", "--in", "targets=tcp/b:2"])
                .routes()
                .is_err()
        );
        let ok = args(&[
            "--out",
            "targets,heartbeat=tcp/a:1",
            "--in",
            "world_state,heartbeat=tcp/b:2",
        ]);
        assert_eq!(ok.routes().unwrap().len(), 2);
    }
}
