//! A causal Butterworth low-pass over every channel of a frame at once: [`ButterworthBank`].
//!
//! A [`crate::Bank`] of [`ButterworthSos`] keeps a full filter per channel: its own frame grid, gap run and
//! section state, stepped one channel after the other. The channels of a skeleton frame share their
//! timestamps, so [`ButterworthBank`] keeps one [`FrameGrid`] for the frame, the gap run and last output of
//! each channel, and the section state *channel-major per section*, so that the common frame (every channel
//! measured and running, one period after the last) is one pass per section across all channels, which the
//! compiler can vectorise. Every channel follows [`ButterworthSos`] exactly: the same operations in the same
//! order, and the gap, bridge and restart rules of the crate's grid driver, which it shares with
//! [`ButterworthSos`] and [`crate::SavitzkyGolay`]. A bank's output equals that of one [`ButterworthSos`] per
//! channel bit for bit, flags included (tested over random data with gaps, dropped frames and stale
//! timestamps).
//!
//! ```text
//! state layout (n channels, S sections):   z[(2 s) n + c] = s0,   z[(2 s + 1) n + c] = s1   of section s, channel c
//! per section s, channel c:                y = b0 x + s0;  s0 <- b1 x - a1 y + s1;  s1 <- b2 x - a2 y;  x <- y
//!                                          (scipy.signal.sosfilt, transposed direct form II)
//! first measurement x0 of a channel:       (s0, s1) = sosfilt_zi(sos)[s] * x0    (steady state)
//! ```
//! The section recurrence is that of `scipy.signal.sosfilt`; the form is the transposed direct form II of
//! Oppenheim & Schafer, Discrete-Time Signal Processing (3rd ed.), sec. 6.4.
//!
//! Storage is a `Vec` (with the `alloc` feature, [`ButterworthBank::new`]) or caller-provided slices or arrays
//! in `no_std` code ([`ButterworthBank::from_storage`]); stepping a frame never allocates.

use crate::Provenance;
#[cfg(doc)]
use crate::ScalarFilter;
#[cfg(doc)]
use crate::butterworth::ButterworthSos;
use crate::butterworth::{ButterworthParams, FrameGrid, GridStep, MAX_SECTIONS, SosCoefficients};
use crate::grid::{GridChannel, GridCore};

impl ButterworthParams {
    /// Number of `f64` state values a [`ButterworthBank`] of these parameters needs for `channels` channels:
    /// two per section per channel (at most `2 * MAX_SECTIONS * channels`).
    pub fn bank_state_len(&self, channels: usize) -> usize {
        2 * self.order().div_ceil(2) * channels
    }
}

/// The bookkeeping of one channel of a [`ButterworthBank`]: its gap run, its last output and whether its
/// cascade has started. Opaque; storage for a bank of `n` channels is `n` copies of
/// [`ButterworthChannel::NEW`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ButterworthChannel {
    grid: GridChannel,
    primed: bool,
}

impl ButterworthChannel {
    /// A channel that has seen nothing.
    pub const NEW: Self = Self {
        grid: GridChannel::NEW,
        primed: false,
    };
}

impl Default for ButterworthChannel {
    fn default() -> Self {
        Self::NEW
    }
}

/// A causal Butterworth low-pass of every channel of a frame (see the module docs): one [`FrameGrid`], the
/// section state of all channels channel-major per section, and per channel the gap rules of
/// [`ButterworthSos`], whose output it equals channel by channel, bit for bit.
///
/// `Z` stores the section state (`f64`, at least [`ButterworthParams::bank_state_len`] values) and `C` the
/// channels (one [`ButterworthChannel`] each): `Vec`s, arrays or borrowed slices.
///
/// ```
/// use skelfilt_filters::butterworth::ButterworthBank;
/// use skelfilt_filters::{ButterworthParams, Provenance};
///
/// let params = ButterworthParams::new(4, 6.0, 100.0)?;
/// let mut bank = ButterworthBank::new(params, 6); // two points x 3 axes
/// let (mut out, mut flags) = ([0.0; 6], [Provenance::Missing; 6]);
/// bank.step_frame(0, &[1.0, 2.0, 3.0, 4.0, f64::NAN, 6.0], &mut out, &mut flags);
/// assert_eq!(flags[4], Provenance::Missing); // never measured: nothing to bridge
/// bank.step_frame(10_000_000, &[1.0, 2.0, 3.0, 4.0, f64::NAN, 6.0], &mut out, &mut flags);
/// assert!((out[0] - 1.0).abs() < 1e-12); // started in steady state
/// # Ok::<(), skelfilt_filters::ParamError>(())
/// ```
#[derive(Debug, Clone)]
pub struct ButterworthBank<Z, C> {
    params: ButterworthParams,
    coeffs: SosCoefficients,
    /// `sosfilt_zi(sos)`: the steady state of each section for a constant input of 1.
    unit: [[f64; 2]; MAX_SECTIONS],
    grid: FrameGrid,
    /// Channels whose cascade has not started (the all-channel pass needs none).
    unprimed: usize,
    state: Z,
    channels: C,
}

/// A [`ButterworthBank`] that owns its storage in `Vec`s.
#[cfg(feature = "alloc")]
pub type VecButterworthBank = ButterworthBank<alloc::vec::Vec<f64>, alloc::vec::Vec<ButterworthChannel>>;

#[cfg(feature = "alloc")]
impl ButterworthBank<alloc::vec::Vec<f64>, alloc::vec::Vec<ButterworthChannel>> {
    /// A bank of `channels` channels filtered with `params` (allocates its storage once, here).
    pub fn new(params: ButterworthParams, channels: usize) -> Self {
        Self::from_storage(
            params,
            alloc::vec![0.0; params.bank_state_len(channels)],
            alloc::vec![ButterworthChannel::NEW; channels],
        )
    }
}

/// The section state of every channel, as one [`ButterworthBank::step_frame`] sees it.
struct Cascades<'a> {
    coeffs: &'a SosCoefficients,
    unit: &'a [[f64; 2]; MAX_SECTIONS],
    /// `2 * sections * n` values, laid out as in the module docs.
    z: &'a mut [f64],
    n: usize,
    unprimed: &'a mut usize,
}

impl<'a> Cascades<'a> {
    /// Channel `c` (whose bookkeeping is `ch`) split into its core, a [`GridCore`] over its column of the
    /// state, and its gap bookkeeping.
    #[inline]
    fn channel<'b>(
        &'b mut self,
        c: usize,
        ch: &'b mut ButterworthChannel,
    ) -> (Column<'b, 'a>, &'b mut GridChannel) {
        let ButterworthChannel { grid, primed } = ch;
        (Column { all: self, c, primed }, grid)
    }
}

/// Channel `c` of a bank seen as a [`GridCore`]: its column of the section state.
struct Column<'b, 'a> {
    all: &'b mut Cascades<'a>,
    c: usize,
    primed: &'b mut bool,
}

impl GridCore for Column<'_, '_> {
    /// `SosCore::run` of [`ButterworthSos`] on this channel's column (same operations, same order).
    #[inline]
    fn run(&mut self, x: f64) -> f64 {
        let Cascades {
            coeffs,
            unit,
            z,
            n,
            unprimed,
        } = &mut *self.all;
        let (n, c) = (*n, self.c);
        if !*self.primed {
            for (k, u) in unit[..coeffs.len()].iter().enumerate() {
                z[2 * k * n + c] = u[0] * x;
                z[(2 * k + 1) * n + c] = u[1] * x;
            }
            *self.primed = true;
            **unprimed -= 1;
        }
        let mut v = x;
        for (k, s) in coeffs.sections().iter().enumerate() {
            let i = 2 * k * n + c;
            let y = s[0] * v + z[i];
            z[i] = s[1] * v - s[4] * y + z[i + n];
            z[i + n] = s[2] * v - s[5] * y;
            v = y;
        }
        v
    }

    fn reset_state(&mut self) {
        // The column is overwritten by the steady state at the next `run`.
        if *self.primed {
            *self.primed = false;
            *self.all.unprimed += 1;
        }
    }

    fn primed(&self) -> bool {
        *self.primed
    }
}

impl<Z, C> ButterworthBank<Z, C>
where
    Z: AsRef<[f64]> + AsMut<[f64]>,
    C: AsRef<[ButterworthChannel]> + AsMut<[ButterworthChannel]>,
{
    /// A bank over caller-provided storage: `state` holds at least [`ButterworthParams::bank_state_len`]
    /// values (the rest is unused) and `channels` one entry per channel. Both are cleared here.
    ///
    /// # Panics
    /// If `state` is too short for `channels` (a caller bug).
    #[track_caller]
    pub fn from_storage(params: ButterworthParams, mut state: Z, mut channels: C) -> Self {
        let n = channels.as_ref().len();
        let coeffs = params.coefficients();
        // `bank_state_len`: the design has `order.div_ceil(2)` sections.
        let need = 2 * coeffs.len() * n;
        assert!(
            state.as_ref().len() >= need,
            "ButterworthBank::from_storage: {n} channels of order {} need {need} state values, got {}",
            params.order(),
            state.as_ref().len()
        );
        state.as_mut().fill(0.0);
        channels.as_mut().fill(ButterworthChannel::NEW);
        Self {
            params,
            coeffs,
            unit: coeffs.steady_state_unit(),
            grid: FrameGrid::new(params.fs_hz()),
            unprimed: n,
            state,
            channels,
        }
    }

    /// Gives the storage back (section state, channels).
    pub fn into_storage(self) -> (Z, C) {
        (self.state, self.channels)
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.channels.as_ref().len()
    }

    /// The parameters (every channel's).
    pub const fn params(&self) -> &ButterworthParams {
        &self.params
    }

    /// The designed sections.
    pub const fn coefficients(&self) -> &SosCoefficients {
        &self.coeffs
    }

    /// Steps every channel with one frame taken at `t_ns` (`NaN` or any non-finite value: missing), writing
    /// each channel's output and flag: what [`ButterworthSos`]'s [`ScalarFilter::step`] gives per channel.
    ///
    /// # Panics
    /// If `input`, `output` or `flags` does not have one entry per channel (a caller bug).
    #[track_caller]
    pub fn step_frame(&mut self, t_ns: i64, input: &[f64], output: &mut [f64], flags: &mut [Provenance]) {
        let n = self.channels.as_ref().len();
        assert!(
            input.len() == n && output.len() == n && flags.len() == n,
            "ButterworthBank::step_frame: bank has {n} channels, got input {}, output {}, flags {}",
            input.len(),
            output.len(),
            flags.len()
        );
        let policy = self.params.gap_policy();
        let mut all = Cascades {
            coeffs: &self.coeffs,
            unit: &self.unit,
            z: &mut self.state.as_mut()[..2 * self.coeffs.len() * n],
            n,
            unprimed: &mut self.unprimed,
        };
        let channels = self.channels.as_mut();
        match self.grid.advance(t_ns) {
            GridStep::Stale => {
                for ((ch, y), f) in channels.iter().zip(output).zip(flags) {
                    let s = ch.grid.last();
                    (*y, *f) = (s.value, s.flag);
                }
                return;
            }
            GridStep::First | GridStep::Advance { skipped: 0 } => {}
            GridStep::Advance { skipped } => {
                for (c, ch) in channels.iter_mut().enumerate() {
                    let (mut core, grid) = all.channel(c, ch);
                    grid.skip(&mut core, policy, skipped);
                }
            }
        }
        if *all.unprimed == 0 && input.iter().all(|v| v.is_finite()) {
            Self::run_all(all.coeffs, all.z, channels, input, output, flags);
            return;
        }
        for (c, (ch, ((&x, y), f))) in channels
            .iter_mut()
            .zip(input.iter().zip(output.iter_mut()).zip(flags.iter_mut()))
            .enumerate()
        {
            let (mut core, grid) = all.channel(c, ch);
            let s = grid.sample(&mut core, policy, x);
            (*y, *f) = (s.value, s.flag);
        }
    }

    /// The common frame: every channel running and measured. One pass per section across all channels.
    fn run_all(
        coeffs: &SosCoefficients,
        z: &mut [f64],
        channels: &mut [ButterworthChannel],
        input: &[f64],
        output: &mut [f64],
        flags: &mut [Provenance],
    ) {
        let n = channels.len();
        if n == 0 {
            return;
        }
        output.copy_from_slice(input);
        for (s, zk) in coeffs.sections().iter().zip(z.chunks_exact_mut(2 * n)) {
            let (za, zb) = zk.split_at_mut(n);
            for ((v, a), b) in output.iter_mut().zip(za.iter_mut()).zip(zb.iter_mut()) {
                let x = *v;
                let y = s[0] * x + *a;
                *a = s[1] * x - s[4] * y + *b;
                *b = s[2] * x - s[5] * y;
                *v = y;
            }
        }
        for (ch, &y) in channels.iter_mut().zip(output.iter()) {
            ch.grid.filtered(y);
        }
        flags.fill(Provenance::Filtered);
    }

    /// Resets every channel and the timestamp (counters are kept): the next frame starts afresh.
    pub fn reset(&mut self) {
        self.state.as_mut().fill(0.0);
        self.channels.as_mut().fill(ButterworthChannel::NEW);
        self.unprimed = self.channels.as_ref().len();
        self.grid.reset();
    }

    /// Frames whose timestamp did not advance (each returned the previous outputs). One count per frame,
    /// where a [`crate::Bank`] of [`ButterworthSos`] counts once per channel.
    pub const fn stale_timestamps(&self) -> u64 {
        self.grid.stale()
    }

    /// Timestamp steps off the nominal grid by more than [`crate::GRID_TOLERANCE`] of a period.
    pub const fn off_grid_steps(&self) -> u64 {
        self.grid.off_grid()
    }

    /// Frames inferred as dropped from the timestamps (bridged like missing samples).
    pub const fn dropped_frames(&self) -> u64 {
        self.grid.dropped()
    }
}
