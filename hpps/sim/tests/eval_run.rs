//! The localisation evaluation: HPPS gives a pose in every frame with a visible
//! keypoint; the occupied-trolley condition breaks EPnP but not HPPS; plots are written.
use glam::DVec3;
use hpps::Pose2;
use hpps_sim::eval::scene::{generate, Condition, Obstacle};
use hpps_sim::eval::{format_report, prepare_out_dir, run_all, run_sequence, stats, write_plots, EvalConfig};

#[test]
fn hpps_has_a_pose_whenever_a_keypoint_is_visible() {
    let cfg = EvalConfig::default();
    let results = run_all(&cfg);
    let report = format_report(&results, &cfg);
    println!("{report}");
    for r in &results {
        assert_eq!(r.hpps_pose_when_detected, r.frames_with_detection, "{:?}", r.sequence.condition);
        let xiao = stats(&r.sequence, &r.methods[0]);
        let hpps = stats(&r.sequence, &r.methods[1]);
        assert!(hpps.with_pose >= xiao.with_pose, "{:?}", r.sequence.condition);
        assert!(hpps.mean[0] < 0.3 && hpps.mean[1] < 0.3 && hpps.mean[2] < 0.2, "{:?}: {hpps:?}", r.sequence.condition);
    }
    let occ = &results[2];
    let xiao = stats(&occ.sequence, &occ.methods[0]);
    let hpps = stats(&occ.sequence, &occ.methods[1]);
    assert!(xiao.mean[0] + xiao.mean[1] > 3.0 * (hpps.mean[0] + hpps.mean[1]), "occupied trolley confuses EPnP");
    assert!(report.contains("Occluded by an occupied trolley") && report.contains("pixel sigma"));
}

#[test]
fn sequences_are_deterministic_and_occlusion_hides_keypoints() {
    let cfg = EvalConfig::default();
    let a = generate(Condition::StaticObstacles, &cfg.sequence);
    let b = generate(Condition::StaticObstacles, &cfg.sequence);
    assert_eq!(a.frames.len(), b.frames.len());
    assert!(a.frames.iter().zip(&b.frames).all(|(x, y)| x.hpps_kps == y.hpps_kps));
    let free = generate(Condition::NoOcclusion, &cfg.sequence);
    let vis = |s: &hpps_sim::eval::scene::Sequence| s.frames.iter().map(|f| f.visible).sum::<usize>();
    assert!(vis(&a) < vis(&free), "obstacles hide keypoints");
    let r = run_sequence(free, &cfg);
    assert_eq!(r.methods.len(), 3);
}

#[test]
fn obstacle_blocks_segments_through_it() {
    let o = Obstacle {
        pose: Pose2::new(2.0, 0.0, 0.5),
        half_x: 0.3,
        half_y: 0.3,
        height: 1.0,
    };
    let cam = DVec3::new(0.0, 0.0, 0.55);
    assert!(o.blocks(cam, DVec3::new(4.0, 0.0, 0.0), 0.02));
    assert!(!o.blocks(cam, DVec3::new(4.0, 0.0, 3.0), 0.02), "passes above");
    assert!(!o.blocks(cam, DVec3::new(4.0, 2.0, 0.0), 0.02), "passes beside");
    assert!(!o.blocks(cam, DVec3::new(1.0, 0.0, 0.0), 0.02), "ends before it");
}

#[test]
fn plots_are_written_and_not_overwritten() {
    let dir = std::env::temp_dir().join(format!("hpps-eval-plots-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    prepare_out_dir(&dir, false).unwrap();
    let mut cfg = EvalConfig::default();
    cfg.sequence.frames = 60;
    let results = run_all(&cfg);
    let paths = write_plots(&results, &dir, false).unwrap();
    assert_eq!(paths.len(), 3);
    for p in &paths {
        let img = image::open(p).unwrap();
        assert_eq!((img.width(), img.height()), (1280, 840));
    }
    assert!(prepare_out_dir(&dir, false).is_err(), "non-empty folder is refused");
    assert!(write_plots(&results, &dir, false).is_err(), "existing PNG is refused");
    assert!(write_plots(&results, &dir, true).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn world_frame_mmaf_beats_robot_frame_mmaf_while_driving() {
    use hpps_sim::eval::progressive::{format_approach, run_approach, APPROACH_MMAF};
    let cfg = EvalConfig::default();
    let mmaf = APPROACH_MMAF;
    let rows = run_approach(&cfg.sequence, &cfg.geometry, mmaf);
    println!("{}", format_approach(&rows, mmaf));
    assert_eq!(rows.len(), 3);
    for b in 0..rows[0].buckets.len() {
        assert!(rows[0].buckets[b].2 > 5, "frames in every range bucket");
        // The world-frame filter is better than filtering robot-frame poses, which lag.
        assert!(rows[2].buckets[b].0 < rows[1].buckets[b].0, "bucket {b}: {rows:?}");
    }
    // Close range is more accurate than far range for the filtered estimate.
    assert!(rows[2].buckets[2].0 < rows[2].buckets[0].0);
}
