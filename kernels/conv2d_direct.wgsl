// Portable direct-convolution entry point (appended to conv2d.wgsl): no subgroups, no
// shared memory. Each invocation computes 4 output channels (one vec4 of weights) for 4
// consecutive pixels. For adapters without usable subgroups, and the baseline that tuned
// GPU variants are measured against.

// Invocations per workgroup: set by the host (runtime/src/ops/conv2d.rs, `DIRECT_WG`),
// whose tile of WG x 4 pixels sizes the dispatch grid.
override WG: u32;
// Consecutive output pixels per invocation (the host's tile is WG x DIRECT_PX pixels).
const DIRECT_PX: u32 = 4u;

@compute @workgroup_size(WG, 1, 1)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let tile = wg.x + wg.z * p.tiles_x;
    let q0 = (tile * WG + lid.x) * DIRECT_PX;
    let total = p.n * p.oh * p.ow;
    if (q0 >= total) { return; }
    let ocb = wg.y;
    let px0 = pixel(q0);
    let px1 = pixel(q0 + 1u);
    let px2 = pixel(q0 + 2u);
    let px3 = pixel(q0 + 3u);
    let b = acc4(bias[ocb]);
    var a0 = b; var a1 = b; var a2 = b; var a3 = b;
    var kk = ocb * p.k;
    for (var c = 0u; c < p.cin; c++) {
        for (var ky = 0u; ky < p.kh; ky++) {
            for (var kx = 0u; kx < p.kw; kx++) {
                let wv = wload(kk);
                kk++;
                a0 = fma(splat(load(px0, c, ky, kx)), wv, a0);
                a1 = fma(splat(load(px1, c, ky, kx)), wv, a1);
                a2 = fma(splat(load(px2, c, ky, kx)), wv, a2);
                a3 = fma(splat(load(px3, c, ky, kx)), wv, a3);
            }
        }
    }
    let oc0 = ocb * 4u;
    store(q0, oc0, vec4<f32>(a0));
    store(q0 + 1u, oc0, vec4<f32>(a1));
    store(q0 + 2u, oc0, vec4<f32>(a2));
    store(q0 + 3u, oc0, vec4<f32>(a3));
}
