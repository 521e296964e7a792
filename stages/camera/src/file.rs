//! Recorded stereo footage: two videos, or two image sequences (`dir/left_%04d.png`), read
//! through the same OpenCV VideoCapture path as the cameras and thinned or copied the same
//! way.
//!
//! Recordings are replayed on the pipeline clock: both capture times are the `now_ns` of
//! the call (a file's own timestamps count from its start, not on the pipeline clock).

use crate::video::Eye;
use crate::{CameraError, CaptureStatus, FrameLayout, FrameSource};
use myoflow_schema::FrameHeader;
use opencv::prelude::*;
use opencv::videoio::CAP_ANY;
use std::path::{Path, PathBuf};

/// A pair of recordings, frame n of the left with frame n of the right.
pub struct FileSource {
    paths: [PathBuf; 2],
    eyes: [Eye; 2],
    loop_: bool,
    ended: bool,
    /// Frames delivered since the recordings were (re)opened.
    frames_this_pass: u64,
    layout: FrameLayout,
    sequence: u64,
}

impl FileSource {
    /// Opens both recordings now; an error names the one that cannot be read.
    pub fn new(left: &Path, right: &Path, loop_: bool) -> Result<Self, CameraError> {
        let mut eyes = [
            Eye::new("left", left.display().to_string())?,
            Eye::new("right", right.display().to_string())?,
        ];
        let paths = [left.to_owned(), right.to_owned()];
        for (eye, path) in eyes.iter_mut().zip(&paths) {
            open_file(eye, path)?;
        }
        Ok(Self {
            paths,
            eyes,
            loop_,
            ended: false,
            frames_this_pass: 0,
            layout: FrameLayout::EYES,
            sequence: 0,
        })
    }

    /// Whether a non-looping source has delivered its last frame.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Grabs the next pair: `Ok(false)` when either recording has no next frame.
    fn grab_pair(&mut self) -> bool {
        self.eyes.iter_mut().all(|eye| eye.grab().is_ok())
    }

    fn rewind(&mut self) -> Result<(), CameraError> {
        for (eye, path) in self.eyes.iter_mut().zip(&self.paths) {
            eye.close();
            open_file(eye, path)?;
        }
        self.frames_this_pass = 0;
        Ok(())
    }
}

fn open_file(eye: &mut Eye, path: &Path) -> Result<(), CameraError> {
    let (camera, source_name) = (eye.camera, eye.name.clone());
    let open_err = |problem: String| CameraError::Open {
        camera,
        source_name: source_name.clone(),
        problem,
        retry_in_ns: 0,
    };
    // A name with a printf pattern is an image sequence; anything else must exist.
    let pattern = path.to_string_lossy().contains('%');
    if !pattern && !path.exists() {
        return Err(open_err("no such file".to_owned()));
    }
    match eye.capture_mut().open_file(path.as_os_str(), CAP_ANY) {
        Ok(true) => Ok(()),
        Ok(false) => Err(open_err(if pattern {
            "no image of the sequence could be read (first index 0..4 missing, or not images)"
                .to_owned()
        } else {
            "no OpenCV backend can read it (not a video or image, or a codec is missing)".to_owned()
        })),
        Err(e) => Err(open_err(format!("OpenCV: {e}"))),
    }
}

impl FrameSource for FileSource {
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
        if self.ended {
            return Ok(CaptureStatus::EndOfStream);
        }
        if !self.grab_pair() {
            // The shorter recording decides where a pass ends. A recording without a single
            // frame would loop forever without output: that is an end too.
            if !self.loop_ || self.frames_this_pass == 0 {
                self.ended = true;
                return Ok(CaptureStatus::EndOfStream);
            }
            self.rewind()?;
            if !self.grab_pair() {
                self.ended = true;
                return Ok(CaptureStatus::EndOfStream);
            }
        }
        self.eyes[0].retrieve_into(left, layout)?;
        self.eyes[1].retrieve_into(right, layout)?;
        self.frames_this_pass += 1;
        self.sequence += 1;
        layout.fill_header(header, self.sequence, [now_ns; 2]);
        Ok(CaptureStatus::Frame)
    }
}
