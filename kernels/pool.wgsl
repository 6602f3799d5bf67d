// Pooling on NCHW channel views. Max-pool pads with -inf (as PyTorch does), so padding
// never wins; global average pool reduces H x W to one value per channel.

struct P {
    n: u32, c: u32, h: u32, w: u32,
    oh: u32, ow: u32, k: u32, s: u32,
    pad: u32, x_ctot: u32, x_coff: u32, y_ctot: u32,
    y_coff: u32, tiles_x: u32, _p0: u32, _p1: u32,
}

// Invocations per workgroup: set by the host (runtime/src/ops/pool.rs, `WG`), which sizes the
// dispatch grid with the same number.
override WG: u32;

@group(0) @binding(0) var<storage, read_write> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: P;

// One invocation per run of up to 4 outputs of a row. Each input column of a window row is
// loaded once and offered to the (up to 4) windows that contain it: 3s + k loads per row
// instead of 4k (8 instead of 20 for YOLOv5's SPPF, k 5 s 1), and the (n, c, y) index
// arithmetic once per run.
@compute @workgroup_size(WG, 1, 1)
fn maxpool(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    let ow4 = (p.ow + 3u) / 4u;
    if (i >= p.n * p.c * p.oh * ow4) { return; }
    let row = i / ow4;
    let ox0 = (i - row * ow4) * 4u;
    let len = min(4u, p.ow - ox0);
    let oy = row % p.oh;
    let t = row / p.oh;
    let c = t % p.c;
    let n = t / p.c;
    let base = (n * p.x_ctot + p.x_coff + c) * p.h * p.w;
    var m0 = -3.402823e38; var m1 = m0; var m2 = m0; var m3 = m0;
    // Input columns ix0 .. ix0 + span - 1 cover the windows of outputs ox0 .. ox0 + len - 1.
    let ix0 = i32(ox0 * p.s) - i32(p.pad);
    let span = (len - 1u) * p.s + p.k;
    for (var ky = 0u; ky < p.k; ky++) {
        let iy = i32(oy * p.s + ky) - i32(p.pad);
        if (iy < 0 || iy >= i32(p.h)) { continue; }
        let rbase = base + u32(iy) * p.w;
        for (var j = 0u; j < span; j++) {
            let ix = ix0 + i32(j);
            if (ix < 0 || ix >= i32(p.w)) { continue; }
            let v = x[rbase + u32(ix)];
            // Output t's window is columns t*s .. t*s + k - 1 of the span.
            if (j < p.k) { m0 = max(m0, v); }
            if (j >= p.s && j < p.s + p.k) { m1 = max(m1, v); }
            if (j >= 2u * p.s && j < 2u * p.s + p.k) { m2 = max(m2, v); }
            if (j >= 3u * p.s && j < 3u * p.s + p.k) { m3 = max(m3, v); }
        }
    }
    let dst = ((n * p.y_ctot + p.y_coff + c) * p.oh + oy) * p.ow + ox0;
    y[dst] = m0;
    if (len > 1u) { y[dst + 1u] = m1; }
    if (len > 2u) { y[dst + 2u] = m2; }
    if (len > 3u) { y[dst + 3u] = m3; }
}

// y[n, c] (stored as [n, y_ctot] rows) = mean over h x w of x[n, c].
@compute @workgroup_size(WG, 1, 1)
fn global_avg(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    if (i >= p.n * p.c) { return; }
    let c = i % p.c;
    let n = i / p.c;
    let base = (n * p.x_ctot + p.x_coff + c) * p.h * p.w;
    var s = 0.0;
    let hw = p.h * p.w;
    for (var j = 0u; j < hw; j++) { s += x[base + j]; }
    y[n * p.y_ctot + p.y_coff + c] = s / f32(hw);
}
