//! The main job end to end on a short sequence: rendered frames through the GPU networks,
//! geometry, filter and planner, with every output written; and `hpps track` on those frames.
//! Uses the golden (random-weight) networks so it needs no trained weights: the poses are
//! meaningless, the plumbing is what is tested.
mod common;

use common::{golden, nets};

use hpps_cli::cmd::demo::{run, Args};
use hpps_cli::perception::NetworkArgs;
use std::path::PathBuf;

#[test]
fn demo_writes_frames_animation_plots_and_refuses_foreign_folders() {
    if common::gpu().is_none() {
        return;
    }
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("demo-test");
    let _ = std::fs::remove_dir_all(&out);
    let args = |out: &PathBuf| Args {
        frames: 3,
        out: out.clone(),
        nets: nets(),
        quiet: true,
        ..Args::default()
    };
    run(args(&out)).expect("demo runs");
    for f in ["frames/0000.png", "frames/0002.png", "approach.gif", "pose.png", "demo.json", ".hpps-outputs"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // The camera frame (640 × 480) beside a 480 × 480 top-down view.
    let frame = image::open(out.join("frames/0001.png")).expect("a PNG").to_rgb8();
    assert_eq!((frame.width(), frame.height()), (640 + 480, 480));
    // Three perception steps of the closed loop ran and were summarised.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).unwrap()).unwrap();
    assert_eq!(summary["frames"], 3, "{summary}");
    assert!(summary["time_s"].as_f64().unwrap() > 0.0 && summary["outcome"].is_string(), "{summary}");
    // A rerun replaces its own output...
    run(args(&out)).expect("rerun over a previous demo output");
    // ...but never a folder it did not write.
    let foreign = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("demo-foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
    let e = run(args(&foreign)).expect_err("must refuse").to_string();
    assert!(e.contains("not written by hpps demo"), "{e}");
    assert_eq!(std::fs::read_to_string(foreign.join("notes.txt")).unwrap(), "mine");
}

#[test]
fn demo_without_weights_says_where_they_should_be() {
    let args = Args {
        frames: 2,
        out: PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("demo-noweights"),
        nets: NetworkArgs {
            detector: PathBuf::from("no/such/detector.safetensors"),
            ..nets()
        },
        quiet: true,
        ..Args::default()
    };
    if common::gpu().is_none() {
        return;
    }
    let e = run(args).expect_err("must fail").to_string();
    assert!(e.contains("no/such/detector.safetensors") && e.contains("weights not found"), "{e}");
}

#[test]
fn track_writes_one_json_line_per_frame() {
    if common::gpu().is_none() {
        return;
    }
    use hpps_cli::hpps_sim::synth::scene::SynthConfig;
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("track-test");
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = SynthConfig::default();
    // As a user would: `hpps synth --approach` writes frames, camera.toml and the odometry.
    hpps_cli::hpps_sim::synth::approach::write_sequence(&cfg, &dir, 3, 5, false, &mut |_, _| {}).unwrap();
    std::fs::write(dir.join("frames/readme.txt"), "not an image").unwrap();
    let out = dir.join("poses.jsonl");
    let args = || hpps_cli::cmd::track::Args {
        frames: dir.join("frames"),
        camera: dir.join("camera.toml"),
        trolley: None,
        odometry: Some(dir.join("odometry.jsonl")),
        stamps: None,
        fps: 10.0,
        out: Some(out.clone()),
        force: false,
        scale_intrinsics: false,
        nets: nets(),
        device: Default::default(),
    };
    hpps_cli::cmd::track::run(args()).expect("track runs");
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect();
    assert_eq!(lines.len(), 3, "one line per image, the .txt skipped");
    assert_eq!(lines[0]["frame"], "000000.png");
    assert!(lines[2]["trolleys"].is_array());
    let e = hpps_cli::cmd::track::run(args()).expect_err("existing output").to_string();
    assert!(e.contains("already exists"), "{e}");
}

#[test]
fn demo_json_prints_one_line_per_perception_step_then_the_summary() {
    if common::gpu().is_none() {
        return;
    }
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("demo-json");
    let _ = std::fs::remove_dir_all(&out);
    let g = |f: &str| golden(f).display().to_string();
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_hpps"))
        .args(["demo", "--frames", "2", "--json", "--size", "256", "--detector"])
        .arg(g("yolov5n_nc2.weights.safetensors"))
        .args(["--keypoints", &g("mebow_small_b360.weights.safetensors")])
        .args(["--orientation", &g("mebow_small_b360.weights.safetensors")])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&run.stdout), String::from_utf8_lossy(&run.stderr));
    assert!(run.status.success(), "{stderr}");
    // stdout is JSON lines and nothing else: two perception steps and the summary.
    let lines: Vec<serde_json::Value> =
        stdout.lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: `{l}`"))).collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    let mut t_prev = -1.0;
    for (k, f) in lines[..2].iter().enumerate() {
        assert_eq!(f["type"], "frame", "{f}");
        assert_eq!(f["frame"], k, "{f}");
        let t = f["t_s"].as_f64().unwrap();
        assert!(t > t_prev && t >= 0.0, "simulated time runs forward from 0: {f}");
        t_prev = t;
        assert!(f["compute_ms"].as_f64().unwrap() > 0.0, "{f}");
        assert!(f["detections"].is_u64() && f["planner"].is_string(), "{f}");
        assert!(f["truth"]["x"].as_f64().unwrap().is_finite() && f["robot"]["theta"].is_f64(), "{f}");
        // An estimate and its errors come together or not at all.
        assert_eq!(f["estimate"].is_null(), f["position_error_m"].is_null(), "{f}");
    }
    let s = &lines[2];
    assert_eq!(s["type"], "summary", "{s}");
    assert_eq!(s["frames"], 2, "{s}");
    assert!(s["outcome"].is_string() && s["time_s"].as_f64().unwrap() >= t_prev, "{s}");
    // The summary is the one in demo.json; the "wrote ..." lines went to stderr.
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).unwrap()).unwrap();
    assert_eq!(file["frames"], s["frames"]);
    assert_eq!(file["time_s"], s["time_s"]);
    assert!(stderr.contains("wrote ") && !stdout.contains("wrote "), "{stderr}");
}
