//! SoftImpute: nuclear-norm regularised matrix completion, Mazumder, Hastie & Tibshirani (2010).

use faer::reborrow::ReborrowMut;
use faer::{Mat, MatMut, MatRef, Par};

use crate::method::{self, Solution, Step, Stopping, Threshold, WindowMethod};
use crate::svd::{SvdAlgorithm, SvdScratch, frobenius_masked};
use crate::svt::Completion;
use crate::tsvd::gavish_donoho_soft_threshold;
use crate::{LowRankError, Mask};

/// Parameters of [`soft_impute`] and [`SoftImputeWorkspace`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftImputeParams {
    /// The regularisation `lambda` (singular value shrinkage).
    pub lambda: Threshold,
    /// Stops when `||Z_new - Z_old||_F^2 / ||Z_old||_F^2 < tolerance` (the paper's step 2(a)ii).
    pub stopping: Stopping,
    /// Return observed entries unchanged instead of their low-rank estimate. Off by default: SoftImpute's
    /// estimate `Z` is returned for every entry, which denoises the observed ones too.
    pub keep_observed: bool,
    /// How the SVD of each iteration is computed.
    pub svd: SvdAlgorithm,
    /// Parallelism of the SVD and products.
    pub par: Par,
}

impl Default for SoftImputeParams {
    fn default() -> Self {
        Self {
            lambda: Threshold::Relative(0.01),
            stopping: Stopping::new(1000, 1e-9),
            keep_observed: false,
            svd: SvdAlgorithm::Gram,
            par: Par::Seq,
        }
    }
}

impl SoftImputeParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), LowRankError> {
        self.lambda.validate("lambda")?;
        self.stopping.validate()
    }
}

/// Workspace of SoftImpute for `rows x cols` matrices; allocation-free after [`SoftImputeWorkspace::new`].
///
/// ```text
/// minimise 1/2 ||P_Omega(X) - P_Omega(Z)||_F^2 + lambda ||Z||_*
/// Z_old = 0 (cold start) or the previous solution (warm start)
/// repeat  Z_new = S_lambda(P_Omega(X) + P_Omega^perp(Z_old))
///         until ||Z_new - Z_old||_F^2 / ||Z_old||_F^2 < eps;   Z_old = Z_new
/// ```
/// where `S_lambda` soft-thresholds the singular values by `lambda` (Mazumder, Hastie & Tibshirani 2010,
/// "Spectral regularization algorithms for learning large incomplete matrices", JMLR 11, Algorithm 1).
#[derive(Debug)]
pub struct SoftImputeWorkspace {
    params: SoftImputeParams,
    svd: SvdScratch,
    filled: Mat<f64>,
    /// `Z_old` during an iteration.
    previous: Mat<f64>,
}

impl SoftImputeWorkspace {
    /// Buffers for `rows x cols` matrices.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when `params` are out of range.
    pub fn new(rows: usize, cols: usize, params: &SoftImputeParams) -> Result<Self, LowRankError> {
        params.validate()?;
        Ok(Self {
            params: *params,
            svd: SvdScratch::with_algorithm(rows, cols, params.par, params.svd),
            filled: Mat::zeros(rows, cols),
            previous: Mat::zeros(rows, cols),
        })
    }

    /// Completes and denoises `data` (missing where `mask` is `false`) into `out`, cold-started.
    ///
    /// # Errors
    /// See [`WindowMethod::solve`].
    ///
    /// # Panics
    /// On a shape mismatch.
    #[track_caller]
    pub fn complete_into(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        out: MatMut<'_, f64>,
    ) -> Result<Solution, LowRankError> {
        self.solve(data, mask, out, false)
    }
}

impl WindowMethod for SoftImputeWorkspace {
    type Params = SoftImputeParams;

    fn with_shape(rows: usize, cols: usize, params: &SoftImputeParams) -> Result<Self, LowRankError> {
        Self::new(rows, cols, params)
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
        let (svd, filled, previous) = (&mut self.svd, &mut self.filled, &mut self.previous);
        let lambda = self.params.lambda.resolve(frobenius_masked(data, mask), || {
            // The noise edge of the window as the loop first sees it: the warm start, or column means.
            if warm {
                method::merge(data, mask, estimate.as_ref(), filled.as_mut());
            } else {
                method::mean_fill(data, mask, filled.as_mut())?;
            }
            svd.compute(filled.as_ref())?;
            Ok(gavish_donoho_soft_threshold(svd.values(), rows, cols))
        })?;
        if !warm {
            estimate.fill(0.0);
        }
        method::iterate(
            self.params.stopping,
            self.params.keep_observed,
            data,
            mask,
            estimate,
            |_, mut estimate| {
                // `estimate` holds Z_old.
                method::merge(data, mask, estimate.as_ref(), filled.as_mut());
                // Keep Z_old to measure the change.
                method::copy(estimate.as_ref(), previous.as_mut());
                let rank = svd.shrink(filled.as_ref(), lambda, estimate.rb_mut())?;
                let old = method::norm2(previous.as_ref());
                let change = method::dist2(estimate.as_ref(), previous.as_ref());
                let residual = if old > 0.0 {
                    change / old
                } else if change == 0.0 {
                    0.0
                } else {
                    f64::INFINITY
                };
                Ok(Step::new(residual, rank))
            },
        )
    }

    fn keeps_observed(&self) -> bool {
        self.params.keep_observed
    }
}

/// SoftImpute of `data` (missing where `mask` is `false`); allocates its workspace and output.
///
/// # Errors
/// See [`WindowMethod::solve`].
///
/// # Panics
/// On a shape mismatch between `data` and `mask`.
#[track_caller]
pub fn soft_impute(
    data: MatRef<'_, f64>,
    mask: &Mask,
    params: &SoftImputeParams,
) -> Result<Completion, LowRankError> {
    let mut ws = SoftImputeWorkspace::new(data.nrows(), data.ncols(), params)?;
    let mut matrix = Mat::zeros(data.nrows(), data.ncols());
    let solution = ws.complete_into(data, mask, matrix.as_mut())?;
    Ok(Completion { matrix, solution })
}
