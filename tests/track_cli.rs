//! `hpps track` with stamped frames and odometry: odometry is matched by time (interpolated at
//! each frame's stamp), poses come out as PoseWithCovarianceStamped in odom and base_footprint,
//! and a frame outside the odometry's time range is an error naming it.
mod common;

use hpps_cli::cmd::track::{run, Args};
use hpps_cli::hpps_sim::synth::{approach::ApproachSequence, scene::SynthConfig};
use std::io::Write;
use std::path::PathBuf;

#[test]
fn track_matches_odometry_by_time_and_reports_ros_poses() {
    if common::gpu().is_none() {
        return;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("track-odom");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("frames")).unwrap();
    let cfg = SynthConfig::default();
    let n = 3;
    let seq = ApproachSequence::new(&cfg, n, 7).unwrap();
    let mut stamps = std::fs::File::create(dir.join("frames/stamps.jsonl")).unwrap();
    for k in 0..n {
        let name = format!("{k:06}.png");
        seq.render(&cfg, k).image.save(dir.join("frames").join(&name)).unwrap();
        writeln!(stamps, "{}", serde_json::json!({"frame": name, "stamp": 100.0 + k as f64 * seq.dt})).unwrap();
    }
    // Odometry at twice the frame rate, offset by half a sample: every frame is interpolated.
    let mut odo = String::new();
    for i in 0..(2 * n + 1) {
        let t = 100.0 - 0.25 * seq.dt + i as f64 * 0.5 * seq.dt;
        let p = (t - 100.0) / seq.dt;
        let (k0, f) = (p.floor().clamp(0.0, (n - 2) as f64) as usize, 0.0);
        let a = seq.robot_poses[k0];
        let b = seq.robot_poses[k0 + 1];
        let f = f + (p - k0 as f64);
        odo.push_str(&format!(
            "{}\n",
            serde_json::json!({"stamp": t, "x": a.x + f * (b.x - a.x), "y": a.y + f * (b.y - a.y), "theta": a.theta + f * (b.theta - a.theta)})
        ));
    }
    std::fs::write(dir.join("odometry.jsonl"), &odo).unwrap();
    cfg.setup.save(&dir.join("camera.toml"), true).unwrap();
    let out = dir.join("poses.jsonl");
    let args = |odometry: PathBuf, out: PathBuf| Args {
        frames: dir.join("frames"),
        camera: dir.join("camera.toml"),
        trolley: None,
        odometry: Some(odometry),
        stamps: None,
        fps: 10.0,
        out: Some(out),
        force: true,
        scale_intrinsics: false,
        nets: Default::default(),
        device: Default::default(),
    };
    run(args(dir.join("odometry.jsonl"), out.clone())).expect("track runs");
    let lines: Vec<serde_json::Value> =
        std::fs::read_to_string(&out).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), n);
    assert_eq!(lines[1]["stamp"].as_f64().unwrap(), 100.0 + seq.dt);
    let with_tracks: Vec<&serde_json::Value> =
        lines.iter().flat_map(|l| l["trolleys"].as_array().unwrap().iter()).collect();
    assert!(!with_tracks.is_empty(), "the bundled networks found no trolley in {n} frames");
    for t in with_tracks {
        assert_eq!(t["odom"]["header"]["frame_id"], "odom");
        assert_eq!(t["base_footprint"]["header"]["frame_id"], "base_footprint");
        let cov = t["odom"]["pose"]["covariance"].as_array().unwrap();
        assert_eq!(cov.len(), 36);
        assert!(cov[0].as_f64().unwrap() > 0.0 && cov[35].as_f64().unwrap() > 0.0, "{t}");
        let q = &t["odom"]["pose"]["pose"]["orientation"];
        let norm: f64 = ["x", "y", "z", "w"].iter().map(|k| q[k].as_f64().unwrap().powi(2)).sum();
        assert!((norm - 1.0).abs() < 1e-9);
    }
    // Odometry that ends before the last frame: an error naming that frame.
    let short: String = odo.lines().take(2 * n - 2).map(|l| format!("{l}\n")).collect();
    std::fs::write(dir.join("short.jsonl"), short).unwrap();
    let e = run(args(dir.join("short.jsonl"), dir.join("short-out.jsonl"))).unwrap_err().to_string();
    assert!(e.contains(&format!("{:06}.png", n - 1)) && e.contains("outside the odometry"), "{e}");
}
