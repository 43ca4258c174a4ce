//! Online probabilistic PCA: each frame replaced by its posterior mean under a Gaussian pose model that is
//! learned, causally, from the frames before it. A spatial shrinkage with no look-ahead, to run before a
//! temporal filter.

use faer::Mat;
use skelfilt_filters::Provenance;

use crate::LowRankError;
use crate::eigen::SymmetricEigen;
use crate::error::check;
use crate::method;
use crate::tsvd::gavish_donoho_omega;

/// Parameters of [`OnlinePpca`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlinePpcaParams {
    /// Frames before the first model is fitted (`>= 2`); until then frames pass through unchanged.
    pub min_frames: usize,
    /// Time constant of the statistics' exponential forgetting, in frames (`> 0`); `None`: every frame so far
    /// weighs the same.
    pub memory_frames: Option<f64>,
    /// Frames between refits of the model (`>= 1`; each refit is one eigendecomposition of the `n x n`
    /// covariance).
    pub refresh: usize,
    /// Smallest noise standard deviation, in the data's units (`> 0`): on clean data the estimated noise tends
    /// to zero, and the posterior would then trust every observed value and extrapolate missing ones from
    /// components that are mostly round-off.
    pub noise_floor: f64,
    /// Gate: an observed value further than this many noise standard deviations from the frame's estimate is
    /// an outlier, left out of the re-solved estimate (flagged [`Provenance::Rejected`]); `None`: no gate.
    pub outliers: Option<f64>,
    /// Re-solves after the gate, at most (each one after a change of the set of outliers).
    pub passes: usize,
    /// The largest fraction of a frame's observed values the gate may reject, in `(0, 1]`: more means the
    /// model, not the data, is wrong (a pose it has not seen), and the frame is then solved with every
    /// observed value.
    pub max_rejected: f64,
    /// A coordinate gated in this many frames in a row is used again, for as long as its residual stays beyond
    /// the gate: the model, not the data, is wrong there (outliers do not last; a pose the model has not seen
    /// does). `>= 1`; `None`: gate every frame.
    pub max_rejections: Option<u16>,
    /// The model check: when a frame's robust residual variance exceeds `mismatch` times the noise variance,
    /// the excess is taken for motion the model lacks (a pose it has not seen) and that share of the residual
    /// is kept (see [`OnlinePpca`]); `None`: every frame is shrunk onto the model. `>= 1`.
    pub mismatch: Option<f64>,
    /// Model the pose without its position: the statistics are taken of each frame minus its centroid (per
    /// axis), and each frame's centroid is estimated freely (flat prior). Needs `cols` divisible by 3, laid
    /// out point by point as `x, y, z`. A subject who walks across the room then does not look like new
    /// shapes.
    pub translation: bool,
    /// Pass observed values through unchanged (flagged [`Provenance::Measured`]); only missing ones are filled.
    pub keep_observed: bool,
}

impl Default for OnlinePpcaParams {
    fn default() -> Self {
        Self {
            min_frames: 20,
            memory_frames: None,
            refresh: 1,
            noise_floor: 1e-3,
            outliers: Some(3.5),
            passes: 3,
            max_rejected: 0.2,
            max_rejections: Some(2),
            mismatch: Some(1.5),
            translation: true,
            keep_observed: false,
        }
    }
}

impl OnlinePpcaParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), LowRankError> {
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        check(
            self.min_frames >= 2,
            "min_frames",
            self.min_frames as f64,
            "must be at least 2",
        )?;
        if let Some(m) = self.memory_frames {
            check(
                m.is_finite() && m > 0.0,
                "memory_frames",
                m,
                "must be finite and positive",
            )?;
        }
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        check(
            self.refresh >= 1,
            "refresh",
            self.refresh as f64,
            "must be at least 1",
        )?;
        check(
            self.noise_floor.is_finite() && self.noise_floor > 0.0,
            "noise_floor",
            self.noise_floor,
            "must be finite and positive",
        )?;
        if let Some(g) = self.outliers {
            check(
                g.is_finite() && g > 0.0,
                "outliers",
                g,
                "must be finite and positive",
            )?;
        }
        check(
            self.max_rejected > 0.0 && self.max_rejected <= 1.0,
            "max_rejected",
            self.max_rejected,
            "must be in (0, 1]",
        )?;
        if let Some(k) = self.max_rejections {
            check(k >= 1, "max_rejections", f64::from(k), "must be at least 1")?;
        }
        if let Some(m) = self.mismatch {
            check(
                m.is_finite() && m >= 1.0,
                "mismatch",
                m,
                "must be finite and at least 1",
            )?;
        }
        Ok(())
    }
}

/// What one [`OnlinePpca::push`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OnlinePpcaStep {
    /// The frame was estimated from a model (`false`: it passed through, while the statistics build up or
    /// when too little of the frame was observed).
    pub estimated: bool,
    /// Principal components of the model used (0 when none was).
    pub rank: usize,
    /// Observed values rejected by the gate.
    pub rejected: usize,
}

/// Online probabilistic PCA shrinkage of frames of `n` values, with missing values filled and outliers gated.
/// Allocation-free after [`OnlinePpca::new`].
///
/// The model is probabilistic PCA (Tipping & Bishop 1999) fitted to the running mean and covariance of the
/// frames seen so far, with the noise level estimated from the covariance's eigenvalues as in Gavish & Donoho
/// (2014), and each new frame is replaced by its posterior mean given its observed values:
///
/// ```text
/// x = m + T t + V c + e,    c ~ N(0, D),  e ~ N(0, s2 I),  t free (flat prior; T = [I3 I3 ... I3]^T)
/// C = S / w - m m^T                         running covariance of the frames minus their centroids
/// s2 = median(lambda) / mu(gamma)           gamma = (n - 3) / N, mu the Marchenko-Pastur median
/// V, D = the eigenpairs with lambda_j > s2 (1 + sqrt(gamma))^2 (above the noise's bulk edge),
///        D_jj = lambda_j - s2               (the ML signal variances of Tipping & Bishop)
/// [c; t] = (A_O^T A_O / s2 + diag(D^-1, 0))^-1 A_O^T (z_O - m_O) / s2,   A = [V T], O = the used values
/// x_hat = m + T t + V c                     every value, observed or not
/// ```
/// (Tipping & Bishop, "Probabilistic principal component analysis", J. R. Stat. Soc. B 61(3), 1999: the
/// maximum-likelihood model of section 3.2 and the posterior of section 3.3; Gavish & Donoho, "The optimal hard
/// threshold for singular values is 4/sqrt(3)", IEEE Trans. Inf. Theory 60(8), 2014, eq. (11), for the noise
/// level from the median; the bulk edge is the Marchenko-Pastur law's.) With every value used this is the spatial Wiener filter
/// `c_j = D_jj / (D_jj + s2) v_j^T (z - m)`: strong components are kept, weak ones shrunk, the noise's bulk
/// dropped. The median of the eigenvalues makes the noise estimate robust to the few signal components; with
/// fewer frames `N` than dimensions the nonzero eigenvalues are `N - 1`, scaled by `gamma`.
///
/// Two safeguards for poses the model has not seen (a sprinter leaving the blocks after a still start):
///
/// ```text
/// s_r = median(r_c^2 : c used) / 0.4549,   r = z - x_hat     (robust residual variance; 0.4549: chi2_1 median)
/// excess = max(0, s_r - mismatch s2)                        (model check, OnlinePpcaParams::mismatch)
/// x_hat_c += excess / (excess + s2) r_c   for the used c    (keep the part the model does not explain)
/// gate: |r_c| > outliers sqrt(s2 + excess) -> rejected, re-solved (up to `passes` times); more than
///       max_rejected of the observed values rejected after the last pass -> the model is wrong for this
///       frame, solve with every observed value; a coordinate rejected max_rejections frames in a row is used
///       again while its residual stays beyond the gate (outliers do not last, an unseen pose does)
/// ```
///
/// The statistics are updated after each estimate with the used observed values and, for missing and rejected
/// ones, the estimate (one step of the EM algorithm for PCA with missing data, without its covariance term).
/// While fewer than [`OnlinePpcaParams::min_frames`] frames (and no model) exist, frames pass through; a missing
/// value then counts in the statistics as the last observed value of its coordinate (relative to its frame's
/// centroid with `translation`), and frames are not counted at all until every coordinate has been observed
/// once. Each refit costs one eigendecomposition of the `n x n` covariance (`O(n^3)`), each push `O(n^2)` for
/// the statistics plus `O(n k + m k^2 + k^3)` for the estimate (`k` components, `m` values not used).
///
/// Output flags: a used observed value is [`Provenance::Filtered`] ([`Provenance::Measured`] with
/// `keep_observed`), a gated one [`Provenance::Rejected`] (replaced by its estimate), a missing one
/// [`Provenance::Filled`]. A frame with no used value on some axis (with `translation`) cannot be placed: it
/// passes through, missing values `NaN` and [`Provenance::Missing`], and is not counted.
#[derive(Debug)]
pub struct OnlinePpca {
    params: OnlinePpcaParams,
    n: usize,
    /// Per-frame factor of the forgetting (1 without it).
    decay: f64,
    /// Sum of the frames' weights, and of their squares (Kish's effective count `w^2 / w2`).
    weight: f64,
    weight_sq: f64,
    sum: Vec<f64>,
    /// Weighted sum of outer products, lower triangle.
    scatter: Mat<f64>,
    cov: Mat<f64>,
    eigen: SymmetricEigen,
    mean: Vec<f64>,
    /// Kept eigenvectors in the first `rank` columns.
    basis: Mat<f64>,
    /// Signal variances of the kept components.
    prior: Vec<f64>,
    rank: usize,
    noise_var: f64,
    fitted: bool,
    since_fit: usize,
    last: Vec<f64>,
    seen: Vec<bool>,
    seen_count: usize,
    used: Vec<bool>,
    /// Squared residuals of the used values (for their median).
    residuals: Vec<f64>,
    /// Frames in a row each coordinate has been beyond the gate.
    streak: Vec<u16>,
    /// The gate's last threshold.
    threshold: f64,
    estimate: Vec<f64>,
    update: Vec<f64>,
    normal: Mat<f64>,
    rhs: Vec<f64>,
}

impl OnlinePpca {
    /// An estimator for frames of `n` values.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] for a bad parameter, `n == 0`, or `n` not divisible by 3 (or below 6)
    /// with `translation` (the warm-up decomposition of a zero matrix in it cannot fail).
    pub fn new(n: usize, params: &OnlinePpcaParams) -> Result<Self, LowRankError> {
        params.validate()?;
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        check(n >= 1, "n", n as f64, "must be at least 1")?;
        if params.translation {
            #[expect(clippy::cast_precision_loss, reason = "small counts")]
            check(
                n.is_multiple_of(3) && n >= 6,
                "n",
                n as f64,
                "must be a multiple of 3 and at least 6 with `translation` (x, y, z per point, two points)",
            )?;
        }
        let extra = if params.translation { 3 } else { 0 };
        let cov = Mat::zeros(n, n);
        let mut eigen = SymmetricEigen::new(n);
        // The first decomposition of faer's blocked solver (orders above 32) allocates once (a lazily
        // initialised cache): done here, so that no push allocates.
        eigen.decompose_values(cov.as_ref())?;
        Ok(Self {
            params: *params,
            n,
            decay: params.memory_frames.map_or(1.0, |m| (-1.0 / m).exp()),
            weight: 0.0,
            weight_sq: 0.0,
            sum: vec![0.0; n],
            scatter: Mat::zeros(n, n),
            cov,
            eigen,
            mean: vec![0.0; n],
            basis: Mat::zeros(n, n),
            prior: vec![0.0; n],
            rank: 0,
            noise_var: 0.0,
            fitted: false,
            since_fit: 0,
            last: vec![0.0; n],
            seen: vec![false; n],
            seen_count: 0,
            used: vec![false; n],
            residuals: vec![0.0; n],
            streak: vec![0; n],
            threshold: f64::INFINITY,
            estimate: vec![0.0; n],
            update: vec![0.0; n],
            normal: Mat::zeros(n + extra, n + extra),
            rhs: vec![0.0; n + extra],
        })
    }

    /// Values per frame.
    pub const fn cols(&self) -> usize {
        self.n
    }

    /// The parameters.
    pub const fn params(&self) -> &OnlinePpcaParams {
        &self.params
    }

    /// Principal components of the current model (0 before the first fit).
    pub const fn rank(&self) -> usize {
        self.rank
    }

    /// The current model's noise standard deviation, in the data's units (`None` before the first fit).
    pub fn noise_std(&self) -> Option<f64> {
        self.fitted.then(|| self.noise_var.sqrt())
    }

    /// Forgets every frame.
    pub fn reset(&mut self) {
        self.weight = 0.0;
        self.weight_sq = 0.0;
        self.sum.fill(0.0);
        self.scatter.fill(0.0);
        self.rank = 0;
        self.noise_var = 0.0;
        self.fitted = false;
        self.since_fit = 0;
        self.seen.fill(false);
        self.seen_count = 0;
        self.streak.fill(0);
    }

    /// Estimates the frame `frame` (`NaN` marks a missing value) into `out`, one flag per value, then adds it to
    /// the statistics (and refits the model every [`OnlinePpcaParams::refresh`] frames).
    ///
    /// # Errors
    /// [`LowRankError::SvdNotConverged`] when a refit's eigendecomposition does not converge; the previous model
    /// is kept, and this frame's output is already written.
    ///
    /// # Panics
    /// If `frame`, `out` or `flags` do not hold `n` values.
    #[track_caller]
    pub fn push(
        &mut self,
        frame: &[f64],
        out: &mut [f64],
        flags: &mut [Provenance],
    ) -> Result<OnlinePpcaStep, LowRankError> {
        let n = self.n;
        assert!(
            frame.len() == n && out.len() == n && flags.len() == n,
            "push needs {n} values in frame, out and flags"
        );
        let mut step = OnlinePpcaStep {
            estimated: false,
            rank: 0,
            rejected: 0,
        };
        if self.fitted {
            for (u, x) in self.used.iter_mut().zip(frame) {
                *u = x.is_finite();
            }
            step.estimated = self.solve(frame);
        }
        if step.estimated {
            let (excess, rejected) = self.gate(frame);
            self.count_streaks(frame);
            self.keep_unexplained(frame, excess);
            step.rank = self.rank;
            step.rejected = rejected;
            for c in 0..n {
                let (value, flag) = if self.used[c] {
                    if self.params.keep_observed {
                        (frame[c], Provenance::Measured)
                    } else {
                        (self.estimate[c], Provenance::Filtered)
                    }
                } else if frame[c].is_finite() {
                    (self.estimate[c], Provenance::Rejected)
                } else {
                    (self.estimate[c], Provenance::Filled)
                };
                out[c] = value;
                flags[c] = flag;
                self.update[c] = if self.used[c] { frame[c] } else { self.estimate[c] };
            }
        } else {
            for c in 0..n {
                let x = frame[c];
                out[c] = x;
                flags[c] = if x.is_finite() {
                    Provenance::Measured
                } else {
                    Provenance::Missing
                };
            }
        }
        // The statistics take an estimated frame, or before the first model a frame that `hold` completed.
        let count = step.estimated || (!self.fitted && self.hold(frame));
        if !count {
            return Ok(step);
        }
        self.accumulate();
        self.since_fit += 1;
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        let enough = self.weight >= self.params.min_frames as f64 - 1e-9;
        if enough && (!self.fitted || self.since_fit >= self.params.refresh) {
            self.since_fit = 0;
            self.fit()?;
        }
        Ok(step)
    }

    /// Before the first model: `update` becomes the frame with each missing value held at its coordinate's last
    /// observed value (with `translation`, its last value relative to the centroid of that frame's observed
    /// values, placed at this frame's centroid, so that a subject on the move is not torn apart); `false` while
    /// some coordinate has never been observed, or an axis has no observed value this frame.
    fn hold(&mut self, frame: &[f64]) -> bool {
        let n = self.n;
        let mut centroid = [0.0; 3];
        if self.params.translation {
            let mut count = [0_u32; 3];
            for (c, x) in frame.iter().enumerate() {
                if x.is_finite() {
                    centroid[c % 3] += x;
                    count[c % 3] += 1;
                }
            }
            if count.contains(&0) {
                return false;
            }
            for (v, k) in centroid.iter_mut().zip(count) {
                *v /= f64::from(k);
            }
        }
        for c in 0..n {
            let x = frame[c];
            if x.is_finite() {
                self.last[c] = x - centroid[c % 3];
                if !self.seen[c] {
                    self.seen[c] = true;
                    self.seen_count += 1;
                }
            }
            self.update[c] = self.last[c] + centroid[c % 3];
        }
        self.seen_count == n
    }

    /// Adds `update` (centred per axis with `translation`) to the statistics.
    fn accumulate(&mut self) {
        let n = self.n;
        if self.params.translation {
            let mut centroid = [0.0; 3];
            for (c, u) in self.update.iter().enumerate() {
                centroid[c % 3] += u;
            }
            #[expect(clippy::cast_precision_loss, reason = "small counts")]
            let points = (n / 3) as f64;
            for v in &mut centroid {
                *v /= points;
            }
            for (c, u) in self.update.iter_mut().enumerate() {
                *u -= centroid[c % 3];
            }
        }
        let f = self.decay;
        self.weight = f.mul_add(self.weight, 1.0);
        self.weight_sq = (f * f).mul_add(self.weight_sq, 1.0);
        for (s, u) in self.sum.iter_mut().zip(&self.update) {
            *s = f.mul_add(*s, *u);
        }
        for j in 0..n {
            let uj = self.update[j];
            let col = self
                .scatter
                .col_mut(j)
                .try_as_col_major_mut()
                .map(faer::col::ColMut::as_slice_mut);
            let Some(col) = col else {
                unreachable!("faer's owned matrices are column-major")
            };
            for (s, ui) in col[j..].iter_mut().zip(&self.update[j..]) {
                *s = f.mul_add(*s, ui * uj);
            }
        }
    }

    /// Refits the model from the statistics.
    fn fit(&mut self) -> Result<(), LowRankError> {
        let n = self.n;
        let w = self.weight;
        for (m, s) in self.mean.iter_mut().zip(&self.sum) {
            *m = s / w;
        }
        for j in 0..n {
            for i in j..n {
                self.cov[(i, j)] = self.scatter[(i, j)] / w - self.mean[i] * self.mean[j];
            }
        }
        self.eigen.decompose_values(self.cov.as_ref())?;
        let dims = if self.params.translation { n - 3 } else { n };
        let effective = w * w / self.weight_sq;
        // Nonzero eigenvalues of a centred sample: at most N - 1.
        #[expect(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "a positive count far below 2^52"
        )]
        let nonzero = dims.min((effective - 1.0).floor().max(1.0) as usize);
        let values = self.eigen.values();
        let top = &values[n - nonzero..];
        let median = if nonzero % 2 == 1 {
            top[nonzero / 2]
        } else {
            0.5 * (top[nonzero / 2 - 1] + top[nonzero / 2])
        };
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        let gamma = dims as f64 / effective;
        let scale = if gamma > 1.0 {
            gamma * marchenko_pastur_median(1.0 / gamma)
        } else {
            marchenko_pastur_median(gamma)
        };
        let floor = self.params.noise_floor * self.params.noise_floor;
        let noise_var = (median.max(0.0) / scale).max(floor);
        // Above the noise's bulk edge, and above the round-off of the largest eigenvalue (on noise-free data with
        // a tiny floor, round-off eigenvectors are not orthogonal to the translations).
        let edge = (noise_var * (1.0 + gamma.sqrt()).powi(2)).max(ROUND_OFF * top[nonzero - 1].max(0.0));
        let rank = top.iter().rev().take_while(|&&l| l > edge).count();
        self.eigen.leading_vectors(rank)?;
        for r in 0..rank {
            let j = n - 1 - r;
            for i in 0..n {
                self.basis[(i, r)] = self.eigen.vector(i, j);
            }
            self.prior[r] = self.eigen.values()[j] - noise_var;
        }
        self.rank = rank;
        self.noise_var = noise_var;
        self.fitted = true;
        Ok(())
    }

    /// The posterior mean of `frame` given its values marked in `used`, into `estimate`; `false` when the
    /// normal equations are singular (with `translation`, an axis without a used value).
    fn solve(&mut self, frame: &[f64]) -> bool {
        let (n, k) = (self.n, self.rank);
        let extra = if self.params.translation { 3 } else { 0 };
        let kk = k + extra;
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        let points = (n / 3) as f64;
        // A^T A over every value is diag(I_k, (n / 3) I_3) (V orthonormal, orthogonal to the translations, which
        // the centred statistics cannot contain); the values not used are subtracted from it.
        for j in 0..kk {
            for i in j..kk {
                self.normal[(i, j)] = if i != j {
                    0.0
                } else if i < k {
                    1.0
                } else {
                    points
                };
            }
        }
        self.rhs[..kk].fill(0.0);
        for (c, &z) in frame.iter().enumerate() {
            if self.used[c] {
                let d = z - self.mean[c];
                for r in 0..k {
                    self.rhs[r] += self.basis[(c, r)] * d;
                }
                if extra > 0 {
                    self.rhs[k + c % 3] += d;
                }
            } else {
                for j in 0..k {
                    let bj = self.basis[(c, j)];
                    for i in j..k {
                        self.normal[(i, j)] -= self.basis[(c, i)] * bj;
                    }
                }
                if extra > 0 {
                    let t = k + c % 3;
                    for j in 0..k {
                        self.normal[(t, j)] -= self.basis[(c, j)];
                    }
                    self.normal[(t, t)] -= 1.0;
                }
            }
        }
        let inv_noise = 1.0 / self.noise_var;
        for j in 0..kk {
            for i in j..kk {
                self.normal[(i, j)] *= inv_noise;
            }
            self.rhs[j] *= inv_noise;
        }
        for r in 0..k {
            self.normal[(r, r)] += 1.0 / self.prior[r];
        }
        if !method::cholesky_solve(self.normal.as_mut(), &mut self.rhs[..kk], 0.0) {
            return false;
        }
        for c in 0..n {
            let mut x = self.mean[c];
            for r in 0..k {
                x = self.basis[(c, r)].mul_add(self.rhs[r], x);
            }
            if extra > 0 {
                x += self.rhs[k + c % 3];
            }
            self.estimate[c] = x;
        }
        true
    }

    /// Counts, per coordinate, the frames in a row its residual has been beyond the gate (after [`Self::gate`]).
    fn count_streaks(&mut self, frame: &[f64]) {
        if self.params.outliers.is_none() {
            return;
        }
        for (c, &z) in frame.iter().enumerate() {
            self.streak[c] = if z.is_finite() && (z - self.estimate[c]).abs() > self.threshold {
                self.streak[c].saturating_add(1)
            } else {
                0
            };
        }
    }

    /// The variance of the used values' residuals beyond `mismatch` times the noise variance (0 without the
    /// check), from their median (robust to the outliers the gate has not removed yet).
    ///
    /// ```text
    /// s_r = median(r_c^2 : c used) / 0.45494     (0.45494: the median of chi-square with 1 degree of freedom)
    /// excess = max(0, s_r - mismatch s2)
    /// ```
    fn excess_variance(&mut self, frame: &[f64]) -> f64 {
        let Some(mismatch) = self.params.mismatch else {
            return 0.0;
        };
        let mut count = 0;
        for (c, &z) in frame.iter().enumerate() {
            if self.used[c] {
                let r = z - self.estimate[c];
                self.residuals[count] = r * r;
                count += 1;
            }
        }
        if count == 0 {
            return 0.0;
        }
        let (_, median, _) = self.residuals[..count].select_nth_unstable_by(count / 2, f64::total_cmp);
        (*median / CHI2_1_MEDIAN - mismatch * self.noise_var).max(0.0)
    }

    /// Keeps the share `excess / (excess + s2)` of each used value's residual: the part of the frame the model
    /// does not explain, in proportion to how much of the residual is more than noise.
    fn keep_unexplained(&mut self, frame: &[f64], excess: f64) {
        if excess <= 0.0 {
            return;
        }
        let share = excess / (excess + self.noise_var);
        for (c, &z) in frame.iter().enumerate() {
            if self.used[c] {
                self.estimate[c] = share.mul_add(z - self.estimate[c], self.estimate[c]);
            }
        }
    }

    /// The outlier gate: re-solves without the observed values further than `outliers` standard deviations
    /// (the noise's and the model check's excess) from the estimate, up to `passes` times, and returns the
    /// final solve's excess variance and the number of observed values left out. More than
    /// [`OnlinePpcaParams::max_rejected`] of the observed values out after the last pass means the model, not
    /// the data, is wrong: the frame is then solved with every observed value. Coordinates gated
    /// [`OnlinePpcaParams::max_rejections`] frames in a row are not gated.
    fn gate(&mut self, frame: &[f64]) -> (f64, usize) {
        let mut excess = self.excess_variance(frame);
        let Some(g) = self.params.outliers else {
            return (excess, 0);
        };
        let trusted = self.params.max_rejections.unwrap_or(u16::MAX);
        for _ in 0..self.params.passes {
            let threshold = g * (self.noise_var + excess).sqrt();
            self.threshold = threshold;
            let mut changed = false;
            for (c, &z) in frame.iter().enumerate() {
                if z.is_finite() {
                    let inlier = (z - self.estimate[c]).abs() <= threshold || self.streak[c] >= trusted;
                    changed |= inlier != self.used[c];
                    self.used[c] = inlier;
                }
            }
            if !changed {
                break;
            }
            if !self.solve(frame) {
                // Too little is left to place the frame.
                return (self.ungated(frame), 0);
            }
            excess = self.excess_variance(frame);
        }
        // Judged on the last pass, not the first: a large outlier pulls the first, ungated estimate, and the
        // values it pulls away are let back in once it is out.
        let observed = frame.iter().filter(|x| x.is_finite()).count();
        let rejected = frame
            .iter()
            .zip(&self.used)
            .filter(|&(x, &u)| x.is_finite() && !u)
            .count();
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        let too_many = rejected as f64 > self.params.max_rejected * observed as f64;
        if too_many {
            return (self.ungated(frame), 0);
        }
        (excess, rejected)
    }

    /// The frame solved with every observed value (the model does not fit it, or too little was left after
    /// the gate); returns its excess variance.
    fn ungated(&mut self, frame: &[f64]) -> f64 {
        for (u, x) in self.used.iter_mut().zip(frame) {
            *u = x.is_finite();
        }
        let placed = self.solve(frame);
        debug_assert!(placed, "the ungated solve succeeded before");
        self.excess_variance(frame)
    }
}

/// Eigenvalues below this fraction of the largest are round-off, never components.
const ROUND_OFF: f64 = 1e-10;

/// The median of the chi-square distribution with 1 degree of freedom.
const CHI2_1_MEDIAN: f64 = 0.454_936_423_119_572_7;

/// The median of the Marchenko-Pastur law of ratio `beta` in `(0, 1]` (unit variance), from the Gavish-Donoho
/// coefficients: `median(s)^2 / n = mu(beta) sigma^2` and `omega(beta) median(s) = lambda*(beta) sqrt(n) sigma`.
///
/// ```text
/// mu(beta) = (lambda*(beta) / omega(beta))^2
/// lambda*(beta) = sqrt(2 (beta + 1) + 8 beta / (beta + 1 + sqrt(beta^2 + 14 beta + 1)))
/// ```
/// (Gavish & Donoho 2014, eqs. (5) and (11).) Within 0.2 % of the exact median for `beta` in `[0.05, 1]`
/// (0.9842 against 0.9833 at 0.05, 0.6520 against 0.6528 at 1; exact values by numerical integration of the
/// density); 2.2 % low as `beta -> 0` (0.978 against 1), from the approximation of `omega`.
pub fn marchenko_pastur_median(beta: f64) -> f64 {
    let root = beta.mul_add(beta, 14.0f64.mul_add(beta, 1.0)).sqrt();
    let lambda_star = (2.0 * (beta + 1.0) + 8.0 * beta / (beta + 1.0 + root)).sqrt();
    (lambda_star / gavish_donoho_omega(beta)).powi(2)
}
