//! PCA gap filling of marker trajectories, after Federolf (2013) and Gloersen & Federolf (2016)
//! (`PredictMissingMarkers`).

use faer::reborrow::ReborrowMut;
use faer::{Mat, MatMut, MatRef, Par};

use crate::method::{self, Solution, Stopping, WindowMethod};
use crate::svd::{SvdAlgorithm, SvdScratch};
use crate::tsvd::RankRule;
use crate::{LowRankError, Mask};

/// Parameters of [`pca_fill`] and [`PcaFillWorkspace`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcaFillParams {
    /// How many principal components reconstruct the gaps (default: those above the Gavish-Donoho threshold
    /// of the complete frames).
    pub rank: RankRule,
    /// `false` (default): every column centred by its observed mean and divided by one common scale (the root
    /// mean square of the column standard deviations), so the components are those of the covariance matrix.
    /// `true`: each column divided by its own standard deviation (correlation-matrix components), which weights
    /// a nearly still coordinate as much as a moving one.
    pub standardise: bool,
    /// `None`: the components of the complete frames only (Federolf 2013). `Some(stopping)`: then iterate,
    /// refitting the components on all frames with the current fills and filling again, until the largest change
    /// of a filled entry (in units of the scale `s` below) is below `stopping.tolerance`.
    pub refine: Option<Stopping>,
    /// How the SVD is computed: [`SvdAlgorithm::Gram`] by default (only the kept components are computed).
    pub svd: SvdAlgorithm,
    /// Parallelism of the SVD.
    pub par: Par,
}

impl Default for PcaFillParams {
    fn default() -> Self {
        Self {
            rank: RankRule::GavishDonoho,
            standardise: false,
            refine: None,
            svd: SvdAlgorithm::Gram,
            par: Par::Seq,
        }
    }
}

impl PcaFillParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), LowRankError> {
        self.rank.validate()?;
        match self.refine {
            Some(stopping) => stopping.validate(),
            None => Ok(()),
        }
    }
}

/// Workspace of PCA gap filling for `rows x cols` matrices; allocation-free after [`PcaFillWorkspace::new`].
///
/// Columns are centred by their means over the complete frames and divided by a scale `s` (one common scale, or
/// each column's standard deviation with [`PcaFillParams::standardise`]); the principal
/// components are the leading right singular vectors `V_r` of the normalised complete frames (rows without
/// missing entries); each incomplete frame is then reconstructed from the components fitted to its observed
/// coordinates (Federolf 2013, "A novel approach to solve the missing marker problem in marker-based motion
/// analysis that exploits the segment coordination patterns in multi-limb motion data", PLOS ONE 8(10) e78689;
/// Gloersen & Federolf 2016, "Predicting missing marker trajectories in human motion data using marker
/// intercorrelations", PLOS ONE 11(3) e0152616):
///
/// ```text
/// mean, std_j: over the complete frames (rows without missing entries)
/// Z = (X - mean) / s;   V_r = leading right singular vectors of Z[complete frames]
/// per incomplete frame z:  c = argmin_c ||z_obs - V_r[obs] c||_2,   z_mis = V_r[mis] c
/// X_mis = mean + s * z_mis
/// s_j = std_j (standardise)   or   s_j = sqrt(mean_k std_k^2) for every j (default)
/// ```
/// The fill is the fixed point of the reconstruction iteration `z_mis <- (V_r V_r^T z)_mis`, solved directly
/// (normal equations, Cholesky) instead of by its slowly converging sweeps. With [`PcaFillParams::refine`] the
/// components are then refitted on all frames and the frames refilled until the fills converge. Observed entries
/// are returned unchanged.
#[derive(Debug)]
pub struct PcaFillWorkspace {
    params: PcaFillParams,
    svd: SvdScratch,
    complete: Mat<f64>,
    z: Mat<f64>,
    gram: Mat<f64>,
    rhs: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
}

impl PcaFillWorkspace {
    /// Buffers for `rows x cols` matrices.
    ///
    /// # Errors
    /// [`LowRankError::InvalidParameter`] when `params` are out of range.
    pub fn new(rows: usize, cols: usize, params: &PcaFillParams) -> Result<Self, LowRankError> {
        params.validate()?;
        let k = rows.min(cols);
        Ok(Self {
            params: *params,
            svd: SvdScratch::with_algorithm(rows, cols, params.par, params.svd),
            complete: Mat::zeros(rows, cols),
            z: Mat::zeros(rows, cols),
            gram: Mat::zeros(k, k),
            rhs: vec![0.0; k],
            mean: vec![0.0; cols],
            std: vec![1.0; cols],
        })
    }

    /// Fills the gaps of `data` (missing where `mask` is `false`) into `out`, cold-started.
    ///
    /// # Errors
    /// See [`WindowMethod::solve`]; also [`LowRankError::TooFewCompleteFrames`] with fewer than 2 complete frames.
    ///
    /// # Panics
    /// On a shape mismatch.
    #[track_caller]
    pub fn fill_into(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        out: MatMut<'_, f64>,
    ) -> Result<Solution, LowRankError> {
        self.solve(data, mask, out, false)
    }

    /// Column means over the complete frames (the frames the components are computed from, so that the
    /// components and their centre describe the same data) and the scales: the columns' sample standard
    /// deviations over those frames (a constant column gets 1) with `standardise`, else one common scale for
    /// every column (1 when all are constant).
    ///
    /// # Errors
    /// [`LowRankError::ColumnNeverObserved`] for a column without an observed entry;
    /// [`LowRankError::TooFewCompleteFrames`] with fewer than 2 complete frames.
    fn normalise(&mut self, data: MatRef<'_, f64>, mask: &Mask) -> Result<(), LowRankError> {
        let rows = data.nrows();
        if let Some(col) = (0..data.ncols()).find(|&j| (0..rows).all(|i| !mask.get(i, j))) {
            return Err(LowRankError::ColumnNeverObserved { col });
        }
        let n = (0..rows).filter(|&i| mask.row_complete(i)).count();
        if n < 2 {
            return Err(LowRankError::TooFewCompleteFrames {
                complete: n,
                needed: 2,
            });
        }
        // Row-major passes over the complete frames: each row's completeness is checked once per pass.
        self.mean.fill(0.0);
        for i in (0..rows).filter(|&i| mask.row_complete(i)) {
            for (j, m) in self.mean.iter_mut().enumerate() {
                *m += data[(i, j)];
            }
        }
        for m in &mut self.mean {
            *m /= n as f64;
        }
        self.std.fill(0.0);
        for i in (0..rows).filter(|&i| mask.row_complete(i)) {
            for (j, (s, m)) in self.std.iter_mut().zip(&self.mean).enumerate() {
                *s += (data[(i, j)] - m) * (data[(i, j)] - m);
            }
        }
        for s in &mut self.std {
            *s = (*s / (n - 1) as f64).sqrt();
        }
        if self.params.standardise {
            for s in &mut self.std {
                if *s <= 0.0 {
                    *s = 1.0;
                }
            }
        } else {
            let common = (self.std.iter().map(|s| s * s).sum::<f64>() / self.std.len().max(1) as f64).sqrt();
            self.std.fill(if common > 0.0 { common } else { 1.0 });
        }
        Ok(())
    }
}

/// Refills the missing entries of every incomplete row of `z` by the least-squares fit of its observed entries by
/// the columns of `v` (`cols x r`); returns the largest change of a filled entry.
fn fill_rows(
    v: MatRef<'_, f64>,
    mask: &Mask,
    z: MatMut<'_, f64>,
    gram: MatMut<'_, f64>,
    rhs: &mut [f64],
) -> f64 {
    let mut z = z;
    let mut gram = gram;
    let (rows, cols) = (z.nrows(), z.ncols());
    let r = v.ncols();
    let mut change = 0.0_f64;
    for i in 0..rows {
        if mask.row_complete(i) {
            continue;
        }
        if r == 0 {
            for j in 0..cols {
                if !mask.get(i, j) {
                    change = change.max(z[(i, j)].abs());
                    z[(i, j)] = 0.0;
                }
            }
            continue;
        }
        // Normal equations (V_obs^T V_obs) c = V_obs^T z_obs.
        let mut trace = 0.0;
        for a in 0..r {
            let mut b_sum = 0.0;
            for j in 0..cols {
                if mask.get(i, j) {
                    b_sum += v[(j, a)] * z[(i, j)];
                }
            }
            rhs[a] = b_sum;
            for b in 0..=a {
                let mut g = 0.0;
                for j in 0..cols {
                    if mask.get(i, j) {
                        g += v[(j, a)] * v[(j, b)];
                    }
                }
                gram[(a, b)] = g;
            }
            trace += gram[(a, a)];
        }
        // A tiny ridge keeps frames with fewer observed coordinates than components solvable (minimum-norm-like).
        let ridge = 1e-12 * trace.max(f64::MIN_POSITIVE);
        let solved = method::cholesky_solve(gram.rb_mut().submatrix_mut(0, 0, r, r), &mut rhs[..r], ridge);
        debug_assert!(solved, "a positive ridge never fails");
        for j in 0..cols {
            if !mask.get(i, j) {
                let mut value = 0.0;
                for (a, c) in rhs[..r].iter().enumerate() {
                    value += v[(j, a)] * c;
                }
                change = change.max((value - z[(i, j)]).abs());
                z[(i, j)] = value;
            }
        }
    }
    change
}

impl WindowMethod for PcaFillWorkspace {
    type Params = PcaFillParams;

    fn with_shape(rows: usize, cols: usize, params: &PcaFillParams) -> Result<Self, LowRankError> {
        Self::new(rows, cols, params)
    }

    #[track_caller]
    fn solve(
        &mut self,
        data: MatRef<'_, f64>,
        mask: &Mask,
        estimate: MatMut<'_, f64>,
        warm: bool,
    ) -> Result<Solution, LowRankError> {
        let mut out = estimate;
        let (rows, cols) = (data.nrows(), data.ncols());
        assert!(
            out.nrows() == rows && out.ncols() == cols,
            "estimate shape mismatch"
        );
        mask.validate(data)?;
        self.normalise(data, mask)?;
        let mut n_complete = 0;
        for i in 0..rows {
            let complete = mask.row_complete(i);
            for j in 0..cols {
                let z = if mask.get(i, j) {
                    (data[(i, j)] - self.mean[j]) / self.std[j]
                } else if warm && out[(i, j)].is_finite() {
                    (out[(i, j)] - self.mean[j]) / self.std[j]
                } else {
                    0.0
                };
                self.z[(i, j)] = z;
                if complete {
                    self.complete[(n_complete, j)] = z;
                }
            }
            if complete {
                n_complete += 1;
            }
        }
        // `normalise` has checked that at least 2 frames are complete.
        // Zero rows below the complete frames change neither V nor the non-zero singular values, so one
        // fixed-shape SVD serves every count of complete frames.
        self.complete
            .as_mut()
            .subrows_mut(n_complete, rows - n_complete)
            .fill(0.0);
        self.svd.compute(self.complete.as_ref())?;
        let k = n_complete.min(cols);
        let mut rank = self.params.rank.select(&self.svd.values()[..k], n_complete, cols);
        fill_rows(
            self.svd.leading_v(rank)?,
            mask,
            self.z.as_mut(),
            self.gram.as_mut(),
            &mut self.rhs,
        );
        let mut iterations = 1;
        let mut residual = 0.0;
        if let Some(stopping) = self.params.refine {
            let mut converged = false;
            for iteration in 1..=stopping.max_iterations {
                self.svd.compute(self.z.as_ref())?;
                rank = self.params.rank.select(self.svd.values(), rows, cols);
                residual = fill_rows(
                    self.svd.leading_v(rank)?,
                    mask,
                    self.z.as_mut(),
                    self.gram.as_mut(),
                    &mut self.rhs,
                );
                iterations = iteration + 1;
                if residual < stopping.tolerance {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(LowRankError::NotConverged {
                    iterations: stopping.max_iterations,
                    residual,
                });
            }
        }
        for j in 0..cols {
            for i in 0..rows {
                out[(i, j)] = if mask.get(i, j) {
                    data[(i, j)]
                } else {
                    self.z[(i, j)].mul_add(self.std[j], self.mean[j])
                };
            }
        }
        Ok(Solution {
            iterations,
            residual,
            rank,
        })
    }

    fn keeps_observed(&self) -> bool {
        true
    }
}

/// PCA gap filling of `data` (missing where `mask` is `false`); allocates its workspace and output.
///
/// # Errors
/// See [`PcaFillWorkspace::fill_into`].
///
/// # Panics
/// On a shape mismatch between `data` and `mask`.
#[track_caller]
pub fn pca_fill(
    data: MatRef<'_, f64>,
    mask: &Mask,
    params: &PcaFillParams,
) -> Result<(Mat<f64>, Solution), LowRankError> {
    let mut ws = PcaFillWorkspace::new(data.nrows(), data.ncols(), params)?;
    let mut out = Mat::zeros(data.nrows(), data.ncols());
    let solution = ws.fill_into(data, mask, out.as_mut())?;
    Ok((out, solution))
}
