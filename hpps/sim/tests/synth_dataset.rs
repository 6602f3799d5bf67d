//! `write_dataset` output: YOLO lines parse and match the COCO file, boxes lie inside
//! the image, the same seed gives the same files, and a user's directory is never
//! written into without `force`.
use hpps_sim::synth::dataset::write_dataset;
use hpps_sim::synth::SynthConfig;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hpps-synth-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn yolo_and_coco_labels_agree_and_lie_inside_the_image() {
    let cfg = SynthConfig::default();
    let out = temp_dir("formats");
    let mut calls = 0;
    let sum = write_dataset(&cfg, &out, 12, 7, false, &mut |d, t| {
        calls += 1;
        assert_eq!((d, t), (calls, 12));
    })
    .unwrap();
    assert_eq!(sum.images, 12);
    let coco: Value = serde_json::from_str(&read(&out.join("annotations.json"))).unwrap();
    let anns = coco["annotations"].as_array().unwrap();
    assert_eq!(coco["images"].as_array().unwrap().len(), 12);
    assert_eq!(anns.len(), sum.trolleys);
    assert!(sum.trolleys > 0);
    let mut yolo_total = 0;
    for i in 0..12 {
        let text = read(&out.join(format!("labels/{i:06}.txt")));
        let mine: Vec<&Value> = anns.iter().filter(|a| a["image_id"] == i).collect();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), mine.len(), "image {i}: one YOLO line per COCO annotation");
        yolo_total += lines.len();
        for (line, ann) in lines.iter().zip(&mine) {
            let f: Vec<f64> = line.split(' ').map(|x| x.parse::<f64>().unwrap()).collect();
            assert_eq!(f.len(), 5, "{line}");
            assert_eq!(f[0] as i64 + 1, ann["category_id"].as_i64().unwrap(), "class 0 idle / 1 occupied");
            let (cx, cy, w, h) = (f[1], f[2], f[3], f[4]);
            assert!(w > 0.0 && h > 0.0);
            assert!(cx - w / 2.0 >= -1e-6 && cx + w / 2.0 <= 1.0 + 1e-6, "{line}");
            assert!(cy - h / 2.0 >= -1e-6 && cy + h / 2.0 <= 1.0 + 1e-6, "{line}");
            // Same box as the COCO bbox [x, y, w, h] in pixels.
            let b: Vec<f64> = ann["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert!((b[0] - (cx - w / 2.0) * 640.0).abs() < 1e-3 && (b[3] - h * 480.0).abs() < 1e-3);
            let k = ann["keypoints"].as_array().unwrap();
            assert_eq!(k.len(), 18);
            for t in k.chunks(3) {
                let v = t[2].as_i64().unwrap();
                assert!((0..=2).contains(&v));
                if v == 0 {
                    assert!(t[0] == 0 && t[1] == 0);
                } else {
                    let (x, y) = (t[0].as_f64().unwrap(), t[1].as_f64().unwrap());
                    assert!((0.0..=640.0).contains(&x) && (0.0..=480.0).contains(&y));
                }
            }
            let vf = ann["visible_fraction"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&vf));
        }
        assert!(out.join(format!("images/{i:06}.png")).is_file());
    }
    assert_eq!(yolo_total, sum.trolleys);
    let lists: usize =
        ["train", "val", "test"].iter().map(|s| read(&out.join(format!("{s}.txt"))).lines().count()).sum();
    assert_eq!(lists, 12);
    assert_eq!(read(&out.join("val.txt")).trim(), "./images/000008.png");
    hpps::CameraSetup::load(&out.join("camera.toml")).unwrap();
    hpps::TrolleyModel::load(&out.join("trolley.toml")).unwrap();
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn refuses_a_non_empty_directory_without_force_and_is_deterministic() {
    let cfg = SynthConfig::default();
    let out = temp_dir("force");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("mine.txt"), "user data").unwrap();
    let err = write_dataset(&cfg, &out, 2, 1, false, &mut |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("not empty") && err.contains("--force") && err.contains(&out.display().to_string()), "{err}");
    assert!(!out.join("images").exists(), "nothing written after refusing");
    write_dataset(&cfg, &out, 2, 1, true, &mut |_, _| {}).unwrap();
    assert_eq!(read(&out.join("mine.txt")), "user data", "unrelated files are left alone");
    let first = (read(&out.join("annotations.json")), std::fs::read(out.join("images/000001.png")).unwrap());
    write_dataset(&cfg, &out, 2, 1, true, &mut |_, _| {}).unwrap();
    let second = (read(&out.join("annotations.json")), std::fs::read(out.join("images/000001.png")).unwrap());
    assert!(first == second, "same seed, same files");
    let file = out.join("mine.txt");
    let err = write_dataset(&cfg, &file, 1, 1, true, &mut |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("not a directory"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn mount_jitter_varies_the_camera_and_labels_follow_it() {
    let cfg = SynthConfig { mount_jitter: 1.0, ..SynthConfig::default() };
    let out = temp_dir("jitter");
    write_dataset(&cfg, &out, 6, 3, false, &mut |_, _| {}).unwrap();
    let coco: Value = serde_json::from_str(&read(&out.join("annotations.json"))).unwrap();
    let images = coco["images"].as_array().unwrap();
    let heights: Vec<f64> = images.iter().map(|im| im["mount"]["height"].as_f64().unwrap()).collect();
    assert!(heights.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-3), "{heights:?}");
    assert!(heights.iter().all(|h| (0.55 * 0.7 - 1e-9..=0.55 * 1.3 + 1e-9).contains(h)));
    let mut checked = 0;
    for a in coco["annotations"].as_array().unwrap() {
        let im = &images[a["image_id"].as_u64().unwrap() as usize];
        let mount: hpps::CameraMount = serde_json::from_value(im["mount"].clone()).unwrap();
        let setup = hpps::CameraSetup { camera: cfg.setup.camera, mount };
        let pose: hpps::Pose2 = serde_json::from_value(a["pose_base"].clone()).unwrap();
        let k = a["keypoints_projected"].as_array().unwrap();
        for (i, kp) in k.iter().enumerate() {
            let p = setup.project_base(cfg.model.point_at(i, &pose).unwrap());
            if let Some(p) = p {
                // Files use pixel-edge coordinates: the project's plus 0.5.
                assert!((kp[0].as_f64().unwrap() - (p.x + 0.5)).abs() < 1e-6);
                assert!((kp[1].as_f64().unwrap() - (p.y + 0.5)).abs() < 1e-6);
                checked += 1;
            }
        }
    }
    assert!(checked > 0);
    let bad = SynthConfig { mount_jitter: 2.0, ..SynthConfig::default() };
    let err = write_dataset(&bad, &temp_dir("badjitter"), 1, 0, false, &mut |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("mount_jitter"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn close_range_trolleys_stand_at_docking_range_and_overflow_the_image() {
    let cfg = SynthConfig { close: 1.0, ..SynthConfig::default() };
    let out = temp_dir("close");
    write_dataset(&cfg, &out, 8, 5, false, &mut |_, _| {}).unwrap();
    let coco: Value = serde_json::from_str(&read(&out.join("annotations.json"))).unwrap();
    let anns = coco["annotations"].as_array().unwrap();
    let (mut near, mut clipped) = (0, 0);
    for a in anns {
        let pose: hpps::Pose2 = serde_json::from_value(a["pose_base"].clone()).unwrap();
        let d = pose.x.hypot(pose.y);
        // Trolleys in a row beside a close one may stand a little farther out.
        if d <= 2.5 + 1e-9 {
            assert!(d >= 0.8, "no trolley inside the robot: {d}");
            near += 1;
        }
        let b: Vec<f64> = a["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        if b[0] <= 0.5 || b[1] <= 0.5 || b[0] + b[2] >= 639.5 || b[1] + b[3] >= 479.5 {
            clipped += 1;
        }
    }
    assert!(near * 4 >= anns.len() * 3, "{near} of {} trolleys within 2.5 m", anns.len());
    assert!(clipped > 0, "some close trolleys overflow the image");
    let default: Value = serde_json::from_str(&read(&out.join("synth.json"))).unwrap();
    assert_eq!(default["close"], 1.0);
    let bad = SynthConfig { close: -0.1, ..SynthConfig::default() };
    let err = write_dataset(&bad, &temp_dir("badclose"), 1, 0, false, &mut |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("close"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}
