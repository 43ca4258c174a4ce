//! Thin SVD on preallocated storage (faer's scratch-based `linalg::svd::svd`, or the eigendecomposition of the
//! smaller Gram matrix) and low-rank reconstruction.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::matmul;
use faer::linalg::svd::{self, ComputeSvdVectors};
use faer::{Accum, Mat, MatMut, MatRef, Par, Spec};

use crate::LowRankError;
use crate::eigen::SymmetricEigen;

/// How the thin SVD inside the shrinkage methods is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SvdAlgorithm {
    /// faer's bidiagonalisation SVD (`faer::linalg::svd::svd`): backward stable, every singular value accurate
    /// to `eps * s_max`.
    Faer,
    /// Eigendecomposition of the smaller Gram matrix (`A A^T` or `A^T A`, by Householder tridiagonalisation and implicit QL on preallocated storage), then the
    /// other factor by one product:
    ///
    /// ```text
    /// A A^T = U diag(s^2) U^T,   V = A^T U diag(1/s)        (Golub & Van Loan, Matrix Computations, 8.6)
    /// ```
    /// Faster for windows of 20 to 240 frames by 51 columns (figures in `docs/lowrank.md`), but a singular value
    /// `s_i` is only accurate to about `eps * s_max^2 / s_i`, and values below `sqrt(eps) s_max` (about
    /// `1.5e-8 s_max`) are not resolved: fine when every kept value is far above `1e-6 s_max`, as with the
    /// data-scale thresholds and rank rules used on motion (noise of a tenth of a millimetre on a metre-scale
    /// skeleton is `1e-4 s_max`). Use [`SvdAlgorithm::Faer`] to see an exact rank in noise-free data.
    #[default]
    Gram,
    /// Only the triplets above the shrinkage threshold, by block subspace iteration on the Gram matrix warm-started
    /// from the previous call's vectors (successive windows and iterations differ little, so one to three
    /// `O(r^2 k)` steps usually suffice instead of a full eigendecomposition), with a certificate that no
    /// singular value left out exceeds the threshold; where it cannot certify, the [`SvdAlgorithm::Gram`]
    /// decomposition is used. Results agree with [`SvdAlgorithm::Gram`] to about `1e-9` relative (the kept
    /// Ritz pairs converge to `||B Q - Q Theta||_F <= 1e-11 ||A||_2^2`). Used by the singular value shrinkage of
    /// SVT, SoftImpute and RPCA; the truncations of truncated SVD and PCA use the Gram path. Measured per
    /// streaming push (20 x 51 window, `benches/benches/lowrank.rs`): SoftImpute about 2x faster than
    /// [`SvdAlgorithm::Gram`] (4x at 60 frames); SVT's iterate `Y` and RPCA's threshold `1 / mu_k` leave a spectrum
    /// tail the certificate rejects, so for those two it is slower than the Gram path: use it for SoftImpute.
    Subspace,
}

/// Thin SVD `A = U diag(s) V^T` of a fixed-shape matrix, with every buffer allocated at construction.
pub(crate) struct SvdScratch {
    rows: usize,
    cols: usize,
    u: Mat<f64>,
    s: Diag<f64>,
    v: Mat<f64>,
    /// `U diag(w)`, the left factor of a reconstruction.
    scaled_u: Mat<f64>,
    /// Singular values as a plain slice (non-increasing).
    values: Vec<f64>,
    mem: MemBuffer,
    par: Par,
    /// Gram-path buffers (`None` for [`SvdAlgorithm::Faer`]).
    gram: Option<GramBuffers>,
    /// Partial-path buffers (`Some` for [`SvdAlgorithm::Subspace`] only).
    partial: Option<PartialBuffers>,
}

/// Buffers of the Gram-matrix path.
struct GramBuffers {
    gram: Mat<f64>,
    eigen: SymmetricEigen,
    /// The decomposed matrix, for the vectors computed on demand.
    input: Mat<f64>,
    /// Leading triplets whose vectors are written.
    ready: usize,
}

impl core::fmt::Debug for SvdScratch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SvdScratch")
            .field("rows", &self.rows)
            .field("cols", &self.cols)
            .field("values", &self.values)
            .field("scratch_bytes", &self.mem.len())
            .finish_non_exhaustive()
    }
}

impl SvdScratch {
    /// Buffers for the thin SVD of `rows x cols` matrices by `algorithm`.
    pub(crate) fn with_algorithm(rows: usize, cols: usize, par: Par, algorithm: SvdAlgorithm) -> Self {
        let mut scratch = Self::new(rows, cols, par);
        if algorithm != SvdAlgorithm::Faer {
            let k = rows.min(cols);
            scratch.gram = Some(GramBuffers {
                gram: Mat::zeros(k, k),
                eigen: SymmetricEigen::new(k),
                input: Mat::zeros(rows, cols),
                ready: 0,
            });
        }
        if algorithm == SvdAlgorithm::Subspace {
            scratch.partial = Some(PartialBuffers::new(rows.min(cols)));
        }
        scratch
    }

    /// Buffers for the thin SVD of `rows x cols` matrices by faer's SVD.
    pub(crate) fn new(rows: usize, cols: usize, par: Par) -> Self {
        let k = rows.min(cols);
        let req = svd::svd_scratch::<f64>(
            rows,
            cols,
            ComputeSvdVectors::Thin,
            ComputeSvdVectors::Thin,
            par,
            Spec::default(),
        );
        Self {
            rows,
            cols,
            u: Mat::zeros(rows, k),
            s: Diag::zeros(k),
            v: Mat::zeros(cols, k),
            scaled_u: Mat::zeros(rows, k),
            values: vec![0.0; k],
            mem: MemBuffer::new(req),
            par,
            gram: None,
            partial: None,
        }
    }

    /// Decomposes `a` (which must be `rows x cols` and finite).
    #[track_caller]
    pub(crate) fn compute(&mut self, a: MatRef<'_, f64>) -> Result<(), LowRankError> {
        assert!(
            a.nrows() == self.rows && a.ncols() == self.cols,
            "SVD workspace shape mismatch"
        );
        if self.gram.is_some() {
            return self.compute_gram(a);
        }
        let stack = MemStack::new(&mut self.mem);
        svd::svd(
            a,
            self.s.as_mut(),
            Some(self.u.as_mut()),
            Some(self.v.as_mut()),
            self.par,
            stack,
            Spec::default(),
        )
        .map_err(|_| LowRankError::SvdNotConverged)?;
        let s = self.s.column_vector();
        for (i, value) in self.values.iter_mut().enumerate() {
            *value = s[i];
        }
        Ok(())
    }

    /// The Gram-matrix path of [`SvdAlgorithm::Gram`].
    fn compute_gram(&mut self, a: MatRef<'_, f64>) -> Result<(), LowRankError> {
        self.form_gram(a);
        self.decompose_gram(a)
    }

    /// Writes the smaller Gram matrix of `a` (`A A^T` when wide, `A^T A` when tall).
    fn form_gram(&mut self, a: MatRef<'_, f64>) {
        let par = self.par;
        let wide = self.rows <= self.cols;
        if let Some(g) = self.gram.as_mut() {
            if wide {
                matmul(g.gram.as_mut(), Accum::Replace, a, a.transpose(), 1.0, par);
            } else {
                matmul(g.gram.as_mut(), Accum::Replace, a.transpose(), a, 1.0, par);
            }
        }
    }

    /// The singular values of `a` from its Gram matrix formed by [`SvdScratch::form_gram`]; the vectors follow on
    /// demand ([`SvdScratch::ensure_vectors`]), for the leading triplets only.
    fn decompose_gram(&mut self, a: MatRef<'_, f64>) -> Result<(), LowRankError> {
        let Some(g) = self.gram.as_mut() else {
            return Ok(());
        };
        g.eigen.decompose_values(g.gram.as_ref())?;
        g.input.copy_from(a);
        g.ready = 0;
        let k = self.values.len();
        let lambda = g.eigen.values();
        // Eigenvalues come non-decreasing: triplet i is eigenpair k - 1 - i.
        for i in 0..k {
            self.values[i] = lambda[k - 1 - i].max(0.0).sqrt();
        }
        Ok(())
    }

    /// Writes the singular vectors of the leading `count` triplets of the last Gram-path decomposition (a no-op
    /// for faer's SVD, which computes them all, and for triplets already written).
    ///
    /// # Errors
    /// [`LowRankError::SvdNotConverged`] when the eigenvectors cannot be computed.
    fn ensure_vectors(&mut self, count: usize) -> Result<(), LowRankError> {
        let Some(g) = self.gram.as_mut() else {
            return Ok(());
        };
        let k = self.values.len();
        let count = count.min(k);
        if g.ready >= count {
            return Ok(());
        }
        // The eigenvalues stay as decompose_gram read them: the vectors' QL pass repeats the same rotations.
        g.eigen.leading_vectors(count)?;
        let par = self.par;
        let wide = self.rows <= self.cols;
        let s_max = self.values.first().copied().unwrap_or(0.0);
        let (small, large) = if wide {
            (&mut self.u, &mut self.v)
        } else {
            (&mut self.v, &mut self.u)
        };
        for i in 0..count {
            let e = k - 1 - i;
            for r in 0..small.nrows() {
                small[(r, i)] = g.eigen.vector(r, e);
            }
        }
        other_factor(
            large,
            small,
            g.input.as_ref(),
            wide,
            &self.values[..count],
            s_max,
            par,
        );
        g.ready = count;
        Ok(())
    }

    /// Singular values of the last decomposition, non-increasing.
    pub(crate) fn values(&self) -> &[f64] {
        &self.values
    }

    /// Writes `out = sum_i w_i u_i v_i^T` with `w_i = weight(i, s_i)` over the leading `rank` triplets and returns
    /// `rank`; the weights of triplets past `rank` are taken as zero.
    pub(crate) fn reconstruct(
        &mut self,
        rank: usize,
        weight: impl Fn(usize, f64) -> f64,
        out: MatMut<'_, f64>,
    ) -> Result<usize, LowRankError> {
        let mut out = out;
        if rank == 0 {
            out.fill(0.0);
            return Ok(0);
        }
        self.ensure_vectors(rank)?;
        for c in 0..rank {
            let w = weight(c, self.values[c]);
            for r in 0..self.rows {
                self.scaled_u[(r, c)] = self.u[(r, c)] * w;
            }
        }
        matmul(
            out,
            Accum::Replace,
            self.scaled_u.as_ref().subcols(0, rank),
            self.v.as_ref().subcols(0, rank).transpose(),
            1.0,
            self.par,
        );
        Ok(rank)
    }

    /// Soft-thresholds the singular values by `tau` (the proximal operator of `tau ||.||_*`) into `out` and returns
    /// the rank of the result.
    ///
    /// ```text
    /// D_tau(A) = U diag(max(s_i - tau, 0)) V^T      (Cai, Candes & Shen 2010, eq. 2.2)
    /// ```
    pub(crate) fn soft_threshold(&mut self, tau: f64, out: MatMut<'_, f64>) -> Result<usize, LowRankError> {
        let rank = self.values.iter().take_while(|&&s| s > tau).count();
        self.reconstruct(rank, |_, s| s - tau, out)
    }

    /// Soft-thresholds the singular values of `a` by `tau` into `out` (as [`SvdScratch::compute`] followed by
    /// [`SvdScratch::soft_threshold`]) and returns the rank. With [`SvdAlgorithm::Subspace`] only the triplets
    /// above `tau` are computed, by block subspace iteration on the Gram matrix warm-started from the previous
    /// call's Ritz vectors, and accepted only under the certificate below; otherwise (or after [`MAX_STEPS`]
    /// steps) the full decomposition is used. After a partial solve [`SvdScratch::values`] holds the kept values
    /// and zeros past them.
    ///
    /// ```text
    /// B = A A^T (or A^T A), Q orthonormal r x k, Theta = Q^T B Q = diag(theta) after Rayleigh-Ritz,
    /// E = B Q_kept - Q_kept Theta_kept,  C = (I - Q_kept Q_kept^T) B (I - Q_kept Q_kept^T)
    /// lambda_max(C) <= ||C^4||_F^(1/4)                           (Schatten norms bound the spectral norm)
    /// Q_kept: the leading Ritz pairs whose residual has converged, every pair above tau^2 among them;
    /// accept when ||E||_F <= 1e-11 lambda_1 and ||C^4||_F^(1/4) + ||E||_F < tau^2:
    /// by Weyl's inequality every eigenvalue of B outside the kept cluster is below tau^2,
    /// so D_tau(A) = sum_kept (s_i - tau) u_i v_i^T exactly, with s_i^2 = theta_i accurate to ||E||_F.
    /// ```
    /// (Block subspace iteration with Rayleigh-Ritz: Saad, Numerical Methods for Large Eigenvalue Problems,
    /// 2nd ed., section 5.2; Weyl's inequality: Golub & Van Loan, Matrix Computations, 8.1.)
    ///
    /// # Errors
    /// [`LowRankError::SvdNotConverged`] when the full decomposition fails.
    #[track_caller]
    pub(crate) fn shrink(
        &mut self,
        a: MatRef<'_, f64>,
        tau: f64,
        out: MatMut<'_, f64>,
    ) -> Result<usize, LowRankError> {
        assert!(
            a.nrows() == self.rows && a.ncols() == self.cols,
            "SVD workspace shape mismatch"
        );
        if self.partial.is_none() {
            self.compute(a)?;
            return self.soft_threshold(tau, out);
        }
        self.form_gram(a);
        let attempt = self.partial.as_mut().is_some_and(|p| {
            if p.skip > 0 {
                p.skip -= 1;
                false
            } else {
                true
            }
        });
        if attempt {
            if let Some(rank) = self.partial_shrink(a, tau) {
                if let Some(p) = self.partial.as_mut() {
                    p.backoff = 1;
                }
                // The kept triplets are written; the older decomposition's vectors must not replace them.
                if let Some(g) = self.gram.as_mut() {
                    g.ready = usize::MAX;
                }
                return self.reconstruct(rank, |_, s| s - tau, out);
            }
            if let Some(p) = self.partial.as_mut() {
                p.skip = p.backoff;
                p.backoff = (p.backoff * 2).min(32);
            }
        }
        self.decompose_gram(a)?;
        let rank = self.values.iter().take_while(|&&s| s > tau).count();
        let block = self.values.len().min(rank.max(1) + MARGIN);
        self.ensure_vectors(block)?;
        // Warm-start the next call from the exact leading vectors.
        let wide = self.rows <= self.cols;
        let small = if wide { &self.u } else { &self.v };
        if let Some(p) = self.partial.as_mut() {
            let r = p.q.nrows();
            p.k = r.min(rank.max(1) + MARGIN);
            for j in 0..p.k {
                for i in 0..r {
                    p.q[(i, j)] = small[(i, j)];
                }
            }
            p.warm = true;
            p.fallbacks += 1;
        }
        self.reconstruct(rank, |_, s| s - tau, out)
    }

    /// `(partial solves, full fallbacks)` of [`SvdAlgorithm::Subspace`] so far.
    #[cfg_attr(not(test), expect(dead_code, reason = "read by the unit tests only"))]
    pub(crate) fn partial_counts(&self) -> (u64, u64) {
        self.partial.as_ref().map_or((0, 0), |p| (p.partial, p.fallbacks))
    }

    /// The partial path on the Gram matrix already formed from `a`; `None` when it cannot certify its answer.
    #[expect(
        clippy::too_many_lines,
        reason = "one subspace iteration with its certificate, clearer in one place"
    )]
    fn partial_shrink(&mut self, a: MatRef<'_, f64>, tau: f64) -> Option<usize> {
        let g = self.gram.as_ref()?;
        let p = self.partial.as_mut()?;
        let b = g.gram.as_ref();
        let r = b.nrows();
        let par = self.par;
        let tau2 = tau * tau;
        let mut b_norm2 = 0.0;
        let mut trace = 0.0;
        for j in 0..r {
            trace += b[(j, j)];
            for i in 0..r {
                b_norm2 += b[(i, j)] * b[(i, j)];
            }
        }
        if trace <= 0.0 {
            return None;
        }
        if !p.warm {
            // Start from columns of B: one power step applied to unit vectors.
            for j in 0..p.k {
                for i in 0..r {
                    p.q[(i, j)] = b[(i, j)];
                }
            }
            orthonormalise(&mut p.q, 0, p.k);
            p.warm = true;
        }
        let mut kept_final = None;
        for _ in 0..MAX_STEPS {
            let k = p.k;
            matmul(
                p.w.as_mut().subcols_mut(0, k),
                Accum::Replace,
                b,
                p.q.as_ref().subcols(0, k),
                1.0,
                par,
            );
            matmul(
                p.h.as_mut().submatrix_mut(0, 0, k, k),
                Accum::Replace,
                p.q.as_ref().subcols(0, k).transpose(),
                p.w.as_ref().subcols(0, k),
                1.0,
                par,
            );
            jacobi_eigen(&mut p.h, &mut p.rot, &mut p.theta, k);
            // Rotate Q and W = B Q onto the Ritz vectors.
            matmul(
                p.tmp.as_mut().subcols_mut(0, k),
                Accum::Replace,
                p.q.as_ref().subcols(0, k),
                p.rot.as_ref().submatrix(0, 0, k, k),
                1.0,
                par,
            );
            p.q.as_mut()
                .subcols_mut(0, k)
                .copy_from(p.tmp.as_ref().subcols(0, k));
            matmul(
                p.tmp.as_mut().subcols_mut(0, k),
                Accum::Replace,
                p.w.as_ref().subcols(0, k),
                p.rot.as_ref().submatrix(0, 0, k, k),
                1.0,
                par,
            );
            p.w.as_mut()
                .subcols_mut(0, k)
                .copy_from(p.tmp.as_ref().subcols(0, k));
            let kept = p.theta[..k].iter().take_while(|&&t| t > tau2).count();
            let lambda1 = p.theta[0].max(0.0);
            // The converged prefix: Ritz pairs 0..m with small residual columns.
            let (mut m, mut residual2) = (0, 0.0);
            for j in 0..k {
                let t = p.theta[j];
                let mut e2 = 0.0;
                for i in 0..r {
                    let e = p.w[(i, j)] - t * p.q[(i, j)];
                    e2 += e * e;
                }
                if (residual2 + e2).sqrt() > RITZ_TOLERANCE * lambda1 {
                    break;
                }
                m += 1;
                residual2 += e2;
            }
            if kept == k {
                // The smallest Ritz value is above tau^2: the block is too small.
                if !p.grow_block(b) {
                    return None;
                }
                continue;
            }
            if m >= kept && m > 0 {
                let residual = residual2.sqrt();
                // C = (I - Q Q^T) B (I - Q Q^T) = B - W Q^T - Q W^T + Q Theta Q^T over the converged prefix, and
                // lambda_max(C) <= ||C^4||_F^(1/4) (a Schatten-8 bound, tight when C has few large eigenvalues).
                let (qm, wm) = (p.q.as_ref().subcols(0, m), p.w.as_ref().subcols(0, m));
                p.complement.copy_from(b);
                matmul(p.complement.as_mut(), Accum::Add, wm, qm.transpose(), -1.0, par);
                matmul(p.complement.as_mut(), Accum::Add, qm, wm.transpose(), -1.0, par);
                for j in 0..m {
                    for i in 0..r {
                        p.tmp[(i, j)] = p.q[(i, j)] * p.theta[j];
                    }
                }
                matmul(
                    p.complement.as_mut(),
                    Accum::Add,
                    p.tmp.as_ref().subcols(0, m),
                    qm.transpose(),
                    1.0,
                    par,
                );
                matmul(
                    p.square.as_mut(),
                    Accum::Replace,
                    p.complement.as_ref(),
                    p.complement.as_ref(),
                    1.0,
                    par,
                );
                matmul(
                    p.complement.as_mut(),
                    Accum::Replace,
                    p.square.as_ref(),
                    p.square.as_ref(),
                    1.0,
                    par,
                );
                let bound = p.complement.norm_l2().sqrt().sqrt();
                // The relative margin covers rounding in forming C (eps ||B|| per entry).
                if bound + residual + 1e-12 * b_norm2.sqrt() * (r as f64) < tau2 {
                    kept_final = Some(kept);
                    break;
                }
                if m == k {
                    // Every Ritz pair has converged, yet the rest of the spectrum may still exceed tau^2.
                    if !p.grow_block(b) {
                        return None;
                    }
                    continue;
                }
            }
            // One power step: Q = orth(B Q).
            p.q.as_mut()
                .subcols_mut(0, k)
                .copy_from(p.w.as_ref().subcols(0, k));
            orthonormalise(&mut p.q, 0, k);
        }
        let kept = kept_final?;
        p.partial += 1;
        p.k = r.min(kept.max(1) + MARGIN);
        // Write the kept triplets: the small side is Q, the other A^T U diag(1/s) (wide) or A V diag(1/s) (tall).
        let wide = self.rows <= self.cols;
        let (small, large) = if wide {
            (&mut self.u, &mut self.v)
        } else {
            (&mut self.v, &mut self.u)
        };
        self.values.fill(0.0);
        for j in 0..kept {
            self.values[j] = p.theta[j].sqrt();
            for i in 0..r {
                small[(i, j)] = p.q[(i, j)];
            }
        }
        if kept > 0 {
            let s_max = self.values[0];
            other_factor(large, small, a, wide, &self.values[..kept], s_max, par);
        }
        Some(kept)
    }

    /// Keeps the leading `rank` triplets unchanged (the best rank-`rank` approximation, Eckart-Young) into `out`.
    pub(crate) fn truncate(&mut self, rank: usize, out: MatMut<'_, f64>) -> Result<usize, LowRankError> {
        let rank = rank.min(self.values.len());
        self.reconstruct(rank, |_, s| s, out)
    }

    /// The leading `rank` right singular vectors (`cols x rank`).
    ///
    /// # Errors
    /// [`LowRankError::SvdNotConverged`] when the vectors cannot be computed.
    pub(crate) fn leading_v(&mut self, rank: usize) -> Result<MatRef<'_, f64>, LowRankError> {
        let rank = rank.min(self.values.len());
        self.ensure_vectors(rank)?;
        Ok(self.v.as_ref().subcols(0, rank))
    }
}

/// Ritz pairs kept beyond the previous rank, so the block iteration converges at the rate
/// `lambda_{k + margin + 1} / lambda_k` and a rank increase is seen.
const MARGIN: usize = 3;
/// Block subspace steps before the partial path gives up and runs the full decomposition.
const MAX_STEPS: usize = 12;
/// Convergence of the kept Ritz pairs: `||B Q_kept - Q_kept Theta||_F <= RITZ_TOLERANCE * lambda_1`.
const RITZ_TOLERANCE: f64 = 1e-11;

/// Buffers of the warm-started partial path of [`SvdAlgorithm::Subspace`] (`r = min(rows, cols)`; the block
/// uses the first `k` columns).
struct PartialBuffers {
    /// Orthonormal block `Q` (`r x k` used), the previous solve's Ritz vectors between calls.
    q: Mat<f64>,
    /// `B Q`.
    w: Mat<f64>,
    /// Scratch of the same shape.
    tmp: Mat<f64>,
    /// Rayleigh quotient `Q^T B Q` (`k x k` used).
    h: Mat<f64>,
    /// Its eigenvectors.
    rot: Mat<f64>,
    /// Ritz values, non-increasing.
    theta: Vec<f64>,
    /// Block size of the next call.
    k: usize,
    /// `q` holds a basis from a previous call.
    warm: bool,
    /// Solves that ended in the full decomposition (for tests and tuning).
    fallbacks: u64,
    /// Solves answered by the partial path.
    partial: u64,
    /// The complement `C` and its square (`r x r`).
    complement: Mat<f64>,
    square: Mat<f64>,
    /// Calls left to skip the partial path after it failed, and the next skip length (doubling up to 32).
    skip: u32,
    backoff: u32,
}

impl PartialBuffers {
    fn new(r: usize) -> Self {
        Self {
            q: Mat::zeros(r, r),
            w: Mat::zeros(r, r),
            tmp: Mat::zeros(r, r),
            h: Mat::zeros(r, r),
            rot: Mat::zeros(r, r),
            theta: vec![0.0; r],
            k: r.min(2 + MARGIN),
            warm: false,
            fallbacks: 0,
            partial: 0,
            complement: Mat::zeros(r, r),
            square: Mat::zeros(r, r),
            skip: 0,
            backoff: 1,
        }
    }

    /// Grows the block by `MARGIN` fresh columns of `b` (the next ones after the block), orthonormalised against
    /// it, and returns `true`; returns `false` and leaves the block as it is near full rank (`k + MARGIN >= r`),
    /// where the full decomposition is cheaper.
    fn grow_block(&mut self, b: MatRef<'_, f64>) -> bool {
        let (k, r) = (self.k, self.q.nrows());
        if k + MARGIN >= r {
            return false;
        }
        let grown = k + MARGIN;
        for j in k..grown {
            for i in 0..r {
                self.q[(i, j)] = b[(i, j)];
            }
        }
        orthonormalise(&mut self.q, k, grown);
        self.k = grown;
        true
    }
}

/// Writes the other factor of the leading `values.len()` triplets from the small side's vectors, one matrix
/// product and a column scaling; columns of a negligible value (`s <= 1e-12 s_max`, or zero) are left zero.
///
/// ```text
/// wide (rows <= cols): V[:, i] = A^T U[:, i] / s_i        tall: U[:, i] = A V[:, i] / s_i
/// ```
fn other_factor(
    large: &mut Mat<f64>,
    small: &Mat<f64>,
    a: MatRef<'_, f64>,
    wide: bool,
    values: &[f64],
    s_max: f64,
    par: Par,
) {
    let count = values.len();
    let lhs = if wide { a.transpose() } else { a };
    matmul(
        large.as_mut().subcols_mut(0, count),
        Accum::Replace,
        lhs,
        small.as_ref().subcols(0, count),
        1.0,
        par,
    );
    for (i, &s) in values.iter().enumerate() {
        let scale = if s > 1e-12 * s_max && s > 0.0 {
            1.0 / s
        } else {
            0.0
        };
        for r in 0..large.nrows() {
            large[(r, i)] *= scale;
        }
    }
}

/// Orthonormalises the first `k` columns of `q` in place by modified Gram-Schmidt with one reorthogonalisation;
/// a column that collapses is replaced by the first unit vector that survives projection. Columns before `from`
/// are taken as already orthonormal.
fn orthonormalise(q: &mut Mat<f64>, from: usize, k: usize) {
    let r = q.nrows();
    let mut next_unit = 0;
    let mut j = from;
    while j < k {
        let original = column_norm(q, j);
        for _ in 0..2 {
            for p in 0..j {
                let mut dot = 0.0;
                for i in 0..r {
                    dot += q[(i, p)] * q[(i, j)];
                }
                for i in 0..r {
                    q[(i, j)] -= dot * q[(i, p)];
                }
            }
        }
        let norm = column_norm(q, j);
        if norm > 1e-10 * original && norm > 0.0 {
            for i in 0..r {
                q[(i, j)] /= norm;
            }
            j += 1;
        } else {
            // Try the next unit vector; among r of them at least r - j survive projection.
            for i in 0..r {
                q[(i, j)] = if i == next_unit % r { 1.0 } else { 0.0 };
            }
            next_unit += 1;
        }
    }
}

fn column_norm(q: &Mat<f64>, j: usize) -> f64 {
    let mut sum = 0.0;
    for i in 0..q.nrows() {
        sum += q[(i, j)] * q[(i, j)];
    }
    sum.sqrt()
}

/// Eigendecomposition of the symmetric leading `k x k` block of `h` by cyclic Jacobi rotations (Golub & Van Loan,
/// Matrix Computations, 8.5): on return `theta[..k]` holds the eigenvalues, non-increasing, and the leading
/// `k x k` block of `rot` the matching eigenvectors as columns. `h` is destroyed.
fn jacobi_eigen(h: &mut Mat<f64>, rot: &mut Mat<f64>, theta: &mut [f64], k: usize) {
    for j in 0..k {
        for i in 0..k {
            rot[(i, j)] = if i == j { 1.0 } else { 0.0 };
        }
    }
    let mut scale = 0.0;
    for j in 0..k {
        for i in 0..k {
            scale += h[(i, j)] * h[(i, j)];
        }
    }
    let floor = 1e-30 * scale;
    for _ in 0..50 {
        let mut off = 0.0;
        for j in 0..k {
            for i in 0..j {
                off += h[(i, j)] * h[(i, j)];
            }
        }
        if off <= floor {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = h[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                // The rotation that zeroes h[p, q] (the smaller angle, Golub & Van Loan Algorithm 8.5.1).
                let tau = (h[(q, q)] - h[(p, p)]) / (2.0 * apq);
                let t = tau.signum() / (tau.abs() + tau.mul_add(tau, 1.0).sqrt());
                let c = 1.0 / t.mul_add(t, 1.0).sqrt();
                let s = t * c;
                for i in 0..k {
                    let (hip, hiq) = (h[(i, p)], h[(i, q)]);
                    h[(i, p)] = c * hip - s * hiq;
                    h[(i, q)] = s * hip + c * hiq;
                }
                for i in 0..k {
                    let (hpi, hqi) = (h[(p, i)], h[(q, i)]);
                    h[(p, i)] = c * hpi - s * hqi;
                    h[(q, i)] = s * hpi + c * hqi;
                }
                for i in 0..k {
                    let (rip, riq) = (rot[(i, p)], rot[(i, q)]);
                    rot[(i, p)] = c * rip - s * riq;
                    rot[(i, q)] = s * rip + c * riq;
                }
            }
        }
    }
    for (i, t) in theta.iter_mut().enumerate().take(k) {
        *t = h[(i, i)];
    }
    // Selection sort, non-increasing, carrying the eigenvector columns.
    for i in 0..k {
        let mut best = i;
        for j in i + 1..k {
            if theta[j] > theta[best] {
                best = j;
            }
        }
        if best != i {
            theta.swap(i, best);
            for r in 0..k {
                let tmp = rot[(r, i)];
                rot[(r, i)] = rot[(r, best)];
                rot[(r, best)] = tmp;
            }
        }
    }
}

/// Frobenius norm of the observed entries, `||P_Omega(a)||_F`.
pub(crate) fn frobenius_masked(a: MatRef<'_, f64>, mask: &crate::Mask) -> f64 {
    let mut sum = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            if mask.get(i, j) {
                sum += a[(i, j)] * a[(i, j)];
            }
        }
    }
    sum.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rank-3 `rows x cols` matrix plus small deterministic noise, drifting with `t`.
    fn window(rows: usize, cols: usize, t: usize) -> Mat<f64> {
        Mat::from_fn(rows, cols, |i, j| {
            let s = (i + t) as f64 * 0.1;
            let c = j as f64;
            let noise = ((i * 7919 + j * 104_729 + t * 31) as f64 * 0.618).sin() * 1e-3;
            100.0 + 10.0 * (s + 0.3 * c).sin() + 4.0 * (2.0 * s).cos() * (0.2 * c).cos() + noise
        })
    }

    fn max_diff(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
        let mut m = 0.0_f64;
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                m = m.max((a[(i, j)] - b[(i, j)]).abs());
            }
        }
        m
    }

    #[test]
    fn subspace_shrink_matches_the_full_decomposition_and_is_taken() {
        for (rows, cols) in [(20, 51), (60, 51), (17, 204)] {
            let mut fast = SvdScratch::with_algorithm(rows, cols, Par::Seq, SvdAlgorithm::Subspace);
            let mut full = SvdScratch::with_algorithm(rows, cols, Par::Seq, SvdAlgorithm::Faer);
            let (mut x, mut y) = (Mat::zeros(rows, cols), Mat::zeros(rows, cols));
            for t in 0..30 {
                let a = window(rows, cols, t);
                let norm = a.norm_l2();
                // Thresholds between the signal and the noise, and one above the second singular value.
                for tau in [1e-3 * norm, 0.05 * norm] {
                    let r1 = fast.shrink(a.as_ref(), tau, x.as_mut()).expect("converges");
                    let r2 = full.shrink(a.as_ref(), tau, y.as_mut()).expect("converges");
                    assert_eq!(r1, r2, "{rows}x{cols} t {t} tau {tau}");
                    let d = max_diff(x.as_ref(), y.as_ref());
                    assert!(d <= 1e-9 * norm, "{rows}x{cols} t {t} tau {tau}: {d:e}");
                }
            }
            let (partial, fallbacks) = fast.partial_counts();
            assert!(
                partial >= 50,
                "{rows}x{cols}: {partial} partial, {fallbacks} fallbacks"
            );
        }
    }

    #[test]
    fn subspace_shrink_falls_back_when_it_cannot_certify() {
        // A flat spectrum under a tiny threshold: every value is kept, the block must be full.
        let a = Mat::from_fn(8, 12, |i, j| if i == j { 1.0 + 0.01 * i as f64 } else { 0.0 });
        let mut fast = SvdScratch::with_algorithm(8, 12, Par::Seq, SvdAlgorithm::Subspace);
        let mut out = Mat::zeros(8, 12);
        let rank = fast.shrink(a.as_ref(), 0.5, out.as_mut()).expect("converges");
        assert_eq!(rank, 8);
        for i in 0..8 {
            assert!((out[(i, i)] - (0.5 + 0.01 * i as f64)).abs() < 1e-12);
        }
    }

    #[test]
    fn jacobi_eigen_diagonalises_a_symmetric_matrix() {
        let k = 5;
        let mut h = Mat::from_fn(k, k, |i, j| 1.0 / (1 + i + j) as f64);
        let original = h.clone();
        let (mut rot, mut theta) = (Mat::zeros(k, k), vec![0.0; k]);
        jacobi_eigen(&mut h, &mut rot, &mut theta, k);
        assert!(theta.windows(2).all(|w| w[0] >= w[1]));
        let diag = Mat::from_fn(k, k, |i, j| if i == j { theta[i] } else { 0.0 });
        let back = &rot * &diag * rot.transpose();
        assert!(max_diff(back.as_ref(), original.as_ref()) < 1e-13);
        // The Hilbert matrix of order 5 has largest eigenvalue 1.567050691098231.
        assert!((theta[0] - 1.567_050_691_098_231).abs() < 1e-12);
    }
}
