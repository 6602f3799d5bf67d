//! `hpps eval-pipeline` end to end on five rendered frames (one per localisation condition
//! and two of the approach) with the bundled trained networks: every section of the report
//! is written, and on the unoccluded frame the pipeline finds the idle trolley and locates it.
mod common;

use hpps_cli::cmd::eval_pipeline::{run, Args};
use hpps_cli::perception::NetworkArgs;
use std::path::PathBuf;

#[test]
fn five_frames_give_every_table_and_a_pose_on_the_clear_view() {
    if common::gpu().is_none() {
        return;
    }
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("eval-pipeline-test");
    let _ = std::fs::remove_dir_all(&out);
    let args = || Args {
        frames: 1,
        approach_frames: 2,
        seed: 101,
        stride: 1,
        out: out.clone(),
        force: false,
        json: false,
        noise: 0.015,
        nets: NetworkArgs::default(),
        device: Default::default(),
    };
    run(args()).expect("eval-pipeline runs");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("pipeline.json")).unwrap()).expect("JSON");
    assert_eq!(j["frames_run"], 5);
    let table = j["localization"].as_array().unwrap();
    assert_eq!(table.len(), 9, "3 conditions x (Xiao, HPPS, HPPS + MMAF)");
    let clear = table.iter().find(|r| r["condition"] == "no_occlusion" && r["method"] == "HPPS").unwrap();
    assert_eq!(clear["with_pose"], 1, "{clear}");
    assert!(clear["mean_abs_err"]["x_m"].as_f64().unwrap() < 1.0, "{clear}");
    assert_eq!(j["perception"]["detector"].as_array().unwrap().len(), 2);
    assert_eq!(j["perception"]["keypoints"].as_array().unwrap().len(), 3);
    assert!(j["approach"].as_array().is_some_and(|a| !a.is_empty()));
    // Frame by frame: the robot drives towards the trolley, so the distance falls.
    let frames = j["approach_per_frame"].as_array().expect("approach_per_frame");
    assert_eq!(frames.len(), 2, "{frames:?}");
    let d = |k: usize| frames[k]["distance_m"].as_f64().unwrap();
    assert!(d(1) < d(0) && d(1) > 0.0, "{frames:?}");
    assert_eq!(frames[1]["frame"], 1);
    for f in ["no_occlusion.png", "static_obstacles.png", "occupied_trolley.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let e = run(args()).expect_err("a non-empty output folder needs --force").to_string();
    assert!(e.contains("--force"), "{e}");
}
