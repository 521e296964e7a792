//! Camera frames and what vision makes of them.

use crate::{Header, STEREO_CAMERAS};
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Pixel layout of a frame payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::PixelFormat@v2")]
pub struct PixelFormat(pub u32);

impl PixelFormat {
    /// One byte per pixel, grey.
    pub const GRAY8: Self = Self(1);
    /// Three bytes per pixel, blue-green-red (OpenCV's native order).
    pub const BGR8: Self = Self(2);

    /// Bytes per pixel, or `None` for an unknown format.
    pub const fn bytes_per_pixel(self) -> Option<usize> {
        match self.0 {
            1 => Some(1),
            2 => Some(3),
            _ => None,
        }
    }
}

/// User header of the stereo-frame service, whose payload is a `[u8]` slice holding the
/// left image followed by the right image, each `height * stride` bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::FrameHeader@v2")]
pub struct FrameHeader {
    pub header: Header,
    /// Frame sequence number, starting at 1 (also `header.trace.origin_seq`).
    pub sequence: u64,
    /// Capture time of the exposure, ns on the pipeline clock, per camera.
    pub capture_ns: [u64; STEREO_CAMERAS],
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Bytes per image row (>= width * bytes per pixel).
    pub stride: u32,
    /// Pixel layout of both images.
    pub pixel_format: PixelFormat,
}

impl FrameHeader {
    /// Bytes of one image.
    pub const fn image_bytes(&self) -> usize {
        self.height as usize * self.stride as usize
    }

    /// Bytes of the whole stereo payload.
    pub const fn payload_bytes(&self) -> usize {
        self.image_bytes() * STEREO_CAMERAS
    }
}

/// One tracked object's 3D position as vision saw it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::Observation@v2")]
pub struct Observation {
    /// Position in the robot's base (torso) frame, m. Meaningless when `valid == 0`.
    pub position_m: [f64; 3],
    /// Non-zero when the object was seen in both images and passed the epipolar check.
    pub valid: u32,
    /// Number of cameras the object was detected in (0, 1 or 2).
    pub detections: u32,
    /// Mean reprojection error of the triangulated point, px (lower is better).
    pub reprojection_px: f64,
}

/// Racket and shuttle positions from one stereo frame (triangulation -> modifier).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::Targets@v2")]
pub struct Targets {
    pub header: Header,
    /// Sequence number of the stereo frame these come from.
    pub frame_sequence: u64,
    /// Capture time of that frame, ns (mean of the two cameras).
    pub capture_ns: u64,
    /// Racket face centre, from the AR marker pose and its known offset.
    pub racket: Observation,
    /// Shuttlecock (cork) centre.
    pub shuttle: Observation,
}
