//! `hpps eval-dataset` on a small rendered folder with the bundled networks: the visible idle
//! trolleys are found and located, the tallies add up to the folder's labels, the JSON file is
//! written once and never overwritten without --force, and a bad folder is named.
mod common;

use hpps_cli::cmd::eval_dataset::{run, Args};
use hpps_cli::perception::NetworkArgs;
use hpps_sim::synth::load::load_dataset;
use hpps_sim::synth::{write_dataset, SynthConfig};
use std::path::{Path, PathBuf};

fn args(data: &Path, out: Option<PathBuf>) -> Args {
    Args {
        data: data.to_path_buf(),
        split: None,
        limit: None,
        out,
        force: false,
        json: false,
        nets: NetworkArgs::default(),
        device: Default::default(),
    }
}

#[test]
fn four_rendered_images_are_scored_against_their_labels() {
    if common::gpu().is_none() {
        return;
    }
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("eval-dataset-test");
    let _ = std::fs::remove_dir_all(&root);
    let data = root.join("data");
    // Seed 61: six idle trolleys, five of them more than 80 % visible, and two occupied ones.
    write_dataset(&SynthConfig::default(), &data, 4, 61, false, &mut |_, _| {}).unwrap();
    let labels = load_dataset(&data, None).unwrap();
    let idle: Vec<_> = labels.images.iter().flat_map(|im| &im.labels.trolleys).filter(|t| !t.occupied).collect();
    let occupied = labels.images.iter().flat_map(|im| &im.labels.trolleys).filter(|t| t.occupied).count();
    assert_eq!((idle.len(), occupied), (6, 2), "the scene the test was written for");

    let out = root.join("scores.json");
    run(args(&data, Some(out.clone()))).expect("eval-dataset runs");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).expect("JSON");
    assert_eq!(j["images"], 4);
    assert_eq!(
        j["detector_size"],
        common::bundled_detector_size(),
        "the bundled detector runs at the imgsz its weights record"
    );
    let p = &j["perception"];
    let det = p["detector"].as_array().unwrap();
    assert_eq!((det[0]["labelled"].as_u64(), det[1]["labelled"].as_u64()), (Some(6), Some(2)), "{det:?}");
    assert!(det[0]["map50"].as_f64().unwrap() > 0.5, "idle trolleys in plain view are found: {det:?}");
    let kp = p["keypoints"].as_array().unwrap();
    let evaluated: u64 = kp.iter().map(|b| b["frames"].as_u64().unwrap()).sum();
    assert_eq!(evaluated, 6, "every idle trolley is evaluated once: {kp:?}");
    let high = &kp[2];
    assert!(high["matched"].as_u64().unwrap() >= 4, "{high}");
    assert!(high["within_0.1_box"].as_f64().unwrap() > 0.8, "{high}");
    let rows = j["trolleys"].as_array().unwrap();
    assert_eq!(rows.len(), 6, "one row per idle trolley");
    let matched: u64 = kp.iter().map(|b| b["matched"].as_u64().unwrap()).sum();
    assert_eq!(rows.iter().filter(|r| r["matched"] == true).count() as u64, matched, "{rows:?}");
    // Each row lists its visible keypoints; over the rows they are the tables' keypoints and hits.
    let kps: Vec<&serde_json::Value> = rows.iter().filter_map(|r| r["keypoints"].as_array()).flatten().collect();
    assert_eq!(kps.len() as u64, kp.iter().map(|b| b["keypoints"].as_u64().unwrap()).sum::<u64>(), "{kps:?}");
    let hits = kps.iter().filter(|k| k["hit"] == true).count() as f64;
    let table_hits: f64 =
        kp.iter().filter_map(|b| Some(b["within_0.1_box"].as_f64()? * b["keypoints"].as_u64()? as f64)).sum();
    assert!((hits - table_hits).abs() < 1e-6, "{hits} hits in the rows, {table_hits} in the table");
    assert!(kps.iter().all(|k| k["truth"].as_array().is_some_and(|t| t.len() == 2)), "{kps:?}");
    // The visible joints the pose placed are the table's count of them.
    let by_pose = |hit: bool| kps.iter().filter(|k| k["placed_by_pose"] == true && k["hit"] == hit).count() as u64;
    let placed = &p["placed_by_pose"];
    assert_eq!(by_pose(true), placed["visible_within_0.1_box"].as_u64().unwrap(), "{placed}");
    assert_eq!(by_pose(false), placed["visible_farther"].as_u64().unwrap(), "{placed}");
    assert!(kps.iter().all(|k| k["placed_by_pose"].is_boolean()), "{kps:?}");
    let located_rows = rows.iter().filter(|r| r["position_error_m"].is_number()).count() as u64;
    let located_all: u64 = p["located"].as_array().unwrap().iter().map(|b| b["located"].as_u64().unwrap()).sum();
    assert_eq!(located_rows, located_all, "{rows:?}");
    let located = &p["located"][2];
    assert!(located["located"].as_u64().unwrap() >= 4, "{located}");
    assert!(located["position_median_m"].as_f64().unwrap() < 0.15, "{located}");
    assert!(located["yaw_mean_deg"].as_f64().unwrap() < 15.0, "{located}");

    // The results file is not replaced without --force, and is left as it was.
    let before = std::fs::read(&out).unwrap();
    let e = run(args(&data, Some(out.clone()))).expect_err("an existing --out needs --force").to_string();
    assert!(e.contains("scores.json"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), before);
    // Nor is any file of the folder, even with --force.
    let label_file = data.join("camera.toml");
    let e =
        run(Args { force: true, ..args(&data, Some(label_file.clone())) }).expect_err("--out on an input").to_string();
    assert!(e.contains("camera.toml"), "{e}");
    assert!(hpps::CameraSetup::load(&label_file).is_ok(), "camera.toml is left as it was");
}

#[test]
fn a_broken_folder_is_named_before_any_gpu_work() {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("eval-dataset-bad");
    let _ = std::fs::remove_dir_all(&root);
    let e = run(args(&root, None)).expect_err("no such folder").to_string();
    assert!(e.contains("camera.toml"), "{e}");
    write_dataset(&SynthConfig::default(), &root, 1, 3, false, &mut |_, _| {}).unwrap();
    let e = run(Args { split: Some("holdout".into()), ..args(&root, None) }).expect_err("bad split").to_string();
    assert!(e.contains("--split") && e.contains("holdout"), "{e}");
    let e = run(Args { split: Some("test".into()), ..args(&root, None) }).expect_err("image 0 is train").to_string();
    assert!(e.contains("no images"), "{e}");
    std::fs::write(root.join("annotations.json"), "{\"images\": [").unwrap();
    let e = run(args(&root, None)).expect_err("truncated JSON").to_string();
    assert!(e.contains("annotations.json"), "{e}");
}
