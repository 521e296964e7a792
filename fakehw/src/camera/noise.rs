//! Sensor noise from a precomputed table.
//!
//! Drawing 1.5 million Gaussian samples per image would cost more than the rest of the
//! rendering together; instead one table of approximately Gaussian values is generated at
//! start-up and each frame adds a window of it starting at a seeded random offset. Consecutive
//! frames therefore see shifted copies of the same pattern, which no stage can exploit
//! (vision does not correlate noise across frames) and which keeps frames reproducible.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Extra table length beyond one image, so that offsets have room to vary, bytes.
const SLACK: usize = 1 << 16;

pub(crate) struct NoiseTable {
    values: Vec<i8>,
    image_bytes: usize,
    rng: ChaCha8Rng,
}

impl NoiseTable {
    /// Table for images of `image_bytes` bytes with noise of standard deviation `sigma`
    /// (grey levels); the same seed gives the same table and the same offset sequence.
    pub(crate) fn new(image_bytes: usize, sigma: f64, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let len = image_bytes + SLACK;
        let mut values = Vec::with_capacity(len);
        // Irwin-Hall with four uniform bytes: mean 510, standard deviation ~147.5.
        let scale = sigma / (4.0f64 * (256.0 * 256.0 - 1.0) / 12.0).sqrt();
        while values.len() < len {
            let r = rng.next_u32().to_le_bytes();
            let sum: f64 = r.iter().map(|&b| f64::from(b)).sum();
            let v = ((sum - 510.0) * scale).round().clamp(-127.0, 127.0);
            values.push(v as i8);
        }
        Self {
            values,
            image_bytes,
            rng,
        }
    }

    /// Adds the next window of noise to `image` (saturating).
    pub(crate) fn apply(&mut self, image: &mut [u8]) {
        let offset = (self.rng.next_u32() as usize) % SLACK;
        let n = image.len().min(self.image_bytes);
        let window = &self.values[offset..offset + n];
        for (px, &noise) in image[..n].iter_mut().zip(window) {
            *px = px.saturating_add_signed(noise);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_requested_spread_and_no_bias() {
        let t = NoiseTable::new(200_000, 3.0, 1);
        let n = t.values.len() as f64;
        let mean = t.values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = t
            .values
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((var.sqrt() - 3.0).abs() < 0.1, "sigma {}", var.sqrt());
    }
}
