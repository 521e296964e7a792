//! One eye image from an OpenCV frame into its half of the payload: thinned by two (every
//! other pixel of every other row, starting at the top-left pixel) from the 1920x1080 sensor
//! mode, or copied as is from 960x540 footage.
//!
//! This is the one copy of the camera path: the driver's decoded frame has to be moved into
//! the loaned sample somehow, and thinning while moving costs no more than moving. It is a
//! plain strided loop rather than `cv::resize(INTER_NEAREST)` so that the picked pixels do
//! not depend on how OpenCV was built (IPP, OpenCL) and no OpenCV worker threads compete with
//! the pipeline's pinned stages.

use crate::FrameLayout;
use opencv::core::{CV_8UC3, Mat};
use opencv::prelude::*;

/// How the image was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Fit {
    /// Source twice the layout's size: every other pixel and row.
    Thinned,
    /// Source of the layout's size: copied.
    Copied,
}

/// The source frame does not fit: its size and OpenCV type, for the error message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Mismatch {
    pub width: i32,
    pub height: i32,
    pub cv_type: i32,
}

/// Writes `src` into `out` (one image of `layout`, `out.len() == layout.image_bytes()`).
pub(crate) fn write_eye(src: &Mat, out: &mut [u8], layout: FrameLayout) -> Result<Fit, Mismatch> {
    let (w, h) = (src.cols(), src.rows());
    let mismatch = Mismatch {
        width: w,
        height: h,
        cv_type: src.typ(),
    };
    if src.typ() != CV_8UC3 || !src.is_continuous() || out.len() != layout.image_bytes() {
        return Err(mismatch);
    }
    let Ok(bytes) = src.data_bytes() else {
        return Err(mismatch);
    };
    let (lw, lh) = (layout.width as i32, layout.height as i32);
    let src_stride = w as usize * 3;
    if (w, h) == (2 * lw, 2 * lh) {
        thin(bytes, src_stride, out, layout);
        Ok(Fit::Thinned)
    } else if (w, h) == (lw, lh) {
        copy(bytes, src_stride, out, layout);
        Ok(Fit::Copied)
    } else {
        Err(mismatch)
    }
}

/// Pixel (x, y) of the output is pixel (2x, 2y) of the source. Sizes checked by the caller.
fn thin(src: &[u8], src_stride: usize, out: &mut [u8], layout: FrameLayout) {
    let row = layout.width as usize * 3;
    for (y, dst) in out.chunks_exact_mut(layout.stride as usize).enumerate() {
        let start = 2 * y * src_stride;
        let src_row = &src[start..start + 2 * row];
        for (d, s) in dst[..row].chunks_exact_mut(3).zip(src_row.chunks_exact(6)) {
            d.copy_from_slice(&s[..3]);
        }
    }
}

fn copy(src: &[u8], src_stride: usize, out: &mut [u8], layout: FrameLayout) {
    let row = layout.width as usize * 3;
    for (dst, s) in out
        .chunks_exact_mut(layout.stride as usize)
        .zip(src.chunks_exact(src_stride))
    {
        dst[..row].copy_from_slice(&s[..row]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{CV_8UC1, Scalar};

    fn pattern(w: i32, h: i32) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0)).unwrap();
        let bytes = m.data_bytes_mut().unwrap();
        for (i, px) in bytes.chunks_exact_mut(3).enumerate() {
            let (x, y) = (i % w as usize, i / w as usize);
            px.copy_from_slice(&[x as u8, y as u8, ((x >> 8) + 8 * (y >> 8)) as u8]);
        }
        m
    }

    #[test]
    fn thinning_takes_even_pixels_of_even_rows() {
        let layout = FrameLayout::bgr8(6, 4);
        let src = pattern(12, 8);
        let mut out = vec![0u8; layout.image_bytes()];
        assert_eq!(write_eye(&src, &mut out, layout), Ok(Fit::Thinned));
        for y in 0..4 {
            for x in 0..6 {
                let i = (y * 6 + x) * 3;
                assert_eq!(
                    &out[i..i + 3],
                    &[(2 * x) as u8, (2 * y) as u8, 0],
                    "({x},{y})"
                );
            }
        }
    }

    #[test]
    fn same_size_is_copied_and_others_are_refused() {
        let layout = FrameLayout::bgr8(6, 4);
        let src = pattern(6, 4);
        let mut out = vec![0u8; layout.image_bytes()];
        assert_eq!(write_eye(&src, &mut out, layout), Ok(Fit::Copied));
        assert_eq!(out, src.data_bytes().unwrap());
        let odd = pattern(7, 4);
        assert_eq!(
            write_eye(&odd, &mut out, layout).unwrap_err().width,
            7,
            "a 7-px-wide frame fits neither way"
        );
        let grey = Mat::new_rows_cols_with_default(8, 12, CV_8UC1, Scalar::all(0.0)).unwrap();
        assert!(write_eye(&grey, &mut out, layout).is_err());
    }
}
