// Convolution weights stored as f16 and accumulated in f16 (needs the shader-f16
// feature). Inputs are converted as they are loaded; outputs are written back as f32.
enable f16;

@group(0) @binding(1) var<storage, read> wt: array<vec4<f16>>;

alias acc4 = vec4<f16>;

fn wload(i: u32) -> acc4 { return wt[i]; }

fn splat(v: f32) -> acc4 { return acc4(f16(v)); }
