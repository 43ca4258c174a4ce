//! The online PPCA stage (`kind = "online_ppca"`): each frame replaced by its posterior mean under a pose model
//! learned causally from the frames before it ([`skelfilt_lowrank::OnlinePpca`]). No look-ahead.
//!
//! The body's points move together, so most of a frame's `3 J` coordinates are explained by a few components,
//! and noise outside them can be removed from each frame on its own. Put it before a temporal filter and retune
//! that filter for the smaller noise left: with `bandwidth_hz`, a `kalman` stage's smoothing depends on the
//! bandwidth alone (its process noise follows `measurement_std`). At 50 Hz, 10 to 12 Hz did best after this
//! stage, against 6 Hz without it (docs/pipeline.md, "Online PCA before the Kalman filter").
//!
//! With `innovations = true` it fills gaps of clean data instead: the model is of the innovations of a
//! constant-velocity extrapolation, and a missing coordinate is its extrapolation plus its innovation's posterior
//! mean given the measured ones (catalogue row `online_ppca_fill`; causal MK at 50 Hz 0.79 -> 0.62 mm against
//! `kalman_fill`).

use serde::{Deserialize, Serialize};
use skelfilt_filters::{GapPolicy, GapState, ParamError, Provenance};
use skelfilt_lowrank::{OnlinePpca, OnlinePpcaParams};

use super::learned::{no_overrides, param};
use super::runtime::{Built, FrameEstimator, FrameStage};
use super::stages::gap_policy;
use super::{BuildContext, FrameSpan, PipelineError, StageSpec};

/// Parameters of the online PPCA stage (`kind = "online_ppca"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnlinePpcaConfig {
    /// Frames before the first model (default 20 frames; at least 2); until then frames pass through.
    #[serde(default = "default_warm_up")]
    pub warm_up: FrameSpan,
    /// Time constant of the statistics' exponential forgetting, so that the model follows a change of activity
    /// (default: none, every frame so far weighs the same). A long-running stream wants one, e.g. `"60 s"`.
    #[serde(default)]
    pub memory: Option<FrameSpan>,
    /// Frames between refits of the model, each one eigendecomposition of the `3 J x 3 J` covariance (default
    /// 1 frame).
    #[serde(default = "default_refresh")]
    pub refresh: FrameSpan,
    /// Smallest noise standard deviation the model assumes, metres (default 0.001).
    #[serde(default = "default_noise_floor")]
    pub noise_floor: f64,
    /// An observed coordinate more than this many noise standard deviations from its frame's estimate is an
    /// outlier: left out, re-estimated and flagged `rejected` (default 3.5; `inf` turns the gate off).
    #[serde(default = "default_outliers")]
    pub outliers: f64,
    /// Re-estimates after the gate, at most (default 3).
    #[serde(default = "default_passes")]
    pub passes: usize,
    /// The largest fraction of a frame's observed coordinates the gate may reject (default 0.2): more means
    /// the model is wrong for that frame, which is then estimated from every observed coordinate.
    #[serde(default = "default_max_rejected")]
    pub max_rejected: f64,
    /// A coordinate gated in this many frames in a row is used again while its residual stays beyond the gate
    /// (outliers do not last; a pose the model has not seen does); default 2, 0: gate every frame.
    #[serde(default = "default_max_rejections")]
    pub max_rejections: u16,
    /// The model check: a frame whose residual variance is above this many times the noise variance keeps the
    /// excess share of its residual, so a pose the model has not seen is not forced onto it (default 1.5, at
    /// least 1; `inf` turns the check off).
    #[serde(default = "default_mismatch")]
    pub mismatch: f64,
    /// Model the pose apart from its position (default `true`).
    #[serde(default = "default_true")]
    pub translation: bool,
    /// Pass observed values through unchanged; only missing ones are filled (default `false`).
    #[serde(default)]
    pub keep_observed: bool,
    /// Gap filling of clean data (default `false`): model the innovations of a constant-velocity extrapolation
    /// instead of the positions, and fill a missing coordinate by its extrapolation plus its innovation's
    /// posterior mean given the observed ones. Observed values pass through (`keep_observed` is implied); the
    /// first frames, before a model, are filled by the extrapolation alone (`predicted`). Set `noise_floor` to
    /// the data's precision (e.g. `1e-6`), `outliers` and `mismatch` to `inf`.
    #[serde(default)]
    pub innovations: bool,
    /// With `innovations` only: the longest run of missing samples a coordinate is filled over; after it, `NaN`
    /// and `missing` until it is measured again (default [`GapPolicy::DEFAULT`], 10 frames).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

impl Default for OnlinePpcaConfig {
    fn default() -> Self {
        Self {
            warm_up: default_warm_up(),
            memory: None,
            refresh: default_refresh(),
            noise_floor: default_noise_floor(),
            outliers: default_outliers(),
            passes: default_passes(),
            max_rejected: default_max_rejected(),
            max_rejections: default_max_rejections(),
            mismatch: default_mismatch(),
            translation: true,
            keep_observed: false,
            innovations: false,
            max_gap: None,
        }
    }
}

const fn default_warm_up() -> FrameSpan {
    FrameSpan::Frames(20)
}

const fn default_refresh() -> FrameSpan {
    FrameSpan::Frames(1)
}

const fn default_noise_floor() -> f64 {
    0.001
}

const fn default_outliers() -> f64 {
    3.5
}

const fn default_passes() -> usize {
    3
}

const fn default_max_rejected() -> f64 {
    0.2
}

const fn default_max_rejections() -> u16 {
    2
}

const fn default_mismatch() -> f64 {
    1.5
}

const fn default_true() -> bool {
    true
}

impl FrameEstimator for OnlinePpca {
    #[inline]
    fn estimate(&mut self, _t_ns: i64, input: &[f64], output: &mut [f64], flags: &mut [Provenance]) {
        // A refit that failed keeps the previous model; this frame's output is written either way.
        let _ = self.push(input, output, flags);
    }

    fn reset(&mut self) {
        OnlinePpca::reset(self);
    }
}

/// Gap filling of clean data by online PPCA of innovations (`innovations = true`): each coordinate is
/// extrapolated at constant velocity from the stage's last two outputs, and a missing coordinate's innovation
/// (its value minus the extrapolation) is the posterior mean given the observed coordinates' innovations, under a
/// PPCA model of the innovations so far. The body's points accelerate together, so the measured points of a
/// frame say how far the missing ones left their extrapolation. Observed values pass through.
///
/// ```text
/// p_t = y_{t-1} + (y_{t-1} - y_{t-2}) (t - t_{t-1}) / (t_{t-1} - t_{t-2})    constant-velocity extrapolation
/// e_t = z_t - p_t  (observed coordinates),  e_t ~ PPCA(m, V, D, s2)           (Tipping & Bishop 1999)
/// y_t = z_t (observed),   p_t + E[e_t | e_t,observed] (missing)
/// ```
struct InnovationPpca {
    ppca: OnlinePpca,
    /// Coordinates missing longer than its `max_gap` are no longer extrapolated (`NaN`, `missing`).
    gaps: GapPolicy,
    /// The last two outputs (`last` at `t_last`, `before` at `t_before`).
    last: Vec<f64>,
    before: Vec<f64>,
    t_last: Option<i64>,
    t_before: Option<i64>,
    /// Each coordinate's current run of missing samples.
    gap: Vec<GapState>,
    predicted: Vec<f64>,
    innovation: Vec<f64>,
    filled: Vec<f64>,
    ppca_flags: Vec<Provenance>,
}

impl InnovationPpca {
    fn new(ppca: OnlinePpca, cols: usize, gaps: GapPolicy) -> Self {
        Self {
            ppca,
            gaps,
            last: vec![f64::NAN; cols],
            before: vec![f64::NAN; cols],
            t_last: None,
            t_before: None,
            gap: vec![GapState::new(); cols],
            predicted: vec![f64::NAN; cols],
            innovation: vec![f64::NAN; cols],
            filled: vec![f64::NAN; cols],
            ppca_flags: vec![Provenance::Missing; cols],
        }
    }
}

impl FrameEstimator for InnovationPpca {
    fn estimate(&mut self, t_ns: i64, input: &[f64], output: &mut [f64], flags: &mut [Provenance]) {
        // The last step's velocity, scaled to this step (frame times may vary).
        let ratio = match (self.t_last, self.t_before) {
            (Some(l), Some(b)) => (t_ns - l) as f64 / (l - b) as f64,
            _ => 0.0,
        };
        let previous = self.last.iter().zip(&self.before);
        let targets = self.predicted.iter_mut().zip(&mut self.innovation);
        for (((p, e), &z), (&l, &b)) in targets.zip(input).zip(previous) {
            *p = if b.is_finite() {
                (l - b).mul_add(ratio, l)
            } else {
                l
            };
            *e = z - *p;
        }
        // A refit that failed keeps the previous model; the innovations are written either way.
        let _ = self
            .ppca
            .push(&self.innovation, &mut self.filled, &mut self.ppca_flags);
        for c in 0..input.len() {
            let (z, p, e) = (input[c], self.predicted[c], self.filled[c]);
            let bridged = if z.is_finite() {
                self.gap[c].measured();
                true
            } else {
                self.gap[c].missing(self.gaps)
            };
            let (value, flag) = if z.is_finite() {
                (z, Provenance::Measured)
            } else if !p.is_finite() || !bridged {
                (f64::NAN, Provenance::Missing)
            } else if e.is_finite() {
                (p + e, Provenance::Filled)
            } else {
                // No model yet (warm-up) or too little observed: the extrapolation alone.
                (p, Provenance::Predicted)
            };
            output[c] = value;
            flags[c] = flag;
        }
        std::mem::swap(&mut self.before, &mut self.last);
        self.last.copy_from_slice(output);
        self.t_before = self.t_last;
        self.t_last = Some(t_ns);
    }

    fn reset(&mut self) {
        self.ppca.reset();
        self.last.fill(f64::NAN);
        self.before.fill(f64::NAN);
        self.t_last = None;
        self.t_before = None;
        self.gap.fill(GapState::new());
    }
}

/// Builds an `online_ppca` stage.
pub(crate) fn build(
    c: &OnlinePpcaConfig,
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
) -> Result<Built, PipelineError> {
    let kind = "online_ppca";
    no_overrides(spec, ctx, kind)?;
    let bad = |name, value: f64, rule| ctx.param_error(kind, None, ParamError::Rule { name, value, rule });
    if !(c.noise_floor.is_finite() && c.noise_floor > 0.0) {
        return Err(bad(
            "noise_floor",
            c.noise_floor,
            "must be finite and positive (metres)",
        ));
    }
    if c.outliers.is_nan() || c.outliers <= 0.0 {
        return Err(bad("outliers", c.outliers, "must be positive (`inf`: no gate)"));
    }
    if c.mismatch.is_nan() || c.mismatch < 1.0 {
        return Err(bad(
            "mismatch",
            c.mismatch,
            "must be at least 1 (`inf`: no model check)",
        ));
    }
    // Spans are checked here, at the data's rate, so that errors name the config's keys.
    let (warm_up, refresh) = (c.warm_up.frames(ctx.rate_hz), c.refresh.frames(ctx.rate_hz));
    if warm_up < 2 {
        return Err(bad("warm_up", f64::from(warm_up), "must be at least 2 frames"));
    }
    if refresh < 1 {
        return Err(bad("refresh", f64::from(refresh), "must be at least 1 frame"));
    }
    if let Some(span) = c.max_gap.filter(|_| !c.innovations) {
        let frames = f64::from(span.frames(ctx.rate_hz));
        return Err(bad("max_gap", frames, "needs innovations = true"));
    }
    let memory = c.memory.map(|m| m.frames(ctx.rate_hz));
    if let Some(m) = memory.filter(|&m| m < 1) {
        return Err(bad("memory", f64::from(m), "must be at least 1 frame"));
    }
    let params = OnlinePpcaParams {
        min_frames: warm_up as usize,
        memory_frames: memory.map(f64::from),
        refresh: refresh as usize,
        noise_floor: ctx.length(c.noise_floor),
        outliers: c.outliers.is_finite().then_some(c.outliers),
        passes: c.passes,
        max_rejected: c.max_rejected,
        max_rejections: (c.max_rejections > 0).then_some(c.max_rejections),
        mismatch: c.mismatch.is_finite().then_some(c.mismatch),
        translation: c.translation,
        keep_observed: c.keep_observed,
    };
    let cols = ctx.names.len() * 3;
    let ppca = OnlinePpca::new(cols, &params).map_err(|e| ctx.param_error(kind, None, param(e)))?;
    if c.innovations {
        let stage = InnovationPpca::new(ppca, cols, gap_policy(c.max_gap, ctx));
        return Ok(Built::Causal(Box::new(FrameStage::new(stage, cols))));
    }
    Ok(Built::Causal(Box::new(FrameStage::new(ppca, cols))))
}
