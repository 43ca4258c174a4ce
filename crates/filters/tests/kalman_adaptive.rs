//! Online adaptive measurement noise ([`AdaptiveNoise`]): on synthetic constant-velocity tracks with known white
//! measurement noise, the learned standard deviation converges to the true one from a start 10x too small or
//! too large, stays close with 10% outliers behind a gate, and missing samples leave it unchanged.
#![expect(
    clippy::cast_possible_wrap,
    reason = "frame indices and nanosecond timestamps in these tests are small and positive"
)]
#![expect(
    clippy::float_cmp,
    reason = "an estimate left unchanged, clamped to a bound or reset is bit for bit the same value"
)]

use skelfilt_filters::kalman::{AdaptiveNoise, Kalman, KalmanCv, KalmanParams, RobustParams};
use skelfilt_filters::{ParamError, PointFilter};
use skelfilt_testkit::Lcg;

const PERIOD_NS: i64 = 10_000_000; // 100 Hz
const DT: f64 = 0.01;
/// Spectral density of the white acceleration driving the tracks, mm^2 / s^3 (about 1 m/s^2 per sqrt(s)).
const Q: f64 = 1.0e6;

/// A constant-velocity track (white acceleration of density `Q`, exact discretisation) of `frames` frames, mm.
fn cv_track(rng: &mut Lcg, frames: usize) -> Vec<[f64; 3]> {
    // Exact sampling of the integrated white noise over one step: Q(dt) = q [dt^3/3 dt^2/2; dt^2/2 dt].
    let (a, b) = ((Q * DT * DT * DT / 12.0).sqrt(), (Q * DT).sqrt());
    let mut pos = [0.0, 500.0, 1000.0];
    let mut vel = [300.0, -200.0, 100.0];
    (0..frames)
        .map(|_| {
            let out = pos;
            for d in 0..3 {
                let (w1, w2) = (rng.normal(), rng.normal());
                let dv = b * w1;
                pos[d] += vel[d] * DT + 0.5 * dv * DT + a * w2;
                vel[d] += dv;
            }
            out
        })
        .collect()
}

/// The adaptive filter with the true process noise and a wrong initial measurement std.
fn filter(initial_std: f64, robust: Option<RobustParams>) -> KalmanCv {
    let params = KalmanParams::<2>::new(Q, initial_std * initial_std)
        .unwrap()
        .with_adaptive_noise(AdaptiveNoise::default());
    Kalman::new(match robust {
        Some(r) => params.with_robust(r),
        None => params,
    })
}

/// Runs `points` tracks of `frames` frames with noise `sigma` (a fraction `outliers` of the coordinates
/// replaced by gross errors of 20 to 40 sigma) and returns the learned standard deviation of every
/// coordinate, averaged over the last 1000 frames (10 s).
fn learned_stds(
    seed: u64,
    sigma: f64,
    initial_std: f64,
    outliers: f64,
    robust: Option<RobustParams>,
) -> Vec<f64> {
    let mut rng = Lcg(seed);
    let mut stds = Vec::new();
    for _ in 0..8 {
        let track = cv_track(&mut rng, 3000);
        let mut f = filter(initial_std, robust);
        let mut mean = [0.0; 3];
        for (k, p) in track.iter().enumerate() {
            let mut z = [0.0; 3];
            for d in 0..3 {
                z[d] = p[d] + sigma * rng.normal();
                if rng.unit() < outliers {
                    let sign = if rng.unit() < 0.5 { -1.0 } else { 1.0 };
                    z[d] += sign * sigma * (20.0 + 20.0 * rng.unit());
                }
            }
            f.step(k as i64 * PERIOD_NS, z, 1.0);
            if k >= 2000 {
                for (m, v) in mean.iter_mut().zip(f.measurement_variances()) {
                    *m += v.sqrt() / 1000.0;
                }
            }
        }
        stds.extend(mean);
    }
    stds
}

fn assert_close(stds: &[f64], sigma: f64, tolerance: f64, what: &str) {
    let mean = stds.iter().sum::<f64>() / stds.len() as f64;
    let worst = stds.iter().map(|s| (s / sigma - 1.0).abs()).fold(0.0, f64::max);
    println!("{what}: mean {:.4}, worst {worst:.4}", mean / sigma);
    assert!(
        (mean / sigma - 1.0).abs() < tolerance / 3.0,
        "{what}: mean learned std {mean:.3} vs {sigma}"
    );
    for s in stds {
        assert!(
            (s / sigma - 1.0).abs() < tolerance,
            "{what}: learned std {s:.3} vs {sigma} (all: {stds:?})"
        );
    }
}

#[test]
fn learned_noise_converges_from_a_start_ten_times_off() {
    for sigma in [5.0, 50.0] {
        for (seed, start) in [(1, sigma / 10.0), (2, sigma * 10.0)] {
            let stds = learned_stds(seed, sigma, start, 0.0, None);
            assert_close(&stds, sigma, 0.15, &format!("sigma {sigma}, start {start}"));
        }
    }
}

#[test]
fn gated_outliers_do_not_inflate_the_learned_noise() {
    for sigma in [5.0, 50.0] {
        for robust in [
            RobustParams::new(0.9999).unwrap(),
            RobustParams::per_coordinate(0.9999).unwrap(),
        ] {
            let what = format!("sigma {sigma}, per-coordinate {}", robust.is_per_coordinate());
            let stds = learned_stds(3, sigma, sigma / 10.0, 0.1, Some(robust));
            assert_close(&stds, sigma, 0.15, &what);
        }
    }
}

#[test]
fn ungated_outliers_would_inflate_it() {
    // The gate matters: the same outliers without a robust update feed the estimator's own gate only, and a
    // noise estimate kept honest by that gate alone still ends above the true noise.
    let stds = learned_stds(3, 5.0, 5.0, 0.1, None);
    let mean = stds.iter().sum::<f64>() / stds.len() as f64;
    let gated = learned_stds(3, 5.0, 5.0, 0.1, Some(RobustParams::new(0.9999).unwrap()));
    let gated_mean = gated.iter().sum::<f64>() / gated.len() as f64;
    assert!(mean > gated_mean, "ungated {mean} vs gated {gated_mean}");
}

#[test]
fn missing_samples_leave_the_estimate_unchanged() {
    let mut rng = Lcg(4);
    let track = cv_track(&mut rng, 600);
    let mut f = filter(50.0, None);
    let mut before = [0.0; 3];
    for (k, p) in track.iter().enumerate() {
        let t = k as i64 * PERIOD_NS;
        let mut z = p.map(|x| x + 5.0 * rng.normal());
        match k {
            // A whole point missing (NaN), then zero confidence: nothing changes.
            300..305 => {
                f.step(t, [f64::NAN; 3], 1.0);
                assert_eq!(f.measurement_variances(), before, "frame {k}");
                continue;
            }
            305 => {
                f.step(t, z, 0.0);
                assert_eq!(f.measurement_variances(), before, "frame {k}");
                continue;
            }
            // One coordinate missing: its estimate stays, the others learn.
            306..400 => z[1] = f64::NAN,
            _ => {}
        }
        f.step(t, z, 1.0);
        let now = f.measurement_variances();
        if (306..400).contains(&k) {
            assert_eq!(now[1], before[1], "frame {k}");
            assert_ne!(now[0], before[0], "frame {k}");
        }
        before = now;
    }
    // Reset goes back to the configured value.
    f.reset();
    assert_eq!(f.measurement_variances(), [2500.0; 3]);
}

#[test]
fn bounds_hold_and_parameters_are_validated() {
    let mut rng = Lcg(5);
    let track = cv_track(&mut rng, 1000);
    let bounded = AdaptiveNoise::default().with_bounds(400.0, 900.0).unwrap();
    let mut f = Kalman::new(
        KalmanParams::<2>::new(Q, 2500.0)
            .unwrap()
            .with_adaptive_noise(bounded),
    );
    for (k, p) in track.iter().enumerate() {
        f.step(k as i64 * PERIOD_NS, p.map(|x| x + 5.0 * rng.normal()), 1.0);
    }
    // True variance 25: held at the floor; the start 2500 was clamped to the ceiling.
    assert_eq!(f.measurement_variances(), [400.0; 3]);
    assert!(matches!(
        AdaptiveNoise::new(1.0, 20),
        Err(ParamError::OutOfRange {
            name: "forgetting",
            ..
        })
    ));
    assert!(AdaptiveNoise::new(0.3, 20).is_err());
    assert!(AdaptiveNoise::default().with_bounds(4.0, 4.0).is_err());
    assert!(AdaptiveNoise::default().with_bounds(-1.0, 4.0).is_err());
    // Without adaptation the configured variance is reported for all three coordinates.
    let plain = Kalman::new(KalmanParams::<2>::new(Q, 9.0).unwrap());
    assert_eq!(plain.measurement_variances(), [9.0; 3]);
}

#[test]
fn scaled_process_noise_keeps_the_gain_and_learns_the_scale() {
    // Process and measurement noise both off by the same factor (a right bandwidth, a wrong noise level): with
    // the process noise scaled along, the learned noise converges to the true one and the gain is the right
    // filter's all along.
    let sigma = 5.0;
    for k in [0.01, 100.0] {
        let mut rng = Lcg(6);
        let track = cv_track(&mut rng, 3000);
        let noise: Vec<[f64; 3]> = (0..track.len())
            .map(|_| [rng.normal(), rng.normal(), rng.normal()].map(|n| sigma * n))
            .collect();
        let adaptive = AdaptiveNoise::default().with_scaled_process_noise(true);
        let mut scaled = Kalman::new(
            KalmanParams::<2>::new(Q * k, sigma * sigma * k)
                .unwrap()
                .with_adaptive_noise(adaptive),
        );
        let mut right = Kalman::new(KalmanParams::<2>::new(Q, sigma * sigma).unwrap());
        let mut worst = 0.0_f64;
        for (i, (p, n)) in track.iter().zip(&noise).enumerate() {
            let z = [p[0] + n[0], p[1] + n[1], p[2] + n[2]];
            let a = scaled.step(i as i64 * PERIOD_NS, z, 1.0);
            let b = right.step(i as i64 * PERIOD_NS, z, 1.0);
            if i >= 500 {
                for d in 0..3 {
                    worst = worst.max((a.xyz[d] - b.xyz[d]).abs());
                }
            }
        }
        let stds = scaled.measurement_variances().map(f64::sqrt);
        for s in stds {
            assert!(
                (s / sigma - 1.0).abs() < 0.15,
                "k {k}: learned {stds:?} vs {sigma}"
            );
        }
        // Same gain (up to the fluctuation of the learned scale): the outputs agree to a tenth of the noise.
        assert!(worst < 0.1 * sigma, "k {k}: outputs differ by up to {worst} mm");
    }
}
