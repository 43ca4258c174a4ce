//! Proves the general-purpose smoothers never allocate after construction: 100 000 frames of every filter's
//! bank over 31 points (93 channels, or 31 points for the point filter), with gaps, stale timestamps and a
//! variable frame rate, under a counting global allocator.

use skelfilt_filters::{
    DistanceMode, Ema, EmaParams, GapPolicy, Holt, HoltParams, OneEuro, OneEuroParams, Provenance,
    RelativeVelocity, RelativeVelocityParams, ScalarFilter, Sma, SmaParams, VecBank, VecPointBank, Wma,
    WmaParams, object_scale_xy, step_frame_scaled,
};

mod common;

use common::alloc::allocations;

const POINTS: usize = 31;
const CHANNELS: usize = 3 * POINTS;
const FRAMES: usize = 100_000;
const DISTINCT: usize = 97;

/// `DISTINCT` input frames, some with missing points (runs long enough to exceed `max_gap = 3`).
fn inputs() -> Vec<Vec<f64>> {
    (0..DISTINCT)
        .map(|t| {
            (0..CHANNELS)
                .map(|c| {
                    let p = c / 3;
                    if (p == 4 && t % 10 < 2) || (p == 9 && t % 40 < 8) {
                        f64::NAN
                    } else {
                        (t as f64 * 0.07 + c as f64).sin() + 0.01 * ((t * 7 + c) % 5) as f64
                    }
                })
                .collect()
        })
        .collect()
}

/// Timestamp of frame `i`: 8 to 11 ms steps, every 50th frame repeats the previous timestamp.
fn timestamp(i: usize) -> i64 {
    let i = i64::try_from(i).unwrap();
    let base = i * 9_500_000 + (i % 4) * 1_000_000;
    if i % 50 == 49 {
        (i - 1) * 9_500_000 + ((i - 1) % 4) * 1_000_000
    } else {
        base
    }
}

fn run_bank<F: ScalarFilter>(name: &str, bank: &mut VecBank<F>, inputs: &[Vec<f64>]) -> u64 {
    let mut out = vec![0.0; CHANNELS];
    let mut flags = vec![Provenance::Missing; CHANNELS];
    let mut seen = [0_u64; 6];
    let before = allocations();
    for i in 0..FRAMES {
        bank.step_frame(timestamp(i), &inputs[i % DISTINCT], &mut out, &mut flags);
        for f in &flags {
            seen[usize::from(f.code())] += 1;
        }
    }
    let allocated = allocations() - before;
    assert!(out.iter().any(|v| v.is_finite()), "{name}: no output");
    for flag in [
        Provenance::Measured,
        Provenance::Filtered,
        Provenance::Predicted,
        Provenance::Missing,
    ] {
        assert!(
            seen[usize::from(flag.code())] > 0,
            "{name}: never produced {flag:?}"
        );
    }
    assert!(
        bank.stale_timestamps() > 0,
        "{name}: stale timestamps not exercised"
    );
    allocated
}

#[test]
fn no_allocation_after_construction() {
    let gap = GapPolicy::new(3);
    let inputs = inputs();

    let mut results = Vec::new();

    let mut sma = VecBank::uniform(POINTS, &Sma::<9>::new(SmaParams::new(gap).unwrap()));
    results.push(("sma", run_bank("sma", &mut sma, &inputs)));
    let mut wma = VecBank::uniform(POINTS, &Wma::new(WmaParams::<9>::linear(gap).unwrap()));
    results.push(("wma", run_bank("wma", &mut wma, &inputs)));
    let mut ema = VecBank::uniform(POINTS, &Ema::new(EmaParams::from_alpha(0.4, gap).unwrap()));
    results.push(("ema_alpha", run_bank("ema_alpha", &mut ema, &inputs)));
    let mut ema_tau = VecBank::uniform(
        POINTS,
        &Ema::new(EmaParams::from_time_constant(0.03, gap).unwrap()),
    );
    results.push(("ema_tau", run_bank("ema_tau", &mut ema_tau, &inputs)));
    let one_euro = OneEuro::new(OneEuroParams::mediapipe_pose().with_gap(gap));
    let mut oe = VecBank::uniform(POINTS, &one_euro);
    results.push(("one_euro", run_bank("one_euro", &mut oe, &inputs)));
    let rv = RelativeVelocity::<5>::new(
        RelativeVelocityParams::new(10.0, DistanceMode::LegacyTransition, gap).unwrap(),
    );
    let mut rvb = VecBank::uniform(POINTS, &rv);
    results.push((
        "relative_velocity",
        run_bank("relative_velocity", &mut rvb, &inputs),
    ));

    // Scaled stepping (MediaPipe's per-frame object scale) of One Euro and relative velocity.
    let mut out = vec![0.0; CHANNELS];
    let mut flags = vec![Provenance::Missing; CHANNELS];
    oe.reset();
    rvb.reset();
    let before = allocations();
    for i in 0..FRAMES {
        let x = &inputs[i % DISTINCT];
        let s = 1.0 / object_scale_xy(x).unwrap_or(1.0);
        step_frame_scaled(&mut oe, timestamp(i), s, x, &mut out, &mut flags);
        step_frame_scaled(&mut rvb, timestamp(i), s, x, &mut out, &mut flags);
    }
    results.push(("scaled", allocations() - before));

    // Holt is a point filter: 31 points.
    let mut holt = VecPointBank::uniform(POINTS, &Holt::new(HoltParams::kinect().with_gap(gap)));
    let conf: Vec<f64> = (0..POINTS).map(|p| if p % 3 == 0 { 0.3 } else { 0.9 }).collect();
    let mut seen_predicted = false;
    let before = allocations();
    for i in 0..FRAMES {
        holt.step_frame(
            timestamp(i),
            &inputs[i % DISTINCT],
            Some(&conf),
            &mut out,
            &mut flags,
        );
        seen_predicted |= flags.contains(&Provenance::Predicted);
    }
    results.push(("holt", allocations() - before));
    assert!(seen_predicted);
    assert!(holt.stale_timestamps() > 0);

    for (name, n) in &results {
        assert_eq!(*n, 0, "{name}: {n} allocations in {FRAMES} frames");
    }
    // The counter itself works: a Vec allocates.
    let before = allocations();
    let v = std::hint::black_box(vec![1_u8; 16]);
    assert!(allocations() > before);
    drop(v);
}
