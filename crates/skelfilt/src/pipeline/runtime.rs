//! Built stages: causal ones stepped frame by frame (online and offline alike), offline ones over a whole
//! [`Motion`].

use skelfilt_filters::{PointFilter, PointSample, Provenance, ScalarFilter};

use super::PipelineError;
use crate::Motion;

/// How a stage's flag combines with the flag its input already carried.
///
/// A stage that only smooths (its flag is `measured` or `filtered`) keeps a made-up origin of its input
/// (`filled`, `predicted`, `rejected`): smoothing a filled value does not make it measured. A stage that passes
/// its input through (`measured`: a pass-through Kalman, a bone projection that leaves a point alone) keeps the
/// input's flag: passing a filtered value on does not make it measured. A stage that makes a value up or loses
/// it sets its own flag.
///
/// ```text
/// stage flag          input flag                    result
/// missing             any                           missing
/// filled | predicted  any                           stage flag
///   | rejected
/// measured | filtered filled | predicted | rejected input flag
/// measured            filtered                      filtered
/// measured | filtered measured | missing            stage flag
/// filtered            filtered                      filtered
/// ```
#[inline]
pub fn combine(input: Provenance, stage: Provenance) -> Provenance {
    match stage {
        Provenance::Measured | Provenance::Filtered => {
            if input.is_made_up() || input == Provenance::Filtered {
                input
            } else {
                stage
            }
        }
        Provenance::Filled | Provenance::Predicted | Provenance::Rejected | Provenance::Missing => stage,
    }
}

/// A stage run frame by frame. Stepping never allocates.
pub(crate) trait CausalStage: Send {
    /// Steps one frame (`J * 3` coordinates, `NaN` = missing) with optional per-point confidence (`J` values),
    /// writing the stage's output and the stage's own flags (combined with the input's by the caller).
    fn step(
        &mut self,
        t_ns: i64,
        input: &[f64],
        confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    );

    /// Clears the state.
    fn reset(&mut self);

    /// Samples ignored because their timestamp did not advance, over all channels.
    fn stale_timestamps(&self) -> u64;

    /// Frames by which the output lags the input (a fixed-lag smoother's `L`; 0 for filters).
    fn lag(&self) -> usize {
        0
    }
}

/// A stage that needs the whole recording.
pub(crate) trait OfflineStage: Send {
    /// Replaces the motion's positions and combines its flags with the stage's.
    ///
    /// # Errors
    /// [`PipelineError`] for a data problem the stage cannot handle.
    fn apply(&mut self, motion: &mut Motion, report: &mut StageCounters) -> Result<(), PipelineError>;
}

/// Counters a stage adds to while it runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct StageCounters {
    /// Segments too short for the stage, left as they were.
    pub short_segments: usize,
}

/// A built stage.
pub(crate) enum Built {
    /// Runs frame by frame.
    Causal(Box<dyn CausalStage>),
    /// Needs the whole recording.
    Offline(Box<dyn OfflineStage>),
}

/// One [`ScalarFilter`] per channel (`J * 3`), possibly with different parameters per point.
pub(crate) struct ScalarStage<F> {
    filters: Vec<F>,
}

impl<F: ScalarFilter + Send> ScalarStage<F> {
    /// `make(j)` for each of the three axes of every point `j`.
    pub(crate) fn per_point<E>(
        points: usize,
        mut make: impl FnMut(usize) -> Result<F, E>,
    ) -> Result<Self, E> {
        let mut filters = Vec::with_capacity(points * 3);
        for j in 0..points {
            for _ in 0..3 {
                filters.push(make(j)?);
            }
        }
        Ok(Self { filters })
    }
}

impl<F: ScalarFilter + Send> CausalStage for ScalarStage<F> {
    #[inline]
    fn step(
        &mut self,
        t_ns: i64,
        input: &[f64],
        _confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        for (((f, &x), y), fl) in self.filters.iter_mut().zip(input).zip(output).zip(flags) {
            let s = f.step(t_ns, x);
            *y = s.value;
            *fl = s.flag;
        }
    }

    fn reset(&mut self) {
        self.filters.iter_mut().for_each(ScalarFilter::reset);
    }

    fn stale_timestamps(&self) -> u64 {
        self.filters.iter().map(ScalarFilter::stale_timestamps).sum()
    }
}

/// Steps one [`PointFilter`] per point over a frame (`J * 3` coordinates), feeding each the point's confidence
/// (1 when the source has none); `write_flags(filter, sample, point_flags)` writes the point's three flags.
#[inline]
pub(crate) fn step_points<F: PointFilter>(
    filters: &mut [F],
    t_ns: i64,
    input: &[f64],
    confidence: Option<&[f64]>,
    output: &mut [f64],
    flags: &mut [Provenance],
    mut write_flags: impl FnMut(&F, &PointSample, &mut [Provenance]),
) {
    for (j, f) in filters.iter_mut().enumerate() {
        let i = j * 3;
        let c = confidence.map_or(1.0, |c| c[j]);
        let s = f.step(t_ns, [input[i], input[i + 1], input[i + 2]], c);
        output[i..i + 3].copy_from_slice(&s.xyz);
        write_flags(f, &s, &mut flags[i..i + 3]);
    }
}

/// One [`PointFilter`] per point, fed the point's confidence (1 when the source has none).
pub(crate) struct PointStage<F> {
    filters: Vec<F>,
    lag: usize,
}

impl<F: PointFilter + Send> PointStage<F> {
    /// `make(j)` for every point `j`.
    pub(crate) fn per_point<E>(points: usize, make: impl FnMut(usize) -> Result<F, E>) -> Result<Self, E> {
        Ok(Self {
            filters: (0..points).map(make).collect::<Result<_, _>>()?,
            lag: 0,
        })
    }

    /// The same stage, declaring that its output lags its input by `lag` frames.
    pub(crate) const fn with_lag(mut self, lag: usize) -> Self {
        self.lag = lag;
        self
    }
}

impl<F: PointFilter + Send> CausalStage for PointStage<F> {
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
            |_, s, f| {
                f.fill(s.flag);
            },
        );
    }

    fn reset(&mut self) {
        self.filters.iter_mut().for_each(PointFilter::reset);
    }

    fn stale_timestamps(&self) -> u64 {
        self.filters.iter().map(PointFilter::stale_timestamps).sum()
    }

    fn lag(&self) -> usize {
        self.lag
    }
}

/// An estimator from one frame to one frame (`J * 3` coordinates and their flags), the body of a
/// [`FrameStage`]. (The frame estimators are the low-rank stages, so both exist with that feature only.)
#[cfg(feature = "lowrank")]
pub(crate) trait FrameEstimator: Send {
    /// Writes the estimate of the frame `input` (`NaN` = missing) at time `t_ns` (later than the previous
    /// frame's) and one flag per coordinate.
    fn estimate(&mut self, t_ns: i64, input: &[f64], output: &mut [f64], flags: &mut [Provenance]);

    /// Clears the state.
    fn reset(&mut self);

    /// Frames by which the output lags the input.
    fn lag(&self) -> usize {
        0
    }
}

/// A [`FrameEstimator`] as a causal stage: a timestamp that does not advance returns the previous output and
/// is counted, as every causal filter does.
#[cfg(feature = "lowrank")]
pub(crate) struct FrameStage<E> {
    estimator: E,
    last_t_ns: Option<i64>,
    output: Vec<f64>,
    flags: Vec<Provenance>,
    stale: u64,
}

#[cfg(feature = "lowrank")]
impl<E: FrameEstimator> FrameStage<E> {
    /// The stage over frames of `cols` coordinates.
    pub(crate) fn new(estimator: E, cols: usize) -> Self {
        Self {
            estimator,
            last_t_ns: None,
            output: vec![f64::NAN; cols],
            flags: vec![Provenance::Missing; cols],
            stale: 0,
        }
    }
}

#[cfg(feature = "lowrank")]
impl<E: FrameEstimator> CausalStage for FrameStage<E> {
    #[inline]
    fn step(
        &mut self,
        t_ns: i64,
        input: &[f64],
        _confidence: Option<&[f64]>,
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        if self.last_t_ns.is_some_and(|last| t_ns <= last) {
            self.stale += 1;
        } else {
            self.last_t_ns = Some(t_ns);
            self.estimator
                .estimate(t_ns, input, &mut self.output, &mut self.flags);
        }
        output.copy_from_slice(&self.output);
        flags.copy_from_slice(&self.flags);
    }

    fn reset(&mut self) {
        self.estimator.reset();
        self.last_t_ns = None;
        self.output.fill(f64::NAN);
        self.flags.fill(Provenance::Missing);
    }

    fn stale_timestamps(&self) -> u64 {
        self.stale
    }

    fn lag(&self) -> usize {
        self.estimator.lag()
    }
}

#[cfg(test)]
mod tests {
    use super::{Provenance as P, combine};

    #[test]
    fn smoothing_keeps_made_up_origins() {
        assert_eq!(combine(P::Filled, P::Filtered), P::Filled);
        assert_eq!(combine(P::Predicted, P::Measured), P::Predicted);
        assert_eq!(combine(P::Measured, P::Filtered), P::Filtered);
        assert_eq!(combine(P::Filtered, P::Measured), P::Filtered);
        assert_eq!(combine(P::Measured, P::Measured), P::Measured);
        assert_eq!(combine(P::Missing, P::Filled), P::Filled);
        assert_eq!(combine(P::Filled, P::Missing), P::Missing);
        assert_eq!(combine(P::Filtered, P::Rejected), P::Rejected);
    }
}
