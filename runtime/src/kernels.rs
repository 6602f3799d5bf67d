//! The WGSL sources in `kernels/`, assembled into compilable modules.
//!
//! WGSL has no include, so a kernel is a list of files concatenated in order: shared
//! pieces (activations, a conv family's bindings) first, then the entry points.

/// One compilable kernel module and its entry points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    ConvDirect,
    ConvSubgroup,
    ConvTiled,
    Elementwise,
    Pool,
    Linear,
    Preprocess,
    Detect,
    Heatmap,
}

const ACT: &str = include_str!("../../kernels/act.wgsl");
const CONV: &str = include_str!("../../kernels/conv2d.wgsl");
const CONV_W_F32: &str = include_str!("../../kernels/conv_weights_f32.wgsl");
const CONV_DIRECT: &str = include_str!("../../kernels/conv2d_direct.wgsl");
const CONV_SUBGROUP: &str = include_str!("../../kernels/conv2d_subgroup.wgsl");
const CONV_TILED: &str = include_str!("../../kernels/conv2d_tiled.wgsl");
const ELEMENTWISE: &str = include_str!("../../kernels/elementwise.wgsl");
const POOL: &str = include_str!("../../kernels/pool.wgsl");
const LINEAR: &str = include_str!("../../kernels/linear.wgsl");
const PREPROCESS: &str = include_str!("../../kernels/preprocess.wgsl");
const DETECT: &str = include_str!("../../kernels/detect.wgsl");
const HEATMAP: &str = include_str!("../../kernels/heatmap.wgsl");

impl Kernel {
    pub const ALL: [Kernel; 9] = [
        Kernel::ConvDirect,
        Kernel::ConvSubgroup,
        Kernel::ConvTiled,
        Kernel::Elementwise,
        Kernel::Pool,
        Kernel::Linear,
        Kernel::Preprocess,
        Kernel::Detect,
        Kernel::Heatmap,
    ];

    /// The files that make up this kernel, in order.
    pub fn parts(self) -> &'static [&'static str] {
        match self {
            Kernel::ConvDirect => &[ACT, CONV_W_F32, CONV, CONV_DIRECT],
            Kernel::ConvSubgroup => &[ACT, CONV_W_F32, CONV, CONV_SUBGROUP],
            Kernel::ConvTiled => &[ACT, CONV_W_F32, CONV, CONV_TILED],
            Kernel::Elementwise => &[ACT, ELEMENTWISE],
            Kernel::Pool => &[POOL],
            Kernel::Linear => &[ACT, LINEAR],
            Kernel::Preprocess => &[PREPROCESS],
            Kernel::Detect => &[DETECT],
            Kernel::Heatmap => &[HEATMAP],
        }
    }

    pub fn source(self) -> String {
        self.parts().join("\n")
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::ConvDirect => "conv2d_direct",
            Kernel::ConvSubgroup => "conv2d_subgroup",
            Kernel::ConvTiled => "conv2d_tiled",
            Kernel::Elementwise => "elementwise",
            Kernel::Pool => "pool",
            Kernel::Linear => "linear",
            Kernel::Preprocess => "preprocess",
            Kernel::Detect => "detect",
            Kernel::Heatmap => "heatmap",
        }
    }

    /// Whether the module needs `Features::SUBGROUP`.
    pub fn needs_subgroups(self) -> bool {
        matches!(self, Kernel::ConvSubgroup)
    }

    pub fn entry_points(self) -> &'static [&'static str] {
        match self {
            Kernel::ConvDirect => &["main"],
            Kernel::ConvSubgroup => &["main", "gemm1x1"],
            Kernel::ConvTiled => &["main"],
            Kernel::Elementwise => &["upsample", "add_act", "unary"],
            Kernel::Pool => &["maxpool", "global_avg"],
            Kernel::Linear => &["linear", "softmax"],
            Kernel::Preprocess => &["letterbox", "affine_crop"],
            Kernel::Detect => &["detect"],
            Kernel::Heatmap => &["decode"],
        }
    }
}
