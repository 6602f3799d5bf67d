//! kernels/preprocess.wgsl: YOLOv5's letterbox and HRNet's affine crops from 8-bit RGBA
//! images (the host side is `crate::preprocess`).
use crate::ir::params;
use crate::ops::ShaderModule;

pub(crate) const MODULE: ShaderModule = ShaderModule {
    name: "preprocess",
    parts: &[include_str!("../../../kernels/preprocess.wgsl")],
    entries: &["letterbox", "affine_crop"],
    needs_subgroups: false,
    conv_weights: false,
    f16_arith: false,
    overrides: &[("WG", WG)],
    shape: &[],
};

/// Binding slots of kernels/preprocess.wgsl.
pub(crate) mod slot {
    pub const SRC: u32 = 0;
    pub const Y: u32 = 1;
    pub const PARAMS: u32 = 2;
    pub const MATRICES: u32 = 3;
}

/// Invocations per workgroup: one per output pixel.
pub const WG: u32 = 256;

params! {
    /// Mirror of `struct P` in kernels/preprocess.wgsl. Letterbox: the fitted size and
    /// offset, `batch` the slot written; crops: `count` crops, ImageNet `mean`/`inv_std`.
    pub(crate) struct PreprocessParams = "P" in MODULE {
        src_w: u32, src_h: u32, out_w: u32, out_h: u32,
        new_w: u32, new_h: u32, left: u32, top: u32,
        batch: u32, count: u32, tiles_x: u32, src_off: u32,
        mean: [f32; 4],
        inv_std: [f32; 4],
    }
}
