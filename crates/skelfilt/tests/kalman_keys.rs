//! The Kalman filter keys ([`KalmanKeys`]) flattened into the `kalman`, `rts`, `fixed_lag` and `kalman_de`
//! stages: they parse the same everywhere, unknown keys are still rejected by name, and `adaptive_noise`
//! learns the measurement noise in a pipeline.

use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::{FrameSpan, KalmanKeys, Pipeline, StageConfig};
use skelfilt::synth::walking_default;

const KINDS: [&str; 4] = ["kalman", "rts", "fixed_lag", "kalman_de"];

const ALL_KEYS: &str = "order = 2\nmeasurement_std = 0.03\nbandwidth_hz = 5\ngate_probability = 0.99\n\
    huber = false\nmax_rejections = 3\nmax_gap = 7\nper_coordinate = true\npartial = false\n\
    adaptive_noise = { forgetting = 0.995, warmup = 5, max_std = 0.2 }\n";

/// The Kalman keys of the only stage of `src`.
fn keys(src: &str) -> KalmanKeys {
    let p = Pipeline::from_toml(src).unwrap_or_else(|e| panic!("{src}: {e}"));
    match &p.config().stages[0].config {
        StageConfig::Kalman(c) | StageConfig::Rts(c) => c.filter.clone(),
        StageConfig::FixedLag(c) => c.filter.clone(),
        StageConfig::KalmanDe(c) => c.filter.clone(),
        other => panic!("not a Kalman stage: {other:?}"),
    }
}

#[test]
fn the_kalman_keys_parse_the_same_in_every_kalman_stage() {
    let defaults = KalmanKeys::default();
    for kind in KINDS {
        assert_eq!(
            keys(&format!("[[stage]]\nkind = \"{kind}\"\n")),
            defaults,
            "{kind}"
        );
        let k = keys(&format!("[[stage]]\nkind = \"{kind}\"\n{ALL_KEYS}"));
        assert_eq!(k.order, 2, "{kind}");
        assert!((k.measurement_std - 0.03).abs() < 1e-15, "{kind}");
        assert!((k.bandwidth_hz - 5.0).abs() < 1e-15, "{kind}");
        assert_eq!(k.gate_probability, Some(0.99), "{kind}");
        assert!(!k.huber && k.per_coordinate && !k.partial, "{kind}");
        assert_eq!(k.max_rejections, 3, "{kind}");
        assert_eq!(k.max_gap, Some(FrameSpan::Frames(7)), "{kind}");
        let a = k.adaptive_noise.expect(kind);
        assert!((a.forgetting - 0.995).abs() < 1e-15 && a.warmup == 5, "{kind}");
        assert_eq!((a.min_std, a.max_std), (None, Some(0.2)), "{kind}");
    }
    // The stage's own keys next to the flattened ones.
    let p = Pipeline::from_toml("[[stage]]\nkind = \"fixed_lag\"\nlag = 7\norder = 0\n").unwrap();
    let StageConfig::FixedLag(f) = &p.config().stages[0].config else {
        panic!("fixed_lag")
    };
    assert_eq!((f.lag, f.filter.order), (7, 0));
    let p = Pipeline::from_toml("[[stage]]\nkind = \"kalman_de\"\npopulation = 9\nmeasurement_std = 0.02\n")
        .unwrap();
    let StageConfig::KalmanDe(d) = &p.config().stages[0].config else {
        panic!("kalman_de")
    };
    assert_eq!(d.population, 9);
    assert!((d.filter.measurement_std - 0.02).abs() < 1e-15);
}

#[test]
fn unknown_keys_are_rejected_by_name_in_every_kalman_stage() {
    for kind in KINDS {
        for key in ["measurement_sd", "bandwith_hz", "lags"] {
            let src = format!("[[stage]]\nkind = \"{kind}\"\norder = 1\n{key} = 1\n");
            let err = Pipeline::from_toml(&src).expect_err(kind).to_string();
            assert!(err.contains(key), "{kind}: {err}");
        }
        let src = format!("[[stage]]\nkind = \"{kind}\"\nadaptive_noise = {{ forgeting = 0.9 }}\n");
        let err = Pipeline::from_toml(&src).expect_err(kind).to_string();
        assert!(err.contains("forgeting"), "{kind}: {err}");
    }
    // Keys of one stage are unknown in another.
    for (kind, key) in [
        ("fixed_lag", "pass_through"),
        ("kalman_de", "lag"),
        ("kalman", "population"),
    ] {
        let src = format!("[[stage]]\nkind = \"{kind}\"\n{key} = 1\n");
        let err = Pipeline::from_toml(&src).expect_err(kind).to_string();
        assert!(err.contains(key), "{kind}: {err}");
    }
    // A per-point override with a typo is rejected too.
    let src = "[[stage]]\nkind = \"kalman\"\n[stage.points.LWRIST]\nmeasurment_std = 0.1\n";
    let err = Pipeline::from_toml(src).expect_err("override").to_string();
    assert!(err.contains("measurment_std"), "{err}");
}

#[test]
fn a_bad_adaptive_noise_value_names_the_key() {
    let noisy = corrupt(&walking_default(), NoiseKind::Lej, &NoiseParams::default(), 1);
    for (table, key) in [
        ("forgetting = 1.5", "forgetting"),
        ("max_std = -1", "max_std"),
        ("min_std = 0.5, max_std = 0.1", "max_variance"),
    ] {
        let src = format!("[[stage]]\nkind = \"kalman\"\nadaptive_noise = {{ {table} }}\n");
        let p = Pipeline::from_toml(&src).unwrap();
        let err = p.run_offline(&noisy).expect_err(key).to_string();
        assert!(err.contains(key), "{err}");
    }
}

#[test]
fn adaptive_noise_recovers_from_a_measurement_std_ten_times_too_large() {
    // 30 s: the first 2 s (the estimate's memory) weigh little against the steady state.
    let truth = skelfilt::synth::walking(&skelfilt::synth::WalkParams {
        duration_s: 30.0,
        ..skelfilt::synth::WalkParams::default()
    });
    let noisy = corrupt(
        &truth,
        NoiseKind::Lej,
        &NoiseParams {
            jitter_mm: 30.0,
            ..NoiseParams::default()
        },
        5,
    );
    // Uniform jitter of +-30 mm: 17 mm standard deviation. The process noise is fixed; the configured noise is
    // right, or 10x too large or small, with and without adaptation. The adapted filter ends where it ends from
    // any start; it learns a little more than the jitter (the walk is not a constant-velocity motion, and the
    // model error shows in the innovations), so it does not quite reach the filter given the true noise.
    let run = |std: f64, adaptive: &str| {
        let src =
            format!("[[stage]]\nkind = \"kalman\"\nmeasurement_std = {std}\nprocess_noise = 0.3\n{adaptive}");
        let p = Pipeline::from_toml(&src).unwrap();
        skelfilt::metrics::mpjpe(&p.run_offline(&noisy).unwrap().motion, &truth)
    };
    let right = run(0.017, "");
    let wrong = run(0.17, "");
    let learned = run(0.17, "adaptive_noise = {}\n");
    let from_right = run(0.017, "adaptive_noise = {}\n");
    let from_small = run(0.0017, "adaptive_noise = {}\n");
    let all = format!(
        "right {right} wrong {wrong} learned {learned} from right {from_right} from small {from_small}"
    );
    assert!(learned < 0.5 * wrong, "{all}");
    assert!((learned / from_right - 1.0).abs() < 0.15, "{all}");
    assert!((from_small / from_right - 1.0).abs() < 0.1, "{all}");
    assert!(from_right < 1.3 * right, "{all}");
}

#[test]
fn adaptive_noise_with_a_bandwidth_keeps_it_and_fixes_the_gate() {
    // A gated filter told 10x too little noise rejects nearly everything; with `adaptive_noise` (and the
    // bandwidth kept) it learns the noise scale and filters like the one told the truth (58 mm: uniform
    // +-100 mm jitter).
    let truth = skelfilt::synth::walking(&skelfilt::synth::WalkParams {
        duration_s: 30.0,
        ..skelfilt::synth::WalkParams::default()
    });
    let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 6);
    let run = |std: f64, adaptive: &str| {
        let src = format!(
            "[[stage]]\nkind = \"kalman\"\nmeasurement_std = {std}\nbandwidth_hz = 8\ngate_probability = 0.999\n{adaptive}"
        );
        let p = Pipeline::from_toml(&src).unwrap();
        skelfilt::metrics::mpjpe(&p.run_offline(&noisy).unwrap().motion, &truth)
    };
    let right = run(0.058, "");
    let small = run(0.0058, "");
    let learned = run(0.0058, "adaptive_noise = {}\n");
    let learned_right = run(0.058, "adaptive_noise = {}\n");
    let all = format!("right {right} small {small} learned {learned} learned from right {learned_right}");
    assert!(small > 2.0 * right, "{all}");
    assert!(learned < 1.15 * right, "{all}");
    assert!(learned_right < 1.1 * right, "{all}");
}

#[test]
fn points_share_the_stage_filter_and_an_override_between_them_keeps_its_own() {
    use skelfilt::Units;
    use skelfilt::pipeline::StreamLayout;
    // Three points with the same input; the middle one overrides the measurement noise. The points without
    // an override get copies of one filter built from the stage's config (built once per stage); each must
    // run bit for bit like a filter built for it alone, and the override must not leak to the third.
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let names = |n: &[&str]| n.iter().map(|&s| s.to_owned()).collect::<Vec<_>>();
    for kind in ["kalman", "fixed_lag"] {
        let stage =
            |std: f64| format!("[[stage]]\nkind = \"{kind}\"\nmeasurement_std = {std}\nbandwidth_hz = 6\n");
        let shared = Pipeline::from_toml(&format!(
            "{}[stage.points.b]\nmeasurement_std = 0.2\n",
            stage(0.01)
        ))
        .unwrap();
        let mut three = shared
            .online(&StreamLayout::new(names(&["a", "b", "c"]), 100.0, Units::M))
            .unwrap();
        let mut one = Pipeline::from_toml(&stage(0.01))
            .unwrap()
            .online(&StreamLayout::new(names(&["a"]), 100.0, Units::M))
            .unwrap();
        let mut one_b = Pipeline::from_toml(&stage(0.2))
            .unwrap()
            .online(&StreamLayout::new(names(&["b"]), 100.0, Units::M))
            .unwrap();
        let mut differs = 0;
        for k in 0..300_i32 {
            let t_ns = i64::from(k) * 10_000_000;
            let phase = f64::from(k) * 0.05;
            // Deterministic "noise": a fast oscillation on top of a slow one.
            let p = [phase.sin() + 0.03 * (7.3 * phase).sin(), phase.cos(), 0.1 * phase];
            let frame: Vec<f64> = p.iter().chain(&p).chain(&p).copied().collect();
            let out = bits(three.update(t_ns, &frame, None).0);
            let a = bits(one.update(t_ns, &p, None).0);
            assert_eq!(
                out[0..3],
                a,
                "{kind}, frame {k}: point a runs like a filter of its own"
            );
            assert_eq!(
                out[6..9],
                a,
                "{kind}, frame {k}: point c has the stage's filter, not b's override"
            );
            let b = bits(one_b.update(t_ns, &p, None).0);
            assert_eq!(out[3..6], b, "{kind}, frame {k}: point b runs its override");
            differs += usize::from(out[3..6] != out[0..3]);
        }
        assert!(
            differs > 150,
            "{kind}: the override changes point b's output ({differs} of 300 frames)"
        );
    }
}
