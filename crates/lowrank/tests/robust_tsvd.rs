//! Robust truncated SVD (`TsvdParams::outliers`, alternating projections in the manner of AltProj): on a planted
//! low-rank matrix with dense uniform noise and sparse large outliers, the outlier step finds the outliers,
//! keeps the dense noise, and brings the error down to what the same matrix without outliers gives.

use skelfilt_lowrank::{
    LowRankError, Mask, Mat, MatRef, OutlierTrim, RankRule, TsvdParams, TsvdWorkspace, WindowMethod,
};
use skelfilt_testkit::Lcg;

const ROWS: usize = 80;
const COLS: usize = 40;

/// A rank-3 matrix, the same plus uniform noise in [-0.1, 0.1], and the positions of the outliers (6 % of the
/// entries, each moved by +-U(0.5, 1.5)) in a copy of the noisy one.
fn planted() -> (Mat<f64>, Mat<f64>, Mat<f64>, Vec<bool>) {
    let mut rng = Lcg(41);
    let u = Mat::from_fn(ROWS, 3, |_, _| rng.symmetric());
    let v = Mat::from_fn(COLS, 3, |_, _| rng.symmetric());
    let truth = &u * v.transpose();
    let noisy = Mat::from_fn(ROWS, COLS, |i, j| truth[(i, j)] + 0.1 * rng.symmetric());
    let mut outlier = vec![false; ROWS * COLS];
    let mut corrupted = noisy.clone();
    for j in 0..COLS {
        for i in 0..ROWS {
            if rng.unit() < 0.06 {
                let size = 0.5 + rng.unit();
                corrupted[(i, j)] += if rng.unit() < 0.5 { -size } else { size };
                outlier[i * COLS + j] = true;
            }
        }
    }
    (truth, noisy, corrupted, outlier)
}

fn rms(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    let mut sum = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            sum += (a[(i, j)] - b[(i, j)]).powi(2);
        }
    }
    (sum / (a.nrows() * a.ncols()) as f64).sqrt()
}

fn solve(data: &Mat<f64>, params: &TsvdParams) -> (Mat<f64>, TsvdWorkspace) {
    let mask = Mask::all_observed(ROWS, COLS);
    let mut ws = TsvdWorkspace::new(ROWS, COLS, params).expect("valid parameters");
    let mut out = Mat::zeros(ROWS, COLS);
    ws.denoise_into(data.as_ref(), &mask, out.as_mut())
        .expect("solves");
    (out, ws)
}

#[test]
fn the_outlier_step_finds_the_outliers_and_removes_their_error() {
    let (truth, noisy, corrupted, outlier) = planted();
    let plain = TsvdParams {
        rank: RankRule::Fixed(3),
        ..TsvdParams::default()
    };
    let robust = TsvdParams {
        outliers: Some(OutlierTrim::default()),
        ..plain
    };
    let (reference, _) = solve(&noisy, &plain);
    let (fooled, _) = solve(&corrupted, &plain);
    let (cleaned, ws) = solve(&corrupted, &robust);
    let (e_ref, e_fooled, e_clean) = (
        rms(reference.as_ref(), truth.as_ref()),
        rms(fooled.as_ref(), truth.as_ref()),
        rms(cleaned.as_ref(), truth.as_ref()),
    );
    eprintln!("rms error: without outliers {e_ref:.4}, plain {e_fooled:.4}, robust {e_clean:.4}");
    assert!(e_clean < 0.5 * e_fooled, "{e_clean} against {e_fooled}");
    assert!(
        e_clean < 1.5 * e_ref,
        "{e_clean} against {e_ref} without outliers"
    );
    let inliers = ws.inliers().expect("trimming on");
    let (mut found, mut kept, mut planted_count, mut clean_count) = (0, 0, 0, 0);
    for i in 0..ROWS {
        for j in 0..COLS {
            if outlier[i * COLS + j] {
                planted_count += 1;
                found += usize::from(!inliers.get(i, j));
            } else {
                clean_count += 1;
                kept += usize::from(inliers.get(i, j));
            }
        }
    }
    assert!(
        found * 10 >= planted_count * 9,
        "found {found} of {planted_count} outliers"
    );
    assert!(
        kept * 100 >= clean_count * 99,
        "kept {kept} of {clean_count} clean entries"
    );
}

#[test]
fn dense_noise_alone_is_not_trimmed() {
    let (_, noisy, _, _) = planted();
    let plain = TsvdParams {
        rank: RankRule::Fixed(3),
        ..TsvdParams::default()
    };
    let robust = TsvdParams {
        outliers: Some(OutlierTrim::default()),
        ..plain
    };
    let (a, _) = solve(&noisy, &plain);
    let (b, ws) = solve(&noisy, &robust);
    assert_eq!(ws.inliers().expect("trimming on").count_observed(), ROWS * COLS);
    assert!(rms(a.as_ref(), b.as_ref()) == 0.0, "no outlier, no change");
}

#[test]
fn bad_outlier_parameters_are_named() {
    let bad = |params: TsvdParams, name: &str| match TsvdWorkspace::with_shape(4, 4, &params) {
        Err(LowRankError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
        other => panic!("{name}: {other:?}"),
    };
    let trim = |threshold, passes| TsvdParams {
        outliers: Some(OutlierTrim { threshold, passes }),
        ..TsvdParams::default()
    };
    bad(trim(0.0, 3), "outliers.threshold");
    bad(trim(f64::NAN, 3), "outliers.threshold");
    bad(trim(3.0, 0), "outliers.passes");
    bad(
        TsvdParams {
            keep_observed: true,
            ..trim(3.0, 3)
        },
        "outliers",
    );
}
