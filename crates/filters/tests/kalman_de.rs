//! [`KalmanDe`] (Kalman + differential evolution, Das et al.) on a synthetic chain with known bone lengths:
//! it lowers the bone-length error of the plain Kalman bank it starts from, is reproducible (seeded), handles
//! a missing joint, and stepping allocates nothing (counting allocator).
#![expect(
    clippy::cast_precision_loss,
    clippy::cast_possible_wrap,
    reason = "frame indices in these tests are small and positive"
)]

use skelfilt_filters::kalman::{DeParams, KalmanCvParams, KalmanDe};
use skelfilt_filters::{ParamError, Provenance};
use skelfilt_testkit::Lcg;

mod common;

use common::alloc::allocations;

const JOINTS: usize = 5;
const BONES: [(usize, usize); 4] = [(0, 1), (1, 2), (2, 3), (1, 4)];
const LENGTHS: [f64; 4] = [400.0, 300.0, 250.0, 350.0];
const PERIOD_NS: i64 = 10_000_000; // 100 Hz

/// A moving chain in mm with exactly the lengths `LENGTHS`: joint 0 translates, every bone swings.
fn truth(k: usize) -> [f64; 3 * JOINTS] {
    let t = k as f64 * 0.01;
    let mut p = [0.0; 3 * JOINTS];
    p[0..3].copy_from_slice(&[500.0 * (0.5 * t).sin(), 100.0 * t, 1000.0]);
    for (b, &(parent, child)) in BONES.iter().enumerate() {
        let a = 1.3 * t + b as f64;
        let e = 0.4 * (0.9 * t + 2.0 * b as f64).sin();
        let dir = [a.cos() * e.cos(), a.sin() * e.cos(), e.sin()];
        for d in 0..3 {
            p[child * 3 + d] = p[parent * 3 + d] + LENGTHS[b] * dir[d];
        }
    }
    p
}

fn bone_error(frame: &[f64]) -> f64 {
    BONES
        .iter()
        .zip(LENGTHS)
        .map(|(&(p, c), l)| {
            let d: f64 = (0..3)
                .map(|i| (frame[p * 3 + i] - frame[c * 3 + i]).powi(2))
                .sum();
            (d.sqrt() - l).abs()
        })
        .sum::<f64>()
        / BONES.len() as f64
}

fn position_error(frame: &[f64], t: &[f64]) -> f64 {
    (0..JOINTS)
        .map(|j| {
            (0..3)
                .map(|i| (frame[j * 3 + i] - t[j * 3 + i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum::<f64>()
        / JOINTS as f64
}

fn kalman() -> KalmanCvParams {
    KalmanCvParams::from_noise(58.0, 6.0, 100.0).unwrap()
}

fn de(weight: f64, generations: usize) -> DeParams {
    DeParams::new(20, generations, 0.5, 0.9, weight, 50.0)
        .unwrap()
        .with_seed(3)
}

/// Runs `frames` noisy frames (uniform jitter of +-100 mm) and returns (bone error, position error) means
/// over frames 50.., and the outputs.
fn run(bank: &mut KalmanDe<2>, frames: usize) -> (f64, f64, Vec<f64>) {
    let mut rng = Lcg(5);
    let mut out = vec![0.0; 3 * JOINTS];
    let mut flags = vec![Provenance::Missing; 3 * JOINTS];
    let (mut be, mut pe) = (0.0, 0.0);
    let mut all = Vec::new();
    for k in 0..frames {
        let t = truth(k);
        let z: Vec<f64> = t.iter().map(|v| v + 100.0 * rng.symmetric()).collect();
        bank.step(k as i64 * PERIOD_NS, &z, None, &mut out, &mut flags);
        if k >= 50 {
            be += bone_error(&out);
            pe += position_error(&out, &t);
        }
        all.extend_from_slice(&out);
    }
    let n = (frames - 50) as f64;
    (be / n, pe / n, all)
}

#[test]
fn differential_evolution_lowers_the_bone_length_error() {
    // Weight 1e9: DE must stay on the filtered positions, which is the plain Kalman bank.
    let mut plain = KalmanDe::<2>::new(kalman(), JOINTS, &BONES, &LENGTHS, de(1e9, 5));
    let mut hybrid = KalmanDe::<2>::new(kalman(), JOINTS, &BONES, &LENGTHS, de(0.1, 30));
    let (bp, pp, _) = run(&mut plain, 600);
    let (bh, ph, out) = run(&mut hybrid, 600);
    assert!(bh < 0.5 * bp, "bone error: DE {bh} mm vs Kalman {bp} mm");
    assert!(ph < 1.05 * pp, "position error: DE {ph} mm vs Kalman {pp} mm");
    // Seeded and reset to the same stream: bit for bit the same outputs.
    hybrid.reset();
    let (_, _, again) = run(&mut hybrid, 600);
    assert!(out.iter().zip(&again).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn a_missing_joint_stays_missing_and_constrains_nothing() {
    let mut bank = KalmanDe::<2>::new(kalman(), JOINTS, &BONES, &LENGTHS, de(0.1, 10));
    let mut out = vec![0.0; 3 * JOINTS];
    let mut flags = vec![Provenance::Missing; 3 * JOINTS];
    let mut z = truth(0).to_vec();
    z[9..12].fill(f64::NAN);
    bank.step(0, &z, None, &mut out, &mut flags);
    assert!(out[9..12].iter().all(|v| v.is_nan()));
    assert_eq!(&flags[9..12], &[Provenance::Missing; 3]);
    assert!(
        out.iter()
            .enumerate()
            .all(|(i, v)| (9..12).contains(&i) || v.is_finite())
    );
}

#[test]
fn parameters_are_validated() {
    assert!(matches!(
        DeParams::new(3, 10, 0.5, 0.9, 0.1, 1.0),
        Err(ParamError::BadInteger {
            name: "population",
            ..
        })
    ));
    assert!(DeParams::new(10, 0, 0.5, 0.9, 0.1, 1.0).is_err());
    assert!(DeParams::new(10, 10, 0.0, 0.9, 0.1, 1.0).is_err());
    assert!(DeParams::new(10, 10, 0.5, 1.5, 0.1, 1.0).is_err());
    assert!(DeParams::new(10, 10, 0.5, 0.9, -1.0, 1.0).is_err());
    assert!(DeParams::new(10, 10, 0.5, 0.9, 0.1, 0.0).is_err());
    assert!(de(0.1, 1).with_sweeps(0).is_err());
}

#[test]
fn stepping_does_not_allocate() {
    let mut bank = KalmanDe::<2>::new(kalman(), JOINTS, &BONES, &LENGTHS, de(0.1, 10));
    let mut out = vec![0.0; 3 * JOINTS];
    let mut flags = vec![Provenance::Missing; 3 * JOINTS];
    let mut rng = Lcg(1);
    let mut z = vec![0.0; 3 * JOINTS];
    let conf = vec![1.0; JOINTS];
    let before = allocations();
    for k in 0..500 {
        let t = truth(k);
        for (v, t) in z.iter_mut().zip(t) {
            *v = t + 100.0 * rng.symmetric();
        }
        if k % 13 == 0 {
            z[4] = f64::NAN;
        }
        bank.step(k as i64 * PERIOD_NS, &z, Some(&conf), &mut out, &mut flags);
    }
    assert_eq!(allocations() - before, 0);
}
