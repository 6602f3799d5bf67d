//! The demo's approach sequence: the robot closes in on the idle target, which people
//! hide at first, and ends facing its handle; the files hold one truth line per frame.
use hpps_sim::synth::approach::{write_sequence, ApproachSequence};
use hpps_sim::synth::SynthConfig;

#[test]
fn robot_approaches_the_idle_target_and_ends_behind_its_handle() {
    let cfg = SynthConfig::default();
    let seq = ApproachSequence::new(&cfg, 12, 2).unwrap();
    assert_eq!(seq.len(), 12);
    assert!(!seq.scene.trolleys[seq.target].occupied && seq.scene.trolleys[seq.distractor].occupied);
    let mut last = f64::INFINITY;
    let mut min_fraction: f64 = 1.0;
    let mut walker = Vec::new();
    for k in 0..seq.len() {
        let r = seq.render(&cfg, k);
        let t = &r.labels.trolleys[seq.target];
        let d = t.pose_base.x.hypot(t.pose_base.y);
        assert!(d <= last + 1e-9, "frame {k}: distance {d} grew from {last}");
        last = d;
        min_fraction = min_fraction.min(t.visible_fraction);
        assert!(t.visible_pixels > 0, "frame {k}: target out of sight");
        let (i, _) = seq.walker.unwrap();
        walker.push(seq.scene_at(k).people[i].y);
    }
    let end = seq.render(&cfg, seq.len() - 1);
    let t = &end.labels.trolleys[seq.target];
    let hx = cfg.model.body.length / 2.0;
    assert!((t.pose_base.x - (hx + 2.0)).abs() < 1e-6 && t.pose_base.y.abs() < 1e-6 && t.pose_base.theta.abs() < 1e-6);
    assert!(t.labelled && t.keypoints[4].visibility == 2 && t.keypoints[5].visibility == 2, "{:?}", t.keypoints);
    assert!(min_fraction < 0.8, "the chatting people should hide part of the target ({min_fraction})");
    assert!(walker.windows(2).all(|w| w[0] != w[1]), "the pedestrian walks");
    // The scripted path passes the chatting people without running into them.
    for p in &seq.robot_poses {
        for q in &seq.scene.people[..2] {
            let d = (p.x - q.x as f64).hypot(p.y - q.y as f64);
            assert!(d > 0.45, "robot at {p:?} within {d:.2} m of a person");
        }
    }
}

#[test]
fn sequence_files_have_one_truth_line_per_frame() {
    let cfg = SynthConfig::default();
    let out = std::env::temp_dir().join(format!("hpps-synth-test-{}-seq", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let seq = write_sequence(&cfg, &out, 3, 5, false, &mut |_, _| {}).unwrap();
    let text = std::fs::read_to_string(out.join("truth.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3);
    for (k, l) in lines.iter().enumerate() {
        assert_eq!(l["frame"], k);
        assert!(out.join(l["file_name"].as_str().unwrap()).is_file());
        assert_eq!(l["trolleys"].as_array().unwrap().len(), 2);
    }
    assert!(lines[2]["time"].as_f64().unwrap() > 0.0);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sequence.json")).unwrap()).unwrap();
    assert_eq!(meta["target_trolley"], seq.target);
    assert!(write_sequence(&cfg, &out, 3, 5, false, &mut |_, _| {}).is_err(), "refuses to overwrite");
    assert!(ApproachSequence::new(&cfg, 1, 0).is_err());
    let _ = std::fs::remove_dir_all(&out);
}
