//! GPU compute runtime for HPPS: wgpu on Vulkan, hand-written WGSL kernels.
//!
//! * [`Gpu`] picks and opens an adapter (discrete, integrated, then CPU/lavapipe).
//! * [`Weights`] reads safetensors (f32/f16/bf16) memory-mapped, with errors that name the
//!   file and the tensor.
//! * [`Graph`] is a network as a list of dispatches over NCHW f32 tensors (channel views, so
//!   Concat is free); [`Executable`] is that graph compiled: liveness-planned buffers, all
//!   pipelines created and warmed at load, one encoder and one submit per forward pass.
//!   All executables on a device share one activation arena.
//! * [`Preprocessor`] turns 8-bit images into network inputs on the GPU.
//! * [`reference`] holds plain f64 CPU versions of every kernel, for tests.
mod arena;
pub mod conv_algo;
pub mod device;
pub mod error;
pub mod executor;
pub mod graph;
pub mod kernels;
pub mod layers;
mod pipelines;
pub mod preprocess;
pub mod reference;
pub mod tune;
pub mod weights;
mod winograd;

pub use device::{conv_rule, list_adapters, pick_adapter, AdapterSummary, Gpu, Precision};
pub use error::{Error, Result};
pub use executor::{Executable, OpTiming};
pub use graph::{ConvVariant, Graph, RootId, Shape, TensorId};
pub use layers::{Act, BatchNorm, Conv2d, Residual};
pub use preprocess::{Image, Preprocessor};
pub use weights::{HostTensor, Weights};
