//! One error type for the CPU layer, so every failure names the file, field or
//! keypoint at fault instead of panicking.
use std::path::PathBuf;

/// Errors raised by the HPPS CPU layer.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file at fault.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An output file exists and `--force` was not given.
    #[error("{path} already exists; pass --force to overwrite it")]
    Exists {
        /// The existing file.
        path: PathBuf,
    },
    /// A file could be read but not parsed (TOML/JSON syntax or a wrong type).
    #[error("{path}: {msg}")]
    Parse {
        /// The file at fault.
        path: PathBuf,
        /// What is wrong (the parser's message or a check's).
        msg: String,
    },
    /// A value is outside its valid range; `field` names it (e.g. `camera.fx`).
    #[error("invalid {field}: {msg}")]
    Invalid {
        /// Which value, by its key in the input (`mount.height`).
        field: String,
        /// What is wrong with it.
        msg: String,
    },
    /// A PNG could not be encoded.
    #[error("{path}: cannot write image: {msg}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The encoder's message.
        msg: String,
    },
}

/// Result alias used across the crate.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Shorthand for an [`Error::Invalid`].
    pub fn invalid(field: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Invalid { field: field.into(), msg: msg.into() }
    }
}

/// Reads a whole text file, naming it on failure.
pub fn read_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

/// Writes a text file atomically, naming it on failure. Refuses to replace an existing
/// file unless `force` is set, so a user's file is never overwritten silently.
pub fn write_text(path: &std::path::Path, text: &str, force: bool) -> Result<()> {
    crate::output::write_bytes(path, text.as_bytes(), force)
}

/// Fails unless `v` is finite, naming the field.
pub fn check_finite(field: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(field, format!("must be a finite number, got {v}")))
    }
}
