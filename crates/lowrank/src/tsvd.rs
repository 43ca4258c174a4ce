//! Truncated SVD denoising, with the rank fixed, chosen by energy, or by the Gavish-Donoho optimal hard threshold;
//! missing entries are imputed by iterating the truncated SVD (`SVDimpute`).

use faer::reborrow::ReborrowMut;
use faer::{Mat, MatMut, MatRef, Par};

use crate::error::check;
use crate::method::{self, Solution, Step, Stopping, WindowMethod};
use crate::svd::{SvdAlgorithm, SvdScratch, frobenius_masked};
use crate::{LowRankError, Mask};

/// How many singular triplets a truncated SVD keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RankRule {
    /// Exactly this many (capped at `min(rows, cols)`).
    Fixed(usize),
    /// The fewest whose squared singular values reach this fraction (in `(0, 1]`) of the total energy.
    ///
    /// ```text
    /// r = min { k : sum_{i<=k} s_i^2 >= fraction * sum_i s_i^2 }
    /// ```
    Energy(f64),
    /// Those above the Gavish-Donoho optimal hard threshold for unknown noise level, see
    /// [`gavish_donoho_threshold`].
    GavishDonoho,
}

impl RankRule {
    pub(crate) fn validate(self) -> Result<(), LowRankError> {
        match self {
            Self::Fixed(_) | Self::GavishDonoho => Ok(()),
            Self::Energy(f) => check(f > 0.0 && f <= 1.0, "rank.energy", f, "must be in (0, 1]"),
        }
    }

    /// The rank this rule picks for a `rows x cols` matrix with singular values `values` (non-increasing).
    pub fn select(self, values: &[f64], rows: usize, cols: usize) -> usize {
        match self {
            Self::Fixed(r) => r.min(values.len()),
            Self::Energy(fraction) => {
                let total: f64 = values.iter().map(|s| s * s).sum();
                if total == 0.0 {
                    return 0;
                }
                let mut acc = 0.0;
                for (k, s) in values.iter().enumerate() {
                    acc += s * s;
                    if acc >= fraction * total * (1.0 - 1e-12) {
                        return k + 1;
                    }
                }
                values.len()
            }
            Self::GavishDonoho => {
                let tau = gavish_donoho_threshold(values, rows, cols);
                values.iter().take_while(|&&s| s > tau).count()
            }
        }
    }
}

/// The Gavish-Donoho coefficient `omega(beta)` for an unknown noise level, `beta = min(m, n) / max(m, n)`.
///
/// ```text
/// omega(beta) ~= 0.56 beta^3 - 0.95 beta^2 + 1.82 beta + 1.43
/// ```
/// (Gavish & Donoho 2014, "The optimal hard threshold for singular values is 4/sqrt(3)", IEEE Trans. Inf.
/// Theory 60(8), eq. (5); the approximation is within 0.02 of the exact `omega` for `beta` in `(0, 1]`.)
pub fn gavish_donoho_omega(beta: f64) -> f64 {
    ((0.56 * beta - 0.95) * beta + 1.82).mul_add(beta, 1.43)
}

/// The Gavish-Donoho optimal hard threshold for singular values of a `rows x cols` matrix in white noise of
/// unknown level: `omega(beta)` times the median singular value.
///
/// ```text
/// tau = omega(beta) * median(s),   beta = min(m, n) / max(m, n)     (Gavish & Donoho 2014, eq. (4))
/// ```
pub fn gavish_donoho_threshold(values: &[f64], rows: usize, cols: usize) -> f64 {
    let k = values.len();
    if k == 0 {
        return 0.0;
    }
    // values are sorted non-increasing, so the median needs no sort (and no allocation).
    let median = if k % 2 == 1 {
        values[k / 2]
    } else {
        0.5 * (values[k / 2 - 1] + values[k / 2])
    };
    let beta = rows.min(cols) as f64 / rows.max(cols) as f64;
    gavish_donoho_omega(beta) * median
}

/// The Gavish-Donoho soft threshold: the edge of the singular values of the noise of a `rows x cols` matrix in
/// white noise of unknown level, estimated from the median singular value, which is where singular value soft
/// thresholding (SoftImpute's `lambda`, SVT's `tau`) stops shrinking pure noise to zero and starts keeping signal.
///
/// ```text
/// sigma sqrt(n) = tau_hard / lambda*(beta)                 (Gavish & Donoho 2014, eq. (11) and Theorem 1)
/// lambda*(beta) = sqrt(2 (beta + 1) + 8 beta / (beta + 1 + sqrt(beta^2 + 14 beta + 1)))
/// edge = sigma (sqrt(m) + sqrt(n)) = sigma sqrt(n) (1 + sqrt(beta)),   n = max(m, n), beta = min / max
/// ```
/// (`tau_hard` is [`gavish_donoho_threshold`]; the bulk edge `sigma (sqrt m + sqrt n)` of the noise's singular
/// values is the Marchenko-Pastur law's, and is the soft threshold of Gavish & Donoho 2017, "Optimal shrinkage
/// of singular values", IEEE Trans. Inf. Theory 63(4), section on soft thresholding.)
pub fn gavish_donoho_soft_threshold(values: &[f64], rows: usize, cols: usize) -> f64 {
    if rows == 0 || cols == 0 {
        return 0.0;
    }
    let beta = rows.min(cols) as f64 / rows.max(cols) as f64;
    let root = beta.mul_add(beta, 14.0f64.mul_add(beta, 1.0)).sqrt();
    let lambda_star = (2.0 * (beta + 1.0) + 8.0 * beta / (beta + 1.0 + root)).sqrt();
    gavish_donoho_threshold(values, rows, cols) * (1.0 + beta.sqrt()) / lambda_star
}

/// Stopping tolerance of the cold start's SoftImpute fill (or the imputation's own tolerance when looser): a
/// squared change of `1e-6` of the data's scale, a relative change of `1e-3`, is close enough for the hard
/// threshold to pick its rank from.
const WARM_UP_TOLERANCE: f64 = 1e-6;

/// Parameters of [`tsvd_denoise`] and [`TsvdWorkspace`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TsvdParams {
    /// How many singular triplets to keep.
    pub rank: RankRule,
    /// Stopping rule of the imputation loop, used only when entries are missing: it stops when the change of
    /// the imputed entries is small against the scale of the data,
    ///
    /// ```text
    /// ||P_Omega^perp(Z_new - Z_old)||_F^2 / ||P_Omega(X)||_F^2 <= tolerance
    /// ```
    /// (the squared relative change of Mazumder, Hastie & Tibshirani 2010, step 2(a)ii, measured against the
    /// observed data rather than the missing entries' own size: scale-free, and not tightened when few entries
    /// are missing).
    pub stopping: Stopping,
    /// Return observed entries unchanged (fill gaps only) instead of their low-rank estimate.
    pub keep_observed: bool,
    /// `Some`: robust PCA by alternating projections (see [`TsvdWorkspace`]): observed entries far from the
    /// low-rank estimate are treated as missing and re-estimated. Needs `keep_observed = false`.
    pub outliers: Option<OutlierTrim>,
    /// How the SVD is computed: [`SvdAlgorithm::Gram`] by default (only the kept triplets' vectors are
    /// computed; the truncation needs the leading singular values, which the Gram path gives to full accuracy).
    pub svd: SvdAlgorithm,
    /// Parallelism of the SVD and products.
    pub par: Par,
}

/// The sparse step of robust truncated SVD ([`TsvdParams::outliers`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutlierTrim {
    /// An observed entry is an outlier when its residual exceeds this many robust standard deviations of all
    /// observed residuals (`1.4826 x` their median absolute value); `> 0`.
    pub threshold: f64,
    /// At most this many re-solves after the first (each after re-marking the outliers); stops early when the
    /// set of outliers does not change; `>= 1`.
    pub passes: usize,
}

impl Default for OutlierTrim {
    fn default() -> Self {
        Self {
            threshold: 3.0,
            passes: 3,
        }
    }
}

impl Default for TsvdParams {
    fn default() -> Self {
        Self {
            rank: RankRule::GavishDonoho,
            stopping: Stopping::new(500, 1e-10),
            keep_observed: false,
            outliers: None,
            svd: SvdAlgorithm::Gram,
            par: Par::Seq,
        }
    }
}

impl TsvdParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), LowRankError> {
        self.rank.validate()?;
        if let Some(trim) = self.outliers {
            let t = trim.threshold;
            check(
                t.is_finite() && t > 0.0,
                "outliers.threshold",
                t,
                "must be finite and > 0",
            )?;
            #[expect(clippy::cast_precision_loss, reason = "a small count, reported in an error")]
            let passes = trim.passes as f64;
            check(trim.passes >= 1, "outliers.passes", passes, "must be >= 1")?;
            check(
                !self.keep_observed,
                "outliers",
                t,
                "needs keep_observed = false (kept observations would be their own residuals)",
            )?;
        }
        self.stopping.validate()
    }
}

/// Result of [`tsvd_denoise`].
#[derive(Debug, Clone, PartialEq)]
pub struct TsvdOutput {
    /// The rank-`rank` estimate of every entry.
    pub denoised: Mat<f64>,
    /// Singular values of the (last filled) matrix, non-increasing.
    pub singular_values: Vec<f64>,
    /// Iterations, residual and rank.
    pub solution: Solution,
}

/// Workspace of truncated SVD denoising for `rows x cols` matrices; allocation-free after [`TsvdWorkspace::new`].
///
/// With a complete mask this is one SVD: the best rank-`r` approximation (Eckart & Young 1936). With missing
/// entries it iterates the hard-thresholded SVD on the filled matrix (`SVDimpute`, Troyanskaya et al. 2001,
/// "Missing value estimation methods for DNA microarrays", Bioinformatics 17(6)). A cold start fills first, by
/// SoftImpute (Mazumder, Hastie & Tibshirani 2010) at the Gavish-Donoho noise edge
/// ([`gavish_donoho_soft_threshold`]) from column means; a warm start begins at the previous solution. The rank
/// `r` is chosen by the rule on the first filled matrix and raised (never lowered) when, converged, the rule
/// picks more on the completed matrix:
///
/// ```text
/// cold:  Z_0 = fixed point of  Z = S_lambda(P_Omega(X) + P_Omega^perp(Z))  from column means
///        (to a squared change of 1e-6 of ||P_Omega(X)||_F^2, or the tolerance when looser)
/// Z_{k+1} = H_r(P_Omega(X) + P_Omega^perp(Z_k))
/// ```
///
/// With [`TsvdParams::outliers`] it is a robust PCA by alternating projections, in the manner of `AltProj`
/// (Netrapalli, Niranjan, Sanghavi, Anandkumar & Jain 2014, "Non-convex robust PCA", NeurIPS): the low-rank
/// step is the truncated SVD above; the sparse step hard-thresholds the residual. Treating an outlier as missing
/// and imputing it is the same as subtracting the hard-thresholded sparse part `S = H_zeta(X - L)`, since then
/// `X - S = L` on the outliers. Unlike `AltProj`'s rank-stage schedule, the threshold `zeta` here is a multiple
/// `k` of the residuals' robust scale, so dense noise within `k` robust standard deviations stays in the
/// low-rank fit (and is denoised by it):
///
/// ```text
/// Omega_0 = Omega;  L_0 = the solve above on Omega_0
/// for p = 1..=passes:
///   R = X - L_{p-1} on Omega;   zeta = max(k * 1.4826 * median_{Omega} |R|,  1e-9 * rms_{Omega} X)
///   Omega_p = { (i, j) in Omega : |R_ij| <= zeta };   stop if Omega_p = Omega_{p-1}
///   L_p = the solve above on Omega_p, warm-started from L_{p-1}
/// ```
#[derive(Debug)]
pub struct TsvdWorkspace {
    params: TsvdParams,
    svd: SvdScratch,
    filled: Mat<f64>,
    /// The entries treated as observed by the last solve: `mask` less the outliers.
    inliers: Mask,
    /// Absolute residuals of the observed entries, for their median.
    residuals: Vec<f64>,
}

impl TsvdWorkspace {
    /// Buffers for `rows x cols` matrices.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when `params` are out of range.
    pub fn new(rows: usize, cols: usize, params: &TsvdParams) -> Result<Self, LowRankError> {
        params.validate()?;
        let trimming = params.outliers.is_some();
        Ok(Self {
            params: *params,
            svd: SvdScratch::with_algorithm(rows, cols, params.par, params.svd),
            filled: Mat::zeros(rows, cols),
            inliers: Mask::all_observed(if trimming { rows } else { 0 }, if trimming { cols } else { 0 }),
            residuals: vec![0.0; if trimming { rows * cols } else { 0 }],
        })
    }

    /// The entries the last solve treated as observed: its mask less the outliers found with
    /// [`TsvdParams::outliers`]; `None` without outlier trimming.
    pub fn inliers(&self) -> Option<&Mask> {
        self.params.outliers.is_some().then_some(&self.inliers)
    }

    /// Denoises (and, where `mask` is `false`, imputes) `data` into `out`, cold-started.
    ///
    /// # Errors
    /// See [`WindowMethod::solve`].
    ///
    /// # Panics
    /// On a shape mismatch.
    #[track_caller]
    pub fn denoise_into(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        out: MatMut<'_, f64>,
    ) -> Result<Solution, LowRankError> {
        self.solve(data, mask, out, false)
    }

    /// Singular values of the last SVD, non-increasing.
    pub fn singular_values(&self) -> &[f64] {
        self.svd.values()
    }
}

impl WindowMethod for TsvdWorkspace {
    type Params = TsvdParams;

    fn with_shape(rows: usize, cols: usize, params: &TsvdParams) -> Result<Self, LowRankError> {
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
        let mut solution = self.solve_masked(data, mask, estimate.rb_mut(), warm)?;
        let Some(trim) = self.params.outliers else {
            return Ok(solution);
        };
        let (rows, cols) = (data.nrows(), data.ncols());
        for j in 0..cols {
            for i in 0..rows {
                self.inliers.set(i, j, mask.get(i, j));
            }
        }
        // Residuals at round-off of the data's scale are never outliers (exactly low-rank data would otherwise
        // trim on noise of 1e-16).
        #[expect(clippy::cast_precision_loss, reason = "entry counts far below 2^52")]
        let floor = 1e-9 * frobenius_masked(data, mask) / (mask.count_observed().max(1) as f64).sqrt();
        for _ in 0..trim.passes {
            let mut n = 0;
            for j in 0..cols {
                for i in 0..rows {
                    if mask.get(i, j) {
                        self.residuals[n] = (data[(i, j)] - estimate[(i, j)]).abs();
                        n += 1;
                    }
                }
            }
            if n == 0 {
                break;
            }
            let (_, median, _) = self.residuals[..n].select_nth_unstable_by(n / 2, f64::total_cmp);
            let zeta = (trim.threshold * 1.4826 * *median).max(floor);
            let mut changed = false;
            for j in 0..cols {
                for i in 0..rows {
                    if mask.get(i, j) {
                        let inlier = (data[(i, j)] - estimate[(i, j)]).abs() <= zeta;
                        changed |= inlier != self.inliers.get(i, j);
                        self.inliers.set(i, j, inlier);
                    }
                }
            }
            if !changed {
                break;
            }
            // The inlier mask leaves the workspace for the solve that reads it (no allocation: an empty mask
            // holds no buffer).
            let inliers = std::mem::replace(&mut self.inliers, Mask::all_observed(0, 0));
            let result = self.solve_masked(data, &inliers, estimate.rb_mut(), true);
            self.inliers = inliers;
            solution = result?;
        }
        Ok(solution)
    }

    fn keeps_observed(&self) -> bool {
        self.params.keep_observed
    }
}

impl TsvdWorkspace {
    /// The truncated SVD (and imputation) on `mask`: the solve without the outlier step.
    #[track_caller]
    fn solve_masked(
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
        if mask.is_complete() {
            self.svd.compute(data)?;
            let rank = self.params.rank.select(self.svd.values(), rows, cols);
            self.svd.truncate(rank, estimate.rb_mut())?;
            if self.params.keep_observed {
                method::keep_observed(data, mask, estimate.rb_mut());
            }
            return Ok(Solution {
                iterations: 1,
                residual: 0.0,
                rank,
            });
        }
        method::start_filled(data, mask, estimate.rb_mut(), self.filled.as_mut(), warm)?;
        let (rule, stopping) = (self.params.rank, self.params.stopping);
        let scale = frobenius_masked(data, mask).powi(2);
        let (svd, filled) = (&mut self.svd, &mut self.filled);
        if !warm {
            // Fill, then denoise: column means are too far from the truth for a hard threshold to start from
            // (they look like noise, the threshold picks too low a rank, and the imputation settles on it), so
            // a cold start first completes the matrix by SoftImpute at the Gavish-Donoho noise edge, which is
            // convex and does not depend on its start. It is only a start, so it stops at the looser of the
            // tolerance and `WARM_UP_TOLERANCE`: on clean data the noise edge is small and SoftImpute's last
            // digits take hundreds of iterations that the hard threshold then redoes anyway.
            svd.compute(filled.as_ref())?;
            let lambda = gavish_donoho_soft_threshold(svd.values(), rows, cols);
            method::iterate(
                Stopping::new(stopping.max_iterations, stopping.tolerance.max(WARM_UP_TOLERANCE)),
                false,
                data,
                mask,
                estimate.rb_mut(),
                |_, mut estimate| {
                    let rank = svd.shrink(filled.as_ref(), lambda, estimate.rb_mut())?;
                    Ok(Step::new(
                        update_missing(mask, estimate.as_ref(), filled.as_mut(), scale),
                        rank,
                    ))
                },
            )?;
        }
        // The rank is chosen on the first filled matrix and only raised, once the imputation has converged at
        // it, when the rule picks more on the completed matrix: re-choosing it every iteration lets it flip
        // between two values, and the imputation then never settles.
        let mut rank: Option<usize> = None;
        method::iterate(
            stopping,
            self.params.keep_observed,
            data,
            mask,
            estimate,
            |_, mut estimate| {
                // `filled` holds P_Omega(X) + P_Omega^perp(Z_k); Z_k is its missing part.
                svd.compute(filled.as_ref())?;
                let picked = rule.select(svd.values(), rows, cols);
                let current = *rank.get_or_insert(picked);
                svd.truncate(current, estimate.rb_mut())?;
                let residual = update_missing(mask, estimate.as_ref(), filled.as_mut(), scale);
                let go_on = residual <= stopping.tolerance && picked > current;
                if go_on {
                    rank = Some(picked);
                }
                Ok(Step {
                    residual,
                    rank: current,
                    go_on,
                })
            },
        )
    }
}

/// Copies the missing entries of `estimate` into `filled` and returns their change relative to the data's
/// scale, `||P_Omega^perp(Z_new - Z_old)||_F^2 / scale` with `scale = ||P_Omega(X)||_F^2` (the absolute change
/// when the observed data are all zero).
fn update_missing(mask: &Mask, estimate: MatRef<'_, f64>, filled: MatMut<'_, f64>, scale: f64) -> f64 {
    let mut filled = filled;
    let mut change = 0.0;
    for j in 0..estimate.ncols() {
        for i in 0..estimate.nrows() {
            if !mask.get(i, j) {
                let z = estimate[(i, j)];
                let old = filled[(i, j)];
                change += (z - old) * (z - old);
                filled[(i, j)] = z;
            }
        }
    }
    if scale > 0.0 { change / scale } else { change }
}

/// Truncated SVD denoising of `data` (missing where `mask` is `false`); allocates its workspace.
///
/// # Errors
/// See [`WindowMethod::solve`].
///
/// # Panics
/// On a shape mismatch between `data` and `mask`.
#[track_caller]
pub fn tsvd_denoise(
    data: MatRef<'_, f64>,
    mask: &Mask,
    params: &TsvdParams,
) -> Result<TsvdOutput, LowRankError> {
    let mut ws = TsvdWorkspace::new(data.nrows(), data.ncols(), params)?;
    let mut denoised = Mat::zeros(data.nrows(), data.ncols());
    let solution = ws.denoise_into(data, mask, denoised.as_mut())?;
    Ok(TsvdOutput {
        denoised,
        singular_values: ws.singular_values().to_vec(),
        solution,
    })
}
