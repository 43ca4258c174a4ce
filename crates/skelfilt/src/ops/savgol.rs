//! Offline, centred Savitzky-Golay smoothing and differentiation: `scipy.signal.savgol_filter(x, window,
//! polyorder, deriv, delta, mode='interp')`.
//!
//! ```text
//! Savitzky, A. & Golay, M. J. E. (1964). Analytical Chemistry 36(8), 1627-1639.
//!
//! h = W / 2 (integer division), weights c = savgol_coeffs(W, p, d, delta, pos = (W - 1) / 2)
//! interior  h <= i < n - h:   y_i = sum_k c_k x_{i - (W-1)/2 + k}      ((W-1)/2 rounded down)
//! edges     i < h:            the degree-p fit to x_0 .. x_{W-1} (its d-th derivative) at i
//!           i >= n - h:       the fit to the last W samples at i
//! ```
//! For an even `W` the interior value is the fit at the midpoint after sample `i` (scipy's convention, kept for
//! parity); odd windows are the usual choice. The weights come from
//! [`skelfilt_filters::savgol_coefficients`].

use skelfilt_filters::{ParamError, Provenance, savgol_coefficients};

use crate::motion::Motion;

/// Why Savitzky-Golay filtering could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SavgolError {
    /// The window is longer than the signal (`mode='interp'` needs `window <= len`, as in scipy).
    #[error("Savitzky-Golay window of {window} samples is longer than the signal ({len} samples)")]
    WindowTooLong {
        /// Window length.
        window: usize,
        /// Samples given.
        len: usize,
    },
    /// Window, polynomial order or spacing is invalid.
    #[error("Savitzky-Golay parameters: {0}")]
    Params(#[from] ParamError),
    /// A sample of a slice is `NaN` or infinite.
    #[error("sample {index} is not finite; fill gaps before Savitzky-Golay filtering")]
    NonFinite {
        /// Index of the first non-finite sample.
        index: usize,
    },
    /// A coordinate of a motion is `NaN` or infinite.
    #[error(
        "point `{point}` axis {axis} is not finite at frame {frame}; fill gaps before Savitzky-Golay filtering"
    )]
    MotionNonFinite {
        /// Point name.
        point: String,
        /// Axis, `x`, `y` or `z`.
        axis: char,
        /// First non-finite frame.
        frame: usize,
    },
    /// The motion has no frame rate for the derivative's time step.
    #[error("the motion has no frame rate for the Savitzky-Golay time step")]
    NoRate,
}

/// Validated Savitzky-Golay settings with precomputed weights for the interior and both edges.
#[derive(Debug, Clone, PartialEq)]
pub struct SavgolFilter {
    window: usize,
    interior: Vec<f64>,
    /// `edges[i]`: weights over the first window evaluating the fit at sample `i` (`i < W / 2`).
    left: Vec<Vec<f64>>,
    /// `right[j]`: weights over the last window evaluating the fit at window position `W - W/2 + j`.
    right: Vec<Vec<f64>>,
}

impl SavgolFilter {
    /// `window >= 1`, `polyorder < window` (at most 20), derivative order `deriv` (above `polyorder` gives zeros,
    /// as in scipy), sample spacing `delta > 0` (seconds, for derivatives per second).
    ///
    /// # Errors
    /// [`SavgolError::Params`] for invalid settings.
    pub fn new(window: usize, polyorder: usize, deriv: usize, delta: f64) -> Result<Self, SavgolError> {
        if window == 0 {
            return Err(ParamError::BadInteger {
                name: "window",
                value: 0,
                rule: "window must be at least 1",
            }
            .into());
        }
        let mut scratch = vec![0.0; 2 * window];
        let weights = |pos: f64, scratch: &mut [f64]| -> Result<Vec<f64>, ParamError> {
            let mut c = vec![0.0; window];
            savgol_coefficients(polyorder, deriv, delta, pos, &mut c, scratch)?;
            Ok(c)
        };
        let interior = weights((window - 1) as f64 / 2.0, &mut scratch)?;
        let h = window / 2;
        let left = (0..h)
            .map(|i| weights(i as f64, &mut scratch))
            .collect::<Result<Vec<_>, _>>()?;
        let right = (window - h..window)
            .map(|i| weights(i as f64, &mut scratch))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            window,
            interior,
            left,
            right,
        })
    }

    /// Window length.
    pub const fn window(&self) -> usize {
        self.window
    }

    /// The interior (centred) weights, `scipy.signal.savgol_coeffs(.., use='dot')`.
    pub fn interior_weights(&self) -> &[f64] {
        &self.interior
    }

    /// Filters a finite signal into `out` (same length).
    ///
    /// # Errors
    /// [`SavgolError::WindowTooLong`] and [`SavgolError::NonFinite`].
    ///
    /// # Panics
    /// If `out.len() != x.len()` (a caller bug).
    #[track_caller]
    pub fn apply_into(&self, x: &[f64], out: &mut [f64]) -> Result<(), SavgolError> {
        assert_eq!(
            out.len(),
            x.len(),
            "SavgolFilter::apply_into: output length must equal input length"
        );
        let (n, w) = (x.len(), self.window);
        if w > n {
            return Err(SavgolError::WindowTooLong { window: w, len: n });
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(SavgolError::NonFinite { index });
        }
        let dot = |c: &[f64], s: &[f64]| c.iter().zip(s).map(|(a, b)| a * b).sum::<f64>();
        let h = w / 2;
        let back = (w - 1) / 2;
        for i in h..n - h {
            out[i] = dot(&self.interior, &x[i - back..i - back + w]);
        }
        for (i, c) in self.left.iter().enumerate() {
            out[i] = dot(c, &x[..w]);
        }
        for (j, c) in self.right.iter().enumerate() {
            out[n - h + j] = dot(c, &x[n - w..]);
        }
        Ok(())
    }

    /// Filters `channels` finite signals stored frame-major (`x[t * channels + c]`, numpy's `(T, C)` C order)
    /// into `out`: [`SavgolFilter::apply_into`] of every column, computed a frame of all columns at a time.
    /// Each column's result is bit-identical to [`SavgolFilter::apply_into`] of that column (the same products
    /// summed in the same order). Allocation-free.
    ///
    /// # Errors
    /// [`SavgolError::WindowTooLong`] when the window exceeds the frames; [`SavgolError::NonFinite`] with the
    /// index into `x` of the first `NaN` or infinite sample.
    ///
    /// # Panics
    /// If `channels == 0`, `x.len()` is not a multiple of `channels`, or `out.len() != x.len()` (caller bugs).
    #[track_caller]
    pub fn apply_frames_into(&self, x: &[f64], channels: usize, out: &mut [f64]) -> Result<(), SavgolError> {
        assert!(
            channels > 0 && x.len().is_multiple_of(channels) && out.len() == x.len(),
            "SavgolFilter::apply_frames_into: {} samples, {channels} channels, output of {}",
            x.len(),
            out.len()
        );
        let (c, n, w) = (channels, x.len() / channels, self.window);
        if w > n {
            return Err(SavgolError::WindowTooLong { window: w, len: n });
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(SavgolError::NonFinite { index });
        }
        // `f64`'s `Sum` folds from -0.0; starting there keeps the sum bit-identical to `apply_into`.
        let dot = |weights: &[f64], first: usize, dst: &mut [f64]| {
            dst.fill(-0.0);
            for (k, &ck) in weights.iter().enumerate() {
                let src = &x[(first + k) * c..(first + k + 1) * c];
                for (o, &v) in dst.iter_mut().zip(src) {
                    *o += ck * v;
                }
            }
        };
        let h = w / 2;
        let back = (w - 1) / 2;
        for i in h..n - h {
            dot(&self.interior, i - back, &mut out[i * c..(i + 1) * c]);
        }
        for (i, weights) in self.left.iter().enumerate() {
            dot(weights, 0, &mut out[i * c..(i + 1) * c]);
        }
        for (j, weights) in self.right.iter().enumerate() {
            let i = n - h + j;
            dot(weights, n - w, &mut out[i * c..(i + 1) * c]);
        }
        Ok(())
    }

    /// Filters a finite signal.
    ///
    /// # Errors
    /// As [`SavgolFilter::apply_into`].
    pub fn apply(&self, x: &[f64]) -> Result<Vec<f64>, SavgolError> {
        let mut out = vec![0.0; x.len()];
        self.apply_into(x, &mut out)?;
        Ok(out)
    }

    /// Filters every channel of `motion`, returning the `T * J * 3` values frame-major (the same layout as
    /// [`Motion::positions`]): positions for `deriv = 0`, derivatives per `delta` otherwise.
    ///
    /// # Errors
    /// [`SavgolError::WindowTooLong`], or [`SavgolError::MotionNonFinite`] naming the first `NaN`.
    pub fn apply_motion(&self, motion: &Motion) -> Result<Vec<f64>, SavgolError> {
        let (frames, w) = (motion.frames(), motion.points() * 3);
        let mut result = vec![0.0; frames * w];
        let mut x = vec![0.0; frames];
        let mut y = vec![0.0; frames];
        for channel in 0..w {
            for (t, v) in x.iter_mut().enumerate() {
                *v = motion.positions()[t * w + channel];
            }
            self.apply_into(&x, &mut y).map_err(|e| match e {
                SavgolError::NonFinite { index } => SavgolError::MotionNonFinite {
                    point: motion.names()[channel / 3].clone(),
                    axis: ['x', 'y', 'z'][channel % 3],
                    frame: index,
                },
                other => other,
            })?;
            for (t, &v) in y.iter().enumerate() {
                result[t * w + channel] = v;
            }
        }
        Ok(result)
    }
}

/// `scipy.signal.savgol_filter(x, window, polyorder, deriv=deriv, delta=delta, mode='interp')` for a finite
/// signal (see the module docs).
///
/// # Errors
/// As [`SavgolFilter::new`] and [`SavgolFilter::apply_into`].
pub fn savgol_filter(
    x: &[f64],
    window: usize,
    polyorder: usize,
    deriv: usize,
    delta: f64,
) -> Result<Vec<f64>, SavgolError> {
    SavgolFilter::new(window, polyorder, deriv, delta)?.apply(x)
}

/// Savitzky-Golay smoothing of a whole motion (`deriv = 0`) in a copy; measured coordinates become
/// [`Provenance::Filtered`].
///
/// # Errors
/// As [`SavgolFilter::new`] and [`SavgolFilter::apply_motion`].
pub fn savgol_motion(motion: &Motion, window: usize, polyorder: usize) -> Result<Motion, SavgolError> {
    let values = SavgolFilter::new(window, polyorder, 0, 1.0)?.apply_motion(motion)?;
    let mut out = motion.clone();
    let (pos, prov) = out.positions_and_provenance_mut();
    pos.copy_from_slice(&values);
    for p in prov.iter_mut() {
        if *p == Provenance::Measured {
            *p = Provenance::Filtered;
        }
    }
    Ok(out)
}

/// The `deriv`-th time derivative of every coordinate of `motion` (units per second^deriv), frame-major like
/// [`Motion::positions`], with the frame step `1 / effective_rate`.
///
/// # Errors
/// [`SavgolError::NoRate`], else as [`SavgolFilter::new`] and [`SavgolFilter::apply_motion`].
pub fn savgol_derivative(
    motion: &Motion,
    window: usize,
    polyorder: usize,
    deriv: usize,
) -> Result<Vec<f64>, SavgolError> {
    let fs = motion.effective_rate().ok_or(SavgolError::NoRate)?;
    SavgolFilter::new(window, polyorder, deriv, 1.0 / fs)?.apply_motion(motion)
}
