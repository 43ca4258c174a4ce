//! Behaviour of the linear Kalman family: gaps, the robust update, fixed-lag smoothing against RTS, the
//! bandwidth of `from_noise`, timestamps, banks and parameter validation.
#![expect(
    clippy::cast_possible_wrap,
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss,
    reason = "frame indices and nanosecond timestamps in these tests are small and positive"
)]
#![expect(
    clippy::float_cmp,
    reason = "an initialising sample passes the measurement through bit for bit; zero velocity is exact"
)]

use skelfilt_filters::kalman::{
    FixedLag, Kalman, KalmanCv, KalmanCvParams, KalmanParams, KalmanPosParams, RobustParams, RtsError,
    rts_smooth,
};
use skelfilt_filters::{GapPolicy, ParamError, PointBank, PointFilter, Provenance, VecPointBank};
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

fn cv_params() -> KalmanCvParams {
    KalmanCvParams::from_noise(2.0, 4.0, 100.0).unwrap()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn gaps_are_predicted_then_missing_then_reinitialised() {
    let mut kf = KalmanCv::new(cv_params().with_gap(GapPolicy::new(5)));
    let nan = [f64::NAN; 3];
    assert_eq!(kf.step(0, nan, 1.0).flag, Provenance::Missing, "no data yet");
    // A straight line at 1 m/s along x: the CV filter locks onto the velocity.
    let line = |k: usize| [k as f64 * 10.0, 5.0, -3.0];
    let mut k = 1;
    for _ in 0..200 {
        let out = kf.step(k as i64 * PERIOD_NS, line(k), 1.0);
        assert_eq!(
            out.flag,
            if k == 1 {
                Provenance::Measured
            } else {
                Provenance::Filtered
            }
        );
        k += 1;
    }
    for g in 0..8 {
        let out = kf.step(k as i64 * PERIOD_NS, nan, 1.0);
        if g < 5 {
            assert_eq!(out.flag, Provenance::Predicted, "gap frame {g}");
            // Extrapolated along the line, not held.
            assert!(
                dist(out.xyz, line(k)) < 0.5,
                "gap frame {g}: {:?} vs {:?}",
                out.xyz,
                line(k)
            );
        } else {
            assert_eq!(out.flag, Provenance::Missing, "gap frame {g}");
            assert!(out.xyz.iter().all(|v| v.is_nan()));
            assert!(!kf.is_initialised());
        }
        k += 1;
    }
    let z = [1.0, 2.0, 3.0];
    let out = kf.step(k as i64 * PERIOD_NS, z, 1.0);
    assert_eq!(out.flag, Provenance::Measured);
    assert_eq!(out.xyz, z);
    assert_eq!(kf.state(0)[1], 0.0, "velocity restarts at zero");
    let out = kf.step((k + 1) as i64 * PERIOD_NS, [1.1, 2.0, 3.0], 1.0);
    assert_eq!(out.flag, Provenance::Filtered);
    assert!(out.xyz.iter().all(|v| v.is_finite()));
    // A partly-NaN point and a non-positive confidence count as missing.
    assert_eq!(
        kf.step((k + 2) as i64 * PERIOD_NS, [1.0, f64::NAN, 3.0], 1.0)
            .flag,
        Provenance::Predicted
    );
    assert_eq!(
        kf.step((k + 3) as i64 * PERIOD_NS, z, 0.0).flag,
        Provenance::Predicted
    );
}

fn noisy_run(
    kf: &mut impl PointFilter,
    frames: usize,
    spike: Option<(usize, [f64; 3])>,
) -> Vec<(Provenance, f64)> {
    let mut rng = Lcg(7);
    (0..frames)
        .map(|k| {
            let t = truth(k);
            let mut z = [
                t[0] + 2.0 * rng.symmetric(),
                t[1] + 2.0 * rng.symmetric(),
                t[2] + 2.0 * rng.symmetric(),
            ];
            if let Some((at, e)) = spike
                && at == k
            {
                z = [z[0] + e[0], z[1] + e[1], z[2] + e[2]];
            }
            let out = kf.step(k as i64 * PERIOD_NS, z, 1.0);
            (out.flag, dist(out.xyz, t))
        })
        .collect()
}

#[test]
fn a_500mm_spike_is_rejected_and_flagged() {
    let spike = Some((150, [500.0, -300.0, 200.0]));
    let robust = RobustParams::new(0.9999).unwrap();
    let mut kf = KalmanCv::new(cv_params().with_robust(robust));
    let out = noisy_run(&mut kf, 300, spike);
    assert_eq!(out[150].0, Provenance::Rejected);
    assert!(
        out[150].1 < 10.0,
        "rejected frame output is the prediction: error {}",
        out[150].1
    );
    let rejected = out.iter().filter(|(f, _)| *f == Provenance::Rejected).count();
    assert_eq!(rejected, 1, "only the spike is rejected");
    let worst = out[151..].iter().map(|o| o.1).fold(0.0, f64::max);
    assert!(worst < 10.0, "after the spike: worst error {worst} mm");
    // The plain filter is dragged by the spike.
    let mut plain = KalmanCv::new(cv_params());
    let out = noisy_run(&mut plain, 300, spike);
    assert_eq!(out[150].0, Provenance::Filtered);
    assert!(
        out[150].1 > 50.0,
        "plain filter error at the spike: {}",
        out[150].1
    );
}

#[test]
fn a_true_jump_is_recovered_after_max_rejections() {
    let robust = RobustParams::new(0.9999).unwrap().with_max_rejections(4);
    let mut kf = KalmanCv::new(cv_params().with_robust(robust));
    let jump = [500.0, 0.0, 0.0];
    let mut rng = Lcg(3);
    for k in 0..300 {
        let t = truth(k);
        let off = if k >= 100 { jump } else { [0.0; 3] };
        let want = [t[0] + off[0], t[1] + off[1], t[2] + off[2]];
        let z = [
            want[0] + 2.0 * rng.symmetric(),
            want[1] + 2.0 * rng.symmetric(),
            want[2] + 2.0 * rng.symmetric(),
        ];
        let out = kf.step(k as i64 * PERIOD_NS, z, 1.0);
        match k {
            100..=103 => assert_eq!(out.flag, Provenance::Rejected, "frame {k}"),
            104 => {
                assert_eq!(out.flag, Provenance::Measured, "re-initialised at frame {k}");
                assert_eq!(out.xyz, z);
            }
            _ => assert_eq!(
                out.flag,
                if k == 0 {
                    Provenance::Measured
                } else {
                    Provenance::Filtered
                },
                "frame {k}"
            ),
        }
        if k > 150 {
            assert!(dist(out.xyz, want) < 10.0, "frame {k} tracks the new position");
        }
    }
}

#[test]
fn huber_bounds_the_influence_of_a_moderate_outlier() {
    // 40 mm: inside the gate (so not rejected) but far outside the noise.
    let spike = Some((150, [40.0, 0.0, 0.0]));
    let mut huber = KalmanCv::new(cv_params().with_robust(RobustParams::huber_only(2.8).unwrap()));
    let with = noisy_run(&mut huber, 200, spike);
    let mut plain = KalmanCv::new(cv_params());
    let without = noisy_run(&mut plain, 200, spike);
    assert_eq!(with[150].0, Provenance::Filtered);
    assert!(
        with[150].1 < 0.6 * without[150].1,
        "Huber error {} vs plain {}",
        with[150].1,
        without[150].1
    );
    // Inliers get (nearly) the optimal update: before the spike both filters are equally accurate.
    let mean = |v: &[(Provenance, f64)]| v[50..150].iter().map(|o| o.1).sum::<f64>() / 100.0;
    let (a, b) = (mean(&with), mean(&without));
    assert!(
        (a - b).abs() < 0.1 * b,
        "mean error before the spike: Huber {a}, plain {b}"
    );
}

fn run_fixed_lag<const L: usize>(params: KalmanCvParams) {
    let mut rng = Lcg(11);
    let n = 260;
    let mut t_ns = Vec::new();
    let mut z = Vec::new();
    let mut t = 0i64;
    for k in 0..n {
        t += PERIOD_NS + ((rng.symmetric() * 3e6) as i64);
        t_ns.push(t);
        let tr = truth(k);
        let mut p = [
            tr[0] + 2.0 * rng.symmetric(),
            tr[1] + 2.0 * rng.symmetric(),
            tr[2] + 2.0 * rng.symmetric(),
        ];
        let missing = (40..44).contains(&k) || (120..135).contains(&k) || rng.symmetric() > 0.85;
        if missing {
            p = [f64::NAN; 3];
        }
        if k == 80 || k == 200 {
            p[1] += 500.0;
        }
        z.push(p);
    }
    let mut fl = FixedLag::<2, L>::new(params);
    assert_eq!(FixedLag::<2, L>::LOOK_AHEAD, L);
    assert_eq!(fl.look_ahead(), L);
    let mut kinds = [0usize; 6];
    for k in 0..n {
        let out = fl.step(t_ns[k], z[k], 1.0);
        if k < L {
            assert_eq!(out.flag, Provenance::Missing);
            assert_eq!(fl.lagged_t_ns(), None);
            continue;
        }
        assert_eq!(fl.lagged_t_ns(), Some(t_ns[k - L]));
        let rts = rts_smooth(&params, &t_ns[..=k], &z[..=k], None).unwrap();
        let want = rts.positions[k - L];
        assert_eq!(out.flag, rts.flags[k - L], "frame {k}");
        kinds[out.flag.code() as usize] += 1;
        for (a, (&got, &want)) in out.xyz.iter().zip(&want).enumerate() {
            if want.is_nan() {
                assert!(got.is_nan());
            } else {
                assert!(
                    (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                    "lag {L} frame {k} axis {a}: {got} vs RTS {want}"
                );
            }
        }
    }
    // The run exercised smoothed, filled, missing (long gap, max_gap 10) and rejected samples.
    assert!(kinds[Provenance::Filtered.code() as usize] > 100);
    assert!(kinds[Provenance::Filled.code() as usize] > 5);
    assert!(kinds[Provenance::Missing.code() as usize] > 0);
    assert!(kinds[Provenance::Rejected.code() as usize] > 0);
}

#[test]
fn fixed_lag_equals_rts_over_the_data_up_to_t() {
    let params = cv_params().with_robust(RobustParams::new(0.9999).unwrap());
    run_fixed_lag::<1>(params);
    run_fixed_lag::<6>(params);
    run_fixed_lag::<15>(params);
}

#[test]
fn fixed_lag_smooths_better_than_the_filter() {
    let mut rng = Lcg(5);
    let params = cv_params();
    let mut kf = KalmanCv::new(params);
    let mut fl = FixedLag::<2, 8>::new(params);
    let (mut e_filter, mut e_lag) = (0.0, 0.0);
    for k in 0..2000 {
        let t = truth(k);
        let z = [
            t[0] + 2.0 * rng.symmetric(),
            t[1] + 2.0 * rng.symmetric(),
            t[2] + 2.0 * rng.symmetric(),
        ];
        let a = kf.step(k as i64 * PERIOD_NS, z, 1.0);
        let b = fl.step(k as i64 * PERIOD_NS, z, 1.0);
        if k >= 100 {
            e_filter += dist(a.xyz, t).powi(2);
            e_lag += dist(b.xyz, truth(k - 8)).powi(2);
        }
    }
    assert!(
        e_lag < 0.8 * e_filter,
        "fixed-lag SSE {e_lag} vs filter {e_filter}"
    );
}

/// Steady-state amplitude response at `f` Hz of the position output to a sinusoidal input.
fn gain<const N: usize>(params: KalmanParams<N>, rate: f64, f: f64) -> f64 {
    let mut kf = Kalman::new(params);
    let n = (rate * 40.0 / f.min(1.0)) as usize;
    let (mut num, mut den) = (0.0, 0.0);
    for k in 0..n {
        let t = k as f64 / rate;
        let x = (2.0 * std::f64::consts::PI * f * t).sin();
        let out = kf.step((t * 1e9).round() as i64, [x, 0.0, 0.0], 1.0);
        if k > n / 2 {
            num += out.xyz[0] * out.xyz[0];
            den += x * x;
        }
    }
    (num / den).sqrt()
}

#[test]
fn from_noise_sets_the_minus_3db_bandwidth() {
    let rate = 1000.0;
    let fc = 4.0;
    let pos = KalmanPosParams::from_noise(1.0, fc, rate).unwrap();
    let cv = KalmanCvParams::from_noise(1.0, fc, rate).unwrap();
    for (name, g) in [("order 0", gain(pos, rate, fc)), ("order 1", gain(cv, rate, fc))] {
        assert!(
            (g - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.05,
            "{name}: gain {g} at f_c"
        );
    }
    // Away from f_c the response follows the continuous steady-state tracker (poles on the Butterworth circle
    // of radius w_n = 2 pi f_c / kappa_N): order 0 |H|^2 = 1 / (1 + x^2), order 1 (1 + 2 x^2) / (1 + x^4).
    let kappa2 = (2.0 + 5f64.sqrt()).sqrt();
    for ratio in [0.2, 0.5, 2.0, 5.0] {
        let x0 = ratio;
        let x1 = ratio * kappa2;
        let want0 = (1.0 / (1.0 + x0 * x0)).sqrt();
        let want1 = ((1.0 + 2.0 * x1 * x1) / (1.0 + x1.powi(4))).sqrt();
        let (g0, g1) = (gain(pos, rate, ratio * fc), gain(cv, rate, ratio * fc));
        assert!(
            (g0 - want0).abs() < 0.03,
            "order 0 at {ratio} f_c: {g0} vs {want0}"
        );
        assert!(
            (g1 - want1).abs() < 0.03,
            "order 1 at {ratio} f_c: {g1} vs {want1}"
        );
    }
}

#[test]
fn stale_timestamps_return_the_previous_output() {
    let mut kf = KalmanCv::new(cv_params());
    kf.step(0, [1.0, 2.0, 3.0], 1.0);
    let a = kf.step(PERIOD_NS, [1.5, 2.0, 3.0], 1.0);
    let b = kf.step(PERIOD_NS, [100.0, 2.0, 3.0], 1.0);
    let c = kf.step(0, [100.0, 2.0, 3.0], 1.0);
    assert_eq!(a, b);
    assert_eq!(a, c);
    assert_eq!(kf.stale_timestamps(), 2);
    kf.reset();
    assert_eq!(kf.stale_timestamps(), 2, "reset keeps the counter");
    assert_eq!(
        kf.step(0, [9.0, 9.0, 9.0], 1.0).flag,
        Provenance::Measured,
        "reset forgets the clock"
    );
}

#[test]
fn lower_confidence_moves_the_estimate_less() {
    let step_with = |c: f64| {
        let mut kf = KalmanCv::new(cv_params());
        for k in 0..50 {
            kf.step(k * PERIOD_NS, [0.0; 3], 1.0);
        }
        kf.step(50 * PERIOD_NS, [10.0, 0.0, 0.0], c).xyz[0]
    };
    let (full, low) = (step_with(1.0), step_with(0.1));
    assert!(
        full > 0.0 && low > 0.0 && low < 0.5 * full,
        "confidence 1: {full}, 0.1: {low}"
    );
}

#[test]
fn point_bank_runs_one_filter_per_point() {
    let params = cv_params();
    let points = 4;
    let mut bank: VecPointBank<KalmanCv> = PointBank::uniform(points, &KalmanCv::new(params));
    let mut single: Vec<KalmanCv> = (0..points).map(|_| KalmanCv::new(params)).collect();
    let mut out = vec![0.0; 3 * points];
    let mut flags = vec![Provenance::Missing; 3 * points];
    let mut rng = Lcg(1);
    for k in 0..100 {
        let frame: Vec<f64> = (0..3 * points)
            .map(|i| i as f64 * 10.0 + rng.symmetric())
            .collect();
        bank.step_frame(k * PERIOD_NS, &frame, None, &mut out, &mut flags);
        for (j, f) in single.iter_mut().enumerate() {
            let s = f.step(
                k * PERIOD_NS,
                [frame[3 * j], frame[3 * j + 1], frame[3 * j + 2]],
                1.0,
            );
            assert_eq!(&out[3 * j..3 * j + 3], &s.xyz);
            assert_eq!(flags[3 * j], s.flag);
        }
    }
}

#[test]
fn rts_rejects_non_increasing_timestamps() {
    let err = rts_smooth(&cv_params(), &[0, 10, 10], &[[0.0; 3]; 3], None).unwrap_err();
    assert_eq!(
        err,
        RtsError::TimestampNotIncreasing {
            frame: 2,
            t_ns: 10,
            prev_ns: 10
        }
    );
    assert!(err.to_string().contains("frame 2"));
}

#[test]
fn parameters_are_validated() {
    assert!(matches!(
        KalmanCvParams::new(-1.0, 1.0),
        Err(ParamError::NotPositive { .. })
    ));
    assert!(matches!(
        KalmanCvParams::new(1.0, f64::NAN),
        Err(ParamError::NotPositive { .. })
    ));
    assert!(matches!(
        KalmanCvParams::from_noise(1.0, 60.0, 100.0),
        Err(ParamError::OutOfRange { .. })
    ));
    assert!(RobustParams::new(0.3).is_err());
    assert!(RobustParams::huber_only(0.0).is_err());
    assert!(cv_params().with_initial_variance([1.0, 0.0]).is_err());
    let p = KalmanCvParams::from_noise(2.0, 4.0, 100.0).unwrap();
    assert!((p.r() - 4.0).abs() < 1e-12);
    // w_n = 2 pi f_c / kappa_2, kappa_2 = sqrt(2 + sqrt 5).
    let wc = 2.0 * std::f64::consts::PI * 4.0 / (2.0 + 5f64.sqrt()).sqrt();
    assert!((p.q() - 4.0 / 100.0 * wc.powi(4)).abs() < 1e-9 * p.q());
}

#[test]
fn from_noise_order2_bandwidth() {
    let rate = 1000.0;
    let ca = skelfilt_filters::kalman::KalmanCaParams::from_noise(1.0, 4.0, rate).unwrap();
    let g = gain(ca, rate, 4.0);
    assert!(
        (g - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.05,
        "order 2: gain {g} at f_c"
    );
}

#[test]
fn robust_update_survives_the_outlier_benchmark() {
    // The field's protocol: 10% of coordinates replaced by errors of up to 500 mm (uniform), 2 mm noise.
    let robust = RobustParams::new(0.9999).unwrap();
    let mut filters = [
        KalmanCv::new(cv_params()),
        KalmanCv::new(cv_params().with_robust(robust)),
    ];
    let mut sse = [0.0; 2];
    let mut rejected = 0;
    let mut rng = Lcg(99);
    let frames = 3000;
    for k in 0..frames {
        let t = truth(k);
        let mut z = [0.0; 3];
        for a in 0..3 {
            z[a] = t[a] + 2.0 * rng.symmetric();
            if rng.symmetric() > 0.8 {
                z[a] += 500.0 * rng.symmetric();
            }
        }
        for (f, e) in filters.iter_mut().zip(&mut sse) {
            let out = f.step(k as i64 * PERIOD_NS, z, 1.0);
            rejected += usize::from(out.flag == Provenance::Rejected);
            if k >= 100 {
                *e += dist(out.xyz, t).powi(2);
            }
        }
    }
    let rmse = sse.map(|e| (e / (frames - 100) as f64).sqrt());
    eprintln!(
        "outlier benchmark: RMSE plain {:.2} mm, robust {:.2} mm, {rejected} rejected",
        rmse[0], rmse[1]
    );
    assert!(
        rmse[1] < 0.1 * rmse[0],
        "robust RMSE {} mm vs plain {} mm",
        rmse[1],
        rmse[0]
    );
    assert!(rmse[1] < 6.0, "robust RMSE {} mm", rmse[1]);
    // About 27% of points carry a corrupted coordinate; most of them are rejected.
    assert!(
        (frames / 6..frames / 3).contains(&rejected),
        "{rejected} rejected"
    );
}

/// A hand-written constant-velocity model with a position-only measurement, as a user would plug in.
#[derive(Debug, Clone, Copy)]
struct MyCv {
    q: f64,
}

impl skelfilt_filters::kalman::TransitionModel<2> for MyCv {
    fn transition(&self, dt: f64) -> nalgebra::SMatrix<f64, 2, 2> {
        nalgebra::SMatrix::<f64, 2, 2>::new(1.0, dt, 0.0, 1.0)
    }

    fn process_noise(&self, dt: f64) -> nalgebra::SMatrix<f64, 2, 2> {
        let (d2, d3) = (dt * dt, dt * dt * dt);
        nalgebra::SMatrix::<f64, 2, 2>::new(d3 / 3.0, d2 / 2.0, d2 / 2.0, dt) * self.q
    }
}

#[derive(Debug, Clone, Copy)]
struct MyPosition;

impl skelfilt_filters::kalman::ObservationModel<2> for MyPosition {
    fn observation(&self) -> nalgebra::SMatrix<f64, 1, 2> {
        nalgebra::SMatrix::<f64, 1, 2>::new(1.0, 0.0)
    }

    fn measurement_noise(&self) -> f64 {
        4.0
    }
}

#[test]
fn custom_models_plug_into_the_engine() {
    let q = 2.5e4;
    let builtin = KalmanCvParams::new(q, 4.0)
        .unwrap()
        .with_initial_variance([4.0, 1.0e4])
        .unwrap();
    let custom = KalmanParams::with_models(MyCv { q }, MyPosition, [4.0, 1.0e4]).unwrap();
    let mut a = Kalman::new(builtin);
    let mut b = Kalman::new(custom);
    let mut rng = Lcg(17);
    for k in 0..500 {
        let t = truth(k);
        let z = if k % 13 == 5 {
            [f64::NAN; 3]
        } else {
            [t[0] + rng.symmetric(), t[1], t[2]]
        };
        let (sa, sb) = (
            a.step(k as i64 * PERIOD_NS, z, 0.7),
            b.step(k as i64 * PERIOD_NS, z, 0.7),
        );
        assert_eq!(sa.flag, sb.flag);
        for (x, y) in sa.xyz.iter().zip(&sb.xyz) {
            assert!((x - y).abs() <= 1e-9 * (1.0 + x.abs()), "frame {k}: {x} vs {y}");
        }
    }
    let smoothed = rts_smooth(
        &custom,
        &[0, PERIOD_NS, 2 * PERIOD_NS],
        &[[1.0; 3], [2.0; 3], [3.0; 3]],
        None,
    )
    .unwrap();
    assert!(smoothed.positions.iter().all(|p| p[0].is_finite()));
}
