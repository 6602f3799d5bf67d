// Convolution weights stored as f16, arithmetic in f32: half the weight memory and
// bandwidth, on every adapter (unpack2x16float is core WGSL; no shader-f16 feature). Each
// vec4 of weights is two u32 words, low half first: the same bytes as a vec4<f16>.
@group(0) @binding(1) var<storage, read> wt: array<vec2<u32>>;

alias acc4 = vec4<f32>;

fn wload(i: u32) -> acc4 {
    let u = wt[i];
    return acc4(unpack2x16float(u.x), unpack2x16float(u.y));
}

fn splat(v: f32) -> acc4 { return acc4(v); }
