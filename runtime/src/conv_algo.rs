//! The convolution algorithms, and the rule that picks one per layer from the graph's kernel
//! family, the device's [`ConvPolicy`] and the layer's shape. `Executable::compile` applies
//! the rule to every convolution an autotune (`tune.rs`) has not already bound: every
//! algorithm reads the same packed weights and parameters.
use crate::options::{ConvPolicy, ConvVariant, Winograd};

/// A way to compute one convolution layer; each names the WGSL kernel and entry point it
/// dispatches.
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
    /// Winograd F(2x2, 3x3) with the portable batched GEMM: three dispatches.
    Winograd,
    /// Winograd F(2x2, 3x3) with the subgroup-broadcast GEMM.
    WinogradSubgroup,
}

impl ConvAlgo {
    /// Every algorithm, the candidates an autotune times.
    pub const ALL: [ConvAlgo; 7] = [
        ConvAlgo::Direct,
        ConvAlgo::Subgroup,
        ConvAlgo::Gemm1x1,
        ConvAlgo::Narrow,
        ConvAlgo::Tiled,
        ConvAlgo::Winograd,
        ConvAlgo::WinogradSubgroup,
    ];

    /// The name in the autotune cache and the benchmark tables.
    pub fn name(self) -> &'static str {
        match self {
            ConvAlgo::Direct => "direct",
            ConvAlgo::Subgroup => "subgroup",
            ConvAlgo::Gemm1x1 => "gemm1x1",
            ConvAlgo::Narrow => "narrow",
            ConvAlgo::Tiled => "tiled",
            ConvAlgo::Winograd => "winograd",
            ConvAlgo::WinogradSubgroup => "winograd-subgroup",
        }
    }

    /// The algorithm whose [`name`](ConvAlgo::name) is `s`.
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
            ConvAlgo::Winograd => winograd_legal(k),
            ConvAlgo::WinogradSubgroup => subgroup8 && winograd_legal(k),
        }
    }

    /// The number of dispatches this algorithm records for one layer.
    pub fn dispatches(self) -> usize {
        match self {
            ConvAlgo::Winograd | ConvAlgo::WinogradSubgroup => 3,
            _ => 1,
        }
    }
}

/// The shape of a convolution layer: what its speed depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConvKey {
    /// Batch.
    pub n: u32,
    /// Input channels (of the layer, not of the root it reads a view of).
    pub cin: u32,
    /// Input height.
    pub h: u32,
    /// Input width.
    pub w: u32,
    /// Output channels.
    pub cout: u32,
    /// Kernel height.
    pub kh: u32,
    /// Kernel width.
    pub kw: u32,
    /// Stride, vertical.
    pub sh: u32,
    /// Stride, horizontal.
    pub sw: u32,
    /// Zero padding, top and bottom.
    pub ph: u32,
    /// Zero padding, left and right.
    pub pw: u32,
    /// Dilation, vertical.
    pub dh: u32,
    /// Dilation, horizontal.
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

    /// The output (height, width).
    pub fn out_size(&self) -> (u32, u32) {
        let o = |i: u32, k: u32, s: u32, p: u32, d: u32| (i + 2 * p).saturating_sub(d * (k - 1) + 1) / s + 1;
        (o(self.h, self.kh, self.sh, self.ph, self.dh), o(self.w, self.kw, self.sw, self.pw, self.dw))
    }

    /// Winograd's 2x2 output tiles over the batch.
    pub fn winograd_tiles(&self) -> usize {
        let (oh, ow) = self.out_size();
        self.n as usize * oh.div_ceil(2) as usize * ow.div_ceil(2) as usize
    }
}

/// Winograd intermediates larger than this would exceed the storage-binding size WebGPU
/// guarantees by default; such layers stay on the single-dispatch kernels.
pub(crate) const WINOGRAD_MAX_INTERMEDIATE_BYTES: usize = 128 << 20;

/// Whether Winograd F(2x2, 3x3) computes this layer exactly like the direct kernels.
pub fn winograd_legal(k: &ConvKey) -> bool {
    if (k.kh, k.kw, k.sh, k.sw, k.dh, k.dw) != (3, 3, 1, 1, 1, 1) || k.ph > 2 || k.pw > 2 {
        return false;
    }
    let (oh, ow) = k.out_size();
    let pad = crate::ops::winograd::padded_tiles(k.winograd_tiles());
    let v_bytes = 16 * k.cin as usize * pad * 4;
    let m_bytes = 16 * (k.cout as usize).div_ceil(4) * 4 * pad * 4;
    oh > 0 && ow > 0 && v_bytes <= WINOGRAD_MAX_INTERMEDIATE_BYTES && m_bytes <= WINOGRAD_MAX_INTERMEDIATE_BYTES
}

/// Where Winograd pays, from `cargo bench --bench conv` on lavapipe (benches/winograd.md).
/// Subgroup GEMM: faster from 64 input and output channels over at least 400 tiles (e.g.
/// 40x40 at batch 1), 1.3-1.9x there; with 32 channels its 32-step reduction is too short to
/// pay for the two transforms (up to 1.7x slower), and under 400 tiles it only ties.
/// Portable GEMM: 2.4-5.5x faster than the portable direct kernel on every measured shape
/// (16-256 channels, 8x6 to 160x160), so it is used from 16 channels. With the tiled
/// kernel (GPUs) it stays off until measured there (`Winograd::Always` forces it).
fn winograd_pays(family: ConvVariant, k: &ConvKey) -> bool {
    match family {
        ConvVariant::Subgroup => k.cin >= 64 && k.cout >= 64 && k.winograd_tiles() >= 400,
        ConvVariant::Direct => k.cin >= 16 && k.cout >= 16,
        ConvVariant::Tiled => false,
    }
}

/// The algorithm for layer `k` in a graph of kernel family `family` under `policy`.
pub fn rule(family: ConvVariant, policy: &ConvPolicy, k: &ConvKey) -> ConvAlgo {
    let winograd = match policy.winograd {
        Winograd::Never => false,
        Winograd::Always => winograd_legal(k),
        Winograd::Auto => winograd_legal(k) && winograd_pays(family, k),
    };
    match family {
        ConvVariant::Subgroup if winograd => ConvAlgo::WinogradSubgroup,
        _ if winograd => ConvAlgo::Winograd,
        ConvVariant::Direct => ConvAlgo::Direct,
        ConvVariant::Tiled => ConvAlgo::Tiled,
        ConvVariant::Subgroup if policy.narrow && ConvAlgo::Narrow.applies(k, true, false) => ConvAlgo::Narrow,
        ConvVariant::Subgroup if policy.gemm1x1 && ConvAlgo::Gemm1x1.applies(k, true, false) => ConvAlgo::Gemm1x1,
        ConvVariant::Subgroup => ConvAlgo::Subgroup,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(cin: u32, cout: u32, k: u32, s: u32, p: u32, hw: u32) -> ConvKey {
        ConvKey {
            n: 1,
            cin,
            h: hw,
            w: hw,
            cout,
            kh: k,
            kw: k,
            sh: s,
            sw: s,
            ph: p,
            pw: p,
            dh: 1,
            dw: 1,
        }
    }

    #[test]
    fn the_policy_switches_what_it_names_and_nothing_else() {
        let p = ConvPolicy::default();
        let narrow = key(32, 16, 1, 1, 0, 12);
        assert_eq!(rule(ConvVariant::Subgroup, &p, &narrow), ConvAlgo::Narrow);
        let off = ConvPolicy { narrow: false, ..p };
        assert_eq!(rule(ConvVariant::Subgroup, &off, &narrow), ConvAlgo::Gemm1x1);
        let off = ConvPolicy { narrow: false, gemm1x1: false, ..p };
        assert_eq!(rule(ConvVariant::Subgroup, &off, &narrow), ConvAlgo::Subgroup);
        let big3 = key(64, 64, 3, 1, 1, 40);
        assert_eq!(rule(ConvVariant::Subgroup, &p, &big3), ConvAlgo::WinogradSubgroup);
        assert_eq!(rule(ConvVariant::Direct, &p, &big3), ConvAlgo::Winograd);
        assert_eq!(rule(ConvVariant::Tiled, &p, &big3), ConvAlgo::Tiled);
        let never = ConvPolicy { winograd: Winograd::Never, ..p };
        assert_eq!(rule(ConvVariant::Subgroup, &never, &big3), ConvAlgo::Subgroup);
        let always = ConvPolicy { winograd: Winograd::Always, ..p };
        assert_eq!(rule(ConvVariant::Tiled, &always, &big3), ConvAlgo::Winograd);
        // Forcing never makes an illegal layer Winograd.
        assert_eq!(rule(ConvVariant::Direct, &always, &key(64, 64, 3, 2, 1, 40)), ConvAlgo::Direct);
    }

    #[test]
    fn only_3x3_stride1_dilation1_pad_le_2_is_winograd_legal() {
        assert!(winograd_legal(&key(4, 4, 3, 1, 1, 16)));
        assert!(winograd_legal(&ConvKey { ph: 2, pw: 0, ..key(4, 4, 3, 1, 1, 16) }));
        assert!(!winograd_legal(&ConvKey { ph: 3, ..key(4, 4, 3, 1, 1, 16) }));
        assert!(!winograd_legal(&key(4, 4, 3, 2, 1, 16)));
        assert!(!winograd_legal(&key(4, 4, 5, 1, 2, 16)));
        assert!(!winograd_legal(&ConvKey { dh: 2, dw: 2, ..key(4, 4, 3, 1, 1, 16) }));
        // Intermediates over the guaranteed binding size stay direct.
        assert!(!winograd_legal(&ConvKey { n: 64, ..key(4, 4, 3, 1, 1, 512) }));
    }
}
