//! Proves the `kalman` and `imm` stages with `constrain` (rigid-pair feedback) never allocate once built:
//! through the warm-up, the discoveries of the pairs, with the unconstrained reference filters, with velocity
//! feedback and with the covariance-weighted split.

use skelfilt::Units;
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

#[path = "common/triangles.rs"]
mod triangles;
use triangles::{POINTS, frame};

#[test]
fn kalman_and_imm_with_rigid_feedback_do_not_allocate() {
    let frames: Vec<Vec<f64>> = (0..900).map(frame).collect();
    let names: Vec<String> = (0..POINTS).map(|j| format!("p{j}")).collect();
    for (filter, table) in [
        ("kind = \"kalman\"\ngate_probability = 0.999", "discover = 50\n"),
        (
            "kind = \"kalman\"\ngate_probability = 0.999",
            "discover = 50\nvelocity = \"shift\"\nlearn = \"output\"\n",
        ),
        (
            "kind = \"kalman\"\ngate_probability = 0.999",
            "discover = 50\nweights = \"covariance\"\n",
        ),
        ("kind = \"imm\"", "discover = 50\nweights = \"covariance\"\n"),
        (
            "kind = \"imm\"\nbandwidths_hz = [1, 4, 16]",
            "discover = 50\nvelocity = \"shift\"\n",
        ),
    ] {
        let pipe = Pipeline::from_toml(&format!("[[stage]]\n{filter}\n[stage.constrain]\n{table}")).unwrap();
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
            "{filter} / {table}: update allocated {} times",
            after - before
        );
        assert!(checksum.is_finite());
    }
}
