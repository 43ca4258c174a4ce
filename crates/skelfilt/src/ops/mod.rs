//! Offline sequence operations on a [`crate::Motion`] or on slices: gap filling, smoothing, per-segment
//! filtering, zero-phase Butterworth ([`zero_phase`]) and centred Savitzky-Golay smoothing and differentiation
//! ([`savgol`]), and resampling onto a new frame rate ([`resample`]).

pub mod bones;
pub mod gapfill;
pub mod gaussian;
pub mod resample;
pub mod savgol;
pub mod segments;
pub mod spline;
pub mod zero_phase;
