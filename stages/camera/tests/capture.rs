//! The VideoCapture sources: recorded image sequences through the file source (thinning,
//! copying, end of stream, looping) and the v4l2 source's handling of a missing camera;
//! and the pipeline-file syntax of the source configuration.

use common::empty_header;
use myoflow_camera::{
    CameraError, CaptureStatus, Device, FIRST_RETRY_NS, FileSource, FrameLayout, FrameSource,
    MAX_RETRY_NS, SourceConfig, V4l2Source, open,
};
use myoflow_schema::PixelFormat;
use opencv::core::{CV_8UC3, Mat, Scalar, Vector};
use opencv::imgcodecs;
use opencv::prelude::*;
use std::path::{Path, PathBuf};

mod common;

/// A scratch directory for this test process and test.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("myoflow-camera-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The recorded pixel (x, y) of `frame` of camera `eye`: every pixel distinct, so a thinning
/// that takes the wrong pixel or row cannot pass.
fn pattern(eye: usize, frame: usize, x: usize, y: usize) -> [u8; 3] {
    [
        (x & 0xff) as u8,
        (y & 0xff) as u8,
        ((x >> 8) + 8 * (y >> 8) + 50 * eye + 70 * frame) as u8,
    ]
}

fn write_sequence(dir: &Path, eye: usize, frames: usize, w: usize, h: usize) -> PathBuf {
    let name = ["left", "right"][eye];
    for f in 0..frames {
        let mut m =
            Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC3, Scalar::all(0.0)).unwrap();
        for (i, px) in m.data_bytes_mut().unwrap().chunks_exact_mut(3).enumerate() {
            px.copy_from_slice(&pattern(eye, f, i % w, i / w));
        }
        let params: Vector<i32> = [imgcodecs::IMWRITE_PNG_COMPRESSION, 1]
            .into_iter()
            .collect();
        let path = dir.join(format!("{name}_{f:04}.png"));
        assert!(imgcodecs::imwrite(path.to_str().unwrap(), &m, &params).unwrap());
    }
    dir.join(format!("{name}_%04d.png"))
}

/// Checks both halves of `buf` against frame `frame` of the pattern, sampled every `step`
/// source pixels (2: thinned, 1: copied).
fn assert_frame(buf: &[u8], frame: usize, step: usize) {
    let l = FrameLayout::EYES;
    let (w, h) = (l.width as usize, l.height as usize);
    for (eye, img) in buf.chunks_exact(l.image_bytes()).enumerate() {
        for y in 0..h {
            for x in 0..w {
                let i = y * l.stride as usize + 3 * x;
                let want = pattern(eye, frame, step * x, step * y);
                assert_eq!(
                    img[i..i + 3],
                    want,
                    "eye {eye} frame {frame}: output pixel ({x}, {y})"
                );
            }
        }
    }
}

#[test]
fn file_source_thins_1080p_sequences_to_every_other_pixel_and_ends() {
    let dir = Scratch::new("thin");
    let left = write_sequence(&dir.0, 0, 3, 1920, 1080);
    let right = write_sequence(&dir.0, 1, 3, 1920, 1080);
    let mut src = FileSource::new(&left, &right, false).unwrap();
    assert!(!src.wants_world());
    let mut buf = vec![0u8; src.layout().frame_bytes()];
    let mut header = empty_header();
    for f in 0..3 {
        let now = 1_000 + f as u64 * 33_333_333;
        assert_eq!(
            src.capture(now, &mut buf, &mut header).unwrap(),
            CaptureStatus::Frame
        );
        assert_frame(&buf, f, 2);
        assert_eq!(header.sequence, f as u64 + 1);
        assert_eq!(header.capture_ns, [now; 2]);
        assert_eq!(
            (header.width, header.height, header.stride),
            (960, 540, 2880)
        );
        assert_eq!(header.pixel_format, PixelFormat::BGR8);
        assert_eq!(header.header.trace.origin_seq, f as u64 + 1);
        assert_eq!(header.header.trace.origin_capture_ns, now);
    }
    for _ in 0..2 {
        assert_eq!(
            src.capture(0, &mut buf, &mut header).unwrap(),
            CaptureStatus::EndOfStream
        );
    }
    assert!(src.ended());
    assert_eq!(header.sequence, 3);
}

#[test]
fn file_source_loops_and_copies_540p() {
    let dir = Scratch::new("loop");
    let config = SourceConfig::File {
        left: write_sequence(&dir.0, 0, 2, 960, 540),
        right: write_sequence(&dir.0, 1, 2, 960, 540),
        loop_: true,
    };
    let mut src = open(&config).unwrap();
    let mut buf = vec![0u8; src.layout().frame_bytes()];
    let mut header = empty_header();
    for k in 0..5 {
        assert_eq!(
            src.capture(k, &mut buf, &mut header).unwrap(),
            CaptureStatus::Frame
        );
        assert_frame(&buf, k as usize % 2, 1);
        assert_eq!(
            header.sequence,
            k + 1,
            "sequence numbers keep counting over loops"
        );
    }
}

#[test]
fn file_source_errors_name_the_recording() {
    let dir = Scratch::new("errors");
    let left = write_sequence(&dir.0, 0, 1, 640, 480);
    let right = write_sequence(&dir.0, 1, 1, 640, 480);
    let mut src = FileSource::new(&left, &right, false).unwrap();
    let mut buf = vec![0u8; src.layout().frame_bytes()];
    let err = src.capture(0, &mut buf, &mut empty_header()).unwrap_err();
    assert!(
        matches!(
            err,
            CameraError::FrameSize {
                camera: "left",
                width: 640,
                height: 480,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("left_%04d.png"), "{err}");

    let missing = dir.0.join("nothing.mp4");
    let err = FileSource::new(&missing, &right, false)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("left") && err.contains("nothing.mp4"), "{err}");
    let err = FileSource::new(&left, &dir.0.join("r_%04d.png"), false)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("right") && err.contains("r_%04d.png"), "{err}");
}

#[test]
fn missing_v4l2_camera_is_an_error_and_is_retried_after_a_back_off() {
    let left = Device::Path(PathBuf::from("/dev/video-myoflow-missing"));
    let mut src = V4l2Source::new(left, Device::Index(250)).unwrap();
    let mut buf = vec![0u8; src.layout().frame_bytes()];
    let mut header = empty_header();
    assert_eq!(
        src.open_attempts(),
        [0, 0],
        "nothing opens before the first capture"
    );

    let err = src.capture(0, &mut buf, &mut header).unwrap_err();
    assert!(
        matches!(err, CameraError::Open { camera: "left", retry_in_ns, .. } if retry_in_ns == FIRST_RETRY_NS)
    );
    let msg = err.to_string();
    assert!(
        msg.contains("left camera /dev/video-myoflow-missing") && msg.contains("cannot open"),
        "{msg}"
    );
    assert_eq!(src.open_attempts(), [1, 1], "both cameras are tried");

    // Within the back-off: reported, not retried.
    let err = src
        .capture(FIRST_RETRY_NS - 1, &mut buf, &mut header)
        .unwrap_err();
    assert!(
        matches!(err, CameraError::Unavailable { retry_at_ns, .. } if retry_at_ns == FIRST_RETRY_NS),
        "{err}"
    );
    assert_eq!(src.open_attempts(), [1, 1]);

    // After it: retried, and the back-off doubles up to its cap.
    let mut t = FIRST_RETRY_NS;
    let mut delay = 2 * FIRST_RETRY_NS;
    for attempt in 2..=8 {
        let err = src.capture(t, &mut buf, &mut header).unwrap_err();
        match err {
            CameraError::Open { retry_in_ns, .. } => assert_eq!(retry_in_ns, delay),
            e => panic!("attempt {attempt}: {e}"),
        }
        assert_eq!(src.open_attempts(), [attempt, attempt]);
        t += delay;
        delay = (2 * delay).min(MAX_RETRY_NS);
    }
    assert_eq!(delay, MAX_RETRY_NS);
    assert_eq!(src.is_open(), [false, false]);

    // A wrong buffer is refused before any device is touched.
    let err = src.capture(t, &mut buf[1..], &mut header).unwrap_err();
    assert!(matches!(err, CameraError::BufferSize { .. }));
    assert_eq!(src.open_attempts(), [8, 8]);
    assert_eq!(header.sequence, 0, "no frame, no header");
}

#[test]
fn source_config_reads_from_pipeline_toml() {
    let parse = |s: &str| toml::from_str::<SourceConfig>(s);
    assert_eq!(
        parse("source = \"fake\"\ncalibration = \"c.yaml\"\nrobot = \"r.toml\"\n").unwrap(),
        SourceConfig::Fake {
            calibration: "c.yaml".into(),
            robot: "r.toml".into(),
            seed: 1,
            motion_blur: false,
        }
    );
    assert_eq!(
        parse("source = \"v4l2\"\nleft = \"/dev/video0\"\nright = 2\n").unwrap(),
        SourceConfig::V4l2 {
            left: Device::Path("/dev/video0".into()),
            right: Device::Index(2),
        }
    );
    assert_eq!(
        parse("source = \"file\"\nleft = \"l.mp4\"\nright = \"r.mp4\"\nloop = true\n").unwrap(),
        SourceConfig::File {
            left: "l.mp4".into(),
            right: "r.mp4".into(),
            loop_: true,
        }
    );
    let err = parse("source = \"file\"\nleft = \"l\"\nright = \"r\"\nloops = true\n").unwrap_err();
    assert!(err.to_string().contains("loops"), "{err}");
    assert!(parse("source = \"usb\"\n").is_err());
}
