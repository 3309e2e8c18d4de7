//! Errors returned before or instead of a solve: bad options and malformed problems.
//!
//! Everything that can go wrong *during* a solve is reported through
//! [`Status`](crate::Status) instead.

use std::fmt;

/// A bad option or a malformed problem.
#[derive(Debug, Clone, PartialEq)]
pub enum SqpError {
    /// The option name is not known.
    UnknownOption {
        /// The name given.
        name: String,
        /// The names accepted.
        allowed: &'static [&'static str],
    },
    /// The option exists but the value is not allowed.
    InvalidOption {
        /// The option.
        name: &'static str,
        /// The value given, as text.
        value: String,
        /// A description of the allowed values.
        allowed: &'static str,
    },
    /// The NLP's dimensions, bounds or sparsity structure are inconsistent.
    InvalidProblem(String),
}

impl fmt::Display for SqpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SqpError::UnknownOption { name, allowed } => write!(
                f,
                "sqp: unknown option '{name}'; allowed: {}",
                allowed.join(", ")
            ),
            SqpError::InvalidOption {
                name,
                value,
                allowed,
            } => write!(
                f,
                "sqp: invalid value {value} for option '{name}'; allowed: {allowed}"
            ),
            SqpError::InvalidProblem(msg) => write!(f, "sqp: invalid problem: {msg}"),
        }
    }
}

impl std::error::Error for SqpError {}
