//! Online fixed-lag smoothing of the interacting multiple model filter ([`super::Imm`]), with an
//! allocation-free ring buffer, and its offline twin over a whole sequence ([`imm_smooth`], `alloc`).
//!
//! The forward pass is the IMM filter. Its output at each step is, per coordinate, a mixture of `M` Gaussians;
//! the smoother replaces it by the moment-matched Gaussian (mean `x`, covariance `P`, see below) and runs the RTS
//! backward pass of [`super::rts`] over those. Because every model of one filter shares the transition `F` and
//! mixing only regroups the mixture, the prediction of the combined estimate from step `k` to `k + 1` is exactly
//! the combined IMM prediction, a Kalman prediction whose process noise is the models' weighted by the
//! predicted mode probabilities `c_j`:
//!
//! ```text
//! x_k      = sum_j mu_j x_j,   P_k = sum_j mu_j (P_j + (x_j - x_k)(x_j - x_k)')
//! P_(k+1|k) = F P_k F' + sum_j c_j Q_j,   c_j = sum_i pi_ij mu_i
//! C_k      = P_k F' P_(k+1|k)^-1,   xs_k = x_k + C_k (xs_(k+1) - F x_k)
//! ```
//!
//! This is the combined-estimate approximation of IMM smoothing (the backward pass sees one Gaussian per
//! step, not one per model: Bar-Shalom, Li & Kirubarajan 2001, *Estimation with Applications to Tracking and
//! Navigation*, section 11.6.7, discusses the exact smoothers it approximates; Lopez & Danes 2017, "Exploiting
//! Rauch-Tung-Striebel formulae for IMM smoothing", IEEE TSP 65(19), give a per-model backward pass). The
//! forward filter's calm or agile mode still sets how strongly the backward pass pulls each step towards the
//! later ones: a step in a fast swing (agile mode, large `Q`) is smoothed little, a still one a lot.
//!
//! Each coordinate has its own segments: a step that did not predict from the previous one (a first
//! measurement, a re-initialisation after a long gap or a lock-out) starts a new one, and smoothing never
//! crosses it. Flags per coordinate as [`super::FixedLag`]'s (see [`super::rts`]); the point's flag is the least
//! trustworthy of its coordinates'.

use nalgebra::{SMatrix, SVector};

use super::imm::{Imm, ImmParams};
use super::linear::distrust;
use super::rts::{smoothed_flag, smoother_gain};
use crate::{ParamError, PointFilter, PointSample, Provenance};

/// One coordinate of one forward step kept in the window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisEntry<const N: usize, const M: usize> {
    // The forward flag; `Missing`: no state.
    flag: Provenance,
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    mu: [f64; M],
    // Whether the following step predicted from this one; then the backward step is `xs = b + C xs_next`.
    linked_next: bool,
    c: SMatrix<f64, N, N>,
    b: SVector<f64, N>,
}

impl<const N: usize, const M: usize> AxisEntry<N, M> {
    const EMPTY: Self = Self {
        flag: Provenance::Missing,
        x: SVector::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; 1])),
        p: SMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; N])),
        mu: [0.0; M],
        linked_next: false,
        c: SMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; N])),
        b: SVector::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; 1])),
    };

    /// Whether the forward step used a measurement.
    const fn measured(&self) -> bool {
        matches!(self.flag, Provenance::Measured | Provenance::Filtered)
    }

    /// This step's state in the backward pass: smoothed from `next`, the state of the following step, where
    /// that step predicted from this one (`xs = b + C xs_next`), else the filtered estimate (the newest step, or
    /// the last of a segment).
    fn backward(&self, next: Option<&Backward<N>>) -> Backward<N> {
        let (xs, later_measured) = match next {
            Some(n) if self.linked_next => (self.b + self.c * n.xs, n.later_measured || n.measured),
            _ => (self.x, false),
        };
        Backward {
            xs,
            later_measured,
            measured: self.measured(),
        }
    }

    /// The smoothed position and flag of this step in backward state `state` (`NaN` flagged missing without
    /// a forward state).
    fn output(&self, state: &Backward<N>) -> (f64, Provenance) {
        if self.flag == Provenance::Missing {
            (f64::NAN, Provenance::Missing)
        } else {
            (state.xs[0], smoothed_flag(self.flag, state.later_measured))
        }
    }
}

/// The backward pass's state at one step of one coordinate.
#[derive(Debug, Clone, Copy)]
struct Backward<const N: usize> {
    xs: SVector<f64, N>,
    // Whether a later step of the same segment used a measurement.
    later_measured: bool,
    // Whether this step did.
    measured: bool,
}

/// The filter's combined estimate of the step it just made, at `t_ns`.
fn entry_of<const N: usize, const M: usize>(filter: &Imm<N, M>, t_ns: i64) -> Entry<N, M> {
    let flags = filter.axis_flags();
    let mut e = Entry { t_ns, ..Entry::EMPTY };
    for (a, ae) in e.axes.iter_mut().enumerate() {
        if let Some((x, p)) = filter.combined(a) {
            ae.flag = flags[a];
            ae.x = x;
            ae.p = p;
            ae.mu = filter.mode_probabilities(a);
        }
    }
    e
}

/// Links each coordinate of `entry` (the step before the one `filter` just made) to that step, where the
/// filter predicted from it: the smoother gain `C` and offset `b = x - C F x` of its backward step.
fn link<const N: usize, const M: usize>(entry: &mut Entry<N, M>, filter: &Imm<N, M>) {
    let flags = filter.axis_flags();
    let f = *filter.last_transition();
    for (e, &flag) in entry.axes.iter_mut().zip(&flags) {
        let predicted_from_it = matches!(
            flag,
            Provenance::Filtered | Provenance::Rejected | Provenance::Predicted
        );
        if e.flag == Provenance::Missing || !predicted_from_it {
            continue;
        }
        let pp = filter.predicted_covariance(&e.p, &e.mu);
        if let Some(c) = smoother_gain(&e.p, &f, &pp) {
            e.b = e.x - c * f * e.x;
            e.c = c;
            e.linked_next = true;
        }
    }
}

/// One forward step kept in the window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry<const N: usize, const M: usize> {
    t_ns: i64,
    axes: [AxisEntry<N, M>; 3],
}

impl<const N: usize, const M: usize> Entry<N, M> {
    const EMPTY: Self = Self {
        t_ns: 0,
        axes: [AxisEntry::EMPTY; 3],
    };
}

/// A fixed-lag smoother of one 3D point over an [`Imm`] filter (see the [module docs](self)): at step `t` it
/// outputs the smoothed estimate of frame `t - lag`, for a `lag` of 1 to `CAP - 1` frames chosen at
/// construction (the window holds the `lag + 1` steps `t - lag ..= t`).
///
/// During the first `lag` steps there is no frame `t - lag` yet and the output is `NaN` flagged
/// [`Provenance::Missing`]; [`ImmFixedLag::lagged_t_ns`] gives the timestamp of the frame an output describes.
/// A stale timestamp returns the previous output.
///
/// [`PointFilter::step`] is [`ImmFixedLag::advance`] (the forward step) then [`ImmFixedLag::emit`] (the
/// backward pass).
///
/// Cost per step: one IMM step, per coordinate one moment match and one smoother gain (an `N x N` Cholesky
/// solve), and `lag` backward mean updates. The window is a fixed array of `CAP` steps: nothing is allocated
/// after construction.
#[derive(Debug, Clone, PartialEq)]
pub struct ImmFixedLag<const N: usize, const M: usize, const CAP: usize> {
    filter: Imm<N, M>,
    lag: usize,
    // Steps t-lag ..= t, oldest at `head`; `len` of them valid.
    ring: [Entry<N, M>; CAP],
    head: usize,
    len: usize,
    last: PointSample,
    last_axis_flags: [Provenance; 3],
    last_t_ns: Option<i64>,
}

impl<const N: usize, const M: usize, const CAP: usize> ImmFixedLag<N, M, CAP> {
    /// A smoother with an empty window, its output `lag` frames behind its input.
    ///
    /// # Errors
    /// [`ParamError::BadInteger`] unless `1 <= lag < CAP`.
    pub fn new(params: ImmParams<N, M>, lag: usize) -> Result<Self, ParamError> {
        if lag == 0 || lag >= CAP {
            return Err(ParamError::BadInteger {
                name: "lag",
                value: lag,
                rule: "the lag of an IMM fixed-lag smoother is 1 frame or more, and less than its window's capacity",
            });
        }
        Ok(Self {
            filter: Imm::new(params),
            lag,
            ring: [Entry::EMPTY; CAP],
            head: 0,
            len: 0,
            last: PointSample::MISSING,
            last_axis_flags: [Provenance::Missing; 3],
            last_t_ns: None,
        })
    }

    /// Look-ahead of the output in frames.
    pub const fn look_ahead(&self) -> usize {
        self.lag
    }

    /// The forward filter (its state is the filtered estimate of the newest frame).
    pub const fn filter(&self) -> &Imm<N, M> {
        &self.filter
    }

    /// Timestamp of the frame the last output describes (`None` before the window filled up).
    pub const fn lagged_t_ns(&self) -> Option<i64> {
        self.last_t_ns
    }

    /// The flag of each coordinate of the last output.
    pub const fn axis_flags(&self) -> [Provenance; 3] {
        self.last_axis_flags
    }

    /// Ring index of the `i`-th step of the window (0 = oldest).
    const fn slot(&self, i: usize) -> usize {
        let i = self.head + i;
        if i >= CAP { i - CAP } else { i }
    }

    /// The forward step: runs the filter on the measurement, links the previous step to it and keeps its
    /// combined estimate in the window. Returns the filter's (unsmoothed) output, or `None` for a stale
    /// timestamp (nothing changes).
    pub fn advance(&mut self, t_ns: i64, xyz: [f64; 3], confidence: f64) -> Option<PointSample> {
        let stale = self.filter.stale_timestamps();
        let out = self.filter.step(t_ns, xyz, confidence);
        if self.filter.stale_timestamps() != stale {
            return None;
        }
        if self.len > 0 {
            self.link_newest();
        }
        if self.len == self.lag + 1 {
            self.head = self.slot(1);
        } else {
            self.len += 1;
        }
        let current = entry_of(&self.filter, t_ns);
        let newest = self.slot(self.len - 1);
        self.ring[newest] = current;
        Some(out)
    }

    /// The backward pass over the window: the smoothed estimate of the step `lag` steps before the newest,
    /// `NaN` flagged [`Provenance::Missing`] while the window is not full.
    pub fn emit(&mut self) -> PointSample {
        if self.len < self.lag + 1 {
            self.last = PointSample::MISSING;
            self.last_axis_flags = [Provenance::Missing; 3];
            self.last_t_ns = None;
        } else {
            self.last = self.smooth_oldest();
            self.last_t_ns = Some(self.ring[self.head].t_ns);
        }
        self.last
    }

    /// Links each coordinate of the newest window entry to the step the filter just made, where it predicted
    /// from it.
    fn link_newest(&mut self) {
        let newest = self.slot(self.len - 1);
        link(&mut self.ring[newest], &self.filter);
    }

    /// Backward pass from the newest step of the full window to the oldest; the smoothed output of the oldest.
    fn smooth_oldest(&mut self) -> PointSample {
        let mut xyz = [f64::NAN; 3];
        let mut flag = Provenance::Measured;
        for (a, out) in xyz.iter_mut().enumerate() {
            let mut state = self.ring[self.slot(self.lag)].axes[a].backward(None);
            for i in (0..self.lag).rev() {
                state = self.ring[self.slot(i)].axes[a].backward(Some(&state));
            }
            let axis_flag;
            (*out, axis_flag) = self.ring[self.head].axes[a].output(&state);
            self.last_axis_flags[a] = axis_flag;
            if distrust(axis_flag) > distrust(flag) {
                flag = axis_flag;
            }
        }
        PointSample { xyz, flag }
    }
}

impl<const N: usize, const M: usize, const CAP: usize> PointFilter for ImmFixedLag<N, M, CAP> {
    fn step(&mut self, t_ns: i64, xyz: [f64; 3], confidence: f64) -> PointSample {
        match self.advance(t_ns, xyz, confidence) {
            Some(_) => self.emit(),
            None => self.last,
        }
    }

    fn reset(&mut self) {
        self.filter.reset();
        self.head = 0;
        self.len = 0;
        self.last = PointSample::MISSING;
        self.last_axis_flags = [Provenance::Missing; 3];
        self.last_t_ns = None;
    }

    fn stale_timestamps(&self) -> u64 {
        self.filter.stale_timestamps()
    }
}

#[cfg(feature = "alloc")]
pub use offline::{ImmSmoothed, imm_smooth};

#[cfg(feature = "alloc")]
mod offline {
    use alloc::vec::Vec;

    use super::{Entry, entry_of, link};
    use crate::kalman::imm::{Imm, ImmParams};
    use crate::kalman::linear::distrust;
    use crate::kalman::rts::RtsError;
    use crate::{PointFilter, Provenance};

    /// The IMM-smoothed sequence of one point, frame by frame (see [`imm_smooth`]).
    #[derive(Debug, Clone, PartialEq)]
    pub struct ImmSmoothed {
        /// Smoothed positions, `NaN` where [`Provenance::Missing`].
        pub positions: Vec<[f64; 3]>,
        /// One flag per coordinate and frame (as [`super::ImmFixedLag::axis_flags`]).
        pub axis_flags: Vec<[Provenance; 3]>,
        /// One flag per frame: the least trustworthy of its coordinates'.
        pub flags: Vec<Provenance>,
    }

    /// Fixed-interval smoothing of one point's whole sequence: the [`Imm`] filter with `params` forward, then
    /// the RTS backward pass over its combined estimates from the last frame to the first (the
    /// combined-estimate smoother of the [module docs](super), with the whole recording as its window, so
    /// frame `k` of the result equals the output of [`super::ImmFixedLag`] with a lag reaching the end of the
    /// sequence). `xyz[k]` is measured at `t_ns[k]` (`NaN` = missing) with `confidence[k]` (`1` when `None`).
    ///
    /// # Errors
    /// [`RtsError::TimestampNotIncreasing`] if the timestamps do not strictly increase.
    ///
    /// # Panics
    /// If `xyz` or `confidence` does not have one entry per timestamp (a caller bug).
    #[track_caller]
    pub fn imm_smooth<const N: usize, const M: usize>(
        params: &ImmParams<N, M>,
        t_ns: &[i64],
        xyz: &[[f64; 3]],
        confidence: Option<&[f64]>,
    ) -> Result<ImmSmoothed, RtsError> {
        let n = t_ns.len();
        assert!(
            xyz.len() == n && confidence.is_none_or(|c| c.len() == n),
            "imm_smooth: {} points and {:?} confidences for {n} timestamps",
            xyz.len(),
            confidence.map(<[f64]>::len)
        );
        if let Some(k) = t_ns.windows(2).position(|w| w[1] <= w[0]) {
            return Err(RtsError::TimestampNotIncreasing {
                frame: k + 1,
                t_ns: t_ns[k + 1],
                prev_ns: t_ns[k],
            });
        }
        let mut filter = Imm::new(*params);
        let mut entries: Vec<Entry<N, M>> = Vec::with_capacity(n);
        for (k, (&t, &z)) in t_ns.iter().zip(xyz).enumerate() {
            filter.step(t, z, confidence.map_or(1.0, |c| c[k]));
            if let Some(last) = entries.last_mut() {
                link(last, &filter);
            }
            entries.push(entry_of(&filter, t));
        }
        let mut positions = alloc::vec![[f64::NAN; 3]; n];
        let mut axis_flags = alloc::vec![[Provenance::Missing; 3]; n];
        for a in 0..3 {
            let mut next = None;
            for k in (0..n).rev() {
                let e = &entries[k].axes[a];
                let state = e.backward(next.as_ref());
                (positions[k][a], axis_flags[k][a]) = e.output(&state);
                next = Some(state);
            }
        }
        let flags = axis_flags
            .iter()
            .map(|f| {
                f.iter().copied().fold(Provenance::Measured, |worst, f| {
                    if distrust(f) > distrust(worst) { f } else { worst }
                })
            })
            .collect();
        Ok(ImmSmoothed {
            positions,
            axis_flags,
            flags,
        })
    }
}
