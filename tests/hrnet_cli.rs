//! `hpps keypoints` end to end: a picture and boxes in, keypoints and orientation printed
//! and drawn; bad boxes and an existing output file are clear errors.
mod common;

use common::golden;

use hpps_cli::cmd::keypoints::{run, Args};
use hpps_cli::cmd::DeviceArgs;
use std::path::PathBuf;

fn picture(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let img = image::RgbaImage::from_fn(320, 240, |x, y| {
        image::Rgba([(x % 256) as u8, (y % 256) as u8, ((x * y) % 256) as u8, 255])
    });
    img.save(&p).unwrap();
    p
}

fn args(image: PathBuf, boxes: &[&str], annotate: Option<PathBuf>, force: bool) -> Args {
    Args {
        image,
        boxes: boxes.iter().map(|s| s.to_string()).collect(),
        keypoints: golden("mebow_small_b360.weights.safetensors"),
        orientation: None,
        input_size: "192x256".into(),
        annotate,
        force,
        json: false,
        device: DeviceArgs::default(),
    }
}

#[test]
fn keypoints_command_draws_keypoints_and_orientation() {
    if common::gpu().is_none() {
        return;
    }
    let src = picture("kp_cli_in.png");
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("kp_cli_out.png");
    let _ = std::fs::remove_file(&out);
    run(args(src.clone(), &["20,20,120,220", "150, 50, 300, 200"], Some(out.clone()), false)).unwrap();
    let a = image::open(&src).unwrap().to_rgba8();
    let b = image::open(&out).unwrap().to_rgba8();
    assert_eq!(a.dimensions(), b.dimensions());
    let changed = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
    assert!(changed > 500, "only {changed} pixels drawn");
    // The arrow colour is present: the orientation was drawn.
    assert!(b.pixels().any(|p| p.0 == [255, 220, 0, 255]));
    // Not overwritten without --force; overwritten with it.
    let e = run(args(src.clone(), &["20,20,120,220"], Some(out.clone()), false)).unwrap_err().to_string();
    assert!(e.contains("already exists"), "{e}");
    run(args(src, &["20,20,120,220"], Some(out), true)).unwrap();
}

#[test]
fn keypoints_command_rejects_bad_boxes_before_touching_the_gpu() {
    let src = picture("kp_cli_bad.png");
    for (b, want) in [
        ("10,10,10,50", "zero area"),
        ("400,10,500,50", "outside the 320x240 image"),
        ("300,200,330,239", "partly outside"),
        ("1,2,3", "four numbers"),
        ("1,2,x,4", "`x` is not a number"),
    ] {
        let e = run(args(src.clone(), &[b], None, false)).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("--box #1"), "{b}: {e}");
    }
    let mut a = args(src, &["1,2,30,40"], None, false);
    a.input_size = "192x".into();
    let e = run(a).unwrap_err().to_string();
    assert!(e.contains("--input-size `192x`") && e.contains("WxH (width x height"), "{e}");
}
