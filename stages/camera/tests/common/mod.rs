//! Shared fixtures of the camera stage's tests.

use myoflow_schema::{FrameHeader, Header, PixelFormat};

/// A header for a source to fill: every field zero, so a field the source forgets shows.
pub fn empty_header() -> FrameHeader {
    FrameHeader {
        header: Header::ZERO,
        sequence: 0,
        capture_ns: [0; 2],
        width: 0,
        height: 0,
        stride: 0,
        pixel_format: PixelFormat(0),
    }
}
