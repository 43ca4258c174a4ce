//! The offline low-rank catalogue entries converge on whole real recordings under the survey's corruptions
//! (before their stopping rules were made scale-free, `truncated_svd` and `svt` stopped with "did not converge"
//! on `btk_sprint_250hz` under MK, see docs/accuracy.md). Runs exactly what `skelfilt eval` runs for the first
//! recording (the same corruption seed).

#![cfg(feature = "lowrank")]

use std::path::{Path, PathBuf};

use skelfilt::eval::{EvalConfig, evaluate, standard_methods};
use skelfilt::noise::NoiseKind;

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// Runs `methods` of the catalogue on `recording` (in `clean/`) under `noise`, as the first recording of an
/// evaluation; `None` (skipped with a message) when the shared data folder is absent.
fn run(recording: &str, noise: NoiseKind, methods: &[&str]) -> Option<Vec<skelfilt::eval::EvalRow>> {
    let path = data_dir().join("clean").join(recording);
    if !path.exists() {
        eprintln!("skipped: {} not found", path.display());
        return None;
    }
    let motion = skelfilt::io::read(&path).expect("recording");
    let names: Vec<String> = methods.iter().map(|m| (*m).to_owned()).collect();
    let methods = standard_methods(&names).expect("catalogue entries");
    let config = EvalConfig {
        noises: vec![noise],
        ..EvalConfig::default()
    };
    Some(evaluate(
        &[(recording.to_owned(), motion)],
        &methods,
        &config,
        |_, _| {},
    ))
}

/// Asserts that every method's row has converged to a full, close estimate.
fn assert_converged(rows: &[skelfilt::eval::EvalRow]) {
    for row in rows {
        eprintln!(
            "{} {}: {:.2} mm {:?}",
            row.noise, row.method, row.mpjpe_mm, row.error
        );
    }
    for row in rows.iter().filter(|r| r.method != "input") {
        assert!(row.error.is_none(), "{}: {:?}", row.method, row.error);
        assert!(row.coverage > 0.999, "{}: coverage {}", row.method, row.coverage);
        assert!(
            row.mpjpe_mm.is_finite() && row.mpjpe_mm < 10.0,
            "{}: {} mm",
            row.method,
            row.mpjpe_mm
        );
    }
}

#[test]
fn offline_truncated_svd_and_svt_converge_on_btk_sprint_under_missing_keypoints() {
    // Measured after the fix (debug build): truncated SVD 0.25 mm, SVT 3.69 mm (on the observed samples).
    if let Some(rows) = run("btk_sprint_250hz.trc", NoiseKind::Mk, &["truncated_svd", "svt"]) {
        assert_converged(&rows);
    }
}

#[test]
fn offline_truncated_svd_converges_on_cmu_markers_with_real_gaps() {
    // The cold start's SoftImpute fill used to take all 500 iterations here (clean data, a tiny noise edge).
    // Measured after the fix: 1.65 mm.
    if let Some(rows) = run("cmu_01_01_markers.c3d", NoiseKind::Mk, &["truncated_svd"]) {
        assert_converged(&rows);
    }
}
