//! The learned pipeline stages `lowdim_kalman` and `dictionary`: model files, layout checks, units, online
//! and offline runs, flags.

use std::path::PathBuf;

use skelfilt::metrics::mpjpe;
use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::{
    Components, DictionaryModelParams, KsvdParams, Lookahead, LowDimParams, Pipeline, PipelineError,
    StreamLayout, train_dictionary, train_lowdim_kalman,
};
use skelfilt::synth::walking_default;
use skelfilt::{Motion, Provenance, Units};

#[path = "common/online.rs"]
mod online;
use online::online_equals_offline;

/// A model file for this test, written once per call.
fn model_path(test: &str, kind: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skelfilt-learned-stages-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(format!("{test}-{kind}.json"))
}

fn lowdim_model(test: &str) -> String {
    let model = train_lowdim_kalman(
        &[walking_default()],
        &LowDimParams {
            components: Components::Energy(0.9999),
            ..LowDimParams::default()
        },
    )
    .expect("train");
    let path = model_path(test, "lowdim");
    std::fs::write(&path, model.to_json().expect("json")).expect("write");
    path.display().to_string()
}

fn dictionary_model(test: &str) -> String {
    let model = train_dictionary(
        &[walking_default()],
        &DictionaryModelParams {
            ksvd: KsvdParams {
                atoms: 24,
                sparsity: 4,
                iterations: 8,
                seed: 3,
                centre: true,
            },
            translation: true,
        },
    )
    .expect("train");
    let path = model_path(test, "dictionary");
    std::fs::write(&path, model.to_json().expect("json")).expect("write");
    path.display().to_string()
}

/// The default walk with 10 % of its coordinates missing and 5 mm of uniform jitter.
fn noisy() -> Motion {
    let params = NoiseParams {
        jitter_mm: 5.0,
        ..NoiseParams::default()
    };
    corrupt(&walking_default(), NoiseKind::Mke, &params, 11)
}

#[test]
fn lowdim_kalman_causal_fills_and_denoises_online_as_offline() {
    let model = lowdim_model("causal");
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\nmeasurement_std = 0.003\n"
    ))
    .expect("config");
    assert_eq!(pipe.lookahead(), Lookahead::Frames(0));
    let input = noisy();
    let out = pipe.run_offline(&input).expect("run");
    let truth = walking_default();
    let (before, after) = (mpjpe(&input, &truth), mpjpe(&out.motion, &truth));
    assert!(after < 0.7 * before, "MPJPE {after} mm after, {before} mm before");
    assert_eq!(out.report.count(Provenance::Missing), 0);
    let filled = out.report.count(Provenance::Filled);
    assert_eq!(filled, input.positions().iter().filter(|v| v.is_nan()).count());
    online_equals_offline(&pipe, &input, &out.motion);
}

#[test]
fn lowdim_kalman_smooth_is_offline_and_better_than_causal() {
    let model = lowdim_model("smooth");
    let causal = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\nmeasurement_std = 0.003\n"
    ))
    .expect("config");
    let smooth = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\nmeasurement_std = 0.003\nsmooth = true\n"
    ))
    .expect("config");
    assert!(matches!(smooth.lookahead(), Lookahead::Offline { .. }));
    let input = noisy();
    let err = smooth
        .online(&StreamLayout::of(&input).expect("layout"))
        .unwrap_err();
    assert!(matches!(err, PipelineError::OfflineOnly { .. }), "{err}");
    assert!(err.to_string().contains("smooth = false"), "{err}");
    let truth = walking_default();
    let e_causal = mpjpe(&causal.run_offline(&input).expect("run").motion, &truth);
    let e_smooth = mpjpe(&smooth.run_offline(&input).expect("run").motion, &truth);
    assert!(
        e_smooth < 0.9 * e_causal,
        "smoothed {e_smooth} mm, causal {e_causal} mm"
    );
}

#[test]
fn models_in_metres_apply_to_data_in_millimetres() {
    let model = lowdim_model("units");
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\nmeasurement_std = 0.003\n"
    ))
    .expect("config");
    let input = noisy();
    let metres = pipe.run_offline(&input).expect("run").motion;
    let mm = pipe.run_offline(&input.to_units(Units::Mm)).expect("run").motion;
    assert_eq!(mm.units(), Units::Mm);
    for (a, b) in metres.positions().iter().zip(mm.positions()) {
        assert!((a * 1000.0 - b).abs() < 1e-6, "{a} m vs {b} mm");
    }
}

#[test]
fn a_layout_mismatch_names_the_expected_and_found_points() {
    let model = lowdim_model("layout");
    let input = noisy();
    let mut names = input.names().to_vec();
    names[3] = "elbow_sinister".to_owned();
    let renamed = Motion::from_rate(
        input.positions().to_vec(),
        input.frames(),
        names,
        Units::M,
        input.effective_rate().expect("rate"),
    )
    .expect("motion");
    for kind in ["lowdim_kalman", "dictionary"] {
        let path = if kind == "dictionary" {
            dictionary_model("layout")
        } else {
            model.clone()
        };
        let pipe = Pipeline::from_toml(&format!("[[stage]]\nkind = \"{kind}\"\nmodel = \"{path}\"\n"))
            .expect("config");
        let err = pipe.run_offline(&renamed).unwrap_err().to_string();
        assert!(err.contains("different point layout"), "{err}");
        assert!(
            err.contains(&input.names()[3]) && err.contains("elbow_sinister"),
            "{err}"
        );
    }
    let pipe =
        Pipeline::from_toml("[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"/nonexistent/model.json\"\n")
            .expect("config");
    let err = pipe.run_offline(&input).unwrap_err().to_string();
    assert!(err.contains("/nonexistent/model.json"), "{err}");
    let dict = dictionary_model("wrong-kind");
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{dict}\"\n"
    ))
    .expect("config");
    let err = pipe.run_offline(&input).unwrap_err().to_string();
    assert!(err.contains("skelfilt.dictionary.v1"), "{err}");
}

#[test]
fn config_errors_are_named() {
    let err = Pipeline::from_toml("[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"m.json\"\nsmoth = true\n")
        .unwrap_err();
    assert!(err.to_string().contains("smoth"), "{err}");
    let err = Pipeline::from_toml("[[stage]]\nkind = \"dictionary\"\n").unwrap_err();
    assert!(err.to_string().contains("model"), "{err}");
    let model = lowdim_model("overrides");
    let input = noisy();
    let point = &input.names()[0];
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\n[stage.points.{point}]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\n"
    ));
    if let Ok(pipe) = pipe {
        let err = pipe.run_offline(&input).unwrap_err().to_string();
        assert!(err.contains("per-point overrides"), "{err}");
    }
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\nmeasurement_std = -1.0\n"
    ))
    .expect("config");
    let err = pipe.run_offline(&input).unwrap_err().to_string();
    assert!(err.contains("measurement_std"), "{err}");
}

#[test]
fn dictionary_stage_fills_gaps_online_as_offline() {
    let model = dictionary_model("fills");
    let pipe = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"dictionary\"\nmodel = \"{model}\"\n"
    ))
    .expect("config");
    assert_eq!(pipe.lookahead(), Lookahead::Frames(0));
    let input = noisy();
    let out = pipe.run_offline(&input).expect("run");
    let truth = walking_default();
    let (before, after) = (mpjpe(&input, &truth), mpjpe(&out.motion, &truth));
    assert_eq!(out.report.count(Provenance::Missing), 0);
    assert!(
        after < 3.0 * before + 5.0,
        "MPJPE {after} mm after, {before} mm before"
    );
    online_equals_offline(&pipe, &input, &out.motion);
    let keep = Pipeline::from_toml(&format!(
        "[[stage]]\nkind = \"dictionary\"\nmodel = \"{model}\"\nkeep_observed = true\n"
    ))
    .expect("config");
    let kept = keep.run_offline(&input).expect("run").motion;
    for (a, b) in kept.positions().iter().zip(input.positions()) {
        if b.is_finite() {
            assert_eq!(a.to_bits(), b.to_bits());
        } else {
            assert!(a.is_finite());
        }
    }
}
