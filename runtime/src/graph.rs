//! A network as a list of dispatches over virtual tensors.
//!
//! Model loaders call the builder methods (`conv`, `maxpool`, `add`, ...) in execution
//! order. Each call appends one dispatch record: the kernel entry point, its uniform
//! parameters, its bindings and its grid. Nothing touches the GPU until
//! [`crate::Executable::compile`], which plans memory by liveness and creates every buffer,
//! bind group and pipeline once.
//!
//! Tensors are NCHW f32. A tensor is a channel view (offset `coff`, `c` channels) of a root
//! allocation with `ctot` channels, so a producer can write straight into its slot of a
//! concatenation and Concat costs nothing.
use crate::conv_algo::{self, ConvKey, ConvOp};
use crate::error::{Error, Result};
use crate::kernels::Kernel;
use crate::layers::{Act, Conv2d, Residual};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TensorId(pub(crate) usize);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RootId(pub(crate) usize);

/// Shape of a tensor, NCHW. Vectors are [n, c, 1, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    pub n: usize,
    pub c: usize,
    pub h: usize,
    pub w: usize,
}

impl Shape {
    pub fn new(n: usize, c: usize, h: usize, w: usize) -> Shape {
        Shape { n, c, h, w }
    }
    pub fn numel(&self) -> usize {
        self.n * self.c * self.h * self.w
    }
    pub fn dims(&self) -> Vec<usize> {
        vec![self.n, self.c, self.h, self.w]
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Root {
    pub n: usize,
    pub ctot: usize,
    pub h: usize,
    pub w: usize,
    /// Extra f32 elements for roots that are not NCHW (pred, keypoints); 0 otherwise.
    pub flat: usize,
}

impl Root {
    pub fn numel(&self) -> usize {
        if self.flat > 0 {
            self.flat
        } else {
            self.n * self.ctot * self.h * self.w
        }
    }
}

#[derive(Clone, Debug)]
pub(crate) struct TensorInfo {
    pub shape: Shape,
    pub root: usize,
    pub coff: usize,
}

/// What a binding slot refers to.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Bind {
    /// A tensor's root allocation (whole buffer; kernels index with ctot/coff).
    Tensor(TensorId),
    /// A constant buffer uploaded once at compile (weights, bias).
    Const(usize),
    /// The op's uniform parameters.
    Params,
    /// A placeholder for an unused optional binding.
    Dummy,
}

#[derive(Clone, Debug)]
pub(crate) struct Dispatch {
    pub kernel: Kernel,
    pub entry: &'static str,
    pub label: String,
    pub params: Vec<u32>,
    pub binds: Vec<(u32, Bind)>,
    pub reads: Vec<TensorId>,
    pub writes: Vec<TensorId>,
    pub groups: [u32; 3],
    pub flops: f64,
}

/// WebGPU guarantees at least this many workgroups per dimension on every device; larger
/// 1-D grids are folded into x and z and the kernels rebuild the index from `tiles_x`.
pub const MAX_GROUPS: u32 = 65535;

pub(crate) fn fold(groups: usize) -> (u32, u32, u32) {
    let g = groups.max(1) as u64;
    let x = g.min(MAX_GROUPS as u64);
    let z = g.div_ceil(x);
    (x as u32, z as u32, x as u32)
}

pub(crate) fn pad4(mut v: Vec<u32>) -> Vec<u32> {
    while !v.len().is_multiple_of(4) {
        v.push(0);
    }
    v
}

/// Which conv entry point a graph uses. Chosen per adapter when the graph is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConvVariant {
    /// Portable: no subgroups, no shared memory.
    Direct,
    /// 8-lane subgroup broadcast, no shared memory: fastest on lavapipe.
    Subgroup,
    /// Shared-memory tiled implicit GEMM (16x16 workgroups): for real GPUs.
    Tiled,
}

pub struct Graph {
    pub(crate) roots: Vec<Root>,
    pub(crate) tensors: Vec<TensorInfo>,
    pub(crate) consts: Vec<Vec<f32>>,
    pub(crate) ops: Vec<Dispatch>,
    pub(crate) inputs: Vec<(String, TensorId)>,
    pub(crate) outputs: Vec<(String, TensorId)>,
    /// Every convolution (op index, layer), so that compile can swap its algorithm.
    pub(crate) conv_ops: Vec<(usize, ConvOp)>,
    pub conv_variant: ConvVariant,
}

impl Graph {
    pub fn new(conv_variant: ConvVariant) -> Graph {
        Graph {
            roots: vec![],
            tensors: vec![],
            consts: vec![],
            ops: vec![],
            inputs: vec![],
            outputs: vec![],
            conv_ops: vec![],
            conv_variant,
        }
    }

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

    fn flat_tensor(&mut self, s: Shape, numel: usize) -> TensorId {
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

    fn root_of(&self, t: TensorId) -> &Root {
        &self.roots[self.tensors[t.0].root]
    }
    fn ctot(&self, t: TensorId) -> u32 {
        self.root_of(t).ctot as u32
    }
    fn coff(&self, t: TensorId) -> u32 {
        self.tensors[t.0].coff as u32
    }

    pub(crate) fn add_const(&mut self, data: Vec<f32>) -> usize {
        self.consts.push(data);
        self.consts.len() - 1
    }

    fn out_or_new(&mut self, out: Option<TensorId>, s: Shape, what: &str) -> Result<TensorId> {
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
        if crate::winograd::applies(conv, xs, self.conv_variant) {
            return self.conv_winograd(label, x, conv, residual, y);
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
        let (res_t, res_mode) = match residual {
            Some((r, m)) => (Some(r), m as u32),
            None => (None, 0),
        };
        let params = vec![
            key.n,
            key.cin,
            key.h,
            key.w,
            key.cout,
            u(oh),
            u(ow),
            u(conv.cin() * kh * kw),
            key.kh,
            key.kw,
            key.sh,
            key.sw,
            key.ph,
            key.pw,
            key.dh,
            key.dw,
            self.ctot(x),
            self.coff(x),
            self.ctot(y),
            self.coff(y),
            res_t.map(|r| self.ctot(r)).unwrap_or(0),
            res_t.map(|r| self.coff(r)).unwrap_or(0),
            conv.act as u32,
            res_mode,
        ];
        let op = ConvOp {
            key,
            pixels: xs.n * oh * ow,
            params,
            x,
            y,
            res: res_t,
            weights: self.add_const(conv.packed_weights()),
            bias: self.add_const(conv.packed_bias()),
            flops: conv.flops(xs.n, oh, ow),
        };
        let algo = conv_algo::rule(self.conv_variant, &key);
        self.ops.push(conv_algo::dispatch(label, &op, algo));
        self.conv_ops.push((self.ops.len() - 1, op));
        Ok(y)
    }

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
        // One invocation per run of 4 elements of a row, 64 per workgroup (elementwise.wgsl).
        let (gx, gz, tiles_x) = fold((ys.n * ys.c * ys.h * ys.w.div_ceil(4)).div_ceil(64));
        let params = pad4(vec![
            ys.n as u32,
            ys.c as u32,
            ys.h as u32,
            ys.w as u32,
            self.ctot(a),
            self.coff(a),
            b.map(|b| self.ctot(b)).unwrap_or(0),
            b.map(|b| self.coff(b)).unwrap_or(0),
            self.ctot(y),
            self.coff(y),
            f as u32,
            act as u32,
            bh as u32,
            bw as u32,
            tiles_x,
        ]);
        let mut binds = vec![(0, Bind::Tensor(a)), (2, Bind::Tensor(y)), (3, Bind::Params)];
        let mut reads = vec![a];
        if let Some(b) = b {
            binds.push((1, Bind::Tensor(b)));
            reads.push(b);
        }
        self.ops.push(Dispatch {
            kernel: Kernel::Elementwise,
            entry,
            label: label.to_string(),
            params,
            binds,
            reads,
            writes: vec![y],
            groups: [gx, 1, gz],
            flops: ys.numel() as f64,
        });
    }

    /// Nearest upsample by an integer factor `f` (f = 1 copies, e.g. into a concat slot).
    pub fn upsample(&mut self, label: &str, x: TensorId, f: usize, out: Option<TensorId>) -> Result<TensorId> {
        let xs = self.shape(x);
        let y = self.out_or_new(out, Shape::new(xs.n, xs.c, xs.h * f, xs.w * f), label)?;
        self.elementwise(label, "upsample", x, None, y, f, Act::Identity, xs.h, xs.w);
        Ok(y)
    }

    /// y = act(a + nearest_upsample(b, f)); b must be a's size divided by f.
    pub fn add(&mut self, label: &str, a: TensorId, b: TensorId, f: usize, act: Act) -> Result<TensorId> {
        let (as_, bs) = (self.shape(a), self.shape(b));
        if bs.n != as_.n || bs.c != as_.c || bs.h * f != as_.h || bs.w * f != as_.w {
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
        // One invocation per run of 4 outputs of a row, 64 per workgroup (pool.wgsl).
        let (gx, gz, tiles_x) = fold((ys.n * ys.c * ys.h * ys.w.div_ceil(4)).div_ceil(64));
        let params = pad4(vec![
            xs.n as u32,
            xs.c as u32,
            xs.h as u32,
            xs.w as u32,
            oh as u32,
            ow as u32,
            k as u32,
            s as u32,
            pad as u32,
            self.ctot(x),
            self.coff(x),
            self.ctot(y),
            self.coff(y),
            tiles_x,
        ]);
        self.pool_op(label, "maxpool", params, x, y, [gx, 1, gz], (ys.numel() * k * k) as f64);
        Ok(y)
    }

    /// Global average pool: [n, c, h, w] -> [n, c, 1, 1].
    pub fn global_avg(&mut self, label: &str, x: TensorId) -> TensorId {
        let xs = self.shape(x);
        let y = self.tensor(Shape::new(xs.n, xs.c, 1, 1));
        let (gx, gz, tiles_x) = fold((xs.n * xs.c).div_ceil(64));
        let params = pad4(vec![
            xs.n as u32,
            xs.c as u32,
            xs.h as u32,
            xs.w as u32,
            1,
            1,
            0,
            0,
            0,
            self.ctot(x),
            self.coff(x),
            xs.c as u32,
            0,
            tiles_x,
        ]);
        self.pool_op(label, "global_avg", params, x, y, [gx, 1, gz], xs.numel() as f64);
        y
    }

    /// A pool.wgsl dispatch: x (binding 0) -> y (binding 1), parameters at binding 2.
    #[allow(clippy::too_many_arguments)]
    fn pool_op(
        &mut self,
        label: &str,
        entry: &'static str,
        params: Vec<u32>,
        x: TensorId,
        y: TensorId,
        groups: [u32; 3],
        flops: f64,
    ) {
        self.ops.push(Dispatch {
            kernel: Kernel::Pool,
            entry,
            label: label.to_string(),
            params,
            binds: vec![(0, Bind::Tensor(x)), (1, Bind::Tensor(y)), (2, Bind::Params)],
            reads: vec![x],
            writes: vec![y],
            groups,
            flops,
        });
    }

    /// Fully connected: x [n, k, 1, 1] (a whole tensor), weight [m, k], bias [m].
    pub fn linear(&mut self, label: &str, x: TensorId, weight: &[f32], bias: &[f32], act: Act) -> Result<TensorId> {
        let xs = self.shape(x);
        let k = xs.c * xs.h * xs.w;
        let m = bias.len();
        if weight.len() != m * k || self.ctot(x) as usize != xs.c || self.coff(x) != 0 {
            return Err(Error::invalid(format!(
                "{label}: linear layer of {} weights and {m} outputs does not fit an input of {k} features",
                weight.len()
            )));
        }
        let y = self.tensor(Shape::new(xs.n, m, 1, 1));
        let (gx, gz, tiles_x) = fold((xs.n * m).div_ceil(64));
        let wi = self.add_const(weight.to_vec());
        let bi = self.add_const(bias.to_vec());
        self.ops.push(Dispatch {
            kernel: Kernel::Linear,
            entry: "linear",
            label: label.to_string(),
            params: pad4(vec![xs.n as u32, k as u32, m as u32, act as u32, tiles_x]),
            binds: vec![
                (0, Bind::Tensor(x)),
                (1, Bind::Const(wi)),
                (2, Bind::Const(bi)),
                (3, Bind::Tensor(y)),
                (4, Bind::Params),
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
        let (gx, gz, tiles_x) = fold(xs.n.div_ceil(64));
        self.ops.push(Dispatch {
            kernel: Kernel::Linear,
            entry: "softmax",
            label: label.to_string(),
            params: pad4(vec![xs.n as u32, m as u32, m as u32, 0, tiles_x]),
            binds: vec![(0, Bind::Tensor(x)), (3, Bind::Tensor(y)), (4, Bind::Params)],
            reads: vec![x],
            writes: vec![y],
            groups: [gx, 1, gz],
            flops: (3 * xs.n * m) as f64,
        });
        y
    }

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
        if na == 0 || na > 4 || xs.c != na * no || a_base + na * xs.h * xs.w > ps.c {
            return Err(Error::invalid(format!(
                "{label}: a head of {} channels does not match {na} anchors x {no} outputs",
                xs.c
            )));
        }
        let mut anc = [0f32; 8];
        for (i, (w, h)) in anchors.iter().enumerate() {
            anc[2 * i] = *w;
            anc[2 * i + 1] = *h;
        }
        let (gx, gz, tiles_x) = fold((xs.n * na * xs.h * xs.w).div_ceil(64));
        let mut params = vec![
            xs.n as u32,
            na as u32,
            no as u32,
            xs.h as u32,
            xs.w as u32,
            ps.c as u32,
            a_base as u32,
            stride.to_bits(),
            self.ctot(x),
            self.coff(x),
            tiles_x,
            0,
        ];
        params.extend(anc.iter().map(|v| v.to_bits()));
        self.ops.push(Dispatch {
            kernel: Kernel::Detect,
            entry: "detect",
            label: label.to_string(),
            params,
            binds: vec![(0, Bind::Tensor(x)), (1, Bind::Tensor(pred)), (2, Bind::Params)],
            reads: vec![x, pred],
            writes: vec![pred],
            groups: [gx, 1, gz],
            flops: xs.numel() as f64,
        });
        Ok(())
    }

    /// HRNet heatmap decode: heatmaps [n, k, h, w] and per-crop (cx, cy, sx, sy) in `cs`
    /// (an input of shape [n, 4, 1, 1]) give keypoints [n, k, 3] = (x, y, maxval) in
    /// original image pixels.
    pub fn heatmap_decode(&mut self, label: &str, hm: TensorId, cs: TensorId) -> Result<TensorId> {
        let hs = self.shape(hm);
        if self.coff(hm) != 0 || self.ctot(hm) as usize != hs.c || self.shape(cs) != Shape::new(hs.n, 4, 1, 1) {
            return Err(Error::invalid(format!("{label}: heatmap decode needs whole heatmaps and [n,4] crops")));
        }
        let y = self.flat_tensor(Shape::new(hs.n, hs.c, 3, 1), hs.n * hs.c * 3);
        self.ops.push(Dispatch {
            kernel: Kernel::Heatmap,
            entry: "decode",
            label: label.to_string(),
            params: vec![hs.n as u32, hs.c as u32, hs.h as u32, hs.w as u32],
            binds: vec![(0, Bind::Tensor(hm)), (1, Bind::Tensor(cs)), (2, Bind::Tensor(y)), (3, Bind::Params)],
            reads: vec![hm, cs],
            writes: vec![y],
            groups: [(hs.n * hs.c) as u32, 1, 1],
            flops: hs.numel() as f64,
        });
        if hs.n * hs.c > MAX_GROUPS as usize {
            return Err(Error::invalid(format!("{label}: more than {MAX_GROUPS} heatmaps in one batch")));
        }
        Ok(y)
    }

    /// Total floating-point operations of one run (multiply-add = 2).
    pub fn flops(&self) -> f64 {
        self.ops.iter().map(|o| o.flops).sum()
    }

    pub fn num_ops(&self) -> usize {
        self.ops.len()
    }
}
