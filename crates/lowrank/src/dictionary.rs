//! Sparse coding of skeleton frames over a learned dictionary: K-SVD training (Aharon, Elad & Bruckstein 2006),
//! orthogonal matching pursuit (Pati, Rezaiifar & Krishnaprasad 1993), and masked coding that fills missing
//! coordinates from the observed ones (Xia et al. 2018).

use serde::{Deserialize, Serialize};

use crate::error::check;
use crate::{LowRankError, MatRef};

/// A dictionary of unit-norm atoms over centred frame vectors (`dim = 3 x points` values each), with the mean
/// frame that was removed before training. Saved and loaded as JSON ([`Dictionary::to_json`],
/// [`Dictionary::from_json`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dictionary {
    /// Values per frame.
    dim: usize,
    /// Number of atoms.
    atoms: usize,
    /// The mean frame (`dim` values), added back by every reconstruction.
    mean: Vec<f64>,
    /// The atoms, atom after atom (`atoms x dim` values, each atom of unit Euclidean norm).
    data: Vec<f64>,
}

/// Parameters of [`Dictionary::train_ksvd`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KsvdParams {
    /// Number of atoms `K`.
    pub atoms: usize,
    /// Atoms per frame `s` in the sparse coding stage.
    pub sparsity: usize,
    /// K-SVD iterations (sparse coding plus dictionary update).
    pub iterations: usize,
    /// Seed of the choice of training frames that initialise the atoms.
    pub seed: u64,
    /// Centre the frames (subtract the mean frame) before training.
    pub centre: bool,
}

impl Default for KsvdParams {
    fn default() -> Self {
        Self {
            atoms: 32,
            sparsity: 3,
            iterations: 30,
            seed: 1,
            centre: true,
        }
    }
}

/// The 64-bit mixer of splitmix64 (Steele, Lea & Flood 2014), a deterministic seeded choice.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Dictionary {
    /// A dictionary from `atoms` given atom after atom (`atoms.len() = count x dim`, normalised here) and the
    /// mean frame.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when the sizes disagree or an atom is zero or not finite.
    pub fn from_atoms(dim: usize, atoms: &[f64], mean: &[f64]) -> Result<Self, LowRankError> {
        check(dim >= 1, "dim", dim as f64, "must be at least 1")?;
        check(
            mean.len() == dim,
            "mean",
            mean.len() as f64,
            "must hold dim values",
        )?;
        check(
            !atoms.is_empty() && atoms.len().is_multiple_of(dim),
            "atoms",
            atoms.len() as f64,
            "must hold a positive multiple of dim values",
        )?;
        let mut data = atoms.to_vec();
        for atom in data.chunks_exact_mut(dim) {
            let norm = atom.iter().map(|v| v * v).sum::<f64>().sqrt();
            check(
                norm.is_finite() && norm > 0.0,
                "atoms",
                norm,
                "every atom must be finite and non-zero",
            )?;
            for v in atom.iter_mut() {
                *v /= norm;
            }
        }
        check(
            mean.iter().all(|v| v.is_finite()),
            "mean",
            f64::NAN,
            "must be finite",
        )?;
        Ok(Self {
            dim,
            atoms: atoms.len() / dim,
            mean: mean.to_vec(),
            data,
        })
    }

    /// Values per frame.
    pub const fn dim(&self) -> usize {
        self.dim
    }

    /// Number of atoms.
    pub const fn atoms(&self) -> usize {
        self.atoms
    }

    /// Atom `k` (unit norm, `dim` values).
    ///
    /// # Panics
    /// If `k >= atoms()`.
    #[track_caller]
    pub fn atom(&self, k: usize) -> &[f64] {
        &self.data[k * self.dim..(k + 1) * self.dim]
    }

    /// The mean frame.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The dictionary as JSON.
    ///
    /// # Errors
    /// Never in practice (every field is a number); serde's error otherwise.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }

    /// A dictionary from the JSON written by [`Dictionary::to_json`], checked like [`Dictionary::from_atoms`].
    ///
    /// # Errors
    /// [`DictionaryLoadError`] naming the malformed JSON or the inconsistent field.
    pub fn from_json(json: &str) -> Result<Self, DictionaryLoadError> {
        let raw: Self = serde_json::from_str(json).map_err(DictionaryLoadError::Json)?;
        raw.checked().map_err(DictionaryLoadError::Invalid)
    }

    /// A deserialised dictionary checked like [`Dictionary::from_atoms`]: its stored atoms kept bit for bit when
    /// they are unit already (as written by [`Dictionary::to_json`]), normalised otherwise.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the inconsistent field.
    pub(crate) fn checked(self) -> Result<Self, LowRankError> {
        let checked = Self::from_atoms(self.dim, &self.data, &self.mean)?;
        let unit = self.data.chunks_exact(self.dim.max(1)).all(|atom| {
            let norm = atom.iter().map(|v| v * v).sum::<f64>().sqrt();
            (norm - 1.0).abs() < 1e-12
        });
        if checked.atoms == self.atoms {
            Ok(if unit { self } else { checked })
        } else {
            Err(LowRankError::InvalidParameter {
                name: "atoms",
                value: self.atoms as f64,
                reason: "disagrees with the length of data",
            })
        }
    }

    /// Trains a dictionary on complete frames (`frames` is `count x dim`, one frame per row) by K-SVD.
    ///
    /// ```text
    /// minimise ||X - D C||_F^2  subject to ||c_i||_0 <= s for every frame i, ||d_k||_2 = 1
    /// repeat: C <- OMP(X, D, s)                                   (sparse coding stage)
    ///         for each atom k: R = the frames using k,
    ///             E_R = X_R - sum_{j != k} d_j c_j,R
    ///             (d_k, c_k,R) <- leading singular pair of E_R     (dictionary update stage)
    /// ```
    /// (Aharon, Elad & Bruckstein 2006, "K-SVD: an algorithm for designing overcomplete dictionaries for sparse
    /// representation", IEEE Trans. Signal Process. 54(11), Figure 2; the rank-1 SVD by power iteration.) The
    /// atoms start as distinct seeded training frames; an atom no frame uses is replaced by the frame worst
    /// represented. Frames are centred first when [`KsvdParams::centre`] is set.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] for parameters out of range, [`LowRankError::NonFinite`] for a
    /// non-finite training value.
    pub fn train_ksvd(frames: MatRef<'_, f64>, params: &KsvdParams) -> Result<Self, LowRankError> {
        let (count, dim) = (frames.nrows(), frames.ncols());
        check(
            params.atoms >= 1,
            "atoms",
            params.atoms as f64,
            "must be at least 1",
        )?;
        check(
            count >= params.atoms,
            "atoms",
            params.atoms as f64,
            "must not exceed the number of training frames",
        )?;
        check(
            params.sparsity >= 1 && params.sparsity <= dim.min(params.atoms),
            "sparsity",
            params.sparsity as f64,
            "must be in 1..=min(dim, atoms)",
        )?;
        check(
            params.iterations >= 1,
            "iterations",
            params.iterations as f64,
            "must be at least 1",
        )?;
        for j in 0..dim {
            for i in 0..count {
                let value = frames[(i, j)];
                if !value.is_finite() {
                    return Err(LowRankError::NonFinite {
                        row: i,
                        col: j,
                        value,
                    });
                }
            }
        }
        let mut mean = vec![0.0; dim];
        if params.centre {
            for (j, m) in mean.iter_mut().enumerate() {
                *m = (0..count).map(|i| frames[(i, j)]).sum::<f64>() / count as f64;
            }
        }
        // Centred frames, frame after frame.
        let mut x = vec![0.0; count * dim];
        for i in 0..count {
            for j in 0..dim {
                x[i * dim + j] = frames[(i, j)] - mean[j];
            }
        }
        // Initial atoms: distinct seeded frames (a partial Fisher-Yates shuffle), falling back to unit vectors
        // where a chosen frame is zero.
        let mut order: Vec<usize> = (0..count).collect();
        let mut state = params.seed;
        let mut data = vec![0.0; params.atoms * dim];
        for k in 0..params.atoms {
            let pick = k + usize::try_from(splitmix(&mut state) % (count - k) as u64).unwrap_or(0);
            order.swap(k, pick);
            let frame = &x[order[k] * dim..(order[k] + 1) * dim];
            data[k * dim..(k + 1) * dim].copy_from_slice(frame);
            normalise_or_unit(&mut data[k * dim..(k + 1) * dim], k % dim);
        }
        let mut dict = Self {
            dim,
            atoms: params.atoms,
            mean,
            data,
        };
        let s = params.sparsity;
        let mut omp = OmpWorkspace::new(dim, params.atoms, s);
        // Sparse codes: per frame, s (atom, coefficient) pairs; unused slots hold usize::MAX.
        let mut support = vec![usize::MAX; count * s];
        let mut coef = vec![0.0; count * s];
        let mut residual = vec![0.0; dim];
        for _ in 0..params.iterations {
            for i in 0..count {
                let frame = &x[i * dim..(i + 1) * dim];
                omp.code_centred(&dict, frame, None, s);
                support[i * s..(i + 1) * s].fill(usize::MAX);
                for (slot, (&atom, &c)) in omp.selected().iter().zip(omp.coefficients()).enumerate() {
                    support[i * s + slot] = atom;
                    coef[i * s + slot] = c;
                }
            }
            for k in 0..params.atoms {
                dict.update_atom(k, &x, &support, &mut coef, s, &mut residual);
            }
        }
        Ok(dict)
    }

    /// The K-SVD update of atom `k` and its coefficients (`residual` is scratch of `dim` values).
    fn update_atom(
        &mut self,
        k: usize,
        x: &[f64],
        support: &[usize],
        coef: &mut [f64],
        s: usize,
        residual: &mut [f64],
    ) {
        let dim = self.dim;
        let count = x.len() / dim;
        // Frames using atom k and the slot holding it.
        let users: Vec<(usize, usize)> = (0..count)
            .filter_map(|i| {
                (0..s)
                    .find(|&slot| support[i * s + slot] == k)
                    .map(|slot| (i, slot))
            })
            .collect();
        // E_R, column per user: x_i - sum_{j != k} d_j c_ij.
        let mut e = vec![0.0; users.len() * dim];
        for (u, &(i, _)) in users.iter().enumerate() {
            let col = &mut e[u * dim..(u + 1) * dim];
            col.copy_from_slice(&x[i * dim..(i + 1) * dim]);
            for slot in 0..s {
                let atom = support[i * s + slot];
                if atom != k && atom != usize::MAX {
                    let c = coef[i * s + slot];
                    for (v, d) in col.iter_mut().zip(self.atom(atom)) {
                        *v -= c * d;
                    }
                }
            }
        }
        if users.is_empty() {
            // Replace an unused atom by the frame worst represented by the current codes.
            let mut worst = (0.0, 0);
            for i in 0..count {
                residual.copy_from_slice(&x[i * dim..(i + 1) * dim]);
                for slot in 0..s {
                    let atom = support[i * s + slot];
                    if atom != usize::MAX {
                        let c = coef[i * s + slot];
                        for (v, d) in residual.iter_mut().zip(self.atom(atom)) {
                            *v -= c * d;
                        }
                    }
                }
                let r2: f64 = residual.iter().map(|v| v * v).sum();
                if r2 > worst.0 {
                    worst = (r2, i);
                }
            }
            let atom = &mut self.data[k * dim..(k + 1) * dim];
            atom.copy_from_slice(&x[worst.1 * dim..(worst.1 + 1) * dim]);
            normalise_or_unit(atom, k % dim);
            return;
        }
        // Leading left singular vector of E_R by power iteration on E_R E_R^T, from the current atom.
        let mut d: Vec<f64> = self.atom(k).to_vec();
        let mut g = vec![0.0; users.len()];
        for _ in 0..30 {
            for (u, gu) in g.iter_mut().enumerate() {
                *gu = e[u * dim..(u + 1) * dim].iter().zip(&d).map(|(a, b)| a * b).sum();
            }
            let previous = d.clone();
            d.fill(0.0);
            for (u, &gu) in g.iter().enumerate() {
                for (dv, ev) in d.iter_mut().zip(&e[u * dim..(u + 1) * dim]) {
                    *dv += gu * ev;
                }
            }
            let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm == 0.0 {
                d.copy_from_slice(&previous);
                break;
            }
            for v in &mut d {
                *v /= norm;
            }
            let change: f64 = d.iter().zip(&previous).map(|(a, b)| (a - b) * (a - b)).sum();
            if change < 1e-24 {
                break;
            }
        }
        self.data[k * dim..(k + 1) * dim].copy_from_slice(&d);
        for (u, &(i, slot)) in users.iter().enumerate() {
            coef[i * s + slot] = e[u * dim..(u + 1) * dim].iter().zip(&d).map(|(a, b)| a * b).sum();
        }
    }
}

/// Normalises `v`, or makes it the unit vector `e_fallback` when it is zero.
fn normalise_or_unit(v: &mut [f64], fallback: usize) {
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm > 0.0 {
        for x in v.iter_mut() {
            *x /= norm;
        }
    } else {
        v.fill(0.0);
        v[fallback] = 1.0;
    }
}

/// Why [`Dictionary::from_json`] failed.
#[derive(Debug, thiserror::Error)]
pub enum DictionaryLoadError {
    /// The text is not the JSON of a dictionary.
    #[error("malformed dictionary JSON: {0}")]
    Json(#[source] serde_json::Error),
    /// The JSON parsed but its fields are inconsistent.
    #[error("inconsistent dictionary: {0}")]
    Invalid(#[source] LowRankError),
}

/// Workspace of orthogonal matching pursuit over a dictionary of `atoms` atoms of `dim` values, for up to
/// `max_sparsity` atoms per frame; [`OmpWorkspace::code`] does not allocate.
///
/// ```text
/// r_0 = x_O - mean_O,  S_0 = {}
/// repeat s times:  k = argmax_{k not in S} |<d_k,O, r>| / ||d_k,O||   (stop when it is 0)
///                  S = S + {k},  c_S = argmin ||x_O - mean_O - D_O,S c||_2,  r = x_O - mean_O - D_O,S c_S
/// x_hat = mean + D_S c_S   (every row, missing ones included)
/// ```
/// with `O` the observed rows (all rows without a mask). Pati, Rezaiifar & Krishnaprasad 1993, "Orthogonal
/// matching pursuit: recursive function approximation with applications to wavelet decomposition"; the least
/// squares by an updated Cholesky factor of `D_O,S^T D_O,S` (Rubinstein, Zibulevsky & Elad 2008, "Efficient
/// implementation of the K-SVD algorithm using batch orthogonal matching pursuit", section 2.2); coding on the
/// observed rows only and reconstructing all of them as in Xia et al. 2018, "Keyframe-based dictionary learning
/// for motion capture data completion".
#[derive(Debug, Clone)]
pub struct OmpWorkspace {
    dim: usize,
    atoms: usize,
    max_sparsity: usize,
    /// Centred observed values (0 on missing rows).
    target: Vec<f64>,
    residual: Vec<f64>,
    selected: Vec<usize>,
    /// Lower Cholesky factor of the selected atoms' Gram matrix (`max_sparsity^2`, row-major).
    chol: Vec<f64>,
    /// `D_O,S^T x_O`, then the coefficients.
    rhs: Vec<f64>,
    coefficients: Vec<f64>,
    scratch: Vec<f64>,
}

impl OmpWorkspace {
    /// Buffers for `dim`-value frames over `atoms` atoms, up to `max_sparsity` atoms per frame.
    ///
    /// # Panics
    /// If `max_sparsity` is 0.
    #[track_caller]
    pub fn new(dim: usize, atoms: usize, max_sparsity: usize) -> Self {
        assert!(max_sparsity >= 1, "OMP needs max_sparsity >= 1");
        let s = max_sparsity;
        Self {
            dim,
            atoms,
            max_sparsity: s,
            target: vec![0.0; dim],
            residual: vec![0.0; dim],
            selected: Vec::with_capacity(s),
            chol: vec![0.0; s * s],
            rhs: vec![0.0; s],
            coefficients: Vec::with_capacity(s),
            scratch: vec![0.0; s],
        }
    }

    /// Atoms chosen by the last coding, in the order chosen.
    pub fn selected(&self) -> &[usize] {
        &self.selected
    }

    /// Their coefficients.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// Codes `frame` with at most `sparsity` atoms, using only the rows where `observed` is `true` (all rows
    /// when `None`), and writes the reconstruction of every row into `out`; returns the atoms used. Values on
    /// unobserved rows of `frame` are ignored (they may be `NaN`).
    ///
    /// # Errors
    /// [`LowRankError::NonFinite`] (row 0, the column of the value) for a non-finite observed value,
    /// [`LowRankError::NoObservedEntries`] when no row is observed.
    ///
    /// # Panics
    /// If `frame`, `out` or `observed` do not hold `dim` values, the dictionary's shape differs from the
    /// workspace's, or `sparsity > max_sparsity`.
    #[track_caller]
    pub fn code(
        &mut self,
        dictionary: &Dictionary,
        frame: &[f64],
        observed: Option<&[bool]>,
        sparsity: usize,
        out: &mut [f64],
    ) -> Result<usize, LowRankError> {
        let dim = self.dim;
        assert!(
            dictionary.dim == dim && dictionary.atoms == self.atoms,
            "dictionary is {} x {}, workspace {dim} x {}",
            dictionary.dim,
            dictionary.atoms,
            self.atoms
        );
        assert!(
            frame.len() == dim && out.len() == dim,
            "frame and out need {dim} values"
        );
        assert!(
            sparsity <= self.max_sparsity,
            "sparsity {sparsity} above the workspace's {}",
            self.max_sparsity
        );
        if let Some(o) = observed {
            assert!(o.len() == dim, "observed needs {dim} values");
        }
        let is_observed = |j: usize| observed.is_none_or(|o| o[j]);
        let mut any = false;
        for (j, (&value, t)) in frame.iter().zip(self.target.iter_mut()).enumerate() {
            if is_observed(j) {
                if !value.is_finite() {
                    return Err(LowRankError::NonFinite {
                        row: 0,
                        col: j,
                        value,
                    });
                }
                any = true;
                *t = value - dictionary.mean[j];
            } else {
                *t = 0.0;
            }
        }
        if !any {
            return Err(LowRankError::NoObservedEntries);
        }
        let target = core::mem::take(&mut self.target);
        self.code_centred(dictionary, &target, observed, sparsity);
        self.target = target;
        out.copy_from_slice(&dictionary.mean);
        for (&k, &c) in self.selected.iter().zip(&self.coefficients) {
            for (o, d) in out.iter_mut().zip(dictionary.atom(k)) {
                *o += c * d;
            }
        }
        Ok(self.selected.len())
    }

    /// OMP of the centred `target` (0 on unobserved rows) into `selected` and `coefficients`.
    fn code_centred(
        &mut self,
        dict: &Dictionary,
        target: &[f64],
        observed: Option<&[bool]>,
        sparsity: usize,
    ) {
        let dim = self.dim;
        let s_max = self.max_sparsity;
        let is_observed = |j: usize| observed.is_none_or(|o| o[j]);
        self.selected.clear();
        self.coefficients.clear();
        self.residual.copy_from_slice(target);
        let target_norm2: f64 = target.iter().map(|v| v * v).sum();
        // Masked inner product of atoms a and b over the observed rows.
        let dot_atoms = |a: usize, b: usize| -> f64 {
            let (da, db) = (dict.atom(a), dict.atom(b));
            (0..dim).filter(|&j| is_observed(j)).map(|j| da[j] * db[j]).sum()
        };
        for step in 0..sparsity {
            let residual2: f64 = self.residual.iter().map(|v| v * v).sum();
            if residual2 <= 1e-28 * target_norm2 || residual2 == 0.0 {
                break;
            }
            let mut best = (0.0, usize::MAX);
            for k in 0..self.atoms {
                if self.selected.contains(&k) {
                    continue;
                }
                let atom = dict.atom(k);
                let (mut corr, mut norm2) = (0.0, 0.0);
                for (j, (&a, &r)) in atom.iter().zip(&self.residual).enumerate() {
                    if is_observed(j) {
                        corr += a * r;
                        norm2 += a * a;
                    }
                }
                if norm2 > 1e-24 {
                    let score = corr.abs() / norm2.sqrt();
                    if score > best.0 {
                        best = (score, k);
                    }
                }
            }
            let (score, k) = best;
            if k == usize::MAX || score <= 1e-14 * target_norm2.sqrt() {
                break;
            }
            // Cholesky update: w = L^{-1} D_S^T d_k, new diagonal sqrt(||d_k||^2 - ||w||^2).
            for i in 0..step {
                let mut v = dot_atoms(self.selected[i], k);
                for p in 0..i {
                    v -= self.chol[i * s_max + p] * self.scratch[p];
                }
                self.scratch[i] = v / self.chol[i * s_max + i];
            }
            let w2: f64 = self.scratch[..step].iter().map(|v| v * v).sum();
            let diag2 = dot_atoms(k, k) - w2;
            if diag2 <= 1e-12 * dot_atoms(k, k) {
                // The atom is (numerically) in the span of the chosen ones on the observed rows.
                break;
            }
            for p in 0..step {
                self.chol[step * s_max + p] = self.scratch[p];
            }
            self.chol[step * s_max + step] = diag2.sqrt();
            self.selected.push(k);
            let n = step + 1;
            // rhs = D_S^T target, then solve L L^T c = rhs.
            for (i, &atom) in self.selected.iter().enumerate() {
                let d = dict.atom(atom);
                self.rhs[i] = (0..dim)
                    .filter(|&j| is_observed(j))
                    .map(|j| d[j] * target[j])
                    .sum();
            }
            for i in 0..n {
                let mut v = self.rhs[i];
                for p in 0..i {
                    v -= self.chol[i * s_max + p] * self.scratch[p];
                }
                self.scratch[i] = v / self.chol[i * s_max + i];
            }
            for i in (0..n).rev() {
                let mut v = self.scratch[i];
                for p in i + 1..n {
                    v -= self.chol[p * s_max + i] * self.rhs[p];
                }
                self.rhs[i] = v / self.chol[i * s_max + i];
            }
            self.coefficients.clear();
            self.coefficients.extend_from_slice(&self.rhs[..n]);
            self.residual.copy_from_slice(target);
            for (&atom, &c) in self.selected.iter().zip(&self.coefficients) {
                let d = dict.atom(atom);
                for (j, (r, &dj)) in self.residual.iter_mut().zip(d).enumerate() {
                    if is_observed(j) {
                        *r -= c * dj;
                    }
                }
            }
        }
    }
}
