//! The single-dispatch convolution algorithms, the rule that picks one per layer, and the
//! dispatch each one becomes. `Graph::conv` applies the rule; an autotune (`tune.rs`) may
//! replace the choice at compile time, because every algorithm reads the same packed
//! weights and parameters: only the entry point, the tiling and one binding differ.
use crate::graph::{fold, pad4, Bind, ConvVariant, Dispatch, TensorId};
use crate::kernels::{Kernel, WeightFormat};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConvAlgo {
    /// Portable: 4 oc x 4 px per invocation, no subgroups, no shared memory.
    Direct,
    /// Subgroup broadcast, 32 px x 32 oc per 8-lane workgroup (lavapipe's fastest).
    Subgroup,
    /// Subgroup 1x1 stride-1 as a GEMM with vec4 pixel loads.
    Gemm1x1,
    /// Subgroup, pixel-major, for at most 16 output channels.
    Narrow,
    /// Shared-memory implicit GEMM, 64 px x 64 oc per 16x16 workgroup (GPUs).
    Tiled,
}

impl ConvAlgo {
    pub const ALL: [ConvAlgo; 5] =
        [ConvAlgo::Direct, ConvAlgo::Subgroup, ConvAlgo::Gemm1x1, ConvAlgo::Narrow, ConvAlgo::Tiled];

    pub fn name(self) -> &'static str {
        match self {
            ConvAlgo::Direct => "direct",
            ConvAlgo::Subgroup => "subgroup",
            ConvAlgo::Gemm1x1 => "gemm1x1",
            ConvAlgo::Narrow => "narrow",
            ConvAlgo::Tiled => "tiled",
        }
    }

    pub fn parse(s: &str) -> Option<ConvAlgo> {
        ConvAlgo::ALL.into_iter().find(|a| a.name() == s)
    }

    /// Whether this algorithm can run layer `k` on an adapter with (or without) 8-lane
    /// subgroups, and with (or without) room for the tiled kernel's workgroup.
    pub fn applies(self, k: &ConvKey, subgroup8: bool, tiled_fits: bool) -> bool {
        match self {
            ConvAlgo::Direct => true,
            ConvAlgo::Tiled => tiled_fits,
            ConvAlgo::Subgroup => subgroup8,
            ConvAlgo::Gemm1x1 => {
                subgroup8 && (k.kh, k.kw, k.sh, k.sw, k.ph, k.pw) == (1, 1, 1, 1, 0, 0) && (k.h * k.w).is_multiple_of(4)
            }
            ConvAlgo::Narrow => subgroup8 && k.cout <= 16,
        }
    }
}

/// The shape of a convolution layer: what its speed depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConvKey {
    pub n: u32,
    pub cin: u32,
    pub h: u32,
    pub w: u32,
    pub cout: u32,
    pub kh: u32,
    pub kw: u32,
    pub sh: u32,
    pub sw: u32,
    pub ph: u32,
    pub pw: u32,
    pub dh: u32,
    pub dw: u32,
}

impl ConvKey {
    /// A stable text form, the key of the on-disk autotune cache.
    pub fn id(&self) -> String {
        format!(
            "n{} c{} {}x{} -> {} k{}x{} s{}x{} p{}x{} d{}x{}",
            self.n,
            self.cin,
            self.h,
            self.w,
            self.cout,
            self.kh,
            self.kw,
            self.sh,
            self.sw,
            self.ph,
            self.pw,
            self.dh,
            self.dw
        )
    }
}

/// A convolution as recorded in a graph, before an algorithm is bound to it.
#[derive(Clone, Debug)]
pub(crate) struct ConvOp {
    pub key: ConvKey,
    /// Output pixels over the batch (n x OH x OW).
    pub pixels: usize,
    /// The kernel parameters (struct P of conv2d.wgsl) without `tiles_x`.
    pub params: Vec<u32>,
    pub x: TensorId,
    pub y: TensorId,
    pub res: Option<TensorId>,
    pub weights: usize,
    pub bias: usize,
    pub flops: f64,
}

/// The algorithm for layer `k` by rule. `HPPS_CONV_GEMM=0` and `HPPS_CONV_NARROW=0` turn the
/// special cases off, for A/B measurements.
pub fn rule(variant: ConvVariant, k: &ConvKey) -> ConvAlgo {
    let off = |var: &str| std::env::var(var).as_deref() == Ok("0");
    match variant {
        ConvVariant::Direct => ConvAlgo::Direct,
        ConvVariant::Tiled => ConvAlgo::Tiled,
        ConvVariant::Subgroup if ConvAlgo::Narrow.applies(k, true, false) && !off("HPPS_CONV_NARROW") => {
            ConvAlgo::Narrow
        }
        ConvVariant::Subgroup if ConvAlgo::Gemm1x1.applies(k, true, false) && !off("HPPS_CONV_GEMM") => {
            ConvAlgo::Gemm1x1
        }
        ConvVariant::Subgroup => ConvAlgo::Subgroup,
    }
}

/// The dispatch that runs `op` with `algo`.
pub(crate) fn dispatch(label: &str, op: &ConvOp, algo: ConvAlgo) -> Dispatch {
    let pixels = op.pixels;
    let cout4 = op.key.cout.div_ceil(4) as usize;
    let f32w = WeightFormat::F32;
    let (kernel, entry, px_tile, groups_y) = match algo {
        ConvAlgo::Direct => (Kernel::ConvDirect(f32w), "main", 256, cout4),
        ConvAlgo::Subgroup => (Kernel::ConvSubgroup(f32w), "main", 32, cout4.div_ceil(8)),
        ConvAlgo::Gemm1x1 => (Kernel::ConvSubgroup(f32w), "gemm1x1", 32, cout4.div_ceil(8)),
        ConvAlgo::Narrow => (Kernel::ConvSubgroup(f32w), "narrow", 64, 1),
        ConvAlgo::Tiled => (Kernel::ConvTiled(f32w), "main", 64, cout4.div_ceil(16)),
    };
    let (gx, gz, tiles_x) = fold(pixels.div_ceil(px_tile));
    let mut params = op.params.clone();
    params.push(tiles_x);
    let mut reads = vec![op.x];
    reads.extend(op.res);
    let x_binding = if algo == ConvAlgo::Gemm1x1 { 6 } else { 0 };
    Dispatch {
        kernel,
        entry,
        label: label.to_string(),
        params: pad4(params),
        binds: vec![
            (x_binding, Bind::Tensor(op.x)),
            (1, Bind::Const(op.weights)),
            (2, Bind::Const(op.bias)),
            (3, Bind::Tensor(op.y)),
            (4, op.res.map(Bind::Tensor).unwrap_or(Bind::Dummy)),
            (5, Bind::Params),
        ],
        reads,
        writes: vec![op.y],
        groups: [gx, groups_y as u32, gz],
        flops: op.flops,
    }
}
