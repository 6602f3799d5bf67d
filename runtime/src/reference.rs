//! Plain f64 CPU versions of every kernel, written for clarity, not speed. The kernel
//! tests compare the GPU against these; they also document what each kernel computes.
//!
//! Each reference lives in the [`crate::ops`] module of its kernel, next to the params
//! mirror, the slots and the builder; this module holds the [`Tensor`] they share and
//! re-exports them under one roof.
use crate::ir::Shape;

pub use crate::ops::conv2d::conv2d;
pub use crate::ops::detect::detect;
pub use crate::ops::elementwise::{activation, add, upsample};
pub use crate::ops::heatmap::{decode_peak, heatmap_decode};
pub use crate::ops::linear::{linear, softmax};
pub use crate::ops::pool::{global_avg, maxpool};
pub use crate::ops::preprocess::{affine_crop, letterbox};

/// A dense NCHW tensor in f64.
#[derive(Clone, Debug)]
pub struct Tensor {
    /// Its shape.
    pub shape: Shape,
    /// The values, NCHW order.
    pub data: Vec<f64>,
}

impl Tensor {
    /// A tensor of `shape`; panics when `data` is not `shape.numel()` long.
    pub fn new(shape: Shape, data: Vec<f64>) -> Tensor {
        assert_eq!(shape.numel(), data.len());
        Tensor { shape, data }
    }
    /// The value at batch `n`, channel `c`, row `y`, column `x`.
    pub fn at(&self, n: usize, c: usize, y: usize, x: usize) -> f64 {
        let s = self.shape;
        self.data[((n * s.c + c) * s.h + y) * s.w + x]
    }
    /// The values as f32, for uploads and comparisons with GPU outputs.
    pub fn to_f32(&self) -> Vec<f32> {
        self.data.iter().map(|&v| v as f32).collect()
    }
}
