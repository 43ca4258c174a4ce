//! The hot paths of the Butterworth and Savitzky-Golay filters never allocate: 100 000 frames through 31-point
//! banks (93 channels), with gaps, dropped frames and stale timestamps mixed in, under a counting allocator.

use skelfilt_filters::butterworth::VecButterworthBank;
use skelfilt_filters::{
    Bank, ButterworthParams, ButterworthSos, Provenance, SavitzkyGolay, SavitzkyGolayParams, VecBank,
};

mod common;

use common::alloc::allocations;

const POINTS: usize = 31;
const FRAMES: usize = 100_000;

/// Runs `frames` frames through `step_frame` (a bank's); returns the allocations counted while stepping, a
/// checksum and the number of predicted samples.
fn run(
    frames: usize,
    mut step_frame: impl FnMut(i64, &[f64], &mut [f64], &mut [Provenance]),
) -> (u64, f64, usize) {
    let n = POINTS * 3;
    let mut input = vec![0.0; n];
    let mut output = vec![0.0; n];
    let mut flags = vec![Provenance::Missing; n];
    let mut sum = 0.0;
    let mut predicted = 0;
    let before = allocations();
    let mut t: i64 = 0;
    for frame in 0..frames {
        // 100 Hz, with a dropped frame every 997 frames and a repeated timestamp every 1009.
        t += if frame % 997 == 0 { 20_000_000 } else { 10_000_000 };
        let stamp = if frame % 1009 == 0 { t - 10_000_000 } else { t };
        for (c, v) in input.iter_mut().enumerate() {
            let phase = c as f64 * 0.1 + frame as f64 * 0.01;
            *v = if (frame + c) % 211 < 3 {
                f64::NAN
            } else {
                phase.sin() * 100.0 + 500.0
            };
        }
        step_frame(stamp, &input, &mut output, &mut flags);
        if flags[frame % n].has_value() {
            sum += output[frame % n];
        }
        predicted += flags.iter().filter(|f| **f == Provenance::Predicted).count();
    }
    (allocations() - before, sum, predicted)
}

#[test]
fn stepping_banks_does_not_allocate() {
    // The largest filters run the full 100 000 frames; the smaller ones (same code paths) 10 000.
    for (order, frames) in [(2, FRAMES / 10), (4, FRAMES / 10), (8, FRAMES)] {
        let filter = ButterworthSos::new(ButterworthParams::new(order, 6.0, 100.0).unwrap());
        let mut bank: VecBank<ButterworthSos> = Bank::uniform(POINTS, &filter);
        let (allocs, sum, predicted) = run(frames, |t, x, y, f| bank.step_frame(t, x, y, f));
        assert_eq!(
            allocs, 0,
            "Butterworth order {order}: {allocs} allocations in {frames} frames"
        );
        assert!(sum.is_finite() && sum > 0.0, "outputs were produced");
        assert!(predicted > 0, "gaps were bridged");
        assert!(bank.stale_timestamps() > 0);
    }
    for (window, frames) in [(17, FRAMES / 10), (31, FRAMES / 10), (64, FRAMES)] {
        let filter = SavitzkyGolay::new(SavitzkyGolayParams::new(window, 3, 100.0).unwrap());
        let mut bank: VecBank<SavitzkyGolay> = Bank::uniform(POINTS, &filter);
        let (allocs, sum, predicted) = run(frames, |t, x, y, f| bank.step_frame(t, x, y, f));
        assert_eq!(
            allocs, 0,
            "Savitzky-Golay W = {window}: {allocs} allocations in {frames} frames"
        );
        assert!(sum.is_finite() && sum > 0.0);
        assert!(predicted > 0);
    }
    // The counter works: building a bank allocates.
    let before = allocations();
    let filter = ButterworthSos::new(ButterworthParams::new(2, 6.0, 100.0).unwrap());
    let bank: VecBank<ButterworthSos> = Bank::uniform(POINTS, &filter);
    assert!(allocations() > before);
    drop(bank);
}

#[test]
fn stepping_a_butterworth_frame_bank_does_not_allocate() {
    // The same frames (gaps, dropped frames, repeated timestamps) through the frame-level bank.
    let n = POINTS * 3;
    for (order, frames) in [(2, FRAMES / 10), (8, FRAMES)] {
        let mut bank = VecButterworthBank::new(ButterworthParams::new(order, 6.0, 100.0).unwrap(), n);
        let (allocs, sum, predicted) = run(frames, |t, x, y, f| bank.step_frame(t, x, y, f));
        assert_eq!(
            allocs, 0,
            "ButterworthBank order {order}: {allocs} allocations in {frames} frames"
        );
        assert!(sum.is_finite() && sum > 0.0, "outputs were produced");
        assert!(predicted > 0, "gaps were bridged");
        assert!(bank.stale_timestamps() > 0 && bank.dropped_frames() > 0);
    }
}
