//! `hpps detect` as a command line tool: folders and patterns as inputs, YOLO label files,
//! the class filter, the bundled detector and its `imgsz` as defaults, and no `\r` progress
//! redraws when stderr is not a terminal. The golden detector (random weights) on the
//! golden's own images gives known detections.
mod common;

use common::{golden, gpu, picture, scratch};
use hpps_cli::cmd::detect::{self, expand_images, wildcard_match};
use hpps_cli::runtime::Weights;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The golden's two images in `dir` (`img0.png` as it is, `img1.png` enlarged 2x) and its
/// detections per image: (class, conf, box in that image's pixels, clipped).
fn golden_images(dir: &Path) -> Vec<Vec<(usize, f32, [f32; 4])>> {
    let reference = Weights::open(golden("yolov5n_nc2.ref.safetensors")).unwrap();
    let images = reference.get("images").unwrap();
    let det = reference.get("det").unwrap();
    picture(&images, 0, 1).save(dir.join("img0.png")).unwrap();
    picture(&images, 1, 2).save(dir.join("img1.png")).unwrap();
    (0..2)
        .map(|b| {
            let f = (b + 1) as f32;
            let lim = [320.0 * f, 256.0 * f, 320.0 * f, 256.0 * f];
            det.data
                .chunks_exact(7)
                .filter(|r| r[0] as usize == b)
                .map(|r| (r[6] as usize, r[5], [0, 1, 2, 3].map(|k| (r[1 + k] * f).clamp(0.0, lim[k]))))
                .collect()
        })
        .collect()
}

fn args(images: Vec<PathBuf>) -> detect::Args {
    detect::Args {
        images,
        detector: Some(golden("yolov5n_nc2.weights.safetensors")),
        size: Some("320x256".into()),
        ..Default::default()
    }
}

fn names(v: &[PathBuf]) -> Vec<String> {
    v.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect()
}

#[test]
fn wildcards_match_the_file_name() {
    for (p, n, want) in [
        ("*.png", "a.png", true),
        ("*.png", "a.png.txt", false),
        ("frame_??.png", "frame_07.png", true),
        ("frame_??.png", "frame_7.png", false),
        ("*", "", true),
        ("a*b*c", "axxbyyc", true),
        ("a*b*c", "axxbyy", false),
        ("*a", "banana", true),
        ("?", "", false),
    ] {
        assert_eq!(wildcard_match(p, n), want, "`{p}` vs `{n}`");
    }
}

#[test]
fn folders_and_patterns_expand_in_sorted_order() {
    let dir = scratch("detect-cli-expand");
    for f in ["b.png", "a.png", "c.JPG", "notes.txt", "a10.png"] {
        std::fs::write(dir.join(f), b"x").unwrap();
    }
    std::fs::create_dir_all(dir.join("sub.png")).unwrap();
    assert_eq!(names(&expand_images(std::slice::from_ref(&dir)).unwrap()), ["a.png", "a10.png", "b.png", "c.JPG"]);
    assert_eq!(names(&expand_images(&[dir.join("?.png")]).unwrap()), ["a.png", "b.png"]);
    // Arguments keep their order; each pattern is sorted within itself.
    let v = expand_images(&[dir.join("c.JPG"), dir.join("a*.png")]).unwrap();
    assert_eq!(names(&v), ["c.JPG", "a.png", "a10.png"]);
    assert_eq!(v[1], dir.join("a.png"));
    let e = expand_images(&[dir.join("z*.png")]).unwrap_err().to_string();
    assert!(e.contains("z*.png") && e.contains("matches no file"), "{e}");
    let e = expand_images(&[dir.join("s*").join("x.png")]).unwrap_err().to_string();
    assert!(e.contains("file name only"), "{e}");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = expand_images(&[empty]).unwrap_err().to_string();
    assert!(e.contains("no png, jpg, bmp or gif images"), "{e}");
    // A folder of pictures that are not pictures is refused before any GPU work.
    let e = detect::run(args(vec![dir.join("a*.png")])).unwrap_err().to_string();
    assert!(e.contains("a.png") && e.contains("cannot read image"), "{e}");
}

#[test]
fn bad_classes_and_labels_are_refused_before_the_gpu() {
    let dir = scratch("detect-cli-bad-classes");
    let img = dir.join("photo.png");
    image::RgbaImage::from_pixel(64, 64, image::Rgba([9, 9, 9, 255])).save(&img).unwrap();
    let mut a = args(vec![img.clone()]);
    a.classes = vec!["idle_trolley".into(), "bicycle".into()];
    let e = detect::run(a).unwrap_err().to_string();
    assert!(e.contains("unknown class `bicycle`") && e.contains("0 idle_trolley, 1 occupied_trolley"), "{e}");
    let mut a = args(vec![img.clone()]);
    a.classes = vec!["2".into()];
    let e = detect::run(a).unwrap_err().to_string();
    assert!(e.contains("class index 2 is out of range"), "{e}");
    // Two images of one stem would write one label file.
    std::fs::create_dir_all(dir.join("other")).unwrap();
    let twin = dir.join("other").join("photo.png");
    std::fs::copy(&img, &twin).unwrap();
    let mut a = args(vec![img.clone(), twin]);
    a.labels = Some(dir.join("labels"));
    let e = detect::run(a).unwrap_err().to_string();
    assert!(e.contains("would both write photo.txt"), "{e}");
    // An existing label file is refused without --force, before anything runs.
    std::fs::create_dir_all(dir.join("labels")).unwrap();
    std::fs::write(dir.join("labels").join("photo.txt"), "mine").unwrap();
    let mut a = args(vec![img.clone()]);
    a.labels = Some(dir.join("labels"));
    let e = detect::run(a).unwrap_err().to_string();
    assert!(e.contains("photo.txt already exists"), "{e}");
    assert_eq!(std::fs::read_to_string(dir.join("labels").join("photo.txt")).unwrap(), "mine");
}

#[test]
fn folder_input_writes_yolo_labels_and_filters_classes() {
    if gpu().is_none() {
        return;
    }
    let dir = scratch("detect-cli-labels");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let want = golden_images(&frames);
    let labels = dir.join("labels");
    let json = dir.join("det.json");
    let mut a = args(vec![frames.clone()]);
    a.labels = Some(labels.clone());
    a.save_conf = true;
    a.json = Some(json.clone());
    detect::run(a).unwrap();

    // One object per image, in sorted order.
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let imgs = doc["images"].as_array().unwrap();
    assert_eq!(imgs.len(), 2);
    assert!(imgs[0]["image"].as_str().unwrap().ends_with("img0.png"), "{}", imgs[0]["image"]);
    assert!(doc.get("kept_classes").is_none(), "no filter, no kept_classes");
    for (b, (name, w, h)) in [("img0", 320.0, 256.0), ("img1", 640.0, 512.0)].into_iter().enumerate() {
        let text = std::fs::read_to_string(labels.join(format!("{name}.txt"))).unwrap();
        let lines: Vec<Vec<f64>> =
            text.lines().map(|l| l.split(' ').map(|v| v.parse::<f64>().unwrap()).collect()).collect();
        assert_eq!(lines.len(), want[b].len(), "{name}: {text}");
        for (l, (class, conf, bx)) in lines.iter().zip(&want[b]) {
            assert_eq!(l.len(), 6, "class cx cy w h conf: {l:?}");
            assert_eq!(l[0] as usize, *class);
            assert!(l[1..].iter().all(|v| (0.0..=1.0).contains(v)), "{l:?}");
            let expect = [
                0.5 * (bx[0] + bx[2]) as f64 / w,
                0.5 * (bx[1] + bx[3]) as f64 / h,
                (bx[2] - bx[0]) as f64 / w,
                (bx[3] - bx[1]) as f64 / h,
                *conf as f64,
            ];
            for k in 0..5 {
                assert!((l[1 + k] - expect[k]).abs() < 1e-4, "{name}: {l:?} vs {expect:?}");
            }
        }
    }
    // A rerun does not overwrite the labels without --force, and writes nothing else first.
    let mut a = args(vec![frames.join("*.png")]);
    a.labels = Some(labels.clone());
    let e = detect::run(a).unwrap_err().to_string();
    assert!(e.contains("img0.txt already exists; pass --force"), "{e}");

    // --classes by name and by index: only those boxes are kept, labels without confidence.
    for filter in ["occupied_trolley", "1"] {
        let mut a = args(vec![frames.join("img?.png")]);
        a.labels = Some(labels.clone());
        a.force = true;
        a.classes = vec![filter.into()];
        a.json = Some(json.clone());
        detect::run(a).unwrap();
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(doc["kept_classes"], serde_json::json!([1]));
        for (b, name) in ["img0", "img1"].into_iter().enumerate() {
            let n = want[b].iter().filter(|d| d.0 == 1).count();
            assert!(n > 0 && n < want[b].len(), "the golden has both classes in {name}");
            let dets = doc["images"][b]["detections"].as_array().unwrap();
            assert_eq!(dets.len(), n, "{name}");
            assert!(dets.iter().all(|d| d["class"] == 1 && d["name"] == "occupied_trolley"));
            let text = std::fs::read_to_string(labels.join(format!("{name}.txt"))).unwrap();
            assert_eq!(text.lines().count(), n);
            assert!(text.lines().all(|l| l.starts_with("1 ") && l.split(' ').count() == 5), "{text}");
        }
    }
}

#[test]
fn defaults_are_the_bundled_detector_at_its_imgsz_without_redraws_off_a_terminal() {
    if gpu().is_none() {
        return;
    }
    let dir = scratch("detect-cli-defaults");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    golden_images(&frames);
    let json = dir.join("det.json");
    // Run from the repository root, where models/weights/ is; stderr is a pipe here.
    let out = Command::new(env!("CARGO_BIN_EXE_hpps"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["detect", "--batch", "1", "--json"])
        .arg(&json)
        .arg(&frames)
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains('\r'), "a progress redraw in a pipe: {stderr:?}");
    assert!(stdout.contains("img0.png (320x256)") && stdout.contains("img1.png (640x512)"), "{stdout}");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["detector"], "models/weights/detector.safetensors");
    let n = common::bundled_detector_size();
    assert_eq!(doc["input_size"], serde_json::json!([n, n]), "the bundled detector's imgsz");
    assert_eq!(doc["classes"], serde_json::json!(["idle_trolley", "occupied_trolley"]));
    assert_eq!(doc["images"].as_array().unwrap().len(), 2);
}
