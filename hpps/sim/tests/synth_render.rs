//! The rendered room agrees with the camera geometry: floor pixels lie on the ground
//! plane the project's `CameraMount` describes (N·X = −λ), and the image is plausible
//! (not blank, not saturated).
use glam::DVec2;
use hpps::Pose2;
use hpps_sim::synth::{render, Scene, SynthConfig};

#[test]
fn floor_pixels_lie_on_the_mount_ground_plane() {
    let cfg = SynthConfig::default();
    let r = render(&cfg, &Scene::empty(4), &Pose2::IDENTITY);
    let (cam, mount) = (cfg.setup.camera, cfg.setup.mount);
    let n = mount.ground_normal_cam();
    let mut on_floor = 0;
    for v in (0..cam.height).step_by(7) {
        for u in (0..cam.width).step_by(11) {
            let d = r.depth[(v * cam.width + u) as usize] as f64;
            let x = cam.unproject(DVec2::new(u as f64, v as f64)) * d;
            let h = n.dot(x) + mount.height; // height of the surface point above the ground
            if h.abs() < 1e-3 * d.max(1.0) {
                on_floor += 1;
            } else {
                assert!(h > 0.0, "pixel ({u}, {v}) below the floor: {h}");
            }
        }
    }
    // With the camera 0.55 m up, pitched down, well over a third of the image is floor.
    let total = cam.height.div_ceil(7) * cam.width.div_ceil(11);
    assert!(on_floor * 3 > total as usize, "{on_floor} of {total} samples on the floor");
}

#[test]
fn images_are_neither_blank_nor_saturated() {
    let cfg = SynthConfig::default();
    for seed in 0..6 {
        let r = render(&cfg, &Scene::random(&cfg, seed), &Pose2::IDENTITY);
        let px = r.image.as_raw();
        let mean = px.iter().map(|&b| b as f64).sum::<f64>() / px.len() as f64;
        let sat = px.iter().filter(|&&b| b == 0 || b == 255).count() as f64 / px.len() as f64;
        assert!((40.0..220.0).contains(&mean), "seed {seed}: mean {mean}");
        assert!(sat < 0.2, "seed {seed}: {sat} saturated");
        let var = px.iter().map(|&b| (b as f64 - mean).powi(2)).sum::<f64>() / px.len() as f64;
        assert!(var.sqrt() > 10.0, "seed {seed}: flat image");
    }
}

#[test]
fn supersampling_changes_edges_only_and_keeps_the_labels() {
    let mut cfg = SynthConfig { noise: 0.0, ..SynthConfig::default() };
    let scene = Scene::random(&cfg, 5);
    let a = render(&cfg, &scene, &Pose2::IDENTITY);
    cfg.supersample = 2;
    let b = render(&cfg, &scene, &Pose2::IDENTITY);
    assert_eq!(a.labels, b.labels);
    let (pa, pb) = (a.image.as_raw(), b.image.as_raw());
    let diff = pa.iter().zip(pb).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum::<f64>() / pa.len() as f64;
    assert!(diff > 0.05 && diff < 6.0, "mean abs difference {diff}");
    cfg.supersample = 9;
    assert!(cfg.validate().is_err());
}
