//! The bridge binary between two namespaces over 127.0.0.1 (standing in for two computers):
//! samples cross byte for byte with their counts, heartbeats cross and show the link state,
//! a peer of another schema version is refused, and samples lost while the link is down
//! are counted. Every test uses its own namespaces and a free port.

use myoflow_runtime::{Keep, Schedule, Stage, StageConfig, Subscriber};
use myoflow_schema::{Heartbeat, SCHEMA_VERSION, Service, StageHealth, Targets};
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn namespace(tag: &str) -> String {
    format!("brt-{tag}-{}", std::process::id())
}

fn bridge(namespace: &str, args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_myoflow-bridge"))
        .args(["--namespace", namespace])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// SIGTERM, then the summary's `extra.bridge`, the exit status and stderr.
fn stop(mut child: Child) -> (serde_json::Value, std::process::ExitStatus, String) {
    // SAFETY: plain syscall on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    finish(&mut child)
}

fn finish(child: &mut Child) -> (serde_json::Value, std::process::ExitStatus, String) {
    let status = child.wait().unwrap();
    let (mut out, mut err) = (String::new(), String::new());
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let summary = out
        .lines()
        .find_map(|l| l.strip_prefix(myoflow_runtime::SUMMARY_PREFIX))
        .map(|j| serde_json::from_str::<serde_json::Value>(j).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (summary["extra"]["bridge"].clone(), status, err)
}

fn route<'a>(report: &'a serde_json::Value, dir: &str, service: &str) -> &'a serde_json::Value {
    report["routes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["direction"] == dir && r["service"] == service)
        .unwrap_or_else(|| panic!("no {dir} route of {service} in {report}"))
}

fn probe(ns: &str, name: &str) -> Stage {
    Stage::new(StageConfig::new(
        ns,
        name,
        Schedule::Periodic {
            period: Duration::from_millis(2),
        },
    ))
    .unwrap()
}

/// A target whose every field tells which sample it is.
fn target(seq: u64) -> Targets {
    let mut t: Targets = myoflow_runtime::zeroed();
    t.header.seq = seq;
    t.header.tick = seq * 3;
    t.header.publish_ns = 1_000_000 + seq;
    t.header.trace.origin_seq = seq + 7;
    t.racket.valid = 1;
    t.racket.position_m = [seq as f64 * 1e-3, -0.25, 1.0 / (seq as f64 + 1.0)];
    t
}

/// Waits (at most 20 s) for `until` to hold, calling `step` (which may publish) every 2 ms.
fn pump(mut step: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !step() {
        assert!(t0.elapsed() < Duration::from_secs(20), "timed out");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn heartbeat_of(sub: &Subscriber<Heartbeat>, name: &str, health: StageHealth) -> bool {
    let mut seen = false;
    while let Some(hb) = sub.take().unwrap() {
        seen |= hb.stage_name() == name && hb.health == health;
    }
    seen
}

/// Waits until the bridge of `namespace` sends heartbeats: its ports all exist then, so it
/// takes every sample published from now on.
fn started(stage: &mut Stage, namespace: &str) {
    let hbs = stage
        .subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))
        .unwrap();
    let name = format!("bridge-{namespace}");
    pump(|| {
        stage.wait().unwrap();
        let mut seen = false;
        while let Some(hb) = hbs.take().unwrap() {
            seen |= hb.stage_name() == name;
        }
        seen
    });
}

#[test]
fn targets_and_heartbeats_cross_byte_for_byte_with_their_counts() {
    let (a, b) = (namespace("xa"), namespace("xb"));
    let port = free_port();
    let out = bridge(
        &a,
        &[
            "--out".into(),
            format!("targets,heartbeat=tcp/127.0.0.1:{port}"),
        ],
    );
    let inb = bridge(
        &b,
        &[
            "--in".into(),
            format!("targets,heartbeat=tcp/127.0.0.1:{port}"),
            "--remote-namespace".into(),
            a.clone(),
        ],
    );
    let mut pa = probe(&a, "probe-a");
    let targets = pa.publisher::<Targets>(Service::Targets).unwrap();
    let pb = probe(&b, "probe-b");
    let got = pb
        .subscriber::<Targets>(Service::Targets, Keep::All(256))
        .unwrap();
    let hbs = pb
        .subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))
        .unwrap();
    started(&mut pa, &a);
    // Until the link is up, what A publishes is lost at A's bridge (and counted).
    let mut seq = 0;
    let mut first = None;
    pump(|| {
        pa.wait().unwrap();
        seq += 1;
        targets.publish(&target(seq)).unwrap();
        if let Some(t) = got.take().unwrap() {
            first = Some(t.header.seq);
        }
        first.is_some()
    });
    let first = first.unwrap();
    let warm_up = seq;
    // Now every sample crosses, byte for byte, in order.
    let n = 300;
    let mut received: Vec<Targets> = Vec::new();
    for _ in 0..n {
        pa.wait().unwrap();
        seq += 1;
        targets.publish(&target(seq)).unwrap();
        while let Some(t) = got.take().unwrap() {
            received.push(*t);
        }
    }
    pump(|| {
        while let Some(t) = got.take().unwrap() {
            received.push(*t);
        }
        received.last().is_some_and(|t| t.header.seq == seq)
    });
    let expected: Vec<Targets> = (first + 1..=seq).map(target).collect();
    assert_eq!(received.len(), expected.len());
    for (r, e) in received.iter().zip(&expected) {
        assert_eq!(
            myoflow_runtime::bytes_of(r),
            myoflow_runtime::bytes_of(e),
            "sample {}",
            e.header.seq
        );
    }
    // A's stages' heartbeats reach B: the remote probe and A's bridge, link up.
    pump(|| {
        pa.wait().unwrap();
        heartbeat_of(&hbs, &format!("bridge-{a}"), StageHealth::RUNNING)
    });
    pump(|| {
        pa.wait().unwrap();
        heartbeat_of(&hbs, "probe-a", StageHealth::RUNNING)
    });
    drop((targets, pa, got, hbs, pb));
    let (ra, sa, ea) = stop(out);
    let (rb, sb, eb) = stop(inb);
    assert!(sa.success() && sb.success(), "{ea}\n{eb}");
    let (sent, lost) = (route(&ra, "out", "targets"), route(&rb, "in", "targets"));
    // Every sample taken is either forwarded or counted lost.
    assert_eq!(
        sent["forwarded"].as_u64().unwrap() + sent["lost"].as_u64().unwrap(),
        seq,
        "{ra}"
    );
    assert!(sent["lost"].as_u64().unwrap() < warm_up, "{ra}");
    assert_eq!(
        lost["forwarded"].as_u64().unwrap(),
        sent["forwarded"].as_u64().unwrap(),
        "{rb}"
    );
    assert_eq!(lost["lost"], 0, "{rb}");
    assert!(route(&rb, "in", "heartbeat")["forwarded"].as_u64().unwrap() > 0);
}

#[test]
fn a_peer_of_another_schema_version_is_refused() {
    let (a, b) = (namespace("va"), namespace("vb"));
    let port = free_port();
    let mut inb = bridge(
        &b,
        &[
            "--in".into(),
            format!("targets=tcp/127.0.0.1:{port}"),
            "--remote-namespace".into(),
            a.clone(),
        ],
    );
    // A peer built from another schema: its keys carry its version.
    let mut config = zenoh::Config::default();
    config
        .insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let session = zenoh::open(config).wait().unwrap();
    let other = SCHEMA_VERSION + 1;
    let publisher = session
        .declare_publisher(format!("myoflow/{a}/targets/v{other}"))
        .wait()
        .unwrap();
    let bytes = [0u8; size_of::<Targets>()];
    pump(|| {
        publisher.put(&bytes[..]).wait().unwrap();
        inb.try_wait().unwrap().is_some()
    });
    let (_, status, err) = finish(&mut inb);
    assert!(!status.success());
    assert!(
        err.contains(&format!("schema version {other}"))
            && err.contains(&format!("schema version {SCHEMA_VERSION}"))
            && err.contains(&format!("myoflow/{a}/targets/v{other}")),
        "{err}"
    );
}

#[test]
fn samples_lost_while_the_link_is_down_are_counted_and_the_heartbeat_says_so() {
    let (a, b) = (namespace("la"), namespace("lb"));
    let port = free_port();
    let endpoint = format!("targets=tcp/127.0.0.1:{port}");
    let out = bridge(&a, &["--out".into(), endpoint.clone()]);
    let mut inb = bridge(
        &b,
        &[
            "--in".into(),
            endpoint,
            "--remote-namespace".into(),
            a.clone(),
        ],
    );
    let mut pa = probe(&a, "probe-a");
    let targets = pa.publisher::<Targets>(Service::Targets).unwrap();
    let hbs = pa
        .subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))
        .unwrap();
    let pb = probe(&b, "probe-b");
    let got = pb
        .subscriber::<Targets>(Service::Targets, Keep::All(256))
        .unwrap();
    started(&mut pa, &a);
    let mut seq = 0;
    pump(|| {
        pa.wait().unwrap();
        seq += 1;
        targets.publish(&target(seq)).unwrap();
        got.take().unwrap().is_some()
    });
    // The other computer goes away: A's bridge reports the link down.
    inb.kill().unwrap();
    inb.wait().unwrap();
    let bridge_a = format!("bridge-{a}");
    // The heartbeats queued so far include LINK_DOWN ones from before the link first came
    // up: only one sent after the other side went away says it is down now.
    heartbeat_of(&hbs, &bridge_a, StageHealth::LINK_DOWN);
    pump(|| {
        pa.wait().unwrap();
        heartbeat_of(&hbs, &bridge_a, StageHealth::LINK_DOWN)
    });
    let down = 50;
    for _ in 0..down {
        pa.wait().unwrap();
        seq += 1;
        targets.publish(&target(seq)).unwrap();
    }
    // Let the bridge take them before it stops.
    for _ in 0..50 {
        pa.wait().unwrap();
    }
    drop((targets, hbs, pa, got, pb));
    let (ra, sa, ea) = stop(out);
    assert!(sa.success(), "{ea}");
    let sent = route(&ra, "out", "targets");
    let (forwarded, lost) = (
        sent["forwarded"].as_u64().unwrap(),
        sent["lost"].as_u64().unwrap(),
    );
    assert_eq!(forwarded + lost, seq, "{ra}");
    assert!(lost >= down, "{ra}");
    assert_eq!(ra["link_losses"], 1, "{ra}");
    assert_eq!(ra["link_up"], false, "{ra}");
}
