//! kernels/heatmap.wgsl: HRNet's heatmap decode (argmax, quarter-pixel shift, back to image
//! pixels), one workgroup per (crop, joint). Here are the params mirror, the slots, the
//! builder ([`Graph::heatmap_decode`]) and its CPU reference ([`heatmap_decode`]).
use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::ir::{params, Bind, Dispatch, Params, Shape, TensorId, MAX_GROUPS};
use crate::ops::{Kernel, ShaderModule};
use crate::preprocess::Crop;
use crate::reference::Tensor;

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

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// HRNet's position of the peak at cell (x, y) of a `w` x `h` map: a quarter cell towards the
/// larger neighbour on each axis (away from the border), then the crop's affine back to image
/// pixels. Shared by [`heatmap_decode`] and callers that decode more than the argmax.
pub fn decode_peak<T: Copy + Into<f64>>(plane: &[T], w: usize, h: usize, x: usize, y: usize, c: &Crop) -> [f64; 2] {
    let at = |x: usize, y: usize| plane[y * w + x].into();
    let (mut fx, mut fy) = (x as f64, y as f64);
    if x > 1 && x < w - 1 && y > 1 && y < h - 1 {
        let (dx, dy) = (at(x + 1, y) - at(x - 1, y), at(x, y + 1) - at(x, y - 1));
        fx += 0.25 * dx.signum() * (dx != 0.0) as i32 as f64;
        fy += 0.25 * dy.signum() * (dy != 0.0) as i32 as f64;
    }
    let sc = c.scale[0] as f64 * 200.0 / w as f64;
    [c.center[0] as f64 + (fx - w as f64 * 0.5) * sc, c.center[1] as f64 + (fy - h as f64 * 0.5) * sc]
}

/// CPU reference of [`Graph::heatmap_decode`]: HRNet's get_final_preds without flip, rows
/// (x, y, maxval) per (crop, joint).
pub fn heatmap_decode(hm: &Tensor, crops: &[Crop]) -> Vec<[f64; 3]> {
    let s = hm.shape;
    let mut out = vec![];
    for (n, c) in crops.iter().enumerate().take(s.n) {
        for k in 0..s.c {
            let plane = &hm.data[(n * s.c + k) * s.h * s.w..(n * s.c + k + 1) * s.h * s.w];
            let (mut bi, mut bv) = (0usize, f64::NEG_INFINITY);
            for (i, &v) in plane.iter().enumerate() {
                if v > bv {
                    bv = v;
                    bi = i;
                }
            }
            let (mut px, mut py) = ((bi % s.w) as f64, (bi / s.w) as f64);
            if bv <= 0.0 {
                px = 0.0;
                py = 0.0;
            }
            let [x, y] = decode_peak(plane, s.w, s.h, px as usize, py as usize, c);
            out.push([x, y, bv]);
        }
    }
    out
}
