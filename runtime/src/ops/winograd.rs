//! kernels/winograd.wgsl and kernels/winograd_subgroup.wgsl: Winograd F(2x2, 3x3) for 3x3
//! stride-1 convolutions in three dispatches (input transform, batched GEMM over the 16
//! transform elements, output transform with the usual fused epilogue) instead of one. The
//! GEMM does 16 multiplies per 2x2 outputs where the direct kernel does 36, at the price of
//! two intermediate tensors, which are ordinary graph tensors so the liveness planner reuses
//! their memory. It shares conv2d.wgsl's parameters and bindings, and its CPU reference is
//! the direct convolution's, [`conv2d::conv2d`].
use crate::conv_algo::ConvAlgo;
use crate::graph::Graph;
use crate::ir::{fold, Bind, Dispatch, Params, Shape};
#[cfg(test)]
use crate::layers::Conv2d;
use crate::ops::conv2d::{self, slot, ConvOp, ConvParams};
use crate::ops::{act, Kernel, ShaderModule};

const SRC: &str = include_str!("../../../kernels/winograd.wgsl");

/// Transforms and the portable GEMM; f32 or f16 weights, f32 arithmetic.
pub(crate) const PORTABLE: ShaderModule = ShaderModule {
    name: "winograd",
    parts: &[act::SRC, conv2d::SRC, SRC],
    entries: &["wino_input", "wino_gemm", "wino_output"],
    needs_subgroups: false,
    conv_weights: true,
    f16_arith: false,
    overrides: &[("WG", WG as u32)],
    shape: &[("TILE_PAD", TILE_PAD as u32), ("GEMM_TILES_PER_INV", PORTABLE_GEMM_TILES_PER_INV as u32)],
};

/// The subgroup-broadcast GEMM (the transforms come from [`PORTABLE`]).
pub(crate) const SUBGROUP: ShaderModule = ShaderModule {
    name: "winograd_subgroup",
    parts: &[act::SRC, conv2d::SRC, SRC, include_str!("../../../kernels/winograd_subgroup.wgsl")],
    entries: &["wino_gemm_sg"],
    needs_subgroups: true,
    conv_weights: true,
    f16_arith: false,
    overrides: &[("WG", WG as u32)],
    shape: &[("TILE_PAD", TILE_PAD as u32), ("WSG_OC4", SUBGROUP_OC4 as u32)],
};

/// Tiles are padded to a multiple of this so every GEMM load is a whole in-bounds vec4 (the
/// kernels derive the same numbers from the params).
const TILE_PAD: usize = 32;
/// Invocations per workgroup of the transforms and the portable GEMM.
const WG: usize = 64;
/// Tiles per invocation and per workgroup of the portable GEMM.
const PORTABLE_GEMM_TILES_PER_INV: usize = 8;
const PORTABLE_GEMM_TILES: usize = WG * PORTABLE_GEMM_TILES_PER_INV;
/// Output-channel vec4s per workgroup of the subgroup GEMM (one per lane; its 32 tiles are
/// one `TILE_PAD` block).
const SUBGROUP_OC4: usize = 8;

pub(crate) fn padded_tiles(count: usize) -> usize {
    count.div_ceil(TILE_PAD) * TILE_PAD
}

/// U = G g G^T for every (output, input) channel pair, computed in f64, packed
/// [16 elements][ceil(cout/4)][cin] x vec4 of 4 output channels (zero for missing ones).
#[cfg(test)]
fn transform_weights(conv: &Conv2d) -> Vec<f32> {
    transform_packed(&conv.packed_weights(), conv.cin(), conv.cout())
}

/// As [`transform_weights`], from weights packed for the direct kernels
/// ([ceil(cout/4)][cin x 9] x 4 output channels).
fn transform_packed(packed: &[f32], cin: usize, cout: usize) -> Vec<f32> {
    const G: [[f64; 3]; 4] = [[1.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.0, 0.0, 1.0]];
    let cout4 = cout.div_ceil(4);
    let k = cin * 9;
    let mut out = vec![0.0f32; 16 * cout4 * cin * 4];
    for o in 0..cout {
        for c in 0..cin {
            let g = |t: usize| packed[((o / 4) * k + c * 9 + t) * 4 + o % 4] as f64;
            // t = G g (4x3), then U = t G^T (4x4).
            let mut t = [[0.0f64; 3]; 4];
            for (i, row) in t.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = (0..3).map(|kk| G[i][kk] * g(kk * 3 + j)).sum();
                }
            }
            for (i, ti) in t.iter().enumerate() {
                for (j, gj) in G.iter().enumerate() {
                    let u: f64 = (0..3).map(|kk| ti[kk] * gj[kk]).sum();
                    let e = i * 4 + j;
                    out[((e * cout4 + o / 4) * cin + c) * 4 + o % 4] = u as f32;
                }
            }
        }
    }
    out
}

/// The three dispatches of `op` (checked legal by the caller), with their intermediates
/// added to `g`.
pub(crate) fn lower(g: &mut Graph, op: &ConvOp, algo: ConvAlgo) -> Vec<Dispatch> {
    let (cin, cout) = (op.key.cin as usize, op.key.cout as usize);
    let cout4 = cout.div_ceil(4);
    let count = op.key.winograd_tiles();
    let pad = padded_tiles(count);
    // The GEMM's reduction is over input channels only.
    let params = |tiles_x: u32| ConvParams { k: cin as u32, tiles_x, ..op.params }.words();
    let v = g.tensor(Shape::new(1, 16 * cin, pad, 1));
    let m = g.tensor(Shape::new(1, 16 * cout4 * 4, pad, 1));
    let wi = g.add_const(transform_packed(&g.consts[op.weights], cin, cout));
    let portable = Kernel::of(&PORTABLE);
    let label = &op.label;

    let (gx, gz, tx) = fold((pad / 4 * cin).div_ceil(WG));
    let input = Dispatch {
        kernel: portable,
        entry: "wino_input",
        label: format!("{label}/wino_in"),
        params: params(tx),
        binds: vec![(slot::X, Bind::Tensor(op.x)), (slot::PARAMS, Bind::Params), (slot::XV, Bind::Tensor(v))],
        reads: vec![op.x],
        writes: vec![v],
        groups: [gx, 1, gz],
        flops: 0.0,
    };

    let (kernel, entry, blocks, gy) = if algo == ConvAlgo::WinogradSubgroup {
        // One 8-lane workgroup per 32 tiles x 32 output channels.
        (Kernel::of(&SUBGROUP), "wino_gemm_sg", pad / TILE_PAD, cout4.div_ceil(SUBGROUP_OC4))
    } else {
        (portable, "wino_gemm", pad.div_ceil(PORTABLE_GEMM_TILES), cout4)
    };
    let (gx, gz, tx) = fold(16 * blocks);
    let gemm = Dispatch {
        kernel,
        entry,
        label: format!("{label}/wino_gemm"),
        params: params(tx),
        binds: vec![
            (slot::WEIGHTS, Bind::Const(wi)),
            (slot::PARAMS, Bind::Params),
            (slot::XV, Bind::Tensor(v)),
            (slot::M, Bind::Tensor(m)),
        ],
        reads: vec![v],
        writes: vec![m],
        groups: [gx, gy as u32, gz],
        // The direct convolution's count, so GFLOP/s compare across algorithms.
        flops: op.flops,
    };

    let (gx, gz, tx) = fold(count.div_ceil(WG));
    let mut reads = vec![m];
    reads.extend(op.res);
    let output = Dispatch {
        kernel: portable,
        entry: "wino_output",
        label: format!("{label}/wino_out"),
        params: params(tx),
        binds: vec![
            (slot::BIAS, Bind::Const(op.bias)),
            (slot::Y, Bind::Tensor(op.y)),
            (slot::RES, op.res.map(Bind::Tensor).unwrap_or(Bind::Dummy)),
            (slot::PARAMS, Bind::Params),
            (slot::M, Bind::Tensor(m)),
        ],
        reads,
        writes: vec![op.y],
        groups: [gx, cout4 as u32, gz],
        flops: 0.0,
    };
    vec![input, gemm, output]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::Act;
    use crate::weights::HostTensor;

    /// The packed U, combined with B^T d B and A^T . A in f64, equals the direct 3x3
    /// correlation on a 4x4 patch: checks the transform matrices and the packing together.
    #[test]
    fn transformed_weights_reproduce_direct_correlation() {
        let (cout, cin) = (6, 3);
        let wdata: Vec<f32> = (0..cout * cin * 9).map(|i| ((i * 37 % 23) as f32 - 11.0) / 7.0).collect();
        let conv = Conv2d::new(HostTensor::new(vec![cout, cin, 3, 3], wdata), None, 1, 1, Act::Identity).unwrap();
        let u = transform_weights(&conv);
        let d: Vec<f64> = (0..cin * 16).map(|i| ((i * 53 % 29) as f64 - 14.0) / 9.0).collect();
        const BT: [[f64; 4]; 4] =
            [[1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, -1.0, 1.0, 0.0], [0.0, 1.0, 0.0, -1.0]];
        const AT: [[f64; 4]; 2] = [[1.0, 1.0, 1.0, 0.0], [0.0, 1.0, -1.0, -1.0]];
        let cout4 = cout.div_ceil(4);
        for o in 0..cout {
            let mut m = [[0.0f64; 4]; 4];
            for c in 0..cin {
                let dc = &d[c * 16..c * 16 + 16];
                for i in 0..4 {
                    for j in 0..4 {
                        let v: f64 = (0..4)
                            .flat_map(|k| (0..4).map(move |l| (k, l)))
                            .map(|(k, l)| BT[i][k] * dc[k * 4 + l] * BT[j][l])
                            .sum();
                        let e = i * 4 + j;
                        m[i][j] += v * u[((e * cout4 + o / 4) * cin + c) * 4 + o % 4] as f64;
                    }
                }
            }
            for (r, at_r) in AT.iter().enumerate() {
                for (s, at_s) in AT.iter().enumerate() {
                    let got: f64 = (0..4)
                        .flat_map(|i| (0..4).map(move |j| (i, j)))
                        .map(|(i, j)| at_r[i] * m[i][j] * at_s[j])
                        .sum();
                    let mut want = 0.0;
                    for c in 0..cin {
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let wv = conv.weight.data[((o * cin + c) * 3 + ky) * 3 + kx] as f64;
                                want += wv * d[c * 16 + (r + ky) * 4 + s + kx];
                            }
                        }
                    }
                    assert!((got - want).abs() < 1e-5 * (1.0 + want.abs()), "oc {o} out ({r},{s}): {got} vs {want}");
                }
            }
        }
    }
}
