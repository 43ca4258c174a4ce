//! Proves `OnlinePipeline::update` never allocates: a causal pipeline with every causal stage kind (a fixed-lag smoother included), over frames
//! with gaps, stale timestamps and confidences, under a global allocator counting this thread's allocations.

use skelfilt::Units;
use skelfilt::pipeline::{Pipeline, StreamLayout};
use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

const POINTS: usize = 17;

const CONFIG: &str = r#"
[[stage]]
kind = "online_ppca"
innovations = true
noise_floor = 1e-6
max_gap = 3
[[stage]]
kind = "online_ppca"
memory = "2 s"
[[stage]]
kind = "hampel"
window = 9
[[stage]]
kind = "kalman"
order = 2
gate_probability = 0.999
[[stage]]
kind = "fixed_lag"
lag = 4
[[stage]]
kind = "imm"
bandwidths_hz = [1, 4, 16]
[[stage]]
kind = "imm"
lag = 6
outlier_probability = 0.05
[[stage]]
kind = "one_euro"
beta = 0.3
[[stage]]
kind = "butterworth"
cutoff_hz = 8
order = 4
[[stage]]
kind = "holt"
[[stage]]
kind = "sma"
window = 4
[[stage]]
kind = "wma"
window = 6
[[stage]]
kind = "ema"
alpha = 0.4
[[stage]]
kind = "relative_velocity"
[[stage]]
kind = "savgol"
window = 11
[stage.points.p3]
window = 7
"#;

#[test]
fn online_update_does_not_allocate() {
    let names: Vec<String> = (0..POINTS).map(|j| format!("p{j}")).collect();
    let pipe = Pipeline::from_toml(CONFIG).unwrap();
    let mut online = pipe.online(&StreamLayout::new(names, 100.0, Units::M)).unwrap();
    let frames: Vec<Vec<f64>> = (0..53_usize)
        .map(|t| {
            (0..POINTS * 3)
                .map(|c| {
                    if (c / 3 == 2 && t % 9 < 3) || (c / 3 == 5 && t % 50 > 30) {
                        f64::NAN
                    } else {
                        (t as f64 * 0.05 + c as f64).sin()
                    }
                })
                .collect()
        })
        .collect();
    let confidence: Vec<f64> = (0..POINTS).map(|j| 0.3 + 0.04 * j as f64).collect();
    // Warm up, then count.
    online.update(0, &frames[0], None);
    let before = allocations();
    let mut checksum = 0.0;
    for step in 1..3_000_i64 {
        // Every 97th frame repeats its timestamp (stale).
        let t_ns = (step - i64::from(step % 97 == 0)) * 10_000_000;
        let idx = usize::try_from(step).unwrap() % frames.len();
        let conf = (step % 2 == 0).then_some(confidence.as_slice());
        let (values, flags) = online.update(t_ns, &frames[idx], conf);
        checksum += values.iter().filter(|v| v.is_finite()).sum::<f64>() + flags.len() as f64;
    }
    let after = allocations();
    assert_eq!(after - before, 0, "update allocated {} times", after - before);
    assert!(checksum.is_finite());
    assert_eq!(online.stale_timestamps(), 2_999 / 97);
}
