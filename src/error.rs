//! The crate's one error type, split by who is at fault (after image-rs): a caller's bad
//! parameter, bad input data, something unsupported, a resource limit, or I/O.

use std::fmt;

/// Everything that can go wrong in radar-ism. Each variant says what was expected and what came.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A parameter (config field, argument) is out of its valid range.
    InvalidParameter {
        /// Name of the parameter, as the caller spells it (`azimuths`, `cfar.pfa`, ...).
        name: String,
        /// What a valid value looks like.
        expected: String,
        /// What came.
        got: String,
    },
    /// Input data is malformed: wrong length, NaN, a corrupt file.
    InvalidData(String),
    /// The input is well formed but not supported (a 16-bit PNG, another architecture).
    Unsupported(String),
    /// A size or count exceeds what we allow, so that no input allocates without bound.
    Limit(String),
    /// File system or stream error.
    Io(String),
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn param(
        name: impl Into<String>,
        expected: impl Into<String>,
        got: impl fmt::Display,
    ) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// Shorthand for [`Error::InvalidData`].
    pub fn data(message: impl Into<String>) -> Self {
        Error::InvalidData(message.into())
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, expected, got } => {
                write!(f, "invalid {name}: expected {expected}, got {got}")
            }
            Error::InvalidData(m) => write!(f, "invalid data: {m}"),
            Error::Unsupported(m) => write!(f, "unsupported: {m}"),
            Error::Limit(m) => write!(f, "limit exceeded: {m}"),
            Error::Io(m) => write!(f, "i/o error: {m}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// A file's bytes, with its path in the error (`std::fs::read`'s own error does not say which
/// file).
pub fn read_file(path: &std::path::Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

/// `Result` with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Checks that every value of `values` is finite, naming the first offender.
pub fn ensure_finite(name: &str, values: &[f32]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => {
            Err(Error::data(format!("{name}[{i}] is {}, expected a finite number", values[i])))
        }
    }
}

/// Checks that a buffer has the length its shape implies.
pub fn ensure_len(name: &str, len: usize, expected: usize, shape: &str) -> Result<()> {
    if len == expected {
        Ok(())
    } else {
        Err(Error::data(format!("{name} has {len} values, expected {expected} ({shape})")))
    }
}
