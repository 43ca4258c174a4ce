//! Counting-allocator proof: stepping every non-linear observer allocates nothing: the EKF and UKF on the
//! segment model (100 000 steps), and banks of 31 Tobit and particle filters (100 000 frames).
//! `cargo test --release -p skelfilt-filters --test alloc_nonlinear` runs the full counts; an unoptimised build
//! runs 1 000, which still crosses every path (missing samples, a long gap and re-initialisation, outliers,
//! censored samples, a stale timestamp).
//!
//! Only allocations made by the test's own thread are counted (the test harness may allocate on its thread).

use skelfilt_filters::kalman::{Ekf, KalmanParams, MerweParams, SegmentCv, Tobit, TobitParams, Ukf, Update};
use skelfilt_filters::{
    GapPolicy, ParticleCv, ParticleParams, PointBank, PointFilter, Provenance, VecPointBank,
};

mod common;

use common::alloc::allocations;

const POINTS: usize = 31;
const FRAMES: usize = if cfg!(debug_assertions) { 1_000 } else { 100_000 };

/// Runs `FRAMES` frames through a bank of `filter` and returns the allocations made while stepping and how
/// many flags of each kind came out.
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
            // Values beyond +-90 are censored by the Tobit filter below.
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
fn stepping_point_observers_does_not_allocate() {
    let gap = GapPolicy::new(10);
    let kalman = KalmanParams::<2>::new(1.0e5, 4.0).unwrap().with_gap(gap);
    let tobit = Tobit::new(TobitParams::new(kalman, [-90.0; 3], [90.0; 3]).unwrap());
    let particle = ParticleCv::<32>::new(
        ParticleParams::new(1.0e5, 4.0)
            .unwrap()
            .with_gap(gap)
            .with_seed(3),
    );
    let cases = [
        ("Tobit order 1", count(&tobit)),
        ("particle CV, 32 particles", count(&particle)),
    ];
    for (name, (allocations, kinds)) in cases {
        assert_eq!(
            allocations, 0,
            "{name}: {allocations} allocations in {FRAMES} frames"
        );
        assert!(
            kinds[Provenance::Missing.code() as usize] > 0,
            "{name}: {kinds:?}"
        );
        assert!(
            kinds[Provenance::Predicted.code() as usize] > 0,
            "{name}: {kinds:?}"
        );
        assert!(
            kinds[Provenance::Filtered.code() as usize] > 0,
            "{name}: {kinds:?}"
        );
    }
    // Sanity: the counter does count.
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before);
    drop(v);
}

#[test]
fn stepping_ekf_and_ukf_does_not_allocate() {
    let model = SegmentCv::new(2.0e5, 400.0, 400.0, 1.0).unwrap();
    let (x0, p0) = model.initial_state([0.0, 0.0, 1000.0], [0.0, 0.0, 600.0], 1.0e6);
    let mut ekf = Ekf::new(model, x0, p0);
    let mut ukf = Ukf::new(model, MerweParams::standard(), x0, p0);
    let mut missing = 0;
    let before = allocations();
    for k in 0..FRAMES {
        let t = k as f64 * 0.01;
        let parent = [100.0 * t.sin(), 50.0 * t.cos(), 1000.0];
        let child = [
            parent[0] + 400.0 * (2.0 * t).sin(),
            parent[1],
            1000.0 - 400.0 * (2.0 * t).cos(),
        ];
        let z = if k % 50 == 7 {
            model.measurement([f64::NAN; 3], child)
        } else {
            model.measurement(parent, child)
        };
        let e = ekf.step(0.01, &z).unwrap();
        let u = ukf.step(0.01, &z).unwrap();
        assert_eq!(e, u);
        if e == Update::Missing {
            missing += 1;
        }
    }
    let allocated = usize::try_from(allocations() - before).unwrap();
    assert_eq!(
        allocated, 0,
        "{allocated} allocations in {FRAMES} EKF + UKF steps"
    );
    assert_eq!(missing, FRAMES / 50);
    assert!(
        ekf.state()
            .iter()
            .chain(ukf.state().iter())
            .all(|v| v.is_finite())
    );
}
