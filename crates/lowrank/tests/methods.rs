//! Properties of the batch methods beyond the numpy fixtures: errors, Hankel embedding, imputation.

use skelfilt_lowrank::hankel::{hankel_average_into, hankel_embed, hankel_rows, hankel_solve};
use skelfilt_lowrank::{
    LowRankError, Mask, Mat, PcaFillParams, RankRule, SoftImputeParams, Stopping, SvdAlgorithm, SvtParams,
    Threshold, TsvdParams, TsvdWorkspace, gavish_donoho_omega, pca_fill, soft_impute, svt_complete,
    tsvd_denoise,
};

/// Frames x columns of a rank-2 travelling wave (every column a phase-shifted sinusoid).
fn wave(frames: usize, cols: usize) -> Mat<f64> {
    Mat::from_fn(frames, cols, |t, c| {
        (0.15 * t as f64 + 0.5 * c as f64).sin() + 0.2 * c as f64 * (0.15 * t as f64).cos()
    })
}

#[test]
fn gavish_donoho_omega_is_the_papers_curve() {
    // Gavish & Donoho 2014, Table IV: omega(1) = 2.858 (exact), the polynomial gives 2.86.
    assert!((gavish_donoho_omega(1.0) - 2.858).abs() < 0.01);
    // beta -> 0 tends to 4/sqrt(3) * ... ; the polynomial's intercept is 1.43.
    assert!((gavish_donoho_omega(0.0) - 1.43).abs() < 1e-12);
    assert!(gavish_donoho_omega(0.5) > gavish_donoho_omega(0.25));
}

#[test]
fn tsvd_imputes_missing_entries_of_a_low_rank_matrix() {
    let truth = wave(30, 8);
    let mut x = truth.clone();
    for t in 10..16 {
        x[(t, 2)] = f64::NAN;
        x[(t, 5)] = f64::NAN;
    }
    let params = TsvdParams {
        rank: RankRule::Fixed(2),
        stopping: Stopping::new(10_000, 1e-20),
        ..TsvdParams::default()
    };
    let out = tsvd_denoise(x.as_ref(), &Mask::from_nan(x.as_ref()), &params).expect("tsvd");
    assert!(out.solution.iterations > 1);
    assert!(
        (&out.denoised - &truth).norm_max() < 1e-6,
        "{}",
        (&out.denoised - &truth).norm_max()
    );
}

#[test]
#[expect(clippy::float_cmp, reason = "the embedding copies values bit for bit")]
fn hankel_embedding_round_trips_and_keeps_the_rank() {
    let x = wave(25, 4);
    let mask = Mask::from_nan(x.as_ref());
    let (h, h_mask) = hankel_embed(x.as_ref(), &mask, 6);
    assert_eq!((h.nrows(), h.ncols()), (hankel_rows(25, 6), 24));
    assert!(h_mask.is_complete());
    assert_eq!(h[(3, 2 * 4 + 1)], x[(5, 1)]);
    let mut back = Mat::zeros(25, 4);
    hankel_average_into(h.as_ref(), 6, back.as_mut());
    assert!((&back - &x).norm_max() < 1e-15);
    // A sinusoidal motion has an embedding of rank 2 whatever the depth: the bidiagonal SVD resolves the zero
    // singular values to round-off, the Gram path (the default) only to about sqrt(eps) s_max.
    for (svd, floor) in [(SvdAlgorithm::Faer, 1e-10), (SvdAlgorithm::Gram, 1e-7)] {
        let params = TsvdParams {
            svd,
            ..TsvdParams::default()
        };
        let s = tsvd_denoise(h.as_ref(), &h_mask, &params)
            .expect("svd")
            .singular_values;
        assert!(s[1] > 1.0 && s[2] < floor * s[0], "{svd:?}: {s:?}");
    }
}

#[test]
fn hankel_embedding_bridges_a_frame_missing_entirely() {
    let truth = wave(30, 4);
    let mut x = truth.clone();
    for c in 0..4 {
        x[(12, c)] = f64::NAN;
        x[(13, c)] = f64::NAN;
    }
    let mask = Mask::from_nan(x.as_ref());
    let params = TsvdParams {
        rank: RankRule::Fixed(2),
        stopping: Stopping::new(20_000, 1e-22),
        ..TsvdParams::default()
    };
    // Without the embedding the two empty rows carry no information.
    let plain = tsvd_denoise(x.as_ref(), &mask, &params).expect("plain");
    assert!((plain.denoised[(12, 0)] - truth[(12, 0)]).abs() > 1e-2);
    let (filled, _) = hankel_solve::<TsvdWorkspace>(x.as_ref(), &mask, 5, &params).expect("hankel");
    assert!(
        (&filled - &truth).norm_max() < 1e-6,
        "{}",
        (&filled - &truth).norm_max()
    );
}

#[test]
fn data_errors_name_the_entry() {
    let mut x = wave(10, 3);
    x[(4, 1)] = f64::INFINITY;
    let mask = Mask::all_observed(10, 3);
    let err = soft_impute(x.as_ref(), &mask, &SoftImputeParams::default()).expect_err("infinite");
    assert_eq!(
        err,
        LowRankError::NonFinite {
            row: 4,
            col: 1,
            value: f64::INFINITY
        }
    );
    assert!(err.to_string().contains("row) 4, column 1"));

    let none = Mask::all_missing(10, 3);
    assert_eq!(
        svt_complete(x.as_ref(), &none, &SvtParams::default()).expect_err("empty"),
        LowRankError::NoObservedEntries
    );

    let mut y = wave(10, 3);
    for t in 0..10 {
        y[(t, 2)] = f64::NAN;
    }
    let err =
        tsvd_denoise(y.as_ref(), &Mask::from_nan(y.as_ref()), &TsvdParams::default()).expect_err("column");
    assert_eq!(err, LowRankError::ColumnNeverObserved { col: 2 });

    let mut z = wave(10, 3);
    for t in 0..9 {
        z[(t, t % 3)] = f64::NAN;
    }
    let err =
        pca_fill(z.as_ref(), &Mask::from_nan(z.as_ref()), &PcaFillParams::default()).expect_err("complete");
    assert_eq!(
        err,
        LowRankError::TooFewCompleteFrames {
            complete: 1,
            needed: 2
        }
    );
}

#[test]
fn parameters_are_validated() {
    let x = wave(10, 3);
    let mask = Mask::from_nan(x.as_ref());
    let bad = SoftImputeParams {
        lambda: Threshold::Absolute(-1.0),
        ..SoftImputeParams::default()
    };
    assert!(matches!(
        soft_impute(x.as_ref(), &mask, &bad),
        Err(LowRankError::InvalidParameter { name: "lambda", .. })
    ));
    let bad = TsvdParams {
        rank: RankRule::Energy(1.5),
        ..TsvdParams::default()
    };
    assert!(matches!(
        TsvdWorkspace::new(10, 3, &bad),
        Err(LowRankError::InvalidParameter {
            name: "rank.energy",
            ..
        })
    ));
}

#[test]
#[should_panic(expected = "mask is 10x3, matrix is 9x3")]
fn shape_mismatch_panics() {
    let x = wave(9, 3);
    let _ = soft_impute(
        x.as_ref(),
        &Mask::all_observed(10, 3),
        &SoftImputeParams::default(),
    );
}
