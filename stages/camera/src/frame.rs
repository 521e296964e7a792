//! The stereo payload's layout and the frame header every source fills the same way.

use crate::CameraError;
use myoflow_schema::{FrameHeader, PixelFormat, Trace};

/// Width of one eye image on the wire, px.
pub const EYE_WIDTH: u32 = 960;
/// Height of one eye image on the wire, px.
pub const EYE_HEIGHT: u32 = 540;
/// Bytes per row of one eye image on the wire (BGR8, no padding).
pub const EYE_STRIDE: u32 = EYE_WIDTH * 3;
/// Width of the eye cameras' sensor mode, px; thinned by two to [`EYE_WIDTH`].
pub const SENSOR_WIDTH: u32 = 1920;
/// Height of the eye cameras' sensor mode, px; thinned by two to [`EYE_HEIGHT`].
pub const SENSOR_HEIGHT: u32 = 1080;

/// Geometry of one eye image in the stereo payload (BGR8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
}

impl FrameLayout {
    /// The wire format of the eye cameras: 960x540 BGR8, stride 2880.
    pub const EYES: Self = Self {
        width: EYE_WIDTH,
        height: EYE_HEIGHT,
        stride: EYE_STRIDE,
    };

    /// Unpadded BGR8 of the given size.
    pub const fn bgr8(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            stride: width * 3,
        }
    }

    /// Bytes of one image.
    pub const fn image_bytes(&self) -> usize {
        self.height as usize * self.stride as usize
    }

    /// Bytes of the stereo payload (left then right).
    pub const fn frame_bytes(&self) -> usize {
        2 * self.image_bytes()
    }

    /// The two image halves of `frame`, which must be exactly [`Self::frame_bytes`] long.
    pub(crate) fn halves<'a>(
        &self,
        frame: &'a mut [u8],
    ) -> Result<(&'a mut [u8], &'a mut [u8]), CameraError> {
        if frame.len() != self.frame_bytes() {
            return Err(CameraError::BufferSize {
                expected: self.frame_bytes(),
                got: frame.len(),
                width: self.width,
                height: self.height,
                stride: self.stride,
            });
        }
        Ok(frame.split_at_mut(self.image_bytes()))
    }

    /// Fills the frame fields of `header` and its trace; the trace's capture time is the
    /// earlier of the two cameras', so that ages computed from it never understate.
    pub(crate) fn fill_header(
        &self,
        header: &mut FrameHeader,
        sequence: u64,
        capture_ns: [u64; 2],
    ) {
        header.sequence = sequence;
        header.capture_ns = capture_ns;
        header.width = self.width;
        header.height = self.height;
        header.stride = self.stride;
        header.pixel_format = PixelFormat::BGR8;
        header.header.trace = Trace {
            origin_seq: sequence,
            origin_capture_ns: capture_ns[0].min(capture_ns[1]),
        };
    }
}
