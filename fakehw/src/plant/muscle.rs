//! One muscle unit: motor reeling the wire, nonlinear elastic element in series, and the
//! motor board's inner tension loop.
//!
//! The wire length L (what the encoder reads, the L of Eq. 2) is the motor's state; the
//! elastic element sits between the wire and the tendon path of length l_true(q), so its
//! stretch is x = l_true(q) - L - slack. The board drives the wire at a speed proportional
//! to the tension error, so a stretched muscle (T above target) pays wire out and a slack
//! one reels it in: with Eq. 2 on top, the joint sees the controller's k in series with
//! the elastic element.

use super::config::{ElasticConfig, MotorConfig};

/// Static tension of the elastic element at stretch `x_m` (m), N, before damping and
/// saturation: k1 x + k2 x^2 for x > 0, else 0.
#[inline]
pub fn spring_tension(e: &ElasticConfig, x_m: f64) -> f64 {
    if x_m > 0.0 {
        e.k1_n_per_m * x_m + e.k2_n_per_m2 * x_m * x_m
    } else {
        0.0
    }
}

/// The stretch (m) at which the static spring carries `tension_n` (N, >= 0): the inverse
/// of [`spring_tension`].
pub fn stretch_for(e: &ElasticConfig, tension_n: f64) -> f64 {
    let t = tension_n.max(0.0);
    if e.k2_n_per_m2 > 0.0 {
        let (a, b) = (e.k2_n_per_m2, e.k1_n_per_m);
        // Root of a x^2 + b x - t = 0 in the cancellation-free form.
        2.0 * t / (b + (b * b + 4.0 * a * t).sqrt())
    } else {
        t / e.k1_n_per_m
    }
}

/// Tension of the element, N: spring plus damping on the stretch rate `x_rate_m_per_s`
/// (m/s), never negative (a wire cannot push), at most `cap_n` (N), and zero whenever the
/// element is not stretched.
#[inline]
pub fn element_tension(e: &ElasticConfig, x_m: f64, x_rate_m_per_s: f64, cap_n: f64) -> f64 {
    if x_m > 0.0 {
        (spring_tension(e, x_m) + e.damping_n_s_per_m * x_rate_m_per_s).clamp(0.0, cap_n)
    } else {
        0.0
    }
}

/// Wire speed the board commands, m/s (positive pays out, lengthening L): proportional to
/// how far the tension exceeds its target, saturated.
#[inline]
pub fn wire_speed(m: &MotorConfig, target_n: f64, tension_n: f64) -> f64 {
    let v = -m.tension_gain_m_per_s_n * (target_n - tension_n);
    v.clamp(-m.max_speed_m_per_s, m.max_speed_m_per_s)
}
