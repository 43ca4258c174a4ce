//! The `Pipeline` class (offline `run`, online `update`) and the array functions the pipeline has no stage for.

use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods};
use std::sync::{Mutex, PoisonError};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use skelfilt::Units;
use skelfilt::ops::gapfill::{FillMethod, MaxGap, SplineSupport};
use skelfilt::ops::savgol::SavgolFilter;
use skelfilt::ops::segments::{FnSegmentFilter, SegmentOptions, filter_segments};
use skelfilt::pipeline::{OnlinePipeline, PRESETS, Pipeline, StageConfig, StreamLayout};

use crate::arrays::{value_error, with_f64};
use crate::layout::{Clock, StreamClock, choose, frames_channels, gather, to_motion};
use crate::motion::{PyMotion, parse_units};

/// Frames wider than this many values release the GIL in `update`; narrower ones finish faster than the
/// release and re-acquisition take.
const DETACH_UPDATE_VALUES: usize = 96;

/// The online state of a [`PyPipeline`]: built for the first frame's size.
struct Online {
    pipeline: OnlinePipeline,
    /// Values per frame the caller gives.
    values: usize,
    /// The frame padded to whole points.
    frame: Vec<f64>,
    /// Timestamps of frames given without one.
    clock: StreamClock,
}

/// A pipeline of stages from a TOML config or a preset, run offline over a whole recording (`run`) or online
/// frame by frame (`update`).
#[pyclass(name = "Pipeline", module = "skelfilt")]
pub struct PyPipeline {
    inner: Pipeline,
    rate: Option<f64>,
    names: Option<Vec<String>>,
    units: Units,
    /// Behind a mutex only to be `Sync` (pyo3 needs it); `&mut self` reaches it without locking.
    online: Mutex<Option<Online>>,
}

impl PyPipeline {
    fn with_stream(
        inner: Pipeline,
        rate: Option<f64>,
        names: Option<Vec<String>>,
        units: &str,
    ) -> PyResult<Self> {
        if let Some(r) = rate
            && !(r.is_finite() && r > 0.0)
        {
            return Err(PyValueError::new_err(format!(
                "rate must be finite and positive, got {r}"
            )));
        }
        Ok(Self {
            inner,
            rate,
            names,
            units: parse_units(units)?,
            online: Mutex::new(None),
        })
    }

    fn is_lowrank(&self) -> bool {
        self.inner
            .config()
            .stages
            .iter()
            // Stages that factor the recording as one matrix (or a learned model of it): their input is packed,
            // never spread.
            .any(|s| {
                let kind = s.config.kind();
                StageConfig::LOWRANK_KINDS.contains(&kind) || StageConfig::LEARNED_KINDS.contains(&kind)
            })
    }

    /// Builds the online pipeline for frames shaped `shape`.
    fn start(&self, shape: &[usize], values: usize) -> PyResult<Online> {
        let rate = self.rate.ok_or_else(|| {
            PyValueError::new_err(
                "Pipeline.update needs the stream's rate: give rate= to from_toml or preset",
            )
        })?;
        let points = match shape {
            [j, 3] => *j,
            _ => values.div_ceil(3),
        };
        let names = match &self.names {
            Some(n) if n.len() == points => n.clone(),
            Some(n) => {
                return Err(PyValueError::new_err(format!(
                    "frame of {points} points, but {} names were given",
                    n.len()
                )));
            }
            None => (0..points).map(|i| format!("p{i}")).collect(),
        };
        let layout = StreamLayout::new(names, rate, self.units);
        let pipeline = self.inner.online(&layout).map_err(value_error)?;
        Ok(Online {
            pipeline,
            values,
            frame: vec![0.0; points * 3],
            clock: StreamClock::new(rate),
        })
    }
}

/// An array of `values` shaped `shape`.
fn shaped<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    values.into_pyarray(py).reshape(shape.to_vec())
}

/// `values` or `(values, flags)`.
fn result<'py>(
    py: Python<'py>,
    values: Bound<'py, PyArrayDyn<f64>>,
    flags: Bound<'py, PyArrayDyn<u8>>,
    return_flags: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if return_flags {
        Ok(PyTuple::new(py, [values.into_any(), flags.into_any()])?.into_any())
    } else {
        Ok(values.into_any())
    }
}

#[pymethods]
impl PyPipeline {
    /// A pipeline from TOML text (`[[stage]]` tables). `rate` (Hz), `names` and `units` describe the stream for
    /// `update`; `run` takes them from the recording.
    #[staticmethod]
    #[pyo3(signature = (text, *, rate=None, names=None, units="m"))]
    fn from_toml(text: &str, rate: Option<f64>, names: Option<Vec<String>>, units: &str) -> PyResult<Self> {
        let inner = Pipeline::from_toml(text).map_err(value_error)?;
        Self::with_stream(inner, rate, names, units)
    }

    /// A named preset (see `presets()`).
    #[staticmethod]
    #[pyo3(signature = (name, *, rate=None, names=None, units="m"))]
    fn preset(name: &str, rate: Option<f64>, names: Option<Vec<String>>, units: &str) -> PyResult<Self> {
        let inner = Pipeline::preset(name).map_err(value_error)?;
        Self::with_stream(inner, rate, names, units)
    }

    /// The presets as `(name, summary)` pairs.
    #[staticmethod]
    fn presets() -> Vec<(&'static str, &'static str)> {
        PRESETS.iter().map(|p| (p.name, p.summary)).collect()
    }

    /// The pipeline's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_owned()
    }

    /// The stage kinds, in order.
    #[getter]
    fn kinds(&self) -> Vec<&'static str> {
        self.inner
            .config()
            .stages
            .iter()
            .map(|s| s.config.kind())
            .collect()
    }

    /// Frames of look-ahead the pipeline needs online (0 for causal pipelines), `None` if a stage needs the
    /// whole recording.
    #[getter]
    fn lookahead(&self) -> Option<usize> {
        self.inner.lookahead_frames()
    }

    /// Frames whose timestamp did not advance since the online pipeline started.
    #[getter]
    fn stale_timestamps(&self) -> u64 {
        self.online
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .as_ref()
            .map_or(0, |o| o.pipeline.stale_timestamps())
    }

    /// Runs the pipeline over a whole recording: a `Motion` gives a refined `Motion`; an array of shape
    /// `(T,)`, `(T, D)` or `(T, J, 3)` gives an array of its shape (and uint8 flags with `return_flags=True`).
    /// Arrays need `rate` (Hz, default the pipeline's) or `timestamps` (int64 ns).
    #[pyo3(signature = (x, *, rate=None, timestamps=None, return_flags=false))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        rate: Option<f64>,
        timestamps: Option<Vec<i64>>,
        return_flags: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        if let Ok(m) = x.cast::<PyMotion>() {
            if rate.is_some() || timestamps.is_some() || return_flags {
                return Err(PyValueError::new_err(
                    "Pipeline.run(motion): the Motion carries its rate, timestamps and provenance; \
                     rate=, timestamps= and return_flags= are for arrays",
                ));
            }
            let motion = m.borrow();
            let inner = &motion.inner;
            let pipeline = &self.inner;
            let refined = py.detach(|| pipeline.run_offline(inner)).map_err(value_error)?;
            return Ok(Bound::new(
                py,
                PyMotion {
                    inner: refined.motion,
                },
            )?
            .into_any());
        }
        let clock = Clock {
            rate: rate.or(self.rate),
            timestamps,
        };
        let lowrank = self.is_lowrank();
        let (names, units, pipeline) = (self.names.as_deref(), self.units, &self.inner);
        with_f64(x, "x", |shape, data| {
            let (frames, channels, skeleton) = frames_channels(shape, "x")?;
            let (values, flags) = py.detach(|| {
                let layout = choose(skeleton, channels, data, lowrank);
                let motion = to_motion(&layout, frames, channels, data, &clock, names, units)?;
                let refined = pipeline.run_offline(&motion).map_err(value_error)?;
                let codes: Vec<u8> = refined.motion.provenance().iter().map(|p| p.code()).collect();
                PyResult::Ok((
                    gather(&layout, frames, channels, refined.motion.positions()),
                    gather(&layout, frames, channels, &codes),
                ))
            })?;
            result(
                py,
                shaped(py, values, shape)?,
                shaped(py, flags, shape)?,
                return_flags,
            )
        })
    }

    /// Feeds one frame (any shape; `(J, 3)` for a skeleton, NaN = missing) taken at `t_ns` (int64 ns; default
    /// the previous timestamp plus one period of `rate`) and returns `(refined, flags)` shaped like the frame.
    /// The first frame fixes the frame size; `confidence` holds one value in `(0, 1]` per point.
    #[pyo3(signature = (frame, t_ns=None, *, confidence=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        t_ns: Option<i64>,
        confidence: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let confidence = confidence
            .map(|c| with_f64(c, "confidence", |_, values| Ok(values.to_vec())))
            .transpose()?;
        with_f64(frame, "frame", |shape, data| {
            let started = match self.online.get_mut().unwrap_or_else(PoisonError::into_inner) {
                Some(_) => None,
                None => Some(self.start(shape, data.len())?),
            };
            let slot = self.online.get_mut().unwrap_or_else(PoisonError::into_inner);
            if let Some(o) = started {
                *slot = Some(o);
            }
            let Some(online) = slot.as_mut() else {
                unreachable!("started above")
            };
            if data.len() != online.values {
                return Err(PyValueError::new_err(format!(
                    "frame of {} values (shape {shape:?}), but the stream started with {} values per frame; \
                     call reset() to start a new stream",
                    data.len(),
                    online.values
                )));
            }
            let points = online.pipeline.points();
            if let Some(c) = &confidence
                && c.len() != points
            {
                return Err(PyValueError::new_err(format!(
                    "confidence: {} values for {points} points",
                    c.len()
                )));
            }
            let t = online.clock.next_t_ns(t_ns);
            online.frame[..data.len()].copy_from_slice(data);
            let step = |o: &mut Online| {
                let (values, flags) = o.pipeline.update(t, &o.frame, confidence.as_deref());
                let values = values[..o.values].to_vec();
                let flags: Vec<u8> = flags[..o.values].iter().map(|p| p.code()).collect();
                (values, flags)
            };
            let (values, flags) = if data.len() > DETACH_UPDATE_VALUES {
                py.detach(|| step(online))
            } else {
                step(online)
            };
            PyTuple::new(
                py,
                [
                    shaped(py, values, shape)?.into_any(),
                    shaped(py, flags, shape)?.into_any(),
                ],
            )
        })
    }

    /// Forgets the stream: the next `update` starts a fresh online pipeline (any frame size).
    fn reset(&mut self) {
        *self.online.get_mut().unwrap_or_else(PoisonError::into_inner) = None;
    }

    fn __repr__(&self) -> String {
        let lookahead = self
            .lookahead()
            .map_or_else(|| "None".to_owned(), |n| n.to_string());
        format!(
            "Pipeline(name={:?}, kinds={:?}, lookahead={lookahead})",
            self.inner.name(),
            self.kinds()
        )
    }
}

/// Centred Savitzky-Golay derivative `deriv` (or value, `deriv = 0`) of each channel, `scipy.signal.savgol_filter`
/// with `mode='interp'` and `delta = 1 / fs`, over each segment of the data: gaps up to `max_gap` frames are
/// filled (cubic) first and longer ones split the channel, as the pipeline's centred `savgol` stage does.
///
/// # Errors
/// `ValueError` for a bad window, order or shape.
#[pyfunction]
#[pyo3(signature = (x, *, window, polyorder, deriv, fs, max_gap))]
pub fn _savgol_segments<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    window: usize,
    polyorder: usize,
    deriv: usize,
    fs: f64,
    max_gap: usize,
) -> PyResult<Bound<'py, PyTuple>> {
    let filter = SavgolFilter::new(window, polyorder, deriv, 1.0 / fs).map_err(value_error)?;
    with_f64(x, "x", |shape, data| {
        let (frames, channels, skeleton) = frames_channels(shape, "x")?;
        let (values, flags) = py.detach(|| {
            let layout = choose(skeleton, channels, data, false);
            let clock = Clock {
                rate: Some(fs),
                timestamps: None,
            };
            let mut motion = to_motion(&layout, frames, channels, data, &clock, None, Units::M)?;
            let options = SegmentOptions {
                max_gap: MaxGap::Frames(max_gap),
                method: FillMethod::CubicNotAKnot,
                support: SplineSupport::AllValid,
            };
            let seg = FnSegmentFilter::new(filter.window(), |x: &[f64], _dt: f64| filter.apply(x));
            filter_segments(&mut motion, &options, &seg).map_err(value_error)?;
            let codes: Vec<u8> = motion.provenance().iter().map(|p| p.code()).collect();
            PyResult::Ok((
                gather(&layout, frames, channels, motion.positions()),
                gather(&layout, frames, channels, &codes),
            ))
        })?;
        PyTuple::new(
            py,
            [
                shaped(py, values, shape)?.into_any(),
                shaped(py, flags, shape)?.into_any(),
            ],
        )
    })
}
