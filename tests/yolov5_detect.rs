//! `hpps detect` end to end on the golden's own images written as PNG files: GPU letterbox,
//! forward, NMS and the way back to original pixels give PyTorch's detections; plus the
//! errors a user meets with bad images, sizes, weights and tensors.
mod common;

use common::{golden, gpu, picture};
use hpps_cli::cmd::{detect, DeviceArgs};
use hpps_cli::models::nms::NmsConfig;
use hpps_cli::models::yolov5::Yolov5;
use hpps_cli::models::Network;
use hpps_cli::runtime::{HostTensor, Image, Weights};
use std::path::PathBuf;

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!("hpps-yolov5-detect-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn args(images: Vec<PathBuf>, detector: PathBuf) -> detect::Args {
    detect::Args {
        images,
        detector: Some(detector),
        size: Some("640".into()),
        device: DeviceArgs::default(),
        ..Default::default()
    }
}

fn run_err(a: detect::Args) -> String {
    detect::run(a).err().map(|e| e.to_string()).expect("the command should fail")
}

#[test]
fn detect_command_reproduces_pytorch_boxes_in_original_pixels() {
    let Some(_gpu) = gpu() else { return };
    let dir = TempDir::new("golden");
    let reference = Weights::open(golden("yolov5n_nc2.ref.safetensors")).unwrap();
    let images = reference.get("images").unwrap();
    let det = reference.get("det").unwrap();
    // Image 0 as it is (the letterbox to 320x256 is the identity); image 1 enlarged 2x, which
    // the half-pixel bilinear resize brings back exactly, so its boxes are the golden's x 2.
    let p0 = dir.0.join("img0.png");
    let p1 = dir.0.join("img1.png");
    picture(&images, 0, 1).save(&p0).unwrap();
    picture(&images, 1, 2).save(&p1).unwrap();
    let json = dir.0.join("det.json");
    let png = dir.0.join("annotated.png");
    let mut a = args(vec![p0.clone(), p1.clone()], golden("yolov5n_nc2.weights.safetensors"));
    a.size = Some("320x256".into());
    a.json = Some(json.clone());
    a.annotate = Some(png.clone());
    detect::run(a).unwrap();

    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let out = doc["images"].as_array().unwrap();
    assert_eq!(out.len(), 2);
    for (b, f) in [(0usize, 1.0f32), (1, 2.0)] {
        let want: Vec<&[f32]> = det.data.chunks_exact(7).filter(|r| r[0] as usize == b).collect();
        let got = out[b]["detections"].as_array().unwrap();
        assert_eq!(got.len(), want.len(), "image {b}: {got:?}");
        let (w, h) = (320.0 * f, 256.0 * f);
        assert_eq!(out[b]["width"].as_f64(), Some(w as f64));
        for (g, r) in got.iter().zip(&want) {
            assert_eq!(g["class"].as_u64(), Some(r[6] as u64));
            let name = ["idle_trolley", "occupied_trolley"][r[6] as usize];
            assert_eq!(g["name"].as_str(), Some(name));
            assert!((g["confidence"].as_f64().unwrap() as f32 - r[5]).abs() < 1e-5);
            let bx: Vec<f32> = g["box"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
            // Golden boxes are in input pixels and unclipped; ours are clipped to the image.
            let lim = [w, h, w, h];
            for k in 0..4 {
                let expect = (r[1 + k] * f).clamp(0.0, lim[k]);
                let tol = f * (1e-3 + 1e-5 * r[1 + k].abs());
                assert!((bx[k] - expect).abs() <= tol, "image {b}: box {bx:?} vs golden {:?} x {f}", &r[1..5]);
            }
        }
    }

    // One annotated picture per input, the size of the original, with boxes drawn on it.
    for (i, (p, f)) in [(&p0, 1), (&p1, 2)].into_iter().enumerate() {
        let drawn = image::open(dir.0.join(format!("annotated_{i}.png"))).unwrap().to_rgba8();
        let orig = image::open(p).unwrap().to_rgba8();
        assert_eq!(drawn.dimensions(), (320 * f, 256 * f));
        let changed = drawn.pixels().zip(orig.pixels()).filter(|(a, b)| a != b).count();
        assert!(changed > 500, "image {i}: only {changed} pixels annotated");
    }

    // Existing outputs are not overwritten without --force.
    let mut again = args(vec![p0.clone(), p1.clone()], golden("yolov5n_nc2.weights.safetensors"));
    again.size = Some("320x256".into());
    again.json = Some(json.clone());
    let e = run_err(again);
    assert!(e.contains("det.json already exists; pass --force"), "{e}");
    let mut again = args(vec![p0.clone(), p1.clone()], golden("yolov5n_nc2.weights.safetensors"));
    again.annotate = Some(png.clone());
    let e = run_err(again);
    assert!(e.contains("annotated_0.png already exists"), "{e}");
}

#[test]
fn bad_images_sizes_weights_and_thresholds_are_clear_errors() {
    let dir = TempDir::new("bad");
    let weights = golden("yolov5n_nc2.weights.safetensors");
    let good = dir.0.join("good.png");
    image::RgbaImage::from_pixel(40, 30, image::Rgba([10, 20, 30, 255])).save(&good).unwrap();
    let garbage = dir.0.join("garbage.png");
    std::fs::write(&garbage, b"this is not a picture").unwrap();
    let empty = dir.0.join("empty.jpg");
    std::fs::write(&empty, b"").unwrap();
    let missing = dir.0.join("missing.png");

    for p in [&garbage, &empty, &missing] {
        let e = run_err(args(vec![good.clone(), p.clone()], weights.clone()));
        assert!(e.contains(&*p.display().to_string()) && e.contains("cannot read image"), "{e}");
    }
    for size in ["300", "320x250", "0", "abc", "32x"] {
        let mut a = args(vec![good.clone()], weights.clone());
        a.size = Some(size.into());
        let e = run_err(a);
        assert!(e.contains(&format!("--size `{size}`")), "{e}");
    }
    let mut a = args(vec![good.clone()], weights.clone());
    a.conf = 1.5;
    assert!(run_err(a).contains("confidence threshold 1.5"));
    let mut a = args(vec![good.clone()], weights.clone());
    a.iou = -0.1;
    assert!(run_err(a).contains("IoU threshold"));
    assert_eq!(detect::parse_size("640x384").unwrap(), (640, 384));
    assert_eq!(detect::parse_size("96").unwrap(), (96, 96));

    if gpu().is_none() {
        return;
    }
    let e = run_err(args(vec![good.clone()], golden("hrnet_small_k6.weights.safetensors")));
    assert!(e.contains("not an anchor-based YOLOv5") && e.contains("model.0.conv.weight"), "{e}");
    let e = run_err(args(vec![good.clone()], dir.0.join("nope.safetensors")));
    assert!(e.contains("nope.safetensors") && e.contains("cannot open"), "{e}");
}

#[test]
fn forward_rejects_bad_tensors() {
    let Some(gpu) = gpu() else { return };
    let w = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
    let mut net = Yolov5::new(&gpu, &w).unwrap();
    let mut err = |shape: Vec<usize>| {
        let t = HostTensor::zeros(shape);
        net.forward(&t, false).err().map(|e| e.to_string()).expect("forward should fail")
    };
    let e = err(vec![3, 256, 320]);
    assert!(e.contains("rank 4") && e.contains("got rank 3"), "{e}");
    let e = err(vec![1, 4, 256, 320]);
    assert!(e.contains("3 channels") && e.contains("got 4"), "{e}");
    let e = err(vec![1, 3, 250, 320]);
    assert!(e.contains("multiples of 32") && e.contains("250x320"), "{e}");
    let e = err(vec![0, 3, 64, 64]);
    assert!(e.contains("N >= 1"), "{e}");
    let bad = HostTensor { shape: vec![1, 3, 32, 32], data: vec![0.0; 10] };
    let e = net.forward(&bad, false).err().map(|e| e.to_string()).unwrap();
    assert!(e.contains("10 values"), "{e}");
    // A valid small input runs: 3 anchors x (4x4 + 2x2 + 1x1) cells at 128x128.
    let out = net.forward(&HostTensor::zeros(vec![1, 3, 128, 128]), false).unwrap();
    assert_eq!(out[0].0, "pred");
    assert_eq!(out[0].1.shape, [1, 3 * (16 * 16 + 8 * 8 + 4 * 4), 7]);
}

#[test]
fn one_forward_pass_gives_each_nms_setting_what_its_own_pass_gives() {
    let Some(gpu) = gpu() else { return };
    let reference = Weights::open(golden("yolov5n_nc2.ref.safetensors")).unwrap();
    let pic = picture(&reference.get("images").unwrap(), 0, 1);
    let img = Image::new(pic.width(), pic.height(), pic.into_raw()).unwrap();
    let w = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
    let mut net = Yolov5::new(&gpu, &w).unwrap();
    let strict = NmsConfig::default();
    let cfgs = [strict, NmsConfig::AP];
    let both = net.detect_each(&[&img, &img], 320, 256, &cfgs).unwrap();
    assert_eq!(both.len(), 2, "one entry per image");
    for (cfg, k) in cfgs.iter().zip(0..) {
        let alone = net.detect(&[&img], 320, 256, cfg).unwrap().remove(0);
        for per_image in &both {
            assert_eq!(per_image.len(), 2, "one result per NMS setting");
            assert_eq!(per_image[k].detections, alone.detections, "setting {k}");
        }
    }
    // The AP setting keeps every box from confidence 0.001: more than the pipeline's.
    assert!(both[0][1].detections.len() > both[0][0].detections.len());
    let e = net.detect_each(&[&img], 320, 256, &[]).err().map(|e| e.to_string()).unwrap();
    assert!(e.contains("at least one NMS setting"), "{e}");
}
