//! Offline tuning of the process noise `q` (and optionally the measurement variance `r`) of the Wiener-model
//! filters by maximising the innovation log-likelihood of a recording. It needs no heap (the recording is a
//! slice the caller holds), so it is available without the `alloc` feature.
//!
//! For a linear-Gaussian model the innovations are independent with `nu_a ~ N(0, S)` (Schweppe 1965,
//! "Evaluation of likelihood functions for Gaussian signals"; Harvey 1989, *Forecasting, Structural Time Series
//! Models and the Kalman Filter*, section 3.4), so over every point and every predicted-and-measured frame
//!
//! ```text
//! ln L(q, r) = -1/2 sum_(frames, points) sum_(measured a) ( ln(2 pi S_a) + nu_a^2 / S_a )
//! ```
//!
//! (`S_a` is the same for the three coordinates while they are measured together.)
//!
//! `ln L` is maximised over `ln q` by golden-section search (Kiefer 1953) on `[ln q_min, ln q_max]`; with
//! [`TuneOptions::with_measurement_noise`] the search alternates between `ln q` and `ln r` (coordinate ascent)
//! until neither moves by more than the tolerance. The robust update is off while tuning (a gate would make
//! `ln L` discontinuous); the gap policy is kept.

use core::fmt;

use super::linear::{Kalman, KalmanParams, Outcome};
use crate::ParamError;

/// Search ranges and tolerance of [`tune`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuneOptions {
    q_range: (f64, f64),
    r_range: Option<(f64, f64)>,
    tolerance: f64,
    max_rounds: u32,
}

impl TuneOptions {
    /// Searches `q` in `[q_min, q_max]` to a relative tolerance of 1e-3 (the bracket in `ln q` is narrowed to
    /// below `1e-3`), keeping `r`.
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] for a bound that is not finite and positive, [`ParamError::OutOfRange`] if
    /// `q_max <= q_min`.
    pub fn new(q_min: f64, q_max: f64) -> Result<Self, ParamError> {
        let range = check_range("q_max", q_min, q_max)?;
        Ok(Self {
            q_range: range,
            r_range: None,
            tolerance: 1e-3,
            max_rounds: 8,
        })
    }

    /// Also fits `r` in `[r_min, r_max]` (alternating with `q`, at most 8 rounds).
    ///
    /// # Errors
    /// As [`TuneOptions::new`], for the `r` bounds.
    pub fn with_measurement_noise(self, r_min: f64, r_max: f64) -> Result<Self, ParamError> {
        Ok(Self {
            r_range: Some(check_range("r_max", r_min, r_max)?),
            ..self
        })
    }

    /// Sets the tolerance on `ln q` and `ln r`.
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] unless `1e-9 <= tolerance <= 1`.
    pub fn with_tolerance(self, tolerance: f64) -> Result<Self, ParamError> {
        Ok(Self {
            tolerance: ParamError::check_range("tolerance", tolerance, 1e-9, 1.0)?,
            ..self
        })
    }
}

fn check_range(name: &'static str, lo: f64, hi: f64) -> Result<(f64, f64), ParamError> {
    ParamError::check_positive(name, lo)?;
    ParamError::check_positive(name, hi)?;
    if hi <= lo {
        return Err(ParamError::OutOfRange {
            name,
            value: hi,
            min: lo,
            max: f64::INFINITY,
        });
    }
    Ok((lo, hi))
}

/// A data problem found by [`tune`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TuneError {
    /// The recording has too few predicted-and-measured frames to estimate anything.
    TooFewMeasurements {
        /// Innovations available (frames x points).
        got: usize,
        /// The minimum.
        need: usize,
    },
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

impl fmt::Display for TuneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::TooFewMeasurements { got, need } => write!(
                f,
                "Kalman tuning: {got} innovations (predicted-and-measured point frames), need at least {need}"
            ),
            Self::TimestampNotIncreasing { frame, t_ns, prev_ns } => write!(
                f,
                "Kalman tuning: timestamp of frame {frame} ({t_ns} ns) does not follow frame {} ({prev_ns} ns)",
                frame - 1
            ),
        }
    }
}

impl core::error::Error for TuneError {}

/// Result of [`tune`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuned<const N: usize> {
    /// The input parameters with the fitted `q` (and `r`).
    pub params: KalmanParams<N>,
    /// `ln L` at the optimum.
    pub log_likelihood: f64,
    /// Innovations used (predicted-and-measured point frames).
    pub innovations: usize,
    /// Likelihood evaluations (each a full filter pass).
    pub evaluations: u32,
    /// The fitted `q` lies at an end of its range (widen the range).
    pub q_at_bound: bool,
    /// The fitted `r` lies at an end of its range.
    pub r_at_bound: bool,
}

/// The innovation log-likelihood `ln L` (module docs) of `params` (robust update ignored) over a recording of
/// `points` points: `frames[(k * points + j) * 3 + axis]` measured at `t_ns[k]`, `NaN` = missing. Returns
/// `ln L` and the number of innovations.
///
/// # Panics
/// If `frames` is not `t_ns.len() x points x 3` long (a caller bug).
#[track_caller]
pub fn innovation_log_likelihood<const N: usize>(
    params: &KalmanParams<N>,
    t_ns: &[i64],
    frames: &[f64],
    points: usize,
) -> (f64, usize) {
    assert!(
        frames.len() == t_ns.len() * points * 3,
        "innovation_log_likelihood: {} values for {} frames x {points} points x 3",
        frames.len(),
        t_ns.len()
    );
    let params = params.without_robust();
    let ln_2pi = libm::log(2.0 * core::f64::consts::PI);
    let mut ll = 0.0;
    let mut count = 0;
    for j in 0..points {
        let mut kf = Kalman::new(params);
        for (k, &t) in t_ns.iter().enumerate() {
            let i = (k * points + j) * 3;
            let z = [frames[i], frames[i + 1], frames[i + 2]];
            if kf.advance(t, z, 1.0) == Outcome::Updated {
                let (s, seen, d2) = kf.last_innovation();
                let mut terms = d2;
                for (s, seen) in s.iter().zip(seen) {
                    if seen {
                        terms += ln_2pi + libm::log(*s);
                    }
                }
                ll -= 0.5 * terms;
                count += 1;
            }
        }
    }
    (ll, count)
}

/// Golden-section maximisation of `g` on `[a, b]` to bracket width `tol`; returns the arg max and its value.
fn golden_max(mut g: impl FnMut(f64) -> f64, mut a: f64, mut b: f64, tol: f64) -> (f64, f64, u32) {
    const INV_PHI: f64 = 0.618_033_988_749_894_8;
    let mut c = b - INV_PHI * (b - a);
    let mut d = a + INV_PHI * (b - a);
    let mut gc = g(c);
    let mut gd = g(d);
    let mut evals = 2;
    while b - a > tol {
        if gc >= gd {
            b = d;
            d = c;
            gd = gc;
            c = b - INV_PHI * (b - a);
            gc = g(c);
        } else {
            a = c;
            c = d;
            gc = gd;
            d = a + INV_PHI * (b - a);
            gd = g(d);
        }
        evals += 1;
    }
    if gc >= gd { (c, gc, evals) } else { (d, gd, evals) }
}

/// Fits `q` (and, with [`TuneOptions::with_measurement_noise`], `r`) to a recording by maximising the
/// innovation log-likelihood (see the module docs). The recording layout is that of
/// [`innovation_log_likelihood`]. Every other parameter of `params` is kept.
///
/// # Errors
/// [`TuneError::TimestampNotIncreasing`] for timestamps that do not strictly increase,
/// [`TuneError::TooFewMeasurements`] when fewer than 10 innovations are available.
///
/// # Panics
/// If `frames` is not `t_ns.len() x points x 3` long (a caller bug).
#[track_caller]
pub fn tune<const N: usize>(
    params: &KalmanParams<N>,
    t_ns: &[i64],
    frames: &[f64],
    points: usize,
    options: &TuneOptions,
) -> Result<Tuned<N>, TuneError> {
    const NEED: usize = 10;
    if let Some(k) = t_ns.windows(2).position(|w| w[1] <= w[0]) {
        return Err(TuneError::TimestampNotIncreasing {
            frame: k + 1,
            t_ns: t_ns[k + 1],
            prev_ns: t_ns[k],
        });
    }
    let (_, innovations) = innovation_log_likelihood(params, t_ns, frames, points);
    if innovations < NEED {
        return Err(TuneError::TooFewMeasurements {
            got: innovations,
            need: NEED,
        });
    }
    let eval = |q: f64, r: f64| {
        // `q` and `r` come from the validated, positive ranges.
        params.with_noise(q, r).map_or(f64::NEG_INFINITY, |p| {
            let ll = innovation_log_likelihood(&p, t_ns, frames, points).0;
            if ll.is_nan() { f64::NEG_INFINITY } else { ll }
        })
    };
    let (lq0, lq1) = (libm::log(options.q_range.0), libm::log(options.q_range.1));
    let mut q = params.q();
    let mut r = params.r();
    let mut ll = f64::NEG_INFINITY;
    let mut evaluations = 0;
    let rounds = if options.r_range.is_some() {
        options.max_rounds
    } else {
        1
    };
    for _ in 0..rounds {
        let (lq, l, e) = golden_max(|lq| eval(libm::exp(lq), r), lq0, lq1, options.tolerance);
        evaluations += e;
        let moved_q = libm::fabs(lq - libm::log(q)) > options.tolerance;
        q = libm::exp(lq);
        ll = l;
        let Some((r0, r1)) = options.r_range else {
            break;
        };
        let (lr, l, e) = golden_max(
            |lr| eval(q, libm::exp(lr)),
            libm::log(r0),
            libm::log(r1),
            options.tolerance,
        );
        evaluations += e;
        let moved_r = libm::fabs(lr - libm::log(r)) > options.tolerance;
        r = libm::exp(lr);
        ll = l;
        if !moved_q && !moved_r {
            break;
        }
    }
    let near = |v: f64, (lo, hi): (f64, f64)| {
        let lv = libm::log(v);
        lv - libm::log(lo) < 2.0 * options.tolerance || libm::log(hi) - lv < 2.0 * options.tolerance
    };
    let fitted = params
        .with_noise(q, r)
        .expect("q and r lie in validated, positive ranges");
    Ok(Tuned {
        params: fitted,
        log_likelihood: ll,
        innovations,
        evaluations,
        q_at_bound: near(q, options.q_range),
        r_at_bound: options.r_range.is_some_and(|range| near(r, range)),
    })
}
