//! Stages with a model learned from clean recordings (`skelfilt train` writes it): the low-dimensional Kalman
//! filter and smoother (`kind = "lowdim_kalman"`, Burke & Lasenby 2016) and per-frame sparse coding over a
//! K-SVD dictionary (`kind = "dictionary"`). Both couple every point of a frame, so they take no per-point
//! overrides, and both need a model trained on the same point layout (the names, in order).
//!
//! ```text
//! lowdim_kalman  state = PCA coefficients of the shape (+ velocities) and the translation; the frame is
//!                observed through the basis, missing coordinates drop their rows (skelfilt_lowrank::LowDimKalman)
//!                causal by default; `smooth = true`: forward filter plus RTS backward pass (offline)
//! dictionary     x_hat = mean + D_S c_S, the masked OMP code of the observed coordinates
//!                (skelfilt_lowrank::DictionaryFilter); per frame, so the same online and offline
//! ```
//!
//! Models are in metres (as `skelfilt train` writes them); the stage converts the data's units on the way in
//! and out. Flags: observed coordinates replaced by their estimate are `filtered` (`measured` with
//! `keep_observed = true`), missing ones given a value `filled` (`predicted` when the filter bridged a frame
//! with nothing observed), gated ones `rejected`.

use std::path::Path;

use serde::{Deserialize, Serialize};
use skelfilt_filters::{ParamError, Provenance};
pub use skelfilt_lowrank::{
    Components, DictionaryModel, DictionaryModelParams, KsvdParams, LowDimModel, LowDimParams,
};
use skelfilt_lowrank::{DictionaryFilter, LowDimFilterParams, LowDimKalman, LowRankError, Mat};

use super::runtime::{Built, CausalStage, FrameEstimator, FrameStage, StageCounters};
use super::stages::{OfflineOp, offline_per_point};
use super::{BuildContext, FrameSpan, PipelineError, StageSpec};
use crate::{Motion, Units};

/// Parameters of the low-dimensional Kalman stage (`kind = "lowdim_kalman"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LowDimKalmanConfig {
    /// Path of the model JSON (`skelfilt train --method lowdim-kalman`), trained on the same points.
    pub model: String,
    /// Measurement noise standard deviation of one coordinate, metres (default 0.01).
    #[serde(default = "LowDimKalmanConfig::default_measurement_std")]
    pub measurement_std: f64,
    /// Factor on the model's learned process noise (default 1).
    #[serde(default = "LowDimKalmanConfig::default_scale")]
    pub process_noise_scale: f64,
    /// Reject a coordinate whose innovation is farther than this many standard deviations (no gate when
    /// absent).
    #[serde(default)]
    pub gate_sigmas: Option<f64>,
    /// Offline RTS smoothing instead of the causal filter (default `false`).
    #[serde(default)]
    pub smooth: bool,
    /// Pass observed coordinates through unchanged; only missing ones are filled (default `false`).
    #[serde(default)]
    pub keep_observed: bool,
    /// Longest run of frames with nothing observed that is bridged by prediction (default 10 frames).
    #[serde(default)]
    pub max_gap: Option<FrameSpan>,
}

impl LowDimKalmanConfig {
    const fn default_measurement_std() -> f64 {
        0.01
    }
    const fn default_scale() -> f64 {
        1.0
    }
}

/// Parameters of the dictionary stage (`kind = "dictionary"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DictionaryConfig {
    /// Path of the model JSON (`skelfilt train --method dictionary`), trained on the same points.
    pub model: String,
    /// Atoms per frame (default: the model's, shape sparsity plus the 3 translation atoms).
    #[serde(default)]
    pub sparsity: Option<usize>,
    /// Pass observed coordinates through unchanged; only missing ones are filled (default `false`).
    #[serde(default)]
    pub keep_observed: bool,
}

/// Why `lowdim_kalman` with `smooth = true` is offline.
pub(crate) const SMOOTH_REASON: &str = "the RTS smoother's backward pass starts at the end of the recording; set `smooth = false` for the causal filter";

/// Reads a model file.
fn read_model(path: &str, ctx: &BuildContext<'_>, kind: &'static str) -> Result<String, PipelineError> {
    std::fs::read_to_string(Path::new(path))
        .map_err(|e| ctx.stage_error(kind, format!("cannot read model `{path}`: {e}")))
}

/// Checks that a model trained for `points` (`dim` values per frame) fits the data's layout.
fn check_layout(
    points: &[String],
    dim: usize,
    path: &str,
    ctx: &BuildContext<'_>,
    kind: &'static str,
) -> Result<(), PipelineError> {
    let fits = if points.is_empty() {
        dim == ctx.names.len() * 3
    } else {
        points == ctx.names
    };
    if fits {
        return Ok(());
    }
    let expected = if points.is_empty() {
        format!("{} unnamed points", dim / 3)
    } else {
        format!("{} points: {}", points.len(), points.join(", "))
    };
    Err(ctx.stage_error(kind,
        format!(
            "model `{path}` was trained on a different point layout: expected {expected}; found {} points: {}",
            ctx.names.len(),
            ctx.names.join(", ")
        ),
    ))
}

/// Rejects per-point overrides (the stage couples all points).
pub(crate) fn no_overrides(
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
    kind: &'static str,
) -> Result<(), PipelineError> {
    match spec.points.keys().next() {
        Some(point) => Err(ctx.param_error(
            kind,
            Some(point),
            ParamError::BadInteger {
                name: "points",
                value: spec.points.len(),
                rule: "the stage couples all points of a frame: per-point overrides are not allowed",
            },
        )),
        None => Ok(()),
    }
}

/// A lowrank parameter error as a [`ParamError`] naming the parameter.
pub(crate) fn param(e: LowRankError) -> ParamError {
    match e {
        LowRankError::InvalidParameter { name, value, reason } => ParamError::Rule {
            name,
            value,
            rule: reason,
        },
        _ => ParamError::NotPositive {
            name: "parameters",
            value: f64::NAN,
        },
    }
}

/// The causal low-dimensional Kalman stage: the data scaled to the model's metres and back.
struct LowDimStage {
    filter: LowDimKalman,
    /// Metres per data unit.
    scale: f64,
    input: Vec<f64>,
    output: Vec<f64>,
}

impl CausalStage for LowDimStage {
    #[inline]
    fn step(
        &mut self,
        t_ns: i64,
        input: &[f64],
        _confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        for (m, v) in self.input.iter_mut().zip(input) {
            *m = v * self.scale;
        }
        self.filter.step(t_ns, &self.input, &mut self.output, flags);
        for (o, m) in output.iter_mut().zip(&self.output) {
            *o = m / self.scale;
        }
    }

    fn reset(&mut self) {
        self.filter.reset();
    }

    fn stale_timestamps(&self) -> u64 {
        self.filter.stale_timestamps()
    }
}

/// The dictionary stage's estimator (run as a [`FrameStage`]): per-frame coding in the model's metres.
struct DictionaryStage {
    coder: DictionaryFilter,
    scale: f64,
    input: Vec<f64>,
    output: Vec<f64>,
}

impl FrameEstimator for DictionaryStage {
    #[inline]
    fn estimate(&mut self, _t_ns: i64, input: &[f64], output: &mut [f64], flags: &mut [Provenance]) {
        for (m, v) in self.input.iter_mut().zip(input) {
            *m = v * self.scale;
        }
        self.coder.step(&self.input, &mut self.output, flags);
        for (o, m) in output.iter_mut().zip(&self.output) {
            *o = m / self.scale;
        }
    }

    fn reset(&mut self) {}
}

/// Builds a `lowdim_kalman` stage: causal, or offline with `smooth = true`.
pub(crate) fn build_lowdim(
    c: &LowDimKalmanConfig,
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
) -> Result<Built, PipelineError> {
    let kind = "lowdim_kalman";
    no_overrides(spec, ctx, kind)?;
    let text = read_model(&c.model, ctx, kind)?;
    let model = LowDimModel::from_json(&text)
        .map_err(|e| ctx.stage_error(kind, format!("model `{}`: {e}", c.model)))?;
    check_layout(model.points(), model.dim(), &c.model, ctx, kind)?;
    let max_gap = c.max_gap.map_or(10, |s| s.frames(ctx.rate_hz) as usize);
    let params = LowDimFilterParams::new(
        c.measurement_std,
        c.process_noise_scale,
        max_gap,
        c.gate_sigmas,
        c.keep_observed,
    )
    .map_err(|e| ctx.param_error(kind, None, param(e)))?;
    let scale = ctx.units.metres();
    let dim = model.dim();
    if !c.smooth {
        return Ok(Built::Causal(Box::new(LowDimStage {
            filter: LowDimKalman::new(&model, params),
            scale,
            input: vec![0.0; dim],
            output: vec![0.0; dim],
        })));
    }
    offline_per_point(spec, ctx, move |_, _| {
        let model = model.clone();
        Ok(Box::new(move |m: &mut Motion, _: &mut StageCounters| {
            let mut filter = LowDimKalman::new(&model, params);
            let times = m.timestamps_ns().to_vec();
            let metres: Vec<f64> = m.positions().iter().map(|v| v * scale).collect();
            let mut out = vec![0.0; metres.len()];
            let mut flags = vec![Provenance::Missing; metres.len()];
            filter
                .smooth(&times, &metres, &mut out, &mut flags)
                .map_err(|e| e.to_string())?;
            let (pos, prov) = m.positions_and_provenance_mut();
            for ((p, o), (f, g)) in pos.iter_mut().zip(&out).zip(prov.iter_mut().zip(&flags)) {
                *p = o / scale;
                *f = *g;
            }
            Ok(())
        }) as OfflineOp)
    })
}

/// Builds a `dictionary` stage (causal; offline it runs frame by frame the same way).
pub(crate) fn build_dictionary(
    c: &DictionaryConfig,
    spec: &StageSpec,
    ctx: &BuildContext<'_>,
) -> Result<Built, PipelineError> {
    let kind = "dictionary";
    no_overrides(spec, ctx, kind)?;
    let text = read_model(&c.model, ctx, kind)?;
    let model = DictionaryModel::from_json(&text)
        .map_err(|e| ctx.stage_error(kind, format!("model `{}`: {e}", c.model)))?;
    let dim = model.dictionary().dim();
    check_layout(model.points(), dim, &c.model, ctx, kind)?;
    let coder = DictionaryFilter::new(model, c.sparsity, c.keep_observed)
        .map_err(|e| ctx.param_error(kind, None, param(e)))?;
    let stage = DictionaryStage {
        coder,
        scale: ctx.units.metres(),
        input: vec![0.0; dim],
        output: vec![f64::NAN; dim],
    };
    Ok(Built::Causal(Box::new(FrameStage::new(stage, dim))))
}

/// Why training a model on recordings failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrainError {
    /// No recording was given.
    #[error("no training recordings")]
    NoRecordings,
    /// A recording has other points (or another order) than the first.
    #[error("recording {index} has a different point layout: expected {expected}; found {found}")]
    Layout {
        /// Index of the recording, from 0.
        index: usize,
        /// The first recording's point names, comma-separated.
        expected: String,
        /// This one's.
        found: String,
    },
    /// A recording has no frame rate, or not the first one's.
    #[error(
        "recording {index}: frame rate {rate_hz:?} Hz; every training recording needs the first one's ({first_hz} Hz)"
    )]
    Rate {
        /// Index of the recording, from 0.
        index: usize,
        /// Its rate, if any.
        rate_hz: Option<f64>,
        /// The first recording's rate.
        first_hz: f64,
    },
    /// The fit failed.
    #[error("{0}")]
    Fit(#[from] LowRankError),
}

/// Training recordings in metres as `frames x 3 points` matrices, their point names and common rate (Hz).
type TrainingSet = (Vec<Mat<f64>>, Vec<String>, f64);

/// The recordings in metres as `frames x 3 points` matrices, with their point names and common rate.
fn training_matrices(recordings: &[Motion]) -> Result<TrainingSet, TrainError> {
    let first = recordings.first().ok_or(TrainError::NoRecordings)?;
    let names = first.names().to_vec();
    let first_hz = first.effective_rate().ok_or(TrainError::Rate {
        index: 0,
        rate_hz: None,
        first_hz: f64::NAN,
    })?;
    let mut mats = Vec::with_capacity(recordings.len());
    for (index, m) in recordings.iter().enumerate() {
        if m.names() != names.as_slice() {
            return Err(TrainError::Layout {
                index,
                expected: names.join(", "),
                found: m.names().join(", "),
            });
        }
        let rate = m.effective_rate();
        if !rate.is_some_and(|r| (r - first_hz).abs() <= 1e-3 * first_hz) {
            return Err(TrainError::Rate {
                index,
                rate_hz: rate,
                first_hz,
            });
        }
        let metres = m.to_units(Units::M);
        let w = metres.points() * 3;
        let p = metres.positions();
        mats.push(Mat::from_fn(metres.frames(), w, |t, c| p[t * w + c]));
    }
    Ok((mats, names, first_hz))
}

/// Learns a low-dimensional Kalman model (in metres, with the recordings' point names) from clean recordings
/// that share one point layout and frame rate; `params.rate_hz` is replaced by the recordings' rate.
///
/// # Errors
/// [`TrainError`] naming the recording whose layout or rate differs, or the fit's problem.
pub fn train_lowdim_kalman(recordings: &[Motion], params: &LowDimParams) -> Result<LowDimModel, TrainError> {
    let (mats, names, rate_hz) = training_matrices(recordings)?;
    let refs: Vec<_> = mats.iter().map(Mat::as_ref).collect();
    let params = LowDimParams { rate_hz, ..*params };
    Ok(LowDimModel::fit(&refs, &params)?.with_points(names)?)
}

/// Trains a dictionary model (in metres, with the recordings' point names) on clean recordings that share
/// one point layout.
///
/// # Errors
/// [`TrainError`] naming the recording whose layout differs, or the training's problem.
pub fn train_dictionary(
    recordings: &[Motion],
    params: &DictionaryModelParams,
) -> Result<DictionaryModel, TrainError> {
    let (mats, names, _) = training_matrices(recordings)?;
    let refs: Vec<_> = mats.iter().map(Mat::as_ref).collect();
    Ok(DictionaryModel::fit(&refs, params)?.with_points(names)?)
}
