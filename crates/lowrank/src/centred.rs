//! Column centring around any [`WindowMethod`]: the method sees the window minus the mean of each column's
//! observed entries, and the means are added back to its estimate.

use faer::{Mat, MatMut, MatRef};

use crate::method::{Solution, WindowMethod};
use crate::{LowRankError, Mask};

/// Method `M` on the column-centred window, allocation-free once built.
///
/// A skeleton window is dominated by where the body is, not by how it moves: uncentred, the first singular
/// triplet is the mean pose, thresholds relative to the data's norm are set by the distance to the lab's origin,
/// and soft thresholding (SoftImpute, SVT, robust PCA) shrinks the mean pose itself, a bias of the threshold's
/// size on every entry. Centring is the first step of PCA (Jolliffe 2002, "Principal Component Analysis",
/// ch. 1); with missing entries the mean of the observed entries of each column is used.
///
/// ```text
/// mu_j = mean { X[i, j] : (i, j) in Omega },   X_c = X - 1 mu^T on Omega
/// X_hat = M(X_c) + 1 mu^T
/// ```
/// Row-permutation equivariance is kept (the means do not depend on the row order), so it runs in
/// [`crate::Streaming`] and [`crate::hankel`]. A warm start moves the previous estimate to the new means.
#[derive(Debug)]
pub struct Centred<M: WindowMethod> {
    method: M,
    shifted: Mat<f64>,
    means: Vec<f64>,
}

impl<M: WindowMethod> Centred<M> {
    /// The wrapped method's workspace.
    pub const fn inner(&self) -> &M {
        &self.method
    }

    /// Column means of the observed entries of the last solve.
    pub fn means(&self) -> &[f64] {
        &self.means
    }
}

impl<M: WindowMethod> WindowMethod for Centred<M> {
    type Params = M::Params;

    fn with_shape(rows: usize, cols: usize, params: &M::Params) -> Result<Self, LowRankError> {
        Ok(Self {
            method: M::with_shape(rows, cols, params)?,
            shifted: Mat::zeros(rows, cols),
            means: vec![0.0; cols],
        })
    }

    #[track_caller]
    fn solve(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        estimate: MatMut<'_, f64>,
        warm: bool,
    ) -> Result<Solution, LowRankError> {
        let mut estimate = estimate;
        let (rows, cols) = (data.nrows(), data.ncols());
        assert!(
            estimate.nrows() == rows && estimate.ncols() == cols,
            "estimate shape mismatch"
        );
        mask.validate(data)?;
        for j in 0..cols {
            let mut sum = 0.0;
            let mut n = 0usize;
            for i in 0..rows {
                if mask.get(i, j) {
                    sum += data[(i, j)];
                    n += 1;
                }
            }
            if n == 0 {
                return Err(LowRankError::ColumnNeverObserved { col: j });
            }
            let mean = sum / n as f64;
            self.means[j] = mean;
            for i in 0..rows {
                self.shifted[(i, j)] = if mask.get(i, j) { data[(i, j)] - mean } else { 0.0 };
                if warm {
                    estimate[(i, j)] -= mean;
                }
            }
        }
        let result = self
            .method
            .solve(self.shifted.as_ref(), mask, estimate.as_mut(), warm);
        for j in 0..cols {
            let mean = self.means[j];
            for i in 0..rows {
                estimate[(i, j)] += mean;
            }
        }
        result
    }

    fn seed_row(&mut self, dst: usize, src: usize, shift: usize) {
        self.method.seed_row(dst, src, shift);
    }

    fn keeps_observed(&self) -> bool {
        self.method.keeps_observed()
    }
}
