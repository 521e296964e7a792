//! One OpenCV VideoCapture and its preallocated frame: what the v4l2 and file sources share.

use crate::thin::{Fit, write_eye};
use crate::{CameraError, FrameLayout, SENSOR_HEIGHT, SENSOR_WIDTH};
use opencv::core::{CV_8UC3, Mat, Scalar};
use opencv::prelude::*;
use opencv::videoio::{CAP_PROP_POS_MSEC, VideoCapture};

/// A capture device or file for one eye.
pub(crate) struct Eye {
    /// "left" or "right".
    pub camera: &'static str,
    /// The device or file, for messages.
    pub name: String,
    cap: VideoCapture,
    /// Decoded frame, allocated once at the sensor size; OpenCV reuses it while the size
    /// and type stay the same.
    frame: Mat,
}

impl Eye {
    pub fn new(camera: &'static str, name: String) -> Result<Self, CameraError> {
        let cv = |e: opencv::Error| CameraError::Open {
            camera,
            source_name: name.clone(),
            problem: format!("OpenCV: {e}"),
            retry_in_ns: 0,
        };
        let cap = VideoCapture::default().map_err(cv)?;
        let frame = Mat::new_rows_cols_with_default(
            SENSOR_HEIGHT as i32,
            SENSOR_WIDTH as i32,
            CV_8UC3,
            Scalar::all(0.0),
        )
        .map_err(cv)?;
        Ok(Self {
            camera,
            name,
            cap,
            frame,
        })
    }

    pub fn capture_mut(&mut self) -> &mut VideoCapture {
        &mut self.cap
    }

    pub fn is_open(&self) -> bool {
        self.cap.is_opened().unwrap_or(false)
    }

    pub fn close(&mut self) {
        // Releasing a capture that is already closed is a no-op; nothing to report.
        let _ = self.cap.release();
    }

    /// Grabs the next frame (no decode yet); `Err` carries why, for the message.
    pub fn grab(&mut self) -> Result<(), String> {
        match self.cap.grab() {
            Ok(true) => Ok(()),
            Ok(false) => Err("no frame (device gone, or end of the recording)".to_owned()),
            Err(e) => Err(format!("grab failed: {e}")),
        }
    }

    /// The driver's timestamp of the grabbed frame, ms, when it reports one.
    pub fn driver_time_ms(&self) -> Option<f64> {
        self.cap
            .get(CAP_PROP_POS_MSEC)
            .ok()
            .filter(|ms| ms.is_finite() && *ms > 0.0)
    }

    /// Decodes the grabbed frame and writes it into `out` (thinned or copied).
    pub fn retrieve_into(
        &mut self,
        out: &mut [u8],
        layout: FrameLayout,
    ) -> Result<Fit, CameraError> {
        match self.cap.retrieve(&mut self.frame, 0) {
            Ok(true) => {}
            Ok(false) => {
                return Err(self.read_error("the grabbed frame could not be decoded".into()));
            }
            Err(e) => return Err(self.read_error(format!("retrieve failed: {e}"))),
        }
        write_eye(&self.frame, out, layout).map_err(|m| CameraError::FrameSize {
            camera: self.camera,
            source_name: self.name.clone(),
            width: m.width,
            height: m.height,
            cv_type: m.cv_type,
        })
    }

    pub fn read_error(&self, problem: String) -> CameraError {
        CameraError::Read {
            camera: self.camera,
            source_name: self.name.clone(),
            problem,
        }
    }
}
