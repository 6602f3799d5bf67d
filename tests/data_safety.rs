//! Nothing a user has is lost: every command checks its outputs before the slow part, never
//! writes over its own inputs, never removes a folder it did not write, and a failed run leaves
//! no truncated or empty file behind. Most refusals happen before the GPU is opened, so these
//! tests need no adapter; the ones that run a network say so.
mod common;

use common::{nets, scratch};
use hpps_cli::cmd;
use hpps_cli::perception::NetworkArgs;
use std::path::{Path, PathBuf};

fn missing_nets() -> NetworkArgs {
    NetworkArgs {
        detector: PathBuf::from("no/such/detector.safetensors"),
        ..nets()
    }
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn demo_never_removes_a_folder_it_did_not_write() {
    // A folder of the user's that happens to hold a `demo.json`: it used to be deleted whole.
    let dir = scratch("safety-demo-foreign");
    std::fs::write(dir.join("demo.json"), "{}").unwrap();
    std::fs::write(dir.join("thesis.tex"), "years of work").unwrap();
    let args = cmd::demo::Args {
        frames: 2,
        out: dir.clone(),
        nets: nets(),
        quiet: true,
        ..Default::default()
    };
    let e = cmd::demo::run(args).expect_err("must refuse").to_string();
    assert!(e.contains("not written by hpps demo") && e.contains("choose another --out"), "{e}");
    assert_eq!(std::fs::read_to_string(dir.join("thesis.tex")).unwrap(), "years of work");
    assert_eq!(files(&dir), vec!["demo.json", "thesis.tex"]);
}

#[test]
fn demo_checks_its_folder_before_loading_anything() {
    // A file where the folder should be is reported, not the missing weights behind it.
    let dir = scratch("safety-demo-file");
    let out = dir.join("out");
    std::fs::write(&out, "a file").unwrap();
    let args = cmd::demo::Args {
        frames: 2,
        out: out.clone(),
        nets: missing_nets(),
        quiet: true,
        ..Default::default()
    };
    let e = cmd::demo::run(args).expect_err("must refuse").to_string();
    assert!(e.contains("not a folder"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "a file");
}

#[test]
fn forward_refuses_to_write_over_its_input_or_weights_even_with_force() {
    let dir = scratch("safety-forward");
    let input = dir.join("in.safetensors");
    let weights = dir.join("w.safetensors");
    std::fs::write(&input, b"input tensors").unwrap();
    std::fs::write(&weights, b"weights").unwrap();
    for (output, what) in [(&input, "--input"), (&weights, "--weights")] {
        let args = cmd::forward::Args {
            model: "yolov5".into(),
            weights: weights.clone(),
            input: input.clone(),
            output: output.clone(),
            force: true,
            device: Default::default(),
        };
        let e = cmd::forward::run(args).expect_err("must refuse").to_string();
        assert!(e.contains(&format!("--output is the same file as {what}")), "{e}");
    }
    assert_eq!(std::fs::read(&input).unwrap(), b"input tensors");
    assert_eq!(std::fs::read(&weights).unwrap(), b"weights");
}

fn detect_args(images: Vec<PathBuf>, json: Option<PathBuf>, annotate: Option<PathBuf>) -> cmd::detect::Args {
    cmd::detect::Args {
        images,
        detector: Some(PathBuf::from("no/such/detector.safetensors")),
        json,
        annotate,
        size: Some("320".into()),
        force: true,
        ..Default::default()
    }
}

#[test]
fn detect_refuses_outputs_that_are_each_other_or_an_input() {
    let dir = scratch("safety-detect");
    let img = dir.join("photo.png");
    image::RgbaImage::from_pixel(40, 30, image::Rgba([10, 20, 30, 255])).save(&img).unwrap();
    let same = dir.join("result");
    let e = cmd::detect::run(detect_args(vec![img.clone()], Some(same.clone()), Some(same.clone())))
        .expect_err("must refuse")
        .to_string();
    assert!(e.contains("--annotate is the same file as --json"), "{e}");
    let e =
        cmd::detect::run(detect_args(vec![img.clone()], None, Some(img.clone()))).expect_err("must refuse").to_string();
    assert!(e.contains("same file as an input image"), "{e}");
    assert_eq!(files(&dir), vec!["photo.png"]);
    assert!(image::open(&img).is_ok(), "the input picture is intact");
}

/// A folder of rendered frames and the camera file that goes with them.
fn track_inputs(name: &str, frames: usize, size: Option<(u32, u32)>) -> PathBuf {
    use hpps_cli::hpps_sim::synth::{approach::ApproachSequence, scene::SynthConfig};
    let dir = scratch(&format!("safety-{name}"));
    std::fs::create_dir_all(dir.join("frames")).unwrap();
    let cfg = SynthConfig::default();
    let seq = ApproachSequence::new(&cfg, frames.max(2), 5).unwrap();
    for k in 0..frames {
        let mut img = seq.render(&cfg, k).image;
        if let Some((w, h)) = size {
            img = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
        }
        img.save(dir.join(format!("frames/{k:03}.png"))).unwrap();
    }
    cfg.setup.save(&dir.join("camera.toml"), true).unwrap();
    dir
}

fn track_args(dir: &Path, nets: NetworkArgs) -> cmd::track::Args {
    cmd::track::Args {
        frames: dir.join("frames"),
        camera: dir.join("camera.toml"),
        trolley: None,
        odometry: None,
        stamps: None,
        fps: 10.0,
        out: Some(dir.join("poses.jsonl")),
        force: false,
        scale_intrinsics: false,
        nets,
        device: Default::default(),
    }
}

#[test]
fn track_leaves_no_file_when_the_weights_are_bad() {
    let dir = track_inputs("track-weights", 1, None);
    let e = cmd::track::run(track_args(&dir, missing_nets())).expect_err("must fail").to_string();
    assert!(e.contains("no/such/detector.safetensors"), "{e}");
    // An empty poses.jsonl used to be left behind, and the rerun was then refused.
    assert!(!dir.join("poses.jsonl").exists());
    assert_eq!(files(&dir), vec!["camera.toml", "frames"]);
}

#[test]
fn track_refuses_frames_of_another_size_than_the_camera() {
    // 1280x960 frames with 640x480 intrinsics used to put the trolley metres off, silently.
    let dir = track_inputs("track-size", 1, Some((320, 240)));
    let e = cmd::track::run(track_args(&dir, nets())).expect_err("must refuse").to_string();
    assert!(e.contains("320x240") && e.contains("640x480") && e.contains("--scale-intrinsics"), "{e}");
    assert!(!dir.join("poses.jsonl").exists());
}

#[test]
fn track_names_a_non_numeric_odometry_field() {
    let dir = track_inputs("track-odometry", 1, None);
    std::fs::write(dir.join("odom.jsonl"), "{\"x\": 0, \"y\": 0, \"theta\": \"a\"}\n").unwrap();
    let args = cmd::track::Args {
        odometry: Some(dir.join("odom.jsonl")),
        ..track_args(&dir, missing_nets())
    };
    let e = cmd::track::run(args).expect_err("must fail").to_string();
    assert!(e.contains("odom.jsonl:1") && e.contains("`theta` must be a finite number, got \"a\""), "{e}");
}

#[test]
fn track_frame_failing_mid_run_leaves_nothing_and_says_so() {
    let Some(_) = common::gpu() else { return };
    let dir = track_inputs("track-midrun", 2, None);
    // A frame whose header is fine but whose pixels are cut off: it fails only when decoded.
    let good = std::fs::read(dir.join("frames/001.png")).unwrap();
    std::fs::write(dir.join("frames/001.png"), &good[..good.len() / 2]).unwrap();
    let e = cmd::track::run(track_args(&dir, nets())).expect_err("must fail").to_string();
    assert!(e.contains("001.png") && e.contains("nothing was written to"), "{e}");
    assert_eq!(files(&dir), vec!["camera.toml", "frames"]);
}

#[test]
fn images_are_recognised_by_content_and_folders_are_named() {
    let dir = scratch("safety-images");
    let png_named_jpg = dir.join("photo.jpg");
    let mut bytes = std::io::Cursor::new(vec![]);
    image::RgbaImage::from_pixel(7, 5, image::Rgba([1, 2, 3, 255]))
        .write_to(&mut bytes, image::ImageFormat::Png)
        .unwrap();
    std::fs::write(&png_named_jpg, bytes.into_inner()).unwrap();
    let img = hpps_cli::annotate::load_rgba(&png_named_jpg).expect("a PNG named .jpg decodes");
    assert_eq!((img.width(), img.height()), (7, 5));
    let e = hpps_cli::annotate::load_rgba(&dir).unwrap_err().to_string();
    assert!(e.contains("is a directory, not an image"), "{e}");
    let e = hpps_cli::runtime::Weights::open(&dir).err().unwrap().to_string();
    assert!(e.contains("is a directory, not a safetensors file"), "{e}");
}

#[test]
fn locate_refuses_a_nan_or_negative_min_conf() {
    for bad in [f64::NAN, -0.1, 1.5] {
        let args = cmd::locate::Args {
            camera: PathBuf::from("configs/camera.toml"),
            trolley: None,
            keypoints: PathBuf::from("configs/kp_example.json"),
            min_conf: bad,
            pixel_sigma: 1.5,
        };
        let e = cmd::locate::run(args).expect_err("must refuse").to_string();
        assert!(e.contains("--min-conf must be a number in [0, 1]"), "{bad}: {e}");
    }
}

#[test]
fn sim_plan_checks_every_output_before_the_runs() {
    let dir = scratch("safety-sim-plan");
    // A folder where summary.json should go: refused up front, also with --force.
    std::fs::create_dir_all(dir.join("summary.json")).unwrap();
    let args = cmd::sim_plan::Args {
        scenario: vec![PathBuf::from("scenarios/static-hall.toml")],
        runs: 1,
        seed: 0,
        planner: "both".into(),
        iterations: None,
        out: dir.clone(),
        force: true,
        verbose: false,
        perfect_tracking: false,
        no_guard: false,
        quiet: true,
    };
    let e = cmd::sim_plan::run(args).expect_err("must refuse").to_string();
    assert!(e.contains("summary.json") && e.contains("is a directory"), "{e}");
    assert_eq!(files(&dir), vec!["summary.json"], "no plot written before the refusal");
    let args = cmd::sim_plan::Args {
        scenario: vec![PathBuf::from("scenarios/static-hall.toml")],
        runs: 1,
        seed: 0,
        planner: "both".into(),
        iterations: Some(0),
        out: scratch("safety-sim-plan-iter"),
        force: false,
        verbose: false,
        perfect_tracking: false,
        no_guard: false,
        quiet: true,
    };
    let e = cmd::sim_plan::run(args).expect_err("must refuse").to_string();
    assert!(e.contains("--iterations must be at least 1"), "{e}");
}

#[test]
fn an_image_declaring_a_huge_size_is_refused_before_decoding() {
    // Found by the fuzzer: 290 bytes of GIF declaring 19456x6320 took 1.5 GB and over a minute.
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/image/gif_declares_123_megapixels.bin");
    let e = hpps_cli::annotate::load_rgba(&p).unwrap_err().to_string();
    assert!(e.contains("19456x6320") && e.contains("up to 64 megapixels"), "{e}");
}
