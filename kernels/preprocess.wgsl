// Image pre-processing from 8-bit RGBA pixels (one packed u32 each, R in the low byte) of
// any size, straight into a network input [N, 3, H, W] f32. Several images share one
// source buffer; src_off is this image's first pixel.
//
// letterbox: YOLOv5's resize-and-pad. Bilinear resize with half-pixel centres (as
//   cv2.resize INTER_LINEAR) to new_w x new_h, rounded to 8 bits as cv2 does for 8-bit
//   images, placed at (left, top) on a canvas of value 114, then divided by 255.
// affine_crop: HRNet's crop. Each output pixel (x, y) maps to the source point
//   (m0.x*x + m0.y*y + m0.z, m1.x*x + m1.y*y + m1.z) (the inverse of the crop transform,
//   pixel centres at integers, as cv2.warpAffine); bilinear with a 0 border, rounded to 8
//   bits, then (v/255 - mean) / std per channel.

struct P {
    src_w: u32, src_h: u32, out_w: u32, out_h: u32,
    new_w: u32, new_h: u32, left: u32, top: u32,
    batch: u32, count: u32, tiles_x: u32, src_off: u32,
    mean: vec4<f32>,
    inv_std: vec4<f32>,
}

// Invocations per workgroup: set by the host (runtime/src/ops/preprocess.rs, `WG`), which sizes the
// dispatch grid with the same number.
override WG: u32;

@group(0) @binding(0) var<storage, read> src: array<u32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: P;
@group(0) @binding(3) var<storage, read> m: array<vec4<f32>>; // 2 per crop

fn texel(ix: i32, iy: i32) -> vec3<f32> {
    let v = src[p.src_off + u32(iy) * p.src_w + u32(ix)];
    return vec3<f32>(f32(v & 255u), f32((v >> 8u) & 255u), f32((v >> 16u) & 255u));
}

fn store3(n: u32, xx: u32, yy: u32, v: vec3<f32>) {
    let plane = p.out_w * p.out_h;
    let o = n * 3u * plane + yy * p.out_w + xx;
    y[o] = v.x;
    y[o + plane] = v.y;
    y[o + 2u * plane] = v.z;
}

@compute @workgroup_size(WG, 1, 1)
fn letterbox(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    if (i >= p.out_w * p.out_h) { return; }
    let xx = i % p.out_w;
    let yy = i / p.out_w;
    var v = vec3<f32>(114.0);
    if (xx >= p.left && xx < p.left + p.new_w && yy >= p.top && yy < p.top + p.new_h) {
        let fx = (f32(xx - p.left) + 0.5) * f32(p.src_w) / f32(p.new_w) - 0.5;
        let fy = (f32(yy - p.top) + 0.5) * f32(p.src_h) / f32(p.new_h) - 0.5;
        let cx = clamp(fx, 0.0, f32(p.src_w - 1u));
        let cy = clamp(fy, 0.0, f32(p.src_h - 1u));
        let x0 = i32(floor(cx));
        let y0 = i32(floor(cy));
        let x1 = min(x0 + 1, i32(p.src_w) - 1);
        let y1 = min(y0 + 1, i32(p.src_h) - 1);
        let ax = cx - f32(x0);
        let ay = cy - f32(y0);
        let top = mix(texel(x0, y0), texel(x1, y0), ax);
        let bot = mix(texel(x0, y1), texel(x1, y1), ax);
        v = round(mix(top, bot, ay));
    }
    store3(p.batch, xx, yy, v / 255.0);
}

fn texel0(ix: i32, iy: i32) -> vec3<f32> {
    if (ix < 0 || iy < 0 || ix >= i32(p.src_w) || iy >= i32(p.src_h)) { return vec3<f32>(0.0); }
    return texel(ix, iy);
}

@compute @workgroup_size(WG, 1, 1)
fn affine_crop(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    let plane = p.out_w * p.out_h;
    if (i >= plane * p.count) { return; }
    let c = i / plane;
    let r = i - c * plane;
    let xx = r % p.out_w;
    let yy = r / p.out_w;
    let m0 = m[2u * c];
    let m1 = m[2u * c + 1u];
    let sx = m0.x * f32(xx) + m0.y * f32(yy) + m0.z;
    let sy = m1.x * f32(xx) + m1.y * f32(yy) + m1.z;
    let x0 = i32(floor(sx));
    let y0 = i32(floor(sy));
    let ax = sx - f32(x0);
    let ay = sy - f32(y0);
    let top = mix(texel0(x0, y0), texel0(x0 + 1, y0), ax);
    let bot = mix(texel0(x0, y0 + 1), texel0(x0 + 1, y0 + 1), ax);
    let v = round(mix(top, bot, ay)) / 255.0;
    store3(p.batch + c, xx, yy, (v - p.mean.xyz) * p.inv_std.xyz);
}
