//! Python bindings of skelfilt: thin `#[pyfunction]`s over the pure-Rust functions of `crates/skelfilt`.
//!
//! Arrays come in as float64 (converted once if they are not), time on axis 0; C-contiguous float64 input is
//! borrowed without a copy. Results are moved out with `into_pyarray`. The GIL is released while Rust works
//! on the data (`py.detach`). Rust errors become `ValueError` (parameters, shapes) or `OSError` (files).

mod arrays;
mod fast;
mod io;
mod layout;
mod lowrank;
mod motion;
mod noise_metrics;
mod pipeline;

use pyo3::prelude::*;

/// The compiled core of the `skelfilt` Python package.
#[pymodule]
fn _skelfilt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<motion::PyMotion>()?;
    m.add_class::<pipeline::PyPipeline>()?;
    m.add_class::<fast::PyButterworth>()?;
    m.add_function(wrap_pyfunction!(io::read, m)?)?;
    m.add_function(wrap_pyfunction!(io::write, m)?)?;
    m.add_function(wrap_pyfunction!(pipeline::_savgol_segments, m)?)?;
    m.add_function(wrap_pyfunction!(fast::_butterworth_complete, m)?)?;
    m.add_function(wrap_pyfunction!(fast::_savgol_complete, m)?)?;
    m.add_function(wrap_pyfunction!(lowrank::_streaming_lowrank, m)?)?;
    noise_metrics::register(m)?;
    Ok(())
}
