//! The motion data model: `T` frames x `J` points x 3 coordinates, with names, units, time and provenance.

use serde::{Deserialize, Serialize};
use skelfilt_filters::Provenance;

/// Length unit of a [`Motion`]'s coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Millimetres.
    Mm,
    /// Metres.
    M,
}

impl Units {
    /// Size of one unit in metres.
    pub const fn metres(self) -> f64 {
        match self {
            Self::Mm => 1e-3,
            Self::M => 1.0,
        }
    }

    /// Parses a unit string as found in TRC and C3D files (`"mm"`, `"m"`, case-insensitive, trimmed).
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Some(Self::Mm),
            "m" | "meter" | "meters" | "metre" | "metres" => Some(Self::M),
            _ => None,
        }
    }

    /// The unit's symbol (`"mm"` or `"m"`).
    pub const fn symbol(self) -> &'static str {
        match self {
            Self::Mm => "mm",
            Self::M => "m",
        }
    }
}

/// A data problem found while building or changing a [`Motion`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// The positions buffer does not hold `frames * points * 3` values.
    #[error("positions hold {got} values, expected {frames} frames x {points} points x 3 = {}", frames * points * 3)]
    PositionsLength {
        /// Frames.
        frames: usize,
        /// Points.
        points: usize,
        /// Values given.
        got: usize,
    },
    /// The number of point names differs from the number of points.
    #[error("{got} point names for {points} points")]
    NamesLength {
        /// Points.
        points: usize,
        /// Names given.
        got: usize,
    },
    /// The number of timestamps differs from the number of frames.
    #[error("{got} timestamps for {frames} frames")]
    TimestampsLength {
        /// Frames.
        frames: usize,
        /// Timestamps given.
        got: usize,
    },
    /// Timestamps must strictly increase.
    #[error("timestamp of frame {frame} ({t_ns} ns) does not follow frame {} ({prev_ns} ns)", frame - 1)]
    TimestampsNotIncreasing {
        /// Offending frame.
        frame: usize,
        /// Its timestamp.
        t_ns: i64,
        /// The previous frame's timestamp.
        prev_ns: i64,
    },
    /// Frame rate must be finite and positive.
    #[error("frame rate must be finite and > 0, got {0}")]
    BadRate(f64),
    /// Resampling at this rate would make a motion too large to hold (see `ops::resample::MAX_COORDINATES`).
    #[error("resampling at {rate} Hz would make {frames} frames, too many to hold")]
    TooManyFrames {
        /// The rate asked for, Hz.
        rate: f64,
        /// Frames the grid would have.
        frames: usize,
    },
    /// A bone names a point index that does not exist.
    #[error("bone {bone} ({parent}, {child}) refers to a point >= {points}")]
    BadBone {
        /// Bone index.
        bone: usize,
        /// Parent point index.
        parent: usize,
        /// Child point index.
        child: usize,
        /// Number of points.
        points: usize,
    },
    /// A bone names a point that the motion does not have.
    #[error("bone ({parent} -> {child}) names an unknown point `{missing}`")]
    UnknownBonePoint {
        /// Parent name.
        parent: String,
        /// Child name.
        child: String,
        /// The name not found.
        missing: String,
    },
    /// The confidence buffer does not hold `frames * points` values.
    #[error("confidence holds {got} values, expected {frames} frames x {points} points")]
    ConfidenceLength {
        /// Frames.
        frames: usize,
        /// Points.
        points: usize,
        /// Values given.
        got: usize,
    },
    /// The provenance buffer does not hold `frames * points * 3` flags.
    #[error("provenance holds {got} flags, expected {expected}")]
    ProvenanceLength {
        /// Flags expected.
        expected: usize,
        /// Flags given.
        got: usize,
    },
}

/// A recording: `frames` x `points` x 3 coordinates (`f64`, `NaN` = missing), frame-major and point-major:
/// the coordinate `axis` of point `j` at frame `t` is `positions[(t * points + j) * 3 + axis]`.
///
/// Time is kept as strictly increasing integer nanoseconds per frame, plus the nominal frame rate when the
/// source has one. Every coordinate carries a [`Provenance`] flag; a freshly built motion flags finite values
/// [`Provenance::Measured`] and `NaN` values [`Provenance::Missing`].
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    frames: usize,
    points: usize,
    positions: Vec<f64>,
    names: Vec<String>,
    units: Units,
    rate: Option<f64>,
    timestamps_ns: Vec<i64>,
    bones: Vec<(usize, usize)>,
    confidence: Option<Vec<f64>>,
    provenance: Vec<Provenance>,
}

/// Nanoseconds of frame `t` at `rate` Hz, starting at 0.
pub(crate) fn frame_ns(t: usize, rate: f64) -> i64 {
    #[expect(
        clippy::cast_possible_truncation,
        reason = "rounded nanoseconds of a recording fit i64"
    )]
    let ns = (t as f64 * 1e9 / rate).round() as i64;
    ns
}

impl Motion {
    /// A motion sampled at a constant `rate` (Hz); timestamps start at 0.
    ///
    /// # Errors
    /// [`MotionError`] if the buffer length, names or rate are inconsistent.
    pub fn from_rate(
        positions: Vec<f64>,
        frames: usize,
        names: Vec<String>,
        units: Units,
        rate: f64,
    ) -> Result<Self, MotionError> {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(MotionError::BadRate(rate));
        }
        let timestamps_ns = (0..frames).map(|t| frame_ns(t, rate)).collect();
        Self::build(positions, frames, names, units, Some(rate), timestamps_ns)
    }

    /// A motion with explicit per-frame timestamps (nanoseconds, strictly increasing) and an optional nominal rate.
    ///
    /// # Errors
    /// [`MotionError`] if lengths disagree or timestamps do not strictly increase.
    pub fn from_timestamps(
        positions: Vec<f64>,
        names: Vec<String>,
        units: Units,
        timestamps_ns: Vec<i64>,
        rate: Option<f64>,
    ) -> Result<Self, MotionError> {
        if let Some(r) = rate
            && !(r.is_finite() && r > 0.0)
        {
            return Err(MotionError::BadRate(r));
        }
        let frames = timestamps_ns.len();
        for (frame, w) in timestamps_ns.windows(2).enumerate() {
            if w[1] <= w[0] {
                return Err(MotionError::TimestampsNotIncreasing {
                    frame: frame + 1,
                    t_ns: w[1],
                    prev_ns: w[0],
                });
            }
        }
        Self::build(positions, frames, names, units, rate, timestamps_ns)
    }

    fn build(
        positions: Vec<f64>,
        frames: usize,
        names: Vec<String>,
        units: Units,
        rate: Option<f64>,
        timestamps_ns: Vec<i64>,
    ) -> Result<Self, MotionError> {
        let points = names.len();
        if positions.len() != frames * points * 3 {
            return Err(MotionError::PositionsLength {
                frames,
                points,
                got: positions.len(),
            });
        }
        if timestamps_ns.len() != frames {
            return Err(MotionError::TimestampsLength {
                frames,
                got: timestamps_ns.len(),
            });
        }
        let provenance = positions
            .iter()
            .map(|v| {
                if v.is_nan() {
                    Provenance::Missing
                } else {
                    Provenance::Measured
                }
            })
            .collect();
        Ok(Self {
            frames,
            points,
            positions,
            names,
            units,
            rate,
            timestamps_ns,
            bones: Vec::new(),
            confidence: None,
            provenance,
        })
    }

    /// Number of frames `T`.
    pub const fn frames(&self) -> usize {
        self.frames
    }

    /// Number of points `J`.
    pub const fn points(&self) -> usize {
        self.points
    }

    /// All coordinates, `T * J * 3`, frame-major.
    pub fn positions(&self) -> &[f64] {
        &self.positions
    }

    /// All coordinates, mutable. Provenance is not updated; use [`Motion::set_provenance`] to record what changed.
    pub fn positions_mut(&mut self) -> &mut [f64] {
        &mut self.positions
    }

    /// The `J * 3` coordinates of frame `t`.
    ///
    /// # Panics
    /// If `t >= frames`.
    #[track_caller]
    pub fn frame(&self, t: usize) -> &[f64] {
        let w = self.points * 3;
        &self.positions[t * w..(t + 1) * w]
    }

    /// The `J * 3` coordinates of frame `t`, mutable.
    ///
    /// # Panics
    /// If `t >= frames`.
    #[track_caller]
    pub fn frame_mut(&mut self, t: usize) -> &mut [f64] {
        let w = self.points * 3;
        &mut self.positions[t * w..(t + 1) * w]
    }

    /// Coordinate `axis` (0..3) of point `j` at frame `t`.
    ///
    /// # Panics
    /// If an index is out of range.
    #[track_caller]
    pub fn get(&self, t: usize, j: usize, axis: usize) -> f64 {
        assert!(
            t < self.frames && j < self.points && axis < 3,
            "index ({t}, {j}, {axis}) out of range"
        );
        self.positions[(t * self.points + j) * 3 + axis]
    }

    /// The time series of one channel (`point * 3 + axis`), copied out.
    ///
    /// # Panics
    /// If `channel >= 3 * points`.
    #[track_caller]
    pub fn channel(&self, channel: usize) -> Vec<f64> {
        assert!(channel < self.points * 3, "channel {channel} out of range");
        (0..self.frames)
            .map(|t| self.positions[t * self.points * 3 + channel])
            .collect()
    }

    /// Writes the time series of one channel back.
    ///
    /// # Panics
    /// If `channel` is out of range or `values.len() != frames`.
    #[track_caller]
    pub fn set_channel(&mut self, channel: usize, values: &[f64]) {
        assert!(channel < self.points * 3, "channel {channel} out of range");
        assert_eq!(values.len(), self.frames, "set_channel: one value per frame");
        let w = self.points * 3;
        for (t, &v) in values.iter().enumerate() {
            self.positions[t * w + channel] = v;
        }
    }

    /// Point names, one per point.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Index of the point called `name`.
    pub fn point_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Units of the coordinates.
    pub const fn units(&self) -> Units {
        self.units
    }

    /// Nominal frame rate in Hz, when known.
    pub const fn rate(&self) -> Option<f64> {
        self.rate
    }

    /// The nominal rate, or the median rate implied by the timestamps, or `None` for fewer than two frames.
    pub fn effective_rate(&self) -> Option<f64> {
        if self.rate.is_some() {
            return self.rate;
        }
        let mut dts: Vec<i64> = self.timestamps_ns.windows(2).map(|w| w[1] - w[0]).collect();
        if dts.is_empty() {
            return None;
        }
        dts.sort_unstable();
        Some(1e9 / dts[dts.len() / 2] as f64)
    }

    /// Per-frame timestamps in nanoseconds, strictly increasing.
    pub fn timestamps_ns(&self) -> &[i64] {
        &self.timestamps_ns
    }

    /// Duration in seconds from the first to the last frame (0 for fewer than two frames).
    pub fn duration_s(&self) -> f64 {
        match (self.timestamps_ns.first(), self.timestamps_ns.last()) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// Bones as `(parent, child)` point indices.
    pub fn bones(&self) -> &[(usize, usize)] {
        &self.bones
    }

    /// Sets the bones by index.
    ///
    /// # Errors
    /// [`MotionError::BadBone`] if an index is out of range.
    pub fn set_bones(&mut self, bones: Vec<(usize, usize)>) -> Result<(), MotionError> {
        for (bone, &(parent, child)) in bones.iter().enumerate() {
            if parent >= self.points || child >= self.points {
                return Err(MotionError::BadBone {
                    bone,
                    parent,
                    child,
                    points: self.points,
                });
            }
        }
        self.bones = bones;
        Ok(())
    }

    /// Sets the bones by point name.
    ///
    /// # Errors
    /// [`MotionError::UnknownBonePoint`] if a name is not a point of this motion.
    pub fn set_bones_by_name<S: AsRef<str>>(&mut self, bones: &[(S, S)]) -> Result<(), MotionError> {
        let mut out = Vec::with_capacity(bones.len());
        for (p, c) in bones {
            let (p, c) = (p.as_ref(), c.as_ref());
            let find = |n: &str| {
                self.point_index(n).ok_or_else(|| MotionError::UnknownBonePoint {
                    parent: p.to_owned(),
                    child: c.to_owned(),
                    missing: n.to_owned(),
                })
            };
            out.push((find(p)?, find(c)?));
        }
        self.bones = out;
        Ok(())
    }

    /// Per-sample confidence, `T * J`, when the source has one.
    pub fn confidence(&self) -> Option<&[f64]> {
        self.confidence.as_deref()
    }

    /// Sets the per-sample confidence (`T * J` values, or `None`).
    ///
    /// # Errors
    /// [`MotionError::ConfidenceLength`] on a length mismatch.
    pub fn set_confidence(&mut self, confidence: Option<Vec<f64>>) -> Result<(), MotionError> {
        if let Some(c) = &confidence
            && c.len() != self.frames * self.points
        {
            return Err(MotionError::ConfidenceLength {
                frames: self.frames,
                points: self.points,
                got: c.len(),
            });
        }
        self.confidence = confidence;
        Ok(())
    }

    /// Per-coordinate provenance, `T * J * 3`, same layout as [`Motion::positions`].
    pub fn provenance(&self) -> &[Provenance] {
        &self.provenance
    }

    /// Per-coordinate provenance, mutable.
    pub fn provenance_mut(&mut self) -> &mut [Provenance] {
        &mut self.provenance
    }

    /// Replaces the provenance flags.
    ///
    /// # Errors
    /// [`MotionError::ProvenanceLength`] on a length mismatch.
    pub fn set_provenance(&mut self, provenance: Vec<Provenance>) -> Result<(), MotionError> {
        if provenance.len() != self.positions.len() {
            return Err(MotionError::ProvenanceLength {
                expected: self.positions.len(),
                got: provenance.len(),
            });
        }
        self.provenance = provenance;
        Ok(())
    }

    /// Positions and provenance at once, mutable (for stages that write both).
    pub fn positions_and_provenance_mut(&mut self) -> (&mut [f64], &mut [Provenance]) {
        (&mut self.positions, &mut self.provenance)
    }

    /// Converts the coordinates to `units` in place (no-op when already there).
    pub fn convert_units(&mut self, units: Units) {
        if units == self.units {
            return;
        }
        let k = self.units.metres() / units.metres();
        for v in &mut self.positions {
            *v *= k;
        }
        self.units = units;
    }

    /// A copy in `units`.
    #[must_use]
    pub fn to_units(&self, units: Units) -> Self {
        let mut m = self.clone();
        m.convert_units(units);
        m
    }

    /// `true` if point `j` is missing at frame `t` (any of its coordinates is `NaN`).
    pub fn is_missing(&self, t: usize, j: usize) -> bool {
        let i = (t * self.points + j) * 3;
        self.positions[i..i + 3].iter().any(|v| v.is_nan())
    }

    /// Fraction of point samples (frame, point) that are missing, in `[0, 1]`.
    pub fn missing_fraction(&self) -> f64 {
        let n = self.frames * self.points;
        if n == 0 {
            return 0.0;
        }
        let missing = (0..self.frames)
            .flat_map(|t| (0..self.points).map(move |j| (t, j)))
            .filter(|&(t, j)| self.is_missing(t, j))
            .count();
        missing as f64 / n as f64
    }

    /// Missing runs of every point (a point sample is missing when any coordinate is `NaN`).
    pub fn gaps(&self) -> Vec<PointGaps> {
        (0..self.points)
            .map(|j| {
                let missing: Vec<bool> = (0..self.frames).map(|t| self.is_missing(t, j)).collect();
                PointGaps {
                    point: j,
                    name: self.names[j].clone(),
                    runs: missing_runs(&missing),
                }
            })
            .collect()
    }

    /// A copy holding frames `start..end`.
    ///
    /// # Panics
    /// If the range is out of bounds.
    #[track_caller]
    #[must_use]
    pub fn slice_frames(&self, start: usize, end: usize) -> Self {
        assert!(
            start <= end && end <= self.frames,
            "frame range {start}..{end} out of 0..{}",
            self.frames
        );
        let w = self.points * 3;
        Self {
            frames: end - start,
            points: self.points,
            positions: self.positions[start * w..end * w].to_vec(),
            names: self.names.clone(),
            units: self.units,
            rate: self.rate,
            timestamps_ns: self.timestamps_ns[start..end].to_vec(),
            bones: self.bones.clone(),
            confidence: self
                .confidence
                .as_ref()
                .map(|c| c[start * self.points..end * self.points].to_vec()),
            provenance: self.provenance[start * w..end * w].to_vec(),
        }
    }
}

/// Where a missing run lies within the recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GapKind {
    /// Measured samples on both sides: can be interpolated.
    Interior,
    /// The run starts at frame 0.
    Leading,
    /// The run ends at the last frame.
    Trailing,
    /// The point is never measured.
    Whole,
}

/// One run of consecutive missing samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct GapRun {
    /// First missing frame.
    pub start: usize,
    /// Number of missing frames.
    pub len: usize,
    /// Interior or at an edge.
    pub kind: GapKind,
}

/// The missing runs of one point.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointGaps {
    /// Point index.
    pub point: usize,
    /// Point name.
    pub name: String,
    /// Missing runs in frame order.
    pub runs: Vec<GapRun>,
}

impl PointGaps {
    /// Total missing frames.
    pub fn missing_frames(&self) -> usize {
        self.runs.iter().map(|r| r.len).sum()
    }

    /// Longest run, in frames (0 when nothing is missing).
    pub fn longest(&self) -> usize {
        self.runs.iter().map(|r| r.len).max().unwrap_or(0)
    }
}

/// Runs of `true` in `missing`, classified as interior or edge.
pub fn missing_runs(missing: &[bool]) -> Vec<GapRun> {
    let n = missing.len();
    let mut runs = Vec::new();
    let mut t = 0;
    while t < n {
        if missing[t] {
            let start = t;
            while t < n && missing[t] {
                t += 1;
            }
            let len = t - start;
            let kind = match (start == 0, t == n) {
                (true, true) => GapKind::Whole,
                (true, false) => GapKind::Leading,
                (false, true) => GapKind::Trailing,
                (false, false) => GapKind::Interior,
            };
            runs.push(GapRun { start, len, kind });
        } else {
            t += 1;
        }
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("p{i}")).collect()
    }

    #[test]
    fn runs_are_classified() {
        let m = [true, true, false, true, false, false, true];
        let r = missing_runs(&m);
        assert_eq!(
            r,
            vec![
                GapRun {
                    start: 0,
                    len: 2,
                    kind: GapKind::Leading
                },
                GapRun {
                    start: 3,
                    len: 1,
                    kind: GapKind::Interior
                },
                GapRun {
                    start: 6,
                    len: 1,
                    kind: GapKind::Trailing
                },
            ]
        );
        assert_eq!(missing_runs(&[true, true])[0].kind, GapKind::Whole);
        assert!(missing_runs(&[false; 4]).is_empty());
    }

    #[test]
    fn rate_gives_timestamps_and_units_convert() {
        let mut m = Motion::from_rate(vec![1.0; 2 * 3 * 3], 3, names(2), Units::M, 100.0).unwrap();
        assert_eq!(m.timestamps_ns(), &[0, 10_000_000, 20_000_000]);
        m.convert_units(Units::Mm);
        assert!(m.positions().iter().all(|&v| (v - 1000.0).abs() < 1e-12));
        assert_eq!(m.units(), Units::Mm);
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(matches!(
            Motion::from_rate(vec![0.0; 5], 1, names(2), Units::M, 50.0),
            Err(MotionError::PositionsLength { .. })
        ));
        assert!(matches!(
            Motion::from_timestamps(vec![0.0; 12], names(2), Units::M, vec![5, 5], None),
            Err(MotionError::TimestampsNotIncreasing { frame: 1, .. })
        ));
        let mut m = Motion::from_rate(vec![0.0; 6], 1, names(2), Units::M, 50.0).unwrap();
        assert!(m.set_bones(vec![(0, 2)]).is_err());
        assert!(m.set_bones_by_name(&[("p0", "nope")]).is_err());
        m.set_bones_by_name(&[("p0", "p1")]).unwrap();
        assert_eq!(m.bones(), &[(0, 1)]);
    }

    #[test]
    fn missing_is_flagged_and_gaps_found() {
        let mut pos = vec![0.0; 4 * 3];
        pos[3] = f64::NAN; // frame 1, point 0, x
        let m = Motion::from_rate(pos, 4, names(1), Units::Mm, 10.0).unwrap();
        assert_eq!(m.provenance()[3], Provenance::Missing);
        assert_eq!(m.provenance()[0], Provenance::Measured);
        let g = m.gaps();
        assert_eq!(
            g[0].runs,
            vec![GapRun {
                start: 1,
                len: 1,
                kind: GapKind::Interior
            }]
        );
        assert!((m.missing_fraction() - 0.25).abs() < 1e-12);
    }
}
