//! Plain f64 CPU versions of every kernel, written for clarity, not speed. The kernel
//! tests compare the GPU against these; they also document what each kernel computes.
use crate::ir::Shape;
use crate::layers::{Act, Conv2d, Residual};
use crate::preprocess::{Crop, Image, Letterbox};

/// A dense NCHW tensor in f64.
#[derive(Clone, Debug)]
pub struct Tensor {
    /// Its shape.
    pub shape: Shape,
    /// The values, NCHW order.
    pub data: Vec<f64>,
}

impl Tensor {
    /// A tensor of `shape`; panics when `data` is not `shape.numel()` long.
    pub fn new(shape: Shape, data: Vec<f64>) -> Tensor {
        assert_eq!(shape.numel(), data.len());
        Tensor { shape, data }
    }
    /// The value at batch `n`, channel `c`, row `y`, column `x`.
    pub fn at(&self, n: usize, c: usize, y: usize, x: usize) -> f64 {
        let s = self.shape;
        self.data[((n * s.c + c) * s.h + y) * s.w + x]
    }
    /// The values as f32, for uploads and comparisons with GPU outputs.
    pub fn to_f32(&self) -> Vec<f32> {
        self.data.iter().map(|&v| v as f32).collect()
    }
}

/// [`crate::Graph::conv`]: convolution, bias, activation and an optional residual joined
/// where [`Residual`] says; weights read in PyTorch's layout, not packed.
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

/// [`crate::Graph::maxpool`]: `k` x `k` window, stride `s`, `pad` of -inf.
pub fn maxpool(x: &Tensor, k: usize, s: usize, pad: usize) -> Tensor {
    let xs = x.shape;
    let oh = (xs.h + 2 * pad - k) / s + 1;
    let ow = (xs.w + 2 * pad - k) / s + 1;
    let mut out = vec![];
    for n in 0..xs.n {
        for c in 0..xs.c {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut m = f64::NEG_INFINITY;
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * s + ky) as isize - pad as isize;
                            let ix = (ox * s + kx) as isize - pad as isize;
                            if iy >= 0 && ix >= 0 && (iy as usize) < xs.h && (ix as usize) < xs.w {
                                m = m.max(x.at(n, c, iy as usize, ix as usize));
                            }
                        }
                    }
                    out.push(m);
                }
            }
        }
    }
    Tensor::new(Shape::new(xs.n, xs.c, oh, ow), out)
}

/// [`crate::Graph::upsample`]: nearest, by an integer factor `f`.
pub fn upsample(x: &Tensor, f: usize) -> Tensor {
    let s = x.shape;
    let mut out = vec![];
    for n in 0..s.n {
        for c in 0..s.c {
            for y in 0..s.h * f {
                for xx in 0..s.w * f {
                    out.push(x.at(n, c, y / f, xx / f));
                }
            }
        }
    }
    Tensor::new(Shape::new(s.n, s.c, s.h * f, s.w * f), out)
}

/// [`crate::Graph::add_upsampled`]: act(a + upsample(b, f)); `f` = 1 is a plain add.
pub fn add(a: &Tensor, b: &Tensor, f: usize, act: Act) -> Tensor {
    let up = upsample(b, f);
    Tensor::new(a.shape, a.data.iter().zip(&up.data).map(|(x, y)| act.apply(x + y)).collect())
}

/// [`crate::Graph::activation`].
pub fn activation(x: &Tensor, act: Act) -> Tensor {
    Tensor::new(x.shape, x.data.iter().map(|&v| act.apply(v)).collect())
}

/// [`crate::Graph::global_avg`]: the mean over h x w of each (n, c).
pub fn global_avg(x: &Tensor) -> Tensor {
    let s = x.shape;
    let hw = s.h * s.w;
    let data = x.data.chunks(hw).map(|c| c.iter().sum::<f64>() / hw as f64).collect();
    Tensor::new(Shape::new(s.n, s.c, 1, 1), data)
}

/// [`crate::Graph::linear`]: weight [m, k] row-major, bias \[m\], over each batch row.
pub fn linear(x: &Tensor, weight: &[f32], bias: &[f32], act: Act) -> Tensor {
    let n = x.shape.n;
    let k = x.data.len() / n;
    let m = bias.len();
    let mut out = vec![];
    for b in 0..n {
        for o in 0..m {
            let mut s = bias[o] as f64;
            for j in 0..k {
                s += x.data[b * k + j] * weight[o * k + j] as f64;
            }
            out.push(act.apply(s));
        }
    }
    Tensor::new(Shape::new(n, m, 1, 1), out)
}

/// [`crate::Graph::softmax`]: over each batch row, max subtracted first.
pub fn softmax(x: &Tensor) -> Tensor {
    let n = x.shape.n;
    let m = x.data.len() / n;
    let mut out = vec![];
    for row in x.data.chunks(m) {
        let mx = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = row.iter().map(|v| (v - mx).exp()).sum();
        out.extend(row.iter().map(|v| (v - mx).exp() / s));
    }
    Tensor::new(x.shape, out)
}

/// One Detect level: rows (a, y, x) of [n, na*ny*nx, no].
pub fn detect(x: &Tensor, no: usize, stride: f64, anchors: &[(f32, f32)]) -> Vec<f64> {
    let s = x.shape;
    let na = anchors.len();
    let mut out = vec![0.0; s.n * na * s.h * s.w * no];
    for n in 0..s.n {
        for (a, anchor) in anchors.iter().enumerate() {
            for gy in 0..s.h {
                for gx in 0..s.w {
                    let row = (n * na + a) * s.h * s.w + gy * s.w + gx;
                    for j in 0..no {
                        let v = 1.0 / (1.0 + (-x.at(n, a * no + j, gy, gx)).exp());
                        out[row * no + j] = match j {
                            0 => (v * 2.0 - 0.5 + gx as f64) * stride,
                            1 => (v * 2.0 - 0.5 + gy as f64) * stride,
                            2 => 4.0 * v * v * anchor.0 as f64,
                            3 => 4.0 * v * v * anchor.1 as f64,
                            _ => v,
                        };
                    }
                }
            }
        }
    }
    out
}

/// HRNet's get_final_preds without flip: rows (x, y, maxval) per (crop, joint).
pub fn heatmap_decode(hm: &Tensor, crops: &[Crop]) -> Vec<[f64; 3]> {
    let s = hm.shape;
    let mut out = vec![];
    for (n, c) in crops.iter().enumerate().take(s.n) {
        for k in 0..s.c {
            let plane = &hm.data[(n * s.c + k) * s.h * s.w..(n * s.c + k + 1) * s.h * s.w];
            let (mut bi, mut bv) = (0usize, f64::NEG_INFINITY);
            for (i, &v) in plane.iter().enumerate() {
                if v > bv {
                    bv = v;
                    bi = i;
                }
            }
            let (mut px, mut py) = ((bi % s.w) as f64, (bi / s.w) as f64);
            if bv <= 0.0 {
                px = 0.0;
                py = 0.0;
            }
            let (ix, iy) = (px as usize, py as usize);
            let (mut fx, mut fy) = (px, py);
            if ix > 1 && ix < s.w - 1 && iy > 1 && iy < s.h - 1 {
                let at = |x: usize, y: usize| plane[y * s.w + x];
                fx += 0.25
                    * (at(ix + 1, iy) - at(ix - 1, iy)).signum()
                    * ((at(ix + 1, iy) - at(ix - 1, iy)) != 0.0) as i32 as f64;
                fy += 0.25
                    * (at(ix, iy + 1) - at(ix, iy - 1)).signum()
                    * ((at(ix, iy + 1) - at(ix, iy - 1)) != 0.0) as i32 as f64;
            }
            let sc = c.scale[0] as f64 * 200.0 / s.w as f64;
            out.push([
                c.center[0] as f64 + (fx - s.w as f64 * 0.5) * sc,
                c.center[1] as f64 + (fy - s.h as f64 * 0.5) * sc,
                bv,
            ]);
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

/// Letterboxed [3, out_h, out_w] (values 0..1) of one image.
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

/// One crop as [3, out_h, out_w], normalised.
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
