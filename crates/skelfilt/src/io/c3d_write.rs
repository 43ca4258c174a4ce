//! C3D point data writer: Intel processor type, float storage, no analog channels.
//!
//! Layout (blocks of 512 bytes, as in the C3D User Guide, C3D.org):
//! - block 1, the header: parameter start block 2, key `0x50`, point count, 0 analog samples, first frame 1,
//!   last frame, `-1.0` scale, data start block, frame rate;
//! - from block 2, the parameter section (processor type 84, Intel): groups `POINT`, `ANALOG` and `TRIAL`;
//! - then the data: per frame and per point four little-endian `f32` words `x, y, z, residual`.
//!
//! Parameters written:
//! - `POINT:USED`, `POINT:FRAMES`, `POINT:DATA_START`, `POINT:SCALE` (`-1.0`: float storage, coordinates
//!   stored as they are), `POINT:RATE`, `POINT:UNITS` (`mm` or `m`), `POINT:LABELS` and
//!   `POINT:DESCRIPTIONS` (blank), continued in `LABELS2`, `DESCRIPTIONS2`, ... beyond 255 points (or fewer
//!   per parameter when the labels are so long that one parameter would pass the 32767-byte entry limit);
//! - `ANALOG:USED` 0, `ANALOG:RATE` 0 (no analog samples per frame, matching header word 10),
//!   `ANALOG:GEN_SCALE` 1;
//! - `TRIAL:ACTUAL_START_FIELD` and `TRIAL:ACTUAL_END_FIELD` (first and last frame as two 16-bit words, low
//!   word first), `TRIAL:CAMERA_RATE`.
//!
//! More than 65535 frames (the header's last-frame word is 16-bit): the header's last frame is 65535,
//! `POINT:FRAMES` is the integer `0xFFFF` (`-1`: "see the TRIAL group", as ezc3d writes it; ezc3d refuses a
//! float there), `TRIAL:ACTUAL_END_FIELD` holds the count as two 16-bit words (read by ezc3d and the Python
//! `c3d` package) and `POINT:LONG_FRAMES` as a float (exact up to 2^24 frames, the limit of this writer).
//!
//! Missing: a point with a `NaN` coordinate is written as `(0, 0, 0)` with residual `-1`, the C3D convention
//! for an invalid point. A coordinate that is `NaN` on one axis only makes the whole point missing (C3D has
//! one validity flag per point). A present point has residual `0` ("modelled" data in the C3D User Guide:
//! the refined output is filtered, not a raw camera reconstruction). A present point at exactly `(0, 0, 0)`
//! is written as such; [`super::read_c3d_bytes`] reads it back as missing unless
//! [`super::C3dOptions::zero_is_missing`] is off.
//!
//! Time: C3D stores a constant rate; frame `t` is read back at `t / rate` seconds (the first timestamp is not
//! kept). The rate written is [`Motion::effective_rate`] rounded to `f32`. A motion whose timestamps leave
//! that grid by more than half a frame period (variable frame rate) is refused: writing it would move samples
//! in time.
//!
//! Labels: printable ASCII, 1 to 255 bytes (a C3D character dimension is one byte), without leading or trailing
//! spaces (readers trim them); other names are an [`IoError::Unwritable`] naming the point, never truncated,
//! because a truncated label can collide with another and silently merge two points downstream. The label
//! width is the longest name; shorter names are padded with spaces.

use std::path::Path;

use super::IoError;
use crate::Motion;

// C3D parameter types: characters, 16-bit integers, 32-bit floats.
const CHAR: i8 = -1;
const INT16: i8 = 2;
const FLOAT: i8 = 4;

// Group ids of the groups written.
const POINT: u8 = 1;
const ANALOG: u8 = 2;
const TRIAL: u8 = 3;

/// The most bytes one parameter entry may span: its "offset to next" field is a signed 16-bit word.
const MAX_ENTRY: usize = 32_767;
/// The most blocks of parameters: the block count is one byte.
const MAX_PARAMETER_BLOCKS: usize = 255;
/// A missing point: `(0, 0, 0)` and residual `-1.0`, little-endian `f32` words.
const MISSING_POINT: [u8; 16] = [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x00, 0x80, 0xbf];
/// Frame counts above this need the long-frame parameters.
const HEADER_FRAMES: usize = 65_535;
/// Frame counts a float `POINT:FRAMES` holds exactly (2^24); `TRIAL:ACTUAL_END_FIELD` holds 32 bits.
const MAX_FRAMES: usize = 1 << 24;

/// The parameter section being built: entries are chained by their "offset to next" fields.
struct Parameters {
    bytes: Vec<u8>,
    /// Where the "offset to next" field of the last entry lies.
    last_link: Option<usize>,
}

impl Parameters {
    fn new() -> Self {
        // Byte 1: first parameter block (conventionally 1), key 0x50, block count (set at the end), Intel.
        Self {
            bytes: vec![1, 0x50, 0, 84],
            last_link: None,
        }
    }

    /// Starts an entry: name length, signed id, name, and a link to fill once the entry is complete.
    fn start(&mut self, id: i8, name: &str) {
        let len = u8::try_from(name.len()).unwrap_or(u8::MAX);
        self.bytes.push(len);
        self.bytes.push(id.cast_unsigned());
        self.bytes.extend_from_slice(name.as_bytes());
        self.last_link = Some(self.bytes.len());
        self.bytes.extend_from_slice(&[0, 0]);
    }

    /// Ends the entry started last: a description, then the link from the entry's link field to here.
    fn finish(&mut self, description: &str) -> Result<(), String> {
        let desc = &description.as_bytes()[..description.len().min(255)];
        self.bytes.push(u8::try_from(desc.len()).unwrap_or(u8::MAX));
        self.bytes.extend_from_slice(desc);
        let link = self.last_link.unwrap_or(0);
        let next = self.bytes.len() - link;
        let next = u16::try_from(next)
            .ok()
            .filter(|&n| usize::from(n) <= MAX_ENTRY)
            .ok_or_else(|| {
                format!("a parameter entry of {next} bytes passes the C3D limit of {MAX_ENTRY}")
            })?;
        self.bytes[link..link + 2].copy_from_slice(&next.to_le_bytes());
        Ok(())
    }

    fn group(&mut self, id: u8, name: &str, description: &str) -> Result<(), String> {
        self.start(-id.cast_signed(), name);
        self.finish(description)
    }

    fn parameter(
        &mut self,
        group: u8,
        name: &str,
        kind: i8,
        dims: &[u8],
        data: &[u8],
        description: &str,
    ) -> Result<(), String> {
        self.start(group.cast_signed(), name);
        self.bytes.push(kind.cast_unsigned());
        self.bytes.push(u8::try_from(dims.len()).unwrap_or(u8::MAX));
        self.bytes.extend_from_slice(dims);
        self.bytes.extend_from_slice(data);
        self.finish(description)
    }

    fn int16(&mut self, group: u8, name: &str, values: &[u16], description: &str) -> Result<(), String> {
        let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let dims = if values.len() == 1 {
            Vec::new()
        } else {
            vec![u8::try_from(values.len()).unwrap_or(u8::MAX)]
        };
        self.parameter(group, name, INT16, &dims, &data, description)
    }

    fn float(&mut self, group: u8, name: &str, value: f32, description: &str) -> Result<(), String> {
        self.parameter(group, name, FLOAT, &[], &value.to_le_bytes(), description)
    }

    /// A character array: `strings.len()` strings padded with spaces to `width` (at least 1) bytes.
    fn strings(
        &mut self,
        group: u8,
        name: &str,
        strings: &[&str],
        width: usize,
        description: &str,
    ) -> Result<(), String> {
        let width = width.max(1);
        let mut data = Vec::with_capacity(width * strings.len());
        for s in strings {
            data.extend_from_slice(s.as_bytes());
            data.resize(data.len() + width - s.len(), b' ');
        }
        let w = u8::try_from(width).map_err(|_| format!("{name}: strings of {width} bytes pass 255"))?;
        let n =
            u8::try_from(strings.len()).map_err(|_| format!("{name}: {} strings pass 255", strings.len()))?;
        self.parameter(group, name, CHAR, &[w, n], &data, description)
    }

    /// One string (`dims = [len]`).
    fn string(&mut self, group: u8, name: &str, value: &str, description: &str) -> Result<(), String> {
        let w = u8::try_from(value.len())
            .map_err(|_| format!("{name}: a string of {} bytes passes 255", value.len()))?;
        self.parameter(group, name, CHAR, &[w], value.as_bytes(), description)
    }

    /// Ends the chain (the last link is 0), pads to whole blocks; the section and its block count.
    fn close(mut self) -> Result<(Vec<u8>, usize), String> {
        if let Some(link) = self.last_link {
            self.bytes[link..link + 2].copy_from_slice(&[0, 0]);
        }
        let blocks = self.bytes.len().div_ceil(512);
        if blocks > MAX_PARAMETER_BLOCKS {
            return Err(format!(
                "the parameters need {blocks} blocks of 512 bytes, more than the C3D limit of {MAX_PARAMETER_BLOCKS}"
            ));
        }
        self.bytes[2] = u8::try_from(blocks).unwrap_or(u8::MAX);
        self.bytes.resize(blocks * 512, 0);
        Ok((self.bytes, blocks))
    }
}

/// The rate to write, checked against the timestamps: `Err` names the first frame off the grid.
fn constant_rate(motion: &Motion) -> Result<f32, String> {
    let rate = motion
        .effective_rate()
        .ok_or_else(|| "C3D needs a frame rate and the motion has none".to_owned())?;
    #[expect(
        clippy::cast_possible_truncation,
        reason = "a frame rate is stored as f32 in C3D"
    )]
    let rate32 = rate as f32;
    if !(rate32.is_finite() && rate32 > 0.0) {
        return Err(format!("frame rate {rate} Hz does not fit a C3D float"));
    }
    let ts = motion.timestamps_ns();
    let t0 = ts.first().copied().unwrap_or(0);
    let period_ns = 1e9 / rate;
    for (t, &ns) in ts.iter().enumerate() {
        let expected = t as f64 * period_ns;
        let off = (ns - t0) as f64 - expected;
        if off.abs() > 0.5 * period_ns {
            return Err(format!(
                "frame {t} at {:.9} s is off the {rate} Hz grid by {:.6} s; C3D stores a constant frame rate",
                (ns - t0) as f64 * 1e-9,
                off * 1e-9
            ));
        }
    }
    Ok(rate32)
}

/// The label width, after checking every name.
fn label_width(motion: &Motion) -> Result<usize, String> {
    let mut width = 1;
    for (j, n) in motion.names().iter().enumerate() {
        let printable = n.bytes().all(|b| (0x20..0x7f).contains(&b));
        if n.is_empty() || n.len() > 255 || !printable || n.trim() != n {
            return Err(format!(
                "point {j} name {} must be 1 to 255 bytes of printable ASCII without surrounding spaces",
                super::trc::quoted(n)
            ));
        }
        width = width.max(n.len());
    }
    Ok(width)
}

/// `key`, `key2`, `key3`, ...
fn numbered(key: &str, k: usize) -> String {
    if k == 0 {
        key.to_owned()
    } else {
        format!("{key}{}", k + 1)
    }
}

fn parameters(motion: &Motion, rate: f32, width: usize, data_start: u16) -> Result<Parameters, String> {
    let frames = motion.frames();
    let points = u16::try_from(motion.points())
        .map_err(|_| format!("{} points pass the C3D limit of 65535", motion.points()))?;
    let mut p = Parameters::new();
    p.group(POINT, "POINT", "3-D point parameters")?;
    p.int16(POINT, "USED", &[points], "Number of 3-D points")?;
    if let Ok(f) = u16::try_from(frames) {
        p.int16(POINT, "FRAMES", &[f], "Number of frames")?;
    } else {
        // ezc3d needs an integer here: -1 (0xFFFF) says "see TRIAL:ACTUAL_END_FIELD".
        p.int16(
            POINT,
            "FRAMES",
            &[u16::MAX],
            "Number of frames (more than 65535: see TRIAL)",
        )?;
        #[expect(
            clippy::cast_precision_loss,
            reason = "frames <= 2^24 are checked by the caller"
        )]
        let f = frames as f32;
        p.float(POINT, "LONG_FRAMES", f, "Number of frames")?;
    }
    p.int16(POINT, "DATA_START", &[data_start], "First block of 3-D data")?;
    p.float(
        POINT,
        "SCALE",
        -1.0,
        "Negative: float storage, coordinates as stored",
    )?;
    p.float(POINT, "RATE", rate, "3-D frame rate (Hz)")?;
    p.string(POINT, "UNITS", motion.units().symbol(), "Length units")?;
    let names: Vec<&str> = motion.names().iter().map(String::as_str).collect();
    // Bytes of one entry besides its strings: name, link, type, dims, description.
    let per_chunk = ((MAX_ENTRY - 64) / width).clamp(1, 255);
    let blank = vec![" "; per_chunk];
    for (k, chunk) in names.chunks(per_chunk).enumerate() {
        p.strings(POINT, &numbered("LABELS", k), chunk, width, "Point labels")?;
        p.strings(
            POINT,
            &numbered("DESCRIPTIONS", k),
            &blank[..chunk.len()],
            1,
            "Point descriptions",
        )?;
    }
    if names.is_empty() {
        p.strings(POINT, "LABELS", &[], 1, "Point labels")?;
        p.strings(POINT, "DESCRIPTIONS", &[], 1, "Point descriptions")?;
    }
    p.group(ANALOG, "ANALOG", "Analog data parameters")?;
    p.int16(ANALOG, "USED", &[0], "Number of analog channels")?;
    // 0: no analog samples per frame, as the header's word 10 says (readers check that the two agree).
    p.float(ANALOG, "RATE", 0.0, "Analog sample rate (Hz)")?;
    p.float(ANALOG, "GEN_SCALE", 1.0, "Analog general scale")?;
    p.group(TRIAL, "TRIAL", "Trial parameters")?;
    let last = u32::try_from(frames).unwrap_or(u32::MAX);
    // The low and high 16-bit words of the frame count (the masks make the casts exact).
    let end = [(last & 0xffff) as u16, (last >> 16) as u16];
    p.int16(
        TRIAL,
        "ACTUAL_START_FIELD",
        &[1, 0],
        "First frame (low word, high word)",
    )?;
    p.int16(
        TRIAL,
        "ACTUAL_END_FIELD",
        &end,
        "Last frame (low word, high word)",
    )?;
    p.float(TRIAL, "CAMERA_RATE", rate, "Camera rate (Hz)")?;
    Ok(p)
}

/// Encodes a motion as a C3D file: Intel processor type, float storage (`POINT:SCALE` -1), point data only;
/// `name` is used in errors.
///
/// - Parameters: `POINT` (`USED`, `FRAMES`, `DATA_START`, `SCALE`, `RATE`, `UNITS` `mm` or `m`, `LABELS`
///   and blank `DESCRIPTIONS`, continued in `LABELS2`, ... beyond 255 points), `ANALOG` (`USED` 0,
///   `RATE` 0, `GEN_SCALE` 1), `TRIAL` (`ACTUAL_START_FIELD`, `ACTUAL_END_FIELD`, `CAMERA_RATE`).
/// - Data: per frame and point `x, y, z, residual` as `f32`. A point with any `NaN` coordinate is missing:
///   `(0, 0, 0)` with residual `-1`. A present point has residual `0`. A present point at exactly `(0, 0, 0)`
///   is written as it is, and [`super::read_c3d_bytes`] reads it as missing unless
///   [`super::C3dOptions::zero_is_missing`] is off.
/// - More than 65535 frames: header last frame 65535, `POINT:FRAMES` `0xFFFF` (as ezc3d writes it), the count
///   in `TRIAL:ACTUAL_END_FIELD` (two 16-bit words) and `POINT:LONG_FRAMES` (float); at most 2^24 frames.
///   The file then ends with the last frame, not padded to a whole block (ezc3d reads such a file's frames up
///   to its end).
/// - Time: the rate is [`Motion::effective_rate`] as `f32`; frame `t` reads back at `t / rate` seconds (the
///   first timestamp is not kept); timestamps more than half a period off that grid are refused.
/// - Labels: 1 to 255 bytes of printable ASCII without surrounding spaces, padded to the longest; never
///   truncated (a cut label could collide with another and merge two points downstream).
///
/// Reading the bytes back with [`super::read_c3d_bytes`] gives the positions rounded to `f32`, the same
/// names, units and frame count, and the rate rounded to `f32`.
///
/// # Errors
/// [`IoError::Unwritable`] naming `name` and the reason when the motion has no frame rate or a variable one,
/// more than 65535 points or 2^24 frames, a name that is not a valid label, a coordinate that is infinite
/// or out of the `f32` range (naming the frame and point), or parameters beyond the C3D size limits.
pub fn write_c3d_bytes(motion: &Motion, name: impl AsRef<Path>) -> Result<Vec<u8>, IoError> {
    let path = name.as_ref();
    let unwritable = |reason: String| IoError::Unwritable {
        path: path.to_path_buf(),
        reason,
    };
    let (frames, points) = (motion.frames(), motion.points());
    if frames > MAX_FRAMES {
        return Err(unwritable(format!(
            "{frames} frames pass the C3D limit of {MAX_FRAMES} (2^24)"
        )));
    }
    let rate = constant_rate(motion).map_err(unwritable)?;
    let width = label_width(motion).map_err(unwritable)?;
    // The data start depends on the parameter size, which does not depend on the data start's value.
    let (_, blocks) = parameters(motion, rate, width, 0)
        .and_then(Parameters::close)
        .map_err(unwritable)?;
    let data_block = 2 + blocks;
    let data_start =
        u16::try_from(data_block).map_err(|_| unwritable(format!("data start block {data_block}")))?;
    let (params, _) = parameters(motion, rate, width, data_start)
        .and_then(Parameters::close)
        .map_err(unwritable)?;

    let mut header = [0u8; 512];
    header[0] = 2;
    header[1] = 0x50;
    header[2..4].copy_from_slice(&u16::try_from(points).unwrap_or(u16::MAX).to_le_bytes());
    // Word 3: analog samples per frame (0). Words 4-5: first and last frame.
    header[6..8].copy_from_slice(&1u16.to_le_bytes());
    let last = u16::try_from(frames.min(HEADER_FRAMES)).unwrap_or(u16::MAX);
    header[8..10].copy_from_slice(&last.to_le_bytes());
    // Word 6: maximum interpolation gap, 0. Words 7-8: scale. Word 9: data start. Words 11-12: rate.
    header[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
    header[16..18].copy_from_slice(&data_start.to_le_bytes());
    header[20..24].copy_from_slice(&rate.to_le_bytes());

    let data_len = frames * points * 16;
    let mut out = Vec::with_capacity((512 + params.len() + data_len).div_ceil(512) * 512);
    out.extend_from_slice(&header);
    out.extend_from_slice(&params);
    for t in 0..frames {
        for (j, p) in motion.frame(t).chunks_exact(3).enumerate() {
            if p.iter().any(|v| v.is_nan()) {
                out.extend_from_slice(&MISSING_POINT);
                continue;
            }
            for &v in p {
                #[expect(
                    clippy::cast_possible_truncation,
                    reason = "C3D float storage is f32; overflow is checked"
                )]
                let v32 = v as f32;
                if !v32.is_finite() {
                    return Err(unwritable(format!(
                        "frame {t}, point {j} ({}): coordinate {v} does not fit a C3D float",
                        super::trc::quoted(&motion.names()[j])
                    )));
                }
                out.extend_from_slice(&v32.to_le_bytes());
            }
            out.extend_from_slice(&0.0f32.to_le_bytes());
        }
    }
    if frames <= HEADER_FRAMES {
        // Whole blocks. Not beyond 65535 frames: ezc3d then reads frames up to the end of the file.
        out.resize(out.len().div_ceil(512) * 512, 0);
    }
    Ok(out)
}
