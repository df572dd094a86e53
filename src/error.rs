//! The crate's one error type, split by who is at fault (after image-rs): the caller (a bad
//! parameter), the data (malformed, unsupported or too large input), or the environment (a
//! file or stream that failed, its operating-system error kept as the source).

use std::fmt;
use std::sync::Arc;

/// Everything that can go wrong in radar-ism. Each variant says what was expected and what came.
#[derive(Debug, Clone, thiserror::Error)]
pub enum Error {
    /// The caller's fault: a parameter (config field, argument) is out of its valid range.
    #[error("invalid {name}: expected {expected}, got {got}")]
    InvalidParameter {
        /// Name of the parameter, as the caller spells it (`azimuths`, `cfar.pfa`, ...).
        name: String,
        /// What a valid value looks like.
        expected: String,
        /// What came.
        got: String,
    },
    /// The data's fault: input is malformed (wrong length, NaN, a corrupt file).
    #[error("invalid data: {0}")]
    InvalidData(String),
    /// The data's fault: well formed but not supported (a 16-bit PNG, another architecture).
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// The data's fault: a size or count exceeds what we allow, so that no input allocates
    /// without bound.
    #[error("limit exceeded: {0}")]
    Limit(String),
    /// The environment's fault: the compute device is missing or failed (no WebGPU adapter, a
    /// failed readback).
    #[error("device error: {0}")]
    Device(String),
    /// The environment's fault: reading or writing `context` (a path, a record) failed.
    #[error("i/o error: {context}: {source}")]
    Io {
        /// What was being read or written.
        context: String,
        /// The operating system's (or the record writer's) error.
        #[source]
        source: Arc<std::io::Error>,
    },
}

/// Who is at fault for an [`Error`]: what a program does about it differs (fix the call, fix
/// or skip the file, retry or fix the machine).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The caller passed a bad parameter.
    Caller,
    /// The input data is malformed, unsupported or too large.
    Data,
    /// A file or stream failed.
    Environment,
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

    /// An [`Error::Io`] about `context`, keeping `source`.
    pub fn io(context: impl fmt::Display, source: std::io::Error) -> Self {
        Error::Io { context: context.to_string(), source: Arc::new(source) }
    }

    /// An [`Error::Io`] from a library error that is not an `io::Error` (burn's recorder,
    /// npyz), its message kept as the source.
    pub fn io_other(context: impl fmt::Display, source: impl fmt::Display) -> Self {
        Self::io(context, std::io::Error::other(source.to_string()))
    }

    /// Who is at fault.
    pub fn fault(&self) -> Fault {
        match self {
            Error::InvalidParameter { .. } => Fault::Caller,
            Error::InvalidData(_) | Error::Unsupported(_) | Error::Limit(_) => Fault::Data,
            Error::Device(_) | Error::Io { .. } => Fault::Environment,
        }
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::io("a file or stream", e)
    }
}

/// The largest file [`read_file`] reads (512 MiB: a lidar sweep or a radar scan of any dataset
/// we read is a few MB).
pub const MAX_FILE_BYTES: u64 = 512 << 20;

/// A regular file's bytes, with its path in the error (`std::fs::read`'s own error does not say
/// which file). What is not a regular file is refused before it is opened (a FIFO would block
/// the reader, `/dev/zero` never ends), and so is a file over [`MAX_FILE_BYTES`]; the read
/// stops there too, should the file grow meanwhile.
pub fn read_file(path: &std::path::Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path.display(), e))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() { "a folder" } else { "a device, FIFO or socket" };
        return Err(Error::param(path.display().to_string(), "a regular file", kind));
    }
    let too_large = |bytes: u64| {
        Error::Limit(format!(
            "{} has {bytes} bytes, expected at most {MAX_FILE_BYTES}",
            path.display()
        ))
    };
    if meta.len() > MAX_FILE_BYTES {
        return Err(too_large(meta.len()));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path.display(), e))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path.display(), e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_say_who_is_at_fault_and_keep_their_source() {
        assert_eq!(Error::param("pfa", "a value in (0, 1)", 2.0).fault(), Fault::Caller);
        assert_eq!(Error::data("scan[3] is NaN").fault(), Fault::Data);
        let missing =
            read_file(std::path::Path::new("/nonexistent/radar-ism/scan.png")).unwrap_err();
        assert_eq!(missing.fault(), Fault::Environment);
        let text = missing.to_string();
        assert!(text.contains("/nonexistent/radar-ism/scan.png"), "{text}");
        let folder = read_file(&std::env::temp_dir()).unwrap_err().to_string();
        assert!(folder.contains("expected a regular file, got a folder"), "{folder}");
        #[cfg(unix)]
        {
            let fifo = read_file(std::path::Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(fifo.contains("a device, FIFO or socket"), "{fifo}");
        }
        let source = std::error::Error::source(&missing).expect("the OS error is kept");
        assert_eq!(
            source.downcast_ref::<Arc<std::io::Error>>().map(|e| e.kind()),
            Some(std::io::ErrorKind::NotFound)
        );
    }
}
