//! Per-frame cost of the learned low-rank stages of skelfilt-lowrank.
//!
//! * `learned/lowdim_kalman_step/<case>`: one `LowDimKalman::step` (predict and Joseph-form update in the
//!   subspace of a rank-8 model with translation, order 1) of a 17-point (51-column) frame, `complete` or with
//!   point 5 `missing` (3 of 51 coordinates).
//! * `learned/dictionary_step/<case>`: one `DictionaryFilter::step` (masked OMP over 64 atoms plus 3 translation
//!   atoms, sparsity 4 + 3, and the fill) of the same frames.
//!
//! Models are trained once on the shared test signal (400 frames) before timing; the timed frames cycle over it.
//! Run: `cargo bench -p skelfilt-benches --bench learned -- --quick`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use skelfilt_benches::test_signal;
use skelfilt_lowrank::{
    Components, DictionaryFilter, DictionaryModel, DictionaryModelParams, KsvdParams, LowDimFilterParams,
    LowDimKalman, LowDimModel, LowDimParams, Mat, Provenance,
};

const POINTS: usize = 17;
const COLS: usize = 3 * POINTS;
const FRAMES: usize = 400;

/// The test signal, and a copy with point 5 missing in every frame.
fn signals() -> (Vec<f64>, Vec<f64>) {
    let x = test_signal(FRAMES, COLS);
    let mut gaps = x.clone();
    for t in 0..FRAMES {
        gaps[t * COLS + 15..t * COLS + 18].fill(f64::NAN);
    }
    (x, gaps)
}

fn bench_learned(c: &mut Criterion) {
    let (complete, missing) = signals();
    let training = Mat::from_fn(FRAMES, COLS, |t, k| complete[t * COLS + k]);
    let lowdim = LowDimModel::fit(
        &[training.as_ref()],
        &LowDimParams {
            components: Components::Rank(8),
            rate_hz: 100.0,
            ..LowDimParams::default()
        },
    )
    .expect("low-dimensional model");
    let dictionary = DictionaryModel::fit(
        &[training.as_ref()],
        &DictionaryModelParams {
            ksvd: KsvdParams {
                iterations: 5,
                ..DictionaryModelParams::default().ksvd
            },
            translation: true,
        },
    )
    .expect("dictionary model");
    let mut group = c.benchmark_group("learned");
    let (mut out, mut flags) = ([0.0; COLS], [Provenance::Missing; COLS]);
    for (case, signal) in [("complete", &complete), ("missing", &missing)] {
        let params = LowDimFilterParams::new(0.01, 1.0, 5, Some(6.0), false).expect("filter params");
        let mut filter = LowDimKalman::new(&lowdim, params);
        let mut t = 0usize;
        group.bench_function(BenchmarkId::new("lowdim_kalman_step", case), |b| {
            b.iter(|| {
                let frame = &signal[(t % FRAMES) * COLS..(t % FRAMES + 1) * COLS];
                let t_ns = i64::try_from(t).expect("frame count fits i64") * 10_000_000;
                black_box(filter.step(t_ns, black_box(frame), &mut out, &mut flags));
                t += 1;
                black_box(&out);
            });
        });
        let mut coder = DictionaryFilter::new(dictionary.clone(), None, false).expect("dictionary coder");
        let mut t = 0usize;
        group.bench_function(BenchmarkId::new("dictionary_step", case), |b| {
            b.iter(|| {
                let frame = &signal[(t % FRAMES) * COLS..(t % FRAMES + 1) * COLS];
                coder.step(black_box(frame), &mut out, &mut flags);
                t += 1;
                black_box(&out);
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench_learned);
criterion_main!(benches);
