//! kernels/preprocess.wgsl: YOLOv5's letterbox and HRNet's affine crops from 8-bit RGBA
//! images. Here are the params mirror, the slots and the CPU references ([`letterbox`],
//! [`affine_crop`]); the builder is the host side, [`crate::preprocess::Preprocessor`].
use crate::ir::params;
use crate::ops::ShaderModule;
use crate::preprocess::{Crop, Image, Letterbox};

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

// CPU reference: f64, written for clarity, not speed; re-exported by `crate::reference`.

/// CPU reference of the `letterbox` entry ([`crate::Preprocessor::prepare_letterbox`]):
/// letterboxed [3, out_h, out_w] (values 0..1) of one image.
pub fn letterbox(img: &Image, out_w: u32, out_h: u32) -> (Vec<f64>, Letterbox) {
    let lb = Letterbox::fit(img.width, img.height, out_w, out_h);
    let plane = (out_w * out_h) as usize;
    let mut out = vec![114.0 / 255.0; 3 * plane];
    for y in lb.top..lb.top + lb.new_h {
        for x in lb.left..lb.left + lb.new_w {
            let fx = ((x - lb.left) as f64 + 0.5) * img.width as f64 / lb.new_w as f64 - 0.5;
            let fy = ((y - lb.top) as f64 + 0.5) * img.height as f64 / lb.new_h as f64 - 0.5;
            let cx = fx.clamp(0.0, img.width as f64 - 1.0);
            let cy = fy.clamp(0.0, img.height as f64 - 1.0);
            let (x0, y0) = (cx.floor() as i64, cy.floor() as i64);
            let x1 = (x0 + 1).min(img.width as i64 - 1);
            let y1 = (y0 + 1).min(img.height as i64 - 1);
            let top = lerp3(rgb(img, x0, y0), rgb(img, x1, y0), cx - x0 as f64);
            let bot = lerp3(rgb(img, x0, y1), rgb(img, x1, y1), cx - x0 as f64);
            let v = lerp3(top, bot, cy - y0 as f64);
            for c in 0..3 {
                out[c * plane + (y * out_w + x) as usize] = v[c].round() / 255.0;
            }
        }
    }
    (out, lb)
}

/// CPU reference of the `affine_crop` entry ([`crate::Preprocessor::prepare_crops`]): one
/// crop as [3, out_h, out_w], normalised.
pub fn affine_crop(img: &Image, crop: &Crop, out_w: u32, out_h: u32, mean: [f32; 3], std: [f32; 3]) -> Vec<f64> {
    let m = crop.inverse_matrix(out_w, out_h);
    let plane = (out_w * out_h) as usize;
    let mut out = vec![0.0; 3 * plane];
    let px = |x: i64, y: i64| {
        if x < 0 || y < 0 || x >= img.width as i64 || y >= img.height as i64 {
            [0.0; 3]
        } else {
            rgb(img, x, y)
        }
    };
    for y in 0..out_h {
        for x in 0..out_w {
            let sx = m[0][0] as f64 * x as f64 + m[0][1] as f64 * y as f64 + m[0][2] as f64;
            let sy = m[1][0] as f64 * x as f64 + m[1][1] as f64 * y as f64 + m[1][2] as f64;
            let (x0, y0) = (sx.floor() as i64, sy.floor() as i64);
            let top = lerp3(px(x0, y0), px(x0 + 1, y0), sx - x0 as f64);
            let bot = lerp3(px(x0, y0 + 1), px(x0 + 1, y0 + 1), sx - x0 as f64);
            let v = lerp3(top, bot, sy - y0 as f64);
            for c in 0..3 {
                out[c * plane + (y * out_w + x) as usize] = (v[c].round() / 255.0 - mean[c] as f64) / std[c] as f64;
            }
        }
    }
    out
}

fn rgb(img: &Image, x: i64, y: i64) -> [f64; 3] {
    let i = (y as usize * img.width as usize + x as usize) * 4;
    [img.rgba[i] as f64, img.rgba[i + 1] as f64, img.rgba[i + 2] as f64]
}

fn lerp3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}
