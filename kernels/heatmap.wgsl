// HRNet heatmap decode, one workgroup per (crop, joint): argmax (first index on ties, as
// numpy), the official quarter-pixel shift toward the higher neighbour (only when
// 1 < px < W-1 and 1 < py < H-1), a non-positive peak maps to (0, 0), then the similarity
// back to original image pixels: x = cx + (hx - W/2) * s, y = cy + (hy - H/2) * s with
// s = scale_x * 200 / W (the inverse of get_affine_transform with rotation 0).
// Output rows (x, y, maxval).

struct P {
    n: u32, k: u32, h: u32, w: u32,
}

@group(0) @binding(0) var<storage, read_write> hm: array<f32>;
@group(0) @binding(1) var<storage, read> cs: array<vec4<f32>>; // (cx, cy, sx, sy) per crop
@group(0) @binding(2) var<storage, read_write> y: array<f32>;  // [n, k, 3]
@group(0) @binding(3) var<uniform> p: P;

var<workgroup> best_v: array<f32, 64>;
var<workgroup> best_i: array<u32, 64>;

@compute @workgroup_size(64, 1, 1)
fn decode(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row = wg.x; // n * k + joint
    let hw = p.h * p.w;
    let base = row * hw;
    var bv = -3.402823e38;
    var bi = 0xffffffffu;
    for (var j = lid.x; j < hw; j += 64u) {
        let v = hm[base + j];
        if (v > bv) { bv = v; bi = j; }
    }
    best_v[lid.x] = bv;
    best_i[lid.x] = bi;
    workgroupBarrier();
    for (var s = 32u; s > 0u; s >>= 1u) {
        if (lid.x < s) {
            let ov = best_v[lid.x + s];
            let oi = best_i[lid.x + s];
            if (ov > best_v[lid.x] || (ov == best_v[lid.x] && oi < best_i[lid.x])) {
                best_v[lid.x] = ov;
                best_i[lid.x] = oi;
            }
        }
        workgroupBarrier();
    }
    if (lid.x != 0u) { return; }
    let mv = best_v[0];
    let mi = best_i[0];
    var px = 0u;
    var py = 0u;
    if (mv > 0.0) { px = mi % p.w; py = mi / p.w; }
    var fx = f32(px);
    var fy = f32(py);
    if (px > 1u && px < p.w - 1u && py > 1u && py < p.h - 1u) {
        let c = base + py * p.w + px;
        fx += 0.25 * sign(hm[c + 1u] - hm[c - 1u]);
        fy += 0.25 * sign(hm[c + p.w] - hm[c - p.w]);
    }
    let crop = cs[row / p.k];
    let s = crop.z * 200.0 / f32(p.w);
    let o = row * 3u;
    y[o] = crop.x + (fx - f32(p.w) * 0.5) * s;
    y[o + 1u] = crop.y + (fy - f32(p.h) * 0.5) * s;
    y[o + 2u] = mv;
}
