//! Lean paths of the array API: the online `Butterworth` object (one call per frame, nothing allocated on the
//! Rust side, the caller's output array filled in place) and the offline zero-phase Butterworth and
//! Savitzky-Golay calls on complete data, which skip the `Motion`, segment, gap-fill and report machinery of the
//! pipeline but compute the same values bit for bit (the pipeline stays the path for data with gaps).

use numpy::ndarray::{ArrayViewD, IxDyn};
use numpy::{PyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use skelfilt::Provenance;
use skelfilt::filters::butterworth::VecButterworthBank;
use skelfilt::filters::{ButterworthParams, GapPolicy};
use skelfilt::ops::savgol::SavgolFilter;
use skelfilt::ops::zero_phase::{FiltfiltFramesWorkspace, filtfilt_sos_frames_into, sosfiltfilt_padlen};

use crate::arrays::{value_error, with_f64};
use crate::layout::{StreamClock, frames_channels};

/// A new array of `shape` holding `values` (C order); `values.len()` is the product of `shape`.
fn array_of<'py, T: numpy::Element>(
    py: Python<'py>,
    values: &[T],
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let view = ArrayViewD::from_shape(IxDyn(shape), values).map_err(value_error)?;
    Ok(PyArray::from_array(py, &view))
}

/// `values` or `(values, flags)`.
fn with_flags<'py>(
    py: Python<'py>,
    values: Bound<'py, PyAny>,
    flags: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    match flags {
        Some(f) => Ok(PyTuple::new(py, [values, f])?.into_any()),
        None => Ok(values),
    }
}

/// The state of a stream: built for the first frame.
struct Stream {
    /// Every channel of the frame through one `ButterworthBank` (equal to the pipeline's per-channel
    /// `ButterworthSos` bit for bit: the Python tests compare them).
    filter: VecButterworthBank,
    /// Shape of the last frame (outputs are shaped like it).
    shape: Vec<usize>,
    /// The frame, copied (so that `out` may be the input array itself).
    input: Vec<f64>,
    /// The outputs when no `out=` is given, and the flags of every frame.
    output: Vec<f64>,
    flags: Vec<Provenance>,
    codes: Vec<u8>,
    clock: StreamClock,
}

/// Online causal Butterworth low-pass, one frame per `update` call: `scipy.signal.sosfilt` with carried state,
/// started in steady state on the first measurement of each channel, bridging gaps (`NaN`) of up to `max_gap`
/// frames (see `ButterworthSos`). The lean per-frame path: C-contiguous float64 frames are read without a
/// conversion, `out=` is filled in place, flags are built only with `return_flags=True`.
#[pyclass(name = "Butterworth", module = "skelfilt")]
pub struct PyButterworth {
    params: ButterworthParams,
    stream: Option<Stream>,
}

impl PyButterworth {
    fn start(&self, shape: &[usize], values: usize) -> Stream {
        Stream {
            filter: VecButterworthBank::new(self.params, values),
            shape: shape.to_vec(),
            input: vec![0.0; values],
            output: vec![f64::NAN; values],
            flags: vec![Provenance::Missing; values],
            codes: vec![0; values],
            clock: StreamClock::new(self.params.fs_hz()),
        }
    }
}

/// The caller's output array: a writeable C-contiguous float64 ndarray of the frame's shape.
fn check_out<'py>(out: &Bound<'py, PyAny>, shape: &[usize]) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let arr = out.cast::<PyArrayDyn<f64>>().map_err(|_| {
        PyTypeError::new_err(
            "Butterworth.update: out= must be a float64 numpy array (C-contiguous, writeable)",
        )
    })?;
    if arr.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "Butterworth.update: out= has shape {:?}, the frame {shape:?}",
            arr.shape()
        )));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(
            "Butterworth.update: out= must be C-contiguous",
        ));
    }
    Ok(arr.clone())
}

#[pymethods]
impl PyButterworth {
    /// A Butterworth low-pass of design `order` (1 to 8) at `cutoff` Hz for frames at `fs` Hz; gaps up to
    /// `max_gap` frames (default 10) are bridged, longer ones restart the filter.
    #[new]
    #[pyo3(signature = (*, fs, cutoff, order=4, max_gap=None))]
    fn new(fs: f64, cutoff: f64, order: usize, max_gap: Option<u32>) -> PyResult<Self> {
        let gap = max_gap.map_or(GapPolicy::DEFAULT, GapPolicy::new);
        let params = ButterworthParams::new(order, cutoff, fs)
            .map_err(|e| PyValueError::new_err(format!("Butterworth: {e}")))?
            .with_gap_policy(gap);
        Ok(Self { params, stream: None })
    }

    /// Filters one frame (any shape, its size fixed by the first call; `NaN` = missing) taken at `t_ns`
    /// (int64 ns; default one period after the previous frame). Returns the filtered frame: `out` itself when
    /// given (a float64 C-contiguous array of the frame's shape, which may be `frame`), else a new array;
    /// `(values, flags)` with `return_flags=True` (uint8 provenance codes).
    #[pyo3(signature = (frame, t_ns=None, *, out=None, return_flags=false))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        t_ns: Option<i64>,
        out: Option<&Bound<'py, PyAny>>,
        return_flags: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        with_f64(frame, "frame", |shape, data| {
            if self.stream.is_none() {
                self.stream = Some(self.start(shape, data.len()));
            }
            let Some(stream) = self.stream.as_mut() else {
                unreachable!("started above")
            };
            if data.len() != stream.input.len() {
                return Err(PyValueError::new_err(format!(
                    "Butterworth.update: frame of {} values (shape {shape:?}), but the stream started with {} \
                     values per frame; call reset() to start a new stream",
                    data.len(),
                    stream.input.len()
                )));
            }
            if stream.shape != shape {
                stream.shape = shape.to_vec();
            }
            stream.input.copy_from_slice(data);
            Ok(())
        })?;
        let Some(stream) = self.stream.as_mut() else {
            unreachable!("started by the frame above")
        };
        let values = if let Some(o) = out {
            let arr = check_out(o, &stream.shape)?;
            let mut rw = arr.try_readwrite().map_err(|e| {
                PyValueError::new_err(format!("Butterworth.update: out= is not writeable: {e}"))
            })?;
            let dst = rw.as_slice_mut().map_err(value_error)?;
            let t = stream.clock.next_t_ns(t_ns);
            stream.filter.step_frame(t, &stream.input, dst, &mut stream.flags);
            o.clone()
        } else {
            let t = stream.clock.next_t_ns(t_ns);
            stream
                .filter
                .step_frame(t, &stream.input, &mut stream.output, &mut stream.flags);
            array_of(py, &stream.output, &stream.shape)?.into_any()
        };
        let flags = if return_flags {
            for (c, f) in stream.codes.iter_mut().zip(&stream.flags) {
                *c = f.code();
            }
            Some(array_of(py, &stream.codes, &stream.shape)?.into_any())
        } else {
            None
        };
        with_flags(py, values, flags)
    }

    /// Forgets the stream: the next `update` starts afresh (any frame size).
    fn reset(&mut self) {
        self.stream = None;
    }

    /// Frames whose timestamp did not advance since the stream started (such a frame returns the previous
    /// output).
    #[getter]
    fn stale_timestamps(&self) -> u64 {
        self.stream.as_ref().map_or(0, |s| s.filter.stale_timestamps())
    }

    fn __repr__(&self) -> String {
        let p = &self.params;
        format!(
            "Butterworth(fs={}, cutoff={}, order={}, max_gap={})",
            p.fs_hz(),
            p.cutoff_hz(),
            p.order(),
            p.gap_policy().max_gap
        )
    }
}

/// Values that came out non-finite become `NaN`, as the pipeline's segment filter writes them; their flag is
/// missing, every other sample's filtered.
fn finish<'py>(
    py: Python<'py>,
    mut values: Vec<f64>,
    shape: &[usize],
    return_flags: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let mut codes = Vec::new();
    if return_flags {
        codes.reserve(values.len());
    }
    for v in &mut values {
        let finite = v.is_finite();
        if !finite {
            *v = f64::NAN;
        }
        if return_flags {
            codes.push(
                if finite {
                    Provenance::Filtered
                } else {
                    Provenance::Missing
                }
                .code(),
            );
        }
    }
    let flags = if return_flags {
        Some(array_of(py, &codes, shape)?.into_any())
    } else {
        None
    };
    with_flags(py, array_of(py, &values, shape)?.into_any(), flags)
}

/// Zero-phase Butterworth (`scipy.signal.sosfiltfilt`) of a complete array of shape `(T,)`, `(T, D)` or
/// `(T, J, 3)`, all channels at once; `None` where the pipeline path must run instead (a non-finite sample, too
/// few frames, invalid parameters or shape: it handles gaps and reports errors).
#[pyfunction]
#[pyo3(signature = (x, *, fs, cutoff, order, return_flags=false))]
pub fn _butterworth_complete<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    fs: f64,
    cutoff: f64,
    order: usize,
    return_flags: bool,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    let Ok(params) = ButterworthParams::new(order, cutoff, fs) else {
        return Ok(None);
    };
    let sos = params.coefficients();
    with_f64(x, "x", |shape, data| {
        let Ok((frames, channels, _)) = frames_channels(shape, "x") else {
            return Ok(None);
        };
        if channels == 0 || frames <= sosfiltfilt_padlen(&sos) {
            return Ok(None);
        }
        let values = py.detach(|| {
            let mut out = vec![0.0; data.len()];
            let mut ws = FiltfiltFramesWorkspace::new(frames, channels, &sos);
            filtfilt_sos_frames_into(&sos, data, channels, &mut out, &mut ws)
                .ok()
                .map(|()| out)
        });
        values.map(|v| finish(py, v, shape, return_flags)).transpose()
    })
}

/// Centred Savitzky-Golay (`scipy.signal.savgol_filter(mode='interp')`, derivative `deriv` per `1 / fs`) of a
/// complete array, all channels at once; `None` where the pipeline path must run instead (a non-finite sample,
/// a window longer than the recording, invalid parameters or shape).
#[pyfunction]
#[pyo3(signature = (x, *, window, polyorder, deriv, fs, return_flags=false))]
pub fn _savgol_complete<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    window: usize,
    polyorder: usize,
    deriv: usize,
    fs: f64,
    return_flags: bool,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    let Ok(filter) = SavgolFilter::new(window, polyorder, deriv, 1.0 / fs) else {
        return Ok(None);
    };
    with_f64(x, "x", |shape, data| {
        let Ok((frames, channels, _)) = frames_channels(shape, "x") else {
            return Ok(None);
        };
        if channels == 0 || frames < window {
            return Ok(None);
        }
        let values = py.detach(|| {
            let mut out = vec![0.0; data.len()];
            filter
                .apply_frames_into(data, channels, &mut out)
                .ok()
                .map(|()| out)
        });
        values.map(|v| finish(py, v, shape, return_flags)).transpose()
    })
}
