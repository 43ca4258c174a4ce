//! The `online_ppca` stage: causal, online equal to offline bit for bit, denoises and fills, in any units, with
//! its configuration errors named.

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
