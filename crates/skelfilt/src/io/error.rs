//! The one error type of every reader and writer in [`crate::io`].

use std::path::PathBuf;

use crate::MotionError;

/// A file could not be read or written. Every variant names the file (the path, or the name given to a
/// byte reader such as [`crate::io::read_trc_str`]) and, for malformed content, the position and what was
/// expected there.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system refused to open, read or write the file.
    #[error("{}: {source}", path.display())]
    Os {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file name does not say which format it is in.
    #[error("{}: unknown format `{extension}`, expected {expected}", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// The extension found (empty when there is none).
        extension: String,
        /// The formats this operation supports.
        expected: &'static str,
    },
    /// Malformed text (TRC, CSV): `line` and `field` are 1-based; `field` 0 means the whole line.
    #[error("{}:{line}: field {field}: expected {expected}, found {found}", path.display())]
    Text {
        /// The file.
        path: PathBuf,
        /// Line number, from 1.
        line: usize,
        /// Field number within the line, from 1 (0: the line as a whole).
        field: usize,
        /// What the reader expected there.
        expected: String,
        /// What it found (quoted text, or a description such as "end of file").
        found: String,
    },
    /// Malformed binary data (C3D): `offset` is the byte offset from the start of the file, `location` the
    /// structure being read (`"header"`, `"parameter POINT:SCALE"`, `"frame 12"`).
    #[error("{}: byte {offset} ({location}): expected {expected}, found {found}", path.display())]
    Binary {
        /// The file.
        path: PathBuf,
        /// Byte offset from the start of the file.
        offset: u64,
        /// The structure being read.
        location: String,
        /// What the reader expected there.
        expected: String,
        /// What it found.
        found: String,
    },
    /// The content parsed but does not make a valid [`crate::Motion`] (for example a zero frame rate).
    #[error("{}: {source}", path.display())]
    Motion {
        /// The file.
        path: PathBuf,
        /// What is inconsistent.
        source: MotionError,
    },
    /// Malformed MCAP recording: the container, or one message (`message` its 0-based index in file order;
    /// `location` names it with its channel and log time).
    #[error("{}: {location}: expected {expected}, found {found}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Index of the offending message in file order, when the error is about one.
        message: Option<usize>,
        /// Where: `"MCAP container"`, `"message 12 (channel skelfilt/raw, log time 1000 ns)"`, ...
        location: String,
        /// What the reader expected there.
        expected: String,
        /// What it found.
        found: String,
    },
    /// The motion cannot be written in this format (for example a point name holding a tab in TRC).
    #[error("{}: cannot write: {reason}", path.display())]
    Unwritable {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

impl IoError {
    /// The file the error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            Self::Os { path, .. }
            | Self::UnknownFormat { path, .. }
            | Self::Text { path, .. }
            | Self::Binary { path, .. }
            | Self::Motion { path, .. }
            | Self::Mcap { path, .. }
            | Self::Unwritable { path, .. } => path,
        }
    }
}
