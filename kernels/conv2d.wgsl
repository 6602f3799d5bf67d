// Shared part of the direct convolution kernels: parameters, bindings and the pixel
// addressing. The host prepends act.wgsl and a weight-storage part (binding 1 and
// wload(), e.g. conv_weights_f32.wgsl), and appends one variant's entry point
// (conv2d_direct.wgsl or conv2d_subgroup.wgsl), so all variants share one host binding.
//
// Layout: NCHW f32. Pixels are flattened over batch x OH x OW so small late layers still
// fill workgroups. Input, output and residual are channel views (ctot, coff) into larger
// tensors, so Concat costs nothing. Weights are packed [ceil(cout/4)][cin*kh*kw] x vec4 with
// BatchNorm folded in at load; bias is [ceil(cout/4)] x vec4.
// res_mode: 0 none, 1 act(conv + res) (ResNet), 2 act(conv) + res (YOLOv5 Bottleneck).

struct P {
    n: u32, cin: u32, h: u32, w: u32,
    cout: u32, oh: u32, ow: u32, k: u32,
    kh: u32, kw: u32, sh: u32, sw: u32,
    ph: u32, pw: u32, dh: u32, dw: u32,
    in_ctot: u32, in_coff: u32, out_ctot: u32, out_coff: u32,
    res_ctot: u32, res_coff: u32, act: u32, res_mode: u32,
    tiles_x: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<storage, read_write> x: array<f32>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<storage, read_write> res: array<f32>;
@group(0) @binding(5) var<uniform> p: P;

struct Px { ok: bool, base: u32, iy0: i32, ix0: i32 }

fn pixel(q: u32) -> Px {
    let total = p.n * p.oh * p.ow;
    var r: Px;
    r.ok = q < total;
    let qq = min(q, total - 1u);
    let ohw = p.oh * p.ow;
    let b = qq / ohw;
    let rem = qq - b * ohw;
    let oy = rem / p.ow;
    let ox = rem - oy * p.ow;
    r.base = (b * p.in_ctot + p.in_coff) * p.h * p.w;
    r.iy0 = i32(oy * p.sh) - i32(p.ph);
    r.ix0 = i32(ox * p.sw) - i32(p.pw);
    return r;
}

// (index of channel 0 at tap (ky, kx), 1 if inside the image else 0); the index is 0 outside.
fn tap(px: Px, ky: u32, kx: u32) -> vec2<u32> {
    let iy = px.iy0 + i32(ky * p.dh);
    let ix = px.ix0 + i32(kx * p.dw);
    let ok = px.ok & (iy >= 0) & (iy < i32(p.h)) & (ix >= 0) & (ix < i32(p.w));
    return vec2<u32>(select(0u, px.base + u32(iy) * p.w + u32(ix), ok), select(0u, 1u, ok));
}

fn load(px: Px, c: u32, ky: u32, kx: u32) -> f32 {
    let iy = px.iy0 + i32(ky * p.dh);
    let ix = px.ix0 + i32(kx * p.dw);
    let ok = px.ok & (iy >= 0) & (iy < i32(p.h)) & (ix >= 0) & (ix < i32(p.w));
    let idx = select(0u, px.base + c * p.h * p.w + u32(iy) * p.w + u32(ix), ok);
    return select(0.0, x[idx], ok);
}

// Epilogue helpers are written out per component: a loop indexing a vec4 by a variable
// makes llvmpipe keep the vector in memory.
fn res_at(b: u32, oc0: u32, rem: u32, ohw: u32) -> vec4<f32> {
    let base = (b * p.res_ctot + p.res_coff + oc0) * ohw + rem;
    let last = p.cout - 1u - oc0; // channels oc0 + i exist for i <= last
    return vec4<f32>(
        res[base],
        select(0.0, res[base + min(1u, last) * ohw], last >= 1u),
        select(0.0, res[base + min(2u, last) * ohw], last >= 2u),
        select(0.0, res[base + min(3u, last) * ohw], last >= 3u),
    );
}

fn store(q: u32, oc0: u32, v: vec4<f32>) {
    let total = p.n * p.oh * p.ow;
    if (q >= total) { return; }
    let ohw = p.oh * p.ow;
    let b = q / ohw;
    let rem = q - b * ohw;
    var o: vec4<f32>;
    if (p.res_mode == 1u) { o = act(v + res_at(b, oc0, rem, ohw), p.act); }
    else if (p.res_mode == 2u) { o = act(v, p.act) + res_at(b, oc0, rem, ohw); }
    else { o = act(v, p.act); }
    let base = (b * p.out_ctot + p.out_coff + oc0) * ohw + rem;
    let last = p.cout - 1u - oc0;
    y[base] = o.x;
    if (last >= 1u) { y[base + ohw] = o.y; }
    if (last >= 2u) { y[base + 2u * ohw] = o.z; }
    if (last >= 3u) { y[base + 3u * ohw] = o.w; }
}
