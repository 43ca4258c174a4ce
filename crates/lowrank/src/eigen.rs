//! Eigendecomposition of small symmetric matrices (the Gram matrices of 20 to 240-frame windows) on preallocated
//! storage: Householder tridiagonalisation and the implicit QL algorithm.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, MatRef, Par, Spec};

use crate::LowRankError;

/// Above this order every decomposition is faer's blocked `self_adjoint_evd` (values and vectors at once),
/// faster there than this module's unblocked `tred2` alone (measured on the 2-core development machine,
/// 400-row Gram matrices: 51 x 51, `tred2` + `tql1` 670 to 750 us against faer's full 580 to 720 us; 93 x 93,
/// 3.0 to 4.8 ms against 1.1 to 2.2 ms; 20 x 20, ours full 29 us against faer's 35 us, the three leading pairs 21 us).
const FAER_ABOVE: usize = 32;

/// Workspace for the eigendecomposition of `n x n` symmetric matrices; allocation-free after
/// [`SymmetricEigen::new`].
///
/// ```text
/// A = Q T Q^T      (Householder reduction to tridiagonal T, accumulated in Q: tred2)
/// T = W L W^T      (implicit QL with Wilkinson shifts, rotations accumulated into Q W: tql2)
/// A = V L V^T,     V = Q W orthogonal, L = diag(lambda) non-decreasing
/// ```
/// (Bowdler, Martin, Reinsch & Wilkinson, "The QR and QL algorithms for symmetric matrices", Numer. Math. 11,
/// 1968, and Martin, Reinsch & Wilkinson, "Householder's tridiagonalization of a symmetric matrix", Numer. Math.
/// 11, 1968: procedures `tred2` and `tql2` of the Handbook for Automatic Computation II, in the form of EISPACK
/// and JAMA.) Backward stable: the computed pairs are exact for a matrix within a few `eps ||A||_2` of `A`. For
/// the 20 x 20 Gram matrix of a 20-frame window it is several times faster than a general-size dense solver,
/// whose blocking pays off only for larger matrices.
///
/// [`SymmetricEigen::decompose_values`] and [`SymmetricEigen::leading_vectors`] run inside
/// `pulp::Arch::dispatch`, compiled for the best instruction set the CPU offers (AVX2 and FMA on x86-64 where
/// present, the baseline otherwise): the rotations and Householder updates over columns are vectorised there.
/// Rust neither fuses nor reorders floating-point operations, so every instruction set gives the same bits
/// (tested); the dispatch made the streaming pushes of SVT, SoftImpute and RPCA 1.3 to 2.5 times faster
/// (`docs/lowrank.md`).
#[derive(Debug)]
pub(crate) struct SymmetricEigen {
    n: usize,
    /// Eigenvectors, column-major: vector `j` is `v[j n .. (j + 1) n]`.
    v: Vec<f64>,
    /// Eigenvalues, non-decreasing.
    d: Vec<f64>,
    /// Off-diagonal of the tridiagonal matrix.
    e: Vec<f64>,
    /// The tridiagonal matrix `T` of the last [`SymmetricEigen::decompose_values`]: diagonal and sub-diagonal
    /// (`sub[i]` joins rows `i` and `i + 1`).
    diag: Vec<f64>,
    sub: Vec<f64>,
    /// Eigenvectors from inverse iteration, column-major like `v`, at the index of their eigenvalue.
    w: Vec<f64>,
    /// Where [`SymmetricEigen::vector`] reads: `v` after a full decomposition, `w` after
    /// [`SymmetricEigen::leading_vectors`] by inverse iteration.
    from_w: bool,
    /// The last decomposition is complete (vectors in `v`), so [`SymmetricEigen::leading_vectors`] has nothing
    /// to do.
    full_done: bool,
    /// The last [`SymmetricEigen::leading_vectors`] needed the full decomposition: the next
    /// [`SymmetricEigen::decompose_values`] computes it at once (one QL pass instead of two).
    full_next: bool,
    /// Tridiagonal LU factors and a vector (inverse iteration).
    lu: TridiagonalLu,
    x: Vec<f64>,
    /// faer's solver for full decompositions of order above [`FAER_ABOVE`].
    blocked: Option<Blocked>,
}

/// Buffers of faer's `self_adjoint_evd`.
struct Blocked {
    vectors: Mat<f64>,
    values: Diag<f64>,
    mem: MemBuffer,
}

impl core::fmt::Debug for Blocked {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Blocked")
            .field("order", &self.vectors.nrows())
            .finish_non_exhaustive()
    }
}

impl Blocked {
    fn new(n: usize) -> Self {
        let req =
            evd::self_adjoint_evd_scratch::<f64>(n, ComputeEigenvectors::Yes, Par::Seq, Spec::default());
        Self {
            vectors: Mat::zeros(n, n),
            values: Diag::zeros(n),
            mem: MemBuffer::new(req),
        }
    }
}

/// A call of [`SymmetricEigen::decompose_values`] or [`SymmetricEigen::leading_vectors`] as a [`pulp::WithSimd`]
/// operation: `pulp::Arch::dispatch` runs it inside a function compiled for the best instruction set the CPU has
/// (AVX2 and FMA on x86-64 where present), and the `#[inline(always)]` chain below it compiles the whole
/// decomposition there. (A closure would not do: its body is not inlined into the dispatching function, and
/// stays compiled for the baseline.) No operation is reordered: the results are the same on every instruction
/// set.
struct Dispatched<'e, 'a> {
    eigen: &'e mut SymmetricEigen,
    task: Task<'a>,
}

/// What a [`Dispatched`] call does.
enum Task<'a> {
    /// [`SymmetricEigen::decompose_values`] of this matrix.
    Values(MatRef<'a, f64>),
    /// [`SymmetricEigen::leading_vectors`] for this many vectors.
    Vectors(usize),
}

impl pulp::WithSimd for Dispatched<'_, '_> {
    type Output = Result<(), LowRankError>;

    #[expect(
        clippy::inline_always,
        reason = "must be inlined into the dispatched function to get its features"
    )]
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Self::Output {
        match self.task {
            Task::Values(a) => self.eigen.decompose_values_in(a),
            Task::Vectors(count) => self.eigen.leading_vectors_in(count),
        }
    }
}

/// LU factors with partial pivoting of a shifted tridiagonal matrix (LAPACK `dgttrf` layout).
#[derive(Debug)]
struct TridiagonalLu {
    lower: Vec<f64>,
    diag: Vec<f64>,
    upper: Vec<f64>,
    upper2: Vec<f64>,
    swapped: Vec<bool>,
}

/// Cap on QL sweeps per eigenvalue (EISPACK's is 30); convergence is cubic, about two sweeps per eigenvalue.
const MAX_SWEEPS: usize = 60;

impl SymmetricEigen {
    /// Buffers for `n x n` matrices.
    pub(crate) fn new(n: usize) -> Self {
        let blocked = n > FAER_ABOVE;
        // The tridiagonal and inverse-iteration buffers serve only orders up to FAER_ABOVE.
        let m = if blocked { 0 } else { n };
        Self {
            n,
            v: vec![0.0; n * n],
            d: vec![0.0; n],
            e: vec![0.0; m],
            diag: vec![0.0; m],
            sub: vec![0.0; m],
            w: vec![0.0; m * m],
            from_w: false,
            full_done: false,
            full_next: false,
            lu: TridiagonalLu {
                lower: vec![0.0; m],
                diag: vec![0.0; m],
                upper: vec![0.0; m],
                upper2: vec![0.0; m],
                swapped: vec![false; m],
            },
            x: vec![0.0; m],
            blocked: blocked.then(|| Blocked::new(n)),
        }
    }

    /// Eigenvalues of the last decomposition, non-decreasing.
    pub(crate) fn values(&self) -> &[f64] {
        &self.d
    }

    /// Entry `i` of eigenvector `j` (the eigenvector of `values()[j]`).
    #[inline]
    pub(crate) fn vector(&self, i: usize, j: usize) -> f64 {
        if self.from_w {
            self.w[j * self.n + i]
        } else {
            self.v[j * self.n + i]
        }
    }

    /// Eigenvalues of the symmetric matrix `a` (its lower triangle is read) without eigenvectors: `tred2`, then
    /// QL on the tridiagonal matrix without accumulating rotations (`tql1`). Eigenvectors are then computed on
    /// demand by [`SymmetricEigen::leading_vectors`], for the leading ones only, at a fraction of the cost of
    /// the full decomposition when few are needed. Above order [`FAER_ABOVE`] the full decomposition is computed
    /// here at once by faer's blocked solver.
    ///
    /// # Errors
    /// [`LowRankError::SvdNotConverged`] when the QL iteration does not converge (non-finite input).
    ///
    /// # Panics
    /// If `a` is not `n x n`.
    #[track_caller]
    pub(crate) fn decompose_values(&mut self, a: MatRef<'_, f64>) -> Result<(), LowRankError> {
        pulp::Arch::new().dispatch(Dispatched {
            eigen: self,
            task: Task::Values(a),
        })
    }

    /// [`SymmetricEigen::decompose_values`] inlined into the instruction set [`pulp::Arch`] dispatched to.
    #[expect(
        clippy::inline_always,
        reason = "compiled once per instruction set inside `pulp::Arch::dispatch`"
    )]
    #[inline(always)]
    #[track_caller]
    fn decompose_values_in(&mut self, a: MatRef<'_, f64>) -> Result<(), LowRankError> {
        let n = self.n;
        assert!(a.nrows() == n && a.ncols() == n, "eigen workspace shape mismatch");
        if n == 0 {
            return Ok(());
        }
        if self.blocked.is_some() {
            self.from_w = false;
            return self.decompose_blocked(a);
        }
        for j in 0..n {
            for i in 0..n {
                self.v[j * n + i] = if i >= j { a[(i, j)] } else { a[(j, i)] };
            }
        }
        self.tridiagonalise();
        self.diag.copy_from_slice(&self.d);
        for i in 0..n - 1 {
            self.sub[i] = self.e[i + 1];
        }
        self.sub[n - 1] = 0.0;
        self.from_w = false;
        self.full_done = self.full_next;
        // `d` and `e` hold T as tred2 left it, `v` holds Q: the QL pass with or without accumulation.
        self.ql(self.full_done)
    }

    /// After [`SymmetricEigen::decompose_values`], makes the eigenvectors of the `count` largest eigenvalues
    /// available through [`SymmetricEigen::vector`] (the others are then unspecified).
    ///
    /// ```text
    /// (T - lambda_j I) x^(k+1) = x^(k) / ||x^(k)||,  three steps from a fixed pseudo-random start,
    /// x orthogonalised against the vectors of eigenvalues within 1e-3 ||T||_1 (a cluster),
    /// accept when ||T x - lambda_j x||_2 <= 1e-10 ||T||_1 for every j, then y_j = Q x_j   (A = Q T Q^T)
    /// ```
    /// (Inverse iteration on the tridiagonal matrix with the reorthogonalisation of LAPACK `dstein`: Wilkinson,
    /// The Algebraic Eigenvalue Problem, 1965, ch. 5; Golub & Van Loan, Matrix Computations, 8.2.2 and 8.4.)
    /// With more than half the vectors asked for, or when a residual is not accepted, the full decomposition is
    /// computed instead: the rotations of the QL iteration accumulated (eigenvalues bit-identical), and the next
    /// [`SymmetricEigen::decompose_values`] then accumulates them in its own QL pass, until a call asks for at
    /// most half the vectors again (successive windows and iterations ask for similar counts). Above order
    /// [`FAER_ABOVE`] there is nothing left to do.
    ///
    /// # Errors
    /// [`LowRankError::SvdNotConverged`] when that full decomposition does not converge.
    pub(crate) fn leading_vectors(&mut self, count: usize) -> Result<(), LowRankError> {
        pulp::Arch::new().dispatch(Dispatched {
            eigen: self,
            task: Task::Vectors(count),
        })
    }

    /// [`SymmetricEigen::leading_vectors`] inlined into the instruction set [`pulp::Arch`] dispatched to.
    #[expect(
        clippy::inline_always,
        reason = "compiled once per instruction set inside `pulp::Arch::dispatch`"
    )]
    #[inline(always)]
    fn leading_vectors_in(&mut self, count: usize) -> Result<(), LowRankError> {
        let n = self.n;
        let count = count.min(n);
        if count == 0 {
            return Ok(());
        }
        if self.blocked.is_some() {
            // Above FAER_ABOVE the decomposition is already complete.
            return Ok(());
        }
        if self.full_done {
            // Probe the cheaper route again next time when few vectors are asked for.
            self.full_next = 2 * count > n;
            return Ok(());
        }
        if 2 * count <= n && self.inverse_iteration(count) {
            self.from_w = true;
            self.full_next = false;
            return Ok(());
        }
        self.from_w = false;
        self.full_next = true;
        self.full_done = true;
        // Full decomposition: V still holds Q from tred2; d and e as tred2 left them (e[i] joins rows i - 1, i).
        self.d.copy_from_slice(&self.diag);
        self.e[0] = 0.0;
        self.e[1..].copy_from_slice(&self.sub[..n - 1]);
        self.ql(true)
    }

    /// The full decomposition of `a` by faer's blocked solver into `d` and `v` (orders above [`FAER_ABOVE`]).
    fn decompose_blocked(&mut self, a: MatRef<'_, f64>) -> Result<(), LowRankError> {
        let n = self.n;
        let Some(b) = self.blocked.as_mut() else {
            return Ok(());
        };
        evd::self_adjoint_evd(
            a,
            b.values.as_mut(),
            Some(b.vectors.as_mut()),
            Par::Seq,
            MemStack::new(&mut b.mem),
            Spec::default(),
        )
        .map_err(|_| LowRankError::SvdNotConverged)?;
        let values = b.values.column_vector();
        for j in 0..n {
            self.d[j] = values[j];
            for i in 0..n {
                self.v[j * n + i] = b.vectors[(i, j)];
            }
        }
        Ok(())
    }

    /// Inverse iteration for the `count` largest eigenvalues into `w`; `false` when a residual is not accepted.
    #[expect(
        clippy::inline_always,
        reason = "inlined into the dispatched callers (see `decompose_values`)"
    )]
    #[inline(always)]
    fn inverse_iteration(&mut self, count: usize) -> bool {
        let n = self.n;
        let mut norm = 0.0_f64;
        for i in 0..n {
            let left = if i > 0 { self.sub[i - 1].abs() } else { 0.0 };
            norm = norm.max(self.diag[i].abs() + self.sub[i].abs() + left);
        }
        if norm == 0.0 {
            // T = 0: any orthonormal basis; take unit vectors through Q.
            for j in n - count..n {
                self.x.fill(0.0);
                self.x[j] = 1.0;
                self.back_transform(j);
            }
            return true;
        }
        let cluster = 1e-3 * norm;
        let floor = f64::EPSILON * norm;
        let mut previous = f64::INFINITY;
        for j in (n - count..n).rev() {
            // Separate (numerically) equal eigenvalues so the systems differ, as dstein does.
            let mut lambda = self.d[j];
            if previous - lambda < 10.0 * floor {
                lambda = previous - 10.0 * floor;
            }
            previous = lambda;
            self.factor(lambda, floor);
            let mut state = 0x9e37_79b9_7f4a_7c15_u64 ^ (j as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            for xi in &mut self.x {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *xi = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            }
            for _ in 0..3 {
                normalise(&mut self.x);
                self.solve();
                // Orthogonalise against the cluster's vectors already found (tridiagonal vectors, kept in `w`
                // until the back-transformation at the end).
                for k in j + 1..n {
                    if self.d[k] - self.d[j] > cluster {
                        break;
                    }
                    let col = &self.w[k * n..(k + 1) * n];
                    let dot: f64 = col.iter().zip(&self.x).map(|(a, b)| a * b).sum();
                    for (xi, ci) in self.x.iter_mut().zip(col) {
                        *xi -= dot * ci;
                    }
                }
            }
            if !normalise(&mut self.x) {
                return false;
            }
            // Residual ||T x - lambda x|| with the true eigenvalue.
            let mut r2 = 0.0;
            for i in 0..n {
                let mut t = (self.diag[i] - self.d[j]) * self.x[i];
                if i > 0 {
                    t += self.sub[i - 1] * self.x[i - 1];
                }
                if i + 1 < n {
                    t += self.sub[i] * self.x[i + 1];
                }
                r2 += t * t;
            }
            if r2.sqrt() > 1e-10 * norm {
                return false;
            }
            // Keep the tridiagonal vector in w for the cluster's later members.
            self.w[j * n..(j + 1) * n].copy_from_slice(&self.x);
        }
        // Back-transform every tridiagonal vector: y = Q x.
        for j in n - count..n {
            self.x.copy_from_slice(&self.w[j * n..(j + 1) * n]);
            self.back_transform(j);
        }
        true
    }

    /// `w[:, j] = Q x`, with `Q` in `v`.
    #[expect(
        clippy::inline_always,
        reason = "inlined into the dispatched callers (see `decompose_values`)"
    )]
    #[inline(always)]
    fn back_transform(&mut self, j: usize) {
        let n = self.n;
        let out = &mut self.w[j * n..(j + 1) * n];
        out.fill(0.0);
        for (k, &xk) in self.x.iter().enumerate() {
            let q = &self.v[k * n..(k + 1) * n];
            for (o, &qi) in out.iter_mut().zip(q) {
                *o += qi * xk;
            }
        }
    }

    /// LU factors of `T - lambda I` with partial pivoting (`dgttrf`), pivots below `floor` raised to it.
    #[expect(
        clippy::inline_always,
        reason = "inlined into the dispatched callers (see `decompose_values`)"
    )]
    #[inline(always)]
    fn factor(&mut self, lambda: f64, floor: f64) {
        let n = self.n;
        let lu = &mut self.lu;
        for i in 0..n {
            lu.diag[i] = self.diag[i] - lambda;
            lu.lower[i] = self.sub[i];
            lu.upper[i] = self.sub[i];
            lu.upper2[i] = 0.0;
            lu.swapped[i] = false;
        }
        for i in 0..n - 1 {
            if lu.diag[i].abs() >= lu.lower[i].abs() {
                // No interchange.
                let d = if lu.diag[i].abs() < floor {
                    floor.copysign(lu.diag[i])
                } else {
                    lu.diag[i]
                };
                lu.diag[i] = d;
                let fact = lu.lower[i] / d;
                lu.lower[i] = fact;
                lu.diag[i + 1] -= fact * lu.upper[i];
            } else {
                // Interchange rows i and i + 1.
                let fact = lu.diag[i] / lu.lower[i];
                lu.diag[i] = lu.lower[i];
                lu.lower[i] = fact;
                let temp = lu.upper[i];
                lu.upper[i] = lu.diag[i + 1];
                lu.diag[i + 1] = temp - fact * lu.diag[i + 1];
                if i + 2 < n {
                    lu.upper2[i] = lu.upper[i + 1];
                    lu.upper[i + 1] *= -fact;
                }
                lu.swapped[i] = true;
            }
        }
        if lu.diag[n - 1].abs() < floor {
            lu.diag[n - 1] = floor.copysign(lu.diag[n - 1]);
        }
    }

    /// Solves `(T - lambda I) z = x` in place with the factors of [`SymmetricEigen::factor`] (`dgtts2`).
    #[expect(
        clippy::inline_always,
        reason = "inlined into the dispatched callers (see `decompose_values`)"
    )]
    #[inline(always)]
    fn solve(&mut self) {
        let n = self.n;
        let (lu, b) = (&self.lu, &mut self.x);
        for i in 0..n - 1 {
            if lu.swapped[i] {
                let temp = b[i];
                b[i] = b[i + 1];
                b[i + 1] = temp - lu.lower[i] * b[i];
            } else {
                b[i + 1] -= lu.lower[i] * b[i];
            }
        }
        b[n - 1] /= lu.diag[n - 1];
        if n > 1 {
            b[n - 2] = (b[n - 2] - lu.upper[n - 2] * b[n - 1]) / lu.diag[n - 2];
        }
        for i in (0..n.saturating_sub(2)).rev() {
            b[i] = (b[i] - lu.upper[i] * b[i + 1] - lu.upper2[i] * b[i + 2]) / lu.diag[i];
        }
    }

    /// `tred2`: reduces `V` (holding `A`) to tridiagonal form, leaving the diagonal in `d`, the sub-diagonal in
    /// `e[1..]` and the accumulated orthogonal transformation in `V`.
    #[expect(
        clippy::many_single_char_names,
        reason = "the Handbook's names, kept to follow the reference"
    )]
    #[expect(
        clippy::inline_always,
        reason = "inlined into the dispatched callers (see `decompose_values`)"
    )]
    #[inline(always)]
    fn tridiagonalise(&mut self) {
        let n = self.n;
        let (v, d, e) = (&mut self.v, &mut self.d, &mut self.e);
        // V[r][c] lives at v[c n + r]: column c is the slice v[c n .. (c + 1) n]. The inner loops run over
        // column slices (no bounds checks, vectorisable updates); every sum keeps the Handbook's order.
        let at = |r: usize, c: usize| c * n + r;
        for j in 0..n {
            d[j] = v[at(n - 1, j)];
        }
        for i in (1..n).rev() {
            let mut scale = 0.0;
            let mut h = 0.0;
            for dk in d.iter().take(i) {
                scale += dk.abs();
            }
            if scale == 0.0 {
                e[i] = d[i - 1];
                for j in 0..i {
                    d[j] = v[at(i - 1, j)];
                    v[at(i, j)] = 0.0;
                    v[at(j, i)] = 0.0;
                }
            } else {
                for dk in d.iter_mut().take(i) {
                    *dk /= scale;
                    h += *dk * *dk;
                }
                let f = d[i - 1];
                let mut g = h.sqrt();
                if f > 0.0 {
                    g = -g;
                }
                e[i] = scale * g;
                h -= f * g;
                d[i - 1] = f - g;
                e[..i].fill(0.0);
                for j in 0..i {
                    let f = d[j];
                    v[at(j, i)] = f;
                    let col = &v[at(j + 1, j)..at(i, j)];
                    let mut g = e[j] + v[at(j, j)] * f;
                    for ((&vkj, &dk), ek) in col.iter().zip(&d[j + 1..i]).zip(&mut e[j + 1..i]) {
                        g += vkj * dk;
                        *ek += vkj * f;
                    }
                    e[j] = g;
                }
                let mut f = 0.0;
                for j in 0..i {
                    e[j] /= h;
                    f += e[j] * d[j];
                }
                let hh = f / (h + h);
                for j in 0..i {
                    e[j] -= hh * d[j];
                }
                for j in 0..i {
                    let (f, g) = (d[j], e[j]);
                    let col = &mut v[at(j, j)..at(i, j)];
                    for ((vkj, &ek), &dk) in col.iter_mut().zip(&e[j..i]).zip(&d[j..i]) {
                        *vkj -= f * ek + g * dk;
                    }
                    d[j] = v[at(i - 1, j)];
                    v[at(i, j)] = 0.0;
                }
            }
            d[i] = h;
        }
        // Accumulate the transformations.
        for i in 0..n - 1 {
            v[at(n - 1, i)] = v[at(i, i)];
            v[at(i, i)] = 1.0;
            let h = d[i + 1];
            if h != 0.0 {
                // Columns 0..=i before column i + 1.
                let (left, right) = v.split_at_mut((i + 1) * n);
                let next = &right[..=i];
                for (dk, &vk) in d[..=i].iter_mut().zip(next) {
                    *dk = vk / h;
                }
                for j in 0..=i {
                    let col = &mut left[j * n..=j * n + i];
                    let mut g = 0.0;
                    for (&a, &b) in next.iter().zip(col.iter()) {
                        g += a * b;
                    }
                    for (vkj, &dk) in col.iter_mut().zip(&d[..=i]) {
                        *vkj -= g * dk;
                    }
                }
            }
            for k in 0..=i {
                v[at(k, i + 1)] = 0.0;
            }
        }
        for j in 0..n {
            d[j] = v[at(n - 1, j)];
            v[at(n - 1, j)] = 0.0;
        }
        v[at(n - 1, n - 1)] = 1.0;
        e[0] = 0.0;
    }

    /// `tql2`: diagonalises the tridiagonal matrix (`d`, `e`) by implicit QL, accumulating into `V`, then sorts
    /// the pairs by non-decreasing eigenvalue.
    #[expect(
        clippy::many_single_char_names,
        reason = "the Handbook's names, kept to follow the reference"
    )]
    #[expect(
        clippy::too_many_lines,
        reason = "one algorithm (tql1/tql2), kept in the reference's shape"
    )]
    #[expect(
        clippy::inline_always,
        reason = "inlined into the dispatched callers (see `decompose_values`)"
    )]
    #[inline(always)]
    fn ql(&mut self, vectors: bool) -> Result<(), LowRankError> {
        let n = self.n;
        let (v, d, e) = (&mut self.v, &mut self.d, &mut self.e);
        for i in 1..n {
            e[i - 1] = e[i];
        }
        e[n - 1] = 0.0;
        let mut f = 0.0_f64;
        let mut tst1 = 0.0_f64;
        let eps = f64::EPSILON;
        for l in 0..n {
            tst1 = tst1.max(d[l].abs() + e[l].abs());
            let mut m = l;
            while m < n {
                if e[m].abs() <= eps * tst1 {
                    break;
                }
                m += 1;
            }
            if m == n {
                // e[n - 1] is 0, so only non-finite values get here.
                return Err(LowRankError::SvdNotConverged);
            }
            if m > l {
                let mut sweeps = 0;
                loop {
                    sweeps += 1;
                    if sweeps > MAX_SWEEPS || !tst1.is_finite() {
                        return Err(LowRankError::SvdNotConverged);
                    }
                    // Wilkinson shift.
                    let mut g = d[l];
                    let mut p = (d[l + 1] - g) / (2.0 * e[l]);
                    let mut r = hypot(p, 1.0);
                    if p < 0.0 {
                        r = -r;
                    }
                    d[l] = e[l] / (p + r);
                    d[l + 1] = e[l] * (p + r);
                    let dl1 = d[l + 1];
                    let mut h = g - d[l];
                    for di in d.iter_mut().take(n).skip(l + 2) {
                        *di -= h;
                    }
                    f += h;
                    // Implicit QL transformation.
                    p = d[m];
                    let mut c = 1.0;
                    let mut c2 = c;
                    let mut c3 = c;
                    let el1 = e[l + 1];
                    let mut s = 0.0;
                    let mut s2 = 0.0;
                    for i in (l..m).rev() {
                        c3 = c2;
                        c2 = c;
                        s2 = s;
                        g = c * e[i];
                        h = c * p;
                        r = hypot(p, e[i]);
                        e[i + 1] = s * r;
                        s = e[i] / r;
                        c = p / r;
                        p = c * d[i] - s * g;
                        d[i + 1] = h + s * (c * g + s * d[i]);
                        if !vectors {
                            continue;
                        }
                        // Columns i and i + 1 of V, contiguous.
                        let (left, right) = v.split_at_mut((i + 1) * n);
                        let col_i = &mut left[i * n..];
                        let col_next = &mut right[..n];
                        for (vi, vn) in col_i.iter_mut().zip(col_next.iter_mut()) {
                            let hk = *vn;
                            *vn = s * *vi + c * hk;
                            *vi = c * *vi - s * hk;
                        }
                    }
                    p = -s * s2 * c3 * el1 * e[l] / dl1;
                    e[l] = s * p;
                    d[l] = c * p;
                    if e[l].abs() <= eps * tst1 {
                        break;
                    }
                }
            }
            d[l] += f;
            e[l] = 0.0;
        }
        // Selection sort, non-decreasing, carrying the vectors.
        for i in 0..n.saturating_sub(1) {
            let mut k = i;
            let mut p = d[i];
            for (j, &dj) in d.iter().enumerate().skip(i + 1) {
                if dj < p {
                    k = j;
                    p = dj;
                }
            }
            if k != i {
                d[k] = d[i];
                d[i] = p;
                if vectors {
                    for r in 0..n {
                        v.swap(i * n + r, k * n + r);
                    }
                }
            }
        }
        Ok(())
    }
}

/// `sqrt(a^2 + b^2)`: the plain formula where the squares can neither overflow nor lose precision to
/// underflow, `f64::hypot` (a library call several times slower, on the QL iteration's critical path) elsewhere.
#[inline]
fn hypot(a: f64, b: f64) -> f64 {
    let s = a * a + b * b;
    if s > 1e-290 && s < 1e290 {
        s.sqrt()
    } else {
        a.hypot(b)
    }
}

/// Scales `x` to unit length; `false` when it is zero or not finite.
fn normalise(x: &mut [f64]) -> bool {
    let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return false;
    }
    for v in x {
        *v /= norm;
    }
    true
}

#[cfg(test)]
mod tests {
    use faer::Mat;

    use super::SymmetricEigen;

    /// A seeded symmetric test matrix (a Gram matrix of a random `n x 2n` matrix plus a rank-deficient part).
    fn gram(n: usize, seed: u64, rank: Option<usize>) -> Mat<f64> {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let cols = rank.unwrap_or(2 * n);
        let a = Mat::from_fn(n, cols, |_, _| next());
        &a * a.transpose()
    }

    /// Checks the decomposition of `a` with the leading `count` vectors asked for: values sorted and equal to
    /// faer's, `A v = lambda v` and `V^T V = I` over those vectors. Returns whether inverse iteration served them.
    fn check_leading(a: &Mat<f64>, count: usize) -> bool {
        let n = a.nrows();
        let mut eig = SymmetricEigen::new(n);
        eig.decompose_values(a.as_ref()).expect("converges");
        let values = eig.values().to_vec();
        eig.leading_vectors(count).expect("vectors");
        let norm = a.norm_l2().max(1e-300);
        // The values do not change when the vectors are computed (but for faer's refinement above order 32).
        if n <= super::FAER_ABOVE {
            assert_eq!(values, eig.values(), "values changed");
        }
        for (before, after) in values.iter().zip(eig.values()) {
            assert!(
                (before - after).abs() < 1e-13 * norm,
                "value {before} became {after}"
            );
        }
        for w in eig.values().windows(2) {
            assert!(w[0] <= w[1], "not sorted: {w:?}");
        }
        let first = n - count.min(n);
        for j in first..n {
            for i in 0..n {
                let mut av = 0.0;
                for k in 0..n {
                    av += a[(i, k)] * eig.vector(k, j);
                }
                let r = av - eig.values()[j] * eig.vector(i, j);
                assert!(
                    r.abs() < 1e-12 * norm,
                    "residual {r} at ({i}, {j}), n = {n}, count = {count}"
                );
            }
            for k in first..n {
                let mut dot = 0.0;
                for i in 0..n {
                    dot += eig.vector(i, j) * eig.vector(i, k);
                }
                let want = if j == k { 1.0 } else { 0.0 };
                assert!(
                    (dot - want).abs() < 1e-12,
                    "V^T V [{j}, {k}] = {dot}, n = {n}, count = {count}"
                );
            }
        }
        let faer_values = a
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .expect("faer converges");
        for (ours, theirs) in eig.values().iter().zip(faer_values.iter()) {
            assert!((ours - theirs).abs() < 1e-12 * norm, "{ours} vs faer {theirs}");
        }
        eig.from_w
    }

    /// The decomposition compiled for the baseline instruction set (`pulp::Scalar`) and the one `pulp::Arch`
    /// dispatches to (AVX2 and FMA on this kind of machine) agree bit for bit: values and vectors, by inverse
    /// iteration (3 vectors) and by the full QL (15), at the orders the windows use.
    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        use pulp::Simd;
        for (n, count) in [(20, 3), (20, 15), (9, 2), (32, 20)] {
            let a = gram(n, 7 + n as u64, None);
            let mut dispatched = SymmetricEigen::new(n);
            let mut baseline = SymmetricEigen::new(n);
            dispatched.decompose_values(a.as_ref()).expect("converges");
            dispatched.leading_vectors(count).expect("vectors");
            pulp::Scalar::new()
                .vectorize(super::Dispatched {
                    eigen: &mut baseline,
                    task: super::Task::Values(a.as_ref()),
                })
                .expect("converges");
            pulp::Scalar::new()
                .vectorize(super::Dispatched {
                    eigen: &mut baseline,
                    task: super::Task::Vectors(count),
                })
                .expect("vectors");
            let bits = |e: &SymmetricEigen| {
                let mut b: Vec<u64> = e.values().iter().map(|v| v.to_bits()).collect();
                for j in n - count..n {
                    b.extend((0..n).map(|i| e.vector(i, j).to_bits()));
                }
                b
            };
            assert_eq!(bits(&dispatched), bits(&baseline), "n = {n}, count = {count}");
        }
    }

    #[test]
    fn a_reused_workspace_switches_between_full_and_leading_vectors() {
        // Counts above and below half the order, on one workspace and changing matrices: the full
        // decomposition is carried into the next QL pass and dropped again when few vectors are asked for.
        let n = 20;
        let mut eig = SymmetricEigen::new(n);
        for (step, count) in [n, n, 2, 3, n, 15, 1, n].into_iter().enumerate() {
            let a = gram(n, 100 + step as u64, None);
            eig.decompose_values(a.as_ref()).expect("decomposes");
            eig.leading_vectors(count).expect("vectors");
            let norm = a.norm_max() * n as f64;
            let reference = a.self_adjoint_eigenvalues(faer::Side::Lower).expect("faer");
            for (j, want) in reference.iter().enumerate().skip(n - count) {
                assert!((eig.values()[j] - want).abs() < 1e-12 * norm, "step {step}");
                for i in 0..n {
                    let av: f64 = (0..n).map(|k| a[(i, k)] * eig.vector(k, j)).sum();
                    let r = av - eig.values()[j] * eig.vector(i, j);
                    assert!(r.abs() < 1e-12 * norm, "step {step} count {count}: residual {r}");
                }
                let unit: f64 = (0..n).map(|i| eig.vector(i, j).powi(2)).sum();
                assert!((unit - 1.0).abs() < 1e-12, "step {step}: norm {unit}");
            }
        }
    }

    fn check(a: &Mat<f64>) {
        let n = a.nrows();
        for count in [n, 1, 2, 3, n / 2] {
            if count >= 1 {
                check_leading(a, count);
            }
        }
    }

    #[test]
    fn leading_vectors_come_from_inverse_iteration_when_few_are_asked_for() {
        let a = gram(20, 12, None);
        assert!(
            check_leading(&a, 3),
            "3 of 20 vectors should be found by inverse iteration"
        );
        assert!(
            !check_leading(&a, 15),
            "15 of 20 vectors should take the full decomposition"
        );
        // Equal leading eigenvalues (a 3-dimensional eigenspace on top): still an orthonormal basis.
        let mut b = Mat::<f64>::zeros(9, 9);
        for i in 0..9 {
            b[(i, i)] = if i < 3 { 5.0 } else { i as f64 * 0.1 };
        }
        let q = gram(9, 13, None)
            .self_adjoint_eigen(faer::Side::Lower)
            .expect("faer")
            .U()
            .to_owned();
        let rotated = &q * &b * q.transpose();
        check_leading(&rotated, 3);
        check_leading(&rotated, 4);
    }

    #[test]
    fn decomposes_symmetric_matrices_of_window_sizes() {
        for (n, seed) in [(1, 1), (2, 2), (3, 3), (7, 4), (20, 5), (51, 6), (60, 7)] {
            check(&gram(n, seed, None));
        }
    }

    #[test]
    fn decomposes_rank_deficient_and_degenerate_matrices() {
        check(&gram(20, 8, Some(3)));
        check(&gram(20, 9, Some(1)));
        check(&Mat::zeros(5, 5));
        check(&Mat::<f64>::identity(6, 6));
        // A repeated eigenvalue with a non-trivial eigenspace.
        let mut a = gram(8, 10, Some(2));
        for i in 0..8 {
            a[(i, i)] += 2.0;
        }
        check(&a);
    }

    #[test]
    fn non_finite_input_is_an_error() {
        let mut a = gram(6, 11, None);
        a[(3, 2)] = f64::NAN;
        a[(2, 3)] = f64::NAN;
        let mut eig = SymmetricEigen::new(6);
        assert!(eig.decompose_values(a.as_ref()).is_err());
    }
}
