//! Every kernel against its f64 CPU reference (`runtime::reference`) on random inputs over
//! many shapes. Runs on whatever adapter is found; CI runs it on lavapipe.
mod common;

use common::{gpu, max_abs, rel_l2, Rng};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{Act, Conv2d, ConvVariant, Executable, Graph, HostTensor, Residual, Shape};
use std::sync::Arc;

const TOL: f64 = 1e-5;

fn rand_tensor(rng: &mut Rng, s: Shape) -> Tensor {
    Tensor::new(s, (0..s.numel()).map(|_| rng.sym() as f64).collect())
}

fn rand_conv(rng: &mut Rng, cin: usize, cout: usize, k: (usize, usize), stride: usize, pad: usize, act: Act) -> Conv2d {
    let fan = (cin * k.0 * k.1) as f32;
    let w = HostTensor::new(vec![cout, cin, k.0, k.1], rng.vec(cout * cin * k.0 * k.1, 1.0 / fan.sqrt()));
    let mut c = Conv2d::new(w, Some(rng.vec(cout, 0.5)), stride, pad, act).unwrap();
    c.pad = (pad, pad);
    c
}

/// Every conv kernel this adapter can run. The tiled kernel needs only workgroup memory, so
/// lavapipe checks its correctness too, though it is never chosen there.
fn variants(gpu: &hpps_cli::runtime::Gpu) -> Vec<ConvVariant> {
    let mut v = vec![ConvVariant::Direct, ConvVariant::Tiled];
    if gpu.subgroup8 {
        v.push(ConvVariant::Subgroup);
    }
    v
}

fn run_conv(
    gpu: &Arc<hpps_cli::runtime::Gpu>,
    variant: ConvVariant,
    x: &Tensor,
    conv: &Conv2d,
    res: Option<(&Tensor, Residual)>,
) -> Vec<f32> {
    let mut g = Graph::new(variant);
    let xi = g.input("x", x.shape);
    let ri = res.map(|(r, m)| (g.input("r", r.shape), m));
    let y = g.conv("conv", xi, conv, ri, None).unwrap();
    g.output("y", y);
    let exe = Executable::compile(gpu, g).unwrap();
    let xf = x.to_f32();
    let rf = res.map(|(r, _)| r.to_f32());
    let mut inputs: Vec<(&str, &[f32])> = vec![("x", &xf)];
    if let Some(rf) = &rf {
        inputs.push(("r", rf));
    }
    exe.run(&inputs).unwrap().remove(0).1.data
}

#[test]
fn conv2d_matches_reference_over_many_shapes() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(1);
    // (n, cin, h, w, cout, k, stride, pad)
    #[allow(clippy::type_complexity)] // a table of cases reads best inline
    let cases: &[(usize, usize, usize, usize, usize, (usize, usize), usize, usize)] = &[
        (1, 1, 7, 9, 1, (3, 3), 1, 1),
        (2, 3, 13, 11, 5, (3, 3), 2, 1),
        (1, 5, 10, 10, 16, (1, 1), 1, 0),
        (1, 16, 9, 8, 33, (5, 5), 1, 2),
        (2, 33, 6, 7, 3, (1, 1), 1, 0),
        (1, 3, 20, 18, 16, (6, 6), 2, 2),
        (1, 4, 11, 13, 8, (3, 3), 2, 3),
        (3, 2, 5, 5, 7, (5, 5), 2, 0),
        (1, 12, 17, 15, 40, (3, 3), 1, 1),
        (1, 8, 33, 31, 12, (3, 3), 2, 1),
        (2, 6, 4, 4, 65, (1, 1), 1, 0),
    ];
    let acts = [Act::Identity, Act::Relu, Act::Silu, Act::Sigmoid];
    for variant in variants(&gpu) {
        for (i, &(n, cin, h, w, cout, k, s, p)) in cases.iter().enumerate() {
            let act = acts[i % 4];
            let conv = rand_conv(&mut rng, cin, cout, k, s, p, act);
            let x = rand_tensor(&mut rng, Shape::new(n, cin, h, w));
            let want = cpu::conv2d(&x, &conv, None);
            let got = run_conv(&gpu, variant, &x, &conv, None);
            let e = rel_l2(&got, &want.data);
            assert!(e <= TOL, "{variant:?} case {i} {:?}: rel err {e}", (n, cin, h, w, cout, k, s, p));
        }
    }
}

#[test]
fn conv2d_handles_dilation_anisotropic_strides_and_many_tiles() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(8);
    // (n, cin, h, w, cout, k, stride, pad, dilation): reductions that are not a multiple of
    // the tiled kernel's step, several 64-channel and 64-pixel blocks, partial last blocks.
    type Case = (usize, usize, usize, usize, usize, (usize, usize), (usize, usize), (usize, usize), (usize, usize));
    let cases: &[Case] = &[
        (1, 3, 15, 17, 6, (3, 3), (1, 1), (2, 2), (2, 2)),
        (2, 5, 12, 19, 9, (3, 5), (1, 2), (1, 2), (1, 1)),
        (1, 37, 11, 13, 130, (3, 3), (2, 1), (1, 1), (1, 2)),
        (3, 20, 9, 10, 70, (1, 1), (1, 1), (0, 0), (1, 1)),
        (1, 7, 14, 9, 17, (2, 3), (2, 2), (0, 1), (3, 1)),
    ];
    for variant in variants(&gpu) {
        for (i, &(n, cin, h, w, cout, k, s, p, d)) in cases.iter().enumerate() {
            let mut conv = rand_conv(&mut rng, cin, cout, k, 1, 0, [Act::Silu, Act::Relu][i % 2]);
            conv.stride = s;
            conv.pad = p;
            conv.dilation = d;
            let x = rand_tensor(&mut rng, Shape::new(n, cin, h, w));
            let want = cpu::conv2d(&x, &conv, None);
            let got = run_conv(&gpu, variant, &x, &conv, None);
            let e = rel_l2(&got, &want.data);
            assert!(e <= TOL, "{variant:?} case {i}: rel err {e}");
        }
    }
}

#[test]
fn conv2d_fuses_residual_before_and_after_activation() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(2);
    for variant in variants(&gpu) {
        for mode in [Residual::BeforeAct, Residual::AfterAct] {
            let conv = rand_conv(&mut rng, 6, 10, (3, 3), 1, 1, Act::Silu);
            let x = rand_tensor(&mut rng, Shape::new(2, 6, 9, 7));
            let r = rand_tensor(&mut rng, Shape::new(2, 10, 9, 7));
            let want = cpu::conv2d(&x, &conv, Some((&r, mode)));
            let got = run_conv(&gpu, variant, &x, &conv, Some((&r, mode)));
            let e = rel_l2(&got, &want.data);
            assert!(e <= TOL, "{variant:?} {mode:?}: rel err {e}");
        }
    }
}

#[test]
fn folded_batchnorm_equals_conv_then_bn() {
    let mut rng = Rng::new(3);
    let conv = rand_conv(&mut rng, 4, 6, (3, 3), 1, 1, Act::Identity);
    let bn = hpps_cli::runtime::BatchNorm {
        gamma: rng.vec(6, 1.0),
        beta: rng.vec(6, 1.0),
        mean: rng.vec(6, 1.0),
        var: rng.vec(6, 1.0).iter().map(|v| v.abs() + 0.1).collect(),
        eps: 1e-3,
    };
    let x = rand_tensor(&mut rng, Shape::new(1, 4, 6, 6));
    let plain = cpu::conv2d(&x, &conv, None);
    let folded = cpu::conv2d(&x, &conv.clone().fold_bn(&bn).unwrap(), None);
    let hw = 36;
    for (i, (a, b)) in plain.data.iter().zip(&folded.data).enumerate() {
        let c = i / hw;
        let want = (a - bn.mean[c] as f64) / (bn.var[c] as f64 + 1e-3).sqrt() * bn.gamma[c] as f64 + bn.beta[c] as f64;
        assert!((want - b).abs() < 1e-5, "channel {c}: {want} vs {b}");
    }
}

#[test]
fn conv_writes_into_channel_slot_of_a_concat_and_reads_from_one() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(4);
    for variant in variants(&gpu) {
        let c1 = rand_conv(&mut rng, 3, 5, (3, 3), 1, 1, Act::Silu);
        let c2 = rand_conv(&mut rng, 3, 7, (1, 1), 1, 0, Act::Relu);
        let c3 = rand_conv(&mut rng, 5, 4, (3, 3), 1, 1, Act::Identity); // reads slot 0 only
        let x = rand_tensor(&mut rng, Shape::new(2, 3, 8, 6));
        let mut g = Graph::new(variant);
        let xi = g.input("x", x.shape);
        let cat = g.alloc(2, 12, 8, 6);
        let s0 = g.view(cat, 0, 5).unwrap();
        let s1 = g.view(cat, 5, 7).unwrap();
        g.conv("c1", xi, &c1, None, Some(s0)).unwrap();
        g.conv("c2", xi, &c2, None, Some(s1)).unwrap();
        let whole = g.view(cat, 0, 12).unwrap();
        let y3 = g.conv("c3", s0, &c3, None, None).unwrap();
        let c4 = rand_conv(&mut rng, 7, 6, (1, 1), 1, 0, Act::Silu); // 1x1 reading slot 1
        let y4 = g.conv("c4", s1, &c4, None, None).unwrap();
        g.output("cat", whole);
        g.output("y3", y3);
        g.output("y4", y4);
        let exe = Executable::compile(&gpu, g).unwrap();
        let out = exe.run(&[("x", &x.to_f32())]).unwrap();
        let a = cpu::conv2d(&x, &c1, None);
        let b = cpu::conv2d(&x, &c2, None);
        let mut want = vec![];
        for n in 0..2 {
            want.extend_from_slice(&a.data[n * 5 * 48..(n + 1) * 5 * 48]);
            want.extend_from_slice(&b.data[n * 7 * 48..(n + 1) * 7 * 48]);
        }
        assert!(rel_l2(&out[0].1.data, &want) <= TOL, "{variant:?}: concat slots");
        let want3 = cpu::conv2d(&a, &c3, None);
        assert!(rel_l2(&out[1].1.data, &want3.data) <= TOL, "{variant:?}: conv reading a slot");
        let want4 = cpu::conv2d(&b, &c4, None);
        assert!(rel_l2(&out[2].1.data, &want4.data) <= TOL, "{variant:?}: 1x1 conv reading slot 1");
    }
}

#[test]
fn maxpool_upsample_add_act_gap_match_reference() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(5);
    for &(n, c, h, w, k, s, p) in
        &[(1, 3, 9, 7, 5, 1, 2), (2, 5, 8, 8, 3, 2, 1), (1, 1, 6, 5, 2, 2, 0), (1, 33, 4, 6, 5, 1, 2)]
    {
        let x = rand_tensor(&mut rng, Shape::new(n, c, h, w));
        let mut g = Graph::new(ConvVariant::Direct);
        let xi = g.input("x", x.shape);
        let y = g.maxpool("pool", xi, k, s, p, None).unwrap();
        g.output("y", y);
        let exe = Executable::compile(&gpu, g).unwrap();
        let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
        let want = cpu::maxpool(&x, k, s, p);
        assert_eq!(max_abs(&got, &want.data), 0.0, "maxpool {:?}", (n, c, h, w, k, s, p));
    }
    for f in [1usize, 2, 4, 8] {
        let a = rand_tensor(&mut rng, Shape::new(2, 3, 8 * f / f * 8 / 8 * f, 5 * f));
        let b = rand_tensor(&mut rng, Shape::new(2, 3, a.shape.h / f, a.shape.w / f));
        for act in [Act::Identity, Act::Relu, Act::Silu, Act::Sigmoid] {
            let mut g = Graph::new(ConvVariant::Direct);
            let ai = g.input("a", a.shape);
            let bi = g.input("b", b.shape);
            let y = g.add_upsampled("add", ai, bi, f, act).unwrap();
            let u = if f == 1 {
                let u = g.tensor(b.shape);
                g.copy("copy", bi, u).unwrap()
            } else {
                g.upsample("up", bi, f, None).unwrap()
            };
            let v = g.activation("act", ai, act);
            g.output("y", y);
            g.output("u", u);
            g.output("v", v);
            let exe = Executable::compile(&gpu, g).unwrap();
            let out = exe.run(&[("a", &a.to_f32()), ("b", &b.to_f32())]).unwrap();
            assert!(rel_l2(&out[0].1.data, &cpu::add(&a, &b, f, act).data) <= TOL, "add f={f} {act:?}");
            assert_eq!(max_abs(&out[1].1.data, &cpu::upsample(&b, f).data), 0.0, "upsample f={f}");
            assert!(rel_l2(&out[2].1.data, &cpu::activation(&a, act).data) <= TOL, "act {act:?}");
        }
    }
    let x = rand_tensor(&mut rng, Shape::new(3, 17, 9, 11));
    let mut g = Graph::new(ConvVariant::Direct);
    let xi = g.input("x", x.shape);
    let y = g.global_avg("gap", xi);
    g.output("y", y);
    let exe = Executable::compile(&gpu, g).unwrap();
    let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
    assert!(rel_l2(&got, &cpu::global_avg(&x).data) <= TOL, "global average pool");
}

#[test]
fn linear_and_softmax_match_reference() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(6);
    for &(n, k, m) in &[(1, 1, 1), (2, 37, 360), (3, 512, 72), (2, 5, 3)] {
        let x = rand_tensor(&mut rng, Shape::new(n, k, 1, 1));
        let w = rng.vec(m * k, 0.3);
        let b = rng.vec(m, 0.3);
        let mut g = Graph::new(ConvVariant::Direct);
        let xi = g.input("x", x.shape);
        let y = g.linear("fc", xi, &w, &b, Act::Identity).unwrap();
        let s = g.softmax("softmax", y);
        g.output("y", y);
        g.output("s", s);
        let exe = Executable::compile(&gpu, g).unwrap();
        let out = exe.run(&[("x", &x.to_f32())]).unwrap();
        let want = cpu::linear(&x, &w, &b, Act::Identity);
        assert!(rel_l2(&out[0].1.data, &want.data) <= TOL, "linear {:?}", (n, k, m));
        let sm = cpu::softmax(&want);
        assert!(max_abs(&out[1].1.data, &sm.data) <= 1e-6, "softmax {:?}", (n, k, m));
    }
}

#[test]
fn detect_decode_matches_reference() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(7);
    let no = 7;
    let anchors = [(10.0, 13.0), (16.0, 30.0), (33.0, 23.0)];
    let x0 = rand_tensor(&mut rng, Shape::new(2, 3 * no, 4, 5));
    let x1 = rand_tensor(&mut rng, Shape::new(2, 3 * no, 2, 3));
    let a_total = 3 * (20 + 6);
    let mut g = Graph::new(ConvVariant::Direct);
    let i0 = g.input("x0", x0.shape);
    let i1 = g.input("x1", x1.shape);
    let pred = g.pred_tensor(2, a_total, no);
    g.detect("d0", i0, pred, 0, 8.0, &anchors).unwrap();
    g.detect("d1", i1, pred, 60, 16.0, &anchors).unwrap();
    g.output("pred", pred);
    let exe = Executable::compile(&gpu, g).unwrap();
    let out = exe.run(&[("x0", &x0.to_f32()), ("x1", &x1.to_f32())]).unwrap();
    assert_eq!(out[0].1.shape, vec![2, a_total, no]);
    let d0 = cpu::detect(&x0, no, 8.0, &anchors);
    let d1 = cpu::detect(&x1, no, 16.0, &anchors);
    let mut want = vec![];
    for n in 0..2 {
        want.extend_from_slice(&d0[n * 60 * no..(n + 1) * 60 * no]);
        want.extend_from_slice(&d1[n * 18 * no..(n + 1) * 18 * no]);
    }
    assert!(rel_l2(&out[0].1.data, &want) <= TOL);
}
