// Elementwise kernels on NCHW channel views (ctot, coff): nearest upsample (also a plain
// copy into a channel offset when f = 1), add with fused activation and an optional nearest
// upsample of the second operand (HRNet's fuse layers), and a standalone activation.
// One invocation per run of up to 4 consecutive elements of a row: the row's (n, c, y) costs
// a few integer divisions (a per-lane loop on llvmpipe), paid once per run instead of once
// per element. The 1-D grid is folded into x and z (tiles_x) to stay under
// max_compute_workgroups_per_dimension.

struct P {
    n: u32, c: u32, h: u32, w: u32,
    a_ctot: u32, a_coff: u32, b_ctot: u32, b_coff: u32,
    y_ctot: u32, y_coff: u32, f: u32, act: u32,
    bh: u32, bw: u32, tiles_x: u32, _p0: u32,
}

// Invocations per workgroup: set by the host (runtime/src/ops/elementwise.rs, `WG`), which sizes the
// dispatch grid with the same number.
override WG: u32;

@group(0) @binding(0) var<storage, read_write> a: array<f32>;
@group(0) @binding(1) var<storage, read_write> b: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<uniform> p: P;

struct Run { ok: bool, n: u32, c: u32, yy: u32, x0: u32, len: u32 }

fn run(wg: vec3<u32>, lid: vec3<u32>) -> Run {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    let w4 = (p.w + 3u) / 4u;
    var r: Run;
    r.ok = i < p.n * p.c * p.h * w4;
    let row = i / w4;
    r.x0 = (i - row * w4) * 4u;
    r.len = min(4u, p.w - min(r.x0, p.w));
    r.yy = row % p.h;
    let t = row / p.h;
    r.c = t % p.c;
    r.n = t / p.c;
    return r;
}

fn y_row(r: Run) -> u32 {
    return ((r.n * p.y_ctot + p.y_coff + r.c) * p.h + r.yy) * p.w;
}

fn a_row(r: Run) -> u32 {
    return ((r.n * p.a_ctot + p.a_coff + r.c) * p.h + r.yy) * p.w;
}

// Row of a tensor of size bh x bw read with a nearest upsample by f (channel view ctot, coff).
fn up_row(r: Run, ctot: u32, coff: u32) -> u32 {
    return ((r.n * ctot + coff + r.c) * p.bh + r.yy / p.f) * p.bw;
}

// y = a[y/f, x/f]  (a has size bh x bw)
@compute @workgroup_size(WG, 1, 1)
fn upsample(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let r = run(wg, lid);
    if (!r.ok) { return; }
    let src = up_row(r, p.a_ctot, p.a_coff);
    let dst = y_row(r);
    for (var k = 0u; k < r.len; k++) {
        let x = r.x0 + k;
        y[dst + x] = a[src + x / p.f];
    }
}

// y = act(a + b[y/f, x/f])  (b has size bh x bw)
@compute @workgroup_size(WG, 1, 1)
fn add_act(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let r = run(wg, lid);
    if (!r.ok) { return; }
    let ia = a_row(r);
    let ib = up_row(r, p.b_ctot, p.b_coff);
    let dst = y_row(r);
    for (var k = 0u; k < r.len; k++) {
        let x = r.x0 + k;
        y[dst + x] = act1(a[ia + x] + b[ib + x / p.f], p.act);
    }
}

// y = act(a)
@compute @workgroup_size(WG, 1, 1)
fn unary(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let r = run(wg, lid);
    if (!r.ok) { return; }
    let ia = a_row(r);
    let dst = y_row(r);
    for (var k = 0u; k < r.len; k++) {
        let x = r.x0 + k;
        y[dst + x] = act1(a[ia + x], p.act);
    }
}
