//! The time and gap handling of filters designed at one nominal rate ([`crate::ButterworthSos`],
//! [`crate::SavitzkyGolay`], [`crate::butterworth::ButterworthBank`]): a [`GridDriver`] maps timestamps to the
//! frame grid ([`FrameGrid`]) and hands each sample to a [`GridChannel`], which bridges missing and dropped
//! frames by feeding the last output back into the filter's [`GridCore`] (a hold that keeps the filter's
//! dynamics), counts the gap against the [`GapPolicy`], and restarts the core once the gap is too long. A bank
//! of channels that share timestamps keeps one [`FrameGrid`] and one [`GridChannel`] per channel.
//!
//! ```text
//! timestamp stale               -> previous output, counted
//! k frames dropped              -> k bridged steps (stop at the first that is too long)
//! finite x                      -> y = run(x),        Filtered;  gap run ends
//! missing x, core primed, gap <= max_gap
//!                               -> y = run(y_last),   Predicted
//! otherwise                     -> NaN,               Missing;   core reset (next x starts in steady state)
//! ```

use crate::butterworth::{FrameGrid, GridStep};
use crate::common::{GapPolicy, GapState, Provenance, Sample};

/// The part of a grid-driven filter that only sees samples: one finite sample in, one output out.
pub(crate) trait GridCore {
    /// Runs one finite sample (the first after a reset starts the core in steady state at it).
    fn run(&mut self, x: f64) -> f64;
    /// Clears the state; the next [`GridCore::run`] starts in steady state.
    fn reset_state(&mut self);
    /// `true` once a sample has been run since construction or the last reset.
    fn primed(&self) -> bool;
}

/// The gap run and the last output of one grid-driven channel: the per-sample rules of the module docs, once
/// the timestamp has been placed on the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GridChannel {
    gap: GapState,
    last: Sample,
}

impl GridChannel {
    /// No output yet, no gap run.
    pub(crate) const NEW: Self = Self {
        gap: GapState::new(),
        last: Sample::MISSING,
    };

    /// The last output (what a stale timestamp returns).
    #[inline]
    pub(crate) const fn last(&self) -> Sample {
        self.last
    }

    /// Records `y`, the core's output for a measured sample: the gap run ends.
    #[inline]
    pub(crate) fn filtered(&mut self, y: f64) -> Sample {
        self.gap.measured();
        self.last = Sample::new(y, Provenance::Filtered);
        self.last
    }

    /// `skipped` dropped frames, each bridged until the first that is too long.
    #[inline]
    pub(crate) fn skip<C: GridCore>(&mut self, core: &mut C, policy: GapPolicy, skipped: u64) {
        for _ in 0..skipped {
            if !self.bridge(core, policy) {
                break;
            }
        }
    }

    /// One sample on the grid (`NaN` or any non-finite value: missing) through `core`.
    #[inline]
    pub(crate) fn sample<C: GridCore>(&mut self, core: &mut C, policy: GapPolicy, x: f64) -> Sample {
        if x.is_finite() {
            let y = core.run(x);
            self.filtered(y)
        } else {
            self.bridge(core, policy);
            self.last
        }
    }

    /// One missing frame: bridge it or give up. Returns `false` once the gap is too long.
    fn bridge<C: GridCore>(&mut self, core: &mut C, policy: GapPolicy) -> bool {
        if !core.primed() {
            self.last = Sample::MISSING;
            return false;
        }
        if self.gap.missing(policy) {
            let y = core.run(self.last.value);
            self.last = Sample::new(y, Provenance::Predicted);
            true
        } else {
            core.reset_state();
            self.last = Sample::MISSING;
            false
        }
    }
}

/// Timestamps, gaps and the last output of one grid-driven channel; drives a [`GridCore`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GridDriver {
    policy: GapPolicy,
    grid: FrameGrid,
    channel: GridChannel,
}

impl GridDriver {
    /// A driver at the nominal rate `fs_hz` with gap `policy`.
    pub(crate) fn new(fs_hz: f64, policy: GapPolicy) -> Self {
        Self {
            policy,
            grid: FrameGrid::new(fs_hz),
            channel: GridChannel::NEW,
        }
    }

    /// One timestamped sample (`NaN` or any non-finite value: missing) through `core`.
    #[inline]
    pub(crate) fn step<C: GridCore>(&mut self, core: &mut C, t_ns: i64, x: f64) -> Sample {
        match self.grid.advance(t_ns) {
            GridStep::Stale => return self.channel.last(),
            GridStep::First => {}
            GridStep::Advance { skipped } => self.channel.skip(core, self.policy, skipped),
        }
        self.channel.sample(core, self.policy, x)
    }

    /// Resets `core`, the gap run, the timestamp and the last output (counters are kept).
    pub(crate) fn reset<C: GridCore>(&mut self, core: &mut C) {
        core.reset_state();
        self.channel = GridChannel::NEW;
        self.grid.reset();
    }

    /// The frame grid (its counters: stale, off-grid, dropped).
    pub(crate) const fn grid(&self) -> &FrameGrid {
        &self.grid
    }
}
