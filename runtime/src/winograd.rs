//! Winograd F(2x2, 3x3) for 3x3 stride-1 convolutions: three dispatches (input transform,
//! batched GEMM over the 16 transform elements, output transform with the usual fused
//! epilogue) instead of one direct convolution. The GEMM does 16 multiplies per 2x2
//! outputs where the direct kernel does 36, at the price of two intermediate tensors,
//! which are ordinary graph tensors so the liveness planner reuses their memory.
//!
//! [`applies`] decides per layer, from the shape alone; `HPPS_WINOGRAD=0` turns it off,
//! `HPPS_WINOGRAD=1` turns it on wherever it is legal (for A/B measurements).
use crate::error::Result;
use crate::graph::{Bind, ConvVariant, Dispatch, Graph, Shape, TensorId, MAX_GROUPS};
use crate::kernels::{Kernel, WeightFormat};
use crate::layers::{Conv2d, Residual};

/// Intermediates larger than this would exceed the storage-binding size WebGPU guarantees
/// by default; such layers stay on the direct kernel.
const MAX_INTERMEDIATE_BYTES: usize = 128 << 20;

/// Tiling of one layer: output tiles of 2x2, counted over batch x rows x columns, padded to
/// a multiple of 32 so every GEMM load is a whole in-bounds vec4 (the kernels derive the
/// same numbers from the params).
struct Tiles {
    count: usize,
    pad: usize,
}

fn tiles(n: usize, oh: usize, ow: usize) -> Tiles {
    let count = n * oh.div_ceil(2) * ow.div_ceil(2);
    Tiles { count, pad: count.div_ceil(32) * 32 }
}

/// Whether Winograd can compute this convolution exactly like the direct kernels.
pub(crate) fn legal(conv: &Conv2d, xs: Shape) -> bool {
    if conv.kernel() != (3, 3) || conv.stride != (1, 1) || conv.dilation != (1, 1) {
        return false;
    }
    if conv.pad.0 > 2 || conv.pad.1 > 2 {
        return false;
    }
    let (oh, ow) = conv.out_size(xs.h, xs.w);
    let t = tiles(xs.n, oh, ow);
    let v_bytes = 16 * xs.c * t.pad * 4;
    let m_bytes = 16 * conv.cout().div_ceil(4) * 4 * t.pad * 4;
    oh > 0 && ow > 0 && v_bytes <= MAX_INTERMEDIATE_BYTES && m_bytes <= MAX_INTERMEDIATE_BYTES
}

/// Whether `Graph::conv` should use Winograd for this layer.
pub(crate) fn applies(conv: &Conv2d, xs: Shape, variant: ConvVariant) -> bool {
    match std::env::var("HPPS_WINOGRAD").as_deref() {
        Ok("0") => false,
        Ok("1") => legal(conv, xs),
        _ => legal(conv, xs) && rule(conv, xs, variant),
    }
}

/// The default selection, from `cargo bench --bench conv` on lavapipe (benches/winograd.md).
/// Subgroup GEMM: faster from 64 input and output channels over at least 400 tiles (e.g.
/// 40x40 at batch 1), 1.3-1.9x there; with 32 channels its 32-step reduction is too short to
/// pay for the two transforms (up to 1.7x slower), and under 400 tiles it only ties.
/// Portable GEMM: 2.4-5.5x faster than the portable direct kernel on every measured shape
/// (16-256 channels, 8x6 to 160x160), so it is used from 16 channels. With the tiled
/// kernel (GPUs) it stays off until measured there (`HPPS_WINOGRAD=1` forces it).
fn rule(conv: &Conv2d, xs: Shape, variant: ConvVariant) -> bool {
    let (oh, ow) = conv.out_size(xs.h, xs.w);
    let (cin, cout) = (conv.cin(), conv.cout());
    match variant {
        ConvVariant::Subgroup => cin >= 64 && cout >= 64 && tiles(xs.n, oh, ow).count >= 400,
        ConvVariant::Direct => cin >= 16 && cout >= 16,
        // Not measured against the tiled kernel on any GPU yet: off unless forced.
        ConvVariant::Tiled => false,
    }
}

/// U = G g G^T for every (output, input) channel pair, computed in f64, packed
/// [16 elements][ceil(cout/4)][cin] x vec4 of 4 output channels (zero for missing ones).
pub(crate) fn transform_weights(conv: &Conv2d) -> Vec<f32> {
    const G: [[f64; 3]; 4] = [[1.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.0, 0.0, 1.0]];
    let (cout, cin) = (conv.cout(), conv.cin());
    let cout4 = cout.div_ceil(4);
    let mut out = vec![0.0f32; 16 * cout4 * cin * 4];
    for o in 0..cout {
        for c in 0..cin {
            let g = &conv.weight.data[(o * cin + c) * 9..(o * cin + c + 1) * 9];
            // t = G g (4x3), then U = t G^T (4x4).
            let mut t = [[0.0f64; 3]; 4];
            for (i, row) in t.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = (0..3).map(|k| G[i][k] * g[k * 3 + j] as f64).sum();
                }
            }
            for (i, ti) in t.iter().enumerate() {
                for (j, gj) in G.iter().enumerate() {
                    let u: f64 = (0..3).map(|k| ti[k] * gj[k]).sum();
                    let e = i * 4 + j;
                    out[((e * cout4 + o / 4) * cin + c) * 4 + o % 4] = u as f32;
                }
            }
        }
    }
    out
}

fn fold(groups: usize) -> (u32, u32, u32) {
    let g = groups.max(1) as u64;
    let x = g.min(MAX_GROUPS as u64);
    (x as u32, g.div_ceil(x) as u32, x as u32)
}

impl Graph {
    fn view_of(&self, t: TensorId) -> (u32, u32) {
        let info = &self.tensors[t.0];
        (self.roots[info.root].ctot as u32, info.coff as u32)
    }

    /// The Winograd form of [`Graph::conv`]; `conv` has already checked the shapes and
    /// chosen the output `y`.
    pub(crate) fn conv_winograd(
        &mut self,
        label: &str,
        x: TensorId,
        conv: &Conv2d,
        residual: Option<(TensorId, Residual)>,
        y: TensorId,
    ) -> Result<TensorId> {
        let xs = self.shape(x);
        let (oh, ow) = conv.out_size(xs.h, xs.w);
        let (cin, cout) = (conv.cin(), conv.cout());
        let cout4 = cout.div_ceil(4);
        let t = tiles(xs.n, oh, ow);
        let (res_t, res_mode) = match residual {
            Some((r, m)) => (Some(r), m as u32),
            None => (None, 0),
        };
        let (in_ctot, in_coff) = self.view_of(x);
        let (out_ctot, out_coff) = self.view_of(y);
        let (res_ctot, res_coff) = res_t.map(|r| self.view_of(r)).unwrap_or((0, 0));
        // conv2d.wgsl's P; k is the GEMM's reduction length, tiles_x is set per dispatch.
        #[rustfmt::skip]
        let params = |tiles_x: u32| {
            vec![
                xs.n as u32, cin as u32, xs.h as u32, xs.w as u32,
                cout as u32, oh as u32, ow as u32, cin as u32,
                3, 3, 1, 1,
                conv.pad.0 as u32, conv.pad.1 as u32, 1, 1,
                in_ctot, in_coff, out_ctot, out_coff,
                res_ctot, res_coff, conv.act as u32, res_mode,
                tiles_x, 0, 0, 0,
            ]
        };
        let v = self.tensor(Shape::new(1, 16 * cin, t.pad, 1));
        let m = self.tensor(Shape::new(1, 16 * cout4 * 4, t.pad, 1));
        self.consts.push(transform_weights(conv));
        let wi = self.consts.len() - 1;
        self.consts.push(conv.packed_bias());
        let bi = self.consts.len() - 1;

        let (gx, gz, tx) = fold((t.pad / 4 * cin).div_ceil(64));
        self.ops.push(Dispatch {
            kernel: Kernel::Winograd(WeightFormat::F32),
            entry: "wino_input",
            label: format!("{label}/wino_in"),
            params: params(tx),
            binds: vec![(0, Bind::Tensor(x)), (5, Bind::Params), (6, Bind::Tensor(v))],
            reads: vec![x],
            writes: vec![v],
            groups: [gx, 1, gz],
            flops: 0.0,
        });

        let (kernel, entry, blocks, gy) = match self.conv_variant {
            ConvVariant::Subgroup => {
                (Kernel::WinogradSubgroup(WeightFormat::F32), "wino_gemm_sg", t.pad / 32, cout4.div_ceil(8))
            }
            ConvVariant::Direct | ConvVariant::Tiled => {
                (Kernel::Winograd(WeightFormat::F32), "wino_gemm", t.pad.div_ceil(512), cout4)
            }
        };
        let (gx, gz, tx) = fold(16 * blocks);
        self.ops.push(Dispatch {
            kernel,
            entry,
            label: format!("{label}/wino_gemm"),
            params: params(tx),
            binds: vec![(1, Bind::Const(wi)), (5, Bind::Params), (6, Bind::Tensor(v)), (7, Bind::Tensor(m))],
            reads: vec![v],
            writes: vec![m],
            groups: [gx, gy as u32, gz],
            // The direct convolution's count, so GFLOP/s compare across variants.
            flops: conv.flops(xs.n, oh, ow),
        });

        let (gx, gz, tx) = fold(t.count.div_ceil(64));
        let mut reads = vec![m];
        reads.extend(res_t);
        self.ops.push(Dispatch {
            kernel: Kernel::Winograd(WeightFormat::F32),
            entry: "wino_output",
            label: format!("{label}/wino_out"),
            params: params(tx),
            binds: vec![
                (2, Bind::Const(bi)),
                (3, Bind::Tensor(y)),
                (4, res_t.map(Bind::Tensor).unwrap_or(Bind::Dummy)),
                (5, Bind::Params),
                (7, Bind::Tensor(m)),
            ],
            reads,
            writes: vec![y],
            groups: [gx, cout4 as u32, gz],
            flops: 0.0,
        });
        Ok(y)
    }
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

    #[test]
    fn only_3x3_stride1_dilation1_pad_le_2_is_legal() {
        let w = |k: usize| HostTensor::new(vec![4, 4, k, k], vec![0.0; 16 * k * k]);
        let xs = Shape::new(1, 4, 16, 16);
        let mut c = Conv2d::new(w(3), None, 1, 1, Act::Identity).unwrap();
        assert!(legal(&c, xs));
        c.pad = (2, 0);
        assert!(legal(&c, xs));
        c.pad = (3, 1);
        assert!(!legal(&c, xs));
        assert!(!legal(&Conv2d::new(w(3), None, 2, 1, Act::Identity).unwrap(), xs));
        assert!(!legal(&Conv2d::new(w(5), None, 1, 2, Act::Identity).unwrap(), xs));
        let mut d = Conv2d::new(w(3), None, 1, 1, Act::Identity).unwrap();
        d.dilation = (2, 2);
        assert!(!legal(&d, xs));
        // Intermediates over the guaranteed binding size stay direct.
        assert!(!legal(&Conv2d::new(w(3), None, 1, 1, Act::Identity).unwrap(), Shape::new(64, 4, 512, 512)));
    }
}
