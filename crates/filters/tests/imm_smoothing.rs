//! The IMM fixed-lag smoother ([`ImmFixedLag`]) and the IMM's outlier mixture ([`ImmParams::with_outliers`]):
//! with identical models the smoother is the Kalman fixed-lag RTS smoother ([`FixedLag`]); its delay, flags,
//! stale timestamps and parameter errors; the mixture update against a hand computation, its limit without
//! outliers, and what it does to an outlier. The offline smoother ([`imm_smooth`]): with identical models it is
//! the Kalman RTS smoother ([`rts_smooth`]), and it is the fixed-lag smoother with the whole sequence in its
//! window.

use skelfilt_filters::kalman::{
    FixedLag, Imm, ImmFixedLag, ImmParams, KalmanParams, RtsError, imm_smooth, rts_smooth,
};
use skelfilt_filters::{ParamError, PointFilter, Provenance};

const DT_NS: i64 = 10_000_000;

/// A smooth 3D track with noise, single-coordinate and whole-point gaps, and varying confidence.
fn track(k: usize) -> ([f64; 3], f64) {
    let t = k as f64 * 0.01;
    let mut xyz = [
        0.3 * (1.3 * t).sin() + 0.004 * (((k * 7) % 5) as f64 - 2.0),
        0.2 * (0.7 * t).cos() - 0.003 * (((k * 3) % 7) as f64 - 3.0),
        1.0 + 0.1 * (2.1 * t).sin() + 0.002 * (((k * 11) % 9) as f64 - 4.0),
    ];
    if k % 37 == 5 {
        xyz[1] = f64::NAN;
    }
    if k % 41 == 20 || (150..154).contains(&k) || (300..330).contains(&k) {
        ([f64::NAN; 3], 1.0)
    } else {
        (xyz, 0.4 + 0.6 * ((k * 11) % 13) as f64 / 12.0)
    }
}

fn truth(k: usize) -> [f64; 3] {
    let t = k as f64 * 0.01;
    [
        0.3 * (1.3 * t).sin(),
        0.2 * (0.7 * t).cos(),
        1.0 + 0.1 * (2.1 * t).sin(),
    ]
}

#[test]
fn identical_models_give_the_kalman_fixed_lag_smoother() {
    let (q, r) = (2.0, 1e-4);
    let mut imm = ImmFixedLag::<2, 2, 21>::new(ImmParams::<2, 2>::new([q, q], r).unwrap(), 20).unwrap();
    let mut kf = FixedLag::<2, 20>::new(KalmanParams::<2>::new(q, r).unwrap());
    let mut worst = 0.0_f64;
    let mut flags_seen = [0usize; 6];
    for k in 0..500 {
        let (xyz, c) = track(k);
        let t = i64::try_from(k).unwrap() * DT_NS;
        let a = imm.step(t, xyz, c);
        let b = kf.step(t, xyz, c);
        assert_eq!(a.flag, b.flag, "frame {k}: {a:?} vs {b:?}");
        assert_eq!(imm.lagged_t_ns(), kf.lagged_t_ns(), "frame {k}");
        flags_seen[a.flag.code() as usize] += 1;
        for i in 0..3 {
            assert_eq!(a.xyz[i].is_nan(), b.xyz[i].is_nan(), "frame {k}: {a:?} vs {b:?}");
            if a.xyz[i].is_finite() {
                worst = worst.max((a.xyz[i] - b.xyz[i]).abs());
            }
        }
    }
    assert!(worst < 1e-10, "largest difference {worst:e}");
    // The run crossed filtered, predicted-inside-a-gap (filled) and missing outputs.
    for flag in [Provenance::Filtered, Provenance::Filled, Provenance::Missing] {
        assert!(
            flags_seen[flag.code() as usize] > 0,
            "no {flag:?} output: {flags_seen:?}"
        );
    }
}

/// The first `n` frames of [`track`]: timestamps, positions and confidences.
fn sequence(n: usize) -> (Vec<i64>, Vec<[f64; 3]>, Vec<f64>) {
    let t = (0..n).map(|k| i64::try_from(k).unwrap() * DT_NS).collect();
    let (xyz, c) = (0..n).map(track).unzip();
    (t, xyz, c)
}

#[test]
fn offline_with_identical_models_is_the_kalman_rts_smoother() {
    let (q, r) = (2.0, 1e-4);
    let (t, xyz, c) = sequence(500);
    let imm = imm_smooth(&ImmParams::<2, 2>::new([q, q], r).unwrap(), &t, &xyz, Some(&c)).unwrap();
    let kf = rts_smooth(&KalmanParams::<2>::new(q, r).unwrap(), &t, &xyz, Some(&c)).unwrap();
    assert_eq!(imm.flags, kf.flags);
    let mut worst = 0.0_f64;
    for (k, (a, b)) in imm.positions.iter().zip(&kf.positions).enumerate() {
        for i in 0..3 {
            assert_eq!(a[i].is_nan(), b[i].is_nan(), "frame {k}: {a:?} vs {b:?}");
            if a[i].is_finite() {
                worst = worst.max((a[i] - b[i]).abs());
            }
        }
    }
    assert!(worst < 1e-10, "largest difference {worst:e}");
    for flag in [Provenance::Filtered, Provenance::Filled, Provenance::Missing] {
        assert!(imm.flags.contains(&flag), "no {flag:?} output");
    }
}

#[test]
fn offline_is_the_fixed_lag_smoother_with_the_whole_sequence_in_its_window() {
    // Two different models, the outlier mixture and the gate: 25 frames fit a lag of 30, and steps without
    // measurements past the end leave the smoothed estimates of the earlier frames unchanged.
    let params = ImmParams::<2, 2>::from_noise(0.004, [2.0, 10.0], 100.0)
        .unwrap()
        .with_outliers(0.05, 0.02)
        .unwrap()
        .with_gate(0.999)
        .unwrap();
    let n = 25;
    let (t, mut xyz, c) = sequence(n);
    xyz[7][0] += 0.05;
    let offline = imm_smooth(&params, &t, &xyz, Some(&c)).unwrap();
    let lag = 30;
    let mut online = ImmFixedLag::<2, 2, 31>::new(params, lag).unwrap();
    let mut worst = 0.0_f64;
    for s in 0..n + lag {
        let (z, conf) = if s < n {
            (xyz[s], c[s])
        } else {
            ([f64::NAN; 3], 1.0)
        };
        let out = online.step(i64::try_from(s).unwrap() * DT_NS, z, conf);
        let Some(k) = s.checked_sub(lag) else { continue };
        assert_eq!(online.axis_flags(), offline.axis_flags[k], "frame {k}");
        assert_eq!(out.flag, offline.flags[k], "frame {k}");
        for i in 0..3 {
            let d = (out.xyz[i] - offline.positions[k][i]).abs();
            assert!(d.is_finite() || out.xyz[i].is_nan() && offline.positions[k][i].is_nan());
            if d.is_finite() {
                worst = worst.max(d);
            }
        }
    }
    assert!(worst < 1e-12, "largest difference {worst:e}");
    assert!(offline.axis_flags[7][0] != Provenance::Missing);
}

#[test]
fn offline_timestamps_must_increase() {
    let params = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0).unwrap();
    let (mut t, xyz, _) = sequence(10);
    t[6] = t[5];
    assert_eq!(
        imm_smooth(&params, &t, &xyz, None),
        Err(RtsError::TimestampNotIncreasing {
            frame: 6,
            t_ns: t[5],
            prev_ns: t[5]
        })
    );
}

#[test]
fn the_output_is_lag_frames_late_and_smoother_than_the_filter() {
    let params = ImmParams::<2, 2>::from_noise(0.004, [2.0, 10.0], 100.0).unwrap();
    let lag = 10;
    let mut smoother = ImmFixedLag::<2, 2, 31>::new(params, lag).unwrap();
    let mut filter = Imm::new(params);
    assert_eq!(smoother.look_ahead(), lag);
    let (mut se_smooth, mut se_filter, mut n) = (0.0, 0.0, 0);
    for k in 0..290 {
        let (xyz, c) = track(k);
        let t = i64::try_from(k).unwrap() * DT_NS;
        let s = smoother.step(t, xyz, c);
        let f = filter.step(t, xyz, c);
        if k < lag {
            assert_eq!(s.flag, Provenance::Missing, "frame {k}");
            assert!(s.xyz.iter().all(|v| v.is_nan()), "frame {k}");
            assert_eq!(smoother.lagged_t_ns(), None);
            continue;
        }
        assert_eq!(
            smoother.lagged_t_ns(),
            Some(t - i64::try_from(lag).unwrap() * DT_NS)
        );
        let (ts, tf) = (truth(k - lag), truth(k));
        if s.flag == Provenance::Filtered && f.flag == Provenance::Filtered {
            for i in 0..3 {
                se_smooth += (s.xyz[i] - ts[i]).powi(2);
                se_filter += (f.xyz[i] - tf[i]).powi(2);
            }
            n += 1;
        }
    }
    assert!(n > 200, "{n} compared frames");
    assert!(
        se_smooth < 0.7 * se_filter,
        "smoothed {se_smooth:e} vs filtered {se_filter:e}"
    );
}

#[test]
fn a_stale_timestamp_returns_the_last_output_and_is_counted() {
    let params = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0).unwrap();
    let mut smoother = ImmFixedLag::<2, 2, 8>::new(params, 3).unwrap();
    let mut last = None;
    for k in 0..10 {
        last = Some(smoother.step(i64::try_from(k).unwrap() * DT_NS, truth(k), 1.0));
    }
    let again = smoother.step(9 * DT_NS, [5.0; 3], 1.0);
    assert_eq!(Some(again), last);
    assert_eq!(smoother.stale_timestamps(), 1);
    // The window is unchanged: the next output is the one without the stale sample.
    let mut twin = ImmFixedLag::<2, 2, 8>::new(params, 3).unwrap();
    for k in 0..10 {
        twin.step(i64::try_from(k).unwrap() * DT_NS, truth(k), 1.0);
    }
    assert_eq!(
        smoother.step(10 * DT_NS, truth(10), 1.0),
        twin.step(10 * DT_NS, truth(10), 1.0)
    );
    smoother.reset();
    assert_eq!(smoother.step(0, truth(0), 1.0).flag, Provenance::Missing);
}

#[test]
fn a_lag_outside_the_window_is_an_error() {
    let params = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0).unwrap();
    for lag in [0, 8, 9] {
        assert!(
            matches!(
                ImmFixedLag::<2, 2, 8>::new(params, lag),
                Err(ParamError::BadInteger { name: "lag", .. })
            ),
            "lag {lag}"
        );
    }
    assert!(ImmFixedLag::<2, 2, 8>::new(params, 7).is_ok());
}

#[test]
fn the_outlier_mixture_update_matches_a_hand_computation() {
    // Order 0 (position random walk), two models: one step from a known state, by hand.
    let (q, r, eps, s_out) = ([0.5, 8.0], 0.04, 0.1, 1.0);
    let params = ImmParams::<1, 2>::new(q, r)
        .unwrap()
        .with_mode_time(0.5)
        .unwrap()
        .with_outliers(eps, s_out)
        .unwrap();
    let mut imm = Imm::new(params);
    let dt = 0.01;
    imm.step(0, [0.0; 3], 1.0);
    let z = 0.45;
    let out = imm.step(10_000_000, [z, 0.0, 0.0], 1.0);
    // After the first measurement both models sit at 0 with the initial variance and equal mode probabilities.
    let v0 = {
        let mut first = Imm::new(params);
        first.step(0, [0.0; 3], 1.0);
        first.model_covariance(0, 0)[(0, 0)]
    };
    let stay = (-dt / 0.5_f64).exp();
    let c = [0.5 * stay + 0.5 * (1.0 - stay), 0.5 * (1.0 - stay) + 0.5 * stay];
    let gauss = |nu: f64, s: f64| (-0.5 * nu * nu / s).exp() / (2.0 * std::f64::consts::PI * s).sqrt();
    let mut x = [0.0; 2];
    let mut w = [0.0; 2];
    for j in 0..2 {
        let p = v0 + q[j] * dt;
        let (s_in, s_o) = (p + r, p + s_out * s_out);
        let a = (1.0 - eps) * gauss(z, s_in);
        let b = eps * gauss(z, s_o);
        let beta = a / (a + b);
        x[j] = beta * (p / s_in * z) + (1.0 - beta) * (p / s_o * z);
        w[j] = c[j] * (a + b);
    }
    let mu = [w[0] / (w[0] + w[1]), w[1] / (w[0] + w[1])];
    let expected = mu[0] * x[0] + mu[1] * x[1];
    assert!(
        (out.xyz[0] - expected).abs() < 1e-12,
        "{} vs {expected}",
        out.xyz[0]
    );
    let got = imm.mode_probabilities(0);
    assert!((got[0] - mu[0]).abs() < 1e-12, "{got:?} vs {mu:?}");
}

#[test]
fn a_vanishing_outlier_probability_gives_the_plain_imm() {
    let base = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0)
        .unwrap()
        .with_gate(0.999)
        .unwrap();
    let mut plain = Imm::new(base);
    let mut mixed = Imm::new(base.with_outliers(1e-300, 0.05).unwrap());
    for k in 0..400 {
        let (xyz, c) = track(k);
        let t = i64::try_from(k).unwrap() * DT_NS;
        let a = plain.step(t, xyz, c);
        let b = mixed.step(t, xyz, c);
        assert_eq!(a.flag, b.flag, "frame {k}");
        for i in 0..3 {
            assert!(
                (a.xyz[i] - b.xyz[i]).abs() < 1e-12 || (a.xyz[i].is_nan() && b.xyz[i].is_nan()),
                "frame {k}: {a:?} vs {b:?}"
            );
        }
    }
    // Zero turns it off.
    assert_eq!(base.with_outliers(0.0, 0.05).unwrap().outliers(), None);
}

#[test]
fn the_mixture_discounts_an_outlier_the_gate_lets_through() {
    let base = ImmParams::<2, 2>::from_noise(0.02, [2.0, 10.0], 100.0)
        .unwrap()
        .with_gate(0.999)
        .unwrap();
    let run = |params: ImmParams<2, 2>| {
        let mut imm = Imm::new(params);
        for k in 0..200_i64 {
            imm.step(k * DT_NS, [0.0; 3], 1.0);
        }
        let before = imm.mode_probabilities(0)[1];
        // 3 standard deviations of the innovation: just inside the gate (3.29).
        let s = imm.step(200 * DT_NS, [0.064, 0.0, 0.0], 1.0);
        assert_eq!(imm.axis_flags()[0], Provenance::Filtered, "accepted by the gate");
        (s.xyz[0], imm.mode_probabilities(0)[1] - before)
    };
    let (moved_plain, agile_plain) = run(base);
    let (moved_mixed, agile_mixed) = run(base.with_outliers(0.05, 0.1).unwrap());
    assert!(moved_plain > 0.0 && moved_mixed > 0.0);
    assert!(moved_mixed < 0.8 * moved_plain, "{moved_mixed} vs {moved_plain}");
    assert!(agile_mixed < agile_plain, "{agile_mixed} vs {agile_plain}");
}

#[test]
fn bad_outlier_parameters_are_errors_naming_them() {
    let base = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0).unwrap();
    assert!(matches!(
        base.with_outliers(0.6, 0.05),
        Err(ParamError::OutOfRange {
            name: "outlier_probability",
            ..
        })
    ));
    assert!(matches!(
        base.with_outliers(f64::NAN, 0.05),
        Err(ParamError::OutOfRange {
            name: "outlier_probability",
            ..
        } | ParamError::NotFinite { .. })
    ));
    assert!(matches!(
        base.with_outliers(0.02, 0.0),
        Err(ParamError::NotPositive {
            name: "outlier_std",
            ..
        })
    ));
}
