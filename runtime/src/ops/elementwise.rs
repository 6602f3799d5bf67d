//! kernels/elementwise.wgsl: copies into channel views, nearest upsample, add (with a
//! nearest upsample of the second operand, HRNet's fuse layers) and activations, all with a
//! fused activation, on NCHW channel views. Here are the params mirror, the slots, the
//! builders ([`Graph::copy`], [`Graph::upsample`], [`Graph::add_upsampled`],
//! [`Graph::activation`]) and their CPU references ([`upsample`], [`add`], [`activation`]).
use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::ir::{fold, params, Bind, Dispatch, Params, Shape, TensorId};
use crate::layers::Act;
use crate::ops::{act, Kernel, ShaderModule};
use crate::reference::Tensor;

pub(crate) const MODULE: ShaderModule = ShaderModule {
    name: "elementwise",
    parts: &[act::SRC, include_str!("../../../kernels/elementwise.wgsl")],
    entries: &["upsample", "add_act", "unary"],
    needs_subgroups: false,
    conv_weights: false,
    f16_arith: false,
    overrides: &[("WG", WG as u32)],
    shape: &[],
};

/// Binding slots of kernels/elementwise.wgsl.
pub(crate) mod slot {
    pub const A: u32 = 0;
    pub const B: u32 = 1;
    pub const Y: u32 = 2;
    pub const PARAMS: u32 = 3;
}

params! {
    /// Mirror of `struct P` in kernels/elementwise.wgsl: the output's shape, the views of
    /// a, b and y, the upsample factor of the read operand and its size (bh, bw).
    pub(crate) struct ElementwiseParams = "P" in MODULE {
        n: u32, c: u32, h: u32, w: u32,
        a_ctot: u32, a_coff: u32, b_ctot: u32, b_coff: u32,
        y_ctot: u32, y_coff: u32, f: u32, act: u32,
        bh: u32, bw: u32, tiles_x: u32, _p0: u32,
    }
}

/// Invocations per workgroup; each handles a run of up to [`RUN`] elements of a row.
const WG: usize = 64;
const RUN: usize = 4;

impl Graph {
    #[allow(clippy::too_many_arguments)]
    fn elementwise(
        &mut self,
        label: &str,
        entry: &'static str,
        a: TensorId,
        b: Option<TensorId>,
        y: TensorId,
        f: usize,
        act: Act,
        bh: usize,
        bw: usize,
    ) {
        let ys = self.shape(y);
        let (gx, gz, tiles_x) = fold((ys.n * ys.c * ys.h * ys.w.div_ceil(RUN)).div_ceil(WG));
        let (a_ctot, a_coff) = self.view_of(a);
        let (b_ctot, b_coff) = b.map(|b| self.view_of(b)).unwrap_or((0, 0));
        let (y_ctot, y_coff) = self.view_of(y);
        let p = ElementwiseParams {
            n: ys.n as u32,
            c: ys.c as u32,
            h: ys.h as u32,
            w: ys.w as u32,
            a_ctot,
            a_coff,
            b_ctot,
            b_coff,
            y_ctot,
            y_coff,
            f: f as u32,
            act: act as u32,
            bh: bh as u32,
            bw: bw as u32,
            tiles_x,
            _p0: 0,
        };
        let mut binds = vec![(slot::A, Bind::Tensor(a)), (slot::Y, Bind::Tensor(y)), (slot::PARAMS, Bind::Params)];
        let mut reads = vec![a];
        if let Some(b) = b {
            binds.push((slot::B, Bind::Tensor(b)));
            reads.push(b);
        }
        self.push(Dispatch {
            kernel: Kernel::of(&MODULE),
            entry,
            label: label.to_string(),
            params: p.words(),
            binds,
            reads,
            writes: vec![y],
            groups: [gx, 1, gz],
            flops: ys.numel() as f64,
        });
    }

    /// Nearest upsample by an integer factor `f` >= 2, into `out` (a view) or a new tensor.
    pub fn upsample(&mut self, label: &str, x: TensorId, f: usize, out: Option<TensorId>) -> Result<TensorId> {
        if f < 2 {
            return Err(Error::invalid(format!("{label}: upsample factor {f}; use `copy` for a plain copy")));
        }
        let xs = self.shape(x);
        let y = self.out_or_new(out, Shape::new(xs.n, xs.c, xs.h * f, xs.w * f), label)?;
        self.elementwise(label, "upsample", x, None, y, f, Act::Identity, xs.h, xs.w);
        Ok(y)
    }

    /// Copy `x` into `out`, a view of the same shape (e.g. a slot of a concatenation).
    pub fn copy(&mut self, label: &str, x: TensorId, out: TensorId) -> Result<TensorId> {
        let xs = self.shape(x);
        let y = self.out_or_new(Some(out), xs, label)?;
        self.elementwise(label, "upsample", x, None, y, 1, Act::Identity, xs.h, xs.w);
        Ok(y)
    }

    /// y = act(a + b), both of one shape.
    pub fn add(&mut self, label: &str, a: TensorId, b: TensorId, act: Act) -> Result<TensorId> {
        self.add_upsampled(label, a, b, 1, act)
    }

    /// y = act(a + nearest_upsample(b, f)); b must be a's size divided by f.
    pub fn add_upsampled(&mut self, label: &str, a: TensorId, b: TensorId, f: usize, act: Act) -> Result<TensorId> {
        let (as_, bs) = (self.shape(a), self.shape(b));
        if f == 0 || bs.n != as_.n || bs.c != as_.c || bs.h * f != as_.h || bs.w * f != as_.w {
            return Err(Error::invalid(format!("{label}: cannot add {bs:?} upsampled by {f} to {as_:?}")));
        }
        let y = self.tensor(as_);
        self.elementwise(label, "add_act", a, Some(b), y, f, act, bs.h, bs.w);
        Ok(y)
    }

    /// y = act(x)
    pub fn activation(&mut self, label: &str, x: TensorId, act: Act) -> TensorId {
        let xs = self.shape(x);
        let y = self.tensor(xs);
        self.elementwise(label, "unary", x, None, y, 1, act, xs.h, xs.w);
        y
    }
}

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// CPU reference of [`Graph::upsample`] (and, with `f` = 1, of [`Graph::copy`]): nearest,
/// by an integer factor `f`.
pub fn upsample(x: &Tensor, f: usize) -> Tensor {
    let s = x.shape;
    let mut out = vec![];
    for n in 0..s.n {
        for c in 0..s.c {
            for y in 0..s.h * f {
                for xx in 0..s.w * f {
                    out.push(x.at(n, c, y / f, xx / f));
                }
            }
        }
    }
    Tensor::new(Shape::new(s.n, s.c, s.h * f, s.w * f), out)
}

/// CPU reference of [`Graph::add_upsampled`] and [`Graph::add`]: act(a + upsample(b, f));
/// `f` = 1 is a plain add.
pub fn add(a: &Tensor, b: &Tensor, f: usize, act: Act) -> Tensor {
    let up = upsample(b, f);
    Tensor::new(a.shape, a.data.iter().zip(&up.data).map(|(x, y)| act.apply(x + y)).collect())
}

/// CPU reference of [`Graph::activation`]: [`Act::apply`] on every value.
pub fn activation(x: &Tensor, act: Act) -> Tensor {
    Tensor::new(x.shape, x.data.iter().map(|&v| act.apply(v)).collect())
}
