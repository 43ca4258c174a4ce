//! Column centring, the Gavish-Donoho soft threshold, and truncated SVD with missing entries at the
//! Gavish-Donoho rank (the case that did not converge before it filled first).

use skelfilt_lowrank::{
    Centred, Mask, Mat, RankRule, SoftImputeParams, SoftImputeWorkspace, Stopping, Threshold, TsvdParams,
    WindowMethod, gavish_donoho_soft_threshold, gavish_donoho_threshold, tsvd_denoise,
};

/// A deterministic pseudo-random number in [-1, 1) (xorshift), so the test needs no generator crate.
fn noise(state: &mut u64) -> f64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// Frames x columns of a rank-3 motion about a large offset per column (a body far from the origin).
fn motion(frames: usize, cols: usize, offset: f64) -> Mat<f64> {
    Mat::from_fn(frames, cols, |t, c| {
        let t = t as f64 * 0.05;
        let c = c as f64;
        offset + 0.1 * c + (t + 0.3 * c).sin() * 0.3 + (2.0 * t).cos() * 0.01 * c + 0.2 * (0.5 * t).sin()
    })
}

#[test]
fn centring_makes_a_method_translation_equivariant() {
    let (frames, cols) = (40, 12);
    let base = motion(frames, cols, 0.0);
    let mut mask = Mask::all_observed(frames, cols);
    for t in (3..frames).step_by(5) {
        mask.set(t, t % cols, false);
    }
    let params = SoftImputeParams {
        lambda: Threshold::Absolute(0.05),
        stopping: Stopping::new(5000, 1e-14),
        ..SoftImputeParams::default()
    };
    let shift = |k: usize| 1000.0 + 10.0 * k as f64;
    let moved = Mat::from_fn(frames, cols, |t, c| base[(t, c)] + shift(c));
    let mut a = Centred::<SoftImputeWorkspace>::with_shape(frames, cols, &params).expect("workspace");
    let mut b = Centred::<SoftImputeWorkspace>::with_shape(frames, cols, &params).expect("workspace");
    let (mut ea, mut eb) = (Mat::zeros(frames, cols), Mat::zeros(frames, cols));
    a.solve(base.as_ref(), &mask, ea.as_mut(), false).expect("base");
    b.solve(moved.as_ref(), &mask, eb.as_mut(), false).expect("moved");
    for c in 0..cols {
        assert!((b.means()[c] - a.means()[c] - shift(c)).abs() < 1e-9);
        for t in 0..frames {
            assert!(
                (eb[(t, c)] - ea[(t, c)] - shift(c)).abs() < 1e-8,
                "({t}, {c}): {} vs {}",
                eb[(t, c)],
                ea[(t, c)] + shift(c)
            );
        }
    }
    // Uncentred, the same shrinkage biases the moved data: the mean pose is shrunk too.
    let loose = SoftImputeParams {
        stopping: Stopping::new(5000, 1e-9),
        ..params
    };
    let mut plain = SoftImputeWorkspace::with_shape(frames, cols, &loose).expect("workspace");
    let mut ep = Mat::zeros(frames, cols);
    plain
        .solve(moved.as_ref(), &mask, ep.as_mut(), false)
        .expect("plain");
    let err = |e: &Mat<f64>| {
        let mut s = 0.0;
        for c in 0..cols {
            for t in 0..frames {
                s += (e[(t, c)] - moved[(t, c)]).powi(2);
            }
        }
        (s / (frames * cols) as f64).sqrt()
    };
    assert!(err(&eb) < err(&ep), "centred {} vs plain {}", err(&eb), err(&ep));
}

#[test]
fn gavish_donoho_soft_threshold_sits_at_the_noise_edge() {
    // Pure white noise of standard deviation sigma: the largest singular value is near the bulk edge
    // sigma (sqrt(m) + sqrt(n)), and the estimated edge must be close to it.
    let (m, n, sigma) = (200, 50, 0.5);
    let mut state = 0x9e37_79b9_7f4a_7c15;
    // Uniform on [-a, a) has standard deviation a / sqrt(3).
    let a = sigma * 3f64.sqrt();
    let x = Mat::from_fn(m, n, |_, _| a * noise(&mut state));
    let svd = x.as_ref().svd().expect("svd");
    let values: Vec<f64> = (0..n).map(|i| svd.S()[i]).collect();
    let edge = gavish_donoho_soft_threshold(&values, m, n);
    let bulk = sigma * ((m as f64).sqrt() + (n as f64).sqrt());
    assert!((edge / bulk - 1.0).abs() < 0.1, "edge {edge} vs bulk edge {bulk}");
    assert!(
        (values[0] / bulk - 1.0).abs() < 0.1,
        "top singular value {} vs {bulk}",
        values[0]
    );
    // And below the hard threshold, which sits above the bulk.
    assert!(edge < gavish_donoho_threshold(&values, m, n));
}

#[test]
fn truncated_svd_with_missing_entries_converges_at_the_gavish_donoho_rank() {
    let (frames, cols) = (300, 60);
    let truth = motion(frames, cols, 1.0);
    let mut state = 7;
    let mut x = Mat::from_fn(frames, cols, |t, c| truth[(t, c)] + 0.01 * noise(&mut state));
    let mut missing = 0;
    for t in 0..frames {
        for c in 0..cols {
            if noise(&mut state) < -0.8 {
                x[(t, c)] = f64::NAN;
                missing += 1;
            }
        }
    }
    assert!(missing > frames * cols / 20);
    let params = TsvdParams {
        rank: RankRule::GavishDonoho,
        stopping: Stopping::new(500, 1e-10),
        ..TsvdParams::default()
    };
    let out = tsvd_denoise(x.as_ref(), &Mask::from_nan(x.as_ref()), &params).expect("converges");
    let mut sum = 0.0;
    for t in 0..frames {
        for c in 0..cols {
            if !x[(t, c)].is_finite() {
                sum += (out.denoised[(t, c)] - truth[(t, c)]).powi(2);
            }
        }
    }
    let rmse = (sum / missing as f64).sqrt();
    // The noise has a standard deviation of 0.01 / sqrt(3) = 0.0058; the gaps are filled to about that.
    assert!(
        rmse < 0.01,
        "missing-entry RMSE {rmse}, rank {}",
        out.solution.rank
    );
}
