//! kernels/linear.wgsl: fully connected layers and a softmax over channels. Here are the
//! params mirror, the slots, the builders ([`Graph::linear`], [`Graph::softmax`]) and their
//! CPU references ([`linear`], [`softmax`]).
use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::ir::{fold, params, Bind, Dispatch, Params, Shape, TensorId};
use crate::layers::Act;
use crate::ops::{act, Kernel, ShaderModule};
use crate::reference::Tensor;

pub(crate) const MODULE: ShaderModule = ShaderModule {
    name: "linear",
    parts: &[act::SRC, include_str!("../../../kernels/linear.wgsl")],
    entries: &["linear", "softmax"],
    needs_subgroups: false,
    conv_weights: false,
    f16_arith: false,
    overrides: &[("WG", WG as u32)],
    shape: &[],
};

/// Binding slots of kernels/linear.wgsl.
pub(crate) mod slot {
    pub const X: u32 = 0;
    pub const WEIGHT: u32 = 1;
    pub const BIAS: u32 = 2;
    pub const Y: u32 = 3;
    pub const PARAMS: u32 = 4;
}

params! {
    /// Mirror of `struct P` in kernels/linear.wgsl: batch, inputs, outputs, activation.
    pub(crate) struct LinearParams = "P" in MODULE {
        n: u32, k: u32, m: u32, act: u32,
        tiles_x: u32, _p0: u32, _p1: u32, _p2: u32,
    }
}

/// Invocations per workgroup: one per output (linear) or per row (softmax).
const WG: usize = 64;

impl Graph {
    /// Fully connected: x [n, k, 1, 1] (a whole tensor), weight [m, k], bias \[m\].
    pub fn linear(&mut self, label: &str, x: TensorId, weight: &[f32], bias: &[f32], act: Act) -> Result<TensorId> {
        let xs = self.shape(x);
        let k = xs.c * xs.h * xs.w;
        let m = bias.len();
        let (ctot, coff) = self.view_of(x);
        if weight.len() != m * k || ctot as usize != xs.c || coff != 0 {
            return Err(Error::invalid(format!(
                "{label}: linear layer of {} weights and {m} outputs does not fit an input of {k} features",
                weight.len()
            )));
        }
        let y = self.tensor(Shape::new(xs.n, m, 1, 1));
        let (gx, gz, tiles_x) = fold((xs.n * m).div_ceil(WG));
        let wi = self.add_const(weight.to_vec());
        let bi = self.add_const(bias.to_vec());
        let p = LinearParams {
            n: xs.n as u32,
            k: k as u32,
            m: m as u32,
            act: act as u32,
            tiles_x,
            ..Default::default()
        };
        self.push(Dispatch {
            kernel: Kernel::of(&MODULE),
            entry: "linear",
            label: label.to_string(),
            params: p.words(),
            binds: vec![
                (slot::X, Bind::Tensor(x)),
                (slot::WEIGHT, Bind::Const(wi)),
                (slot::BIAS, Bind::Const(bi)),
                (slot::Y, Bind::Tensor(y)),
                (slot::PARAMS, Bind::Params),
            ],
            reads: vec![x],
            writes: vec![y],
            groups: [gx, 1, gz],
            flops: (2 * xs.n * m * k) as f64,
        });
        Ok(y)
    }

    /// Softmax over the channels of [n, m, 1, 1].
    pub fn softmax(&mut self, label: &str, x: TensorId) -> TensorId {
        let xs = self.shape(x);
        let m = xs.c * xs.h * xs.w;
        let y = self.tensor(xs);
        let (gx, gz, tiles_x) = fold(xs.n.div_ceil(WG));
        let p = LinearParams {
            n: xs.n as u32,
            k: m as u32,
            m: m as u32,
            act: 0,
            tiles_x,
            ..Default::default()
        };
        self.push(Dispatch {
            kernel: Kernel::of(&MODULE),
            entry: "softmax",
            label: label.to_string(),
            params: p.words(),
            binds: vec![(slot::X, Bind::Tensor(x)), (slot::Y, Bind::Tensor(y)), (slot::PARAMS, Bind::Params)],
            reads: vec![x],
            writes: vec![y],
            groups: [gx, 1, gz],
            flops: (3 * xs.n * m) as f64,
        });
        y
    }
}

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// CPU reference of [`Graph::linear`]: weight [m, k] row-major, bias \[m\], over each batch row.
pub fn linear(x: &Tensor, weight: &[f32], bias: &[f32], act: Act) -> Tensor {
    let n = x.shape.n;
    let k = x.data.len() / n;
    let m = bias.len();
    let mut out = vec![];
    for b in 0..n {
        for o in 0..m {
            let mut s = bias[o] as f64;
            for j in 0..k {
                s += x.data[b * k + j] * weight[o * k + j] as f64;
            }
            out.push(act.apply(s));
        }
    }
    Tensor::new(Shape::new(n, m, 1, 1), out)
}

/// CPU reference of [`Graph::softmax`]: over each batch row, max subtracted first.
pub fn softmax(x: &Tensor) -> Tensor {
    let n = x.shape.n;
    let m = x.data.len() / n;
    let mut out = vec![];
    for row in x.data.chunks(m) {
        let mx = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = row.iter().map(|v| (v - mx).exp()).sum();
        out.extend(row.iter().map(|v| (v - mx).exp() / s));
    }
    Tensor::new(x.shape, out)
}
