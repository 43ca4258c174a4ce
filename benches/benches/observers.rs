//! Per-step cost of the non-linear observers: EKF and UKF on the 12-state segment model (parent and child
//! joint plus a bone-length pseudo-measurement; the UKF uses 2 x 12 + 1 = 25 sigma points), the Tobit Kalman
//! filter and the particle filter (64, 256 and 1024 particles) as 31-point banks, and the bone-length
//! projection of one 31-joint frame (30 bones, tree walk and 10 iterative sweeps).
//!
//! Run: `cargo bench -p skelfilt-benches --bench observers -- --quick`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use skelfilt_benches::test_signal;
use skelfilt_filters::constraints::{project_iterative, project_iterative_weighted, project_tree};
use skelfilt_filters::kalman::{Ekf, KalmanParams, MerweParams, SegmentCv, Tobit, TobitParams, Ukf};
use skelfilt_filters::{ParticleCv, ParticleParams, PointBank, PointFilter, Provenance, VecPointBank};

const FRAMES: usize = 256;
const POINTS: usize = 31;
/// 100 Hz.
const DT_NS: i64 = 10_000_000;

fn bench_bank<F: PointFilter + Clone>(c: &mut Criterion, group: &str, id: BenchmarkId, filter: &F) {
    let mut g = c.benchmark_group(group);
    let channels = 3 * POINTS;
    let signal = test_signal(FRAMES, channels);
    let mut bank: VecPointBank<F> = PointBank::uniform(POINTS, filter);
    let mut out = vec![0.0; channels];
    let mut flags = vec![Provenance::Missing; channels];
    let mut frame = 0_usize;
    let mut t_ns = 0_i64;
    g.throughput(Throughput::Elements(1));
    g.bench_function(id, |b| {
        b.iter(|| {
            let x = &signal[frame * channels..(frame + 1) * channels];
            bank.step_frame(t_ns, black_box(x), None, &mut out, &mut flags);
            frame = (frame + 1) % FRAMES;
            t_ns += DT_NS;
            black_box(&out);
        });
    });
    g.finish();
}

fn segment(c: &mut Criterion) {
    // Test signal in metres: a 0.4 m bone, 5 mm noise.
    let model = SegmentCv::new(1.0, 0.005 * 0.005, 0.4, 1e-6).expect("valid");
    let signal = test_signal(FRAMES, 6);
    let zs: Vec<_> = signal
        .chunks_exact(6)
        .map(|s| model.measurement([s[0], s[1], s[2]], [s[3], s[4], s[5] - 0.4]))
        .collect();
    let (x0, p0) = model.initial_state(
        [signal[0], signal[1], signal[2]],
        [signal[3], signal[4], signal[5] - 0.4],
        1.0,
    );
    let mut g = c.benchmark_group("observers/segment");
    g.throughput(Throughput::Elements(1));
    let mut ekf = Ekf::new(model, x0, p0);
    let mut k = 0;
    g.bench_function("ekf", |b| {
        b.iter(|| {
            black_box(ekf.step(0.01, black_box(&zs[k % FRAMES])).ok());
            k += 1;
        });
    });
    let mut ukf = Ukf::new(model, MerweParams::standard(), x0, p0);
    g.bench_function(BenchmarkId::new("ukf_sigma_points", 25), |b| {
        b.iter(|| {
            black_box(ukf.step(0.01, black_box(&zs[k % FRAMES])).ok());
            k += 1;
        });
    });
    g.finish();
}

fn point_banks(c: &mut Criterion) {
    let kalman = KalmanParams::<2>::from_noise(0.005, 4.0, 100.0).expect("valid");
    let tobit = Tobit::new(TobitParams::new(kalman, [-0.05; 3], [0.05; 3]).expect("valid"));
    bench_bank(c, "observers/tobit31", BenchmarkId::new("order", 1), &tobit);
    let pp = ParticleParams::new(kalman.q(), kalman.r()).expect("valid");
    bench_bank(
        c,
        "observers/particle31",
        BenchmarkId::new("particles", 64),
        &ParticleCv::<64>::new(pp),
    );
    bench_bank(
        c,
        "observers/particle31",
        BenchmarkId::new("particles", 256),
        &ParticleCv::<256>::new(pp),
    );
    bench_bank(
        c,
        "observers/particle31",
        BenchmarkId::new("particles", 1024),
        &ParticleCv::<1024>::new(pp),
    );
}

fn projection(c: &mut Criterion) {
    // A 31-joint chain-of-chains: joint j's parent is (j - 1) / 2 (a binary tree), lengths 0.3.
    let bones: Vec<(usize, usize)> = (1..POINTS).map(|j| ((j - 1) / 2, j)).collect();
    let lengths = vec![0.3; bones.len()];
    let signal = test_signal(FRAMES, 3 * POINTS);
    let mut frame = vec![0.0; 3 * POINTS];
    let mut scratch = vec![0.0; 3 * POINTS];
    let mut g = c.benchmark_group("observers/bone_projection31");
    g.throughput(Throughput::Elements(1));
    let mut k = 0;
    g.bench_function("tree", |b| {
        b.iter(|| {
            frame.copy_from_slice(&signal[(k % FRAMES) * 3 * POINTS..(k % FRAMES + 1) * 3 * POINTS]);
            project_tree(black_box(&mut frame), &mut scratch, &bones, &lengths);
            k += 1;
        });
    });
    g.bench_function(BenchmarkId::new("iterative_sweeps", 10), |b| {
        b.iter(|| {
            frame.copy_from_slice(&signal[(k % FRAMES) * 3 * POINTS..(k % FRAMES + 1) * 3 * POINTS]);
            black_box(project_iterative(black_box(&mut frame), &bones, &lengths, 10));
            k += 1;
        });
    });
    // The covariance-weighted split (`constrain.weights = "covariance"`), variances varying over points.
    #[expect(clippy::cast_precision_loss, reason = "small indices")]
    let variances: Vec<f64> = (0..POINTS).map(|j| 1.0 + (j % 5) as f64).collect();
    g.bench_function(BenchmarkId::new("iterative_weighted_sweeps", 10), |b| {
        b.iter(|| {
            frame.copy_from_slice(&signal[(k % FRAMES) * 3 * POINTS..(k % FRAMES + 1) * 3 * POINTS]);
            black_box(project_iterative_weighted(
                black_box(&mut frame),
                &bones,
                &lengths,
                Some(&variances),
                10,
            ));
            k += 1;
        });
    });
    g.finish();
}

criterion_group!(benches, segment, point_banks, projection);
criterion_main!(benches);
