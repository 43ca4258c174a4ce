//! The `constrain` table of the `kalman` stage (estimate projection with feedback, Simon & Chia 2002): causal,
//! at least as accurate as the same filter followed by the online `bones` stage on a rigid-segment motion with
//! jitter, and bad keys are errors naming the key.

use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt::{Motion, Units};
use skelfilt_testkit::Lcg;

/// Rotation of `v` by `angle` about the unit axis `k` (Rodrigues).
fn rotate(v: [f64; 3], k: [f64; 3], angle: f64) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    let dot = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
    let cross = [
        k[1] * v[2] - k[2] * v[1],
        k[2] * v[0] - k[0] * v[2],
        k[0] * v[1] - k[1] * v[0],
    ];
    std::array::from_fn(|a| v[a] * c + cross[a] * s + k[a] * dot * (1.0 - c))
}

/// 12 markers on four rigid segments of 4, 3, 3 and 2 (mm, 100 Hz, 600 frames), each segment turning about
/// its own axis while its centre moves on its own path (the generator of `rigid_pairs.rs`).
fn rigid_segments(seed: u64) -> Motion {
    let mut rng = Lcg(seed);
    let mut offsets = Vec::new();
    let mut segment_of = Vec::new();
    for (s, n) in [4, 3, 3, 2].into_iter().enumerate() {
        for _ in 0..n {
            offsets.push([
                250.0 * rng.symmetric(),
                250.0 * rng.symmetric(),
                250.0 * rng.symmetric(),
            ]);
            segment_of.push(s);
        }
    }
    let axes: Vec<[f64; 3]> = (0..4)
        .map(|_| {
            let v = [rng.symmetric(), rng.symmetric(), rng.symmetric() + 2.0];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        })
        .collect();
    let frames = 600;
    let mut pos = Vec::with_capacity(frames * offsets.len() * 3);
    for t in 0..frames {
        #[expect(clippy::cast_precision_loss, reason = "frame index")]
        let time = t as f64 / 100.0;
        for (j, off) in offsets.iter().enumerate() {
            let s = segment_of[j];
            #[expect(clippy::cast_precision_loss, reason = "segment index")]
            let f = 0.4 + 0.23 * s as f64;
            let r = rotate(*off, axes[s], 1.5 * (std::f64::consts::TAU * f * time).sin());
            #[expect(clippy::cast_precision_loss, reason = "segment index")]
            let centre = [
                300.0 * s as f64 + 150.0 * (1.3 * f * time).sin(),
                100.0 * (2.1 * f * time).cos(),
                1000.0 + 80.0 * (0.7 * f * time + 0.5).sin(),
            ];
            pos.extend((0..3).map(|a| centre[a] + r[a]));
        }
    }
    let names = (0..offsets.len()).map(|j| format!("m{j}")).collect();
    Motion::from_rate(pos, frames, names, Units::Mm, 100.0).unwrap()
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

#[test]
fn bad_constrain_keys_are_errors_naming_the_key() {
    let truth = rigid_segments(7).slice_frames(0, 200);
    for (bad, says) in [
        ("[stage.constrain]\nsweps = 3\n", "sweps"),
        ("[stage.constrain]\nvelocity = \"fast\"\n", "velocity"),
        ("[stage.constrain]\nfeedback = 1.5\n", "feedback"),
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
        assert!(msg.contains(says), "{bad}: {msg}");
    }
    let rts = KALMAN.replace("\"kalman\"", "\"rts\"");
    let msg = Pipeline::from_toml(&format!("{rts}[stage.constrain]\n"))
        .unwrap()
        .run_offline(&truth)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("constrain"), "{msg}");
}
