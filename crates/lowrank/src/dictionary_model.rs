//! A trained [`Dictionary`] as a frame model for a point layout: point names, optional translation atoms,
//! the coding sparsity, saved as one JSON file; and [`DictionaryFilter`], the per-frame masked OMP coder that
//! fills missing coordinates (Xia et al. 2018) without allocating.
//!
//! ```text
//! training   y_t = x_t - T c_t   (c_t: the centroid of frame t's points, with translation)
//!            D, mean = K-SVD(y)  (Aharon, Elad & Bruckstein 2006)
//!            with translation, D gets 3 more atoms t_x, t_y, t_z (1 / sqrt(points) on every point's x, y or z)
//! coding     x_hat = mean + D_S c_S,  (S, c_S) = masked OMP of x_O - mean_O, at most s (+ 3) atoms
//! ```
//! The coding is [`OmpWorkspace::code`]'s masked OMP (sparse codes over a dictionary of clean poses, fitted to
//! the observed coordinates only, as Xia et al. 2018 complete motion capture data). The translation atoms make a dictionary of shapes about the
//! centroid apply anywhere in the capture volume.

use serde::{Deserialize, Serialize};
use skelfilt_filters::Provenance;

use crate::error::check;
use crate::lowdim_kalman::{TaggedJsonError, from_tagged_json};
use crate::{Dictionary, DictionaryLoadError, KsvdParams, LowRankError, Mat, MatRef, OmpWorkspace};

/// The `format` tag of a saved [`DictionaryModel`].
pub const DICTIONARY_FORMAT: &str = "skelfilt.dictionary.v1";

/// Parameters of [`DictionaryModel::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DictionaryModelParams {
    /// K-SVD parameters (atoms, sparsity of the shape code, iterations, seed); frames are always centred.
    pub ksvd: KsvdParams,
    /// Train on frames about their centroid and add three translation atoms (default `true`).
    pub translation: bool,
}

impl Default for DictionaryModelParams {
    fn default() -> Self {
        Self {
            ksvd: KsvdParams {
                atoms: 64,
                sparsity: 4,
                iterations: 20,
                seed: 1,
                centre: true,
            },
            translation: true,
        }
    }
}

/// A dictionary for one point layout (see the module docs), saved and loaded as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DictionaryModel {
    /// [`DICTIONARY_FORMAT`].
    format: String,
    /// Point names in frame order (may be empty when not known).
    points: Vec<String>,
    /// Whether the last three atoms are the translation atoms.
    translation: bool,
    /// Atoms per frame in the coding (the shape sparsity, plus 3 with translation).
    sparsity: usize,
    /// The atoms and mean frame.
    dictionary: Dictionary,
}

/// Why [`DictionaryModel::from_json`] failed.
#[derive(Debug, thiserror::Error)]
pub enum DictionaryModelLoadError {
    /// The text is not the JSON of a dictionary model.
    #[error("malformed dictionary model JSON: {0}")]
    Json(#[source] serde_json::Error),
    /// The JSON is some other file (its `format` tag differs).
    #[error("not a dictionary model: format `{found}`, expected `{DICTIONARY_FORMAT}`")]
    Format {
        /// The tag found.
        found: String,
    },
    /// The dictionary inside is inconsistent.
    #[error("{0}")]
    Dictionary(#[source] DictionaryLoadError),
    /// The model's other fields are inconsistent.
    #[error("inconsistent dictionary model: {0}")]
    Invalid(#[source] LowRankError),
}

impl From<TaggedJsonError> for DictionaryModelLoadError {
    fn from(e: TaggedJsonError) -> Self {
        match e {
            TaggedJsonError::Json(e) => Self::Json(e),
            TaggedJsonError::Format(found) => Self::Format { found },
        }
    }
}

impl DictionaryModel {
    /// Trains on clean recordings (each `frames x dim`, one frame per row; frames with a non-finite value are
    /// left out).
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] for parameters out of range or recordings of different widths, and
    /// [`Dictionary::train_ksvd`]'s errors.
    pub fn fit(recordings: &[MatRef<'_, f64>], params: &DictionaryModelParams) -> Result<Self, LowRankError> {
        let dim = recordings.first().map_or(0, MatRef::ncols);
        check(
            dim >= 1,
            "recordings",
            dim as f64,
            "need at least one recording with a column",
        )?;
        check(
            recordings.iter().all(|r| r.ncols() == dim),
            "recordings",
            dim as f64,
            "must all have the same number of columns",
        )?;
        check(
            !params.translation || dim.is_multiple_of(3),
            "translation",
            dim as f64,
            "needs frames of 3 values per point",
        )?;
        let points = dim / 3;
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for m in recordings {
            for t in 0..m.nrows() {
                let row: Vec<f64> = (0..dim).map(|c| m[(t, c)]).collect();
                if !row.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let mut centroid = [0.0; 3];
                if params.translation {
                    for (i, v) in row.iter().enumerate() {
                        centroid[i % 3] += v / points as f64;
                    }
                }
                rows.push(row.iter().enumerate().map(|(i, v)| v - centroid[i % 3]).collect());
            }
        }
        let data = Mat::from_fn(rows.len(), dim, |i, c| rows[i][c]);
        let ksvd = KsvdParams {
            centre: true,
            ..params.ksvd
        };
        let trained = Dictionary::train_ksvd(data.as_ref(), &ksvd)?;
        let mut atoms: Vec<f64> = (0..trained.atoms())
            .flat_map(|k| trained.atom(k).to_vec())
            .collect();
        let mut sparsity = ksvd.sparsity;
        if params.translation {
            for axis in 0..3 {
                atoms.extend((0..dim).map(|c| if c % 3 == axis { 1.0 } else { 0.0 }));
            }
            sparsity += 3;
        }
        let dictionary = Dictionary::from_atoms(dim, &atoms, trained.mean())?;
        Ok(Self {
            format: DICTIONARY_FORMAT.to_owned(),
            points: Vec::new(),
            translation: params.translation,
            sparsity,
            dictionary,
        })
    }

    /// The same model with its point names (`dim / 3` of them).
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] if there are not `dim / 3` names.
    pub fn with_points(mut self, points: Vec<String>) -> Result<Self, LowRankError> {
        check(
            points.len() * 3 == self.dictionary.dim(),
            "points",
            points.len() as f64,
            "must name dim / 3 points",
        )?;
        self.points = points;
        Ok(self)
    }

    /// Point names (empty when not known).
    pub fn points(&self) -> &[String] {
        &self.points
    }

    /// Atoms per frame in the coding.
    pub const fn sparsity(&self) -> usize {
        self.sparsity
    }

    /// Whether the last three atoms are translation atoms.
    pub const fn translation(&self) -> bool {
        self.translation
    }

    /// The dictionary.
    pub const fn dictionary(&self) -> &Dictionary {
        &self.dictionary
    }

    /// The model as JSON.
    ///
    /// # Errors
    /// Never in practice; serde's error otherwise.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }

    /// A model from the JSON of [`DictionaryModel::to_json`], checked (the dictionary as
    /// [`Dictionary::from_json`] checks it).
    ///
    /// # Errors
    /// [`DictionaryModelLoadError`] naming what is wrong.
    pub fn from_json(json: &str) -> Result<Self, DictionaryModelLoadError> {
        let raw: Self = from_tagged_json(json, DICTIONARY_FORMAT)?;
        // The dictionary checked as its own loader checks it.
        let dictionary = raw
            .dictionary
            .checked()
            .map_err(|e| DictionaryModelLoadError::Dictionary(DictionaryLoadError::Invalid(e)))?;
        let dim = dictionary.dim();
        let invalid = DictionaryModelLoadError::Invalid;
        check(
            raw.sparsity >= 1 && raw.sparsity <= dictionary.atoms().min(dim),
            "sparsity",
            raw.sparsity as f64,
            "must be in 1..=min(atoms, dim)",
        )
        .map_err(invalid)?;
        check(
            raw.points.is_empty() || raw.points.len() * 3 == dim,
            "points",
            raw.points.len() as f64,
            "must name dim / 3 points (or none)",
        )
        .map_err(invalid)?;
        check(
            !raw.translation || (dim.is_multiple_of(3) && dictionary.atoms() > 3),
            "translation",
            dim as f64,
            "needs frames of 3 values per point and more than 3 atoms",
        )
        .map_err(invalid)?;
        Ok(Self { dictionary, ..raw })
    }
}

/// Per-frame masked OMP coding over a [`DictionaryModel`]: every buffer is allocated by
/// [`DictionaryFilter::new`], so [`DictionaryFilter::step`] does not allocate.
#[derive(Debug, Clone)]
pub struct DictionaryFilter {
    model: DictionaryModel,
    omp: OmpWorkspace,
    observed: Vec<bool>,
    estimate: Vec<f64>,
    keep_observed: bool,
    sparsity: usize,
}

impl DictionaryFilter {
    /// A coder over `model` with at most `sparsity` atoms per frame (`None`: the model's); `keep_observed`
    /// passes observed coordinates through unchanged.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when `sparsity` is 0 or above the model's atoms or values per frame.
    pub fn new(
        model: DictionaryModel,
        sparsity: Option<usize>,
        keep_observed: bool,
    ) -> Result<Self, LowRankError> {
        let dict = &model.dictionary;
        let s = sparsity.unwrap_or(model.sparsity);
        check(
            s >= 1 && s <= dict.atoms().min(dict.dim()),
            "sparsity",
            s as f64,
            "must be in 1..=min(atoms, dim)",
        )?;
        let dim = dict.dim();
        Ok(Self {
            omp: OmpWorkspace::new(dim, dict.atoms(), s),
            observed: vec![false; dim],
            estimate: vec![0.0; dim],
            keep_observed,
            sparsity: s,
            model,
        })
    }

    /// Values per frame.
    pub const fn dim(&self) -> usize {
        self.model.dictionary.dim()
    }

    /// Codes one frame (`NaN` = missing) and writes the estimate of every coordinate with its flag: `filtered`
    /// (observed, replaced by its reconstruction; `measured` with `keep_observed`), `filled` (missing), or
    /// `missing` (`NaN`: nothing observed, or a non-finite value). Does not allocate.
    ///
    /// # Panics
    /// If `frame`, `out` or `flags` does not hold `dim` values (a caller bug).
    #[track_caller]
    pub fn step(&mut self, frame: &[f64], out: &mut [f64], flags: &mut [Provenance]) {
        let dim = self.dim();
        assert!(
            frame.len() == dim && out.len() == dim && flags.len() == dim,
            "DictionaryFilter::step: frame, out and flags need {dim} values"
        );
        for (o, v) in self.observed.iter_mut().zip(frame) {
            *o = v.is_finite();
        }
        let coded = self.omp.code(
            &self.model.dictionary,
            frame,
            Some(&self.observed),
            self.sparsity,
            &mut self.estimate,
        );
        if coded.is_err() {
            out.fill(f64::NAN);
            flags.fill(Provenance::Missing);
            return;
        }
        for c in 0..dim {
            (out[c], flags[c]) = match (self.observed[c], self.keep_observed) {
                (true, true) => (frame[c], Provenance::Measured),
                (true, false) => (self.estimate[c], Provenance::Filtered),
                (false, _) => (self.estimate[c], Provenance::Filled),
            };
        }
    }
}
