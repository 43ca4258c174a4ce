//! Rigid point pairs found in the data (`pairs = "auto"` of the `bones` stage): exactly the in-segment pairs of
//! a synthetic rigid-segment motion, most true bones of the CMU joint files, a clear error when there are
//! none, and the online stage (look-ahead 0) lowering the error of a causal filter.

use skelfilt_testkit::Lcg;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::ops::bones::{
    BoneError, OnlineRigid, OnlineState, RigidPairOptions, discover_rigid_pairs, parse_bone_list,
};
use skelfilt::pipeline::Pipeline;
use skelfilt::{Motion, Provenance, Units};

#[path = "common/rigid.rs"]
mod rigid;
use rigid::rigid_segments;

fn in_segment_pairs(segment_of: &[usize]) -> BTreeSet<(usize, usize)> {
    let n = segment_of.len();
    (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| segment_of[i] == segment_of[j])
        .collect()
}

#[test]
fn rigid_segments_give_exactly_the_in_segment_pairs() {
    for (jitter, seed) in [(0.0, 1), (2.0, 2), (5.0, 3)] {
        let (m, segment_of) = rigid_segments(jitter, seed);
        let found = discover_rigid_pairs(&m, &RigidPairOptions::default()).unwrap();
        let got: BTreeSet<_> = found.pairs.iter().copied().collect();
        assert_eq!(got, in_segment_pairs(&segment_of), "jitter {jitter} mm");
        assert_eq!(found.lengths.len(), found.pairs.len());
        // The noise floor follows the jitter: 0 for clean data, about the distance spread of the noise
        // (U(-a, a) per axis on both ends: sigma sqrt(2/3) a along the pair).
        let expected = (2.0f64 / 3.0).sqrt() * jitter;
        assert!(
            (found.noise_floor - expected).abs() <= 0.3 * expected + 1e-6,
            "floor {} for {expected}",
            found.noise_floor
        );
        assert!(found.spreads.iter().all(|&r| r <= 0.05));
    }
}

#[test]
fn one_partner_still_connects_each_segment_and_never_crosses() {
    let (m, segment_of) = rigid_segments(2.0, 4);
    let options = RigidPairOptions {
        partners: 1,
        ..RigidPairOptions::default()
    };
    let found = discover_rigid_pairs(&m, &options).unwrap();
    let all = in_segment_pairs(&segment_of);
    assert!(found.pairs.iter().all(|p| all.contains(p)));
    // The spanning forest: each segment of n markers keeps at least n - 1 pairs joining all of them.
    let segments = segment_of.iter().max().unwrap() + 1;
    for s in 0..segments {
        let n = segment_of.iter().filter(|&&x| x == s).count();
        let mut reached = BTreeSet::new();
        reached.insert(segment_of.iter().position(|&x| x == s).unwrap());
        for _ in 0..n {
            for &(i, j) in &found.pairs {
                if reached.contains(&i) || reached.contains(&j) {
                    reached.insert(i);
                    reached.insert(j);
                }
            }
        }
        assert_eq!(reached.len(), n, "segment {s}: {:?}", found.pairs);
    }
    assert!(found.pairs.len() < all.len());
}

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// A CMU joint file with its bones.
fn cmu(file: &str) -> Motion {
    let dir = data_dir().join("clean");
    let mut m = skelfilt::io::read(dir.join(file)).expect("CMU joints TRC");
    let list = std::fs::read_to_string(dir.join("cmu_joints.bones")).expect("cmu_joints.bones");
    m.set_bones_by_name(&parse_bone_list(&list).unwrap()).unwrap();
    m
}

/// Fraction of the motion's bones (of non-zero length) among `pairs`.
fn bones_found(m: &Motion, pairs: &[(usize, usize)]) -> (usize, usize) {
    let set: BTreeSet<_> = pairs.iter().copied().collect();
    let lengths = skelfilt::ops::bones::median_bone_lengths(m, m.bones());
    let bones: Vec<_> = m
        .bones()
        .iter()
        .zip(&lengths)
        .filter(|&(_, &l)| l > 1e-3)
        .map(|(&(a, b), _)| (a.min(b), a.max(b)))
        .collect();
    (bones.iter().filter(|b| set.contains(b)).count(), bones.len())
}

#[test]
fn cmu_joint_files_give_most_true_bones_clean_and_after_a_smoother() {
    let rts = Pipeline::from_toml(
        "[[stage]]\nkind = \"rts\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n",
    )
    .unwrap();
    for file in [
        "cmu_01_01_joints.trc",
        "cmu_02_01_walk_joints.trc",
        "cmu_02_03_run_joints.trc",
    ] {
        let truth = cmu(file);
        let clean = discover_rigid_pairs(&truth, &RigidPairOptions::default()).unwrap();
        let (hit, of) = bones_found(&truth, &clean.pairs);
        eprintln!("{file}: clean {hit}/{of} bones in {} pairs", clean.pairs.len());
        assert!(hit * 10 >= of * 9, "{file} clean: {hit} of {of} bones");
        let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 11);
        let smoothed = rts.run_offline(&noisy).unwrap().motion;
        let found = discover_rigid_pairs(&smoothed, &RigidPairOptions::default()).unwrap();
        let (hit, of) = bones_found(&truth, &found.pairs);
        eprintln!(
            "{file}: LEJ + RTS {hit}/{of} bones in {} pairs, floor {:.1} mm",
            found.pairs.len(),
            found.noise_floor
        );
        // Short hand bones (3 to 5 cm) drown in the smoother's 10 to 20 mm error, and the shorter the
        // recording the fewer bones move enough to stand out: 4 in 5 over 2751 frames, 1 in 3 over 173.
        let (num, den) = if truth.frames() > 1000 { (4, 5) } else { (1, 3) };
        assert!(hit * den >= of * num, "{file} LEJ + RTS: {hit} of {of} bones");
    }
}

/// Points that each move on their own: no pair is rigid.
fn independent_points() -> Motion {
    let mut rng = Lcg(9);
    let (frames, points) = (300, 5);
    let phases: Vec<f64> = (0..points * 3).map(|_| 3.0 * rng.symmetric()).collect();
    let mut pos = Vec::with_capacity(frames * points * 3);
    for t in 0..frames {
        #[expect(clippy::cast_precision_loss, reason = "frame index")]
        let time = t as f64 / 100.0;
        for (c, &ph) in phases.iter().enumerate() {
            // Circles of 400 mm around centres 0.3 m apart per axis.
            #[expect(clippy::cast_precision_loss, reason = "channel index")]
            let (f, centre) = (0.5 + 0.17 * c as f64, 300.0 * (c / 3) as f64);
            pos.push(centre + 400.0 * (f * time * std::f64::consts::TAU + ph).sin());
        }
    }
    let names = (0..points).map(|j| format!("p{j}")).collect();
    Motion::from_rate(pos, frames, names, Units::Mm, 100.0).unwrap()
}

#[test]
fn no_rigid_pairs_is_a_clear_error_never_a_panic() {
    let m = independent_points();
    let err = discover_rigid_pairs(&m, &RigidPairOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            BoneError::NoRigidPairs {
                points: 5,
                frames: 300,
                ..
            }
        ),
        "{err}"
    );
    let p = Pipeline::from_toml("[[stage]]\nkind = \"bones\"\npairs = \"auto\"\n").unwrap();
    let msg = p.run_offline(&m).unwrap_err().to_string();
    assert!(
        msg.contains("bones") && msg.contains("no rigid point pairs among 5 points over 300 frames"),
        "{msg}"
    );
    // A single point has no pair at all.
    let one = Motion::from_rate(vec![0.0; 30], 10, vec!["p".into()], Units::Mm, 100.0).unwrap();
    assert!(matches!(
        discover_rigid_pairs(&one, &RigidPairOptions::default()),
        Err(BoneError::NoRigidPairs { points: 1, .. })
    ));
    // Online: the stage passes frames through and says why (one discovery, at the last frame).
    let mut online = OnlineRigid::discovering(5, 300, RigidPairOptions::default(), 10).unwrap();
    let mut flags = vec![Provenance::Measured; 15];
    for t in 0..300 {
        let mut f = m.frame(t).to_vec();
        online.apply_frame(&mut f, &mut flags);
        assert_eq!(f, m.frame(t));
    }
    assert_eq!(online.state(), OnlineState::NoPairs);
    // Bad options are errors too.
    let bad = RigidPairOptions {
        max_spread: f64::NAN,
        ..RigidPairOptions::default()
    };
    assert!(matches!(
        discover_rigid_pairs(&m, &bad),
        Err(BoneError::BadOptions(_))
    ));
}

fn mpjpe(a: &Motion, b: &Motion) -> f64 {
    skelfilt::metrics::score(a, b).overall.mpjpe_mm
}

#[test]
fn online_rigid_stage_is_causal_and_lowers_the_error_of_a_causal_filter() {
    let (truth, _) = rigid_segments(0.0, 5);
    let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 3);
    let kalman = "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n";
    let rigid = "[[stage]]\nkind = \"bones\"\npairs = \"auto\"\ndiscover = \"3 s\"\n\
                 lengths = \"running_median\"\n";
    let base = Pipeline::from_toml(kalman).unwrap();
    let both = Pipeline::from_toml(&format!("{kalman}\n{rigid}")).unwrap();
    assert_eq!(both.lookahead_frames(), Some(0));
    // Whole-recording discovery or recording medians: offline.
    for offline in [
        "[[stage]]\nkind = \"bones\"\npairs = \"auto\"\nlengths = \"running_median\"\n",
        "[[stage]]\nkind = \"bones\"\npairs = \"auto\"\ndiscover = 100\n",
        "[[stage]]\nkind = \"bones\"\n",
    ] {
        assert_eq!(
            Pipeline::from_toml(offline).unwrap().lookahead_frames(),
            None,
            "{offline}"
        );
    }
    let a = base.run_offline(&noisy).unwrap().motion;
    let b = both.run_offline(&noisy).unwrap().motion;
    // The first 3 s (299 frames) pass through; from the 300th on frames are projected.
    assert_eq!(a.positions()[..299 * 36], b.positions()[..299 * 36]);
    assert_ne!(a.frame(299), b.frame(299));
    let (late_a, late_b) = (a.slice_frames(300, 600), b.slice_frames(300, 600));
    let truth_late = truth.slice_frames(300, 600);
    let (ea, eb) = (mpjpe(&late_a, &truth_late), mpjpe(&late_b, &truth_late));
    eprintln!("kalman {ea:.2} mm, kalman + online rigid pairs {eb:.2} mm");
    assert!(eb < 0.9 * ea, "{eb} vs {ea}");
    // Moved samples are flagged filtered.
    assert!(
        b.provenance()[400 * 36..]
            .iter()
            .all(|&f| f == Provenance::Filtered)
    );
    // The same pipeline online, frame by frame, gives the same frames.
    let layout = skelfilt::pipeline::StreamLayout::of(&noisy).unwrap();
    let mut online = both.online(&layout).unwrap();
    for t in 0..noisy.frames() {
        let (out, _) = online.update(noisy.timestamps_ns()[t], noisy.frame(t), None);
        for (x, y) in out.iter().zip(b.frame(t)) {
            assert!((x - y).abs() < 1e-9, "frame {t}");
        }
    }
}

#[test]
fn given_pairs_run_online_and_bad_configs_are_named() {
    let (truth, _) = rigid_segments(0.0, 6);
    let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 4);
    let given = "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n\n\
                 [[stage]]\nkind = \"bones\"\npairs = \"given\"\nlengths = \"running_median\"\n\
                 given_pairs = [[\"m0\", \"m1\"], [\"m1\", \"m2\"], [\"m2\", \"m0\"], [\"m2\", \"m3\"]]\n";
    let p = Pipeline::from_toml(given).unwrap();
    assert_eq!(p.lookahead_frames(), Some(0));
    let out = p.run_offline(&noisy).unwrap().motion;
    assert!(out.positions().iter().all(|v| v.is_finite()));
    let unknown = given.replace("\"m3\"", "\"nope\"");
    let msg = Pipeline::from_toml(&unknown)
        .unwrap()
        .run_offline(&noisy)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("nope"), "{msg}");
    for (bad, says) in [
        ("pairs = \"auto\"\nprojection = \"tree\"\n", "tree"),
        ("pairs = \"given\"\n", "given_pairs"),
        ("discover = 100\n", "discover"),
        ("pairs = \"auto\"\ndiscover = 100\n", "running_median"),
        ("pairs = \"auto\"\npartners = 0\n", "partners"),
    ] {
        let p = Pipeline::from_toml(&format!("[[stage]]\nkind = \"bones\"\n{bad}")).unwrap();
        let msg = p.run_offline(&noisy).unwrap_err().to_string();
        assert!(msg.contains(says), "{bad}: {msg}");
    }
}
