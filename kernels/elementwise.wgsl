// Elementwise kernels on NCHW channel views (ctot, coff): nearest upsample (also a plain
// copy into a channel offset when f = 1), add with fused activation and an optional nearest
// upsample of the second operand (HRNet's fuse layers), and a standalone activation.
// One invocation per output element; the 1-D grid is folded into x and z (tiles_x) to stay
// under max_compute_workgroups_per_dimension.

struct P {
    n: u32, c: u32, h: u32, w: u32,
    a_ctot: u32, a_coff: u32, b_ctot: u32, b_coff: u32,
    y_ctot: u32, y_coff: u32, f: u32, act: u32,
    bh: u32, bw: u32, tiles_x: u32, _p0: u32,
}

@group(0) @binding(0) var<storage, read_write> a: array<f32>;
@group(0) @binding(1) var<storage, read_write> b: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<uniform> p: P;

struct Ix { ok: bool, n: u32, c: u32, yy: u32, xx: u32 }

fn index(wg: vec3<u32>, lid: vec3<u32>) -> Ix {
    let i = (wg.x + wg.z * p.tiles_x) * 256u + lid.x;
    var r: Ix;
    r.ok = i < p.n * p.c * p.h * p.w;
    r.xx = i % p.w;
    let t = i / p.w;
    r.yy = t % p.h;
    let t2 = t / p.h;
    r.c = t2 % p.c;
    r.n = t2 / p.c;
    return r;
}

fn y_at(r: Ix) -> u32 {
    return ((r.n * p.y_ctot + p.y_coff + r.c) * p.h + r.yy) * p.w + r.xx;
}

// y = a[y/f, x/f]  (a has size bh x bw)
@compute @workgroup_size(256, 1, 1)
fn upsample(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let r = index(wg, lid);
    if (!r.ok) { return; }
    let src = ((r.n * p.a_ctot + p.a_coff + r.c) * p.bh + r.yy / p.f) * p.bw + r.xx / p.f;
    y[y_at(r)] = a[src];
}

// y = act(a + b[y/f, x/f])  (b has size bh x bw)
@compute @workgroup_size(256, 1, 1)
fn add_act(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let r = index(wg, lid);
    if (!r.ok) { return; }
    let ia = ((r.n * p.a_ctot + p.a_coff + r.c) * p.h + r.yy) * p.w + r.xx;
    let ib = ((r.n * p.b_ctot + p.b_coff + r.c) * p.bh + r.yy / p.f) * p.bw + r.xx / p.f;
    y[y_at(r)] = act1(a[ia] + b[ib], p.act);
}

// y = act(a)
@compute @workgroup_size(256, 1, 1)
fn unary(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let r = index(wg, lid);
    if (!r.ok) { return; }
    let ia = ((r.n * p.a_ctot + p.a_coff + r.c) * p.h + r.yy) * p.w + r.xx;
    y[y_at(r)] = act1(a[ia], p.act);
}
