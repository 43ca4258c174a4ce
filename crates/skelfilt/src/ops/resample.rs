//! Resampling a recording onto a uniform time grid at a new frame rate, by a cubic spline through each run of
//! measured samples; gaps stay gaps.
//!
//! ```text
//! grid:  t_k = t_0 + round(k 1e9 / rate) ns,  k = 0, 1, ... while t_k <= t_{T-1}
//! each coordinate channel c, each maximal run r of consecutive finite samples (frames a..=b):
//!   S_r = the not-a-knot cubic spline through (t_i, x_i), i = a..=b   (de Boor 1978, ch. IV; a run of 2
//!         samples is the straight line between them)
//!   x'(t_k) = x_i           if t_k = t_i for some frame i (the sample itself, flag kept)
//!           = S_r(t_k)      if t_a < t_k < t_b for a run r (flag Filtered, or the made-up origin of the
//!                           samples either side: Filled, Predicted or Rejected, the earlier one first)
//!           = NaN           otherwise (t_k in a gap, or beside a single isolated sample; flag Missing)
//! confidence (per point): linear between the two frames around t_k.
//! ```
//!
//! There is no anti-alias filter: motion above the new Nyquist frequency (`rate / 2`) folds into the band. Human
//! movement captured at 100 to 250 Hz holds little above 15 Hz, so resampling it to 30 Hz or more is safe; low-pass
//! it first ([`crate::ops::zero_phase`]) when it is not. Resampling a variable-rate recording (explicit
//! timestamps) onto a grid is the same operation.

use crate::Motion;
use crate::motion::{MotionError, frame_ns};
use crate::ops::spline::{CubicSpline, SplineBoundary};
use skelfilt_filters::Provenance;

/// Most coordinates (`frames x points x 3`) a resampled motion may hold: 2^31, 16 GiB of `f64`.
pub const MAX_COORDINATES: usize = 1 << 31;

/// `motion` on the uniform grid of `rate_hz` from its first timestamp to its last (module docs for the method).
///
/// Names, units, bones and the confidence (interpolated) are kept; the result has nominal rate `rate_hz`.
///
/// # Errors
/// [`MotionError::BadRate`] if `rate_hz` is not finite and positive; [`MotionError::TooManyFrames`] if the grid
/// would hold more than [`MAX_COORDINATES`] coordinates.
pub fn resample(motion: &Motion, rate_hz: f64) -> Result<Motion, MotionError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(MotionError::BadRate(rate_hz));
    }
    let src_t = motion.timestamps_ns();
    let width = motion.points() * 3;
    let grid = grid(src_t, rate_hz, width)?;
    let frames = grid.len();
    let mut positions = vec![f64::NAN; frames * width];
    let mut flags = vec![Provenance::Missing; frames * width];
    // Source frame at or before each grid time (grid times never precede t_0), and whether it is that time.
    let at: Vec<(usize, bool)> = grid
        .iter()
        .map(|&t| {
            let i = src_t.partition_point(|&s| s <= t) - 1;
            (i, src_t[i] == t)
        })
        .collect();
    let seconds: Vec<f64> = src_t.iter().map(|&t| seconds_since(t, src_t[0])).collect();
    let src = motion.positions();
    let src_flags = motion.provenance();
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for c in 0..width {
        let mut t = 0;
        while t < motion.frames() {
            if !src[t * width + c].is_finite() {
                t += 1;
                continue;
            }
            let start = t;
            while t < motion.frames() && src[t * width + c].is_finite() {
                t += 1;
            }
            // Run start..t of measured samples of channel c.
            // Knots are strictly increasing timestamps and finite values, so the fit cannot fail; were it to,
            // the run would keep its own samples only (the times between them missing), never garbage.
            let spline = if t - start >= 2 {
                xs.clear();
                ys.clear();
                xs.extend_from_slice(&seconds[start..t]);
                ys.extend((start..t).map(|i| [src[i * width + c]]));
                CubicSpline::fit(&xs, &ys, SplineBoundary::NotAKnot).ok()
            } else {
                None
            };
            let (lo, hi) = (src_t[start], src_t[t - 1]);
            let first = grid.partition_point(|&g| g < lo);
            for k in first..frames {
                let g = grid[k];
                if g > hi {
                    break;
                }
                let (i, exact) = at[k];
                let out = k * width + c;
                if exact {
                    positions[out] = src[i * width + c];
                    flags[out] = src_flags[i * width + c];
                } else if let Some(s) = &spline {
                    positions[out] = s.eval(seconds_since(g, src_t[0]))[0];
                    // i + 1 is in the run: g lies strictly between its first and last samples.
                    flags[out] = interpolated_flag(src_flags[i * width + c], src_flags[(i + 1) * width + c]);
                }
            }
        }
    }
    let mut out = Motion::from_timestamps(
        positions,
        motion.names().to_vec(),
        motion.units(),
        grid,
        Some(rate_hz),
    )?;
    out.set_provenance(flags)?;
    out.set_bones(motion.bones().to_vec())?;
    if let Some(conf) = motion.confidence() {
        let points = motion.points();
        let mut c = vec![f64::NAN; frames * points];
        for (k, &(i, exact)) in at.iter().enumerate() {
            let w = if exact || i + 1 == motion.frames() {
                0.0
            } else {
                (seconds_since(out.timestamps_ns()[k], src_t[0]) - seconds[i]) / (seconds[i + 1] - seconds[i])
            };
            for j in 0..points {
                let a = conf[i * points + j];
                c[k * points + j] = if w == 0.0 {
                    a
                } else {
                    a + w * (conf[(i + 1) * points + j] - a)
                };
            }
        }
        out.set_confidence(Some(c))?;
    }
    Ok(out)
}

/// The flag of a value interpolated between samples flagged `before` and `after`: an interpolated value is
/// filtered, unless a neighbour was itself made up (filled, predicted, rejected), whose origin it keeps.
fn interpolated_flag(before: Provenance, after: Provenance) -> Provenance {
    if before.is_made_up() {
        before
    } else if after.is_made_up() {
        after
    } else {
        Provenance::Filtered
    }
}

/// The grid of `rate_hz` over `[t_0, t_last]` (empty for an empty recording).
fn grid(src_t: &[i64], rate_hz: f64, width: usize) -> Result<Vec<i64>, MotionError> {
    let (Some(&t0), Some(&last)) = (src_t.first(), src_t.last()) else {
        return Ok(Vec::new());
    };
    let span = seconds_since(last, t0);
    #[expect(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "a finite, non-negative frame count, bounded below before use"
    )]
    let frames = ((span * rate_hz).floor() as usize).saturating_add(2);
    if frames.saturating_mul(width.max(1)) > MAX_COORDINATES {
        return Err(MotionError::TooManyFrames {
            rate: rate_hz,
            frames,
        });
    }
    let mut grid = Vec::with_capacity(frames);
    for k in 0..frames {
        let t = t0 + frame_ns(k, rate_hz);
        if t > last {
            break;
        }
        // Rounding never repeats a time at rates up to 1 GHz; keep the grid strictly increasing regardless.
        if grid.last().is_none_or(|&p| t > p) {
            grid.push(t);
        }
    }
    Ok(grid)
}

/// Seconds from `t0` to `t` (nanosecond timestamps).
fn seconds_since(t: i64, t0: i64) -> f64 {
    (t - t0) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Units;

    /// One point moving on `f(t)` on all three axes (offset per axis), sampled at `rate` for `frames` frames.
    fn motion(rate: f64, frames: usize, f: impl Fn(f64) -> f64) -> Motion {
        let mut pos = Vec::new();
        for t in 0..frames {
            let s = t as f64 / rate;
            pos.extend([f(s), f(s) + 1.0, f(s) + 2.0]);
        }
        Motion::from_rate(pos, frames, vec!["p".into()], Units::M, rate).expect("valid")
    }

    #[test]
    fn downsampling_by_an_integer_factor_keeps_every_kth_sample_exactly() {
        let m = motion(250.0, 501, |s| (3.0 * s).sin());
        let r = resample(&m, 50.0).expect("resampled");
        assert_eq!(r.frames(), 101);
        assert_eq!(r.rate(), Some(50.0));
        for k in 0..r.frames() {
            assert_eq!(r.timestamps_ns()[k], m.timestamps_ns()[5 * k]);
            let (got, want): (Vec<u64>, Vec<u64>) = (
                r.frame(k).iter().map(|v| v.to_bits()).collect(),
                m.frame(5 * k).iter().map(|v| v.to_bits()).collect(),
            );
            assert_eq!(got, want, "frame {k}");
        }
        assert!(r.provenance().iter().all(|&p| p == Provenance::Measured));
    }

    #[test]
    fn a_non_integer_ratio_interpolates_a_smooth_signal_to_spline_accuracy() {
        // 120 Hz -> 50 Hz: grid times fall between samples except every 5th (t = k / 10 s).
        let f = |s: f64| 0.4 * (2.0 * std::f64::consts::PI * 1.5 * s).sin() + 0.1 * s;
        let m = motion(120.0, 1201, f);
        let r = resample(&m, 50.0).expect("resampled");
        assert_eq!(r.frames(), 501);
        let mut worst = 0.0_f64;
        for k in 0..r.frames() {
            let s = k as f64 / 50.0;
            for axis in 0..3 {
                worst = worst.max((r.get(k, 0, axis) - (f(s) + axis as f64)).abs());
            }
            let want = if k % 5 == 0 {
                Provenance::Measured
            } else {
                Provenance::Filtered
            };
            assert_eq!(r.provenance()[3 * k], want, "frame {k}");
        }
        // A cubic spline's error is O(h^4 f''''): (1/120)^4 (3 pi)^4 0.4 / 384 ~ 1e-7.
        assert!(worst < 1e-6, "worst error {worst}");
    }

    #[test]
    fn gaps_stay_missing_and_isolated_samples_do_not_spread() {
        let mut m = motion(100.0, 100, |s| s * s);
        // Frames 20..40 missing on the x axis only; frame 60 isolated on y (59 and 61 missing).
        for t in 20..40 {
            m.positions_mut()[t * 3] = f64::NAN;
        }
        m.positions_mut()[59 * 3 + 1] = f64::NAN;
        m.positions_mut()[61 * 3 + 1] = f64::NAN;
        let m =
            Motion::from_rate(m.positions().to_vec(), 100, vec!["p".into()], Units::M, 100.0).expect("valid");
        let r = resample(&m, 30.0).expect("resampled");
        for k in 0..r.frames() {
            let s = r.timestamps_ns()[k] as f64 * 1e-9;
            let x = r.get(k, 0, 0);
            // x is measured up to frame 19 (0.19 s) and again from frame 40 (0.40 s).
            if s > 0.19 && s < 0.40 {
                assert!(x.is_nan(), "x at {s} s should be missing, got {x}");
                assert_eq!(r.provenance()[3 * k], Provenance::Missing);
            } else {
                assert!((x - s * s).abs() < 1e-12, "x at {s} s: {x}");
            }
            let y = r.get(k, 0, 1);
            if s > 0.58 && s < 0.62 {
                // Only t = 0.60 s lands on the isolated sample: a 30 Hz grid has 0.6 s exactly (k = 18).
                if r.timestamps_ns()[k] == 600_000_000 {
                    assert_eq!(y.to_bits(), m.get(60, 0, 1).to_bits());
                } else {
                    assert!(y.is_nan(), "y at {s} s should be missing, got {y}");
                }
            } else {
                assert!((y - s * s - 1.0).abs() < 1e-12, "y at {s} s: {y}");
            }
            assert!((r.get(k, 0, 2) - s * s - 2.0).abs() < 1e-12);
        }
    }

    #[test]
    fn variable_rate_input_lands_on_a_uniform_grid() {
        // Jittered timestamps around 100 Hz; a linear motion is reproduced exactly by the spline.
        let ts: Vec<i64> = (0..200)
            .map(|t| t * 10_000_000 + if t % 3 == 1 { 2_500_000 } else { 0 })
            .collect();
        let pos: Vec<f64> = ts
            .iter()
            .flat_map(|&t| {
                let s = t as f64 * 1e-9;
                [2.0 * s, -s, 0.5]
            })
            .collect();
        let m = Motion::from_timestamps(pos, vec!["p".into()], Units::M, ts, None).expect("valid");
        let r = resample(&m, 100.0).expect("resampled");
        assert_eq!(r.frames(), 200);
        for k in 0..r.frames() {
            let s = k as f64 / 100.0;
            assert_eq!(
                r.timestamps_ns()[k],
                i64::try_from(k).expect("small") * 10_000_000
            );
            assert!((r.get(k, 0, 0) - 2.0 * s).abs() < 1e-12);
            assert!((r.get(k, 0, 1) + s).abs() < 1e-12);
        }
    }

    #[test]
    fn confidence_is_interpolated_and_bones_kept() {
        let pos = vec![0.0; 4 * 2 * 3];
        let mut m = Motion::from_rate(pos, 4, vec!["a".into(), "b".into()], Units::Mm, 10.0).expect("valid");
        m.set_bones(vec![(0, 1)]).expect("valid bone");
        m.set_confidence(Some(vec![0.0, 1.0, 1.0, 1.0, 0.5, 0.0, 1.0, 1.0]))
            .expect("valid");
        let r = resample(&m, 20.0).expect("resampled");
        assert_eq!(r.frames(), 7);
        assert_eq!(r.bones(), &[(0, 1)]);
        assert_eq!(r.units(), Units::Mm);
        let c = r.confidence().expect("kept");
        let want = [
            0.0, 1.0, 0.5, 1.0, 1.0, 1.0, 0.75, 0.5, 0.5, 0.0, 0.75, 0.5, 1.0, 1.0,
        ];
        assert_eq!(c.len(), want.len());
        for (i, (&got, &w)) in c.iter().zip(&want).enumerate() {
            assert!((got - w).abs() < 1e-12, "confidence {i}: {got}, expected {w}");
        }
    }

    #[test]
    fn interpolated_values_keep_a_made_up_origin() {
        use Provenance::{Filled as Fi, Filtered as Ft, Measured as Me, Predicted as Pr};
        // 4 frames at 10 Hz, flags measured / filled / measured / predicted on x: at 20 Hz the values between
        // frames 0-1 and 1-2 are filled, between 2-3 predicted; y stays measured, so filtered between samples.
        let pos = vec![0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 2.0, 2.0, 0.0, 3.0, 3.0, 0.0];
        let mut m = Motion::from_rate(pos, 4, vec!["p".into()], Units::M, 10.0).expect("valid");
        let mut flags = vec![Provenance::Measured; 12];
        flags[3] = Provenance::Filled;
        flags[9] = Provenance::Predicted;
        m.set_provenance(flags).expect("valid");
        let r = resample(&m, 20.0).expect("resampled");
        let x: Vec<Provenance> = (0..r.frames()).map(|k| r.provenance()[3 * k]).collect();
        let y: Vec<Provenance> = (0..r.frames()).map(|k| r.provenance()[3 * k + 1]).collect();
        assert_eq!(x, [Me, Fi, Fi, Fi, Me, Pr, Pr]);
        assert_eq!(y, [Me, Ft, Me, Ft, Me, Ft, Me]);
    }

    #[test]
    fn bad_rates_are_errors() {
        let m = motion(100.0, 10, |s| s);
        for rate in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(resample(&m, rate), Err(MotionError::BadRate(_))),
                "{rate}"
            );
        }
        assert!(matches!(
            resample(&m, 1e15),
            Err(MotionError::TooManyFrames { .. })
        ));
        let empty = Motion::from_rate(Vec::new(), 0, vec!["p".into()], Units::M, 100.0).expect("valid");
        assert_eq!(resample(&empty, 50.0).expect("empty").frames(), 0);
    }
}
