//! Online probabilistic PCA: noise removed off a low-rank pose model, missing values filled, outliers gated,
//! translation handled apart, and no allocation per push.

use skelfilt_lowrank::{LowRankError, OnlinePpca, OnlinePpcaParams, Provenance, marchenko_pastur_median};
use skelfilt_testkit::{Lcg, allocations};

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

const POINTS: usize = 12;
const COLS: usize = 3 * POINTS;

/// A rank-3 "pose" (fixed shape plus three moving components) at frame `t`, placed at a drifting position.
fn truth(t: usize) -> [f64; COLS] {
    let s = t as f64 * 0.07;
    let mut x = [0.0; COLS];
    let drift = [
        0.01 * t as f64,
        1.0 + 0.3 * (0.05 * t as f64).sin(),
        -0.005 * t as f64,
    ];
    for (c, v) in x.iter_mut().enumerate() {
        let k = c as f64;
        *v = 0.4 * (0.7 * k).sin()
            + 0.2 * s.sin() * (0.3 * k).cos()
            + 0.15 * (1.7 * s).cos() * (0.11 * k + 0.4).sin()
            + 0.1 * (0.6 * s + 1.0).sin() * ((0.5 * k).cos() - 0.2)
            + drift[c % 3];
    }
    x
}

fn rms(a: &[f64], b: &[f64]) -> f64 {
    let s: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    (s / a.len() as f64).sqrt()
}

/// Pushes `frames` noisy frames (Gaussian, `sigma`), returning the RMS error of the outputs after frame
/// `after` and of the inputs over the same frames.
fn run(params: &OnlinePpcaParams, frames: usize, sigma: f64, after: usize) -> (f64, f64, OnlinePpca) {
    let mut ppca = OnlinePpca::new(COLS, params).expect("valid");
    let mut rng = Lcg(7);
    let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
    let (mut err, mut raw, mut n) = (0.0, 0.0, 0.0);
    for t in 0..frames {
        let x = truth(t);
        let z: Vec<f64> = x.iter().map(|v| v + sigma * rng.normal()).collect();
        ppca.push(&z, &mut out, &mut flags).expect("push");
        if t >= after {
            err += rms(&out, &x).powi(2);
            raw += rms(&z, &x).powi(2);
            n += 1.0;
        }
    }
    ((err / n).sqrt(), (raw / n).sqrt(), ppca)
}

#[test]
fn noise_off_the_pose_model_is_removed_and_its_level_estimated() {
    let params = OnlinePpcaParams::default();
    let (err, raw, ppca) = run(&params, 400, 0.02, 100);
    // Rank 3 of the 33 pose dimensions plus the 3 of the position: the kept noise is about sqrt(6 / 36) = 0.41
    // of it.
    assert!(err < 0.5 * raw, "output RMS {err} against input RMS {raw}");
    assert_eq!(ppca.rank(), 3, "the three moving components");
    let noise = ppca.noise_std().expect("fitted");
    assert!(
        (noise - 0.02).abs() < 0.2 * 0.02,
        "noise estimate {noise} against 0.02"
    );
}

#[test]
fn the_first_frames_pass_through_until_the_model_exists() {
    let params = OnlinePpcaParams {
        min_frames: 10,
        ..OnlinePpcaParams::default()
    };
    let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
    let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
    for t in 0..12 {
        let mut z = truth(t);
        z[4] = f64::NAN;
        let step = ppca.push(&z, &mut out, &mut flags).expect("push");
        if t < 10 {
            // Coordinate 4 is never seen: no frame is counted, so no model.
            assert!(!step.estimated, "frame {t}");
            assert!(out[4].is_nan() && flags[4] == Provenance::Missing, "frame {t}");
            assert_eq!(out[0].to_bits(), z[0].to_bits(), "frame {t}");
            assert_eq!(flags[0], Provenance::Measured, "frame {t}");
        }
    }
    assert_eq!(ppca.noise_std(), None, "never fitted");
    // Once it is seen, frames count from there.
    for t in 12..40 {
        let z = truth(t);
        let step = ppca.push(&z, &mut out, &mut flags).expect("push");
        assert_eq!(step.estimated, t >= 22, "frame {t}");
    }
}

#[test]
fn missing_values_are_filled_from_the_observed_ones() {
    let params = OnlinePpcaParams {
        noise_floor: 1e-6,
        ..OnlinePpcaParams::default()
    };
    let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
    let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
    for t in 0..200 {
        let x = truth(t);
        let mut z = x;
        if t >= 100 {
            z[3 * (t % POINTS)..3 * (t % POINTS) + 3].fill(f64::NAN);
            z[(7 * t + 1) % COLS] = f64::NAN;
        }
        let step = ppca.push(&z, &mut out, &mut flags).expect("push");
        if t >= 100 {
            assert!(step.estimated);
            for c in 0..COLS {
                let want = if z[c].is_nan() {
                    Provenance::Filled
                } else {
                    Provenance::Filtered
                };
                assert_eq!(flags[c], want, "frame {t} coordinate {c}");
                assert!(
                    (out[c] - x[c]).abs() < 1e-5,
                    "frame {t} coordinate {c}: {} against {}",
                    out[c],
                    x[c]
                );
            }
        }
    }
}

#[test]
fn keep_observed_passes_measured_values_through() {
    let params = OnlinePpcaParams {
        keep_observed: true,
        ..OnlinePpcaParams::default()
    };
    let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
    let mut rng = Lcg(3);
    let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
    for t in 0..80 {
        let mut z: Vec<f64> = truth(t).iter().map(|v| v + 0.01 * rng.normal()).collect();
        if t > 40 {
            z[5] = f64::NAN;
        }
        ppca.push(&z, &mut out, &mut flags).expect("push");
        if t > 40 {
            for c in 0..COLS {
                if c == 5 {
                    assert_eq!(flags[c], Provenance::Filled);
                    assert!(out[c].is_finite());
                } else {
                    assert_eq!(out[c].to_bits(), z[c].to_bits(), "frame {t} coordinate {c}");
                    assert_eq!(flags[c], Provenance::Measured);
                }
            }
        }
    }
}

#[test]
fn an_outlier_is_gated_and_re_estimated() {
    let sigma = 0.01;
    for gate in [Some(3.5), None] {
        let params = OnlinePpcaParams {
            outliers: gate,
            ..OnlinePpcaParams::default()
        };
        let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
        let mut rng = Lcg(5);
        let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
        let mut worst: f64 = 0.0;
        let mut rejected = 0;
        for t in 0..300 {
            let x = truth(t);
            let mut z: Vec<f64> = x.iter().map(|v| v + sigma * rng.normal()).collect();
            let bad = (5 * t) % COLS;
            if t >= 100 {
                z[bad] += 0.5;
            }
            let step = ppca.push(&z, &mut out, &mut flags).expect("push");
            if t >= 100 {
                worst = worst.max((out[bad] - x[bad]).abs());
                rejected += step.rejected;
                if gate.is_some() {
                    assert_eq!(flags[bad], Provenance::Rejected, "frame {t}");
                } else {
                    assert_eq!(flags[bad], Provenance::Filtered, "frame {t}");
                }
            }
        }
        if gate.is_some() {
            assert!(worst < 6.0 * sigma, "gated: worst error {worst} at the outlier");
            // The outliers, and a few noise values beyond 3.5 sigma (36 values a frame, p = 4.7e-4 each).
            assert!(
                (200..=215).contains(&rejected),
                "{rejected} rejected over 200 outliers"
            );
        } else {
            assert_eq!(rejected, 0);
            assert!(
                worst > 0.1,
                "ungated: the outlier leaks into its estimate ({worst})"
            );
        }
    }
}

#[test]
fn a_drifting_position_does_not_change_the_shape_estimate() {
    let mut rng = Lcg(9);
    let noise: Vec<Vec<f64>> = (0..200)
        .map(|_| (0..COLS).map(|_| 0.01 * rng.normal()).collect())
        .collect();
    let run = |offset: &dyn Fn(usize) -> [f64; 3]| {
        let mut ppca = OnlinePpca::new(COLS, &OnlinePpcaParams::default()).expect("valid");
        let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
        let mut outs = Vec::new();
        for (t, e) in noise.iter().enumerate() {
            let o = offset(t);
            let mut z: Vec<f64> = truth(t)
                .iter()
                .zip(e)
                .enumerate()
                .map(|(c, (x, e))| x + e + o[c % 3])
                .collect();
            if t % 3 == 0 {
                z[(t * 11) % COLS] = f64::NAN;
            }
            ppca.push(&z, &mut out, &mut flags).expect("push");
            outs.push(
                out.iter()
                    .enumerate()
                    .map(|(c, v)| v - o[c % 3])
                    .collect::<Vec<f64>>(),
            );
        }
        outs
    };
    let still = run(&|_| [0.0; 3]);
    let walking = run(&|t| [3.0 * t as f64, -0.5 * t as f64, 20.0 + (0.1 * t as f64).sin()]);
    for (t, (a, b)) in still.iter().zip(&walking).enumerate() {
        for (c, (x, y)) in a.iter().zip(b).enumerate() {
            assert_eq!(x.is_nan(), y.is_nan(), "frame {t} coordinate {c}");
            assert!(
                x.is_nan() || (x - y).abs() < 1e-8 * (1.0 + 3.0 * t as f64),
                "frame {t} coordinate {c}: {x} against {y}"
            );
        }
    }
}

#[test]
fn the_model_check_keeps_a_pose_the_model_has_not_seen() {
    let novel = |t: usize| {
        let mut x = truth(t);
        for (c, v) in x.iter_mut().enumerate().take(12) {
            *v += 0.3 * (c as f64 * 1.3).cos();
        }
        x
    };
    let mut errors = Vec::new();
    for mismatch in [Some(1.5), None] {
        let params = OnlinePpcaParams {
            mismatch,
            outliers: None,
            ..OnlinePpcaParams::default()
        };
        let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
        let mut rng = Lcg(2);
        let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
        for t in 0..200 {
            let z: Vec<f64> = truth(t).iter().map(|v| v + 0.01 * rng.normal()).collect();
            ppca.push(&z, &mut out, &mut flags).expect("push");
        }
        // The first frame of a new pose: the model has never seen it.
        let x = novel(200);
        let z: Vec<f64> = x.iter().map(|v| v + 0.01 * rng.normal()).collect();
        ppca.push(&z, &mut out, &mut flags).expect("push");
        errors.push(rms(&out, &x));
    }
    assert!(
        errors[0] < 0.5 * errors[1],
        "with the check {}, without {}",
        errors[0],
        errors[1]
    );
}

#[test]
fn forgetting_follows_a_change_of_activity() {
    // The components change at frame 300; with a memory of 30 frames the model follows.
    let changed = |t: usize| {
        let s = t as f64 * 0.07;
        let mut x = [0.0; COLS];
        for (c, v) in x.iter_mut().enumerate() {
            let k = c as f64;
            *v = 0.4 * (0.7 * k).sin()
                + 0.25 * s.cos() * (0.9 * k).sin()
                + 0.15 * (1.3 * s).sin() * (0.2 * k).cos();
        }
        x
    };
    let mut errs = Vec::new();
    for memory in [None, Some(30.0)] {
        let params = OnlinePpcaParams {
            memory_frames: memory,
            ..OnlinePpcaParams::default()
        };
        let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
        let mut rng = Lcg(4);
        let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
        let mut e = 0.0;
        for t in 0..600 {
            let x = if t < 300 { truth(t) } else { changed(t) };
            let z: Vec<f64> = x.iter().map(|v| v + 0.02 * rng.normal()).collect();
            ppca.push(&z, &mut out, &mut flags).expect("push");
            if t >= 400 {
                e += rms(&out, &x).powi(2);
            }
        }
        errs.push((e / 200.0).sqrt());
    }
    assert!(
        errs[1] < errs[0],
        "with memory {} against without {}",
        errs[1],
        errs[0]
    );
}

#[test]
fn marchenko_pastur_median_is_within_half_a_percent() {
    // Medians of the Marchenko-Pastur law: its density integrated by scipy.integrate.quad, the median found by
    // scipy.optimize.brentq.
    for (beta, exact) in [(0.05, 0.9833), (0.25, 0.916), (0.5, 0.8305), (1.0, 0.6528)] {
        let mu = marchenko_pastur_median(beta);
        assert!(
            (mu - exact).abs() < 0.005 * exact,
            "beta {beta}: {mu} against {exact}"
        );
    }
}

#[test]
fn bad_parameters_are_named() {
    let cases: [(OnlinePpcaParams, &str); 7] = [
        (
            OnlinePpcaParams {
                min_frames: 1,
                ..OnlinePpcaParams::default()
            },
            "min_frames",
        ),
        (
            OnlinePpcaParams {
                memory_frames: Some(0.0),
                ..OnlinePpcaParams::default()
            },
            "memory_frames",
        ),
        (
            OnlinePpcaParams {
                refresh: 0,
                ..OnlinePpcaParams::default()
            },
            "refresh",
        ),
        (
            OnlinePpcaParams {
                noise_floor: 0.0,
                ..OnlinePpcaParams::default()
            },
            "noise_floor",
        ),
        (
            OnlinePpcaParams {
                max_rejected: 0.0,
                ..OnlinePpcaParams::default()
            },
            "max_rejected",
        ),
        (
            OnlinePpcaParams {
                mismatch: Some(0.5),
                ..OnlinePpcaParams::default()
            },
            "mismatch",
        ),
        (
            OnlinePpcaParams {
                max_rejections: Some(0),
                ..OnlinePpcaParams::default()
            },
            "max_rejections",
        ),
    ];
    for (params, name) in cases {
        match OnlinePpca::new(COLS, &params) {
            Err(LowRankError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    match OnlinePpca::new(31, &OnlinePpcaParams::default()) {
        Err(LowRankError::InvalidParameter { name, .. }) => assert_eq!(name, "n"),
        other => panic!("{other:?}"),
    }
    assert!(
        OnlinePpca::new(
            31,
            &OnlinePpcaParams {
                translation: false,
                ..OnlinePpcaParams::default()
            }
        )
        .is_ok()
    );
}

#[test]
fn push_does_not_allocate() {
    for memory in [None, Some(50.0)] {
        let params = OnlinePpcaParams {
            memory_frames: memory,
            ..OnlinePpcaParams::default()
        };
        let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
        let mut rng = Lcg(1);
        let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
        let frames: Vec<Vec<f64>> = (0..120)
            .map(|t| {
                let mut z: Vec<f64> = truth(t).iter().map(|v| v + 0.02 * rng.normal()).collect();
                if t % 4 == 0 {
                    z[t % COLS] = f64::NAN;
                }
                if t % 7 == 0 {
                    z[(3 * t) % COLS] += 1.0;
                }
                z
            })
            .collect();
        for z in &frames[..5] {
            ppca.push(z, &mut out, &mut flags).expect("push");
        }
        let before = allocations();
        let mut rejected = 0;
        for z in &frames[5..] {
            rejected += ppca.push(z, &mut out, &mut flags).expect("push").rejected;
        }
        assert_eq!(
            allocations() - before,
            0,
            "allocations in push (memory {memory:?})"
        );
        assert!(rejected > 0, "the gate ran");
    }
}

#[test]
fn a_coordinate_off_the_model_for_good_is_trusted_after_two_frames() {
    for limit in [Some(2), None] {
        let params = OnlinePpcaParams {
            max_rejections: limit,
            mismatch: None,
            ..OnlinePpcaParams::default()
        };
        let mut ppca = OnlinePpca::new(COLS, &params).expect("valid");
        let mut rng = Lcg(6);
        let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
        for t in 0..150 {
            let mut z: Vec<f64> = truth(t).iter().map(|v| v + 0.01 * rng.normal()).collect();
            // From frame 100 on, coordinate 7 moves in a way the model has never seen.
            if t >= 100 {
                z[7] += 0.4;
            }
            ppca.push(&z, &mut out, &mut flags).expect("push");
            if t >= 100 {
                let gated = limit.is_none() || t < 102;
                let want = if gated {
                    Provenance::Rejected
                } else {
                    Provenance::Filtered
                };
                assert_eq!(flags[7], want, "frame {t}, limit {limit:?}");
            }
        }
    }
}
