//! Bone-length constraints: the running median, and the projections (tree, iterative, variance-weighted) on a
//! noisy chain with known lengths.

use skelfilt_filters::Pcg32;
use skelfilt_filters::constraints::{
    RunningMedian, bone_length, project_iterative, project_iterative_weighted, project_tree,
};

#[test]
fn running_median_is_robust_and_windowed() {
    let mut m = RunningMedian::<5>::new();
    assert!(m.is_empty() && m.median().is_nan());
    for v in [10.0, 11.0, f64::NAN, 1000.0, 9.0] {
        m.push(v);
    }
    assert_eq!(m.len(), 4);
    assert!((m.median() - 10.5).abs() < 1e-12);
    m.push(10.0);
    assert!((m.median() - 10.0).abs() < 1e-12, "an outlier does not move it");
    // The window drops the oldest: five large values replace everything.
    for _ in 0..5 {
        m.push(50.0);
    }
    assert!((m.median() - 50.0).abs() < 1e-12);
    m.clear();
    assert!(m.is_empty());
}

/// A 6-point tree (0 root; 0-1-2 and 0-3-4-5) and its lengths.
const BONES: [(usize, usize); 5] = [(0, 1), (1, 2), (0, 3), (3, 4), (4, 5)];
const LENGTHS: [f64; 5] = [300.0, 250.0, 400.0, 380.0, 120.0];

fn truth(rng: &mut Pcg32) -> Vec<f64> {
    let mut f = vec![0.0; 18];
    f[..3].copy_from_slice(&[100.0, 200.0, 900.0]);
    for (&(p, c), &l) in BONES.iter().zip(&LENGTHS) {
        let d = [rng.normal(), rng.normal(), rng.normal()];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        for a in 0..3 {
            f[3 * c + a] = f[3 * p + a] + l * d[a] / n;
        }
    }
    f
}

fn mean_error(a: &[f64], b: &[f64]) -> f64 {
    a.chunks(3)
        .zip(b.chunks(3))
        .map(|(x, y)| ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt())
        .sum::<f64>()
        / 6.0
}

#[test]
fn projections_restore_lengths_and_reduce_error() {
    let mut rng = Pcg32::new(4, 1);
    let (mut before, mut after_iter) = (0.0, 0.0);
    let mut scratch = vec![0.0; 18];
    for _ in 0..200 {
        let x = truth(&mut rng);
        let noisy: Vec<f64> = x.iter().map(|v| v + 20.0 * rng.normal()).collect();
        let mut tree = noisy.clone();
        project_tree(&mut tree, &mut scratch, &BONES, &LENGTHS);
        for (&(p, c), &l) in BONES.iter().zip(&LENGTHS) {
            assert!((bone_length(&tree, p, c) - l).abs() < 1e-9);
        }
        // The tree walk keeps the root.
        assert_eq!(tree[..3], noisy[..3]);
        let mut iter = noisy.clone();
        let worst = project_iterative(&mut iter, &BONES, &LENGTHS, 20);
        assert!(worst < 0.5, "{worst}");
        before += mean_error(&noisy, &x);
        after_iter += mean_error(&iter, &x);
    }
    assert!(
        after_iter < 0.9 * before,
        "iterative {after_iter} vs noisy {before}"
    );
}

#[test]
fn missing_points_are_left_alone() {
    let mut rng = Pcg32::new(5, 1);
    let mut f = truth(&mut rng);
    f[6..9].fill(f64::NAN); // point 2
    let mut scratch = vec![0.0; 18];
    let mut g = f.clone();
    project_tree(&mut g, &mut scratch, &BONES, &LENGTHS);
    assert!(g[6..9].iter().all(|v| v.is_nan()));
    assert!(
        g.iter()
            .enumerate()
            .all(|(i, v)| (6..9).contains(&i) || v.is_finite())
    );
    let worst = project_iterative(&mut f, &BONES, &LENGTHS, 3);
    assert!(worst.is_finite());
    assert!(f[6..9].iter().all(|v| v.is_nan()));
}

#[test]
fn weighted_projection_splits_by_variance() {
    let mut rng = Pcg32::new(6, 1);
    let x = truth(&mut rng);
    let noisy: Vec<f64> = x.iter().map(|v| v + 20.0 * rng.normal()).collect();
    // Equal weights (any scale) are the unweighted projection, bit for bit.
    let mut plain = noisy.clone();
    project_iterative(&mut plain, &BONES, &LENGTHS, 7);
    let mut equal = noisy.clone();
    project_iterative_weighted(&mut equal, &BONES, &LENGTHS, Some(&[3.5; 6]), 7);
    assert!(plain.iter().zip(&equal).all(|(a, b)| a.to_bits() == b.to_bits()));
    // A point of zero variance does not move; the lengths are still restored.
    let mut w = [1.0; 6];
    w[0] = 0.0;
    w[5] = 0.0;
    let mut pinned = noisy.clone();
    let worst = project_iterative_weighted(&mut pinned, &BONES, &LENGTHS, Some(&w), 200);
    assert!(worst < 1e-3, "{worst}");
    assert_eq!(pinned[..3], noisy[..3]);
    assert_eq!(pinned[15..18], noisy[15..18]);
    // One bone: the correction splits 1 : 3 by variance, along the bone.
    let bone = [(0, 1)];
    let mut f = vec![0.0, 0.0, 0.0, 400.0, 0.0, 0.0];
    project_iterative_weighted(&mut f, &bone, &[300.0], Some(&[1.0, 3.0]), 1);
    assert!(
        (f[0] - 25.0).abs() < 1e-12 && (f[3] - 325.0).abs() < 1e-12,
        "{f:?}"
    );
    assert!(f[1..3].iter().chain(&f[4..6]).all(|v| *v == 0.0));
    // An infinite variance takes the whole correction; NaN weights split equally.
    let mut f = vec![0.0, 0.0, 0.0, 400.0, 0.0, 0.0];
    project_iterative_weighted(&mut f, &bone, &[300.0], Some(&[f64::INFINITY, 2.0]), 1);
    assert!(
        (f[0] - 100.0).abs() < 1e-12 && (f[3] - 400.0).abs() < 1e-12,
        "{f:?}"
    );
    let mut f = vec![0.0, 0.0, 0.0, 400.0, 0.0, 0.0];
    project_iterative_weighted(&mut f, &bone, &[300.0], Some(&[f64::NAN, 2.0]), 1);
    assert!(
        (f[0] - 50.0).abs() < 1e-12 && (f[3] - 350.0).abs() < 1e-12,
        "{f:?}"
    );
}

#[test]
fn weighted_projection_beats_equal_split_when_variances_differ() {
    // Points 0, 2 and 5 are measured well (noise 2), the rest badly (noise 30): weighting by the true variances
    // lowers the error below the equal split.
    let mut rng = Pcg32::new(7, 1);
    let std = [2.0, 30.0, 2.0, 30.0, 30.0, 2.0];
    let variance: Vec<f64> = std.iter().map(|s| s * s).collect();
    let (mut equal_err, mut weighted_err) = (0.0, 0.0);
    for _ in 0..300 {
        let x = truth(&mut rng);
        let noisy: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, v)| v + std[i / 3] * rng.normal())
            .collect();
        let mut equal = noisy.clone();
        project_iterative(&mut equal, &BONES, &LENGTHS, 20);
        let mut weighted = noisy.clone();
        project_iterative_weighted(&mut weighted, &BONES, &LENGTHS, Some(&variance), 20);
        equal_err += mean_error(&equal, &x);
        weighted_err += mean_error(&weighted, &x);
    }
    assert!(
        weighted_err < 0.9 * equal_err,
        "weighted {weighted_err} vs equal {equal_err}"
    );
}
