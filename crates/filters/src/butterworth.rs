//! Butterworth low-pass filters as cascades of second-order sections (SOS), designed like
//! `scipy.signal.butter(N, fc, fs=fs, output='sos')` and run like `scipy.signal.sosfilt` with steady-state
//! initial conditions (`sosfilt_zi(sos) * x[0]`).
//!
//! The pieces follow `biquad-rs`: [`ButterworthParams`] validates the design once, [`SosCoefficients`] holds
//! the sections apart from any state, [`SosState`] is the state of one channel, and [`ButterworthSos`] is the
//! causal [`ScalarFilter`] built from them (timestamps, gaps, provenance). [`ButterworthBank`] runs the same
//! filter over every channel of a frame at once (one frame grid, the section state of all channels side by
//! side), equal to one [`ButterworthSos`] per channel bit for bit.
//!
//! ## Design
//! ```text
//! Butterworth, S. (1930). On the theory of filter amplifiers. Wireless Engineer 7, 536-541.
//! Oppenheim & Schafer, Discrete-Time Signal Processing (3rd ed.), sec. 7.1: bilinear transform.
//!
//! analog prototype poles   p_m = -exp(i pi m / (2N)),  m = -N+1, -N+3, ..., N-1      (scipy buttap)
//! prewarped cutoff         w = 2 fs' tan(pi Wn / fs'),  Wn = 2 fc / fs,  fs' = 2   (scipy iirfilter)
//! low-pass scaling         p -> w p,  k = w^N                                          (scipy lp2lp_zpk)
//! bilinear transform       z_p = (2 fs' + p) / (2 fs' - p),  N zeros at z = -1,
//!                          k_z = k * Re(1 / prod(2 fs' - p))                           (scipy bilinear_zpk)
//! ```
//! The poles and zeros are then paired into sections exactly as `scipy.signal.zpk2sos(pairing='nearest')`
//! does: poles closest to the unit circle go last, each pole takes the nearest zero, an odd order gets an
//! extra pole and zero at the origin, and the gain goes into the first section. The result equals scipy's
//! sections, in scipy's order, to rounding (the parity tests require 1e-10).
//!
//! ## Running
//! Each section is a direct-form II transposed biquad (the form `sosfilt` uses, `a0 = 1`):
//! ```text
//! y = b0 x + s0,   s0 <- b1 x - a1 y + s1,   s1 <- b2 x - a2 y
//! ```
//! The steady state for a constant input `u` (what `scipy.signal.sosfilt_zi` returns for `u = 1`) solves
//! `(I - A^T) s = b[1:] - a[1:] b0` per section (`scipy.signal.lfilter_zi`); for a biquad the solution is
//! ```text
//! g  = (b0 + b1 + b2) / (1 + a1 + a2)                     (section DC gain, output y = g u)
//! s0 = (b1 + b2) u - (a1 + a2) y,   s1 = b2 u - a2 y
//! ```
//! and the input of section `i + 1` is the steady output of section `i`.
//!
//! ## Time
//! A Butterworth filter is designed for one sampling rate. [`ButterworthSos`] runs on the nominal frame grid
//! of its params (see [`FrameGrid`]): a timestamp step of about `k` frame periods means `k - 1` frames were
//! dropped, and those are bridged exactly like `NaN` samples (so a dropped frame and a `NaN` frame give the
//! same output); a step off the grid by more than [`GRID_TOLERANCE`] of a period is still filtered as one
//! grid step and is counted in [`ButterworthSos::off_grid_steps`]. The filter does not re-design its
//! coefficients for jitter: resample irregular streams first when the jitter matters.

#[cfg(doc)]
use crate::FrameClock;
#[cfg(doc)]
use crate::Provenance;
#[cfg(feature = "alloc")]
pub use crate::butterworth_bank::VecButterworthBank;
pub use crate::butterworth_bank::{ButterworthBank, ButterworthChannel};
use crate::grid::{GridCore, GridDriver};
use crate::{GapPolicy, ParamError, Sample, ScalarFilter};

/// Most second-order sections a [`SosCoefficients`] holds (order 8).
pub const MAX_SECTIONS: usize = 4;

/// Highest Butterworth order [`ButterworthParams`] accepts.
pub const MAX_ORDER: usize = 2 * MAX_SECTIONS;

/// Relative deviation of a timestamp step from a whole number of frame periods beyond which the step is
/// counted as off the grid (1 % of a period).
pub const GRID_TOLERANCE: f64 = 0.01;

/// A minimal complex number for the pole computations (`no_std`, no dependency).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Complex {
    re: f64,
    im: f64,
}

impl Complex {
    const fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }

    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }

    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }

    fn mul(self, o: Self) -> Self {
        Self::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }

    fn div(self, o: Self) -> Self {
        let d = o.re * o.re + o.im * o.im;
        Self::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }

    fn abs(self) -> f64 {
        libm::hypot(self.re, self.im)
    }

    fn is_real(self) -> bool {
        self.im == 0.0
    }
}

/// A cascade of up to [`MAX_SECTIONS`] second-order sections, each `[b0, b1, b2, a0, a1, a2]` with `a0 = 1`
/// (scipy's `sos` layout). Coefficients only: the state of a channel is a [`SosState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SosCoefficients {
    sections: [[f64; 6]; MAX_SECTIONS],
    len: usize,
}

impl SosCoefficients {
    /// Wraps explicit sections (for example from scipy).
    ///
    /// # Errors
    /// [`ParamError::BadInteger`] for zero or more than [`MAX_SECTIONS`] sections, a section whose `a0` is not
    /// `1`, or a section with a pole at `z = 1` (no steady state; scipy's `sosfilt_zi` fails on it too);
    /// [`ParamError::NotFinite`] for a non-finite coefficient.
    pub fn from_sections(sections: &[[f64; 6]]) -> Result<Self, ParamError> {
        if sections.is_empty() || sections.len() > MAX_SECTIONS {
            return Err(ParamError::BadInteger {
                name: "sections",
                value: sections.len(),
                rule: "between 1 and 4 second-order sections",
            });
        }
        let mut out = [[0.0; 6]; MAX_SECTIONS];
        for (i, s) in sections.iter().enumerate() {
            for &c in s {
                ParamError::check_finite("sos coefficient", c)?;
            }
            #[expect(clippy::float_cmp, reason = "scipy requires a0 to be exactly 1")]
            if s[3] != 1.0 {
                return Err(ParamError::BadInteger {
                    name: "section",
                    value: i,
                    rule: "a0 (the fourth coefficient) must be 1",
                });
            }
            if s[3] + s[4] + s[5] == 0.0 {
                return Err(ParamError::BadInteger {
                    name: "section",
                    value: i,
                    rule: "a pole at z = 1 (1 + a1 + a2 = 0) has no steady state",
                });
            }
            out[i] = *s;
        }
        Ok(Self {
            sections: out,
            len: sections.len(),
        })
    }

    /// Designs a Butterworth low-pass of `order` (1 to 8) with cutoff `cutoff_hz` at sampling rate `fs_hz`,
    /// equal to `scipy.signal.butter(order, cutoff_hz, fs=fs_hz, output='sos')` (see the module docs).
    ///
    /// # Errors
    /// As [`ButterworthParams::new`].
    pub fn butterworth_lowpass(order: usize, cutoff_hz: f64, fs_hz: f64) -> Result<Self, ParamError> {
        let p = ButterworthParams::new(order, cutoff_hz, fs_hz)?;
        Ok(design(p.order, p.cutoff_hz, p.fs_hz))
    }

    /// The sections, `[b0, b1, b2, 1, a1, a2]` each, in filtering order.
    pub fn sections(&self) -> &[[f64; 6]] {
        &self.sections[..self.len]
    }

    /// Number of sections.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// `false`: a cascade has at least one section.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Gain at DC: the product of the section gains `(b0 + b1 + b2) / (1 + a1 + a2)` (1 for a low-pass).
    pub fn dc_gain(&self) -> f64 {
        self.sections()
            .iter()
            .map(|s| (s[0] + s[1] + s[2]) / (s[3] + s[4] + s[5]))
            .product()
    }

    /// The state for a constant input of 1 held forever: `scipy.signal.sosfilt_zi(sos)` (see the module docs).
    /// Scale by the first sample to start a filter without a transient.
    pub fn steady_state_unit(&self) -> [[f64; 2]; MAX_SECTIONS] {
        let mut zi = [[0.0; 2]; MAX_SECTIONS];
        let mut u = 1.0;
        for (s, z) in self.sections().iter().zip(&mut zi) {
            let [b0, b1, b2, a0, a1, a2] = *s;
            let y = u * (b0 + b1 + b2) / (a0 + a1 + a2);
            z[0] = (b1 + b2) * u - (a1 + a2) * y;
            z[1] = b2 * u - a2 * y;
            u = y;
        }
        zi
    }

    /// Runs one sample through the cascade, updating `state`.
    #[inline]
    pub fn step(&self, state: &mut SosState, x: f64) -> f64 {
        let mut v = x;
        for (s, z) in self.sections[..self.len].iter().zip(&mut state.z) {
            let y = s[0] * v + z[0];
            z[0] = s[1] * v - s[4] * y + z[1];
            z[1] = s[2] * v - s[5] * y;
            v = y;
        }
        v
    }

    /// Filters `data` in place from `state` (`scipy.signal.sosfilt(sos, data, zi=state)`), leaving the final
    /// state in `state`.
    pub fn filter_in_place(&self, state: &mut SosState, data: &mut [f64]) {
        for v in data {
            *v = self.step(state, *v);
        }
    }
}

/// The state of one channel of a [`SosCoefficients`] cascade: two values per section.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SosState {
    z: [[f64; 2]; MAX_SECTIONS],
}

impl SosState {
    /// The zero state (the filter has seen zeros forever).
    pub const fn zero() -> Self {
        Self {
            z: [[0.0; 2]; MAX_SECTIONS],
        }
    }

    /// The steady state of `coeffs` for the constant input `x0` (`sosfilt_zi(sos) * x0`).
    pub fn steady(coeffs: &SosCoefficients, x0: f64) -> Self {
        let mut z = coeffs.steady_state_unit();
        for s in &mut z {
            s[0] *= x0;
            s[1] *= x0;
        }
        Self { z }
    }

    /// The state values, `[s0, s1]` per section (unused sections are zero).
    pub const fn values(&self) -> &[[f64; 2]; MAX_SECTIONS] {
        &self.z
    }
}

/// Validated parameters of a Butterworth low-pass: order, cutoff, sampling rate and gap policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ButterworthParams {
    order: usize,
    cutoff_hz: f64,
    fs_hz: f64,
    gap: GapPolicy,
}

impl ButterworthParams {
    /// Order `1..=8`, cutoff `0 < cutoff_hz < fs_hz / 2` (Hz), nominal sampling rate `fs_hz > 0` (Hz); the gap
    /// policy defaults to [`GapPolicy::DEFAULT`].
    ///
    /// # Errors
    /// [`ParamError::BadInteger`] for an order outside `1..=8`, [`ParamError::NotPositive`] for a rate or cutoff
    /// that is not finite and positive, [`ParamError::OutOfRange`] for a cutoff at or above Nyquist (`fs / 2`,
    /// exclusive).
    pub fn new(order: usize, cutoff_hz: f64, fs_hz: f64) -> Result<Self, ParamError> {
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(ParamError::BadInteger {
                name: "order",
                value: order,
                rule: "Butterworth order must be 1 to 8",
            });
        }
        let fs_hz = ParamError::check_positive("fs_hz", fs_hz)?;
        let cutoff_hz = ParamError::check_positive("cutoff_hz", cutoff_hz)?;
        if cutoff_hz >= fs_hz / 2.0 {
            return Err(ParamError::OutOfRange {
                name: "cutoff_hz (must be below fs_hz / 2)",
                value: cutoff_hz,
                min: 0.0,
                max: fs_hz / 2.0,
            });
        }
        Ok(Self {
            order,
            cutoff_hz,
            fs_hz,
            gap: GapPolicy::DEFAULT,
        })
    }

    /// The same parameters with another gap policy.
    #[must_use]
    pub const fn with_gap_policy(mut self, gap: GapPolicy) -> Self {
        self.gap = gap;
        self
    }

    /// Filter order.
    pub const fn order(&self) -> usize {
        self.order
    }

    /// Cutoff frequency (-3 dB), Hz.
    pub const fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    /// Nominal sampling rate, Hz.
    pub const fn fs_hz(&self) -> f64 {
        self.fs_hz
    }

    /// Gap policy.
    pub const fn gap_policy(&self) -> GapPolicy {
        self.gap
    }

    /// The designed sections (see [`SosCoefficients::butterworth_lowpass`]).
    pub fn coefficients(&self) -> SosCoefficients {
        design(self.order, self.cutoff_hz, self.fs_hz)
    }
}

/// Up to 10 poles (one per conjugate pair, plus reals) or real zeros, as in scipy's `zpk2sos` working arrays.
#[derive(Clone, Copy)]
struct Roots<T: Copy> {
    v: [T; MAX_ORDER + 2],
    n: usize,
}

impl<T: Copy> Roots<T> {
    fn remove(&mut self, i: usize) -> T {
        let r = self.v[i];
        self.v.copy_within(i + 1..self.n, i);
        self.n -= 1;
        r
    }

    fn as_slice(&self) -> &[T] {
        &self.v[..self.n]
    }
}

/// First index of the pole closest to the unit circle among `idx` (scipy `idx_worst`, first minimum wins).
fn idx_worst(p: &[Complex], real_only: bool) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, q) in p.iter().enumerate() {
        if real_only && !q.is_real() {
            continue;
        }
        let d = (1.0 - q.abs()).abs();
        if best.is_none_or(|(_, bd)| d < bd) {
            best = Some((i, d));
        }
    }
    best.map(|(i, _)| i)
}

/// First index of the zero nearest to `to` (scipy `_nearest_real_complex_idx`; all our zeros are real).
fn nearest_zero(z: &[f64], to: Complex) -> usize {
    let mut best = (0, f64::INFINITY);
    for (i, &q) in z.iter().enumerate() {
        let d = Complex::new(q, 0.0).sub(to).abs();
        if d < best.1 {
            best = (i, d);
        }
    }
    best.0
}

/// One section from two real zeros and two poles (a conjugate pair or two reals), `numpy.poly` arithmetic.
fn section(z1: f64, z2: f64, p1: Complex, p2: Complex) -> [f64; 6] {
    let sum = p1.add(p2);
    let prod = p1.mul(p2);
    [1.0, -(z1 + z2), z1 * z2, 1.0, -sum.re, prod.re]
}

/// The design of the module docs, for validated parameters.
fn design(order: usize, cutoff_hz: f64, fs_hz: f64) -> SosCoefficients {
    let n = order;
    let wn = 2.0 * cutoff_hz / fs_hz;
    let fs2 = 4.0; // 2 * fs' with scipy's internal fs' = 2
    let warped = fs2 * libm::tan(core::f64::consts::PI * wn / 2.0);

    // Analog poles scaled by `warped`, mapped by the bilinear transform; the gain from all of them.
    let mut poles = Roots {
        v: [Complex::new(0.0, 0.0); MAX_ORDER + 2],
        n: 0,
    };
    let mut reals = Roots {
        v: [Complex::new(0.0, 0.0); MAX_ORDER + 2],
        n: 0,
    };
    let mut denom = Complex::new(1.0, 0.0);
    let four = Complex::new(fs2, 0.0);
    #[expect(clippy::cast_possible_wrap, reason = "order is at most 8, far below i64::MAX")]
    let ni = n as i64;
    let mut m = -ni + 1;
    while m < ni {
        let theta = core::f64::consts::PI * m as f64 / (2.0 * n as f64);
        let pa = Complex::new(-libm::cos(theta) * warped, -libm::sin(theta) * warped);
        denom = denom.mul(four.sub(pa));
        let pz = four.add(pa).div(four.sub(pa));
        if m == 0 {
            reals.v[reals.n] = Complex::new(pz.re, 0.0);
            reals.n += 1;
        } else if m < 0 {
            poles.v[poles.n] = pz;
            poles.n += 1;
        }
        m += 2;
    }
    let k = libm::pow(warped, n as f64) * Complex::new(1.0, 0.0).div(denom).re;

    // zpk2sos(pairing='nearest'): pad an odd order with a pole and a zero at the origin; complex poles
    // (upper half, sorted by real part) first, then the real poles sorted ascending.
    let mut zeros = Roots {
        v: [-1.0; MAX_ORDER + 2],
        n,
    };
    if n % 2 == 1 {
        reals.v[reals.n] = Complex::new(0.0, 0.0);
        reals.n += 1;
        zeros.v[n] = 0.0;
        zeros.n += 1;
    }
    sort_by_re(&mut poles.v[..poles.n]);
    sort_by_re(&mut reals.v[..reals.n]);
    for i in 0..reals.n {
        poles.v[poles.n] = reals.v[i];
        poles.n += 1;
    }

    let n_sections = n.div_ceil(2);
    let mut sos = [[0.0; 6]; MAX_SECTIONS];
    for si in (0..n_sections).rev() {
        let Some(i1) = idx_worst(poles.as_slice(), false) else {
            break;
        };
        let p1 = poles.remove(i1);
        let any_real_left = poles.as_slice().iter().any(|q| q.is_real());
        if p1.is_real() && !any_real_left {
            // Last remaining real pole: a first-order section padded with a pole and a zero at the origin.
            let z1 = zeros.remove(nearest_zero(zeros.as_slice(), p1));
            sos[si] = section(z1, 0.0, p1, Complex::new(0.0, 0.0));
        } else {
            // scipy's special case (2), a complex pole forced onto a complex zero, needs complex zeros; a
            // Butterworth low-pass has only real ones (-1, and 0 for odd orders), so it never applies here.
            let p2 = if p1.is_real() {
                let i2 = idx_worst(poles.as_slice(), true).unwrap_or(0);
                poles.remove(i2)
            } else {
                Complex::new(p1.re, -p1.im)
            };
            let z1 = zeros.remove(nearest_zero(zeros.as_slice(), p1));
            let z2 = zeros.remove(nearest_zero(zeros.as_slice(), p1));
            sos[si] = section(z1, z2, p1, p2);
        }
    }
    for c in &mut sos[0][..3] {
        *c *= k;
    }
    SosCoefficients {
        sections: sos,
        len: n_sections,
    }
}

/// Insertion sort by real part, then |imaginary part| (scipy `_cplxreal`'s lexsort).
fn sort_by_re(v: &mut [Complex]) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && (v[j].re, v[j].im.abs()) < (v[j - 1].re, v[j - 1].im.abs()) {
            v.swap(j, j - 1);
            j -= 1;
        }
    }
}

/// What a timestamp means on a nominal frame grid, from [`FrameGrid::advance`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridStep {
    /// The first timestamp since construction or reset.
    First,
    /// The timestamp advanced by `skipped + 1` frame periods (rounded): `skipped` frames were dropped.
    Advance {
        /// Frames dropped between the previous sample and this one.
        skipped: u64,
    },
    /// The timestamp did not advance: ignore the sample.
    Stale,
}

/// Maps timestamps to a nominal frame grid for filters designed at one rate (Butterworth, Savitzky-Golay).
///
/// ```text
/// u = dt * fs                      (elapsed frame periods)
/// k = max(1, round(u))             (grid steps; k - 1 frames were dropped)
/// off grid  <=>  |u - k| > GRID_TOLERANCE
/// ```
/// A step shorter than half a period counts as one grid step (and as off grid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameGrid {
    /// Frame periods per nanosecond (`fs * 1e-9`).
    periods_per_ns: f64,
    /// Last accepted timestamp (the [`FrameClock`] rule, inlined: this is the per-sample hot path).
    last_ns: Option<i64>,
    stale: u64,
    off_grid: u64,
    dropped: u64,
}

impl FrameGrid {
    /// A grid at `fs_hz` (validated positive by the caller's params).
    pub const fn new(fs_hz: f64) -> Self {
        Self {
            periods_per_ns: fs_hz * 1e-9,
            last_ns: None,
            stale: 0,
            off_grid: 0,
            dropped: 0,
        }
    }

    /// Places `t_ns` on the grid. Same acceptance rule as [`FrameClock::tick`]: a timestamp that does not
    /// advance is counted and ignored.
    #[inline]
    pub fn advance(&mut self, t_ns: i64) -> GridStep {
        let Some(last) = self.last_ns else {
            self.last_ns = Some(t_ns);
            return GridStep::First;
        };
        if t_ns <= last {
            self.stale += 1;
            return GridStep::Stale;
        }
        self.last_ns = Some(t_ns);
        // t_ns > last, so the difference is positive and fits u64 exactly.
        #[expect(
            clippy::cast_sign_loss,
            reason = "t_ns > last: the wrapped difference is the true gap"
        )]
        let dt_ns = t_ns.wrapping_sub(last) as u64;
        let u = dt_ns as f64 * self.periods_per_ns;
        if (u - 1.0).abs() <= GRID_TOLERANCE {
            return GridStep::Advance { skipped: 0 };
        }
        let k = libm::round(u).max(1.0);
        if (u - k).abs() > GRID_TOLERANCE {
            self.off_grid += 1;
        }
        #[expect(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "k >= 1; absurd steps saturate at u64::MAX, which the gap policy bounds"
        )]
        let skipped = (k - 1.0) as u64;
        self.dropped = self.dropped.saturating_add(skipped);
        GridStep::Advance { skipped }
    }

    /// Forgets the last timestamp (counters are kept).
    pub fn reset(&mut self) {
        self.last_ns = None;
    }

    /// Timestamps that did not advance.
    pub const fn stale(&self) -> u64 {
        self.stale
    }

    /// Steps off the grid by more than [`GRID_TOLERANCE`] of a period.
    pub const fn off_grid(&self) -> u64 {
        self.off_grid
    }

    /// Frames inferred as dropped from timestamp steps of two or more periods.
    pub const fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// A causal Butterworth low-pass of one channel: [`SosCoefficients`] plus a [`SosState`], a nominal
/// [`FrameGrid`] and the [`GapPolicy`] of its [`ButterworthParams`].
///
/// * The first measurement starts the filter in steady state (`sosfilt_zi(sos) * x0`), so a run of
///   measurements equals `scipy.signal.sosfilt(sos, x, zi=sosfilt_zi(sos) * x[0])` and its outputs are flagged
///   [`Provenance::Filtered`].
/// * A missing (`NaN`, or any non-finite) sample, or a frame dropped from the timestamps, feeds the last output back as input
///   (a hold that keeps the filter's dynamics) and is flagged [`Provenance::Predicted`], up to `max_gap`
///   frames; beyond that the output is `NaN` flagged [`Provenance::Missing`] and the next measurement
///   restarts the filter in steady state.
/// * A timestamp that does not advance returns the previous output and is counted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ButterworthSos {
    params: ButterworthParams,
    core: SosCore,
    driver: GridDriver,
}

/// The cascade of a [`ButterworthSos`], apart from time and gaps: sections, state, and whether it started.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SosCore {
    coeffs: SosCoefficients,
    state: SosState,
    primed: bool,
}

impl GridCore for SosCore {
    #[inline]
    fn run(&mut self, x: f64) -> f64 {
        if !self.primed {
            self.state = SosState::steady(&self.coeffs, x);
            self.primed = true;
        }
        self.coeffs.step(&mut self.state, x)
    }

    fn reset_state(&mut self) {
        self.state = SosState::zero();
        self.primed = false;
    }

    fn primed(&self) -> bool {
        self.primed
    }
}

impl ButterworthSos {
    /// A filter designed from `params`.
    pub fn new(params: ButterworthParams) -> Self {
        Self {
            params,
            core: SosCore {
                coeffs: params.coefficients(),
                state: SosState::zero(),
                primed: false,
            },
            driver: GridDriver::new(params.fs_hz, params.gap),
        }
    }

    /// The parameters.
    pub const fn params(&self) -> &ButterworthParams {
        &self.params
    }

    /// The designed sections.
    pub const fn coefficients(&self) -> &SosCoefficients {
        &self.core.coeffs
    }

    /// Runs one finite sample through the cascade, ignoring time and gaps (`biquad-rs` style). The first call
    /// after construction or [`ButterworthSos::reset_state`] starts from the steady state of `x`, so `run`
    /// over a slice equals `sosfilt(sos, x, zi=sosfilt_zi(sos) * x[0])`.
    #[inline]
    pub fn run(&mut self, x: f64) -> f64 {
        self.core.run(x)
    }

    /// Clears the cascade state (the next sample starts in steady state); time and gap tracking are kept.
    pub fn reset_state(&mut self) {
        self.core.reset_state();
    }

    /// Timestamp steps off the nominal grid by more than [`GRID_TOLERANCE`] of a period (filtered as one step).
    pub const fn off_grid_steps(&self) -> u64 {
        self.driver.grid().off_grid()
    }

    /// Frames inferred as dropped from the timestamps (bridged like missing samples).
    pub const fn dropped_frames(&self) -> u64 {
        self.driver.grid().dropped()
    }
}

impl ScalarFilter for ButterworthSos {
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
