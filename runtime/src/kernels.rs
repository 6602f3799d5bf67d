//! The WGSL sources in `kernels/`, assembled into compilable modules.
//!
//! WGSL has no include, so a kernel is a list of files concatenated in order: shared
//! pieces (activations, a conv family's bindings) first, then the entry points.

/// One compilable kernel module and its entry points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    ConvDirect,
    ConvSubgroup,
    Elementwise,
    Pool,
    Linear,
    Preprocess,
    Detect,
    Heatmap,
    /// Winograd F(2x2,3x3): input/output transforms and the portable batched GEMM.
    Winograd,
    /// The subgroup-broadcast batched GEMM for Winograd.
    WinogradSubgroup,
}

const ACT: &str = include_str!("../../kernels/act.wgsl");
const CONV: &str = include_str!("../../kernels/conv2d.wgsl");
const CONV_W_F32: &str = include_str!("../../kernels/conv_weights_f32.wgsl");
const CONV_DIRECT: &str = include_str!("../../kernels/conv2d_direct.wgsl");
const CONV_SUBGROUP: &str = include_str!("../../kernels/conv2d_subgroup.wgsl");
const ELEMENTWISE: &str = include_str!("../../kernels/elementwise.wgsl");
const POOL: &str = include_str!("../../kernels/pool.wgsl");
const LINEAR: &str = include_str!("../../kernels/linear.wgsl");
const PREPROCESS: &str = include_str!("../../kernels/preprocess.wgsl");
const DETECT: &str = include_str!("../../kernels/detect.wgsl");
const HEATMAP: &str = include_str!("../../kernels/heatmap.wgsl");
const WINOGRAD: &str = include_str!("../../kernels/winograd.wgsl");
const WINOGRAD_SUBGROUP: &str = include_str!("../../kernels/winograd_subgroup.wgsl");

impl Kernel {
    pub const ALL: [Kernel; 10] = [
        Kernel::ConvDirect,
        Kernel::ConvSubgroup,
        Kernel::Elementwise,
        Kernel::Pool,
        Kernel::Linear,
        Kernel::Preprocess,
        Kernel::Detect,
        Kernel::Heatmap,
        Kernel::Winograd,
        Kernel::WinogradSubgroup,
    ];

    /// The files that make up this kernel, in order.
    pub fn parts(self) -> &'static [&'static str] {
        match self {
            Kernel::ConvDirect => &[ACT, CONV_W_F32, CONV, CONV_DIRECT],
            Kernel::ConvSubgroup => &[ACT, CONV_W_F32, CONV, CONV_SUBGROUP],
            Kernel::Elementwise => &[ACT, ELEMENTWISE],
            Kernel::Pool => &[POOL],
            Kernel::Linear => &[ACT, LINEAR],
            Kernel::Preprocess => &[PREPROCESS],
            Kernel::Detect => &[DETECT],
            Kernel::Heatmap => &[HEATMAP],
            Kernel::Winograd => &[ACT, CONV_W_F32, CONV, WINOGRAD],
            Kernel::WinogradSubgroup => &[ACT, CONV_W_F32, CONV, WINOGRAD, WINOGRAD_SUBGROUP],
        }
    }

    pub fn source(self) -> String {
        self.parts().join("\n")
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::ConvDirect => "conv2d_direct",
            Kernel::ConvSubgroup => "conv2d_subgroup",
            Kernel::Elementwise => "elementwise",
            Kernel::Pool => "pool",
            Kernel::Linear => "linear",
            Kernel::Preprocess => "preprocess",
            Kernel::Detect => "detect",
            Kernel::Heatmap => "heatmap",
            Kernel::Winograd => "winograd",
            Kernel::WinogradSubgroup => "winograd_subgroup",
        }
    }

    /// Whether the module needs `Features::SUBGROUP`.
    pub fn needs_subgroups(self) -> bool {
        matches!(self, Kernel::ConvSubgroup | Kernel::WinogradSubgroup)
    }

    pub fn entry_points(self) -> &'static [&'static str] {
        match self {
            Kernel::ConvDirect => &["main"],
            Kernel::ConvSubgroup => &["main", "gemm1x1"],
            Kernel::Elementwise => &["upsample", "add_act", "unary"],
            Kernel::Pool => &["maxpool", "global_avg"],
            Kernel::Linear => &["linear", "softmax"],
            Kernel::Preprocess => &["letterbox", "affine_crop"],
            Kernel::Detect => &["detect"],
            Kernel::Heatmap => &["decode"],
            Kernel::Winograd => &["wino_input", "wino_gemm", "wino_output"],
            // The transforms come from Kernel::Winograd, so only the GEMM is compiled here.
            Kernel::WinogradSubgroup => &["wino_gemm_sg"],
        }
    }
}
