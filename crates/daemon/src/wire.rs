//! The shared-memory wire format: `#[repr(C)]` frames exchanged over iceoryx2 (see `docs/wire.md`).
//!
//! Every payload is a fixed-size, plain-old-data structure, so C, C++ and Python (`ctypes`, see
//! `examples/python/skelfilt_wire.py`) can share it byte for byte. iceoryx2 matches a service's payload by the
//! type name given with `#[type_name(..)]`, its size and its alignment; the names end in a version (`V1`) that
//! changes with any change of layout.
//!
//! Missing coordinates are `NaN`. A confidence of `NaN` means "the source gives none" for that point.
//!
//! The same bytes are what `skelfilt record` writes into MCAP files: [`RawFrame::encode`] and
//! [`RefinedFrame::encode`] write the in-memory layout in little-endian order, field by field, and the `decode`
//! functions read it back with a clear error for a short buffer.

use core::mem::offset_of;

use iceoryx2::prelude::ZeroCopySend;
use skelfilt::io::wire as layout;
use skelfilt_filters::Provenance;

/// Most points one frame can carry.
pub const MAX_POINTS: usize = layout::MAX_POINTS;
/// Coordinates in one frame's `xyz` array (`3 * MAX_POINTS`).
pub const MAX_COORDS: usize = layout::MAX_COORDS;
/// Most streams in one stats frame.
pub const MAX_STATS_STREAMS: usize = 64;

/// iceoryx2 type name of [`RawFrame`].
pub const RAW_TYPE_NAME: &str = layout::RAW_TYPE_NAME;
/// iceoryx2 type name of [`RefinedFrame`].
pub const REFINED_TYPE_NAME: &str = layout::REFINED_TYPE_NAME;
/// iceoryx2 type name of [`StatsFrame`].
pub const STATS_TYPE_NAME: &str = "SkelfiltStatsV1";

/// A frame that cannot be decoded from bytes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The buffer is not exactly one frame long.
    #[error("{what} needs {expected} bytes, got {got}")]
    Length {
        /// The frame type.
        what: &'static str,
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

/// One skeleton frame as a pose estimator or mocap system publishes it (service `skelfilt/raw`).
///
/// `xyz` holds `point_count` points `[x0, y0, z0, x1, ...]`; entries past `3 * point_count` are ignored.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("SkelfiltRawFrameV1")]
#[repr(C)]
pub struct RawFrame {
    /// Which stream (person, camera, ...) the frame belongs to. Each stream id gets its own filter state.
    pub stream_id: u32,
    /// Points in this frame (`1..=MAX_POINTS`); fixed per stream by its first frame.
    pub point_count: u32,
    /// Per-stream sequence number; must increase. A jump shows frames lost upstream.
    pub seq: u64,
    /// Capture time in nanoseconds (any epoch, per stream); must increase.
    pub t_ns: i64,
    /// Coordinates, point-major; `NaN` = missing.
    pub xyz: [f32; MAX_COORDS],
    /// Per-point confidence in `[0, 1]`; `NaN` = none given.
    pub confidence: [f32; MAX_POINTS],
}

impl Default for RawFrame {
    fn default() -> Self {
        Self {
            stream_id: 0,
            point_count: 0,
            seq: 0,
            t_ns: 0,
            xyz: [f32::NAN; MAX_COORDS],
            confidence: [f32::NAN; MAX_POINTS],
        }
    }
}

/// A refined frame as the daemon publishes it (service `skelfilt/refined`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("SkelfiltRefinedFrameV1")]
#[repr(C)]
pub struct RefinedFrame {
    /// The input frame's stream id.
    pub stream_id: u32,
    /// The input frame's point count.
    pub point_count: u32,
    /// The input frame's sequence number (with a fixed-lag pipeline of look-ahead `L`: that of the input frame
    /// `L` frames back, which this frame describes).
    pub seq: u64,
    /// The input frame's capture time (ns; with a fixed-lag pipeline, that of the frame described).
    pub t_ns: i64,
    /// Time the daemon spent on this frame, from receiving it to handing it to iceoryx2 (ns).
    pub processing_ns: u64,
    /// The daemon's output counter over all streams (from 0 at daemon start): a gap in it seen by a
    /// subscriber is refined frames that subscriber lost (iceoryx2 safe overflow drops the oldest).
    pub daemon_seq: u64,
    /// Refined coordinates; `NaN` where the pipeline could produce no value.
    pub xyz: [f32; MAX_COORDS],
    /// The input confidence, passed through.
    pub confidence: [f32; MAX_POINTS],
    /// One [`Provenance`] code per point: the largest code over its three coordinates (a point with any
    /// missing coordinate is `missing`).
    pub provenance: [u8; MAX_POINTS],
}

impl Default for RefinedFrame {
    fn default() -> Self {
        Self {
            stream_id: 0,
            point_count: 0,
            seq: 0,
            t_ns: 0,
            processing_ns: 0,
            daemon_seq: 0,
            xyz: [f32::NAN; MAX_COORDS],
            confidence: [f32::NAN; MAX_POINTS],
            provenance: [Provenance::Missing.code(); MAX_POINTS],
        }
    }
}

/// Counters of one stream in a [`StatsFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("SkelfiltStreamStatsV1")]
#[repr(C)]
pub struct StreamStats {
    /// The stream id.
    pub stream_id: u32,
    /// Points per frame of this stream.
    pub point_count: u32,
    /// Frames received (accepted or not).
    pub frames_in: u64,
    /// Refined frames published.
    pub frames_out: u64,
    /// Frames rejected, by reason: index `Reject as usize` (see [`crate::streams::Reject`]).
    pub rejected: [u64; REJECT_KINDS],
    /// Sequence numbers skipped (frames lost before the daemon saw them).
    pub seq_gaps: u64,
    /// Last accepted sequence number.
    pub last_seq: u64,
}

/// Number of rejection reasons counted per stream.
pub const REJECT_KINDS: usize = 6;

/// The daemon's counters and latency percentiles (service `skelfilt/stats`), published periodically.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("SkelfiltStatsV1")]
#[repr(C)]
pub struct StatsFrame {
    /// Wall-clock time of this report (ns since the Unix epoch).
    pub wall_ns: i64,
    /// Time since the daemon started (ns).
    pub uptime_ns: u64,
    /// Process id of the daemon.
    pub pid: u32,
    /// Streams currently held.
    pub streams_active: u32,
    /// Frames received over all streams.
    pub frames_in: u64,
    /// Refined frames published.
    pub frames_out: u64,
    /// Frames rejected over all streams, by reason (index `Reject as usize`).
    pub rejected: [u64; REJECT_KINDS],
    /// Frames dropped because `max_streams` streams were already held.
    pub rejected_stream_limit: u64,
    /// Sequence numbers skipped over all streams.
    pub seq_gaps: u64,
    /// Streams created since start.
    pub streams_created: u64,
    /// Streams dropped after silence.
    pub streams_expired: u64,
    /// Refined frames that could not be published (loan or send failed).
    pub publish_errors: u64,
    /// Processing latency samples in the percentiles below.
    pub latency_count: u64,
    /// Median processing time (ns).
    pub latency_p50_ns: u64,
    /// 90th percentile processing time (ns).
    pub latency_p90_ns: u64,
    /// 99th percentile processing time (ns).
    pub latency_p99_ns: u64,
    /// 99.9th percentile processing time (ns).
    pub latency_p999_ns: u64,
    /// Longest processing time (ns).
    pub latency_max_ns: u64,
    /// Resident memory of the daemon (bytes, from `/proc/self/statm`; 0 where unknown).
    pub rss_bytes: u64,
    /// Entries of `streams` in use.
    pub stream_count: u32,
    /// Padding; always 0.
    pub reserved: u32,
    /// Per-stream counters, the first `stream_count` valid.
    pub streams: [StreamStats; MAX_STATS_STREAMS],
}

impl Default for StatsFrame {
    fn default() -> Self {
        Self {
            wall_ns: 0,
            uptime_ns: 0,
            pid: 0,
            streams_active: 0,
            frames_in: 0,
            frames_out: 0,
            rejected: [0; REJECT_KINDS],
            rejected_stream_limit: 0,
            seq_gaps: 0,
            streams_created: 0,
            streams_expired: 0,
            publish_errors: 0,
            latency_count: 0,
            latency_p50_ns: 0,
            latency_p90_ns: 0,
            latency_p99_ns: 0,
            latency_p999_ns: 0,
            latency_max_ns: 0,
            rss_bytes: 0,
            stream_count: 0,
            reserved: 0,
            streams: [StreamStats::default(); MAX_STATS_STREAMS],
        }
    }
}

impl StatsFrame {
    /// The valid per-stream entries.
    pub fn streams(&self) -> &[StreamStats] {
        let n = (self.stream_count as usize).min(MAX_STATS_STREAMS);
        &self.streams[..n]
    }
}

/// Little-endian writer of the wire layout.
struct Enc<'a>(&'a mut Vec<u8>);

impl Enc<'_> {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i64(&mut self, v: i64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

/// Little-endian reader of the wire layout; the caller checked the length.
struct Dec<'a>(&'a [u8]);

impl Dec<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        let mut out = [0; N];
        out.copy_from_slice(head);
        out
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn i64(&mut self) -> i64 {
        i64::from_le_bytes(self.take())
    }
    fn f32s(&mut self, out: &mut [f32]) {
        for x in out {
            *x = f32::from_le_bytes(self.take());
        }
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), DecodeError> {
    if expected == got {
        Ok(())
    } else {
        Err(DecodeError::Length { what, expected, got })
    }
}

impl RawFrame {
    /// Size of the frame in bytes (in memory and encoded).
    pub const SIZE: usize = size_of::<Self>();

    /// Appends the frame's bytes (the `#[repr(C)]` layout, little-endian) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut e = Enc(out);
        e.u32(self.stream_id);
        e.u32(self.point_count);
        e.u64(self.seq);
        e.i64(self.t_ns);
        e.f32s(&self.xyz);
        e.f32s(&self.confidence);
    }

    /// Reads a frame written by [`RawFrame::encode`].
    ///
    /// # Errors
    /// [`DecodeError::Length`] if `bytes` is not [`RawFrame::SIZE`] long.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        check_len(RAW_TYPE_NAME, Self::SIZE, bytes.len())?;
        let mut d = Dec(bytes);
        let mut f = Self {
            stream_id: d.u32(),
            point_count: d.u32(),
            seq: d.u64(),
            t_ns: d.i64(),
            ..Self::default()
        };
        d.f32s(&mut f.xyz);
        d.f32s(&mut f.confidence);
        Ok(f)
    }

    /// The valid coordinates (`3 * point_count`, clamped to [`MAX_COORDS`]).
    pub fn coords(&self) -> &[f32] {
        &self.xyz[..(3 * self.point_count as usize).min(MAX_COORDS)]
    }
}

impl RefinedFrame {
    /// Size of the frame in bytes (in memory and encoded).
    pub const SIZE: usize = size_of::<Self>();

    /// Appends the frame's bytes (the `#[repr(C)]` layout, little-endian) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut e = Enc(out);
        e.u32(self.stream_id);
        e.u32(self.point_count);
        e.u64(self.seq);
        e.i64(self.t_ns);
        e.u64(self.processing_ns);
        e.u64(self.daemon_seq);
        e.f32s(&self.xyz);
        e.f32s(&self.confidence);
        e.0.extend_from_slice(&self.provenance);
    }

    /// Reads a frame written by [`RefinedFrame::encode`].
    ///
    /// # Errors
    /// [`DecodeError::Length`] if `bytes` is not [`RefinedFrame::SIZE`] long.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        check_len(REFINED_TYPE_NAME, Self::SIZE, bytes.len())?;
        let mut d = Dec(bytes);
        let mut f = Self {
            stream_id: d.u32(),
            point_count: d.u32(),
            seq: d.u64(),
            t_ns: d.i64(),
            processing_ns: d.u64(),
            daemon_seq: d.u64(),
            ..Self::default()
        };
        d.f32s(&mut f.xyz);
        d.f32s(&mut f.confidence);
        f.provenance = d.take();
        Ok(f)
    }

    /// The valid coordinates (`3 * point_count`, clamped to [`MAX_COORDS`]).
    pub fn coords(&self) -> &[f32] {
        &self.xyz[..(3 * self.point_count as usize).min(MAX_COORDS)]
    }
}

/// The C declaration of the wire structures, as written into MCAP schemas and `docs/wire.md` (defined once, in
/// [`skelfilt::io::wire::C_HEADER`]).
pub const C_HEADER: &str = layout::C_HEADER;

// The `#[repr(C)]` structures above are the byte layout that `skelfilt::io::wire` documents and decodes (MCAP
// files are read there): sizes, alignment and every field offset must agree.
const _: () = {
    assert!(size_of::<RawFrame>() == layout::raw::SIZE && align_of::<RawFrame>() == layout::ALIGN);
    assert!(offset_of!(RawFrame, stream_id) == layout::raw::STREAM_ID);
    assert!(offset_of!(RawFrame, point_count) == layout::raw::POINT_COUNT);
    assert!(offset_of!(RawFrame, seq) == layout::raw::SEQ);
    assert!(offset_of!(RawFrame, t_ns) == layout::raw::T_NS);
    assert!(offset_of!(RawFrame, xyz) == layout::raw::XYZ);
    assert!(offset_of!(RawFrame, confidence) == layout::raw::CONFIDENCE);
    assert!(
        size_of::<RefinedFrame>() == layout::refined::SIZE && align_of::<RefinedFrame>() == layout::ALIGN
    );
    assert!(offset_of!(RefinedFrame, stream_id) == layout::refined::STREAM_ID);
    assert!(offset_of!(RefinedFrame, point_count) == layout::refined::POINT_COUNT);
    assert!(offset_of!(RefinedFrame, seq) == layout::refined::SEQ);
    assert!(offset_of!(RefinedFrame, t_ns) == layout::refined::T_NS);
    assert!(offset_of!(RefinedFrame, processing_ns) == layout::refined::PROCESSING_NS);
    assert!(offset_of!(RefinedFrame, daemon_seq) == layout::refined::DAEMON_SEQ);
    assert!(offset_of!(RefinedFrame, xyz) == layout::refined::XYZ);
    assert!(offset_of!(RefinedFrame, confidence) == layout::refined::CONFIDENCE);
    assert!(offset_of!(RefinedFrame, provenance) == layout::refined::PROVENANCE);
};
