//! One hop, measured as a ping-pong between two processes (or two threads of one process).
//!
//! # What a sample is
//!
//! The ping side sends a message of `size` bytes and the pong side answers with a message of
//! the same size: `warmup` round trips unrecorded, then up to `iterations` recorded ones (or
//! until the time budget is spent). Every message starts with a [`Stamp`]: its sequence
//! number, the sender's CLOCK_MONOTONIC read just before it loans (or writes) the message and,
//! in replies, the pong's clock when the request reached it. CLOCK_MONOTONIC is one clock for
//! the whole machine on Linux, so each round trip gives two **one-way** hop latencies and both
//! are recorded:
//!
//! * ping → pong: pong's receive time − ping's send time;
//! * pong → ping: ping's receive time − pong's send time.
//!
//! A hop therefore spans loan (or buffer write), send, notification, the receiver's wake-up and
//! the receiver holding the payload in place; the round trip (two hops plus the pong's
//! turnaround) is kept as a cross-check.
//!
//! Zero-copy transports write only the 24-byte stamp: the payload is never copied, which is
//! the point (a camera writes its frame into the loaned sample once, whatever the transport
//! costs). The Unix socket writes and reads every byte, as a serialising middleware must. With
//! `verify` every byte is filled with a pattern, echoed and checked (for tests; it adds copies
//! to every transport).

mod channel;
mod peer;
mod raw;
mod runtime;
mod socket;
mod zenoh;

use crate::Error;
use hdrhistogram::Histogram;
use myoflow_runtime::monotonic_ns;
use peer::Peer;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// The default payload sizes: 64 B, 4 KiB, 64 KiB, 1 MiB, one stereo frame (960x540x3x2) and 4 MiB.
pub const DEFAULT_SIZES: [usize; 6] = [64, 4096, 65_536, 1_048_576, 3_110_400, 4_194_304];
/// Bytes of the [`Stamp`] at the start of every payload (the smallest payload).
pub const STAMP_BYTES: usize = 24;
/// Largest payload accepted: keeps the shared memory a run needs within reason.
pub const MAX_SIZE: usize = 64 << 20;
/// A side that receives nothing for this long gives up (the other side died or hung).
pub const STALL: Duration = Duration::from_secs(5);
/// Sequence number of the message that ends a pong side's loop (not answered).
const STOP: u64 = u64::MAX;

/// A transport and how its receiver waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, clap::ValueEnum)]
pub enum Kind {
    /// iceoryx2 alone, receiver spinning on `receive()`.
    #[value(name = "raw-poll")]
    RawPoll,
    /// iceoryx2 alone, receiver blocked on an event listener, woken by the sender's notifier.
    #[value(name = "raw-event")]
    RawEvent,
    /// The stage runtime (`Stage`, `SlicePublisher`/`SliceSubscriber<u8, FrameHeader>`),
    /// `busy_poll = true`.
    #[value(name = "rt-poll")]
    RuntimePoll,
    /// The stage runtime, `Schedule::Event` + `wake_on` (epoll on the listener).
    #[value(name = "rt-event")]
    RuntimeEvent,
    /// A Unix domain stream socket, payload written and read in full (blocking).
    #[value(name = "uds")]
    Socket,
    /// A crossbeam channel between two threads passing ownership of one preallocated buffer.
    #[value(name = "crossbeam")]
    Channel,
    /// Zenoh over TCP on the loopback interface, with the bridge stage's session and QoS:
    /// the network part of a bridged hop (stages on two computers).
    #[value(name = "zenoh-tcp")]
    Zenoh,
}

impl Kind {
    /// Every transport, in the order of the report.
    pub const ALL: [Kind; 7] = [
        Kind::RawPoll,
        Kind::RuntimePoll,
        Kind::RawEvent,
        Kind::RuntimeEvent,
        Kind::Socket,
        Kind::Channel,
        Kind::Zenoh,
    ];

    /// The command-line and file name.
    pub fn name(self) -> &'static str {
        match self {
            Kind::RawPoll => "raw-poll",
            Kind::RawEvent => "raw-event",
            Kind::RuntimePoll => "rt-poll",
            Kind::RuntimeEvent => "rt-event",
            Kind::Socket => "uds",
            Kind::Channel => "crossbeam",
            Kind::Zenoh => "zenoh-tcp",
        }
    }

    /// What a person reads in the table and the plots.
    pub fn label(self) -> &'static str {
        match self {
            Kind::RawPoll => "iceoryx2 raw, busy-poll",
            Kind::RawEvent => "iceoryx2 raw, event",
            Kind::RuntimePoll => "stage runtime, busy-poll",
            Kind::RuntimeEvent => "stage runtime, event",
            Kind::Socket => "unix socket copy",
            Kind::Channel => "crossbeam, in-process",
            Kind::Zenoh => "zenoh tcp loopback, bridged",
        }
    }

    /// The raw iceoryx2 transport with the same way of waiting (for the runtime's ratios).
    pub fn raw_counterpart(self) -> Option<Kind> {
        match self {
            Kind::RuntimePoll => Some(Kind::RawPoll),
            Kind::RuntimeEvent => Some(Kind::RawEvent),
            _ => None,
        }
    }

    /// True for the transports over iceoryx2 shared memory.
    pub fn is_iceoryx2(self) -> bool {
        matches!(
            self,
            Kind::RawPoll | Kind::RawEvent | Kind::RuntimePoll | Kind::RuntimeEvent
        )
    }

    /// True if the receiver spins instead of sleeping.
    pub fn busy_poll(self) -> bool {
        matches!(self, Kind::RawPoll | Kind::RuntimePoll)
    }
}

/// Which end of the hop an endpoint is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Side {
    Ping,
    Pong,
}

impl Side {
    fn name(self) -> &'static str {
        match self {
            Side::Ping => "ping",
            Side::Pong => "pong",
        }
    }
}

/// One (transport, size) measurement, as both sides need to know it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HopSpec {
    pub kind: Kind,
    /// Payload bytes of every message (>= [`STAMP_BYTES`]).
    pub size: usize,
    /// Unique per run (process id and a counter): names the iceoryx2 namespaces and the socket,
    /// so a run never meets a running pipeline, a test or another run.
    pub tag: String,
    /// Fill, echo and check every payload byte.
    pub verify: bool,
    /// The TCP port of the Zenoh hop on 127.0.0.1 (free when the spec was made; 0 for the
    /// other transports).
    pub port: u16,
}

impl HopSpec {
    /// A spec with a fresh unique tag.
    pub fn new(kind: Kind, size: usize, verify: bool) -> Self {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        HopSpec {
            kind,
            size,
            tag: format!(
                "{}-{}",
                std::process::id(),
                NEXT.fetch_add(1, Ordering::Relaxed)
            ),
            verify,
            port: if kind == Kind::Zenoh { free_port() } else { 0 },
        }
    }

    /// Rejects sizes without room for the stamp or beyond [`MAX_SIZE`], and tags that cannot
    /// name a namespace.
    pub fn check(&self) -> Result<(), Error> {
        if !(STAMP_BYTES..=MAX_SIZE).contains(&self.size) {
            return Err(Error::Usage(format!(
                "payload size {} B: must be within {STAMP_BYTES}..={MAX_SIZE} B (the first \
                 {STAMP_BYTES} B carry the sequence number and two timestamps)",
                self.size
            )));
        }
        if self.tag.is_empty()
            || self.tag.len() > 20
            || !self
                .tag
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-')
        {
            return Err(Error::Usage(format!(
                "tag {:?}: 1 to 20 ASCII letters, digits or '-'",
                self.tag
            )));
        }
        Ok(())
    }

    /// The iceoryx2 namespaces (file prefixes, see `myoflow_runtime::iceoryx_config`) this
    /// measurement creates; empty for the socket and the channel.
    pub fn namespaces(&self) -> Vec<String> {
        let base = format!("mfbench-{}-{}", self.tag, self.kind.name());
        match self.kind {
            Kind::RawPoll | Kind::RawEvent => vec![base],
            Kind::RuntimePoll | Kind::RuntimeEvent => {
                vec![format!("{base}-f"), format!("{base}-b")]
            }
            Kind::Socket | Kind::Channel | Kind::Zenoh => Vec::new(),
        }
    }
}

/// A TCP port on 127.0.0.1 that is free now (the kernel's pick; 0 if none could be bound,
/// which the Zenoh side then reports).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_or(0, |a| a.port())
}

/// Where the pong side runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerMode {
    /// A child process: this executable (path) with the hidden `pong` subcommand.
    Process(PathBuf),
    /// A thread of this process (tests). The crossbeam channel always runs this way.
    Thread,
}

/// How long and where to measure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunConfig {
    /// Unrecorded round trips first (page faults, caches, wake-up paths).
    pub warmup: u64,
    /// Most recorded round trips.
    pub iterations: u64,
    /// Time budget of the recorded phase, ns (0: none); the warm-up may use a quarter of it.
    pub budget_ns: u64,
    pub peer: PeerMode,
    /// CPUs of the ping side and the pong side; `None`: no pinning. The caller pins the ping
    /// side (the calling thread) itself.
    pub cpus: Option<[usize; 2]>,
}

/// One measurement's histograms.
#[derive(Debug, Clone)]
pub struct HopResult {
    pub kind: Kind,
    /// Payload bytes.
    pub size: usize,
    /// One-way hop latencies, both directions, ns.
    pub hops: Histogram<u64>,
    /// Round trips, ns.
    pub rtt: Histogram<u64>,
    /// Recorded round trips.
    pub round_trips: u64,
    /// Wall time of the recorded phase, ns.
    pub elapsed_ns: u64,
}

impl HopResult {
    /// Messages delivered per second with one message in flight (two per round trip).
    pub fn msgs_per_s(&self) -> f64 {
        if self.elapsed_ns == 0 {
            return 0.0;
        }
        2.0 * self.round_trips as f64 * 1e9 / self.elapsed_ns as f64
    }
}

/// A histogram of latencies from 1 ns to 100 s, 3 significant digits.
pub fn latency_histogram() -> Result<Histogram<u64>, Error> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).map_err(|e| Error::Histogram {
        what: "latency (1 ns..100 s, 3 digits)".into(),
        detail: e.to_string(),
    })
}

/// The stamp at the start of every payload (little-endian u64s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Stamp {
    seq: u64,
    /// Sender's CLOCK_MONOTONIC just before sending, ns.
    sent_ns: u64,
    /// In a reply: the pong's CLOCK_MONOTONIC when the request reached it, ns (0 in requests).
    echo_recv_ns: u64,
}

impl Stamp {
    fn write(self, payload: &mut [u8]) {
        if let Some(head) = payload.get_mut(..STAMP_BYTES) {
            head[0..8].copy_from_slice(&self.seq.to_le_bytes());
            head[8..16].copy_from_slice(&self.sent_ns.to_le_bytes());
            head[16..24].copy_from_slice(&self.echo_recv_ns.to_le_bytes());
        }
    }

    fn read(payload: &[u8]) -> Option<Stamp> {
        let word = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(payload.get(i..i + 8)?);
            Some(u64::from_le_bytes(b))
        };
        Some(Stamp {
            seq: word(0)?,
            sent_ns: word(8)?,
            echo_recv_ns: word(16)?,
        })
    }
}

/// Byte `i` of the body (after the stamp) of message `seq` in verify mode.
fn pattern(seq: u64, i: usize) -> u8 {
    (seq.wrapping_mul(131).wrapping_add(i as u64 * 7) % 251) as u8
}

fn fill_pattern(body: &mut [u8], seq: u64) {
    for (i, b) in body.iter_mut().enumerate() {
        *b = pattern(seq, i);
    }
}

fn has_pattern(body: &[u8], seq: u64) -> bool {
    body.iter().enumerate().all(|(i, &b)| b == pattern(seq, i))
}

/// One side of a hop. Messages are written and read in place (zero-copy transports hand out
/// their shared memory; the others their own preallocated buffer).
pub(crate) trait Endpoint {
    /// Called on the ping side once the pong side is ready (the socket accepts here).
    fn peer_ready(&mut self) -> Result<(), Error> {
        Ok(())
    }

    /// Sends one message of `len` bytes, written by `fill`.
    fn send(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), Error>;

    /// Waits (at most about [`STALL`]) for the next message and lets `read` look at it.
    fn recv<R>(&mut self, read: impl FnOnce(&[u8]) -> R) -> Result<R, Error>;
}

/// Measures one hop: builds the ping side, starts the pong side, runs the ping-pong, stops
/// the pong side and removes every iceoryx2 resource of the run.
pub fn measure(spec: &HopSpec, cfg: &RunConfig) -> Result<HopResult, Error> {
    spec.check()?;
    let pong_cpu = cfg.cpus.map(|c| c[1]);
    let result = match spec.kind {
        Kind::RawPoll | Kind::RawEvent => {
            let ping = raw::RawEndpoint::new(spec, Side::Ping)?;
            let s = spec.clone();
            let peer = Peer::start(spec, cfg, pong_cpu, move || {
                raw::RawEndpoint::new(&s, Side::Pong)
            })?;
            drive(ping, peer, spec, cfg)
        }
        Kind::RuntimePoll | Kind::RuntimeEvent => {
            let ping = runtime::RuntimeEndpoint::new(spec, Side::Ping)?;
            let s = spec.clone();
            let peer = Peer::start(spec, cfg, pong_cpu, move || {
                runtime::RuntimeEndpoint::new(&s, Side::Pong)
            })?;
            drive(ping, peer, spec, cfg)
        }
        Kind::Socket => {
            let ping = socket::SocketEndpoint::bind(spec)?;
            let s = spec.clone();
            let peer = Peer::start(spec, cfg, pong_cpu, move || {
                socket::SocketEndpoint::connect(&s)
            })?;
            drive(ping, peer, spec, cfg)
        }
        Kind::Zenoh => {
            let ping = zenoh::ZenohEndpoint::new(spec, Side::Ping)?;
            let s = spec.clone();
            let peer = Peer::start(spec, cfg, pong_cpu, move || {
                zenoh::ZenohEndpoint::new(&s, Side::Pong)
            })?;
            drive(ping, peer, spec, cfg)
        }
        Kind::Channel => {
            let (ping, pong) = channel::pair(spec.size);
            let peer = Peer::thread(spec, pong_cpu, move || Ok(pong))?;
            drive(ping, peer, spec, cfg)
        }
    };
    release(spec);
    result
}

/// Removes what iceoryx2 keeps of a finished run (dead nodes, the node-counter segment).
fn release(spec: &HopSpec) {
    for ns in spec.namespaces() {
        let _ = myoflow_runtime::release_namespace(&ns);
    }
}

/// iceoryx2 files of a finished run that still exist (should be none).
pub fn leftovers(spec: &HopSpec) -> Vec<PathBuf> {
    spec.namespaces()
        .iter()
        .flat_map(|ns| myoflow_runtime::leftover_files(ns).unwrap_or_default())
        .collect()
}

fn drive<E: Endpoint>(
    mut ping: E,
    mut peer: Peer,
    spec: &HopSpec,
    cfg: &RunConfig,
) -> Result<HopResult, Error> {
    peer.wait_ready()?;
    ping.peer_ready()?;
    let result = ping_pong(&mut ping, spec, cfg);
    match result {
        Ok(r) => {
            let stop = Stamp {
                seq: STOP,
                sent_ns: 0,
                echo_recv_ns: 0,
            };
            ping.send(spec.size, |p| stop.write(p))?;
            // Our ports stay until the pong side has read the stop and gone.
            peer.finish()?;
            Ok(r)
        }
        Err(e) => {
            // A pong side that failed explains more than our stall does.
            match peer.finish() {
                Err(pe) => Err(pe),
                Ok(()) => Err(e),
            }
        }
    }
}

struct Trip {
    forward_ns: u64,
    back_ns: u64,
    rtt_ns: u64,
    received_ns: u64,
}

fn round_trip<E: Endpoint>(ep: &mut E, spec: &HopSpec, seq: u64) -> Result<Trip, Error> {
    let transport = spec.kind.name();
    let sent_ns = monotonic_ns();
    let stamp = Stamp {
        seq,
        sent_ns,
        echo_recv_ns: 0,
    };
    ep.send(spec.size, |p| {
        stamp.write(p);
        if spec.verify {
            let body = STAMP_BYTES.min(p.len());
            fill_pattern(&mut p[body..], seq);
        }
    })?;
    let (reply, received_ns, len, intact) = ep.recv(|p| {
        let t = monotonic_ns();
        let intact = !spec.verify || has_pattern(&p[STAMP_BYTES.min(p.len())..], seq);
        (Stamp::read(p), t, p.len(), intact)
    })?;
    let reply = reply.ok_or_else(|| Error::Protocol {
        transport,
        problem: format!("reply {seq} holds {len} B, less than the {STAMP_BYTES} B stamp"),
    })?;
    if reply.seq != seq || len != spec.size || !intact {
        return Err(Error::Protocol {
            transport,
            problem: format!(
                "reply to request {seq} ({} B) came back as seq {} with {len} B{}",
                spec.size,
                reply.seq,
                if intact { "" } else { ", payload corrupted" }
            ),
        });
    }
    Ok(Trip {
        forward_ns: reply.echo_recv_ns.saturating_sub(sent_ns),
        back_ns: received_ns.saturating_sub(reply.sent_ns),
        rtt_ns: received_ns.saturating_sub(sent_ns),
        received_ns,
    })
}

fn ping_pong<E: Endpoint>(ep: &mut E, spec: &HopSpec, cfg: &RunConfig) -> Result<HopResult, Error> {
    let mut hops = latency_histogram()?;
    let mut rtt = latency_histogram()?;
    let mut seq = 0u64;
    let start = monotonic_ns();
    let warmup_budget = cfg.budget_ns / 4;
    while seq < cfg.warmup {
        let t = round_trip(ep, spec, seq)?;
        seq += 1;
        if warmup_budget > 0 && t.received_ns.saturating_sub(start) >= warmup_budget {
            break;
        }
    }
    let start = monotonic_ns();
    let mut end = start;
    let mut n = 0u64;
    while n < cfg.iterations {
        // Between round trips (not inside a hop): Ctrl-C once the runtime's handler is in.
        if myoflow_runtime::termination_requested() {
            return Err(Error::Interrupted);
        }
        let t = round_trip(ep, spec, seq)?;
        seq += 1;
        n += 1;
        hops.saturating_record(t.forward_ns);
        hops.saturating_record(t.back_ns);
        rtt.saturating_record(t.rtt_ns);
        end = t.received_ns;
        if cfg.budget_ns > 0 && end.saturating_sub(start) >= cfg.budget_ns {
            break;
        }
    }
    Ok(HopResult {
        kind: spec.kind,
        size: spec.size,
        hops,
        rtt,
        round_trips: n,
        elapsed_ns: end.saturating_sub(start),
    })
}

/// The pong side's loop: answers every request with a reply of the same size until the stop.
fn serve<E: Endpoint>(ep: &mut E, spec: &HopSpec) -> Result<(), Error> {
    let transport = spec.kind.name();
    let mut echo = if spec.verify {
        vec![0u8; spec.size]
    } else {
        Vec::new()
    };
    let mut expected = 0u64;
    loop {
        let (stamp, received_ns, len) = ep.recv(|p| {
            let t = monotonic_ns();
            if spec.verify && p.len() == echo.len() {
                echo.copy_from_slice(p);
            }
            (Stamp::read(p), t, p.len())
        })?;
        let Some(stamp) = stamp else {
            return Err(Error::Protocol {
                transport,
                problem: format!("request of {len} B has no room for the stamp"),
            });
        };
        if stamp.seq == STOP {
            return Ok(());
        }
        if stamp.seq != expected || len != spec.size {
            return Err(Error::Protocol {
                transport,
                problem: format!(
                    "expected request {expected} of {} B, got seq {} with {len} B",
                    spec.size, stamp.seq
                ),
            });
        }
        expected += 1;
        let reply = Stamp {
            seq: stamp.seq,
            sent_ns: monotonic_ns(),
            echo_recv_ns: received_ns,
        };
        ep.send(spec.size, |p| {
            if spec.verify && p.len() == echo.len() {
                p.copy_from_slice(&echo);
            }
            reply.write(p);
        })?;
    }
}

/// The hidden `pong` subcommand: serves one measurement in this process, printing "ready" on
/// stdout once its endpoint exists and leaving when stdin closes after the stop message.
pub fn serve_process(spec: &HopSpec, cpu: Option<usize>) -> Result<(), Error> {
    use std::io::{Read, Write};
    spec.check()?;
    if let Some(c) = cpu {
        pin_current_thread(c)?;
    }
    let ready = || {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "ready");
        let _ = out.flush();
    };
    let release = || {
        let _ = std::io::stdin().read_to_end(&mut Vec::new());
    };
    match spec.kind {
        Kind::RawPoll | Kind::RawEvent => session(
            raw::RawEndpoint::new(spec, Side::Pong)?,
            spec,
            ready,
            release,
        ),
        Kind::RuntimePoll | Kind::RuntimeEvent => session(
            runtime::RuntimeEndpoint::new(spec, Side::Pong)?,
            spec,
            ready,
            release,
        ),
        Kind::Socket => session(socket::SocketEndpoint::connect(spec)?, spec, ready, release),
        Kind::Zenoh => session(
            zenoh::ZenohEndpoint::new(spec, Side::Pong)?,
            spec,
            ready,
            release,
        ),
        Kind::Channel => Err(Error::Usage(
            "crossbeam runs between two threads of one process: there is no pong process".into(),
        )),
    }
}

/// Serves with a ready endpoint, then holds it until `release` returns (so that the ping
/// side's last message is never lost to a port going away).
fn session<E: Endpoint>(
    mut ep: E,
    spec: &HopSpec,
    ready: impl FnOnce(),
    release: impl FnOnce(),
) -> Result<(), Error> {
    ready();
    serve(&mut ep, spec)?;
    release();
    drop(ep);
    Ok(())
}

/// Pins the calling thread to `cpu`.
pub fn pin_current_thread(cpu: usize) -> Result<(), Error> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(Error::Usage(format!(
            "CPU {cpu} is beyond the CPU set size"
        )));
    }
    // SAFETY: a zeroed cpu_set_t is the empty set; the calls only read and write it.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        return Err(Error::io(
            format!("pinning the thread to CPU {cpu}"),
            std::io::Error::last_os_error(),
        ));
    }
    Ok(())
}

/// CPUs this process may run on.
pub fn available_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(kind: Kind, size: usize) -> HopResult {
        let spec = HopSpec::new(kind, size, true);
        let cfg = RunConfig {
            warmup: 3,
            iterations: 20,
            budget_ns: 0,
            peer: PeerMode::Thread,
            cpus: None,
        };
        let r = measure(&spec, &cfg).unwrap_or_else(|e| panic!("{}: {e}", kind.name()));
        assert!(
            leftovers(&spec).is_empty(),
            "{}: iceoryx2 files left: {:?}",
            kind.name(),
            leftovers(&spec)
        );
        r
    }

    /// Every transport carries 20 verified round trips (each byte filled, echoed and checked by
    /// both sides), records two hops per round trip and leaves no iceoryx2 file behind.
    #[test]
    fn every_transport_round_trips_payloads_intact() {
        for kind in Kind::ALL {
            for size in [STAMP_BYTES, 5000] {
                let r = tiny(kind, size);
                assert_eq!(r.round_trips, 20, "{}", kind.name());
                assert_eq!(r.hops.len(), 40, "{}", kind.name());
                assert_eq!(r.rtt.len(), 20, "{}", kind.name());
                // A round trip contains both of its hops.
                assert!(r.rtt.max() >= r.hops.min(), "{}", kind.name());
            }
        }
    }

    #[test]
    fn stamp_round_trips_and_short_payloads_are_rejected() {
        let s = Stamp {
            seq: 7,
            sent_ns: u64::MAX - 1,
            echo_recv_ns: 3,
        };
        let mut p = [0u8; 30];
        s.write(&mut p);
        assert_eq!(Stamp::read(&p), Some(s));
        assert_eq!(Stamp::read(&p[..STAMP_BYTES - 1]), None);
        let small = HopSpec {
            size: STAMP_BYTES - 1,
            ..HopSpec::new(Kind::Socket, 64, false)
        };
        assert!(small.check().is_err());
    }

    #[test]
    fn specs_get_distinct_valid_namespaces() {
        let a = HopSpec::new(Kind::RuntimeEvent, 64, false);
        let b = HopSpec::new(Kind::RuntimeEvent, 64, false);
        assert_ne!(a.namespaces(), b.namespaces());
        for ns in a.namespaces().iter().chain(&b.namespaces()) {
            assert!(myoflow_schema::ServiceName::new(ns).is_ok(), "{ns}");
        }
    }
}
