//! Pipelines of stages, built from one TOML config, run offline over a [`Motion`] or online frame by frame.
//!
//! ```text
//! config (TOML, preset)  -->  Pipeline  --run_offline(&Motion)-->  Refined { motion + provenance, report }
//!                                 |
//!                                 +--online(&StreamLayout)-->  OnlinePipeline::update(t_ns, frame, confidence)
//! ```
//!
//! * A stage is causal (a filter of `skelfilt-filters`, stepped frame by frame) or offline (needs the whole
//!   recording: gap filling, zero-phase filtering, low-rank completion). [`Pipeline::lookahead`] says which:
//!   causal pipelines have a look-ahead of 0 frames and run online; `fixed_lag` stages add their lag (the online
//!   output of update `t` describes frame `t - lag`); a pipeline with an offline stage cannot run online, and
//!   [`Pipeline::online`] names the stage and says why.
//! * Offline, causal stages run through the very code the online pipeline runs, so a causal pipeline gives
//!   bit-identical output both ways.
//! * Every output coordinate carries a [`Provenance`] flag; stage flags combine as [`combine`] documents.
//! * Parameters given in metres (jitter radii, noise levels) are converted to the data's units when the pipeline
//!   is built; durations (`max_gap = "0.2 s"`) are converted to frames at the data's rate.

mod config;
#[cfg(feature = "lowrank")]
mod learned;
#[cfg(feature = "lowrank")]
mod lowrank;
#[cfg(feature = "lowrank")]
mod online_ppca;
mod presets;
mod runtime;
mod span;
mod stages;

use std::time::Instant;

use serde::Serialize;
use skelfilt_filters::{FrameClock, ParamError, Provenance, Tick};

pub use config::{ConfigError, PipelineConfig, StageSpec};
#[cfg(feature = "lowrank")]
pub use learned::{
    Components, DictionaryConfig, DictionaryModel, DictionaryModelParams, KsvdParams, LowDimKalmanConfig,
    LowDimModel, LowDimParams, TrainError, train_dictionary, train_lowdim_kalman,
};
#[cfg(feature = "lowrank")]
pub use lowrank::{
    NnmfConfig, PcaFillConfig, RpcaConfig, SoftImputeConfig, SvtConfig, TruncatedSvdConfig, WindowOptions,
};
#[cfg(feature = "lowrank")]
pub use online_ppca::OnlinePpcaConfig;
pub use presets::{PRESETS, Preset};
pub use runtime::combine;
pub use span::FrameSpan;
pub use stages::*;

use crate::{Motion, Units};
use runtime::{Built, CausalStage, StageCounters};

/// A problem building or running a pipeline for given data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipelineError {
    /// A parameter failed validation (`Params::new`) for this data (e.g. a cutoff above Nyquist).
    #[error("stage {stage} (`{kind}`){}: {source}", point.as_deref().map(|p| format!(", point `{p}`")).unwrap_or_default())]
    Param {
        /// Index of the stage, from 0.
        stage: usize,
        /// The stage's kind.
        kind: &'static str,
        /// The point whose override failed, if any.
        point: Option<String>,
        /// What was wrong.
        source: ParamError,
    },
    /// A per-point override names a point the data does not have.
    #[error("stage {stage} (`{kind}`): override for unknown point `{point}`; the points are: {known}")]
    UnknownPoint {
        /// Index of the stage, from 0.
        stage: usize,
        /// The stage's kind.
        kind: &'static str,
        /// The unknown name.
        point: String,
        /// The data's point names, comma-separated.
        known: String,
    },
    /// The pipeline has a stage that needs the whole recording and cannot run online.
    #[error("stage {stage} (`{kind}`) is offline-only: {reason}")]
    OfflineOnly {
        /// Index of the stage, from 0.
        stage: usize,
        /// The stage's kind.
        kind: &'static str,
        /// Why it needs the whole recording.
        reason: &'static str,
    },
    /// The data has no usable frame rate (fewer than two frames and no nominal rate).
    #[error("the data has no frame rate: a pipeline needs one to convert cutoffs and durations")]
    NoRate,
    /// An offline stage failed on this data.
    #[error("stage {stage} (`{kind}`): {message}")]
    Stage {
        /// Index of the stage, from 0.
        stage: usize,
        /// The stage's kind.
        kind: &'static str,
        /// What went wrong.
        message: String,
    },
}

/// How much of the future a pipeline needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lookahead {
    /// The pipeline runs online; each output lags its input by this many frames (0 for causal pipelines).
    Frames(usize),
    /// A stage needs the whole recording.
    Offline {
        /// Index of the first offline-only stage.
        stage: usize,
        /// Its kind.
        kind: &'static str,
        /// Why it needs the whole recording.
        reason: &'static str,
    },
}

impl Lookahead {
    /// The look-ahead in frames, or `None` for an offline pipeline.
    pub const fn frames(self) -> Option<usize> {
        match self {
            Self::Frames(n) => Some(n),
            Self::Offline { .. } => None,
        }
    }
}

impl core::fmt::Display for Lookahead {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::Frames(n) => write!(f, "{n} frames"),
            Self::Offline { .. } => f.write_str("offline"),
        }
    }
}

/// What an online pipeline is built for: the point names (for per-point overrides), the nominal frame rate
/// (for cutoffs and durations) and the units of the coordinates (for parameters given in metres).
#[derive(Debug, Clone, PartialEq)]
pub struct StreamLayout {
    /// Point names, one per point, in frame order.
    pub names: Vec<String>,
    /// Nominal frame rate in Hz.
    pub rate_hz: f64,
    /// Units of the coordinates.
    pub units: Units,
}

impl StreamLayout {
    /// A layout of `names` at `rate_hz` in `units`.
    pub const fn new(names: Vec<String>, rate_hz: f64, units: Units) -> Self {
        Self {
            names,
            rate_hz,
            units,
        }
    }

    /// The layout of a recording.
    ///
    /// # Errors
    /// [`PipelineError::NoRate`] if the motion has no rate.
    pub fn of(motion: &Motion) -> Result<Self, PipelineError> {
        Ok(Self::new(
            motion.names().to_vec(),
            motion.effective_rate().ok_or(PipelineError::NoRate)?,
            motion.units(),
        ))
    }
}

/// What a stage needs to know about the data to be built.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BuildContext<'a> {
    /// Index of the stage.
    pub stage: usize,
    /// Frame rate in Hz.
    pub rate_hz: f64,
    /// Point names.
    pub names: &'a [String],
    /// Units of the data.
    pub units: Units,
}

impl BuildContext<'_> {
    /// A length given in metres, in the data's units.
    pub(crate) fn length(&self, metres: f64) -> f64 {
        metres / self.units.metres()
    }

    /// The parameters of `spec` for point `j`, with errors naming the point when it has an override.
    pub(crate) fn point_config<'s>(&self, spec: &'s StageSpec, j: usize) -> (&'s StageConfig, Option<&str>) {
        let name = self.names[j].as_str();
        match spec.points.get(name) {
            Some(c) => (c, Some(name)),
            None => (&spec.config, None),
        }
    }

    /// A [`PipelineError::Stage`] for this stage.
    pub(crate) fn stage_error(&self, kind: &'static str, message: impl Into<String>) -> PipelineError {
        PipelineError::Stage {
            stage: self.stage,
            kind,
            message: message.into(),
        }
    }

    /// A [`PipelineError::Param`] for this stage.
    pub(crate) fn param_error(
        &self,
        kind: &'static str,
        point: Option<&str>,
        source: ParamError,
    ) -> PipelineError {
        PipelineError::Param {
            stage: self.stage,
            kind,
            point: point.map(str::to_owned),
            source,
        }
    }
}

/// A pipeline of stages, built from a [`PipelineConfig`]; runs offline ([`Pipeline::run_offline`]) or online
/// ([`Pipeline::online`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Pipeline {
    config: PipelineConfig,
}

impl Pipeline {
    /// A pipeline from a parsed config.
    pub const fn new(config: PipelineConfig) -> Self {
        Self { config }
    }

    /// A pipeline from TOML text.
    ///
    /// # Errors
    /// [`ConfigError`] naming the stage, key, line and reason.
    pub fn from_toml(src: &str) -> Result<Self, ConfigError> {
        PipelineConfig::from_toml(src).map(Self::new)
    }

    /// A named preset (see [`PRESETS`]).
    ///
    /// # Errors
    /// [`ConfigError`] if `name` is not a preset: the message lists them.
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        Preset::by_name(name)
            .ok_or_else(|| ConfigError::UnknownPreset {
                name: name.to_owned(),
                known: PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
            })?
            .pipeline()
    }

    /// The config.
    pub const fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// The pipeline's name (from the config), or `"pipeline"`.
    pub fn name(&self) -> &str {
        self.config.name.as_deref().unwrap_or("pipeline")
    }

    /// How much look-ahead the pipeline needs: the first offline-only stage, or the sum of the stages' lags.
    pub fn lookahead(&self) -> Lookahead {
        let mut frames = 0;
        for (stage, spec) in self.config.stages.iter().enumerate() {
            if let Some(reason) = spec.config.offline_reason() {
                return Lookahead::Offline {
                    stage,
                    kind: spec.config.kind(),
                    reason,
                };
            }
            frames += spec.config.lookahead_frames();
        }
        Lookahead::Frames(frames)
    }

    /// The look-ahead in frames: `Some(0)` for a causal pipeline, `None` when a stage needs the whole recording.
    pub fn lookahead_frames(&self) -> Option<usize> {
        self.lookahead().frames()
    }

    fn build(&self, layout: &StreamLayout) -> Result<Vec<(&'static str, Built)>, PipelineError> {
        if !(layout.rate_hz.is_finite() && layout.rate_hz > 0.0) {
            return Err(PipelineError::NoRate);
        }
        self.config
            .stages
            .iter()
            .enumerate()
            .map(|(stage, spec)| {
                let kind = spec.config.kind();
                if let Some(point) = spec.points.keys().find(|p| !layout.names.contains(p)) {
                    return Err(PipelineError::UnknownPoint {
                        stage,
                        kind,
                        point: point.clone(),
                        known: layout.names.join(", "),
                    });
                }
                let ctx = BuildContext {
                    stage,
                    rate_hz: layout.rate_hz,
                    names: &layout.names,
                    units: layout.units,
                };
                Ok((kind, build_stage(spec, &ctx)?))
            })
            .collect()
    }

    /// Builds the online form of the pipeline for a stream.
    ///
    /// # Errors
    /// [`PipelineError::OfflineOnly`] naming the first stage that needs the whole recording and why;
    /// [`PipelineError::Param`] or [`PipelineError::UnknownPoint`] if a parameter does not fit the stream.
    pub fn online(&self, layout: &StreamLayout) -> Result<OnlinePipeline, PipelineError> {
        if let Lookahead::Offline { stage, kind, reason } = self.lookahead() {
            return Err(PipelineError::OfflineOnly { stage, kind, reason });
        }
        let built = self.build(layout)?;
        let stages: Vec<Box<dyn CausalStage>> = built
            .into_iter()
            .map(|(_, b)| match b {
                Built::Causal(s) => s,
                Built::Offline(_) => unreachable!("lookahead() found no offline stage"),
            })
            .collect();
        let points = layout.names.len();
        let width = points * 3;
        let mut before = Vec::with_capacity(stages.len());
        let mut total = 0;
        for s in &stages {
            before.push(total);
            total += s.lag();
        }
        let flag_rings = stages
            .iter()
            .map(|s| vec![Provenance::Missing; if s.lag() == 0 { 0 } else { (s.lag() + 1) * width }])
            .collect();
        Ok(OnlinePipeline {
            stages,
            points,
            values: vec![0.0; width],
            scratch: vec![0.0; width],
            flags: vec![Provenance::Missing; width],
            stage_flags: vec![Provenance::Missing; width],
            clock: FrameClock::new(),
            lookahead: total,
            before,
            times: vec![0; total + 1],
            confidences: vec![1.0; (total + 1) * points],
            has_confidence: vec![false; total + 1],
            flag_rings,
            accepted: 0,
            output_t_ns: None,
        })
    }

    /// Runs the pipeline over a whole recording.
    ///
    /// The input's provenance flags are the starting point (a freshly read file: measured or missing); each
    /// stage's flags combine with them as [`combine`] documents.
    ///
    /// # Errors
    /// [`PipelineError`] if the motion has no rate, a parameter does not fit it, or an offline stage fails.
    pub fn run_offline(&self, motion: &Motion) -> Result<Refined, PipelineError> {
        let layout = StreamLayout::of(motion)?;
        let built = self.build(&layout)?;
        let mut out = motion.clone();
        let mut report = Report::default();
        let width = motion.points() * 3;
        let mut stage_out = vec![0.0; width];
        let mut stage_flags = vec![Provenance::Missing; width];
        for (stage, (kind, built)) in built.into_iter().enumerate() {
            let started = Instant::now();
            let mut counters = StageCounters::default();
            let mut stale = 0;
            match built {
                Built::Causal(mut s) => {
                    run_causal(&mut *s, &mut out, &mut stage_out, &mut stage_flags);
                    stale = s.stale_timestamps();
                }
                Built::Offline(mut s) => s.apply(&mut out, &mut counters)?,
            }
            report.stages.push(StageReport {
                stage,
                kind,
                seconds: started.elapsed().as_secs_f64(),
                short_segments: counters.short_segments,
                stale_timestamps: stale,
                rejected: out
                    .provenance()
                    .iter()
                    .filter(|&&f| f == Provenance::Rejected)
                    .count(),
            });
        }
        report.finish(motion, &out);
        Ok(Refined { motion: out, report })
    }
}

/// Runs a causal stage over every frame of `motion` in place, combining flags.
fn run_causal(stage: &mut dyn CausalStage, motion: &mut Motion, out: &mut [f64], flags: &mut [Provenance]) {
    let points = motion.points();
    let width = points * 3;
    let confidence = motion.confidence().map(<[f64]>::to_vec);
    let frames = motion.frames();
    let lag = stage.lag();
    // A lagged stage is stepped `lag` missing frames past the end so the last frames get their output; the
    // extra timestamps continue at the last frame step.
    let ts = motion.timestamps_ns().to_vec();
    let step_ns = if frames >= 2 {
        ts[frames - 1] - ts[frames - 2]
    } else {
        1
    };
    let missing = vec![f64::NAN; width];
    for s in 0..frames + lag {
        let (t_ns, input, conf) = if s < frames {
            let conf = confidence.as_deref().map(|c| &c[s * points..(s + 1) * points]);
            (ts[s], motion.frame(s).to_vec(), conf)
        } else {
            let extra = i64::try_from(s + 1 - frames).unwrap_or(i64::MAX);
            (
                ts[frames - 1].saturating_add(step_ns.saturating_mul(extra)),
                missing.clone(),
                None,
            )
        };
        stage.step(t_ns, &input, conf, out, flags);
        if s < lag {
            continue;
        }
        let t = s - lag;
        let (pos, prov) = motion.positions_and_provenance_mut();
        pos[t * width..(t + 1) * width].copy_from_slice(out);
        for (p, &f) in prov[t * width..(t + 1) * width].iter_mut().zip(flags.iter()) {
            *p = combine(*p, f);
        }
    }
}

/// The flag of a raw input coordinate: missing for `NaN`, measured otherwise.
fn input_flag(v: f64) -> Provenance {
    if v.is_nan() {
        Provenance::Missing
    } else {
        Provenance::Measured
    }
}

/// A pipeline built for one stream, stepped frame by frame. Holds preallocated buffers: [`OnlinePipeline::update`]
/// does not allocate.
pub struct OnlinePipeline {
    stages: Vec<Box<dyn CausalStage>>,
    points: usize,
    values: Vec<f64>,
    scratch: Vec<f64>,
    flags: Vec<Provenance>,
    stage_flags: Vec<Provenance>,
    clock: FrameClock,
    lookahead: usize,
    /// Per stage: the summed lag of the stages before it.
    before: Vec<usize>,
    /// Ring of the last `lookahead + 1` accepted timestamps, indexed by accepted-frame count.
    times: Vec<i64>,
    /// Ring of their confidences (`points` each) and whether they had one.
    confidences: Vec<f64>,
    has_confidence: Vec<bool>,
    /// Per lagged stage: ring of the `lag + 1` flag frames that entered it.
    flag_rings: Vec<Vec<Provenance>>,
    /// Frames whose timestamp advanced.
    accepted: usize,
    output_t_ns: Option<i64>,
}

impl core::fmt::Debug for OnlinePipeline {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("OnlinePipeline")
            .field("stages", &self.stages.len())
            .field("points", &self.points)
            .field("lookahead", &self.lookahead)
            .finish_non_exhaustive()
    }
}

impl OnlinePipeline {
    /// Feeds one frame (`J * 3` coordinates, `NaN` = missing) taken at `t_ns`, with optional per-point
    /// confidence (`J` values in `(0, 1]`), and returns the refined frame and one flag per coordinate.
    ///
    /// With a look-ahead of `L` frames the returned frame is the one received `L` frames earlier (its
    /// timestamp is [`OnlinePipeline::output_t_ns`]); the first `L` calls return `NaN` flagged missing.
    ///
    /// A timestamp that does not advance is passed to the stages, which return their previous outputs, and is
    /// counted ([`OnlinePipeline::stale_timestamps`]).
    ///
    /// # Panics
    /// If `frame` does not hold `J * 3` values or `confidence` does not hold `J` (a caller bug).
    #[track_caller]
    pub fn update(
        &mut self,
        t_ns: i64,
        frame: &[f64],
        confidence: Option<&[f64]>,
    ) -> (&[f64], &[Provenance]) {
        assert_eq!(
            frame.len(),
            self.points * 3,
            "OnlinePipeline::update: frame of {} values for {} points",
            frame.len(),
            self.points
        );
        if let Some(c) = confidence {
            assert_eq!(
                c.len(),
                self.points,
                "OnlinePipeline::update: {} confidences for {} points",
                c.len(),
                self.points
            );
        }
        let stale = matches!(self.clock.tick(t_ns), Tick::Stale);
        let (points, width, cap) = (self.points, self.points * 3, self.times.len());
        if !stale {
            let slot = self.accepted % cap;
            self.times[slot] = t_ns;
            self.has_confidence[slot] = confidence.is_some();
            if let Some(c) = confidence {
                self.confidences[slot * points..(slot + 1) * points].copy_from_slice(c);
            }
            self.accepted += 1;
        }
        self.values.copy_from_slice(frame);
        for (f, &v) in self.flags.iter_mut().zip(frame) {
            *f = input_flag(v);
        }
        let mut live = true;
        for (i, stage) in self.stages.iter_mut().enumerate() {
            let k = self.before[i];
            // Stage i sees the frame `k` accepted frames back, with that frame's timestamp and confidence.
            let (ts, conf) = if k == 0 {
                (t_ns, confidence)
            } else if self.accepted > k {
                let slot = (self.accepted - 1 - k) % cap;
                let conf =
                    self.has_confidence[slot].then(|| &self.confidences[slot * points..(slot + 1) * points]);
                (self.times[slot], conf)
            } else {
                live = false;
                break;
            };
            stage.step(ts, &self.values, conf, &mut self.scratch, &mut self.stage_flags);
            let lag = stage.lag();
            if lag == 0 {
                for (f, &s) in self.flags.iter_mut().zip(&self.stage_flags) {
                    *f = combine(*f, s);
                }
            } else {
                // The output describes the frame `lag` frames before the one that entered: combine with the
                // flags that frame entered with.
                let ring = &mut self.flag_rings[i];
                let reached = self.accepted - k;
                if !stale {
                    let slot = (reached - 1) % (lag + 1);
                    ring[slot * width..(slot + 1) * width].copy_from_slice(&self.flags);
                }
                if reached > lag {
                    let slot = (reached - 1 - lag) % (lag + 1);
                    for (f, (&old, &s)) in self.flags.iter_mut().zip(
                        ring[slot * width..(slot + 1) * width]
                            .iter()
                            .zip(&self.stage_flags),
                    ) {
                        *f = combine(old, s);
                    }
                } else {
                    self.flags.fill(Provenance::Missing);
                }
            }
            core::mem::swap(&mut self.values, &mut self.scratch);
        }
        let total = self.lookahead;
        if live && self.accepted > total {
            self.output_t_ns = Some(self.times[(self.accepted - 1 - total) % cap]);
        } else {
            self.values.fill(f64::NAN);
            self.flags.fill(Provenance::Missing);
            self.output_t_ns = None;
        }
        (&self.values, &self.flags)
    }

    /// The last output frame and its flags.
    pub fn output(&self) -> (&[f64], &[Provenance]) {
        (&self.values, &self.flags)
    }

    /// Number of points per frame.
    pub const fn points(&self) -> usize {
        self.points
    }

    /// How many frames each output lags its input (0 for causal pipelines, the sum of the `fixed_lag` stages'
    /// lags otherwise).
    pub const fn lookahead_frames(&self) -> usize {
        self.lookahead
    }

    /// Timestamp of the frame the last output describes: the input's own for a causal pipeline, the one
    /// `lookahead_frames` accepted frames earlier otherwise (`None` while fewer frames have arrived).
    pub const fn output_t_ns(&self) -> Option<i64> {
        self.output_t_ns
    }

    /// Frames whose timestamp did not advance.
    pub const fn stale_timestamps(&self) -> u64 {
        self.clock.stale()
    }

    /// Clears every stage's state, as if no frame had been seen (the stale counter is kept).
    pub fn reset(&mut self) {
        self.stages.iter_mut().for_each(|s| s.reset());
        self.clock.reset();
        self.accepted = 0;
        self.output_t_ns = None;
    }
}

/// The output of [`Pipeline::run_offline`]: the refined motion (with a provenance flag per coordinate) and a
/// report.
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    /// The refined recording; [`Motion::provenance`] says where every coordinate came from.
    pub motion: Motion,
    /// What the pipeline did.
    pub report: Report,
}

/// What one stage did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageReport {
    /// Index of the stage.
    pub stage: usize,
    /// Its kind.
    pub kind: &'static str,
    /// Wall time it took, in seconds (informative, not a benchmark).
    pub seconds: f64,
    /// Segments too short for the stage, left as they were.
    pub short_segments: usize,
    /// Samples whose timestamp did not advance.
    pub stale_timestamps: u64,
    /// Coordinates flagged rejected after this stage.
    pub rejected: usize,
}

/// What a pipeline run did to a recording.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Report {
    /// Frames.
    pub frames: usize,
    /// Points.
    pub points: usize,
    /// Missing runs of the input (per point) that have a value at every frame of the output.
    pub gaps_filled: usize,
    /// Missing runs of the input that still miss at least one frame in the output.
    pub gaps_unfilled: usize,
    /// Longest missing run left in the output, in frames.
    pub longest_unfilled: usize,
    /// Segments too short for a stage, summed over stages.
    pub short_segments: usize,
    /// Coordinates flagged rejected in the output.
    pub rejections: usize,
    /// Samples whose timestamp did not advance, summed over stages.
    pub stale_timestamps: u64,
    /// Missing coordinates in the input.
    pub input_missing: usize,
    /// Output coordinates per flag, in [`Provenance::ALL`] order.
    pub flag_counts: [usize; 6],
    /// One entry per stage.
    pub stages: Vec<StageReport>,
}

impl Report {
    fn finish(&mut self, input: &Motion, output: &Motion) {
        self.frames = input.frames();
        self.points = input.points();
        self.input_missing = input.positions().iter().filter(|v| v.is_nan()).count();
        for f in output.provenance() {
            self.flag_counts[usize::from(f.code())] += 1;
        }
        self.rejections = self.flag_counts[usize::from(Provenance::Rejected.code())];
        self.short_segments = self.stages.iter().map(|s| s.short_segments).sum();
        self.stale_timestamps = self.stages.iter().map(|s| s.stale_timestamps).sum();
        for gaps in input.gaps() {
            for run in &gaps.runs {
                let left = (run.start..run.start + run.len)
                    .filter(|&t| output.is_missing(t, gaps.point))
                    .count();
                if left == 0 {
                    self.gaps_filled += 1;
                } else {
                    self.gaps_unfilled += 1;
                }
            }
        }
        self.longest_unfilled = output
            .gaps()
            .iter()
            .map(crate::PointGaps::longest)
            .max()
            .unwrap_or(0);
    }

    /// Output coordinates flagged `flag`.
    pub const fn count(&self, flag: Provenance) -> usize {
        self.flag_counts[flag.code() as usize]
    }
}
