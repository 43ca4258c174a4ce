//! SVT for noisy data (`SvtParams::noise`, Cai, Candes & Shen 2010, eq. (3.13)): on a low-rank matrix with
//! Gaussian noise on its observed entries it ends on the noise bound `||P_Omega(X - M)||_F ~= eps` and is
//! closer to the noiseless matrix than exact completion, which reproduces the noise; the Gavish-Donoho noise
//! estimate does about as well as the true level; the answer is scale-free.

use skelfilt_lowrank::{Mask, Mat, Stopping, SvtParams, Threshold, svt_complete};
use skelfilt_testkit::Lcg;

const ROWS: usize = 80;
const COLS: usize = 30;
const SIGMA: f64 = 0.05;

/// A rank-3 matrix, the same with noise of standard deviation `SIGMA` and about `missing` of its entries `NaN`
/// (row 0 complete), and the mask.
fn problem(seed: u64, missing: f64) -> (Mat<f64>, Mat<f64>, Mask) {
    let mut rng = Lcg(seed);
    let truth = Mat::from_fn(ROWS, COLS, |t, c| {
        let (t, c) = (t as f64, c as f64);
        (0.12 * t + 0.7 * c).sin()
            + 0.5 * (0.05 * t).cos() * (0.3 * c).sin()
            + 0.01 * (t - 40.0) * (0.2 * c).cos()
    });
    let noisy = Mat::from_fn(ROWS, COLS, |t, c| {
        if t > 0 && rng.unit() < missing {
            f64::NAN
        } else {
            truth[(t, c)] + SIGMA * rng.normal()
        }
    });
    let mask = Mask::from_nan(noisy.as_ref());
    (truth, noisy, mask)
}

fn rms(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    let mut sum = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            sum += (a[(i, j)] - b[(i, j)]).powi(2);
        }
    }
    (sum / (a.nrows() * a.ncols()) as f64).sqrt()
}

fn observed_residual(x: &Mat<f64>, m: &Mat<f64>, mask: &Mask) -> f64 {
    let mut sum = 0.0;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if mask.get(i, j) {
                sum += (x[(i, j)] - m[(i, j)]).powi(2);
            }
        }
    }
    sum.sqrt()
}

fn params(noise: Option<Threshold>) -> SvtParams {
    SvtParams {
        noise,
        stopping: Stopping::new(3000, 1e-4),
        ..SvtParams::default()
    }
}

#[test]
fn acceleration_leaves_the_noisy_form_to_the_plain_iteration() {
    // `SvtParams::accelerated` speeds up exact completion (same fixed point, same error to the truth) and
    // leaves SVT for noisy data as it is: that form stops on its bound, which momentum meets farther from
    // the optimum.
    for seed in [1, 2, 3] {
        let (truth, noisy, mask) = problem(seed, 0.25);
        for noise in [None, Some(Threshold::Absolute(SIGMA))] {
            let plain = svt_complete(noisy.as_ref(), &mask, &params(noise)).unwrap();
            let accelerated = SvtParams {
                accelerated: true,
                ..params(noise)
            };
            let fast = svt_complete(noisy.as_ref(), &mask, &accelerated).unwrap();
            let (e_plain, e_fast) = (rms(&plain.matrix, &truth), rms(&fast.matrix, &truth));
            eprintln!(
                "seed {seed} noise {noise:?}: plain {e_plain:.4} ({} it), accelerated {e_fast:.4} ({} it)",
                plain.solution.iterations, fast.solution.iterations
            );
            if noise.is_some() {
                assert_eq!(fast, plain);
            } else {
                assert!((e_fast - e_plain).abs() < 0.01 * e_plain, "{e_fast} vs {e_plain}");
                assert!(2 * fast.solution.iterations < plain.solution.iterations);
            }
        }
    }
}

#[test]
fn noisy_svt_denoises_where_exact_completion_reproduces_the_noise() {
    for seed in [1, 2, 3] {
        let (truth, noisy, mask) = problem(seed, 0.25);
        let exact = svt_complete(noisy.as_ref(), &mask, &params(None)).unwrap();
        let bound = svt_complete(noisy.as_ref(), &mask, &params(Some(Threshold::Absolute(SIGMA)))).unwrap();
        let (e_exact, e_bound) = (rms(&exact.matrix, &truth), rms(&bound.matrix, &truth));
        eprintln!(
            "seed {seed}: rms error exact {e_exact:.4} ({} it, rank {}), noise bound {e_bound:.4} ({} it, rank {})",
            exact.solution.iterations, exact.solution.rank, bound.solution.iterations, bound.solution.rank
        );
        // Exact completion keeps the noise of the observed entries; the bound takes some of it out.
        assert!(e_exact > 0.9 * SIGMA, "{e_exact}");
        assert!(e_bound < 0.92 * e_exact, "{e_bound} vs {e_exact}");
        // The solution sits on the bound eps = sigma sqrt(|Omega|), within the tolerance.
        let eps = SIGMA * (mask.count_observed() as f64).sqrt();
        let r = observed_residual(&bound.matrix, &noisy, &mask);
        assert!(
            r <= eps * 1.01 && r >= 0.9 * eps,
            "residual {r} against eps {eps}"
        );
    }
}

#[test]
fn the_gavish_donoho_noise_estimate_matches_the_true_level_on_complete_data() {
    // Nothing missing: the estimator's own setting (with missing entries the mean-filled window it reads
    // counts the fill's error as noise and the bound is too loose).
    for seed in [1, 2] {
        let (truth, noisy, mask) = problem(seed, 0.0);
        let bound = svt_complete(noisy.as_ref(), &mask, &params(Some(Threshold::Absolute(SIGMA)))).unwrap();
        let estimated =
            svt_complete(noisy.as_ref(), &mask, &params(Some(Threshold::GavishDonoho(1.0)))).unwrap();
        let (e_bound, e_est) = (rms(&bound.matrix, &truth), rms(&estimated.matrix, &truth));
        let r = observed_residual(&estimated.matrix, &noisy, &mask) / (mask.count_observed() as f64).sqrt();
        eprintln!("seed {seed}: true bound {e_bound:.4}, estimated bound {e_est:.4}, estimated sigma {r:.4}");
        assert!((r - SIGMA).abs() < 0.15 * SIGMA, "estimated sigma {r}");
        assert!(
            e_est < SIGMA && (e_est - e_bound).abs() < 0.2 * e_bound,
            "{e_est} vs {e_bound}"
        );
    }
}

#[test]
fn noisy_svt_is_scale_free() {
    let (_, noisy, mask) = problem(4, 0.25);
    let base = svt_complete(noisy.as_ref(), &mask, &params(Some(Threshold::GavishDonoho(1.0)))).unwrap();
    for scale in [1e-3, 1e3] {
        let scaled = Mat::from_fn(ROWS, COLS, |i, j| scale * noisy[(i, j)]);
        let out = svt_complete(
            scaled.as_ref(),
            &mask,
            &params(Some(Threshold::GavishDonoho(1.0))),
        )
        .unwrap();
        assert_eq!(out.solution.iterations, base.solution.iterations, "scale {scale}");
        for j in 0..COLS {
            for i in 0..ROWS {
                let (a, b) = (out.matrix[(i, j)], scale * base.matrix[(i, j)]);
                assert!(
                    (a - b).abs() <= 1e-9 * b.abs().max(scale),
                    "scale {scale} at ({i}, {j}): {a} vs {b}"
                );
            }
        }
    }
}

#[test]
fn a_bad_noise_level_is_an_error_naming_it() {
    let (_, noisy, mask) = problem(5, 0.25);
    let err = svt_complete(noisy.as_ref(), &mask, &params(Some(Threshold::Absolute(-1.0)))).unwrap_err();
    assert!(err.to_string().contains("noise"), "{err}");
}
