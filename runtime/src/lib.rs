//! GPU compute runtime for HPPS: wgpu on Vulkan, hand-written WGSL kernels.
//!
//! * [`Gpu`] picks and opens an adapter (discrete, integrated, then CPU/lavapipe) with the
//!   [`GpuOptions`] a caller passes; the library reads no environment variables.
//! * [`Weights`] reads safetensors (f32/f16/bf16) memory-mapped, with errors that name the
//!   file and the tensor.
//! * [`Graph`] is a network as a list of dispatches over NCHW f32 tensors (channel views, so
//!   Concat is free), built from the ops in [`ops`] (one module per kernel file);
//!   [`Executable`] is that graph compiled: a [`MemoryPlan`] by liveness, all pipelines
//!   created and warmed at load, one encoder and one submit per forward pass. All
//!   executables on a device share one activation arena.
//! * [`Tuner`] is the optional autotune step between building a graph and compiling it.
//! * [`Preprocessor`] turns 8-bit images into network inputs on the GPU.
//! * [`mod@reference`] gathers the plain f64 CPU versions of every kernel, for tests; each
//!   is written in its kernel's module in [`ops`].
#![warn(missing_docs)]
mod arena;
pub mod conv_algo;
pub mod device;
pub mod error;
pub mod executor;
pub mod graph;
pub mod ir;
pub mod layers;
pub mod ops;
pub mod options;
mod pipelines;
pub mod plan;
pub mod preprocess;
pub mod reference;
pub mod tune;
pub mod weights;

pub use conv_algo::{ConvAlgo, ConvKey};
pub use device::{conv_rule, list_adapters, pick_adapter, AdapterSummary, Gpu};
pub use error::{Error, Result};
pub use executor::{Executable, OpTiming};
pub use graph::Graph;
pub use ir::{RootId, Shape, TensorId};
pub use layers::{Act, BatchNorm, Conv2d, Residual};
pub use options::{ConvPolicy, ConvVariant, GpuOptions, Precision, Winograd};
pub use plan::MemoryPlan;
pub use preprocess::{Image, Preprocessor};
pub use tune::{TuneStats, Tuner};
pub use weights::{HostTensor, Weights};
