//! Parameter validation errors shared by every filter.

use core::fmt;

/// A filter parameter failed validation in a `Params::new` call.
///
/// Validation happens once, at construction; after that the hot path cannot fail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamError {
    /// A parameter must be finite and strictly positive.
    NotPositive {
        /// The parameter's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A parameter lies outside its allowed closed range.
    OutOfRange {
        /// The parameter's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// An integer parameter (window length, order, ...) is not allowed.
    BadInteger {
        /// The parameter's name.
        name: &'static str,
        /// The rejected value.
        value: usize,
        /// What the parameter must satisfy.
        rule: &'static str,
    },
    /// A parameter is not finite.
    NotFinite {
        /// The parameter's name.
        name: &'static str,
    },
    /// A parameter breaks a rule that is not a plain range (or that involves another parameter).
    Rule {
        /// The parameter's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// What the parameter must satisfy.
        rule: &'static str,
    },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NotPositive { name, value } => {
                write!(f, "parameter `{name}` must be finite and > 0, got {value}")
            }
            Self::OutOfRange {
                name,
                value,
                min,
                max,
            } => {
                write!(f, "parameter `{name}` must lie in [{min}, {max}], got {value}")
            }
            Self::BadInteger { name, value, rule } => {
                write!(f, "parameter `{name}` = {value} is not allowed: {rule}")
            }
            Self::NotFinite { name } => write!(f, "parameter `{name}` must be finite"),
            Self::Rule { name, value, rule } => {
                write!(f, "parameter `{name}` = {value} is not allowed: {rule}")
            }
        }
    }
}

impl core::error::Error for ParamError {}

impl ParamError {
    /// Checks that `value` is finite and strictly positive.
    ///
    /// # Errors
    /// [`ParamError::NotPositive`] otherwise.
    pub fn check_positive(name: &'static str, value: f64) -> Result<f64, Self> {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(Self::NotPositive { name, value })
        }
    }

    /// Checks that `value` lies in `[min, max]`.
    ///
    /// # Errors
    /// [`ParamError::OutOfRange`] otherwise (also for `NaN`).
    pub fn check_range(name: &'static str, value: f64, min: f64, max: f64) -> Result<f64, Self> {
        if value >= min && value <= max {
            Ok(value)
        } else {
            Err(Self::OutOfRange {
                name,
                value,
                min,
                max,
            })
        }
    }

    /// Checks that `value` is finite.
    ///
    /// # Errors
    /// [`ParamError::NotFinite`] otherwise.
    pub fn check_finite(name: &'static str, value: f64) -> Result<f64, Self> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(Self::NotFinite { name })
        }
    }
}
