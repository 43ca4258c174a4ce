//! Per-coordinate behaviour of the linear Kalman filter: partial measurements (one coordinate missing),
//! pass-through output, and the per-coordinate robust gate, plus the smoothers over partly missing points.
#![expect(
    clippy::cast_possible_wrap,
    clippy::cast_precision_loss,
    reason = "frame indices and nanosecond timestamps in these tests are small and positive"
)]
#![expect(
    clippy::needless_range_loop,
    reason = "axis loops index the output, the truth and the measurement together"
)]
#![expect(
    clippy::float_cmp,
    reason = "decoupled axes and pass-through are exact: the tests compare bit for bit"
)]

use skelfilt_filters::kalman::{FixedLag, KalmanCv, KalmanCvParams, RobustParams, rts_smooth};
use skelfilt_filters::{PointFilter, Provenance};
use skelfilt_testkit::Lcg;

const PERIOD_NS: i64 = 10_000_000; // 100 Hz

/// A smooth 3D trajectory in mm at frame `k` (100 Hz).
fn truth(k: usize) -> [f64; 3] {
    let t = k as f64 * 0.01;
    [
        300.0 * (1.3 * t).sin(),
        200.0 * (0.7 * t).cos() + 50.0 * t,
        1000.0 + 80.0 * (2.1 * t).sin(),
    ]
}

/// Measurement noise 10 mm, 4 Hz bandwidth.
fn params() -> KalmanCvParams {
    KalmanCvParams::from_noise(10.0, 4.0, 100.0).unwrap()
}

/// The truth plus uniform noise of half-width `jitter` mm.
fn noisy(rng: &mut Lcg, k: usize, jitter: f64) -> [f64; 3] {
    let t = truth(k);
    [
        t[0] + jitter * rng.symmetric(),
        t[1] + jitter * rng.symmetric(),
        t[2] + jitter * rng.symmetric(),
    ]
}

#[test]
fn a_partly_missing_point_updates_the_measured_coordinates_only() {
    let mut partial = KalmanCv::new(params());
    let mut whole = KalmanCv::new(params().with_partial_measurements(false));
    let mut full = KalmanCv::new(params());
    let mut rng = Lcg(3);
    for k in 0..60 {
        let z = noisy(&mut rng, k, 17.0);
        let t = k as i64 * PERIOD_NS;
        for f in [&mut partial, &mut whole, &mut full] {
            f.step(t, z, 1.0);
        }
    }
    let z = noisy(&mut rng, 60, 17.0);
    let t = 60 * PERIOD_NS;
    let holed = [f64::NAN, z[1], z[2]];
    let p = partial.step(t, holed, 1.0);
    let w = whole.step(t, holed, 1.0);
    let f = full.step(t, z, 1.0);
    assert_eq!(
        partial.axis_flags(),
        [Provenance::Predicted, Provenance::Filtered, Provenance::Filtered]
    );
    assert_eq!(
        p.flag,
        Provenance::Predicted,
        "the point's flag is its least trustworthy axis"
    );
    assert_eq!(w.flag, Provenance::Predicted);
    assert_eq!(whole.axis_flags(), [Provenance::Predicted; 3]);
    // x: only predicted, exactly as when the whole point is missing; y and z: exactly the full update.
    assert_eq!(p.xyz[0], w.xyz[0]);
    assert_eq!(partial.state(0), whole.state(0));
    assert_eq!((p.xyz[1], p.xyz[2]), (f.xyz[1], f.xyz[2]));
    assert_ne!(p.xyz[1], w.xyz[1], "the measured coordinates were used");
    let cov = partial.axis_covariances();
    assert_eq!(cov[1], cov[2]);
    assert!(
        cov[0][(0, 0)] > cov[1][(0, 0)],
        "the unmeasured axis is less certain"
    );
    // Next frame complete again: every axis updates, each with its own covariance.
    let z = noisy(&mut rng, 61, 17.0);
    let out = partial.step(61 * PERIOD_NS, z, 1.0);
    assert_eq!(partial.axis_flags(), [Provenance::Filtered; 3]);
    assert_eq!(out.flag, Provenance::Filtered);
    let cov = partial.axis_covariances();
    assert!(cov[0][(0, 0)] > cov[1][(0, 0)]);
}

#[test]
fn partial_measurements_lower_the_error_with_scattered_missing_coordinates() {
    // 10% of coordinates missing at random (the survey's MK): the per-point filter loses 27% of the points, the
    // per-coordinate one 10% of the coordinates.
    let mut rng = Lcg(11);
    let mut partial = KalmanCv::new(params());
    let mut whole = KalmanCv::new(params().with_partial_measurements(false));
    let (mut e_partial, mut e_whole) = (0.0, 0.0);
    for k in 0..3000 {
        let mut z = noisy(&mut rng, k, 17.0);
        for v in &mut z {
            if k > 0 && rng.symmetric() < -0.8 {
                *v = f64::NAN;
            }
        }
        let t = truth(k);
        let t_ns = k as i64 * PERIOD_NS;
        let a = partial.step(t_ns, z, 1.0);
        let b = whole.step(t_ns, z, 1.0);
        if k >= 100 {
            for i in 0..3 {
                e_partial += (a.xyz[i] - t[i]).powi(2);
                e_whole += (b.xyz[i] - t[i]).powi(2);
            }
        }
    }
    assert!(
        e_partial < 0.9 * e_whole,
        "per-coordinate {e_partial} vs per-point {e_whole}"
    );
}

#[test]
fn pass_through_keeps_measured_coordinates_bit_exact() {
    let mut kf = KalmanCv::new(params().with_pass_through(true));
    let mut plain = KalmanCv::new(params());
    let mut rng = Lcg(5);
    for k in 0..200 {
        let mut z = noisy(&mut rng, k, 17.0);
        if k % 7 == 3 {
            z[k % 3] = f64::NAN;
        }
        let t_ns = k as i64 * PERIOD_NS;
        let out = kf.step(t_ns, z, 1.0);
        let reference = plain.step(t_ns, z, 1.0);
        let flags = kf.axis_flags();
        for a in 0..3 {
            if z[a].is_nan() {
                assert_eq!(flags[a], Provenance::Predicted, "frame {k} axis {a}");
                // The state is that of the plain filter: pass-through changes the output only.
                assert_eq!(out.xyz[a], reference.xyz[a], "frame {k} axis {a}");
            } else {
                assert_eq!(flags[a], Provenance::Measured, "frame {k} axis {a}");
                assert_eq!(out.xyz[a].to_bits(), z[a].to_bits(), "frame {k} axis {a}");
            }
        }
        assert_eq!(kf.states(), plain.states());
    }
}

#[test]
fn the_per_coordinate_gate_rejects_one_axis_and_keeps_the_others() {
    let robust_axis = RobustParams::per_coordinate(0.999).unwrap();
    let robust_point = RobustParams::new(0.999).unwrap();
    let mut axis = KalmanCv::new(params().with_robust(robust_axis));
    let mut reference = KalmanCv::new(params().with_robust(robust_axis));
    let mut point = KalmanCv::new(params().with_robust(robust_point));
    let mut rng = Lcg(9);
    for k in 0..80 {
        let z = noisy(&mut rng, k, 17.0);
        let t_ns = k as i64 * PERIOD_NS;
        for f in [&mut axis, &mut reference, &mut point] {
            f.step(t_ns, z, 1.0);
        }
    }
    let clean = noisy(&mut rng, 80, 17.0);
    let mut spiked = clean;
    spiked[1] += 500.0;
    let t_ns = 80 * PERIOD_NS;
    let predicted_y = axis.state(1)[0] + axis.state(1)[1] * 0.01;
    let a = axis.step(t_ns, spiked, 1.0);
    // The reference sees y missing: the kept coordinates must update exactly as a partial measurement.
    let r = reference.step(t_ns, [clean[0], f64::NAN, clean[2]], 1.0);
    let p = point.step(t_ns, spiked, 1.0);
    assert_eq!(
        axis.axis_flags(),
        [Provenance::Filtered, Provenance::Rejected, Provenance::Filtered]
    );
    assert_eq!(a.flag, Provenance::Rejected);
    assert!((a.xyz[1] - predicted_y).abs() < 1e-9, "y is the prediction");
    assert_eq!(a.xyz, r.xyz, "x and z update as if y were missing");
    assert_eq!(axis.states(), reference.states());
    // The whole-point gate throws away the two good coordinates.
    assert_eq!(point.axis_flags(), [Provenance::Rejected; 3]);
    assert_eq!(p.flag, Provenance::Rejected);
}

/// Jitter plus outliers on single coordinates (10% of them, up to +-500 mm): the high-error jitter protocol.
fn hej_error(robust: RobustParams, seed: u64) -> f64 {
    let mut kf = KalmanCv::new(params().with_robust(robust));
    let mut rng = Lcg(seed);
    let mut err = 0.0;
    for k in 0..4000 {
        let mut z = noisy(&mut rng, k, 17.0);
        for v in &mut z {
            let u = rng.symmetric();
            let e = 500.0 * rng.symmetric();
            if k > 0 && u > 0.8 {
                *v += e;
            }
        }
        let out = kf.step(k as i64 * PERIOD_NS, z, 1.0);
        let t = truth(k);
        if k >= 100 {
            err += (0..3).map(|i| (out.xyz[i] - t[i]).powi(2)).sum::<f64>();
        }
    }
    (err / 3900.0).sqrt()
}

#[test]
fn per_coordinate_gating_beats_the_point_gate_on_coordinate_outliers() {
    let axis = hej_error(RobustParams::per_coordinate(0.999).unwrap(), 21);
    let point = hej_error(RobustParams::new(0.999).unwrap(), 21);
    assert!(
        axis < 0.93 * point,
        "per-coordinate {axis} mm vs per-point {point} mm"
    );
}

#[test]
fn covariances_stay_symmetric_positive_definite_with_partial_and_rejected_coordinates() {
    let mut kf = KalmanCv::new(params().with_robust(RobustParams::per_coordinate(0.99).unwrap()));
    let mut rng = Lcg(17);
    for k in 0..20_000 {
        let mut z = noisy(&mut rng, k, 17.0);
        for v in &mut z {
            let u = rng.symmetric();
            if u > 0.9 {
                *v = f64::NAN;
            } else if u < -0.9 {
                *v += 400.0 * rng.symmetric();
            }
        }
        kf.step(k as i64 * PERIOD_NS, z, 0.5 + 0.5 * rng.symmetric().abs());
        if kf.is_initialised() {
            for (a, p) in kf.axis_covariances().iter().enumerate() {
                assert_eq!(p, &p.transpose(), "frame {k} axis {a}");
                assert!(p.cholesky().is_some(), "frame {k} axis {a}: {p}");
            }
        }
    }
}

#[test]
fn smoothers_use_partly_missing_points() {
    // 10% of coordinates missing: the RTS smoother and the fixed-lag smoother (which equals RTS on the data so
    // far at lag L) must both beat their per-point variants.
    let mut rng = Lcg(23);
    let frames = 1500;
    let t_ns: Vec<i64> = (0..frames).map(|k| k as i64 * PERIOD_NS).collect();
    let xyz: Vec<[f64; 3]> = (0..frames)
        .map(|k| {
            let mut z = noisy(&mut rng, k, 17.0);
            for v in &mut z {
                if k > 0 && rng.symmetric() < -0.8 {
                    *v = f64::NAN;
                }
            }
            z
        })
        .collect();
    let rms = |out: &[[f64; 3]], skip: usize| {
        let mut e = 0.0;
        let mut n = 0.0;
        // A run of more than `max_gap` incomplete points loses the per-point variant: skip missing outputs.
        for (k, o) in out.iter().enumerate().skip(skip) {
            if o.iter().any(|v| v.is_nan()) {
                continue;
            }
            let t = truth(k);
            e += (0..3).map(|i| (o[i] - t[i]).powi(2)).sum::<f64>();
            n += 1.0;
        }
        (e / n).sqrt()
    };
    let partial = rts_smooth(&params(), &t_ns, &xyz, None).unwrap();
    let whole = rts_smooth(&params().with_partial_measurements(false), &t_ns, &xyz, None).unwrap();
    let (ep, ew) = (rms(&partial.positions, 50), rms(&whole.positions, 50));
    assert!(ep < 0.92 * ew, "RTS per-coordinate {ep} vs per-point {ew}");
    // Fixed-lag at lag 20: compare its delayed output with the truth of the frame it describes.
    let lagged = |p: KalmanCvParams| {
        let mut fl = FixedLag::<2, 20>::new(p);
        let mut out = vec![[f64::NAN; 3]; frames];
        for (k, z) in xyz.iter().enumerate() {
            let s = fl.step(t_ns[k], *z, 1.0);
            if k >= 20 {
                out[k - 20] = s.xyz;
            }
        }
        out.truncate(frames - 20);
        out
    };
    let (fp, fw) = (
        rms(&lagged(params()), 50),
        rms(&lagged(params().with_partial_measurements(false)), 50),
    );
    assert!(fp < 0.92 * fw, "fixed-lag per-coordinate {fp} vs per-point {fw}");
    // The smoothed covariances of the axes differ once a coordinate was missing alone.
    let c = &partial.covariances[frames / 2];
    assert!(c[0] != c[1] || c[1] != c[2]);
}
