//! The interacting multiple model filter ([`Imm`]): parity with filterpy 2.0's `IMMEstimator` (fixture from
//! `scripts/fixtures/gen_imm.py`), equality with the Kalman filter when the models agree, the gate and its
//! lock-out guard, gaps, the constraint feedback, and parameter validation.
#![expect(
    clippy::needless_range_loop,
    reason = "axis loops index the output, the fixture and the mode probabilities together"
)]
#![expect(
    clippy::float_cmp,
    reason = "re-initialisation outputs the measurement and the feedback keeps the modes: compared bit for bit"
)]

use std::path::PathBuf;

use serde_json::Value;
use skelfilt_filters::kalman::{Imm, ImmParams, Kalman, KalmanParams};
use skelfilt_filters::{GapPolicy, ParamError, PointFilter, Provenance};

fn fixture(name: &str) -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/kalman")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

const DT_NS: i64 = 10_000_000;

#[test]
fn matches_filterpy_imm_estimator_state_and_mode_probabilities() {
    let f = fixture("filterpy_imm.json");
    let q = nums(&f["q"]);
    let r = f["r"].as_f64().unwrap();
    let params = ImmParams::<2, 2>::new([q[0], q[1]], r)
        .unwrap()
        .with_mode_time(f["mode_time_s"].as_f64().unwrap())
        .unwrap();
    let mut imm = Imm::new(params);
    let t_ns: Vec<i64> = f["t_ns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    let z = f["z"].as_array().unwrap();
    let x = f["x"].as_array().unwrap();
    let mu = f["mu"].as_array().unwrap();
    let (mut worst_x, mut worst_mu) = (0.0_f64, 0.0_f64);
    let mut agile_peak = 0.0_f64;
    for (k, &t) in t_ns.iter().enumerate() {
        let zk = nums(&z[k]);
        let s = imm.step(t, [zk[0], zk[1], zk[2]], 1.0);
        let xk = nums(&x[k]);
        let expected_flag = if k == 0 {
            Provenance::Measured
        } else {
            Provenance::Filtered
        };
        assert_eq!(s.flag, expected_flag, "frame {k}");
        for a in 0..3 {
            worst_x = worst_x.max((s.xyz[a] - xk[a]).abs());
            let m = nums(&mu[k].as_array().unwrap()[a]);
            let got = imm.mode_probabilities(a);
            worst_mu = worst_mu.max((got[0] - m[0]).abs()).max((got[1] - m[1]).abs());
            assert!((got[0] + got[1] - 1.0).abs() < 1e-12, "frame {k}: {got:?}");
            if a == 0 {
                agile_peak = agile_peak.max(got[1]);
            }
        }
    }
    assert!(worst_x < 1e-10, "position differs from filterpy by {worst_x:e} m");
    assert!(
        worst_mu < 1e-9,
        "mode probability differs from filterpy by {worst_mu:e}"
    );
    // The case exercises the switching: the agile model takes over during the swing and hands back after.
    assert!(agile_peak > 0.5, "agile peak {agile_peak}");
    assert!(
        imm.mode_probabilities(0)[1] < 0.1,
        "{:?}",
        imm.mode_probabilities(0)
    );
}

/// A smooth 3D track with a few whole-point gaps and varying confidence.
fn track(k: usize) -> ([f64; 3], f64) {
    let t = k as f64 * 0.01;
    let xyz = [
        0.3 * (1.3 * t).sin() + 0.002 * ((k * 7) % 5) as f64,
        0.2 * (0.7 * t).cos() - 0.001 * ((k * 3) % 7) as f64,
        1.0 + 0.1 * (2.1 * t).sin(),
    ];
    if k % 41 == 20 || (150..154).contains(&k) {
        ([f64::NAN; 3], 1.0)
    } else {
        (xyz, 0.4 + 0.6 * ((k * 11) % 13) as f64 / 12.0)
    }
}

#[test]
fn identical_models_give_the_kalman_filter() {
    let (q, r) = (2.0, 1e-4);
    let mut imm = Imm::new(ImmParams::<2, 2>::new([q, q], r).unwrap());
    let mut kf = Kalman::new(KalmanParams::<2>::new(q, r).unwrap());
    for k in 0..400 {
        let (xyz, c) = track(k);
        let t = i64::try_from(k).unwrap() * DT_NS;
        let a = imm.step(t, xyz, c);
        let b = kf.step(t, xyz, c);
        assert_eq!(a.flag, b.flag, "frame {k}");
        for i in 0..3 {
            assert!((a.xyz[i] - b.xyz[i]).abs() < 1e-12, "frame {k}: {a:?} vs {b:?}");
        }
    }
}

#[test]
fn the_gate_rejects_an_outlier_coordinate_and_a_persistent_jump_reinitialises() {
    let params = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0)
        .unwrap()
        .with_gate(0.999)
        .unwrap()
        .with_max_rejections(2);
    let mut imm = Imm::new(params);
    let still = [0.1, 0.2, 0.3];
    for k in 0..100 {
        imm.step(k * DT_NS, still, 1.0);
    }
    // One coordinate 0.5 m off: rejected, the others filtered, the output stays near the truth.
    let s = imm.step(100 * DT_NS, [0.6, 0.2, 0.3], 1.0);
    assert_eq!(
        imm.axis_flags(),
        [Provenance::Rejected, Provenance::Filtered, Provenance::Filtered]
    );
    assert_eq!(s.flag, Provenance::Rejected);
    assert!((s.xyz[0] - 0.1).abs() < 0.01, "{s:?}");
    // Back to normal: filtered again.
    let s = imm.step(101 * DT_NS, still, 1.0);
    assert_eq!(s.flag, Provenance::Filtered);
    // A persistent jump of 0.3 m on y: two consistent rejections, then the coordinate starts again there.
    let jumped = [0.1, 0.5, 0.3];
    let flags: Vec<Provenance> = (102..106)
        .map(|k| {
            imm.step(k * DT_NS, jumped, 1.0);
            imm.axis_flags()[1]
        })
        .collect();
    assert_eq!(
        flags,
        [
            Provenance::Rejected,
            Provenance::Rejected,
            Provenance::Measured,
            Provenance::Filtered
        ]
    );
    let s = imm.step(106 * DT_NS, jumped, 1.0);
    assert!((s.xyz[1] - 0.5).abs() < 0.01, "{s:?}");
}

#[test]
fn gaps_predict_up_to_max_gap_then_go_missing_and_reinitialise() {
    let params = ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0)
        .unwrap()
        .with_gap(GapPolicy::new(3));
    let mut imm = Imm::new(params);
    // A ramp at 1 m/s in x.
    let at = |k: i64| [0.01 * k as f64, 0.0, 0.0];
    for k in 0..50 {
        imm.step(k * DT_NS, at(k), 1.0);
    }
    let mut flags = Vec::new();
    for k in 50..55 {
        let s = imm.step(k * DT_NS, [f64::NAN; 3], 1.0);
        flags.push(s.flag);
        if s.flag == Provenance::Predicted {
            // The prediction carries the velocity on.
            assert!((s.xyz[0] - at(k)[0]).abs() < 0.01, "frame {k}: {s:?}");
        } else {
            assert!(s.xyz.iter().all(|v| v.is_nan()), "frame {k}: {s:?}");
        }
    }
    assert_eq!(
        flags,
        [
            Provenance::Predicted,
            Provenance::Predicted,
            Provenance::Predicted,
            Provenance::Missing,
            Provenance::Missing
        ]
    );
    let s = imm.step(55 * DT_NS, at(55), 1.0);
    assert_eq!(s.flag, Provenance::Measured);
    assert_eq!(s.xyz, at(55));
    // A coordinate with a confidence of zero counts as missing.
    let s = imm.step(56 * DT_NS, at(56), 0.0);
    assert_eq!(s.flag, Provenance::Predicted);
}

#[test]
fn a_stale_timestamp_returns_the_last_output_and_is_counted() {
    let mut imm = Imm::new(ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0).unwrap());
    imm.step(0, [0.0; 3], 1.0);
    let last = imm.step(DT_NS, [0.01; 3], 1.0);
    let again = imm.step(DT_NS, [5.0; 3], 1.0);
    assert_eq!(again, last);
    assert_eq!(imm.stale_timestamps(), 1);
    imm.reset();
    let s = imm.step(0, [1.0; 3], 1.0);
    assert_eq!(s.flag, Provenance::Measured);
    assert_eq!(imm.stale_timestamps(), 1, "reset keeps the counter");
}

#[test]
fn shifting_the_position_moves_the_combined_estimate_and_keeps_the_modes() {
    let mut imm = Imm::new(ImmParams::<2, 2>::from_noise(0.01, [2.0, 10.0], 100.0).unwrap());
    for k in 0..30 {
        let (xyz, _) = track(k);
        imm.step(i64::try_from(k).unwrap() * DT_NS, xyz, 1.0);
    }
    let before: Vec<f64> = (0..3)
        .map(|a| {
            let mu = imm.mode_probabilities(a);
            mu[0] * imm.model_state(a, 0)[0] + mu[1] * imm.model_state(a, 1)[0]
        })
        .collect();
    let modes = imm.mode_probabilities(1);
    let var = imm.position_variance(1);
    imm.shift_position([0.01, -0.02, f64::NAN], 0.0);
    for (a, d) in [0.01, -0.02, 0.0].into_iter().enumerate() {
        let mu = imm.mode_probabilities(a);
        let after = mu[0] * imm.model_state(a, 0)[0] + mu[1] * imm.model_state(a, 1)[0];
        assert!((after - before[a] - d).abs() < 1e-15, "axis {a}");
    }
    assert_eq!(imm.mode_probabilities(1), modes);
    assert!(var > 0.0 && var.to_bits() == imm.position_variance(1).to_bits());
}

#[test]
fn bad_parameters_are_errors_naming_them() {
    assert!(matches!(
        ImmParams::<2, 1>::new([1.0], 1e-4),
        Err(ParamError::BadInteger { name: "models", .. })
    ));
    assert!(matches!(
        ImmParams::<2, 2>::new([1.0, -1.0], 1e-4),
        Err(ParamError::NotPositive {
            name: "process_noise_density",
            ..
        })
    ));
    let p = ImmParams::<2, 2>::new([1.0, 10.0], 1e-4).unwrap();
    assert!(matches!(
        p.with_mode_time(0.0),
        Err(ParamError::NotPositive {
            name: "mode_time_s",
            ..
        })
    ));
    assert!(matches!(
        p.with_gate(0.2),
        Err(ParamError::OutOfRange {
            name: "gate_probability",
            ..
        })
    ));
    assert!(matches!(
        ImmParams::<2, 2>::from_noise(0.01, [2.0, 60.0], 100.0),
        Err(ParamError::OutOfRange {
            name: "motion_bandwidth_hz",
            ..
        })
    ));
}
