//! Recording every message of a pipeline into an MCAP file, and reading it back.
//!
//! One MCAP channel per data service, topic `/<service suffix>`, whose messages are the exact
//! wire bytes (`repr(C)`, little endian; for slices the user header's bytes, then the slice's)
//! so that a replay is bit-exact. With [`FrameRecording::Png`] stereo frames go instead as
//! `foxglove.CompressedImage` (lossless PNG, JSON encoding) on `/stereo_frame/left` and
//! `/stereo_frame/right`, plus their raw `FrameHeader` on `/stereo_frame/header`; [`read`]
//! reassembles the exact wire bytes from the three.
//!
//! The supervisor's loop only drains the subscribers and copies each sample once into a
//! reusable batch buffer; a writer thread encodes PNGs and writes the file, so neither PNG
//! compression nor disk latency stalls the supervisor. Batches come back to a small pool:
//! after warm-up the recording path allocates nothing but the PNG encoder's output.

use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use mcap::records::MessageHeader;
use myoflow_runtime::{
    Element, Keep, Message, Qos, SliceSubscriber, Stage, Subscriber, bytes_of, slice_bytes,
};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, MotionEvent, MotorCommand, MuscleRef, MuscleState,
    SensorReading, Service, Targets, WorldState,
};
use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use opencv::{core, imgcodecs};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TryRecvError, channel, sync_channel};
use std::thread::JoinHandle;

/// How stereo frames are recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FrameRecording {
    /// Not at all (the frames are 3.1 MB each, ~95 MB/s at 30 Hz raw).
    Off,
    /// Raw wire bytes on `/stereo_frame` (bit-exact, large).
    Raw,
    /// Lossless PNG images that Foxglove shows, plus the raw header (bit-exact on [`read`]).
    Png,
}

/// Why recording or reading a recording failed; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("recording {path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        source: std::io::Error,
    },
    #[error("recording {path}: MCAP {action}: {source}")]
    Mcap {
        path: PathBuf,
        action: &'static str,
        source: mcap::McapError,
    },
    #[error("recording {path}: service {service:?}: {source}")]
    Port {
        path: PathBuf,
        service: Service,
        source: myoflow_runtime::Error,
    },
    #[error("recording {path}: PNG of stereo frame {sequence}: {detail}")]
    Png {
        path: PathBuf,
        sequence: u64,
        detail: String,
    },
    #[error("recording {path}: {problem}")]
    Format { path: PathBuf, problem: String },
    #[error("recording {path}: the writer thread stopped unexpectedly")]
    WriterGone { path: PathBuf },
}

impl RecordError {
    /// `map_err` adapter for an MCAP failure on `path` while doing `action`.
    fn mcap<'a>(path: &'a Path, action: &'static str) -> impl Fn(mcap::McapError) -> Self + 'a {
        move |source| Self::Mcap {
            path: path.to_owned(),
            action,
            source,
        }
    }

    /// `map_err` adapter for a failure of the recorder's port on `service`.
    fn port(path: &Path, service: Service) -> impl Fn(myoflow_runtime::Error) -> Self + '_ {
        move |source| Self::Port {
            path: path.to_owned(),
            service,
            source,
        }
    }

    /// `map_err` adapter for an I/O failure on `path` while doing `action`.
    fn io<'a>(path: &'a Path, action: &'static str) -> impl Fn(std::io::Error) -> Self + 'a {
        move |source| Self::Io {
            path: path.to_owned(),
            action,
            source,
        }
    }
}

/// Counts since the recording started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordStats {
    /// Messages recorded (a stereo frame counts once), count.
    pub messages: u64,
    /// Wire bytes recorded (before PNG compression), bytes.
    pub bytes: u64,
    /// Stereo frames recorded, count.
    pub frames: u64,
    /// Messages lost before the recorder saw them (gaps in `header.seq`: the recorder's
    /// queue overflowed because `poll` ran too rarely), count.
    pub lost: u64,
}

/// Target size of a batch of small messages handed to the writer, bytes.
const BATCH_BYTES: usize = 256 * 1024;
/// Batches in flight at most (one holds at most one frame): bounds memory to a few frames.
const MAX_BATCHES: usize = 6;
/// MCAP message encoding of the raw channels.
const RAW_ENCODING: &str = "myoflow/raw";

/// Where a batch entry goes.
#[derive(Debug, Clone, Copy)]
enum Target {
    /// Written as is to this channel.
    Channel(u16),
    /// A stereo frame to split into header + two PNG images.
    PngFrame,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    target: Target,
    sequence: u32,
    log_time: u64,
    start: usize,
    end: usize,
}

/// Messages copied out of shared memory, in drain order.
#[derive(Default)]
struct Batch {
    data: Vec<u8>,
    entries: Vec<Entry>,
}

/// One fixed-size service: its subscriber and its channel.
struct Pod<T: Message> {
    sub: Subscriber<T>,
    channel: u16,
    last_seq: u64,
}

/// One slice service.
struct Slice<E: Element, H: Message> {
    sub: SliceSubscriber<E, H>,
    target: Target,
    last_seq: u64,
}

/// Counts the samples missing between `last` and `seq` (a smaller `seq` is a restarted
/// publisher, not a loss).
fn gap(last: &mut u64, seq: u64) -> u64 {
    let lost = if *last != 0 && seq > *last + 1 {
        seq - *last - 1
    } else {
        0
    };
    *last = seq;
    lost
}

/// The channels of PNG frames.
#[derive(Debug, Clone, Copy)]
struct PngChannels {
    header: u16,
    left: u16,
    right: u16,
}

/// Records every data service of a pipeline into an MCAP file.
pub struct Recorder {
    path: PathBuf,
    muscle_ref: Pod<MuscleRef>,
    motor_command: Pod<MotorCommand>,
    sensor_reading: Pod<SensorReading>,
    muscle_state: Pod<MuscleState>,
    world_state: Pod<WorldState>,
    targets: Pod<Targets>,
    motion_event: Pod<MotionEvent>,
    frames: Option<Slice<u8, FrameHeader>>,
    corrections: Slice<f64, CorrectionsHeader>,
    batch: Batch,
    jobs: Option<SyncSender<Batch>>,
    free: Receiver<Batch>,
    batches: usize,
    writer: Option<JoinHandle<Result<(), RecordError>>>,
    stats: RecordStats,
}

/// A short text description of a raw channel's layout (the MCAP schema data).
fn describe<T: ZeroCopySend>(payload: Option<&str>) -> (String, String) {
    // SAFETY: type_name only reads the name the schema's derive attached.
    let name = unsafe { <T as ZeroCopySend>::type_name() }.to_owned();
    let mut text = format!(
        "{name}: #[repr(C)], little endian, no padding, {} bytes (see the myoflow-schema \
         crate, schema version {})",
        size_of::<T>(),
        myoflow_schema::SCHEMA_VERSION
    );
    if let Some(e) = payload {
        text.push_str(&format!(
            "; message = these header bytes followed by a [{e}] slice payload"
        ));
    }
    (name, text)
}

const COMPRESSED_IMAGE_SCHEMA: &str = r#"{"title":"foxglove.CompressedImage","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"data":{"type":"string","contentEncoding":"base64"},"format":{"type":"string"}}}"#;

impl Recorder {
    /// Subscribes (Keep::All, the deepest queue each service allows) to every data service
    /// of the pipeline on `stage` and starts the file.
    ///
    /// The subscribers count toward each service's `max_subscribers`: with frames, the
    /// stereo-frame service needs room for the recorder beside triangulation and any monitor.
    pub fn new(stage: &Stage, path: &Path, frames: FrameRecording) -> Result<Self, RecordError> {
        let mcap_err = |action| RecordError::mcap(path, action);
        let file = File::create(path).map_err(RecordError::io(path, "create file"))?;
        let mut w = mcap::WriteOptions::new()
            .profile("myoflow")
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(mcap_err("start file"))?;
        let meta = BTreeMap::new();
        let mut raw = |service: Service, (name, text): (String, String)| {
            let schema = w
                .add_schema(&name, "myoflow/layout", text.as_bytes())
                .map_err(mcap_err("add schema"))?;
            w.add_channel(
                schema,
                &format!("/{}", service.suffix()),
                RAW_ENCODING,
                &meta,
            )
            .map_err(mcap_err("add channel"))
        };
        let channels = [
            raw(Service::MuscleRef, describe::<MuscleRef>(None))?,
            raw(Service::MotorCommand, describe::<MotorCommand>(None))?,
            raw(Service::SensorReading, describe::<SensorReading>(None))?,
            raw(Service::MuscleState, describe::<MuscleState>(None))?,
            raw(Service::WorldState, describe::<WorldState>(None))?,
            raw(Service::Targets, describe::<Targets>(None))?,
            raw(Service::MotionEvent, describe::<MotionEvent>(None))?,
            raw(
                Service::Corrections,
                describe::<CorrectionsHeader>(Some("f64")),
            )?,
        ];
        let (frame_target, png) = match frames {
            FrameRecording::Off => (None, None),
            FrameRecording::Raw => {
                let ch = raw(Service::StereoFrame, describe::<FrameHeader>(Some("u8")))?;
                (Some(Target::Channel(ch)), None)
            }
            FrameRecording::Png => {
                let (name, text) = describe::<FrameHeader>(None);
                let hs = w
                    .add_schema(&name, "myoflow/layout", text.as_bytes())
                    .map_err(mcap_err("add schema"))?;
                let header = w
                    .add_channel(hs, "/stereo_frame/header", RAW_ENCODING, &meta)
                    .map_err(mcap_err("add channel"))?;
                let is = w
                    .add_schema(
                        "foxglove.CompressedImage",
                        "jsonschema",
                        COMPRESSED_IMAGE_SCHEMA.as_bytes(),
                    )
                    .map_err(mcap_err("add schema"))?;
                let mut image = |topic| {
                    w.add_channel(is, topic, "json", &meta)
                        .map_err(mcap_err("add channel"))
                };
                let left = image("/stereo_frame/left")?;
                let right = image("/stereo_frame/right")?;
                (
                    Some(Target::PngFrame),
                    Some(PngChannels {
                        header,
                        left,
                        right,
                    }),
                )
            }
        };

        let port = |service| RecordError::port(path, service);
        fn pod<T: Message>(
            stage: &Stage,
            service: Service,
            channel: u16,
        ) -> Result<Pod<T>, myoflow_runtime::Error> {
            Ok(Pod {
                sub: stage.subscriber(service, Keep::All(Qos::of(service).max_buffer))?,
                channel,
                last_seq: 0,
            })
        }
        fn slice<E: Element, H: Message>(
            stage: &Stage,
            service: Service,
            target: Target,
        ) -> Result<Slice<E, H>, myoflow_runtime::Error> {
            Ok(Slice {
                sub: stage.slice_subscriber(service, Keep::All(Qos::of(service).max_buffer))?,
                target,
                last_seq: 0,
            })
        }
        let [
            c_ref,
            c_cmd,
            c_sens,
            c_state,
            c_world,
            c_targets,
            c_event,
            c_corr,
        ] = channels;
        let frames = match frame_target {
            Some(t) => {
                Some(slice(stage, Service::StereoFrame, t).map_err(port(Service::StereoFrame))?)
            }
            None => None,
        };
        let (jobs_tx, jobs_rx) = sync_channel::<Batch>(MAX_BATCHES);
        let (free_tx, free_rx) = channel::<Batch>();
        let thread_path = path.to_owned();
        let writer = std::thread::Builder::new()
            .name("myoflow-record".into())
            .spawn(move || write_loop(w, jobs_rx, free_tx, png, &thread_path))
            .map_err(RecordError::io(path, "start the writer thread"))?;
        Ok(Recorder {
            path: path.to_owned(),
            muscle_ref: pod(stage, Service::MuscleRef, c_ref).map_err(port(Service::MuscleRef))?,
            motor_command: pod(stage, Service::MotorCommand, c_cmd)
                .map_err(port(Service::MotorCommand))?,
            sensor_reading: pod(stage, Service::SensorReading, c_sens)
                .map_err(port(Service::SensorReading))?,
            muscle_state: pod(stage, Service::MuscleState, c_state)
                .map_err(port(Service::MuscleState))?,
            world_state: pod(stage, Service::WorldState, c_world)
                .map_err(port(Service::WorldState))?,
            targets: pod(stage, Service::Targets, c_targets).map_err(port(Service::Targets))?,
            motion_event: pod(stage, Service::MotionEvent, c_event)
                .map_err(port(Service::MotionEvent))?,
            frames,
            corrections: slice(stage, Service::Corrections, Target::Channel(c_corr))
                .map_err(port(Service::Corrections))?,
            batch: Batch::default(),
            jobs: Some(jobs_tx),
            free: free_rx,
            batches: 1,
            writer: Some(writer),
            stats: RecordStats::default(),
        })
    }

    /// Drains every subscriber into the file (call at least every 10 ms in real time; after
    /// every tick in lockstep). Messages keep their publish order per service; log_time =
    /// header.publish_ns. Blocks only when the writer thread is several batches behind.
    pub fn poll(&mut self) -> Result<RecordStats, RecordError> {
        self.drain_pod(Service::MuscleRef)?;
        self.drain_pod(Service::MotorCommand)?;
        self.drain_pod(Service::SensorReading)?;
        self.drain_pod(Service::MuscleState)?;
        self.drain_pod(Service::WorldState)?;
        self.drain_pod(Service::Targets)?;
        self.drain_pod(Service::MotionEvent)?;
        self.drain_corrections()?;
        self.drain_frames()?;
        if !self.batch.entries.is_empty() {
            self.send_batch()?;
        }
        Ok(self.stats)
    }

    /// Drains what is left, writes the summary and the chunk indexes, closes the file.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        self.poll()?;
        self.jobs = None;
        self.join()?;
        Ok(self.stats)
    }

    fn drain_pod(&mut self, service: Service) -> Result<(), RecordError> {
        fn drain<T: Message>(
            pod: &mut Pod<T>,
            batch: &mut Batch,
            stats: &mut RecordStats,
        ) -> Result<bool, myoflow_runtime::Error> {
            // Drain at most one queue's worth per call, so a batch stays bounded.
            while batch.data.len() < BATCH_BYTES {
                let Some(sample) = pod.sub.take()? else {
                    return Ok(false);
                };
                let h = sample.header().copied().unwrap_or_default();
                stats.lost += gap(&mut pod.last_seq, h.seq);
                push(
                    batch,
                    Target::Channel(pod.channel),
                    &h,
                    &[bytes_of(&*sample)],
                );
                stats.messages += 1;
                stats.bytes += size_of::<T>() as u64;
            }
            Ok(true)
        }
        loop {
            let (batch, stats) = (&mut self.batch, &mut self.stats);
            let more = match service {
                Service::MuscleRef => drain(&mut self.muscle_ref, batch, stats),
                Service::MotorCommand => drain(&mut self.motor_command, batch, stats),
                Service::SensorReading => drain(&mut self.sensor_reading, batch, stats),
                Service::MuscleState => drain(&mut self.muscle_state, batch, stats),
                Service::WorldState => drain(&mut self.world_state, batch, stats),
                Service::Targets => drain(&mut self.targets, batch, stats),
                Service::MotionEvent => drain(&mut self.motion_event, batch, stats),
                _ => Ok(false),
            }
            .map_err(RecordError::port(&self.path, service))?;
            if !more {
                return Ok(());
            }
            self.send_batch()?;
        }
    }

    fn drain_corrections(&mut self) -> Result<(), RecordError> {
        loop {
            let s = &mut self.corrections;
            let sample = s
                .sub
                .take()
                .map_err(RecordError::port(&self.path, Service::Corrections))?;
            let Some(sample) = sample else {
                return Ok(());
            };
            let h = sample.header().header;
            self.stats.lost += gap(&mut s.last_seq, h.seq);
            let parts = [bytes_of(sample.header()), slice_bytes(sample.payload())];
            push(&mut self.batch, s.target, &h, &parts);
            self.stats.messages += 1;
            self.stats.bytes += (parts[0].len() + parts[1].len()) as u64;
            drop(sample);
            if self.batch.data.len() >= BATCH_BYTES {
                self.send_batch()?;
            }
        }
    }

    fn drain_frames(&mut self) -> Result<(), RecordError> {
        loop {
            let Some(s) = &mut self.frames else {
                return Ok(());
            };
            let sample = s
                .sub
                .take()
                .map_err(RecordError::port(&self.path, Service::StereoFrame))?;
            let Some(sample) = sample else {
                return Ok(());
            };
            let h = sample.header().header;
            self.stats.lost += gap(&mut s.last_seq, h.seq);
            // The one copy of the frame on the recording path: shared memory -> batch.
            let parts = [bytes_of(sample.header()), sample.payload()];
            push(&mut self.batch, s.target, &h, &parts);
            self.stats.messages += 1;
            self.stats.frames += 1;
            self.stats.bytes += (parts[0].len() + parts[1].len()) as u64;
            // Return the sample to the camera before waiting on the writer.
            drop(sample);
            self.send_batch()?;
        }
    }

    /// Hands the current batch to the writer and takes an empty one from the pool (or a new
    /// one while fewer than [`MAX_BATCHES`] exist; else waits for the writer).
    fn send_batch(&mut self) -> Result<(), RecordError> {
        let next = match self.free.try_recv() {
            Ok(b) => b,
            Err(TryRecvError::Empty) if self.batches < MAX_BATCHES => {
                self.batches += 1;
                Batch::default()
            }
            Err(_) => match self.free.recv() {
                Ok(b) => b,
                Err(_) => return Err(self.writer_failure()),
            },
        };
        let full = std::mem::replace(&mut self.batch, next);
        let sent = self.jobs.as_ref().map(|j| j.send(full));
        match sent {
            Some(Ok(())) => Ok(()),
            _ => Err(self.writer_failure()),
        }
    }

    /// The writer thread's own error (it stopped early).
    fn writer_failure(&mut self) -> RecordError {
        self.jobs = None;
        match self.join() {
            Err(e) => e,
            Ok(()) => RecordError::WriterGone {
                path: self.path.clone(),
            },
        }
    }

    fn join(&mut self) -> Result<(), RecordError> {
        match self.writer.take() {
            Some(h) => h.join().unwrap_or(Err(RecordError::WriterGone {
                path: self.path.clone(),
            })),
            None => Ok(()),
        }
    }
}

impl Drop for Recorder {
    /// Closes the file even when `finish` was not called (an error path of the supervisor).
    fn drop(&mut self) {
        self.jobs = None;
        let _ = self.join();
    }
}

/// Appends one message made of `parts` (header bytes, then payload bytes) to `batch`.
fn push(batch: &mut Batch, target: Target, h: &myoflow_schema::Header, parts: &[&[u8]]) {
    let start = batch.data.len();
    for p in parts {
        batch.data.extend_from_slice(p);
    }
    batch.entries.push(Entry {
        target,
        sequence: h.seq as u32,
        log_time: h.publish_ns,
        start,
        end: batch.data.len(),
    });
}

/// The writer thread: writes batches in order, returns them to the pool, closes the file.
fn write_loop(
    mut w: mcap::Writer<BufWriter<File>>,
    jobs: Receiver<Batch>,
    free: Sender<Batch>,
    png: Option<PngChannels>,
    path: &Path,
) -> Result<(), RecordError> {
    let mcap_err = |action| RecordError::mcap(path, action);
    let mut encoder = PngEncoder::default();
    for mut batch in jobs {
        for e in &batch.entries {
            let data = &batch.data[e.start..e.end];
            let header = |channel_id| MessageHeader {
                channel_id,
                sequence: e.sequence,
                log_time: e.log_time,
                publish_time: e.log_time,
            };
            match (e.target, png) {
                (Target::Channel(ch), _) => w
                    .write_to_known_channel(&header(ch), data)
                    .map_err(mcap_err("write message"))?,
                (Target::PngFrame, Some(ch)) => {
                    let (fh_bytes, pixels) = data.split_at(size_of::<FrameHeader>());
                    let fh =
                        read_pod::<FrameHeader>(fh_bytes).ok_or_else(|| RecordError::Format {
                            path: path.to_owned(),
                            problem: "short stereo frame header".into(),
                        })?;
                    w.write_to_known_channel(&header(ch.header), fh_bytes)
                        .map_err(mcap_err("write message"))?;
                    for (cam, (channel, name)) in [(ch.left, "left"), (ch.right, "right")]
                        .into_iter()
                        .enumerate()
                    {
                        let json = encoder.encode(&fh, pixels, cam, name).map_err(|detail| {
                            RecordError::Png {
                                path: path.to_owned(),
                                sequence: fh.sequence,
                                detail,
                            }
                        })?;
                        w.write_to_known_channel(&header(channel), json)
                            .map_err(mcap_err("write message"))?;
                    }
                }
                (Target::PngFrame, None) => {}
            }
        }
        batch.data.clear();
        batch.entries.clear();
        // The recorder may be gone already (finishing): then the batch is simply dropped.
        let _ = free.send(batch);
    }
    w.finish().map_err(mcap_err("write summary"))?;
    let mut out = w.into_inner();
    out.flush().map_err(RecordError::io(path, "flush"))
}

/// A schema value from its wire bytes (`None` if too short).
fn read_pod<T: Message>(bytes: &[u8]) -> Option<T> {
    (bytes.len() >= size_of::<T>()).then(|| {
        // SAFETY: schema types are plain numbers without padding, so any bytes are a valid
        // value; read_unaligned because the bytes have no alignment guarantee.
        unsafe { bytes.as_ptr().cast::<T>().read_unaligned() }
    })
}

/// How one camera image of a frame is laid out for PNG: `rows x cols` pixels of
/// `channels` bytes covering the whole stride, so that row padding survives the round trip.
fn png_layout(fh: &FrameHeader) -> Result<(i32, i32, i32), String> {
    let stride = fh.stride as usize;
    let (cols, channels) = match fh.pixel_format.bytes_per_pixel() {
        Some(bpp) if stride % bpp == 0 => (stride / bpp, bpp),
        _ => (stride, 1),
    };
    let typ = match channels {
        1 => core::CV_8UC1,
        3 => core::CV_8UC3,
        n => return Err(format!("{n} bytes per pixel has no PNG form")),
    };
    let rows = i32::try_from(fh.height).map_err(|_| "height too large".to_owned())?;
    let cols = i32::try_from(cols).map_err(|_| "stride too large".to_owned())?;
    Ok((rows, cols, typ))
}

/// Reused buffers for PNG + base64 + JSON.
#[derive(Default)]
struct PngEncoder {
    png: Vector<u8>,
    text: String,
    json: Vec<u8>,
}

impl PngEncoder {
    /// The `foxglove.CompressedImage` JSON of camera `cam` of a stereo frame.
    fn encode(
        &mut self,
        fh: &FrameHeader,
        pixels: &[u8],
        cam: usize,
        name: &str,
    ) -> Result<&[u8], String> {
        let image_bytes = fh.image_bytes();
        if pixels.len() < 2 * image_bytes {
            return Err(format!(
                "payload of {} bytes is shorter than two {image_bytes}-byte images",
                pixels.len()
            ));
        }
        let image = &pixels[cam * image_bytes..(cam + 1) * image_bytes];
        let (rows, cols, typ) = png_layout(fh)?;
        // SAFETY: `image` holds exactly rows * cols * channels bytes (one stride per row);
        // the Mat only reads them and is dropped before `image`'s borrow ends.
        let mat = unsafe {
            Mat::new_rows_cols_with_data_unsafe(
                rows,
                cols,
                typ,
                image.as_ptr().cast_mut().cast(),
                core::Mat_AUTO_STEP,
            )
        }
        .map_err(|e| format!("wrapping the image: {e}"))?;
        // Level 1: lossless either way; faster compression keeps up with 30 Hz.
        let params: Vector<i32> = [imgcodecs::IMWRITE_PNG_COMPRESSION, 1]
            .into_iter()
            .collect();
        let ok = imgcodecs::imencode(".png", &mat, &mut self.png, &params)
            .map_err(|e| format!("encoding: {e}"))?;
        drop(mat);
        if !ok {
            return Err("OpenCV could not encode the image".into());
        }
        self.text.clear();
        base64::encode_into(self.png.as_slice(), &mut self.text);
        let t = fh.capture_ns[cam];
        self.json.clear();
        let _ = write!(
            self.json,
            r#"{{"timestamp":{{"sec":{},"nsec":{}}},"frame_id":"{name}","format":"png","data":""#,
            t / 1_000_000_000,
            t % 1_000_000_000
        );
        self.json.extend_from_slice(self.text.as_bytes());
        self.json.extend_from_slice(b"\"}");
        Ok(&self.json)
    }
}

/// Decodes one `foxglove.CompressedImage` JSON back into the exact image bytes.
fn decode_png(fh: &FrameHeader, json: &[u8]) -> Result<Vec<u8>, String> {
    #[derive(serde::Deserialize)]
    struct Compressed {
        format: String,
        data: String,
    }
    let c: Compressed = serde_json::from_slice(json).map_err(|e| format!("JSON: {e}"))?;
    if c.format != "png" {
        return Err(format!("format {:?} is not png", c.format));
    }
    let png = base64::decode(&c.data).ok_or("bad base64 data")?;
    let mat = imgcodecs::imdecode(&Vector::<u8>::from_slice(&png), imgcodecs::IMREAD_UNCHANGED)
        .map_err(|e| format!("decoding: {e}"))?;
    let (rows, cols, typ) = png_layout(fh)?;
    if mat.rows() != rows || mat.cols() != cols || mat.typ() != typ {
        return Err(format!(
            "decoded image is {}x{} type {}, the header says {rows}x{cols} type {typ}",
            mat.rows(),
            mat.cols(),
            mat.typ()
        ));
    }
    let bytes = mat.data_bytes().map_err(|e| format!("image bytes: {e}"))?;
    Ok(bytes.to_vec())
}

/// One recorded message: its service and its exact wire bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    pub service: Service,
    /// The publisher's `header.seq`, truncated to 32 bits (MCAP's sequence field).
    pub sequence: u32,
    /// The message's `header.publish_ns`, ns on the pipeline clock.
    pub log_time_ns: u64,
    /// Header bytes then payload bytes, as on the wire.
    pub bytes: Vec<u8>,
}

impl RecordedMessage {
    /// The message as a fixed-size schema type `T` (`None` if the sizes differ).
    pub fn decode<T: Message>(&self) -> Option<T> {
        (self.bytes.len() == size_of::<T>())
            .then(|| read_pod(&self.bytes))
            .flatten()
    }

    /// A slice message's user header `H` and payload bytes.
    pub fn split<H: Message>(&self) -> Option<(H, &[u8])> {
        let h = read_pod::<H>(&self.bytes)?;
        Some((h, &self.bytes[size_of::<H>()..]))
    }
}

/// A whole recording, in file order (which is publish order within each service).
#[derive(Debug, Clone)]
pub struct Recording {
    /// How frames were recorded (Off when the file has no frame channel).
    pub frames: FrameRecording,
    pub messages: Vec<RecordedMessage>,
}

impl Recording {
    /// The messages of one service, in order.
    pub fn of(&self, service: Service) -> impl Iterator<Item = &RecordedMessage> {
        self.messages.iter().filter(move |m| m.service == service)
    }
}

/// Reads a recording (the whole file into memory) for replay and tests.
pub fn read(path: &Path) -> Result<Recording, RecordError> {
    let format = |problem: String| RecordError::Format {
        path: path.to_owned(),
        problem,
    };
    let mcap_err = |action| RecordError::mcap(path, action);
    let buf = std::fs::read(path).map_err(RecordError::io(path, "read file"))?;
    let by_topic: BTreeMap<String, Service> = Service::ALL
        .iter()
        .map(|&s| (format!("/{}", s.suffix()), s))
        .collect();
    let mut frames = FrameRecording::Off;
    let mut messages = Vec::new();
    // A PNG frame in progress: its header message and the images decoded so far.
    let mut pending: Option<(RecordedMessage, FrameHeader)> = None;
    for m in mcap::MessageStream::new(&buf).map_err(mcap_err("open"))? {
        let m = m.map_err(mcap_err("read message"))?;
        let topic = m.channel.topic.clone();
        let topic = topic.as_str();
        let (sequence, log_time_ns) = (m.sequence, m.log_time);
        let recorded = |service, bytes: Vec<u8>| RecordedMessage {
            service,
            sequence,
            log_time_ns,
            bytes,
        };
        match topic {
            "/stereo_frame/header" => {
                frames = FrameRecording::Png;
                if pending.is_some() {
                    return Err(format(format!(
                        "stereo frame {} has no right image",
                        m.sequence
                    )));
                }
                let fh = read_pod::<FrameHeader>(&m.data)
                    .ok_or_else(|| format("short stereo frame header".into()))?;
                let mut msg = recorded(Service::StereoFrame, m.data.to_vec());
                msg.bytes.reserve(fh.payload_bytes());
                pending = Some((msg, fh));
            }
            "/stereo_frame/left" | "/stereo_frame/right" => {
                let right = topic.ends_with("right");
                let Some((mut msg, fh)) = pending.take() else {
                    return Err(format(format!("image {} without its header", m.sequence)));
                };
                let expected = size_of::<FrameHeader>() + if right { fh.image_bytes() } else { 0 };
                if msg.bytes.len() != expected {
                    return Err(format(format!(
                        "stereo frame {}: images out of order",
                        fh.sequence
                    )));
                }
                let img = decode_png(&fh, &m.data).map_err(|e| RecordError::Png {
                    path: path.to_owned(),
                    sequence: fh.sequence,
                    detail: e,
                })?;
                msg.bytes.extend_from_slice(&img);
                if right {
                    messages.push(msg);
                } else {
                    pending = Some((msg, fh));
                }
            }
            _ => {
                let Some(&service) = by_topic.get(topic) else {
                    continue;
                };
                if service == Service::StereoFrame {
                    frames = FrameRecording::Raw;
                }
                messages.push(recorded(service, m.data.into_owned()));
            }
        }
    }
    if pending.is_some() {
        return Err(format("the last stereo frame is incomplete".into()));
    }
    // Frame channels without messages still tell how frames were recorded.
    if frames == FrameRecording::Off
        && let Ok(Some(summary)) = mcap::Summary::read(&buf)
    {
        for c in summary.channels.values() {
            match c.topic.as_str() {
                "/stereo_frame" => frames = FrameRecording::Raw,
                "/stereo_frame/header" => frames = FrameRecording::Png,
                _ => {}
            }
        }
    }
    Ok(Recording { frames, messages })
}

/// Standard base64 (RFC 4648, with padding): what JSON-encoded `bytes` fields use.
mod base64 {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

    pub(super) fn encode_into(data: &[u8], out: &mut String) {
        out.reserve(data.len().div_ceil(3) * 4);
        for chunk in data.chunks(3) {
            let b = [
                chunk[0],
                chunk.get(1).copied().unwrap_or(0),
                chunk.get(2).copied().unwrap_or(0),
            ];
            let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
            for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
                if i <= chunk.len() {
                    out.push(ALPHABET[(n >> shift) as usize & 63] as char);
                } else {
                    out.push('=');
                }
            }
        }
    }

    pub(super) fn decode(text: &str) -> Option<Vec<u8>> {
        let bytes = text.as_bytes();
        if bytes.len() % 4 != 0 {
            return None;
        }
        let value = |c: u8| -> Option<u32> {
            Some(match c {
                b'A'..=b'Z' => c - b'A',
                b'a'..=b'z' => c - b'a' + 26,
                b'0'..=b'9' => c - b'0' + 52,
                b'+' => 62,
                b'/' => 63,
                _ => return None,
            } as u32)
        };
        let mut out = Vec::with_capacity(bytes.len() / 4 * 3);
        for (k, q) in bytes.chunks(4).enumerate() {
            let last = k + 1 == bytes.len() / 4;
            let pad = if last {
                q.iter().rev().take_while(|&&c| c == b'=').count()
            } else {
                0
            };
            if pad > 2 {
                return None;
            }
            let mut n = 0u32;
            for &c in &q[..4 - pad] {
                n = n << 6 | value(c)?;
            }
            n <<= 6 * pad as u32;
            let b = n.to_be_bytes();
            out.extend_from_slice(&b[1..4 - pad]);
        }
        Some(out)
    }

    #[cfg(test)]
    mod tests {
        #[test]
        fn round_trips_every_length() {
            for len in 0..20u8 {
                let data: Vec<u8> = (0..len).map(|i| i.wrapping_mul(37) ^ 0xa5).collect();
                let mut s = String::new();
                super::encode_into(&data, &mut s);
                assert_eq!(super::decode(&s).as_deref(), Some(&data[..]), "{s}");
            }
            let mut s = String::new();
            super::encode_into(b"foobar", &mut s);
            assert_eq!(s, "Zm9vYmFy");
            s.clear();
            super::encode_into(b"fo", &mut s);
            assert_eq!(s, "Zm8=");
        }
    }
}
