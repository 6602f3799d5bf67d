//! The layer table of the anchor-based YOLOv5 (ultralytics v6.0–v7.0 `yolov5*.yaml`), before
//! depth/width scaling. The loader and the weight synthesiser both walk it, so the graph and
//! the synthetic checkpoints cannot drift apart.

/// One entry of the `nn.Sequential` `model`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    /// Conv+BN+SiLU with yaml channels `c`, kernel `k`, stride `s` (padding k/2, the stem 2).
    Conv {
        /// Output channels (yaml).
        c: usize,
        /// Kernel size.
        k: usize,
        /// Stride.
        s: usize,
    },
    /// C3 with yaml channels `c` and yaml repeats `n`.
    C3 {
        /// Output channels (yaml).
        c: usize,
        /// Bottleneck repeats (yaml).
        n: usize,
        /// Whether the bottlenecks add their input (backbone: yes, head: no).
        shortcut: bool,
    },
    /// SPPF with yaml channels `c` (pool 5).
    Sppf {
        /// Output channels (yaml).
        c: usize,
    },
    /// Nearest ×2 upsample of the previous layer.
    Upsample,
    /// Concat of the previous layer (first) and layer `other`.
    Concat {
        /// Index of the second input.
        other: usize,
    },
}

/// Layers 0..=23 (layer 24 is Detect on 17, 20, 23).
pub const LAYERS: [Layer; 24] = [
    Layer::Conv { c: 64, k: 6, s: 2 },
    Layer::Conv { c: 128, k: 3, s: 2 },
    Layer::C3 { c: 128, n: 3, shortcut: true },
    Layer::Conv { c: 256, k: 3, s: 2 },
    Layer::C3 { c: 256, n: 6, shortcut: true },
    Layer::Conv { c: 512, k: 3, s: 2 },
    Layer::C3 { c: 512, n: 9, shortcut: true },
    Layer::Conv { c: 1024, k: 3, s: 2 },
    Layer::C3 { c: 1024, n: 3, shortcut: true },
    Layer::Sppf { c: 1024 },
    Layer::Conv { c: 512, k: 1, s: 1 },
    Layer::Upsample,
    Layer::Concat { other: 6 },
    Layer::C3 { c: 512, n: 3, shortcut: false },
    Layer::Conv { c: 256, k: 1, s: 1 },
    Layer::Upsample,
    Layer::Concat { other: 4 },
    Layer::C3 { c: 256, n: 3, shortcut: false },
    Layer::Conv { c: 256, k: 3, s: 2 },
    Layer::Concat { other: 14 },
    Layer::C3 { c: 512, n: 3, shortcut: false },
    Layer::Conv { c: 512, k: 3, s: 2 },
    Layer::Concat { other: 10 },
    Layer::C3 { c: 1024, n: 3, shortcut: false },
];

/// The layers Detect reads (P3, P4, P5) and their strides.
pub const HEADS: [usize; 3] = [17, 20, 23];
/// Their strides, input pixels per output cell.
pub const STRIDES: [usize; 3] = [8, 16, 32];
/// The index of Detect in the Sequential: its tensors are `model.24.*`.
pub const DETECT: usize = 24;
/// BatchNorm eps of every YOLOv5 BN (`initialize_weights`).
pub const BN_EPS: f64 = 1e-3;

/// Official P3/P4/P5 anchors in pixels.
pub const ANCHORS_PX: [[(f32, f32); 3]; 3] = [
    [(10.0, 13.0), (16.0, 30.0), (33.0, 23.0)],
    [(30.0, 61.0), (62.0, 45.0), (59.0, 119.0)],
    [(116.0, 90.0), (156.0, 198.0), (373.0, 326.0)],
];

/// Named (depth, width) multiples of the official variants.
pub const VARIANTS: [(&str, f64, f64); 5] =
    [("n", 0.33, 0.25), ("s", 0.33, 0.50), ("m", 0.67, 0.75), ("l", 1.0, 1.0), ("x", 1.33, 1.25)];

/// `make_divisible(c * gw, 8)` of parse_model.
pub fn scale_width(c: usize, gw: f64) -> usize {
    ((c as f64 * gw / 8.0).ceil() as usize * 8).max(8)
}

/// Repeats after depth scaling: max(round(n gd), 1) when n > 1.
pub fn scale_depth(n: usize, gd: f64) -> usize {
    if n > 1 {
        ((n as f64 * gd).round() as usize).max(1)
    } else {
        n
    }
}

/// The padding of a Conv layer: autopad k/2, except the 6×6 stem which passes 2.
pub fn conv_pad(layer: usize, k: usize) -> usize {
    if layer == 0 {
        2
    } else {
        k / 2
    }
}
