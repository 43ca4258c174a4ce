//! # skelfilt-filters
//!
//! `no_std`, allocation-free causal filters for 3D skeleton streams: moving averages, Holt double exponential,
//! One Euro, Butterworth, Savitzky-Golay, Hampel, and the Kalman family (see [`kalman`]).
//!
//! Every filter follows one pattern (after `biquad-rs`):
//!
//! * parameters are validated once into a small `Copy` params struct (`Params::new(..) -> Result`), so the hot
//!   path cannot fail;
//! * the filter state is apart from the parameters; [`ScalarFilter::step`] takes a timestamp in integer
//!   nanoseconds and a sample (`NaN` = missing) and returns a [`Sample`]: a value plus a [`Provenance`] flag;
//! * [`ScalarFilter::reset`] clears the state;
//! * a [`Bank`] runs one filter per channel over `J` points x 3 axes, taking slices.
//!
//! ## Time
//! Timestamps drive every rate-dependent filter, so variable frame rates work. A timestamp equal to or earlier
//! than the previous one is *not* applied: the filter returns its previous output unchanged and counts the event
//! (see [`FrameClock`]).
//!
//! ## Missing samples
//! A `NaN` input is a missing sample. Each filter bridges up to `max_gap` consecutive missing samples (holding its
//! last output, or extrapolating where it has a slope) and flags those outputs [`Provenance::Predicted`]; beyond
//! `max_gap` it outputs `NaN` flagged [`Provenance::Missing`] and re-initialises from the next measurement, so a
//! `NaN` never poisons later output (see [`GapPolicy`]).
#![no_std]

#[cfg(feature = "alloc")]
extern crate alloc;

mod bank;
pub mod butterworth;
mod butterworth_bank;
mod common;
pub mod constraints;
mod error;
mod grid;
pub mod hampel;
pub mod kalman;
pub mod particle;
pub mod savgol;
mod smoothing;

pub use bank::{Bank, PointBank};
#[cfg(feature = "alloc")]
pub use bank::{VecBank, VecPointBank};
pub use butterworth::{
    ButterworthParams, ButterworthSos, FrameGrid, GRID_TOLERANCE, GridStep, MAX_SECTIONS, SosCoefficients,
    SosState,
};
pub use common::{
    FrameClock, GapPolicy, GapState, PointFilter, PointSample, Provenance, Sample, ScalarFilter, Tick,
};
pub use error::ParamError;
pub use hampel::{Hampel, HampelParams};
pub use particle::{Likelihood, ParticleCv, ParticleParams, Pcg32};
pub use savgol::{SavitzkyGolay, SavitzkyGolayParams, savgol_coefficients};
pub use smoothing::{
    DistanceMode, Ema, EmaParams, EmaSmoothing, Holt, HoltParams, OneEuro, OneEuroParams, RelativeVelocity,
    RelativeVelocityParams, Sma, SmaParams, ValueScaled, Wma, WmaParams, object_scale_xy, step_frame_scaled,
};
