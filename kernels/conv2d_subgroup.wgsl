// Subgroup direct-convolution entry point (appended to conv2d.wgsl), for adapters where an
// 8-invocation workgroup is one subgroup (lavapipe's 256-bit SIMD; GPUs with subgroups >= 8).
//
// Why this shape: on lavapipe every storage load is a per-lane scalar loop, so the kernel
// minimises loads per FMA. A workgroup covers 32 output pixels x 32 output channels. Each
// lane loads 4 input values (one per group of 8 pixels) and one vec4 of weights (its own 4
// output channels) per reduction step, and hands the input values to the other lanes with
// subgroupBroadcast: 5 loads feed 32 vec4 FMAs. No shared memory, no barriers.

// The tiles the unrolled bodies below cover; the host's dispatch grid repeats these numbers
// (ShaderModule::shape in runtime/src/ops/conv2d.rs, checked by tests/wgsl_validate.rs).
const SG_PX: u32 = 32u;     // output pixels per workgroup of main and gemm1x1 (4 groups of 8 lanes)
const SG_OC4: u32 = 8u;     // output-channel vec4s per workgroup (one per lane)
const NARROW_PX: u32 = 64u; // output pixels per workgroup of narrow (8 per lane)

// Accumulators are 32 named variables, not arrays: llvmpipe keeps a dynamically indexed
// function-scope array in memory, which turns every FMA into per-lane loads and stores.

@compute @workgroup_size(8, 1, 1)
fn main(@builtin(workgroup_id) wg: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(subgroup_invocation_id) sl: u32) {
    let tile = wg.x + wg.z * p.tiles_x;
    let total = p.n * p.oh * p.ow;
    if (tile * SG_PX >= total) { return; }   // uniform over the workgroup
    let q0 = tile * SG_PX;
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y * SG_OC4 + lid.x;
    // This lane loads pixels q0 + sl + 8g; broadcasts from lane j give pixel q0 + j + 8g.
    let px0 = pixel(q0 + sl + 0u);
    let px1 = pixel(q0 + sl + 8u);
    let px2 = pixel(q0 + sl + 16u);
    let px3 = pixel(q0 + sl + 24u);
    let b = bias[min(ocb, cout4 - 1u)];
    var a0_0 = b; var a0_1 = b; var a0_2 = b; var a0_3 = b; var a0_4 = b; var a0_5 = b; var a0_6 = b; var a0_7 = b;
    var a1_0 = b; var a1_1 = b; var a1_2 = b; var a1_3 = b; var a1_4 = b; var a1_5 = b; var a1_6 = b; var a1_7 = b;
    var a2_0 = b; var a2_1 = b; var a2_2 = b; var a2_3 = b; var a2_4 = b; var a2_5 = b; var a2_6 = b; var a2_7 = b;
    var a3_0 = b; var a3_1 = b; var a3_2 = b; var a3_3 = b; var a3_4 = b; var a3_5 = b; var a3_6 = b; var a3_7 = b;
    // Taps outermost: a tap's input offset and padding test are the same for every channel,
    // so the channel loop inside only steps the offsets (llvmpipe pays per instruction).
    let hw = p.h * p.w;
    let taps = p.kh * p.kw;
    let wbase = min(ocb, cout4 - 1u) * p.k;
    for (var ky = 0u; ky < p.kh; ky++) {
        for (var kx = 0u; kx < p.kw; kx++) {
            let t0 = tap(px0, ky, kx);
            var i0 = t0.x;
            let t1 = tap(px1, ky, kx);
            var i1 = t1.x;
            let t2 = tap(px2, ky, kx);
            var i2 = t2.x;
            let t3 = tap(px3, ky, kx);
            var i3 = t3.x;
            var kk = wbase + ky * p.kw + kx;
            for (var c = 0u; c < p.cin; c++) {
                let wv = wload(kk);
                kk += taps;
                let v0 = select(0.0, x[i0], t0.y == 1u);
                i0 += hw;
                let v1 = select(0.0, x[i1], t1.y == 1u);
                i1 += hw;
                let v2 = select(0.0, x[i2], t2.y == 1u);
                i2 += hw;
                let v3 = select(0.0, x[i3], t3.y == 1u);
                i3 += hw;
                a0_0 = fma(vec4<f32>(subgroupBroadcast(v0, 0u)), wv, a0_0);
                a0_1 = fma(vec4<f32>(subgroupBroadcast(v0, 1u)), wv, a0_1);
                a0_2 = fma(vec4<f32>(subgroupBroadcast(v0, 2u)), wv, a0_2);
                a0_3 = fma(vec4<f32>(subgroupBroadcast(v0, 3u)), wv, a0_3);
                a0_4 = fma(vec4<f32>(subgroupBroadcast(v0, 4u)), wv, a0_4);
                a0_5 = fma(vec4<f32>(subgroupBroadcast(v0, 5u)), wv, a0_5);
                a0_6 = fma(vec4<f32>(subgroupBroadcast(v0, 6u)), wv, a0_6);
                a0_7 = fma(vec4<f32>(subgroupBroadcast(v0, 7u)), wv, a0_7);
                a1_0 = fma(vec4<f32>(subgroupBroadcast(v1, 0u)), wv, a1_0);
                a1_1 = fma(vec4<f32>(subgroupBroadcast(v1, 1u)), wv, a1_1);
                a1_2 = fma(vec4<f32>(subgroupBroadcast(v1, 2u)), wv, a1_2);
                a1_3 = fma(vec4<f32>(subgroupBroadcast(v1, 3u)), wv, a1_3);
                a1_4 = fma(vec4<f32>(subgroupBroadcast(v1, 4u)), wv, a1_4);
                a1_5 = fma(vec4<f32>(subgroupBroadcast(v1, 5u)), wv, a1_5);
                a1_6 = fma(vec4<f32>(subgroupBroadcast(v1, 6u)), wv, a1_6);
                a1_7 = fma(vec4<f32>(subgroupBroadcast(v1, 7u)), wv, a1_7);
                a2_0 = fma(vec4<f32>(subgroupBroadcast(v2, 0u)), wv, a2_0);
                a2_1 = fma(vec4<f32>(subgroupBroadcast(v2, 1u)), wv, a2_1);
                a2_2 = fma(vec4<f32>(subgroupBroadcast(v2, 2u)), wv, a2_2);
                a2_3 = fma(vec4<f32>(subgroupBroadcast(v2, 3u)), wv, a2_3);
                a2_4 = fma(vec4<f32>(subgroupBroadcast(v2, 4u)), wv, a2_4);
                a2_5 = fma(vec4<f32>(subgroupBroadcast(v2, 5u)), wv, a2_5);
                a2_6 = fma(vec4<f32>(subgroupBroadcast(v2, 6u)), wv, a2_6);
                a2_7 = fma(vec4<f32>(subgroupBroadcast(v2, 7u)), wv, a2_7);
                a3_0 = fma(vec4<f32>(subgroupBroadcast(v3, 0u)), wv, a3_0);
                a3_1 = fma(vec4<f32>(subgroupBroadcast(v3, 1u)), wv, a3_1);
                a3_2 = fma(vec4<f32>(subgroupBroadcast(v3, 2u)), wv, a3_2);
                a3_3 = fma(vec4<f32>(subgroupBroadcast(v3, 3u)), wv, a3_3);
                a3_4 = fma(vec4<f32>(subgroupBroadcast(v3, 4u)), wv, a3_4);
                a3_5 = fma(vec4<f32>(subgroupBroadcast(v3, 5u)), wv, a3_5);
                a3_6 = fma(vec4<f32>(subgroupBroadcast(v3, 6u)), wv, a3_6);
                a3_7 = fma(vec4<f32>(subgroupBroadcast(v3, 7u)), wv, a3_7);
            }
        }
    }
    if (ocb >= cout4) { return; }
    let oc0 = ocb * 4u;
    store(q0 + 0u, oc0, a0_0);
    store(q0 + 1u, oc0, a0_1);
    store(q0 + 2u, oc0, a0_2);
    store(q0 + 3u, oc0, a0_3);
    store(q0 + 4u, oc0, a0_4);
    store(q0 + 5u, oc0, a0_5);
    store(q0 + 6u, oc0, a0_6);
    store(q0 + 7u, oc0, a0_7);
    store(q0 + 8u, oc0, a1_0);
    store(q0 + 9u, oc0, a1_1);
    store(q0 + 10u, oc0, a1_2);
    store(q0 + 11u, oc0, a1_3);
    store(q0 + 12u, oc0, a1_4);
    store(q0 + 13u, oc0, a1_5);
    store(q0 + 14u, oc0, a1_6);
    store(q0 + 15u, oc0, a1_7);
    store(q0 + 16u, oc0, a2_0);
    store(q0 + 17u, oc0, a2_1);
    store(q0 + 18u, oc0, a2_2);
    store(q0 + 19u, oc0, a2_3);
    store(q0 + 20u, oc0, a2_4);
    store(q0 + 21u, oc0, a2_5);
    store(q0 + 22u, oc0, a2_6);
    store(q0 + 23u, oc0, a2_7);
    store(q0 + 24u, oc0, a3_0);
    store(q0 + 25u, oc0, a3_1);
    store(q0 + 26u, oc0, a3_2);
    store(q0 + 27u, oc0, a3_3);
    store(q0 + 28u, oc0, a3_4);
    store(q0 + 29u, oc0, a3_5);
    store(q0 + 30u, oc0, a3_6);
    store(q0 + 31u, oc0, a3_7);
}

// 1x1, stride 1, no padding: a plain GEMM over channels. Lane j loads the vec4 of pixels
// q0 + 4j .. q0 + 4j + 3 (one load instead of four; needs H*W % 4 == 0) and broadcasts it;
// per channel step 2 loads feed 32 vec4 FMAs.
@group(0) @binding(6) var<storage, read_write> xv: array<vec4<f32>>;

@compute @workgroup_size(8, 1, 1)
fn gemm1x1(@builtin(workgroup_id) wg: vec3<u32>,
           @builtin(local_invocation_id) lid: vec3<u32>,
           @builtin(subgroup_invocation_id) sl: u32) {
    let tile = wg.x + wg.z * p.tiles_x;
    let hw = p.h * p.w;
    let total = p.n * hw;
    if (tile * SG_PX >= total) { return; }
    let q0 = tile * SG_PX;
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y * SG_OC4 + lid.x;
    let q = q0 + 4u * sl;
    let ok = q < total;
    let qq = min(q, total - 4u);
    let bimg = qq / hw;
    let base4 = ((bimg * p.in_ctot + p.in_coff) * hw + (qq - bimg * hw)) / 4u;
    let hw4 = hw / 4u;
    let b = bias[min(ocb, cout4 - 1u)];
    var a0_0 = b; var a0_1 = b; var a0_2 = b; var a0_3 = b;
    var a1_0 = b; var a1_1 = b; var a1_2 = b; var a1_3 = b;
    var a2_0 = b; var a2_1 = b; var a2_2 = b; var a2_3 = b;
    var a3_0 = b; var a3_1 = b; var a3_2 = b; var a3_3 = b;
    var a4_0 = b; var a4_1 = b; var a4_2 = b; var a4_3 = b;
    var a5_0 = b; var a5_1 = b; var a5_2 = b; var a5_3 = b;
    var a6_0 = b; var a6_1 = b; var a6_2 = b; var a6_3 = b;
    var a7_0 = b; var a7_1 = b; var a7_2 = b; var a7_3 = b;
    var kk = min(ocb, cout4 - 1u) * p.k;
    for (var c = 0u; c < p.cin; c++) {
        let wv = wload(kk);
        kk++;
        let v = select(vec4<f32>(0.0), xv[base4 + c * hw4], ok);
        let v0 = subgroupBroadcast(v, 0u);
        a0_0 = fma(vec4<f32>(v0.x), wv, a0_0);
        a0_1 = fma(vec4<f32>(v0.y), wv, a0_1);
        a0_2 = fma(vec4<f32>(v0.z), wv, a0_2);
        a0_3 = fma(vec4<f32>(v0.w), wv, a0_3);
        let v1 = subgroupBroadcast(v, 1u);
        a1_0 = fma(vec4<f32>(v1.x), wv, a1_0);
        a1_1 = fma(vec4<f32>(v1.y), wv, a1_1);
        a1_2 = fma(vec4<f32>(v1.z), wv, a1_2);
        a1_3 = fma(vec4<f32>(v1.w), wv, a1_3);
        let v2 = subgroupBroadcast(v, 2u);
        a2_0 = fma(vec4<f32>(v2.x), wv, a2_0);
        a2_1 = fma(vec4<f32>(v2.y), wv, a2_1);
        a2_2 = fma(vec4<f32>(v2.z), wv, a2_2);
        a2_3 = fma(vec4<f32>(v2.w), wv, a2_3);
        let v3 = subgroupBroadcast(v, 3u);
        a3_0 = fma(vec4<f32>(v3.x), wv, a3_0);
        a3_1 = fma(vec4<f32>(v3.y), wv, a3_1);
        a3_2 = fma(vec4<f32>(v3.z), wv, a3_2);
        a3_3 = fma(vec4<f32>(v3.w), wv, a3_3);
        let v4 = subgroupBroadcast(v, 4u);
        a4_0 = fma(vec4<f32>(v4.x), wv, a4_0);
        a4_1 = fma(vec4<f32>(v4.y), wv, a4_1);
        a4_2 = fma(vec4<f32>(v4.z), wv, a4_2);
        a4_3 = fma(vec4<f32>(v4.w), wv, a4_3);
        let v5 = subgroupBroadcast(v, 5u);
        a5_0 = fma(vec4<f32>(v5.x), wv, a5_0);
        a5_1 = fma(vec4<f32>(v5.y), wv, a5_1);
        a5_2 = fma(vec4<f32>(v5.z), wv, a5_2);
        a5_3 = fma(vec4<f32>(v5.w), wv, a5_3);
        let v6 = subgroupBroadcast(v, 6u);
        a6_0 = fma(vec4<f32>(v6.x), wv, a6_0);
        a6_1 = fma(vec4<f32>(v6.y), wv, a6_1);
        a6_2 = fma(vec4<f32>(v6.z), wv, a6_2);
        a6_3 = fma(vec4<f32>(v6.w), wv, a6_3);
        let v7 = subgroupBroadcast(v, 7u);
        a7_0 = fma(vec4<f32>(v7.x), wv, a7_0);
        a7_1 = fma(vec4<f32>(v7.y), wv, a7_1);
        a7_2 = fma(vec4<f32>(v7.z), wv, a7_2);
        a7_3 = fma(vec4<f32>(v7.w), wv, a7_3);
    }
    if (ocb >= cout4) { return; }
    let oc0 = ocb * 4u;
    store(q0 + 0u, oc0, a0_0);
    store(q0 + 1u, oc0, a0_1);
    store(q0 + 2u, oc0, a0_2);
    store(q0 + 3u, oc0, a0_3);
    store(q0 + 4u, oc0, a1_0);
    store(q0 + 5u, oc0, a1_1);
    store(q0 + 6u, oc0, a1_2);
    store(q0 + 7u, oc0, a1_3);
    store(q0 + 8u, oc0, a2_0);
    store(q0 + 9u, oc0, a2_1);
    store(q0 + 10u, oc0, a2_2);
    store(q0 + 11u, oc0, a2_3);
    store(q0 + 12u, oc0, a3_0);
    store(q0 + 13u, oc0, a3_1);
    store(q0 + 14u, oc0, a3_2);
    store(q0 + 15u, oc0, a3_3);
    store(q0 + 16u, oc0, a4_0);
    store(q0 + 17u, oc0, a4_1);
    store(q0 + 18u, oc0, a4_2);
    store(q0 + 19u, oc0, a4_3);
    store(q0 + 20u, oc0, a5_0);
    store(q0 + 21u, oc0, a5_1);
    store(q0 + 22u, oc0, a5_2);
    store(q0 + 23u, oc0, a5_3);
    store(q0 + 24u, oc0, a6_0);
    store(q0 + 25u, oc0, a6_1);
    store(q0 + 26u, oc0, a6_2);
    store(q0 + 27u, oc0, a6_3);
    store(q0 + 28u, oc0, a7_0);
    store(q0 + 29u, oc0, a7_1);
    store(q0 + 30u, oc0, a7_2);
    store(q0 + 31u, oc0, a7_3);
}


// Narrow layers (cout <= 16, e.g. the YOLOv5 stem and small C3 branches): the 32-channel
// tile above would leave half its lanes idle. Here lanes run over pixels instead: lane l
// owns pixels q0 + l + 8g (g < 8) and all 16 channels, loads its own inputs, and lanes 0-3
// load one vec4 of weights each that every lane takes by broadcast. 64 px x 16 oc per
// workgroup; per reduction step 8 + 1 loads feed 32 vec4 FMAs, all of them useful.
@compute @workgroup_size(8, 1, 1)
fn narrow(@builtin(workgroup_id) wg: vec3<u32>,
          @builtin(local_invocation_id) lid: vec3<u32>,
          @builtin(subgroup_invocation_id) sl: u32) {
    let tile = wg.x + wg.z * p.tiles_x;
    let total = p.n * p.oh * p.ow;
    if (tile * NARROW_PX >= total) { return; }
    let q0 = tile * NARROW_PX + lid.x;
    let cout4 = (p.cout + 3u) / 4u;
    let px0 = pixel(q0 + 0u);
    let px1 = pixel(q0 + 8u);
    let px2 = pixel(q0 + 16u);
    let px3 = pixel(q0 + 24u);
    let px4 = pixel(q0 + 32u);
    let px5 = pixel(q0 + 40u);
    let px6 = pixel(q0 + 48u);
    let px7 = pixel(q0 + 56u);
    let b0 = acc4(bias[min(0u, cout4 - 1u)]);
    let b1 = acc4(bias[min(1u, cout4 - 1u)]);
    let b2 = acc4(bias[min(2u, cout4 - 1u)]);
    let b3 = acc4(bias[min(3u, cout4 - 1u)]);
    var a0_0 = b0; var a0_1 = b1; var a0_2 = b2; var a0_3 = b3;
    var a1_0 = b0; var a1_1 = b1; var a1_2 = b2; var a1_3 = b3;
    var a2_0 = b0; var a2_1 = b1; var a2_2 = b2; var a2_3 = b3;
    var a3_0 = b0; var a3_1 = b1; var a3_2 = b2; var a3_3 = b3;
    var a4_0 = b0; var a4_1 = b1; var a4_2 = b2; var a4_3 = b3;
    var a5_0 = b0; var a5_1 = b1; var a5_2 = b2; var a5_3 = b3;
    var a6_0 = b0; var a6_1 = b1; var a6_2 = b2; var a6_3 = b3;
    var a7_0 = b0; var a7_1 = b1; var a7_2 = b2; var a7_3 = b3;
    let hw = p.h * p.w;
    let taps = p.kh * p.kw;
    // Lane l < 4 loads the weights of channels 4l..4l+3 (others repeat the last block).
    let wbase = min(sl, cout4 - 1u) * p.k;
    for (var ky = 0u; ky < p.kh; ky++) {
        for (var kx = 0u; kx < p.kw; kx++) {
            let t0 = tap(px0, ky, kx);
            var i0 = t0.x;
            let t1 = tap(px1, ky, kx);
            var i1 = t1.x;
            let t2 = tap(px2, ky, kx);
            var i2 = t2.x;
            let t3 = tap(px3, ky, kx);
            var i3 = t3.x;
            let t4 = tap(px4, ky, kx);
            var i4 = t4.x;
            let t5 = tap(px5, ky, kx);
            var i5 = t5.x;
            let t6 = tap(px6, ky, kx);
            var i6 = t6.x;
            let t7 = tap(px7, ky, kx);
            var i7 = t7.x;
            var kk = wbase + ky * p.kw + kx;
            for (var c = 0u; c < p.cin; c++) {
                let wv = wload(kk);
                kk += taps;
                let w0 = subgroupBroadcast(wv, 0u);
                let w1 = subgroupBroadcast(wv, 1u);
                let w2 = subgroupBroadcast(wv, 2u);
                let w3 = subgroupBroadcast(wv, 3u);
                let v0 = splat(select(0.0, x[i0], t0.y == 1u));
                i0 += hw;
                a0_0 = fma(v0, w0, a0_0);
                a0_1 = fma(v0, w1, a0_1);
                a0_2 = fma(v0, w2, a0_2);
                a0_3 = fma(v0, w3, a0_3);
                let v1 = splat(select(0.0, x[i1], t1.y == 1u));
                i1 += hw;
                a1_0 = fma(v1, w0, a1_0);
                a1_1 = fma(v1, w1, a1_1);
                a1_2 = fma(v1, w2, a1_2);
                a1_3 = fma(v1, w3, a1_3);
                let v2 = splat(select(0.0, x[i2], t2.y == 1u));
                i2 += hw;
                a2_0 = fma(v2, w0, a2_0);
                a2_1 = fma(v2, w1, a2_1);
                a2_2 = fma(v2, w2, a2_2);
                a2_3 = fma(v2, w3, a2_3);
                let v3 = splat(select(0.0, x[i3], t3.y == 1u));
                i3 += hw;
                a3_0 = fma(v3, w0, a3_0);
                a3_1 = fma(v3, w1, a3_1);
                a3_2 = fma(v3, w2, a3_2);
                a3_3 = fma(v3, w3, a3_3);
                let v4 = splat(select(0.0, x[i4], t4.y == 1u));
                i4 += hw;
                a4_0 = fma(v4, w0, a4_0);
                a4_1 = fma(v4, w1, a4_1);
                a4_2 = fma(v4, w2, a4_2);
                a4_3 = fma(v4, w3, a4_3);
                let v5 = splat(select(0.0, x[i5], t5.y == 1u));
                i5 += hw;
                a5_0 = fma(v5, w0, a5_0);
                a5_1 = fma(v5, w1, a5_1);
                a5_2 = fma(v5, w2, a5_2);
                a5_3 = fma(v5, w3, a5_3);
                let v6 = splat(select(0.0, x[i6], t6.y == 1u));
                i6 += hw;
                a6_0 = fma(v6, w0, a6_0);
                a6_1 = fma(v6, w1, a6_1);
                a6_2 = fma(v6, w2, a6_2);
                a6_3 = fma(v6, w3, a6_3);
                let v7 = splat(select(0.0, x[i7], t7.y == 1u));
                i7 += hw;
                a7_0 = fma(v7, w0, a7_0);
                a7_1 = fma(v7, w1, a7_1);
                a7_2 = fma(v7, w2, a7_2);
                a7_3 = fma(v7, w3, a7_3);
            }
        }
    }
    store(q0 + 0u, 0u, vec4<f32>(a0_0));
    if (cout4 > 1u) { store(q0 + 0u, 4u, vec4<f32>(a0_1)); }
    if (cout4 > 2u) { store(q0 + 0u, 8u, vec4<f32>(a0_2)); }
    if (cout4 > 3u) { store(q0 + 0u, 12u, vec4<f32>(a0_3)); }
    store(q0 + 8u, 0u, vec4<f32>(a1_0));
    if (cout4 > 1u) { store(q0 + 8u, 4u, vec4<f32>(a1_1)); }
    if (cout4 > 2u) { store(q0 + 8u, 8u, vec4<f32>(a1_2)); }
    if (cout4 > 3u) { store(q0 + 8u, 12u, vec4<f32>(a1_3)); }
    store(q0 + 16u, 0u, vec4<f32>(a2_0));
    if (cout4 > 1u) { store(q0 + 16u, 4u, vec4<f32>(a2_1)); }
    if (cout4 > 2u) { store(q0 + 16u, 8u, vec4<f32>(a2_2)); }
    if (cout4 > 3u) { store(q0 + 16u, 12u, vec4<f32>(a2_3)); }
    store(q0 + 24u, 0u, vec4<f32>(a3_0));
    if (cout4 > 1u) { store(q0 + 24u, 4u, vec4<f32>(a3_1)); }
    if (cout4 > 2u) { store(q0 + 24u, 8u, vec4<f32>(a3_2)); }
    if (cout4 > 3u) { store(q0 + 24u, 12u, vec4<f32>(a3_3)); }
    store(q0 + 32u, 0u, vec4<f32>(a4_0));
    if (cout4 > 1u) { store(q0 + 32u, 4u, vec4<f32>(a4_1)); }
    if (cout4 > 2u) { store(q0 + 32u, 8u, vec4<f32>(a4_2)); }
    if (cout4 > 3u) { store(q0 + 32u, 12u, vec4<f32>(a4_3)); }
    store(q0 + 40u, 0u, vec4<f32>(a5_0));
    if (cout4 > 1u) { store(q0 + 40u, 4u, vec4<f32>(a5_1)); }
    if (cout4 > 2u) { store(q0 + 40u, 8u, vec4<f32>(a5_2)); }
    if (cout4 > 3u) { store(q0 + 40u, 12u, vec4<f32>(a5_3)); }
    store(q0 + 48u, 0u, vec4<f32>(a6_0));
    if (cout4 > 1u) { store(q0 + 48u, 4u, vec4<f32>(a6_1)); }
    if (cout4 > 2u) { store(q0 + 48u, 8u, vec4<f32>(a6_2)); }
    if (cout4 > 3u) { store(q0 + 48u, 12u, vec4<f32>(a6_3)); }
    store(q0 + 56u, 0u, vec4<f32>(a7_0));
    if (cout4 > 1u) { store(q0 + 56u, 4u, vec4<f32>(a7_1)); }
    if (cout4 > 2u) { store(q0 + 56u, 8u, vec4<f32>(a7_2)); }
    if (cout4 > 3u) { store(q0 + 56u, 12u, vec4<f32>(a7_3)); }
}
