//! Per-stream state: one refiner per stream id, created on first sight, dropped after silence; frame checks.
//!
//! A [`StreamTable`] turns [`RawFrame`]s into [`RefinedFrame`]s. Every frame is checked before it touches any
//! state: a bad frame is rejected with a [`Reject`] reason, counted on its stream, and leaves the stream's
//! filter state exactly as it was. Processing an accepted frame does not allocate: each stream's buffers are
//! sized when the stream's layout is fixed by its first good frame.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use skelfilt::Units;
use skelfilt::pipeline::{Lookahead, OnlinePipeline, Pipeline, PipelineError, StreamLayout};
use skelfilt_filters::{Bank, Provenance, ScalarFilter};

use crate::wire::{MAX_POINTS, MAX_STATS_STREAMS, REJECT_KINDS, RawFrame, RefinedFrame, StreamStats};

/// Smallest confidence handed to a refiner; a wire confidence of 0 becomes this.
pub const MIN_CONFIDENCE: f64 = 1e-6;

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// `point_count` is 0 or above [`MAX_POINTS`].
    PointCount = 0,
    /// `point_count` differs from the stream's first frame.
    LayoutChange = 1,
    /// `seq` or `t_ns` does not increase over the stream's previous accepted frame.
    NotIncreasing = 2,
    /// A coordinate is infinite, or a confidence is infinite or outside `[0, 1]`.
    NonFinite = 3,
    /// A coordinate's magnitude exceeds the configured `coordinate_bound`.
    OutOfBounds = 4,
    /// The refiner could not be built for the stream's layout.
    Refiner = 5,
    /// A new stream id arrived while `max_streams` streams were held (counted globally).
    StreamLimit = 6,
}

impl Reject {
    /// The reasons counted per stream, in index order (`reason as usize`).
    pub const PER_STREAM: [Self; REJECT_KINDS] = [
        Self::PointCount,
        Self::LayoutChange,
        Self::NotIncreasing,
        Self::NonFinite,
        Self::OutOfBounds,
        Self::Refiner,
    ];

    /// Short name used in logs and `skelfilt stats`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::PointCount => "point_count",
            Self::LayoutChange => "layout_change",
            Self::NotIncreasing => "not_increasing",
            Self::NonFinite => "non_finite",
            Self::OutOfBounds => "out_of_bounds",
            Self::Refiner => "refiner",
            Self::StreamLimit => "stream_limit",
        }
    }
}

impl core::fmt::Display for Reject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// A causal, online refiner of one stream: one frame in, one refined frame out.
///
/// The daemon holds one per stream. `xyz` has `3 * points` values (`NaN` = missing), `confidence` (when the
/// source gives one) one value per point in `[0, 1]`. The returned slices have `3 * points` entries each and
/// stay valid until the next call.
pub trait FrameRefiner {
    /// Refines one frame captured at `t_ns`.
    fn refine(&mut self, t_ns: i64, xyz: &[f64], confidence: Option<&[f64]>) -> (&[f64], &[Provenance]);

    /// Frames by which the refined output lags the input (a fixed-lag smoother's look-ahead; 0 for filters):
    /// the output of `refine` describes the frame received that many calls earlier.
    fn lookahead(&self) -> usize {
        0
    }
}

/// Builds a [`FrameRefiner`] for a stream once its point count is known.
pub trait RefinerFactory {
    /// The refiner built.
    type Refiner: FrameRefiner;
    /// Why a refiner could not be built.
    type Error: core::fmt::Display;

    /// A fresh refiner for frames of `points` points.
    ///
    /// # Errors
    /// When the configuration cannot handle `points` points.
    fn build(&self, points: usize) -> Result<Self::Refiner, Self::Error>;
}

/// A [`FrameRefiner`] running one scalar filter per coordinate (a [`Bank`] of copies of one filter).
#[derive(Debug, Clone)]
pub struct BankRefiner<F> {
    bank: Bank<F, Vec<F>>,
    output: Vec<f64>,
    flags: Vec<Provenance>,
}

impl<F: ScalarFilter + Clone> BankRefiner<F> {
    /// `3 * points` copies of `filter`.
    pub fn new(points: usize, filter: &F) -> Self {
        Self {
            bank: Bank::uniform(points, filter),
            output: vec![f64::NAN; 3 * points],
            flags: vec![Provenance::Missing; 3 * points],
        }
    }
}

impl<F: ScalarFilter> FrameRefiner for BankRefiner<F> {
    fn refine(&mut self, t_ns: i64, xyz: &[f64], _confidence: Option<&[f64]>) -> (&[f64], &[Provenance]) {
        self.bank.step_frame(t_ns, xyz, &mut self.output, &mut self.flags);
        (&self.output, &self.flags)
    }
}

/// A [`RefinerFactory`] of [`BankRefiner`]s over copies of one scalar filter.
#[derive(Debug, Clone)]
pub struct BankFactory<F>(pub F);

impl<F: ScalarFilter + Clone> RefinerFactory for BankFactory<F> {
    type Refiner = BankRefiner<F>;
    type Error = core::convert::Infallible;

    fn build(&self, points: usize) -> Result<Self::Refiner, Self::Error> {
        Ok(BankRefiner::new(points, &self.0))
    }
}

impl FrameRefiner for OnlinePipeline {
    fn refine(&mut self, t_ns: i64, xyz: &[f64], confidence: Option<&[f64]>) -> (&[f64], &[Provenance]) {
        self.update(t_ns, xyz, confidence)
    }

    fn lookahead(&self) -> usize {
        self.lookahead_frames()
    }
}

/// Builds an [`OnlinePipeline`] per stream from one [`Pipeline`] and the nominal stream layout.
#[derive(Debug, Clone)]
pub struct PipelineFactory {
    pipeline: Pipeline,
    rate_hz: f64,
    units: Units,
    names: Vec<String>,
}

impl PipelineFactory {
    /// A factory running `pipeline` on streams of nominal rate `rate_hz` in `units`. A stream with
    /// `names.len()` points gets those names (for per-point overrides); other streams get `p0, p1, ...`.
    ///
    /// # Errors
    /// [`PipelineError::OfflineOnly`] if the pipeline needs look-ahead the daemon cannot give.
    pub fn new(
        pipeline: Pipeline,
        rate_hz: f64,
        units: Units,
        names: Vec<String>,
    ) -> Result<Self, PipelineError> {
        if let Lookahead::Offline { stage, kind, reason } = pipeline.lookahead() {
            return Err(PipelineError::OfflineOnly { stage, kind, reason });
        }
        Ok(Self {
            pipeline,
            rate_hz,
            units,
            names,
        })
    }

    /// The layout a stream of `points` points is built for.
    pub fn layout(&self, points: usize) -> StreamLayout {
        let names = if self.names.len() == points {
            self.names.clone()
        } else {
            (0..points).map(|j| format!("p{j}")).collect()
        };
        StreamLayout::new(names, self.rate_hz, self.units)
    }
}

impl RefinerFactory for PipelineFactory {
    type Refiner = OnlinePipeline;
    type Error = PipelineError;

    fn build(&self, points: usize) -> Result<Self::Refiner, Self::Error> {
        self.pipeline.online(&self.layout(points))
    }
}

/// Limits a [`StreamTable`] enforces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamLimits {
    /// Most streams held at once (at most [`MAX_STATS_STREAMS`]).
    pub max_streams: usize,
    /// A stream silent for longer than this is dropped (its next frame starts a fresh state).
    pub stream_timeout: Duration,
    /// Largest accepted coordinate magnitude.
    pub coordinate_bound: f32,
}

impl Default for StreamLimits {
    fn default() -> Self {
        Self {
            max_streams: MAX_STATS_STREAMS,
            stream_timeout: Duration::from_secs(2),
            coordinate_bound: 1.0e6,
        }
    }
}

/// Totals over all streams, including expired ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Totals {
    /// Frames received.
    pub frames_in: u64,
    /// Frames accepted and refined.
    pub frames_out: u64,
    /// Rejected frames by per-stream reason.
    pub rejected: [u64; REJECT_KINDS],
    /// Frames dropped by the stream limit.
    pub rejected_stream_limit: u64,
    /// Skipped sequence numbers.
    pub seq_gaps: u64,
    /// Streams created.
    pub streams_created: u64,
    /// Streams dropped after silence.
    pub streams_expired: u64,
}

struct Stream<R> {
    stats: StreamStats,
    refiner: Option<R>,
    last_t_ns: Option<i64>,
    last_seq: Option<u64>,
    last_seen: Instant,
    input: Vec<f64>,
    confidence: Vec<f64>,
    // With a look-ahead of `L` frames: the sequence number, timestamp and confidence of the last `L` accepted
    // frames, oldest first (the refined output describes the oldest); capacity `L + 1`, so it never grows.
    delayed: VecDeque<(u64, i64, [f32; MAX_POINTS])>,
}

/// One refiner state per stream id.
pub struct StreamTable<F: RefinerFactory> {
    factory: F,
    limits: StreamLimits,
    streams: Vec<Stream<F::Refiner>>,
    totals: Totals,
}

impl<F: RefinerFactory> core::fmt::Debug for StreamTable<F> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("StreamTable")
            .field("limits", &self.limits)
            .field("streams", &self.streams.len())
            .field("totals", &self.totals)
            .finish_non_exhaustive()
    }
}

impl<F: RefinerFactory> StreamTable<F> {
    /// An empty table. `limits.max_streams` is clamped to [`MAX_STATS_STREAMS`].
    pub fn new(factory: F, mut limits: StreamLimits) -> Self {
        limits.max_streams = limits.max_streams.clamp(1, MAX_STATS_STREAMS);
        Self {
            factory,
            streams: Vec::with_capacity(limits.max_streams),
            limits,
            totals: Totals::default(),
        }
    }

    /// Streams currently held.
    pub fn len(&self) -> usize {
        self.streams.len()
    }

    /// `true` when no stream is held.
    pub fn is_empty(&self) -> bool {
        self.streams.is_empty()
    }

    /// Totals over all streams since construction.
    pub const fn totals(&self) -> &Totals {
        &self.totals
    }

    /// Counters of the streams currently held.
    pub fn stream_stats(&self) -> impl Iterator<Item = &StreamStats> {
        self.streams.iter().map(|s| &s.stats)
    }

    /// Checks `frame`, refines it with its stream's state and fills `out` (all fields but `processing_ns` and
    /// `daemon_seq`). `now` is the receive time, used for silence expiry. Returns whether `out` holds a refined
    /// frame to publish: a refiner with a look-ahead of `L` frames (a fixed-lag smoother) outputs the frame
    /// received `L` frames earlier, with that frame's `seq`, `t_ns` and confidence, and nothing for a stream's
    /// first `L` frames.
    ///
    /// # Errors
    /// The [`Reject`] reason for a bad frame; it is counted and no state changes.
    pub fn process(
        &mut self,
        frame: &RawFrame,
        now: Instant,
        out: &mut RefinedFrame,
    ) -> Result<bool, Reject> {
        self.totals.frames_in += 1;
        let Some(index) = self.find_or_insert(frame.stream_id, now) else {
            self.totals.rejected_stream_limit += 1;
            return Err(Reject::StreamLimit);
        };
        let stream = &mut self.streams[index];
        stream.last_seen = now;
        stream.stats.frames_in += 1;
        match check(stream, frame, self.limits.coordinate_bound, &self.factory) {
            Ok(()) => {}
            Err(reason) => {
                stream.stats.rejected[reason as usize] += 1;
                self.totals.rejected[reason as usize] += 1;
                return Err(reason);
            }
        }
        if let Some(last) = stream.last_seq {
            let gap = frame.seq - last - 1;
            stream.stats.seq_gaps += gap;
            self.totals.seq_gaps += gap;
        }
        stream.last_seq = Some(frame.seq);
        stream.last_t_ns = Some(frame.t_ns);
        stream.stats.last_seq = frame.seq;

        let points = frame.point_count as usize;
        let mut any_confidence = false;
        for (dst, &src) in stream.input.iter_mut().zip(&frame.xyz[..3 * points]) {
            *dst = f64::from(src);
        }
        for (dst, &src) in stream.confidence.iter_mut().zip(&frame.confidence[..points]) {
            any_confidence |= !src.is_nan();
            // The pipeline takes confidence in (0, 1]: "none given" is full trust, 0 the least trust it takes.
            *dst = if src.is_nan() {
                1.0
            } else {
                f64::from(src).max(MIN_CONFIDENCE)
            };
        }
        let Some(refiner) = stream.refiner.as_mut() else {
            // check() builds the refiner before it accepts a frame; this arm is not reached.
            return Err(Reject::Refiner);
        };
        let confidence = any_confidence.then_some(stream.confidence.as_slice());
        let lag = refiner.lookahead();
        let (values, flags) = refiner.refine(frame.t_ns, &stream.input, confidence);
        // A look-ahead of `L` frames: the output describes the frame received `L` frames ago, published with
        // its header; nothing is published until `L` frames have arrived.
        let (seq, t_ns, source_confidence) = if lag == 0 {
            (frame.seq, frame.t_ns, frame.confidence)
        } else {
            stream
                .delayed
                .push_back((frame.seq, frame.t_ns, frame.confidence));
            if stream.delayed.len() <= lag {
                return Ok(false);
            }
            let Some(oldest) = stream.delayed.pop_front() else {
                return Ok(false);
            };
            oldest
        };

        out.stream_id = frame.stream_id;
        out.point_count = frame.point_count;
        out.seq = seq;
        out.t_ns = t_ns;
        for (dst, &v) in out.xyz.iter_mut().zip(values) {
            #[expect(clippy::cast_possible_truncation, reason = "the wire carries f32 coordinates")]
            let v32 = v as f32;
            *dst = v32;
        }
        out.xyz[3 * points..].fill(f32::NAN);
        out.confidence = source_confidence;
        out.confidence[points..].fill(f32::NAN);
        for (dst, axes) in out.provenance.iter_mut().zip(flags.chunks_exact(3)) {
            *dst = axes
                .iter()
                .map(|f| f.code())
                .max()
                .unwrap_or(Provenance::Missing.code());
        }
        out.provenance[points..].fill(Provenance::Missing.code());
        stream.stats.frames_out += 1;
        self.totals.frames_out += 1;
        Ok(true)
    }

    /// Drops every stream silent for longer than the configured timeout; returns how many were dropped.
    pub fn expire(&mut self, now: Instant) -> usize {
        let timeout = self.limits.stream_timeout;
        let before = self.streams.len();
        self.streams
            .retain(|s| now.saturating_duration_since(s.last_seen) <= timeout);
        let dropped = before - self.streams.len();
        self.totals.streams_expired += dropped as u64;
        dropped
    }

    fn find_or_insert(&mut self, id: u32, now: Instant) -> Option<usize> {
        if let Some(i) = self.streams.iter().position(|s| s.stats.stream_id == id) {
            return Some(i);
        }
        if self.streams.len() >= self.limits.max_streams {
            return None;
        }
        self.streams.push(Stream {
            stats: StreamStats {
                stream_id: id,
                ..StreamStats::default()
            },
            refiner: None,
            last_t_ns: None,
            last_seq: None,
            last_seen: now,
            input: Vec::new(),
            confidence: Vec::new(),
            delayed: VecDeque::new(),
        });
        self.totals.streams_created += 1;
        log::info!("stream {id}: new");
        Some(self.streams.len() - 1)
    }
}

/// Checks one frame against its stream; on the stream's first good frame, fixes the layout and builds the
/// refiner. Changes nothing when it returns an error.
fn check<F: RefinerFactory>(
    stream: &mut Stream<F::Refiner>,
    frame: &RawFrame,
    bound: f32,
    factory: &F,
) -> Result<(), Reject> {
    let points = frame.point_count as usize;
    if points == 0 || points > MAX_POINTS {
        return Err(Reject::PointCount);
    }
    if stream.refiner.is_some() && stream.stats.point_count != frame.point_count {
        return Err(Reject::LayoutChange);
    }
    if stream.last_seq.is_some_and(|s| frame.seq <= s) || stream.last_t_ns.is_some_and(|t| frame.t_ns <= t) {
        return Err(Reject::NotIncreasing);
    }
    let coords = &frame.xyz[..3 * points];
    if coords.iter().any(|v| v.is_infinite())
        || frame.confidence[..points]
            .iter()
            .any(|c| !c.is_nan() && !(0.0..=1.0).contains(c))
    {
        return Err(Reject::NonFinite);
    }
    if coords.iter().any(|v| v.abs() > bound) {
        return Err(Reject::OutOfBounds);
    }
    if stream.refiner.is_none() {
        match factory.build(points) {
            Ok(r) => stream.refiner = Some(r),
            Err(e) => {
                log::warn!(
                    "stream {}: cannot build refiner for {points} points: {e}",
                    frame.stream_id
                );
                return Err(Reject::Refiner);
            }
        }
        stream.stats.point_count = frame.point_count;
        stream.input = vec![f64::NAN; 3 * points];
        stream.confidence = vec![1.0; points];
        let lag = stream.refiner.as_ref().map_or(0, FrameRefiner::lookahead);
        stream.delayed = VecDeque::with_capacity(lag + 1);
        log::info!("stream {}: layout fixed at {points} points", frame.stream_id);
    }
    Ok(())
}
