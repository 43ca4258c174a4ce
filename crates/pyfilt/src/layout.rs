//! Mapping between numpy arrays of shape `(T,)`, `(T, D)` or `(T, J, 3)` and the library's `Motion`.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skelfilt::{Motion, Units};

/// How the channels of an array sit in the motion the pipeline runs on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Layout {
    /// `(T, J, 3)`: points as they are.
    Skeleton,
    /// `(T,)` or `(T, D)`: channel `c` is coordinate `c % 3` of point `c / 3`; the last point is padded with
    /// zeros. Used when the data is complete (per-point gap logic cannot couple channels) and by the low-rank
    /// methods, whose matrix is the channels themselves (a zero column adds nothing to it).
    Packed {
        /// Channels per frame.
        channels: usize,
    },
    /// `(T,)` or `(T, D)` with missing values: channel `c` is the x coordinate of point `c` (y and z are zero),
    /// so that a gap in one channel never marks another missing.
    Spread {
        /// Channels per frame.
        channels: usize,
    },
}

impl Layout {
    /// Points of the motion for this layout.
    pub const fn points(&self, skeleton_points: usize) -> usize {
        match *self {
            Self::Skeleton => skeleton_points,
            Self::Packed { channels } => channels.div_ceil(3),
            Self::Spread { channels } => channels,
        }
    }
}

/// Frames and channels of an array of shape `(T,)`, `(T, D)` or `(T, J, 3)`; `J` is `0` unless skeleton.
///
/// # Errors
/// `ValueError` naming `what`, the expected shapes and the shape found.
pub fn frames_channels(shape: &[usize], what: &str) -> PyResult<(usize, usize, Option<usize>)> {
    match shape {
        [t] => Ok((*t, 1, None)),
        [t, d] => Ok((*t, *d, None)),
        [t, j, 3] => Ok((*t, j * 3, Some(*j))),
        _ => Err(PyValueError::new_err(format!(
            "{what}: expected shape (T,), (T, D) or (T, J, 3) with time on axis 0, got {shape:?}"
        ))),
    }
}

/// Chooses the layout of an array: skeleton arrays as they are, low-rank input packed, other input packed
/// unless it has missing values.
pub fn choose(skeleton: Option<usize>, channels: usize, data: &[f64], lowrank: bool) -> Layout {
    if skeleton.is_some() {
        Layout::Skeleton
    } else if lowrank || !data.iter().any(|v| v.is_nan()) {
        Layout::Packed { channels }
    } else {
        Layout::Spread { channels }
    }
}

/// The motion's positions (`T x J x 3`) holding an array's channels as `layout` places them.
fn scatter(layout: &Layout, frames: usize, channels: usize, data: &[f64]) -> Vec<f64> {
    match *layout {
        Layout::Skeleton => data.to_vec(),
        Layout::Packed { .. } => {
            let width = channels.div_ceil(3) * 3;
            if width == channels {
                return data.to_vec();
            }
            let mut out = vec![0.0; frames * width];
            for (dst, src) in out.chunks_exact_mut(width).zip(data.chunks_exact(channels)) {
                dst[..channels].copy_from_slice(src);
            }
            out
        }
        Layout::Spread { .. } => {
            let mut out = vec![0.0; frames * channels * 3];
            for (dst, &v) in out.chunks_exact_mut(3).zip(data) {
                dst[0] = v;
            }
            out
        }
    }
}

/// Reads the array's channels back out of a motion-shaped buffer (`values` of `frames * points * 3`).
pub fn gather<T: Copy>(layout: &Layout, frames: usize, channels: usize, values: &[T]) -> Vec<T> {
    match *layout {
        Layout::Skeleton => values.to_vec(),
        Layout::Packed { .. } => {
            let width = channels.div_ceil(3) * 3;
            if width == channels {
                return values.to_vec();
            }
            values
                .chunks_exact(width)
                .take(frames)
                .flat_map(|row| row[..channels].iter().copied())
                .collect()
        }
        Layout::Spread { .. } => values.chunks_exact(3).map(|p| p[0]).collect(),
    }
}

/// Time base of an array: a nominal rate (Hz) or per-frame timestamps (int64 ns), or both.
#[derive(Debug, Clone, Default)]
pub struct Clock {
    /// Nominal rate, Hz.
    pub rate: Option<f64>,
    /// Timestamps, nanoseconds.
    pub timestamps: Option<Vec<i64>>,
}

/// Builds the motion of an array for `layout`.
///
/// # Errors
/// `ValueError` if the clock is missing or inconsistent with the array, or names do not fit.
pub fn to_motion(
    layout: &Layout,
    frames: usize,
    channels: usize,
    data: &[f64],
    clock: &Clock,
    names: Option<&[String]>,
    units: Units,
) -> PyResult<Motion> {
    let points = layout.points(channels / 3);
    let names = match names {
        Some(n) if n.len() == points => n.to_vec(),
        Some(n) => {
            return Err(PyValueError::new_err(format!(
                "{} names for an array of {points} points",
                n.len()
            )));
        }
        None => (0..points).map(|i| format!("p{i}")).collect(),
    };
    let positions = scatter(layout, frames, channels, data);
    let motion = match (&clock.timestamps, clock.rate) {
        (Some(ts), rate) => {
            if ts.len() != frames {
                return Err(PyValueError::new_err(format!(
                    "timestamps: {} values for {frames} frames",
                    ts.len()
                )));
            }
            Motion::from_timestamps(positions, names, units, ts.clone(), rate)
        }
        (None, Some(rate)) => Motion::from_rate(positions, frames, names, units, rate),
        (None, None) => return Err(PyValueError::new_err("give fs= (Hz) or timestamps= (int64 ns)")),
    };
    motion.map_err(crate::arrays::value_error)
}

/// The automatic clock of an online stream: frames without a timestamp are placed `k` periods after the last
/// given timestamp (0 at the start), rounded as `Motion` rounds the timestamps of a constant rate.
#[derive(Debug, Clone, Copy)]
pub struct StreamClock {
    /// The last given timestamp (0 at the start), ns.
    origin_ns: i64,
    /// Frames since `origin_ns`; `None` before the first frame.
    since_origin: Option<u64>,
    /// Nominal rate, Hz.
    rate: f64,
}

impl StreamClock {
    /// A clock at `rate` Hz that has seen no frame.
    pub const fn new(rate: f64) -> Self {
        Self {
            origin_ns: 0,
            since_origin: None,
            rate,
        }
    }

    /// The timestamp of the next frame: `given`, or one period after the previous frame.
    pub fn next_t_ns(&mut self, given: Option<i64>) -> i64 {
        if let Some(t) = given {
            self.origin_ns = t;
            self.since_origin = Some(0);
            return t;
        }
        let k = self.since_origin.map_or(0, |k| k + 1);
        self.since_origin = Some(k);
        #[expect(
            clippy::cast_possible_truncation,
            clippy::cast_precision_loss,
            reason = "rounded nanoseconds of a stream fit i64"
        )]
        let offset = (k as f64 * 1e9 / self.rate).round() as i64;
        self.origin_ns + offset
    }
}
