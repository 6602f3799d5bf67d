//! Kanayama trajectory tracking: turns the planned (t, pose, v, ω) sequence into
//! a (v, ω) command within the robot's limits, and brakes when there is no
//! trajectory.
use super::kinematics::{propagate, RobotLimits};
use super::rrt::TrajPoint;
use crate::pose::{angle_diff, Pose2};
use serde::{Deserialize, Serialize};

/// Gains of the Kanayama law v = v_r cos e_θ + k_x e_x, ω = ω_r + v_r (k_y e_y + k_θ sin e_θ).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerGains {
    /// k_x, 1/s: speed correction per metre of along-track error.
    pub kx: f64,
    /// k_y, 1/m²: turn-rate correction for cross-track error (scaled by v_r).
    pub ky: f64,
    /// k_θ, 1/m: turn-rate correction for heading error (scaled by v_r).
    pub ktheta: f64,
}

impl Default for TrackerGains {
    fn default() -> Self {
        // Stiffer than the reference's 0.15 so that tracking errors stay well
        // below the 0.3 m re-rooting tolerance at 10 Hz.
        TrackerGains { kx: 1.5, ky: 4.0, ktheta: 3.0 }
    }
}

/// Reference state on the trajectory at time `t`: the pose reached from the
/// last node before `t` with the next node's twist.
pub fn reference_at(traj: &[TrajPoint], t: f64) -> Option<(Pose2, f64, f64)> {
    if traj.len() < 2 {
        return None;
    }
    let k = traj.windows(2).position(|w| t < w[1].t).unwrap_or(traj.len() - 2);
    let (a, b) = (&traj[k], &traj[k + 1]);
    let tau = (t - a.t).clamp(0.0, b.t - a.t);
    Some((propagate(&a.pose, b.v, b.w, tau), b.v, b.w))
}

/// One control period: the command toward the reference at `t`, clamped to the
/// velocity limits and to what the accelerations allow from `(v0, w0)` in `dt`.
/// Without a trajectory (or past its end) the robot brakes to a stop.
#[allow(clippy::too_many_arguments)] // the controller's inputs, kept flat for callers
pub fn track(
    traj: &[TrajPoint],
    pose: &Pose2,
    v0: f64,
    w0: f64,
    t: f64,
    dt: f64,
    gains: &TrackerGains,
    lim: &RobotLimits,
) -> (f64, f64) {
    let end = traj.last().map_or(f64::NEG_INFINITY, |p| p.t);
    let Some((r, vr, wr)) = reference_at(traj, t).filter(|_| t < end) else {
        return lim.clamp_command(v0, w0, 0.0, 0.0, dt);
    };
    let [ex, ey] = pose.inverse_transform_point([r.x, r.y]);
    let eth = angle_diff(r.theta, pose.theta);
    let v = vr * eth.cos() + gains.kx * ex;
    let w = wr + vr * (gains.ky * ey + gains.ktheta * eth.sin());
    lim.clamp_command(v0, w0, v, w, dt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_reference_gives_feedforward_and_brakes_without_plan() {
        let lim = RobotLimits::default();
        let p0 = Pose2::new(0.0, 0.0, 0.0);
        let traj = vec![
            TrajPoint { t: 0.0, pose: p0, v: 0.5, w: 0.0 },
            TrajPoint { t: 0.3, pose: propagate(&p0, 0.5, 0.2, 0.3), v: 0.5, w: 0.2 },
        ];
        let (v, w) = track(&traj, &p0, 0.5, 0.2, 0.0, 0.1, &TrackerGains::default(), &lim);
        assert!((v - 0.5).abs() < 1e-9 && (w - 0.2).abs() < 1e-9, "{v} {w}");
        let (v, w) = track(&[], &p0, 0.8, 0.5, 0.0, 0.1, &TrackerGains::default(), &lim);
        assert!((v - (0.8 - lim.a_max * 0.1)).abs() < 1e-12 && (w - (0.5 - lim.alpha_max * 0.1)).abs() < 1e-12);
    }
}
