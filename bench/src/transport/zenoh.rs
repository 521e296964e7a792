//! The bridged hop's network part: Zenoh over TCP on the loopback interface, with the bridge
//! stage's own session settings and publisher QoS (`myoflow_bridge::session_config`,
//! `declare_publisher`; a stereo frame as the bridge sends frames). The ping side listens on
//! `tcp/127.0.0.1:<spec.port>`, the pong side connects; each publishes on its key
//! (`myoflow-bench/<tag>/ping|pong`) and reads the other's. Every payload byte is copied into
//! Zenoh's buffers and out of them, as the bridge does (it then copies into the iceoryx2
//! loan on the far side, which the iceoryx2 rows measure).

use super::{Endpoint, HopSpec, STALL, Side};
use crate::Error;
use myoflow_bridge::{Direction, Route};
use std::time::Instant;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;

/// Payloads from this size on are sent as the bridge sends frames.
const LARGE: usize = 1 << 20;

pub(crate) struct ZenohEndpoint {
    publisher: Publisher<'static>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    /// The one buffer messages are written from.
    buf: Vec<u8>,
    _session: zenoh::Session,
}

fn err(what: &str) -> impl Fn(myoflow_bridge::BridgeError) -> Error + '_ {
    move |e| Error::Protocol {
        transport: "zenoh-tcp",
        problem: format!("{what}: {e}"),
    }
}

fn zerr<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> Error + '_ {
    move |e| Error::Protocol {
        transport: "zenoh-tcp",
        problem: format!("{what}: {e}"),
    }
}

impl ZenohEndpoint {
    pub(crate) fn new(spec: &HopSpec, side: Side) -> Result<Self, Error> {
        let endpoint = format!("tcp/127.0.0.1:{}", spec.port);
        let direction = match side {
            Side::Ping => Direction::Out,
            Side::Pong => Direction::In,
        };
        let config = myoflow_bridge::session_config(&[Route {
            direction,
            services: Vec::new(),
            endpoint,
        }])
        .map_err(err("session configuration"))?;
        let session = zenoh::open(config)
            .wait()
            .map_err(zerr("open the session"))?;
        let key = |s: &str| format!("myoflow-bench/{}/{s}", spec.tag);
        let (mine, theirs) = match side {
            Side::Ping => ("ping", "pong"),
            Side::Pong => ("pong", "ping"),
        };
        let publisher = myoflow_bridge::declare_publisher(&session, key(mine), spec.size >= LARGE)
            .map_err(err("publisher"))?;
        let subscriber = session
            .declare_subscriber(key(theirs))
            .wait()
            .map_err(zerr("subscriber"))?;
        let ep = ZenohEndpoint {
            publisher,
            subscriber,
            buf: vec![0; spec.size],
            _session: session,
        };
        if side == Side::Pong {
            // The ping side exists already: ready once each side's subscriber is known.
            ep.wait_matching()?;
        }
        Ok(ep)
    }

    fn wait_matching(&self) -> Result<(), Error> {
        let t0 = Instant::now();
        loop {
            let status = self
                .publisher
                .matching_status()
                .wait()
                .map_err(zerr("matching status"))?;
            if status.matching() {
                return Ok(());
            }
            if t0.elapsed() > STALL {
                return Err(Error::Stalled {
                    transport: "zenoh-tcp",
                    seconds: STALL.as_secs(),
                });
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
}

impl Endpoint for ZenohEndpoint {
    fn peer_ready(&mut self) -> Result<(), Error> {
        self.wait_matching()
    }

    fn send(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), Error> {
        if self.buf.len() < len {
            self.buf.resize(len, 0);
        }
        fill(&mut self.buf[..len]);
        self.publisher
            .put(&self.buf[..len])
            .wait()
            .map_err(zerr("put"))
    }

    fn recv<R>(&mut self, read: impl FnOnce(&[u8]) -> R) -> Result<R, Error> {
        match self.subscriber.recv_timeout(STALL) {
            Ok(Some(sample)) => Ok(read(&sample.payload().to_bytes())),
            Ok(None) => Err(Error::Stalled {
                transport: "zenoh-tcp",
                seconds: STALL.as_secs(),
            }),
            Err(e) => Err(zerr("receive")(e)),
        }
    }
}
