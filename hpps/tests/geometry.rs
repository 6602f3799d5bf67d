//! Keypoint geometry: project a trolley at random poses and recover it exactly,
//! from every single keypoint and every subset; guards fire on degenerate geometry.
use glam::DVec2;
use hpps::camera::{Camera, CameraMount, CameraSetup};
use hpps::geometry::{
    locate, project_trolley, yaw_from_robot, GeometryParams, KeypointObs, Rejection, YawFrame, YawInput,
};
use hpps::rng::Rng;
use hpps::{Pose2, TrolleyModel};

fn rigs() -> Vec<CameraSetup> {
    vec![
        CameraSetup::example(),
        CameraSetup {
            camera: Camera::d435_640x480(),
            mount: CameraMount::new(1.4, 0.0),
        },
        CameraSetup {
            camera: Camera {
                fx: 900.0,
                fy: 880.0,
                cx: 650.0,
                cy: 350.0,
                width: 1280,
                height: 720,
            },
            mount: CameraMount {
                height: 0.8,
                pitch: 0.25,
                roll: 0.03,
                yaw: 0.2,
                x: 0.3,
                y: -0.1,
            },
        },
    ]
}

/// A random trolley pose in front of the camera, with all keypoints in front of it.
fn random_visible_pose(rng: &mut Rng, setup: &CameraSetup, model: &TrolleyModel) -> (Pose2, Vec<DVec2>) {
    loop {
        let r = rng.range(1.5, 8.0);
        let b = setup.mount.yaw + rng.range(-0.4, 0.4);
        let pose = Pose2::new(
            setup.mount.x + r * b.cos(),
            setup.mount.y + r * b.sin(),
            rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        );
        let px = project_trolley(setup, model, &pose);
        if px.iter().all(|p| p.is_some()) {
            return (pose, px.into_iter().flatten().collect());
        }
    }
}

fn assert_pose(got: &Pose2, want: &Pose2, tol: f64, what: &str) {
    assert!(
        (got.x - want.x).abs() < tol
            && (got.y - want.y).abs() < tol
            && hpps::pose::angle_diff(got.theta, want.theta).abs() < tol,
        "{what}: got {got:?}, want {want:?}"
    );
}

#[test]
fn recovers_pose_from_every_subset_without_noise() {
    let model = TrolleyModel::default();
    let params = GeometryParams::default();
    let mut rng = Rng::new(11);
    for setup in rigs() {
        for _ in 0..30 {
            let (pose, px) = random_visible_pose(&mut rng, &setup, &model);
            let yaw = YawInput { yaw: pose.theta, sigma: 0.05, frame: YawFrame::Robot };
            for mask in 1u32..(1 << model.len()) {
                let kps: Vec<KeypointObs> = (0..model.len())
                    .filter(|i| mask & (1 << i) != 0)
                    .map(|i| KeypointObs::new(i, px[i].x, px[i].y, 0.5 + 0.05 * i as f64))
                    .collect();
                let res = locate(&setup, &model, &kps, &yaw, &params);
                assert!(res.rejections().is_empty(), "mask {mask:b}: {:?}", res.rejections());
                let est = res.estimate.expect("a pose from any non-empty subset");
                assert_pose(&est.pose, &pose, 1e-9, &format!("mask {mask:b}"));
                assert!(est.spread < 1e-9);
                assert_eq!(est.used.len(), mask.count_ones() as usize);
            }
        }
    }
}

#[test]
fn viewing_ray_yaw_converts_to_robot_frame() {
    let model = TrolleyModel::default();
    let params = GeometryParams::default();
    let mut rng = Rng::new(5);
    for setup in rigs() {
        for _ in 0..50 {
            let (pose, px) = random_visible_pose(&mut rng, &setup, &model);
            for frame in [YawFrame::ViewingRay, YawFrame::OpticalAxis] {
                let alpha = yaw_from_robot(&setup, pose.theta, frame, [pose.x, pose.y]);
                let yaw = YawInput { yaw: alpha, sigma: 0.05, frame };
                // A single keypoint (the far handle end) is enough.
                for (i, p) in px.iter().enumerate().take(model.len()) {
                    let kps = [KeypointObs::new(i, p.x, p.y, 0.9)];
                    let est = locate(&setup, &model, &kps, &yaw, &params).estimate.unwrap();
                    assert_pose(&est.pose, &pose, 1e-9, &format!("{frame:?} keypoint {i}"));
                }
            }
        }
    }
}

#[test]
fn uncertainty_grows_with_range_and_noise_matches_it() {
    let setup = CameraSetup::example();
    let model = TrolleyModel::default();
    let params = GeometryParams { pixel_sigma: 1.0, ..Default::default() };
    let yaw_of = |p: &Pose2| YawInput { yaw: p.theta, sigma: 0.0, frame: YawFrame::Robot };
    let sig = |d: f64| {
        let pose = Pose2::new(d, 0.0, 0.3);
        let px = project_trolley(&setup, &model, &pose);
        let kps = [KeypointObs::new(0, px[0].unwrap().x, px[0].unwrap().y, 1.0)];
        locate(&setup, &model, &kps, &yaw_of(&pose), &params).estimate.unwrap().sigma_x()
    };
    let (s2, s6) = (sig(2.0), sig(6.0));
    assert!(s6 > 5.0 * s2, "floor-point depth error should grow ~ d²: {s2} vs {s6}");
    // Monte-Carlo check of the predicted σx for one floor keypoint at 5 m.
    let pose = Pose2::new(5.0, 0.4, 0.3);
    let p0 = project_trolley(&setup, &model, &pose)[0].unwrap();
    let mut rng = Rng::new(3);
    let xs: Vec<f64> = (0..4000)
        .map(|_| {
            let kp = [KeypointObs::new(0, p0.x + rng.normal(), p0.y + rng.normal(), 1.0)];
            locate(&setup, &model, &kp, &yaw_of(&pose), &params).estimate.unwrap().pose.x
        })
        .collect();
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
    let kps = [KeypointObs::new(0, p0.x, p0.y, 1.0)];
    let pred = locate(&setup, &model, &kps, &yaw_of(&pose), &params).estimate.unwrap().sigma_x();
    assert!((sd / pred - 1.0).abs() < 0.1, "empirical σx {sd} vs predicted {pred}");
}

#[test]
fn guards_fire_on_degenerate_geometry() {
    // Level camera 0.55 m up: the horizon is the row v = cy.
    let setup = CameraSetup {
        camera: Camera::d435_640x480(),
        mount: CameraMount::new(0.55, 0.0),
    };
    let mut model = TrolleyModel::default();
    model.keypoints[5].zeta = 0.56; // at about the camera's height
    let p = GeometryParams::default();
    let cy = setup.camera.cy;
    let yaw = YawInput { yaw: 0.0, sigma: 0.1, frame: YawFrame::Robot };
    #[allow(clippy::type_complexity)] // a table of cases reads best inline
    let cases: Vec<(KeypointObs, fn(&Rejection) -> bool)> = vec![
        // Floor point exactly on the horizon: ray parallel to the floor.
        (KeypointObs::new(0, 320.0, cy, 0.9), |r| matches!(r, Rejection::ParallelToPlane { .. })),
        // Floor point above the horizon: the ray meets the floor behind the camera.
        (KeypointObs::new(1, 320.0, cy - 40.0, 0.9), |r| *r == Rejection::BehindCamera),
        // Handle (1.01 m, above the camera) seen below the horizon: behind as well.
        (KeypointObs::new(4, 320.0, cy + 40.0, 0.9), |r| *r == Rejection::BehindCamera),
        // Keypoint at the camera's height: ill-conditioned.
        (KeypointObs::new(5, 320.0, cy - 10.0, 0.9), |r| matches!(r, Rejection::NearCameraHeight { .. })),
        // Floor point just below the horizon: beyond the 30 m range.
        (KeypointObs::new(2, 320.0, cy + 9.0, 0.9), |r| matches!(r, Rejection::BeyondRange { .. })),
        (KeypointObs::new(9, 320.0, 400.0, 0.9), |r| *r == Rejection::UnknownId),
        (KeypointObs::new(3, 320.0, 400.0, 0.05), |r| matches!(r, Rejection::LowConfidence { .. })),
        (KeypointObs::new(3, f64::NAN, 400.0, 0.9), |r| *r == Rejection::NotFinite),
    ];
    for (kp, ok) in &cases {
        let res = locate(&setup, &model, &[*kp], &yaw, &p);
        assert!(res.estimate.is_none(), "{kp:?} must not give a pose");
        let rej = res.rejections();
        assert_eq!(rej.len(), 1);
        assert!(ok(&rej[0].1), "{kp:?}: got {:?}", rej[0].1);
    }
    // A bad keypoint next to a good one is reported while the good one is used.
    let good = KeypointObs::new(0, 300.0, 400.0, 0.8);
    let dup = KeypointObs::new(0, 10.0, 470.0, 0.4);
    let res = locate(&setup, &model, &[cases[1].0, good, dup], &yaw, &p);
    let est = res.estimate.clone().unwrap();
    assert_eq!(est.used, vec![0]);
    let rej = res.rejections();
    assert_eq!(rej.len(), 2);
    assert!(rej.iter().any(|r| r.1 == Rejection::Duplicate));
}
