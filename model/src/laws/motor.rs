//! Muscle-length controller, Eq. (2) of the paper, and the motor driver's tension clamp.
//!
//! `T_target[i] = max{0, k[i] (L[i] - L_ref[i])} + T_offset[i]`
//!
//! The spring is one-sided: a wire longer than its reference is pulled back, a wire shorter
//! than its reference is only held at the offset tension, so a muscle never pushes (it cannot)
//! and never goes slack. The clamp to `[0, T_max]` is kept out of the law on purpose: it is a
//! property of the motor and the driver's safety policy, not of the paper's controller, and
//! the driver applies it after any other adjustment (watchdog hold, ramp to offset).
//!
//! Slice versions check lengths and return [`LawError::LengthMismatch`] instead of panicking:
//! the driver gets counts from the wire and from the robot file, and a disagreement between
//! the two is an input error to report, not a bug to crash on. They write into a caller-owned
//! buffer and never allocate, so they can run at 1 kHz.

use super::error::{LawError, check_len};

/// Eq. (2) for one muscle.
///
/// `k_n_per_m`: spring coefficient k, N/m. `length_m`: measured wire length L, m.
/// `length_ref_m`: reference length L_ref, m. `offset_n`: offset tension T_offset, N.
/// Returns the target tension, N, unclamped.
#[inline]
pub fn target_tension(k_n_per_m: f64, length_m: f64, length_ref_m: f64, offset_n: f64) -> f64 {
    // `f64::max` returns the non-NaN operand, which would turn a NaN length into
    // "offset only" silently; keep NaN visible so the clamp (and the driver) decide.
    let spring = k_n_per_m * (length_m - length_ref_m);
    let one_sided = if spring.is_nan() {
        f64::NAN
    } else {
        spring.max(0.0)
    };
    one_sided + offset_n
}

/// Eq. (2) for every muscle: `out[i] = target_tension(k[i], length[i], length_ref[i], offset[i])`.
///
/// `k_n_per_m` N/m, `length_m` and `length_ref_m` m, `offset_n` N, `out` N (unclamped).
/// All slices must have the same length (the number of muscles); on mismatch nothing is written.
pub fn target_tensions(
    k_n_per_m: &[f64],
    length_m: &[f64],
    length_ref_m: &[f64],
    offset_n: &[f64],
    out: &mut [f64],
) -> Result<(), LawError> {
    const ITEM: &str = "motor::target_tensions";
    let n = out.len();
    check_len(ITEM, "k_n_per_m", k_n_per_m.len(), n)?;
    check_len(ITEM, "length_m", length_m.len(), n)?;
    check_len(ITEM, "length_ref_m", length_ref_m.len(), n)?;
    check_len(ITEM, "offset_n", offset_n.len(), n)?;
    for ((((o, &k), &l), &lr), &off) in out
        .iter_mut()
        .zip(k_n_per_m)
        .zip(length_m)
        .zip(length_ref_m)
        .zip(offset_n)
    {
        *o = target_tension(k, l, lr, off);
    }
    Ok(())
}

/// Clamps one target tension to `[0, t_max_n]`, N.
///
/// A NaN target becomes 0 (relax): a non-finite command means the inputs are broken, and the
/// lower bound is the only value that cannot drive the arm. A NaN or negative `t_max_n` is
/// treated as 0 for the same reason. `+inf` becomes `t_max_n`.
#[inline]
pub fn clamp_tension(target_n: f64, t_max_n: f64) -> f64 {
    let hi = if t_max_n > 0.0 { t_max_n } else { 0.0 };
    if target_n > hi {
        hi
    } else if target_n > 0.0 {
        target_n
    } else {
        // Negative, zero and NaN.
        0.0
    }
}

/// Clamps every target tension in place: `tension_n[i] = clamp_tension(tension_n[i], t_max_n[i])`.
///
/// `tension_n` N, `t_max_n` N; equal lengths required, nothing is changed on mismatch.
/// Returns how many entries were changed (a count the driver can report as saturation).
pub fn clamp_tensions(tension_n: &mut [f64], t_max_n: &[f64]) -> Result<usize, LawError> {
    check_len(
        "motor::clamp_tensions",
        "t_max_n",
        t_max_n.len(),
        tension_n.len(),
    )?;
    let mut changed = 0;
    for (t, &max) in tension_n.iter_mut().zip(t_max_n) {
        let c = clamp_tension(*t, max);
        // NaN != c also counts as changed, which is what a saturation counter wants.
        if c != *t {
            changed += 1;
        }
        *t = c;
    }
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: f64 = 8000.0; // 8 N/mm
    const OFF: f64 = 7.0;

    #[test]
    fn shorter_than_reference_gives_offset_only() {
        // L < L_ref: k (L - L_ref) = 8000 * (-0.002) = -16 N -> max{0, -16} = 0 -> 7 N.
        assert_eq!(target_tension(K, 0.300, 0.302, OFF), 7.0);
        // L == L_ref exactly: offset only.
        assert_eq!(target_tension(K, 0.25, 0.25, OFF), 7.0);
    }

    #[test]
    fn longer_than_reference_adds_spring() {
        // L - L_ref = 0.003 m -> 8000 * 0.003 = 24 N, + 7 N = 31 N.
        let t = target_tension(K, 0.303, 0.300, OFF);
        assert!((t - 31.0).abs() < 1e-9, "{t}");
    }

    #[test]
    fn slice_version_matches_hand_values() {
        let k = [8000.0, 5000.0, 10000.0];
        let l = [0.303, 0.200, 0.1005];
        let lr = [0.300, 0.210, 0.1000];
        let off = [7.0, 5.0, 10.0];
        let mut out = [0.0; 3];
        target_tensions(&k, &l, &lr, &off, &mut out).unwrap();
        // 24 + 7, 0 + 5, 10000 * 0.0005 + 10 = 15.
        let want = [31.0, 5.0, 15.0];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-9, "{out:?}");
        }
    }

    #[test]
    fn slice_version_rejects_mismatched_lengths_and_writes_nothing() {
        let mut out = [-1.0; 3];
        let err =
            target_tensions(&[1.0; 3], &[1.0; 2], &[1.0; 3], &[1.0; 3], &mut out).unwrap_err();
        assert_eq!(
            err,
            LawError::LengthMismatch {
                item: "motor::target_tensions",
                arg: "length_m",
                got: 2,
                expected: 3
            }
        );
        assert_eq!(out, [-1.0; 3]);
    }

    #[test]
    fn clamp_at_t_max_and_at_zero() {
        assert_eq!(clamp_tension(350.0, 300.0), 300.0);
        assert_eq!(clamp_tension(300.0, 300.0), 300.0);
        assert_eq!(clamp_tension(120.5, 300.0), 120.5);
        assert_eq!(clamp_tension(-3.0, 300.0), 0.0);
        assert_eq!(clamp_tension(f64::NAN, 300.0), 0.0);
        assert_eq!(clamp_tension(f64::INFINITY, 300.0), 300.0);
        assert_eq!(clamp_tension(5.0, f64::NAN), 0.0);
        assert_eq!(clamp_tension(5.0, -1.0), 0.0);
    }

    #[test]
    fn clamp_slice_counts_changes() {
        let mut t = [350.0, 120.0, -2.0, 0.0];
        let n = clamp_tensions(&mut t, &[300.0; 4]).unwrap();
        assert_eq!(t, [300.0, 120.0, 0.0, 0.0]);
        assert_eq!(n, 2);
        assert!(clamp_tensions(&mut t, &[300.0; 3]).is_err());
    }

    #[test]
    fn law_then_clamp_saturates_a_far_stretched_wire() {
        // 0.05 m over reference at 8 N/mm = 400 N + 7 -> clamped to 300 N.
        let t = clamp_tension(target_tension(K, 0.35, 0.30, OFF), 300.0);
        assert_eq!(t, 300.0);
    }

    #[test]
    fn nan_length_does_not_become_offset_silently() {
        assert!(target_tension(K, f64::NAN, 0.3, OFF).is_nan());
    }
}
