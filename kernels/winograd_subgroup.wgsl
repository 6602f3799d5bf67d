// Subgroup GEMM for Winograd (appended to winograd.wgsl), for adapters where an 8-lane
// workgroup is one subgroup. The structure of gemm1x1 in conv2d_subgroup.wgsl: a workgroup
// covers 32 tiles x 32 output channels of one transform element; per input channel each
// lane loads one vec4 of V (its 4 tiles) and one vec4 of U (its 4 output channels) and the
// V vectors reach the other lanes through subgroupBroadcast: 2 loads feed 32 vec4 FMAs.
// Accumulators are named variables (llvmpipe keeps indexed arrays in memory).

// Output-channel vec4s per workgroup (one per lane); a workgroup's 32 tiles are TILE_PAD.
// The host repeats it (ShaderModule::shape in runtime/src/ops/winograd.rs).
const WSG_OC4: u32 = 8u;

@compute @workgroup_size(8, 1, 1)
fn wino_gemm_sg(@builtin(workgroup_id) wg: vec3<u32>,
                @builtin(local_invocation_id) lid: vec3<u32>,
                @builtin(subgroup_invocation_id) sl: u32) {
    let tl = tiles();
    let nblk = tl.pad / TILE_PAD;
    let gi = wg.x + wg.z * p.tiles_x;
    let e = gi / nblk;
    if (e >= 16u) { return; }   // uniform over the workgroup
    let q0 = (gi - e * nblk) * TILE_PAD;
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y * WSG_OC4 + lid.x;
    let tpad4 = tl.pad / 4u;
    var vi = e * p.cin * tpad4 + (q0 / TILE_PAD) * p.cin * 8u + sl;
    var kk = (e * cout4 + min(ocb, cout4 - 1u)) * p.cin;
    var a0_0 = vec4<f32>(0.0); var a0_1 = vec4<f32>(0.0); var a0_2 = vec4<f32>(0.0); var a0_3 = vec4<f32>(0.0);
    var a1_0 = vec4<f32>(0.0); var a1_1 = vec4<f32>(0.0); var a1_2 = vec4<f32>(0.0); var a1_3 = vec4<f32>(0.0);
    var a2_0 = vec4<f32>(0.0); var a2_1 = vec4<f32>(0.0); var a2_2 = vec4<f32>(0.0); var a2_3 = vec4<f32>(0.0);
    var a3_0 = vec4<f32>(0.0); var a3_1 = vec4<f32>(0.0); var a3_2 = vec4<f32>(0.0); var a3_3 = vec4<f32>(0.0);
    var a4_0 = vec4<f32>(0.0); var a4_1 = vec4<f32>(0.0); var a4_2 = vec4<f32>(0.0); var a4_3 = vec4<f32>(0.0);
    var a5_0 = vec4<f32>(0.0); var a5_1 = vec4<f32>(0.0); var a5_2 = vec4<f32>(0.0); var a5_3 = vec4<f32>(0.0);
    var a6_0 = vec4<f32>(0.0); var a6_1 = vec4<f32>(0.0); var a6_2 = vec4<f32>(0.0); var a6_3 = vec4<f32>(0.0);
    var a7_0 = vec4<f32>(0.0); var a7_1 = vec4<f32>(0.0); var a7_2 = vec4<f32>(0.0); var a7_3 = vec4<f32>(0.0);
    for (var c = 0u; c < p.cin; c++) {
        let wv = wload(kk);
        kk++;
        let v = tv[vi];
        vi += 8u;
        a0_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 0u)), wv, a0_0);
        a0_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 0u)), wv, a0_1);
        a0_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 0u)), wv, a0_2);
        a0_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 0u)), wv, a0_3);
        a1_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 1u)), wv, a1_0);
        a1_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 1u)), wv, a1_1);
        a1_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 1u)), wv, a1_2);
        a1_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 1u)), wv, a1_3);
        a2_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 2u)), wv, a2_0);
        a2_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 2u)), wv, a2_1);
        a2_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 2u)), wv, a2_2);
        a2_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 2u)), wv, a2_3);
        a3_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 3u)), wv, a3_0);
        a3_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 3u)), wv, a3_1);
        a3_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 3u)), wv, a3_2);
        a3_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 3u)), wv, a3_3);
        a4_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 4u)), wv, a4_0);
        a4_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 4u)), wv, a4_1);
        a4_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 4u)), wv, a4_2);
        a4_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 4u)), wv, a4_3);
        a5_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 5u)), wv, a5_0);
        a5_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 5u)), wv, a5_1);
        a5_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 5u)), wv, a5_2);
        a5_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 5u)), wv, a5_3);
        a6_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 6u)), wv, a6_0);
        a6_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 6u)), wv, a6_1);
        a6_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 6u)), wv, a6_2);
        a6_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 6u)), wv, a6_3);
        a7_0 = fma(vec4<f32>(subgroupBroadcast(v.x, 7u)), wv, a7_0);
        a7_1 = fma(vec4<f32>(subgroupBroadcast(v.y, 7u)), wv, a7_1);
        a7_2 = fma(vec4<f32>(subgroupBroadcast(v.z, 7u)), wv, a7_2);
        a7_3 = fma(vec4<f32>(subgroupBroadcast(v.w, 7u)), wv, a7_3);
    }
    if (ocb >= cout4) { return; }
    let o = (e * cout4 + ocb) * tl.pad + q0;
    tm[o] = a0_0;
    tm[o + 1u] = a0_1;
    tm[o + 2u] = a0_2;
    tm[o + 3u] = a0_3;
    tm[o + 4u] = a1_0;
    tm[o + 5u] = a1_1;
    tm[o + 6u] = a1_2;
    tm[o + 7u] = a1_3;
    tm[o + 8u] = a2_0;
    tm[o + 9u] = a2_1;
    tm[o + 10u] = a2_2;
    tm[o + 11u] = a2_3;
    tm[o + 12u] = a3_0;
    tm[o + 13u] = a3_1;
    tm[o + 14u] = a3_2;
    tm[o + 15u] = a3_3;
    tm[o + 16u] = a4_0;
    tm[o + 17u] = a4_1;
    tm[o + 18u] = a4_2;
    tm[o + 19u] = a4_3;
    tm[o + 20u] = a5_0;
    tm[o + 21u] = a5_1;
    tm[o + 22u] = a5_2;
    tm[o + 23u] = a5_3;
    tm[o + 24u] = a6_0;
    tm[o + 25u] = a6_1;
    tm[o + 26u] = a6_2;
    tm[o + 27u] = a6_3;
    tm[o + 28u] = a7_0;
    tm[o + 29u] = a7_1;
    tm[o + 30u] = a7_2;
    tm[o + 31u] = a7_3;
}
