//! Labels of the synthetic renderer agree with its own pixels and with the project's
//! camera geometry.
use glam::DVec3;
use hpps::{CameraMount, Pose2};
use hpps_sim::synth::labels::depth_tolerance;
use hpps_sim::synth::{
    render, trolley_id, Rendered, Scene, SynthConfig, VisibilityLevel, KP_OCCLUDED, KP_OUTSIDE, KP_VISIBLE,
};

fn one_trolley(x: f64, y: f64, yaw: f64) -> Scene {
    let mut s = Scene::empty(11);
    s.add_trolley(Pose2::new(x, y, yaw), false, 5);
    s
}

fn id_at(r: &Rendered, u: f64, v: f64) -> u16 {
    let w = r.labels.width as usize;
    r.ids[v.round() as usize * w + u.round() as usize]
}

/// Whether a pixel of trolley `id` at or behind depth `d` lies within one pixel of (u, v).
fn near_own_pixel(r: &Rendered, id: u16, u: f64, v: f64, d: f64) -> bool {
    let (w, h) = (r.labels.width as i64, r.labels.height as i64);
    for j in v.round() as i64 - 1..=v.round() as i64 + 1 {
        for i in u.round() as i64 - 1..=u.round() as i64 + 1 {
            if i >= 0 && j >= 0 && i < w && j < h {
                let k = (j * w + i) as usize;
                if r.ids[k] == id && r.depth[k] as f64 >= d - depth_tolerance(d) {
                    return true;
                }
            }
        }
    }
    false
}

#[test]
fn unoccluded_trolley_keypoints_land_on_its_pixels() {
    let cfg = SynthConfig::default();
    // Handle towards the robot, 3 m ahead: handle ends and rear wheels face the camera.
    let r = render(&cfg, &one_trolley(3.0, 0.0, 0.0), &Pose2::IDENTITY);
    let t = &r.labels.trolleys[0];
    for k in [2, 3, 4, 5] {
        assert_eq!(t.keypoints[k].visibility, KP_VISIBLE, "keypoint {k} {:?}", t.keypoints[k]);
    }
    for k in [4, 5] {
        let kp = &t.keypoints[k];
        assert_eq!(id_at(&r, kp.u, kp.v), trolley_id(0), "handle end {k} must be drawn exactly where it projects");
    }
    for k in [2, 3] {
        let kp = &t.keypoints[k];
        assert!(near_own_pixel(&r, trolley_id(0), kp.u, kp.v, kp.depth), "wheel contact {k}");
    }
    assert!(t.visible_fraction > 0.99, "nothing hides it: {}", t.visible_fraction);
    assert_eq!(t.visibility_level, VisibilityLevel::High);
    assert!(t.labelled && !t.occupied);
    let (bv, bf) = (t.bbox_visible.unwrap(), t.bbox_full.unwrap());
    for i in 0..4 {
        assert!((bv[i] - bf[i]).abs() < 1e-9, "visible and full boxes agree when unoccluded: {bv:?} {bf:?}");
    }
    // The handle bar (centre at 1.01 m, radius 2 cm, ~4.7 px at 2.6 m) is the box top.
    let top = t.keypoints[4].v.min(t.keypoints[5].v);
    assert!(bv[1] < top && top - bv[1] < 7.0, "box top {} vs handle {}", bv[1], top);
    // The pose label is the placed pose seen from the robot at the origin.
    assert!((t.pose_base.x - 3.0).abs() < 1e-9 && t.pose_base.y.abs() < 1e-9);
}

#[test]
fn person_in_front_occludes_the_handle_keypoint() {
    let cfg = SynthConfig::default();
    let clear = render(&cfg, &one_trolley(4.0, 0.2, 0.3), &Pose2::IDENTITY);
    let kp = cfg.model.point_at(4, &Pose2::new(4.0, 0.2, 0.3)).unwrap();
    let mut scene = one_trolley(4.0, 0.2, 0.3);
    // On the ground below the line of sight to the left handle end, halfway there.
    let cam = cfg.setup.mount.position();
    let mid = cam + (kp - cam) * 0.5;
    let person = scene.add_person(mid.x as f32, mid.y as f32, 1.0, 3);
    let hidden = render(&cfg, &scene, &Pose2::IDENTITY);
    let (tc, th) = (&clear.labels.trolleys[0], &hidden.labels.trolleys[0]);
    assert_eq!(tc.keypoints[4].visibility, KP_VISIBLE);
    assert_eq!(th.keypoints[4].visibility, KP_OCCLUDED);
    assert_eq!(id_at(&hidden, th.keypoints[4].u, th.keypoints[4].v), 2000 + person as u16);
    assert!(th.visible_fraction < tc.visible_fraction - 0.05, "{} vs {}", th.visible_fraction, tc.visible_fraction);
    assert_eq!(th.full_pixels, tc.full_pixels, "the unoccluded coverage does not depend on occluders");
    assert_eq!(th.keypoints[4].u, tc.keypoints[4].u);
}

#[test]
fn trolley_cut_by_the_image_border_has_a_full_box_beyond_it() {
    let cfg = SynthConfig::default();
    // Far to the left at 2.5 m: partly outside the 640 px image.
    let r = render(&cfg, &one_trolley(2.5, 1.45, 1.2), &Pose2::IDENTITY);
    let t = &r.labels.trolleys[0];
    let (bv, bf) = (t.bbox_visible.unwrap(), t.bbox_full.unwrap());
    assert!(bf[0] < -0.5, "full box reaches past the left edge: {bf:?}");
    assert!((bv[0] + 0.5).abs() < 1e-9, "visible box stops at the edge: {bv:?}");
    assert!(t.visible_fraction < 0.95 && t.visible_fraction > 0.0);
    assert!(t.keypoints.iter().any(|k| k.visibility == KP_OUTSIDE));
    for k in t.keypoints.iter().filter(|k| k.visibility == KP_OUTSIDE) {
        assert!(k.u < -0.5 || k.v < -0.5 || k.v > 479.5, "{k:?}");
    }
}

#[test]
fn renderer_view_matches_the_camera_setup() {
    let mut cfg = SynthConfig::default();
    cfg.setup.mount = CameraMount {
        height: 0.7,
        pitch: 0.15,
        roll: 0.04,
        yaw: -0.1,
        x: 0.2,
        y: -0.05,
    };
    for robot in [Pose2::IDENTITY, Pose2::new(2.0, -1.0, 0.7), Pose2::new(-3.0, 4.0, -2.5)] {
        let view = cfg.view(&robot);
        for p in [DVec3::new(3.0, 0.5, 0.0), DVec3::new(5.0, -1.0, 1.01), DVec3::new(1.0, 2.0, 0.3)] {
            // World point to the robot base frame by hand, then the project's camera.
            let b = robot.inverse_transform_point([p.x, p.y]);
            let expect = cfg.setup.project_base(DVec3::new(b[0], b[1], p.z));
            let got = view.project(p).map(|(uv, _)| uv);
            match (expect, got) {
                (Some(e), Some(g)) => assert!((e.x - g[0]).abs() < 1e-9 && (e.y - g[1]).abs() < 1e-9, "{e:?} vs {g:?}"),
                (None, None) => {}
                other => panic!("disagree on being in front: {other:?}"),
            }
        }
    }
}

#[test]
fn random_scene_visibility_flags_agree_with_the_id_buffer() {
    let cfg = SynthConfig::default();
    let (w, h) = (cfg.setup.camera.width as usize, cfg.setup.camera.height as usize);
    let mut flags = [0usize; 3];
    let mut levels = [0usize; 3];
    for seed in 0..24 {
        let r = render(&cfg, &Scene::random(&cfg, seed), &Pose2::IDENTITY);
        for t in &r.labels.trolleys {
            let id = trolley_id(t.index);
            for k in &t.keypoints {
                flags[k.visibility as usize] += 1;
                let inside =
                    k.u >= -0.5 && k.v >= -0.5 && k.u <= w as f64 - 0.5 && k.v <= h as f64 - 0.5 && k.depth > 0.0;
                match k.visibility {
                    KP_OUTSIDE => assert!(!inside, "seed {seed}: {k:?} is inside the image"),
                    KP_VISIBLE => assert!(inside && near_own_pixel(&r, id, k.u, k.v, k.depth), "seed {seed}: {k:?}"),
                    _ => assert!(inside && !near_own_pixel(&r, id, k.u, k.v, k.depth), "seed {seed}: {k:?}"),
                }
            }
            // Visible pixel count and box come from the id buffer.
            let own: Vec<usize> = (0..w * h).filter(|&i| r.ids[i] == id).collect();
            assert_eq!(own.len() as u64, t.visible_pixels);
            if let Some(b) = t.bbox_visible {
                assert!(b[0] >= -0.5 && b[1] >= -0.5 && b[2] <= w as f64 - 0.5 && b[3] <= h as f64 - 0.5);
                for &i in &own {
                    let (x, y) = ((i % w) as f64, (i / w) as f64);
                    assert!(x > b[0] && x < b[2] && y > b[1] && y < b[3]);
                }
                let f = t.bbox_full.unwrap();
                assert!(f[0] <= b[0] && f[1] <= b[1] && f[2] >= b[2] && f[3] >= b[3], "full box contains visible box");
            }
            assert!(t.visible_pixels <= t.full_pixels);
            if t.labelled {
                levels[match t.visibility_level {
                    VisibilityLevel::Low => 0,
                    VisibilityLevel::Medium => 1,
                    VisibilityLevel::High => 2,
                }] += 1;
            }
        }
    }
    // The sampler must produce occlusion on purpose: every level and flag occurs.
    assert!(flags.iter().all(|&n| n > 0), "keypoint flags {flags:?}");
    assert!(levels.iter().all(|&n| n > 0), "visibility levels {levels:?}");
}

#[test]
fn same_seed_same_image_and_labels() {
    let cfg = SynthConfig::default();
    let a = render(&cfg, &Scene::random(&cfg, 42), &Pose2::IDENTITY);
    let b = render(&cfg, &Scene::random(&cfg, 42), &Pose2::IDENTITY);
    let c = render(&cfg, &Scene::random(&cfg, 43), &Pose2::IDENTITY);
    assert_eq!(a.image.as_raw(), b.image.as_raw());
    assert_eq!(a.labels, b.labels);
    assert_ne!(a.image.as_raw(), c.image.as_raw());
}

#[test]
fn relative_yaw_label_converts_back_to_the_robot_frame_yaw() {
    use hpps::geometry::{yaw_to_robot, YawFrame, YawInput};
    let mut cfg = SynthConfig::default();
    cfg.setup.mount.x = 0.25;
    cfg.setup.mount.y = -0.1;
    let r = render(&cfg, &one_trolley(4.0, 1.0, 2.0), &Pose2::new(0.5, -0.3, 0.2));
    let t = &r.labels.trolleys[0];
    let back = yaw_to_robot(
        &cfg.setup,
        &YawInput { yaw: t.yaw_relative, sigma: 0.1, frame: YawFrame::ViewingRay },
        [t.pose_base.x, t.pose_base.y],
    );
    assert!(hpps::pose::angle_diff(back, t.pose_base.theta).abs() < 1e-9);
    // The world pose seen from the robot: 2.0 − 0.2 rad.
    assert!((t.pose_base.theta - 1.8).abs() < 1e-9);
}

#[test]
fn paper_categories_follow_the_labelled_trolleys() {
    let cfg = SynthConfig::default();
    let one = render(&cfg, &one_trolley(3.5, 0.0, 0.4), &Pose2::IDENTITY);
    assert_eq!(one.labels.paper_categories(), vec!["visibility_gt80", "count_1", "class_idle"]);
    let mut two = one_trolley(3.5, -0.6, 0.4);
    two.add_trolley(Pose2::new(4.5, 0.9, -0.3), false, 8);
    let r = render(&cfg, &two, &Pose2::IDENTITY);
    assert!(r.labels.trolleys.iter().all(|t| t.visible_fraction >= hpps_sim::synth::labels::UNOCCLUDED));
    assert_eq!(r.labels.paper_categories(), vec!["count_2"]);
    let mut occ = Scene::empty(11);
    occ.add_trolley(Pose2::new(3.5, 0.0, 0.4), true, 5);
    let r = render(&cfg, &occ, &Pose2::IDENTITY);
    // Its luggage is part of it, so alone it is fully visible.
    assert!(r.labels.trolleys[0].visible_fraction > 0.99);
    assert_eq!(r.labels.paper_categories(), vec!["class_occupied"]);
}
