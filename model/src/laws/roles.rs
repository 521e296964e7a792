//! Agonist / antagonist classification, per muscle and per control cycle.
//!
//! The paper sorts muscles "by referring to reference muscle lengths": a muscle the planned
//! joint motion stretches is an antagonist, the others are agonists. Stretched means the
//! reference length grows, so the test is `dL_ref/dt > dead_band`. Roles change within a
//! motion (back swing vs forward swing), hence a classification every cycle.
//!
//! Classify on the reference the kinematic model produces (before any correction): the
//! antagonist corrections change `dL_ref/dt` themselves and would otherwise feed back into
//! which muscles get corrected.
//!
//! Dead band ([`DEFAULT_DEAD_BAND_M_PER_S`] = 1e-4 m/s = 0.1 mm/s): with moment arms of
//! 15-45 mm it corresponds to a joint speed of 2-7 mrad/s, i.e. a joint that is practically
//! still. Below it a muscle counts as an agonist, so a held pose or the turning point of a
//! swing does not flicker between roles on rounding noise, and a muscle at rest keeps its
//! length path to itself instead of being loosened by the antagonist modifier. At 1 kHz it
//! is 0.1 um per cycle, far above the model's f64 noise and far below any real motion.

use serde::{Deserialize, Serialize};

use super::error::{LawError, check_len};

/// Default dead band on the reference-length velocity, m/s (see the module doc).
pub const DEFAULT_DEAD_BAND_M_PER_S: f64 = 1e-4;

/// What a muscle does at one cycle of a motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Shortening or still: drives the joint; receives the agonist correction (Eq. 5).
    #[default]
    Agonist,
    /// Stretched by the motion: receives the antagonist correction (Eq. 1).
    Antagonist,
}

impl Role {
    /// The role of one muscle from its reference-length velocity `dl_ref_m_per_s` (m/s).
    /// NaN counts as agonist (no antagonist correction from a broken reference).
    #[inline]
    pub fn from_velocity(dl_ref_m_per_s: f64, dead_band_m_per_s: f64) -> Self {
        if dl_ref_m_per_s > dead_band_m_per_s {
            Role::Antagonist
        } else {
            Role::Agonist
        }
    }

    /// True for [`Role::Antagonist`].
    #[inline]
    pub fn is_antagonist(self) -> bool {
        self == Role::Antagonist
    }
}

/// The roles an antagonist mask gives: bit i set = muscle i is an antagonist. This is how
/// the converter publishes each cycle's roles (`antagonist_mask` on the wire, up to 32
/// muscles), so that every stage uses the same ones.
pub fn roles_from_mask(mask: u32, roles: &mut [Role]) {
    for (i, r) in roles.iter_mut().enumerate() {
        *r = if i < 32 && mask & (1 << i) != 0 {
            Role::Antagonist
        } else {
            Role::Agonist
        };
    }
}

/// The antagonist mask of `roles` (the inverse of [`roles_from_mask`]; muscles past the
/// 32nd are not representable and left out).
pub fn mask_from_roles(roles: &[Role]) -> u32 {
    roles
        .iter()
        .take(32)
        .enumerate()
        .filter(|(_, r)| r.is_antagonist())
        .fold(0, |mask, (i, _)| mask | (1 << i))
}

/// The muscles that are an antagonist at some cycle within `h` cycles of cycle `c` (the
/// masks clipped at both ends of the motion): the roles of a quantity that is smoothed
/// with a centred window of `2h + 1` cycles afterwards, since any of those cycles' values
/// reaches cycle `c`. 0 past the end.
pub fn near_antagonist_mask(masks: &[u32], c: usize, h: usize) -> u32 {
    let hi = c.saturating_add(h).min(masks.len().saturating_sub(1));
    masks
        .get(c.saturating_sub(h)..=hi)
        .unwrap_or(&[])
        .iter()
        .fold(0, |a, &m| a | m)
}

fn check_dt(item: &'static str, dt_s: f64) -> Result<(), LawError> {
    if dt_s.is_finite() && dt_s > 0.0 {
        Ok(())
    } else {
        Err(LawError::InvalidParameter {
            item,
            param: "dt_s",
            problem: format!("must be a finite period > 0 s, got {dt_s}"),
        })
    }
}

fn check_dead_band(item: &'static str, dead_band_m_per_s: f64) -> Result<(), LawError> {
    if dead_band_m_per_s.is_finite() && dead_band_m_per_s >= 0.0 {
        Ok(())
    } else {
        Err(LawError::InvalidParameter {
            item,
            param: "dead_band_m_per_s",
            problem: format!("must be finite and >= 0 m/s, got {dead_band_m_per_s}"),
        })
    }
}

/// Classifies every muscle at one cycle from two consecutive reference lengths.
///
/// `l_ref_prev_m`, `l_ref_now_m`: reference lengths at the previous and this cycle, m.
/// `dt_s`: time between them, s (> 0). `dead_band_m_per_s`: m/s (>= 0).
/// `out[i]` is Antagonist when `(l_ref_now_m[i] - l_ref_prev_m[i]) / dt_s > dead_band_m_per_s`.
/// At the first cycle of a motion there is no previous reference: pass the first reference
/// twice (everything agonist) or use [`classify_trajectory`], which differences forward there.
/// Does not allocate; on error nothing is written.
pub fn classify(
    l_ref_prev_m: &[f64],
    l_ref_now_m: &[f64],
    dt_s: f64,
    dead_band_m_per_s: f64,
    out: &mut [Role],
) -> Result<(), LawError> {
    const ITEM: &str = "roles::classify";
    check_len(ITEM, "l_ref_prev_m", l_ref_prev_m.len(), out.len())?;
    check_len(ITEM, "l_ref_now_m", l_ref_now_m.len(), out.len())?;
    check_dt(ITEM, dt_s)?;
    check_dead_band(ITEM, dead_band_m_per_s)?;
    for ((o, &prev), &now) in out.iter_mut().zip(l_ref_prev_m).zip(l_ref_now_m) {
        *o = Role::from_velocity((now - prev) / dt_s, dead_band_m_per_s);
    }
    Ok(())
}

/// Classifies a whole planned motion at once, for a stage that holds the full reference
/// trajectory (cycle-major: `l_ref_m[cycle * muscles + i]`, m).
///
/// Cycle c > 0 uses the backward difference (c-1 -> c), as [`classify`] does online, so both
/// paths agree; cycle 0 uses the forward difference (0 -> 1), so the first cycle of a motion
/// that starts moving is not forced to agonist. A one-cycle motion is all agonist.
/// `out` must hold `l_ref_m.len()` roles in the same layout.
pub fn classify_trajectory(
    l_ref_m: &[f64],
    muscles: usize,
    dt_s: f64,
    dead_band_m_per_s: f64,
    out: &mut [Role],
) -> Result<(), LawError> {
    const ITEM: &str = "roles::classify_trajectory";
    check_len(ITEM, "out", out.len(), l_ref_m.len())?;
    check_dt(ITEM, dt_s)?;
    check_dead_band(ITEM, dead_band_m_per_s)?;
    if muscles == 0 {
        return if l_ref_m.is_empty() {
            Ok(())
        } else {
            Err(LawError::InvalidParameter {
                item: ITEM,
                param: "muscles",
                problem: "is 0 but the trajectory is not empty".into(),
            })
        };
    }
    if l_ref_m.len() % muscles != 0 {
        return Err(LawError::InvalidParameter {
            item: ITEM,
            param: "muscles",
            problem: format!(
                "{muscles} does not divide the trajectory length {}",
                l_ref_m.len()
            ),
        });
    }
    let cycles = l_ref_m.len() / muscles;
    for c in 0..cycles {
        let (a, b) = match c {
            0 if cycles == 1 => (0, 0),
            0 => (0, 1),
            _ => (c - 1, c),
        };
        let prev = &l_ref_m[a * muscles..(a + 1) * muscles];
        let now = &l_ref_m[b * muscles..(b + 1) * muscles];
        let o = &mut out[c * muscles..(c + 1) * muscles];
        for ((o, &p), &n) in o.iter_mut().zip(prev).zip(now) {
            *o = Role::from_velocity((n - p) / dt_s, dead_band_m_per_s);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengthening_beyond_dead_band_is_antagonist() {
        let dt = 0.001;
        // Velocities: +1 mm/s, -1 mm/s, 0, +0.05 mm/s (inside band), exactly +0.1 mm/s
        // (at the band: not strictly above -> agonist), +0.2 mm/s.
        let prev = [0.3, 0.3, 0.3, 0.3, 0.3, 0.3];
        let now = [
            0.3 + 1e-6,
            0.3 - 1e-6,
            0.3,
            0.3 + 5e-8,
            0.3 + 0.999_999e-7,
            0.3 + 2e-7,
        ];
        let mut out = [Role::Agonist; 6];
        classify(&prev, &now, dt, DEFAULT_DEAD_BAND_M_PER_S, &mut out).unwrap();
        use Role::*;
        assert_eq!(
            out,
            [Antagonist, Agonist, Agonist, Agonist, Agonist, Antagonist]
        );
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let mut out = [Role::Agonist; 2];
        assert!(classify(&[0.0; 2], &[0.0; 3], 0.001, 1e-4, &mut out).is_err());
        assert!(classify(&[0.0; 2], &[0.0; 2], 0.0, 1e-4, &mut out).is_err());
        assert!(classify(&[0.0; 2], &[0.0; 2], f64::NAN, 1e-4, &mut out).is_err());
        assert!(classify(&[0.0; 2], &[0.0; 2], 0.001, -1.0, &mut out).is_err());
        assert!(classify_trajectory(&[0.0; 5], 2, 0.001, 1e-4, &mut [Role::Agonist; 5]).is_err());
    }

    #[test]
    fn nan_reference_is_agonist() {
        let mut out = [Role::Antagonist];
        classify(&[0.3], &[f64::NAN], 0.001, 1e-4, &mut out).unwrap();
        assert_eq!(out, [Role::Agonist]);
    }

    #[test]
    fn trajectory_uses_forward_difference_at_start_and_backward_after() {
        // 2 muscles x 4 cycles, dt = 1 ms. Muscle 0 lengthens 1 mm per cycle for the first two
        // steps then shortens; muscle 1 does the opposite.
        let l = [
            0.300, 0.300, //
            0.301, 0.299, //
            0.302, 0.298, //
            0.301, 0.299,
        ];
        let mut out = [Role::Agonist; 8];
        classify_trajectory(&l, 2, 0.001, 1e-4, &mut out).unwrap();
        use Role::*;
        assert_eq!(
            out,
            [
                Antagonist, Agonist, // forward 0->1
                Antagonist, Agonist, // 0->1
                Antagonist, Agonist, // 1->2
                Agonist, Antagonist, // 2->3
            ]
        );
        // Online path agrees at cycle 3.
        let mut one = [Agonist; 2];
        classify(&l[4..6], &l[6..8], 0.001, 1e-4, &mut one).unwrap();
        assert_eq!(one, [Agonist, Antagonist]);
    }

    #[test]
    fn serde_names_are_snake_case() {
        #[derive(Deserialize)]
        struct W {
            r: Role,
        }
        let w: W = toml::from_str("r = \"antagonist\"").unwrap();
        assert_eq!(w.r, Role::Antagonist);
    }

    #[test]
    fn masks_and_roles_convert_both_ways() {
        use Role::{Agonist as G, Antagonist as A};
        let roles = [A, G, G, A, A];
        let mask = mask_from_roles(&roles);
        assert_eq!(mask, 0b11001);
        let mut back = [G; 5];
        roles_from_mask(mask, &mut back);
        assert_eq!(back, roles);
        let mut wide = [A; 34];
        roles_from_mask(u32::MAX, &mut wide);
        assert_eq!(&wide[32..], &[G, G], "no bit for muscles past 32");
    }

    #[test]
    fn near_antagonists_are_the_masks_within_the_window_clipped_at_the_ends() {
        let masks = [0b001, 0b010, 0b000, 0b100, 0b000];
        assert_eq!(near_antagonist_mask(&masks, 0, 1), 0b011);
        assert_eq!(near_antagonist_mask(&masks, 2, 1), 0b110);
        assert_eq!(
            near_antagonist_mask(&masks, 4, 1),
            0b100,
            "clipped at the end"
        );
        assert_eq!(near_antagonist_mask(&masks, 2, 0), 0, "its own cycle only");
        assert_eq!(near_antagonist_mask(&masks, 9, 1), 0, "past the end");
        assert_eq!(near_antagonist_mask(&masks, 1, usize::MAX), 0b111);
        assert_eq!(near_antagonist_mask(&[], 0, 3), 0);
    }
}
