//! Offline gap filling and the causal Hampel gate.
//!
//! * `gapfill/fill_motion`: fill a 1000-frame x 31-point motion with 10% of point samples missing (runs of 1 to
//!   8 frames) by linear, natural / not-a-knot cubic spline and PCHIP interpolation.
//! * `gapfill/gaussian`: least-squares Gaussian smoothing (degree 2, sigma 3 frames) of the same motion.
//! * `gapfill/hampel_bank`: one frame through a causal Hampel bank (window 15) for 17, 31 and 64 points.
//! * `gapfill/long_gaps`: one point of the same 1000-frame x 31-point signal missing in 8 runs of 30 frames,
//!   filled by a not-a-knot cubic spline and by PCA fill (`PcaFillWorkspace::fill_into`, the workspace built
//!   once; defaults: Gavish-Donoho rank of the complete frames), side by side.
//! * `gapfill/causal_fill/<method>/<P>`: one frame with 10% of its coordinates missing through the online pipeline
//!   of the catalogue rows `kalman_fill` (constant-velocity Kalman extrapolation) and `online_ppca_fill` (the
//!   extrapolation corrected by online PPCA of the innovations, one refit per frame), side by side, for 17, 31 and
//!   64 points.
//!
//! Run: `cargo bench -p skelfilt-benches --bench gapfill -- --quick`

use std::hint::black_box;

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use skelfilt::ops::gapfill::{FillMethod, GapFillOptions, MaxGap, fill_gaps};
use skelfilt::ops::gaussian::{GaussianParams, GaussianSmoother, Sigma};
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt::{Motion, Units};
use skelfilt_benches::test_signal;
use skelfilt_filters::{GapPolicy, Hampel, HampelParams, Provenance, VecBank};
use skelfilt_lowrank::{Mask, Mat, PcaFillParams, PcaFillWorkspace};

const FRAMES: usize = 1000;
const POINTS: usize = 31;
/// 100 Hz.
const DT_NS: i64 = 10_000_000;

/// The test signal with about 10% of point samples knocked out in runs of 1..=8 frames (deterministic).
fn gappy_motion() -> Motion {
    let mut pos = test_signal(FRAMES, POINTS * 3);
    let mut state = 0x0123_4567_89ab_cdef_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let target = FRAMES * POINTS / 10;
    let mut missing = 0;
    while missing < target {
        let j = usize::try_from(next() % POINTS as u64).unwrap();
        let start = usize::try_from(next() % (FRAMES as u64 - 20)).unwrap() + 10;
        let len = usize::try_from(next() % 8).unwrap() + 1;
        for t in start..start + len {
            let i = (t * POINTS + j) * 3;
            if !pos[i].is_nan() {
                missing += 1;
            }
            pos[i..i + 3].fill(f64::NAN);
        }
    }
    let names = (0..POINTS).map(|j| format!("p{j}")).collect();
    Motion::from_rate(pos, FRAMES, names, Units::M, 100.0).unwrap()
}

fn fill_motion(c: &mut Criterion) {
    let motion = gappy_motion();
    let mut group = c.benchmark_group("gapfill/fill_motion");
    group.throughput(Throughput::Elements((FRAMES * POINTS) as u64));
    for (name, method) in [
        ("linear", FillMethod::Linear),
        ("cubic_natural", FillMethod::CubicNatural),
        ("cubic_not_a_knot", FillMethod::CubicNotAKnot),
        ("pchip", FillMethod::Pchip),
    ] {
        let options = GapFillOptions {
            method,
            max_gap: MaxGap::Frames(10),
            ..GapFillOptions::default()
        };
        group.bench_function(BenchmarkId::new(name, format!("{FRAMES}x{POINTS}")), |b| {
            b.iter_batched_ref(
                || motion.clone(),
                |m| black_box(fill_gaps(m, &options).unwrap()),
                BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

fn gaussian(c: &mut Criterion) {
    let motion = gappy_motion();
    let smoother = GaussianSmoother::new(GaussianParams::new(Sigma::Frames(3.0))).unwrap();
    let mut group = c.benchmark_group("gapfill/gaussian");
    group.throughput(Throughput::Elements((FRAMES * POINTS) as u64));
    group.bench_function(
        BenchmarkId::new("degree2_sigma3", format!("{FRAMES}x{POINTS}")),
        |b| {
            b.iter_batched_ref(
                || motion.clone(),
                |m| smoother.smooth_motion(black_box(m)).unwrap(),
                BatchSize::LargeInput,
            );
        },
    );
    group.finish();
}

fn hampel_bank(c: &mut Criterion) {
    const SIGNAL_FRAMES: usize = 256;
    let params = HampelParams::new(15, 3.0, GapPolicy::DEFAULT).unwrap();
    let gate = Hampel::<15>::new(params).unwrap();
    let mut group = c.benchmark_group("gapfill/hampel_bank");
    for points in [17_usize, 31, 64] {
        let channels = 3 * points;
        let mut signal = test_signal(SIGNAL_FRAMES, channels);
        for (i, v) in signal.iter_mut().enumerate() {
            if i % 101 == 0 {
                *v += 5.0; // a spike now and then
            }
        }
        let mut bank = VecBank::uniform(points, &gate);
        let mut out = vec![0.0; channels];
        let mut flags = vec![Provenance::Missing; channels];
        let mut frame = 0_usize;
        let mut t_ns = 0_i64;
        group.throughput(Throughput::Elements(1));
        group.bench_function(BenchmarkId::new("points", points), |b| {
            b.iter(|| {
                let x = &signal[frame * channels..(frame + 1) * channels];
                bank.step_frame(t_ns, black_box(x), &mut out, &mut flags);
                frame = (frame + 1) % SIGNAL_FRAMES;
                t_ns += DT_NS;
                black_box(&out);
            });
        });
    }
    group.finish();
}

fn long_gaps(c: &mut Criterion) {
    let width = POINTS * 3;
    let mut pos = test_signal(FRAMES, width);
    for run in 0..8 {
        let start = 60 + run * 115;
        for t in start..start + 30 {
            pos[t * width + 15..t * width + 18].fill(f64::NAN);
        }
    }
    let names = (0..POINTS).map(|j| format!("p{j}")).collect();
    let motion = Motion::from_rate(pos.clone(), FRAMES, names, Units::M, 100.0).unwrap();
    let mut group = c.benchmark_group("gapfill/long_gaps");
    group.throughput(Throughput::Elements((FRAMES * POINTS) as u64));
    let options = GapFillOptions {
        method: FillMethod::CubicNotAKnot,
        max_gap: MaxGap::Frames(40),
        ..GapFillOptions::default()
    };
    group.bench_function(
        BenchmarkId::new("cubic_not_a_knot", format!("{FRAMES}x{POINTS}")),
        |b| {
            b.iter_batched_ref(
                || motion.clone(),
                |m| black_box(fill_gaps(m, &options).unwrap()),
                BatchSize::LargeInput,
            );
        },
    );
    let data = Mat::from_fn(FRAMES, width, |i, j| pos[i * width + j]);
    let mask = Mask::from_nan(data.as_ref());
    let mut workspace = PcaFillWorkspace::new(FRAMES, width, &PcaFillParams::default()).unwrap();
    let mut out = Mat::zeros(FRAMES, width);
    group.bench_function(BenchmarkId::new("pca_fill", format!("{FRAMES}x{POINTS}")), |b| {
        b.iter(|| {
            black_box(
                workspace
                    .fill_into(black_box(data.as_ref()), &mask, out.as_mut())
                    .unwrap(),
            );
        });
    });
    group.finish();
}

fn causal_fill(c: &mut Criterion) {
    const SIGNAL_FRAMES: usize = 256;
    let mut group = c.benchmark_group("gapfill/causal_fill");
    for method in ["kalman_fill", "online_ppca_fill"] {
        let config = skelfilt::eval::STANDARD_METHODS
            .iter()
            .find(|(m, _)| *m == method)
            .map(|(_, c)| *c)
            .expect("a catalogue row");
        let pipe = Pipeline::from_toml(config).expect("config");
        for points in [17_usize, 31, 64] {
            let channels = 3 * points;
            let mut signal = test_signal(SIGNAL_FRAMES, channels);
            for (i, v) in signal.iter_mut().enumerate() {
                if i % 10 == 3 {
                    *v = f64::NAN;
                }
            }
            let names = (0..points).map(|j| format!("p{j}")).collect();
            let mut online = pipe
                .online(&StreamLayout::new(names, 100.0, Units::M))
                .expect("layout");
            let (mut frame, mut t_ns) = (0_usize, 0_i64);
            let mut step = move |online: &mut skelfilt::pipeline::OnlinePipeline| {
                let x = &signal[frame * channels..(frame + 1) * channels];
                black_box(online.update(t_ns, black_box(x), None));
                frame = (frame + 1) % SIGNAL_FRAMES;
                t_ns += DT_NS;
            };
            // Past the warm-up: the model is fitted.
            for _ in 0..SIGNAL_FRAMES {
                step(&mut online);
            }
            group.throughput(Throughput::Elements(1));
            group.bench_function(BenchmarkId::new(method, points), |b| b.iter(|| step(&mut online)));
        }
    }
    group.finish();
}

criterion_group!(
    benches,
    fill_motion,
    gaussian,
    hampel_bank,
    long_gaps,
    causal_fill
);
criterion_main!(benches);
