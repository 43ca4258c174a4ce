//! Kalman filtering with bone-length correction by differential evolution, after Das et al.: the survey's
//! hybrid comparison method for bone-length constraints.
//!
//! P. Das, K. Chakravarty, A. Chowdhury, D. Chatterjee, A. Sinha, A. Pal, "Improving joint position
//! estimation of Kinect using anthropometric constraint based adaptive Kalman filter for rehabilitation",
//! Biomedical Physics & Engineering Express 4(3), 2018 (and the conference version "Improvement in
//! Kinect-based measurements using anthropometric constraints for rehabilitation", IEEE ICC 2017), as
//! summarised by Martini, Calanca & Bombieri, "A survey on filtering and completion of 3D human skeletons",
//! Computer Science Review 2025: a Kalman filter tracks every joint, differential evolution (DE) then moves
//! the filtered joints to minimise the fluctuation of the bone lengths, and the corrected positions are fed
//! back into the filters. The papers give no code; this is our reading of that loop, stated here in full:
//!
//! ```text
//! per frame t:
//!   x_j  = Kalman_j(z_j)                                   (filtered position of joint j)
//!   for each sweep, for each joint j (index order):
//!     y_j = argmin_y  sum_(bones b = (j, k))  (|y - y_k| - L_b)^2  +  lambda |y - x_j|^2
//!           (y_k: the corrected neighbour if already visited in this sweep, else its filtered position)
//!           by DE/rand/1/bin (Storn & Price 1997, "Differential evolution - a simple and efficient heuristic
//!           for global optimization over continuous spaces", J. Global Optim. 11):
//!             population of NP points: x_j and NP - 1 points uniform in the cube x_j +- radius
//!             each generation, for each member i:  v = p_r1 + F (p_r2 - p_r3)  (r1, r2, r3 distinct, != i)
//!                                                 u_d = v_d if rand < CR or d = d_rand, else p_i,d
//!                                                 p_i = u if cost(u) <= cost(p_i)
//!             y_j = the best member after G generations
//!   feedback: the position component of Kalman_j's state is set to y_j
//!   output y_j
//! ```
//!
//! The population, the number of generations and the random stream are fixed (seeded), so the output is
//! reproducible, and the filter's workspace is allocated once: a step allocates nothing. Since `x_j` is in
//! the initial population and DE replaces a member only by a better one, the corrected skeleton never costs
//! more than the filtered one.

use alloc::vec;
use alloc::vec::Vec;

use super::linear::{Kalman, KalmanParams};
use crate::{ParamError, PointFilter, Provenance};

/// Validated parameters of the differential evolution of [`KalmanDe`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeParams {
    population: usize,
    generations: usize,
    mutation: f64,
    crossover: f64,
    weight: f64,
    radius: f64,
    sweeps: usize,
    seed: u64,
}

impl DeParams {
    /// DE with `population` members (at least 4) evolved for `generations`, mutation factor `F = mutation` in
    /// `(0, 2]`, crossover rate `CR = crossover` in `[0, 1]`, the weight `lambda = weight >= 0` of the distance
    /// to the filtered position, and the initial population drawn within `radius` (length units) of the
    /// filtered position. One sweep over the joints, seed 0.
    ///
    /// # Errors
    /// [`ParamError`] naming the first parameter out of its range.
    pub fn new(
        population: usize,
        generations: usize,
        mutation: f64,
        crossover: f64,
        weight: f64,
        radius: f64,
    ) -> Result<Self, ParamError> {
        if population < 4 {
            return Err(ParamError::BadInteger {
                name: "population",
                value: population,
                rule: "differential evolution needs at least 4 members (DE/rand/1 draws 3 others)",
            });
        }
        if generations == 0 {
            return Err(ParamError::BadInteger {
                name: "generations",
                value: 0,
                rule: "differential evolution needs at least one generation",
            });
        }
        let mutation = ParamError::check_range("mutation", mutation, 1e-6, 2.0)?;
        let crossover = ParamError::check_range("crossover", crossover, 0.0, 1.0)?;
        let weight = ParamError::check_range("weight", weight, 0.0, f64::MAX)?;
        let radius = ParamError::check_positive("radius", radius)?;
        Ok(Self {
            population,
            generations,
            mutation,
            crossover,
            weight,
            radius,
            sweeps: 1,
            seed: 0,
        })
    }

    /// Sets the seed of the random stream.
    #[must_use]
    pub const fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// Sets the number of sweeps over the joints per frame (at least 1).
    ///
    /// # Errors
    /// [`ParamError::BadInteger`] for 0.
    pub fn with_sweeps(self, sweeps: usize) -> Result<Self, ParamError> {
        if sweeps == 0 {
            return Err(ParamError::BadInteger {
                name: "sweeps",
                value: 0,
                rule: "at least one sweep over the joints",
            });
        }
        Ok(Self { sweeps, ..self })
    }

    /// Members of the population.
    pub const fn population(&self) -> usize {
        self.population
    }

    /// Generations per joint and sweep.
    pub const fn generations(&self) -> usize {
        self.generations
    }
}

/// `SplitMix64` (Steele, Lea & Flood 2014): a small, seeded, allocation-free random stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `0..n` (`n > 0`; the modulo bias is below `n / 2^64`).
    #[expect(clippy::cast_possible_truncation, reason = "the result is below n, a usize")]
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// A bank of [`Kalman`] filters, one per joint, whose outputs are corrected towards given bone lengths by
/// differential evolution, with feedback into the filters (see the module docs).
#[derive(Debug, Clone)]
pub struct KalmanDe<const N: usize> {
    filters: Vec<Kalman<N>>,
    params: DeParams,
    lengths: Vec<f64>,
    // Bones incident on each joint: `adjacency[start[j]..start[j + 1]]` holds `(neighbour, bone)`.
    start: Vec<usize>,
    adjacency: Vec<(usize, usize)>,
    filtered: Vec<f64>,
    population: Vec<[f64; 3]>,
    cost: Vec<f64>,
    rng: SplitMix,
}

impl<const N: usize> KalmanDe<N> {
    /// One filter with `kalman` per joint of a skeleton of `points` joints with `bones` (`(parent, child)`
    /// joint indices) of lengths `lengths` (length units; a `NaN` length leaves that bone unconstrained).
    ///
    /// # Panics
    /// If `lengths` does not have one entry per bone or a bone names a joint `>= points` (caller bugs).
    #[track_caller]
    pub fn new(
        kalman: KalmanParams<N>,
        points: usize,
        bones: &[(usize, usize)],
        lengths: &[f64],
        de: DeParams,
    ) -> Self {
        assert!(
            lengths.len() == bones.len(),
            "KalmanDe: {} lengths for {} bones",
            lengths.len(),
            bones.len()
        );
        let mut degree = vec![0usize; points];
        for &(p, c) in bones {
            assert!(
                p < points && c < points,
                "KalmanDe: bone ({p}, {c}) outside {points} joints"
            );
            degree[p] += 1;
            degree[c] += 1;
        }
        let mut start = vec![0usize; points + 1];
        for j in 0..points {
            start[j + 1] = start[j] + degree[j];
        }
        let mut fill = start.clone();
        let mut adjacency = vec![(0, 0); start[points]];
        for (b, &(p, c)) in bones.iter().enumerate() {
            adjacency[fill[p]] = (c, b);
            fill[p] += 1;
            adjacency[fill[c]] = (p, b);
            fill[c] += 1;
        }
        Self {
            filters: vec![Kalman::new(kalman); points],
            lengths: lengths.to_vec(),
            start,
            adjacency,
            filtered: vec![f64::NAN; points * 3],
            population: vec![[0.0; 3]; de.population],
            cost: vec![0.0; de.population],
            rng: SplitMix(de.seed),
            params: de,
        }
    }

    /// The per-joint filters.
    pub fn filters(&self) -> &[Kalman<N>] {
        &self.filters
    }

    /// The cost of position `y` for joint `j` (module docs), with the current positions `out` of the others.
    fn joint_cost(&self, j: usize, y: [f64; 3], out: &[f64]) -> f64 {
        let x = &self.filtered[j * 3..j * 3 + 3];
        let d = [y[0] - x[0], y[1] - x[1], y[2] - x[2]];
        let mut c = self.params.weight * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for &(k, b) in &self.adjacency[self.start[j]..self.start[j + 1]] {
            let l = self.lengths[b];
            let o = &out[k * 3..k * 3 + 3];
            if !(l.is_finite() && o[0].is_finite()) {
                continue;
            }
            let e = [y[0] - o[0], y[1] - o[1], y[2] - o[2]];
            let r = libm::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) - l;
            c += r * r;
        }
        c
    }

    /// DE for joint `j` (module docs); returns the best member.
    fn evolve(&mut self, j: usize, out: &[f64]) -> [f64; 3] {
        let np = self.params.population;
        let x = [
            self.filtered[j * 3],
            self.filtered[j * 3 + 1],
            self.filtered[j * 3 + 2],
        ];
        for i in 0..np {
            let mut p = x;
            if i > 0 {
                for v in &mut p {
                    *v += self.params.radius * (2.0 * self.rng.uniform() - 1.0);
                }
            }
            self.population[i] = p;
            self.cost[i] = self.joint_cost(j, p, out);
        }
        for _ in 0..self.params.generations {
            for i in 0..np {
                let pick = |avoid: [usize; 3], rng: &mut SplitMix| loop {
                    let r = rng.below(np);
                    if !avoid.contains(&r) {
                        break r;
                    }
                };
                let r1 = pick([i, i, i], &mut self.rng);
                let r2 = pick([i, r1, r1], &mut self.rng);
                let r3 = pick([i, r1, r2], &mut self.rng);
                let d_rand = self.rng.below(3);
                let mut u = self.population[i];
                for (d, ud) in u.iter_mut().enumerate() {
                    if d == d_rand || self.rng.uniform() < self.params.crossover {
                        *ud = self.population[r1][d]
                            + self.params.mutation * (self.population[r2][d] - self.population[r3][d]);
                    }
                }
                let c = self.joint_cost(j, u, out);
                if c <= self.cost[i] {
                    self.population[i] = u;
                    self.cost[i] = c;
                }
            }
        }
        let mut best = 0;
        for i in 1..np {
            if self.cost[i] < self.cost[best] {
                best = i;
            }
        }
        self.population[best]
    }

    /// One frame: `frame` holds `J x 3` coordinates (`NaN` = missing) measured at `t_ns`, `confidence` one
    /// value per joint (1 when `None`). Writes the corrected positions and one flag per coordinate (the
    /// filter's flags; a joint the filter cannot estimate stays `NaN`, flagged missing, and constrains
    /// nothing).
    ///
    /// # Panics
    /// If a slice does not have `J x 3` (`J` for `confidence`) entries (a caller bug).
    #[track_caller]
    pub fn step(
        &mut self,
        t_ns: i64,
        frame: &[f64],
        confidence: Option<&[f64]>,
        out: &mut [f64],
        flags: &mut [Provenance],
    ) {
        let points = self.filters.len();
        assert!(
            frame.len() == points * 3 && out.len() == points * 3 && flags.len() == points * 3,
            "KalmanDe::step: buffers must hold {points} x 3 values"
        );
        if let Some(c) = confidence {
            assert!(
                c.len() == points,
                "KalmanDe::step: {} confidences for {points} joints",
                c.len()
            );
        }
        for (j, f) in self.filters.iter_mut().enumerate() {
            let i = j * 3;
            let c = confidence.map_or(1.0, |c| c[j]);
            let s = f.step(t_ns, [frame[i], frame[i + 1], frame[i + 2]], c);
            self.filtered[i..i + 3].copy_from_slice(&s.xyz);
            out[i..i + 3].copy_from_slice(&s.xyz);
            flags[i..i + 3].copy_from_slice(&f.axis_flags());
        }
        for _ in 0..self.params.sweeps {
            for j in 0..points {
                if !self.filtered[j * 3].is_finite() || self.start[j] == self.start[j + 1] {
                    continue;
                }
                let y = self.evolve(j, out);
                out[j * 3..j * 3 + 3].copy_from_slice(&y);
            }
        }
        for (j, f) in self.filters.iter_mut().enumerate() {
            let y = [out[j * 3], out[j * 3 + 1], out[j * 3 + 2]];
            if y[0].is_finite() {
                f.set_position(y);
            }
        }
    }

    /// Clears every filter's state and restarts the random stream. Parameters are kept.
    pub fn reset(&mut self) {
        self.filters.iter_mut().for_each(PointFilter::reset);
        self.rng = SplitMix(self.params.seed);
    }
}
