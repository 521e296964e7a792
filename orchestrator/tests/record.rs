//! Recording: publish a known sequence with the stage runtime, record it, read it back and
//! compare byte for byte (raw frames and PNG frames).

use myoflow::record::{self, FrameRecording, RecordStats, Recorder};
use myoflow_runtime::{Schedule, Stage, StageConfig, bytes_of, leftover_files, slice_bytes};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, Header, MotionEvent, MotionEventKind, MotorCommand, MuscleRef,
    PixelFormat, Service, Trace,
};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn unique(tag: &str) -> (String, PathBuf) {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let ns = format!("rec-{tag}-{}-{n}", std::process::id());
    let path = std::env::temp_dir().join(format!("{ns}.mcap"));
    (ns, path)
}

fn header(seq: u64) -> Header {
    Header {
        tick: seq,
        seq,
        publish_ns: 1_000_000 * seq + 17,
        trace: Trace {
            origin_seq: seq,
            origin_capture_ns: 5 * seq,
        },
    }
}

/// A frame header for `width x height` BGR images with `stride` bytes per row.
fn frame_header(seq: u64, width: u32, height: u32, stride: u32) -> FrameHeader {
    FrameHeader {
        header: header(seq),
        sequence: seq,
        capture_ns: [3_000_000_007 * seq, 3_000_000_009 * seq],
        width,
        height,
        stride,
        pixel_format: PixelFormat::BGR8,
    }
}

/// Bytes that no image codec could guess (PNG must be lossless to give them back).
fn noise(seed: u64, n: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}

/// What was published, as (service, wire bytes), in publish order.
type Published = Vec<(Service, Vec<u8>)>;

/// Publishes muscle refs and motor commands every step, and every 4th step a motion event,
/// corrections and a stereo frame (alternating padded and unpadded rows), polling the
/// recorder as the supervisor would.
fn publish_and_record(
    ns: &str,
    path: &std::path::Path,
    frames: FrameRecording,
) -> (Published, RecordStats) {
    let cfg = |name| StageConfig::new(ns, name, Schedule::Event);
    let src = Stage::new(cfg("source")).expect("source stage");
    let sup = Stage::new(cfg("supervisor")).expect("supervisor stage");
    let mut rec = Recorder::new(&sup, path, frames).expect("recorder");
    let refs = src.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let cmds = src
        .publisher::<MotorCommand>(Service::MotorCommand)
        .unwrap();
    let events = src.publisher::<MotionEvent>(Service::MotionEvent).unwrap();
    let corr = src
        .slice_publisher::<f64, CorrectionsHeader>(Service::Corrections, 64)
        .unwrap();
    let cams = src
        .slice_publisher::<u8, FrameHeader>(Service::StereoFrame, 2 * 40 * 200)
        .unwrap();
    let mut published = Vec::new();
    for step in 1..=40u64 {
        let mut r = MuscleRef::zeroed();
        r.header = header(step);
        r.count = 3;
        r.cycle = step;
        r.length_ref_m[..3].copy_from_slice(&[0.1 * step as f64, -0.2, 1e-9]);
        refs.publish(&r).unwrap();
        published.push((Service::MuscleRef, bytes_of(&r).to_vec()));

        let mut c = MotorCommand::zeroed();
        c.header = header(step);
        c.count = 2;
        c.target_tension_n[..2].copy_from_slice(&[step as f64, 30.0]);
        cmds.publish(&c).unwrap();
        published.push((Service::MotorCommand, bytes_of(&c).to_vec()));

        if step % 4 == 0 {
            let k = step / 4;
            let e = MotionEvent {
                header: header(k),
                kind: MotionEventKind::STARTED,
                trial: k as u32,
                cycles: 100 + k,
                period_ns: 1_000_000,
            };
            events.publish(&e).unwrap();
            published.push((Service::MotionEvent, bytes_of(&e).to_vec()));

            let mut loan = corr.loan(6).unwrap();
            let (h, p) = loan.parts_mut();
            h.header = header(k);
            h.for_trial = k as u32;
            h.muscles = 3;
            h.cycles = 2;
            for (i, v) in p.iter_mut().enumerate() {
                *v = (i as f64 - 2.5) * 1e-3 * k as f64;
            }
            let bytes = [bytes_of(&*h), slice_bytes(p)].concat();
            loan.send().unwrap();
            published.push((Service::Corrections, bytes));

            // Odd frames: rows padded to a stride that is no whole number of pixels.
            let (w, hgt) = (32u32, 20u32);
            let stride = if k % 2 == 1 { w * 3 + 5 } else { w * 3 };
            let fh = frame_header(k, w, hgt, stride);
            let pixels = noise(k, fh.payload_bytes());
            let mut loan = cams.loan(pixels.len()).unwrap();
            *loan.header_mut() = fh;
            loan.payload_mut().copy_from_slice(&pixels);
            loan.send().unwrap();
            if frames != FrameRecording::Off {
                published.push((Service::StereoFrame, [bytes_of(&fh), &pixels[..]].concat()));
            }
        }
        // The frame queue holds 2: poll at least every other frame, like the supervisor.
        if step % 3 == 0 {
            rec.poll().expect("poll");
        }
    }
    let stats = rec.finish().expect("finish");
    drop((refs, cmds, events, corr, cams));
    drop(sup);
    drop(src);
    assert_eq!(leftover_files(ns).unwrap(), Vec::<PathBuf>::new());
    (published, stats)
}

fn check_round_trip(frames: FrameRecording) {
    let (ns, path) = unique(&format!("{frames:?}").to_lowercase());
    let (published, stats) = publish_and_record(&ns, &path, frames);
    assert_eq!(stats.messages, published.len() as u64);
    assert_eq!(stats.lost, 0);
    let recording = record::read(&path).expect("read back");
    assert_eq!(recording.frames, frames);
    for service in [
        Service::MuscleRef,
        Service::MotorCommand,
        Service::MotionEvent,
        Service::Corrections,
        Service::StereoFrame,
    ] {
        let want: Vec<&[u8]> = published
            .iter()
            .filter(|(s, _)| *s == service)
            .map(|(_, b)| &b[..])
            .collect();
        let got: Vec<&[u8]> = recording.of(service).map(|m| &m.bytes[..]).collect();
        assert_eq!(got.len(), want.len(), "{service:?}: message count");
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(g == w, "{service:?} message {i}: bytes differ");
        }
    }
    // Headers: log time and sequence come from the message's own header.
    let r: Vec<MuscleRef> = recording
        .of(Service::MuscleRef)
        .map(|m| m.decode::<MuscleRef>().expect("a MuscleRef"))
        .collect();
    assert_eq!(r.len(), 40);
    for (i, (m, r)) in recording.of(Service::MuscleRef).zip(&r).enumerate() {
        let seq = i as u64 + 1;
        assert_eq!(r.header, header(seq));
        assert_eq!(m.log_time_ns, header(seq).publish_ns);
        assert_eq!(m.sequence as u64, seq);
    }
    let (ch, corr) = recording
        .of(Service::Corrections)
        .nth(1)
        .unwrap()
        .split::<CorrectionsHeader>()
        .unwrap();
    assert_eq!((ch.for_trial, ch.muscles, corr.len()), (2, 3, 6 * 8));

    // The summary and chunk indexes that `mcap info` reads.
    let buf = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&buf)
        .unwrap()
        .expect("a summary section");
    assert!(!summary.chunk_indexes.is_empty());
    let stats = summary.stats.expect("statistics");
    let mcap_messages = published.len() as u64
        + if frames == FrameRecording::Png {
            2 * recording.of(Service::StereoFrame).count() as u64
        } else {
            0
        };
    assert_eq!(stats.message_count, mcap_messages);
    let topics: std::collections::BTreeMap<&str, (&str, &str)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().map_or("", |s| s.name.as_str());
            (c.topic.as_str(), (schema, c.message_encoding.as_str()))
        })
        .collect();
    assert_eq!(
        topics["/muscle_ref"],
        ("myoflow::MuscleRef@v2", "myoflow/raw")
    );
    assert_eq!(
        topics["/corrections"],
        ("myoflow::CorrectionsHeader@v2", "myoflow/raw")
    );
    match frames {
        FrameRecording::Png => {
            assert_eq!(
                topics["/stereo_frame/left"],
                ("foxglove.CompressedImage", "json")
            );
            assert_eq!(
                topics["/stereo_frame/right"],
                ("foxglove.CompressedImage", "json")
            );
            assert!(!topics.contains_key("/stereo_frame"));
        }
        FrameRecording::Raw => {
            assert_eq!(topics["/stereo_frame"].0, "myoflow::FrameHeader@v2");
        }
        FrameRecording::Off => assert!(!topics.keys().any(|t| t.starts_with("/stereo"))),
    }
    let _ = std::fs::remove_file(&path);
}

#[test]
fn raw_recording_round_trips_bit_exact() {
    check_round_trip(FrameRecording::Raw);
}

#[test]
fn png_frames_round_trip_bit_exact() {
    check_round_trip(FrameRecording::Png);
}

#[test]
fn frames_off_records_everything_else() {
    check_round_trip(FrameRecording::Off);
}

#[test]
fn frames_the_recorder_had_no_room_for_are_counted_lost() {
    let (ns, path) = unique("lost");
    let cfg = |name| StageConfig::new(&ns, name, Schedule::Event);
    let src = Stage::new(cfg("camera")).unwrap();
    let sup = Stage::new(cfg("supervisor")).unwrap();
    let mut rec = Recorder::new(&sup, &path, FrameRecording::Raw).unwrap();
    let cams = src
        .slice_publisher::<u8, FrameHeader>(Service::StereoFrame, 2 * 8 * 24)
        .unwrap();
    let send = |k| {
        let fh = frame_header(k, 8, 8, 24);
        let mut loan = cams.loan(fh.payload_bytes()).unwrap();
        *loan.header_mut() = fh;
        loan.send().unwrap();
    };
    send(1);
    rec.poll().unwrap();
    // Five frames between two polls: the recorder's queue keeps the newest two.
    for k in 2..=6 {
        send(k);
    }
    rec.poll().unwrap();
    let stats = rec.finish().unwrap();
    assert_eq!((stats.frames, stats.lost), (3, 3));
    let seqs: Vec<u32> = record::read(&path)
        .unwrap()
        .of(Service::StereoFrame)
        .map(|m| m.sequence)
        .collect();
    assert_eq!(seqs, [1, 5, 6]);
    drop(cams);
    drop(sup);
    drop(src);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn reading_a_file_that_is_no_recording_names_the_file() {
    let (_, path) = unique("bad");
    std::fs::write(&path, b"not an mcap file").unwrap();
    let e = record::read(&path).unwrap_err().to_string();
    assert!(e.contains(&path.display().to_string()), "{e}");
    let _ = std::fs::remove_file(&path);
}

/// Cost of recording full-size 960x540 stereo frames (prints numbers, asserts none):
/// `cargo test -p myoflow --test record -- --ignored --nocapture`. Keeps the files in the
/// temp directory (`MYOFLOW_KEEP_RECORDING=1`) for a look with other MCAP tools.
#[test]
#[ignore]
fn measure_full_size_frames() {
    for frames in [FrameRecording::Raw, FrameRecording::Png] {
        let (ns, path) = unique("measure");
        let cfg = |name| StageConfig::new(&ns, name, Schedule::Event);
        let src = Stage::new(cfg("camera")).unwrap();
        let sup = Stage::new(cfg("supervisor")).unwrap();
        let mut rec = Recorder::new(&sup, &path, frames).unwrap();
        let (w, h) = (960u32, 540u32);
        let cams = src
            .slice_publisher::<u8, FrameHeader>(Service::StereoFrame, (2 * w * h * 3) as usize)
            .unwrap();
        // A smooth picture with some texture, roughly what the fake camera renders.
        let base: Vec<u8> = (0..(2 * w * h * 3) as usize)
            .map(|i| {
                let px = i / 3 % w as usize;
                let row = i / 3 / w as usize;
                ((px / 4 + row / 3) as u8)
                    ^ if (px / 16 + row / 16) % 7 == 0 {
                        0x40
                    } else {
                        0
                    }
            })
            .collect();
        let n = 30u64;
        let mut poll_s = 0.0f64;
        let t0 = std::time::Instant::now();
        for k in 1..=n {
            // At the camera's 30 Hz, so the writer thread's backlog is what it would be.
            let due = std::time::Duration::from_micros(33_333 * k);
            std::thread::sleep(due.saturating_sub(t0.elapsed()));
            let fh = frame_header(k, w, h, w * 3);
            let mut loan = cams.loan(base.len()).unwrap();
            *loan.header_mut() = fh;
            loan.payload_mut().copy_from_slice(&base);
            loan.send().unwrap();
            let t = std::time::Instant::now();
            rec.poll().unwrap();
            poll_s += t.elapsed().as_secs_f64();
        }
        let stats = rec.finish().unwrap();
        let total = t0.elapsed().as_secs_f64();
        let size = std::fs::metadata(&path).unwrap().len();
        println!(
            "{frames:?}: {n} frames at 30 Hz, poll {:.2} ms/frame (supervisor thread), \
             finish {:.1} ms after the last frame, {:.2} MB/frame on disk, lost {}",
            poll_s * 1e3 / n as f64,
            (total - n as f64 / 30.0) * 1e3,
            size as f64 / n as f64 / 1e6,
            stats.lost
        );
        let back = record::read(&path).unwrap();
        assert_eq!(back.of(Service::StereoFrame).count() as u64, n);
        if std::env::var_os("MYOFLOW_KEEP_RECORDING").is_some() {
            println!("kept {}", path.display());
        } else {
            let _ = std::fs::remove_file(&path);
        }
        drop(cams);
        drop(sup);
        drop(src);
    }
}
