//! The WGSL sources in `kernels/`, assembled into compilable modules.
//!
//! WGSL has no include, so a kernel is a list of files concatenated in order: shared
//! pieces (activations, a conv family's bindings) first, then the entry points.

/// How convolution weights are stored and accumulated (see kernels/conv_weights_*.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WeightFormat {
    F32,
    /// f16 storage, f32 arithmetic: any adapter.
    F16,
    /// f16 storage and f16 accumulation: adapters with shader-f16.
    F16Arith,
}

impl WeightFormat {
    fn part(self) -> &'static str {
        match self {
            WeightFormat::F32 => CONV_W_F32,
            WeightFormat::F16 => CONV_W_F16,
            WeightFormat::F16Arith => CONV_W_F16_ARITH,
        }
    }

    fn suffix(self) -> &'static str {
        match self {
            WeightFormat::F32 => "",
            WeightFormat::F16 => "_f16",
            WeightFormat::F16Arith => "_f16arith",
        }
    }
}

/// One compilable kernel module and its entry points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    ConvDirect(WeightFormat),
    /// Subgroup broadcasts carry f32 values, so this one has no f16-arithmetic form.
    ConvSubgroup(WeightFormat),
    ConvTiled(WeightFormat),
    Elementwise,
    Pool,
    Linear,
    Preprocess,
    Detect,
    Heatmap,
    /// Winograd F(2x2,3x3): input/output transforms and the portable batched GEMM.
    /// Winograd F(2,3) transforms and portable GEMM; f32 or f16 weights, f32 arithmetic.
    Winograd(WeightFormat),
    /// The subgroup-broadcast batched GEMM for Winograd.
    WinogradSubgroup(WeightFormat),
}

const ACT: &str = include_str!("../../kernels/act.wgsl");
const CONV: &str = include_str!("../../kernels/conv2d.wgsl");
const CONV_W_F32: &str = include_str!("../../kernels/conv_weights_f32.wgsl");
const CONV_W_F16: &str = include_str!("../../kernels/conv_weights_f16.wgsl");
const CONV_W_F16_ARITH: &str = include_str!("../../kernels/conv_weights_f16_arith.wgsl");
const CONV_DIRECT: &str = include_str!("../../kernels/conv2d_direct.wgsl");
const CONV_SUBGROUP: &str = include_str!("../../kernels/conv2d_subgroup.wgsl");
const CONV_TILED: &str = include_str!("../../kernels/conv2d_tiled.wgsl");
const ELEMENTWISE: &str = include_str!("../../kernels/elementwise.wgsl");
const POOL: &str = include_str!("../../kernels/pool.wgsl");
const LINEAR: &str = include_str!("../../kernels/linear.wgsl");
const PREPROCESS: &str = include_str!("../../kernels/preprocess.wgsl");
const DETECT: &str = include_str!("../../kernels/detect.wgsl");
const HEATMAP: &str = include_str!("../../kernels/heatmap.wgsl");
const WINOGRAD: &str = include_str!("../../kernels/winograd.wgsl");
const WINOGRAD_SUBGROUP: &str = include_str!("../../kernels/winograd_subgroup.wgsl");

impl Kernel {
    pub const ALL: [Kernel; 18] = [
        Kernel::ConvDirect(WeightFormat::F32),
        Kernel::ConvDirect(WeightFormat::F16),
        Kernel::ConvDirect(WeightFormat::F16Arith),
        Kernel::ConvSubgroup(WeightFormat::F32),
        Kernel::ConvSubgroup(WeightFormat::F16),
        Kernel::ConvTiled(WeightFormat::F32),
        Kernel::ConvTiled(WeightFormat::F16),
        Kernel::ConvTiled(WeightFormat::F16Arith),
        Kernel::Elementwise,
        Kernel::Pool,
        Kernel::Linear,
        Kernel::Preprocess,
        Kernel::Detect,
        Kernel::Heatmap,
        Kernel::Winograd(WeightFormat::F32),
        Kernel::Winograd(WeightFormat::F16),
        Kernel::WinogradSubgroup(WeightFormat::F32),
        Kernel::WinogradSubgroup(WeightFormat::F16),
    ];

    /// The files that make up this kernel, in order.
    pub fn parts(self) -> Vec<&'static str> {
        match self {
            Kernel::ConvDirect(f) => vec![f.part(), ACT, CONV, CONV_DIRECT],
            Kernel::ConvSubgroup(f) => vec![f.part(), ACT, CONV, CONV_SUBGROUP],
            Kernel::ConvTiled(f) => vec![f.part(), ACT, CONV, CONV_TILED],
            Kernel::Elementwise => vec![ACT, ELEMENTWISE],
            Kernel::Pool => vec![POOL],
            Kernel::Linear => vec![ACT, LINEAR],
            Kernel::Preprocess => vec![PREPROCESS],
            Kernel::Detect => vec![DETECT],
            Kernel::Heatmap => vec![HEATMAP],
            Kernel::Winograd(f) => vec![f.part(), ACT, CONV, WINOGRAD],
            Kernel::WinogradSubgroup(f) => vec![f.part(), ACT, CONV, WINOGRAD, WINOGRAD_SUBGROUP],
        }
    }

    pub fn source(self) -> String {
        self.parts().join("\n")
    }

    pub fn name(self) -> String {
        match self {
            Kernel::ConvDirect(f) => format!("conv2d_direct{}", f.suffix()),
            Kernel::ConvSubgroup(f) => format!("conv2d_subgroup{}", f.suffix()),
            Kernel::ConvTiled(f) => format!("conv2d_tiled{}", f.suffix()),
            Kernel::Elementwise => "elementwise".into(),
            Kernel::Pool => "pool".into(),
            Kernel::Linear => "linear".into(),
            Kernel::Preprocess => "preprocess".into(),
            Kernel::Detect => "detect".into(),
            Kernel::Heatmap => "heatmap".into(),
            Kernel::Winograd(f) => format!("winograd{}", f.suffix()),
            Kernel::WinogradSubgroup(f) => format!("winograd_subgroup{}", f.suffix()),
        }
    }

    /// Whether the module needs `Features::SUBGROUP`.
    pub fn needs_subgroups(self) -> bool {
        matches!(self, Kernel::ConvSubgroup(_) | Kernel::WinogradSubgroup(_))
    }

    /// Whether the module needs `Features::SHADER_F16`.
    pub fn needs_f16(self) -> bool {
        self.weight_format() == Some(WeightFormat::F16Arith)
    }

    /// The weight format of a convolution kernel; `None` for other kernels.
    pub fn weight_format(self) -> Option<WeightFormat> {
        match self {
            Kernel::ConvDirect(f)
            | Kernel::ConvSubgroup(f)
            | Kernel::ConvTiled(f)
            | Kernel::Winograd(f)
            | Kernel::WinogradSubgroup(f) => Some(f),
            _ => None,
        }
    }

    /// This kernel with weights in `f` (the closest form it has); other kernels unchanged.
    pub fn with_weights(self, f: WeightFormat) -> Kernel {
        match self {
            Kernel::ConvDirect(_) => Kernel::ConvDirect(f),
            Kernel::ConvSubgroup(_) if f == WeightFormat::F16Arith => Kernel::ConvSubgroup(WeightFormat::F16),
            Kernel::ConvSubgroup(_) => Kernel::ConvSubgroup(f),
            Kernel::ConvTiled(_) => Kernel::ConvTiled(f),
            Kernel::Winograd(_) | Kernel::WinogradSubgroup(_) => {
                let f = if f == WeightFormat::F16Arith { WeightFormat::F16 } else { f };
                match self {
                    Kernel::Winograd(_) => Kernel::Winograd(f),
                    _ => Kernel::WinogradSubgroup(f),
                }
            }
            k => k,
        }
    }

    pub fn entry_points(self) -> &'static [&'static str] {
        match self {
            Kernel::ConvDirect(_) => &["main"],
            Kernel::ConvSubgroup(_) => &["main", "gemm1x1", "narrow"],
            Kernel::ConvTiled(_) => &["main"],
            Kernel::Elementwise => &["upsample", "add_act", "unary"],
            Kernel::Pool => &["maxpool", "global_avg"],
            Kernel::Linear => &["linear", "softmax"],
            Kernel::Preprocess => &["letterbox", "affine_crop"],
            Kernel::Detect => &["detect"],
            Kernel::Heatmap => &["decode"],
            Kernel::Winograd(_) => &["wino_input", "wino_gemm", "wino_output"],
            // The transforms come from Kernel::Winograd, so only the GEMM is compiled here.
            Kernel::WinogradSubgroup(_) => &["wino_gemm_sg"],
        }
    }
}
