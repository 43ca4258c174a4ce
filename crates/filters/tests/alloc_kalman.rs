//! Counting-allocator proof: stepping every Kalman observer (order 0/1/2, robust, adaptive noise, fixed-lag, IMM) over
//! 31 points allocates nothing. `cargo test --release -p skelfilt-filters --test alloc_kalman` runs the full
//! 100 000 frames per observer; an unoptimised build (debug `nalgebra` is ~50x slower) runs 1 000, which still crosses
//! every path (missing samples, a long gap and re-initialisation, outliers, a stale timestamp).
//!
//! Only allocations made by the test's own thread are counted (the test harness may allocate on its thread).

use skelfilt_filters::kalman::{
    AdaptiveNoise, FixedLag, Imm, ImmFixedLag, ImmParams, Kalman, KalmanParams, RobustParams,
};
use skelfilt_filters::{GapPolicy, PointBank, PointFilter, Provenance, VecPointBank};

mod common;

use common::alloc::allocations;

const POINTS: usize = 31;
const FRAMES: usize = if cfg!(debug_assertions) { 1_000 } else { 100_000 };

/// Runs `FRAMES` frames through a bank of `filter` (missing samples, outliers, a stale timestamp and a long
/// gap included) and returns the allocations made while stepping, and how many flags of each kind came out.
fn count<F: PointFilter + Clone>(filter: &F) -> (usize, [usize; 6]) {
    let mut bank: VecPointBank<F> = PointBank::uniform(POINTS, filter);
    let mut input = vec![0.0; 3 * POINTS];
    let mut output = vec![0.0; 3 * POINTS];
    let mut flags = vec![Provenance::Missing; 3 * POINTS];
    let confidence = vec![0.8; POINTS];
    let mut kinds = [0usize; 6];
    let before = allocations();
    for k in 0..FRAMES {
        let t = k as f64 * 0.01;
        for (i, v) in input.iter_mut().enumerate() {
            *v = 100.0 * (t + i as f64).sin() + ((k * 7 + i * 13) % 17) as f64 * 0.1;
        }
        if k % 97 == 0 {
            input[3] = f64::NAN;
        }
        if k % 211 == 0 {
            input[7] += 500.0;
        }
        if (FRAMES / 2..FRAMES / 2 + 30).contains(&k) {
            input[30..36].fill(f64::NAN);
        }
        let t_ns = if k == FRAMES / 4 {
            (i64::try_from(k).unwrap() - 1) * 10_000_000
        } else {
            i64::try_from(k).unwrap() * 10_000_000
        };
        bank.step_frame(t_ns, &input, Some(&confidence), &mut output, &mut flags);
        kinds[flags[9].code() as usize] += 1;
        kinds[flags[3].code() as usize] += 1;
        kinds[flags[30].code() as usize] += 1;
    }
    let allocated = usize::try_from(allocations() - before).unwrap();
    assert_eq!(bank.stale_timestamps(), POINTS as u64, "one stale frame");
    (allocated, kinds)
}

#[test]
fn stepping_kalman_observers_does_not_allocate() {
    let q = 1.0e5;
    let r = 4.0;
    let gap = GapPolicy::new(10);
    let robust = RobustParams::new(0.9999).unwrap();
    let adaptive = AdaptiveNoise::default();
    let cases: [(&str, (usize, [usize; 6])); 8] = [
        (
            "order 0",
            count(&Kalman::new(KalmanParams::<1>::new(q, r).unwrap().with_gap(gap))),
        ),
        (
            "order 1",
            count(&Kalman::new(KalmanParams::<2>::new(q, r).unwrap().with_gap(gap))),
        ),
        (
            "order 2",
            count(&Kalman::new(KalmanParams::<3>::new(q, r).unwrap().with_gap(gap))),
        ),
        (
            "robust order 1",
            count(&Kalman::new(
                KalmanParams::<2>::new(q, r)
                    .unwrap()
                    .with_gap(gap)
                    .with_robust(robust),
            )),
        ),
        (
            "adaptive robust per-coordinate order 1",
            count(&Kalman::new(
                KalmanParams::<2>::new(q, r)
                    .unwrap()
                    .with_gap(gap)
                    .with_robust(RobustParams::per_coordinate(0.9999).unwrap())
                    .with_adaptive_noise(adaptive),
            )),
        ),
        (
            "adaptive fixed-lag order 1, lag 5",
            count(&FixedLag::<2, 5>::new(
                KalmanParams::<2>::new(q, r)
                    .unwrap()
                    .with_gap(gap)
                    .with_adaptive_noise(adaptive),
            )),
        ),
        (
            "fixed-lag order 1, lag 5",
            count(&FixedLag::<2, 5>::new(
                KalmanParams::<2>::new(q, r).unwrap().with_gap(gap),
            )),
        ),
        (
            "fixed-lag robust order 2, lag 3",
            count(&FixedLag::<3, 3>::new(
                KalmanParams::<3>::new(q, r)
                    .unwrap()
                    .with_gap(gap)
                    .with_robust(robust),
            )),
        ),
    ];
    check(&cases);
    // Sanity: the counter does count.
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before);
    drop(v);
}

/// Asserts that no case allocated and that each went through missing and predicted outputs.
fn check(cases: &[(&str, (usize, [usize; 6]))]) {
    for &(name, (allocations, kinds)) in cases {
        assert_eq!(
            allocations, 0,
            "{name}: {allocations} allocations in {FRAMES} frames"
        );
        // The run went through the interesting paths.
        assert!(
            kinds[Provenance::Missing.code() as usize] > 0,
            "{name}: {kinds:?}"
        );
        assert!(
            kinds[Provenance::Predicted.code() as usize] + kinds[Provenance::Filled.code() as usize] > 0,
            "{name}: {kinds:?}"
        );
    }
}

#[test]
fn stepping_imm_observers_does_not_allocate() {
    let q = 1.0e5;
    let r = 4.0;
    let gap = GapPolicy::new(10);
    let cases: [(&str, (usize, [usize; 6])); 4] = [
        (
            "gated IMM order 1, two models",
            count(&Imm::new(
                ImmParams::<2, 2>::new([q / 100.0, q], r)
                    .unwrap()
                    .with_gap(gap)
                    .with_gate(0.999)
                    .unwrap(),
            )),
        ),
        (
            "IMM with outlier mixture",
            count(&Imm::new(
                ImmParams::<2, 2>::new([q / 100.0, q], r)
                    .unwrap()
                    .with_gap(gap)
                    .with_gate(0.999)
                    .unwrap()
                    .with_outliers(0.02, 5.0 * r.sqrt())
                    .unwrap(),
            )),
        ),
        (
            "IMM fixed-lag smoother, lag 20",
            count(
                &ImmFixedLag::<2, 2, 31>::new(
                    ImmParams::<2, 2>::new([q / 100.0, q], r)
                        .unwrap()
                        .with_gap(gap)
                        .with_gate(0.999)
                        .unwrap(),
                    20,
                )
                .unwrap(),
            ),
        ),
        (
            "IMM order 2, three models",
            count(&Imm::new(
                ImmParams::<3, 3>::new([q / 100.0, q, 100.0 * q], r)
                    .unwrap()
                    .with_gap(gap),
            )),
        ),
    ];
    check(&cases);
}
