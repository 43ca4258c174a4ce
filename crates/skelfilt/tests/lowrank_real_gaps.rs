//! Low-rank gap filling on real gaps: `gaps/ktk_tennis_serve_gaps.c3d` (RSHO has 10 gaps of up to 42 frames)
//! against its clean twin `clean/ktk_tennis_serve.c3d`, scored on the gap samples only, next to cubic-spline
//! filling. The files are aligned by point label and must share their frames.

#![cfg(feature = "lowrank")]

use std::path::{Path, PathBuf};

use skelfilt::pipeline::Pipeline;
use skelfilt::{Motion, Units};

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// The gap recording and its clean twin reordered to the gap recording's labels, both in metres; `None` (the
/// test is skipped with a message) when the shared data folder is absent.
fn pair() -> Option<(Motion, Motion)> {
    let dir = data_dir();
    let gaps_path = dir.join("gaps/ktk_tennis_serve_gaps.c3d");
    let clean_path = dir.join("clean/ktk_tennis_serve.c3d");
    if !gaps_path.exists() || !clean_path.exists() {
        eprintln!(
            "skipped: {} or {} not found",
            gaps_path.display(),
            clean_path.display()
        );
        return None;
    }
    let gaps = skelfilt::io::read(&gaps_path)
        .expect("gap recording")
        .to_units(Units::M);
    let clean = skelfilt::io::read(&clean_path)
        .expect("clean twin")
        .to_units(Units::M);
    assert_eq!(gaps.frames(), clean.frames(), "the twins must share their frames");
    assert_eq!(gaps.points(), clean.points(), "the twins must share their points");
    let w = gaps.points() * 3;
    let mut aligned = vec![0.0; gaps.frames() * w];
    for (j, name) in gaps.names().iter().enumerate() {
        let k = clean
            .point_index(name)
            .unwrap_or_else(|| panic!("label `{name}` of the gap file is not in the clean twin"));
        for t in 0..gaps.frames() {
            for a in 0..3 {
                aligned[t * w + 3 * j + a] = clean.get(t, k, a);
            }
        }
    }
    let truth = Motion::from_timestamps(
        aligned,
        gaps.names().to_vec(),
        Units::M,
        gaps.timestamps_ns().to_vec(),
        gaps.effective_rate(),
    )
    .expect("aligned clean twin");
    Some((gaps, truth))
}

/// Mean 3D error in millimetres over the (frame, point) samples missing in `gaps` and present in `truth`, and
/// their number; a gap sample left unfilled counts as a failure.
fn gap_error_mm(gaps: &Motion, truth: &Motion, filled: &Motion) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0usize);
    for t in 0..gaps.frames() {
        for j in 0..gaps.points() {
            if !gaps.is_missing(t, j) || truth.is_missing(t, j) {
                continue;
            }
            let d2: f64 = (0..3)
                .map(|a| (filled.get(t, j, a) - truth.get(t, j, a)).powi(2))
                .sum();
            assert!(
                d2.is_finite(),
                "gap sample at frame {t}, point {j} was not filled"
            );
            sum += d2.sqrt();
            n += 1;
        }
    }
    (1000.0 * sum / n as f64, n)
}

/// The methods compared, as pipeline configs.
const METHODS: &[(&str, &str)] = &[
    (
        "cubic",
        "[[stage]]\nkind = \"fill\"\nmethod = \"cubic\"\nmax_gap = 100\n",
    ),
    ("pca_fill", "[[stage]]\nkind = \"pca_fill\"\n"),
    (
        "svt",
        "[[stage]]\nkind = \"svt\"\ncentre = true\ntau_gd = 1.0\ntolerance = 1e-4\nkeep_observed = true\n",
    ),
    (
        "soft_impute",
        "[[stage]]\nkind = \"soft_impute\"\ncentre = true\nlambda_gd = 0.1\nkeep_observed = true\n",
    ),
];

#[test]
fn low_rank_filling_of_real_gaps_against_cubic_spline() {
    let Some((gaps, truth)) = pair() else {
        return;
    };
    let mut scores = Vec::new();
    for (name, config) in METHODS {
        let pipeline = Pipeline::from_toml(config).unwrap_or_else(|e| panic!("{name}: {e}"));
        let filled = pipeline
            .run_offline(&gaps)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .motion;
        let (mm, n) = gap_error_mm(&gaps, &truth, &filled);
        eprintln!("{name}: {mm:.2} mm over {n} gap samples");
        assert!(n > 100, "{n} gap samples");
        scores.push((*name, mm));
    }
    let score = |name: &str| {
        scores
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(f64::NAN, |(_, s)| *s)
    };
    // Measured (debug and release alike): cubic 26.0 mm, PCA fill 93.4, SoftImpute 126.8, SVT 493.3 mm over the
    // 145 gap samples. No low-rank method beats the spline on these gaps: RSHO's gaps (up to 42 frames) fall in
    // a fast serve, where the other markers do not predict the shoulder marker linearly well enough, while the
    // spline bridges each gap from the shoulder's own trajectory. The ordering that holds, asserted below the
    // measured ratios (3.6, 1.36 and 3.9):
    assert!(score("pca_fill") > 3.0 * score("cubic"), "{scores:?}");
    assert!(score("soft_impute") > 1.2 * score("pca_fill"), "{scores:?}");
    assert!(score("svt") > 3.0 * score("soft_impute"), "{scores:?}");
}
