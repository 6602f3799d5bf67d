// Winograd F(2x2, 3x3) for 3x3 stride-1 dilation-1 convolutions (appended to conv2d.wgsl,
// whose params P, bindings and store() epilogue it shares). Three dispatches:
//   wino_input   V = B^T d B for every 4x4 input tile (stride 2) and input channel
//   wino_gemm    M_e = V_e x U_e for each of the 16 transform elements e (a batched GEMM;
//                winograd_subgroup.wgsl has the subgroup-broadcast version)
//   wino_output  Y = A^T M A per 2x2 output tile, + bias, activation, residual, store
// The tiling is derived from P: tiles_h = ceil(oh/2), tiles_w = ceil(ow/2), tiles =
// n * tiles_h * tiles_w, padded to tpad (a multiple of 32) so every GEMM load is an
// in-bounds vec4. Why: the GEMM does 16 multiplies per 2x2 outputs per channel pair
// instead of the direct kernel's 36, and its loads are vec4 and contiguous.
//
// Layouts (vec4 = 4 consecutive tiles, or 4 output channels):
//   tv  V[e][tpad/32][cin][32]             as vec4 over tiles: a GEMM workgroup's 32 tiles
//                                          are contiguous over the channel loop, so its
//                                          loads stream through memory (a [cin][tpad]
//                                          layout strides a page per step and was slower)
//   wt  U[e][ceil(cout/4)][cin]            as vec4 over output channels (wload)
//   tm  M[e][ceil(cout/4)][tpad]           as vec4 over output channels: the output
//                                          transform's neighbouring invocations (tiles)
//                                          read neighbouring vec4s

// Invocations per workgroup of all three entries: set by the host (runtime/src/ops/winograd.rs,
// `WG`), which sizes the dispatch grids with the same number.
override WG: u32;

// Fixed by the code below; the host repeats them (ShaderModule::shape in
// runtime/src/ops/winograd.rs, checked by tests/wgsl_validate.rs).
const TILE_PAD: u32 = 32u;          // tiles are padded to a multiple of this
const GEMM_TILES_PER_INV: u32 = 8u; // tiles per invocation of the portable GEMM

@group(0) @binding(6) var<storage, read_write> tv: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> tm: array<vec4<f32>>;

struct Tiles { th: u32, tw: u32, count: u32, pad: u32 }

fn tiles() -> Tiles {
    var t: Tiles;
    t.th = (p.oh + 1u) / 2u;
    t.tw = (p.ow + 1u) / 2u;
    t.count = p.n * t.th * t.tw;
    t.pad = (t.count + TILE_PAD - 1u) / TILE_PAD * TILE_PAD;
    return t;
}

// The 16 transformed values of one tile and channel, by rows: V[i][j] = ri[j].
struct V4 { r0: vec4<f32>, r1: vec4<f32>, r2: vec4<f32>, r3: vec4<f32> }

fn in_row(base: u32, iy: i32, ix: i32) -> vec4<f32> {
    let rok = (iy >= 0) & (iy < i32(p.h));
    let row = base + u32(max(iy, 0)) * p.w;
    var v: vec4<f32>;
    let ok0 = rok & (ix >= 0) & (ix < i32(p.w));
    let ok1 = rok & (ix + 1 >= 0) & (ix + 1 < i32(p.w));
    let ok2 = rok & (ix + 2 >= 0) & (ix + 2 < i32(p.w));
    let ok3 = rok & (ix + 3 >= 0) & (ix + 3 < i32(p.w));
    v.x = select(0.0, x[select(0u, row + u32(ix), ok0)], ok0);
    v.y = select(0.0, x[select(0u, row + u32(ix + 1), ok1)], ok1);
    v.z = select(0.0, x[select(0u, row + u32(ix + 2), ok2)], ok2);
    v.w = select(0.0, x[select(0u, row + u32(ix + 3), ok3)], ok3);
    return v;
}

// Columns ix and ix + 1 of a row, in .xy.
fn in_row2(base: u32, iy: i32, ix: i32) -> vec4<f32> {
    let rok = (iy >= 0) & (iy < i32(p.h));
    let row = base + u32(max(iy, 0)) * p.w;
    let ok0 = rok & (ix >= 0) & (ix < i32(p.w));
    let ok1 = rok & (ix + 1 >= 0) & (ix + 1 < i32(p.w));
    return vec4<f32>(select(0.0, x[select(0u, row + u32(ix), ok0)], ok0),
                     select(0.0, x[select(0u, row + u32(ix + 1), ok1)], ok1), 0.0, 0.0);
}

// B^T applied to 4 values: (d0 - d2, d1 + d2, d2 - d1, d1 - d3).
fn bt(d0: vec4<f32>, d1: vec4<f32>, d2: vec4<f32>, d3: vec4<f32>) -> V4 {
    return V4(d0 - d2, d1 + d2, d2 - d1, d1 - d3);
}

fn bt_row(r: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(r.x - r.z, r.y + r.z, r.z - r.y, r.y - r.w);
}

fn tile_v(t: u32, c: u32, tl: Tiles) -> V4 {
    if (t >= tl.count) { return V4(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0)); }
    let per = tl.th * tl.tw;
    let b = t / per;
    let rem = t - b * per;
    let ty = rem / tl.tw;
    let tx = rem - ty * tl.tw;
    let base = ((b * p.in_ctot + p.in_coff + c) * p.h) * p.w;
    let iy = i32(2u * ty) - i32(p.ph);
    let ix = i32(2u * tx) - i32(p.pw);
    // Rows first (B^T d), then each row's columns (. B).
    let s = bt(in_row(base, iy, ix), in_row(base, iy + 1, ix), in_row(base, iy + 2, ix), in_row(base, iy + 3, ix));
    return V4(bt_row(s.r0), bt_row(s.r1), bt_row(s.r2), bt_row(s.r3));
}

// One invocation: 4 consecutive tiles x 1 channel -> 16 vec4 stores; neighbouring
// invocations store to neighbouring vec4s.
@compute @workgroup_size(WG, 1, 1)
fn wino_input(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let tl = tiles();
    let tpad4 = tl.pad / 4u;
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    if (i >= tpad4 * p.cin) { return; }
    // i is the store index: (block of 32 tiles, channel, group of 4 tiles in the block).
    let blk = i / (p.cin * 8u);
    let r = i - blk * p.cin * 8u;
    let c = r / 8u;
    let g = blk * 8u + (r - c * 8u);
    let t0 = 4u * g;
    let per = tl.th * tl.tw;
    let b0 = t0 / per;
    let rem = t0 - b0 * per;
    let ty = rem / tl.tw;
    let tx = rem - ty * tl.tw;
    var a: V4; var b: V4; var d: V4; var f: V4;
    if (t0 + 3u < tl.count && tx + 3u < tl.tw) {
        // The 4 tiles are neighbours in one tile row: their 4x4 windows overlap by 2
        // columns, so one 4x10 patch (40 loads instead of 64) covers them.
        let base = ((b0 * p.in_ctot + p.in_coff + c) * p.h) * p.w;
        let iy = i32(2u * ty) - i32(p.ph);
        let ix = i32(2u * tx) - i32(p.pw);
        let sa = bt(in_row(base, iy, ix), in_row(base, iy + 1, ix), in_row(base, iy + 2, ix), in_row(base, iy + 3, ix));
        let sb = bt(in_row(base, iy, ix + 4), in_row(base, iy + 1, ix + 4), in_row(base, iy + 2, ix + 4),
                    in_row(base, iy + 3, ix + 4));
        let sc = bt(in_row2(base, iy, ix + 8), in_row2(base, iy + 1, ix + 8), in_row2(base, iy + 2, ix + 8),
                    in_row2(base, iy + 3, ix + 8));
        a = V4(bt_row(sa.r0), bt_row(sa.r1), bt_row(sa.r2), bt_row(sa.r3));
        b = V4(bt_row(vec4<f32>(sa.r0.zw, sb.r0.xy)), bt_row(vec4<f32>(sa.r1.zw, sb.r1.xy)),
               bt_row(vec4<f32>(sa.r2.zw, sb.r2.xy)), bt_row(vec4<f32>(sa.r3.zw, sb.r3.xy)));
        d = V4(bt_row(sb.r0), bt_row(sb.r1), bt_row(sb.r2), bt_row(sb.r3));
        f = V4(bt_row(vec4<f32>(sb.r0.zw, sc.r0.xy)), bt_row(vec4<f32>(sb.r1.zw, sc.r1.xy)),
               bt_row(vec4<f32>(sb.r2.zw, sc.r2.xy)), bt_row(vec4<f32>(sb.r3.zw, sc.r3.xy)));
    } else {
        a = tile_v(t0, c, tl);
        b = tile_v(t0 + 1u, c, tl);
        d = tile_v(t0 + 2u, c, tl);
        f = tile_v(t0 + 3u, c, tl);
    }
    let es = p.cin * tpad4; // stride between transform elements
    let o = i;
    tv[o] = vec4<f32>(a.r0.x, b.r0.x, d.r0.x, f.r0.x);
    tv[o + es] = vec4<f32>(a.r0.y, b.r0.y, d.r0.y, f.r0.y);
    tv[o + 2u * es] = vec4<f32>(a.r0.z, b.r0.z, d.r0.z, f.r0.z);
    tv[o + 3u * es] = vec4<f32>(a.r0.w, b.r0.w, d.r0.w, f.r0.w);
    tv[o + 4u * es] = vec4<f32>(a.r1.x, b.r1.x, d.r1.x, f.r1.x);
    tv[o + 5u * es] = vec4<f32>(a.r1.y, b.r1.y, d.r1.y, f.r1.y);
    tv[o + 6u * es] = vec4<f32>(a.r1.z, b.r1.z, d.r1.z, f.r1.z);
    tv[o + 7u * es] = vec4<f32>(a.r1.w, b.r1.w, d.r1.w, f.r1.w);
    tv[o + 8u * es] = vec4<f32>(a.r2.x, b.r2.x, d.r2.x, f.r2.x);
    tv[o + 9u * es] = vec4<f32>(a.r2.y, b.r2.y, d.r2.y, f.r2.y);
    tv[o + 10u * es] = vec4<f32>(a.r2.z, b.r2.z, d.r2.z, f.r2.z);
    tv[o + 11u * es] = vec4<f32>(a.r2.w, b.r2.w, d.r2.w, f.r2.w);
    tv[o + 12u * es] = vec4<f32>(a.r3.x, b.r3.x, d.r3.x, f.r3.x);
    tv[o + 13u * es] = vec4<f32>(a.r3.y, b.r3.y, d.r3.y, f.r3.y);
    tv[o + 14u * es] = vec4<f32>(a.r3.z, b.r3.z, d.r3.z, f.r3.z);
    tv[o + 15u * es] = vec4<f32>(a.r3.w, b.r3.w, d.r3.w, f.r3.w);
}

// Portable GEMM: no subgroups, no shared memory. One invocation = 8 tiles x 4 output
// channels of one transform element; a workgroup of 64 covers 512 tiles, wg.y is the
// channel block (the weight load is uniform over the workgroup).
@compute @workgroup_size(WG, 1, 1)
fn wino_gemm(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let tl = tiles();
    let per_wg = WG * GEMM_TILES_PER_INV;
    let nblk = (tl.pad + per_wg - 1u) / per_wg;
    let gi = wg.x + wg.z * p.tiles_x;
    let e = gi / nblk;
    let q = (gi - e * nblk) * per_wg + lid.x * GEMM_TILES_PER_INV;
    if (e >= 16u || q >= tl.pad) { return; }
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y;
    let tpad4 = tl.pad / 4u;
    let g = q / 4u;
    let blk = g / 8u;
    var vi = e * p.cin * tpad4 + blk * p.cin * 8u + (g - blk * 8u);
    var kk = (e * cout4 + ocb) * p.cin;
    var a0 = vec4<f32>(0.0); var a1 = vec4<f32>(0.0); var a2 = vec4<f32>(0.0); var a3 = vec4<f32>(0.0);
    var a4 = vec4<f32>(0.0); var a5 = vec4<f32>(0.0); var a6 = vec4<f32>(0.0); var a7 = vec4<f32>(0.0);
    for (var c = 0u; c < p.cin; c++) {
        let wv = wload(kk);
        kk++;
        let v0 = tv[vi];
        let v1 = tv[vi + 1u];
        vi += 8u;
        a0 = fma(vec4<f32>(v0.x), wv, a0);
        a1 = fma(vec4<f32>(v0.y), wv, a1);
        a2 = fma(vec4<f32>(v0.z), wv, a2);
        a3 = fma(vec4<f32>(v0.w), wv, a3);
        a4 = fma(vec4<f32>(v1.x), wv, a4);
        a5 = fma(vec4<f32>(v1.y), wv, a5);
        a6 = fma(vec4<f32>(v1.z), wv, a6);
        a7 = fma(vec4<f32>(v1.w), wv, a7);
    }
    let o = (e * cout4 + ocb) * tl.pad + q;
    tm[o] = a0;
    tm[o + 1u] = a1;
    tm[o + 2u] = a2;
    tm[o + 3u] = a3;
    tm[o + 4u] = a4;
    tm[o + 5u] = a5;
    tm[o + 6u] = a6;
    tm[o + 7u] = a7;
}

// One invocation = one 2x2 output tile x 4 output channels: 16 vec4 loads.
@compute @workgroup_size(WG, 1, 1)
fn wino_output(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let tl = tiles();
    let t = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    if (t >= tl.count) { return; }
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y;
    let es = tl.pad * cout4;
    let o = ocb * tl.pad + t;
    let m0 = tm[o]; let m1 = tm[o + es]; let m2 = tm[o + 2u * es]; let m3 = tm[o + 3u * es];
    let m4 = tm[o + 4u * es]; let m5 = tm[o + 5u * es]; let m6 = tm[o + 6u * es]; let m7 = tm[o + 7u * es];
    let m8 = tm[o + 8u * es]; let m9 = tm[o + 9u * es]; let m10 = tm[o + 10u * es]; let m11 = tm[o + 11u * es];
    let m12 = tm[o + 12u * es]; let m13 = tm[o + 13u * es]; let m14 = tm[o + 14u * es]; let m15 = tm[o + 15u * es];
    // Rows of A^T M: u (output row 0) and w (output row 1), per column.
    let u0 = m0 + m4 + m8; let u1 = m1 + m5 + m9; let u2 = m2 + m6 + m10; let u3 = m3 + m7 + m11;
    let w0 = m4 - m8 - m12; let w1 = m5 - m9 - m13; let w2 = m6 - m10 - m14; let w3 = m7 - m11 - m15;
    let bv = bias[ocb];
    let y00 = u0 + u1 + u2 + bv;
    let y01 = u1 - u2 - u3 + bv;
    let y10 = w0 + w1 + w2 + bv;
    let y11 = w1 - w2 - w3 + bv;
    let per = tl.th * tl.tw;
    let b = t / per;
    let rem = t - b * per;
    let ty = rem / tl.tw;
    let tx = rem - ty * tl.tw;
    let oy = 2u * ty;
    let ox = 2u * tx;
    let q = (b * p.oh + oy) * p.ow + ox;
    let oc0 = ocb * 4u;
    store(q, oc0, y00);
    if (ox + 1u < p.ow) { store(q + 1u, oc0, y01); }
    if (oy + 1u < p.oh) {
        store(q + p.ow, oc0, y10);
        if (ox + 1u < p.ow) { store(q + p.ow + 1u, oc0, y11); }
    }
}
