//! The `imm` stage (interacting multiple models per coordinate): the pipeline runs the filter of
//! `skelfilt-filters` bit for bit, online as offline; it beats the single-model Kalman filter of the eval
//! catalogue on a 50 Hz recording under the survey's jitter, and its rigid-pair feedback helps further; with
//! `lag` it is the fixed-lag smoother, bit for bit, and beats the Kalman fixed-lag smoother; the outlier keys
//! reach the filter; with `offline = true` it is the offline smoother, bit for bit, and offline; bad keys are
//! errors naming the stage, the key and the point.

use std::path::{Path, PathBuf};

use skelfilt::Motion;
use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt_filters::kalman::{Imm, ImmFixedLag, ImmParams, imm_smooth};
use skelfilt_filters::{PointFilter, Provenance};

#[path = "common/rigid.rs"]
mod rigid;

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// The tennis serve, recorded at 50 Hz (the rate of the survey's Human3.6M rows), in metres.
fn tennis_serve() -> Motion {
    let path = data_dir().join("clean/ktk_tennis_serve.c3d");
    skelfilt::io::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_units(skelfilt::Units::M)
}

/// `config` run offline over `noisy`.
fn run(config: &str, noisy: &Motion) -> Motion {
    Pipeline::from_toml(config)
        .unwrap()
        .run_offline(noisy)
        .unwrap()
        .motion
}

fn mpjpe(a: &Motion, b: &Motion) -> f64 {
    skelfilt::metrics::score(a, b).overall.mpjpe_mm
}

#[test]
fn the_stage_runs_the_filter_bit_for_bit_online_and_offline() {
    // Millimetres: the stage converts measurement_std (metres) to the data's units.
    let (truth, _) = rigid::rigid_segments(0.0, 11);
    let noisy = corrupt(&truth, NoiseKind::Hej, &NoiseParams::default(), 12);
    let pipe = Pipeline::from_toml(
        "[[stage]]\nkind = \"imm\"\nmeasurement_std = 0.058\nbandwidths_hz = [2, 10]\nmode_time_s = 1.5\n",
    )
    .unwrap();
    assert_eq!(pipe.lookahead_frames(), Some(0));
    let out = pipe.run_offline(&noisy).unwrap().motion;
    let params = ImmParams::<2, 2>::from_noise(58.0, [2.0, 10.0], 100.0)
        .unwrap()
        .with_mode_time(1.5)
        .unwrap()
        .with_gate(0.999)
        .unwrap();
    let mut filters = vec![Imm::new(params); noisy.points()];
    let mut rejected = 0;
    for t in 0..noisy.frames() {
        for (j, f) in filters.iter_mut().enumerate() {
            let z = [noisy.get(t, j, 0), noisy.get(t, j, 1), noisy.get(t, j, 2)];
            let s = f.step(noisy.timestamps_ns()[t], z, 1.0);
            for a in 0..3 {
                assert_eq!(
                    s.xyz[a].to_bits(),
                    out.get(t, j, a).to_bits(),
                    "frame {t} point {j}"
                );
                assert_eq!(
                    f.axis_flags()[a],
                    out.provenance()[(t * noisy.points() + j) * 3 + a]
                );
            }
            rejected += f
                .axis_flags()
                .iter()
                .filter(|&&p| p == Provenance::Rejected)
                .count();
        }
    }
    assert!(
        rejected > 100,
        "the high-error jitter is gated: {rejected} rejections"
    );
    let layout = StreamLayout::of(&noisy).unwrap();
    let mut online = pipe.online(&layout).unwrap();
    for t in 0..noisy.frames() {
        let (values, _) = online.update(noisy.timestamps_ns()[t], noisy.frame(t), None);
        assert_eq!(values, out.frame(t), "frame {t}");
    }
}

const KALMAN_CV: &str =
    "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n";
const IMM: &str = "[[stage]]\nkind = \"imm\"\nmeasurement_std = 0.058\nbandwidths_hz = [2, 10]\n";

#[test]
fn beats_the_single_model_kalman_at_the_survey_rate_and_feedback_helps() {
    let truth = tennis_serve();
    for (kind, seed) in [(NoiseKind::Lej, 1), (NoiseKind::Mke, 2)] {
        let noisy = corrupt(&truth, kind, &NoiseParams::default(), seed);
        let kalman = mpjpe(&run(KALMAN_CV, &noisy), &truth);
        let imm = mpjpe(&run(IMM, &noisy), &truth);
        let feedback = mpjpe(
            &run(&format!("{IMM}constrain = {{ discover = \"1 s\" }}\n"), &noisy),
            &truth,
        );
        eprintln!(
            "{kind:?}: kalman_cv {kalman:.2} mm, imm {imm:.2} mm, imm + rigid feedback {feedback:.2} mm"
        );
        // Measured with these seeds: LEJ 61.35 / 49.37 / 43.17 mm, MKE 65.22 / 52.61 / 44.77 mm.
        assert!(imm < 0.9 * kalman, "{kind:?}: imm {imm} vs kalman {kalman}");
        assert!(feedback < imm, "{kind:?}: feedback {feedback} vs imm {imm}");
    }
}

#[test]
fn bad_keys_are_errors_naming_the_stage_the_key_and_the_point() {
    for (config, words) in [
        (
            "bandwidths_hz = [5]\n",
            &["imm", "bandwidths_hz", "two or three"][..],
        ),
        ("bandwidths_hz = [1, 2, 3, 4]\n", &["imm", "bandwidths_hz"][..]),
        ("order = 3\n", &["imm", "order"][..]),
        ("mode_time_s = 0\n", &["imm", "mode_time_s"][..]),
        ("gate_probability = 1.5\n", &["imm", "gate_probability"][..]),
        ("bandwidths_hz = [2, 80]\n", &["imm", "motion_bandwidth_hz"][..]),
        ("bandwidth_hz = 2\n", &["bandwidth_hz"][..]),
        ("lag = 31\n", &["imm", "lag"][..]),
        ("outlier_probability = 0.7\n", &["imm", "outlier_probability"][..]),
        (
            "outlier_probability = -0.1\n",
            &["imm", "outlier_probability"][..],
        ),
        (
            "outlier_probability = 0.1\noutlier_std = -1\n",
            &["imm", "outlier_std"][..],
        ),
        ("lag = 10\nconstrain = {}\n", &["imm", "constrain", "bones"][..]),
        ("offline = true\nlag = 5\n", &["imm", "offline", "lag"][..]),
        (
            "offline = true\nconstrain = {}\n",
            &["imm", "offline", "constrain"][..],
        ),
        (
            "[stage.points.p4]\noffline = true\n",
            &["imm", "p4", "offline", "every point"][..],
        ),
        (
            "offline = true\n[stage.points.p4]\noffline = false\n",
            &["imm", "p4", "offline", "every point"][..],
        ),
        (
            "lag = 10\n[stage.points.p2]\nlag = 5\n",
            &["imm", "p2", "lag", "every point"][..],
        ),
        (
            "[stage.points.p3]\nbandwidths_hz = [1, 5, 20]\n",
            &["imm", "p3", "bandwidths_hz", "every point"][..],
        ),
    ] {
        let text = format!("[[stage]]\nkind = \"imm\"\n{config}");
        let layout = StreamLayout::new(
            (0..6).map(|j| format!("p{j}")).collect(),
            100.0,
            skelfilt::Units::M,
        );
        // An offline-only stage is built (and its keys checked) by an offline run.
        let names = (0..6).map(|j| format!("p{j}")).collect();
        let motion = Motion::from_rate(vec![0.0; 10 * 18], 10, names, skelfilt::Units::M, 100.0).unwrap();
        let message = match Pipeline::from_toml(&text) {
            Err(e) => e.to_string(),
            Ok(p) if p.lookahead_frames().is_none() => match p.run_offline(&motion) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("{config}: accepted"),
            },
            Ok(p) => match p.online(&layout) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("{config}: accepted"),
            },
        };
        for w in words {
            assert!(message.contains(w), "{config}: {message}");
        }
    }
}

const IMM_LAG: &str = "[[stage]]\nkind = \"imm\"\nmeasurement_std = 0.058\nbandwidths_hz = [2, 10]\nlag = 12\n\
     outlier_probability = 0.02\n";

#[test]
fn with_a_lag_the_stage_runs_the_fixed_lag_smoother_bit_for_bit() {
    let (truth, _) = rigid::rigid_segments(0.0, 11);
    let noisy = corrupt(&truth, NoiseKind::Hej, &NoiseParams::default(), 13);
    let pipe = Pipeline::from_toml(IMM_LAG).unwrap();
    assert_eq!(pipe.lookahead_frames(), Some(12));
    let out = pipe.run_offline(&noisy).unwrap().motion;
    // Millimetres: measurement_std and the outlier std (5 x measurement_std by default) in the data's units.
    let params = ImmParams::<2, 2>::from_noise(58.0, [2.0, 10.0], 100.0)
        .unwrap()
        .with_gate(0.999)
        .unwrap()
        .with_outliers(0.02, 5.0 * 0.058 / 0.001)
        .unwrap();
    let mut filters = vec![ImmFixedLag::<2, 2, 31>::new(params, 12).unwrap(); noisy.points()];
    let frames = noisy.frames();
    let step_ns = noisy.timestamps_ns()[1] - noisy.timestamps_ns()[0];
    let mut compared = 0;
    // Offline, the stage is stepped 12 missing frames past the end so the last frames get their output.
    for s in 0..frames + 12 {
        for (j, f) in filters.iter_mut().enumerate() {
            let (t_ns, z) = if s < frames {
                (
                    noisy.timestamps_ns()[s],
                    [noisy.get(s, j, 0), noisy.get(s, j, 1), noisy.get(s, j, 2)],
                )
            } else {
                (
                    noisy.timestamps_ns()[frames - 1] + step_ns * i64::try_from(s + 1 - frames).unwrap(),
                    [f64::NAN; 3],
                )
            };
            let r = f.step(t_ns, z, 1.0);
            if s < 12 {
                continue;
            }
            let t = s - 12;
            for a in 0..3 {
                assert_eq!(
                    r.xyz[a].to_bits(),
                    out.get(t, j, a).to_bits(),
                    "frame {t} point {j}"
                );
            }
            compared += 1;
        }
    }
    assert_eq!(compared, frames * noisy.points());
    let layout = StreamLayout::of(&noisy).unwrap();
    let mut online = pipe.online(&layout).unwrap();
    let mut emitted = 0;
    for t in 0..frames {
        let (values, _) = online.update(noisy.timestamps_ns()[t], noisy.frame(t), None);
        if t >= 12 {
            assert_eq!(values, out.frame(t - 12), "frame {t}");
            emitted += 1;
        }
    }
    assert_eq!(emitted, frames - 12);
}

#[test]
fn offline_the_stage_runs_the_offline_smoother_bit_for_bit() {
    let (truth, _) = rigid::rigid_segments(0.0, 11);
    let mut noisy = corrupt(&truth, NoiseKind::Hej, &NoiseParams::default(), 14);
    noisy.positions_mut()[3 * 40 + 1] = f64::NAN;
    let config = "[[stage]]\nkind = \"imm\"\nmeasurement_std = 0.058\nbandwidths_hz = [2, 10]\noffline = true\n\
                  outlier_probability = 0.02\ngate = false\n";
    let pipe = Pipeline::from_toml(config).unwrap();
    assert_eq!(pipe.lookahead_frames(), None);
    let layout = StreamLayout::of(&noisy).unwrap();
    let message = pipe
        .online(&layout)
        .map(|_| ())
        .expect_err("offline only")
        .to_string();
    assert!(
        message.contains("offline") && message.contains("lag"),
        "{message}"
    );
    let out = run(config, &noisy);
    let params = ImmParams::<2, 2>::from_noise(58.0, [2.0, 10.0], 100.0)
        .unwrap()
        .with_outliers(0.02, 5.0 * 0.058 / 0.001)
        .unwrap();
    let (frames, points) = (noisy.frames(), noisy.points());
    let mut flagged = [0usize; 2];
    for j in 0..points {
        let xyz: Vec<[f64; 3]> = (0..frames)
            .map(|t| [noisy.get(t, j, 0), noisy.get(t, j, 1), noisy.get(t, j, 2)])
            .collect();
        let s = imm_smooth(&params, noisy.timestamps_ns(), &xyz, None).unwrap();
        for t in 0..frames {
            for a in 0..3 {
                assert_eq!(
                    s.positions[t][a].to_bits(),
                    out.get(t, j, a).to_bits(),
                    "frame {t} point {j}"
                );
                let flag = out.provenance()[(t * points + j) * 3 + a];
                assert_eq!(flag, s.axis_flags[t][a], "frame {t} point {j} axis {a}");
                flagged[usize::from(flag == Provenance::Predicted)] += 1;
            }
        }
    }
    // The missing coordinate was bridged and flagged alone (the point's other coordinates are filtered).
    assert_eq!(out.provenance()[3 * 40 + 1], Provenance::Filled);
    assert_eq!(out.provenance()[3 * 40], Provenance::Filtered);
    assert!(out.get(40 / points, 40 % points, 1).is_finite());
    assert!(flagged[0] > 0);
}

#[test]
fn the_smoother_beats_the_kalman_fixed_lag_smoother_at_the_survey_rate() {
    let truth = tennis_serve();
    let fixed_lag = "[[stage]]\nkind = \"fixed_lag\"\nlag = 20\norder = 1\nmeasurement_std = 0.058\n\
                     bandwidth_hz = 8\ngate_probability = 0.999\nper_coordinate = true\n";
    let imm = format!("{IMM}lag = 20\n");
    for (kind, seed) in [(NoiseKind::Lej, 3), (NoiseKind::Hej, 4)] {
        let noisy = corrupt(&truth, kind, &NoiseParams::default(), seed);
        let kalman = mpjpe(&run(fixed_lag, &noisy), &truth);
        let plain = mpjpe(&run(&imm, &noisy), &truth);
        let mixed = mpjpe(
            &run(&format!("{imm}outlier_probability = 0.02\n"), &noisy),
            &truth,
        );
        eprintln!(
            "{kind:?}: fixed_lag {kalman:.2} mm, imm lag 20 {plain:.2} mm, with outliers {mixed:.2} mm"
        );
        // Measured with these seeds: LEJ 35.36 / 27.63 / 27.85 mm, HEJ 46.50 / 42.40 / 32.66 mm.
        if kind == NoiseKind::Lej {
            assert!(plain < 0.9 * kalman, "LEJ: imm {plain} vs fixed_lag {kalman}");
        } else {
            assert!(plain < kalman, "HEJ: imm {plain} vs fixed_lag {kalman}");
            assert!(mixed < 0.85 * plain, "HEJ: with outliers {mixed} vs {plain}");
        }
    }
}
