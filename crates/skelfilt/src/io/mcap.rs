//! MCAP recordings of the daemon's frames (`skelfilt record --mcap`): read into [`Motion`]s, write a motion as
//! a raw-frame recording that `skelfilt replay` publishes.
//!
//! # What is read
//! Our channels are the ones whose schema is named `SkelfiltRawFrameV1` or `SkelfiltRefinedFrameV1`
//! ([`super::wire`]); other channels in the file are ignored. Every message of our channels is one frame in the
//! documented byte layout. The frames of one channel and one `stream_id` make one [`Motion`] ([`McapStream`]):
//! - time: each frame's `t_ns`, as recorded (variable rate kept); the nominal rate is the channel metadata
//!   `rate_hz` when present, else none ([`Motion::effective_rate`] then gives the median frame interval);
//! - points: `point_count` of the stream's first frame; named by the channel metadata `point_names` (one name
//!   per line) when it holds exactly that many names, else `p0`, `p1`, ...;
//! - units: the channel metadata `units` (`m` or `mm`), else metres (the daemon's default);
//! - confidence: kept when any frame of the stream gives one (`NaN` = none given);
//! - provenance (refined channel): each point's code applies to its three coordinates; a `NaN` coordinate is
//!   always [`Provenance::Missing`].
//!
//! Anything else is an [`IoError::Mcap`] naming the file and the message (index in file order, channel,
//! log time): a broken container (bad magic, truncation, bad chunk), a schema or message encoding that is not
//! ours, a message of the wrong size, a point count outside `1..=128` or changing within a stream, a `t_ns`
//! that does not increase within a stream, an infinite coordinate, an unknown provenance code.
//!
//! # What is written
//! [`write_mcap_bytes`] writes the layout of `skelfilt record` (schemas named after the wire types, encoding
//! `skelfilt-c-struct`, messages `skelfilt-wire-v1`, zstd chunks), stream 0, one message per frame and
//! channel: `seq` the frame index, `t_ns` the motion's timestamp, `log_time` the time since the first frame
//! (so `skelfilt replay` paces it), coordinates as `f32`.
//! - Channel `skelfilt/raw` (`SkelfiltRawFrameV1`): always; what `skelfilt replay` publishes and what a read
//!   with the default options returns.
//! - Channel `skelfilt/refined` (`SkelfiltRefinedFrameV1`, `daemon_seq` the frame index, `processing_ns` 0):
//!   when the motion's provenance says more than its values do, that is when some flag is not
//!   [`Provenance::Measured`] for a present coordinate or [`Provenance::Missing`] for a `NaN` one (the output
//!   of a pipeline). A motion whose flags are exactly those (any file read from TRC, C3D or CSV) gets the raw
//!   channel only, which reads back with the same flags.
//!
//! Both channels carry the same coordinates and confidences. Each channel's metadata holds `point_names`,
//! `units` and, when the motion has a nominal rate, `rate_hz`, so that reading the file back gives the same
//! motion up to `f32` rounding, and reading the refined channel gives the same provenance whenever the present
//! coordinates of each point share one flag and its `NaN` coordinates are [`Provenance::Missing`]. A refined
//! frame stores one code per point, so otherwise the point's code is the largest code over its present
//! coordinates (a point mixing `measured` and `predicted` axes reads back `predicted` on all of them), and
//! [`Provenance::Missing`] when none is present. (The daemon's own refined frames take the largest code over
//! all three coordinates, so a point with any missing coordinate is `missing` there.)

use std::collections::BTreeMap;
use std::path::Path;

use super::IoError;
use super::wire::{
    FrameKind, FrameView, MAX_COORDS, MAX_POINTS, MESSAGE_ENCODING, RAW_TYPE_NAME, REFINED_TYPE_NAME,
    RawHeader, SCHEMA_ENCODING, encode_raw,
};
use crate::{Motion, Provenance, Units};

/// Default topic of the raw channel that [`write_mcap_bytes`] writes (the daemon's default service name).
pub const RAW_TOPIC: &str = "skelfilt/raw";
/// Topic of the refined channel that [`write_mcap_bytes`] writes (the daemon's default output service name).
const REFINED_TOPIC: &str = "skelfilt/refined";
/// Channel metadata key: the point names, one per line.
pub const META_POINT_NAMES: &str = "point_names";
/// Channel metadata key: the coordinate units (`m` or `mm`).
pub const META_UNITS: &str = "units";
/// Channel metadata key: the nominal frame rate in Hz.
pub const META_RATE_HZ: &str = "rate_hz";

/// Which recording [`read_mcap_bytes`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct McapOptions {
    /// The stream id; `None` takes the only stream of the channel (an error names the streams if there are
    /// several).
    pub stream: Option<u32>,
    /// The raw (default) or the refined channel.
    pub channel: FrameKind,
}

/// The frames of one channel and one stream id, as a motion.
#[derive(Debug, Clone, PartialEq)]
pub struct McapStream {
    /// Raw or refined.
    pub channel: FrameKind,
    /// The channel's topic.
    pub topic: String,
    /// The stream id.
    pub stream_id: u32,
    /// The frames.
    pub motion: Motion,
}

/// Frames of one (channel, stream) being collected.
struct Acc {
    kind: FrameKind,
    topic: String,
    stream_id: u32,
    points: usize,
    names: Vec<String>,
    units: Units,
    rate: Option<f64>,
    t_ns: Vec<i64>,
    xyz: Vec<f64>,
    confidence: Vec<f64>,
    any_confidence: bool,
    provenance: Vec<Provenance>,
}

/// An error at message `index` of channel `topic`.
struct At<'a> {
    path: &'a Path,
    index: usize,
    topic: &'a str,
    log_time: u64,
}

impl At<'_> {
    fn err(&self, expected: impl Into<String>, found: impl Into<String>) -> IoError {
        IoError::Mcap {
            path: self.path.to_path_buf(),
            message: Some(self.index),
            location: format!(
                "message {} (channel `{}`, log time {} ns)",
                self.index, self.topic, self.log_time
            ),
            expected: expected.into(),
            found: found.into(),
        }
    }
}

/// A broken container; `after` is the last good message (index, log time), if any.
fn container_error(path: &Path, after: Option<(usize, u64)>, error: &::mcap::McapError) -> IoError {
    IoError::Mcap {
        path: path.to_path_buf(),
        message: after.map(|(i, _)| i + 1),
        location: after.map_or_else(
            || "MCAP container".to_owned(),
            |(i, t)| format!("MCAP container after message {i} (log time {t} ns)"),
        ),
        expected: "a valid MCAP file".to_owned(),
        found: error.to_string(),
    }
}

/// Largest MCAP record (or decompressed chunk) the reader accepts: a corrupt length field must not make it
/// allocate more (writers use chunks of about 1 MiB).
const RECORD_LIMIT: usize = 64 << 20;

/// The messages of an MCAP file in file order, read with [`RECORD_LIMIT`].
struct Messages<'a> {
    reader: ::mcap::sans_io::MessageReader,
    rest: &'a [u8],
}

impl<'a> Messages<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        let options = ::mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(RECORD_LIMIT);
        Self {
            reader: ::mcap::sans_io::MessageReader::new_with_options(options),
            rest: bytes,
        }
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<::mcap::Message<'static>, ::mcap::McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.reader.next_event()? {
                Ok(::mcap::sans_io::MessageReadEvent::ReadRequest(n)) => {
                    let n = n.min(self.rest.len());
                    self.reader.insert(n).copy_from_slice(&self.rest[..n]);
                    self.reader.notify_read(n);
                    self.rest = &self.rest[n..];
                }
                Ok(::mcap::sans_io::MessageReadEvent::Message(m)) => return Some(Ok(m)),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// Names, units and rate from a channel's metadata.
fn channel_layout(
    meta: &BTreeMap<String, String>,
    points: usize,
    at: &At<'_>,
) -> Result<(Vec<String>, Units, Option<f64>), IoError> {
    let names = meta
        .get(META_POINT_NAMES)
        .map(|s| s.lines().map(str::to_owned).collect::<Vec<_>>())
        .filter(|n| n.len() == points)
        .unwrap_or_else(|| (0..points).map(|j| format!("p{j}")).collect());
    let units = match meta.get(META_UNITS) {
        None => Units::M,
        Some(u) => Units::parse(u)
            .ok_or_else(|| at.err("channel metadata `units` of `m` or `mm`", format!("`{u}`")))?,
    };
    let rate = match meta.get(META_RATE_HZ) {
        None => None,
        Some(r) => Some(
            r.trim()
                .parse::<f64>()
                .ok()
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| at.err("channel metadata `rate_hz` a positive number", format!("`{r}`")))?,
        ),
    };
    Ok((names, units, rate))
}

/// Adds one decoded frame to its stream.
fn push_frame(acc: &mut Acc, frame: &FrameView<'_>, at: &At<'_>) -> Result<(), IoError> {
    let t_ns = frame.t_ns();
    if let Some(&prev) = acc.t_ns.last()
        && t_ns <= prev
    {
        return Err(at.err(
            format!("t_ns after {prev} in stream {}", acc.stream_id),
            format!("t_ns {t_ns}"),
        ));
    }
    for i in 0..3 * acc.points {
        let v = frame.xyz(i);
        if v.is_infinite() {
            return Err(at.err(
                "finite coordinates or NaN",
                format!("{v} at point {} axis {}", i / 3, i % 3),
            ));
        }
        acc.xyz.push(f64::from(v));
    }
    for j in 0..acc.points {
        let c = frame.confidence(j);
        acc.any_confidence |= !c.is_nan();
        acc.confidence.push(f64::from(c));
    }
    if acc.kind == FrameKind::Refined {
        let base = acc.xyz.len() - 3 * acc.points;
        for j in 0..acc.points {
            let code = frame.provenance(j).unwrap_or(Provenance::Missing.code());
            let flag = Provenance::from_code(code)
                .ok_or_else(|| at.err("a provenance code 0..=5", format!("{code} at point {j}")))?;
            for axis in 0..3 {
                let missing = acc.xyz[base + 3 * j + axis].is_nan();
                acc.provenance
                    .push(if missing { Provenance::Missing } else { flag });
            }
        }
    }
    acc.t_ns.push(t_ns);
    Ok(())
}

fn into_stream(acc: Acc, path: &Path) -> Result<McapStream, IoError> {
    let mut motion =
        Motion::from_timestamps(acc.xyz, acc.names, acc.units, acc.t_ns, acc.rate).map_err(|source| {
            IoError::Motion {
                path: path.to_path_buf(),
                source,
            }
        })?;
    let motion_err = |source| IoError::Motion {
        path: path.to_path_buf(),
        source,
    };
    if acc.any_confidence {
        motion.set_confidence(Some(acc.confidence)).map_err(motion_err)?;
    }
    if acc.kind == FrameKind::Refined {
        motion.set_provenance(acc.provenance).map_err(motion_err)?;
    }
    Ok(McapStream {
        channel: acc.kind,
        topic: acc.topic,
        stream_id: acc.stream_id,
        motion,
    })
}

/// Reads the frames of channels of kind `only` (or all of ours for `None`), one [`McapStream`] per
/// (channel, stream id), ordered by channel kind, channel id and stream id.
fn read_streams(bytes: &[u8], path: &Path, only: Option<FrameKind>) -> Result<Vec<McapStream>, IoError> {
    let messages = Messages::new(bytes);
    let mut accs: BTreeMap<(u8, u16, u32), Acc> = BTreeMap::new();
    let mut saw_ours = false;
    let mut last: Option<(usize, u64)> = None;
    for (index, message) in messages.enumerate() {
        let message = message.map_err(|e| container_error(path, last, &e))?;
        last = Some((index, message.log_time));
        let channel = &message.channel;
        let Some(schema) = channel.schema.as_ref() else {
            continue;
        };
        let Some(kind) = FrameKind::from_type_name(&schema.name) else {
            continue;
        };
        saw_ours = true;
        let at = At {
            path,
            index,
            topic: &channel.topic,
            log_time: message.log_time,
        };
        if schema.encoding != SCHEMA_ENCODING {
            return Err(at.err(
                format!("schema `{}` with encoding `{SCHEMA_ENCODING}`", schema.name),
                format!("encoding `{}`", schema.encoding),
            ));
        }
        if channel.message_encoding != MESSAGE_ENCODING {
            return Err(at.err(
                format!("message encoding `{MESSAGE_ENCODING}`"),
                format!("`{}`", channel.message_encoding),
            ));
        }
        if only.is_some_and(|k| k != kind) {
            continue;
        }
        let frame = FrameView::new(kind, &message.data).map_err(|e| at.err(e.to_string(), "another size"))?;
        let count = frame.point_count();
        let points = usize::try_from(count).unwrap_or(usize::MAX);
        if !(1..=MAX_POINTS).contains(&points) {
            return Err(at.err(
                format!("point_count 1..={MAX_POINTS}"),
                format!("{count} (stream {})", frame.stream_id()),
            ));
        }
        let key = (
            u8::from(kind == FrameKind::Refined),
            channel.id,
            frame.stream_id(),
        );
        let acc = match accs.entry(key) {
            std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
            std::collections::btree_map::Entry::Vacant(v) => {
                let (names, units, rate) = channel_layout(&channel.metadata, points, &at)?;
                v.insert(Acc {
                    kind,
                    topic: channel.topic.clone(),
                    stream_id: frame.stream_id(),
                    points,
                    names,
                    units,
                    rate,
                    t_ns: Vec::new(),
                    xyz: Vec::new(),
                    confidence: Vec::new(),
                    any_confidence: false,
                    provenance: Vec::new(),
                })
            }
        };
        if points != acc.points {
            return Err(at.err(
                format!("point_count {} as before in stream {}", acc.points, acc.stream_id),
                format!("{count}"),
            ));
        }
        push_frame(acc, &frame, &at)?;
    }
    if !saw_ours && !has_our_channel(bytes, path)? {
        return Err(IoError::Mcap {
            path: path.to_path_buf(),
            message: None,
            location: "channels".to_owned(),
            expected: "a channel with schema `SkelfiltRawFrameV1` or `SkelfiltRefinedFrameV1`".to_owned(),
            found: "none".to_owned(),
        });
    }
    accs.into_values().map(|a| into_stream(a, path)).collect()
}

/// `true` if the summary lists one of our channels (a recording without messages still has them there).
fn has_our_channel(bytes: &[u8], path: &Path) -> Result<bool, IoError> {
    use ::mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    let len = bytes.len() as u64;
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(bytes.len()),
    );
    let mut pos = 0_usize;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| container_error(path, None, &e))? {
            SummaryReadEvent::ReadRequest(n) => {
                let rest = &bytes[pos.min(bytes.len())..];
                let n = n.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                pos += n;
            }
            SummaryReadEvent::SeekRequest(to) => {
                pos = match to {
                    std::io::SeekFrom::Start(p) => usize::try_from(p).unwrap_or(usize::MAX),
                    std::io::SeekFrom::End(d) => {
                        usize::try_from(len.saturating_add_signed(d)).unwrap_or(usize::MAX)
                    }
                    std::io::SeekFrom::Current(d) => {
                        usize::try_from((pos as u64).saturating_add_signed(d)).unwrap_or(usize::MAX)
                    }
                };
                reader.notify_seeked(pos as u64);
            }
        }
    }
    let summary = reader.finish();
    Ok(summary.is_some_and(|s| {
        s.channels.values().any(|c| {
            c.schema
                .as_ref()
                .is_some_and(|s| FrameKind::from_type_name(&s.name).is_some())
        })
    }))
}

/// Every (channel, stream id) of an MCAP recording as a motion, ordered raw before refined, then by channel id
/// and stream id. `name` is used in errors.
///
/// # Errors
/// [`IoError::Mcap`] naming `name` and the message if the file is not a valid recording of our frames.
pub fn read_mcap_streams(bytes: &[u8], name: impl AsRef<Path>) -> Result<Vec<McapStream>, IoError> {
    read_streams(bytes, name.as_ref(), None)
}

/// One stream of an MCAP recording as a motion, chosen by `options`; `name` is used in errors.
///
/// # Errors
/// [`IoError::Mcap`] naming `name` and the message if the file is not a valid recording of our frames, or
/// naming the streams present if `options` does not pick exactly one.
pub fn read_mcap_bytes(
    bytes: &[u8],
    name: impl AsRef<Path>,
    options: &McapOptions,
) -> Result<Motion, IoError> {
    let path = name.as_ref();
    let streams = read_streams(bytes, path, Some(options.channel))?;
    let ids: Vec<String> = streams
        .iter()
        .map(|s| format!("{} (`{}`, {} frames)", s.stream_id, s.topic, s.motion.frames()))
        .collect();
    let mut chosen: Vec<McapStream> = streams
        .into_iter()
        .filter(|s| options.stream.is_none_or(|id| s.stream_id == id))
        .collect();
    if chosen.len() == 1 {
        return Ok(chosen.swap_remove(0).motion);
    }
    let which = match options.stream {
        Some(id) => format!("stream {id}"),
        None => "exactly one stream (choose one with a stream option)".to_owned(),
    };
    Err(IoError::Mcap {
        path: path.to_path_buf(),
        message: None,
        location: format!("channel of schema `{}`", options.channel.type_name()),
        expected: which,
        found: if ids.is_empty() {
            "no frames".to_owned()
        } else {
            format!("streams {}", ids.join(", "))
        },
    })
}

/// Reads one stream of an MCAP file chosen by `options`.
///
/// # Errors
/// [`IoError`] if the file cannot be read, is malformed, or `options` does not pick exactly one stream.
pub fn read_mcap_with(path: impl AsRef<Path>, options: &McapOptions) -> Result<Motion, IoError> {
    let path = path.as_ref();
    let bytes = super::read_bytes(path)?;
    read_mcap_bytes(&bytes, path, options)
}

/// `true` if some flag of `motion` is not the one its value implies (measured if present, missing if `NaN`):
/// the motion carries provenance that raw frames cannot hold.
fn has_refined_provenance(motion: &Motion) -> bool {
    motion.positions().iter().zip(motion.provenance()).any(|(v, &f)| {
        f != if v.is_nan() {
            Provenance::Missing
        } else {
            Provenance::Measured
        }
    })
}

/// The code a refined frame stores for one point: the largest code over its present coordinates, or
/// [`Provenance::Missing`] if all three are `NaN` (see the module documentation).
fn point_code(xyz: &[f64], flags: &[Provenance]) -> u8 {
    xyz.iter()
        .zip(flags)
        .filter(|(v, _)| !v.is_nan())
        .map(|(_, f)| f.code())
        .max()
        .unwrap_or(Provenance::Missing.code())
}

/// Writes one `SkelfiltRefinedFrameV1` into `out` (cleared first): the raw header, `processing_ns` 0,
/// `daemon_seq`, then `xyz`, `confidence` and `provenance` padded to full length (`NaN`, `NaN`, missing).
fn encode_refined(
    out: &mut Vec<u8>,
    header: &RawHeader,
    daemon_seq: u64,
    xyz: &[f32],
    confidence: &[f32],
    provenance: &[u8],
) {
    use super::wire::refined;
    fn put(out: &mut [u8], offset: usize, bytes: &[u8]) {
        out[offset..offset + bytes.len()].copy_from_slice(bytes);
    }
    out.clear();
    out.resize(refined::SIZE, 0);
    put(out, refined::STREAM_ID, &header.stream_id.to_le_bytes());
    put(out, refined::POINT_COUNT, &header.point_count.to_le_bytes());
    put(out, refined::SEQ, &header.seq.to_le_bytes());
    put(out, refined::T_NS, &header.t_ns.to_le_bytes());
    put(out, refined::PROCESSING_NS, &0_u64.to_le_bytes());
    put(out, refined::DAEMON_SEQ, &daemon_seq.to_le_bytes());
    for i in 0..MAX_COORDS {
        let v = xyz.get(i).copied().unwrap_or(f32::NAN);
        put(out, refined::XYZ + 4 * i, &v.to_le_bytes());
    }
    for j in 0..MAX_POINTS {
        let c = confidence.get(j).copied().unwrap_or(f32::NAN);
        put(out, refined::CONFIDENCE + 4 * j, &c.to_le_bytes());
        out[refined::PROVENANCE + j] = provenance.get(j).copied().unwrap_or(Provenance::Missing.code());
    }
}

/// The metadata of a channel of `type_name` holding `motion` (see the module documentation).
fn channel_metadata(motion: &Motion, type_name: &str) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::from([
        ("type_name".to_owned(), type_name.to_owned()),
        ("layout".to_owned(), "docs/wire.md".to_owned()),
        (META_POINT_NAMES.to_owned(), motion.names().join("\n")),
        (META_UNITS.to_owned(), motion.units().symbol().to_owned()),
    ]);
    if let Some(rate) = motion.rate() {
        meta.insert(META_RATE_HZ.to_owned(), rate.to_string());
    }
    meta
}

/// Frame `t` of `motion` as the wire's `f32` coordinates and confidences (cleared first); the reason if a
/// coordinate is infinite or does not fit `f32`.
fn frame_f32(motion: &Motion, t: usize, xyz: &mut Vec<f32>, confidence: &mut Vec<f32>) -> Result<(), String> {
    let points = motion.points();
    xyz.clear();
    for (i, &v) in motion.frame(t).iter().enumerate() {
        if !v.is_nan() && v.abs() > f64::from(f32::MAX) {
            return Err(format!(
                "frame {t} point {} axis {}: {v} is not a finite f32",
                i / 3,
                i % 3
            ));
        }
        #[expect(
            clippy::cast_possible_truncation,
            reason = "the wire stores f32; range checked above"
        )]
        xyz.push(v as f32);
    }
    confidence.clear();
    if let Some(c) = motion.confidence() {
        #[expect(clippy::cast_possible_truncation, reason = "the wire stores f32 confidences")]
        confidence.extend(c[t * points..(t + 1) * points].iter().map(|&c| c as f32));
    }
    Ok(())
}

/// The bytes of an MCAP recording of `motion`: raw frames of stream 0 and, when its provenance says more
/// than its values, refined frames with that provenance (see the module documentation); `name` is used in
/// errors.
///
/// # Errors
/// [`IoError::Unwritable`] if the motion has no points or more than 128, a point name holds a line break,
/// or a coordinate is infinite or does not fit `f32`; [`IoError::Mcap`] if the MCAP writer fails.
pub fn write_mcap_bytes(motion: &Motion, name: impl AsRef<Path>) -> Result<Vec<u8>, IoError> {
    let path = name.as_ref();
    let unwritable = |reason: String| IoError::Unwritable {
        path: path.to_path_buf(),
        reason,
    };
    let points = motion.points();
    if !(1..=MAX_POINTS).contains(&points) {
        return Err(unwritable(format!(
            "MCAP frames hold 1..={MAX_POINTS} points, the motion has {points}"
        )));
    }
    if let Some(j) = motion.names().iter().position(|n| n.contains(['\n', '\r'])) {
        return Err(unwritable(format!("point {j} name holds a line break")));
    }
    let mcap_err = |e: ::mcap::McapError| container_error(path, None, &e);
    let mut writer = ::mcap::WriteOptions::new()
        .compression(Some(::mcap::Compression::Zstd))
        .profile("skelfilt")
        .library(concat!("skelfilt ", env!("CARGO_PKG_VERSION")))
        .create(std::io::Cursor::new(Vec::new()))
        .map_err(mcap_err)?;
    let meta = |type_name: &str| channel_metadata(motion, type_name);
    let raw_schema = writer
        .add_schema(RAW_TYPE_NAME, SCHEMA_ENCODING, super::wire::C_HEADER.as_bytes())
        .map_err(mcap_err)?;
    let raw_channel = writer
        .add_channel(raw_schema, RAW_TOPIC, MESSAGE_ENCODING, &meta(RAW_TYPE_NAME))
        .map_err(mcap_err)?;
    let refined_channel = if has_refined_provenance(motion) {
        let schema = writer
            .add_schema(
                REFINED_TYPE_NAME,
                SCHEMA_ENCODING,
                super::wire::C_HEADER.as_bytes(),
            )
            .map_err(mcap_err)?;
        Some(
            writer
                .add_channel(schema, REFINED_TOPIC, MESSAGE_ENCODING, &meta(REFINED_TYPE_NAME))
                .map_err(mcap_err)?,
        )
    } else {
        None
    };
    let point_count = u32::try_from(points).unwrap_or(u32::MAX);
    let t0 = motion.timestamps_ns().first().copied().unwrap_or(0);
    let mut xyz = Vec::with_capacity(3 * points);
    let mut confidence = Vec::with_capacity(points);
    let mut codes = Vec::with_capacity(points);
    let mut buf = Vec::with_capacity(super::wire::refined::SIZE);
    for t in 0..motion.frames() {
        frame_f32(motion, t, &mut xyz, &mut confidence).map_err(unwritable)?;
        let t_ns = motion.timestamps_ns()[t];
        let header = RawHeader {
            stream_id: 0,
            point_count,
            seq: t as u64,
            t_ns,
        };
        #[expect(
            clippy::cast_possible_truncation,
            reason = "MCAP sequence is 32 bits, as in `skelfilt record`"
        )]
        let sequence = t as u32;
        let mut message = ::mcap::records::MessageHeader {
            channel_id: raw_channel,
            sequence,
            log_time: t_ns.abs_diff(t0),
            publish_time: u64::try_from(t_ns).unwrap_or(0),
        };
        buf.clear();
        encode_raw(&mut buf, &header, &xyz, &confidence);
        writer.write_to_known_channel(&message, &buf).map_err(mcap_err)?;
        if let Some(channel) = refined_channel {
            let w = 3 * points;
            let flags = &motion.provenance()[t * w..(t + 1) * w];
            codes.clear();
            codes.extend(
                motion
                    .frame(t)
                    .chunks_exact(3)
                    .zip(flags.chunks_exact(3))
                    .map(|(p, f)| point_code(p, f)),
            );
            encode_refined(&mut buf, &header, t as u64, &xyz, &confidence, &codes);
            message.channel_id = channel;
            writer.write_to_known_channel(&message, &buf).map_err(mcap_err)?;
        }
    }
    writer.finish().map_err(mcap_err)?;
    Ok(writer.into_inner().into_inner())
}

/// Writes `motion` to `path` as an MCAP recording ([`write_mcap_bytes`]).
///
/// # Errors
/// [`IoError`] if the motion cannot be written as MCAP or the file cannot be written.
pub fn write_mcap(path: impl AsRef<Path>, motion: &Motion) -> Result<(), IoError> {
    let path = path.as_ref();
    let bytes = write_mcap_bytes(motion, path)?;
    std::fs::write(path, bytes).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })
}
