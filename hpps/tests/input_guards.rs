//! Bad numbers in user files are clear errors, never silently wrong poses.
use hpps::geometry::GeometryParams;
use hpps::kpfile::{locate_file, KpFile};
use hpps::{CameraSetup, TrolleyModel};
use std::path::Path;

fn kp(json: &str) -> Result<KpFile, String> {
    KpFile::from_json_str(json, Path::new("kp.json")).map_err(|e| e.to_string())
}

#[test]
fn a_huge_yaw_is_refused() {
    let e = kp(r#"{"keypoints": [{"id": 0, "u": 300, "v": 300}], "yaw_deg": 1e300}"#).unwrap_err();
    assert!(e.contains("yaw_deg must be an angle in degrees within ±720"), "{e}");
    assert!(kp(r#"{"keypoints": [{"id": 0, "u": 300, "v": 300}], "yaw_deg": -350}"#).is_ok());
}

#[test]
fn a_keypoint_outside_the_image_is_refused() {
    let setup = CameraSetup::example();
    let f = kp(r#"{"keypoints": [{"id": 0, "u": 301.5, "v": 322}, {"id": 1, "u": 900, "v": 100}], "yaw_deg": 30}"#)
        .unwrap();
    let e = locate_file(&setup, &TrolleyModel::default(), &f, &GeometryParams::default()).unwrap_err().to_string();
    assert!(e.contains("keypoints[1]") && e.contains("(900, 100) lies outside the camera's 640x480 image"), "{e}");
}

#[test]
fn nan_thresholds_are_refused() {
    let setup = CameraSetup::example();
    let f = kp(r#"{"keypoints": [{"id": 0, "u": 301.5, "v": 322}], "yaw_deg": 30}"#).unwrap();
    for min_conf in [f64::NAN, -1.0] {
        let p = GeometryParams { min_conf, ..Default::default() };
        let e = locate_file(&setup, &TrolleyModel::default(), &f, &p).unwrap_err().to_string();
        assert!(e.contains("min_conf") && e.contains("in [0, 1]"), "{e}");
    }
}

#[test]
fn duplicate_keypoint_names_are_refused() {
    let mut m = TrolleyModel::default();
    m.keypoints[3].name = m.keypoints[1].name.clone();
    let e = TrolleyModel::from_toml_str(&m.to_toml_string(), Path::new("trolley.toml")).unwrap_err().to_string();
    assert!(e.contains("keypoints[3].name") && e.contains("front_right_wheel") && e.contains("keypoints[1]"), "{e}");
}

#[test]
fn a_zero_iteration_planner_names_iterations() {
    let p = hpps::planner::params::PlannerParams { iterations: 0, ..Default::default() };
    let e = p.validate().unwrap_err().to_string();
    assert!(e.contains("planner.iterations") && !e.contains("max_depth"), "{e}");
}
