// Convolution weights stored as f32 (the default). Kernels read weights only through
// wload() and build accumulators with acc4()/splat(), so a storage precision is one small
// file put first in the module (first, so that an `enable` directive can lead it).
@group(0) @binding(1) var<storage, read> wt: array<vec4<f32>>;

alias acc4 = vec4<f32>;

fn wload(i: u32) -> acc4 { return wt[i]; }

fn splat(v: f32) -> acc4 { return acc4(v); }
