//! Savitzky-Golay filters: least-squares polynomial fits over a sliding window, applied as FIR filters.
//!
//! [`savgol_coefficients`] computes the weights (equal to `scipy.signal.savgol_coeffs(.., use='dot')`) without
//! allocating; [`SavitzkyGolay`] is the causal filter: a fit over the last `W` frames evaluated at the newest.
//!
//! ```text
//! Savitzky, A. & Golay, M. J. E. (1964). Smoothing and differentiation of data by simplified least squares
//! procedures. Analytical Chemistry 36(8), 1627-1639.
//!
//! fit    q = argmin_q  sum_k (q(t_k) - x_k)^2,   q of degree <= p,   t_k = k - pos,  k = 0..W
//! output y = q^(d)(0) / delta^d  =  sum_k h_k x_k        (linear in x: an FIR filter with weights h)
//! ```
//! The weights come from the discrete orthogonal polynomials of the window (Stieltjes procedure, Gautschi,
//! *Orthogonal Polynomials: Computation and Approximation*, 2004, sec. 2.2.3), which avoids the badly
//! conditioned normal equations of the monomial basis:
//! ```text
//! phi_0 = 1,  phi_{j+1}(t) = (t - alpha_j) phi_j(t) - beta_j phi_{j-1}(t)
//! alpha_j = <t phi_j, phi_j> / <phi_j, phi_j>,   beta_j = <phi_j, phi_j> / <phi_{j-1}, phi_{j-1}>
//! h_k = sum_{j<=p} phi_j(t_k) phi_j^(d)(0) / <phi_j, phi_j>
//! ```
//! with `t` scaled to `[-1, 1]` (the derivative rescaled accordingly).

use crate::grid::{GridCore, GridDriver};
#[cfg(doc)]
use crate::{FrameGrid, Provenance};
use crate::{GapPolicy, ParamError, Sample, ScalarFilter};

/// Longest window of the causal [`SavitzkyGolay`] filter.
pub const MAX_WINDOW: usize = 64;

/// Highest polynomial order [`savgol_coefficients`] accepts.
pub const MAX_POLYORDER: usize = 20;

/// Savitzky-Golay weights for a window of `out.len()` samples: `out[k]` multiplies sample `k` of the window, and
/// the weighted sum is the `deriv`-th derivative (per unit of `delta`, the sample spacing) of the degree
/// `polyorder` least-squares polynomial at window position `pos` (`0 <= pos <= W - 1`, fractional allowed;
/// scipy's default is `(W - 1) / 2`). Equals `scipy.signal.savgol_coeffs(W, polyorder, deriv, delta, pos,
/// use='dot')`; a `deriv` above `polyorder` gives zeros, as in scipy. `scratch` needs `2 * W` values.
///
/// # Errors
/// [`ParamError::BadInteger`] when `polyorder >= W`, `polyorder > MAX_POLYORDER` or `scratch` is too short;
/// [`ParamError::OutOfRange`] for `pos` outside the window; [`ParamError::NotPositive`] for a bad `delta`.
pub fn savgol_coefficients(
    polyorder: usize,
    deriv: usize,
    delta: f64,
    pos: f64,
    out: &mut [f64],
    scratch: &mut [f64],
) -> Result<(), ParamError> {
    let w = out.len();
    if polyorder >= w {
        return Err(ParamError::BadInteger {
            name: "polyorder",
            value: polyorder,
            rule: "polyorder must be less than the window length",
        });
    }
    if polyorder > MAX_POLYORDER {
        return Err(ParamError::BadInteger {
            name: "polyorder",
            value: polyorder,
            rule: "polyorder must be at most 20",
        });
    }
    if scratch.len() < 2 * w {
        return Err(ParamError::BadInteger {
            name: "scratch",
            value: scratch.len(),
            rule: "scratch must hold 2 * window values",
        });
    }
    let delta = ParamError::check_positive("delta", delta)?;
    let last = (w - 1) as f64;
    let pos = ParamError::check_range("pos", pos, 0.0, last)?;
    out.fill(0.0);
    if deriv > polyorder {
        return Ok(());
    }
    let scale = (last / 2.0).max(1.0);
    let t = |k: usize| (k as f64 - pos) / scale;
    let (prev, rest) = scratch.split_at_mut(w);
    let cur = &mut rest[..w];
    // phi_{-1} = 0, phi_0 = 1; derivatives at t = 0 up to order `deriv`.
    prev.fill(0.0);
    cur.fill(1.0);
    let mut d_prev = [0.0; MAX_POLYORDER + 1];
    let mut d_cur = [0.0; MAX_POLYORDER + 1];
    d_cur[0] = 1.0;
    let mut norm_prev = 1.0;
    for j in 0..=polyorder {
        let norm: f64 = cur.iter().map(|v| v * v).sum();
        let weight = d_cur[deriv] / norm;
        for (o, &c) in out.iter_mut().zip(cur.iter()) {
            *o += weight * c;
        }
        if j == polyorder {
            break;
        }
        let alpha = cur.iter().enumerate().map(|(k, &c)| t(k) * c * c).sum::<f64>() / norm;
        let beta = if j == 0 { 0.0 } else { norm / norm_prev };
        for (k, (p, c)) in prev.iter_mut().zip(cur.iter_mut()).enumerate() {
            let next = (t(k) - alpha) * *c - beta * *p;
            *p = *c;
            *c = next;
        }
        let mut d_next = [0.0; MAX_POLYORDER + 1];
        for m in 0..=deriv {
            let lower = if m == 0 { 0.0 } else { m as f64 * d_cur[m - 1] };
            d_next[m] = lower - alpha * d_cur[m] - beta * d_prev[m];
        }
        d_prev = d_cur;
        d_cur = d_next;
        norm_prev = norm;
    }
    #[expect(
        clippy::cast_possible_truncation,
        clippy::cast_possible_wrap,
        reason = "deriv <= polyorder <= 20"
    )]
    let factor = libm::pow(scale * delta, -f64::from(deriv as i32));
    for o in out.iter_mut() {
        *o *= factor;
    }
    Ok(())
}

/// `sum a_k b_k` with eight independent accumulators (breaks the add dependency chain; the order of additions
/// differs from a plain loop only by rounding).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for ((s, p), q) in acc.iter_mut().zip(x).zip(y) {
            *s += p * q;
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// Validated parameters of the causal Savitzky-Golay smoother: window `W`, polynomial order, nominal rate,
/// gap policy, and the precomputed weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SavitzkyGolayParams {
    window: usize,
    polyorder: usize,
    fs_hz: f64,
    gap: GapPolicy,
    weights: [f64; MAX_WINDOW],
}

impl SavitzkyGolayParams {
    /// Window `1..=64` frames, `polyorder < window`, nominal rate `fs_hz > 0`; the gap policy defaults to
    /// [`GapPolicy::DEFAULT`]. The weights fit the last `window` frames and evaluate the fit at the newest.
    ///
    /// # Errors
    /// [`ParamError::BadInteger`] for a window outside `1..=64` or `polyorder >= window`;
    /// [`ParamError::NotPositive`] for a bad rate.
    pub fn new(window: usize, polyorder: usize, fs_hz: f64) -> Result<Self, ParamError> {
        if !(1..=MAX_WINDOW).contains(&window) {
            return Err(ParamError::BadInteger {
                name: "window",
                value: window,
                rule: "causal Savitzky-Golay window must be 1 to 64 frames",
            });
        }
        let fs_hz = ParamError::check_positive("fs_hz", fs_hz)?;
        let mut weights = [0.0; MAX_WINDOW];
        let mut scratch = [0.0; 2 * MAX_WINDOW];
        savgol_coefficients(
            polyorder,
            0,
            1.0,
            (window - 1) as f64,
            &mut weights[..window],
            &mut scratch[..2 * window],
        )?;
        Ok(Self {
            window,
            polyorder,
            fs_hz,
            gap: GapPolicy::DEFAULT,
            weights,
        })
    }

    /// The same parameters with another gap policy.
    #[must_use]
    pub const fn with_gap_policy(mut self, gap: GapPolicy) -> Self {
        self.gap = gap;
        self
    }

    /// Window length in frames.
    pub const fn window(&self) -> usize {
        self.window
    }

    /// Polynomial order.
    pub const fn polyorder(&self) -> usize {
        self.polyorder
    }

    /// Nominal sampling rate, Hz.
    pub const fn fs_hz(&self) -> f64 {
        self.fs_hz
    }

    /// Gap policy.
    pub const fn gap_policy(&self) -> GapPolicy {
        self.gap
    }

    /// The FIR weights, oldest frame first (`weights()[W - 1]` multiplies the newest).
    pub fn weights(&self) -> &[f64] {
        &self.weights[..self.window]
    }
}

/// The causal Savitzky-Golay smoother of one channel: the newest point of a degree-`p` least-squares fit over
/// the last `W` frames (an FIR filter; delay roughly zero for slow motion, overshoot on fast turns).
///
/// * The first measurement fills the whole window with itself (the signal is taken as constant before it, the
///   same steady-state start as [`crate::ButterworthSos`]); outputs of measurements are flagged
///   [`Provenance::Filtered`].
/// * A missing (`NaN`) sample or a frame dropped from the timestamps (see [`FrameGrid`]) feeds the last output
///   back into the window and is flagged [`Provenance::Predicted`], up to `max_gap` frames; beyond that the
///   output is `NaN` flagged [`Provenance::Missing`] and the next measurement restarts the window.
/// * A timestamp that does not advance returns the previous output and is counted. Steps off the nominal
///   grid are filtered as one grid step and counted in [`SavitzkyGolay::off_grid_steps`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SavitzkyGolay {
    core: SavgolWindow,
    driver: GridDriver,
}

/// The window of a [`SavitzkyGolay`], apart from time and gaps: weights, the last `W` samples, and whether
/// it started.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SavgolWindow {
    params: SavitzkyGolayParams,
    /// Each sample is written twice (`head` and `head + W`), so the last `W` samples are always the contiguous
    /// slice `buf[head + 1..head + 1 + W]`, oldest first.
    buf: [f64; 2 * MAX_WINDOW],
    head: usize,
    primed: bool,
}

impl GridCore for SavgolWindow {
    #[inline]
    fn run(&mut self, x: f64) -> f64 {
        let w = self.params.window;
        if !self.primed {
            self.buf[..2 * w].fill(x);
            self.head = 0;
            self.primed = true;
        }
        self.head = if self.head + 1 == w { 0 } else { self.head + 1 };
        // The window is buf[head + 1 ..= head + W] after writing at `head + W` (and the mirror at `head`).
        self.buf[self.head] = x;
        self.buf[self.head + w] = x;
        dot(
            &self.buf[self.head + 1..=self.head + w],
            &self.params.weights[..w],
        )
    }

    fn reset_state(&mut self) {
        self.primed = false;
    }

    fn primed(&self) -> bool {
        self.primed
    }
}

impl SavitzkyGolay {
    /// A filter with `params`.
    pub fn new(params: SavitzkyGolayParams) -> Self {
        Self {
            core: SavgolWindow {
                params,
                buf: [0.0; 2 * MAX_WINDOW],
                head: 0,
                primed: false,
            },
            driver: GridDriver::new(params.fs_hz, params.gap),
        }
    }

    /// The parameters.
    pub const fn params(&self) -> &SavitzkyGolayParams {
        &self.core.params
    }

    /// Pushes one finite sample and returns the fit at it, ignoring time and gaps (`biquad-rs` style). The
    /// first call after construction or [`SavitzkyGolay::reset_state`] fills the window with `x`.
    #[inline]
    pub fn run(&mut self, x: f64) -> f64 {
        self.core.run(x)
    }

    /// Clears the window (the next sample fills it); time and gap tracking are kept.
    pub fn reset_state(&mut self) {
        self.core.reset_state();
    }

    /// Timestamp steps off the nominal grid by more than [`crate::GRID_TOLERANCE`] of a period.
    pub const fn off_grid_steps(&self) -> u64 {
        self.driver.grid().off_grid()
    }

    /// Frames inferred as dropped from the timestamps (bridged like missing samples).
    pub const fn dropped_frames(&self) -> u64 {
        self.driver.grid().dropped()
    }
}

impl ScalarFilter for SavitzkyGolay {
    #[inline]
    fn step(&mut self, t_ns: i64, x: f64) -> Sample {
        self.driver.step(&mut self.core, t_ns, x)
    }

    fn reset(&mut self) {
        self.driver.reset(&mut self.core);
    }

    fn stale_timestamps(&self) -> u64 {
        self.driver.grid().stale()
    }
}
