//! One error type for the runtime. Every variant names what went wrong and where
//! (file, tensor, shape), because users meet these when they bring their own weights.
use std::path::PathBuf;

/// Everything the runtime can fail with; the `Display` text is the message users see.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No Vulkan adapter at all, not even a CPU one.
    #[error(
        "no Vulkan adapter found. Install a Vulkan driver for your GPU; on a headless Linux machine \
         `apt-get install mesa-vulkan-drivers` gives lavapipe, a CPU Vulkan driver"
    )]
    NoAdapter,
    /// An adapter was asked for by name and none has it.
    #[error("no adapter matches {wanted:?}; available: {available}")]
    NoMatchingAdapter {
        /// The name asked for.
        wanted: String,
        /// The adapters there are, as one list for the message.
        available: String,
    },
    /// The adapter was found but refused a device (features, limits, driver).
    #[error("could not open a device on {adapter}: {reason}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// What wgpu said.
        reason: String,
    },
    /// A file could not be opened, read or written, or its contents are wrong (corrupt,
    /// non-finite weights, tensors the model does not use).
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong with it.
        reason: String,
    },
    /// A weights file lacks a tensor the network needs.
    #[error("{path}: tensor `{name}` is missing")]
    MissingTensor {
        /// The weights file.
        path: PathBuf,
        /// The tensor's name in it.
        name: String,
    },
    /// A tensor is there but its shape is not the layer's.
    #[error("{path}: tensor `{name}` has shape {actual:?}, expected {expected:?}")]
    ShapeMismatch {
        /// The weights file.
        path: PathBuf,
        /// The tensor's name in it.
        name: String,
        /// The shape the layer needs.
        expected: Vec<usize>,
        /// The shape in the file.
        actual: Vec<usize>,
    },
    /// A tensor's dtype is not one the runtime converts.
    #[error("{path}: tensor `{name}` has dtype {dtype}; supported: F32, F16, BF16 (F64 for references)")]
    UnsupportedDtype {
        /// The weights file.
        path: PathBuf,
        /// The tensor's name in it.
        name: String,
        /// The dtype as safetensors names it.
        dtype: String,
    },
    /// A buffer would be larger than the adapter can bind.
    #[error(
        "a tensor of {bytes} bytes exceeds this adapter's largest storage binding ({limit} bytes); \
         use a smaller batch or input size"
    )]
    LimitExceeded {
        /// The size of the buffer asked for.
        bytes: u64,
        /// The adapter's `max_storage_buffer_binding_size`.
        limit: u64,
    },
    /// A caller's mistake: a bad shape, argument or graph.
    #[error("{0}")]
    Invalid(String),
    /// An error wgpu reported (validation, out of memory, device lost).
    #[error("GPU error: {0}")]
    Gpu(String),
}

/// The runtime's result, with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An [`Error::Invalid`] with `msg`.
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(msg.into())
    }
}
