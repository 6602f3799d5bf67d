//! kernels/conv2d.wgsl (parameters, bindings, shared loads and the fused epilogue) and the
//! single-dispatch algorithms built on it: conv2d_direct.wgsl, conv2d_subgroup.wgsl
//! (`main`, `gemm1x1`, `narrow`) and conv2d_tiled.wgsl, each with weights through one of
//! the conv_weights_*.wgsl parts. Here are the params mirror, the slots, the builder of one
//! dispatch (the layer comes from [`crate::Graph::conv`]) and the CPU reference [`conv2d`],
//! which the Winograd kernels are checked against as well.
use crate::conv_algo::{ConvAlgo, ConvKey};
use crate::ir::{fold, params, Bind, Dispatch, Params, Shape, TensorId};
use crate::layers::{Conv2d, Residual};
use crate::ops::{act, Kernel, ShaderModule};
use crate::reference::Tensor;

pub(crate) const SRC: &str = include_str!("../../../kernels/conv2d.wgsl");

pub(crate) const DIRECT: ShaderModule = ShaderModule {
    name: "conv2d_direct",
    parts: &[act::SRC, SRC, include_str!("../../../kernels/conv2d_direct.wgsl")],
    entries: &["main"],
    needs_subgroups: false,
    conv_weights: true,
    f16_arith: true,
    overrides: &[("WG", DIRECT_WG as u32)],
    shape: &[("DIRECT_PX", DIRECT_PX as u32)],
};

/// Invocations per workgroup of the direct kernel; each makes DIRECT_PX pixels x 4 channels.
const DIRECT_WG: usize = 64;
const DIRECT_PX: usize = 4;
/// The subgroup kernels' tiles: `main` and `gemm1x1` cover 32 pixels (4 groups of 8 lanes) x
/// 8 channel vec4s (one per lane); `narrow` 64 pixels x all (at most 16) channels.
const SUBGROUP_PX: usize = 32;
const SUBGROUP_OC4: usize = 8;
const NARROW_PX: usize = 64;
/// The tiled kernel's 16 x 16 workgroup covers 64 pixels x 16 channel vec4s.
const TILED_PX: usize = 64;
const TILED_OC4: usize = 16;

pub(crate) const SUBGROUP: ShaderModule = ShaderModule {
    name: "conv2d_subgroup",
    parts: &[act::SRC, SRC, include_str!("../../../kernels/conv2d_subgroup.wgsl")],
    entries: &["main", "gemm1x1", "narrow"],
    needs_subgroups: true,
    conv_weights: true,
    f16_arith: false,
    overrides: &[],
    shape: &[("SG_PX", SUBGROUP_PX as u32), ("SG_OC4", SUBGROUP_OC4 as u32), ("NARROW_PX", NARROW_PX as u32)],
};

pub(crate) const TILED: ShaderModule = ShaderModule {
    name: "conv2d_tiled",
    parts: &[act::SRC, SRC, include_str!("../../../kernels/conv2d_tiled.wgsl")],
    entries: &["main"],
    needs_subgroups: false,
    conv_weights: true,
    f16_arith: true,
    overrides: &[],
    shape: &[("TILED_PX", TILED_PX as u32), ("TILED_OC4", TILED_OC4 as u32)],
};

/// Binding slots of conv2d.wgsl (and of the Winograd kernels, which share it).
pub(crate) mod slot {
    pub const X: u32 = 0;
    /// Packed weights: converted to f16 at compile for the f16 weight formats.
    pub const WEIGHTS: u32 = 1;
    pub const BIAS: u32 = 2;
    pub const Y: u32 = 3;
    pub const RES: u32 = 4;
    pub const PARAMS: u32 = 5;
    /// `x` as vec4s (gemm1x1's vector loads); Winograd's transformed input.
    pub const XV: u32 = 6;
    /// Winograd's GEMM output.
    pub const M: u32 = 7;
}

params! {
    /// Mirror of `struct P` in kernels/conv2d.wgsl. `k` is the reduction length
    /// (cin x kh x kw; cin for the Winograd GEMM); views are (ctot, coff) pairs.
    pub(crate) struct ConvParams = "P" in DIRECT {
        n: u32, cin: u32, h: u32, w: u32,
        cout: u32, oh: u32, ow: u32, k: u32,
        kh: u32, kw: u32, sh: u32, sw: u32,
        ph: u32, pw: u32, dh: u32, dw: u32,
        in_ctot: u32, in_coff: u32, out_ctot: u32, out_coff: u32,
        res_ctot: u32, res_coff: u32, act: u32, res_mode: u32,
        tiles_x: u32, _p0: u32, _p1: u32, _p2: u32,
    }
}

/// Output pixels per workgroup and output channels per workgroup of each algorithm.
const fn tile(algo: ConvAlgo) -> (usize, usize) {
    match algo {
        ConvAlgo::Direct => (DIRECT_WG * DIRECT_PX, 4),
        ConvAlgo::Subgroup | ConvAlgo::Gemm1x1 => (SUBGROUP_PX, SUBGROUP_OC4 * 4),
        // One workgroup covers all (at most 16) output channels.
        ConvAlgo::Narrow => (NARROW_PX, usize::MAX),
        ConvAlgo::Tiled => (TILED_PX, TILED_OC4 * 4),
        ConvAlgo::Winograd | ConvAlgo::WinogradSubgroup => (0, 0),
    }
}

/// A convolution as recorded in a graph, before an algorithm is bound to it.
#[derive(Clone, Debug)]
pub(crate) struct ConvOp {
    pub label: String,
    pub key: ConvKey,
    /// Output pixels over the batch (n x OH x OW).
    pub pixels: usize,
    /// The kernel parameters without `tiles_x` (set per dispatch).
    pub params: ConvParams,
    pub x: TensorId,
    pub y: TensorId,
    pub res: Option<TensorId>,
    /// Packed weights and bias (constants of the graph).
    pub weights: usize,
    pub bias: usize,
    pub flops: f64,
}

/// The one dispatch that runs `op` with a single-dispatch `algo`.
pub(crate) fn dispatch(op: &ConvOp, algo: ConvAlgo) -> Dispatch {
    let (kernel, entry) = match algo {
        ConvAlgo::Direct => (Kernel::of(&DIRECT), "main"),
        ConvAlgo::Subgroup => (Kernel::of(&SUBGROUP), "main"),
        ConvAlgo::Gemm1x1 => (Kernel::of(&SUBGROUP), "gemm1x1"),
        ConvAlgo::Narrow => (Kernel::of(&SUBGROUP), "narrow"),
        ConvAlgo::Tiled => (Kernel::of(&TILED), "main"),
        ConvAlgo::Winograd | ConvAlgo::WinogradSubgroup => unreachable!("Winograd has its own lowering"),
    };
    let (px_tile, oc_tile) = tile(algo);
    let groups_y = if oc_tile == usize::MAX { 1 } else { (op.key.cout as usize).div_ceil(oc_tile) };
    let (gx, gz, tiles_x) = fold(op.pixels.div_ceil(px_tile));
    let params = ConvParams { tiles_x, ..op.params };
    let mut reads = vec![op.x];
    reads.extend(op.res);
    let x_binding = if algo == ConvAlgo::Gemm1x1 { slot::XV } else { slot::X };
    Dispatch {
        kernel,
        entry,
        label: op.label.clone(),
        params: params.words(),
        binds: vec![
            (x_binding, Bind::Tensor(op.x)),
            (slot::WEIGHTS, Bind::Const(op.weights)),
            (slot::BIAS, Bind::Const(op.bias)),
            (slot::Y, Bind::Tensor(op.y)),
            (slot::RES, op.res.map(Bind::Tensor).unwrap_or(Bind::Dummy)),
            (slot::PARAMS, Bind::Params),
        ],
        reads,
        writes: vec![op.y],
        groups: [gx, groups_y as u32, gz],
        flops: op.flops,
    }
}

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// CPU reference of [`crate::Graph::conv`]: convolution, bias, activation and an optional
/// residual joined where [`Residual`] says; weights read in PyTorch's layout, not packed.
pub fn conv2d(x: &Tensor, conv: &Conv2d, residual: Option<(&Tensor, Residual)>) -> Tensor {
    let s = x.shape;
    let (kh, kw) = conv.kernel();
    let (oh, ow) = conv.out_size(s.h, s.w);
    let cout = conv.cout();
    let mut out = vec![0.0; s.n * cout * oh * ow];
    for n in 0..s.n {
        for o in 0..cout {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = conv.bias[o] as f64;
                    for c in 0..s.c {
                        for ky in 0..kh {
                            let iy = (oy * conv.stride.0 + ky * conv.dilation.0) as isize - conv.pad.0 as isize;
                            if iy < 0 || iy >= s.h as isize {
                                continue;
                            }
                            for kx in 0..kw {
                                let ix = (ox * conv.stride.1 + kx * conv.dilation.1) as isize - conv.pad.1 as isize;
                                if ix < 0 || ix >= s.w as isize {
                                    continue;
                                }
                                let wv = conv.weight.data[((o * s.c + c) * kh + ky) * kw + kx] as f64;
                                acc += wv * x.at(n, c, iy as usize, ix as usize);
                            }
                        }
                    }
                    let i = ((n * cout + o) * oh + oy) * ow + ox;
                    out[i] = match residual {
                        None => conv.act.apply(acc),
                        Some((r, Residual::BeforeAct)) => conv.act.apply(acc + r.data[i]),
                        Some((r, Residual::AfterAct)) => conv.act.apply(acc) + r.data[i],
                    };
                }
            }
        }
    }
    Tensor::new(Shape::new(s.n, cout, oh, ow), out)
}
