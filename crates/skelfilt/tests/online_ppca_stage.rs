//! The `online_ppca` stage: causal, online equal to offline bit for bit, denoises and fills, in any units, with
//! its configuration errors named; with `innovations = true`, fills gaps of clean data better than a
//! constant-velocity extrapolation.

use skelfilt::metrics::mpjpe;
use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::{Lookahead, Pipeline};
use skelfilt::synth::walking_default;
use skelfilt::{Provenance, Units};

#[path = "common/online.rs"]
mod online;
use online::online_equals_offline;

const KALMAN: &str = "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 10\n\
                      gate_probability = 0.999\nper_coordinate = true\n";

#[test]
fn denoises_and_fills_causally_online_as_offline() {
    let pipe = Pipeline::from_toml("[[stage]]\nkind = \"online_ppca\"\n").expect("config");
    assert_eq!(pipe.lookahead(), Lookahead::Frames(0));
    let truth = walking_default();
    let input = corrupt(&truth, NoiseKind::Mke, &NoiseParams::default(), 3);
    let out = pipe.run_offline(&input).expect("run");
    let (before, after) = (mpjpe(&input, &truth), mpjpe(&out.motion, &truth));
    assert!(after < 0.7 * before, "MPJPE {after} mm after, {before} mm before");
    // Missing coordinates after the warm-up (20 frames) are filled; before it they stay missing.
    let w = input.points() * 3;
    for (i, v) in input.positions().iter().enumerate() {
        let (frame, flag) = (i / w, out.motion.provenance()[i]);
        if v.is_nan() {
            let want = if frame < 20 {
                Provenance::Missing
            } else {
                Provenance::Filled
            };
            assert_eq!(flag, want, "frame {frame} value {i}");
            assert_eq!(out.motion.positions()[i].is_nan(), frame < 20);
        } else if frame >= 20 {
            assert!(
                matches!(flag, Provenance::Filtered | Provenance::Rejected),
                "frame {frame} value {i}: {flag:?}"
            );
        }
    }
    online_equals_offline(&pipe, &input, &out.motion);
}

#[test]
fn before_a_kalman_filter_it_beats_the_filter_alone() {
    let truth = walking_default();
    let input = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 5);
    let alone = Pipeline::from_toml(KALMAN).expect("config");
    let both =
        Pipeline::from_toml(&format!("[[stage]]\nkind = \"online_ppca\"\n\n{KALMAN}")).expect("config");
    assert_eq!(both.lookahead(), Lookahead::Frames(0));
    let e_alone = mpjpe(&alone.run_offline(&input).expect("run").motion, &truth);
    let out = both.run_offline(&input).expect("run");
    let e_both = mpjpe(&out.motion, &truth);
    assert!(
        e_both < 0.85 * e_alone,
        "PPCA + Kalman {e_both} mm, Kalman alone {e_alone} mm"
    );
    online_equals_offline(&both, &input, &out.motion);
}

#[test]
fn data_in_millimetres_give_the_same_estimate() {
    let truth = walking_default();
    let input = corrupt(&truth, NoiseKind::Mke, &NoiseParams::default(), 8);
    let pipe = Pipeline::from_toml("[[stage]]\nkind = \"online_ppca\"\n").expect("config");
    let metres = pipe.run_offline(&input.to_units(Units::M)).expect("run").motion;
    let mm = pipe.run_offline(&input.to_units(Units::Mm)).expect("run").motion;
    let mm = mm.to_units(Units::M);
    assert_eq!(metres.provenance(), mm.provenance());
    for (i, (a, b)) in metres.positions().iter().zip(mm.positions()).enumerate() {
        assert_eq!(a.is_nan(), b.is_nan(), "value {i}");
        assert!(
            a.is_nan() || (a - b).abs() < 1e-9,
            "value {i}: {a} m against {b} m"
        );
    }
}

#[test]
fn configuration_errors_are_named() {
    let err = Pipeline::from_toml("[[stage]]\nkind = \"online_ppca\"\noutlier = 3\n").unwrap_err();
    assert!(err.to_string().contains("outlier"), "{err}");
    let input = walking_default();
    for (key, value) in [
        ("noise_floor", "-0.001"),
        ("outliers", "0"),
        ("mismatch", "0.5"),
        ("max_rejected", "1.5"),
        ("warm_up", "1"),
        ("memory", "0"),
        ("refresh", "0"),
        ("max_gap", "5"),
    ] {
        let pipe = Pipeline::from_toml(&format!("[[stage]]\nkind = \"online_ppca\"\n{key} = {value}\n"))
            .expect("config parses");
        let err = pipe.run_offline(&input).unwrap_err().to_string();
        assert!(err.contains(key), "{key} = {value}: {err}");
    }
    let point = &input.names()[0];
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"online_ppca\"\n[stage.points.{point}]\nkind = \"online_ppca\"\n"
    ));
    if let Ok(pipe) = pipe {
        let err = pipe.run_offline(&input).unwrap_err().to_string();
        assert!(err.contains("per-point overrides"), "{err}");
    }
}

const INNOVATIONS: &str = "[[stage]]\nkind = \"online_ppca\"\ninnovations = true\nnoise_floor = 1e-6\n\
                           outliers = inf\nmismatch = inf\n";

/// The catalogue's `kalman_fill`: measurements pass through, gaps are a constant-velocity extrapolation.
const KALMAN_FILL: &str = "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.0001\n\
                           process_noise = 100\npass_through = true\n";

#[test]
fn innovations_fill_gaps_of_clean_data_from_the_other_points() {
    let pipe = Pipeline::from_toml(INNOVATIONS).expect("config");
    assert_eq!(pipe.lookahead(), Lookahead::Frames(0));
    let truth = walking_default();
    let input = corrupt(&truth, NoiseKind::Mk, &NoiseParams::default(), 7);
    let out = pipe.run_offline(&input).expect("run");
    let extrapolated = Pipeline::from_toml(KALMAN_FILL)
        .expect("config")
        .run_offline(&input)
        .expect("run");
    let (e_fill, e_extrapolated) = (mpjpe(&out.motion, &truth), mpjpe(&extrapolated.motion, &truth));
    assert!(
        e_fill < 0.8 * e_extrapolated,
        "MPJPE {e_fill} mm filled, {e_extrapolated} mm extrapolated"
    );
    // Measured values pass through bit for bit; every gap is filled: by the extrapolation alone until the model
    // has its 20 frames of innovations (`warm_up`; frame 0 has none, and a frame counts once each coordinate has
    // been measured), then from the model.
    let w = input.points() * 3;
    let first_model = (0..input.frames())
        .find(|&f| out.motion.provenance()[f * w..(f + 1) * w].contains(&Provenance::Filled))
        .expect("a model");
    assert!(
        (21..=30).contains(&first_model),
        "first model at frame {first_model}"
    );
    for (i, (&z, &y)) in input.positions().iter().zip(out.motion.positions()).enumerate() {
        let (frame, flag) = (i / w, out.motion.provenance()[i]);
        if z.is_nan() {
            assert!(y.is_finite(), "frame {frame} value {i} not filled");
            let want = if frame < first_model {
                Provenance::Predicted
            } else {
                Provenance::Filled
            };
            assert_eq!(flag, want, "frame {frame} value {i}");
        } else {
            assert_eq!(y.to_bits(), z.to_bits(), "frame {frame} value {i}");
            assert_eq!(flag, Provenance::Measured);
        }
    }
    online_equals_offline(&pipe, &input, &out.motion);
}

#[test]
fn innovations_stop_filling_after_max_gap() {
    let pipe = Pipeline::from_toml(&format!("{INNOVATIONS}max_gap = 5\n")).expect("config");
    let truth = walking_default();
    let mut input = truth.clone();
    let w = input.points() * 3;
    // Point 2's x missing for frames 40..70, measured again from frame 70.
    let gap = 40..70;
    for f in gap.clone() {
        input.positions_mut()[f * w + 6] = f64::NAN;
    }
    let out = pipe.run_offline(&input).expect("run");
    for f in gap {
        let (v, flag) = (
            out.motion.positions()[f * w + 6],
            out.motion.provenance()[f * w + 6],
        );
        if f < 45 {
            assert_eq!(flag, Provenance::Filled, "frame {f}");
            let err = (v - truth.positions()[f * w + 6]).abs();
            assert!(err < 0.01, "frame {f}: {err} m from the truth");
        } else {
            assert_eq!(flag, Provenance::Missing, "frame {f}");
            assert!(v.is_nan(), "frame {f}");
        }
    }
    assert_eq!(
        out.motion.positions()[70 * w + 6].to_bits(),
        truth.positions()[70 * w + 6].to_bits()
    );
    assert_eq!(out.motion.provenance()[70 * w + 6], Provenance::Measured);
}
