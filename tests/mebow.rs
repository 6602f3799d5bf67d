//! MEBOW-style orientation network on the GPU against the float64 PyTorch golden
//! (tests/goldens/mebow_small_b360.*), and both HPPS deployments: one network giving
//! keypoints and orientation, or a keypoint HRNet plus a separate orientation network.
mod common;

use common::{f64s, golden, gpu, max_abs, rel_l2, tol};
use hpps_cli::models::hrnet::random_weights::Spec;
use hpps_cli::models::hrnet::PoseModel;
use hpps_cli::models::keypoints::PoseEstimator;
use hpps_cli::runtime::{weights, HostTensor, Image, Weights};
use std::path::PathBuf;

fn argmax(v: &[f32]) -> usize {
    v.iter().enumerate().fold(0, |b, (i, x)| if *x > v[b] { i } else { b })
}

#[test]
fn mebow_golden_heatmaps_orientation_and_intermediates() {
    let Some(gpu) = gpu() else { return };
    let w = Weights::open(golden("mebow_small_b360.weights.safetensors")).unwrap();
    let r = Weights::open(golden("mebow_small_b360.ref.safetensors")).unwrap();
    let mut net = hpps_cli::models::load("mebow", &gpu, &w).unwrap();
    assert_eq!(net.kind(), "mebow");
    let d = net.describe();
    assert!(d.contains("24 -> [16/32/64] -> 360 bins"), "{d}");
    let out = net.forward(&r.get("images").unwrap(), true).unwrap();
    let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["heatmaps", "orientation", "stage4.0", "hoe_layer2", "hoe_layer3", "hoe_layer4"]);
    for (name, got) in &out {
        let want = r.get(name).unwrap();
        assert_eq!(got.shape, want.shape, "{name}");
        let e = rel_l2(&got.data, &f64s(&want));
        eprintln!("{name:12} rel L2 {e:.2e}");
        assert!(e <= tol::NETWORK, "{name}: rel L2 {e:e} > {:e}", tol::NETWORK);
    }
    let got = &out[1].1;
    let want = r.get("orientation").unwrap();
    let m = max_abs(&got.data, &f64s(&want));
    eprintln!("orientation max abs {m:.2e}");
    assert!(m <= tol::PROBS_MAX_ABS, "orientation max abs {m:e} > {:e}", tol::PROBS_MAX_ABS);
    for i in 0..2 {
        let (g, wv) = (&got.data[i * 360..(i + 1) * 360], &want.data[i * 360..(i + 1) * 360]);
        assert_eq!(argmax(g), argmax(wv), "crop {i}");
        let sum: f32 = g.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "crop {i}: probabilities sum to {sum}");
    }
    assert_eq!((argmax(&got.data[..360]), argmax(&got.data[360..])), (226, 104));
}

#[test]
fn a_mebow_file_also_serves_as_keypoint_net_and_an_hrnet_file_has_no_orientation() {
    let w = Weights::open(golden("mebow_small_b360.weights.safetensors")).unwrap();
    let m = PoseModel::load(&w, false).unwrap();
    assert!(m.head.is_none());
    let w = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
    let e = PoseModel::load(&w, true).unwrap_err().to_string();
    assert!(e.contains("hoe_layer2.0.conv1.weight") && e.contains("hrnet_small_k6"), "{e}");
}

#[test]
fn orientation_head_structure_and_errors() {
    // MEBOW: 1846 official keys less 307 num_batches_tracked, 39,633,017 parameters, 360 bins.
    let sd = Spec::mebow_w32(17, 360).state_dict(9);
    assert_eq!(sd.len(), 1846 - 292 - 15);
    let params: usize = sd.iter().filter(|(n, _)| !n.contains("running_")).map(|(_, t)| t.numel()).sum();
    assert_eq!(params, 39_633_017 + 288 * 512 + 288);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let p = dir.join("mebow_w32.safetensors");
    weights::save(&p, &sd, None, true).unwrap();
    let m = PoseModel::load(&Weights::open(&p).unwrap(), true).unwrap();
    assert_eq!(m.bins(), Some(360));
    assert!(m.describe().ends_with("orientation head: 96 -> [128/256/512] -> 360 bins"), "{}", m.describe());

    // hoe_fc that does not match the last head layer.
    let mut bad = sd.clone();
    let (_, t) = bad.iter_mut().find(|(n, _)| n == "hoe_fc.weight").unwrap();
    *t = HostTensor::zeros(vec![360, 500]);
    let p = dir.join("mebow_bad_fc.safetensors");
    weights::save(&p, &bad, None, true).unwrap();
    let e = PoseModel::load(&Weights::open(&p).unwrap(), true).unwrap_err().to_string();
    assert!(e.contains("hoe_fc.weight") && e.contains("[360, 512]"), "{e}");
}

fn test_image(w: u32, h: u32) -> Image {
    let mut rgba = vec![];
    for y in 0..h {
        for x in 0..w {
            rgba.extend_from_slice(&[(x * 7 % 256) as u8, (y * 5 % 256) as u8, ((x + y) * 3 % 256) as u8, 255]);
        }
    }
    Image::new(w, h, rgba).unwrap()
}

#[test]
fn one_network_or_hrnet_plus_separate_orientation_net() {
    let Some(gpu) = gpu() else { return };
    let hr = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
    let mb = Weights::open(golden("mebow_small_b360.weights.safetensors")).unwrap();
    let img = test_image(320, 240);
    let boxes = [[30.0, 20.0, 130.0, 220.0], [150.0, 60.0, 310.0, 180.0]];

    let mut joint = PoseEstimator::new(&gpu, &mb, None).unwrap();
    assert_eq!(joint.bins(), Some(360));
    let a = joint.estimate(&img, &boxes).unwrap();
    let mut split = PoseEstimator::new(&gpu, &hr, Some(&mb)).unwrap();
    assert_eq!(split.bins(), Some(360));
    let b = split.estimate(&img, &boxes).unwrap();
    let mut kp_only = PoseEstimator::new(&gpu, &hr, None).unwrap();
    let c = kp_only.estimate(&img, &boxes).unwrap();
    for i in 0..2 {
        let (oa, ob) = (a[i].orientation.as_ref().unwrap(), b[i].orientation.as_ref().unwrap());
        assert_eq!(oa.len(), 360);
        // Same orientation network, same crops: the same distribution.
        let m = oa.iter().zip(ob).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(m < 1e-6, "box {i}: orientation differs by {m}");
        // Keypoints of the split deployment come from the HRNet file.
        for (kb, kc) in b[i].keypoints.iter().zip(&c[i].keypoints) {
            assert!((kb.x - kc.x).abs() < 1e-3 && (kb.y - kc.y).abs() < 1e-3 && (kb.conf - kc.conf).abs() < 1e-5);
        }
        assert!(c[i].orientation.is_none());
    }
    // The MEBOW file's own keypoints differ from the HRNet file's (other weights).
    assert!(a[0].keypoints.iter().zip(&c[0].keypoints).any(|(x, y)| (x.conf - y.conf).abs() > 1e-3));
}
