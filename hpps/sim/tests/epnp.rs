//! EPnP baseline: exact on noiseless data (non-planar and planar sets), None with
//! fewer than 4 points, sane under noise.
use glam::{DMat3, DVec2, DVec3};
use hpps::camera::{Camera, CameraSetup};
use hpps::geometry::project_trolley;
use hpps::pose::angle_diff;
use hpps::rng::Rng;
use hpps::{Pose2, TrolleyModel};
use hpps_sim::epnp::solve_epnp;

fn random_rotation(rng: &mut Rng) -> DMat3 {
    let axis = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
    DMat3::from_axis_angle(axis, rng.range(-3.1, 3.1))
}

#[test]
fn exact_on_noiseless_random_points() {
    let cam = Camera::d435_640x480();
    let mut rng = Rng::new(2);
    for trial in 0..200 {
        let n = 4 + trial % 6;
        let planar = trial % 3 == 0;
        let world: Vec<DVec3> = (0..n)
            .map(|_| {
                DVec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), if planar { 0.0 } else { rng.range(-0.5, 0.5) })
            })
            .collect();
        let r = random_rotation(&mut rng);
        let t = DVec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), rng.range(2.5, 6.0));
        let px: Vec<DVec2> = world.iter().map(|p| cam.project(r * *p + t).unwrap()).collect();
        let pose = solve_epnp(&world, &px, &cam).unwrap_or_else(|| panic!("trial {trial}: no pose"));
        assert!(pose.reproj_err < 1e-6, "trial {trial} (n {n}, planar {planar}): err {}", pose.reproj_err);
        assert!((pose.t - t).length() < 1e-6, "trial {trial}: t {:?} vs {t:?}", pose.t);
        let dr = pose.r.transpose() * r;
        assert!((dr - DMat3::IDENTITY).abs_diff_eq(DMat3::ZERO, 1e-6), "trial {trial}: R off");
    }
}

#[test]
fn trolley_pose_exact_with_default_model() {
    let setup = CameraSetup::example();
    let model = TrolleyModel::default();
    let world: Vec<DVec3> = (0..model.len()).map(|i| model.point(i).unwrap()).collect();
    let mut rng = Rng::new(8);
    for _ in 0..100 {
        let pose = Pose2::new(rng.range(2.0, 7.0), rng.range(-1.0, 1.0), rng.range(-3.1, 3.1));
        let px: Vec<DVec2> = project_trolley(&setup, &model, &pose).into_iter().map(|p| p.unwrap()).collect();
        // All six, and the four coplanar wheel contacts alone.
        for ids in [vec![0, 1, 2, 3, 4, 5], vec![0, 1, 2, 3], vec![0, 2, 4, 5]] {
            let w: Vec<DVec3> = ids.iter().map(|&i| world[i]).collect();
            let p: Vec<DVec2> = ids.iter().map(|&i| px[i]).collect();
            let sol = solve_epnp(&w, &p, &setup.camera).expect("pose");
            let (got, z, tilt) = sol.to_base(&setup);
            assert!(
                got.distance(&pose) < 1e-6 && angle_diff(got.theta, pose.theta).abs() < 1e-6,
                "{ids:?}: {got:?} vs {pose:?}"
            );
            assert!(z.abs() < 1e-6 && tilt.abs() < 1e-5);
        }
    }
}

#[test]
fn none_with_three_points_or_degenerate_input() {
    let cam = Camera::d435_640x480();
    let world = [DVec3::ZERO, DVec3::X, DVec3::Y];
    let px = [DVec2::new(300.0, 200.0), DVec2::new(350.0, 200.0), DVec2::new(300.0, 250.0)];
    assert!(solve_epnp(&world, &px, &cam).is_none());
    // Collinear points.
    let world: Vec<DVec3> = (0..5).map(|i| DVec3::X * i as f64).collect();
    let px: Vec<DVec2> = (0..5).map(|i| DVec2::new(300.0 + 10.0 * i as f64, 200.0)).collect();
    assert!(solve_epnp(&world, &px, &cam).is_none());
    // Mismatched lengths and NaN.
    assert!(solve_epnp(&world[..4], &px[..3], &cam).is_none());
    let mut bad = px.clone();
    bad[1].x = f64::NAN;
    assert!(solve_epnp(&world, &bad, &cam).is_none());
}

#[test]
fn modest_noise_gives_modest_error() {
    let setup = CameraSetup::example();
    let model = TrolleyModel::default();
    let world: Vec<DVec3> = (0..6).map(|i| model.point(i).unwrap()).collect();
    let mut rng = Rng::new(4);
    let mut errs = vec![];
    for _ in 0..200 {
        let pose = Pose2::new(rng.range(2.0, 4.0), rng.range(-0.5, 0.5), rng.range(-3.1, 3.1));
        let px: Vec<DVec2> = project_trolley(&setup, &model, &pose)
            .into_iter()
            .map(|p| p.unwrap() + DVec2::new(rng.normal(), rng.normal()))
            .collect();
        let sol = solve_epnp(&world, &px, &setup.camera).unwrap();
        errs.push(sol.to_base(&setup).0.distance(&pose));
    }
    errs.sort_by(|a, b| a.total_cmp(b));
    let median = errs[errs.len() / 2];
    assert!(median < 0.15, "median position error {median} m at 1 px noise");
}
