//! A network as a list of ops over virtual tensors.
//!
//! Model loaders call the builder methods (`conv`, `maxpool`, `add`, ...; each kernel's in
//! its module under `crate::ops`) in execution order. Each call appends one op: a resolved
//! `Dispatch`, or a convolution whose algorithm is bound later (by an autotune, else by the
//! rule at compile). Nothing touches the GPU until [`crate::Executable::compile`], which
//! plans memory by liveness and creates every buffer, bind group and pipeline once.
//!
//! Tensors are NCHW f32. A tensor is a channel view (offset `coff`, `c` channels) of a root
//! allocation with `ctot` channels, so a producer can write straight into its slot of a
//! concatenation and Concat costs nothing.
use crate::conv_algo::{self, ConvAlgo, ConvKey};
use crate::error::{Error, Result};
use crate::ir::{Dispatch, Root, TensorInfo};
pub use crate::ir::{RootId, Shape, TensorId};
use crate::layers::{Conv2d, Residual};
use crate::ops::conv2d::{self, ConvOp, ConvParams};
use crate::ops::winograd;
use crate::options::{ConvPolicy, ConvVariant};

/// One op of a graph.
#[derive(Clone, Debug)]
pub(crate) enum Node {
    Kernel(Dispatch),
    /// A convolution and, once bound, its algorithm.
    Conv(ConvOp, Option<ConvAlgo>),
}

impl Node {
    pub fn reads(&self) -> Vec<TensorId> {
        match self {
            Node::Kernel(d) => d.reads.clone(),
            Node::Conv(c, _) => std::iter::once(c.x).chain(c.res).collect(),
        }
    }
    pub fn writes(&self) -> Vec<TensorId> {
        match self {
            Node::Kernel(d) => d.writes.clone(),
            Node::Conv(c, _) => vec![c.y],
        }
    }
    fn flops(&self) -> f64 {
        match self {
            Node::Kernel(d) => d.flops,
            Node::Conv(c, _) => c.flops,
        }
    }
}

/// A network under construction: roots, tensor views of them, constants, and the ops in
/// execution order, with the named inputs and outputs.
pub struct Graph {
    pub(crate) roots: Vec<Root>,
    pub(crate) tensors: Vec<TensorInfo>,
    pub(crate) consts: Vec<Vec<f32>>,
    pub(crate) nodes: Vec<Node>,
    pub(crate) inputs: Vec<(String, TensorId)>,
    pub(crate) outputs: Vec<(String, TensorId)>,
    family: ConvVariant,
}

impl Graph {
    /// An empty graph whose convolutions use the `family` kernels (`Gpu::conv_variant`).
    pub fn new(family: ConvVariant) -> Graph {
        Graph {
            roots: vec![],
            tensors: vec![],
            consts: vec![],
            nodes: vec![],
            inputs: vec![],
            outputs: vec![],
            family,
        }
    }

    /// The conv kernel family it was built for.
    pub fn conv_variant(&self) -> ConvVariant {
        self.family
    }

    /// The shape of tensor `t` (of the view, not of its root).
    pub fn shape(&self, t: TensorId) -> Shape {
        self.tensors[t.0].shape
    }

    /// A fresh root allocation of `ctot` channels, to be filled through [`Graph::view`].
    pub fn alloc(&mut self, n: usize, ctot: usize, h: usize, w: usize) -> RootId {
        self.roots.push(Root { n, ctot, h, w, flat: 0 });
        RootId(self.roots.len() - 1)
    }

    /// Channels `coff..coff + c` of a root.
    pub fn view(&mut self, root: RootId, coff: usize, c: usize) -> Result<TensorId> {
        let r = &self.roots[root.0];
        if coff + c > r.ctot {
            return Err(Error::invalid(format!("view of channels {coff}..{} exceeds {} channels", coff + c, r.ctot)));
        }
        self.tensors.push(TensorInfo { shape: Shape::new(r.n, c, r.h, r.w), root: root.0, coff });
        Ok(TensorId(self.tensors.len() - 1))
    }

    /// A new tensor with its own allocation.
    pub fn tensor(&mut self, s: Shape) -> TensorId {
        let r = self.alloc(s.n, s.c, s.h, s.w);
        self.tensors.push(TensorInfo { shape: s, root: r.0, coff: 0 });
        TensorId(self.tensors.len() - 1)
    }

    /// A tensor whose root is `numel` values that are not NCHW (predictions, keypoints).
    pub(crate) fn flat_tensor(&mut self, s: Shape, numel: usize) -> TensorId {
        self.roots.push(Root { n: s.n, ctot: s.c, h: s.h, w: s.w, flat: numel });
        self.tensors.push(TensorInfo { shape: s, root: self.roots.len() - 1, coff: 0 });
        TensorId(self.tensors.len() - 1)
    }

    /// A tensor the host fills before each run.
    pub fn input(&mut self, name: &str, s: Shape) -> TensorId {
        let t = self.tensor(s);
        self.inputs.push((name.to_string(), t));
        t
    }

    /// Read `t` back after each run under `name`; keeps it alive to the end.
    pub fn output(&mut self, name: &str, t: TensorId) {
        self.outputs.push((name.to_string(), t));
    }

    /// The (ctot, coff) of a tensor's view, as the kernels' params take them.
    pub(crate) fn view_of(&self, t: TensorId) -> (u32, u32) {
        let info = &self.tensors[t.0];
        (self.roots[info.root].ctot as u32, info.coff as u32)
    }

    pub(crate) fn add_const(&mut self, data: Vec<f32>) -> usize {
        self.consts.push(data);
        self.consts.len() - 1
    }

    pub(crate) fn push(&mut self, d: Dispatch) {
        self.nodes.push(Node::Kernel(d));
    }

    /// `out` if it has shape `s`, else a new tensor of shape `s`.
    pub(crate) fn out_or_new(&mut self, out: Option<TensorId>, s: Shape, what: &str) -> Result<TensorId> {
        match out {
            Some(o) => {
                let os = self.shape(o);
                if os != s {
                    return Err(Error::invalid(format!("{what}: output view has shape {os:?}, the op produces {s:?}")));
                }
                Ok(o)
            }
            None => Ok(self.tensor(s)),
        }
    }

    /// Convolution with fused bias, activation and optional residual, written to `out`
    /// (a view, e.g. a slot of a concatenation) or to a new tensor.
    pub fn conv(
        &mut self,
        label: &str,
        x: TensorId,
        conv: &Conv2d,
        residual: Option<(TensorId, Residual)>,
        out: Option<TensorId>,
    ) -> Result<TensorId> {
        let xs = self.shape(x);
        if conv.cin() != xs.c {
            return Err(Error::invalid(format!(
                "{label}: convolution expects {} input channels, the input has {}",
                conv.cin(),
                xs.c
            )));
        }
        let (oh, ow) = conv.out_size(xs.h, xs.w);
        if oh == 0 || ow == 0 {
            return Err(Error::invalid(format!("{label}: input {}x{} is too small for the kernel", xs.h, xs.w)));
        }
        let ys = Shape::new(xs.n, conv.cout(), oh, ow);
        let y = self.out_or_new(out, ys, label)?;
        if let Some((r, _)) = residual {
            if self.shape(r) != ys {
                return Err(Error::invalid(format!(
                    "{label}: residual has shape {:?}, the convolution produces {ys:?}",
                    self.shape(r)
                )));
            }
        }
        let (kh, kw) = conv.kernel();
        let u = |v: usize| v as u32;
        let key = ConvKey {
            n: u(xs.n),
            cin: u(xs.c),
            h: u(xs.h),
            w: u(xs.w),
            cout: u(conv.cout()),
            kh: u(kh),
            kw: u(kw),
            sh: u(conv.stride.0),
            sw: u(conv.stride.1),
            ph: u(conv.pad.0),
            pw: u(conv.pad.1),
            dh: u(conv.dilation.0),
            dw: u(conv.dilation.1),
        };
        let res = residual.map(|(r, _)| r);
        let (in_ctot, in_coff) = self.view_of(x);
        let (out_ctot, out_coff) = self.view_of(y);
        let (res_ctot, res_coff) = res.map(|r| self.view_of(r)).unwrap_or((0, 0));
        let params = ConvParams {
            n: key.n,
            cin: key.cin,
            h: key.h,
            w: key.w,
            cout: key.cout,
            oh: u(oh),
            ow: u(ow),
            k: u(conv.cin() * kh * kw),
            kh: key.kh,
            kw: key.kw,
            sh: key.sh,
            sw: key.sw,
            ph: key.ph,
            pw: key.pw,
            dh: key.dh,
            dw: key.dw,
            in_ctot,
            in_coff,
            out_ctot,
            out_coff,
            res_ctot,
            res_coff,
            act: conv.act as u32,
            res_mode: residual.map(|(_, m)| m as u32).unwrap_or(0),
            ..Default::default()
        };
        let op = ConvOp {
            label: label.to_string(),
            key,
            pixels: xs.n * oh * ow,
            params,
            x,
            y,
            res,
            weights: self.add_const(conv.packed_weights()),
            bias: self.add_const(conv.packed_bias()),
            flops: conv.flops(xs.n, oh, ow),
        };
        self.nodes.push(Node::Conv(op, None));
        Ok(y)
    }

    /// The shape of every convolution, in order.
    pub fn conv_keys(&self) -> Vec<ConvKey> {
        self.nodes
            .iter()
            .filter_map(|n| match n {
                Node::Conv(c, _) => Some(c.key),
                _ => None,
            })
            .collect()
    }

    /// Bind convolution `i` (in [`Graph::conv_keys`] order) to `algo` instead of the rule's
    /// choice. Whether the adapter can run it is checked at compile.
    pub fn set_conv_algo(&mut self, i: usize, algo: ConvAlgo) -> Result<()> {
        let conv = self.nodes.iter_mut().filter_map(|n| match n {
            Node::Conv(c, a) => Some((c, a)),
            _ => None,
        });
        let Some((c, a)) = conv.into_iter().nth(i) else {
            return Err(Error::invalid(format!("the graph has no convolution {i}")));
        };
        if !algo.applies(&c.key, true, true) {
            return Err(Error::invalid(format!(
                "{}: the {} algorithm cannot compute this layer",
                c.label,
                algo.name()
            )));
        }
        *a = Some(algo);
        Ok(())
    }

    /// Bind every convolution not yet bound by the rule for this graph's family under
    /// `policy`, and expand each into its dispatches.
    pub(crate) fn lower(&mut self, policy: &ConvPolicy) {
        let nodes = std::mem::take(&mut self.nodes);
        let mut out = Vec::with_capacity(nodes.len());
        for n in nodes {
            match n {
                Node::Kernel(d) => out.push(Node::Kernel(d)),
                Node::Conv(op, algo) => {
                    let algo = algo.unwrap_or_else(|| conv_algo::rule(self.family, policy, &op.key));
                    match algo {
                        ConvAlgo::Winograd | ConvAlgo::WinogradSubgroup => {
                            out.extend(winograd::lower(self, &op, algo).into_iter().map(Node::Kernel))
                        }
                        _ => out.push(Node::Kernel(conv2d::dispatch(&op, algo))),
                    }
                }
            }
        }
        self.nodes = out;
    }

    /// Total floating-point operations of one run (multiply-add = 2).
    pub fn flops(&self) -> f64 {
        self.nodes.iter().map(Node::flops).sum()
    }

    /// Ops so far; a convolution counts its algorithm's dispatches once bound, else one.
    pub fn num_ops(&self) -> usize {
        self.nodes
            .iter()
            .map(|n| match n {
                Node::Conv(_, Some(a)) => a.dispatches(),
                _ => 1,
            })
            .sum()
    }
}
