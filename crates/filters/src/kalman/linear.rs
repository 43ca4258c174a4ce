//! The linear Kalman engine: parameters, one filter per 3D point, and its [`PointFilter`] implementation.

use nalgebra::{SMatrix, SVector};

use super::adaptive::{AdaptiveNoise, NoiseEstimate};
use super::models::{ObservationModel, PositionObservation, TransitionModel, WienerProcess};
use super::robust::{AxisLockOut, RobustParams};
use crate::{FrameClock, GapPolicy, GapState, ParamError, PointFilter, PointSample, Provenance, Tick};

/// Validated parameters of a [`Kalman`] filter: the two models, the initial uncertainty, the gap policy and the
/// optional robust update.
///
/// The three axes of a point use the same models (isotropic noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanParams<const N: usize, T = WienerProcess<N>, O = PositionObservation> {
    transition: T,
    observation: O,
    initial_variance: SVector<f64, N>,
    gap: GapPolicy,
    robust: Option<RobustParams>,
    partial: bool,
    pass_through: bool,
    adaptive: Option<AdaptiveNoise>,
}

impl<const N: usize> KalmanParams<N> {
    /// The continuous white-noise model of order `N - 1` with spectral density `q` (units^2 / s^(2N-1)),
    /// measured with variance `r` (units^2) per coordinate.
    ///
    /// Initialisation (see [`Kalman`]): the first measurement sets the position, higher derivatives start at
    /// zero, and the initial covariance is diagonal: the position variance `r` and, for the `k`-th derivative,
    /// the variance of its finite-difference estimate from samples `T_ref = 10 ms` apart (a deliberately vague
    /// prior: human joints move at up to a few m/s),
    ///
    /// ```text
    /// P0 = diag(r, 2 r / T_ref^2, 6 r / T_ref^4, ...),     P0[k][k] = binom(2k, k) r / T_ref^(2k)
    /// ```
    ///
    /// ([`KalmanParams::from_noise`] uses its sample period as `T_ref`; replace it with
    /// [`KalmanParams::with_initial_variance`]). Gap policy [`GapPolicy::DEFAULT`], no robust update.
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if `q` or `r` is not finite and positive.
    pub fn new(q: f64, r: f64) -> Result<Self, ParamError> {
        let q = ParamError::check_positive("process_noise_density", q)?;
        let r = ParamError::check_positive("measurement_variance", r)?;
        Ok(Self {
            transition: WienerProcess { q },
            observation: PositionObservation { r },
            initial_variance: difference_variance(r, 0.01),
            gap: GapPolicy::DEFAULT,
            robust: None,
            partial: true,
            pass_through: false,
            adaptive: None,
        })
    }

    /// Picks the process noise from physical quantities: the measurement noise standard deviation
    /// (length units) and the bandwidth of the motion to keep (Hz, the filter's -3 dB frequency), at the nominal
    /// sample rate (Hz).
    ///
    /// Derivation: for the `N`-fold integrator driven by white noise of density `q` and measured continuously
    /// with noise density `R_c`, the steady-state Kalman-Bucy filter (Kalman & Bucy 1961) has its closed-loop
    /// poles on the `N`-th order Butterworth pattern of radius `w_n = (q / R_c)^(1/(2N))` (spectral
    /// factorisation of `1 + q / (R_c w^(2N))`; Brown & Hwang, *Introduction to Random Signals and Applied
    /// Kalman Filtering*, 4th ed., 2012, chapter 8). With the Butterworth polynomial `B_N` (`w_n = 1`) the
    /// measurement-to-position response is `H(s) = (B_N(s) - s^N) / B_N(s)` (the steady-state gains are the
    /// coefficients of `B_N`), so
    ///
    /// ```text
    /// |H(j x)|^2 = |B_N(j x) - (j x)^N|^2 / (1 + x^(2N)),    x = w / w_n
    /// -3 dB at x = kappa_N:  kappa_1 = 1,  kappa_2 = sqrt(2 + sqrt 5) = 2.058,  kappa_3 = 2.831
    /// ```
    ///
    /// (`kappa_N` is found once by bisection). Samples of variance `r` every `T = 1 / rate` seconds carry the
    /// noise density `R_c = r T`, hence
    ///
    /// ```text
    /// r = measurement_std^2,   w_n = 2 pi f_c / kappa_N,   q = r T w_n^(2N),   T = 1 / sample_rate_hz
    /// ```
    ///
    /// The discrete filter's -3 dB frequency matches `f_c` while `f_c` is well below the Nyquist rate (the
    /// response of orders 1 and 2 peaks above 1 below `f_c`: these models track ramps without lag).
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] for a non-positive or non-finite argument, [`ParamError::OutOfRange`] when the
    /// bandwidth is not below the Nyquist frequency.
    pub fn from_noise(
        measurement_std: f64,
        motion_bandwidth_hz: f64,
        sample_rate_hz: f64,
    ) -> Result<Self, ParamError> {
        let s = ParamError::check_positive("measurement_std", measurement_std)?;
        let fs = ParamError::check_positive("sample_rate_hz", sample_rate_hz)?;
        let fc = ParamError::check_positive("motion_bandwidth_hz", motion_bandwidth_hz)?;
        ParamError::check_range("motion_bandwidth_hz", fc, 0.0, 0.5 * fs)?;
        let r = s * s;
        let wn = 2.0 * core::f64::consts::PI * fc / butterworth_tracker_kappa(N);
        let mut q = r / fs;
        for _ in 0..2 * N {
            q *= wn;
        }
        Ok(Self {
            initial_variance: difference_variance(r, 1.0 / fs),
            ..Self::new(q, r)?
        })
    }

    /// The process noise spectral density `q`.
    pub const fn q(&self) -> f64 {
        self.transition.q
    }

    /// The measurement variance `r` per coordinate.
    pub const fn r(&self) -> f64 {
        self.observation.r
    }

    /// The same parameters with another `q` and `r` (the initial variances are scaled by the change of `r`).
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if `q` or `r` is not finite and positive.
    pub fn with_noise(self, q: f64, r: f64) -> Result<Self, ParamError> {
        let q = ParamError::check_positive("process_noise_density", q)?;
        let r = ParamError::check_positive("measurement_variance", r)?;
        let initial_variance = self.initial_variance * (r / self.observation.r);
        Ok(Self {
            transition: WienerProcess { q },
            observation: PositionObservation { r },
            initial_variance,
            ..self
        })
    }
}

impl<const N: usize, T: TransitionModel<N>, O: ObservationModel<N>> KalmanParams<N, T, O> {
    /// Parameters for custom models. The initial covariance is `diag(initial_variance)`.
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if an initial variance or the measurement noise is not finite and positive.
    pub fn with_models(
        transition: T,
        observation: O,
        initial_variance: [f64; N],
    ) -> Result<Self, ParamError> {
        ParamError::check_positive("measurement_variance", observation.measurement_noise())?;
        for v in initial_variance {
            ParamError::check_positive("initial_variance", v)?;
        }
        Ok(Self {
            transition,
            observation,
            initial_variance: SVector::from(initial_variance),
            gap: GapPolicy::DEFAULT,
            robust: None,
            partial: true,
            pass_through: false,
            adaptive: None,
        })
    }

    /// Replaces the initial covariance by `diag(initial_variance)` (position first).
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if a variance is not finite and positive.
    pub fn with_initial_variance(self, initial_variance: [f64; N]) -> Result<Self, ParamError> {
        for v in initial_variance {
            ParamError::check_positive("initial_variance", v)?;
        }
        Ok(Self {
            initial_variance: SVector::from(initial_variance),
            ..self
        })
    }

    /// Replaces the gap policy.
    #[must_use]
    pub fn with_gap(self, gap: GapPolicy) -> Self {
        Self { gap, ..self }
    }

    /// Enables the robust update (gate, Huber, lock-out guard; see [`super::robust`]).
    #[must_use]
    pub fn with_robust(self, robust: RobustParams) -> Self {
        Self {
            robust: Some(robust),
            ..self
        }
    }

    /// Disables the robust update.
    #[must_use]
    pub fn without_robust(self) -> Self {
        Self { robust: None, ..self }
    }

    /// Whether a point with some coordinates missing updates with the measured ones (`true`, the default:
    /// the measurement matrix restricted to the observed rows) or counts as missing as a whole (`false`).
    #[must_use]
    pub fn with_partial_measurements(self, partial: bool) -> Self {
        Self { partial, ..self }
    }

    /// Pass-through output (default off): a coordinate that is measured and accepted is output as measured,
    /// bit for bit, flagged [`Provenance::Measured`]; the filter still updates its state with it and outputs its
    /// prediction only where a coordinate is missing or rejected. This is gap filling (completion) rather than
    /// smoothing: use it for clean data with holes, not for jittery data.
    #[must_use]
    pub fn with_pass_through(self, pass_through: bool) -> Self {
        Self { pass_through, ..self }
    }

    /// Adapts the measurement noise online, per coordinate, from the innovations (see [`super::adaptive`]):
    /// the configured `R` is the starting value (and the centre of the default bounds); the process noise
    /// stays as configured, so the filter's bandwidth follows the learned noise (noisier data, more smoothing),
    /// or scales with it ([`AdaptiveNoise::with_scaled_process_noise`]), so the gain stays as configured.
    #[must_use]
    pub fn with_adaptive_noise(self, adaptive: AdaptiveNoise) -> Self {
        Self {
            adaptive: Some(adaptive),
            ..self
        }
    }

    /// The adaptive measurement noise, if enabled.
    pub const fn adaptive_noise(&self) -> Option<&AdaptiveNoise> {
        self.adaptive.as_ref()
    }

    /// Whether partial measurements are used (see [`KalmanParams::with_partial_measurements`]).
    pub const fn partial_measurements(&self) -> bool {
        self.partial
    }

    /// Whether measured coordinates are passed through (see [`KalmanParams::with_pass_through`]).
    pub const fn pass_through(&self) -> bool {
        self.pass_through
    }

    /// The transition model.
    pub const fn transition(&self) -> &T {
        &self.transition
    }

    /// The observation model.
    pub const fn observation(&self) -> &O {
        &self.observation
    }

    /// The diagonal of the initial covariance.
    pub const fn initial_variance(&self) -> &SVector<f64, N> {
        &self.initial_variance
    }

    /// The gap policy.
    pub const fn gap(&self) -> GapPolicy {
        self.gap
    }

    /// The robust update, if enabled.
    pub const fn robust(&self) -> Option<&RobustParams> {
        self.robust.as_ref()
    }
}

/// `binom(2k, k) r / t^(2k)` for `k = 0..N`: the variance of the `k`-th finite difference of samples of variance
/// `r`, `t` apart (see [`KalmanParams::new`]).
fn difference_variance<const N: usize>(r: f64, t: f64) -> SVector<f64, N> {
    let mut v = SVector::zeros();
    let mut binom = 1.0;
    let mut scale = r;
    for k in 0..N {
        v[k] = binom * scale;
        // binom(2k+2, k+1) = binom(2k, k) (2k+1)(2k+2) / (k+1)^2
        let kf = k as f64;
        binom *= (2.0 * kf + 1.0) * (2.0 * kf + 2.0) / ((kf + 1.0) * (kf + 1.0));
        scale /= t * t;
    }
    v
}

/// `|H(j x)|^2` of the steady-state tracker of order `n` (see [`KalmanParams::from_noise`]).
fn tracker_gain_sq(n: usize, x: f64) -> f64 {
    // Butterworth coefficients a_k (a_0 = a_n = 1): a_k = a_(k-1) cos((k-1) g) / sin(k g), g = pi / (2n).
    let g = core::f64::consts::PI / (2.0 * n as f64);
    let (mut a, mut num_re, mut num_im) = (1.0, 0.0, 0.0);
    // (j x)^k = x^k j^k; accumulate sum_(k<n) a_k (j x)^k.
    let mut xk = 1.0;
    for k in 0..n {
        if k > 0 {
            a *= libm::cos((k - 1) as f64 * g) / libm::sin(k as f64 * g);
        }
        match k % 4 {
            0 => num_re += a * xk,
            1 => num_im += a * xk,
            2 => num_re -= a * xk,
            _ => num_im -= a * xk,
        }
        xk *= x;
    }
    // xk = x^n now.
    (num_re * num_re + num_im * num_im) / (1.0 + xk * xk)
}

/// The -3 dB frequency of the order-`n` steady-state tracker in units of its pole radius, by bisection.
///
/// Bisection to the end: once `lo` and `hi` are adjacent floats the midpoint rounds to one of them and no
/// further step changes either (about 60 steps from `[0.5, 64]`), so the loop stops there.
fn butterworth_tracker_kappa(n: usize) -> f64 {
    let (mut lo, mut hi) = (0.5, 64.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if tracker_gain_sq(n, mid) > 0.5 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// What one [`Kalman`] step did (used by the smoothers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Outcome {
    /// Timestamp did not advance: nothing changed.
    Stale,
    /// No state (nothing measured yet, or a gap longer than `max_gap`): output missing.
    Empty,
    /// State (re-)initialised from this measurement; no link to the previous state.
    Init,
    /// Predicted over a missing sample (within `max_gap`).
    Predicted,
    /// Predicted, then updated with the measurement.
    Updated,
    /// Predicted; the measurement was rejected by the gate.
    Rejected,
}

impl Outcome {
    /// Whether this step predicted from the previous step's state (so a smoother may link the two).
    pub(crate) const fn linked(self) -> bool {
        matches!(self, Self::Predicted | Self::Updated | Self::Rejected)
    }

    /// Whether this step used a measurement.
    pub(crate) const fn measured(self) -> bool {
        matches!(self, Self::Init | Self::Updated)
    }
}

/// A linear Kalman filter of one 3D point, with state of `N` components per axis (position and `N - 1`
/// derivatives for the default [`WienerProcess`] model).
///
/// **Per-axis decoupling.** x, y and z share the models and the (isotropic) noise, so the `3N x 3N` covariance
/// is block diagonal with one `N x N` block per axis. The blocks stay *identical* while the three coordinates
/// are always updated together; the filter then computes one covariance and one gain per point (exactly the
/// joint filter, at a third of the cost). A coordinate that is missing or rejected alone (partial
/// measurements, per-coordinate gating) makes the blocks differ; from then on each axis keeps its own block,
/// until the next initialisation.
///
/// **Step** (Joseph form, as filterpy's `KalmanFilter` and `adskalman-rs`), for each axis `a`:
///
/// ```text
/// predict:  x_a = F(dt) x_a,   P_a = F P_a F' + Q(dt)
/// update:   S_a = H P_a H' + R / c,   K_a = P_a H' / S_a,   x_a = x_a + K_a (z_a - H x_a)
///           P_a = (I - K_a H) P_a (I - K_a H)' + K_a (R / c) K_a',   P_a = (P_a + P_a') / 2
/// ```
///
/// with `c` the sample's confidence; the update runs on the measured (and accepted) coordinates only, which
/// is the update with the measurement matrix restricted to the observed rows. A confidence that is not finite
/// and positive, or (with [`KalmanParams::with_partial_measurements`]`(false)`) any `NaN` coordinate, makes
/// the point missing: predict only, flagged [`Provenance::Predicted`], up to the [`GapPolicy`]'s `max_gap`;
/// beyond it the output is `NaN` flagged [`Provenance::Missing`] and the next complete measurement
/// re-initialises. A single coordinate missing for more than `max_gap` frames while the others are measured is
/// held: its derivatives are set to zero (no extrapolation) and it stays flagged predicted.
///
/// **Initialisation.** The first complete measurement (and the first after a long gap or a lock-out
/// re-initialisation) sets the position, zero higher derivatives and `P = diag(initial_variance)` (the
/// configured one also with adaptive noise: scaling it with the learned noise was measured slightly worse);
/// its output is the measurement, flagged [`Provenance::Measured`]. Later updates are flagged
/// [`Provenance::Filtered`] (or [`Provenance::Measured`] with pass-through).
///
/// **Flags.** [`Kalman::axis_flags`] gives one flag per coordinate; the point's flag
/// ([`PointSample::flag`]) is the least trustworthy of them (rejected, then predicted, then filtered, then
/// measured).
///
/// `step` never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kalman<const N: usize, T = WienerProcess<N>, O = PositionObservation> {
    params: KalmanParams<N, T, O>,
    h: SMatrix<f64, 1, N>,
    r: f64,
    // The adaptive estimate of the three measurement variances, if enabled.
    noise: Option<NoiseEstimate>,
    x: [SVector<f64, N>; 3],
    p: [SMatrix<f64, N, N>; 3],
    // The three covariance blocks are equal (then only the first is computed).
    shared: bool,
    initialised: bool,
    clock: FrameClock,
    gap: GapState,
    // Consecutive frames each coordinate was missing while the point was measured.
    axis_gap: [u32; 3],
    rejections: u32,
    // Innovation and its variance of the last rejected point (consistency check of the lock-out guard).
    rejected_nu: [f64; 3],
    rejected_s: f64,
    // Per-coordinate lock-out guard, per axis.
    axis_lock: [AxisLockOut; 3],
    last: PointSample,
    axis_flags: [Provenance; 3],
    // Transition and noise of the last distinct dt (a fixed frame rate computes them once).
    cached_dt: f64,
    f: SMatrix<f64, N, N>,
    q: SMatrix<f64, N, N>,
    // Predicted covariance of the last linked step, per axis (input of the smoothers).
    p_pred: [SMatrix<f64, N, N>; 3],
    // Sum of ln S_a over the measured coordinates, the squared Mahalanobis distance d^2 over them, and their
    // count, of the last measurement that reached the update (input of the likelihood in `tune`).
    innovation: ([f64; 3], [bool; 3], f64),
}

/// Rank of a flag for the point's summary flag: higher is less trustworthy.
pub(crate) const fn distrust(flag: Provenance) -> u8 {
    match flag {
        Provenance::Measured => 0,
        Provenance::Filtered => 1,
        Provenance::Filled => 2,
        Provenance::Predicted => 3,
        Provenance::Rejected => 4,
        Provenance::Missing => 5,
    }
}

impl<const N: usize, T: TransitionModel<N>, O: ObservationModel<N>> Kalman<N, T, O> {
    /// A filter with no state yet.
    pub fn new(params: KalmanParams<N, T, O>) -> Self {
        Self {
            h: params.observation.observation(),
            r: params.observation.measurement_noise(),
            noise: params
                .adaptive
                .map(|a| NoiseEstimate::new(a, params.observation.measurement_noise())),
            params,
            x: [SVector::zeros(); 3],
            p: [SMatrix::zeros(); 3],
            shared: true,
            initialised: false,
            clock: FrameClock::new(),
            gap: GapState::new(),
            axis_gap: [0; 3],
            rejections: 0,
            rejected_nu: [0.0; 3],
            rejected_s: 0.0,
            axis_lock: [AxisLockOut::default(); 3],
            last: PointSample::MISSING,
            axis_flags: [Provenance::Missing; 3],
            cached_dt: f64::NAN,
            f: SMatrix::zeros(),
            q: SMatrix::zeros(),
            p_pred: [SMatrix::zeros(); 3],
            innovation: ([f64::NAN; 3], [false; 3], f64::NAN),
        }
    }

    /// The parameters.
    pub const fn params(&self) -> &KalmanParams<N, T, O> {
        &self.params
    }

    /// Whether the filter holds a state (it has been initialised and not lost in a long gap).
    pub const fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// The state of axis `axis` (0 = x, 1 = y, 2 = z): position first.
    ///
    /// # Panics
    /// If `axis > 2`.
    #[track_caller]
    pub fn state(&self, axis: usize) -> &SVector<f64, N> {
        &self.x[axis]
    }

    /// The three axis states.
    pub const fn states(&self) -> &[SVector<f64, N>; 3] {
        &self.x
    }

    /// The covariance of the x axis' state; the same for all three axes while they are updated together (see
    /// [`Kalman::axis_covariances`]).
    pub const fn covariance(&self) -> &SMatrix<f64, N, N> {
        &self.p[0]
    }

    /// The covariance of each axis' state.
    pub const fn axis_covariances(&self) -> &[SMatrix<f64, N, N>; 3] {
        &self.p
    }

    /// The flag of each output coordinate of the last step.
    pub const fn axis_flags(&self) -> [Provenance; 3] {
        self.axis_flags
    }

    /// The last transition `F` used by a predict.
    pub(crate) const fn last_transition(&self) -> &SMatrix<f64, N, N> {
        &self.f
    }

    /// The predicted covariances `F P_a F' + Q` of the last predict.
    pub(crate) const fn last_predicted_covariances(&self) -> &[SMatrix<f64, N, N>; 3] {
        &self.p_pred
    }

    /// `(S, measured, d^2)` of the last predicted-and-measured step: the innovation variance of each axis at
    /// the sample's confidence, which coordinates were measured, and their squared Mahalanobis distance.
    pub(crate) const fn last_innovation(&self) -> ([f64; 3], [bool; 3], f64) {
        self.innovation
    }

    /// Overwrites the position component (the first) of each axis' state, keeping the covariances: the
    /// feedback of a constraint applied to the output (see [`super::KalmanDe`]). No effect without a state or
    /// for a non-finite coordinate.
    pub fn set_position(&mut self, xyz: [f64; 3]) {
        if !self.initialised {
            return;
        }
        for (x, v) in self.x.iter_mut().zip(xyz) {
            if v.is_finite() {
                x[0] = v;
            }
        }
    }

    /// Moves the position component of each axis' state by `delta`, and (order 1 and up) the velocity
    /// component by `velocity_gain * delta`, keeping the covariances: estimate projection with feedback
    /// (Simon & Chia 2002; Simon 2010, section 2.3), where `delta` is the constrained position minus the
    /// filtered one. `velocity_gain = 0` leaves the velocity (as [`Kalman::set_position`]); `1 / dt` makes the
    /// velocity agree with the corrected displacement over the last step:
    ///
    /// ```text
    /// x_a[0] += delta_a
    /// x_a[1] += velocity_gain * delta_a      (N >= 2)
    /// ```
    ///
    /// No effect without a state; a non-finite component of `delta` (or of its velocity change) is skipped.
    pub fn shift_position(&mut self, delta: [f64; 3], velocity_gain: f64) {
        if !self.initialised {
            return;
        }
        for (x, d) in self.x.iter_mut().zip(delta) {
            if !d.is_finite() {
                continue;
            }
            x[0] += d;
            let dv = velocity_gain * d;
            if N >= 2 && dv.is_finite() {
                x[1] += dv;
            }
        }
    }

    /// The measurement variance of each coordinate at confidence 1 in use for the next step: the adaptive
    /// estimate (see [`KalmanParams::with_adaptive_noise`]), or the configured `R` for all three.
    pub fn measurement_variances(&self) -> [f64; 3] {
        self.noise.as_ref().map_or([self.r; 3], NoiseEstimate::variances)
    }

    /// The last output.
    pub const fn last_output(&self) -> PointSample {
        self.last
    }

    /// Consecutive, mutually consistent rejected points so far (robust update only; see [`super::robust`]).
    pub const fn consecutive_rejections(&self) -> u32 {
        self.rejections
    }

    fn position(&self) -> [f64; 3] {
        [
            (self.h * self.x[0])[0],
            (self.h * self.x[1])[0],
            (self.h * self.x[2])[0],
        ]
    }

    fn init(&mut self, z: [f64; 3]) {
        // Position from the measurement; with a general H, the state component it reads is the first one.
        for (x, z) in self.x.iter_mut().zip(z) {
            *x = SVector::zeros();
            x[0] = z;
        }
        self.p = [SMatrix::from_diagonal(&self.params.initial_variance); 3];
        self.shared = true;
        self.initialised = true;
        self.rejections = 0;
        self.axis_lock.iter_mut().for_each(AxisLockOut::clear);
        self.axis_gap = [0; 3];
    }

    fn emit_init(&mut self, z: [f64; 3]) -> Outcome {
        self.init(z);
        self.axis_flags = [Provenance::Measured; 3];
        self.last = PointSample {
            xyz: z,
            flag: Provenance::Measured,
        };
        Outcome::Init
    }

    fn emit_missing(&mut self) -> Outcome {
        self.axis_flags = [Provenance::Missing; 3];
        self.last = PointSample::MISSING;
        Outcome::Empty
    }

    fn predict(&mut self, dt: f64) {
        // Bitwise equality: a fixed frame period reuses F and Q.
        if dt.to_bits() != self.cached_dt.to_bits() {
            self.f = self.params.transition.transition(dt);
            self.q = self.params.transition.process_noise(dt);
            self.cached_dt = dt;
        }
        for x in &mut self.x {
            *x = self.f * *x;
        }
        let scales = self.noise.as_ref().and_then(|n| n.process_noise_scales(self.r));
        if let Some(k) = scales
            && (k[0].to_bits() != k[1].to_bits() || k[0].to_bits() != k[2].to_bits())
        {
            // The axes' process noises differ: so will their covariances (they are equal until now).
            self.shared = false;
        }
        let blocks = if self.shared { 1 } else { 3 };
        for a in 0..blocks {
            let q = match scales {
                Some(k) => self.q * k[a],
                None => self.q,
            };
            let p = self.f * self.p[a] * self.f.transpose() + q;
            self.p[a] = (p + p.transpose()) * 0.5;
        }
        if self.shared {
            self.p = [self.p[0]; 3];
        }
        self.p_pred = self.p;
    }

    /// Joseph-form update of covariance block `a` with measurement variance `r`; returns the gain.
    fn update_block(&mut self, a: usize, r: f64) -> SVector<f64, N> {
        let ph = self.p[a] * self.h.transpose();
        let s = (self.h * ph)[0] + r;
        let k = ph / s;
        let ikh = SMatrix::<f64, N, N>::identity() - k * self.h;
        let p = ikh * self.p[a] * ikh.transpose() + k * k.transpose() * r;
        self.p[a] = (p + p.transpose()) * 0.5;
        k
    }

    /// One step; returns what happened. `self.last` holds the output.
    #[expect(
        clippy::too_many_lines,
        reason = "one measurement update: gates, lock-out guards, update and flags share their locals"
    )]
    pub(crate) fn advance(&mut self, t_ns: i64, z: [f64; 3], confidence: f64) -> Outcome {
        let tick = self.clock.tick(t_ns);
        if tick == Tick::Stale {
            return Outcome::Stale;
        }
        let conf_ok = confidence.is_finite() && confidence > 0.0;
        let seen = [
            conf_ok && z[0].is_finite(),
            conf_ok && z[1].is_finite(),
            conf_ok && z[2].is_finite(),
        ];
        let complete = seen[0] && seen[1] && seen[2];
        let measured = if self.params.partial {
            seen[0] || seen[1] || seen[2]
        } else {
            complete
        };
        let dt = match tick {
            Tick::Advance { dt } if self.initialised => dt,
            _ => {
                // No state to predict from.
                if complete {
                    self.gap.measured();
                    return self.emit_init(z);
                }
                self.gap.missing(self.params.gap);
                return self.emit_missing();
            }
        };
        self.predict(dt);
        if !measured {
            if self.gap.missing(self.params.gap) {
                self.axis_flags = [Provenance::Predicted; 3];
                self.last = PointSample {
                    xyz: self.position(),
                    flag: Provenance::Predicted,
                };
                return Outcome::Predicted;
            }
            self.initialised = false;
            return self.emit_missing();
        }
        self.gap.measured();
        let r = self.measurement_variances().map(|v| v / confidence);
        let pred = self.position();
        let mut nu = [0.0; 3];
        let hph = (self.h * self.p[0] * self.h.transpose())[0];
        let mut s = [hph + r[0], hph + r[1], hph + r[2]];
        if !self.shared {
            for ((s, p), r) in s.iter_mut().zip(&self.p).zip(r).skip(1) {
                *s = (self.h * p * self.h.transpose())[0] + r;
            }
        }
        let (mut d2, mut m) = (0.0, 0u32);
        for a in 0..3 {
            if seen[a] {
                nu[a] = z[a] - pred[a];
                d2 += nu[a] * nu[a] / s[a];
                m += 1;
            }
        }
        self.innovation = (s, seen, d2);
        let mut use_axis = seen;
        let mut rejected = [false; 3];
        let mut r_eff = r;
        if let Some(robust) = self.params.robust {
            let point_gate = robust.gate_threshold_dof(m as usize);
            // Per-coordinate mode: a point that fails its gate is blamed on the coordinates that fail theirs.
            let mut blamed = [false; 3];
            if robust.is_per_coordinate() && d2 > point_gate {
                let gate = robust.gate_threshold_dof(1);
                for a in 0..3 {
                    blamed[a] = seen[a] && nu[a] * nu[a] / s[a] > gate;
                }
            }
            if blamed.iter().any(|&b| b) {
                let gate = robust.gate_threshold_dof(1);
                for a in 0..3 {
                    if !blamed[a] {
                        if seen[a] {
                            self.axis_lock[a].clear();
                        }
                        continue;
                    }
                    let consistent = self.axis_lock[a].continues(nu[a], s[a], gate);
                    if consistent && complete && self.axis_lock[a].run() >= robust.max_rejections() {
                        // A persistent offset on this axis: re-initialise, as the point gate does.
                        return self.emit_init(z);
                    }
                    self.axis_lock[a].record(nu[a], s[a], consistent);
                    use_axis[a] = false;
                    rejected[a] = true;
                }
                self.rejections = 0;
            } else if d2 > point_gate {
                // A run of rejections counts only while consecutive innovations agree (a persistent offset).
                let s_now = s[0].max(s[1]).max(s[2]);
                let consistent = self.rejections > 0 && {
                    let mut dn2 = 0.0;
                    for a in 0..3 {
                        if seen[a] {
                            let dn = nu[a] - self.rejected_nu[a];
                            dn2 += dn * dn;
                        }
                    }
                    dn2 / (s_now + self.rejected_s) <= point_gate
                };
                if consistent && complete && self.rejections >= robust.max_rejections() {
                    return self.emit_init(z);
                }
                self.rejections = if consistent { self.rejections + 1 } else { 1 };
                self.rejected_nu = nu;
                self.rejected_s = s_now;
                use_axis = [false; 3];
                rejected = seen;
            } else {
                self.rejections = 0;
                self.axis_lock.iter_mut().for_each(AxisLockOut::clear);
                if let Some(k) = robust.huber_threshold()
                    && !robust.is_per_coordinate()
                {
                    let d = libm::sqrt(d2);
                    if d > k {
                        r_eff = r.map(|r| r * d / k);
                    }
                }
            }
            // Per-coordinate mode: each kept coordinate gets the Huber weight of its own distance.
            if robust.is_per_coordinate()
                && let Some(k) = robust.huber_threshold()
            {
                for a in 0..3 {
                    if use_axis[a] {
                        let d = libm::fabs(nu[a]) / libm::sqrt(s[a]);
                        if d > k {
                            r_eff[a] = r[a] * d / k;
                        }
                    }
                }
            }
        }
        if let Some(noise) = &mut self.noise {
            for a in 0..3 {
                if seen[a] {
                    noise.observe(a, nu[a], s[a], confidence, use_axis[a]);
                }
            }
        }
        // Update: once for all three axes while their covariances agree, else per axis.
        let all_alike = use_axis[0]
            && use_axis[1]
            && use_axis[2]
            && r_eff[0].to_bits() == r_eff[1].to_bits()
            && r_eff[0].to_bits() == r_eff[2].to_bits();
        if self.shared && all_alike {
            let k = self.update_block(0, r_eff[0]);
            for (x, nu) in self.x.iter_mut().zip(nu) {
                *x += k * nu;
            }
            self.p = [self.p[0]; 3];
        } else if use_axis.iter().any(|&u| u) {
            self.shared = false;
            for a in 0..3 {
                if use_axis[a] {
                    let k = self.update_block(a, r_eff[a]);
                    self.x[a] += k * nu[a];
                }
            }
        }
        let mut xyz = self.position();
        let mut flag = Provenance::Measured;
        for a in 0..3 {
            self.axis_flags[a] = if use_axis[a] {
                self.axis_gap[a] = 0;
                if self.params.pass_through {
                    xyz[a] = z[a];
                    Provenance::Measured
                } else {
                    Provenance::Filtered
                }
            } else if rejected[a] {
                self.axis_gap[a] = 0;
                xyz[a] = pred[a];
                Provenance::Rejected
            } else {
                self.axis_gap[a] = self.axis_gap[a].saturating_add(1);
                if self.axis_gap[a] > self.params.gap.max_gap {
                    // Hold a coordinate missing for too long: no extrapolation.
                    for d in 1..N {
                        self.x[a][d] = 0.0;
                    }
                }
                Provenance::Predicted
            };
            if distrust(self.axis_flags[a]) > distrust(flag) {
                flag = self.axis_flags[a];
            }
        }
        self.last = PointSample { xyz, flag };
        if use_axis.iter().any(|&u| u) {
            Outcome::Updated
        } else {
            Outcome::Rejected
        }
    }
}

impl<const N: usize, T: TransitionModel<N>, O: ObservationModel<N>> PointFilter for Kalman<N, T, O> {
    fn step(&mut self, t_ns: i64, xyz: [f64; 3], confidence: f64) -> PointSample {
        self.advance(t_ns, xyz, confidence);
        self.last
    }

    fn reset(&mut self) {
        // The clock forgets its last timestamp but keeps the stale counter (the trait's contract).
        self.clock.reset();
        self.x = [SVector::zeros(); 3];
        self.p = [SMatrix::zeros(); 3];
        self.shared = true;
        self.initialised = false;
        self.gap = GapState::new();
        self.axis_gap = [0; 3];
        self.rejections = 0;
        self.axis_lock.iter_mut().for_each(AxisLockOut::clear);
        self.last = PointSample::MISSING;
        self.axis_flags = [Provenance::Missing; 3];
        if let Some(noise) = &mut self.noise {
            noise.reset();
        }
    }

    fn stale_timestamps(&self) -> u64 {
        self.clock.stale()
    }
}
