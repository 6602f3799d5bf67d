// Subgroup direct-convolution entry point (appended to conv2d.wgsl), for adapters where an
// 8-invocation workgroup is one subgroup (lavapipe's 256-bit SIMD; GPUs with subgroups >= 8).
//
// Why this shape: on lavapipe every storage load is a per-lane scalar loop, so the kernel
// minimises loads per FMA. A workgroup covers 32 output pixels x 32 output channels. Each
// lane loads 4 input values (one per group of 8 pixels) and one vec4 of weights (its own 4
// output channels) per reduction step, and hands the input values to the other lanes with
// subgroupBroadcast: 5 loads feed 32 vec4 FMAs. No shared memory, no barriers.

// acc[j] += broadcast(v from lane j) * wv, for the 8 pixels that the 8 lanes loaded.
fn fma8(v: f32, wv: vec4<f32>, acc: ptr<function, array<vec4<f32>, 8>>) {
    (*acc)[0] = fma(vec4<f32>(subgroupBroadcast(v, 0u)), wv, (*acc)[0]);
    (*acc)[1] = fma(vec4<f32>(subgroupBroadcast(v, 1u)), wv, (*acc)[1]);
    (*acc)[2] = fma(vec4<f32>(subgroupBroadcast(v, 2u)), wv, (*acc)[2]);
    (*acc)[3] = fma(vec4<f32>(subgroupBroadcast(v, 3u)), wv, (*acc)[3]);
    (*acc)[4] = fma(vec4<f32>(subgroupBroadcast(v, 4u)), wv, (*acc)[4]);
    (*acc)[5] = fma(vec4<f32>(subgroupBroadcast(v, 5u)), wv, (*acc)[5]);
    (*acc)[6] = fma(vec4<f32>(subgroupBroadcast(v, 6u)), wv, (*acc)[6]);
    (*acc)[7] = fma(vec4<f32>(subgroupBroadcast(v, 7u)), wv, (*acc)[7]);
}

@compute @workgroup_size(8, 1, 1)
fn main(@builtin(workgroup_id) wg: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(subgroup_invocation_id) sl: u32) {
    let tile = wg.x + wg.z * p.tiles_x;
    let total = p.n * p.oh * p.ow;
    if (tile * 32u >= total) { return; }   // uniform over the workgroup
    let q0 = tile * 32u;
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y * 8u + lid.x;
    let wrow = min(ocb, cout4 - 1u) * p.k;
    // This lane loads pixels q0 + sl + 8g; broadcasts from lane j give pixel q0 + j + 8g.
    let px0 = pixel(q0 + sl);
    let px1 = pixel(q0 + sl + 8u);
    let px2 = pixel(q0 + sl + 16u);
    let px3 = pixel(q0 + sl + 24u);
    var a0: array<vec4<f32>, 8>;
    var a1: array<vec4<f32>, 8>;
    var a2: array<vec4<f32>, 8>;
    var a3: array<vec4<f32>, 8>;
    let b = bias[min(ocb, cout4 - 1u)];
    for (var j = 0u; j < 8u; j++) { a0[j] = b; a1[j] = b; a2[j] = b; a3[j] = b; }
    var kk = wrow;
    for (var c = 0u; c < p.cin; c++) {
        for (var ky = 0u; ky < p.kh; ky++) {
            for (var kx = 0u; kx < p.kw; kx++) {
                let wv = wt[kk];
                kk++;
                fma8(load(px0, c, ky, kx), wv, &a0);
                fma8(load(px1, c, ky, kx), wv, &a1);
                fma8(load(px2, c, ky, kx), wv, &a2);
                fma8(load(px3, c, ky, kx), wv, &a3);
            }
        }
    }
    if (ocb >= cout4) { return; }
    let oc0 = ocb * 4u;
    for (var j = 0u; j < 8u; j++) {
        store(q0 + j, oc0, a0[j]);
        store(q0 + j + 8u, oc0, a1[j]);
        store(q0 + j + 16u, oc0, a2[j]);
        store(q0 + j + 24u, oc0, a3[j]);
    }
}
