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
use skelfilt::filters::{ButterworthParams, FrameGrid, GapPolicy, GapState, GridStep, SosCoefficients};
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

/// The causal Butterworth of `ButterworthSos` over every channel of a frame, stepped a frame at a time: one
/// shared [`FrameGrid`] (every channel sees the same timestamps) and the section states laid out channel-major
/// per section, so that the common frame (every channel measured and running, one period on) is one
/// channel-parallel pass. Each channel follows `ButterworthSos::step` exactly (same operations, same gap and
/// restart rules): the Python tests compare it bit for bit with the pipeline's `ButterworthSos` bank.
///
/// ```text
/// per section s, channel c:  y = b0 x + z0;  z0 = b1 x - a1 y + z1;  z1 = b2 x - a2 y;  x = y
/// (scipy's sosfilt, transposed direct form II; start z = sosfilt_zi(sos) * x0 at the first measurement)
/// ```
#[derive(Debug, Clone)]
struct ButterworthFrames {
    coeffs: SosCoefficients,
    gap_policy: GapPolicy,
    grid: FrameGrid,
    /// `z0[s * channels + c]`, `z1[s * channels + c]`: the state of section `s` of channel `c`.
    z0: Vec<f64>,
    z1: Vec<f64>,
    primed: Vec<bool>,
    /// Channels not primed (a fast frame needs none).
    unprimed: usize,
    gaps: Vec<GapState>,
    /// The last output of every channel and its flag.
    last: Vec<f64>,
    last_flags: Vec<Provenance>,
}

impl ButterworthFrames {
    fn new(params: &ButterworthParams, channels: usize) -> Self {
        let coeffs = params.coefficients();
        let n = coeffs.len() * channels;
        Self {
            coeffs,
            gap_policy: params.gap_policy(),
            grid: FrameGrid::new(params.fs_hz()),
            z0: vec![0.0; n],
            z1: vec![0.0; n],
            primed: vec![false; channels],
            unprimed: channels,
            gaps: vec![GapState::new(); channels],
            last: vec![f64::NAN; channels],
            last_flags: vec![Provenance::Missing; channels],
        }
    }

    fn channels(&self) -> usize {
        self.primed.len()
    }

    /// One sample of channel `c` through the cascade (`SosCoefficients::step`).
    fn step_channel(&mut self, c: usize, x: f64) -> f64 {
        let n = self.channels();
        let mut v = x;
        for (k, s) in self.coeffs.sections().iter().enumerate() {
            let (a, b) = (&mut self.z0[k * n + c], &mut self.z1[k * n + c]);
            let y = s[0] * v + *a;
            *a = s[1] * v - s[4] * y + *b;
            *b = s[2] * v - s[5] * y;
            v = y;
        }
        v
    }

    /// Starts channel `c` in the steady state of `x0` (`SosState::steady`).
    fn prime(&mut self, c: usize, x0: f64) {
        let n = self.channels();
        for (k, u) in self.coeffs.steady_state_unit()[..self.coeffs.len()]
            .iter()
            .enumerate()
        {
            self.z0[k * n + c] = u[0] * x0;
            self.z1[k * n + c] = u[1] * x0;
        }
        if !self.primed[c] {
            self.primed[c] = true;
            self.unprimed -= 1;
        }
    }

    /// One missing frame of channel `c`: bridge it or give up (`ButterworthSos::bridge`).
    fn bridge(&mut self, c: usize) -> bool {
        if !self.primed[c] {
            (self.last[c], self.last_flags[c]) = (f64::NAN, Provenance::Missing);
            return false;
        }
        if self.gaps[c].missing(self.gap_policy) {
            let y = self.step_channel(c, self.last[c]);
            (self.last[c], self.last_flags[c]) = (y, Provenance::Predicted);
            true
        } else {
            self.primed[c] = false;
            self.unprimed += 1;
            (self.last[c], self.last_flags[c]) = (f64::NAN, Provenance::Missing);
            false
        }
    }

    /// Steps every channel with the frame `input` taken at `t_ns`, leaving the outputs in `self.last` and
    /// `self.last_flags`.
    fn step(&mut self, t_ns: i64, input: &[f64]) {
        let n = self.channels();
        match self.grid.advance(t_ns) {
            GridStep::Stale => return,
            GridStep::First => {}
            GridStep::Advance { skipped } => {
                for c in 0..n {
                    for _ in 0..skipped {
                        if !self.bridge(c) {
                            break;
                        }
                    }
                }
            }
        }
        if n == 0 {
            return;
        }
        if self.unprimed == 0 && input.iter().all(|v| v.is_finite()) {
            // The common frame: every channel measured and running, all channels side by side.
            self.gaps.fill(GapState::new());
            self.last_flags.fill(Provenance::Filtered);
            self.last.copy_from_slice(input);
            for ((s, za), zb) in self
                .coeffs
                .sections()
                .iter()
                .zip(self.z0.chunks_exact_mut(n))
                .zip(self.z1.chunks_exact_mut(n))
            {
                for ((v, a), b) in self.last.iter_mut().zip(za.iter_mut()).zip(zb.iter_mut()) {
                    let x = *v;
                    let y = s[0] * x + *a;
                    *a = s[1] * x - s[4] * y + *b;
                    *b = s[2] * x - s[5] * y;
                    *v = y;
                }
            }
            return;
        }
        for (c, &x) in input.iter().enumerate() {
            if x.is_finite() {
                self.gaps[c].measured();
                if !self.primed[c] {
                    self.prime(c, x);
                }
                let y = self.step_channel(c, x);
                (self.last[c], self.last_flags[c]) = (y, Provenance::Filtered);
            } else {
                self.bridge(c);
            }
        }
    }
}

/// The state of a stream: built for the first frame.
struct Stream {
    filter: ButterworthFrames,
    /// Shape of the last frame (outputs are shaped like it).
    shape: Vec<usize>,
    /// The frame, copied (so that `out` may be the input array itself).
    input: Vec<f64>,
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
            filter: ButterworthFrames::new(&self.params, values),
            shape: shape.to_vec(),
            input: vec![0.0; values],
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
            stream.filter.step(t, &stream.input);
            dst.copy_from_slice(&stream.filter.last);
            o.clone()
        } else {
            let t = stream.clock.next_t_ns(t_ns);
            stream.filter.step(t, &stream.input);
            array_of(py, &stream.filter.last, &stream.shape)?.into_any()
        };
        let flags = if return_flags {
            for (c, f) in stream.codes.iter_mut().zip(&stream.filter.last_flags) {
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
        self.stream.as_ref().map_or(0, |s| s.filter.grid.stale())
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
