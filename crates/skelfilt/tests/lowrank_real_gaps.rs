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
        "pca_fill_energy",
        "[[stage]]\nkind = \"pca_fill\"\nstandardise = true\nenergy = 0.99\n",
    ),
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
    // Measured (debug and release alike) over the 145 gap samples: cubic 26.0 mm; PCA fill 10.5 mm with its
    // defaults (centred on the complete frames, one common scale, Gavish-Donoho rank) and 44.2 mm with the
    // earlier defaults, standardised columns and 99 % of the variance (93.4 mm when it was also centred on all
    // observed entries); SoftImpute 126.8, SVT 493.3 mm. RSHO's gaps (up to 42 frames) fall in a fast serve: the
    // few components holding 99 % of the variance describe the whole body's swing, not the shoulder's motion
    // relative to its neighbours, which the components above the noise threshold hold too. The ordering,
    // asserted with margins under the measured ratios (0.40, 1.70, 2.87 and 3.9):
    assert!(score("pca_fill") < 0.6 * score("cubic"), "{scores:?}");
    assert!(score("pca_fill_energy") > 1.4 * score("cubic"), "{scores:?}");
    assert!(
        score("soft_impute") > 2.0 * score("pca_fill_energy"),
        "{scores:?}"
    );
    assert!(score("svt") > 3.0 * score("soft_impute"), "{scores:?}");
}

/// Clean recordings of the shared data scored as PCA fill's evidence beyond the one file with real gaps.
const OCCLUDED: &[&str] = &[
    "clean/cmu_01_01_joints.trc",
    "clean/btk_sprint_250hz.trc",
    "clean/opensim_core_run_200hz.trc",
    "clean/opensim_rajagopal_run.trc",
    "clean/ktk_tennis_serve.c3d",
];

/// Mean gap error (mm) of cubic, PCA fill and PCA fill with the earlier default parameters (standardised
/// columns, 99 % of the variance) on each of [`OCCLUDED`],
/// corrupted by the protocol's `Occlusion` (whole points missing in bursts, seed 2025) with these burst
/// settings; `None` when the shared data folder is absent. Scored on the gap samples every method filled (cubic
/// leaves a burst at either end of a recording); PCA fill must fill at least those.
fn occlusion_scores(rate_per_s: f64, min_frames: usize, max_frames: usize) -> Option<Vec<[f64; 3]>> {
    let dir = data_dir();
    if !dir.join(OCCLUDED[0]).exists() {
        eprintln!("skipped: {} not found", dir.join(OCCLUDED[0]).display());
        return None;
    }
    let params = skelfilt::noise::NoiseParams {
        occlusion_rate_per_s: rate_per_s,
        occlusion_min_frames: min_frames,
        occlusion_max_frames: max_frames,
        ..skelfilt::noise::NoiseParams::default()
    };
    let configs: Vec<(&str, Pipeline)> = ["cubic", "pca_fill", "pca_fill_energy"]
        .iter()
        .map(|name| {
            let (_, config) = METHODS.iter().find(|(n, _)| n == name).expect("listed method");
            (*name, Pipeline::from_toml(config).expect(name))
        })
        .collect();
    let mut table = Vec::new();
    for file in OCCLUDED {
        let truth = skelfilt::io::read(dir.join(file))
            .unwrap_or_else(|e| panic!("{file}: {e}"))
            .to_units(Units::M);
        let gaps = skelfilt::noise::corrupt(&truth, skelfilt::noise::NoiseKind::Occlusion, &params, 2025);
        let filled: Vec<Motion> = configs
            .iter()
            .map(|(name, pipeline)| {
                pipeline
                    .run_offline(&gaps)
                    .unwrap_or_else(|e| panic!("{file}, {name}: {e}"))
                    .motion
            })
            .collect();
        let (mut sums, mut n, mut unfilled) = ([0.0; 3], 0usize, [0usize; 3]);
        for t in 0..gaps.frames() {
            for j in 0..gaps.points() {
                if !gaps.is_missing(t, j) || truth.is_missing(t, j) {
                    continue;
                }
                let errors = [0, 1, 2].map(|k| {
                    (0..3)
                        .map(|a| (filled[k].get(t, j, a) - truth.get(t, j, a)).powi(2))
                        .sum::<f64>()
                        .sqrt()
                });
                for (u, e) in unfilled.iter_mut().zip(&errors) {
                    *u += usize::from(!e.is_finite());
                }
                if errors.iter().all(|e| e.is_finite()) {
                    n += 1;
                    for (s, e) in sums.iter_mut().zip(&errors) {
                        *s += e;
                    }
                }
            }
        }
        assert!(n > 100, "{file}: {n} gap samples");
        assert!(
            unfilled[1] <= unfilled[0],
            "{file}: PCA fill left {unfilled:?} unfilled"
        );
        let scores = sums.map(|s| 1000.0 * s / n as f64);
        eprintln!(
            "{file}: {n} gap samples: cubic {:.2} mm, pca_fill {:.2} mm, pca_fill_energy {:.2} mm; unfilled {unfilled:?}",
            scores[0], scores[1], scores[2]
        );
        table.push(scores);
    }
    Some(table)
}

/// Few, long occlusions (0.05 bursts per point per second, 20 to 60 frames: one marker at a time, the setting
/// of Federolf's method): PCA fill beats the spline.
#[test]
fn pca_fill_beats_cubic_on_sparse_long_occlusions() {
    let Some(table) = occlusion_scores(0.05, 20, 60) else {
        return;
    };
    // Measured (mm, cubic / PCA fill / earlier defaults): cmu_01_01_joints 22.73 / 7.58 / 87.97, btk_sprint
    // 0.88 / 1.02 / 13.58, opensim_core_run 27.68 / 2.82 / 15.15, opensim_rajagopal_run 98.04 / 4.43 / 18.01,
    // ktk_tennis_serve 83.38 / 21.77 / 69.08.
    for [_, pca, energy] in &table {
        assert!(pca < energy, "{table:?}");
    }
    let wins = table.iter().filter(|[cubic, pca, _]| *pca < 0.8 * cubic).count();
    assert!(
        wins >= 4,
        "PCA fill beats cubic by 20 % on {wins} of {}: {table:?}",
        table.len()
    );
}

/// Many short occlusions at once (the protocol's defaults: 0.5 bursts per point per second, 5 to 30 frames):
/// few frames are complete, and the spline, which needs only each point's own samples, wins. The defaults of
/// PCA fill still beat the earlier ones.
#[test]
fn cubic_beats_pca_fill_on_dense_short_occlusions() {
    let Some(table) = occlusion_scores(0.5, 5, 30) else {
        return;
    };
    // Measured (mm, cubic / PCA fill / earlier defaults): cmu_01_01_joints 5.88 / 9.77 / 82.23, btk_sprint
    // 0.81 / 9.07 / 55.69, opensim_core_run 7.34 / 4.47 / 15.98, opensim_rajagopal_run 18.20 / 28.08 / 53.02,
    // ktk_tennis_serve 19.48 / 492.22 / 1217.40.
    for [_, pca, energy] in &table {
        assert!(pca < energy, "{table:?}");
    }
    let cubic_wins = table.iter().filter(|[cubic, pca, _]| cubic < pca).count();
    assert!(
        cubic_wins >= 3,
        "cubic beats PCA fill on {cubic_wins} of {}: {table:?}",
        table.len()
    );
}
