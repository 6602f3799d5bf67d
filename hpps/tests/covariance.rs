//! The tracker's covariance: per-detection (x, y, θ) covariances, rotated from the robot frame
//! to odom and averaged over the MMAF's inliers, give Σ Cᵢ / k² for the filtered pose.
use hpps::filter::{rotate_covariance, Mmaf, MmafParams};
use hpps::tracker::{Tracker, TrackerParams};
use hpps::Pose2;

#[test]
fn mean_of_k_inliers_has_a_kth_of_the_covariance() {
    let c = [[0.04, 0.01, 0.002], [0.01, 0.09, -0.003], [0.002, -0.003, 0.0025]];
    let mut f = Mmaf::new(MmafParams::default());
    for i in 0..4 {
        // The same range for all: equal weights.
        f.push_view(Pose2::new(2.0 + 0.01 * i as f64, 1.0, 0.3), 3.0, Some(c));
    }
    let got = f.covariance().unwrap();
    for r in 0..3 {
        for q in 0..3 {
            assert!((got[r][q] - c[r][q] / 4.0).abs() < 1e-15, "{got:?}");
        }
    }
    // Without per-observation covariances: the inliers' sample covariance over k.
    let mut g = Mmaf::new(MmafParams::default());
    for x in [1.0, 1.2, 1.1, 0.9] {
        g.push(Pose2::new(x, 0.0, 0.0));
    }
    let s = g.covariance().unwrap();
    let var = [0.0f64, 0.2, 0.1, -0.1].iter().map(|d| (d - 0.05).powi(2)).sum::<f64>() / 3.0;
    assert!((s[0][0] - var / 4.0).abs() < 1e-12, "{s:?}");
}

#[test]
fn tracker_rotates_covariance_into_odom() {
    // Robot turned 90°: a detection uncertain along the robot's x is uncertain along odom y.
    let c = [[0.09, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.004]];
    let robot = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
    let mut t = Tracker::new(TrackerParams::default());
    t.update_with_covariance(robot, &[(Pose2::new(3.0, 0.0, 0.0), c)], |_| true);
    let tr = &t.tracks()[0];
    assert!(tr.pose.distance(&Pose2::new(1.0, 5.0, 0.0)) < 1e-12);
    let cov = tr.covariance.unwrap();
    assert!((cov[0][0] - 0.01).abs() < 1e-12 && (cov[1][1] - 0.09).abs() < 1e-12 && cov[2][2] == 0.004, "{cov:?}");
    let back = rotate_covariance(&cov, -robot.theta);
    assert!((back[0][0] - 0.09).abs() < 1e-12 && back[0][1].abs() < 1e-12);
}
