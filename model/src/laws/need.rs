//! The tension a planned motion needs, per muscle: what the antagonist modifier must leave.
//!
//! Why: the paper's roles come from the reference-length velocity, so a muscle that carries
//! the arm while the motion lengthens it (a shoulder flexor lowering the arm, a muscle
//! braking the swing) is an "antagonist", and Eq. (1) loosens everything it carries above
//! T_threshold, needed load included. On the fake robots whose experiment 1 falls short
//! that is most of the peak: the arm then sags (the hand error grows) and the peak hardly
//! falls, because the load comes back as soon as the arm is off its path.
//!
//! What: the joint torque the plan needs (inverse dynamics on the model,
//! [`crate::dynamics::Dynamics::needed_torque`]) spread over the muscles as the smallest
//! tensions above each muscle's offset that produce it: `T = T_offset + x`, `x >= 0`,
//! minimising `|G^T T + tau|^2 + w^2 |x|^2` (muscles pull their paths shorter, so their
//! joint torque is `-G^T T`; w, m, weighs one newton of tension against one newton metre
//! of torque error and keeps the problem strictly convex where several muscles can share a
//! load). Solved exactly as a non-negative least-squares problem (Lawson and Hanson's active
//! set on the normal equations, as in Bro and de Jong's fast NNLS). The tension above that
//! is the model error's internal force, the part Eq. (1) is meant to remove.

use nalgebra::DMatrix;

use super::error::{LawError, check_len};
use crate::estimation::cholesky_solve;

/// Default weight w of the tensions above offset against the torque error, m: 1 N of
/// tension costs as much as 1 mN m of torque, so the torque is met to well under 1 % of
/// the arm's gravity load (several N m) and the tensions are the least that meet it.
pub const DEFAULT_NEED_WEIGHT_M: f64 = 1e-3;

/// A pull of the solve's tensions above offset towards given ones
/// ([`NeededTensions::solve_anchored`]).
#[derive(Debug, Clone, Copy)]
pub struct Anchor<'a> {
    /// P, muscles x muscles row-major, symmetric positive semi-definite, m^2.
    pub pull_m2: &'a [f64],
    /// The tensions above offset pulled towards, N.
    pub above_offset_n: &'a [f64],
}

/// Workspace of the needed-tension solve for one robot (muscles x joints), allocated once.
#[derive(Debug, Clone)]
pub struct NeededTensions {
    muscles: usize,
    joints: usize,
    /// Normal matrix G G^T + w^2 I, row-major muscles x muscles, m^2.
    h: Vec<f64>,
    /// Right-hand side G b, N m^2 / rad, with b = -tau - G^T T_offset (N m).
    f: Vec<f64>,
    b: Vec<f64>,
    x: Vec<f64>,
    s: Vec<f64>,
    grad: Vec<f64>,
    passive: Vec<bool>,
    idx: Vec<usize>,
    sub_h: Vec<f64>,
    sub_f: Vec<f64>,
    /// Each muscle's weight w_i, m.
    weights: Vec<f64>,
}

impl NeededTensions {
    /// A workspace for `muscles` muscles on `joints` joints.
    pub fn new(muscles: usize, joints: usize) -> Self {
        Self {
            muscles,
            joints,
            h: vec![0.0; muscles * muscles],
            f: vec![0.0; muscles],
            b: vec![0.0; joints],
            x: vec![0.0; muscles],
            s: vec![0.0; muscles],
            grad: vec![0.0; muscles],
            passive: vec![false; muscles],
            idx: Vec::with_capacity(muscles),
            sub_h: vec![0.0; muscles * muscles],
            sub_f: vec![0.0; muscles],
            weights: vec![0.0; muscles],
        }
    }

    /// The needed tensions, N, into `out`.
    ///
    /// `g`: the model's moment arms at the pose, muscles x joints, m/rad; `torque_n_m`: the
    /// joint torque the muscles must apply, N m (from
    /// [`crate::dynamics::Dynamics::needed_torque`]); `t_offset_n`: each muscle's offset
    /// tension, N (the least Eq. (2) ever commands); `weight_m`: w (> 0), m. Does not
    /// allocate.
    pub fn solve(
        &mut self,
        g: &DMatrix<f64>,
        torque_n_m: &[f64],
        t_offset_n: &[f64],
        weight_m: f64,
        out: &mut [f64],
    ) -> Result<(), LawError> {
        self.weights.fill(weight_m);
        self.solve_inner(g, torque_n_m, t_offset_n, None, out)
    }

    /// [`Self::solve`] with a weight per muscle, `weights_m[i]` (> 0), m: a muscle of
    /// larger weight is given less of a load that others can share.
    pub fn solve_weighted(
        &mut self,
        g: &DMatrix<f64>,
        torque_n_m: &[f64],
        t_offset_n: &[f64],
        weights_m: &[f64],
        out: &mut [f64],
    ) -> Result<(), LawError> {
        check_len(
            "need::NeededTensions::solve_weighted",
            "weights_m",
            weights_m.len(),
            self.muscles,
        )?;
        self.weights.copy_from_slice(weights_m);
        self.solve_inner(g, torque_n_m, t_offset_n, None, out)
    }

    /// [`Self::solve_weighted`] with the tensions above offset `x` also pulled towards
    /// `anchor.above_offset_n` by `(x - x_a)^T P (x - x_a)`, `P = anchor.pull_m2` (muscles x
    /// muscles row-major, symmetric positive semi-definite, m^2): a tension change that
    /// `P` weighs is kept small. Does not allocate.
    pub fn solve_anchored(
        &mut self,
        g: &DMatrix<f64>,
        torque_n_m: &[f64],
        t_offset_n: &[f64],
        weights_m: &[f64],
        anchor: Anchor<'_>,
        out: &mut [f64],
    ) -> Result<(), LawError> {
        const ITEM: &str = "need::NeededTensions::solve_anchored";
        let m = self.muscles;
        check_len(ITEM, "weights_m", weights_m.len(), m)?;
        check_len(ITEM, "anchor.pull_m2", anchor.pull_m2.len(), m * m)?;
        check_len(
            ITEM,
            "anchor.above_offset_n",
            anchor.above_offset_n.len(),
            m,
        )?;
        self.weights.copy_from_slice(weights_m);
        self.solve_inner(g, torque_n_m, t_offset_n, Some(anchor), out)
    }

    fn solve_inner(
        &mut self,
        g: &DMatrix<f64>,
        torque_n_m: &[f64],
        t_offset_n: &[f64],
        anchor: Option<Anchor<'_>>,
        out: &mut [f64],
    ) -> Result<(), LawError> {
        const ITEM: &str = "need::NeededTensions::solve";
        let (m, n) = (self.muscles, self.joints);
        check_len(ITEM, "g rows", g.nrows(), m)?;
        check_len(ITEM, "g columns", g.ncols(), n)?;
        check_len(ITEM, "torque_n_m", torque_n_m.len(), n)?;
        check_len(ITEM, "t_offset_n", t_offset_n.len(), m)?;
        check_len(ITEM, "out", out.len(), m)?;
        if let Some(w) = self.weights.iter().find(|w| !(w.is_finite() && **w > 0.0)) {
            return Err(LawError::InvalidParameter {
                item: ITEM,
                param: "weight_m",
                problem: format!("must be finite and > 0 m, got {w}"),
            });
        }
        // b = -tau - G^T T_offset: the torque the tensions above offset must add.
        for j in 0..n {
            let offset: f64 = (0..m).map(|i| g[(i, j)] * t_offset_n[i]).sum();
            self.b[j] = -torque_n_m[j] - offset;
        }
        for i in 0..m {
            self.f[i] = (0..n).map(|j| g[(i, j)] * self.b[j]).sum();
            for k in 0..=i {
                let v: f64 = (0..n).map(|j| g[(i, j)] * g[(k, j)]).sum();
                self.h[i * m + k] = v;
                self.h[k * m + i] = v;
            }
            self.h[i * m + i] += self.weights[i] * self.weights[i];
        }
        if let Some(a) = anchor {
            // Half of (x - x_a)^T P (x - x_a): H += P, f += P x_a.
            for i in 0..m {
                let row = &a.pull_m2[i * m..(i + 1) * m];
                for (h, p) in self.h[i * m..(i + 1) * m].iter_mut().zip(row) {
                    *h += p;
                }
                self.f[i] += row
                    .iter()
                    .zip(a.above_offset_n)
                    .map(|(p, x)| p * x)
                    .sum::<f64>();
            }
        }
        if self.h.iter().chain(&self.f).any(|v| !v.is_finite()) {
            return Err(LawError::InvalidParameter {
                item: ITEM,
                param: "g / torque_n_m / t_offset_n",
                problem: "not finite".into(),
            });
        }
        self.nnls();
        for ((o, &x), &t0) in out.iter_mut().zip(&self.x).zip(t_offset_n) {
            *o = t0 + x;
        }
        Ok(())
    }

    /// min 1/2 x^T H x - f^T x over x >= 0 (H positive definite): Lawson-Hanson's active
    /// set. Each outer step frees the bound variable with the largest descent; the inner
    /// loop steps back onto the feasible set whenever the free solve leaves it. Bounded by
    /// 3 m outer steps (it ends in far fewer; the bound only guards against rounding loops).
    fn nnls(&mut self) {
        let m = self.muscles;
        self.x.fill(0.0);
        self.passive.fill(false);
        let tol = 1e-12 * self.f.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        for _ in 0..3 * m {
            self.gradient();
            let pick = (0..m)
                .filter(|&i| !self.passive[i] && self.grad[i] > tol)
                .max_by(|&a, &b| self.grad[a].total_cmp(&self.grad[b]));
            let Some(j) = pick else { return };
            self.passive[j] = true;
            for _ in 0..m {
                if !self.solve_passive() {
                    // Numerically singular subset: keep the last feasible x.
                    self.passive[j] = false;
                    return;
                }
                let feasible = (0..m).all(|i| !self.passive[i] || self.s[i] > 0.0);
                if feasible {
                    break;
                }
                let alpha = (0..m)
                    .filter(|&i| self.passive[i] && self.s[i] <= 0.0)
                    .map(|i| self.x[i] / (self.x[i] - self.s[i]))
                    .fold(1.0f64, f64::min);
                for i in 0..m {
                    self.x[i] += alpha * (self.s[i] - self.x[i]);
                    if self.passive[i] && self.x[i] <= 1e-12 {
                        self.passive[i] = false;
                        self.x[i] = 0.0;
                    }
                }
            }
            for i in 0..m {
                self.x[i] = if self.passive[i] { self.s[i] } else { 0.0 };
            }
        }
    }

    /// grad = f - H x (the descent direction of each variable).
    fn gradient(&mut self) {
        let m = self.muscles;
        for i in 0..m {
            let hx: f64 = (0..m).map(|k| self.h[i * m + k] * self.x[k]).sum();
            self.grad[i] = self.f[i] - hx;
        }
    }

    /// s = H_PP^-1 f_P on the passive set, 0 elsewhere. False when H_PP is not positive
    /// definite (only rounding can make it so: H is, and so is every principal submatrix).
    fn solve_passive(&mut self) -> bool {
        let m = self.muscles;
        self.idx.clear();
        self.idx.extend((0..m).filter(|&i| self.passive[i]));
        let p = self.idx.len();
        for (a, &i) in self.idx.iter().enumerate() {
            self.sub_f[a] = self.f[i];
            for (b, &k) in self.idx.iter().enumerate() {
                self.sub_h[a * p + b] = self.h[i * m + k];
            }
        }
        if !cholesky_solve(&mut self.sub_h[..p * p], &mut self.sub_f[..p], p) {
            return false;
        }
        self.s.fill(0.0);
        for (a, &i) in self.idx.iter().enumerate() {
            self.s[i] = self.sub_f[a];
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One joint, a flexor (moment arm +r: it lengthens as q grows, so it pulls q down) and
    /// an extensor (-r). Gravity-like need: the muscles must apply +tau.
    fn pair(r: f64) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 1, &[r, -r])
    }

    #[test]
    fn a_load_goes_to_the_muscle_that_can_carry_it_and_the_other_stays_at_offset() {
        let g = pair(0.02);
        let mut s = NeededTensions::new(2, 1);
        let mut out = [0.0; 2];
        // Muscles must apply +2 N m: only the extensor (-G^T T = +r T) can.
        s.solve(&g, &[2.0], &[5.0, 5.0], 1e-4, &mut out).unwrap();
        assert!((out[0] - 5.0).abs() < 1e-9, "flexor at offset: {out:?}");
        // Its offset's torque (-0.02 * 5 + 0.02 * 5 = 0) cancels; it carries 2 / 0.02 = 100 N.
        assert!(
            (out[1] - 105.0).abs() < 0.05,
            "extensor carries the load: {out:?}"
        );
        // The other direction loads the flexor.
        s.solve(&g, &[-1.0], &[5.0, 5.0], 1e-4, &mut out).unwrap();
        assert!(
            (out[0] - 55.0).abs() < 0.05 && (out[1] - 5.0).abs() < 1e-9,
            "{out:?}"
        );
    }

    #[test]
    fn no_need_is_offset_tension_and_a_shared_load_is_shared() {
        let mut s = NeededTensions::new(3, 1);
        let mut out = [0.0; 3];
        // Two extensors of equal arm share a load equally (least squares), the flexor idles.
        let g = DMatrix::from_row_slice(3, 1, &[0.02, -0.02, -0.02]);
        s.solve(&g, &[0.0], &[2.0, 2.0, 2.0], 1e-3, &mut out)
            .unwrap();
        // The offsets alone apply -G^T T0 = +0.04 N m; cancelling it needs the flexor.
        assert!(out[1] == 2.0 && out[2] == 2.0 && out[0] > 2.0, "{out:?}");
        s.solve(&g, &[1.04], &[2.0, 2.0, 2.0], 1e-4, &mut out)
            .unwrap();
        assert!((out[1] - out[2]).abs() < 1e-9, "shared equally: {out:?}");
        assert!((out[1] - 2.0 - 25.0).abs() < 0.05, "{out:?}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut s = NeededTensions::new(2, 1);
        let mut out = [0.0; 2];
        let g = pair(0.02);
        assert!(s.solve(&g, &[1.0], &[0.0; 2], 0.0, &mut out).is_err());
        assert!(s.solve(&g, &[f64::NAN], &[0.0; 2], 1e-3, &mut out).is_err());
        assert!(s.solve(&g, &[1.0, 2.0], &[0.0; 2], 1e-3, &mut out).is_err());
    }
}
