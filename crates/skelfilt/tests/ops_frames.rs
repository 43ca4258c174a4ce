//! The frame-major (all channels at once) zero-phase and Savitzky-Golay kernels equal the per-channel slice forms
//! bit for bit on random data, report bad input like them, and do not allocate once their workspace is sized
//! (checked under a global allocator counting this thread's allocations).

use skelfilt::ops::savgol::{SavgolError, SavgolFilter};
use skelfilt::ops::zero_phase::{
    FiltfiltFramesWorkspace, ZeroPhaseError, filtfilt_sos, filtfilt_sos_frames, filtfilt_sos_frames_into,
    sosfiltfilt_padlen,
};
use skelfilt::rng::Rng;
use skelfilt_filters::SosCoefficients;
use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

/// `frames x channels` frame-major: a random walk per channel plus white noise, different scales per channel.
fn random_frames(frames: usize, channels: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    let mut walk = vec![0.0; channels];
    let mut out = Vec::with_capacity(frames * channels);
    for _ in 0..frames {
        for (c, w) in walk.iter_mut().enumerate() {
            *w += rng.uniform(-0.05, 0.05);
            out.push((c as f64 + 1.0) * (*w + rng.uniform(-0.01, 0.01)));
        }
    }
    out
}

fn column(x: &[f64], channels: usize, c: usize) -> Vec<f64> {
    x.iter().skip(c).step_by(channels).copied().collect()
}

#[test]
fn filtfilt_frames_is_bit_identical_to_the_slice_form() {
    for (order, cutoff, frames, channels) in [
        (1, 10.0, 31, 1),
        (2, 6.0, 200, 7),
        (4, 6.0, 500, 93),
        (8, 20.0, 120, 5),
    ] {
        let sos = SosCoefficients::butterworth_lowpass(order, cutoff, 120.0).unwrap();
        let x = random_frames(frames, channels, order as u64);
        let got = filtfilt_sos_frames(&sos, &x, channels).unwrap();
        for c in 0..channels {
            let want = filtfilt_sos(&sos, &column(&x, channels, c)).unwrap();
            let col = column(&got, channels, c);
            assert!(
                want.iter().zip(&col).all(|(a, b)| a.to_bits() == b.to_bits()),
                "order {order}, channel {c}: frame-major result differs from filtfilt_sos"
            );
        }
        // Not the identity: the filter smooths.
        assert!(got.iter().zip(&x).any(|(a, b)| (a - b).abs() > 1e-4));
    }
}

#[test]
fn filtfilt_frames_refuses_short_and_non_finite_input() {
    let sos = SosCoefficients::butterworth_lowpass(2, 6.0, 120.0).unwrap();
    let padlen = sosfiltfilt_padlen(&sos);
    let x = random_frames(padlen, 3, 1);
    assert_eq!(
        filtfilt_sos_frames(&sos, &x, 3),
        Err(ZeroPhaseError::TooShort { len: padlen, padlen })
    );
    let mut x = random_frames(100, 3, 2);
    x[3 * 40 + 2] = f64::NAN;
    x[3 * 50] = f64::INFINITY;
    assert_eq!(
        filtfilt_sos_frames(&sos, &x, 3),
        Err(ZeroPhaseError::NonFinite { index: 122 })
    );
}

#[test]
fn savgol_frames_is_bit_identical_to_the_slice_form() {
    for (window, polyorder, deriv, frames, channels) in [
        (15, 3, 0, 400, 93),
        (15, 3, 1, 400, 9),
        (7, 2, 0, 7, 4),
        (10, 4, 2, 60, 3),
        (1, 0, 0, 5, 2),
    ] {
        let filter = SavgolFilter::new(window, polyorder, deriv, 1.0 / 120.0).unwrap();
        let x = random_frames(frames, channels, window as u64);
        let mut got = vec![0.0; x.len()];
        filter.apply_frames_into(&x, channels, &mut got).unwrap();
        for c in 0..channels {
            let want = filter.apply(&column(&x, channels, c)).unwrap();
            let col = column(&got, channels, c);
            assert!(
                want.iter().zip(&col).all(|(a, b)| a.to_bits() == b.to_bits()),
                "window {window} deriv {deriv}, channel {c}: frame-major result differs from apply"
            );
        }
    }
}

#[test]
fn savgol_frames_refuses_long_windows_and_non_finite_input() {
    let filter = SavgolFilter::new(9, 2, 0, 1.0).unwrap();
    let x = random_frames(8, 2, 3);
    let mut out = vec![0.0; x.len()];
    assert_eq!(
        filter.apply_frames_into(&x, 2, &mut out),
        Err(SavgolError::WindowTooLong { window: 9, len: 8 })
    );
    let mut x = random_frames(30, 2, 4);
    x[41] = f64::NAN;
    let mut out = vec![0.0; x.len()];
    assert_eq!(
        filter.apply_frames_into(&x, 2, &mut out),
        Err(SavgolError::NonFinite { index: 41 })
    );
}

#[test]
fn frame_kernels_do_not_allocate_once_sized() {
    let sos = SosCoefficients::butterworth_lowpass(4, 6.0, 120.0).unwrap();
    let (frames, channels) = (300, 31 * 3);
    let x = random_frames(frames, channels, 5);
    let mut out = vec![0.0; x.len()];
    let mut ws = FiltfiltFramesWorkspace::new(frames, channels, &sos);
    let filter = SavgolFilter::new(15, 3, 1, 1.0 / 120.0).unwrap();
    let before = allocations();
    for _ in 0..3 {
        filtfilt_sos_frames_into(&sos, &x, channels, &mut out, &mut ws).unwrap();
        filter.apply_frames_into(&x, channels, &mut out).unwrap();
    }
    assert_eq!(allocations() - before, 0, "the frame kernels allocated");
    // The workspace also serves shorter recordings without growing.
    filtfilt_sos_frames_into(
        &sos,
        &x[..200 * channels],
        channels,
        &mut out[..200 * channels],
        &mut ws,
    )
    .unwrap();
    assert_eq!(allocations() - before, 0, "a shorter call allocated");
}
