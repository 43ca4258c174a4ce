//! The linear Kalman family for 3D points: order 0 (position random walk, [`KalmanPos`]), order 1 (constant
//! velocity, [`KalmanCv`]) and order 2 (constant acceleration, [`KalmanCa`]), with a robust update, offline RTS
//! and online fixed-lag smoothing, and likelihood tuning.
//!
//! * [`Kalman`] is the engine, generic over the state size `N` and the models ([`TransitionModel`],
//!   [`ObservationModel`]); the defaults are the continuous white-noise kinematic model [`WienerProcess`]
//!   discretised for every step's `dt` (variable frame rate) and the direct position measurement
//!   [`PositionObservation`]. It implements [`crate::PointFilter`], so [`crate::PointBank`] runs it over a
//!   skeleton.
//! * [`KalmanParams`] validates the parameters once; [`KalmanParams::from_noise`] picks `q` from the measurement
//!   noise and the motion bandwidth, [`tune`] fits `q` (and `r`) to a recording.
//! * [`RobustParams`]: chi-square innovation gate, Huber update, lock-out guard (module [`robust`]).
//! * [`AdaptiveNoise`]: online, innovation-based estimate of the measurement noise per coordinate, with
//!   forgetting, outlier gate and bounds (module [`adaptive`]).
//! * [`rts_smooth`] (offline, `alloc`) and [`FixedLag`] (online, look-ahead `L` frames): RTS smoothing
//!   (module [`rts`]).
//! * [`Imm`]: interacting multiple models, per coordinate a calm and an agile kinematic filter mixed by a
//!   Markov chain (Blom & Bar-Shalom 1988; module [`imm`]), and [`ImmFixedLag`], its online fixed-lag smoother
//!   ([`imm_smooth`]: the offline one, `alloc`).
//! * [`KalmanDe`] (`alloc`): a bank of filters whose outputs are corrected towards bone lengths by
//!   differential evolution with feedback (Das et al.), the survey's hybrid comparison method.
//!
//! Nothing allocates after construction; state lives in `nalgebra` `SMatrix<f64, N, N>` on the stack.

pub mod adaptive;
#[cfg(feature = "alloc")]
mod de;
pub mod ekf;
mod fixed_lag;
pub mod imm;
pub mod imm_fixed_lag;
mod linear;
mod models;
pub mod robust;
pub mod rts;
pub mod tobit;
mod tune;
pub mod ukf;

pub use adaptive::AdaptiveNoise;
#[cfg(feature = "alloc")]
pub use de::{DeParams, KalmanDe};
pub use ekf::{
    Ekf, JacobianModel, NonlinearModel, ObserverError, SEGMENT_MEASUREMENTS, SEGMENT_STATES, SegmentCv,
    Update,
};
pub use fixed_lag::FixedLag;
pub use imm::{Imm, ImmCv2, ImmParams};
pub use imm_fixed_lag::ImmFixedLag;
#[cfg(feature = "alloc")]
pub use imm_fixed_lag::{ImmSmoothed, imm_smooth};
pub use linear::{Kalman, KalmanParams};
pub use models::{ObservationModel, PositionObservation, TransitionModel, WienerProcess};
pub use robust::{RobustParams, chi2_quantile};
#[cfg(feature = "alloc")]
pub use rts::{RtsError, Smoothed, rts_smooth};
pub use tobit::{Tobit, TobitParams};
pub use tune::{TuneError, TuneOptions, Tuned, innovation_log_likelihood, tune};
pub use ukf::{MerweParams, Ukf};

/// Order 0: position random walk (1 state per axis).
pub type KalmanPos = Kalman<1>;
/// Order 1: constant velocity (position, velocity per axis).
pub type KalmanCv = Kalman<2>;
/// Order 2: constant acceleration (position, velocity, acceleration per axis).
pub type KalmanCa = Kalman<3>;
/// Parameters of [`KalmanPos`].
pub type KalmanPosParams = KalmanParams<1>;
/// Parameters of [`KalmanCv`].
pub type KalmanCvParams = KalmanParams<2>;
/// Parameters of [`KalmanCa`].
pub type KalmanCaParams = KalmanParams<3>;
