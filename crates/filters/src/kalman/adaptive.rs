//! Online adaptive measurement noise: an innovation-based estimate of `R` per coordinate, with forgetting.
//!
//! [`AdaptiveNoise`] configures it; [`super::KalmanParams::with_adaptive_noise`] turns it on. Each coordinate
//! `a` of each point keeps its own estimate `R_a` (variance at confidence 1); the filter uses it from the next
//! step on. The estimate is innovation covariance matching with a forgetting factor: Sage & Husa 1969
//! ("Adaptive filtering with unknown prior statistics", Joint Automatic Control Conference), in the
//! exponentially weighted form of Akhlaghi, Zhou & Huang 2017 ("Adaptive adjustment of noise covariance in
//! Kalman filter for dynamic state estimation", IEEE PES General Meeting). The innovation `nu = z - H x-` of a
//! consistent filter has variance `S = H P- H' + r` (`r = R_a / c`, `c` the sample's confidence), so
//!
//! ```text
//! e_a = c (nu_a^2 - H P-_a H')                                   E[e_a] = R_a
//! R_a <- clamp(R_a + d_n (e_a - R_a), R_min, R_max),    d_n = max(1 - alpha, 1 / (n + 1 + n_0))
//! ```
//!
//! for the `n`-th fed sample. The growing-memory start `d_n` is Sage & Husa's: the configured `R` counts as
//! `n_0` = `warmup` earlier samples, so the first samples cannot swing the estimate, and once `n + 1 + n_0`
//! reaches `1 / (1 - alpha)` the estimate forgets with factor `alpha` (Akhlaghi et al.'s
//! `R_k = alpha R_(k-1) + (1 - alpha) (...)`). The innovation form is used rather than Akhlaghi et al.'s
//! post-update residual `eps eps' + H P H'`: the residual statistic equals `R_a + (r / S)^2 (e_a - R_a)`, so it
//! carries almost no information while `r << H P- H'`, which is exactly the state of a filter whose `R` is far
//! too small (it follows every sample), and the estimate would stay stuck there. The statistic is taken before
//! any Huber down-weighting (which changes the gain, not what the sample says about the noise). A single
//! `e_a` may be negative; it is clipped at `-R_a` (`e_a = max(-R_a, ...)`), so the estimate falls by at most a
//! factor `1 - 2 d_n` per sample: a large `P` (after the start or a gap) makes `e_a` very negative, and
//! unclipped a few such samples could drive the estimate to its floor at once. The clipping never acts while
//! `c H P- H' <= R_a` (then `e_a >= -c H P- H' >= -R_a`), which is the steady state of every filter that
//! smooths at all, so it does not bias the estimate there.
//!
//! **Outliers.** A coordinate feeds the estimate only when the filter used it (a coordinate rejected by the
//! chi-square gate of [`super::RobustParams`] does not) and it passes the estimator's own gate
//! `nu_a^2 / S_a <= chi2_1(0.9999) = 15.1` (with or without a robust filter). Missing coordinates (`NaN`, zero
//! confidence) and predicted frames leave it unchanged. **Lock-out guard**: an `R` far too small makes every
//! sample fail a gate, which would freeze it; so after [`AdaptiveNoise::ESCAPE_RUN`] consecutive measured but
//! excluded samples of a coordinate, each further one feeds `min(e_a, 15.1 R_a)`, which lets `R` grow by at most
//! a factor `1 + 14.1 d_n` per sample (random outliers almost never come eight in a row). A filter with a gate
//! needs no such help: the samples it accepts once its prediction variance has grown measure `R` as well.
//!
//! **Process noise.** By default the process noise stays as configured, so the filter's gain (its bandwidth)
//! follows the learned noise. With [`AdaptiveNoise::with_scaled_process_noise`] each axis' process noise is
//! scaled with its learned noise, `Q_a = Q R_a / R`: the gain, and the bandwidth chosen with
//! [`super::KalmanParams::from_noise`], stay as configured, and the learned noise sets the scale of the
//! covariances, hence of the gate, the Huber weights and the lock-out guard. The estimate then settles where the
//! filter's innovation variance matches the observed one (`E[nu^2] = S`), which is the right scale for a gate
//! even when the motion model is only approximate. The state covariance follows the new scale through the
//! filter's own recursion (rescaling `P` at once with every new estimate was tried and measured worse on data
//! with gaps: a burst of large innovations after a gap then inflates `P` and `R` together).
//!
//! **Bounds.** `R_min <= R_a <= R_max` (default `r / 10^4` and `10^4 r` around the configured `r`, a factor
//! 100 either way in standard deviation), so the estimate can neither collapse to 0 nor blow up.
//!
//! Nothing allocates: the state is three numbers and two counters per coordinate.

use super::robust::chi2_quantile;
use crate::ParamError;

/// Configuration of the adaptive measurement noise (see the module docs). Built once (validated), then copied
/// into each filter's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveNoise {
    forgetting: f64,
    warmup: u32,
    bounds: Option<(f64, f64)>,
    gate: f64,
    scaled_process_noise: bool,
}

impl AdaptiveNoise {
    /// Default forgetting factor `alpha`: an effective memory of `1 / (1 - alpha) = 200` samples.
    pub const DEFAULT_FORGETTING: f64 = 0.995;
    /// Default weight of the configured `R`, in samples (`n_0`).
    pub const DEFAULT_WARMUP: u32 = 20;
    /// Probability of the estimator's own 1-dof gate on `nu_a^2 / S_a`.
    pub const GATE_PROBABILITY: f64 = 0.9999;
    /// Consecutive excluded samples of a coordinate after which the lock-out guard feeds clipped samples.
    pub const ESCAPE_RUN: u32 = 8;
    /// Default ratio of the bounds to the configured variance (`R_max = 10^4 r`, `R_min = r / 10^4`).
    pub const DEFAULT_BOUND_RATIO: f64 = 1.0e4;

    /// Forgetting factor `alpha` in `[0.5, 1)` and warm-up weight `n_0` (samples) of the configured `R`;
    /// default bounds (see the module docs).
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] if `forgetting` is not in `[0.5, 1 - 1e-9]`.
    pub fn new(forgetting: f64, warmup: u32) -> Result<Self, ParamError> {
        let forgetting = ParamError::check_range("forgetting", forgetting, 0.5, 1.0 - 1e-9)?;
        Ok(Self {
            forgetting,
            warmup,
            bounds: None,
            gate: chi2_quantile(1, Self::GATE_PROBABILITY),
            scaled_process_noise: false,
        })
    }

    /// Whether each axis' process noise scales with its learned measurement noise, `Q_a = Q R_a / R`, keeping
    /// the filter's gain (default `false`: `Q` stays as configured; see the module docs).
    #[must_use]
    pub const fn with_scaled_process_noise(self, scaled: bool) -> Self {
        Self {
            scaled_process_noise: scaled,
            ..self
        }
    }

    /// Whether the process noise scales with the learned measurement noise.
    pub const fn scaled_process_noise(&self) -> bool {
        self.scaled_process_noise
    }

    /// Replaces the bounds of the estimate: measurement variances (squared length units, confidence 1).
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if a bound is not finite and positive, [`ParamError::OutOfRange`] if
    /// `max_variance` is not above `min_variance`.
    pub fn with_bounds(self, min_variance: f64, max_variance: f64) -> Result<Self, ParamError> {
        let lo = ParamError::check_positive("min_variance", min_variance)?;
        let hi = ParamError::check_positive("max_variance", max_variance)?;
        ParamError::check_range("max_variance", hi, lo * (1.0 + 1e-12), f64::MAX)?;
        Ok(Self {
            bounds: Some((lo, hi)),
            ..self
        })
    }

    /// The forgetting factor `alpha`.
    pub const fn forgetting(&self) -> f64 {
        self.forgetting
    }

    /// The warm-up weight `n_0` of the configured `R`, in samples.
    pub const fn warmup(&self) -> u32 {
        self.warmup
    }

    /// The bounds `(R_min, R_max)` for a configured variance `r`.
    pub fn bounds(&self, r: f64) -> (f64, f64) {
        self.bounds
            .unwrap_or((r / Self::DEFAULT_BOUND_RATIO, r * Self::DEFAULT_BOUND_RATIO))
    }
}

impl Default for AdaptiveNoise {
    fn default() -> Self {
        Self {
            forgetting: Self::DEFAULT_FORGETTING,
            warmup: Self::DEFAULT_WARMUP,
            bounds: None,
            gate: chi2_quantile(1, Self::GATE_PROBABILITY),
            scaled_process_noise: false,
        }
    }
}

/// The running estimate of one point's three measurement variances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NoiseEstimate {
    params: AdaptiveNoise,
    initial: f64,
    min: f64,
    max: f64,
    r: [f64; 3],
    fed: [u32; 3],
    excluded: [u32; 3],
}

impl NoiseEstimate {
    /// The estimate starting at the configured variance `r` (clamped into the bounds).
    pub(crate) fn new(params: AdaptiveNoise, r: f64) -> Self {
        let (min, max) = params.bounds(r);
        let initial = r.clamp(min, max);
        Self {
            params,
            initial,
            min,
            max,
            r: [initial; 3],
            fed: [0; 3],
            excluded: [0; 3],
        }
    }

    /// The current variances at confidence 1.
    pub(crate) const fn variances(&self) -> [f64; 3] {
        self.r
    }

    /// The factors `R_a / R` of the process noise per axis, when it scales with the learned noise.
    pub(crate) fn process_noise_scales(&self, configured: f64) -> Option<[f64; 3]> {
        self.params
            .scaled_process_noise
            .then(|| self.r.map(|r| r / configured))
    }

    /// Back to the configured variance.
    pub(crate) fn reset(&mut self) {
        self.r = [self.initial; 3];
        self.fed = [0; 3];
        self.excluded = [0; 3];
    }

    /// One measured coordinate `a`: innovation `nu`, its variance `s` at the sample's confidence `c` (with the
    /// nominal noise `r = R_a / c`), and whether the filter used it.
    pub(crate) fn observe(&mut self, a: usize, nu: f64, s: f64, c: f64, used: bool) {
        let r = self.r[a] / c;
        let d2 = nu * nu / s;
        // Clipped at -R_a: the estimate falls by at most a factor `1 - 2 d_n` per sample (see the module docs).
        let e = (c * (nu * nu - (s - r))).max(-self.r[a]);
        if !(d2.is_finite() && e.is_finite()) {
            return;
        }
        let fed = if used && d2 <= self.params.gate {
            self.excluded[a] = 0;
            e
        } else {
            self.excluded[a] = self.excluded[a].saturating_add(1);
            if self.excluded[a] < AdaptiveNoise::ESCAPE_RUN {
                return;
            }
            e.min(self.params.gate * self.r[a])
        };
        let n = f64::from(self.fed[a]) + 1.0 + f64::from(self.params.warmup);
        let d = (1.0 - self.params.forgetting).max(1.0 / n);
        self.r[a] = (self.r[a] + d * (fed - self.r[a])).clamp(self.min, self.max);
        self.fed[a] = self.fed[a].saturating_add(1);
    }
}
