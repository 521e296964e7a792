//! The Zenoh session: one per bridge process, peer to peer over TCP.

use crate::{BridgeError, Direction, Route};
use zenoh::Wait;

/// How long a peer may stay silent before its link counts as lost, ms. Zenoh's default
/// (10 s) would leave a pulled cable unnoticed for 10 s; a closed connection (the peer's
/// process ended) is seen at once either way.
const LEASE_MS: u64 = 1000;
/// First and longest wait between connection attempts to a peer that is not up (yet), ms.
const RETRY_INIT_MS: u64 = 100;
const RETRY_MAX_MS: u64 = 1000;

/// The session's configuration: peer mode, listening on the out routes' endpoints and
/// connecting to the in routes' (retried until the peer is up, and again after it went),
/// with multicast scouting off: the endpoints are given, and a lab's network should not
/// make two robots' bridges find each other.
pub fn session_config(routes: &[Route]) -> Result<zenoh::Config, BridgeError> {
    let endpoints = |d: Direction| {
        let mut v: Vec<&str> = routes
            .iter()
            .filter(|r| r.direction == d)
            .map(|r| r.endpoint.as_str())
            .collect();
        v.dedup();
        serde_json::to_string(&v).unwrap_or_else(|_| "[]".into())
    };
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| BridgeError::Zenoh {
                action: "configure the session",
                detail: format!("{key} = {value}: {e}"),
            })
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    set(&mut config, "listen/endpoints", endpoints(Direction::Out))?;
    set(&mut config, "connect/endpoints", endpoints(Direction::In))?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(&mut config, "transport/link/tx/lease", LEASE_MS.to_string())?;
    set(
        &mut config,
        "connect/retry",
        format!(
            "{{ period_init_ms: {RETRY_INIT_MS}, period_max_ms: {RETRY_MAX_MS}, \
             period_increase_factor: 2 }}"
        ),
    )?;
    Ok(config)
}

/// Opens the session (binds the listeners; an endpoint in use fails here, naming it).
pub fn open(routes: &[Route]) -> Result<zenoh::Session, BridgeError> {
    zenoh::open(session_config(routes)?)
        .wait()
        .map_err(BridgeError::zenoh("open the session"))
}

/// Peers connected now.
pub fn peers(session: &zenoh::Session) -> usize {
    session.info().peers_zid().wait().count()
}

/// A publisher on `key` as the bridge declares them. Every sample waits for room on the
/// link (Zenoh's drop-on-congestion drops a 3.1 MB frame whole as soon as it does not fit
/// the transmit queue's few 64 kB batches, i.e. always): a link that cannot keep up backs up
/// into the bridge's subscriber queue, whose overflow the runtime counts as dropped. Large
/// samples (frames) go behind the control streams; small ones go unbatched (`express`).
pub fn declare_publisher(
    session: &zenoh::Session,
    key: String,
    large: bool,
) -> Result<zenoh::pubsub::Publisher<'static>, BridgeError> {
    use zenoh::qos::{CongestionControl, Priority};
    let (priority, express) = if large {
        (Priority::DataLow, false)
    } else {
        (Priority::RealTime, true)
    };
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .priority(priority)
        .express(express)
        .wait()
        .map_err(BridgeError::zenoh("declare a publisher"))
}
