//! Runtime behaviour beyond single kernels: pre-processing, heatmap decode, the memory plan,
//! device limits, pipeline reuse, timestamps and weight-file errors.
mod common;

use common::{gpu, max_abs, rand_tensor, rel_l2, tol, ConvCase, Rng};
use hpps_cli::models::Runner;
use hpps_cli::runtime::preprocess::{Crop, Letterbox};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{
    Act, Conv2d, ConvVariant, Error, Executable, Graph, HostTensor, Image, Preprocessor, Shape, Weights,
};

/// A layer of [`chain`]: 8 -> 8 channels, 3x3, padded by 1, SiLU.
fn chain_layer(s: Shape) -> ConvCase {
    ConvCase::new(s.n, 8, s.h, s.w, 8).k(3).pad(1).act(Act::Silu)
}

fn rand_image(rng: &mut Rng, w: u32, h: u32) -> Image {
    let rgba = (0..w * h * 4).map(|i| if i % 4 == 3 { 255 } else { (rng.next_u64() % 256) as u8 }).collect();
    Image::new(w, h, rgba).unwrap()
}

#[test]
fn letterbox_matches_reference_for_several_sizes() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(11);
    let imgs = [rand_image(&mut rng, 37, 23), rand_image(&mut rng, 300, 410), rand_image(&mut rng, 64, 64)];
    let (ow, oh) = (96u32, 64u32);
    let mut g = Graph::new(ConvVariant::Direct);
    let x = g.input("images", Shape::new(3, 3, oh as usize, ow as usize));
    g.output("images", x);
    let exe = Executable::compile(&gpu, g).unwrap();
    let mut pre = Preprocessor::new(&gpu);
    let refs: Vec<&Image> = imgs.iter().collect();
    let boxes = pre.prepare_letterbox(&refs, exe.input_buffer("images").unwrap(), ow, oh).unwrap();
    let out = exe.run_with(|enc| pre.record(enc)).unwrap().remove(0).1;
    let plane = (ow * oh * 3) as usize;
    for (i, img) in imgs.iter().enumerate() {
        let (want, lb) = cpu::letterbox(img, ow, oh);
        assert_eq!(lb, boxes[i]);
        let got = &out.data[i * plane..(i + 1) * plane];
        let worst = max_abs(got, &want);
        let mean: f64 = got.iter().zip(&want).map(|(a, b)| (*a as f64 - b).abs()).sum::<f64>() / plane as f64;
        // Rounding to 8 bits may differ by one level where f32 and f64 straddle .5.
        assert!(worst <= 1.0 / 255.0 + 1e-6 && mean < 1e-4, "image {i}: max {worst}, mean {mean}");
    }
}

#[test]
fn letterbox_geometry_follows_ultralytics() {
    // 640x480 into 640x640: ratio 1, 80 px of padding above and below.
    let lb = Letterbox::fit(640, 480, 640, 640);
    assert_eq!((lb.new_w, lb.new_h, lb.left, lb.top), (640, 480, 0, 80));
    // 1280x720 into 640x640: ratio 0.5, 360 rows, 140 px above.
    let lb = Letterbox::fit(1280, 720, 640, 640);
    assert_eq!((lb.ratio, lb.new_w, lb.new_h, lb.left, lb.top), (0.5, 640, 360, 0, 140));
    let (x, y) = lb.unmap(320.0, 140.0);
    assert_eq!((x, y), (640.0, 0.0));
    // Odd padding: 640x481 into 640x640 -> 159 px, round(79.5 - 0.1) = 79 above.
    let lb = Letterbox::fit(640, 481, 640, 640);
    assert_eq!((lb.new_h, lb.top), (481, 79));
}

#[test]
fn crop_from_box_follows_hrnet() {
    // Taller than 3:4: width grows to 0.75 h, then both sides x1.25, in units of 200 px.
    let c = Crop::from_box(100.0, 50.0, 220.0, 450.0, 0.75, 1.25).unwrap();
    assert_eq!(c.center, [160.0, 250.0]);
    assert!((c.scale[0] - 300.0 / 200.0 * 1.25).abs() < 1e-6 && (c.scale[1] - 400.0 / 200.0 * 1.25).abs() < 1e-6);
    assert!(Crop::from_box(10.0, 10.0, 10.0, 50.0, 0.75, 1.25).is_err(), "zero width must be refused");
}

#[test]
fn heatmap_decode_matches_reference() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(12);
    let s = Shape::new(3, 5, 16, 12);
    let mut t = rand_tensor(&mut rng, s);
    let hm = &mut t.data;
    let plane = s.h * s.w;
    for v in &mut hm[0..plane] {
        *v = -v.abs() - 0.1; // all negative: decodes to (0, 0)
    }
    hm[plane + 5 * s.w + s.w - 1] = 5.0; // right border peak: no shift
    hm[2 * plane + 2] = 5.0; // top border
    let crops: Vec<Crop> = (0..3).map(|i| Crop { center: [100.0 + i as f32, 80.0], scale: [1.2, 1.6] }).collect();
    let mut g = Graph::new(ConvVariant::Direct);
    let h = g.input("hm", s);
    let cs = g.input("cs", Shape::new(3, 4, 1, 1));
    let k = g.heatmap_decode("decode", h, cs).unwrap();
    g.output("kp", k);
    let exe = Executable::compile(&gpu, g).unwrap();
    let csv: Vec<f32> = crops.iter().flat_map(|c| [c.center[0], c.center[1], c.scale[0], c.scale[1]]).collect();
    let out = exe.run(&[("hm", &t.to_f32()), ("cs", &csv)]).unwrap().remove(0).1;
    assert_eq!(out.shape, vec![3, 5, 3]);
    let want: Vec<f64> = cpu::heatmap_decode(&t, &crops).into_iter().flatten().collect();
    assert!(max_abs(&out.data, &want) < 1e-4, "decode differs");
}

fn chain(variant: ConvVariant, rng: &mut Rng, depth: usize) -> (Graph, Vec<Conv2d>) {
    let mut g = Graph::new(variant);
    let s = Shape::new(1, 8, 16, 16);
    let mut x = g.input("x", s);
    let mut convs = vec![];
    for i in 0..depth {
        let c = chain_layer(s).conv_scaled(rng, 0.2, 0.1);
        x = g.conv(&format!("c{i}"), x, &c, None, None).unwrap();
        convs.push(c);
    }
    g.output("y", x);
    (g, convs)
}

#[test]
fn memory_plan_reuses_buffers_and_runs_are_repeatable() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(13);
    let (g, convs) = chain(gpu.conv_variant(), &mut rng, 12);
    let exe = Executable::compile(&gpu, g).unwrap();
    let tensor = 8 * 16 * 16 * 4;
    // 13 tensors of the same size, but only three are ever alive at once (input, output, result).
    assert!(exe.activation_bytes <= 3 * tensor as u64, "activations use {} bytes", exe.activation_bytes);
    assert!(exe.peak_live_bytes <= 3 * tensor as u64);
    let x: Vec<f32> = rng.vec(8 * 16 * 16, 1.0);
    let a = exe.run(&[("x", &x)]).unwrap().remove(0).1;
    let b = exe.run(&[("x", &x)]).unwrap().remove(0).1;
    assert_eq!(a.data, b.data, "two runs differ");
    let mut want = Tensor::new(Shape::new(1, 8, 16, 16), x.iter().map(|&v| v as f64).collect());
    for c in &convs {
        want = cpu::conv2d(&want, c, None);
    }
    assert!(rel_l2(&a.data, &want.data) < tol::KERNEL);
}

fn chain_reference(x: &[f32], s: Shape, convs: &[Conv2d]) -> Vec<f64> {
    let mut want = Tensor::new(s, x.iter().map(|&v| v as f64).collect());
    for c in convs {
        want = cpu::conv2d(&want, c, None);
    }
    want.data
}

#[test]
fn executables_on_one_device_share_activation_memory() {
    if gpu().is_none() {
        return;
    }
    // A device of its own, so other tests' executables do not count.
    let gpu = common::gpu_with(Default::default()).unwrap();
    let mut rng = Rng::new(21);
    let (small_g, small_convs) = chain(gpu.conv_variant(), &mut rng, 4);
    let small = Executable::compile(&gpu, small_g).unwrap();
    let after_small = gpu.arena_bytes();
    // A second network with 4x larger activations, compiled later: the arena grows and the
    // first network's bind groups must follow the new buffers.
    let mut g = Graph::new(gpu.conv_variant());
    let big_shape = Shape::new(1, 8, 32, 32);
    let mut x = g.input("x", big_shape);
    let mut big_convs = vec![];
    for i in 0..6 {
        let c = chain_layer(big_shape).conv_scaled(&mut rng, 0.2, 0.1);
        x = g.conv(&format!("b{i}"), x, &c, None, None).unwrap();
        big_convs.push(c);
    }
    g.output("y", x);
    let big = Executable::compile(&gpu, g).unwrap();
    let shared = gpu.arena_bytes();
    let big_slots = big.activation_bytes - (big_shape.numel() * 4) as u64;
    assert!(shared > after_small, "the arena did not grow for the larger network");
    assert_eq!(shared, big_slots, "two networks should need no more than the larger one's slots");

    let xs: Vec<f32> = rng.vec(8 * 16 * 16, 1.0);
    let xb: Vec<f32> = rng.vec(big_shape.numel(), 1.0);
    let want_s = chain_reference(&xs, Shape::new(1, 8, 16, 16), &small_convs);
    let want_b = chain_reference(&xb, big_shape, &big_convs);
    // Inputs written first, then both run in turn: each run must see only its own data.
    small.write_input("x", &xs).unwrap();
    big.write_input("x", &xb).unwrap();
    for _ in 0..2 {
        let s = small.run(&[]).unwrap().remove(0).1;
        let b = big.run(&[]).unwrap().remove(0).1;
        assert!(rel_l2(&s.data, &want_s) < tol::KERNEL, "small network wrong after sharing");
        assert!(rel_l2(&b.data, &want_b) < tol::KERNEL, "large network wrong after sharing");
    }
}

#[test]
fn pipelines_are_shared_across_layers_and_models() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(14);
    let (g, _) = chain(gpu.conv_variant(), &mut rng, 5);
    let _a = Executable::compile(&gpu, g).unwrap();
    let after_first = gpu.pipeline_count();
    let (g, _) = chain(gpu.conv_variant(), &mut rng, 9);
    let _b = Executable::compile(&gpu, g).unwrap();
    assert_eq!(gpu.pipeline_count(), after_first, "a second model of the same ops built new pipelines");
}

#[test]
fn timestamps_time_every_op() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(15);
    let (g, _) = chain(gpu.conv_variant(), &mut rng, 4);
    let exe = Executable::compile(&gpu, g).unwrap();
    match exe.profile().unwrap() {
        Some(t) => {
            assert_eq!(t.len(), 4);
            assert!(t.iter().all(|o| o.seconds > 0.0 && o.seconds < 10.0 && o.flops > 0.0), "{t:?}");
        }
        None => assert!(!gpu.has_timestamps()),
    }
}

#[test]
fn grids_beyond_65535_workgroups_are_folded() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng::new(16);
    // 4096 x 4098 outputs = 65568 workgroups of 256: more than one dimension allows.
    let x = rand_tensor(&mut rng, Shape::new(1, 1, 2048, 2049));
    let mut g = Graph::new(ConvVariant::Direct);
    let xi = g.input("x", x.shape);
    let y = g.upsample("up", xi, 2, None).unwrap();
    g.output("y", y);
    let exe = Executable::compile(&gpu, g).unwrap();
    let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1;
    assert_eq!(max_abs(&got.data, &cpu::upsample(&x, 2).data), 0.0);
}

#[test]
fn oversized_tensors_are_refused_and_batches_split() {
    let Some(gpu) = gpu() else { return };
    let limit = gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size);
    // One image whose tensor is just over the limit: a clear error, not a crash.
    let c = ((limit / 4) as usize).div_ceil(64 * 64) + 1;
    let mut g = Graph::new(ConvVariant::Direct);
    let x = g.input("x", Shape::new(1, c, 64, 64));
    let y = g.activation("relu", x, Act::Relu);
    g.output("y", y);
    match Executable::compile(&gpu, g) {
        Err(Error::LimitExceeded { bytes, limit: l }) => assert!(bytes > l),
        other => panic!("expected LimitExceeded, got {:?}", other.err()),
    }
    // A batch of two whose single images fit: the runner splits it and the results agree.
    let half = ((limit / 4) as usize * 3 / 4).div_ceil(64 * 64);
    let mut runner = Runner::new(
        &gpu,
        "x",
        Box::new(move |s, _| {
            let mut g = Graph::new(ConvVariant::Direct);
            let x = g.input("x", s);
            let y = g.activation("relu", x, Act::Relu);
            g.output("y", y);
            Ok(g)
        }),
    );
    let n = half * 64 * 64;
    let mut rng = Rng::new(17);
    let data: Vec<f32> = (0..2 * n).map(|i| if i % 1000 == 0 { rng.sym() } else { -1.0 }).collect();
    let out = runner.run(&HostTensor::new(vec![2, half, 64, 64], data.clone()), false).unwrap();
    assert_eq!(out[0].1.shape, vec![2, half, 64, 64]);
    assert!(out[0].1.data.iter().zip(&data).all(|(a, b)| *a == b.max(0.0)));
}

fn write_safetensors(path: &std::path::Path, tensors: &[(&str, safetensors::Dtype, Vec<usize>, Vec<u8>)]) {
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, d, s, b)| (n.to_string(), safetensors::tensor::TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    safetensors::serialize_to_file(views, &None, path).unwrap();
}

#[test]
fn weight_files_give_errors_that_name_the_problem() {
    let dir = std::env::temp_dir().join(format!("hpps-weights-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.safetensors");
    let f16: Vec<u8> = [1.5f32, -2.0, 0.25].iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect();
    let bf16: Vec<u8> = [3.0f32, 0.5].iter().flat_map(|v| half::bf16::from_f32(*v).to_le_bytes()).collect();
    let f32b: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let i64b: Vec<u8> = 7i64.to_le_bytes().to_vec();
    write_safetensors(
        &good,
        &[
            ("a.weight", safetensors::Dtype::F16, vec![3], f16),
            ("b.weight", safetensors::Dtype::BF16, vec![2], bf16),
            ("c.weight", safetensors::Dtype::F32, vec![2, 2], f32b),
            ("steps", safetensors::Dtype::I64, vec![1], i64b),
        ],
    );
    let w = Weights::open(&good).unwrap();
    assert_eq!(w.get("a.weight").unwrap().data, vec![1.5, -2.0, 0.25]);
    assert_eq!(w.get("b.weight").unwrap().data, vec![3.0, 0.5]);
    let e = w.get_shaped("c.weight", &[4]).unwrap_err().to_string();
    assert!(
        e.contains("c.weight") && e.contains("[4]") && e.contains("[2, 2]") && e.contains("good.safetensors"),
        "{e}"
    );
    let e = w.get("d.weight").unwrap_err().to_string();
    assert!(e.contains("d.weight") && e.contains("missing"), "{e}");
    let e = w.get("steps").unwrap_err().to_string();
    assert!(e.contains("steps") && e.contains("I64"), "{e}");
    assert_eq!(w.unused(), vec!["steps".to_string()]);

    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() - 5]).unwrap();
    let e = Weights::open(&truncated).err().expect("truncated file must fail").to_string();
    assert!(e.contains("truncated.safetensors") && e.contains("corrupt"), "{e}");
    let garbage = dir.join("garbage.safetensors");
    std::fs::write(&garbage, b"\xff\xff\xff\xff\xff\xff\xff\x7fnot a header").unwrap();
    let e = Weights::open(&garbage).err().expect("garbage must fail").to_string();
    assert!(e.contains("garbage.safetensors"), "{e}");
    let e = Weights::open(dir.join("absent.safetensors")).err().expect("absent file").to_string();
    assert!(e.contains("absent.safetensors") && e.contains("cannot open"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
