//! Motion blur of one drawn object over a static background.
//!
//! The object (here the racket) is drawn sharp into the frame together with a coverage
//! mask; this module averages both over `taps` positions along the image displacement of the
//! exposure and composites the result over the background saved from under the object
//! (premultiplied alpha), so only the object smears and the background stays sharp.
//!
//! The cost is taps x object area; to stay inside the frame budget the work is limited to
//! each row's span of covered pixels and the inner loops are compiled for AVX2 when the CPU
//! has it.

use glam::DVec2;

/// Most taps of the blur kernel; longer blurs are sampled with gaps.
pub(crate) const MAX_TAPS: usize = 32;

/// Region of the image the object may touch, px.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Roi {
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
}

/// Buffers sized once for a whole image.
pub(crate) struct BlurScratch {
    /// Coverage mask of the object, full image, 0 or 255.
    pub mask: Vec<u8>,
    /// The frame under the ROI before the object was drawn, ROI-local rows, BGR.
    pub background: Vec<u8>,
    premultiplied: Vec<u8>,
    acc_colour: Vec<u16>,
    acc_alpha: Vec<u16>,
    /// Per ROI row: covered span [lo, hi) of the sharp mask, ROI-local x.
    spans: Vec<(usize, usize)>,
    /// Per ROI row: span of output pixels the blurred object (or the sharp one) touches.
    out_spans: Vec<(usize, usize)>,
    offsets: Vec<(isize, isize)>,
}

impl BlurScratch {
    pub(crate) fn new(width: usize, height: usize) -> Self {
        Self {
            mask: vec![0; width * height],
            background: vec![0; width * height * 3],
            premultiplied: vec![0; width * height * 3],
            acc_colour: vec![0; width * height * 3],
            acc_alpha: vec![0; width * height],
            spans: Vec::with_capacity(height),
            out_spans: Vec::with_capacity(height),
            offsets: Vec::with_capacity(MAX_TAPS),
        }
    }

    /// Saves the frame under `roi` (call before drawing the object) and clears the mask there.
    pub(crate) fn save_background(&mut self, frame: &[u8], width: usize, roi: Roi) {
        let stride = width * 3;
        for y in 0..roi.height {
            let src = &frame[(roi.y0 + y) * stride + roi.x0 * 3..][..roi.width * 3];
            self.background[y * roi.width * 3..][..roi.width * 3].copy_from_slice(src);
            self.mask[(roi.y0 + y) * width + roi.x0..][..roi.width].fill(0);
        }
    }

    /// Replaces the sharp object in `frame` (drawn after [`BlurScratch::save_background`],
    /// its coverage in `mask`) by its average over displacements `-d/2..d/2` (px).
    pub(crate) fn apply(&mut self, frame: &mut [u8], width: usize, roi: Roi, d: DVec2) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { self.apply_avx2(frame, width, roi, d) };
            return;
        }
        self.apply_generic(frame, width, roi, d);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn apply_avx2(&mut self, frame: &mut [u8], width: usize, roi: Roi, d: DVec2) {
        self.apply_generic(frame, width, roi, d);
    }

    #[inline(always)]
    fn apply_generic(&mut self, frame: &mut [u8], width: usize, roi: Roi, d: DVec2) {
        let Roi {
            x0,
            y0,
            width: rw,
            height: rh,
        } = roi;
        let stride = width * 3;
        // Covered span of each row, and premultiplied colour on it.
        self.spans.clear();
        for y in 0..rh {
            let m = &self.mask[(y0 + y) * width + x0..][..rw];
            let span = match m.iter().position(|&a| a != 0) {
                Some(lo) => (lo, rw - m.iter().rev().position(|&a| a != 0).unwrap_or(0)),
                None => (0, 0),
            };
            self.spans.push(span);
            let (lo, hi) = span;
            let f = &frame[(y0 + y) * stride + (x0 + lo) * 3..][..(hi - lo) * 3];
            let p = &mut self.premultiplied[(y * rw + lo) * 3..][..(hi - lo) * 3];
            let m = &m[lo..hi];
            for ((p, f), &a) in p.chunks_exact_mut(3).zip(f.chunks_exact(3)).zip(m) {
                let a = u16::from(a);
                for c in 0..3 {
                    p[c] = ((u16::from(f[c]) * a + 127) / 255) as u8;
                }
            }
        }
        let taps = ((d.length().ceil() as usize) + 1).clamp(2, MAX_TAPS);
        self.offsets.clear();
        for k in 0..taps {
            let t = d * (k as f64 / (taps - 1) as f64 - 0.5);
            self.offsets
                .push((t.x.round() as isize, t.y.round() as isize));
        }
        // Output span of each row: the sharp span (to erase it) joined with every shifted
        // source span; clear the accumulators there.
        self.out_spans.clear();
        for y in 0..rh {
            let (mut lo, mut hi) = self.spans[y];
            if lo >= hi {
                (lo, hi) = (rw, 0);
            }
            for &(ox, oy) in &self.offsets {
                let sy = y as isize - oy;
                if sy < 0 || sy >= rh as isize {
                    continue;
                }
                let (slo, shi) = self.spans[sy as usize];
                if slo >= shi {
                    continue;
                }
                let a = (slo as isize + ox).clamp(0, rw as isize) as usize;
                let b = (shi as isize + ox).clamp(0, rw as isize) as usize;
                if a < b {
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
            }
            let span = if lo < hi { (lo, hi) } else { (0, 0) };
            self.out_spans.push(span);
            self.acc_colour[(y * rw + span.0) * 3..(y * rw + span.1) * 3].fill(0);
            self.acc_alpha[y * rw + span.0..y * rw + span.1].fill(0);
        }
        // Output (x, y) gathers the object drawn at (x - ox, y - oy).
        for &(ox, oy) in &self.offsets {
            for y in 0..rh {
                let sy = y as isize - oy;
                if sy < 0 || sy >= rh as isize {
                    continue;
                }
                let sy = sy as usize;
                let (slo, shi) = self.spans[sy];
                let a = (slo as isize + ox).clamp(0, rw as isize) as usize;
                let b = (shi as isize + ox).clamp(0, rw as isize) as usize;
                if a >= b {
                    continue;
                }
                let n = b - a;
                let sx = (a as isize - ox) as usize;
                let src = &self.premultiplied[(sy * rw + sx) * 3..][..n * 3];
                let dst = &mut self.acc_colour[(y * rw + a) * 3..][..n * 3];
                for (acc, &s) in dst.iter_mut().zip(src) {
                    *acc += u16::from(s);
                }
                let src = &self.mask[(y0 + sy) * width + x0 + sx..][..n];
                let dst = &mut self.acc_alpha[y * rw + a..][..n];
                for (acc, &s) in dst.iter_mut().zip(src) {
                    *acc += u16::from(s);
                }
            }
        }
        // Composite over the saved background. Float multiplies instead of a division per
        // byte: the divisor is not a constant, so it would not be strength-reduced.
        let full = (taps * 255) as f32;
        let inv_full = 1.0 / full;
        for y in 0..rh {
            let (lo, hi) = self.out_spans[y];
            let f = &mut frame[(y0 + y) * stride + (x0 + lo) * 3..][..(hi - lo) * 3];
            let bg = &self.background[(y * rw + lo) * 3..][..(hi - lo) * 3];
            let acc = &self.acc_colour[(y * rw + lo) * 3..][..(hi - lo) * 3];
            let alpha = &self.acc_alpha[y * rw + lo..][..hi - lo];
            for (((f, bg), acc), &a) in f
                .chunks_exact_mut(3)
                .zip(bg.chunks_exact(3))
                .zip(acc.chunks_exact(3))
                .zip(alpha)
            {
                let uncovered = (full - f32::from(a)).max(0.0);
                for c in 0..3 {
                    let v = (f32::from(acc[c]) * 255.0 + f32::from(bg[c]) * uncovered) * inv_full;
                    f[c] = (v + 0.5).min(255.0) as u8;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-pixel white dot on black blurred over 5 px becomes a 5 px line of 1/5 intensity,
    /// and the background beside it stays as it was.
    #[test]
    fn a_dot_becomes_a_line() {
        let (w, h) = (16usize, 5usize);
        let mut frame = vec![0u8; w * h * 3];
        let roi = Roi {
            x0: 2,
            y0: 0,
            width: 12,
            height: h,
        };
        let mut s = BlurScratch::new(w, h);
        s.save_background(&frame, w, roi);
        let (dx, dy) = (7usize, 2usize);
        frame[(dy * w + dx) * 3..][..3].fill(255);
        s.mask[dy * w + dx] = 255;
        s.apply(&mut frame, w, roi, DVec2::new(4.0, 0.0));
        for x in 0..w {
            let v = frame[(dy * w + x) * 3];
            let expected = if (5..=9).contains(&x) { 51 } else { 0 };
            assert_eq!(v, expected, "x = {x}");
        }
        assert!(frame[..dy * w * 3].iter().all(|&v| v == 0));
    }
}
