//! The joint-space normal equations `(sum_i w_i g_i g_i^T + r I) y = b` over chosen rows
//! `g_i` of the moment arms G, solved in place: the solve the pose hold and the
//! torque-neutral compensation share (joints x joints, a dozen unknowns, per cycle).
//!
//! Why its own type: both build the same weighted sum of outer products and factor it
//! with Cholesky, and nalgebra's `Cholesky::new` takes its matrix by value. Swapping the
//! matrix out of the workspace and back (`Cholesky::unpack`) keeps the per-cycle solve free
//! of allocation; only a failed factorization, which a non-finite moment arm or weight
//! causes, allocates a fresh matrix.

use nalgebra::{DMatrix, DVector, linalg::Cholesky};

use super::error::LawError;

/// Workspace of one joint-space normal-equation solve, allocated once.
#[derive(Debug, Clone)]
pub(crate) struct NormalEquations {
    joints: usize,
    /// The normal matrix, joints x joints, in the unit of `w g g^T` (m²/rad² times w's).
    a: DMatrix<f64>,
    /// The right-hand side `b`, and after [`Self::solve`] the solution `y`.
    pub(crate) rhs: DVector<f64>,
}

impl NormalEquations {
    /// A workspace for `joints` unknowns.
    pub(crate) fn new(joints: usize) -> Self {
        Self {
            joints,
            a: DMatrix::zeros(joints, joints),
            rhs: DVector::zeros(joints),
        }
    }

    /// Empties the normal matrix (the right-hand side is the caller's).
    pub(crate) fn clear(&mut self) {
        self.a.fill(0.0);
    }

    /// Adds `w g_i g_i^T`, `g_i` row `i` of `g` (joints columns).
    pub(crate) fn add_row(&mut self, w: f64, g: &DMatrix<f64>, i: usize) {
        let gi = g.row(i);
        for p in 0..self.joints {
            let wp = w * gi[p];
            if wp == 0.0 {
                continue;
            }
            for q in 0..self.joints {
                self.a[(p, q)] += wp * gi[q];
            }
        }
    }

    /// Adds `r` to the diagonal.
    pub(crate) fn add_diagonal(&mut self, r: f64) {
        for p in 0..self.joints {
            self.a[(p, p)] += r;
        }
    }

    /// Solves for `rhs` in place; an error naming `item` when the matrix is not positive
    /// definite (the workspace is then rebuilt, and `rhs` is unspecified).
    pub(crate) fn solve(&mut self, item: &'static str) -> Result<(), LawError> {
        let a = std::mem::replace(&mut self.a, DMatrix::zeros(0, 0));
        let Some(ch) = Cholesky::new(a) else {
            self.a = DMatrix::zeros(self.joints, self.joints);
            return Err(LawError::NotPositiveDefinite { item });
        };
        ch.solve_mut(&mut self.rhs);
        self.a = ch.unpack();
        Ok(())
    }

    /// `g_i . y`: row `i` of `g` against the last solution, in the unit of `g y`.
    pub(crate) fn row_dot(&self, g: &DMatrix<f64>, i: usize) -> f64 {
        g.row(i)
            .iter()
            .zip(self.rhs.iter())
            .map(|(a, b)| a * b)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_rows_and_a_diagonal_solve_as_by_hand() {
        // Rows (1, 0) w 2 and (1, 1) w 1, r 1: A = [[4, 1], [1, 2]]; b = (5, 3) -> y = (1, 1).
        let g = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 1.0, 1.0]);
        let mut ne = NormalEquations::new(2);
        ne.clear();
        ne.add_row(2.0, &g, 0);
        ne.add_row(1.0, &g, 1);
        ne.add_diagonal(1.0);
        ne.rhs.copy_from_slice(&[5.0, 3.0]);
        ne.solve("test").unwrap();
        assert!((ne.rhs[0] - 1.0).abs() < 1e-12 && (ne.rhs[1] - 1.0).abs() < 1e-12);
        assert!((ne.row_dot(&g, 1) - 2.0).abs() < 1e-12);
        // The workspace is reusable after a solve, and a singular matrix is an error.
        ne.clear();
        ne.add_row(1.0, &g, 0);
        ne.rhs.copy_from_slice(&[1.0, 1.0]);
        assert!(matches!(
            ne.solve("test"),
            Err(LawError::NotPositiveDefinite { item: "test" })
        ));
        ne.clear();
        ne.add_diagonal(2.0);
        ne.rhs.copy_from_slice(&[4.0, 2.0]);
        ne.solve("test").unwrap();
        assert!((ne.rhs[0] - 2.0).abs() < 1e-12 && (ne.rhs[1] - 1.0).abs() < 1e-12);
    }
}
