//! The byte layout of the daemon's wire frames (`SkelfiltRawFrameV1`, `SkelfiltRefinedFrameV1`; see
//! `docs/wire.md`), as stored in MCAP messages and exchanged over shared memory.
//!
//! This module is the one definition of the layout: field offsets and sizes as constants, a checked view that
//! decodes one frame from bytes, and an encoder of one raw frame. The daemon's `#[repr(C)]` structures
//! (`crates/daemon/src/wire.rs`) assert at compile time that their sizes and field offsets equal these.
//!
//! Every field is little-endian; there is no padding; alignment is 8.
//!
//! ```text
//! SkelfiltRawFrameV1 (2072 bytes)          SkelfiltRefinedFrameV1 (2216 bytes)
//!    0 u32 stream_id                          0 u32 stream_id
//!    4 u32 point_count                        4 u32 point_count
//!    8 u64 seq                                8 u64 seq
//!   16 i64 t_ns                              16 i64 t_ns
//!   24 f32 xyz[384]        (NaN = missing)   24 u64 processing_ns
//! 1560 f32 confidence[128] (NaN = none)      32 u64 daemon_seq
//!                                            40 f32 xyz[384]
//!                                          1576 f32 confidence[128]
//!                                          2088 u8  provenance[128] (Provenance codes 0..=5)
//! ```

/// Most points one frame can carry.
pub const MAX_POINTS: usize = 128;
/// Coordinates in one frame's `xyz` array (`3 * MAX_POINTS`).
pub const MAX_COORDS: usize = 3 * MAX_POINTS;
/// Alignment of both frame structures in memory.
pub const ALIGN: usize = 8;

/// Type name (iceoryx2 and MCAP schema name) of a raw frame.
pub const RAW_TYPE_NAME: &str = "SkelfiltRawFrameV1";
/// Type name (iceoryx2 and MCAP schema name) of a refined frame.
pub const REFINED_TYPE_NAME: &str = "SkelfiltRefinedFrameV1";
/// MCAP schema encoding of our channels: the schema data is a C declaration ([`C_HEADER`]).
pub const SCHEMA_ENCODING: &str = "skelfilt-c-struct";
/// MCAP message encoding of our channels: the little-endian bytes of one frame.
pub const MESSAGE_ENCODING: &str = "skelfilt-wire-v1";

/// Byte offsets and size of `SkelfiltRawFrameV1`.
pub mod raw {
    use super::{MAX_COORDS, MAX_POINTS};

    /// `u32 stream_id`.
    pub const STREAM_ID: usize = 0;
    /// `u32 point_count`.
    pub const POINT_COUNT: usize = 4;
    /// `u64 seq`.
    pub const SEQ: usize = 8;
    /// `i64 t_ns`.
    pub const T_NS: usize = 16;
    /// `f32 xyz[MAX_COORDS]`.
    pub const XYZ: usize = 24;
    /// `f32 confidence[MAX_POINTS]`.
    pub const CONFIDENCE: usize = XYZ + 4 * MAX_COORDS;
    /// Size of the whole frame in bytes.
    pub const SIZE: usize = CONFIDENCE + 4 * MAX_POINTS;
}

/// Byte offsets and size of `SkelfiltRefinedFrameV1`.
pub mod refined {
    use super::{MAX_COORDS, MAX_POINTS};

    /// `u32 stream_id`.
    pub const STREAM_ID: usize = 0;
    /// `u32 point_count`.
    pub const POINT_COUNT: usize = 4;
    /// `u64 seq`.
    pub const SEQ: usize = 8;
    /// `i64 t_ns`.
    pub const T_NS: usize = 16;
    /// `u64 processing_ns`.
    pub const PROCESSING_NS: usize = 24;
    /// `u64 daemon_seq`.
    pub const DAEMON_SEQ: usize = 32;
    /// `f32 xyz[MAX_COORDS]`.
    pub const XYZ: usize = 40;
    /// `f32 confidence[MAX_POINTS]`.
    pub const CONFIDENCE: usize = XYZ + 4 * MAX_COORDS;
    /// `u8 provenance[MAX_POINTS]`.
    pub const PROVENANCE: usize = CONFIDENCE + 4 * MAX_POINTS;
    /// Size of the whole frame in bytes.
    pub const SIZE: usize = PROVENANCE + MAX_POINTS;
}

const _: () = assert!(raw::SIZE == 2072 && raw::SIZE.is_multiple_of(ALIGN));
const _: () = assert!(refined::SIZE == 2216 && refined::SIZE.is_multiple_of(ALIGN));

/// The C declaration of the wire structures, as written into MCAP schemas and `docs/wire.md`.
pub const C_HEADER: &str = r#"#include <stdint.h>
#define SKELFILT_MAX_POINTS 128
/* iceoryx2 type name "SkelfiltRawFrameV1", 2072 bytes, align 8 */
typedef struct {
    uint32_t stream_id;
    uint32_t point_count;
    uint64_t seq;
    int64_t  t_ns;
    float    xyz[3 * SKELFILT_MAX_POINTS];   /* NaN = missing */
    float    confidence[SKELFILT_MAX_POINTS]; /* NaN = none */
} SkelfiltRawFrameV1;
/* iceoryx2 type name "SkelfiltRefinedFrameV1", 2216 bytes, align 8 */
typedef struct {
    uint32_t stream_id;
    uint32_t point_count;
    uint64_t seq;
    int64_t  t_ns;
    uint64_t processing_ns;
    uint64_t daemon_seq;
    float    xyz[3 * SKELFILT_MAX_POINTS];
    float    confidence[SKELFILT_MAX_POINTS];
    uint8_t  provenance[SKELFILT_MAX_POINTS]; /* 0 measured 1 filtered 2 filled 3 predicted 4 rejected 5 missing */
} SkelfiltRefinedFrameV1;
"#;

/// Which of the two frame structures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FrameKind {
    /// `SkelfiltRawFrameV1`: what a pose estimator publishes.
    #[default]
    Raw,
    /// `SkelfiltRefinedFrameV1`: what the daemon publishes, with provenance.
    Refined,
}

impl FrameKind {
    /// Size of one frame in bytes.
    pub const fn size(self) -> usize {
        match self {
            Self::Raw => raw::SIZE,
            Self::Refined => refined::SIZE,
        }
    }

    /// The type (schema) name.
    pub const fn type_name(self) -> &'static str {
        match self {
            Self::Raw => RAW_TYPE_NAME,
            Self::Refined => REFINED_TYPE_NAME,
        }
    }

    /// The kind whose type name is `name`.
    pub fn from_type_name(name: &str) -> Option<Self> {
        match name {
            RAW_TYPE_NAME => Some(Self::Raw),
            REFINED_TYPE_NAME => Some(Self::Refined),
            _ => None,
        }
    }

    const fn xyz_offset(self) -> usize {
        match self {
            Self::Raw => raw::XYZ,
            Self::Refined => refined::XYZ,
        }
    }

    const fn confidence_offset(self) -> usize {
        match self {
            Self::Raw => raw::CONFIDENCE,
            Self::Refined => refined::CONFIDENCE,
        }
    }
}

/// A byte buffer that is not one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{} needs {} bytes, got {got}", kind.type_name(), kind.size())]
pub struct FrameLengthError {
    /// The frame type expected.
    pub kind: FrameKind,
    /// Bytes given.
    pub got: usize,
}

/// One frame's bytes, length-checked; fields are decoded on access.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameView<'a> {
    kind: FrameKind,
    bytes: &'a [u8],
}

impl<'a> FrameView<'a> {
    /// Views `bytes` as one frame of `kind`.
    ///
    /// # Errors
    /// [`FrameLengthError`] if `bytes` is not exactly [`FrameKind::size`] long.
    pub const fn new(kind: FrameKind, bytes: &'a [u8]) -> Result<Self, FrameLengthError> {
        if bytes.len() == kind.size() {
            Ok(Self { kind, bytes })
        } else {
            Err(FrameLengthError {
                kind,
                got: bytes.len(),
            })
        }
    }

    fn array<const N: usize>(&self, offset: usize) -> [u8; N] {
        let mut out = [0; N];
        out.copy_from_slice(&self.bytes[offset..offset + N]);
        out
    }

    /// The frame kind.
    pub const fn kind(&self) -> FrameKind {
        self.kind
    }

    /// `stream_id`.
    pub fn stream_id(&self) -> u32 {
        u32::from_le_bytes(self.array(raw::STREAM_ID))
    }

    /// `point_count` as stored (not checked against [`MAX_POINTS`]).
    pub fn point_count(&self) -> u32 {
        u32::from_le_bytes(self.array(raw::POINT_COUNT))
    }

    /// `seq`.
    pub fn seq(&self) -> u64 {
        u64::from_le_bytes(self.array(raw::SEQ))
    }

    /// `t_ns`.
    pub fn t_ns(&self) -> i64 {
        i64::from_le_bytes(self.array(raw::T_NS))
    }

    /// `processing_ns` of a refined frame (`None` for a raw frame).
    pub fn processing_ns(&self) -> Option<u64> {
        (self.kind == FrameKind::Refined).then(|| u64::from_le_bytes(self.array(refined::PROCESSING_NS)))
    }

    /// `daemon_seq` of a refined frame (`None` for a raw frame).
    pub fn daemon_seq(&self) -> Option<u64> {
        (self.kind == FrameKind::Refined).then(|| u64::from_le_bytes(self.array(refined::DAEMON_SEQ)))
    }

    /// Coordinate `i` of `xyz` (`3 * point + axis`).
    ///
    /// # Panics
    /// If `i >= MAX_COORDS` (a caller bug).
    #[track_caller]
    pub fn xyz(&self, i: usize) -> f32 {
        assert!(i < MAX_COORDS, "coordinate {i} out of range {MAX_COORDS}");
        f32::from_le_bytes(self.array(self.kind.xyz_offset() + 4 * i))
    }

    /// Confidence of point `j`.
    ///
    /// # Panics
    /// If `j >= MAX_POINTS` (a caller bug).
    #[track_caller]
    pub fn confidence(&self, j: usize) -> f32 {
        assert!(j < MAX_POINTS, "point {j} out of range {MAX_POINTS}");
        f32::from_le_bytes(self.array(self.kind.confidence_offset() + 4 * j))
    }

    /// Provenance code of point `j` of a refined frame (`None` for a raw frame).
    ///
    /// # Panics
    /// If `j >= MAX_POINTS` (a caller bug).
    #[track_caller]
    pub fn provenance(&self, j: usize) -> Option<u8> {
        assert!(j < MAX_POINTS, "point {j} out of range {MAX_POINTS}");
        (self.kind == FrameKind::Refined).then(|| self.bytes[refined::PROVENANCE + j])
    }
}

/// The scalar fields of a raw frame, for [`encode_raw`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawHeader {
    /// `stream_id`.
    pub stream_id: u32,
    /// `point_count`.
    pub point_count: u32,
    /// `seq`.
    pub seq: u64,
    /// `t_ns`.
    pub t_ns: i64,
}

/// Appends one `SkelfiltRawFrameV1` ([`raw::SIZE`] bytes) to `out`: the header, then `xyz` and `confidence`
/// padded with `NaN` to [`MAX_COORDS`] and [`MAX_POINTS`] entries.
///
/// # Panics
/// If `xyz` holds more than [`MAX_COORDS`] or `confidence` more than [`MAX_POINTS`] values (a caller bug).
#[track_caller]
pub fn encode_raw(out: &mut Vec<u8>, header: &RawHeader, xyz: &[f32], confidence: &[f32]) {
    assert!(
        xyz.len() <= MAX_COORDS,
        "{} coordinates, at most {MAX_COORDS}",
        xyz.len()
    );
    assert!(
        confidence.len() <= MAX_POINTS,
        "{} confidences, at most {MAX_POINTS}",
        confidence.len()
    );
    out.reserve(raw::SIZE);
    out.extend_from_slice(&header.stream_id.to_le_bytes());
    out.extend_from_slice(&header.point_count.to_le_bytes());
    out.extend_from_slice(&header.seq.to_le_bytes());
    out.extend_from_slice(&header.t_ns.to_le_bytes());
    let padded = |values: &[f32], n: usize, out: &mut Vec<u8>| {
        for v in values.iter().copied().chain(core::iter::repeat(f32::NAN)).take(n) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    };
    padded(xyz, MAX_COORDS, out);
    padded(confidence, MAX_POINTS, out);
}
