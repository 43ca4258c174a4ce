//! Singular value thresholding (SVT) matrix completion, Cai, Candes & Shen (2010).

use faer::reborrow::ReborrowMut;
use faer::{Mat, MatMut, MatRef, Par};

use crate::error::check;
use crate::method::{self, Solution, Step, Stopping, Threshold, WindowMethod};
use crate::svd::{SvdAlgorithm, SvdScratch, frobenius_masked};
use crate::tsvd::gavish_donoho_soft_threshold;
use crate::{LowRankError, Mask};

/// Parameters of [`svt_complete`] and [`SvtWorkspace`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvtParams {
    /// Singular value threshold `tau`; `None` is the norm of the observed data, the scale-free form of the
    /// paper's `tau = 5 n`:
    ///
    /// ```text
    /// tau = ||P_Omega(M)||_F
    /// ```
    /// Cai, Candes & Shen (2010, section 5.1.1) set `tau = 5 n` for `n x n` test matrices `M = M_L M_R^T` with
    /// standard normal factors, where `||P_Omega(M)||_F ~ sqrt(p r) n`: over their table 5.1 that is `0.6` to
    /// `4.6 ||P_Omega(M)||_F`. A `tau` in the data's units (`Threshold::Absolute(5 sqrt(m n))`) is not
    /// scale-free: in metres it is above the whole spectrum of a skeleton recording and SVT needs thousands of
    /// iterations; in millimetres it barely thresholds.
    pub tau: Option<Threshold>,
    /// Step size `delta`; `None` is the paper's `1.2 m n / |Omega|` (1.2 over the observed fraction), or `1`
    /// with [`SvtParams::accelerated`].
    pub step: Option<f64>,
    /// Nesterov-accelerated dual ascent with adaptive restart instead of the paper's plain one (default
    /// `false`). SVT is gradient ascent on the dual of `min tau ||X||_* + ||X||_F^2 / 2` subject to the
    /// constraint, whose gradient `P_Omega(M - D_tau(Y))` is 1-Lipschitz; the accelerated iteration has the
    /// same fixed point (and stopping rule) and reaches it in fewer iterations (measured: about half as many
    /// per streaming push at `W = 20`, a third to a twentieth offline, fewer the tighter the tolerance; see
    /// docs/lowrank.md):
    ///
    /// ```text
    /// Z^k     = W^{k-1} + delta P_Omega(M - X^k),  X^k = D_tau(W^{k-1})
    /// t_k     = (1 + sqrt(1 + 4 t_{k-1}^2)) / 2,  beta_k = (t_{k-1} - 1) / t_k,  t_0 = 1
    /// restart (beta_k = 0, t_k = 1) when <Z^k - W^{k-1}, Z^k - Z^{k-1}> < 0  (the gradient disagrees)
    /// W^k     = Z^k + beta_k (Z^k - Z^{k-1})
    /// ```
    /// (Huang, Ma & Goldfarb 2013, "Accelerated linearized Bregman method", J. Sci. Comput. 54, which
    /// accelerates the linearized Bregman iteration that SVT is; the momentum of Beck & Teboulle 2009, FISTA;
    /// the gradient restart of O'Donoghue & Candes 2015, "Adaptive restart for accelerated gradient schemes",
    /// Found. Comput. Math. 15.) The step must be at most `1 / L = 1` for the accelerated rate, hence the
    /// default `1`; the paper's larger plain step makes the accelerated iteration oscillate. Each solve (each
    /// streaming push) restarts the momentum. Costs one more `rows x cols` buffer in the workspace.
    ///
    /// Exact completion only: with [`SvtParams::noise`] the plain iteration runs (same result as `false`).
    /// That form stops as soon as the noise bound holds, not at the optimum, and the accelerated iteration
    /// meets the bound sooner but farther from the optimum (test problem of `tests/svt_noisy.rs`: RMS error
    /// 0.0481 after 35 iterations against 0.0452 after 447).
    pub accelerated: bool,
    /// Stops when `||P_Omega(X_k - M)||_F / ||P_Omega(M)||_F <= tolerance` (the paper's eq. 5.5).
    pub stopping: Stopping,
    /// Return observed entries unchanged instead of their low-rank estimate.
    pub keep_observed: bool,
    /// Noise on the observed entries: `None` (default) is exact completion (`P_Omega(X) = P_Omega(M)`, the
    /// paper's Algorithm 1); `Some(sigma)` relaxes the constraint to `||P_Omega(X - M)||_F <= eps` with
    /// `eps = sigma sqrt(|Omega|)`, solved by the same iteration with a projection onto a cone (Cai, Candes &
    /// Shen 2010, section 3.2, eq. (3.13)): SVT for noisy data, whose observed entries are denoised instead of
    /// reproduced. `sigma` is the per-entry standard deviation: [`Threshold::Absolute`] in the data's units,
    /// [`Threshold::Relative`] a fraction of the observed entries' RMS, [`Threshold::GavishDonoho`] a multiple
    /// of the noise level estimated from the singular values of the filled window (`edge / (sqrt m + sqrt n)`,
    /// see [`crate::gavish_donoho_soft_threshold`]).
    pub noise: Option<Threshold>,
    /// How the SVD of each iteration is computed.
    pub svd: SvdAlgorithm,
    /// Parallelism of the SVD and products.
    pub par: Par,
}

impl Default for SvtParams {
    fn default() -> Self {
        Self {
            tau: None,
            step: None,
            accelerated: false,
            stopping: Stopping::new(2000, 1e-4),
            keep_observed: false,
            noise: None,
            svd: SvdAlgorithm::Gram,
            par: Par::Seq,
        }
    }
}

impl SvtParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), LowRankError> {
        if let Some(tau) = self.tau {
            tau.validate("tau")?;
        }
        if let Some(noise) = self.noise {
            noise.validate("noise")?;
        }
        if let Some(step) = self.step {
            check(
                step.is_finite() && step > 0.0,
                "step",
                step,
                "must be finite and > 0",
            )?;
        }
        self.stopping.validate()
    }
}

/// Result of [`svt_complete`].
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    /// The completed matrix.
    pub matrix: Mat<f64>,
    /// Iterations, residual and rank.
    pub solution: Solution,
}

/// Workspace of SVT completion for `rows x cols` matrices; allocation-free after [`SvtWorkspace::new`].
///
/// ```text
/// k_0 = ceil(tau / (delta ||P_Omega(M)||_2)),   Y^0 = k_0 delta P_Omega(M)
/// X^k = D_tau(Y^{k-1})                          (singular values soft-thresholded by tau)
/// Y^k = Y^{k-1} + delta P_Omega(M - X^k)
/// stop when ||P_Omega(X^k - M)||_F / ||P_Omega(M)||_F <= eps
/// ```
/// (Cai, Candes & Shen 2010, "A singular value thresholding algorithm for matrix completion", SIAM J. Optim.
/// 20(4), Algorithm 1 with the kicking start of section 5.1.2.) A warm start skips the kick and continues from
/// the stored `Y`.
///
/// With [`SvtParams::noise`] the constraint is `||P_Omega(X - M)||_F <= eps` and the dual step carries a scalar
/// `s` projected with `Y` onto the cone `K = {(y, s) : ||y||_F <= s}` (the paper's eq. (3.13)):
///
/// ```text
/// (Y^k, s^k) = P_K((Y^{k-1}, s^{k-1}) + delta (P_Omega(M - X^k), -eps)),   s^0 = ||Y^0||_F
/// P_K(y, s) = (y, s)                              if ||y|| <= s
///           = (0, 0)                              if ||y|| <= -s
///           = (||y|| + s) / 2 * (y / ||y||, 1)    otherwise
/// stop when (||P_Omega(X^k - M)||_F - eps)_+ / ||P_Omega(M)||_F <= tolerance
/// ```
#[derive(Debug)]
pub struct SvtWorkspace {
    params: SvtParams,
    svd: SvdScratch,
    y: Mat<f64>,
    // Accelerated only (else empty): the previous iterate `Z^{k-1}` (`y` holds the extrapolated point `W`).
    z_prev: Mat<f64>,
    // The cone's scalar `s` (noisy SVT only).
    s: f64,
    // `P_Omega(M)` (zero off Omega) and the iterate `X`, copied to the caller's estimate at the end of a solve:
    // contiguous columns for the iteration's loops.
    observed: Mat<f64>,
    x: Mat<f64>,
}

impl SvtWorkspace {
    /// Buffers for `rows x cols` matrices.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when `params` are out of range.
    pub fn new(rows: usize, cols: usize, params: &SvtParams) -> Result<Self, LowRankError> {
        params.validate()?;
        Ok(Self {
            params: *params,
            svd: SvdScratch::with_algorithm(rows, cols, params.par, params.svd),
            y: Mat::zeros(rows, cols),
            z_prev: buffer(params.accelerated, rows, cols),
            s: 0.0,
            observed: Mat::zeros(rows, cols),
            x: Mat::zeros(rows, cols),
        })
    }

    /// Completes `data` (missing where `mask` is `false`) into `out`, cold-started.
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

    /// The dual variable's start: a warm start keeps `Y` on the observed entries; a cold one kicks it to
    /// `k_0 delta P_Omega(M)` (section 5.1.2; `P_Omega(M)` is read from `observed`, which `solve` fills first), with
    /// the cone's scalar on the cone's edge.
    fn start_dual(
        &mut self,
        mask: &Mask,
        tau: f64,
        delta: f64,
        observed_norm: f64,
        warm: bool,
    ) -> Result<(), LowRankError> {
        let (rows, cols) = (self.y.nrows(), self.y.ncols());
        if warm {
            // Y lives on Omega only.
            for j in 0..cols {
                for i in 0..rows {
                    if !mask.get(i, j) {
                        self.y[(i, j)] = 0.0;
                    }
                }
            }
        } else {
            self.y.copy_from(self.observed.as_ref());
            self.svd.compute(self.y.as_ref())?;
            let spectral = self.svd.values()[0];
            let k0 = (tau / (delta * spectral)).ceil().max(0.0);
            for j in 0..cols {
                for i in 0..rows {
                    self.y[(i, j)] *= k0 * delta;
                }
            }
            // On the cone's edge.
            self.s = k0 * delta * observed_norm;
        }
        Ok(())
    }
}

impl WindowMethod for SvtWorkspace {
    type Params = SvtParams;

    fn with_shape(rows: usize, cols: usize, params: &SvtParams) -> Result<Self, LowRankError> {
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
        let observed_norm = frobenius_masked(data, mask);
        // The noise edge of the window filled with the warm start or the column means, computed once if a
        // Gavish-Donoho threshold asks for it.
        let mut edge = None;
        let mut noise_edge = || -> Result<f64, LowRankError> {
            if let Some(e) = edge {
                return Ok(e);
            }
            let mut start = estimate.rb_mut();
            if warm {
                method::keep_observed(data, mask, start.rb_mut());
            } else {
                method::mean_fill(data, mask, start.rb_mut())?;
            }
            self.svd.compute(start.as_ref())?;
            let e = gavish_donoho_soft_threshold(self.svd.values(), rows, cols);
            edge = Some(e);
            Ok(e)
        };
        let tau = match self.params.tau {
            None => observed_norm,
            Some(t) => t.resolve(observed_norm, &mut noise_edge)?,
        };
        let observed = mask.count_observed() as f64;
        // eps = sigma sqrt(|Omega|); a relative sigma is a fraction of the observed RMS, ||P_Omega(M)|| / sqrt(|Omega|).
        let eps = match self.params.noise {
            None => 0.0,
            Some(Threshold::Relative(f)) => f * observed_norm,
            Some(t) => {
                let sigma = t.resolve(observed_norm, || {
                    Ok(noise_edge()? / ((rows as f64).sqrt() + (cols as f64).sqrt()))
                })?;
                sigma * observed.sqrt()
            }
        };
        // The noisy form stops on feasibility of its bound, which momentum reaches farther from the optimum.
        let accelerated = self.params.accelerated && eps == 0.0;
        let paper_step = 1.2 * (rows * cols) as f64 / observed;
        let delta = self
            .params
            .step
            .unwrap_or(if accelerated { 1.0 } else { paper_step });
        if observed_norm == 0.0 {
            estimate.fill(0.0);
            return Ok(Solution {
                iterations: 0,
                residual: 0.0,
                rank: 0,
            });
        }
        method::fill_observed(data, mask, &mut self.observed);
        self.start_dual(mask, tau, delta, observed_norm, warm)?;
        self.x.copy_from(estimate.as_ref());
        let (svd, y, cone, z_prev, observed) = (
            &mut self.svd,
            &mut self.y,
            &mut self.s,
            &mut self.z_prev,
            &self.observed,
        );
        let mut t = 1.0_f64; // t_k of the accelerated iteration
        if accelerated {
            z_prev.copy_from(y.as_ref());
        }
        let result = method::iterate(
            self.params.stopping,
            self.params.keep_observed,
            data,
            mask,
            self.x.as_mut(),
            |iteration, mut estimate| {
                if iteration > 1 {
                    // Y^k = Y^{k-1} + delta P_Omega(M - X^k), with X^k the previous iteration's estimate
                    // (accelerated: Z^k = W^{k-1} + delta P_Omega(M - X^k), and <Z^k - W^{k-1}, Z^k - Z^{k-1}>).
                    let agree = dual_step(y, z_prev, mask, observed, estimate.as_ref(), delta, accelerated);
                    if eps > 0.0 {
                        project_onto_cone(y.as_mut(), cone, delta * eps);
                    }
                    if accelerated {
                        // y holds Z^k (zero off Omega, as Z^{k-1} is): whole columns are extrapolated.
                        extrapolate(y, z_prev, &mut t, agree);
                    }
                }
                let rank = svd.shrink(y.as_ref(), tau, estimate.rb_mut())?;
                let sum = observed_residual2(mask, observed, estimate.as_ref());
                Ok(Step::new((sum.sqrt() - eps).max(0.0) / observed_norm, rank))
            },
        );
        estimate.copy_from(self.x.as_ref());
        result
    }

    fn seed_row(&mut self, dst: usize, src: usize, shift: usize) {
        method::seed_row(self.y.as_mut(), dst, src, shift);
    }

    fn keeps_observed(&self) -> bool {
        self.params.keep_observed
    }
}

/// The dual step `Y += delta P_Omega(M - X)` on the columns of `y`, with `observed = P_Omega(M)` and `x = X`;
/// accelerated, it returns `<Z^k - W^{k-1}, Z^k - Z^{k-1}>` (`y` then holds `Z^k`, `z_prev` `Z^{k-1}`), else 0.
fn dual_step(
    y: &mut Mat<f64>,
    z_prev: &Mat<f64>,
    mask: &Mask,
    observed: &Mat<f64>,
    x: MatRef<'_, f64>,
    delta: f64,
    accelerated: bool,
) -> f64 {
    let mut agree = 0.0;
    for j in 0..y.ncols() {
        let entries = y
            .col_as_slice_mut(j)
            .iter_mut()
            .zip(mask.column(j))
            .zip(observed.col_as_slice(j))
            .zip(method::column(x, j));
        if accelerated {
            for ((((y, &m), &d), &x), &z) in entries.zip(z_prev.col_as_slice(j)) {
                if m {
                    let step = delta * (d - x);
                    *y += step;
                    agree += step * (*y - z);
                }
            }
        } else {
            for (((y, &m), &d), &x) in entries {
                if m {
                    *y += delta * (d - x);
                }
            }
        }
    }
    agree
}

/// `||P_Omega(M - X)||_F^2`, with `observed = P_Omega(M)` and `x = X`.
fn observed_residual2(mask: &Mask, observed: &Mat<f64>, x: MatRef<'_, f64>) -> f64 {
    let mut sum = 0.0;
    for j in 0..observed.ncols() {
        let entries = mask
            .column(j)
            .iter()
            .zip(observed.col_as_slice(j))
            .zip(method::column(x, j));
        for ((&m, &d), &x) in entries {
            if m {
                let r = d - x;
                sum += r * r;
            }
        }
    }
    sum
}

/// The momentum step of the accelerated iteration (see [`SvtParams::accelerated`]): `y` holds `Z^k` and
/// becomes `W^k`, `z_prev` holds `Z^{k-1}` and becomes `Z^k`; `agree` is `<Z^k - W^{k-1}, Z^k - Z^{k-1}>`.
fn extrapolate(y: &mut Mat<f64>, z_prev: &mut Mat<f64>, t: &mut f64, agree: f64) {
    let beta = if agree < 0.0 {
        *t = 1.0;
        0.0
    } else {
        let t_next = 0.5 * (1.0 + (1.0 + 4.0 * *t * *t).sqrt());
        let beta = (*t - 1.0) / t_next;
        *t = t_next;
        beta
    };
    for j in 0..y.ncols() {
        let (z, p) = (y.col_as_slice_mut(j), z_prev.col_as_slice_mut(j));
        for (z, p) in z.iter_mut().zip(p) {
            let now = *z;
            *z = now + beta * (now - *p);
            *p = now;
        }
    }
}

/// A `rows x cols` matrix of zeros when `needed`, else an empty one.
fn buffer(needed: bool, rows: usize, cols: usize) -> Mat<f64> {
    if needed {
        Mat::zeros(rows, cols)
    } else {
        Mat::zeros(0, 0)
    }
}

/// `(y, s) <- P_K(y, s - step)` for the cone `K = {(y, s) : ||y||_F <= s}` (see [`SvtWorkspace`]); `y` is zero
/// off the observed entries, so its norm is that of `P_Omega(y)`.
fn project_onto_cone(mut y: MatMut<'_, f64>, s: &mut f64, step: f64) {
    *s -= step;
    let norm = y.norm_l2();
    if norm <= *s {
        return;
    }
    if norm <= -*s {
        y.fill(0.0);
        *s = 0.0;
        return;
    }
    let c = 0.5 * (norm + *s);
    let scale = c / norm;
    for j in 0..y.ncols() {
        for i in 0..y.nrows() {
            y[(i, j)] *= scale;
        }
    }
    *s = c;
}

/// SVT completion of `data` (missing where `mask` is `false`); allocates its workspace and output.
///
/// # Errors
/// See [`WindowMethod::solve`].
///
/// # Panics
/// On a shape mismatch between `data` and `mask`.
#[track_caller]
pub fn svt_complete(
    data: MatRef<'_, f64>,
    mask: &Mask,
    params: &SvtParams,
) -> Result<Completion, LowRankError> {
    let mut ws = SvtWorkspace::new(data.nrows(), data.ncols(), params)?;
    let mut matrix = Mat::zeros(data.nrows(), data.ncols());
    let solution = ws.complete_into(data, mask, matrix.as_mut())?;
    Ok(Completion { matrix, solution })
}
