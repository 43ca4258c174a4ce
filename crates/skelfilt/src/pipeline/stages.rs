//! The stage kinds a config can name, their parameters, and how each is built for given data.
//!
//! Every parameter struct rejects unknown keys. Conventions shared by all stages:
//!
//! * lengths (radii, noise levels) are in **metres** and are converted to the data's units when the stage is
//!   built; speeds seen by the One Euro and relative-velocity filters are measured in metres per second;
//! * durations (`max_gap`) are frames (`10`) or time (`"0.1 s"`, `"100 ms"`), converted at the data's rate;
//! * `max_gap` of a causal filter: the longest run of missing samples it bridges (holding or extrapolating,
//!   flagged `predicted`); longer runs output `NaN` flagged `missing`. Default 10 frames.

use serde::{Deserialize, Serialize};
use skelfilt_filters::kalman::{
    AdaptiveNoise, DeParams, FixedLag, Imm, ImmFixedLag, ImmParams, Kalman, KalmanDe, KalmanParams,
    RobustParams, imm_smooth, rts_smooth,
};
use skelfilt_filters::{
    ButterworthParams, ButterworthSos, DistanceMode, Ema, EmaParams, GapPolicy, Hampel, HampelParams, Holt,
    HoltParams, Likelihood, OneEuro, OneEuroParams, ParamError, ParticleCv, ParticleParams, Provenance,
    RelativeVelocity, RelativeVelocityParams, Sample, SavitzkyGolay, SavitzkyGolayParams, ScalarFilter, Sma,
    SmaParams, Wma, WmaParams,
};

#[cfg(feature = "lowrank")]
use super::learned::{self, DictionaryConfig, LowDimKalmanConfig};
#[cfg(feature = "lowrank")]
use super::lowrank::{
    self, NnmfConfig, PcaFillConfig, RpcaConfig, SoftImputeConfig, SvtConfig, TruncatedSvdConfig,
};
#[cfg(feature = "lowrank")]
use super::online_ppca::{self, OnlinePpcaConfig};
use super::runtime::{
    Built, CausalStage, OfflineStage, PointStage, ScalarStage, StageCounters, combine, step_points,
};
use super::{BuildContext, FrameSpan, PipelineError, StageSpec};
use crate::Motion;
use crate::ops::bones::{
    BoneError, LengthSource, OnlineRigid, PairConstraint, Projection, RigidPairOptions, constrain_motion,
    constrain_motion_pairs, constrain_motion_rigid,
};
use crate::ops::gapfill::{EdgeFill, FillMethod, GapFillOptions, MaxGap, SplineSupport, fill_gaps};
use crate::ops::gaussian::{GaussianParams, GaussianSmoother, Sigma};
use crate::ops::savgol::{SavgolError, SavgolFilter};
use crate::ops::segments::{FnSegmentFilter, SegmentOptions, filter_segments};
use crate::ops::zero_phase::{filtfilt_sos, sosfiltfilt_padlen};

/// One stage's method and parameters. In TOML the variant is the stage's `kind` (`kind = "hampel"`) and the
/// fields are the stage's other keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageConfig {
    /// Simple moving average (causal).
    Sma(SmaConfig),
    /// Weighted moving average (causal).
    Wma(WmaConfig),
    /// Exponential moving average (causal).
    Ema(EmaConfig),
    /// Holt double exponential smoothing with the Kinect SDK's jitter removal (causal).
    Holt(HoltConfig),
    /// One Euro filter (causal).
    OneEuro(OneEuroConfig),
    /// MediaPipe's relative-velocity filter (causal).
    RelativeVelocity(RelativeVelocityConfig),
    /// Butterworth low-pass: causal, or zero-phase (offline).
    Butterworth(ButterworthConfig),
    /// Savitzky-Golay smoother (causal, evaluated at the newest sample).
    Savgol(SavgolConfig),
    /// Hampel outlier gate (causal).
    Hampel(HampelConfig),
    /// Least-squares Gaussian smoothing (offline).
    Gaussian(GaussianConfig),
    /// Gap filling by interpolation (offline).
    Fill(FillConfig),
    /// Kalman filter of order 0, 1 or 2 per point, optionally robust (causal).
    Kalman(KalmanConfig),
    /// Rauch-Tung-Striebel smoother: the Kalman filter forward, then backward (offline).
    Rts(KalmanConfig),
    /// Fixed-lag RTS smoother: online, each output `lag` frames behind its input.
    FixedLag(FixedLagConfig),
    /// Interacting multiple model filter per coordinate: a calm and an agile Kalman model mixed (causal).
    Imm(ImmConfig),
    /// Projection of every frame onto bone lengths: the motion's bones (offline), rigid pairs found in the data,
    /// or given pairs (online with running-median lengths).
    Bones(BonesConfig),
    /// Bootstrap particle filter per point, constant-velocity model, heavy-tailed likelihood (causal).
    Particle(ParticleConfig),
    /// Kalman filter per point with bone-length correction by differential evolution, Das et al. (offline:
    /// needs the motion's bones).
    KalmanDe(KalmanDeConfig),
    /// Singular value thresholding matrix completion (offline; causal with `window`).
    #[cfg(feature = "lowrank")]
    Svt(SvtConfig),
    /// SoftImpute matrix completion (offline; causal with `window`).
    #[cfg(feature = "lowrank")]
    SoftImpute(SoftImputeConfig),
    /// Robust PCA: low-rank plus sparse outliers (offline; causal with `window`).
    #[cfg(feature = "lowrank")]
    Rpca(RpcaConfig),
    /// Truncated SVD denoising and gap filling (offline; causal with `window`).
    #[cfg(feature = "lowrank")]
    TruncatedSvd(TruncatedSvdConfig),
    /// PCA gap filling from the principal components of the complete frames (offline; causal with `window`).
    #[cfg(feature = "lowrank")]
    PcaFill(PcaFillConfig),
    /// Non-negative matrix factorisation completion (offline; causal with `window`).
    #[cfg(feature = "lowrank")]
    Nnmf(NnmfConfig),
    /// Low-dimensional Kalman filter (causal) or RTS smoother (offline) with a learned model.
    #[cfg(feature = "lowrank")]
    LowdimKalman(LowDimKalmanConfig),
    /// Per-frame sparse coding over a learned K-SVD dictionary (causal).
    #[cfg(feature = "lowrank")]
    Dictionary(DictionaryConfig),
    /// Online probabilistic PCA: each frame's posterior mean under a pose model learned from the frames before
    /// it (causal).
    #[cfg(feature = "lowrank")]
    OnlinePpca(OnlinePpcaConfig),
}

impl StageConfig {
    /// The `kind` names of the low-rank stages (offline, or causal over a window): they need the `lowrank`
    /// feature (on by default).
    pub const LOWRANK_KINDS: &'static [&'static str] =
        &["svt", "soft_impute", "rpca", "truncated_svd", "pca_fill", "nnmf"];

    /// The `kind` names of the stages with a model of the whole frame, learned from training recordings or
    /// online from the frames so far: they need the `lowrank` feature too.
    pub const LEARNED_KINDS: &'static [&'static str] = &["lowdim_kalman", "dictionary", "online_ppca"];

    /// The `kind` names a config may use, in the order of the enum.
    #[cfg(feature = "lowrank")]
    pub const KINDS: &'static [&'static str] = &[
        "sma",
        "wma",
        "ema",
        "holt",
        "one_euro",
        "relative_velocity",
        "butterworth",
        "savgol",
        "hampel",
        "gaussian",
        "fill",
        "kalman",
        "rts",
        "fixed_lag",
        "imm",
        "bones",
        "particle",
        "kalman_de",
        "svt",
        "soft_impute",
        "rpca",
        "truncated_svd",
        "pca_fill",
        "nnmf",
        "lowdim_kalman",
        "dictionary",
        "online_ppca",
    ];

    /// The `kind` names a config may use, in the order of the enum.
    #[cfg(not(feature = "lowrank"))]
    pub const KINDS: &'static [&'static str] = &[
        "sma",
        "wma",
        "ema",
        "holt",
        "one_euro",
        "relative_velocity",
        "butterworth",
        "savgol",
        "hampel",
        "gaussian",
        "fill",
        "kalman",
        "rts",
        "fixed_lag",
        "imm",
        "bones",
        "particle",
        "kalman_de",
    ];

    /// The stage's `kind` name.
    pub const fn kind(&self) -> &'static str {
        match self {
            Self::Sma(_) => "sma",
            Self::Wma(_) => "wma",
            Self::Ema(_) => "ema",
            Self::Holt(_) => "holt",
            Self::OneEuro(_) => "one_euro",
            Self::RelativeVelocity(_) => "relative_velocity",
            Self::Butterworth(_) => "butterworth",
            Self::Savgol(_) => "savgol",
            Self::Hampel(_) => "hampel",
            Self::Gaussian(_) => "gaussian",
            Self::Fill(_) => "fill",
            Self::Kalman(_) => "kalman",
            Self::Rts(_) => "rts",
            Self::FixedLag(_) => "fixed_lag",
            Self::Imm(_) => "imm",
            Self::Bones(_) => "bones",
            Self::Particle(_) => "particle",
            Self::KalmanDe(_) => "kalman_de",
            #[cfg(feature = "lowrank")]
            Self::Svt(_) => "svt",
            #[cfg(feature = "lowrank")]
            Self::SoftImpute(_) => "soft_impute",
            #[cfg(feature = "lowrank")]
            Self::Rpca(_) => "rpca",
            #[cfg(feature = "lowrank")]
            Self::TruncatedSvd(_) => "truncated_svd",
            #[cfg(feature = "lowrank")]
            Self::PcaFill(_) => "pca_fill",
            #[cfg(feature = "lowrank")]
            Self::Nnmf(_) => "nnmf",
            #[cfg(feature = "lowrank")]
            Self::LowdimKalman(_) => "lowdim_kalman",
            #[cfg(feature = "lowrank")]
            Self::Dictionary(_) => "dictionary",
            #[cfg(feature = "lowrank")]
            Self::OnlinePpca(_) => "online_ppca",
        }
    }

    /// `Some(reason)` when the stage needs the whole recording and cannot run online.
    pub const fn offline_reason(&self) -> Option<&'static str> {
        match self {
            Self::Butterworth(ButterworthConfig { zero_phase: true, .. }) => Some(
                "zero-phase filtering runs the filter forward and then backward over the whole recording; \
                 set `zero_phase = false` for the causal filter",
            ),
            Self::Savgol(SavgolConfig { centred: true, .. }) => Some(
                "the centred window needs samples after each output; set `centred = false` for the causal smoother",
            ),
            Self::Bones(c) => c.offline_reason(),
            Self::KalmanDe(_) => Some(
                "bone-length constraints need the recording's bones, which a stream layout does not carry",
            ),
            Self::Gaussian(_) => Some("the Gaussian window is centred: it needs samples after each output"),
            Self::Fill(_) => Some("interpolation needs the measured samples after each gap"),
            Self::Rts(_) => Some(
                "the RTS smoother's backward pass starts at the end of the recording; use `kalman` online",
            ),
            Self::Imm(ImmConfig { offline: true, .. }) => Some(
                "`offline = true` smooths back from the end of the recording; set `lag` (up to 30 frames) for the \
                 online fixed-lag smoother",
            ),
            #[cfg(feature = "lowrank")]
            Self::Svt(_)
            | Self::SoftImpute(_)
            | Self::Rpca(_)
            | Self::TruncatedSvd(_)
            | Self::PcaFill(_)
            | Self::Nnmf(_) => match lowrank::window_keys(self) {
                Some((None, _, _)) => Some(lowrank::OFFLINE_REASON),
                _ => None,
            },
            #[cfg(feature = "lowrank")]
            Self::LowdimKalman(LowDimKalmanConfig { smooth: true, .. }) => Some(learned::SMOOTH_REASON),
            _ => None,
        }
    }

    /// Frames of look-ahead the stage needs online (0 for causal filters, `lag` for `fixed_lag`).
    pub const fn lookahead_frames(&self) -> usize {
        match self {
            Self::FixedLag(c) => c.lag,
            Self::Imm(c) => c.lag,
            #[cfg(feature = "lowrank")]
            Self::Svt(_)
            | Self::SoftImpute(_)
            | Self::Rpca(_)
            | Self::TruncatedSvd(_)
            | Self::PcaFill(_)
            | Self::Nnmf(_) => match lowrank::window_keys(self) {
                Some((Some(_), lag, _)) => lag,
                _ => 0,
            },
            _ => 0,
        }
    }
}

/// The gap policy of a causal stage: `max_gap` resolved at the data's rate, or the default.
pub(super) fn gap_policy(max_gap: Option<FrameSpan>, ctx: &BuildContext<'_>) -> GapPolicy {
    max_gap.map_or(GapPolicy::DEFAULT, |s| GapPolicy::new(s.frames(ctx.rate_hz)))
}

/// Parameters of a simple moving average (`kind = "sma"`): the mean of the last `window` measured samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmaConfig {
    /// Window in frames, 1 to 32 (default 5).
    #[serde(default = "default_window")]
    pub window: usize,
    /// Longest bridged gap (default 10 frames).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

/// Weights of a [`WmaConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WmaWeights {
    /// `W - k` for the sample `k` frames old (the classic WMA).
    #[default]
    Linear,
    /// `min(k + 1, W - k)`: an SMA of an SMA.
    Triangular,
}

/// Parameters of a weighted moving average (`kind = "wma"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmaConfig {
    /// Window in frames, 1 to 32 (default 5).
    #[serde(default = "default_window")]
    pub window: usize,
    /// `"linear"` (default) or `"triangular"`.
    #[serde(default)]
    pub weights: WmaWeights,
    /// Longest bridged gap (default 10 frames).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

const fn default_window() -> usize {
    5
}

/// Parameters of an exponential moving average (`kind = "ema"`): give `alpha` (per frame) or
/// `time_constant_s` (seconds, follows the real time step), not both; default `alpha = 0.5`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmaConfig {
    /// Smoothing factor per frame, `0 < alpha <= 1`.
    #[serde(default)]
    pub alpha: Option<f64>,
    /// Time constant in seconds, `> 0`.
    #[serde(default)]
    pub time_constant_s: Option<f64>,
    /// Longest bridged gap (default 10 frames).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

/// Parameters of the Holt / Kinect filter (`kind = "holt"`); defaults are the Kinect SDK's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoltConfig {
    /// Weight of the forecast against the measurement, `[0, 1]` (0.5).
    pub smoothing: f64,
    /// How fast the trend follows, `[0, 1]` (0.5).
    pub correction: f64,
    /// Frames to predict ahead, `>= 0` (0.5).
    pub prediction: f64,
    /// Moves shorter than this are damped, metres (0.05).
    pub jitter_radius: f64,
    /// The output never strays farther than this from the measurement, metres (0.04).
    pub max_deviation_radius: f64,
    /// Rate the per-frame coefficients were tuned at, Hz (30, the Kinect's).
    pub nominal_rate_hz: f64,
    /// Confidence below which a joint counts as inferred (radii doubled), `[0, 1]` (0.5).
    pub inferred_below: f64,
    /// Longest bridged gap (default 10 frames).
    pub max_gap: Option<FrameSpan>,
}

impl Default for HoltConfig {
    fn default() -> Self {
        let k = HoltParams::kinect();
        Self {
            smoothing: k.smoothing(),
            correction: k.correction(),
            prediction: k.prediction(),
            jitter_radius: k.jitter_radius(),
            max_deviation_radius: k.max_deviation_radius(),
            nominal_rate_hz: k.nominal_rate_hz(),
            inferred_below: k.inferred_below(),
            max_gap: None,
        }
    }
}

/// Parameters of the One Euro filter (`kind = "one_euro"`, Casiez et al. 2012).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OneEuroConfig {
    /// Cutoff at rest, Hz (1.0).
    pub min_cutoff: f64,
    /// Cutoff increase per metre per second of speed (0.0).
    pub beta: f64,
    /// Cutoff of the derivative's low-pass, Hz (1.0).
    pub d_cutoff: f64,
    /// Longest bridged gap (default 10 frames).
    pub max_gap: Option<FrameSpan>,
}

impl Default for OneEuroConfig {
    fn default() -> Self {
        Self {
            min_cutoff: 1.0,
            beta: 0.0,
            d_cutoff: 1.0,
            max_gap: None,
        }
    }
}

/// Distance mode of a [`RelativeVelocityConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityMode {
    /// MediaPipe's default `kLegacyTransition`.
    #[default]
    Legacy,
    /// `kForceCurrentScale`: translation invariant.
    ForceCurrentScale,
}

/// Parameters of MediaPipe's relative-velocity filter (`kind = "relative_velocity"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RelativeVelocityConfig {
    /// Window in steps, 1 to 32 (5).
    pub window: usize,
    /// Seconds per metre: higher reacts faster (10).
    pub velocity_scale: f64,
    /// `"legacy"` (default) or `"force_current_scale"`.
    pub mode: VelocityMode,
    /// Longest bridged gap (default 10 frames).
    pub max_gap: Option<FrameSpan>,
}

impl Default for RelativeVelocityConfig {
    fn default() -> Self {
        Self {
            window: 5,
            velocity_scale: 10.0,
            mode: VelocityMode::Legacy,
            max_gap: None,
        }
    }
}

/// Parameters of a Butterworth low-pass (`kind = "butterworth"`).
///
/// Causal by default (second-order sections at the data's rate). With `zero_phase = true` the filter runs
/// forward and backward over each segment of the recording (offline, `scipy.signal.sosfiltfilt`). `order` is
/// always the design order of the one-way filter (`scipy.signal.butter(order, ..)`): forward-backward squares
/// the magnitude response, so `order = 2, zero_phase = true` is the biomechanics "4th-order zero-lag" filter.
/// A segment of at most `3 (order + 1)` samples (the filter's padding) is too short and is left unfiltered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ButterworthConfig {
    /// Cutoff (-3 dB), Hz, below half the rate.
    pub cutoff_hz: f64,
    /// Order, 1 to 8 (default 2).
    #[serde(default = "ButterworthConfig::default_order")]
    pub order: usize,
    /// Forward-backward (offline, no lag) instead of causal (default `false`).
    #[serde(default)]
    pub zero_phase: bool,
    /// Causal: longest bridged gap (default 10 frames). Zero-phase: gaps up to this long are filled (cubic)
    /// and filtered through; longer ones split the series into segments filtered on their own (default 0).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

impl ButterworthConfig {
    const fn default_order() -> usize {
        2
    }
}

/// Parameters of the Savitzky-Golay smoother (`kind = "savgol"`): a polynomial of degree `polyorder` fitted to
/// `window` frames, evaluated at the newest (causal) or the middle one (`centred = true`, offline).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavgolConfig {
    /// Window in frames, 1 to 64.
    pub window: usize,
    /// Polynomial order, below `window` (default 2).
    #[serde(default = "SavgolConfig::default_polyorder")]
    pub polyorder: usize,
    /// Centre the window on each sample (offline, no lag; `scipy.signal.savgol_filter`) instead of fitting the
    /// last `window` frames (default `false`).
    #[serde(default)]
    pub centred: bool,
    /// Causal: longest bridged gap (default 10 frames). Centred: gaps up to this long are filled (cubic) and
    /// smoothed through; longer ones split the series (default 0).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

impl SavgolConfig {
    const fn default_polyorder() -> usize {
        2
    }
}

/// Parameters of the causal Hampel gate (`kind = "hampel"`).
///
/// A sample farther than `n_sigmas` scaled MADs from the median of the last `window` samples (itself included)
/// is replaced by the median and flagged `rejected`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HampelConfig {
    /// Window in samples, the current one included (3 to 255; default 7).
    #[serde(default = "HampelConfig::default_window")]
    pub window: usize,
    /// Threshold in scaled MADs (default 3).
    #[serde(default = "HampelConfig::default_n_sigmas")]
    pub n_sigmas: f64,
    /// Longest bridged gap (default 10 frames).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

impl HampelConfig {
    const fn default_window() -> usize {
        7
    }
    const fn default_n_sigmas() -> f64 {
        HampelParams::DEFAULT_K
    }
}

/// Parameters of least-squares Gaussian smoothing (`kind = "gaussian"`): give `sigma_frames` or `sigma_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianConfig {
    /// Kernel bandwidth in frames.
    #[serde(default)]
    pub sigma_frames: Option<f64>,
    /// Kernel bandwidth in seconds (weights follow the real timestamps).
    #[serde(default)]
    pub sigma_s: Option<f64>,
    /// Local polynomial degree, 0 to 3 (default 2).
    #[serde(default = "GaussianConfig::default_degree")]
    pub degree: usize,
    /// Window half-width in sigmas (default 3).
    #[serde(default = "GaussianConfig::default_truncate")]
    pub truncate: f64,
    /// Also produce values at missing samples, flagged `filled` (default `false`).
    #[serde(default)]
    pub fill_missing: bool,
}

impl GaussianConfig {
    const fn default_degree() -> usize {
        GaussianParams::DEFAULT_DEGREE
    }
    const fn default_truncate() -> f64 {
        GaussianParams::DEFAULT_TRUNCATE
    }
}

/// Interpolation method of a [`FillConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FillMethodName {
    /// Straight line across the gap.
    Linear,
    /// Cubic spline, not-a-knot ends (SciPy's `CubicSpline`, `interp1d(kind="cubic")`).
    #[default]
    Cubic,
    /// Natural cubic spline (zero end curvature); `"spline"` is accepted too.
    #[serde(alias = "spline")]
    Natural,
    /// Monotone cubic (PCHIP): no overshoot.
    Pchip,
}

/// Edge handling of a [`FillConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FillEdges {
    /// Leave leading and trailing gaps missing (default).
    #[default]
    Leave,
    /// Repeat the nearest measured sample.
    Hold,
    /// Extend the interpolant.
    Extrapolate,
}

/// Parameters of gap filling (`kind = "fill"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FillConfig {
    /// `"linear"`, `"cubic"` (default), `"natural"` (alias `"spline"`), `"pchip"`.
    #[serde(default)]
    pub method: FillMethodName,
    /// Longest gap filled (default 10 frames); longer gaps stay missing and are reported.
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
    /// `"leave"` (default), `"hold"` or `"extrapolate"` for gaps at the start or end.
    #[serde(default)]
    pub edges: FillEdges,
    /// Fit the spline through the nearest `neighbours` samples on each side of a gap instead of all samples.
    #[serde(default)]
    pub neighbours: Option<usize>,
}

/// The Kalman filter keys shared by the `kalman`, `rts`, `fixed_lag` and `kalman_de` stages, flattened into
/// each stage's table (`order = 1`, `measurement_std = 0.05` next to the stage's own keys). The containing
/// config rejects unknown keys by name.
///
/// The process noise is chosen from the measurement noise and the motion bandwidth (the steady-state filter is
/// then an `order + 1` pole Butterworth-like low-pass at `bandwidth_hz`), or given directly as
/// `process_noise` (spectral density in m^2 / s^(2 order + 1)). A `gate_probability` adds a chi-square
/// innovation gate (outliers flagged `rejected`) and a Huber update. `adaptive_noise` learns the measurement
/// noise per coordinate online; `measurement_std` is then its starting value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KalmanKeys {
    /// 0 (position random walk), 1 (constant velocity, default) or 2 (constant acceleration).
    pub order: usize,
    /// Measurement noise standard deviation, metres (0.01).
    pub measurement_std: f64,
    /// Motion bandwidth to keep, Hz (6).
    pub bandwidth_hz: f64,
    /// Process noise spectral density in SI units; replaces `bandwidth_hz` when given.
    pub process_noise: Option<f64>,
    /// Chi-square gate probability in `[0.5, 1)`; no gate when absent.
    pub gate_probability: Option<f64>,
    /// Huber down-weighting with the gate (default `true`).
    pub huber: bool,
    /// Consecutive rejections before the filter re-initialises (5).
    pub max_rejections: u32,
    /// Longest bridged gap (default 10 frames).
    pub max_gap: Option<FrameSpan>,
    /// Gate and down-weight each coordinate on its own (1 degree of freedom) instead of the whole point
    /// (default `false`; needs `gate_probability`).
    pub per_coordinate: bool,
    /// Update with the measured coordinates of a partly missing point (default `true`); `false` treats the
    /// point as missing.
    pub partial: bool,
    /// Learn the measurement noise of each coordinate online (`adaptive_noise = {}` for the defaults); absent:
    /// the noise is `measurement_std` throughout.
    pub adaptive_noise: Option<AdaptiveNoiseConfig>,
}

impl Default for KalmanKeys {
    fn default() -> Self {
        Self {
            order: 1,
            measurement_std: 0.01,
            bandwidth_hz: 6.0,
            process_noise: None,
            gate_probability: None,
            huber: true,
            max_rejections: RobustParams::DEFAULT_MAX_REJECTIONS,
            max_gap: None,
            per_coordinate: false,
            partial: true,
            adaptive_noise: None,
        }
    }
}

/// The `adaptive_noise` table of the Kalman stages (see [`skelfilt_filters::kalman::adaptive`]): an
/// innovation-based estimate of each coordinate's measurement noise with forgetting (Akhlaghi, Zhou & Huang
/// 2017), starting at `measurement_std`. With `bandwidth_hz`, the process noise scales with the learned noise, so
/// the filter keeps its bandwidth and the learned noise sets the scale of the gate, the Huber weights and the
/// covariances; a given `process_noise` stays fixed, and the bandwidth then follows the learned noise (noisier
/// data, more smoothing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveNoiseConfig {
    /// Forgetting factor in `[0.5, 1)`: an effective memory of `1 / (1 - forgetting)` samples (0.995).
    pub forgetting: f64,
    /// Weight of `measurement_std` at the start, in samples (20).
    pub warmup: u32,
    /// Smallest standard deviation the estimate may reach, metres (default `measurement_std / 100`).
    pub min_std: Option<f64>,
    /// Largest standard deviation the estimate may reach, metres (default `100 measurement_std`).
    pub max_std: Option<f64>,
}

impl Default for AdaptiveNoiseConfig {
    fn default() -> Self {
        Self {
            forgetting: AdaptiveNoise::DEFAULT_FORGETTING,
            warmup: AdaptiveNoise::DEFAULT_WARMUP,
            min_std: None,
            max_std: None,
        }
    }
}

/// Parameters of the Kalman filter (`kind = "kalman"`) and the RTS smoother (`kind = "rts"`): the
/// [`KalmanKeys`] plus `pass_through`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanConfig {
    /// The filter (keys `order`, `measurement_std`, ... flattened into this table).
    #[serde(flatten)]
    pub filter: KalmanKeys,
    /// Output measured, accepted coordinates as they are (flagged `measured`) and the filter only where a
    /// coordinate is missing or rejected: gap filling without smoothing (default `false`; `kalman` only).
    pub pass_through: bool,
    /// Rigid-pair constraint fed back into the filters' states after every update (`constrain = {}` for the
    /// defaults; `kalman` only; see [`KalmanConstraintConfig`]).
    pub constrain: Option<KalmanConstraintConfig>,
}

/// How the feedback of a constrained `kalman` stage treats each point's velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackVelocity {
    /// Only the position moves to the constrained one (default).
    #[default]
    Keep,
    /// The velocity moves by the position's correction over the last time step (`delta / dt`).
    Shift,
}

/// How a constrained `kalman` stage splits each pair's correction between its two points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackWeights {
    /// Half to each end (default): the unweighted projection, `W = I`.
    #[default]
    Equal,
    /// In proportion to each point's position variance in its filter (the mean of the three axes' `P[0][0]`):
    /// the minimum-variance projection, `W = P^-1`, with isotropic point covariances, so a point predicted
    /// through a gap or measured at low confidence takes most of the correction.
    Covariance,
}

/// The `constrain` table of a `kalman` stage: estimate projection with feedback (Simon & Chia 2002, "Kalman
/// filtering with state equality constraints", IEEE TAES 38(1); Simon 2010, IET CTA 4(8)). After each
/// frame's update the filtered positions are projected onto rigid-pair lengths, as the online `bones` stage
/// does ([`OnlineRigid`]), and the projected positions are written back into each point's state, so the next
/// prediction starts from the constrained estimate:
///
/// ```text
/// x_hat+ = argmin |x - x_hat|  subject to  |x_i - x_j| = l_ij  for each rigid pair (i, j)
/// ```
///
/// (with `weights = "equal"` an unweighted projection, `W = I`, solved by
/// [`skelfilt_filters::constraints::project_iterative`]; with `weights = "covariance"` the minimum-variance
/// one, `W = P^-1` with each point's covariance taken isotropic,
/// [`skelfilt_filters::constraints::project_iterative_weighted`]); the covariances are kept. The output is the
/// projected positions. Causal, look-ahead 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanConstraintConfig {
    /// `"auto"` (default: rigid pairs found in the filter's output over the first `discover` frames) or
    /// `"given"` (`given_pairs`).
    pub pairs: BonePairs,
    /// With `pairs = "given"`: `[["LKNE", "LANK"], ...]`, point names.
    pub given_pairs: Vec<[String; 2]>,
    /// With `pairs = "auto"`: frames to find the pairs in (default `"1 s"`; found again at 2, 4 and 8 times
    /// that); the output is not constrained before.
    pub discover: FrameSpan,
    /// Rigid-pair threshold: largest relative spread of a pair's distance above the noise floor (0.01).
    pub max_spread: f64,
    /// Rigid pairs kept per point (3).
    pub partners: usize,
    /// Sweeps of the iterative projection (10).
    pub sweeps: usize,
    /// `"keep"` (default) or `"shift"` (see [`FeedbackVelocity`]).
    pub velocity: FeedbackVelocity,
    /// `"unconstrained"` (default) or `"output"` (see [`FeedbackLearn`]).
    pub learn: FeedbackLearn,
    /// Fraction of the projection's correction written back into the states, `[0, 1]` (1: the full
    /// projection; 0: none, the output is then that of a `bones` stage after the filter).
    pub feedback: f64,
    /// `"equal"` (default) or `"covariance"` (see [`FeedbackWeights`]).
    pub weights: FeedbackWeights,
}

/// What the pairs and lengths of a constrained `kalman` stage are learned from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackLearn {
    /// A copy of the filters run without feedback (default): twice the filtering, but a pair that is not
    /// rigid shows it moving and is let go.
    #[default]
    Unconstrained,
    /// The constrained filters' own output (it tends to confirm the lengths it was pulled to).
    Output,
}

impl Default for KalmanConstraintConfig {
    fn default() -> Self {
        let rigid = RigidPairOptions::default();
        Self {
            pairs: BonePairs::Auto,
            given_pairs: Vec::new(),
            discover: FrameSpan::Seconds(1.0),
            max_spread: rigid.max_spread,
            partners: rigid.partners,
            sweeps: 10,
            velocity: FeedbackVelocity::Keep,
            learn: FeedbackLearn::Unconstrained,
            feedback: 1.0,
            weights: FeedbackWeights::Equal,
        }
    }
}

/// Parameters of the fixed-lag smoother (`kind = "fixed_lag"`): the [`KalmanKeys`] plus `lag`.
///
/// Online, the output of each update is the RTS-smoothed estimate of the frame `lag` frames earlier (the first
/// `lag` outputs are missing). Offline, outputs are aligned with their frames; the last `lag` frames are
/// smoothed by stepping `lag` missing frames past the end (bridged within `max_gap`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixedLagConfig {
    /// Frames of look-ahead: one of 1 to 10, 15, 20, 30 (5).
    pub lag: usize,
    /// The filter it smooths (keys flattened into this table).
    #[serde(flatten)]
    pub filter: KalmanKeys,
}

impl Default for FixedLagConfig {
    fn default() -> Self {
        Self {
            lag: 5,
            filter: KalmanKeys::default(),
        }
    }
}

/// Parameters of the Kalman + differential evolution stage (`kind = "kalman_de"`, Das et al.; see
/// [`skelfilt_filters::kalman::KalmanDe`]): the [`KalmanKeys`], then the DE's. Bone lengths are the
/// medians over the recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanDeConfig {
    /// The filter of each joint (keys flattened into this table).
    #[serde(flatten)]
    pub filter: KalmanKeys,
    /// DE population (20).
    pub population: usize,
    /// DE generations per joint and frame (30).
    pub generations: usize,
    /// DE mutation factor `F` (0.5).
    pub mutation: f64,
    /// DE crossover rate `CR` (0.9).
    pub crossover: f64,
    /// Weight of the distance to the filtered position against the squared bone-length errors (0.1).
    pub weight: f64,
    /// Half-width of the initial population around the filtered position, metres (0.05).
    pub radius: f64,
    /// Sweeps over the joints per frame (1).
    pub sweeps: usize,
    /// Seed of the DE's random stream (0).
    pub seed: u64,
}

impl Default for KalmanDeConfig {
    fn default() -> Self {
        Self {
            filter: KalmanKeys::default(),
            population: 20,
            generations: 30,
            mutation: 0.5,
            crossover: 0.9,
            weight: 0.1,
            radius: 0.05,
            sweeps: 1,
            seed: 0,
        }
    }
}

/// Parameters of the interacting multiple model filter (`kind = "imm"`, Blom & Bar-Shalom 1988; see
/// [`skelfilt_filters::kalman::imm`]): per coordinate, one kinematic Kalman model of order `order` per bandwidth in
/// `bandwidths_hz` (each model's process noise chosen as `kalman`'s `bandwidth_hz` does), mixed by a Markov
/// chain whose modes last `mode_time_s` on average. A `gate_probability` rejects a coordinate no model explains
/// (chi-square, 1 degree of freedom; flagged `rejected`), with the lock-out guard after `max_rejections`
/// consistent rejections. The defaults (2 and 10 Hz, 2 s, gate 0.999, 2 rejections) were chosen on the shared
/// recordings under the survey's noise (`skelfilt eval`, method `imm`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImmConfig {
    /// 0 (position random walk), 1 (constant velocity, default) or 2 (constant acceleration), for every model.
    pub order: usize,
    /// Measurement noise standard deviation, metres (0.01).
    pub measurement_std: f64,
    /// One model per motion bandwidth, Hz: two or three of them (`[2, 10]`).
    pub bandwidths_hz: Vec<f64>,
    /// Mean time in one mode, seconds (2).
    pub mode_time_s: f64,
    /// Chi-square gate probability in `[0.5, 1)` per coordinate (0.999); `gate = false` turns the gate off.
    pub gate_probability: f64,
    /// Whether the gate is on (default `true`).
    pub gate: bool,
    /// Consecutive consistent rejections before a coordinate re-initialises (2).
    pub max_rejections: u32,
    /// Longest bridged gap (default 10 frames).
    pub max_gap: Option<FrameSpan>,
    /// Rigid-pair constraint fed back into the models' states after every update, as `kalman`'s
    /// (`constrain = {}` for the defaults; see [`KalmanConstraintConfig`]).
    pub constrain: Option<KalmanConstraintConfig>,
    /// Prior probability that a coordinate's measurement is an outlier, in `[0, 0.5]` (0, off): the measurement
    /// noise becomes a two-component mixture and each model's update is weighted by the posterior probability
    /// that the measurement is an inlier (see [`ImmParams::with_outliers`]).
    pub outlier_probability: f64,
    /// Standard deviation of the outlier component, metres (default 5 `measurement_std`).
    pub outlier_std: Option<f64>,
    /// Frames of look-ahead: 0 (the causal filter, default) or 1 to [`MAX_IMM_LAG`], the fixed-lag smoother
    /// ([`skelfilt_filters::kalman::ImmFixedLag`]): each output is the smoothed estimate of the frame `lag`
    /// frames earlier, as `fixed_lag`'s.
    pub lag: usize,
    /// `true`: the fixed-interval smoother over the whole recording instead of a filter
    /// ([`skelfilt_filters::kalman::imm_smooth`], the RTS pass of the fixed-lag smoother from the recording's
    /// last frame; offline, as `rts` is for `kalman`). Not with `lag` or `constrain` (default `false`).
    pub offline: bool,
}

/// The longest look-ahead of an `imm` stage, frames.
pub const MAX_IMM_LAG: usize = 30;

/// The window of an `imm` stage's fixed-lag smoother: the lag plus the newest step.
const IMM_WINDOW: usize = MAX_IMM_LAG + 1;

impl Default for ImmConfig {
    fn default() -> Self {
        Self {
            order: 1,
            measurement_std: 0.01,
            bandwidths_hz: vec![2.0, 10.0],
            mode_time_s: ImmParams::<2, 2>::DEFAULT_MODE_TIME_S,
            gate_probability: 0.999,
            gate: true,
            max_rejections: ImmParams::<2, 2>::DEFAULT_MAX_REJECTIONS,
            max_gap: None,
            constrain: None,
            outlier_probability: 0.0,
            outlier_std: None,
            lag: 0,
            offline: false,
        }
    }
}

impl ImmConfig {
    /// The default `outlier_std` over `measurement_std`.
    pub const OUTLIER_STD_RATIO: f64 = 5.0;
}

/// The IMM parameters of state size `N` with `M` models for a config, in the data's units.
fn imm_params<const N: usize, const M: usize>(
    c: &ImmConfig,
    ctx: &BuildContext<'_>,
) -> Result<ImmParams<N, M>, ParamError> {
    let mut bandwidths = [0.0; M];
    bandwidths.copy_from_slice(&c.bandwidths_hz);
    let params = ImmParams::<N, M>::from_noise(ctx.length(c.measurement_std), bandwidths, ctx.rate_hz)?
        .with_mode_time(c.mode_time_s)?
        .with_max_rejections(c.max_rejections)
        .with_gap(gap_policy(c.max_gap, ctx));
    // `with_outliers` validates both keys and turns the mixture off at probability 0.
    let outlier_std = c
        .outlier_std
        .unwrap_or(ImmConfig::OUTLIER_STD_RATIO * c.measurement_std);
    let params = params.with_outliers(c.outlier_probability, ctx.length(outlier_std))?;
    if c.gate {
        params.with_gate(c.gate_probability)
    } else {
        Ok(params)
    }
}

/// Builds an `imm` stage of state size `N` with `M` models.
fn imm_stage<const N: usize, const M: usize>(
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
) -> Result<Built, PipelineError> {
    let StageConfig::Imm(c) = &spec.config else {
        unreachable!("an imm stage's config")
    };
    if c.offline && (c.lag > 0 || c.constrain.is_some()) {
        return Err(ctx.stage_error(
            spec.config.kind(),
            "`offline = true` is the smoother over the whole recording: it takes neither `lag` (the online \
             smoother's look-ahead) nor `constrain` (put a `bones` stage after it)",
        ));
    }
    if c.offline {
        return offline_per_point(spec, ctx, |cfg, ctx| {
            let StageConfig::Imm(c) = cfg else {
                unreachable!("per-point configs share the stage's kind")
            };
            let params = imm_params::<N, M>(c, ctx)?;
            Ok(axis_track_op(move |t, xyz, conf| {
                imm_smooth(&params, t, xyz, conf).map(|s| (s.positions, s.axis_flags))
            }))
        });
    }
    if c.lag > 0 && c.constrain.is_some() {
        return Err(ctx.stage_error(
            spec.config.kind(),
            "`constrain` feeds the projection back into a causal filter; with `lag`, put a `bones` stage after the \
             smoother instead (on the shared recordings the feedback made the smoothed output worse)",
        ));
    }
    if c.lag > 0 {
        return point_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Imm(c) = cfg else {
                unreachable!("per-point configs share the stage's kind")
            };
            ImmFixedLag::<N, M, IMM_WINDOW>::new(imm_params::<N, M>(c, ctx)?, c.lag)
        });
    }
    let filters = (0..ctx.names.len())
        .map(shared_per_point(spec, ctx, |cfg| {
            let StageConfig::Imm(c) = cfg else {
                unreachable!("per-point configs share the stage's kind")
            };
            imm_params::<N, M>(c, ctx).map(Imm::new)
        }))
        .collect::<Result<_, _>>()?;
    let imm = AxisStage { filters };
    match &c.constrain {
        Some(c) => Ok(Built::Causal(Box::new(rigid_feedback_stage(imm, c, spec, ctx)?))),
        None => Ok(Built::Causal(Box::new(imm))),
    }
}

/// The offline operation of a `kalman_de` stage of state size `N`.
fn kalman_de_op<const N: usize>(c: &KalmanDeConfig, ctx: &BuildContext<'_>) -> Result<OfflineOp, ParamError> {
    let kalman = kalman_params::<N>(&c.filter, false, ctx)?;
    let de = DeParams::new(
        c.population,
        c.generations,
        c.mutation,
        c.crossover,
        c.weight,
        ctx.length(c.radius),
    )?
    .with_sweeps(c.sweeps)?
    .with_seed(c.seed);
    Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
        let bones = m.bones().to_vec();
        if bones.is_empty() {
            return Err(
                "the motion has no bones: give them (`Motion::set_bones`, a bone list) or drop the stage"
                    .to_owned(),
            );
        }
        let width = 3 * m.points();
        let input = m.positions().to_vec();
        let confidence = m.confidence().map(<[f64]>::to_vec);
        let times = m.timestamps_ns().to_vec();
        // Bone lengths: medians over the Kalman-filtered recording (the raw lengths of jittery data are biased
        // long by the noise).
        let mut filtered = m.clone();
        {
            let mut filters = vec![Kalman::new(kalman); m.points()];
            let pos = filtered.positions_mut();
            for (t, &t_ns) in times.iter().enumerate() {
                for (j, f) in filters.iter_mut().enumerate() {
                    let i = t * width + j * 3;
                    let c = confidence.as_deref().map_or(1.0, |c| c[t * width / 3 + j]);
                    let s = skelfilt_filters::PointFilter::step(
                        f,
                        t_ns,
                        [input[i], input[i + 1], input[i + 2]],
                        c,
                    );
                    pos[i..i + 3].copy_from_slice(&s.xyz);
                }
            }
        }
        let lengths = crate::ops::bones::median_bone_lengths(&filtered, &bones);
        let mut bank = KalmanDe::<N>::new(kalman, m.points(), &bones, &lengths, de);
        let (pos, prov) = m.positions_and_provenance_mut();
        for (t, &t_ns) in times.iter().enumerate() {
            let r = t * width..(t + 1) * width;
            let conf = confidence
                .as_deref()
                .map(|c| &c[t * width / 3..(t + 1) * width / 3]);
            bank.step(t_ns, &input[r.clone()], conf, &mut pos[r.clone()], &mut prov[r]);
        }
        Ok(())
    }))
}

/// The Kalman keys of a `fixed_lag` stage config.
fn fixed_lag_cfg(cfg: &StageConfig) -> &KalmanKeys {
    match cfg {
        StageConfig::FixedLag(c) => &c.filter,
        _ => unreachable!("per-point configs share the stage's kind"),
    }
}

/// A fixed-lag stage of state size `$n`, for the lag `$lag` among the supported ones.
macro_rules! fixed_lag_stage {
    ($spec:expr, $ctx:expr, $n:literal, $lag:expr) => {
        fixed_lag_stage!(@arms $spec, $ctx, $n, $lag, [1 2 3 4 5 6 7 8 9 10 15 20 30])
    };
    (@arms $spec:expr, $ctx:expr, $n:literal, $lag:expr, [$($l:literal)*]) => {
        match $lag {
            $($l => point_stage($spec, $ctx, |cfg, ctx| {
                kalman_params::<$n>(fixed_lag_cfg(cfg), false, ctx).map(FixedLag::<$n, $l>::new)
            }),)*
            other => Err($ctx.param_error(
                "fixed_lag",
                None,
                ParamError::BadInteger {
                    name: "lag",
                    value: other,
                    rule: "fixed-lag smoothing supports lags of 1 to 10, 15, 20 or 30 frames",
                },
            )),
        }
    };
}

/// A scalar filter behind a box, for stages whose filter type depends on a runtime parameter (a window length
/// that is a const generic).
pub(crate) struct DynScalar(Box<dyn ScalarFilter + Send>);

impl ScalarFilter for DynScalar {
    #[inline]
    fn step(&mut self, t_ns: i64, x: f64) -> Sample {
        self.0.step(t_ns, x)
    }
    fn reset(&mut self) {
        self.0.reset();
    }
    fn stale_timestamps(&self) -> u64 {
        self.0.stale_timestamps()
    }
}

/// Largest window of the const-generic moving filters the pipeline instantiates.
pub const MAX_PIPELINE_WINDOW: usize = 32;

/// Monomorphises `$make` for the window `$window` (1 to [`MAX_PIPELINE_WINDOW`]) as `const $W`, boxing it.
macro_rules! windowed {
    ($window:expr, $W:ident => $make:expr) => {
        windowed!(@arms $window, $W, $make,
            [1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32])
    };
    (@arms $window:expr, $W:ident, $make:expr, [$($n:literal)*]) => {
        match $window {
            $($n => {
                const $W: usize = $n;
                Ok(DynScalar(Box::new($make)))
            })*
            other => Err(ParamError::BadInteger {
                name: "window",
                value: other,
                rule: "pipeline windows hold 1 to 32 frames",
            }),
        }
    };
}

/// A scalar stage: `make(config, gap)` per channel.
fn scalar_stage<F: ScalarFilter + Send + 'static>(
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
    make: impl Fn(&StageConfig, &BuildContext<'_>) -> Result<F, ParamError>,
) -> Result<Built, PipelineError> {
    let kind = spec.config.kind();
    let stage = ScalarStage::per_point(ctx.names.len(), |j| {
        let (cfg, point) = ctx.point_config(spec, j);
        make(cfg, ctx).map_err(|e| ctx.param_error(kind, point, e))
    })?;
    Ok(Built::Causal(Box::new(stage)))
}

/// Point `j`'s `make(config)`, with the error naming the stage and the point. The points without a
/// per-point override share the stage's config, so their value is made once and cloned: building a Kalman
/// filter solves for its process noise and gate thresholds, about 6 us per point, which a new daemon stream
/// pays before its first frame.
fn shared_per_point<T: Clone>(
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
    make: impl Fn(&StageConfig) -> Result<T, ParamError>,
) -> impl FnMut(usize) -> Result<T, PipelineError> {
    let kind = spec.config.kind();
    let mut stage_value: Option<T> = None;
    move |j| {
        let (cfg, point) = ctx.point_config(spec, j);
        if point.is_none()
            && let Some(value) = &stage_value
        {
            return Ok(value.clone());
        }
        let value = make(cfg).map_err(|e| ctx.param_error(kind, point, e))?;
        if point.is_none() {
            stage_value = Some(value.clone());
        }
        Ok(value)
    }
}

/// A point stage: `make(config)` per point ([`shared_per_point`]); its output lags by the stage's
/// `lookahead_frames`.
fn point_stage<F: skelfilt_filters::PointFilter + Clone + Send + 'static>(
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
    make: impl Fn(&StageConfig, &BuildContext<'_>) -> Result<F, ParamError>,
) -> Result<Built, PipelineError> {
    let stage = PointStage::per_point(ctx.names.len(), shared_per_point(spec, ctx, |cfg| make(cfg, ctx)))?
        .with_lag(spec.config.lookahead_frames());
    Ok(Built::Causal(Box::new(stage)))
}

/// Where the `bones` stage takes its lengths from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoneLengths {
    /// The median of each bone's length over the whole recording.
    Median,
    /// A causal running median of each bone's length over the last 255 frames.
    RunningMedian,
}

/// How the `bones` stage projects a frame onto the lengths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoneProjection {
    /// Closed form from the root down the tree: exact lengths, the root unchanged.
    Tree,
    /// Symmetric Gauss-Seidel sweeps over all bones (`sweeps`).
    Iterative,
}

/// Which point pairs the `bones` stage holds at fixed distances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BonePairs {
    /// The motion's bones (offline: a stream layout carries none).
    Motion,
    /// Rigid pairs found in the stage's input ([`crate::ops::bones::discover_rigid_pairs`]): over the whole
    /// recording (offline), or over the first `discover` frames (online, output unconstrained until then).
    Auto,
    /// The pairs of point names in `given_pairs`.
    Given,
}

/// Parameters of the bone-length constraint (`kind = "bones"`): every frame projected onto the lengths of the
/// motion's bones (a motion without bones is an error), of rigid pairs found in the data (`pairs = "auto"`),
/// or of given pairs. Moved samples are flagged `filtered`. Online (look-ahead 0) with
/// `lengths = "running_median"` and `pairs = "given"`, or `pairs = "auto"` with `discover`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BonesConfig {
    /// `"motion"` (default), `"auto"` or `"given"`.
    pub pairs: BonePairs,
    /// With `pairs = "given"`: `[["LKNE", "LANK"], ...]`, point names.
    pub given_pairs: Vec<[String; 2]>,
    /// With `pairs = "auto"`: find the pairs in the first frames (`240`, `"2 s"`; found again at 2, 4 and 8
    /// times that from all frames so far) and run online; absent: over the whole recording (offline).
    pub discover: Option<FrameSpan>,
    /// Rigid-pair threshold: largest relative spread of a pair's distance above the noise floor (0.01).
    pub max_spread: f64,
    /// Rigid pairs kept per point: its most rigid partners (3).
    pub partners: usize,
    /// `"median"` (default) or `"running_median"`.
    pub lengths: BoneLengths,
    /// `"tree"` (default for the motion's bones) or `"iterative"` (the only one, and the default, for pairs).
    pub projection: Option<BoneProjection>,
    /// Sweeps of the iterative projection (10).
    pub sweeps: usize,
}

impl Default for BonesConfig {
    fn default() -> Self {
        let rigid = RigidPairOptions::default();
        Self {
            pairs: BonePairs::Motion,
            given_pairs: Vec::new(),
            discover: None,
            max_spread: rigid.max_spread,
            partners: rigid.partners,
            lengths: BoneLengths::Median,
            projection: None,
            sweeps: 10,
        }
    }
}

impl BonesConfig {
    /// `Some(reason)` when the constraint needs the whole recording.
    pub const fn offline_reason(&self) -> Option<&'static str> {
        match (self.pairs, self.lengths) {
            (BonePairs::Motion, _) => Some(
                "bone-length constraints need the recording's bones, which a stream layout does not carry; \
                 use `pairs = \"given\"`, or `pairs = \"auto\"` with `discover`, and `lengths = \"running_median\"`",
            ),
            (_, BoneLengths::Median) => Some(
                "`lengths = \"median\"` is the median over the whole recording; use `\"running_median\"` online",
            ),
            (BonePairs::Auto, _) if self.discover.is_none() => Some(
                "rigid pairs are found over the whole recording; set `discover` to find them in the first frames",
            ),
            _ => None,
        }
    }
}

/// The `bones` stage with pairs, run frame by frame ([`OnlineRigid`]).
struct RigidStage(OnlineRigid);

impl CausalStage for RigidStage {
    fn step(
        &mut self,
        _t_ns: i64,
        input: &[f64],
        _confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        output.copy_from_slice(input);
        for (f, &x) in flags.iter_mut().zip(input) {
            *f = if x.is_nan() {
                Provenance::Missing
            } else {
                Provenance::Measured
            };
        }
        self.0.apply_frame(output, flags);
    }

    fn reset(&mut self) {
        self.0.reset();
    }

    fn stale_timestamps(&self) -> u64 {
        0
    }
}

/// Point indices of `given_pairs` (names of the stage's points); `None` when the list is empty, an
/// [`PipelineError::UnknownPoint`] naming the first name that is not a point.
fn resolve_given_pairs(
    ctx: &BuildContext<'_>,
    kind: &'static str,
    given: &[[String; 2]],
) -> Option<Result<Vec<(usize, usize)>, PipelineError>> {
    if given.is_empty() {
        return None;
    }
    let index = |name: &String| {
        ctx.names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| PipelineError::UnknownPoint {
                stage: ctx.stage,
                kind,
                point: name.clone(),
                known: ctx.names.join(", "),
            })
    };
    Some(given.iter().map(|[a, b]| Ok((index(a)?, index(b)?))).collect())
}

/// Builds a `bones` stage over `given_pairs`.
fn given_pairs_stage(
    c: &BonesConfig,
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
    lengths: &LengthSource,
) -> Result<Built, PipelineError> {
    let kind = spec.config.kind();
    let fail = |message: String| ctx.stage_error(kind, message);
    let (points, sweeps) = (ctx.names.len(), c.sweeps);
    let pairs = resolve_given_pairs(ctx, kind, &c.given_pairs)
        .ok_or_else(|| fail("`pairs = \"given\"` needs `given_pairs`".to_owned()))??;
    if *lengths == LengthSource::OnlineMedian {
        let inner = OnlineRigid::given(points, &pairs, sweeps).map_err(|e| fail(e.to_string()))?;
        return Ok(Built::Causal(Box::new(RigidStage(inner))));
    }
    PairConstraint::new(points, &pairs, sweeps).map_err(|e| fail(e.to_string()))?;
    offline_per_point(spec, ctx, move |_, _| {
        let pairs = pairs.clone();
        Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
            constrain_motion_pairs(m, &pairs, sweeps).map_err(|e| e.to_string())
        }) as OfflineOp)
    })
}

/// Builds a `bones` stage.
fn bones_stage(c: &BonesConfig, spec: &StageSpec, ctx: &BuildContext<'_>) -> Result<Built, PipelineError> {
    let kind = spec.config.kind();
    let fail = |message: String| ctx.stage_error(kind, message);
    if let Some(point) = spec.points.keys().next() {
        return Err(ctx.param_error(
            kind,
            Some(point),
            ParamError::BadInteger {
                name: "points",
                value: spec.points.len(),
                rule: "bone constraints couple all points: per-point overrides are not allowed",
            },
        ));
    }
    let lengths = match c.lengths {
        BoneLengths::Median => LengthSource::RecordingMedian,
        BoneLengths::RunningMedian => LengthSource::OnlineMedian,
    };
    if c.pairs != BonePairs::Given && !c.given_pairs.is_empty() {
        return Err(fail("`given_pairs` needs `pairs = \"given\"`".to_owned()));
    }
    if c.pairs != BonePairs::Auto && c.discover.is_some() {
        return Err(fail("`discover` needs `pairs = \"auto\"`".to_owned()));
    }
    if c.pairs == BonePairs::Motion {
        let projection = match c.projection.unwrap_or(BoneProjection::Tree) {
            BoneProjection::Tree => Projection::Tree,
            BoneProjection::Iterative => Projection::Iterative { sweeps: c.sweeps },
        };
        return offline_per_point(spec, ctx, move |_, _| {
            let lengths = lengths.clone();
            Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
                constrain_motion(m, &lengths, projection).map_err(|e| match e {
                    BoneError::NoBones => {
                        "the motion has no bones: give them (`Motion::set_bones`, a bone list), use \
                         `pairs = \"auto\"`, or drop the stage"
                            .to_owned()
                    }
                    other => other.to_string(),
                })
            }) as OfflineOp)
        });
    }
    if c.projection == Some(BoneProjection::Tree) {
        return Err(fail(
            "`projection = \"tree\"` needs the motion's bone tree; pairs are projected with \"iterative\""
                .to_owned(),
        ));
    }
    let options = RigidPairOptions {
        max_spread: c.max_spread,
        partners: c.partners,
        ..RigidPairOptions::default()
    };
    options.validate().map_err(|e| fail(e.to_string()))?;
    let (points, sweeps) = (ctx.names.len(), c.sweeps);
    if c.pairs == BonePairs::Given {
        return given_pairs_stage(c, spec, ctx, &lengths);
    }
    match c.discover {
        Some(span) => {
            if lengths == LengthSource::RecordingMedian {
                return Err(fail(
                    "`discover` finds pairs online: use `lengths = \"running_median\"` with it".to_owned(),
                ));
            }
            let frames = usize::try_from(span.frames(ctx.rate_hz)).unwrap_or(usize::MAX);
            let inner =
                OnlineRigid::discovering(points, frames, options, sweeps).map_err(|e| fail(e.to_string()))?;
            Ok(Built::Causal(Box::new(RigidStage(inner))))
        }
        None => offline_per_point(spec, ctx, move |_, _| {
            let lengths = lengths.clone();
            Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
                constrain_motion_rigid(m, &options, &lengths, sweeps)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }) as OfflineOp)
        }),
    }
}

/// Parameters of the particle filter (`kind = "particle"`, Gordon, Salmond & Smith 1993): per point, a
/// constant-velocity model with the process noise of `kalman` (`order = 1`) and a Student-t likelihood.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParticleConfig {
    /// Particles per point: 64, 128, 256, 512 or 1024 (default; fewer lose track of fast limbs).
    pub particles: usize,
    /// Measurement noise standard deviation, metres (0.01).
    pub measurement_std: f64,
    /// Motion bandwidth to keep, Hz (6), as `kalman`.
    pub bandwidth_hz: f64,
    /// Process noise spectral density in SI units (m^2 / s^3); replaces `bandwidth_hz` when given.
    pub process_noise: Option<f64>,
    /// Degrees of freedom of the Student-t likelihood (3); absent with `gaussian = true`.
    pub dof: f64,
    /// Gaussian likelihood instead of Student-t (default `false`).
    pub gaussian: bool,
    /// Resample when the effective sample size falls below this fraction of the particles (0.5).
    pub ess_fraction: f64,
    /// Seed of the random stream of the first point; point `j` uses `seed + j` (0).
    pub seed: u64,
    /// Longest bridged gap (default 10 frames).
    pub max_gap: Option<FrameSpan>,
}

impl Default for ParticleConfig {
    fn default() -> Self {
        Self {
            particles: 1024,
            measurement_std: 0.01,
            bandwidth_hz: 6.0,
            process_noise: None,
            dof: 3.0,
            gaussian: false,
            ess_fraction: 0.5,
            seed: 0,
            max_gap: None,
        }
    }
}

/// The particle filter's parameters for point `j`.
fn particle_params(
    c: &ParticleConfig,
    ctx: &BuildContext<'_>,
    j: usize,
) -> Result<ParticleParams, ParamError> {
    let std = ctx.length(c.measurement_std);
    let q = match c.process_noise {
        // Spectral density of a length: m^2 / s^3, so it scales with the square of the unit.
        Some(q) => ctx.length(ctx.length(q)),
        None => KalmanParams::<2>::from_noise(std, c.bandwidth_hz, ctx.rate_hz)?.q(),
    };
    let likelihood = if c.gaussian {
        Likelihood::Gaussian
    } else {
        Likelihood::StudentT { dof: c.dof }
    };
    Ok(ParticleParams::new(q, std * std)?
        .with_likelihood(likelihood)?
        .with_ess_threshold(c.ess_fraction)?
        .with_gap(gap_policy(c.max_gap, ctx))
        .with_seed(c.seed.wrapping_add(j as u64)))
}

/// Builds a particle stage with `P` particles per point.
fn particle_stage<const P: usize>(spec: &StageSpec, ctx: &BuildContext<'_>) -> Result<Built, PipelineError> {
    let kind = spec.config.kind();
    let stage = PointStage::per_point(ctx.names.len(), |j| {
        let (cfg, point) = ctx.point_config(spec, j);
        let StageConfig::Particle(c) = cfg else {
            unreachable!("per-point configs share the stage's kind")
        };
        particle_params(c, ctx, j)
            .map(ParticleCv::<P>::new)
            .map_err(|e| ctx.param_error(kind, point, e))
    })?;
    Ok(Built::Causal(Box::new(stage)))
}

/// Builds a Hampel stage with capacity `N` (at least the largest window of any point).
fn hampel_stage<const N: usize>(spec: &StageSpec, ctx: &BuildContext<'_>) -> Result<Built, PipelineError> {
    scalar_stage(spec, ctx, |cfg, ctx| {
        let StageConfig::Hampel(c) = cfg else {
            unreachable!("per-point configs share the stage's kind")
        };
        HampelParams::new(c.window, c.n_sigmas, gap_policy(c.max_gap, ctx)).and_then(Hampel::<N>::new)
    })
}

/// Kalman parameters of order `N - 1` for a config, in the data's units.
fn kalman_params<const N: usize>(
    c: &KalmanKeys,
    pass_through: bool,
    ctx: &BuildContext<'_>,
) -> Result<KalmanParams<N>, ParamError> {
    let std = ctx.length(c.measurement_std);
    let params = match c.process_noise {
        // Spectral density of a length: m^2 / s^k, so it scales with the square of the unit.
        Some(q) => KalmanParams::<N>::new(ctx.length(ctx.length(q)), std * std)?,
        None => KalmanParams::<N>::from_noise(std, c.bandwidth_hz, ctx.rate_hz)?,
    }
    .with_gap(gap_policy(c.max_gap, ctx))
    .with_partial_measurements(c.partial)
    .with_pass_through(pass_through);
    let params = match &c.adaptive_noise {
        Some(a) => {
            let mut adaptive = AdaptiveNoise::new(a.forgetting, a.warmup)?;
            if a.min_std.is_some() || a.max_std.is_some() {
                let lo = ParamError::check_positive(
                    "min_std",
                    ctx.length(a.min_std.unwrap_or(c.measurement_std / 100.0)),
                )?;
                let hi = ParamError::check_positive(
                    "max_std",
                    ctx.length(a.max_std.unwrap_or(c.measurement_std * 100.0)),
                )?;
                adaptive = adaptive.with_bounds(lo * lo, hi * hi)?;
            }
            // With `bandwidth_hz` the process noise follows the learned noise (the bandwidth stays); a given
            // `process_noise` stays fixed.
            params.with_adaptive_noise(adaptive.with_scaled_process_noise(c.process_noise.is_none()))
        }
        None => params,
    };
    Ok(match c.gate_probability {
        Some(p) => {
            let robust = if c.per_coordinate {
                RobustParams::per_coordinate(p)?
            } else {
                RobustParams::new(p)?
            }
            .with_max_rejections(c.max_rejections);
            params.with_robust(if c.huber { robust } else { robust.without_huber() })
        }
        None => params,
    })
}

/// A point filter with one flag per coordinate whose position the rigid-pair feedback can correct: the filters
/// of the `kalman` and `imm` stages.
trait AxisFilter: skelfilt_filters::PointFilter + Clone + Send + 'static {
    /// The flag of each coordinate of the last step.
    fn axis_flags(&self) -> [Provenance; 3];
    /// The variance of the position estimate, the mean over the three axes.
    fn position_variance(&self) -> f64;
    /// Moves the position by `delta` and the velocity by `velocity_gain * delta`, keeping the covariances.
    fn shift_position(&mut self, delta: [f64; 3], velocity_gain: f64);
}

impl<const N: usize> AxisFilter for Kalman<N> {
    fn axis_flags(&self) -> [Provenance; 3] {
        Kalman::axis_flags(self)
    }
    fn position_variance(&self) -> f64 {
        self.axis_covariances().iter().map(|p| p[(0, 0)]).sum::<f64>() / 3.0
    }
    fn shift_position(&mut self, delta: [f64; 3], velocity_gain: f64) {
        Kalman::shift_position(self, delta, velocity_gain);
    }
}

impl<const N: usize, const M: usize> AxisFilter for Imm<N, M> {
    fn axis_flags(&self) -> [Provenance; 3] {
        Imm::axis_flags(self)
    }
    fn position_variance(&self) -> f64 {
        (0..3).map(|a| self.position_variance(a)).sum::<f64>() / 3.0
    }
    fn shift_position(&mut self, delta: [f64; 3], velocity_gain: f64) {
        Imm::shift_position(self, delta, velocity_gain);
    }
}

/// The `kalman` and `imm` stages: one filter per point, writing one flag per coordinate (a coordinate can be
/// measured while another of the same point is predicted).
struct AxisStage<F> {
    filters: Vec<F>,
}

impl<F: AxisFilter> CausalStage for AxisStage<F> {
    #[inline]
    fn step(
        &mut self,
        t_ns: i64,
        input: &[f64],
        confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        step_points(
            &mut self.filters,
            t_ns,
            input,
            confidence,
            output,
            flags,
            |f, _, point_flags| {
                point_flags.copy_from_slice(&f.axis_flags());
            },
        );
    }

    fn reset(&mut self) {
        self.filters
            .iter_mut()
            .for_each(skelfilt_filters::PointFilter::reset);
    }

    fn stale_timestamps(&self) -> u64 {
        self.filters
            .iter()
            .map(skelfilt_filters::PointFilter::stale_timestamps)
            .sum()
    }
}

/// A `kalman` or `imm` stage with `constrain`: the filters, the online rigid-pair projection of their output, and the
/// feedback of the projection into their states (see [`KalmanConstraintConfig`]). Does not allocate per step.
struct RigidFeedbackStage<F> {
    kalman: AxisStage<F>,
    rigid: OnlineRigid,
    // The same filters without feedback, their output and flags (`learn = "unconstrained"`).
    shadow: Option<(AxisStage<F>, Vec<f64>, Vec<Provenance>)>,
    // The filters' output before the projection.
    before: Vec<f64>,
    // Each point's position variance (`weights = "covariance"`).
    variances: Option<Vec<f64>>,
    shift_velocity: bool,
    feedback: f64,
    last_t_ns: Option<i64>,
}

impl<F: AxisFilter> CausalStage for RigidFeedbackStage<F> {
    fn step(
        &mut self,
        t_ns: i64,
        input: &[f64],
        confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        self.kalman.step(t_ns, input, confidence, output, flags);
        self.before.copy_from_slice(output);
        let reference = match &mut self.shadow {
            Some((shadow, reference, reference_flags)) => {
                shadow.step(t_ns, input, confidence, reference, reference_flags);
                Some(reference.as_slice())
            }
            None => None,
        };
        if let Some(v) = &mut self.variances {
            for (v, f) in v.iter_mut().zip(&self.kalman.filters) {
                *v = f.position_variance();
            }
        }
        self.rigid
            .apply_frame_with(reference, self.variances.as_deref(), output, flags);
        #[expect(clippy::cast_precision_loss, reason = "frame intervals are far below 2^52 ns")]
        let gain = match self.last_t_ns {
            Some(t0) if self.shift_velocity && t_ns > t0 => 1e9 / (t_ns - t0) as f64,
            _ => 0.0,
        };
        self.last_t_ns = Some(t_ns);
        let each = self
            .kalman
            .filters
            .iter_mut()
            .zip(output.chunks_exact(3).zip(self.before.chunks_exact(3)));
        for (f, (after, before)) in each {
            let delta: [f64; 3] = std::array::from_fn(|a| self.feedback * (after[a] - before[a]));
            if delta.iter().any(|d| d.is_finite() && *d != 0.0) {
                f.shift_position(delta, gain);
            }
        }
    }

    fn reset(&mut self) {
        self.kalman.reset();
        if let Some((shadow, _, _)) = &mut self.shadow {
            shadow.reset();
        }
        self.rigid.reset();
        self.last_t_ns = None;
    }

    fn stale_timestamps(&self) -> u64 {
        self.kalman.stale_timestamps()
    }
}

/// Builds the constrained form of a `kalman` or `imm` stage around its filters.
fn rigid_feedback_stage<F: AxisFilter>(
    kalman: AxisStage<F>,
    c: &KalmanConstraintConfig,
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
) -> Result<RigidFeedbackStage<F>, PipelineError> {
    let kind = spec.config.kind();
    let fail = |message: String| ctx.stage_error(kind, message);
    if matches!(&spec.config, StageConfig::Kalman(k) if k.pass_through) {
        return Err(fail(
            "`constrain` feeds the projection back into the filter's state; it cannot go with `pass_through`"
                .to_owned(),
        ));
    }
    if let Some((p, _)) = spec.points.iter().find(|(_, o)| {
        let own = match o {
            StageConfig::Kalman(o) => o.constrain.as_ref(),
            StageConfig::Imm(o) => o.constrain.as_ref(),
            _ => None,
        };
        own != Some(c)
    }) {
        return Err(fail(format!(
            "point `{p}` overrides `constrain`; the constraint couples all points of the stage"
        )));
    }
    if !(0.0..=1.0).contains(&c.feedback) {
        return Err(fail(format!(
            "`constrain.feedback` must be in [0, 1], got {}",
            c.feedback
        )));
    }
    let points = ctx.names.len();
    let rigid = match c.pairs {
        BonePairs::Motion => {
            return Err(fail(
                "`constrain.pairs = \"motion\"` is offline (a stream carries no bones); use \"auto\" or \"given\""
                    .to_owned(),
            ));
        }
        BonePairs::Given => {
            let pairs = resolve_given_pairs(ctx, kind, &c.given_pairs)
                .ok_or_else(|| fail("`constrain.pairs = \"given\"` needs `given_pairs`".to_owned()))??;
            OnlineRigid::given(points, &pairs, c.sweeps).map_err(|e| fail(format!("constrain: {e}")))?
        }
        BonePairs::Auto => {
            if !c.given_pairs.is_empty() {
                return Err(fail(
                    "`constrain.given_pairs` needs `pairs = \"given\"`".to_owned(),
                ));
            }
            let options = RigidPairOptions {
                max_spread: c.max_spread,
                partners: c.partners,
                ..RigidPairOptions::default()
            };
            options.validate().map_err(|e| fail(format!("constrain: {e}")))?;
            let frames = usize::try_from(c.discover.frames(ctx.rate_hz)).unwrap_or(usize::MAX);
            OnlineRigid::discovering(points, frames, options, c.sweeps)
                .map_err(|e| fail(format!("constrain: {e}")))?
        }
    };
    let shadow = (c.learn == FeedbackLearn::Unconstrained).then(|| {
        let copy = AxisStage {
            filters: kalman.filters.clone(),
        };
        (copy, vec![0.0; 3 * points], vec![Provenance::Missing; 3 * points])
    });
    Ok(RigidFeedbackStage {
        kalman,
        rigid,
        shadow,
        before: vec![0.0; 3 * points],
        variances: (c.weights == FeedbackWeights::Covariance).then(|| vec![0.0; points]),
        shift_velocity: c.velocity == FeedbackVelocity::Shift,
        feedback: c.feedback,
        last_t_ns: None,
    })
}

/// A `kalman` stage of state size `N`, per-point parameters from the stage's config; with `constrain`, the
/// rigid-pair feedback stage around it.
fn kalman_stage<const N: usize>(spec: &StageSpec, ctx: &BuildContext<'_>) -> Result<Built, PipelineError> {
    let filters = (0..ctx.names.len())
        .map(shared_per_point(spec, ctx, |cfg| {
            let c = kalman_cfg(cfg);
            kalman_params::<N>(&c.filter, c.pass_through, ctx).map(Kalman::new)
        }))
        .collect::<Result<_, _>>()?;
    let kalman = AxisStage { filters };
    match &kalman_cfg(&spec.config).constrain {
        Some(c) => Ok(Built::Causal(Box::new(rigid_feedback_stage(
            kalman, c, spec, ctx,
        )?))),
        None => Ok(Built::Causal(Box::new(kalman))),
    }
}

/// The Kalman parameters of a `kalman` or `rts` stage config.
fn kalman_cfg(cfg: &StageConfig) -> &KalmanConfig {
    match cfg {
        StageConfig::Kalman(c) | StageConfig::Rts(c) => c,
        _ => unreachable!("per-point configs share the stage's kind"),
    }
}

fn kalman_order_error(order: usize) -> ParamError {
    ParamError::BadInteger {
        name: "order",
        value: order,
        rule: "Kalman order is 0 (position), 1 (constant velocity) or 2 (constant acceleration)",
    }
}

/// Builds the runtime form of one stage.
#[expect(clippy::too_many_lines, reason = "one arm per stage kind, each a few lines")]
pub(crate) fn build_stage(spec: &StageSpec, ctx: &BuildContext<'_>) -> Result<Built, PipelineError> {
    let kind = spec.config.kind();
    match &spec.config {
        StageConfig::Sma(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Sma(c) = cfg else { unreachable!() };
            let gap = gap_policy(c.max_gap, ctx);
            windowed!(c.window, W => Sma::<W>::new(SmaParams::<W>::new(gap)?))
        }),
        StageConfig::Wma(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Wma(c) = cfg else { unreachable!() };
            let gap = gap_policy(c.max_gap, ctx);
            windowed!(c.window, W => Wma::<W>::new(match c.weights {
                WmaWeights::Linear => WmaParams::<W>::linear(gap)?,
                WmaWeights::Triangular => WmaParams::<W>::triangular(gap)?,
            }))
        }),
        StageConfig::Ema(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Ema(c) = cfg else { unreachable!() };
            let gap = gap_policy(c.max_gap, ctx);
            let params = match (c.alpha, c.time_constant_s) {
                (Some(_), Some(_)) => {
                    return Err(ParamError::BadInteger {
                        name: "alpha",
                        value: 2,
                        rule: "give `alpha` or `time_constant_s`, not both",
                    });
                }
                (_, Some(tau)) => EmaParams::from_time_constant(tau, gap)?,
                (alpha, None) => EmaParams::from_alpha(alpha.unwrap_or(0.5), gap)?,
            };
            Ok(Ema::new(params))
        }),
        StageConfig::Holt(_) => point_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Holt(c) = cfg else { unreachable!() };
            let params = HoltParams::new(
                c.smoothing,
                c.correction,
                c.prediction,
                c.jitter_radius,
                c.max_deviation_radius,
            )?
            .with_length_scale(1.0 / ctx.units.metres())?
            .with_nominal_rate(c.nominal_rate_hz)?
            .with_inferred_below(c.inferred_below)?
            .with_gap(gap_policy(c.max_gap, ctx));
            Ok(Holt::new(params))
        }),
        StageConfig::OneEuro(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::OneEuro(c) = cfg else {
                unreachable!()
            };
            let params = OneEuroParams::new(c.min_cutoff, c.beta, c.d_cutoff, gap_policy(c.max_gap, ctx))?
                .with_value_scale(ctx.units.metres())?;
            Ok(OneEuro::new(params))
        }),
        StageConfig::RelativeVelocity(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::RelativeVelocity(c) = cfg else {
                unreachable!()
            };
            let mode = match c.mode {
                VelocityMode::Legacy => DistanceMode::LegacyTransition,
                VelocityMode::ForceCurrentScale => DistanceMode::ForceCurrentScale,
            };
            let params = RelativeVelocityParams::new(c.velocity_scale, mode, gap_policy(c.max_gap, ctx))?
                .with_value_scale(ctx.units.metres())?;
            windowed!(c.window, W => RelativeVelocity::<W>::new(params))
        }),
        StageConfig::Butterworth(b) if b.zero_phase => offline_per_point(spec, ctx, |cfg, ctx| {
            let StageConfig::Butterworth(c) = cfg else {
                unreachable!()
            };
            let sos = ButterworthParams::new(c.order, c.cutoff_hz, ctx.rate_hz)?.coefficients();
            let padlen = sosfiltfilt_padlen(&sos);
            let options = segment_options(c.max_gap, ctx);
            Ok(Box::new(move |m: &mut Motion, counters: &mut StageCounters| {
                let filter = FnSegmentFilter::new(padlen + 1, |x: &[f64], _dt: f64| filtfilt_sos(&sos, x));
                let report = filter_segments(m, &options, &filter).map_err(|e| e.to_string())?;
                counters.short_segments += report.too_short.len();
                Ok(())
            }) as OfflineOp)
        }),
        StageConfig::Butterworth(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Butterworth(c) = cfg else {
                unreachable!()
            };
            let params = ButterworthParams::new(c.order, c.cutoff_hz, ctx.rate_hz)?
                .with_gap_policy(gap_policy(c.max_gap, ctx));
            Ok(ButterworthSos::new(params))
        }),
        StageConfig::Savgol(sg) if sg.centred => offline_per_point(spec, ctx, |cfg, ctx| {
            let StageConfig::Savgol(c) = cfg else {
                unreachable!()
            };
            let filter =
                SavgolFilter::new(c.window, c.polyorder, 0, 1.0 / ctx.rate_hz).map_err(|e| match e {
                    SavgolError::Params(p) => p,
                    _ => ParamError::BadInteger {
                        name: "window",
                        value: c.window,
                        rule: "Savitzky-Golay window must be at least 1 and above polyorder",
                    },
                })?;
            let options = segment_options(c.max_gap, ctx);
            Ok(Box::new(move |m: &mut Motion, counters: &mut StageCounters| {
                let seg = FnSegmentFilter::new(filter.window(), |x: &[f64], _dt: f64| filter.apply(x));
                let report = filter_segments(m, &options, &seg).map_err(|e| e.to_string())?;
                counters.short_segments += report.too_short.len();
                Ok(())
            }) as OfflineOp)
        }),
        StageConfig::Savgol(_) => scalar_stage(spec, ctx, |cfg, ctx| {
            let StageConfig::Savgol(c) = cfg else {
                unreachable!()
            };
            let params = SavitzkyGolayParams::new(c.window, c.polyorder, ctx.rate_hz)?
                .with_gap_policy(gap_policy(c.max_gap, ctx));
            Ok(SavitzkyGolay::new(params))
        }),
        StageConfig::Hampel(_) => {
            let widest = spec
                .points
                .values()
                .chain(core::iter::once(&spec.config))
                .map(|c| match c {
                    StageConfig::Hampel(h) => h.window,
                    _ => 0,
                })
                .max()
                .unwrap_or(0);
            match widest {
                0..=15 => hampel_stage::<15>(spec, ctx),
                16..=63 => hampel_stage::<63>(spec, ctx),
                64..=255 => hampel_stage::<255>(spec, ctx),
                _ => Err(ctx.param_error(
                    kind,
                    None,
                    ParamError::BadInteger {
                        name: "window",
                        value: widest,
                        rule: "the pipeline's Hampel gate holds at most 255 samples",
                    },
                )),
            }
        }
        StageConfig::Kalman(k) => {
            // One order per stage: the state size is a type parameter.
            if let Some((p, _)) = spec
                .points
                .iter()
                .find(|(_, c)| !matches!(c, StageConfig::Kalman(o) if o.filter.order == k.filter.order))
            {
                return Err(ctx.stage_error(
                    kind,
                    format!("point `{p}` overrides `order`; one Kalman stage has one order"),
                ));
            }
            match k.filter.order {
                0 => kalman_stage::<1>(spec, ctx),
                1 => kalman_stage::<2>(spec, ctx),
                2 => kalman_stage::<3>(spec, ctx),
                other => Err(ctx.param_error(kind, None, kalman_order_error(other))),
            }
        }
        StageConfig::FixedLag(f) => {
            // One order and one lag per stage: both are type parameters.
            if let Some((p, _)) = spec
                .points
                .iter()
                .find(|(_, c)| {
                    !matches!(c, StageConfig::FixedLag(o) if o.filter.order == f.filter.order && o.lag == f.lag)
                })
            {
                return Err(ctx.stage_error(
                    kind,
                    format!("point `{p}` overrides `order` or `lag`; one fixed-lag stage has one of each"),
                ));
            }
            match f.filter.order {
                0 => fixed_lag_stage!(spec, ctx, 1, f.lag),
                1 => fixed_lag_stage!(spec, ctx, 2, f.lag),
                2 => fixed_lag_stage!(spec, ctx, 3, f.lag),
                other => Err(ctx.param_error(kind, None, kalman_order_error(other))),
            }
        }
        StageConfig::KalmanDe(_) => offline_per_point(spec, ctx, |cfg, ctx| {
            let StageConfig::KalmanDe(c) = cfg else {
                unreachable!()
            };
            match c.filter.order {
                0 => kalman_de_op::<1>(c, ctx),
                1 => kalman_de_op::<2>(c, ctx),
                2 => kalman_de_op::<3>(c, ctx),
                other => Err(kalman_order_error(other)),
            }
        }),
        StageConfig::Rts(c) if c.constrain.is_some() => Err(ctx.stage_error(
            kind,
            "`constrain` is a `kalman` option; offline, follow the smoother with a `bones` stage",
        )),
        StageConfig::Rts(c) if c.pass_through => Err(ctx.stage_error(
            kind,
            "`pass_through` is a `kalman` option; the RTS smoother outputs smoothed states",
        )),
        StageConfig::Rts(_) => offline_per_point(spec, ctx, |cfg, ctx| {
            let StageConfig::Rts(c) = cfg else { unreachable!() };
            let c = c.filter.clone();
            match c.order {
                0 => kalman_params::<1>(&c, false, ctx).map(|p| {
                    rts_op(move |t, xyz, conf| rts_smooth(&p, t, xyz, conf).map(|s| (s.positions, s.flags)))
                }),
                1 => kalman_params::<2>(&c, false, ctx).map(|p| {
                    rts_op(move |t, xyz, conf| rts_smooth(&p, t, xyz, conf).map(|s| (s.positions, s.flags)))
                }),
                2 => kalman_params::<3>(&c, false, ctx).map(|p| {
                    rts_op(move |t, xyz, conf| rts_smooth(&p, t, xyz, conf).map(|s| (s.positions, s.flags)))
                }),
                other => Err(kalman_order_error(other)),
            }
        }),
        #[cfg(feature = "lowrank")]
        StageConfig::Svt(_)
        | StageConfig::SoftImpute(_)
        | StageConfig::Rpca(_)
        | StageConfig::TruncatedSvd(_)
        | StageConfig::PcaFill(_)
        | StageConfig::Nnmf(_) => lowrank::build(spec, ctx),
        #[cfg(feature = "lowrank")]
        StageConfig::LowdimKalman(c) => learned::build_lowdim(c, spec, ctx),
        #[cfg(feature = "lowrank")]
        StageConfig::Dictionary(c) => learned::build_dictionary(c, spec, ctx),
        #[cfg(feature = "lowrank")]
        StageConfig::OnlinePpca(c) => online_ppca::build(c, spec, ctx),
        StageConfig::Bones(c) => bones_stage(c, spec, ctx),
        StageConfig::Imm(c) => {
            // Every point shares the order and the model count (they size the filters) and the lag (the
            // stage's look-ahead).
            let shape = |o: &ImmConfig| (o.order, o.bandwidths_hz.len());
            for (name, o) in &spec.points {
                let StageConfig::Imm(o) = o else { continue };
                let (key, value, rule) = if shape(o) != shape(c) {
                    (
                        "bandwidths_hz",
                        o.bandwidths_hz.len(),
                        "the order and the number of models must be the same for every point of the stage",
                    )
                } else if o.lag != c.lag {
                    (
                        "lag",
                        o.lag,
                        "the lag must be the same for every point of the stage",
                    )
                } else if o.offline != c.offline {
                    (
                        "offline",
                        usize::from(o.offline),
                        "`offline` must be the same for every point of the stage",
                    )
                } else {
                    continue;
                };
                return Err(ctx.param_error(
                    kind,
                    Some(name),
                    ParamError::BadInteger {
                        name: key,
                        value,
                        rule,
                    },
                ));
            }
            match shape(c) {
                (0, 2) => imm_stage::<1, 2>(spec, ctx),
                (1, 2) => imm_stage::<2, 2>(spec, ctx),
                (2, 2) => imm_stage::<3, 2>(spec, ctx),
                (0, 3) => imm_stage::<1, 3>(spec, ctx),
                (1, 3) => imm_stage::<2, 3>(spec, ctx),
                (2, 3) => imm_stage::<3, 3>(spec, ctx),
                (order, _) if order > 2 => Err(ctx.param_error(kind, None, kalman_order_error(order))),
                (_, models) => Err(ctx.param_error(
                    kind,
                    None,
                    ParamError::BadInteger {
                        name: "bandwidths_hz",
                        value: models,
                        rule: "an IMM stage mixes two or three models: give two or three bandwidths",
                    },
                )),
            }
        }
        StageConfig::Particle(c) => {
            // Every point shares the particle count: it sizes the filters.
            if let Some((name, _)) = spec
                .points
                .iter()
                .find(|(_, o)| !matches!(o, StageConfig::Particle(o) if o.particles == c.particles))
            {
                return Err(ctx.param_error(
                    kind,
                    Some(name),
                    ParamError::BadInteger {
                        name: "particles",
                        value: c.particles,
                        rule: "must be the same for every point of the stage",
                    },
                ));
            }
            match c.particles {
                64 => particle_stage::<64>(spec, ctx),
                128 => particle_stage::<128>(spec, ctx),
                256 => particle_stage::<256>(spec, ctx),
                512 => particle_stage::<512>(spec, ctx),
                1024 => particle_stage::<1024>(spec, ctx),
                other => Err(ctx.param_error(
                    kind,
                    None,
                    ParamError::BadInteger {
                        name: "particles",
                        value: other,
                        rule: "must be 64, 128, 256, 512 or 1024",
                    },
                )),
            }
        }
        StageConfig::Fill(_) => offline_per_point(spec, ctx, |cfg, ctx| {
            let StageConfig::Fill(c) = cfg else { unreachable!() };
            let options = GapFillOptions {
                method: match c.method {
                    FillMethodName::Linear => FillMethod::Linear,
                    FillMethodName::Cubic => FillMethod::CubicNotAKnot,
                    FillMethodName::Natural => FillMethod::CubicNatural,
                    FillMethodName::Pchip => FillMethod::Pchip,
                },
                max_gap: MaxGap::Frames(c.max_gap.map_or(10, |s| s.frames(ctx.rate_hz) as usize)),
                support: match c.neighbours {
                    None => SplineSupport::AllValid,
                    Some(0) => {
                        return Err(ParamError::BadInteger {
                            name: "neighbours",
                            value: 0,
                            rule: "a spline neighbourhood holds at least 1 sample per side",
                        });
                    }
                    Some(k) => SplineSupport::Neighbours(k),
                },
                edges: match c.edges {
                    FillEdges::Leave => EdgeFill::Leave,
                    FillEdges::Hold => EdgeFill::Hold,
                    FillEdges::Extrapolate => EdgeFill::Extrapolate,
                },
            };
            Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
                fill_gaps(m, &options).map(|_| ()).map_err(|e| e.to_string())
            }) as OfflineOp)
        }),
        StageConfig::Gaussian(_) => offline_per_point(spec, ctx, |cfg, _| {
            let StageConfig::Gaussian(c) = cfg else {
                unreachable!()
            };
            let sigma = match (c.sigma_frames, c.sigma_s) {
                (Some(f), None) => Sigma::Frames(f),
                (None, Some(s)) => Sigma::Seconds(s),
                _ => {
                    return Err(ParamError::BadInteger {
                        name: "sigma_frames",
                        value: usize::from(c.sigma_frames.is_some()) + usize::from(c.sigma_s.is_some()),
                        rule: "give exactly one of `sigma_frames` and `sigma_s`",
                    });
                }
            };
            let params = GaussianParams {
                sigma,
                degree: c.degree,
                truncate: c.truncate,
                fill_missing: c.fill_missing,
            };
            let smoother = GaussianSmoother::new(params).map_err(|_| {
                let (Sigma::Frames(s) | Sigma::Seconds(s)) = sigma;
                if !(s.is_finite() && s > 0.0) {
                    ParamError::NotPositive {
                        name: "sigma",
                        value: s,
                    }
                } else if c.degree > 3 {
                    ParamError::BadInteger {
                        name: "degree",
                        value: c.degree,
                        rule: "local polynomial degree is 0 to 3",
                    }
                } else {
                    ParamError::NotPositive {
                        name: "truncate",
                        value: c.truncate,
                    }
                }
            })?;
            Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
                smoother.smooth_motion(m).map_err(|e| e.to_string())
            }) as OfflineOp)
        }),
    }
}

/// Segment options of a zero-phase or centred stage: gaps up to `max_gap` (default 0) are filled with a cubic
/// spline and filtered through; longer gaps split the series into segments filtered on their own.
fn segment_options(max_gap: Option<FrameSpan>, ctx: &BuildContext<'_>) -> SegmentOptions {
    SegmentOptions {
        max_gap: MaxGap::Frames(max_gap.map_or(0, |s| s.frames(ctx.rate_hz) as usize)),
        method: FillMethod::CubicNotAKnot,
        support: SplineSupport::AllValid,
    }
}

/// An offline operation on a whole motion; the error is a message naming what failed.
pub(crate) type OfflineOp = Box<dyn Fn(&mut Motion, &mut StageCounters) -> Result<(), String> + Send>;

/// An offline stage with per-point parameters: each distinct config runs over the motion and its points are
/// copied back.
struct Grouped {
    stage: usize,
    kind: &'static str,
    /// `(operation, points it is for)`; the first group is the stage's base config.
    groups: Vec<(OfflineOp, Vec<usize>)>,
}

impl OfflineStage for Grouped {
    fn apply(&mut self, motion: &mut Motion, counters: &mut StageCounters) -> Result<(), PipelineError> {
        let err = |message: String| PipelineError::Stage {
            stage: self.stage,
            kind: self.kind,
            message,
        };
        let before = motion.provenance().to_vec();
        if self.groups.len() == 1 {
            (self.groups[0].0)(motion, counters).map_err(err)?;
        } else {
            self.apply_groups(motion, counters).map_err(err)?;
        }
        // The operations write their own flags; combine them with what the input already was.
        for (p, &b) in motion.provenance_mut().iter_mut().zip(&before) {
            *p = combine(b, *p);
        }
        Ok(())
    }
}

impl Grouped {
    fn apply_groups(&self, motion: &mut Motion, counters: &mut StageCounters) -> Result<(), String> {
        let input = motion.clone();
        let points = motion.points();
        for (op, members) in &self.groups {
            let mut m = input.clone();
            op(&mut m, counters)?;
            let (pos, prov) = motion.positions_and_provenance_mut();
            for t in 0..m.frames() {
                for &j in members {
                    let i = (t * points + j) * 3;
                    pos[i..i + 3].copy_from_slice(&m.positions()[i..i + 3]);
                    prov[i..i + 3].copy_from_slice(&m.provenance()[i..i + 3]);
                }
            }
        }
        Ok(())
    }
}

/// Builds an offline stage, one operation per distinct per-point config.
pub(crate) fn offline_per_point(
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
    make: impl Fn(&StageConfig, &BuildContext<'_>) -> Result<OfflineOp, ParamError>,
) -> Result<Built, PipelineError> {
    let kind = spec.config.kind();
    let base = make(&spec.config, ctx).map_err(|e| ctx.param_error(kind, None, e))?;
    let overridden: Vec<usize> = (0..ctx.names.len())
        .filter(|&j| spec.points.contains_key(&ctx.names[j]))
        .collect();
    let mut groups = vec![(
        base,
        (0..ctx.names.len()).filter(|j| !overridden.contains(j)).collect(),
    )];
    for j in overridden {
        let (cfg, point) = ctx.point_config(spec, j);
        groups.push((
            make(cfg, ctx).map_err(|e| ctx.param_error(kind, point, e))?,
            vec![j],
        ));
    }
    Ok(Built::Offline(Box::new(Grouped {
        stage: ctx.stage,
        kind,
        groups,
    })))
}

/// Positions and flags of one point over the recording, from an RTS run.
type PointTrack = (Vec<[f64; 3]>, Vec<Provenance>);

/// Positions and per-coordinate flags of one point over the recording.
type AxisTrack = (Vec<[f64; 3]>, Vec<[Provenance; 3]>);

/// Wraps a per-point smoother `f(timestamps, xyz, confidence)` with a flag per coordinate as an offline
/// operation over every point.
fn axis_track_op<E: core::fmt::Display>(
    f: impl Fn(&[i64], &[[f64; 3]], Option<&[f64]>) -> Result<AxisTrack, E> + Send + 'static,
) -> OfflineOp {
    Box::new(move |m: &mut Motion, _: &mut StageCounters| {
        let (frames, points) = (m.frames(), m.points());
        let times = m.timestamps_ns().to_vec();
        for j in 0..points {
            let (xyz, conf) = point_track(m, j);
            let (out, flags) =
                f(&times, &xyz, conf.as_deref()).map_err(|e| format!("point `{}`: {e}", m.names()[j]))?;
            let (pos, prov) = m.positions_and_provenance_mut();
            for t in 0..frames {
                let i = (t * points + j) * 3;
                pos[i..i + 3].copy_from_slice(&out[t]);
                prov[i..i + 3].copy_from_slice(&flags[t]);
            }
        }
        Ok(())
    })
}

/// Point `j`'s positions over the recording and its confidences, if any.
fn point_track(m: &Motion, j: usize) -> (Vec<[f64; 3]>, Option<Vec<f64>>) {
    let (frames, points) = (m.frames(), m.points());
    let xyz = (0..frames)
        .map(|t| {
            let i = (t * points + j) * 3;
            let p = &m.positions()[i..i + 3];
            [p[0], p[1], p[2]]
        })
        .collect();
    let conf = m
        .confidence()
        .map(|c| (0..frames).map(|t| c[t * points + j]).collect());
    (xyz, conf)
}

/// Wraps a per-point smoother `f(timestamps, xyz, confidence)` with one flag per frame as an offline operation
/// over every point (the frame's flag on each coordinate).
fn rts_op<E: core::fmt::Display>(
    f: impl Fn(&[i64], &[[f64; 3]], Option<&[f64]>) -> Result<PointTrack, E> + Send + 'static,
) -> OfflineOp {
    axis_track_op(move |t, xyz, conf| {
        f(t, xyz, conf).map(|(out, flags)| (out, flags.into_iter().map(|f| [f; 3]).collect()))
    })
}
