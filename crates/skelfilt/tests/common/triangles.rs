//! Two rigid triangles turning on their own, the frames of the counting-allocator tests of the online
//! rigid-pair stage (`rigid_alloc.rs`) and of the Kalman stage with rigid-pair feedback
//! (`rigid_feedback_alloc.rs`).

/// Points per frame.
pub const POINTS: usize = 6;

/// Two rigid triangles (metres) turning on their own, with a little deterministic jitter; every 40th frame
/// loses point 4.
pub fn frame(t: usize) -> Vec<f64> {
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
