// Fully connected layer and row softmax on [N, M] rows.

struct P {
    n: u32, k: u32, m: u32, act: u32,
    tiles_x: u32, _p0: u32, _p1: u32, _p2: u32,
}

// Invocations per workgroup: set by the host (runtime/src/ops/linear.rs, `WG`), which sizes the
// dispatch grid with the same number.
override WG: u32;

@group(0) @binding(0) var<storage, read_write> x: array<f32>;
@group(0) @binding(1) var<storage, read> wt: array<f32>;   // [m][k], PyTorch's layout
@group(0) @binding(2) var<storage, read> bias: array<f32>; // [m]
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<uniform> p: P;

// y[n, m] = act(sum_k x[n, k] w[m, k] + b[m])
@compute @workgroup_size(WG, 1, 1)
fn linear(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    if (i >= p.n * p.m) { return; }
    let m = i % p.m;
    let n = i / p.m;
    var s = bias[m];
    for (var j = 0u; j < p.k; j++) { s = fma(x[n * p.k + j], wt[m * p.k + j], s); }
    y[i] = act1(s, p.act);
}

// One invocation per row: subtract the max for stability, exponentiate, normalise.
@compute @workgroup_size(WG, 1, 1)
fn softmax(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let n = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    if (n >= p.n) { return; }
    let base = n * p.m;
    var mx = -3.402823e38;
    for (var j = 0u; j < p.m; j++) { mx = max(mx, x[base + j]); }
    var s = 0.0;
    for (var j = 0u; j < p.m; j++) { s += exp(x[base + j] - mx); }
    for (var j = 0u; j < p.m; j++) { y[base + j] = exp(x[base + j] - mx) / s; }
}
