// Convolution weights stored as f32 (the default). Kernels read weights only through
// wload(), so a storage precision is one small file swapped in front of conv2d.wgsl.
@group(0) @binding(1) var<storage, read> wt: array<vec4<f32>>;

fn wload(i: u32) -> vec4<f32> { return wt[i]; }
