//! Interacting multiple model (IMM) filter: per coordinate, `M` kinematic Kalman filters of the same order with
//! different process noises (a calm and an agile model), mixed by a Markov chain over the modes.
//!
//! A single Kalman filter trades lag against noise with one bandwidth for the whole recording. Human joints
//! alternate between holding still (stance, a resting hand) and fast swings, so the best bandwidth changes from
//! second to second; the IMM estimator keeps one filter per bandwidth and weighs them by how well each has
//! predicted the recent measurements (Blom & Bar-Shalom 1988, "The interacting multiple model algorithm for
//! systems with Markovian switching coefficients", IEEE TAC 33(8); Bar-Shalom, Li & Kirubarajan 2001,
//! *Estimation with Applications to Tracking and Navigation*, section 11.6.6). One step, for each coordinate:
//!
//! ```text
//! mixing:   c_j = sum_i pi_ij mu_i,   w_ij = pi_ij mu_i / c_j
//!           x0_j = sum_i w_ij x_i,    P0_j = sum_i w_ij (P_i + (x_i - x0_j)(x_i - x0_j)')
//! predict:  x_j = F(dt) x0_j,         P_j = F P0_j F' + Q_j(dt)             (each model j, Joseph update below)
//! update:   nu_j = z - H x_j,  S_j = H P_j H' + R / c,  K_j = P_j H' / S_j
//!           x_j += K_j nu_j,   P_j = (I - K_j H) P_j (I - K_j H)' + K_j (R / c) K_j'
//!           L_j = N(nu_j; 0, S_j),    mu_j = c_j L_j / sum_k c_k L_k
//! output:   x = sum_j mu_j H x_j
//! ```
//!
//! with the Markov matrix `pi_ii = exp(-dt / tau)`, `pi_ij = (1 - pi_ii) / (M - 1)`: a mode lasts `tau`
//! seconds on average whatever the frame rate ([`ImmParams::with_mode_time`]). A missing coordinate (or a
//! confidence that is not finite and positive) is mixed and predicted only, `mu_j = c_j`, flagged
//! [`Provenance::Predicted`] up to the gap policy's `max_gap`, then `NaN` ([`Provenance::Missing`]) until the
//! next measurement re-initialises it. The mode probabilities are computed from likelihood ratios to the
//! model with the smallest normalised innovation, so they cannot all underflow.
//!
//! **Gate** ([`ImmParams::with_gate`]): a coordinate that no model explains, `min_j nu_j^2 / S_j > chi2_1(p)`,
//! is rejected (mixed and predicted, `mu_j = c_j`, flagged [`Provenance::Rejected`]), with the lock-out guard of
//! [`super::robust`]: a run of rejections counts while consecutive rejected innovations agree,
//! `|nu_k - nu_(k-1)|^2 / (S_k + S_(k-1)) <= chi2_1(p)` (those of the model with the smallest distance), and
//! after `max_rejections` of them the next consistent failure re-initialises the coordinate at the measurement.
//!
//! **Outliers** ([`ImmParams::with_outliers`]): with an outlier probability `eps`, a coordinate's measurement
//! noise is the mixture `(1 - eps) N(0, r) + eps N(0, r_out)` (a wide component for the samples a pose
//! estimator gets wrong). Each model's update is then the moment-matched mixture of its two Kalman updates,
//! weighted by the posterior probability that the measurement is an inlier, and its mode likelihood is the
//! mixture's, so a moderate outlier the gate lets through moves the estimate little and does not switch the
//! modes (the Gaussian-mixture measurement update of Sorenson & Alspach 1971, "Recursive Bayesian estimation
//! using Gaussian sums", Automatica 7(4), with two components collapsed to one):
//!
//! ```text
//! S_j = P_j[0][0] + r,  So_j = P_j[0][0] + r_out
//! a_j = (1 - eps) N(nu_j; 0, S_j),  b_j = eps N(nu_j; 0, So_j),  beta_j = a_j / (a_j + b_j)
//! x_j = beta_j x_j(r) + (1 - beta_j) x_j(r_out)
//! P_j = beta_j P_j(r) + (1 - beta_j) P_j(r_out) + beta_j (1 - beta_j) d d',  d = x_j(r) - x_j(r_out)
//! mu_j = c_j (a_j + b_j) / sum_k c_k (a_k + b_k)
//! ```
//!
//! where `x_j(r)`, `P_j(r)` is the Joseph-form update above with measurement variance `r`. On the shared
//! recordings under the survey's high-error jitter (10 % of coordinates off by up to 500 mm), `eps = 0.02`
//! with `r_out = (5 sqrt(r))^2` took 2.6 mm off the IMM fixed-lag smoother's error for 0.2 mm more under
//! the low-error jitter.
//!
//! Each coordinate has its own modes (x, y and z of a joint need not be fast at the same time): on the shared
//! recordings under the survey's low-error jitter this was 4 % better than one mode per point.
//!
//! Initialisation: the first measurement of a coordinate sets every model's position, higher derivatives
//! zero, `P = diag(initial_variance)` (as [`super::Kalman`]), and equal mode probabilities. `step` never
//! allocates.

use nalgebra::{SMatrix, SVector};

use super::linear::{KalmanParams, distrust};
use super::models::{TransitionModel, WienerProcess};
use super::robust::{AxisLockOut, chi2_quantile};
use crate::{FrameClock, GapPolicy, GapState, ParamError, PointFilter, PointSample, Provenance, Tick};

/// Validated parameters of an [`Imm`] filter of `M` models with `N` states per axis (order `N - 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImmParams<const N: usize, const M: usize> {
    q: [f64; M],
    r: f64,
    initial_variance: SVector<f64, N>,
    mode_time_s: f64,
    gate_probability: Option<f64>,
    gate: f64,
    max_rejections: u32,
    gap: GapPolicy,
    // (probability, variance) of the outlier component of the measurement noise.
    outliers: Option<(f64, f64)>,
}

impl<const N: usize, const M: usize> ImmParams<N, M> {
    /// Default mean time in one mode, seconds.
    pub const DEFAULT_MODE_TIME_S: f64 = 2.0;
    /// Default number of consecutive consistent rejections before re-initialising (with a gate).
    pub const DEFAULT_MAX_REJECTIONS: u32 = 2;

    /// `M` continuous white-noise models of order `N - 1` with spectral densities `q` (units^2 / s^(2N-1)),
    /// measured with variance `r` per coordinate; the initial covariance of [`KalmanParams::new`], mode time
    /// [`Self::DEFAULT_MODE_TIME_S`], no gate, gap policy [`GapPolicy::DEFAULT`].
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if a `q` or `r` is not finite and positive; [`ParamError::BadInteger`] for
    /// fewer than two models.
    pub fn new(q: [f64; M], r: f64) -> Result<Self, ParamError> {
        if M < 2 {
            return Err(ParamError::BadInteger {
                name: "models",
                value: M,
                rule: "an IMM filter mixes at least two models",
            });
        }
        for &qm in &q {
            ParamError::check_positive("process_noise_density", qm)?;
        }
        let base = KalmanParams::<N>::new(q[0], r)?;
        Ok(Self {
            q,
            r,
            initial_variance: *base.initial_variance(),
            mode_time_s: Self::DEFAULT_MODE_TIME_S,
            gate_probability: None,
            gate: f64::INFINITY,
            max_rejections: Self::DEFAULT_MAX_REJECTIONS,
            gap: GapPolicy::DEFAULT,
            outliers: None,
        })
    }

    /// One model per motion bandwidth (Hz, each the -3 dB frequency of its steady-state filter), with the
    /// process noise of [`KalmanParams::from_noise`] for the measurement noise standard deviation and the nominal
    /// sample rate, and that function's initial covariance.
    ///
    /// # Errors
    /// As [`KalmanParams::from_noise`] for each bandwidth, and [`ParamError::BadInteger`] for fewer than two
    /// models.
    pub fn from_noise(
        measurement_std: f64,
        bandwidths_hz: [f64; M],
        sample_rate_hz: f64,
    ) -> Result<Self, ParamError> {
        let mut q = [0.0; M];
        let mut initial_variance = SVector::zeros();
        for (qm, &bw) in q.iter_mut().zip(&bandwidths_hz) {
            let p = KalmanParams::<N>::from_noise(measurement_std, bw, sample_rate_hz)?;
            *qm = p.q();
            initial_variance = *p.initial_variance();
        }
        Ok(Self {
            initial_variance,
            ..Self::new(q, measurement_std * measurement_std)?
        })
    }

    /// The mean time in one mode, seconds: the switching probability over a step of `dt` seconds is
    /// `1 - exp(-dt / mode_time_s)`.
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if it is not finite and positive.
    pub fn with_mode_time(self, mode_time_s: f64) -> Result<Self, ParamError> {
        Ok(Self {
            mode_time_s: ParamError::check_positive("mode_time_s", mode_time_s)?,
            ..self
        })
    }

    /// A chi-square gate at `gate_probability` (1 degree of freedom per coordinate) with the lock-out guard.
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] if `gate_probability` is not in `[0.5, 1 - 1e-12]`.
    pub fn with_gate(self, gate_probability: f64) -> Result<Self, ParamError> {
        let p = ParamError::check_range("gate_probability", gate_probability, 0.5, 1.0 - 1e-12)?;
        Ok(Self {
            gate_probability: Some(p),
            gate: chi2_quantile(1, p),
            ..self
        })
    }

    /// Consecutive consistent rejections tolerated before re-initialising (see the module docs).
    #[must_use]
    pub fn with_max_rejections(self, max_rejections: u32) -> Self {
        Self {
            max_rejections,
            ..self
        }
    }

    /// Outlier-tolerant updates: the measurement noise of a coordinate is a mixture, with probability
    /// `1 - probability` the nominal `N(0, r)` and with `probability` a wide `N(0, outlier_std^2)` (see the
    /// [module docs](self), "Outliers"). `probability = 0` turns it off.
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] if `probability` is not in `[0, 0.5]`; [`ParamError::NotPositive`] if
    /// `outlier_std` is not finite and positive.
    pub fn with_outliers(self, probability: f64, outlier_std: f64) -> Result<Self, ParamError> {
        let p = ParamError::check_range("outlier_probability", probability, 0.0, 0.5)?;
        let s = ParamError::check_positive("outlier_std", outlier_std)?;
        Ok(Self {
            outliers: (p > 0.0).then_some((p, s * s)),
            ..self
        })
    }

    /// Replaces the gap policy.
    #[must_use]
    pub fn with_gap(self, gap: GapPolicy) -> Self {
        Self { gap, ..self }
    }

    /// The process noise spectral density of each model.
    pub const fn q(&self) -> &[f64; M] {
        &self.q
    }

    /// The measurement variance per coordinate.
    pub const fn r(&self) -> f64 {
        self.r
    }

    /// The mean time in one mode, seconds.
    pub const fn mode_time_s(&self) -> f64 {
        self.mode_time_s
    }

    /// The gate probability, if gated.
    pub const fn gate_probability(&self) -> Option<f64> {
        self.gate_probability
    }

    /// The gap policy.
    pub const fn gap(&self) -> GapPolicy {
        self.gap
    }

    /// The outlier probability and the outlier component's variance, if outlier-tolerant.
    pub const fn outliers(&self) -> Option<(f64, f64)> {
        self.outliers
    }
}

/// The models and mode probabilities of one coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis<const N: usize, const M: usize> {
    x: [SVector<f64, N>; M],
    p: [SMatrix<f64, N, N>; M],
    mu: [f64; M],
    live: bool,
    gap: GapState,
    lock: AxisLockOut,
}

impl<const N: usize, const M: usize> Axis<N, M> {
    fn empty() -> Self {
        Self {
            x: [SVector::zeros(); M],
            p: [SMatrix::zeros(); M],
            mu: [0.0; M],
            live: false,
            gap: GapState::new(),
            lock: AxisLockOut::default(),
        }
    }

    fn init(&mut self, z: f64, initial_variance: &SVector<f64, N>) {
        for (x, p) in self.x.iter_mut().zip(&mut self.p) {
            *x = SVector::zeros();
            x[0] = z;
            *p = SMatrix::from_diagonal(initial_variance);
        }
        self.mu = [1.0 / M as f64; M];
        self.live = true;
        self.lock.clear();
    }

    /// The combined position `sum_j mu_j x_j[0]`.
    fn position(&self) -> f64 {
        self.x.iter().zip(&self.mu).map(|(x, mu)| mu * x[0]).sum()
    }

    /// Mixing and prediction; returns the predicted mode probabilities `c`.
    fn mix_predict(&mut self, step: &StepModels<N, M>) -> [f64; M] {
        let mut c = [0.0; M];
        for (j, cj) in c.iter_mut().enumerate() {
            *cj = (0..M).map(|i| step.pi(i, j) * self.mu[i]).sum();
        }
        let (x_old, p_old) = (self.x, self.p);
        for j in 0..M {
            let (x0, p0) = if c[j] > 0.0 {
                let weight = |i: usize| step.pi(i, j) * self.mu[i] / c[j];
                let mut x0 = SVector::<f64, N>::zeros();
                for (i, x) in x_old.iter().enumerate() {
                    x0 += x * weight(i);
                }
                let mut p0 = SMatrix::<f64, N, N>::zeros();
                for (i, (x, p)) in x_old.iter().zip(&p_old).enumerate() {
                    let d = x - x0;
                    p0 += (p + d * d.transpose()) * weight(i);
                }
                (x0, p0)
            } else {
                // A mode that cannot be reached keeps its own state.
                (x_old[j], p_old[j])
            };
            self.x[j] = step.f * x0;
            let p = step.f * p0 * step.f.transpose() + step.q[j];
            self.p[j] = (p + p.transpose()) * 0.5;
        }
        c
    }
}

/// The Joseph-form update of a state `x`, `P` by a position innovation `nu` of variance `s = P[0][0] + r`.
#[inline]
fn joseph_update<const N: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    nu: f64,
    r: f64,
    s: f64,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let k = p.column(0).into_owned() / s;
    let mut ikh = SMatrix::<f64, N, N>::identity();
    for i in 0..N {
        ikh[(i, 0)] -= k[i];
    }
    (x + k * nu, ikh * p * ikh.transpose() + k * k.transpose() * r)
}

/// The mode probabilities `w / sum(w)` from unnormalised weights, or `fallback` (the predicted probabilities)
/// when the weights sum to zero or overflow.
fn normalised<const M: usize>(w: [f64; M], fallback: [f64; M]) -> [f64; M] {
    let total: f64 = w.iter().sum();
    if total > 0.0 && total.is_finite() {
        w.map(|wj| wj / total)
    } else {
        fallback
    }
}

/// Transition, process noises and Markov matrix of the last distinct `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StepModels<const N: usize, const M: usize> {
    dt: f64,
    f: SMatrix<f64, N, N>,
    q: [SMatrix<f64, N, N>; M],
    stay: f64,
    switch: f64,
}

impl<const N: usize, const M: usize> StepModels<N, M> {
    #[inline]
    fn pi(&self, i: usize, j: usize) -> f64 {
        if i == j { self.stay } else { self.switch }
    }
}

/// An interacting multiple model filter of one 3D point: per coordinate, `M` kinematic models of order `N - 1`
/// mixed by a Markov chain (see the [module docs](self)). Implements [`PointFilter`].
#[derive(Debug, Clone, PartialEq)]
pub struct Imm<const N: usize, const M: usize> {
    params: ImmParams<N, M>,
    axes: [Axis<N, M>; 3],
    clock: FrameClock,
    models: StepModels<N, M>,
    axis_flags: [Provenance; 3],
    last: PointSample,
}

/// Order 1 (constant velocity) with two models: the common configuration.
pub type ImmCv2 = Imm<2, 2>;

impl<const N: usize, const M: usize> Imm<N, M> {
    /// A filter with no state yet.
    pub fn new(params: ImmParams<N, M>) -> Self {
        Self {
            params,
            axes: [Axis::empty(); 3],
            clock: FrameClock::new(),
            models: StepModels {
                dt: f64::NAN,
                f: SMatrix::zeros(),
                q: [SMatrix::zeros(); M],
                stay: 1.0,
                switch: 0.0,
            },
            axis_flags: [Provenance::Missing; 3],
            last: PointSample::MISSING,
        }
    }

    /// The parameters.
    pub const fn params(&self) -> &ImmParams<N, M> {
        &self.params
    }

    /// The mode probabilities of coordinate `axis` (0 = x, 1 = y, 2 = z), in the order of the models.
    ///
    /// # Panics
    /// If `axis > 2`.
    #[track_caller]
    pub fn mode_probabilities(&self, axis: usize) -> [f64; M] {
        self.axes[axis].mu
    }

    /// The state of model `model` on coordinate `axis` (position first).
    ///
    /// # Panics
    /// If `axis > 2` or `model >= M`.
    #[track_caller]
    pub fn model_state(&self, axis: usize, model: usize) -> &SVector<f64, N> {
        &self.axes[axis].x[model]
    }

    /// The covariance of model `model` on coordinate `axis`.
    ///
    /// # Panics
    /// If `axis > 2` or `model >= M`.
    #[track_caller]
    pub fn model_covariance(&self, axis: usize, model: usize) -> &SMatrix<f64, N, N> {
        &self.axes[axis].p[model]
    }

    /// The flag of each output coordinate of the last step.
    pub const fn axis_flags(&self) -> [Provenance; 3] {
        self.axis_flags
    }

    /// The variance of coordinate `axis`'s combined position estimate (`NaN` without a state): the variance of
    /// the mixture,
    ///
    /// ```text
    /// var = sum_j mu_j (P_j[0][0] + (x_j[0] - x)^2),   x = sum_j mu_j x_j[0]
    /// ```
    ///
    /// # Panics
    /// If `axis > 2`.
    #[track_caller]
    pub fn position_variance(&self, axis: usize) -> f64 {
        let a = &self.axes[axis];
        if !a.live {
            return f64::NAN;
        }
        let x = a.position();
        (0..M)
            .map(|j| a.mu[j] * (a.p[j][(0, 0)] + (a.x[j][0] - x) * (a.x[j][0] - x)))
            .sum()
    }

    /// Moves every model's position on each axis by `delta`, and (order 1 and up) its velocity by
    /// `velocity_gain * delta`, keeping covariances and mode probabilities, so the combined position moves by
    /// `delta`: the feedback of a constraint applied to the output, as [`super::Kalman::shift_position`].
    /// Coordinates without a state, and non-finite components, are left alone.
    pub fn shift_position(&mut self, delta: [f64; 3], velocity_gain: f64) {
        for (axis, d) in self.axes.iter_mut().zip(delta) {
            let dv = velocity_gain * d;
            if !(axis.live && d.is_finite()) {
                continue;
            }
            for x in &mut axis.x {
                x[0] += d;
                if N > 1 && dv.is_finite() {
                    x[1] += dv;
                }
            }
        }
    }

    /// The combined (moment-matched) state and covariance of coordinate `axis`, `None` without a state:
    ///
    /// ```text
    /// x = sum_j mu_j x_j,   P = sum_j mu_j (P_j + (x_j - x)(x_j - x)')
    /// ```
    pub(crate) fn combined(&self, axis: usize) -> Option<(SVector<f64, N>, SMatrix<f64, N, N>)> {
        let a = &self.axes[axis];
        if !a.live {
            return None;
        }
        let mut x = SVector::<f64, N>::zeros();
        for (xj, mu) in a.x.iter().zip(&a.mu) {
            x += xj * *mu;
        }
        let mut p = SMatrix::<f64, N, N>::zeros();
        for ((xj, pj), mu) in a.x.iter().zip(&a.p).zip(&a.mu) {
            let d = xj - x;
            p += (pj + d * d.transpose()) * *mu;
        }
        Some((x, p))
    }

    /// The transition of the last step (prepared for its `dt`).
    pub(crate) const fn last_transition(&self) -> &SMatrix<f64, N, N> {
        &self.models.f
    }

    /// The combined prediction covariance of the last step from a combined estimate `p` with mode
    /// probabilities `mu`: mixing regroups the mixture, so with a transition shared by the models it is
    ///
    /// ```text
    /// P_pred = F P F' + sum_j c_j Q_j,   c_j = sum_i pi_ij mu_i
    /// ```
    pub(crate) fn predicted_covariance(&self, p: &SMatrix<f64, N, N>, mu: &[f64; M]) -> SMatrix<f64, N, N> {
        let m = &self.models;
        let mut pp = m.f * p * m.f.transpose();
        for j in 0..M {
            let cj: f64 = (0..M).map(|i| m.pi(i, j) * mu[i]).sum();
            pp += m.q[j] * cj;
        }
        (pp + pp.transpose()) * 0.5
    }

    fn prepare(&mut self, dt: f64) {
        if dt.to_bits() == self.models.dt.to_bits() {
            return;
        }
        let m = &mut self.models;
        m.dt = dt;
        m.f = WienerProcess::<N> { q: 1.0 }.transition(dt);
        for (qm, &q) in m.q.iter_mut().zip(&self.params.q) {
            *qm = WienerProcess::<N> { q }.process_noise(dt);
        }
        m.stay = libm::exp(-dt / self.params.mode_time_s);
        m.switch = (1.0 - m.stay) / (M - 1) as f64;
    }

    /// One coordinate's step (`advanced`: the clock moved on, the models are prepared for its `dt`); returns
    /// its output and flag.
    fn step_axis(&mut self, a: usize, advanced: bool, z: Option<f64>, r: f64) -> (f64, Provenance) {
        let params = self.params;
        let axis = &mut self.axes[a];
        if !(advanced && axis.live) {
            // No state to predict from.
            let Some(z) = z else {
                axis.gap.missing(params.gap);
                return (f64::NAN, Provenance::Missing);
            };
            axis.gap.measured();
            axis.init(z, &params.initial_variance);
            return (z, Provenance::Measured);
        }
        let c = axis.mix_predict(&self.models);
        let Some(z) = z else {
            if axis.gap.missing(params.gap) {
                axis.mu = c;
                return (axis.position(), Provenance::Predicted);
            }
            axis.live = false;
            return (f64::NAN, Provenance::Missing);
        };
        axis.gap.measured();
        let mut nu = [0.0; M];
        let mut s = [0.0; M];
        let mut best = 0;
        for j in 0..M {
            nu[j] = z - axis.x[j][0];
            s[j] = axis.p[j][(0, 0)] + r;
            if nu[j] * nu[j] / s[j] < nu[best] * nu[best] / s[best] {
                best = j;
            }
        }
        let d2_best = nu[best] * nu[best] / s[best];
        if d2_best > params.gate {
            let consistent = axis.lock.continues(nu[best], s[best], params.gate);
            if consistent && axis.lock.run() >= params.max_rejections {
                // A persistent offset: start again at the measurement.
                axis.init(z, &params.initial_variance);
                return (z, Provenance::Measured);
            }
            axis.lock.record(nu[best], s[best], consistent);
            axis.mu = c;
            return (axis.position(), Provenance::Rejected);
        }
        axis.lock.clear();
        if let Some((eps, r_out)) = params.outliers {
            let mut w = [0.0; M];
            for j in 0..M {
                let p = axis.p[j];
                let s_out = p[(0, 0)] + r_out;
                let inlier = (1.0 - eps) / libm::sqrt(s[j]) * libm::exp(-0.5 * nu[j] * nu[j] / s[j]);
                let outlier = eps / libm::sqrt(s_out) * libm::exp(-0.5 * nu[j] * nu[j] / s_out);
                let likelihood = inlier + outlier;
                let beta = if likelihood > 0.0 {
                    inlier / likelihood
                } else {
                    0.0
                };
                let (x_in, p_in) = joseph_update(&axis.x[j], &p, nu[j], r, s[j]);
                let (x_out, p_out) = joseph_update(&axis.x[j], &p, nu[j], r_out, s_out);
                let dx = x_in - x_out;
                let p_new = p_in * beta + p_out * (1.0 - beta) + dx * dx.transpose() * (beta * (1.0 - beta));
                axis.x[j] = x_in * beta + x_out * (1.0 - beta);
                axis.p[j] = (p_new + p_new.transpose()) * 0.5;
                w[j] = c[j] * likelihood;
            }
            axis.mu = normalised(w, c);
            return (axis.position(), Provenance::Filtered);
        }
        // Joseph-form update of each model.
        for j in 0..M {
            let (x, p) = joseph_update(&axis.x[j], &axis.p[j], nu[j], r, s[j]);
            axis.x[j] = x;
            axis.p[j] = (p + p.transpose()) * 0.5;
        }
        // Likelihoods relative to the best model's, L_j / L_best = sqrt(S_best / S_j) exp(-(d2_j - d2_best) / 2),
        // which neither overflows nor underflows for the best model (so the total is positive).
        let mut w = [0.0; M];
        for j in 0..M {
            w[j] = if j == best {
                c[j]
            } else {
                let d2 = nu[j] * nu[j] / s[j];
                c[j] * libm::sqrt(s[best] / s[j]) * libm::exp(-0.5 * (d2 - d2_best))
            };
        }
        axis.mu = normalised(w, c);
        (axis.position(), Provenance::Filtered)
    }
}

impl<const N: usize, const M: usize> PointFilter for Imm<N, M> {
    fn step(&mut self, t_ns: i64, xyz: [f64; 3], confidence: f64) -> PointSample {
        let dt = match self.clock.tick(t_ns) {
            Tick::Stale => return self.last,
            Tick::Advance { dt } => Some(dt),
            Tick::First => None,
        };
        if let Some(dt) = dt {
            self.prepare(dt);
        }
        let conf_ok = confidence.is_finite() && confidence > 0.0;
        let r = self.params.r / confidence;
        let mut flag = Provenance::Measured;
        let mut out = [f64::NAN; 3];
        for a in 0..3 {
            let z = Some(xyz[a]).filter(|z| conf_ok && z.is_finite());
            let (v, f) = self.step_axis(a, dt.is_some(), z, r);
            out[a] = v;
            self.axis_flags[a] = f;
            if distrust(f) > distrust(flag) {
                flag = f;
            }
        }
        self.last = PointSample { xyz: out, flag };
        self.last
    }

    fn reset(&mut self) {
        // The clock forgets its last timestamp but keeps the stale counter (the trait's contract).
        self.clock.reset();
        self.axes = [Axis::empty(); 3];
        self.axis_flags = [Provenance::Missing; 3];
        self.last = PointSample::MISSING;
    }

    fn stale_timestamps(&self) -> u64 {
        self.clock.stale()
    }
}
