//! Bone-length constraints: robust online bone-length estimates and the projection of a skeleton frame onto
//! given bone lengths.
//!
//! A frame is laid out point-major, `[p0.x, p0.y, p0.z, p1.x, ...]`; a bone is a `(parent, child)` pair of
//! point indices. Nothing here allocates: scratch space is the caller's.

/// A running median over the last `W` finite values (a robust online estimate of one bone's length).
///
/// `push` costs `O(1)`; `median` copies the window to the stack and selects in `O(W log W)`. Non-finite values
/// are ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunningMedian<const W: usize> {
    ring: [f64; W],
    next: usize,
    len: usize,
}

impl<const W: usize> Default for RunningMedian<W> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const W: usize> RunningMedian<W> {
    /// An empty window.
    ///
    /// # Panics
    /// If `W == 0` (a caller bug).
    #[track_caller]
    pub const fn new() -> Self {
        assert!(W > 0, "RunningMedian needs a window of at least 1");
        Self {
            ring: [0.0; W],
            next: 0,
            len: 0,
        }
    }

    /// Adds a value (ignored unless finite), dropping the oldest once `W` are held.
    pub fn push(&mut self, value: f64) {
        if !value.is_finite() {
            return;
        }
        self.ring[self.next] = value;
        self.next = (self.next + 1) % W;
        self.len = (self.len + 1).min(W);
    }

    /// Number of values held.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// `true` before the first finite value.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The median of the values held (the mean of the two middle ones for an even count); `NaN` when empty.
    pub fn median(&self) -> f64 {
        if self.len == 0 {
            return f64::NAN;
        }
        let mut buf = [0.0; W];
        let v = &mut buf[..self.len];
        v.copy_from_slice(&self.ring[..self.len]);
        v.sort_unstable_by(f64::total_cmp);
        let m = self.len / 2;
        if self.len % 2 == 1 {
            v[m]
        } else {
            0.5 * (v[m - 1] + v[m])
        }
    }

    /// Empties the window.
    pub fn clear(&mut self) {
        self.next = 0;
        self.len = 0;
    }
}

fn point(frame: &[f64], j: usize) -> [f64; 3] {
    [frame[3 * j], frame[3 * j + 1], frame[3 * j + 2]]
}

fn finite(p: [f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// The distance between two points of a frame (`NaN` if either is missing).
///
/// # Panics
/// If an index is out of range (a caller bug).
#[track_caller]
pub fn bone_length(frame: &[f64], parent: usize, child: usize) -> f64 {
    let (p, c) = (point(frame, parent), point(frame, child));
    libm::sqrt((c[0] - p[0]) * (c[0] - p[0]) + (c[1] - p[1]) * (c[1] - p[1]) + (c[2] - p[2]) * (c[2] - p[2]))
}

/// Projects a frame onto the bone lengths by walking the tree from the root: each child is placed at its
/// parent's (already projected) position plus `L` along its measured direction,
///
/// ```text
/// c' = p' + L (c - p) / |c - p|
/// ```
///
/// which moves every subtree rigidly with its parent (the closed-form "forward" pass of FABRIK-style solvers;
/// Aristidou & Lasenby, "FABRIK: A fast, iterative solver for the Inverse Kinematics problem", Graphical
/// Models 73(5), 2011). `bones` must be in topological order (a parent's own bone before its children's),
/// each point the child of at most one bone; `original` is scratch of the frame's length. A bone with a
/// missing end, a zero-length measured direction or a non-finite length is left as it is.
///
/// # Panics
/// If `lengths` and `bones` differ in length, `original` is shorter than `frame`, or an index is out of range
/// (caller bugs).
#[track_caller]
pub fn project_tree(frame: &mut [f64], original: &mut [f64], bones: &[(usize, usize)], lengths: &[f64]) {
    assert_eq!(bones.len(), lengths.len(), "project_tree: one length per bone");
    let original = &mut original[..frame.len()];
    original.copy_from_slice(frame);
    for (&(p, c), &l) in bones.iter().zip(lengths) {
        let (p0, c0, p1) = (point(original, p), point(original, c), point(frame, p));
        if !(finite(p0) && finite(c0) && finite(p1) && l.is_finite()) {
            continue;
        }
        let d = [c0[0] - p0[0], c0[1] - p0[1], c0[2] - p0[2]];
        let n = libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if n <= 0.0 {
            continue;
        }
        for a in 0..3 {
            frame[3 * c + a] = p1[a] + l * d[a] / n;
        }
    }
}

/// The share of a bone's correction its parent end takes, given the two ends' variances (see
/// [`project_iterative_weighted`]).
fn parent_share(wp: f64, wc: f64) -> f64 {
    if !(wp >= 0.0 && wc >= 0.0) {
        return 0.5;
    }
    match (wp.is_infinite(), wc.is_infinite()) {
        (true, false) => 1.0,
        (false, true) => 0.0,
        (false, false) if wp + wc > 0.0 => wp / (wp + wc),
        // Both infinite or both zero.
        _ => 0.5,
    }
}

/// Projects a frame onto the bone lengths by `sweeps` Gauss-Seidel passes over all bones, each moving both
/// ends symmetrically along the bone (the distance-constraint projection of position-based dynamics; Müller,
/// Heidelberger, Hennix & Ratcliff, "Position based dynamics", JVRIP 2007, section 3.3, equal masses):
///
/// ```text
/// d = c - p,   e = (|d| - L) / (2 |d|),   p <- p + e d,   c <- c - e d
/// ```
///
/// Unlike [`project_tree`] no joint is privileged, so noise at the root is not passed down the tree: each
/// sweep takes out the components of the noise along the bones. A bone with a missing end, a zero length or a
/// non-finite target is skipped. Returns the largest remaining `| |d| - L |` after the last sweep.
///
/// # Panics
/// If `lengths` and `bones` differ in length or an index is out of range (caller bugs).
#[track_caller]
pub fn project_iterative(frame: &mut [f64], bones: &[(usize, usize)], lengths: &[f64], sweeps: usize) -> f64 {
    project_iterative_weighted(frame, bones, lengths, None, sweeps)
}

/// [`project_iterative`] with one weight per point, the variance of its position: each bone's correction is
/// split between its ends in proportion to their variances, so a well-measured point moves little and an
/// uncertain one (predicted through a gap, measured at low confidence) takes most of the correction. For one
/// bone this is the minimum-variance projection of an estimate onto the constraint (`W = P^-1` in Simon &
/// Chia, "Kalman filtering with state equality constraints", IEEE Trans. Aerospace and Electronic Systems
/// 38(1), 2002) with isotropic point covariances `w_p I`, `w_c I`; position-based dynamics with inverse masses
/// `w` (Müller et al. 2007, section 3.3):
///
/// ```text
/// d = c - p,   r = (|d| - L) / |d|,   p <- p + r d w_p / (w_p + w_c),   c <- c - r d w_c / (w_p + w_c)
/// ```
///
/// `weights = None` is the equal split of [`project_iterative`]. A bone whose two weights are both 0, both
/// infinite or not comparable (`NaN`, negative) is split equally; one infinite weight takes the whole
/// correction. Returns the largest remaining `| |d| - L |` after the last sweep.
///
/// # Panics
/// If `lengths` and `bones` differ in length, `weights` has fewer values than there are points, or an index is
/// out of range (caller bugs).
#[track_caller]
pub fn project_iterative_weighted(
    frame: &mut [f64],
    bones: &[(usize, usize)],
    lengths: &[f64],
    weights: Option<&[f64]>,
    sweeps: usize,
) -> f64 {
    assert_eq!(
        bones.len(),
        lengths.len(),
        "project_iterative: one length per bone"
    );
    if let Some(w) = weights {
        assert!(
            3 * w.len() >= frame.len(),
            "project_iterative_weighted: {} weights for {} points",
            w.len(),
            frame.len() / 3
        );
    }
    for _ in 0..sweeps {
        for (&(p, c), &l) in bones.iter().zip(lengths) {
            let (pp, cc) = (point(frame, p), point(frame, c));
            if !(finite(pp) && finite(cc) && l.is_finite()) {
                continue;
            }
            let d = [cc[0] - pp[0], cc[1] - pp[1], cc[2] - pp[2]];
            let n = libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            if n <= 0.0 {
                continue;
            }
            let share = weights.map_or(0.5, |w| parent_share(w[p], w[c]));
            let r = (n - l) / n;
            for a in 0..3 {
                frame[3 * p + a] += share * r * d[a];
                frame[3 * c + a] -= (1.0 - share) * r * d[a];
            }
        }
    }
    let mut worst: f64 = 0.0;
    for (&(p, c), &l) in bones.iter().zip(lengths) {
        let e = (bone_length(frame, p, c) - l).abs();
        if e.is_finite() {
            worst = worst.max(e);
        }
    }
    worst
}
