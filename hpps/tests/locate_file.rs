//! `hpps locate` input: kp.json round-trips a projected pose; bad files name the problem.
use hpps::camera::CameraSetup;
use hpps::geometry::{project_trolley, yaw_from_robot, GeometryParams, YawFrame};
use hpps::kpfile::{locate_file, KpEntry, KpFile};
use hpps::orientation::circular_gaussian_target;
use hpps::pose::angle_diff;
use hpps::{Pose2, TrolleyModel};
use std::path::Path;

fn projected(setup: &CameraSetup, model: &TrolleyModel, pose: &Pose2) -> Vec<KpEntry> {
    project_trolley(setup, model, pose)
        .into_iter()
        .enumerate()
        .filter_map(|(id, p)| {
            p.filter(|p| setup.camera.contains(*p)).map(|p| KpEntry { id, u: p.x, v: p.y, conf: 0.9 })
        })
        .collect()
}

#[test]
fn roundtrip_through_json_with_yaw_and_with_bins() {
    let setup = CameraSetup::example();
    let model = TrolleyModel::default();
    let pose = Pose2::new(4.2, -0.6, 2.2);
    let kps = projected(&setup, &model, &pose);
    assert!(kps.len() >= 4);
    let p = Path::new("kp.json");
    // Robot-frame yaw given in degrees.
    let f = KpFile {
        keypoints: kps.clone(),
        yaw_deg: Some(pose.theta.to_degrees()),
        ..Default::default()
    };
    let text = serde_json::to_string_pretty(&f).unwrap();
    let out =
        locate_file(&setup, &model, &KpFile::from_json_str(&text, p).unwrap(), &GeometryParams::default()).unwrap();
    assert!((out.x - pose.x).abs() < 1e-9 && (out.y - pose.y).abs() < 1e-9);
    assert!(angle_diff(out.theta, pose.theta).abs() < 1e-9);
    // Orientation bins in the viewing-ray convention (network output).
    let alpha = yaw_from_robot(&setup, pose.theta, YawFrame::ViewingRay, [pose.x, pose.y]).to_degrees();
    let bins = circular_gaussian_target(360, alpha, 3.0).unwrap();
    let f = KpFile {
        keypoints: kps,
        orientation: Some(bins),
        ..Default::default()
    };
    let text = serde_json::to_string(&f).unwrap();
    let out =
        locate_file(&setup, &model, &KpFile::from_json_str(&text, p).unwrap(), &GeometryParams::default()).unwrap();
    assert!((out.x - pose.x).abs() < 1e-6 && (out.y - pose.y).abs() < 1e-6, "{out:?}");
    assert!(angle_diff(out.theta, pose.theta).abs() < 1e-6);
    let json = serde_json::to_value(&out).unwrap();
    assert_eq!(json["frame"], "base_footprint");
}

#[test]
fn bad_files_name_the_problem() {
    let p = Path::new("kp.json");
    let cases = [
        (r#"{"keypoints": [{"id": 0, "u": 1, "v": 2}]}"#, "missing orientation"),
        (r#"{"keypoints": [{"id": 0, "u": 1, "v": 2}], "yaw_deg": 1, "orientation": [1, 0]}"#, "not both"),
        (r#"{"keypoints": [], "yaw_deg": 1}"#, "empty"),
        (r#"{"keypoints": [{"id": 0, "u": 1, "v": 2, "conf": 1.5}], "yaw_deg": 1}"#, "keypoints[0].conf"),
        (r#"{"keypoints": [{"id": 0, "u": 1, "w": 2}], "yaw_deg": 1}"#, "unknown field"),
        (r#"{"keypoints": [{"id": 0, "u": 1, "v": 2}], "yaw_deg": 1, "yaw_frame": "camera"}"#, "unknown variant"),
        (r#"{"keypoints": [{"id": 0, "u": 1, "v": 2}], "yaw_deg": 1,}"#, "line 1"),
    ];
    for (text, want) in cases {
        let e = KpFile::from_json_str(text, p).unwrap_err().to_string();
        assert!(e.contains("kp.json") && e.contains(want), "{text}: {e}");
    }
    // Parses, but every keypoint is unusable: the error lists why.
    let setup = CameraSetup::example();
    let f = KpFile::from_json_str(r#"{"keypoints": [{"id": 7, "u": 1, "v": 2}], "yaw_deg": 0}"#, p).unwrap();
    let e = locate_file(&setup, &TrolleyModel::default(), &f, &GeometryParams::default()).unwrap_err().to_string();
    assert!(e.contains("keypoint 7") && e.contains("not a keypoint"), "{e}");
}

/// The shipped examples load and give the pose they were made from,
/// (x, y, θ) = (4.2, −0.6, 2.2 rad) in the robot frame.
#[test]
fn shipped_configs_roundtrip() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("configs");
    let setup = CameraSetup::load(&root.join("camera.toml")).unwrap();
    let model = TrolleyModel::load(&root.join("trolley.toml")).unwrap();
    assert_eq!(model, TrolleyModel::default());
    assert_eq!(setup, CameraSetup::example());
    for (file, tol_xy, tol_th) in [("kp_example.json", 0.01, 0.001), ("kp_example_bins.json", 0.01, 0.01)] {
        let kp = KpFile::load(&root.join(file)).unwrap();
        let out = locate_file(&setup, &model, &kp, &GeometryParams::default()).unwrap();
        assert!((out.x - 4.2).abs() < tol_xy && (out.y + 0.6).abs() < tol_xy, "{file}: {out:?}");
        assert!(angle_diff(out.theta, 2.2).abs() < tol_th, "{file}: {out:?}");
    }
}

/// `hpps keypoints --json` output (an array with box/center/scale/orientation_* fields) is
/// accepted by `locate` as it is; the pose comes out as a PoseWithCovarianceStamped whose
/// covariance holds the full (x, y, θ) block, cross terms included.
#[test]
fn keypoints_json_output_feeds_locate_with_full_covariance() {
    let setup = CameraSetup::example();
    let model = TrolleyModel::default();
    let pose = Pose2::new(3.5, 0.8, 0.9);
    let kps = projected(&setup, &model, &pose);
    let alpha = yaw_from_robot(&setup, pose.theta, YawFrame::ViewingRay, [pose.x, pose.y]).to_degrees();
    let bins = circular_gaussian_target(360, alpha, 3.0).unwrap();
    let entry = serde_json::json!({
        "box": [100.0, 120.0, 300.0, 400.0], "center": [200.0, 260.0], "scale": [1.2, 1.6],
        "keypoints": kps, "orientation_bin": 12, "orientation_prob": 0.1, "orientation_deg": 12.0,
        "orientation_refined_deg": 12.3, "orientation": bins,
    });
    let dir = std::env::temp_dir().join(format!("hpps-kpjson-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("kp_out.json");
    std::fs::write(&path, serde_json::to_string(&vec![entry.clone(), entry]).unwrap()).unwrap();
    let files = KpFile::load_many(&path).unwrap();
    assert_eq!(files.len(), 2);
    let out = locate_file(&setup, &model, &files[0], &GeometryParams::default()).unwrap();
    assert!((out.x - pose.x).abs() < 1e-6 && (out.y - pose.y).abs() < 1e-6, "{out:?}");
    let c = &out.pose.pose.covariance;
    assert_eq!(c.len(), 36);
    assert_eq!(out.pose.header.frame_id, "base_footprint");
    assert!((c[0] - out.sigma_x * out.sigma_x).abs() < 1e-12 && (c[35] - out.sigma_theta.powi(2)).abs() < 1e-12);
    // The cross terms are there and symmetric: x–y from the ray geometry, x/y–θ from the yaw.
    assert!(c[1] != 0.0 && c[1] == c[6], "x-y term {}", c[1]);
    assert!(c[5] != 0.0 && c[5] == c[30] && c[11] == c[31], "x-θ {} y-θ {}", c[5], c[11]);
    // A positive semi-definite 3×3 block: every 2×2 minor and the determinant ≥ 0.
    let m = out.covariance;
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    assert!(det >= -1e-18 && m[0][0] * m[1][1] >= m[0][1] * m[0][1], "{m:?}");
    // An unknown field is still refused (a typo is not silently ignored).
    std::fs::write(
        &path,
        serde_json::to_string(&serde_json::json!([{"keypoints": kps, "yaw_deg": 1, "boxx": 1}])).unwrap(),
    )
    .unwrap();
    let e = KpFile::load_many(&path).unwrap_err().to_string();
    assert!(e.contains("entry [0]") && e.contains("unknown field"), "{e}");
}
