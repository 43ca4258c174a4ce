//! `Kalman::shift_position`: the feedback of a constraint moves the position (and, with a gain, the velocity)
//! of each axis' state, keeps the covariances, skips non-finite components, and does nothing before a state.

use skelfilt_filters::PointFilter;
use skelfilt_filters::kalman::{Kalman, KalmanParams};

#[test]
fn shift_moves_the_state_and_keeps_the_covariance() {
    let params = KalmanParams::<2>::from_noise(0.01, 6.0, 100.0).unwrap();
    let mut k = Kalman::new(params);
    k.shift_position([1.0, 1.0, 1.0], 100.0);
    assert!(!k.is_initialised());
    for t in 0..20_i64 {
        #[expect(clippy::cast_precision_loss, reason = "small frame index")]
        let x = 0.01 * t as f64;
        k.step(t * 10_000_000, [x, 0.5, -x], 1.0);
    }
    let (x0, p0) = (*k.states(), *k.axis_covariances());
    k.shift_position([0.1, f64::NAN, -0.2], 0.0);
    assert!((k.state(0)[0] - (x0[0][0] + 0.1)).abs() < 1e-12);
    assert_eq!(k.state(1)[0].to_bits(), x0[1][0].to_bits());
    assert!((k.state(2)[0] - (x0[2][0] - 0.2)).abs() < 1e-12);
    for (a, x) in x0.iter().enumerate() {
        assert_eq!(k.state(a)[1].to_bits(), x[1].to_bits(), "velocity of axis {a}");
    }
    assert_eq!(*k.axis_covariances(), p0);
    k.shift_position([0.1, 0.0, 0.0], 100.0);
    assert!((k.state(0)[1] - (x0[0][1] + 10.0)).abs() < 1e-9);
    // The next prediction starts from the shifted state.
    let out = k.step(20 * 10_000_000, [f64::NAN; 3], 1.0);
    assert!(out.xyz[0] > x0[0][0] + 0.2, "{:?}", out.xyz);
}
