//! The `Motion` class: positions `(T, J, 3)` float64 with `NaN` missing, names, rate, timestamps, units, bones,
//! provenance.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skelfilt::{Motion, Units};

use crate::arrays::{skeleton_shape, value_error, with_f64};

/// A recording: `positions` of shape `(T, J, 3)` (NaN = missing), point `names`, `rate` (Hz) and/or
/// `timestamps` (int64 ns), `units` (`"m"` or `"mm"`), `bones` as `(parent, child)` index pairs, and a
/// per-coordinate `provenance` flag array (uint8 codes: 0 measured, 1 filtered, 2 filled, 3 predicted,
/// 4 rejected, 5 missing).
#[pyclass(name = "Motion", module = "skelfilt", from_py_object)]
#[derive(Clone)]
pub struct PyMotion {
    /// The Rust motion.
    pub inner: Motion,
}

/// Parses a unit string.
pub fn parse_units(units: &str) -> PyResult<Units> {
    Units::parse(units)
        .ok_or_else(|| PyValueError::new_err(format!("units must be \"m\" or \"mm\", got {units:?}")))
}

/// One missing run as Python sees it: `(start, length, kind)`.
type GapTuple = (usize, usize, String);

impl PyMotion {
    /// Builds a motion from positions and metadata (shared by the constructor and array functions).
    pub fn build(
        positions: &Bound<'_, PyAny>,
        rate: Option<f64>,
        timestamps: Option<Vec<i64>>,
        names: Option<Vec<String>>,
        units: &str,
    ) -> PyResult<Motion> {
        let units = parse_units(units)?;
        with_f64(positions, "positions", |shape, data| {
            let (t, j) = skeleton_shape(shape, "positions")?;
            let names = match names {
                Some(n) if n.len() != j => {
                    return Err(PyValueError::new_err(format!("{} names for {j} points", n.len())));
                }
                Some(n) => n,
                None => (0..j).map(|i| format!("p{i}")).collect(),
            };
            match (timestamps, rate) {
                (Some(ts), r) => {
                    Motion::from_timestamps(data.to_vec(), names, units, ts, r).map_err(value_error)
                }
                (None, Some(r)) => Motion::from_rate(data.to_vec(), t, names, units, r).map_err(value_error),
                (None, None) => Err(PyValueError::new_err("give rate= (Hz) or timestamps= (int64 ns)")),
            }
        })
    }
}

#[pymethods]
impl PyMotion {
    /// Creates a motion; give `rate` (Hz) or `timestamps` (int64 nanoseconds, strictly increasing), or both.
    #[new]
    #[pyo3(signature = (positions, *, rate=None, timestamps=None, names=None, units="m", bones=None))]
    fn new(
        positions: &Bound<'_, PyAny>,
        rate: Option<f64>,
        timestamps: Option<Vec<i64>>,
        names: Option<Vec<String>>,
        units: &str,
        bones: Option<Vec<(usize, usize)>>,
    ) -> PyResult<Self> {
        let mut inner = Self::build(positions, rate, timestamps, names, units)?;
        if let Some(b) = bones {
            inner.set_bones(b).map_err(value_error)?;
        }
        Ok(Self { inner })
    }

    /// Positions, shape `(T, J, 3)`, float64, NaN = missing (a copy).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let m = &self.inner;
        m.positions()
            .to_vec()
            .into_pyarray(py)
            .reshape([m.frames(), m.points(), 3])
    }

    /// Point names.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names().to_vec()
    }

    /// Nominal frame rate in Hz (or the median rate of the timestamps), `None` when unknown.
    #[getter]
    fn rate(&self) -> Option<f64> {
        self.inner.effective_rate()
    }

    /// Per-frame timestamps, int64 nanoseconds.
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        self.inner.timestamps_ns().to_vec().into_pyarray(py)
    }

    /// Units: `"m"` or `"mm"`.
    #[getter]
    fn units(&self) -> &'static str {
        self.inner.units().symbol()
    }

    /// Bones as `(parent, child)` point indices.
    #[getter]
    fn bones(&self) -> Vec<(usize, usize)> {
        self.inner.bones().to_vec()
    }

    /// Per-coordinate provenance codes, shape `(T, J, 3)`, uint8.
    #[getter]
    fn provenance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let m = &self.inner;
        let codes: Vec<u8> = m.provenance().iter().map(|p| p.code()).collect();
        codes.into_pyarray(py).reshape([m.frames(), m.points(), 3])
    }

    /// Per-sample confidence, shape `(T, J)`, or `None`.
    #[getter]
    fn confidence<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let m = &self.inner;
        m.confidence()
            .map(|c| c.to_vec().into_pyarray(py).reshape([m.frames(), m.points()]))
            .transpose()
    }

    /// Number of frames.
    fn __len__(&self) -> usize {
        self.inner.frames()
    }

    /// A copy converted to `units` (`"m"` or `"mm"`).
    fn to_units(&self, units: &str) -> PyResult<Self> {
        Ok(Self {
            inner: self.inner.to_units(parse_units(units)?),
        })
    }

    /// A copy on the uniform grid of `rate` Hz from the first timestamp to the last: a not-a-knot cubic spline
    /// through each run of measured samples of each coordinate; samples on the grid are kept as they are, times
    /// in a gap stay NaN (flag missing), interpolated samples are flagged filtered. No anti-alias filter.
    /// Raises `ValueError` for a rate that is not finite and positive or too high to hold.
    fn resample(&self, rate: f64) -> PyResult<Self> {
        Ok(Self {
            inner: skelfilt::ops::resample::resample(&self.inner, rate).map_err(value_error)?,
        })
    }

    /// Missing runs per point: a list of `(name, [(start, length, kind), ...])`.
    fn gaps(&self) -> Vec<(String, Vec<GapTuple>)> {
        self.inner
            .gaps()
            .into_iter()
            .map(|g| {
                let runs = g
                    .runs
                    .iter()
                    .map(|r| (r.start, r.len, format!("{:?}", r.kind).to_ascii_lowercase()))
                    .collect();
                (g.name, runs)
            })
            .collect()
    }

    fn __repr__(&self) -> String {
        let m = &self.inner;
        format!(
            "Motion(frames={}, points={}, rate={:?}, units={:?})",
            m.frames(),
            m.points(),
            m.effective_rate(),
            m.units().symbol()
        )
    }
}
