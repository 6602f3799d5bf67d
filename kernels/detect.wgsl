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

@group(0) @binding(0) var<storage, read_write> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: P;

fn anchor(a: u32) -> vec2<f32> {
    let v = p.anchors[a / 2u];
    if (a % 2u == 0u) { return v.xy; }
    return v.zw;
}

@compute @workgroup_size(256, 1, 1)
fn detect(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = (wg.x + wg.z * p.tiles_x) * 256u + lid.x;
    let cells = p.ny * p.nx;
    if (i >= p.n * p.na * p.no * cells) { return; }
    let cell = i % cells;
    let t = i / cells;
    let j = t % p.no;
    let t2 = t / p.no;
    let a = t2 % p.na;
    let n = t2 / p.na;
    let gx = f32(cell % p.nx);
    let gy = f32(cell / p.nx);
    let v = x[(n * p.x_ctot + p.x_coff + a * p.no + j) * cells + cell];
    let s = 1.0 / (1.0 + exp(-v));
    var o = s;
    if (j == 0u) { o = (s * 2.0 - 0.5 + gx) * p.stride; }
    else if (j == 1u) { o = (s * 2.0 - 0.5 + gy) * p.stride; }
    else if (j == 2u) { o = 4.0 * s * s * anchor(a).x; }
    else if (j == 3u) { o = 4.0 * s * s * anchor(a).y; }
    y[(n * p.a_total + p.a_base + a * cells + cell) * p.no + j] = o;
}
