//! Winograd F(2x2,3x3) against the f64 direct-convolution reference over odd shapes, with
//! both GEMM paths (portable and subgroup), every activation, both residual modes and
//! channel views. The device runs with `Winograd::Always`, so every legal layer takes the
//! Winograd path; each test also checks that it did (three dispatches, not one).
mod common;

use common::{max_abs, rel_l2, Rng};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{
    Act, Conv2d, ConvPolicy, ConvVariant, Executable, Gpu, GpuOptions, Graph, HostTensor, Residual, Shape, Winograd,
};
use std::sync::{Arc, OnceLock};

/// Relative L2 error bound, as in tests/kernels.rs. Winograd's transforms add a few f32
/// roundings per output (measured 5e-8 to 3e-7 on lavapipe).
const TOL: f64 = 1e-5;
/// Bound on the largest single error, relative to the largest |reference| value.
const TOL_MAX: f64 = 1e-5;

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

fn rand_tensor(rng: &mut Rng, s: Shape) -> Tensor {
    Tensor::new(s, (0..s.numel()).map(|_| rng.sym() as f64).collect())
}

fn rand_conv(rng: &mut Rng, cin: usize, cout: usize, k: usize, stride: usize, pad: (usize, usize), act: Act) -> Conv2d {
    let fan = (cin * k * k) as f32;
    let w = HostTensor::new(vec![cout, cin, k, k], rng.vec(cout * cin * k * k, 1.0 / fan.sqrt()));
    let mut c = Conv2d::new(w, Some(rng.vec(cout, 0.5)), stride, 0, act).unwrap();
    c.pad = pad;
    c
}

fn check(got: &[f32], want: &Tensor, what: &str) {
    let e = rel_l2(got, &want.data);
    let scale = want.data.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-30);
    let m = max_abs(got, &want.data) / scale;
    assert!(e <= TOL && m <= TOL_MAX, "{what}: rel L2 err {e}, max err / max |ref| {m}");
}

const ACTS: [Act; 4] = [Act::Identity, Act::Relu, Act::Silu, Act::Sigmoid];

#[test]
fn winograd_matches_reference_over_odd_shapes() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(11);
    // (n, cin, h, w, cout, pad): odd sizes, tiles that straddle 32- and 512-tile blocks,
    // channel counts that are not multiples of 4, 1x1 outputs.
    #[allow(clippy::type_complexity)] // a table of cases reads best inline
    let cases: &[(usize, usize, usize, usize, usize, (usize, usize))] = &[
        (1, 1, 7, 9, 1, (1, 1)),
        (2, 3, 13, 11, 5, (0, 0)),
        (2, 67, 9, 7, 70, (2, 2)),
        (1, 17, 5, 6, 33, (1, 1)),
        (2, 8, 3, 3, 6, (0, 0)),
        (1, 35, 15, 13, 9, (2, 2)),
        (2, 64, 10, 12, 64, (1, 1)),
        (1, 4, 1, 1, 3, (1, 1)),
        (1, 2, 2, 5, 7, (2, 0)),
        (2, 5, 33, 31, 11, (1, 1)),
        (1, 30, 4, 9, 2, (0, 2)),
        (2, 1, 6, 6, 67, (1, 1)),
    ];
    for variant in variants(&gpu) {
        for (i, &(n, cin, h, w, cout, pad)) in cases.iter().enumerate() {
            let act = ACTS[i % 4];
            let conv = rand_conv(&mut rng, cin, cout, 3, 1, pad, act);
            let x = rand_tensor(&mut rng, Shape::new(n, cin, h, w));
            let mut g = Graph::new(variant);
            let xi = g.input("x", x.shape);
            let y = g.conv("conv", xi, &conv, None, None).unwrap();
            g.output("y", y);
            let exe = Executable::compile(&gpu, g).unwrap();
            assert_eq!(exe.num_ops(), 3, "{variant:?} case {i}: Winograd not used");
            let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
            check(&got, &cpu::conv2d(&x, &conv, None), &format!("{variant:?} case {i} {:?} {act:?}", cases[i]));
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
    for variant in variants(&gpu) {
        for (k, mode) in [Residual::BeforeAct, Residual::AfterAct].into_iter().enumerate() {
            for (a, &act) in ACTS.iter().enumerate() {
                let conv = rand_conv(&mut rng, cin, cout, 3, 1, (1, 1), act);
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
    let x = rand_tensor(&mut rng, Shape::new(1, 4, 12, 10));
    let mut dil = rand_conv(&mut rng, 4, 5, 3, 1, (2, 2), Act::Relu);
    dil.dilation = (2, 2);
    let convs = [
        rand_conv(&mut rng, 4, 5, 3, 2, (1, 1), Act::Silu),
        rand_conv(&mut rng, 4, 5, 5, 1, (2, 2), Act::Silu),
        rand_conv(&mut rng, 4, 5, 1, 1, (0, 0), Act::Silu),
        rand_conv(&mut rng, 4, 5, 3, 1, (3, 3), Act::Silu),
        dil,
    ];
    for (i, conv) in convs.iter().enumerate() {
        let mut g = Graph::new(ConvVariant::Direct);
        let xi = g.input("x", x.shape);
        let y = g.conv("conv", xi, conv, None, None).unwrap();
        g.output("y", y);
        let exe = Executable::compile(&gpu, g).unwrap();
        assert_eq!(exe.num_ops(), 1, "layer {i} must not use Winograd");
        let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
        check(&got, &cpu::conv2d(&x, conv, None), &format!("fallback layer {i}"));
    }
}

/// Two Winograd layers in a row: the intermediates of the first are dead when the second
/// runs, so the planner may hand their memory on; the result must not change.
#[test]
fn winograd_layers_in_sequence_share_planned_memory() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(14);
    for variant in variants(&gpu) {
        let c1 = rand_conv(&mut rng, 6, 9, 3, 1, (1, 1), Act::Silu);
        let c2 = rand_conv(&mut rng, 9, 6, 3, 1, (1, 1), Act::Relu);
        let c3 = rand_conv(&mut rng, 6, 5, 3, 1, (0, 0), Act::Identity);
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
