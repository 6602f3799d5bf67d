// Pooling on NCHW channel views. Max-pool pads with -inf (as PyTorch does), so padding
// never wins; global average pool reduces H x W to one value per channel.

struct P {
    n: u32, c: u32, h: u32, w: u32,
    oh: u32, ow: u32, k: u32, s: u32,
    pad: u32, x_ctot: u32, x_coff: u32, y_ctot: u32,
    y_coff: u32, tiles_x: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read_write> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: P;

@compute @workgroup_size(256, 1, 1)
fn maxpool(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * 256u + lid.x;
    if (i >= p.n * p.c * p.oh * p.ow) { return; }
    let ox = i % p.ow;
    let t = i / p.ow;
    let oy = t % p.oh;
    let t2 = t / p.oh;
    let c = t2 % p.c;
    let n = t2 / p.c;
    let base = (n * p.x_ctot + p.x_coff + c) * p.h * p.w;
    var m = -3.402823e38;
    for (var ky = 0u; ky < p.k; ky++) {
        let iy = i32(oy * p.s + ky) - i32(p.pad);
        if (iy < 0 || iy >= i32(p.h)) { continue; }
        for (var kx = 0u; kx < p.k; kx++) {
            let ix = i32(ox * p.s + kx) - i32(p.pad);
            if (ix < 0 || ix >= i32(p.w)) { continue; }
            m = max(m, x[base + u32(iy) * p.w + u32(ix)]);
        }
    }
    y[((n * p.y_ctot + p.y_coff + c) * p.oh + oy) * p.ow + ox] = m;
}

// y[n, c] (stored as [n, y_ctot] rows) = mean over h x w of x[n, c].
@compute @workgroup_size(64, 1, 1)
fn global_avg(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * 64u + lid.x;
    if (i >= p.n * p.c) { return; }
    let c = i % p.c;
    let n = i / p.c;
    let base = (n * p.x_ctot + p.x_coff + c) * p.h * p.w;
    var s = 0.0;
    let hw = p.h * p.w;
    for (var j = 0u; j < hw; j++) { s += x[base + j]; }
    y[n * p.y_ctot + p.y_coff + c] = s / f32(hw);
}
