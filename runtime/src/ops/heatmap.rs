//! kernels/heatmap.wgsl: HRNet's heatmap decode (argmax, quarter-pixel shift, back to image
//! pixels), one workgroup per (crop, joint).
use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::ir::{params, Bind, Dispatch, Params, Shape, TensorId, MAX_GROUPS};
use crate::ops::{Kernel, ShaderModule};

pub(crate) const MODULE: ShaderModule = ShaderModule {
    name: "heatmap",
    parts: &[include_str!("../../../kernels/heatmap.wgsl")],
    entries: &["decode"],
    needs_subgroups: false,
    conv_weights: false,
    f16_arith: false,
    // The 64-invocation reduction and its shared arrays are internal to the shader.
    overrides: &[],
    shape: &[],
};

/// Binding slots of kernels/heatmap.wgsl.
pub(crate) mod slot {
    pub const HEATMAPS: u32 = 0;
    pub const CROPS: u32 = 1;
    pub const Y: u32 = 2;
    pub const PARAMS: u32 = 3;
}

params! {
    /// Mirror of `struct P` in kernels/heatmap.wgsl: crops, joints, heatmap size.
    pub(crate) struct HeatmapParams = "P" in MODULE {
        n: u32, k: u32, h: u32, w: u32,
    }
}

impl Graph {
    /// HRNet heatmap decode: heatmaps [n, k, h, w] and per-crop (cx, cy, sx, sy) in `cs`
    /// (an input of shape [n, 4, 1, 1]) give keypoints [n, k, 3] = (x, y, maxval) in
    /// original image pixels.
    pub fn heatmap_decode(&mut self, label: &str, hm: TensorId, cs: TensorId) -> Result<TensorId> {
        let hs = self.shape(hm);
        let (ctot, coff) = self.view_of(hm);
        if coff != 0 || ctot as usize != hs.c || self.shape(cs) != Shape::new(hs.n, 4, 1, 1) {
            return Err(Error::invalid(format!("{label}: heatmap decode needs whole heatmaps and [n,4] crops")));
        }
        if hs.n * hs.c > MAX_GROUPS as usize {
            return Err(Error::invalid(format!("{label}: more than {MAX_GROUPS} heatmaps in one batch")));
        }
        let y = self.flat_tensor(Shape::new(hs.n, hs.c, 3, 1), hs.n * hs.c * 3);
        let p = HeatmapParams {
            n: hs.n as u32,
            k: hs.c as u32,
            h: hs.h as u32,
            w: hs.w as u32,
        };
        self.push(Dispatch {
            kernel: Kernel::of(&MODULE),
            entry: "decode",
            label: label.to_string(),
            params: p.words(),
            binds: vec![
                (slot::HEATMAPS, Bind::Tensor(hm)),
                (slot::CROPS, Bind::Tensor(cs)),
                (slot::Y, Bind::Tensor(y)),
                (slot::PARAMS, Bind::Params),
            ],
            reads: vec![hm, cs],
            writes: vec![y],
            groups: [(hs.n * hs.c) as u32, 1, 1],
            flops: hs.numel() as f64,
        });
        Ok(y)
    }
}
