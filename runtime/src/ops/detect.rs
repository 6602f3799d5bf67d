//! kernels/detect.wgsl: YOLOv5's Detect decode of one level into the prediction tensor.
//! Here are the params mirror, the slots, the builder ([`Graph::detect`]) and its CPU
//! reference ([`detect`]).
use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::ir::{fold, params, Bind, Dispatch, Params, Shape, TensorId};
use crate::ops::{Kernel, ShaderModule};
use crate::reference::Tensor;

pub(crate) const MODULE: ShaderModule = ShaderModule {
    name: "detect",
    parts: &[include_str!("../../../kernels/detect.wgsl")],
    entries: &["detect"],
    needs_subgroups: false,
    conv_weights: false,
    f16_arith: false,
    overrides: &[("WG", WG as u32)],
    shape: &[],
};

/// Binding slots of kernels/detect.wgsl.
pub(crate) mod slot {
    pub const X: u32 = 0;
    pub const PRED: u32 = 1;
    pub const PARAMS: u32 = 2;
}

/// Anchors per level the params block has room for.
pub const MAX_ANCHORS: usize = 4;

params! {
    /// Mirror of `struct P` in kernels/detect.wgsl; anchors (w, h) pairs in input pixels.
    pub(crate) struct DetectParams = "P" in MODULE {
        n: u32, na: u32, no: u32, ny: u32,
        nx: u32, a_total: u32, a_base: u32, stride: f32,
        x_ctot: u32, x_coff: u32, tiles_x: u32, _p0: u32,
        anchors: [f32; 2 * MAX_ANCHORS],
    }
}

/// Invocations per workgroup: one per (batch, anchor, cell).
const WG: usize = 64;

impl Graph {
    /// A [n, a_total, no] prediction tensor for [`Graph::detect`] to fill level by level.
    pub fn pred_tensor(&mut self, n: usize, a_total: usize, no: usize) -> TensorId {
        self.flat_tensor(Shape::new(n, a_total, no, 1), n * a_total * no)
    }

    /// Decode one YOLOv5 Detect level from the head conv output `x` into rows
    /// `a_base..` of `pred`. `anchors` are in input pixels.
    pub fn detect(
        &mut self,
        label: &str,
        x: TensorId,
        pred: TensorId,
        a_base: usize,
        stride: f32,
        anchors: &[(f32, f32)],
    ) -> Result<()> {
        let xs = self.shape(x);
        let ps = self.shape(pred);
        let na = anchors.len();
        let no = ps.h;
        if na == 0 || na > MAX_ANCHORS || xs.c != na * no || a_base + na * xs.h * xs.w > ps.c {
            return Err(Error::invalid(format!(
                "{label}: a head of {} channels does not match {na} anchors x {no} outputs",
                xs.c
            )));
        }
        let mut anc = [0f32; 2 * MAX_ANCHORS];
        for (i, (w, h)) in anchors.iter().enumerate() {
            anc[2 * i] = *w;
            anc[2 * i + 1] = *h;
        }
        let (gx, gz, tiles_x) = fold((xs.n * na * xs.h * xs.w).div_ceil(WG));
        let (x_ctot, x_coff) = self.view_of(x);
        let p = DetectParams {
            n: xs.n as u32,
            na: na as u32,
            no: no as u32,
            ny: xs.h as u32,
            nx: xs.w as u32,
            a_total: ps.c as u32,
            a_base: a_base as u32,
            stride,
            x_ctot,
            x_coff,
            tiles_x,
            _p0: 0,
            anchors: anc,
        };
        self.push(Dispatch {
            kernel: Kernel::of(&MODULE),
            entry: "detect",
            label: label.to_string(),
            params: p.words(),
            binds: vec![(slot::X, Bind::Tensor(x)), (slot::PRED, Bind::Tensor(pred)), (slot::PARAMS, Bind::Params)],
            reads: vec![x, pred],
            writes: vec![pred],
            groups: [gx, 1, gz],
            flops: xs.numel() as f64,
        });
        Ok(())
    }
}

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// CPU reference of [`Graph::detect`] for one level: rows (a, y, x) of [n, na*ny*nx, no].
pub fn detect(x: &Tensor, no: usize, stride: f64, anchors: &[(f32, f32)]) -> Vec<f64> {
    let s = x.shape;
    let na = anchors.len();
    let mut out = vec![0.0; s.n * na * s.h * s.w * no];
    for n in 0..s.n {
        for (a, anchor) in anchors.iter().enumerate() {
            for gy in 0..s.h {
                for gx in 0..s.w {
                    let row = (n * na + a) * s.h * s.w + gy * s.w + gx;
                    for j in 0..no {
                        let v = 1.0 / (1.0 + (-x.at(n, a * no + j, gy, gx)).exp());
                        out[row * no + j] = match j {
                            0 => (v * 2.0 - 0.5 + gx as f64) * stride,
                            1 => (v * 2.0 - 0.5 + gy as f64) * stride,
                            2 => 4.0 * v * v * anchor.0 as f64,
                            3 => 4.0 * v * v * anchor.1 as f64,
                            _ => v,
                        };
                    }
                }
            }
        }
    }
    out
}
