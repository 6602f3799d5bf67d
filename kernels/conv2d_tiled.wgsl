// Shared-memory tiled convolution entry point (appended to conv2d.wgsl), for real GPUs:
// implicit GEMM over the im2col reduction K = cin*kh*kw, the classic GPU structure.
//
// Why this shape: GPUs have 32/64-wide subgroups and fast shared memory, where the 8-lane
// subgroup kernel leaves most of a workgroup idle. A 16x16 workgroup owns 64 output pixels x
// 64 output channels. Per reduction step of 16 the workgroup stages a 16 x 64-pixel input
// tile (padding and edges as zeros) and a 16 x 16-vec4 weight tile in workgroup memory (each
// invocation loads 4 input values and 1 weight vec4); then each invocation accumulates 4 pixels
// x 4 channels from it (2 shared vec4 loads per 4 vec4 FMAs). Shared memory: 8.25 KiB.
//
// Invocation (lx, ly) owns output pixels q0 + lx + 16j (j = 0..3: adjacent invocations write
// adjacent pixels) and output channels 4 * (ocb0 + ly) .. + 3. It also stages the input for
// exactly those pixels at reduction index k0 + ly, so pixel() runs once, outside the loop.
// Tiles and accumulators are acc4 (the weight part's arithmetic type): f32, or f16 with
// --precision f16 where the adapter has shader-f16, which halves the shared memory too.
// On lavapipe this is slow (shared memory is a per-lane loop, barriers are coroutine
// switches); the subgroup kernel is chosen there.

const TBK: u32 = 16u;
// The tile a workgroup owns; the host's dispatch grid repeats these numbers
// (ShaderModule::shape in runtime/src/ops/conv2d.rs, checked by tests/wgsl_validate.rs).
const TILED_PX: u32 = 64u;   // output pixels (4 per invocation column)
const TILED_OC4: u32 = 16u;  // output-channel vec4s (one per invocation row)

// xs[k * 16 + lx] = input at reduction index k0 + k for pixels q0 + lx + 16j (component j).
var<workgroup> xs: array<acc4, 256>;
// ws[k * WS + o] = weights of output channels 4 * (ocb0 + o) .. + 3 at reduction index k0 + k.
// Rows are padded to 17 vec4s: the staging writes go down a column, and an unpadded stride of
// 16 vec4s would put them all in one shared-memory bank.
const WS: u32 = 17u;
var<workgroup> ws: array<acc4, 272>;

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lx = lid.x;
    let ly = lid.y;
    let tile = wg.x + wg.z * p.tiles_x;
    let q0 = tile * TILED_PX;
    let cout4 = (p.cout + 3u) / 4u;
    let ocb = wg.y * TILED_OC4 + ly;
    let ocw = min(ocb, cout4 - 1u);
    let px0 = pixel(q0 + lx);
    let px1 = pixel(q0 + lx + 16u);
    let px2 = pixel(q0 + lx + 32u);
    let px3 = pixel(q0 + lx + 48u);
    let taps = p.kh * p.kw;
    // The weights this invocation stages are its own 4 channels, at reduction index k0 + lx.
    let wrow = ocw * p.k;
    let b = acc4(bias[ocw]);
    var acc0 = b; var acc1 = b; var acc2 = b; var acc3 = b;
    // No early return: every invocation must reach every barrier.
    for (var k0 = 0u; k0 < p.k; k0 += TBK) {
        // Stage the input: reduction index k0 + ly -> (channel, tap).
        let ki = k0 + ly;
        let kin = ki < p.k;
        var c = ki;
        var ky = 0u;
        var kx = 0u;
        if (taps != 1u) {
            c = ki / taps;
            let t = ki - c * taps;
            ky = t / p.kw;
            kx = t - ky * p.kw;
        }
        c = min(c, p.cin - 1u);
        xs[ly * 16u + lx] = select(acc4(0.0), acc4(vec4<f32>(
            load(px0, c, ky, kx),
            load(px1, c, ky, kx),
            load(px2, c, ky, kx),
            load(px3, c, ky, kx),
        )), kin);
        // Stage the weights. Consecutive lx read consecutive vec4s of one packed row.
        let kwi = k0 + lx;
        ws[lx * WS + ly] = select(acc4(0.0), wload(wrow + min(kwi, p.k - 1u)), kwi < p.k);
        workgroupBarrier();
        for (var k = 0u; k < TBK; k++) {
            let a = xs[k * 16u + lx];
            let w = ws[k * WS + ly];
            acc0 = fma(acc4(a.x), w, acc0);
            acc1 = fma(acc4(a.y), w, acc1);
            acc2 = fma(acc4(a.z), w, acc2);
            acc3 = fma(acc4(a.w), w, acc3);
        }
        workgroupBarrier();
    }
    if (ocb >= cout4) { return; }
    let oc0 = ocb * 4u;
    store(q0 + lx, oc0, vec4<f32>(acc0));
    store(q0 + lx + 16u, oc0, vec4<f32>(acc1));
    store(q0 + lx + 32u, oc0, vec4<f32>(acc2));
    store(q0 + lx + 48u, oc0, vec4<f32>(acc3));
}
