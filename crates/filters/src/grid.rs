//! The time and gap handling of filters designed at one nominal rate ([`crate::ButterworthSos`],
//! [`crate::SavitzkyGolay`]): a [`GridDriver`] maps timestamps to the frame grid ([`FrameGrid`]), bridges
//! missing and dropped frames by feeding the last output back into the filter's [`GridCore`] (a hold that
//! keeps the filter's dynamics), counts the gap against the [`GapPolicy`], and restarts the core once the gap
//! is too long.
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

/// Timestamps, gaps and the last output of one grid-driven channel; drives a [`GridCore`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GridDriver {
    policy: GapPolicy,
    gap: GapState,
    grid: FrameGrid,
    last: Sample,
}

impl GridDriver {
    /// A driver at the nominal rate `fs_hz` with gap `policy`.
    pub(crate) fn new(fs_hz: f64, policy: GapPolicy) -> Self {
        Self {
            policy,
            gap: GapState::new(),
            grid: FrameGrid::new(fs_hz),
            last: Sample::MISSING,
        }
    }

    /// One timestamped sample (`NaN` or any non-finite value: missing) through `core`.
    #[inline]
    pub(crate) fn step<C: GridCore>(&mut self, core: &mut C, t_ns: i64, x: f64) -> Sample {
        match self.grid.advance(t_ns) {
            GridStep::Stale => return self.last,
            GridStep::First => {}
            GridStep::Advance { skipped } => {
                for _ in 0..skipped {
                    if !self.bridge(core) {
                        break;
                    }
                }
            }
        }
        if x.is_finite() {
            self.gap.measured();
            let y = core.run(x);
            self.last = Sample::new(y, Provenance::Filtered);
        } else {
            self.bridge(core);
        }
        self.last
    }

    /// One missing frame: bridge it or give up. Returns `false` once the gap is too long.
    fn bridge<C: GridCore>(&mut self, core: &mut C) -> bool {
        if !core.primed() {
            self.last = Sample::MISSING;
            return false;
        }
        if self.gap.missing(self.policy) {
            let y = core.run(self.last.value);
            self.last = Sample::new(y, Provenance::Predicted);
            true
        } else {
            core.reset_state();
            self.last = Sample::MISSING;
            false
        }
    }

    /// Resets `core`, the gap run, the timestamp and the last output (counters are kept).
    pub(crate) fn reset<C: GridCore>(&mut self, core: &mut C) {
        core.reset_state();
        self.gap = GapState::new();
        self.grid.reset();
        self.last = Sample::MISSING;
    }

    /// The frame grid (its counters: stale, off-grid, dropped).
    pub(crate) const fn grid(&self) -> &FrameGrid {
        &self.grid
    }
}
