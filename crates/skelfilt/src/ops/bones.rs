//! Bone-length constraints over a [`Motion`]: the bone tree in topological order, bone lengths (given,
//! estimated offline as the median over the recording, or online as a running median), and the projection of
//! every frame onto them ([`skelfilt_filters::constraints`]), offline or frame by frame. For recordings
//! without bones (marker sets), rigid point pairs found in the data ([`discover_rigid_pairs`]) take their
//! place, offline over the whole recording or online from the first frames ([`OnlineRigid`]).

use skelfilt_filters::Provenance;
use skelfilt_filters::constraints::{
    RunningMedian, bone_length, project_iterative, project_iterative_weighted, project_tree,
};

use crate::Motion;

/// Window of the online running median of each bone's length, frames.
pub const ONLINE_WINDOW: usize = 255;

/// Why a bone constraint could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BoneError {
    /// A line of a bone list is not `parent child`.
    #[error("bone list line {line}: expected `parent child`, got {text:?}")]
    BadLine {
        /// 1-based line number.
        line: usize,
        /// The line.
        text: String,
    },
    /// A point is the child of two bones (the bones do not form a tree).
    #[error("point {point} is the child of two bones ({first} and {second})")]
    TwoParents {
        /// The point index.
        point: usize,
        /// Index of the first bone ending at it.
        first: usize,
        /// Index of the second.
        second: usize,
    },
    /// Some bones cannot be reached from a root (a cycle).
    #[error("{count} bones form a cycle and are not reachable from a root")]
    Cycle {
        /// How many bones.
        count: usize,
    },
    /// A bone index is out of range.
    #[error("bone {bone} ({parent}, {child}) is out of range for {points} points")]
    OutOfRange {
        /// Bone index.
        bone: usize,
        /// Its parent.
        parent: usize,
        /// Its child.
        child: usize,
        /// Number of points.
        points: usize,
    },
    /// The motion has no bones.
    #[error("the motion has no bones")]
    NoBones,
    /// Given lengths do not match the bones, or one is not finite and positive.
    #[error("bone lengths: {0}")]
    BadLengths(String),
    /// No point pair of the recording is rigid enough ([`discover_rigid_pairs`]).
    #[error(
        "no rigid point pairs among {points} points over {frames} frames (relative spread at most {max_spread}): \
         the recording has no segment with two or more points, or raise `max_spread`"
    )]
    NoRigidPairs {
        /// Number of points.
        points: usize,
        /// Frames looked at.
        frames: usize,
        /// The threshold used.
        max_spread: f64,
    },
    /// A rigid-pair option is out of range.
    #[error("rigid pairs: {0}")]
    BadOptions(&'static str),
}

/// Parses a bone list: one `parent child` pair of point names per line; `#` starts a comment.
///
/// # Errors
/// [`BoneError::BadLine`] for a line that is not two names.
pub fn parse_bone_list(text: &str) -> Result<Vec<(String, String)>, BoneError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut it = line.split_whitespace();
        match (it.next(), it.next(), it.next()) {
            (Some(p), Some(c), None) => out.push((p.to_owned(), c.to_owned())),
            _ => {
                return Err(BoneError::BadLine {
                    line: i + 1,
                    text: raw.to_owned(),
                });
            }
        }
    }
    Ok(out)
}

/// The bones reordered so that every bone comes after the bone ending at its parent (breadth first from the
/// roots, the points that are no bone's child). Returns the order as indices into `bones`.
///
/// # Errors
/// [`BoneError::OutOfRange`], [`BoneError::TwoParents`] or [`BoneError::Cycle`].
pub fn topological_order(points: usize, bones: &[(usize, usize)]) -> Result<Vec<usize>, BoneError> {
    let mut parent_bone = vec![None; points];
    for (b, &(p, c)) in bones.iter().enumerate() {
        if p >= points || c >= points {
            return Err(BoneError::OutOfRange {
                bone: b,
                parent: p,
                child: c,
                points,
            });
        }
        if let Some(first) = parent_bone[c] {
            return Err(BoneError::TwoParents {
                point: c,
                first,
                second: b,
            });
        }
        parent_bone[c] = Some(b);
    }
    let mut order = Vec::with_capacity(bones.len());
    let mut placed = vec![false; bones.len()];
    // Bones whose parent point is a root, then repeatedly those whose parent's bone is placed.
    let mut frontier: Vec<usize> = (0..bones.len())
        .filter(|&b| parent_bone[bones[b].0].is_none())
        .collect();
    while let Some(b) = frontier.pop() {
        if placed[b] {
            continue;
        }
        placed[b] = true;
        order.push(b);
        let child = bones[b].1;
        frontier.extend((0..bones.len()).filter(|&n| bones[n].0 == child && !placed[n]));
    }
    if order.len() < bones.len() {
        return Err(BoneError::Cycle {
            count: bones.len() - order.len(),
        });
    }
    Ok(order)
}

/// The median length of every bone over the frames where both ends are present (`NaN` if never).
pub fn median_bone_lengths(motion: &Motion, bones: &[(usize, usize)]) -> Vec<f64> {
    bones
        .iter()
        .map(|&(p, c)| {
            let mut v: Vec<f64> = (0..motion.frames())
                .map(|t| bone_length(motion.frame(t), p, c))
                .filter(|l| l.is_finite())
                .collect();
            if v.is_empty() {
                return f64::NAN;
            }
            v.sort_unstable_by(f64::total_cmp);
            let m = v.len() / 2;
            if v.len() % 2 == 1 {
                v[m]
            } else {
                0.5 * (v[m - 1] + v[m])
            }
        })
        .collect()
}

/// How a frame is projected onto the bone lengths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Projection {
    /// Closed form, walking the tree from the root ([`project_tree`]): exact lengths, the root unchanged.
    Tree,
    /// Symmetric Gauss-Seidel sweeps over all bones ([`project_iterative`]).
    Iterative {
        /// Number of sweeps.
        sweeps: usize,
    },
}

/// Where the bone lengths come from.
#[derive(Debug, Clone, PartialEq)]
pub enum LengthSource {
    /// Known lengths, one per bone of the motion (same order), in the motion's units.
    Given(Vec<f64>),
    /// The median over the whole recording (offline only; [`constrain_motion`]).
    RecordingMedian,
    /// A running median of each bone's input length over the last [`ONLINE_WINDOW`] frames (causal).
    OnlineMedian,
}

/// A causal bone-length constraint: projects one frame at a time; allocates only when built.
#[derive(Debug, Clone)]
pub struct BoneConstraint {
    bones: Vec<(usize, usize)>,
    lengths: Vec<f64>,
    online: Option<Vec<RunningMedian<ONLINE_WINDOW>>>,
    projection: Projection,
    scratch: Vec<f64>,
    before: Vec<f64>,
}

impl BoneConstraint {
    /// A constraint over `points` points with the given bones (any order) and lengths.
    ///
    /// # Errors
    /// [`BoneError`] for bones that are not a tree, [`BoneError::NoBones`], [`BoneError::BadLengths`] for given
    /// lengths that do not match or are not finite and positive, or [`LengthSource::RecordingMedian`] (which
    /// needs the whole recording: use [`constrain_motion`]).
    pub fn new(
        points: usize,
        bones: &[(usize, usize)],
        lengths: &LengthSource,
        projection: Projection,
    ) -> Result<Self, BoneError> {
        let (given, online) = match lengths {
            LengthSource::Given(l) => {
                if l.len() != bones.len() {
                    return Err(BoneError::BadLengths(format!(
                        "{} lengths for {} bones",
                        l.len(),
                        bones.len()
                    )));
                }
                if let Some(b) = l.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(BoneError::BadLengths(format!("bone {b} has length {}", l[b])));
                }
                (l.clone(), false)
            }
            LengthSource::OnlineMedian => (vec![f64::NAN; bones.len()], true),
            LengthSource::RecordingMedian => {
                return Err(BoneError::BadLengths(
                    "the recording median is offline only: use constrain_motion".to_owned(),
                ));
            }
        };
        Self::from_parts(points, bones, &given, online, projection)
    }

    /// The constraint with `lengths` in the order of `bones` (`NaN`: that bone is left unconstrained).
    fn from_parts(
        points: usize,
        bones: &[(usize, usize)],
        lengths: &[f64],
        online: bool,
        projection: Projection,
    ) -> Result<Self, BoneError> {
        if bones.is_empty() {
            return Err(BoneError::NoBones);
        }
        let order = topological_order(points, bones)?;
        Ok(Self {
            bones: order.iter().map(|&b| bones[b]).collect(),
            lengths: order.iter().map(|&b| lengths[b]).collect(),
            online: online.then(|| vec![RunningMedian::new(); bones.len()]),
            projection,
            scratch: vec![0.0; 3 * points],
            before: vec![0.0; 3 * points],
        })
    }

    /// The bones in the order they are projected.
    pub fn bones(&self) -> &[(usize, usize)] {
        &self.bones
    }

    /// The current length of each bone (in [`BoneConstraint::bones`] order; `NaN` before an online estimate).
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// Projects one frame in place; coordinates it moves that were [`Provenance::Measured`] become
    /// [`Provenance::Filtered`]. With online lengths, the frame's own bone lengths join the running medians
    /// first. Does not allocate.
    ///
    /// # Panics
    /// If `frame` or `flags` is not `3 x points` long (a caller bug).
    #[track_caller]
    pub fn apply_frame(&mut self, frame: &mut [f64], flags: &mut [Provenance]) {
        assert!(
            frame.len() == self.scratch.len() && flags.len() == frame.len(),
            "BoneConstraint::apply_frame: expected {} values and flags, got {} and {}",
            self.scratch.len(),
            frame.len(),
            flags.len()
        );
        if let Some(medians) = &mut self.online {
            for ((m, l), &(p, c)) in medians.iter_mut().zip(&mut self.lengths).zip(&self.bones) {
                m.push(bone_length(frame, p, c));
                *l = m.median();
            }
        }
        self.before.copy_from_slice(frame);
        match self.projection {
            Projection::Tree => project_tree(frame, &mut self.scratch, &self.bones, &self.lengths),
            Projection::Iterative { sweeps } => {
                project_iterative(frame, &self.bones, &self.lengths, sweeps);
            }
        }
        for ((f, b), fl) in frame.iter().zip(&self.before).zip(flags.iter_mut()) {
            if f.to_bits() != b.to_bits() && *fl == Provenance::Measured {
                *fl = Provenance::Filtered;
            }
        }
    }
}

/// Projects every frame of `motion` onto its bones' lengths (offline helper over [`BoneConstraint`]).
///
/// # Errors
/// As [`BoneConstraint::new`]; [`BoneError::NoBones`] if the motion has none.
pub fn constrain_motion(
    motion: &mut Motion,
    lengths: &LengthSource,
    projection: Projection,
) -> Result<(), BoneError> {
    let bones = motion.bones().to_vec();
    let mut constraint = match lengths {
        // A bone never seen with both ends gets a NaN median and is left unconstrained.
        LengthSource::RecordingMedian => BoneConstraint::from_parts(
            motion.points(),
            &bones,
            &median_bone_lengths(motion, &bones),
            false,
            projection,
        )?,
        other => BoneConstraint::new(motion.points(), &bones, other, projection)?,
    };
    let frames = motion.frames();
    let width = 3 * motion.points();
    let (pos, prov) = motion.positions_and_provenance_mut();
    for t in 0..frames {
        let r = t * width..(t + 1) * width;
        constraint.apply_frame(&mut pos[r.clone()], &mut prov[r]);
    }
    Ok(())
}

/// How [`discover_rigid_pairs`] decides which point pairs are rigid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidPairOptions {
    /// Largest relative spread of a rigid pair's distance once the noise floor is taken out (0.01).
    pub max_spread: f64,
    /// Partners each point keeps: its `partners` most rigid candidate pairs (3).
    pub partners: usize,
    /// Fewest frames with both points present for a pair to be judged (10).
    pub min_frames: usize,
}

impl Default for RigidPairOptions {
    fn default() -> Self {
        Self {
            max_spread: 0.01,
            partners: 3,
            min_frames: 10,
        }
    }
}

impl RigidPairOptions {
    /// Checks the options: `max_spread` finite and positive, `partners >= 1`, `min_frames >= 2`.
    ///
    /// # Errors
    /// [`BoneError::BadOptions`] naming the option.
    pub fn validate(&self) -> Result<(), BoneError> {
        if !(self.max_spread.is_finite() && self.max_spread > 0.0) {
            return Err(BoneError::BadOptions("max_spread must be finite and positive"));
        }
        if self.partners == 0 {
            return Err(BoneError::BadOptions("partners must be at least 1"));
        }
        if self.min_frames < 2 {
            return Err(BoneError::BadOptions("min_frames must be at least 2"));
        }
        Ok(())
    }
}

/// Rigid point pairs found in a recording ([`discover_rigid_pairs`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidPairs {
    /// The pairs `(i, j)`, `i < j`, in increasing index order.
    pub pairs: Vec<(usize, usize)>,
    /// Length of each pair: the median distance over the frames seen, less the noise's lengthening (`L_ij`
    /// of [`discover_rigid_pairs`]), in the motion's units.
    pub lengths: Vec<f64>,
    /// Relative spread of each pair (see [`discover_rigid_pairs`]).
    pub spreads: Vec<f64>,
    /// Noise floor of each pair's distance (`g_ij`), in the motion's units.
    pub floors: Vec<f64>,
    /// How far each pair's distance may leave its length in a frame before the pair is not held in it
    /// ([`RigidPairFinder::pair_gate`]), in the motion's units.
    pub gates: Vec<f64>,
    /// The noise floor of the distance spread, in the motion's units.
    pub noise_floor: f64,
}

/// Rigid-pair discovery over frames held by the caller, with all scratch space allocated once
/// ([`RigidPairFinder::new`]); [`RigidPairFinder::find`] does not allocate. The rule is
/// [`discover_rigid_pairs`]'s.
#[derive(Debug, Clone)]
pub struct RigidPairFinder {
    points: usize,
    options: RigidPairOptions,
    all: Vec<(usize, usize)>,
    median: Vec<f64>,
    spread: Vec<f64>,
    relative: Vec<f64>,
    excess: Vec<f64>,
    candidates: Vec<usize>,
    values: Vec<f64>,
    floor_scratch: Vec<f64>,
    length_scratch: Vec<f64>,
    point_floor: Vec<f64>,
    pair_floor: Vec<f64>,
    gate: Vec<f64>,
    seen: Vec<usize>,
    root: Vec<usize>,
    chosen: Vec<bool>,
}

/// Width of the central 80 % of a normal distribution in standard deviations, `2 Phi^-1(0.9)`.
const RANGE_80_SIGMAS: f64 = 2.563_103_131_089_201;

/// A pair whose distance leaves its length by more than this many noise floors (plus twice `max_spread` of
/// the length) is not held in that frame.
const GATE_FLOORS: f64 = 4.0;

/// A discovered pair held back in more than 1 frame in this many (after [`DROP_AFTER`] frames) is dropped.
const DROP_ONE_IN: u32 = 20;

/// Frames a discovered pair is watched before it may be dropped.
const DROP_AFTER: u32 = 50;

/// The spread of `v` as a standard deviation from its 10 % to 90 % quantile range (robust to 10 % outliers
/// on either side, yet sensitive to a pair that is steady most of the time only); reorders `v`, not empty.
fn quantile_sigma(v: &mut [f64]) -> f64 {
    let n = v.len();
    let (lo, hi) = ((n - 1) / 10, n - 1 - (n - 1) / 10);
    let q10 = *v.select_nth_unstable_by(lo, f64::total_cmp).1;
    let q90 = *v.select_nth_unstable_by(hi, f64::total_cmp).1;
    (q90 - q10) / RANGE_80_SIGMAS
}

/// A noise floor above this fraction of the lengths it is measured on is taken for motion, not noise.
const MAX_FLOOR_RATIO: f64 = 0.3;

/// The length under a measured median distance `m` whose two ends carry noise that spreads the distance by
/// `floor` (sigma): the noise across the pair lengthens it, `m^2 ~ L^2 + 2 floor^2`; at most halved.
fn debiased(m: f64, floor: f64) -> f64 {
    (m * m - 2.0 * floor * floor).max(0.25 * m * m).sqrt()
}

/// The median of `v` (upper median for an even count); reorders `v`. `v` must not be empty.
fn select_median(v: &mut [f64]) -> f64 {
    let m = v.len() / 2;
    *v.select_nth_unstable_by(m, f64::total_cmp).1
}

impl RigidPairFinder {
    /// Scratch for `points` points and up to `max_frames` frames.
    ///
    /// # Errors
    /// [`BoneError::BadOptions`] from [`RigidPairOptions::validate`].
    pub fn new(points: usize, max_frames: usize, options: RigidPairOptions) -> Result<Self, BoneError> {
        options.validate()?;
        let all: Vec<(usize, usize)> = (0..points)
            .flat_map(|i| (i + 1..points).map(move |j| (i, j)))
            .collect();
        let n = all.len();
        Ok(Self {
            points,
            options,
            all,
            median: vec![f64::NAN; n],
            spread: vec![f64::NAN; n],
            relative: vec![f64::NAN; n],
            excess: vec![f64::NAN; n],
            candidates: Vec::with_capacity(n),
            values: vec![0.0; max_frames],
            floor_scratch: vec![0.0; points],
            length_scratch: vec![0.0; points],
            point_floor: vec![0.0; points],
            pair_floor: vec![0.0; n],
            gate: vec![f64::INFINITY; n],
            seen: vec![0; points],
            root: vec![0; points],
            chosen: vec![false; n],
        })
    }

    /// Number of point pairs judged (`points (points - 1) / 2`): the most pairs [`RigidPairFinder::find`] returns.
    pub const fn max_pairs(&self) -> usize {
        self.all.len()
    }

    fn root_of(&mut self, mut i: usize) -> usize {
        while self.root[i] != i {
            self.root[i] = self.root[self.root[i]];
            i = self.root[i];
        }
        i
    }

    /// Finds the rigid pairs of `frames` (point-major frames of `3 x points` values each, at most `max_frames`
    /// of them), writing them and their median lengths to `pairs` and `lengths` (cleared first; no allocation
    /// once they hold [`RigidPairFinder::max_pairs`]). Returns the noise floor.
    ///
    /// # Errors
    /// [`BoneError::NoRigidPairs`] when no pair qualifies (the outputs are then empty).
    ///
    /// # Panics
    /// If `frames` is not a whole number of frames or holds more than `max_frames` (a caller bug).
    #[track_caller]
    pub fn find(
        &mut self,
        frames: &[f64],
        pairs: &mut Vec<(usize, usize)>,
        lengths: &mut Vec<f64>,
    ) -> Result<f64, BoneError> {
        let width = 3 * self.points;
        assert!(
            width > 0 && frames.len().is_multiple_of(width) && frames.len() / width <= self.values.len(),
            "RigidPairFinder::find: {} values are not at most {} frames of {width}",
            frames.len(),
            self.values.len()
        );
        let count = frames.len() / width;
        pairs.clear();
        lengths.clear();
        self.measure(frames, count);
        let floor = self.noise_floor();
        // 3. Relative spread above the pair's floor; candidates below the threshold, most rigid first.
        self.candidates.clear();
        for (k, &(i, j)) in self.all.iter().enumerate() {
            let (m, sp) = (self.median[k], self.spread[k]);
            let (fi, fj) = (self.point_floor[i], self.point_floor[j]);
            self.pair_floor[k] = (0.5 * (fi * fi + fj * fj)).sqrt();
            self.gate[k] = GATE_FLOORS * self.pair_floor[k] + 2.0 * self.options.max_spread * m;
            let excess = (sp * sp - self.pair_floor[k] * self.pair_floor[k])
                .max(0.0)
                .sqrt();
            self.excess[k] = excess;
            self.relative[k] = if m > 0.0 { excess / m } else { f64::NAN };
            if self.relative[k] <= self.options.max_spread || excess <= 0.5 * self.pair_floor[k] {
                self.candidates.push(k);
            }
        }
        // Ranked by the excess in length units: what a constraint on the pair would get wrong.
        let excess = &self.excess;
        self.candidates
            .sort_unstable_by(|&a, &b| excess[a].total_cmp(&excess[b]).then(a.cmp(&b)));
        // 4. Each point's `partners` most rigid candidates, plus a minimum spanning forest of the candidates
        //    (Kruskal on the excess) so that every candidate-connected group stays connected.
        self.seen.fill(0);
        self.chosen.fill(false);
        for i in 0..self.points {
            self.root[i] = i;
        }
        for c in 0..self.candidates.len() {
            let k = self.candidates[c];
            let (i, j) = self.all[k];
            let partner = self.seen[i] < self.options.partners || self.seen[j] < self.options.partners;
            self.seen[i] += 1;
            self.seen[j] += 1;
            let (ri, rj) = (self.root_of(i), self.root_of(j));
            let spanning = ri != rj;
            if spanning {
                self.root[ri] = rj;
            }
            self.chosen[k] = partner || spanning;
        }
        for (k, &p) in self.all.iter().enumerate() {
            if self.chosen[k] {
                pairs.push(p);
                lengths.push(debiased(self.median[k], self.pair_floor[k]));
            }
        }
        if pairs.is_empty() {
            return Err(BoneError::NoRigidPairs {
                points: self.points,
                frames: count,
                max_spread: self.options.max_spread,
            });
        }
        Ok(floor)
    }

    /// Step 1 of [`RigidPairFinder::find`]: median distance and quantile spread of every pair seen in at least
    /// `min_frames` of the `count` frames (`NaN` otherwise).
    fn measure(&mut self, frames: &[f64], count: usize) {
        let width = 3 * self.points;
        for (k, &(i, j)) in self.all.iter().enumerate() {
            let mut n = 0;
            for t in 0..count {
                let d = bone_length(&frames[t * width..(t + 1) * width], i, j);
                if d.is_finite() {
                    self.values[n] = d;
                    n += 1;
                }
            }
            if n < self.options.min_frames {
                self.median[k] = f64::NAN;
                self.spread[k] = f64::NAN;
                continue;
            }
            let v = &mut self.values[..n];
            self.median[k] = select_median(v);
            self.spread[k] = quantile_sigma(v);
        }
    }

    /// Step 2 of [`RigidPairFinder::find`]: the noise floor, and each point's floor (capped at twice it).
    fn noise_floor(&mut self) -> f64 {
        // Noise floor: each point's smallest spread f_i (its most rigid partner), their median F; a floor
        //    above MAX_FLOOR_RATIO of the lengths it comes from is motion, not noise, and is dropped.
        let mut held = 0;
        for i in 0..self.points {
            let mut best = (f64::INFINITY, f64::NAN);
            for ((&(a, b), &sp), &m) in self.all.iter().zip(&self.spread).zip(&self.median) {
                if (a == i || b == i) && sp < best.0 {
                    best = (sp, m);
                }
            }
            self.point_floor[i] = best.0;
            if best.0.is_finite() {
                self.floor_scratch[held] = best.0;
                self.length_scratch[held] = best.1;
                held += 1;
            }
        }
        let floor = if held == 0 {
            0.0
        } else {
            let f = select_median(&mut self.floor_scratch[..held]);
            let l = select_median(&mut self.length_scratch[..held]);
            if f <= MAX_FLOOR_RATIO * l { f } else { 0.0 }
        };
        for f in &mut self.point_floor {
            *f = if f.is_finite() { f.min(2.0 * floor) } else { floor };
        }
        floor
    }

    /// The relative spread of pair `(i, j)` from the last [`RigidPairFinder::find`] (`NaN` if not judged).
    ///
    /// # Panics
    /// If `i == j` or an index is out of range (a caller bug).
    #[track_caller]
    pub fn relative_spread(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (i.min(j), i.max(j));
        assert!(a != b && b < self.points, "relative_spread: bad pair ({i}, {j})");
        self.relative[self.index(a, b)]
    }

    /// The noise floor of pair `(i, j)` from the last [`RigidPairFinder::find`].
    ///
    /// # Panics
    /// If `i == j` or an index is out of range (a caller bug).
    #[track_caller]
    pub fn pair_floor(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (i.min(j), i.max(j));
        assert!(a != b && b < self.points, "pair_floor: bad pair ({i}, {j})");
        self.pair_floor[self.index(a, b)]
    }

    /// How far pair `(i, j)`'s distance may leave its length in a frame before the pair is not held in it:
    /// `4 g_ij + 2 max_spread m_ij`, from the last [`RigidPairFinder::find`].
    ///
    /// # Panics
    /// If `i == j` or an index is out of range (a caller bug).
    #[track_caller]
    pub fn pair_gate(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (i.min(j), i.max(j));
        assert!(a != b && b < self.points, "pair_gate: bad pair ({i}, {j})");
        self.gate[self.index(a, b)]
    }

    /// Index of `(a, b)`, `a < b`, in the row-major upper triangle.
    const fn index(&self, a: usize, b: usize) -> usize {
        a * self.points - a * (a + 1) / 2 + (b - a - 1)
    }
}

/// The point pairs of `motion` whose distance stays nearly constant over its frames: markers on one segment,
/// the two joints of one bone. From the data alone (no topology), offline over every frame.
///
/// For every pair `(i, j)` seen with both points present in at least `min_frames` frames,
///
/// ```text
/// d_ij(t) = |x_i(t) - x_j(t)|
/// m_ij    = median_t d_ij(t)
/// s_ij    = (q90_t d_ij(t) - q10_t d_ij(t)) / 2.563           (spread: 80 % range as a sigma)
/// f_i     = min_j s_ij                                        (point i's most rigid partner)
/// F       = median_i f_i,  or 0 if F > 0.3 median_i m_i(best) (noise floor; larger is motion, not noise)
/// g_ij^2  = (min(f_i, 2F)^2 + min(f_j, 2F)^2) / 2             (the pair's floor)
/// e_ij    = sqrt(max(0, s_ij^2 - g_ij^2))                     (spread above the noise)
/// r_ij    = e_ij / m_ij                                       (relative spread)
/// L_ij    = sqrt(max(m_ij^2 - 2 g_ij^2, m_ij^2 / 4))          (length: noise across the pair lengthens it)
/// candidate:  r_ij <= max_spread  or  e_ij <= g_ij / 2         (steady, or steadier than the noise shows)
/// kept:       a candidate among the `partners` smallest e of i or of j,
///             or an edge of the minimum spanning forest of the candidates (Kruskal on e)
/// ```
///
/// Measurement noise adds about the same spread to every pair, rigid or not, so the floor is taken out before
/// comparing with the length: on clean data it is about 0 and `r` is the plain relative spread. The threshold
/// is relative (a long pair may stretch more), the ranking absolute (a constraint's error is in millimetres,
/// not per cent): a standing body's ankle-to-head distance is steady to 2 % but not a bone. The rule
/// cannot tell noise from motion when no point has a rigid partner and the spreads are small against the
/// lengths: then it reports pairs that are only as steady as the noise. The
/// spanning forest keeps each group of candidates connected when the `partners` nearest pick several cliques
/// inside it. The spread is a quantile range, not a MAD: a pair steady in 60 % of the frames only (a foot and
/// the starting block) has a small MAD, yet the range still ignores 10 % outliers on either side. Kruskal, "On the shortest spanning subtree of a graph", Proc. AMS 7,
/// 1956.
///
/// # Errors
/// [`BoneError::BadOptions`], or [`BoneError::NoRigidPairs`] when no pair qualifies.
pub fn discover_rigid_pairs(motion: &Motion, options: &RigidPairOptions) -> Result<RigidPairs, BoneError> {
    let mut finder = RigidPairFinder::new(motion.points(), motion.frames(), *options)?;
    let mut pairs = Vec::new();
    let mut lengths = Vec::new();
    let noise_floor = finder.find(motion.positions(), &mut pairs, &mut lengths)?;
    let spreads = pairs.iter().map(|&(i, j)| finder.relative_spread(i, j)).collect();
    let floors = pairs.iter().map(|&(i, j)| finder.pair_floor(i, j)).collect();
    let gates = pairs.iter().map(|&(i, j)| finder.pair_gate(i, j)).collect();
    Ok(RigidPairs {
        pairs,
        lengths,
        spreads,
        floors,
        gates,
        noise_floor,
    })
}

/// Projects every frame of `motion` onto rigid pairs found in it ([`discover_rigid_pairs`], over the whole
/// recording: offline), with `sweeps` iterative sweeps ([`project_iterative`]; the pairs form a graph, not a
/// tree). Lengths: the discovery lengths for [`LengthSource::RecordingMedian`], a causal running median (less
/// the pair's noise lengthening, as the discovery lengths) for [`LengthSource::OnlineMedian`]. Coordinates it moves that were measured become filtered. Returns the pairs.
///
/// # Errors
/// [`BoneError::NoRigidPairs`] or [`BoneError::BadOptions`]; [`BoneError::BadLengths`] for
/// [`LengthSource::Given`] (given lengths need given pairs).
pub fn constrain_motion_rigid(
    motion: &mut Motion,
    options: &RigidPairOptions,
    lengths: &LengthSource,
    sweeps: usize,
) -> Result<RigidPairs, BoneError> {
    let found = discover_rigid_pairs(motion, options)?;
    let online = match lengths {
        LengthSource::RecordingMedian => false,
        LengthSource::OnlineMedian => true,
        LengthSource::Given(_) => {
            return Err(BoneError::BadLengths(
                "given lengths need given pairs, not discovered ones".to_owned(),
            ));
        }
    };
    let mut stage = PairConstraint::new(motion.points(), &found.pairs, sweeps)?;
    stage.gates.copy_from_slice(&found.gates);
    if online {
        stage.floors.copy_from_slice(&found.floors);
    } else {
        stage.fix_lengths(&found.lengths);
    }
    let frames = motion.frames();
    let width = 3 * motion.points();
    let (pos, prov) = motion.positions_and_provenance_mut();
    for t in 0..frames {
        let r = t * width..(t + 1) * width;
        stage.apply_frame(&mut pos[r.clone()], &mut prov[r]);
    }
    Ok(found)
}

/// Projects every frame of `motion` onto given point pairs (any graph) at their median distances over the
/// recording (offline), with `sweeps` iterative sweeps. Coordinates it moves that were measured become
/// filtered.
///
/// # Errors
/// As [`PairConstraint::new`].
pub fn constrain_motion_pairs(
    motion: &mut Motion,
    pairs: &[(usize, usize)],
    sweeps: usize,
) -> Result<(), BoneError> {
    let mut constraint = PairConstraint::new(motion.points(), pairs, sweeps)?;
    constraint.fix_lengths(&median_bone_lengths(motion, pairs));
    let width = 3 * motion.points();
    let frames = motion.frames();
    let (pos, prov) = motion.positions_and_provenance_mut();
    for t in 0..frames {
        let r = t * width..(t + 1) * width;
        constraint.apply_frame(&mut pos[r.clone()], &mut prov[r]);
    }
    Ok(())
}

/// A causal distance constraint over any set of point pairs (a graph, cycles allowed): each frame projected by
/// [`project_iterative`] onto lengths that are fixed or a running median of each pair's input length over the
/// last [`ONLINE_WINDOW`] frames. Allocates only when built.
#[derive(Debug, Clone)]
pub struct PairConstraint {
    points: usize,
    pairs: Vec<(usize, usize)>,
    lengths: Vec<f64>,
    floors: Vec<f64>,
    gates: Vec<f64>,
    watched: Vec<(u32, u32)>,
    active: Vec<f64>,
    medians: Vec<RunningMedian<ONLINE_WINDOW>>,
    online: bool,
    sweeps: usize,
    before: Vec<f64>,
}

impl PairConstraint {
    /// A constraint over `points` points and `pairs` with running-median lengths.
    ///
    /// # Errors
    /// [`BoneError::NoBones`] for no pairs, [`BoneError::OutOfRange`] for an index out of range or a pair of a
    /// point with itself.
    pub fn new(points: usize, pairs: &[(usize, usize)], sweeps: usize) -> Result<Self, BoneError> {
        if pairs.is_empty() {
            return Err(BoneError::NoBones);
        }
        check_pairs(points, pairs)?;
        let mut out = Self::empty(points, pairs.len(), sweeps);
        out.set_pairs(pairs);
        Ok(out)
    }

    /// An unconstrained instance with room for `capacity` pairs ([`PairConstraint::set_pairs`] within it does
    /// not allocate).
    fn empty(points: usize, capacity: usize, sweeps: usize) -> Self {
        Self {
            points,
            pairs: Vec::with_capacity(capacity),
            lengths: Vec::with_capacity(capacity),
            floors: Vec::with_capacity(capacity),
            gates: Vec::with_capacity(capacity),
            watched: Vec::with_capacity(capacity),
            active: Vec::with_capacity(capacity),
            medians: Vec::with_capacity(capacity),
            online: true,
            sweeps,
            before: vec![0.0; 3 * points],
        }
    }

    /// Replaces the pairs (running-median lengths, empty windows, no noise floor).
    fn set_pairs(&mut self, pairs: &[(usize, usize)]) {
        self.pairs.clear();
        self.pairs.extend_from_slice(pairs);
        self.lengths.clear();
        self.lengths.resize(pairs.len(), f64::NAN);
        self.floors.clear();
        self.floors.resize(pairs.len(), 0.0);
        self.gates.clear();
        self.gates.resize(pairs.len(), f64::INFINITY);
        self.watched.clear();
        self.watched.resize(pairs.len(), (0, 0));
        self.active.clear();
        self.active.resize(pairs.len(), f64::NAN);
        self.medians.clear();
        self.medians.resize(pairs.len(), RunningMedian::new());
        self.online = true;
    }

    /// Fixes the lengths (one per pair, in the order given) instead of the running median.
    ///
    /// # Panics
    /// If `lengths` does not have one value per pair (a caller bug).
    #[track_caller]
    pub fn fix_lengths(&mut self, lengths: &[f64]) {
        assert_eq!(
            lengths.len(),
            self.pairs.len(),
            "fix_lengths: one length per pair"
        );
        self.lengths.copy_from_slice(lengths);
        self.online = false;
    }

    /// Empties the running medians (fixed lengths stay).
    fn clear_lengths(&mut self) {
        if self.online {
            self.medians.iter_mut().for_each(RunningMedian::clear);
            self.lengths.fill(f64::NAN);
        }
        self.watched.fill((0, 0));
    }

    /// Adds one frame's pair lengths to the running medians (without projecting it).
    fn learn(&mut self, frame: &[f64]) {
        if self.online {
            let each = self
                .medians
                .iter_mut()
                .zip(&mut self.lengths)
                .zip(&self.pairs)
                .zip(&self.floors);
            for (((m, l), &(p, c)), &floor) in each {
                m.push(bone_length(frame, p, c));
                *l = debiased(m.median(), floor);
            }
        }
    }

    /// Sets the lengths held in this frame: a pair whose distance leaves its length by more than its gate is
    /// let go for the frame; one let go in more than 1 frame in [`DROP_ONE_IN`] (after [`DROP_AFTER`] frames)
    /// is let go for good (it was not rigid: the frames it was found in did not show it move).
    fn gate(&mut self, frame: &[f64]) {
        let each = self
            .pairs
            .iter()
            .zip(&self.lengths)
            .zip(&self.gates)
            .zip(&mut self.watched);
        for ((((&(p, c), &l), &g), w), a) in each.zip(&mut self.active) {
            let d = bone_length(frame, p, c);
            let dropped = w.0 >= DROP_AFTER && w.1 * DROP_ONE_IN > w.0;
            if dropped || !d.is_finite() || !g.is_finite() {
                *a = if dropped { f64::NAN } else { l };
                continue;
            }
            w.0 += 1;
            if (d - l).abs() > g {
                w.1 += 1;
                *a = f64::NAN;
            } else {
                *a = l;
            }
        }
    }

    /// The pairs.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// Pairs let go for good by the gate (see [`PairConstraint::apply_frame`]).
    pub fn dropped(&self) -> usize {
        self.watched
            .iter()
            .filter(|w| w.0 >= DROP_AFTER && w.1 * DROP_ONE_IN > w.0)
            .count()
    }

    /// The current length of each pair (`NaN` before an online estimate).
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// Projects one frame in place; with running-median lengths the frame's own lengths join the medians
    /// first. Discovered pairs are gated: one whose distance leaves its length by more than its gate
    /// ([`RigidPairFinder::pair_gate`]) is not held in that frame, and one let go in more than 1 frame in 20
    /// (after 50) is dropped. Coordinates it moves that were [`Provenance::Measured`] become [`Provenance::Filtered`]. Does not
    /// allocate.
    ///
    /// # Panics
    /// If `frame` or `flags` is not `3 x points` long (a caller bug).
    #[track_caller]
    pub fn apply_frame(&mut self, frame: &mut [f64], flags: &mut [Provenance]) {
        self.apply_frame_from(None, None, frame, flags);
    }

    /// As [`PairConstraint::apply_frame`], with the lengths learned and the gate checked on `reference` (the
    /// same points unconstrained) instead of `frame`, or on `frame` when `None`; with `weights` (one position
    /// variance per point) the corrections are split by variance ([`project_iterative_weighted`]).
    #[track_caller]
    fn apply_frame_from(
        &mut self,
        reference: Option<&[f64]>,
        weights: Option<&[f64]>,
        frame: &mut [f64],
        flags: &mut [Provenance],
    ) {
        assert!(
            frame.len() == 3 * self.points
                && flags.len() == frame.len()
                && reference.is_none_or(|r| r.len() == frame.len())
                && weights.is_none_or(|w| w.len() == self.points),
            "PairConstraint::apply_frame: expected {} values, flags and reference values and {} weights, got {}, \
             {}, {:?} and {:?}",
            3 * self.points,
            self.points,
            frame.len(),
            flags.len(),
            reference.map(<[f64]>::len),
            weights.map(<[f64]>::len)
        );
        let seen = reference.unwrap_or(frame);
        self.learn(seen);
        self.gate(seen);
        self.before.copy_from_slice(frame);
        project_iterative_weighted(frame, &self.pairs, &self.active, weights, self.sweeps);
        for ((f, b), fl) in frame.iter().zip(&self.before).zip(flags.iter_mut()) {
            if f.to_bits() != b.to_bits() && *fl == Provenance::Measured {
                *fl = Provenance::Filtered;
            }
        }
    }
}

fn check_pairs(points: usize, pairs: &[(usize, usize)]) -> Result<(), BoneError> {
    match pairs
        .iter()
        .position(|&(p, c)| p >= points || c >= points || p == c)
    {
        Some(b) => Err(BoneError::OutOfRange {
            bone: b,
            parent: pairs[b].0,
            child: pairs[b].1,
            points,
        }),
        None => Ok(()),
    }
}

/// Discoveries of an [`OnlineRigid`]: at `N`, `2N`, `4N` and `8N` frames.
const REDISCOVER_UNTIL: usize = 8;

/// Rigid-pair constraint run frame by frame (look-ahead 0): the first `N = discover_frames` frames pass
/// through unchanged while they are kept; at frame `N` the rigid pairs of the kept frames are found
/// ([`RigidPairFinder`], the rule of [`discover_rigid_pairs`]), their running medians are seeded with the kept
/// frames, and that and every later frame is projected ([`PairConstraint`]). Frames are kept up to `8N` and the
/// pairs found again from all kept frames at `2N`, `4N` and `8N` (a pair that looked rigid while the body
/// stood still is let go once it moves). With given pairs there is no warm-up. Allocates only when built.
#[derive(Debug, Clone)]
pub struct OnlineRigid {
    finder: Option<RigidPairFinder>,
    kept: Vec<f64>,
    kept_frames: usize,
    discover_frames: usize,
    next_discovery: usize,
    constraint: PairConstraint,
    found: Vec<(usize, usize)>,
    found_lengths: Vec<f64>,
    state: OnlineState,
}

/// Where an [`OnlineRigid`] stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnlineState {
    /// Keeping frames to find the pairs in.
    Learning,
    /// Projecting onto the pairs.
    Constraining,
    /// No rigid pair was found in the kept frames: frames pass through unchanged.
    NoPairs,
}

impl OnlineRigid {
    /// Pairs discovered from the first `discover_frames` frames (at least `options.min_frames`).
    ///
    /// # Errors
    /// [`BoneError::BadOptions`] for bad options or `discover_frames < options.min_frames`.
    pub fn discovering(
        points: usize,
        discover_frames: usize,
        options: RigidPairOptions,
        sweeps: usize,
    ) -> Result<Self, BoneError> {
        if discover_frames < options.min_frames {
            return Err(BoneError::BadOptions(
                "discover must be at least min_frames frames",
            ));
        }
        let most = discover_frames.saturating_mul(REDISCOVER_UNTIL);
        let finder = RigidPairFinder::new(points, most, options)?;
        let capacity = finder.max_pairs();
        Ok(Self {
            finder: Some(finder),
            kept: Vec::with_capacity(most.saturating_mul(3 * points)),
            kept_frames: 0,
            discover_frames: most,
            next_discovery: discover_frames,
            constraint: PairConstraint::empty(points, capacity, sweeps),
            found: Vec::with_capacity(capacity),
            found_lengths: Vec::with_capacity(capacity),
            state: OnlineState::Learning,
        })
    }

    /// Given pairs with running-median lengths, projected from the first frame.
    ///
    /// # Errors
    /// As [`PairConstraint::new`].
    pub fn given(points: usize, pairs: &[(usize, usize)], sweeps: usize) -> Result<Self, BoneError> {
        Ok(Self {
            finder: None,
            kept: Vec::new(),
            kept_frames: 0,
            discover_frames: 0,
            next_discovery: 0,
            constraint: PairConstraint::new(points, pairs, sweeps)?,
            found: Vec::new(),
            found_lengths: Vec::new(),
            state: OnlineState::Constraining,
        })
    }

    /// Where the constraint stands.
    pub const fn state(&self) -> OnlineState {
        self.state
    }

    /// The pairs projected onto (empty while learning or when none were found).
    pub fn pairs(&self) -> &[(usize, usize)] {
        self.constraint.pairs()
    }

    /// Steps one frame in place (see [`PairConstraint::apply_frame`] for the flags). Does not allocate.
    ///
    /// # Panics
    /// If `frame` or `flags` is not `3 x points` long (a caller bug).
    #[track_caller]
    pub fn apply_frame(&mut self, frame: &mut [f64], flags: &mut [Provenance]) {
        self.apply_frame_with(None, None, frame, flags);
    }

    /// As [`OnlineRigid::apply_frame`], with two options for a constraint fed back into the filter that
    /// produced `frame`. Does not allocate.
    /// - `reference`: the same points unconstrained. The pairs are found, and the lengths learned, in it instead
    ///   of in `frame` (whose fed-back output would otherwise confirm its own lengths and never let a wrong pair
    ///   go).
    /// - `weights`: one position variance per point. Each pair's correction is split by the variances of its
    ///   ends ([`project_iterative_weighted`]): the minimum-variance projection of a filter's estimate.
    ///
    /// # Panics
    /// If `reference`, `frame` or `flags` is not `3 x points` long or `weights` not `points` long (a caller
    /// bug).
    #[track_caller]
    pub fn apply_frame_with(
        &mut self,
        reference: Option<&[f64]>,
        weights: Option<&[f64]>,
        frame: &mut [f64],
        flags: &mut [Provenance],
    ) {
        assert!(
            reference.is_none_or(|r| r.len() == frame.len()),
            "OnlineRigid::apply_frame_with: reference and frame differ in length"
        );
        if let Some(finder) = self.finder.as_mut()
            && self.kept_frames < self.discover_frames
        {
            self.kept.extend_from_slice(reference.unwrap_or(frame));
            self.kept_frames += 1;
            if self.kept_frames == self.next_discovery {
                self.next_discovery = self.next_discovery.saturating_mul(2).min(self.discover_frames);
                if finder
                    .find(&self.kept, &mut self.found, &mut self.found_lengths)
                    .is_ok()
                {
                    self.constraint.set_pairs(&self.found);
                    for ((g, gate), &(i, j)) in self
                        .constraint
                        .floors
                        .iter_mut()
                        .zip(&mut self.constraint.gates)
                        .zip(&self.found)
                    {
                        *g = finder.pair_floor(i, j);
                        *gate = finder.pair_gate(i, j);
                    }
                    // Seed the medians with the kept frames before this one (which joins them below).
                    let width = frame.len();
                    let end = self.kept_frames - 1;
                    for t in end.saturating_sub(ONLINE_WINDOW)..end {
                        self.constraint.learn(&self.kept[t * width..(t + 1) * width]);
                    }
                    self.state = OnlineState::Constraining;
                } else if self.state == OnlineState::Learning {
                    self.state = OnlineState::NoPairs;
                }
            }
        }
        if self.state == OnlineState::Constraining {
            self.constraint.apply_frame_from(reference, weights, frame, flags);
        }
    }

    /// Back to the start: given pairs keep their pairs and empty their medians; discovered ones learn again.
    pub fn reset(&mut self) {
        self.kept.clear();
        self.kept_frames = 0;
        self.next_discovery = self.discover_frames / REDISCOVER_UNTIL;
        if self.finder.is_some() {
            self.constraint.set_pairs(&[]);
            self.state = OnlineState::Learning;
        } else {
            self.constraint.clear_lengths();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use skelfilt_filters::kalman::{Kalman, KalmanParams};
    use skelfilt_filters::{PointBank, VecPointBank};

    use super::*;
    use crate::metrics::score;
    use crate::noise::{NoiseKind, NoiseParams, corrupt};

    fn data_dir() -> PathBuf {
        std::env::var_os("SKELFILT_DATA").map_or_else(
            || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
            PathBuf::from,
        )
    }

    /// `cmu_01_01_joints.trc` (31 joints, 120 Hz, exactly constant bone lengths) with its bones, first 1200
    /// frames.
    fn cmu() -> Motion {
        let dir = data_dir().join("clean");
        let mut m = crate::io::read(dir.join("cmu_01_01_joints.trc")).expect("CMU joints TRC");
        let list = std::fs::read_to_string(dir.join("cmu_joints.bones")).expect("cmu_joints.bones");
        m.set_bones_by_name(&parse_bone_list(&list).unwrap()).unwrap();
        m.slice_frames(0, 1200)
    }

    /// Causal constant-velocity Kalman over every joint (sigma of LEJ noise, 6 Hz motion bandwidth).
    fn kalman(noisy: &Motion) -> Motion {
        let mut out = noisy.clone();
        let params = KalmanParams::<2>::from_noise(100.0 / 3f64.sqrt(), 6.0, 120.0).unwrap();
        let mut bank: VecPointBank<Kalman<2>> = PointBank::uniform(noisy.points(), &Kalman::new(params));
        let width = 3 * noisy.points();
        let ts = noisy.timestamps_ns().to_vec();
        let (pos, prov) = out.positions_and_provenance_mut();
        let mut input = vec![0.0; width];
        for (t, &t_ns) in ts.iter().enumerate() {
            let r = t * width..(t + 1) * width;
            input.copy_from_slice(&pos[r.clone()]);
            bank.step_frame(t_ns, &input, None, &mut pos[r.clone()], &mut prov[r]);
        }
        out
    }

    #[test]
    fn bone_list_and_tree_order() {
        let bones = parse_bone_list("# c\nroot a\n a b # x\nroot c\n").unwrap();
        assert_eq!(bones.len(), 3);
        assert!(matches!(
            parse_bone_list("a b c"),
            Err(BoneError::BadLine { line: 1, .. })
        ));
        // Child before parent in the input: reordered.
        let order = topological_order(4, &[(1, 2), (0, 1), (0, 3)]).unwrap();
        let pos = |b: usize| order.iter().position(|&o| o == b).unwrap();
        assert!(pos(1) < pos(0));
        assert!(matches!(
            topological_order(3, &[(0, 1), (2, 1)]),
            Err(BoneError::TwoParents { point: 1, .. })
        ));
        assert!(matches!(
            topological_order(3, &[(1, 2), (2, 1)]),
            Err(BoneError::Cycle { count: 2 })
        ));
        assert!(matches!(
            topological_order(2, &[(0, 5)]),
            Err(BoneError::OutOfRange { .. })
        ));
    }

    #[test]
    fn cmu_bone_lengths_are_constant_and_projection_keeps_the_truth() {
        let truth = cmu();
        let lengths = median_bone_lengths(&truth, truth.bones());
        assert_eq!(lengths.len(), 30);
        let mut projected = truth.clone();
        constrain_motion(&mut projected, &LengthSource::Given(lengths), Projection::Tree).unwrap();
        let s = score(&projected, &truth);
        // Constant to the file's printed precision (1e-4 mm).
        assert!(
            s.overall.mpjpe_mm < 1e-3 && s.bone_length_mm.unwrap() < 1e-3,
            "{:?}",
            s.overall
        );
    }

    #[test]
    fn projection_after_kalman_reduces_bone_error_and_mpjpe_under_lej() {
        let truth = cmu();
        let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 7);
        let filtered = kalman(&noisy);
        let known = LengthSource::Given(median_bone_lengths(&truth, truth.bones()));
        let run = |source: &LengthSource, projection: Projection| {
            let mut m = filtered.clone();
            constrain_motion(&mut m, source, projection).unwrap();
            score(&m, &truth)
        };
        let (s_noisy, s_kf) = (score(&noisy, &truth), score(&filtered, &truth));
        let iter = Projection::Iterative { sweeps: 10 };
        let given_iter = run(&known, iter);
        let given_tree = run(&known, Projection::Tree);
        let online_iter = run(&LengthSource::OnlineMedian, iter);
        let recording_iter = run(&LengthSource::RecordingMedian, iter);
        let report = |name: &str, s: &crate::metrics::Scores| {
            eprintln!(
                "{name:32} MPJPE {:6.2} mm, bone-length error {:6.2} mm",
                s.overall.mpjpe_mm,
                s.bone_length_mm.unwrap()
            );
        };
        report("LEJ input", &s_noisy);
        report("Kalman CV", &s_kf);
        report("Kalman + given, iterative", &given_iter);
        report("Kalman + given, tree", &given_tree);
        report("Kalman + online median, iter.", &online_iter);
        report("Kalman + recording median, iter.", &recording_iter);
        let bone = |s: &crate::metrics::Scores| s.bone_length_mm.unwrap();
        assert!(
            bone(&given_iter) < 0.2 * bone(&s_kf),
            "{} vs {}",
            bone(&given_iter),
            bone(&s_kf)
        );
        assert!(given_iter.overall.mpjpe_mm < s_kf.overall.mpjpe_mm);
        assert!(bone(&online_iter) < 0.7 * bone(&s_kf));
        assert!(online_iter.overall.mpjpe_mm < s_kf.overall.mpjpe_mm);
        assert!(bone(&recording_iter) < 0.7 * bone(&s_kf));
    }
}
