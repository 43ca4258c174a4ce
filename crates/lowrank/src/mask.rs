//! Which entries of a matrix are observed.

use faer::MatRef;

use crate::LowRankError;

/// Observation mask of a `rows x cols` matrix: `true` where the entry was measured, `false` where it is missing.
///
/// Stored column-major like faer's matrices. Built once and reused: [`Mask::set`] and [`Mask::fill_from_nan`] do not
/// allocate, so a mask can live inside a streaming workspace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    rows: usize,
    cols: usize,
    observed: Vec<bool>,
}

impl Mask {
    /// A mask with every entry observed.
    pub fn all_observed(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            observed: vec![true; rows * cols],
        }
    }

    /// A mask with every entry missing.
    pub fn all_missing(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            observed: vec![false; rows * cols],
        }
    }

    /// The mask of the finite entries of `data` (`NaN` and infinities are missing), the convention at every edge.
    pub fn from_nan(data: MatRef<'_, f64>) -> Self {
        let mut mask = Self::all_missing(data.nrows(), data.ncols());
        mask.fill_from_nan(data);
        mask
    }

    /// Overwrites the mask with the finite entries of `data`, without allocating.
    ///
    /// # Panics
    /// If `data` is not `rows x cols`.
    #[track_caller]
    pub fn fill_from_nan(&mut self, data: MatRef<'_, f64>) {
        self.assert_shape(data.nrows(), data.ncols());
        for j in 0..self.cols {
            for i in 0..self.rows {
                self.observed[j * self.rows + i] = data[(i, j)].is_finite();
            }
        }
    }

    /// Number of rows.
    pub const fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub const fn cols(&self) -> usize {
        self.cols
    }

    /// `true` if entry `(row, col)` is observed.
    ///
    /// # Panics
    /// If the index is out of bounds.
    #[inline]
    #[track_caller]
    pub fn get(&self, row: usize, col: usize) -> bool {
        assert!(
            row < self.rows && col < self.cols,
            "mask index ({row}, {col}) out of bounds"
        );
        self.observed[col * self.rows + row]
    }

    /// Marks entry `(row, col)` observed (`true`) or missing (`false`).
    ///
    /// # Panics
    /// If the index is out of bounds.
    #[inline]
    #[track_caller]
    pub fn set(&mut self, row: usize, col: usize, observed: bool) {
        assert!(
            row < self.rows && col < self.cols,
            "mask index ({row}, {col}) out of bounds"
        );
        self.observed[col * self.rows + row] = observed;
    }

    /// Column `col` of the mask (one flag per row).
    ///
    /// # Panics
    /// If `col` is out of bounds.
    #[inline]
    #[track_caller]
    pub(crate) fn column(&self, col: usize) -> &[bool] {
        &self.observed[col * self.rows..(col + 1) * self.rows]
    }

    /// Number of observed entries.
    pub fn count_observed(&self) -> usize {
        self.observed.iter().filter(|&&o| o).count()
    }

    /// `true` when no entry is missing.
    pub fn is_complete(&self) -> bool {
        self.observed.iter().all(|&o| o)
    }

    /// `true` when row `row` has no missing entry.
    pub fn row_complete(&self, row: usize) -> bool {
        (0..self.cols).all(|j| self.get(row, j))
    }

    /// Panics unless the mask is `rows x cols`.
    #[track_caller]
    pub(crate) fn assert_shape(&self, rows: usize, cols: usize) {
        assert!(
            self.rows == rows && self.cols == cols,
            "mask is {}x{}, matrix is {rows}x{cols}",
            self.rows,
            self.cols
        );
    }

    /// Checks that every observed entry of `data` is finite and that something is observed.
    pub(crate) fn validate(&self, data: MatRef<'_, f64>) -> Result<(), LowRankError> {
        self.assert_shape(data.nrows(), data.ncols());
        let mut any = false;
        for j in 0..self.cols {
            for i in 0..self.rows {
                if self.get(i, j) {
                    any = true;
                    let value = data[(i, j)];
                    if !value.is_finite() {
                        return Err(LowRankError::NonFinite {
                            row: i,
                            col: j,
                            value,
                        });
                    }
                }
            }
        }
        if any {
            Ok(())
        } else {
            Err(LowRankError::NoObservedEntries)
        }
    }
}
