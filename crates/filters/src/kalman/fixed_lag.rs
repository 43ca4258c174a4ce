//! Online fixed-lag RTS smoothing with an allocation-free ring buffer.

use nalgebra::{SMatrix, SVector};

use super::linear::{Kalman, KalmanParams, Outcome};
use super::models::{ObservationModel, PositionObservation, TransitionModel, WienerProcess};
use super::rts::{smoothed_flag, smoother_gain};
use crate::{PointFilter, PointSample, Provenance};

/// One forward step kept in the window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry<const N: usize> {
    t_ns: i64,
    outcome: Outcome,
    flag: Provenance,
    x: [SVector<f64, N>; 3],
    p: [SMatrix<f64, N, N>; 3],
    // Whether the following step predicted from this one; then the backward step is `xs = b + C xs_next` per
    // axis, with the smoother gain `C = P F' P_pred^-1` and `b = x - C F x` fixed once the following step is
    // known.
    linked_next: bool,
    c: [SMatrix<f64, N, N>; 3],
    b: [SVector<f64, N>; 3],
}

impl<const N: usize> Entry<N> {
    const EMPTY: Self = Self {
        t_ns: 0,
        outcome: Outcome::Empty,
        flag: Provenance::Missing,
        x: [SVector::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; 1])); 3],
        p: [SMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; N])); 3],
        linked_next: false,
        c: [SMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; N])); 3],
        b: [SVector::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; 1])); 3],
    };
}

/// A fixed-lag smoother of one 3D point: a [`Kalman`] filter plus the RTS backward pass (see [`super::rts`])
/// over its last `L + 1` steps, producing at step `t` the smoothed estimate of frame `t - L`.
///
/// The output at step `t` equals the offline RTS smoother run over the data up to `t`, evaluated at `t - L`
/// (exactly: the backward recursion from `t` to `t - L` only reads those steps). The output is therefore
/// delayed: its look-ahead is [`FixedLag::LOOK_AHEAD`] `= L` frames, and [`FixedLag::lagged_t_ns`] gives the
/// timestamp of the frame it describes. During the first `L` steps there is no frame `t - L` yet and the output
/// is `NaN` flagged [`Provenance::Missing`]. A stale timestamp returns the previous output.
///
/// Cost per step: one filter step, one smoother gain (an `N x N` Cholesky solve, computed once when the step
/// after it arrives: the gains depend on the forward pass only; one per axis once the axes' covariances
/// differ) and `L` backward mean updates
/// `xs_k = (x_k - C_k F x_k) + C_k xs_(k+1)` of three `N`-vectors. The smoothed covariance is not tracked
/// (use [`super::rts_smooth`] offline). The window lives in a fixed array: nothing is allocated after
/// construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedLag<const N: usize, const L: usize, T = WienerProcess<N>, O = PositionObservation> {
    filter: Kalman<N, T, O>,
    h: SMatrix<f64, 1, N>,
    // Steps t-L .. t-1, oldest at `head`; `len` of them valid.
    ring: [Entry<N>; L],
    head: usize,
    len: usize,
    last: PointSample,
    last_t_ns: Option<i64>,
}

impl<const N: usize, const L: usize, T: TransitionModel<N>, O: ObservationModel<N>> FixedLag<N, L, T, O> {
    /// Look-ahead of the output in frames: `L`.
    pub const LOOK_AHEAD: usize = L;

    /// A smoother with an empty window.
    pub fn new(params: KalmanParams<N, T, O>) -> Self {
        let h = params.observation().observation();
        Self {
            filter: Kalman::new(params),
            h,
            ring: [Entry::EMPTY; L],
            head: 0,
            len: 0,
            last: PointSample::MISSING,
            last_t_ns: None,
        }
    }

    /// Look-ahead of the output in frames: `L`.
    pub const fn look_ahead(&self) -> usize {
        L
    }

    /// The forward filter (its state is the filtered estimate of the newest frame).
    pub const fn filter(&self) -> &Kalman<N, T, O> {
        &self.filter
    }

    /// Timestamp of the frame the last output describes (`None` before the window filled up).
    pub const fn lagged_t_ns(&self) -> Option<i64> {
        self.last_t_ns
    }

    /// `i mod L` for `i < 2 L` (no division, and no `% 0` in the `L = 0` instance).
    const fn wrap(i: usize) -> usize {
        if i >= L { i - L } else { i }
    }

    fn current_entry(&self, t_ns: i64, outcome: Outcome) -> Entry<N> {
        Entry {
            t_ns,
            outcome,
            flag: self.filter.last_output().flag,
            x: *self.filter.states(),
            p: *self.filter.axis_covariances(),
            linked_next: false,
            c: [SMatrix::zeros(); 3],
            b: [SVector::zeros(); 3],
        }
    }

    /// Links the newest window entry to the step the filter just made (predicted from it).
    fn link_newest(&mut self) {
        let f = *self.filter.last_transition();
        let pp = self.filter.last_predicted_covariances();
        let e = &mut self.ring[Self::wrap(self.head + self.len - 1)];
        let mut linked = true;
        for a in 0..3 {
            // Axes updated together share their covariances: one gain serves them all.
            if a > 0 && e.p[a] == e.p[a - 1] && pp[a] == pp[a - 1] {
                e.c[a] = e.c[a - 1];
            } else if let Some(c) = smoother_gain(&e.p[a], &f, &pp[a]) {
                e.c[a] = c;
            } else {
                linked = false;
            }
        }
        if linked {
            for ((b, x), c) in e.b.iter_mut().zip(&e.x).zip(&e.c) {
                *b = x - c * f * x;
            }
            e.linked_next = true;
        }
    }

    /// Backward pass from the newest step `current` to the oldest entry of the window; returns the smoothed
    /// output of the oldest one.
    fn smooth_oldest(&self, current: &Entry<N>) -> PointSample {
        let mut next_measured = current.outcome.measured();
        let mut xs = current.x;
        let mut later_measured = false;
        let mut out = PointSample::MISSING;
        for i in (0..L).rev() {
            let e = &self.ring[Self::wrap(self.head + i)];
            if e.outcome == Outcome::Empty {
                later_measured = false;
                out = PointSample::MISSING;
            } else {
                if e.linked_next {
                    later_measured |= next_measured;
                    for ((xs, b), c) in xs.iter_mut().zip(&e.b).zip(&e.c) {
                        *xs = b + c * *xs;
                    }
                } else {
                    later_measured = false;
                    xs = e.x;
                }
                out = PointSample {
                    xyz: [(self.h * xs[0])[0], (self.h * xs[1])[0], (self.h * xs[2])[0]],
                    flag: smoothed_flag(e.flag, later_measured),
                };
            }
            next_measured = e.outcome.measured();
        }
        out
    }
}

impl<const N: usize, const L: usize, T: TransitionModel<N>, O: ObservationModel<N>> PointFilter
    for FixedLag<N, L, T, O>
{
    fn step(&mut self, t_ns: i64, xyz: [f64; 3], confidence: f64) -> PointSample {
        let outcome = self.filter.advance(t_ns, xyz, confidence);
        if outcome == Outcome::Stale {
            return self.last;
        }
        let current = self.current_entry(t_ns, outcome);
        if L > 0 && self.len > 0 && outcome.linked() {
            self.link_newest();
        }
        if L == 0 {
            self.last = PointSample {
                xyz: current.x.map(|x| (self.h * x)[0]),
                flag: smoothed_flag(current.flag, false),
            };
            if outcome == Outcome::Empty {
                self.last = PointSample::MISSING;
            }
            self.last_t_ns = Some(t_ns);
            return self.last;
        }
        if self.len == L {
            self.last = self.smooth_oldest(&current);
            self.last_t_ns = Some(self.ring[self.head].t_ns);
            self.ring[self.head] = current;
            self.head = Self::wrap(self.head + 1);
        } else {
            self.ring[Self::wrap(self.head + self.len)] = current;
            self.len += 1;
            self.last = PointSample::MISSING;
            self.last_t_ns = None;
        }
        self.last
    }

    fn reset(&mut self) {
        self.filter.reset();
        self.head = 0;
        self.len = 0;
        self.last = PointSample::MISSING;
        self.last_t_ns = None;
    }

    fn stale_timestamps(&self) -> u64 {
        self.filter.stale_timestamps()
    }
}
