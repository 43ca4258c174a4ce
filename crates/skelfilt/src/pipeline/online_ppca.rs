//! The online PPCA stage (`kind = "online_ppca"`): each frame replaced by its posterior mean under a pose model
//! learned causally from the frames before it ([`skelfilt_lowrank::OnlinePpca`]). No look-ahead.
//!
//! The body's points move together, so most of a frame's `3 J` coordinates are explained by a few components,
//! and noise outside them can be removed from each frame on its own. Put it before a temporal filter and retune
//! that filter for the smaller noise left: with `bandwidth_hz`, a `kalman` stage's smoothing depends on the
//! bandwidth alone (its process noise follows `measurement_std`). At 50 Hz, 10 to 12 Hz did best after this
//! stage, against 6 Hz without it (docs/pipeline.md, "Online PCA before the Kalman filter").

use serde::{Deserialize, Serialize};
use skelfilt_filters::{ParamError, Provenance};
use skelfilt_lowrank::{OnlinePpca, OnlinePpcaParams};

use super::learned::{no_overrides, param};
use super::runtime::{Built, FrameEstimator, FrameStage};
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
    fn estimate(&mut self, input: &[f64], output: &mut [f64], flags: &mut [Provenance]) {
        // A refit that failed keeps the previous model; this frame's output is written either way.
        let _ = self.push(input, output, flags);
    }

    fn reset(&mut self) {
        OnlinePpca::reset(self);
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
    Ok(Built::Causal(Box::new(FrameStage::new(ppca, cols))))
}
