//! Zero-phase (forward-backward) filtering with second-order sections: `scipy.signal.sosfiltfilt`.
//!
//! ```text
//! Gustafsson, F. (1996). Determining the initial states in forward-backward filtering.
//! IEEE Trans. Signal Processing 44(4), 988-992.  (scipy's filtfilt / sosfiltfilt, padtype 'odd')
//!
//! ntaps  = 2 S + 1 - min(#{sections with b2 = 0}, #{sections with a2 = 0})      (S sections)
//! padlen = 3 ntaps;  the signal must be longer than padlen (scipy raises otherwise)
//! ext    = [2 x_0 - x_padlen, ..., 2 x_0 - x_1,  x,  2 x_{n-1} - x_{n-2}, ..., 2 x_{n-1} - x_{n-1-padlen}]
//! y      = reverse(sosfilt(reverse(sosfilt(ext, zi * ext_0)), zi * y_last))[padlen .. padlen + n]
//! ```
//! where `zi = sosfilt_zi(sos)` ([`SosCoefficients::steady_state_unit`]). The result has no phase lag and the
//! squared magnitude response of the sections (a Butterworth of order N becomes order 2N, -6 dB at the cutoff).

use skelfilt_filters::{ButterworthParams, ParamError, Provenance, SosCoefficients, SosState};

use crate::motion::Motion;

/// Why zero-phase filtering could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ZeroPhaseError {
    /// The signal is not longer than the odd-extension padding (scipy's rule for `sosfiltfilt`).
    #[error(
        "signal of {len} samples is too short for zero-phase filtering: it must be longer than the padding of \
         {padlen} samples (3 x the filter's taps)"
    )]
    TooShort {
        /// Samples given.
        len: usize,
        /// Padding on each side; at least `padlen + 1` samples are needed.
        padlen: usize,
    },
    /// A sample of a slice is `NaN` or infinite (fill gaps first, e.g. with [`super::gapfill`]).
    #[error("sample {index} is not finite; fill gaps before zero-phase filtering")]
    NonFinite {
        /// Index of the first non-finite sample.
        index: usize,
    },
    /// A coordinate of a motion is `NaN` or infinite.
    #[error(
        "point `{point}` axis {axis} is not finite at frame {frame}; fill gaps before zero-phase filtering"
    )]
    MotionNonFinite {
        /// Point name.
        point: String,
        /// Axis, `x`, `y` or `z`.
        axis: char,
        /// First non-finite frame.
        frame: usize,
    },
    /// The motion has no frame rate (nominal or from timestamps) to design the filter for.
    #[error("the motion has no frame rate to design a Butterworth filter for")]
    NoRate,
    /// The filter parameters are invalid.
    #[error("Butterworth design: {0}")]
    Design(#[from] ParamError),
}

/// The padding `sosfiltfilt` uses for `sos` on each side (`padtype='odd'`, default `padlen`).
pub fn sosfiltfilt_padlen(sos: &SosCoefficients) -> usize {
    let s = sos.sections();
    let b2_zero = s.iter().filter(|c| c[2] == 0.0).count();
    let a2_zero = s.iter().filter(|c| c[5] == 0.0).count();
    3 * (2 * s.len() + 1 - b2_zero.min(a2_zero))
}

/// Zero-phase filtering of a finite signal: `scipy.signal.sosfiltfilt(sos, x)` (see the module docs).
///
/// # Errors
/// [`ZeroPhaseError::TooShort`] when `x.len() <= padlen`, [`ZeroPhaseError::NonFinite`] for a `NaN` or infinite
/// sample.
pub fn filtfilt_sos(sos: &SosCoefficients, x: &[f64]) -> Result<Vec<f64>, ZeroPhaseError> {
    let mut out = vec![0.0; x.len()];
    let mut ext = Vec::new();
    filtfilt_sos_into(sos, x, &mut out, &mut ext)?;
    Ok(out)
}

/// [`filtfilt_sos`] into `out`, with `ext` as workspace for the padded signal: allocation-free once `ext` has
/// capacity `x.len() + 2 * padlen`.
///
/// # Errors
/// As [`filtfilt_sos`].
///
/// # Panics
/// If `out.len() != x.len()` (a caller bug).
#[track_caller]
pub fn filtfilt_sos_into(
    sos: &SosCoefficients,
    x: &[f64],
    out: &mut [f64],
    ext: &mut Vec<f64>,
) -> Result<(), ZeroPhaseError> {
    assert_eq!(
        out.len(),
        x.len(),
        "filtfilt_sos_into: output length must equal input length"
    );
    let n = x.len();
    let padlen = sosfiltfilt_padlen(sos);
    if n <= padlen {
        return Err(ZeroPhaseError::TooShort { len: n, padlen });
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(ZeroPhaseError::NonFinite { index });
    }
    let (first, last) = (x[0], x[n - 1]);
    ext.clear();
    ext.extend((1..=padlen).rev().map(|i| 2.0 * first - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=padlen).map(|i| 2.0 * last - x[n - 1 - i]));

    let mut state = SosState::steady(sos, ext[0]);
    sos.filter_in_place(&mut state, ext);
    ext.reverse();
    let mut state = SosState::steady(sos, ext[0]);
    sos.filter_in_place(&mut state, ext);
    // `ext` is reversed: original index padlen + i sits at len - 1 - padlen - i.
    let m = ext.len();
    for (i, o) in out.iter_mut().enumerate() {
        *o = ext[m - 1 - padlen - i];
    }
    Ok(())
}

/// Reusable buffers of [`filtfilt_sos_frames_into`]: the padded signal of every channel and the section states.
/// Allocation-free once sized for the largest call (`new(frames, channels, sos)` sizes it up front).
#[derive(Debug, Clone, Default)]
pub struct FiltfiltFramesWorkspace {
    /// `(frames + 2 padlen) x channels`, frame-major.
    ext: Vec<f64>,
    /// `sections x channels` state values `z0` and `z1`.
    z0: Vec<f64>,
    z1: Vec<f64>,
}

impl FiltfiltFramesWorkspace {
    /// A workspace with room for `frames x channels` samples filtered with `sos`.
    pub fn new(frames: usize, channels: usize, sos: &SosCoefficients) -> Self {
        let rows = frames + 2 * sosfiltfilt_padlen(sos);
        Self {
            ext: Vec::with_capacity(rows * channels),
            z0: Vec::with_capacity(sos.len() * channels),
            z1: Vec::with_capacity(sos.len() * channels),
        }
    }
}

/// Zero-phase filtering of `channels` finite signals stored frame-major (`x[t * channels + c]`, numpy's
/// `(T, C)` C order): [`filtfilt_sos`] of every column, computed for all columns at once so that the
/// recursions of different channels run side by side. Every column's result is bit-identical to
/// [`filtfilt_sos`] of that column (the same operations in the same order).
///
/// # Errors
/// [`ZeroPhaseError::TooShort`] when the frames do not exceed `padlen`; [`ZeroPhaseError::NonFinite`] with the
/// index into `x` of the first `NaN` or infinite sample.
///
/// # Panics
/// If `channels == 0`, `x.len()` is not a multiple of `channels`, or `out.len() != x.len()` (caller bugs).
#[track_caller]
pub fn filtfilt_sos_frames_into(
    sos: &SosCoefficients,
    x: &[f64],
    channels: usize,
    out: &mut [f64],
    ws: &mut FiltfiltFramesWorkspace,
) -> Result<(), ZeroPhaseError> {
    assert!(
        channels > 0 && x.len().is_multiple_of(channels) && out.len() == x.len(),
        "filtfilt_sos_frames_into: {} samples, {channels} channels, output of {}",
        x.len(),
        out.len()
    );
    let (c, n) = (channels, x.len() / channels);
    let padlen = sosfiltfilt_padlen(sos);
    if n <= padlen {
        return Err(ZeroPhaseError::TooShort { len: n, padlen });
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(ZeroPhaseError::NonFinite { index });
    }
    let row = |t: usize| &x[t * c..(t + 1) * c];
    let ext = &mut ws.ext;
    ext.clear();
    for i in (1..=padlen).rev() {
        ext.extend(row(0).iter().zip(row(i)).map(|(&first, &v)| 2.0 * first - v));
    }
    ext.extend_from_slice(x);
    for i in 1..=padlen {
        ext.extend(
            row(n - 1)
                .iter()
                .zip(row(n - 1 - i))
                .map(|(&last, &v)| 2.0 * last - v),
        );
    }
    let m = n + 2 * padlen;
    sos_pass_frames(sos, ext, c, 0..m, &mut ws.z0, &mut ws.z1);
    sos_pass_frames(sos, ext, c, (0..m).rev(), &mut ws.z0, &mut ws.z1);
    out.copy_from_slice(&ext[padlen * c..(padlen + n) * c]);
    Ok(())
}

/// [`filtfilt_sos_frames_into`] into a new vector.
///
/// # Errors
/// As [`filtfilt_sos_frames_into`].
///
/// # Panics
/// As [`filtfilt_sos_frames_into`].
#[track_caller]
pub fn filtfilt_sos_frames(
    sos: &SosCoefficients,
    x: &[f64],
    channels: usize,
) -> Result<Vec<f64>, ZeroPhaseError> {
    let mut out = vec![0.0; x.len()];
    let mut ws = FiltfiltFramesWorkspace::new(x.len() / channels.max(1), channels, sos);
    filtfilt_sos_frames_into(sos, x, channels, &mut out, &mut ws)?;
    Ok(out)
}

/// One `sosfilt` pass over the frames `rows` of `ext` (`c` channels per frame) in place, each channel started
/// in the steady state of its first sample: [`SosCoefficients::step`] written channel-parallel.
fn sos_pass_frames(
    sos: &SosCoefficients,
    ext: &mut [f64],
    c: usize,
    mut rows: impl Iterator<Item = usize>,
    z0: &mut Vec<f64>,
    z1: &mut Vec<f64>,
) {
    let Some(first) = rows.next() else { return };
    let unit = sos.steady_state_unit();
    z0.clear();
    z1.clear();
    let x0 = &ext[first * c..(first + 1) * c];
    for u in &unit[..sos.len()] {
        z0.extend(x0.iter().map(|&v| u[0] * v));
        z1.extend(x0.iter().map(|&v| u[1] * v));
    }
    for t in core::iter::once(first).chain(rows) {
        let frame = &mut ext[t * c..(t + 1) * c];
        for ((s, za), zb) in sos
            .sections()
            .iter()
            .zip(z0.chunks_exact_mut(c))
            .zip(z1.chunks_exact_mut(c))
        {
            for ((v, a), b) in frame.iter_mut().zip(za.iter_mut()).zip(zb.iter_mut()) {
                let x = *v;
                let y = s[0] * x + *a;
                *a = s[1] * x - s[4] * y + *b;
                *b = s[2] * x - s[5] * y;
                *v = y;
            }
        }
    }
}

const AXES: [char; 3] = ['x', 'y', 'z'];

/// Zero-phase filters channel `channel` (`point * 3 + axis`) of `motion` in place. Measured coordinates become
/// [`Provenance::Filtered`]; other flags are kept.
///
/// # Errors
/// [`ZeroPhaseError::TooShort`] for too few frames, [`ZeroPhaseError::MotionNonFinite`] naming the point, axis and
/// frame of the first `NaN`.
///
/// # Panics
/// If `channel >= 3 * points` (a caller bug).
#[track_caller]
pub fn filtfilt_motion_channel(
    motion: &mut Motion,
    channel: usize,
    sos: &SosCoefficients,
) -> Result<(), ZeroPhaseError> {
    let x = motion.channel(channel);
    let mut out = vec![0.0; x.len()];
    let mut ext = Vec::with_capacity(x.len() + 2 * sosfiltfilt_padlen(sos));
    filter_channel(motion, channel, sos, &x, &mut out, &mut ext)
}

fn filter_channel(
    motion: &mut Motion,
    channel: usize,
    sos: &SosCoefficients,
    x: &[f64],
    out: &mut [f64],
    ext: &mut Vec<f64>,
) -> Result<(), ZeroPhaseError> {
    filtfilt_sos_into(sos, x, out, ext).map_err(|e| match e {
        ZeroPhaseError::NonFinite { index } => ZeroPhaseError::MotionNonFinite {
            point: motion.names()[channel / 3].clone(),
            axis: AXES[channel % 3],
            frame: index,
        },
        other => other,
    })?;
    let w = motion.points() * 3;
    let (pos, prov) = motion.positions_and_provenance_mut();
    for (t, &v) in out.iter().enumerate() {
        pos[t * w + channel] = v;
        if prov[t * w + channel] == Provenance::Measured {
            prov[t * w + channel] = Provenance::Filtered;
        }
    }
    Ok(())
}

/// Zero-phase filters every channel of `motion` with `sos`, returning the filtered copy (see
/// [`filtfilt_motion_channel`]). On error the input is untouched.
///
/// # Errors
/// As [`filtfilt_motion_channel`], for the first failing channel.
pub fn filtfilt_motion(motion: &Motion, sos: &SosCoefficients) -> Result<Motion, ZeroPhaseError> {
    let mut out = motion.clone();
    let frames = motion.frames();
    let mut x = vec![0.0; frames];
    let mut y = vec![0.0; frames];
    let mut ext = Vec::with_capacity(frames + 2 * sosfiltfilt_padlen(sos));
    let w = motion.points() * 3;
    for channel in 0..w {
        for (t, v) in x.iter_mut().enumerate() {
            *v = motion.positions()[t * w + channel];
        }
        filter_channel(&mut out, channel, sos, &x, &mut y, &mut ext)?;
    }
    Ok(out)
}

/// Zero-phase Butterworth low-pass of a whole motion at its frame rate ([`Motion::effective_rate`]): the usual
/// biomechanics "4th-order zero-lag Butterworth" is `butterworth_filtfilt(m, 2, fc)` (order doubles). Frames are
/// taken as uniformly spaced at that rate (timestamps are not used); resample irregular recordings first.
///
/// # Errors
/// [`ZeroPhaseError::NoRate`], [`ZeroPhaseError::Design`] for bad parameters, else as [`filtfilt_motion`].
pub fn butterworth_filtfilt(motion: &Motion, order: usize, cutoff_hz: f64) -> Result<Motion, ZeroPhaseError> {
    let fs = motion.effective_rate().ok_or(ZeroPhaseError::NoRate)?;
    let sos = ButterworthParams::new(order, cutoff_hz, fs)?.coefficients();
    filtfilt_motion(motion, &sos)
}
