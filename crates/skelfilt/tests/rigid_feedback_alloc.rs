//! Proves the `kalman` stage with `constrain` (rigid-pair feedback) never allocates once built: through the
//! warm-up, the discoveries of the pairs, with the unconstrained reference filters, with velocity feedback
//! and with the covariance-weighted split.

use skelfilt::Units;
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

const POINTS: usize = 6;

/// Two rigid triangles (metres) turning on their own, with a little deterministic jitter; every 40th frame
/// loses point 4.
fn frame(t: usize) -> Vec<f64> {
    let shape = [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.25, 0.1]];
    #[expect(clippy::cast_precision_loss, reason = "frame index")]
    let time = t as f64 / 100.0;
    let mut out = Vec::with_capacity(POINTS * 3);
    for (s, (w, cx)) in [(1.3, 0.0), (0.7, 1.0)].into_iter().enumerate() {
        let phase = f64::from(u8::try_from(s).unwrap());
        let (sin, cos) = (w * time + phase).sin_cos();
        for (k, p) in shape.iter().enumerate() {
            #[expect(clippy::cast_precision_loss, reason = "small indices")]
            let jitter = 0.002 * ((t * 7 + k * 13 + s * 29) as f64).sin();
            out.push(cx + cos * p[0] - sin * p[1] + jitter);
            out.push(sin * p[0] + cos * p[1] + 0.3 * (0.5 * time + phase * 2.0).sin());
            out.push(p[2] + 1.0);
        }
    }
    if t % 40 == 39 {
        out[12..15].fill(f64::NAN);
    }
    out
}

#[test]
fn kalman_with_rigid_feedback_does_not_allocate() {
    let frames: Vec<Vec<f64>> = (0..900).map(frame).collect();
    let names: Vec<String> = (0..POINTS).map(|j| format!("p{j}")).collect();
    for table in [
        "discover = 50\n",
        "discover = 50\nvelocity = \"shift\"\nlearn = \"output\"\n",
        "discover = 50\nweights = \"covariance\"\n",
    ] {
        let pipe = Pipeline::from_toml(&format!(
            "[[stage]]\nkind = \"kalman\"\ngate_probability = 0.999\n[stage.constrain]\n{table}"
        ))
        .unwrap();
        let mut online = pipe
            .online(&StreamLayout::new(names.clone(), 100.0, Units::M))
            .unwrap();
        online.update(0, &frames[0], None);
        let before = allocations();
        let mut checksum = 0.0;
        for (step, f) in frames.iter().enumerate().skip(1) {
            let t_ns = i64::try_from(step).unwrap() * 10_000_000;
            let (values, _) = online.update(t_ns, f, None);
            checksum += values.iter().filter(|v| v.is_finite()).sum::<f64>();
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{table}: update allocated {} times",
            after - before
        );
        assert!(checksum.is_finite());
    }
}
