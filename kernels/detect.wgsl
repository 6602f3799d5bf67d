// YOLOv5 Detect decode for one level: the head conv's output [N, na*no, ny, nx] becomes rows
// of pred [N, A, no] at this level's offset. Every value goes through a sigmoid; then
// xy = (2s - 0.5 + grid) * stride and wh = (2s)^2 * anchor (anchor in input pixels),
// exactly as the eval branch of ultralytics' Detect.forward.

struct P {
    n: u32, na: u32, no: u32, ny: u32,
    nx: u32, a_total: u32, a_base: u32, stride: f32,
    x_ctot: u32, x_coff: u32, tiles_x: u32, _p0: u32,
    anchors: array<vec4<f32>, 2>, // (w0, h0, w1, h1), (w2, h2, -, -) in pixels
}

// Invocations per workgroup: set by the host (runtime/src/ops/detect.rs, `WG`), which sizes the
// dispatch grid with the same number.
override WG: u32;

@group(0) @binding(0) var<storage, read_write> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: P;

fn anchor(a: u32) -> vec2<f32> {
    let v = p.anchors[a / 2u];
    if (a % 2u == 0u) { return v.xy; }
    return v.zw;
}

// One invocation per (image, anchor, cell), looping over its `no` outputs: the index
// arithmetic (integer division is a per-lane loop on llvmpipe) is done once per row, not
// once per value; lanes read neighbouring cells, so the loads stay contiguous.
@compute @workgroup_size(WG, 1, 1)
fn detect(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * WG + lid.x;
    let cells = p.ny * p.nx;
    if (i >= p.n * p.na * cells) { return; }
    let cell = i % cells;
    let t = i / cells;
    let a = t % p.na;
    let n = t / p.na;
    let gx = f32(cell % p.nx);
    let gy = f32(cell / p.nx);
    let anc = anchor(a);
    var src = (n * p.x_ctot + p.x_coff + a * p.no) * cells + cell;
    var dst = (n * p.a_total + p.a_base + a * cells + cell) * p.no;
    for (var j = 0u; j < p.no; j++) {
        let s = 1.0 / (1.0 + exp(-x[src]));
        var o = s;
        if (j == 0u) { o = (s * 2.0 - 0.5 + gx) * p.stride; }
        else if (j == 1u) { o = (s * 2.0 - 0.5 + gy) * p.stride; }
        else if (j == 2u) { o = 4.0 * s * s * anc.x; }
        else if (j == 3u) { o = 4.0 * s * s * anc.y; }
        y[dst] = o;
        src += cells;
        dst += 1u;
    }
}
