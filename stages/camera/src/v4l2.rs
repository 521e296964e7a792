//! The robot's two eye cameras through OpenCV's V4L2 backend: 1920x1080 MJPG at 30 fps,
//! thinned to 960x540 into the payload.
//!
//! A camera that cannot be opened or stops delivering frames is closed and reported as an
//! error value; the next capture after a back-off (doubling from [`FIRST_RETRY_NS`] up to
//! [`MAX_RETRY_NS`] while attempts keep failing) tries to open it again. Nothing here
//! sleeps or reads a clock: the back-off runs on the `now_ns` the caller passes.

use crate::video::Eye;
use crate::{
    CameraError, CaptureStatus, Device, FrameLayout, FrameSource, SENSOR_HEIGHT, SENSOR_WIDTH,
};
use myoflow_schema::FrameHeader;
use opencv::prelude::*;
use opencv::videoio::{
    CAP_PROP_BUFFERSIZE, CAP_PROP_FOURCC, CAP_PROP_FPS, CAP_PROP_FRAME_HEIGHT,
    CAP_PROP_FRAME_WIDTH, CAP_V4L2,
};

/// Back-off before the first reopen attempt after a failure, ns.
pub const FIRST_RETRY_NS: u64 = 250_000_000;
/// Longest back-off between reopen attempts, ns.
pub const MAX_RETRY_NS: u64 = 4_000_000_000;
/// Frame rate requested from the cameras, Hz.
const FPS: f64 = 30.0;
/// `MJPG` as a V4L2 fourcc: the only format UVC cameras deliver 1080p at 30 fps in.
const FOURCC_MJPG: i32 =
    (b'M' as i32) | ((b'J' as i32) << 8) | ((b'P' as i32) << 16) | ((b'G' as i32) << 24);
/// Driver timestamps further than this behind `now_ns` are not on the pipeline clock.
const DRIVER_TIME_MAX_AGE_NS: u64 = 1_000_000_000;
/// Driver timestamps further than this ahead of `now_ns` are not on the pipeline clock.
const DRIVER_TIME_MAX_LEAD_NS: u64 = 2_000_000;

/// Reopen bookkeeping of one camera.
#[derive(Debug, Clone, Copy)]
struct Reopen {
    /// Pipeline time before which no attempt is made, ns.
    next_attempt_ns: u64,
    /// Back-off applied after the next failed attempt, ns.
    delay_ns: u64,
    /// Open attempts made so far.
    attempts: u64,
}

impl Reopen {
    const FRESH: Self = Self {
        next_attempt_ns: 0,
        delay_ns: FIRST_RETRY_NS,
        attempts: 0,
    };
}

/// Two V4L2 cameras. Capture timestamps: the driver's buffer timestamp
/// (`CAP_PROP_POS_MSEC`, CLOCK_MONOTONIC for UVC cameras) when it lies within a second
/// before `now_ns`, which holds when the pipeline clock is CLOCK_MONOTONIC (real-time
/// mode); otherwise `now_ns`, i.e. when the frame reached the stage.
pub struct V4l2Source {
    devices: [Device; 2],
    eyes: [Eye; 2],
    reopen: [Reopen; 2],
    layout: FrameLayout,
    sequence: u64,
}

impl V4l2Source {
    /// Opens nothing yet: the first capture opens both devices.
    pub fn new(left: Device, right: Device) -> Result<Self, CameraError> {
        Ok(Self {
            eyes: [
                Eye::new("left", left.to_string())?,
                Eye::new("right", right.to_string())?,
            ],
            devices: [left, right],
            reopen: [Reopen::FRESH; 2],
            layout: FrameLayout::EYES,
            sequence: 0,
        })
    }

    /// Open attempts per camera (left, right) so far.
    pub fn open_attempts(&self) -> [u64; 2] {
        [self.reopen[0].attempts, self.reopen[1].attempts]
    }

    /// Whether each camera (left, right) is open now.
    pub fn is_open(&self) -> [bool; 2] {
        [self.eyes[0].is_open(), self.eyes[1].is_open()]
    }

    /// Opens camera `i` if it is closed and its back-off has passed.
    fn ensure_open(&mut self, i: usize, now_ns: u64) -> Result<(), CameraError> {
        let eye = &mut self.eyes[i];
        if eye.is_open() {
            return Ok(());
        }
        let r = &mut self.reopen[i];
        if now_ns < r.next_attempt_ns {
            return Err(CameraError::Unavailable {
                camera: eye.camera,
                source_name: eye.name.clone(),
                retry_at_ns: r.next_attempt_ns,
            });
        }
        r.attempts += 1;
        match open_device(eye, &self.devices[i]) {
            Ok(()) => {
                r.delay_ns = FIRST_RETRY_NS;
                Ok(())
            }
            Err(problem) => {
                eye.close();
                let delay = r.delay_ns;
                r.next_attempt_ns = now_ns.saturating_add(delay);
                r.delay_ns = (2 * delay).min(MAX_RETRY_NS);
                Err(CameraError::Open {
                    camera: eye.camera,
                    source_name: eye.name.clone(),
                    problem,
                    retry_in_ns: delay,
                })
            }
        }
    }

    /// Camera `i` stopped delivering: close it and try again after the first back-off.
    fn lost(&mut self, i: usize, now_ns: u64) {
        self.eyes[i].close();
        self.reopen[i].next_attempt_ns = now_ns.saturating_add(FIRST_RETRY_NS);
        self.reopen[i].delay_ns = (2 * FIRST_RETRY_NS).min(MAX_RETRY_NS);
    }

    fn stamp(&self, i: usize, now_ns: u64) -> u64 {
        let Some(ms) = self.eyes[i].driver_time_ms() else {
            return now_ns;
        };
        let ns = (ms * 1e6).round();
        if !(0.0..1.8e19).contains(&ns) {
            return now_ns;
        }
        let ns = ns as u64;
        let plausible = ns <= now_ns.saturating_add(DRIVER_TIME_MAX_LEAD_NS)
            && now_ns.saturating_sub(ns) <= DRIVER_TIME_MAX_AGE_NS;
        if plausible { ns } else { now_ns }
    }
}

/// Opens `device` with the V4L2 backend in 1920x1080 MJPG at 30 fps (falling back to what
/// the camera offers if that is 960x540); `Err` says why not.
fn open_device(eye: &mut Eye, device: &Device) -> Result<(), String> {
    let cap = eye.capture_mut();
    let opened = match device {
        Device::Index(i) => {
            let index = i32::try_from(*i).map_err(|_| format!("index {i} is too large"))?;
            cap.open(index, CAP_V4L2)
        }
        Device::Path(p) => cap.open_file(p.as_os_str(), CAP_V4L2),
    };
    match opened {
        Ok(true) => {}
        Ok(false) => {
            return Err(
                "OpenCV's V4L2 backend could not open it (no such device, not a capture \
                 device, or busy)"
                    .to_owned(),
            );
        }
        Err(e) => return Err(format!("OpenCV: {e}")),
    }
    // Format before size: V4L2 lists sizes per pixel format. A failed `set` shows up in
    // the size check below; a refused buffer count only costs latency.
    let _ = cap.set(CAP_PROP_FOURCC, f64::from(FOURCC_MJPG));
    let _ = cap.set(CAP_PROP_FRAME_WIDTH, f64::from(SENSOR_WIDTH));
    let _ = cap.set(CAP_PROP_FRAME_HEIGHT, f64::from(SENSOR_HEIGHT));
    let _ = cap.set(CAP_PROP_FPS, FPS);
    // One driver buffer: the newest frame, not one queued a few frames ago.
    let _ = cap.set(CAP_PROP_BUFFERSIZE, 1.0);
    let w = cap.get(CAP_PROP_FRAME_WIDTH).unwrap_or(0.0);
    let h = cap.get(CAP_PROP_FRAME_HEIGHT).unwrap_or(0.0);
    let (sw, sh) = (f64::from(SENSOR_WIDTH), f64::from(SENSOR_HEIGHT));
    let (ew, eh) = (sw / 2.0, sh / 2.0);
    if (w, h) != (sw, sh) && (w, h) != (ew, eh) {
        return Err(format!(
            "it delivers {w}x{h}, not {sw}x{sh} MJPG (nor {ew}x{eh})"
        ));
    }
    Ok(())
}

impl FrameSource for V4l2Source {
    fn layout(&self) -> FrameLayout {
        self.layout
    }

    fn capture(
        &mut self,
        now_ns: u64,
        frame: &mut [u8],
        header: &mut FrameHeader,
    ) -> Result<CaptureStatus, CameraError> {
        let layout = self.layout;
        let (left, right) = layout.halves(frame)?;
        // Both get their attempt even when the left one fails, so both are reported in turn
        // and neither waits for the other's back-off.
        let opened = [self.ensure_open(0, now_ns), self.ensure_open(1, now_ns)];
        for r in opened {
            r?;
        }
        // Grab both before decoding either: the pair is as close in time as the bus allows.
        for i in 0..2 {
            if let Err(problem) = self.eyes[i].grab() {
                self.lost(i, now_ns);
                return Err(self.eyes[i].read_error(format!(
                    "{problem}; closed, reopening in {FIRST_RETRY_NS} ns"
                )));
            }
        }
        let capture_ns = [self.stamp(0, now_ns), self.stamp(1, now_ns)];
        self.eyes[0].retrieve_into(left, layout)?;
        self.eyes[1].retrieve_into(right, layout)?;
        self.sequence += 1;
        layout.fill_header(header, self.sequence, capture_ns);
        Ok(CaptureStatus::Frame)
    }
}
