//! Per-frame cost of the linear Kalman family as point banks for 17, 31 and 64 points: order 0, 1 (constant
//! velocity), 2 (constant acceleration), robust order 1 (gate + Huber), order 1 with adaptive measurement
//! noise, fixed-lag order 1 (lag 10), the interacting multiple model filter (order 1, two models, gated: `imm2`;
//! three models: `imm3`; with the outlier mixture: `imm2_outliers`; its fixed-lag smoother, lag 20:
//! `imm2_fixed_lag20`); the Kalman + differential evolution bank (`KalmanDe`, Das et al.) per
//! 17-joint frame; plus the offline RTS smoother, the offline IMM smoother (`imm2_smooth`) and `tune` over a
//! 1000-frame point. Goal: order-1 bank under 2 microseconds per 17-point frame.
//!
//! Run: `cargo bench -p skelfilt-benches --bench kalman -- --quick`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use skelfilt_benches::test_signal;
use skelfilt_filters::kalman::{
    AdaptiveNoise, DeParams, FixedLag, Imm, ImmFixedLag, ImmParams, Kalman, KalmanDe, KalmanParams,
    RobustParams, TuneOptions, imm_smooth, rts_smooth, tune,
};
use skelfilt_filters::{PointBank, PointFilter, Provenance, VecPointBank};

const FRAMES: usize = 256;
/// 100 Hz.
const DT_NS: i64 = 10_000_000;

fn bench_bank<F: PointFilter + Clone>(c: &mut Criterion, name: &str, filter: &F) {
    let mut group = c.benchmark_group(format!("kalman/{name}"));
    for points in [17_usize, 31, 64] {
        let channels = 3 * points;
        let signal = test_signal(FRAMES, channels);
        let mut bank: VecPointBank<F> = PointBank::uniform(points, filter);
        let mut out = vec![0.0; channels];
        let mut flags = vec![Provenance::Missing; channels];
        let mut frame = 0_usize;
        let mut t_ns = 0_i64;
        group.throughput(Throughput::Elements(1));
        group.bench_function(BenchmarkId::new("points", points), |b| {
            b.iter(|| {
                let x = &signal[frame * channels..(frame + 1) * channels];
                bank.step_frame(t_ns, black_box(x), None, &mut out, &mut flags);
                frame = (frame + 1) % FRAMES;
                t_ns += DT_NS;
                black_box(&out);
            });
        });
    }
    group.finish();
}

fn banks(c: &mut Criterion) {
    // The test signal is in metres with 5 mm noise; 4 Hz bandwidth at 100 Hz.
    let p0 = KalmanParams::<1>::from_noise(0.005, 4.0, 100.0).expect("valid");
    let p1 = KalmanParams::<2>::from_noise(0.005, 4.0, 100.0).expect("valid");
    let p2 = KalmanParams::<3>::from_noise(0.005, 4.0, 100.0).expect("valid");
    let robust = RobustParams::new(0.9999).expect("valid");
    bench_bank(c, "order0", &Kalman::new(p0));
    bench_bank(c, "order1", &Kalman::new(p1));
    bench_bank(c, "order2", &Kalman::new(p2));
    bench_bank(c, "order1_robust", &Kalman::new(p1.with_robust(robust)));
    bench_bank(
        c,
        "order1_adaptive",
        &Kalman::new(p1.with_adaptive_noise(AdaptiveNoise::default())),
    );
    bench_bank(c, "order1_fixed_lag10", &FixedLag::<2, 10>::new(p1));
    let imm2 = ImmParams::<2, 2>::from_noise(0.005, [2.0, 10.0], 100.0)
        .and_then(|p| p.with_gate(0.999))
        .expect("valid");
    let imm3 = ImmParams::<2, 3>::from_noise(0.005, [1.0, 4.0, 16.0], 100.0).expect("valid");
    bench_bank(c, "imm2_order1", &Imm::new(imm2));
    bench_bank(c, "imm3_order1", &Imm::new(imm3));
    let mixed = imm2.with_outliers(0.02, 0.025).expect("valid");
    bench_bank(c, "imm2_outliers_order1", &Imm::new(mixed));
    bench_bank(
        c,
        "imm2_fixed_lag20_order1",
        &ImmFixedLag::<2, 2, 31>::new(imm2, 20).expect("valid"),
    );
}

fn offline(c: &mut Criterion) {
    let frames = 1000;
    let signal = test_signal(frames, 3);
    let t_ns: Vec<i64> = (0_i64..).take(frames).map(|k| k * DT_NS).collect();
    let xyz: Vec<[f64; 3]> = signal.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let p1 = KalmanParams::<2>::from_noise(0.005, 4.0, 100.0).expect("valid");
    let mut group = c.benchmark_group("kalman/offline");
    group.bench_function("rts_order1_1000_frames", |b| {
        b.iter(|| black_box(rts_smooth(&p1, &t_ns, black_box(&xyz), None).expect("increasing")));
    });
    let imm2 = ImmParams::<2, 2>::from_noise(0.005, [2.0, 10.0], 100.0).expect("valid");
    group.bench_function("imm2_smooth_order1_1000_frames", |b| {
        b.iter(|| black_box(imm_smooth(&imm2, &t_ns, black_box(&xyz), None).expect("increasing")));
    });
    let options = TuneOptions::new(1e-2, 1e6).expect("valid");
    group.bench_function("tune_q_order1_1000_frames", |b| {
        b.iter(|| black_box(tune(&p1, &t_ns, black_box(&signal), 1, &options).expect("enough data")));
    });
    group.finish();
}

/// `KalmanDe` over 17 joints in a chain (16 bones, lengths from the first frame), default DE parameters
/// (population 20, 30 generations, one sweep): the cost of one frame.
fn kalman_de(c: &mut Criterion) {
    let points = 17;
    let channels = 3 * points;
    let signal = test_signal(FRAMES, channels);
    let bones: Vec<(usize, usize)> = (1..points).map(|j| (j - 1, j)).collect();
    let lengths: Vec<f64> = bones
        .iter()
        .map(|&(a, b)| {
            let d = |k: usize| signal[3 * b + k] - signal[3 * a + k];
            (d(0) * d(0) + d(1) * d(1) + d(2) * d(2)).sqrt()
        })
        .collect();
    let p1 = KalmanParams::<2>::from_noise(0.005, 4.0, 100.0).expect("valid");
    let de = DeParams::new(20, 30, 0.5, 0.9, 0.1, 0.05).expect("valid");
    let mut bank = KalmanDe::<2>::new(p1, points, &bones, &lengths, de);
    let mut out = vec![0.0; channels];
    let mut flags = vec![Provenance::Missing; channels];
    let mut frame = 0_usize;
    let mut t_ns = 0_i64;
    let mut group = c.benchmark_group("kalman/de");
    group.throughput(Throughput::Elements(1));
    group.bench_function(BenchmarkId::new("points", points), |b| {
        b.iter(|| {
            let x = &signal[frame * channels..(frame + 1) * channels];
            bank.step(t_ns, black_box(x), None, &mut out, &mut flags);
            frame = (frame + 1) % FRAMES;
            t_ns += DT_NS;
            black_box(&out);
        });
    });
    group.finish();
}

criterion_group!(benches, banks, kalman_de, offline);
criterion_main!(benches);
