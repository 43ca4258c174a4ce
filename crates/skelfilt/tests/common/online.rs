//! The check that a causal pipeline run online, frame by frame, gives the offline run bit for bit.

use skelfilt::Motion;
use skelfilt::pipeline::{Pipeline, StreamLayout};

/// Feeds `input` frame by frame through `pipe` online and checks every value (bits) and flag against
/// `offline`, the offline run of the same pipeline on `input`.
pub fn online_equals_offline(pipe: &Pipeline, input: &Motion, offline: &Motion) {
    let mut online = pipe
        .online(&StreamLayout::of(input).expect("layout"))
        .expect("online");
    let w = input.points() * 3;
    for t in 0..input.frames() {
        let (values, flags) = online.update(input.timestamps_ns()[t], input.frame(t), None);
        let want = &offline.positions()[t * w..(t + 1) * w];
        for (c, (a, b)) in values.iter().zip(want).enumerate() {
            assert!(
                a.to_bits() == b.to_bits(),
                "frame {t} coordinate {c}: online {a}, offline {b}"
            );
        }
        assert_eq!(flags, &offline.provenance()[t * w..(t + 1) * w], "frame {t}");
    }
}
