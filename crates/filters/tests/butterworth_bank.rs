//! `ButterworthBank` (one frame grid, the section state of all channels side by side) equals one
//! `ButterworthSos` per channel bit for bit, flags and counters included, over seeded random frames with gaps
//! shorter and longer than `max_gap`, infinities, dropped frames, stale and off-grid timestamps and resets.

#![expect(
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss,
    clippy::cast_possible_wrap,
    reason = "test indices, counts and timestamps are small and non-negative"
)]

use skelfilt_filters::butterworth::{ButterworthBank, ButterworthChannel, VecButterworthBank};
use skelfilt_filters::{
    ButterworthParams, ButterworthSos, GapPolicy, MAX_SECTIONS, Pcg32, Provenance, ScalarFilter,
};

/// `n` equally likely values `0..n`.
fn below(rng: &mut Pcg32, n: usize) -> usize {
    ((rng.next_f64() * n as f64) as usize).min(n - 1)
}

/// What a run saw, to show that every path was taken.
#[derive(Default, Debug)]
struct Seen {
    predicted: usize,
    missing_after_value: usize,
    all_filtered_frames: usize,
    restarts: usize,
}

/// Steps `frames` random frames of `channels` channels through a bank and through one `ButterworthSos` per
/// channel, asserting equal bits and flags at every frame.
fn compare(params: ButterworthParams, channels: usize, frames: usize, seed: u64) -> Seen {
    let mut bank = VecButterworthBank::new(params, channels);
    let mut single = vec![ButterworthSos::new(params); channels];
    let max_gap = params.gap_policy().max_gap as usize;
    // Per channel: frames left in the current gap, and the signal's phase.
    let mut gap_left = vec![0_usize; channels];
    let mut rng = Pcg32::new(seed, 54);
    let mut input = vec![0.0; channels];
    let mut output = vec![0.0; channels];
    let mut flags = vec![Provenance::Missing; channels];
    // Filtered, so that the first frame's flags are not counted as restarts.
    let mut previous = vec![Provenance::Filtered; channels];
    let mut seen = Seen::default();
    let mut t: i64 = 123_456;
    let period = (1e9 / params.fs_hz()).round() as i64;
    for frame in 0..frames {
        let r = rng.next_f64();
        t += if r < 0.02 {
            period * (2 + below(&mut rng, 2 * max_gap + 3) as i64) // dropped frames, some beyond max_gap
        } else if r < 0.03 {
            0 // repeated timestamp
        } else if r < 0.035 {
            -period / 3 // backwards
        } else if r < 0.045 {
            period + period / 3 // off the grid
        } else if r < 0.05 {
            period / 3 // short step: one grid step, off the grid
        } else {
            period
        };
        if frame % 4999 == 4998 {
            bank.reset();
            single.iter_mut().for_each(ScalarFilter::reset);
        }
        // Most frames complete (the all-channel pass); otherwise gaps per channel, shorter and longer than
        // `max_gap`, and single non-finite samples.
        let complete = rng.next_f64() < 0.7;
        for (c, x) in input.iter_mut().enumerate() {
            if !complete && gap_left[c] == 0 && rng.next_f64() < 0.05 {
                gap_left[c] = 1 + below(&mut rng, 2 * max_gap + 4);
            }
            *x = if gap_left[c] > 0 {
                gap_left[c] -= 1;
                match below(&mut rng, 3) {
                    0 => f64::INFINITY,
                    1 => f64::NEG_INFINITY,
                    _ => f64::NAN,
                }
            } else {
                (frame as f64 * 0.031 + c as f64).sin() * 250.0 + 40.0 * rng.next_f64() - 20.0
            };
        }
        if complete {
            for (c, x) in input.iter_mut().enumerate() {
                gap_left[c] = 0;
                if !x.is_finite() {
                    *x = c as f64;
                }
            }
        }
        bank.step_frame(t, &input, &mut output, &mut flags);
        for c in 0..channels {
            let s = single[c].step(t, input[c]);
            assert_eq!(
                (output[c].to_bits(), flags[c]),
                (s.value.to_bits(), s.flag),
                "frame {frame}, channel {c}: bank {} {:?}, ButterworthSos {} {:?} ({params:?})",
                output[c],
                flags[c],
                s.value,
                s.flag
            );
            match (previous[c], flags[c]) {
                (_, Provenance::Predicted) => seen.predicted += 1,
                (Provenance::Predicted | Provenance::Filtered, Provenance::Missing) => {
                    seen.missing_after_value += 1;
                }
                (Provenance::Missing, Provenance::Filtered) => seen.restarts += 1,
                _ => {}
            }
        }
        if channels > 0 && flags.iter().all(|f| *f == Provenance::Filtered) {
            seen.all_filtered_frames += 1;
        }
        previous.copy_from_slice(&flags);
    }
    if let Some(first) = single.first() {
        assert_eq!(bank.stale_timestamps(), first.stale_timestamps());
        assert_eq!(bank.off_grid_steps(), first.off_grid_steps());
        assert_eq!(bank.dropped_frames(), first.dropped_frames());
    }
    // One count per frame, not per channel.
    assert!(bank.stale_timestamps() > 0 && bank.off_grid_steps() > 0 && bank.dropped_frames() > 0);
    seen
}

#[test]
fn bank_equals_one_butterworth_per_channel_bit_for_bit() {
    let mut seed = 7;
    for order in 1..=8 {
        for max_gap in [0, 3, 10] {
            for cutoff in [2.5, 6.0, 30.0] {
                let params = ButterworthParams::new(order, cutoff, 100.0)
                    .unwrap()
                    .with_gap_policy(GapPolicy::new(max_gap));
                seed += 1;
                let seen = compare(params, 93, 3_000, seed);
                assert!(seen.all_filtered_frames > 1_000, "{params:?}: {seen:?}");
                assert!(
                    seen.missing_after_value > 0,
                    "{params:?}: gaps beyond max_gap: {seen:?}"
                );
                assert!(seen.restarts > 0, "{params:?}: {seen:?}");
                if max_gap > 0 {
                    assert!(seen.predicted > 0, "{params:?}: gaps bridged: {seen:?}");
                }
            }
        }
    }
}

#[test]
fn other_rates_and_sizes_match_too() {
    for (fs, channels) in [(59.94, 1), (120.0, 2), (29.97, 51), (1000.0, 200)] {
        let params = ButterworthParams::new(4, fs / 10.0, fs).unwrap();
        let seen = compare(params, channels, 20_000, 99);
        assert!(seen.predicted > 0 && seen.restarts > 0, "{fs} Hz: {seen:?}");
    }
    // No channels: the frame grid still counts.
    compare(ButterworthParams::new(2, 6.0, 100.0).unwrap(), 0, 1_000, 5);
}

#[test]
fn borrowed_storage_equals_owned_storage() {
    let params = ButterworthParams::new(5, 6.0, 100.0).unwrap();
    let mut owned = VecButterworthBank::new(params, 6);
    // A no_std caller: fixed arrays, the state sized for any order.
    let mut state = [f64::NAN; 2 * MAX_SECTIONS * 6];
    let mut channels = [ButterworthChannel::NEW; 6];
    let mut borrowed = ButterworthBank::from_storage(params, &mut state[..], &mut channels[..]);
    assert_eq!(params.bank_state_len(6), 36);
    let (mut a, mut b) = ([0.0; 6], [0.0; 6]);
    let (mut fa, mut fb) = ([Provenance::Missing; 6], [Provenance::Missing; 6]);
    for k in 0..500_i64 {
        let x: [f64; 6] = core::array::from_fn(|c| {
            if (k as usize + c) % 37 < 4 {
                f64::NAN
            } else {
                (k as f64 * 0.05 + c as f64).cos()
            }
        });
        owned.step_frame(k * 10_000_000, &x, &mut a, &mut fa);
        borrowed.step_frame(k * 10_000_000, &x, &mut b, &mut fb);
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "frame {k}");
        assert_eq!(fa, fb, "frame {k}");
    }
    assert!(fa.contains(&Provenance::Filtered));
}

#[test]
#[should_panic(expected = "need 24 state values, got 23")]
fn short_state_storage_is_a_caller_bug() {
    let params = ButterworthParams::new(4, 6.0, 100.0).unwrap();
    let _ = ButterworthBank::from_storage(params, vec![0.0; 23], vec![ButterworthChannel::NEW; 6]);
}

#[test]
#[should_panic(expected = "bank has 3 channels, got input 2")]
fn wrong_frame_size_is_a_caller_bug() {
    let mut bank = VecButterworthBank::new(ButterworthParams::new(2, 6.0, 100.0).unwrap(), 3);
    bank.step_frame(0, &[1.0, 2.0], &mut [0.0; 3], &mut [Provenance::Missing; 3]);
}
