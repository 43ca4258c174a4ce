//! The `constrain` table of the `kalman` stage (estimate projection with feedback, Simon & Chia 2002): causal,
//! at least as accurate as the same filter followed by the online `bones` stage on a rigid-segment motion with
//! jitter, and bad keys are errors naming the key.

use skelfilt::Motion;
use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::{Pipeline, StreamLayout};

#[path = "common/rigid.rs"]
mod rigid;

/// The rigid-segment motion of `common/rigid.rs`, without jitter.
fn rigid_segments(seed: u64) -> Motion {
    rigid::rigid_segments(0.0, seed).0
}

const KALMAN: &str = "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n\
                      gate_probability = 0.999\nper_coordinate = true\n";

fn mpjpe(a: &Motion, b: &Motion) -> f64 {
    skelfilt::metrics::score(a, b).overall.mpjpe_mm
}

#[test]
fn feedback_is_causal_and_beats_projection_after_the_filter() {
    let truth = rigid_segments(5);
    let after = Pipeline::from_toml(&format!(
        "{KALMAN}\n[[stage]]\nkind = \"bones\"\npairs = \"auto\"\ndiscover = \"1 s\"\nlengths = \"running_median\"\n"
    ))
    .unwrap();
    let feedback = Pipeline::from_toml(&format!("{KALMAN}[stage.constrain]\ndiscover = \"1 s\"\n")).unwrap();
    assert_eq!(feedback.lookahead_frames(), Some(0));
    let late = |m: &Motion| m.slice_frames(200, 600);
    let (mut sum_after, mut sum_feedback) = (0.0, 0.0);
    for (kind, seed) in [(NoiseKind::Lej, 3), (NoiseKind::Hej, 4), (NoiseKind::Lej, 9)] {
        let noisy = corrupt(&truth, kind, &NoiseParams::default(), seed);
        let a = after.run_offline(&noisy).unwrap().motion;
        let b = feedback.run_offline(&noisy).unwrap().motion;
        let (ea, eb) = (mpjpe(&late(&a), &late(&truth)), mpjpe(&late(&b), &late(&truth)));
        eprintln!("{kind:?}: kalman + rigid {ea:.2} mm, kalman with rigid feedback {eb:.2} mm");
        // Before the pairs are found (1 s) both are the plain filter.
        assert_eq!(a.positions()[..99 * 36], b.positions()[..99 * 36]);
        sum_after += ea;
        sum_feedback += eb;
    }
    assert!(sum_feedback < sum_after, "{sum_feedback} vs {sum_after}");

    // Causal: changing the frames from 400 on leaves frames 0..400 as they were.
    let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 3);
    let mut changed = noisy.clone();
    for v in &mut changed.positions_mut()[400 * 36..] {
        *v += 200.0;
    }
    let layout = StreamLayout::of(&noisy).unwrap();
    let (mut one, mut two) = (
        feedback.online(&layout).unwrap(),
        feedback.online(&layout).unwrap(),
    );
    let whole = feedback.run_offline(&noisy).unwrap().motion;
    for t in 0..noisy.frames() {
        let t_ns = noisy.timestamps_ns()[t];
        let x = one.update(t_ns, noisy.frame(t), None).0.to_vec();
        let y = two.update(t_ns, changed.frame(t), None).0.to_vec();
        for (u, w) in x.iter().zip(whole.frame(t)) {
            assert!((u - w).abs() < 1e-9, "online and offline differ at frame {t}");
        }
        if t < 400 {
            assert_eq!(x, y, "frame {t} depends on later frames");
        } else if t == 400 {
            assert_ne!(x, y);
        }
    }
}

#[test]
fn velocity_shift_and_given_pairs_run() {
    let truth = rigid_segments(6);
    let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 4);
    let plain = Pipeline::from_toml(KALMAN)
        .unwrap()
        .run_offline(&noisy)
        .unwrap()
        .motion;
    for table in [
        "discover = 100\nvelocity = \"shift\"\n",
        "discover = 100\nlearn = \"output\"\nfeedback = 0.5\n",
        "pairs = \"given\"\ngiven_pairs = [[\"m0\", \"m1\"], [\"m1\", \"m2\"], [\"m2\", \"m0\"]]\n",
    ] {
        let p = Pipeline::from_toml(&format!("{KALMAN}[stage.constrain]\n{table}")).unwrap();
        let out = p.run_offline(&noisy).unwrap().motion;
        assert!(out.positions().iter().all(|v| v.is_finite()), "{table}");
        assert_ne!(out.positions(), plain.positions(), "{table}");
    }
}

/// Whether `word` occurs in `msg` as a whole word (not inside `relative_velocity`).
fn names_word(msg: &str, word: &str) -> bool {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    msg.match_indices(word)
        .any(|(i, _)| !msg[..i].ends_with(ident) && !msg[i + word.len()..].starts_with(ident))
}

#[test]
fn bad_constrain_keys_are_errors_naming_the_key() {
    let truth = rigid_segments(7).slice_frames(0, 200);
    for (bad, says) in [
        ("[stage.constrain]\nsweps = 3\n", "sweps"),
        ("[stage.constrain]\nvelocity = \"fast\"\n", "velocity"),
        ("[stage.constrain]\nfeedback = 1.5\n", "feedback"),
        ("[stage.constrain]\nweights = \"heavy\"\n", "weights"),
        ("[stage.constrain]\npartners = 0\n", "partners"),
        ("[stage.constrain]\npairs = \"given\"\n", "given_pairs"),
        (
            "[stage.constrain]\ngiven_pairs = [[\"m0\", \"m1\"]]\n",
            "given_pairs",
        ),
        ("[stage.constrain]\npairs = \"motion\"\n", "motion"),
        (
            "[stage.constrain]\npairs = \"given\"\ngiven_pairs = [[\"m0\", \"nope\"]]\n",
            "nope",
        ),
        ("pass_through = true\n[stage.constrain]\n", "pass_through"),
        (
            "[stage.constrain]\n[stage.points.m3]\nconstrain = { sweeps = 2 }\n",
            "constrain",
        ),
    ] {
        let msg = match Pipeline::from_toml(&format!("{KALMAN}{bad}")) {
            Err(e) => e.to_string(),
            Ok(p) => p.run_offline(&truth).unwrap_err().to_string(),
        };
        // The key's own name, not a word of the list of stage kinds (`relative_velocity`).
        assert!(names_word(&msg, says), "{bad}: {msg}");
        assert!(!msg.contains("unknown kind"), "{bad}: {msg}");
    }
    let rts = KALMAN.replace("\"kalman\"", "\"rts\"");
    let msg = Pipeline::from_toml(&format!("{rts}[stage.constrain]\n"))
        .unwrap()
        .run_offline(&truth)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("constrain"), "{msg}");
}

/// `truth` with Gaussian noise of 10 mm / sqrt(c) per coordinate, where each point's confidence `c` is 1 or
/// 0.04 (50 mm noise) in blocks of 40 frames, drawn independently per point and block; the confidences are
/// set on the motion.
fn noisy_with_confidence(truth: &Motion, seed: u64) -> Motion {
    let mut rng = skelfilt_testkit::Lcg(seed);
    let (frames, points) = (truth.frames(), truth.points());
    let blocks = frames.div_ceil(40);
    let low: Vec<bool> = (0..blocks * points).map(|_| rng.unit() < 0.3).collect();
    let confidence: Vec<f64> = (0..frames * points)
        .map(|i| {
            if low[(i / points / 40) * points + i % points] {
                0.04
            } else {
                1.0
            }
        })
        .collect();
    let mut noisy = truth.clone();
    for (i, v) in noisy.positions_mut().iter_mut().enumerate() {
        *v += 10.0 / confidence[i / 3].sqrt() * rng.normal();
    }
    noisy.set_confidence(Some(confidence)).unwrap();
    noisy
}

#[test]
fn covariance_weights_move_the_uncertain_points() {
    // Points measured at low confidence (large measurement variance, so a large posterior variance) beside
    // well-measured ones: splitting each pair's correction by the filters' position variances (the
    // minimum-variance projection) moves the uncertain points more and beats the equal split.
    let truth = rigid_segments(8);
    let table = |weights: &str| {
        Pipeline::from_toml(&format!(
            "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.010\nbandwidth_hz = 8\n\
             [stage.constrain]\ndiscover = \"1 s\"\nweights = \"{weights}\"\n"
        ))
        .unwrap()
    };
    let (equal, weighted) = (table("equal"), table("covariance"));
    assert_eq!(weighted.lookahead_frames(), Some(0));
    let late = |m: &Motion| m.slice_frames(200, 600);
    let (mut sum_equal, mut sum_weighted) = (0.0, 0.0);
    for seed in [3, 4, 5] {
        let noisy = noisy_with_confidence(&truth, seed);
        let a = equal.run_offline(&noisy).unwrap().motion;
        let b = weighted.run_offline(&noisy).unwrap().motion;
        let (ea, eb) = (mpjpe(&late(&a), &late(&truth)), mpjpe(&late(&b), &late(&truth)));
        eprintln!("seed {seed}: equal split {ea:.3} mm, covariance split {eb:.3} mm");
        sum_equal += ea;
        sum_weighted += eb;
    }
    // Measured: 0.966 of the equal split over the three seeds.
    assert!(sum_weighted < 0.98 * sum_equal, "{sum_weighted} vs {sum_equal}");
}
