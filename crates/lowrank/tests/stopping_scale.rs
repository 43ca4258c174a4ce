//! The imputation loops' stopping rules are scale-free: the same problem in other units (scaled by `1e-3` and by
//! `1e3`) stops after the same number of iterations with the scaled answer.

use skelfilt_lowrank::{
    Mask, Mat, RankRule, SoftImputeParams, Solution, Stopping, SvtParams, Threshold, TsvdParams, soft_impute,
    svt_complete, tsvd_denoise,
};

/// A rank-3 motion-like matrix (an offset, a travelling wave and a drift) of `frames x cols`, with about 15% of
/// its entries missing (`NaN`) in a fixed pseudo-random pattern; row 0 is complete.
fn problem(frames: usize, cols: usize) -> Mat<f64> {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    Mat::from_fn(frames, cols, |t, c| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let missing = t > 0 && (state >> 33) % 100 < 15;
        if missing {
            f64::NAN
        } else {
            let (t, c) = (t as f64, c as f64);
            1.0 + 0.1 * c + (0.12 * t + 0.7 * c).sin() + 0.02 * t * (0.3 * c).cos()
        }
    })
}

/// Solves `x` at scales `1`, `1e-3` and `1e3` with `solve`, and checks that each scaled solve took as many
/// iterations as the unscaled one and returned its answer scaled (to `1e-9` relative).
fn assert_scale_free(name: &str, x: &Mat<f64>, solve: impl Fn(&Mat<f64>, &Mask) -> (Mat<f64>, Solution)) {
    let mask = Mask::from_nan(x.as_ref());
    assert!(!mask.is_complete(), "the problem must have missing entries");
    let (base, base_solution) = solve(x, &mask);
    assert!(base_solution.iterations > 1, "{name}: {base_solution:?}");
    for scale in [1e-3, 1e3] {
        let scaled = Mat::from_fn(x.nrows(), x.ncols(), |i, j| scale * x[(i, j)]);
        let (out, solution) = solve(&scaled, &mask);
        assert_eq!(
            solution.iterations, base_solution.iterations,
            "{name} at scale {scale}: {solution:?} against {base_solution:?}"
        );
        assert_eq!(solution.rank, base_solution.rank, "{name} at scale {scale}");
        let error = Mat::from_fn(x.nrows(), x.ncols(), |i, j| out[(i, j)] / scale - base[(i, j)]);
        assert!(
            error.norm_max() <= 1e-9 * base.norm_max(),
            "{name} at scale {scale}: answer off by {}",
            error.norm_max()
        );
    }
}

#[test]
fn truncated_svd_imputation_stops_at_the_same_iteration_in_any_units() {
    let x = problem(80, 12);
    for rank in [RankRule::Fixed(3), RankRule::GavishDonoho] {
        let params = TsvdParams {
            rank,
            stopping: Stopping::new(2000, 1e-12),
            ..TsvdParams::default()
        };
        assert_scale_free(&format!("tsvd {rank:?}"), &x, |x, mask| {
            let out = tsvd_denoise(x.as_ref(), mask, &params).expect("tsvd");
            (out.denoised, out.solution)
        });
    }
}

#[test]
fn soft_impute_stops_at_the_same_iteration_in_any_units() {
    let x = problem(80, 12);
    for lambda in [Threshold::Relative(0.01), Threshold::GavishDonoho(1.0)] {
        let params = SoftImputeParams {
            lambda,
            stopping: Stopping::new(5000, 1e-10),
            ..SoftImputeParams::default()
        };
        assert_scale_free(&format!("soft_impute {lambda:?}"), &x, |x, mask| {
            let out = soft_impute(x.as_ref(), mask, &params).expect("soft_impute");
            (out.matrix, out.solution)
        });
    }
}

#[test]
fn svt_stops_at_the_same_iteration_in_any_units() {
    let x = problem(80, 12);
    for tau in [None, Some(Threshold::Relative(0.5))] {
        let params = SvtParams {
            tau,
            stopping: Stopping::new(5000, 1e-5),
            ..SvtParams::default()
        };
        assert_scale_free(&format!("svt {tau:?}"), &x, |x, mask| {
            let out = svt_complete(x.as_ref(), mask, &params).expect("svt");
            (out.matrix, out.solution)
        });
    }
}
