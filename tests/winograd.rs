//! Winograd F(2x2,3x3) against the f64 direct-convolution reference over odd shapes, with
//! both GEMM paths (portable and subgroup), every activation, both residual modes and
//! channel views. The device runs with `Winograd::Always`, so every legal layer takes the
//! Winograd path; each test also checks that it did (three dispatches, not one).
mod common;

use common::{max_abs, rand_tensor, rel_l2, run_conv, tol, ConvCase, Rng};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{
    Act, Conv2d, ConvPolicy, ConvVariant, Executable, Gpu, GpuOptions, Graph, Residual, Shape, Winograd,
};
use std::sync::{Arc, OnceLock};

fn gpu() -> Option<Arc<Gpu>> {
    static GPU: OnceLock<Option<Arc<Gpu>>> = OnceLock::new();
    let always = ConvPolicy { winograd: Winograd::Always, ..Default::default() };
    GPU.get_or_init(|| common::gpu_with(GpuOptions { conv: always, ..Default::default() })).clone()
}

fn variants(gpu: &Gpu) -> Vec<ConvVariant> {
    let mut v = vec![ConvVariant::Direct];
    if gpu.subgroup8 {
        v.push(ConvVariant::Subgroup);
    }
    v
}

/// The kernel rungs of the ladder, relative L2 and the largest error over the largest
/// |reference| value: Winograd's transforms add a few f32 roundings per output (measured
/// 5e-8 to 3e-7 on lavapipe).
fn check(got: &[f32], want: &Tensor, what: &str) {
    let e = rel_l2(got, &want.data);
    let scale = want.data.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-30);
    let m = max_abs(got, &want.data) / scale;
    assert!(e <= tol::KERNEL && m <= tol::KERNEL_MAX_REL, "{what}: rel L2 err {e}, max err / max |ref| {m}");
}

const ACTS: [Act; 4] = [Act::Identity, Act::Relu, Act::Silu, Act::Sigmoid];

#[test]
fn winograd_matches_reference_over_odd_shapes() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(11);
    // 3x3 stride 1 throughout: odd sizes, tiles that straddle 32- and 512-tile blocks,
    // channel counts that are not multiples of 4, 1x1 outputs.
    let w3 = |n, cin, h, w, cout| ConvCase::new(n, cin, h, w, cout).k(3);
    let cases = [
        w3(1, 1, 7, 9, 1).pad(1),
        w3(2, 3, 13, 11, 5),
        w3(2, 67, 9, 7, 70).pad(2),
        w3(1, 17, 5, 6, 33).pad(1),
        w3(2, 8, 3, 3, 6),
        w3(1, 35, 15, 13, 9).pad(2),
        w3(2, 64, 10, 12, 64).pad(1),
        w3(1, 4, 1, 1, 3).pad(1),
        w3(1, 2, 2, 5, 7).pad((2, 0)),
        w3(2, 5, 33, 31, 11).pad(1),
        w3(1, 30, 4, 9, 2).pad((0, 2)),
        w3(2, 1, 6, 6, 67).pad(1),
    ];
    for variant in variants(&gpu) {
        for (i, case) in cases.iter().enumerate() {
            let case = case.act(ACTS[i % 4]);
            let conv = case.conv(&mut rng);
            let x = case.input(&mut rng);
            let (got, ops) = run_conv(&gpu, variant, &x, &conv, None);
            assert_eq!(ops, 3, "{variant:?} case {i} {case:?}: Winograd not used");
            check(&got, &cpu::conv2d(&x, &conv, None), &format!("{variant:?} case {i} {case:?}"));
        }
    }
}

/// Input, output and residual as channel views of larger tensors, both residual modes,
/// every activation, batch 2.
#[test]
fn winograd_fuses_residual_and_uses_channel_views() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(12);
    let (n, cin, h, w, cout) = (2, 7, 9, 11, 10);
    let case = ConvCase::new(n, cin, h, w, cout).k(3).pad(1);
    for variant in variants(&gpu) {
        for (k, mode) in [Residual::BeforeAct, Residual::AfterAct].into_iter().enumerate() {
            for (a, &act) in ACTS.iter().enumerate() {
                let conv = case.act(act).conv(&mut rng);
                // The input is channels 3..10 of a 12-channel root, the residual channels
                // 2..12 of a 13-channel root, the output channels 5..15 of a 17-channel root.
                let xall = rand_tensor(&mut rng, Shape::new(n, 12, h, w));
                let rall = rand_tensor(&mut rng, Shape::new(n, 13, h, w));
                let slice = |t: &Tensor, off: usize, c: usize| {
                    let s = t.shape;
                    let plane = s.h * s.w;
                    let mut d = vec![];
                    for b in 0..s.n {
                        d.extend_from_slice(&t.data[(b * s.c + off) * plane..(b * s.c + off + c) * plane]);
                    }
                    Tensor::new(Shape::new(s.n, c, s.h, s.w), d)
                };
                let x = slice(&xall, 3, cin);
                let r = slice(&rall, 2, cout);
                let mut g = Graph::new(variant);
                let xin = g.input("x", xall.shape);
                let rin = g.input("r", rall.shape);
                let (xroot, rroot) = (g.alloc(n, 12, h, w), g.alloc(n, 13, h, w));
                // Copy the inputs into view-able roots.
                let xw = g.view(xroot, 0, 12).unwrap();
                g.copy("cx", xin, xw).unwrap();
                let rw = g.view(rroot, 0, 13).unwrap();
                g.copy("cr", rin, rw).unwrap();
                let xv = g.view(xroot, 3, cin).unwrap();
                let rv = g.view(rroot, 2, cout).unwrap();
                let out = g.alloc(n, 17, h, w);
                let yv = g.view(out, 5, cout).unwrap();
                g.conv("conv", xv, &conv, Some((rv, mode)), Some(yv)).unwrap();
                g.output("y", yv);
                let exe = Executable::compile(&gpu, g).unwrap();
                assert_eq!(exe.num_ops(), 2 + 3, "Winograd not used");
                let got = exe.run(&[("x", &xall.to_f32()), ("r", &rall.to_f32())]).unwrap().remove(0).1.data;
                let want = cpu::conv2d(&x, &conv, Some((&r, mode)));
                check(&got, &want, &format!("{variant:?} {mode:?} {act:?} ({k}, {a})"));
            }
        }
    }
}

/// Layers Winograd F(2,3) cannot compute stay on the direct kernel even when forced.
#[test]
fn illegal_layers_fall_back_to_the_direct_kernel() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(13);
    let base = ConvCase::new(1, 4, 12, 10, 5);
    let x = base.input(&mut rng);
    // Dilated, strided, 5x5, 1x1, padded by 3; the dilated layer's numbers are drawn first.
    let dilated = base.k(3).pad(2).dilation(2).act(Act::Relu);
    let dil = dilated.conv(&mut rng);
    let silu = base.act(Act::Silu);
    let cases = [silu.k(3).stride(2).pad(1), silu.k(5).pad(2), silu, silu.k(3).pad(3)];
    let mut layers: Vec<(ConvCase, Conv2d)> = cases.iter().map(|c| (*c, c.conv(&mut rng))).collect();
    layers.push((dilated, dil));
    for (i, (case, conv)) in layers.iter().enumerate() {
        let (got, ops) = run_conv(&gpu, ConvVariant::Direct, &x, conv, None);
        assert_eq!(ops, 1, "layer {i} {case:?} must not use Winograd");
        check(&got, &cpu::conv2d(&x, conv, None), &format!("fallback layer {i} {case:?}"));
    }
}

/// Two Winograd layers in a row: the intermediates of the first are dead when the second
/// runs, so the planner may hand their memory on; the result must not change.
#[test]
fn winograd_layers_in_sequence_share_planned_memory() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(14);
    for variant in variants(&gpu) {
        let c1 = ConvCase::new(2, 6, 13, 15, 9).k(3).pad(1).act(Act::Silu).conv(&mut rng);
        let c2 = ConvCase::new(2, 9, 13, 15, 6).k(3).pad(1).act(Act::Relu).conv(&mut rng);
        let c3 = ConvCase::new(2, 6, 13, 15, 5).k(3).conv(&mut rng);
        let x = rand_tensor(&mut rng, Shape::new(2, 6, 13, 15));
        let mut g = Graph::new(variant);
        let xi = g.input("x", x.shape);
        let a = g.conv("c1", xi, &c1, None, None).unwrap();
        let b = g.conv("c2", a, &c2, Some((xi, Residual::AfterAct)), None).unwrap();
        let y = g.conv("c3", b, &c3, None, None).unwrap();
        g.output("y", y);
        let exe = Executable::compile(&gpu, g).unwrap();
        assert_eq!(exe.num_ops(), 9);
        let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
        let ra = cpu::conv2d(&x, &c1, None);
        let rb = cpu::conv2d(&ra, &c2, Some((&x, Residual::AfterAct)));
        check(&got, &cpu::conv2d(&rb, &c3, None), &format!("{variant:?} chain"));
    }
}
