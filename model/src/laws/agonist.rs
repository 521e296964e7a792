//! Agonist modifier, Eqs. (3)-(5): move the racket onto the shuttle seen by vision.
//!
//! - Eq. (3) `P_diff = P_shuttle - P_racket` (m), at the planned hit time.
//! - Eq. (4) `theta_diff = J_S^# P_diff` (rad): J is the 3 x n Jacobian of the racket
//!   position w.r.t. the n joints (m/rad), S the joints allowed to correct (the paper: the
//!   elbow only), J_S its columns in S and `^#` the Moore-Penrose pseudo-inverse. With one
//!   joint this is the least-squares `j.P_diff / |j|^2`: only the part of the miss the joint
//!   can reach is corrected. theta_diff is a full n-vector, 0 outside S.
//! - Eq. (5) `dl' = G(theta_hat) theta_diff` (m), G the m x n muscle Jacobian dl/dq at the
//!   estimated joint angles, added to agonist muscles only so the agonist modifier does not
//!   fight the antagonist modifier over the same muscle.
//!
//! - A joint of S may carry a cost d (m/rad, [`AgonistParams::damping_m_per_rad`]): Eq. (4)
//!   then solves `min |J_S theta - P_diff|^2 + sum (d_k theta_k)^2`. A *helper* joint with
//!   a cost reaches a miss along the direction the free joints cannot move the racket at
//!   that pose, and leaves them what they reach. Departure from the paper; all costs 0 (the
//!   default) is Eq. (4) as written.
//!
//! The pseudo-inverse truncates small singular values (relative and absolute tolerance),
//! so a joint that barely moves the racket, or two selected joints that move it the same
//! way, give a bounded minimum-norm answer instead of a huge angle. On top of that a gain
//! and a limit on the largest |theta_diff| keep a bad vision estimate (a marker mismatch, a
//! shuttle lost in blur) from throwing the arm; the limit scales the whole vector so the
//! correction keeps its direction.

use glam::DVec3;
use nalgebra::{DMatrix, SVD};
use serde::{Deserialize, Serialize};

use super::error::{LawError, check_len};
use super::roles::Role;

/// Elbow index in the project's reference arm (13 DOF: scapula 0-5, shoulder 6-8, elbow 9,
/// forearm 10, wrist 11-12). A default only; robots name their own set in the config.
pub const DEFAULT_ELBOW_JOINT: usize = 9;

/// Parameters of Eqs. (4)-(5). `serde(default)`: fields left out take
/// [`AgonistParams::default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgonistParams {
    /// Joint set S, indices into the Jacobian's columns; non-empty, no duplicates.
    /// Default `[DEFAULT_ELBOW_JOINT]` (the paper corrects the elbow only).
    pub joints: Vec<usize>,
    /// Gain on theta_diff, dimensionless (>= 0). Default 1.0: the paper's full correction.
    pub gain: f64,
    /// Largest allowed `|theta_diff[j]|`, rad (> 0; `inf` = no limit). When exceeded the whole
    /// vector is scaled down. Default 0.3 rad (17 deg): with ~1 m from elbow to racket face,
    /// a 0.3 m miss; a larger one is more likely a vision error than a real one.
    pub max_abs_rad: f64,
    /// Singular values of J_S below `pinv_rel_tol * sigma_max` are treated as zero,
    /// dimensionless (>= 0). Default 1e-3: conditioning worse than 1000 amplifies vision
    /// noise more than it helps.
    pub pinv_rel_tol: f64,
    /// Singular values below this are treated as zero, m/rad (>= 0). Default 1e-6: a joint
    /// that moves the racket less than 1 um per rad does not move it at all.
    pub pinv_abs_tol_m_per_rad: f64,
    /// Cost of each joint of S, in the order of `joints`, m/rad (>= 0; empty = all 0):
    /// Eq. (4) becomes `min |J_S theta - P_diff|^2 + sum_k (d_k theta_k)^2`, so a joint
    /// with cost d moves only where it reduces the miss by more than d per rad. Why: a
    /// helper joint (cost > 0) beside the paper's (cost 0) reaches a miss in a direction
    /// the others cannot, without taking over the part they reach. All 0 is Eq. (4).
    pub damping_m_per_rad: Vec<f64>,
}

impl Default for AgonistParams {
    fn default() -> Self {
        Self {
            joints: vec![DEFAULT_ELBOW_JOINT],
            gain: 1.0,
            max_abs_rad: 0.3,
            pinv_rel_tol: 1e-3,
            pinv_abs_tol_m_per_rad: 1e-6,
            damping_m_per_rad: Vec::new(),
        }
    }
}

impl AgonistParams {
    /// Checks the documented ranges and the joint set against `joints_total` (n).
    pub fn validate(&self, joints_total: usize) -> Result<(), LawError> {
        const ITEM: &str = "agonist::AgonistParams";
        let bad = |param: &'static str, problem: String| LawError::InvalidParameter {
            item: ITEM,
            param,
            problem,
        };
        if !(self.gain.is_finite() && self.gain >= 0.0) {
            return Err(bad(
                "gain",
                format!("must be finite and >= 0, got {}", self.gain),
            ));
        }
        if self.max_abs_rad.is_nan() || self.max_abs_rad <= 0.0 {
            return Err(bad(
                "max_abs_rad",
                format!("must be > 0 rad (inf = no limit), got {}", self.max_abs_rad),
            ));
        }
        if !(self.pinv_rel_tol.is_finite() && self.pinv_rel_tol >= 0.0) {
            return Err(bad(
                "pinv_rel_tol",
                format!("must be finite and >= 0, got {}", self.pinv_rel_tol),
            ));
        }
        if !(self.pinv_abs_tol_m_per_rad.is_finite() && self.pinv_abs_tol_m_per_rad >= 0.0) {
            return Err(bad(
                "pinv_abs_tol_m_per_rad",
                format!(
                    "must be finite and >= 0 m/rad, got {}",
                    self.pinv_abs_tol_m_per_rad
                ),
            ));
        }
        check_damping(
            ITEM,
            "damping_m_per_rad",
            &self.damping_m_per_rad,
            self.joints.len(),
        )?;
        check_joint_set(ITEM, &self.joints, joints_total)
    }
}

/// One cost per joint of S, or none; each finite and >= 0 m/rad. Checked where the
/// parameters are loaded and again by the public solve that indexes them.
fn check_damping(
    item: &'static str,
    param: &'static str,
    damping: &[f64],
    joints: usize,
) -> Result<(), LawError> {
    let problem = if !damping.is_empty() && damping.len() != joints {
        format!(
            "has {} entries for {joints} joints (one per joint of S, or none)",
            damping.len()
        )
    } else if let Some(d) = damping.iter().find(|d| !(d.is_finite() && **d >= 0.0)) {
        format!("must be finite and >= 0 m/rad, got {d}")
    } else {
        return Ok(());
    };
    Err(LawError::InvalidParameter {
        item,
        param,
        problem,
    })
}

fn check_joint_set(item: &'static str, joints: &[usize], total: usize) -> Result<(), LawError> {
    if joints.is_empty() {
        return Err(LawError::InvalidParameter {
            item,
            param: "joints",
            problem: "is empty (disable the agonist modifier instead)".into(),
        });
    }
    for (k, &j) in joints.iter().enumerate() {
        if j >= total {
            return Err(LawError::JointOutOfRange {
                item,
                joint: j,
                joints: total,
            });
        }
        if joints[..k].contains(&j) {
            return Err(LawError::DuplicateJoint { item, joint: j });
        }
    }
    Ok(())
}

/// Eq. (3): the miss, shuttle minus racket, m (both in the same frame).
#[inline]
pub fn position_error(p_shuttle_m: DVec3, p_racket_m: DVec3) -> DVec3 {
    p_shuttle_m - p_racket_m
}

/// Moore-Penrose pseudo-inverse of the columns `joints` of `j` (3 x n, m/rad), by SVD.
///
/// Returns the |S| x 3 pseudo-inverse (rad/m), row k belonging to joint `joints[k]`, and the
/// rank kept. Singular values `<= max(rel_tol * sigma_max, abs_tol)` are dropped, so a
/// rank-deficient or all-zero selection gives a finite minimum-norm inverse (zero for a zero
/// selection). Allocates (small matrices; called per vision estimate, not per control cycle).
pub fn selected_pseudo_inverse(
    j: &DMatrix<f64>,
    joints: &[usize],
    rel_tol: f64,
    abs_tol: f64,
) -> Result<(DMatrix<f64>, usize), LawError> {
    selected_damped_inverse(j, joints, &[], rel_tol, abs_tol)
}

/// [`selected_pseudo_inverse`] with a cost per joint (`damping`, m/rad, one per joint or
/// none): the |S| x 3 matrix X with `X p = argmin |J_S theta - p|^2 + sum (d_k theta_k)^2`,
/// the pseudo-inverse of J_S stacked on diag(d), first 3 columns. Zero costs give the plain
/// pseudo-inverse; the rank is that of the stacked matrix.
pub fn selected_damped_inverse(
    j: &DMatrix<f64>,
    joints: &[usize],
    damping: &[f64],
    rel_tol: f64,
    abs_tol: f64,
) -> Result<(DMatrix<f64>, usize), LawError> {
    const ITEM: &str = "agonist::selected_damped_inverse";
    check_damping(ITEM, "damping", damping, joints.len())?;
    check_len(ITEM, "j (rows)", j.nrows(), 3)?;
    check_joint_set(ITEM, joints, j.ncols())?;
    if !(rel_tol.is_finite() && rel_tol >= 0.0 && abs_tol.is_finite() && abs_tol >= 0.0) {
        return Err(LawError::InvalidParameter {
            item: ITEM,
            param: "rel_tol/abs_tol",
            problem: format!("must be finite and >= 0, got {rel_tol} / {abs_tol}"),
        });
    }
    let s = joints.len();
    let damped = damping.iter().any(|&d| d != 0.0);
    let rows = if damped { 3 + s } else { 3 };
    let js = DMatrix::from_fn(rows, s, |r, k| match r {
        0..3 => j[(r, joints[k])],
        _ if r - 3 == k => damping[k],
        _ => 0.0,
    });
    if js.iter().any(|x| !x.is_finite()) {
        return Err(LawError::NonFinite {
            item: ITEM,
            arg: "j",
        });
    }
    // nalgebra's own default convergence tolerance, but a finite iteration cap (0 would mean
    // unbounded): a 3 x |S| SVD converges in a handful of sweeps, so hitting the cap is an error.
    let svd = SVD::try_new(js, true, true, 5.0 * f64::EPSILON, 1000)
        .ok_or(LawError::SvdFailed { item: ITEM })?;
    let sigma_max = svd.singular_values.iter().copied().fold(0.0, f64::max);
    let eps = (rel_tol * sigma_max).max(abs_tol);
    let rank = svd.singular_values.iter().filter(|&&s| s > eps).count();
    let pinv = svd
        .pseudo_inverse(eps)
        .map_err(|_| LawError::SvdFailed { item: ITEM })?;
    Ok((pinv.columns(0, 3).into_owned(), rank))
}

/// What [`theta_diff`] did, for logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCorrectionInfo {
    /// Rank of J_S kept by the pseudo-inverse (< |S| means some direction was dropped).
    pub rank: usize,
    /// Factor the limit applied (1.0 = not limited), dimensionless.
    pub limit_scale: f64,
}

/// Eq. (4) with gain and limit: `out_rad = limit(gain * J_S^# p_diff_m)`, full n-vector, rad.
///
/// `j_racket`: 3 x n racket-position Jacobian, m/rad. `p_diff_m`: Eq. (3), m. `out_rad`: n
/// entries, 0 outside `params.joints`. On error nothing is written.
pub fn theta_diff(
    j_racket: &DMatrix<f64>,
    p_diff_m: DVec3,
    params: &AgonistParams,
    out_rad: &mut [f64],
) -> Result<JointCorrectionInfo, LawError> {
    const ITEM: &str = "agonist::theta_diff";
    check_len(ITEM, "out_rad", out_rad.len(), j_racket.ncols())?;
    params.validate(j_racket.ncols())?;
    if !p_diff_m.is_finite() {
        return Err(LawError::NonFinite {
            item: ITEM,
            arg: "p_diff_m",
        });
    }
    let (pinv, rank) = selected_damped_inverse(
        j_racket,
        &params.joints,
        &params.damping_m_per_rad,
        params.pinv_rel_tol,
        params.pinv_abs_tol_m_per_rad,
    )?;
    let p = [p_diff_m.x, p_diff_m.y, p_diff_m.z];
    let sel = |k: usize| params.gain * (0..3).map(|r| pinv[(k, r)] * p[r]).sum::<f64>();
    let largest = (0..params.joints.len())
        .map(|k| sel(k).abs())
        .fold(0.0, f64::max);
    let limit_scale = if largest > params.max_abs_rad {
        params.max_abs_rad / largest
    } else {
        1.0
    };
    out_rad.fill(0.0);
    for (k, &jn) in params.joints.iter().enumerate() {
        out_rad[jn] = sel(k) * limit_scale;
    }
    Ok(JointCorrectionInfo { rank, limit_scale })
}

/// Eq. (5) on agonists only: `out_m[i] = (G theta_diff)[i]` where `roles[i]` is Agonist, 0
/// where it is Antagonist, m.
///
/// `g`: m x n muscle Jacobian dl/dq at theta_hat, m/rad. `theta_diff_rad`: n entries, rad.
/// `roles`, `out_m`: m entries. Does not allocate (runs every control cycle, as theta_hat
/// changes). Non-finite G or theta_diff is an error; on error nothing is written.
pub fn agonist_length_corrections(
    g: &DMatrix<f64>,
    theta_diff_rad: &[f64],
    roles: &[Role],
    out_m: &mut [f64],
) -> Result<(), LawError> {
    const ITEM: &str = "agonist::agonist_length_corrections";
    check_len(ITEM, "g (rows)", g.nrows(), out_m.len())?;
    check_len(ITEM, "roles", roles.len(), out_m.len())?;
    check_len(ITEM, "theta_diff_rad", theta_diff_rad.len(), g.ncols())?;
    if theta_diff_rad.iter().any(|x| !x.is_finite()) {
        return Err(LawError::NonFinite {
            item: ITEM,
            arg: "theta_diff_rad",
        });
    }
    if g.iter().any(|x| !x.is_finite()) {
        return Err(LawError::NonFinite {
            item: ITEM,
            arg: "g",
        });
    }
    for (i, (o, &role)) in out_m.iter_mut().zip(roles).enumerate() {
        *o = match role {
            Role::Antagonist => 0.0,
            Role::Agonist => theta_diff_rad
                .iter()
                .enumerate()
                .map(|(jn, &t)| g[(i, jn)] * t)
                .sum(),
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(joints: Vec<usize>) -> AgonistParams {
        AgonistParams {
            joints,
            max_abs_rad: f64::INFINITY,
            ..AgonistParams::default()
        }
    }

    fn close(a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < tol, "{a:?} != {b:?}");
        }
    }

    /// 3 x 4 Jacobian; columns given as rows for readability.
    fn jac(cols: [[f64; 3]; 4]) -> DMatrix<f64> {
        DMatrix::from_fn(3, 4, |r, c| cols[c][r])
    }

    #[test]
    fn eq3_is_shuttle_minus_racket() {
        let d = position_error(DVec3::new(1.0, 2.0, 3.0), DVec3::new(0.5, 2.5, 1.0));
        assert_eq!(d, DVec3::new(0.5, -0.5, 2.0));
    }

    #[test]
    fn single_column_is_projection_over_norm_squared() {
        // j = (1, 2, 2), |j|^2 = 9; p = (1, 1, 0): j.p = 3 -> theta = 3 / 9 = 1/3.
        let j = jac([
            [5.0, 0.0, 1.0],
            [1.0, 2.0, 2.0],
            [0.0, 7.0, 0.0],
            [3.0, 3.0, 3.0],
        ]);
        let mut out = [9.0; 4];
        let info = theta_diff(&j, DVec3::new(1.0, 1.0, 0.0), &params(vec![1]), &mut out).unwrap();
        close(&out, &[0.0, 1.0 / 3.0, 0.0, 0.0], 1e-12);
        assert_eq!(info.rank, 1);
        assert_eq!(info.limit_scale, 1.0);
    }

    #[test]
    fn two_column_selection_matches_hand_inverse() {
        // J_S = [a b], a = (1,0,0) (column 3), b = (1,1,0) (column 1), selection order [3, 1].
        // J_S^T J_S = [[1,1],[1,2]], inverse [[2,-1],[-1,1]]; J_S^# = that * J_S^T
        //   = [[1,-1,0],[0,1,0]]. p = (0.3, 0.1, 0.5): theta_a = 0.2, theta_b = 0.1; the z
        // component is out of reach and ignored (least squares).
        let j = jac([
            [4.0, 4.0, 4.0],
            [1.0, 1.0, 0.0],
            [-2.0, 0.5, 1.0],
            [1.0, 0.0, 0.0],
        ]);
        let mut out = [9.0; 4];
        let info =
            theta_diff(&j, DVec3::new(0.3, 0.1, 0.5), &params(vec![3, 1]), &mut out).unwrap();
        close(&out, &[0.0, 0.1, 0.0, 0.2], 1e-12);
        assert_eq!(info.rank, 2);
        let (pinv, _) = selected_pseudo_inverse(&j, &[3, 1], 1e-3, 1e-6).unwrap();
        let want = [[1.0, -1.0, 0.0], [0.0, 1.0, 0.0]];
        for k in 0..2 {
            for r in 0..3 {
                assert!((pinv[(k, r)] - want[k][r]).abs() < 1e-12, "{pinv}");
            }
        }
    }

    #[test]
    fn rank_deficient_selection_gives_minimum_norm() {
        // Two identical columns (0,0,2): J_S = 2 e_z [1 1], sigma = 2*sqrt(2), J^# = J^T / 8.
        // p = (0,0,1): J^T p = (2, 2) -> (0.25, 0.25).
        let j = jac([
            [0.0, 0.0, 2.0],
            [0.0, 0.0, 2.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ]);
        let mut out = [0.0; 4];
        let info =
            theta_diff(&j, DVec3::new(0.0, 0.0, 1.0), &params(vec![0, 1]), &mut out).unwrap();
        close(&out, &[0.25, 0.25, 0.0, 0.0], 1e-12);
        assert_eq!(info.rank, 1);
    }

    #[test]
    fn nearly_parallel_columns_do_not_blow_up() {
        // a = (1,0,0), b = (1,1e-6,0): the exact inverse gives theta = (-1e6, 1e6) for
        // p = (0,1,0); the relative tolerance 1e-3 drops sigma_min ~ 7e-7.
        let j = jac([
            [1.0, 0.0, 0.0],
            [1.0, 1e-6, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
        ]);
        let mut out = [0.0; 4];
        let info =
            theta_diff(&j, DVec3::new(0.0, 1.0, 0.0), &params(vec![0, 1]), &mut out).unwrap();
        assert_eq!(info.rank, 1);
        assert!(out.iter().all(|t| t.abs() < 1e-5), "{out:?}");
    }

    #[test]
    fn zero_column_gives_zero_correction() {
        let j = jac([
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ]);
        let mut out = [9.0; 4];
        let info = theta_diff(&j, DVec3::new(1.0, 1.0, 1.0), &params(vec![1]), &mut out).unwrap();
        assert_eq!(out, [0.0; 4]);
        assert_eq!(info.rank, 0);
    }

    /// A helper joint with a cost leaves the miss the paper's joint reaches to it, and takes
    /// the rest by the damped least squares: theta_h = (h.r) / (|h|^2 + d^2) on the residual
    /// r the free joint leaves, when the two columns are orthogonal.
    #[test]
    fn a_costly_helper_joint_takes_only_what_the_free_joint_cannot_reach() {
        let j = jac([
            [0.0, 0.0, 0.0],
            [0.5, 0.0, 0.0],
            [0.0, 0.4, 0.0],
            [0.0, 0.0, 0.0],
        ]);
        let p_diff = DVec3::new(0.05, 0.02, 0.0);
        let mut p = params(vec![1, 2]);
        let mut out = [0.0; 4];
        theta_diff(&j, p_diff, &p, &mut out).unwrap();
        close(&out, &[0.0, 0.1, 0.05, 0.0], 1e-12);
        p.damping_m_per_rad = vec![0.0, 0.3];
        theta_diff(&j, p_diff, &p, &mut out).unwrap();
        close(&out, &[0.0, 0.1, 0.4 * 0.02 / (0.16 + 0.09), 0.0], 1e-12);
        // All costs 0 is Eq. (4) itself.
        p.damping_m_per_rad = vec![0.0, 0.0];
        theta_diff(&j, p_diff, &p, &mut out).unwrap();
        close(&out, &[0.0, 0.1, 0.05, 0.0], 1e-12);
        p.damping_m_per_rad = vec![0.1];
        assert!(theta_diff(&j, p_diff, &p, &mut out).is_err());
        p.damping_m_per_rad = vec![0.0, -0.1];
        assert!(theta_diff(&j, p_diff, &p, &mut out).is_err());
        // The public solve checks the costs it indexes itself, with the same words.
        for bad in [&[0.1][..], &[0.0, -0.1], &[0.0, f64::NAN]] {
            let e = selected_damped_inverse(&j, &[1, 2], bad, 1e-9, 0.0).unwrap_err();
            assert!(
                matches!(
                    e,
                    LawError::InvalidParameter {
                        param: "damping",
                        ..
                    }
                ),
                "{e:?}"
            );
        }
    }

    #[test]
    fn gain_and_limit_scale_the_whole_vector() {
        // Same hand case as the 2-column test: raw (theta_3, theta_1) = (0.2, 0.1).
        let j = jac([
            [4.0, 4.0, 4.0],
            [1.0, 1.0, 0.0],
            [-2.0, 0.5, 1.0],
            [1.0, 0.0, 0.0],
        ]);
        let p = AgonistParams {
            joints: vec![3, 1],
            gain: 0.5,
            max_abs_rad: 0.05,
            ..AgonistParams::default()
        };
        // gain: (0.1, 0.05); largest 0.1 > 0.05 -> scale 0.5 -> (0.05, 0.025).
        let mut out = [0.0; 4];
        let info = theta_diff(&j, DVec3::new(0.3, 0.1, 0.5), &p, &mut out).unwrap();
        close(&out, &[0.0, 0.025, 0.0, 0.05], 1e-12);
        assert!((info.limit_scale - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bad_selection_and_inputs_are_errors() {
        let j = DMatrix::<f64>::identity(3, 4);
        let mut out = [0.0; 4];
        let p = DVec3::X;
        assert!(matches!(
            theta_diff(&j, p, &params(vec![4]), &mut out),
            Err(LawError::JointOutOfRange {
                joint: 4,
                joints: 4,
                ..
            })
        ));
        assert!(matches!(
            theta_diff(&j, p, &params(vec![1, 1]), &mut out),
            Err(LawError::DuplicateJoint { joint: 1, .. })
        ));
        assert!(theta_diff(&j, p, &params(vec![]), &mut out).is_err());
        assert!(theta_diff(&j, DVec3::NAN, &params(vec![0]), &mut out).is_err());
        assert!(theta_diff(&j, p, &params(vec![0]), &mut [0.0; 3]).is_err());
        let mut jn = j.clone();
        jn[(0, 0)] = f64::NAN;
        assert!(theta_diff(&jn, p, &params(vec![0]), &mut out).is_err());
        assert!(theta_diff(&DMatrix::identity(2, 4), p, &params(vec![0]), &mut out).is_err());
    }

    #[test]
    fn length_correction_only_on_agonists() {
        // G (3 muscles x 2 joints, m/rad) = [[0.02, 0.01], [-0.03, 0.0], [0.01, -0.04]],
        // theta = (0.1, -0.2): G theta = (0.002 - 0.002, -0.003, 0.001 + 0.008)
        //                             = (0.0, -0.003, 0.009).
        let g = DMatrix::from_row_slice(3, 2, &[0.02, 0.01, -0.03, 0.0, 0.01, -0.04]);
        let theta = [0.1, -0.2];
        let mut out = [9.0; 3];
        use Role::{Agonist, Antagonist};
        agonist_length_corrections(&g, &theta, &[Agonist, Agonist, Agonist], &mut out).unwrap();
        close(&out, &[0.0, -0.003, 0.009], 1e-15);
        agonist_length_corrections(&g, &theta, &[Agonist, Antagonist, Agonist], &mut out).unwrap();
        close(&out, &[0.0, 0.0, 0.009], 1e-15);
        agonist_length_corrections(&g, &theta, &[Antagonist, Agonist, Antagonist], &mut out)
            .unwrap();
        close(&out, &[0.0, -0.003, 0.0], 1e-15);
        assert!(agonist_length_corrections(&g, &[0.1], &[Agonist; 3], &mut out).is_err());
        assert!(agonist_length_corrections(&g, &[0.1, f64::NAN], &[Agonist; 3], &mut out).is_err());
    }

    #[test]
    fn params_deserialize_with_defaults() {
        let p: AgonistParams = toml::from_str("joints = [8, 9]\nmax_abs_rad = inf").unwrap();
        assert_eq!(p.joints, vec![8, 9]);
        assert_eq!(p.gain, 1.0);
        assert!(p.max_abs_rad.is_infinite());
        p.validate(13).unwrap();
        assert!(p.validate(9).is_err());
        assert_eq!(AgonistParams::default().joints, vec![DEFAULT_ELBOW_JOINT]);
    }
}
