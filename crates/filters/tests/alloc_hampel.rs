//! The causal Hampel bank never allocates while stepping: 100 000 frames x 31 points x 3 axes, with spikes and
//! gaps, counted by a global allocator.

use skelfilt_filters::{GapPolicy, Hampel, HampelParams, Provenance, VecBank};

mod common;

use common::alloc::allocations;

#[test]
fn stepping_a_hampel_bank_does_not_allocate() {
    const POINTS: usize = 31;
    const FRAMES: usize = 100_000;
    let p = HampelParams::new(15, 3.0, GapPolicy::new(5)).unwrap();
    let mut bank = VecBank::uniform(POINTS, &Hampel::<15>::new(p).unwrap());
    let mut frame = vec![0.0; POINTS * 3];
    let mut out = vec![0.0; POINTS * 3];
    let mut flags = vec![Provenance::Missing; POINTS * 3];
    let mut counts = [0u64; 6];

    // The counter sees this thread's allocations.
    let probe = allocations();
    std::hint::black_box(vec![0_u8; 64]);
    assert!(allocations() > probe, "the counting allocator is not installed");

    let before = allocations();
    for t in 0..FRAMES {
        for (c, v) in frame.iter_mut().enumerate() {
            let phase = t as f64 * 0.01 + c as f64;
            *v = phase.sin();
            if (t + c) % 997 == 0 {
                *v += 10.0; // spike
            }
            if (t / 50 + c) % 40 == 0 {
                *v = f64::NAN; // 50-frame gap every 2000 frames per channel
            }
        }
        bank.step_frame(
            i64::try_from(t).unwrap() * 10_000_000,
            &frame,
            &mut out,
            &mut flags,
        );
        for f in &flags {
            counts[usize::from(f.code())] += 1;
        }
    }
    let allocated = allocations() - before;

    assert_eq!(allocated, 0, "the Hampel bank allocated while stepping");
    // The run exercised every path: passes, rejections, bridged gaps and long gaps.
    assert!(counts[usize::from(Provenance::Measured.code())] > 1_000_000);
    assert!(counts[usize::from(Provenance::Rejected.code())] > 1_000);
    assert!(counts[usize::from(Provenance::Predicted.code())] > 1_000);
    assert!(counts[usize::from(Provenance::Missing.code())] > 1_000);
}
