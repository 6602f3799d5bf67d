//! HRNet keypoint network on the GPU against the float64 PyTorch goldens
//! (tests/goldens/hrnet_small_k6.*): heatmaps, intermediates, GPU heatmap decode, GPU
//! crops, the whole box -> keypoints pipeline, and load-time errors for bad weights.
mod common;

use common::{f64s, golden, gpu, max_abs, rel_l2, tol, Rng};
use hpps_cli::models::hrnet::random_weights::{BlockKind, Spec, StageSpec};
use hpps_cli::models::hrnet::{GraphOptions, PoseModel};
use hpps_cli::models::keypoints::{crop_for_box, PoseEstimator};
use hpps_cli::runtime::preprocess::{Crop, IMAGENET_MEAN, IMAGENET_STD};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{weights, Executable, Graph, HostTensor, Image, Preprocessor, Shape, Weights};
use std::path::PathBuf;

fn golden_crops(r: &Weights) -> Vec<Crop> {
    let b = r.get_shaped("boxes", &[2, 4]).unwrap();
    (0..2)
        .map(|i| {
            let v = &b.data[i * 4..i * 4 + 4];
            Crop::from_box(v[0], v[1], v[2], v[3], 0.75, 1.25).unwrap()
        })
        .collect()
}

#[test]
fn hrnet_golden_heatmaps_and_intermediates() {
    let Some(gpu) = gpu() else { return };
    let w = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
    let r = Weights::open(golden("hrnet_small_k6.ref.safetensors")).unwrap();
    let mut net = hpps_cli::models::load("hrnet", &gpu, &w).unwrap();
    assert_eq!(net.kind(), "hrnet");
    let d = net.describe();
    assert!(d.contains("stem 16") && d.contains("6 joints") && d.contains("8/16/32/64"), "{d}");
    let out = net.forward(&r.get("images").unwrap(), true).unwrap();
    let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        ["heatmaps", "stem", "layer1", "stage2.0", "stage2.1", "stage3.0", "stage3.1", "stage3.2", "stage4.0"]
    );
    for (name, got) in &out {
        let want = r.get(name).unwrap();
        assert_eq!(got.shape, want.shape, "{name}");
        let e = rel_l2(&got.data, &f64s(&want));
        eprintln!("{name:10} rel L2 {e:.2e}");
        assert!(e <= tol::NETWORK, "{name}: rel L2 {e:e} > {:e}", tol::NETWORK);
    }
    // Without intermediates only the heatmaps come back.
    let out = net.forward(&r.get("images").unwrap(), false).unwrap();
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].1.shape, vec![2, 6, 64, 48]);
}

#[test]
fn crop_from_golden_boxes_matches_reference_centre_and_scale() {
    let r = Weights::open(golden("hrnet_small_k6.ref.safetensors")).unwrap();
    let center = r.get_shaped("center", &[2, 2]).unwrap();
    let scale = r.get_shaped("scale", &[2, 2]).unwrap();
    for (i, c) in golden_crops(&r).iter().enumerate() {
        for a in 0..2 {
            assert!((c.center[a] - center.data[i * 2 + a]).abs() <= 1e-4, "crop {i} centre {a}");
            assert!((c.scale[a] - scale.data[i * 2 + a]).abs() <= 1e-4, "crop {i} scale {a}");
        }
    }
    // The pipeline's box check gives the same crop.
    let b = r.get("boxes").unwrap();
    let c = crop_for_box([b.data[0], b.data[1], b.data[2], b.data[3]], 640, 480, 0.75).unwrap();
    assert_eq!(c, golden_crops(&r)[0]);
}

fn check_keypoints(got: &[f32], want: &HostTensor, what: &str) {
    assert_eq!(got.len(), want.data.len());
    for (i, (g, w)) in got.chunks(3).zip(want.data.chunks(3)).enumerate() {
        let (dx, dy) = ((g[0] - w[0]).abs(), (g[1] - w[1]).abs());
        assert!(dx <= 0.01 && dy <= 0.01, "{what}: joint {i}: got ({}, {}), want ({}, {})", g[0], g[1], w[0], w[1]);
        assert!((g[2] - w[2]).abs() <= 1e-4 * w[2].abs().max(1.0), "{what}: joint {i} maxval {} vs {}", g[2], w[2]);
    }
}

#[test]
fn gpu_heatmap_decode_matches_golden_keypoints() {
    let Some(gpu) = gpu() else { return };
    let r = Weights::open(golden("hrnet_small_k6.ref.safetensors")).unwrap();
    let want = r.get_shaped("keypoints", &[2, 6, 3]).unwrap();
    let crops = golden_crops(&r);
    let cs: Vec<f32> = crops.iter().flat_map(|c| [c.center[0], c.center[1], c.scale[0], c.scale[1]]).collect();

    // 1. The decode kernel alone on the golden heatmaps.
    let hm = r.get("heatmaps").unwrap();
    let mut g = Graph::new(gpu.conv_variant());
    let h = g.input("hm", Shape::new(2, 6, 64, 48));
    let c = g.input("crops", Shape::new(2, 4, 1, 1));
    let k = g.heatmap_decode("decode", h, c).unwrap();
    g.output("keypoints", k);
    let exe = Executable::compile(&gpu, g).unwrap();
    let got = exe.run(&[("hm", &hm.data), ("crops", &cs)]).unwrap().remove(0).1;
    assert_eq!(got.shape, vec![2, 6, 3]);
    check_keypoints(&got.data, &want, "decode of golden heatmaps");
    // The golden covers every branch of the decode: non-positive peaks and a border peak.
    assert!(want.data.chunks(3).filter(|r| r[2] <= 0.0).count() >= 2);

    // 2. The network with the decode fused at its end, on the golden images.
    let w = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
    let model = PoseModel::load(&w, false).unwrap();
    let opt = GraphOptions {
        intermediates: false,
        heatmaps: true,
        orientation: false,
        decode: true,
    };
    let g = model.build(gpu.conv_variant(), Shape::new(2, 3, 256, 192), &opt).unwrap();
    let exe = Executable::compile(&gpu, g).unwrap();
    let images = r.get("images").unwrap();
    let out = exe.run(&[("images", &images.data), ("crops", &cs)]).unwrap();
    assert_eq!(out[0].0, "heatmaps");
    assert_eq!(out[1].0, "keypoints");
    check_keypoints(&out[1].1.data, &want, "network + GPU decode");
}

/// A seeded test picture: smooth colour gradients plus noise and some blocks.
fn test_image(w: u32, h: u32, seed: u64) -> Image {
    let mut rng = Rng::new(seed);
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h {
        for x in 0..w {
            let block = ((x / 37 + y / 23) % 3) as f32 * 40.0;
            for c in 0..3 {
                let v =
                    (x as f32 * (1.0 + c as f32) * 0.3 + y as f32 * 0.2 + block + 20.0 * rng.sym()).rem_euclid(256.0);
                rgba.push(v as u8);
            }
            rgba.push(255);
        }
    }
    Image::new(w, h, rgba).unwrap()
}

#[test]
fn gpu_crops_match_reference_affine_crop() {
    let Some(gpu) = gpu() else { return };
    let img = test_image(320, 240, 7);
    // Inside, partly outside (black border), wide, tall, tiny.
    let boxes = [
        [40.0, 30.0, 120.5, 200.25],
        [250.0, 180.0, 400.0, 300.0],
        [10.0, 100.0, 300.0, 160.0],
        [150.0, 5.0, 170.0, 235.0],
        [100.0, 100.0, 103.0, 104.0],
    ];
    let crops: Vec<Crop> = boxes.iter().map(|b| crop_for_box(*b, 320, 240, 0.75).unwrap()).collect();
    let n = crops.len();
    let (ow, oh) = (192u32, 256u32);
    let mut g = Graph::new(gpu.conv_variant());
    let x = g.input("images", Shape::new(n, 3, oh as usize, ow as usize));
    let y = g.upsample("copy", x, 1, None).unwrap();
    g.output("crops", y);
    let exe = Executable::compile(&gpu, g).unwrap();
    let mut pre = Preprocessor::new(&gpu);
    pre.prepare_crops(&img, &crops, exe.input_buffer("images").unwrap(), ow, oh, IMAGENET_MEAN, IMAGENET_STD).unwrap();
    let got = exe.run_with(|enc| pre.record(enc)).unwrap().remove(0).1;
    let per = (3 * ow * oh) as usize;
    for (i, c) in crops.iter().enumerate() {
        let want = cpu::affine_crop(&img, c, ow, oh, IMAGENET_MEAN, IMAGENET_STD);
        let g = &got.data[i * per..(i + 1) * per];
        let plane = per / 3;
        for c in 0..3 {
            // One gray level in channel c is 1/255/std[c] after normalisation.
            let tol = 1.0 / 255.0 / IMAGENET_STD[c] as f64 + 1e-5;
            let m = max_abs(&g[c * plane..(c + 1) * plane], &want[c * plane..(c + 1) * plane]);
            assert!(m <= tol, "crop {i} channel {c}: max abs {m:e} > {tol:e}");
        }
        let mean: f64 = g.iter().zip(&want).map(|(a, b)| (*a as f64 - b).abs()).sum::<f64>() / per as f64;
        let off = g.iter().zip(&want).filter(|(a, b)| (**a as f64 - **b).abs() > 1e-5).count();
        eprintln!("crop {i}: mean abs {mean:.2e}, {off} of {per} values one gray level off");
        assert!(mean <= 1e-4, "crop {i}: mean abs {mean:e}");
        assert!(off * 1000 <= per, "crop {i}: {off} values differ");
    }
}

#[test]
fn pose_estimator_batches_crops_and_matches_cpu_crops_plus_decode() {
    let Some(gpu) = gpu() else { return };
    let w = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
    let img = test_image(400, 300, 11);
    let boxes = [[50.0, 40.0, 150.0, 260.0], [200.0, 100.0, 390.0, 200.0], [300.0, 10.0, 420.0, 150.0]];
    let mut est = PoseEstimator::new(&gpu, &w, None).unwrap();
    assert_eq!(est.bins(), None);
    let poses = est.estimate(&img, &boxes).unwrap();
    assert_eq!(poses.len(), 3);
    // CPU crops -> the same network -> CPU decode.
    let crops: Vec<Crop> = poses.iter().map(|p| p.crop).collect();
    let mut input = vec![];
    for c in &crops {
        input.extend(cpu::affine_crop(&img, c, 192, 256, IMAGENET_MEAN, IMAGENET_STD).iter().map(|&v| v as f32));
    }
    let mut net = hpps_cli::models::load("hrnet", &gpu, &w).unwrap();
    let hm = net.forward(&HostTensor::new(vec![3, 3, 256, 192], input), false).unwrap().remove(0).1;
    let want = cpu::heatmap_decode(&Tensor::new(Shape::new(3, 6, 64, 48), f64s(&hm)), &crops);
    let mut close = 0;
    for (i, p) in poses.iter().enumerate() {
        assert_eq!(p.keypoints.len(), 6);
        assert!(p.orientation.is_none());
        for (j, k) in p.keypoints.iter().enumerate() {
            let r = want[i * 6 + j];
            assert!(
                (k.conf as f64 - r[2]).abs() <= 0.02 * r[2].abs().max(0.1),
                "box {i} joint {j}: conf {} vs {}",
                k.conf,
                r[2]
            );
            if (k.x as f64 - r[0]).abs() <= 0.01 && (k.y as f64 - r[1]).abs() <= 0.01 {
                close += 1;
            }
        }
    }
    // Crops may differ by one gray level at a few pixels, which can move a near-tie peak.
    assert!(close >= 16, "only {close} of 18 keypoints match the CPU-crop pipeline");
    // The same boxes one at a time give the same result as the batch.
    let single = est.estimate(&img, &boxes[1..2]).unwrap();
    for (a, b) in single[0].keypoints.iter().zip(&poses[1].keypoints) {
        assert!((a.x - b.x).abs() < 1e-3 && (a.y - b.y).abs() < 1e-3 && (a.conf - b.conf).abs() < 1e-4);
    }
}

#[test]
fn bad_boxes_are_clear_errors() {
    let e = crop_for_box([10.0, 10.0, 10.0, 50.0], 640, 480, 0.75).unwrap_err().to_string();
    assert!(e.contains("zero area"), "{e}");
    let e = crop_for_box([700.0, 10.0, 800.0, 50.0], 640, 480, 0.75).unwrap_err().to_string();
    assert!(e.contains("outside the 640x480 image"), "{e}");
    let e = crop_for_box([-50.0, 10.0, -1.0, 50.0], 640, 480, 0.75).unwrap_err().to_string();
    assert!(e.contains("outside"), "{e}");
    let e = crop_for_box([f32::NAN, 10.0, 20.0, 50.0], 640, 480, 0.75).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
    // Partly outside is fine: the crop pads with black.
    assert!(crop_for_box([600.0, 400.0, 700.0, 500.0], 640, 480, 0.75).is_ok());
}

fn small_spec(block: BlockKind) -> Spec {
    let st = |modules, ch: &[usize]| StageSpec {
        modules,
        block,
        blocks: vec![1; ch.len()],
        channels: ch.to_vec(),
    };
    Spec {
        stem: 8,
        layer1_planes: 4,
        layer1_blocks: 2,
        stages: vec![st(1, &[4, 8]), st(2, &[4, 8, 12])],
        joints: 3,
        hoe: None,
    }
}

fn write_tmp(name: &str, sd: &[(String, HostTensor)]) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let p = dir.join(name);
    weights::save(&p, sd, None, true).unwrap();
    p
}

fn load_err(name: &str, sd: &[(String, HostTensor)]) -> String {
    let p = write_tmp(name, sd);
    let w = Weights::open(&p).unwrap();
    let e = PoseModel::load(&w, false).unwrap_err().to_string();
    assert!(e.contains(name), "error does not name the file: {e}");
    e
}

#[test]
fn structure_is_read_from_the_weights() {
    // Official W32 layout: key count and parameter count as networks.md gives them.
    let sd = Spec::w32(17).state_dict(1);
    assert_eq!(sd.len(), 1754 - 292);
    assert_eq!(sd.iter().filter(|(n, _)| !n.contains("running_")).map(|(_, t)| t.numel()).sum::<usize>(), 28_536_113);
    let p = write_tmp("w32.safetensors", &sd);
    let m = PoseModel::load(&Weights::open(&p).unwrap(), false).unwrap();
    assert_eq!(
        m.describe(),
        "HRNet: stem 64, layer1 4 blocks -> 256, stages 1x[32/64 4xBASIC], 4x[32/64/128 4xBASIC], \
         3x[32/64/128/256 4xBASIC], 17 joints"
    );
    assert_eq!(m.backbone.input_multiple(), 32);
    // A custom config with BOTTLENECK stages and two modules in the last stage.
    let p = write_tmp("bottleneck.safetensors", &small_spec(BlockKind::Bottleneck).state_dict(2));
    let m = PoseModel::load(&Weights::open(&p).unwrap(), false).unwrap();
    assert_eq!(
        m.describe(),
        "HRNet: stem 8, layer1 2 blocks -> 16, stages 1x[16/32 1xBOTTLENECK], 2x[16/32/48 1xBOTTLENECK], 3 joints"
    );
}

#[test]
fn bottleneck_config_runs_with_the_right_shapes() {
    let Some(gpu) = gpu() else { return };
    let p = write_tmp("bottleneck_run.safetensors", &small_spec(BlockKind::Bottleneck).state_dict(3));
    let w = Weights::open(&p).unwrap();
    let mut net = hpps_cli::models::load("hrnet", &gpu, &w).unwrap();
    let mut rng = Rng::new(5);
    let x = HostTensor::new(vec![1, 3, 64, 48], rng.vec(3 * 64 * 48, 1.0));
    let out = net.forward(&x, true).unwrap();
    let shapes: Vec<(&str, Vec<usize>)> = out.iter().map(|(n, t)| (n.as_str(), t.shape.clone())).collect();
    assert_eq!(shapes[0], ("heatmaps", vec![1, 3, 16, 12]));
    assert_eq!(shapes.last().unwrap(), &("stage3.0", vec![1, 16, 16, 12]));
    assert!(out.iter().all(|(_, t)| t.data.iter().all(|v| v.is_finite())));
    // An input that the fuse cannot upsample back exactly is a clear error.
    let bad = HostTensor::new(vec![1, 3, 60, 48], vec![0.0; 3 * 60 * 48]);
    let e = net.forward(&bad, false).unwrap_err().to_string();
    assert!(e.contains("multiples of 16"), "{e}");
}

#[test]
fn inconsistent_or_missing_tensors_are_named() {
    let base = small_spec(BlockKind::Basic).state_dict(4);
    let p = write_tmp("basic_ok.safetensors", &base);
    assert!(PoseModel::load(&Weights::open(&p).unwrap(), false).is_ok());

    // A fuse conv with the wrong input channels.
    let mut sd = base.clone();
    let (_, t) = sd.iter_mut().find(|(n, _)| n == "stage3.0.fuse_layers.0.2.0.weight").unwrap();
    *t = HostTensor::zeros(vec![4, 7, 1, 1]);
    let e = load_err("bad_fuse.safetensors", &sd);
    assert!(e.contains("stage3.0.fuse_layers.0.2.0.weight") && e.contains("[4, 7, 1, 1]"), "{e}");

    // A branch whose first block does not take the transition's channels.
    let mut sd = base.clone();
    let (_, t) = sd.iter_mut().find(|(n, _)| n == "stage3.0.branches.2.0.conv1.weight").unwrap();
    *t = HostTensor::zeros(vec![12, 9, 3, 3]);
    let e = load_err("bad_branch.safetensors", &sd);
    assert!(e.contains("stage3.0.branches.2.0.conv1.weight"), "{e}");

    // A missing BN statistic and a missing link of a downsample chain.
    for missing in ["stage2.0.branches.1.0.bn2.running_var", "stage3.0.fuse_layers.2.0.1.0.weight", "final_layer.bias"]
    {
        let sd: Vec<_> = base.iter().filter(|(n, _)| n != missing).cloned().collect();
        let e = load_err(&format!("missing_{}.safetensors", missing.replace('.', "_")), &sd);
        assert!(e.contains(missing), "{missing}: {e}");
    }

    // Another network's file.
    let w = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
    let e = PoseModel::load(&w, false).unwrap_err().to_string();
    assert!(e.contains("yolov5n_nc2") && e.contains("conv1.weight") && e.contains("not an HRNet"), "{e}");

    // BatchNorm's training counters are the one exemption from the unused-tensor rule.
    let mut sd = base.clone();
    sd.push(("stage2.0.branches.0.0.bn1.num_batches_tracked".into(), HostTensor::new(vec![1], vec![3.0])));
    let p = write_tmp("counters.safetensors", &sd);
    assert!(PoseModel::load(&Weights::open(&p).unwrap(), false).is_ok());

    // A tensor that is no part of the structure.
    let mut sd = base.clone();
    sd.push(("stage3.0.extra.weight".into(), HostTensor::zeros(vec![2])));
    let e = load_err("extra.safetensors", &sd);
    assert!(e.contains("stage3.0.extra.weight") && e.contains("not part of the HRNet structure"), "{e}");
}
