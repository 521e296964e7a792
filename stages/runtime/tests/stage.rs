//! The stage runtime end to end: ports, wake-ups, clocks, heartbeat, cleanliness.
//!
//! Tests run in parallel threads of one process (and beside other test binaries), so each
//! uses its own namespace; cleanliness is checked per namespace (iceoryx2 files carry the
//! namespace in their prefix). No test asserts a duration.

use clap::Parser;
use myoflow_runtime::{
    Clock, Keep, LogHash, Schedule, Stage, StageArgs, StageConfig, leftover_files, list_nodes,
    list_services,
};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, Header, Heartbeat, LockstepDone, LockstepTick, MAX_JOINTS,
    MotorCommand, MuscleRef, MuscleState, PixelFormat, Service, StageHealth, Trace,
};
use std::io::{BufRead, BufReader};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::Duration;

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A namespace no other test (or test process) uses.
fn unique_ns(tag: &str) -> String {
    format!(
        "rt-{tag}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

fn event_stage(ns: &str, name: &str) -> Stage {
    Stage::new(StageConfig::new(ns, name, Schedule::Event)).expect("stage")
}

fn muscle_ref(cycle: u64) -> MuscleRef {
    let mut r = MuscleRef::zeroed();
    r.header = Header {
        tick: cycle,
        seq: cycle + 1,
        publish_ns: 0,
        trace: Trace {
            origin_seq: cycle,
            origin_capture_ns: 1 + cycle,
        },
    };
    r.trial = 1;
    r.count = 3;
    r.cycle = cycle;
    r.length_ref_m[..3].copy_from_slice(&[0.1, 0.2, cycle as f64]);
    r
}

fn assert_clean(ns: &str) {
    assert_eq!(
        list_services(ns).unwrap(),
        Vec::<String>::new(),
        "services of {ns}"
    );
    assert_eq!(list_nodes(ns).unwrap(), vec![], "nodes of {ns}");
    assert_eq!(
        leftover_files(ns).unwrap(),
        Vec::<std::path::PathBuf>::new(),
        "files of {ns}"
    );
}

#[test]
fn schema_type_between_threads_with_event_wakeup() {
    let ns = unique_ns("pubsub");
    let (ready_tx, ready_rx) = mpsc::channel();
    let ns2 = ns.clone();
    let consumer = std::thread::spawn(move || {
        let mut stage = event_stage(&ns2, "consumer");
        let refs = stage
            .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(64))
            .unwrap();
        let input = stage.wake_on(&refs).unwrap();
        ready_tx.send(()).unwrap();
        let mut got = Vec::new();
        while got.len() < 10 {
            let wake = stage.wait().unwrap().expect("not stopped");
            assert!(wake.tick.is_none(), "event mode has no ticks");
            assert!(wake.inputs.contains(input));
            while let Some(r) = refs.take().unwrap() {
                got.push(*r);
            }
        }
        let stats = stage.stats();
        (got, stats)
    });
    ready_rx.recv().unwrap();
    let producer = event_stage(&ns, "producer");
    let refs = producer.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    for cycle in 0..10 {
        let mut loan = refs.loan().unwrap();
        assert_eq!(*loan, MuscleRef::zeroed(), "loans start zeroed");
        *loan = muscle_ref(cycle);
        loan.send().unwrap();
    }
    let (got, stats) = consumer.join().unwrap();
    assert_eq!(got, (0..10).map(muscle_ref).collect::<Vec<_>>());
    assert_eq!(stats.messages_in, 10);
    assert_eq!(producer.stats().messages_out, 10);
    drop(refs);
    drop(producer);
    assert_clean(&ns);
}

#[test]
fn latest_value_semantics() {
    let ns = unique_ns("latest");
    let stage = event_stage(&ns, "solo");
    let mut sub = stage
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::Latest)
        .unwrap();
    let publisher = stage.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    assert!(!sub.refresh().unwrap());
    assert!(sub.last().is_none());
    for cycle in 0..5 {
        publisher.publish(&muscle_ref(cycle)).unwrap();
    }
    assert!(sub.refresh().unwrap());
    assert_eq!(sub.last().unwrap().cycle, 4, "only the newest survives");
    assert!(!sub.refresh().unwrap(), "nothing new");
    assert_eq!(sub.last().unwrap().cycle, 4, "the last value stays");
    publisher.publish(&muscle_ref(7)).unwrap();
    assert_eq!(sub.take_latest().unwrap().unwrap().cycle, 7);
}

#[test]
fn slow_subscriber_loses_oldest_not_newest() {
    let ns = unique_ns("overflow");
    let stage = event_stage(&ns, "solo");
    let sub = stage
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(4))
        .unwrap();
    let publisher = stage.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    for cycle in 0..10 {
        publisher.publish(&muscle_ref(cycle)).unwrap();
    }
    let mut got = Vec::new();
    while let Some(r) = sub.take().unwrap() {
        got.push(r.cycle);
    }
    assert_eq!(got, vec![6, 7, 8, 9]);
}

#[test]
fn samples_a_full_queue_drops_are_counted_per_service() {
    let ns = unique_ns("dropped");
    let stage = event_stage(&ns, "solo");
    let sub = stage
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(4))
        .unwrap();
    let mut latest = stage
        .subscriber::<MuscleState>(Service::MuscleState, Keep::Latest)
        .unwrap();
    let publisher = stage.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let states = stage
        .publisher::<MuscleState>(Service::MuscleState)
        .unwrap();
    let count = |service| {
        stage
            .dropped()
            .iter()
            .find(|(s, _)| *s == service)
            .map(|(_, n)| *n)
    };
    // Every input has its count from the start, zero until something is lost.
    assert_eq!(count(Service::MuscleRef), Some(0));
    assert_eq!(count(Service::MuscleState), Some(0));
    publisher.publish(&muscle_ref(0)).unwrap();
    assert_eq!(sub.take().unwrap().unwrap().cycle, 0);
    // Ten more into a queue of four: the six oldest go, and are counted.
    for cycle in 1..=10 {
        publisher.publish(&muscle_ref(cycle)).unwrap();
    }
    let mut got = Vec::new();
    while let Some(r) = sub.take().unwrap() {
        got.push(r.cycle);
    }
    assert_eq!(got, vec![7, 8, 9, 10]);
    assert_eq!(count(Service::MuscleRef), Some(6));
    // A latest-value input counts what newer samples replaced before it read them.
    for seq in 1..=5 {
        let mut m = MuscleState::zeroed();
        m.header.seq = seq;
        states.publish(&m).unwrap();
        if seq == 1 {
            assert!(latest.refresh().unwrap());
        }
    }
    assert!(latest.refresh().unwrap());
    assert_eq!(latest.last().unwrap().header.seq, 5);
    assert_eq!(count(Service::MuscleState), Some(3));
    assert_eq!(stage.stats().dropped, 9, "the heartbeat carries the total");
    assert!(stage.superseded().is_empty(), "no input samples");
    // A publisher that starts again from seq 1 (a restarted stage) is no loss.
    publisher.publish(&muscle_ref(0)).unwrap();
    assert!(sub.take().unwrap().is_some());
    assert_eq!(count(Service::MuscleRef), Some(6));
}

#[test]
fn a_sampled_input_counts_what_it_passes_over_apart_from_losses() {
    let ns = unique_ns("sampled");
    let stage = event_stage(&ns, "solo");
    let mut sampled = stage
        .subscriber::<MuscleState>(Service::MuscleState, Keep::Sampled)
        .unwrap();
    let states = stage
        .publisher::<MuscleState>(Service::MuscleState)
        .unwrap();
    let superseded = || stage.superseded();
    assert_eq!(
        superseded(),
        vec![(Service::MuscleState, 0)],
        "counted from the start"
    );
    for seq in 1..=7 {
        let mut m = MuscleState::zeroed();
        m.header.seq = seq;
        states.publish(&m).unwrap();
        if seq == 1 || seq == 4 {
            assert!(sampled.refresh().unwrap());
        }
    }
    assert!(sampled.refresh().unwrap());
    assert_eq!(
        sampled.last().unwrap().header.seq,
        7,
        "the newest, as Latest"
    );
    // Read at 1, 4 and 7: 2 + 2 superseded, none lost.
    assert_eq!(superseded(), vec![(Service::MuscleState, 4)]);
    assert_eq!(stage.dropped(), vec![(Service::MuscleState, 0)]);
    assert_eq!(
        stage.stats().dropped,
        0,
        "the heartbeat's losses leave skips out"
    );
    drop(sampled);
    drop(states);
    drop(stage);
    assert_clean(&ns);
}

#[test]
fn slices_with_user_header() {
    let ns = unique_ns("slice");
    let mut stage = event_stage(&ns, "solo");
    let frames = stage
        .slice_publisher::<u8, FrameHeader>(Service::StereoFrame, 2 * 40 * 30 * 3)
        .unwrap();
    let frame_sub = stage
        .slice_subscriber::<u8, FrameHeader>(Service::StereoFrame, Keep::Latest)
        .unwrap();
    let corrections = stage
        .slice_publisher::<f64, CorrectionsHeader>(Service::Corrections, 64)
        .unwrap();
    let corr_sub = stage
        .slice_subscriber::<f64, CorrectionsHeader>(Service::Corrections, Keep::All(2))
        .unwrap();
    let frame_input = stage.wake_on(&frame_sub).unwrap();
    let corr_input = stage.wake_on(&corr_sub).unwrap();

    assert!(
        frames.loan(frames.max_len() + 1).is_err(),
        "longer than max"
    );
    let mut loan = frames.loan(2 * 40 * 30 * 3).unwrap();
    {
        let (header, pixels) = loan.parts_mut();
        assert!(pixels.iter().all(|&b| b == 0), "zeroed");
        *header = FrameHeader {
            header: Header {
                trace: Trace {
                    origin_seq: 9,
                    origin_capture_ns: 1234,
                },
                ..Header::ZERO
            },
            sequence: 9,
            capture_ns: [1234, 1235],
            width: 40,
            height: 30,
            stride: 120,
            pixel_format: PixelFormat::BGR8,
        };
        for (i, p) in pixels.iter_mut().enumerate() {
            *p = (i % 251) as u8;
        }
    }
    loan.send().unwrap();

    let mut loan = corrections.loan(6).unwrap();
    loan.header_mut().for_trial = 2;
    loan.header_mut().muscles = 3;
    loan.header_mut().cycles = 2;
    loan.header_mut().theta_diff_rad = [0.5; MAX_JOINTS];
    loan.payload_mut()
        .copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    loan.send().unwrap();

    let wake = stage.wait().unwrap().unwrap();
    assert!(wake.inputs.contains(frame_input) || wake.inputs.contains(corr_input));

    let frame = frame_sub.take_latest().unwrap().expect("frame");
    assert_eq!(frame.header().sequence, 9);
    assert_eq!(frame.header().payload_bytes(), frame.payload().len());
    assert!(
        frame
            .payload()
            .iter()
            .enumerate()
            .all(|(i, &b)| b == (i % 251) as u8)
    );
    let corr = corr_sub.take().unwrap().expect("corrections");
    assert_eq!(corr.header().for_trial, 2);
    assert_eq!(corr.header().theta_diff_rad, [0.5; MAX_JOINTS]);
    assert_eq!(corr.payload(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(stage.stats().messages_in, 2);
    assert_eq!(stage.stats().messages_out, 2);
}

#[test]
fn namespaces_side_by_side_do_not_see_each_other() {
    let ns_a = unique_ns("side-a");
    let ns_b = unique_ns("side-b");
    let a = event_stage(&ns_a, "same-name");
    let b = event_stage(&ns_b, "same-name");
    let pub_a = a.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let pub_b = b.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let sub_a = a
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
        .unwrap();
    let sub_b = b
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
        .unwrap();
    pub_a.publish(&muscle_ref(1)).unwrap();
    pub_b.publish(&muscle_ref(2)).unwrap();
    pub_b.publish(&muscle_ref(3)).unwrap();
    let drain = |s: &myoflow_runtime::Subscriber<MuscleRef>| {
        let mut v = Vec::new();
        while let Some(r) = s.take().unwrap() {
            v.push(r.cycle);
        }
        v
    };
    assert_eq!(drain(&sub_a), vec![1]);
    assert_eq!(drain(&sub_b), vec![2, 3]);
    let services_a = list_services(&ns_a).unwrap();
    assert!(!services_a.is_empty());
    assert!(
        services_a
            .iter()
            .all(|s| s.starts_with(&format!("myoflow/{ns_a}/")))
    );
    let nodes_a = list_nodes(&ns_a).unwrap();
    assert_eq!(nodes_a.len(), 1);
    assert_eq!(nodes_a[0].name, format!("myoflow/{ns_a}/same-name"));
    assert!(nodes_a[0].alive);
}

#[test]
fn heartbeat_carries_counts_and_a_final_beat() {
    let ns = unique_ns("heartbeat");
    let monitor = event_stage(&ns, "monitor");
    let beats = monitor
        .subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))
        .unwrap();
    let mut config = StageConfig::new(
        &ns,
        "worker",
        Schedule::Periodic {
            period: Duration::from_millis(1),
        },
    );
    config.heartbeat_period = Duration::from_millis(5);
    let mut worker = Stage::new(config).unwrap();
    let out = worker.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let input = worker
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(64))
        .unwrap();
    let mut received = 0;
    let mut ticks = 0;
    let mut from_worker = Vec::new();
    let mut collect = |beats: &myoflow_runtime::Subscriber<Heartbeat>| {
        while let Some(hb) = beats.take().unwrap() {
            assert_eq!(hb.stage_name(), "worker");
            from_worker.push(*hb);
        }
    };
    while ticks < 20 {
        // A supervisor reads heartbeats as they come (iceoryx2 connects on receive).
        collect(&beats);
        let wake = worker.wait().unwrap().unwrap();
        if wake.tick.is_some() {
            ticks += 1;
            let mut r = muscle_ref(ticks);
            r.header.trace.origin_capture_ns = wake.now_ns;
            out.publish(&r).unwrap();
            while input.take().unwrap().is_some() {
                received += 1;
            }
        }
    }
    let live = worker.stats();
    assert_eq!(live.messages_out, 20);
    assert_eq!(live.messages_in, received);
    assert!(live.processing_ns[2] >= live.processing_ns[1]);
    assert!(live.processing_ns[1] >= live.processing_ns[0]);
    drop(input);
    drop(out);
    drop(worker);

    collect(&beats);
    assert!(from_worker.len() >= 2, "start beat and final beat");
    assert!(
        from_worker
            .windows(2)
            .all(|w| w[0].header.seq < w[1].header.seq)
    );
    let first = from_worker[0];
    assert_eq!(first.health, StageHealth::RUNNING);
    let last = *from_worker.last().unwrap();
    assert_eq!(last.health, StageHealth::STOPPING);
    assert_eq!(last.pid, std::process::id());
    assert_eq!(last.messages_out, 20);
    assert_eq!(last.messages_in, received);
    assert!(last.processing_ns[2] > 0, "steps were timed");
    assert!(last.input_age_ns[2] >= last.input_age_ns[0]);
    assert_eq!(last.deadline_misses, live.deadline_misses);
}

#[test]
fn periodic_ticks_are_absolute_and_misses_counted() {
    periodic_ticks(false);
}

#[test]
fn busy_poll_periodic_ticks_are_absolute_and_misses_counted() {
    periodic_ticks(true);
}

fn periodic_ticks(busy_poll: bool) {
    let ns = unique_ns("periodic");
    let period = Duration::from_millis(1);
    let mut config = StageConfig::new(&ns, "clock", Schedule::Periodic { period });
    config.busy_poll = busy_poll;
    let mut stage = Stage::new(config).unwrap();
    let mut last_index = 0;
    let mut first_deadline = None;
    let mut missed_total = 0;
    let mut stalled = false;
    while last_index < 30 {
        let wake = stage.wait().unwrap().unwrap();
        let tick = wake.tick.expect("only ticks wake a stage without inputs");
        assert_eq!(
            tick.index,
            last_index + 1 + tick.missed,
            "no deadline lost or doubled"
        );
        let first = *first_deadline.get_or_insert(tick.deadline_ns - tick.index * 1_000_000);
        assert_eq!(
            tick.deadline_ns,
            first + tick.index * 1_000_000,
            "absolute grid"
        );
        assert!(wake.now_ns >= tick.deadline_ns, "never woken early");
        missed_total += tick.missed;
        last_index = tick.index;
        if !stalled && tick.index >= 10 {
            stalled = true;
            // Overrun four periods: at least three deadlines pass inside this step.
            std::thread::sleep(4 * period);
            let next = stage.wait().unwrap().unwrap().tick.unwrap();
            assert!(next.missed >= 3, "missed {}", next.missed);
            assert_eq!(next.index, last_index + 1 + next.missed);
            missed_total += next.missed;
            last_index = next.index;
        }
    }
    assert_eq!(stage.deadline_misses(), missed_total);
    assert_eq!(stage.stats().deadline_misses, missed_total);
}

#[test]
fn aligned_deadlines_fall_on_the_given_phase_and_the_ticks_go_on() {
    aligned_deadlines(false);
}

#[test]
fn busy_poll_aligned_deadlines_fall_on_the_given_phase_and_the_ticks_go_on() {
    aligned_deadlines(true);
}

fn aligned_deadlines(busy_poll: bool) {
    let ns = unique_ns("align");
    let p = 2_000_000u64;
    let period = Duration::from_nanos(p);
    let mut config = StageConfig::new(&ns, "clock", Schedule::Periodic { period });
    config.busy_poll = busy_poll;
    let mut stage = Stage::new(config).unwrap();
    assert!(
        !stage.align_deadlines(123).unwrap(),
        "not before the loop runs"
    );
    let tick = |stage: &mut Stage| stage.wait().unwrap().unwrap().tick.unwrap();
    let first = tick(&mut stage);
    // Both ways: a quarter period later (the short way is forward), then three quarters
    // later (the short way is back by a quarter, unless that is already past).
    let mut last = first;
    for (k, shift) in [(1u64, p / 4), (2, 3 * p / 4)] {
        let at = last.deadline_ns + shift + 7 * p;
        assert!(stage.align_deadlines(at).unwrap(), "step {k}");
        assert!(!stage.align_deadlines(at).unwrap(), "already there");
        let next = tick(&mut stage);
        assert_eq!(next.deadline_ns % p, at % p, "on the phase asked for");
        assert_eq!(
            next.index,
            last.index + 1 + next.missed,
            "no tick lost or doubled"
        );
        let gap = next.deadline_ns - next.missed * p - last.deadline_ns;
        assert!(
            gap > 0 && gap < 2 * p,
            "one period absorbs the shift: {gap}"
        );
        last = next;
    }
    // The grid stays there.
    let after = tick(&mut stage);
    assert_eq!(
        after.deadline_ns,
        last.deadline_ns + (after.index - last.index) * p
    );
}

#[test]
fn stop_handle_wakes_a_blocked_loop() {
    let ns = unique_ns("stop");
    let (tx, rx) = mpsc::channel();
    let worker = std::thread::spawn(move || {
        let mut stage = event_stage(&ns, "idle");
        tx.send(stage.stop_handle()).unwrap();
        // No inputs, no period: only the stop can end this wait.
        let first = stage.wait().unwrap();
        let again = stage.wait().unwrap();
        (first, again, ns)
    });
    let stop = rx.recv().unwrap();
    stop.stop();
    let (first, again, ns) = worker.join().unwrap();
    assert_eq!(first, None);
    assert_eq!(again, None, "stays stopped");
    assert_clean(&ns);
}

#[test]
fn busy_poll_delivers_like_blocking() {
    let ns = unique_ns("busy");
    let (ready_tx, ready_rx) = mpsc::channel();
    let ns2 = ns.clone();
    let consumer = std::thread::spawn(move || {
        let mut config = StageConfig::new(&ns2, "spinner", Schedule::Event);
        config.busy_poll = true;
        let mut stage = Stage::new(config).unwrap();
        let refs = stage
            .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
            .unwrap();
        stage.wake_on(&refs).unwrap();
        ready_tx.send(()).unwrap();
        let mut got = Vec::new();
        while got.len() < 3 {
            stage.wait().unwrap().unwrap();
            while let Some(r) = refs.take().unwrap() {
                got.push(r.cycle);
            }
        }
        got
    });
    ready_rx.recv().unwrap();
    let producer = event_stage(&ns, "producer");
    let refs = producer.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    for cycle in 0..3 {
        refs.publish(&muscle_ref(cycle)).unwrap();
    }
    assert_eq!(consumer.join().unwrap(), vec![0, 1, 2]);
}

/// The iceoryx2 files of `ns` that belong to event listeners (their sockets carry the
/// event-concept suffix; notifiers and pub-sub ports create none of these).
fn listener_files(ns: &str) -> Vec<std::path::PathBuf> {
    leftover_files(ns)
        .unwrap()
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".event"))
        .collect()
}

#[test]
fn busy_poll_wakes_on_input_without_a_listener() {
    let ns = unique_ns("busy-nolistener");
    let mut config = StageConfig::new(&ns, "spinner", Schedule::Event);
    config.busy_poll = true;
    let mut stage = Stage::new(config).unwrap();
    let refs = stage
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
        .unwrap();
    let input = stage.wake_on(&refs).unwrap();
    assert_eq!(listener_files(&ns), Vec::<std::path::PathBuf>::new());
    let mut producer_config = StageConfig::new(&ns, "producer", Schedule::Event);
    producer_config.busy_poll = true;
    let producer = Stage::new(producer_config).unwrap();
    let out = producer.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    for cycle in 0..3 {
        out.publish(&muscle_ref(cycle)).unwrap();
        let wake = stage.wait().unwrap().expect("not stopped");
        assert!(wake.tick.is_none(), "event mode has no ticks");
        assert!(wake.inputs.contains(input), "woken by the input");
        let r = refs
            .take()
            .unwrap()
            .expect("the sample that woke the stage");
        assert_eq!(r.cycle, cycle);
        assert!(refs.take().unwrap().is_none());
    }
    // An event-driven consumer of the same service still gets woken: it has a listener, so the
    // busy-poll publisher notifies it.
    let mut evented = event_stage(&ns, "evented");
    let evented_refs = evented
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
        .unwrap();
    let evented_input = evented.wake_on(&evented_refs).unwrap();
    assert!(!listener_files(&ns).is_empty(), "event mode has a listener");
    out.publish(&muscle_ref(7)).unwrap();
    let wake = evented.wait().unwrap().expect("not stopped");
    assert!(wake.inputs.contains(evented_input));
    // (a late subscriber may first get the service's history)
    assert_eq!(
        evented_refs.take_latest().unwrap().expect("sample").cycle,
        7
    );
    let wake = stage.wait().unwrap().expect("not stopped");
    assert!(wake.inputs.contains(input));
    assert_eq!(refs.take().unwrap().expect("sample").cycle, 7);
    drop((out, evented_refs, refs));
    drop((producer, evented, stage));
    assert_clean(&ns);
}

/// A lockstep stage steps only where its schedule is due in simulated time (a 2 ms period on
/// 1 ms ticks) or an input it wakes on holds samples, answers every tick (the ready report
/// first), and its log hash follows exactly what it published.
#[test]
fn lockstep_steps_on_simulated_deadlines_and_inputs() {
    let ns = unique_ns("lockstep");
    // The supervisor's ports first, as `myoflow run` does: the stage's ready report (tick 0)
    // is not replayed to a late subscriber.
    let mut supervisor = event_stage(&ns, "supervisor");
    let done = supervisor
        .subscriber::<LockstepDone>(Service::LockstepDone, Keep::All(16))
        .unwrap();
    let done_input = supervisor.wake_on(&done).unwrap();
    let ticks = supervisor
        .publisher::<LockstepTick>(Service::LockstepTick)
        .unwrap();
    let (ready_tx, ready_rx) = mpsc::channel();
    let ns2 = ns.clone();
    let stage_thread = std::thread::spawn(move || {
        let mut config = StageConfig::new(
            &ns2,
            "stepper",
            Schedule::Periodic {
                period: Duration::from_millis(2),
            },
        );
        config.clock = Clock::Lockstep { stage_index: 3 };
        let mut stage = Stage::new(config).unwrap();
        let out = stage.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
        let input = stage
            .subscriber::<MotorCommand>(Service::MotorCommand, Keep::All(4))
            .unwrap();
        stage.wake_on(&input).unwrap();
        ready_tx.send(stage.stop_handle()).unwrap();
        let mut seen = Vec::new();
        while let Some(wake) = stage.wait().unwrap() {
            assert_eq!(
                stage.now_ns(),
                wake.now_ns,
                "pipeline clock = simulated time"
            );
            let mut got = 0;
            while input.take().unwrap().is_some() {
                got += 1;
            }
            let tick = stage.lockstep_tick().unwrap();
            seen.push((tick, wake.tick.map(|t| t.deadline_ns), got));
            if wake.tick.is_some() {
                out.publish(&muscle_ref(tick)).unwrap();
            }
        }
        seen
    });
    let stop = ready_rx.recv().unwrap();
    let commands = supervisor
        .publisher::<MotorCommand>(Service::MotorCommand)
        .unwrap();
    let mut next_done = || loop {
        let wake = supervisor.wait().unwrap().unwrap();
        if !wake.inputs.contains(done_input) {
            continue;
        }
        if let Some(d) = done.take().unwrap() {
            return *d;
        }
    };
    let mut reports = vec![next_done()];
    for tick in 1..=5u64 {
        if tick == 3 {
            commands.publish(&MotorCommand::zeroed()).unwrap();
        }
        if tick == 4 {
            // As if a faster stage had already published at tick 4: held back until 5.
            let mut early = MotorCommand::zeroed();
            early.header.tick = 4;
            commands.publish(&early).unwrap();
        }
        ticks
            .publish(&LockstepTick {
                tick,
                sim_time_ns: tick * 1_000_000,
            })
            .unwrap();
        reports.push(next_done());
    }
    stop.stop();
    let seen = stage_thread.join().unwrap();
    assert_eq!(
        seen,
        vec![
            (2, Some(2_000_000), 0),
            (3, None, 1),
            (4, Some(4_000_000), 0),
            (5, None, 1)
        ]
    );
    assert_eq!(
        reports
            .iter()
            .map(|d| (d.tick, d.stage_index, d.published))
            .collect::<Vec<_>>(),
        vec![
            (0, 3, 0),
            (1, 3, 0),
            (2, 3, 1),
            (3, 3, 0),
            (4, 3, 1),
            (5, 3, 0)
        ]
    );
    let h: Vec<u64> = reports.iter().map(|d| d.log_hash).collect();
    assert_eq!(h[0], h[1], "nothing published, nothing changed");
    assert_ne!(h[1], h[2]);
    assert_eq!(h[2], h[3]);
    assert_ne!(h[3], h[4]);
    let mut expect = LogHash::EMPTY;
    expect.mix_message(Service::MuscleRef, &muscle_ref(2));
    assert_eq!(h[2], expect.value(), "the hash is over the published bytes");
}

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    stage: StageArgs,
}

#[test]
fn command_line_arguments() {
    let parse = |args: &[&str]| {
        Cli::try_parse_from(std::iter::once("stage").chain(args.iter().copied())).map(|c| c.stage)
    };
    let c = parse(&[
        "--namespace",
        "ci-1",
        "--rate-hz",
        "1000",
        "--cpu",
        "1",
        "--priority",
        "80",
    ])
    .unwrap()
    .config("converter", Schedule::Event)
    .unwrap();
    assert_eq!(c.namespace, "ci-1");
    assert_eq!(c.name, "converter");
    assert_eq!(
        c.schedule,
        Schedule::Periodic {
            period: Duration::from_millis(1)
        }
    );
    assert_eq!((c.cpu, c.priority, c.busy_poll), (Some(1), Some(80), false));
    let c = parse(&["--period-us", "500", "--busy-poll", "--stage-name", "md"])
        .unwrap()
        .config("motor-driver", Schedule::Event)
        .unwrap();
    assert_eq!(
        c.schedule,
        Schedule::Periodic {
            period: Duration::from_micros(500)
        }
    );
    assert!(c.busy_poll);
    assert_eq!(c.name, "md");
    let periodic = Schedule::Periodic {
        period: Duration::from_millis(1),
    };
    assert_eq!(
        parse(&[]).unwrap().config("x", periodic).unwrap().schedule,
        periodic,
        "the stage's default"
    );
    assert_eq!(
        parse(&["--event"])
            .unwrap()
            .config("x", periodic)
            .unwrap()
            .schedule,
        Schedule::Event
    );
    let c = parse(&[
        "--lockstep-index",
        "2",
        "--period-us",
        "500",
        "--restarts",
        "4",
    ])
    .unwrap()
    .config("x", periodic)
    .unwrap();
    assert_eq!(c.clock, Clock::Lockstep { stage_index: 2 });
    assert_eq!(
        c.schedule,
        Schedule::Periodic {
            period: Duration::from_micros(500)
        },
        "the schedule runs on simulated time"
    );
    assert_eq!(c.restarts, 4);
    assert!(parse(&["--period-us", "5", "--rate-hz", "5"]).is_err());
    assert!(
        parse(&["--priority", "0"])
            .unwrap()
            .config("x", periodic)
            .is_err()
    );
    assert!(
        parse(&["--rate-hz", "0"])
            .unwrap()
            .config("x", periodic)
            .is_err()
    );
    assert!(
        Stage::new(StageConfig::new("bad/ns", "x", Schedule::Event)).is_err(),
        "namespace validated"
    );
}

#[test]
fn cross_process_echo_and_clean_stop_on_sigterm() {
    let ns = unique_ns("process");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_myoflow-ping"))
        .args(["--namespace", &ns, "--stage-name", "pong"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn myoflow-ping");
    let mut child_out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    child_out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready");

    let mut stage = Stage::new(StageConfig::new(
        &ns,
        "ping",
        Schedule::Periodic {
            period: Duration::from_millis(5),
        },
    ))
    .unwrap();
    let refs = stage.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let states = stage
        .subscriber::<MuscleState>(Service::MuscleState, Keep::All(64))
        .unwrap();
    let input = stage.wake_on(&states).unwrap();
    let mut echoed = None;
    let mut woke_on_input = false;
    // Bounded so that a broken child fails the test instead of hanging it.
    for _ in 0..20_000 {
        let wake = stage.wait().unwrap().unwrap();
        woke_on_input |= wake.inputs.contains(input);
        if let Some(s) = states.take().unwrap() {
            echoed = Some(*s);
            break;
        }
        if wake.tick.is_some() {
            assert!(child.try_wait().unwrap().is_none(), "child died");
            refs.publish(&muscle_ref(42)).unwrap();
        }
    }
    let echoed = echoed.expect("echo from the other process");
    assert!(woke_on_input, "the echo woke us through its event");
    assert_eq!(echoed.cycle, 42);
    assert_eq!(echoed.header.trace, muscle_ref(42).header.trace);
    assert_eq!(echoed.length_m, muscle_ref(42).length_ref_m);
    let names: Vec<_> = list_nodes(&ns)
        .unwrap()
        .into_iter()
        .map(|n| n.name)
        .collect();
    assert!(names.contains(&format!("myoflow/{ns}/pong")));

    // SAFETY: plain kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert!(status.success(), "clean exit on SIGTERM: {status:?}");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut child_out, &mut rest).unwrap();
    let summary = rest
        .lines()
        .find_map(|l| l.strip_prefix(myoflow_runtime::SUMMARY_PREFIX))
        .expect("summary line");
    let summary: serde_json::Value = serde_json::from_str(summary).expect("summary JSON");
    assert_eq!(summary["stage"], "pong", "{summary}");
    assert_eq!(summary["pid"], child.id(), "{summary}");
    let echoed = summary["extra"]["echoed"].as_u64().expect("echoed count");
    assert!(echoed >= 1);
    assert_eq!(summary["messages_in"], echoed, "{summary}");
    assert_eq!(summary["messages_out"], echoed, "{summary}");
    let nodes = list_nodes(&ns).unwrap();
    assert_eq!(nodes.len(), 1, "the child removed its node: {nodes:?}");
    assert_eq!(nodes[0].name, format!("myoflow/{ns}/ping"));

    drop(states);
    drop(refs);
    drop(stage);
    assert_clean(&ns);
}

#[test]
fn killed_stage_resources_are_removed_by_release() {
    let ns = unique_ns("killed");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_myoflow-ping"))
        .args(["--namespace", &ns, "--stage-name", "victim"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn myoflow-ping");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready");
    assert!(!leftover_files(&ns).unwrap().is_empty());
    child.kill().unwrap(); // SIGKILL: no chance to clean up
    child.wait().unwrap();
    let nodes = list_nodes(&ns).unwrap();
    assert_eq!(nodes.len(), 1);
    assert!(!nodes[0].alive, "{nodes:?}");
    assert!(!leftover_files(&ns).unwrap().is_empty(), "stale resources");

    let release = myoflow_runtime::release_namespace(&ns).unwrap();
    assert_eq!(release.alive_nodes, 0);
    assert_eq!(release.dead_nodes.removed, 1);
    assert!(release.removed_node_counter);
    assert_clean(&ns);
}

/// The socket fd of this process bound to `path` (an iceoryx2 listener's), found through
/// /proc/net/unix (path -> inode) and /proc/self/fd (inode -> fd).
fn socket_fd_bound_to(path: &std::path::Path) -> i32 {
    let table = std::fs::read_to_string("/proc/net/unix").unwrap();
    let want = path.to_string_lossy();
    let inode = table
        .lines()
        .find(|l| l.ends_with(&*want))
        .and_then(|l| l.split_whitespace().nth(6))
        .unwrap_or_else(|| panic!("no unix socket bound to {want}"))
        .to_owned();
    let link = format!("socket:[{inode}]");
    std::fs::read_dir("/proc/self/fd")
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| std::fs::read_link(e.path()).is_ok_and(|l| l.to_string_lossy() == link))
        .and_then(|e| e.file_name().to_string_lossy().parse().ok())
        .unwrap_or_else(|| panic!("no fd of this process is {link}"))
}

/// iceoryx2 0.10 can leave a listener marked "notified" with its socket empty (a notifier
/// that sends while the listener drains); every later notify then sends nothing and the
/// listener's fd never fires. Made here by taking the datagram off the socket behind
/// iceoryx2's back: the stage must still get both samples (the first at its next
/// heartbeat-bounded wake-up, which drains every listener), and the notifications after
/// that wake it again. Without the recovery `wait` never returns; the channel's generous
/// limit only turns that hang into a failure.
#[test]
fn a_notification_lost_in_iceoryx2_does_not_lose_the_input() {
    let ns = unique_ns("lost-notify");
    let (tx, rx) = mpsc::channel();
    let ns2 = ns.clone();
    std::thread::spawn(move || {
        let mut stage = event_stage(&ns2, "consumer");
        let refs = stage
            .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
            .unwrap();
        let input = stage.wake_on(&refs).unwrap();
        let producer = event_stage(&ns2, "producer");
        let out = producer.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
        let files = listener_files(&ns2);
        assert_eq!(files.len(), 1, "{files:?}");
        let fd = socket_fd_bound_to(&files[0]);
        out.publish(&muscle_ref(0)).unwrap();
        let mut byte = [0u8; 32];
        // SAFETY: reading into a local buffer from a socket fd this process owns.
        let n = unsafe { libc::recv(fd, byte.as_mut_ptr().cast(), 32, libc::MSG_DONTWAIT) };
        assert_eq!(
            n, 1,
            "the notification's datagram was on the listener's socket"
        );
        let mut got = Vec::new();
        for cycle in 0..3u64 {
            if cycle > 0 {
                out.publish(&muscle_ref(cycle)).unwrap();
            }
            let wake = stage.wait().unwrap().expect("not stopped");
            assert!(wake.inputs.contains(input), "woken by the input: {wake:?}");
            while let Some(r) = refs.take().unwrap() {
                got.push(r.cycle);
            }
        }
        drop((out, refs, producer, stage));
        tx.send(got).unwrap();
    });
    let got = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the stage never woke for the samples");
    assert_eq!(got, [0, 1, 2]);
    assert_clean(&ns);
}
