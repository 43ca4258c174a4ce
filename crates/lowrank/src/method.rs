//! What every windowed method shares: stopping rules, the solve report and the [`WindowMethod`] trait.

use faer::reborrow::ReborrowMut;
use faer::{Mat, MatMut, MatRef};

use crate::error::check;
use crate::{LowRankError, Mask};

/// When an iterative method stops: at most `max_iterations`, and converged once the method's residual is at
/// most `tolerance`. Every residual is relative to the data's scale, so one tolerance fits millimetres and
/// metres alike (scaling the data by any factor leaves the iterations unchanged):
///
/// ```text
/// truncated SVD (SVDimpute)  ||P_Omega^perp(Z_new - Z_old)||_F^2 / ||P_Omega(X)||_F^2
///                            (Mazumder, Hastie & Tibshirani 2010, JMLR 11, step 2(a)ii, against the data)
/// SoftImpute                 ||Z_new - Z_old||_F^2 / ||Z_old||_F^2        (the same paper, step 2(a)ii)
/// SVT                        ||P_Omega(X_k - M)||_F / ||P_Omega(M)||_F
///                            (Cai, Candes & Shen 2010, SIAM J. Optim. 20(4), eq. (5.5))
/// RPCA                       ||P_Omega(D - A - E)||_F / ||P_Omega(D)||_F  (Lin, Chen & Ma 2010, inexact ALM)
/// NNMF                       one iteration's decrease of the masked squared error over its value at the start
/// PCA fill refinement        largest change of a filled entry, in column standard deviations
/// ```
/// Each method's parameters name its residual again where its `stopping` field is documented.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stopping {
    /// Most iterations before [`LowRankError::NotConverged`] is returned.
    pub max_iterations: usize,
    /// The method's relative residual (above) at which it has converged.
    pub tolerance: f64,
}

impl Stopping {
    /// A stopping rule.
    pub const fn new(max_iterations: usize, tolerance: f64) -> Self {
        Self {
            max_iterations,
            tolerance,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), LowRankError> {
        check(
            self.max_iterations > 0,
            "max_iterations",
            self.max_iterations as f64,
            "must be at least 1",
        )?;
        check(
            self.tolerance.is_finite() && self.tolerance > 0.0,
            "tolerance",
            self.tolerance,
            "must be finite and > 0",
        )
    }
}

/// A threshold that is either absolute or relative to the data's scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// In the data's units.
    Absolute(f64),
    /// A fraction of the Frobenius norm of the observed data, `f * ||P_Omega(X)||_F`; scale-free, so the same
    /// value works for millimetres and metres.
    Relative(f64),
    /// This multiple of the noise level read off the singular values of the filled window by Gavish & Donoho's
    /// estimator: the edge of the noise singular values, see [`crate::gavish_donoho_soft_threshold`]. It adapts
    /// to the data: near zero on clean data (little shrinkage, little bias), the noise's own scale on noisy
    /// data.
    GavishDonoho(f64),
}

impl Threshold {
    pub(crate) fn validate(self, name: &'static str) -> Result<(), LowRankError> {
        let v = match self {
            Self::Absolute(v) | Self::Relative(v) | Self::GavishDonoho(v) => v,
        };
        check(v.is_finite() && v >= 0.0, name, v, "must be finite and >= 0")
    }

    /// The threshold in the data's units. `observed_norm` is `||P_Omega(X)||_F`; `noise_edge` computes the
    /// Gavish-Donoho noise edge of the filled window and is called only for [`Threshold::GavishDonoho`].
    pub(crate) fn resolve(
        self,
        observed_norm: f64,
        noise_edge: impl FnOnce() -> Result<f64, LowRankError>,
    ) -> Result<f64, LowRankError> {
        Ok(match self {
            Self::Absolute(v) => v,
            Self::Relative(f) => f * observed_norm,
            Self::GavishDonoho(f) => f * noise_edge()?,
        })
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// Iterations run (1 for a direct method).
    pub iterations: usize,
    /// The method's stopping residual at the end (0 for a direct method).
    pub residual: f64,
    /// Rank of the low-rank estimate.
    pub rank: usize,
}

/// A low-rank method solved over a fixed-shape window, allocation-free once built.
///
/// Every method's workspace implements it, so [`crate::Streaming`] and [`crate::hankel`] work with each of them.
/// Methods are row-permutation equivariant (the solution of a row-permuted matrix is the row-permuted solution),
/// which lets the streaming operator keep its window as a ring of rows.
pub trait WindowMethod: Sized {
    /// The method's parameters.
    type Params;

    /// A workspace for `rows x cols` windows. Validates `params`.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when a parameter is out of range.
    fn with_shape(rows: usize, cols: usize, params: &Self::Params) -> Result<Self, LowRankError>;

    /// Solves on `data` (entries where `mask` is `false` are ignored and may be `NaN`) and writes the estimate of
    /// every entry into `estimate`. With `warm`, `estimate` and the method's internal state hold a previous
    /// solution to start from; otherwise the method starts cold.
    ///
    /// # Errors
    /// [`LowRankError::NotConverged`], [`LowRankError::SvdNotConverged`], or a data error of the method.
    fn solve(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        estimate: MatMut<'_, f64>,
        warm: bool,
    ) -> Result<Solution, LowRankError>;

    /// Seeds the method's internal state of row `dst` from row `src` shifted left by `shift` columns (see
    /// [`seed_row`]), before a warm solve in which `dst` holds a new frame. Methods without per-entry state do
    /// nothing.
    fn seed_row(&mut self, dst: usize, src: usize, shift: usize) {
        let _ = (dst, src, shift);
    }

    /// `true` when observed entries are returned unchanged (gap filling), `false` when they are denoised too.
    fn keeps_observed(&self) -> bool;
}

/// Copies row `src` of `m` into row `dst`, shifted left by `shift` columns: `dst[c] = src[c + shift]` for
/// `c + shift < cols`, and `dst[c] = src[c]` for the last `shift` columns (the newest block repeats).
pub fn seed_row(m: MatMut<'_, f64>, dst: usize, src: usize, shift: usize) {
    let mut m = m;
    let cols = m.ncols();
    for c in 0..cols {
        let from = if c + shift < cols { c + shift } else { c };
        m[(dst, c)] = m[(src, from)];
    }
}

/// Writes the observed entries of `data` into `out`.
pub(crate) fn keep_observed(data: MatRef<'_, f64>, mask: &Mask, out: MatMut<'_, f64>) {
    let mut out = out;
    for j in 0..data.ncols() {
        for i in 0..data.nrows() {
            if mask.get(i, j) {
                out[(i, j)] = data[(i, j)];
            }
        }
    }
}

/// `out = P_Omega(data)`: the observed entries, zero elsewhere (`out` an owned workspace matrix, so that the
/// iterations read contiguous columns).
///
/// # Panics
/// On a shape mismatch.
#[track_caller]
pub(crate) fn fill_observed(data: MatRef<'_, f64>, mask: &Mask, out: &mut Mat<f64>) {
    assert!(
        out.nrows() == data.nrows() && out.ncols() == data.ncols(),
        "workspace shape mismatch"
    );
    for j in 0..data.ncols() {
        let source = data.col(j);
        for ((d, &m), i) in out.col_as_slice_mut(j).iter_mut().zip(mask.column(j)).zip(0..) {
            *d = if m { source[i] } else { 0.0 };
        }
    }
}

/// Column `j` of a matrix whose columns are contiguous (a workspace's own matrices, `Mat`s or views of them).
///
/// # Panics
/// If the rows of `m` are not contiguous (not reached: only workspace matrices are passed).
#[track_caller]
pub(crate) fn column(m: MatRef<'_, f64>, j: usize) -> &[f64] {
    m.col(j)
        .try_as_col_major()
        .expect("workspace matrices have contiguous columns")
        .as_slice()
}

/// `dst = P_Omega(data) + P_Omega^perp(fill)`.
pub(crate) fn merge(data: MatRef<'_, f64>, mask: &Mask, fill: MatRef<'_, f64>, dst: MatMut<'_, f64>) {
    let mut dst = dst;
    for j in 0..data.ncols() {
        for i in 0..data.nrows() {
            dst[(i, j)] = if mask.get(i, j) {
                data[(i, j)]
            } else {
                fill[(i, j)]
            };
        }
    }
}

/// Fills missing entries of `out` with the mean of the observed entries of their column (observed entries copied).
pub(crate) fn mean_fill(
    data: MatRef<'_, f64>,
    mask: &Mask,
    out: MatMut<'_, f64>,
) -> Result<(), LowRankError> {
    let mut out = out;
    for j in 0..data.ncols() {
        let mut sum = 0.0;
        let mut n = 0usize;
        for i in 0..data.nrows() {
            if mask.get(i, j) {
                sum += data[(i, j)];
                n += 1;
            }
        }
        if n == 0 {
            return Err(LowRankError::ColumnNeverObserved { col: j });
        }
        let mean = sum / n as f64;
        for i in 0..data.nrows() {
            out[(i, j)] = if mask.get(i, j) { data[(i, j)] } else { mean };
        }
    }
    Ok(())
}

/// Squared Frobenius norm of `a - b`.
pub(crate) fn dist2(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    let mut sum = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let d = a[(i, j)] - b[(i, j)];
            sum += d * d;
        }
    }
    sum
}

/// Squared Frobenius norm.
pub(crate) fn norm2(a: MatRef<'_, f64>) -> f64 {
    let mut sum = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            sum += a[(i, j)] * a[(i, j)];
        }
    }
    sum
}

/// `dst = src`.
pub(crate) fn copy(src: MatRef<'_, f64>, dst: MatMut<'_, f64>) {
    let mut dst = dst;
    dst.copy_from(src);
}

/// What one iteration of an iterative completion reports to [`iterate`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Step {
    /// The method's stopping residual after the iteration.
    pub residual: f64,
    /// Rank of the estimate the iteration wrote.
    pub rank: usize,
    /// `true` when the method must go on even though the residual meets the tolerance (the truncated SVD raises
    /// its rank once it has converged at the current one).
    pub go_on: bool,
}

impl Step {
    /// A step that stops once `residual` meets the tolerance.
    pub(crate) const fn new(residual: f64, rank: usize) -> Self {
        Self {
            residual,
            rank,
            go_on: false,
        }
    }
}

/// The loop the imputation methods share (`SVDimpute` in [`crate::TsvdWorkspace`], [`crate::SoftImputeWorkspace`],
/// [`crate::SvtWorkspace`]): runs `step(iteration, estimate)` for `iteration = 1, 2, ...` until its residual is
/// at most `stopping.tolerance`, then, with `keep_observed`, writes the observed entries of `data` back into
/// `estimate`. Reaching `stopping.max_iterations` first is [`LowRankError::NotConverged`] with the last residual;
/// an error of `step` is returned at once.
pub(crate) fn iterate(
    stopping: Stopping,
    keep_observed_entries: bool,
    data: MatRef<'_, f64>,
    mask: &Mask,
    estimate: MatMut<'_, f64>,
    mut step: impl FnMut(usize, MatMut<'_, f64>) -> Result<Step, LowRankError>,
) -> Result<Solution, LowRankError> {
    let mut estimate = estimate;
    let mut residual = f64::INFINITY;
    for iteration in 1..=stopping.max_iterations {
        let s = step(iteration, estimate.rb_mut())?;
        residual = s.residual;
        if residual <= stopping.tolerance && !s.go_on {
            if keep_observed_entries {
                keep_observed(data, mask, estimate.rb_mut());
            }
            return Ok(Solution {
                iterations: iteration,
                residual,
                rank: s.rank,
            });
        }
    }
    Err(LowRankError::NotConverged {
        iterations: stopping.max_iterations,
        residual,
    })
}

/// The start of an imputation loop, warm or cold: `filled = P_Omega(data) + P_Omega^perp(start)`, where `start`
/// is the previous solution in `estimate` (warm) or the column means of the observed entries (cold, and then
/// `estimate = filled` too).
///
/// # Errors
/// [`LowRankError::ColumnNeverObserved`] on a cold start with a column without observed entries.
pub(crate) fn start_filled(
    data: MatRef<'_, f64>,
    mask: &Mask,
    estimate: MatMut<'_, f64>,
    filled: MatMut<'_, f64>,
    warm: bool,
) -> Result<(), LowRankError> {
    let mut estimate = estimate;
    let mut filled = filled;
    if warm {
        merge(data, mask, estimate.as_ref(), filled.rb_mut());
    } else {
        mean_fill(data, mask, filled.rb_mut())?;
        estimate.copy_from(filled.as_ref());
    }
    Ok(())
}

/// Solves `(G + ridge I) x = b` in place (`b` becomes `x`) from the lower triangle of the symmetric `G` (its
/// leading `b.len()` rows and columns), by Cholesky factorisation (`G` is overwritten by the factor).
///
/// With `ridge > 0` a pivot below `ridge` is raised to it, so a positive semi-definite `G` always solves
/// (`true`). With `ridge = 0` a pivot not above `1e-12` of its diagonal entry means `G` is singular (or not
/// positive definite): `false`, and `b` is unspecified.
pub(crate) fn cholesky_solve(g: MatMut<'_, f64>, b: &mut [f64], ridge: f64) -> bool {
    let mut g = g;
    let r = b.len();
    for k in 0..r {
        let start = g[(k, k)];
        let mut d = start + ridge;
        for p in 0..k {
            d -= g[(k, p)] * g[(k, p)];
        }
        let d = if ridge > 0.0 {
            d.max(ridge)
        } else if d > 1e-12 * start {
            d
        } else {
            return false;
        }
        .sqrt();
        g[(k, k)] = d;
        for i in k + 1..r {
            let mut s = g[(i, k)];
            for p in 0..k {
                s -= g[(i, p)] * g[(k, p)];
            }
            g[(i, k)] = s / d;
        }
    }
    for i in 0..r {
        let mut s = b[i];
        for p in 0..i {
            s -= g[(i, p)] * b[p];
        }
        b[i] = s / g[(i, i)];
    }
    for i in (0..r).rev() {
        let mut s = b[i];
        for p in i + 1..r {
            s -= g[(p, i)] * b[p];
        }
        b[i] = s / g[(i, i)];
    }
    true
}
