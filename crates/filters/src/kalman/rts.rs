//! Rauch-Tung-Striebel smoothing: the backward step shared by the offline smoother ([`rts_smooth`], `alloc`
//! feature) and the online fixed-lag smoother ([`super::FixedLag`]).
//!
//! Rauch, Tung & Striebel 1965, "Maximum likelihood estimates of linear dynamic systems", AIAA J. 3(8); in the
//! form of filterpy's `KalmanFilter.rts_smoother`, per axis, with `F_(k+1)` and `P_(k+1|k) = F P F' + Q` of the
//! forward step from `k` to `k + 1`:
//!
//! ```text
//! C_k     = P_k F_(k+1)' P_(k+1|k)^-1
//! xs_k    = x_k + C_k (xs_(k+1) - F_(k+1) x_k)
//! Ps_k    = P_k + C_k (Ps_(k+1) - P_(k+1|k)) C_k'
//! ```
//!
//! A step without a link to its predecessor (the first measurement, a re-initialisation after a long gap or a
//! lock-out) starts a new segment: smoothing never crosses it.
//!
//! Output flags: a filtered or initialising measurement becomes [`Provenance::Filtered`]; a predicted sample
//! inside a gap becomes [`Provenance::Filled`] when a later measurement of the same segment was seen (data on
//! both sides), else stays [`Provenance::Predicted`]; [`Provenance::Rejected`] and [`Provenance::Missing`]
//! stay.

use nalgebra::SMatrix;
#[cfg(feature = "alloc")]
use nalgebra::SVector;

use crate::Provenance;

/// The smoother gain `C = P F' P_pred^-1` (see the module docs); `None` when `P_pred` is singular.
pub(crate) fn smoother_gain<const N: usize>(
    p: &SMatrix<f64, N, N>,
    f: &SMatrix<f64, N, N>,
    p_pred: &SMatrix<f64, N, N>,
) -> Option<SMatrix<f64, N, N>> {
    // C' = P_pred^-1 F P (P and P_pred symmetric).
    let fp = f * p;
    let ct = match p_pred.cholesky() {
        Some(chol) => chol.solve(&fp),
        None => p_pred.try_inverse()? * fp,
    };
    Some(ct.transpose())
}

/// One backward RTS step of one axis (see the module docs). Returns `None` when the predicted covariance is
/// singular.
#[cfg(feature = "alloc")]
pub(crate) fn backward_step<const N: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    f: &SMatrix<f64, N, N>,
    p_pred: &SMatrix<f64, N, N>,
    xs_next: &SVector<f64, N>,
    ps_next: &SMatrix<f64, N, N>,
) -> Option<(SVector<f64, N>, SMatrix<f64, N, N>)> {
    let c = smoother_gain(p, f, p_pred)?;
    let xs = x + c * (xs_next - f * x);
    let ps = p + c * (ps_next - p_pred) * c.transpose();
    Some((xs, (ps + ps.transpose()) * 0.5))
}

/// The smoothed flag of a step whose forward flag was `flag`; `later_measured` tells whether a later step of the
/// same segment used a measurement.
pub(crate) const fn smoothed_flag(flag: Provenance, later_measured: bool) -> Provenance {
    match flag {
        Provenance::Measured | Provenance::Filtered => Provenance::Filtered,
        Provenance::Predicted if later_measured => Provenance::Filled,
        other => other,
    }
}

#[cfg(feature = "alloc")]
pub use offline::{RtsError, Smoothed, rts_smooth};

#[cfg(feature = "alloc")]
mod offline {
    use alloc::vec::Vec;
    use core::fmt;

    use nalgebra::{SMatrix, SVector};

    use super::{backward_step, smoothed_flag};
    use crate::Provenance;
    use crate::kalman::linear::{Kalman, KalmanParams, Outcome};
    use crate::kalman::models::{ObservationModel, TransitionModel};

    /// A data problem found by [`rts_smooth`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum RtsError {
        /// Timestamps must strictly increase.
        TimestampNotIncreasing {
            /// The offending frame.
            frame: usize,
            /// Its timestamp (ns).
            t_ns: i64,
            /// The previous frame's timestamp (ns).
            prev_ns: i64,
        },
    }

    impl fmt::Display for RtsError {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            match *self {
                Self::TimestampNotIncreasing { frame, t_ns, prev_ns } => write!(
                    f,
                    "RTS smoother: timestamp of frame {frame} ({t_ns} ns) does not follow frame {} ({prev_ns} ns)",
                    frame - 1
                ),
            }
        }
    }

    impl core::error::Error for RtsError {}

    /// The RTS-smoothed sequence of one point, frame by frame.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Smoothed<const N: usize> {
        /// Smoothed positions (`H x`), `NaN` where [`Provenance::Missing`].
        pub positions: Vec<[f64; 3]>,
        /// One flag per frame (see the [module docs](super)).
        pub flags: Vec<Provenance>,
        /// Smoothed states per axis (`NaN` where missing).
        pub states: Vec<[SVector<f64, N>; 3]>,
        /// Smoothed covariance of each axis' state, x, y, z (`NaN` where missing).
        pub covariances: Vec<[SMatrix<f64, N, N>; 3]>,
    }

    /// Runs the [`Kalman`] filter with `params` forward over one point's whole sequence, then the RTS backward
    /// pass (see the [module docs](super)). `xyz[k]` is measured at `t_ns[k]` (`NaN` = missing) with
    /// `confidence[k]` (`1` when `None`). Gaps, the gap policy and the robust update act as in the filter.
    ///
    /// # Errors
    /// [`RtsError::TimestampNotIncreasing`] if the timestamps do not strictly increase.
    ///
    /// # Panics
    /// If `xyz` or `confidence` does not have one entry per timestamp (a caller bug).
    #[track_caller]
    pub fn rts_smooth<const N: usize, T, O>(
        params: &KalmanParams<N, T, O>,
        t_ns: &[i64],
        xyz: &[[f64; 3]],
        confidence: Option<&[f64]>,
    ) -> Result<Smoothed<N>, RtsError>
    where
        T: TransitionModel<N> + Clone,
        O: ObservationModel<N> + Clone,
    {
        let n = t_ns.len();
        assert!(
            xyz.len() == n,
            "rts_smooth: {} points for {n} timestamps",
            xyz.len()
        );
        if let Some(c) = confidence {
            assert!(
                c.len() == n,
                "rts_smooth: {} confidences for {n} timestamps",
                c.len()
            );
        }
        if let Some(k) = t_ns.windows(2).position(|w| w[1] <= w[0]) {
            return Err(RtsError::TimestampNotIncreasing {
                frame: k + 1,
                t_ns: t_ns[k + 1],
                prev_ns: t_ns[k],
            });
        }
        let mut kf = Kalman::new(params.clone());
        let h = params.observation().observation();
        let nan_x = [SVector::<f64, N>::repeat(f64::NAN); 3];
        let nan_p = [SMatrix::<f64, N, N>::repeat(f64::NAN); 3];
        let mut outcomes = Vec::with_capacity(n);
        let mut flags = Vec::with_capacity(n);
        let mut states = Vec::with_capacity(n);
        let mut covariances = Vec::with_capacity(n);
        let mut transitions = Vec::with_capacity(n);
        let mut predicted = Vec::with_capacity(n);
        for (k, (&t, &z)) in t_ns.iter().zip(xyz).enumerate() {
            let c = confidence.map_or(1.0, |c| c[k]);
            let outcome = kf.advance(t, z, c);
            outcomes.push(outcome);
            flags.push(kf.last_output().flag);
            if outcome == Outcome::Empty {
                states.push(nan_x);
                covariances.push(nan_p);
            } else {
                states.push(*kf.states());
                covariances.push(*kf.axis_covariances());
            }
            transitions.push(*kf.last_transition());
            predicted.push(*kf.last_predicted_covariances());
        }
        let mut later_measured = false;
        for k in (0..n).rev() {
            if outcomes[k] == Outcome::Empty {
                later_measured = false;
                continue;
            }
            let linked_next = k + 1 < n && outcomes[k + 1].linked();
            if linked_next {
                later_measured |= outcomes[k + 1].measured();
                for a in 0..3 {
                    if let Some((xs, ps)) = backward_step(
                        &states[k][a],
                        &covariances[k][a],
                        &transitions[k + 1],
                        &predicted[k + 1][a],
                        &states[k + 1][a],
                        &covariances[k + 1][a],
                    ) {
                        states[k][a] = xs;
                        covariances[k][a] = ps;
                    }
                }
            } else {
                later_measured = false;
            }
            flags[k] = smoothed_flag(flags[k], later_measured);
        }
        let positions = states
            .iter()
            .map(|x| [(h * x[0])[0], (h * x[1])[0], (h * x[2])[0]])
            .collect();
        Ok(Smoothed {
            positions,
            flags,
            states,
            covariances,
        })
    }
}
