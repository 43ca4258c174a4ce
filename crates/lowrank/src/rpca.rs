//! Robust PCA by principal component pursuit, solved with the inexact augmented Lagrange multiplier method of
//! Lin, Chen & Ma (2010), with missing entries.

use faer::{Mat, MatMut, MatRef, Par};

use crate::error::check;
use crate::method::{Solution, Stopping, WindowMethod};
use crate::svd::{SvdAlgorithm, SvdScratch, frobenius_masked};
use crate::{LowRankError, Mask};

/// Parameters of [`rpca`] and [`RpcaWorkspace`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RpcaParams {
    /// Weight of the sparse term; `None` is `1 / sqrt(rho max(m, n))` with `rho` the observed fraction, which is
    /// `1 / sqrt(max(m, n))` for complete data (Candes, Li, Ma & Wright 2011, Theorems 1.1 and 1.2).
    pub lambda: Option<f64>,
    /// Initial penalty `mu_0`; `None` is `1.25 / ||D||_2` (Lin et al.'s choice).
    pub mu: Option<f64>,
    /// Growth of `mu` per iteration (`rho > 1`; Lin et al. use 1.5 in their code, 1.6 in the paper).
    pub rho: f64,
    /// Stops when `||P_Omega(D - A - E)||_F / ||P_Omega(D)||_F < tolerance` (the paper uses `1e-7`).
    pub stopping: Stopping,
    /// How the SVD of each iteration is computed. [`SvdAlgorithm::Gram`] by default: the threshold `1 / mu_k`
    /// falls towards `1e-7 ||D||_2`, below which the Gram path's singular values lose relative accuracy, but the
    /// entries of the shrunk matrix stay accurate to about `eps ||D||_2` (its triplets that small contribute
    /// no more than that), which is what the stopping rule measures. Measured: the same recovery of a planted
    /// low-rank plus sparse matrix to `1e-6` relative (`tests/parity.rs`), and the same `skelfilt eval` errors as
    /// [`SvdAlgorithm::Faer`] to 0.01 mm on the 10 clean recordings (`rpca_w20h5`, 300 frames, four noises), at
    /// a fraction of the cost.
    pub svd: SvdAlgorithm,
    /// Parallelism of the SVD and products.
    pub par: Par,
}

impl Default for RpcaParams {
    fn default() -> Self {
        Self {
            lambda: None,
            mu: None,
            rho: 1.5,
            stopping: Stopping::new(1000, 1e-7),
            svd: SvdAlgorithm::Gram,
            par: Par::Seq,
        }
    }
}

impl RpcaParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), LowRankError> {
        if let Some(l) = self.lambda {
            check(l.is_finite() && l > 0.0, "lambda", l, "must be finite and > 0")?;
        }
        if let Some(mu) = self.mu {
            check(mu.is_finite() && mu > 0.0, "mu", mu, "must be finite and > 0")?;
        }
        check(
            self.rho.is_finite() && self.rho > 1.0,
            "rho",
            self.rho,
            "must be finite and > 1",
        )?;
        self.stopping.validate()
    }
}

/// Result of [`rpca`].
#[derive(Debug, Clone, PartialEq)]
pub struct RpcaOutput {
    /// The low-rank part `A` (every entry, missing ones included).
    pub low_rank: Mat<f64>,
    /// The sparse part `E` on observed entries (0 on missing entries).
    pub sparse: Mat<f64>,
    /// Iterations, residual and rank of `A`.
    pub solution: Solution,
}

/// Workspace of robust PCA for `rows x cols` matrices; allocation-free after [`RpcaWorkspace::new`].
///
/// Principal component pursuit `min ||A||_* + lambda ||E||_1  s.t.  P_Omega(D) = P_Omega(A + E)` (Candes, Li, Ma
/// & Wright 2011, "Robust principal component analysis?", J. ACM 58(3), with missing entries as in their
/// section 1.6), by the inexact ALM of Lin, Chen & Ma (2010), "The augmented Lagrange multiplier method for exact
/// recovery of corrupted low-rank matrices", arXiv:1009.5055, Algorithm 5:
///
/// ```text
/// Y_0 = D / J(D),  J(D) = max(||D||_2, ||D||_inf / lambda),  E_0 = 0,  mu_0 = 1.25 / ||D||_2
/// A_{k+1} = D_{1/mu_k}(D - E_k + Y_k / mu_k)                  (singular value soft threshold)
/// E_{k+1} = S_{lambda/mu_k}(D - A_{k+1} + Y_k / mu_k)  on Omega,  D - A_{k+1} + Y_k / mu_k off Omega
/// Y_{k+1} = Y_k + mu_k (D - A_{k+1} - E_{k+1}),   mu_{k+1} = min(rho mu_k, 1e7 mu_0)
/// ```
/// with `D` zero off `Omega`: off `Omega` `E` is unconstrained, so the constraint holds there exactly, `Y` stays
/// zero, and the argument of the next singular value threshold there is `A_k` itself. The reported `E` is zero
/// off `Omega`. A warm start keeps `A`, `E`, `Y` and restarts `mu` at `mu_0`.
#[derive(Debug)]
pub struct RpcaWorkspace {
    params: RpcaParams,
    svd: SvdScratch,
    sparse: Mat<f64>,
    dual: Mat<f64>,
    work: Mat<f64>,
    /// `P_Omega(D)`: the observed entries, zero elsewhere (contiguous columns for the iteration's loops).
    observed: Mat<f64>,
    /// The low-rank iterate `A_k`, copied to the caller's estimate at the end of a solve.
    low_rank: Mat<f64>,
    mu0: f64,
}

impl RpcaWorkspace {
    /// Buffers for `rows x cols` matrices.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when `params` are out of range.
    pub fn new(rows: usize, cols: usize, params: &RpcaParams) -> Result<Self, LowRankError> {
        params.validate()?;
        Ok(Self {
            params: *params,
            svd: SvdScratch::with_algorithm(rows, cols, params.par, params.svd),
            sparse: Mat::zeros(rows, cols),
            dual: Mat::zeros(rows, cols),
            work: Mat::zeros(rows, cols),
            observed: Mat::zeros(rows, cols),
            low_rank: Mat::zeros(rows, cols),
            mu0: 0.0,
        })
    }

    /// Splits `data` (missing where `mask` is `false`) into low rank (written to `low_rank`) plus sparse (then in
    /// [`RpcaWorkspace::sparse`]), cold-started.
    ///
    /// # Errors
    /// See [`WindowMethod::solve`].
    ///
    /// # Panics
    /// On a shape mismatch.
    #[track_caller]
    pub fn decompose_into(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        low_rank: MatMut<'_, f64>,
    ) -> Result<Solution, LowRankError> {
        self.solve(data, mask, low_rank, false)
    }

    /// The iterations of the inexact ALM from the current `A`, `E`, `Y` and `mu_0` (see the type's docs).
    fn iterate(&mut self, mask: &Mask, lambda: f64, d_norm: f64) -> Result<Solution, LowRankError> {
        let cols = self.observed.ncols();
        let mu_max = self.mu0 * 1e7;
        let mut mu = self.mu0;
        let mut residual = f64::INFINITY;
        for iteration in 1..=self.params.stopping.max_iterations {
            let inv_mu = 1.0 / mu;
            for j in 0..cols {
                let entries = self
                    .work
                    .col_as_slice_mut(j)
                    .iter_mut()
                    .zip(mask.column(j))
                    .zip(self.observed.col_as_slice(j))
                    .zip(self.sparse.col_as_slice(j))
                    .zip(self.dual.col_as_slice(j))
                    .zip(self.low_rank.col_as_slice(j));
                for (((((w, &m), &d), &e), &y), &a) in entries {
                    // Off Omega, E = D - A_k + Y_k / mu (E is free there), so the argument is A_k itself.
                    *w = if m { d - e + y * inv_mu } else { a };
                }
            }
            let rank = self
                .svd
                .shrink(self.work.as_ref(), inv_mu, self.low_rank.as_mut())?;
            let mut sum = 0.0;
            for j in 0..cols {
                let entries = self
                    .sparse
                    .col_as_slice_mut(j)
                    .iter_mut()
                    .zip(self.dual.col_as_slice_mut(j))
                    .zip(mask.column(j))
                    .zip(self.observed.col_as_slice(j))
                    .zip(self.low_rank.col_as_slice(j));
                for ((((e, y), &m), &d), &a) in entries {
                    if m {
                        let t = d - a + *y * inv_mu;
                        *e = shrink(t, lambda * inv_mu);
                        let r = d - a - *e;
                        *y += mu * r;
                        sum += r * r;
                    } else {
                        // E is free off Omega: the constraint is met exactly and Y stays 0.
                        *e = 0.0;
                        *y = 0.0;
                    }
                }
            }
            residual = sum.sqrt() / d_norm;
            if residual < self.params.stopping.tolerance {
                return Ok(Solution {
                    iterations: iteration,
                    residual,
                    rank,
                });
            }
            mu = (mu * self.params.rho).min(mu_max);
        }
        Err(LowRankError::NotConverged {
            iterations: self.params.stopping.max_iterations,
            residual,
        })
    }

    /// The sparse part `E` of the last solve (0 on missing entries).
    pub fn sparse(&self) -> MatRef<'_, f64> {
        self.sparse.as_ref()
    }
}

/// The soft threshold `S_t(x) = sign(x) max(|x| - t, 0)`, written as one comparison and a select so that it
/// compiles without a data-dependent branch (`x - (-t)` is `x + t` exactly, so the values are those of the
/// two-sided form).
#[inline]
fn shrink(x: f64, t: f64) -> f64 {
    if x.abs() > t { x - t.copysign(x) } else { 0.0 }
}

impl WindowMethod for RpcaWorkspace {
    type Params = RpcaParams;

    fn with_shape(rows: usize, cols: usize, params: &RpcaParams) -> Result<Self, LowRankError> {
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
        crate::method::fill_observed(data, mask, &mut self.observed);
        let observed = mask.count_observed() as f64 / (rows * cols) as f64;
        let lambda = self
            .params
            .lambda
            .unwrap_or(1.0 / (observed * rows.max(cols) as f64).sqrt());
        let d_norm = frobenius_masked(data, mask);
        if d_norm == 0.0 {
            estimate.fill(0.0);
            self.sparse.fill(0.0);
            return Ok(Solution {
                iterations: 0,
                residual: 0.0,
                rank: 0,
            });
        }
        if !warm || self.mu0 == 0.0 {
            let mut inf = 0.0_f64;
            for j in 0..cols {
                inf = self
                    .observed
                    .col_as_slice(j)
                    .iter()
                    .fold(inf, |m, v| m.max(v.abs()));
            }
            self.svd.compute(self.observed.as_ref())?;
            let spectral = self.svd.values()[0];
            let scale = spectral.max(inf / lambda);
            for j in 0..cols {
                for (y, &d) in self
                    .dual
                    .col_as_slice_mut(j)
                    .iter_mut()
                    .zip(self.observed.col_as_slice(j))
                {
                    *y = d / scale;
                }
            }
            self.sparse.fill(0.0);
            self.low_rank.fill(0.0);
            self.mu0 = self.params.mu.unwrap_or(1.25 / spectral);
        } else {
            self.low_rank.copy_from(estimate.as_ref());
            for j in 0..cols {
                for (y, &m) in self.dual.col_as_slice_mut(j).iter_mut().zip(mask.column(j)) {
                    if !m {
                        *y = 0.0;
                    }
                }
            }
        }
        let result = self.iterate(mask, lambda, d_norm);
        estimate.copy_from(self.low_rank.as_ref());
        result
    }

    fn seed_row(&mut self, dst: usize, src: usize, shift: usize) {
        crate::method::seed_row(self.sparse.as_mut(), dst, src, shift);
        crate::method::seed_row(self.dual.as_mut(), dst, src, shift);
    }

    fn keeps_observed(&self) -> bool {
        false
    }
}

/// Robust PCA of `data` (missing where `mask` is `false`); allocates its workspace and outputs.
///
/// # Errors
/// See [`WindowMethod::solve`].
///
/// # Panics
/// On a shape mismatch between `data` and `mask`.
#[track_caller]
pub fn rpca(data: MatRef<'_, f64>, mask: &Mask, params: &RpcaParams) -> Result<RpcaOutput, LowRankError> {
    let mut ws = RpcaWorkspace::new(data.nrows(), data.ncols(), params)?;
    let mut low_rank = Mat::zeros(data.nrows(), data.ncols());
    let solution = ws.decompose_into(data, mask, low_rank.as_mut())?;
    Ok(RpcaOutput {
        low_rank,
        sparse: ws.sparse.clone(),
        solution,
    })
}
