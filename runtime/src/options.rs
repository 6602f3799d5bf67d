//! What a caller chooses about the device, as plain values passed to [`crate::Gpu::new`].
//!
//! The library never reads the environment: the CLI maps its flags and `HPPS_*` variables
//! to these types, tests and benchmarks build them directly.

/// Numeric precision of convolution weights and arithmetic; activations stay f32.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    /// f32 everywhere (the default; what the parity tests hold to 1e-4).
    #[default]
    F32,
    /// Weights stored as f16, f32 arithmetic. Works on every adapter.
    F16Storage,
    /// Weights stored as f16 and, where the adapter has shader-f16, f16 accumulation in the
    /// kernels that support it (the portable and tiled kernels); f16 storage elsewhere.
    F16,
}

impl Precision {
    /// The name as `--precision` spells it, for reports (`Gpu::describe`, bench JSON).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F16Storage => "f16-storage",
            Precision::F16 => "f16",
        }
    }
}

/// The convolution kernel family of a graph: which shader module its convolutions use.
/// Chosen per adapter (see [`crate::conv_rule`]); a graph may name another for tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConvVariant {
    /// Portable: no subgroups, no shared memory.
    Direct,
    /// 8-lane subgroup broadcast, no shared memory: fastest on lavapipe.
    Subgroup,
    /// Shared-memory tiled implicit GEMM (16x16 workgroups): for real GPUs.
    Tiled,
}

impl ConvVariant {
    /// The name as `--conv` spells it.
    pub fn name(self) -> &'static str {
        match self {
            ConvVariant::Direct => "direct",
            ConvVariant::Subgroup => "subgroup",
            ConvVariant::Tiled => "tiled",
        }
    }
}

/// When 3x3 stride-1 convolutions use Winograd F(2x2, 3x3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Winograd {
    /// Where the measured rule says it is faster (see `conv_algo::winograd_pays`).
    #[default]
    Auto,
    /// Wherever it is legal (for A/B measurements and tests).
    Always,
    /// Never: the single-dispatch kernels only.
    Never,
}

/// How the per-layer convolution algorithm is chosen, before any autotune.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConvPolicy {
    /// The kernel family; `None` lets the adapter decide (`conv_rule`).
    pub family: Option<ConvVariant>,
    /// When 3x3 stride-1 layers use Winograd.
    pub winograd: Winograd,
    /// The subgroup family's 1x1 GEMM for 1x1 stride-1 layers.
    pub gemm1x1: bool,
    /// The subgroup family's pixel-major kernel for layers of at most 16 output channels.
    pub narrow: bool,
}

impl Default for ConvPolicy {
    fn default() -> Self {
        ConvPolicy {
            family: None,
            winograd: Winograd::Auto,
            gemm1x1: true,
            narrow: true,
        }
    }
}

/// Everything [`crate::Gpu::new`] needs to know.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// A case-insensitive substring of the adapter name; `None` takes the best by type.
    pub adapter: Option<String>,
    /// Precision of the convolutions of every executable compiled on the device.
    pub precision: Precision,
    /// How convolution algorithms are chosen.
    pub conv: ConvPolicy,
}
