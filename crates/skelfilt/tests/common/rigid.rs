//! The synthetic rigid-segment motion shared by `rigid_pairs.rs` and `rigid_feedback.rs`.

use skelfilt::{Motion, Units};
use skelfilt_testkit::Lcg;

/// Rotation of `v` by `angle` about the unit axis `k` (Rodrigues).
fn rotate(v: [f64; 3], k: [f64; 3], angle: f64) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    let dot = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
    let cross = [
        k[1] * v[2] - k[2] * v[1],
        k[2] * v[0] - k[0] * v[2],
        k[0] * v[1] - k[1] * v[0],
    ];
    std::array::from_fn(|a| v[a] * c + cross[a] * s + k[a] * dot * (1.0 - c))
}

/// Segment sizes of the synthetic motion: 12 markers on four rigid segments.
const SEGMENTS: [usize; 4] = [4, 3, 3, 2];

/// Markers on rigid segments (mm, 100 Hz, 600 frames): each segment turns about its own axis through a large
/// angle and its centre moves on its own path, so that distances across segments change by tens of
/// millimetres; `jitter_mm` adds uniform noise per coordinate. Returns the motion and the segment of each
/// marker.
pub fn rigid_segments(jitter_mm: f64, seed: u64) -> (Motion, Vec<usize>) {
    let mut rng = Lcg(seed);
    let mut offsets = Vec::new();
    let mut segment_of = Vec::new();
    for (s, &n) in SEGMENTS.iter().enumerate() {
        for _ in 0..n {
            offsets.push([
                250.0 * rng.symmetric(),
                250.0 * rng.symmetric(),
                250.0 * rng.symmetric(),
            ]);
            segment_of.push(s);
        }
    }
    let axes: Vec<[f64; 3]> = (0..SEGMENTS.len())
        .map(|_| {
            let v = [rng.symmetric(), rng.symmetric(), rng.symmetric() + 2.0];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        })
        .collect();
    let frames = 600;
    let points = offsets.len();
    let mut pos = Vec::with_capacity(frames * points * 3);
    for t in 0..frames {
        #[expect(clippy::cast_precision_loss, reason = "frame index")]
        let time = t as f64 / 100.0;
        for (j, off) in offsets.iter().enumerate() {
            let s = segment_of[j];
            #[expect(clippy::cast_precision_loss, reason = "segment index")]
            let f = 0.4 + 0.23 * s as f64;
            let r = rotate(*off, axes[s], 1.5 * (std::f64::consts::TAU * f * time).sin());
            #[expect(clippy::cast_precision_loss, reason = "segment index")]
            let centre = [
                300.0 * s as f64 + 150.0 * (1.3 * f * time).sin(),
                100.0 * (2.1 * f * time).cos(),
                1000.0 + 80.0 * (0.7 * f * time + 0.5).sin(),
            ];
            for a in 0..3 {
                pos.push(centre[a] + r[a] + jitter_mm * rng.symmetric());
            }
        }
    }
    let names = (0..points).map(|j| format!("m{j}")).collect();
    (
        Motion::from_rate(pos, frames, names, Units::Mm, 100.0).unwrap(),
        segment_of,
    )
}
