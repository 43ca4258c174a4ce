//! Low-dimensional Kalman filtering and smoothing of skeleton frames (Burke & Lasenby 2016): a Kalman filter
//! whose state is the coefficients of a PCA subspace learned from clean motion (and their velocities), plus the
//! skeleton's translation, observing the full frame through the basis; a missing coordinate drops its row of
//! the observation matrix.
//!
//! ```text
//! frame        x_t = mean + C a_t + T c_t + e_t          (dim = 3 points values, metres in the model)
//!              C: dim x r orthonormal PCA basis of the centred training frames, a_t its r coefficients,
//!              T: dim x 3 puts the translation c_t (3 values) on every point, e_t the off-subspace residual
//! state        s_t = [a_1, (a_1'), ..., a_r, (a_r'), c_x, (c_x'), c_y, (c_y'), c_z, (c_z')]
//!              each component a white-noise random walk (order 0) or constant velocity (order 1),
//!              F(dt), Q(dt) = q_k WienerProcess(dt)   (skelfilt-filters' discretisation, per component)
//! observation  z_O = H_O s_t + mean_O + v,   H = [C T] on the position slots,  O = observed coordinates
//!              R = diag(sigma^2 + rho_c): measurement noise plus the residual variance of coordinate c
//! output       x_hat_c = mean_c + H_c s_hat  (+ rho_c / (rho_c + sigma^2) (z_c - that) where c is observed)
//! ```
//! Burke, M. and Lasenby, J. (2016), "Estimating missing marker positions using low dimensional Kalman
//! smoothing", Journal of Biomechanics 49(9), 1854-1858: PCA of the marker frames, a Kalman filter and RTS
//! smoother in the subspace, missing markers removed from the observation model. Here the subspace and the
//! process noise come from clean training recordings ([`LowDimModel::fit`]) and the translation is a state of
//! its own, so a model trained on one part of a capture volume applies anywhere in it.
//!
//! # Why not the const-generic engine of `skelfilt-filters`
//! [`skelfilt_filters::kalman::Kalman`] is generic over a compile-time state size `N` with one scalar
//! measurement per axis (`SMatrix<f64, N, N>` on the stack, three independent axes). Here the state size
//! (`(r + 3) (order + 1)`) is chosen at training time, the observation dimension changes every frame (the
//! observed coordinates) and all coordinates share one coupled covariance, so the engine cannot express it.
//! This filter is runtime-sized instead, on flat `Vec` storage allocated when it is built, and keeps the
//! engine's conventions: its [`WienerProcess`] discretisation per component, the Joseph-form covariance update
//! (written out for one scalar measurement; the observed coordinates are processed one after another, which
//! with a diagonal `R` equals the batch update), `NaN` observation means missing, no allocation per step.

use faer::linalg::solvers::Solve as _;
use faer::{Mat, MatRef, Side};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use skelfilt_filters::Provenance;
use skelfilt_filters::kalman::{TransitionModel, WienerProcess};

use crate::LowRankError;
use crate::error::check;

/// The `format` tag of a saved [`LowDimModel`].
pub const LOWDIM_FORMAT: &str = "skelfilt.lowdim_kalman.v1";

/// How many principal components a [`LowDimModel`] keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Components {
    /// Exactly this many (at least 1, at most the frame's values).
    Rank(usize),
    /// The fewest whose variance reaches this fraction of the total, in `(0, 1]`.
    Energy(f64),
}

/// Parameters of [`LowDimModel::fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowDimParams {
    /// Size of the subspace.
    pub components: Components,
    /// 0: each state component a random walk; 1 (default): constant velocity.
    pub order: usize,
    /// Model the skeleton's translation (the centroid of its points) as a state of its own (default `true`):
    /// the subspace then describes the shape about the centroid.
    pub translation: bool,
    /// Frame rate of the training recordings, Hz (for the process noise per second).
    pub rate_hz: f64,
}

impl Default for LowDimParams {
    fn default() -> Self {
        Self {
            components: Components::Energy(0.995),
            order: 1,
            translation: true,
            rate_hz: 120.0,
        }
    }
}

/// A low-dimensional motion model learned from clean frames: mean frame, PCA basis, per-component process
/// noise and per-coordinate residual variance (see the module docs). Saved and loaded as JSON
/// ([`LowDimModel::to_json`], [`LowDimModel::from_json`]); the values are in the units of the training data
/// (metres when trained by `skelfilt train`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LowDimModel {
    /// [`LOWDIM_FORMAT`].
    format: String,
    /// Point names, in frame order (may be empty when not known).
    points: Vec<String>,
    /// Values per frame.
    dim: usize,
    /// Principal components kept, `r`.
    rank: usize,
    /// 0 (random walk) or 1 (constant velocity).
    order: usize,
    /// Whether the translation is a state.
    translation: bool,
    /// Frame rate of the training data, Hz.
    rate_hz: f64,
    /// Fraction of the training variance the subspace keeps.
    energy: f64,
    /// Mean (centred) frame, `dim` values.
    mean: Vec<f64>,
    /// Basis, component after component (`rank x dim`), orthonormal.
    basis: Vec<f64>,
    /// Variance of each coefficient over the training frames (the PCA eigenvalues), `rank` values.
    variances: Vec<f64>,
    /// Spectral density of the white noise driving each state component (`rank` + 3 with translation).
    process_noise: Vec<f64>,
    /// Prior variance of each state value at (re)initialisation, `(order + 1) x components` values.
    initial_variance: Vec<f64>,
    /// Variance of the off-subspace residual per coordinate, `dim` values.
    residual_variance: Vec<f64>,
}

/// Why [`LowDimModel::from_json`] failed.
#[derive(Debug, thiserror::Error)]
pub enum LowDimLoadError {
    /// The text is not the JSON of a model.
    #[error("malformed low-dimensional Kalman model JSON: {0}")]
    Json(#[source] serde_json::Error),
    /// The JSON is some other file (its `format` tag differs).
    #[error("not a low-dimensional Kalman model: format `{found}`, expected `{LOWDIM_FORMAT}`")]
    Format {
        /// The tag found.
        found: String,
    },
    /// The JSON parsed but its fields are inconsistent.
    #[error("inconsistent low-dimensional Kalman model: {0}")]
    Invalid(#[source] LowRankError),
}

/// The mean of squared values, or 0 for none.
fn mean_square(values: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0_usize);
    for v in values {
        sum += v * v;
        n += 1;
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

impl LowDimModel {
    /// Learns a model from clean recordings (each `frames x dim`, one frame per row, consecutive frames at
    /// `params.rate_hz`). Frames with a non-finite value are left out (and break the differences that estimate
    /// the process noise).
    ///
    /// ```text
    /// y_t = x_t - T c_t   (c_t: the centroid of frame t's points; with translation)
    /// mean = mean_t y_t;   Sigma = cov(y) = C diag(lambda) C^T  (the r leading eigenpairs kept)
    /// a_t = C^T (y_t - mean);  rho_c = mean_t (y_t - mean - C a_t)_c^2
    /// order 0: q_k = E[(a_k,t+1 - a_k,t)^2] / dt
    /// order 1: q_k = 3/2 E[(a_k,t+1 - 2 a_k,t + a_k,t-1)^2] / dt^3
    /// ```
    /// The process noise follows from the variance of the increments of a Wiener process (order 0) and of the
    /// second differences of an integrated one (`Var = 2/3 q dt^3`, order 1); the translation's from `c_t`.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] for parameters out of range or recordings of different widths,
    /// [`LowRankError::TooFewCompleteFrames`] with fewer than `r + 2` complete frames.
    #[expect(
        clippy::too_many_lines,
        reason = "one pass of the fit after another, each documented"
    )]
    pub fn fit(recordings: &[MatRef<'_, f64>], params: &LowDimParams) -> Result<Self, LowRankError> {
        let dim = recordings.first().map_or(0, MatRef::ncols);
        check(
            dim >= 1,
            "recordings",
            dim as f64,
            "need at least one recording with a column",
        )?;
        check(
            recordings.iter().all(|r| r.ncols() == dim),
            "recordings",
            dim as f64,
            "must all have the same number of columns",
        )?;
        check(params.order <= 1, "order", params.order as f64, "must be 0 or 1")?;
        check(
            params.rate_hz.is_finite() && params.rate_hz > 0.0,
            "rate_hz",
            params.rate_hz,
            "must be positive",
        )?;
        check(
            !params.translation || dim.is_multiple_of(3),
            "translation",
            dim as f64,
            "needs frames of 3 values per point",
        )?;
        match params.components {
            Components::Rank(r) => check(r >= 1 && r <= dim, "rank", r as f64, "must be in 1..=dim")?,
            Components::Energy(e) => check(e > 0.0 && e <= 1.0, "energy", e, "must be in (0, 1]")?,
        }
        // Centred complete frames, with their recording and frame index.
        let points = dim / 3;
        let mut frames: Vec<(usize, usize, Vec<f64>, [f64; 3])> = Vec::new();
        for (rec, m) in recordings.iter().enumerate() {
            for t in 0..m.nrows() {
                let row: Vec<f64> = (0..dim).map(|c| m[(t, c)]).collect();
                if !row.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let (y, c) = centre(&row, params.translation, points);
                frames.push((rec, t, y, c));
            }
        }
        let count = frames.len();
        let needed = match params.components {
            Components::Rank(r) => r + 2,
            Components::Energy(_) => 3,
        };
        if count < needed {
            return Err(LowRankError::TooFewCompleteFrames {
                complete: count,
                needed,
            });
        }
        let mut mean = vec![0.0; dim];
        for (_, _, y, _) in &frames {
            for (m, v) in mean.iter_mut().zip(y) {
                *m += v / count as f64;
            }
        }
        let mut cov = Mat::<f64>::zeros(dim, dim);
        for (_, _, y, _) in &frames {
            for i in 0..dim {
                let di = y[i] - mean[i];
                for j in 0..=i {
                    cov[(i, j)] += di * (y[j] - mean[j]) / (count - 1) as f64;
                }
            }
        }
        for i in 0..dim {
            for j in 0..i {
                cov[(j, i)] = cov[(i, j)];
            }
        }
        let evd = cov
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| LowRankError::SvdNotConverged)?;
        let (u, s) = (evd.U(), evd.S().column_vector());
        // Eigenvalues come non-decreasing: component k is eigenpair dim - 1 - k.
        let lambda: Vec<f64> = (0..dim).map(|k| s[dim - 1 - k].max(0.0)).collect();
        let total: f64 = lambda.iter().sum();
        let rank = match params.components {
            Components::Rank(r) => r,
            Components::Energy(e) => {
                let mut acc = 0.0;
                let mut r = dim;
                for (k, l) in lambda.iter().enumerate() {
                    acc += l;
                    if acc >= e * total {
                        r = k + 1;
                        break;
                    }
                }
                r
            }
        };
        let basis: Vec<f64> = (0..rank)
            .flat_map(|k| (0..dim).map(move |c| (k, c)))
            .map(|(k, c)| u[(c, dim - 1 - k)])
            .collect();
        let kept: f64 = lambda[..rank].iter().sum();
        // Coefficients and residuals of every frame.
        let mut coef = vec![0.0; count * rank];
        let mut residual2 = vec![0.0; dim];
        for (i, (_, _, y, _)) in frames.iter().enumerate() {
            let a = &mut coef[i * rank..(i + 1) * rank];
            for (k, ak) in a.iter_mut().enumerate() {
                *ak = (0..dim).map(|c| basis[k * dim + c] * (y[c] - mean[c])).sum();
            }
            for c in 0..dim {
                let rec: f64 = (0..rank).map(|k| basis[k * dim + c] * a[k]).sum();
                let e = y[c] - mean[c] - rec;
                residual2[c] += e * e / count as f64;
            }
        }
        let floor = 1e-12 * (total / dim as f64).max(f64::MIN_POSITIVE);
        let residual_variance: Vec<f64> = residual2.iter().map(|v| v.max(floor)).collect();
        // The series of each state component over runs of consecutive complete frames.
        let components = rank + if params.translation { 3 } else { 0 };
        let value = |i: usize, k: usize| {
            if k < rank {
                coef[i * rank + k]
            } else {
                frames[i].3[k - rank]
            }
        };
        let consecutive = |i: usize, step: usize| {
            frames[i].0 == frames[i + step].0 && frames[i + step].1 == frames[i].1 + step
        };
        let dt = 1.0 / params.rate_hz;
        let mut process_noise = Vec::with_capacity(components);
        let mut velocity_var = Vec::with_capacity(components);
        for k in 0..components {
            let d1 = mean_square(
                (0..count.saturating_sub(1))
                    .filter(|&i| consecutive(i, 1))
                    .map(|i| value(i + 1, k) - value(i, k)),
            );
            velocity_var.push(d1 / (dt * dt));
            let q = if params.order == 0 {
                d1 / dt
            } else {
                1.5 * mean_square(
                    (1..count.saturating_sub(1))
                        .filter(|&i| consecutive(i - 1, 2))
                        .map(|i| value(i + 1, k) - 2.0 * value(i, k) + value(i - 1, k)),
                ) / (dt * dt * dt)
            };
            process_noise.push(q.max(f64::MIN_POSITIVE));
        }
        // Prior: coefficients with their training variance, translation loose (10 x the spread of the training
        // centroids plus the whole shape variance), velocities with their training variance.
        let d = params.order + 1;
        let mut initial_variance = Vec::with_capacity(components * d);
        for k in 0..components {
            let position = if k < rank {
                lambda[k]
            } else {
                let axis: Vec<f64> = (0..count).map(|i| frames[i].3[k - rank]).collect();
                let m = axis.iter().sum::<f64>() / count as f64;
                10.0 * mean_square(axis.iter().map(|v| v - m)) + 10.0 * total
            };
            initial_variance.push(position.max(floor));
            if d == 2 {
                initial_variance.push(velocity_var[k].max(floor));
            }
        }
        Ok(Self {
            format: LOWDIM_FORMAT.to_owned(),
            points: Vec::new(),
            dim,
            rank,
            order: params.order,
            translation: params.translation,
            rate_hz: params.rate_hz,
            energy: if total > 0.0 { kept / total } else { 1.0 },
            mean,
            basis,
            variances: lambda[..rank].to_vec(),
            process_noise,
            initial_variance,
            residual_variance,
        })
    }

    /// A model from its parts (as documented on the fields of the JSON: `basis` is `rank x dim`,
    /// `process_noise` has one value per state component, `initial_variance` one per state value). The basis is
    /// used as given (it should be orthonormal for the output's residual term to mean what it says).
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first field whose size or values are wrong.
    pub fn from_parts(
        dim: usize,
        order: usize,
        translation: bool,
        mean: Vec<f64>,
        basis: Vec<f64>,
        process_noise: Vec<f64>,
        initial_variance: Vec<f64>,
        residual_variance: Vec<f64>,
    ) -> Result<Self, LowRankError> {
        check(dim >= 1, "dim", dim as f64, "must be at least 1")?;
        let rank = basis.len() / dim;
        let model = Self {
            format: LOWDIM_FORMAT.to_owned(),
            points: Vec::new(),
            dim,
            rank,
            order,
            translation,
            rate_hz: 1.0,
            energy: f64::NAN,
            mean,
            variances: vec![f64::NAN; rank],
            basis,
            process_noise,
            initial_variance,
            residual_variance,
        };
        model.validate()?;
        Ok(model)
    }

    /// Checks the sizes and values of every field.
    fn validate(&self) -> Result<(), LowRankError> {
        let dim = self.dim;
        check(dim >= 1, "dim", dim as f64, "must be at least 1")?;
        check(self.order <= 1, "order", self.order as f64, "must be 0 or 1")?;
        check(
            !self.translation || dim.is_multiple_of(3),
            "translation",
            dim as f64,
            "needs frames of 3 values per point",
        )?;
        check(self.rank >= 1, "rank", self.rank as f64, "must be at least 1")?;
        check(
            self.basis.len() == self.rank * dim,
            "basis",
            self.basis.len() as f64,
            "must hold rank x dim values",
        )?;
        check(
            self.mean.len() == dim,
            "mean",
            self.mean.len() as f64,
            "must hold dim values",
        )?;
        check(
            self.points.is_empty() || self.points.len() * 3 == dim,
            "points",
            self.points.len() as f64,
            "must name dim / 3 points (or none)",
        )?;
        let components = self.components();
        check(
            self.process_noise.len() == components,
            "process_noise",
            self.process_noise.len() as f64,
            "must hold one value per state component",
        )?;
        check(
            self.initial_variance.len() == self.state_len(),
            "initial_variance",
            self.initial_variance.len() as f64,
            "must hold one value per state value",
        )?;
        check(
            self.residual_variance.len() == dim,
            "residual_variance",
            self.residual_variance.len() as f64,
            "must hold dim values",
        )?;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        check(
            finite(&self.mean) && finite(&self.basis),
            "basis",
            f64::NAN,
            "mean and basis must be finite",
        )?;
        let positive = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        check(
            positive(&self.process_noise),
            "process_noise",
            f64::NAN,
            "must be positive and finite",
        )?;
        check(
            positive(&self.initial_variance),
            "initial_variance",
            f64::NAN,
            "must be positive and finite",
        )?;
        check(
            positive(&self.residual_variance),
            "residual_variance",
            f64::NAN,
            "must be positive and finite",
        )?;
        Ok(())
    }

    /// The same model with its point names (`dim / 3` of them), checked when a pipeline uses it.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] if there are not `dim / 3` names.
    pub fn with_points(mut self, points: Vec<String>) -> Result<Self, LowRankError> {
        check(
            points.len() * 3 == self.dim,
            "points",
            points.len() as f64,
            "must name dim / 3 points",
        )?;
        self.points = points;
        Ok(self)
    }

    /// Point names (empty when not known).
    pub fn points(&self) -> &[String] {
        &self.points
    }

    /// Values per frame.
    pub const fn dim(&self) -> usize {
        self.dim
    }

    /// Principal components kept.
    pub const fn rank(&self) -> usize {
        self.rank
    }

    /// 0 (random walk) or 1 (constant velocity).
    pub const fn order(&self) -> usize {
        self.order
    }

    /// Whether the translation is a state.
    pub const fn translation(&self) -> bool {
        self.translation
    }

    /// Fraction of the training variance the subspace keeps (`NaN` for a model from parts).
    pub const fn energy(&self) -> f64 {
        self.energy
    }

    /// Frame rate of the training data, Hz.
    pub const fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// State components: `rank`, plus 3 with translation.
    pub const fn components(&self) -> usize {
        self.rank + if self.translation { 3 } else { 0 }
    }

    /// Values in the state: `components x (order + 1)`.
    pub const fn state_len(&self) -> usize {
        self.components() * (self.order + 1)
    }

    /// The mean frame.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Basis vector `k` (`dim` values).
    ///
    /// # Panics
    /// If `k >= rank()`.
    #[track_caller]
    pub fn basis_vector(&self, k: usize) -> &[f64] {
        &self.basis[k * self.dim..(k + 1) * self.dim]
    }

    /// Residual variance per coordinate.
    pub fn residual_variance(&self) -> &[f64] {
        &self.residual_variance
    }

    /// Process noise spectral density per state component.
    pub fn process_noise(&self) -> &[f64] {
        &self.process_noise
    }

    /// The model as JSON.
    ///
    /// # Errors
    /// Never in practice (every field is a number or a name); serde's error otherwise.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }

    /// A model from the JSON written by [`LowDimModel::to_json`], checked field by field.
    ///
    /// # Errors
    /// [`LowDimLoadError`] naming the malformed JSON, the wrong format tag or the inconsistent field.
    pub fn from_json(json: &str) -> Result<Self, LowDimLoadError> {
        let model: Self = from_tagged_json(json, LOWDIM_FORMAT)?;
        model.validate().map_err(LowDimLoadError::Invalid)?;
        Ok(model)
    }

    /// The dense observation matrix `H` (`dim x state_len`, row-major) of the position slots.
    fn observation_matrix(&self) -> Vec<f64> {
        let (dim, n, d) = (self.dim, self.state_len(), self.order + 1);
        let mut h = vec![0.0; dim * n];
        for c in 0..dim {
            for k in 0..self.rank {
                h[c * n + k * d] = self.basis[k * dim + c];
            }
            if self.translation {
                h[c * n + (self.rank + c % 3) * d] = 1.0;
            }
        }
        h
    }
}

/// The `format` field of a model file (empty when absent).
#[derive(Deserialize)]
struct FormatTag {
    /// The tag.
    #[serde(default)]
    format: String,
}

/// Why [`from_tagged_json`] failed; each model's loader maps it into its own error enum.
pub(crate) enum TaggedJsonError {
    /// The text is not JSON of the model.
    Json(serde_json::Error),
    /// The `format` tag found differs from the expected one.
    Format(String),
}

impl From<TaggedJsonError> for LowDimLoadError {
    fn from(e: TaggedJsonError) -> Self {
        match e {
            TaggedJsonError::Json(e) => Self::Json(e),
            TaggedJsonError::Format(found) => Self::Format { found },
        }
    }
}

/// Parses a model file of type `T` whose `format` field must be `format`. The tag is read first, so another
/// kind of file is named as such rather than as a missing field.
pub(crate) fn from_tagged_json<T: DeserializeOwned>(json: &str, format: &str) -> Result<T, TaggedJsonError> {
    let tag: FormatTag = serde_json::from_str(json).map_err(TaggedJsonError::Json)?;
    if tag.format != format {
        return Err(TaggedJsonError::Format(tag.format));
    }
    serde_json::from_str(json).map_err(TaggedJsonError::Json)
}

/// Frame `row` centred on the centroid of its points (with `translation`), and the centroid.
fn centre(row: &[f64], translation: bool, points: usize) -> (Vec<f64>, [f64; 3]) {
    let mut c = [0.0; 3];
    if translation {
        for (i, v) in row.iter().enumerate() {
            c[i % 3] += v / points as f64;
        }
    }
    (row.iter().enumerate().map(|(i, v)| v - c[i % 3]).collect(), c)
}

/// Parameters of a [`LowDimKalman`] filter, validated by [`LowDimFilterParams::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowDimFilterParams {
    measurement_std: f64,
    process_noise_scale: f64,
    max_gap: usize,
    gate_sigmas: Option<f64>,
    keep_observed: bool,
}

impl LowDimFilterParams {
    /// `measurement_std`: standard deviation of the measurement noise of one coordinate (model units, > 0);
    /// `process_noise_scale`: factor on the learned process noise (> 0, 1 = as learned); `max_gap`: frames
    /// without any observed coordinate bridged by prediction (longer gaps output `NaN` and restart the
    /// filter); `gate_sigmas`: a scalar innovation farther than this many standard deviations rejects the
    /// coordinate (flagged `rejected`, its estimate output instead); `keep_observed`: observed coordinates
    /// pass through unchanged (only missing ones are filled).
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] for a non-positive or non-finite value.
    pub fn new(
        measurement_std: f64,
        process_noise_scale: f64,
        max_gap: usize,
        gate_sigmas: Option<f64>,
        keep_observed: bool,
    ) -> Result<Self, LowRankError> {
        check(
            measurement_std.is_finite() && measurement_std > 0.0,
            "measurement_std",
            measurement_std,
            "must be positive",
        )?;
        check(
            process_noise_scale.is_finite() && process_noise_scale > 0.0,
            "process_noise_scale",
            process_noise_scale,
            "must be positive",
        )?;
        if let Some(g) = gate_sigmas {
            check(g.is_finite() && g > 0.0, "gate_sigmas", g, "must be positive")?;
        }
        Ok(Self {
            measurement_std,
            process_noise_scale,
            max_gap,
            gate_sigmas,
            keep_observed,
        })
    }

    /// The measurement noise standard deviation.
    pub const fn measurement_std(&self) -> f64 {
        self.measurement_std
    }
}

/// A causal low-dimensional Kalman filter over frames of a [`LowDimModel`] (see the module docs); every buffer
/// is allocated by [`LowDimKalman::new`], so [`LowDimKalman::step`] does not allocate.
#[derive(Debug, Clone)]
pub struct LowDimKalman {
    dim: usize,
    n: usize,
    d: usize,
    order: usize,
    params: LowDimFilterParams,
    mean: Vec<f64>,
    /// `dim x n`, row-major.
    h: Vec<f64>,
    /// `sigma^2 + rho_c`.
    r: Vec<f64>,
    /// `rho_c / (rho_c + sigma^2)`.
    blend: Vec<f64>,
    q: Vec<f64>,
    p0: Vec<f64>,
    x: Vec<f64>,
    /// `n x n`, row-major.
    p: Vec<f64>,
    ph: Vec<f64>,
    k: Vec<f64>,
    /// Per component `d x d` transition and noise blocks of the cached `dt`.
    f_block: [f64; 4],
    q_blocks: Vec<f64>,
    cached_dt: f64,
    initialised: bool,
    gap: usize,
    last_t_ns: Option<i64>,
    last_out: Vec<f64>,
    last_flags: Vec<Provenance>,
    /// Update status of each coordinate of the current frame.
    status: Vec<Provenance>,
    stale: u64,
}

/// What happened to one frame in a [`LowDimKalman::step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LowDimStep {
    /// At least one coordinate updated the state.
    Updated,
    /// No coordinate observed: the output is the prediction.
    Predicted,
    /// No state (nothing seen yet, or a gap longer than `max_gap`): the output is `NaN`.
    NoState,
    /// The timestamp did not advance: the previous output was repeated.
    Stale,
}

impl LowDimKalman {
    /// A filter over `model` with no state yet.
    pub fn new(model: &LowDimModel, params: LowDimFilterParams) -> Self {
        let (dim, n, d) = (model.dim, model.state_len(), model.order + 1);
        let s2 = params.measurement_std * params.measurement_std;
        Self {
            dim,
            n,
            d,
            order: model.order,
            params,
            mean: model.mean.clone(),
            h: model.observation_matrix(),
            r: model.residual_variance.iter().map(|rho| s2 + rho).collect(),
            blend: model
                .residual_variance
                .iter()
                .map(|rho| rho / (rho + s2))
                .collect(),
            q: model
                .process_noise
                .iter()
                .map(|q| q * params.process_noise_scale)
                .collect(),
            p0: model.initial_variance.clone(),
            x: vec![0.0; n],
            p: vec![0.0; n * n],
            ph: vec![0.0; n],
            k: vec![0.0; n],
            f_block: [1.0, 0.0, 0.0, 1.0],
            q_blocks: vec![0.0; model.components() * d * d],
            cached_dt: f64::NAN,
            initialised: false,
            gap: 0,
            last_t_ns: None,
            last_out: vec![f64::NAN; dim],
            last_flags: vec![Provenance::Missing; dim],
            status: vec![Provenance::Missing; dim],
            stale: 0,
        }
    }

    /// The state (`state_len` values; zeros before the first frame).
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// The state covariance (`state_len x state_len`, row-major).
    pub fn covariance(&self) -> &[f64] {
        &self.p
    }

    /// Whether the filter holds a state.
    pub const fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Frames whose timestamp did not advance.
    pub const fn stale_timestamps(&self) -> u64 {
        self.stale
    }

    /// Clears the state, as if no frame had been seen (the stale counter is kept).
    pub fn reset(&mut self) {
        self.initialised = false;
        self.gap = 0;
        self.last_t_ns = None;
        self.last_out.fill(f64::NAN);
        self.last_flags.fill(Provenance::Missing);
    }

    /// Prior state and covariance.
    fn initialise(&mut self) {
        self.x.fill(0.0);
        self.p.fill(0.0);
        for (i, v) in self.p0.iter().enumerate() {
            self.p[i * self.n + i] = *v;
        }
        self.initialised = true;
        self.gap = 0;
    }

    /// Transition and noise blocks for `dt` (computed once per distinct `dt`).
    fn blocks(&mut self, dt: f64) {
        // The same step as the last one (bit for bit): the blocks are still valid.
        if dt.to_bits() == self.cached_dt.to_bits() {
            return;
        }
        self.cached_dt = dt;
        let d = self.d;
        if self.order == 0 {
            let f = WienerProcess::<1> { q: 1.0 }.transition(dt);
            let q = WienerProcess::<1> { q: 1.0 }.process_noise(dt);
            self.f_block = [f[(0, 0)], 0.0, 0.0, 1.0];
            for (k, qk) in self.q.iter().enumerate() {
                self.q_blocks[k] = qk * q[(0, 0)];
            }
        } else {
            let f = WienerProcess::<2> { q: 1.0 }.transition(dt);
            let q = WienerProcess::<2> { q: 1.0 }.process_noise(dt);
            self.f_block = [f[(0, 0)], f[(0, 1)], f[(1, 0)], f[(1, 1)]];
            for (k, qk) in self.q.iter().enumerate() {
                for i in 0..2 {
                    for j in 0..2 {
                        self.q_blocks[k * d * d + i * d + j] = qk * q[(i, j)];
                    }
                }
            }
        }
    }

    /// `x = F x`, `P = F P F^T + Q` with `F`, `Q` block diagonal.
    fn predict(&mut self, dt: f64) {
        self.blocks(dt);
        let (n, d) = (self.n, self.d);
        if d == 1 {
            for (i, qi) in self.q_blocks.iter().enumerate() {
                self.p[i * n + i] += qi;
            }
            return;
        }
        let f = self.f_block;
        let components = n / 2;
        for b in 0..components {
            let (i0, i1) = (2 * b, 2 * b + 1);
            let (x0, x1) = (self.x[i0], self.x[i1]);
            self.x[i0] = f[0] * x0 + f[1] * x1;
            self.x[i1] = f[2] * x0 + f[3] * x1;
            // Rows: P = F P.
            for j in 0..n {
                let (p0, p1) = (self.p[i0 * n + j], self.p[i1 * n + j]);
                self.p[i0 * n + j] = f[0] * p0 + f[1] * p1;
                self.p[i1 * n + j] = f[2] * p0 + f[3] * p1;
            }
        }
        for b in 0..components {
            let (j0, j1) = (2 * b, 2 * b + 1);
            // Columns: P = P F^T.
            for i in 0..n {
                let (p0, p1) = (self.p[i * n + j0], self.p[i * n + j1]);
                self.p[i * n + j0] = f[0] * p0 + f[1] * p1;
                self.p[i * n + j1] = f[2] * p0 + f[3] * p1;
            }
            for i in 0..2 {
                for j in 0..2 {
                    self.p[(2 * b + i) * n + 2 * b + j] += self.q_blocks[b * 4 + i * 2 + j];
                }
            }
        }
    }

    /// The estimate of coordinate `c` from the state: `mean_c + H_c x`.
    fn reconstruct(&self, c: usize) -> f64 {
        let row = &self.h[c * self.n..(c + 1) * self.n];
        self.mean[c] + row.iter().zip(&self.x).map(|(h, x)| h * x).sum::<f64>()
    }

    /// Sequential scalar updates by the observed coordinates of `frame`; `accepted[c]` says which were used
    /// (the others were missing or gated). Returns whether any coordinate updated the state.
    fn update(&mut self, frame: &[f64], accepted: &mut [Provenance]) -> bool {
        let n = self.n;
        let mut any = false;
        for c in 0..self.dim {
            let z = frame[c];
            if !z.is_finite() {
                accepted[c] = Provenance::Missing;
                continue;
            }
            let row = &self.h[c * n..(c + 1) * n];
            // ph = P h (P symmetric), s = h^T P h + r.
            for (i, phi) in self.ph.iter_mut().enumerate() {
                let prow = &self.p[i * n..(i + 1) * n];
                *phi = prow.iter().zip(row).map(|(p, h)| p * h).sum();
            }
            let s = row.iter().zip(&self.ph).map(|(h, p)| h * p).sum::<f64>() + self.r[c];
            let nu = z - self.reconstruct(c);
            if let Some(g) = self.params.gate_sigmas
                && nu * nu > g * g * s
            {
                accepted[c] = Provenance::Rejected;
                continue;
            }
            for (k, ph) in self.k.iter_mut().zip(&self.ph) {
                *k = ph / s;
            }
            for (x, k) in self.x.iter_mut().zip(&self.k) {
                *x += k * nu;
            }
            // Joseph form for one scalar measurement:
            // P' = (I - k h^T) P (I - k h^T)^T + r k k^T = P - k ph^T - ph k^T + s k k^T.
            for i in 0..n {
                let (ki, phi) = (self.k[i], self.ph[i]);
                let prow = &mut self.p[i * n..(i + 1) * n];
                for ((p, &kj), &phj) in prow.iter_mut().zip(&self.k).zip(&self.ph) {
                    *p += -ki * phj - phi * kj + s * ki * kj;
                }
            }
            accepted[c] = Provenance::Measured;
            any = true;
        }
        any
    }

    /// Writes the output of the current state for `frame` given what the update did to each coordinate.
    fn write(
        &self,
        frame: &[f64],
        status: &[Provenance],
        predicted: bool,
        out: &mut [f64],
        flags: &mut [Provenance],
    ) {
        for c in 0..self.dim {
            let estimate = self.reconstruct(c);
            let (value, flag) = match status[c] {
                Provenance::Measured if self.params.keep_observed => (frame[c], Provenance::Measured),
                Provenance::Measured => (
                    estimate + self.blend[c] * (frame[c] - estimate),
                    Provenance::Filtered,
                ),
                Provenance::Rejected => (estimate, Provenance::Rejected),
                _ if predicted => (estimate, Provenance::Predicted),
                _ => (estimate, Provenance::Filled),
            };
            out[c] = value;
            flags[c] = flag;
        }
    }

    /// Steps one frame (`dim` values, `NaN` = missing) taken at `t_ns`, writing the estimate of every
    /// coordinate and its flag: `filtered` (observed; `measured` with `keep_observed`), `filled` (missing,
    /// reconstructed from the frame's observed coordinates), `predicted` (no coordinate observed, within
    /// `max_gap`), `rejected` (gated), `missing` (`NaN`: no state). A timestamp that does not advance repeats
    /// the previous output and is counted. Does not allocate.
    ///
    /// # Panics
    /// If `frame` or `out` or `flags` does not hold `dim` values (a caller bug).
    #[track_caller]
    pub fn step(
        &mut self,
        t_ns: i64,
        frame: &[f64],
        out: &mut [f64],
        flags: &mut [Provenance],
    ) -> LowDimStep {
        let dim = self.dim;
        assert!(
            frame.len() == dim && out.len() == dim && flags.len() == dim,
            "LowDimKalman::step: frame, out and flags need {dim} values"
        );
        if let Some(last) = self.last_t_ns
            && t_ns <= last
        {
            self.stale += 1;
            out.copy_from_slice(&self.last_out);
            flags.copy_from_slice(&self.last_flags);
            return LowDimStep::Stale;
        }
        let mut status = core::mem::take(&mut self.status);
        let kind = self.advance(t_ns, frame, &mut status);
        if kind == LowDimStep::NoState {
            out.fill(f64::NAN);
            flags.fill(Provenance::Missing);
        } else {
            self.write(frame, &status, kind == LowDimStep::Predicted, out, flags);
        }
        self.status = status;
        self.last_out.copy_from_slice(out);
        self.last_flags.copy_from_slice(flags);
        kind
    }

    /// Predict and update for a frame whose timestamp advanced; `status` gets each coordinate's update
    /// status.
    fn advance(&mut self, t_ns: i64, frame: &[f64], status: &mut [Provenance]) -> LowDimStep {
        let observed = frame.iter().any(|v| v.is_finite());
        let previous = self.last_t_ns.replace(t_ns);
        if self.initialised {
            #[expect(clippy::cast_precision_loss, reason = "nanosecond steps far below 2^52")]
            let dt = previous.map_or(0.0, |p| t_ns.saturating_sub(p) as f64 * 1e-9);
            self.predict(dt);
        } else if observed {
            self.initialise();
        } else {
            status.fill(Provenance::Missing);
            return LowDimStep::NoState;
        }
        if self.update(frame, status) {
            self.gap = 0;
            return LowDimStep::Updated;
        }
        if observed {
            // Every observed coordinate was gated: a prediction, but not a gap.
            return LowDimStep::Predicted;
        }
        self.gap += 1;
        if self.gap > self.params.max_gap {
            self.initialised = false;
            status.fill(Provenance::Missing);
            return LowDimStep::NoState;
        }
        LowDimStep::Predicted
    }

    /// Rauch-Tung-Striebel smoothing of a whole recording (`frames` row-major, `times_ns.len()` frames of `dim`
    /// values): the filter forward (as [`LowDimKalman::step`]), then backward over each run of frames with a
    /// state:
    ///
    /// ```text
    /// G_t = P_t|t F_t+1^T P_t+1|t^-1
    /// s_t|T = s_t|t + G_t (s_t+1|T - s_t+1|t),   P_t|T = P_t|t + G_t (P_t+1|T - P_t+1|t) G_t^T
    /// ```
    /// (Rauch, Tung & Striebel 1965; Burke & Lasenby 2016 smooth the same way). Writes every frame's estimate
    /// and flag into `out` and `flags` (frames without any observation inside a run are `filled`) and
    /// returns the smoothed states (`frames x state_len`, `NaN` where there is no state). Allocates the
    /// histories. The filter is reset first and left reset.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when a predicted covariance is not positive definite (a model with
    /// degenerate noise).
    ///
    /// # Panics
    /// If the buffers do not hold `times_ns.len() x dim` values.
    #[track_caller]
    #[expect(
        clippy::too_many_lines,
        reason = "forward pass, backward pass and output, in order"
    )]
    pub fn smooth(
        &mut self,
        times_ns: &[i64],
        frames: &[f64],
        out: &mut [f64],
        flags: &mut [Provenance],
    ) -> Result<Vec<f64>, LowRankError> {
        let (dim, n) = (self.dim, self.n);
        let count = times_ns.len();
        assert!(
            frames.len() == count * dim && out.len() == count * dim && flags.len() == count * dim,
            "LowDimKalman::smooth: buffers need {count} x {dim} values"
        );
        self.reset();
        let mut kinds = Vec::with_capacity(count);
        let mut status = vec![Provenance::Missing; count * dim];
        let mut x_pred = vec![f64::NAN; count * n];
        let mut p_pred = vec![f64::NAN; count * n * n];
        let mut x_filt = vec![f64::NAN; count * n];
        let mut p_filt = vec![f64::NAN; count * n * n];
        let mut dts = vec![f64::NAN; count];
        for t in 0..count {
            let frame = &frames[t * dim..(t + 1) * dim];
            if self.last_t_ns.is_some_and(|last| times_ns[t] <= last) {
                self.stale += 1;
                kinds.push(LowDimStep::Stale);
                continue;
            }
            let was = self.initialised;
            let previous = self.last_t_ns;
            // The prediction (or prior), recorded before the update.
            let observed = frame.iter().any(|v| v.is_finite());
            if was {
                #[expect(clippy::cast_precision_loss, reason = "nanosecond steps far below 2^52")]
                let dt = previous.map_or(0.0, |p| times_ns[t].saturating_sub(p) as f64 * 1e-9);
                self.predict(dt);
                dts[t] = dt;
            } else if observed {
                self.initialise();
            }
            if self.initialised {
                x_pred[t * n..(t + 1) * n].copy_from_slice(&self.x);
                p_pred[t * n * n..(t + 1) * n * n].copy_from_slice(&self.p);
            }
            self.last_t_ns = Some(times_ns[t]);
            let kind = if self.initialised {
                let st = &mut status[t * dim..(t + 1) * dim];
                if self.update(frame, st) {
                    self.gap = 0;
                    LowDimStep::Updated
                } else if observed {
                    LowDimStep::Predicted
                } else {
                    self.gap += 1;
                    if self.gap > self.params.max_gap {
                        self.initialised = false;
                        LowDimStep::NoState
                    } else {
                        LowDimStep::Predicted
                    }
                }
            } else {
                LowDimStep::NoState
            };
            if kind != LowDimStep::NoState {
                x_filt[t * n..(t + 1) * n].copy_from_slice(&self.x);
                p_filt[t * n * n..(t + 1) * n * n].copy_from_slice(&self.p);
            }
            kinds.push(kind);
        }
        // Backward, from the end of each run of frames with a state (stale frames are skipped over).
        let mut states = vec![f64::NAN; count * n];
        let live = |k: LowDimStep| matches!(k, LowDimStep::Updated | LowDimStep::Predicted);
        let mut next: Option<usize> = None;
        let mut p_next = Mat::<f64>::zeros(n, n);
        for t in (0..count).rev() {
            match kinds[t] {
                LowDimStep::Stale => continue,
                LowDimStep::NoState => {
                    next = None;
                    continue;
                }
                LowDimStep::Updated | LowDimStep::Predicted => {}
            }
            let pf = MatRef::from_row_major_slice(&p_filt[t * n * n..(t + 1) * n * n], n, n);
            match next {
                // The run's last frame, or the next frame restarted the filter (its prior is no prediction).
                Some(u) if live(kinds[u]) && dts[u].is_finite() => {
                    self.blocks(dts[u]);
                    let f = self.transition_matrix();
                    let pp = MatRef::from_row_major_slice(&p_pred[u * n * n..(u + 1) * n * n], n, n);
                    let llt = pp.llt(Side::Lower).map_err(|_| LowRankError::InvalidParameter {
                        name: "process_noise",
                        value: t as f64,
                        reason: "the predicted covariance at this frame is not positive definite",
                    })?;
                    // G^T = P_pred^-1 F P_filt.
                    let gt = llt.solve(&f * pf);
                    let g = gt.transpose();
                    let xs_next =
                        MatRef::from_column_major_slice(&states[u * n..(u + 1) * n], n, 1).to_owned();
                    let xp_next = MatRef::from_column_major_slice(&x_pred[u * n..(u + 1) * n], n, 1);
                    let xf = MatRef::from_column_major_slice(&x_filt[t * n..(t + 1) * n], n, 1);
                    let xs = xf + g * (&xs_next - xp_next);
                    let ps = pf + g * (&p_next - pp) * gt.as_ref();
                    for i in 0..n {
                        states[t * n + i] = xs[(i, 0)];
                    }
                    p_next = ps;
                }
                _ => {
                    states[t * n..(t + 1) * n].copy_from_slice(&x_filt[t * n..(t + 1) * n]);
                    p_next = pf.to_owned();
                }
            }
            next = Some(t);
        }
        // Outputs from the smoothed states.
        for t in 0..count {
            let o = t * dim..(t + 1) * dim;
            match kinds[t] {
                LowDimStep::Stale => {
                    if t == 0 {
                        out[o.clone()].fill(f64::NAN);
                        flags[o].fill(Provenance::Missing);
                    } else {
                        out.copy_within((t - 1) * dim..t * dim, t * dim);
                        flags.copy_within((t - 1) * dim..t * dim, t * dim);
                    }
                }
                LowDimStep::NoState => {
                    out[o.clone()].fill(f64::NAN);
                    flags[o].fill(Provenance::Missing);
                }
                LowDimStep::Updated | LowDimStep::Predicted => {
                    self.x.copy_from_slice(&states[t * n..(t + 1) * n]);
                    let (frame, st) = (&frames[o.clone()], &status[o.clone()]);
                    let (out_t, flags_t) = (&mut out[o.clone()], &mut flags[o]);
                    self.write(frame, st, false, out_t, flags_t);
                }
            }
        }
        self.reset();
        Ok(states)
    }

    /// The full transition matrix of the cached `dt` (`n x n`).
    fn transition_matrix(&self) -> Mat<f64> {
        let (n, d) = (self.n, self.d);
        Mat::from_fn(n, n, |i, j| {
            if i / d == j / d {
                if d == 1 {
                    self.f_block[0]
                } else {
                    self.f_block[(i % 2) * 2 + j % 2]
                }
            } else {
                0.0
            }
        })
    }
}
