//! Every kernel against its f64 CPU reference (`runtime::reference`) on random inputs over
//! many shapes. Runs on whatever adapter is found; CI runs it on lavapipe.
mod common;

use common::{conv_variants, gpu, max_abs, rand_tensor, rel_l2, run_conv, tol, ConvCase, Rng};
use hpps_cli::runtime::reference as cpu;
use hpps_cli::runtime::{Act, ConvVariant, Executable, Graph, Residual, Shape};

#[test]
fn conv2d_matches_reference_over_many_shapes() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(1);
    let cases = [
        ConvCase::new(1, 1, 7, 9, 1).k(3).pad(1),
        ConvCase::new(2, 3, 13, 11, 5).k(3).stride(2).pad(1),
        ConvCase::new(1, 5, 10, 10, 16),
        ConvCase::new(1, 16, 9, 8, 33).k(5).pad(2),
        ConvCase::new(2, 33, 6, 7, 3),
        ConvCase::new(1, 3, 20, 18, 16).k(6).stride(2).pad(2),
        ConvCase::new(1, 4, 11, 13, 8).k(3).stride(2).pad(3),
        ConvCase::new(3, 2, 5, 5, 7).k(5).stride(2),
        ConvCase::new(1, 12, 17, 15, 40).k(3).pad(1),
        ConvCase::new(1, 8, 33, 31, 12).k(3).stride(2).pad(1),
        ConvCase::new(2, 6, 4, 4, 65),
    ];
    let acts = [Act::Identity, Act::Relu, Act::Silu, Act::Sigmoid];
    for variant in conv_variants(&gpu) {
        for (i, case) in cases.iter().enumerate() {
            let case = case.act(acts[i % 4]);
            let conv = case.conv(&mut rng);
            let x = case.input(&mut rng);
            let want = cpu::conv2d(&x, &conv, None);
            let (got, _) = run_conv(&gpu, variant, &x, &conv, None);
            let e = rel_l2(&got, &want.data);
            assert!(e <= tol::KERNEL, "{variant:?} case {i} {case:?}: rel err {e}");
        }
    }
}

#[test]
fn conv2d_handles_dilation_anisotropic_strides_and_many_tiles() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(8);
    // Reductions that are not a multiple of the tiled kernel's step, several 64-channel and
    // 64-pixel blocks, partial last blocks.
    let cases = [
        ConvCase::new(1, 3, 15, 17, 6).k(3).pad(2).dilation(2),
        ConvCase::new(2, 5, 12, 19, 9).k((3, 5)).stride((1, 2)).pad((1, 2)),
        ConvCase::new(1, 37, 11, 13, 130).k(3).stride((2, 1)).pad(1).dilation((1, 2)),
        ConvCase::new(3, 20, 9, 10, 70),
        ConvCase::new(1, 7, 14, 9, 17).k((2, 3)).stride(2).pad((0, 1)).dilation((3, 1)),
    ];
    for variant in conv_variants(&gpu) {
        for (i, case) in cases.iter().enumerate() {
            let case = case.act([Act::Silu, Act::Relu][i % 2]);
            let conv = case.conv(&mut rng);
            let x = case.input(&mut rng);
            let want = cpu::conv2d(&x, &conv, None);
            let (got, _) = run_conv(&gpu, variant, &x, &conv, None);
            let e = rel_l2(&got, &want.data);
            assert!(e <= tol::KERNEL, "{variant:?} case {i} {case:?}: rel err {e}");
        }
    }
}

#[test]
fn conv2d_fuses_residual_before_and_after_activation() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(2);
    let case = ConvCase::new(2, 6, 9, 7, 10).k(3).pad(1).act(Act::Silu);
    for variant in conv_variants(&gpu) {
        for mode in [Residual::BeforeAct, Residual::AfterAct] {
            let conv = case.conv(&mut rng);
            let x = case.input(&mut rng);
            let r = rand_tensor(&mut rng, Shape::new(2, 10, 9, 7));
            let want = cpu::conv2d(&x, &conv, Some((&r, mode)));
            let (got, _) = run_conv(&gpu, variant, &x, &conv, Some((&r, mode)));
            let e = rel_l2(&got, &want.data);
            assert!(e <= tol::KERNEL, "{variant:?} {mode:?} {case:?}: rel err {e}");
        }
    }
}

#[test]
fn folded_batchnorm_equals_conv_then_bn() {
    let mut rng = Rng::new(3);
    let case = ConvCase::new(1, 4, 6, 6, 6).k(3).pad(1);
    let conv = case.conv(&mut rng);
    let bn = hpps_cli::runtime::BatchNorm {
        gamma: rng.vec(6, 1.0),
        beta: rng.vec(6, 1.0),
        mean: rng.vec(6, 1.0),
        var: rng.vec(6, 1.0).iter().map(|v| v.abs() + 0.1).collect(),
        eps: 1e-3,
    };
    let x = case.input(&mut rng);
    let plain = cpu::conv2d(&x, &conv, None);
    let folded = cpu::conv2d(&x, &conv.clone().fold_bn(&bn).unwrap(), None);
    let hw = 36;
    for (i, (a, b)) in plain.data.iter().zip(&folded.data).enumerate() {
        let c = i / hw;
        let want = (a - bn.mean[c] as f64) / (bn.var[c] as f64 + 1e-3).sqrt() * bn.gamma[c] as f64 + bn.beta[c] as f64;
        assert!((want - b).abs() < tol::F32_ROUNDING_MAX_ABS, "channel {c}: {want} vs {b}");
    }
}

#[test]
fn conv_writes_into_channel_slot_of_a_concat_and_reads_from_one() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(4);
    // Two layers on one input write slots 0..5 and 5..12 of a concatenation; one layer
    // reads each slot.
    let c1_case = ConvCase::new(2, 3, 8, 6, 5).k(3).pad(1).act(Act::Silu);
    let c2_case = ConvCase::new(2, 3, 8, 6, 7).act(Act::Relu);
    let c3_case = ConvCase::new(2, 5, 8, 6, 4).k(3).pad(1); // reads slot 0 only
    let c4_case = ConvCase::new(2, 7, 8, 6, 6).act(Act::Silu); // 1x1 reading slot 1
    for variant in conv_variants(&gpu) {
        let c1 = c1_case.conv(&mut rng);
        let c2 = c2_case.conv(&mut rng);
        let c3 = c3_case.conv(&mut rng);
        let x = c1_case.input(&mut rng);
        let mut g = Graph::new(variant);
        let xi = g.input("x", x.shape);
        let cat = g.alloc(2, 12, 8, 6);
        let s0 = g.view(cat, 0, 5).unwrap();
        let s1 = g.view(cat, 5, 7).unwrap();
        g.conv("c1", xi, &c1, None, Some(s0)).unwrap();
        g.conv("c2", xi, &c2, None, Some(s1)).unwrap();
        let whole = g.view(cat, 0, 12).unwrap();
        let y3 = g.conv("c3", s0, &c3, None, None).unwrap();
        let c4 = c4_case.conv(&mut rng);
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
        assert!(rel_l2(&out[0].1.data, &want) <= tol::KERNEL, "{variant:?}: concat slots");
        let want3 = cpu::conv2d(&a, &c3, None);
        assert!(rel_l2(&out[1].1.data, &want3.data) <= tol::KERNEL, "{variant:?}: conv reading a slot");
        let want4 = cpu::conv2d(&b, &c4, None);
        assert!(rel_l2(&out[2].1.data, &want4.data) <= tol::KERNEL, "{variant:?}: 1x1 conv reading slot 1");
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
            assert!(rel_l2(&out[0].1.data, &cpu::add(&a, &b, f, act).data) <= tol::KERNEL, "add f={f} {act:?}");
            assert_eq!(max_abs(&out[1].1.data, &cpu::upsample(&b, f).data), 0.0, "upsample f={f}");
            assert!(rel_l2(&out[2].1.data, &cpu::activation(&a, act).data) <= tol::KERNEL, "act {act:?}");
        }
    }
    let x = rand_tensor(&mut rng, Shape::new(3, 17, 9, 11));
    let mut g = Graph::new(ConvVariant::Direct);
    let xi = g.input("x", x.shape);
    let y = g.global_avg("gap", xi);
    g.output("y", y);
    let exe = Executable::compile(&gpu, g).unwrap();
    let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
    assert!(rel_l2(&got, &cpu::global_avg(&x).data) <= tol::KERNEL, "global average pool");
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
        assert!(rel_l2(&out[0].1.data, &want.data) <= tol::KERNEL, "linear {:?}", (n, k, m));
        let sm = cpu::softmax(&want);
        assert!(max_abs(&out[1].1.data, &sm.data) <= tol::KERNEL_PROBS_MAX_ABS, "softmax {:?}", (n, k, m));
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
    assert!(rel_l2(&out[0].1.data, &want) <= tol::KERNEL);
}
