//! Progressive perception: the robot drives toward a static idle trolley while
//! HPPS keeps observing it. Compares the raw per-frame pose, an MMAF run on
//! robot-frame observations (no odometry: the window mixes poses seen from
//! different places) and the world-frame MMAF of [`hpps::filter::WorldFilter`]
//! (observations moved to the odometry frame), all judged in the current robot frame.
use super::scene::{detect, visible_keypoints, SequenceConfig};
use hpps::filter::{Mmaf, MmafParams, WorldFilter};
use hpps::geometry::{locate, yaw_from_robot, GeometryParams, YawFrame};
use hpps::orientation::{circular_gaussian_target, decode_standard, normalized};
use hpps::pose::{angle_diff, Pose2};
use hpps::rng::Rng;
use std::fmt::Write as _;

/// The filter used for the approach: a longer window than for the moving trolley,
/// since the target is static.
pub const APPROACH_MMAF: MmafParams = MmafParams::DEFAULT;

/// Range buckets of the report, metres from the camera to the trolley centre.
pub const BUCKETS: [(f64, f64); 3] = [(5.0, 8.0), (3.5, 5.0), (2.0, 3.5)];

/// Mean position and yaw error per range bucket for one method.
#[derive(Clone, Debug)]
pub struct BucketErrors {
    /// Method label, as in the report.
    pub name: &'static str,
    /// (mean position error m, mean |θ| error rad, frames) per bucket.
    pub buckets: Vec<(f64, f64, usize)>,
}

/// Runs the approach and returns the per-bucket errors of the three variants.
pub fn run_approach(cfg: &SequenceConfig, geometry: &GeometryParams, mmaf: MmafParams) -> Vec<BucketErrors> {
    let mut rng = Rng::new(cfg.seed ^ 0xA11CE);
    let trolley = Pose2::new(7.5, 0.8, 2.6);
    let mut robot = Pose2::new(0.0, 0.0, 0.0);
    let mut odom = robot;
    let dt = 1.0 / cfg.fps;
    let mut world = WorldFilter::new(mmaf);
    let mut local = Mmaf::new(mmaf);
    let names = ["HPPS per frame", "MMAF, robot frame (no odometry)", "MMAF, world frame (odometry)"];
    let mut acc = vec![vec![(0.0, 0.0, 0usize); BUCKETS.len()]; 3];
    for _ in 0..2000 {
        let rel_true = robot.between(&trolley);
        let range = rel_true.x.hypot(rel_true.y);
        if range < 2.0 {
            break;
        }
        // Observe.
        let vis = visible_keypoints(cfg, &rel_true, &[], None);
        let kps = detect(cfg, &vis, &mut rng);
        let alpha = yaw_from_robot(&cfg.setup, rel_true.theta, YawFrame::ViewingRay, [rel_true.x, rel_true.y]);
        let a_deg = alpha.to_degrees() + rng.gauss(0.0, cfg.noise.orient_sigma_deg);
        let bins =
            normalized(circular_gaussian_target(cfg.noise.bins, a_deg, cfg.noise.bin_sigma_deg).unwrap_or_default());
        let obs = decode_standard(&bins)
            .ok()
            .and_then(|o| locate(&cfg.setup, &cfg.model, &kps, &o.yaw_input(), geometry).estimate)
            .map(|e| e.pose);
        if let Some(obs) = obs {
            let est = [obs, local.push(obs), {
                world.push(obs, odom);
                world.in_robot_frame(odom).unwrap_or(obs)
            }];
            if let Some(b) = BUCKETS.iter().position(|(lo, hi)| range >= *lo && range < *hi) {
                for (m, e) in est.iter().enumerate() {
                    let a = &mut acc[m][b];
                    a.0 += e.distance(&rel_true);
                    a.1 += angle_diff(e.theta, rel_true.theta).abs();
                    a.2 += 1;
                }
            }
        }
        // Drive toward a point in front of the trolley, turning smoothly; odometry drifts.
        let bearing = rel_true.y.atan2(rel_true.x);
        let step = Pose2::new(0.4 * dt, 0.0, (0.8 * bearing).clamp(-0.5, 0.5) * dt);
        robot = robot.compose(&step);
        let noisy = Pose2::new(
            step.x * (1.0 + 0.02 * rng.normal()),
            0.005 * step.x * rng.normal(),
            step.theta + 0.002 * rng.normal(),
        );
        odom = odom.compose(&noisy);
    }
    names
        .iter()
        .zip(acc)
        .map(|(n, b)| BucketErrors {
            name: n,
            buckets: b
                .into_iter()
                .map(|(p, t, k)| if k > 0 { (p / k as f64, t / k as f64, k) } else { (f64::NAN, f64::NAN, 0) })
                .collect(),
        })
        .collect()
}

/// The printed section for the report.
pub fn format_approach(rows: &[BucketErrors], mmaf: MmafParams) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Progressive perception: robot drives at 0.4 m/s from 7.5 m to 2 m toward a static trolley \
         (odometry noise 2% of distance, 0.002 rad/step); MMAF window {}, z threshold {:.1}. \
         Mean position error (m) / |theta| error (rad), judged in the current robot frame:",
        mmaf.window, mmaf.z_threshold
    );
    let _ = write!(s, "{:<34}", "Range");
    for (lo, hi) in BUCKETS {
        let _ = write!(s, " {:>22}", format!("{lo:.1}-{hi:.1} m"));
    }
    let _ = writeln!(s);
    for r in rows {
        let _ = write!(s, "{:<34}", r.name);
        for (p, t, _) in &r.buckets {
            let _ = write!(s, " {:>22}", format!("{p:.4} / {t:.4}"));
        }
        let _ = writeln!(s);
    }
    s
}
