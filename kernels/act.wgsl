// Activation codes shared by every kernel that fuses one:
// 0 identity, 1 ReLU, 2 SiLU, 3 sigmoid.
fn act(v: vec4<f32>, a: u32) -> vec4<f32> {
    switch a {
        case 1u: { return max(v, vec4<f32>(0.0)); }
        case 2u: { return v / (vec4<f32>(1.0) + exp(-v)); }
        case 3u: { return vec4<f32>(1.0) / (vec4<f32>(1.0) + exp(-v)); }
        default: { return v; }
    }
}

fn act1(v: f32, a: u32) -> f32 {
    return act(vec4<f32>(v), a).x;
}
