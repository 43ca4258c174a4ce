//! Parity with the numpy references of `scripts/fixtures/gen_lowrank.py` and `gen_rpca_alm.py` and with
//! fancyimpute (`scripts/fixtures/gen_fancyimpute.py`), in `fixtures/lowrank/*.json`.

use serde_json::Value;
use skelfilt_lowrank::{
    Mask, Mat, MatRef, NnmfParams, PcaFillParams, RankRule, RpcaParams, SoftImputeParams, Stopping,
    SvdAlgorithm, SvtParams, Threshold, TsvdParams, gavish_donoho_threshold, nnmf, pca_fill, rpca,
    soft_impute, svt_complete, tsvd_denoise,
};

fn fixture(name: &str) -> Value {
    let path = format!("{}/../../fixtures/lowrank/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A row-major nested list (null = NaN) as a matrix.
fn matrix(v: &Value) -> Mat<f64> {
    let rows = v.as_array().expect("rows");
    let cols = rows[0].as_array().expect("row").len();
    Mat::from_fn(rows.len(), cols, |i, j| rows[i][j].as_f64().unwrap_or(f64::NAN))
}

fn number(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn count(v: &Value) -> usize {
    usize::try_from(v.as_u64().expect("integer")).expect("fits")
}

/// Largest absolute difference.
fn max_diff(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    let mut m = 0.0_f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            m = m.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    m
}

fn relative_error(a: MatRef<'_, f64>, truth: MatRef<'_, f64>) -> f64 {
    (a - truth).norm_l2() / truth.norm_l2()
}

#[test]
fn truncated_svd_matches_numpy() {
    let f = fixture("tsvd.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let params = TsvdParams {
        rank: RankRule::Fixed(3),
        ..TsvdParams::default()
    };
    let out = tsvd_denoise(x.as_ref(), &mask, &params).expect("tsvd");
    let expected: Vec<f64> = f["singular_values"]
        .as_array()
        .expect("list")
        .iter()
        .map(number)
        .collect();
    assert_eq!(out.singular_values.len(), expected.len());
    for (got, want) in out.singular_values.iter().zip(&expected) {
        assert!((got - want).abs() < 1e-9, "singular value {got} vs {want}");
    }
    assert_eq!(out.solution.rank, 3);
    assert!(max_diff(out.denoised.as_ref(), matrix(&f["rank3"]).as_ref()) < 1e-9);

    let tau = gavish_donoho_threshold(&out.singular_values, x.nrows(), x.ncols());
    assert!((tau - number(&f["gd_threshold"])).abs() < 1e-9);
    let gd = tsvd_denoise(x.as_ref(), &mask, &TsvdParams::default()).expect("gd");
    assert_eq!(gd.solution.rank, count(&f["gd_rank"]));
    assert!(max_diff(gd.denoised.as_ref(), matrix(&f["gd"]).as_ref()) < 1e-9);

    let energy = TsvdParams {
        rank: RankRule::Energy(number(&f["energy_fraction"])),
        ..TsvdParams::default()
    };
    let en = tsvd_denoise(x.as_ref(), &mask, &energy).expect("energy");
    assert_eq!(en.solution.rank, count(&f["energy_rank"]));
    assert!(max_diff(en.denoised.as_ref(), matrix(&f["energy"]).as_ref()) < 1e-9);
}

#[test]
fn soft_impute_matches_fancyimpute_at_the_fixed_point() {
    // fancyimpute's SoftImpute (scripts/fixtures/gen_fancyimpute.py) run to its fixed point, observed entries
    // returned unchanged: ours with the same lambda, `keep_observed` and a tolerance at round-off.
    let f = fixture("soft_impute_fancyimpute.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let completed = matrix(&f["completed"]);
    for svd in [SvdAlgorithm::Faer, SvdAlgorithm::Gram] {
        let params = SoftImputeParams {
            lambda: Threshold::Absolute(number(&f["lambda"])),
            stopping: Stopping::new(100_000, 1e-26),
            keep_observed: true,
            svd,
            ..SoftImputeParams::default()
        };
        let out = soft_impute(x.as_ref(), &mask, &params).expect("soft impute");
        let diff = max_diff(out.matrix.as_ref(), completed.as_ref());
        assert!(
            diff < 1e-8,
            "{svd:?}: {diff:e} after {} iterations",
            out.solution.iterations
        );
    }
}

#[test]
fn soft_impute_matches_numpy_reference() {
    let f = fixture("soft_impute.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let z = matrix(&f["z"]);
    for svd in [SvdAlgorithm::Faer, SvdAlgorithm::Gram] {
        let params = SoftImputeParams {
            lambda: Threshold::Absolute(number(&f["lambda"])),
            stopping: Stopping::new(count(&f["max_iterations"]), number(&f["tolerance"])),
            svd,
            ..SoftImputeParams::default()
        };
        let out = soft_impute(x.as_ref(), &mask, &params).expect("soft impute");
        assert_eq!(out.solution.iterations, count(&f["iterations"]), "{svd:?}");
        let diff = max_diff(out.matrix.as_ref(), z.as_ref());
        assert!(diff < 1e-8, "{svd:?}: {diff:e}");
    }
    let params = SoftImputeParams {
        lambda: Threshold::Absolute(number(&f["lambda"])),
        stopping: Stopping::new(count(&f["max_iterations"]), number(&f["tolerance"])),
        ..SoftImputeParams::default()
    };
    let out = soft_impute(x.as_ref(), &mask, &params).expect("soft impute");
    // Observed entries are denoised, not copied: the estimate differs from the data there.
    let mut moved = 0.0_f64;
    for j in 0..x.ncols() {
        for i in 0..x.nrows() {
            if mask.get(i, j) {
                moved = moved.max((out.matrix[(i, j)] - x[(i, j)]).abs());
            }
        }
    }
    assert!(moved > 1e-3, "observed entries should be shrunk, moved {moved}");

    let keep = SoftImputeParams {
        keep_observed: true,
        ..params
    };
    let kept = soft_impute(x.as_ref(), &mask, &keep).expect("soft impute, keep");
    for j in 0..x.ncols() {
        for i in 0..x.nrows() {
            let want = if mask.get(i, j) { x[(i, j)] } else { z[(i, j)] };
            assert!((kept.matrix[(i, j)] - want).abs() < 1e-8);
        }
    }
}

#[test]
fn svt_matches_numpy_reference() {
    let f = fixture("svt.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    for svd in [SvdAlgorithm::Faer, SvdAlgorithm::Gram] {
        let params = SvtParams {
            tau: Some(Threshold::Absolute(number(&f["tau"]))),
            step: Some(number(&f["delta"])),
            stopping: Stopping::new(count(&f["max_iterations"]), number(&f["tolerance"])),
            svd,
            ..SvtParams::default()
        };
        let out = svt_complete(x.as_ref(), &mask, &params).expect("svt");
        assert_eq!(out.solution.iterations, count(&f["iterations"]), "{svd:?}");
        assert_eq!(out.solution.rank, count(&f["rank"]), "{svd:?}");
        let diff = max_diff(out.matrix.as_ref(), matrix(&f["completed"]).as_ref());
        assert!(diff < 1e-8, "{svd:?}: {diff:e}");
        assert!(out.solution.residual <= number(&f["tolerance"]));
    }
}

#[test]
fn accelerated_svt_matches_numpy_reference_iterate_for_iterate() {
    // scripts/fixtures/gen_svt_accelerated.py: Nesterov momentum with gradient restart on SVT's dual.
    let f = fixture("svt_accelerated.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    for svd in [SvdAlgorithm::Faer, SvdAlgorithm::Gram] {
        let params = SvtParams {
            tau: Some(Threshold::Absolute(number(&f["tau"]))),
            accelerated: true,
            stopping: Stopping::new(count(&f["max_iterations"]), number(&f["tolerance"])),
            svd,
            ..SvtParams::default()
        };
        // The default step of the accelerated iteration is the fixture's 1.
        assert!((number(&f["delta"]) - 1.0).abs() < f64::EPSILON);
        let out = svt_complete(x.as_ref(), &mask, &params).expect("accelerated svt");
        assert_eq!(out.solution.iterations, count(&f["iterations"]), "{svd:?}");
        assert_eq!(out.solution.rank, count(&f["rank"]), "{svd:?}");
        let diff = max_diff(out.matrix.as_ref(), matrix(&f["completed"]).as_ref());
        assert!(diff < 1e-8, "{svd:?}: {diff:e}");
        // Fewer iterations than the paper's plain iteration with its own step on the same problem.
        assert!(
            4 * out.solution.iterations < count(&f["plain_iterations"]),
            "{svd:?}"
        );
        let plain = SvtParams {
            accelerated: false,
            ..params
        };
        let base = svt_complete(x.as_ref(), &mask, &plain).expect("plain svt");
        assert_eq!(base.solution.iterations, count(&f["plain_iterations"]), "{svd:?}");
    }
}

#[test]
fn accelerated_and_plain_svt_reach_the_same_completion() {
    // Same fixed point: run both to a tight tolerance and compare with the truth-free answer of each other.
    let f = fixture("svt.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let plain = SvtParams {
        tau: Some(Threshold::Absolute(number(&f["tau"]))),
        stopping: Stopping::new(100_000, 1e-9),
        ..SvtParams::default()
    };
    let accelerated = SvtParams {
        accelerated: true,
        ..plain
    };
    let a = svt_complete(x.as_ref(), &mask, &plain).expect("plain");
    let b = svt_complete(x.as_ref(), &mask, &accelerated).expect("accelerated");
    let scale = max_diff(
        a.matrix.as_ref(),
        Mat::<f64>::zeros(x.nrows(), x.ncols()).as_ref(),
    );
    let diff = max_diff(a.matrix.as_ref(), b.matrix.as_ref());
    eprintln!(
        "plain {} iterations, accelerated {}, largest difference {diff:e} of {scale:.3}",
        a.solution.iterations, b.solution.iterations
    );
    assert!(diff < 1e-6 * scale, "{diff:e}");
    assert!(10 * b.solution.iterations < a.solution.iterations);
}

#[test]
fn svt_reports_non_convergence() {
    let f = fixture("svt.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let params = SvtParams {
        tau: Some(Threshold::Absolute(number(&f["tau"]))),
        step: Some(number(&f["delta"])),
        stopping: Stopping::new(10, 1e-12),
        ..SvtParams::default()
    };
    match svt_complete(x.as_ref(), &mask, &params) {
        Err(skelfilt_lowrank::LowRankError::NotConverged { iterations, residual }) => {
            assert_eq!(iterations, 10);
            assert!(residual > 1e-12 && residual.is_finite());
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

#[test]
fn rpca_recovers_low_rank_plus_sparse() {
    for svd in [SvdAlgorithm::Faer, SvdAlgorithm::Gram] {
        rpca_recovery(svd);
    }
}

fn rpca_recovery(svd: SvdAlgorithm) {
    let f = fixture("rpca.json");
    let d = matrix(&f["d"]);
    let l = matrix(&f["low_rank"]);
    let s = matrix(&f["sparse"]);
    let params = RpcaParams {
        stopping: Stopping::new(1000, 1e-10),
        svd,
        ..RpcaParams::default()
    };
    let out = rpca(d.as_ref(), &Mask::from_nan(d.as_ref()), &params).expect("rpca");
    let err_l = relative_error(out.low_rank.as_ref(), l.as_ref());
    let err_s = relative_error(out.sparse.as_ref(), s.as_ref());
    assert!(err_l < 1e-6, "low-rank relative error {err_l:e}");
    assert!(err_s < 1e-6, "sparse relative error {err_s:e}");
    assert_eq!(out.solution.rank, 2);

    // Robust completion: 10 % of the entries missing, excluded from the data fit.
    let dm = matrix(&f["d_missing"]);
    let mask = Mask::from_nan(dm.as_ref());
    assert!(mask.count_observed() < dm.nrows() * dm.ncols());
    let out = rpca(dm.as_ref(), &mask, &params).expect("rpca with missing");
    let err_l = relative_error(out.low_rank.as_ref(), l.as_ref());
    assert!(
        err_l < 1e-6,
        "low-rank relative error with missing entries {err_l:e}"
    );
}

#[test]
fn rpca_matches_the_inexact_alm_iterates() {
    // scripts/fixtures/gen_rpca_alm.py: Lin, Chen & Ma's Algorithm 5 by hand on data whose answer is not the
    // truth (rank 3 plus noise plus outliers, 8 % missing), so the iterates themselves are compared.
    let f = fixture("rpca_alm.json");
    let d = matrix(&f["d"]);
    let mask = Mask::from_nan(d.as_ref());
    assert!(mask.count_observed() < d.nrows() * d.ncols());
    for svd in [SvdAlgorithm::Faer, SvdAlgorithm::Gram] {
        let params = RpcaParams {
            rho: number(&f["rho"]),
            stopping: Stopping::new(count(&f["max_iterations"]), number(&f["tolerance"])),
            svd,
            ..RpcaParams::default()
        };
        let out = rpca(d.as_ref(), &mask, &params).expect("rpca");
        assert_eq!(out.solution.iterations, count(&f["iterations"]), "{svd:?}");
        let diff_l = max_diff(out.low_rank.as_ref(), matrix(&f["low_rank"]).as_ref());
        let diff_s = max_diff(out.sparse.as_ref(), matrix(&f["sparse"]).as_ref());
        assert!(
            diff_l < 1e-8 && diff_s < 1e-8,
            "{svd:?}: A {diff_l:e}, E {diff_s:e}"
        );
    }
}

#[test]
fn pca_fill_matches_numpy_and_truth() {
    let f = fixture("pca_fill.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let truth = matrix(&f["truth"]);
    // Coordinates reach 1500 (millimetre-like): compare relative to that scale.
    let scale = truth.norm_max();
    // Each column over its own standard deviation (`filled`), and one common scale, the default
    // (`filled_common`).
    let standardised = PcaFillParams {
        rank: RankRule::Fixed(count(&f["rank"])),
        standardise: true,
        ..PcaFillParams::default()
    };
    let common = PcaFillParams {
        standardise: false,
        ..standardised
    };
    for (params, reference) in [(standardised, "filled"), (common, "filled_common")] {
        let (filled, _) = pca_fill(x.as_ref(), &mask, &params).expect("pca fill");
        let diff = max_diff(filled.as_ref(), matrix(&f[reference]).as_ref());
        assert!(diff < 1e-11 * scale, "numpy parity ({reference}) {diff:e}");
        assert!(max_diff(filled.as_ref(), truth.as_ref()) < 1e-6);
    }
    // The default rank rule (Gavish-Donoho on the complete frames): on noise-free data its threshold falls among
    // the round-off singular values, so it may keep some of those beside the 3 real ones; the fill is still exact.
    let (filled_gd, solution) =
        pca_fill(x.as_ref(), &mask, &PcaFillParams::default()).expect("pca fill, defaults");
    assert!(
        solution.rank >= count(&f["rank"]),
        "Gavish-Donoho rank {}",
        solution.rank
    );
    assert!(max_diff(filled_gd.as_ref(), truth.as_ref()) < 1e-6);
    // Refining on all frames keeps the exact answer.
    let refined = PcaFillParams {
        refine: Some(Stopping::new(50, 1e-10)),
        ..standardised
    };
    let (filled, solution) = pca_fill(x.as_ref(), &mask, &refined).expect("refined pca fill");
    assert!(solution.iterations >= 2);
    assert!(max_diff(filled.as_ref(), truth.as_ref()) < 1e-6);
}

#[test]
fn nnmf_matches_numpy_reference() {
    let f = fixture("nnmf.json");
    let x = matrix(&f["x"]);
    let mask = Mask::from_nan(x.as_ref());
    let params = NnmfParams {
        rank: count(&f["rank"]),
        stopping: Stopping::new(count(&f["max_iterations"]), number(&f["tolerance"])),
        ..NnmfParams::default()
    };
    let out = nnmf(x.as_ref(), &mask, &params).expect("nnmf");
    assert_eq!(out.solution.iterations, count(&f["iterations"]));
    let diff = max_diff(out.matrix.as_ref(), matrix(&f["estimate"]).as_ref());
    assert!(diff < 1e-8, "numpy parity {diff:e}");
    // The shifted data are rank 3 plus a constant (rank 4) fitted with k = 3: close, not exact.
    let mut worst = 0.0_f64;
    for j in 0..x.ncols() {
        for i in 0..x.nrows() {
            if mask.get(i, j) {
                worst = worst.max((out.matrix[(i, j)] - x[(i, j)]).abs());
            }
        }
    }
    assert!(worst < 0.1, "fit {worst:e}");
}
