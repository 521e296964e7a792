//! What the motor boards report: the encoder's wire length and the tension sensor.
//!
//! Quantisation rounds to the nearest multiple of the resolution (the encoder counts, the
//! ADC codes); the tension sensor adds seeded Gaussian noise before quantising, and it is
//! not clipped at zero, because a load cell around zero load reads both signs.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// `v` rounded to the nearest multiple of `resolution` (0: unchanged).
#[inline]
pub fn quantise(v: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        (v / resolution).round() * resolution
    } else {
        v
    }
}

/// Two independent standard normal samples (Box-Muller). Always draws exactly two u64s, so
/// the generator's position depends only on how many samples were taken.
#[inline]
pub fn normal_pair(rng: &mut ChaCha8Rng) -> (f64, f64) {
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

/// Fills `out` with N(0, std^2) samples, N; draws nothing when `std_n` is 0.
pub fn fill_noise(rng: &mut ChaCha8Rng, std_n: f64, out: &mut [f64]) {
    if std_n == 0.0 {
        out.fill(0.0);
        return;
    }
    for pair in out.chunks_mut(2) {
        let (a, b) = normal_pair(rng);
        pair[0] = a * std_n;
        if let Some(x) = pair.get_mut(1) {
            *x = b * std_n;
        }
    }
}
