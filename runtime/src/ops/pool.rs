//! kernels/pool.wgsl: max-pool with -inf padding and global average pool. Here are the
//! params mirror, the slots, the builders ([`Graph::maxpool`], [`Graph::global_avg`]) and
//! their CPU references ([`maxpool`], [`global_avg`]).
use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::ir::{fold, params, Bind, Dispatch, Params, Shape, TensorId};
use crate::ops::{Kernel, ShaderModule};
use crate::reference::Tensor;

pub(crate) const MODULE: ShaderModule = ShaderModule {
    name: "pool",
    parts: &[include_str!("../../../kernels/pool.wgsl")],
    entries: &["maxpool", "global_avg"],
    needs_subgroups: false,
    conv_weights: false,
    f16_arith: false,
    overrides: &[("WG", WG as u32)],
    shape: &[],
};

/// Binding slots of kernels/pool.wgsl.
pub(crate) mod slot {
    pub const X: u32 = 0;
    pub const Y: u32 = 1;
    pub const PARAMS: u32 = 2;
}

params! {
    /// Mirror of `struct P` in kernels/pool.wgsl.
    pub(crate) struct PoolParams = "P" in MODULE {
        n: u32, c: u32, h: u32, w: u32,
        oh: u32, ow: u32, k: u32, s: u32,
        pad: u32, x_ctot: u32, x_coff: u32, y_ctot: u32,
        y_coff: u32, tiles_x: u32, _p0: u32, _p1: u32,
    }
}

/// Invocations per workgroup; a max-pool invocation makes a run of up to [`RUN`] outputs.
const WG: usize = 64;
const RUN: usize = 4;

impl Graph {
    /// Max-pool with -inf padding.
    pub fn maxpool(
        &mut self,
        label: &str,
        x: TensorId,
        k: usize,
        s: usize,
        pad: usize,
        out: Option<TensorId>,
    ) -> Result<TensorId> {
        let xs = self.shape(x);
        if xs.h + 2 * pad < k || xs.w + 2 * pad < k || s == 0 || pad * 2 > k {
            return Err(Error::invalid(format!("{label}: bad max-pool k={k} s={s} pad={pad} on {xs:?}")));
        }
        let oh = (xs.h + 2 * pad - k) / s + 1;
        let ow = (xs.w + 2 * pad - k) / s + 1;
        let y = self.out_or_new(out, Shape::new(xs.n, xs.c, oh, ow), label)?;
        let ys = self.shape(y);
        let (gx, gz, tiles_x) = fold((ys.n * ys.c * ys.h * ys.w.div_ceil(RUN)).div_ceil(WG));
        let (x_ctot, x_coff) = self.view_of(x);
        let (y_ctot, y_coff) = self.view_of(y);
        let p = PoolParams {
            n: xs.n as u32,
            c: xs.c as u32,
            h: xs.h as u32,
            w: xs.w as u32,
            oh: oh as u32,
            ow: ow as u32,
            k: k as u32,
            s: s as u32,
            pad: pad as u32,
            x_ctot,
            x_coff,
            y_ctot,
            y_coff,
            tiles_x,
            ..Default::default()
        };
        self.pool_op(label, "maxpool", p, x, y, [gx, 1, gz], (ys.numel() * k * k) as f64);
        Ok(y)
    }

    /// Global average pool: [n, c, h, w] -> [n, c, 1, 1].
    pub fn global_avg(&mut self, label: &str, x: TensorId) -> TensorId {
        let xs = self.shape(x);
        let y = self.tensor(Shape::new(xs.n, xs.c, 1, 1));
        // One invocation per (n, c).
        let (gx, gz, tiles_x) = fold((xs.n * xs.c).div_ceil(WG));
        let (x_ctot, x_coff) = self.view_of(x);
        let p = PoolParams {
            n: xs.n as u32,
            c: xs.c as u32,
            h: xs.h as u32,
            w: xs.w as u32,
            oh: 1,
            ow: 1,
            x_ctot,
            x_coff,
            y_ctot: xs.c as u32,
            y_coff: 0,
            tiles_x,
            ..Default::default()
        };
        self.pool_op(label, "global_avg", p, x, y, [gx, 1, gz], xs.numel() as f64);
        y
    }

    #[allow(clippy::too_many_arguments)]
    fn pool_op(
        &mut self,
        label: &str,
        entry: &'static str,
        p: PoolParams,
        x: TensorId,
        y: TensorId,
        groups: [u32; 3],
        flops: f64,
    ) {
        self.push(Dispatch {
            kernel: Kernel::of(&MODULE),
            entry,
            label: label.to_string(),
            params: p.words(),
            binds: vec![(slot::X, Bind::Tensor(x)), (slot::Y, Bind::Tensor(y)), (slot::PARAMS, Bind::Params)],
            reads: vec![x],
            writes: vec![y],
            groups,
            flops,
        });
    }
}

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// CPU reference of [`Graph::maxpool`]: `k` x `k` window, stride `s`, `pad` of -inf.
pub fn maxpool(x: &Tensor, k: usize, s: usize, pad: usize) -> Tensor {
    let xs = x.shape;
    let oh = (xs.h + 2 * pad - k) / s + 1;
    let ow = (xs.w + 2 * pad - k) / s + 1;
    let mut out = vec![];
    for n in 0..xs.n {
        for c in 0..xs.c {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut m = f64::NEG_INFINITY;
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * s + ky) as isize - pad as isize;
                            let ix = (ox * s + kx) as isize - pad as isize;
                            if iy >= 0 && ix >= 0 && (iy as usize) < xs.h && (ix as usize) < xs.w {
                                m = m.max(x.at(n, c, iy as usize, ix as usize));
                            }
                        }
                    }
                    out.push(m);
                }
            }
        }
    }
    Tensor::new(Shape::new(xs.n, xs.c, oh, ow), out)
}

/// CPU reference of [`Graph::global_avg`]: the mean over h x w of each (n, c).
pub fn global_avg(x: &Tensor) -> Tensor {
    let s = x.shape;
    let hw = s.h * s.w;
    let data = x.data.chunks(hw).map(|c| c.iter().sum::<f64>() / hw as f64).collect();
    Tensor::new(Shape::new(s.n, s.c, 1, 1), data)
}
