//! Robust measurement update: chi-square innovation gate, Huber down-weighting, and the lock-out guard.
//!
//! All three axes of a point share one innovation variance `S` (see [`super::Kalman`]), so the point's squared
//! Mahalanobis distance is
//!
//! ```text
//! d^2 = (nu_x^2 + nu_y^2 + nu_z^2) / S,      S = H P H' + R / confidence
//! ```
//!
//! which is chi-square with 3 degrees of freedom when the model holds (Bar-Shalom, Li & Kirubarajan 2001,
//! section 5.4.2). The gate rejects the whole point when `d^2 > chi2_3(p)`; the state is then predicted only and
//! the output flagged [`crate::Provenance::Rejected`].
//!
//! Points that pass the gate get a Huber update (Huber 1964, "Robust estimation of a location parameter"; applied
//! to the Kalman measurement update as a one-step reweighting, Karlgaard & Schaub 2007, "Huber-based divided
//! difference filtering"): with the Huber weight `w(d) = min(1, k / d)` the measurement variance is inflated,
//!
//! ```text
//! R_eff = R / confidence                 if d <= k
//! R_eff = R / confidence * d / k         if d >  k
//! ```
//!
//! so an innovation beyond `k` standard deviations moves the state as if it were `k` deviations away (bounded
//! influence), while inliers get the optimal Kalman update.
//!
//! **Lock-out guard.** A gate alone never recovers from a true jump (a marker swap, a tracking re-acquisition):
//! every later sample is far from the stale prediction and rejected forever. A true jump shows as a
//! *persistent* offset: consecutive rejected innovations agree with each other, while random outliers do not.
//! So a run of rejections counts only while each rejected innovation lies within the gate of the previous one,
//!
//! ```text
//! |nu_k - nu_(k-1)|^2 / (S_k + S_(k-1)) <= chi2_3(p)
//! ```
//!
//! (otherwise the run restarts at 1); after `max_rejections` such consistent rejections, the next consistent
//! gate failure re-initialises the filter at that measurement (flag [`crate::Provenance::Measured`]), exactly as
//! after a long gap. Random outliers therefore never re-initialise the filter onto an outlier.
//!
//! **Per-coordinate mode** ([`RobustParams::per_coordinate`]). When errors strike single coordinates (the
//! survey's high-error jitter replaces each coordinate's error independently with probability 0.1), rejecting
//! the whole point throws away the good coordinates. A point that fails the gate above is then blamed on the
//! coordinates whose own test fails, chi-square with 1 degree of freedom (each axis has its own covariance
//! block `P_a`):
//!
//! ```text
//! d^2 > chi2_m(p)  and  d_a^2 = nu_a^2 / S_a > chi2_1(p),   S_a = H P_a H' + R / confidence  =>  reject axis a
//! ```
//!
//! (`m` is the number of measured coordinates). The kept coordinates update with the measurement matrix
//! restricted to them (the axes are decoupled, so this is the exact update given the kept rows), each with
//! the Huber weight of its own distance, `R_eff,a = R / confidence * max(1, d_a / k)`, `k = sqrt(chi2_1(0.95))
//! = 1.96` (a point that passes the gate gets these per-coordinate weights too). A point that fails the gate with no coordinate to blame is rejected
//! whole. Testing coordinates only once the point fails keeps the filter on fast motion, where a 1-dof gate
//! alone rejects the lagging coordinate again and again. The lock-out guard runs per axis on the 1-D
//! innovations (`|nu_k - nu_(k-1)|^2 / (S_k + S_(k-1)) <= chi2_1(p)`) and re-initialises the point as above.

use crate::ParamError;

/// Configuration of the robust update. Built once (validated), then copied into each filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustParams {
    gate_probability: Option<f64>,
    // chi2_m(p) for m = 1, 2, 3 measured coordinates (`+inf` without a gate).
    gate_thresholds: [f64; 3],
    huber_threshold: Option<f64>,
    max_rejections: u32,
    per_coordinate: bool,
}

impl RobustParams {
    /// Default gate probability: a point is rejected when its innovation is less likely than 1 in 10 000.
    pub const DEFAULT_GATE_PROBABILITY: f64 = 0.9999;
    /// Default number of consecutive rejections tolerated before re-initialising.
    pub const DEFAULT_MAX_REJECTIONS: u32 = 5;

    /// A chi-square gate at probability `gate_probability` (3 degrees of freedom, one point), a Huber update with
    /// threshold `sqrt(chi2_3(0.95)) = 2.7955` Mahalanobis units, and the default lock-out guard (5 rejections).
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] if `gate_probability` is not in `[0.5, 1 - 1e-12]`.
    pub fn new(gate_probability: f64) -> Result<Self, ParamError> {
        let p = ParamError::check_range("gate_probability", gate_probability, 0.5, 1.0 - 1e-12)?;
        Ok(Self {
            gate_probability: Some(p),
            gate_thresholds: [chi2_quantile(1, p), chi2_quantile(2, p), chi2_quantile(3, p)],
            huber_threshold: Some(libm::sqrt(chi2_quantile(3, 0.95))),
            max_rejections: Self::DEFAULT_MAX_REJECTIONS,
            per_coordinate: false,
        })
    }

    /// A per-coordinate robust update (see the module docs): a point that fails the chi-square gate at
    /// `gate_probability` is blamed on the coordinates that fail their own gate, `chi2_1(gate_probability)`;
    /// only those are rejected and the others update, each with the Huber weight of its own distance at the
    /// threshold `sqrt(chi2_1(0.95)) = 1.96`. Lock-out guard as [`RobustParams::new`], counted per coordinate. Suited to errors that strike one coordinate at a time (the survey's
    /// high-error jitter).
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] if `gate_probability` is not in `[0.5, 1 - 1e-12]`.
    pub fn per_coordinate(gate_probability: f64) -> Result<Self, ParamError> {
        Ok(Self {
            huber_threshold: Some(libm::sqrt(chi2_quantile(1, 0.95))),
            per_coordinate: true,
            ..Self::new(gate_probability)?
        })
    }

    /// A Huber update with threshold `k` (Mahalanobis units of the 3D innovation) and no gate.
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if `k` is not finite and positive.
    pub fn huber_only(k: f64) -> Result<Self, ParamError> {
        Ok(Self {
            gate_probability: None,
            gate_thresholds: [f64::INFINITY; 3],
            huber_threshold: Some(ParamError::check_positive("huber_threshold", k)?),
            max_rejections: Self::DEFAULT_MAX_REJECTIONS,
            per_coordinate: false,
        })
    }

    /// Replaces the Huber threshold `k` (Mahalanobis units).
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] if `k` is not finite and positive.
    pub fn with_huber(self, k: f64) -> Result<Self, ParamError> {
        Ok(Self {
            huber_threshold: Some(ParamError::check_positive("huber_threshold", k)?),
            ..self
        })
    }

    /// Turns the Huber down-weighting off (gate only).
    #[must_use]
    pub const fn without_huber(self) -> Self {
        Self {
            huber_threshold: None,
            ..self
        }
    }

    /// Sets how many consecutive, mutually consistent points may be rejected before the filter re-initialises
    /// at the next consistent one that fails the gate (see the module docs).
    #[must_use]
    pub const fn with_max_rejections(self, max_rejections: u32) -> Self {
        Self {
            max_rejections,
            ..self
        }
    }

    /// The gate probability, if a gate is used.
    pub const fn gate_probability(&self) -> Option<f64> {
        self.gate_probability
    }

    /// The gate threshold on `d^2` of a whole point (`chi2_3(p)`), `+inf` without a gate.
    pub const fn gate_threshold(&self) -> f64 {
        self.gate_thresholds[2]
    }

    /// The gate threshold on `d^2` of `m` measured coordinates (`chi2_m(p)`, `m` in 1..=3), `+inf` without a
    /// gate.
    ///
    /// # Panics
    /// If `m` is not 1, 2 or 3 (a caller bug).
    #[track_caller]
    pub const fn gate_threshold_dof(&self, m: usize) -> f64 {
        self.gate_thresholds[m - 1]
    }

    /// Whether each coordinate is gated and down-weighted on its own ([`RobustParams::per_coordinate`]).
    pub const fn is_per_coordinate(&self) -> bool {
        self.per_coordinate
    }

    /// The Huber threshold `k`, if Huber down-weighting is used.
    pub const fn huber_threshold(&self) -> Option<f64> {
        self.huber_threshold
    }

    /// Consecutive rejections tolerated before re-initialising.
    pub const fn max_rejections(&self) -> u32 {
        self.max_rejections
    }
}

/// Upper tail of the chi-square distribution with `dof` degrees of freedom, `Q(x) = P(X > x)`, and its density.
///
/// ```text
/// Q_1(x) = erfc(sqrt(x/2)),   Q_2(x) = exp(-x/2)
/// Q_(k+2)(x) = Q_k(x) + (x/2)^(k/2) exp(-x/2) / Gamma(k/2 + 1)
/// ```
/// (Abramowitz & Stegun 1964, 26.4.4 and 26.4.5).
fn chi2_upper_tail(dof: u32, x: f64) -> (f64, f64) {
    let h = 0.5 * x;
    let e = libm::exp(-h);
    let (mut q, mut term, mut k) = if dof % 2 == 1 {
        // term_1 = (x/2)^(1/2) e^(-x/2) / Gamma(3/2)
        (
            libm::erfc(libm::sqrt(h)),
            libm::sqrt(h) * e * 2.0 / libm::sqrt(core::f64::consts::PI),
            1u32,
        )
    } else {
        // term_2 = (x/2) e^(-x/2) / Gamma(2)
        (e, h * e, 2u32)
    };
    while k < dof {
        q += term;
        k += 2;
        term *= h / (f64::from(k) * 0.5);
    }
    let a = f64::from(dof) * 0.5;
    let density = libm::exp((a - 1.0) * libm::log(x) - h - a * core::f64::consts::LN_2 - libm::lgamma(a));
    (q, density)
}

/// The `p`-quantile of the chi-square distribution with `dof` degrees of freedom, to about 1e-12 relative.
///
/// No `std`: a Wilson-Hilferty start (Wilson & Hilferty 1931, with the normal quantile of Abramowitz & Stegun
/// 26.2.23) refined by Newton's method on `ln Q(x) = ln(1 - p)` with the exact tail above:
///
/// ```text
/// x0      = dof (1 - 2/(9 dof) + z_p sqrt(2/(9 dof)))^3
/// x_(n+1) = x_n + (ln Q(x_n) - ln(1 - p)) Q(x_n) / f(x_n)
/// ```
///
/// # Panics
/// If `dof == 0` or `p` is not in `(0, 1)` (caller bugs; [`RobustParams`] validates its input).
#[track_caller]
pub fn chi2_quantile(dof: u32, p: f64) -> f64 {
    assert!(dof > 0, "chi2_quantile: dof must be positive");
    assert!(p > 0.0 && p < 1.0, "chi2_quantile: p = {p} is not in (0, 1)");
    let alpha = 1.0 - p;
    // Normal quantile z_p, A&S 26.2.23 (|error| < 4.5e-4): good enough for a starting point.
    let tail = alpha.min(p);
    let t = libm::sqrt(-2.0 * libm::log(tail));
    let z_tail = t
        - (2.515_517 + 0.802_853 * t + 0.010_328 * t * t)
            / (1.0 + 1.432_788 * t + 0.189_269 * t * t + 0.001_308 * t * t * t);
    let z = if alpha < 0.5 { z_tail } else { -z_tail };
    let k = f64::from(dof);
    let c = 2.0 / (9.0 * k);
    let base = 1.0 - c + z * libm::sqrt(c);
    let mut x = if base > 0.0 {
        k * base * base * base
    } else {
        0.5 * k
    };
    let target = libm::log(alpha);
    for _ in 0..100 {
        let (q, f) = chi2_upper_tail(dof, x);
        if !(q > 0.0 && f > 0.0) {
            break;
        }
        let step = (libm::log(q) - target) * q / f;
        let next = if x + step > 0.0 { x + step } else { 0.5 * x };
        let done = libm::fabs(next - x) <= 1e-14 * x;
        x = next;
        if done {
            break;
        }
    }
    x
}

/// The per-coordinate lock-out guard (see the module docs): the run of consistent rejections of one coordinate
/// and its last rejected innovation with that innovation's variance. Shared by [`super::Kalman`]'s
/// per-coordinate mode and [`super::Imm`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct AxisLockOut {
    run: u32,
    last: (f64, f64),
}

impl AxisLockOut {
    /// Whether rejecting innovation `nu` (variance `s`) continues the run: a run is under way and `nu` agrees
    /// with the last rejected innovation, `|nu - nu_last|^2 / (s + s_last) <= gate`.
    pub(crate) fn continues(&self, nu: f64, s: f64, gate: f64) -> bool {
        let dn = nu - self.last.0;
        self.run > 0 && dn * dn / (s + self.last.1) <= gate
    }

    /// Consistent rejections so far.
    pub(crate) const fn run(&self) -> u32 {
        self.run
    }

    /// Records the rejection of `nu` (variance `s`): the run grows when it `continues`, else restarts at 1.
    pub(crate) fn record(&mut self, nu: f64, s: f64, continues: bool) {
        self.run = if continues { self.run.saturating_add(1) } else { 1 };
        self.last = (nu, s);
    }

    /// Ends the run (an accepted measurement or a re-initialisation).
    pub(crate) fn clear(&mut self) {
        self.run = 0;
    }
}
