//! `read` and `write`: TRC, C3D, CSV and MCAP files through `skelfilt::io`.

use std::path::PathBuf;

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use skelfilt::io::wire::FrameKind;
use skelfilt::io::{Format, McapOptions};

use crate::motion::PyMotion;

/// Reads a recording (TRC, C3D, CSV or MCAP, chosen by the extension) into a `Motion`.
///
/// For MCAP (`skelfilt record`, or `write` to `.mcap`), `stream` picks the stream id (default: the only one)
/// and `channel` the raw (default) or refined frames; other formats take neither.
///
/// # Errors
/// `OSError` with the library's message (file, line, field, MCAP message) if the file cannot be opened or
/// parsed; `ValueError` for a `channel` other than `"raw"` or `"refined"`, or a `stream` or refined `channel`
/// asked of a format without streams.
#[pyfunction]
#[pyo3(signature = (path, *, stream = None, channel = "raw"))]
#[expect(clippy::needless_pass_by_value, reason = "pyo3 extracts arguments by value")]
pub fn read(py: Python<'_>, path: PathBuf, stream: Option<u32>, channel: &str) -> PyResult<PyMotion> {
    let is_mcap = Format::from_path(&path) == Some(Format::Mcap);
    let result = if is_mcap {
        let channel = match channel {
            "raw" => FrameKind::Raw,
            "refined" => FrameKind::Refined,
            other => {
                return Err(PyValueError::new_err(format!(
                    "channel must be \"raw\" or \"refined\", got {other:?}"
                )));
            }
        };
        let options = McapOptions { stream, channel };
        py.detach(|| skelfilt::io::read_mcap_with(&path, &options))
    } else {
        if stream.is_some() || channel != "raw" {
            return Err(PyValueError::new_err(format!(
                "stream and channel apply to .mcap files, not {}",
                path.display()
            )));
        }
        py.detach(|| skelfilt::io::read(&path))
    };
    result
        .map(|inner| PyMotion { inner })
        .map_err(|e| PyOSError::new_err(e.to_string()))
}

/// Writes a `Motion` to a file (TRC, C3D, CSV or MCAP, chosen by the extension). MCAP holds raw frames of
/// stream 0 and, when the motion's provenance says more than its values (a refined motion), refined frames
/// that `read(path, channel="refined")` gives back with that provenance.
///
/// # Errors
/// `OSError` with the library's message if the format is unknown or the file cannot be written.
#[pyfunction]
#[expect(clippy::needless_pass_by_value, reason = "pyo3 extracts arguments by value")]
pub fn write(py: Python<'_>, path: PathBuf, motion: PyRef<'_, PyMotion>) -> PyResult<()> {
    let inner = &motion.inner;
    py.detach(|| skelfilt::io::write(&path, inner))
        .map_err(|e| PyOSError::new_err(e.to_string()))
}
