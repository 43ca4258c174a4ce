//! Proves that a step of the low-dimensional Kalman filter and of the dictionary coder does not allocate once
//! they are built (full frames, frames with missing coordinates, fully missing frames, stale timestamps).

use skelfilt_lowrank::{
    Components, DictionaryFilter, DictionaryModel, DictionaryModelParams, KsvdParams, LowDimFilterParams,
    LowDimKalman, LowDimModel, LowDimParams, Mat, Provenance,
};
use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

const POINTS: usize = 6;
const COLS: usize = 3 * POINTS;

/// A rank-3 motion drifting in space; point 1 missing in frames 30..40, frame 45 missing entirely.
fn frame(t: usize, out: &mut [f64; COLS]) {
    let s = t as f64 * 0.01;
    for (c, v) in out.iter_mut().enumerate() {
        let k = c as f64;
        *v = 0.1 * (s + 0.3 * k).sin() + 0.05 * (2.0 * s).cos() * (0.1 * k).cos() + 0.01 * k + 0.2 * s;
    }
    if (30..40).contains(&t) {
        out[3..6].fill(f64::NAN);
    }
    if t == 45 {
        out.fill(f64::NAN);
    }
}

fn training() -> Mat<f64> {
    let mut x = [0.0; COLS];
    Mat::from_fn(300, COLS, |t, c| {
        frame(t + 100, &mut x);
        x[c]
    })
}

#[test]
fn lowdim_kalman_step_does_not_allocate() {
    let model = LowDimModel::fit(
        &[training().as_ref()],
        &LowDimParams {
            components: Components::Rank(4),
            rate_hz: 100.0,
            ..LowDimParams::default()
        },
    )
    .expect("fit");
    let params = LowDimFilterParams::new(0.01, 1.0, 5, Some(6.0), false).expect("params");
    let mut filter = LowDimKalman::new(&model, params);
    let (mut x, mut out, mut flags) = ([0.0; COLS], [0.0; COLS], [Provenance::Missing; COLS]);
    frame(0, &mut x);
    filter.step(0, &x, &mut out, &mut flags);
    let before = allocations();
    let mut filled = 0;
    for t in 1..60 {
        frame(t, &mut x);
        let t_ns = i64::try_from(t).expect("small") * 10_000_000;
        filter.step(t_ns, &x, &mut out, &mut flags);
        // A repeated timestamp takes the stale path.
        filter.step(t_ns, &x, &mut out, &mut flags);
        filled += flags.iter().filter(|&&f| f == Provenance::Filled).count();
        assert!(out.iter().all(|v| v.is_finite()), "frame {t}");
    }
    assert_eq!(allocations() - before, 0, "LowDimKalman::step allocated");
    assert_eq!(filled, 30, "point 1's gap is filled");
}

#[test]
fn dictionary_step_does_not_allocate() {
    let model = DictionaryModel::fit(
        &[training().as_ref()],
        &DictionaryModelParams {
            ksvd: KsvdParams {
                atoms: 12,
                sparsity: 3,
                iterations: 5,
                seed: 1,
                centre: true,
            },
            translation: true,
        },
    )
    .expect("fit");
    let mut coder = DictionaryFilter::new(model, None, false).expect("coder");
    let (mut x, mut out, mut flags) = ([0.0; COLS], [0.0; COLS], [Provenance::Missing; COLS]);
    frame(0, &mut x);
    coder.step(&x, &mut out, &mut flags);
    let before = allocations();
    let mut filled = 0;
    for t in 1..60 {
        frame(t, &mut x);
        coder.step(&x, &mut out, &mut flags);
        filled += flags.iter().filter(|&&f| f == Provenance::Filled).count();
    }
    assert_eq!(allocations() - before, 0, "DictionaryFilter::step allocated");
    assert_eq!(filled, 30, "point 1's gap is filled");
}
