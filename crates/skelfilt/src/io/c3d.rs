//! C3D point data: a focused reader of the header, the parameter section and the 3D point block.
//!
//! What is read, and from where (parameters win over the header where both exist, except the data start):
//! - processor type (byte 4 of the parameter section): Intel (84, little-endian), DEC (85, little-endian
//!   integers, VAX F-floats), SGI/MIPS (86, big-endian);
//! - points: `POINT:USED` (header word 2); labels: `POINT:LABELS`, then `LABELS2`, `LABELS3`, ... for files
//!   with more than 255 points (a point without a label is called `Point<n>`, from 1);
//! - scale: `POINT:SCALE` (header words 7-8); negative means float storage, whose values are used as stored;
//!   integer values are multiplied by the scale;
//! - rate: `POINT:RATE` (header words 11-12); timestamps are `t / rate` seconds from 0;
//! - units: `POINT:UNITS` (`mm`, `m`; `cm` is converted to millimetres; empty or absent means millimetres);
//! - frames: header words 4-5 (`last - first + 1`); when the header cannot hold the count (last frame 65535,
//!   or last before first): `TRIAL:ACTUAL_END_FIELD - TRIAL:ACTUAL_START_FIELD + 1` (each two 16-bit words),
//!   else `POINT:LONG_FRAMES`, else `POINT:FRAMES`;
//! - data start: header word 9, or `POINT:DATA_START` when the header word is 0; analog samples interleaved
//!   with the points: header word 3 (total analog samples per 3D frame).
//!
//! Missing: a negative residual word (4th word of each point) or a `NaN` coordinate, and by default an exact
//! `(0, 0, 0)` point ([`C3dOptions::zero_is_missing`]).
//!
//! Model outputs (Plug-in-Gait angles, forces, moments, powers, scalars, reactions, listed by name in
//! `POINT:ANGLES`, `POINT:FORCES`, `POINT:MOMENTS`, `POINT:POWERS`, `POINT:SCALARS` and `POINT:REACTIONS`) are
//! stored as points but are not positions; they are left out unless [`C3dOptions::include_model_outputs`].
//!
//! Robustness: the parameter walk stops at the first entry that is out of the file, has an unknown type, or
//! ends the chain (offset 0, name length 0); what was read until then is used. The point block is checked
//! against the file length before anything is allocated, so an absurd frame or point count is an
//! [`IoError::Binary`] naming the byte offset and the counts, never a huge allocation.

use std::collections::HashMap;
use std::path::Path;

use super::IoError;
use crate::{Motion, Units};

/// Options of the C3D reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct C3dOptions {
    /// Keep model outputs (angles, forces, moments, powers, scalars, reactions) as points. Default `false`.
    pub include_model_outputs: bool,
    /// Treat an exact `(0, 0, 0)` point as missing (the C3D convention for "not seen"). Default `true`.
    pub zero_is_missing: bool,
}

impl Default for C3dOptions {
    fn default() -> Self {
        Self {
            include_model_outputs: false,
            zero_is_missing: true,
        }
    }
}

/// Groups whose parameters name model outputs stored as points.
const MODEL_OUTPUT_PARAMETERS: [&str; 6] = ["ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS"];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Processor {
    Intel,
    Dec,
    Sgi,
}

struct Param {
    group: u8,
    name: String,
    kind: i8,
    dims: Vec<usize>,
    offset: usize,
    len: usize,
}

struct Reader<'a> {
    bytes: &'a [u8],
    path: &'a Path,
    processor: Processor,
}

/// A VAX F-float (`DEC` processor) from its four bytes in file order.
fn dec_f32(b: [u8; 4]) -> f32 {
    let bits = u32::from_le_bytes([b[2], b[3], b[0], b[1]]);
    let exponent = (bits >> 23) & 0xff;
    match exponent {
        0 => 0.0,
        // Same bits read as IEEE are 4 times the VAX value (bias 128 vs 127, hidden bit 0.1f vs 1.f).
        1 | 2 => f32::from_bits(bits) / 4.0,
        _ => f32::from_bits(bits - (2 << 23)),
    }
}

impl Reader<'_> {
    fn err(
        &self,
        offset: usize,
        location: impl Into<String>,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> IoError {
        IoError::Binary {
            path: self.path.to_path_buf(),
            offset: offset as u64,
            location: location.into(),
            expected: expected.into(),
            found: found.into(),
        }
    }

    fn take<const N: usize>(&self, offset: usize, location: &str) -> Result<[u8; N], IoError> {
        offset
            .checked_add(N)
            .and_then(|end| self.bytes.get(offset..end))
            .and_then(|s| <[u8; N]>::try_from(s).ok())
            .ok_or_else(|| {
                self.err(
                    offset,
                    location,
                    format!("{N} more bytes"),
                    format!("end of file at byte {}", self.bytes.len()),
                )
            })
    }

    fn u16_at(&self, offset: usize, location: &str) -> Result<u16, IoError> {
        let b = self.take::<2>(offset, location)?;
        Ok(match self.processor {
            Processor::Sgi => u16::from_be_bytes(b),
            _ => u16::from_le_bytes(b),
        })
    }

    fn i16_at(&self, offset: usize, location: &str) -> Result<i16, IoError> {
        let b = self.take::<2>(offset, location)?;
        Ok(match self.processor {
            Processor::Sgi => i16::from_be_bytes(b),
            _ => i16::from_le_bytes(b),
        })
    }

    fn f32_at(&self, offset: usize, location: &str) -> Result<f32, IoError> {
        let b = self.take::<4>(offset, location)?;
        Ok(self.f32_from(b))
    }

    fn f32_from(&self, b: [u8; 4]) -> f32 {
        match self.processor {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Sgi => f32::from_be_bytes(b),
            Processor::Dec => dec_f32(b),
        }
    }

    /// Walks the parameter section from `start`; stops quietly at the first entry that does not fit.
    fn parameters(&self, start: usize) -> (HashMap<u8, String>, Vec<Param>) {
        let mut groups = HashMap::new();
        let mut params = Vec::new();
        let mut pos = start;
        let b = self.bytes;
        while let (Some(&len_byte), Some(&id_byte)) = (b.get(pos), b.get(pos + 1)) {
            let name_len = usize::from(len_byte.cast_signed().unsigned_abs());
            let id = id_byte.cast_signed();
            if name_len == 0 || id == 0 {
                break;
            }
            let Some(name) = b.get(pos + 2..pos + 2 + name_len) else {
                break;
            };
            let name = String::from_utf8_lossy(name).trim().to_ascii_uppercase();
            let off_pos = pos + 2 + name_len;
            let Ok(next) = self.u16_at(off_pos, "parameter") else {
                break;
            };
            if id < 0 {
                groups.insert(id.unsigned_abs(), name);
            } else if let Some(p) = self.parameter(id.unsigned_abs(), name, off_pos + 2) {
                params.push(p);
            }
            if next == 0 {
                break;
            }
            pos = off_pos + usize::from(next);
        }
        (groups, params)
    }

    /// One parameter's description: type, dimensions and where its data lies; `None` if it does not fit.
    fn parameter(&self, group: u8, name: String, at: usize) -> Option<Param> {
        let b = self.bytes;
        let kind = b.get(at)?.cast_signed();
        let ndims = usize::from(*b.get(at + 1)?);
        let dims: Vec<usize> = b
            .get(at + 2..at + 2 + ndims)?
            .iter()
            .map(|&d| usize::from(d))
            .collect();
        let size: usize = match kind {
            -1 | 1 => 1,
            2 => 2,
            4 => 4,
            _ => return None,
        };
        let offset = at + 2 + ndims;
        let len = dims.iter().try_fold(size, |acc, &d| acc.checked_mul(d))?;
        b.get(offset..offset.checked_add(len)?)?;
        Some(Param {
            group,
            name,
            kind,
            dims,
            offset,
            len,
        })
    }
}

struct Params<'a> {
    groups: HashMap<u8, String>,
    list: Vec<Param>,
    reader: &'a Reader<'a>,
}

impl Params<'_> {
    fn get(&self, group: &str, name: &str) -> Option<&Param> {
        self.list
            .iter()
            .find(|p| p.name == name && self.groups.get(&p.group).is_some_and(|g| g == group))
    }

    /// The first value as a non-negative integer (16-bit integers read as unsigned, as counts are).
    fn uint(&self, group: &str, name: &str) -> Option<u32> {
        let p = self.get(group, name)?;
        if p.len == 0 {
            return None;
        }
        let r = self.reader;
        match p.kind {
            1 => Some(u32::from(r.bytes[p.offset])),
            2 => r.u16_at(p.offset, "").ok().map(u32::from),
            4 => {
                let v = r.f32_at(p.offset, "").ok()?;
                if (0.0..4.0e9).contains(&v) {
                    #[expect(
                        clippy::cast_possible_truncation,
                        clippy::cast_sign_loss,
                        reason = "range checked"
                    )]
                    let n = v.round() as u32;
                    Some(n)
                } else {
                    None
                }
            }
            _ => None,
        }
    }

    /// Two 16-bit words, low first, as one count (`TRIAL:ACTUAL_START_FIELD`, `TRIAL:ACTUAL_END_FIELD`).
    fn two_words(&self, group: &str, name: &str) -> Option<u32> {
        let p = self.get(group, name)?;
        if p.kind != 2 || p.len < 4 {
            return None;
        }
        let r = self.reader;
        let low = r.u16_at(p.offset, "").ok()?;
        let high = r.u16_at(p.offset + 2, "").ok()?;
        Some(u32::from(low) | (u32::from(high) << 16))
    }

    /// The frame count of a file with more than 65535 frames: `TRIAL:ACTUAL_END_FIELD - ACTUAL_START_FIELD + 1`
    /// (ezc3d, Vicon), else `POINT:LONG_FRAMES`; `None` when neither is there.
    fn long_frames(&self) -> Option<u32> {
        let end = self.two_words("TRIAL", "ACTUAL_END_FIELD");
        let start = self.two_words("TRIAL", "ACTUAL_START_FIELD").unwrap_or(1).max(1);
        end.filter(|&e| e >= start)
            .map(|e| e - start + 1)
            .or_else(|| self.uint("POINT", "LONG_FRAMES"))
    }

    /// The first value as a float, with where it lies.
    fn float(&self, group: &str, name: &str) -> Option<(f32, usize)> {
        let p = self.get(group, name)?;
        if p.len == 0 {
            return None;
        }
        let r = self.reader;
        let v = match p.kind {
            4 => r.f32_at(p.offset, "").ok()?,
            2 => f32::from(r.i16_at(p.offset, "").ok()?),
            1 => f32::from(r.bytes[p.offset]),
            _ => return None,
        };
        Some((v, p.offset))
    }

    /// A character parameter as strings: the first dimension is the length of each, the others count them.
    fn strings(&self, group: &str, name: &str) -> Option<(Vec<String>, usize)> {
        let p = self.get(group, name)?;
        if p.kind != -1 {
            return None;
        }
        let data = &self.reader.bytes[p.offset..p.offset + p.len];
        let width = p.dims.first().copied().unwrap_or(1);
        if width == 0 {
            return Some((Vec::new(), p.offset));
        }
        let strings = data
            .chunks(width)
            .map(|c| {
                String::from_utf8_lossy(c)
                    .trim_matches(|ch: char| ch == '\0' || ch.is_whitespace())
                    .to_owned()
            })
            .collect();
        Some((strings, p.offset))
    }
}

/// Parses the bytes of a C3D file; `name` is used in errors.
///
/// # Errors
/// [`IoError::Binary`] with the byte offset, the structure and what was expected, for a file that is not a
/// C3D, has an unknown processor type, a zero scale or rate, unknown units, or fewer bytes than its header and
/// parameters announce; [`IoError::Motion`] if the result is inconsistent.
#[expect(
    clippy::too_many_lines,
    reason = "one linear pass over header, parameters and data; pieces would pass a dozen locals around"
)]
pub fn read_c3d_bytes(bytes: &[u8], name: impl AsRef<Path>, options: &C3dOptions) -> Result<Motion, IoError> {
    let path = name.as_ref();
    let mut r = Reader {
        bytes,
        path,
        processor: Processor::Intel,
    };
    let [first, key] = r.take::<2>(0, "header")?;
    if key != 0x50 || first == 0 {
        return Err(r.err(
            0,
            "header",
            "a parameter block number and the key byte 0x50 (a C3D file)",
            format!("bytes {first:#04x} {key:#04x}"),
        ));
    }
    let param_start = (usize::from(first) - 1) * 512;
    let [_, _, _, processor] = r.take::<4>(param_start, "parameter section start")?;
    r.processor = match processor {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Sgi,
        p => {
            return Err(r.err(
                param_start + 3,
                "parameter section start",
                "processor type 84 (Intel), 85 (DEC) or 86 (SGI/MIPS)",
                p.to_string(),
            ));
        }
    };
    let h_points = r.u16_at(2, "header word 2 (points)")?;
    let h_analog = r.u16_at(4, "header word 3 (analog samples per frame)")?;
    let h_first = r.u16_at(6, "header word 4 (first frame)")?;
    let h_last = r.u16_at(8, "header word 5 (last frame)")?;
    let h_scale = r.f32_at(12, "header words 7-8 (scale)")?;
    let h_data_start = r.u16_at(16, "header word 9 (data start)")?;
    let h_rate = r.f32_at(20, "header words 11-12 (rate)")?;
    let (groups, list) = r.parameters(param_start + 4);
    let params = Params {
        groups,
        list,
        reader: &r,
    };

    let points = params.uint("POINT", "USED").unwrap_or(u32::from(h_points)) as usize;
    if points > usize::from(u16::MAX) {
        // Only a float-typed POINT:USED can say more: with no frames the size check below passes, and a label
        // would be made up for each of billions of points.
        let at = params.get("POINT", "USED").map_or(2, |p| p.offset);
        return Err(r.err(
            at,
            "parameter POINT:USED",
            "a point count of at most 65535 (C3D keeps it in 16 bits)",
            points.to_string(),
        ));
    }
    let (scale, scale_at, scale_loc) = match params.float("POINT", "SCALE") {
        Some((s, at)) => (s, at, "parameter POINT:SCALE"),
        None => (h_scale, 12, "header words 7-8 (scale)"),
    };
    if !(scale.is_finite() && scale != 0.0) {
        return Err(r.err(scale_at, scale_loc, "a finite non-zero scale", scale.to_string()));
    }
    let float_storage = scale < 0.0;
    let (rate, rate_at, rate_loc) = match params.float("POINT", "RATE") {
        Some((v, at)) => (v, at, "parameter POINT:RATE"),
        None => (h_rate, 20, "header words 11-12 (rate)"),
    };
    if !(rate.is_finite() && rate > 0.0) {
        return Err(r.err(rate_at, rate_loc, "a positive frame rate", rate.to_string()));
    }
    let data_start = if h_data_start > 0 {
        usize::from(h_data_start)
    } else {
        params
            .uint("POINT", "DATA_START")
            .filter(|&d| d > 0)
            .ok_or_else(|| r.err(16, "header word 9 (data start)", "a data start block > 0", "0"))?
            as usize
    };
    let frames = if h_last >= h_first && h_last != u16::MAX {
        usize::from(h_last - h_first) + 1
    } else {
        match params.long_frames().or_else(|| params.uint("POINT", "FRAMES")) {
            Some(f) => f as usize,
            None if h_last >= h_first => usize::from(h_last - h_first) + 1,
            None => 0,
        }
    };

    let (units, unit_factor) = match params.strings("POINT", "UNITS") {
        None => (Units::Mm, 1.0),
        Some((u, at)) => {
            let u = u.first().map_or("", String::as_str);
            match u.trim().to_ascii_lowercase().as_str() {
                "" => (Units::Mm, 1.0),
                "cm" => (Units::Mm, 10.0),
                other => match Units::parse(other) {
                    Some(units) => (units, 1.0),
                    None => {
                        return Err(r.err(
                            at,
                            "parameter POINT:UNITS",
                            "units `mm`, `cm` or `m`",
                            format!("`{u}`"),
                        ));
                    }
                },
            }
        }
    };

    let word = if float_storage { 4 } else { 2 };
    let data_offset = (data_start - 1) * 512;
    let frame_bytes = points
        .checked_mul(4)
        .and_then(|p| p.checked_add(usize::from(h_analog)))
        .and_then(|w| w.checked_mul(word));
    let need = frame_bytes.and_then(|fb| fb.checked_mul(frames));
    let available = bytes.len().saturating_sub(data_offset);
    let (Some(frame_bytes), Some(need)) = (frame_bytes, need) else {
        return Err(r.err(
            data_offset,
            "point data",
            "a frame size that fits in memory",
            format!("{points} points"),
        ));
    };
    if need > available || (frames > 0 && frame_bytes == 0) {
        return Err(r.err(
            data_offset,
            "point data",
            format!(
                "{frames} frames x {frame_bytes} bytes ({points} points, {h_analog} analog samples, {word}-byte words) = {need} bytes"
            ),
            format!("{available} bytes to the end of the file"),
        ));
    }

    let mut labels: Vec<String> = Vec::new();
    for k in 1.. {
        let key = if k == 1 {
            "LABELS".to_owned()
        } else {
            format!("LABELS{k}")
        };
        match params.strings("POINT", &key) {
            Some((l, _)) if labels.len() < points => labels.extend(l),
            _ => break,
        }
    }
    labels.truncate(points);
    for (i, l) in labels.iter_mut().enumerate() {
        if l.is_empty() {
            *l = format!("Point{}", i + 1);
        }
    }
    while labels.len() < points {
        labels.push(format!("Point{}", labels.len() + 1));
    }
    let excluded: Vec<String> = if options.include_model_outputs {
        Vec::new()
    } else {
        MODEL_OUTPUT_PARAMETERS
            .iter()
            .filter_map(|p| params.strings("POINT", p))
            .flat_map(|(v, _)| v)
            .filter(|s| !s.is_empty())
            .collect()
    };
    let keep: Vec<usize> = (0..points).filter(|&j| !excluded.contains(&labels[j])).collect();
    let names: Vec<String> = keep.iter().map(|&j| labels[j].clone()).collect();

    let scale = f64::from(scale);
    let mut positions = Vec::with_capacity(frames * keep.len() * 3);
    for t in 0..frames {
        let frame_at = data_offset + t * frame_bytes;
        for &j in &keep {
            let at = frame_at + j * 4 * word;
            let (xyz, missing) = if float_storage {
                let v: [f32; 4] = std::array::from_fn(|k| {
                    let o = at + 4 * k;
                    r.f32_from([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]])
                });
                ([f64::from(v[0]), f64::from(v[1]), f64::from(v[2])], v[3] < 0.0)
            } else {
                let v: [i16; 4] = std::array::from_fn(|k| {
                    let o = at + 2 * k;
                    let b = [bytes[o], bytes[o + 1]];
                    if r.processor == Processor::Sgi {
                        i16::from_be_bytes(b)
                    } else {
                        i16::from_le_bytes(b)
                    }
                });
                (
                    [
                        f64::from(v[0]) * scale,
                        f64::from(v[1]) * scale,
                        f64::from(v[2]) * scale,
                    ],
                    v[3] < 0,
                )
            };
            let missing = missing
                || xyz.iter().any(|v| !v.is_finite())
                || (options.zero_is_missing && xyz.iter().all(|&v| v == 0.0));
            if missing {
                positions.extend_from_slice(&[f64::NAN; 3]);
            } else {
                positions.extend(xyz.iter().map(|v| v * unit_factor));
            }
        }
    }
    Motion::from_rate(positions, frames, names, units, f64::from(rate)).map_err(|source| IoError::Motion {
        path: path.to_path_buf(),
        source,
    })
}
