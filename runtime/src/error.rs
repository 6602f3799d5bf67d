//! One error type for the runtime. Every variant names what went wrong and where
//! (file, tensor, shape), because users meet these when they bring their own weights.
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(
        "no Vulkan adapter found. Install a Vulkan driver for your GPU; on a headless Linux machine \
         `apt-get install mesa-vulkan-drivers` gives lavapipe, a CPU Vulkan driver"
    )]
    NoAdapter,
    #[error("no adapter matches {wanted:?}; available: {available}")]
    NoMatchingAdapter { wanted: String, available: String },
    #[error("could not open a device on {adapter}: {reason}")]
    Device { adapter: String, reason: String },
    #[error("{path}: {reason}")]
    File { path: PathBuf, reason: String },
    #[error("{path}: tensor `{name}` is missing")]
    MissingTensor { path: PathBuf, name: String },
    #[error("{path}: tensor `{name}` has shape {actual:?}, expected {expected:?}")]
    ShapeMismatch { path: PathBuf, name: String, expected: Vec<usize>, actual: Vec<usize> },
    #[error("{path}: tensor `{name}` has dtype {dtype}; supported: F32, F16, BF16 (F64 for references)")]
    UnsupportedDtype { path: PathBuf, name: String, dtype: String },
    #[error(
        "a tensor of {bytes} bytes exceeds this adapter's largest storage binding ({limit} bytes); \
         use a smaller batch or input size"
    )]
    LimitExceeded { bytes: u64, limit: u64 },
    #[error("{0}")]
    Invalid(String),
    #[error("GPU error: {0}")]
    Gpu(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(msg.into())
    }
}
