//! Proves the online rigid-pair stage never allocates once built: through its warm-up, the first discovery of
//! the pairs and the later discoveries (at 2, 4 and 8 times the warm-up), in the pipeline and on its own.

use skelfilt::Provenance;
use skelfilt::Units;
use skelfilt::ops::bones::{OnlineRigid, OnlineState, RigidPairOptions};
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

#[path = "common/triangles.rs"]
mod triangles;
use triangles::{POINTS, frame};

#[test]
fn online_rigid_stage_does_not_allocate() {
    let frames: Vec<Vec<f64>> = (0..900).map(frame).collect();
    // On its own: warm-up of 50 frames, discoveries at 50, 100, 200 and 400.
    let mut rigid = OnlineRigid::discovering(POINTS, 50, RigidPairOptions::default(), 10).unwrap();
    let mut buf = vec![0.0; POINTS * 3];
    let mut flags = vec![Provenance::Measured; POINTS * 3];
    let before = allocations();
    for f in &frames {
        buf.copy_from_slice(f);
        rigid.apply_frame(&mut buf, &mut flags);
    }
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "apply_frame allocated {} times",
        after - before
    );
    assert_eq!(rigid.state(), OnlineState::Constraining);
    assert_eq!(rigid.pairs().len(), 6, "{:?}", rigid.pairs());
    // In the pipeline, after a Kalman filter.
    let names: Vec<String> = (0..POINTS).map(|j| format!("p{j}")).collect();
    let pipe = Pipeline::from_toml(
        "[[stage]]\nkind = \"kalman\"\n\n[[stage]]\nkind = \"bones\"\npairs = \"auto\"\ndiscover = 50\n\
         lengths = \"running_median\"\n",
    )
    .unwrap();
    let mut online = pipe.online(&StreamLayout::new(names, 100.0, Units::M)).unwrap();
    online.update(0, &frames[0], None);
    let before = allocations();
    let mut checksum = 0.0;
    for (step, f) in frames.iter().enumerate().skip(1) {
        let t_ns = i64::try_from(step).unwrap() * 10_000_000;
        let (values, _) = online.update(t_ns, f, None);
        checksum += values.iter().filter(|v| v.is_finite()).sum::<f64>();
    }
    let after = allocations();
    assert_eq!(after - before, 0, "update allocated {} times", after - before);
    assert!(checksum.is_finite());
}
