//! Motion file formats: TRC (read, write), C3D (read, write point data), CSV (read, write).
//!
//! [`read()`] and [`write()`] pick the format from the file extension ([`Format::from_path`]); the `read_*_with`
//! functions take format options; [`read_from`], [`read_trc_str`], [`read_c3d_bytes`] and [`read_csv_str`]
//! parse bytes already in memory (fuzzing, network, tests). Every failure is an [`IoError`] that names the
//! file, the position (line and field for text, byte offset and structure for C3D) and what was expected.
//! No reader panics or allocates more than the input justifies, whatever the bytes.
//!
//! # Missing samples
//! Missing is `NaN` in the returned [`Motion`] (and [`crate::Provenance::Missing`]):
//! - TRC and CSV: an empty field or `NaN` / `nan` (any case) is missing. An exact `(0, 0, 0)` point is kept as
//!   measured: a TRC point at the origin is a valid position, and TRC writers that mean "missing" write blanks
//!   or `NaN`.
//! - C3D: a negative residual word is missing (the C3D convention), and so, by default, is an exact `(0, 0, 0)`
//!   point ([`C3dOptions::zero_is_missing`]), which many C3D writers use for "not seen".
//! - MCAP (feature `mcap`, see [`read_mcap_bytes`]): a `NaN` coordinate is missing, as on the wire.

mod c3d;
mod c3d_write;
mod csv;
mod error;
#[cfg(feature = "mcap")]
mod mcap;
mod trc;
pub mod wire;

use std::path::Path;

pub use c3d::{C3dOptions, read_c3d_bytes};
pub use c3d_write::write_c3d_bytes;
pub use csv::{CsvOptions, read_csv_str, write_csv_string};
pub use error::IoError;
#[cfg(feature = "mcap")]
pub use mcap::{
    META_POINT_NAMES, META_RATE_HZ, META_UNITS, McapOptions, McapStream, RAW_TOPIC, read_mcap_bytes,
    read_mcap_streams, read_mcap_with, write_mcap, write_mcap_bytes,
};
pub use trc::{read_trc_str, write_trc_string};

use crate::Motion;

/// A motion file format. New formats (MCAP) are added as variants; match with a wildcard arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Format {
    /// `OpenSim` / Motion Analysis track row compressed text (`.trc`): read and write.
    Trc,
    /// C3D binary motion capture (`.c3d`): read and write point data ([`write_c3d_bytes`]).
    C3d,
    /// Comma-separated `Name:X,Name:Y,Name:Z` columns (`.csv`): read and write.
    Csv,
    /// MCAP recording of the daemon's frames (`.mcap`, feature `mcap`): read one stream; write raw frames and,
    /// for a refined motion, the refined channel with its provenance.
    Mcap,
}

impl Format {
    /// Every format, in declaration order.
    pub const ALL: [Self; 4] = [Self::Trc, Self::C3d, Self::Csv, Self::Mcap];

    /// The format for a file extension (without the dot, case-insensitive).
    pub fn from_extension(extension: &str) -> Option<Self> {
        match extension.to_ascii_lowercase().as_str() {
            "trc" => Some(Self::Trc),
            "c3d" => Some(Self::C3d),
            "csv" => Some(Self::Csv),
            #[cfg(feature = "mcap")]
            "mcap" => Some(Self::Mcap),
            _ => None,
        }
    }

    /// The format of a path, from its extension.
    pub fn from_path(path: &Path) -> Option<Self> {
        path.extension()
            .and_then(|e| e.to_str())
            .and_then(Self::from_extension)
    }

    /// The usual extension, without the dot.
    pub const fn extension(self) -> &'static str {
        match self {
            Self::Trc => "trc",
            Self::C3d => "c3d",
            Self::Csv => "csv",
            Self::Mcap => "mcap",
        }
    }

    /// `true` if [`write()`] supports the format.
    pub const fn can_write(self) -> bool {
        matches!(self, Self::Trc | Self::C3d | Self::Csv)
            || (cfg!(feature = "mcap") && matches!(self, Self::Mcap))
    }
}

#[cfg(feature = "mcap")]
const READABLE: &str = ".trc, .c3d, .csv or .mcap";
#[cfg(not(feature = "mcap"))]
const READABLE: &str = ".trc, .c3d or .csv";
#[cfg(feature = "mcap")]
const WRITABLE: &str = ".trc, .c3d, .csv or .mcap";
#[cfg(not(feature = "mcap"))]
const WRITABLE: &str = ".trc, .c3d or .csv";

fn unknown_format(path: &Path, expected: &'static str) -> IoError {
    IoError::UnknownFormat {
        path: path.to_path_buf(),
        extension: path
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default(),
        expected,
    }
}

fn format_of(path: &Path, writing: bool) -> Result<Format, IoError> {
    match Format::from_path(path) {
        Some(f) if !writing || f.can_write() => Ok(f),
        _ => Err(unknown_format(path, if writing { WRITABLE } else { READABLE })),
    }
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    std::fs::read(path).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })
}

/// Text content as UTF-8; invalid bytes are an error naming the line.
fn utf8<'a>(bytes: &'a [u8], name: &Path) -> Result<&'a str, IoError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line = good.split(|&b| b == b'\n').count();
        let column = good.len() - good.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1) + 1;
        IoError::Text {
            path: name.to_path_buf(),
            line,
            field: 0,
            expected: "UTF-8 text".to_owned(),
            found: format!("an invalid byte at column {column}"),
        }
    })
}

/// Reads a motion file, choosing the format from the extension, with default options.
///
/// # Errors
/// [`IoError`] if the file cannot be read, has an unknown extension, or is malformed.
pub fn read(path: impl AsRef<Path>) -> Result<Motion, IoError> {
    let path = path.as_ref();
    let format = format_of(path, false)?;
    let bytes = read_bytes(path)?;
    read_from(&bytes, format, path)
}

/// Parses the bytes of a motion file of a known format with default options; `name` is used in errors.
///
/// # Errors
/// [`IoError`] naming `name` and the position if the bytes are malformed.
pub fn read_from(bytes: &[u8], format: Format, name: impl AsRef<Path>) -> Result<Motion, IoError> {
    let name = name.as_ref();
    match format {
        Format::Trc => read_trc_str(utf8(bytes, name)?, name),
        Format::C3d => read_c3d_bytes(bytes, name, &C3dOptions::default()),
        Format::Csv => read_csv_str(utf8(bytes, name)?, name, &CsvOptions::default()),
        #[cfg(feature = "mcap")]
        Format::Mcap => read_mcap_bytes(bytes, name, &McapOptions::default()),
        #[cfg(not(feature = "mcap"))]
        Format::Mcap => Err(unknown_format(name, READABLE)),
    }
}

/// Writes a motion, choosing the format from the extension (`.trc`, `.c3d`, `.csv` or `.mcap`).
///
/// # Errors
/// [`IoError`] if the extension is not a writable format, the motion cannot be represented, or the file
/// cannot be written.
pub fn write(path: impl AsRef<Path>, motion: &Motion) -> Result<(), IoError> {
    let path = path.as_ref();
    let format = format_of(path, true)?;
    let bytes = match format {
        Format::Trc => write_trc_string(motion, path)?.into_bytes(),
        Format::Csv => write_csv_string(motion, path)?.into_bytes(),
        Format::C3d => write_c3d_bytes(motion, path)?,
        #[cfg(feature = "mcap")]
        Format::Mcap => write_mcap_bytes(motion, path)?,
        #[cfg(not(feature = "mcap"))]
        Format::Mcap => return Err(unknown_format(path, WRITABLE)),
    };
    std::fs::write(path, bytes).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a CSV file with explicit options (rate, units).
///
/// # Errors
/// [`IoError`] if the file cannot be read or is malformed.
pub fn read_csv_with(path: impl AsRef<Path>, options: &CsvOptions) -> Result<Motion, IoError> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    read_csv_str(utf8(&bytes, path)?, path, options)
}

/// Reads a C3D file with explicit options (model outputs, zero points).
///
/// # Errors
/// [`IoError`] if the file cannot be read or is malformed.
pub fn read_c3d_with(path: impl AsRef<Path>, options: &C3dOptions) -> Result<Motion, IoError> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    read_c3d_bytes(&bytes, path, options)
}
